"""The text of a constraint phi(x, y, z, t): parsed safely into a SymPy expression.

The text must be one line of the printable ASCII characters the grammar needs
(:data:`ALLOWED_CHARACTERS`: no comments, quotes, newlines or control characters) nested at
most :data:`MAX_NESTING` levels deep, and its syntax tree admits only numbers, the symbols
``x, y, z, t``, arithmetic (``+ - * / ** ^``) and calls of the elementary functions in
:data:`FUNCTIONS`; nothing else reaches SymPy's parser. This is pure text handling (no model):
the arm reader checks a task's constraint with it when the file is loaded, and
:class:`modelgen.analysis.constraint.Constraint` builds on it.
"""

from __future__ import annotations

import ast
import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import sympy as sp
from sympy.parsing.sympy_parser import auto_number, convert_xor, parse_expr

from ..errors import ConstraintError

#: The symbols a constraint may use: end-effector position [m] and time [s].
X, Y, Z, T = sp.symbols("x y z t", real=True)
SYMBOLS: dict[str, sp.Symbol] = {"x": X, "y": Y, "z": Z, "t": T}
#: The functions a constraint may call.
FUNCTIONS: dict[str, Any] = {
    "sin": sp.sin, "cos": sp.cos, "tan": sp.tan, "exp": sp.exp, "log": sp.log,
    "sqrt": sp.sqrt, "Abs": sp.Abs, "asin": sp.asin, "acos": sp.acos, "atan": sp.atan,
    "sinh": sp.sinh, "cosh": sp.cosh, "tanh": sp.tanh,
}
#: The named constants a constraint may use.
CONSTANTS: dict[str, Any] = {"pi": sp.pi, "E": sp.E}
#: The longest expression accepted [characters].
MAX_LENGTH = 2000
#: The deepest nesting accepted: levels of parentheses (calls included) in the text, and of
#: calls, powers, signs and operators inside operands in the syntax tree (a long flat sum or
#: product counts as one level).
MAX_NESTING = 32
#: The characters a constraint may contain: what the grammar needs, one line of printable ASCII.
ALLOWED_CHARACTERS = frozenset("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ"
                               "0123456789 .,+-*/^()")

_BINOPS = (ast.Add, ast.Sub, ast.Mult, ast.Div, ast.Pow, ast.BitXor)
_UNARYOPS = (ast.UAdd, ast.USub)
_ALLOWED_TEXT = ("allowed: numbers, x, y, z, t, + - * / ** ^, parentheses, the functions "
                 + ", ".join(FUNCTIONS) + " and the constants pi, E")


def _fail(text: str, problem: str) -> ConstraintError:
    shown = text if len(text) <= 80 else text[:77] + "..."
    return ConstraintError(f"constraint {shown!r}: {problem}")


def _check_characters(text: str, allowed: frozenset[str] | None = None) -> None:
    """Refuse any character outside ``allowed`` (default: printable ASCII but ``#``), naming it
    and its column."""
    for column, char in enumerate(text, start=1):
        if (char in allowed) if allowed is not None else (" " <= char <= "~" and char != "#"):
            continue
        if char == "#":
            what = "a comment ('#')"
        elif char in "\n\r":
            what = f"a line break ({char!r})"
        else:
            what = f"the character {char!r} (U+{ord(char):04X})"
        raise _fail(text, f"{what} at column {column} is not allowed: a constraint is one line "
                          "of letters, digits, spaces and . , + - * / ^ ( )")


def _check_parentheses(text: str) -> None:
    depth = 0
    for column, char in enumerate(text, start=1):
        depth += (char == "(") - (char == ")")
        if depth > MAX_NESTING:
            raise _fail(text, f"nested more than {MAX_NESTING} levels of parentheses deep "
                              f"(at column {column})")


def _literal(node: ast.AST) -> float | None:
    """The value of a subtree made of numbers and arithmetic only (None if it has a name).

    Raises OverflowError/ZeroDivisionError/ValueError for numbers that are too large or
    undefined, which guards the parser against ``9**9**9`` and the like."""
    if isinstance(node, ast.Constant):
        return float(node.value)
    if isinstance(node, ast.UnaryOp):
        value = _literal(node.operand)
        return None if value is None else (-value if isinstance(node.op, ast.USub) else value)
    if isinstance(node, ast.BinOp):
        left, right = _literal(node.left), _literal(node.right)
        if left is None or right is None:
            return None
        if isinstance(node.op, ast.Add):
            return left + right
        if isinstance(node.op, ast.Sub):
            return left - right
        if isinstance(node.op, ast.Mult):
            return left * right
        if isinstance(node.op, ast.Div):
            return left / right
        result = math.pow(left, right)  # Pow or BitXor (both powers here)
        if not math.isfinite(result):
            raise OverflowError
        return result
    return None


