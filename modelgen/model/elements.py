"""The elements of an arm's chain: typed, frozen dataclasses, one per element type a
description gives (:mod:`modelgen.model.arm` reads them; the format is documented in
``docs/arm-format.md``).

* :class:`Joint`: a revolute or prismatic joint, a coordinate unless locked;
* :class:`Offset`: a rigid transform;
* :class:`ElasticLink`: a rigid proximal part and an elastic distal part ending at a tip
  station, in the cantilever or the beam field (the beam nodes' coordinates named by
  :func:`beam_coordinate_names`, a link moved to another field by :func:`elastic_link_in_field`);
* :class:`PointMass` and :class:`RigidBody`: mass at a point of the current frame.

All units are SI (m, kg, rad, N m^2, kg m^2).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from .reader import Vector3

Matrix3 = tuple[Vector3, Vector3, Vector3]


JOINT_KINDS = ("revolute", "prismatic")


@dataclass(frozen=True)
class Joint:
    """A joint along the unit ``axis`` of the current frame: a rotation about it
    (``kind="revolute"``, coordinate in rad) or a translation along it (``kind="prismatic"``,
    coordinate in m).

    ``fixed_angle`` [rad] locks a revolute joint, ``fixed_position`` [m] a prismatic one (no
    coordinate); ``drive_inertia`` is the reflected drive inertia [kg m^2, or kg for a
    prismatic joint], kinetic energy ``0.5 * drive_inertia * qd**2``.

    The limits are kept for the tools that use them (controller defaults, decomposition,
    simulation), not for the equations of motion: ``lower`` < ``upper`` [rad or m],
    ``velocity_limit`` [rad/s or m/s] and ``effort_limit`` [N m or N] (> 0), each None when not
    given; ``damping`` [N m s/rad or N s/m] and ``friction`` [N m or N] (>= 0, default 0).
    """

    name: str
    axis: Vector3
    fixed_angle: float | None = None
    drive_inertia: float = 0.0
    kind: str = "revolute"
    fixed_position: float | None = None
    lower: float | None = None
    upper: float | None = None
    velocity_limit: float | None = None
    effort_limit: float | None = None
    damping: float = 0.0
    friction: float = 0.0

    @property
    def is_coordinate(self) -> bool:
        return self.fixed_angle is None and self.fixed_position is None

    @property
    def is_prismatic(self) -> bool:
        return self.kind == "prismatic"

    @property
    def unit(self) -> str:
        """The coordinate's unit: ``rad`` or ``m``."""
        return "m" if self.is_prismatic else "rad"


@dataclass(frozen=True)
class Offset:
    """A rigid transform: first ``translation`` [m], then a rotation by ``angle`` [rad]
    about ``axis`` (both in the current frame)."""

    translation: Vector3 = (0.0, 0.0, 0.0)
    axis: Vector3 = (0.0, 0.0, 1.0)
    angle: float = 0.0


