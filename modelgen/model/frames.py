"""The arm's frames at one configuration, in floats, for drawing it.

The derivation's own walk (:func:`modelgen.model.kinematics.walk_chain`) run with plain floats
(:class:`FloatBackend`) and asked to trace the frame past every chain element: the frames of
the joints (origin and world axis), the offsets (the rigid links), the bodies and point masses
(their centres of mass), the elastic links' roots and tips, and the end-effector. An elastic
link's centre line is sampled with its field's own section motion (the beam field's nodes'
Hermite shapes, the cantilever's static shape), so what is drawn bends as the model does.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .arm import Arm
from .elements import ElasticLink, Joint, Offset, PointMass, RigidBody
from .fields import BeamNodesField, CantileverField, TipMotion, field_of
from .kinematics import Frame, walk_chain

#: Samples per element of a beam-field link's centre line, and along a cantilever link.
BEAM_SAMPLES = 4
CANTILEVER_SAMPLES = 12


class FloatBackend:
    """Plain Python floats as the walk's scalars (nothing named, nothing shared)."""

    sin = staticmethod(math.sin)
    cos = staticmethod(math.cos)

    @staticmethod
    def is_zero(x: Any) -> bool:
        return x == 0

    @staticmethod
    def name(x: Any, hint: str) -> Any:
        return x


class ArrayBackend(FloatBackend):
    """NumPy arrays of one value per configuration as the walk's scalars: the walk of many
    configurations at once (:func:`arm_frames_many`). A value is dropped as zero only where it
    is zero at every configuration, so each configuration's frames are those of its own
    walk."""

    sin = staticmethod(np.sin)
    cos = staticmethod(np.cos)

    @staticmethod
    def is_zero(x: Any) -> bool:
        if isinstance(x, np.ndarray):
            return not x.any()
        return x == 0


@dataclass(frozen=True)
class ElementFrame:
    """One chain element at a configuration: ``kind`` (``joint``, ``offset``, ``body``,
    ``point_mass``, ``elastic``), ``name``, the frame before it (``R0`` (3, 3), ``p0`` (3,) [m],
    world) and past it (``R``, ``p``); for a joint ``axis`` (3,) its world unit axis and
    ``prismatic``; for an elastic link ``centre`` (k, 3) [m] its centre line from the root
    through the start of its elastic part to the tip and ``nodes`` (j, 3) its beam nodes
    (empty outside the beam field with rod mass)."""

    kind: str
    name: str
    R0: np.ndarray
    p0: np.ndarray
    R: np.ndarray
    p: np.ndarray
    axis: np.ndarray | None = None
    prismatic: bool = False
    mass: float = 0.0
    centre: np.ndarray | None = None
    nodes: np.ndarray | None = None


@dataclass(frozen=True)
class ArmFrames:
    """The arm at one configuration ``q`` (n,): the base frame (``base_R``, ``base_p``), the
    chain elements in order and the end-effector position ``end_effector`` (3,) [m]."""

    q: np.ndarray
    base_R: np.ndarray
    base_p: np.ndarray
    elements: tuple[ElementFrame, ...]
    end_effector: np.ndarray


def _array(frame: Frame) -> tuple[np.ndarray, np.ndarray]:
    return (np.array(frame.R, dtype=float).reshape(3, 3),
            np.array(frame.p, dtype=float).reshape(3))


def _place(R: np.ndarray, p: np.ndarray, motion: TipMotion, e: np.ndarray) -> np.ndarray:
    """The world position [m] of a section moved by ``motion`` (relative to the link root
    frame ``R``, ``p``) at the link's deflections ``e``."""
    r = np.array(motion.translation, dtype=float)
    for k, rate in motion.translation_rates.items():
        r = r + e[k] * np.asarray(rate, dtype=float)
    return p + R @ r


def centre_line(link: ElasticLink, R: np.ndarray, p: np.ndarray, e: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray]:
    """An elastic link's centre line (k, 3) [m] from its root frame (``R``, ``p``, world) at
    deflections ``e`` (ordered as ``link.deflections``), and its beam nodes (j, 3) (none
    outside the beam field of a rod with mass)."""
    field = field_of(link)
    rigid = link.length - link.elastic_length
    points = [p.copy(), p + R @ np.array([rigid, 0.0, 0.0])]
    nodes: list[np.ndarray] = []
    if isinstance(field, BeamNodesField):
        for element in range(1, link.elements + 1):
            for xi in np.linspace(0.0, 1.0, BEAM_SAMPLES + 1)[1:]:
                points.append(_place(R, p, field.station_motion(link, element, float(xi)), e))
            nodes.append(points[-1])
    elif isinstance(field, CantileverField):
        for xi in np.linspace(0.0, 1.0, CANTILEVER_SAMPLES + 1)[1:]:
            points.append(_place(R, p, field.station_motion(link, float(xi), False), e))
    else:  # a field without sections: root, start of the elastic part, tip
        points.append(_place(R, p, field.tip_motion(link), e))
    return np.array(points), np.array(nodes).reshape(-1, 3)


