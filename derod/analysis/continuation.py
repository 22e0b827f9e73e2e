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
from dataclasses import dataclass, field, replace

import numpy as np

from derod.analysis.spectrum import spectrum
from derod.energy.banded import lu_solve, reduce_band
from derod.energy.rod_energy import RodEnergy
from derod.kernels.assemble import band_matvec
from derod.model.boundary import Boundary, End, axis_angle, clamp_frame, place_clamp
from derod.model.rod import Rod
from derod.solvers.problem import apply_end_rotations
from derod.solvers.relax import relax

PARAMS = ("end_rotation", "end_force", "end_displacement", "end_turn")


@dataclass(frozen=True)
class BranchPoint:
    param: float
    rod: Rod = field(repr=False)
    eigenvalues: np.ndarray
    morse_index: int  # negative eigenvalues, not counting neutral (symmetry) ones
    residual: float
    branch: int  # 0: the starting branch, 1: after the switch
    neutral: int = 0  # eigenvalues within round-off of zero (e.g. a rotational symmetry)


def _effective_index(sp) -> tuple[int, int]:
    """(Morse index without neutral modes, number of neutral modes among the computed)."""
    ev = np.asarray(sp.eigenvalues)
    thr = 1e-7 * float(np.max(np.abs(ev))) if ev.size else 0.0
    neutral = int(np.sum(np.abs(ev) <= thr))
    if sp.morse_index < ev.size:  # all negative eigenvalues were computed
        return int(np.sum(ev < -thr)), neutral
    neg_neutral = int(np.sum((ev < 0) & (np.abs(ev) <= thr)))
    return sp.morse_index - neg_neutral, neutral


@dataclass(frozen=True)
class Continuation:
    param: str
    points: list[BranchPoint]
    critical: list[dict]
    status: str
    message: str

    def __repr__(self) -> str:
        return (f"Continuation(param={self.param!r}, points={len(self.points)}, "
                f"critical={len(self.critical)}, status={self.status!r})")


class _Loaded:
    """Apply the parameter λ to a rod/boundary and give ∂g/∂λ on the free unknowns."""

    def __init__(self, rod: Rod, boundary: Boundary, param: str,
                 direction: tuple[float, float, float]):
        if param not in PARAMS:
            raise ValueError(f"continuation parameter must be one of {PARAMS}, got {param!r}")
        self.param = param
        self.base_boundary = boundary
        n = rod.n_edges
        if param == "end_rotation":
            if boundary.end.kind != "clamp":
                raise ValueError("end_rotation continuation needs a clamped end")
            self.theta_end = float(rod.theta[n - 1])
        elif param in ("end_displacement", "end_turn"):
            e = boundary.end
            if e.kind != "clamp":
                raise ValueError(f"{param} continuation needs a clamped end")
            self.direction = _unit(direction, "displacement direction" if
                                   param == "end_displacement" else "rotation axis")
            placed = apply_end_rotations(rod, boundary)
            self.point, frame = clamp_frame(placed, "end")
            c, sn = np.cos(e.rotation), np.sin(e.rotation)
            d1, d2 = frame[:, 0], frame[:, 1]  # remove the rotation about t applied on top
            self.frame = np.column_stack([c * d1 - sn * d2, sn * d1 + c * d2, frame[:, 2]])
            self.rotation = e.rotation
        else:
            if boundary.end.kind == "clamp":
                raise ValueError("end_force continuation needs a free or pinned end")
            self.direction = _unit(direction, "force direction")

    def _clamp(self, lam: float) -> tuple[np.ndarray, np.ndarray]:
        """(end point, unrotated frame) of the moving clamp at λ."""
        if self.param == "end_displacement":
            return self.point + lam * self.direction, self.frame
        return self.point, axis_angle(lam * self.direction) @ self.frame

    def boundary(self, lam: float) -> Boundary:
        e = self.base_boundary.end
        if self.param == "end_force":
            return replace(self.base_boundary,
                           end=End(e.kind, e.rotation, tuple(lam * self.direction), e.couple))
        if self.param in ("end_displacement", "end_turn"):
            pos, frame = self._clamp(lam)
            return replace(self.base_boundary,
                           end=End("clamp", e.rotation, position=tuple(pos), orientation=frame))
        return self.base_boundary

    def apply(self, rod: Rod, lam: float) -> None:
        if self.param == "end_rotation":
            rod.theta[rod.n_edges - 1] = self.theta_end + lam
        elif self.param in ("end_displacement", "end_turn"):
            pos, frame = self._clamp(lam)
            c, sn = np.cos(self.rotation), np.sin(self.rotation)
            d1, d2 = frame[:, 0], frame[:, 1]
            rotated = np.column_stack([c * d1 + sn * d2, -sn * d1 + c * d2, frame[:, 2]])
            place_clamp(rod, "end", pos, rotated, ramp=False)

    def dg_dlam(self, rod: Rod, hband_full: np.ndarray, lo: int, hi: int) -> np.ndarray:
        n = rod.n_edges
        out = np.zeros(hi - lo)
        if self.param == "end_rotation":
            c = 4 * n - 1  # column of θ^{N-1}: H[r, c] for r in [c − 10, c]
            ku = hband_full.shape[0] - 1
            for r in range(max(lo, c - ku), min(hi, c)):
                out[r - lo] = hband_full[ku + r - c, c]
        elif self.param == "end_force":
            node = 4 * n
            for k in range(3):
                if lo <= node + k < hi:
                    out[node + k - lo] = -self.direction[k]
        else:
            v = np.zeros(rod.n_dofs)
            if self.param == "end_displacement":
                v[4 * n - 4 : 4 * n - 1] = self.direction
                v[4 * n : 4 * n + 3] = self.direction
            else:
                point = 0.5 * (rod.nodes[n - 1] + rod.nodes[n])
                v[4 * n - 4 : 4 * n - 1] = np.cross(self.direction, rod.nodes[n - 1] - point)
                v[4 * n : 4 * n + 3] = np.cross(self.direction, rod.nodes[n] - point)
                t = rod.nodes[n] - rod.nodes[n - 1]
                v[4 * n - 1] = float(self.direction @ t) / float(np.linalg.norm(t))
            out[:] = band_matvec(hband_full, v, np.empty_like(v))[lo:hi]
        return out


