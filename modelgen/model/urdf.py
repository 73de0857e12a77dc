"""Import a robot's URDF as a modelgen arm description, with elastic links from a side file.

The URDF gives the tree of links and joints and the rigid-body data; a small YAML side file
(the *flex file*) says which links are elastic and how. :func:`import_urdf` returns a plain
description (a dict, loadable with :func:`modelgen.arm_from_dict`); :func:`write_arm_yaml`
writes it. Only the URDF is read: meshes (``package://`` or not) are never opened, since
nothing of the model depends on them.

What the import keeps and how (all SI: m, kg, rad, kg m^2)
-----------------------------------------------------------
* **The chain.** The serial chain from ``base`` (default: the tree's root link) to ``tip``
  (which may be left out when the tree has a single end link) is picked out of the tree. Its
  ``revolute`` and ``continuous`` joints become revolute ``joint`` elements, its
  ``prismatic`` joints ``kind: prismatic`` ones (a coordinate each, in chain order); its
  ``fixed`` joints fold into the offsets and bodies around them. A ``floating``, ``planar``
  or mimic joint on the chain is an error.
* **Branches.** Every link below the base that is not on the chain (a gripper, fingers, a
  camera frame, links past the tip) is locked with all its joints at their neutral position
  (0) and its mass and inertia are added to the chain link it hangs on (a note names them), so
  that the model is the whole tree's with those joints locked. Links that are not below the
  base (e.g. a ``world`` link above it) are the world the arm stands in: the base's placement
  in the root frame (at the joints' neutral positions) becomes the description's ``base``.
* **Joint origins.** A URDF joint origin is ``T = Trans(xyz) Rot(rpy)`` with the fixed-axis
  roll-pitch-yaw rotation ``R = Rz(yaw) Ry(pitch) Rx(roll)``; the origins between two moving
  joints, composed, become one ``offset`` element: the translation, then the single axis-angle
  rotation equal to the composed rotation. A joint then moves about (along) its ``axis``
  (default ``[1, 0, 0]``) in that frame.
* **Limits, damping, friction.** ``<limit>`` becomes the joint's ``limits`` (``lower`` and
  ``upper`` unless the joint is continuous or they are equal, ``velocity`` and ``effort`` where
  positive); ``<dynamics>`` its ``damping`` and ``friction``. Non-standard ``<dynamics>``
  attributes (e.g. a joint stiffness ``K``) and the transmissions' mechanical reductions are
  not modelled and are reported (the reflected rotor inertia is the flex file's
  ``drive_inertia``); ``<safety_controller>`` and ``<calibration>`` are not used.
* **Rigid bodies.** Each rigid piece between two moving joints (the links joined by fixed
  joints and the branches hanging on them) becomes one ``body`` element with its mass, centre
  of mass and full inertia tensor (parallel-axis theorem, rotated into the piece's frame),
  named after its first link with mass. Pieces without mass or inertia are left out.
* **Elastic links** (those the flex file names; a link on the chain with a child joint on the
  chain). The link runs from its frame's origin to its child joint's origin ``d`` (any
  direction): the import turns the frame by the smallest rotation ``R_a`` that takes its x axis
  onto ``d``, puts an ``elastic_link`` of length ``|d|`` there and turns back by ``R_a^T``, so
  the rest of the chain is unchanged at zero deflection. The bending directions y and z are
  those of the turned frame (``R_a`` times the link frame's y and z axes). The link's own mass
  and inertia stay a rigid body where the URDF puts them; the tip station carries only the
  flex file's ``tip_mass`` (default 0) and ``tip_inertia`` (default none), e.g. a motor at the
  far end.
* **Gravity** is ``[0, 0, -9.81]`` in the root link's frame (the ROS convention, z up) unless
  the flex file gives ``gravity``. The end-effector is the origin of the tip link's frame.

**Numbers written.** :func:`write_arm_yaml` (and so ``modelgen import-urdf``) writes every
number rounded to :data:`~modelgen.model.urdf_read.SIGNIFICANT_DIGITS` (12) significant
digits: what the import computes differs between CPUs in the last bits, and rounded it does
not, so a rerun on any machine writes the same file. A written value is within 5e-13 of
itself relative to the import's (:func:`import_urdf` returns the values unrounded); compare an
arm read back with a fresh import within a tolerance (:func:`modelgen.model.arm.
mechanical_differences`), not by fingerprint.

Names become identifiers in emitted code: characters other than ASCII letters, digits and
``_`` are replaced by ``_``, a name that is a keyword, reserved or already used gets a suffix,
and every such change is logged. The body of a piece named after an elastic link is named
``<link>_rigid``.

The flex file
-------------
::

    elastic_links:              # required (may be empty: {}): URDF link name -> parameters
      upper_arm:
        elastic_length: 0.32    # m, required (<= the distance to the child joint)
        EI: 250.0               # N m^2, required; or {y: ..., z: ...}
        GJ: 190.0               # N m^2, needed with twist: true
        twist: false
        slope_coupling: true
        bending: [y, z]
        tip_mass: 0.0           # kg, a lumped mass at the link tip (default 0)
        tip_inertia: [0, 0, 0]  # kg m^2, its rotary inertia (default none)
        deflections: [dy_upper, dz_upper]
    gravity: [0, 0, -9.81]      # optional, m/s^2 in the root link's frame
    drive_inertia: {joint1: 0.05}   # optional, kg m^2 (kg) per moving joint of the chain

The meaning of the per-link keys is that of ``docs/arm-format.md``. Unknown keys are errors.
"""

