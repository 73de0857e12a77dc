"""The sampled closed loop linearized about an experiment's operating point: is it stable?

The loop of :func:`modelgen.sim.simulate.simulate`: at every sample ``t_k`` the controller
reads ``y_k = [theta; e; f_n]`` and its state ``z_k`` (the integrators ``I_p`` (3), ``I_f``,
``I_e`` (m_f)), returns the command ``u_k`` and the next state; the command is held (zero-order
hold) while the plant ``xdot = f(x, u)``, ``x = [q; qd]`` (the velocity servo of Eq. 11 and
the wall in its rows), integrates one period ``T``. About a fixed point ``(x*, z*, u*)``::

    x_{k+1} = Phi x_k + Gamma u_k,     Phi = expm(A T),  Gamma = int_0^T expm(A s) ds B
    y_k     = C x_k                    (D = 0: the sensors read q only)
    u_k     = Dc y_k + Cc z_k + Dr r_k
    z_{k+1} = Bc y_k + Ac z_k + Br r_k,    r = [p_d; f_d]

with ``A, B, C`` the Jacobians of the plant's CasADi right-hand side and sensing
(:func:`modelgen.sim.plant_rhs.plant_equations`), ``Phi`` and ``Gamma`` from one exponential of the
augmented matrix ``[[A, B], [0, 0]] T``, and the controller's matrices the Jacobians of the
law's step on CasADi scalars (:mod:`modelgen.control.casadi_step`). The closed loop over
``[x; z]`` is ``[[Phi + Gamma Dc C, Gamma Cc], [Bc C, Ac]]``; it is stable when its spectral
radius is below 1, the margin being ``1 - radius``.

Integrators that cannot act (their gain zero: ``K_ti = 0``, ``K_fi = 0``, ``K_p = 0``, or the
component of ``I_p`` along the wall's normal, which the projection removes) are the controller
state that is unobservable in the command; each is an eigenvalue 1 that never reaches the
plant, so they are left out (named in
:attr:`~modelgen.sim.linearization.Linearization.inert_states`) and the verdict is that of
the loop they cannot touch.

The operating point (:func:`~modelgen.sim.fixed_point.operating_point`) is the fixed point of
the loop under the experiment's references at its end (``t = duration``; a ramp still under way
then is held at that value, so the point is a fixed point of the loop with the reference held):
the static equations of the plant, ``qd = 0`` and
``g + dV_e/dq - J^T F_wall = L Lambda u(q, z)``, with the command of the law at rest, and the
integrators that act at rest (their increment zero), solved by SciPy's ``hybr`` from the
experiment's initial posture (or a given guess, e.g. the end state of a run). The contact
there: the wall's penalty spring ``k_e`` while the end-effector presses (penetration > 0);
friction in the model's linear band: at rest the tangential speed is zero, below the band
``v_b``, where the smooth Coulomb law is ``F_f = -(mu f_n / v_b) v_t`` exactly, so the wall
acts as a tangential damper of ``mu f_n / v_b`` [N s/m] and holds no static tangential force.
(The model has no stiction: a stuck contact is this band's creep.) The linear loop is valid
while the tangential speed stays below ``v_b``; a transient above it meets less damping
(Coulomb's constant force), so the linear decay rates are those of the last, small
oscillations.

The drive must be the velocity servo (or free); the ideal servo's velocity jump at each
sample is not covered.

Modules: the result types and their files in :mod:`modelgen.sim.linearization`, the plant's
Jacobians and their discretization in :mod:`modelgen.sim.linear_plant`, the controller's in
:mod:`modelgen.sim.linear_controller`, the fixed point in :mod:`modelgen.sim.fixed_point`;
this module assembles the sampled loop.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ..analysis.constraint import Constraint
from ..errors import ModelgenError
from ..model.arm import Arm, load_arm
from ..model.numeric import Model
from ..pipeline import Pipeline, build_pipeline
from .experiment_data import Experiment
from .experiment_file import load_experiments
from .fixed_point import operating_point
from .linear_controller import controller_jacobians, controller_state_names, observable_basis
from .linear_plant import discretize, plant_linearization
from .linearization import Linearization, LinearizationError
from .plant_model import SensorMap, sensed_indices


def _experiment_with(experiment: Experiment, period: float | None) -> Experiment:
    return experiment if period is None else dataclasses.replace(experiment, period=period)


# ---- the whole loop ----------------------------------------------------------------------


def linearize_experiment(pipe: Pipeline, experiment: Experiment, *,
                         overrides: Mapping[str, Any] | None = None,
                         guess: Any = None, plant: tuple[Model, SensorMap] | None = None
                         ) -> Linearization:
    """Linearize the sampled loop of ``experiment`` on ``pipe`` (see the module docstring),
    with the experiment's gain overrides and ``overrides`` on top (``period`` [s] sets the
    controller's period and the sample period together, as a sweep does). With ``plant``
    (another model and the map of what the law senses of it,
    :mod:`modelgen.sim.plant_model`) the loop's plant is that model: the law reads
    ``S y`` (``S`` selecting its joints, deflections and f_n from the plant's outputs) and its
    commands reach the plant's joints through ``P`` (a permutation). An experiment with
    sensors in the loop is refused: the linearization is the full-state loop's (a
    ``sensing_delay`` is covered)."""
    if experiment.sensors is not None:
        raise ModelgenError(f"experiment {experiment.name} feeds the controller through its "
                            "sensors and estimator; the linearization covers the full-state "
                            "loop only (linearize the experiment without its sensors section)")
    start = time.perf_counter()
    gains = {**experiment.resolved_gains(pipe.decomposition.free_deflections),
             **dict(overrides or {})}
    period = gains.get("period")
    experiment = _experiment_with(experiment, None if period is None else float(period))
    law = pipe.law.with_overrides(gains)
    model = pipe.model if plant is None else plant[0]
    n = model.n
    op = operating_point(pipe, law, experiment, guess=guess, plant=plant)
    x = np.r_[op.q, np.zeros(n)]
    A, B, C, D = plant_linearization(model, experiment.wall, experiment.drive, x, op.u)
    T = float(experiment.period)
    Phi, Gamma = discretize(A, B, T)
    names = controller_state_names(law)
    r = np.r_[op.p_d, op.f_d]
    S, P = _sensing_maps(model, plant)
    jac = controller_jacobians(law, S @ np.r_[op.q, op.f_n], op.z, r, op.t)
    if np.max(np.abs(P @ jac.u - op.u)) > 1e-9 * max(1.0, float(np.max(np.abs(op.u)))):
        raise LinearizationError("the CasADi form of the control step disagrees with the "
                                 "reference implementation at the fixed point")
    V, kept, inert = observable_basis(jac.Dz_z, jac.Du_z, names)
    Ac, Bc, Br = V @ jac.Dz_z @ V.T, V @ jac.Dz_y @ S, V @ jac.Dz_r
    Cc, Dc, Dr = P @ jac.Du_z @ V.T, P @ jac.Du_y @ S, P @ jac.Du_r
    cl, cl_in, cl_out = closed_loop(Phi, Gamma, C, (Ac, Bc, Br, Cc, Dc, Dr),
                                    experiment.sensing_delay)
    coords = tuple(model.coordinates)
    state_names = coords + tuple(f"{c}_dot" for c in coords)
    outputs = coords + ("f_n",)
    delayed = tuple(f"{y}[k-{i}]" for i in range(1, experiment.sensing_delay + 1)
                    for y in outputs)
    gains_used = {k: getattr(law.gains, k) for k in ("period", "K_tp", "K_ti", "K_fp", "K_fi",
                                                      "K_v", "K_p")}
    return Linearization(
        arm=model.arm.name, experiment=experiment.name, period=T, state_names=state_names,
        input_names=tuple(f"{j}_com" for j in model.joint_names),
        output_names=outputs, A=A, B=B, C=C, D=D, Phi=Phi, Gamma=Gamma,
        controller_state_names=kept, inert_states=inert, Ac=Ac, Bc=Bc, Br=Br, Cc=Cc, Dc=Dc,
        Dr=Dr, closed_loop=cl, closed_loop_input=cl_in, closed_loop_output=cl_out,
        closed_loop_names=state_names + kept + delayed, eigenvalues=np.linalg.eigvals(cl),
        operating_point=op, gains=gains_used, seconds=time.perf_counter() - start)


def _sensing_maps(model: Model, plant: tuple[Model, SensorMap] | None
                  ) -> tuple[np.ndarray, np.ndarray]:
    """``S`` (the law's inputs [theta; e; f_n] from the plant's outputs [q; f_n]) and ``P``
    (the plant's joint commands from the law's), identities without ``plant``."""
    nj, n = model.n_joints, model.n
    joints, deflections, _ = sensed_indices(nj, n, None if plant is None else plant[1])
    rows = np.r_[joints, nj + deflections, n]
    S = np.zeros((rows.size, n + 1))
    S[np.arange(rows.size), rows] = 1.0
    P = np.zeros((nj, nj))
    P[joints, np.arange(nj)] = 1.0
    return S, P


def closed_loop(Phi: np.ndarray, Gamma: np.ndarray, C: np.ndarray,
                controller: tuple[np.ndarray, ...], delay: int = 0
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The sampled closed loop's matrices (state ``[x; z; y[k-1]; ...; y[k-delay]]``): the
    plant ``x+ = Phi x + Gamma u``, ``y = C x`` (nx, ny), the controller ``z+ = Ac z + Bc s +
    Br r``, ``u = Cc z + Dc s + Dr r`` (``controller = (Ac, Bc, Br, Cc, Dc, Dr)``), which
    senses ``s = y[k - delay]``. Returns the closed-loop matrix, its input (of r) and output
    (y) matrices."""
    Ac, Bc, Br, Cc, Dc, Dr = controller
    nx, ny, nr = Phi.shape[0], C.shape[0], Ac.shape[0]
    N = nx + nr + delay * ny
    cl = np.zeros((N, N))
    sensed = np.zeros((ny, N))      # s as a row block over the closed-loop state
    if delay:
        sensed[:, N - ny:] = np.eye(ny)
        cl[nx + nr:nx + nr + ny, :nx] = C                      # y[k-1]+ = y[k]
        for i in range(1, delay):                              # y[k-i-1]+ = y[k-i]
            rows = slice(nx + nr + i * ny, nx + nr + (i + 1) * ny)
            cl[rows, nx + nr + (i - 1) * ny:nx + nr + i * ny] = np.eye(ny)
    else:
        sensed[:, :nx] = C
    cl[:nx] += Gamma @ Dc @ sensed
    cl[:nx, :nx] += Phi
    cl[:nx, nx:nx + nr] += Gamma @ Cc
    cl[nx:nx + nr] += Bc @ sensed
    cl[nx:nx + nr, nx:nx + nr] += Ac
    cl_in = np.vstack([Gamma @ Dr, Br, np.zeros((delay * ny, Dr.shape[1]))])
    cl_out = np.hstack([C, np.zeros((ny, N - nx))])
    return cl, cl_in, cl_out


