"""The JSON Lines results file: appended, fsynced, locked, resumable by case_id."""

from __future__ import annotations

import json
import os
import re
from collections.abc import Iterable, Mapping
from pathlib import Path

from derod.errors import DerodError
from derod.output.files import atomic_write, to_jsonable

# --------------------------------------------------------------------------------------------
# the results file


def read_results(path: str | os.PathLike[str]) -> tuple[list[dict], bool]:
    """(records, whether a truncated last line was found) of a JSON Lines results file.

    A last line without its newline that is not a complete JSON object (a killed writer) is
    ignored; any other line that is not a JSON object raises :class:`DerodError`.
    """
    path = Path(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        return [], False
    lines = data.split(b"\n")
    tail = lines.pop()  # b"" when the file ends with a newline
    records = []
    for i, line in enumerate(lines, 1):
        if not line.strip():
            continue
        rec = _parse_line(line)
        if rec is None:
            raise DerodError(f"results file '{path}': line {i} is not a JSON record (remove "
                             "or fix that line)")
        records.append(rec)
    truncated = False
    if tail.strip():
        rec = _parse_line(tail)
        if rec is None:
            truncated = True
        else:
            records.append(rec)
            truncated = True  # complete but without its newline: rewritten with one
    return records, truncated


def _parse_line(line: bytes) -> dict | None:
    try:
        rec = json.loads(line.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError):
        return None
    return rec if isinstance(rec, dict) and "case_id" in rec else None


def _dumps(rec: Mapping) -> str:
    return json.dumps(to_jsonable(rec), allow_nan=False)


class ResultsWriter:
    """Appends records to a JSON Lines file (one line each, flushed and fsynced), holding an
    exclusive lock on it so two sweeps never write the same file at once."""

    def __init__(self, path: Path) -> None:
        self.path = path
        path.parent.mkdir(parents=True, exist_ok=True)
        self.fh = self._open_locked()
        try:
            records, truncated = read_results(path)
            if truncated:  # rewrite without the broken tail (the rest verbatim), then append
                data = path.read_bytes()
                head, _, tail = data.rpartition(b"\n")
                keep = head + b"\n" if head else b""
                if _parse_line(tail) is not None:
                    keep += tail + b"\n"
                atomic_write(path, lambda tmp: tmp.write_bytes(keep))
                self.fh.close()
                self.fh = self._open_locked()
        except BaseException:
            self.fh.close()
            raise
        self.records = records
        self.repaired = truncated

    def _open_locked(self):
        fh = open(self.path, "a", encoding="utf-8")  # noqa: SIM115 - closed in close()
        try:
            import fcntl
        except ImportError:  # pragma: no cover - not POSIX
            return fh
        try:
            fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            fh.close()
            raise DerodError(f"results file '{self.path}' is in use by another derod sweep"
                             ) from None
        return fh

    def append(self, rec: Mapping) -> None:
        self.fh.write(_dumps(rec) + "\n")
        self.fh.flush()
        os.fsync(self.fh.fileno())

    def close(self) -> None:
        self.fh.close()


def latest_records(records: Iterable[dict]) -> dict[str, dict]:
    """case_id -> the last record of that case."""
    out: dict[str, dict] = {}
    for r in records:
        out[r["case_id"]] = r
    return out




# --------------------------------------------------------------------------------------------
# per-case mesh folders

_SAFE = re.compile(r"[^A-Za-z0-9._+=-]")
MAX_FOLDER = 100


def mesh_folder(params: Mapping, case_id: str) -> str:
    """The folder name of a case's meshes, from its parameters: ``rod.length=10.0_lancret.M3=0.05``
    (floats exactly, by ``repr``). Only ``A-Z a-z 0-9 . _ + = -`` are kept (no path separators,
    no leading dot); where a character had to be replaced, the name was cut at
    :data:`MAX_FOLDER` characters, or there are no parameters, ``_`` and the first 12 characters
    of the case_id are appended, so two cases never share a folder."""
    parts = []
    for key, value in params.items():
        if isinstance(value, bool) or not isinstance(value, (int, float, str)):
            text = json.dumps(to_jsonable(value), separators=(",", ":"))
        else:
            text = repr(value) if isinstance(value, float) else str(value)
        parts.append(f"{key}={text}")
    label = "_".join(parts)
    safe = _SAFE.sub("-", label).lstrip(".")
    lossy = safe != label or len(safe) > MAX_FOLDER or not safe
    safe = safe[:MAX_FOLDER]
    return f"{safe}_{case_id[:12]}" if lossy and safe else (safe or f"case_{case_id[:12]}")
