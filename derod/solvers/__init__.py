"""Relaxation methods: ``newton`` (any equilibrium), ``minimize`` (local minima),
``dynamics`` (damped implicit-Euler dynamics)."""

from derod.solvers.base import MESSAGES, RelaxResult, Status
from derod.solvers.dynamics import dynamics
from derod.solvers.minimize import minimize
from derod.solvers.newton import newton

METHODS = {"newton": newton, "minimize": minimize, "dynamics": dynamics}

__all__ = ["METHODS", "MESSAGES", "RelaxResult", "Status", "dynamics", "minimize", "newton"]
