"""Finding, reading and overriding scenes: the entry points :func:`load_scene` and
:func:`scene_from_dict`."""

from __future__ import annotations

import copy
import difflib
import tomllib
from collections.abc import Mapping
from importlib import resources
from pathlib import Path
from typing import Any

from derod.errors import DerodError, SceneError
from derod.output.files import open_regular_file
from derod.scene.build import build
from derod.scene.checker import Checker, show, suggest_key
from derod.scene.schema import ALL_KEYS, OVERRIDE_REPLACES, SCHEMA
from derod.scene.spec import Scene


def read_toml_text(path: Path) -> str:
    """The text of a TOML file: a regular file (a FIFO cannot block the read), UTF-8, with a
    leading byte-order mark (as some editors write) dropped. OSError/UnicodeDecodeError."""
    with open_regular_file(path, "scene file") as fh:
        return fh.read().decode("utf-8-sig")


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
        data = tomllib.loads(read_toml_text(path))
    except tomllib.TOMLDecodeError as exc:
        raise SceneError(f"{label}: not valid TOML: {exc}") from None
    except RecursionError:
        raise SceneError(f"{label}: arrays or tables nested too deeply to read") from None
    except UnicodeDecodeError as exc:
        raise SceneError(f"{label}: not a UTF-8 text file ({exc.reason})") from None
    except OSError as exc:
        raise SceneError(f"{label}: cannot read the scene file: {exc.strerror or exc}") from None
    return _validate(data, str(path.resolve()), label, path.resolve().parent, overrides)


def scene_from_dict(
    data: Mapping[str, Any],
    source: str = "<dict>",
    base_dir: Path | None = None,
    overrides: Mapping[str, object] | None = None,
) -> Scene:
    """Validate a scene given as a dict (as TOML would give it); relative file paths are taken
    relative to ``base_dir`` (default: the current directory)."""
    label = source if source.startswith("<") else Path(source).name
    return _validate(data, source, label, None if base_dir is None else Path(base_dir),
                     overrides)


def _validate(data: Mapping[str, Any], source: str, label: str, base_dir: Path | None,
              overrides: Mapping[str, object] | None) -> Scene:
    checker = Checker(label, base_dir, set())
    if not isinstance(data, Mapping):
        raise SceneError(f"{label}: expected a table of sections, got {show(data)}")
    data = apply_overrides(data, overrides, checker)
    check_unknown(data, checker)
    return build(data, source, checker)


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
    except RecursionError:  # tomllib recurses once per level of nesting
        raise DerodError(f"--set {key}: arrays nested too deeply to read") from None


def apply_overrides(
    data: Mapping[str, Any], overrides: Mapping[str, object] | None, checker: Checker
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
                hint = suggest_key(parts[0], parts[1])
            else:
                close = difflib.get_close_matches(str(dotted), ALL_KEYS, n=1)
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
            for other in OVERRIDE_REPLACES.get(str(dotted), ()):
                if other not in overrides:  # e.g. rod.bending1 replaces the base's rod.bending
                    table.pop(other.split(".")[1], None)
    return out


def check_unknown(data: Mapping[str, Any], checker: Checker) -> None:
    for key, value in data.items():
        if key == "title":
            continue
        if key in SCHEMA:
            if not isinstance(value, Mapping):
                checker.add(f"{key}: expected a section [{key}], got {show(value)}")
                continue
            for sub in value:
                if sub not in SCHEMA[key]:
                    checker.add(f"unknown key '{key}.{sub}'{suggest_key(key, str(sub))}")
        elif isinstance(value, Mapping):
            close = difflib.get_close_matches(str(key), list(SCHEMA), n=1)
            hint = f" (did you mean [{close[0]}]?)" if close else ""
            checker.add(f"unknown section [{key}]{hint}")
        else:
            checker.add(f"unknown key '{key}'{suggest_key(None, str(key))}")

