"""One step along an equilibrium branch g(q, λ) = 0 (:mod:`derod.analysis.continuation`): the
state on the free unknowns (g, the banded H, ∂g/∂λ), the phase condition that holds one unknown
per symmetry zero mode, the unit tangent τ of the branch in (q, λ), and the corrector: Newton
on the bordered system [H, ∂g/∂λ; τ_qᵀ, τ_λ] (δq, δλ) = −(g, τ·(y − y_pred)) by two banded
solves (Keller's block elimination), so folds in λ do not stop the branch. With self-contact
on, the predictor and every corrector update are capped by the contact term's time-of-impact
guard (:func:`guarded_fraction`), so no step of a branch passes the rod through itself.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla

from derod.analysis.branch_parameter import FamilyParameter
from derod.energy.contact import ContactTerm
from derod.energy.contact import build as build_contact
from derod.energy.free_dofs import FreeDofs, free_dofs
from derod.energy.linalg import Hessian
from derod.energy.rod_energy import RodEnergy
from derod.energy.term import Coupling
from derod.errors import DerodError
from derod.model.rod import Rod


def branch_state(rod: Rod, lam: float, loaded, pins: np.ndarray, dg: np.ndarray | None = None):
    """(g, H, ∂g/∂λ, free) on the free unknowns ``free`` (a
    :class:`~derod.energy.free_dofs.FreeDofs`) at (rod, λ); the unknowns ``pins`` (indices
    among the free ones: the phase condition) are held, their rows and columns replaced by
    the identity and their entries of g and ∂g/∂λ set to 0. ``dg``: a ∂g/∂λ to use instead
    (a family's difference quotient, frozen inside one corrector)."""
    rod.refresh_frames()
    boundary = loaded.boundary(lam)
    free = free_dofs(boundary, rod.n_edges, rod.closed)
    ev = RodEnergy(rod, boundary).evaluate(rod.q, 2)
    H = free.hessian(ev.hband, ev.coupling)
    if dg is not None:
        b = dg if dg.size else np.zeros(free.size)
    elif isinstance(loaded, FamilyParameter):
        b = loaded.dg_dlam(rod, ev.hband, free, lam, coupling=ev.coupling)
    else:
        b = loaded.dg_dlam(rod, ev.hband, free, ev.coupling)
    g = free.take(ev.grad).copy()
    if pins.size:
        H = _pin_band(H, pins)
        g[pins] = 0.0
        b = np.array(b)
        b[pins] = 0.0
    return g, H, b, free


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


def phase_pins(sp) -> np.ndarray:
    """One held unknown per symmetry zero mode (the phase condition q_I = q_I(predicted)):
    the pivots of a column-pivoted QR of Zᵀ, so that Z[I, :] is well conditioned."""
    Z = sp.zero_modes
    if Z is None or Z.shape[1] == 0:
        return np.zeros(0, dtype=int)
    _, _, piv = sla.qr(Z.T, mode="economic", pivoting=True)
    return np.sort(piv[: Z.shape[1]])


def guarded_fraction(term: ContactTerm | None, rod: Rod, q_to: np.ndarray) -> float:
    """The largest τ ∈ [0, 1] of the straight move from ``rod.q`` to ``q_to`` (all unknowns)
    that keeps every non-excluded pair of edges short of contact (the contact term's
    time-of-impact guard, docs/physics.md "Self-contact"); 1 without contact."""
    if term is None:
        return 1.0
    return float(term.max_step_fraction(rod, rod.q, np.asarray(q_to, dtype=float) - rod.q))


def _moved(rod: Rod, free: FreeDofs, dq: np.ndarray, lam: float, loaded) -> Rod:
    """A copy of ``rod`` with dq (n_free,) added to its free unknowns and the load at λ."""
    r = rod.copy()
    r.set_q(free.step(r.q, dq))
    loaded.apply(r, lam)
    return r


def branch_tangent(H, b, prev=None):
    z = H.lu_solve(-b)
    if z is None:
        return None
    t = np.concatenate([z, [1.0]])
    t /= np.linalg.norm(t)
    if prev is not None and float(t @ prev) < 0:
        t = -t
    return t


#: a corrected point may lie at most this fraction of the step from its predictor: a smooth
#: branch is within κ ds²/2 of it, so this bounds the turn of one step to about 0.2 rad, and a
#: corrector that lands farther has jumped to another branch (measured near the transcritical
#: crossing of fig1b-like helices: 0.2–0.23 on a jump, 0.03 on the steps of one branch)
MAX_MOVE = 0.1


def corrector(rod: Rod, lam: float, tau: np.ndarray, ds: float, loaded, tol_at,
               pins: np.ndarray, max_iter: int = 14, max_move: float = MAX_MOVE,
               along: np.ndarray | None = None):
    """Newton on g = 0, τ·(y − y_pred) = 0 from the predictor y_pred = (q, λ) + ds τ (or the
    point of the line along ``along`` on that hyperplane: the local tangent when τ is
    another point's); (rod, λ, iterations), or None if it does not converge, leaves the
    family's range or lands more than ``max_move`` · |ds| from the predictor (another
    branch)."""
    step = ds * tau if along is None else along * (ds / float(tau @ along))
    try:
        contact = build_contact(rod, None)
        if contact is not None:
            # the predictor may not pass the rod through itself: shorten it to the guard's τ
            free = free_dofs(loaded.boundary(lam), rod.n_edges, rod.closed)
            cap = guarded_fraction(contact, rod, _moved(rod, free, step[:-1],
                                                        lam + step[-1], loaded).q)
            if cap <= 0.0:
                return None
            step = cap * step
            ds = cap * ds
        got = _newton_corrector(rod, lam, tau, step, loaded, tol_at, pins, max_iter)
        if got is None:
            return None
        free = free_dofs(loaded.boundary(lam), rod.n_edges, rod.closed)
        move = np.concatenate([free.values(got[0].q) - free.values(rod.q),
                               [got[1] - lam]]) - step
        return got if float(np.linalg.norm(move)) <= max_move * abs(ds) else None
    except (DerodError, ValueError, FloatingPointError, np.linalg.LinAlgError):
        return None


def _newton_corrector(rod: Rod, lam: float, tau: np.ndarray, step: np.ndarray, loaded,
                      tol_at, pins: np.ndarray, max_iter: int):
    """The corrector from the predictor (q, λ) + ``step`` on the hyperplane through it normal
    to τ."""
    r = rod.copy()
    free = free_dofs(loaded.boundary(lam), r.n_edges, r.closed)
    q0 = r.q
    y_pred_q = free.values(q0) + step[:-1]
    lam_pred = lam + step[-1]
    ds = float(np.linalg.norm(step))
    r.set_q(free.step(q0, step[:-1]))
    lam_c = lam_pred
    loaded.apply(r, lam_c)
    tol_c = tol_at(r, lam_c)
    family = isinstance(loaded, FamilyParameter)
    contact = build_contact(r, None)
    fixed_lam = False
    history: list[float] = []
    for it in range(1, max_iter + 1):
        # fixed λ: no ∂g/∂λ needed (for a family it costs two more members)
        g, H, b, free = branch_state(r, lam_c, loaded, pins, np.zeros(0) if fixed_lam else None)
        if not np.isfinite(g).all():
            return None
        qf = free.values(r.q)
        resid = float(tau[:-1] @ (qf - y_pred_q) + tau[-1] * (lam_c - lam_pred))
        gmax = float(np.max(np.abs(g))) if g.size else 0.0
        if gmax <= tol_c and (fixed_lam or abs(resid) <= 1e-10 * max(1.0, abs(ds))):
            return r, lam_c, it
        history.append(gmax)
        if len(history) >= 3 and history[-1] > history[-2] > history[-3]:
            return None  # diverging: a smaller step will do better than more iterations
        y1 = H.lu_solve(-g)
        if fixed_lam and y1 is not None:
            if contact is not None:  # a Newton update never passes the rod through itself
                y1 = y1 * guarded_fraction(contact, r, _moved(r, free, y1, lam_c, loaded).q)
            r.set_q(free.step(r.q, y1))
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
        if contact is not None:  # a Newton update never passes the rod through itself
            cap = guarded_fraction(contact, r, _moved(r, free, dq, lam_c + dlam, loaded).q)
            dq, dlam = cap * dq, cap * dlam
        r.set_q(free.step(r.q, dq))
        lam_c += dlam
        loaded.apply(r, lam_c)
        tol_c = tol_at(r, lam_c)
    return None
