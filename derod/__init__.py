"""derod: Numba-accelerated discrete elastic rods with exact Hessians, and the Lancret helix.

The names users call are re-exported here; the rest lives in modules whose names say what
they hold (rod, boundary, energy, solvers, lancret, discretize, compare, stability, study,
export, scene, state, cli).
"""

from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("derod")  # one owner: pyproject.toml
except PackageNotFoundError:  # running from a source tree that was never installed
    __version__ = "0+unknown"

from derod.analysis.compare import compare
from derod.analysis.spectrum import spectrum
from derod.errors import DerodError, DerodWarning, ExpressionError, SceneError
from derod.model.boundary import Boundary, End
from derod.model.discretize import perturb, rod_on_helix
from derod.model.lancret import LancretHelix, straight_rod_M3
from derod.model.rod import Rod
from derod.scene import load_scene
from derod.scene.setup import setup
from derod.solvers import RelaxResult, Status
from derod.solvers.relax import relax

__all__ = [
    "Boundary", "DerodError", "DerodWarning", "End", "ExpressionError", "LancretHelix",
    "RelaxResult", "Rod", "SceneError", "Status", "__version__", "compare", "load_scene",
    "perturb", "relax", "rod_on_helix", "setup", "spectrum", "straight_rod_M3",
]
