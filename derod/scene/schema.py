"""Scene files: what to simulate, in TOML, loaded and validated in one place.

A scene describes a rod, how its ends are held and loaded, where it starts, how to solve for
equilibrium and where to write the results. Every key is optional unless marked *required*::

    title = "Lancret helix, linear bending (paper Fig. 1b)"

    [rod]
    length = 130.0                  # required, > 0
    edges = 1000                    # required, integer >= 3 (>= 4 with both ends clamped)
    bending = "1 + 0.007*s"         # required: B(s), see "Stiffness profiles" below
    twisting = "0.9*(1 + 0.007*s)"  # required: C(s), same forms
    stretching = "1600*(1 + 0.007*s)"  # EA(s), same forms; default EA = 4 B / radius^2
    radius = 0.05                   # > 0: thin circular section, only used for the default EA
    shape = "straight"              # initial centerline (not with [lancret]): "straight"
                                    #   (along +z from the origin) or a .npy/.csv file holding
                                    #   (edges + 1, 3) node coordinates
    rest = "straight"               # rest shape (not with [lancret]): "straight" or "initial"
                                    #   (the initial shape is stress free)

    [lancret]                       # the rod starts on, is clamped at and is compared with the
                                    #   Lancret-helix closed form (paper Sec. IV, VII)
    M3 = 0.05                       # required: torsional moment, != 0
    kappa0 = 0.24                   # required: Frenet curvature kF(0) >= 0 (0: straight rod)
    K0 = 0.12                       # helical intrinsic curvature, 0 <= K0 <= kappa0 * B(0);
                                    #   K0 > 0 needs C/B constant along the rod

    [boundary]
    start = "clamp"                 # clamp | pin | free; default clamp with [lancret],
    end = "clamp"                   #   free otherwise
    start_rotation = 0.0            # rotation (rad) of a clamped end about its tangent
    end_rotation = 0.0              #   (only on a clamped end)
    start_force = [0.0, 0.0, 0.0]   # dead force on the first / last node
    end_force = [0.0, 0.0, 0.0]     #   (not on a clamped end)
    start_couple = [0.0, 0.0, 0.0]  # dead couple on the first / last edge
    end_couple = [0.0, 0.0, 0.0]    #   (not on a clamped end)

    [start]
    perturbation = 0.05             # amplitude A >= 0 of the random initial perturbation:
                                    #   A*r0 for a helix, A*L for a straight rod, A rad for angles
    seed = 1                        # integer >= 0
    state = "results/x/state.npz"   # resume from a saved state

    [solver]
    method = "newton"               # newton | minimize | dynamics
    tol = 1e-9                      # > 0: max |generalized force| over the free unknowns
    max_iter = 100                  # integer >= 1
    dt = 1.0                        # dynamics: time step > 0
    damping = 1.0                   # dynamics: viscous damping rate >= 0 (1/time)
    density = 1.0                   # dynamics: mass per unit length > 0
    frame_every = 0                 # dynamics: record every k-th step (0: none)

    [output]
    dir = "results/fig1b"           # default "results/<scene name>"

Stiffness profiles (``bending``, ``twisting``, ``stretching``) take one of four forms:

- an expression in the arc length ``s`` and the rod length ``L`` (``"1 + 0.1*sin(0.04*s + 2)"``;
  numbers, ``s L pi e``, ``+ - * / **``, ``sin cos tan exp log sqrt tanh abs``);
- a number (a uniform rod);
- a list of ``edges`` numbers, one per edge;
- the path of a ``.npy`` or ``.csv`` file holding ``edges`` numbers.

Each profile is sampled at the edge midpoints ``s_j = (j + 1/2) L / edges`` and must be
finite and positive at every one of them.

Relative file paths (``rod.shape``, array files, ``start.state``) are taken relative to the
scene file, or to the current directory when they come from an override or from a scene built
with :func:`scene_from_dict` without ``base_dir``; ``output.dir`` is relative to the current
directory. Unknown keys, wrong types, out-of-range values and conflicting settings are all
collected and reported together in one :class:`~derod.errors.SceneError`, one problem per line.
"""

from __future__ import annotations

import copy
import difflib
import math
import numbers
import tomllib
import warnings
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from derod.errors import DerodError, ExpressionError, SceneError
from derod.model.rod import DEFAULT_RADIUS
from derod.scene.expressions import parse_expression

__all__ = [
    "BOUNDARY_KINDS",
    "SOLVER_METHODS",
    "BoundarySpec",
    "LancretSpec",
    "OutputSpec",
    "RodSpec",
    "Scene",
    "SolverSpec",
    "StartSpec",
    "list_scenes",
    "load_scene",
    "parse_override",
    "resolve_scene_path",
    "scene_from_dict",
]

