"""Reading and validating a sweep file into a :class:`~derod.sweep.spec.SweepSpec`."""

from __future__ import annotations

import difflib
import itertools
import math
import numbers
import os
import re
import string
import tomllib
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from derod.errors import DerodError, SceneError
from derod.scene import (
    SCHEMA,
    Scene,
    list_scenes,
    load_scene,
    resolve_scene_path,
    scene_from_dict,
)
from derod.scene.load import read_toml_text
from derod.sweep.spec import (
    _CRITICAL_KEYS,
    _MAX_CASE_PROBLEMS,
    _NAME,
    _OUTPUT_KEYS,
    _PATH_KEYS,
    _SCENE_KEYS,
    _STABILITY_KEYS,
    _TOP_KEYS,
    DEFAULT_RESULTS_DIR,
    MAX_CASES,
    MAX_TEMPLATE_WIDTH,
    RECORD_FIELDS,
    RUN_KINDS,
    Case,
    StabilityOptions,
    SweepError,
    SweepSpec,
    case_id,
)

# --------------------------------------------------------------------------------------------
# loading and validation


def load_sweep(path: str | os.PathLike[str], results: str | os.PathLike[str] | None = None
               ) -> SweepSpec:
    """Load and validate a sweep file; ``results`` (relative to the current directory)
    replaces ``[output] results``. Raises :class:`SweepError` listing every problem."""
    path = Path(path)
    label = path.name
    try:
        if not path.exists():
            raise FileNotFoundError
        data = tomllib.loads(read_toml_text(path))
    except FileNotFoundError:
        raise SweepError(f"sweep file '{path}' not found") from None
    except tomllib.TOMLDecodeError as exc:
        raise SweepError(f"{label}: not valid TOML: {exc}") from None
    except RecursionError:
        raise SweepError(f"{label}: arrays or tables nested too deeply to read") from None
    except DerodError as exc:
        raise SweepError(str(exc).replace("scene file", "sweep file")) from None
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
        if n > MAX_CASES:
            self.add(f"{where}: at most {MAX_CASES} values, got n = {n}")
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
        results_v = out_t.get("results")
        if results_v is not None and (not isinstance(results_v, str) or not results_v.strip()):
            self.add(f"output.results: expected a file name, got {_show(results_v)}")
            results_v = None
        if results_override is not None:
            results = Path(results_override).expanduser().resolve()
        elif results_v is None:  # the default: never into the sweep file's (source) folder
            results = (Path.cwd() / DEFAULT_RESULTS_DIR / f"{stem}.jsonl").resolve()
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
        n_grid = math.prod(len(vals) for _, vals in dims) * max(len(case_tables), 1)
        if n_grid > MAX_CASES:
            self.add(f"the sweep has {n_grid} cases (the grid times the [[case]] tables), "
                     f"more than {MAX_CASES}: split it into several sweeps")
            self.fail()
        grid = list(itertools.product(*[vals for _, vals in dims]))
        drafts = []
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
                drafts.append(Case(len(drafts), params, overrides, {}, ""))
        full = _fully_validated(drafts)
        seen: dict[str, Case] = {}
        case_problems: list[str] = []
        n_bad = 0
        reps: dict[str, dict] = {}  # shape -> the resolved scene of its representative
        for draft in drafts:
            shape = _shape(draft.overrides)
            raw = None
            if draft.index not in full and shape in reps:
                raw = _with_numbers(reps[shape], draft.overrides)
            if raw is None:
                try:
                    sc = scene_from_dict(base_scene.raw, str(base_path), base_path.parent,
                                         overrides=draft.overrides)
                    if stability is not None and stability.critical_param is not None:
                        self.critical_ends(sc, stability)
                except SceneError as exc:
                    n_bad += 1
                    if n_bad <= _MAX_CASE_PROBLEMS:
                        case_problems.extend(f"{self.label}: {draft.label()}: {line}"
                                             for line in str(exc).splitlines())
                    continue
                raw = sc.raw
                if shape not in reps:
                    reps[shape] = raw
                elif _with_numbers(reps[shape], draft.overrides) != raw:
                    # the substitution does not give the validated scene: validate every case
                    full = set(range(len(drafts)))
            cid = case_id(raw, run, stability, meshes)
            case = Case(draft.index, draft.params, draft.overrides, raw, cid)
            if cid in seen:
                case_problems.append(
                    f"{self.label}: {case.label()} resolves to the same scene as "
                    f"{seen[cid].label()} (is a [template] variable unused?)")
            seen[cid] = case
            cases.append(case)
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
        from derod.scene.schema import SWEEPABLE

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
        if "xtol" in cr:
            self.add("stability.critical.xtol: not an option any more (every critical value "
                     "is located to a relative 1e-8 on the followed branch): remove it")
        all_c = cr.get("all", False)
        if not isinstance(all_c, bool):
            self.add(f"stability.critical.all: expected true or false, got {_show(all_c)}")
            all_c = False
        extrap = cr.get("extrapolate", False)
        if not isinstance(extrap, bool):
            self.add("stability.critical.extrapolate: expected true or false, got "
                     f"{_show(extrap)}")
            extrap = False
        if param is None or values is None:
            return opts
        return StabilityOptions(modes=opts.modes, mass_weighted=mw, critical_param=param,
                                critical_values=tuple(float(v) for v in values),
                                all_crossings=all_c, extrapolate=extrap)

    def critical_ends(self, scene: Scene, st: StabilityOptions) -> None:
        """Validate the scene at both ends of the critical sweep (raises SceneError)."""
        from derod.scene.schema import edges_for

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
            specs = [s for _, _, s, _ in string.Formatter().parse(value) if s]
            widths = [int(w) for s in specs for w in re.findall(r"\d+", s)]
            if widths and max(widths) > MAX_TEMPLATE_WIDTH:
                self.add(f"{where}: a format width or precision above {MAX_TEMPLATE_WIDTH} "
                         f"in {_show(value)}")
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


