"""Scene loading and validation: packaged scenes, defaults, overrides, file inputs, the bad-input
corpus (tests/data/bad/*.toml, each with a first line ``# expect: <message fragment>``) and the
``derod scenes`` / ``derod validate`` commands."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from derod.cli.main import main
from derod.errors import DerodError, SceneError
from derod.model.rod import DEFAULT_RADIUS
from derod.scene import (
    BoundarySpec,
    LancretSpec,
    Scene,
    list_scenes,
    load_scene,
    parse_override,
    resolve_scene_path,
    scene_from_dict,
)

BAD_DIR = Path(__file__).parent / "data" / "bad"
BAD_FILES = sorted(BAD_DIR.glob("*.toml"))
PAPER_SCENES = {"fig1a", "fig1b", "fig1c", "intrinsic", "twisted_straight", "cantilever"}


def minimal(**rod) -> dict:
    base = {"length": 2.0, "edges": 8, "bending": 1.0, "twisting": 0.5}
    base.update(rod)
    return {"rod": base}


def _toml_compatible(value) -> bool:
    if isinstance(value, dict):
        return all(isinstance(k, str) and _toml_compatible(v) for k, v in value.items())
    if isinstance(value, list):
        return all(_toml_compatible(v) for v in value)
    if isinstance(value, float):
        return math.isfinite(value)
    return type(value) in (str, int, bool)


# --------------------------------------------------------------------------------------------
# packaged scenes


def test_the_paper_scenes_are_packaged():
    names = {name for name, _ in list_scenes()}
    assert PAPER_SCENES <= names
    assert all(title for _, title in list_scenes())


@pytest.mark.parametrize("name", [name for name, _ in list_scenes()])
def test_every_packaged_scene_loads_and_round_trips(name):
    scene = load_scene(name)
    assert isinstance(scene, Scene) and scene.name == name
    rod = scene.rod
    for arr in (rod.bending, rod.twisting, rod.stretching):
        assert arr.shape == (rod.edges,) and arr.dtype == np.float64
        assert np.all(np.isfinite(arr)) and np.all(arr > 0)
        assert not arr.flags.writeable
    assert scene.output.dir == Path("results") / name
    assert _toml_compatible(scene.raw)
    again = scene_from_dict(scene.raw, source=scene.source)
    assert again.raw == scene.raw
    np.testing.assert_array_equal(again.rod.bending, rod.bending)


def test_fig1_scenes_match_the_paper():
    a = load_scene("fig1a")
    assert (a.rod.length, a.rod.edges) == (130.0, 1000)
    assert np.all(a.rod.bending == 1.0) and np.all(a.rod.twisting == 0.9)
    assert a.lancret == LancretSpec(M3=0.05, kappa0=0.24, K0=0.0)
    assert (a.start.perturbation, a.start.seed) == (0.05, 1)
    assert (a.boundary.start, a.boundary.end) == ("clamp", "clamp")
    assert a.rod.shape is None

    b = load_scene("fig1b")
    s = b.rod.midpoints()
    np.testing.assert_allclose(b.rod.bending, 1 + 0.007 * s, rtol=1e-15)
    np.testing.assert_allclose(b.rod.twisting / b.rod.bending, 0.9, rtol=1e-14)
    assert b.rod.bending_fn(np.array([0.0]))[0] == 1.0
    assert b.lancret.kappa0 == 0.24

    c = load_scene("fig1c")
    s = c.rod.midpoints()
    np.testing.assert_allclose(c.rod.bending, 1 + 0.1 * np.sin(0.04 * s + 2), rtol=1e-15)
    np.testing.assert_allclose(c.rod.twisting / c.rod.bending, 0.9, rtol=1e-14)
    assert c.lancret.kappa0 == 0.22


def test_special_scenes():
    intr = load_scene("intrinsic")
    B0 = float(intr.rod.bending_fn(np.array([0.0]))[0])
    assert intr.lancret.K0 == pytest.approx(0.5 * intr.lancret.kappa0 * B0)
    assert np.ptp(intr.rod.twisting / intr.rod.bending) == 0

    tw = load_scene("twisted_straight")
    assert tw.lancret.kappa0 == 0.0
    assert tw.lancret.M3 * tw.rod.length / tw.rod.bending.max() < 0.5 * 8.9868
    assert np.ptp(tw.rod.twisting) > 0.1  # C(s) not constant

    cant = load_scene("cantilever")
    assert cant.lancret is None and cant.rod.shape is None and cant.rod.rest == "straight"
    assert (cant.boundary.start, cant.boundary.end) == ("clamp", "free")
    assert cant.boundary.end_force == (0.5, 0.0, 0.0)
    assert (cant.rod.length, cant.rod.edges) == (1.0, 50)

    sw = load_scene("self_weight")
    assert sw.lancret is None and sw.load.per_length == (-3.0, 0.0, 0.0)
    assert sw.raw["load"] == {"per_length": [-3.0, 0.0, 0.0]}
    assert (sw.boundary.start, sw.boundary.end) == ("clamp", "free")


def test_resolve_scene_path(tmp_path, monkeypatch):
    assert resolve_scene_path("fig1b").name == "fig1b.toml"
    with pytest.raises(DerodError, match=r"unknown scene 'fig1z'.*fig1a.*fig1b"):
        resolve_scene_path("fig1z")
    with pytest.raises(DerodError, match="did you mean the packaged scene 'fig1b'"):
        resolve_scene_path(tmp_path / "fig1b.toml")
    (tmp_path / "mine.toml").write_text(
        "[rod]\nlength = 1.0\nedges = 4\nbending = 1\ntwisting = 1\n"
    )
    monkeypatch.chdir(tmp_path)
    assert resolve_scene_path("mine.toml") == Path("mine.toml")
    assert load_scene("mine.toml").rod.edges == 4


# --------------------------------------------------------------------------------------------
# defaults and overrides


def test_defaults_are_filled():
    scene = scene_from_dict(minimal(), source="/somewhere/probe.toml")
    assert scene.title == "probe"
    assert scene.lancret is None
    assert scene.boundary == BoundarySpec(
        "free", "free", 0.0, 0.0, (0.0,) * 3, (0.0,) * 3, (0.0,) * 3, (0.0,) * 3
    )
    assert (scene.start.perturbation, scene.start.seed, scene.start.state) == (0.0, 0, None)
    sv = scene.solver
    assert (sv.method, sv.tol, sv.rtol, sv.stall_iter, sv.max_iter) == (
        "newton", None, 1e-9, 8, None)  # tol unset: the relative default
    assert sv.options()["max_iter"] == 100  # max_iter unset: the method's own
    assert (sv.dt, sv.damping, sv.density, sv.frame_every) == (1.0, 1.0, 1.0, 0)
    assert scene.output.dir == Path("results/probe")
    assert scene.rod.radius == DEFAULT_RADIUS and scene.rod.rest == "straight"
    np.testing.assert_allclose(scene.rod.stretching, 4.0 / DEFAULT_RADIUS**2)  # 4 B / r^2
    raw = scene.raw
    assert raw["solver"]["method"] == "newton" and raw["boundary"]["end"] == "free"
    assert raw["rod"]["shape"] == "straight" and "stretching" not in raw["rod"]


def test_lancret_defaults_to_clamps_and_keeps_shape_out_of_raw():
    data = minimal()
    data["lancret"] = {"M3": 0.05, "kappa0": 0.24}
    scene = scene_from_dict(data)
    assert (scene.boundary.start, scene.boundary.end) == ("clamp", "clamp")
    assert scene.lancret.K0 == 0.0
    assert "shape" not in scene.raw["rod"] and "rest" not in scene.raw["rod"]
    assert scene.output.dir == Path("results/scene")


def test_overrides():
    scene = load_scene(
        "fig1b", {"rod.edges": 2000, "solver.method": "dynamics", "start.perturbation": 0.1}
    )
    assert scene.rod.edges == 2000 and scene.rod.bending.shape == (2000,)
    assert scene.solver.method == "dynamics" and scene.start.perturbation == 0.1
    assert scene.raw["rod"]["edges"] == 2000
    # None removes a key (back to the default); a section can be replaced or removed
    scene = load_scene("fig1a", {"start.perturbation": None, "lancret": None})
    assert scene.start.perturbation == 0.0 and scene.lancret is None
    assert scene.raw["rod"]["shape"] == "straight"  # a general rod now
    scene = load_scene("fig1a", {"lancret": {"M3": 0.1, "kappa0": 0.3}})
    assert scene.lancret == LancretSpec(0.1, 0.3, 0.0)


def test_overrides_do_not_touch_the_input():
    data = minimal()
    scene_from_dict(data, overrides={"rod.edges": 20, "solver.tol": 1e-6})
    assert data == minimal()


def test_unknown_override_is_an_error_with_a_suggestion():
    with pytest.raises(SceneError) as info:
        load_scene("fig1b", {"rod.edgs": 10, "solvr.tol": 1.0, "start.perturbation": -1})
    msg = str(info.value)
    assert "fig1b.toml: override 'rod.edgs': unknown key (did you mean 'rod.edges'?)" in msg
    assert "override 'solvr.tol': unknown key (did you mean 'solver.tol'?)" in msg
    assert "start.perturbation: must be >= 0, got -1.0" in msg


def test_numpy_scalars_are_accepted():
    scene = scene_from_dict(minimal(edges=np.int64(12), length=np.float64(3.0)))
    assert scene.rod.edges == 12 and type(scene.raw["rod"]["edges"]) is int
    assert type(scene.raw["rod"]["length"]) is float


def test_parse_override():
    assert parse_override("rod.edges=2000") == ("rod.edges", 2000)
    assert parse_override("solver.method = dynamics") == ("solver.method", "dynamics")
    assert parse_override('rod.bending="1 + s"') == ("rod.bending", "1 + s")
    assert parse_override("rod.bending=1 + 0.007*s") == ("rod.bending", "1 + 0.007*s")
    assert parse_override("boundary.end_force=[1, 0, 0]") == ("boundary.end_force", [1, 0, 0])
    with pytest.raises(DerodError):
        parse_override("rod.edges")


# --------------------------------------------------------------------------------------------
# stiffness forms, files, conflicts that are allowed


def test_stiffness_forms(tmp_path):
    edges = 6
    np.save(tmp_path / "b.npy", np.linspace(1.0, 2.0, edges))
    (tmp_path / "c.csv").write_text("# C per edge\n" + "\n".join(["0.5"] * edges) + "\n")
    (tmp_path / "scene.toml").write_text(
        "[rod]\nlength = 3.0\nedges = 6\n"
        'bending = "b.npy"\ntwisting = "c.csv"\n'
        "stretching = [10.0, 11.0, 12.0, 13.0, 14.0, 15.0]\n"
    )
    scene = load_scene(tmp_path / "scene.toml")
    np.testing.assert_allclose(scene.rod.bending, np.linspace(1.0, 2.0, edges))
    np.testing.assert_allclose(scene.rod.twisting, 0.5)
    np.testing.assert_allclose(scene.rod.stretching, [10, 11, 12, 13, 14, 15])
    assert scene.rod.bending_fn is None and scene.rod.twisting_fn is None
    assert scene.raw["rod"]["bending"] == str((tmp_path / "b.npy").resolve())
    assert scene_from_dict(scene.raw).raw == scene.raw  # absolute paths round-trip

    expr = scene_from_dict(minimal(bending="1 + s/L", stretching="100*(1 + s)"))
    s = expr.rod.midpoints()
    np.testing.assert_allclose(expr.rod.bending, 1 + s / 2.0)
    np.testing.assert_allclose(expr.rod.stretching, 100 * (1 + s))
    np.testing.assert_allclose(expr.rod.bending_fn(np.array([0.0, 2.0])), [1.0, 2.0])
    const = scene_from_dict(minimal())
    np.testing.assert_allclose(const.rod.twisting_fn(np.array([0.0, 1.0])), 0.5)


def test_override_paths_are_relative_to_the_cwd(tmp_path, monkeypatch):
    sub = tmp_path / "sub"
    sub.mkdir()
    np.save(tmp_path / "b.npy", np.full(8, 2.0))
    (sub / "scene.toml").write_text(
        "[rod]\nlength = 2.0\nedges = 8\nbending = 1.0\ntwisting = 1.0\n"
    )
    monkeypatch.chdir(tmp_path)
    scene = load_scene("sub/scene.toml", {"rod.bending": "b.npy"})
    np.testing.assert_allclose(scene.rod.bending, 2.0)


def test_shape_file_and_initial_rest(tmp_path):
    t = np.linspace(0.0, 1.0, 9)
    nodes = np.stack([np.zeros_like(t), t, np.zeros_like(t)], axis=1)
    np.savetxt(tmp_path / "nodes.csv", nodes, delimiter=",")
    data = minimal(length=1.0, shape="nodes.csv", rest="initial")
    scene = scene_from_dict(data, base_dir=tmp_path)
    np.testing.assert_allclose(scene.rod.shape, nodes)
    assert scene.rod.shape.shape == (9, 3) and scene.rod.rest == "initial"
    with pytest.raises(SceneError, match="differs from the length 1 of rod.shape"):
        scene_from_dict(minimal(length=2.0, shape="nodes.csv", rest="initial"), base_dir=tmp_path)
    with pytest.raises(SceneError, match="holds 9 nodes, expected edges \\+ 1 = 11"):
        scene_from_dict(minimal(length=1.0, edges=10, shape="nodes.csv"), base_dir=tmp_path)


def test_allowed_combinations():
    free = scene_from_dict(minimal())  # free-free, no loads: trivial but allowed
    assert (free.boundary.start, free.boundary.end) == ("free", "free")
    data = minimal(edges=4)
    data["boundary"] = {
        "start": "clamp",
        "end": "clamp",
        "end_rotation": 6.0,
        "end_force": [0.0, 0.0, 0.0],  # zero loads on a clamp are not a conflict
    }
    assert scene_from_dict(data).boundary.end_rotation == 6.0
    data = minimal()
    data["boundary"] = {
        "start": "pin",
        "end": "free",
        "start_couple": [0, 0, 1],
        "end_force": [1, 0, 0],
    }
    assert scene_from_dict(data).boundary.start_couple == (0.0, 0.0, 1.0)
    data = minimal(bending=1.0, twisting=0.9)
    data["lancret"] = {"M3": -0.05, "kappa0": 0.24, "K0": 0.24}  # K0 = kappa0 B(0): unstressed
    assert scene_from_dict(data).lancret.K0 == 0.24


# --------------------------------------------------------------------------------------------
# the bad-input corpus


def _expected(path: Path) -> str:
    first = path.read_text(encoding="utf-8").splitlines()[0]
    assert first.startswith("# expect: "), f"{path.name}: first line must be '# expect: ...'"
    return first.removeprefix("# expect: ").strip()


def test_the_corpus_is_there():
    assert len(BAD_FILES) >= 18


@pytest.mark.parametrize("path", BAD_FILES, ids=[p.stem for p in BAD_FILES])
def test_bad_scene(path):
    expected = _expected(path)
    with pytest.raises(SceneError) as info:
        load_scene(path)
    msg = str(info.value)
    assert expected in msg
    assert path.name in msg
    for line in msg.splitlines():
        assert line.startswith(f"{path.name}: ")


def test_all_problems_are_reported_together(tmp_path):
    (tmp_path / "many.toml").write_text(
        """title = 3