BOUNDARY_KINDS = ("clamp", "pin", "free")
SOLVER_METHODS = ("newton", "minimize", "dynamics")
MAX_EDGES = 10_000_000

#: section -> key -> what it is (the keys a scene may have; "title" is the only top-level key)
SCHEMA: dict[str, dict[str, str]] = {
    "rod": {
        "length": "the rod length L",
        "edges": "the number of edges",
        "bending": "B(s), the bending stiffness",
        "twisting": "C(s), the twisting stiffness",
        "stretching": "EA(s), the stretching stiffness",
        "radius": "the section radius for the default EA",
        "shape": "the initial centerline",
        "rest": "the rest shape",
    },
    "lancret": {
        "M3": "the torsional moment",
        "kappa0": "the Frenet curvature at s = 0",
        "K0": "the helical intrinsic curvature",
    },
    "boundary": {
        "start": "the condition at s = 0",
        "end": "the condition at s = L",
        "start_rotation": "the rotation of a clamped start",
        "end_rotation": "the rotation of a clamped end",
        "start_force": "the dead force on the first node",
        "end_force": "the dead force on the last node",
        "start_couple": "the dead couple on the start",
        "end_couple": "the dead couple on the end",
    },
    "start": {
        "perturbation": "the perturbation amplitude",
        "seed": "the random seed",
        "state": "a saved state to resume from",
    },
    "solver": {
        "method": "the solver",
        "tol": "the residual tolerance",
        "max_iter": "the iteration limit",
        "dt": "the time step",
        "damping": "the damping rate",
        "density": "the mass per unit length",
        "frame_every": "the frame interval",
    },
    "output": {"dir": "the output directory"},
}
REQUIRED: dict[str, tuple[str, ...]] = {
    "rod": ("length", "edges", "bending", "twisting"),
    "lancret": ("M3", "kappa0"),
}
_ALL_KEYS = ["title"] + [f"{sec}.{key}" for sec, keys in SCHEMA.items() for key in keys]
_ARRAY_SUFFIXES = (".npy", ".csv")
_MISSING = object()


# --------------------------------------------------------------------------------------------
# the validated scene


@dataclass(frozen=True, eq=False)
class RodSpec:
    """The rod: stiffness per edge (float64 arrays of length ``edges``, read-only)."""

    length: float
    edges: int
    bending: np.ndarray
    twisting: np.ndarray
    stretching: np.ndarray
    radius: float
    shape: np.ndarray | None  # (edges + 1, 3) nodes; None: straight, or the Lancret helix
    rest: str  # "straight" | "initial"
    bending_fn: Callable[[np.ndarray], np.ndarray] | None  # continuous B(s); None for arrays
    twisting_fn: Callable[[np.ndarray], np.ndarray] | None

    @property
    def n_edges(self) -> int:
        return self.edges

    @property
    def n_nodes(self) -> int:
        return self.edges + 1

    def midpoints(self) -> np.ndarray:
        """Arc lengths of the edge midpoints, where the stiffness arrays are sampled."""
        return _midpoints(self.length, self.edges)


@dataclass(frozen=True)
class LancretSpec:
    M3: float
    kappa0: float
    K0: float = 0.0


@dataclass(frozen=True)
class BoundarySpec:
    start: str
    end: str
    start_rotation: float
    end_rotation: float
    start_force: tuple[float, float, float]
    end_force: tuple[float, float, float]
    start_couple: tuple[float, float, float]
    end_couple: tuple[float, float, float]


@dataclass(frozen=True)
class StartSpec:
    perturbation: float
    seed: int
    state: Path | None


@dataclass(frozen=True)
class SolverSpec:
    method: str
    tol: float
    max_iter: int
    dt: float
    damping: float
    density: float
    frame_every: int


@dataclass(frozen=True)
class OutputSpec:
    dir: Path


@dataclass(frozen=True, eq=False)
class Scene:
    """A validated scene. ``raw`` is the resolved scene as a TOML-compatible dict with every
    default filled in (file paths made absolute); ``scene_from_dict(scene.raw)`` rebuilds it."""

    title: str
    source: str
    rod: RodSpec
    lancret: LancretSpec | None
    boundary: BoundarySpec
    start: StartSpec
    solver: SolverSpec
    output: OutputSpec
    raw: dict

    @property
    def name(self) -> str:
        """The scene name: the file name without ``.toml`` (``"scene"`` for a dict)."""
        return _scene_name(self.source)


# --------------------------------------------------------------------------------------------
# finding and loading scenes


def _packaged_dir() -> Path:
    return Path(str(resources.files("derod.scenes")))


