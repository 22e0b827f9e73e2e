"""The whitelist expression parser: correct values, every forbidden construct rejected, and
property tests that hostile text never escapes as anything but ExpressionError."""

from __future__ import annotations

import os
import pickle
import sys

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from derod.errors import DerodError, ExpressionError
from derod.scene.expressions import Expression, parse_expression

S = np.linspace(0.0, 130.0, 17)
L = 130.0


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("1 + 0.007*s", lambda s, L: 1 + 0.007 * s),
        ("0.9*(1 + 0.007*s)", lambda s, L: 0.9 * (1 + 0.007 * s)),
        ("1 + 0.1*sin(0.04*s + 2)", lambda s, L: 1 + 0.1 * np.sin(0.04 * s + 2)),
        (
            "exp(-s/L) + sqrt(s + 1) - log(1 + s)",
            lambda s, L: np.exp(-s / L) + np.sqrt(s + 1) - np.log(1 + s),
        ),
        (
            "cos(pi*s/L)**2 + tan(s/L/2) + tanh(s - 3)",
            lambda s, L: np.cos(np.pi * s / L) ** 2 + np.tan(s / L / 2) + np.tanh(s - 3),
        ),
        ("abs(s - L/2) + e", lambda s, L: np.abs(s - L / 2) + np.e),
        ("-s + +2 - -3", lambda s, L: -s + 2 + 3),
        ("2**-1 * s**0.5", lambda s, L: 0.5 * np.sqrt(s)),
        ("2**3**2", lambda s, L: np.full_like(s, 2.0**9)),  # ** is right-associative
        ("L/2", lambda s, L: np.full_like(s, L / 2)),
        ("7", lambda s, L: np.full_like(s, 7.0)),
        ("1e-3", lambda s, L: np.full_like(s, 1e-3)),
    ],
)
def test_values_match_numpy(text, expected):
    expr = parse_expression(text)
    got = expr(S, L)
    assert got.dtype == np.float64 and got.shape == S.shape
    np.testing.assert_allclose(got, expected(S, L), rtol=1e-14, atol=1e-14)


def test_constant_fills_the_shape_of_s():
    s = np.zeros((3, 4))
    got = parse_expression("2*pi")(s, 1.0)
    assert got.shape == (3, 4) and got.dtype == np.float64
    assert np.all(got == 2 * np.pi)
    got[0, 0] = 0.0  # a fresh array, not a read-only broadcast view


def test_attributes_names_bind_and_pickle():
    expr = parse_expression(" 1 + 0.1*sin(s/L) ", where="rod.bending")
    assert isinstance(expr, Expression)
    assert expr.text == "1 + 0.1*sin(s/L)"
    assert expr.names == frozenset({"s", "L", "sin"})
    assert parse_expression("L*2").names == frozenset({"L"})
    bound = expr.bind(130.0)
    np.testing.assert_array_equal(bound(S), expr(S, 130.0))
    again = pickle.loads(pickle.dumps(bound))
    np.testing.assert_array_equal(again(S), expr(S, 130.0))
    assert pickle.loads(pickle.dumps(expr)) == expr


def test_error_is_a_value_error():
    assert issubclass(ExpressionError, DerodError) and issubclass(ExpressionError, ValueError)


def test_message_names_where_text_and_what_is_allowed():
    with pytest.raises(ExpressionError) as info:
        parse_expression("os.system('x')", where="rod.bending")
    msg = str(info.value)
    assert msg.startswith("rod.bending: ")
    assert "name 'os' is not allowed" in msg
    assert "os.system('x')" in msg
    assert "allowed: " in msg and "sin()" in msg and "pi" in msg


