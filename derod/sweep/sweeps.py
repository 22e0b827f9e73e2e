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
                              #   instead of range, xtol = 1e-6, all = false (all crossings)

    [output]
    results = "sweep.jsonl"   # JSON Lines results, relative to this file (default: the sweep
                              #   file's name with .jsonl); the command line's --out wins
    meshes = false            # also write rod.vtu/tube.vtu/closed_form.vtu and state.npz per
    mesh_dir = "meshes"       #   case into mesh_dir/<case_id[:16]>/ (default
                              #   <results stem>_meshes, relative to this file)

Dotted keys are scene keys (``rod.length``, ``lancret.M3``, ``solver.max_iter``, …). Relative
file paths in values (``rod.shape``, array files, ``start.state``) are taken relative to the
sweep file. Every case's scene is validated before anything runs; all problems are reported
together in one :class:`SweepError` naming the file and the key.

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

import contextlib
import csv
import difflib
import hashlib
import io
import itertools
import json
import math
import numbers
import os
import re
import socket
import string
import time
import tomllib
import uuid
import warnings
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from derod import __version__
from derod.errors import DerodError, SceneError
from derod.output.files import atomic_write, atomic_write_text, to_jsonable
from derod.scene import (
    SCHEMA,
    Scene,
    list_scenes,
    load_scene,
    resolve_scene_path,
    scene_from_dict,
)

__all__ = [
    "BLAS_ENV",
    "Case",
    "StabilityOptions",
    "SweepError",
    "SweepSpec",
    "SweepSummary",
    "flatten_record",
    "latest_records",
    "load_sweep",
    "lookup",
    "plot_results",
    "read_results",
    "run_case",
    "run_sweep",
    "sweep_from_dict",
    "write_csv",
]

RUN_KINDS = ("relax", "stability")
BLAS_ENV = {
    "OMP_NUM_THREADS": "1",
    "OPENBLAS_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",
    "NUMBA_NUM_THREADS": "1",
}
_TOP_KEYS = ("base", "title", "run", "set", "vary", "case", "template", "stability", "output")
_STABILITY_KEYS = ("modes", "mass_weighted", "critical")
_CRITICAL_KEYS = ("param", "range", "values", "xtol", "all")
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
    xtol: float = 1e-6
    all_crossings: bool = False

    def as_dict(self) -> dict:
        out: dict[str, Any] = {"modes": self.modes, "mass_weighted": self.mass_weighted}
        if self.critical_param is not None:
            out["critical"] = {"param": self.critical_param,
                               "values": list(self.critical_values), "xtol": self.xtol,
                               "all": self.all_crossings}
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


# --------------------------------------------------------------------------------------------
# loading and validation


def load_sweep(path: str | os.PathLike[str], results: str | os.PathLike[str] | None = None
               ) -> SweepSpec:
    """Load and validate a sweep file; ``results`` (relative to the current directory)
    replaces ``[output] results``. Raises :class:`SweepError` listing every problem."""
    path = Path(path)
    label = path.name
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise SweepError(f"sweep file '{path}' not found") from None
    except tomllib.TOMLDecodeError as exc:
        raise SweepError(f"{label}: not valid TOML: {exc}") from None
    except UnicodeDecodeError as exc:
        raise SweepError(f"{label}: not a UTF-8 text file ({exc.reason})") from None
    except OSError as exc:
        raise SweepError(f"{label}: cannot read the sweep file: {exc.strerror or exc}") from None
    return sweep_from_dict(data, path, results=results)


def sweep_from_dict(data: Mapping[str, Any], path: str | os.PathLike[str] | None = None,
                    base_dir: str | os.PathLike[str] | None = None,
                    results: str | os.PathLike[str] | None = None) -> SweepSpec:
    """Validate a sweep given as a dict (as TOML would give it). Relative paths are taken
    relative to ``base_dir``, default the directory of ``path`` (or the current directory)."""
    p = None if path is None else Path(path).resolve()
    if base_dir is not None:
        where = Path(base_dir).resolve()
    else:
        where = p.parent if p is not None else Path.cwd()
    label = p.name if p is not None else "<sweep>"
    return _Builder(label, p, where).build(data, results)