def list_scenes() -> list[tuple[str, str]]:
    """(name, title) of the scenes shipped with derod, sorted by name."""
    out = []
    for path in sorted(_packaged_dir().glob("*.toml")):
        try:
            title = tomllib.loads(path.read_text(encoding="utf-8")).get("title", "")
        except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
            title = "(unreadable)"
        out.append((path.stem, str(title)))
    return out


def _looks_like_path(text: str) -> bool:
    return "/" in text or "\\" in text or text.lower().endswith(".toml") or text.startswith(".")


def resolve_scene_path(name_or_path: str | Path) -> Path:
    """The file of a scene: a packaged scene's name (``"fig1b"``) or a path to a TOML file."""
    names = [name for name, _ in list_scenes()]
    available = ", ".join(names) if names else "none"
    text = str(name_or_path)
    if isinstance(name_or_path, Path) or _looks_like_path(text):
        path = Path(name_or_path).expanduser()
        if path.is_file():
            return path
        hint = ""
        if path.stem in names:
            hint = f" (did you mean the packaged scene '{path.stem}'?)"
        raise DerodError(f"scene file '{path}' not found{hint}")
    packaged = _packaged_dir() / f"{text}.toml"
    if packaged.is_file():
        return packaged
    if Path(text).is_file():
        return Path(text)
    close = difflib.get_close_matches(text, names, n=1)
    hint = f"did you mean '{close[0]}'? " if close else ""
    raise DerodError(
        f"unknown scene '{text}' ({hint}available: {available}, or give the path of a .toml file)"
    )


def load_scene(name_or_path: str | Path, overrides: Mapping[str, object] | None = None) -> Scene:
    """Load and validate a scene (a packaged name or a path), after applying ``overrides``.

    ``overrides`` maps dotted keys to values, e.g. ``{"rod.edges": 2000}``; the value ``None``
    removes a key (back to its default), a section name with a dict or ``None`` replaces or
    removes a whole section. Raises :class:`SceneError` listing every problem found.
    """
    path = resolve_scene_path(name_or_path)
    label = path.name
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise SceneError(f"{label}: not valid TOML: {exc}") from None
    except UnicodeDecodeError as exc:
        raise SceneError(f"{label}: not a UTF-8 text file ({exc.reason})") from None
    except OSError as exc:
        raise SceneError(f"{label}: cannot read the scene file: {exc.strerror or exc}") from None
    return _build(data, str(path.resolve()), label, path.resolve().parent, overrides)


def scene_from_dict(
    data: Mapping[str, Any],
    source: str = "<dict>",
    base_dir: Path | None = None,
    overrides: Mapping[str, object] | None = None,
) -> Scene:
    """Validate a scene given as a dict (as TOML would give it); relative file paths are taken
    relative to ``base_dir`` (default: the current directory)."""
    label = source if source.startswith("<") else Path(source).name
    return _build(data, source, label, None if base_dir is None else Path(base_dir), overrides)


def parse_override(text: str) -> tuple[str, object]:
    """Parse ``"rod.edges=2000"`` into ``("rod.edges", 2000)``: the value is read as a TOML
    value (number, boolean, quoted string, array), or else taken as a bare string."""
    key, sep, value = text.partition("=")
    key = key.strip()
    if not sep or not key:
        raise DerodError(f"expected KEY=VALUE (e.g. rod.edges=2000), got {text!r}")
    value = value.strip()
    try:
        return key, tomllib.loads(f"v = {value}")["v"]
    except tomllib.TOMLDecodeError:
        return key, value


# --------------------------------------------------------------------------------------------
# validation


def _scene_name(source: str) -> str:
    if source.startswith("<"):
        return "scene"
    return Path(source).stem or "scene"


def _midpoints(length: float, edges: int) -> np.ndarray:
    return (np.arange(edges, dtype=np.float64) + 0.5) * (length / edges)


def _show(value: object, limit: int = 60) -> str:
    """A received value as the user would have written it."""
    if isinstance(value, bool | np.bool_):
        return "true" if value else "false"
    if isinstance(value, str):
        text = repr(value)
    elif isinstance(value, Mapping):
        return "a table"
    elif isinstance(value, float | np.floating):
        text = repr(float(value))
    else:
        text = repr(value)
    text = "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _num(x: float) -> str:
    return f"{float(x):.6g}"


def _is_real(value: object) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool | np.bool_)


def _is_int(value: object) -> bool:
    return isinstance(value, numbers.Integral) and not isinstance(value, bool | np.bool_)


