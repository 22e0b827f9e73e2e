"""The critical points of a closed-form (Lancret) helix branch itself (docs/physics.md §6,
*The helix's own critical points*).

A family ``value, edges -> (rod, boundary)`` of rods sampled on the closed form
(:mod:`derod.analysis.critical`) gives, at a fixed number of edges N, the sampled helix
q_h(p) at every parameter value p. Its discrete residual g(q_h(p), p) is O(h²) (the
stretch-free sampling of :func:`derod.model.discretize.rod_on_helix` leaves only the bending
and twisting truncation); applied back as a dead generalized load on positions and angles
(:func:`compensate`; a dead load has zero Hessian) it makes q_h(p) an exact discrete
equilibrium at every p, so the helix branch *is* the sampled closed form and its bifurcations
are perfect. A critical point of that branch is then a root p* of

    λ_j(p) = j-th lowest eigenvalue of the exact Hessian on the free unknowns at q_h(p)

(mass-weighted, as :func:`derod.analysis.spectrum.spectrum`; the roots do not depend on the
weighting, Sylvester), j the index about to change: a continuous function of p at fixed N,
located by Brent's method between two values where the LDLᵀ inertia differs, independently of
the sampling density and of any path. The multiplicity is the change of the Morse index across
p*. Each point is classified from the cubic coefficient a = D³E[φ, φ, φ] along the null
vector φ (transcritical if a ≠ 0, pitchfork if a vanishes to its scale), and the branch that
bifurcates there is followed (pseudo-arclength continuation of the compensated family, started
off the helix along ±φ) to its fold: the value where a slightly imperfect real rod jumps.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass, field

import numpy as np
from scipy.optimize import brentq

from derod.analysis.spectrum import spectrum
from derod.energy.banded import lu_solve, reduce_band
from derod.energy.free_dofs import free_dofs
from derod.energy.rod_energy import COMPENSATING_LOAD, RodEnergy
from derod.kernels.assemble import band_matvec
from derod.model.boundary import Boundary
from derod.model.rod import Rod

#: value, edges (None: the family's own choice) -> (rod on the sampled closed form, boundary)
Family = Callable[[float, "int | None"], tuple[Rod, Boundary]]

#: roots of λ_j are located to this relative accuracy in the parameter
ROOT_RTOL = 1e-12
#: two roots closer than this (relative) are one critical point of higher multiplicity
SAME_ROOT_RTOL = 1e-9
#: |a| below this many times its numerical noise counts as zero (pitchfork)
CUBIC_ZERO_FACTOR = 10.0
#: the difference step of the cubic coefficient, in units of the length scale (r0)
CUBIC_STEP = 5e-2
#: off the helix (:func:`off_helix_start`): Newton has converged at round-off once this many
#: steps in a row move p by less than STEP_RTOL of it and q by less than STEP_RTOL of the
#: amplitude
STALL_STEPS = 3
STEP_RTOL = 1e-9


def compensate(rod: Rod, boundary: Boundary) -> Rod:
    """A copy of ``rod`` carrying the dead generalized load (``rod.meta[COMPENSATING_LOAD]``,
    on the free positions and angles) equal to its own free residual, so that it is an exact
    equilibrium. The load is linear in q: the Hessian, hence every eigenvalue, is unchanged;
    on the held unknowns it is zero, so the clamp reactions are those of the rod."""
    r = rod.copy()
    r.meta.pop(COMPENSATING_LOAD, None)
    ev = RodEnergy(r, boundary).evaluate(r.q, 1)
    lo, hi = boundary.free_range(r.n_edges, r.closed)
    f = np.zeros(r.n_dofs)
    f[lo:hi] = ev.grad[lo:hi]
    r.meta[COMPENSATING_LOAD] = f
    return r


def compensated(family: Family) -> Family:
    """The family whose every member carries its compensating load (:func:`compensate`)."""

    def member(value: float, edges: int | None = None) -> tuple[Rod, Boundary]:
        rod, b = family(value, edges)
        return compensate(rod, b), b

    return member


@dataclass(frozen=True)
class HelixPoint:
    """The sampled helix at ``value``: lowest eigenvalues, Morse index (LDLᵀ inertia) and the
    residual of the sampled closed form before compensation (max |free generalized force|)."""

    value: float
    edges: int
    eigenvalues: np.ndarray
    morse_index: int
    residual: float
    converged: bool = True  # the sampled closed form is an equilibrium once compensated
    nullity: int = 0


def helix_point(family: Family, value: float, edges: int | None = None, k: int = 4,
                **spectrum_options) -> HelixPoint:
    """Eigenvalues and Morse index of the Hessian at the sampled closed form (no relaxation)."""
    rod, b = family(float(value), edges)
    sp = spectrum(rod, b, k=k, vectors=False, warn=False, **spectrum_options)
    return HelixPoint(float(value), rod.n_edges, sp.eigenvalues, sp.morse_index, sp.residual,
                      nullity=sp.nullity)


@dataclass(frozen=True)
class Fold:
    """The fold of the branch bifurcating from the helix: ``value``; the rod's largest node
    distance from the sampled helix there (``distance``, the vertex of the branch's turn
    through the continuation points nearest to it; and in units of the length scale,
    r0 for a helix: ``distance_r0``); the Morse index before/after on that branch; which
    half-branch (``side`` +1: leaving towards larger values, −1 smaller)."""

    value: float
    distance: float
    distance_r0: float | None
    morse_before: int
    morse_after: int
    side: int
    edges: int


@dataclass(frozen=True)
class HelixCritical:
    """A critical point of the helix branch itself (see the module docstring).

    ``value``: the root of λ_j (``eigenvalue_index`` j) at ``edges``; ``multiplicity``: the
    number of eigenvalues changing sign there (the index change); ``direction`` "loss" when
    the Morse index grows with the parameter; ``kind`` "transcritical", "pitchfork" or
    "bifurcation" (not classified); ``cubic``: a = D³E[φ, φ, φ] for φ the null vector scaled
    to a largest node displacement 1, with ``cubic_noise`` (its zero test) and
    ``eigenvalue_slope`` dλ_j/dp; ``stable_side`` "below"/"above": the side of ``value`` where
    the helix has the lower index; ``fold``: the nearest fold of the branch bifurcating here
    (where a slightly imperfect rod jumps), ``folds`` those found on both half-branches.
    """

    value: float
    edges: int
    eigenvalue_index: int
    multiplicity: int
    index_change: int
    morse_before: int
    morse_after: int
    direction: str
    bracket: tuple[float, float]
    resolved: bool = True
    kind: str = "bifurcation"
    cubic: float | None = None
    cubic_noise: float | None = None
    eigenvalue_slope: float | None = None
    stable_side: str | None = None
    fold: Fold | None = None
    folds: list[Fold] = field(default_factory=list)
    reason: str | None = None
    of: str = "helix"  # a critical point of the helix branch itself

    def as_dict(self) -> dict:
        """JSON-ready (stability.json, sweep records)."""
        d = asdict(self)
        d["bracket"] = list(self.bracket)
        return d


def _eigen(family: Family, value: float, edges: int, k: int, opts) -> np.ndarray:
    rod, b = family(float(value), edges)
    return spectrum(rod, b, k=k, vectors=False, warn=False, **opts).eigenvalues


def locate_root(family: Family, j: int, lo: float, hi: float, edges: int, k: int | None = None,
                **spectrum_options) -> float | None:
    """The root of λ_j(p) (j-th lowest eigenvalue at the sampled helix, ``edges`` frozen) in
    [lo, hi] by Brent's method to ROOT_RTOL, or None without a sign change at the ends."""
    k = max(k or 0, j + 2)

    def f(p):
        return float(_eigen(family, p, edges, k, spectrum_options)[j])

    fa, fb = f(lo), f(hi)
    if fa == 0.0:
        return float(lo)
    if fb == 0.0:
        return float(hi)
    if np.sign(fa) == np.sign(fb):
        return None
    xtol = ROOT_RTOL * max(abs(lo), abs(hi), 1e-300)
    return float(brentq(f, lo, hi, xtol=xtol, rtol=4 * np.finfo(float).eps, maxiter=200))