class _Builder:
    def __init__(self, label: str, path: Path | None, where: Path) -> None:
        self.label = label
        self.path = path
        self.where = where
        self.problems: list[str] = []

    def add(self, message: str) -> None:
        self.problems.append(f"{self.label}: {message}")

    def fail(self) -> None:
        if self.problems:
            raise SweepError("\n".join(self.problems))

    # -- pieces ------------------------------------------------------------------------------

    def unknown(self, table: Mapping, allowed: Sequence[str], where: str) -> None:
        for key in table:
            if key not in allowed:
                close = difflib.get_close_matches(str(key), list(allowed), n=1)
                hint = f" (did you mean '{close[0]}'?)" if close else ""
                self.add(f"unknown key '{where}{key}'{hint}")

    def table(self, data: Mapping, key: str) -> dict:
        value = data.get(key, {})
        if not isinstance(value, Mapping):
            self.add(f"{key}: expected a table [{key}], got {_show(value)}")
            return {}
        return dict(value)

    def scene_key(self, key: object, where: str) -> bool:
        if isinstance(key, str) and key in _SCENE_KEYS:
            return True
        close = difflib.get_close_matches(str(key), _SCENE_KEYS, n=1)
        hint = f" (did you mean '{close[0]}'?)" if close else ""
        self.add(f"{where} '{key}': unknown scene key{hint} (expected a dotted key such as "
                 "'rod.length')")
        return False

    def values(self, value: object, where: str) -> list | None:
        """A list of values, or { range = [lo, hi, n] } (n >= 2 values from lo to hi)."""
        if isinstance(value, list):
            if not value:
                self.add(f"{where}: expected a non-empty list of values")
                return None
            return list(value)
        if isinstance(value, Mapping):
            if set(value) != {"range"}:
                extra = sorted(set(value) - {"range"})
                self.add(f"{where}: expected {{ range = [lo, hi, n] }}"
                         + (f", got unknown key '{extra[0]}'" if extra else ""))
                return None
            return self.range(value["range"], f"{where}.range")
        self.add(f"{where}: expected a list of values or {{ range = [lo, hi, n] }}, got "
                 f"{_show(value)}")
        return None

    def range(self, value: object, where: str) -> list | None:
        if (not isinstance(value, list) or len(value) != 3
                or not all(_is_real(v) for v in value[:2]) or not _is_int(value[2])):
            self.add(f"{where}: expected [lo, hi, n] (two numbers and an integer count), got "
                     f"{_show(value)}")
            return None
        lo, hi, n = value
        if not (math.isfinite(lo) and math.isfinite(hi)):
            self.add(f"{where}: lo and hi must be finite, got {_show(value)}")
            return None
        if n < 2:
            self.add(f"{where}: the count n must be >= 2, got {n}")
            return None
        if not lo < hi:
            self.add(f"{where}: need lo < hi, got lo = {lo!r}, hi = {hi!r}")
            return None
        vals = [float(f"{v:.15g}") for v in np.linspace(float(lo), float(hi), int(n))]
        if _is_int(lo) and _is_int(hi) and all(v == int(v) for v in vals):
            return [int(v) for v in vals]
        return vals

    # -- the whole file ----------------------------------------------------------------------

    def build(self, data: Mapping[str, Any], results_override) -> SweepSpec:
        if not isinstance(data, Mapping):
            raise SweepError(f"{self.label}: expected a table, got {_show(data)}")
        self.unknown(data, _TOP_KEYS, "")

        title = data.get("title", self.path.stem if self.path is not None else "sweep")
        if not isinstance(title, str):
            self.add(f"title: expected a string, got {_show(title)}")
            title = "sweep"

        # base scene
        base_path = None
        base_scene = None
        if "base" not in data:
            self.add("missing required key 'base' (the base scene: a file relative to the "
                     "sweep file or a packaged scene name)")
        elif not isinstance(data["base"], str) or not data["base"].strip():
            self.add(f"base: expected a scene file or name, got {_show(data['base'])}")
        else:
            base_path = self.base_scene(data["base"].strip())
            if base_path is not None:
                try:
                    base_scene = load_scene(base_path)
                except SceneError as exc:
                    for line in str(exc).splitlines():
                        self.add(f"base scene: {line}")

        # what to run
        run_value = data.get("run", ["relax"])
        if isinstance(run_value, str):
            run_value = [run_value]
        run: tuple[str, ...] = ()
        if (not isinstance(run_value, list) or not run_value
                or not all(isinstance(r, str) for r in run_value)):
            self.add(f'run: expected a list such as ["relax", "stability"], got '
                     f"{_show(run_value)}")
        else:
            for r in run_value:
                if r not in RUN_KINDS:
                    close = difflib.get_close_matches(r, RUN_KINDS, n=1)
                    hint = f" (did you mean '{close[0]}'?)" if close else ""
                    self.add(f"run: unknown '{r}'{hint} (expected 'relax' and/or 'stability')")
            run = tuple(k for k in RUN_KINDS if k in run_value)

        stability = self.stability(data, run)
        set_t = self.table(data, "set")
        vary_t = self.table(data, "vary")
        tmpl_t = self.table(data, "template")
        cases_v = data.get("case", [])
        if not isinstance(cases_v, list) or not all(isinstance(c, Mapping) for c in cases_v):
            self.add(f"case: expected [[case]] tables, got {_show(cases_v)}")
            cases_v = []

        for key in set_t:
            self.scene_key(key, "[set]")
        dims: list[tuple[str, list]] = []
        template_names: list[str] = []
        for name, value in tmpl_t.items():
            if not _NAME.match(str(name)):
                self.add(f"[template] '{name}': a variable name must be an identifier "
                         "(letters, digits, _)")
                continue
            if name in SCHEMA or name in RECORD_FIELDS:
                self.add(f"[template] '{name}': the name is reserved (a scene section or a "
                         "record field); choose another")
                continue
            vals = self.values(value, f"[template] '{name}'")
            if vals is not None:
                dims.append((name, vals))
                template_names.append(name)
        for key, value in vary_t.items():
            if not self.scene_key(key, "[vary]"):
                continue
            if key in set_t:
                self.add(f"[vary] '{key}': also in [set]; keep it in one of them")
            vals = self.values(value, f"[vary] '{key}'")
            if vals is not None:
                dims.append((key, vals))
        case_tables: list[dict] = []
        for i, c in enumerate(cases_v):
            for key in c:
                if self.scene_key(key, f"[[case]] {i}:") and key in vary_t:
                    self.add(f"[[case]] {i}: '{key}' is also in [vary]; keep it in one of them")
            case_tables.append(dict(c))
        if stability is not None and stability.critical_param is not None:
            cp = stability.critical_param
            if cp in vary_t or any(cp in c for c in case_tables):
                self.add(f"stability.critical.param '{cp}' is also varied per case; the "
                         "critical sweep sets it (vary rod.edges to change the edge length)")
        self.templates(template_names, set_t, vary_t, case_tables)

        # output
        out_t = self.table(data, "output")
        self.unknown(out_t, _OUTPUT_KEYS, "output.")
        stem = self.path.stem if self.path is not None else "sweep"
        results_v = out_t.get("results", f"{stem}.jsonl")
        if not isinstance(results_v, str) or not results_v.strip():
            self.add(f"output.results: expected a file name, got {_show(results_v)}")
            results_v = f"{stem}.jsonl"
        if results_override is not None:
            results = Path(results_override).expanduser().resolve()
        else:
            results = (self.where / Path(results_v).expanduser()).resolve()
        meshes = out_t.get("meshes", False)
        if not isinstance(meshes, bool):
            self.add(f"output.meshes: expected true or false, got {_show(meshes)}")
            meshes = False
        mesh_v = out_t.get("mesh_dir")
        mesh_dir = None
        if mesh_v is not None and (not isinstance(mesh_v, str) or not mesh_v.strip()):
            self.add(f"output.mesh_dir: expected a directory name, got {_show(mesh_v)}")
        elif mesh_v is not None:
            mesh_dir = (self.where / Path(mesh_v).expanduser()).resolve()
            if not meshes:
                self.add("output.mesh_dir is set but output.meshes is false")
        if meshes and mesh_dir is None:
            mesh_dir = results.with_name(f"{results.stem}_meshes")
        self.fail()

        # the cases: every combination of the grid with every [[case]]
        cases = []
        names: list[str] = [name for name, _ in dims]
        for c in case_tables:
            names.extend(k for k in c if k not in names)
        grid = list(itertools.product(*[vals for _, vals in dims]))
        index = 0
        seen: dict[str, Case] = {}
        case_problems: list[str] = []
        n_bad = 0
        for c in case_tables or [{}]:
            for combo in grid:
                params = dict(zip([n for n, _ in dims], combo, strict=True))
                params.update(c)
                tvars = {n: params[n] for n in template_names}
                overrides = {}
                for key, v in set_t.items():
                    overrides[key] = _substitute(v, tvars)
                for key in vary_t:
                    overrides[key] = _substitute(params[key], tvars)
                for key, v in c.items():
                    overrides[key] = _substitute(v, tvars)
                overrides = {k: self.absolute(k, v) for k, v in overrides.items()}
                draft = Case(index, params, overrides, {}, "")
                try:
                    sc = scene_from_dict(base_scene.raw, str(base_path), base_path.parent,
                                         overrides=overrides)
                    if stability is not None and stability.critical_param is not None:
                        self.critical_ends(sc, stability)
                except SceneError as exc:
                    n_bad += 1
                    if n_bad <= _MAX_CASE_PROBLEMS:
                        case_problems.extend(f"{self.label}: {draft.label()}: {line}"
                                             for line in str(exc).splitlines())
                    index += 1
                    continue
                cid = case_id(sc.raw, run, stability, meshes)
                case = Case(index, params, overrides, sc.raw, cid)
                if cid in seen:
                    case_problems.append(
                        f"{self.label}: {case.label()} resolves to the same scene as "
                        f"{seen[cid].label()} (is a [template] variable unused?)")
                seen[cid] = case
                cases.append(case)
                index += 1
        if n_bad > _MAX_CASE_PROBLEMS:
            case_problems.append(f"{self.label}: ... and {n_bad - _MAX_CASE_PROBLEMS} more "
                                 "invalid cases")
        if case_problems:
            raise SweepError("\n".join(case_problems))
        return SweepSpec(path=self.path, title=title, base=base_path, run=run,
                         stability=stability, results=results, meshes=meshes,
                         mesh_dir=mesh_dir, cases=cases, param_names=tuple(names))

    def base_scene(self, text: str) -> Path | None:
        candidate = (self.where / Path(text).expanduser()).resolve()
        if candidate.is_file():
            return candidate
        names = [n for n, _ in list_scenes()]
        stem = text[:-5] if text.lower().endswith(".toml") else text
        if "/" not in text and "\\" not in text and stem in names:
            return resolve_scene_path(stem).resolve()
        close = difflib.get_close_matches(stem, names, n=1)
        hint = f" (did you mean the packaged scene '{close[0]}'?)" if close else ""
        self.add(f"base: scene file '{candidate}' not found and '{stem}' is not a packaged "
                 f"scene{hint}")
        return None

    def absolute(self, key: str, value: object) -> object:
        """File paths in override values relative to the sweep file, made absolute."""
        if key not in _PATH_KEYS or not isinstance(value, str):
            return value
        text = value.strip()
        if key != "start.state" and not text.lower().endswith((".npy", ".csv")):
            return value
        p = Path(text).expanduser()
        return value if p.is_absolute() else str((self.where / p).resolve())

    def stability(self, data: Mapping, run: tuple[str, ...]) -> StabilityOptions | None:
        if "stability" not in data:
            return StabilityOptions() if "stability" in run else None
        st = self.table(data, "stability")
        if "stability" not in run:
            self.add("[stability] is given but run does not include 'stability'")
        self.unknown(st, _STABILITY_KEYS, "stability.")
        modes = st.get("modes", 4)
        if not _is_int(modes) or modes < 1:
            self.add(f"stability.modes: expected an integer >= 1, got {_show(modes)}")
            modes = 4
        mw = st.get("mass_weighted", True)
        if not isinstance(mw, bool):
            self.add(f"stability.mass_weighted: expected true or false, got {_show(mw)}")
            mw = True
        opts = StabilityOptions(modes=int(modes), mass_weighted=mw)
        if "critical" not in st:
            return opts
        cr = st["critical"]
        if not isinstance(cr, Mapping):
            self.add("stability.critical: expected a table such as "
                     '{ param = "rod.length", range = [5.0, 130.0, 26] }')
            return opts
        self.unknown(cr, _CRITICAL_KEYS, "stability.critical.")
        from derod.analysis.critical import SWEEPABLE

        param = cr.get("param")
        if param not in SWEEPABLE:
            self.add(f"stability.critical.param: expected one of {', '.join(SWEEPABLE)}, got "
                     f"{_show(param)}")
            param = None
        values = None
        if ("range" in cr) == ("values" in cr):
            self.add("stability.critical: give exactly one of range = [lo, hi, n] or "
                     "values = [...]")
        elif "range" in cr:
            values = self.range(cr["range"], "stability.critical.range")
        else:
            v = cr["values"]
            if (not isinstance(v, list) or len(v) < 2 or not all(_is_real(x) for x in v)
                    or not all(math.isfinite(x) for x in v)):
                self.add(f"stability.critical.values: expected at least 2 finite numbers, got "
                         f"{_show(v)}")
            elif any(b <= a for a, b in itertools.pairwise(v)):
                self.add("stability.critical.values: must be increasing")
            else:
                values = [float(x) for x in v]
        xtol = cr.get("xtol", 1e-6)
        if not _is_real(xtol) or not xtol > 0:
            self.add(f"stability.critical.xtol: expected a number > 0, got {_show(xtol)}")
            xtol = 1e-6
        all_c = cr.get("all", False)
        if not isinstance(all_c, bool):
            self.add(f"stability.critical.all: expected true or false, got {_show(all_c)}")
            all_c = False
        if param is None or values is None:
            return opts
        return StabilityOptions(modes=opts.modes, mass_weighted=mw, critical_param=param,
                                critical_values=tuple(float(v) for v in values),
                                xtol=float(xtol), all_crossings=all_c)

    def critical_ends(self, scene: Scene, st: StabilityOptions) -> None:
        """Validate the scene at both ends of the critical sweep (raises SceneError)."""
        from derod.analysis.critical import edges_for

        for v in (st.critical_values[0], st.critical_values[-1]):
            n = edges_for(scene, st.critical_param, v)
            scene_from_dict(scene.raw, scene.source,
                            overrides={st.critical_param: float(v), "rod.edges": n})

    def templates(self, names: list[str], set_t: dict, vary_t: dict, cases: list[dict]
                  ) -> None:
        """Check the {name} fields of every string; every variable must be used."""
        if not names:
            return
        used: set[str] = set()
        items: list[tuple[str, object]] = [(f"[set] '{k}'", v) for k, v in set_t.items()]
        for k, v in vary_t.items():
            vals = v if isinstance(v, list) else []
            items.extend((f"[vary] '{k}'", x) for x in vals)
        for i, c in enumerate(cases):
            items.extend((f"[[case]] {i}: '{k}'", v) for k, v in c.items())
        for where, value in items:
            if not isinstance(value, str):
                continue
            try:
                fields = [f for _, f, _, _ in string.Formatter().parse(value) if f is not None]
            except ValueError as exc:
                self.add(f"{where}: bad template {value!r}: {exc} (write {{{{ and }}}} for "
                         "literal braces)")
                continue
            for f in fields:
                base = re.split(r"[.\[!:]", f, maxsplit=1)[0]
                if base not in names:
                    close = difflib.get_close_matches(base, names, n=1)
                    hint = f" (did you mean '{{{close[0]}}}'?)" if close else ""
                    self.add(f"{where}: unknown template variable '{{{f}}}'{hint} (declared in "
                             f"[template]: {', '.join(names)})")
                else:
                    used.add(base)
            try:
                _substitute(value, {n: 0.5 for n in names})
            except (ValueError, KeyError, IndexError, AttributeError) as exc:
                self.add(f"{where}: bad template {value!r}: {exc}")
        for n in names:
            if n not in used:
                self.add(f"[template] '{n}': not used in any string of [set], [vary] or "
                         "[[case]] (write {" + n + "} where it goes)")


