"""Classical problems shared by the tests and by benchmarks/classical_checks.py (which writes
the table of docs/validation.md from them).

Each :class:`Check` pairs a reference value computed HERE, independently of derod (elliptic
integrals, scipy shooting or solve_bvp of the continuum equations, closed forms), with a
function that measures the same number with derod at N edges, built the way a user builds it
(the CLI on a scene file, or the Python API). The tests assert the limit and the order at N,
2N, 4N; the script reports the error at N = 400 and the observed order.

Conventions: B = C = L = 1 unless stated; the rod lies along +z.
"""

from __future__ import annotations

import json
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import numpy as np
from scipy.integrate import quad, solve_bvp, solve_ivp
from scipy.optimize import brentq, fsolve
from scipy.special import ellipe, ellipk

L = 1.0
B = 1.0


@dataclass(frozen=True)
class Check:
    """A classical problem: ``reference()`` (the continuum value, computed independently),
    ``measure(n)`` (derod's value at n edges), the edge counts of the test (N, 2N, 4N)."""

    name: str
    reference_text: str
    reference: Callable[[], float]
    measure: Callable[[int], float]
    test_edges: tuple[int, int, int] = (50, 100, 200)
    #: (edges, values) at N, 2N, 4N from one run, for a measurement made that way (a
    #: critical value located by `derod stability --extrapolate`); None: ``measure`` each N
    series: Callable[[int], tuple[list[int], list[float]]] | None = None

    def errors(self, ns) -> tuple[list[int], list[float]]:
        """(edges, errors) at N, 2N, 4N starting from ns[0] (``series``) or at ``ns``."""
        if self.series is not None:
            edges, values = self.series(ns[0])
        else:
            edges, values = list(ns), [self.measure(n) for n in ns]
        return edges, [v - self.reference() for v in values]


def order(errors) -> float:
    """Observed order log2(e_N / e_2N) of the last halving."""
    return float(np.log2(abs(errors[-2]) / abs(errors[-1])))


# ------------------------------------------------------------------ clamped–clamped elastica
SHORTENING = 0.2  # end shortening Δ/L of the post-buckled clamped–clamped elastica
EA_STIFF = 1e6


@cache
def clamped_clamped_elastica(shortening: float = SHORTENING,
                             EA: float = EA_STIFF) -> tuple[float, float]:
    """(compressive force P, clamp moment M₀) of the first (symmetric) clamped–clamped
    elastica whose ends are brought together by ``shortening`` L.

    Planar, extensible, shear-rigid: θ' = ψ, B ψ' = −(1 + ε) P sin θ, ε = −P cos θ / EA,
    z' = (1 + ε) cos θ, all in the reference arclength. The first mode is four quarter waves;
    by symmetry one quarter suffices: θ(0) = 0, θ'(L/4) = 0, z(L/4) = (L − Δ)/4. Shooting on
    (P, θ'(0)) from the inextensible elliptic solution (E(m)/K(m) = 1 − Δ/2L,
    P = B (4K/L)², θ'(0) = 2√m √(P/B)).
    """
    m = brentq(lambda mm: ellipe(mm) / ellipk(mm) - (1 - 0.5 * shortening / L), 1e-9, 0.999)
    P0 = B * (4 * ellipk(m) / L) ** 2
    k0 = 2 * np.sqrt(m) * np.sqrt(P0 / B)

    def quarter(P, k):
        def f(s, y):
            eps = -P * np.cos(y[0]) / EA
            return [y[1], -(1 + eps) * P / B * np.sin(y[0]), (1 + eps) * np.cos(y[0])]

        sol = solve_ivp(f, (0, L / 4), [0.0, k, 0.0], rtol=1e-13, atol=1e-14, method="DOP853")
        return sol.y[:, -1]

    def residual(v):
        P, k = v
        y = quarter(P, k)
        return [y[1] / k, 4 * y[2] / (L - shortening * L) - 1]

    P, k = fsolve(residual, [P0, k0], xtol=1e-12)
    assert np.max(np.abs(residual([P, k]))) < 1e-11
    return float(P), float(B * k)


_MOVED_SCENE = """title = "clamped-clamped elastica by a moved clamp"
[rod]
length = 1.0
edges = 50
bending = 1.0
twisting = 1.0
stretching = {EA}
shape = "straight"
rest = "straight"
[boundary]
start = "clamp"
end = "clamp"
{side}_displacement = [0.0, 0.0, {d}]
[start]
perturbation = 0.01
seed = 0
[solver]
method = "minimize"
max_iter = 5000
"""


