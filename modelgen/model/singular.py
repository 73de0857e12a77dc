"""A singular mass matrix, found and named: a coordinate that moves no inertia.

M(q) is singular when some direction of the coordinate rates carries no kinetic energy: a
joint whose links have neither mass off its axis nor rotary inertia, a deflection whose tip
is massless with nothing beyond it. Its acceleration is then undetermined, and a numeric solve
returns huge or non-finite numbers. Three checks keep that from passing silently:

* :func:`coordinates_without_inertia`, structural, on the walk: a coordinate whose column is
  exactly zero in every station's ``Jv`` (stations with mass) and ``Jw`` (stations with
  rotary inertia) and that has no drive inertia;
* :func:`singular_coordinates`, numeric, on M at a configuration: the pivots of the
  ``L D L^T`` factorisation (no pivoting) against the largest diagonal entry; a pivot
  ``d_k <= tol * max_j M_jj`` flags coordinate ``k``. Since ``d_k >= lambda_min(M)`` and
  ``max_j M_jj <= lambda_max(M)``, a flag means ``cond(M) > 1 / tol``;
* :func:`checked_solve`, the same test inside the symbolic forward dynamics: the solution is
  NaN when a pivot fails it, which :meth:`modelgen.model.numeric.Model.forward_dynamics` turns
  into a :class:`~modelgen.errors.SingularMassMatrixError` (a finiteness check of the result
  in the fast path, the diagnosis only on failure).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import casadi as ca
import numpy as np

from ..errors import SingularMassMatrixError
from .algebra import Backend
from .arm import Arm
from .kinematics import ChainKinematics

#: A pivot ``d_k`` at most this fraction of the largest diagonal entry of M is singular
#: (``cond(M) > 1e14``).
PIVOT_TOLERANCE = 1e-14
#: Configurations at which a derived model's M is checked (seeded, joint angles in +-pi).
CHECK_CONFIGURATIONS = 3


def coordinates_without_inertia(arm: Arm, kin: ChainKinematics, b: Backend) -> tuple[str, ...]:
    """The coordinates of ``arm`` that move no inertia by the structure of the walk ``kin``
    (every Jacobian column of theirs exactly zero, no drive inertia), in coordinate order."""
    moved: set[int] = {k for k, inertia in kin.drive_inertia.items() if not b.is_zero(inertia)}
    for station in kin.stations:
        frame = station.frame
        if not b.is_zero(station.mass):
            moved |= {k for k, col in frame.Jv.items() if not all(b.is_zero(x) for x in col)}
        if station.inertia is not None:
            moved |= {k for k, col in frame.Jw.items() if not all(b.is_zero(x) for x in col)}
    for rod in kin.rods:
        moved |= rod.moved()
    return tuple(name for k, name in enumerate(arm.coordinates) if k not in moved)


def refuse_without_inertia(arm: Arm, kin: ChainKinematics, b: Backend) -> None:
    """Raise :class:`SingularMassMatrixError` when some coordinate moves no inertia by
    structure (:func:`coordinates_without_inertia`)."""
    names = coordinates_without_inertia(arm, kin, b)
    if names:
        raise SingularMassMatrixError(
            f"arm {arm.name!r}: the mass matrix is singular: {_listed(names)} "
            f"move{'s' if len(names) == 1 else ''} no inertia (no mass off the axis, no "
            "rotary inertia, no drive inertia beyond it); add the missing mass or inertia, "
            "or lock the joint", names)


def pivots(M: np.ndarray) -> np.ndarray:
    """The pivots ``d`` of ``M = L D L^T`` (no pivoting, ``L`` unit lower triangular), shape
    (n,); a zero or negative pivot ends the factorisation (the rest are NaN)."""
    n = M.shape[0]
    L = np.eye(n)
    d = np.full(n, np.nan)
    for j in range(n):
        d[j] = M[j, j] - (L[j, :j] ** 2) @ d[:j]
        if not d[j] > 0:
            break
        for i in range(j + 1, n):
            L[i, j] = (M[i, j] - (L[i, :j] * L[j, :j]) @ d[:j]) / d[j]
    return d


def singular_coordinates(M: np.ndarray, names: Sequence[str],
                         tol: float = PIVOT_TOLERANCE) -> tuple[str, ...]:
    """The coordinates whose ``L D L^T`` pivot fails ``d_k > tol * max_j M_jj``, empty when
    M is numerically positive definite. Coordinates that move (next to) nothing on their own
    (``M_kk`` below the bound) are named; otherwise the first failed pivot's."""
    M = np.asarray(M, dtype=float)
    diag = np.diag(M)
    bound = tol * max(float(diag.max(initial=0.0)), 0.0)
    d = pivots(M)
    bad = [k for k in range(len(names)) if not d[k] > bound]
    if not bad and bound > 0:
        return ()
    zero_diag = [k for k in range(len(names)) if not diag[k] > bound]
    if zero_diag:  # a coordinate that moves nothing at all: that is the one to name
        return tuple(names[k] for k in zero_diag)
    return (names[bad[0]],)


