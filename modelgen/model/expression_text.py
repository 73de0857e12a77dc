"""The text of a constraint phi(x, y, z, t), checked and evaluated without SymPy.

The checks every constraint passes before anything parses it (:func:`checked_tree`): one line
of the printable ASCII characters the grammar needs (:data:`ALLOWED_CHARACTERS`: no comments,
quotes, newlines or control characters), nested at most :data:`MAX_NESTING` levels deep, and a
syntax tree of numbers, the symbols ``x, y, z, t``, the constants ``pi`` and ``E``, arithmetic
(``+ - * / ** ^``) and calls of the elementary functions :data:`FUNCTION_NAMES` only. SymPy's
parsing and printing (:mod:`modelgen.model.expression`) build on these checks;
:func:`text_function` evaluates an expression printed in that grammar (a constraint's
canonical form or one of its derivatives) from its syntax tree, on NumPy arrays or CasADi
scalars.
"""

from __future__ import annotations

import ast
import math
import re
from collections.abc import Callable, Mapping, Sequence
from typing import Any

from ..errors import ConstraintError

#: The symbols a constraint may use: end-effector position [m] and time [s].
SYMBOL_NAMES = ("x", "y", "z", "t")
#: The functions a constraint may call (SymPy's names).
FUNCTION_NAMES = ("sin", "cos", "tan", "exp", "log", "sqrt", "Abs", "asin", "acos", "atan",
                  "sinh", "cosh", "tanh")
#: The named constants a constraint may use.
CONSTANT_NAMES = ("pi", "E")
#: The functions a derivative of a constraint may call besides :data:`FUNCTION_NAMES` (the
#: derivative of ``Abs``).
DERIVATIVE_FUNCTION_NAMES = ("sign",)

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
                 + ", ".join(FUNCTION_NAMES) + " and the constants pi, E")


def text_error(text: str, problem: str) -> ConstraintError:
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
        raise text_error(text, f"{what} at column {column} is not allowed: a constraint is "
                         "one line of letters, digits, spaces and . , + - * / ^ ( )")