def relax_scene(text: str, n: int, *extra: str) -> dict:
    """report.json of ``derod relax`` on the scene ``text`` at n edges (in-process CLI)."""
    from derod.cli.main import main

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "scene.toml"
        path.write_text(text)
        out = Path(tmp) / "out"
        status = main(["relax", str(path), "--edges", str(n), "--out", str(out), "--force",
                       "--no-meshes", "--quiet", *extra])
        report = json.loads((out / "report.json").read_text())
    assert status == 0 and report["converged"], report["message"]
    return report


@cache
def moved_clamp_run(n: int, side: str) -> dict:
    """The clamped–clamped rod shortened by SHORTENING through ``boundary.<side>_displacement``
    (the start clamp moves by +Δ along z, or the end clamp by −Δ), relaxed by ``derod relax``;
    its report."""
    d = SHORTENING * L * (1.0 if side == "start" else -1.0)
    return relax_scene(_MOVED_SCENE.format(EA=EA_STIFF, side=side, d=d), n)


def moved_clamp_force(n: int, side: str) -> float:
    return abs(moved_clamp_run(n, side)["reactions"]["start"]["force"][2])


def moved_clamp_moment(n: int, side: str) -> float:
    return float(np.linalg.norm(moved_clamp_run(n, side)["reactions"]["start"]["moment"]))


# ------------------------------------------------------------------ elastica cantilever
def elastica_tip(alpha: float, EA: float) -> tuple[float, float]:
    """Tip (x, z) of a cantilever along +z clamped at 0 with a dead tip force P x̂,
    α = P L²/B: B ψ'' + (1 + ε) P cos ψ = 0, ε = P sin ψ / EA, ψ(0) = 0, ψ'(L) = 0."""
    P = alpha * B / L**2

    def f(s, y):
        eps = P * np.sin(y[0]) / EA
        return np.vstack([y[1], -(1 + eps) * P / B * np.cos(y[0])])

    s = np.linspace(0, L, 201)
    sol = solve_bvp(f, lambda a, b: np.array([a[0], b[1]]), s, np.zeros((2, s.size)),
                    tol=1e-11, max_nodes=200000)
    assert sol.success

    def stretch(t):
        return 1 + P * np.sin(sol.sol(t)[0]) / EA

    x = quad(lambda t: stretch(t) * np.sin(sol.sol(t)[0]), 0, L, epsabs=1e-14, limit=200)[0]
    z = quad(lambda t: stretch(t) * np.cos(sol.sol(t)[0]), 0, L, epsabs=1e-14, limit=200)[0]
    return x, z


def load_steps(rod, make_boundary, steps: int):
    """Newton through ``steps`` equal load steps, make_boundary(fraction) each; the rod."""
    from derod.solvers.relax import relax

    for k in range(1, steps + 1):
        res = relax(rod, make_boundary(k / steps), "newton", tol=1e-10, max_iter=100)
        assert res.success or res.residual <= 10 * res.residual_floor, res.message
        rod = res.rod
    return rod


CANTILEVER_RADIUS = 0.005  # EA = 1.6e5 B: the unstrained outer half clamp edge is negligible


@cache
def cantilever_rod(n: int, alpha: float):
    """A cantilever (clamp at s = 0, rod along +z) under the dead tip force α B/L² x̂, in 8
    load steps; the relaxed rod."""
    from derod.model.boundary import Boundary, End
    from derod.model.rod import Rod

    bc = Boundary(End("clamp"), End("free"))
    rod = Rod.straight(L, n, B, B, radius=CANTILEVER_RADIUS, boundary=bc)
    return load_steps(rod, lambda f: Boundary(End("clamp"),
                                              End("free", force=(f * alpha, 0, 0))), 8)


def cantilever_tip_error(n: int, alpha: float) -> float:
    """|tip − elastica tip| of :func:`cantilever_rod`."""
    xe, ze = elastica_tip(alpha, 4 * B / CANTILEVER_RADIUS**2)
    tip = cantilever_rod(n, alpha).nodes[-1]
    return float(np.hypot(tip[0] - xe, tip[2] - ze))