FORBIDDEN = [
    ("__import__('os')", "name '__import__' is not allowed"),
    ("().__class__", "attribute access '.__class__'"),
    ("().__class__.__bases__[0].__subclasses__()", "attribute access '.__class__'"),
    ("s.real", "attribute access '.real'"),
    ("open('x')", "name 'open' is not allowed"),
    ("lambda: 1", "lambda"),
    ("[1][0]", "subscript"),
    ("s[0]", "subscript"),
    ("'a'", "string 'a' is not allowed"),
    ("b'a'", "string"),
    ("f'{s}'", "f-string"),
    ("9**9**9", "too large"),
    ("s**1e300", "exponent 1e300 too large (|p| <= 64)"),
    ("s**-65", "exponent -65 too large"),
    ("2**(8*9)", "exponent 8*9 = 72 too large"),
    ("1" + "0" * 400, "is too large"),
    ("1e999", "is too large"),
    ("s if s else 1", "conditional expression"),
    ("s < 1", "comparison"),
    ("s == s", "comparison"),
    ("s and 1", "boolean operator"),
    ("not s", "operator 'not'"),
    ("~s", "operator '~'"),
    ("s // 2", "operator '//'"),
    ("s % 2", "operator '%'"),
    ("s @ s", "operator '@'"),
    ("sin(s, s)", "sin() takes exactly one argument"),
    ("sin()", "sin() takes exactly one argument"),
    ("sin(*s)", "sin() takes exactly one argument"),
    ("sin(x=s)", "keyword arguments"),
    ("sin(s, x=1)", "keyword arguments"),
    ("foo(s)", "name 'foo' is not allowed"),
    ("eval('1')", "name 'eval' is not allowed"),
    ("pi(2)", "'pi' is not a function"),
    ("sin", "function 'sin' must be called"),
    ("sin(s)(s)", "call of 'sin(s)'"),
    ("(x := 1)", "name 'x' is not allowed"),
    ("(s, s)", "tuple"),
    ("[s for s in s]", "comprehension"),
    ("{1: 2}", "dict"),
    ("True", "bool constant"),
    ("None", "NoneType constant"),
    ("1j", "complex constant"),
    ("...", "ellipsis constant"),
    ("__builtins__", "name '__builtins__' is not allowed"),
    ("S", "name 'S' is not allowed"),
    ("", "empty expression"),
    ("   ", "empty expression"),
    ("1 +", "cannot parse"),
    ("import os", "cannot parse"),
    ("s\x00", "cannot parse"),
    ("s" + "+s" * 249, "nested more than 40 levels"),  # 499 characters, 250 levels
    ("s" + "+s" * 250, "is 501 characters long (at most 500)"),
    ("(" * 201 + "s" + ")" * 201, "cannot parse"),  # the parser's own nesting limit
    ("(s := 1)", "assignment expression"),
    ("-" * 60 + "s", "nested more than 40 levels"),
    ("sin(" * 45 + "s" + ")" * 45, "nested more than 40 levels"),
    ("+".join(["s*s"] * 70), "more than 200 syntax nodes"),
]


@pytest.mark.parametrize(("text", "fragment"), FORBIDDEN, ids=[t[:30] for t, _ in FORBIDDEN])
def test_forbidden_constructs(text, fragment):
    with pytest.raises(ExpressionError) as info:
        parse_expression(text, where="rod.twisting")
    msg = str(info.value)
    assert msg.startswith("rod.twisting: ")
    assert fragment in msg
    assert "\n" not in msg


@pytest.mark.parametrize(
    ("text", "fragment"),
    [
        ("1/0", "at s=0"),
        ("1/(s - 1)", "at s=1"),
        ("log(-s-1)", "got nan"),
        ("sqrt(s - 0.5)", "at s=0"),
        ("exp(1000*s)", "at s=0.75"),
        ("(-1)**s", "at s=0.25"),
        ("s**L", None),  # 1-d L: fine, checked below
    ],
)
def test_evaluation_errors(text, fragment):
    s = np.linspace(0.0, 1.0, 5)
    expr = parse_expression(text, where="rod.bending")
    if fragment is None:
        assert np.all(np.isfinite(expr(s, 1.0)))
        return
    with pytest.raises(ExpressionError) as info:
        expr(s, 1.0)
    msg = str(info.value)
    assert msg.startswith("rod.bending: ") and text in msg and "is not finite" in msg
    assert fragment in msg