from __future__ import annotations

import logging
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from ..errors import ArmError
from ..output import write_file
from .arm import arm_from_dict
from .reader import FieldReader, did_you_mean
from .urdf_read import (
    _MOVING,
    ChainSelection,
    MassProperties,
    Transform,
    UrdfError,
    UrdfExtras,
    _clean,
    _Names,
    _parse_urdf,
    _plain,
    _vec,
    axis_angle,
    joint_origin,
    link_mass_properties,
    rounded,
    select_chain,
)
from .yamlfile import load_yaml

log = logging.getLogger(__name__)

#: An elastic link shorter than this (its child joint at its origin) is refused [m].
MIN_ELASTIC_LENGTH = 1e-9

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


@dataclass(frozen=True)
class UrdfImport:
    """An imported description and the notes on what the import did with the tree (branches
    merged, links left out, data not modelled), one line each."""

    description: dict[str, Any]
    notes: tuple[str, ...]


def import_urdf(urdf_path: str | Path,
                flex_path_or_mapping: str | Path | Mapping[str, Any] | None = None, *,
                tip: str | None = None, base: str | None = None,
                name: str | None = None) -> dict[str, Any]:
    """Build a modelgen arm description from a URDF and a flex file.

    Parameters
    ----------
    urdf_path : str or Path
        The URDF file.
    flex_path_or_mapping : str, Path, Mapping or None
        The flex file (YAML), or its content as a mapping; None (or ``{"elastic_links": {}}``)
        imports every link as rigid. See the module docstring for the format.
    tip : str, optional
        The URDF link that ends the chain (its origin is the end-effector); needed when the
        tree below ``base`` has more than one end link.
    base : str, optional
        The URDF link the chain starts from (default: the tree's root).
    name : str, optional
        The arm's name (default: the URDF robot's name, made an identifier).

    Returns
    -------
    dict
        A plain description (YAML-serialisable), already validated with
        :func:`modelgen.arm_from_dict`. Coordinates: the chain's moving joints in order, then
        the elastic links' deflections. The notes of :func:`read_urdf` are logged (INFO).

    Raises
    ------
    UrdfError
        An unreadable or invalid URDF, two links or two joints of one name, an unknown tip
        or base, a tree without ``tip``, a
        floating/planar/mimic joint on the chain, no moving joint, an elastic link off the
        chain or without length, or a flex file with an unknown key, a link the URDF does not
        have, or an invalid value (named by its field path, e.g.
        ``elastic_links.forearm.elastic_length``).
    """
    result = read_urdf(urdf_path, flex_path_or_mapping, tip=tip, base=base, name=name)
    for note in result.notes:
        log.info("%s", note)
    return result.description


