"""The beam field of massless rods (``field: beam`` without rod mass): one exact
Euler-Bernoulli element per link, bending in both planes and torsion, the tip rotations
condensed over the chain (:class:`CondensedBeamField`).

The links keep the cantilever's coordinates, kinematics and tip masses; their energy couples
them (the next link's lever arm twists and bends this one), so the field supplies it for the
whole chain at once (:func:`beam_strain_energy`). Structural damping acts on each link's own
root-clamped stiffness, the cantilever's (:meth:`CondensedBeamField.strain_energy`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from ...errors import ArmError
from ..elements import ElasticLink, Joint
from .cantilever import CantileverField


class CondensedBeamField(CantileverField):
    """Massless rods in the beam field (module docstring)."""

    name = "beam-condensed"

    def chain_energy(self, arm: Any, b: Any, q: Sequence[Any]) -> Any:
        """The strain energy [J] of every elastic link of ``arm`` (all in this field):
        :func:`beam_strain_energy`."""
        return beam_strain_energy(arm, b, q)

    def check_chain(self, arm: Any) -> None:
        """Refuse, naming the link or element, a chain the condensed field does not cover
        (:func:`_check_beam_chain`; once per arm, the links are checked there)."""
        _check_beam_chain(arm)


def beam_strain_energy(arm: Any, b: Any, q: Sequence[Any]) -> Any:
    """The strain energy [J] of an arm's elastic links as one exact Euler-Bernoulli beam
    element each (bending in both planes, torsion; massless rods, rigid axially), in the
    model's own coordinates: the station deflections ``w`` of the walk's kinematics.

    Each link's true tip deflection ``delta_l`` and tip rotation ``phi_l`` (relative to its
    root frame, link axes) store ``V_l = 1/2 [delta; phi]^T K_tip [delta; phi]`` (the tip block
    of a clamped element). The walk turns the frame past tip ``l`` by the cantilever slope
    ``S w_l``; the true frame is off by ``Delta_l = A_l Delta_{l-1} + phi_l - S w_l`` (``A_l``
    the rotation from tip ``l-1``'s axes to link ``l``'s, at the joint angles in ``q``), so
    for the stations to be where the walk puts them the true deflection of the next link is
    ``delta_l = w_l - (A_l Delta_{l-1} x r_l)_{y,z}`` (``r_l = (L_l, 0, 0)``: the next tip
    seen from this one). The tip rotations carry no inertia (massless rods, point tip masses)
    and are condensed statically, exactly: the last link's gives the cantilever
    ``3 EI / l_e^3``; the others' are eliminated by ``K = H_ww - H_wp H_pp^-1 H_pw``, which
    depends on the joint angles (link ``l+1``'s lever arm twists and bends link ``l``).
    ``b`` is the backend (``cos``, ``sin``); ``q`` the coordinates, ordered as
    ``arm.coordinates``. Raises :class:`ArmError` for a chain the field does not cover."""
    links = _check_beam_chain(arm)
    index = {name: i for i, name in enumerate(arm.coordinates)}
    n = len(links)
    n_w, n_p = 2 * n, 3 * (n - 1)
    # z = [w (2 per link); phi (3 per link but the last)]; each quantity a row of coefficients
    zero = [0.0] * (n_w + n_p)

    def unit(k: int) -> list:
        row = list(zero)
        row[k] = 1.0
        return row

    def comb(*terms: tuple[Any, list]) -> list:
        return [_lin(*((c, row[k]) for c, row in terms)) for k in range(n_w + n_p)]

    quadratic: list[tuple[Any, list, list]] = []  # (coefficient, row_a, row_b): c a.z b.z
    delta_prev: list[list] = [list(zero), list(zero), list(zero)]  # Delta_{l-1}, tip axes
    for i, (link, between) in enumerate(links):
        A = _rotation_between(b, between, q, index)  # tip l-1 axes -> link l axes: v_l = A v
        D = [comb(*((A[r][c], delta_prev[c]) for c in range(3))) for r in range(3)]
        L, le = link.length, link.elastic_length
        w_y, w_z = unit(2 * i), unit(2 * i + 1)
        d_y = comb((1.0, w_y), (-L, D[2]))  # w - (D x r)_y,  D x r = (0, L D_z, -L D_y)
        d_z = comb((1.0, w_z), (L, D[1]))
        EI_y, EI_z = link.flexural_rigidity("y"), link.flexural_rigidity("z")
        if i == n - 1:  # nothing beyond: the tip rotation condenses to the cantilever
            quadratic += [(1.5 * EI_y / le**3, d_y, d_y), (1.5 * EI_z / le**3, d_z, d_z)]
            break
        p_x, p_y, p_z = (unit(n_w + 3 * i + k) for k in range(3))
        # bending along y: (delta_y, phi_z), phi_z = d delta_y / dx
        quadratic += _bending_terms(EI_y, le, d_y, p_z, -1.0)
        # bending along z: (delta_z, phi_y), phi_y = -d delta_z / dx
        quadratic += _bending_terms(EI_z, le, d_z, p_y, 1.0)
        quadratic.append((0.5 * link.GJ / le, p_x, p_x))
        c = 1.5 / le  # the walk's tip slope per unit deflection (slope coupling)
        delta_prev = [comb((1.0, D[0]), (1.0, p_x)),
                      comb((1.0, D[1]), (1.0, p_y), (c, w_z)),   # S w = (0, -c w_z, c w_y)
                      comb((1.0, D[2]), (1.0, p_z), (-c, w_y))]
    H = [[0.0] * (n_w + n_p) for _ in range(n_w + n_p)]
    for coeff, ra, rb in quadratic:
        for j, a in enumerate(ra):
            if _nonzero(a):
                for k, bb in enumerate(rb):
                    if _nonzero(bb):
                        term = coeff * a * bb
                        H[j][k] = H[j][k] + term
                        H[k][j] = H[k][j] + term
    # H now holds 2 x (1/2 z^T H z) coefficients: V = 1/2 z^T H z
    K = _condense(H, n_w)
    w = [q[index[name]] for link, _ in links for name in link.deflections]
    energy: Any = 0
    for j in range(n_w):
        for k in range(n_w):
            if _nonzero(K[j][k]):
                energy = energy + 0.5 * K[j][k] * w[j] * w[k]
    return energy


def _bending_terms(EI: float, le: float, delta: list, phi: list, sign: float
                   ) -> list[tuple[float, list, list]]:
    """The tip block of a clamped element in one plane, ``EI / le^3 [[12, s 6 le], [s 6 le,
    4 le^2]]`` over ``(delta, phi)`` (``s`` = -1 when phi is the slope, +1 when it is minus
    the slope), as terms ``c a.z b.z`` of ``1/2 z^T H z``."""
    k = EI / le**3
    return [(0.5 * 12.0 * k, delta, delta), (sign * 6.0 * le * k, delta, phi),
            (0.5 * 4.0 * le * le * k, phi, phi)]


def _nonzero(x: Any) -> bool:
    return not (isinstance(x, (int, float)) and x == 0)


def _condense(H: list, n_keep: int) -> list:
    """``H_kk - H_kc H_cc^-1 H_ck`` for the first ``n_keep`` coordinates kept, by Gaussian
    elimination of the others (``H_cc`` symmetric positive definite: no pivoting)."""
    H = [list(row) for row in H]
    size = len(H)
    for p in range(size - 1, n_keep - 1, -1):  # eliminate from the last coordinate down
        pivot = H[p][p]
        for j in range(p):
            if not _nonzero(H[j][p]):
                continue
            factor = H[j][p] / pivot
            for k in range(p):
                if _nonzero(H[p][k]):
                    H[j][k] = H[j][k] - factor * H[p][k]
    return [row[:n_keep] for row in H[:n_keep]]


def _rotation_between(b: Any, joints: Sequence[Any], q: Sequence[Any],
                      index: dict[str, int]) -> list:
    """``A = R^T`` for ``R`` the product of the joints' rotations (from one elastic link's tip
    axes to the next link's axes): ``A`` maps a vector's components in the tip axes to the
    next link's axes. Backend scalars, not named (the energy is differentiated)."""
    R: list = [[1.0 if i == j else 0.0 for j in range(3)] for i in range(3)]
    for joint in joints:
        angle = q[index[joint.name]] if joint.is_coordinate else joint.fixed_angle
        if isinstance(angle, (int, float)):
            c, s = math.cos(angle), math.sin(angle)
            c, s = (0.0 if abs(c) < 1e-15 else c), (0.0 if abs(s) < 1e-15 else s)
        else:
            c, s = b.cos(angle), b.sin(angle)
        u = joint.axis
        eps = [[0.0, -u[2], u[1]], [u[2], 0.0, -u[0]], [-u[1], u[0], 0.0]]
        Rj = [[_lin(((1.0 if i == j else 0.0) - u[i] * u[j], c), (eps[i][j], s),
                    (u[i] * u[j], 1.0)) for j in range(3)] for i in range(3)]
        R = [[_lin(*((R[i][k], Rj[k][j]) for k in range(3))) for j in range(3)]
             for i in range(3)]
    return [[R[j][i] for j in range(3)] for i in range(3)]


def _lin(*terms: tuple[Any, Any]) -> Any:
    """``sum a * b`` skipping exact zeros (keeps symbolic expressions small)."""
    out: Any = 0.0
    for a, b in terms:
        if _nonzero(a) and _nonzero(b):
            term = a if (isinstance(b, float) and b == 1.0) else (
                b if (isinstance(a, float) and a == 1.0) else a * b)
            out = term if (isinstance(out, float) and out == 0.0) else out + term
    return out


def _check_beam_chain(arm: Any) -> list[tuple[ElasticLink, list[Any]]]:
    """The elastic links of a condensed beam-field arm, each with the joints between the
    previous link's tip and it; raises :class:`ArmError` naming what the field does not
    cover."""
    out: list[tuple[ElasticLink, list[Any]]] = []
    between: list[Any] = []
    seen_link = False
    for i, element in enumerate(arm.chain):
        path = f"chain[{i}]"
        if isinstance(element, ElasticLink):
            _check_beam_link(arm, element, path)
            out.append((element, between))
            between, seen_link = [], True
        elif not seen_link:
            continue
        elif isinstance(element, Joint) and not element.is_prismatic:
            between.append(element)
        elif getattr(element, "mass", 0.0) or getattr(element, "has_rotary_inertia", False):
            raise ArmError("the beam field with massless rods takes no mass past the first "
                           "elastic link other than the links' tip masses (it would turn with "
                           "the condensed tip rotations; give the rods their mass, 'density' "
                           "with a section, to place it)", source=arm.source, field=path)
        elif len(out) < len(arm.elastic_links):
            raise ArmError("the beam field with massless rods takes only revolute joints "
                           "between elastic links (the next tip must lie on the next link's "
                           "axis; give the rods their mass to allow more)", source=arm.source,
                           field=path)
    return out


def _check_beam_link(arm: Any, link: ElasticLink, path: str) -> None:
    problems = []
    if link.bending != ("y", "z"):
        problems.append("bending in both directions (bending: [y, z])")
    if link.twist:
        problems.append("no twist coordinate (the field condenses the torsion of massless "
                        "rods)")
    if link.GJ is None:
        problems.append("GJ (its torsional rigidity)")
    if not link.slope_coupling:
        problems.append("slope_coupling: true")
    if link.tip_inertia is not None:
        problems.append("a point tip mass (no tip_inertia: the condensed tip rotations carry "
                        "no inertia; give the rod its mass, 'density' with a section, to turn "
                        "a tip body)")
    if any(other.field != link.field or other.has_rod_mass for other in arm.elastic_links):
        problems.append("every elastic link of the arm in the beam field with a massless rod "
                        "(the tip rotations are condensed over the chain; or give every "
                        "beam-field rod its mass)")
    if problems:
        raise ArmError(f"field: beam with a massless rod needs {'; '.join(problems)}",
                       source=arm.source, field=path)
