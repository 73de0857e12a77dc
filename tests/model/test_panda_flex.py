"""A real robot end to end: the Franka Panda imported from its URDF with two elastic links
(arms/panda-flex.yaml), pushing on the wall of its task (arms/panda-flex-experiments.yaml).

The run is checked against statics computed apart from the simulation: the settled force
against the law's static prediction (f_d, the force integral being on), the hand's penetration
against the wall's spring, and the settled deflections against the elastic rows of the
equations at rest, ``K e + g_e(q) = J_e^T F`` with F the wall's normal force and Coulomb
friction evaluated here from the wall's law (the contact force's share of the deflections
being checked to be measurable with Newton's statics of :mod:`modelgen.analysis.statics`)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from modelgen.analysis.statics import static_deflection
from modelgen.control import ReferenceController
from modelgen.model.catalogue import ARMS_DIR
from modelgen.pipeline import build_pipeline
from modelgen.sim.experiment_file import load_experiments
from modelgen.sim.experiments import run_experiment
from modelgen.sim.plant import PLANT_ENV
from modelgen.sim.settled_force import static_settled_force

ARM = ARMS_DIR / "panda-flex.yaml"
EXPERIMENTS = ARMS_DIR / "panda-flex-experiments.yaml"
#: The push experiment, shortened: the force settles within about 1.5 s.
DURATION = 2.0


@pytest.fixture(scope="module")
def push_run():
    pipe = build_pipeline(ARM)
    experiment = load_experiments(EXPERIMENTS, constraint=pipe.constraint)["push"]
    experiment = dataclasses.replace(experiment, duration=DURATION)
    controller = ReferenceController(pipe.law.with_overrides(experiment.gain_overrides))
    with pytest.MonkeyPatch.context() as mp:
        # a fresh cache would compile the 11-coordinate plant first: far slower than this run
        mp.setenv(PLANT_ENV, "interpreted")
        result = run_experiment(pipe.model, controller, experiment)
    return pipe, experiment, result


@pytest.mark.slow
def test_the_decomposition_leaves_the_wrist_roll_free(push_run):
    pipe, _, _ = push_run
    dec = pipe.decomposition
    # joint 7 turns the hand about the axis through the contact point: it cannot move p
    assert dec.free_joints == ("panda_joint7",)
    assert dec.free_deflections == ()
    assert not pipe.law.has_suppression


def test_the_push_keeps_contact_and_settles_at_the_static_force(push_run):
    pipe, experiment, result = push_run
    after = result.t > 0.05
    assert result.f_n[after].min() > 0.0, "contact lost"
    f_d = experiment.reference.resolve(np.zeros(3)).f_d(DURATION)
    static, how = static_settled_force(pipe, experiment)
    assert "K_fi" in how and static == pytest.approx(f_d)
    last = result.t > DURATION - 0.3
    assert np.abs(result.f_n[last] - static).max() < 0.02 * static
    # the hand stays on the wall: the penetration is the force over the wall's stiffness
    penetration = result.p[-1] @ np.array(experiment.wall.normal) - experiment.wall.offset
    assert penetration == pytest.approx(result.f_n[-1] / experiment.wall.stiffness, rel=1e-6)


def test_settled_deflections_are_the_static_ones_and_the_ringing_decays(push_run):
    pipe, experiment, result = push_run
    model, wall = pipe.model, experiment.wall
    nj = model.n_joints
    q, qd, f_n = result.q[-1], result.qd[-1], result.f_n[-1]
    theta, e = q[:nj], q[nj:]
    # the wall's force on the hand: the normal spring and Coulomb friction in its linear band
    # (the position integral still slides the hand slowly along the wall)
    n = np.array(wall.normal)
    J = model.end_effector_jacobian(q)
    v = J @ qd
    v_t = v - (n @ v) * n
    force = -f_n * n - wall.friction * f_n * v_t / max(np.linalg.norm(v_t), wall.friction_band)
    # the elastic rows at rest: K e + g_e(q) = J_e^T F, to 0.1 % of the spring forces (without
    # the friction the residual is about 6 %)
    spring = (model.stiffness_matrix(q) @ q)[nj:]
    residual = (model.elastic_force(q) + model.gravity_vector(q))[nj:] - J[:, nj:].T @ force
    assert np.abs(residual).max() < 1e-3 * np.abs(spring).max()
    # ... which the contact force changes measurably (Newton's statics, normal force only)
    loaded = static_deflection(model, theta, constraint=pipe.constraint, f_n=f_n)
    assert np.abs(loaded - static_deflection(model, theta)).max() > 0.03 * np.abs(e).max()
    assert np.abs(e).max() < 1e-3, "deflections of a millimetre or more: not a stiff arm"
    # the bending vibration excited by the force step has died out by the end
    e_t = result.q[:, nj:]
    early = e_t[(result.t > 0) & (result.t < 0.3)]
    late = e_t[result.t > DURATION - 0.3]
    assert (late.std(axis=0) < 0.1 * early.std(axis=0)).all()
