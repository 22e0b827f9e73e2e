"""Safe arithmetic expressions in ``s`` (arc length) and ``L`` (rod length).

Scene files give stiffness profiles as text, e.g. ``bending = "1 + 0.1*sin(0.04*s + 2)"``.
:func:`parse_expression` turns such text into an :class:`Expression`, a callable
``expr(s, L) -> ndarray``. Nothing is ever executed: :func:`ast.parse` only builds the syntax
tree, which is then walked with an explicit whitelist and turned into a tree of numpy
operations. Allowed:

- numbers (``2``, ``0.007``, ``1e-3``; not booleans, complex numbers or strings);
- the names ``s``, ``L``, ``pi``, ``e``;
- ``+ - * / **`` and unary ``-``/``+``, parentheses;
- the functions ``sin cos tan exp log sqrt tanh abs``, each with one positional argument.

Anything else (attributes, subscripts, other names, keywords, comparisons, conditionals,
lambdas, strings, …) raises :class:`~derod.errors.ExpressionError` naming what is wrong and
what is allowed. Texts longer than 500 characters, trees of more than 200 nodes or deeper
than 40 levels, and constant exponents with ``|p| > 64`` are rejected before evaluation.
Evaluation runs with floating-point warnings silenced and raises ``ExpressionError`` if the
result is not finite anywhere (division by zero, ``log`` of a negative number, overflow), naming
the first ``s`` where that happens.
"""

from __future__ import annotations

import ast
import functools
import math
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from derod.errors import ExpressionError

__all__ = [
    "ALLOWED_FUNCTIONS",
    "ALLOWED_NAMES",
    "BoundExpression",
    "Expression",
    "MAX_DEPTH",
    "MAX_EXPONENT",
    "MAX_LENGTH",
    "MAX_NODES",
    "parse_expression",
]

MAX_LENGTH = 500
MAX_NODES = 200
MAX_DEPTH = 40
MAX_EXPONENT = 64.0

#: variables and constants an expression may use
ALLOWED_NAMES: tuple[str, ...] = ("s", "L", "pi", "e")
#: functions an expression may call (one positional argument each)
ALLOWED_FUNCTIONS: dict[str, Callable[[np.ndarray], np.ndarray]] = {
    "sin": np.sin,
    "cos": np.cos,
    "tan": np.tan,
    "exp": np.exp,
    "log": np.log,
    "sqrt": np.sqrt,
    "tanh": np.tanh,
    "abs": np.abs,
}
_CONSTANTS = {"pi": np.float64(math.pi), "e": np.float64(math.e)}
_BINOPS = {
    ast.Add: np.add,
    ast.Sub: np.subtract,
    ast.Mult: np.multiply,
    ast.Div: np.divide,
    ast.Pow: np.power,
}
_UNARYOPS = {ast.USub: np.negative, ast.UAdd: np.positive}
_OPERATOR_SYMBOLS = {
    ast.FloorDiv: "//",
    ast.Mod: "%",
    ast.MatMult: "@",
    ast.LShift: "<<",
    ast.RShift: ">>",
    ast.BitOr: "|",
    ast.BitXor: "^",
    ast.BitAnd: "&",
    ast.Invert: "~",
    ast.Not: "not",
}

ALLOWED_TEXT = "allowed: numbers, s, L, pi, e, + - * / ** and parentheses, " + ", ".join(
    f"{name}()" for name in ALLOWED_FUNCTIONS
)

# An evaluation node: (s, L) -> float64 array or scalar.
_Node = Callable[[np.ndarray, np.float64], "np.ndarray | np.float64"]


def _show(text: str, limit: int = 80) -> str:
    """The text on one printable line, shortened to ``limit`` characters."""
    flat = "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)
    if len(flat) > limit:
        flat = flat[: limit - 3] + "..."
    return flat


def _num(value: float) -> str:
    return f"{float(value):.6g}"


def _rebuild(text: str, where: str) -> Expression:
    return parse_expression(text, where=where)


@dataclass(frozen=True)
class Expression:
    """A parsed expression; call it as ``expr(s, L)``.

    ``text`` is the source text, ``names`` the identifiers it uses (variables, constants and
    functions, e.g. ``frozenset({"s", "sin"})``), ``where`` the label used in error messages.
    """

    text: str
    names: frozenset[str]
    where: str = field(default="expression", compare=False)
    _fn: _Node = field(default=None, repr=False, compare=False)  # type: ignore[assignment]

    @property
    def depends_on_s(self) -> bool:
        return "s" in self.names

    def __call__(self, s: np.ndarray, L: float) -> np.ndarray:
        """Evaluate at arc lengths ``s`` for rod length ``L``; a float64 array of s's shape.

        Raises :class:`ExpressionError` if the value is not finite somewhere.
        """
        s_arr = np.asarray(s, dtype=np.float64)
        L_val = np.float64(L)
        with np.errstate(all="ignore"):
            value = self._fn(s_arr, L_val)
            out = np.array(np.broadcast_to(value, s_arr.shape), dtype=np.float64)
        if not np.all(np.isfinite(out)):
            flat = out.ravel()
            k = int(np.flatnonzero(~np.isfinite(flat))[0])
            s_bad = np.broadcast_to(s_arr, out.shape).ravel()[k] if out.size else np.nan
            raise ExpressionError(
                f'{self.where}: "{_show(self.text)}" is not finite at s={_num(s_bad)} '
                f"(L={_num(L_val)}): got {flat[k]} (division by zero, log or sqrt of a "
                "negative number, or overflow?)"
            )
        return out

    def bind(self, L: float) -> BoundExpression:
        """The expression as a function of ``s`` alone, for a rod of length ``L``."""
        return BoundExpression(self, float(L))

    def __reduce__(self):  # closures do not pickle; rebuild from the text
        return (_rebuild, (self.text, self.where))


