"""derod: Numba-accelerated discrete elastic rods with exact Hessians, and the Lancret helix.

The names users call are re-exported here. The package is layered, each layer importing only
the ones below it: ``cli`` → ``studies``, ``sweep`` → ``scene``, ``output`` → ``analysis`` →
``solvers`` → ``energy`` → ``model`` → ``kernels`` (Numba). See the README's "Architecture".
"""

from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("derod")  # one owner: pyproject.toml
except PackageNotFoundError:  # running from a source tree that was never installed
    __version__ = "0+unknown"

from derod.analysis.compare import compare
from derod.analysis.continuation import continue_branch
from derod.analysis.critical import locate_crossings, sweep
from derod.analysis.spectrum import spectrum
from derod.energy.resultants import internal_resultants
from derod.errors import DerodError, DerodWarning, ExpressionError, SceneError
from derod.model.boundary import Boundary, End, LineLoad
from derod.model.discretize import perturb, rod_on_helix
from derod.model.lancret import LancretHelix, straight_rod_M3
from derod.model.rod import Rod
from derod.output.rod_plot import plot_rod
from derod.output.rod_vtk import write_vtk
from derod.scene import load_scene
from derod.scene.setup import setup
from derod.solvers import RelaxResult, Status
from derod.solvers.callback import Iterate
from derod.solvers.relax import relax

__all__ = [
    "Boundary", "DerodError", "DerodWarning", "End", "ExpressionError", "Iterate", "LancretHelix",
    "LineLoad",
    "RelaxResult", "Rod", "SceneError", "Status", "__version__", "compare", "continue_branch",
    "internal_resultants", "load_scene", "locate_crossings", "perturb", "plot_rod", "relax",
    "rod_on_helix", "setup", "spectrum", "straight_rod_M3", "sweep", "write_vtk",
]