def read_urdf(urdf_path: str | Path,
              flex_path_or_mapping: str | Path | Mapping[str, Any] | None = None, *,
              tip: str | None = None, base: str | None = None,
              name: str | None = None) -> UrdfImport:
    """:func:`import_urdf`, returning the notes beside the description (see there)."""
    urdf_path = Path(urdf_path)
    source = str(urdf_path)
    robot, extras = _parse_urdf(urdf_path)
    chain = select_chain(robot, source, tip=tip, base=base)
    if not any(j.type in _MOVING for j in chain.joints):
        raise UrdfError(f"the chain from {chain.base!r} to {chain.tip!r} has no revolute, "
                        "continuous or prismatic joint (an arm needs one moving joint)",
                        source=source)
    flex = _Flex.read(flex_path_or_mapping, robot, chain)
    builder = _ChainBuilder(robot, chain, flex, source)
    arm_name = builder.names.claim(name or robot.name or urdf_path.stem, "robot", "arm")
    builder.build()
    _report_extras(extras, chain, builder.notes)
    description: dict[str, Any] = {
        "name": arm_name,
        "description": (f"imported from the URDF {urdf_path.name} (robot {robot.name!r}, "
                        f"chain {chain.base!r} to {chain.tip!r})"
                        + (f" with the flex file {Path(flex.source).name}" if flex.source
                           else "")),
        "gravity": flex.gravity,
    }
    if builder.base_offset is not None:
        description["base"] = builder.base_offset
    description["chain"] = builder.chain
    description["end_effector"] = {"point": [_clean(v) for v in builder.end_effector]}
    description = _plain(description)
    _validate(description, builder.origin_of, builder.urdf_of, flex.source, source)
    return UrdfImport(description, tuple(builder.notes))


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
             chain: ChainSelection) -> _Flex:
        """Read and check the flex file against the URDF's links and the chain's joints."""
        data, source = _load_flex(flex_path_or_mapping)
        data = _check_keys(data, FLEX_TOP_KEYS, {"elastic_links"}, source=source, field="")
        elastic = data["elastic_links"] or {}
        if not isinstance(elastic, Mapping):
            raise UrdfError(f"must be a mapping from URDF link names to parameters, got "
                            f"{type(elastic).__name__}", source=source, field="elastic_links")
        links = [link.name for link in robot.links]
        with_child = set(chain.links[:-1])
        for link_name in elastic:
            if link_name not in links:
                shown = ", ".join(links[:40]) + (", ..." if len(links) > 40 else "")
                raise UrdfError(f"the URDF has no link {link_name!r}"
                                f"{did_you_mean(str(link_name), links)} (links: {shown})",
                                source=source, field=f"elastic_links.{link_name}")
            if link_name not in with_child:
                where = ("is the tip: an elastic link needs a child joint on the chain (its "
                         "length is the distance to it)" if link_name == chain.tip else
                         f"is not on the chain from {chain.base!r} to {chain.tip!r} (its links: "
                         f"{', '.join(chain.links)})")
                raise UrdfError(f"link {link_name!r} {where}", source=source,
                                field=f"elastic_links.{link_name}")
        params = {link_name: _check_keys(value, FLEX_LINK_KEYS, {"elastic_length", "EI"},
                                         source=source, field=f"elastic_links.{link_name}")
                  for link_name, value in elastic.items()}
        drive = data.get("drive_inertia") or {}
        if not isinstance(drive, Mapping):
            raise UrdfError("must be a mapping from joint names to inertias [kg m^2]",
                            source=source, field="drive_inertia")
        moving = [j.name for j in chain.joints if j.type in _MOVING]
        for joint_name in drive:
            if joint_name not in moving:
                raise UrdfError(f"not a moving joint of the chain"
                                f"{did_you_mean(str(joint_name), moving)} (those are: "
                                f"{', '.join(moving)})", source=source,
                                field=f"drive_inertia.{joint_name}")
        return cls(params, drive, data.get("gravity", [0.0, 0.0, -9.81]), source)