# ------------------------------------------------------------------ circle under an end couple
@cache
def circle_rod(n: int, mlb: float):
    """A cantilever under the end couple M = mlb B/L about +y, in 6 load steps: an arc of
    curvature M/B (the loaded end edge centred on s = L)."""
    from derod.model.boundary import Boundary, End
    from derod.model.rod import Rod

    M = mlb * B / L
    rod = Rod.straight(L, n, B, B, boundary=Boundary(End("clamp"), End("free")))
    return load_steps(rod, lambda f: Boundary(End("clamp"), End("free", couple=(0, f * M, 0))),
                      6)


def circle_tip_error(n: int, mlb: float) -> float:
    """|end point − (B/M)(1 − cos(ML/B), 0, sin(ML/B))|, the end point the midpoint of the
    centred last edge."""
    rod = circle_rod(n, mlb)
    xe, ze = (1 - np.cos(mlb)) / mlb * L, np.sin(mlb) / mlb * L
    tip = 0.5 * (rod.nodes[-1] + rod.nodes[-2])
    return float(np.hypot(tip[0] - xe, tip[2] - ze))


# ------------------------------------------------------------------ frequencies and loads
def cos_cosh_roots() -> tuple[float, float]:
    """β₁L, β₂L of a clamped–free beam: cos βL cosh βL = −1."""
    return tuple(float(brentq(lambda b: np.cos(b) * np.cosh(b) + 1, lo, hi, xtol=1e-14))
                 for lo, hi in ((1.5, 2.5), (4.0, 5.0)))


@cache
def cantilever_eigenvalues(n: int) -> np.ndarray:
    """The four lowest ω² (density 1) of a straight cantilever (B = C = 1), pairs for the
    two planes."""
    from derod.analysis.spectrum import spectrum
    from derod.model.boundary import Boundary, End
    from derod.model.rod import Rod

    bc = Boundary(End("clamp"), End("free"))
    rod = Rod.straight(L, n, B, B, boundary=bc)
    return spectrum(rod, bc, k=4, vectors=False, density=1.0).eigenvalues


def extensible_euler(c: float, EA: float) -> float:
    """P with P (1 − P/EA) = c (the column stays straight and shortens by P/EA)."""
    return 0.5 * EA * (1 - np.sqrt(1 - 4 * c / EA))


EULER_RADIUS = 0.05


@cache
def clamped_free_buckling_load(n: int) -> float:
    """The compressive tip force at which a cantilever (EA = 4B/r², r = 0.05) loses
    stability: the zero of the lowest Hessian eigenvalue of the compressed equilibrium."""
    from derod.analysis.spectrum import spectrum
    from derod.model.boundary import Boundary, End
    from derod.model.rod import Rod
    from derod.solvers.relax import relax

    bc = Boundary(End("clamp"), End("free"))
    rod = Rod.straight(L, n, B, B, radius=EULER_RADIUS, boundary=bc)

    def lowest(P):
        b = Boundary(End("clamp"), End("free", force=(0, 0, -P)))
        res = relax(rod, b, "newton", tol=1e-11, max_iter=50)
        return spectrum(res.rod, b, k=1, vectors=False, warn=False).eigenvalues[0]

    return float(brentq(lowest, 2.0, 3.0, xtol=1e-13))


def greenhill_load(EA: float) -> float:
    """q L³/B at which a column clamped at its foot (s = 0) buckles under its own weight q
    (Greenhill 1881; 7.8373 for EA = ∞). The compression beyond s is N = q (L − s) and the
    axial strain −N/EA; the linearized moment balance of the slope θ is
    B θ'' + (1 − N/EA) N θ = 0, θ(0) = 0, θ'(L) = 0: shooting on q."""

    def end_moment(q):
        def f(s, y):
            N = q * (L - s)
            return [y[1], -(1 - N / EA) * N * y[0] / B]

        return solve_ivp(f, (0, L), [0.0, 1.0], rtol=1e-12, atol=1e-14).y[1, -1]

    return float(brentq(end_moment, 6.0, 9.0, xtol=1e-13))


GREENHILL_RADIUS = 0.005


