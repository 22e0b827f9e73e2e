"""Parameter sweeps (derod.sweep, ``derod sweep``): parsing and validation, serial runs,
failing cases, results-file repair, CSV/plot export, and a sweep on a 2-worker LocalCluster
killed partway and resumed (in a subprocess).

No dask in this process: the distributed run is a ``python -m derod.cli.main sweep``
subprocess, so dask's shutdown log lines and warnings never meet ``filterwarnings = error``.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from derod.cli.main import main
from derod.errors import DerodError
from derod.sweep import SweepError, load_sweep, read_results, run_sweep, sweep_from_dict

TINY = """
base = "fig1a"
run = ["relax"]
[set]
"rod.edges" = 40
"""


@pytest.fixture(autouse=True)
def _in_tmp(tmp_path, monkeypatch):
    """Default results go to ./results/: run each test in its own folder."""
    monkeypatch.chdir(tmp_path)


def write(tmp_path: Path, text: str, name: str = "sweep.toml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def lines(path: Path) -> list[dict]:
    return [json.loads(x) for x in path.read_text(encoding="utf-8").splitlines()]


# --------------------------------------------------------------------------------------------
# parsing and validation


def test_grid_is_every_combination_last_key_fastest(tmp_path):
    spec = load_sweep(write(tmp_path, TINY + """
[vary]
"rod.length" = [10.0, 12.0]
"lancret.M3" = { range = [0.04, 0.06, 3] }
"""))
    got = [(c.params["rod.length"], c.params["lancret.M3"]) for c in spec.cases]
    assert got == [(10.0, 0.04), (10.0, 0.05), (10.0, 0.06), (12.0, 0.04), (12.0, 0.05),
                   (12.0, 0.06)]
    assert [c.index for c in spec.cases] == list(range(6))
    assert spec.cases[4].scene_raw["rod"]["length"] == 12.0
    assert spec.cases[4].scene_raw["lancret"]["M3"] == 0.05
    assert spec.cases[4].scene_raw["rod"]["edges"] == 40  # from [set]
    assert len({c.case_id for c in spec.cases}) == 6
    assert spec.results == (tmp_path / "results" / "sweep.jsonl").resolve()
    assert spec.param_names == ("rod.length", "lancret.M3")


def test_explicit_cases_combine_with_the_grid_and_integer_ranges(tmp_path):
    spec = load_sweep(write(tmp_path, """
base = "fig1a"
[vary]
"rod.edges" = { range = [40, 60, 3] }
[[case]]
"rod.length" = 10.0
[[case]]
"rod.length" = 11.0
"solver.max_iter" = 7
[output]
results = "out/r.jsonl"
"""))
    assert [(c.params["rod.length"], c.params["rod.edges"]) for c in spec.cases] == [
        (10.0, 40), (10.0, 50), (10.0, 60), (11.0, 40), (11.0, 50), (11.0, 60)]
    assert all(isinstance(c.params["rod.edges"], int) for c in spec.cases)
    assert spec.cases[3].scene_raw["solver"]["max_iter"] == 7
    # unset: each method's own limit (derod.solvers.defaults.MAX_ITER), not one for all
    assert "max_iter" not in spec.cases[0].scene_raw["solver"]
    assert spec.results == (tmp_path / "out" / "r.jsonl").resolve()


def test_template_substitutes_into_expressions(tmp_path):
    spec = load_sweep(write(tmp_path, """
