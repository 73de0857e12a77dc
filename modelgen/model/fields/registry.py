"""The registry of elastic fields, and the few things done with the field of every link.

A description names a link's field (``field: cantilever`` or ``field: beam``, per link or for
the whole arm); :data:`REGISTRY` maps that name to the form that covers the link
(:func:`field_of`): the beam field is the node model for a rod with mass (reduced to a few
modes with ``modes``) and the condensed element for a massless rod. The derivation asks
each link's field for its motion, rod and energy (:func:`strain_energy` sums them), and
refuses what a field does not cover (:func:`check_fields`) before it walks the chain.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import replace
from typing import Any

from ...errors import ArmError
from ..algebra import Backend, Scalar, add
from ..arm import Arm, check_names
from ..elements import ELASTIC_FIELDS, ElasticLink, elastic_link_in_field
from ..settings import read_controller
from .base import ElasticField
from .beam_nodes import BeamNodesField
from .cantilever import CantileverField
from .condensed_beam import CondensedBeamField
from .modal_beam import ModalBeamField

CANTILEVER = CantileverField()
BEAM_NODES = BeamNodesField()
CONDENSED_BEAM = CondensedBeamField()
MODAL_BEAM = ModalBeamField()

#: The elastic fields by the name a description gives them, each picking its form for a link.
REGISTRY: dict[str, Callable[[ElasticLink], ElasticField]] = {
    "cantilever": lambda link: CANTILEVER,
    "beam": lambda link: ((BEAM_NODES if link.modes is None else MODAL_BEAM)
                          if link.has_rod_mass else CONDENSED_BEAM),
}
#: The names of the elastic fields (those a description accepts, ``ELASTIC_FIELDS``).
FIELDS: tuple[str, ...] = tuple(REGISTRY)
assert FIELDS == ELASTIC_FIELDS, "every field the description accepts has a registry entry"


def field_of(link: ElasticLink) -> ElasticField:
    """The field that covers ``link`` (its ``field`` and whether its rod has mass)."""
    return REGISTRY[link.field](link)


def _chain_fields(arm: Arm, hook: str) -> list[Any]:
    """The fields of ``arm``'s elastic links that have the arm-wide method ``hook``
    (``chain_energy``, ``check_chain``), each once, in the order of their first link."""
    out: list[Any] = []
    for link in arm.elastic_links:
        field = field_of(link)
        if hasattr(field, hook) and field not in out:
            out.append(field)
    return out


def check_fields(arm: Arm) -> None:
    """Refuse, with an :class:`ArmError` naming the link or element, what the fields of an
    arm's elastic links do not cover: each link by its field, then once per field whose
    links are covered together (``check_chain``)."""
    for i, element in enumerate(arm.chain):
        if isinstance(element, ElasticLink):
            field_of(element).check(arm, element, f"chain[{i}]")
    for field in _chain_fields(arm, "check_chain"):
        field.check_chain(arm)


def strain_energy(arm: Arm, b: Backend, q: Sequence[Scalar]) -> Scalar:
    """The strain energy [J] of all of ``arm``'s elastic links in the coordinates ``q``
    (ordered as ``arm.coordinates``): each link's own energy, and for a field whose energy
    couples links (``chain_energy``) that energy once, in place of its links' own."""
    index = {name: i for i, name in enumerate(arm.coordinates)}
    total: Scalar = 0
    for link in arm.elastic_links:
        field = field_of(link)
        if not hasattr(field, "chain_energy"):
            e = [q[index[n]] for n in link.deflections]
            total = add(b, total, field.strain_energy(link, e))
    for field in _chain_fields(arm, "chain_energy"):
        total = add(b, total, field.chain_energy(arm, b, q))
    return total


def arm_with_field(arm: Arm, field: str) -> Arm:
    """A copy of ``arm`` with every elastic link in ``field`` (one of :data:`FIELDS`), for a
    tool that compares the fields of one description. A rod with mass in the beam field gets
    its nodes' coordinates (:func:`~modelgen.model.elements.elastic_link_in_field`), and the
    controller section is read again for them. Raises :class:`ArmError` for an unknown field;
    a chain the beam field does not cover is refused when derived."""
    if field not in FIELDS:
        raise ArmError(f"unknown elastic field {field!r}; known: {', '.join(FIELDS)}",
                       source=arm.source, field="field")
    chain = tuple(elastic_link_in_field(e, field) if isinstance(e, ElasticLink) else e
                  for e in arm.chain)
    out = replace(arm, chain=chain)
    if out.deflection_names != arm.deflection_names:  # rods with mass: node coordinates
        check_names(out)
        if arm.controller is not None:  # gains naming the other field's: refused by the law
            out = replace(out, controller=read_controller(
                arm.controller.given, joints=out.joint_names, deflections=out.deflection_names,
                source=arm.source, other_deflections=(
                    *arm.deflection_names, *arm.controller.other_field_deflections)))
    return out
