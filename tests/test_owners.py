"""One owner for each concept: the outcome words, the solver options, the module sizes."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1] / "derod"
OUTCOME_WORDS = {"converged", "failed", "interrupted", "done", "stopped", "error"}


def _modules():
    for p in sorted(ROOT.rglob("*.py")):
        rel = p.relative_to(ROOT)
        if rel.parts[0] not in ("kernels", "scenes"):  # the tree's symlinks, not derod's own
            yield rel.as_posix(), p


def _outcome_literals(path: Path) -> list[tuple[int, str]]:
    """String constants equal to an outcome word that are not a dict key, a subscript, a
    ``.get``/``.pop`` key, a docstring or a record's field names (``*_FIELDS``)."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    skip: set[int] = set()
    for n in ast.walk(tree):
        if isinstance(n, ast.Dict):
            skip.update(id(k) for k in n.keys if k is not None)
        elif isinstance(n, ast.Subscript):
            skip.add(id(n.slice))
        elif isinstance(n, ast.Expr) and isinstance(n.value, ast.Constant):
            skip.add(id(n.value))
        elif isinstance(n, ast.Assign) and any(getattr(t, "id", "").endswith("FIELDS")
                                               for t in n.targets):
            skip.update(id(c) for c in ast.walk(n.value))
        elif isinstance(n, ast.Call) and getattr(n.func, "attr", None) in ("get", "pop",
                                                                            "setdefault"):
            if n.args:
                skip.add(id(n.args[0]))
    return [(n.lineno, n.value) for n in ast.walk(tree)
            if isinstance(n, ast.Constant) and isinstance(n.value, str)
            and n.value in OUTCOME_WORDS and id(n) not in skip]


def test_outcome_words_have_one_owner():
    """Every outcome word (of a solve, a continuation, a sweep record) is spelled once, in
    derod/solvers/result.py; the others import it."""
    bad = [f"{rel}:{line} {word!r}" for rel, p in _modules() if rel != "solvers/result.py"
           for line, word in _outcome_literals(p)]
    assert not bad, bad


def test_study_outcomes_are_documented_words():
    from derod.solvers import result

    assert set(result.OUTCOMES) == {result.CONVERGED, result.FAILED, result.INTERRUPTED}
    assert set(result.STUDY_OUTCOMES) == {result.DONE, result.STOPPED, result.FAILED,
                                          result.ERROR}


# --------------------------------------------------------------------------------------------
# solver defaults and options


_BYPASS = re.compile(r"\b\w+\.solver\.(tol|rtol|max_iter|stall_iter|dt|damping|frame_every)\b")


def test_every_solve_of_a_scene_takes_its_options_from_solver_spec_options():
    """No module reads a solver option of a scene field by field (``scene.solver.tol``):
    every call site goes through :meth:`SolverSpec.options`, so none drops one (``--rtol``
    was dropped by two paths of ``derod stability``)."""
    bad = [f"{rel}:{i} {m.group(0)}" for rel, p in _modules() if rel != "scene/spec.py"
           for i, line in enumerate(p.read_text(encoding="utf-8").splitlines(), 1)
           for m in _BYPASS.finditer(line)]
    assert not bad, bad


def test_the_solver_defaults_are_the_api_defaults():
    """derod.solvers.defaults is the one source: the methods' keyword defaults and the scene
    schema's defaults are its values."""
    import inspect

    from derod.scene.schema import default
    from derod.solvers import defaults, dynamics, minimize, newton
    from derod.solvers.problem import DEFAULT_RTOL

    for method, fn in (("newton", newton), ("minimize", minimize), ("dynamics", dynamics)):
        sig = inspect.signature(fn).parameters
        assert sig["max_iter"].default == defaults.MAX_ITER[method], method
        assert sig["rtol"].default == defaults.RTOL, method
    assert inspect.signature(newton).parameters["stall_iter"].default == defaults.STALL_ITER
    assert DEFAULT_RTOL == defaults.RTOL
    sig = inspect.signature(dynamics).parameters
    for key in ("dt", "damping", "density", "frame_every"):
        assert sig[key].default == getattr(defaults, key.upper()) == default(f"solver.{key}")
    assert default("solver.rtol") == defaults.RTOL
    assert default("solver.stall_iter") == defaults.STALL_ITER
    assert default("solver.max_iter") is None  # unset: the method's own


_ROD = {"rod": {"length": 1.0, "edges": 8, "bending": 1.0, "twisting": 0.9},
        "boundary": {"start": "clamp", "end": "clamp", "end_rotation": 1.0}}


@pytest.mark.parametrize(("method", "expected"), [("newton", 100), ("minimize", 200),
                                                  ("dynamics", 10_000)])