base = "fig1b"
run = ["stability"]
[template]
eps = { range = [0.0, 0.02, 3] }
[set]
"rod.bending" = "1 + {eps}*s"
"rod.twisting" = "0.9*(1 + {eps}*s)"
[[case]]
"lancret.M3" = 0.05
[stability]
critical = { param = "rod.length", range = [5.0, 130.0, 26] }
"""))
    assert [c.params for c in spec.cases] == [{"eps": 0.0, "lancret.M3": 0.05},
                                              {"eps": 0.01, "lancret.M3": 0.05},
                                              {"eps": 0.02, "lancret.M3": 0.05}]
    rod = spec.cases[1].scene_raw["rod"]
    assert (rod["bending"], rod["twisting"]) == ("1 + 0.01*s", "0.9*(1 + 0.01*s)")
    assert spec.stability.critical_param == "rod.length"
    assert len(spec.stability.critical_values) == 26
    # a string that is exactly "{name}" keeps the value's type
    spec = sweep_from_dict({"base": "fig1a", "template": {"m": [0.04, 0.05]},
                            "set": {"lancret.M3": "{m}"}}, base_dir=tmp_path)
    assert [c.scene_raw["lancret"]["M3"] for c in spec.cases] == [0.04, 0.05]


def test_base_relative_to_the_sweep_file(tmp_path):
    (tmp_path / "scenes").mkdir()
    (tmp_path / "scenes" / "mine.toml").write_text(
        '[rod]\nlength = 5.0\nedges = 10\nbending = 1.0\ntwisting = 1.0\n', encoding="utf-8")
    spec = load_sweep(write(tmp_path, 'base = "scenes/mine.toml"\n'))
    assert spec.base == (tmp_path / "scenes" / "mine.toml").resolve()
    assert len(spec.cases) == 1 and spec.cases[0].params == {}


def test_case_id_covers_scene_run_and_version(tmp_path, monkeypatch):
    def ids(text):
        return [c.case_id for c in sweep_from_dict(
            {"base": "fig1a", "set": {"rod.edges": 40}, **text}, base_dir=tmp_path).cases]

    a = ids({})
    assert ids({}) == a  # deterministic
    assert ids({"run": ["relax", "stability"]}) != a
    assert ids({"set": {"rod.edges": 41}}) != a
    assert ids({"output": {"meshes": True}}) != a
    import derod.sweep.spec as sweep_spec

    monkeypatch.setattr(sweep_spec, "__version__", "999.0")
    assert ids({}) != a


BAD = [
    ("lenght = 1\n" + TINY, r"sweep\.toml: unknown key 'lenght'"),
    (TINY + '[vary]\n"rod.lenght" = [1.0]\n',
     r"sweep\.toml: \[vary\] 'rod.lenght': unknown scene key \(did you mean 'rod.length'\?\)"),
    (TINY + '[vary]\n"rod.length" = { range = [10.0, 5.0, 3] }\n',
     r"sweep\.toml: \[vary\] 'rod.length'.range: need lo < hi"),
    (TINY + '[vary]\n"rod.length" = { range = [1.0, 5.0, 1] }\n',
     r"\[vary\] 'rod.length'.range: the count n must be >= 2"),
    (TINY + '[vary]\n"rod.length" = { range = [1.0, 5.0] }\n',
     r"\[vary\] 'rod.length'.range: expected \[lo, hi, n\]"),
    (TINY + '[vary]\n"rod.length" = []\n', r"\[vary\] 'rod.length': expected a non-empty list"),
    (TINY + '[vary]\n"rod.length" = [10.0, -1.0]\n',
     r"sweep\.toml: case 1 \(rod.length=-1\): fig1a\.toml: rod\.length: must be > 0"),
    (TINY.replace('["relax"]', '["relax", "stabilty"]'),
     r"run: unknown 'stabilty' \(did you mean 'stability'\?\)"),
    (TINY + "[stability]\nmodes = 3\n",
     r"\[stability\] is given but run does not include 'stability'"),
    (TINY.replace('["relax"]', '["stability"]')
     + '[stability]\ncritical = { param = "rod.edges", range = [5.0, 130.0, 26] }\n',
     r"stability\.critical\.param: expected one of rod\.length"),
    (TINY.replace('["relax"]', '["stability"]') + '[stability]\ncritical = { param = '
     '"rod.length", range = [5.0, 130.0, 26], xtol = 1e-6 }\n',
     r"stability\.critical\.xtol: not an option any more"),
    (TINY + '[template]\neps = [0.0, 0.01]\n', r"\[template\] 'eps': not used"),
    (TINY + '[template]\neps = [0.0]\n[vary]\n"rod.bending" = ["1 + {epz}*s"]\n',
     r"\[vary\] 'rod.bending': unknown template variable '\{epz\}' \(did you mean '\{eps\}'"),
    ('base = "fig9"\n', r"base: .*'fig9' is not a packaged scene \(did you mean"),
    (TINY + '[output]\nresult = "x.jsonl"\n', r"unknown key 'output.result'"),
    (TINY + '[[case]]\n"rod.length" = 10.0\n[[case]]\n"rod.length" = 10\n',
     r"case 1 \(rod.length=10\) resolves to the same scene as case 0"),
]


@pytest.mark.parametrize("text, pattern", BAD)
def test_bad_sweep_files_name_file_and_key(tmp_path, text, pattern):
    path = write(tmp_path, text)
    with pytest.raises(SweepError, match=pattern):
        load_sweep(path)


def test_bad_sweep_file_on_the_command_line_is_one_line_exit_2(tmp_path, capsys):
    path = write(tmp_path, TINY + '[vary]\n"rod.lenght" = [1.0]\n')
    assert main(["sweep", str(path), "--workers", "0"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert "sweep.toml" in err and "rod.lenght" in err
    assert not (tmp_path / "results" / "sweep.jsonl").exists()  # nothing ran, nothing written


# --------------------------------------------------------------------------------------------
# serial runs


def test_serial_sweep_writes_one_record_per_case_and_skips_them_on_rerun(tmp_path, capsys):
    path = write(tmp_path, TINY + '[vary]\n"rod.length" = [10.0, 12.0]\n')
    assert main(["sweep", str(path), "--workers", "0", "--quiet",
                 "--csv", str(tmp_path / "r.csv")]) == 0
    recs = lines(tmp_path / "results" / "sweep.jsonl")
    assert [r["params"] for r in recs] == [{"rod.length": 10.0}, {"rod.length": 12.0}]
    assert [r["status"] for r in recs] == ["converged", "converged"]
    spec = load_sweep(path)
    for r, c in zip(recs, spec.cases, strict=True):
        assert r["case_id"] == c.case_id
        assert r["converged"] is True and r["iterations"] >= 1
        assert r["errors"]["curvature"] < 1e-2
        assert set(r) >= {"residual", "energy", "wall_s", "message", "computed_at", "run_id"}
        assert r["scene"]["rod"]["length"] == r["params"]["rod.length"]
        assert r["warnings"] == []
    header = (tmp_path / "r.csv").read_text(encoding="utf-8").splitlines()[0].split(",")
    assert {"case_id", "status", "rod.length", "errors.curvature", "energy.total"} <= set(header)
    # re-run: nothing recomputed, the file is unchanged
    before = (tmp_path / "results" / "sweep.jsonl").read_bytes()
    summary = run_sweep(load_sweep(path), workers=0, progress=False)
    assert (summary.total, summary.skipped) == (2, 2)
    assert (tmp_path / "results" / "sweep.jsonl").read_bytes() == before
    # plot and csv subcommands
    png = tmp_path / "p.png"
    assert main(["sweep", "plot", str(tmp_path / "results" / "sweep.jsonl"), "--x", "rod.length",
                 "--y", "errors.curvature", "--out", str(png), "--quiet"]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert main(["sweep", "csv", str(tmp_path / "results" / "sweep.jsonl"), "--out",
                 str(tmp_path / "c.csv"), "--quiet"]) == 0
    assert len((tmp_path / "c.csv").read_text(encoding="utf-8").splitlines()) == 3
    assert main(["sweep", "plot", str(tmp_path / "results" / "sweep.jsonl"), "--x", "rod.length",
                 "--y", "errors.curvatur", "--out", str(png)]) == 2
    assert "did you mean 'errors.curvature'" in capsys.readouterr().err


def test_failing_and_raising_cases_are_recorded_and_the_sweep_goes_on(tmp_path, monkeypatch):
    import derod.scene.setup

    real_setup = derod.scene.setup.setup

    def setup(scene):
        if scene.rod.length == 11.0:
            raise RuntimeError("boom")
        return real_setup(scene)

    monkeypatch.setattr(derod.scene.setup, "setup", setup)
    path = write(tmp_path, TINY + """
