"""What every solver returns: a frozen result with a status from one table of messages, and
the one vocabulary of outcomes that every writer uses.

A solver's :class:`Status` says how it stopped. The *outcome* of a result is one of
:data:`OUTCOMES`; it is decided here, by :attr:`RelaxResult.accepted`, and nowhere else:
``report.json``, ``state.npz``, ``stability.json``, sweep records and ``derod show`` all take
the word from :attr:`RelaxResult.outcome`.

The acceptance rule is one, :func:`accepted_state`: the residual is finite and at most
:data:`ACCEPT_FRACTION` of the rod's force scale, and either the solver met its tolerance
(``SUCCESS``) or it stopped (max_iter, line search, stagnation) within ``ROUNDOFF_FACTOR`` of
the round-off floor, the smallest residual the rod can resolve. Every result is built by
:meth:`derod.solvers.problem.Problem.result`, which gives an accepted state a message that
begins with "converged" and any other one that does not, so the outcome and the message
never disagree.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import IntEnum
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # the words above are read by modules that must not load Numba
    from derod.model.rod import Rod

#: the outcome words of one solve (:attr:`RelaxResult.outcome`)
CONVERGED, FAILED, INTERRUPTED = "converged", "failed", "interrupted"
#: outcome word -> meaning (documented in docs/outputs.md and docs/guide/command_line.md)
OUTCOMES: dict[str, str] = {
    CONVERGED: "an accepted equilibrium: the residual is below tol (or, with the default "
               "tol, at the round-off floor), and at most ACCEPT_FRACTION of the force scale",
    FAILED: "no equilibrium was reached; the rod is the last finite state",
    INTERRUPTED: "stopped by a signal (or by a solver callback); the rod is the last state "
                 "and can be resumed",
}
#: the further words of a study made of many solves: a continuation ends DONE (the range or
#: what was asked is covered), STOPPED (its point limit) or FAILED; a sweep case whose
#: computation raised is recorded as ERROR (its other records say CONVERGED or FAILED)
DONE, STOPPED, ERROR = "done", "stopped", "error"
STUDY_OUTCOMES: dict[str, str] = {
    DONE: "a continuation covered its range, or found what it was asked to find",
    STOPPED: "a continuation reached its point limit before the end of its range",
    FAILED: "a continuation could not go on (no equilibrium, a singular Hessian)",
    ERROR: "a sweep case raised an exception; the record's message says which",
}
#: a residual within this factor of the round-off floor is as converged as the rod allows
ROUNDOFF_FACTOR = 10.0
#: no state is accepted whose residual exceeds this fraction of the rod's force scale
#: (:func:`derod.solvers.problem.force_scale`: B/L² plus the loads), whatever tol or the
#: round-off floor: a rod too stiff or too finely divided to resolve in double precision fails
ACCEPT_FRACTION = 1e-2


def acceptable(residual: float, force_scale: float) -> bool:
    """The residual half of the acceptance rule: finite and ≤ ACCEPT_FRACTION · force_scale."""
    return bool(np.isfinite(residual) and residual <= ACCEPT_FRACTION * force_scale)


def accepted_state(status: Status, residual: float, floor: float, force_scale: float) -> bool:
    """The acceptance rule of every state derod calls an equilibrium (relax, stability, sweeps,
    continuation points): an acceptable residual (:func:`acceptable`), and the tolerance met
    or a stop at the round-off floor (``residual ≤ ROUNDOFF_FACTOR · floor``) of a rod whose
    floor is itself resolvable (``ROUNDOFF_FACTOR · floor`` acceptable: where it is not, the
    rod is too stiff or too finely divided for double precision, and a stop there is no
    equilibrium, however small its residual happens to be)."""
    if not acceptable(residual, force_scale):
        return False
    return status == Status.SUCCESS or (
        status in (Status.MAX_ITER, Status.LINE_SEARCH, Status.STAGNATED)
        and residual <= ROUNDOFF_FACTOR * floor
        and acceptable(ROUNDOFF_FACTOR * floor, force_scale))


class Status(IntEnum):
    """Outcome of a relaxation; ``SUCCESS`` is the only converged status."""

    SUCCESS = 0
    MAX_ITER = 1
    NOT_FINITE = 2
    LINE_SEARCH = 3
    SINGULAR = 4
    INTERRUPTED = 5
    DYNAMICS_BLOWUP = 6
    STAGNATED = 7  # no progress for a few iterations: stopped early instead of at max_iter
    STOPPED = 8  # the callback asked to stop (derod.solvers.callback)
    SELF_PASSAGE = 9  # the rod passed through itself on the way (derod.solvers.passage)


MESSAGES: dict[Status, str] = {
    Status.SUCCESS: "converged: the largest residual force is below tol",
    Status.MAX_ITER: "not converged: maximum number of iterations reached "
    "(raise max_iter, or start from a smaller perturbation)",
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
    Status.STAGNATED: "not converged: the residual stopped decreasing (see residual_history)",
    Status.STOPPED: "stopped by the callback: the last state is kept; resume from it",
    Status.SELF_PASSAGE: "failed: the solver reached an equilibrium only by passing the rod "
    "through itself",
}

# what to try next, per method and status (appended to the message of a failed run)
HINTS: dict[tuple[str, Status], str] = {
    ("newton", Status.MAX_ITER): "; try a smaller perturbation, more edges, or "
    "method = \"minimize\" if a stable state is wanted",
    ("newton", Status.STAGNATED): "; the start is probably not in the basin of an equilibrium "
    "that Newton can reach: start from a smaller perturbation, use more edges, or use "
    "method = \"minimize\" (stable states) or \"dynamics\"",
    ("minimize", Status.MAX_ITER): "; or run `dynamics` first and resume from its state",
    ("minimize", Status.STAGNATED): "; the energy is flat here: run `dynamics` first, or "
    "`newton` if the state sought may be unstable",
    ("dynamics", Status.MAX_ITER): "; the rod is still moving: raise max_iter or dt, or resume "
    "from this state with method = \"newton\"",
    ("dynamics", Status.STAGNATED): "; the motion has stalled away from equilibrium: resume "
    "from this state with method = \"newton\"",
}


def message_for(status: Status, method: str) -> str:
    """The message of ``status`` with the hint for ``method`` (if any)."""
    return MESSAGES[status] + HINTS.get((method, status), "")


@dataclass(frozen=True)
class RelaxResult:
    """Result of :func:`derod.relax` in the manner of ``scipy.optimize.OptimizeResult``.

    ``residual`` is the largest absolute generalized force on the free unknowns (scaled
    units); ``residual_relative`` the same divided by its value at the start. ``tol`` is the
    tolerance that was applied; ``limited_by == "round-off"`` marks a run that converged at
    the round-off floor ``residual_floor`` of the rod (see :func:`derod.solvers.problem.
    resolve_tol`). ``min_distance`` / ``self_intersecting``: see :mod:`derod.solvers.contact`.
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
    frames: list = field(default_factory=list)  # dynamics: (time, Rod) snapshots
    energy_history: np.ndarray | None = None  # dynamics: (steps, 2) potential, kinetic
    tol: float = float("nan")  # the residual tolerance applied (absolute, scaled units)
    limited_by: str | None = None  # "round-off": converged at the round-off floor, not at tol
    min_distance: float = float("nan")  # smallest distance between non-neighbouring edges
    contact_radius: float = float("nan")  # threshold of self_intersecting (2 × section radius)
    self_intersecting: bool | None = None  # min_distance < contact_radius
    self_passages: int = 0  # times two edges passed through each other along the solve
    self_passages_net: int = 0  # their signed sum (≠ 0: status SELF_PASSAGE if it converged)
    start_equilibrium: dict | None = None  # dynamics: the equilibrium Newton finds at the start
    left_start_equilibrium: bool | None = None  # dynamics: ended away from start_equilibrium
    homotopy_stages: int = 0  # newton: stages of the homotopy fallback (0: plain Newton)
    strategy: str | None = None  # newton: which attempt found the result (see newton's doc)
    force_scale: float = float("inf")  # the rod's force scale (see ACCEPT_FRACTION)

    @property
    def success(self) -> bool:
        return self.status == Status.SUCCESS

    @property
    def accepted(self) -> bool:
        """An equilibrium by the one rule of every accepted state (:func:`accepted_state`)."""
        return accepted_state(self.status, self.residual, self.residual_floor, self.force_scale)

    @property
    def outcome(self) -> str:
        """One of :data:`OUTCOMES`."""
        if self.accepted:
            return CONVERGED
        return INTERRUPTED if self.status in (Status.INTERRUPTED, Status.STOPPED) else FAILED

    def __repr__(self) -> str:
        return (
            f"RelaxResult(method={self.method!r}, success={self.success}, "
            f"status={self.status.name}, iterations={self.iterations}, "
            f"residual={self.residual:.3e}, energy={self.energy:.12g})"
        )
