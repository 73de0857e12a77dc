"""Straight-line programs: the intermediate form of everything modelgen emits (the controller
step, the model functions), with hash-consing and common-subexpression elimination."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import sympy as sp


@dataclass(frozen=True)
class Program:
    """Straight-line code: ``assignments`` (symbol, expression) in evaluation order, then
    ``outputs`` (name -> flat row-major list of expressions) with their ``shapes``."""

    assignments: tuple[tuple[sp.Symbol, sp.Expr], ...]
    outputs: dict[str, list[sp.Expr]]
    shapes: dict[str, tuple[int, ...]]

    def operation_count(self) -> int:
        return int(sum(sp.count_ops(e) for _, e in self.assignments)
                   + sum(sp.count_ops(x) for v in self.outputs.values() for x in v))


class ProgramBuilder:
    """Builds a :class:`Program`; identical expressions get one symbol (hash-consing)."""

    def __init__(self, prefix: str = "w"):
        self.prefix = prefix
        self.assignments: list[tuple[sp.Symbol, sp.Expr]] = []
        self._known: dict[sp.Expr, sp.Symbol] = {}

    def let(self, expr: Any) -> Any:
        expr = sp.sympify(expr)
        if expr.is_Atom or (expr.is_Mul and len(expr.args) == 2 and expr.args[0] == -1
                            and expr.args[1].is_Atom):
            return expr
        if expr in self._known:
            return self._known[expr]
        symbol = sp.Symbol(f"{self.prefix}{len(self.assignments)}", real=True)
        self.assignments.append((symbol, expr))
        self._known[expr] = symbol
        return symbol

    def let_matrix(self, mat: sp.Matrix) -> sp.Matrix:
        return mat.applyfunc(self.let)

    def import_model(self, definitions: Sequence[tuple[sp.Symbol, sp.Expr]],
                     substitution: Mapping[sp.Symbol, Any]) -> dict[sp.Symbol, Any]:
        """Add the model's straight-line definitions with the coordinates replaced as in
        ``substitution``; returns the mapping for the model's intermediate symbols."""
        sub = dict(substitution)
        for symbol, expr in definitions:
            sub[symbol] = self.let(expr.xreplace(sub))
        return sub

    def build(self, outputs: Mapping[str, Any]) -> Program:
        flat: dict[str, list[sp.Expr]] = {}
        shapes: dict[str, tuple[int, ...]] = {}
        for name, value in outputs.items():
            if isinstance(value, sp.MatrixBase):
                shapes[name] = tuple(value.shape) if value.shape[1] != 1 else (value.shape[0],)
                flat[name] = [sp.sympify(x) for x in value]
            else:
                items = [sp.sympify(x) for x in value]
                shapes[name] = (len(items),)
                flat[name] = items
        used = set().union(*(x.free_symbols for v in flat.values() for x in v)) if flat else set()
        keep = []
        for symbol, expr in reversed(self.assignments):
            if symbol in used:
                keep.append((symbol, expr))
                used |= expr.free_symbols
        return _eliminate_common(keep[::-1], flat, shapes, self.prefix)


def _eliminate_common(assignments: list[tuple[sp.Symbol, sp.Expr]],
                      outputs: dict[str, list[sp.Expr]], shapes: dict[str, tuple[int, ...]],
                      prefix: str) -> Program:
    """SymPy's common-subexpression elimination across the whole program, then a stable
    topological order: each new temporary just before the first assignment that uses it."""
    flat = [e for _, e in assignments] + [x for v in outputs.values() for x in v]
    names = sp.numbered_symbols(f"{prefix}c", real=True)
    temps, reduced = sp.cse(flat, symbols=names, optimizations=None, order="none")
    n = len(assignments)
    defs = {s: e for s, e in temps}
    key: dict[sp.Symbol, float] = {}
    for i, (symbol, _) in enumerate(assignments):
        defs[symbol] = reduced[i]
        key[symbol] = float(i)
    users: dict[sp.Symbol, list[float]] = {t: [] for t, _ in temps}
    for i, expr in enumerate(reduced):  # assignments and then outputs, in order
        for t in expr.free_symbols & users.keys():
            users[t].append(float(i))
    for t, expr in reversed(temps):  # a temporary's users come after it in the list
        key[t] = min(users[t], default=float(len(reduced))) - 0.5
        for u in expr.free_symbols & users.keys():
            users[u].append(key[t])
    order: list[tuple[sp.Symbol, sp.Expr]] = []
    done: set[sp.Symbol] = set()

    def place(symbol: sp.Symbol) -> None:
        if symbol in done:
            return
        for dep in sorted(defs[symbol].free_symbols & defs.keys(), key=key.__getitem__):
            place(dep)
        done.add(symbol)
        order.append((symbol, defs[symbol]))

    for symbol in sorted(defs, key=key.__getitem__):
        place(symbol)
    out_exprs = iter(reduced[n:])
    new_outputs = {k: [next(out_exprs) for _ in v] for k, v in outputs.items()}
    return Program(tuple(order), new_outputs, shapes)
