"""One owner for each concept: the outcome words, the solver options, the module sizes."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1] / "derod"
OUTCOME_WORDS = {"converged", "failed", "interrupted", "done", "stopped", "error"}


def _modules():
    for p in sorted(ROOT.rglob("*.py")):
        rel = p.relative_to(ROOT)
        if rel.parts[0] not in ("kernels", "scenes"):  # the tree's symlinks, not derod's own
            yield rel.as_posix(), p


def _outcome_literals(path: Path) -> list[tuple[int, str]]:
    """String constants equal to an outcome word that are not a dict key, a subscript, a
    ``.get``/``.pop`` key, a docstring or a record's field names (``*_FIELDS``)."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    skip: set[int] = set()
    for n in ast.walk(tree):
        if isinstance(n, ast.Dict):
            skip.update(id(k) for k in n.keys if k is not None)
        elif isinstance(n, ast.Subscript):
            skip.add(id(n.slice))
        elif isinstance(n, ast.Expr) and isinstance(n.value, ast.Constant):
            skip.add(id(n.value))
        elif isinstance(n, ast.Assign) and any(getattr(t, "id", "").endswith("FIELDS")
                                               for t in n.targets):
            skip.update(id(c) for c in ast.walk(n.value))
        elif isinstance(n, ast.Call) and getattr(n.func, "attr", None) in ("get", "pop",
                                                                            "setdefault"):
            if n.args:
                skip.add(id(n.args[0]))
    return [(n.lineno, n.value) for n in ast.walk(tree)
            if isinstance(n, ast.Constant) and isinstance(n.value, str)
            and n.value in OUTCOME_WORDS and id(n) not in skip]


def test_outcome_words_have_one_owner():
    """Every outcome word (of a solve, a continuation, a sweep record) is spelled once, in
    derod/solvers/result.py; the others import it."""
    bad = [f"{rel}:{line} {word!r}" for rel, p in _modules() if rel != "solvers/result.py"
           for line, word in _outcome_literals(p)]
    assert not bad, bad


def test_study_outcomes_are_documented_words():
    from derod.solvers import result

    assert set(result.OUTCOMES) == {result.CONVERGED, result.FAILED, result.INTERRUPTED}
    assert set(result.STUDY_OUTCOMES) == {result.DONE, result.STOPPED, result.FAILED,
                                          result.ERROR}
