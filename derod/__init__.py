"""derod: Numba-accelerated discrete elastic rods with exact Hessians, and the Lancret helix.

The names users call are re-exported here (``derod.stability_sweep`` is
:func:`derod.analysis.critical.sweep`; ``derod.sweep`` is the parameter-study subpackage,
:mod:`derod.sweep`). The package is layered, each layer importing only
the ones below it: ``cli`` → ``studies``, ``sweep`` → ``scene``, ``output`` → ``analysis`` →
``solvers`` → ``energy`` → ``model`` → ``kernels`` (Numba). See docs/guide/architecture.md.
"""

from __future__ import annotations

import logging
from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("derod")  # one owner: pyproject.toml
except PackageNotFoundError:  # running from a source tree that was never installed
    __version__ = "0+unknown"

from derod.errors import DerodError, DerodWarning, ExpressionError, SceneError

# derod logs through the standard logging module ("derod.*" loggers; `derod -v` shows them):
# silent unless the application configures logging
logging.getLogger("derod").addHandler(logging.NullHandler())

# the public names and their modules, imported on first use: ``import derod`` (and the CLI,
# and every sweep worker it starts) does not pay for Numba, SciPy and Matplotlib up front
_LAZY = {
    "buckled_ring_branch": "derod.analysis.bifurcation",
    "compare": "derod.analysis.compare",
    "continue_branch": "derod.analysis.continuation",
    "locate_crossings": "derod.analysis.critical",
    "stability_sweep": "derod.analysis.critical",
    "spectrum": "derod.analysis.spectrum",
    "total_twist": "derod.analysis.writhe",
    "writhe": "derod.analysis.writhe",
    "internal_resultants": "derod.energy.resultants",
    "Boundary": "derod.model.boundary",
    "End": "derod.model.boundary",
    "Fixed": "derod.model.constraints",
    "LineLoad": "derod.model.boundary",
    "perturb": "derod.model.discretize",
    "rod_on_helix": "derod.model.discretize",
    "LancretHelix": "derod.model.lancret",
    "straight_rod_M3": "derod.model.lancret",
    "Rod": "derod.model.rod",
    "plot_rod": "derod.output.rod_plot",
    "load_state": "derod.output.state",
    "save_state": "derod.output.state",
    "write_vtk": "derod.output.rod_vtk",
    "load_scene": "derod.scene",
    "setup": "derod.scene.setup",
    "RelaxResult": "derod.solvers",
    "Status": "derod.solvers",
    "Iterate": "derod.solvers.callback",
    "relax": "derod.solvers.relax",
}

#: the layers, reachable as ``derod.analysis`` & c. after ``import derod`` (as when the
#: names above were imported eagerly)
_SUBPACKAGES = ("analysis", "cli", "energy", "kernels", "model", "output", "scene", "solvers",
                "studies", "sweep")


def __getattr__(name: str):
    from importlib import import_module

    if name in _SUBPACKAGES:
        return import_module(f"derod.{name}")
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'derod' has no attribute {name!r}")
    # derod.stability_sweep is derod.analysis.critical.sweep: the short name belongs to the
    # derod.sweep subpackage (parameter studies), which importing it binds on derod anyway
    value = getattr(import_module(module), "sweep" if name == "stability_sweep" else name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY) | set(_SUBPACKAGES))


__all__ = [
    "Boundary", "DerodError", "DerodWarning", "End", "ExpressionError", "Fixed", "Iterate",
    "LancretHelix",
    "LineLoad",
    "RelaxResult", "Rod", "SceneError", "Status", "__version__", "buckled_ring_branch", "compare",
    "continue_branch", "internal_resultants", "load_scene", "load_state", "locate_crossings",
    "perturb", "plot_rod", "relax", "rod_on_helix", "save_state", "setup", "spectrum",
    "stability_sweep", "straight_rod_M3", "total_twist", "write_vtk", "writhe",
]