def _is_number(value: object) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def _shape(overrides: Mapping[str, object]) -> str:
    """What cases share but their numbers: the override keys, every value that is not a
    number (expressions, file names, arrays, booleans) and the type of those that are."""
    return repr(sorted((k, type(v).__name__ if _is_number(v) else repr(v))
                       for k, v in overrides.items()))


def _fully_validated(drafts: Sequence[Case]) -> set[int]:
    """The cases validated in full before a sweep runs: for every scene shape (see
    :func:`_shape`), its first case and the cases holding the smallest and the largest value
    of each of its numbers (where a range runs out of what is allowed). The others differ from
    one of these in numbers inside those bounds, and are validated when they run (a bad one
    is recorded with status ``error`` and the message). Validating every case cost 2.3 ms of
    CPU each (10⁴ cases: 23 s)."""
    groups: dict[str, list[Case]] = {}
    for d in drafts:
        groups.setdefault(_shape(d.overrides), []).append(d)
    full: set[int] = set()
    for members in groups.values():
        full.add(members[0].index)
        for key, v in members[0].overrides.items():
            if _is_number(v):
                full.add(min(members, key=lambda d, k=key: d.overrides[k]).index)
                full.add(max(members, key=lambda d, k=key: d.overrides[k]).index)
    return full


def _with_numbers(raw: Mapping[str, Any], overrides: Mapping[str, object]) -> dict | None:
    """The resolved scene ``raw`` of a case of the same shape with the numbers of
    ``overrides`` put in (tables copied, nothing else), or None where a number is not a
    plain ``section.key``."""
    out = {k: dict(v) if isinstance(v, dict) else v for k, v in raw.items()}
    for dotted, v in overrides.items():
        if not _is_number(v):
            continue
        section, _, key = str(dotted).partition(".")
        if not key or not isinstance(out.get(section), dict):
            return None
        out[section][key] = v
    return out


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


