"""The whole ``derod relax`` job after its inputs are checked: the dynamics-frames disk check,
the warm-up, the set-up, the solve under signals, and the results written.

The CLI checks the scene and the start state and prepares the output folder, then calls
:func:`relax_job` once: the command walks scene → output → studies and never goes back.
"""

from __future__ import annotations

import shutil
import sys
import time
from collections.abc import Callable
from contextlib import AbstractContextManager
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from derod.errors import DerodError
from derod.output.report import write_run
from derod.output.rod_vtk import FrameWriter
from derod.output.state import StateFile, load_start
from derod.scene import load_scene
from derod.scene.resources import disk_size, frames_estimate, frames_problem
from derod.scene.setup import setup
from derod.scene.spec import Scene
from derod.solvers.callback import Callback
from derod.solvers.interrupt import (
    Interrupted,
    SolverInterrupt,
    deferred_sigint,
    signals_exit_at_once,
    signals_raise,
)
from derod.solvers.result import RelaxResult, Status
from derod.studies.relax_run import relax_scene

WARM_EDGES = 12  # the warm-up run: compiles (or loads from the cache) what the solve will call

#: progress(label, max_iter, tol) → a context manager giving the solver's callback
Progress = Callable[[str, int, float | None], AbstractContextManager[Callback | None]]


@dataclass(frozen=True)
class JobOptions:
    """What the command line adds to a scene for one relax job."""

    source: str  # the scene's name or file, as given (the warm-up loads it again, small)
    overrides: dict  # the --set/option overrides, as given
    argv: list[str]  # the command line, for the report
    meshes: bool = True  # write the VTK files
    quiet: bool = False
    compiling: bool = False  # the Numba cache is empty: say so and time the compilation


@dataclass(frozen=True)
class JobOutcome:
    report: dict
    result: RelaxResult
    interrupted_status: int  # 128 + the signal if the solve was interrupted
    accepted: bool  # the result is an accepted equilibrium (result.accepted)


def frames_check(scene: Scene, out: Path, meshes: bool, quiet: bool) -> bool:
    """Whether the run streams dynamics frames to ``out``, after checking (before any
    computation) that their estimated size fits on its disk, and saying how much it is."""
    sv = scene.solver
    if sv.method != "dynamics" or not sv.frame_every or not meshes:
        return False
    problem = frames_problem(scene.rod.edges, sv.max_iter_for(), sv.frame_every,
                             free=shutil.disk_usage(out).free, where=str(out))
    if problem:
        raise DerodError(problem)
    if not quiet:
        frames, size = frames_estimate(scene.rod.edges, sv.max_iter_for(), sv.frame_every)
        print(f"derod: dynamics frames: up to {frames} (solver.frame_every = {sv.frame_every}, "
              f"solver.max_iter = {sv.max_iter_for()}), {2 * frames} files, about "
              f"{disk_size(size)}, written to {out} as they come", file=sys.stderr, flush=True)
    return True


def warm_up(job: JobOptions, notice: str) -> None:
    """Run the scene at WARM_EDGES edges for two iterations, so that the Numba kernels are
    compiled (first run) or loaded from the cache before the solver's clock starts: the
    solver time reported is the solve's, not the compiler's. Prints ``notice`` when
    compiling."""
    if job.compiling and not job.quiet:
        print(notice, file=sys.stderr, flush=True)
    t0 = time.perf_counter()
    # a signal during the compilation acts at once (exit 128 + the signal; nothing is written
    # yet): a Python handler waits for LLVM to return, up to a minute and more, and raises
    # where the solver catches it as an interrupted warm-up (a SIGTERM 25 s into a first run
    # was lost); `received` covers a signal that comes as the block ends
    with signals_raise() as received, signals_exit_at_once():
        try:
            small = load_scene(job.source, {**job.overrides, "rod.edges": WARM_EDGES,
                                            "solver.max_iter": 2, "solver.frame_every": 0})
            relax_scene(small)
        except (DerodError, ValueError, ArithmeticError):
            pass  # a scene that exists only at its own size (per-edge data): the solve compiles
    if received:
        raise Interrupted(received[0])
    if job.compiling and not job.quiet:
        print(f"derod: kernels compiled in {time.perf_counter() - t0:.0f} s", file=sys.stderr,
              flush=True)


def solve_and_write(scene: Scene, job: JobOptions, out: Path, progress: Progress,
                    resumed: StateFile | None = None, frames: bool = False) -> JobOutcome:
    """Set up ``scene``, relax it under :class:`SolverInterrupt` (from ``resumed`` if given,
    else its perturbed start) and write the results with signals deferred. ``frames``: stream
    the dynamics frames to ``out`` as they come."""
    su = setup(scene)
    # a state is a start, not a scene: stiffness and rest shape are the scene's
    start = su.start if resumed is None else load_start(resumed, su.rod)
    opts = scene.solver.options()
    writer = FrameWriter(out, su.boundary, scene.output.tube_radius) if frames else None
    with deferred_sigint():
        with SolverInterrupt() as stop, progress(f"{scene.name} {scene.solver.method}",
                                                 opts["max_iter"], opts["tol"]) as cb:
            run_ = relax_scene(scene, start, callback=stop.wrap(cb), su=su, frame_sink=writer)
        result = run_.result
        # a NaN/overflowing rod: no meshes (they need finite geometry), no floating-point noise
        sane = bool(np.isfinite(result.energy)) and result.status != Status.NOT_FINITE
        with np.errstate(**({} if sane else {"all": "ignore"})):
            report = write_run(out, result, su.boundary, su.helix, run_.comparison, scene.raw,
                               job.argv, scene.start.seed, meshes=sane and job.meshes,
                               tube_radius=scene.output.tube_radius,
                               morse_index=run_.morse_index, nullity=run_.nullity,
                               symmetries=run_.symmetries, frames=True,
                               equilibrium=run_.equilibrium, frame_writer=writer)
    return JobOutcome(report, result, stop.exit_status(), result.accepted)


def relax_job(scene: Scene, job: JobOptions, out: Path, progress: Progress, notice: str,
              resumed: StateFile | None = None, warm: bool = True) -> JobOutcome:
    """The job: frames check, warm-up (``warm``), then :func:`solve_and_write`."""
    frames = frames_check(scene, out, job.meshes, job.quiet)
    if warm:
        warm_up(job, notice)
    return solve_and_write(scene, job, out, progress, resumed, frames)
