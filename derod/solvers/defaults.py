"""The solver defaults, written once: the keyword defaults of :func:`derod.relax` and its
methods, and the defaults of a scene's ``[solver]`` table (:mod:`derod.scene.schema`).

This module imports nothing, so that the scene schema and the CLI read it without loading
the solvers.
"""

from __future__ import annotations

#: the relative residual tolerance: max |free force| ≤ RTOL · force scale (with tol unset)
RTOL = 1e-9
#: newton: iterations without the residual or the step halving before it counts as stagnated
STALL_ITER = 8
#: the iteration limit of each method when max_iter is not given (dynamics: time steps)
MAX_ITER: dict[str, int] = {"newton": 100, "minimize": 200, "dynamics": 10_000}
#: dynamics: the time step, the viscous damping rate (1/time), the mass per unit length, and
#: the frame interval (0: no frames)
DT, DAMPING, DENSITY, FRAME_EVERY = 1.0, 1.0, 1.0, 0


def max_iter_for(method: str, max_iter: int | None = None) -> int:
    """``max_iter`` if given, else the default of ``method``."""
    if max_iter is not None:
        return max_iter
    try:
        return MAX_ITER[method]
    except KeyError:
        raise ValueError(f"method must be one of {sorted(MAX_ITER)}, got {method!r}") from None
