# %% [markdown]
# # Twisting a clamped rod until it buckles: continuation and branch switching
#
# A straight rod clamped at both ends is twisted by rotating one end. It buckles at
# M3 L / B = 8.9868 (tan(μ/2) = μ/2, docs/physics.md §6); with L = B = C = 1 the moment is
# M3 = C Φ / L, so at an end rotation Φ = 8.9868. Pseudo-arclength continuation follows the
# straight branch, detects the critical point, switches to the buckled branch and follows it.

# %%
import numpy as np
from _common import out_dir, save_and_show, size
from matplotlib.figure import Figure

import derod

rod = derod.Rod.straight(1.0, size(100, 40), B=1.0, C=1.0)
boundary = derod.Boundary.clamped()
branch = derod.continue_branch(rod, boundary, "end_rotation", 0.0, 11.0, k=3)
print(branch)
for c in branch.critical:
    print(f"critical end rotation ≈ {c['value']:.4f} (Morse {c['morse_before']} → "
          f"{c['morse_after']}); continuum 8.9868")

# %%
x0 = rod.nodes
fig = Figure(figsize=(5, 3.5))
ax = fig.add_subplot()
for b in sorted({p.branch for p in branch.points}):
    pts = [p for p in branch.points if p.branch == b]
    ax.plot([p.param for p in pts],
            [np.max(np.linalg.norm(p.rod.nodes - x0, axis=1)) for p in pts], ".-",
            label=f"branch {b}")
ax.set_xlabel("end rotation Φ (rad)")
ax.set_ylabel("max displacement")
ax.legend()
save_and_show(fig, out_dir("continuation") / "branches.png")
