"""Pages of the documentation generated from the code at build time (never copied by hand).

- :func:`scene_reference` walks :data:`derod.scene.schema.SCHEMA`: every key, its type, its
  default and its meaning;
- :func:`cli_reference` walks the argparse parsers of ``derod`` (``derod.cli.main``): every
  subcommand, positional argument and option with its help and default;
- :func:`api_reference` lists the public names of ``derod.__all__`` for autodoc;
- :func:`gallery_sources` copies ``examples/NN_*.py`` (jupytext percent format, Markdown cells)
  into sphinx-gallery's format (an reST docstring first, reST text blocks);
- :func:`png_scraper` embeds the PNG files an example block writes (the examples draw on
  matplotlib ``Figure`` objects and save them, so pyplot's scraper sees nothing).

``setup`` writes the generated pages into ``docs/_generated/`` (and
``docs/validation_checks.md``) when Sphinx reads its configuration, so they are rebuilt from
the code on every build (none of them is tracked).
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
from pathlib import Path

DOCS = Path(__file__).resolve().parents[1]
ROOT = DOCS.parent
GENERATED = DOCS / "_generated"
GALLERY_SRC = GENERATED / "gallery_src"

# ---------------------------------------------------------------------------- scene reference

#: scene keys whose value is a stiffness profile (:func:`derod.scene.checker` parses them so)
PROFILE_WORD = "profile"
PROFILE_TYPE = "profile: expression in s and L, number, list of one value per edge, .npy/.csv path"


def key_type(name: str, key, section: dict | None = None) -> str:
    """The type of a scene key, read from its default and the start of its ``doc`` (a doc
    "as OTHER..." takes the type of the key OTHER of the same section)."""
    from derod.scene.schema import MISSING

    doc = key.doc.strip()
    m = re.match(r"as (\w+)", doc)
    if m and section and m.group(1) in section and m.group(1) != name:
        return key_type(m.group(1), section[m.group(1)], section)
    d = key.default
    if doc.startswith(PROFILE_WORD):
        return PROFILE_TYPE
    if isinstance(d, bool) or doc.startswith("true | false"):
        return "boolean"
    if doc.startswith("integer"):
        return "integer"
    if isinstance(d, tuple) or doc.startswith("["):
        return "3-vector (list of 3)" if not doc.startswith("[qx") else \
            "3-vector of numbers or expressions in s and L"
    if doc.startswith("path") or name in ("state", "dir"):
        return "path"
    if isinstance(d, str) or doc.startswith('"') or " | " in doc:
        return "string"
    if isinstance(d, int):
        return "integer"
    if isinstance(d, float) or d is MISSING or d is None:
        return "number"
    return type(d).__name__


def _default_text(key) -> str:
    from derod.scene.schema import MISSING

    if key.default is MISSING:
        return "*required*"
    if key.default is None:
        return "unset"
    if isinstance(key.default, tuple):
        return "`[" + ", ".join(repr(v) for v in key.default) + "]`"
    if isinstance(key.default, bool):
        return f"`{str(key.default).lower()}`"
    if isinstance(key.default, str):
        return f'`"{key.default}"`'
    return f"`{key.default!r}`"


def _cell(text: str) -> str:
    """Text safe inside a Markdown table cell."""
    return " ".join(str(text).split()).replace("|", "\\|")


def scene_reference() -> str:
    """The scene reference page (Markdown), one table per section."""
    from derod.scene import schema

    lines = [
        "# Scene reference",
        "",
        "Generated from `derod.scene.schema.SCHEMA` at every build; `derod validate --keys`",
        "prints the same table. A scene is a TOML file with a top-level `title` (a string)",
        "and the sections below; a key is optional unless its default says *required* (required",
        "where its section is given). The user guide's [scene format](../guide/scenes.md)",
        "page shows a commented example.",
        "",
    ]
    note = getattr(schema, "PROFILE_NOTE", "")
    if note:
        lines += [note, ""]
    for section, keys in schema.SCHEMA.items():
        lines += [f"## `[{section}]`", "", "| key | type | default | meaning |",
                  "|---|---|---|---|"]
        for name, key in keys.items():
            meaning = key.help + (f": {key.doc}" if key.doc else "")
            lines.append(f"| `{section}.{name}` | {_cell(key_type(name, key, keys))} | "
                         f"{_cell(_default_text(key))} | {_cell(meaning)} |")
        lines.append("")
    lines += [
        "## Keys a study can follow",
        "",
        "`derod stability --sweep` and a sweep's `[stability] critical` take one of: "
        + ", ".join(f"`{k}`" for k in schema.SWEEPABLE) + ".",
        "",
    ]
    return "\n".join(lines)


# ------------------------------------------------------------------------------ CLI reference


def subparsers(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    """name -> parser of every subcommand of ``parser``."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    return {}


