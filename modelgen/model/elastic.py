"""Elastic-link models: how a link's deflection coordinates move its tip station and what
strain energy they store.

The derivation asks an :class:`ElasticLinkModel` two things per link and nothing else, so a
different model (for example an exact lumped-field model whose stiffness depends on the
configuration) slots in by implementing the same two methods:

* :meth:`ElasticLinkModel.tip_motion`: the tip station's translation in the link frame, affine
  in the link's deflections, and the rotations of the frame carried past the station, each
  about a fixed axis by an angle linear in the deflections;
* :meth:`ElasticLinkModel.strain_energy`: the strain energy [J] as an expression in the
  deflections (any backend scalar), from which the derivation takes the elastic forces and the
  stiffness matrix by differentiation.

Two more describe a rod with mass and structural damping:

* :meth:`ElasticLinkModel.rod_stations`: quadrature stations of the rod's distributed mass
  (positions and section rotations from the link's shape functions, mass and rotary inertia
  weights), empty for a massless rod;
* :meth:`ElasticLinkModel.rayleigh_beta`: the stiffness-proportional damping coefficient [s]
  (the damping matrix is ``beta`` times the link's stiffness).

The beam field (``ElasticLink.field == "beam"``) has two forms: massless rods, one exact
element per link with the tip rotations condensed over the chain (:func:`beam_strain_energy`),
and rods with mass, ``elements`` elements per link whose nodes are the coordinates
(:class:`BeamNodesModel`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any, Protocol

import numpy as np
import scipy.linalg
import sympy as sp

from ..errors import ArmError
from .arm import ELASTIC_FIELDS, ElasticLink, Matrix3, Vector3, beam_dofs

_AXIS = {"x": (1.0, 0.0, 0.0), "y": (0.0, 1.0, 0.0), "z": (0.0, 0.0, 1.0)}


@dataclass(frozen=True)
class TipMotion:
    """Kinematics of a tip station relative to the link frame at the link root.

    ``translation`` is the constant part [m]; ``translation_rates[k]`` is the local vector the
    tip moves per unit of deflection ``k`` (an index into the link's ``deflections``).
    ``rotations`` are applied in order after the translation: each is ``(axis, {k: c})``, a
    rotation about the local unit ``axis`` by the angle ``sum(c * e_k)`` [rad].
    """

    translation: Vector3
    translation_rates: dict[int, Vector3]
    rotations: tuple[tuple[Vector3, dict[int, float]], ...]


@dataclass(frozen=True)
class RodStation:
    """A quadrature station of an elastic rod's distributed mass: ``motion`` as for the tip
    (relative to the link frame at the link root), ``mass`` [kg] and ``inertia`` [kg m^2] (3x3,
    in the station's turned frame) its quadrature weights, ``weight`` [m] the length of rod it
    stands for."""

    motion: TipMotion
    mass: float
    inertia: Matrix3 | None
    weight: float


class ElasticLinkModel(Protocol):
    """What the derivation needs to know about an elastic link."""

    name: str

    def tip_motion(self, link: ElasticLink) -> TipMotion: ...

    def strain_energy(self, link: ElasticLink, deflections: list[Any]) -> Any: ...

    def rod_stations(self, link: ElasticLink) -> tuple[RodStation, ...]: ...

    def rayleigh_beta(self, link: ElasticLink) -> float: ...


#: Gauss-Legendre points along a rod: 4 integrate the consistent mass of cubic shapes exactly
#: (the integrand of M is a polynomial of degree 6 in the position along the rod).
ROD_GAUSS_POINTS = 4


class CantileverLumpedModel:
    """The reference lumped-parameter model (``adam-reference.md`` §3).

    Each bending direction is a massless cantilever of length ``l_e`` loaded at its tip:
    stiffness ``3 EI / l_e^3``. With ``slope_coupling`` the frame carried past the station
    turns by the cantilever tip slope ``3 delta / (2 l_e)``: first about the link's z axis for
    a y deflection (the sense of a positive joint angle), then, about the link's own y axis,
    turning x toward z for a z deflection (a rotation about -y). A twist coordinate turns the
    carried frame about x, with
    stiffness ``GJ / l_e``.

    A link in the beam field with rod mass (``ElasticLink.has_beam_nodes``) is handed to
    :class:`BeamNodesModel` by every method; a massless beam-field link keeps this model's
    kinematics and mass (its stiffness is :func:`beam_strain_energy`'s, over the chain).
    """

    name = "cantilever-lumped"

    def tip_motion(self, link: ElasticLink) -> TipMotion:
        if link.has_beam_nodes:
            return BEAM_NODES.tip_motion(link)
        rates: dict[int, Vector3] = {}
        rotations: list[tuple[Vector3, dict[int, float]]] = []
        slope = 3.0 / (2.0 * link.elastic_length)
        for k, direction in enumerate(link.bending):
            rates[k] = _AXIS[direction]
        if link.slope_coupling:
            # Both turns are about the link frame's own axes: first about z_i by the y slope,
            # then about -y_i by the z slope, i.e. R = R_{-y}(b) R_z(a) in the link frame.
            # Composed intrinsically (as the walk applies them) that is R_{-y}(b), then R_z(a).
            for k, direction in enumerate(link.bending):
                if direction == "z":
                    rotations.append(((0.0, -1.0, 0.0), {k: slope}))
            for k, direction in enumerate(link.bending):
                if direction == "y":
                    rotations.append((_AXIS["z"], {k: slope}))
        if link.twist:
            rotations.append((_AXIS["x"], {len(link.bending): 1.0}))
        return TipMotion(translation=(link.length, 0.0, 0.0), translation_rates=rates,
                         rotations=tuple(rotations))

    def stiffnesses(self, link: ElasticLink) -> list[float]:
        """Diagonal stiffness per deflection: N/m for bending, N m/rad for twist."""
        le = link.elastic_length
        values = [3.0 * link.flexural_rigidity(d) / le**3 for d in link.bending]
        if link.twist:
            assert link.GJ is not None
            values.append(link.GJ / le)
        return values

    def strain_energy(self, link: ElasticLink, deflections: list[Any]) -> Any:
        if link.has_beam_nodes:
            return BEAM_NODES.strain_energy(link, deflections)
        energy: Any = 0
        for k, e in zip(self.stiffnesses(link), deflections, strict=True):
            energy = energy + 0.5 * k * e * e
        return energy

    # ---- the rod's own mass --------------------------------------------------------------

    @staticmethod
    def tip_slope(link: ElasticLink) -> float:
        """The tip slope per unit tip deflection [1/m]: ``3 / (2 l_e)`` with
        ``slope_coupling``, else 0."""
        return 3.0 / (2.0 * link.elastic_length) if link.slope_coupling else 0.0

    def shape(self, link: ElasticLink, xi: float) -> tuple[float, float]:
        """The bending shape at ``xi = s / l_e`` along the elastic part: the deflection per unit
        tip deflection ``N`` [-] and its slope ``dN/ds`` [1/m]. ``N`` is the cubic Hermite
        interpolation of the tip's deflection and slope (``tip_slope``) with the root clamped:
        ``N = 3 xi^2 - 2 xi^3 + c l_e (xi^3 - xi^2)``, with slope coupling the static shape of
        a tip-loaded cantilever ``(3 xi^2 - xi^3) / 2``."""
        le = link.elastic_length
        cl = self.tip_slope(link) * le
        value = 3.0 * xi**2 - 2.0 * xi**3 + cl * (xi**3 - xi**2)
        slope = (6.0 * xi - 6.0 * xi**2 + cl * (3.0 * xi**2 - 2.0 * xi)) / le
        return value, slope

    def station_motion(self, link: ElasticLink, xi: float, turn: bool) -> TipMotion:
        """The motion of the rod's section at ``xi = s / l_e`` (0 < xi < 1): translated by the
        shape ``N`` per deflection; with ``turn``, turned like the tip frame (about -y by the z
        slope, about z by the y slope, about x by the twist ``xi * tw``)."""
        value, slope = self.shape(link, xi)
        rates: dict[int, Vector3] = {}
        for k, direction in enumerate(link.bending):
            a = _AXIS[direction]
            rates[k] = (value * a[0], value * a[1], value * a[2])
        rotations: list[tuple[Vector3, dict[int, float]]] = []
        if turn:
            rotations += [((0.0, -1.0, 0.0), {k: slope}) for k, direction
                          in enumerate(link.bending) if direction == "z"]
            rotations += [(_AXIS["z"], {k: slope}) for k, direction
                          in enumerate(link.bending) if direction == "y"]
            if link.twist:
                rotations.append((_AXIS["x"], {len(link.bending): xi}))
        x = link.length - link.elastic_length * (1.0 - xi)
        return TipMotion(translation=(x, 0.0, 0.0), translation_rates=rates,
                         rotations=tuple(rotations))

    def rod_stations(self, link: ElasticLink) -> tuple[RodStation, ...]:
        """Gauss-Legendre stations of the rod's mass (:data:`ROD_GAUSS_POINTS`); none for a
        massless rod. Each carries ``w_i l_e mass_per_length`` and the section's rotary
        inertia ``w_i l_e rod_inertia`` (x polar, y, z)."""
        if link.has_beam_nodes:
            return BEAM_NODES.rod_stations(link)
        if not link.has_rod_mass:
            return ()
        points, weights = np.polynomial.legendre.leggauss(ROD_GAUSS_POINTS)
        turn = any(link.rod_inertia)
        out = []
        for t, w in zip(points, weights, strict=True):
            xi, weight = 0.5 * (float(t) + 1.0), 0.5 * float(w) * link.elastic_length
            inertia: Matrix3 | None = None
            if turn:
                jx, jy, jz = (weight * v for v in link.rod_inertia)
                inertia = ((jx, 0.0, 0.0), (0.0, jy, 0.0), (0.0, 0.0, jz))
            out.append(RodStation(self.station_motion(link, xi, turn),
                                  weight * link.mass_per_length, inertia, weight))
        return tuple(out)

    def own_matrices(self, link: ElasticLink) -> tuple[np.ndarray, np.ndarray]:
        """The link's own mass and stiffness matrices in its deflections, clamped at its root
        and carrying nothing past its tip, at zero deflection: ``(M, K)``, each (m, m)."""
        K = (BEAM_NODES.stiffness_matrix(link) if link.has_beam_nodes
             else np.diag(self.stiffnesses(link)))
        return _own_mass(link, self.tip_motion(link), self.rod_stations(link)), K

    def first_frequency(self, link: ElasticLink) -> float:
        """The link's own fixed-base first natural frequency [rad/s] (:meth:`own_matrices`);
        directions that move no inertia are left out. Raises :class:`ArmError` when no
        direction has inertia."""
        M, K = self.own_matrices(link)
        finite = np.diag(M) > 1e-300
        if not finite.any():
            raise ArmError("the link's own deflections move no mass, so it has no first mode "
                           "to damp; give 'rayleigh_beta' [s] instead",
                           field=f"{link.name}.damping_ratio")
        values = scipy.linalg.eigh(K[np.ix_(finite, finite)], M[np.ix_(finite, finite)],
                                   eigvals_only=True)
        return float(math.sqrt(values.min()))

    def rayleigh_beta(self, link: ElasticLink) -> float:
        """The stiffness-proportional damping coefficient [s]: ``rayleigh_beta`` as given, or
        ``2 zeta / omega_1`` for a ``damping_ratio`` zeta of the link's own first mode
        (stiffness-proportional damping gives a mode of frequency omega the ratio
        ``beta omega / 2``); 0 without damping."""
        if link.rayleigh_beta is not None:
            return link.rayleigh_beta
        if not link.damping_ratio:
            return 0.0
        return 2.0 * link.damping_ratio / self.first_frequency(link)


def _own_mass(link: ElasticLink, tip: TipMotion, rods: Sequence[RodStation]) -> np.ndarray:
    """The mass matrix (m, m) of a link's own deflections at zero deflection, clamped at its
    root: its tip body and rod stations, ``sum m Jv^T Jv + Jw^T I Jw`` with the stations'
    local Jacobians (a turn about the local axis ``a`` by ``c e_k`` is the column ``c a``)."""
    m = len(link.deflections)
    M = np.zeros((m, m))
    bodies = [(tip, link.tip_mass, link.tip_inertia)]
    bodies += [(st.motion, st.mass, st.inertia) for st in rods]
    for motion, mass, inertia in bodies:
        Jv = np.zeros((3, m))
        for k, rate in motion.translation_rates.items():
            Jv[:, k] = rate
        Jw = np.zeros((3, m))
        for axis, coeffs in motion.rotations:
            for k, c in coeffs.items():
                Jw[:, k] += c * np.asarray(axis)
        M += mass * Jv.T @ Jv
        if inertia is not None:
            M += Jw.T @ np.asarray(inertia) @ Jw
    return M


# ---- the beam field with rod mass: nodes ---------------------------------------------------


def hermite_shapes(xi: float, h: float) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """The cubic Hermite shapes of a beam element of length ``h`` [m] at ``xi = s / h``, for
    the node values ``(w_a, t_a, w_b, t_b)`` with ``t = dw/ds``: the values ``N`` [-, m] and
    their slopes ``dN/ds`` [1/m, -]."""
    values = (1.0 - 3.0 * xi**2 + 2.0 * xi**3, h * (xi - 2.0 * xi**2 + xi**3),
              3.0 * xi**2 - 2.0 * xi**3, h * (xi**3 - xi**2))
    slopes = ((6.0 * xi**2 - 6.0 * xi) / h, 1.0 - 4.0 * xi + 3.0 * xi**2,
              (6.0 * xi - 6.0 * xi**2) / h, 3.0 * xi**2 - 2.0 * xi)
    return values, slopes


class BeamNodesModel:
    """The beam field of a rod with mass (``ElasticLink.has_beam_nodes``): ``elements`` equal
    Euler-Bernoulli elements along the elastic part, in the link's root frame (a floating
    frame: small deflections, exact rigid-body kinematics). The link's coordinates are the
    nodes' absolute displacements ``u_y``, ``u_z`` [m] and small rotations ``r_x`` (twist),
    ``r_y``, ``r_z`` [rad] about the link axes (:meth:`ElasticLink.beam_dofs`); the root node
    is clamped. In-plane the slope is ``r_z = du_y/dx``, out of plane ``r_y = -du_z/dx``; the
    twist is linear along each element; the rod is rigid axially.

    * the tip: the link's end moved by the tip node's ``u_y``, ``u_z``, the frame past it
      turned about x, y, z by the tip node's ``r_x``, ``r_y``, ``r_z`` (in that order; the
      order matters at second order only);
    * the rod's mass: :data:`ROD_GAUSS_POINTS` stations per element (exact for the consistent
      mass of the cubic shapes), moved by the Hermite interpolation of the element's two
      nodes, turned by the shapes' slopes and the interpolated twist;
    * the strain energy ``1/2 e^T K e``, ``K`` the elements' assembled, root-clamped stiffness
      (a constant matrix per link: bending ``EI_y``, ``EI_z``, torsion ``GJ / h``).
    """

    name = "beam-nodes"

    @staticmethod
    def _index(link: ElasticLink) -> dict[tuple[int, str], int]:
        return {dof: k for k, dof in enumerate(link.beam_dofs())}

    def tip_motion(self, link: ElasticLink) -> TipMotion:
        """The tip node's motion (see the class docstring)."""
        idx = self._index(link)
        n = link.elements
        rates = {idx[(n, "uy")]: (0.0, 1.0, 0.0), idx[(n, "uz")]: (0.0, 0.0, 1.0)}
        rotations = tuple((_AXIS[a], {idx[(n, f"r{a}")]: 1.0}) for a in "xyz")
        return TipMotion(translation=(link.length, 0.0, 0.0), translation_rates=rates,
                         rotations=rotations)

    def station_motion(self, link: ElasticLink, element: int, xi: float) -> TipMotion:
        """The motion of the section at ``xi`` (0 .. 1) along ``element`` (1 .. elements):
        translated by the Hermite interpolation of its nodes' displacements and slopes, turned
        about x by the linear twist, about y and z by the slopes."""
        idx = self._index(link)
        h = link.elastic_length / link.elements
        values, slopes = hermite_shapes(xi, h)
        a, b = element - 1, element

        def combine(terms: Sequence[tuple[int, str, float]]) -> dict[int, float]:
            out: dict[int, float] = {}
            for node, dof, c in terms:
                if node > 0 and c != 0.0:  # the root node is clamped
                    k = idx[(node, dof)]
                    out[k] = out.get(k, 0.0) + c
            return out

        def plane(w: str, t: str, sign: float, shape: tuple[float, ...]) -> list:
            # w = N1 w_a + N2 t_a + N3 w_b + N4 t_b with t = sign * (the rotation dof)
            return [(a, w, shape[0]), (a, t, sign * shape[1]), (b, w, shape[2]),
                    (b, t, sign * shape[3])]

        u_y = combine(plane("uy", "rz", 1.0, values))
        u_z = combine(plane("uz", "ry", -1.0, values))
        rates: dict[int, Vector3] = {}
        for k, c in u_y.items():
            rates[k] = (0.0, c, 0.0)
        for k, c in u_z.items():
            y = rates.get(k, (0.0, 0.0, 0.0))[1]
            rates[k] = (0.0, y, c)
        r_x = combine([(a, "rx", 1.0 - xi), (b, "rx", xi)])
        r_y = {k: -c for k, c in combine(plane("uz", "ry", -1.0, slopes)).items()}
        r_z = combine(plane("uy", "rz", 1.0, slopes))
        rotations = tuple((_AXIS[axis], coeffs) for axis, coeffs
                          in (("x", r_x), ("y", r_y), ("z", r_z)) if coeffs)
        x = link.length - link.elastic_length + h * (a + xi)
        return TipMotion(translation=(x, 0.0, 0.0), translation_rates=rates,
                         rotations=rotations)

    def rod_stations(self, link: ElasticLink) -> tuple[RodStation, ...]:
        """:data:`ROD_GAUSS_POINTS` Gauss-Legendre stations per element, each of mass
        ``w_i h mass_per_length`` and rotary inertia ``w_i h rod_inertia`` (x polar, y, z)."""
        points, weights = np.polynomial.legendre.leggauss(ROD_GAUSS_POINTS)
        h = link.elastic_length / link.elements
        out = []
        for element in range(1, link.elements + 1):
            for t, w in zip(points, weights, strict=True):
                xi, weight = 0.5 * (float(t) + 1.0), 0.5 * float(w) * h
                jx, jy, jz = (weight * v for v in link.rod_inertia)
                inertia: Matrix3 = ((jx, 0.0, 0.0), (0.0, jy, 0.0), (0.0, 0.0, jz))
                out.append(RodStation(self.station_motion(link, element, xi),
                                      weight * link.mass_per_length, inertia, weight))
        return tuple(out)

    def stiffness_matrix(self, link: ElasticLink) -> np.ndarray:
        """The link's stiffness (m, m) over its coordinates (the order of ``deflections``):
        per element of length ``h`` the planar Hermite stiffness ``EI / h^3 [[12, 6h, -12,
        6h], [6h, 4h^2, -6h, 2h^2], ...]`` over ``(u_y, r_z)`` at both nodes (``EI_y``) and over
        ``(u_z, -r_y)`` (``EI_z``), and ``GJ / h [[1, -1], [-1, 1]]`` over the twists; the root
        node's rows and columns dropped (clamped)."""
        assert link.GJ is not None
        idx = self._index(link)
        m = len(link.deflections)
        K = np.zeros((m, m))
        h = link.elastic_length / link.elements
        bend = np.array([[12.0, 6.0 * h, -12.0, 6.0 * h],
                         [6.0 * h, 4.0 * h * h, -6.0 * h, 2.0 * h * h],
                         [-12.0, -6.0 * h, 12.0, -6.0 * h],
                         [6.0 * h, 2.0 * h * h, -6.0 * h, 4.0 * h * h]]) / h**3
        twist = np.array([[1.0, -1.0], [-1.0, 1.0]]) * link.GJ / h

        def place(block: np.ndarray, dofs: list[tuple[int, str, float]]) -> None:
            for (na, da, sa), row in zip(dofs, block, strict=True):
                for (nb, db, sb), value in zip(dofs, row, strict=True):
                    if na > 0 and nb > 0:
                        K[idx[(na, da)], idx[(nb, db)]] += sa * sb * value

        for a in range(link.elements):
            b = a + 1
            place(link.flexural_rigidity("y") * bend,
                  [(a, "uy", 1.0), (a, "rz", 1.0), (b, "uy", 1.0), (b, "rz", 1.0)])
            place(link.flexural_rigidity("z") * bend,
                  [(a, "uz", 1.0), (a, "ry", -1.0), (b, "uz", 1.0), (b, "ry", -1.0)])
            place(twist, [(a, "rx", 1.0), (b, "rx", 1.0)])
        return K

    def strain_energy(self, link: ElasticLink, deflections: list[Any]) -> Any:
        """``1/2 e^T K e`` [J] (:meth:`stiffness_matrix`), exact zeros skipped."""
        K = self.stiffness_matrix(link)
        terms = []
        for j, ej in enumerate(deflections):
            for k in range(j, len(deflections)):
                c = float(K[j, k]) * (0.5 if j == k else 1.0)
                if c != 0.0:
                    terms.append(c * ej * deflections[k])
        if terms and all(isinstance(t, sp.Expr) for t in terms):
            return sp.Add(*terms)  # one flattening, not one per term
        return sum(terms[1:], terms[0]) if terms else 0


