"""PNG pictures of a rod: a tube coloured by a node field, drawn with matplotlib (Agg).

Uses :class:`matplotlib.figure.Figure` with a :class:`~matplotlib.backends.backend_agg.
FigureCanvasAgg` directly, so no pyplot state and no GUI backend are involved.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from derod.output.files import atomic_write
from derod.output.vtk import tube_geometry, tube_triangles

if TYPE_CHECKING:
    from mpl_toolkits.mplot3d.axes3d import Axes3D

__all__ = ["render_tube_png"]


def _default_radius(x: np.ndarray) -> float:
    """1% of the rod length, but at most 2% of the bounding-box diagonal (for long coils)."""
    length = float(np.sum(np.linalg.norm(np.diff(x, axis=0), axis=1)))
    diag = float(np.linalg.norm(np.ptp(x, axis=0)))
    r = min(0.01 * length, 0.02 * diag) if diag > 0 else 0.01 * length
    return r if r > 0 else 1.0


def render_tube_png(
    path: str | os.PathLike[str],
    x: ArrayLike,
    d1: ArrayLike,
    field: ArrayLike,
    field_name: str,
    radius: float | ArrayLike | None = None,
    title: str | None = None,
    cmap: str = "viridis",
    overlay: ArrayLike | None = None,
    elev: float = 20.0,
    azim: float = -60.0,
    n_sides: int = 16,
    dpi: int = 120,
    max_rings: int = 1200,
) -> Path:
    """Render the rod as a shaded tube coloured by ``field`` and write a PNG atomically.

    ``x`` ``(N+1, 3)`` nodes, ``d1`` ``(N, 3)`` directors (they orient the rings, see
    `tube_geometry`), ``field`` ``(N+1,)`` node values; each triangle gets the
    mean of its vertices' values (NaN values are drawn grey). ``radius``: float or ``(N+1,)``;
    default 1% of the rod length capped at 2% of the bounding-box diagonal. ``overlay`` is an
    optional ``(m, 3)`` polyline (e.g. the closed-form solution) drawn as a thin black line.
    ``elev``/``azim`` are the view angles in degrees. Axes have equal scale; the colour bar is
    labelled ``field_name``. ``n_sides`` points per ring; rods with more than ``max_rings`` nodes
    are subsampled evenly (both ends kept) for the picture: 1000 edges × 16 sides (32k
    triangles) take about 0.6 s. ``dpi`` sets the resolution of the 8×6 in figure. Returns the
    path.
    """
    from matplotlib import colormaps
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import LightSource, Normalize
    from matplotlib.figure import Figure
    from matplotlib.ticker import MaxNLocator
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    pts = np.asarray(x, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3 or pts.shape[0] < 2:
        raise ValueError(f"nodes x must have shape (N+1, 3) with N >= 1, got {pts.shape}")
    n_nodes = pts.shape[0]
    values = np.asarray(field, dtype=np.float64)
    if values.shape != (n_nodes,):
        raise ValueError(f"field '{field_name}' must have shape ({n_nodes},), got {values.shape}")
    r = _default_radius(pts) if radius is None else radius
    r_nodes = np.broadcast_to(np.asarray(r, dtype=np.float64), (n_nodes,))
    points, tris = tube_geometry(pts, d1, r_nodes, n_sides=n_sides, caps=True)
    n_sides = int(n_sides)

    # vertex values: rings repeat the node values, the two cap centers the end values
    vertex_values = np.concatenate([np.repeat(values, n_sides), values[:1], values[-1:]])
    if n_nodes > max(int(max_rings), 2):
        keep = np.unique(
            np.linspace(0, n_nodes - 1, max(int(max_rings), 2)).round().astype(np.int64)
        )
        tris = tube_triangles(n_sides, keep, n_nodes, caps=True)
    faces = points[tris]  # (T, 3, 3)
    with np.errstate(invalid="ignore"):
        face_values = vertex_values[tris].mean(axis=1)

    finite = face_values[np.isfinite(face_values)]
    vmin, vmax = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
    if vmax <= vmin:
        pad = 0.5 * abs(vmin) if vmin != 0.0 else 0.5
        vmin, vmax = vmin - pad, vmax + pad
    norm = Normalize(vmin=vmin, vmax=vmax)
    colormap = colormaps[cmap].with_extremes(bad="0.6")
    face_colors = colormap(norm(np.ma.masked_invalid(face_values)))

    fig = Figure(figsize=(8.0, 6.0), dpi=dpi)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(projection="3d")
    poly = Poly3DCollection(
        faces,
        facecolors=face_colors,
        linewidths=0.0,
        shade=True,
        lightsource=LightSource(azdeg=225.0, altdeg=45.0),
        antialiased=False,
    )
    ax.add_collection3d(poly)

    extent_pts = points
    if overlay is not None:
        line = np.asarray(overlay, dtype=np.float64)
        if line.ndim != 2 or line.shape[1] != 3 or line.shape[0] < 2:
            raise ValueError(f"overlay must have shape (m, 3) with m >= 2, got {line.shape}")
        ax.plot(line[:, 0], line[:, 1], line[:, 2], color="black", linewidth=0.8, zorder=10)
        extent_pts = np.vstack([points, line])
    _set_equal_box(ax, extent_pts)
    ax.view_init(elev=elev, azim=azim)
    for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
        axis.set_major_locator(MaxNLocator(nbins=5))
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    ax.set_zlabel("z")
    if title:
        ax.set_title(title)
    mappable = ScalarMappable(norm=norm, cmap=colormap)
    mappable.set_array(finite)
    fig.colorbar(mappable, ax=ax, shrink=0.7, pad=0.1, label=field_name)

    return atomic_write(
        path, lambda tmp: fig.savefig(tmp, format="png", dpi=dpi, bbox_inches="tight")
    )


def _set_equal_box(ax: Axes3D, pts: np.ndarray) -> None:
    """Axis limits around ``pts`` with equal scale on x, y, z (flat directions padded)."""
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    span = hi - lo
    floor = max(float(span.max()) * 0.15, 1e-12)
    span = np.maximum(span, floor)
    center = 0.5 * (lo + hi)
    ax.set_xlim(center[0] - span[0] / 2, center[0] + span[0] / 2)
    ax.set_ylim(center[1] - span[1] / 2, center[1] + span[1] / 2)
    ax.set_zlim(center[2] - span[2] / 2, center[2] + span[2] / 2)
    ax.set_box_aspect(tuple(float(s) for s in span))
