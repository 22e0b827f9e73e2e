"""Hostile and damaged state files, ``--start`` semantics, SIGTERM/SIGHUP (issue 17).

1. A generated corpus of damaged ``state.npz`` files (each array short, long, of a wrong
   dtype, NaN, a pickled object array, missing, …; damaged archives; not-a-file paths) is
   refused by the library (:func:`read_state` / :func:`load_state` raise one-line
   ``DerodError`` naming the file and the array) and by ``derod export``, ``derod show`` and
   ``derod relax --start`` (exit 2, one line on stderr, nothing written). The commands run in
   a child process (the kernels do not check bounds: a regression must crash a child, not
   pytest), each case under an alarm so that a FIFO regression cannot hang the suite.
2. The kernel boundary (RodEnergy) refuses arrays of the wrong size (in a child too).
3. ``--start`` takes the configuration from the state and stiffness/rest shape from the scene.
4. SIGTERM and SIGHUP during ``derod relax`` write the state and an ``interrupted`` report,
   exit 143 / 129.
"""

from __future__ import annotations

import io
import json
import os
import signal
import subprocess
import sys
import textwrap
import time
import zipfile
from collections.abc import Callable
from pathlib import Path

import numpy as np
import numpy.lib.format as npy_format
import pytest

from derod.cli.main import main
from derod.errors import DerodError
from derod.output.state import FORMAT_VERSION, load_start, load_state, read_state, save_state
from derod.scene import load_scene
from derod.scene.setup import setup
from derod.solvers.interrupt import READY_ENV

EDGES = 12
NUMERIC = ("nodes", "theta", "B", "C", "EA", "rest_lengths", "rest_kappa", "rest_twist",
           "ref_tangents", "ref_directors", "ref_twist", "applied_rotation")
TEXT = ("format", "boundary", "scene", "status")
CHILD_TIMEOUT = 900.0  # the whole corpus child (each case has its own alarm)
CASE_ALARM = 30  # seconds per case in the child


# --------------------------------------------------------------------------------------------
# the corpus

def good_arrays() -> dict[str, np.ndarray]:
    """The arrays of a valid state of fig1b with EDGES edges (its scene included)."""
    import tempfile

    scene = load_scene("fig1b", {"rod.edges": EDGES})
    su = setup(scene)
    with tempfile.TemporaryDirectory() as d:
        p = save_state(Path(d) / "good.npz", su.start, su.boundary, scene.raw, "converged")
        with np.load(p, allow_pickle=False) as data:
            return {k: np.array(data[k]) for k in data.files}


class Opener:
    """An object whose unpickling would create ``marker`` (it must never be unpickled)."""

    def __init__(self, marker: str) -> None:
        self.marker = marker

    def __reduce__(self):
        return (open, (self.marker, "w"))


def _savez(path: Path, arrays: dict[str, np.ndarray]) -> None:
    with open(path, "wb") as fh:
        np.savez(fh, **arrays)  # object arrays are pickled (np.save's default)


def _fake_header(path: Path, arrays: dict, key: str, shape: tuple[int, ...], data: bytes) -> None:
    """Write ``arrays`` with member ``key`` replaced by an .npy header claiming ``shape``
    followed by only ``data``."""
    rest = {k: v for k, v in arrays.items() if k != key}
    _savez(path, rest)
    member = io.BytesIO()
    npy_format.write_array_header_1_0(member, {"descr": "<f8", "fortran_order": False,
                                               "shape": shape})
    member.write(data)
    with zipfile.ZipFile(path, "a") as zf:
        zf.writestr(f"{key}.npy", member.getvalue())


Writer = Callable[[Path, dict, Path], None]  # (target, good arrays, marker file)


def _variant(change: Callable[[dict, Path], None]) -> Writer:
    def write(target: Path, good: dict, marker: Path) -> None:
        arrays = {k: np.array(v) for k, v in good.items()}
        change(arrays, marker)
        _savez(target, arrays)

    return write


def _set(key: str, value: Callable[[np.ndarray, Path], object]):
    def change(arrays: dict, marker: Path) -> None:
        arrays[key] = value(arrays[key], marker)

    return change


def _drop(key: str):
    def change(arrays: dict, marker: Path) -> None:
        del arrays[key]

    return change


