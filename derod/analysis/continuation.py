"""Pseudo-arclength continuation of equilibria in a load parameter, with branch switching.

Parameters (no closed form needed along the way): ``end_rotation`` — the rotation λ (rad) of a
clamped end about its tangent, which enters through the fixed angle θ^{N-1} = θ₀ + λ;
``end_force`` — a dead force λ·f̂ on the last node; ``end_displacement`` — the clamp at s = L
translated by λ·d̂ (``direction`` = d̂; displacement control, e.g. compression along −t);
``end_turn`` — the clamp at s = L turned by the angle λ (rad) about the axis ``direction``
through its end point (its nodes rotate about that point and its material frame with them;
about the tangent this is ``end_rotation``). For the moving clamps ∂g/∂λ = H_free,fixed ·
∂q_fixed/∂λ exactly: ∂x/∂λ = d̂ on both clamp nodes, or n̂ × (x − c) and ∂θ/∂λ = n̂·t (the
reference frame, refreshed at the current state, does not spin).
With free unknowns q (the fixed ones eliminated), the branch solves g(q, λ) = 0. Predictor: the
unit tangent τ of the branch in (q, λ) from H z = −∂g/∂λ, τ ∝ (z, 1); corrector: Newton on the
bordered system [H, ∂g/∂λ; τ_qᵀ, τ_λ] (δq, δλ) = −(g, τ·(y − y_pred)), solved by two banded
solves (Keller's block elimination), so folds in λ do not stop the branch. Each point gets its
Morse index; a change brackets a critical point. Branch switching: at the first point past a
critical one, the rod is pushed along the critical mode and relaxed by energy descent at fixed λ
(the trivial branch is unstable there), and continuation resumes on the new branch.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from derod.analysis.branch_corrector import branch_state, branch_tangent, corrector, phase_pins
from derod.analysis.branch_critical import LOCATE_TIGHTEN, locate_critical
from derod.analysis.branch_parameter import PARAMS, FamilyParameter, LoadParameter
from derod.analysis.spectrum import spectrum
from derod.model.boundary import Boundary
from derod.model.rod import Rod
from derod.solvers.defaults import RTOL
from derod.solvers.problem import resolve_tol, roundoff_floor
from derod.solvers.relax import relax
from derod.solvers.result import DONE, FAILED, ROUNDOFF_FACTOR, STOPPED

__all__ = ["PARAMS", "BranchPoint", "Continuation", "continue_branch"]


@dataclass(frozen=True)
class BranchPoint:
    param: float
    rod: Rod = field(repr=False)
    eigenvalues: np.ndarray  # on the complement of the symmetry zero modes
    morse_index: int  # negative directions on that complement
    residual: float
    branch: int  # 0: the starting branch, 1: after the switch
    neutral: int = 0  # zero modes from symmetry (the spectrum's nullity)
    tangent_param: float = float("nan")  # dλ/ds of the unit branch tangent (0 at a fold)


@dataclass(frozen=True)
class Continuation:
    param: str
    points: list[BranchPoint]
    # each: value (the critical λ), bracket, morse_before/after, index_change, multiplicity,
    # branch, kind ("fold"/"bifurcation"), resolved, reason, eigenvalue, arclength_tol
    critical: list[dict]
    status: str  # DONE, STOPPED or FAILED (derod.solvers.result.STUDY_OUTCOMES)
    message: str

    def __repr__(self) -> str:
        return (f"Continuation(param={self.param!r}, points={len(self.points)}, "
                f"critical={len(self.critical)}, status={self.status!r})")


def continue_branch(
    rod: Rod,
    boundary: Boundary,
    param: str,
    start: float,
    stop: float,
    ds: float | None = None,
    max_points: int = 400,
    tol: float | None = None,
    k: int = 3,
    direction: tuple[float, float, float] | None = None,
    switch: bool = True,
    callback: Callable[[BranchPoint], object] | None = None,
    rtol: float = RTOL,
    family=None,
    locate: bool = True,
    first_only: bool = False,
    steps: int = 40,
    ds_max: float | None = None,
) -> Continuation:
    """Follow equilibria of ``rod`` from λ = ``start`` towards ``stop``.

    ``param``: one of :data:`PARAMS`, or with ``family`` (a ``value, edges -> (rod,
    boundary)`` map, :mod:`derod.analysis.critical`) the family's parameter at the rod's
    number of edges (``param`` is then only its name). ``direction``: of the end force or
    displacement, or the turn axis; default along the end tangent t at the start (outward at
    s = L): force and displacement along −t, so a positive value compresses. ``tol``: absolute
    residual tolerance of every point; None: relative, as :func:`derod.solvers.relax.relax`
    (``rtol`` · force scale at that λ, never below the round-off floor). ``rod`` should be an
    equilibrium at λ = start (it is relaxed by Newton first). ``ds`` is the initial arclength
    step in (q, λ) (default: the step that moves λ by (stop − start)/``steps`` along the
    initial tangent); it adapts to the corrector, up to ``ds_max`` (default 4 times the initial
    step). Every change of the Morse index is located (``locate``) on the branch and classified
    (fold or bifurcation); ``first_only`` stops after the first. A phase condition (one held
    unknown per symmetry zero mode) removes neutral modes from the corrector. ``callback(p)``
    sees every accepted point; a true return value stops the walk there (status STOPPED).
    """
    if family is not None:
        loaded = FamilyParameter(family, rod.n_edges, param)
    else:
        loaded = LoadParameter(rod, boundary, param, direction)
    walk = _Walk(loaded, param, start, stop, tol, rtol, k, max_points, callback, locate,
                 first_only, switch)
    failure = walk.begin(rod, ds, steps, ds_max)
    if failure is not None:
        return Continuation(param, walk.points, walk.critical, FAILED, failure)
    while not walk.finished():
        step = walk.step_length()
        new = corrector(walk.r, walk.lam, walk.tau, step, loaded, walk.tol_at, walk.pins)
        if new is None:
            if not walk.shorten():
                break
        elif walk.advance(new, step):
            break
    return Continuation(param, walk.points, walk.critical, walk.status, walk.message)


class _Walk:
    """One continuation, step by step: the current point (``r``, ``lam``, its unit tangent
    ``tau``), the step ``ds``, the phase pins, the points and critical points so far, and,
    once it ends, its ``status`` and ``message``."""

    def __init__(self, loaded, param: str, start: float, stop: float, tol: float | None,
                 rtol: float, k: int, max_points: int, callback, locate: bool,
                 first_only: bool, switch: bool):
        self.loaded, self.param, self.start, self.stop = loaded, param, start, stop
        self.tol, self.rtol, self.kk, self.max_points = tol, rtol, max(k, 2), max_points
        self.callback, self.locate, self.first_only, self.switch = (callback, locate,
                                                                     first_only, switch)
        self.sign = 1.0 if stop >= start else -1.0
        self.points: list[BranchPoint] = []
        self.critical: list[dict] = []
        self.branch = 0
        self.switched = False
        self.probe: dict | None = None  # a step being redone shorter: step, retries, gave_up
        self.status, self.message = DONE, ""  # every way out of the walk says why
        self.stop_asked = False

    def tol_at(self, rr: Rod, ll: float) -> float:
        """The residual tolerance of a branch point at λ = ``ll``."""
        return resolve_tol(rr, self.loaded.boundary(ll), self.tol, self.rtol)[0]

    def tol_locate(self, rr: Rod, ll: float) -> float:
        """The tolerance of the points of a critical-point search: LOCATE_TIGHTEN times
        tighter, above round-off, never looser than a branch point's (whose tol obeys the
        acceptance rule)."""
        t = self.tol_at(rr, ll)
        return min(max(t / LOCATE_TIGHTEN, ROUNDOFF_FACTOR * roundoff_floor(rr)), t)

    def _end(self, status: str, message: str) -> bool:
        self.status, self.message = status, message
        return True

    def record(self, rr: Rod, ll: float, resid: float, tau_l: float, notify: bool = True):
        """Append the branch point (rr, ll) with its spectrum; the spectrum."""
        sp = spectrum(rr, self.loaded.boundary(ll), k=self.kk, vectors=True, warn=False)
        p = BranchPoint(float(ll), rr.copy(), sp.eigenvalues, sp.morse_index, resid,
                        self.branch, sp.nullity, float(tau_l))
        self.points.append(p)
        if notify and self.callback is not None:
            self.notify(p)
        return sp

    def begin(self, rod: Rod, ds: float | None, steps: int,
              ds_max: float | None = None) -> str | None:
        """The first point: ``rod`` relaxed by Newton at λ = start, its phase pins, tangent
        (towards stop) and initial step; None, or why there is none."""
        loaded, start = self.loaded, self.start
        r = rod.copy()
        loaded.apply(r, start)
        res = relax(r, loaded.boundary(start), "newton", tol=self.tol, rtol=self.rtol,
                    max_iter=60)
        if not res.accepted:
            return f"no equilibrium at the start: {res.message}"
        self.r, self.lam = res.rod, start
        self.pins = np.zeros(0, dtype=int)
        branch_state(self.r, start, loaded, self.pins)  # the frames refreshed at the start
        sp = spectrum(self.r, loaded.boundary(start), k=self.kk, vectors=True, warn=False)
        self.pins = phase_pins(sp)
        _, H, b, _ = branch_state(self.r, start, loaded, self.pins)
        tau = branch_tangent(H, b)
        if tau is None:
            return (f"singular Hessian at the start ({self.param} = {start:.6g}): the start "
                    "is a critical point; start slightly before or after it")
        self.tau = -tau if tau[-1] * self.sign < 0 else tau
        self.ds = abs(ds) if ds else abs(self.stop - start) / (
            steps * max(abs(self.tau[-1]), 1e-6))
        self.ds_max = abs(ds_max) if ds_max else 4.0 * self.ds
        self.sp = self.record(self.r, start, res.residual, self.tau[-1])
        return None

    def notify(self, p: BranchPoint) -> None:
        """The callback on a new point; a true return value stops the walk after it."""
        if self.callback(p):
            self.stop_asked = True

    def finished(self) -> bool:
        """Past stop, at the point limit, or stopped by the callback."""
        if self.stop_asked:
            return self._end(STOPPED, f"stopped by the callback at {self.param} = "
                                      f"{self.lam:.6g}")
        if (self.lam - self.stop) * self.sign >= 0:
            # the last step is aimed slightly past stop, so that it is reached
            self.message = (f"reached {self.param} = {self.lam:.8g}, past the end of the "
                            f"range {self.stop:g}")
            return True
        if len(self.points) >= self.max_points:
            return self._end(STOPPED, f"max_points={self.max_points} reached at {self.param} "
                                      f"= {self.lam:.6g}: raise max_points or the step ds")
        return False

    def step_length(self) -> float:
        """The next step: ds, shortened so as not to step far past stop."""
        step, t = self.ds, self.tau[-1]
        if t * self.sign > 0:
            step = min(self.ds, 1.05 * (self.stop - self.lam) / t) if t != 0 else self.ds
            step = max(step, 1e-3 * self.ds)
        return step

    def shorten(self) -> bool:
        """After a failed corrector: a shorter step (False: none left, the walk failed)."""
        probe = self.probe
        if probe is not None and not probe["gave_up"] and self.ds * 0.5 < probe["step"] / 64:
            # the shorter steps fail too: a bifurcation point, where the bordered system is
            # singular, not a jumped fold. Step over it as first tried.
            probe["gave_up"] = True
            self.ds = probe["step"]
            return True
        self.ds *= 0.5
        if self.ds < 1e-8 * abs(self.stop - self.start):
            self._end(FAILED, f"the corrector failed even with tiny steps at {self.param} = "
                              f"{self.lam:.6g} (residual tolerance "
                              f"{self.tol_at(self.r, self.lam):.2e}): set a larger tol or rtol")
            return False
        return True

    def advance(self, new: tuple, step: float) -> bool:
        """Take the corrected point ``new`` = (rod, λ, iterations) of a step of length
        ``step``: its tangent and spectrum, the critical point inside the step if the Morse
        index changed (the step redone shorter if it could not be located), the branch
        switch, the phase pins; then adapt ds. True: the walk ends here."""
        loaded = self.loaded
        r_new, lam_new, iters = new
        prev_sp, prev_pt = self.sp, self.points[-1]
        g, H, b, _ = branch_state(r_new, lam_new, loaded, self.pins)
        t_new = branch_tangent(H, b, self.tau)
        if t_new is None:
            return self._end(FAILED, f"singular Hessian at {self.param} = {lam_new:.6g}")
        self.sp = self.record(r_new, lam_new, float(np.max(np.abs(g))) if g.size else 0.0,
                              t_new[-1], notify=False)
        index = self.points[-1].morse_index
        changed = index != prev_pt.morse_index
        if changed:
            cr = self._critical_in_step(step, prev_pt, prev_sp)
            if cr is None:  # redo the step shorter
                self.points.pop()
                self.sp = prev_sp
                self.ds = step / 4
                return False
        if self.callback is not None:
            self.notify(self.points[-1])
        if changed:
            if self.first_only:
                return self._end(DONE, f"located the first critical point ({cr['kind']})")
            if self.switch and not self.switched and index > prev_pt.morse_index and \
                    cr["kind"] == "bifurcation":
                got = self._switch_branch(r_new, lam_new, min(index, prev_pt.morse_index))
                if got is False:
                    return True
                if got is not None:
                    r_new, t_new = got
        self._refresh_pins(r_new, lam_new, t_new)
        self.r, self.lam = r_new, lam_new
        ds = self.ds
        self.ds = min(ds * 1.5, self.ds_max) if iters <= 6 else (ds * 0.5 if iters > 10
                                                                  else ds)
        return False

    def _critical_in_step(self, step: float, prev_pt: BranchPoint, prev_sp) -> dict | None:
        """The critical point between the last two points (:func:`derod.analysis.
        branch_critical.locate_critical`), kept; None: not located, and the step is to be
        redone shorter (typically it jumped over a fold onto another branch: seen on fig1a
        near L = 95.2, a fold inside a step of 0.4), at most MAX_RETRIES times."""
        cr = locate_critical(self.r, self.lam, self.tau, step, self.loaded, self.tol_locate,
                             self.pins, prev_pt, self.points[-1], prev_sp, self.sp,
                             self.branch, self.locate, tol_loose=self.tol_at)
        probe = self.probe
        if self.locate and not cr["resolved"] and (probe is None or not probe["gave_up"]) \
                and (probe is None or probe["retries"] < MAX_RETRIES):
            self.probe = probe or {"step": step, "retries": 0, "gave_up": False}
            self.probe["retries"] += 1
            return None
        self.critical.append(cr)
        self.probe = None
        return cr

    def _switch_branch(self, r_new: Rod, lam_new: float, j: int):
        """Jump to the branch bifurcating at the critical point just passed (mode ``j``):
        (the rod there, its tangent towards stop), None if descent found no other branch,
        False if the new branch's Hessian is singular (the walk failed)."""
        loaded = self.loaded
        jumped = _switch(r_new, lam_new, self.sp, j, loaded, self.tol_at(r_new, lam_new))
        if jumped is None:
            return None
        self.switched = True
        self.branch = 1
        sp = spectrum(jumped, loaded.boundary(lam_new), k=self.kk, vectors=True, warn=False)
        self.pins = phase_pins(sp)
        g, H, b, _ = branch_state(jumped, lam_new, loaded, self.pins)
        t_new = branch_tangent(H, b)
        if t_new is None:
            self._end(FAILED, f"singular Hessian on the new branch at {self.param} = "
                              f"{lam_new:.6g}")
            return False
        if t_new[-1] * self.sign < 0:  # keep going towards stop
            t_new = -t_new
        self.sp = self.record(jumped, lam_new, float(np.max(np.abs(g))), t_new[-1])
        return jumped, t_new

    def _refresh_pins(self, r_new: Rod, lam_new: float, t_new: np.ndarray) -> None:
        """New phase pins if the symmetry zero modes moved, and the tangent with them."""
        new_pins = phase_pins(self.sp)
        if not np.array_equal(new_pins, self.pins):
            self.pins = new_pins
            _, H, b, _ = branch_state(r_new, lam_new, self.loaded, self.pins)
            t2 = branch_tangent(H, b, t_new)
            t_new = t2 if t2 is not None else t_new
        self.tau = t_new


