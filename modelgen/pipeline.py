"""The pipeline from an arm file to its controller, one stage after another.

description -> derived model -> constraint and decomposition -> control law. The CLI and
``reproduce`` use this; each stage is also a public function of its own module.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .analysis.constraint import Constraint
from .analysis.decompose import decompose
from .analysis.decomposition import Decomposition
from .control import ControlLaw, build_control_law
from .model.arm import Arm, load_arm
from .model.derive import derive
from .model.numeric import Model


@dataclass(frozen=True, eq=False)
class Pipeline:
    """The results of every stage for one arm."""

    arm: Arm
    model: Model
    constraint: Constraint
    decomposition: Decomposition
    law: ControlLaw


def task_constraint(arm: Arm, constraint: Constraint | str | None = None) -> Constraint:
    """The constraint of ``arm``'s task: ``constraint`` when given (an expression is parsed),
    else the arm file's (:meth:`Constraint.from_task`, raising
    :class:`~modelgen.model.settings.TaskConstraintError` when the task names none). A given
    expression that is the task's is the task's (its errors name the arm file's field)."""
    given = constraint.expression if isinstance(constraint, Constraint) else constraint
    if given is None or given == arm.task.expression:
        return Constraint.from_task(arm.task)
    return constraint if isinstance(constraint, Constraint) else Constraint(constraint)


def build_pipeline(arm: Arm | str | Path, *, constraint: Constraint | str | None = None,
                   overrides: Mapping[str, Any] | None = None) -> Pipeline:
    """Load (if a path), derive, decompose and build the control law of ``arm``.

    ``constraint`` defaults to the arm file's task (:func:`task_constraint`); the
    decomposition takes the task's nominal posture and options (``arm.task``), the law the
    arm's controller settings (``arm.controller``) with ``overrides`` on top (e.g.
    ``{"K_v": 32}``, validated like the arm file's ``controller:``). The arm's task and
    controller settings were validated when it was loaded."""
    if not isinstance(arm, Arm):
        arm = load_arm(arm)
    model = derive(arm)
    constraint = task_constraint(arm, constraint)
    dec = decompose(model, constraint, nominal=arm.task.nominal,
                    options=arm.task.decomposition)
    law = build_control_law(model, constraint, dec, settings=arm.controller, overrides=overrides)
    return Pipeline(arm, model, constraint, dec, law)
