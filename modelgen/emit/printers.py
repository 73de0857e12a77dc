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

    # sin and cos go through the source's small-angle helpers (deflection slopes are small
    # angles, where a short polynomial is exact to double precision and 2-3x cheaper).
    def _print_sin(self, expr: sp.Expr) -> str:
        return f"mg_sin({self._print(expr.args[0])})"

    def _print_cos(self, expr: sp.Expr) -> str:
        return f"mg_cos({self._print(expr.args[0])})"

    # The step checks its inputs are finite, so min/max need no NaN rules: comparisons
    # compile inline, where fmin/fmax stay library calls at -O2.
    def _print_Max(self, expr: sp.Max) -> str:
        return self._minmax(expr.args, ">")

    def _print_Min(self, expr: sp.Min) -> str:
        return self._minmax(expr.args, "<")

    def _minmax(self, args: tuple[sp.Expr, ...], op: str) -> str:
        text = self._print(args[0])
        for arg in args[1:]:
            other = self._print(arg)
            text = f"(({text}) {op} ({other}) ? ({text}) : ({other}))"
        return text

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
