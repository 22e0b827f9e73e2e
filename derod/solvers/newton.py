"""Newton's method on the gradient with a backtracking line search. Where the Hessian on the
free unknowns is positive definite the Newton step descends the energy and the line search
uses the energy (robust far from equilibrium); elsewhere it uses the merit function
φ = ½|g|² (g: free generalized forces), which the Newton direction d = −H⁻¹g always descends
(∇φ·d = −|g|²). So it converges to any nearby equilibrium, stable or not (saddles included)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from derod.boundary import Boundary
from derod.rod import Rod
from derod.solvers.base import RelaxResult, Status
from derod.solvers.problem import Problem, finite


def newton(
    rod: Rod,
    boundary: Boundary,
    tol: float = 1e-9,
    max_iter: int = 100,
    callback: Callable[[int, float], None] | None = None,
    max_backtracks: int = 40,
) -> RelaxResult:
    """Relax ``rod`` to an equilibrium; ``tol`` bounds max |free generalized force|."""
    p = Problem(rod, boundary)
    residuals: list[float] = []
    pd = None
    it = 0
    try:
        while True:
            p.rod.refresh_frames()
            q = p.rod.q
            ev = p.evaluate(q, 2)
            if not finite(ev):
                return p.result("newton", Status.NOT_FINITE, residuals or [np.nan], ev, it)
            res = p.residual(ev)
            residuals.append(res)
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
            phi0 = 0.5 * float(g @ g)
            slope = float(g @ d)
            e0 = float(ev.energy)
            alpha = 1.0
            for _ in range(max_backtracks):
                q_try = p.step(q, d, alpha)
                ev_try = p.evaluate(q_try, 1)
                if finite(ev_try):
                    gt = p.free(ev_try.grad)
                    merit_ok = 0.5 * float(gt @ gt) <= (1.0 - 2e-4 * alpha) * phi0
                    energy_ok = pd and ev_try.energy <= e0 + 1e-4 * alpha * slope
                    if merit_ok or energy_ok:
                        break
                alpha *= 0.5
            else:
                return p.result("newton", Status.LINE_SEARCH, residuals, ev, it, pd)
            p.rod.set_q(q_try)
            it += 1
    except KeyboardInterrupt:
        ev = p.evaluate(p.rod.q, 1)
        return p.result("newton", Status.INTERRUPTED, residuals or [p.residual(ev)], ev, it)
