# %% [markdown]
# # A plectoneme: a twisted rod under tension, turned through many turns
#
# Not in the gallery (it runs for about ten minutes): `cd examples && python plectoneme.py`.
#
# A rod of length L = 300 a (units B = a = 1, C = 3 B), clamped at s = 0, its end at s = L a
# sliding clamp along z under the dead tension F = 0.0247 B/a², with self-contact of radius
# a, is turned by continuation in the end rotation Φ, under rotation control: the walk
# follows the stable branch and, where it ends (a fold), the rod snaps to the next stable
# state by energy descent at a slightly larger Φ (what a rotation-controlled experiment does).
# The first stage follows the straight branch through its onset near M = 2√(BF), the
# subcritical loop branch back until its strands touch; then the stable branches in contact.
#
# On the ply, the hard-core relations of Clauvelin, Audoly & Neukirch (Biophys. J. 96, 2009,
# Eq. 9, no electrostatics) give, at R = a: F R²/B = sin³α (cos α tan 2α − ½ sin α),
# M = (2/sin 2α)(B sin⁴α/(2R) + R F): α = 20°, M a/B = 0.0982. The script writes the torque,
# the extension, the link and the smallest gap at every accepted state, the ply radius (half
# the distance between the strands' axes in the ply's middle) where there is a ply, and a
# plot of the torque and the extension against the turns.

# %%
import csv

import numpy as np
from _common import out_dir, save_and_show
from matplotlib.figure import Figure
from scipy.optimize import brentq
from scipy.spatial import cKDTree

from derod import Boundary, End, Rod, relax
from derod.analysis.continuation import continue_branch
from derod.analysis.spectrum import spectrum
from derod.energy.contact import contact_summary, enable_contact
from derod.energy.rod_energy import end_reactions
from derod.model.writhe import held_link

A, B, C, F, EA = 1.0, 1.0, 3.0, 0.0247, 1e3
L = 300.0
N = 300
TURNS = 7
SNAP = 0.3  # rad: how far past the end of a stable branch the rod is relaxed


def ply_reference(f: float) -> tuple[float, float]:
    """(α, M a/B) of the hard-core ply at F a²/B = f (R = a)."""
    def g(al):
        return np.sin(al) ** 3 * (np.cos(al) * np.tan(2 * al) - 0.5 * np.sin(al)) - f

    al = brentq(g, 1e-6, np.pi / 4 - 1e-9)
    return al, 2 / np.sin(2 * al) * (np.sin(al) ** 4 / 2 + f)


def ply_radius(x: np.ndarray) -> float | None:
    """Half the mean distance between the strands' axes in the middle third of the ply
    (node → polyline of the other strand), None without a ply of at least 12 nodes."""
    tree = cKDTree(x)
    partner = np.full(len(x), -1)
    for i in range(len(x)):
        js = [j for j in tree.query_ball_point(x[i], 3 * A) if j - i > 6 * np.pi * A]
        if js:
            partner[i] = js[int(np.argmin(np.linalg.norm(x[js] - x[i], axis=1)))]
    idx = np.flatnonzero(partner >= 0)
    if idx.size < 12:
        return None
    m = (idx[-1] - idx[0]) // 3
    mid = x[idx[0] + m: idx[-1] - m + 1]
    other = x[partner[idx].min(): partner[idx].max() + 1]
    a, d = other[:-1], other[1:] - other[:-1]
    t = np.clip(np.einsum("mkj,kj->mk", mid[:, None] - a[None], d) / (d * d).sum(1), 0, 1)
    dist = np.linalg.norm(mid[:, None] - (a[None] + t[..., None] * d[None]), axis=2).min(1)
    return 0.5 * float(dist.mean())


b = Boundary(End("clamp"), End("slide", axis="z", force=(0.0, 0.0, F)))
rows: list[dict] = []


