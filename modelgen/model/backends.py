"""The two scalar backends the construction runs on (:mod:`modelgen.model.kinematics`):
SymPy, where every compound intermediate becomes a named symbol (a straight-line program), and
CasADi SX, which shares subexpressions by construction."""

from __future__ import annotations

import functools
from typing import Any

import casadi as ca
import sympy as sp

#: SymPy's order of the arguments of a sum or product (what their flattening sorts by)
_CANONICAL = functools.cmp_to_key(sp.Basic.compare)

class SympyBackend:
    """SymPy scalars; every compound intermediate becomes a symbol ``_v<N>``."""

    def __init__(self) -> None:
        self.definitions: list[tuple[sp.Symbol, sp.Expr]] = []

    sin = staticmethod(sp.sin)
    cos = staticmethod(sp.cos)

    @staticmethod
    def is_zero(x: Any) -> bool:
        return x == 0

    @staticmethod
    def add_many(terms: list) -> Any:
        """One n-ary sum (flattened once). A sum of distinct symbols, each alone or times a
        number (a linear form, most sums of a walk), and at most one number first, is built
        directly in the form ``sp.Add`` gives (the terms in SymPy's canonical order)."""
        constant = [t for t in terms if isinstance(t, (float, sp.Float))]
        rest = [t for t in terms if not isinstance(t, (float, sp.Float))]
        symbols = [t if isinstance(t, sp.Symbol) else
                   t.args[1] if (isinstance(t, sp.Mul) and len(t.args) == 2
                                 and isinstance(t.args[0], sp.Float)
                                 and isinstance(t.args[1], sp.Symbol)) else None
                   for t in rest]
        if len(constant) > 1 or None in symbols or len(set(symbols)) < len(symbols) \
                or (constant and float(constant[0]) == 0.0):
            return sp.Add(*terms)
        ordered = sorted(rest, key=_CANONICAL)
        if constant:
            ordered.insert(0, sp.Float(constant[0]))
        return ordered[0] if len(ordered) == 1 else sp.Add._from_args(ordered)

    @staticmethod
    def mul(x: Any, y: Any) -> Any:
        """``x * y``. The product of two distinct symbols, or of a number and a symbol, is
        built directly in the form ``x * y`` gives (the factors in SymPy's canonical order),
        without its flattening and assumption queries: most products of a walk are these."""
        if isinstance(x, float) and isinstance(y, sp.Symbol):
            return sp.Mul._from_args((sp.Float(x), y))
        if isinstance(y, float) and isinstance(x, sp.Symbol):
            return sp.Mul._from_args((sp.Float(y), x))
        if isinstance(x, sp.Symbol) and isinstance(y, sp.Symbol) and x != y:
            return sp.Mul._from_args(tuple(sorted((x, y), key=_CANONICAL)))
        return x * y

    def name(self, x: Any, hint: str) -> Any:
        if isinstance(x, (int, float)) or x.is_Atom:
            return x
        if x.is_Mul and len(x.args) == 2 and x.args[0].is_Number and x.args[1].is_Atom:
            return x
        symbol = sp.Symbol(f"_v{len(self.definitions)}")
        self.definitions.append((symbol, x))
        return symbol


class CasadiBackend:
    """CasADi SX scalars, shared by construction."""

    sin = staticmethod(ca.sin)
    cos = staticmethod(ca.cos)

    @staticmethod
    def is_zero(x: Any) -> bool:
        if isinstance(x, (int, float)):
            return x == 0
        return bool(x.is_zero())

    @staticmethod
    def name(x: Any, hint: str) -> Any:
        return x
