"""The scene of ``modelgen view`` as plain data (:class:`Scene`), independent of any plotting
library: the arm at its posture undeformed and with its static deflection (magnified by a
stated factor), the task's constraint surface and the side the arm lives on, gravity, and
animations (modes, a replayed run) as one :class:`~modelgen.viewer.pose.Pose` per frame.

Sizes are relative to the arm's ``reach`` (the largest distance of a drawn point from the
base at the posture): magnified deflections and mode shapes move a point by at most
:data:`SHOWN_FRACTION` of it, arrows are fractions of it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..analysis.constraint import Constraint
from ..model.arm import Arm
from .pose import Pose, largest_displacement, magnified, nice_factor, pose_at, poses_at

#: The largest displacement a magnified deflection or a mode shape shows, per unit reach.
SHOWN_FRACTION = 0.08
#: Frames per period of a mode's animation.
MODE_FRAMES = 24
#: The side of the drawn patch of a plane constraint, per unit reach; grid points per side of
#: the box a curved constraint is sampled on.
WALL_SIZE = 1.2
WALL_GRID = 24


@dataclass(frozen=True)
class Arrow:
    """An arrow from ``origin`` (3,) [m] along ``vector`` (3,) [m], with its ``label``."""

    origin: np.ndarray
    vector: np.ndarray
    label: str


@dataclass(frozen=True)
class WallSurface:
    """The task's constraint surface phi(p) = 0 (at t = 0): a plane as the ``corners`` (4, 3)
    [m] of a patch, or a curved surface as phi sampled on a grid (``grid`` (3, g) [m]: the x,
    y and z of the grid lines; ``values`` (g, g, g), phi at each point); ``side`` the arrow
    into the side the arm lives on (phi < 0) from the surface's point nearest the
    end-effector; ``label`` the expression."""

    label: str
    side: Arrow
    corners: np.ndarray | None = None
    grid: np.ndarray | None = None
    values: np.ndarray | None = None


@dataclass(frozen=True)
class Animation:
    """Frames of the arm: ``name`` (short, unique), ``label`` (what it shows: frequency,
    field, posture, magnification), ``times`` (k,) [s] (a mode: the time within one period),
    ``poses`` one per frame, ``end_effector`` (k, 3) [m] the end-effector at the unmagnified
    configuration of each frame (a run: its path), ``force`` the contact force arrows and
    ``desired`` (k, 3) [m] the desired position, for a run."""

    name: str
    label: str
    times: np.ndarray
    poses: tuple[Pose, ...]
    end_effector: np.ndarray
    force: tuple[Arrow, ...] | None = None
    desired: np.ndarray | None = None


@dataclass(frozen=True)
class Scene:
    """Everything ``modelgen view`` draws (module docstring). ``undeformed`` is the arm at the
    posture with the deflections zero, ``static`` with its static deflections times
    ``static_factor`` (``static_label`` says so), ``reach`` [m] the size scale;
    ``show_frames``: draw the frames of ``static`` (base, joints, elastic-link tips)."""

    title: str
    posture_label: str
    reach: float
    undeformed: Pose
    static: Pose
    static_factor: float
    static_label: str
    wall: WallSurface | None
    gravity: Arrow | None
    animations: tuple[Animation, ...] = ()
    show_frames: bool = False

    def summary(self) -> dict[str, object]:
        """Counts of what is drawn, for a page to carry and a test to check."""
        links = self.static.links
        return {"title": self.title,
                "links": sum(1 for line in links if not line.name.endswith("(rigid part)")),
                "elastic_links": sum(1 for line in links if line.kind == "elastic"),
                "joints": len(self.static.joints), "masses": len(self.static.masses),
                "beam_nodes": int(self.static.nodes.shape[0]), "wall": self.wall is not None,
                "animations": [a.name for a in self.animations],
                "frames": [len(a.poses) for a in self.animations]}


def reach_of(pose: Pose, base: np.ndarray) -> float:
    """The largest distance [m] of a drawn point of ``pose`` from ``base`` (at least 0.1 m)."""
    return max(0.1, float(np.max(np.linalg.norm(pose.points() - base, axis=1))))


def magnification(arm: Arm, q: np.ndarray, reach: float) -> tuple[float, float]:
    """The stated factor for the deflections of ``q`` (a :func:`nice_factor`, so that they
    move a drawn point by at most :data:`SHOWN_FRACTION` of ``reach``) and the largest true
    displacement [m] they cause."""
    rigid = pose_at(arm, magnified(arm, q, 0.0))
    moved = largest_displacement(rigid, pose_at(arm, q))
    if moved <= 1e-12:
        return 1.0, moved
    return nice_factor(SHOWN_FRACTION * reach / moved), moved


def wall_of(constraint: Constraint, near: np.ndarray, reach: float, box: np.ndarray) -> WallSurface:
    """The :class:`WallSurface` of ``constraint`` near the point ``near`` (3,) [m] (the
    end-effector); ``box`` (2, 3) [m] the corners of the region a curved surface is sampled
    in."""
    grad = np.asarray(constraint.gradient(near, 0.0), dtype=float)
    norm = float(np.linalg.norm(grad))
    phi = float(constraint.value(near, 0.0))
    normal = grad / norm if norm > 1e-12 else np.array([0.0, 0.0, 1.0])
    foot = near - phi / norm * normal if norm > 1e-12 else near
    side = Arrow(foot, -0.15 * reach * normal, "the arm's side (phi < 0)")
    label = f"phi = {constraint.canonical} = 0" + (" at t = 0" if constraint.is_rheonomous
                                                   else "")
    if constraint.is_linear:
        u = np.cross(normal, [1.0, 0.0, 0.0])
        if np.linalg.norm(u) < 0.5:
            u = np.cross(normal, [0.0, 1.0, 0.0])
        u /= np.linalg.norm(u)
        v = np.cross(normal, u)
        h = 0.5 * WALL_SIZE * reach
        corners = np.array([foot + h * (a * u + b * v)
                            for a, b in ((-1, -1), (1, -1), (1, 1), (-1, 1))])
        return WallSurface(label, side, corners=corners)
    grid = np.array([np.linspace(box[0, i], box[1, i], WALL_GRID) for i in range(3)])
    X, Y, Z = np.meshgrid(*grid, indexing="ij")
    points = np.column_stack([X.ravel(), Y.ravel(), Z.ravel()])
    values = np.array([float(constraint.value(p, 0.0)) for p in points])
    return WallSurface(label, side, grid=grid, values=values.reshape(X.shape))


def gravity_arrow(arm: Arm, base: np.ndarray, reach: float) -> Arrow | None:
    """Gravity's direction as an arrow beside the base (None without gravity)."""
    g = np.asarray(arm.gravity, dtype=float)
    size = float(np.linalg.norm(g))
    if size == 0.0:
        return None
    return Arrow(base + 0.25 * reach * np.array([0.0, 0.0, 1.0]), 0.2 * reach * g / size,
                 f"gravity {size:.4g} m/s^2")