def _offset(T: Transform) -> dict[str, Any] | None:
    """The ``offset`` element of ``T`` (None for the identity, decided on the written
    values: a translation or angle at rounding level is none, on every CPU)."""
    axis, angle = axis_angle(T.R)
    offset: dict[str, Any] = {"type": "offset"}
    translation = [_clean(v) for v in T.p]
    if any(translation):
        offset["translation"] = translation
    if _clean(angle) != 0.0:
        offset["rotation"] = {"axis": [_clean(v) for v in axis], "angle": _clean(angle)}
    return offset if len(offset) > 1 else None


def x_onto(direction: np.ndarray) -> np.ndarray:
    """The smallest rotation (3, 3) that turns the x axis onto the unit ``direction`` (a half
    turn about z when ``direction`` is -x)."""
    u = np.asarray(direction, dtype=float)
    axis = np.cross([1.0, 0.0, 0.0], u)
    s, c = float(np.linalg.norm(axis)), float(u[0])
    if s < 1e-12:
        return np.eye(3) if c > 0 else np.diag([-1.0, -1.0, 1.0])
    k = axis / s
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    angle = math.atan2(s, c)
    return np.eye(3) + math.sin(angle) * K + (1.0 - math.cos(angle)) * K @ K


def _inertia6(inertia: np.ndarray) -> list[float]:
    """``[ixx, iyy, izz, ixy, ixz, iyz]`` of a 3x3 inertia [kg m^2]."""
    I = inertia  # noqa: E741 - the usual name
    return [_clean(float(v)) for v in (I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[0, 2], I[1, 2])]


@dataclass
class _Piece:
    """The rigid piece being collected: its mass properties in the current frame and the URDF
    links in it."""

    mass: MassProperties = field(default_factory=MassProperties.zero)
    links: list[str] = field(default_factory=list)
    named: str | None = None   # the first link with mass or inertia: the body's name


