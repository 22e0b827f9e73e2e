# %% [markdown]
# # Relax a Lancret helix and compare it with the closed form
#
# The paper's conical helix (B = 1 + 0.007 s), clamped at the closed form at both ends,
# relaxed by Newton from a 5 % perturbed start. It is a saddle of the energy, so Newton (not
# energy descent) finds it.

# %%
from _common import out_dir, save_and_show, size

import derod

scene = derod.load_scene("fig1b", {"rod.edges": size(1000, 200), "start.perturbation": 0.05})
su = derod.setup(scene)
result = derod.relax(su.start, su.boundary)
print(result)

# %%
comparison = derod.compare(result.rod, su.helix, su.boundary)
for key, value in comparison.errors.items():
    print(f"{key:>14}: {value if value is None else f'{value:.3e}'}")
sp = derod.spectrum(result.rod, su.boundary, k=4)
print("lowest eigenvalues", sp.eigenvalues, "Morse index", sp.morse_index)

# %%
out = out_dir("lancret")
print("wrote", derod.write_vtk(result.rod, out, su.helix, su.boundary))

# %%
fig = derod.plot_rod(result.rod, "curvature_error", su.helix, su.boundary, title=scene.title)
save_and_show(fig, out / "curvature_error.png")