def _substitute(value: object, tvars: Mapping[str, object]) -> object:
    if not tvars or not isinstance(value, str):
        return value
    m = re.fullmatch(r"\{([A-Za-z_][A-Za-z0-9_]*)\}", value.strip())
    if m and m.group(1) in tvars:
        return tvars[m.group(1)]
    return value.format_map(dict(tvars))


def _show(value: object, limit: int = 60) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, Mapping):
        return "a table"
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _is_real(value: object) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def _is_int(value: object) -> bool:
    return isinstance(value, numbers.Integral) and not isinstance(value, bool)


# --------------------------------------------------------------------------------------------
# one case (runs on a worker)


def run_case(task: Mapping[str, Any]) -> dict:
    """Run one case described by :meth:`SweepSpec.task`; returns its record (plain JSON types).

    Never raises for a bad case: exceptions become ``status = "error"`` with the message, and
    warnings are recorded in ``warnings``.
    """
    t0 = time.perf_counter()
    rec: dict[str, Any] = {"case_id": task["case_id"], "index": task["index"],
                           "params": dict(task["params"]), "run": list(task["run"]),
                           "status": "error", "message": ""}
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            rec.update(_compute(task))
        except Exception as exc:  # noqa: BLE001 - a failing case is recorded, never raised
            rec["status"] = "error"
            rec["message"] = f"{type(exc).__name__}: {exc}".strip()
    seen: list[str] = []
    for w in caught:
        text = f"{w.category.__name__}: {w.message}"
        if text not in seen:
            seen.append(text)
    rec["warnings"] = seen[:20]
    rec["case_wall_s"] = time.perf_counter() - t0
    rec["computed_at"] = datetime.now(UTC).isoformat(timespec="milliseconds")
    rec["worker"] = f"{socket.gethostname()}:{os.getpid()}"
    rec["run_id"] = task.get("run_id", "")
    rec["derod"] = __version__
    rec["scene"] = task["scene"]
    return to_jsonable(rec)


