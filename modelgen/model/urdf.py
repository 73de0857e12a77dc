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

import keyword
import logging
import math
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from ..errors import ArmError, FieldError, read_user_file
from ..output import write_file
from .arm import arm_from_dict
from .reader import (
    C_KEYWORDS,
    MAX_NAME_LENGTH,
    PYTHON_SOFT_KEYWORDS,
    RESERVED_NAMES,
    FieldReader,
    did_you_mean,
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

_MOVING = ("revolute", "continuous")
_REJECTED = ("prismatic", "floating", "planar")
_IDENTIFIER = re.compile(r"[A-Za-z][A-Za-z0-9_]*\Z")


class UrdfError(FieldError):
    """A URDF or flex file cannot be imported.

    The message names the file, the field or element (e.g. ``elastic_links.forearm.EI``,
    ``joint 'slider'``) and the problem.
    """


# ---- small helpers ------------------------------------------------------------------------------


def rpy_matrix(rpy: Any) -> np.ndarray:
    """The URDF rotation ``R = Rz(yaw) Ry(pitch) Rx(roll)``, shape (3, 3), from
    ``rpy = (roll, pitch, yaw)`` [rad]."""
    r, p, y = (float(v) for v in rpy)
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), \
        math.cos(y), math.sin(y)
    Rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    Ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    Rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    return Rz @ Ry @ Rx


def axis_angle(R: np.ndarray) -> tuple[list[float], float]:
    """A unit axis and an angle in [0, pi] [rad] with ``R = Rot(axis, angle)``; the axis is
    ``[0, 0, 1]`` for the identity."""
    from scipy.spatial.transform import Rotation

    rotvec = Rotation.from_matrix(np.asarray(R, dtype=float)).as_rotvec()
    angle = float(np.linalg.norm(rotvec))
    if angle < 1e-15:
        return [0.0, 0.0, 1.0], 0.0
    return [float(v) for v in rotvec / angle], angle


def _vec(values: Any, default: tuple[float, float, float]) -> np.ndarray:
    return np.array(default if values is None else [float(v) for v in values], dtype=float)


def _clean(x: float) -> float:
    """Exact zeros for values at rounding level (keeps the written file readable)."""
    return 0.0 if abs(x) < 1e-15 else float(x)


