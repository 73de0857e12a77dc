"""The elastic fields: how an elastic link's coordinates move it, what its rod's mass is and
what energy its coordinates store, one module per field behind one protocol
(:class:`~modelgen.model.fields.base.ElasticField`):

* :mod:`.cantilever`: the paper's lumped cantilever (``field: cantilever``);
* :mod:`.beam_nodes`: the beam field of a rod with mass, its nodes as coordinates;
* :mod:`.modal_beam`: the same reduced to its tip node and a few clamped modes (``modes``);
* :mod:`.condensed_beam`: the beam field of massless rods, one exact element per link with the
  tip rotations condensed over the chain.

:mod:`.registry` maps a description's field name to the form covering each link
(:func:`field_of`). ``docs/extending.md`` shows how to add a field.
"""

from .base import ROD_GAUSS_POINTS, ElasticField, LinkField, RodStation, TipMotion, own_mass
from .beam_nodes import BeamNodesField, hermite_shapes
from .cantilever import CantileverField
from .condensed_beam import CondensedBeamField, beam_strain_energy
from .modal_beam import ModalBeamField, ModalReduction, nodal_link, reduction
from .registry import (
    BEAM_NODES,
    CANTILEVER,
    CONDENSED_BEAM,
    FIELDS,
    MODAL_BEAM,
    REGISTRY,
    arm_with_field,
    check_fields,
    field_of,
    strain_energy,
)

__all__ = ["BEAM_NODES", "CANTILEVER", "CONDENSED_BEAM", "FIELDS", "MODAL_BEAM", "REGISTRY",
           "ROD_GAUSS_POINTS", "BeamNodesField", "CantileverField", "CondensedBeamField",
           "ElasticField", "LinkField", "ModalBeamField", "ModalReduction", "RodStation",
           "TipMotion", "arm_with_field", "beam_strain_energy", "check_fields", "field_of",
           "hermite_shapes", "nodal_link", "own_mass", "reduction", "strain_energy"]
