"""Newton's method on the gradient system g(q) = 0, for any equilibrium (saddles included).

The clamped Lancret helices are saddles (Morse index up to 8), so the energy is no guide on
its own. Attempts, each stopped early by the stagnation test (``stall_iter``) or when the
residual grows a thousandfold (wandering off):

1. **Watchdog Newton** (Chamberlain et al. 1982). Merit: the energy where the Hessian on the
   free unknowns is positive definite (then the Newton step descends it), else φ = ½|g|²,
   which the Newton direction always descends (∇φ·d = −|g|²). Up to ``watchdog`` full steps
   are taken without a monotone decrease; if φ has not dropped below its reference value by
   then, the solver returns to the reference state and backtracks from there. The full step
   is the better (smaller |g|) of the plain Cartesian step and the same step with its
   second-order stretch removed (:meth:`Problem.step_keep_lengths`): a Cartesian step along a
   soft bending mode lengthens the stiff edges by |Δe_⊥|²/2|e|, which is what made full steps
   near the helices' saddles fail; the correction is O(|Δq|²), so the last steps stay
   quadratic.
2. The same from the start moved onto its rest lengths (:meth:`Problem.start_at_rest_lengths`;
   only if that lowers the energy): a perturbed start is stretched, a saddle search from it
   is not.
3. **Newton homotopy from the start** (at most ``HOMOTOPY_BUDGET`` iterations). With
   g₀ = g(q₀), the stages solve g(q) = (1 − t) g₀ — the rod with an extra dead generalized
   load (1 − t) g₀, of which q₀ is the equilibrium at t = 0 — for t → 1, each by watchdog
   Newton from the previous stage; a failed stage is retried with half the step in t. It
   follows the equilibrium connected to the start, whatever its Morse index.
4. **Energy descent** (:func:`~derod.solvers.minimize.minimize`) to a residual 1 % of the
   start's, then Newton: a stable equilibrium, not necessarily the one nearest the start (the
   message says so; ``result.strategy == "descent"``).

Which attempt found the result is ``result.strategy``. Measured on the hard cases of issue 12
(see benchmarks/README.md, robustness): the error-oriented damped Newton NLEQ-ERR (Deuflhard
2004) converged in 0 of 9 (its monotonicity test on simplified Newton corrections rejects the
full steps: Θ = 88 at the first step of fig1b, 100 edges, unperturbed) and a Levenberg–
Marquardt trust region on φ (step −Re[(H + iσ)⁻¹ g], ratio test) in 0 of the 4 tried
(stalled at residuals ~1e-5, 2–19 % off the start's equilibrium); the plain watchdog in 3 of
9; watchdog + length-keeping steps in 7 of 9, + rest-length start, homotopy and descent in 8.

Loaded saddles (issue 25; benchmarks/bench_robustness.py): the full steps use the exact,
indefinite Hessian, and the merit is φ wherever it is indefinite, so the chain already searches
for the equilibrium near the start whatever its index; no separate saddle mode is offered. What
kept a clamped helix under its end wrench (index 1) from converging was not the globalization
but the Hessian: the axial couple's holonomy term (derod.energy.end_couples) and a zero-mode
test that cut a real mode at 4000 edges (derod.solvers.zero_modes). A variant that accepts
steps on φ only, never on the energy, reached the same equilibria: on the rod twisted past
8.9868 between clamps at a fixed distance, 8 of 8 runs from 1 % and 5 % starts went, as the
default ones do, to a buckled neighbour 0.3 % of L from the straight saddle (on the pitchfork
g(a) = −μa + ca³ Newton from |a| ≫ √(μ/c) converges to ±√(μ/c), whatever its merit).

Stopping (see :func:`derod.solvers.problem.resolve_tol`): SUCCESS at res ≤ tol; at the round-off
floor with a vanishing step, SUCCESS with ``limited_by = "round-off"`` when ``tol`` was not
given, STAGNATED with the round-off message when an explicit ``tol`` is below the floor;
STAGNATED when neither the residual nor the Newton step has halved in ``stall_iter``
iterations and no other attempt helped; NOT_FINITE at once (the last finite state is kept).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from derod.model.boundary import Boundary
from derod.model.rod import Rod
from derod.solvers.callback import Callback, Iterate, StopRequested, notify
from derod.solvers.problem import DEFAULT_RTOL, Problem, finite
from derod.solvers.result import RelaxResult, Status

VANISHING_STEP = 1e-6  # RMS Newton step (edge lengths / radians) that counts as vanishing
WANDER = 1e3  # residual growth over the start's that counts as wandering off
MIN_DT = 1.0 / 64  # smallest homotopy step in t
STAGE_ITER = 12  # Newton iterations per homotopy stage
HOMOTOPY_BUDGET = 40  # Newton iterations of all homotopy stages together
STAGE_TOL = 1e-2  # intermediate stages: residual relative to that of the start


class _Stop(Exception):
    """A terminal outcome inside the watchdog loop (status, evaluation, pd)."""


def newton(
    rod: Rod,
    boundary: Boundary,
    tol: float | None = None,
    max_iter: int = 100,
    callback: Callback | None = None,
    max_backtracks: int = 40,
    watchdog: int = 3,
    rtol: float = DEFAULT_RTOL,
    stall_iter: int = 8,
    homotopy: bool = True,
    descent: bool = True,
) -> RelaxResult:
    """Relax ``rod`` to the equilibrium (any Morse index) near the start.

    ``tol``: absolute bound on max |free generalized force|; None (default): the relative
    default max(rtol · force_scale, 10 · round-off floor), see
    :func:`~derod.solvers.problem.resolve_tol`. ``max_iter`` bounds the Newton iterations of
    all stages together. ``stall_iter``: iterations without progress before a run counts as
    stagnated (0: never). ``homotopy``: fall back on the Newton homotopy from the start;
    ``descent``: then on energy descent (a stable equilibrium; ``result.strategy``).
    """
    p = Problem(rod, boundary, tol, rtol)
    run = _Run(p, callback, max_backtracks, watchdog, stall_iter, max_iter)
    try:
        start = p.rod.copy()
        status, ev, pd = run.solve(p.tol)
        if _retry(status, p, run):
            rested = p.start_at_rest_lengths(start)
            if rested is not None:
                run.strategy = "rest lengths"
                run.best = (float("inf"), rested.copy())  # an interrupt resumes this attempt
                p.rod = rested
                p.energy.rod = p.rod
                status, ev, pd = run.solve(p.tol)
        if homotopy and _retry(status, p, run):
            run.strategy = "homotopy"
            status, ev, pd = _homotopy(p, run, start)
        if descent and _retry(status, p, run):
            status, ev, pd = _descent(p, run, start, boundary)
        if status == Status.NOT_FINITE:
            p.restore_finite()
            ev = p.evaluate(p.rod.q, 1)
            return p.result("newton", status, run.residuals or [np.nan], ev, run.it)
        res = p.result("newton", status, run.residuals, ev, run.it, pd,
                       homotopy_stages=run.stages, strategy=run.strategy)
        if run.strategy == "descent" and status == Status.SUCCESS:
            res = replace(res, message=res.message + "; reached by energy descent after Newton "
                          "and the homotopy failed: a stable equilibrium, not necessarily the "
                          "one nearest the start")
        return res
    except KeyboardInterrupt as exc:
        p.homotopy_load = None
        if run.best[1] is not None:  # the best state so far resumes best (docs: --start)
            p.rod = run.best[1]
            p.energy.rod = p.rod
        ev = p.evaluate(p.rod.q, 1)
        status = Status.STOPPED if isinstance(exc, StopRequested) else Status.INTERRUPTED
        return p.result("newton", status, run.residuals or [p.residual(ev)], ev,
                        run.it, homotopy_stages=run.stages)


def _retry(status: Status, p: Problem, run: _Run) -> bool:
    """A failed attempt that another globalization may mend (iterations left)."""
    return status in (Status.STAGNATED, Status.MAX_ITER, Status.LINE_SEARCH, Status.SINGULAR) \
        and not (status == Status.STAGNATED and p.at_roundoff(run.residuals)) \
        and run.it < run.max_iter


def _descent(p: Problem, run: _Run, start: Rod, boundary: Boundary):
    """Energy descent (:func:`~derod.solvers.minimize.minimize`) from the start to a residual
    STAGE_TOL × that of the start, then Newton to tol."""
    from derod.solvers.minimize import minimize

    run.strategy = "descent"
    p.homotopy_load = None
    p.rod = start.copy()
    p.energy.rod = p.rod
    p.rod.refresh_frames()
    r0 = p.residual(p.evaluate(p.rod.q, 1))
    it0 = run.it

    def cb(it: Iterate) -> None:
        run.residuals.append(it.residual)
        notify(run.callback, replace(it, method="newton", iteration=it0 + it.iteration,
                                        tol=p.tol))

    m = minimize(p.rod, boundary, tol=max(p.tol, STAGE_TOL * r0),
                 max_iter=max(run.max_iter - run.it, 1), callback=cb)
    run.it += m.iterations
    if m.status in (Status.STOPPED, Status.INTERRUPTED):
        run.best = (m.residual, m.rod.copy())  # resume the descent where it stopped
        raise StopRequested if m.status == Status.STOPPED else KeyboardInterrupt
    p.rod = m.rod
    p.energy.rod = p.rod
    if run.residuals:
        run.residuals.pop()  # the state is evaluated again by the Newton iterations
    return run.solve(p.tol)


def _homotopy(p: Problem, run: _Run, start: Rod):
    """Newton homotopy g(q) = (1 − t) g(q₀) from the start q₀ to t = 1 (see module doc)."""
    p.rod = start.copy()
    p.energy.rod = p.rod
    p.rod.refresh_frames()
    q0 = p.rod.q
    g0 = p.free(p.evaluate(q0, 1).grad).copy()
    stage_tol = max(p.tol, STAGE_TOL * float(np.max(np.abs(g0))))
    t, dt = 0.0, 0.25
    good = p.rod.copy()
    # an interrupt resumes from the last stage reached: Newton's homotopy from that state,
    # g(q) = (1 − t') g(q_t) = (1 − t')(1 − t) g₀, follows the same path on (the best state of
    # the attempt that failed before it does not lead anywhere: resuming from it failed)
    run.best = (float("inf"), good.copy())
    status, ev, pd = Status.STAGNATED, None, None
    budget = min(run.max_iter, run.it + HOMOTOPY_BUDGET)
    while run.it < budget:
        t_try = min(1.0, t + dt)
        last = t_try >= 1.0
        p.homotopy_load = None if last else ((1.0 - t_try) * g0, p.free_dofs.values(q0))
        run.stages += 1
        status, ev, pd = run.solve(p.tol if last else stage_tol,
                                   cap=max(budget - run.it, 1) if last else STAGE_ITER,
                                   wander_ref=None)
        if status == Status.SUCCESS:
            if last:
                p.homotopy_load = None
                return status, ev, pd
            t, good = t_try, p.rod.copy()
            run.best = (float("inf"), good.copy())
            dt = min(2.0 * dt, 1.0)
            continue
        if status == Status.INTERRUPTED:
            raise KeyboardInterrupt
        if last and status == Status.STAGNATED and p.at_roundoff(run.residuals):
            p.homotopy_load = None
            return status, ev, pd
        dt *= 0.5
        p.rod = good.copy()
        p.energy.rod = p.rod
        if dt < MIN_DT:
            break
    p.homotopy_load = None
    p.rod.refresh_frames()
    ev = p.evaluate(p.rod.q, 1)
    if run.it >= run.max_iter:
        return Status.MAX_ITER, ev, pd
    return (status if status != Status.SUCCESS else Status.STAGNATED), ev, pd


class _Run:
    """Watchdog Newton iterations on the Problem; the counters span all homotopy stages."""

    def __init__(self, p: Problem, callback, max_backtracks: int, watchdog: int,
                 stall_iter: int, max_iter: int):
        self.p, self.callback = p, callback
        self.max_backtracks, self.watchdog = max_backtracks, watchdog
        self.stall_iter, self.max_iter = stall_iter, max_iter
        self.residuals: list[float] = []
        self.best: tuple[float, Rod | None] = (float("inf"), None)  # lowest residual state
        self.it = 0
        self.stages = 0
        self.strategy = "newton"  # newton | homotopy | descent: what found the result

    def solve(self, tol: float, cap: int | None = None, wander_ref: float | None = -1.0):
        """Watchdog Newton to res ≤ tol: (status, evaluation, positive definite)."""
        p, watchdog = self.p, self.watchdog
        final = p.homotopy_load is None
        res_hist: list[float] = []
        steps: list[float] = []
        pd = None
        it0 = self.it
        ref = None  # (rod copy, φ) of the last monotone point
        relaxed = 0  # full steps taken since ref without a monotone decrease
        while True:
            p.rod.refresh_frames()
            q = p.rod.q
            ev = p.evaluate(q, 2)
            if not finite(ev):
                if ref is not None and relaxed:
                    p.rod = ref[0].copy()
                    p.energy.rod = p.rod
                    relaxed = watchdog + 1
                    continue
                return Status.NOT_FINITE, ev, pd
            res = p.residual(ev)
            res_hist.append(res)
            if final:
                self.residuals.append(res)
                p.keep_finite()
                if res < self.best[0]:  # what an interrupt returns (not a watchdog excursion)
                    self.best = (res, p.rod.copy())
            p.see(self.it)
            notify(self.callback, Iterate("newton", self.it, res, float(ev.energy), p.rod,
                                          tol=p.tol))
            d, pd = p.newton_direction(ev)
            if not final and res <= tol:
                return Status.SUCCESS, ev, pd
            if final and res <= p.tol and (
                    not p.tol_is_floor
                    or (p.at_roundoff(res_hist, window=2) and not p.load_unresolved)
                    or (d is not None and p.norm(d) <= VANISHING_STEP)):
                # at a tolerance set by the floor, also the step must vanish (or the
                # residual have stopped falling): res ≤ 10 × floor alone can leave the
                # ill-conditioned soft modes of a fine rod far from converged; a residual
                # plateau proves nothing when the load on a node is below tol
                p.converged(res)
                return Status.SUCCESS, ev, pd
            if d is None or not np.isfinite(d).all():
                return Status.SINGULAR, ev, pd
            steps.append(p.norm(d))
            if final and p.at_roundoff(res_hist) and steps[-1] <= VANISHING_STEP:
                if not p.explicit_tol:
                    p.limited_by = "round-off"
                    return Status.SUCCESS, ev, pd
                return Status.STAGNATED, ev, pd
            if stalled(res_hist, steps, self.stall_iter):
                return Status.STAGNATED, ev, pd
            if wander_ref is not None and res > WANDER * res_hist[0]:
                return Status.STAGNATED, ev, pd
            if self.it >= self.max_iter:
                return Status.MAX_ITER, ev, pd
            if cap is not None and self.it - it0 >= cap:
                return Status.MAX_ITER, ev, pd
            g = p.free(ev.grad).copy()
            phi = 0.5 * float(g @ g)
            if ref is None or phi <= (1.0 - 1e-4) * ref[1]:
                ref = (p.rod.copy(), phi)
                relaxed = 0
            elif relaxed >= watchdog:
                # the relaxed steps did not pay off: back to the reference, monotone step
                p.rod = ref[0].copy()
                p.energy.rod = p.rod
                p.rod.refresh_frames()
                q = p.rod.q
                ev = p.evaluate(q, 2)
                d, pd = p.newton_direction(ev)
                g = p.free(ev.grad).copy()
                phi = ref[1]
                relaxed = 0
                d = d * p.step_fraction(q, d)  # never reach a first time of impact
                q_new = _backtrack(p, q, d, g, phi, ev.energy, pd, self.max_backtracks)
                if q_new is None:
                    return Status.LINE_SEARCH, ev, pd
                p.rod.set_q(q_new)
                self.it += 1
                continue
            d = d * p.step_fraction(q, d)  # never reach a first time of impact
            q_full, ev_full = _full_step(p, q, d)
            if finite(ev_full) and _accept(p, ev_full, phi, ev.energy, float(g @ d), pd, 1.0):
                p.rod.set_q(q_full)
            elif finite(ev_full) and watchdog > 0:
                p.rod.set_q(q_full)
                relaxed += 1
            else:
                q_new = _backtrack(p, q, d, g, phi, ev.energy, pd, self.max_backtracks)
                if q_new is None:
                    return Status.LINE_SEARCH, ev, pd
                p.rod.set_q(q_new)
            self.it += 1


def stalled(residuals: list[float], steps: list[float], window: int) -> bool:
    """Neither the best residual nor the best Newton step has halved in the last ``window``
    iterations (0: never stalled)."""
    if window <= 0 or len(residuals) <= window or len(steps) <= window:
        return False
    no_res = min(residuals[-window:]) > 0.5 * min(residuals[:-window])
    no_step = min(steps[-window:]) > 0.5 * min(steps[:-window])
    return bool(no_res and no_step)


def _accept(p: Problem, ev_try, phi0: float, e0: float, slope: float, pd: bool,
            alpha: float) -> bool:
    """Armijo on φ, or on the energy where the Hessian was positive definite."""
    gt = p.free(ev_try.grad)
    if 0.5 * float(gt @ gt) <= (1.0 - 2e-4 * alpha) * phi0:
        return True
    return bool(pd and ev_try.energy <= e0 + 1e-4 * alpha * slope)


def _full_step(p: Problem, q, d):
    """The full Newton step, plain or with its second-order stretch removed
    (:meth:`Problem.step_keep_lengths`), whichever leaves the smaller residual norm |g|."""
    best = None
    for step in (p.step, p.step_keep_lengths):
        q_try = step(q, d, 1.0)
        ev_try = p.evaluate(q_try, 1)
        if not finite(ev_try):
            continue
        gt = p.free(ev_try.grad)
        phi = float(gt @ gt)
        if best is None or phi < best[0]:
            best = (phi, q_try, _snapshot(ev_try))
    if best is None:
        return q_try, ev_try
    return best[1], best[2]


def _snapshot(ev):
    """A copy of an evaluation (the energy reuses its gradient buffer between calls)."""
    from dataclasses import replace

    return replace(ev, grad=None if ev.grad is None else ev.grad.copy())


def _backtrack(p: Problem, q, d, g, phi0, e0, pd, max_backtracks):
    slope = float(g @ d)
    alpha = 1.0
    for _ in range(max_backtracks):
        q_try = p.step(q, d, alpha)
        ev_try = p.evaluate(q_try, 1)
        if finite(ev_try) and _accept(p, ev_try, phi0, e0, slope, pd, alpha):
            return q_try
        alpha *= 0.5
    return None
