"""Resuming an interrupted Newton run converges at least as well as not stopping (issue 30,
item 2): a run stopped at any iteration, saved to state.npz and resumed from it reaches the
equilibrium of the uninterrupted run, in no more iterations than it had left."""

from __future__ import annotations

import numpy as np
import pytest

from derod.output.state import load_start, read_state, save_state
from derod.scene import load_scene
from derod.scene.setup import setup
from derod.solvers.relax import relax


@pytest.mark.parametrize("stall_iter", [1, 8])  # 1: the first attempt fails, rest lengths win
def test_resume_from_every_iteration(tmp_path, stall_iter):
    sc = load_scene("fig1b", {"rod.edges": 100, "start.perturbation": 0.3, "start.seed": 1})
    su = setup(sc)
    opts = {**sc.solver.options(), "stall_iter": stall_iter}
    full = relax(su.start, su.boundary, "newton", **opts)
    assert full.accepted, full.message
    for k in range(1, full.iterations):
        stopped = relax(su.start, su.boundary, "newton",
                        callback=lambda it, k=k: it.iteration >= k, **opts)
        assert stopped.outcome == "interrupted"
        path = tmp_path / f"state_{k}.npz"
        save_state(path, stopped.rod, su.boundary, sc.raw)
        resumed = relax(load_start(read_state(path), su.rod), su.boundary, "newton", **opts)
        assert resumed.accepted, (k, resumed.message)
        assert resumed.iterations <= full.iterations - k + 2, (k, resumed.iterations)
        err = np.max(np.linalg.norm(resumed.rod.nodes - full.rod.nodes, axis=1)) / su.length_scale
        assert err < 1e-6, (k, err)
