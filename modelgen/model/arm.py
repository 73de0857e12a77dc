"""Arm descriptions: typed, validated objects read from YAML.

An arm is a serial chain of elements, walked from the base frame outwards:

* ``joint``: a revolute joint about ``axis`` (in the current frame), or with
  ``kind: prismatic`` a translation along it; a coordinate unless it has a ``fixed_angle``
  (``fixed_position`` for a prismatic joint), then it is locked there;
* ``offset``: a rigid transform (``translation`` [m], optional ``rotation``);
* ``elastic_link``: a rigid proximal part and an elastic distal part of length
  ``elastic_length`` (massless unless given a density or a mass per length) ending at a lumped
  tip mass (a *station*), with bending deflections along the link frame's y and/or z axes and
  an optional twist about its x axis, optionally with structural damping, in the cantilever
  or the beam field (``field``, per link or for the whole arm; a rod with mass in the beam
  field is ``elements`` elements whose nodes are its coordinates);
* ``point_mass``: a point mass [kg] at a point of the current frame;
* ``body``: a rigid body (mass, centre of mass, 3x3 inertia about it) fixed in the current frame.

The end-effector is a point of the frame reached at the end of the chain. All units are SI
(m, kg, rad, N m^2, kg m^2). The format is documented in ``docs/arm-format.md``.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

from ..errors import ArmError
from .reader import (
    MAX_NAME_LENGTH,
    FieldReader,
    Vector3,
    join,
)
from .reader import kind as _kind
from .settings import (
    ControllerSettings,
    TaskConstraintError,
    TaskSettings,
    read_controller,
    read_task,
)
from .yamlfile import load_yaml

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
        ``deflections``; empty for any other link."""
        return beam_dofs(self.elements, self.twist) if self.has_beam_nodes else ()

    @property
    def coordinate_units(self) -> tuple[str, ...]:
        """The unit of each of the link's coordinates: ``m`` for a displacement, ``rad`` for
        a twist or a node rotation."""
        if self.has_beam_nodes:
            return tuple("m" if dof.startswith("u") else "rad" for _, dof in self.beam_dofs())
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
                          twist: bool) -> tuple[str, ...]:
    """Every coordinate name of a beam-field link with rod mass: the ``named`` ones
    (:meth:`ElasticLink.named_deflections`), then ``<link>_<dof><node>`` for the others, e.g.
    ``link3_uy1``, ``link3_rz4`` (:func:`beam_dofs`)."""
    dofs = beam_dofs(elements, twist)
    return tuple(named) + tuple(f"{link_name}_{dof}{node}" for node, dof in dofs[len(named):])


def elastic_link_in_field(link: ElasticLink, field: str) -> ElasticLink:
    """``link`` in ``field`` (``cantilever`` or ``beam``) with its coordinates renamed to
    match: a rod with mass in the beam field gets its nodes' coordinates
    (:func:`beam_coordinate_names`; the element count kept from a beam-field link, else
    :data:`DEFAULT_BEAM_ELEMENTS`), any other link its named deflections alone."""
    named = link.named_deflections
    if field == "beam" and link.has_rod_mass:
        elements = link.elements if link.has_beam_nodes else DEFAULT_BEAM_ELEMENTS
        names = beam_coordinate_names(link.name, named, elements, link.twist)
        return replace(link, field=field, elements=elements, deflections=names)
    return replace(link, field=field, elements=1, deflections=named)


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


