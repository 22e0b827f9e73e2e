# %% [markdown]
# # Export to ParaView
#
# `derod.write_vtk` writes `rod.vtu` (the centerline with curvature, twist, the internal
# force per edge and moment per vertex), `rod.vtp` (the same centerline as one polyline:
# ParaView's Tube filter takes it directly), `tube.vtu` (a tube with active normals: smooth in
# ParaView with no filter) and `closed_form.vtu`. Open them in ParaView and colour by any
# field (docs/outputs.md lists them). `derod.plot_rod` draws the same tube with matplotlib.

# %%
from _common import out_dir, save_and_show, size

import derod

scene = derod.load_scene("fig1c", {"rod.edges": size(1000, 150)})
su = derod.setup(scene)
result = derod.relax(su.start, su.boundary)
out = out_dir("paraview")
for path in derod.write_vtk(result.rod, out, su.helix, su.boundary, tube_radius=0.3):
    print("wrote", path)

# %%
fig = derod.plot_rod(result.rod, "moment", su.helix, su.boundary, title=scene.title,
                     view=(25.0, -50.0), size=(7.0, 5.0))
save_and_show(fig, out / "fig1c_moment.png")