BEAM_NODES = BeamNodesModel()


# ---- the beam field ---------------------------------------------------------------------------

#: The elastic fields an elastic link may use (``ElasticLink.field``).
FIELDS = ELASTIC_FIELDS


def arm_with_field(arm: Any, field: str) -> Any:
    """A copy of ``arm`` with every elastic link in ``field`` (one of :data:`FIELDS`), for a
    tool that compares the fields of one description. A rod with mass in the beam field gets
    its nodes' coordinates (:func:`~modelgen.model.arm.elastic_link_in_field`), and the
    controller section is read again for them. Raises :class:`ArmError` for an unknown field;
    a chain the beam field does not cover is refused when derived."""
    from .arm import check_names, elastic_link_in_field
    from .settings import read_controller

    if field not in FIELDS:
        raise ArmError(f"unknown elastic field {field!r}; known: {', '.join(FIELDS)}",
                       source=arm.source, field="field")
    chain = tuple(elastic_link_in_field(e, field) if isinstance(e, ElasticLink) else e
                  for e in arm.chain)
    out = replace(arm, chain=chain)
    if out.deflection_names != arm.deflection_names:  # rods with mass: node coordinates
        check_names(out)
        if arm.controller is not None:
            out = replace(out, controller=read_controller(
                arm.controller.given, joints=out.joint_names, deflections=out.deflection_names,
                source=arm.source))
    return out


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


