"""Parameter sweeps: many cases of one base scene, run on dask.distributed, results kept.

A sweep file (TOML) names a base scene, the scene keys to vary and what to run per case::

    title = "fig1b: relax at three lengths and three moments"   # optional
    base = "fig1b.toml"       # required: a scene file relative to this file, or a packaged
                              #   scene name ("fig1b"; also "fig1b.toml" when no such file)
    run = ["relax"]           # "relax" and/or "stability" (default ["relax"])

    [set]                     # optional: scene keys set in every case
    "rod.edges" = 200

    [vary]                    # the grid: every combination of these values (last key fastest)
    "rod.length" = [10.0, 15.0, 20.0]           # a list of values (any TOML values) ...
    "lancret.M3" = { range = [0.04, 0.06, 3] }  # ... or n values from lo to hi (linspace)

    [[case]]                  # and/or an explicit list of cases (each combined with the grid)
    "lancret.kappa0" = 0.24

    [template]                # optional: variables substituted into the strings of [set],
    eps = { range = [0.0, 0.02, 9] }  #   [vary] and [[case]] as {eps} (a grid dimension too)
    # then e.g. in [set]: "rod.bending" = "1 + {eps}*s"; a string that is exactly "{eps}"
    # is replaced by the value itself (a number stays a number)

    [stability]               # only with "stability" in run
    modes = 4                 # lowest eigenvalues kept (default 4)
    mass_weighted = true      # H v = λ M v (default) or the plain Hessian
    critical = { param = "rod.length", range = [5.0, 130.0, 26] }
                              # per case: critical.sweep of param over the range, then the
                              #   first change of the Morse index located by
                              #   derod.analysis.critical.locate_crossings (param: rod.length,
                              #   lancret.kappa0, lancret.M3, lancret.K0; along rod.length the
                              #   edge length of the case is kept); optional keys: values = [...]
                              #   instead of range, all = false (all crossings),
                              #   extrapolate = false (each located again at h/2, h/4:
                              #   observed order, Richardson value and error estimate)

    [output]
    results = "sweep.jsonl"   # JSON Lines results, relative to this file (default:
                              #   results/<sweep file's name>.jsonl under the CURRENT
                              #   directory, never next to the sweep file); --out wins
    meshes = false            # also write rod.vtu/rod.vtp/tube.vtu/closed_form.vtu and
    mesh_dir = "meshes"       #   state.npz per case into mesh_dir/<parameters>/, e.g.
                              #   rod.length=10.0_lancret.M3=0.05 (derod.sweep.store.mesh_folder;
                              #   default <results stem>_meshes next to the results;
                              #   a given mesh_dir is relative to this file)

Dotted keys are scene keys (``rod.length``, ``lancret.M3``, ``solver.max_iter``, …). Relative
file paths in values (``rod.shape``, array files, ``start.state``) are taken relative to the
sweep file. Before anything runs, the cases are validated: for every scene shape (the same
keys and non-numeric values, e.g. one expression), its first case and those holding the
smallest and the largest value of each number in full; all problems are reported together in
one :class:`SweepError` naming the file and the key. The other cases lie between those in
every number and are validated when they run (a bad one gets status ``error``).

Per case, ``relax`` relaxes the scene's perturbed start with its solver (as ``derod relax``;
``start.state`` is honoured) and keeps the report fields; ``stability`` takes the spectrum at
that equilibrium, or, without ``relax``, at the Newton equilibrium reached from the unperturbed
closed form (as ``derod stability``).

Each result is one JSON object per line, appended (flushed and fsynced) by the client process
as soon as its case finishes: ``case_id`` (sha256 of the canonical JSON of the case's resolved
scene, the derod version and what is run), ``index``, ``params``, ``status`` (``converged`` |
``failed`` | ``error``), ``message``, the relax report fields at the top level
(``converged``, ``iterations``, ``residual``, ``energy``, ``errors``, ``wall_s``, …),
``stability`` (``eigenvalues``, ``morse_index``, ``stable``, ``critical``, …), ``warnings``,
``case_wall_s``, ``computed_at``, ``worker``, ``run_id``, ``derod`` and the resolved ``scene``.
A re-run skips every case whose ``case_id`` already has a record.
"""

from __future__ import annotations

import hashlib
import json
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from derod import __version__
from derod.errors import DerodError
from derod.output.files import to_jsonable
from derod.scene import (
    SCHEMA,
)

