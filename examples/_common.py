"""Shared by the example scripts: where they write, how big they run, and how a figure is
saved and shown.

``DEROD_EXAMPLES_OUT`` (default ``results/examples`` under the current directory) is the
output folder; ``DEROD_EXAMPLES_SMALL=1`` runs every example at a reduced size (the tests do).
Opened as notebooks (jupytext percent format), :func:`save_and_show` also displays each figure
inline.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

from matplotlib.figure import Figure

SMALL = os.environ.get("DEROD_EXAMPLES_SMALL", "0") not in ("", "0")


def out_dir(name: str) -> Path:
    """A fresh folder for one example's files."""
    d = Path(os.environ.get("DEROD_EXAMPLES_OUT", "results/examples")) / name
    d.mkdir(parents=True, exist_ok=True)
    return d


def size(full: int, small: int) -> int:
    return small if SMALL else full


def save_and_show(fig: Figure, path: Path) -> Path:
    """Write ``fig`` as a PNG (labels never clipped: derod.output.figures.save_figure) and, in
    a notebook (an IPython kernel), display that PNG inline; the path."""
    from derod.output.figures import save_figure

    written = save_figure(fig, path)
    ipython = sys.modules.get("IPython")
    shell = ipython.get_ipython() if ipython is not None else None
    if shell is not None:  # a script run by python has no shell: nothing to show
        from IPython.display import Image, display

        display(Image(data=written.read_bytes(), format="png"))
    print("wrote", written)
    return written
