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
from scipy.optimize import brentq

from derod.problem_setup import setup
from derod.scene import Scene, scene_from_dict
from derod.solve import relax
from derod.stability import Spectrum, spectrum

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
    converged = res.success or res.residual <= 10 * res.residual_floor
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
    """A located zero of the lowest eigenvalue between two sweep values."""

    value: float
    edges: int
    bracket: tuple[float, float]
    direction: str  # "loss" (stable → unstable) or "gain"
    morse_before: int
    morse_after: int


def locate_crossings(scene: Scene, param: str, points: list[StudyPoint], xtol: float = 1e-6,
                     **spectrum_options) -> list[Crossing]:
    """Brent's method on the lowest eigenvalue in every bracket where its sign changes."""
    out = []
    for a, b in zip(points[:-1], points[1:], strict=True):
        la, lb = a.eigenvalues[0], b.eigenvalues[0]
        if not (np.sign(la) != np.sign(lb) and a.converged and b.converged):
            continue
        n = a.edges

        def f(v, n=n):
            return point(scene, param, v, k=1, edges=n, **spectrum_options).eigenvalues[0]

        fa = f(a.value)
        fb = f(b.value)
        if np.sign(fa) == np.sign(fb):  # only when N changed across the bracket
            n = b.edges
            fa, fb = f(a.value, n), f(b.value, n)
            if np.sign(fa) == np.sign(fb):
                continue
        x = brentq(lambda v, n=n: f(v, n), a.value, b.value, xtol=xtol * max(1.0, abs(a.value)))
        out.append(Crossing(value=float(x), edges=n, bracket=(a.value, b.value),
                            direction="loss" if la > 0 else "gain",
                            morse_before=a.morse_index, morse_after=b.morse_index))
    return out
