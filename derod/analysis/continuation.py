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
import scipy.linalg as sla

from derod.analysis.spectrum import spectrum
from derod.energy.free_dofs import free_dofs
from derod.energy.linalg import Hessian
from derod.energy.rod_energy import COMPENSATING_LOAD, RodEnergy
from derod.energy.term import Coupling
from derod.errors import DerodError
from derod.kernels.assemble import band_matvec
from derod.kernels.layout import node_dof, node_slice, theta_dof
from derod.model.boundary import (
    Boundary,
    End,
    axis_angle,
    clamp_edge,
    clamp_frame,
    place_clamp,
)
from derod.model.rod import Rod
from derod.solvers.problem import DEFAULT_RTOL, apply_end_rotations, resolve_tol, roundoff_floor
from derod.solvers.relax import relax
from derod.solvers.result import ROUNDOFF_FACTOR

PARAMS = ("end_rotation", "end_force", "end_displacement", "end_turn")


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
    status: str
    message: str

    def __repr__(self) -> str:
        return (f"Continuation(param={self.param!r}, points={len(self.points)}, "
                f"critical={len(self.critical)}, status={self.status!r})")


class _Loaded:
    """Apply the parameter λ to a rod/boundary and give ∂g/∂λ on the free unknowns."""

    def __init__(self, rod: Rod, boundary: Boundary, param: str,
                 direction: tuple[float, float, float] | None):
        if param not in PARAMS:
            raise ValueError(f"continuation parameter must be one of {PARAMS}, got {param!r}")
        self.param = param
        self.base_boundary = boundary
        n = rod.n_edges
        if direction is None:
            # along the end tangent t (outward at s = L): compressive for a positive value
            # (force and displacement along −t); the turn axis is t itself
            t = rod.nodes[n] - rod.nodes[n - 1]
            t = t / np.linalg.norm(t)
            direction = tuple(t if param == "end_turn" else -t)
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
            c = theta_dof(n - 1)  # column of θ^{N-1}: H[r, c] for r in [c − 10, c]
            ku = hband_full.shape[0] - 1
            for r in range(max(lo, c - ku), min(hi, c)):
                out[r - lo] = hband_full[ku + r - c, c]
        elif self.param == "end_force":
            node = node_dof(n)
            for k in range(3):
                if lo <= node + k < hi:
                    out[node + k - lo] = -self.direction[k]
        else:
            v = np.zeros(rod.n_dofs)
            if self.param == "end_displacement":
                v[node_slice(n - 1)] = self.direction
                v[node_slice(n)] = self.direction
            else:
                point = 0.5 * (rod.nodes[n - 1] + rod.nodes[n])
                v[node_slice(n - 1)] = np.cross(self.direction, rod.nodes[n - 1] - point)
                v[node_slice(n)] = np.cross(self.direction, rod.nodes[n] - point)
                t = rod.nodes[n] - rod.nodes[n - 1]
                v[theta_dof(n - 1)] = float(self.direction @ t) / float(np.linalg.norm(t))
            out[:] = band_matvec(hband_full, v, np.empty_like(v))[lo:hi]
        return out


def _unit(d, what: str) -> np.ndarray:
    d = np.asarray(d, dtype=float)
    if d.shape != (3,) or not np.isfinite(d).all() or np.linalg.norm(d) == 0:
        raise ValueError(f"{what} must be a nonzero 3-vector, got {d!r}")
    return d / np.linalg.norm(d)