[[case]]
"rod.length" = 10.0
"solver.max_iter" = 1
[[case]]
"rod.length" = 11.0
[[case]]
"rod.length" = 12.0
""")
    assert main(["sweep", str(path), "--workers", "0", "--quiet"]) == 1
    recs = {r["params"]["rod.length"]: r for r in lines(tmp_path / "results" / "sweep.jsonl")}
    assert recs[10.0]["status"] == "failed" and recs[10.0]["converged"] is False
    assert recs[10.0]["iterations"] == 1 and recs[10.0]["message"]
    assert recs[11.0]["status"] == "error" and recs[11.0]["message"] == "RuntimeError: boom"
    assert recs[12.0]["status"] == "converged"
    # --retry-errors runs the error again (and only it)
    monkeypatch.setattr(derod.scene.setup, "setup", real_setup)
    summary = run_sweep(load_sweep(path), workers=0, progress=False, retry_errors=True)
    assert summary.skipped == 2
    assert [r["status"] for r in summary.records] == ["failed", "converged", "converged"]
    assert len(lines(tmp_path / "results" / "sweep.jsonl")) == 4


def test_truncated_last_line_is_dropped_and_the_file_rewritten(tmp_path):
    path = write(tmp_path, TINY + '[vary]\n"rod.length" = [10.0, 12.0]\n')
    spec = load_sweep(path)
    first = run_sweep(spec, workers=0, progress=False).records
    results = tmp_path / "results" / "sweep.jsonl"
    good = json.dumps(first[0]) + "\n"
    results.write_text(good + json.dumps(first[1])[:57], encoding="utf-8")  # killed writer
    assert read_results(results) == ([first[0]], True)
    summary = run_sweep(spec, workers=0, progress=False)
    assert summary.repaired and summary.skipped == 1
    text = results.read_text(encoding="utf-8")
    assert text.startswith(good) and text.endswith("\n")
    assert [r["params"] for r in lines(results)] == [{"rod.length": 10.0}, {"rod.length": 12.0}]
    # a complete last record without its newline is kept (and given one)
    results.write_text(good + json.dumps(first[1]), encoding="utf-8")
    assert read_results(results) == (first, True)
    assert run_sweep(spec, workers=0, progress=False).skipped == 2
    assert results.read_text(encoding="utf-8") == good + json.dumps(first[1]) + "\n"
    # a broken line in the middle is not guessed at
    results.write_text(good + "{oops\n" + good, encoding="utf-8")
    with pytest.raises(DerodError, match="line 2 is not a JSON record"):
        read_results(results)


def test_stability_with_critical_length(tmp_path):
    # fig1a (uniform rod, the circular helix) loses stability near L = 28.1 at h = 0.13
    path = write(tmp_path, """
