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
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

from .arm import ElasticLink, Vector3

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


class ElasticLinkModel(Protocol):
    """What the derivation needs to know about an elastic link."""

    name: str

    def tip_motion(self, link: ElasticLink) -> TipMotion: ...

    def strain_energy(self, link: ElasticLink, deflections: list[Any]) -> Any: ...


class CantileverLumpedModel:
    """The reference lumped-parameter model (``adam-reference.md`` §3).

    Each bending direction is a massless cantilever of length ``l_e`` loaded at its tip:
    stiffness ``3 EI / l_e^3``. With ``slope_coupling`` the frame carried past the station
    turns by the cantilever tip slope ``3 delta / (2 l_e)``: first about the link's z axis for
    a y deflection (the sense of a positive joint angle), then, about the link's own y axis,
    turning x toward z for a z deflection (a rotation about -y). A twist coordinate turns the
    carried frame about x, with
    stiffness ``GJ / l_e``.
    """

    name = "cantilever-lumped"

    def tip_motion(self, link: ElasticLink) -> TipMotion:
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
        energy: Any = 0
        for k, e in zip(self.stiffnesses(link), deflections, strict=True):
            energy = energy + 0.5 * k * e * e
        return energy


ELASTIC_MODELS: dict[str, type] = {CantileverLumpedModel.name: CantileverLumpedModel}
