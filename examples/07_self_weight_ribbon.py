# %% [markdown]
# # A ribbon under its own weight
#
# The packaged `self_weight` scene (a cantilever along +z, clamped at s = 0, with a dead load
# q per unit length along −x) made into a flat ribbon: B1 = 10 (stiff against k1, bending
# about d1) and B2 = 1 (soft, bending about d2). Turning the section by β about the rod
# (`rod.director` = d1 = (cos β, sin β, 0)) splits the weight into a part along d1, resisted
# by B2, and a part along d2, resisted by B1: the ribbon sags mostly along its soft direction
# and its tip moves sideways. For a small load the linear theory (written here) gives the tip
#
#     δ = −q L⁴/8 · [cos β / B2 · d1 − sin β / B1 · d2].

# %%
import numpy as np
from _common import out_dir, save_and_show, size
from matplotlib.figure import Figure

import derod

L, B1, B2, q = 1.0, 10.0, 1.0, 1e-3
n = size(100, 40)


def linear_tip(beta: float) -> np.ndarray:
    d1 = np.array([np.cos(beta), np.sin(beta), 0.0])
    d2 = np.array([-np.sin(beta), np.cos(beta), 0.0])
    return -q * L**4 / 8 * (np.cos(beta) / B2 * d1 - np.sin(beta) / B1 * d2)


# %%
betas = np.linspace(0.0, 0.5 * np.pi, size(7, 3))
tips = []
for beta in betas:
    scene = derod.load_scene("self_weight", {
        "rod.edges": n, "rod.bending1": B1, "rod.bending2": B2,
        "rod.director": [float(np.cos(beta)), float(np.sin(beta)), 0.0],
        "load.per_length": [-q, 0.0, 0.0]})
    su = derod.setup(scene)
    res = derod.relax(su.start, su.boundary)
    assert res.accepted, res.message
    tip = res.rod.nodes[-1, :2]
    tips.append(tip)
    exact = linear_tip(beta)[:2]
    print(f"β = {np.degrees(beta):5.1f}°: tip (x, y) = ({tip[0]:+.4e}, {tip[1]:+.4e}), "
          f"linear theory ({exact[0]:+.4e}, {exact[1]:+.4e})")
tips = np.array(tips)

# %%
fig = Figure(figsize=(5, 3.5))
ax = fig.add_subplot()
ax.plot(np.degrees(betas), -tips[:, 0] / (q * L**4 / (8 * B2)), "o-", label="along the load (−x)")
ax.plot(np.degrees(betas), tips[:, 1] / (q * L**4 / (8 * B2)), "s-", label="sideways (y)")
ax.set_xlabel("section angle β (degrees)")
ax.set_ylabel("tip / (qL⁴/8B2)")
ax.legend()
save_and_show(fig, out_dir("self_weight_ribbon") / "tip_vs_angle.png")

# %% [markdown]
# The last ribbon as VTK: `rod.vtu` carries the fields `B1` and `B2`, and `tube.vtu` a
# stripe along d1 that shows how the section is turned.

# %%
files = derod.write_vtk(res.rod, out_dir("self_weight_ribbon"), boundary=su.boundary)
print("wrote", ", ".join(p.name for p in files))