def _nan(a: np.ndarray, _m) -> np.ndarray:
    a = a.astype(float)
    a.flat[a.size // 2] = np.nan
    return a


def _inf(a: np.ndarray, _m) -> np.ndarray:
    a = a.astype(float)
    a.flat[0] = -np.inf
    return a


def _pickled(a: np.ndarray, marker: Path) -> np.ndarray:
    obj = np.empty(max(a.size, 1), dtype=object)
    obj[:] = [Opener(str(marker))] * obj.size
    return obj.reshape(a.shape) if a.size else obj


def _at(index, value):
    def f(a: np.ndarray, _m) -> np.ndarray:
        a = np.array(a, dtype=float)
        a[index] = value
        return a

    return f


def _raw(writer: Callable[[Path, dict], None]) -> Writer:
    def write(target: Path, good: dict, marker: Path) -> None:
        writer(target, good)

    return write


def _good_bytes(good: dict) -> bytes:
    buf = io.BytesIO()
    np.savez(buf, **good)
    return buf.getvalue()


def _crc_damage(target: Path, good: dict) -> None:
    data = bytearray(_good_bytes(good))
    with zipfile.ZipFile(io.BytesIO(bytes(data))) as zf:
        info = zf.getinfo("nodes.npy")
    # the local header: 30 bytes + name + extra field; then the stored data (header + floats)
    name_len = int.from_bytes(data[info.header_offset + 26:info.header_offset + 28], "little")
    extra_len = int.from_bytes(data[info.header_offset + 28:info.header_offset + 30], "little")
    start = info.header_offset + 30 + name_len + extra_len
    data[start + info.file_size - 3] ^= 0xFF  # the last float of nodes
    target.write_bytes(bytes(data))


def _crc_damage_compressed(target: Path, good: dict) -> None:
    buf = io.BytesIO()
    np.savez_compressed(buf, **good)
    data = bytearray(buf.getvalue())
    with zipfile.ZipFile(io.BytesIO(bytes(data))) as zf:
        info = zf.getinfo("nodes.npy")
    name_len = int.from_bytes(data[info.header_offset + 26:info.header_offset + 28], "little")
    extra_len = int.from_bytes(data[info.header_offset + 28:info.header_offset + 30], "little")
    start = info.header_offset + 30 + name_len + extra_len
    for k in range(start + 10, start + info.compress_size - 2, 7):
        data[k] ^= 0x5A
    target.write_bytes(bytes(data))


def _symlink_loop(target: Path, good: dict) -> None:
    other = target.with_name(target.name + ".other")
    os.symlink(other.name, target)
    os.symlink(target.name, other)


def _deep_json(n: int) -> str:
    return "[" * n + "]" * n


def corpus() -> dict[str, tuple[Writer, tuple[str, ...]]]:
    """name -> (writer, words the one-line message must contain besides the file name)."""
    cases: dict[str, tuple[Writer, tuple[str, ...]]] = {}
    for key in NUMERIC:
        q = f"'{key}'"
        nodes_shape = ("'nodes'",) if key == "nodes" else (q,)
        cases[f"{key}-short"] = (_variant(_set(key, lambda a, m: a[:-1])), nodes_shape)
        cases[f"{key}-long"] = (_variant(_set(key, lambda a, m: np.concatenate([a, a[-1:]]))),
                                nodes_shape)
        cases[f"{key}-2d"] = (_variant(_set(key, lambda a, m: a.reshape(a.shape + (1,)))),
                              (q, "shape"))
        cases[f"{key}-scalar"] = (_variant(_set(key, lambda a, m: np.float64(1.0))),
                                  (q, "shape"))
        cases[f"{key}-empty"] = (_variant(_set(key, lambda a, m: np.zeros((0,)))),
                                 (q, "shape"))
        cases[f"{key}-complex"] = (_variant(_set(key, lambda a, m: a.astype(complex))),
                                   (q, "dtype complex128"))
        cases[f"{key}-string"] = (_variant(_set(key, lambda a, m: a.astype(str))), (q, "dtype"))
        cases[f"{key}-bool"] = (_variant(_set(key, lambda a, m: a > 0)), (q, "dtype bool"))
        cases[f"{key}-longdouble"] = (_variant(_set(key, lambda a, m: a.astype(np.longdouble))),
                                      (q, "dtype"))
        cases[f"{key}-nan"] = (_variant(_set(key, _nan)), (q, "non-finite", "nan"))
        cases[f"{key}-inf"] = (_variant(_set(key, _inf)), (q, "non-finite", "inf"))
        cases[f"{key}-pickled"] = (_variant(_set(key, _pickled)), (q, "pickle"))
        cases[f"{key}-missing"] = (_variant(_drop(key)), (q, "missing"))
        cases[f"{key}-header-lies"] = (
            _raw(lambda t, g, key=key: _fake_header(t, g, key, g[key].shape, b"\0" * 8)),
            (q, "bytes"))
    cases["nodes-header-huge"] = (
        _raw(lambda t, g: _fake_header(t, g, "nodes", (10**12, 3), b"\0" * 64)),
        ("'nodes'", "bytes"))
    cases["theta-header-huge"] = (
        _raw(lambda t, g: _fake_header(t, g, "theta", (10**15,), b"\0" * 64)),
        ("'theta'", "shape"))
    for key in ("B", "C", "EA", "rest_lengths"):
        cases[f"{key}-zero"] = (_variant(_set(key, _at(3, 0.0))), (f"'{key}'", "positive"))
        cases[f"{key}-negative"] = (_variant(_set(key, _at(0, -1.0))), (f"'{key}'", "positive"))
    cases["nodes-coincide"] = (_variant(_set("nodes", lambda a, m: np.vstack([a[:1], a[:-1]]))),
                               ("'nodes'", "coincide"))
    cases["nodes-too-few-edges"] = (
        _variant(lambda arrays, m: arrays.update(
            nodes=arrays["nodes"][:3], theta=arrays["theta"][:2])),
        ("'nodes'", "edges"))
    cases["ref_tangents-not-unit"] = (_variant(_set("ref_tangents", lambda a, m: 2 * a)),
                                      ("'ref_tangents'", "unit"))
    cases["ref_directors-not-normal"] = (
        _variant(lambda arrays, m: arrays.update(ref_directors=arrays["ref_tangents"].copy())),
        ("'ref_directors'", "normal"))
    for key in TEXT:
        q = f"'{key}'"
        cases[f"{key}-missing"] = (_variant(_drop(key)), (q,) if key != "format" else
                                   ("not a derod state file",))
        cases[f"{key}-pickled"] = (_variant(_set(key, _pickled)), (q, "pickle"))
        cases[f"{key}-number"] = (_variant(_set(key, lambda a, m: np.float64(1.0))),
                                  (q, "text"))
        cases[f"{key}-array"] = (_variant(_set(key, lambda a, m: np.array([str(a), str(a)]))),
                                 (q, "text"))
    cases["format-wrong"] = (_variant(_set("format", lambda a, m: np.array("other-tool"))),
                             ("not a derod state file",))
    for name, text in (("invalid-json", "{"), ("list", "[]"), ("deep", _deep_json(200000))):
        cases[f"boundary-{name}"] = (_variant(_set("boundary", lambda a, m, t=text: np.array(t))),
                                     ("'boundary'",))
        cases[f"scene-{name}"] = (_variant(_set("scene", lambda a, m, t=text: np.array(t))),
                                  ("'scene'",))

    def bad_kind(a, m):
        d = json.loads(str(a))
        d["end"]["kind"] = "glue"
        return np.array(json.dumps(d))

    def no_end(a, m):
        d = json.loads(str(a))
        del d["end"]
        return np.array(json.dumps(d))

    def end_not_object(a, m):
        d = json.loads(str(a))
        d["end"] = [1, 2]
        return np.array(json.dumps(d))

    cases["boundary-bad-kind"] = (_variant(_set("boundary", bad_kind)), ("'boundary'", "glue"))
    cases["boundary-no-end"] = (_variant(_set("boundary", no_end)), ("'boundary'", "end"))
    cases["boundary-end-list"] = (_variant(_set("boundary", end_not_object)), ("'boundary'",))
    for name, value in (("5", np.array(5)), ("float", np.array(1.0)),
                        ("array", np.array([1])), ("text", np.array("1"))):
        cases[f"format_version-{name}"] = (
            _variant(_set("format_version", lambda a, m, v=value: v)), ("version",)
            if name == "5" else ("'format_version'",))
    cases["format_version-missing"] = (_variant(_drop("format_version")), ("'format_version'",))
    cases["format_version-pickled"] = (_variant(_set("format_version", _pickled)),
                                       ("'format_version'", "pickle"))
    # whole files
    cases["empty-file"] = (_raw(lambda t, g: t.write_bytes(b"")), ("empty",))
    cases["truncated-half"] = (_raw(lambda t, g: t.write_bytes(_good_bytes(g)[:len(
        _good_bytes(g)) // 2])), ("damaged or truncated",))
    cases["truncated-100"] = (_raw(lambda t, g: t.write_bytes(_good_bytes(g)[:100])),
                              ("damaged or truncated",))
    cases["truncated-end"] = (_raw(lambda t, g: t.write_bytes(_good_bytes(g)[:-10])),
                              ("damaged or truncated",))
    cases["zip-magic-only"] = (_raw(lambda t, g: t.write_bytes(b"PK\x03\x04" + b"\0" * 40)),
                               ("damaged or truncated",))
    cases["crc-damage"] = (_raw(_crc_damage), ("'nodes'", "damaged"))
    cases["crc-damage-compressed"] = (_raw(_crc_damage_compressed), ("'nodes'",))
    cases["plain-npy"] = (_raw(lambda t, g: np.save(t.with_suffix(".npy"), g["nodes"])
                               or t.with_suffix(".npy").rename(t)), (".npy",))
    cases["text-file"] = (_raw(lambda t, g: t.write_text("nodes = 1, 2, 3\n")),
                          ("not an .npz archive",))
    cases["not-a-state-npz"] = (_raw(lambda t, g: _savez(t, {"x": np.zeros(3)})),
                                ("not a derod state file",))
    cases["directory"] = (_raw(lambda t, g: t.mkdir()), ("directory",))
    cases["fifo"] = (_raw(lambda t, g: os.mkfifo(t)), ("FIFO",))
    cases["symlink-loop"] = (_raw(_symlink_loop), ("loop",))
    cases["missing-file"] = (_raw(lambda t, g: None), ("does not exist",))
    cases["dangling-symlink"] = (_raw(lambda t, g: os.symlink("nowhere.npz", t)),
                                 ("does not exist",))
    return cases


CORPUS = corpus()
IN_PROCESS = [name for name in CORPUS if name != "fifo"]  # a FIFO only under an alarm


@pytest.fixture(scope="module")
def good() -> dict[str, np.ndarray]:
    return good_arrays()


@pytest.fixture(scope="module")
def corpus_dir(tmp_path_factory, good) -> Path:
    d = tmp_path_factory.mktemp("corpus")
    for name, (write, _) in CORPUS.items():
        write(d / f"{name}.npz", good, d / f"{name}.UNPICKLED")
    return d


def check_message(msg: str, path: Path, words: tuple[str, ...]) -> None:
    assert "\n" not in msg, msg
    assert f"'{path}'" in msg, msg
    assert "allow_pickle" not in msg and "Traceback" not in msg, msg
    for w in words:
        assert w.lower() in msg.lower(), (w, msg)


def test_the_corpus_is_generated_and_the_good_state_loads(corpus_dir, good, tmp_path):
    assert len(CORPUS) >= 200
    path = tmp_path / "good.npz"
    _savez(path, good)
    st = read_state(path)
    assert st.rod.n_edges == EDGES and st.status == "converged" and st.version == FORMAT_VERSION
    # real dtypes that convert exactly are accepted; so is a compressed archive
    lowered = dict(good, B=good["B"].astype(np.float32), theta=good["theta"].astype(np.int64))
    _savez(tmp_path / "f32.npz", lowered)
    st = read_state(tmp_path / "f32.npz")
    assert st.rod.B.dtype == np.float64 and st.rod.B.flags.c_contiguous
    with open(tmp_path / "z.npz", "wb") as fh:
        np.savez_compressed(fh, **good)
    np.testing.assert_array_equal(read_state(tmp_path / "z.npz").rod.nodes, good["nodes"])


@pytest.mark.parametrize("name", IN_PROCESS)
def test_the_library_refuses_each_damaged_state(name, corpus_dir):
    path = corpus_dir / f"{name}.npz"
    words = CORPUS[name][1]
    for load in (read_state, load_state):
        with pytest.raises(DerodError) as info:
            load(path)
        check_message(str(info.value), path, words)
    assert not (corpus_dir / f"{name}.UNPICKLED").exists()  # nothing was unpickled


CHILD = textwrap.dedent(r"""
    import contextlib, io, json, signal, sys
    from pathlib import Path
    from derod.cli.main import main
    from derod.errors import DerodError
    from derod.output.state import load_state

    class Hang(Exception):
        pass

    def alarm(signum, frame):
        raise Hang()

    signal.signal(signal.SIGALRM, alarm)
    corpus, out, seconds = Path(sys.argv[1]), Path(sys.argv[2]), int(sys.argv[3])
    names = sys.argv[4:]
    for name in names:
        state = corpus / f"{name}.npz"
        commands = {
            "library": None,
            "export": ["export", state, "--out", out / f"{name}-export"],
            "show": ["show", state, "--png", out / f"{name}.png"],
            "relax": ["relax", "fig1b", "--edges", "12", "--quiet", "--start", state,
                      "--out", out / f"{name}-relax"],
        }
        for command, argv in commands.items():
            print(json.dumps({"start": [name, command]}), flush=True)
            err, res = io.StringIO(), {"name": name, "command": command}
            signal.alarm(seconds)
            try:
                if argv is None:
                    try:
                        load_state(state)
                        res["rc"] = 0
                    except DerodError as exc:
                        res["rc"], res["err"] = 2, str(exc)
                else:
                    o = io.StringIO()
                    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(o):
                        res["rc"] = main([str(a) for a in argv])
                    res["err"], res["out"] = err.getvalue(), o.getvalue()
            except Hang:
                res["rc"], res["err"] = "hang", f"no answer in {seconds} s"
            except BaseException as exc:
                res["rc"], res["err"] = "raised", f"{type(exc).__name__}: {exc}"
            finally:
                signal.alarm(0)
            print(json.dumps({"result": res}), flush=True)
    print(json.dumps({"done": True}), flush=True)
""")


@pytest.fixture(scope="module")
def cli_results(corpus_dir, tmp_path_factory) -> dict[tuple[str, str], dict]:
    """Run the library and the three commands on every case in one child process."""
    work = tmp_path_factory.mktemp("cli_cwd")
    out = tmp_path_factory.mktemp("cli_out")
    before = sorted(p.name for p in corpus_dir.iterdir())
    proc = subprocess.run(
        [sys.executable, "-c", CHILD, str(corpus_dir), str(out), str(CASE_ALARM), *CORPUS],
        cwd=work, capture_output=True, text=True, timeout=CHILD_TIMEOUT)
    results, last = {}, None
    done = False
    for line in proc.stdout.splitlines():
        rec = json.loads(line)
        if "start" in rec:
            last = rec["start"]
        elif "result" in rec:
            r = rec["result"]
            results[(r["name"], r["command"])] = r
        else:
            done = True
    assert done and proc.returncode == 0, (
        f"the corpus child died with exit status {proc.returncode} during {last}: "
        f"{proc.stderr[-2000:]}")
    # nothing written anywhere: not in the output or working directories, not next to the states
    assert list(out.iterdir()) == [] and list(work.iterdir()) == []
    assert sorted(p.name for p in corpus_dir.iterdir()) == before
    return results


@pytest.mark.parametrize("command", ["library", "export", "show", "relax"])
@pytest.mark.parametrize("name", list(CORPUS))
def test_commands_refuse_each_damaged_state(name, command, cli_results, corpus_dir):
    r = cli_results[(name, command)]
    path = corpus_dir / f"{name}.npz"
    assert r["rc"] == 2, r
    if command == "library":
        check_message(r["err"], path, CORPUS[name][1])
        return
    lines = r["err"].splitlines()
    assert len(lines) == 1 and lines[0].startswith("derod: error: "), r
    check_message(lines[0], path, CORPUS[name][1])
    assert r["out"] == "", r


# --------------------------------------------------------------------------------------------
# 2. the kernel boundary

KERNEL_CHILD = textwrap.dedent(r"""
    from dataclasses import replace
    import numpy as np
    from derod.energy.rod_energy import RodEnergy
    from derod.errors import DerodError
    from derod.model.boundary import Boundary
    from derod.model.rod import Rod

    rod = Rod.straight(1.0, 12, 1.0, 1.0)
    bad = {"ref_twist": np.zeros(5), "ref_tangents": np.zeros((3, 3)), "C": np.ones(4),
           "rest_twist": np.zeros(20), "rest_kappa": np.zeros((11, 3)), "theta": np.zeros(2),
           "B": np.ones(12, dtype=np.float32), "ref_directors": np.zeros((12, 2)),
           "EA": [1.0] * 12}
    for key, value in bad.items():
        try:
            RodEnergy(replace(rod, **{key: value}), Boundary.clamped())
        except DerodError as exc:
            assert key in str(exc) and "\n" not in str(exc), exc
        else:
            raise SystemExit(f"RodEnergy accepted a bad {key}")
    energy = RodEnergy(rod, Boundary.clamped())
    for key, value in bad.items():  # a rod swapped in after construction
        energy.rod = replace(rod, **{key: value})
        try:
            energy.evaluate(rod.q, 2)
        except DerodError as exc:
            assert key in str(exc), exc
        else:
            raise SystemExit(f"evaluate accepted a bad {key}")
    energy.rod = rod
    for q in (rod.q[:-1], rod.q.astype(np.float32), np.zeros(60)):
        try:
            energy.evaluate(q, 2)
        except DerodError as exc:
            assert "q" in str(exc)
        else:
            raise SystemExit(f"evaluate accepted q of {q.dtype} {q.shape}")
    energy.rod = Rod.straight(1.0, 20, 1.0, 1.0)  # consistent, but not the size of the buffers
    try:
        energy.evaluate(energy.rod.q, 2)
    except DerodError as exc:
        assert "built for 12" in str(exc), exc
    else:
        raise SystemExit("evaluate accepted a rod of another size")
    ev = RodEnergy(rod, Boundary.clamped()).evaluate(rod.q, 2)
    assert np.isfinite(ev.energy)
    print("ok")
""")


def test_the_kernel_boundary_refuses_arrays_of_the_wrong_size():
    proc = subprocess.run([sys.executable, "-c", KERNEL_CHILD], capture_output=True, text=True,
                          timeout=600)
    assert proc.returncode == 0 and proc.stdout.strip() == "ok", (proc.returncode, proc.stderr)


# --------------------------------------------------------------------------------------------
# 3. a state is a start, not a scene


def test_start_takes_stiffness_from_the_scene(tmp_path, monkeypatch, capsys):
    """A cantilever (clamped at s = 0, dead tip force F along x) relaxed with B = 1
    (F L^2 / B = 0.5, a large deflection), then resumed with ``--set rod.bending=100``: the
    resumed run must solve the B = 100 problem, whose tip deflection is, by linear beam theory
    (F L^2 / B = 0.005, nonlinear corrections ~ (F L^2/B)^2), delta = F L^3 / (3 B): the
    clamped edge is centred on s = 0 (docs/physics.md §4), so the free length is L.
    Before issue 17 the state's B = 1 was used and the run stayed at the B = 1 equilibrium."""
    monkeypatch.chdir(tmp_path)
    args = ["relax", "cantilever", "--quiet"]
    assert main([*args, "--out", "a"]) == 0
    state = tmp_path / "a" / "state.npz"
    assert main([*args, "--set", "rod.bending=100", "--start", str(state), "--out", "b"]) == 0
    assert main([*args, "--set", "rod.bending=100", "--out", "c"]) == 0
    capsys.readouterr()
    rod_a, _, _ = load_state(state)
    rod_b, _, _ = load_state(tmp_path / "b" / "state.npz")
    rod_c, _, _ = load_state(tmp_path / "c" / "state.npz")
    F, L, n = 0.5, 1.0, rod_b.n_edges
    free = L
    assert rod_a.nodes[-1, 0] > 0.1  # the B = 1 rod is bent a lot
    np.testing.assert_array_equal(rod_b.B, np.full(n, 100.0))
    assert rod_b.nodes[-1, 0] == pytest.approx(F * free**3 / (3 * 100.0), rel=1e-3)
    # the same (unique) equilibrium as a run of the B = 100 scene from its own start
    np.testing.assert_allclose(rod_b.nodes, rod_c.nodes, rtol=0, atol=1e-9)
    report = json.loads((tmp_path / "b" / "report.json").read_text())
    assert report["energy"]["total"] == pytest.approx(
        json.loads((tmp_path / "c" / "report.json").read_text())["energy"]["total"], rel=1e-9)


def test_start_energy_is_that_of_the_scene_stiffness():
    """At one configuration the bending energy sum B kappa^2 l / 2 of an intrinsically
    straight rod is linear in B, the twisting energy independent of B."""
    from derod.energy.rod_energy import RodEnergy

    su_a = setup(load_scene("fig1b", {"rod.edges": 40, "rod.bending": 1.0}))
    su_b = setup(load_scene("fig1b", {"rod.edges": 40, "rod.bending": 100.0}))
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        path = save_state(Path(d) / "a.npz", su_a.start, su_a.boundary, {}, "failed")
        start = load_start(path, su_b.rod)
    # the loaded start takes the scene's rest lengths (the chords of its own closed form,
    # which B moves): compare at one configuration with one set of rest lengths
    a = su_a.start.copy()
    a.rest_lengths = np.array(start.rest_lengths)
    ea = RodEnergy(a, su_a.boundary).evaluate(a.q, 0)
    eb = RodEnergy(start, su_b.boundary).evaluate(start.q, 0)
    assert eb.bend == pytest.approx(100 * ea.bend, rel=1e-12)
    assert eb.twist == pytest.approx(ea.twist, rel=1e-12)


def test_load_start_mixes_state_configuration_and_scene_parameters(tmp_path):
    su_a = setup(load_scene("fig1b", {"rod.edges": 16, "start.perturbation": 1e-2}))
    path = save_state(tmp_path / "s.npz", su_a.start, su_a.boundary, {}, "failed")
    su_b = setup(load_scene("fig1b", {"rod.edges": 16, "rod.twisting": 3.0}))
    start = load_start(path, su_b.rod)
    for key in ("nodes", "theta", "ref_tangents", "ref_directors", "ref_twist"):
        np.testing.assert_array_equal(getattr(start, key), getattr(su_a.start, key))
    for key in ("B", "C", "EA", "rest_lengths", "rest_kappa", "rest_twist"):
        np.testing.assert_array_equal(getattr(start, key), getattr(su_b.rod, key))
    assert start.C[0] == 3.0
    other = setup(load_scene("fig1b", {"rod.edges": 17})).rod
    with pytest.raises(DerodError, match=r"has 16 edges, the scene's rod 17"):
        load_start(path, other)


def test_relax_refuses_a_start_with_another_edge_count(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    su = setup(load_scene("fig1b", {"rod.edges": 16}))
    path = save_state(tmp_path / "s.npz", su.start, su.boundary, {}, "converged")
    rc = main(["relax", "fig1b", "--edges", "20", "--quiet", "--start", str(path), "--out", "o"])
    err = capsys.readouterr().err
    assert rc == 2 and "has 16 edges" in err and len(err.splitlines()) == 1
    assert not (tmp_path / "o").exists()


# --------------------------------------------------------------------------------------------
# 4. SIGTERM and SIGHUP


def _default_signals() -> None:
    for sig in (signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, signal.SIG_DFL)


def test_solver_interrupt_handles_the_three_signals_and_leaves_ignored_ones_alone():
    from derod.solvers.interrupt import Interrupted, SolverInterrupt, deferred_sigint

    before = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
    hup = signal.signal(signal.SIGHUP, signal.SIG_IGN)  # as under nohup
    try:
        with SolverInterrupt() as stop:
            assert signal.getsignal(signal.SIGHUP) is signal.SIG_IGN
            assert signal.getsignal(signal.SIGTERM) is not before[signal.SIGTERM]
            os.kill(os.getpid(), signal.SIGTERM)
            assert stop.requested and stop.signum == signal.SIGTERM
            with pytest.raises(Interrupted) as info:
                stop.check()
            assert info.value.exit_status == 143 and stop.exit_status() == 143
        assert {sig: signal.getsignal(sig) for sig in before} == before
        with pytest.raises(Interrupted) as info:
            with deferred_sigint():
                os.kill(os.getpid(), signal.SIGTERM)  # held back until the block ends
                written = True
        assert written and info.value.signum == signal.SIGTERM
        assert {sig: signal.getsignal(sig) for sig in before} == before
    finally:
        signal.signal(signal.SIGHUP, hup)


@pytest.mark.parametrize("signame, status", [("SIGTERM", 143), ("SIGHUP", 129)])
def test_sigterm_and_sighup_write_the_state_and_an_interrupted_report(signame, status, tmp_path):
    ready = tmp_path / "ready"
    env = dict(os.environ, **{READY_ENV: str(ready), "DEROD_TEST_ITERATION_DELAY": "0.05"})
    # newton below the round-off floor never converges
    proc = subprocess.Popen(
        [sys.executable, "-m", "derod.cli.main", "relax", "fig1b", "--edges", "40", "--tol",
         "1e-30", "--max-iter", "10000000", "--set", "solver.stall_iter=1000000", "--quiet",
         "--out", "out"],
        cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        preexec_fn=_default_signals)  # even if this suite runs under nohup
    try:
        t_end = time.monotonic() + 120
        while not ready.exists():
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < t_end, "the solver did not start in time"
            time.sleep(0.02)
        time.sleep(0.3)
        proc.send_signal(getattr(signal, signame))
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == status, err
    assert "interrupted after" in err and "Traceback" not in err
    report = json.loads((tmp_path / "out" / "report.json").read_text())
    assert report["status"] == "interrupted" and report["iterations"] > 0
    st = read_state(tmp_path / "out" / "state.npz")
    assert st.status == "interrupted"


def _signal_when_solving(argv: list[str], sig: int, cwd: Path) -> tuple[int, str]:
    """Run the CLI in a child process, send ``sig`` as soon as its solver loop runs (each
    iteration slowed down), and return (exit status, stderr)."""
    ready = cwd / "ready"
    env = dict(os.environ, **{READY_ENV: str(ready), "DEROD_TEST_ITERATION_DELAY": "0.2"})
    proc = subprocess.Popen([sys.executable, "-m", "derod.cli.main", *argv], cwd=cwd, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=_default_signals)
    try:
        t_end = time.monotonic() + 120
        while not ready.exists():
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < t_end, "the solver did not start in time"
            time.sleep(0.01)
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    return proc.returncode, err


@pytest.mark.parametrize("signame, status", [("SIGTERM", 143), ("SIGHUP", 129)])
@pytest.mark.slow
def test_a_signal_during_derod_paper_writes_an_interrupted_summary(signame, status, tmp_path):
    rc, err = _signal_when_solving(["paper", "--edges", "40", "--out", "p"],
                                   getattr(signal, signame), tmp_path)
    assert rc == status, err
    assert "interrupted after 1 of 3 cases" in err and "Traceback" not in err
    summary = json.loads((tmp_path / "p" / "summary.json").read_text())
    assert summary["interrupted"] is True and summary["all_converged"] is False
    assert list(summary["cases"]) == ["a"]
    assert summary["cases"]["a"]["outcome"] == "interrupted"
    assert summary["cases"]["a"]["status"] == "interrupted"
    assert (tmp_path / "p" / "closed_form_a.csv").exists()
    assert not list((tmp_path / "p").glob("*.png"))


@pytest.mark.parametrize("mode", ["single", "sweep"])
@pytest.mark.slow
def test_a_signal_during_derod_stability_writes_an_interrupted_report(mode, tmp_path):
    if mode == "single":  # the relaxation below the floor runs until the signal
        argv = ["stability", "fig1b", "--edges", "40", "--tol", "1e-30", "--set",
                "solver.max_iter=1000000", "--set", "solver.stall_iter=1000000", "--out", "s"]
    else:
        argv = ["stability", "fig1a", "--edges", "40", "--sweep", "rod.length=20:60:200",
                "--out", "s"]
    rc, err = _signal_when_solving(argv, signal.SIGTERM, tmp_path)
    assert rc == 143, err
    assert "interrupted" in err and "Traceback" not in err
    report = json.loads((tmp_path / "s" / "stability.json").read_text())
    assert report["status"] == "interrupted" and report["signal"] == signal.SIGTERM
    if mode == "single":
        assert report["relax_status"] == "interrupted"
        assert read_state(tmp_path / "s" / "state.npz").status == "interrupted"
    else:
        assert 1 <= len(report["sweep"]["values"]) < 200
        assert report["sweep"]["values"][0] == 20.0


@pytest.mark.slow
def test_a_signal_while_the_crossings_are_located_stops_the_study(tmp_path, monkeypatch,
                                                                 capsys):
    """Locating the crossings of a sweep can take minutes (along M3 a 10-point fig1b sweep ran
    for 15 minutes, and a SIGTERM took 10 of them to act): the study checks for a signal after
    every sample and every located crossing. SIGTERM is sent as the first crossing of fig1a's
    helix (derod.analysis.helix_critical) starts to be located."""
    import derod.analysis.helix_critical as helix_critical

    original = helix_critical._root_at_own_edges
    seen: list[int] = []

    def signalled(*args, **kwargs):
        seen.append(1)
        if len(seen) == 1:
            os.kill(os.getpid(), signal.SIGTERM)
        return original(*args, **kwargs)

    monkeypatch.setattr(helix_critical, "_root_at_own_edges", signalled)
    rc = main(["stability", "fig1a", "--edges", "200", "--sweep", "rod.length=25:30:2",
               "--quiet", "--out", str(tmp_path / "s")])
    assert rc == 143, capsys.readouterr().err
    assert len(seen) == 1  # stopped after the crossing in progress
    report = json.loads((tmp_path / "s" / "stability.json").read_text())
    assert report["status"] == "interrupted" and report["sweep"]["values"] == [25.0, 30.0]


# --------------------------------------------------------------------------------------------
# 5. the closed form's integration is bounded


def test_closed_form_refuses_an_overflowing_or_endless_integration(monkeypatch):
    import derod.model.lancret as lancret

    with pytest.raises(DerodError, match="overflows"):
        lancret.LancretHelix(1.0, 0.9, 0.05, 0.24, 1e308)
    with pytest.raises(DerodError, match=r"would take about .* steps .* more than the limit"):
        lancret.LancretHelix(1.0, 0.9, 0.05, 0.24, 1e7)
    lancret.LancretHelix(1.0, 0.9, 0.05, 0.24, 130.0)  # fig1a: well within the bound
    # the hard bound inside the integration, whatever the estimate says
    monkeypatch.setattr(lancret.LancretHelix, "_check_steps", lambda self, *a: None)
    monkeypatch.setattr(lancret, "MAX_STEPS", 100)
    with pytest.raises(DerodError, match="did not finish within 100 steps"):
        lancret.LancretHelix(1.0, 0.9, 0.05, 0.24, 130.0)


def test_relax_with_an_enormous_length_exits_2_at_once(tmp_path):
    """Before issue 17, ``length = 1e308`` with [lancret] integrated effectively forever (a
    child process with a timeout, so that a regression cannot hang the suite)."""
    for length in ("1e308", "1e7"):
        proc = subprocess.run(
            [sys.executable, "-m", "derod.cli.main", "relax", "fig1a", "--set",
             f"rod.length={length}", "--quiet", "--out", "o"],
            cwd=tmp_path, capture_output=True, text=True, timeout=300)
        assert proc.returncode == 2, proc.stderr
        lines = proc.stderr.splitlines()
        # 1e308 is out of the scene's range of lengths; 1e7 reaches the closed form's bound
        expect = "rod.length: must be between" if length == "1e308" else "error: closed form:"
        assert len(lines) == 1 and expect in lines[0], lines