def _suggest_key(section: str | None, key: str) -> str:
    """' (did you mean ...?)' for an unknown key, or ''."""
    if section is not None:
        close = difflib.get_close_matches(key, list(SCHEMA[section]), n=1)
        if close:
            return f" (did you mean '{section}.{close[0]}'?)"
    else:
        close = difflib.get_close_matches(key, ["title"], n=1)
        if close:
            return f" (did you mean '{close[0]}'?)"
    elsewhere = [f"{sec}.{k}" for sec, keys in SCHEMA.items() for k in keys if k == key]
    if elsewhere:
        return f" (did you mean '{elsewhere[0]}'?)"
    dotted = key if section is None else f"{section}.{key}"
    close = difflib.get_close_matches(dotted, _ALL_KEYS, n=1)
    return f" (did you mean '{close[0]}'?)" if close else ""


class _Checker:
    """Collects problems; reads typed values out of the tables."""

    def __init__(self, label: str, base_dir: Path | None, override_keys: set[str]) -> None:
        self.label = label
        self.base_dir = base_dir
        self.override_keys = override_keys
        self.problems: list[str] = []

    def add(self, message: str) -> None:
        self.problems.append(f"{self.label}: {message}")

    # -- plain values ------------------------------------------------------------------------

    def get(self, table: Mapping, section: str, key: str, default: object = _MISSING) -> object:
        if key in table:
            return table[key]
        if default is _MISSING:
            self.add(f"missing required key '{section}.{key}' ({SCHEMA[section][key]})")
        return default

    def real(
        self,
        table: Mapping,
        section: str,
        key: str,
        default: object = _MISSING,
        *,
        positive: bool = False,
        nonnegative: bool = False,
        nonzero: bool = False,
    ) -> float | None:
        value = self.get(table, section, key, default)
        if value is _MISSING:
            return None
        name = f"{section}.{key}"
        if not _is_real(value):
            self.add(f"{name}: expected a number, got {_show(value)}")
            return None
        x = float(value)
        if not math.isfinite(x):
            self.add(f"{name}: expected a finite number, got {_show(x)}")
            return None
        if positive and not x > 0:
            self.add(f"{name}: must be > 0, got {_show(x)}")
            return None
        if nonnegative and not x >= 0:
            self.add(f"{name}: must be >= 0, got {_show(x)}")
            return None
        if nonzero and x == 0:
            self.add(f"{name}: must not be 0")
            return None
        return x

    def integer(
        self, table: Mapping, section: str, key: str, default: object = _MISSING, *, minimum: int
    ) -> int | None:
        value = self.get(table, section, key, default)
        if value is _MISSING:
            return None
        name = f"{section}.{key}"
        if not _is_int(value):
            self.add(f"{name}: expected an integer, got {_show(value)}")
            return None
        n = int(value)
        if n < minimum:
            self.add(f"{name}: must be an integer >= {minimum}, got {n}")
            return None
        return n

    def choice(
        self, table: Mapping, section: str, key: str, default: str, choices: tuple[str, ...]
    ) -> str | None:
        value = self.get(table, section, key, default)
        name = f"{section}.{key}"
        if isinstance(value, str) and value in choices:
            return value
        options = ", ".join(f"'{c}'" for c in choices)
        hint = ""
        if isinstance(value, str):
            close = difflib.get_close_matches(value, choices, n=1)
            hint = f" (did you mean '{close[0]}'?)" if close else ""
        self.add(f"{name}: expected one of {options}, got {_show(value)}{hint}")
        return None

    def string(self, table: Mapping, section: str, key: str, default: object) -> str | None:
        value = self.get(table, section, key, default)
        if value is None or value is _MISSING:
            return None
        if not isinstance(value, str) or not value.strip():
            self.add(f"{section}.{key}: expected a non-empty string, got {_show(value)}")
            return None
        return value

    def vector(self, table: Mapping, section: str, key: str) -> tuple[float, float, float] | None:
        value = table.get(key, (0.0, 0.0, 0.0))
        name = f"{section}.{key}"
        if (
            not isinstance(value, list | tuple | np.ndarray)
            or len(value) != 3
            or not all(_is_real(v) for v in value)
        ):
            self.add(f"{name}: expected a list of 3 numbers, got {_show(value)}")
            return None
        vec = tuple(float(v) for v in value)
        if not all(math.isfinite(v) for v in vec):
            self.add(f"{name}: expected finite numbers, got {_show(list(vec))}")
            return None
        return vec  # type: ignore[return-value]

    # -- files -------------------------------------------------------------------------------

    def path(self, section: str, key: str, value: str) -> Path:
        path = Path(value).expanduser()
        if path.is_absolute():
            return path
        from_override = f"{section}.{key}" in self.override_keys
        base = Path.cwd() if from_override or self.base_dir is None else self.base_dir
        return (base / path).resolve()

    def read_array(self, name: str, shown: str, path: Path) -> np.ndarray | None:
        """A real float64 array from a .npy or .csv file, or None after reporting why not."""
        if not path.is_file():
            self.add(f"{name}: cannot read '{shown}' ({path}): file not found")
            return None
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                if path.suffix.lower() == ".npy":
                    arr = np.load(path, allow_pickle=False)
                else:
                    arr = np.loadtxt(path, delimiter=",", comments="#", dtype=np.float64)
        except Exception as exc:  # noqa: BLE001 - any failure to read is a user error here
            reason = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            if "pickle" in reason.lower():  # numpy's hint to allow_pickle is not for us
                reason = "not a numeric .npy array (pickled objects are never loaded)"
            self.add(f"{name}: cannot read '{shown}' ({path}): {reason}")
            return None
        if not isinstance(arr, np.ndarray) or not (
            np.issubdtype(arr.dtype, np.integer) or np.issubdtype(arr.dtype, np.floating)
        ):
            kind = getattr(arr, "dtype", type(arr).__name__)
            self.add(f"{name}: '{shown}' does not hold real numbers (got {kind})")
            return None
        return np.asarray(arr, dtype=np.float64)

    # -- stiffness profiles ------------------------------------------------------------------

    def stiffness(
        self, rod: Mapping, key: str, length: float | None, edges: int | None, required: bool
    ) -> tuple[np.ndarray | None, Callable | None, object]:
        """(values at the edge midpoints, continuous B(s) or None, value for ``raw``)."""
        name = f"rod.{key}"
        value = self.get(rod, "rod", key, _MISSING if required else None)
        if value is None or value is _MISSING:
            return None, None, None
        usable = length is not None and edges is not None
        if isinstance(value, str) and value.strip().lower().endswith(_ARRAY_SUFFIXES):
            path = self.path("rod", key, value.strip())
            arr = self.read_array(name, value.strip(), path)
            if arr is None:
                return None, None, None
            if arr.ndim != 1:
                self.add(
                    f"{name}: '{value.strip()}' must hold a 1-D array of one value per edge, "
                    f"got shape {arr.shape}"
                )
                return None, None, None
            if usable and arr.size != edges:
                self.add(
                    f"{name}: '{value.strip()}' holds {arr.size} values, expected {edges} "
                    "(one per edge)"
                )
                return None, None, None
            return self.positive(name, arr, length, edges), None, str(path)
        if isinstance(value, str):
            try:
                expr = parse_expression(value, where=name)
            except ExpressionError as exc:
                self.add(str(exc))
                return None, None, None
            if not usable:
                return None, None, None
            fn = expr.bind(length)
            try:
                arr = fn(_midpoints(length, edges))
            except ExpressionError as exc:
                self.add(str(exc))
                return None, None, None
            return self.positive(name, arr, length, edges), fn, expr.text
        if _is_real(value):
            x = float(value)
            if not math.isfinite(x) or not x > 0:
                self.add(f"{name} must be positive everywhere, got {_num(x)}")
                return None, None, None
            if not usable:
                return None, None, None
            fn = parse_expression(repr(x), where=name).bind(length)
            return np.full(edges, x), fn, x
        if isinstance(value, list | tuple | np.ndarray):
            bad = [i for i, v in enumerate(value) if not _is_real(v)]
            if bad:
                self.add(
                    f"{name}: expected a list of numbers, got {_show(value[bad[0]])} "
                    f"at index {bad[0]}"
                )
                return None, None, None
            arr = np.array([float(v) for v in value], dtype=np.float64)
            if usable and arr.size != edges:
                self.add(
                    f"{name}: expected {edges} values (one per edge), got a list of {arr.size}"
                )
                return None, None, None
            if not usable:
                return None, None, None
            return self.positive(name, arr, length, edges), None, arr.tolist()
        self.add(
            f"{name}: expected an expression in s, a number, a list of one number per edge or "
            f"the path of a .npy/.csv file, got {_show(value)}"
        )
        return None, None, None

    def positive(
        self, name: str, arr: np.ndarray, length: float | None, edges: int | None
    ) -> np.ndarray | None:
        bad = np.flatnonzero(~(np.isfinite(arr) & (arr > 0)))
        if bad.size:
            j = int(bad[0])
            where = ""
            if length is not None and edges is not None:
                where = f" at s={_num((j + 0.5) * length / edges)} (edge {j})"
            self.add(f"{name} must be positive everywhere, got {_num(arr[j])}{where}")
            return None
        return arr


