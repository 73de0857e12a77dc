"""What a strain gauge reads, from the same elastic field as the dynamics.

Every field here is linear in the link's coordinates at the gauge, so a gauge's strain is
``sum_k c_k e_k`` with constant coefficients (:func:`gauge_coefficients`):

* the cantilever field (``field: cantilever``): each bending direction is a massless
  cantilever loaded at its tip by the force ``F = 3 EI delta / l_e^3`` that holds the
  deflection ``delta``; the bending moment at ``s`` from the root is ``F (l_e - s)``, the
  curvature ``M / EI`` and the fibre strain ``c M / EI = 3 c delta (l_e - s) / l_e^3``; the
  twist ``tw`` is uniform along the rod (torque ``GJ tw / l_e``), the surface shear strain
  ``c tw / l_e`` and the 45-degree strain half of it;
* the beam field of a rod with mass (``field: beam`` with nodes): the curvature of the cubic
  Hermite interpolation of the gauge's element (``w'' `` of the nodes' ``u_y, r_z`` in
  plane, ``u_z, -r_y`` out of plane) and the element's linear twist rate; reduced to modes
  (``modes``), the same through the link's Craig-Bampton basis.

The condensed beam of massless rods condenses its tip rotations over the chain, so its
curvature depends on the posture; its gauges are refused (:func:`check_gauge`).
"""

from __future__ import annotations

from typing import Any

from ...errors import ArmError
from ..elements import ElasticLink
from ..sensors import StrainGauge
from .modal_beam import nodal_link, project_coefficients, reduction


def check_gauge(link: ElasticLink, gauge: StrainGauge, path: str) -> None:
    """Refuse a gauge whose link's field has no posture-independent strain here."""
    if link.field == "beam" and not link.has_beam_nodes:
        raise ArmError("a strain gauge on a massless rod in the beam field is not covered (its "
                       "curvature is condensed over the chain); use the cantilever field or "
                       "give the rod its mass", field=path)


def uncovered_gauges(arm: Any) -> list[str]:
    """The names of ``arm``'s strain gauges whose link's field gives no strain here (see
    :func:`check_gauge`); empty when every gauge is covered."""
    links = {link.name: link for link in arm.elastic_links}
    return [g.name for g in arm.sensors.strain_gauges
            if links[g.link].field == "beam" and not links[g.link].has_beam_nodes]


def gauge_coefficients(link: ElasticLink, gauge: StrainGauge) -> dict[int, float]:
    """The gauge's strain per unit of each of the link's coordinates (by index into
    ``link.deflections``): ``strain = sum c_k e_k`` [-], before the bridge factor and the
    offset. Raises :class:`ArmError` for a field it does not cover."""
    check_gauge(link, gauge, gauge.name)
    if link.has_beam_nodes and link.modes is not None:  # the node model's, through T
        return project_coefficients(_beam_nodes(nodal_link(link), gauge),
                                    reduction(link).basis)
    if link.has_beam_nodes:
        return _beam_nodes(link, gauge)
    le, c, s = link.elastic_length, gauge.fibre, gauge.at
    if gauge.direction == "torsion":
        return {len(link.bending): 0.5 * c / le}
    k = link.bending.index(gauge.direction)
    return {k: 3.0 * c * (le - s) / le**3}


def _beam_nodes(link: ElasticLink, gauge: StrainGauge) -> dict[int, float]:
    """The beam-node field: the curvature (or twist rate) of the gauge's element."""
    n = link.elements
    h = link.elastic_length / n
    element = min(int(gauge.at / h), n - 1) + 1          # nodes element-1 (a) .. element (b)
    xi = gauge.at / h - (element - 1)
    index = {dof: k for k, dof in enumerate(link.beam_dofs())}
    out: dict[int, float] = {}

    def add(node: int, dof: str, value: float) -> None:
        if node > 0:                                      # the root node is clamped
            k = index[(node, dof)]
            out[k] = out.get(k, 0.0) + value

    a, b = element - 1, element
    if gauge.direction == "torsion":
        add(a, "rx", -0.5 * gauge.fibre / h)
        add(b, "rx", 0.5 * gauge.fibre / h)
        return out
    # Second derivatives of the Hermite shapes for (w_a, t_a, w_b, t_b), t = dw/ds.
    ddn = ((12.0 * xi - 6.0) / h**2, (6.0 * xi - 4.0) / h,
           (6.0 - 12.0 * xi) / h**2, (6.0 * xi - 2.0) / h)
    w, t, sign = ("uy", "rz", 1.0) if gauge.direction == "y" else ("uz", "ry", -1.0)
    # The fibre on the side away from the deflection is stretched by c w''.
    c = gauge.fibre
    add(a, w, c * ddn[0])
    add(a, t, c * sign * ddn[1])
    add(b, w, c * ddn[2])
    add(b, t, c * sign * ddn[3])
    return out
