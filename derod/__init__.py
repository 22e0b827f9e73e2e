"""derod: Numba-accelerated discrete elastic rods with exact Hessians."""

from __future__ import annotations

__version__ = "0.1.0"
