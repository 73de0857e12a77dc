"""Which side of the constraint surface the arm lives on.

The sign convention of :mod:`modelgen.analysis.constraint` puts the arm on the side ``phi < 0``: the
contact force ``-lambda grad phi`` then pushes the hand back out of the environment. A
constraint written with the other sign (``"z"`` for a table below the hand instead of ``"-z"``)
parses, decomposes and emits code whose force term pulls the hand into the surface, so it is
refused here. The side is decided from the arm itself, at the nominal posture with the
deflections zero: the base lies on the free side (the environment cannot hold the arm's
mounting); when the base is on the surface, the station of the arm farthest
from the surface decides. Points near the hand may lie slightly across a plane when the tool
meets it at an angle, so they do not decide.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ..errors import ConstraintError, ModelgenError
from ..model.settings import Plane, TaskConstraintError
from .constraint import Constraint

if TYPE_CHECKING:  # pragma: no cover
    from ..model.numeric import Model

#: A point closer to the surface than this [m] (|phi| / |grad phi|) counts as on it.
ON_SURFACE = 1e-6


@dataclass(frozen=True)
class ArmPoint:
    """A point of the arm at a posture: ``label`` (e.g. ``"base"``, ``"joint theta2"``,
    ``"station link3"``) and its base-frame ``position`` (3,) [m]."""

    label: str
    position: tuple[float, float, float]


def arm_points(model: Model, theta: Sequence[float]) -> list[ArmPoint]:
    """The base and every station (elastic-link tips, point masses) of ``model`` at joint
    angles ``theta`` (n_joints,) [rad] with the deflections zero, in chain order; positions
    in the base frame [m] (the model's own kinematics)."""
    q = np.concatenate([np.asarray(theta, dtype=float),
                        np.zeros(model.n - model.n_joints)])
    out = [ArmPoint("base", tuple(float(v) for v in model.arm.base_translation))]
    for name, position in model.station_positions(q).items():
        out.append(ArmPoint(f"station {name}", tuple(float(v) for v in position)))
    return out  # type: ignore[arg-type]


def _distance(constraint: Constraint, p: np.ndarray, t: float) -> float:
    """Signed distance estimate phi / |grad phi| [m] (phi itself where grad phi vanishes)."""
    phi = constraint.value(p, t)
    grad = float(np.linalg.norm(constraint.gradient(p, t)))
    return phi / grad if grad > 1e-12 else phi


def _fmt(values: Sequence[float]) -> str:
    return "[" + ", ".join(f"{float(v):.6g}" for v in values) + "]"


def corrected(constraint: Constraint, plane: Plane | None = None) -> str:
    """What to write instead of a constraint with the wrong sign (quoted): the negated
    expression (``'-z - 0.3'`` for ``z + 0.3``), or for a task given as a ``plane:`` the
    negated normal and offset."""
    if plane is not None:
        normal = [0.0 - float(v) for v in plane.normal]  # 0.0 - 0.0 is +0.0
        return f"'plane: {{normal: {_fmt(normal)}, offset: {0.0 - plane.offset:.6g}}}'"
    negated = str(-constraint.expr)
    try:
        same = len(negated) <= 2 * len(constraint.expression) + 10 \
            and Constraint(negated).expr + constraint.expr == 0  # structurally: no expand
    except ModelgenError:
        same = False
    return f"'{negated}'" if same else f"'-({constraint.expression})'"


def check_side(model: Model, constraint: Constraint, theta: Sequence[float], *, t: float = 0.0,
               task_field: str | None = None) -> None:
    """Refuse a constraint that puts the arm of ``model`` on the side ``phi > 0``.

    ``theta`` (n_joints,) [rad] is the nominal posture (ideally with the end-effector on the
    surface). Raises :class:`ConstraintError` (a
    :class:`~modelgen.analysis.constraint.TaskConstraintError` naming ``task_field``, e.g.
    ``task.constraint``, when the constraint comes from the arm file) when the arm is on the
    side ``phi > 0``, with the expression to write instead, or when the side cannot be decided
    (the base and every station on the surface)."""
    arm = model.arm
    points = arm_points(model, theta)  # the end-effector lies on the surface itself
    seen: set[tuple[float, ...]] = set()
    off: list[tuple[ArmPoint, float]] = []
    undefined: list[ArmPoint] = []
    for point in points:
        key = tuple(round(v, 12) for v in point.position)
        if key in seen:
            continue
        seen.add(key)
        d = _distance(constraint, np.asarray(point.position), t)
        if not math.isfinite(d):
            undefined.append(point)
            continue
        if abs(d) > ON_SURFACE:
            off.append((point, d))

    def fail(problem: str) -> ConstraintError:
        if task_field is not None:
            return TaskConstraintError(problem, source=arm.source, field=task_field)
        return ConstraintError(problem)

    where = f"constraint {constraint.expression!r}"
    if not off and undefined:
        raise fail(f"{where}: the side the arm lives on cannot be decided: phi is not finite "
                   f"at the arm's {undefined[0].label} ({_fmt(undefined[0].position)} m) at the "
                   "nominal posture")
    if not off:
        raise fail(f"{where}: the side the arm lives on cannot be decided: at the nominal "
                   "posture the base and every station of the arm lie on the "
                   "surface phi = 0. The arm must lie on the side phi < 0 of a surface its "
                   "end-effector reaches.")
    base = next(((p, d) for p, d in off if p.label == "base"), None)
    point, d = base if base is not None else max(off, key=lambda pd: abs(pd[1]))
    if d > 0:
        plane = arm.task.plane if task_field is not None else None
        raise fail(f"{where} has the wrong sign: the arm must live on the side phi < 0, but "
                   f"its {point.label} at {_fmt(point.position)} m is at phi = "
                   f"{constraint.value(np.asarray(point.position), t):.6g} > 0 (the contact "
                   "force would pull the hand into the surface). Write "
                   f"{corrected(constraint, plane)} instead.")
