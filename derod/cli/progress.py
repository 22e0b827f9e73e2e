"""A tqdm progress bar fed by a solver callback (off when stderr is not a terminal)."""

from __future__ import annotations

import contextlib
import math

from tqdm import tqdm


@contextlib.contextmanager
def progress_callback(desc: str, total: int, tol: float, disable: bool = False):
    """Yields ``callback(iteration, residual)``; the bar shows log10 progress to tol."""
    bar = tqdm(total=total, desc=desc, unit="it", disable=True if disable else None,
               leave=False, dynamic_ncols=True)

    def callback(it: int, res: float) -> None:
        bar.n = it
        if math.isfinite(res):
            bar.set_postfix_str(f"residual {res:.2e} (tol {tol:.0e})", refresh=False)
        bar.refresh()

    try:
        yield callback
    finally:
        bar.close()
