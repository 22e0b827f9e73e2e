"""Matplotlib figures (an Agg canvas, no pyplot state, no GUI backend), written atomically:
the one :func:`save_figure`, sweep and continuation plots, and a rod drawn as a shaded tube
coloured by a node field (:func:`render_tube_png`)."""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from numpy.typing import ArrayLike

from derod.output.files import atomic_write
from derod.output.vtk import tube_geometry, tube_triangles

if TYPE_CHECKING:
    from mpl_toolkits.mplot3d.axes3d import Axes3D


FIG_DPI = 110


def save_figure(fig: Figure, path: str | os.PathLike[str], dpi: int = FIG_DPI,
                **savefig) -> Path:
    """Write ``fig`` as a PNG atomically (:func:`derod.output.files.atomic_write`), cropped to
    everything drawn (``bbox_inches="tight"`` unless given): no label or colour bar is
    clipped, whatever the figure's layout."""
    if fig.canvas is None or not isinstance(fig.canvas, FigureCanvasAgg):
        FigureCanvasAgg(fig)
    savefig.setdefault("bbox_inches", "tight")
    savefig.setdefault("pad_inches", 0.05)
    return atomic_write(path, lambda tmp: fig.savefig(tmp, format="png", dpi=dpi, **savefig))


def plot_sweep(path: Path, param: str, points, crossings=(), title: str | None = None) -> Path:
    """Lowest eigenvalues against the swept parameter (symlog scale), critical values marked."""
    fig = Figure(figsize=(7.5, 4.5))
    ax = fig.add_subplot(1, 1, 1)
    x = np.array([p.value for p in points])
    ev = np.array([p.eigenvalues for p in points])
    for j in range(ev.shape[1]):
        ax.plot(x, ev[:, j], "o-" if j == 0 else ".-", ms=4 if j == 0 else 3,
                lw=1.6 if j == 0 else 0.8, label=f"λ{j + 1}")
    ax.axhline(0.0, color="k", lw=0.8)
    for c in crossings:
        ax.axvline(c.value, color="C3", ls="--", lw=0.9)
        ax.annotate(f"{c.value:.4g}", (c.value, 0), xytext=(4, 8), textcoords="offset points",
                    color="C3", fontsize=8)
    nz = np.abs(ev[np.abs(ev) > 0])
    lin = max(float(nz.min()), 1e-3 * float(nz.max())) if nz.size else 1e-12
    ax.set_yscale("symlog", linthresh=max(lin, 1e-12))
    ax.set_xlabel(param)
    ax.set_ylabel("lowest eigenvalues (mass-weighted)")
    ax.set_title(title or "stability sweep", fontsize=10)
    ax.legend(fontsize=8, ncol=2)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    return save_figure(fig, path)


def plot_continuation(path: Path, param: str, points, displacement, critical=(),
                      title: str | None = None) -> Path:
    """Lowest eigenvalue and largest displacement along a continuation, by branch."""
    fig = Figure(figsize=(7.5, 5.5))
    ax1 = fig.add_subplot(2, 1, 1)
    ax2 = fig.add_subplot(2, 1, 2, sharex=ax1)
    x = np.array([p.param for p in points])
    lam = np.array([p.eigenvalues[0] for p in points])
    br = np.array([p.branch for p in points])
    disp = np.asarray(displacement)
    for b in np.unique(br):
        m = br == b
        label = "starting branch" if b == 0 else "after branch switching"
        ax1.plot(x[m], lam[m], "o-", ms=3, label=label)
        ax2.plot(x[m], disp[m], "o-", ms=3, label=label)
    for c in critical:
        for ax in (ax1, ax2):
            ax.axvline(c["value"], color="C3", ls="--", lw=0.8)
    ax1.axhline(0, color="k", lw=0.8)
    ax1.set_yscale("symlog", linthresh=max(1e-9, 1e-4 * float(np.max(np.abs(lam)))))
    ax1.set_ylabel("lowest eigenvalue")
    ax2.set_ylabel("max |x − x_start|")
    ax2.set_xlabel(param)
    ax1.legend(fontsize=8)
    ax1.set_title(title or "continuation", fontsize=10)
    for ax in (ax1, ax2):
        ax.grid(alpha=0.3)
    fig.tight_layout()
    return save_figure(fig, path)


def _default_radius(x: np.ndarray) -> float:
    """1% of the rod length, but at most 2% of the bounding-box diagonal (for long coils)."""
    length = float(np.sum(np.linalg.norm(np.diff(x, axis=0), axis=1)))
    diag = float(np.linalg.norm(np.ptp(x, axis=0)))
    r = min(0.01 * length, 0.02 * diag) if diag > 0 else 0.01 * length
    return r if r > 0 else 1.0


def tube_figure(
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
    size: tuple[float, float] = (8.0, 6.0),
) -> Figure:
    """The rod as a shaded tube coloured by ``field``, on a matplotlib ``Figure``.

    ``x`` ``(N+1, 3)`` nodes, ``d1`` ``(N, 3)`` directors (they orient the rings, see
    `tube_geometry`), ``field`` ``(N+1,)`` node values; each triangle gets the
    mean of its vertices' values (NaN values are drawn grey). ``radius``: float or ``(N+1,)``;
    default 1% of the rod length capped at 2% of the bounding-box diagonal. ``overlay`` is an
    optional ``(m, 3)`` polyline (e.g. the closed-form solution) drawn as a thin black line.
    ``elev``/``azim`` are the view angles in degrees. Axes have equal scale; the colour bar is
    labelled ``field_name``. ``n_sides`` points per ring; rods with more than ``max_rings`` nodes
    are subsampled evenly (both ends kept) for the picture: 1000 edges × 16 sides (32k
    triangles) take about 0.6 s. ``size`` is the figure size in inches, ``dpi`` its resolution.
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

    fig = Figure(figsize=size, dpi=dpi)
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

    return fig


def render_tube_png(path: str | os.PathLike[str], x: ArrayLike, d1: ArrayLike,
                    field: ArrayLike, field_name: str, dpi: int = 120, **options) -> Path:
    """:func:`tube_figure` written as a PNG atomically; the path."""
    fig = tube_figure(x, d1, field, field_name, dpi=dpi, **options)
    return save_figure(fig, path, dpi=dpi)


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
