"""Tests of derod.output.files: atomic writes and the output-directory rule."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest

from derod.errors import DerodError
from derod.output.files import (
    MANIFEST_NAME,
    atomic_savez,
    atomic_write,
    atomic_write_json,
    atomic_write_text,
    prepare_output_dir,
    release_outputs,
    to_jsonable,
)


def _listing(directory: Path) -> list[str]:
    return sorted(p.name for p in directory.iterdir())


# ------------------------------------------------------------------------------------------
# atomic_write


def test_atomic_write_temp_file_is_a_sibling_with_the_same_suffix(tmp_path: Path) -> None:
    target = tmp_path / "rod.vtu"
    seen: list[Path] = []

    def write(tmp: Path) -> None:
        seen.append(tmp)
        assert tmp.exists()  # created empty, ready to be overwritten
        tmp.write_text("hello")

    result = atomic_write(target, write)
    assert result == target
    assert target.read_text() == "hello"
    (tmp,) = seen
    assert tmp.parent == tmp_path
    assert tmp.name.startswith(".rod.vtu.tmp-")
    assert tmp.suffix == ".vtu"
    assert not tmp.exists()
    assert _listing(tmp_path) == ["rod.vtu"]


def test_atomic_write_respects_umask_like_open(tmp_path: Path) -> None:
    plain = tmp_path / "plain.txt"
    plain.write_text("x")
    target = atomic_write_text(tmp_path / "atomic.txt", "x")
    assert (target.stat().st_mode & 0o777) == (plain.stat().st_mode & 0o777)


def test_atomic_write_failure_leaves_nothing(tmp_path: Path) -> None:
    target = tmp_path / "out.json"

    def write(tmp: Path) -> None:
        tmp.write_text("partial")
        raise RuntimeError("boom")

    with pytest.raises(RuntimeError, match="boom"):
        atomic_write(target, write)
    assert _listing(tmp_path) == []


def test_atomic_write_failure_keeps_the_old_file(tmp_path: Path) -> None:
    target = tmp_path / "state.txt"
    target.write_text("old content")

    def write(tmp: Path) -> None:
        tmp.write_text("new but incomplete")
        raise OSError("disk full")

    with pytest.raises(OSError, match="disk full"):
        atomic_write(target, write)
    assert target.read_text() == "old content"
    assert _listing(tmp_path) == ["state.txt"]


def test_atomic_write_cleans_up_on_keyboard_interrupt(tmp_path: Path) -> None:
    def write(tmp: Path) -> None:
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        atomic_write(tmp_path / "a.txt", write)
    assert _listing(tmp_path) == []


def test_atomic_write_replaces_existing_file(tmp_path: Path) -> None:
    target = tmp_path / "a.txt"
    target.write_text("old")
    atomic_write_text(target, "new\n")
    assert target.read_text() == "new\n"
    assert _listing(tmp_path) == ["a.txt"]


def test_atomic_write_missing_directory_raises(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError):
        atomic_write_text(tmp_path / "missing" / "a.txt", "x")
    assert _listing(tmp_path) == []


# ------------------------------------------------------------------------------------------
# JSON and npz


def test_atomic_write_json_converts_numpy_and_non_finite(tmp_path: Path) -> None:
    obj = {
        "a": np.float64(1.5),
        "b": np.int32(3),
        "nan": float("nan"),
        "inf": np.inf,
        "arr": np.array([1.0, np.nan, -np.inf, 2.0]),
        "nested": [(np.bool_(True), None, "s")],
        "path": Path("x/y"),
        3: "int key",
    }
    path = atomic_write_json(tmp_path / "m.json", obj)
    text = path.read_text()
    assert "NaN" not in text and "Infinity" not in text
    assert text.endswith("\n")
    assert text.startswith('{\n  "a": 1.5')  # indent=2
    back = json.loads(text)
    assert back == {
        "a": 1.5,
        "b": 3,
        "nan": None,
        "inf": None,
        "arr": [1.0, None, None, 2.0],
        "nested": [[True, None, "s"]],
        "path": "x/y",
        "3": "int key",
    }


def test_to_jsonable_leaves_unknown_objects_for_json_to_reject(tmp_path: Path) -> None:
    marker = object()
    assert to_jsonable(marker) is marker
    with pytest.raises(TypeError):
        atomic_write_json(tmp_path / "bad.json", {"x": marker})
    assert _listing(tmp_path) == []


@pytest.mark.parametrize("name", ["state.npz", "state.bin"])
def test_atomic_savez_writes_exactly_the_given_path(tmp_path: Path, name: str) -> None:
    x = np.random.default_rng(1).standard_normal((5, 3))
    path = atomic_savez(tmp_path / name, x=x, n=np.int64(4))
    assert path == tmp_path / name
    assert _listing(tmp_path) == [name]  # no ".npz" appended, no temp file
    with np.load(path) as data:
        np.testing.assert_array_equal(data["x"], x)
        assert int(data["n"]) == 4


# ------------------------------------------------------------------------------------------
# prepare_output_dir


def test_prepare_output_dir_creates_new_nested_directory(tmp_path: Path) -> None:
    out = prepare_output_dir(tmp_path / "a" / "b" / "c", force=False)
    assert out == tmp_path / "a" / "b" / "c"
    assert out.is_dir()
    assert _listing(out) == []  # the probe file is gone; the lock is on the directory itself
    release_outputs()
    assert _listing(out) == []


def test_two_runs_cannot_share_one_new_output_directory(tmp_path: Path) -> None:
    """A second process is refused while the first holds the directory; a holder killed by
    SIGKILL leaves nothing behind, the kernel dropped its lock: the next run takes over."""
    import subprocess
    import sys

    out = tmp_path / "shared"
    holder = subprocess.Popen(
        [sys.executable, "-c",
         "import sys, time; from derod.output.files import prepare_output_dir; "
         f"prepare_output_dir({str(out)!r}); print('held', flush=True); time.sleep(60)"],
        stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        with pytest.raises(DerodError, match="in use by another derod run"):
            prepare_output_dir(out, force=True)
    finally:
        holder.kill()
        holder.communicate()
    assert prepare_output_dir(out, force=False) == out  # nothing was left there
    release_outputs()


def test_prepare_output_dir_accepts_empty_existing_directory(tmp_path: Path) -> None:
    (tmp_path / "out").mkdir()
    assert prepare_output_dir(tmp_path / "out", force=False).is_dir()
    release_outputs()
    assert _listing(tmp_path / "out") == []


def test_prepare_output_dir_rejects_non_empty_without_force(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    Path("results/x").mkdir(parents=True)
    Path("results/x/old.vtu").write_text("old")
    with pytest.raises(DerodError) as info:
        prepare_output_dir("results/x", force=False)
    assert str(info.value) == (
        "output directory 'results/x' is not empty: it holds 'old.vtu', which derod did not "
        "write (use --force to overwrite)"
    )
    assert isinstance(info.value, ValueError)


def test_prepare_output_dir_force_keeps_existing_files(tmp_path: Path) -> None:
    out = tmp_path / "out"
    out.mkdir()
    (out / "old.txt").write_text("old")
    assert prepare_output_dir(out, force=True) == out
    release_outputs()
    assert _listing(out) == ["old.txt"]
    assert (out / "old.txt").read_text() == "old"


@pytest.mark.parametrize("force", [False, True])
def test_prepare_output_dir_file_in_the_way(tmp_path: Path, force: bool) -> None:
    target = tmp_path / "results"
    target.write_text("I am a file")
    with pytest.raises(DerodError) as info:
        prepare_output_dir(target, force=force)
    msg = str(info.value)
    assert f"'{target}'" in msg and "is a file, not a directory" in msg
    assert "\n" not in msg
    assert target.read_text() == "I am a file"


@pytest.mark.parametrize("force", [False, True])
def test_prepare_output_dir_under_a_regular_file(tmp_path: Path, force: bool) -> None:
    blocker = tmp_path / "file.txt"
    blocker.write_text("x")
    target = blocker / "sub" / "deeper"
    with pytest.raises(DerodError) as info:
        prepare_output_dir(target, force=force)
    msg = str(info.value)
    assert msg == (
        f"output directory '{target}' cannot be created: '{blocker}' is a file, not a directory"
    )


@pytest.mark.skipif(
    hasattr(os, "geteuid") and os.geteuid() == 0,
    reason="running as root: directory permissions are not enforced",
)
def test_prepare_output_dir_unwritable_directory(tmp_path: Path) -> None:
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        with pytest.raises(DerodError, match=r"^output directory '.*locked' is not writable: "):
            prepare_output_dir(locked, force=False)
        with pytest.raises(DerodError, match="cannot be created"):
            prepare_output_dir(locked / "sub", force=False)
    finally:
        locked.chmod(0o700)


def test_prepare_output_dir_probe_failure_message(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Simulates an unwritable directory (works as root too) by failing the probe file."""
    real_open = os.open

    def fake_open(path: str | os.PathLike[str], flags: int, *args: int, **kw) -> int:
        if Path(path).name.startswith(".derod-write-probe-"):
            raise PermissionError(13, "Permission denied", os.fspath(path))
        return real_open(path, flags, *args, **kw)

    monkeypatch.setattr(os, "open", fake_open)
    out = tmp_path / "ro"
    with pytest.raises(DerodError) as info:
        prepare_output_dir(out, force=False)
    assert str(info.value) == f"output directory '{out}' is not writable: Permission denied"
    monkeypatch.undo()
    assert _listing(out) == []