def _compute(task: Mapping[str, Any]) -> dict:
    from derod.analysis.compare import compare
    from derod.analysis.spectrum import spectrum
    from derod.cli.relax import solver_options
    from derod.output.report import build_report, run_status, write_meshes
    from derod.output.state import load_state, save_state
    from derod.scene.setup import setup
    from derod.solvers.relax import relax

    scene = scene_from_dict(task["scene"], task["source"])
    su = setup(scene)
    run = task["run"]
    out: dict[str, Any] = {}
    start = None
    if scene.start.state is not None:
        start, _, _ = load_state(scene.start.state)
        if start.n_edges != su.rod.n_edges:
            raise DerodError(f"start.state: the state has {start.n_edges} edges, the scene "
                             f"{su.rod.n_edges}")
    status, message = "converged", ""
    eq_rod = None
    if "relax" in run:
        result = relax(start if start is not None else su.start, su.boundary,
                       scene.solver.method, **solver_options(scene))
        comparison = None
        if su.helix is not None and np.isfinite(result.rod.nodes).all():
            comparison = compare(result.rod, su.helix, su.boundary)
        report = build_report(result, comparison, None, None, scene.start.seed)
        report.pop("provenance", None)
        out.update(report)
        if not result.success:
            status = "failed"
        message = result.message
        eq_rod = result.rod
    if "stability" in run:
        opts = task["stability"] or {}
        st: dict[str, Any] = {}
        if eq_rod is None:
            res = relax(start if start is not None else su.rod, su.boundary, "newton",
                        tol=scene.solver.tol, max_iter=scene.solver.max_iter)
            st["relax_status"] = run_status(res)
            st["relax_iterations"] = res.iterations
            st["relax_residual"] = res.residual
            if not (res.success or res.residual <= 10 * res.residual_floor):
                status = "failed"
            message = res.message
            eq_rod = res.rod
        t1 = time.perf_counter()
        mw = bool(opts.get("mass_weighted", True))
        k = int(opts.get("modes", 4))
        if np.isfinite(eq_rod.nodes).all():
            sp = spectrum(eq_rod, su.boundary, k=k, mass_weighted=mw,
                          density=scene.solver.density, vectors=False, warn=False)
            st.update(eigenvalues=sp.eigenvalues, morse_index=sp.morse_index,
                      negative_eigenvalues=sp.negative_eigenvalues,
                      inertia_consistent=sp.inertia_consistent, singular=sp.singular,
                      residual=sp.residual, equilibrium=sp.equilibrium, stable=sp.stable)
        else:
            st.update(eigenvalues=None, morse_index=None, equilibrium=False, stable=False)
        st["mass_weighted"] = mw
        st["edges"] = eq_rod.n_edges
        if opts.get("critical"):
            crit = _critical(scene, opts["critical"], k, mw)
            note = crit.pop("_message")
            st.update(crit)
            message = note if status == "converged" or not message else f"{message}; {note}"
        st["wall_s"] = time.perf_counter() - t1
        out["stability"] = st
    if task.get("mesh_dir") and eq_rod is not None:
        d = Path(task["mesh_dir"]) / task["case_id"][:16]
        d.mkdir(parents=True, exist_ok=True)
        save_state(d / "state.npz", eq_rod, su.boundary, scene.raw, status)
        if np.isfinite(eq_rod.nodes).all():
            write_meshes(d, eq_rod, su.helix)
        out["files"] = str(d)
    out["status"] = status
    out["message"] = message
    return out


