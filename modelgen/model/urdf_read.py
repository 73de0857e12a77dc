"""Reading a URDF file safely: the XML checks, the serial chain, link masses and inertias and
the geometry helpers (roll-pitch-yaw, axis-angle) that :mod:`modelgen.model.urdf` builds an arm
description from."""

from __future__ import annotations

import keyword
import logging
import math
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import FieldError, read_user_file
from .reader import (
    C_KEYWORDS,
    MAX_NAME_LENGTH,
    PYTHON_SOFT_KEYWORDS,
    RESERVED_NAMES,
)

log = logging.getLogger(__name__)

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


