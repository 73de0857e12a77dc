"""SymPy sums and products built the way ``sp.Add`` and ``sp.Mul`` build them, without their
generic machinery, for the operands a derivation meets
(:class:`~modelgen.model.backends.SympyBackend`).

SymPy's constructors flatten their arguments, collect like terms or powers, sort the result in
the canonical order and, on the way, ask the assumption system about every new number (is it
zero, finite, ...), which deduces all facts of each new object: most of a cold derivation's
time. :func:`add` and :func:`mul` give the *same* expression trees for operands made of
numbers (floats and rationals), symbols, powers of symbols to integers, sines and cosines, and
sums and products of these, with the same number arithmetic in the same order (so the same
last bits), and hand anything else to SymPy's constructor. The cases they
mirror: ``Mul.flatten`` (numbers multiplied in argument order, nested products appended, equal
bases refused here and left to SymPy, ``number * sum`` distributed over the sum's terms, the
two-argument shortcut for a rational left to SymPy) and ``Add.flatten`` (nested sums appended,
like terms collected by their non-number part, numbers summed in order, zero terms dropped).
"""

from __future__ import annotations

import functools
import math
from typing import Any

import sympy as sp
from mpmath.libmp import finf, fnan, fninf, mpf_add, mpf_mul, round_nearest
from sympy.core.basic import ordering_of_classes
from sympy.core.parameters import global_parameters

#: SymPy's order of the arguments of a sum or product (what its flattening sorts by)
CANONICAL = functools.cmp_to_key(sp.Basic.compare)

_ZERO, _ONE = sp.S.Zero, sp.S.One
_FUNCTIONS = (sp.sin, sp.cos)
_NOT_FINITE = (finf, fninf, fnan)
_floats: dict[float, sp.Float] = {}
#: The most floats :func:`number` keeps (then it starts afresh)
MEMO_MAX = 1 << 16


class UnsupportedError(Exception):
    """An operand outside the mirrored cases: the caller uses SymPy's constructor."""


def number(x: float) -> sp.Float:
    """``sympify(x)`` of a Python float (memoised: a Float is immutable)."""
    f = _floats.get(x)
    if f is None:
        if len(_floats) >= MEMO_MAX:
            _floats.clear()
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
    """Sort ``args`` in place in SymPy's canonical order (:data:`CANONICAL`), by a key that
    orders as :meth:`sp.Basic.compare` does (:func:`canonical_key`) where it applies."""
    try:
        args.sort(key=_remembered_key)
    except UnsupportedError:
        args.sort(key=CANONICAL)


#: Sort keys of the terms sorted lately, by ``id`` (with the term, which keeps the id its own
#: while remembered): a term of a sum is sorted again in every larger sum it joins
_KEYS: dict[int, tuple[Any, tuple]] = {}


def _remembered_key(e: Any) -> tuple:
    entry = _KEYS.get(id(e))
    if entry is not None and entry[0] is e:
        return entry[1]
    key = canonical_key(e)
    _remember(e, key)
    return key


def _remember(e: Any, key: tuple) -> None:
    if len(_KEYS) >= MEMO_MAX:
        _KEYS.clear()
    _KEYS[id(e)] = (e, key)


#: :meth:`sp.Basic.compare`'s order of classes by name (``ordering_of_classes``, then others
#: after them by name)
_CLASS_ORDER = {name: i for i, name in reversed(list(enumerate(ordering_of_classes)))}
_UNKNOWN_CLASS = len(ordering_of_classes) + 1
_CLASS_KEYS: dict[type, tuple[int, str]] = {}
_SIMPLE = (sp.Symbol, sp.Float, sp.Rational)


def _class_key(cls: type) -> tuple[int, str]:
    key = _CLASS_KEYS.get(cls)
    if key is None:
        name = cls.__name__
        i = _CLASS_ORDER.get(name)
        key = _CLASS_KEYS[cls] = (i, "") if i is not None else (_UNKNOWN_CLASS, name)
    return key


def canonical_key(e: Any) -> tuple:
    """A sort key of ``e`` that orders as :meth:`sp.Basic.compare` (its class, by
    :func:`_class_key`; then the length of its hashable content; then that content, item by
    item, a SymPy object by its own key); raises :class:`UnsupportedError` for content that
    is neither a SymPy object, a string, a number, a boolean nor a tuple of these (a set)."""
    cls = type(e)
    if cls is sp.Symbol:  # content: its name and assumptions
        facts = e._assumptions0
        return (_SYMBOL_KEY, 1 + len(facts), e.name, *facts)
    if cls is sp.Float:
        return (_FLOAT_KEY, 2, e._mpf_, e._prec)
    content = e._hashable_content() if isinstance(e, _SIMPLE) else e._args
    items = []
    for x in content:
        t = type(x)
        if t is sp.Symbol:  # the common arguments inline, as above
            facts = x._assumptions0
            items.append((_SYMBOL_KEY, 1 + len(facts), x.name, *facts))
        elif t is sp.Float:
            items.append((_FLOAT_KEY, 2, x._mpf_, x._prec))
        elif isinstance(x, sp.Basic):
            items.append(canonical_key(x))
        elif isinstance(x, (str, int, tuple)):
            items.append(x)
        else:
            raise UnsupportedError
    return (_class_key(cls), len(content), *items)


_FLOAT_KEY, _SYMBOL_KEY, _MUL_KEY = (_class_key(sp.Float), _class_key(sp.Symbol),
                                     _class_key(sp.Mul))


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


