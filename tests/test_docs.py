"""The documentation: generated references complete, no dates or history in README and docs.

The scene and CLI references are generated from the code (docs/_ext/derod_docs.py); these
tests walk the schema and the argparse parsers themselves and check that every key and every
option appears in the generated text, with its default. The site itself is built (with
warnings as errors) by .ci/run.
"""

from __future__ import annotations

import argparse
import importlib.util
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"


def _generator():
    spec = importlib.util.spec_from_file_location("derod_docs", DOCS / "_ext" / "derod_docs.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def gen():
    return _generator()


def _table_rows(text: str) -> dict[str, list[str]]:
    """`key` -> the cells of its row, for every Markdown table row of the page."""
    rows = {}
    for line in text.splitlines():
        m = re.match(r"^\| `([^`]+)` \|(.*)\|$", line)
        if m:
            rows[m.group(1)] = [c.strip() for c in re.split(r"(?<!\\)\|", m.group(2))]
    return rows


def test_scene_reference_lists_every_schema_key_with_type_and_default(gen):
    from derod.scene.schema import MISSING, SCHEMA

    rows = _table_rows(gen.scene_reference())
    schema_keys = {f"{sec}.{k}" for sec, keys in SCHEMA.items() for k in keys}
    assert set(rows) == schema_keys, (sorted(schema_keys - set(rows)),
                                      sorted(set(rows) - schema_keys))
    for sec, keys in SCHEMA.items():
        for k, key in keys.items():
            kind, default, meaning = rows[f"{sec}.{k}"]
            assert kind and kind != "?", (sec, k)
            assert key.help in meaning.replace("\\|", "|")
            if key.default is MISSING:
                assert default == "*required*"
            elif key.default is None:
                assert default == "unset"
            elif isinstance(key.default, tuple):
                assert [float(v) for v in re.findall(r"-?[\d.]+", default)] == \
                    list(key.default)
            elif isinstance(key.default, bool):
                assert default == f"`{str(key.default).lower()}`"
            elif isinstance(key.default, str):
                assert default == f'`"{key.default}"`'
            else:
                assert type(key.default)(default.strip("`")) == key.default, (sec, k, default)


def test_scene_reference_types_follow_the_defaults(gen):
    from derod.scene.schema import SCHEMA

    rows = _table_rows(gen.scene_reference())
    for sec, keys in SCHEMA.items():
        for k, key in keys.items():
            kind = rows[f"{sec}.{k}"][0]
            if isinstance(key.default, bool):
                assert kind == "boolean", (sec, k)
            elif isinstance(key.default, int):
                assert kind == "integer", (sec, k)
            elif isinstance(key.default, tuple):
                assert kind.startswith("3-vector"), (sec, k)


def _walk(parser: argparse.ArgumentParser):
    """(command, option strings or dest, default) for every argument of every subcommand."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                for a in sub._actions:
                    if isinstance(a, argparse._HelpAction):
                        continue
                    yield name, a
        elif not isinstance(action, argparse._HelpAction):
            yield None, action


def test_cli_reference_lists_every_command_and_option(gen):
    from derod.cli.main import SUBCOMMANDS, build_parser

    text = gen.cli_reference()
    sections = dict(re.findall(r"^## `derod (\w+)`\n(.*?)(?=^## |\Z)", text, re.S | re.M))
    assert set(sections) == set(SUBCOMMANDS)
    seen = 0
    for command, action in _walk(build_parser()):
        where = sections[command] if command else text.split("\n## ", 1)[0]
        names = action.option_strings or [action.metavar or action.dest]
        for name in names:
            assert f"`{name}`" in where, (command, name)
        if action.help:
            assert " ".join(action.help.split()) in where, (command, names)
        d = action.default
        if (action.option_strings and action.nargs != 0
                and d not in (None, False, [], argparse.SUPPRESS)):
            assert f"Default: `{d}`" in where, (command, names, d)
        for choice in action.choices or ():
            assert f"`{choice}`" in where, (command, names, choice)
        seen += 1
    assert seen > 60  # every subcommand's arguments were walked


def test_api_reference_documents_every_public_name(gen):
    import derod

    text = gen.api_reference()
    for name in derod.__all__:
        if name.startswith("__"):
            continue
        obj = getattr(derod, name)
        targets = [f"derod.{name}", f"{getattr(obj, '__module__', '')}.{name}"]
        assert any(re.search(rf"^```{{auto\w+}} {re.escape(t)}$", text, re.M)
                   for t in targets), name


DATE = re.compile(r"\b\d{4}-\d{2}-\d{2}\b")
HISTORY = ("before this change", "on the final code", "earlier that day")


def _prose_files() -> list[Path]:
    """README.md and every page, extension and example header under docs/ (not data)."""
    files = [ROOT / "README.md"]
    for path in sorted(DOCS.rglob("*")):
        rel = path.relative_to(DOCS).parts
        if rel[0] in ("_build", "_generated", "auto_examples") or not path.is_file():
            continue
        if path.suffix in (".md", ".rst", ".txt", ".py"):
            files.append(path)
    return files


def test_readme_and_docs_hold_no_dates_or_history():
    bad = []
    for path in _prose_files():
        for n, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
            low = line.lower()
            if DATE.search(line) or any(p in low for p in HISTORY):
                bad.append(f"{path.relative_to(ROOT)}:{n}: {line.strip()[:80]}")
    assert not bad, "\n".join(bad)


def test_generated_pages_hold_no_dates_or_history(gen):
    for text in (gen.scene_reference(), gen.cli_reference(), gen.benchmarks_list(),
                 gen.module_list()):
        assert not DATE.search(text)
        assert not any(p in text.lower() for p in HISTORY)


def test_the_date_check_finds_a_date(tmp_path):
    """The pattern itself: a date and a history phrase are caught, a version is not."""
    assert DATE.search("published on 2026-12-17")
    assert not DATE.search("derod 0.1.0, N = 1000-2000")
    assert any(p in "as measured on the final code".lower() for p in HISTORY)


def test_readme_is_short_and_names_the_commands():
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    assert len(text.splitlines()) <= 200
    ci = (ROOT / ".ci" / "run").read_text(encoding="utf-8").replace("--quiet ", "")
    for command in ("pip install -e '.[test]'", "python -m pytest -q",
                    "sphinx-build -W -b html docs docs/_build/html"):
        assert command in text, command
        assert command in ci, command


def test_link_checker_finds_a_broken_link_and_a_missing_anchor(tmp_path):
    spec = importlib.util.spec_from_file_location("check_links", DOCS / "_ext" / "check_links.py")
    check = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(check)
    (tmp_path / "index.html").write_text(
        '<a href="a.html#here">ok</a> <a href="https://example.org/x">external</a>'
        '<img src="img/p.png">', encoding="utf-8")
    (tmp_path / "a.html").write_text('<h1 id="here">A</h1><a href="#there">x</a>'
                                     '<a href="b.html">y</a>', encoding="utf-8")
    (tmp_path / "img").mkdir()
    (tmp_path / "img" / "p.png").write_bytes(b"")
    assert sorted(check.broken_links(tmp_path)) == [
        "a.html: #there (no anchor)", "a.html: b.html (no file)"]
    (tmp_path / "b.html").write_text('<p id="there"></p>', encoding="utf-8")
    assert check.broken_links(tmp_path) == ["a.html: #there (no anchor)"]


def test_the_readme_table_of_classical_checks_is_the_validation_table():
    """README's table of classical checks is made from docs/validation.md by the script that
    writes both (benchmarks/classical_checks.py), row for row: never edited by hand."""
    import importlib.util

    path = Path(__file__).resolve().parents[1] / "benchmarks" / "classical_checks.py"
    spec = importlib.util.spec_from_file_location("classical_checks_script", path)
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    validation = script.OUT.read_text()
    readme = script.README.read_text()
    assert script.with_readme_block(readme, script.readme_block(validation)) == readme
    rows = [ln for ln in validation.splitlines() if ln.startswith("| ") and " | " in ln]
    assert readme.count("\n| ") >= len(rows) - 1  # every check (header row included)