def _critical(scene: Scene, opts: Mapping[str, Any], k: int, mw: bool) -> dict:
    """study.sweep along the parameter, then the first (or every) Morse-index change."""
    from derod.analysis.critical import locate_crossings, sweep

    param = opts["param"]
    values = [float(v) for v in opts["values"]]
    sopts = {"mass_weighted": mw, "density": scene.solver.density}
    pts = sweep(scene, param, values, k=k, **sopts)
    good = [p for p in pts if p.converged]
    pairs = [(a, b) for a, b in itertools.pairwise(good) if a.morse_index != b.morse_index]
    out: dict[str, Any] = {
        "critical_param": param,
        "sweep": {"values": [p.value for p in pts], "edges": [p.edges for p in pts],
                  "morse_index": [p.morse_index for p in pts],
                  "lowest_eigenvalue": [float(p.eigenvalues[0]) for p in pts],
                  "converged": [p.converged for p in pts]},
        "critical": None, "critical_bracket": None, "critical_resolved": None,
        "critical_edges": None, "critical_direction": None, "critical_morse": None,
        "critical_sweep_bracket": None,
    }
    if not pairs:
        out["_message"] = (f"no change of the Morse index for {param} in "
                           f"[{values[0]:g}, {values[-1]:g}]")
        return out
    a, b = pairs[0]
    out["critical_sweep_bracket"] = [a.value, b.value]
    xtol = float(opts.get("xtol", 1e-6))
    if opts.get("all"):
        crossings = locate_crossings(scene, param, pts, xtol=xtol, **sopts)
    else:
        crossings = locate_crossings(scene, param, [a, b], xtol=xtol, **sopts)
    if opts.get("all"):
        out["crossings"] = [{"value": c.value, "edges": c.edges, "bracket": list(c.bracket),
                             "resolved": c.resolved, "eigenvalue_index": c.index,
                             "direction": c.direction, "morse_before": c.morse_before,
                             "morse_after": c.morse_after} for c in crossings]
    first = next((c for c in crossings if c.bracket[0] >= a.value - 1e-12 * abs(a.value)
                  and c.bracket[1] <= b.value + 1e-12 * abs(b.value)), None)
    if first is None:
        out["_message"] = (f"the Morse index changes between {param} = {a.value:g} and "
                           f"{b.value:g} but the crossing could not be located")
        return out
    out.update(critical=first.value, critical_bracket=list(first.bracket),
               critical_resolved=first.resolved, critical_edges=first.edges,
               critical_direction=first.direction,
               critical_morse=[first.morse_before, first.morse_after])
    note = "" if first.resolved else " (unresolved: the discrete branch folds)"
    out["_message"] = f"first critical {param} = {first.value:.8g}{note}"
    return out


