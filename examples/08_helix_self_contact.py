# %% [markdown]
# # A Lancret helix past its critical length, until it touches itself
#
# The clamped helix of the paper's case (b) (scene `fig1b`: B = 1 + 0.007 s, C = 0.9 B,
# M3 = 0.05, kF(0) = 0.24, helix radius r0 = 3.99) loses stability at its first critical
# length L* ≈ 30.89 (the stability guide, docs/guide/stability.md). The branch that bifurcates
# there is followed in the rod length L, with self-contact on: from the helix, on its stable
# half, up to its fold (where a slightly imperfect rod jumps), and back down on its unstable
# half, on which a small loop forms next to the clamp at s = L and closes until the rod
# touches itself; with contact the branch goes on in contact, the contact force growing.
#
# The family is the helix sampled at each L (N edges fixed) with the dead load that makes it
# an exact discrete equilibrium (`derod.analysis.helix_critical.compensated`): its
# bifurcation is perfect, and the branch leaves the helix exactly at L*. The clamps follow
# the helix's ends as L changes.
#
# **Contact radius** a = 0.05 = `rod.radius`: the radius of the solid circular section whose
# stretching stiffness EA = 4B/a² = 1600 B the rod already has (and with which L* is
# computed), so the tube that must not overlap is the rod's own; a/r0 = 0.0125, a slender
# filament. The barrier width is the default 0.02 a.
#
# **What to look at in ParaView** (files in `helix_self_contact/` of the output folder):
# open `touching/tube.vtu` (the rod as a tube of radius a) and `touching/rod.vtu`; colour
# `rod.vtu` by `contact_force` (a per-edge vector, Glyph filter for arrows): only the few
# edges where the loop's two strands press on each other carry it, equal and opposite.
# `path.pvd` is the whole path (time = point number; field `rod_length`): press play to see
# the helix unwind through the fold and the loop close onto itself. `path.json` holds the
# table printed below (L, energy, Morse index, contact pairs, min_gap, force, link).
#
# Run as a script for the full size (h = 0.13); the documentation runs it at h = 0.52.

# %%
import numpy as np
from _common import SMALL, out_dir, save_and_show
from matplotlib import colormaps
from matplotlib.cm import ScalarMappable
from matplotlib.colors import Normalize
from matplotlib.figure import Figure
from mpl_toolkits.mplot3d.art3d import Line3DCollection

from derod.analysis.continuation import continue_branch
from derod.analysis.helix_critical import compensated, locate_root, off_helix_start
from derod.analysis.spectrum import spectrum
from derod.energy.contact import contact_forces, contact_summary, enable_contact
from derod.energy.rod_energy import RodEnergy
from derod.model.writhe import held_link
from derod.output.files import atomic_write_json
from derod.output.rod_vtk import write_vtk
from derod.output.vtk import write_collection
from derod.scene import load_scene
from derod.scene.family import scene_family

H = 0.52 if SMALL else 0.13  # edge length (the scene's 130 over its edges)
R0 = 3.99334  # helix radius (fig1b.toml)
L_END = 7.6  # how far down in L the branch is followed (contact begins near 8.2)

scene = load_scene("fig1b", {"start.perturbation": 0.0, "rod.edges": round(130 / H)})
fam = scene_family(scene, "rod.length", max_value=35.0)
N = fam(31.0, None)[0].n_edges


def fixed(value, edges=None):
    """The family at N edges whatever the length (the branch is smooth in L at fixed N)."""
    return fam(value, N if edges is None else edges)


family = compensated(fixed)
inferno_r = colormaps["inferno_r"]

# %% [markdown]
# ## The critical length and the start off the helix
#
# L* is the root of the lowest eigenvalue at the sampled helix; the start is the point of the
# bifurcating branch at amplitude 0.02 r0 along the critical mode, on the half above L*.

