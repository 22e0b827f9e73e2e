"""A tqdm progress bar fed by a solver callback (off when stderr is not a terminal).

The bar measures what a relaxation does: decades of the residual, from the first one down to
``tol`` (Newton gains them faster and faster, so an ETA would mislead and is not shown); the
iteration count and the residual are in its postfix. Before the first iteration, a line says
when the Numba kernels are being compiled (the first run only; they are cached afterwards).
"""

from __future__ import annotations

import contextlib
import math
import sys

from tqdm import tqdm

from derod.solvers.callback import Iterate


def kernels_cached() -> bool | None:
    """Whether the assembly kernel has an on-disk Numba cache entry (None: cannot tell)."""
    try:
        from pathlib import Path

        from derod.kernels.assemble import assemble

        return Path(assemble._cache._cache_file._index_path).exists()
    except Exception:  # noqa: BLE001 - numba internals, or JIT disabled: just don't say
        return None


@contextlib.contextmanager
def progress_callback(desc: str, total: int, tol: float | None, disable: bool = False):
    """Yields a solver callback (:class:`~derod.solvers.callback.Iterate`) driving the bar;
    ``total`` is max_iter."""
    bar = tqdm(total=1.0, desc=desc, disable=True if disable else None, leave=False,
               dynamic_ncols=True,
               bar_format="{desc}: {percentage:3.0f}%|{bar}| {postfix}")
    if not bar.disable and kernels_cached() is False:
        print("derod: compiling the Numba kernels (first run only; cached afterwards) ...",
              file=sys.stderr, flush=True)
    first: list[float] = []

    def callback(iterate: Iterate) -> None:
        it, res = iterate.iteration, iterate.residual
        if not math.isfinite(res):
            return
        if not first:
            first.append(max(res, 1e-300))
        r0 = first[0]
        if tol is not None and tol > 0 and r0 > tol:
            frac = math.log10(r0 / max(res, 1e-300)) / math.log10(r0 / tol)
            bar.n = min(max(frac, 0.0), 1.0)
        bar.set_postfix_str(f"iteration {it}/{total}, residual {res:.2e}"
                            + (f" (tol {tol:.0e})" if tol else ""), refresh=False)
        bar.refresh()

    try:
        yield callback
    finally:
        bar.close()
