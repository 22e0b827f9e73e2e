"""Relaxation methods: ``newton`` (any equilibrium), ``minimize`` (local minima),
``dynamics`` (damped implicit-Euler dynamics)."""

from derod.solvers.dynamics import dynamics
from derod.solvers.minimize import minimize
from derod.solvers.newton import newton
from derod.solvers.result import MESSAGES, RelaxResult, Status

METHODS = {"newton": newton, "minimize": minimize, "dynamics": dynamics}

__all__ = ["METHODS", "MESSAGES", "RelaxResult", "Status", "dynamics", "minimize", "newton"]