# %%
L_star = locate_root(fixed, 0, 30.0, 31.5, N, 4)
helix, b = family(L_star, N)
sp = spectrum(helix, b, k=4, vectors=True, warn=False)
phi = sp.free.expand(sp.modes[:, 0])
phi /= np.max(np.linalg.norm(sp.mode_displacement(helix, 0), axis=1))
start = None
for amp in (-0.02 * R0, 0.02 * R0):
    start = off_helix_start(family, L_star, N, phi, amp)
    if start is not None and start[1] > L_star:
        break
rod, L0 = start
enable_contact(rod)  # radius a = rod.radius = 0.05, the default width
print(f"N = {N} edges, critical length L* = {L_star:.6f}, start at L = {L0:.6f}")

# %% [markdown]
# ## Along the branch: to the fold, then down until and into contact

# %%
up = continue_branch(rod, family(L0, N)[1], "rod.length", L0, 31.5, family=family,
                     switch=False, first_only=True, k=3, steps=40, max_points=60)
(fold,) = up.critical
last = up.points[-1]
down = continue_branch(last.rod, family(last.param, N)[1], "rod.length", last.param, L_END,
                       family=family, switch=False, locate=False, k=3, steps=40,
                       max_points=400)
print(f"fold at L = {fold['value']:.6f}; {down.message}")
points = list(up.points) + list(down.points[1:])

rows = []
for p in points:
    s = contact_summary(p.rod)
    b = family(p.param, N)[1]
    r = p.rod.copy()
    r.refresh_frames()
    energy = float(RodEnergy(r, b).evaluate(r.q, 0).energy)
    rows.append(dict(L=p.param, energy=energy, morse=p.morse_index, pairs=s["pairs"],
                     min_gap=s["min_gap"], force=s["force"],
                     link=held_link(p.rod)["link_turns"]))
print(f"{'L':>10} {'energy':>10} {'Morse':>5} {'pairs':>5} {'min_gap/a':>9} {'force':>10} "
      f"{'link':>8}")
