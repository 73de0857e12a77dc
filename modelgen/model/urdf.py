"""Import a serial URDF robot as a modelgen arm description, with elastic links from a side file.

The URDF gives the kinematic chain and the rigid-body data; a small YAML side file (the *flex
file*) says which links are elastic and how. :func:`import_urdf` returns a plain description
(a dict, loadable with :func:`modelgen.arm_from_dict`); :func:`write_arm_yaml` writes it.

What the import keeps and how (all SI: m, kg, rad, kg m^2)
-----------------------------------------------------------
* **The chain.** The URDF must be one unbranched chain from its root link: a link with two
  child joints (a tree) is rejected, as are ``prismatic``, ``floating``, ``planar`` and mimic
  joints. ``revolute`` and ``continuous`` joints become modelgen ``joint`` elements (a
  coordinate each; limits are not part of the model); ``fixed`` joints only contribute their
  origin. At least one revolute or continuous joint is needed.
* **Joint origins.** A URDF joint origin is ``T = Trans(xyz) Rot(rpy)`` with the fixed-axis
  roll-pitch-yaw rotation ``R = Rz(yaw) Ry(pitch) Rx(roll)``; it becomes an ``offset`` element:
  the translation, then the single axis-angle rotation equal to ``R``. The joint then turns
  about its ``axis`` (default ``[1, 0, 0]``) in that frame.
* **Rigid links.** Each link's mass becomes a ``point_mass`` (named after the link) at its
  centre of mass (the inertial origin's ``xyz``) in the link frame. modelgen's point masses have
  no rotary inertia, so **a rigid link's rotary inertia (its URDF inertia tensor) is dropped**;
  the import logs a warning naming those links (links fixed to the root, which do not move,
  are not named). Links without mass are skipped.
* **Elastic links** (those the flex file names). The link must lie along its frame's x axis up
  to its child joint: its length is the x coordinate of the child joint's origin, whose y and z
  must be zero within :data:`X_AXIS_TOL` (else the import is rejected). It becomes an
  ``elastic_link`` of that length; the link's URDF mass becomes the tip mass (``tip_mass``
  overrides it) and its URDF inertia tensor about the centre of mass, turned into the link
  frame, becomes the tip station's ``tip_inertia`` (``tip_inertia`` overrides it, ``[0, 0, 0]``
  drops it). The URDF centre-of-mass position of an elastic link is not used: the lumped
  model puts the link's mass at its tip. The child joint's origin then contributes only its
  rotation (the translation is the link itself).
* **Gravity** is ``[0, 0, -9.81]`` in the root link's frame (the ROS convention, z up) unless
  the flex file gives ``gravity``. The end-effector is the origin of the last frame of the
  chain (typically a tool frame on a fixed joint).

Names become identifiers in emitted code: characters other than ASCII letters, digits and
``_`` are replaced by ``_``, a name that is a keyword, reserved or already used gets a suffix,
and every such change is logged.

The flex file
-------------
::

    elastic_links:              # required (may be empty: {}): URDF link name -> parameters
      upper_arm:
        elastic_length: 0.32    # m, required (<= the link length from the URDF)
        EI: 250.0               # N m^2, required; or {y: ..., z: ...}
        GJ: 190.0               # N m^2, needed with twist: true
        twist: false
        slope_coupling: true
        bending: [y, z]
        tip_mass: 1.2           # kg, default: the link's URDF mass
        tip_inertia: [0, 0, 0]  # kg m^2, default: the link's URDF inertia (in the link frame)
        deflections: [dy_upper, dz_upper]
    gravity: [0, 0, -9.81]      # optional, m/s^2 in the root link's frame
    drive_inertia: {joint1: 0.05}   # optional, kg m^2 per joint (reflected rotor inertia)

The meaning of the per-link keys is that of ``docs/arm-format.md``. Unknown keys are errors.
"""

from __future__ import annotations

