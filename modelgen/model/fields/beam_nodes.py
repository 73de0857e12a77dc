"""The beam field of a rod with mass (``field: beam`` with ``density`` and a section): the
link's coordinates are the nodes of ``elements`` Euler-Bernoulli elements along its elastic
part (:class:`BeamNodesField`)."""

from __future__ import annotations

import sys
from collections.abc import Sequence
from typing import Any

import numpy as np

from ...errors import ArmError
from ..elements import ElasticLink, Matrix3, beam_dofs
from ..reader import Vector3
from .base import AXIS, LinkField, RodStation, TipMotion, gauss_points


def hermite_shapes(xi: float, h: float) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """The cubic Hermite shapes of a beam element of length ``h`` [m] at ``xi = s / h``, for
    the node values ``(w_a, t_a, w_b, t_b)`` with ``t = dw/ds``: the values ``N`` [-, m] and
    their slopes ``dN/ds`` [1/m, -]."""
    values = (1.0 - 3.0 * xi**2 + 2.0 * xi**3, h * (xi - 2.0 * xi**2 + xi**3),
              3.0 * xi**2 - 2.0 * xi**3, h * (xi**3 - xi**2))
    slopes = ((6.0 * xi**2 - 6.0 * xi) / h, 1.0 - 4.0 * xi + 3.0 * xi**2,
              (6.0 * xi - 6.0 * xi**2) / h, 3.0 * xi**2 - 2.0 * xi)
    return values, slopes


class BeamNodesField(LinkField):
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
    * the rod's mass: ``ROD_GAUSS_POINTS`` stations per element (exact for the consistent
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
        rotations = tuple((AXIS[a], {idx[(n, f"r{a}")]: 1.0}) for a in "xyz")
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
        rotations = tuple((AXIS[axis], coeffs) for axis, coeffs
                          in (("x", r_x), ("y", r_y), ("z", r_z)) if coeffs)
        x = link.length - link.elastic_length + h * (a + xi)
        return TipMotion(translation=(x, 0.0, 0.0), translation_rates=rates,
                         rotations=rotations)

    def rod_stations(self, link: ElasticLink) -> tuple[RodStation, ...]:
        """``ROD_GAUSS_POINTS`` Gauss-Legendre stations per element, each of mass
        ``w_i h mass_per_length`` and rotary inertia ``w_i h rod_inertia`` (x polar, y, z)."""
        h = link.elastic_length / link.elements
        out = []
        for element in range(1, link.elements + 1):
            for xi, w in gauss_points():
                weight = w * h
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
        sp = sys.modules.get("sympy")  # SymPy terms only where SymPy is in use
        if sp is not None and terms and all(isinstance(t, sp.Expr) for t in terms):
            return sp.Add(*terms)  # one flattening, not one per term
        return sum(terms[1:], terms[0]) if terms else 0

    def check(self, arm: Any, link: ElasticLink, path: str) -> None:
        """Refuse, naming the link, a rod with mass the nodes do not cover: bending in both
        directions, GJ, slope coupling, a section's polar inertia and 5 coordinates a node."""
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
                            "modelgen.model.elements.elastic_link_in_field)")
        if problems:
            raise ArmError(f"field: beam with rod mass needs {'; '.join(problems)}",
                           source=arm.source, field=path)