_FLAT = (ast.Add, ast.Sub, ast.Mult, ast.Div)


def _children(node: ast.AST) -> list[tuple[ast.AST, int]]:
    """The operands of ``node`` with the nesting they add: 0 for the left operand of a flat
    chain (``a + b + c`` is one level), else 1."""
    if isinstance(node, ast.Expression):
        return [(node.body, 0)]
    if isinstance(node, ast.BinOp):
        flat = isinstance(node.op, _FLAT) and isinstance(node.left, ast.BinOp) \
            and isinstance(node.left.op, _FLAT)
        return [(node.left, 0 if flat else 1), (node.right, 1)]
    if isinstance(node, ast.UnaryOp):
        return [(node.operand, 1)]
    if isinstance(node, ast.Call):
        return [(node.args[0], 1)]
    return []


def _check_tree(text: str, tree: ast.AST) -> None:
    """Check every node (:func:`_check_node`) and the nesting depth, without recursion."""
    stack: list[tuple[ast.AST, int]] = [(tree, 0)]
    while stack:
        node, depth = stack.pop()
        if depth > MAX_NESTING:
            raise _fail(text, f"nested more than {MAX_NESTING} levels deep (calls, powers, "
                              "signs and operands)")
        _check_node(text, node)
        stack.extend(reversed([(child, depth + extra) for child, extra in _children(node)]))


def _check_node(text: str, node: ast.AST) -> None:
    """Admit only numbers, allowed names, arithmetic and calls of allowed functions (this node;
    :func:`_check_tree` visits the operands)."""
    if isinstance(node, ast.Expression):
        return
    if isinstance(node, ast.Constant):
        if isinstance(node.value, bool) or not isinstance(node.value, (int, float)):
            raise _fail(text, f"{node.value!r} is not a real number; {_ALLOWED_TEXT}")
    elif isinstance(node, ast.Name):
        if node.id in FUNCTIONS:
            raise _fail(text, f"the function {node.id!r} must be called, e.g. {node.id}(x)")
        if node.id not in SYMBOLS and node.id not in CONSTANTS:
            raise _fail(text, f"unknown name {node.id!r}; {_ALLOWED_TEXT}")
    elif isinstance(node, ast.BinOp):
        if not isinstance(node.op, _BINOPS):
            raise _fail(text, f"the operator {type(node.op).__name__} is not allowed; "
                              f"{_ALLOWED_TEXT}")
        if isinstance(node.op, (ast.Pow, ast.BitXor)):
            try:
                _literal(node)
            except (OverflowError, ValueError, ZeroDivisionError, RecursionError):
                raise _fail(text, "a power of numbers is too large or undefined") from None
    elif isinstance(node, ast.UnaryOp):
        if not isinstance(node.op, _UNARYOPS):
            raise _fail(text, f"the operator {type(node.op).__name__} is not allowed; "
                              f"{_ALLOWED_TEXT}")
    elif isinstance(node, ast.Call):
        if isinstance(node.func, ast.Attribute):
            raise _fail(text, "attribute access ('.') is not allowed; " + _ALLOWED_TEXT)
        if not isinstance(node.func, ast.Name):
            raise _fail(text, "only the elementary functions may be called; " + _ALLOWED_TEXT)
        if node.func.id not in FUNCTIONS:
            raise _fail(text, f"unknown function {node.func.id!r}; {_ALLOWED_TEXT}")
        if node.keywords or len(node.args) != 1 or isinstance(node.args[0], ast.Starred):
            raise _fail(text, f"{node.func.id}() takes exactly one argument")
    elif isinstance(node, ast.Attribute):
        raise _fail(text, "attribute access ('.') is not allowed; " + _ALLOWED_TEXT)
    elif isinstance(node, ast.Lambda):
        raise _fail(text, "'lambda' is not allowed; " + _ALLOWED_TEXT)
    elif isinstance(node, ast.Compare):
        raise _fail(text, "write phi, not an equation or comparison: 'y - 0.375' means "
                          "y - 0.375 = 0")
    else:
        raise _fail(text, f"{type(node).__name__} is not allowed; {_ALLOWED_TEXT}")


