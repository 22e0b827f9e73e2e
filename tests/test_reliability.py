"""Reliability of the ``derod`` command line.

1. User errors exit 2 with exactly one line on stderr (no traceback); ``--debug`` before or
   after the command shows the traceback; internal errors exit 1 saying how to report them.
2. A bad output directory is reported before any computation (corpus:
   tests/data/bad/runtime/, scenes that validate but cannot run).
3. A relaxation that fails (iteration limit, NaN, line search, dynamics blow-up) writes a
   report with ``status: "failed"``, its reason and a hint, and a loadable, finite state; exit 1.
4. Ctrl-C (SIGINT) during newton and dynamics writes the last state and an ``interrupted``
   report (exit 130); ``--start`` resumes from it to the same equilibrium as an uninterrupted
   run. SIGINT while the results are written never leaves partial files.
5. SIGINT then SIGKILL at seeded random delays: the result files are absent or complete.
6. Hostile expressions (through ``derod validate`` and ``derod relax``) create no file and
   import nothing.
"""

from __future__ import annotations

import dataclasses
import importlib
import json
import os
import random
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import meshio
import numpy as np
import pytest

import derod.studies.relax_job as relax_job
import derod.studies.relax_run as relax_run
from derod.cli.main import build_parser, main
from derod.output.files import MANIFEST_NAME
from derod.output.state import load_state
from derod.scene import load_scene
from derod.scene.setup import setup
from derod.solvers.interrupt import READY_ENV

DATA = Path(__file__).parent / "data" / "bad"
RUNTIME = DATA / "runtime"
REPO = Path(__file__).resolve().parents[1]
RESULT_FILES = ("state.npz", "report.json", "rod.vtu", "rod.vtp", "tube.vtu", "closed_form.vtu")
# what atomic_write leaves behind when the process is killed: hidden, never a final name
TEMP_NAME = re.compile(r"^\.(?P<name>[^/]+)\.tmp-[0-9a-f]{8}(\.\w+)?$")
SMALL = ["fig1b", "--edges", "40", "--quiet"]


def expected(path: Path) -> str:
    first = path.read_text(encoding="utf-8").splitlines()[0]
    assert first.startswith("# expect: ")
    return first.removeprefix("# expect: ").strip()


def run_cli(capsys, *argv) -> tuple[int, str, str]:
    rc = main([str(a) for a in argv])
    captured = capsys.readouterr()
    return rc, captured.out, captured.err


def assert_one_line(err: str, *fragments: str) -> str:
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert "Traceback" not in err
    for fragment in fragments:
        assert fragment in lines[0], lines[0]
    return lines[0]


def strict_json(path: Path) -> dict:
    def no_constant(name):
        raise AssertionError(f"{path}: non-standard JSON constant {name}")

    with open(path, encoding="utf-8") as fh:
        return json.load(fh, parse_constant=no_constant)


def load_finite_state(path: Path):
    rod, boundary, scene = load_state(path)
    for a in (rod.nodes, rod.theta, rod.ref_tangents, rod.ref_directors, rod.ref_twist):
        assert np.isfinite(a).all()
    return rod, boundary, scene


def no_temp_files(directory: Path) -> bool:
    return not any(".tmp-" in p.name or ".derod-write-probe" in p.name
                   for p in directory.rglob("*"))


@pytest.fixture
def no_compute(monkeypatch):
    """Fail the test if derod relax gets as far as building or relaxing a rod."""

    def forbidden(*args, **kwargs):
        raise AssertionError("computation started before the input was checked")

    monkeypatch.setattr(relax_job, "setup", forbidden)
    monkeypatch.setattr(relax_run, "relax", forbidden)


# --------------------------------------------------------------------------------------------
# 1. user errors, --debug, internal errors