import logging
import math
import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from ..errors import ArmError
from ..output import write_file
from .arm import arm_from_dict
from .reader import (
    FieldReader,
    did_you_mean,
)
from .urdf_read import (
    _MOVING,
    UrdfError,
    _chain,
    _clean,
    _mass_and_inertia,
    _Names,
    _origin,
    _parse_urdf,
    _plain,
    _vec,
    axis_angle,
    rpy_matrix,
)
from .yamlfile import load_yaml

log = logging.getLogger(__name__)

#: The child joint of an elastic link must lie on the link's x axis within this distance [m].
X_AXIS_TOL = 1e-6

#: Keys of one elastic link in the flex file (required: ``elastic_length``, ``EI``).
FLEX_LINK_KEYS = frozenset({"elastic_length", "EI", "GJ", "twist", "slope_coupling", "bending",
                            "tip_mass", "tip_inertia", "deflections"})
#: Top-level keys of the flex file.
FLEX_TOP_KEYS = frozenset({"elastic_links", "gravity", "drive_inertia"})

def _load_flex(flex: str | Path | Mapping[str, Any] | None) -> tuple[dict[str, Any], str | None]:
    if flex is None:
        return {"elastic_links": {}}, None
    if isinstance(flex, Mapping):
        return dict(flex), None
    return load_yaml(flex, UrdfError), str(flex)


def _check_keys(data: Any, allowed: frozenset[str], required: set[str], *, source: str | None,
                field: str) -> dict[str, Any]:
    """The flex file's mapping at ``field``: only ``allowed`` keys ("did you mean" for a typo),
    every ``required`` one; raises :class:`UrdfError`."""
    return FieldReader(source, UrdfError).mapping(data, field, allowed, required)


def import_urdf(urdf_path: str | Path, flex_path_or_mapping: str | Path | Mapping[str, Any] | None,
                *, name: str | None = None) -> dict[str, Any]:
    """Build a modelgen arm description from a serial URDF and a flex file.

    Parameters
    ----------
    urdf_path : str or Path
        The URDF file.
    flex_path_or_mapping : str, Path, Mapping or None
        The flex file (YAML), or its content as a mapping; None (or ``{"elastic_links": {}}``)
        imports every link as rigid. See the module docstring for the format.
    name : str, optional
        The arm's name (default: the URDF robot's name, made an identifier).

    Returns
    -------
    dict
        A plain description (YAML-serialisable), already validated with
        :func:`modelgen.arm_from_dict`. Coordinates: the revolute/continuous joints in chain
        order, then the elastic links' deflections.

    Raises
    ------
    UrdfError
        An unreadable or invalid URDF, a branched tree, a prismatic/floating/planar/mimic
        joint, no moving joint, an elastic link not along its x axis, or a flex file with an
        unknown key, a link the URDF does not have, or an invalid value (named by its field
        path, e.g. ``elastic_links.forearm.elastic_length``).
    """
    urdf_path = Path(urdf_path)
    robot = _parse_urdf(urdf_path)
    root, joints = _chain(robot, str(urdf_path))
    flex = _Flex.read(flex_path_or_mapping, robot, joints)
    builder = _ChainBuilder(robot, joints, flex, str(urdf_path))
    arm_name = builder.names.claim(name or robot.name or urdf_path.stem, "robot", "arm")
    builder.build(root)
    if builder.dropped:
        log.warning("rotary inertia of rigid links dropped (modelgen point masses have none; "
                    "mark a link elastic to keep it as the tip inertia): %s",
                    "; ".join(builder.dropped))
    description: dict[str, Any] = {
        "name": arm_name,
        "description": f"imported from the URDF {urdf_path.name} (robot {robot.name!r})"
                       + (f" with the flex file {Path(flex.source).name}" if flex.source else ""),
        "gravity": flex.gravity,
        "chain": builder.chain,
        "end_effector": {"point": [0.0, 0.0, 0.0]},
    }
    description = _plain(description)
    _validate(description, builder.origin_of, flex.source, str(urdf_path))
    return description


