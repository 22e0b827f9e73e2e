"""The project-wide JIT decorator.

Every kernel uses :func:`jit`. Set ``DEROD_DISABLE_JIT=1`` to run the kernels as plain
Python (debugging, coverage); the tests can run both ways.

Numba's on-disk cache checks only the source file of each cached function, not the files of
the kernels it calls, so an edited ``bend_twist.py`` could leave a stale compiled
``assemble`` behind. On import we therefore fingerprint all kernel sources (and the numba
version) and drop the cached kernels when the fingerprint changed. Only derod's own cache
directory is touched: the one Numba itself picks for the files of this package (see
:func:`kernel_cache_dir`), never other directories under ``NUMBA_CACHE_DIR``.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import numba

DISABLED = os.environ.get("DEROD_DISABLE_JIT", "0") not in ("", "0", "false", "False")

_HERE = Path(__file__).resolve().parent
MARKER_NAME = "derod-kernels.fingerprint"


def _fingerprint() -> str:
    h = hashlib.sha256(numba.__version__.encode())
    for src in sorted(_HERE.glob("*.py")):
        h.update(src.name.encode())
        h.update(src.read_bytes())
    return h.hexdigest()


def _probe() -> None:
    """A function of this directory, for asking Numba where it caches our kernels."""


def kernel_cache_dir() -> Path | None:
    """The directory where Numba caches the kernels of this package, created if needed.

    All kernel modules live in one directory, so they share one cache directory; Numba's own
    locator chain decides which (``NUMBA_CACHE_DIR``/``<dir name>_<sha1 of the dir path>``,
    else ``__pycache__`` next to the sources if writable, else the user-wide cache). None if no
    locator accepts the sources (Numba then does not cache either).
    """
    try:
        from numba.core.caching import CompileResultCacheImpl

        return Path(CompileResultCacheImpl(_probe).locator.get_cache_path())
    except (ImportError, AttributeError, RuntimeError, OSError):
        return _fallback_cache_dir()


def _fallback_cache_dir() -> Path | None:
    """Numba ≥ 0.58's rule for a source-file-backed function, written out (private API moved)."""
    user = os.environ.get("NUMBA_CACHE_DIR")
    if user:
        src_dir = os.path.dirname(os.path.abspath(__file__))
        digest = hashlib.sha1(src_dir.encode()).hexdigest()
        return Path(user) / f"{os.path.basename(src_dir)}_{digest}"
    return _HERE / "__pycache__"


def invalidate_stale_cache(cache_dir: Path | None = None) -> bool:
    """Remove cached kernels compiled from other sources than the present ones.

    Looks only in ``cache_dir`` (default :func:`kernel_cache_dir`) and only at the index/data
    files of the kernel modules (``<module>.<qualname>-<line>.py<ver>.nbi/.nbc``). Writes the
    fingerprint marker (creating the directory), so a fresh checkout compiles once. Returns
    True if the cache was dropped.
    """
    d = kernel_cache_dir() if cache_dir is None else Path(cache_dir)
    if d is None:
        return False
    stamp = _fingerprint()
    marker = d / MARKER_NAME
    try:
        if marker.exists() and marker.read_text() == stamp:
            return False
        modules = {p.stem for p in _HERE.glob("*.py")}
        for f in list(d.glob("*.nbi")) + list(d.glob("*.nbc")):
            if f.name.split(".", 1)[0] in modules:
                f.unlink(missing_ok=True)
        d.mkdir(parents=True, exist_ok=True)
        tmp = marker.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(stamp)
        os.replace(tmp, marker)
    except OSError:  # read-only install, concurrent workers: numba recompiles as needed
        pass
    return True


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