[rod]
length = -1.0
edges = 10.5
bending = "1 + os.getpid()"
twisting = 0
radius = nan

[boundary]
start = "clamp"
end = "free"
start_force = [1.0, 0.0, 0.0]
end_rotation = 1.0

[solver]
methd = "newton"
tol = 0
"""
    )
    with pytest.raises(SceneError) as info:
        load_scene(tmp_path / "many.toml")
    lines = str(info.value).splitlines()
    expected = [
        "unknown key 'solver.methd' (did you mean 'solver.method'?)",
        "title: expected a string, got 3",
        "rod.length: must be > 0, got -1.0",
        "rod.edges: expected an integer, got 10.5",
        "rod.radius: expected a finite number, got nan",
        "rod.bending: name 'os' is not allowed",
        "rod.twisting must be positive everywhere, got 0",
        "boundary.end_rotation: a prescribed rotation needs a clamped end",
        "boundary.start_force: a force on a clamped start conflicts",
        "solver.tol: must be > 0, got 0.0",
    ]
    for fragment in expected:
        assert sum(fragment in line for line in lines) == 1, fragment
    assert len(lines) == len(expected)
    assert all(line.startswith("many.toml: ") for line in lines)


def test_scene_error_is_a_value_error():
    assert issubclass(SceneError, DerodError) and issubclass(SceneError, ValueError)
    with pytest.raises(SceneError, match=r"<dict>: expected a table"):
        scene_from_dict([1, 2])  # type: ignore[arg-type]


# --------------------------------------------------------------------------------------------
# the commands


def test_cli_scenes(capsys):
    assert main(["scenes"]) == 0
    out = capsys.readouterr().out
    for name, title in list_scenes():
        assert name in out and title in out


def test_cli_validate_ok(capsys):
    assert main(["validate", "fig1b"]) == 0
    out = capsys.readouterr().out.strip()
    assert out.startswith("fig1b: ok (Lancret helix")
    assert "1000 edges" in out and "\n" not in out
    assert main(["validate", "fig1b", "--set", "rod.edges=50"]) == 0
    assert "50 edges" in capsys.readouterr().out


def test_cli_validate_errors_are_one_line(capsys, tmp_path):
    bad = tmp_path / "two.toml"
    bad.write_text('[rod]\nlength = 1.0\nedges = 2\nbending = "x"\ntwisting = 1.0\n')
    assert main(["validate", str(bad)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("derod: error: two.toml: ") and "\n" not in err
    assert "; two.toml: " in err  # the problems, one after the other
    assert main(["validate", "no_such_scene"]) == 2
    assert "unknown scene 'no_such_scene'" in capsys.readouterr().err


def test_readme_scene_format_names_every_key_of_the_schema():
    """The user guide's scene-format example (docs/guide/scenes.md) is valid TOML holding
    exactly the schema's keys, so the schema (the one source of keys and defaults) and the
    documentation cannot drift."""
    import re
    import tomllib
    from pathlib import Path

    from derod.scene.schema import SCHEMA

    guide = Path(__file__).resolve().parents[1] / "docs" / "guide" / "scenes.md"
    readme = guide.read_text(encoding="utf-8")
    section = readme.split("## Scene format", 1)[1]
    block = re.search(r"```toml\n(.*?)```", section, re.S).group(1)
    # keys shown commented out (alternatives that conflict with keys set) are documented too
    doc = tomllib.loads(re.sub(r"^# (\w+ *=)", r"\1", block, flags=re.M))
    documented = {f"{sec}.{k}" for sec, table in doc.items() if isinstance(table, dict)
                  for k in table}
    schema = {f"{sec}.{k}" for sec, keys in SCHEMA.items() for k in keys}
    assert documented == schema, (sorted(schema - documented), sorted(documented - schema))


def test_validate_keys_prints_the_schema(capsys):
    from derod.scene.schema import SCHEMA

    assert main(["validate", "--keys"]) == 0
    out = capsys.readouterr().out
    for sec, keys in SCHEMA.items():
        for k in keys:
            assert f"`{sec}.{k}`" in out
