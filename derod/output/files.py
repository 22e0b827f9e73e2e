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
import secrets
import stat
from collections.abc import Callable, Mapping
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


def _create_temp(path: Path) -> Path:
    """Create an empty, new temporary file next to ``path`` that keeps its final suffix.

    The name is ``.<name>.tmp-<random><suffix>`` (e.g. ``.rod.vtu.tmp-1a2b3c4d.vtu``) so that
    libraries choosing a format from the suffix (meshio, matplotlib) see the right one. The file is
    created with ``O_EXCL`` and mode ``0o666`` filtered by the process umask, i.e. the permissions
    an ordinary ``open(path, "w")`` would give the final file.
    """
    for _ in range(_TMP_ATTEMPTS):
        tmp = path.with_name(f".{path.name}.tmp-{secrets.token_hex(4)}{path.suffix}")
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
    tmp = _create_temp(target)
    try:
        write(tmp)
        _fsync_file(tmp)
        os.replace(tmp, target)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    _fsync_dir(target.parent)
    return target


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


#: a run holds an exclusive lock on this file in its output directory while it writes there,
#: so two runs cannot share one directory; the kernel drops the lock if the process dies
LOCK_NAME = ".derod.lock"
#: output directories this process holds (path -> open lock descriptor); see release_outputs
_HELD: dict[Path, int] = {}


def _lock(out: Path, name: str) -> None:
    import fcntl

    lock = out / LOCK_NAME
    fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o600)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        raise DerodError(f"output directory '{name}' is in use by another derod run "
                         "(choose another --out)") from None
    _HELD[out.resolve()] = fd


def release_outputs() -> None:
    """Give up the output directories this process locked (the CLI calls it at the end)."""
    for out, fd in list(_HELD.items()):
        with contextlib.suppress(OSError):
            (out / LOCK_NAME).unlink()
        with contextlib.suppress(OSError):
            os.close(fd)
        _HELD.pop(out, None)


def prepare_output_dir(path: str | os.PathLike[str], force: bool = False) -> Path:
    """Check and create the output directory of a command; call it before any computation.

    The directory must not exist yet or be empty, unless ``force`` is true (then existing files
    are kept and those derod writes are overwritten; nothing is deleted). It is created with its
    parents, and checked to be writable by creating and removing a probe file.

    Raises :class:`~derod.errors.DerodError` with a one-line message naming the directory, e.g.
    ``output directory 'results/x' is not empty (use --force to overwrite)``. Returns the path.
    """
    out = Path(path)
    name = os.fspath(path)
    if os.path.lexists(out) and not out.is_dir():
        raise DerodError(f"output directory '{name}' is a file, not a directory")
    if out.is_dir():
        try:
            not_empty = any(p.name != LOCK_NAME for p in out.iterdir())
        except OSError as exc:
            raise DerodError(
                f"output directory '{name}' cannot be read: {exc.strerror or exc}"
            ) from exc
        if not_empty and not force:
            raise DerodError(f"output directory '{name}' is not empty (use --force to overwrite)")
    else:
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
    probe = out / f".derod-write-probe-{secrets.token_hex(4)}"
    try:
        fd = os.open(probe, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
        try:
            os.write(fd, b"derod")
        finally:
            os.close(fd)
        probe.unlink()
    except OSError as exc:
        try:
            probe.unlink(missing_ok=True)
        except OSError:
            pass
        raise DerodError(
            f"output directory '{name}' is not writable: {exc.strerror or exc}"
        ) from exc
    if out.resolve() not in _HELD:
        _lock(out, name)
    return out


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
