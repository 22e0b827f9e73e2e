"""derod: Numba-accelerated discrete elastic rods with exact Hessians, and the Lancret helix.

The names users call are re-exported here; the rest lives in modules whose names say what
they hold (rod, boundary, energy, solvers, lancret, discretize, compare, stability, study,
export, scene, state, cli).
"""

from __future__ import annotations

__version__ = "0.1.0"

from derod.boundary import Boundary, End
from derod.compare import compare
from derod.discretize import perturb, rod_on_helix
from derod.errors import DerodError, DerodWarning, ExpressionError, SceneError
from derod.lancret import LancretHelix, straight_rod_M3
from derod.problem_setup import setup
from derod.rod import Rod
from derod.scene import load_scene
from derod.solve import relax
from derod.solvers import RelaxResult, Status
from derod.stability import spectrum

__all__ = [
    "Boundary", "DerodError", "DerodWarning", "End", "ExpressionError", "LancretHelix",
    "RelaxResult", "Rod", "SceneError", "Status", "__version__", "compare", "load_scene",
    "perturb", "relax", "rod_on_helix", "setup", "spectrum", "straight_rod_M3",
]