def _user_error_cases(tmp: Path) -> list[tuple[list[str], list[str]]]:
    (tmp / "full").mkdir()
    (tmp / "full" / "keep.txt").write_text("x")
    (tmp / "a_file").write_text("x")
    np.savez(tmp / "not_a_state.npz", x=np.zeros(3))
    return [
        (["relax", "fig1z"], ["unknown scene 'fig1z'", "did you mean"]),
        (["relax", "fig1b", "--set", "rod.edgez=40"], ["rod.edgez", "unknown key"]),
        (["relax", "fig1b", "--set", "rod.edges=abc"], ["rod.edges: expected an integer"]),
        (["relax", "fig1b", "--set", "solver.tol=-1"], ["solver.tol: must be > 0"]),
        (["relax", "fig1b", "--set", "noequals"], ["expected KEY=VALUE"]),
        (["relax", "fig1b", "--edges", "abc"], ["--edges", "invalid int value"]),
        (["relax", "fig1b", "--method", "magic"], ["--method", "invalid choice"]),
        (["relax", "fig1b", "--out", "full"], ["'full' is not empty", "--force"]),
        (["relax", "fig1b", "--out", "a_file"], ["'a_file' is a file"]),
        (["relax", "fig1b", "--out", "a_file/sub"], ["'a_file' is a file"]),
        (["relax", "fig1b", "--start", "missing.npz"], ["cannot read state file 'missing.npz'"]),
        (["relax", "fig1b", "--start", "not_a_state.npz"], ["not a derod state file"]),
        (["relax", str(DATA / "dunder.toml")], ["dunder.toml: rod.bending", "not allowed"]),
        (["relax", str(DATA / "missing_state.toml")], ["start.state: cannot read"]),
        (["relax", str(DATA / "invalid_toml.toml")], ["invalid_toml.toml"]),
        (["validate", str(DATA / "edges_too_few.toml")], ["rod.edges"]),
        (["relax", "no_such_dir/scene.toml"], ["scene file 'no_such_dir/scene.toml' not found"]),
        (["frobnicate"], ["invalid choice: 'frobnicate'"]),
    ]


def test_user_errors_exit_2_with_one_line_and_compute_nothing(tmp_path, monkeypatch, capsys,
                                                              no_compute):
    monkeypatch.chdir(tmp_path)
    cases = _user_error_cases(tmp_path)
    before = sorted(p.name for p in tmp_path.iterdir())
    for argv, fragments in cases:
        rc, out, err = run_cli(capsys, *argv)
        assert rc == 2, (argv, err)
        assert_one_line(err, *fragments)
        assert out == "", argv
    # nothing was created: no results/ directory, no half-made output directory
    assert sorted(p.name for p in tmp_path.iterdir()) == before
    assert sorted(p.name for p in (tmp_path / "full").iterdir()) == ["keep.txt"]


def test_a_start_state_with_the_wrong_number_of_edges_is_a_user_error(tmp_path, monkeypatch,
                                                                      capsys):
    monkeypatch.chdir(tmp_path)
    rc, _, err = run_cli(capsys, "relax", "cantilever", "--quiet", "--out", "a")
    assert rc == 0, err
    monkeypatch.setattr(relax_run, "relax", lambda *a, **k: pytest.fail("relax was called"))
    rc, _, err = run_cli(capsys, "relax", "cantilever", "--edges", "20", "--start",
                         "a/state.npz", "--out", "b")
    assert rc == 2
    assert_one_line(err, "has 50 edges, the scene 20")
    assert not (tmp_path / "b").exists()  # checked before the output directory is made


@pytest.mark.parametrize("where", ["before", "after"])
def test_debug_shows_the_traceback_before_or_after_the_command(where, tmp_path, monkeypatch,
                                                               capsys):
    monkeypatch.chdir(tmp_path)
    argv = ["relax", "fig1z"]
    argv = ["--debug", *argv] if where == "before" else [*argv, "--debug"]
    rc, _, err = run_cli(capsys, *argv)
    assert rc == 2
    assert "Traceback (most recent call last)" in err and "DerodError" in err
    assert err.splitlines()[-1].startswith("derod: error: unknown scene 'fig1z'")


