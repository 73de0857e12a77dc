"""Small vector algebra over any scalar backend that skips exact zeros.

The walk of :mod:`modelgen.model.kinematics` and the rod integrals of :mod:`modelgen.model.rod`
build M, h and g from these few operations, so that the same construction gives SymPy
expressions (to read) and CasADi ones (to evaluate and generate code). A backend supplies
``sin``, ``cos``, ``is_zero`` and ``name`` (which may replace an expression by a fresh symbol,
as the SymPy backend does to keep expressions small, or return it unchanged, as the CasADi
backend does), and optionally ``add_many`` (one n-ary sum), ``mul``, ``sub``, ``product``
(all of :func:`mul`, its checks for 0 and +-1 among them), ``total`` (all of :func:`add`) and
``dot_product`` (all of :func:`dot`).
Scalars are anything that supports ``+ - *`` with floats; vectors are lists of 3 scalars,
matrices lists of rows.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, Protocol

Scalar = Any
Vec = list


class Backend(Protocol):
    """The scalar operations a construction needs (see the module docstring)."""

    def sin(self, x: Scalar) -> Scalar: ...
    def cos(self, x: Scalar) -> Scalar: ...
    def is_zero(self, x: Scalar) -> bool: ...
    def name(self, x: Scalar, hint: str) -> Scalar: ...


def add(b: Backend, *terms: Scalar) -> Scalar:
    """The sum of the nonzero ``terms``, in one n-ary sum where the backend has one
    (``b.add_many``), else term by term; 0 when every term is zero (a backend's ``total``,
    when it has one, does all of this itself)."""
    total = getattr(b, "total", None)
    if total is not None:
        return total(terms)
    kept = [t for t in terms if not b.is_zero(t)]
    if not kept:
        return 0
    if len(kept) > 1 and hasattr(b, "add_many"):
        return b.add_many(kept)
    out = kept[0]
    for t in kept[1:]:
        out = out + t
    return out


def mul(b: Backend, x: Scalar, y: Scalar) -> Scalar:
    """``x * y``: 0 when either is zero, the other when one is an exact +-1 (a backend's
    ``product``, when it has one, does all of this itself)."""
    fused = getattr(b, "product", None)
    if fused is not None:
        return fused(x, y)
    return checked_product(b, x, y)


def checked_product(b: Backend, x: Scalar, y: Scalar) -> Scalar:
    """:func:`mul` without the backend's ``product``."""
    if b.is_zero(x) or b.is_zero(y):
        return 0
    if isinstance(x, (int, float)) and x == 1:
        return y
    if isinstance(y, (int, float)) and y == 1:
        return x
    if isinstance(x, (int, float)) and x == -1:
        return -y
    if isinstance(y, (int, float)) and y == -1:
        return -x
    product = getattr(b, "mul", None)
    return x * y if product is None else product(x, y)


def sub(b: Backend, x: Scalar, y: Scalar) -> Scalar:
    """``x - y``, skipping an exact zero on either side."""
    if b.is_zero(y):
        return x
    if b.is_zero(x):
        return -y
    difference = getattr(b, "sub", None)
    return x - y if difference is None else difference(x, y)


def dot(b: Backend, u: Sequence[Scalar], v: Sequence[Scalar]) -> Scalar:
    """``u . v`` for vectors of equal length (a backend's ``dot_product``, when it has one,
    does all of this itself)."""
    fused = getattr(b, "dot_product", None)
    if fused is not None:
        return fused(u, v)
    return add(b, *(mul(b, x, y) for x, y in zip(u, v, strict=True)))


def cross(b: Backend, u: Sequence[Scalar], v: Sequence[Scalar]) -> Vec:
    """``u x v`` for 3-vectors."""
    j, k = (1, 2, 0), (2, 0, 1)
    return [sub(b, mul(b, u[j[i]], v[k[i]]), mul(b, u[k[i]], v[j[i]])) for i in range(3)]


def vadd(b: Backend, *vs: Sequence[Scalar]) -> Vec:
    """The sum of 3-vectors."""
    return [add(b, *(v[i] for v in vs)) for i in range(3)]


def vscale(b: Backend, s: Scalar, v: Sequence[Scalar]) -> Vec:
    """``s v`` for a scalar ``s``."""
    return [mul(b, s, x) for x in v]


def matvec(b: Backend, m: Sequence[Sequence[Scalar]], v: Sequence[Scalar]) -> Vec:
    """``m v`` for a matrix given by its rows."""
    return [dot(b, row, v) for row in m]


def matmul(b: Backend, a: Sequence[Sequence[Scalar]], c: Sequence[Sequence[Scalar]]) -> list:
    """``a c`` for 3 x 3 matrices given by their rows."""
    return [[dot(b, a[i], [c[k][j] for k in range(3)]) for j in range(3)] for i in range(3)]


def is_zero_vec(b: Backend, v: Sequence[Scalar]) -> bool:
    """Whether every entry of ``v`` is an exact zero."""
    return all(b.is_zero(x) for x in v)


def _snap(x: float) -> float:
    """Round values within 1e-14 of 0 or +-1 (from cos(pi/2) and the like) onto them."""
    for target in (0.0, 1.0, -1.0):
        if abs(x - target) < 1e-14:
            return target
    return x


def rotation_coefficients(axis: Sequence[float]) -> list[list[tuple[float, float, float]]]:
    """R(axis, a)[i][j] = c_ij cos(a) + s_ij sin(a) + k_ij for a unit axis (Rodrigues)."""
    u = axis
    eps = [[0.0, -u[2], u[1]], [u[2], 0.0, -u[0]], [-u[1], u[0], 0.0]]
    return [[(_snap((1.0 if i == j else 0.0) - u[i] * u[j]), _snap(eps[i][j]),
              _snap(u[i] * u[j])) for j in range(3)] for i in range(3)]


def rotation_matrix(b: Backend, axis: Sequence[float], angle: Scalar) -> list:
    """The 3x3 rotation about the unit ``axis`` by ``angle`` (a float or a backend scalar)."""
    if isinstance(angle, (int, float)):
        c, s = math.cos(angle), math.sin(angle)
        return [[_snap(cc * c + ss * s + kk) for cc, ss, kk in row]
                for row in rotation_coefficients(axis)]
    angle = b.name(angle, "angle")  # a compound angle once, not inside both cos and sin
    c, s = b.name(b.cos(angle), "cos"), b.name(b.sin(angle), "sin")
    return [[add(b, mul(b, cc, c), mul(b, ss, s), kk) for cc, ss, kk in row]
            for row in rotation_coefficients(axis)]