def test_a_scene_without_max_iter_gets_the_default_of_its_method(method, expected):
    from derod.scene import scene_from_dict

    sc = scene_from_dict({**_ROD, "solver": {"method": method}})
    assert sc.solver.options()["max_iter"] == expected
    # a stability study runs newton on any scene: newton's limit, not the scene method's
    assert sc.solver.options("newton")["max_iter"] == 100
    assert "max_iter" not in sc.raw["solver"]  # and a rebuilt scene keeps it unset
    assert scene_from_dict(sc.raw).solver.options()["max_iter"] == expected
    given = scene_from_dict({**_ROD, "solver": {"method": method, "max_iter": 7}})
    assert given.solver.options()["max_iter"] == 7
    assert given.solver.options("newton")["max_iter"] == 7


def test_relax_scene_passes_the_dynamics_default_to_dynamics(monkeypatch):
    import derod.studies.relax_run as rr
    from derod.scene import scene_from_dict

    seen = {}

    def spy(rod, boundary, method, **opts):
        seen.update(opts, method=method)
        raise RuntimeError("stop here")

    monkeypatch.setattr(rr, "relax", spy)
    sc = scene_from_dict({**_ROD, "solver": {"method": "dynamics"}})
    with pytest.raises(RuntimeError, match="stop here"):
        rr.relax_scene(sc)
    assert seen["method"] == "dynamics" and seen["max_iter"] == 10_000
    assert seen["dt"] == 1.0 and "stall_iter" not in seen


def _newton_spy(monkeypatch, module):
    """Record the options of every Newton solve that ``module`` makes through relax."""
    from derod.solvers.relax import relax as real

    calls: list[dict] = []

    def spy(rod, boundary, method="newton", **opts):
        calls.append({"method": method, **opts})
        return real(rod, boundary, method, **opts)

    monkeypatch.setattr(module, "relax", spy)
    return calls


@pytest.fixture
def rod_toml(tmp_path):
    path = tmp_path / "twisted.toml"
    path.write_text('title = "twisted"\n[rod]\nlength = 1.0\nedges = 8\nbending = 1.0\n'
                    'twisting = 0.9\n[boundary]\nstart = "clamp"\nend = "clamp"\n'
                    'end_rotation = 1.0\n', encoding="utf-8")
    return path


def test_rtol_and_max_iter_reach_the_single_stability_path(monkeypatch, tmp_path, rod_toml):
    import derod.studies.stability as study
    from derod.cli.main import main

    calls = _newton_spy(monkeypatch, study)
    assert main(["stability", str(rod_toml), "--rtol", "1e-7", "--set", "solver.max_iter=33",
                 "--modes", "2", "--quiet", "--out", str(tmp_path / "a")]) == 0
    assert calls and all(c["rtol"] == 1e-7 and c["max_iter"] == 33 and c["stall_iter"] == 8
                         for c in calls), calls


def test_rtol_reaches_the_sweep_stability_path_without_a_hard_coded_max_iter(
        monkeypatch, tmp_path, rod_toml):
    import derod.analysis.critical as critical
    from derod.cli.main import main

    calls = _newton_spy(monkeypatch, critical)
    assert main(["stability", str(rod_toml), "--rtol", "1e-7", "--sweep", "rod.length=1:1.2:2",
                 "--modes", "2", "--quiet", "--out", str(tmp_path / "b")]) == 0
    assert len(calls) == 2, calls
    # newton's own limit (the sweep used to hard-code 50), the scene's rtol
    assert all(c["rtol"] == 1e-7 and c["max_iter"] == 100 for c in calls), calls


# --------------------------------------------------------------------------------------------
# one stability study


def test_the_same_study_through_the_cli_and_a_sweep_gives_the_same_values_and_keys(tmp_path):
    """derod stability --sweep and a sweep's stability.critical call one study
    (derod.studies.stability): the same samples, critical points and keys."""
    import json

    from derod.cli.main import main
    from derod.sweep import load_sweep, run_sweep

    out = tmp_path / "cli"
    assert main(["stability", "fig1a", "--edges", "60", "--set", "rod.length=30",
                 "--modes", "2", "--sweep", "rod.length=25:31:2", "--quiet",
                 "--out", str(out)]) == 0
    cli = json.loads((out / "stability.json").read_text(encoding="utf-8"))
    path = tmp_path / "s.toml"
    path.write_text('base = "fig1a"\nrun = ["stability"]\n[set]\n"rod.edges" = 60\n'
                    '"rod.length" = 30.0\n[stability]\nmodes = 2\ncritical = { param = '
                    '"rod.length", values = [25.0, 31.0], all = true }\n', encoding="utf-8")
    rec = run_sweep(load_sweep(path), workers=0, progress=False).records[0]
    st = rec["stability"]
    assert rec["status"] == "converged", rec["message"]
    # the same keys and words; numbers to round-off (the kernels' fastmath and parallel
    # assembly make repeated solves agree to about 1e-12, not to the bit)
    assert_same(st["sweep"], cli["sweep"])
    assert_same(st["crossings"], cli["critical"]) and len(cli["critical"]) == 1
    (c,) = cli["critical"]
    assert c["resolved"] and 26.0 < c["value"] < 30.0
    assert st["critical"] == pytest.approx(c["value"], rel=1e-9, abs=1e-12)
    assert st["critical_kind"] == c["kind"]
    assert st["critical_method"] == cli["method"] == "helix"