def parse_constraint(text: Any) -> sp.Expr:
    """Parse ``text`` into a SymPy expression in x, y, z, t, or raise ConstraintError.

    The text must be one line of :data:`ALLOWED_CHARACTERS` (no comments, quotes, newlines or
    control characters: the message names the first other character and its column), nested
    at most :data:`MAX_NESTING` levels deep, depend on the position (x, y or z) and evaluate
    to a real expression."""
    if not isinstance(text, str):
        raise ConstraintError(f"a constraint must be an expression string, got {text!r}")
    if not text.strip():
        raise ConstraintError("the constraint expression is empty")
    if len(text) > MAX_LENGTH:
        raise _fail(text[:40] + "...", f"longer than {MAX_LENGTH} characters")
    # What the syntax tree never shows (comments, line breaks, control characters) first;
    # then the syntax; then every character must be one the grammar needs.
    _check_characters(text)
    if "=" in text and "==" not in text and "<=" not in text and ">=" not in text:
        raise _fail(text, "write phi, not an equation: 'y - 0.375' means y - 0.375 = 0")
    _check_parentheses(text)
    try:
        tree = ast.parse(text.strip(), mode="eval")
    except SyntaxError as exc:
        where = f" at column {exc.offset}" if exc.offset else ""
        raise _fail(text, f"does not parse ({exc.msg}{where})") from None
    except (ValueError, RecursionError, MemoryError) as exc:
        raise _fail(text, f"does not parse ({type(exc).__name__})") from None
    _check_tree(text, tree)
    _check_characters(text, ALLOWED_CHARACTERS)
    local_dict: dict[str, Any] = {**SYMBOLS, **FUNCTIONS, **CONSTANTS}
    global_dict: dict[str, Any] = {"__builtins__": {}, "Integer": sp.Integer, "Float": sp.Float,
                                   "Rational": sp.Rational}
    try:
        expr = parse_expr(text.strip(), local_dict=local_dict, global_dict=global_dict,
                          transformations=(auto_number, convert_xor))
    except Exception as exc:  # noqa: BLE001 - any parser failure is the user's input
        raise _fail(text, f"does not parse ({type(exc).__name__}: {exc})") from None
    if not isinstance(expr, sp.Expr):
        raise _fail(text, f"is not a scalar expression (got {type(expr).__name__})")
    if expr.has(sp.I, sp.zoo, sp.nan, sp.oo, -sp.oo):
        raise _fail(text, "is not a finite real expression")
    if not expr.free_symbols & {X, Y, Z}:
        raise _fail(text, "is constant in the position (it does not depend on x, y or z), "
                          "so it constrains nothing")
    return expr


def plane_expression(normal: Sequence[float], offset: float) -> str:
    """phi of the plane ``n . p = offset`` with ``n = normal / |normal|`` as text, e.g.
    ``"y - 0.375"`` for ``normal [0, 2, 0]``, ``offset 0.375`` [m]. ``normal`` must be three
    finite numbers, not all zero (raises ConstraintError)."""
    if isinstance(normal, str) or not isinstance(normal, Sequence) or len(normal) != 3:
        raise ConstraintError(f"a plane's normal must be 3 numbers, got {normal!r}")
    vec = [_finite(v, f"plane normal[{i}]") for i, v in enumerate(normal)]
    norm = math.sqrt(sum(v * v for v in vec))
    if norm < 1e-12:
        raise ConstraintError("a plane's normal must not be the zero vector")
    d = _finite(offset, "plane offset")
    terms = []
    for coefficient, name in zip((v / norm for v in vec), "xyz", strict=True):
        if coefficient == 0.0:
            continue
        c = float(coefficient)
        if c == 1.0:
            terms.append(f"+ {name}")
        elif c == -1.0:
            terms.append(f"- {name}")
        else:
            terms.append(f"{'+' if c > 0 else '-'} {abs(c)!r}*{name}")
    if d != 0.0:
        terms.append(f"{'-' if d > 0 else '+'} {abs(d)!r}")
    text = " ".join(terms)
    return text[2:] if text.startswith("+ ") else "-" + text[2:]


