# %% [markdown]
# # Export to ParaView
#
# `derod.write_vtk` writes `rod.vtu` (the centerline with curvature, twist, the internal
# force per edge and moment per vertex), `tube.vtu` (a tube with active normals: smooth in
# ParaView with no filter) and `closed_form.vtu`. Open them in ParaView and colour by any
# field. `derod.plot_rod` draws the same tube with matplotlib (the picture in docs/).

# %%
from _common import out_dir, size

import derod
from derod.output.figures import save_figure

scene = derod.load_scene("fig1c", {"rod.edges": size(1000, 150)})
su = derod.setup(scene)
result = derod.relax(su.start, su.boundary)
out = out_dir("paraview")
for path in derod.write_vtk(result.rod, out, su.helix, su.boundary, tube_radius=0.3):
    print("wrote", path)

# %%
fig = derod.plot_rod(result.rod, "moment", su.helix, su.boundary, title=scene.title,
                     view=(25.0, -50.0), size=(7.0, 5.0))
print("wrote", save_figure(fig, out / "fig1c_moment.png", bbox_inches="tight"))
