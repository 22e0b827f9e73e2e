"""One relaxation of a scene, the path every front end takes: scene → rod → solver → result,
compared with the closed form where the scene has one."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from derod.analysis.compare import Comparison, compare
from derod.analysis.equilibrium import Equilibrium
from derod.model.rod import Rod
from derod.scene.setup import Setup, setup
from derod.scene.spec import Scene
from derod.solvers.callback import Callback
from derod.solvers.relax import relax
from derod.solvers.result import RelaxResult


@dataclass(frozen=True)
class RelaxRun:
    """The set-up of a scene, the solver's result from its start, what is known at its final
    state (reactions, resultants, Morse index: each computed once, for the report, the VTK
    files and the comparison) and the comparison with the closed form (None without
    ``[lancret]``)."""

    setup: Setup
    result: RelaxResult
    comparison: Comparison | None
    equilibrium: Equilibrium | None = None
    morse_index: int | None = None  # negative directions of the Hessian (None: not accepted)
    nullity: int | None = None  # zero modes from symmetry, not counted in morse_index
    symmetries: tuple[str, ...] = ()


def relax_scene(scene: Scene, start: Rod | None = None,
                callback: Callback | None = None,
                su: Setup | None = None,
                frame_sink: Callable[[float, Rod], None] | None = None) -> RelaxRun:
    """Relax ``scene`` from ``start`` (default: its perturbed start) with its solver spec.
    ``frame_sink``: where a dynamics run's frames go as they come (see
    :func:`derod.solvers.dynamics.dynamics`); None keeps them in the result."""
    su = setup(scene) if su is None else su
    opts = scene.solver.options()
    if frame_sink is not None and scene.solver.method == "dynamics":
        opts["frame_sink"] = frame_sink
    result = relax(su.start if start is None else start, su.boundary, scene.solver.method,
                   callback=callback, **opts)
    eq = Equilibrium(result.rod, su.boundary)
    comparison = None
    # a state that overflowed (finite coordinates, infinite energy) has nothing to compare
    if su.helix is not None and result.rod.is_finite() and np.isfinite(result.energy):
        comparison = compare(result.rod, su.helix, su.boundary, reactions=eq.reactions)
    if not result.accepted:
        return RelaxRun(setup=su, result=result, comparison=comparison, equilibrium=eq)
    # O(N): the inertia of the banded Hessian (Sylvester, LDLᵀ) on the complement of the
    # symmetry zero modes
    ix = eq.morse
    return RelaxRun(setup=su, result=result, comparison=comparison, equilibrium=eq,
                    morse_index=ix.morse_index, nullity=ix.nullity, symmetries=ix.symmetries)