# ------------------------------------------------------------------------------------------
# the output-directory lock is exclusive (issue 26 items 2, 3) and a rerun replaces derod's own
# earlier results (issue 30 item 4)

_RACER = r"""
import os, sys, time
from derod.errors import DerodError
from derod.output.files import prepare_output_dir, release_outputs
out, board, want = sys.argv[1], sys.argv[2], int(sys.argv[3])
me = str(os.getpid()).encode()
got = overlaps = busy = 0
fd = os.open(board, os.O_RDWR)
while got < want:
    try:
        prepare_output_dir(out, force=True)
    except DerodError as exc:
        assert "in use by another derod run" in str(exc), exc
        busy += 1
        time.sleep(0)  # yield the core to the holder
        continue
    got += 1
    # the critical section: the shared board must be blank on entry and still show this
    # process's pid after yielding the core to the others
    if os.pread(fd, 64, 0).strip(b"\0 "):
        overlaps += 1
    os.pwrite(fd, me.ljust(16), 0)
    time.sleep(0)
    if os.pread(fd, 16, 0).strip() != me:
        overlaps += 1
    os.pwrite(fd, b"\0" * 16, 0)
    release_outputs()
print(got, overlaps, busy)
"""


def test_output_lock_is_exclusive_under_a_race(tmp_path: Path) -> None:
    """Three processes take and give up one output directory 1000 times each (3000
    acquisitions). Each holder writes its pid to a shared board, yields the core, and checks
    the board still shows it alone: no two ever hold the directory at once (the earlier lock
    file, unlinked on release, let a run keep a lock on the orphaned inode while the next took
    a fresh one: 110 of 812 acquisitions overlapped)."""
    import subprocess
    import sys

    out = tmp_path / "raced"
    out.mkdir()
    board = tmp_path / "board"
    board.write_bytes(b"\0" * 16)
    procs = [subprocess.Popen([sys.executable, "-c", _RACER, str(out), str(board), "1000"],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for _ in range(3)]
    rows = []
    for p in procs:
        so, se = p.communicate(timeout=300)
        assert p.returncode == 0, se
        rows.append([int(v) for v in so.split()])
    assert sum(r[0] for r in rows) == 3000
    assert sum(r[1] for r in rows) == 0, rows
    assert sum(r[2] for r in rows) > 0  # the runs did contend: a test that cannot fail is none
    assert _listing(out) == []


def test_a_planted_lock_link_is_not_followed(tmp_path: Path) -> None:
    """A link ``D/.derod.lock → elsewhere/planted`` is an entry like any other: D is not empty,
    and nothing is created outside D, with or without --force."""
    out, elsewhere = tmp_path / "D", tmp_path / "elsewhere"
    out.mkdir()
    elsewhere.mkdir()
    (out / ".derod.lock").symlink_to(elsewhere / "planted")
    with pytest.raises(DerodError, match=r"not empty: it holds '\.derod\.lock'"):
        prepare_output_dir(out, force=False)
    prepare_output_dir(out, force=True)
    release_outputs()
    assert _listing(elsewhere) == []
    assert (out / ".derod.lock").is_symlink()


def test_a_rerun_replaces_derods_own_results_only(tmp_path: Path) -> None:
    """What derod wrote (its manifest lists it) is replaced by a rerun without --force; stale
    files of the earlier run are removed; a file derod did not write is refused, and kept."""
    out = tmp_path / "run"
    prepare_output_dir(out)
    atomic_write_text(out / "report.json", "{}")
    (out / "sub").mkdir()
    atomic_write_text(out / "sub" / "frame.vtu", "x")
    release_outputs()
    assert _listing(out) == sorted([MANIFEST_NAME, "report.json", "sub"])
    prepare_output_dir(out)  # the rerun: no --force needed
    assert _listing(out) == []  # the earlier results are gone, not mixed with the new ones
    atomic_write_text(out / "report.json", "{}")
    release_outputs()
    (out / "notes.txt").write_text("mine")
    with pytest.raises(DerodError, match=r"holds 'notes\.txt', which derod did not write"):
        prepare_output_dir(out)
    prepare_output_dir(out, force=True)  # kept, derod's replaced
    release_outputs()
    assert _listing(out) == ["notes.txt"]
    # an input of the run (a --start state in the folder) is never removed
    prepare_output_dir(out, force=True)
    atomic_write_text(out / "state.npz", "s")
    release_outputs()
    prepare_output_dir(out, force=True, inputs=(out / "state.npz",))
    release_outputs()
    assert "state.npz" in _listing(out)


def test_the_same_command_twice_replaces_its_results(tmp_path: Path) -> None:
    """Issue 30 item 4: the README's main command run a second time exited 2 "not empty"."""
    from derod.cli.main import main

    out = tmp_path / "res"
    args = ["relax", "cantilever", "--edges", "12", "--out", str(out), "--quiet"]
    assert main(args) == 0
    first = _listing(out)
    assert main(args) == 0
    assert _listing(out) == first


@pytest.mark.parametrize("length", [240, 250, 255])
def test_a_long_legal_file_name_is_written(tmp_path: Path, length: int) -> None:
    """Issue 26 item 10: names of 236-255 characters failed (the temporary name is 18-20
    characters longer)."""
    target = tmp_path / ("r" * (length - 4) + ".vtu")
    atomic_write_text(target, "x")
    assert _listing(tmp_path) == [target.name] and target.read_text() == "x"