def _check_parentheses(text: str) -> None:
    depth = 0
    for column, char in enumerate(text, start=1):
        depth += (char == "(") - (char == ")")
        if depth > MAX_NESTING:
            raise text_error(text, f"nested more than {MAX_NESTING} levels of parentheses deep "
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
            raise text_error(text, f"nested more than {MAX_NESTING} levels deep (calls, powers, "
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
            raise text_error(text, f"{node.value!r} is not a real number; {_ALLOWED_TEXT}")
    elif isinstance(node, ast.Name):
        if node.id in FUNCTION_NAMES:
            raise text_error(text, f"the function {node.id!r} must be called, e.g. {node.id}(x)")
        if node.id not in SYMBOL_NAMES and node.id not in CONSTANT_NAMES:
            raise text_error(text, f"unknown name {node.id!r}; {_ALLOWED_TEXT}")
    elif isinstance(node, ast.BinOp):
        if not isinstance(node.op, _BINOPS):
            raise text_error(text, f"the operator {type(node.op).__name__} is not allowed; "
                             f"{_ALLOWED_TEXT}")
        if isinstance(node.op, (ast.Pow, ast.BitXor)):
            try:
                _literal(node)
            except (OverflowError, ValueError, ZeroDivisionError, RecursionError):
                raise text_error(text, "a power of numbers is too large or undefined") from None
    elif isinstance(node, ast.UnaryOp):
        if not isinstance(node.op, _UNARYOPS):
            raise text_error(text, f"the operator {type(node.op).__name__} is not allowed; "
                             f"{_ALLOWED_TEXT}")
    elif isinstance(node, ast.Call):
        if isinstance(node.func, ast.Attribute):
            raise text_error(text, "attribute access ('.') is not allowed; " + _ALLOWED_TEXT)
        if not isinstance(node.func, ast.Name):
            raise text_error(text, "only the elementary functions may be called; " + _ALLOWED_TEXT)
        if node.func.id not in FUNCTION_NAMES:
            raise text_error(text, f"unknown function {node.func.id!r}; {_ALLOWED_TEXT}")
        if node.keywords or len(node.args) != 1 or isinstance(node.args[0], ast.Starred):
            raise text_error(text, f"{node.func.id}() takes exactly one argument")
    elif isinstance(node, ast.Attribute):
        raise text_error(text, "attribute access ('.') is not allowed; " + _ALLOWED_TEXT)
    elif isinstance(node, ast.Lambda):
        raise text_error(text, "'lambda' is not allowed; " + _ALLOWED_TEXT)
    elif isinstance(node, ast.Compare):
        raise text_error(text, "write phi, not an equation or comparison: 'y - 0.375' means "
                         "y - 0.375 = 0")
    else:
        raise text_error(text, f"{type(node).__name__} is not allowed; {_ALLOWED_TEXT}")


def checked_tree(text: Any) -> ast.Expression:
    """The syntax tree of a constraint's ``text`` after every check of the module docstring,
    or ConstraintError naming the problem (the first character not allowed and its column, a
    name or operator not allowed, the nesting)."""
    if not isinstance(text, str):
        raise ConstraintError(f"a constraint must be an expression string, got {text!r}")
    if not text.strip():
        raise ConstraintError("the constraint expression is empty")
    if len(text) > MAX_LENGTH:
        raise text_error(text[:40] + "...", f"longer than {MAX_LENGTH} characters")
    # What the syntax tree never shows (comments, line breaks, control characters) first;
    # then the syntax; then every character must be one the grammar needs.
    _check_characters(text)
    if "=" in text and "==" not in text and "<=" not in text and ">=" not in text:
        raise text_error(text, "write phi, not an equation: 'y - 0.375' means y - 0.375 = 0")
    _check_parentheses(text)
    try:
        tree = ast.parse(text.strip(), mode="eval")
    except SyntaxError as exc:
        where = f" at column {exc.offset}" if exc.offset else ""
        raise text_error(text, f"does not parse ({exc.msg}{where})") from None
    except (ValueError, RecursionError, MemoryError) as exc:
        raise text_error(text, f"does not parse ({type(exc).__name__})") from None
    _check_tree(text, tree)
    _check_characters(text, ALLOWED_CHARACTERS)
    return tree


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


_CANONICAL_TOKEN = re.compile(r"\s*(?:(?P<name>[A-Za-z]+)|(?P<number>\d+(?:\.\d*)?"
                              r"(?:[eE][+-]?\d+)?)|(?P<op>\*\*|[-+*/()]))")
_CANONICAL_NAMES = frozenset(SYMBOL_NAMES + FUNCTION_NAMES + CONSTANT_NAMES)


def canonical_tokens_only(text: str) -> bool:
    """Whether ``text`` holds only the names of the grammar (:data:`SYMBOL_NAMES`,
    :data:`FUNCTION_NAMES`, :data:`CONSTANT_NAMES`), unsigned numbers, ``** + - * / ( )`` and
    spaces: what a constraint's canonical form may contain."""
    pos = 0
    while pos < len(text.rstrip()):
        match = _CANONICAL_TOKEN.match(text, pos)
        if match is None or (match.group("name") and match.group("name")
                             not in _CANONICAL_NAMES):
            return False
        pos = match.end()
    return True


#: The NumPy functions of the names a constraint and its derivatives call, and ``Pow`` (NumPy's
#: ``power``: NaN, not a complex, for (-1) ** 0.5).
NUMPY_FUNCTIONS: dict[str, Any] = {
    "sin": "sin", "cos": "cos", "tan": "tan", "exp": "exp", "log": "log", "sqrt": "sqrt",
    "Abs": "abs", "asin": "arcsin", "acos": "arccos", "atan": "arctan", "sinh": "sinh",
    "cosh": "cosh", "tanh": "tanh", "sign": "sign", "Pow": "power",
}
#: The deepest syntax tree :func:`text_function` walks (a derivative nests deeper than the
#: constraint it comes from).
MAX_TREE_DEPTH = 4 * MAX_NESTING
_CONSTANT_VALUES = {"pi": math.pi, "E": math.e}


def text_function(text: str, functions: Mapping[str, Any]) -> Callable[..., Any]:
    """A function of ``(x, y, z, t)`` that evaluates ``text``: an expression in the grammar of
    the module docstring (with :data:`DERIVATIVE_FUNCTION_NAMES` too), as SymPy prints a
    parsed constraint or its derivatives (``**`` and ``^`` both powers). ``functions`` gives
    each function by name, and ``Pow`` where powers are not Python's ``**``: NumPy's
    (:data:`NUMPY_FUNCTIONS`, resolved on :mod:`numpy`) or CasADi's. Raises ValueError for
    text outside the grammar, a function ``functions`` lacks, or a tree deeper than
    :data:`MAX_TREE_DEPTH`."""
    if functions is NUMPY_FUNCTIONS:
        import numpy as np

        functions = {name: getattr(np, attr) for name, attr in NUMPY_FUNCTIONS.items()}
    if not isinstance(text, str) or len(text) > 64 * MAX_LENGTH:
        raise ValueError("not an expression text of a bounded length")
    try:
        tree = ast.parse(text.strip(), mode="eval")
    except (SyntaxError, ValueError, RecursionError, MemoryError) as exc:
        raise ValueError(f"does not parse ({type(exc).__name__})") from None
    return _closure(tree.body, functions, 0)


_INDEX = {name: k for k, name in enumerate(SYMBOL_NAMES)}
_ALLOWED_CALLS = frozenset(FUNCTION_NAMES + DERIVATIVE_FUNCTION_NAMES)


def _closure(node: ast.AST, functions: Mapping[str, Any], depth: int) -> Callable[..., Any]:
    if depth > MAX_TREE_DEPTH:
        raise ValueError("the expression is nested too deeply")
    if isinstance(node, ast.Constant) and type(node.value) in (int, float):
        value = float(node.value)
        if not math.isfinite(value):
            raise ValueError("a number that is not finite")
        return lambda *a: value
    if isinstance(node, ast.Name) and node.id in _INDEX:
        k = _INDEX[node.id]
        return lambda *a: a[k]
    if isinstance(node, ast.Name) and node.id in _CONSTANT_VALUES:
        constant = _CONSTANT_VALUES[node.id]
        return lambda *a: constant
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
        operand = _closure(node.operand, functions, depth + 1)
        return (lambda *a: -operand(*a)) if isinstance(node.op, ast.USub) else operand
    if isinstance(node, ast.BinOp) and isinstance(node.op, _BINOPS):
        left = _closure(node.left, functions, depth + 1)
        right = _closure(node.right, functions, depth + 1)
        op = node.op
        if isinstance(op, ast.Add):
            return lambda *a: left(*a) + right(*a)
        if isinstance(op, ast.Sub):
            return lambda *a: left(*a) - right(*a)
        if isinstance(op, ast.Mult):
            return lambda *a: left(*a) * right(*a)
        if isinstance(op, ast.Div):
            return lambda *a: left(*a) / right(*a)
        power = functions.get("Pow")
        if power is not None:
            return lambda *a: power(left(*a), right(*a))
        return lambda *a: left(*a) ** right(*a)
    if (isinstance(node, ast.Call) and isinstance(node.func, ast.Name)
            and node.func.id in _ALLOWED_CALLS and node.func.id in functions
            and len(node.args) == 1 and not node.keywords
            and not isinstance(node.args[0], ast.Starred)):
        fn, arg = functions[node.func.id], _closure(node.args[0], functions, depth + 1)
        return lambda *a: fn(arg(*a))
    raise ValueError(f"cannot evaluate a {type(node).__name__} node")


def _finite(value: Any, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) and \
            not hasattr(value, "__float__"):
        raise ConstraintError(f"{what} must be a number, got {value!r}")
    number = float(value)
    if not math.isfinite(number):
        raise ConstraintError(f"{what} must be finite, got {value!r}")
    return number


__all__ = ["ALLOWED_CHARACTERS", "CONSTANT_NAMES", "DERIVATIVE_FUNCTION_NAMES",
           "FUNCTION_NAMES", "MAX_LENGTH", "MAX_NESTING", "MAX_TREE_DEPTH", "NUMPY_FUNCTIONS",
           "SYMBOL_NAMES", "canonical_tokens_only", "checked_tree", "plane_expression",
           "text_error", "text_function"]