def assert_same(a, b, where: str = "") -> bool:
    """``a`` and ``b`` (JSON values) alike: the same keys, lengths, strings and flags, and
    numbers within 1e-9 relative (1e-12 absolute). A crossing's ``cubic`` coefficient is
    compared within its own ``cubic_noise`` (the zero test it carries): fig1a's is zero by the
    helix's symmetry, round-off of either sign (2.5e-12 in one run, −3.0e-12 in the other);
    the noise estimate itself to a factor 2 (7.04e-11 and 6.85e-11)."""
    if isinstance(a, dict):
        assert isinstance(b, dict) and a.keys() == b.keys(), where
        for k in a:
            if k == "cubic" and a.get("cubic_noise") is not None and a[k] is not None:
                noise = max(a["cubic_noise"], b["cubic_noise"])
                assert abs(a[k] - b[k]) <= noise + 1e-9 * abs(a[k]), (where, a[k], b[k], noise)
                continue
            if k == "eigenvalue_slope" and a[k] is not None:
                # a central difference of eigenvalues (helix_critical): across builds of the
                # kernels it moved by 4.4e-4 relative (−6.7310e-5 against −6.7280e-5), its own
                # noise, not a path difference (a known problem: the note, issue 24's slope)
                assert b[k] == pytest.approx(a[k], rel=2e-3), (where, a[k], b[k])
                continue
            if k == "cubic_noise" and a[k] is not None:  # an estimate of round-off itself
                assert b[k] is not None and 0.5 <= a[k] / b[k] <= 2.0, (where, a[k], b[k])
                continue
            assert_same(a[k], b[k], f"{where}.{k}")
    elif isinstance(a, list):
        assert isinstance(b, list) and len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            assert_same(x, y, f"{where}[{i}]")
    elif isinstance(a, float) and not isinstance(a, bool):
        assert b == pytest.approx(a, rel=1e-9, abs=1e-12, nan_ok=True), where
    else:
        assert a == b, where
    return True


# --------------------------------------------------------------------------------------------
# the post-solve equilibrium


def test_a_relax_run_evaluates_reactions_and_resultants_once(monkeypatch, tmp_path):
    """After a solve, the report, the comparison and every VTK file read one Equilibrium:
    one end_reactions and one internal_resultants for all of them (write_vtk used to
    evaluate the resultants twice, the report and the comparison the reactions twice)."""
    import derod.analysis.compare as compare
    import derod.analysis.equilibrium as equilibrium
    import derod.output.rod_vtk as rod_vtk
    from derod.output.report import write_run
    from derod.scene import load_scene
    from derod.studies.relax_run import relax_scene

    counts = {"end_reactions": 0, "internal_resultants": 0}
    for module, name in ((equilibrium, "end_reactions"), (equilibrium, "internal_resultants"),
                         (compare, "end_reactions"), (rod_vtk, "internal_resultants")):
        real = getattr(module, name)

        def spy(*a, _real=real, _name=name, **kw):
            counts[_name] += 1
            return _real(*a, **kw)

        monkeypatch.setattr(module, name, spy)
    sc = load_scene("fig1b", {"rod.edges": 30, "start.perturbation": 0.0})
    run = relax_scene(sc)
    write_run(tmp_path, run.result, run.setup.boundary, run.setup.helix, run.comparison,
              sc.raw, ["derod"], 0, equilibrium=run.equilibrium)
    assert (tmp_path / "tube.vtu").is_file() and (tmp_path / "rod.vtp").is_file()
    assert counts == {"end_reactions": 1, "internal_resultants": 1}
    assert run.equilibrium.morse.morse_index == run.morse_index


# --------------------------------------------------------------------------------------------
# module sizes


MAX_MODULE_LINES = 600
#: modules over the limit that another branch owns (split there)
OVER_LIMIT_ELSEWHERE = {"model/lancret.py"}


def test_no_module_is_over_600_lines():
    """Modules hold one thing each: none over MAX_MODULE_LINES lines."""
    big = {rel: n for rel, p in _modules()
           if (n := len(p.read_text(encoding="utf-8").splitlines())) > MAX_MODULE_LINES}
    assert set(big) <= OVER_LIMIT_ELSEWHERE, big
