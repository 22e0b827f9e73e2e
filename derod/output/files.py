"""Atomic file writing and the output-directory rule.

Every file derod writes goes through :func:`atomic_write`: the content is written to a temporary
file in the same directory, flushed to disk, then renamed over the target with :func:`os.replace`.
A reader therefore sees either the old file or the complete new one, never a partial file, and a
failed write leaves no debris behind.

Every command that writes files calls :func:`prepare_output_dir` *before* any computation, so a
bad output directory is reported at once instead of after a long run.
"""

from __future__ import annotations

import contextlib
import errno
import json
import math
import os
import re
import secrets
import stat
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from derod.errors import DerodError

__all__ = [
    "atomic_write",
    "atomic_write_text",
    "atomic_write_json",
    "atomic_savez",
    "to_jsonable",
    "prepare_output_dir",
    "open_regular_file",
]

_TMP_ATTEMPTS = 100
#: the longest file name (bytes) of the usual file systems (ext4, xfs, btrfs, tmpfs)
_NAME_MAX = 255


def _create_temp(path: Path) -> Path:
    """Create an empty, new temporary file next to ``path`` that keeps its final suffix.

    The name is ``.<name>.tmp-<random><suffix>`` (e.g. ``.rod.vtu.tmp-1a2b3c4d.vtu``) so that
    libraries choosing a format from the suffix (meshio, matplotlib) see the right one. The file is
    created with ``O_EXCL`` and mode ``0o666`` filtered by the process umask, i.e. the permissions
    an ordinary ``open(path, "w")`` would give the final file. A name so long that the
    temporary one would pass the file-name limit (255 bytes) has its copy in the temporary name
    shortened (a legal 255-character target failed).
    """
    name = path.name
    room = _NAME_MAX - len(f"..tmp-00000000{path.suffix}".encode())
    while len(name.encode("utf-8", "surrogateescape")) > room and name:
        name = name[:-1]
    for _ in range(_TMP_ATTEMPTS):
        tmp = path.with_name(f".{name}.tmp-{secrets.token_hex(4)}{path.suffix}")
        try:
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
        except FileExistsError:
            continue
        os.close(fd)
        return tmp
    raise FileExistsError(f"could not create a temporary file next to '{path}'")


def _fsync_file(path: Path) -> None:
    """Flush the data of the file at ``path`` to disk."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _fsync_dir(path: Path) -> None:
    """Best-effort flush of a directory entry (the rename) to disk; ignored where unsupported."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def atomic_write(path: str | os.PathLike[str], write: Callable[[Path], None]) -> Path:
    """Write a file atomically.

    ``write(tmp)`` is called with the path of a new, empty temporary file in the same directory as
    ``path`` whose name ends with the same suffix (``.rod.vtu.tmp-XXXXXXXX.vtu`` for
    ``rod.vtu``); it must write the complete content to that path (it may truncate or replace the
    file). The temporary file is then fsynced and moved over ``path`` with :func:`os.replace`.

    On any exception (including ``KeyboardInterrupt``) the temporary file is removed, ``path`` is
    left as it was (absent, or with its old content) and the exception is re-raised.

    The parent directory must exist. Returns ``path`` as a :class:`~pathlib.Path`.
    """
    target = Path(path)
    try:
        _record(target)
        tmp = _create_temp(target)
    except OSError as exc:
        raise _naming(exc, target) from exc
    try:
        write(tmp)
        _fsync_file(tmp)
        os.replace(tmp, target)
    except BaseException as exc:
        tmp.unlink(missing_ok=True)
        if isinstance(exc, OSError) and exc.errno is not None:
            raise _naming(exc, target) from exc
        raise
    _fsync_dir(target.parent)
    return target


def _naming(exc: OSError, target: Path) -> OSError:
    """``exc`` (disk full, file too large, …) as the same OSError naming the file that could
    not be written: "[Errno 28] cannot write 'out/rod.vtu': No space left on device"."""
    reason = exc.strerror or str(exc)
    if f"'{target}'" in reason:
        return exc
    return type(exc)(exc.errno, f"cannot write '{target}': {reason}")


def atomic_write_text(path: str | os.PathLike[str], text: str, encoding: str = "utf-8") -> Path:
    """Atomically write ``text`` to ``path`` (UTF-8 by default, newlines written as given)."""
    return atomic_write(path, lambda tmp: tmp.write_text(text, encoding=encoding, newline=""))