@dataclass(frozen=True)
class _Flex:
    """A checked flex file: elastic-link parameters by URDF link name, drive inertias by joint
    name [kg m^2], gravity [m/s^2] and the file it came from (None: given as data)."""

    params: dict[str, dict[str, Any]]
    drive: Mapping[str, Any]
    gravity: Any
    source: str | None

    @classmethod
    def read(cls, flex_path_or_mapping: str | Path | Mapping[str, Any] | None, robot: Any,
             joints: list[Any]) -> _Flex:
        """Read and check the flex file against the URDF's links and moving joints."""
        data, source = _load_flex(flex_path_or_mapping)
        data = _check_keys(data, FLEX_TOP_KEYS, {"elastic_links"}, source=source, field="")
        elastic = data["elastic_links"] or {}
        if not isinstance(elastic, Mapping):
            raise UrdfError(f"must be a mapping from URDF link names to parameters, got "
                            f"{type(elastic).__name__}", source=source, field="elastic_links")
        links = {link.name for link in robot.links}
        for link_name in elastic:
            if link_name not in links:
                raise UrdfError(f"the URDF has no link {link_name!r}"
                                f"{did_you_mean(str(link_name), links)} (links: "
                                f"{', '.join(sorted(links))})", source=source,
                                field=f"elastic_links.{link_name}")
        params = {link_name: _check_keys(value, FLEX_LINK_KEYS, {"elastic_length", "EI"},
                                         source=source, field=f"elastic_links.{link_name}")
                  for link_name, value in elastic.items()}
        drive = data.get("drive_inertia") or {}
        if not isinstance(drive, Mapping):
            raise UrdfError("must be a mapping from joint names to inertias [kg m^2]",
                            source=source, field="drive_inertia")
        moving = [j.name for j in joints if j.type in _MOVING]
        for joint_name in drive:
            if joint_name not in moving:
                raise UrdfError(f"not a revolute or continuous joint of the URDF"
                                f"{did_you_mean(str(joint_name), moving)} (those are: "
                                f"{', '.join(moving)})", source=source,
                                field=f"drive_inertia.{joint_name}")
        return cls(params, drive, data.get("gravity", [0.0, 0.0, -9.81]), source)


