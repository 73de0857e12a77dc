"""The C and Python printers never print a number that is not finite as a double."""

from __future__ import annotations

import pytest
import sympy as sp

from modelgen.emit.printers import CPrinter, PythonPrinter, check_finite

X = sp.Symbol("x")
THETA = sp.Symbol("theta")
STORAGE = {THETA: "inputs->theta[0]"}


@pytest.mark.parametrize("printer", [CPrinter, PythonPrinter])
@pytest.mark.parametrize("expr", [
    sp.oo * X, X - sp.oo, sp.zoo * X, sp.nan, sp.Pow(0, -1) * X,
    sp.Float._new((0, 1, 2 ** 31, 1), 53) * X,          # 2**(2**31): inf as a double
    sp.Float(1e300) * sp.Float(1e300) * X,               # finite in mpmath, not as a double
    sp.sin(THETA) + sp.Float("nan"),
    sp.Matrix([[X, sp.oo]]),
], ids=["oo", "-oo", "zoo", "nan", "1/0", "float-exponent-2**31", "overflowing-product",
        "float-nan", "matrix"])
def test_non_finite_numbers_are_refused(printer, expr):
    with pytest.raises(ValueError, match="non-finite number"):
        printer(STORAGE).doprint(expr)


@pytest.mark.parametrize("value", [float("inf"), float("-inf"), float("nan")])
def test_non_finite_python_floats_are_refused(value):
    with pytest.raises(ValueError, match="non-finite number"):
        check_finite(value)


@pytest.mark.parametrize("printer, expected", [
    (CPrinter, "1.7976931348623157e+308*mg_sin(inputs->theta[0]) + 5e-324"),
    (PythonPrinter, "1.7976931348623157e+308*sin(inputs->theta[0]) + 5e-324"),
])
def test_finite_extremes_print(printer, expected):
    expr = sp.Float(1.7976931348623157e308) * sp.sin(THETA) + sp.Float(5e-324)
    assert printer(STORAGE).doprint(expr) == expected
    check_finite(2.5)