def test_debug_is_parsed_in_either_position():
    parser = build_parser()
    assert parser.parse_args(["--debug", "relax"]).debug is True
    assert parser.parse_args(["relax", "--debug"]).debug is True
    assert parser.parse_args(["--debug", "relax", "--debug"]).debug is True
    assert parser.parse_args(["relax"]).debug is False
    assert parser.parse_args(["--debug", "validate", "fig1b"]).debug is True


@pytest.mark.parametrize("debug", [False, True])
def test_an_internal_error_exits_1_and_says_how_to_report_it(debug, tmp_path, monkeypatch,
                                                             capsys):
    monkeypatch.chdir(tmp_path)

    def broken(scene):
        raise RuntimeError("boom\nsecond line")

    monkeypatch.setattr(relax_job, "setup", broken)
    rc, _, err = run_cli(capsys, *(["--debug"] if debug else []), "relax", "cantilever")
    assert rc == 1
    last = err.splitlines()[-1]
    assert last.startswith("derod: internal error: RuntimeError: boom; second line")
    assert "report" in last and "bug" in last
    if debug:
        assert "Traceback (most recent call last)" in err
    else:
        assert_one_line(err)
        assert "--debug" in last


def test_python_dash_m_runs_the_cli(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "derod.cli.main", "relax", "fig1z"],
                          cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert_one_line(proc.stderr, "unknown scene 'fig1z'")
    assert list(tmp_path.iterdir()) == []


# --------------------------------------------------------------------------------------------
# 2. the output directory is checked before any computation


@pytest.mark.parametrize("path", sorted(RUNTIME.glob("*.toml")), ids=lambda p: p.stem)
def test_runtime_corpus_fails_before_any_computation(path, tmp_path, monkeypatch, capsys,
                                                     no_compute):
    # output.dir is relative to the current directory, which holds a copy of the scene file:
    # the output directory would be below a regular file
    shutil.copy(path, tmp_path / path.name)
    monkeypatch.chdir(tmp_path)
    rc, _, err = run_cli(capsys, "validate", path.name)
    assert rc == 0, err  # the scene itself is valid
    rc, out, err = run_cli(capsys, "relax", path.name)
    assert rc == 2
    assert_one_line(err, "derod: error: ", expected(path))
    assert sorted(p.name for p in tmp_path.iterdir()) == [path.name]
    assert (tmp_path / path.name).read_bytes() == path.read_bytes()


# --------------------------------------------------------------------------------------------
# 3. failed relaxations: report, last state, exit 1


def check_failed_run(out: Path, reason: str, hint: str) -> dict:
    report = strict_json(out / "report.json")
    assert report["converged"] is False
    assert report["status"] == "failed"
    assert report["reason"] == reason
    assert hint in report["message"]
    rod, _, scene = load_finite_state(out / "state.npz")
    assert rod.n_edges == report["edges"]
    with np.load(out / "state.npz") as data:
        assert str(data["status"]) == "failed"
    assert no_temp_files(out)
    return report