@dataclass(frozen=True)
class Arm:
    """A validated arm description. Build one with :func:`load_arm` or :func:`arm_from_dict`.

    ``task`` and ``controller`` are the typed, validated ``task:`` and ``controller:``
    sections (:mod:`modelgen.model.settings`; ``controller`` None when the file gives none).
    """

    name: str
    gravity: Vector3
    base_translation: Vector3
    base_axis: Vector3
    base_angle: float
    chain: tuple[Element, ...]
    end_effector: Vector3
    task: TaskSettings = field(default_factory=TaskSettings)
    controller: ControllerSettings | None = None
    description: str = ""
    source: str | None = None

    @property
    def joints(self) -> tuple[Joint, ...]:
        """The joints that are coordinates, in chain order."""
        return tuple(e for e in self.chain if isinstance(e, Joint) and e.is_coordinate)

    @property
    def elastic_links(self) -> tuple[ElasticLink, ...]:
        return tuple(e for e in self.chain if isinstance(e, ElasticLink))

    @property
    def joint_names(self) -> tuple[str, ...]:
        return tuple(j.name for j in self.joints)

    @property
    def deflection_names(self) -> tuple[str, ...]:
        return tuple(n for link in self.elastic_links for n in link.deflections)

    @property
    def coordinates(self) -> tuple[str, ...]:
        """All generalised coordinates: joint coordinates (angles [rad], prismatic
        displacements [m]) in chain order, then deflections."""
        return self.joint_names + self.deflection_names

    @property
    def prismatic_joint_names(self) -> tuple[str, ...]:
        """The moving prismatic joints (coordinates in m), in chain order."""
        return tuple(j.name for j in self.joints if j.is_prismatic)

    def refuse_prismatic(self, what: str) -> None:
        """Raise :class:`ArmError` when the arm has a moving prismatic joint, for ``what`` (a
        tool that treats every joint coordinate as an angle)."""
        if self.prismatic_joint_names:
            raise ArmError(f"{what} supports revolute joints only; prismatic joint(s) "
                           f"{', '.join(self.prismatic_joint_names)} (coordinates in m)",
                           source=self.source, field="chain")

    def to_dict(self) -> dict[str, Any]:
        """A plain, JSON-serialisable form (the source path left out; the task and controller
        settings typed, see :meth:`TaskSettings.to_dict`)."""
        data = {f: getattr(self, f) for f in ("name", "gravity", "base_translation",
                                              "base_axis", "base_angle", "end_effector",
                                              "description")}
        data["chain"] = [{"type": _TYPE_OF[type(e)], **asdict(e)} for e in self.chain]
        data["task"] = self.task.to_dict()
        data["controller"] = self.controller.to_dict() if self.controller else None
        return data

    def mechanics(self) -> dict[str, Any]:
        """The mechanical description as plain data: :meth:`to_dict` without the description
        text and the task and controller sections (what :meth:`fingerprint` hashes)."""
        data = self.to_dict()
        for key in ("description", "task", "controller"):
            data.pop(key)
        return data

    def fingerprint(self) -> str:
        """SHA-256 of the mechanical description: everything the equations of motion depend
        on (independent of file layout, comments, the description text and the task and
        controller sections). Exact: two arms whose numbers differ in the last bit differ;
        compare computed descriptions with :func:`mechanical_differences`."""
        text = json.dumps(self.mechanics(), sort_keys=True, default=list)
        return hashlib.sha256(text.encode()).hexdigest()


def mechanical_differences(a: Arm, b: Arm, *, rtol: float = 1e-11,
                           atol: float = 1e-14) -> list[str]:
    """Where the mechanics of two arms differ (:meth:`Arm.mechanics`), one line per field
    path (e.g. ``chain[17].angle: 2.22059402765 vs 2.22059402765037``); numbers agree when
    ``|x - y| <= atol + rtol max(|x|, |y|)`` (units as in the description), everything else
    must be equal. Empty when the arms agree. The defaults admit the 12 significant digits of
    an arm file written by the URDF import (:data:`modelgen.model.urdf_read.
    SIGNIFICANT_DIGITS`)."""
    out: list[str] = []

    def walk(x: Any, y: Any, path: str) -> None:
        if isinstance(x, Mapping) and isinstance(y, Mapping):
            for key in sorted(set(x) | set(y), key=str):
                if key not in x or key not in y:
                    out.append(f"{join(path, str(key))}: only in the "
                               f"{'second' if key not in x else 'first'} arm")
                else:
                    walk(x[key], y[key], join(path, str(key)))
        elif isinstance(x, (list, tuple)) and isinstance(y, (list, tuple)):
            if len(x) != len(y):
                out.append(f"{path}: {len(x)} entries vs {len(y)}")
            else:
                for i, (u, v) in enumerate(zip(x, y, strict=True)):
                    walk(u, v, f"{path}[{i}]")
        elif (isinstance(x, (int, float)) and isinstance(y, (int, float))
              and not isinstance(x, bool) and not isinstance(y, bool)):
            if not (x == y or abs(x - y) <= atol + rtol * max(abs(x), abs(y))):
                out.append(f"{path}: {x!r} vs {y!r}")
        elif x != y:
            out.append(f"{path}: {x!r} vs {y!r}")

    walk(a.mechanics(), b.mechanics(), "")
    return out


