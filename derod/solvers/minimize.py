"""Energy descent: Newton with a diagonal shift for indefinite Hessians and an Armijo line
search on the energy. Stops only at local minima: at a saddle (small residual, Hessian not
positive definite) it steps along the direction of negative curvature.

The shift is about twice the most negative eigenvalue (bisection on Cholesky successes), not
a fixed fraction of diag H: at 4000 edges the soft bending modes sit ~14 orders below the
diagonal, and a shift of 1e-8 · mean diag H damped them so much that the descent from a 5 %
cantilever start gained a factor 0.95 per iteration (100 iterations, residual 9e-2); with it,
20 iterations to 2e-5 (issue 12). Trial steps are the better of the Cartesian step and the
same step with its second-order stretch removed (:meth:`Problem.step_keep_lengths`)."""

from __future__ import annotations

import numpy as np

from derod.model.boundary import Boundary
from derod.model.rod import Rod
from derod.solvers.callback import Callback, Iterate, StopRequested, notify
from derod.solvers.defaults import MAX_ITER, RTOL
from derod.solvers.problem import Problem, finite
from derod.solvers.result import RelaxResult, Status

ZERO_MODE_SHIFT = 1e3 * float(np.finfo(float).eps)
"""A shift below this (relative to max diag H) that makes a closed rod's H positive definite
is round-off on its exact zero modes: the rod is at a minimum on their complement."""


def _shifted_cholesky_direction(H, g, guess: float = 0.0, max_tries: int = 60,
                                bisections: int = 12):
    """(d, shift, H + shift·I): d = −(H + μI)⁻¹ g with μ = 0 if H is positive definite, else
    μ ≈ 2 μ*, μ* the smallest shift that makes H positive definite (−λ_min), bracketed by a
    ladder μ0·10^k and refined by bisection in log μ. The factor 2 gives the most negative
    direction the curvature |λ_min|; a shift far above μ* would damp the soft bending modes
    (eigenvalues ~14 orders below diag H at 4000 edges) and make the descent crawl.
    ``guess`` (> 0: the previous iteration's shift) starts the ladder at guess/4, down or up
    from there: the same bracket in a few factorizations instead of a climb from
    1e-16 · max diag H (each factorization with a contact coupling costs an inertia count)."""
    d = H.cholesky_solve(-g)
    if d is not None:
        return d, 0.0, H
    scale = max(H.diagonal_max(), 1e-300)
    floor = 1e-16 * scale
    lo, hi = 0.0, floor
    if guess > 4.0 * floor:
        t = 0.25 * guess
        if H.shifted(t).cholesky_solve(-g) is not None:  # bracket from above: step down
            hi, lo = t, 0.1 * t
            while lo > floor and H.shifted(lo).cholesky_solve(-g) is not None:
                hi, lo = lo, 0.1 * lo
            if lo <= floor:
                lo = 0.0
        else:
            lo, hi = t, 10.0 * t
    for _ in range(max_tries):
        if H.shifted(hi).cholesky_solve(-g) is not None:
            break
        lo, hi = hi, 10.0 * hi
    else:
        return None, hi, None
    for _ in range(bisections if lo > 0 else 0):
        mid = np.sqrt(lo * hi)
        if H.shifted(mid).cholesky_solve(-g) is not None:
            hi = mid
        else:
            lo = mid
        if hi < 1.5 * lo:
            break
    mu = 2.0 * hi
    Hs = H.shifted(mu)
    d = Hs.cholesky_solve(-g)
    return (d, mu, Hs) if d is not None else (None, mu, None)


def _best_step(p: Problem, q: np.ndarray, d: np.ndarray, alpha: float):
    """(q, evaluation) of the lower-energy of the Cartesian step q + αd and the same step with
    its second-order stretch removed (:meth:`Problem.step_keep_lengths`). Both have the
    same first-order change, so the Armijo test applies to either; the length-keeping one
    lets a step that rotates part of the rod through a large angle be taken whole."""
    best = None
    for q_try in (p.step_keep_lengths(q, d, alpha), p.step(q, d, alpha)):
        ev_try = p.evaluate(q_try, 1)
        if finite(ev_try) and (best is None or ev_try.energy < best[1].energy):
            best = (q_try, ev_try)
    return best if best is not None else (q_try, ev_try)


def _negative_curvature(H, Hs, n_iter: int = 30, seed: int = 0) -> np.ndarray:
    """Approximate lowest eigenvector of H by inverse iteration with the shifted factor."""
    rng = np.random.default_rng(seed)
    v = rng.standard_normal(H.n)
    for _ in range(n_iter):
        w = Hs.cholesky_solve(v)
        if w is None:
            break
        v = w / np.linalg.norm(w)
    return v


def minimize(
    rod: Rod,
    boundary: Boundary,
    tol: float | None = None,
    max_iter: int = MAX_ITER["minimize"],
    callback: Callback | None = None,
    max_backtracks: int = 50,
    rtol: float = RTOL,
) -> RelaxResult:
    """Descend the energy to a local minimum; ``tol`` bounds max |free generalized force|
    (None: the relative default of :func:`derod.solvers.problem.resolve_tol`)."""
    p = Problem(rod, boundary, tol, rtol)
    tol = p.tol
    residuals: list[float] = []
    it = 0
    mu = 0.0  # the last shift: the next search starts near it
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
            p.see(it)
            notify(callback, Iterate("minimize", it, res, float(ev.energy), p.rod, tol=tol))
            H = p.reduced_hessian(ev)
            g = p.free(ev.grad).copy()
            d, mu, Hs = _shifted_cholesky_direction(H, g, mu)
            if d is None:
                return p.result("minimize", Status.SINGULAR, residuals, ev, it, False)
            d = p.off_zero_modes(d)  # a closed rod's rigid drift (docs/physics.md §9)
            pd = mu == 0.0
            if p.rod.closed and not pd:
                # a ring's exact zero modes (docs/physics.md §9) keep H singular: positive
                # definite on their complement when a round-off shift suffices
                pd = mu <= ZERO_MODE_SHIFT * H.diagonal_max()
            if res <= tol and pd:
                return p.result("minimize", Status.SUCCESS, residuals, ev, it, True)
            if it >= max_iter:
                return p.result("minimize", Status.MAX_ITER, residuals, ev, it, pd)
            slope = float(g @ d)
            if res <= 10 * tol or slope > -1e-14 * abs(ev.energy):
                # at (or near) a saddle: add negative curvature, oriented downhill
                v = p.off_zero_modes(_negative_curvature(H, Hs, seed=it))
                Hv = H.matvec(v)
                if float(v @ Hv) < 0:
                    scale = np.sqrt(max(abs(ev.energy), 1e-12) / max(-float(v @ Hv), 1e-300))
                    d = d + np.sign(-(g @ v) or 1.0) * scale * v
                    slope = float(g @ d)
            alpha = p.step_fraction(q, d)  # never reach a first time of impact (contact)
            e_tol = 1e-13 * max(abs(ev.energy), 1.0)  # energy round-off
            for _ in range(max_backtracks):
                q_try, ev_try = _best_step(p, q, d, alpha)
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
    except KeyboardInterrupt as exc:
        ev = p.evaluate(p.rod.q, 1)
        status = Status.STOPPED if isinstance(exc, StopRequested) else Status.INTERRUPTED
        return p.result("minimize", status, residuals or [p.residual(ev)], ev, it)