def _action_line(action: argparse.Action) -> str:
    if action.option_strings:
        names = ", ".join(f"`{o}`" for o in action.option_strings)
        if action.nargs != 0:
            metavar = action.metavar or action.dest.upper()
            if isinstance(metavar, tuple):
                metavar = " ".join(metavar)
            names += f" `{metavar}`"
    else:
        names = f"`{action.metavar or action.dest}`"
        if action.nargs == "?":
            names += " (optional)"
        elif action.nargs in ("*", "+"):
            names += " (one or more)" if action.nargs == "+" else " (any number)"
    text = " ".join((action.help or "").split())
    if action.choices and not isinstance(action, argparse._SubParsersAction):
        text += " Choices: " + ", ".join(f"`{c}`" for c in action.choices) + "."
    d = action.default
    if (action.option_strings and d not in (None, False, [], argparse.SUPPRESS)
            and action.nargs != 0):
        text += f" Default: `{d}`."
    return f"- {names}: {text}"


def cli_reference() -> str:
    """The CLI reference page (Markdown): every subcommand with its usage and arguments."""
    from derod.cli.main import SUBCOMMANDS, build_parser

    parser = build_parser()
    lines = [
        "# Command-line reference",
        "",
        "Generated from the argparse parsers of `derod` (`derod.cli.main.build_parser`) at every",
        "build; `derod COMMAND --help` prints the same.",
        "",
        "```text",
        parser.format_usage().strip(),
        "```",
        "",
    ]
    for action in parser._actions:
        if action.option_strings:
            lines.append(_action_line(action))
    lines.append("")
    for name, sub in subparsers(parser).items():
        lines += [f"## `derod {name}`", "", SUBCOMMANDS[name][1].capitalize() + ".", "",
                  "```text", sub.format_usage().strip(), "```", ""]
        if sub.epilog:
            lines += ["```text", sub.epilog.strip(), "```", ""]
        for action in sub._actions:
            if isinstance(action, argparse._HelpAction):
                continue
            lines.append(_action_line(action))
        lines.append("")
    return "\n".join(lines)


# ------------------------------------------------------------------------------ API reference


def api_reference() -> str:
    """The API page: an autodoc entry for every name of ``derod.__all__``."""
    import importlib.util
    import inspect

    import derod

    lines = [
        "# API reference",
        "",
        "The public names of `derod` (`derod.__all__`), documented from their docstrings.",
        "",
    ]
    for name in sorted(derod.__all__, key=str.lower):
        if name.startswith("__"):
            continue
        obj = getattr(derod, name)
        if inspect.isclass(obj):
            directive = "autoexception" if issubclass(obj, BaseException) else "autoclass"
            opts = ":members:\n:undoc-members: false\n"
        elif callable(obj):
            directive, opts = "autofunction", ""
        else:
            directive, opts = "autodata", ""
        target = f"derod.{name}"
        if importlib.util.find_spec(target) is not None:
            # a subpackage of the same name (derod.sweep): autodoc would import it instead
            target = f"{obj.__module__}.{obj.__qualname__}"
            lines += [f"`derod.{name}` is `{target}`:", ""]
        lines += [f"```{{{directive}}} {target}", opts.rstrip(), "```", ""]
    lines += ["`derod.__version__` is the installed version (from the package metadata).", ""]
    return "\n".join(line for line in lines if line is not None)


# ---------------------------------------------------------------------------------- gallery


