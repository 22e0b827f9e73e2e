"""The elastic energy of a rod: stretching, bending and twisting (docs/physics.md §2–3).

One O(N) pass of the assembly kernels (:mod:`derod.kernels.assemble` for an open rod,
:mod:`derod.kernels.periodic` for a closed one) over the per-stencil local functions of
``kernels/stretch.py`` and ``kernels/bend_twist.py``. It is the first term of every energy:
its kernel *writes* the gradient and the band (zeroing them), the terms after it add.
"""

from __future__ import annotations

import numpy as np

from derod.energy.term import Term
from derod.kernels.assemble import assemble_auto
from derod.kernels.layout import PART_BEND, PART_STRETCH, PART_TWIST
from derod.kernels.periodic import assemble_closed

#: energy_parts names of the kernel's parts array, in its order
PART_NAMES = {PART_BEND: "bend", PART_TWIST: "twist", PART_STRETCH: "stretch"}


class Elastic(Term):
    """Stretching, bending and twisting; ``ref_twist`` (n_vertices,) receives the current
    reference twists at every evaluation."""

    name = "elastic"
    parts = ("bend", "twist", "stretch")

    def __init__(self, rod):
        self.ref_twist = np.zeros(rod.n_vertices)
        self._parts = np.zeros(3)
        self.total = 0.0  # the kernel's sum of the three parts at the last evaluation

    def add(self, rod, q, want, grad, hband, parts):
        B1, B2 = rod.bending_pair()
        if rod.closed:
            self.total = assemble_closed(
                q, rod.ref_tangents, rod.ref_directors, rod.ref_twist, rod.rest_lengths, B1,
                B2, rod.C, rod.EA, rod.rest_kappa, rod.rest_twist, float(rod.closure), want,
                grad, hband, self.ref_twist, self._parts)
        else:
            self.total = assemble_auto(
                q, rod.ref_tangents, rod.ref_directors, rod.ref_twist, rod.rest_lengths, B1,
                B2, rod.C, rod.EA, rod.rest_kappa, rod.rest_twist, want, grad, hband,
                self.ref_twist, self._parts)
        for k, name in PART_NAMES.items():
            parts[name] = parts.get(name, 0.0) + float(self._parts[k])


def build(rod, boundary) -> Elastic:
    return Elastic(rod)