def warmup() -> dict:
    """A tiny relax + spectrum so the worker loads the Numba kernels before the first case."""
    from derod.analysis.spectrum import spectrum
    from derod.scene.setup import setup
    from derod.solvers.relax import relax

    scene = scene_from_dict({"rod": {"length": 1.0, "edges": 8, "bending": 1.0,
                                     "twisting": 0.9},
                             "boundary": {"start": "clamp", "end": "clamp", "end_rotation": 1.0},
                             "start": {"perturbation": 0.01}}, "<warm-up>")
    su = setup(scene)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = relax(su.start, su.boundary, "newton", tol=1e-9, max_iter=20)
        spectrum(res.rod, su.boundary, k=2, vectors=False, warn=False)
    return {"pid": os.getpid(), "env": {k: os.environ.get(k) for k in BLAS_ENV}}


def _error_record(task: Mapping[str, Any], exc: BaseException) -> dict:
    return to_jsonable({
        "case_id": task["case_id"], "index": task["index"], "params": dict(task["params"]),
        "run": list(task["run"]), "status": "error",
        "message": f"{type(exc).__name__}: {exc}".strip(), "warnings": [],
        "case_wall_s": None, "computed_at": datetime.now(UTC).isoformat(timespec="milliseconds"),
        "worker": None, "run_id": task.get("run_id", ""), "derod": __version__,
        "scene": task["scene"],
    })


# --------------------------------------------------------------------------------------------
# the results file