def record(lam: float, rod, stable: bool) -> dict:
    s = contact_summary(rod)
    row = {"turns": lam / (2 * np.pi), "torque": -end_reactions(rod, b)["start_moment"][2],
           "extension": 0.5 * (rod.nodes[-1, 2] + rod.nodes[-2, 2]) - L,
           "link": held_link(rod)["link_turns"], "min_gap": s["min_gap"], "pairs": s["pairs"],
           "stable": stable, "ply_radius": ply_radius(rod.nodes) if s["pairs"] else None}
    rows.append(row)
    print({k: (round(v, 5) if isinstance(v, float) else v) for k, v in row.items()}, flush=True)
    return row


def run(rod, lam0: float, stop_when, **kw):
    """A continuation from (rod at λ = lam0); stop_when(point, row) ends it."""
    r = rod.copy()
    r.theta[-1] -= lam0  # the parameter adds λ to the held angle
    return continue_branch(r, b, "end_rotation", lam0, 2 * np.pi * TURNS,
                           callback=lambda p: stop_when(p, record(p.param, p.rod,
                                                                  p.morse_index == 0)),
                           max_points=400, **kw)


def snap(rod, lam: float):
    """The stable state at λ + SNAP by energy descent from ``rod`` (at λ): the descent stops
    near an equilibrium (residual 1e-6), Newton finishes it; one that is unstable (a saddle
    the descent slid into along the end of the branch) is pushed along its unstable mode and
    descended again."""
    r = rod.copy()
    r.theta[-1] += SNAP
    for _ in range(4):
        res = relax(r, b, "minimize", max_iter=3000, callback=lambda it: it.residual < 1e-6)
        res = relax(res.rod, b, "newton")
        sp = spectrum(res.rod, b, k=2, warn=False)
        print("snap:", res.message, "Morse index", sp.morse_index, flush=True)
        if sp.morse_index == 0:
            break
        dx = sp.mode_displacement(res.rod, 0)
        r = res.rod.copy()
        r.set_q(r.q + sp.free.expand(0.2 * A / np.abs(dx).max() * sp.modes[:, 0]))
    record(lam + SNAP, res.rod, sp.morse_index == 0)
    return res.rod, lam + SNAP


# %%
rod = Rod.straight(L, N, B, C, EA, boundary=b, radius=A)
enable_contact(rod, radius=A)
m_onset = 2 * np.sqrt(B * F)
phi0 = 31.0  # rad: on the straight branch, 1.6 % below the onset
rod.theta[:] = np.linspace(0.0, phi0, N)  # its twist: run() takes a rod at λ = phi0
res = run(rod, phi0, lambda p, row: row["pairs"] > 0, steps=260,
          ds_max=40.0)
print(res.message, [(c["kind"], c["value"] * C / L) for c in res.critical])
last = res.points[-1]
state, lam = snap(last.rod, last.param)
for _ in range(12):
    if lam >= 2 * np.pi * TURNS:
        break
    res = run(state, lam, lambda p, row: not row["stable"], ds_max=5.0, switch=False)
    stable = [p for p in res.points if p.morse_index == 0]
    state, lam = snap(stable[-1].rod, stable[-1].param)

# %%
alpha, m_ply = ply_reference(F * A**2 / B)
out = out_dir("plectoneme")
with open(out / "plectoneme.csv", "w", newline="") as fh:
    w = csv.DictWriter(fh, fieldnames=list(rows[0]))
    w.writeheader()
    w.writerows(rows)
fig = Figure(figsize=(7, 6))
ax1, ax2 = fig.subplots(2, 1, sharex=True)
t = np.array([r["turns"] for r in rows])
st = np.array([r["stable"] for r in rows])
for ax, key, label in ((ax1, "torque", "torque M a/B"), (ax2, "extension", "extension z − L")):
    v = np.array([r[key] for r in rows])
    ax.plot(t, v, "-", color="0.7", lw=0.8)
    ax.plot(t[st], v[st], ".", ms=3)
    ax.set_ylabel(label)
ax1.axhline(m_ply, ls="--", lw=0.8,
            label=f"hard-core ply {m_ply:.4f} (α = {np.degrees(alpha):.1f}°)")
ax1.axhline(m_onset, ls=":", lw=0.8, label=f"2√(BF) = {m_onset:.4f}")
ax1.legend(fontsize=8)
ax2.set_xlabel("end rotation (turns)")
save_and_show(fig, out / "plectoneme.png")