@dataclass(frozen=True)
class BoundExpression:
    """An :class:`Expression` with ``L`` fixed: ``f(s) -> ndarray`` (picklable)."""

    expression: Expression
    L: float

    @property
    def text(self) -> str:
        return self.expression.text

    def __call__(self, s: np.ndarray) -> np.ndarray:
        return self.expression(s, self.L)

    def scalar(self, s: float) -> float:
        """The value at one arc length, without the finiteness check of ``__call__`` (for an
        ODE right-hand side over a range where the values were checked already); numpy's
        floating-point warnings as the caller's ``np.errstate`` sets them."""
        return float(self.expression._fn(np.float64(s), np.float64(self.L)))


def parse_expression(text: str, *, where: str = "expression") -> Expression:
    """Parse ``text`` into an :class:`Expression` of ``s`` and ``L``.

    Raises :class:`~derod.errors.ExpressionError` (message starting with ``where``) for
    anything outside the whitelist described in the module docstring.
    """
    if not isinstance(text, str):
        raise ExpressionError(f"{where}: expected an expression as text, got {text!r}")
    return _parse(text, where)


@functools.lru_cache(maxsize=512)
def _parse(text: str, where: str) -> Expression:
    """:func:`parse_expression` of a string, memoized (an Expression is immutable and its
    closures pure; a family of scenes re-reads the same texts at every member). Errors are
    raised again at every call, not cached."""
    if len(text) > MAX_LENGTH:
        raise ExpressionError(
            f'{where}: expression "{_show(text, 40)}" is {len(text)} characters long '
            f"(at most {MAX_LENGTH})"
        )
    source = text.strip()
    if not source:
        raise ExpressionError(f"{where}: empty expression ({ALLOWED_TEXT})")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # e.g. invalid escape sequences in strings
            tree = ast.parse(source, mode="eval")
    except (SyntaxError, ValueError, RecursionError, MemoryError) as exc:
        reason = getattr(exc, "msg", None) or type(exc).__name__
        raise ExpressionError(
            f'{where}: cannot parse "{_show(source)}": {_show(str(reason))} ({ALLOWED_TEXT})'
        ) from None
    return _Builder(source, where).build(tree)