def experiment_named(arm: Arm, name: str, experiments: str | Path | None = None
                     ) -> Experiment:
    """The experiment ``name`` of the experiments file ``experiments`` (default:
    ``<arm>-experiments.yaml`` beside the arm file), the wall's plane from the arm's task.
    Raises :class:`~modelgen.errors.ModelgenError` naming the file when there is none."""
    from .reproduce import experiments_file

    if experiments is None:
        if arm.source is None:
            raise LinearizationError("experiments: give the experiments file (the arm was "
                                     "not read from a file)")
        experiments = experiments_file(arm.source)
    found = load_experiments(experiments, constraint=Constraint.from_task(arm.task,
                                                                          arm.source))
    if name not in found:
        raise ModelgenError(f"{experiments}: no experiment named {name}; known: "
                            f"{', '.join(found)}")
    return found[name]


def linearize(arm: Pipeline | Arm | str | Path, experiment: str | Experiment, *,
              experiments: str | Path | None = None,
              overrides: Mapping[str, Any] | None = None, guess: Any = None,
              plant: tuple[Model, SensorMap] | None = None) -> Linearization:
    """Linearize the sampled closed loop of an experiment about its fixed point.

    ``arm`` is an arm file or :class:`~modelgen.model.arm.Arm` (derived and decomposed here)
    or a built :class:`Pipeline`; ``experiment`` a name in ``experiments`` (default:
    ``<arm>-experiments.yaml`` beside the arm file, see :func:`experiment_named`) or an
    :class:`Experiment`; ``overrides`` gains on top of the experiment's (``K_v``, ``period``
    ...); ``guess`` a starting q (n,) for the fixed point (default: the experiment's initial
    posture); ``plant`` another plant model and its sensor map (see
    :func:`linearize_experiment`). Returns a :class:`Linearization`."""
    if isinstance(arm, Pipeline):
        arm_data = arm.arm
    else:
        arm_data = arm if isinstance(arm, Arm) else load_arm(arm)
    if not isinstance(experiment, Experiment):
        experiment = experiment_named(arm_data, experiment, experiments)
    pipe = arm if isinstance(arm, Pipeline) else build_pipeline(arm_data)
    return linearize_experiment(pipe, experiment, overrides=overrides, guess=guess,
                                plant=plant)


__all__ = ["closed_loop", "experiment_named", "linearize", "linearize_experiment"]