def read_results(path: str | os.PathLike[str]) -> tuple[list[dict], bool]:
    """(records, whether a truncated last line was found) of a JSON Lines results file.

    A last line without its newline that is not a complete JSON object (a killed writer) is
    ignored; any other line that is not a JSON object raises :class:`DerodError`.
    """
    path = Path(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        return [], False
    lines = data.split(b"\n")
    tail = lines.pop()  # b"" when the file ends with a newline
    records = []
    for i, line in enumerate(lines, 1):
        if not line.strip():
            continue
        rec = _parse_line(line)
        if rec is None:
            raise DerodError(f"results file '{path}': line {i} is not a JSON record (remove "
                             "or fix that line)")
        records.append(rec)
    truncated = False
    if tail.strip():
        rec = _parse_line(tail)
        if rec is None:
            truncated = True
        else:
            records.append(rec)
            truncated = True  # complete but without its newline: rewritten with one
    return records, truncated


def _parse_line(line: bytes) -> dict | None:
    try:
        rec = json.loads(line.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError):
        return None
    return rec if isinstance(rec, dict) and "case_id" in rec else None


def _dumps(rec: Mapping) -> str:
    return json.dumps(to_jsonable(rec), allow_nan=False)


class ResultsWriter:
    """Appends records to a JSON Lines file (one line each, flushed and fsynced), holding an
    exclusive lock on it so two sweeps never write the same file at once."""

    def __init__(self, path: Path) -> None:
        self.path = path
        path.parent.mkdir(parents=True, exist_ok=True)
        self.fh = self._open_locked()
        try:
            records, truncated = read_results(path)
            if truncated:  # rewrite without the broken tail (the rest verbatim), then append
                data = path.read_bytes()
                head, _, tail = data.rpartition(b"\n")
                keep = head + b"\n" if head else b""
                if _parse_line(tail) is not None:
                    keep += tail + b"\n"
                atomic_write(path, lambda tmp: tmp.write_bytes(keep))
                self.fh.close()
                self.fh = self._open_locked()
        except BaseException:
            self.fh.close()
            raise
        self.records = records
        self.repaired = truncated

    def _open_locked(self):
        fh = open(self.path, "a", encoding="utf-8")  # noqa: SIM115 - closed in close()
        try:
            import fcntl
        except ImportError:  # pragma: no cover - not POSIX
            return fh
        try:
            fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            fh.close()
            raise DerodError(f"results file '{self.path}' is in use by another derod sweep"
                             ) from None
        return fh

    def append(self, rec: Mapping) -> None:
        self.fh.write(_dumps(rec) + "\n")
        self.fh.flush()
        os.fsync(self.fh.fileno())

    def close(self) -> None:
        self.fh.close()


def latest_records(records: Iterable[dict]) -> dict[str, dict]:
    """case_id -> the last record of that case."""
    out: dict[str, dict] = {}
    for r in records:
        out[r["case_id"]] = r
    return out


# --------------------------------------------------------------------------------------------
# running a sweep


@dataclass
class SweepSummary:
    results: Path
    total: int
    skipped: int
    counts: dict[str, int] = field(default_factory=dict)
    records: list[dict] = field(default_factory=list)  # this sweep's cases, in case order
    repaired: bool = False
    run_id: str = ""
    workers: int = 0

    @property
    def ok(self) -> bool:
        return all(r.get("status") == "converged" for r in self.records)


def default_workers() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def run_sweep(spec: SweepSpec, workers: int | None = None, scheduler: str | None = None,
              progress: bool = True, retry_errors: bool = False,
              on_record: Callable[[dict], None] | None = None) -> SweepSummary:
    """Run every case of ``spec`` that has no record yet in ``spec.results``.

    ``workers=0`` runs serially in this process; otherwise on a new ``LocalCluster`` with
    ``workers`` single-threaded worker processes (default: one per core), or on the existing
    cluster at ``scheduler``. ``retry_errors`` also re-runs cases whose last record has status
    ``error``. Records are appended as each case finishes.
    """
    if workers is not None and workers < 0:
        raise DerodError(f"--workers must be >= 0, got {workers}")
    if scheduler is not None and workers is not None:
        raise DerodError("give either --workers or --scheduler, not both")
    run_id = uuid.uuid4().hex[:12]
    writer = ResultsWriter(spec.results)
    try:
        done = latest_records(writer.records)
        todo = []
        for case in spec.cases:
            prev = done.get(case.case_id)
            if prev is None or (retry_errors and prev.get("status") == "error"):
                todo.append(case)
        summary = SweepSummary(results=spec.results, total=len(spec.cases),
                               skipped=len(spec.cases) - len(todo), repaired=writer.repaired,
                               run_id=run_id)
        tasks = [spec.task(c, run_id) for c in todo]

        from tqdm import tqdm

        bar = tqdm(total=len(tasks), desc=f"sweep {spec.title}"[:40], unit="case",
                   disable=True if not progress else None, dynamic_ncols=True)

        def record(rec: dict) -> None:
            writer.append(rec)
            done[rec["case_id"]] = rec
            bar.update(1)
            if rec.get("status") != "converged":
                bad = sum(1 for c in todo if done.get(c.case_id, {}).get("status")
                          not in (None, "converged"))
                bar.set_postfix_str(f"{bad} not converged", refresh=False)
            if on_record is not None:
                on_record(rec)

        try:
            if not tasks:
                pass
            elif workers == 0:
                summary.workers = 0
                for t in tasks:
                    record(run_case(t))
            else:
                summary.workers = _run_distributed(tasks, workers, scheduler, record, run_id)
        finally:
            bar.close()
        summary.records = [done[c.case_id] for c in spec.cases if c.case_id in done]
        for r in summary.records:
            summary.counts[r.get("status", "?")] = summary.counts.get(r.get("status", "?"), 0) + 1
        return summary
    finally:
        writer.close()


def _run_distributed(tasks: list[dict], workers: int | None, scheduler: str | None,
                     record: Callable[[dict], None], run_id: str) -> int:
    import logging

    from distributed import Client, LocalCluster, as_completed

    cluster = None
    if scheduler is not None:
        try:
            client = Client(scheduler, timeout="20s")
        except (OSError, TimeoutError) as exc:
            raise DerodError(f"cannot connect to the dask scheduler at {scheduler}: {exc}"
                             ) from None
    else:
        n = min(workers or default_workers(), len(tasks))
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                               dashboard_address=None, env=dict(BLAS_ENV),
                               silence_logs=logging.ERROR)
        client = Client(cluster)
    futures: dict = {}
    try:
        if scheduler is not None:
            try:
                client.wait_for_workers(1, timeout=60)
            except TimeoutError:
                raise DerodError(f"no dask worker connected to {scheduler} within 60 s") from None
        addrs = list(client.nthreads())
        warm = [client.submit(warmup, key=f"derod-warmup-{run_id}-{i}", workers=[a],
                              allow_other_workers=False, pure=False)
                for i, a in enumerate(addrs)]
        client.gather(warm)
        for t in tasks:
            fut = client.submit(run_case, t, key=f"derod-case-{t['case_id'][:16]}-{run_id}",
                                pure=False)
            futures[fut] = t
        for fut in as_completed(list(futures)):
            t = futures.pop(fut)
            try:
                rec = fut.result()
            except Exception as exc:  # noqa: BLE001 - e.g. a worker died: record, go on
                rec = _error_record(t, exc)
            fut.release()
            record(rec)
        return len(addrs)
    finally:
        with contextlib.suppress(Exception):
            client.cancel(list(futures))
        client.close()
        if cluster is not None:
            cluster.close()