def helix_critical_points(family: Family, values, k: int = 4, name: str = "parameter",
                          classify: bool = True, fold: bool = True,
                          length_scale=None, fold_span: float | None = None,
                          points: list[HelixPoint] | None = None, first_only: bool = False,
                          callback: Callable[[object], None] | None = None,
                          **spectrum_options) -> tuple[list[HelixPoint], list[HelixCritical]]:
    """(sample points, critical points) of the helix branch over the sorted ``values``.

    At each value the Morse index of the sampled closed form (its own edges,
    ``family(value, None)``); between consecutive values where it differs, each eigenvalue
    that changes sign is located as a root at the lower value's edges, then again at the
    edges the family gives at the root (so that a root does not depend on which samples
    bracket it); roots within SAME_ROOT_RTOL are one point (multiplicity: the index change).
    ``classify``: the cubic coefficient and kind; ``fold``: the fold of the bifurcating branch
    (followed at most ``fold_span``, default 10 % of the value, each side), its distance in
    units of ``length_scale`` (r0; a number or a function of the value). ``points``:
    samples already computed at ``values``; ``first_only``: stop at the first bracket where
    the index changes (its points only), and sample only up to it."""
    values = sorted(float(v) for v in values)
    if points is None:
        points = []
        for v in values:
            points.append(helix_point(family, v, None, k=k, **spectrum_options))
            if callback is not None:
                callback(points[-1])
            if first_only and len(points) > 1 and \
                    points[-1].morse_index != points[-2].morse_index:
                break
    out: list[HelixCritical] = []
    for a, b in zip(points[:-1], points[1:], strict=True):
        if first_only and out:
            break
        n = a.edges
        ib = b.morse_index if b.edges == n else \
            helix_point(family, b.value, n, k=k, **spectrum_options).morse_index
        if ib == a.morse_index:
            continue
        lo_i, hi_i = sorted((a.morse_index, ib))
        roots = []
        for j in range(lo_i, hi_i):
            got = _root_at_own_edges(family, j, a.value, b.value, n, k, spectrum_options)
            if got is not None:
                roots.append((got[0], j, got[1]))
        roots.sort()
        groups: list[list[tuple[float, int, int]]] = []
        for r in roots:
            if groups and abs(r[0] - groups[-1][0][0]) <= SAME_ROOT_RTOL * abs(r[0]):
                groups[-1].append(r)
            else:
                groups.append([r])
        if not roots:
            out.append(HelixCritical(0.5 * (a.value + b.value), n, lo_i, hi_i - lo_i,
                                     ib - a.morse_index, a.morse_index, ib,
                                     "loss" if ib > a.morse_index else "gain",
                                     (a.value, b.value), resolved=False,
                                     reason="no eigenvalue changes sign alone between the "
                                            "samples (several crossings): sample more densely"))
            continue
        for g in groups:
            value, j, edges = g[0][0], min(x[1] for x in g), g[0][2]
            out.append(_at_root(family, value, j, edges, (a.value, b.value), k, name,
                                classify, fold, length_scale, fold_span, spectrum_options,
                                (a.morse_index, ib) if len(groups) == 1 else None))
            if callback is not None:
                callback(None)
    return points, out