def _md_to_rst(text: str) -> str:
    """The Markdown of an example's text cell as reST (headings, inline code, links)."""
    out: list[str] = []
    for line in text.splitlines():
        m = re.match(r"^(#{1,3}) (.*)$", line)
        if m:
            title = m.group(2).strip()
            title = re.sub(r"`([^`]+)`", r"\1", title)
            mark = {1: "=", 2: "-", 3: "~"}[len(m.group(1))]
            out += [title, mark * max(len(title), 3)]
            continue
        line = re.sub(r"(?<!`)`([^`]+)`(?!`)", r"``\1``", line)
        line = re.sub(r"\[([^\]]+)\]\(([^)]+)\)", r"`\1 <\2>`_", line)
        out.append(line)
    return "\n".join(out)


def _comment_block(lines: list[str]) -> str:
    return "\n".join(re.sub(r"^# ?", "", ln) for ln in lines)


def convert_example(source: str) -> str:
    """A jupytext percent-format script as a sphinx-gallery script."""
    cells: list[tuple[str, list[str]]] = []
    kind, body = "code", []
    for line in source.splitlines():
        if line.startswith("# %%"):
            cells.append((kind, body))
            kind = "markdown" if "[markdown]" in line else "code"
            body = []
        else:
            body.append(line)
    cells.append((kind, body))
    cells = [(k, b) for k, b in cells if any(x.strip() for x in b)]
    parts: list[str] = []
    first = True
    for k, b in cells:
        if k == "markdown":
            rst = _md_to_rst(_comment_block(b)).strip()
            if first:
                parts.append('"""\n' + rst.replace('"""', "'''") + '\n"""\n')
            else:
                parts.append("# %%\n" + "\n".join(("# " + x).rstrip() for x in rst.splitlines()))
        else:
            if first:
                parts.append('"""\nExample\n=======\n"""\n')
            parts.append("# %%\n" + "\n".join(b).strip("\n"))
        first = False
    return "\n\n".join(parts) + "\n"


GALLERY_HEADER = """Gallery
=======

The scripts of ``examples/``, run when this site is built (at the reduced sizes of
``DEROD_EXAMPLES_SMALL=1``, as the tests run them), with their printed output and figures.
Each also runs on its own: ``python examples/NAME.py`` (full size) writes into
``results/examples/<name>/`` (``DEROD_EXAMPLES_OUT``). They are in jupytext's percent format,
so they also open as notebooks.
"""


def gallery_sources() -> list[str]:
    """Write the sphinx-gallery copies of ``examples/NN_*.py``; returns their names."""
    if GALLERY_SRC.exists():
        shutil.rmtree(GALLERY_SRC)
    GALLERY_SRC.mkdir(parents=True)
    (GALLERY_SRC / "GALLERY_HEADER.rst").write_text(GALLERY_HEADER, encoding="utf-8")
    (GALLERY_SRC / "README.txt").write_text(GALLERY_HEADER, encoding="utf-8")
    shutil.copy(ROOT / "examples" / "_common.py", GALLERY_SRC / "_common.py")
    names = []
    for path in sorted((ROOT / "examples").glob("[0-9][0-9]_*.py")):
        (GALLERY_SRC / path.name).write_text(
            convert_example(path.read_text(encoding="utf-8")), encoding="utf-8")
        names.append(path.name)
    return names


class PngScraper:
    """sphinx-gallery image scraper: the PNGs written under ``DEROD_EXAMPLES_OUT`` by a block."""

    def __init__(self) -> None:
        self.seen: dict[str, float] = {}

    def __repr__(self) -> str:  # sphinx-gallery keys its cache on the scrapers' repr
        return "derod_docs.PngScraper"

    def __call__(self, block, block_vars, gallery_conf):
        from sphinx_gallery.scrapers import figure_rst

        out = Path(os.environ["DEROD_EXAMPLES_OUT"])
        new = []
        for png in sorted(out.rglob("*.png")):
            mtime = png.stat().st_mtime
            if self.seen.get(str(png)) != mtime:
                self.seen[str(png)] = mtime
                new.append(png)
        names = []
        it = block_vars["image_path_iterator"]
        for png in new:
            target = it.next()
            shutil.copy(png, target)
            names.append(target)
        return figure_rst(names, gallery_conf["src_dir"])


png_scraper = PngScraper()

# ------------------------------------------------------------------------------- benchmarks


