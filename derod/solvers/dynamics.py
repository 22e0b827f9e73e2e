"""Damped dynamics by implicit (backward) Euler with lumped mass and viscous damping.

Each step solves, for q = q_{n+1} and v_{n+1} = (q − q_n)/dt,
``M (v_{n+1} − v_n)/dt = −∇E(q) − γ M v_{n+1}``, i.e. minimizes the incremental potential
``Φ(q) = ½ (1/dt² + γ/dt) |q − q_n|²_M − v_nᵀ M (q − q_n)/dt + E(q)`` by Newton with a line
search. Unconditionally stable; near a stable equilibrium E + ½ vᵀMv never increases.

Adaptive step (``adapt_dt``, default on): while the potential energy falls the step doubles
after each step (up to ``dt_max``), and falls back to ``dt`` when the total energy rises; a
large step turns backward Euler into a damped Newton descent, so the slow soft bending modes
(relaxation time ∝ damping / stiffness) no longer need thousands of steps. ``dt`` is the
starting and the smallest regular step.

When the run ends, the equilibrium that Newton finds from the start and its Morse index are
recorded (``start_equilibrium``); dynamics only comes to rest at stable states, so from an
unstable one it leaves, and the result says so (``left_start_equilibrium``).
Lumped mass: ``density · l̄_i`` per node coordinate (l̄ the Voronoi length, half an edge at the
ends) and ``rot_inertia · |ē^j|`` per twist angle; by default rot_inertia = J = ρ r²/2, the
polar inertia per unit length of a solid disk of the rod's radius ``rod.radius`` (docs/physics.md
§4).
"""

from __future__ import annotations

import numpy as np

from derod.kernels.layout import pack_q
from derod.model.boundary import Boundary
from derod.model.rod import Rod
from derod.solvers.callback import Callback, Iterate, StopRequested, notify
from derod.solvers.problem import DEFAULT_RTOL, Problem, finite, roundoff_floor
from derod.solvers.result import RelaxResult, Status


def lumped_mass(rod: Rod, density: float, rot_inertia: float) -> np.ndarray:
    """Diagonal mass (n_dofs,) in the interleaved layout (the folded one of a closed rod)."""
    le = rod.rest_lengths
    if rod.closed:  # node i carries half of edges i−1 and i
        vor = 0.5 * (np.roll(le, 1) + le)
        return pack_q(density * np.repeat(vor[:, None], 3, axis=1), rot_inertia * le, True)
    vor = np.zeros(rod.n_nodes)
    vor[:-1] += 0.5 * le
    vor[1:] += 0.5 * le
    return pack_q(density * np.repeat(vor[:, None], 3, axis=1), rot_inertia * le)