_TYPE_OF = {Joint: "joint", Offset: "offset", ElasticLink: "elastic_link", PointMass: "point_mass",
            RigidBody: "body"}


# --------------------------------------------------------------------------------------------
# Loading and validation
# --------------------------------------------------------------------------------------------


def load_arm(path: str | Path) -> Arm:
    """Read and validate an arm description (YAML). Raises :class:`ArmError`."""
    return arm_from_dict(load_yaml(path, ArmError), source=str(path))


_TOP_KEYS = {"name", "description", "gravity", "base", "chain", "end_effector", "task",
             "controller", "field"}
#: The elastic fields an elastic link may use (``ElasticLink.field``; ``field:`` at the top of
#: a description sets every link's default).
ELASTIC_FIELDS = ("cantilever", "beam")
_ELEMENT_KEYS = {
    "joint": ({"type", "name", "axis", "kind", "fixed_angle", "fixed_angle_deg",
               "fixed_position", "drive_inertia", "limits", "damping", "friction"},
              {"type", "name", "axis"}),
    "offset": ({"type", "translation", "rotation"}, {"type"}),
    "elastic_link": (
        {"type", "name", "length", "elastic_length", "EI", "GJ", "tip_mass", "tip_inertia",
         "bending", "twist", "slope_coupling", "deflections", "density", "diameter", "area",
         "second_moments", "mass_per_length", "damping_ratio", "rayleigh_beta", "field",
         "elements"},
        {"type", "name", "length", "elastic_length", "EI", "tip_mass"},
    ),
    "point_mass": ({"type", "name", "mass", "position"}, {"type", "name", "mass"}),
    "body": ({"type", "name", "mass", "com", "inertia"}, {"type", "name", "mass"}),
}
_LIMIT_KEYS = {"lower", "upper", "velocity", "effort"}


def arm_from_dict(data: Any, *, source: str | None = None) -> Arm:
    """Validate a description given as plain data (as read from YAML). Raises ArmError."""
    r = FieldReader(source)
    top = r.mapping(data, "", _TOP_KEYS, {"name", "chain", "end_effector"})
    name = r.name(top["name"], "name")
    gravity = r.vector(top.get("gravity", [0.0, 0.0, -9.81]), "gravity")

    base_translation: Vector3 = (0.0, 0.0, 0.0)
    base_axis: Vector3 = (0.0, 0.0, 1.0)
    base_angle = 0.0
    if "base" in top:
        base = r.mapping(top["base"], "base", {"translation", "rotation"}, set())
        if "translation" in base:
            base_translation = r.vector(base["translation"], "base.translation")
        if "rotation" in base:
            base_axis, base_angle = _rotation(r, base["rotation"], "base.rotation")

    chain_data = top["chain"]
    if not isinstance(chain_data, list) or not chain_data:
        raise r.fail("chain", f"must be a non-empty list of elements, got {_kind(chain_data)}")
    default_field = r.choice(top.get("field", "cantilever"), "field", ELASTIC_FIELDS)
    chain = tuple(_element(r, item, f"chain[{i}]", default_field)
                  for i, item in enumerate(chain_data))

    ee = r.mapping(top["end_effector"], "end_effector", {"point"}, set())
    end_effector = r.vector(ee.get("point", [0.0, 0.0, 0.0]), "end_effector.point")

    description = top.get("description", "")
    if not isinstance(description, str):
        raise r.fail("description", f"must be text, got {_kind(description)}")
    arm = Arm(name=name, gravity=gravity, base_translation=base_translation,
              base_axis=base_axis, base_angle=base_angle, chain=chain,
              end_effector=end_effector, description=description, source=source)
    _check_chain(r, arm)
    task = read_task(top.get("task"), source=source, joint_names=arm.joint_names)
    posture_deg = task.given.get("nominal_posture_deg")
    if isinstance(posture_deg, Mapping):
        for joint in arm.prismatic_joint_names:
            if joint in posture_deg:
                raise TaskConstraintError(
                    f"{joint} is a prismatic joint (a position in m, not an angle): give it in "
                    "'nominal_posture'", source=source, field=f"task.nominal_posture_deg.{joint}")
    return replace(arm, task=task, controller=_controller(top.get("controller"), arm))


