"""The CasADi SX scalar backend the construction runs on (:mod:`modelgen.model.kinematics`),
which shares subexpressions by construction; the SymPy one, where every compound intermediate
becomes a named symbol (a straight-line program), is :mod:`modelgen.model.sympy_backend`."""

from __future__ import annotations

import operator
from collections.abc import Sequence
from typing import Any

import casadi as ca

from .algebra import checked_product

#: CasADi's scalar operations called directly (``SX.binary``, ``SX.unary`` and ``is_zero``,
#: without their Python wrappers where the extension module has them): what ``x * y``,
#: ``x + y``, ``x - y``, ``sin(x)`` on SX run, without the Python operators' type dispatch
#: (some 20 us an operation, most of a CasADi derivation's time).
_BINARY = getattr(ca._casadi, "SX_binary", ca.SX.binary)
_UNARY = getattr(ca._casadi, "SX_unary", ca.SX.unary)
_IS_ZERO = getattr(ca._casadi, "SX_is_zero", ca.SX.is_zero)
_SX = ca.SX
_SX_CONSTANTS: dict[float, ca.SX] = {}
#: The most constants :data:`_SX_CONSTANTS` keeps before it starts again.
MEMO_MAX = 1 << 16


def _sx(x: Any) -> Any:
    """``x`` as an SX operand: an SX as it is, a number as an SX constant (memoised; CasADi
    shares its constant nodes anyway), None for anything else."""
    if isinstance(x, ca.SX):
        return x
    if isinstance(x, (int, float)) and not isinstance(x, bool):
        value = float(x)
        c = _SX_CONSTANTS.get(value)
        if c is None:
            if len(_SX_CONSTANTS) >= MEMO_MAX:
                _SX_CONSTANTS.clear()
            c = _SX_CONSTANTS[value] = ca.SX(value)
        return c
    return None


def _casadi_op(op: int, x: Any, y: Any, fallback: Any) -> Any:
    """``x op y`` on SX (a number on either side), as the operator gives it; two numbers, or
    any other operand, by the operator itself (``fallback``)."""
    tx, ty = type(x) is _SX, type(y) is _SX
    if tx and ty:
        return _BINARY(op, x, y)
    if tx or ty or isinstance(x, ca.SX) or isinstance(y, ca.SX):
        a, b = _sx(x), _sx(y)
        if a is not None and b is not None:
            return _BINARY(op, a, b)
    return fallback(x, y)


class CasadiBackend:
    """CasADi SX scalars, shared by construction. The operations build the graph the Python
    operators build (the same nodes in the same order), through CasADi's scalar operations."""

    @staticmethod
    def sin(x: Any) -> Any:
        return _UNARY(ca.OP_SIN, x) if isinstance(x, ca.SX) else ca.sin(x)

    @staticmethod
    def cos(x: Any) -> Any:
        return _UNARY(ca.OP_COS, x) if isinstance(x, ca.SX) else ca.cos(x)

    @staticmethod
    def is_zero(x: Any) -> bool:
        if type(x) is _SX:
            return bool(_IS_ZERO(x))
        if isinstance(x, (int, float)):
            return x == 0
        return bool(x.is_zero())

    def dot_product(self, u: Sequence[Any], v: Sequence[Any]) -> Any:
        """:func:`modelgen.model.algebra.dot`: the nonzero products summed left to right (two
        SX factors multiplied directly)."""
        terms = []
        for x, y in zip(u, v, strict=True):
            if type(x) is _SX and type(y) is _SX:
                if not (_IS_ZERO(x) or _IS_ZERO(y)):
                    terms.append(_BINARY(ca.OP_MUL, x, y))
            else:
                terms.append(self.product(x, y))
        return CasadiBackend.total(terms)

    @staticmethod
    def total(terms: Sequence[Any]) -> Any:
        """:func:`modelgen.model.algebra.add`: the nonzero terms summed left to right (0 when
        there are none)."""
        kept = [t for t in terms
                if not (_IS_ZERO(t) if type(t) is _SX else CasadiBackend.is_zero(t))]
        if not kept:
            return 0
        return kept[0] if len(kept) == 1 else CasadiBackend.add_many(kept)

    @staticmethod
    def add_many(terms: list) -> Any:
        """``terms[0] + terms[1] + ...``, left to right."""
        out = terms[0]
        for t in terms[1:]:
            out = _casadi_op(ca.OP_ADD, out, t, operator.add)
        return out

    @staticmethod
    def mul(x: Any, y: Any) -> Any:
        return _casadi_op(ca.OP_MUL, x, y, operator.mul)

    def product(self, x: Any, y: Any) -> Any:
        """:func:`modelgen.model.algebra.mul`: two SX operands (0 when either is a structural
        zero) directly, anything else through its checks."""
        if type(x) is _SX and type(y) is _SX:
            return 0 if _IS_ZERO(x) or _IS_ZERO(y) else _BINARY(ca.OP_MUL, x, y)
        return checked_product(self, x, y)

    @staticmethod
    def sub(x: Any, y: Any) -> Any:
        return _casadi_op(ca.OP_SUB, x, y, operator.sub)

    @staticmethod
    def name(x: Any, hint: str) -> Any:
        return x
