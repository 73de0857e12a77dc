"""The chain builder of a URDF import: the selected chain walked from the base to the tip
into arm chain elements (an offset per run of origins, a joint per moving joint, an elastic link
per elastic link of the flex file, a body per rigid piece), with the branches off the chain
merged into the piece they hang on and the base placed in the root's frame."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .urdf_flex import Flex
from .urdf_read import (
    MassProperties,
    Names,
    Transform,
    UrdfError,
    axis_angle,
    clean,
    joint_origin,
    link_mass_properties,
    vec,
)
from .urdf_tree import MOVING, ChainSelection

#: An elastic link shorter than this (its child joint at its origin) is refused [m].
MIN_ELASTIC_LENGTH = 1e-9



def _offset(T: Transform) -> dict[str, Any] | None:
    """The ``offset`` element of ``T`` (None for the identity, decided on the written
    values: a translation or angle at rounding level is none, on every CPU)."""
    axis, angle = axis_angle(T.R)
    offset: dict[str, Any] = {"type": "offset"}
    translation = [clean(v) for v in T.p]
    if any(translation):
        offset["translation"] = translation
    if clean(angle) != 0.0:
        offset["rotation"] = {"axis": [clean(v) for v in axis], "angle": clean(angle)}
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
    return [clean(float(v)) for v in (I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[0, 2], I[1, 2])]


@dataclass
class _Piece:
    """The rigid piece being collected: its mass properties in the current frame and the URDF
    links in it."""

    mass: MassProperties = field(default_factory=MassProperties.zero)
    links: list[str] = field(default_factory=list)
    named: str | None = None   # the first link with mass or inertia: the body's name


class ChainBuilder:
    """Turns the selected chain into arm chain elements: an offset per run of origins, a joint
    per moving joint, an elastic link per elastic link, a body per rigid piece.

    ``origin_of`` maps a chain index to the flex field it came from and ``urdf_of`` to the
    URDF part it came from (for error messages); ``notes`` collects what was merged or left
    out."""

    def __init__(self, robot: Any, chain: ChainSelection, flex: Flex, urdf_source: str):
        self.links = {link.name: link for link in robot.links}
        self.sel = chain
        self.flex = flex
        self.urdf_source = urdf_source
        self.names = Names()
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
            if joint.type in MOVING:
                self._flush(piece)
                offset = _offset(pending)
                if offset is not None:
                    self.chain.append(offset)
                self._joint(joint)
                pending = Transform.identity()
            if joint.type in MOVING or parent in self.flex.params:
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
        self.base_offset = {"translation": [clean(v) for v in T.p],
                            "rotation": {"axis": [clean(v) for v in axis],
                                         "angle": clean(angle)}}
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
            self.chain.append({"type": "body", "name": name, "mass": clean(mp.mass),
                               "com": [clean(v) for v in mp.com],
                               "inertia": _inertia6(mp.inertia)})
        piece.mass = MassProperties.zero()
        piece.links, piece.named = [], None

    def _joint(self, joint: Any) -> None:
        joint_axis = vec(joint.axis, (1.0, 0.0, 0.0))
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
                                   "length": clean(length)}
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
