"""The paper's lumped cantilever (``field: cantilever``, ``adam-reference.md`` §3).

Each bending direction is a massless cantilever of length ``l_e`` loaded at its tip:
stiffness ``3 EI / l_e^3``. With ``slope_coupling`` the frame carried past the station turns
by the cantilever tip slope ``3 delta / (2 l_e)``: first about the link's z axis for a y
deflection (the sense of a positive joint angle), then, about the link's own y axis, turning
x toward z for a z deflection (a rotation about -y). A twist coordinate turns the carried
frame about x, with stiffness ``GJ / l_e``. A rod with mass moves with the static shape of
the tip-loaded cantilever (:meth:`CantileverField.shape`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..elements import ElasticLink, Matrix3
from ..reader import Vector3
from .base import AXIS, LinkField, RodStation, TipMotion, gauss_points


class CantileverField(LinkField):
    """The lumped cantilever (module docstring)."""

    name = "cantilever"

    def tip_motion(self, link: ElasticLink) -> TipMotion:
        """The tip: moved along each bending direction by its deflection, the frame past it
        turned by the tip slopes (with ``slope_coupling``) and the twist."""
        rates: dict[int, Vector3] = {}
        rotations: list[tuple[Vector3, dict[int, float]]] = []
        slope = 3.0 / (2.0 * link.elastic_length)
        for k, direction in enumerate(link.bending):
            rates[k] = AXIS[direction]
        if link.slope_coupling:
            # Both turns are about the link frame's own axes: first about z_i by the y slope,
            # then about -y_i by the z slope, i.e. R = R_{-y}(b) R_z(a) in the link frame.
            # Composed intrinsically (as the walk applies them) that is R_{-y}(b), then R_z(a).
            for k, direction in enumerate(link.bending):
                if direction == "z":
                    rotations.append(((0.0, -1.0, 0.0), {k: slope}))
            for k, direction in enumerate(link.bending):
                if direction == "y":
                    rotations.append((AXIS["z"], {k: slope}))
        if link.twist:
            rotations.append((AXIS["x"], {len(link.bending): 1.0}))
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

    def stiffness_matrix(self, link: ElasticLink) -> np.ndarray:
        """``diag(stiffnesses)`` (m, m)."""
        return np.diag(self.stiffnesses(link))

    def strain_energy(self, link: ElasticLink, deflections: list[Any]) -> Any:
        """``sum 1/2 k_i e_i^2`` [J]."""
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
            a = AXIS[direction]
            rates[k] = (value * a[0], value * a[1], value * a[2])
        rotations: list[tuple[Vector3, dict[int, float]]] = []
        if turn:
            rotations += [((0.0, -1.0, 0.0), {k: slope}) for k, direction
                          in enumerate(link.bending) if direction == "z"]
            rotations += [(AXIS["z"], {k: slope}) for k, direction
                          in enumerate(link.bending) if direction == "y"]
            if link.twist:
                rotations.append((AXIS["x"], {len(link.bending): xi}))
        x = link.length - link.elastic_length * (1.0 - xi)
        return TipMotion(translation=(x, 0.0, 0.0), translation_rates=rates,
                         rotations=tuple(rotations))

    def rod_stations(self, link: ElasticLink) -> tuple[RodStation, ...]:
        """Gauss-Legendre stations of the rod's mass (``ROD_GAUSS_POINTS``); none for a
        massless rod. Each carries ``w_i l_e mass_per_length`` and the section's rotary
        inertia ``w_i l_e rod_inertia`` (x polar, y, z)."""
        if not link.has_rod_mass:
            return ()
        turn = any(link.rod_inertia)
        out = []
        for xi, w in gauss_points():
            weight = w * link.elastic_length
            inertia: Matrix3 | None = None
            if turn:
                jx, jy, jz = (weight * v for v in link.rod_inertia)
                inertia = ((jx, 0.0, 0.0), (0.0, jy, 0.0), (0.0, 0.0, jz))
            out.append(RodStation(self.station_motion(link, xi, turn),
                                  weight * link.mass_per_length, inertia, weight))
        return tuple(out)