def _controller(value: Any, arm: Arm) -> ControllerSettings | None:
    """The typed ``controller:`` section (None when the file gives none or an empty one)."""
    if value is None or (isinstance(value, Mapping) and not value):
        return None
    return read_controller(value, joints=arm.joint_names, deflections=arm.deflection_names,
                           source=arm.source)


def _rotation(r: FieldReader, value: Any, path: str) -> tuple[Vector3, float]:
    rot = r.mapping(value, path, {"axis", "angle", "angle_deg"}, {"axis"})
    axis = r.unit_vector(rot["axis"], join(path, "axis"))
    angle = r.angle(rot, path, "angle", None)
    if angle is None:
        raise r.fail(join(path, "angle"), "missing required field (or give 'angle_deg')")
    return axis, angle


def _element(r: FieldReader, item: Any, path: str, default_field: str) -> Element:
    if not isinstance(item, Mapping):
        raise r.fail(path, f"must be a mapping with a 'type', got {_kind(item)}")
    kind = item.get("type")
    if not isinstance(kind, str) or kind not in _ELEMENT_KEYS:
        raise r.fail(join(path, "type"),
                     f"must be one of {', '.join(sorted(_ELEMENT_KEYS))}, got {_kind(kind)}")
    allowed, required = _ELEMENT_KEYS[kind]
    d = r.mapping(item, path, allowed, required)
    p = lambda key: join(path, key)  # noqa: E731 - a local path builder

    if kind == "joint":
        return _joint(r, d, path)
    if kind == "offset":
        axis, angle = (0.0, 0.0, 1.0), 0.0
        if "rotation" in d:
            axis, angle = _rotation(r, d["rotation"], p("rotation"))
        translation = r.vector(d.get("translation", [0.0, 0.0, 0.0]), p("translation"))
        return Offset(translation=translation, axis=axis, angle=angle)
    if kind == "point_mass":
        return PointMass(
            name=r.name(d["name"], p("name")),
            mass=r.number(d["mass"], p("mass"), positive=True),
            position=r.vector(d.get("position", [0.0, 0.0, 0.0]), p("position")),
        )
    if kind == "body":
        return RigidBody(
            name=r.name(d["name"], p("name")),
            mass=r.number(d["mass"], p("mass"), non_negative=True),
            com=r.vector(d.get("com", [0.0, 0.0, 0.0]), p("com")),
            inertia=(_body_inertia(r, d["inertia"], p("inertia")) if "inertia" in d
                     else ZERO_INERTIA),
        )
    return _elastic_link(r, d, path, default_field)


