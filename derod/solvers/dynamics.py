"""Damped dynamics by implicit (backward) Euler with lumped mass and viscous damping.

Each step solves, for q = q_{n+1} and v_{n+1} = (q − q_n)/dt,
``M (v_{n+1} − v_n)/dt = −∇E(q) − γ M v_{n+1}``, i.e. minimizes the incremental potential
``Φ(q) = ½ (1/dt² + γ/dt) |q − q_n|²_M − v_nᵀ M (q − q_n)/dt + E(q)`` by Newton with a line
search. Unconditionally stable; near a stable equilibrium E + ½ vᵀMv never increases.
Lumped mass: ``density · l̄_i`` per node coordinate (l̄ the Voronoi length, half an edge at the
ends) and ``rot_inertia · |ē^j|`` per twist angle; by default rot_inertia = J = ρ r²/2, the
polar inertia per unit length of a solid disk of the rod's radius ``rod.radius`` (docs/physics.md
§4).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from derod.energy.banded import cholesky_solve, lu_solve, shift_band
from derod.model.boundary import Boundary
from derod.model.rod import Rod
from derod.solvers.problem import Problem, finite, roundoff_floor
from derod.solvers.result import RelaxResult, Status


def lumped_mass(rod: Rod, density: float, rot_inertia: float) -> np.ndarray:
    """Diagonal mass (n_dofs,) in the interleaved layout."""
    le = rod.rest_lengths
    vor = np.zeros(rod.n_nodes)
    vor[:-1] += 0.5 * le
    vor[1:] += 0.5 * le
    m = np.empty(rod.n_dofs)
    n = rod.n_edges
    m4 = m[: 4 * n].reshape(n, 4)
    m4[:, :3] = density * vor[:n, None]
    m4[:, 3] = rot_inertia * le
    m[4 * n :] = density * vor[n]
    return m


def dynamics(
    rod: Rod,
    boundary: Boundary,
    tol: float = 1e-9,
    max_iter: int = 10000,
    dt: float = 1.0,
    damping: float = 1.0,
    density: float = 1.0,
    rot_inertia: float | None = None,
    frame_every: int = 0,
    callback: Callable[[int, float], None] | None = None,
    max_inner: int = 30,
    max_halvings: int = 12,
) -> RelaxResult:
    """Run damped dynamics from rest until max |free force| ≤ tol and the rod is at rest.

    ``max_iter`` counts time steps; frames (time, nodes, d1) are kept every ``frame_every``
    steps (0: none) in ``result.frames``.
    """
    for name, val in (("dt", dt), ("density", density)):
        if not (np.isfinite(val) and val > 0):
            raise ValueError(f"{name} must be positive, got {val!r}")
    if not (np.isfinite(damping) and damping >= 0):
        raise ValueError(f"damping must be >= 0, got {damping!r}")
    if rot_inertia is None:
        rot_inertia = 0.5 * density * rod.radius**2  # J = ρ r²/2, solid disk
    p = Problem(rod, boundary)
    lo, hi = p.lo, p.hi
    mass = lumped_mass(p.rod, density, rot_inertia)[lo:hi]
    v = np.zeros(hi - lo)
    residuals: list[float] = []
    energies: list[tuple[float, float]] = []
    frames: list = []
    time_now = 0.0
    step = 0
    h = dt
    ev = p.evaluate(p.rod.q, 1)

    def snapshot():
        d1, _ = p.rod.material_frame()
        frames.append((time_now, p.rod.nodes.copy(), d1))

    try:
        if frame_every:
            snapshot()
        while True:
            p.rod.refresh_frames()
            qn = p.rod.q
            ev = p.evaluate(qn, 1)
            if not finite(ev):
                p.restore_finite()
                ev = p.evaluate(p.rod.q, 1)
                return p.result("dynamics", Status.NOT_FINITE, residuals or [np.nan], ev, step,
                                frames=frames, energy_history=np.asarray(energies))
            res = p.residual(ev)
            residuals.append(res)
            p.keep_finite()
            kinetic = 0.5 * float(v @ (mass * v))
            energies.append((float(ev.energy), kinetic))
            if callback is not None:
                callback(step, res)
            inertial = float(np.max(np.abs(mass * v))) * (1.0 / h + damping) if v.size else 0.0
            if res <= tol and inertial <= tol:
                return p.result("dynamics", Status.SUCCESS, residuals, ev, step, frames=frames,
                                energy_history=np.asarray(energies))
            if step >= max_iter:
                return p.result("dynamics", Status.MAX_ITER, residuals, ev, step, frames=frames,
                                energy_history=np.asarray(energies))
            for _ in range(max_halvings + 1):
                q_new = _implicit_step(p, qn, v, mass, h, damping, tol, max_inner)
                if q_new is not None:
                    break
                h *= 0.5
            else:
                return p.result("dynamics", Status.DYNAMICS_BLOWUP, residuals, ev, step,
                                frames=frames, energy_history=np.asarray(energies))
            v = (q_new[lo:hi] - qn[lo:hi]) / h
            p.rod.set_q(q_new)
            time_now += h
            step += 1
            h = min(dt, 2.0 * h)  # recover the step size after a halving
            if frame_every and step % frame_every == 0:
                snapshot()
    except KeyboardInterrupt:
        ev = p.evaluate(p.rod.q, 1)
        return p.result("dynamics", Status.INTERRUPTED, residuals or [p.residual(ev)], ev, step,
                        frames=frames, energy_history=np.asarray(energies))


def _implicit_step(p: Problem, qn, vn, mass, h, damping, tol, max_inner):
    """Minimize the incremental potential; the new q, or None if Newton did not converge."""
    lo, hi = p.lo, p.hi
    c = 1.0 / h**2 + damping / h
    q = qn.copy()

    def phi_grad(qq, want):
        ev = p.evaluate(qq, want)
        dq = qq[lo:hi] - qn[lo:hi]
        phi = ev.energy + 0.5 * c * float(dq @ (mass * dq)) - float(vn @ (mass * dq)) / h
        r = p.free(ev.grad) + c * mass * dq - mass * vn / h
        return ev, phi, r

    ev, phi, r = phi_grad(q, 2)
    scale = max(float(np.max(np.abs(r))) if r.size else 0.0, 1e-300)
    # converged: below tol/10, at round-off relative to the start, or at the round-off floor
    target = max(0.1 * tol, 2.0 * roundoff_floor(p.rod))
    for _ in range(max_inner):
        rmax = float(np.max(np.abs(r))) if r.size else 0.0
        if not np.isfinite(phi) or not np.isfinite(rmax):
            return None
        if rmax <= target or rmax <= 1e-13 * scale:
            return q
        K = shift_band(p.reduced_hessian(ev), c * mass)
        d = cholesky_solve(K, -r)
        if d is None:
            d = lu_solve(K, -r)
            if d is None:
                return None
        slope = float(r @ d)
        if slope >= 0:  # not a descent direction for Φ (indefinite K): steepest descent
            d = -r / (c * mass)
            slope = float(r @ d)
        alpha = 1.0
        for _ in range(40):
            q_try = p.step(q, d, alpha)
            ev_t, phi_t, r_t = phi_grad(q_try, 2)
            if np.isfinite(phi_t) and phi_t <= phi + 1e-4 * alpha * slope:
                break
            # accept a full step that reduces the residual when Φ is flat at round-off
            if alpha == 1.0 and np.isfinite(phi_t) and abs(phi_t - phi) <= 1e-14 * abs(phi) \
                    and np.max(np.abs(r_t)) < rmax:
                break
            alpha *= 0.5
        else:
            return None
        q, ev, phi, r = q_try, ev_t, phi_t, r_t
    rmax = float(np.max(np.abs(r))) if r.size else 0.0
    return q if rmax <= max(tol, 1e-10 * scale, 10.0 * target) else None