def check_mass_matrix(arm: Arm, mass_matrix: Callable[[np.ndarray], Any],
                      configurations: int = CHECK_CONFIGURATIONS) -> None:
    """Raise :class:`SingularMassMatrixError` when ``mass_matrix(q)`` (a function of the n
    coordinates) is singular at every one of a few seeded random configurations (joint
    coordinates in +-pi, or +-1 m for prismatic joints), naming the
    coordinate(s) that move no inertia. An isolated singular configuration is not refused
    (nor a lumped model's M singular at zero deflection only: the deflections are drawn in
    +-0.01 m or rad)."""
    names = arm.coordinates
    rng = np.random.default_rng(0)
    span = np.array([1.0 if j.is_prismatic else np.pi for j in arm.joints]
                    + [0.01] * len(arm.deflection_names))
    found: tuple[str, ...] = ()
    for _ in range(configurations):
        q = rng.uniform(-span, span)
        found = singular_coordinates(np.asarray(mass_matrix(q), dtype=float), names)
        if not found:
            return
    raise SingularMassMatrixError(
        f"arm {arm.name!r}: the mass matrix is singular (cond(M) > {1 / PIVOT_TOLERANCE:.0e} "
        f"at {configurations} random configurations): {_listed(found)} "
        f"move{'s' if len(found) == 1 else ''} no inertia independently of the other "
        "coordinates; add mass or rotary inertia that it moves, or lock it", found)


def checked_solve(M: ca.SX, rhs: ca.SX, tol: float = PIVOT_TOLERANCE) -> ca.SX:
    """``M^{-1} rhs`` by an ``L D L^T`` factorisation in CasADi SX (M symmetric positive
    definite), all NaN when a pivot fails ``d_k > tol * max_j M_jj`` (see :func:`pivots`).
    Each column of ``L`` and each step of the substitutions is one matrix product."""
    n = M.shape[0]
    largest: Any = M[0, 0]
    for j in range(1, n):
        largest = ca.fmax(largest, M[j, j])
    bound = tol * largest
    L = ca.SX.zeros(n, n)
    d = ca.SX.zeros(n, 1)
    ok: Any = ca.SX(1)
    for j in range(n):
        if j:
            scaled = L[j, :j].T * d[:j]  # (j, 1): L_jk d_k
            dj = M[j, j] - ca.mtimes(L[j, :j], scaled)
            below = M[j + 1:, j] - ca.mtimes(L[j + 1:, :j], scaled)
        else:
            dj, below = M[0, 0], M[1:, 0]
        d[j] = dj
        ok = ca.logic_and(ok, dj > bound)
        if j + 1 < n:
            L[j + 1:, j] = below / dj
    y = ca.SX.zeros(n, 1)
    for i in range(n):
        y[i] = rhs[i] - ca.mtimes(L[i, :i], y[:i]) if i else rhs[0]
    x = ca.SX.zeros(n, 1)
    for i in reversed(range(n)):
        x[i] = y[i] / d[i] - (ca.mtimes(L[i + 1:, i].T, x[i + 1:]) if i + 1 < n else 0)
    flag = ca.if_else(ok, 0.0, float("nan"))
    return x + flag


def _listed(names: Sequence[str]) -> str:
    quoted = [repr(n) for n in names]
    return f"coordinate {quoted[0]}" if len(quoted) == 1 else \
        f"coordinates {', '.join(quoted)}"