def _apply_overrides(
    data: Mapping[str, Any], overrides: Mapping[str, object] | None, checker: _Checker
) -> dict[str, Any]:
    """A deep copy of ``data`` with the dotted-key overrides applied."""
    out: dict[str, Any] = copy.deepcopy(dict(data)) if isinstance(data, Mapping) else data
    if not overrides or not isinstance(out, dict):
        return out
    for dotted, value in overrides.items():
        parts = str(dotted).split(".")
        where = f"override '{dotted}'"
        if len(parts) == 1 and parts[0] == "title":
            if value is None:
                out.pop("title", None)
            else:
                out["title"] = value
            continue
        if len(parts) == 1 and parts[0] in SCHEMA:
            if value is None:
                out.pop(parts[0], None)
            elif isinstance(value, Mapping):
                out[parts[0]] = copy.deepcopy(dict(value))
                checker.override_keys.update(f"{parts[0]}.{k}" for k in value)
            else:
                checker.add(f"{where}: expected a table (dict) for section [{parts[0]}]")
            continue
        if len(parts) != 2 or parts[0] not in SCHEMA or parts[1] not in SCHEMA[parts[0]]:
            if len(parts) == 2 and parts[0] in SCHEMA:
                hint = _suggest_key(parts[0], parts[1])
            else:
                close = difflib.get_close_matches(str(dotted), _ALL_KEYS, n=1)
                hint = f" (did you mean '{close[0]}'?)" if close else ""
            checker.add(f"{where}: unknown key{hint}")
            continue
        section, key = parts
        table = out.setdefault(section, {})
        if not isinstance(table, dict):
            checker.add(f"{where}: [{section}] is not a table in the scene")
            continue
        if value is None:
            table.pop(key, None)
        else:
            table[key] = value
            checker.override_keys.add(dotted)
    return out


