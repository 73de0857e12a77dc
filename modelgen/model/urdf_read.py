"""Reading a URDF file safely: the XML checks, the serial chain, link masses and inertias and
the geometry helpers (roll-pitch-yaw, axis-angle) that :mod:`modelgen.model.urdf` builds an arm
description from."""

from __future__ import annotations

import contextlib
import io
import keyword
import logging
import math
import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import FieldError, read_user_file
from .reader import (
    C_KEYWORDS,
    MAX_NAME_LENGTH,
    PYTHON_SOFT_KEYWORDS,
    RESERVED_NAMES,
    did_you_mean,
)

log = logging.getLogger(__name__)

_MOVING = ("revolute", "continuous", "prismatic")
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
    """``x`` to 15 significant digits, and exact zeros for values at rounding level (keeps the
    written file readable; changes a value by at most 5e-16 of it)."""
    return 0.0 if abs(x) < 1e-15 else float(f"{float(x):.15g}")


#: Significant digits of every number in an arm file that the import writes. The last bits of
#: what the import computes (products of rotations, axis-angle, parallel axes) differ between
#: CPUs (NumPy's and BLAS's vector code paths); rounded to 12 digits, a value moves by at most
#: 5e-13 of itself, and the same URDF and flex file give the same file on any machine (but
#: for a value within a few 1e-16 of a rounding boundary, about one in a thousand).
SIGNIFICANT_DIGITS = 12