def _joint(r: FieldReader, d: dict, path: str) -> Joint:
    """A ``joint`` element: revolute (default) or prismatic, with optional limits."""
    p = lambda key: join(path, key)  # noqa: E731
    kind = r.choice(d.get("kind", "revolute"), p("kind"), JOINT_KINDS)
    prismatic = kind == "prismatic"
    if prismatic:
        for key in ("fixed_angle", "fixed_angle_deg"):
            if key in d:
                raise r.fail(p(key), "a prismatic joint is locked with 'fixed_position' [m], "
                                     "not an angle")
        fixed_angle = None
        fixed_position = (r.number(d["fixed_position"], p("fixed_position"))
                          if "fixed_position" in d else None)
    else:
        if "fixed_position" in d:
            raise r.fail(p("fixed_position"), "only a prismatic joint has a fixed position "
                                              "(give 'kind: prismatic', or 'fixed_angle' for a "
                                              "revolute joint)")
        fixed_angle = r.angle(d, path, "fixed_angle", None)
        fixed_position = None
    lower = upper = velocity = effort = None
    if "limits" in d:
        lim = r.mapping(d["limits"], p("limits"), _LIMIT_KEYS, set())
        lp = lambda key: join(p("limits"), key)  # noqa: E731
        lower = r.number(lim["lower"], lp("lower")) if "lower" in lim else None
        upper = r.number(lim["upper"], lp("upper")) if "upper" in lim else None
        if lower is not None and upper is not None and not lower < upper:
            raise r.fail(lp("upper"), f"must be above the lower limit {lower:g}, got {upper:g}")
        velocity = (r.number(lim["velocity"], lp("velocity"), positive=True)
                    if "velocity" in lim else None)
        effort = (r.number(lim["effort"], lp("effort"), positive=True)
                  if "effort" in lim else None)
    return Joint(
        name=r.name(d["name"], p("name")),
        axis=r.unit_vector(d["axis"], p("axis")),
        fixed_angle=fixed_angle,
        drive_inertia=r.number(d.get("drive_inertia", 0.0), p("drive_inertia"),
                               non_negative=True),
        kind=kind,
        fixed_position=fixed_position,
        lower=lower, upper=upper, velocity_limit=velocity, effort_limit=effort,
        damping=r.number(d.get("damping", 0.0), p("damping"), non_negative=True),
        friction=r.number(d.get("friction", 0.0), p("friction"), non_negative=True),
    )


def _body_inertia(r: FieldReader, value: Any, path: str) -> Matrix3:
    """A body's inertia about its centre of mass [kg m^2]: six numbers
    ``[ixx, iyy, izz, ixy, ixz, iyz]`` or a symmetric 3x3 matrix; positive semidefinite and
    physically realisable (each principal moment at most the sum of the other two)."""

    if isinstance(value, list) and len(value) == 6 \
            and not any(isinstance(v, list) for v in value):
        ixx, iyy, izz, ixy, ixz, iyz = (r.number(v, f"{path}[{i}]") for i, v in enumerate(value))
        rows: Matrix3 = ((ixx, ixy, ixz), (ixy, iyy, iyz), (ixz, iyz, izz))
    elif isinstance(value, list) and len(value) == 3 \
            and all(isinstance(v, list) for v in value):
        rows = _inertia(r, value, path)
    else:
        raise r.fail(path, "must be 6 numbers [ixx, iyy, izz, ixy, ixz, iyz] or a 3x3 matrix "
                           f"[kg m^2], got {_kind(value)}")
    _check_realisable(r, rows, path)
    return rows


def _check_realisable(r: FieldReader, rows: Matrix3, path: str) -> None:
    """Raise ``r``'s error at ``path`` unless the symmetric inertia ``rows`` (3x3) [kg m^2]
    is positive semidefinite and physically realisable: each principal moment at most the
    sum of the other two (the triangle inequality every body satisfies)."""
    import numpy as np

    eig = np.linalg.eigvalsh(np.array(rows))
    scale = max(1.0, float(np.abs(eig).max()))
    if eig.min() < -1e-12 * scale:
        raise r.fail(path, f"must be positive semidefinite (smallest principal moment "
                           f"{eig.min():.3g} kg m^2)")
    if 2.0 * eig.max() > eig.sum() + 1e-12 * scale:
        raise r.fail(path, "violates the triangle inequality: a principal moment "
                           f"({eig.max():.6g} kg m^2) exceeds the sum of the other two, which "
                           "no body has")