def _root_at_own_edges(family: Family, j: int, lo: float, hi: float, n: int, k: int,
                       opts) -> tuple[float, int] | None:
    """(root of λ_j, edges) with the edges those the family gives at the root itself (a
    fixed point of root ↦ its edges, from ``n``), so that the value does not depend on the
    sample it was bracketed from. Where the root sits on the rounding boundary of the edges
    (along rod.length N = round(L/h): the root at N rounds to N + 1 and the root at N + 1 to
    N) the two alternate; then the smaller N is taken, whichever it was reached from."""
    seen: dict[int, float] = {}
    path: list[int] = []
    while n not in seen:
        r = locate_root(family, j, lo, hi, n, k, **opts)
        if r is None:
            return (seen[path[-1]], path[-1]) if path else None
        seen[n] = r
        path.append(n)
        n_r = family(r, None)[0].n_edges
        if n_r == n:
            return r, n
        n = n_r
    cycle = min(path[path.index(n):])  # the edges that alternate: the smaller of them
    return seen[cycle], cycle


def _at_root(family: Family, value: float, j: int, edges: int, bracket, k: int, name: str,
             classify: bool, fold: bool, length_scale, fold_span, opts,
             indices: tuple[int, int] | None = None) -> HelixCritical:
    """The critical point at the root ``value`` of λ_j: index on either side, kind, fold.
    ``indices``: the bracket's (before, after) when the root is its only one, used if the
    root is too close to a sample for the index to be read on both sides."""
    kk = max(k, j + 3)
    # the index on either side, close enough that no other root intervenes and far enough
    # that the eigenvalue leaves the zero window of the LDLᵀ count (d grows until it does)
    room = 0.5 * min(value - bracket[0], bracket[1] - value)
    d = min(max(1e-7 * abs(value), 1e-12), room)
    while True:
        pm = helix_point(family, value - d, edges, k=kk, **opts)
        pp = helix_point(family, value + d, edges, k=kk, **opts)
        before, after = pm.morse_index, pp.morse_index
        if before != after or d >= room:
            break
        d = min(10.0 * d, room)
    slope = float((pp.eigenvalues[j] - pm.eigenvalues[j]) / (2 * d))
    if before == after and indices is not None:
        before, after = indices
    change = after - before
    common = dict(value=float(value), edges=int(edges), eigenvalue_index=int(j),
                  multiplicity=abs(change) or 1, index_change=int(change),
                  morse_before=int(before), morse_after=int(after),
                  direction="loss" if change > 0 else "gain",
                  bracket=(float(bracket[0]), float(bracket[1])), eigenvalue_slope=slope,
                  stable_side="below" if change > 0 else "above")
    if not classify:
        return HelixCritical(**common)
    rod, b = family(float(value), edges)
    sp = spectrum(rod, b, k=kk, vectors=True, warn=False, **opts)
    phi = sp.free.expand(sp.modes[:, j])
    peak = float(np.max(np.linalg.norm(sp.mode_displacement(rod, j), axis=1)))
    phi /= peak  # largest node displacement 1
    u = length_scale(value) if callable(length_scale) else length_scale
    a, a_noise = cubic_coefficient(rod, b, phi, None if not u else CUBIC_STEP * float(u))
    kind = "bifurcation"
    if abs(change) == 1:
        kind = "pitchfork" if abs(a) <= CUBIC_ZERO_FACTOR * a_noise else "transcritical"
    folds: list[Fold] = []
    if fold and kind in ("transcritical", "pitchfork"):
        folds = bifurcating_folds(family, value, edges, rod, b, phi, a, j, name,
                                  length_scale, fold_span, opts)
    near = min(folds, key=lambda f: abs(f.value - value)) if folds else None
    return HelixCritical(**common, kind=kind, cubic=float(a), cubic_noise=float(a_noise),
                         fold=near, folds=folds)


