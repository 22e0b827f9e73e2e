"""One entry point for all relaxation methods."""

from __future__ import annotations

import logging
from dataclasses import replace

from derod.model.boundary import Boundary
from derod.model.rod import Rod
from derod.solvers import METHODS, RelaxResult

log = logging.getLogger(__name__)


def relax(rod: Rod, boundary: Boundary, method: str = "newton", **options) -> RelaxResult:
    """Relax ``rod`` under ``boundary`` with ``method`` in newton | minimize | dynamics.

    Options go to the method (``tol``, ``rtol``, ``max_iter``, ``callback``; newton:
    ``stall_iter``, ``homotopy``, ``descent``; dynamics: ``dt``, ``damping``, ``density``,
    ``rot_inertia``, ``frame_every``, ``adapt_dt``, ``dt_max``). The input rod is not changed.

    ``callback(iterate)`` is called at every iteration with a
    :class:`~derod.solvers.callback.Iterate` (method, iteration, residual, energy, the current
    rod, time for dynamics); returning a true value stops the run with status ``STOPPED``
    and the current state (see :mod:`derod.solvers.callback`).

    Tolerance: ``tol`` given is absolute (max |free generalized force|); ``tol`` None (the
    default) means max(rtol · force_scale, 10 × round-off floor), the same relative accuracy
    at every N that never asks for less than double precision can give; a run that converges
    at the floor has ``limited_by == "round-off"``. See
    :func:`derod.solvers.problem.resolve_tol`. Every result carries the self-contact check
    (``min_distance``, ``self_intersecting``; :mod:`derod.solvers.contact`).

    The rod of the result is always finite: the solvers return their last finite state, and
    where even that is not finite (a start that overflows) the start itself is returned, with
    a note in the message.
    """
    try:
        fn = METHODS[method]
    except KeyError:
        raise ValueError(f"method must be one of {sorted(METHODS)}, got {method!r}") from None
    log.info("relax: %s, %d edges%s", method, rod.n_edges, " (closed)" if rod.closed else "")
    result = fn(rod, boundary, **options)
    log.info("relax: %s after %d iterations, residual %.3g, %.3g s: %s", result.outcome,
             result.iterations, result.residual, result.wall_s, result.message)
    if result.rod.is_finite():
        return result
    return replace(result, rod=rod.copy(),
                   message=result.message + "; the final rod was not finite, so the rod returned "
                   "is the start of this run (the last finite state)")