def _elastic_link(r: FieldReader, d: dict, path: str, default_field: str) -> ElasticLink:
    p = lambda key: join(path, key)  # noqa: E731
    name = r.name(d["name"], p("name"))
    length = r.number(d["length"], p("length"), positive=True)
    elastic_length = r.number(d["elastic_length"], p("elastic_length"), positive=True)
    if elastic_length > length:
        raise r.fail(p("elastic_length"),
                     f"elastic length {elastic_length} m is longer than the link "
                     f"({length} m)")
    bending_data = d.get("bending", ["y", "z"])
    if not isinstance(bending_data, list) or not all(b in ("y", "z") for b in bending_data) \
            or len(set(bending_data)) != len(bending_data):
        raise r.fail(p("bending"), "must be a list of distinct directions from 'y', 'z'")
    bending = tuple(bending_data)
    twist = r.boolean(d.get("twist", False), p("twist"))
    if not bending and not twist:
        raise r.fail(p("bending"), "an elastic link needs a bending direction or 'twist: true'")

    ei = d["EI"]
    if isinstance(ei, Mapping):
        ei_map = r.mapping(ei, p("EI"), {"y", "z"}, set(bending))
        values = {k: r.number(ei_map[k], f"{p('EI')}.{k}", positive=True) for k in sorted(ei_map)}
        EI = tuple((k, values[k]) for k in bending)
    else:
        value = r.number(ei, p("EI"), positive=True)
        EI = tuple((k, value) for k in bending)

    GJ = None
    if "GJ" in d:
        GJ = r.number(d["GJ"], p("GJ"), positive=True)
    if twist and GJ is None:
        raise r.fail(p("GJ"), "missing required field (a twist coordinate needs GJ)")

    tip_inertia = None
    if "tip_inertia" in d:
        tip_inertia = _inertia(r, d["tip_inertia"], p("tip_inertia"))
        _check_realisable(r, tip_inertia, p("tip_inertia"))

    n_defl = len(bending) + int(twist)
    if "deflections" in d:
        names = d["deflections"]
        if not isinstance(names, list) or len(names) != n_defl:
            raise r.fail(p("deflections"),
                         f"must be a list of {n_defl} names (one per bending direction "
                         f"{list(bending)}{', then the twist' if twist else ''})")
        deflections = tuple(r.name(n, f"{p('deflections')}[{i}]") for i, n in enumerate(names))
    else:
        deflections = tuple(f"d{b}_{name}" for b in bending) + ((f"tw_{name}",) if twist else ())

    mass_per_length, rod_inertia = _rod_mass(r, d, path)
    damping_ratio = rayleigh_beta = None
    if "damping_ratio" in d and "rayleigh_beta" in d:
        raise r.fail(p("rayleigh_beta"), "give either 'damping_ratio' or 'rayleigh_beta', not "
                                         "both")
    if "damping_ratio" in d:
        damping_ratio = r.number(d["damping_ratio"], p("damping_ratio"), non_negative=True)
        if damping_ratio > 1.0:
            raise r.fail(p("damping_ratio"), f"must be at most 1 (a fraction of critical "
                                             f"damping, 0.01 for 1 %), got {damping_ratio:g}")
    if "rayleigh_beta" in d:
        rayleigh_beta = r.number(d["rayleigh_beta"], p("rayleigh_beta"), non_negative=True)

    link = ElasticLink(
        name=name, length=length, elastic_length=elastic_length, EI=EI,
        tip_mass=r.number(d["tip_mass"], p("tip_mass"), non_negative=True),
        deflections=deflections, bending=bending, GJ=GJ, twist=twist,
        slope_coupling=r.boolean(d.get("slope_coupling", True), p("slope_coupling")),
        tip_inertia=tip_inertia, mass_per_length=mass_per_length, rod_inertia=rod_inertia,
        damping_ratio=damping_ratio, rayleigh_beta=rayleigh_beta,
        field=r.choice(d.get("field", default_field), p("field"), ELASTIC_FIELDS),
    )
    if "elements" in d and not link.has_beam_nodes:
        why = ("the cantilever field has no elements (give 'field: beam')"
               if link.field == "cantilever" else
               "a massless rod in the beam field is one exact element (condensed); elements "
               "divide a rod with mass ('density' with a section, or 'mass_per_length')")
        raise r.fail(p("elements"), f"has no effect here: {why}")
    if not link.has_beam_nodes:
        return link
    _check_beam_nodes(r, link, d, path)
    elements = r.integer(d.get("elements", DEFAULT_BEAM_ELEMENTS), p("elements"), 1,
                         MAX_BEAM_ELEMENTS)
    if len(name) + 6 > MAX_NAME_LENGTH:  # the longest suffix: _<dof><node>, e.g. _rz16
        raise r.fail(p("name"), f"a beam-field link with rod mass names its node coordinates "
                                f"<link>_<dof><node> (e.g. {name[:8]}..._rz{elements}): the "
                                f"link's name may have at most {MAX_NAME_LENGTH - 6} "
                                f"characters, got {len(name)}")
    names = beam_coordinate_names(name, deflections, elements, twist)
    return replace(link, elements=elements, deflections=names)