class _ChainBuilder:
    """Turns the selected chain into arm chain elements: an offset per run of origins, a joint
    per moving joint, an elastic link per elastic link, a body per rigid piece.

    ``origin_of`` maps a chain index to the flex field it came from and ``urdf_of`` to the
    URDF part it came from (for error messages); ``notes`` collects what was merged or left
    out."""

    def __init__(self, robot: Any, chain: ChainSelection, flex: _Flex, urdf_source: str):
        self.links = {link.name: link for link in robot.links}
        self.sel = chain
        self.flex = flex
        self.urdf_source = urdf_source
        self.names = _Names()
        self.chain: list[dict[str, Any]] = []
        self.origin_of: dict[int, str] = {}
        self.urdf_of: dict[int, str] = {}
        self.notes: list[str] = []
        self.base_offset: dict[str, Any] | None = None
        self.end_effector = np.zeros(3)

    def build(self) -> None:
        """Walk from the base to the tip (huge numbers may overflow to inf on the way: the
        description's check refuses them, naming the body)."""
        with np.errstate(over="ignore", invalid="ignore"):
            self._walk()

    def _walk(self) -> None:
        """``pending`` is the transform from the current frame of the description to the
        current URDF frame (origins not yet emitted)."""
        sel = self.sel
        self._place_base()
        pending = Transform.identity()
        piece = _Piece()
        self._collect(piece, sel.base, pending)
        for joint in sel.joints:
            parent, origin = joint.parent, joint_origin(joint, self.urdf_source)
            if parent in self.flex.params:
                self._flush(piece)
                self._elastic(parent, pending, origin)
                pending = Transform.identity()
            else:
                pending = pending @ origin
            if joint.type in _MOVING:
                self._flush(piece)
                offset = _offset(pending)
                if offset is not None:
                    self.chain.append(offset)
                self._joint(joint)
                pending = Transform.identity()
            if joint.type in _MOVING or parent in self.flex.params:
                piece = _Piece()
            self._collect(piece, joint.child, pending)
        self._flush(piece)
        self.end_effector = pending.p

    def _place_base(self) -> None:
        """The base's placement in the root frame (the links above it are the world)."""
        sel = self.sel
        if not sel.to_base:
            return
        T = Transform.identity()
        for joint in sel.to_base:
            T = T @ joint_origin(joint, self.urdf_source)
        axis, angle = axis_angle(T.R)
        self.base_offset = {"translation": [_clean(v) for v in T.p],
                            "rotation": {"axis": [_clean(v) for v in axis],
                                         "angle": _clean(angle)}}
        locked = [j.name for j in sel.to_base if j.type != "fixed"]
        self.notes.append(
            f"the base {sel.base!r} is placed in the frame of the root {sel.root!r}"
            + (f" with the joints {', '.join(locked)} at 0" if locked else "")
            + f"; links not below the base are the world and left out: "
              f"{', '.join(sel.outside)}")

    def _collect(self, piece: _Piece, link_name: str, T: Transform) -> None:
        """Add the link at ``T`` (from the current frame) and the branches hanging on it."""
        own = link_mass_properties(self.links[link_name], self.urdf_source)
        piece.mass = piece.mass + own.moved(T)
        piece.links.append(link_name)
        if piece.named is None and not own.is_zero():
            piece.named = link_name
        branch, locked = [], []
        hanging = self.sel.hanging.get(link_name, ())
        stack = [(joint, T @ joint_origin(joint, self.urdf_source)) for joint in reversed(hanging)]
        while stack:                      # depth first; each link once (the tree has no cycles)
            joint, at = stack.pop()
            piece.mass = piece.mass + link_mass_properties(self.links[joint.child],
                                                           self.urdf_source).moved(at)
            piece.links.append(joint.child)
            branch.append(joint.child)
            if joint.type != "fixed":
                locked.append(joint.name)
            below = self.sel.children[joint.child]
            stack.extend((c, at @ joint_origin(c, self.urdf_source)) for c in reversed(below))
        if branch:
            where = "past the tip" if link_name == self.sel.tip else "off the chain"
            self.notes.append(
                f"{link_name} carries the links {where} ({', '.join(branch)}) at their neutral "
                "position" + (f", joints {', '.join(locked)} locked at 0" if locked else ""))

    def _flush(self, piece: _Piece) -> None:
        """Append the piece's body (if it has mass or inertia) and empty it."""
        mp = piece.mass
        if not mp.is_zero():
            named = piece.named or piece.links[0]
            elastic = named in self.flex.params
            name = self.names.claim(named + ("_rigid" if elastic else ""), "link", "link",
                                    announce=not elastic)
            others = [link for link in piece.links if link != named]
            self.urdf_of[len(self.chain)] = (f"the body of link {named!r}"
                                            + (f" (with {', '.join(others)})" if others else ""))
            self.chain.append({"type": "body", "name": name, "mass": _clean(mp.mass),
                               "com": [_clean(v) for v in mp.com],
                               "inertia": _inertia6(mp.inertia)})
        piece.mass = MassProperties.zero()
        piece.links, piece.named = [], None

    def _joint(self, joint: Any) -> None:
        joint_axis = _vec(joint.axis, (1.0, 0.0, 0.0))
        if np.linalg.norm(joint_axis) < 1e-12:
            raise UrdfError(f"joint {joint.name!r} has a zero axis", source=self.urdf_source)
        element: dict[str, Any] = {"type": "joint",
                                   "name": self.names.claim(joint.name, "joint", "joint"),
                                   "axis": [float(v) for v in joint_axis]}
        if joint.type == "prismatic":
            element["kind"] = "prismatic"
        limit = getattr(joint, "limit", None)
        limits: dict[str, float] = {}
        if limit is not None:
            lower, upper = limit.lower, limit.upper
            if joint.type != "continuous" and lower is not None and upper is not None \
                    and lower < upper:
                limits.update(lower=float(lower), upper=float(upper))
            for key, value in (("velocity", limit.velocity), ("effort", limit.effort)):
                if value is not None and value > 0:
                    limits[key] = float(value)
        if limits:
            element["limits"] = limits
        dynamics = getattr(joint, "dynamics", None)
        for key in ("damping", "friction"):
            value = getattr(dynamics, key, None) if dynamics is not None else None
            if value:
                element[key] = float(value)
        if joint.name in self.flex.drive:
            element["drive_inertia"] = self.flex.drive[joint.name]
            self.origin_of[len(self.chain)] = f"drive_inertia.{joint.name}"
        self.urdf_of[len(self.chain)] = f"joint {joint.name!r}"
        self.chain.append(element)

    def _elastic(self, link_name: str, pending: Transform, origin: Transform) -> None:
        """The elastic link ``link_name`` (its frame at ``pending``; its child joint's origin
        ``origin`` in it): turn x onto the link, the elastic link, turn back and on to the
        child joint's frame."""
        p, source = self.flex.params[link_name], self.flex.source
        length = float(np.linalg.norm(origin.p))
        if length < MIN_ELASTIC_LENGTH:
            raise UrdfError(f"link {link_name!r} has no length: its child joint is at its "
                            "origin", source=source, field=f"elastic_links.{link_name}")
        turn = x_onto(origin.p / length)
        offset = _offset(pending @ Transform(turn, np.zeros(3)))
        if offset is not None:
            self.chain.append(offset)
        element: dict[str, Any] = {"type": "elastic_link",
                                   "name": self.names.claim(link_name, "link", "link"),
                                   "length": _clean(length)}
        for key in ("elastic_length", "EI", "GJ", "twist", "slope_coupling", "bending"):
            if key in p:
                element[key] = p[key]
        element["tip_mass"] = p.get("tip_mass", 0.0)
        for key in ("tip_inertia", "deflections"):
            if key in p:
                element[key] = p[key]
        self.origin_of[len(self.chain)] = f"elastic_links.{link_name}"
        self.chain.append(element)
        back = _offset(Transform(turn.T @ origin.R, np.zeros(3)))
        if back is not None:
            self.chain.append(back)