#: The NumPy functions of a constraint's elementary functions (the SymPy class names of
#: :data:`FUNCTIONS`, and ``sign``, which the derivative of ``Abs`` brings in).
NUMPY_FUNCTIONS: dict[str, Any] = {
    "sin": "sin", "cos": "cos", "tan": "tan", "exp": "exp", "log": "log", "sqrt": "sqrt",
    "Abs": "abs", "asin": "arcsin", "acos": "arccos", "atan": "arctan", "sinh": "sinh",
    "cosh": "cosh", "tanh": "tanh", "sign": "sign", "Pow": "power",
}


def tree_function(expr: sp.Expr, args: Sequence[sp.Symbol],
                  functions: Mapping[str, Any]) -> Callable[..., Any]:
    """A Python function of ``args`` that evaluates ``expr`` (a parsed constraint or one of its
    derivatives: numbers, ``args``, sums, products, powers and the functions named in
    ``functions``, by SymPy class name, powers by its ``Pow`` where it has one) on whatever
    values ``functions`` take: NumPy arrays
    (:data:`NUMPY_FUNCTIONS`, resolved on :mod:`numpy`) or CasADi scalars. The tree is walked
    once into nested closures, without SymPy's code printer; a node of another kind raises
    ``ValueError``."""
    index = {s: i for i, s in enumerate(args)}
    if functions is NUMPY_FUNCTIONS:
        import numpy as np

        functions = {name: getattr(np, attr) for name, attr in NUMPY_FUNCTIONS.items()}
    return _node_function(expr, index, functions, 0)


def evaluator(expr: sp.Expr, args: Sequence[sp.Symbol], functions: Mapping[str, Any],
              modules: Any) -> Callable[..., Any]:
    """:func:`tree_function` of ``expr``, or SymPy's ``lambdify`` with ``modules`` for an
    expression holding a node the walk does not know (its derivatives may bring in such)."""
    try:
        return tree_function(expr, args, functions)
    except ValueError:
        return sp.lambdify(list(args), expr, modules=modules)


def _node_function(node: sp.Expr, index: Mapping[sp.Symbol, int],
                   functions: Mapping[str, Any], depth: int) -> Callable[..., Any]:
    if depth > 4 * MAX_NESTING:
        raise ValueError("the expression is nested too deeply")
    if node.is_Number or node in (sp.pi, sp.E):
        value = float(node)
        return lambda *a: value
    if node in index:
        k = index[node]
        return lambda *a: a[k]
    parts = [_node_function(c, index, functions, depth + 1) for c in node.args]
    if isinstance(node, sp.Add):
        return lambda *a: _fold(parts, a, lambda u, v: u + v)
    if isinstance(node, sp.Mul):
        return lambda *a: _fold(parts, a, lambda u, v: u * v)
    if isinstance(node, sp.Pow):
        base, exponent = parts
        power = functions.get("Pow")  # NumPy's: NaN, not a complex, for (-1) ** 0.5
        if power is not None:
            return lambda *a: power(base(*a), exponent(*a))
        return lambda *a: base(*a) ** exponent(*a)
    name = type(node).__name__
    if isinstance(node, sp.Function) and name in functions and len(parts) == 1:
        fn, (arg,) = functions[name], parts
        return lambda *a: fn(arg(*a))
    raise ValueError(f"cannot evaluate a {name} node")


def _fold(parts: Sequence[Callable[..., Any]], a: tuple, op: Callable[[Any, Any], Any]) -> Any:
    out = parts[0](*a)
    for part in parts[1:]:
        out = op(out, part(*a))
    return out


def _finite(value: Any, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) and \
            not hasattr(value, "__float__"):
        raise ConstraintError(f"{what} must be a number, got {value!r}")
    number = float(value)
    if not math.isfinite(number):
        raise ConstraintError(f"{what} must be finite, got {value!r}")
    return number


__all__ = ["ALLOWED_CHARACTERS", "CONSTANTS", "FUNCTIONS", "MAX_LENGTH", "MAX_NESTING",
           "NUMPY_FUNCTIONS", "SYMBOLS", "T", "X", "Y", "Z", "evaluator", "parse_constraint",
           "plane_expression", "tree_function"]