@dataclass(frozen=True)
class ElasticLink:
    """A lumped-parameter elastic link along the x axis of the current frame.

    The rigid part (``length - elastic_length``) is proximal; the elastic part is a massless
    spring ending at the tip station, which carries ``tip_mass`` [kg] and optionally a rotary
    inertia ``tip_inertia`` [kg m^2] (3x3, in the station frame). ``EI`` maps a bending
    direction (``"y"``, ``"z"``: the direction of the tip deflection) to its flexural rigidity
    [N m^2]; ``GJ`` [N m^2] is the torsional rigidity, used when ``twist`` is on.
    ``deflections`` names the coordinates: one per bending direction (in the order of
    ``bending``), then the twist.

    The elastic rod may carry its own mass: ``mass_per_length`` [kg/m] and ``rod_inertia``
    [kg m], the section's mass moments per length about the link's x (polar), y and z axes
    (``density`` times the section's polar and second moments of area). Structural damping is
    stiffness-proportional: ``rayleigh_beta`` [s], or ``damping_ratio`` [-] of the link's own
    fixed-base first mode (at most one of the two is set; neither means no damping).
    ``field`` is ``"cantilever"`` (the paper's lumped link) or ``"beam"``: for a massless rod
    an exact beam element per link (:func:`modelgen.model.fields.beam_strain_energy`), for a
    rod with mass ``elements`` equal Euler-Bernoulli elements whose nodes' displacements and
    rotations are the link's coordinates (:attr:`has_beam_nodes`). Then ``deflections`` names
    every coordinate of the link, in the order of :meth:`beam_dofs`: first the user's names
    (the tip node's ``u_y``, ``u_z`` and, with ``twist``, ``r_x``), then the generated
    ``<link>_<dof><node>`` (:func:`beam_coordinate_names`). ``elements`` is 1 otherwise.
    ``modes`` (a rod with mass in the beam field only; None: every node kept) reduces the
    link's interior nodes to its ``modes`` lowest clamped-clamped modes (Craig-Bampton:
    :mod:`modelgen.model.fields.modal_beam`): the coordinates are then the tip node's five
    (named as without ``modes``), then the modal amplitudes ``<link>_m<k>`` [m].
    """

    name: str
    length: float
    elastic_length: float
    EI: tuple[tuple[str, float], ...]
    tip_mass: float
    deflections: tuple[str, ...]
    bending: tuple[str, ...] = ("y", "z")
    GJ: float | None = None
    twist: bool = False
    slope_coupling: bool = True
    tip_inertia: Matrix3 | None = None
    mass_per_length: float = 0.0
    rod_inertia: Vector3 = (0.0, 0.0, 0.0)
    damping_ratio: float | None = None
    rayleigh_beta: float | None = None
    field: str = "cantilever"
    elements: int = 1
    modes: int | None = None

    @property
    def rod_mass(self) -> float:
        """Mass of the elastic part [kg]."""
        return self.mass_per_length * self.elastic_length

    @property
    def has_rod_mass(self) -> bool:
        """Whether the elastic rod carries mass or rotary inertia of its own."""
        return self.mass_per_length != 0.0 or any(v != 0.0 for v in self.rod_inertia)

    @property
    def has_beam_nodes(self) -> bool:
        """The beam field with rod mass: the link's coordinates are the absolute displacements
        and small rotations of its ``elements`` nodes (:meth:`beam_dofs`)."""
        return self.field == "beam" and self.has_rod_mass

    @property
    def named_deflections(self) -> tuple[str, ...]:
        """The coordinates the description names (or the defaults ``d<dir>_<link>``,
        ``tw_<link>``): one per bending direction, then the twist."""
        return self.deflections[:len(self.bending) + int(self.twist)]

    def beam_dofs(self) -> tuple[tuple[int, str], ...]:
        """``(node, dof)`` of each coordinate of a link with beam nodes (node 1 .. elements,
        the root node 0 clamped; dof one of :data:`BEAM_NODE_DOFS`), in the order of
        ``deflections``; empty for any other link. With ``modes``: those of the tip node's
        coordinates, which come first (the modal amplitudes after them are no node's)."""
        if not self.has_beam_nodes:
            return ()
        dofs = beam_dofs(self.elements, self.twist)
        if self.modes is None:
            return dofs
        return tuple(d for d in dofs if d[0] == self.elements)

    @property
    def coordinate_units(self) -> tuple[str, ...]:
        """The unit of each of the link's coordinates: ``m`` for a displacement, ``rad`` for
        a twist or a node rotation."""
        if self.has_beam_nodes:
            modal = ("m",) * (self.modes or 0)  # amplitudes scaled to the mode's largest u
            return tuple("m" if dof.startswith("u") else "rad"
                         for _, dof in self.beam_dofs()) + modal
        return tuple("m" if k < len(self.bending) else "rad"
                     for k in range(len(self.deflections)))

    def flexural_rigidity(self, direction: str) -> float:
        return dict(self.EI)[direction]


#: The coordinates of a beam node, in order: displacements along the link's y and z axes [m],
#: small rotations about its x (twist), y and z axes [rad].
BEAM_NODE_DOFS = ("uy", "uz", "rx", "ry", "rz")
#: The most elements a beam-field link with rod mass may have (``elements``), and the count
#: when the description gives none.
MAX_BEAM_ELEMENTS = 16
DEFAULT_BEAM_ELEMENTS = 4


