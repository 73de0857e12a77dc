"""The derivation's fast arithmetic gives what the generic constructors give: SymPy sums and
products (modelgen.model.sympy_arith) the trees of ``sp.Add`` and ``sp.Mul``, to the last bit
of every float, and the CasADi backend the graph of the Python operators."""

from __future__ import annotations

import operator
import random

import casadi as ca
import pytest
import sympy as sp

from modelgen.model import backends, catalogue, derive, sympy_arith, sympy_backend

X = sp.symbols("x y z _v1 _v10 _v2 theta1_dot")


def _atom(rng: random.Random):
    kind = rng.randrange(9)
    if kind < 3:
        return rng.choice(X)
    if kind == 3:
        return rng.choice([0.5, -1.0, 1.0, 2.0, 1e-3, -0.1, 3.0, 0.1 + 0.2, 1.0 / 3.0])
    if kind == 4:
        return sp.Float(rng.uniform(-5, 5))
    if kind == 5:
        return rng.choice([sp.Rational(1, 2), sp.Integer(2), sp.Integer(-1), sp.S.One,
                           sp.S.Zero, sp.Rational(-3, 4)])
    if kind == 6:
        return rng.choice(X) ** rng.choice([2, 3, -1])
    if kind == 7:
        return rng.choice([sp.sin, sp.cos])(rng.choice(X))
    return rng.choice([0, 1, -1, 2])


def _expression(rng: random.Random, depth: int):
    """A random sum or product of atoms and smaller such expressions (the generic way)."""
    if depth == 0 or rng.random() < 0.3:
        return _atom(rng)
    parts = [_expression(rng, depth - 1) for _ in range(rng.randrange(1, 4))]
    return sp.sympify(sp.Add(*parts) if rng.random() < 0.5 else sp.Mul(*parts))


def _same(a, b) -> bool:
    return sp.srepr(sp.sympify(a)) == sp.srepr(sp.sympify(b))


@pytest.mark.parametrize("seed", range(2))
def test_sums_and_products_are_sympys_trees(seed):
    rng = random.Random(seed)
    for _ in range(250):
        args = [_expression(rng, 2) for _ in range(rng.randrange(1, 5))]
        assert _same(sympy_arith.mul(*args), sp.Mul(*args)), args
        assert _same(sympy_arith.add(*args), sp.Add(*args)), args


def test_like_terms_cancellations_and_distribution():
    x, y, z = X[:3]
    a, b = sp.Float(0.1), sp.Float(0.2)
    cases = [
        [x, -x], [a * x, b * x, -a * x], [a, b, -a, x], [a * x * y, b * y * x],
        [2.0, x * y + a * z], [x * y, x * y], [a, x + y, -x], [x, y, x * y, 0.5 * x],
        [0.5, 2.0 * x + 4.0 * y * z], [sp.Rational(1, 2), x + y],
    ]
    for args in cases:
        assert _same(sympy_arith.add(*args), sp.Add(*args)), args
        assert _same(sympy_arith.mul(*args), sp.Mul(*args)), args
    # a product whose coefficients multiply to one, to zero and to a float below 1e-300
    for args in ([0.5, 2.0, x], [0.0, x, y], [1e-200, 1e-200, x + y], [x, x, y]):
        assert _same(sympy_arith.mul(*args), sp.Mul(*args)), args


def test_under_evaluate_false_the_generic_constructors_run():
    x, y = X[:2]
    with sp.evaluate(False):
        assert _same(sympy_arith.add(x, x), sp.Add(x, x))
        assert _same(sympy_arith.mul(2.0, x + y), sp.Mul(2.0, x + y))


class _PlainSympy(sympy_backend.SympyBackend):
    """The SymPy backend with SymPy's own operators."""

    @staticmethod
    def add_many(terms):
        return sp.Add(*terms)

    @staticmethod
    def mul(x, y):
        return x * y

    @staticmethod
    def sub(x, y):
        return x - y

    product = dot_product = None


class _PlainCasadi(backends.CasadiBackend):
    """The CasADi backend with the Python operators and CasADi's sin and cos."""

    sin = staticmethod(ca.sin)
    cos = staticmethod(ca.cos)

    @staticmethod
    def add_many(terms):
        out = terms[0]
        for t in terms[1:]:
            out = out + t
        return out

    mul = staticmethod(operator.mul)
    sub = staticmethod(operator.sub)
    product = total = dot_product = None


@pytest.fixture(params=["cantilever", pytest.param("beam", marks=pytest.mark.slow)])
def arm(request):
    from modelgen.model.fields import arm_with_field

    adam = catalogue.adam()
    return adam if request.param == "cantilever" else arm_with_field(adam, "beam")


def test_the_sympy_program_is_the_generic_constructors(arm, monkeypatch):
    fast = derive.derive_symbolic(arm)
    monkeypatch.setattr(sympy_backend, "SympyBackend", _PlainSympy)
    plain = derive.derive_symbolic(arm)
    assert len(fast.definitions) == len(plain.definitions)
    for (s1, e1), (s2, e2) in zip(fast.definitions, plain.definitions, strict=True):
        assert s1 == s2 and sp.srepr(e1) == sp.srepr(e2), s1
    for key in fast.compact:
        assert sp.srepr(fast.compact[key]) == sp.srepr(plain.compact[key]), key


def test_the_casadi_graph_is_the_operators(arm, monkeypatch):
    fast = derive.derive_casadi(arm)
    monkeypatch.setattr(derive, "CasadiBackend", _PlainCasadi)
    plain = derive.derive_casadi(arm)
    assert list(fast) == list(plain)
    for key in fast:
        assert fast[key].serialize() == plain[key].serialize(), key


def test_the_sort_key_orders_as_basic_compare():
    rng = random.Random(7)
    for _ in range(150):
        xs = [sp.sympify(_expression(rng, 3)) for _ in range(rng.randrange(2, 10))]
        by_key = sorted(xs, key=sympy_arith.canonical_key)
        assert [sp.srepr(x) for x in by_key] == [
            sp.srepr(x) for x in sorted(xs, key=sympy_arith.CANONICAL)], xs


def test_lazy_functions_build_once_on_first_access():
    x = ca.SX.sym("x")
    made = []

    def make():
        made.append(1)
        return ca.Function("g", [x], [2 * x])

    functions = derive.LazyFunctions({"f": ca.Function("f", [x], [x * x])}, {"g": make})
    assert list(functions) == ["f", "g"] and len(functions) == 2
    assert "g" in functions and "h" not in functions and not made
    assert float(functions["g"](3.0)) == 6.0 and float(functions["g"](1.0)) == 2.0
    assert made == [1]
    with pytest.raises(KeyError):
        functions["h"]


def test_the_backends_products_of_symbols_are_sympys():
    b = sympy_backend.SympyBackend()
    x, y, z = X[:3]
    for u, v in ((x, y), (y, x), (z, z), (X[3], X[4]), (X[4], X[5]), (x, X[6])):
        assert _same(b.mul(u, v), u * v) and _same(b.product(u, v), u * v), (u, v)


def test_a_float_times_a_sum_is_sympys():
    b = sympy_backend.SympyBackend()
    x, y, z = X[:3]
    for c in (0.5, -2.0, 1e-310, float("inf"), float("nan"), 3.0):
        for total in (x * y + z, 2.0 * x * y - z + 0.25, x**2 + sp.sin(y) * z,
                      sp.Rational(1, 2) * x + y):
            expected = sp.Mul(c, total)
            assert sp.srepr(b.product(c, total)) == sp.srepr(expected), (c, total)
