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

This module holds the :class:`Arm` and its reading (:func:`load_arm`, :func:`arm_from_dict`);
the elements' dataclasses are :mod:`modelgen.model.elements`, their reading
:mod:`modelgen.model.element_read` and the inertia and name checks :mod:`modelgen.model.checks`.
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
from .checks import check_chain
from .element_read import read_element, read_rotation
from .elements import (
    ELASTIC_FIELDS,
    ElasticLink,
    Element,
    Joint,
    Offset,
    PointMass,
    RigidBody,
)
from .reader import FieldReader, Vector3, join
from .reader import kind as _kind
from .sensors import Sensors, read_sensors
from .settings import (
    ControllerSettings,
    TaskConstraintError,
    TaskSettings,
    read_controller,
    read_task,
)
from .yamlfile import load_yaml


@dataclass(frozen=True)
class Arm:
    """A validated arm description. Build one with :func:`load_arm` or :func:`arm_from_dict`.

    ``task`` and ``controller`` are the typed, validated ``task:`` and ``controller:``
    sections (:mod:`modelgen.model.settings`; ``controller`` None when the file gives none);
    ``sensors`` the ``sensors:`` section (:mod:`modelgen.model.sensors`, empty when none).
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
    sensors: Sensors = field(default_factory=Sensors)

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

    @property
    def reach(self) -> float:
        """The arm's reach [m]: the lengths of its offsets and elastic links, the end-effector
        point's distance from the last frame, and each prismatic joint's travel
        ``max(|lower|, |upper|)`` (or ``|fixed_position|``; 0 without limits); at least 1 mm."""
        total = math.hypot(*self.end_effector)
        for element in self.chain:
            if isinstance(element, Joint) and element.is_prismatic:
                total += max((abs(v) for v in (element.lower, element.upper,
                                                element.fixed_position) if v is not None),
                             default=0.0)
            elif isinstance(element, Offset):
                total += math.hypot(*element.translation)
            elif isinstance(element, ElasticLink):
                total += float(element.length)
        return max(total, 1e-3)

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
        data["sensors"] = self.sensors.to_dict()
        return data

    def mechanics(self) -> dict[str, Any]:
        """The mechanical description as plain data: :meth:`to_dict` without the description
        text and the task, controller and sensors sections (what :meth:`fingerprint` hashes)."""
        data = self.to_dict()
        for key in ("description", "task", "controller", "sensors"):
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
             "controller", "field", "sensors"}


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
            base_axis, base_angle = read_rotation(r, base["rotation"], "base.rotation")

    chain_data = top["chain"]
    if not isinstance(chain_data, list) or not chain_data:
        raise r.fail("chain", f"must be a non-empty list of elements, got {_kind(chain_data)}")
    default_field = r.choice(top.get("field", "cantilever"), "field", ELASTIC_FIELDS)
    chain = tuple(read_element(r, item, f"chain[{i}]", default_field)
                  for i, item in enumerate(chain_data))

    ee = r.mapping(top["end_effector"], "end_effector", {"point"}, set())
    end_effector = r.vector(ee.get("point", [0.0, 0.0, 0.0]), "end_effector.point")

    description = top.get("description", "")
    if not isinstance(description, str):
        raise r.fail("description", f"must be text, got {_kind(description)}")
    arm = Arm(name=name, gravity=gravity, base_translation=base_translation,
              base_axis=base_axis, base_angle=base_angle, chain=chain,
              end_effector=end_effector, description=description, source=source)
    check_chain(r, arm.name, arm.chain)
    task = read_task(top.get("task"), source=source, joint_names=arm.joint_names,
                     prismatic=arm.prismatic_joint_names)
    posture_deg = task.given.get("nominal_posture_deg")
    if isinstance(posture_deg, Mapping):
        for joint in arm.prismatic_joint_names:
            if joint in posture_deg:
                raise TaskConstraintError(
                    f"{joint} is a prismatic joint (a position in m, not an angle): give it in "
                    "'nominal_posture'", source=source, field=f"task.nominal_posture_deg.{joint}")
    controller = _controller(top.get("controller"), arm)
    sensors = read_sensors(r, top.get("sensors"), arm.chain,
                           controller.period if controller else None)
    return replace(arm, task=task, controller=controller, sensors=sensors)


def _controller(value: Any, arm: Arm) -> ControllerSettings | None:
    """The typed ``controller:`` section (None when the file gives none or an empty one)."""
    if value is None or (isinstance(value, Mapping) and not value):
        return None
    return read_controller(value, joints=arm.joint_names, deflections=arm.deflection_names,
                           source=arm.source)


def check_names(arm: Arm) -> None:
    """Check an arm built in code (e.g. by
    :func:`~modelgen.model.elements.elastic_link_in_field`) as a file is: every
    name unique, a moving joint. Raises :class:`ArmError`."""
    check_chain(FieldReader(arm.source), arm.name, arm.chain)

