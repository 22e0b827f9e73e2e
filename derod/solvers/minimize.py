"""Energy descent: Newton with a diagonal shift for indefinite Hessians and an Armijo line
search on the energy. Stops only at local minima: at a saddle (small residual, Hessian not
positive definite) it steps along the direction of negative curvature."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from derod.energy.banded import cholesky_solve, shift_band
from derod.model.boundary import Boundary
from derod.model.rod import Rod
from derod.solvers.problem import DEFAULT_RTOL, Problem, finite
from derod.solvers.result import RelaxResult, Status


def _shifted_cholesky_direction(H, g, max_tries: int = 60):
    """(d, shift): d = −(H + μI)⁻¹ g with the smallest μ ∈ {0, μ0·10^k} that is positive
    definite."""
    diag = np.abs(H[-1])
    mu0 = 1e-8 * max(float(diag.mean()), 1e-300)
    mu = 0.0
    for _ in range(max_tries):
        Hs = shift_band(H, mu) if mu else H
        d = cholesky_solve(Hs, -g)
        if d is not None:
            return d, mu, Hs
        mu = mu0 if mu == 0.0 else 10.0 * mu
    return None, mu, None


def _negative_curvature(H, Hs, n_iter: int = 30, seed: int = 0) -> np.ndarray:
    """Approximate lowest eigenvector of H by inverse iteration with the shifted factor."""
    rng = np.random.default_rng(seed)
    v = rng.standard_normal(H.shape[1])
    for _ in range(n_iter):
        w = cholesky_solve(Hs, v)
        if w is None:
            break
        v = w / np.linalg.norm(w)
    return v


def minimize(
    rod: Rod,
    boundary: Boundary,
    tol: float | None = None,
    max_iter: int = 200,
    callback: Callable[[int, float], None] | None = None,
    max_backtracks: int = 50,
    rtol: float = DEFAULT_RTOL,
) -> RelaxResult:
    """Descend the energy to a local minimum; ``tol`` bounds max |free generalized force|
    (None: the relative default of :func:`derod.solvers.problem.resolve_tol`)."""
    p = Problem(rod, boundary, tol, rtol)
    tol = p.tol
    residuals: list[float] = []
    it = 0
    try:
        while True:
            p.rod.refresh_frames()
            q = p.rod.q
            ev = p.evaluate(q, 2)
            if not finite(ev):
                p.restore_finite()
                ev = p.evaluate(p.rod.q, 1)
                return p.result("minimize", Status.NOT_FINITE, residuals or [np.nan], ev, it)
            res = p.residual(ev)
            residuals.append(res)
            p.keep_finite()
            if callback is not None:
                callback(it, res)
            H = p.reduced_hessian(ev)
            g = p.free(ev.grad).copy()
            d, mu, Hs = _shifted_cholesky_direction(H, g)
            if d is None:
                return p.result("minimize", Status.SINGULAR, residuals, ev, it, False)
            pd = mu == 0.0
            if res <= tol and pd:
                return p.result("minimize", Status.SUCCESS, residuals, ev, it, True)
            if it >= max_iter:
                return p.result("minimize", Status.MAX_ITER, residuals, ev, it, pd)
            slope = float(g @ d)
            if res <= 10 * tol or slope > -1e-14 * abs(ev.energy):
                # at (or near) a saddle: add negative curvature, oriented downhill
                v = _negative_curvature(H, Hs, seed=it)
                Hv = p.energy.hess_matvec(H, v)
                if float(v @ Hv) < 0:
                    scale = np.sqrt(max(abs(ev.energy), 1e-12) / max(-float(v @ Hv), 1e-300))
                    d = d + np.sign(-(g @ v) or 1.0) * scale * v
                    slope = float(g @ d)
            alpha = 1.0
            e_tol = 1e-13 * max(abs(ev.energy), 1.0)  # energy round-off
            for _ in range(max_backtracks):
                q_try = p.step(q, d, alpha)
                ev_try = p.evaluate(q_try, 1)
                if finite(ev_try) and ev_try.energy <= ev.energy + 1e-4 * alpha * min(slope, 0):
                    break
                # near a minimum the decrease is below round-off: accept a step that does not
                # raise the energy beyond round-off and lowers the residual
                if finite(ev_try) and ev_try.energy <= ev.energy + e_tol and \
                        p.residual(ev_try) < 0.5 * res:
                    break
                alpha *= 0.5
            else:
                return p.result("minimize", Status.LINE_SEARCH, residuals, ev, it, pd)
            p.rod.set_q(q_try)
            it += 1
    except KeyboardInterrupt:
        ev = p.evaluate(p.rod.q, 1)
        return p.result("minimize", Status.INTERRUPTED, residuals or [p.residual(ev)], ev, it)
