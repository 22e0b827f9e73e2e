"""Matplotlib figures (Agg canvas, no pyplot state), written atomically."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from derod.output.files import atomic_write


def save_figure(fig: Figure, path: Path, dpi: int = 110) -> Path:
    FigureCanvasAgg(fig)
    return atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=dpi, format="png"))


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
            ax.axvline(c["param"], color="C3", ls="--", lw=0.8)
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
