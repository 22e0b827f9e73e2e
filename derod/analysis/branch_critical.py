"""A critical point inside one continuation step (:mod:`derod.analysis.continuation`): the
root of the eigenvalue that changes sign between two branch points, at corrected points of the
branch, classified as a fold (the branch turns back in λ) or a bifurcation.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from derod.analysis.branch_corrector import MAX_MOVE, branch_state, branch_tangent, corrector
from derod.analysis.spectrum import spectrum
from derod.energy.free_dofs import free_dofs

if TYPE_CHECKING:
    from derod.analysis.continuation import BranchPoint


#: critical values are located to this relative accuracy in the parameter
LOCATE_RTOL = 1e-8
#: the equilibria of that search are this many times tighter than the branch's (the test
#: function, an eigenvalue, is only as accurate as the state)
LOCATE_TIGHTEN = 1e3


def locate_critical(r0, lam0, tau0, s1, loaded, tol_at, pins, p0: BranchPoint,
                    p1: BranchPoint, sp0, sp1, branch: int, locate: bool,
                    tol_loose=None) -> dict:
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
    search = _StepSearch(r0, lam0, tau0, s1, loaded, tol_at, pins, p1, sp0, sp1, j, tol_loose)
    f0, f1 = _eigenvalue(sp0, j), _eigenvalue(sp1, j)
    if _an_end_is_critical(out, f0, f1, p0, p1, sp0, sp1):
        return out
    lo_s, hi_s = 0.0, s1
    if f0 is None or f1 is None or np.sign(f0) == np.sign(f1):
        got = _sub_step_with_the_change(search, out, a, s1)
        if got is None:
            out["reason"] = ("no eigenvalue changes sign alone inside the step (several "
                             "crossings close together): use a smaller step ds")
            return out
        j, lo_s, hi_s, f0, f1 = got
    xtol = _root_tolerance(kind, p0, p1, tau0, s1)
    s_star, failed_at, ends = _bracketed_root(lambda s: search.phi(s, j), lo_s, f0, hi_s, f1,
                                              xtol)
    if s_star is None:
        out["reason"] = (f"the corrector lost the branch at arclength {failed_at:.3g} inside "
                         "the step and at every fallback point: use a smaller step ds or a "
                         "looser tol")
        return out
    rr, ll, sp = search.nearest(s_star)
    jump = search.jump_between_branches(ends, rr, ll)
    if jump is not None:
        out["reason"] = jump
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


def _eigenvalue(sp, j: int) -> float | None:
    """Eigenvalue number ``j`` of a spectrum (None if it has fewer)."""
    return float(sp.eigenvalues[j]) if j < len(sp.eigenvalues) else None


class _StepSearch:
    """Corrected points of the branch inside one step, by their arclength s along τ0 from
    the first point (0) to the second (s1), each with its spectrum, computed once."""

    def __init__(self, r0, lam0, tau0, s1, loaded, tol_at, pins, p1, sp0, sp1, j: int,
                 tol_loose):
        self.tau0, self.s1, self.loaded, self.tol_at, self.pins = tau0, s1, loaded, tol_at, pins
        self.tol_loose = tol_loose
        self.kk = max(len(sp0.eigenvalues), len(sp1.eigenvalues), j + 2)
        self.cache: dict[float, tuple | None] = {0.0: (r0, lam0, sp0), s1: (p1.rod, p1.param,
                                                                             sp1)}
        self.tangents: dict[float, np.ndarray | None] = {0.0: tau0}

    def correct(self, sc: float, step: float):
        """The corrector from the known point at ``sc`` by ``step`` along τ0."""
        rc, lc = self.cache[sc][0], self.cache[sc][1]
        if sc not in self.tangents:  # the branch's own tangent there: the predictor's direction
            _, H, b, _ = branch_state(rc, lc, self.loaded, self.pins)
            self.tangents[sc] = branch_tangent(H, b, self.tau0)
        along = self.tangents[sc]
        if along is not None and float(self.tau0 @ along) < 0.5:
            along = None  # turned by more than 60° from τ0: s is no longer a coordinate there
        # a long move from the predictor is a jump to another branch; near the root the
        # steps are tiny and the points' own error (along the nearly singular mode) is larger
        # than any fraction of them, so only the longer steps are checked
        move = 3 * MAX_MOVE if abs(step) >= abs(self.s1) / 16 else np.inf
        got = corrector(rc, lc, self.tau0, step, self.loaded, self.tol_at, self.pins,
                        max_iter=14, along=along, max_move=move)
        if got is None and self.tol_loose is not None:  # the tight tol may be below reach
            got = corrector(rc, lc, self.tau0, step, self.loaded, self.tol_loose, self.pins,
                            max_iter=14, along=along, max_move=move)
        return got

    def at(self, s: float, depth: int = 0):
        """(rod, λ, spectrum) of the branch at ``s``, or None where the corrector fails."""
        cache = self.cache
        if s not in cache:
            # start from the nearest point already on the branch: its hyperplane
            # τ0·(y − y0) = s_c shifted by s − s_c is the one wanted
            known = sorted((c for c, v in cache.items() if v is not None),
                           key=lambda c: abs(c - s))
            sc = known[0]
            got = self.correct(sc, s - sc)
            for other in known[1:3] if got is None else ():
                # the nearest may sit on the critical point itself (the bordered system is
                # singular at a bifurcation: measured on fig1a at 768 edges, every correction
                # from a point 1e-9 from it failed): start from the next ones instead
                got = self.correct(other, s - other)
                if got is not None:
                    break
            if got is None and depth < 3:
                # a curved branch (near a fold): walk there through the midpoint
                mid = 0.5 * (sc + s)
                if self.at(mid, depth + 1) is not None:
                    got = self.correct(mid, s - mid)
            if got is None:
                cache[s] = None
            else:
                rr, ll, _ = got
                sp = spectrum(rr, self.loaded.boundary(ll), k=self.kk, vectors=False,
                              warn=False)
                cache[s] = (rr, ll, sp)
        return cache[s]

    def phi(self, s: float, j: int) -> float | None:
        """The test function: eigenvalue number ``j`` at ``s``."""
        got = self.at(s)
        return None if got is None else float(got[2].eigenvalues[j])

    def nearest(self, s: float):
        """The point at ``s``, or if its corrector did not converge the nearest one found."""
        got = self.at(s)
        if got is None:
            got = self.cache[min((c for c, v in self.cache.items() if v is not None),
                                 key=lambda c: abs(c - s))]
        return got

    def jump_between_branches(self, ends: tuple[float, float], rr, ll) -> str | None:
        """Why the root found is no critical point, if it is a jump of φ between two nearby
        branches: the two last points of the search lie on one branch, where they are much
        closer than the step's two ends, while a step that crossed between two nearby
        branches (the two halves of an imperfect bifurcation) puts a jump of φ between them,
        which the search converges to (seen on fig1b at h/2: 9.2 apart at 3e-7 in s; at the
        true fold 5e-3 apart at 3e-6). None: on one branch."""
        ya, yb = self.cache.get(ends[0]), self.cache.get(ends[1])
        if ya is None or yb is None:
            return None
        free = free_dofs(self.loaded.boundary(ll), rr.n_edges, rr.closed)

        def dist(u, v) -> float:
            return float(np.linalg.norm(np.concatenate([free.values(u[0].q) - free.values(v[0].q),
                                                        [u[1] - v[1]]])))

        dy, chord = dist(ya, yb), dist(self.cache[0.0], self.cache[self.s1])
        if dy > 0.5 * chord:
            return (f"the eigenvalue's sign change inside the step is a jump between two "
                    f"branches ({dy:.3g} apart at the change, the step's ends {chord:.3g}), "
                    "not a critical point: use a smaller step ds")
        return None


def _an_end_is_critical(out: dict, f0, f1, p0, p1, sp0, sp1) -> bool:
    """An end of the step itself critical to round-off (its eigenvalue inside the zero
    window, so not counted in its index; seen at a fold of fig1b at h/2, a branch point 1e-9
    from it): ``out`` updated with it, a fold if the branch is (nearly) vertical there."""
    if f0 is None or f1 is None or np.sign(f0) != np.sign(f1):
        return False
    for f, sp_, p_, other in ((f0, sp0, p0, p1), (f1, sp1, p1, p0)):
        if abs(f) <= sp_.zero_window:
            fold = abs(p_.tangent_param) <= 1e-2 * abs(other.tangent_param)
            out.update(value=float(p_.param), resolved=True, eigenvalue=float(f),
                       kind="fold" if fold else "bifurcation", arclength_tol=0.0)
            return True
    return False


def _sub_step_with_the_change(search: _StepSearch, out: dict, a: int, s1: float):
    """More than one eigenvalue moved in the step: the first of 8 sub-steps where the index
    changes (``out``'s indices updated to it), as (the eigenvalue number that changes sign
    there, the sub-step's ends, its values there), or None if none changes sign alone."""
    prev_s, prev_index = 0.0, a
    for i in range(1, 9):
        si = s1 * i / 8 if i < 8 else s1
        got = search.at(si)
        if got is None:
            return None
        idx = got[2].morse_index
        if idx != prev_index:
            j = min(prev_index, idx)
            f0, f1 = _eigenvalue(search.at(prev_s)[2], j), _eigenvalue(got[2], j)
            out.update(morse_before=prev_index, morse_after=idx,
                       index_change=idx - prev_index, multiplicity=abs(idx - prev_index))
            if f0 is None or f1 is None or np.sign(f0) == np.sign(f1):
                return None
            return j, prev_s, si, f0, f1
        prev_s, prev_index = si, idx
    return None


def _root_tolerance(kind: str, p0, p1, tau0, s1: float) -> float:
    """The arclength tolerance of the root for LOCATE_RTOL in the parameter: λ moves by
    |dλ/ds| per unit of s (≤ 1); at a fold it is quadratic in s."""
    scale = max(abs(p0.param), abs(p1.param), 1e-300)
    xtol = LOCATE_RTOL * 0.1 * scale / max(abs(tau0[-1]), 1e-3) if kind == "bifurcation" \
        else np.sqrt(LOCATE_RTOL * 0.1 * scale) * abs(s1) ** 0.5 * 1e-2
    return max(xtol, 4 * np.spacing(abs(s1)))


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