base = "fig1a"
run = ["stability"]
[set]
"rod.edges" = 60
"rod.length" = 30.0
[stability]
modes = 2
critical = { param = "rod.length", values = [25.0, 31.0] }
""")
    rec = run_sweep(load_sweep(path), workers=0, progress=False).records[0]
    st = rec["stability"]
    assert rec["status"] == "converged", rec["message"]
    assert len(st["eigenvalues"]) == 2 and st["edges"] == 60
    assert st["morse_index"] == 1 and st["stable"] is False
    assert st["sweep"]["edges"] == [50, 62]  # the edge length of the case is kept
    assert st["sweep"]["morse_index"] == [0, 1]
    assert st["critical_morse"] == [0, 1] and st["critical_direction"] == "loss"
    assert 26.0 < st["critical"] < 30.0
    assert st["critical_bracket"][0] <= st["critical"] <= st["critical_bracket"][1]
    assert rec["message"].startswith("first critical rod.length = ")


def test_critical_length_extrapolated_in_the_sweep_record(tmp_path):
    """extrapolate = true: the first crossing located again at h/2 and h/4, the observed
    order (second order, docs/physics.md §4) and the Richardson value in the record."""
    path = write(tmp_path, """
base = "fig1a"
run = ["stability"]
[set]
"rod.edges" = 60
"rod.length" = 30.0
[stability]
modes = 2
critical = { param = "rod.length", values = [25.0, 31.0], extrapolate = true }
""")
    rec = run_sweep(load_sweep(path), workers=0, progress=False).records[0]
    st = rec["stability"]
    ex = st["critical_extrapolated"]
    assert ex["values"][0] == st["critical"] and None not in ex["values"], ex
    # h exactly halved: N − 1 doubles with two centred clamps (docs/physics.md §6)
    n0 = ex["edges"][0] - 1
    assert ex["edges"][1] - 1 == 2 * n0 and ex["edges"][2] - 1 == 4 * n0
    assert 1.5 < ex["order"] < 2.5, ex
    # the estimate is the last difference divided by 2^p − 1: below that difference
    assert ex["error"] == pytest.approx(abs(ex["value"] - ex["values"][2]))
    assert ex["error"] < abs(ex["values"][2] - ex["values"][1])
    assert st["sweep"]["nullity"] == [0, 0]


def test_meshes_are_written_per_case(tmp_path):
    path = write(tmp_path, TINY + '[vary]\n"rod.length" = [10.0]\n[output]\nmeshes = true\n')
    rec = run_sweep(load_sweep(path), workers=0, progress=False).records[0]
    d = Path(rec["files"])
    # named by the case's parameters (not a hash), next to the default results file
    assert d == tmp_path / "results" / "sweep_meshes" / "rod.length=10.0"
    assert {p.name for p in d.iterdir()} == {"state.npz", "rod.vtu", "rod.vtp", "tube.vtu",
                                             "closed_form.vtu"}


# --------------------------------------------------------------------------------------------
# killed and resumed on a 2-worker LocalCluster


def test_sweep_killed_partway_resumes_without_recomputing(tmp_path):
    path = write(tmp_path, """