def rounded(value: Any, digits: int = SIGNIFICANT_DIGITS) -> Any:
    """Plain data (:func:`_plain`) with every finite float rounded to ``digits`` significant
    digits (-0.0 as 0.0); booleans, integers, text and non-finite floats unchanged."""
    if isinstance(value, Mapping):
        return {str(k): rounded(v, digits) for k, v in value.items()}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [rounded(v, digits) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and math.isfinite(value):
        return float(f"{value:.{digits}g}") + 0.0
    return value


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

    def claim(self, raw: str, what: str, suffix: str, *, announce: bool = True) -> str:
        """A unique identifier for ``raw`` (a URDF ``what``: link, joint, robot); a changed
        name is logged unless ``announce`` is false."""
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
        if name != raw and announce:
            log.warning("URDF %s %r is named %r in the arm description", what, raw, name)
        assert _IDENTIFIER.match(name)
        self.used.add(name)
        return name


def _reserved(name: str) -> bool:
    return (keyword.iskeyword(name) or name in PYTHON_SOFT_KEYWORDS or name in C_KEYWORDS
            or name in RESERVED_NAMES)


# ---- reading ------------------------------------------------------------------------------------


def _parse_urdf(path: Path) -> tuple[Any, UrdfExtras]:
    """Parse with urdf_parser_py (its messages about tags it does not know go to the debug
    log, never to the user's terminal; its errors become :class:`UrdfError`), and read what
    it does not keep (:func:`read_extras`)."""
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
    extras = read_extras(text, source)

    def on_error(message: str) -> None:
        log.debug("%s: %s", path.name, message)

    saved = (xmlr_core.on_error, xmlr.on_error)
    xmlr_core.on_error = xmlr.on_error = on_error
    stray = io.StringIO()
    try:
        with contextlib.redirect_stderr(stray):
            robot = URDF.from_xml_string(text.encode("utf-8"))
    except Exception as exc:  # noqa: BLE001 - the parser raises anything from asserts to XML
        message = " ".join(str(exc).split()) or type(exc).__name__
        raise UrdfError(f"not a valid URDF: {message}", source=source) from None
    finally:
        xmlr_core.on_error, xmlr.on_error = saved
        if stray.getvalue():
            log.debug("%s: %s", path.name, stray.getvalue()[:10_000])
    return robot, extras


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


#: Joint types the import reads; on the chosen path only :data:`_PATH_TYPES` are accepted.
_JOINT_TYPES = ("revolute", "continuous", "prismatic", "fixed", "floating", "planar")
_PATH_TYPES = ("revolute", "continuous", "prismatic", "fixed")


@dataclass(frozen=True)
class ChainSelection:
    """The serial chain picked out of a URDF tree, from ``base`` to ``tip``.

    ``links`` are the path's links from ``base`` to ``tip`` and ``joints`` the joints between
    them (``joints[k]`` joins ``links[k]`` to ``links[k + 1]``). ``hanging`` maps a path link
    to the joints of the branches that hang on it (off the path, or past the tip), whose
    subtrees are locked at their neutral positions; ``to_base`` are the joints from the root
    down to ``base`` (empty when ``base`` is the root) and ``outside`` the links that are not
    below ``base`` (the world the arm stands in).
    """

    root: str
    base: str
    tip: str
    links: tuple[str, ...]
    joints: tuple[Any, ...]
    hanging: dict[str, tuple[Any, ...]]
    children: dict[str, tuple[Any, ...]]
    to_base: tuple[Any, ...]
    outside: tuple[str, ...]


def select_chain(robot: Any, source: str, *, tip: str | None, base: str | None) -> ChainSelection:
    """Pick the serial chain from ``base`` (default: the tree's root) to ``tip`` out of the
    URDF tree (``tip`` may be left out only when the tree below ``base`` has one leaf).

    Raises :class:`UrdfError` for two links or two joints of one name, an undefined link, a
    link with two parents, several roots
    or links not connected to the root, an unknown ``tip`` or ``base`` (with the candidates),
    a tip not below the base, and a floating, planar or mimic joint on the path.
    """
    links = [link.name for link in robot.links]
    for what, names in (("link", links), ("joint", [joint.name for joint in robot.joints])):
        _refuse_duplicates(what, names, source)
    link_set = set(links)
    parent_of: dict[str, Any] = {}
    children: dict[str, list[Any]] = {name: [] for name in links}
    for joint in robot.joints:
        for role, link in (("parent", joint.parent), ("child", joint.child)):
            if link not in link_set:
                raise UrdfError(f"joint {joint.name!r}: its {role} link {link!r} is not "
                                "defined", source=source)
        if joint.type not in _JOINT_TYPES:
            raise UrdfError(f"joint {joint.name!r} has the unknown type {joint.type!r} (URDF "
                            f"types: {', '.join(_JOINT_TYPES)})", source=source)
        if joint.child in parent_of:
            raise UrdfError(f"link {joint.child!r} is the child of two joints "
                            f"({parent_of[joint.child].name!r}, {joint.name!r})",
                            source=source)
        parent_of[joint.child] = joint
        children[joint.parent].append(joint)
    roots = sorted(link_set - set(parent_of))
    if len(roots) != 1:
        raise UrdfError(f"expected one root link (a link that is no joint's child), found "
                        f"{len(roots)}: {roots}", source=source)
    root = roots[0]
    below_root = _below(root, children)
    if len(below_root) != len(link_set):
        raise UrdfError(f"links not connected to the root {root!r}: "
                        f"{sorted(link_set - set(below_root))}", source=source)
    base = root if base is None else _known_link(base, links, source, "base")
    below_base = _below(base, children)
    if tip is None:
        leaves = [name for name in below_base if not children[name]]
        if len(leaves) != 1:
            raise UrdfError(f"the tree below {base!r} has {len(leaves)} end links: give the "
                            f"end of the chain with --tip (candidates: {', '.join(leaves)}; "
                            "any link of the tree may be the tip)", source=source)
        tip = leaves[0]
    else:
        tip = _known_link(tip, links, source, "tip")
    path_joints: list[Any] = []
    link = tip
    while link != base:
        if link not in parent_of:
            raise UrdfError(f"the tip {tip!r} is not below the base {base!r} (links below "
                            f"it: {', '.join(below_base)})", source=source)
        path_joints.append(parent_of[link])
        link = parent_of[link].parent
    path_joints.reverse()
    to_base: list[Any] = []
    link = base
    while link != root:
        to_base.append(parent_of[link])
        link = parent_of[link].parent
    to_base.reverse()
    for joint in path_joints:
        if joint.type not in _PATH_TYPES:
            raise UrdfError(f"joint {joint.name!r} on the chain from {base!r} to {tip!r} is "
                            f"{joint.type}: only revolute, continuous, prismatic and fixed "
                            "joints can be coordinates (choose --base/--tip around it)",
                            source=source)
        if getattr(joint, "mimic", None) is not None:
            raise UrdfError(f"joint {joint.name!r} on the chain from {base!r} to {tip!r} is a "
                            f"mimic joint (it follows {joint.mimic.joint!r}): not supported "
                            "on the chain (off it, it is locked at its neutral position)",
                            source=source)
    path_links = (base, *(j.child for j in path_joints))
    on_path = {j.name for j in path_joints}
    hanging = {name: tuple(j for j in children[name] if j.name not in on_path)
               for name in path_links}
    inside = set(below_base)
    return ChainSelection(root=root, base=base, tip=tip, links=path_links,
                          joints=tuple(path_joints),
                          hanging={k: v for k, v in hanging.items() if v},
                          children={k: tuple(v) for k, v in children.items()},
                          to_base=tuple(to_base),
                          outside=tuple(name for name in links if name not in inside))


def _refuse_duplicates(what: str, names: list[str], source: str) -> None:
    """Raise :class:`UrdfError` when two ``<what>`` elements share a name (the parser keeps
    both and a lookup by name would silently take one)."""
    seen: set[str] = set()
    for name in names:
        if name in seen:
            count = names.count(name)
            raise UrdfError(f"{count} <{what}> elements are named {name!r}: every {what} "
                            "needs its own name (rename or remove the others)", source=source)
        seen.add(name)


def _below(link: str, children: Mapping[str, list[Any]]) -> list[str]:
    """``link`` and every link below it (depth first, in file order); each visited once."""
    out: list[str] = []
    stack, seen = [link], {link}
    while stack:
        name = stack.pop()
        out.append(name)
        for joint in reversed(children[name]):
            if joint.child not in seen:
                seen.add(joint.child)
                stack.append(joint.child)
    return out


def _known_link(name: str, links: list[str], source: str, option: str) -> str:
    if name not in links:
        shown = ", ".join(links[:40]) + (", ..." if len(links) > 40 else "")
        raise UrdfError(f"the URDF has no link {name!r}{did_you_mean(name, links)} (links: "
                        f"{shown})", source=source, field=option)
    return name


# ---- rigid transforms and mass properties ---------------------------------------------------


@dataclass(frozen=True)
class Transform:
    """A rigid transform ``x -> R x + p``: rotation ``R`` (3, 3), translation ``p`` (3,) [m]."""

    R: np.ndarray
    p: np.ndarray

    @staticmethod
    def identity() -> Transform:
        return Transform(np.eye(3), np.zeros(3))

    def __matmul__(self, other: Transform) -> Transform:
        return Transform(self.R @ other.R, self.R @ other.p + self.p)

    def is_identity(self) -> bool:
        return bool(np.all(self.p == 0.0)) and bool(np.all(self.R == np.eye(3)))


def joint_origin(joint: Any, source: str) -> Transform:
    """The joint's origin (the child frame at the joint's neutral position) in the parent
    link's frame; raises :class:`UrdfError` unless its numbers are finite."""
    xyz, rpy = _origin(joint)
    if not (np.all(np.isfinite(xyz)) and np.all(np.isfinite(rpy))):
        raise UrdfError(f"joint {joint.name!r}: the origin's xyz and rpy must be finite, got "
                        f"{xyz.tolist()}, {rpy.tolist()}", source=source)
    return Transform(rpy_matrix(rpy), xyz)


@dataclass(frozen=True)
class MassProperties:
    """Mass [kg], centre of mass ``com`` (3,) [m] and inertia (3, 3) [kg m^2] about the
    centre of mass, all in one frame's axes."""

    mass: float
    com: np.ndarray
    inertia: np.ndarray

    @staticmethod
    def zero() -> MassProperties:
        return MassProperties(0.0, np.zeros(3), np.zeros((3, 3)))

    def is_zero(self) -> bool:
        return self.mass == 0.0 and not np.any(self.inertia)

    def moved(self, T: Transform) -> MassProperties:
        """The same body seen from the frame in which ``T`` places this one."""
        return MassProperties(self.mass, T.R @ self.com + T.p, T.R @ self.inertia @ T.R.T)

    def __add__(self, other: MassProperties) -> MassProperties:
        """Two bodies rigidly joined (parallel-axis theorem about the joint centre of mass)."""
        mass = self.mass + other.mass
        if mass == 0.0:
            return MassProperties(0.0, np.zeros(3), self.inertia + other.inertia)
        com = (self.mass * self.com + other.mass * other.com) / mass
        inertia = self.inertia + other.inertia
        for part in (self, other):
            d = part.com - com
            inertia = inertia + part.mass * (float(d @ d) * np.eye(3) - np.outer(d, d))
        return MassProperties(mass, com, 0.5 * (inertia + inertia.T))


def link_mass_properties(link: Any, source: str) -> MassProperties:
    """A URDF link's inertial in the link frame (zero without ``<inertial>``); raises
    :class:`UrdfError` for a negative mass."""
    mass, com, inertia = _mass_and_inertia(link)
    if not (math.isfinite(mass) and np.all(np.isfinite(com)) and np.all(np.isfinite(inertia))):
        raise UrdfError(f"link {link.name!r}: the inertial's mass, origin and inertia must be "
                        "finite", source=source)
    if mass < 0:
        raise UrdfError(f"link {link.name!r} has a negative mass {mass} kg", source=source)
    return MassProperties(mass, com, inertia)


# ---- what the parser does not keep ----------------------------------------------------------


#: The ``<dynamics>`` attributes of the URDF standard (others are reported, not modelled).
_DYNAMICS_KEYS = frozenset({"damping", "friction"})
#: At most this many elements are looked at in the raw XML (a URDF of 1 MiB has far fewer).
MAX_XML_ELEMENTS = 200_000


@dataclass(frozen=True)
class UrdfExtras:
    """What the URDF says that the import does not model, by joint name: the non-standard
    ``<dynamics>`` attributes (e.g. a joint stiffness ``K``) and the transmissions'
    mechanical reductions (``None`` where a transmission gives none)."""

    dynamics: dict[str, dict[str, str]]
    reductions: dict[str, list[str | None]]


def read_extras(text: str, source: str) -> UrdfExtras:
    """Read :class:`UrdfExtras` from the URDF text (already checked by :func:`_check_xml`: no
    DOCTYPE or entities, bounded depth)."""
    import xml.etree.ElementTree as ET

    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise UrdfError(f"not a valid URDF: {exc}", source=source) from None
    dynamics: dict[str, dict[str, str]] = {}
    reductions: dict[str, list[str | None]] = {}
    for count, element in enumerate(root.iter()):
        if count > MAX_XML_ELEMENTS:
            raise UrdfError(f"more than {MAX_XML_ELEMENTS} XML elements", source=source)
        if element.tag == "joint" and element.get("name"):
            for dyn in element.findall("dynamics"):
                extra = {k: v for k, v in dyn.attrib.items() if k not in _DYNAMICS_KEYS}
                if extra:
                    dynamics[element.get("name", "")] = extra
        elif element.tag == "transmission":
            factors = [r.text.strip() if r.text else None
                       for r in element.iter("mechanicalReduction")]
            for joint in element.findall("joint"):
                reductions.setdefault(joint.get("name", ""), []).extend(factors or [None])
    return UrdfExtras(dynamics, reductions)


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