def _report_extras(extras: UrdfExtras, chain: ChainSelection, notes: list[str]) -> None:
    """Warn about the chain joints' non-standard dynamics and transmission reductions other
    than 1; note reductions of 1 (none is modelled)."""
    on_chain = [j.name for j in chain.joints if j.type in _MOVING]
    dynamics = [f"{name} ({', '.join(f'{k}={v}' for k, v in sorted(attrs.items()))})"
                for name in on_chain if (attrs := extras.dynamics.get(name))]
    if dynamics:
        log.warning("joint <dynamics> attributes that are not standard URDF are not modelled "
                    "(a joint stiffness K, say, would be an elastic joint): %s",
                    "; ".join(dynamics))
    reductions = {name: extras.reductions[name] for name in on_chain
                  if name in extras.reductions}
    unit = all(f is not None and _is_one(f) for fs in reductions.values() for f in fs)
    if reductions:
        shown = ", ".join(f"{name} ({'/'.join(f or '?' for f in fs)})"
                          for name, fs in reductions.items())
        text = ("transmission reductions are not modelled (give the reflected rotor inertia "
                f"as drive_inertia in the flex file): {shown}")
        if unit:
            notes.append(text)
        else:
            log.warning("%s", text)


def _is_one(text: str) -> bool:
    try:
        return float(text) == 1.0
    except ValueError:
        return False