# --------------------------------------------------------------------------------------------
# exporting and plotting


def lookup(record: Mapping, name: str) -> object:
    """The value of ``name`` in a record: a parameter (``rod.length``, ``eps``) or a dotted
    field (``errors.curvature``, ``stability.critical``, ``stability.eigenvalues.0``)."""
    params = record.get("params") or {}
    if name in params:
        return params[name]
    value: object = record
    for part in name.split("."):
        if isinstance(value, Mapping) and part in value:
            value = value[part]
        elif isinstance(value, list) and part.isdigit() and int(part) < len(value):
            value = value[int(part)]
        else:
            return None
    return value


def flatten_record(record: Mapping) -> dict:
    """One CSV row: case_id, index, status, message, the params (their own names), then every
    other field flattened with dotted names (``errors.curvature``); lists as JSON; the
    resolved ``scene`` is left out (it stays in the JSON Lines file)."""
    row: dict[str, object] = {k: record.get(k) for k in ("case_id", "index", "status",
                                                         "message")}
    for k, v in (record.get("params") or {}).items():
        row[k] = v

    def walk(prefix: str, value: object) -> None:
        if isinstance(value, Mapping):
            for k, v in value.items():
                walk(f"{prefix}.{k}" if prefix else str(k), v)
        elif isinstance(value, list):
            row[prefix] = json.dumps(value)
        else:
            row[prefix] = value

    for k, v in record.items():
        if k in ("case_id", "index", "status", "message", "params", "scene"):
            continue
        walk(k, v)
    return row


def write_csv(records: Iterable[Mapping], path: str | os.PathLike[str]) -> Path:
    """Write flattened records (:func:`flatten_record`) as CSV, atomically."""
    rows = [flatten_record(r) for r in records]
    columns: list[str] = []
    for r in rows:
        columns.extend(k for k in r if k not in columns)
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=columns, lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in columns})
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    return atomic_write_text(out, buf.getvalue())


def _number(value: object) -> float | None:
    if isinstance(value, bool):
        return float(value)
    if isinstance(value, numbers.Real) and math.isfinite(float(value)):
        return float(value)
    return None


def plot_results(records: Iterable[Mapping], x: str, y: str, out: str | os.PathLike[str],
                 hue: str | None = None, title: str | None = None) -> Path:
    """A PNG of field ``y`` against ``x`` (one line per value of ``hue``); cases that did not
    converge are drawn as crosses. Written atomically (matplotlib Figure + Agg canvas)."""
    from matplotlib.figure import Figure

    from derod.output.figures import save_figure

    recs = list(latest_records(records).values())
    if not recs:
        raise DerodError("no records to plot")
    groups: dict[object, list[tuple[float, float, bool]]] = {}
    for r in recs:
        xv, yv = _number(lookup(r, x)), _number(lookup(r, y))
        if xv is None or yv is None:
            continue
        hv = lookup(r, hue) if hue else None
        key = json.dumps(hv) if isinstance(hv, list | dict) else hv
        groups.setdefault(key, []).append((xv, yv, r.get("status") == "converged"))
    if not groups:
        known = sorted(flatten_record(recs[0]))
        close = difflib.get_close_matches(y, known, n=1) or difflib.get_close_matches(
            x, known, n=1)
        hint = f" (did you mean '{close[0]}'?)" if close else ""
        raise DerodError(f"no record has numbers for both --x {x} and --y {y}{hint}; fields: "
                         + ", ".join(k for k in known if k not in ("case_id", "message"))[:400])
    fig = Figure(figsize=(7.0, 4.5))
    ax = fig.add_subplot(1, 1, 1)

    def sort_key(k: object) -> tuple:
        return (0, k, "") if _number(k) is not None else (1, 0.0, str(k))

    for i, key in enumerate(sorted(groups, key=sort_key)):
        pts = sorted(groups[key])
        xs = np.array([p[0] for p in pts])
        ys = np.array([p[1] for p in pts])
        ok = np.array([p[2] for p in pts])
        color = f"C{i % 10}"
        label = None
        if hue:
            label = f"{hue} = {key:.6g}" if isinstance(key, float) else f"{hue} = {key}"
        ax.plot(xs, ys, "-", color=color, lw=1.2, label=label)
        ax.plot(xs[ok], ys[ok], "o", color=color, ms=5)
        if (~ok).any():
            ax.plot(xs[~ok], ys[~ok], "x", color=color, ms=7, mew=1.5,
                    label="not converged" if i == 0 else None)
    ax.set_xlabel(x)
    ax.set_ylabel(y)
    ax.set_title(title or f"{y} against {x}", fontsize=10)
    ax.grid(alpha=0.3)
    if hue or any(not p[2] for g in groups.values() for p in g):
        ax.legend(fontsize=8)
    fig.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    return save_figure(fig, out)