def test_iteration_limit(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    rc, _, err = run_cli(capsys, "relax", *SMALL, "--max-iter", "1", "--out", "o")
    assert rc == 1, err
    report = check_failed_run(tmp_path / "o", "max_iter", "raise max_iter")
    assert report["iterations"] == 1 and report["residual"] > 1e-9
    # the command line of this call (main(argv)), not that of the test runner
    assert report["provenance"]["command"] == ["derod", "relax", *SMALL, "--max-iter", "1",
                                               "--out", "o"]
    start = setup(load_scene("fig1b", {"rod.edges": 40})).start
    rod, _, _ = load_state(tmp_path / "o" / "state.npz")
    assert not np.allclose(rod.nodes, start.nodes)  # the state after the iteration
    assert set(report["files"]) == {"rod.vtu", "rod.vtp", "tube.vtu", "closed_form.vtu"}


def test_a_start_that_overflows(tmp_path, monkeypatch, capsys):
    """A perturbation so large that the energy overflows at the start: not_finite at iteration
    0; the state is the (finite) start; no meshes; exit 1."""
    monkeypatch.chdir(tmp_path)
    rc, _, err = run_cli(capsys, "relax", *SMALL, "--perturbation", "1e200", "--out", "o")
    assert rc == 1, err
    report = check_failed_run(tmp_path / "o", "not_finite", "reduce the perturbation")
    assert report["residual"] is None and report["energy"]["total"] is None
    assert "files" not in report
    start = setup(load_scene("fig1b", {"rod.edges": 40, "start.perturbation": 1e200})).start
    rod, _, _ = load_state(tmp_path / "o" / "state.npz")
    np.testing.assert_array_equal(rod.nodes, start.nodes)


def no_warm_up(monkeypatch) -> None:
    """Leave out the relax job's small warm-up solve (derod.studies.relax_job.warm_up), which
    would take the calls a test counts to fail the run's own solve."""
    monkeypatch.setattr(relax_job, "warm_up", lambda *args, **kwargs: None)


@pytest.mark.parametrize("method", ["newton", "dynamics"])
def test_nan_during_the_run_keeps_the_last_finite_state(method, tmp_path, monkeypatch, capsys):
    """The rod becomes NaN in the middle of a run (a frame refresh poisoned at its 4th call):
    the solver reports not_finite with the NaN rod; relax writes a finite state instead, which
    can be resumed, and no meshes."""
    from derod.model.rod import Rod

    monkeypatch.chdir(tmp_path)
    original, real_relax = Rod.refresh_frames, relax_run.relax
    calls = []

    def poisoned(self):
        original(self)
        calls.append(1)
        if len(calls) == 4:
            self.nodes[5] = np.nan

    def relax_poisoned(*args, **kwargs):  # poison the solver's rod only, not the setup
        with monkeypatch.context() as m:
            m.setattr(Rod, "refresh_frames", poisoned)
            return real_relax(*args, **kwargs)

    monkeypatch.setattr(relax_run, "relax", relax_poisoned)
    no_warm_up(monkeypatch)
    args = ["relax", "cantilever", "--quiet", "--method", method, "--out", "o"]
    rc, _, err = run_cli(capsys, *args)
    assert rc == 1, err
    assert len(calls) == 4  # newton: no monotone reference to go back to at that iteration
    report = check_failed_run(tmp_path / "o", "not_finite", "reduce the perturbation")
    assert "last finite state" in report["message"]
    assert "files" not in report
    assert report["iterations"] == 3
    monkeypatch.setattr(relax_run, "relax", real_relax)
    rc, _, err = run_cli(capsys, "relax", "cantilever", "--quiet", "--start", "o/state.npz",
                         "--out", "again")
    assert rc == 0, err
    assert strict_json(tmp_path / "again" / "report.json")["converged"] is True


def test_line_search_failure(tmp_path, monkeypatch, capsys):
    newton = importlib.import_module("derod.solvers.newton")  # the module, not the function

    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(newton, "_accept", lambda *args: False)  # no step is ever accepted
    # no full Newton step (the best of two full steps converges without the line search),
    # and no fallback strategy (rest-length start, homotopy, descent) mends the failure
    monkeypatch.setattr(newton, "_full_step", lambda p, q, d: (
        q, dataclasses.replace(p.evaluate(q, 1), energy=float("nan"))))
    monkeypatch.setattr(newton, "_retry", lambda *args: False)
    rc, _, err = run_cli(capsys, "relax", *SMALL, "--out", "o")
    assert rc == 1, err
    check_failed_run(tmp_path / "o", "line_search", "raise tol")


def test_dynamics_blowup(tmp_path, monkeypatch, capsys):
    """An enormous undamped time step from a far start: no step converges even after halving
    dt; the state is the last accepted one (here the start)."""
    monkeypatch.chdir(tmp_path)
    rc, _, err = run_cli(capsys, "relax", *SMALL, "--method", "dynamics", "--perturbation", "3",
                         "--set", "solver.dt=1e9", "--set", "solver.damping=0", "--out", "o")
    assert rc == 1, err
    report = check_failed_run(tmp_path / "o", "dynamics_blowup", "smaller dt")
    assert report["iterations"] == 0


def test_dynamics_blowup_after_some_steps(tmp_path, monkeypatch, capsys):
    """Time steps fail from the 6th on: the state written is the one after 5 steps."""
    dynamics = importlib.import_module("derod.solvers.dynamics")

    monkeypatch.chdir(tmp_path)
    original = dynamics._implicit_step
    steps = []

    def failing(p, *args):
        q = original(p, *args) if len(steps) < 5 else None
        if q is not None:
            steps.append(q.copy())
        return q

    monkeypatch.setattr(dynamics, "_implicit_step", failing)
    no_warm_up(monkeypatch)
    rc, _, err = run_cli(capsys, "relax", *SMALL, "--method", "dynamics", "--out", "o")
    assert rc == 1, err
    report = check_failed_run(tmp_path / "o", "dynamics_blowup", "smaller dt")
    assert report["iterations"] == 5
    rod, _, _ = load_state(tmp_path / "o" / "state.npz")
    np.testing.assert_array_equal(rod.q, steps[-1])


# --------------------------------------------------------------------------------------------
# 4. Ctrl-C: interrupted runs are written and can be resumed


@pytest.fixture
def spawn():
    """``spawn(args, cwd, ready)`` starts ``derod relax ARGS`` with the ready marker set; every
    process still running at the end of the test is killed."""
    started: list[subprocess.Popen] = []

    def start(args: list[str], cwd: Path, ready: Path) -> subprocess.Popen:
        # the delay keeps a fast solve (newton below round-off stops by itself: stagnated
        # after about 8 iterations; dynamics grows its step) running until the signal arrives
        env = dict(os.environ, **{READY_ENV: str(ready), "DEROD_TEST_ITERATION_DELAY": "0.2"})
        proc = subprocess.Popen([sys.executable, "-m", "derod.cli.main", "relax", *args],
                                cwd=cwd, env=env, stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True)
        started.append(proc)
        return proc

    yield start
    for proc in started:
        if proc.poll() is None:
            proc.kill()
        proc.communicate()


def wait_ready(proc: subprocess.Popen, ready: Path, timeout: float = 120.0) -> None:
    """Until the solver loop runs (the marker file); fail if the process ends first."""
    t_end = time.monotonic() + timeout
    while not ready.exists():
        if proc.poll() is not None:
            out, err = proc.communicate()
            pytest.fail(f"derod relax ended ({proc.returncode}) before the solver started: {err}")
        if time.monotonic() > t_end:
            proc.kill()
            pytest.fail("derod relax did not start its solver in time")
        time.sleep(0.02)


# newton below the round-off floor stops only when it stagnates; dynamics from a tiny time step
SLOW = {
    # below the round-off floor and never stagnating: runs until the signal
    "newton": ["fig1b", "--edges", "60", "--tol", "1e-30", "--max-iter", "10000000",
               "--set", "solver.stall_iter=1000000"],
    "dynamics": ["cantilever", "--method", "dynamics", "--set", "solver.dt=1e-4",
                 "--max-iter", "10000000"],
}
RESUME = {"newton": ["fig1b", "--edges", "60"],
          "dynamics": ["cantilever", "--method", "dynamics"]}


def test_ctrl_c_writes_the_last_state_and_resume_converges(tmp_path, monkeypatch, capsys, spawn):
    procs = {}
    for method, args in SLOW.items():
        (tmp_path / method).mkdir()
        ready = tmp_path / f"{method}.ready"
        procs[method] = (spawn([*args, "--out", "out"], tmp_path / method, ready), ready)
    for proc, ready in procs.values():
        wait_ready(proc, ready)
    time.sleep(0.5)
    for proc, _ in procs.values():
        proc.send_signal(signal.SIGINT)
    monkeypatch.chdir(tmp_path)
    for method, (proc, _) in procs.items():
        out, err = proc.communicate(timeout=60)
        assert proc.returncode == 130, err
        assert "interrupted after" in err and "--start" in err
        assert "Traceback" not in err
        assert "interrupted" in out  # the summary
        res = tmp_path / method / "out"
        report = strict_json(res / "report.json")
        assert report["status"] == "interrupted" and report["reason"] == "interrupted"
        assert report["converged"] is False and report["iterations"] > 0
        assert "resume" in report["message"]
        load_finite_state(res / "state.npz")
        with np.load(res / "state.npz") as data:
            assert str(data["status"]) == "interrupted"
        assert set(report["files"]) <= set(RESULT_FILES) and "tube.vtu" in report["files"]
        assert no_temp_files(res)

        # resume (same scene, default settings) and compare with an uninterrupted run
        state = res / "state.npz"
        rc, _, err = run_cli(capsys, "relax", *RESUME[method], "--quiet", "--start", state,
                             "--out", f"{method}_resumed")
        assert rc == 0, err
        rc, _, err = run_cli(capsys, "relax", *RESUME[method], "--quiet",
                             "--out", f"{method}_reference")
        assert rc == 0, err
        a = strict_json(tmp_path / f"{method}_resumed" / "report.json")
        b = strict_json(tmp_path / f"{method}_reference" / "report.json")
        assert a["converged"] and b["converged"]
        assert a["energy"]["total"] == pytest.approx(b["energy"]["total"], rel=1e-9, abs=1e-12)
        ra, _, _ = load_state(tmp_path / f"{method}_resumed" / "state.npz")
        rb, _, _ = load_state(tmp_path / f"{method}_reference" / "state.npz")
        scale = np.abs(rb.nodes).max()
        assert np.abs(ra.nodes - rb.nodes).max() <= 1e-7 * scale
        d1a, _ = ra.material_frame()
        d1b, _ = rb.material_frame()
        assert np.abs(d1a - d1b).max() <= 1e-7


def test_resume_from_the_scene_start_state(tmp_path, monkeypatch, capsys):
    """[start] state in a scene resumes like --start."""
    monkeypatch.chdir(tmp_path)
    rc, _, err = run_cli(capsys, "relax", *SMALL, "--max-iter", "2", "--out", "first")
    assert rc == 1, err
    state = tmp_path / "first" / "state.npz"
    rc, _, err = run_cli(capsys, "relax", *SMALL, "--set", f"start.state={json.dumps(str(state))}",
                         "--out", "second")
    assert rc == 0, err
    rc, _, err = run_cli(capsys, "relax", *SMALL, "--start", state, "--out", "third")
    assert rc == 0, err
    a = strict_json(tmp_path / "second" / "report.json")
    b = strict_json(tmp_path / "third" / "report.json")
    assert a["converged"] and b["converged"]
    assert a["iterations"] == b["iterations"] and a["energy"] == b["energy"]


def _signal_self_in_fsync(monkeypatch, times: int) -> None:
    """Send SIGINT ``times`` times to this process when the first result file is fsynced,
    i.e. while it is only a temporary file."""
    import derod.output.files as io

    original = io._fsync_file
    sent = []

    def fsync(path):
        if not sent:
            sent.append(path)
            for _ in range(times):
                os.kill(os.getpid(), signal.SIGINT)
        original(path)

    monkeypatch.setattr(io, "_fsync_file", fsync)


def test_one_ctrl_c_while_writing_lets_the_results_finish(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    _signal_self_in_fsync(monkeypatch, 1)
    rc, _, err = run_cli(capsys, "relax", *SMALL, "--out", "o")
    assert rc == 130
    assert "finishing writing the results" in err and "derod: interrupted" in err
    report = strict_json(tmp_path / "o" / "report.json")
    assert report["status"] == "converged"  # the run had finished before the Ctrl-C
    load_finite_state(tmp_path / "o" / "state.npz")
    for name in report["files"]:
        read_output(tmp_path / "o" / name)
    assert no_temp_files(tmp_path / "o")


def read_output(path: Path) -> None:
    """Read a written mesh: meshio's formats, or a .vtp polyline (ParaView's XML reader)."""
    if path.suffix != ".vtp":
        meshio.read(path)
        return
    vtk = pytest.importorskip("vtk")
    reader = vtk.vtkXMLPolyDataReader()
    reader.SetFileName(str(path))
    reader.Update()
    assert reader.GetOutput().GetNumberOfPoints() > 0, path


def test_two_ctrl_c_while_writing_abort_without_partial_files(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    handler = signal.getsignal(signal.SIGINT)
    _signal_self_in_fsync(monkeypatch, 2)
    rc, _, err = run_cli(capsys, "relax", *SMALL, "--out", "o")
    assert rc == 130
    assert err.splitlines()[-1] == "derod: interrupted"
    # the first file (state.npz) was being written: neither it nor its temporary file remain
    # (only the record that derod was writing it, so that a rerun replaces what is there)
    assert [p.name for p in (tmp_path / "o").iterdir()] == [MANIFEST_NAME]
    assert (tmp_path / "o" / MANIFEST_NAME).read_text().splitlines()[1:] == ["state.npz"]
    assert signal.getsignal(signal.SIGINT) is handler


# --------------------------------------------------------------------------------------------
# 5. SIGINT then SIGKILL: result files are absent or complete, never truncated

KILL_RUN = ["fig1b", "--edges", "100", "--method", "dynamics", "--set", "solver.dt=0.05",
            "--max-iter", "10000000", "--quiet", "--out", "out"]
_rng = random.Random(20240611)
# mostly while the results are written (about 0.3 s), two later (the run may have ended)
KILL_DELAYS = sorted([round(_rng.uniform(0.05, 0.5), 3) for _ in range(6)]
                     + [round(_rng.uniform(0.5, 3.0), 3) for _ in range(2)])


def check_after_kill(out: Path) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """Every final name is complete; the rest are hidden temporary files (SIGKILL gives no
    chance to remove them). Returns (final names present, temporary files)."""
    present, temporary = [], []
    for p in sorted(out.iterdir()):
        if p.name in RESULT_FILES:
            present.append(p.name)
            continue
        if p.name == MANIFEST_NAME:  # the record of what the killed run wrote
            continue
        m = TEMP_NAME.match(p.name)
        assert m and m.group("name") in RESULT_FILES, f"unexpected file {p.name}"
        temporary.append(p.name)
    if "state.npz" in present:
        load_finite_state(out / "state.npz")
    if "report.json" in present:
        report = strict_json(out / "report.json")
        assert report["status"] == "interrupted"
        assert "state.npz" in present  # written first
        assert set(report.get("files", [])) <= set(present)
    for name in present:
        if name.endswith(".vtu"):
            mesh = meshio.read(out / name)
            assert len(mesh.points) > 0
    return tuple(present), tuple(temporary)


def test_sigint_then_sigkill_never_leaves_partial_files(tmp_path, spawn):
    runs = []
    for delay in KILL_DELAYS:
        cwd = tmp_path / f"run_{delay}"
        cwd.mkdir()
        ready = cwd / "ready"
        runs.append((spawn(KILL_RUN, cwd, ready), ready, cwd, delay))
    for proc, ready, _, _ in runs:
        wait_ready(proc, ready)
    t0 = time.monotonic()
    for proc, *_ in runs:
        proc.send_signal(signal.SIGINT)
    for proc, _, _, delay in runs:  # sorted by delay
        time.sleep(max(0.0, t0 + delay - time.monotonic()))
        proc.send_signal(signal.SIGKILL)
    outcomes = []
    for proc, _, cwd, delay in runs:
        proc.communicate(timeout=60)
        assert proc.returncode in (-signal.SIGKILL, 130)
        outcomes.append((delay, proc.returncode, check_after_kill(cwd / "out")))
    print("\nSIGINT -> SIGKILL delay (s), exit status, result files [temporary files left]:")
    for delay, rc, (present, temporary) in outcomes:
        print(f"  {delay:.3f}  {rc:4d}  {', '.join(present) or '(none)'}  {list(temporary)}")


# --------------------------------------------------------------------------------------------
# 6. hostile expressions run nothing


HOSTILE = [DATA / "hostile_system.toml", DATA / "hostile_open.toml", DATA / "dunder.toml"]
HOSTILE_SET = ["rod.bending=__import__('os').system('touch pwned')",
               "rod.twisting=open('x','w')",
               "rod.bending=__import__('this')",
               "rod.stretching=().__class__.__base__.__subclasses__()"]


def test_hostile_expressions_create_no_file_and_import_nothing(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    rc, _, _ = run_cli(capsys, "validate", "fig1b")  # the command modules are imported now
    assert rc == 0
    modules = set(sys.modules)
    calls = []
    for path in HOSTILE:
        calls += [["validate", path], ["relax", path]]
    calls += [["validate", "cantilever", "--set", item] for item in HOSTILE_SET]
    calls += [["relax", "cantilever", "--set", item] for item in HOSTILE_SET]
    for argv in calls:
        rc, out, err = run_cli(capsys, *argv)
        assert rc == 2, argv
        assert_one_line(err, "is not allowed")
        assert out == ""
    assert list(tmp_path.iterdir()) == []
    assert not (REPO / "pwned").exists() and not (REPO / "x").exists()
    assert set(sys.modules) == modules


# ------------------------------------------------------------------------------------------
# a signal during the first compilation of the kernels (issue 26 item 10)


def test_a_signal_during_the_warm_up_is_not_lost(tmp_path, monkeypatch, capsys):
    """The warm-up's solver caught the signal as an interrupted warm-up and the run went on (a
    SIGTERM 25 s into a first run: exit 0 after 116 s): it now stops the command, exit 143."""
    import contextlib

    real = relax_run.relax_scene
    calls = []

    def warm_up_hit_by_sigterm(scene, *a, **k):
        if not calls:  # the warm-up: the signal comes inside the solver, which catches it
            calls.append(scene)
            with contextlib.suppress(KeyboardInterrupt):
                os.kill(os.getpid(), signal.SIGTERM)
                time.sleep(5)  # the handler raises here
        return real(scene, *a, **k)

    monkeypatch.setattr(relax_job, "relax_scene", warm_up_hit_by_sigterm)
    monkeypatch.setattr(relax_job, "signals_exit_at_once", contextlib.nullcontext)
    monkeypatch.chdir(tmp_path)
    t0 = time.monotonic()
    assert main(["relax", "cantilever", "--edges", "20", "--out", "o", "--no-meshes"]) == 143
    assert time.monotonic() - t0 < 4.0 and len(calls) == 1
    assert "interrupted" in capsys.readouterr().err
    assert not (tmp_path / "o" / "report.json").exists()


_HELD_IN_C = r"""
import ctypes, os, signal, threading, time
from derod.solvers.interrupt import signals_exit_at_once, signals_raise
libc = ctypes.CDLL(None)
with signals_raise(), signals_exit_at_once():
    threading.Timer(0.5, os.kill, (os.getpid(), signal.SIGTERM)).start()
    libc.pause()  # a long C call (as LLVM's passes): no Python handler can run inside
print("not reached")
"""


def test_a_signal_ends_a_long_c_call_inside_signals_exit_at_once():
    """In a C call that never returns to the interpreter (libc pause, with the signals
    blocked), the watcher thread still exits the process with 128 + the signal."""
    t0 = time.monotonic()
    proc = subprocess.run([sys.executable, "-c", _HELD_IN_C], capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == 143, proc.stderr
    assert proc.stderr.strip() == "derod: interrupted" and "not reached" not in proc.stdout
    assert time.monotonic() - t0 < 30