def _unit(d, what: str) -> np.ndarray:
    d = np.asarray(d, dtype=float)
    if d.shape != (3,) or not np.isfinite(d).all() or np.linalg.norm(d) == 0:
        raise ValueError(f"{what} must be a nonzero 3-vector, got {d!r}")
    return d / np.linalg.norm(d)


def _state(rod: Rod, boundary: Boundary, loaded: _Loaded):
    rod.refresh_frames()
    lo, hi = boundary.free_range(rod.n_edges)
    ev = RodEnergy(rod, boundary).evaluate(rod.q, 2)
    H = reduce_band(ev.hband, lo, hi)
    return ev.grad[lo:hi].copy(), H, loaded.dg_dlam(rod, ev.hband, lo, hi), lo, hi


def _tangent(H, b, prev=None):
    z = lu_solve(H, -b)
    if z is None:
        return None
    t = np.concatenate([z, [1.0]])
    t /= np.linalg.norm(t)
    if prev is not None and float(t @ prev) < 0:
        t = -t
    return t


def continue_branch(
    rod: Rod,
    boundary: Boundary,
    param: str,
    start: float,
    stop: float,
    ds: float | None = None,
    max_points: int = 400,
    tol: float = 1e-9,
    k: int = 3,
    direction: tuple[float, float, float] = (1.0, 0.0, 0.0),
    switch: bool = True,
    callback: Callable[[BranchPoint], None] | None = None,
) -> Continuation:
    """Follow equilibria of ``rod`` from λ = ``start`` towards ``stop``.

    ``rod`` should be an equilibrium at λ = start (it is relaxed by Newton first). ``ds`` is
    the initial arclength step in (q, λ) (default (stop − start)/40); it adapts to the corrector.
    """
    loaded = _Loaded(rod, boundary, param, direction)
    r = rod.copy()
    loaded.apply(r, start)
    b0 = loaded.boundary(start)
    res = relax(r, b0, "newton", tol=tol, max_iter=60)
    if not res.accepted:
        return Continuation(param, [], [], "failed", f"no equilibrium at the start: {res.message}")
    r = res.rod
    sign = 1.0 if stop >= start else -1.0
    ds = abs(ds) if ds else abs(stop - start) / 40.0
    ds_max = 4.0 * ds
    lam = start
    points: list[BranchPoint] = []
    critical: list[dict] = []
    branch = 0

    def record(rr, ll, resid):
        sp = spectrum(rr, loaded.boundary(ll), k=k, vectors=True, warn=False)
        index, neutral = _effective_index(sp)
        p = BranchPoint(float(ll), rr.copy(), sp.eigenvalues, index, resid, branch, neutral)
        points.append(p)
        if callback is not None:
            callback(p)
        return sp

    sp = record(r, lam, res.residual)
    g, H, b, lo, hi = _state(r, loaded.boundary(lam), loaded)
    tau = _tangent(H, b)
    if tau is None:
        return Continuation(param, points, critical, "failed", "singular Hessian at the start")
    if tau[-1] * sign < 0:
        tau = -tau
    switched = False
    status, message = "done", f"reached {param} = {stop}"
    while len(points) < max_points:
        if (lam - stop) * sign >= 0:
            break
        new = _corrector(r, lam, tau, ds, loaded, tol)
        if new is None:
            ds *= 0.5
            if ds < 1e-8 * abs(stop - start):
                status, message = "failed", "the corrector failed even with tiny steps"
                break
            continue
        r_new, lam_new, iters = new
        prev_sp = sp
        prev_index = points[-1].morse_index
        sp = record(r_new, lam_new, 0.0)
        index = points[-1].morse_index
        if index != prev_index:
            j = min(index, prev_index) + points[-1].neutral
            j = min(j, len(sp.eigenvalues) - 1)
            l0, l1 = prev_sp.eigenvalues[j], sp.eigenvalues[j]
            frac = l0 / (l0 - l1) if l0 != l1 else 0.5
            crit = lam + frac * (lam_new - lam)
            critical.append({"param": float(crit), "bracket": [float(lam), float(lam_new)],
                             "morse_before": prev_index, "morse_after": index,
                             "branch": branch})
            if switch and not switched and index > prev_index:
                jumped = _switch(r_new, lam_new, sp, j, loaded, tol)
                if jumped is not None:
                    switched = True
                    branch = 1
                    r_new = jumped
                    sp = record(r_new, lam_new, 0.0)
        g, H, b, lo, hi = _state(r_new, loaded.boundary(lam_new), loaded)
        t_new = _tangent(H, b, tau)
        if t_new is None:
            status, message = "failed", f"singular Hessian at {param} = {lam_new:.6g}"
            break
        if switched and branch == 1 and len(points) and points[-1].branch == 1 and \
                points[-2].branch == 0:
            # first tangent on the new branch: keep going towards stop
            if t_new[-1] * sign < 0:
                t_new = -t_new
        tau, r, lam = t_new, r_new, lam_new
        ds = min(ds * 1.5, ds_max) if iters <= 3 else (ds * 0.5 if iters > 6 else ds)
    else:
        status, message = "stopped", f"max_points={max_points} reached at {param} = {lam:.6g}"
    return Continuation(param, points, critical, status, message)