base = "fig1b"
run = ["relax"]
[set]
"rod.edges" = 100
[vary]
"rod.length" = { range = [20.0, 90.0, 8] }
[output]
results = "kill.jsonl"
""")
    results = tmp_path / "kill.jsonl"
    cmd = [sys.executable, "-m", "derod.cli.main", "sweep", str(path), "--workers", "2",
           "--quiet"]
    env = dict(os.environ)
    proc = subprocess.Popen(cmd, cwd=tmp_path, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 240
        while time.monotonic() < deadline and proc.poll() is None:
            if results.exists() and results.read_bytes().count(b"\n") >= 1:
                break
            time.sleep(0.02)
        assert proc.poll() is None, f"the sweep ended before it was killed: {proc.stderr.read()}"
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 143, err  # 128 + SIGTERM
    first = results.read_text(encoding="utf-8")
    first_recs = lines(results)
    assert 1 <= len(first_recs) < 8, "the sweep was not interrupted partway"
    run1 = {r["run_id"] for r in first_recs}
    assert len(run1) == 1

    done = subprocess.run(cmd, cwd=tmp_path, env=env, capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 0, done.stderr
    final = results.read_text(encoding="utf-8")
    assert final.startswith(first)  # the first run's records are untouched
    recs = lines(results)
    spec = load_sweep(path)
    assert sorted(r["case_id"] for r in recs) == sorted(c.case_id for c in spec.cases)
    added = recs[len(first_recs):]
    assert len(added) == 8 - len(first_recs)
    assert {r["run_id"] for r in added}.isdisjoint(run1) and len({r["run_id"] for r in added}) == 1
    assert {r["case_id"] for r in added}.isdisjoint(r["case_id"] for r in first_recs)
    assert all(r["status"] == "converged" for r in recs)
    assert len({r["worker"] for r in added}) <= 2


# ------------------------------------------------------------------------------------------
# validating a large sweep (issue 26 item 10): one full validation per scene shape and per
# extreme of each number, not one per case


def test_a_large_sweep_validates_a_few_representatives_and_resolves_every_case(tmp_path,
                                                                            monkeypatch):
    """2000 cases that differ in two numbers: at most 1 + 2·2 full validations (each cost
    2.3 ms of CPU: 10⁴ cases took 23 s), and every case's resolved scene and case id are those
    of its own full validation."""
    import random

    import derod.sweep.parse as parse
    from derod.scene import scene_from_dict
    from derod.sweep.spec import case_id

    calls = []
    real = parse.scene_from_dict

    def counting(*a, **k):
        calls.append(k.get("overrides"))
        return real(*a, **k)

    monkeypatch.setattr(parse, "scene_from_dict", counting)
    data = {"base": "fig1b", "set": {"rod.edges": 50},
            "vary": {"rod.length": {"range": [10.0, 20.0, 200]},
                     "lancret.M3": {"range": [0.04, 0.06, 10]}}}
    spec = sweep_from_dict(data, results=tmp_path / "r.jsonl")
    assert len(spec.cases) == 2000 and len(calls) <= 5, len(calls)
    monkeypatch.undo()
    for case in random.Random(3).sample(spec.cases, 12):
        sc = scene_from_dict(load_scene_raw("fig1b"), overrides=case.overrides)
        assert case.scene_raw == sc.raw
        assert case.case_id == case_id(sc.raw, spec.run, spec.stability, spec.meshes)


def load_scene_raw(name: str) -> dict:
    from derod.scene import load_scene

    return load_scene(name).raw


@pytest.mark.parametrize("lengths, bad", [([-1.0, 10.0, 20.0], "-1"),
                                          ([10.0, 20.0, 1e300], "1e+300")])
def test_an_out_of_range_number_at_either_end_is_refused_up_front(lengths, bad, tmp_path):
    with pytest.raises(SweepError, match="rod.length") as info:
        sweep_from_dict({"base": "fig1b", "set": {"rod.edges": 50},
                         "vary": {"rod.length": lengths, "lancret.M3": [0.04, 0.05]}},
                        results=tmp_path / "r.jsonl")
    assert bad in str(info.value)


def test_each_distinct_expression_is_validated(tmp_path):
    """An expression is part of a case's shape: a bending stiffness negative for one template
    value only is refused up front, whatever the numbers beside it."""
    with pytest.raises(SweepError, match=r"eps=-0\.9.*rod\.bending must be positive"):
        sweep_from_dict({"base": "fig1b", "template": {"eps": [0.0, -0.9, 0.01]},
                         "set": {"rod.edges": 50, "rod.bending": "1 + {eps}*s",
                                 "rod.twisting": "0.9"},
                         "vary": {"lancret.M3": [0.04, 0.05, 0.06]}},
                        results=tmp_path / "r.jsonl")
