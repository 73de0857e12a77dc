"""The distributed mass of an elastic rod, as whole-rod integrals in the frame of its root.

A rod's sections (the elastic model's quadrature stations,
:meth:`~modelgen.model.fields.ElasticField.rod_stations`) sit at ``rho(s) = r(s) + S(s) e``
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

from .algebra import Backend, add, cross, dot, mul, sub, vadd, vscale
from .fields import RodStation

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


@dataclass(frozen=True)
class RodFrame:
    """The rod's root frame B as the rod's terms need it, every vector in B's axes: the
    coordinates ``keys`` that move B, their Jacobian columns ``v[i]`` (linear) and ``w[i]``
    (angular), B's rate ``omega`` [rad/s], its bias accelerations ``acc`` [m/s^2] and ``alpha``
    [rad/s^2] (with q_ddot = 0) and the gravity vector ``gamma`` [m/s^2]."""

    keys: list[int]
    v: dict[int, list]
    w: dict[int, list]
    omega: list
    acc: list
    alpha: list
    gamma: list


def rod_frame(b: Backend, rod: RodMass, gvec: Sequence[float]) -> RodFrame:
    """The root frame of ``rod`` in its own axes (the world frame's vectors turned into B);
    ``gvec`` is gravity in the world [m/s^2]."""
    f = rod.frame
    axes = [[f.R[r][a] for r in range(3)] for a in range(3)]  # B's axes in the world

    def to_body(vec: Sequence[Scalar]) -> list:
        return _named(b, [dot(b, axes[a], vec) for a in range(3)], f"B_{rod.name}")

    zero = [0, 0, 0]
    keys = sorted(set(f.Jv) | set(f.Jw))
    assert not set(keys) & set(rod.ids), "a rod's root moves with its own coordinates"
    v = {i: to_body(f.Jv.get(i, zero)) for i in keys}
    w = {i: to_body(f.Jw.get(i, zero)) for i in keys}
    omega, acc, alpha = to_body(f.w), to_body(f.a_bias), to_body(f.alpha_bias)
    return RodFrame(keys, v, w, omega, acc, alpha, to_body(list(gvec)))


class RodInvariants:
    """The inertia invariants of one rod at its coordinates ``e`` (module docstring), as
    backend scalars: the mass ``mass`` [kg], ``c`` = c(e) [kg m], the inertia about B's origin
    ``inertia`` = Theta + J + dJ(e) [kg m^2] (3, 3), and per coordinate ``k`` the columns
    ``C[k]``, ``H[k]`` and ``P[k]`` (3,); ``E(k, a, b)`` gives (E_k)_ab, built on first use.
    :meth:`linear` and :meth:`turned` build the sums over the rod's coordinates that the
    terms of M and h share."""

    def __init__(self, b: Backend, rod: RodMass) -> None:
        self.b, self.rod, self.ig = b, rod, rod.integrals
        ig, mu, j, n = self.ig, rod.mu, rod.j, len(rod.ids)
        numeric_mu = _is_number(mu)
        self._scale = float(mu) if numeric_mu else 1.0  # folded into the numbers when one
        self._factor: Scalar = 1.0 if numeric_mu else mu
        self._E: dict = {}
        self.mass = _scaled(mu, ig.length)
        self.c = self.name([self.linear(ig.rates[a], rod.e, ig.first[a]) for a in range(3)],
                           "c")
        # u_ab = W_ab e: the products' contraction with e, for the pairs (a, b) that have any
        self.pairs = [(a, bb) for a in range(3) for bb in range(3)
                      if _any_nonzero(ig.products[a, bb])]
        self.u = {(a, bb): [self.linear(ig.products[a, bb, k], rod.e) for k in range(n)]
                  for a, bb in self.pairs}
        self.inertia = self._inertia()
        self.H = [self.name(self.levi(lambda cc, bb, k=k: self.E(k, cc, bb)), "H")
                  for k in range(n)]
        self.P = [[_scaled(j[a], _coefficient(ig.turn_first[a, k])) for a in range(3)]
                  for k in range(n)]
        self.C = [[_scaled(self._factor, _coefficient(ig.rates[a, k]) * self._scale)
                   for a in range(3)] for k in range(n)]

    def name(self, vec: Sequence[Scalar], hint: str) -> list:
        """``vec`` with each entry named ``<hint>_<rod>`` by the backend."""
        return _named(self.b, vec, f"{hint}_{self.rod.name}")

    def combination(self, s: Scalar, coeffs: np.ndarray, xs: Sequence[Scalar],
                    constant: float = 0.0) -> Scalar:
        """``s * (constant + sum_k coeffs_k xs_k)``, a number ``s`` folded into the numbers."""
        b = self.b
        fold, outer = (float(s), 1.0) if _is_number(s) else (1.0, s)
        if fold == 0.0:
            return 0
        terms = [mul(b, _coefficient(c) * fold, x) for c, x in zip(coeffs, xs, strict=True)
                 if c != 0]
        return mul(b, outer, b.name(add(b, constant * fold, *terms), f"lin_{self.rod.name}"))

    def linear(self, coeffs: np.ndarray, xs: Sequence[Scalar], constant: float = 0.0
               ) -> Scalar:
        """``mu * (constant + sum_k coeffs_k xs_k)``."""
        return self.combination(self.rod.mu, coeffs, xs, constant)

    def turned(self, xs: Sequence[Scalar]) -> list:
        """The change of the sections' rotary inertia (in B) with their turn by ``Phi xs``:
        ``sum_a j_a sum_k xs_k turn_inertia[a, k]`` (3, 3)."""
        b, j, ti = self.b, self.rod.j, self.ig.turn_inertia
        return [[add(b, *(self.combination(j[a], ti[a, :, r, col], xs) for a in range(3)))
                 for col in range(3)] for r in range(3)]

    def E(self, k: int, a: int, bb: int) -> Scalar:
        """(E_k)_ab = mu (cross[a, b, k] + u_ab[k]), named on first use."""
        if (k, a, bb) not in self._E:
            base = _scaled(self._factor, _coefficient(self.ig.cross[a, bb, k]) * self._scale)
            u = self.u.get((a, bb))
            value = add(self.b, base, u[k]) if u is not None else base
            self._E[(k, a, bb)] = self.b.name(value, f"E_{self.rod.name}")
        return self._E[(k, a, bb)]

    def levi(self, entry: Any) -> list:
        """``sum_bc eps_abc X_cb`` (3,) for the matrix X whose entries ``entry(c, b)`` gives."""
        b = self.b
        out: list = [0, 0, 0]
        for a, bb, cc, sign in _LEVI_CIVITA:
            out[a] = add(b, out[a], mul(b, sign, entry(cc, bb)))
        return out

    def times_inertia(self, x: Sequence[Scalar]) -> list:
        """``(Theta + J + dJ(e)) x`` (3,)."""
        return self.name([dot(self.b, self.inertia[a], x) for a in range(3)], "Iw")

    def _inertia(self) -> list:
        """Theta + J + dJ(e) (3, 3) from Q(e) = mu int rho rho^T ds."""
        b, ig, rod = self.b, self.ig, self.rod
        Q: list = [[0] * 3 for _ in range(3)]
        for a in range(3):
            for bb in range(a, 3):
                linear = self.linear(ig.cross[a, bb] + ig.cross[bb, a], rod.e,
                                     _coefficient(ig.second[a, bb]))
                quadratic = dot(b, rod.e, self.u[(a, bb)]) if (a, bb) in self.u else 0
                Q[a][bb] = Q[bb][a] = b.name(add(b, linear, quadratic), f"Q_{rod.name}")
        trace = add(b, Q[0][0], Q[1][1], Q[2][2])
        rotary = [_scaled(rod.j[a], ig.length) for a in range(3)]
        turn = self.turned(rod.e)
        return [[add(b, sub(b, trace, Q[a][a]) if a == bb else sub(b, 0, Q[a][bb]),
                     rotary[a] if a == bb else 0, turn[a][bb])
                 for bb in range(3)] for a in range(3)]


def rod_mass_terms(b: Backend, rod: RodMass, fr: RodFrame, inv: RodInvariants
                   ) -> dict[tuple[int, int], list]:
    """The rod's terms of M (module docstring, the ``M_ij``, ``M_ik`` and ``M_kl`` lines): a
    list of terms per entry ``(i, j)``, ``i <= j``, in the order they are met."""
    v, w, c = fr.v, fr.w, inv.c
    momentum = {i: inv.name(vadd(b, vscale(b, inv.mass, v[i]), cross(b, w[i], c)), "pm")
                for i in fr.keys}
    moment = {i: inv.name(vadd(b, cross(b, c, v[i]), inv.times_inertia(w[i])), "am")
              for i in fr.keys}
    out: dict[tuple[int, int], list] = {}

    def put(i: int, k: int, value: Scalar) -> None:
        if not b.is_zero(value):
            out.setdefault((min(i, k), max(i, k)), []).append(value)

    n = len(rod.ids)
    for x, i in enumerate(fr.keys):
        for jj in fr.keys[x:]:
            put(i, jj, add(b, dot(b, v[i], momentum[jj]), dot(b, w[i], moment[jj])))
        for k in range(n):
            put(i, rod.ids[k], add(b, dot(b, v[i], inv.C[k]),
                                   dot(b, w[i], vadd(b, inv.H[k], inv.P[k]))))
    own = _own_mass(rod.integrals, rod.mu, rod.j)
    for k in range(n):
        for m in range(k, n):
            put(rod.ids[k], rod.ids[m], own[k][m])
    return out


def rod_bias_terms(b: Backend, rod: RodMass, fr: RodFrame, inv: RodInvariants
                   ) -> dict[int, list]:
    """The rod's terms of h (module docstring: ``h_i`` with F and G, and ``h_k``): a list of
    terms per coordinate, in the order they are met."""
    ig, n, e_dot = rod.integrals, len(rod.ids), rod.e_dot
    omega, acc, alpha, c = fr.omega, fr.acc, fr.alpha, inv.c
    Ce = inv.name([inv.linear(ig.rates[a], e_dot) for a in range(3)], "Ced")
    Pe = inv.name([add(b, *(mul(b, inv.P[k][a], e_dot[k]) for k in range(n)))
                   for a in range(3)], "Ped")
    N = [[add(b, *(mul(b, e_dot[k], inv.E(k, a, bb)) for k in range(n))) for bb in range(3)]
         for a in range(3)]
    N = [inv.name(row, "N") for row in N]
    trace_N = add(b, N[0][0], N[1][1], N[2][2])
    F = inv.name(vadd(b, vscale(b, inv.mass, acc), cross(b, alpha, c),
                      cross(b, omega, cross(b, omega, c)),
                      vscale(b, 2.0, cross(b, omega, Ce))), "F")
    spin = vadd(b, inv.times_inertia(omega), Pe)
    turning = inv.turned(e_dot)
    G = inv.name(vadd(b, cross(b, c, acc), inv.times_inertia(alpha), cross(b, omega, spin),
                      [dot(b, turning[a], omega) for a in range(3)],
                      vscale(b, 2.0, [sub(b, mul(b, trace_N, omega[a]), dot(b, N[a], omega))
                                      for a in range(3)])), "G")
    out: dict[int, list] = {}
    for i in fr.keys:
        out.setdefault(i, []).append(add(b, dot(b, fr.v[i], F), dot(b, fr.w[i], G)))
    ud = {(cc, bb): [inv.linear(ig.products[cc, bb, k], e_dot) for k in range(n)]
          for cc, bb in inv.pairs if cc != bb}
    omega_sq = dot(b, omega, omega)
    spread = [(a, bb) for a in range(3) for bb in range(3)
              if (a, bb) in inv.u or _any_nonzero(ig.cross[a, bb])]
    for k in range(n):
        centrifugal = add(b, *(mul(b, mul(b, omega[a], omega[bb]), inv.E(k, a, bb))
                               for a, bb in spread))
        trace_E = add(b, *(inv.E(k, a, a) for a in range(3)))
        gyro = inv.levi(lambda cc, bb, k=k: ud[(cc, bb)][k] if (cc, bb) in ud else 0)
        spun = [[add(b, *(_scaled(rod.j[a], _coefficient(ig.turn_inertia[a, k, r, col]))
                          for a in range(3)))
                 for col in range(3)] for r in range(3)]  # d(dJ)/de_k
        out.setdefault(rod.ids[k], []).append(add(
            b, dot(b, inv.C[k], acc), dot(b, vadd(b, inv.H[k], inv.P[k]), alpha),
            sub(b, centrifugal, mul(b, omega_sq, trace_E)),
            mul(b, 2.0, dot(b, omega, gyro)),
            mul(b, -0.5, dot(b, omega, [dot(b, spun[a], omega) for a in range(3)]))))
    return out


def rod_gravity_terms(b: Backend, rod: RodMass, fr: RodFrame, inv: RodInvariants,
                      gvec: Sequence[float]) -> tuple[dict[int, list], Scalar]:
    """The rod's terms of g per coordinate and its gravity potential V [J] (module docstring,
    the ``g_i``, ``g_k`` and ``V`` lines); ``gvec`` is gravity in the world [m/s^2]."""
    gamma = fr.gamma
    weight = vscale(b, inv.mass, gamma)
    torque = cross(b, inv.c, gamma)
    out: dict[int, list] = {}
    for i in fr.keys:
        out.setdefault(i, []).append(
            sub(b, 0, add(b, dot(b, fr.v[i], weight), dot(b, fr.w[i], torque))))
    for k in range(len(rod.ids)):
        out.setdefault(rod.ids[k], []).append(sub(b, 0, dot(b, inv.C[k], gamma)))
    potential = sub(b, 0, add(b, mul(b, inv.mass, dot(b, list(gvec), rod.frame.p)),
                              dot(b, gamma, inv.c)))
    return out, potential


@dataclass(frozen=True)
class RodTerms:
    """One rod's share of the equations of motion: lists of terms per entry of M (``(i, j)``,
    ``i <= j``), of h and of g (per coordinate), and its gravity potential [J]."""

    mass: dict[tuple[int, int], list]
    bias: dict[int, list]
    gravity: dict[int, list]
    potential: Scalar


def rod_terms(b: Backend, rod: RodMass, gvec: Sequence[float]) -> RodTerms:
    """The rod's terms of M, h, g and the gravity potential V (module docstring), for
    :func:`~modelgen.model.kinematics.equations_of_motion` to add to those of the stations;
    ``gvec`` is gravity in the world [m/s^2]."""
    fr = rod_frame(b, rod, gvec)
    inv = RodInvariants(b, rod)
    mass = rod_mass_terms(b, rod, fr, inv)
    bias = rod_bias_terms(b, rod, fr, inv)
    gravity, potential = rod_gravity_terms(b, rod, fr, inv, gvec)
    return RodTerms(mass, bias, gravity, potential)


def _named(b: Backend, vec: Sequence[Scalar], hint: str) -> list:
    return [b.name(x, hint) for x in vec]