def _validate(description: dict[str, Any], origin_of: dict[int, str], urdf_of: dict[int, str],
              flex_source: str | None, urdf_source: str) -> None:
    """Run the description through :func:`arm_from_dict`, naming the flex field or the URDF
    part on error."""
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
        part = f"{urdf_of[index]}{f' ({rest})' if rest else ''}" if index in urdf_of \
            else f"the imported description at {field or 'the top'}"
        raise UrdfError(f"{part}: {exc.problem}", source=urdf_source) from None


# ---- writing ------------------------------------------------------------------------------------


def _flow(value: Any) -> str:
    return yaml.safe_dump(value, default_flow_style=True, sort_keys=False,
                          width=10_000).strip()


def write_arm_yaml(description: Mapping[str, Any], out_path: str | Path, *,
                   force: bool = False, notes: Sequence[str] = ()) -> Path:
    """Write a description as an arm YAML file (one chain element per line), every number
    rounded to :data:`~modelgen.model.urdf_read.SIGNIFICANT_DIGITS` (12) significant digits
    (the same file on every machine; see the module docstring).

    Parameters
    ----------
    description : Mapping
        A plain description, e.g. from :func:`import_urdf`; validated before writing.
    out_path : str or Path
        The file to write (its folder is created).
    force : bool
        Overwrite a file modelgen did not write (never through a symbolic link).
    notes : sequence of str
        Lines written as comments at the top (e.g. :attr:`UrdfImport.notes`), each made
        printable ASCII on one line.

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
    description = rounded(description)
    try:
        arm_from_dict(description)
    except ArmError as exc:
        raise UrdfError(f"not a valid arm description: {exc}", source=str(out)) from None
    lines = ["# Arm description written by modelgen.urdf (see docs/arm-format.md)."]
    lines.extend(f"# note: {printable(note)}" for note in notes)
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


def printable(text: str, limit: int = 2000) -> str:
    """``text`` on one line of printable ASCII (other characters as ``?``), at most ``limit``
    characters: URDF names are the user's, never to reach a terminal or a file raw."""
    flat = re.sub(r"[^\x20-\x7e]", "?", str(text))
    return flat if len(flat) <= limit else flat[:limit - 3] + "..."


def cmd_import_urdf(urdf: str, flex: str | None, output: str, force: bool, *,
                    tip: str | None = None, base: str | None = None) -> int:
    """The ``modelgen import-urdf`` command: import the chain from ``base`` to ``tip`` of
    ``urdf`` with ``flex`` (None: rigid), write ``output``.

    Prints what it wrote and the import's notes; returns 0. Raises :class:`UrdfError` (the
    CLI's ``main`` prints it and exits with 2) on any problem, including an existing
    ``output`` without ``force``.
    """
    result = read_urdf(urdf, flex, tip=tip, base=base)
    description = result.description
    out = write_arm_yaml(description, output, force=force, notes=result.notes)
    arm = arm_from_dict(description)
    bodies = [e for e in description["chain"] if e["type"] == "body"]
    print(f"wrote {out}: arm {arm.name!r} from {printable(Path(urdf).name)}")
    print(f"  joints      {len(arm.joint_names)}: {', '.join(arm.joint_names)}")
    print(f"  deflections {len(arm.deflection_names)}: {', '.join(arm.deflection_names) or '-'}")
    print(f"  bodies      {len(bodies)}: "
          + ", ".join(f"{e['name']} ({e['mass']:.4g} kg)" for e in bodies))
    for note in result.notes:
        print(f"  note: {printable(note)}")
    return 0
