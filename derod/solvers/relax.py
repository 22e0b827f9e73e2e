"""One entry point for all relaxation methods."""

from __future__ import annotations

from derod.model.boundary import Boundary
from derod.model.rod import Rod
from derod.solvers import METHODS, RelaxResult


def relax(rod: Rod, boundary: Boundary, method: str = "newton", **options) -> RelaxResult:
    """Relax ``rod`` under ``boundary`` with ``method`` in newton | minimize | dynamics.

    Options go to the method (``tol``, ``max_iter``, ``callback``; dynamics: ``dt``,
    ``damping``, ``density``, ``rot_inertia``, ``frame_every``). The input rod is not changed.
    """
    try:
        fn = METHODS[method]
    except KeyError:
        raise ValueError(f"method must be one of {sorted(METHODS)}, got {method!r}") from None
    return fn(rod, boundary, **options)