def to_jsonable(obj: Any) -> Any:
    """Convert ``obj`` to plain JSON types.

    numpy arrays become (nested) lists, numpy scalars Python scalars, tuples lists, paths strings,
    and non-finite floats (NaN, ±inf) ``None``. Mapping keys must be strings (numpy/int keys are
    converted with ``str``). Anything else is returned unchanged (``json.dumps`` then rejects it).
    """
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, np.generic):
        return to_jsonable(obj.item())
    if isinstance(obj, bool) or obj is None or isinstance(obj, (int, str)):
        return obj
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, Mapping):
        return {
            (k if isinstance(k, str) else str(to_jsonable(k))): to_jsonable(v)
            for k, v in obj.items()
        }
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, os.PathLike):
        return os.fspath(obj)
    return obj


def atomic_write_json(path: str | os.PathLike[str], obj: Any) -> Path:
    """Atomically write ``obj`` as JSON (indent 2, trailing newline).

    The object is first passed through :func:`to_jsonable` (NaN/inf → ``null``, numpy → Python),
    then serialized with ``allow_nan=False``, so the output is strict JSON.
    """
    text = json.dumps(to_jsonable(obj), indent=2, allow_nan=False) + "\n"
    return atomic_write_text(path, text)


def atomic_savez(path: str | os.PathLike[str], **arrays: ArrayLike) -> Path:
    """Atomically write ``arrays`` to an uncompressed ``.npz`` archive at exactly ``path``.

    Unlike :func:`numpy.savez` given a file name, no ``.npz`` suffix is appended: the archive is
    written through an open file object, so the file is at ``path`` whatever its suffix. Load it
    with :func:`numpy.load`.
    """

    def write(tmp: Path) -> None:
        with open(tmp, "wb") as fh:
            np.savez(fh, **arrays)

    return atomic_write(path, write)


def _first_existing_ancestor(path: Path) -> Path | None:
    """The nearest ancestor of ``path`` (excluding itself) that exists, or ``None``."""
    for parent in path.parents:
        if os.path.lexists(parent):
            return parent
    return None


#: the record of what derod wrote in an output directory: a header line, then one path per
#: line (relative to the directory, '/'-separated), appended before each file is first written.
#: A rerun recognizes its earlier results by it (see prepare_output_dir)
MANIFEST_NAME = ".derod-outputs"
_MANIFEST_HEADER = "derod outputs 1"
#: what a SIGKILL can leave of derod's own writing: temporary files and write probes
_DEBRIS = re.compile(r"^\.(?P<name>.+)\.tmp-[0-9a-f]{8}.*$|^\.derod-write-probe-[0-9a-f]{8}$")


@dataclass
class _Held:
    """An output directory this process holds: its open descriptor (which carries the flock)
    and the paths already entered in its manifest."""

    fd: int
    recorded: set[str] = field(default_factory=set)


#: output directories this process holds (resolved path -> _Held); see release_outputs
_HELD: dict[Path, _Held] = {}


def _lock(out: Path, name: str) -> int:
    """An open descriptor of the directory ``out`` carrying an exclusive flock.

    The lock is on the directory itself, not on a file in it: nothing is ever created or
    unlinked for it, so no process can hold a lock on an orphaned inode while another takes a
    fresh one (the earlier lock file was unlinked on release, which made that possible), and
    nothing in the directory can redirect it. The kernel drops the lock when the process dies.
    """
    import fcntl

    try:
        fd = os.open(out, os.O_RDONLY | os.O_DIRECTORY | os.O_CLOEXEC)
    except OSError as exc:
        raise DerodError(f"output directory '{name}' cannot be opened: {exc.strerror or exc}"
                         ) from exc
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError as exc:
        os.close(fd)
        if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN):
            raise DerodError(f"output directory '{name}' is in use by another derod run "
                             "(choose another --out)") from None
        raise DerodError(f"output directory '{name}' cannot be locked: {exc.strerror or exc}"
                         ) from exc
    return fd


def release_outputs() -> None:
    """Give up the output directories this process locked (the CLI calls it at the end).

    Only the descriptors are closed (which drops the locks); nothing is unlinked."""
    for out, held in list(_HELD.items()):
        with contextlib.suppress(OSError):
            os.close(held.fd)
        _HELD.pop(out, None)


def _read_manifest(fd: int) -> list[str] | None:
    """The paths of the manifest in the directory open as ``fd``, or None if it has none (or
    the entry is not a regular file, or not derod's)."""
    try:
        mfd = os.open(MANIFEST_NAME, os.O_RDONLY | os.O_NOFOLLOW | getattr(os, "O_NONBLOCK", 0),
                      dir_fd=fd)
    except OSError:
        return None
    try:
        st = os.fstat(mfd)
        if not stat.S_ISREG(st.st_mode) or st.st_size > 64 * 2**20:
            return None
        with os.fdopen(os.dup(mfd), "rb") as fh:
            text = fh.read().decode("utf-8", "replace")
    finally:
        os.close(mfd)
    lines = text.split("\n")
    if not lines or lines[0] != _MANIFEST_HEADER:
        return None
    # a torn last line (a kill while appending) is dropped; no absolute or '..' paths
    paths = [p for p in lines[1:-1] if p and not p.startswith("/") and
             ".." not in p.split("/") and "\0" not in p]
    return paths


