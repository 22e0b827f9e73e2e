"""Boundary conditions at the two ends of a rod.

``clamp`` fixes the two end nodes and the end edge's angle (at their current values, plus an
optional prescribed ``rotation`` of the end about its tangent); ``pin`` fixes the end node;
``free`` fixes nothing. Dead loads on a non-clamped end: a ``force`` on the end node and a
``couple``, applied as a twisting moment on the end angle (its component along the end
tangent) and as a dead force pair on the end edge (the transverse part; exact for small end
rotations). Fixed unknowns are always a prefix and a suffix of ``q``, so the free unknowns
are one contiguous range and the reduced Hessian stays banded.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

KINDS = ("clamp", "pin", "free")


@dataclass(frozen=True)
class End:
    """Condition at one end: ``kind`` in clamp | pin | free; loads in scaled units."""

    kind: str = "free"
    rotation: float = 0.0  # rad, clamp only
    force: tuple[float, float, float] = (0.0, 0.0, 0.0)
    couple: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"end condition must be one of {KINDS}, got {self.kind!r}")
        if not np.isfinite(self.rotation):
            raise ValueError(f"rotation must be finite, got {self.rotation!r}")
        for name in ("force", "couple"):
            v = np.asarray(getattr(self, name), dtype=float)
            if v.shape != (3,) or not np.isfinite(v).all():
                raise ValueError(f"{name} must be 3 finite numbers, got {getattr(self, name)!r}")
            object.__setattr__(self, name, tuple(float(c) for c in v))
        if self.kind != "clamp" and self.rotation != 0.0:
            raise ValueError(f"a prescribed rotation needs a clamped end, got {self.kind!r}")
        if self.kind == "clamp" and (any(self.force) or any(self.couple)):
            raise ValueError("a clamped end cannot carry a dead force or couple")

    @property
    def loaded(self) -> bool:
        return any(self.force) or any(self.couple)


@dataclass(frozen=True)
class Boundary:
    """Conditions at both ends (start: node 0, end: node N)."""

    start: End = field(default_factory=End)
    end: End = field(default_factory=End)

    @classmethod
    def clamped(cls, start_rotation: float = 0.0, end_rotation: float = 0.0) -> Boundary:
        return cls(End("clamp", rotation=start_rotation), End("clamp", rotation=end_rotation))

    def check(self, n_edges: int) -> None:
        need = 4 if (self.start.kind == "clamp" and self.end.kind == "clamp") else 3
        if n_edges < need:
            raise ValueError(
                f"boundary {self.start.kind}/{self.end.kind} needs at least {need} edges, "
                f"got {n_edges}"
            )

    def free_range(self, n_edges: int) -> tuple[int, int]:
        """Free unknowns are q[lo:hi]."""
        self.check(n_edges)
        lo = {"clamp": 7, "pin": 3, "free": 0}[self.start.kind]
        n = 4 * n_edges + 3
        hi = {"clamp": n - 7, "pin": n - 3, "free": n}[self.end.kind]
        return lo, hi
