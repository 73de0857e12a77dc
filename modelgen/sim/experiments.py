"""Experiments as data: the wall, the drives, the initial posture, the reference and the gain
overrides of a closed-loop run, read from YAML (``arms/adam-experiments.yaml`` holds ADAM's
three experiments of the paper's Sec. 6, Figs. 5-7).

The file format is documented in ``docs/experiments-format.md`` (every key, unit and default):
a ``defaults`` mapping merged under every entry of ``experiments`` (mappings merge key by key;
numbers and lists replace), and an optional ``arm`` (a path relative to the file). Everything
is validated when loaded: an unknown key, a missing field or a bad number raises
:class:`~modelgen.errors.ExperimentError` naming the file, the field path and the problem.

The wall's plane is the task's constraint (the ``task.constraint`` of the arm file, or the
constraint given to :func:`load_experiments`); a wall that restates ``normal`` and ``offset``
must describe the same plane and side. Numbers must be finite and in range (durations at most
:data:`MAX_PERIODS` periods, stiffness at most :data:`MAX_STIFFNESS`).

Time ``t = 0`` is an experiment's start event; a ``settle`` phase of that many seconds runs
before it (samples at negative times) under the reference's values for ``t < 0``.
"""

from __future__ import annotations

import logging

import numpy as np

from ..errors import ExperimentError
from ..model.numeric import Model
from .equilibrium import static_deflections, touching_posture
from .experiment_data import (
    Experiment,
)
from .plant import Plant
from .plant_library import DEFAULT_ATOL, DEFAULT_RTOL
from .simulate import Controller, SimulationResult, State, simulate

log = logging.getLogger(__name__)


def initial_state(model: Model, experiment: Experiment) -> State:
    """The experiment's initial state (at rest): the posture, the deflections (static under
    gravity unless given) and, with ``touch``, the joints corrected by the least-norm change
    that touches the wall with zero force (:func:`modelgen.sim.simulate.touching_posture`,
    the given deflections held; a wall out of reach raises
    :class:`~modelgen.analysis.statics.TouchingPostureError`)."""
    experiment.check(model)
    slides = [j for j in model.arm.prismatic_joint_names if j in dict(experiment.initial.joints)]
    if experiment.initial.in_degrees and slides:
        raise ExperimentError(f"{slides[0]} is a prismatic joint (m): give it in "
                              "initial.joints", source=experiment.source,
                              field=f"experiments.{experiment.name}.initial.joints_deg."
                                    f"{slides[0]}")
    given = dict(experiment.initial.joints)
    theta = np.array([given[j] for j in model.joint_names])
    e = None
    if experiment.initial.deflections is not None:
        values = dict(experiment.initial.deflections)
        e = np.array([values[d] for d in model.deflection_names])
    if experiment.initial.touch:
        return State.at_rest(touching_posture(model, experiment.wall, theta, deflections=e))
    if e is None:
        e = static_deflections(model, theta)
    return State.at_rest(np.concatenate([theta, e]))


def run_experiment(model: Model, controller: Controller, experiment: Experiment, *,
                   rtol: float = DEFAULT_RTOL, atol: float = DEFAULT_ATOL,
                   max_step: float | None = None, plant: Plant | None = None
                   ) -> SimulationResult:
    """Run ``experiment`` on ``model`` with ``controller`` (built by the caller with the
    experiment's :attr:`Experiment.gain_overrides`): from ``-settle`` to ``duration`` [s], the
    reference's origin at the initial end-effector position. Returns the full result
    (negative times are the settle phase)."""
    state = initial_state(model, experiment)
    reference = experiment.reference.resolve(model.end_effector_position(state.q))
    return simulate(model, controller, wall=experiment.wall, drive=experiment.drive,
                    duration=experiment.duration, period=experiment.period,
                    reference=reference, initial_state=state, start_time=-experiment.settle,
                    rtol=rtol, atol=atol, output_substeps=experiment.output_substeps,
                    max_step=max_step, plant=plant, sensing_delay=experiment.sensing_delay)


__all__ = ["initial_state", "run_experiment"]
