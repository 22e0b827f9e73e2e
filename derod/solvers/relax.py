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
    ``rot_inertia``, ``frame_every``, ``frame_sink``, ``adapt_dt``, ``dt_max``). The input rod
    is not changed.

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
    _check_arguments(rod, boundary, method, options)
    # a count given as None is the method's own default (a scene's unset solver.max_iter)
    options = {k: v for k, v in options.items() if not (k in _COUNTS and v is None)}
    fn = METHODS[method]
    log.info("relax: %s, %d edges%s", method, rod.n_edges, " (closed)" if rod.closed else "")
    result = fn(rod, boundary, **options)
    log.info("relax: %s after %d iterations, residual %.3g, %.3g s: %s", result.outcome,
             result.iterations, result.residual, result.wall_s, result.message)
    if result.rod.is_finite():
        return result
    return replace(result, rod=rod.copy(),
                   message=result.message + "; the final rod was not finite, so the rod returned "
                   "is the start of this run (the last finite state)")


#: options that are counts (int ≥ 0) and those that are real numbers
_COUNTS = ("max_iter", "stall_iter", "frame_every", "watchdog", "max_backtracks")
_REALS = ("tol", "rtol", "dt", "damping", "density", "rot_inertia", "dt_max")


def _check_arguments(rod, boundary, method, options: dict) -> None:
    """TypeError for an argument of the wrong type, ValueError for a bad value (before any
    computation): ``relax([...])`` named no argument, ``max_iter=1.5`` ran 2 iterations and
    ``max_iter=-3`` was accepted."""
    import numbers

    if not isinstance(rod, Rod):
        raise TypeError(f"rod must be a derod Rod, got {type(rod).__name__}")
    if not isinstance(boundary, Boundary):
        raise TypeError(f"boundary must be a derod Boundary, got {type(boundary).__name__}")
    if not isinstance(method, str) or method not in METHODS:
        raise ValueError(f"method must be one of {sorted(METHODS)}, got {method!r}")
    for name in _COUNTS:
        v = options.get(name)
        if v is None:
            continue
        if isinstance(v, bool) or not isinstance(v, numbers.Integral):
            raise TypeError(f"{name} must be an int, got {v!r}")
        if v < 0:
            raise ValueError(f"{name} must be >= 0, got {v}")
    sink = options.get("frame_sink")
    if sink is not None and not callable(sink):
        raise TypeError(f"frame_sink must be a function (time, rod), got {sink!r}")
    for name in _REALS:
        v = options.get(name)
        if v is not None and (isinstance(v, bool) or not isinstance(v, numbers.Real)):
            raise TypeError(f"{name} must be a real number, got {v!r}")
