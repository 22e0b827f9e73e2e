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

    def error(self, n: int) -> float:
        return self.measure(n) - self.reference()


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


# ------------------------------------------------------------------ the table
def checks() -> list[Check]:
    """Every classical check of this module, in table order."""
    P = lambda: clamped_clamped_elastica()[0]  # noqa: E731
    M = lambda: clamped_clamped_elastica()[1]  # noqa: E731
    out = []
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
        "cantilever by the API, `Rod.straight(1, N, 1, 1)` + a separate Boundary, tip load "
        "P L²/B = 1, |tip − exact|",
        "solve_bvp of the extensible elastica", lambda: 0.0, api_cantilever_error,
        (100, 200, 400)))
    return out
