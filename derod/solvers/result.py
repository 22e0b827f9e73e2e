"""What every solver returns: a frozen result with a status from one table of messages, and
the one vocabulary of outcomes that every writer uses.

A solver's :class:`Status` says how it stopped. The *outcome* of a result is one of
:data:`OUTCOMES`; it is decided here, by :attr:`RelaxResult.accepted`, and nowhere else:
``report.json``, ``state.npz``, ``stability.json``, sweep records and ``derod show`` all take
the word from :attr:`RelaxResult.outcome`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np

from derod.model.rod import Rod

#: outcome word -> meaning (documented in the README's "Exit statuses and outcomes")
OUTCOMES: dict[str, str] = {
    "converged": "an accepted equilibrium: the residual is below tol, or within "
                 "ROUNDOFF_FACTOR of the round-off floor",
    "failed": "no equilibrium was reached; the rod is the last finite state",
    "interrupted": "stopped by a signal; the rod is the last state and can be resumed",
}
#: a residual within this factor of the round-off floor is as converged as the rod allows
ROUNDOFF_FACTOR = 10.0


class Status(IntEnum):
    """Outcome of a relaxation; ``SUCCESS`` is the only converged status."""

    SUCCESS = 0
    MAX_ITER = 1
    NOT_FINITE = 2
    LINE_SEARCH = 3
    SINGULAR = 4
    INTERRUPTED = 5
    DYNAMICS_BLOWUP = 6


MESSAGES: dict[Status, str] = {
    Status.SUCCESS: "converged: the largest residual force is below tol",
    Status.MAX_ITER: "not converged: maximum number of iterations reached "
    "(raise max_iter, start from a smaller perturbation, or run `dynamics` first)",
    Status.NOT_FINITE: "failed: energy or forces became NaN or infinite; the rod returned is "
    "the last finite state (the start may be too far from an equilibrium: reduce the "
    "perturbation, use more edges)",
    Status.LINE_SEARCH: "failed: the line search found no decrease "
    "(the tolerance may be below round-off for this rod: raise tol; or start closer)",
    Status.SINGULAR: "failed: the Hessian is singular on the free unknowns "
    "(an unconstrained rigid motion? check the boundary conditions)",
    Status.INTERRUPTED: "interrupted by the user: the last state is kept; resume from it",
    Status.DYNAMICS_BLOWUP: "failed: a time step did not converge even after halving dt "
    "(smaller dt, more damping, or a smaller perturbation)",
}


@dataclass(frozen=True)
class RelaxResult:
    """Result of :func:`derod.relax` in the manner of ``scipy.optimize.OptimizeResult``.

    ``residual`` is the largest absolute generalized force on the free unknowns (scaled
    units); ``residual_relative`` the same divided by its value at the start.
    """

    rod: Rod
    method: str
    status: Status
    message: str
    iterations: int
    residual: float
    residual_relative: float
    residual_history: np.ndarray
    energy: float
    energy_parts: dict[str, float]
    wall_s: float
    n_evaluations: int
    positive_definite: bool | None = None  # Hessian on the free unknowns at the end (Cholesky)
    residual_floor: float = 0.0  # estimated round-off floor of the residual (see roundoff_floor)
    frames: list = field(default_factory=list)  # dynamics: (time, nodes, d1) snapshots
    energy_history: np.ndarray | None = None  # dynamics: (steps, 2) potential, kinetic

    @property
    def success(self) -> bool:
        return self.status == Status.SUCCESS

    @property
    def accepted(self) -> bool:
        """An equilibrium: converged to tol, or stopped within ``ROUNDOFF_FACTOR`` × the
        round-off floor (a finite state; never after an interrupt or a NaN)."""
        if self.success:
            return True
        if self.status in (Status.INTERRUPTED, Status.NOT_FINITE):
            return False
        return bool(np.isfinite(self.residual)
                    and self.residual <= ROUNDOFF_FACTOR * self.residual_floor)

    @property
    def outcome(self) -> str:
        """One of :data:`OUTCOMES`."""
        if self.accepted:
            return "converged"
        return "interrupted" if self.status == Status.INTERRUPTED else "failed"

    def __repr__(self) -> str:
        return (
            f"RelaxResult(method={self.method!r}, success={self.success}, "
            f"status={self.status.name}, iterations={self.iterations}, "
            f"residual={self.residual:.3e}, energy={self.energy:.12g})"
        )