@cache
def greenhill_critical(n: int) -> float:
    """The self-weight q L³/B at which derod's column (clamped foot, free top, EA = 4B/r²,
    r = 0.005) loses stability: the zero of the lowest Hessian eigenvalue."""
    from derod.analysis.spectrum import spectrum
    from derod.model.boundary import Boundary, End
    from derod.model.rod import Rod
    from derod.solvers.relax import relax

    rod = Rod.straight(L, n, B, B, radius=GREENHILL_RADIUS,
                       boundary=Boundary(End("clamp"), End("free")))

    def lowest(q):
        bnd = Boundary(End("clamp"), End("free"), load=(0.0, 0.0, -q))
        res = relax(rod, bnd, "newton", tol=1e-11, max_iter=50)
        assert res.accepted, res.message
        return spectrum(res.rod, bnd, k=1, vectors=False, warn=False).eigenvalues[0]

    return float(brentq(lowest, 7.0, 8.5, xtol=1e-12))


API_TIP_LOAD = 1.0  # P L²/B of the API cantilever (issue 27)


@cache
def api_cantilever_tip(n: int) -> np.ndarray:
    """Tip of ``Rod.straight(1, n, 1, 1)`` relaxed under a separate
    ``Boundary(End("clamp"), End("free", force=(P, 0, 0)))``: the README's pattern."""
    from derod.model.boundary import Boundary, End
    from derod.model.rod import Rod
    from derod.solvers.relax import relax

    rod = Rod.straight(L, n, B, B)
    res = relax(rod, Boundary(End("clamp"), End("free", force=(API_TIP_LOAD, 0.0, 0.0))),
                "newton")
    assert res.success, res.message
    return res.rod.nodes[-1].copy()


def api_cantilever_error(n: int) -> float:
    from derod.model.rod import default_stretching

    xe, ze = elastica_tip(API_TIP_LOAD * B / L**2, float(default_stretching(B)))
    tip = api_cantilever_tip(n)
    return float(np.hypot(tip[0] - xe, tip[2] - ze))


# ------------------------------------------------------------------ the axial end couple
_AXIAL_COUPLE_SCENE = """title = "cantilever under an axial end couple"
[rod]
length = 3.0
edges = 52
bending = 1.0
twisting = 1.0
stretching = 1e5
shape = "straight"
rest = "straight"
[boundary]
start = "clamp"
end = "free"
end_couple = [0.0, 0.0, 1.0]
"""


@cache
def axial_couple_critical(n: int = 52) -> dict:
    """The critical length of a cantilever (B = 1, EA = 1e5) under the axial end couple
    M = 1, i.e. the critical M L/B, located by ``derod stability --sweep rod.length=2.9:3.4:3
    --extrapolate`` with ``n`` edges at L = 3: its ``extrapolated`` record (values at h, h/2,
    h/4, observed order, Richardson value)."""
    from derod.cli.main import main

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "scene.toml"
        path.write_text(_AXIAL_COUPLE_SCENE)
        out = Path(tmp) / "out"
        status = main(["stability", str(path), "--edges", str(n), "--sweep",
                       "rod.length=2.9:3.4:3", "--extrapolate", "--out", str(out), "--force",
                       "--quiet"])
        data = json.loads((out / "stability.json").read_text())
    assert status == 0, data
    (crit,) = data["critical"]
    return crit["extrapolated"]


def semi_tangential_critical() -> float:
    """Critical M L/B of a cantilever under a semi-tangential end couple (moment
    M(t₀ + t(L))/2 to first order). With u = t⊥ (complex) and no force, the internal moment
    B i u' + M u is constant and equals the end's transverse moment M u(L)/2; with u(0) = 0,
    u = (c/M)(1 − e^{iMs/B}), and a nontrivial c needs 1 − e^{ik} = 2, k = ML/B: the first
    root of Im e^{ik} = 0 with Re e^{ik} = −1 (π). A follower couple (transverse moment
    M u(L)) would need e^{ik} = 0 and an axial one (0) c = 0: neither has a static critical
    load."""
    k = brentq(np.sin, 3.0, 3.3, xtol=1e-15)
    assert abs(1 - np.exp(1j * k) - 2) < 1e-12
    return float(k)