def benchmarks_list() -> str:
    """One entry per ``benchmarks/bench_*.py``: its command and the first paragraph of its
    docstring."""
    import ast

    lines = []
    for path in sorted((ROOT / "benchmarks").glob("bench_*.py")):
        doc = ast.get_docstring(ast.parse(path.read_text(encoding="utf-8"))) or ""
        first = " ".join(doc.split("\n\n")[0].split())
        lines.append(f"- `python benchmarks/{path.name}`: {first}")
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------------------- module list

#: the layers of derod, lowest first, as tests/test_packaging.py ranks them (kernels/ is
#: installed as derod.kernels and sits below all of them)
LAYERS = ("kernels", "model", "energy", "solvers", "analysis", "scene", "output", "studies",
          "sweep", "cli")


def _plain(text: str) -> str:
    """reST roles and literals of a docstring as Markdown code."""
    text = re.sub(r":\w+:`~?([^`]+)`", r"`\1`", text)
    return text.replace("``", "`")


def module_list() -> str:
    """One table row per module of each layer: its path and the first paragraph of its
    docstring (read with ast, nothing imported)."""
    import ast

    lines = ["| module | what it holds |", "|---|---|"]
    for layer in LAYERS:
        folder = ROOT / ("kernels" if layer == "kernels" else f"derod/{layer}")
        for path in sorted(folder.glob("*.py")):
            if path.name == "__init__.py":
                continue
            doc = ast.get_docstring(ast.parse(path.read_text(encoding="utf-8"))) or ""
            first = _plain(" ".join(doc.split("\n\n")[0].split()))
            rel = path.relative_to(ROOT).as_posix()
            lines.append(f"| `{rel}` | {_cell(first)} |")
    return "\n".join(lines) + "\n"


# ------------------------------------------------------------------------------- validation

VALIDATION_MISSING = """# Validation

The classical checks (each derod result against a solution written independently in the
tests: elastica, Euler–Bernoulli frequencies, Euler and Greenhill buckling, the twisted rod,
Michell's ring, the Lancret closed form and continuum shooting) are the tests
`tests/test_boundary_orders.py`, `tests/test_loads.py`, `tests/test_stability.py`,
`tests/test_continuation.py`, `tests/test_michell.py` and `tests/test_lancret.py`.
Their convergence table is written to `docs/validation.md` by
`python benchmarks/classical_checks.py` (the checks of `tests/classical_checks.py`); this page
shows that file when it is in the repository.
"""


#: the generated validation page (docs/validation_checks.md, not tracked)
VALIDATION_PAGE = "validation_checks"


def validation_page() -> str:
    """docs/validation.md included when present, else what makes it."""
    if (DOCS / "validation.md").exists():
        return "```{include} validation.md\n```\n"
    return VALIDATION_MISSING


# ------------------------------------------------------------------------------------ setup


def _in_subprocess(page: str) -> str:
    """A page generated by a fresh Python: building the full CLI parser imports every
    subcommand's modules (``derod.sweep`` the subpackage among them), which must not leak
    into the process that then runs the gallery."""
    import subprocess
    import sys

    done = subprocess.run([sys.executable, __file__, page], capture_output=True, text=True,
                          check=False)
    if done.returncode:
        raise RuntimeError(f"generating {page} failed:\n{done.stderr}")
    return done.stdout


def write_generated() -> None:
    """Write every generated page into docs/_generated/ (only when its text changed)."""
    GENERATED.mkdir(exist_ok=True)
    pages = {
        "scene_reference.md": scene_reference(),
        "cli_reference.md": _in_subprocess("cli"),
        "api_reference.md": api_reference(),
        "benchmarks_list.md": benchmarks_list(),
        "module_list.md": module_list(),
    }
    # beside docs/validation.md, which it includes, so that the links of that file resolve
    pages[f"../{VALIDATION_PAGE}.md"] = validation_page()
    for stale in GENERATED.glob("*.md"):
        if stale.name not in pages:
            stale.unlink()
    for name, text in pages.items():
        path = GENERATED / name
        if not path.exists() or path.read_text(encoding="utf-8") != text:
            path.write_text(text, encoding="utf-8")


def _config_inited(app, config) -> None:
    write_generated()
    gallery_sources()


def setup(app):
    app.connect("config-inited", _config_inited)
    return {"parallel_read_safe": True, "parallel_write_safe": True}


if __name__ == "__main__":
    import sys

    print({"cli": cli_reference, "scene": scene_reference, "api": api_reference}[sys.argv[1]](),
          end="")