def _plain(value: Any) -> Any:
    """Plain YAML data: tuples to lists, NumPy scalars and arrays to floats and lists."""
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [_plain(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    return value


def _origin(joint_or_inertial: Any) -> tuple[np.ndarray, np.ndarray]:
    origin = getattr(joint_or_inertial, "origin", None)
    if origin is None:
        return np.zeros(3), np.zeros(3)
    return _vec(origin.xyz, (0.0, 0.0, 0.0)), _vec(origin.rpy, (0.0, 0.0, 0.0))


class _Names:
    """Turns URDF names into unique modelgen identifiers, logging each change."""

    def __init__(self) -> None:
        self.used: set[str] = set()

    def claim(self, raw: str, what: str, suffix: str) -> str:
        name = re.sub(r"[^A-Za-z0-9_]", "_", str(raw)[:4 * MAX_NAME_LENGTH])
        if not name or not name[0].isalpha():
            name = f"{suffix}_{name}".rstrip("_")
        name = name[:MAX_NAME_LENGTH]  # C99's limit; modelgen refuses longer names
        base = name

        def tagged(tail: str) -> str:
            return f"{base[:MAX_NAME_LENGTH - len(tail)]}{tail}"

        if _reserved(name) or name in self.used:
            name = tagged(f"_{suffix}")
        k = 2
        while _reserved(name) or name in self.used:
            name = tagged(f"_{suffix}{k}")
            k += 1
        if name != raw:
            log.warning("URDF %s %r is named %r in the arm description", what, raw, name)
        assert _IDENTIFIER.match(name)
        self.used.add(name)
        return name


def _reserved(name: str) -> bool:
    return (keyword.iskeyword(name) or name in PYTHON_SOFT_KEYWORDS or name in C_KEYWORDS
            or name in RESERVED_NAMES)


# ---- reading ------------------------------------------------------------------------------------


def _parse_urdf(path: Path) -> Any:
    """Parse with urdf_parser_py, routing its messages to the log and its errors to
    :class:`UrdfError`."""
    try:
        import urdf_parser_py.xml_reflection as xmlr
        import urdf_parser_py.xml_reflection.core as xmlr_core
        from urdf_parser_py.urdf import URDF
    except ImportError:  # pragma: no cover - a declared dependency
        raise UrdfError("the URDF import needs the package 'urdf-parser-py' "
                        "(pip install urdf-parser-py)") from None
    source = str(path)
    text = read_user_file(path, UrdfError)
    _check_xml(text.encode("utf-8"), source)

    def on_error(message: str) -> None:
        log.warning("%s: %s", path.name, message)

    saved = (xmlr_core.on_error, xmlr.on_error)
    xmlr_core.on_error = xmlr.on_error = on_error
    try:
        return URDF.from_xml_string(text.encode("utf-8"))
    except Exception as exc:  # noqa: BLE001 - the parser raises anything from asserts to XML
        message = " ".join(str(exc).split()) or type(exc).__name__
        raise UrdfError(f"not a valid URDF: {message}", source=source) from None
    finally:
        xmlr_core.on_error, xmlr.on_error = saved


#: The deepest element nesting accepted in a URDF (robots nest a few levels).
MAX_XML_DEPTH = 64


class _UnsafeXmlError(Exception):
    pass


def _check_xml(data: bytes, source: str) -> None:
    """Refuse what could make the XML parser hang or blow memory before it builds anything: a
    DOCTYPE or ENTITY declaration (entity expansion, the "billion laughs") and nesting deeper
    than :data:`MAX_XML_DEPTH`. urdf_parser_py parses with ``xml.etree.ElementTree`` (expat),
    which would expand internal entities; this pass uses expat too, stopping at the first
    declaration."""
    import xml.parsers.expat as expat

    parser = expat.ParserCreate()
    depth = 0

    def refuse(what: str) -> None:
        raise _UnsafeXmlError(f"{what} (line {parser.CurrentLineNumber}) is not accepted in a URDF "
                         "(entity expansion could exhaust memory)")

    def start(*_: Any) -> None:
        nonlocal depth
        depth += 1
        if depth > MAX_XML_DEPTH:
            raise _UnsafeXmlError(f"elements nested more than {MAX_XML_DEPTH} levels deep (line "
                             f"{parser.CurrentLineNumber})")

    def end(*_: Any) -> None:
        nonlocal depth
        depth -= 1

    parser.StartDoctypeDeclHandler = lambda *_: refuse("a DOCTYPE declaration")
    parser.EntityDeclHandler = lambda *_: refuse("an ENTITY declaration")
    parser.StartElementHandler = start
    parser.EndElementHandler = end
    try:
        parser.Parse(data, True)
    except _UnsafeXmlError as exc:
        raise UrdfError(str(exc), source=source) from None
    except expat.ExpatError as exc:
        raise UrdfError(f"not a valid URDF: {exc}", source=source) from None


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


def _chain(robot: Any, source: str) -> tuple[str, list[Any]]:
    """The root link and the joints from the root outwards; rejects trees and bad types."""
    links = {link.name for link in robot.links}
    parent_of: dict[str, Any] = {}
    children: dict[str, list[Any]] = {name: [] for name in links}
    for joint in robot.joints:
        for role, link in (("parent", joint.parent), ("child", joint.child)):
            if link not in links:
                raise UrdfError(f"joint {joint.name!r}: its {role} link {link!r} is not "
                                "defined", source=source)
        if joint.child in parent_of:
            raise UrdfError(f"link {joint.child!r} is the child of two joints "
                            f"({parent_of[joint.child].name!r}, {joint.name!r})",
                            source=source)
        parent_of[joint.child] = joint
        children[joint.parent].append(joint)
    roots = sorted(links - set(parent_of))
    if len(roots) != 1:
        raise UrdfError(f"expected one root link (a link that is no joint's child), found "
                        f"{len(roots)}: {roots}", source=source)
    root = roots[0]
    chain: list[Any] = []
    link, seen = root, {root}
    while children[link]:
        if len(children[link]) > 1:
            names = ", ".join(repr(j.name) for j in children[link])
            raise UrdfError(f"link {link!r} has {len(children[link])} child joints ({names}): "
                            "the import takes a serial chain, not a branched tree",
                            source=source)
        joint = children[link][0]
        chain.append(joint)
        link = joint.child
        seen.add(link)
    if seen != links:
        raise UrdfError(f"links not connected to the root {root!r}: {sorted(links - seen)}",
                        source=source)
    for joint in chain:
        if joint.type in _REJECTED:
            raise UrdfError(f"joint {joint.name!r} is {joint.type}: only revolute, continuous "
                            "and fixed joints can be imported", source=source)
        if joint.type not in (*_MOVING, "fixed"):
            raise UrdfError(f"joint {joint.name!r} has type {joint.type!r}: only revolute, "
                            "continuous and fixed joints can be imported", source=source)
        if getattr(joint, "mimic", None) is not None:
            raise UrdfError(f"joint {joint.name!r} is a mimic joint: not supported",
                            source=source)
    if not any(j.type in _MOVING for j in chain):
        raise UrdfError("the chain has no revolute or continuous joint (an arm needs one "
                        "moving joint)", source=source)
    return root, chain


def _mass_and_inertia(link: Any) -> tuple[float, np.ndarray, np.ndarray]:
    """Mass [kg], centre of mass in the link frame [m] and the inertia about it in the link
    frame [kg m^2] (3x3)."""
    inertial = getattr(link, "inertial", None)
    if inertial is None:
        return 0.0, np.zeros(3), np.zeros((3, 3))
    xyz, rpy = _origin(inertial)
    mass = float(inertial.mass or 0.0)
    inertia = np.zeros((3, 3))
    if inertial.inertia is not None:
        inertia = np.array(inertial.inertia.to_matrix(), dtype=float)
    R = rpy_matrix(rpy)
    inertia = R @ inertia @ R.T
    return mass, xyz, 0.5 * (inertia + inertia.T)


# ---- the import ---------------------------------------------------------------------------------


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
    urdf_source = str(urdf_path)
    robot = _parse_urdf(urdf_path)
    flex, flex_source = _load_flex(flex_path_or_mapping)
    flex = _check_keys(flex, FLEX_TOP_KEYS, {"elastic_links"}, source=flex_source, field="")
    elastic = flex["elastic_links"] or {}
    if not isinstance(elastic, Mapping):
        raise UrdfError(f"must be a mapping from URDF link names to parameters, got "
                        f"{type(elastic).__name__}", source=flex_source, field="elastic_links")
    root, joints = _chain(robot, urdf_source)
    link_by_name = {link.name: link for link in robot.links}
    for link_name in elastic:
        if link_name not in link_by_name:
            raise UrdfError(f"the URDF has no link {link_name!r}"
                            f"{did_you_mean(str(link_name), link_by_name)} (links: "
                            f"{', '.join(sorted(link_by_name))})", source=flex_source,
                            field=f"elastic_links.{link_name}")
    params = {link_name: _check_keys(value, FLEX_LINK_KEYS, {"elastic_length", "EI"},
                                     source=flex_source, field=f"elastic_links.{link_name}")
              for link_name, value in elastic.items()}
    drive = flex.get("drive_inertia") or {}
    if not isinstance(drive, Mapping):
        raise UrdfError("must be a mapping from joint names to inertias [kg m^2]",
                        source=flex_source, field="drive_inertia")
    moving = [j.name for j in joints if j.type in _MOVING]
    for joint_name in drive:
        if joint_name not in moving:
            raise UrdfError(f"not a revolute or continuous joint of the URDF"
                            f"{did_you_mean(str(joint_name), moving)} (those are: "
                            f"{', '.join(moving)})", source=flex_source,
                            field=f"drive_inertia.{joint_name}")

    names = _Names()
    arm_name = names.claim(name or robot.name or urdf_path.stem, "robot", "arm")
    chain: list[dict[str, Any]] = []
    origin_of: dict[int, str] = {}   # chain index -> flex field path (elastic links, drives)
    dropped: list[str] = []
    child_joint = {j.parent: j for j in joints}

    def add_link(link_name: str, moves: bool) -> bool:
        """Append the link's elements; True when it is elastic (the next origin's translation
        is then the link itself)."""
        link = link_by_name[link_name]
        mass, com, inertia = _mass_and_inertia(link)
        if link_name in params:
            p = params[link_name]
            nxt = child_joint.get(link_name)
            if nxt is None:
                raise UrdfError("an elastic link needs a child joint: its length is the "
                                "distance to the child joint's origin", source=flex_source,
                                field=f"elastic_links.{link_name}")
            xyz, _ = _origin(nxt)
            if xyz[0] <= 0 or math.hypot(xyz[1], xyz[2]) > X_AXIS_TOL:
                raise UrdfError(
                    f"link {link_name!r} is not along its x axis: its child joint "
                    f"{nxt.name!r} is at {xyz.tolist()} m in the link frame; an elastic link "
                    f"must run along +x to its child joint (within {X_AXIS_TOL} m)",
                    source=urdf_source)
            element: dict[str, Any] = {"type": "elastic_link",
                                       "name": names.claim(link_name, "link", "link"),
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
                                source=flex_source, field=f"elastic_links.{link_name}.tip_mass")
            if "tip_inertia" in p:
                element["tip_inertia"] = p["tip_inertia"]
            elif np.any(inertia != 0.0):
                element["tip_inertia"] = [[_clean(v) for v in row] for row in inertia]
            if "deflections" in p:
                element["deflections"] = p["deflections"]
            origin_of[len(chain)] = f"elastic_links.{link_name}"
            chain.append(element)
            return True
        if mass > 0:
            chain.append({"type": "point_mass", "name": names.claim(link_name, "link", "link"),
                          "mass": mass, "position": [_clean(v) for v in com]})
            if moves and np.any(inertia != 0.0):
                dropped.append(f"{link_name} (principal moments "
                               f"{np.round(np.linalg.eigvalsh(inertia), 6).tolist()} kg m^2)")
        elif mass < 0:
            raise UrdfError(f"link {link_name!r} has a negative mass {mass} kg",
                            source=urdf_source)
        return False

    moves = False   # links before the first moving joint are fixed to the base
    elastic_before = add_link(root, moves)
    for joint in joints:
        xyz, rpy = _origin(joint)
        translation = np.zeros(3) if elastic_before else xyz
        axis, angle = axis_angle(rpy_matrix(rpy))
        offset: dict[str, Any] = {"type": "offset"}
        if np.any(translation != 0.0):
            offset["translation"] = [_clean(v) for v in translation]
        if angle != 0.0:
            offset["rotation"] = {"axis": [_clean(v) for v in axis], "angle": angle}
        if len(offset) > 1:
            chain.append(offset)
        if joint.type in _MOVING:
            joint_axis = _vec(joint.axis, (1.0, 0.0, 0.0))
            if np.linalg.norm(joint_axis) < 1e-12:
                raise UrdfError(f"joint {joint.name!r} has a zero axis", source=urdf_source)
            element = {"type": "joint", "name": names.claim(joint.name, "joint", "joint"),
                       "axis": [float(v) for v in joint_axis]}
            if joint.name in drive:
                element["drive_inertia"] = drive[joint.name]
                origin_of[len(chain)] = f"drive_inertia.{joint.name}"
            chain.append(element)
        moves = moves or joint.type in _MOVING
        elastic_before = add_link(joint.child, moves)

    if dropped:
        log.warning("rotary inertia of rigid links dropped (modelgen point masses have none; "
                    "mark a link elastic to keep it as the tip inertia): %s", "; ".join(dropped))
    description: dict[str, Any] = {
        "name": arm_name,
        "description": f"imported from the URDF {urdf_path.name} (robot {robot.name!r})"
                       + (f" with the flex file {Path(flex_source).name}" if flex_source else ""),
        "gravity": flex.get("gravity", [0.0, 0.0, -9.81]),
        "chain": chain,
        "end_effector": {"point": [0.0, 0.0, 0.0]},
    }
    description = _plain(description)
    _validate(description, origin_of, flex_source, urdf_source)
    return description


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