def _check_beam_nodes(r: FieldReader, link: ElasticLink, d: dict, path: str) -> None:
    """What a beam-field link with rod mass needs: both bending directions, GJ, slope
    coupling, and the section's polar inertia (its nodes' twists carry it)."""
    p = lambda key: join(path, key)  # noqa: E731
    what = "a beam-field link with rod mass"
    if link.bending != ("y", "z"):
        raise r.fail(p("bending"), f"{what} bends in both directions: give [y, z] (or leave "
                                   "'bending' out)")
    if link.GJ is None:
        raise r.fail(p("GJ"), f"missing required field ({what} twists: its torsional "
                              "rigidity [N m^2])")
    if not link.slope_coupling:
        raise r.fail(p("slope_coupling"), f"{what} turns the frame past its tip with the tip "
                                          "node's rotations: leave it true")
    if "mass_per_length" in d:
        raise r.fail(p("mass_per_length"), f"{what} needs the section's polar inertia for its "
                                           "nodes' twists: give 'density' with 'diameter', or "
                                           "with 'area' and 'second_moments'")


def _rod_mass(r: FieldReader, d: dict, path: str) -> tuple[float, Vector3]:
    """The elastic rod's mass per length [kg/m] and section mass moments per length about x
    (polar), y, z [kg m]: from ``mass_per_length`` alone (no rotary inertia), or ``density``
    with a ``diameter`` (solid round section) or an ``area`` and ``second_moments`` (keyed like
    ``EI`` by the deflection direction: ``y`` is the moment for bending along y, about z)."""
    p = lambda key: join(path, key)  # noqa: E731
    section_keys = [k for k in ("diameter", "area", "second_moments") if k in d]
    if "mass_per_length" in d:
        for key in [k for k in ("density", *section_keys) if k in d]:
            raise r.fail(p(key), "give either 'mass_per_length' or 'density' with a section, "
                                 "not both")
        return r.number(d["mass_per_length"], p("mass_per_length"), non_negative=True), \
            (0.0, 0.0, 0.0)
    if "density" not in d:
        for key in section_keys:
            raise r.fail(p(key), "a section gives the rod a mass only with 'density' [kg/m^3]")
        return 0.0, (0.0, 0.0, 0.0)
    density = r.number(d["density"], p("density"), non_negative=True)
    if "diameter" in d:
        for key in ("area", "second_moments"):
            if key in d:
                raise r.fail(p(key), "give either 'diameter' or 'area' with 'second_moments', "
                                     "not both")
        diameter = r.number(d["diameter"], p("diameter"), positive=True)
        if diameter > 1e3:
            raise r.fail(p("diameter"), f"must be at most 1000 m, got {diameter:g}")
        area = math.pi * diameter**2 / 4.0
        moment_y = moment_z = math.pi * diameter**4 / 64.0
    elif "area" in d and "second_moments" in d:
        area = r.number(d["area"], p("area"), positive=True)
        moments = r.mapping(d["second_moments"], p("second_moments"), {"y", "z"}, {"y", "z"})
        moment_y = r.number(moments["y"], join(p("second_moments"), "y"), positive=True)
        moment_z = r.number(moments["z"], join(p("second_moments"), "z"), positive=True)
    else:
        raise r.fail(p("density"), "needs a section: 'diameter' [m], or 'area' [m^2] with "
                                   "'second_moments' {y, z} [m^4]")
    # the section turns about z under a y deflection's slope, about y under a z deflection's
    values = (density * area, density * (moment_y + moment_z), density * moment_z,
              density * moment_y)
    if not all(math.isfinite(v) for v in values):
        raise r.fail(p("density"), "the rod's mass or rotary inertia per length is not a "
                                   "finite number (check the density and section)")
    return values[0], (values[1], values[2], values[3])