def _check_unknown(data: Mapping[str, Any], checker: _Checker) -> None:
    for key, value in data.items():
        if key == "title":
            continue
        if key in SCHEMA:
            if not isinstance(value, Mapping):
                checker.add(f"{key}: expected a section [{key}], got {_show(value)}")
                continue
            for sub in value:
                if sub not in SCHEMA[key]:
                    checker.add(f"unknown key '{key}.{sub}'{_suggest_key(key, str(sub))}")
        elif isinstance(value, Mapping):
            close = difflib.get_close_matches(str(key), list(SCHEMA), n=1)
            hint = f" (did you mean [{close[0]}]?)" if close else ""
            checker.add(f"unknown section [{key}]{hint}")
        else:
            checker.add(f"unknown key '{key}'{_suggest_key(None, str(key))}")


def _table(data: Mapping[str, Any], section: str) -> dict | None:
    value = data.get(section)
    return dict(value) if isinstance(value, Mapping) else None


def _readonly(arr: np.ndarray) -> np.ndarray:
    arr = np.ascontiguousarray(arr, dtype=np.float64).copy()
    arr.setflags(write=False)
    return arr


def _build(
    data: Mapping[str, Any],
    source: str,
    label: str,
    base_dir: Path | None,
    overrides: Mapping[str, object] | None,
) -> Scene:
    checker = _Checker(label, base_dir, set())
    if not isinstance(data, Mapping):
        raise SceneError(f"{label}: expected a table of sections, got {_show(data)}")
    data = _apply_overrides(data, overrides, checker)
    _check_unknown(data, checker)
    name = _scene_name(source)

    title = data.get("title", name)
    if not isinstance(title, str):
        checker.add(f"title: expected a string, got {_show(title)}")
        title = name

    # -- [rod] -------------------------------------------------------------------------------
    rod = _table(data, "rod")
    if "rod" not in data:
        required = ", ".join(f"rod.{k}" for k in REQUIRED["rod"])
        checker.add(f"missing section [rod] (required keys: {required})")
    has_lancret = "lancret" in data
    lancret_t = _table(data, "lancret")
    length = edges = radius = None
    bending = twisting = stretching = None
    bending_fn = twisting_fn = None
    raw_b = raw_c = raw_ea = None
    shape = None
    raw_shape: str | None = None
    rest: str | None = "straight"
    if rod is not None:
        length = checker.real(rod, "rod", "length", positive=True)
        edges = checker.integer(rod, "rod", "edges", minimum=3)
        if edges is not None and edges > MAX_EDGES:
            checker.add(f"rod.edges: at most {MAX_EDGES} edges, got {edges}")
            edges = None
        radius = checker.real(rod, "rod", "radius", DEFAULT_RADIUS, positive=True)
        bending, bending_fn, raw_b = checker.stiffness(rod, "bending", length, edges, True)
        twisting, twisting_fn, raw_c = checker.stiffness(rod, "twisting", length, edges, True)
        stretching, _, raw_ea = checker.stiffness(rod, "stretching", length, edges, False)
        if has_lancret:
            for key in ("shape", "rest"):
                if key in rod:
                    checker.add(
                        f"rod.{key} conflicts with [lancret] (the Lancret helix sets the "
                        f"initial and rest shapes): remove one of them"
                    )
        shape_value = rod.get("shape", "straight")
        if isinstance(shape_value, str) and shape_value == "straight":
            pass
        elif isinstance(shape_value, str) and shape_value.strip().lower().endswith(_ARRAY_SUFFIXES):
            path = checker.path("rod", "shape", shape_value.strip())
            arr = checker.read_array("rod.shape", shape_value.strip(), path)
            if arr is not None:
                if arr.ndim != 2 or arr.shape[1] != 3:
                    checker.add(
                        f"rod.shape: '{shape_value.strip()}' must hold an (edges + 1, 3) array "
                        f"of node coordinates, got shape {arr.shape}"
                    )
                elif edges is not None and arr.shape[0] != edges + 1:
                    checker.add(
                        f"rod.shape: '{shape_value.strip()}' holds {arr.shape[0]} nodes, "
                        f"expected edges + 1 = {edges + 1}"
                    )
                elif not np.all(np.isfinite(arr)):
                    checker.add(f"rod.shape: '{shape_value.strip()}' holds non-finite values")
                else:
                    seg = np.linalg.norm(np.diff(arr, axis=0), axis=1)
                    if np.any(seg == 0):
                        i = int(np.flatnonzero(seg == 0)[0])
                        checker.add(
                            f"rod.shape: nodes {i} and {i + 1} of '{shape_value.strip()}' coincide"
                        )
                    else:
                        shape = arr
                        raw_shape = str(path)
        else:
            checker.add(
                'rod.shape: expected "straight" or the path of a .npy/.csv file, '
                f"got {_show(shape_value)}"
            )
        rest = checker.choice(rod, "rod", "rest", "straight", ("straight", "initial"))
        if rest == "initial" and shape is not None and length is not None:
            polyline = float(np.sum(np.linalg.norm(np.diff(shape, axis=0), axis=1)))
            if abs(polyline - length) > 1e-6 * length:
                checker.add(
                    f"rod.length = {_num(length)} differs from the length {_num(polyline)} of "
                    "rod.shape, which is the rest shape (rod.rest = 'initial')"
                )
    if stretching is None and bending is not None and radius is not None and raw_ea is None:
        stretching = 4.0 * bending / radius**2

    # -- [lancret] ---------------------------------------------------------------------------
    lancret = None
    if has_lancret and lancret_t is not None:
        M3 = checker.real(lancret_t, "lancret", "M3", nonzero=True)
        kappa0 = checker.real(lancret_t, "lancret", "kappa0", nonnegative=True)
        K0 = checker.real(lancret_t, "lancret", "K0", 0.0, nonnegative=True)
        B0 = None
        if length is not None and edges is not None:
            nodes = np.linspace(0.0, length, edges + 1)
            for key, fn, arr in (
                ("bending", bending_fn, bending),
                ("twisting", twisting_fn, twisting),
            ):
                if fn is None or arr is None:
                    continue  # no closed-form profile, or already reported
                try:
                    vals = fn(nodes)
                except ExpressionError as exc:
                    checker.add(f"{exc} (the closed form samples the nodes)")
                    continue
                bad = np.flatnonzero(~(vals > 0))
                if bad.size:
                    i = int(bad[0])
                    checker.add(
                        f"rod.{key} must be positive everywhere, got {_num(vals[i])} at "
                        f"s={_num(nodes[i])} (node {i}, the closed form samples the nodes)"
                    )
                elif key == "bending":
                    B0 = float(vals[0])
            if bending_fn is None and bending is not None:
                B0 = float(bending[0])
        if None not in (K0, kappa0, B0) and K0 > 0:
            bound = kappa0 * B0
            if K0 > bound * (1 + 1e-12):
                checker.add(f"lancret.K0: must be <= kappa0*B(0) = {_num(bound)}, got {_show(K0)}")
            elif bending is not None and twisting is not None:
                ratio = twisting / bending
                if np.ptp(ratio) > 1e-9 * abs(ratio[0]):
                    checker.add(
                        "lancret.K0: intrinsic curvature needs C/B constant along the rod, but "
                        f"rod.twisting/rod.bending varies from {_num(ratio.min())} to "
                        f"{_num(ratio.max())}"
                    )
        if None not in (M3, kappa0, K0):
            lancret = LancretSpec(M3=M3, kappa0=kappa0, K0=K0)

    # -- [boundary] --------------------------------------------------------------------------
    bnd = _table(data, "boundary") or {}
    default_end = "clamp" if has_lancret else "free"
    start_kind = checker.choice(bnd, "boundary", "start", default_end, BOUNDARY_KINDS)
    end_kind = checker.choice(bnd, "boundary", "end", default_end, BOUNDARY_KINDS)
    rotations = {}
    loads = {}
    for side, kind in (("start", start_kind), ("end", end_kind)):
        rot = checker.real(bnd, "boundary", f"{side}_rotation", 0.0)
        if rot is not None and rot != 0.0 and kind is not None and kind != "clamp":
            checker.add(
                f"boundary.{side}_rotation: a prescribed rotation needs a clamped {side}, but "
                f"boundary.{side} = '{kind}'"
            )
        rotations[side] = rot
        for what in ("force", "couple"):
            vec = checker.vector(bnd, "boundary", f"{side}_{what}")
            if vec is not None and any(vec) and kind == "clamp":
                checker.add(
                    f"boundary.{side}_{what}: a {what} on a clamped {side} conflicts with the "
                    f"clamp (the support would take it up): set boundary.{side} to "
                    f"{'free' if what == 'force' else 'free or pin'}, or remove it"
                )
            loads[f"{side}_{what}"] = vec
    if start_kind == "clamp" and end_kind == "clamp" and edges is not None and edges < 4:
        checker.add(f"rod.edges: at least 4 edges are needed with both ends clamped, got {edges}")

    # -- [start] -----------------------------------------------------------------------------
    st = _table(data, "start") or {}
    perturbation = checker.real(st, "start", "perturbation", 0.0, nonnegative=True)
    seed = checker.integer(st, "start", "seed", 0, minimum=0)
    state_value = checker.string(st, "start", "state", None)
    state = None
    if state_value is not None:
        state = checker.path("start", "state", state_value)
        if not state.is_file():
            checker.add(f"start.state: cannot read '{state_value}' ({state}): file not found")

    # -- [solver] ----------------------------------------------------------------------------
    sv = _table(data, "solver") or {}
    method = checker.choice(sv, "solver", "method", "newton", SOLVER_METHODS)
    tol = checker.real(sv, "solver", "tol", 1e-9, positive=True)
    max_iter = checker.integer(sv, "solver", "max_iter", 100, minimum=1)
    dt = checker.real(sv, "solver", "dt", 1.0, positive=True)
    damping = checker.real(sv, "solver", "damping", 1.0, nonnegative=True)
    density = checker.real(sv, "solver", "density", 1.0, positive=True)
    frame_every = checker.integer(sv, "solver", "frame_every", 0, minimum=0)

    # -- [output] ----------------------------------------------------------------------------
    out_t = _table(data, "output") or {}
    out_dir = checker.string(out_t, "output", "dir", f"results/{name}")

    if checker.problems:
        raise SceneError("\n".join(checker.problems))

    rod_spec = RodSpec(
        length=length,
        edges=edges,
        bending=_readonly(bending),
        twisting=_readonly(twisting),
        stretching=_readonly(stretching),
        radius=radius,
        shape=None if shape is None else _readonly(shape),
        rest=rest,
        bending_fn=bending_fn,
        twisting_fn=twisting_fn,
    )
    boundary = BoundarySpec(
        start=start_kind,
        end=end_kind,
        start_rotation=rotations["start"],
        end_rotation=rotations["end"],
        **loads,
    )
    start = StartSpec(perturbation=perturbation, seed=seed, state=state)
    solver = SolverSpec(
        method=method,
        tol=tol,
        max_iter=max_iter,
        dt=dt,
        damping=damping,
        density=density,
        frame_every=frame_every,
    )
    output = OutputSpec(dir=Path(out_dir))

    raw_rod: dict[str, Any] = {
        "length": length,
        "edges": edges,
        "bending": raw_b,
        "twisting": raw_c,
    }
    if raw_ea is not None:
        raw_rod["stretching"] = raw_ea
    raw_rod["radius"] = radius
    if lancret is None:
        raw_rod["shape"] = raw_shape if raw_shape is not None else "straight"
        raw_rod["rest"] = rest
    raw: dict[str, Any] = {"title": title, "rod": raw_rod}
    if lancret is not None:
        raw["lancret"] = {"M3": lancret.M3, "kappa0": lancret.kappa0, "K0": lancret.K0}
    raw["boundary"] = {
        "start": start_kind,
        "end": end_kind,
        "start_rotation": rotations["start"],
        "end_rotation": rotations["end"],
        **{k: list(v) for k, v in loads.items()},
    }
    raw["start"] = {"perturbation": perturbation, "seed": seed}
    if state is not None:
        raw["start"]["state"] = str(state)
    raw["solver"] = {
        "method": method,
        "tol": tol,
        "max_iter": max_iter,
        "dt": dt,
        "damping": damping,
        "density": density,
        "frame_every": frame_every,
    }
    raw["output"] = {"dir": out_dir}
    return Scene(
        title=title,
        source=source,
        rod=rod_spec,
        lancret=lancret,
        boundary=boundary,
        start=start,
        solver=solver,
        output=output,
        raw=raw,
    )
