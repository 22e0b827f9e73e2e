"""The validated scene: one frozen dataclass per section (built by :mod:`derod.scene.build`)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from derod.model.summary import span
from derod.scene.schema import midpoints
from derod.solvers.defaults import max_iter_for


@dataclass(frozen=True, eq=False)
class RodSpec:
    """The rod: stiffness per edge (float64 arrays of length ``edges``, read-only)."""

    length: float
    edges: int
    bending: np.ndarray
    twisting: np.ndarray
    stretching: np.ndarray
    radius: float
    shape: np.ndarray | None  # (edges + 1, 3) nodes; None: straight, or the Lancret helix
    rest: str  # "straight" | "initial"
    bending_fn: Callable[[np.ndarray], np.ndarray] | None  # continuous B(s); None for arrays
    twisting_fn: Callable[[np.ndarray], np.ndarray] | None
    # anisotropic section (rod.bending1/bending2): ``bending`` holds B1, these B2; else None
    bending2: np.ndarray | None = None
    bending2_fn: Callable[[np.ndarray], np.ndarray] | None = None
    director: tuple[float, float, float] | None = None  # rod.director, d1 at the start (None:
    #   not given: +x, or +y for a rod.shape whose first edge is within 26° of x)
    closed: bool = False  # a ring (docs/physics.md §9); shape then (edges, 3)
    twist: float = 0.0  # closed rods: the link in turns (the frame's closure 2π·twist)

    def __repr__(self) -> str:
        bend = (f"B={span(self.bending)}" if self.bending2 is None
                else f"B1={span(self.bending)}, B2={span(self.bending2)}")
        return (f"RodSpec(edges={self.edges}, length={self.length:.6g}, {bend}, "
                f"C={span(self.twisting)}, EA={span(self.stretching)})")

    @property
    def n_edges(self) -> int:
        return self.edges

    @property
    def n_nodes(self) -> int:
        return self.edges + (0 if self.closed else 1)

    def midpoints(self) -> np.ndarray:
        """Arc lengths of the edge midpoints, where the stiffness arrays are sampled."""
        return midpoints(self.length, self.edges)


@dataclass(frozen=True)
class LancretSpec:
    M3: float
    kappa0: float
    K0: float = 0.0


@dataclass(frozen=True)
class BoundarySpec:
    start: str
    end: str
    start_rotation: float
    end_rotation: float
    start_force: tuple[float, float, float]
    end_force: tuple[float, float, float]
    start_couple: tuple[float, float, float]
    end_couple: tuple[float, float, float]
    start_displacement: tuple[float, float, float] = (0.0, 0.0, 0.0)
    end_displacement: tuple[float, float, float] = (0.0, 0.0, 0.0)
    start_turn: tuple[float, float, float] = (0.0, 0.0, 0.0)
    end_turn: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class LoadSpec:
    """[load]: q(s) per unit length, each component a number or a function of s (the scene's
    expression bound to L)."""

    per_length: tuple


@dataclass(frozen=True)
class StartSpec:
    perturbation: float
    seed: int
    state: Path | None


@dataclass(frozen=True)
class SolverSpec:
    """[solver]. Every call of a solver on a scene takes its options from :meth:`options`."""

    method: str
    tol: float | None  # absolute; None: the relative default (rtol)
    rtol: float
    stall_iter: int
    max_iter: int | None  # None: the default of the method run (derod.solvers.defaults)
    dt: float
    damping: float
    density: float
    frame_every: int

    def max_iter_for(self, method: str | None = None) -> int:
        """The iteration limit of ``method`` (default: the scene's): max_iter if the scene
        gives it, else that method's default (:data:`derod.solvers.defaults.MAX_ITER`)."""
        return max_iter_for(self.method if method is None else method, self.max_iter)

    def options(self, method: str | None = None) -> dict:
        """Keyword options of :func:`derod.relax` for ``method`` (default: the scene's; a
        stability study runs ``"newton"`` whatever the scene's method): tol, rtol and the
        iteration limit of that method; newton also stall_iter, dynamics dt, damping,
        density and frame_every."""
        method = self.method if method is None else method
        opts = {"tol": self.tol, "rtol": self.rtol, "max_iter": self.max_iter_for(method)}
        if method == "newton":
            opts["stall_iter"] = self.stall_iter
        if method == "dynamics":
            opts.update(dt=self.dt, damping=self.damping, density=self.density,
                        frame_every=self.frame_every)
        return opts


@dataclass(frozen=True)
class ContactSpec:
    """[contact]: frictionless self-contact; None entries take the defaults of
    :func:`derod.energy.contact.contact_parameters`."""

    radius: float
    width: float
    stiffness: float | None


@dataclass(frozen=True)
class OutputSpec:
    dir: Path
    tube_radius: float  # tube.vtu radius at B(0); the scene's rod.radius unless set


@dataclass(frozen=True, eq=False)
class Scene:
    """A validated scene. ``raw`` is the resolved scene as a TOML-compatible dict with every
    default filled in (file paths made absolute); ``scene_from_dict(scene.raw)`` rebuilds it."""

    title: str
    source: str
    rod: RodSpec
    lancret: LancretSpec | None
    boundary: BoundarySpec
    start: StartSpec
    solver: SolverSpec
    output: OutputSpec
    raw: dict
    load: LoadSpec | None = None  # None: no distributed load
    contact: ContactSpec | None = None  # None: no self-contact

    def __repr__(self) -> str:
        return (f"Scene({self.name!r}, edges={self.rod.edges}, length={self.rod.length:.6g}, "
                f"lancret={self.lancret}, ends={self.boundary.start}/{self.boundary.end}, "
                f"method={self.solver.method!r})")

    @property
    def name(self) -> str:
        """The scene name: the file name without ``.toml`` (``"scene"`` for a dict)."""
        return scene_name(self.source)



def scene_name(source: str) -> str:
    """The scene name of a source: the file name without ``.toml`` (``"scene"`` for a dict)."""
    if source.startswith("<"):
        return "scene"
    return Path(source).stem or "scene"
