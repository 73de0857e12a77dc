"""Arm descriptions: typed, validated objects read from YAML.

An arm is a serial chain of elements, walked from the base frame outwards:

* ``joint``: a revolute joint about ``axis`` (in the current frame); a coordinate unless it
  has a ``fixed_angle`` (then it is locked at that angle);
* ``offset``: a rigid transform (``translation`` [m], optional ``rotation``);
* ``elastic_link``: a rigid proximal part and a massless elastic distal part of length
  ``elastic_length`` ending at a lumped tip mass (a *station*), with bending deflections along
  the link frame's y and/or z axes and an optional twist about its x axis;
* ``point_mass``: a point mass [kg] at a point of the current frame.

The end-effector is a point of the frame reached at the end of the chain. All units are SI
(m, kg, rad, N m^2, kg m^2). The format is documented in ``docs/arm-format.md``.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

from ..errors import ArmError
from .reader import (  # noqa: F401 - re-exported: the names' rules
    C_KEYWORDS,
    MAX_INTEGER,
    MAX_NAME_LENGTH,
    PYTHON_SOFT_KEYWORDS,
    RESERVED_NAMES,
    FieldReader,
    Vector3,
    join,
)
from .reader import kind as _kind
from .settings import ControllerSettings, TaskSettings, read_controller, read_task
from .yamlfile import MAX_YAML_DEPTH, load_yaml  # noqa: F401 - re-exported

Matrix3 = tuple[Vector3, Vector3, Vector3]


@dataclass(frozen=True)
class Joint:
    """A revolute joint: rotation about the unit ``axis`` of the current frame.

    ``fixed_angle`` [rad] locks the joint (no coordinate); ``drive_inertia`` [kg m^2] is the
    reflected rotor inertia, kinetic energy ``0.5 * drive_inertia * qd**2``.
    """

    name: str
    axis: Vector3
    fixed_angle: float | None = None
    drive_inertia: float = 0.0

    @property
    def is_coordinate(self) -> bool:
        return self.fixed_angle is None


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

    def flexural_rigidity(self, direction: str) -> float:
        return dict(self.EI)[direction]


@dataclass(frozen=True)
class PointMass:
    """A point mass [kg] at ``position`` [m] in the current frame."""

    name: str
    mass: float
    position: Vector3 = (0.0, 0.0, 0.0)


Element = Joint | Offset | ElasticLink | PointMass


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
        """All generalised coordinates: joint angles in chain order, then deflections."""
        return self.joint_names + self.deflection_names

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

    def fingerprint(self) -> str:
        """SHA-256 of the mechanical description: everything the equations of motion depend
        on (independent of file layout, comments, the description text and the task and
        controller sections)."""
        data = self.to_dict()
        for key in ("description", "task", "controller"):
            data.pop(key)
        text = json.dumps(data, sort_keys=True, default=list)
        return hashlib.sha256(text.encode()).hexdigest()


_TYPE_OF = {Joint: "joint", Offset: "offset", ElasticLink: "elastic_link", PointMass: "point_mass"}


# --------------------------------------------------------------------------------------------
# Loading and validation
# --------------------------------------------------------------------------------------------


def load_arm(path: str | Path) -> Arm:
    """Read and validate an arm description (YAML). Raises :class:`ArmError`."""
    return arm_from_dict(load_yaml(path, ArmError), source=str(path))


_TOP_KEYS = {"name", "description", "gravity", "base", "chain", "end_effector", "task",
             "controller"}
_ELEMENT_KEYS = {
    "joint": ({"type", "name", "axis", "fixed_angle", "fixed_angle_deg", "drive_inertia"},
              {"type", "name", "axis"}),
    "offset": ({"type", "translation", "rotation"}, {"type"}),
    "elastic_link": (
        {"type", "name", "length", "elastic_length", "EI", "GJ", "tip_mass", "tip_inertia",
         "bending", "twist", "slope_coupling", "deflections"},
        {"type", "name", "length", "elastic_length", "EI", "tip_mass"},
    ),
    "point_mass": ({"type", "name", "mass", "position"}, {"type", "name", "mass"}),
}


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
    chain = tuple(_element(r, item, f"chain[{i}]") for i, item in enumerate(chain_data))

    ee = r.mapping(top["end_effector"], "end_effector", {"point"}, set())
    end_effector = r.vector(ee.get("point", [0.0, 0.0, 0.0]), "end_effector.point")

    description = top.get("description", "")
    if not isinstance(description, str):
        raise r.fail("description", f"must be text, got {_kind(description)}")
    arm = Arm(name=name, gravity=gravity, base_translation=base_translation,
              base_axis=base_axis, base_angle=base_angle, chain=chain,
              end_effector=end_effector, description=description, source=source)
    _check_chain(r, arm)
    return replace(arm, task=read_task(top.get("task"), source=source,
                                       joint_names=arm.joint_names),
                   controller=_controller(top.get("controller"), arm))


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


def _element(r: FieldReader, item: Any, path: str) -> Element:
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
        return Joint(
            name=r.name(d["name"], p("name")),
            axis=r.unit_vector(d["axis"], p("axis")),
            fixed_angle=r.angle(d, path, "fixed_angle", None),
            drive_inertia=r.number(d.get("drive_inertia", 0.0), p("drive_inertia"),
                                   non_negative=True),
        )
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
    return _elastic_link(r, d, path)


def _elastic_link(r: FieldReader, d: dict, path: str) -> ElasticLink:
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

    return ElasticLink(
        name=name, length=length, elastic_length=elastic_length, EI=EI,
        tip_mass=r.number(d["tip_mass"], p("tip_mass"), positive=True),
        deflections=deflections, bending=bending, GJ=GJ, twist=twist,
        slope_coupling=r.boolean(d.get("slope_coupling", True), p("slope_coupling")),
        tip_inertia=tip_inertia,
    )


def _inertia(r: FieldReader, value: Any, path: str) -> Matrix3:
    """A rotary inertia: 3 principal moments or a 3x3 symmetric positive semidefinite matrix."""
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
    import numpy as np

    if np.linalg.eigvalsh(np.array(rows)).min() < -1e-12:
        raise r.fail(path, "must be positive semidefinite")
    return rows  # type: ignore[return-value]


def _check_chain(r: FieldReader, arm: Arm) -> None:
    if not arm.joints:
        raise r.fail("chain", "has no moving joint (every arm needs at least one joint "
                              "without 'fixed_angle')")
    seen: dict[str, str] = {}

    def claim(name: str, path: str) -> None:
        if name in seen:
            raise r.fail(path, f"duplicate name {name!r} (already used at {seen[name]})")
        seen[name] = path

    claim(arm.name, "name")
    for i, element in enumerate(arm.chain):
        path = f"chain[{i}]"
        if isinstance(element, (Joint, PointMass)):
            claim(element.name, f"{path}.name")
        elif isinstance(element, ElasticLink):
            claim(element.name, f"{path}.name")
            for k, defl in enumerate(element.deflections):
                claim(defl, f"{path}.deflections[{k}]")
