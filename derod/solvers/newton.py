"""Newton's method on the gradient, globalized by a watchdog line search.

Merit: the energy where the Hessian on the free unknowns is positive definite (then the
Newton step descends it; robust far from equilibrium), else φ = ½|g|² (g: free generalized
forces), which the Newton direction d = −H⁻¹g always descends (∇φ·d = −|g|²). So it
converges to any nearby equilibrium, stable or not (saddles included).

Watchdog (Chamberlain et al. 1982): Cartesian steps along soft bending modes stretch the stiff
edges at second order, so near a saddle a full Newton step can raise φ by orders of magnitude
although the *next* Newton step removes that stretch. Up to ``watchdog`` full steps are taken
without a monotone decrease; if φ has not dropped below its reference value by then, the
solver returns to the reference state and backtracks from there.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from derod.model.boundary import Boundary
from derod.model.rod import Rod
from derod.solvers.problem import Problem, finite
from derod.solvers.result import RelaxResult, Status


def newton(
    rod: Rod,
    boundary: Boundary,
    tol: float = 1e-9,
    max_iter: int = 100,
    callback: Callable[[int, float], None] | None = None,
    max_backtracks: int = 40,
    watchdog: int = 3,
) -> RelaxResult:
    """Relax ``rod`` to an equilibrium; ``tol`` bounds max |free generalized force|."""
    p = Problem(rod, boundary)
    residuals: list[float] = []
    pd = None
    it = 0
    ref = None  # (rod copy, φ, evaluation data) of the last monotone point
    relaxed = 0  # full steps taken since ref without a monotone decrease
    try:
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
                p.restore_finite()
                ev = p.evaluate(p.rod.q, 1)
                return p.result("newton", Status.NOT_FINITE, residuals or [np.nan], ev, it)
            res = p.residual(ev)
            residuals.append(res)
            p.keep_finite()
            if callback is not None:
                callback(it, res)
            d, pd = p.newton_direction(ev)
            if res <= tol:
                return p.result("newton", Status.SUCCESS, residuals, ev, it, pd)
            if it >= max_iter:
                return p.result("newton", Status.MAX_ITER, residuals, ev, it, pd)
            if d is None or not np.isfinite(d).all():
                return p.result("newton", Status.SINGULAR, residuals, ev, it, pd)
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
                q_new = _backtrack(p, q, d, g, phi, ev.energy, pd, max_backtracks)
                if q_new is None:
                    return p.result("newton", Status.LINE_SEARCH, residuals, ev, it, pd)
                p.rod.set_q(q_new)
                it += 1
                continue
            q_full = p.step(q, d, 1.0)
            ev_full = p.evaluate(q_full, 1)
            if finite(ev_full) and _accept(p, ev_full, phi, ev.energy, float(g @ d), pd, 1.0):
                p.rod.set_q(q_full)
            elif finite(ev_full) and watchdog > 0:
                p.rod.set_q(q_full)
                relaxed += 1
            else:
                q_new = _backtrack(p, q, d, g, phi, ev.energy, pd, max_backtracks)
                if q_new is None:
                    return p.result("newton", Status.LINE_SEARCH, residuals, ev, it, pd)
                p.rod.set_q(q_new)
            it += 1
    except KeyboardInterrupt:
        ev = p.evaluate(p.rod.q, 1)
        return p.result("newton", Status.INTERRUPTED, residuals or [p.residual(ev)], ev, it)


def _accept(p: Problem, ev_try, phi0: float, e0: float, slope: float, pd: bool,
            alpha: float) -> bool:
    """Armijo on φ, or on the energy where the Hessian was positive definite."""
    gt = p.free(ev_try.grad)
    if 0.5 * float(gt @ gt) <= (1.0 - 2e-4 * alpha) * phi0:
        return True
    return bool(pd and ev_try.energy <= e0 + 1e-4 * alpha * slope)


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
