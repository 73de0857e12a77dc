"""Code printers per target. Each owns the map from a symbol to its storage (``inputs->theta[0]``
in C, ``inputs.theta[0]`` in Python); nothing is substituted in the printed text afterwards.

Each printer also owns the escape of free text for its language (:meth:`CPrinter.text`,
:meth:`PythonPrinter.text`): every name, doc or expression placed in a comment or docstring of
emitted code goes through it, so no text can end a comment or docstring early."""

from __future__ import annotations

import math
import unicodedata
from collections.abc import Mapping

import sympy as sp
from sympy.codegen.ast import float32, real
from sympy.printing.c import C99CodePrinter
from sympy.printing.pycode import PythonCodePrinter


def _float_literal(value: float) -> str:
    """The shortest text that reads back as the same double."""
    text = repr(float(value))
    return text if any(c in text for c in ".eEn") else text + ".0"


def single_literal(value: float) -> str:
    """``value`` rounded to the nearest single-precision float, as the shortest C literal
    that reads back as that float (``f``-suffixed). Raises ValueError where the rounding
    overflows (beyond about 3.4e38)."""
    import numpy as np

    with np.errstate(over="ignore"):
        single = np.float32(value)
    if not np.isfinite(single):
        raise ValueError(f"cannot emit {value!r} in single precision (beyond its range)")
    text = np.format_float_positional(single, unique=True, trim="0") \
        if 1e-4 <= abs(float(single)) < 1e16 or single == 0 else \
        np.format_float_scientific(single, unique=True, trim="0")
    text = text.replace("e+", "e")
    return (text if any(c in text for c in ".e") else text + ".0") + "f"


def plain_line(text: str) -> str:
    """``text`` as one line of printable ASCII: line breaks, tabs and other control or format
    characters become spaces, other non-ASCII characters ``<U+XXXX>``."""
    out = []
    for char in str(text):
        if " " <= char <= "~":
            out.append(char)
        elif unicodedata.category(char)[0] in "CZ":
            out.append(" ")
        else:
            out.append(f"<U+{ord(char):04X}>")
    return "".join(out)


def c_comment_text(text: str) -> str:
    """``text`` safe inside a C block comment (``/* ... */``) on one line: :func:`plain_line`,
    and no ``*/`` (which would end the comment), ``/*`` (``-Wcomment``), ``??`` (a trigraph
    under ``-std=c99``) or trailing backslash (a line splice)."""
    out = plain_line(text)
    while True:
        new = out.replace("*/", "* /").replace("/*", "/ *").replace("??", "? ?")
        if new == out:
            break
        out = new
    return out + " " if out.endswith("\\") else out


def python_comment_text(text: str) -> str:
    """``text`` safe inside a Python docstring (triple double quotes) and a ``#`` comment:
    :func:`plain_line`, with backslashes doubled and double quotes escaped, so it can neither
    close the docstring nor start an escape sequence (``\\N``, ``\\x``)."""
    return plain_line(text).replace("\\", "\\\\").replace('"', '\\"')


def check_finite(expr: object) -> None:
    """Raise ValueError when ``expr`` (a SymPy expression or matrix, or a Python number) holds
    a number that is not finite as a double (inf, -inf, nan, zoo, or a Float beyond the range
    of a double), which would print as a literal that is not a number (``inf``: not C)."""
    if isinstance(expr, (sp.Basic, sp.MatrixBase)):
        atoms = expr.atoms()
    else:
        atoms = {sp.Float(expr)} if isinstance(expr, float) else set()
    for atom in atoms:
        if atom in (sp.oo, sp.S.NegativeInfinity, sp.zoo, sp.nan) or (
                isinstance(atom, sp.Float) and not math.isfinite(float(atom))):
            raise ValueError(f"cannot emit the non-finite number {atom} (in "
                             f"{str(expr)[:80]})")


class _StoragePrinter:
    """Symbols print as their storage (``storage[symbol]``, else their name); floats exactly;
    an expression holding a non-finite number is refused (:func:`check_finite`)."""

    storage: dict[sp.Symbol, str]

    def doprint(self, expr: sp.Basic, assign_to: object = None) -> str:
        check_finite(expr)
        return super().doprint(expr, assign_to)

    def _print_Symbol(self, expr: sp.Symbol) -> str:
        return self.storage.get(expr, expr.name)

    def _print_Float(self, expr: sp.Float) -> str:
        return _float_literal(float(expr))


class CPrinter(_StoragePrinter, C99CodePrinter):
    """C99 with storage names, exact double literals and multiplications for small powers;
    ``single``: every real a ``float``, literals rounded to float and ``f``-suffixed, the
    library functions' float versions (``sqrtf``, ``fabsf``)."""

    def __init__(self, storage: Mapping[sp.Symbol, str], single: bool = False):
        super().__init__({"type_aliases": {real: float32}} if single else {})
        self.storage = dict(storage)
        self.single = single

    def literal(self, value: float) -> str:
        """The C literal of ``value`` in this printer's precision."""
        return single_literal(value) if self.single else _float_literal(value)

    def _print_Float(self, expr: sp.Float) -> str:
        return self.literal(float(expr))

    def _print_Rational(self, expr: sp.Rational) -> str:
        one = "f" if self.single else ""
        return f"{int(expr.p)}.0{one}/{int(expr.q)}.0{one}"

    @staticmethod
    def text(value: str) -> str:
        """Free text for a comment of emitted C (:func:`c_comment_text`)."""
        return c_comment_text(value)

    @staticmethod
    def finite(code: str) -> str:
        """The test that the double ``code`` is finite: the source's ``mg_finite``, on the
        bits (``isfinite`` is folded to true under ``-ffast-math``)."""
        return f"mg_finite({code})"

    def _print_Finite(self, expr: sp.Expr) -> str:
        return self.finite(self._print(expr.args[0]))

    def _print_Pow(self, expr: sp.Pow) -> str:
        base, exp = expr.args
        if exp.is_Integer and 2 <= int(exp) <= 6:
            b = self.parenthesize(base, 100)
            return "(" + "*".join([b] * int(exp)) + ")"
        if exp.is_Integer and -6 <= int(exp) <= -2:
            b = self.parenthesize(base, 100)
            return f"({self.literal(1.0)}/(" + "*".join([b] * -int(exp)) + "))"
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

    def _print_Clamp(self, expr: sp.Expr) -> str:
        """The source's helper ``mg_clamp(x, lo, hi)`` (no rule for a NaN ``x``: the step
        tests every clamp's argument for NaN on its bits and refuses it)."""
        return "mg_clamp({})".format(", ".join(self._print(a) for a in expr.args))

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

    @staticmethod
    def text(value: str) -> str:
        """Free text for a docstring or comment of emitted Python
        (:func:`python_comment_text`)."""
        return python_comment_text(value)

    @staticmethod
    def finite(code: str) -> str:
        """The test that the number ``code`` is finite (NumPy's ``isfinite``)."""
        return f"isfinite({code})"

    def _print_Finite(self, expr: sp.Expr) -> str:
        return self.finite(self._print(expr.args[0]))

    def _print_Clamp(self, expr: sp.Expr) -> str:
        x, lo, hi = (self._print(a) for a in expr.args)
        return f"min(max({x}, {lo}), {hi})"
