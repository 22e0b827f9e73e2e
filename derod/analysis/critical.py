"""Parameter studies of stability along a scene key (PHYSICS.md §6).

At each parameter value the scene is set up on its closed form (unperturbed), relaxed by
Newton to the nearby discrete equilibrium (which may be unstable), and its spectrum taken.
Sign changes of the lowest eigenvalue are then located by Brent's method on the discrete
equilibrium branch, with the number of edges frozen inside each bracket so the branch is
smooth in the parameter. Along ``rod.length`` the edge length is kept (N = round(L/h)).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from derod.analysis.spectrum import Spectrum, spectrum
from derod.scene import Scene, scene_from_dict
from derod.scene.setup import setup
from derod.solvers.relax import relax

SWEEPABLE = ("rod.length", "lancret.kappa0", "lancret.M3", "lancret.K0")


@dataclass(frozen=True)
class StudyPoint:
    value: float
    edges: int
    eigenvalues: np.ndarray
    morse_index: int
    residual: float
    converged: bool
    spectrum: Spectrum | None = field(default=None, repr=False)


def edges_for(scene: Scene, param: str, value: float) -> int:
    """Edges at ``value``: the scene's, or (for rod.length) those keeping its edge length."""
    if param != "rod.length":
        return scene.rod.edges
    h = scene.rod.length / scene.rod.edges
    return max(4, int(round(value / h)))


def equilibrium_at(scene: Scene, param: str, value: float, edges: int | None = None,
                   tol: float | None = None, max_iter: int = 50):
    """(setup, relax result) of ``scene`` with ``param = value`` from the exact closed form."""
    if param not in SWEEPABLE:
        raise ValueError(f"cannot sweep {param!r}: choose one of {', '.join(SWEEPABLE)}")
    n = edges if edges is not None else edges_for(scene, param, value)
    sc = scene_from_dict(scene.raw, scene.source,
                         overrides={param: float(value), "rod.edges": n,
                                    "start.perturbation": 0.0})
    su = setup(sc)
    res = relax(su.rod, su.boundary, "newton", tol=tol or sc.solver.tol, max_iter=max_iter)
    return su, res


def point(scene: Scene, param: str, value: float, k: int = 4, edges: int | None = None,
          keep_spectrum: bool = False, **spectrum_options) -> StudyPoint:
    su, res = equilibrium_at(scene, param, value, edges)
    converged = res.accepted
    sp = spectrum(res.rod, su.boundary, k=k, vectors=keep_spectrum, warn=False,
                  **spectrum_options)
    return StudyPoint(value=float(value), edges=res.rod.n_edges, eigenvalues=sp.eigenvalues,
                      morse_index=sp.morse_index, residual=res.residual, converged=converged,
                      spectrum=sp if keep_spectrum else None)


def sweep(scene: Scene, param: str, values, k: int = 4,
          callback: Callable[[StudyPoint], None] | None = None,
          **spectrum_options) -> list[StudyPoint]:
    out = []
    for v in values:
        p = point(scene, param, float(v), k=k, **spectrum_options)
        out.append(p)
        if callback is not None:
            callback(p)
    return out


@dataclass(frozen=True)
class Crossing:
    """A located zero of eigenvalue number ``index`` (0: the lowest) between sweep values.

    ``bracket`` is the final interval on which both ends are converged discrete equilibria
    with opposite signs of that eigenvalue; ``value`` is the secant root inside it. Where the
    discrete branch folds near the critical value (the sampled closed form is not exactly a
    discrete equilibrium, so the bifurcation is imperfect), Newton stops converging close to
    it and ``resolved`` is False: the bracket width then measures that imperfection.
    """

    value: float
    edges: int
    index: int
    bracket: tuple[float, float]
    resolved: bool
    direction: str  # "loss" (Morse index grows with the parameter) or "gain"
    morse_before: int
    morse_after: int


def locate_crossings(scene: Scene, param: str, points: list[StudyPoint], xtol: float = 1e-6,
                     max_steps: int = 60, **spectrum_options) -> list[Crossing]:
    """Every change of the Morse index between consecutive converged sweep points (points where
    the relaxation failed are skipped, so a bracket may span them), located
    by a safeguarded secant (Illinois) search on the eigenvalue that changes sign, with the
    number of edges fixed inside the bracket."""
    out = []
    good = [p for p in points if p.converged]  # brackets skip points where Newton failed
    for a, b in zip(good[:-1], good[1:], strict=True):
        if a.morse_index == b.morse_index:
            continue
        j = min(a.morse_index, b.morse_index)
        n = a.edges

        def f(v, n=n, j=j):
            try:
                p = point(scene, param, v, k=j + 1, edges=n, **spectrum_options)
            except (ValueError, FloatingPointError, np.linalg.LinAlgError):
                return None
            return float(p.eigenvalues[j]) if p.converged else None

        xa, xb = a.value, b.value
        fa, fb = f(xa), f(xb)
        if fa is None or fb is None or np.sign(fa) == np.sign(fb):
            continue
        resolved = False
        side = 0
        tol = xtol * max(1.0, abs(xa))
        for _ in range(max_steps):
            if abs(xb - xa) <= tol:
                resolved = True
                break
            xm = (xa * fb - xb * fa) / (fb - fa)
            if not (min(xa, xb) < xm < max(xa, xb)):
                xm = 0.5 * (xa + xb)
            fm = f(xm)
            if fm is None:
                # Newton lost the branch: try the midpoint once, else stop here
                xm = 0.5 * (xa + xb)
                fm = f(xm)
                if fm is None:
                    break
            if fm == 0.0:
                xa = xb = xm
                resolved = True
                break
            if np.sign(fm) == np.sign(fa):
                xa, fa = xm, fm
                if side == -1:
                    fb *= 0.5
                side = -1
            else:
                xb, fb = xm, fm
                if side == 1:
                    fa *= 0.5
                side = 1
        root = xa if xa == xb else (xa * fb - xb * fa) / (fb - fa)
        out.append(Crossing(value=float(root), edges=n, index=j, bracket=(xa, xb),
                            resolved=resolved,
                            direction="loss" if b.morse_index > a.morse_index else "gain",
                            morse_before=a.morse_index, morse_after=b.morse_index))
    return out