def test_huge_intermediate_overflow_is_an_error_not_a_warning():
    expr = parse_expression("exp(exp(exp(s + 10)))")
    with pytest.raises(ExpressionError, match="not finite"):
        expr(np.array([0.0, 1.0]), 1.0)


# --------------------------------------------------------------------------------------------
# property tests: anything in, Expression or ExpressionError out; nothing else happens

HOSTILE_TOKENS = [
    "os",
    "sys",
    "__class__",
    "__import__",
    "__builtins__",
    "__subclasses__",
    "open",
    "eval",
    "exec",
    "compile",
    "globals",
    "lambda",
    "import",
    "yield",
    "await",
    "if",
    "else",
    "for",
    "in",
    "not",
    "and",
    "or",
    "is",
    "None",
    "True",
    "s",
    "L",
    "pi",
    "e",
    "x",
    "_",
    "sin",
    "cos",
    "exp",
    "log",
    "sqrt",
    "tanh",
    "abs",
    ".",
    ",",
    ":",
    ";",
    "(",
    ")",
    "[",
    "]",
    "{",
    "}",
    "'",
    '"',
    "f'",
    "b'",
    "\\",
    "#",
    "@",
    "=",
    ":=",
    "==",
    "<",
    ">",
    "+",
    "-",
    "*",
    "/",
    "**",
    "//",
    "%",
    "~",
    "^",
    "|",
    "&",
    "!",
    "0",
    "1",
    "2",
    "9",
    "64",
    "65",
    "0.5",
    "1e300",
    "1e-300",
    "1j",
    "0x10",
    "1_000",
    " ",
    "\n",
    "\t",
    "...",
]
soups = st.lists(st.sampled_from(HOSTILE_TOKENS), max_size=40).map("".join)
EVAL_S = np.linspace(0.0, 1.0, 5)


def safe_settings(n: int) -> settings:
    # database=None: the tests chdir into an empty tmp dir and check that it stays empty
    return settings(
        max_examples=n,
        deadline=None,
        database=None,
        suppress_health_check=[HealthCheck.function_scoped_fixture],
    )


def _check(text: str) -> None:
    try:
        expr = parse_expression(text)
    except ExpressionError:
        return
    assert isinstance(expr, Expression)
    try:
        value = expr(EVAL_S, 1.0)
    except ExpressionError:
        return
    assert value.shape == EVAL_S.shape and value.dtype == np.float64
    assert np.all(np.isfinite(value))


def _warm_up() -> None:
    for text in ("sin(s)+cos(s)+tan(s)+exp(s)+log(s+1)+sqrt(s)+tanh(s)+abs(s)+pi+e", "1/0"):
        _check(text)


def _guarded(text: str, cwd) -> None:
    before = set(sys.modules)
    _check(text)
    assert set(sys.modules) - before == set()
    assert os.listdir(cwd) == []


@safe_settings(250)
@given(text=st.text(max_size=80))
def test_random_text_is_safe(text, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    _warm_up()
    _guarded(text, tmp_path)


@safe_settings(300)
@given(text=soups)
def test_hostile_token_soup_is_safe(text, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    _warm_up()
    _guarded(text, tmp_path)


ATOMS = st.sampled_from(["s", "L", "pi", "e", "0", "1", "2", "0.5", "1e300", "64", "-1"])


def _grow(children):
    binary = st.tuples(children, st.sampled_from(["+", "-", "*", "/", "**"]), children).map(
        lambda t: f"({t[0]}{t[1]}{t[2]})"
    )
    calls = st.tuples(
        st.sampled_from(["sin", "cos", "tan", "exp", "log", "sqrt", "tanh", "abs", "-"]), children
    ).map(lambda t: f"{t[0]}({t[1]})")
    return binary | calls


@safe_settings(250)
@given(text=st.recursive(ATOMS, _grow, max_leaves=25))
def test_random_valid_grammar_gives_finite_values_or_expression_error(text, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    _warm_up()
    _guarded(text, tmp_path)
