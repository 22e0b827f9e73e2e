"""One relaxation of a scene, the path every front end takes: scene → rod → solver → result,
compared with the closed form where the scene has one."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from derod.analysis.compare import Comparison, compare
from derod.analysis.spectrum import inertia, reduced_hessian
from derod.model.rod import Rod
from derod.scene.setup import Setup, setup
from derod.scene.spec import Scene
from derod.solvers.callback import Callback
from derod.solvers.relax import relax
from derod.solvers.result import RelaxResult


@dataclass(frozen=True)
class RelaxRun:
    """The set-up of a scene, the solver's result from its start, and the comparison with the
    closed form (None without ``[lancret]``)."""

    setup: Setup
    result: RelaxResult
    comparison: Comparison | None
    morse_index: int | None = None  # negative directions of the Hessian (None: not accepted)


def relax_scene(scene: Scene, start: Rod | None = None,
                callback: Callback | None = None,
                su: Setup | None = None) -> RelaxRun:
    """Relax ``scene`` from ``start`` (default: its perturbed start) with its solver spec."""
    su = setup(scene) if su is None else su
    result = relax(su.start if start is None else start, su.boundary, scene.solver.method,
                   callback=callback, **scene.solver.options())
    comparison = None
    # a state that overflowed (finite coordinates, infinite energy) has nothing to compare
    if su.helix is not None and result.rod.is_finite() and np.isfinite(result.energy):
        comparison = compare(result.rod, su.helix, su.boundary)
    morse = None
    if result.accepted:  # O(N): the inertia of the banded Hessian (Sylvester, LDLᵀ)
        hb, _, _, _ = reduced_hessian(result.rod, su.boundary)
        morse = inertia(hb)[0]
    return RelaxRun(setup=su, result=result, comparison=comparison, morse_index=morse)
