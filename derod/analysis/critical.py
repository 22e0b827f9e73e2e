"""Parameter studies of stability along a family of rods (docs/physics.md §6).

A *family* maps a parameter value (and optionally a number of edges) to a rod near the
equilibrium at that value and its boundary conditions: ``family(value, edges) -> (rod,
boundary)``. :func:`derod.scene.family.scene_family` makes one from a scene key; any function
of a rod built in Python serves as well. At each value the rod is relaxed by Newton to the
nearby discrete equilibrium (which may be unstable) and its spectrum taken. Sign changes of
an eigenvalue are then located by a safeguarded (Illinois) secant search on the discrete
equilibrium branch, with the number of edges frozen inside each bracket so that the branch
is smooth in the parameter.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass, field

import numpy as np

from derod.analysis.spectrum import Spectrum, spectrum
from derod.model.boundary import Boundary
from derod.model.rod import Rod
from derod.solvers.relax import relax

#: value, edges (None: the family's own choice) -> (rod near the equilibrium, boundary)
Family = Callable[[float, "int | None"], tuple[Rod, Boundary]]


@dataclass(frozen=True)
class StudyPoint:
    value: float
    edges: int
    eigenvalues: np.ndarray
    morse_index: int
    residual: float
    converged: bool
    spectrum: Spectrum | None = field(default=None, repr=False)


def equilibrium_at(family: Family, value: float, edges: int | None = None,
                   tol: float | None = None, max_iter: int = 50):
    """(boundary, Newton result) of ``family`` at ``value``."""
    rod, boundary = family(float(value), edges)
    return boundary, relax(rod, boundary, "newton", tol=tol, max_iter=max_iter)


def point(family: Family, value: float, k: int = 4, edges: int | None = None,
          tol: float | None = None, keep_spectrum: bool = False, **spectrum_options) -> StudyPoint:
    """The equilibrium of ``family`` at ``value`` and its ``k`` lowest eigenvalues."""
    boundary, res = equilibrium_at(family, value, edges, tol=tol)
    sp = spectrum(res.rod, boundary, k=k, vectors=keep_spectrum, warn=False,
                  **spectrum_options)
    return StudyPoint(value=float(value), edges=res.rod.n_edges, eigenvalues=sp.eigenvalues,
                      morse_index=sp.morse_index, residual=res.residual,
                      converged=res.accepted, spectrum=sp if keep_spectrum else None)


def sweep(family: Family, values, k: int = 4,
          callback: Callable[[StudyPoint], None] | None = None, tol: float | None = None,
          **spectrum_options) -> list[StudyPoint]:
    """:func:`point` at every value, in order."""
    out = []
    for v in values:
        p = point(family, float(v), k=k, tol=tol, **spectrum_options)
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

    def as_dict(self) -> dict:
        """JSON-ready (stability.json, sweep records)."""
        d = asdict(self)
        d["bracket"] = list(self.bracket)
        d["eigenvalue_index"] = d.pop("index")
        return d


def locate_crossings(family: Family, points: list[StudyPoint], xtol: float = 1e-6,
                     max_steps: int = 60, tol: float | None = None,
                     **spectrum_options) -> list[Crossing]:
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
                p = point(family, v, k=j + 1, edges=n, tol=tol, **spectrum_options)
            except (ValueError, FloatingPointError, np.linalg.LinAlgError):
                return None
            return float(p.eigenvalues[j]) if p.converged else None

        xa, xb = a.value, b.value
        fa, fb = f(xa), f(xb)
        if fa is None or fb is None or np.sign(fa) == np.sign(fb):
            continue
        resolved = False
        side = 0
        width = xtol * max(1.0, abs(xa))
        for _ in range(max_steps):
            if abs(xb - xa) <= width:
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