class _Builder:
    """Checks the tree against the whitelist and turns it into numpy closures."""

    def __init__(self, text: str, where: str) -> None:
        self.text = text
        self.where = where
        self.names: set[str] = set()

    def fail(self, problem: str) -> ExpressionError:
        return ExpressionError(f'{self.where}: {problem} in "{_show(self.text)}" ({ALLOWED_TEXT})')

    def segment(self, node: ast.AST) -> str:
        seg = ast.get_source_segment(self.text, node)
        return _show(seg if seg is not None else type(node).__name__, 40)

    def build(self, tree: ast.Expression) -> Expression:
        self.check_size(tree)
        self.check_names(tree)
        fn = self.node(tree.body)
        return Expression(self.text, frozenset(self.names), self.where, fn)

    def check_size(self, tree: ast.AST) -> None:
        count = 0
        stack: list[tuple[ast.AST, int]] = [(tree, 1)]
        while stack:
            node, depth = stack.pop()
            count += 1
            if count > MAX_NODES:
                raise self.fail(f"expression has more than {MAX_NODES} syntax nodes")
            if depth > MAX_DEPTH:
                raise self.fail(f"expression is nested more than {MAX_DEPTH} levels deep")
            stack.extend((child, depth + 1) for child in ast.iter_child_nodes(node))

    def check_names(self, tree: ast.AST) -> None:
        """Report the first (in reading order) name that is not allowed, then attributes."""
        bad = [
            node
            for node in ast.walk(tree)
            if isinstance(node, ast.Name)
            and node.id not in ALLOWED_NAMES
            and node.id not in ALLOWED_FUNCTIONS
        ]
        if bad:
            first = min(bad, key=lambda n: (n.lineno, n.col_offset))
            raise self.fail(f"name '{_show(first.id, 40)}' is not allowed")
        attributes = [node for node in ast.walk(tree) if isinstance(node, ast.Attribute)]
        if attributes:  # the innermost first: ().__class__ before .__bases__
            first = min(attributes, key=lambda n: (n.end_lineno, n.end_col_offset))
            raise self.fail(f"attribute access '.{_show(first.attr, 40)}' is not allowed")

    def node(self, node: ast.AST) -> _Node:
        if isinstance(node, ast.Constant):
            return self.constant(node)
        if isinstance(node, ast.Name):
            return self.name(node)
        if isinstance(node, ast.BinOp):
            return self.binop(node)
        if isinstance(node, ast.UnaryOp):
            op = _UNARYOPS.get(type(node.op))
            if op is None:
                raise self.fail(self.bad_operator(node.op, node))
            operand = self.node(node.operand)
            return lambda s, L: op(operand(s, L))
        if isinstance(node, ast.Call):
            return self.call(node)
        raise self.fail(self.describe(node))

    def describe(self, node: ast.AST) -> str:
        seg = self.segment(node)
        kinds = {
            ast.Attribute: "attribute access",
            ast.Subscript: "subscript",
            ast.Lambda: "lambda",
            ast.IfExp: "conditional expression",
            ast.Compare: "comparison",
            ast.BoolOp: "boolean operator",
            ast.NamedExpr: "assignment expression",
            ast.Starred: "starred expression",
            ast.JoinedStr: "f-string",
            ast.List: "list",
            ast.Tuple: "tuple",
            ast.Dict: "dict",
            ast.Set: "set",
            ast.ListComp: "comprehension",
            ast.SetComp: "comprehension",
            ast.DictComp: "comprehension",
            ast.GeneratorExp: "comprehension",
        }
        kind = kinds.get(type(node), type(node).__name__)
        if isinstance(node, ast.Attribute):
            return f"attribute access '.{_show(node.attr, 40)}' is not allowed"
        return f"{kind} '{seg}' is not allowed"

    def bad_operator(self, op: ast.AST, node: ast.AST) -> str:
        symbol = _OPERATOR_SYMBOLS.get(type(op), type(op).__name__)
        return f"operator '{symbol}' in '{self.segment(node)}' is not allowed"

    def constant(self, node: ast.Constant) -> _Node:
        value = node.value
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            if isinstance(value, (str, bytes)):
                raise self.fail(f"string {self.segment(node)} is not allowed")
            kind = type(value).__name__
            raise self.fail(f"{kind} constant '{self.segment(node)}' is not allowed")
        try:
            number = np.float64(float(value))
        except OverflowError:
            number = np.float64(np.inf)
        if not np.isfinite(number):
            raise self.fail(f"number '{self.segment(node)}' is too large")
        return lambda s, L: number

    def name(self, node: ast.Name) -> _Node:
        ident = node.id
        if ident in ALLOWED_FUNCTIONS:
            raise self.fail(f"function '{ident}' must be called, as in {ident}(s)")
        self.names.add(ident)
        if ident == "s":
            return lambda s, L: s
        if ident == "L":
            return lambda s, L: L
        value = _CONSTANTS[ident]
        return lambda s, L: value

    def binop(self, node: ast.BinOp) -> _Node:
        op = _BINOPS.get(type(node.op))
        if op is None:
            raise self.fail(self.bad_operator(node.op, node))
        left = self.node(node.left)
        right = self.node(node.right)
        if isinstance(node.op, ast.Pow):
            self.check_exponent(node.right, right)
        return lambda s, L: op(left(s, L), right(s, L))

    def check_exponent(self, node: ast.AST, fn: _Node) -> None:
        """Reject constant exponents with |p| > MAX_EXPONENT (they only overflow)."""
        if any(isinstance(n, ast.Name) and n.id in ("s", "L") for n in ast.walk(node)):
            return
        with np.errstate(all="ignore"):
            p = np.float64(fn(np.zeros(1), np.float64(1.0)))
        seg = self.segment(node)
        literal = isinstance(node, ast.Constant) or (
            isinstance(node, ast.UnaryOp) and isinstance(node.operand, ast.Constant)
        )
        shown = seg if literal else f"{seg} = {_num(p)}"
        if not np.isfinite(p) or abs(p) > MAX_EXPONENT:
            raise self.fail(f"exponent {shown} too large (|p| <= {MAX_EXPONENT:g})")

    def call(self, node: ast.Call) -> _Node:
        if not isinstance(node.func, ast.Name):
            raise self.fail(f"call of '{self.segment(node.func)}' is not allowed")
        ident = node.func.id
        func = ALLOWED_FUNCTIONS.get(ident)
        if func is None:  # a constant or variable being called
            raise self.fail(f"'{ident}' is not a function")
        if node.keywords:
            raise self.fail(f"keyword arguments in '{self.segment(node)}' are not allowed")
        if len(node.args) != 1 or isinstance(node.args[0], ast.Starred):
            raise self.fail(f"{ident}() takes exactly one argument, got '{self.segment(node)}'")
        self.names.add(ident)
        arg = self.node(node.args[0])
        return lambda s, L: func(arg(s, L))
