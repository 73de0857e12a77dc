"""What is drawn of the arm at one configuration (:class:`Pose`): plain arrays, no plotting.

A pose comes from the model's own frames (:func:`modelgen.model.frames.arm_frames`, the
derivation's walk in floats): each offset with a translation is a rigid link; each elastic
link is its rigid root part (drawn as rigid) and its elastic part (the bent centre line, with
the beam nodes where the field has them); each joint is its origin and world axis; each body,
point mass and elastic-link tip mass its centre of mass; the end-effector its point.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..model.arm import Arm
from ..model.frames import ArmFrames, arm_frames, arm_frames_many


@dataclass(frozen=True)
class LinkLine:
    """One drawn link: ``name``, ``kind`` (``rigid`` or ``elastic``) and its polyline
    ``points`` (k, 3) [m], base frame."""

    name: str
    kind: str
    points: np.ndarray


@dataclass(frozen=True)
class JointMark:
    """A joint: ``name``, ``position`` (3,) [m], world unit ``axis`` (3,), ``prismatic`` and
    whether it is a coordinate (``moving``) or held at a fixed value."""

    name: str
    position: np.ndarray
    axis: np.ndarray
    prismatic: bool
    moving: bool


@dataclass(frozen=True)
class MassMark:
    """A centre of mass: ``name``, ``position`` (3,) [m], ``mass`` [kg]."""

    name: str
    position: np.ndarray
    mass: float


@dataclass(frozen=True)
class Pose:
    """The arm at the configuration ``q`` (n,) [rad, m] as drawn (module docstring); ``frames``
    are ``(name, origin (3,), R (3, 3))`` of the base, every joint and elastic-link tip."""

    q: np.ndarray
    links: tuple[LinkLine, ...]
    nodes: np.ndarray
    joints: tuple[JointMark, ...]
    masses: tuple[MassMark, ...]
    end_effector: np.ndarray
    frames: tuple[tuple[str, np.ndarray, np.ndarray], ...]

    def points(self) -> np.ndarray:
        """Every drawn point (k, 3) [m]: the links, the joints and the end-effector."""
        parts = [line.points for line in self.links]
        parts += [j.position[None, :] for j in self.joints] + [self.end_effector[None, :]]
        return np.concatenate(parts)


def pose_from_frames(arm: Arm, frames: ArmFrames) -> Pose:
    """The :class:`Pose` of ``arm`` from its frames at one configuration."""
    links: list[LinkLine] = []
    nodes: list[np.ndarray] = []
    joints: list[JointMark] = []
    masses: list[MassMark] = []
    out_frames = [("base", frames.base_p, frames.base_R)]
    moving = set(arm.joint_names)
    offsets = 0
    for el in frames.elements:
        if el.kind == "joint":
            assert el.axis is not None
            joints.append(JointMark(el.name, el.p, el.axis, el.prismatic, el.name in moving))
            out_frames.append((el.name, el.p, el.R))
        elif el.kind == "offset":
            if np.linalg.norm(el.p - el.p0) > 1e-12:
                offsets += 1
                links.append(LinkLine(f"offset {offsets}", "rigid", np.array([el.p0, el.p])))
        elif el.kind in ("body", "point_mass"):
            masses.append(MassMark(el.name, el.p, el.mass))
        else:  # an elastic link: its rigid root part, then its elastic centre line
            assert el.centre is not None and el.nodes is not None
            if np.linalg.norm(el.centre[1] - el.centre[0]) > 1e-12:
                links.append(LinkLine(f"{el.name} (rigid part)", "rigid", el.centre[:2]))
            links.append(LinkLine(el.name, "elastic", el.centre[1:]))
            nodes.append(el.nodes)
            if el.mass > 0.0:
                masses.append(MassMark(f"{el.name} tip", el.p, el.mass))
            out_frames.append((f"{el.name} tip", el.p, el.R))
    return Pose(q=frames.q, links=tuple(links),
                nodes=np.concatenate(nodes) if nodes else np.zeros((0, 3)),
                joints=tuple(joints), masses=tuple(masses), end_effector=frames.end_effector,
                frames=tuple(out_frames))


def pose_at(arm: Arm, q: Sequence[float]) -> Pose:
    """The :class:`Pose` of ``arm`` at the configuration ``q`` (n,) [rad, m]."""
    return pose_from_frames(arm, arm_frames(arm, q))


def poses_at(arm: Arm, qs: np.ndarray) -> list[Pose]:
    """The :class:`Pose` of ``arm`` at each row of ``qs`` (k, n) [rad, m]: one walk of them
    all (:func:`~modelgen.model.frames.arm_frames_many`)."""
    return [pose_from_frames(arm, frames) for frames in arm_frames_many(arm, qs)]


def magnified(arm: Arm, q: Sequence[float], factor: float) -> np.ndarray:
    """``q`` (n,) with its deflections (the coordinates past the joints) times ``factor``."""
    out = np.array(q, dtype=float)
    out[len(arm.joint_names):] *= factor
    return out


def nice_factor(value: float) -> float:
    """The largest of 1, 2, 5 times a power of ten at most ``value`` (at least 1): a stated
    magnification."""
    if not np.isfinite(value) or value <= 1.0:
        return 1.0
    exponent = 10.0 ** np.floor(np.log10(value))
    for mantissa in (5.0, 2.0, 1.0):
        if mantissa * exponent <= value:
            return float(mantissa * exponent)
    return float(exponent)  # pragma: no cover - mantissa 1 always fits


def largest_displacement(a: Pose, b: Pose) -> float:
    """The largest distance [m] between the corresponding drawn points of two poses of one
    arm (the links' points, joints, end-effector)."""
    return float(np.max(np.linalg.norm(a.points() - b.points(), axis=1)))


__all__ = ["JointMark", "LinkLine", "MassMark", "Pose", "largest_displacement", "magnified",
           "nice_factor", "pose_at", "pose_from_frames", "poses_at"]
