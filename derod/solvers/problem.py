"""A rod under boundary conditions, seen by the solvers through its free unknowns."""

from __future__ import annotations

import time

import numpy as np

from derod.energy.banded import cholesky_solve, lu_solve, reduce_band, shift_band
from derod.energy.rod_energy import Evaluation, RodEnergy
from derod.model.boundary import Boundary, clamp_edge, place_clamp
from derod.model.rod import Rod
from derod.solvers.result import MESSAGES, ROUNDOFF_FACTOR, RelaxResult, Status


def apply_end_rotations(rod: Rod, boundary: Boundary) -> Rod:
    """A copy of ``rod`` with the clamps' prescribed positions, orientations and rotations.

    Positions and orientations are absolute (applying them twice changes nothing). The
    rotation about the tangent is relative: the rotation already applied is kept in
    ``rod.meta["applied_rotation"]`` so that a rod resumed from a result is not rotated twice.
    The interior angles get a linear ramp between the two end rotations as a better initial
    guess.
    """
    out = rod.copy()
    done = out.meta.get("applied_rotation", (0.0, 0.0))
    n = out.n_edges
    for side, end, k in (("start", boundary.start, 0), ("end", boundary.end, 1)):
        if end.kind == "clamp" and (end.position is not None or end.orientation is not None):
            j = clamp_edge(n, side)[2]
            out.theta[j] -= done[k]  # the orientation is that of the unrotated clamp
            place_clamp(out, side, end.position, end.rotation_matrix)
            out.theta[j] += done[k]
    want = (boundary.start.rotation, boundary.end.rotation)
    d0, d1 = want[0] - done[0], want[1] - done[1]
    if d0 or d1:
        out.theta += d0 + (d1 - d0) * np.arange(n) / max(n - 1, 1)
        out.meta["applied_rotation"] = want
    return out


class Problem:
    """Working copy of a rod, its energy, and the range of free unknowns q[lo:hi]."""

    def __init__(self, rod: Rod, boundary: Boundary):
        self.rod = apply_end_rotations(rod, boundary)
        self.boundary = boundary
        self.energy = RodEnergy(self.rod, boundary)
        self.lo, self.hi = boundary.free_range(self.rod.n_edges)
        self.n_evaluations = 0
        self.t0 = time.perf_counter()
        self.last_finite = self.rod.copy()  # returned instead of a state that became NaN/inf

    def keep_finite(self) -> None:
        """Remember the current state as the last finite one."""
        self.last_finite = self.rod.copy()

    def restore_finite(self) -> None:
        """Make the last finite state the working rod (after NaN/inf)."""
        self.rod = self.last_finite.copy()
        self.energy.rod = self.rod

    def evaluate(self, q: np.ndarray, want: int) -> Evaluation:
        self.n_evaluations += 1
        return self.energy.evaluate(q, want)

    def free(self, v: np.ndarray) -> np.ndarray:
        return v[self.lo : self.hi]

    def residual(self, ev: Evaluation) -> float:
        g = self.free(ev.grad)
        return float(np.max(np.abs(g))) if g.size else 0.0

    def reduced_hessian(self, ev: Evaluation) -> np.ndarray:
        return reduce_band(ev.hband, self.lo, self.hi)

    def newton_direction(self, ev: Evaluation) -> tuple[np.ndarray | None, bool]:
        """Solve H d = −g on the free unknowns; (d, positive definite). d None: singular."""
        H = self.reduced_hessian(ev)
        g = self.free(ev.grad)
        d = cholesky_solve(H, -g)
        if d is not None:
            return d, True
        d = lu_solve(H, -g)
        if d is None:
            # exactly singular (e.g. a symmetric zero mode): a tiny Levenberg shift
            scale = max(float(np.max(np.abs(H[-1]))), 1e-300)
            d = lu_solve(shift_band(H, 1e-12 * scale), -g)
        return d, False

    def step(self, q: np.ndarray, d: np.ndarray, alpha: float) -> np.ndarray:
        out = q.copy()
        out[self.lo : self.hi] += alpha * d
        return out

    def result(self, method: str, status: Status, residuals: list[float], ev: Evaluation,
               iterations: int, positive_definite: bool | None = None, **extra) -> RelaxResult:
        res = residuals[-1] if residuals else float("nan")
        r0 = residuals[0] if residuals else float("nan")
        floor = roundoff_floor(self.rod)
        message = MESSAGES[status]
        if status in (Status.MAX_ITER, Status.LINE_SEARCH) and res <= ROUNDOFF_FACTOR * floor:
            message += (f"; the residual {res:.2e} has reached the round-off floor (about "
                        f"{floor:.1e}) of this rod: a smaller tol cannot be met, raise it")
        return RelaxResult(
            rod=self.rod, method=method, status=status, message=message,
            residual_floor=floor,
            iterations=iterations, residual=res,
            residual_relative=(res / r0 if r0 > 0 else 0.0) if np.isfinite(r0) else float("nan"),
            residual_history=np.asarray(residuals), energy=float(ev.energy),
            energy_parts={"bend": float(ev.bend), "twist": float(ev.twist),
                          "stretch": float(ev.stretch), "load": float(ev.work),
                          "total": float(ev.energy)},
            wall_s=time.perf_counter() - self.t0, n_evaluations=self.n_evaluations,
            positive_definite=positive_definite, **extra,
        )


def roundoff_floor(rod: Rod) -> float:
    """Estimated smallest reachable residual: node coordinates are stored to one ulp of
    max |x|, and an ulp moves the forces by about ulp · (EA/|ē| + B/|ē|³)."""
    ulp = float(np.spacing(np.max(np.abs(rod.nodes))))
    le = rod.rest_lengths
    return 2.0 * ulp * float(np.max(rod.EA / le + rod.B / le**3))


def finite(ev: Evaluation) -> bool:
    return bool(np.isfinite(ev.energy) and (ev.grad is None or np.isfinite(ev.grad).all()))
