# %% [markdown]
# # When does a clamped circular helix lose stability?
#
# Sweep the length of the paper's circular helix (case a) at a fixed edge length, follow the
# lowest eigenvalues of the mass-weighted Hessian, and locate where the Morse index changes.
# `scene_family` turns the scene into a family value ↦ (rod, boundary); any function of that
# form, e.g. a rod built in Python, works the same.

# %%
import numpy as np
from _common import out_dir, save_and_show, size
from matplotlib.figure import Figure

import derod
from derod.scene.family import scene_family

scene = derod.load_scene("fig1a", {"rod.edges": size(400, 100), "rod.length": 40.0})
family = scene_family(scene, "rod.length")
lengths = np.linspace(20.0, 40.0, size(11, 5))
points = derod.stability_sweep(family, lengths, k=3)
crossings = derod.locate_crossings(family, points)
for c in crossings:
    print(f"Morse index {c.morse_before} -> {c.morse_after} at L = {c.value:.5f}")

# %%
fig = Figure(figsize=(5, 3.5))
ax = fig.add_subplot()
ax.plot([p.value for p in points], [p.eigenvalues[0] for p in points], "o-")
for c in crossings:
    ax.axvline(c.value, color="0.5", ls="--")
ax.axhline(0.0, color="k", lw=0.5)
ax.set_xlabel("rod length L")
ax.set_ylabel("lowest eigenvalue")
save_and_show(fig, out_dir("stability") / "lowest_eigenvalue.png")