def _scan(fd: int, own: set[str], prefix: str = "") -> tuple[list[str], list[str], list[str]]:
    """(derod's files, derod's subdirectories, foreign entries) of the directory open as
    ``fd``; a subdirectory is derod's if the manifest names a file in it, and then is
    scanned too. Symbolic links are never followed."""
    mine, dirs, foreign = [], [], []
    own_dirs = {p.rsplit("/", 1)[0] for p in own if "/" in p}
    own_dirs |= {d.rsplit("/", i)[0] for d in list(own_dirs) for i in range(1, d.count("/") + 1)}
    for entry in sorted(os.listdir(fd)):
        rel = prefix + entry
        if not prefix and entry == MANIFEST_NAME:
            continue
        try:
            st = os.stat(entry, dir_fd=fd, follow_symlinks=False)
        except FileNotFoundError:
            continue
        m = _DEBRIS.match(entry)
        if stat.S_ISDIR(st.st_mode):
            if rel not in own_dirs:
                foreign.append(rel)
                continue
            sub = os.open(entry, os.O_RDONLY | os.O_DIRECTORY | os.O_NOFOLLOW, dir_fd=fd)
            try:
                a, b, c = _scan(sub, own, rel + "/")
            finally:
                os.close(sub)
            mine += a
            dirs += [*b, rel]
            foreign += c
        elif rel in own or (m is not None and (m.group("name") is None or any(
                p.startswith(prefix + m.group("name")) for p in own))):
            mine.append(rel)
        else:
            foreign.append(rel)
    return mine, dirs, foreign


def _replace_earlier(fd: int, name: str, force: bool, keep: set[str]) -> None:
    """Check what the directory open as ``fd`` holds, and remove derod's earlier results.

    Derod's own files are those its manifest lists (and the temporary files of those). Any
    other entry makes the directory "not empty" unless ``force`` (then it is kept). The earlier
    results are removed (never following a link; the files in ``keep``, inputs of this run,
    are kept), so a rerun does not leave another run's files next to its own."""
    own = _read_manifest(fd)
    try:
        mine, dirs, foreign = _scan(fd, set(own or ()))
    except OSError as exc:
        raise DerodError(f"output directory '{name}' cannot be read: {exc.strerror or exc}"
                         ) from exc
    if own is None and _manifest_entry_exists(fd):
        foreign.insert(0, MANIFEST_NAME)
    if foreign and not force:
        shown = ", ".join(f"'{f}'" for f in foreign[:3]) + (" …" if len(foreign) > 3 else "")
        raise DerodError(f"output directory '{name}' is not empty: it holds {shown}, which "
                         "derod did not write (use --force to overwrite)")
    if own is None:
        return
    try:
        for rel in mine:
            if rel not in keep:
                os.unlink(rel, dir_fd=fd)
        for rel in dirs:  # deepest first (_scan lists a directory after its contents)
            with contextlib.suppress(OSError):  # not empty: holds a kept or foreign file
                os.rmdir(rel, dir_fd=fd)
        if not keep.intersection(mine):
            os.unlink(MANIFEST_NAME, dir_fd=fd)
    except OSError as exc:
        raise DerodError(f"output directory '{name}': cannot remove the earlier results of "
                         f"derod: {exc.strerror or exc}") from exc


def _manifest_entry_exists(fd: int) -> bool:
    try:
        os.stat(MANIFEST_NAME, dir_fd=fd, follow_symlinks=False)
    except OSError:
        return False
    return True


def _record(target: Path) -> None:
    """Enter ``target`` in the manifest of the held output directory it lies in (if any)."""
    if not _HELD:
        return
    parent = target.parent.resolve()
    for base in (parent, *parent.parents):
        held = _HELD.get(base)
        if held is not None:
            break
    else:
        return
    rel = (parent / target.name).relative_to(base).as_posix()
    if rel in held.recorded or "\n" in rel:
        return
    fd = os.open(MANIFEST_NAME, os.O_WRONLY | os.O_APPEND | os.O_CREAT | os.O_NOFOLLOW, 0o666,
                 dir_fd=held.fd)
    try:
        line = rel + "\n"
        if os.fstat(fd).st_size == 0:
            line = _MANIFEST_HEADER + "\n" + line
        os.write(fd, line.encode("utf-8", "surrogateescape"))
        os.fsync(fd)
    finally:
        os.close(fd)
    held.recorded.add(rel)