def cubic_coefficient(rod: Rod, boundary: Boundary, phi: np.ndarray,
                      step: float | None = None) -> tuple[float, float]:
    """(a, noise): a = D³E[φ, φ, φ] at ``rod`` by the central difference of the exact
    Hessian along φ (n_dofs,, zero on the held unknowns), with the reference frames of
    ``rod`` held (E is then one smooth function of q), from the steps ε and ε/2 (ε =
    ``step``, default one edge length, times φ) combined by Richardson (error O(ε⁴)).
    ``noise``: what a vanishing a would still show: the difference of the two estimates
    (truncation) plus the round-off of the difference quotient, u Σ|φ_i||H_ij||φ_j|/ε
    (u the unit round-off; the entries of H reach EA/h while a is a bending quantity, so
    this is the scale that matters, not Σ|φ||∂H||φ|)."""
    r = rod.copy()
    r.refresh_frames()
    lo, hi = boundary.free_range(r.n_edges, r.closed)
    q = r.q
    pf = phi[lo:hi]
    eps = float(step) if step else float(np.mean(r.rest_lengths))
    e = RodEnergy(r, boundary)

    def hess(x):
        return reduce_band(np.array(e.evaluate(x, 2).hband), lo, hi)

    def along(band, v):
        return float(v @ band_matvec(band, v, np.empty_like(v)))

    h0 = hess(q)
    a1 = (along(hess(q + eps * phi), pf) - along(hess(q - eps * phi), pf)) / (2 * eps)
    e2 = 0.5 * eps
    a2 = (along(hess(q + e2 * phi), pf) - along(hess(q - e2 * phi), pf)) / (2 * e2)
    a = a2 + (a2 - a1) / 3.0
    ab = np.abs(pf)
    roundoff = np.finfo(float).eps * along(np.abs(h0), ab) / e2
    return float(a), float(abs(a2 - a1) + roundoff)