class _FamilyLoaded:
    """A family ``value, edges -> (rod, boundary)`` (:mod:`derod.analysis.critical`) at a frozen
    number of edges as a continuation parameter: at λ the rest state, stiffness and the fixed
    unknowns (clamp poses, pinned nodes) are the family's, the free unknowns the branch's.
    ∂g/∂λ by a central difference (step ``rel_step`` · max(|λ|, 1)); g itself is exact."""

    def __init__(self, family, edges: int, name: str, rel_step: float = 1e-5):
        self.family = family
        self.edges = int(edges)
        self.param = name
        self.rel_step = rel_step
        self._cache: dict[float, tuple[Rod, Boundary]] = {}

    def member(self, lam: float) -> tuple[Rod, Boundary]:
        lam = float(lam)
        if lam not in self._cache:
            if len(self._cache) > 16:
                self._cache.pop(next(iter(self._cache)))
            rod, b = self.family(lam, self.edges)
            if rod.n_edges != self.edges:
                raise ValueError(f"the family gave {rod.n_edges} edges at {lam!r}, "
                                 f"expected {self.edges}")
            self._cache[lam] = (rod, b)
        return self._cache[lam]

    def boundary(self, lam: float) -> Boundary:
        return self.member(lam)[1]

    def apply(self, rod: Rod, lam: float) -> None:
        src, b = self.member(lam)
        for name in ("B", "C", "EA", "rest_lengths", "rest_kappa", "rest_twist"):
            setattr(rod, name, np.array(getattr(src, name)))
        rod.s_start = src.s_start
        if COMPENSATING_LOAD in src.meta:  # the member's own dead load (helix_critical)
            rod.meta[COMPENSATING_LOAD] = src.meta[COMPENSATING_LOAD]
        rod.closure = src.closure  # a closed rod: rod.twist enters through the frame's closure
        n = rod.n_edges
        for side, end in (("start", b.start), ("end", b.end)):
            if end.kind == "clamp":  # the family's clamped edge: its pose and its length
                i, k, _ = clamp_edge(n, side)
                pos, frame = clamp_frame(src, side)
                place_clamp(rod, side, pos, frame, ramp=False,
                            length=float(np.linalg.norm(src.nodes[k] - src.nodes[i])))
            elif end.kind == "pin":
                k = 0 if side == "start" else n
                rod.nodes[k] = src.nodes[k]
                rod.refresh_frames()

    def _grad_at(self, rod: Rod, lam: float, lo: int, hi: int) -> np.ndarray:
        r = rod.copy()
        self.apply(r, lam)
        q = r.q
        q[lo:hi] = rod.q[lo:hi]
        r.set_q(q)
        return RodEnergy(r, self.boundary(lam)).evaluate(r.q, 1).grad[lo:hi]

    def dg_dlam(self, rod: Rod, hband_full: np.ndarray, lo: int, hi: int,
                lam: float | None = None, g: np.ndarray | None = None) -> np.ndarray:
        """(g(λ + d) − g(λ − d))/(2d) at the free unknowns of ``rod``: two members more per
        call. Central, because near a bifurcation the bordered system is ill conditioned and
        an O(d) error in this column stalls Newton (measured on fig1a, N = 50)."""
        d = self.rel_step * max(abs(lam), 1.0)
        return (self._grad_at(rod, lam + d, lo, hi) - self._grad_at(rod, lam - d, lo, hi)) / (2 * d)


def _state(rod: Rod, lam: float, loaded, pins: np.ndarray, dg: np.ndarray | None = None):
    """(g, H, ∂g/∂λ, lo, hi) on the free unknowns at (rod, λ); the unknowns ``pins`` (indices
    into the free range: the phase condition) are held, their rows and columns replaced by
    the identity and their entries of g and ∂g/∂λ set to 0. ``dg``: a ∂g/∂λ to use instead
    (a family's difference quotient, frozen inside one corrector)."""
    rod.refresh_frames()
    boundary = loaded.boundary(lam)
    lo, hi = boundary.free_range(rod.n_edges, rod.closed)
    ev = RodEnergy(rod, boundary).evaluate(rod.q, 2)
    H = free_dofs(boundary, rod.n_edges, rod.closed).hessian(ev.hband, ev.coupling)
    if dg is not None:
        b = dg if dg.size else np.zeros(hi - lo)
    elif isinstance(loaded, _FamilyLoaded):
        b = loaded.dg_dlam(rod, ev.hband, lo, hi, lam, ev.grad[lo:hi])
    else:
        b = loaded.dg_dlam(rod, ev.hband, lo, hi)
    g = ev.grad[lo:hi].copy()
    if pins.size:
        H = _pin_band(H, pins)
        g[pins] = 0.0
        b = np.array(b)
        b[pins] = 0.0
    return g, H, b, lo, hi