class _ChainBuilder:
    """Turns the URDF's serial chain into arm chain elements: an offset per joint origin, a
    joint per moving joint, an elastic link or a point mass per link. ``origin_of`` maps a
    chain index to the flex field it came from (for error messages); ``dropped`` lists the
    rigid links whose rotary inertia a point mass cannot carry."""

    def __init__(self, robot: Any, joints: list[Any], flex: _Flex, urdf_source: str):
        self.links = {link.name: link for link in robot.links}
        self.joints = joints
        self.child_joint = {j.parent: j for j in joints}
        self.flex = flex
        self.urdf_source = urdf_source
        self.names = _Names()
        self.chain: list[dict[str, Any]] = []
        self.origin_of: dict[int, str] = {}
        self.dropped: list[str] = []

    def build(self, root: str) -> None:
        """Walk from ``root`` along the chain (links before the first moving joint are fixed
        to the base)."""
        moves = False
        elastic_before = self.add_link(root, moves)
        for joint in self.joints:
            self.add_offset(joint, skip_translation=elastic_before)
            if joint.type in _MOVING:
                self.add_joint(joint)
            moves = moves or joint.type in _MOVING
            elastic_before = self.add_link(joint.child, moves)

    def add_offset(self, joint: Any, *, skip_translation: bool) -> None:
        """The joint's origin as an offset (its translation is the elastic link before it,
        when there is one)."""
        xyz, rpy = _origin(joint)
        translation = np.zeros(3) if skip_translation else xyz
        axis, angle = axis_angle(rpy_matrix(rpy))
        offset: dict[str, Any] = {"type": "offset"}
        if np.any(translation != 0.0):
            offset["translation"] = [_clean(v) for v in translation]
        if angle != 0.0:
            offset["rotation"] = {"axis": [_clean(v) for v in axis], "angle": angle}
        if len(offset) > 1:
            self.chain.append(offset)

    def add_joint(self, joint: Any) -> None:
        joint_axis = _vec(joint.axis, (1.0, 0.0, 0.0))
        if np.linalg.norm(joint_axis) < 1e-12:
            raise UrdfError(f"joint {joint.name!r} has a zero axis", source=self.urdf_source)
        element = {"type": "joint", "name": self.names.claim(joint.name, "joint", "joint"),
                   "axis": [float(v) for v in joint_axis]}
        if joint.name in self.flex.drive:
            element["drive_inertia"] = self.flex.drive[joint.name]
            self.origin_of[len(self.chain)] = f"drive_inertia.{joint.name}"
        self.chain.append(element)

    def add_link(self, link_name: str, moves: bool) -> bool:
        """Append the link's elements; True when it is elastic (the next origin's translation
        is then the link itself)."""
        mass, com, inertia = _mass_and_inertia(self.links[link_name])
        if link_name in self.flex.params:
            self.origin_of[len(self.chain)] = f"elastic_links.{link_name}"
            self.chain.append(self.elastic_link(link_name, mass, inertia))
            return True
        if mass > 0:
            self.chain.append({"type": "point_mass",
                               "name": self.names.claim(link_name, "link", "link"),
                               "mass": mass, "position": [_clean(v) for v in com]})
            if moves and np.any(inertia != 0.0):
                self.dropped.append(f"{link_name} (principal moments "
                                    f"{np.round(np.linalg.eigvalsh(inertia), 6).tolist()} "
                                    "kg m^2)")
        elif mass < 0:
            raise UrdfError(f"link {link_name!r} has a negative mass {mass} kg",
                            source=self.urdf_source)
        return False

    def elastic_link(self, link_name: str, mass: float, inertia: np.ndarray) -> dict[str, Any]:
        """The elastic-link element of ``link_name``: its length the distance to its child
        joint along +x; the URDF mass and inertia as tip mass and inertia unless the flex file
        gives them."""
        p, source = self.flex.params[link_name], self.flex.source
        nxt = self.child_joint.get(link_name)
        if nxt is None:
            raise UrdfError("an elastic link needs a child joint: its length is the distance "
                            "to the child joint's origin", source=source,
                            field=f"elastic_links.{link_name}")
        xyz, _ = _origin(nxt)
        if xyz[0] <= 0 or math.hypot(xyz[1], xyz[2]) > X_AXIS_TOL:
            raise UrdfError(
                f"link {link_name!r} is not along its x axis: its child joint {nxt.name!r} is "
                f"at {xyz.tolist()} m in the link frame; an elastic link must run along +x to "
                f"its child joint (within {X_AXIS_TOL} m)", source=self.urdf_source)
        element: dict[str, Any] = {"type": "elastic_link",
                                   "name": self.names.claim(link_name, "link", "link"),
                                   "length": float(xyz[0])}
        for key in ("elastic_length", "EI", "GJ", "twist", "slope_coupling", "bending"):
            if key in p:
                element[key] = p[key]
        if "tip_mass" in p:
            element["tip_mass"] = p["tip_mass"]
        elif mass > 0:
            element["tip_mass"] = mass
        else:
            raise UrdfError("missing required field (the URDF link has no mass)",
                            source=source, field=f"elastic_links.{link_name}.tip_mass")
        if "tip_inertia" in p:
            element["tip_inertia"] = p["tip_inertia"]
        elif np.any(inertia != 0.0):
            element["tip_inertia"] = [[_clean(v) for v in row] for row in inertia]
        if "deflections" in p:
            element["deflections"] = p["deflections"]
        return element


