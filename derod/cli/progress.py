"""A tqdm progress bar fed by a solver callback (shown when stderr is a terminal), and the
word that the Numba kernels are being compiled (always, unless quiet).

The bar measures what a relaxation does: decades of the residual, from the first one down to
the run's tolerance (the resolved one, which every :class:`~derod.solvers.callback.Iterate`
carries; Newton gains decades faster and faster, so an ETA would mislead and is not shown);
the iteration count and the residual follow the bar.
"""

from __future__ import annotations

import contextlib
import math

from tqdm import tqdm

from derod.solvers.callback import Iterate

COMPILE_NOTICE = ("derod: compiling the Numba kernels (first run only, a minute or two; "
                  "cached afterwards) ...")


def kernels_cached() -> bool | None:
    """Whether the assembly kernel has an on-disk Numba cache entry (None: cannot tell)."""
    try:
        from pathlib import Path

        from derod.kernels.assemble import assemble

        return Path(assemble._cache._cache_file._index_path).exists()
    except Exception:  # noqa: BLE001 - numba internals, or JIT disabled: just don't say
        return None


class _Bar(tqdm):
    """tqdm with a ``{status}`` field after the bar (tqdm's ``{postfix}`` starts with ', ')."""

    status = ""

    @property
    def format_dict(self):
        d = super().format_dict
        d["status"] = self.status
        return d


def fraction_done(r0: float, res: float, tol: float | None) -> float:
    """Decades gained from r0 over the decades from r0 to tol, clipped to [0, 1] (0 if tol
    is unknown or r0 is already below it)."""
    if tol is None or not tol > 0 or not r0 > tol:
        return 1.0 if tol is not None and tol > 0 and res <= tol else 0.0
    frac = math.log10(r0 / max(res, 1e-300)) / math.log10(r0 / tol)
    return min(max(frac, 0.0), 1.0)


@contextlib.contextmanager
def progress_callback(desc: str, total: int, tol: float | None = None, disable: bool = False):
    """Yields a solver callback (:class:`~derod.solvers.callback.Iterate`) driving the bar;
    ``total`` is max_iter; ``tol``: the tolerance if the iterates do not carry it."""
    bar = _Bar(total=1.0, desc=desc, disable=True if disable else None, leave=False,
               dynamic_ncols=True, bar_format="{desc}: {percentage:3.0f}%|{bar}| {status}")
    first: list[float] = []

    def callback(iterate: Iterate) -> None:
        it, res = iterate.iteration, iterate.residual
        if not math.isfinite(res):
            return
        if not first:
            first.append(max(res, 1e-300))
        t = iterate.tol if iterate.tol is not None else tol
        bar.n = fraction_done(first[0], res, t)
        bar.status = (f"iteration {it}/{total}, residual {res:.2e}"
                      + (f" (tol {t:.1e})" if t else ""))
        bar.refresh()

    try:
        yield callback
    finally:
        bar.close()