def _corrector(rod: Rod, lam: float, tau: np.ndarray, ds: float, loaded: _Loaded, tol: float,
               max_iter: int = 12):
    r = rod.copy()
    b0 = loaded.boundary(lam)
    lo, hi = b0.free_range(r.n_edges)
    q0 = r.q
    y_pred_q = q0[lo:hi] + ds * tau[:-1]
    lam_pred = lam + ds * tau[-1]
    q = q0.copy()
    q[lo:hi] = y_pred_q
    r.set_q(q)
    lam_c = lam_pred
    loaded.apply(r, lam_c)
    for it in range(1, max_iter + 1):
        g, H, b, lo, hi = _state(r, loaded.boundary(lam_c), loaded)
        if not np.isfinite(g).all():
            return None
        qf = r.q[lo:hi]
        resid = float(tau[:-1] @ (qf - y_pred_q) + tau[-1] * (lam_c - lam_pred))
        if np.max(np.abs(g)) <= tol and abs(resid) <= 1e-10 * max(1.0, abs(ds)):
            return r, lam_c, it
        y1 = lu_solve(H, -g)
        y2 = lu_solve(H, -b)
        if y1 is None or y2 is None:
            return None
        denom = float(tau[:-1] @ y2 + tau[-1])
        if denom == 0.0:
            return None
        dlam = (-resid - float(tau[:-1] @ y1)) / denom
        dq = y1 + dlam * y2
        q = r.q
        q[lo:hi] += dq
        r.set_q(q)
        lam_c += dlam
        loaded.apply(r, lam_c)
    return None


def _switch(rod: Rod, lam: float, sp, j: int, loaded: _Loaded, tol: float):
    """Push along the critical mode j and descend the energy at fixed λ; the new equilibrium
    if it differs from the trivial one (else None)."""
    b = loaded.boundary(lam)
    dx = sp.mode_displacement(rod, j)
    amp = 1e-3 * float(np.ptp(rod.nodes, axis=0).max()) / max(
        float(np.max(np.linalg.norm(dx, axis=1))), 1e-300)
    start = rod.copy()
    dq = np.zeros(rod.n_dofs)
    dq[sp.lo : sp.hi] = amp * sp.modes[:, j]
    start.set_q(rod.q + dq)
    res = relax(start, b, "minimize", tol=tol, max_iter=300)
    if not (res.success or res.residual <= 10.0 * tol):  # an equilibrium, stable or not
        return None
    # descent from the unstable trivial state along its critical mode cannot come back to it:
    # a lower energy means another branch
    e_trivial = relax(rod, b, "newton", tol=tol, max_iter=5).energy
    return res.rod if res.energy < e_trivial - 1e-10 * max(abs(e_trivial), 1.0) else None
