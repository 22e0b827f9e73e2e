"""The project-wide JIT decorator.

Every kernel uses :func:`jit`. Set ``DEROD_DISABLE_JIT=1`` to run the kernels as plain
Python (debugging, coverage); the tests can run both ways.

Numba's on-disk cache checks only the source file of each cached function, not the files of
the kernels it calls, so an edited ``bend_twist.py`` could leave a stale compiled
``assemble`` behind. On import we therefore fingerprint all kernel sources (and the numba
version) and drop the cached kernels when the fingerprint changed.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import numba

DISABLED = os.environ.get("DEROD_DISABLE_JIT", "0") not in ("", "0", "false", "False")

_HERE = Path(__file__).resolve().parent


def _fingerprint() -> str:
    h = hashlib.sha256(numba.__version__.encode())
    for src in sorted(_HERE.glob("*.py")):
        h.update(src.name.encode())
        h.update(src.read_bytes())
    return h.hexdigest()


def _cache_dirs() -> list[Path]:
    dirs = [_HERE / "__pycache__"]
    user = os.environ.get("NUMBA_CACHE_DIR")
    if user:
        root = Path(user)
        dirs += [p for p in root.rglob("*") if p.is_dir() and p.name == _HERE.name]
    return dirs


def invalidate_stale_cache() -> None:
    """Remove cached kernels compiled from other sources than the present ones."""
    stamp = _fingerprint()
    for d in _cache_dirs():
        marker = d / "derod-kernels.fingerprint"
        try:
            if marker.exists() and marker.read_text() == stamp:
                continue
            modules = {p.stem for p in _HERE.glob("*.py")}
            for f in list(d.glob("*.nbi")) + list(d.glob("*.nbc")):
                if f.name.split(".", 1)[0] in modules:
                    f.unlink(missing_ok=True)
            if d.exists():
                tmp = marker.with_suffix(f".{os.getpid()}.tmp")
                tmp.write_text(stamp)
                os.replace(tmp, marker)
        except OSError:  # read-only install, concurrent workers: numba recompiles as needed
            continue


if not DISABLED:
    invalidate_stale_cache()


def jit(fn=None, **kwargs):
    """``numba.njit(cache=True, error_model="numpy")`` unless JIT is disabled."""
    # fastmath without nnan/ninf: NaN and inf checks keep working
    options = {"cache": True, "error_model": "numpy",
               "fastmath": {"contract", "reassoc", "arcp", "nsz"}}
    options.update(kwargs)

    def wrap(f):
        if DISABLED:
            return f
        return numba.njit(**options)(f)

    if fn is None:
        return wrap
    return wrap(fn)
