"""Relaxation methods: ``newton`` (any equilibrium), ``minimize`` (local minima),
``dynamics`` (damped implicit-Euler dynamics); :func:`derod.solvers.relax.relax` runs one by
name."""

from typing import TYPE_CHECKING

from derod.solvers.result import MESSAGES, RelaxResult, Status

if TYPE_CHECKING:
    from derod.solvers.dynamics import dynamics
    from derod.solvers.minimize import minimize
    from derod.solvers.newton import newton

_METHODS = {"dynamics": "derod.solvers.dynamics", "minimize": "derod.solvers.minimize",
            "newton": "derod.solvers.newton"}


def __getattr__(name: str):
    # the methods are imported on first use (they load the Numba kernels)
    if name not in _METHODS:
        raise AttributeError(f"module 'derod.solvers' has no attribute {name!r}")
    from importlib import import_module

    return getattr(import_module(_METHODS[name]), name)


__all__ = ["MESSAGES", "RelaxResult", "Status", "dynamics", "minimize", "newton"]
