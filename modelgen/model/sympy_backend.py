"""The SymPy scalar backend the construction runs on (:mod:`modelgen.model.kinematics`): every
compound intermediate becomes a named symbol ``_v<N>`` (a straight-line program); the sums and
products are built directly into the trees SymPy's constructors give
(:mod:`modelgen.model.sympy_arith`). The CasADi backend is :mod:`modelgen.model.backends`."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import sympy as sp

from . import sympy_arith
from .algebra import add, checked_product

#: The assumptions of a symbol made without any (commutative only)
_PLAIN = sp.Symbol("x")._assumptions0
_TWO = sp.Integer(2)


class SympyBackend:
    """SymPy scalars; every compound intermediate becomes a symbol ``_v<N>``."""

    def __init__(self) -> None:
        self.definitions: list[tuple[sp.Symbol, sp.Expr]] = []

    sin = staticmethod(sp.sin)
    cos = staticmethod(sp.cos)

    @staticmethod
    def is_zero(x: Any) -> bool:
        """Whether ``x`` is an exact zero (only a number can be: SymPy's ``==`` is
        structural)."""
        if isinstance(x, sp.Basic):
            return x.is_Number and x == 0
        return x == 0

    @staticmethod
    def add_many(terms: list) -> Any:
        """One n-ary sum, the tree ``sp.Add(*terms)`` gives (:func:`sympy_arith.add`; a sum
        of distinct products of two plain symbols, a dot product of named columns, sorted by
        their names: what SymPy's canonical order compares for them)."""
        names = []
        for t in terms:
            if type(t) is not sp.Mul or len(t.args) != 2:
                break
            x, y = t.args
            if type(x) is not sp.Symbol or type(y) is not sp.Symbol \
                    or x._assumptions0 != _PLAIN or y._assumptions0 != _PLAIN:
                break
            names.append((x.name, y.name))
        else:
            if len(set(names)) == len(names):
                order = sorted(range(len(terms)), key=names.__getitem__)
                return sp.Add._from_args([terms[i] for i in order], True)
        return sympy_arith.add(*terms)

    @staticmethod
    def mul(x: Any, y: Any) -> Any:
        """``x * y``, the tree SymPy gives (:func:`sympy_arith.mul`; floats stay floats)."""
        if type(x) is sp.Symbol and type(y) is sp.Symbol:  # most products of a walk
            if x._assumptions0 == y._assumptions0 == _PLAIN:
                if x.name == y.name:  # the same symbol: its square
                    return sp.Pow(x, _TWO, evaluate=False)
                return sp.Mul._from_args((x, y) if x.name < y.name else (y, x), True)
        elif not isinstance(x, sp.Basic) and not isinstance(y, sp.Basic):
            return x * y
        return sympy_arith.mul(x, y)

    def product(self, x: Any, y: Any) -> Any:
        """:func:`modelgen.model.algebra.mul`: two distinct plain symbols (neither 0 nor
        +-1) directly, anything else through its checks."""
        if type(x) is sp.Symbol and type(y) is sp.Symbol:
            return self.mul(x, y)
        if type(x) is float and type(y) is sp.Add and x not in (0.0, 1.0, -1.0):
            return sympy_arith.scaled(x, y)  # a mass times a sum of products
        return checked_product(self, x, y)

    def dot_product(self, u: Sequence[Any], v: Sequence[Any]) -> Any:
        """:func:`modelgen.model.algebra.dot` (its products and sum, as it builds them)."""
        return add(self, *[self.product(x, y) for x, y in zip(u, v, strict=True)])

    @staticmethod
    def sub(x: Any, y: Any) -> Any:
        """``x - y``, the tree SymPy gives (``x + (-y)``, :func:`sympy_arith.add`)."""
        if not isinstance(x, sp.Basic) and not isinstance(y, sp.Basic):
            return x - y
        try:
            return sympy_arith.add(x, -sympy_arith.sympified(y))
        except sympy_arith.UnsupportedError:
            return x - y

    def name(self, x: Any, hint: str) -> Any:
        if isinstance(x, (int, float)) or x.is_Atom:
            return x
        if x.is_Mul and len(x.args) == 2 and x.args[0].is_Number and x.args[1].is_Atom:
            return x
        symbol = sp.Symbol(f"_v{len(self.definitions)}")
        self.definitions.append((symbol, x))
        return symbol


__all__ = ["SympyBackend"]
