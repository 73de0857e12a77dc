"""The distributed mass of an elastic rod, as whole-rod integrals in the frame of its root.

A rod's sections (the elastic model's quadrature stations,
:meth:`~modelgen.model.elastic.ElasticLinkModel.rod_stations`) sit at ``rho(s) = r(s) + S(s) e``
in the link's root frame B, affine in the link's coordinates ``e`` (shape (n,)), and turn
relative to B at the rate ``Phi(s) e_dot`` (small rotations, so their inertia is taken along
B's axes). With ``mu`` the mass per length [kg/m] and ``j = diag(j_x, j_y, j_z)`` the
section's rotary inertia per length [kg m], the rod's kinetic energy, in the root frame's
velocity ``V`` and rate ``omega`` (in B) and ``e_dot``, is fixed by a few integrals along the
rod (the inertia invariants of the floating-frame formulation), each computed once, in numbers:

* ``m = mu int ds``, ``c(e) = mu int rho ds`` [kg m], ``C = mu int S ds`` (3, n),
* ``E_k(e) = mu int S_k rho^T ds`` (3, 3) per coordinate ``k``, which gives ``H_k = mu int rho x
  S_k ds`` and ``N = mu int (S e_dot) rho^T ds = sum_k e_dot_k E_k``,
* ``Q(e) = mu int rho rho^T ds``, the inertia about the root ``Theta = tr(Q) 1 - Q`` and the
  rotary ``J = int j ds``, ``P = int j Phi ds`` (3, n),
* the constant ``M_ee = mu int S^T S ds + int Phi^T j Phi ds`` (n, n).

The terms of M, h and g are then those of :mod:`modelgen.model.kinematics`'s stations summed
over the rod (exact for the translation; the rotary part as a gyrostat: ``j`` turns with B, the
sections spin in it at ``Phi e_dot``). With ``v_i``, ``w_i`` the root frame's Jacobian columns,
``a``, ``alpha`` its bias accelerations, ``omega`` its rate and ``gamma`` the gravity vector,
all in B::

    M_ij += v_i . (m v_j + w_j x c) + w_i . (c x v_j + (Theta + J) w_j)
    M_ik += v_i . C_k + w_i . (H_k + P_k),          M_kl += (M_ee)_kl
    h_i  += v_i . F + w_i . G
        F = m a + alpha x c + omega x (omega x c) + 2 omega x (C e_dot)
        G = c x a + (Theta + J) alpha + omega x ((Theta + J) omega + P e_dot)
            + 2 (tr(N) omega - N omega)
    h_k  += C_k . a + (H_k + P_k) . alpha + omega^T E_k omega - |omega|^2 tr(E_k)
            + 2 omega . (mu int (S e_dot) x S_k ds)
    g_i  += -v_i . (m gamma) - w_i . (c x gamma),   g_k += -C_k . gamma
    V    += -m g_vec . p - gamma . c
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .elastic import RodStation

Scalar = Any

#: (a, b, c, sign) of the permutation symbol's nonzero entries
_LEVI_CIVITA = ((0, 1, 2, 1.0), (1, 2, 0, 1.0), (2, 0, 1, 1.0),
                (0, 2, 1, -1.0), (2, 1, 0, -1.0), (1, 0, 2, -1.0))


@dataclass(frozen=True)
class RodIntegrals:
    """The integrals along one rod per unit mass per length (``length``, ``first`` ...) and per
    unit rotary inertia per length (``turn_first``, ``turn_second``), for ``n`` coordinates;
    quadrature over the rod's stations (exact for the polynomial shapes)."""

    length: float            # int ds [m]
    first: np.ndarray        # int r ds, (3,)
    second: np.ndarray       # int r r^T ds, (3, 3)
    rates: np.ndarray        # int S ds, (3, n)
    cross: np.ndarray        # cross[a, b, k] = int S[a, k] r[b] ds, (3, 3, n)
    products: np.ndarray     # products[a, b, k, l] = int S[a, k] S[b, l] ds, (3, 3, n, n)
    turn_first: np.ndarray   # int Phi ds, (3, n)
    turn_second: np.ndarray  # turn_second[a, k, l] = int Phi[a, k] Phi[a, l] ds, (3, n, n)
    # int ([Phi_k x] 1_a - 1_a [Phi_k x]) ds with 1_a = e_a e_a^T, (3, n, 3, 3)
    turn_inertia: np.ndarray