def prepare_output_dir(path: str | os.PathLike[str], force: bool = False,
                       inputs: tuple[str | os.PathLike[str] | None, ...] = ()) -> Path:
    """Check, create and lock the output directory of a command; call it before any
    computation.

    The directory is created with its parents if needed, then locked (an exclusive flock on the
    directory itself, held until :func:`release_outputs` or the end of the process; a second
    run on it is refused). It must then be empty or hold only derod's own earlier results
    (the files its manifest ``.derod-outputs`` lists): those are removed, so rerunning a
    command replaces its results. Any other entry is refused unless ``force`` (then it is
    kept, and the files derod writes are overwritten). ``inputs``: files this run reads that
    may lie in the directory (a ``--start`` state); they are not removed. Finally the directory
    is checked to be writable by creating and removing a probe file.

    Raises :class:`~derod.errors.DerodError` with a one-line message naming the directory, e.g.
    ``output directory 'results/x' is not empty: it holds 'notes.txt', which derod did not write
    (use --force to overwrite)``. Returns the path.
    """
    out = Path(path)
    name = os.fspath(path)
    if os.path.lexists(out) and not out.is_dir():
        raise DerodError(f"output directory '{name}' is a file, not a directory")
    if not out.is_dir():
        ancestor = _first_existing_ancestor(out)
        if ancestor is not None and not ancestor.is_dir():
            raise DerodError(
                f"output directory '{name}' cannot be created: "
                f"'{os.fspath(ancestor)}' is a file, not a directory"
            )
        try:
            out.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise DerodError(
                f"output directory '{name}' cannot be created: {exc.strerror or exc}"
            ) from exc
    key = out.resolve()
    if key in _HELD:
        return out
    fd = _lock(out, name)
    try:
        keep = set()
        for p in inputs:
            if p is not None:
                with contextlib.suppress(ValueError, OSError):
                    keep.add(Path(p).resolve().relative_to(key).as_posix())
        _replace_earlier(fd, name, force, keep)
        _probe(fd, name)
    except BaseException:
        os.close(fd)
        raise
    _HELD[key] = _Held(fd)
    return out


def _probe(fd: int, name: str) -> None:
    probe = f".derod-write-probe-{secrets.token_hex(4)}"
    try:
        pfd = os.open(probe, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW, 0o600,
                      dir_fd=fd)
        try:
            os.write(pfd, b"derod")
        finally:
            os.close(pfd)
        os.unlink(probe, dir_fd=fd)
    except OSError as exc:
        with contextlib.suppress(OSError):
            os.unlink(probe, dir_fd=fd)
        raise DerodError(
            f"output directory '{name}' is not writable: {exc.strerror or exc}"
        ) from exc


def open_regular_file(path: str | os.PathLike[str], what: str = "file"):
    """Open ``path`` for binary reading if it is a regular file; DerodError otherwise.

    A missing file, a directory, a symbolic-link loop, a FIFO, socket or device each get a
    one-line message naming ``what`` and the path. The file is opened non-blocking and checked
    again on the open descriptor, so a FIFO swapped in after the check cannot block the read.
    Returns a binary file object (the caller closes it).
    """
    name = os.fspath(path)
    try:
        st = os.stat(name)
    except FileNotFoundError:
        raise DerodError(f"cannot read {what} '{name}': it does not exist") from None
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            raise DerodError(f"cannot read {what} '{name}': it is a loop of symbolic links"
                             ) from None
        raise DerodError(f"cannot read {what} '{name}': {exc.strerror or exc}") from None
    _require_regular(st, what, name)
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_BINARY", 0)
    try:
        fd = os.open(name, flags)
    except OSError as exc:
        raise DerodError(f"cannot read {what} '{name}': {exc.strerror or exc}") from None
    try:
        _require_regular(os.fstat(fd), what, name)
    except BaseException:
        os.close(fd)
        raise
    return os.fdopen(fd, "rb")


def _require_regular(st: os.stat_result, what: str, name: str) -> None:
    if stat.S_ISREG(st.st_mode):
        return
    if stat.S_ISDIR(st.st_mode):
        raise DerodError(f"cannot read {what} '{name}': it is a directory, not a file")
    kind = ("a FIFO (named pipe)" if stat.S_ISFIFO(st.st_mode) else
            "a socket" if stat.S_ISSOCK(st.st_mode) else "a device")
    raise DerodError(f"cannot read {what} '{name}': it is {kind}, not a regular file")
