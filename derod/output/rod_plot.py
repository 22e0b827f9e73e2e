"""A rod as a picture: :func:`plot_rod` draws the tube coloured by any field of
:func:`derod.output.rod_vtk.node_fields` (cell fields averaged to the nodes, vectors by their
magnitude), with the closed form drawn over it where there is one."""

from __future__ import annotations

import difflib

import numpy as np
from matplotlib.figure import Figure

from derod.errors import DerodError
from derod.model.boundary import Boundary
from derod.model.lancret import LancretHelix
from derod.model.rod import Rod
from derod.output.figures import tube_figure
from derod.output.rod_vtk import node_fields

_INV_LENGTH = "1/length, scaled units"
#: units of the known fields (for the colour-bar label)
UNITS = {
    "s": "arclength, scaled units",
    "curvature": _INV_LENGTH,
    "torsion": _INV_LENGTH,
    "twist": _INV_LENGTH,
    "B": "bending stiffness, scaled units",
    "C": "twisting stiffness, scaled units",
    "strain": "axial strain",
    "edge_length": "length, scaled units",
    "force": "|internal force|, scaled units",
    "moment": "|internal moment|, scaled units",
    "centerline_error": "|x - X(s)|, length, scaled units",
}
for _q in ("curvature", "torsion", "twist"):
    UNITS[f"{_q}_closed_form"] = _INV_LENGTH
    UNITS[f"{_q}_error"] = f"discrete - closed form, {_INV_LENGTH}"


def scalar_fields(rod: Rod, helix: LancretHelix | None = None,
                  boundary: Boundary | None = None) -> dict[str, np.ndarray]:
    """Node scalars (N+1,) by name: the scalar fields, and vector fields by magnitude (``d1``,
    ``d2`` as their x, y, z components ``d1_x`` …)."""
    out: dict[str, np.ndarray] = {}
    for k, v in node_fields(rod, helix, boundary).items():
        v = np.asarray(v)
        if v.ndim == 1:
            out[k] = v
        elif k in ("d1", "d2"):
            for c, name in enumerate("xyz"):
                out[f"{k}_{name}"] = v[:, c]
        elif not k.endswith("_magnitude"):
            out[k] = np.linalg.norm(v, axis=1)
    for k in [k for k in out if k.endswith("_magnitude")]:
        del out[k]  # the vector's own name stands for its magnitude
    return out


def plot_rod(rod: Rod, field: str = "B", helix: LancretHelix | None = None,
             boundary: Boundary | None = None, *, title: str | None = None,
             cmap: str = "viridis", view: tuple[float, float] = (20.0, -60.0),
             size: tuple[float, float] = (8.0, 6.0), dpi: int = 110,
             radius: float | None = None) -> Figure:
    """The rod as a shaded tube coloured by ``field``; a matplotlib ``Figure``.

    ``view`` is (elevation, azimuth) in degrees, ``size`` inches; ``radius`` the drawn tube
    radius (default: 1 % of the length, at most 2 % of the bounding box). Unknown fields raise
    :class:`~derod.errors.DerodError` listing the valid ones.
    """
    fields = scalar_fields(rod, helix, boundary)
    if field not in fields:
        close = difflib.get_close_matches(field, list(fields), n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise DerodError(f"unknown field {field!r}{hint}; valid fields: {', '.join(fields)}")
    overlay = None
    if helix is not None:
        overlay = helix.centerline(np.linspace(0.0, helix.length,
                                               max(4 * rod.n_edges, 400) + 1))
    d1, _ = rod.material_frame()
    label = f"{field} ({UNITS[field]})" if field in UNITS else field
    values = fields[field]
    if rod.closed:  # drawn as the open tube through x_0 … x_{N−1}, x_0 (capped at the seam)
        values = np.concatenate([values, values[:1]])
    return tube_figure(rod.edge_nodes(), d1, values, label, radius=radius, title=title,
                       cmap=cmap, overlay=overlay, elev=view[0], azim=view[1], dpi=dpi,
                       size=size)