def _distance(rod: Rod, family: Family, value: float) -> float:
    ref, _ = family(float(value), rod.n_edges)
    return float(np.max(np.linalg.norm(rod.nodes - ref.nodes, axis=1)))


def _fold_distance(points, family: Family, fold: float) -> float:
    """The rod's largest node distance d from the sampled helix at a fold: near it the
    branch is p ≈ p_f − c (d − d_f)², so d_f is the vertex of the parabola through the three
    branch points closest to the fold (in p; the points on both sides of the turn), else the
    distance at the closest point."""
    near = sorted(points, key=lambda pt: abs(pt.param - fold))[:3]
    d = np.array([_distance(pt.rod, family, pt.param) for pt in near])
    p = np.array([pt.param for pt in near])
    if len(near) == 3 and np.ptp(d) > 0:
        try:
            alpha, beta, _ = np.polyfit(d, p, 2)
        except (np.linalg.LinAlgError, ValueError):
            alpha = 0.0
        if alpha < 0:
            vertex = -beta / (2 * alpha)
            if d.min() - np.ptp(d) <= vertex <= d.max() + np.ptp(d):
                return float(vertex)
    return float(d[0])


def off_helix_start(family: Family, value: float, edges: int, phi: np.ndarray, amplitude: float,
                    tol: float | None = None, max_iter: int = 30):
    """The point (rod, p) of the branch bifurcating at ``value`` with amplitude
    φᵀ(q − q_h(value))/φᵀφ = ``amplitude``: Newton on (q_free, p) for g(q, p) = 0 with that
    amplitude held (bordered system [H, ∂g/∂p; φᵀ, 0], two banded solves). The family is the
    compensated one (the helix is an exact equilibrium). Converged when the residual meets
    the tolerance, or when it has stalled at round-off: STALL_STEPS Newton steps in a row
    below STEP_RTOL (p relative, q in units of |amplitude|) — the closed form's evaluation
    noise in the clamp nodes and the load, times EA/h, sets a floor above the nodes' own
    (at h = 0.0325 about 5e-8 against a tolerance of 2e-9); the iterate with the smallest
    residual is returned. None if Newton fails."""
    from derod.analysis.branch_parameter import FamilyParameter
    from derod.solvers.problem import resolve_tol

    loaded = FamilyParameter(family, edges, "p")
    rod0, b0 = loaded.member(value)
    lo, hi = b0.free_range(rod0.n_edges, rod0.closed)
    free = free_dofs(b0, rod0.n_edges, rod0.closed)
    pf = phi[lo:hi] / float(phi[lo:hi] @ phi[lo:hi])
    q0 = rod0.q
    r = rod0.copy()
    q = q0.copy()
    q[lo:hi] += amplitude * phi[lo:hi]
    r.set_q(q)
    p = float(value)
    best: tuple[float, Rod, float] | None = None
    still = 0
    for _ in range(max_iter):
        loaded.apply(r, p)
        r.refresh_frames()
        b = loaded.boundary(p)
        ev = RodEnergy(r, b).evaluate(r.q, 2)
        g = ev.grad[lo:hi].copy()
        H = reduce_band(ev.hband, lo, hi)
        amp = float(pf @ (r.q[lo:hi] - q0[lo:hi])) - amplitude
        t = resolve_tol(r, b, tol, 1e-10)[0]
        gmax = float(np.max(np.abs(g)))
        held = abs(amp) <= 1e-10 * abs(amplitude)
        if gmax <= t and held:
            return r, p
        if held and (best is None or gmax < best[0]):
            best = (gmax, r.copy(), p)
        if still >= STALL_STEPS and best is not None:
            return best[1], best[2]
        dg = loaded.dg_dlam(r, ev.hband, free, p)
        y1, y2 = lu_solve(H, -g), lu_solve(H, -dg)
        if y1 is None or y2 is None:
            return None
        den = float(pf @ y2)
        if den == 0.0 or not np.isfinite(den):
            return None
        dp = (-amp - float(pf @ y1)) / den
        dq = y1 + dp * y2
        small = abs(dp) <= STEP_RTOL * abs(p) and \
            float(np.max(np.abs(dq))) <= STEP_RTOL * abs(amplitude)
        still = still + 1 if small else 0
        qq = r.q
        qq[lo:hi] += dq
        if not np.isfinite(qq).all():
            return None
        r.set_q(qq)
        p += dp
    return None