first = next(k for k, row in enumerate(rows) if row["pairs"] > 0)
for k, row in enumerate(rows):
    if k % max(1, len(rows) // 25) == 0 or k in (first - 1, first, len(rows) - 1):
        print(f"{row['L']:10.5f} {row['energy']:10.6f} {row['morse']:5d} {row['pairs']:5d} "
              f"{row['min_gap']:9.4f} {row['force']:10.4g} {row['link']:8.4f}")
print(f"first contact at L = {rows[first]['L']:.5f}; smallest min_gap on the path "
      f"{min(r['min_gap'] for r in rows):.4f} a")

# %% [markdown]
# `link` is the link of the rod closed far along its end tangents (Tw + Wr). It changes
# continuously with L, because the clamps turn as they follow the helix's ends, and it jumps
# by −2 once near L = 27.9 where the rod passes through that closure's ray out of the end
# clamp (about 4 from it), not through itself: a strand passage would show as a jump of the
# open rod's Tw + Wr as well, which `tests/test_contact_helix.py` checks does not happen.
#
# ## The touching shape, coloured by the contact force

# %%
touching = points[-1].rod
f = np.linalg.norm(contact_forces(touching), axis=1)
x = touching.nodes
ref = family(points[-1].param, N)[0].nodes
segments = np.stack([x[:-1], x[1:]], axis=1)
norm = Normalize(0.0, float(f.max()))


def draw(ax, keep) -> None:
    """The edges ``keep`` coloured by |contact force| (grey where there is none)."""
    colours = np.where(f[keep, None] > 0, inferno_r(norm(f[keep])), (0.55, 0.55, 0.55, 1.0))
    ax.add_collection3d(Line3DCollection(segments[keep], colors=colours,
                                         linewidths=np.where(f[keep] > 0, 4.0, 1.2)))
    pts = segments[keep].reshape(-1, 3)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    c, r = 0.5 * (lo + hi), 0.5 * float(np.max(hi - lo)) + 1e-9
    ax.set(xlim=(c[0] - r, c[0] + r), ylim=(c[1] - r, c[1] + r), zlim=(c[2] - r, c[2] + r),
           xticklabels=[], yticklabels=[], zticklabels=[])


fig = Figure(figsize=(9.0, 4.2))
ax = fig.add_subplot(1, 2, 1, projection="3d")
ax.plot(*ref.T, color="0.75", lw=0.8, ls="--", label="the helix at the same L")
draw(ax, np.arange(touching.n_edges))
ax.set_title(f"L = {points[-1].param:.3f}: the rod touching itself")
ax.legend(loc="upper left", fontsize=7)
ax2 = fig.add_subplot(1, 2, 2, projection="3d")
c = 0.5 * (x[1:] + x[:-1])[f > 0].mean(axis=0)
draw(ax2, np.flatnonzero(np.linalg.norm(0.5 * (x[1:] + x[:-1]) - c, axis=1) < 0.5))
ax2.set_title("the loop next to the clamp at s = L")
fig.colorbar(ScalarMappable(norm, inferno_r), ax=[ax, ax2], shrink=0.6,
             label="|contact force| on an edge")
save_and_show(fig, out_dir("helix_self_contact") / "touching.png")

# %% [markdown]
# ## The path: energy and the smallest gap against L

# %%
Ls = np.array([r["L"] for r in rows])
fig = Figure(figsize=(8.0, 3.4))
ax = fig.add_subplot(1, 2, 1)
e = np.array([r["energy"] for r in rows])
m = np.array([r["morse"] for r in rows])
for idx, colour in ((0, "tab:blue"), (1, "tab:red")):
    sel = m == idx
    ax.plot(Ls[sel], e[sel], ".", ms=3, color=colour, label=f"Morse index {idx}")
ax.axvline(L_star, color="r", ls="--", lw=0.8, label="L* (helix)")
ax.axvline(fold["value"], color="g", ls=":", lw=0.8, label="fold")
ax.axvline(rows[first]["L"], color="k", ls="-.", lw=0.8, label="first contact")
ax.set_xlabel("rod length L")
ax.set_ylabel("energy")
ax.legend(fontsize=7)
ax = fig.add_subplot(1, 2, 2)
ax.semilogy(Ls, [r["min_gap"] for r in rows], ".-", ms=3)
ax.axhline(rod.meta["contact"]["width"] / rod.meta["contact"]["radius"], color="0.5", lw=0.8,
           ls="--", label="barrier width ĝ/a")
ax.set_xlabel("rod length L")
ax.set_ylabel("min_gap / a")
ax.legend(fontsize=7)
save_and_show(fig, out_dir("helix_self_contact") / "path.png")

# %% [markdown]
# `min_gap` is over every pair of edges not excluded (closer than πa along the rod), so far
# from contact it is set by neighbours a few edges apart, whose distance shrinks with the edge
# length L/N: each tooth is the nearest such pair entering the exclusion. In contact it sits
# just below the barrier width and never reaches 0.
#
# ## The files for ParaView

# %%
out = out_dir("helix_self_contact")
for path in write_vtk(touching, out / "touching", boundary=family(points[-1].param, N)[1],
                      tube_radius=0.05, field_data={"rod_length": points[-1].param}):
    print("wrote", path)
entries = []
stride = -(-len(points) // 60)  # at most about 60 frames
for k in sorted({*range(0, len(points), stride), len(points) - 1}):
    p = points[k]
    write_vtk(p.rod, out / "path" / f"point_{k:04d}", boundary=family(p.param, N)[1],
              tube_radius=0.05, field_data={"rod_length": p.param})
    entries.append((float(k), f"path/point_{k:04d}/tube.vtu"))
print("wrote", write_collection(out / "path.pvd", entries))
print("wrote", atomic_write_json(out / "path.json", {
    "critical_length": L_star, "fold": fold["value"], "edges": N, "contact_radius": 0.05,
    "points": rows}))