RUN_KINDS = ("relax", "stability")
BLAS_ENV = {
    "OMP_NUM_THREADS": "1",
    "OPENBLAS_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",
    "NUMBA_NUM_THREADS": "1",
}
_TOP_KEYS = ("base", "title", "run", "set", "vary", "case", "template", "stability", "output")
_STABILITY_KEYS = ("modes", "mass_weighted", "critical")
_CRITICAL_KEYS = ("param", "range", "values", "xtol", "all", "extrapolate")
#: where a sweep's results go by default, under the current directory (as a scene's output.dir)
DEFAULT_RESULTS_DIR = "results"
_OUTPUT_KEYS = ("results", "meshes", "mesh_dir")
_SCENE_KEYS = [f"{sec}.{key}" for sec, keys in SCHEMA.items() for key in keys]
_PATH_KEYS = ("rod.shape", "rod.bending", "rod.twisting", "rod.stretching", "start.state")
_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")
#: top-level fields of a record (template variable names must differ from these)
RECORD_FIELDS = (
    "case_id", "index", "params", "run", "status", "message", "converged", "reason", "method",
    "iterations", "residual", "residual_relative", "residual_floor", "positive_definite",
    "energy", "wall_s", "edges", "errors", "clamp_moment", "closed_form_moment",
    "clamp_moment_error", "stability", "files", "warnings", "case_wall_s", "computed_at",
    "worker", "run_id", "derod", "scene",
)
_MAX_CASE_PROBLEMS = 12
#: bounds checked before anything runs: cases per sweep (and values per range), and the
#: width/precision of a template field ("{eps:.6f}")
MAX_CASES = 100_000
MAX_TEMPLATE_WIDTH = 100


class SweepError(DerodError):
    """A sweep file is invalid; the message lists every problem found, one per line."""


# --------------------------------------------------------------------------------------------
# the validated sweep


@dataclass(frozen=True)
class StabilityOptions:
    modes: int = 4
    mass_weighted: bool = True
    critical_param: str | None = None
    critical_values: tuple[float, ...] = ()
    all_crossings: bool = False
    extrapolate: bool = False

    def as_dict(self) -> dict:
        out: dict[str, Any] = {"modes": self.modes, "mass_weighted": self.mass_weighted}
        if self.critical_param is not None:
            out["critical"] = {"param": self.critical_param,
                               "values": list(self.critical_values),
                               "all": self.all_crossings, "extrapolate": self.extrapolate}
        return out


@dataclass(frozen=True)
class Case:
    """One case: its grid/case values (``params``), the scene overrides and the resolved
    scene (``scene_raw``, TOML-compatible)."""

    index: int
    params: dict
    overrides: dict
    scene_raw: dict
    case_id: str

    def label(self) -> str:
        inner = ", ".join(f"{k}={_short(v)}" for k, v in self.params.items())
        return f"case {self.index}" + (f" ({inner})" if inner else "")


@dataclass(frozen=True)
class SweepSpec:
    path: Path | None
    title: str
    base: Path
    run: tuple[str, ...]
    stability: StabilityOptions | None
    results: Path
    meshes: bool
    mesh_dir: Path | None
    cases: list[Case]
    param_names: tuple[str, ...]

    def task(self, case: Case, run_id: str = "") -> dict:
        """The picklable description of one case that :func:`run_case` runs."""
        return {
            "case_id": case.case_id, "index": case.index, "params": case.params,
            "scene": case.scene_raw, "source": str(self.base), "run": list(self.run),
            "stability": None if self.stability is None else self.stability.as_dict(),
            "mesh_dir": None if not self.meshes or self.mesh_dir is None else str(self.mesh_dir),
            "run_id": run_id,
        }


def _short(value: object) -> str:
    if isinstance(value, float):
        return f"{value:.6g}"
    text = json.dumps(to_jsonable(value)) if not isinstance(value, str) else value
    return text if len(text) <= 40 else text[:37] + "..."


def _canonical(obj: object) -> str:
    return json.dumps(to_jsonable(obj), sort_keys=True, separators=(",", ":"), allow_nan=False)


def case_id(scene_raw: dict, run: Sequence[str], stability: StabilityOptions | None,
            meshes: bool) -> str:
    """sha256 of the resolved scene, the derod version and what is run (canonical JSON)."""
    what = {"scene": scene_raw, "derod": __version__, "run": list(run),
            "stability": None if stability is None else stability.as_dict(),
            "meshes": bool(meshes)}
    return hashlib.sha256(_canonical(what).encode("ascii")).hexdigest()