def rod_integrals(stations: Sequence[RodStation], n: int) -> RodIntegrals:
    """The integrals of a rod described by its quadrature ``stations`` (each with its length
    ``weight`` [m], its place ``translation`` + ``translation_rates`` e and its turn, the sum
    of its rotations' axes times their rates), over the link's ``n`` coordinates."""
    data = [(station.weight, station.motion) for station in stations]
    numeric = all(_is_number(w) and all(_is_number(x) for x in m.translation)
                  for w, m in data)
    kind: Any = float if numeric else object  # object: parameter symbols in the geometry
    length: Any = 0.0
    first = np.zeros(3, dtype=kind)
    second = np.zeros((3, 3), dtype=kind)
    rates = np.zeros((3, n), dtype=kind)
    cross = np.zeros((3, 3, n), dtype=kind)
    products = np.zeros((3, 3, n, n), dtype=kind)
    turn_first = np.zeros((3, n), dtype=kind)
    turn_second = np.zeros((3, n, n), dtype=kind)
    turn_inertia = np.zeros((3, n, 3, 3), dtype=kind)
    unit = np.eye(3)
    for w, motion in data:
        r = np.array(motion.translation, dtype=kind)
        S = np.zeros((3, n), dtype=kind)
        for k, rate in motion.translation_rates.items():
            S[:, k] = rate
        Phi = np.zeros((3, n), dtype=kind)
        for axis, coeffs in motion.rotations:
            for k, c in coeffs.items():
                Phi[:, k] += c * np.asarray(axis, dtype=float)
        length = length + w
        first += w * r
        second += w * np.multiply.outer(r, r)
        rates += w * S
        cross += w * np.multiply.outer(S, r).transpose(0, 2, 1)  # [a, b, k] = S[a, k] r[b]
        products += w * np.multiply.outer(S, S).transpose(0, 2, 1, 3)
        turn_first += w * Phi
        turn_second += w * Phi[:, :, None] * Phi[:, None, :]
        for k in range(n):
            skew = np.cross(np.eye(3), Phi[:, k])  # [phi x]: skew @ x = phi x x
            for a in range(3):
                axis = np.outer(unit[a], unit[a])
                turn_inertia[a, k] += w * (skew @ axis - axis @ skew)
    return RodIntegrals(length, first, second, rates, cross, products, turn_first, turn_second,
                        turn_inertia)


@dataclass
class RodMass:
    """A rod met on the walk: the frame at its root (a :class:`~modelgen.model.kinematics.Frame`),
    the indices ``ids`` of the link's coordinates, their values ``e`` and rates ``e_dot`` (backend
    scalars), the :class:`RodIntegrals`, the mass per length ``mu`` [kg/m] and the rotary inertia
    per length ``j`` [kg m] about the section's x, y, z (floats or parameter symbols)."""

    name: str
    frame: Any
    ids: list[int]
    e: list
    e_dot: list
    integrals: RodIntegrals
    mu: Scalar
    j: tuple

    def moved(self) -> set[int]:
        """The coordinates whose rates move some of the rod's mass or rotary inertia (the root
        frame's columns, a superset, and the link's own with a nonzero diagonal of M_ee)."""
        f = self.frame
        out = set(f.Jv) | set(f.Jw)
        own = _own_mass(self.integrals, self.mu, self.j)
        return out | {self.ids[k] for k in range(len(self.ids)) if own[k][k] != 0}


def _is_number(x: Any) -> bool:
    return isinstance(x, (int, float, np.integer, np.floating))


def _coefficient(c: Any) -> Any:
    """A number of the integrals as a float; a parameter expression as it is."""
    return float(c) if _is_number(c) else c


def _any_nonzero(values: np.ndarray) -> bool:
    return any(x != 0 for x in values.flat)


def _own_mass(ig: RodIntegrals, mu: Scalar, j: Sequence[Scalar]) -> list:
    """``M_ee`` (n, n) as nested lists of backend-agnostic scalars (numbers when ``mu`` and
    ``j`` are)."""
    n = ig.rates.shape[1]
    translation = sum(ig.products[a, a] for a in range(3))
    out: list = []
    for k in range(n):
        row = []
        for m in range(n):
            value: Any = _scaled(mu, _coefficient(translation[k, m]))
            for a in range(3):
                value = value + _scaled(j[a], _coefficient(ig.turn_second[a, k, m]))
            row.append(value)
        out.append(row)
    return out


def _scaled(s: Scalar, c: Any) -> Scalar:
    """``s * c``, 0 when either is an exact zero."""
    if (_is_number(c) and c == 0) or (_is_number(s) and s == 0):
        return 0.0
    return s * c


