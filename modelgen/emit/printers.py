"""Code printers per target. Each owns the map from a symbol to its storage (``inputs->theta[0]``
in C, ``inputs.theta[0]`` in Python); nothing is substituted in the printed text afterwards."""

from __future__ import annotations

from collections.abc import Mapping

import sympy as sp
from sympy.printing.c import C99CodePrinter
from sympy.printing.pycode import PythonCodePrinter


def _float_literal(value: float) -> str:
    """The shortest text that reads back as the same double."""
    text = repr(float(value))
    return text if any(c in text for c in ".eEn") else text + ".0"


class _StoragePrinter:
    """Symbols print as their storage (``storage[symbol]``, else their name); floats exactly."""

    storage: dict[sp.Symbol, str]

    def _print_Symbol(self, expr: sp.Symbol) -> str:
        return self.storage.get(expr, expr.name)

    def _print_Float(self, expr: sp.Float) -> str:
        return _float_literal(float(expr))


class CPrinter(_StoragePrinter, C99CodePrinter):
    """C99 with storage names, exact double literals and multiplications for small powers."""

    def __init__(self, storage: Mapping[sp.Symbol, str]):
        super().__init__()
        self.storage = dict(storage)

    def _print_Infinity(self, expr: sp.Expr) -> str:
        return "HUGE_VAL"

    def _print_NegativeInfinity(self, expr: sp.Expr) -> str:
        return "(-HUGE_VAL)"

    def _print_Pow(self, expr: sp.Pow) -> str:
        base, exp = expr.args
        if exp.is_Integer and 2 <= int(exp) <= 6:
            b = self.parenthesize(base, 100)
            return "(" + "*".join([b] * int(exp)) + ")"
        if exp.is_Integer and -6 <= int(exp) <= -2:
            b = self.parenthesize(base, 100)
            return "(1.0/(" + "*".join([b] * -int(exp)) + "))"
        return super()._print_Pow(expr)

    def _print_Piecewise(self, expr: sp.Piecewise) -> str:
        *pairs, (last, _) = expr.args
        text = self._print(last)
        for value, cond in reversed(pairs):
            text = f"(({self._print(cond)}) ? ({self._print(value)}) : ({text}))"
        return text


class PythonPrinter(_StoragePrinter, PythonCodePrinter):
    """Python for a module that imports NumPy only (``from numpy import sin, cos, ...``)."""

    def __init__(self, storage: Mapping[sp.Symbol, str]):
        super().__init__({"fully_qualified_modules": False, "standard": "python3"})
        self.storage = dict(storage)

    def _print_Infinity(self, expr: sp.Expr) -> str:
        return "inf"

    def _print_NegativeInfinity(self, expr: sp.Expr) -> str:
        return "(-inf)"
