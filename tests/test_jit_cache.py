"""The stale-cache guard of derod.kernels.jit touches derod's own Numba cache entries only.

The guard runs in a subprocess that loads ``kernels/jit.py`` by path with its own
``NUMBA_CACHE_DIR``, so neither this process's Numba configuration nor derod's compiled kernels
are disturbed (and nothing is compiled).
"""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
from pathlib import Path

import derod.kernels.jit as kjit

JIT_PY = Path(kjit.__file__).resolve()

GUARD = """
import importlib.util, json, sys
spec = importlib.util.spec_from_file_location("derod_jit_probe", sys.argv[1])
mod = importlib.util.module_from_spec(spec)
spec.loader.exec_module(mod)  # runs the guard once on import
d = mod.kernel_cache_dir()
print(json.dumps({"dir": str(d), "again": mod.invalidate_stale_cache()}))
"""


def _run_guard(cache_root: Path) -> dict:
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache_root))
    env.pop("DEROD_DISABLE_JIT", None)
    out = subprocess.run([sys.executable, "-c", GUARD, str(JIT_PY)], env=env, check=True,
                         capture_output=True, text=True, timeout=120)
    return json.loads(out.stdout.strip().splitlines()[-1])


def _touch(path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(b"fake")
    return path


def test_guard_leaves_foreign_kernels_dirs_alone(tmp_path):
    """Other projects' directories named ``kernels`` (and files named like derod's modules in
    them) survive; derod's own stale entries go; the marker makes a second call a no-op."""
    src_dir = str(JIT_PY.parent)
    own = tmp_path / f"{JIT_PY.parent.name}_{hashlib.sha1(src_dir.encode()).hexdigest()}"
    foreign = [
        _touch(tmp_path / "kernels" / "bend_twist._edge_terms-40.py311.nbi"),
        _touch(tmp_path / "kernels" / "assemble.assemble-50.py311.nbc"),
        _touch(tmp_path / "other" / "kernels" / "frames.transport-22.py311.nbi"),
        _touch(tmp_path / "kernels_0123abcd" / "stretch.stretch_energy_local-11.py311.nbi"),
    ]
    stale = [
        _touch(own / "bend_twist._edge_terms-40.py311.nbi"),
        _touch(own / "assemble.assemble-50.py311.nbc"),
    ]
    res = _run_guard(tmp_path)
    assert Path(res["dir"]) == own
    assert all(f.exists() for f in foreign)
    assert not any(f.exists() for f in stale)
    assert (own / kjit.MARKER_NAME).read_text() == kjit._fingerprint()
    assert res["again"] is False  # fingerprint matches: nothing dropped


def test_guard_writes_marker_in_fresh_cache(tmp_path):
    """A fresh checkout: the cache directory does not exist yet. The guard creates it with the
    marker, so the second process keeps the first one's compiled kernels."""
    res = _run_guard(tmp_path / "fresh")
    own = Path(res["dir"])
    assert (own / kjit.MARKER_NAME).exists()
    compiled = _touch(own / "assemble.assemble-50.py311.nbi")  # as if the first run compiled
    res2 = _run_guard(tmp_path / "fresh")
    assert res2["again"] is False
    assert compiled.exists()
