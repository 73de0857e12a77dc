"""The operating point of the sampled loop: its fixed point under the experiment's references
at its end, and the contact and friction regime there in words (see
:mod:`modelgen.sim.linearize`)."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
from scipy import optimize

from ..control import ControllerState, ReferenceController
from ..model.numeric import Model
from ..pipeline import Pipeline
from .equilibrium import static_residual
from .experiment_data import Experiment
from .experiments import initial_state
from .linear_controller import (
    complement,
    controller_jacobians,
    controller_state_names,
    observable_basis,
)
from .linear_plant import check_drive
from .linearization import LinearizationError, OperatingPoint
from .plant_model import SensorMap, sensed_indices
from .wall import Wall

#: The fixed point's residual must fall below this (scaled: torques [N m], deflection rows
#: divided by their stiffness [m], integrator rates [per s]).
FIXED_POINT_TOLERANCE = 1e-8


def _split_state(z: np.ndarray) -> ControllerState:
    return ControllerState(np.array(z[:3], dtype=float), float(z[3]),
                           np.array(z[4:], dtype=float), False)


def operating_point(pipe: Pipeline, law: Any, experiment: Experiment, *,
                    guess: Any = None, plant: tuple[Model, SensorMap] | None = None
                    ) -> OperatingPoint:
    """The loop's fixed point under the references at ``t = experiment.duration`` (see
    :mod:`modelgen.sim.linearize`), from ``guess`` (q (n,)) or the experiment's initial
    posture; on ``plant`` (another model, which the law senses through its map) when given.
    Raises :class:`LinearizationError` when none is found or the controller saturates
    there."""
    model, wall = (pipe.model if plant is None else plant[0]), experiment.wall
    if law.constraint.is_rheonomous:
        raise LinearizationError("task.constraint: a moving constraint (it depends on t) has "
                                 "no fixed point to linearize about")
    check_drive(experiment.drive)
    nj, n = model.n_joints, model.n
    state0 = initial_state(model, experiment)
    q0 = state0.q if guess is None else np.asarray(guess, dtype=float).reshape(n)
    reference = experiment.reference.resolve(model.end_effector_position(state0.q))
    t_end = float(experiment.duration)
    p_d, f_d = reference.p_d(t_end), float(reference.f_d(t_end))
    r = np.r_[p_d, f_d]
    servo = experiment.drive.gain_vector(model)
    names = controller_state_names(law)
    nz = len(names)
    controller = ReferenceController(law)

    joints, deflections, order = sensed_indices(nj, n, None if plant is None else plant[1])

    def sense(q: np.ndarray) -> tuple[np.ndarray, float]:
        p = model.end_effector_position(q)
        return p, (wall.normal_force(p) if wall is not None else 0.0)

    def y_of(q: np.ndarray) -> np.ndarray:
        return np.r_[q[:nj][joints], q[nj:][deflections], sense(q)[1]]

    jac0 = controller_jacobians(law, y_of(q0), np.zeros(nz), r, t_end)
    V, _, _ = observable_basis(jac0.Dz_z, jac0.Du_z, names)
    W = complement(V, nz)
    K = np.diag(model.stiffness_matrix(q0))
    scale = np.ones(n)
    scale[nj:] = np.where(K[nj:] > 0, 1.0 / np.maximum(K[nj:], 1e-300), 1.0)
    period = law.gains.period

    def step(q: np.ndarray, z: np.ndarray) -> tuple[Any, ControllerState]:
        _, f_n = sense(q)
        return controller.compute(_split_state(z), t_end, q[:nj][joints], q[nj:][deflections],
                                  f_n, p_d, f_d)

    def residual(v: np.ndarray) -> np.ndarray:
        q, z = v[:n], v[n:]
        result, nxt = step(q, z)
        torque = servo * np.asarray(result.theta_dot_com, dtype=float)[order]
        res = static_residual(model, wall, q, lambda _q: torque) * scale
        z_next = np.r_[nxt.I_p, nxt.I_f, nxt.I_e]
        return np.r_[res, V @ (z_next - z) / period, W @ z]

    v, res, message = _solve(residual, np.r_[q0, np.zeros(nz)])
    if res > FIXED_POINT_TOLERANCE:
        raise LinearizationError(f"experiments.{experiment.name}: no fixed point of the loop "
                                 f"near the {'guess' if guess is not None else 'initial posture'}"
                                 f" ({message}; residual {res:.3g})")
    q, z = v[:n], v[n:]
    result, _ = step(q, z)
    if result.status < 0:
        raise LinearizationError(f"experiments.{experiment.name}: the controller refuses the "
                                 f"fixed point (status {result.status})")
    u = np.asarray(result.theta_dot_com, dtype=float)
    limit = np.asarray(law.gains.theta_dot_limit, dtype=float)
    u, saturated = u[order], bool(np.any(np.abs(u) >= limit))
    if saturated:
        raise LinearizationError(f"experiments.{experiment.name}: the command saturates at "
                                 "the fixed point (theta_dot_limit); the loop is not linear "
                                 "there")
    p, f_n = sense(q)
    return OperatingPoint(q=q, z=z, u=u, p=p, f_n=f_n, p_d=p_d, f_d=f_d, t=t_end,
                          residual=res, regime=_regime(wall, f_n))


def _solve(residual: Callable[[np.ndarray], np.ndarray], start: np.ndarray
           ) -> tuple[np.ndarray, float, str]:
    """A root of ``residual`` from ``start``: the best point found, the norm of its residual
    and the solver's last message (in one line)."""
    v, res, message = start, math.inf, ""
    # hybr first; Levenberg-Marquardt where hybr stalls (a family of fixed points makes the
    # equations' Jacobian singular)
    for method in ("hybr", "lm"):
        sol = optimize.root(residual, v if math.isfinite(res) else start.copy(),
                            method=method, tol=1e-12)
        if np.all(np.isfinite(sol.x)):
            trial = float(np.linalg.norm(residual(sol.x)))
            if trial < res:
                v, res = sol.x, trial
        message = " ".join(str(sol.message).split())
        if res <= FIXED_POINT_TOLERANCE:
            break
    return v, res, message


def _regime(wall: Wall | None, f_n: float) -> str:
    if wall is None:
        return "no wall"
    if f_n <= 0.0:
        return "off the wall: the wall does not enter the linear plant"
    text = f"in contact: f_n = {f_n:.4g} N, the wall's spring k_e = {wall.stiffness:g} N/m"
    if wall.friction > 0:
        damper = wall.friction * f_n / wall.friction_band
        text += (f"; friction in its linear band (at rest v_t = 0 < {wall.friction_band:g} "
                 f"m/s): a tangential damper mu f_n / v_b = {damper:.4g} N s/m")
    return text


__all__ = ["FIXED_POINT_TOLERANCE", "operating_point"]
