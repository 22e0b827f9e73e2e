"""Shared by the example scripts: where they write, and how big they run.

``DEROD_EXAMPLES_OUT`` (default ``results/examples``) is the output folder;
``DEROD_EXAMPLES_SMALL=1`` runs every example at a reduced size (the tests do).
"""

from __future__ import annotations

import os
from pathlib import Path

SMALL = os.environ.get("DEROD_EXAMPLES_SMALL", "0") not in ("", "0")


def out_dir(name: str) -> Path:
    """A fresh folder for one example's files."""
    d = Path(os.environ.get("DEROD_EXAMPLES_OUT", "results/examples")) / name
    d.mkdir(parents=True, exist_ok=True)
    return d


def size(full: int, small: int) -> int:
    return small if SMALL else full
