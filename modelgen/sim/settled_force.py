"""The settled contact force of a run checked against an independent static equilibrium of the
plant under the control law at rest (what :func:`modelgen.sim.reproduce.reproduce` reports)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..control import ControllerState, ReferenceController
from ..model.numeric import Model
from ..pipeline import Pipeline
from .drive import DriveKind
from .equilibrium import static_equilibrium
from .experiment_data import Experiment
from .experiments import initial_state
from .plant_model import SensorMap, sensed_indices
from .plant_rhs import joint_parameters


@dataclass(frozen=True)
class SettledForce:
    """The settled contact force of a run against the static equilibrium of the plant under
    the control law's steady state (or f_d, when an integral term removes the error)."""

    simulated: float
    static: float
    how: str

    @property
    def relative_error(self) -> float:
        return abs(self.simulated - self.static) / max(abs(self.static), 1e-12)


def static_settled_force(pipe: Pipeline, experiment: Experiment,
                         plant: tuple[Model, SensorMap] | None = None) -> tuple[float, str]:
    """Solve the static equations of the plant (q_dot = 0) with the joint torques of the
    velocity servo driven by the control law at rest, ``tau = Lambda_servo theta_dot_com(q)``
    within the drives' effort limits, for the experiment's final references (the joints at
    rest: their viscous damping does nothing, and their Coulomb friction is left out, the
    joints' rest within its band not being unique). The plant is ``pipe``'s model, or
    ``plant`` (another model, which the law senses through its map: see
    :mod:`modelgen.sim.plant_model`).
    Returns (f_n [N], how it was obtained)."""
    law = pipe.law.with_overrides(experiment.resolved_gains(pipe.decomposition.free_deflections))
    g = law.gains
    end = experiment.duration
    model = pipe.model if plant is None else plant[0]
    state0 = initial_state(model, experiment)
    reference = experiment.reference.resolve(model.end_effector_position(state0.q))
    f_d, p_d = reference.f_d(end), reference.p_d(end)
    if g.K_fi > 0:
        return float(f_d), "f_d (the force integral K_fi removes the error)"
    if experiment.drive.kind is not DriveKind.VELOCITY_SERVO:
        return float(f_d), "f_d (an ideal servo integrates the force error)"
    controller = ReferenceController(law)
    nj = model.n_joints
    servo = experiment.drive.gain_vector(model)
    wall = experiment.wall
    zero = ControllerState(np.zeros(3), 0.0, np.zeros(len(law.free_deflection_index)))
    joints, deflections, order = sensed_indices(nj, model.n, None if plant is None else plant[1])
    limit = joint_parameters(model)[2 * nj:3 * nj]   # the drives' effort limits

    def joint_torques(q: np.ndarray) -> np.ndarray:
        f_n = wall.normal_force(model.end_effector_position(q))
        theta, e = q[:nj], q[nj:]
        step, _ = controller.compute(zero, end, theta[joints], e[deflections], f_n, p_d, f_d)
        return np.clip(servo * np.asarray(step.theta_dot_com, dtype=float)[order], -limit,
                       limit)

    try:
        eq = static_equilibrium(model, wall, state0.q[:nj], state0.q[nj:], joint_torques)
    except RuntimeError:
        # e.g. a redundant arm whose servo does not hold its self-motion against gravity:
        # the law then has no rest state near the start posture.
        return math.nan, ("none: no static equilibrium with tau = Lambda theta_dot_com(q) near "
                          "the initial posture")
    return float(eq.f_n), ("static equilibrium with tau = Lambda theta_dot_com(q)"
                           + ("" if plant is None else f" of the plant {model.arm.name}"))


__all__ = ["SettledForce", "static_settled_force"]