def _pin_band(H: Hessian, pins: np.ndarray) -> Hessian:
    """H with the rows and columns ``pins`` replaced by those of the identity."""
    cp = H.coupling
    if cp is not None:
        keep = ~(np.isin(cp.rows, pins) | np.isin(cp.cols, pins))
        cp = Coupling(cp.rows[keep], cp.cols[keep], cp.vals[keep])
    out = np.array(H.band)
    ku = out.shape[0] - 1
    n = out.shape[1]
    for i in pins:
        out[:, i] = 0.0  # column i: H[r, i], r in [i − ku, i]
        for c in range(i + 1, min(n, i + ku + 1)):  # row i: H[i, c], c in (i, i + ku]
            out[ku + i - c, c] = 0.0
        out[ku, i] = 1.0
    return Hessian(out, cp)


def _phase_pins(sp) -> np.ndarray:
    """One held unknown per symmetry zero mode (the phase condition q_I = q_I(predicted)):
    the pivots of a column-pivoted QR of Zᵀ, so that Z[I, :] is well conditioned."""
    Z = sp.zero_modes
    if Z is None or Z.shape[1] == 0:
        return np.zeros(0, dtype=int)
    _, _, piv = sla.qr(Z.T, mode="economic", pivoting=True)
    return np.sort(piv[: Z.shape[1]])


