"""The deflection modes of an arm at its task's posture, as ``modelgen modes`` reports them.

:func:`modes_report` chains the stages: the arm in the elastic field asked for, its derived
model, the task's constraint and decomposition (for the nominal posture on the constraint and
the path of the plot; never the control law: the modes need only the servo gains), the static
deflections under gravity at the posture, and the modes with the joints locked and with the
velocity servo in the loop, of the free arm or against the task's wall
(:func:`modelgen.analysis.modes.deflection_modes`). :class:`ModesReport` holds every stage's
result, prints as the command does and draws the modes along the path on the constraint.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..model.arm import Arm, load_arm
from ..model.derive import derive
from ..model.fields import arm_with_field
from ..model.numeric import Model
from .constraint import Constraint
from .decompose import decompose
from .decomposition import Decomposition
from .modes import Modes, ModesError, deflection_modes, servo_gains, torsion_note
from .modes_path import modes_along
from .statics import static_deflection

#: The title of the free arm's tables.
FREE_ARM = "of the free arm (touching nothing)"


@dataclass(frozen=True, eq=False)
class ModesReport:
    """The modes of one arm at one posture (:func:`modes_report`).

    Attributes
    ----------
    arm : Arm
        The arm, in the elastic field asked for.
    model : Model
        Its derived model.
    q : numpy.ndarray, shape (n,)
        The posture [rad] with the deflections static under gravity [m, rad].
    field : str or None
        The elastic field asked for (None: the arm file's).
    constraint : Constraint or None
        The task's constraint (None: the arm has no task constraint).
    decomposition : Decomposition or None
        The task's decomposition (its nominal posture on the constraint, its path).
    wall_stiffness : float or None
        The wall's normal stiffness [N/m] when the modes are against it; None: the free arm.
    servo : numpy.ndarray or None, shape (n_joints,)
        The controller's velocity gains ``Lambda`` [N m s/rad]; None without a controller.
    locked : Modes
        The modes with the joints locked.
    servoed : Modes or None
        The modes with the velocity servo in the loop (None without a controller).
    note : str or None
        :func:`~modelgen.analysis.modes.torsion_note` of the arm.
    """

    arm: Arm
    model: Model
    q: np.ndarray
    field: str | None
    constraint: Constraint | None
    decomposition: Decomposition | None
    wall_stiffness: float | None
    servo: np.ndarray | None
    locked: Modes
    servoed: Modes | None
    note: str | None

    @property
    def where(self) -> str:
        """Whose modes the tables are: the free arm's or against the wall."""
        if self.wall_stiffness is None or self.constraint is None:
            return FREE_ARM
        return (f"against the wall phi = {self.constraint.canonical} "
                f"(k_w = {self.wall_stiffness:g} N/m, contact kept, no friction)")

    def posture_line(self) -> str:
        """The posture [deg], the deflections and the elastic field, on one line."""
        nj = self.model.n_joints
        angles = ", ".join(f"{n} {np.degrees(v):.2f}" for n, v in
                           zip(self.model.joint_names, self.q[:nj], strict=True))
        field = self.field or "as in the file"
        return (f"posture ({angles} deg), deflections static under gravity; elastic field "
                f"{field}")

    def text(self) -> str:
        """What ``modelgen modes`` prints: the posture, the table with the joints locked and
        the one with the servo in the loop (or why there is none), and the torsion note."""
        servoed = (self.servoed.table(self.where) if self.servoed is not None else
                   "no controller: section, so no servo gains: the modes with the servo in "
                   "the loop are not computed")
        lines = [self.posture_line(), self.locked.table(self.where), "", servoed]
        if self.note is not None:
            lines.append(self.note)
        return "\n".join(lines)

    def plot(self, path: str | Path, *, force: bool = False) -> Path:
        """The free arm's modes along the decomposition's path on the constraint, numbered
        as the tables number them at the path's configuration nearest :attr:`q`; returns the
        file written. Raises :class:`~modelgen.analysis.modes.ModesError` without a task."""
        dec = self.decomposition
        if dec is None:
            raise ModesError("the plot of the modes along the constraint needs the task's "
                             f"constraint; {self.arm.name} has no task constraint")
        path_q = np.asarray(dec.path_q, dtype=float)
        nj = self.model.n_joints
        start = int(np.argmin(np.linalg.norm(path_q[:, :nj] - self.q[:nj], axis=1)))
        along = modes_along(self.model, path_q, servo=self.servo, s=dec.path_s,
                            s_label=dec.path_label, start=start)
        return along.plot(path, force=force)


def _posture(model: Model, start: np.ndarray, posture: Mapping[str, float] | None
             ) -> np.ndarray:
    """``start`` (n_joints,) [rad] with the joints ``posture`` names at their angles [rad]."""
    if posture is None:
        return start
    unknown = [n for n in posture if n not in model.joint_names]
    if unknown:
        raise ModesError(f"posture: unknown joint(s) {', '.join(map(str, unknown))}; the "
                         f"arm's joints are {', '.join(model.joint_names)}")
    return np.array([float(posture.get(n, t)) for n, t in
                     zip(model.joint_names, start, strict=True)])


def modes_report(arm: Arm | str | Path, *, posture: Mapping[str, float] | None = None,
                 field: str | None = None, contact: float | None = None) -> ModesReport:
    """The deflection modes of ``arm`` (an :class:`~modelgen.model.arm.Arm` or its file) at a
    posture, with the joints locked and with its controller's velocity servo in the loop.

    Parameters
    ----------
    arm : Arm or path
    posture : mapping joint name -> angle [rad], optional
        Joint angles over the default posture: the task's nominal posture brought onto the
        constraint (the decomposition's), or without a task constraint the task section's
        nominal posture (joints it does not name at 0).
    field : str, optional
        The elastic field of every link (one of :data:`modelgen.model.fields.FIELDS`;
        default: the arm file's).
    contact : float, optional
        The modes against the task's wall of this normal stiffness [N/m] (contact kept, no
        friction) instead of the free arm's.

    Raises
    ------
    ModesError
        ``contact`` without a task constraint, a posture naming an unknown joint, bad gains.
    ConstraintError, ArmError
        From the decomposition (the task's constraint out of reach, the wrong side).
    """
    if not isinstance(arm, Arm):
        arm = load_arm(arm)
    if field is not None:
        arm = arm_with_field(arm, field)
    model = derive(arm)
    constraint = dec = None
    if arm.task.expression is not None:
        constraint = Constraint.from_task(arm.task, arm.source)
        dec = decompose(model, constraint, nominal=arm.task.nominal,
                        options=arm.task.decomposition)
        start = np.array(dec.nominal, dtype=float)[:model.n_joints]
    else:
        if contact is not None:
            raise ModesError(f"contact: needs the task's constraint (the wall); {arm.name} "
                             "has no task constraint")
        start = np.array([arm.task.nominal.get(n, 0.0) for n in model.joint_names])
    theta = _posture(model, start, posture)
    q = np.concatenate([theta, static_deflection(model, theta)])
    servo = servo_gains(model, settings=arm.controller) if arm.controller is not None else None
    wall: Any = None if contact is None else (constraint, contact)
    locked = deflection_modes(model, q, contact=wall)
    servoed = (None if servo is None else
               deflection_modes(model, q, servo=servo, contact=wall))
    return ModesReport(arm=arm, model=model, q=q, field=field, constraint=constraint,
                       decomposition=dec, wall_stiffness=contact, servo=servo, locked=locked,
                       servoed=servoed, note=torsion_note(arm))
