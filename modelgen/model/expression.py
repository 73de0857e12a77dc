"""The text of a constraint phi(x, y, z, t): parsed safely into a SymPy expression.

The text passes every check of :func:`modelgen.model.expression_text.checked_tree` first (one
line of the characters the grammar needs, bounded nesting, a syntax tree of numbers, the
symbols ``x, y, z, t``, arithmetic and calls of the elementary functions in :data:`FUNCTIONS`);
nothing else reaches SymPy's parser. This is pure text handling (no model):
:mod:`modelgen.model.constraint_form` checks a task's constraint with it when an arm file is
loaded, and :class:`modelgen.analysis.constraint.Constraint` builds on it.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import sympy as sp
from sympy.parsing.sympy_parser import auto_number, convert_xor, parse_expr
from sympy.printing.str import StrPrinter

from ..errors import ConstraintError
from .expression_text import (
    CONSTANT_NAMES,
    FUNCTION_NAMES,
    MAX_TREE_DEPTH,
    NUMPY_FUNCTIONS,
    SYMBOL_NAMES,
    canonical_tokens_only,
    checked_tree,
    text_error,
)

#: The symbols a constraint may use: end-effector position [m] and time [s].
X, Y, Z, T = sp.symbols(" ".join(SYMBOL_NAMES), real=True)
SYMBOLS: dict[str, sp.Symbol] = dict(zip(SYMBOL_NAMES, (X, Y, Z, T), strict=True))
#: The functions a constraint may call.
FUNCTIONS: dict[str, Any] = {name: getattr(sp, name) for name in FUNCTION_NAMES}
#: The named constants a constraint may use.
CONSTANTS: dict[str, Any] = {name: getattr(sp, name) for name in CONSTANT_NAMES}


def parse_constraint(text: Any) -> sp.Expr:
    """Parse ``text`` into a SymPy expression in x, y, z, t, or raise ConstraintError.

    The text must be one line of :data:`ALLOWED_CHARACTERS` (no comments, quotes, newlines or
    control characters: the message names the first other character and its column), nested
    at most :data:`MAX_NESTING` levels deep, depend on the position (x, y or z) and evaluate
    to a real expression."""
    checked_tree(text)
    local_dict: dict[str, Any] = {**SYMBOLS, **FUNCTIONS, **CONSTANTS}
    global_dict: dict[str, Any] = {"__builtins__": {}, "Integer": sp.Integer, "Float": sp.Float,
                                   "Rational": sp.Rational}
    try:
        expr = parse_expr(text.strip(), local_dict=local_dict, global_dict=global_dict,
                          transformations=(auto_number, convert_xor))
    except Exception as exc:  # noqa: BLE001 - any parser failure is the user's input
        raise text_error(text, f"does not parse ({type(exc).__name__}: {exc})") from None
    if not isinstance(expr, sp.Expr):
        raise text_error(text, f"is not a scalar expression (got {type(expr).__name__})")
    if expr.has(sp.I, sp.zoo, sp.nan, sp.oo, -sp.oo):
        raise text_error(text, "is not a finite real expression")
    if not expr.free_symbols & {X, Y, Z}:
        raise text_error(text, "is constant in the position (it does not depend on x, y or z), "
                         "so it constrains nothing")
    return expr


class _CanonicalPrinter(StrPrinter):
    """SymPy's string printer with floats as their shortest round-trip decimal."""

    def _print_Float(self, expr: sp.Float) -> str:
        return repr(float(expr))


def printed(expr: sp.Expr) -> str:
    """``expr`` printed by SymPy's string printer, floats as their shortest round-trip
    decimal (e.g. ``"y - 0.375"``)."""
    return _CanonicalPrinter().doprint(expr)


def canonical_text(expr: sp.Expr) -> str:
    """A parsed constraint printed (:func:`printed`), or ConstraintError when the text has
    anything but the allowed names, numbers, operators, parentheses and spaces (SymPy printing
    something unexpected)."""
    text = printed(expr)
    if not canonical_tokens_only(text):
        raise ConstraintError(f"constraint prints as {text!r}, which has more than the "
                              "allowed names, numbers and operators")
    return text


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
    if depth > MAX_TREE_DEPTH:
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


__all__ = ["CONSTANTS", "FUNCTIONS", "SYMBOLS", "T", "X", "Y", "Z", "canonical_text", "evaluator",
           "parse_constraint", "printed", "tree_function"]