def _tangent(H, b, prev=None):
    z = H.lu_solve(-b)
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
    tol: float | None = None,
    k: int = 3,
    direction: tuple[float, float, float] | None = None,
    switch: bool = True,
    callback: Callable[[BranchPoint], None] | None = None,
    rtol: float = DEFAULT_RTOL,
    family=None,
    locate: bool = True,
    first_only: bool = False,
    steps: int = 40,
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
    initial tangent); it adapts to the corrector, up to 4 times the initial step. Every change of
    the Morse index is located (``locate``) on the branch and classified (fold or
    bifurcation); ``first_only`` stops after the first. A phase condition (one held unknown
    per symmetry zero mode) removes neutral modes from the corrector.
    """
    if family is not None:
        loaded = _FamilyLoaded(family, rod.n_edges, param)
    else:
        loaded = _Loaded(rod, boundary, param, direction)
    r = rod.copy()
    loaded.apply(r, start)

    def tol_at(rr, ll):
        return resolve_tol(rr, loaded.boundary(ll), tol, rtol)[0]

    def tol_locate(rr, ll):
        # the points of a critical-point search: LOCATE_TIGHTEN times tighter, above round-off
        t = tol_at(rr, ll)
        # never looser than a point of the branch (whose tol obeys the acceptance rule)
        return min(max(t / LOCATE_TIGHTEN, ROUNDOFF_FACTOR * roundoff_floor(rr)), t)

    b0 = loaded.boundary(start)
    res = relax(r, b0, "newton", tol=tol, rtol=rtol, max_iter=60)
    if not res.accepted:
        return Continuation(param, [], [], "failed", f"no equilibrium at the start: {res.message}")
    r = res.rod
    sign = 1.0 if stop >= start else -1.0
    lam = start
    points: list[BranchPoint] = []
    critical: list[dict] = []
    branch = 0
    kk = max(k, 2)

    def record(rr, ll, resid, tau_l, notify=True):
        sp = spectrum(rr, loaded.boundary(ll), k=kk, vectors=True, warn=False)
        p = BranchPoint(float(ll), rr.copy(), sp.eigenvalues, sp.morse_index, resid, branch,
                        sp.nullity, float(tau_l))
        points.append(p)
        if notify and callback is not None:
            callback(p)
        return sp

    pins = np.zeros(0, dtype=int)
    g, H, b, lo, hi = _state(r, lam, loaded, pins)
    sp = spectrum(r, loaded.boundary(lam), k=kk, vectors=True, warn=False)
    pins = _phase_pins(sp)
    g, H, b, lo, hi = _state(r, lam, loaded, pins)
    tau = _tangent(H, b)
    if tau is None:
        return Continuation(param, points, critical, "failed",
                            f"singular Hessian at the start ({param} = {start:.6g}): the start "
                            "is a critical point; start slightly before or after it")
    if tau[-1] * sign < 0:
        tau = -tau
    ds = abs(ds) if ds else abs(stop - start) / (steps * max(abs(tau[-1]), 1e-6))
    ds_max = 4.0 * ds
    sp = record(r, lam, res.residual, tau[-1])
    status, message = "done", ""  # every way out of the loop below says why
    switched = False
    probe = None  # a step being redone shorter: {"step", "retries", "gave_up"}
    while True:
        if (lam - stop) * sign >= 0:
            # the last step is aimed slightly past stop, so that it is reached
            message = f"reached {param} = {lam:.8g}, past the end of the range {stop:g}"
            break
        if len(points) >= max_points:
            status, message = "stopped", (f"max_points={max_points} reached at {param} = "
                                          f"{lam:.6g}: raise max_points or the step ds")
            break
        # do not step far past stop
        step = ds
        if tau[-1] * sign > 0:
            step = min(ds, 1.05 * (stop - lam) / tau[-1]) if tau[-1] != 0 else ds
            step = max(step, 1e-3 * ds)
        new = _corrector(r, lam, tau, step, loaded, tol_at, pins)
        if new is None:
            if probe is not None and not probe["gave_up"] and ds * 0.5 < probe["step"] / 64:
                # the shorter steps fail too: a bifurcation point, where the bordered system
                # is singular, not a jumped fold. Step over it as first tried.
                probe["gave_up"] = True
                ds = probe["step"]
                continue
            ds *= 0.5
            if ds < 1e-8 * abs(stop - start):
                status, message = "failed", (
                    f"the corrector failed even with tiny steps at {param} = {lam:.6g} "
                    f"(residual tolerance {tol_at(r, lam):.2e}): set a larger tol or rtol")
                break
            continue
        r_new, lam_new, iters = new
        prev_sp, prev_pt = sp, points[-1]
        g, H, b, lo, hi = _state(r_new, lam_new, loaded, pins)
        t_new = _tangent(H, b, tau)
        if t_new is None:
            status, message = "failed", f"singular Hessian at {param} = {lam_new:.6g}"
            break
        sp = record(r_new, lam_new, float(np.max(np.abs(g))) if g.size else 0.0, t_new[-1],
                    notify=False)
        index = points[-1].morse_index
        if index != prev_pt.morse_index:
            cr = _critical(r, lam, tau, step, loaded, tol_locate, pins, prev_pt, points[-1],
                           prev_sp, sp, branch, locate, tol_loose=tol_at)
            if locate and not cr["resolved"] and (probe is None or not probe["gave_up"]) \
                    and (probe is None or probe["retries"] < MAX_RETRIES):
                # the search lost the branch inside the step: typically the step jumped over
                # a fold onto another branch (seen on fig1a near L = 95.2, a fold inside a
                # step of 0.4). Redo it shorter.
                probe = probe or {"step": step, "retries": 0, "gave_up": False}
                probe["retries"] += 1
                points.pop()
                sp = prev_sp
                ds = step / 4
                continue
            critical.append(cr)
            probe = None
        if callback is not None:
            callback(points[-1])
        if index != prev_pt.morse_index:
            if first_only:
                status, message = "done", f"located the first critical point ({cr['kind']})"
                break
            if switch and not switched and index > prev_pt.morse_index and \
                    cr["kind"] == "bifurcation":
                j = min(index, prev_pt.morse_index)
                jumped = _switch(r_new, lam_new, sp, j, loaded, tol_at(r_new, lam_new))
                if jumped is not None:
                    switched = True
                    branch = 1
                    r_new = jumped
                    sp = spectrum(r_new, loaded.boundary(lam_new), k=kk, vectors=True,
                                  warn=False)
                    pins = _phase_pins(sp)
                    g, H, b, lo, hi = _state(r_new, lam_new, loaded, pins)
                    t_new = _tangent(H, b)
                    if t_new is None:
                        status, message = "failed", ("singular Hessian on the new branch at "
                                                     f"{param} = {lam_new:.6g}")
                        break
                    if t_new[-1] * sign < 0:  # keep going towards stop
                        t_new = -t_new
                    sp = record(r_new, lam_new, float(np.max(np.abs(g))), t_new[-1])
        new_pins = _phase_pins(sp)
        if not np.array_equal(new_pins, pins):
            pins = new_pins
            g, H, b, lo, hi = _state(r_new, lam_new, loaded, pins)
            t2 = _tangent(H, b, t_new)
            t_new = t2 if t2 is not None else t_new
        tau, r, lam = t_new, r_new, lam_new
        ds = min(ds * 1.5, ds_max) if iters <= 6 else (ds * 0.5 if iters > 10 else ds)
    return Continuation(param, points, critical, status, message)


#: a corrected point may lie at most this fraction of the step from its predictor: a smooth
#: branch is within κ ds²/2 of it, so this bounds the turn of one step to about 0.2 rad, and a
#: corrector that lands farther has jumped to another branch (measured near the transcritical
#: crossing of fig1b-like helices: 0.2–0.23 on a jump, 0.03 on the steps of one branch)
MAX_MOVE = 0.1


def _corrector(rod: Rod, lam: float, tau: np.ndarray, ds: float, loaded, tol_at,
               pins: np.ndarray, max_iter: int = 14, max_move: float = MAX_MOVE,
               along: np.ndarray | None = None):
    """Newton on g = 0, τ·(y − y_pred) = 0 from the predictor y_pred = (q, λ) + ds τ (or the
    point of the line along ``along`` on that hyperplane: the local tangent when τ is
    another point's); (rod, λ, iterations), or None if it does not converge, leaves the
    family's range or lands more than ``max_move`` · |ds| from the predictor (another
    branch)."""
    step = ds * tau if along is None else along * (ds / float(tau @ along))
    try:
        got = _newton_corrector(rod, lam, tau, step, loaded, tol_at, pins, max_iter)
        if got is None:
            return None
        lo, hi = loaded.boundary(lam).free_range(rod.n_edges, rod.closed)
        move = np.concatenate([got[0].q[lo:hi] - rod.q[lo:hi], [got[1] - lam]]) - step
        return got if float(np.linalg.norm(move)) <= max_move * abs(ds) else None
    except (DerodError, ValueError, FloatingPointError, np.linalg.LinAlgError):
        return None


def _newton_corrector(rod: Rod, lam: float, tau: np.ndarray, step: np.ndarray, loaded,
                      tol_at, pins: np.ndarray, max_iter: int):
    """The corrector from the predictor (q, λ) + ``step`` on the hyperplane through it normal
    to τ."""
    r = rod.copy()
    lo, hi = loaded.boundary(lam).free_range(r.n_edges, r.closed)
    q0 = r.q
    y_pred_q = q0[lo:hi] + step[:-1]
    lam_pred = lam + step[-1]
    ds = float(np.linalg.norm(step))
    q = q0.copy()
    q[lo:hi] = y_pred_q
    r.set_q(q)
    lam_c = lam_pred
    loaded.apply(r, lam_c)
    tol_c = tol_at(r, lam_c)
    family = isinstance(loaded, _FamilyLoaded)
    fixed_lam = False
    history: list[float] = []
    for it in range(1, max_iter + 1):
        # fixed λ: no ∂g/∂λ needed (for a family it costs two more members)
        g, H, b, lo, hi = _state(r, lam_c, loaded, pins, np.zeros(0) if fixed_lam else None)
        if not np.isfinite(g).all():
            return None
        qf = r.q[lo:hi]
        resid = float(tau[:-1] @ (qf - y_pred_q) + tau[-1] * (lam_c - lam_pred))
        gmax = float(np.max(np.abs(g))) if g.size else 0.0
        if gmax <= tol_c and (fixed_lam or abs(resid) <= 1e-10 * max(1.0, abs(ds))):
            return r, lam_c, it
        history.append(gmax)
        if len(history) >= 3 and history[-1] > history[-2] > history[-3]:
            return None  # diverging: a smaller step will do better than more iterations
        y1 = H.lu_solve(-g)
        if fixed_lam and y1 is not None:
            q = r.q
            q[lo:hi] += y1
            r.set_q(q)
            loaded.apply(r, lam_c)
            continue
        y2 = H.lu_solve(-b)
        if y1 is None or y2 is None:
            return None
        denom = float(tau[:-1] @ y2 + tau[-1])
        if denom == 0.0:
            return None
        dlam = (-resid - float(tau[:-1] @ y1)) / denom
        if family and abs(dlam) <= 1e-11 * max(1.0, abs(lam_c)):
            # λ has settled: a family member is sampled from a closed form whose round-off
            # moves g by more than tol when λ changes in its last digits, so finish at this
            # λ by Newton in q alone (the point is an equilibrium at λ, on the branch)
            fixed_lam = True
            dlam = 0.0
        dq = y1 + dlam * y2
        q = r.q
        q[lo:hi] += dq
        r.set_q(q)
        lam_c += dlam
        loaded.apply(r, lam_c)
        tol_c = tol_at(r, lam_c)
    return None


#: a step whose critical point could not be located is redone this many times, each 4×
#: shorter, before the point is reported unresolved (or once the shorter steps fail: then
#: the original step is taken)
MAX_RETRIES = 3
#: critical values are located to this relative accuracy in the parameter
LOCATE_RTOL = 1e-8
#: the equilibria of that search are this many times tighter than the branch's (the test
#: function, an eigenvalue, is only as accurate as the state)
LOCATE_TIGHTEN = 1e3


def _critical(r0, lam0, tau0, s1, loaded, tol_at, pins, p0: BranchPoint, p1: BranchPoint,
              sp0, sp1, branch: int, locate: bool, tol_loose=None) -> dict:
    """The critical point between branch points p0 (at arclength 0) and p1 (at s1 along τ0):
    a root of the test function φ(s) = the eigenvalue that changes sign (number
    min(index₀, index₁) on the complement of the zero modes), at Newton-corrected points of
    the branch, by Brent's method (safeguarded secant/bisection). Kind: a fold when dλ/ds
    changes sign between p0 and p1 (the branch turns back), else a bifurcation."""
    a, b = p0.morse_index, p1.morse_index
    j = min(a, b)
    kind = "fold" if p0.tangent_param * p1.tangent_param < 0 else "bifurcation"
    out = {"value": float(p1.param), "bracket": sorted([float(p0.param), float(p1.param)]),
           "morse_before": a, "morse_after": b, "index_change": b - a,
           "multiplicity": abs(b - a), "branch": branch, "kind": kind, "resolved": False,
           "reason": None, "eigenvalue": None}
    if not locate:
        out["reason"] = "not located (locate=False)"
        return out
    cache: dict[float, tuple | None] = {}
    kk = max(len(sp0.eigenvalues), len(sp1.eigenvalues), j + 2)

    tangents: dict[float, np.ndarray | None] = {0.0: tau0}

    def correct(sc, step):
        rc, lc = cache[sc][0], cache[sc][1]
        if sc not in tangents:  # the branch's own tangent there: the predictor's direction
            _, H, b, _, _ = _state(rc, lc, loaded, pins)
            tangents[sc] = _tangent(H, b, tau0)
        along = tangents[sc]
        if along is not None and float(tau0 @ along) < 0.5:
            along = None  # turned by more than 60° from τ0: s is no longer a coordinate there
        # a long move from the predictor is a jump to another branch; near the root the
        # steps are tiny and the points' own error (along the nearly singular mode) is larger
        # than any fraction of them, so only the longer steps are checked
        move = 3 * MAX_MOVE if abs(step) >= abs(s1) / 16 else np.inf
        got = _corrector(rc, lc, tau0, step, loaded, tol_at, pins, max_iter=14, along=along,
                         max_move=move)
        if got is None and tol_loose is not None:  # the tight tol may be below reach
            got = _corrector(rc, lc, tau0, step, loaded, tol_loose, pins, max_iter=14,
                             along=along, max_move=move)
        return got

    def at(s: float, depth: int = 0):
        if s not in cache:
            # start from the nearest point already on the branch: its hyperplane
            # τ0·(y − y0) = s_c shifted by s − s_c is the one wanted
            known = sorted((c for c, v in cache.items() if v is not None),
                           key=lambda c: abs(c - s))
            sc = known[0]
            got = correct(sc, s - sc)
            for other in known[1:3] if got is None else ():
                # the nearest may sit on the critical point itself (the bordered system is
                # singular at a bifurcation: measured on fig1a at 768 edges, every correction
                # from a point 1e-9 from it failed): start from the next ones instead
                got = correct(other, s - other)
                if got is not None:
                    break
            if got is None and depth < 3:
                # a curved branch (near a fold): walk there through the midpoint
                mid = 0.5 * (sc + s)
                if at(mid, depth + 1) is not None:
                    got = correct(mid, s - mid)
            if got is None:
                cache[s] = None
            else:
                rr, ll, _ = got
                sp = spectrum(rr, loaded.boundary(ll), k=kk, vectors=False, warn=False)
                cache[s] = (rr, ll, sp)
        return cache[s]

    def value(sp, jj):
        return float(sp.eigenvalues[jj]) if jj < len(sp.eigenvalues) else None

    cache[0.0] = (r0, lam0, sp0)
    cache[s1] = (p1.rod, p1.param, sp1)
    lo_s, hi_s = 0.0, s1
    f0, f1 = value(sp0, j), value(sp1, j)
    same_sign = f0 is not None and f1 is not None and np.sign(f0) == np.sign(f1)
    for f, sp_, p_, other in ((f0, sp0, p0, p1), (f1, sp1, p1, p0)):
        if same_sign and abs(f) <= sp_.zero_window:
            # an end of the step is itself critical to round-off (its eigenvalue inside the
            # zero window, so not counted in its index): seen at a fold of fig1b at h/2, a
            # branch point 1e-9 from it. A fold if the branch is (nearly) vertical there.
            fold = abs(p_.tangent_param) <= 1e-2 * abs(other.tangent_param)
            out.update(value=float(p_.param), resolved=True, eigenvalue=float(f),
                       kind="fold" if fold else "bifurcation", arclength_tol=0.0)
            return out
    if f0 is None or f1 is None or np.sign(f0) == np.sign(f1):
        # more than one eigenvalue moved in this step: find the first of 8 sub-steps where
        # the index changes, and the eigenvalue that changes sign there
        prev_s, prev_index, found = 0.0, a, False
        for i in range(1, 9):
            si = s1 * i / 8 if i < 8 else s1
            got = at(si)
            if got is None:
                break
            idx = got[2].morse_index
            if idx != prev_index:
                j = min(prev_index, idx)
                f0, f1 = value(at(prev_s)[2], j), value(got[2], j)
                lo_s, hi_s = prev_s, si
                found = f0 is not None and f1 is not None and np.sign(f0) != np.sign(f1)
                out.update(morse_before=prev_index, morse_after=idx,
                           index_change=idx - prev_index, multiplicity=abs(idx - prev_index))
                break
            prev_s, prev_index = si, idx
        if not found:
            out["reason"] = ("no eigenvalue changes sign alone inside the step (several "
                             "crossings close together): use a smaller step ds")
            return out

    def phi(s: float) -> float | None:
        got = at(s)
        return None if got is None else float(got[2].eigenvalues[j])

    scale = max(abs(p0.param), abs(p1.param), 1e-300)
    # the parameter moves by |dλ/ds| per unit of s (≤ 1); at a fold it is quadratic in s
    xtol = LOCATE_RTOL * 0.1 * scale / max(abs(tau0[-1]), 1e-3) if kind == "bifurcation" \
        else np.sqrt(LOCATE_RTOL * 0.1 * scale) * abs(s1) ** 0.5 * 1e-2
    xtol = max(xtol, 4 * np.spacing(abs(s1)))
    s_star, failed_at, ends = _bracketed_root(phi, lo_s, f0, hi_s, f1, xtol)
    if s_star is None:
        out["reason"] = (f"the corrector lost the branch at arclength {failed_at:.3g} inside "
                         "the step and at every fallback point: use a smaller step ds or a "
                         "looser tol")
        return out
    got = at(s_star)
    if got is None:  # the root's own point did not converge: the nearest one found (≤ xtol)
        got = cache[min((c for c, v in cache.items() if v is not None),
                        key=lambda c: abs(c - s_star))]
    rr, ll, sp = got
    # the two last points of the search lie on one branch: there they are much closer than
    # the step's two ends (the branch between them is a part of the branch inside the step),
    # while a step that crossed between two nearby branches (the two halves of an imperfect
    # bifurcation) puts a jump of φ between them, which the search converges to (seen on
    # fig1b at h/2: 9.2 apart at 3e-7 in s; at the true fold 5e-3 apart at 3e-6)
    ya, yb = cache.get(ends[0]), cache.get(ends[1])
    if ya is not None and yb is not None:
        lo, hi = loaded.boundary(ll).free_range(rr.n_edges, rr.closed)

        def dist(u, v) -> float:
            return float(np.linalg.norm(np.concatenate([u[0].q[lo:hi] - v[0].q[lo:hi],
                                                        [u[1] - v[1]]])))

        dy, chord = dist(ya, yb), dist(cache[0.0], cache[s1])
        if dy > 0.5 * chord:
            out["reason"] = (f"the eigenvalue's sign change inside the step is a jump between "
                             f"two branches ({dy:.3g} apart at the change, the step's ends "
                             f"{chord:.3g}), not a critical point: use a smaller step ds")
            return out
    out.update(value=float(ll), resolved=True, eigenvalue=float(sp.eigenvalues[j]),
               arclength_tol=float(xtol),
               bracket=[min(out["bracket"][0], float(ll)), max(out["bracket"][1], float(ll))])
    if kind == "bifurcation":
        # a multiple critical eigenvalue (symmetry) crosses together: count those at zero
        ev = np.abs(sp.eigenvalues)
        gap = max(abs(f0), abs(f1))
        out["multiplicity"] = max(int(np.sum(ev <= 1e-3 * gap)), 1)
    return out


def _bracketed_root(phi, a: float, fa: float, b: float, fb: float, xtol: float,
                    max_iter: int = 100) -> tuple[float | None, float, tuple[float, float]]:
    """A root of phi in the bracket [a, b] (fa·fb < 0) to ``xtol``: Illinois (regula falsi
    with the stale end's value halved, superlinear), tolerant of points where phi cannot be
    evaluated (None: the corrector did not converge there, e.g. right at a bifurcation, where
    the bordered system is singular): other points of the bracket are tried instead.
    (root or None, where it last failed, the last bracket)."""
    side = 0
    failed_at = float("nan")
    for _ in range(max_iter):
        if abs(b - a) <= xtol:
            return (a * fb - b * fa) / (fb - fa), failed_at, (a, b)
        m = (a * fb - b * fa) / (fb - fa)
        lo, hi = min(a, b), max(a, b)
        if not (lo + 0.01 * (hi - lo) < m < hi - 0.01 * (hi - lo)) and abs(b - a) > 8 * xtol:
            m = 0.5 * (a + b)
        fm = phi(m)
        if fm is None:
            failed_at = m
            for frac in (0.5, 0.25, 0.75, 0.125, 0.875):
                m = a + frac * (b - a)
                fm = phi(m)
                if fm is not None:
                    break
            if fm is None:
                return None, failed_at, (a, b)
        if fm == 0.0:
            return m, failed_at, (m, m)
        if np.sign(fm) == np.sign(fa):
            a, fa = m, fm
            if side == -1:
                fb *= 0.5
            side = -1
        else:
            b, fb = m, fm
            if side == 1:
                fa *= 0.5
            side = 1
    return (None if abs(b - a) > 100 * xtol else (a * fb - b * fa) / (fb - fa)), failed_at, (a, b)


def _switch(rod: Rod, lam: float, sp, j: int, loaded, tol: float):
    """Push along the critical mode j and descend the energy at fixed λ; the new equilibrium
    if it differs from the trivial one (else None)."""
    b = loaded.boundary(lam)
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
