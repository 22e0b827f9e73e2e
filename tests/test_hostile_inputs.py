"""Hostile and damaged inputs beyond state files (those are in test_hostile_state.py): every
one is a one-line user error (exit 2) before any computation, nothing hangs, nothing is
written; resources are checked up front."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from derod.cli.main import main

CANTILEVER = """
[rod]
length = 1.0
edges = 20
bending = 1.0
twisting = 1.0
[boundary]
start = "clamp"
end = "free"
end_force = [0.5, 0.0, 0.0]
"""


def one_line_error(capsys, argv, *fragments) -> str:
    rc = main([str(a) for a in argv])
    err = capsys.readouterr().err
    assert rc == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err and "internal error" not in err, err
    for f in fragments:
        assert f in lines[0], lines[0]
    return lines[0]


@pytest.mark.parametrize("key, value, fragment", [
    ("rod.length", "1e-300", "rod.length: must be between"),
    ("rod.length", "1e300", "rod.length: must be between"),
    ("rod.radius", "1e-200", "rod.radius: must be between"),
    ("rod.radius", "1e-60", "makes the default EA"),
    ("rod.bending", "1e200", "rod.bending: at most"),
    ("solver.dt", "1e-320", "solver.dt: must be between"),
    ("rod.edges", "10000000", "needs about"),
    ("title", '"evil \\u001b[31mred"', "title: contains control characters"),
])
def test_out_of_range_scenes_are_refused_by_validate_and_relax(tmp_path, monkeypatch, capsys,
                                                               key, value, fragment):
    monkeypatch.chdir(tmp_path)
    # the memory check against a machine of this project's size, whatever runs the test
    monkeypatch.setattr("derod.scene.resources.available_bytes", lambda: 24 * 2**30)
    (tmp_path / "s.toml").write_text(CANTILEVER)
    for argv in (["validate", "s.toml", "--set", f"{key}={value}"],
                 ["relax", "s.toml", "--set", f"{key}={value}", "--out", "o", "--quiet"]):
        line = one_line_error(capsys, argv, fragment)
        assert "\x1b" not in line
    assert not (tmp_path / "o").exists()


def test_a_byte_order_mark_is_accepted(tmp_path, capsys):
    (tmp_path / "bom.toml").write_bytes(b"\xef\xbb\xbf" + CANTILEVER.encode())
    assert main(["validate", str(tmp_path / "bom.toml")]) == 0


def test_deeply_nested_toml_is_a_user_error(tmp_path, capsys):
    depth = 5000
    (tmp_path / "deep.toml").write_text(CANTILEVER + "x = " + "[" * depth + "]" * depth + "\n")
    one_line_error(capsys, ["validate", tmp_path / "deep.toml"], "deep.toml", "nested")
    sweep = tmp_path / "deep_sweep.toml"
    sweep.write_text('base = "fig1b"\nx = ' + "[" * depth + "]" * depth + "\n")
    one_line_error(capsys, ["sweep", sweep, "--workers", "0"], "nested")


def _fifo(path: Path) -> Path:
    os.mkfifo(path)
    return path


@pytest.mark.parametrize("kind", ["fifo", "directory"])
def test_an_array_file_that_is_not_a_regular_file(tmp_path, monkeypatch, capsys, kind):
    monkeypatch.chdir(tmp_path)
    target = tmp_path / "B.npy"
    _fifo(target) if kind == "fifo" else target.mkdir()
    (tmp_path / "s.toml").write_text(CANTILEVER.replace("bending = 1.0", 'bending = "B.npy"'))
    signal.alarm(30)  # a regression that blocks on the FIFO fails instead of hanging
    try:
        line = one_line_error(capsys, ["validate", "s.toml"], "rod.bending", "B.npy")
    finally:
        signal.alarm(0)
    assert ("FIFO" in line or "pipe" in line) if kind == "fifo" else "directory" in line


def test_a_scene_file_that_is_a_fifo_does_not_block(tmp_path, capsys):
    scene = _fifo(tmp_path / "s.toml")
    signal.alarm(30)
    try:
        one_line_error(capsys, ["validate", scene], "s.toml")
    finally:
        signal.alarm(0)


def test_negative_tol_and_huge_stability_sweeps_are_refused(tmp_path, capsys):
    one_line_error(capsys, ["stability", "fig1a", "--tol", "-1", "--out", tmp_path / "a"],
                   "--tol")
    one_line_error(capsys, ["stability", "fig1a", "--sweep", "rod.length=5:130:1000000000",
                            "--out", tmp_path / "b"], "at most")
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()


@pytest.mark.parametrize("extra, fragment", [
    (["--sweep", "rod.length=25:35:3", "--continue", "boundary.end_force=0:1"],
     "--sweep and --continue"),
    (["--extrapolate"], "--extrapolate needs --sweep"),
    (["--dynamic", "--sweep", "rod.length=25:35:3"], "--dynamic is for a single"),
    (["--direction", "1,0,0"], "--direction needs --continue"),
])
def test_stability_options_that_would_be_ignored_are_refused(tmp_path, capsys, extra,
                                                             fragment):
    one_line_error(capsys, ["stability", "fig1a", *extra, "--out", tmp_path / "o"], fragment)
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("body, fragment", [
    ('[vary]\n"rod.length" = { range = [1.0, 2.0, 1000000000] }\n', "at most 100000 values"),
    ('[vary]\n"rod.length" = { range = [1.0, 2.0, 1000] }\n'
     '"lancret.M3" = { range = [0.01, 0.02, 1000] }\n', "more than 100000"),
    ('[template]\neps = [0.1]\n[set]\n"rod.bending" = "1 + {eps:4000000000}*s"\n',
     "format width"),
])
def test_sweeps_are_bounded_before_anything_runs(tmp_path, capsys, monkeypatch, body,
                                                fragment):
    monkeypatch.chdir(tmp_path)  # default results: ./results/big.jsonl
    path = tmp_path / "big.toml"
    path.write_text('base = "fig1b"\n' + body)
    one_line_error(capsys, ["sweep", path, "--workers", "0"], fragment)
    assert not (tmp_path / "results" / "big.jsonl").exists()


def test_an_unreachable_scheduler_leaves_no_results_file(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    path = tmp_path / "s.toml"
    path.write_text('base = "fig1b"\n[set]\n"rod.edges" = 40\n[vary]\n"rod.length" = [10.0]\n')
    one_line_error(capsys, ["sweep", path, "--scheduler", "tcp://127.0.0.1:9"],
                   "cannot connect")
    assert not (tmp_path / "results" / "s.jsonl").exists()


def test_sweep_csv_of_records_whose_params_is_not_a_table(tmp_path, capsys):
    res = tmp_path / "r.jsonl"
    res.write_text(json.dumps({"case_id": "x", "index": 0, "status": "converged",
                               "params": [1, 2]}) + "\n")
    one_line_error(capsys, ["sweep", "csv", res, "--out", tmp_path / "r.csv"],
                   "'params' must be a table")


def test_a_sweep_whose_cases_carry_a_damaged_state_records_them_as_errors(tmp_path):
    """Validated per case: the damaged start is an `error` record naming the array, the
    sweep goes on, and no worker crashes (the cases run in a child process here)."""
    import numpy as np

    assert main(["relax", "fig1b", "--edges", "40", "--quiet", "--out", str(tmp_path / "r"),
                 "--max-iter", "1"]) in (0, 1)
    with np.load(tmp_path / "r" / "state.npz") as data:
        arrays = dict(data)
    arrays["ref_twist"] = arrays["ref_twist"][:5]  # the short array that corrupted memory
    np.savez(tmp_path / "bad.npz", **arrays)
    (tmp_path / "s.toml").write_text(textwrap.dedent(f"""
        base = "fig1b"
        [set]
        "rod.edges" = 40
        "start.state" = "{tmp_path / 'bad.npz'}"
        [vary]
        "rod.length" = [100.0, 130.0]
    """))
    proc = subprocess.run([sys.executable, "-m", "derod.cli.main", "sweep",
                           str(tmp_path / "s.toml"), "--workers", "0", "--quiet"],
                          capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert proc.returncode == 1, proc.stderr  # recorded, not converged
    recs = [json.loads(x) for x in (tmp_path / "results" / "s.jsonl").read_text()
            .splitlines()]
    assert len(recs) == 2
    for r in recs:
        assert r["status"] == "error" and "ref_twist" in r["message"], r["message"]


# ------------------------------------------------------------------------------------------
# issue 26 (third round): honest labels, exclusive folders, bounded resources


def _scene_rod(text: str, overrides: dict | None = None):
    import tempfile

    from derod.scene import load_scene
    from derod.scene.setup import setup
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "s.toml"
        p.write_text(text)
        su = setup(load_scene(str(p), overrides))
    return su


@pytest.mark.parametrize("method", ["newton", "minimize", "dynamics"])
@pytest.mark.parametrize("EA", [1e20, 1e60])
def test_a_rod_too_stiff_to_resolve_is_never_accepted(method, EA):
    """Item 1: a cantilever (tip load 0.5) with EA = 1e20 was "converged" with a kinked state
    (bending energy 0.78 against 0.040, residual 7.6e5): the floor-set tolerance was 1.5e7
    times the force scale. Whatever the method, a state is accepted only with a residual of at
    most 1 % of the force scale, and the failure says what to change."""
    from derod import relax
    from derod.solvers.problem import force_scale

    su = _scene_rod(CANTILEVER, {"rod.stretching": EA, "rod.edges": 50})
    res = relax(su.start, su.boundary, method, max_iter=40)
    assert not res.accepted and res.outcome == "failed", res.message
    assert res.status.name != "SUCCESS"
    assert "cannot resolve" in res.message and "rod.stretching" in res.message, res.message
    scale = force_scale(su.rod, su.boundary)
    assert not res.residual <= 1e-2 * scale


def test_a_stiff_but_resolvable_rod_is_accepted_and_right():
    """EA = 1e12 at 50 edges is near the limit but resolvable: accepted, and its bending
    energy is that of the nearly inextensible rod (EA = 1e8), to the relative residual."""
    from derod import relax

    ref = relax(*(lambda s: (s.start, s.boundary))(_scene_rod(CANTILEVER, {"rod.edges": 50})))
    su = _scene_rod(CANTILEVER, {"rod.stretching": 1e12, "rod.edges": 50})
    res = relax(su.start, su.boundary)
    assert ref.accepted and res.accepted, res.message
    assert abs(res.energy_parts["bend"] / ref.energy_parts["bend"] - 1) < 1e-3


def test_one_outcome_one_message_for_every_status_and_method():
    """Item 4: a dynamics run stopped at max_iter near the round-off floor wrote "converged"
    with the message "not converged: maximum number of iterations reached". For every status
    × method × residual (below the floor, at the tolerance, large), the outcome word and the
    message agree: "converged" is SUCCESS, or a stop within 10 × the round-off floor whose
    message says so; never a residual above 1 % of the force scale."""
    from derod.solvers.problem import Problem
    from derod.solvers.result import Status

    su = _scene_rod(CANTILEVER)
    for method in ("newton", "minimize", "dynamics"):
        for status in Status:
            for kind in ("tiny", "tol", "large"):
                p = Problem(su.rod, su.boundary)
                ev = p.evaluate(p.rod.q, 1)
                r = {"tiny": 0.1 * p.floor, "tol": 0.5 * p.tol, "large": 1e3 * p.force_scale}
                if status == Status.SUCCESS:
                    p.converged(r[kind])
                res = p.result(method, status, [1.0, r[kind]], ev, 5)
                words = res.message.split(":")[0]
                where = (method, status.name, kind, res.message)
                if res.outcome == "converged":
                    assert words.startswith("converged"), where
                    assert res.status == Status.SUCCESS or kind == "tiny", where
                elif res.outcome == "interrupted":
                    assert words in ("interrupted by the user", "stopped by the callback"), where
                else:
                    assert words in ("not converged", "failed"), where
                assert res.accepted == (res.outcome == "converged"), where
                if status == Status.SUCCESS and kind == "large":
                    assert res.outcome == "failed", where


@pytest.mark.parametrize("scene, value, fragments", [
    # item 5: the closed form integrates B over [0, 2L]; relax refused it, validate passed it
    ("fig1b", '"1.6 - s/L"', ["fig1b.toml: rod.bending must be positive everywhere, got "
                              "-9.76562e-05 at s=208.013", "[0, 260]"]),
    # item 5: a clamped end edge is centred on s = 0, where B = -0.005
    ("cantilever", '"s - 0.005"', ["rod.bending must be positive everywhere, got -0.005 at s=0"]),
    # item 6: B = -1 on a band narrower than an edge (50 edges), between the midpoints
    ("cantilever", '"1 - 2*exp(-((s-0.515)/0.003)**2)"', ["rod.bending must be positive",
                                                        "8193 points"]),
])
def test_validate_and_relax_refuse_the_same_profiles_with_plain_numbers(
        tmp_path, monkeypatch, capsys, scene, value, fragments):
    monkeypatch.chdir(tmp_path)
    lines = [one_line_error(capsys, argv, *fragments) for argv in (
        ["validate", scene, "--set", f"rod.bending={value}"],
        ["relax", scene, "--set", f"rod.bending={value}", "--out", "o", "--quiet"])]
    assert lines[0] == lines[1]  # one check, one message
    assert "np.float64" not in lines[0]
    assert not Path("o").exists()  # refused before the output folder is made


def test_validate_keys_says_what_is_checked(capsys):
    assert main(["validate", "--keys"]) == 0
    out = capsys.readouterr().out
    assert "8193 evenly spaced points" in out and "edge midpoints" in out


@pytest.mark.parametrize("argv", [
    ["self_weight", "--set", "rod.bending1=10", "--set", "rod.bending2=1"],
    [str(Path(__file__).parent.parent / "scenes" / "self_weight.toml"), "--set",
     'rod.bending1="1 + s"', "--set", "rod.bending2=[" + ", ".join(["2"] * 50) + "]"],
])
def test_validate_an_anisotropic_scene(capsys, argv):
    """Issue 30 item 3: `derod validate` crashed (KeyError: 'bending') on every anisotropic
    scene that relax runs."""
    assert main(["validate", *argv]) == 0, capsys.readouterr().err
    assert "B1 = " in capsys.readouterr().out


def test_a_deeply_nested_set_value_is_a_user_error(tmp_path, monkeypatch, capsys):
    """Item 11: `--set 'rod.bending=[[[[…]]]]'` was an internal error (RecursionError)."""
    monkeypatch.chdir(tmp_path)
    deep = "[" * 3000 + "1" + "]" * 3000
    for argv in (["validate", "cantilever", "--set", f"rod.bending={deep}"],
                 ["relax", "cantilever", "--set", f"rod.bending={deep}", "--out", "o"]):
        one_line_error(capsys, argv, "--set rod.bending: arrays nested too deeply")


def test_a_profile_file_that_is_a_symlink_loop_is_a_user_error(tmp_path, monkeypatch, capsys):
    """Item 11: `rod.bending = "loop.npy"` (a link to itself, relative) was an internal error
    (RuntimeError: Symlink loop, from Path.resolve)."""
    monkeypatch.chdir(tmp_path)
    os.symlink("loop.npy", "loop.npy")
    (tmp_path / "s.toml").write_text(CANTILEVER.replace("bending = 1.0", 'bending = "loop.npy"'))
    for argv in (["validate", "s.toml"], ["validate", "cantilever", "--set",
                                          'rod.bending="loop.npy"']):
        one_line_error(capsys, argv, "rod.bending: cannot read 'loop.npy'",
                       "loop of symbolic links")


def test_the_python_api_checks_its_arguments():
    """Item 10: `derod.relax([...])` raised AttributeError, `max_iter=-3` and `max_iter=1.5`
    were accepted (1.5 ran 2 iterations)."""
    import derod

    su = _scene_rod(CANTILEVER)
    with pytest.raises(TypeError, match="rod must be a derod Rod, got list"):
        derod.relax([[0, 0, 0], [1, 0, 0]], su.boundary)
    with pytest.raises(TypeError, match="boundary must be a derod Boundary"):
        derod.relax(su.rod, "clamp")
    with pytest.raises(ValueError, match="max_iter must be >= 0, got -3"):
        derod.relax(su.rod, su.boundary, max_iter=-3)
    for bad in (1.5, True, "5"):
        with pytest.raises(TypeError, match="max_iter must be an int"):
            derod.relax(su.rod, su.boundary, max_iter=bad)
    with pytest.raises(TypeError, match="tol must be a real number"):
        derod.relax(su.rod, su.boundary, tol="1e-8")
    with pytest.raises(ValueError, match="method must be one of"):
        derod.relax(su.rod, su.boundary, "gradient")


def test_an_array_file_is_bounded_by_the_scene_not_the_file(tmp_path, monkeypatch, capsys):
    """Item 7: a profile file was read whole before its size was compared with rod.edges (a
    1.6 GB .npy: 1.69 GB RSS). The .npy header is checked first (np.load is never called on
    a mismatch), and a .csv is read no further than edges + 1 rows (the garbage after row 21
    of a 20-edge rod is never parsed)."""
    import numpy as np

    monkeypatch.chdir(tmp_path)
    np.save(tmp_path / "big.npy", np.ones(1_000_000))
    np.save(tmp_path / "table.npy", np.ones((20, 2)))
    (tmp_path / "long.csv").write_text("\n".join(["1.0"] * 21 + ["not a number"] * 5) + "\n")

    def no_load(*a, **k):
        raise AssertionError("np.load read the data before the header was checked")

    monkeypatch.setattr(np, "load", no_load)
    for value, fragment in (("big.npy", "holds 1000000 values, expected 20"),
                            ("table.npy", "must hold a 1-D array of one value per edge, got "
                                          "shape (20, 2)"),
                            ("long.csv", "holds more than 20 values, expected 20")):
        (tmp_path / "s.toml").write_text(CANTILEVER.replace("bending = 1.0",
                                                            f'bending = "{value}"'))
        one_line_error(capsys, ["validate", "s.toml"], f"rod.bending: '{value}' {fragment}")


def test_a_full_disk_names_the_file_and_the_run_is_not_complete(tmp_path, monkeypatch,
                                                                 capsys):
    """Item 9: ENOSPC exited 2 with "[Errno 28] No space left on device", naming no file, and
    report.json said converged while the meshes were missing."""
    import errno

    import meshio

    def full(*a, **k):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.chdir(tmp_path)
    real = meshio.write
    monkeypatch.setattr(meshio, "write", full)
    line = one_line_error(capsys, ["relax", "cantilever", "--edges", "12", "--out", "o"],
                          "No space left on device", "cannot write 'o/")
    assert ".vtu'" in line
    report = json.loads((tmp_path / "o" / "report.json").read_text())
    assert report["complete"] is False and "files" not in report
    monkeypatch.setattr(meshio, "write", real)
    assert main(["relax", "cantilever", "--edges", "12", "--out", "o", "--quiet"]) == 0
    report = json.loads((tmp_path / "o" / "report.json").read_text())
    assert report["complete"] is True and "rod.vtu" in report["files"]


def test_dynamics_frames_past_the_disk_limit_are_refused_up_front(tmp_path, monkeypatch, capsys):
    """Item 8: the frames' disk use is estimated before the run (about 12 kB + 0.8 kB per edge
    and frame); past the limit (2 GB) validate and relax refuse, naming solver.frame_every and
    solver.max_iter; past the room free in the output folder relax refuses, naming it."""
    monkeypatch.chdir(tmp_path)
    args = ["--set", 'solver.method="dynamics"', "--set", "solver.frame_every=1",
            "--set", "solver.max_iter=10000", "--set", "rod.edges=2000"]
    for argv in (["validate", "cantilever", *args],
                 ["relax", "cantilever", *args, "--out", "o", "--quiet"]):
        one_line_error(capsys, argv, "solver.frame_every = 1 writes up to 10002 frames of 2000 "
                       "edges (solver.max_iter = 10000), about 16.1 GB on disk, more than the "
                       "limit of 2.0 GB", "raise solver.frame_every or lower solver.max_iter")
    # (10002 frames × (12 kB + 0.8 kB × 2000 edges) = 16.1 GB; 102 × (12 + 0.8 × 20) kB below)
    assert not Path("o").exists()
    # within the limit, but not within the room in the folder (1 MB free)
    import shutil

    monkeypatch.setattr("derod.studies.relax_job.shutil.disk_usage",
                        lambda p: shutil._ntuple_diskusage(10**12, 10**12 - 10**6, 10**6))
    small = ["--set", 'solver.method="dynamics"', "--set", "solver.frame_every=1",
             "--set", "solver.max_iter=100", "--set", "rod.edges=20"]
    assert main(["validate", "cantilever", *small]) == 0
    capsys.readouterr()
    one_line_error(capsys, ["relax", "cantilever", *small, "--out", "o", "--quiet"],
                   "about 2.86 MB on disk, more than the 1 MB free in 'o'")
    assert not list(Path("o").iterdir())  # nothing computed, nothing written


def _dynamics_cantilever(n_edges: int = 20):
    from derod.model.boundary import Boundary, End
    from derod.model.rod import Rod

    rod = Rod.straight(1.0, n_edges, 1.0, 1.0)
    return rod, Boundary(End("clamp"), End("free", force=(0.5, 0.0, 0.0)))


def test_dynamics_frames_stream_to_disk_as_they_come(tmp_path):
    """Item 8: with a sink, no frame is kept (result.frames is empty) and each frame is on disk
    before the next step is taken; the collections name every frame, in order, and the last
    frame is the state the run ends on."""
    import meshio
    import numpy as np

    from derod.output.rod_vtk import FrameWriter
    from derod.output.vtk import read_series
    from derod.solvers.relax import relax

    rod, bc = _dynamics_cantilever()
    writer = FrameWriter(tmp_path, bc)
    seen = []

    def check(it):  # called at step `it.iteration`: frames 0, 3, 6, … up to it are written
        on_disk = sorted(p.name for p in (tmp_path / "dynamics_frames").iterdir())
        seen.append(len(on_disk))
        assert len(on_disk) == it.iteration // 3 + 1, (it.iteration, on_disk)

    res = relax(rod, bc, "dynamics", max_iter=30, frame_every=3, adapt_dt=False, dt=0.05,
                frame_sink=writer, callback=check)
    assert res.iterations == 30 and res.frames == []
    assert seen[-1] == 11  # steps 0, 3, …, 30
    pvd = writer.finish()
    lines, tubes = read_series(pvd), read_series(tmp_path / "dynamics_tube.pvd")
    assert len(lines) == len(tubes) == 11
    for k, ((t, f), (_, g)) in enumerate(zip(lines, tubes, strict=True)):
        assert t == k and f.exists() and g.exists()
        assert float(meshio.read(f).field_data["frame"][0]) == k
    np.testing.assert_array_equal(meshio.read(lines[-1][1]).points, res.rod.nodes)
    # the in-memory path (no sink) keeps the same frames
    kept = relax(rod, bc, "dynamics", max_iter=30, frame_every=3, adapt_dt=False, dt=0.05)
    assert [t for t, _ in kept.frames] == writer.times


def test_dynamics_memory_does_not_grow_with_the_number_of_frames(tmp_path):
    """Item 8: streaming, the solver keeps no frame: the sink gets the solver's own rod every
    time (no copy), the result holds none. The peak memory (tracemalloc) of 20 steps with a
    frame at each step over that of 20 steps with 2 frames: keeping them (no sink) costs about
    a rod copy per frame, streaming them a fraction of that (the objects meshio leaves to the
    garbage collector, measured the same at 200 and 1000 edges)."""
    import gc
    import tracemalloc

    from derod.output.rod_vtk import FrameWriter
    from derod.solvers.relax import relax

    rod, bc = _dynamics_cantilever(200)
    opts = {"max_iter": 20, "adapt_dt": False, "dt": 0.05, "check_start": False}
    rods = []
    res = relax(rod, bc, "dynamics", frame_every=1, frame_sink=lambda t, r: rods.append(r),
                **opts)
    assert res.frames == [] and len(rods) == 21 and all(r is rods[0] for r in rods)

    def peak(every: int, stream: bool) -> int:
        sink = FrameWriter(tmp_path / f"{every}{stream}", bc) if stream else None
        if sink is not None:
            sink.out.mkdir()
        gc.collect()
        tracemalloc.start()
        try:
            res = relax(rod, bc, "dynamics", frame_every=every, frame_sink=sink, **opts)
            assert res.iterations == 20 and (sink is None or sink.count == 20 // every + 1)
            return tracemalloc.get_traced_memory()[1]
        finally:
            tracemalloc.stop()

    kept = peak(1, False) - peak(20, False)  # 21 frames against 2
    streamed = peak(1, True) - peak(20, True)
    assert kept > 19 * rod.q.nbytes, (kept, rod.q.nbytes)  # the control: a copy holds more
    assert streamed < 0.5 * kept, (streamed, kept)


def test_relax_says_how_much_the_dynamics_frames_take_and_writes_them_all(tmp_path, monkeypatch,
                                                                         capsys):
    """Item 8: the CLI says up front how many frames and how much disk a dynamics run may take
    (12 frames: 10 steps, every one, the first and the last; 12 × (12 + 0.8 × 20) kB), streams
    them, and report.json names the collection of every frame written."""
    from derod.output.vtk import read_series

    monkeypatch.chdir(tmp_path)
    rc = main(["relax", "cantilever", "--method", "dynamics", "--max-iter", "10", "--edges", "20",
               "--set", "solver.frame_every=1", "--set", "solver.dt=0.01", "--out", "d"])
    err = capsys.readouterr().err
    assert rc in (0, 1), err
    assert "derod: dynamics frames: up to 12 (solver.frame_every = 1, solver.max_iter = 10), " \
           "24 files, about 0.336 MB, written to d as they come" in err
    report = json.loads(Path("d/report.json").read_text())
    assert report["complete"] is True and "dynamics.pvd" in report["files"]
    series = read_series(Path("d/dynamics.pvd"))
    assert len(series) == report["iterations"] + 1
    assert sorted(p.name for p in Path("d/dynamics_frames").iterdir()) == \
        [f"frame_{k:05d}.vtu" for k in range(len(series))]