def bifurcating_folds(family: Family, value: float, edges: int, rod: Rod, boundary: Boundary,
                      phi: np.ndarray, a: float, j: int, name: str, length_scale,
                      fold_span, opts) -> list[Fold]:
    """The first fold on each half of the branch bifurcating at ``value`` along φ (largest
    node displacement 1): started at amplitude ±ε (a few percent of the length scale) by
    :func:`off_helix_start`, followed away from ``value`` by pseudo-arclength continuation of
    the compensated family (N frozen) until its Morse index changes at a fold."""
    from derod.analysis.continuation import continue_branch

    fam = compensated(family)

    def unit(p: float) -> float | None:
        got = length_scale(p) if callable(length_scale) else length_scale
        return float(got) if got else None

    scale = unit(value) or float(np.mean(rod.rest_lengths)) * 10
    span = float(fold_span) if fold_span else 0.1 * abs(value)
    out: list[Fold] = []
    for sign in (1.0, -1.0):
        got = off_helix_start(fam, value, edges, phi, sign * 0.02 * scale)
        if got is None:
            continue
        r, p = got
        side = 1 if p > value else -1
        stop = value + side * span
        b = fam(p, edges)[1]
        c = continue_branch(r, b, name, p, stop, family=fam, first_only=True, switch=False,
                            k=j + 3, steps=60, max_points=400)
        folds = [cr for cr in c.critical if cr["resolved"] and cr["kind"] == "fold"]
        if not folds:
            continue
        cr = folds[0]
        dist = _fold_distance(c.points, family, float(cr["value"]))
        before, after = cr["morse_before"], cr["morse_after"]
        u = unit(float(cr["value"]))
        out.append(Fold(float(cr["value"]), dist, dist / u if u else None, int(before),
                        int(after), side, int(edges)))
    return out


def halved_edges(edges: int, boundary: Boundary, factor: int) -> int:
    """The edges giving h/``factor`` exactly: h = L/(N − c/2) for c clamped ends, so
    N' − c/2 = factor (N − c/2) (for one clamp, the nearest integer)."""
    c = (boundary.start.kind == "clamp") + (boundary.end.kind == "clamp")
    return int(round(factor * (edges - 0.5 * c) + 0.5 * c))


def refined(family: Family, point: HelixCritical, factors=(2, 4), k: int = 4,
            **spectrum_options) -> dict:
    """``point`` located again at h/2 and h/4 (:func:`halved_edges`) as the root of the same
    eigenvalue λ_j, and the Richardson extrapolation of the three values
    (:func:`derod.analysis.critical.richardson`), with ``edges``."""
    from derod.analysis.critical import richardson

    _, b = family(point.value, point.edges)
    values, edges = [point.value], [point.edges]
    for f in factors:
        n = halved_edges(point.edges, b, f)
        r = None
        w = 2e-3 * abs(point.value)
        for _ in range(6):
            r = locate_root(family, point.eigenvalue_index, point.value - w, point.value + w, n,
                            k, **spectrum_options)
            if r is not None:
                break
            w *= 2.0
        if r is None:
            break
        values.append(r)
        edges.append(n)
    if len(values) < 1 + len(factors):
        return {"values": values + [None] * (1 + len(factors) - len(values)), "edges": edges,
                "order": None, "value": None, "error": None,
                "reason": "the root was not found again at a finer h"}
    out = richardson(values)
    out["edges"] = edges
    return out