def rod_terms(b: Any, rod: RodMass, gvec: Sequence[float], M_terms: list, h_terms: list,
              g_terms: list, V_terms: list) -> None:
    """Add the rod's terms of M, h, g and the gravity potential V (module docstring) to the
    per-entry term lists of :func:`~modelgen.model.kinematics.equations_of_motion`."""
    from .kinematics import _add, _mul, _sub, cross, dot, vadd, vscale

    f, ig = rod.frame, rod.integrals
    n = len(rod.ids)
    mu, j = rod.mu, rod.j
    numeric_mu = _is_number(mu)
    scale = float(mu) if numeric_mu else 1.0  # folded into the numbers when it is one
    factor: Scalar = 1.0 if numeric_mu else mu

    def combo(s: Scalar, coeffs: np.ndarray, xs: Sequence[Scalar], constant: float = 0.0
              ) -> Scalar:
        """``s * (constant + sum coeffs_k xs_k)``, a number ``s`` folded into the numbers."""
        fold, outer = (float(s), 1.0) if _is_number(s) else (1.0, s)
        if fold == 0.0:
            return 0
        terms = [_mul(b, _coefficient(c) * fold, x) for c, x in zip(coeffs, xs, strict=True)
                 if c != 0]
        return _mul(b, outer, b.name(_add(b, constant * fold, *terms), f"lin_{rod.name}"))

    def lin(coeffs: np.ndarray, xs: Sequence[Scalar], constant: float = 0.0) -> Scalar:
        """``mu * (constant + sum coeffs_k xs_k)``."""
        return combo(mu, coeffs, xs, constant)

    def turned(xs: Sequence[Scalar]) -> list:
        """The change of the sections' rotary inertia (in B) with their turn by ``Phi xs``:
        ``sum_a j_a sum_k xs_k turn_inertia[a, k]`` (3, 3)."""
        return [[_add(b, *(combo(j[a], ig.turn_inertia[a, :, r, col], xs) for a in range(3)))
                 for col in range(3)] for r in range(3)]

    def name(v: Sequence[Scalar], hint: str) -> list:
        return [b.name(x, f"{hint}_{rod.name}") for x in v]

    axes = [[f.R[r][a] for r in range(3)] for a in range(3)]  # B's axes in the world

    def to_body(v: Sequence[Scalar]) -> list:
        return name([dot(b, axes[a], v) for a in range(3)], "B")

    zero = [0, 0, 0]
    keys = sorted(set(f.Jv) | set(f.Jw))
    assert not set(keys) & set(rod.ids), "a rod's root moves with its own coordinates"
    v = {i: to_body(f.Jv.get(i, zero)) for i in keys}
    w = {i: to_body(f.Jw.get(i, zero)) for i in keys}
    omega, acc, alpha = to_body(f.w), to_body(f.a_bias), to_body(f.alpha_bias)
    gamma = to_body(list(gvec))
    mass = _scaled(mu, ig.length)

    # c(e), u_ab = W_ab e (the products' contraction with e), E_k, Q
    c = name([lin(ig.rates[a], rod.e, ig.first[a]) for a in range(3)], "c")
    pairs = [(a, bb) for a in range(3) for bb in range(3) if _any_nonzero(ig.products[a, bb])]
    u = {(a, bb): [lin(ig.products[a, bb, k], rod.e) for k in range(n)] for a, bb in pairs}

    E_values: dict = {}

    def E(k: int, a: int, bb: int) -> Scalar:  # (E_k)_ab = mu (cross[a,b,k] + u_ab[k])
        if (k, a, bb) not in E_values:
            base = _scaled(factor, _coefficient(ig.cross[a, bb, k]) * scale)
            value = _add(b, base, u[(a, bb)][k]) if (a, bb) in u else base
            E_values[(k, a, bb)] = b.name(value, f"E_{rod.name}")
        return E_values[(k, a, bb)]

    Q = [[0] * 3 for _ in range(3)]
    for a in range(3):
        for bb in range(a, 3):
            linear = lin(ig.cross[a, bb] + ig.cross[bb, a], rod.e, _coefficient(ig.second[a, bb]))
            quadratic = dot(b, rod.e, u[(a, bb)]) if (a, bb) in u else 0
            Q[a][bb] = Q[bb][a] = b.name(_add(b, linear, quadratic), f"Q_{rod.name}")
    trace = _add(b, Q[0][0], Q[1][1], Q[2][2])
    rotary = [_scaled(j[a], ig.length) for a in range(3)]
    turn = turned(rod.e)
    inertia = [[_add(b, _sub(b, trace, Q[a][a]) if a == bb else _sub(b, 0, Q[a][bb]),
                     rotary[a] if a == bb else 0, turn[a][bb])
                for bb in range(3)] for a in range(3)]  # Theta + J + dJ(e), about B's origin

    def times_inertia(x: Sequence[Scalar]) -> list:
        return name([dot(b, inertia[a], x) for a in range(3)], "Iw")

    def levi(vec_of: Any) -> list:  # sum_bc eps_abc X[c][b] for X given by vec_of(c, b)
        out: list = [0, 0, 0]
        for a, bb, cc, sign in _LEVI_CIVITA:
            out[a] = _add(b, out[a], _mul(b, sign, vec_of(cc, bb)))
        return out

    H = [name(levi(lambda cc, bb, k=k: E(k, cc, bb)), "H") for k in range(n)]
    P = [[_scaled(j[a], _coefficient(ig.turn_first[a, k])) for a in range(3)]
         for k in range(n)]
    C = [[_scaled(factor, _coefficient(ig.rates[a, k]) * scale) for a in range(3)]
         for k in range(n)]

    # M: root columns with each other and with the link's coordinates; the own block is constant
    momentum = {i: name(vadd(b, vscale(b, mass, v[i]), cross(b, w[i], c)), "pm") for i in keys}
    moment = {i: name(vadd(b, cross(b, c, v[i]), times_inertia(w[i])), "am") for i in keys}

    def put(terms: list, i: int, k: int, value: Scalar) -> None:
        if not b.is_zero(value):
            terms[min(i, k)][max(i, k)].append(value)

    for x, i in enumerate(keys):
        for jj in keys[x:]:
            put(M_terms, i, jj, _add(b, dot(b, v[i], momentum[jj]), dot(b, w[i], moment[jj])))
        for k in range(n):
            put(M_terms, i, rod.ids[k], _add(b, dot(b, v[i], C[k]),
                                             dot(b, w[i], vadd(b, H[k], P[k]))))
    own = _own_mass(ig, mu, j)
    for k in range(n):
        for m in range(k, n):
            put(M_terms, rod.ids[k], rod.ids[m], own[k][m])

    # h
    Ce = name([lin(ig.rates[a], rod.e_dot) for a in range(3)], "Ced")
    Pe = name([_add(b, *(_mul(b, P[k][a], rod.e_dot[k]) for k in range(n))) for a in range(3)],
              "Ped")
    N = [[_add(b, *(_mul(b, rod.e_dot[k], E(k, a, bb)) for k in range(n))) for bb in range(3)]
         for a in range(3)]
    N = [name(row, "N") for row in N]
    trace_N = _add(b, N[0][0], N[1][1], N[2][2])
    F = vadd(b, vscale(b, mass, acc), cross(b, alpha, c), cross(b, omega, cross(b, omega, c)),
             vscale(b, 2.0, cross(b, omega, Ce)))
    F = name(F, "F")
    spin = vadd(b, times_inertia(omega), Pe)
    turning = turned(rod.e_dot)
    G = vadd(b, cross(b, c, acc), times_inertia(alpha), cross(b, omega, spin),
             [dot(b, turning[a], omega) for a in range(3)],
             vscale(b, 2.0, [_sub(b, _mul(b, trace_N, omega[a]), dot(b, N[a], omega))
                             for a in range(3)]))
    G = name(G, "G")
    for i in keys:
        h_terms[i].append(_add(b, dot(b, v[i], F), dot(b, w[i], G)))
    ud = {(cc, bb): [lin(ig.products[cc, bb, k], rod.e_dot) for k in range(n)]
          for cc, bb in pairs if cc != bb}
    omega_sq = dot(b, omega, omega)
    spread = [(a, bb) for a in range(3) for bb in range(3)
              if (a, bb) in u or _any_nonzero(ig.cross[a, bb])]
    for k in range(n):
        centrifugal = _add(b, *(_mul(b, _mul(b, omega[a], omega[bb]), E(k, a, bb))
                                for a, bb in spread))
        trace_E = _add(b, *(E(k, a, a) for a in range(3)))
        gyro = levi(lambda cc, bb, k=k: ud[(cc, bb)][k] if (cc, bb) in ud else 0)
        spun = [[_add(b, *(_scaled(j[a], _coefficient(ig.turn_inertia[a, k, r, col]))
                           for a in range(3)))
                 for col in range(3)] for r in range(3)]  # d(dJ)/de_k
        h_terms[rod.ids[k]].append(_add(
            b, dot(b, C[k], acc), dot(b, vadd(b, H[k], P[k]), alpha),
            _sub(b, centrifugal, _mul(b, omega_sq, trace_E)),
            _mul(b, 2.0, dot(b, omega, gyro)),
            _mul(b, -0.5, dot(b, omega, [dot(b, spun[a], omega) for a in range(3)]))))

    # g and V
    weight = vscale(b, mass, gamma)
    torque = cross(b, c, gamma)
    for i in keys:
        g_terms[i].append(_sub(b, 0, _add(b, dot(b, v[i], weight), dot(b, w[i], torque))))
    for k in range(n):
        g_terms[rod.ids[k]].append(_sub(b, 0, dot(b, C[k], gamma)))
    V_terms.append(_sub(b, 0, _add(b, _mul(b, mass, dot(b, list(gvec), f.p)),
                                   dot(b, gamma, c))))