def _validate(description: dict[str, Any], origin_of: dict[int, str], flex_source: str | None,
              urdf_source: str) -> None:
    """Run the description through :func:`arm_from_dict`, naming the flex field on error."""
    try:
        arm_from_dict(description)
    except ArmError as exc:
        field = exc.field or ""
        match = re.match(r"chain\[(\d+)\](?:\.(.*))?\Z", field)
        index = int(match.group(1)) if match else -1
        rest = match.group(2) if match else None
        if index in origin_of:
            is_joint = description["chain"][index]["type"] == "joint"
            if not is_joint or rest == "drive_inertia":
                where = origin_of[index] if is_joint or not rest else f"{origin_of[index]}.{rest}"
                raise UrdfError(exc.problem, source=flex_source, field=where) from None
        if field == "gravity" or field.startswith("gravity["):
            raise UrdfError(exc.problem, source=flex_source, field=field) from None
        raise UrdfError(f"the imported description is invalid at {field or 'the top'}: "
                        f"{exc.problem}", source=urdf_source) from None


# ---- writing ------------------------------------------------------------------------------------


def _flow(value: Any) -> str:
    return yaml.safe_dump(value, default_flow_style=True, sort_keys=False,
                          width=10_000).strip()


def write_arm_yaml(description: Mapping[str, Any], out_path: str | Path, *,
                   force: bool = False) -> Path:
    """Write a description as an arm YAML file (one chain element per line).

    Parameters
    ----------
    description : Mapping
        A plain description, e.g. from :func:`import_urdf`; validated before writing.
    out_path : str or Path
        The file to write (its folder is created).
    force : bool
        Overwrite a file modelgen did not write (never through a symbolic link).

    Returns
    -------
    Path
        ``out_path``.

    Raises
    ------
    UrdfError
        The file exists and modelgen did not write it (see :mod:`modelgen.output`) and
        ``force`` is false, or the description is invalid.
    """
    out = Path(out_path)
    description = _plain(description)
    try:
        arm_from_dict(description)
    except ArmError as exc:
        raise UrdfError(f"not a valid arm description: {exc}", source=str(out)) from None
    lines = ["# Arm description written by modelgen.urdf (see docs/arm-format.md)."]
    for key, value in description.items():
        if key == "chain":
            lines.append("chain:")
            lines.extend(f"  - {_flow(element)}" for element in value)
        elif isinstance(value, (Mapping, list)):
            lines.append(f"{key}: {_flow(value)}")
        else:
            lines.append(_flow({key: value}).removeprefix("{").removesuffix("}"))
    text = "\n".join(lines) + "\n"
    write_file(out, text, force=force, suffix=None, what="arm description", error=UrdfError)
    log.info("wrote %s", out)
    return out


def cmd_import_urdf(urdf: str, flex: str, output: str, force: bool) -> int:
    """The ``modelgen import-urdf`` command: import ``urdf`` with ``flex``, write ``output``.

    Prints what it wrote; returns 0. Raises :class:`UrdfError` (the CLI's ``main`` prints it
    and exits with 2) on any problem, including an existing ``output`` without ``force``.
    """
    description = import_urdf(urdf, flex)
    out = write_arm_yaml(description, output, force=force)
    arm = arm_from_dict(description)
    masses = [e for e in description["chain"] if e["type"] in ("point_mass", "elastic_link")]
    print(f"wrote {out}: arm {arm.name!r} from {Path(urdf).name}")
    print(f"  joints      {len(arm.joint_names)}: {', '.join(arm.joint_names)}")
    print(f"  deflections {len(arm.deflection_names)}: {', '.join(arm.deflection_names) or '-'}")
    print(f"  masses      {len(masses)}: "
          + ", ".join(f"{e['name']} ({e.get('mass', e.get('tip_mass'))} kg)" for e in masses))
    return 0