#: a step whose critical point could not be located is redone this many times, each 4×
#: shorter, before the point is reported unresolved (or once the shorter steps fail: then
#: the original step is taken)
MAX_RETRIES = 3


def _switch(rod: Rod, lam: float, sp, j: int, loaded, tol: float):
    """Push along the critical mode j and descend the energy at fixed λ; the new equilibrium
    if it differs from the trivial one (else None)."""
    b = loaded.boundary(lam)
    if sp.modes is None or j >= sp.modes.shape[1]:  # several modes crossed in one step
        sp = spectrum(rod, b, k=j + 2, vectors=True, warn=False)
    dx = sp.mode_displacement(rod, j)
    amp = 1e-3 * float(np.ptp(rod.nodes, axis=0).max()) / max(
        float(np.max(np.linalg.norm(dx, axis=1))), 1e-300)
    start = rod.copy()
    dq = sp.free.expand(amp * sp.modes[:, j])
    start.set_q(rod.q + dq)
    res = relax(start, b, "minimize", tol=tol, max_iter=300)
    if not (res.success or res.residual <= 10.0 * tol):  # an equilibrium, stable or not
        return None
    # descent from the unstable trivial state along its critical mode cannot come back to it:
    # a lower energy means another branch
    e_trivial = relax(rod, b, "newton", tol=tol, max_iter=5).energy
    return res.rod if res.energy < e_trivial - 1e-10 * max(abs(e_trivial), 1.0) else None
