"""The project-wide JIT decorator.

Every kernel uses :func:`jit`. Set ``DEROD_DISABLE_JIT=1`` to run the kernels as plain
Python (debugging, coverage); the tests can run both ways.
"""

from __future__ import annotations

import os

import numba

DISABLED = os.environ.get("DEROD_DISABLE_JIT", "0") not in ("", "0", "false", "False")


def jit(fn=None, **kwargs):
    """``numba.njit(cache=True, error_model="numpy")`` unless JIT is disabled."""
    options = {"cache": True, "error_model": "numpy", "fastmath": False}
    options.update(kwargs)

    def wrap(f):
        if DISABLED:
            return f
        return numba.njit(**options)(f)

    if fn is None:
        return wrap
    return wrap(fn)
