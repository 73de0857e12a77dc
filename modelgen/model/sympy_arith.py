"""SymPy sums and products built the way ``sp.Add`` and ``sp.Mul`` build them, without their
generic machinery, for the operands a derivation meets
(:class:`~modelgen.model.backends.SympyBackend`).

SymPy's constructors flatten their arguments, collect like terms or powers, sort the result in
the canonical order and, on the way, ask the assumption system about every new number (is it
zero, finite, ...), which deduces all facts of each new object: most of a cold derivation's
time. :func:`add` and :func:`mul` give the *same* expression trees for operands made of
numbers (floats and rationals), symbols, powers of symbols to integers, sines and cosines, and
sums and products of these, with the same number arithmetic in the same order (so the same
last bits), and hand anything else to SymPy's constructor (:data:`GENERIC`). The cases they
mirror: ``Mul.flatten`` (numbers multiplied in argument order, nested products appended, equal
bases refused here and left to SymPy, ``number * sum`` distributed over the sum's terms, the
two-argument shortcut for a rational left to SymPy) and ``Add.flatten`` (nested sums appended,
like terms collected by their non-number part, numbers summed in order, zero terms dropped).
"""

from __future__ import annotations

import functools
from typing import Any

import sympy as sp
from mpmath.libmp import finf, fnan, fninf, mpf_add, mpf_mul, round_nearest
from sympy.core.parameters import global_parameters

#: SymPy's order of the arguments of a sum or product (what its flattening sorts by)
CANONICAL = functools.cmp_to_key(sp.Basic.compare)
#: The constructors the fast paths stand in for (and fall back to).
GENERIC = (sp.Add, sp.Mul)

_ZERO, _ONE = sp.S.Zero, sp.S.One
_FUNCTIONS = (sp.sin, sp.cos)
_NOT_FINITE = (finf, fninf, fnan)
_floats: dict[float, sp.Float] = {}


class UnsupportedError(Exception):
    """An operand outside the mirrored cases: the caller uses SymPy's constructor."""


def number(x: float) -> sp.Float:
    """``sympify(x)`` of a Python float (memoised: a Float is immutable)."""
    f = _floats.get(x)
    if f is None:
        f = _floats[x] = sp.Float(x)
    return f


def sympified(x: Any) -> Any:
    """``sympify(x)`` of a SymPy object, a float or an int; raises :class:`UnsupportedError` for
    anything else."""
    if isinstance(x, sp.Basic):
        return x
    if isinstance(x, float):
        return number(x)
    if isinstance(x, int) and not isinstance(x, bool):
        return sp.Integer(x)
    raise UnsupportedError


def _times(a: Any, b: Any) -> Any:
    """``a * b`` of two finite numbers, as SymPy's number arithmetic gives it (two floats: at
    the larger precision, rounded to nearest; 1 times a number: that number)."""
    if a is _ONE:
        return b
    if type(a) is sp.Float and type(b) is sp.Float:
        prec = max(a._prec, b._prec)
        return sp.Float._new(mpf_mul(a._mpf_, b._mpf_, prec, round_nearest), prec)
    return a * b


def _plus(a: Any, b: Any) -> Any:
    """``a + b`` of two finite numbers, as SymPy's number arithmetic gives it."""
    if a is _ZERO:
        return b
    if type(a) is sp.Float and type(b) is sp.Float:
        prec = max(a._prec, b._prec)
        return sp.Float._new(mpf_add(a._mpf_, b._mpf_, prec, round_nearest), prec)
    return a + b


def _sort(args: list) -> None:
    """Sort ``args`` in place in SymPy's canonical order; plain symbols (the usual case) by
    name, which is what :meth:`sp.Basic.compare` compares for them."""
    first = args[0]
    if type(first) is sp.Symbol:
        facts = first._assumptions0
        if all(type(a) is sp.Symbol and a._assumptions0 == facts for a in args):
            args.sort(key=_name)
            return
    args.sort(key=CANONICAL)


def _name(symbol: sp.Symbol) -> str:
    return symbol.name


def _finite_number(o: Any) -> bool:
    """A Float or Rational (not oo, zoo, nan)."""
    if isinstance(o, sp.Float):
        return o._mpf_ not in _NOT_FINITE
    return isinstance(o, sp.Rational)


