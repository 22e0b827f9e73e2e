"""Reading typed values out of a scene's tables, collecting every problem found."""

from __future__ import annotations

import difflib
import math
import numbers
import os
import warnings
from collections.abc import Callable, Mapping
from pathlib import Path

import numpy as np

from derod.errors import DerodError, ExpressionError
from derod.output.files import open_regular_file
from derod.scene.expressions import parse_expression
from derod.scene.schema import (
    ALL_KEYS,
    ARRAY_SUFFIXES,
    MISSING,
    SCALE_MAX,
    SCALE_MIN,
    SCHEMA,
    midpoints,
)


def show(value: object, limit: int = 60) -> str:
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


def num(x: float) -> str:
    return f"{float(x):.6g}"


def is_real(value: object) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool | np.bool_)


def is_int(value: object) -> bool:
    return isinstance(value, numbers.Integral) and not isinstance(value, bool | np.bool_)


def suggest_key(section: str | None, key: str) -> str:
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
    close = difflib.get_close_matches(dotted, ALL_KEYS, n=1)
    return f" (did you mean '{close[0]}'?)" if close else ""


class Checker:
    """Collects problems; reads typed values out of the tables."""

    def __init__(self, label: str, base_dir: Path | None, override_keys: set[str]) -> None:
        self.label = label
        self.base_dir = base_dir
        self.override_keys = override_keys
        self.problems: list[str] = []

    def add(self, message: str) -> None:
        self.problems.append(f"{self.label}: {message}")

    # -- plain values ------------------------------------------------------------------------

    def get(self, table: Mapping, section: str, key: str, default: object = MISSING) -> object:
        if key in table:
            return table[key]
        if default is MISSING:
            self.add(f"missing required key '{section}.{key}' ({SCHEMA[section][key].help})")
        return default

    def real(
        self,
        table: Mapping,
        section: str,
        key: str,
        default: object = MISSING,
        *,
        positive: bool = False,
        nonnegative: bool = False,
        nonzero: bool = False,
    ) -> float | None:
        value = self.get(table, section, key, default)
        if value is MISSING:
            return None
        name = f"{section}.{key}"
        if not is_real(value):
            self.add(f"{name}: expected a number, got {show(value)}")
            return None
        x = float(value)
        if not math.isfinite(x):
            self.add(f"{name}: expected a finite number, got {show(x)}")
            return None
        if positive and not x > 0:
            self.add(f"{name}: must be > 0, got {show(x)}")
            return None
        if nonnegative and not x >= 0:
            self.add(f"{name}: must be >= 0, got {show(x)}")
            return None
        if nonzero and x == 0:
            self.add(f"{name}: must not be 0")
            return None
        return x

    def integer(
        self, table: Mapping, section: str, key: str, default: object = MISSING, *, minimum: int
    ) -> int | None:
        value = self.get(table, section, key, default)
        if value is MISSING:
            return None
        name = f"{section}.{key}"
        if not is_int(value):
            self.add(f"{name}: expected an integer, got {show(value)}")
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
        self.add(f"{name}: expected one of {options}, got {show(value)}{hint}")
        return None

    def boolean(self, table: Mapping, section: str, key: str, default: object) -> bool | None:
        value = self.get(table, section, key, default)
        if value is MISSING:
            return None
        if not isinstance(value, bool):
            self.add(f"{section}.{key}: expected true or false, got {show(value)}")
            return None
        return value

    def string(self, table: Mapping, section: str, key: str, default: object) -> str | None:
        value = self.get(table, section, key, default)
        if value is None or value is MISSING:
            return None
        if not isinstance(value, str) or not value.strip():
            self.add(f"{section}.{key}: expected a non-empty string, got {show(value)}")
            return None
        return value

    def vector(self, table: Mapping, section: str, key: str,
               default: tuple[float, float, float] = (0.0, 0.0, 0.0)
               ) -> tuple[float, float, float] | None:
        value = table.get(key, default)
        name = f"{section}.{key}"
        if (
            not isinstance(value, list | tuple | np.ndarray)
            or len(value) != 3
            or not all(is_real(v) for v in value)
        ):
            self.add(f"{name}: expected a list of 3 numbers, got {show(value)}")
            return None
        vec = tuple(float(v) for v in value)
        if not all(math.isfinite(v) for v in vec):
            self.add(f"{name}: expected finite numbers, got {show(list(vec))}")
            return None
        return vec  # type: ignore[return-value]

    def vector_profile(self, table: Mapping, section: str, key: str, length: float | None
                       ) -> tuple | None:
        """A list of 3 numbers or expressions in s and L (default zeros): each component a
        float or the expression bound to ``length``; None after reporting a problem."""
        value = table.get(key, (0.0, 0.0, 0.0))
        name = f"{section}.{key}"
        if not isinstance(value, list | tuple) or len(value) != 3:
            self.add(f"{name}: expected a list of 3 numbers or expressions in s and L, got "
                     f"{show(value)}")
            return None
        out: list = []
        for k, v in enumerate(value):
            where = f"{name}[{k}]"
            if is_real(v):
                if not math.isfinite(float(v)):
                    self.add(f"{where}: expected a finite number, got {show(float(v))}")
                    return None
                out.append(float(v))
            elif isinstance(v, str):
                try:
                    expr = parse_expression(v, where=where)
                except ExpressionError as exc:
                    self.add(str(exc))
                    return None
                out.append(None if length is None else expr.bind(length))
            else:
                self.add(f"{where}: expected a number or an expression in s and L, got "
                         f"{show(v)}")
                return None
        return tuple(out)

    # -- files -------------------------------------------------------------------------------

    def path(self, section: str, key: str, value: str) -> Path:
        path = Path(value).expanduser()
        if path.is_absolute():
            return path
        from_override = f"{section}.{key}" in self.override_keys
        base = Path.cwd() if from_override or self.base_dir is None else self.base_dir
        try:
            return (base / path).resolve()
        except (RuntimeError, OSError):  # a loop of symbolic links: reported when it is read
            return Path(os.path.abspath(base / path))

    def read_array(self, name: str, shown: str, path: Path,
                   edges: int | None = None) -> np.ndarray | None:
        """A real float64 array from a .npy or .csv file, or None after reporting why not.

        With ``edges`` known, memory is bounded by the scene, not by the file: a .npy header
        (shape, dtype) is checked before its data are read, and a .csv is read only up to
        ``edges + 1`` rows (one more than needed shows that there are too many)."""
        try:
            open_regular_file(path, "array file").close()
        except DerodError as exc:  # "cannot read array file 'PATH': REASON"
            reason = str(exc).rsplit("': ", 1)[-1]
            self.add(f"{name}: cannot read '{shown}' ({path}): {reason}")
            return None
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                if path.suffix.lower() == ".npy":
                    if edges is not None and not self._npy_header_ok(name, shown, path, edges):
                        return None
                    arr = np.load(path, allow_pickle=False)
                else:
                    arr = np.loadtxt(path, delimiter=",", comments="#", dtype=np.float64,
                                     max_rows=None if edges is None else edges + 1)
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

    def _npy_header_ok(self, name: str, shown: str, path: Path, edges: int) -> bool:
        """The .npy header declares a real 1-D array of ``edges`` values (else reported)."""
        fmt = np.lib.format
        with open_regular_file(path, "array file") as fh:
            version = fmt.read_magic(fh)
            read = fmt.read_array_header_1_0 if version == (1, 0) else \
                fmt.read_array_header_2_0
            shape, _, dtype = read(fh)
        if dtype.kind not in "iuf":
            self.add(f"{name}: '{shown}' does not hold real numbers (got {dtype})")
            return False
        if len(shape) != 1:
            self.add(f"{name}: '{shown}' must hold a 1-D array of one value per edge, got "
                     f"shape {tuple(shape)}")
            return False
        if shape[0] != edges:
            self.add(f"{name}: '{shown}' holds {shape[0]} values, expected {edges} (one per "
                     "edge)")
            return False
        return True

    # -- stiffness profiles ------------------------------------------------------------------

    def stiffness(
        self, rod: Mapping, key: str, length: float | None, edges: int | None, required: bool
    ) -> tuple[np.ndarray | None, Callable | None, object]:
        """(values at the edge midpoints, continuous B(s) or None, value for ``raw``)."""
        name = f"rod.{key}"
        value = self.get(rod, "rod", key, MISSING if required else None)
        if value is None or value is MISSING:
            return None, None, None
        usable = length is not None and edges is not None
        if isinstance(value, str) and value.strip().lower().endswith(ARRAY_SUFFIXES):
            path = self.path("rod", key, value.strip())
            arr = self.read_array(name, value.strip(), path, edges if usable else None)
            if arr is None:
                return None, None, None
            if arr.ndim != 1:
                self.add(
                    f"{name}: '{value.strip()}' must hold a 1-D array of one value per edge, "
                    f"got shape {arr.shape}"
                )
                return None, None, None
            if usable and arr.size != edges:
                many = "more than " if arr.size > edges else ""  # a .csv is read to edges + 1
                self.add(
                    f"{name}: '{value.strip()}' holds {many or arr.size}"
                    f"{edges if many else ''} values, expected {edges} (one per edge)"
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
                arr = fn(midpoints(length, edges))
            except ExpressionError as exc:
                self.add(str(exc))
                return None, None, None
            return self.positive(name, arr, length, edges), fn, expr.text
        if is_real(value):
            x = float(value)
            if not math.isfinite(x) or not x > 0:
                self.add(f"{name} must be positive everywhere, got {num(x)}")
                return None, None, None
            if not usable:
                return None, None, None
            fn = parse_expression(repr(x), where=name).bind(length)
            return np.full(edges, x), fn, x
        if isinstance(value, list | tuple | np.ndarray):
            bad = [i for i, v in enumerate(value) if not is_real(v)]
            if bad:
                self.add(
                    f"{name}: expected a list of numbers, got {show(value[bad[0]])} "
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
            f"the path of a .npy/.csv file, got {show(value)}"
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
                where = f" at s={num((j + 0.5) * length / edges)} (edge {j})"
            self.add(f"{name} must be positive everywhere, got {num(arr[j])}{where}")
            return None
        return arr


def scaled(checker: Checker, name: str, value: float | None) -> float | None:
    """``value`` if it lies in [SCALE_MIN, SCALE_MAX] (else reported)."""
    if value is not None and not (SCALE_MIN <= value <= SCALE_MAX):
        checker.add(f"{name}: must be between {SCALE_MIN:g} and {SCALE_MAX:g}, got {show(value)}")
        return None
    return value