def dynamics(
    rod: Rod,
    boundary: Boundary,
    tol: float | None = None,
    max_iter: int = 10000,
    dt: float = 1.0,
    damping: float = 1.0,
    density: float = 1.0,
    rot_inertia: float | None = None,
    frame_every: int = 0,
    callback: Callback | None = None,
    max_inner: int = 30,
    max_halvings: int = 12,
    rtol: float = DEFAULT_RTOL,
    adapt_dt: bool = True,
    dt_max: float | None = None,
    check_start: bool = True,
) -> RelaxResult:
    """Run damped dynamics from rest until max |free force| ≤ tol and the rod is at rest.

    ``tol`` None: the relative default of :func:`~derod.solvers.problem.resolve_tol`.
    ``max_iter`` counts time steps; frames (time, rod copy) are kept every ``frame_every``
    steps (0: none) in ``result.frames``, from the start to the state the run ends on.
    ``dt_max`` (default 1e6 · dt) caps the adaptive step; ``check_start``: at the end,
    compare with the start's equilibrium (module doc).
    """
    for name, val in (("dt", dt), ("density", density)):
        if not (np.isfinite(val) and val > 0):
            raise ValueError(f"{name} must be positive, got {val!r}")
    if not (np.isfinite(damping) and damping >= 0):
        raise ValueError(f"damping must be >= 0, got {damping!r}")
    if rot_inertia is None:
        rot_inertia = 0.5 * density * rod.radius**2  # J = ρ r²/2, solid disk
    p = Problem(rod, boundary, tol, rtol)
    tol = p.tol
    dt_max = 1e6 * dt if dt_max is None else dt_max
    start_eq = (rod, boundary) if check_start else None  # looked at when the run ends
    free = p.free_dofs
    mass = free.take(lumped_mass(p.rod, density, rot_inertia))  # Tᵀ M T: a tie sums
    v = np.zeros(free.size)
    residuals: list[float] = []
    energies: list[tuple[float, float]] = []
    frames: list = []
    time_now = 0.0
    step = 0
    h = dt
    ev = p.evaluate(p.rod.q, 1)

    def snapshot(last: bool = False):
        """Keep a frame; ``last``: the state a run ends on, unless it is the last frame."""
        if not (last and frames and frames[-1][0] == time_now):
            frames.append((time_now, p.rod.copy()))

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
            p.see(step)
            notify(callback, Iterate("dynamics", step, res, float(ev.energy), p.rod, time_now,
                                     tol=tol))
            inertial = float(np.max(np.abs(mass * v))) * (1.0 / h + damping) if v.size else 0.0
            if frame_every and (step >= max_iter or (res <= tol and inertial <= tol)):
                snapshot(last=True)
            if res <= tol and inertial <= tol:
                p.converged(res)
                return _finish(p, Status.SUCCESS, residuals, ev, step, frames, energies,
                               start_eq)
            if step >= max_iter:
                return _finish(p, Status.MAX_ITER, residuals, ev, step, frames, energies,
                               start_eq)
            for _ in range(max_halvings + 1):
                q_new = _implicit_step(p, qn, v, mass, h, damping, tol, max_inner)
                if q_new is not None:
                    break
                h *= 0.5
            else:
                if frame_every:
                    snapshot(last=True)
                return p.result("dynamics", Status.DYNAMICS_BLOWUP, residuals, ev, step,
                                frames=frames, energy_history=np.asarray(energies))
            v = (free.values(q_new) - free.values(qn)) / h
            p.rod.set_q(q_new)
            time_now += h
            step += 1
            if adapt_dt:
                e_new = p.evaluate(q_new, 0).energy
                k_new = 0.5 * float(v @ (mass * v))
                if e_new <= ev.energy:
                    h = min(2.0 * h, dt_max)  # the energy falls: longer steps
                elif e_new + k_new > ev.energy + kinetic + 1e-12 * abs(ev.energy):
                    h = dt  # the total energy rose: back to the regular step
            else:
                h = min(dt, 2.0 * h)  # recover the step size after a halving
            if frame_every and step % frame_every == 0:
                snapshot()
    except KeyboardInterrupt as exc:
        ev = p.evaluate(p.rod.q, 1)
        if frame_every:
            snapshot(last=True)
        status = Status.STOPPED if isinstance(exc, StopRequested) else Status.INTERRUPTED
        return p.result("dynamics", status, residuals or [p.residual(ev)], ev, step,
                        frames=frames, energy_history=np.asarray(energies))


def _implicit_step(p: Problem, qn, vn, mass, h, damping, tol, max_inner):
    """Minimize the incremental potential; the new q, or None if Newton did not converge."""
    free = p.free_dofs
    c = 1.0 / h**2 + damping / h
    q = qn.copy()

    def phi_grad(qq, want):
        ev = p.evaluate(qq, want)
        dq = free.values(qq) - free.values(qn)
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
        K = p.reduced_hessian(ev).shifted(c * mass)
        d = K.cholesky_solve(-r)
        if d is None:
            d = K.lu_solve(-r)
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


def _start_equilibrium(rod: Rod, boundary: Boundary) -> dict | None:
    """The equilibrium Newton finds from the start: its nodes, energy and Morse index."""
    from derod.solvers.newton import newton

    res = newton(rod, boundary, max_iter=30)
    if not res.success:
        return None
    pr = Problem(res.rod, boundary)
    neg, zero = pr.reduced_hessian(pr.evaluate(pr.rod.q, 2)).inertia()
    return {"nodes": res.rod.nodes.copy(), "energy": float(res.energy),
            "morse_index": int(neg), "zero_pivots": int(zero)}


def _finish(p: Problem, status: Status, residuals, ev, step, frames, energies, start_eq):
    """The result, with the start's equilibrium and whether the run left it."""
    left = None
    info = None
    if start_eq is not None:
        start_eq = _start_equilibrium(*start_eq)
    if start_eq is not None:
        info = {k: start_eq[k] for k in ("energy", "morse_index", "zero_pivots")}
        scale = max(float(np.max(np.abs(start_eq["nodes"]))), 1e-300)
        dist = float(np.max(np.abs(p.rod.nodes - start_eq["nodes"])))
        info["distance"] = dist
        left = bool(dist > 1e-3 * scale)  # another equilibrium, not the tolerance
    res = p.result("dynamics", status, residuals, ev, step, frames=frames,
                   energy_history=np.asarray(energies), start_equilibrium=info,
                   left_start_equilibrium=left)
    if left:
        idx = info["morse_index"]
        kind = f"unstable, Morse index {idx}" if idx > 0 else "stable"
        note = (f"; the run left the equilibrium that Newton finds from the start ({kind}, "
                f"{info['distance']:.2e} away at the end)")
        from dataclasses import replace

        res = replace(res, message=res.message + note)
    return res