def _inertia(r: FieldReader, value: Any, path: str) -> Matrix3:
    """A rotary inertia [kg m^2]: 3 principal moments or a symmetric 3x3 matrix (checked by
    :func:`_check_realisable` where it is used)."""
    if isinstance(value, list) and len(value) == 3 and not any(isinstance(v, list) for v in value):
        diag = r.vector(value, path)
        rows = tuple(tuple(diag[i] if i == j else 0.0 for j in range(3)) for i in range(3))
    elif isinstance(value, list) and len(value) == 3:
        rows = tuple(r.vector(row, f"{path}[{i}]") for i, row in enumerate(value))
    else:
        raise r.fail(path, "must be 3 principal moments or a 3x3 matrix [kg m^2]")
    for i in range(3):
        for j in range(3):
            if abs(rows[i][j] - rows[j][i]) > 1e-12 * (1 + abs(rows[i][j])):
                raise r.fail(path, "must be symmetric")
    return rows  # type: ignore[return-value]


def check_names(arm: Arm) -> None:
    """Check an arm built in code (e.g. by :func:`elastic_link_in_field`) as a file is: every
    name unique, a moving joint. Raises :class:`ArmError`."""
    _check_chain(FieldReader(arm.source), arm)


def _check_chain(r: FieldReader, arm: Arm) -> None:
    if not arm.joints:
        raise r.fail("chain", "has no moving joint (every arm needs at least one joint "
                              "without 'fixed_angle' or 'fixed_position')")
    seen: dict[str, str] = {}

    def claim(name: str, path: str) -> None:
        if name in seen:
            raise r.fail(path, f"duplicate name {name!r} (already used at {seen[name]})")
        seen[name] = path

    claim(arm.name, "name")
    for i, element in enumerate(arm.chain):
        path = f"chain[{i}]"
        if isinstance(element, (Joint, PointMass, RigidBody)):
            claim(element.name, f"{path}.name")
        elif isinstance(element, ElasticLink):
            claim(element.name, f"{path}.name")
            named = len(element.named_deflections)
            for k, defl in enumerate(element.deflections[:named]):
                claim(defl, f"{path}.deflections[{k}]")
            for defl in element.deflections[named:]:
                if defl in seen:
                    raise r.fail(seen[defl], f"the name {defl!r} is taken: {path} (a beam-field "
                                             "link with rod mass) names its node coordinates "
                                             "<link>_<dof><node>; rename one of the two")
                seen[defl] = f"{path}.elements (a generated node coordinate name)"