def scaled(c: float, total: sp.Add) -> Any:
    """``c * total`` of a Python float ``c`` (not 0 or +-1) and a sum: ``sp.Mul(c, total)``,
    the float distributed over the sum's terms (:func:`_scaled_sum`)."""
    if global_parameters.evaluate and global_parameters.distribute and math.isfinite(c):
        try:
            return _scaled_sum(number(c), total)
        except UnsupportedError:
            pass
    return sp.Mul(c, total)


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
            if type(coeff) is sp.Float:
                return _scaled_sum(coeff, factors[0])
            return _add([_mul([coeff, f]) for f in factors[0].args])
        factors.insert(0, coeff)
    return factors[0] if len(factors) == 1 else sp.Mul._from_args(factors, True)


def _scaled_sum(coeff: sp.Float, total: sp.Add) -> Any:
    """``Add(*[coeff * t for t in total.args])``, what ``Mul.flatten`` makes of a float times a
    sum. The sum was built evaluated, so its terms are canonical products with distinct
    non-number parts; scaled, they stay distinct (nothing to collect) and need only sorting,
    each by its term's key with the new coefficient's in front (:func:`_scaled_key`).
    Anything else (a term that is a number times a sum, a zero product) goes the general way."""
    out, keys = [], []
    constant = None
    for t in total.args:
        if t.is_Number:
            if not _finite_number(t) or constant is not None:
                raise UnsupportedError
            constant = _times(coeff, t)
            if not constant:
                raise UnsupportedError
            continue
        if t.is_commutative is not True:
            raise UnsupportedError
        if isinstance(t, sp.Mul):
            args = t.args
            if args[0].is_Number:
                if len(args) == 2 and isinstance(args[1], sp.Add) \
                        or not _finite_number(args[0]):
                    raise UnsupportedError
                k = _times(coeff, args[0])
                if not k:
                    raise UnsupportedError
                out.append(sp.Mul._from_args((k, *args[1:]), True))
                keys.append(_scaled_key(k, t, 3))
            else:
                out.append(sp.Mul._from_args((coeff, *args), True))
                keys.append(_scaled_key(coeff, t, 2))
        else:
            _base(t)
            out.append(sp.Mul._from_args((coeff, t), True))
            keys.append(_scaled_key(coeff, t, None))
    if len(out) > 1:
        if None in keys:
            _sort(out)
        else:
            order = sorted(range(len(out)), key=keys.__getitem__)
            for i in order:
                _remember(out[i], keys[i])
            out = [out[i] for i in order]
    if constant is not None:
        out.insert(0, constant)
    return out[0] if len(out) == 1 else sp.Add._from_args(out, True)


def _scaled_key(c: Any, t: Any, kept: int | None) -> tuple | None:
    """The sort key of ``c * t`` (a float ``c``): the product's class and length, ``c``'s key,
    then the keys of ``t``'s non-number factors, read from ``t``'s key from item ``kept`` on
    (2 for a product without a number, 3 for one with, None for a single factor ``t``); None
    when ``t`` has no key (its product is then sorted the general way)."""
    if type(c) is not sp.Float:
        return None
    try:
        old = _remembered_key(t)
    except UnsupportedError:
        return None
    head = (_FLOAT_KEY, 2, c._mpf_, c._prec)
    if kept is None:
        return (_MUL_KEY, 2, head, old)
    return (_MUL_KEY, old[1] + (3 - kept), head, *old[kept:])


def _add(seq: list) -> Any:
    seq = [o for o in seq if o is not _ZERO]
    if not seq:
        return _ZERO
    if len(seq) == 1:
        return seq[0]
    if len(seq) == 2 and any(isinstance(o, sp.Rational) for o in seq):
        raise UnsupportedError  # Add.flatten's two-argument shortcut for a rational
    coeff: Any = _ZERO
    # a term's non-number part ``s`` (what Add.flatten collects by) as the tuple of its
    # factors: equal tuples, equal parts, without building the part
    terms: dict[tuple, tuple[Any, Any]] = {}
    i = 0
    while i < len(seq):  # nested sums appended at the end, as Add.flatten does
        o = seq[i]
        i += 1
        cls = type(o)
        if cls is sp.Add:
            seq.extend(o.args)
            continue
        if cls is sp.Mul:
            if o.is_commutative is not True:
                raise UnsupportedError
            args = o.args
            c = args[0]
            if c.is_Number:
                if c is _ONE or not c or not _finite_number(c):
                    raise UnsupportedError  # 1 * x, 0 * x: products no constructor builds
                part = args[1:]
            else:
                c, part = _ONE, args
        elif o.is_Number:
            if not _finite_number(o):
                raise UnsupportedError
            coeff = _plus(coeff, o)
            continue
        elif cls is sp.Symbol or (cls is sp.Pow and isinstance(o.base, sp.Symbol)) \
                or (isinstance(o, _FUNCTIONS) and isinstance(o.args[0], sp.Symbol)):
            c, part = _ONE, (o,)
        else:
            raise UnsupportedError
        entry = terms.get(part)
        # like terms: their coefficients summed, the term rebuilt below
        terms[part] = (c, o) if entry is None else (_plus(entry[0], c), None)
    out = []
    for part, (c, o) in terms.items():
        if o is not None:  # alone: Add.flatten's rebuilt term is the term itself
            out.append(o)
        elif not c:
            continue
        elif c is _ONE:
            out.append(part[0] if len(part) == 1 else sp.Mul._from_args(part, True))
        elif len(part) > 1:
            out.append(sp.Mul._from_args((c, *part), True))
        elif part[0].is_commutative is not True:
            raise UnsupportedError
        else:
            out.append(_mul([c, part[0]]))
    if len(out) > 1:
        _sort(out)
    if coeff is not _ZERO:
        out.insert(0, coeff)
    if not out:
        return _ZERO
    return out[0] if len(out) == 1 else sp.Add._from_args(out, True)