def condensed_beam_field(arm: Any) -> bool:
    """Whether ``arm``'s elastic links are in the condensed beam field (massless rods, the
    tip rotations condensed over the chain: :func:`beam_strain_energy`)."""
    return any(link.field == "beam" and not link.has_rod_mass for link in arm.elastic_links)


def check_fields(arm: Any) -> None:
    """Refuse, with an :class:`ArmError` naming the link, what an arm's beam-field links do
    not cover (:func:`beam_strain_energy` for massless rods, :class:`BeamNodesModel` for rods
    with mass)."""
    for i, element in enumerate(arm.chain):
        if isinstance(element, ElasticLink) and element.has_beam_nodes:
            _check_beam_nodes_link(arm, element, f"chain[{i}]")
    if condensed_beam_field(arm):
        _check_beam_chain(arm)


def _check_beam_nodes_link(arm: Any, link: ElasticLink, path: str) -> None:
    problems = []
    if link.bending != ("y", "z"):
        problems.append("bending in both directions (bending: [y, z])")
    if link.GJ is None:
        problems.append("GJ (its torsional rigidity)")
    if not link.slope_coupling:
        problems.append("slope_coupling: true")
    if link.rod_inertia[0] <= 0.0:
        problems.append("the section's polar inertia for its nodes' twists ('density' with a "
                        "section, not 'mass_per_length')")
    if len(link.deflections) != len(beam_dofs(link.elements, link.twist)):
        problems.append(f"5 coordinates per node (it has {len(link.deflections)} for "
                        f"{link.elements} element(s); a link built in code gets them from "
                        "modelgen.model.arm.elastic_link_in_field)")
    if problems:
        raise ArmError(f"field: beam with rod mass needs {'; '.join(problems)}",
                       source=arm.source, field=path)


def _check_beam_chain(arm: Any) -> list[tuple[ElasticLink, list[Any]]]:
    """The elastic links of a condensed beam-field arm, each with the joints between the
    previous link's tip and it; raises :class:`ArmError` naming what the field does not
    cover."""
    from .arm import Joint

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
    if any(other.field != "beam" or other.has_rod_mass for other in arm.elastic_links):
        problems.append("every elastic link of the arm in the beam field with a massless rod "
                        "(the tip rotations are condensed over the chain; or give every "
                        "beam-field rod its mass)")
    if problems:
        raise ArmError(f"field: beam with a massless rod needs {'; '.join(problems)}",
                       source=arm.source, field=path)


ELASTIC_MODELS: dict[str, type] = {CantileverLumpedModel.name: CantileverLumpedModel}