# ------------------------------------------------------------------ the table
def checks() -> list[Check]:
    """Every classical check of this module, in table order."""
    P = lambda: clamped_clamped_elastica()[0]  # noqa: E731
    M = lambda: clamped_clamped_elastica()[1]  # noqa: E731
    out = []
    for alpha in (1.0, 10.0):
        out.append(Check(
            f"cantilever, dead tip force P L²/B = {alpha:g} (EA = 1.6e5), |tip − exact|",
            "solve_bvp of the extensible elastica", lambda: 0.0,
            lambda n, a=alpha: cantilever_tip_error(n, a), (100, 200, 400)))
    for mlb in (1.0, 3.0):
        out.append(Check(
            f"cantilever under an end couple M L/B = {mlb:g}, |end point − exact|",
            "circle of curvature M/B", lambda: 0.0,
            lambda n, m=mlb: circle_tip_error(n, m), (100, 200, 400)))
    beta = cos_cosh_roots()
    for k, b in enumerate(beta):
        out.append(Check(
            f"cantilever frequency ω{k + 1}² (density 1)", "cos βL cosh βL = −1, (βL)⁴ B/L⁴",
            lambda b=b: b**4 * B / L**4, lambda n, k=k: cantilever_eigenvalues(n)[2 * k]))
    out.append(Check(
        "cantilever Euler load (EA = 1600)", "π²B/4L², extensible: P(1 − P/EA) = π²B/4L²",
        lambda: extensible_euler(np.pi**2 * B / (4 * L**2), 4 * B / EULER_RADIUS**2),
        clamped_free_buckling_load))
    out.append(Check(
        "Greenhill's heavy column, critical q L³/B (EA = 1.6e5)",
        "shooting of B θ'' + (1 − N/EA) N θ = 0, N = q(L − s)",
        lambda: greenhill_load(4 * B / GREENHILL_RADIUS**2), greenhill_critical, (25, 50, 100)))
    for side in ("end", "start"):
        out.append(Check(
            f"clamped–clamped elastica, `derod relax` with {side}_displacement Δ = 0.2 L, "
            "compressive force P L²/B",
            "shooting of θ'' = −(1+ε)(P/B) sin θ (extensible, EA = 1e6)", P,
            lambda n, side=side: moved_clamp_force(n, side)))
        out.append(Check(
            f"the same, clamp moment M L/B ({side}_displacement)",
            "the same shooting", M, lambda n, side=side: moved_clamp_moment(n, side)))
    out.append(Check(
        "cantilever under an axial end couple M (EA = 1e5), critical M L/B by `derod stability "
        "--sweep rod.length --extrapolate`",
        "semi-tangential couple: 1 − e^{iML/B} = 2, π", semi_tangential_critical,
        lambda n: axial_couple_critical(n)["values"][0], (52, 104, 208),
        series=lambda n: (axial_couple_critical(n)["edges"], axial_couple_critical(n)["values"])))
    out.append(Check(
        "cantilever by the API, `Rod.straight(1, N, 1, 1)` + a separate Boundary, tip load "
        "P L²/B = 1, |tip − exact|",
        "solve_bvp of the extensible elastica", lambda: 0.0, api_cantilever_error,
        (100, 200, 400)))
    import ring_checks  # (it imports Check from here)

    out.extend(ring_checks.checks(Check))
    return out


def twisted_rod_under_tension_threshold(T: float, lateral: bool, B: float = 1.0,
                                        L: float = 1.0) -> float:
    """The critical twisting moment M of a straight rod under tension T, clamped at s = 0,
    its end at s = L a sliding clamp (derivation: tests/test_sliding_clamp.py's docstring).
    ``lateral``: the end free across the axis too, M² = 4BT + (2πB/L)²; else the first root
    above 2√(BT) of f(M) = −2 (Δ/L) sin(θ₊/2) sin(θ₋/2) + (L T/B) sin(Δ/2)."""
    if lateral:
        return float(np.sqrt(4 * B * T + (2 * np.pi * B / L) ** 2))

    def f(M):
        disc = np.sqrt(M * M - 4 * B * T)
        tp, tm = (M + disc) / (2 * B) * L, (M - disc) / (2 * B) * L
        d = tp - tm
        return -2 * (d / L) * np.sin(tp / 2) * np.sin(tm / 2) + (L * T / B) * np.sin(d / 2)

    Ms = np.linspace(2 * np.sqrt(B * T) * (1 + 1e-9), 2 * np.sqrt(B * T) + 40 * B / L, 40001)
    v = f(Ms)
    i = int(np.flatnonzero(np.sign(v[1:]) != np.sign(v[:-1]))[0])
    return float(brentq(f, Ms[i], Ms[i + 1]))