def arm_frames(arm: Arm, q: Sequence[float]) -> ArmFrames:
    """Every frame of ``arm``'s chain at the configuration ``q`` (n,) [rad, m] ordered as
    ``arm.coordinates``: the derivation's walk in floats (module docstring)."""
    q = [float(v) for v in np.asarray(q, dtype=float).reshape(-1)]
    if len(q) != len(arm.coordinates):
        raise ValueError(f"expected {len(arm.coordinates)} coordinates {arm.coordinates}, "
                         f"got {len(q)}")
    trace: list[tuple[object, Frame]] = []
    kin = walk_chain(arm, FloatBackend(), q, [0.0] * len(q), trace)
    assert kin.end_effector is not None
    frames = [(element, *_array(frame)) for element, frame in trace]
    return _assemble(arm, np.array(q), frames, _array(kin.end_effector)[1])


def arm_frames_many(arm: Arm, qs: np.ndarray) -> list[ArmFrames]:
    """:func:`arm_frames` at each row of ``qs`` (k, n) [rad, m]: one walk of every row at once
    (:class:`ArrayBackend`), the same frames as k walks."""
    qs = np.asarray(qs, dtype=float)
    if qs.ndim != 2 or qs.shape[1] != len(arm.coordinates):
        raise ValueError(f"expected rows of {len(arm.coordinates)} coordinates "
                         f"{arm.coordinates}, got shape {qs.shape}")
    k = qs.shape[0]
    if k == 0:
        return []
    trace: list[tuple[object, Frame]] = []
    columns = [qs[:, i].copy() for i in range(qs.shape[1])]
    kin = walk_chain(arm, ArrayBackend(), columns, [0.0] * qs.shape[1], trace)
    assert kin.end_effector is not None
    stacked = [(element, *_stacked(frame, k)) for element, frame in trace]
    ends = _stacked(kin.end_effector, k)[1]
    return [_assemble(arm, qs[i], [(el, R[i], p[i]) for el, R, p in stacked], ends[i])
            for i in range(k)]


def _stacked(frame: Frame, k: int) -> tuple[np.ndarray, np.ndarray]:
    """A frame of the array walk as ``R`` (k, 3, 3) and ``p`` (k, 3): every entry, an array or
    a constant, broadcast over the k configurations."""
    R = np.array([[np.broadcast_to(np.asarray(x, dtype=float), (k,)) for x in row]
                  for row in frame.R])
    p = np.array([np.broadcast_to(np.asarray(x, dtype=float), (k,)) for x in frame.p])
    return np.moveaxis(R, -1, 0), np.moveaxis(p, -1, 0)


def _assemble(arm: Arm, q: np.ndarray, frames: list[tuple[object, np.ndarray, np.ndarray]],
              end_effector: np.ndarray) -> ArmFrames:
    """The :class:`ArmFrames` at ``q`` (n,) from the traced frames (element, ``R`` (3, 3),
    ``p`` (3,)) past the base and every element, and the end-effector position (3,)."""
    index = {name: i for i, name in enumerate(arm.coordinates)}
    base_R, base_p = frames[0][1], frames[0][2]
    before = (base_R, base_p)
    out = []
    for element, R, p in frames[1:]:
        if isinstance(element, Joint):
            out.append(ElementFrame("joint", element.name, *before, R, p,
                                    axis=R @ np.asarray(element.axis, dtype=float),
                                    prismatic=element.is_prismatic))
        elif isinstance(element, Offset):
            out.append(ElementFrame("offset", "offset", *before, R, p))
        elif isinstance(element, (RigidBody, PointMass)):
            kind = "body" if isinstance(element, RigidBody) else "point_mass"
            out.append(ElementFrame(kind, element.name, *before, R, p, mass=element.mass))
            continue  # a station: the chain goes on from the frame before it
        elif isinstance(element, ElasticLink):
            e = np.array([q[index[n]] for n in element.deflections])
            line, nodes = centre_line(element, *before, e)
            out.append(ElementFrame("elastic", element.name, *before, R, p,
                                    mass=element.tip_mass, centre=line, nodes=nodes))
        before = (R, p)
    return ArmFrames(q=np.array(q, dtype=float), base_R=base_R, base_p=base_p,
                     elements=tuple(out), end_effector=np.array(end_effector, dtype=float))


__all__ = ["ArrayBackend", "ArmFrames", "ElementFrame", "FloatBackend", "arm_frames",
           "arm_frames_many", "centre_line"]