def beam_dofs(elements: int, twist: bool) -> tuple[tuple[int, str], ...]:
    """The ``(node, dof)`` of a beam-field link's coordinates, in order: the tip node's
    ``uy``, ``uz`` (and ``rx`` with ``twist``), which keep the description's names, then every
    other node dof, node by node from the root (1 .. ``elements``), in the order of
    :data:`BEAM_NODE_DOFS`."""
    named = [(elements, "uy"), (elements, "uz")] + ([(elements, "rx")] if twist else [])
    rest = [(k, dof) for k in range(1, elements + 1) for dof in BEAM_NODE_DOFS
            if (k, dof) not in named]
    return tuple(named + rest)


def beam_coordinate_names(link_name: str, named: tuple[str, ...], elements: int,
                          twist: bool, modes: int | None = None) -> tuple[str, ...]:
    """Every coordinate name of a beam-field link with rod mass: the ``named`` ones
    (:meth:`ElasticLink.named_deflections`), then ``<link>_<dof><node>`` for the others, e.g.
    ``link3_uy1``, ``link3_rz4`` (:func:`beam_dofs`); with ``modes``, the tip node's only,
    then the modal amplitudes ``<link>_m1`` .. ``<link>_m<modes>``."""
    dofs = beam_dofs(elements, twist)
    if modes is not None:
        dofs = tuple(d for d in dofs if d[0] == elements)
    nodes = tuple(f"{link_name}_{dof}{node}" for node, dof in dofs[len(named):])
    return tuple(named) + nodes + tuple(f"{link_name}_m{k}" for k in range(1, (modes or 0) + 1))


def interior_coordinates(elements: int) -> int:
    """How many coordinates a beam-field link's interior nodes have (5 each, the root node
    clamped and the tip node kept): the most ``modes`` it can keep."""
    return len(BEAM_NODE_DOFS) * (elements - 1)


def elastic_link_in_field(link: ElasticLink, field: str) -> ElasticLink:
    """``link`` in ``field`` (``cantilever`` or ``beam``) with its coordinates renamed to
    match: a rod with mass in the beam field gets its nodes' coordinates
    (:func:`beam_coordinate_names`; the element count kept from a beam-field link, else
    :data:`DEFAULT_BEAM_ELEMENTS`), any other link its named deflections alone."""
    named = link.named_deflections
    if field == "beam" and link.has_rod_mass:
        elements = link.elements if link.has_beam_nodes else DEFAULT_BEAM_ELEMENTS
        modes = link.modes if link.has_beam_nodes else None
        names = beam_coordinate_names(link.name, named, elements, link.twist, modes)
        return replace(link, field=field, elements=elements, modes=modes, deflections=names)
    return replace(link, field=field, elements=1, modes=None, deflections=named)

@dataclass(frozen=True)
class PointMass:
    """A point mass [kg] at ``position`` [m] in the current frame."""

    name: str
    mass: float
    position: Vector3 = (0.0, 0.0, 0.0)


ZERO_INERTIA: Matrix3 = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))


@dataclass(frozen=True)
class RigidBody:
    """A rigid body fixed in the current frame: ``mass`` [kg] at the centre of mass ``com``
    [m] and the 3x3 ``inertia`` [kg m^2] about the centre of mass, in the current frame's
    axes (symmetric, positive semidefinite, satisfying the triangle inequalities).
    A point mass is the special case of zero inertia."""

    name: str
    mass: float
    com: Vector3 = (0.0, 0.0, 0.0)
    inertia: Matrix3 = ZERO_INERTIA

    @property
    def has_rotary_inertia(self) -> bool:
        return any(v != 0.0 for row in self.inertia for v in row)


#: Elements that carry mass at a point of the current frame (a station of the walk).
MASS_ELEMENTS = (PointMass, RigidBody)

Element = Joint | Offset | ElasticLink | PointMass | RigidBody

#: The elastic fields an elastic link may use (``ElasticLink.field``; ``field:`` at the top of
#: a description sets every link's default).
ELASTIC_FIELDS = ("cantilever", "beam")