def _base(o: Any) -> Any:
    """The base of a factor ``o`` that ``Mul.flatten`` keeps as it is (exponent 1, or an
    integer power of a symbol); raises :class:`UnsupportedError` for anything else."""
    if isinstance(o, (sp.Symbol, sp.Add)) or (isinstance(o, _FUNCTIONS)
                                             and isinstance(o.args[0], sp.Symbol)):
        return o
    if isinstance(o, sp.Pow) and isinstance(o.base, sp.Symbol) \
            and isinstance(o.exp, sp.Integer):
        return o.base
    raise UnsupportedError


def mul(*factors: Any) -> Any:
    """``sp.Mul(*factors)``, the same tree (see the module docstring)."""
    if not (global_parameters.evaluate and global_parameters.distribute):
        return sp.Mul(*factors)
    try:
        return _mul([sympified(f) for f in factors])
    except UnsupportedError:
        return sp.Mul(*factors)


def add(*terms: Any) -> Any:
    """``sp.Add(*terms)``, the same tree (see the module docstring)."""
    if not global_parameters.evaluate:
        return sp.Add(*terms)
    try:
        return _add([sympified(t) for t in terms])
    except UnsupportedError:
        return sp.Add(*terms)


def _mul(seq: list) -> Any:
    seq = [o for o in seq if o is not _ONE]
    if not seq:
        return _ONE
    if len(seq) == 1:
        return seq[0]
    if len(seq) == 2 and any(isinstance(o, sp.Rational) for o in seq):
        raise UnsupportedError  # Mul.flatten's two-argument shortcut for a rational
    coeff: Any = _ONE
    factors = []
    bases = set()
    i = 0
    while i < len(seq):  # nested products appended at the end, as Mul.flatten does
        o = seq[i]
        i += 1
        if isinstance(o, sp.Mul):
            if not o.is_commutative:
                raise UnsupportedError
            seq.extend(o.args)
        elif o.is_Number:
            if not _finite_number(o):
                raise UnsupportedError
            coeff = _times(coeff, o)
        else:
            b = _base(o)
            if b in bases or o.is_commutative is not True:
                raise UnsupportedError  # powers of one base are gathered: left to SymPy
            bases.add(b)
            factors.append(o)
    if not coeff:
        raise UnsupportedError
    if len(factors) > 1:
        _sort(factors)
    if coeff is not _ONE:
        if len(factors) == 1 and isinstance(factors[0], sp.Add):  # 2*(a + b) -> 2*a + 2*b
            return _add([_mul([coeff, f]) for f in factors[0].args])
        factors.insert(0, coeff)
    return factors[0] if len(factors) == 1 else sp.Mul._from_args(factors, True)


def _add(seq: list) -> Any:
    seq = [o for o in seq if o is not _ZERO]
    if not seq:
        return _ZERO
    if len(seq) == 1:
        return seq[0]
    if len(seq) == 2 and any(isinstance(o, sp.Rational) for o in seq):
        raise UnsupportedError  # Add.flatten's two-argument shortcut for a rational
    coeff: Any = _ZERO
    terms: dict = {}
    i = 0
    while i < len(seq):  # nested sums appended at the end, as Add.flatten does
        o = seq[i]
        i += 1
        if isinstance(o, sp.Add):
            seq.extend(o.args)
            continue
        if o.is_Number:
            if not _finite_number(o):
                raise UnsupportedError
            coeff = _plus(coeff, o)
            continue
        if isinstance(o, sp.Mul):
            if not o.is_commutative:
                raise UnsupportedError
            c, s = o.as_coeff_Mul()
            if not _finite_number(c):
                raise UnsupportedError
        elif isinstance(o, sp.Pow):
            if not isinstance(o.base, sp.Symbol):
                raise UnsupportedError
            c, s = _ONE, o
        elif isinstance(o, sp.Symbol) or (isinstance(o, _FUNCTIONS)
                                          and isinstance(o.args[0], sp.Symbol)):
            c, s = _ONE, o
        else:
            raise UnsupportedError
        if s in terms:
            terms[s] = _plus(terms[s], c)
        else:
            terms[s] = c
    out = []
    for s, c in terms.items():
        if not c:
            continue
        if c is _ONE:
            out.append(s)
        elif isinstance(s, sp.Mul):
            out.append(s._new_rawargs(c, *s.args))
        elif isinstance(s, sp.Add) or s.is_commutative is not True:
            raise UnsupportedError
        else:
            out.append(_mul([c, s]))
    if len(out) > 1:
        _sort(out)
    if coeff is not _ZERO:
        out.insert(0, coeff)
    if not out:
        return _ZERO
    return out[0] if len(out) == 1 else sp.Add._from_args(out, True)
