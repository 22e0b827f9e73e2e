# %% [markdown]
# # A cantilever against the elastica
#
# A straight rod clamped at s = 0, bent by a dead tip force P (P L²/B = 2). The elastica is
# inextensible, so the rod is given a stiff EA = 1e7 (the scene's default EA = 4B/r² = 1600
# stretches it by P/EA ~ 1e-3, which the error would meet at a few hundred edges and stop
# there). The tip deflection then converges at second order to the elastica, solved here
# independently with `scipy.solve_bvp`: B φ'' = −P cos φ, φ(0) = 0, φ'(L) = 0 (φ is the
# tangent's angle from the clamp's axis).

# %%
import numpy as np
from _common import out_dir, save_and_show, size
from matplotlib.figure import Figure
from scipy.integrate import solve_bvp

import derod

L, B, P = 1.0, 1.0, 2.0


def elastica_tip(P: float) -> np.ndarray:
    """(x, z) of the tip, from the elastica."""
    sol = solve_bvp(lambda s, y: np.vstack([y[1], -P / B * np.cos(y[0])]),
                    lambda ya, yb: np.array([ya[0], yb[1]]),
                    np.linspace(0, L, 101), np.zeros((2, 101)), tol=1e-10)
    s = np.linspace(0, L, 4001)
    phi = sol.sol(s)[0]
    ds = np.diff(s)
    mid = 0.5 * (phi[1:] + phi[:-1])
    return np.array([np.sum(np.sin(mid) * ds), np.sum(np.cos(mid) * ds)])


# %%
exact = elastica_tip(P)
ns = [25, 50, 100, 200][: size(4, 2)]
errors = []
for n in ns:
    scene = derod.load_scene("cantilever", {"rod.edges": n, "rod.length": L,
                                            "rod.stretching": 1e7,
                                            "boundary.end_force": [P, 0.0, 0.0]})
    su = derod.setup(scene)
    res = derod.relax(su.start, su.boundary)
    assert res.accepted, res.message
    tip = res.rod.nodes[-1]
    errors.append(abs(tip[0] - exact[0]))
    print(f"N = {n:4d}: tip x = {tip[0]:.6f} (elastica {exact[0]:.6f}), error {errors[-1]:.2e}")
orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
print("observed orders:", ", ".join(f"{o:.2f}" for o in orders))
assert np.all(orders > 1.8), orders  # second order, as the text says

# %%
fig = Figure(figsize=(5, 3.5))
ax = fig.add_subplot()
ax.loglog(ns, errors, "o-", label="derod")
ax.loglog(ns, errors[0] * (ns[0] / np.array(ns)), "--", color="0.5", label="slope 1")
ax.loglog(ns, errors[0] * (ns[0] / np.array(ns)) ** 2, ":", color="0.5", label="slope 2")
ax.set_xlabel("edges N")
ax.set_ylabel("|tip deflection error|")
ax.legend()
save_and_show(fig, out_dir("cantilever") / "tip_error.png")
