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


def build_pipeline(arm: Arm | str | Path, *, constraint: Constraint | str | None = None,
                   overrides: Mapping[str, Any] | None = None) -> Pipeline:
    """Load (if a path), derive, decompose and build the control law of ``arm``.

    ``constraint`` defaults to the arm file's task (``arm.task``); ``overrides`` change
    controller settings (e.g. ``{"K_v": 32}``, validated like the arm file's ``controller:``).
    The arm's task and controller settings were validated when it was loaded."""
    if not isinstance(arm, Arm):
        arm = load_arm(arm)
    model = derive(arm)
    if constraint is None:
        constraint = Constraint.from_task(arm.task)
    elif isinstance(constraint, str):
        constraint = Constraint(constraint)
    dec = decompose(model, constraint)
    law = build_control_law(model, constraint, dec, settings=arm.controller, overrides=overrides)
    return Pipeline(arm, model, constraint, dec, law)