def build_scene(arm: Arm, q: Sequence[float], *, constraint: Constraint | None,
                title: str, posture_label: str) -> Scene:
    """The scene of ``arm`` at the configuration ``q`` (n,) [rad, m] (its deflections static,
    as :func:`modelgen.static_deflection` gives them), with the task's ``constraint``."""
    q = np.asarray(q, dtype=float)
    undeformed = pose_at(arm, magnified(arm, q, 0.0))
    base = undeformed.frames[0][1]
    reach = reach_of(undeformed, base)
    factor, moved = magnification(arm, q, reach)
    static = pose_at(arm, magnified(arm, q, factor))
    label = (f"static deflection under gravity x {factor:g} (largest true displacement "
             f"{1e3 * moved:.3g} mm)")
    wall = None
    if constraint is not None:
        points = undeformed.points()
        box = np.array([points.min(axis=0) - 0.2 * reach, points.max(axis=0) + 0.2 * reach])
        wall = wall_of(constraint, pose_at(arm, q).end_effector, reach, box)
    return Scene(title=title, posture_label=posture_label, reach=reach,
                 undeformed=undeformed, static=static, static_factor=factor,
                 static_label=label, wall=wall, gravity=gravity_arrow(arm, base, reach))


def mode_animation(arm: Arm, q: Sequence[float], shape: Sequence[complex], *, name: str,
                   label: str, frequency_hz: float, reach: float,
                   frames: int = MODE_FRAMES) -> Animation:
    """One period of the mode ``shape`` (n,) (complex: each component's phase) about ``q``
    (n,), ``frames`` frames; the amplitude makes the largest displacement of a drawn point
    :data:`SHOWN_FRACTION` of ``reach`` (a mode's amplitude is arbitrary; the label says
    so)."""
    q = np.asarray(q, dtype=float)
    shape = np.asarray(shape, dtype=complex)
    delta = 1e-4 / max(float(np.max(np.abs(shape))), 1e-300)
    moved = largest_displacement(pose_at(arm, q), pose_at(arm, q + delta * shape.real)) / delta
    amplitude = SHOWN_FRACTION * reach / moved if moved > 0.0 else 0.0
    period = 1.0 / frequency_hz if frequency_hz > 0.0 else 1.0
    phases = 2.0 * math.pi * np.arange(frames) / frames
    configurations = [q + amplitude * (shape * np.exp(1j * a)).real for a in phases]
    poses = tuple(poses_at(arm, np.array(configurations)))
    return Animation(name=name, label=label + f"; shape drawn {100 * SHOWN_FRACTION:g} % of "
                     "the reach at its largest (a mode's amplitude is arbitrary)",
                     times=phases / (2.0 * math.pi) * period, poses=poses,
                     end_effector=np.array([p.end_effector for p in poses]))


__all__ = ["Animation", "Arrow", "Scene", "WallSurface", "build_scene", "gravity_arrow",
           "magnification", "mode_animation", "reach_of", "wall_of"]
