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
element per link with the tip rotations condensed over the chain
(:func:`modelgen.model.beam_field.beam_strain_energy`), and rods with mass, ``elements``
elements per link whose nodes are the coordinates (:class:`BeamNodesModel`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
import scipy.linalg
import sympy as sp

from ..errors import ArmError
from .arm import ElasticLink, Matrix3, Vector3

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


ELASTIC_MODELS: dict[str, type] = {CantileverLumpedModel.name: CantileverLumpedModel}
