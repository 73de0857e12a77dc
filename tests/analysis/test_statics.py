"""The statics solver and its kernels, against closed forms, finite differences and an
independent optimiser; the touching posture's guard."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy import optimize

import modelgen
from modelgen.analysis import statics
from modelgen.analysis.constraint import Constraint
from modelgen.analysis.kernels import Kernels, kernels
from modelgen.errors import ModelgenError
from modelgen.model.catalogue import ARMS_DIR, adam, single_link
from modelgen.sim.equilibrium import static_deflections, touching_posture
from modelgen.sim.experiment_data import InitialPosture
from modelgen.sim.experiment_file import load_experiments
from modelgen.sim.experiments import initial_state
from modelgen.sim.wall import Wall

EI, LE, LENGTH = 288.1, 0.359, 0.5
NOMINAL = np.radians([0.0, 30.0, -30.0])
ADAM_WALL = Wall((0.0, 1.0, 0.0), 0.375, 1.0e4, 0.2, 1.0e-3)


@pytest.fixture(scope="module")
def model() -> modelgen.Model:
    return modelgen.derive(adam(), use_cache=False)


@pytest.fixture(scope="module")
def link() -> modelgen.Model:
    """One straight elastic link about a free joint, no gravity, no slope coupling: linear."""
    return modelgen.derive(single_link(locked=False, slope_coupling=False), use_cache=False)


# ---- the kernels ------------------------------------------------------------------------------


def _configurations(model: modelgen.Model, count: int = 4) -> np.ndarray:
    rng = np.random.default_rng(3)
    Q = np.zeros((count, model.n))
    Q[:, :model.n_joints] = NOMINAL + rng.uniform(-0.3, 0.3, size=(count, model.n_joints))
    Q[:, model.n_joints:] = rng.uniform(-1e-3, 1e-3, size=(count, model.n - model.n_joints))
    return Q


def test_kernels_match_the_model_one_configuration_at_a_time(model):
    kern = kernels(model)
    assert isinstance(kern, Kernels) and kernels(model) is kern  # cached per model
    Q = _configurations(model)
    p, J = kern.kinematics(Q)
    res, dres, grav = kern.static(Q)
    M = kern.mass(Q)
    nj = model.n_joints
    for k, q in enumerate(Q):
        np.testing.assert_allclose(p[k], model.end_effector_position(q), atol=1e-14)
        np.testing.assert_allclose(J[k], model.end_effector_jacobian(q), atol=1e-13)
        np.testing.assert_allclose(M[k], model.mass_matrix(q), atol=1e-13)
        np.testing.assert_allclose(grav[k], model.gravity_vector(q)[nj:], atol=1e-13)
        np.testing.assert_allclose(
            res[k], (model.gravity_vector(q) + model.elastic_force(q))[nj:], atol=1e-10)


def test_kernel_derivatives_match_finite_differences(model):
    kern = kernels(model)
    Q = _configurations(model, 3)
    nj, h = model.n_joints, 1e-6
    _, J = kern.kinematics(Q)
    _, dres, _ = kern.static(Q)
    for i in range(model.n):
        step = np.zeros(model.n)
        step[i] = h
        dp = (kern.kinematics(Q + step)[0] - kern.kinematics(Q - step)[0]) / (2 * h)
        np.testing.assert_allclose(dp, J[:, :, i], atol=1e-8)
        if i >= nj:
            dr = (kern.static(Q + step)[0] - kern.static(Q - step)[0]) / (2 * h)
            np.testing.assert_allclose(dr, dres[:, :, i - nj], rtol=1e-6, atol=1e-4)


# ---- static deflections: closed forms and an independent solver -------------------------------


def test_cantilever_sag_under_gravity_in_both_entry_points():
    """m g l^3 / (3 EI) for the tip mass on a horizontal cantilever, gravity along -y."""
    sagging = modelgen.derive(single_link(gravity=(0.0, -9.81, 0.0), slope_coupling=False),
                              use_cache=False)
    theta = np.zeros(sagging.n_joints)
    sag = 0.7 * 9.81 * LE ** 3 / (3 * EI)
    np.testing.assert_allclose(modelgen.static_deflection(sagging, theta), [-sag, 0.0],
                               rtol=1e-12, atol=1e-16)
    np.testing.assert_allclose(static_deflections(sagging, theta), [-sag, 0.0],
                               rtol=1e-12, atol=1e-16)


@pytest.mark.parametrize("f_n", [1.0, 10.0, 40.0])
def test_cantilever_deflection_under_a_contact_force(link, f_n):
    """F l^3 / (3 EI): a wall y = 0 normal to the link pushes its tip along -y with f_n."""
    e = modelgen.static_deflection(link, [0.0], constraint=Constraint("y"), f_n=f_n)
    np.testing.assert_allclose(e, [-f_n * LE ** 3 / (3 * EI), 0.0], rtol=1e-9, atol=1e-16)


def test_contact_deflection_of_adam_matches_an_independent_root_finder(model):
    """The nonlinear Eq. 9 (slope coupling, an inclined wall) against SciPy's root finder."""
    wall = Constraint.plane([0.0, 1.0, 0.3], 0.375)
    f_n = 25.0
    e = modelgen.static_deflection(model, NOMINAL, constraint=wall, f_n=f_n)
    nj = model.n_joints

    def rows(e: np.ndarray) -> np.ndarray:
        q = np.concatenate([NOMINAL, e])
        lam = wall.multiplier(f_n, model.end_effector_position(q))
        return (model.elastic_force(q) + model.gravity_vector(q))[nj:] \
            + wall.jacobian(model, q)[nj:] * lam

    ref = optimize.root(rows, np.zeros(model.n - nj), method="hybr", tol=1e-14).x
    np.testing.assert_allclose(e, ref, rtol=1e-9, atol=1e-14)
    assert np.abs(rows(e)).max() < 1e-9


def test_wrong_number_of_joint_angles_is_a_modelgen_error(model):
    with pytest.raises(ModelgenError, match="3 joint angles"):
        modelgen.static_deflection(model, np.zeros(5))


# ---- the batched solver -----------------------------------------------------------------------


def test_batched_solve_equals_one_configuration_at_a_time(model):
    wall = Constraint("y - 0.375")
    Q0 = _configurations(model, 5)
    Q0[:, model.n_joints:] = 0.0
    batch = statics.postures_on_constraint(model, wall, Q0)
    assert batch.converged.all() and batch.iterations < statics.MAX_ITER
    for k in range(len(Q0)):
        one = statics.postures_on_constraint(model, wall, Q0[k:k + 1])
        np.testing.assert_allclose(batch.q[k], one.q[0], atol=1e-12)
    p = kernels(model).kinematics(batch.q)[0]
    np.testing.assert_allclose(p[:, 1], 0.375, atol=1e-10)
    assert np.abs(kernels(model).static(batch.q)[0]).max() < 1e-8


def test_solve_is_bounded_and_flags_what_does_not_converge(model):
    far = Constraint("y - 5")
    Q0 = np.tile(np.concatenate([NOMINAL, np.zeros(4)]), (3, 1))
    sol = statics.solve(kernels(model), Q0, surface=far, max_iter=7)
    assert sol.iterations == 7
    assert not sol.converged.any() and np.all(sol.distance > 3.0)


# ---- the touching posture ---------------------------------------------------------------------


def test_touching_posture_of_a_rigid_swing_is_the_closed_form(link):
    """A 0.5 m link about z touches the wall y = 0.2 at theta = asin(0.4) (no load: e = 0)."""
    q = touching_posture(link, Wall((0.0, 1.0, 0.0), 0.2), [0.1])
    np.testing.assert_allclose(q, [math.asin(0.2 / LENGTH), 0.0, 0.0], atol=1e-13)


def test_touching_posture_is_the_least_norm_joint_change(model):
    """Against SLSQP: min |theta - theta0|^2 subject to touching, deflections static."""
    q = touching_posture(model, ADAM_WALL, NOMINAL)
    nj = model.n_joints

    def on_wall(theta: np.ndarray) -> float:
        e = modelgen.static_deflection(model, theta)
        return float(model.end_effector_position(np.concatenate([theta, e]))[1] - 0.375)

    ref = optimize.minimize(lambda th: float(np.sum((th - NOMINAL) ** 2)), NOMINAL,
                            constraints=[{"type": "eq", "fun": on_wall}], method="SLSQP",
                            options={"ftol": 1e-16, "maxiter": 200})
    assert abs(on_wall(ref.x)) < 1e-10
    np.testing.assert_allclose(q[:nj], ref.x, atol=1e-6)
    assert np.linalg.norm(q[:nj] - NOMINAL) <= np.linalg.norm(ref.x - NOMINAL) * (1 + 1e-4)
    assert ADAM_WALL.normal_force(model.end_effector_position(q)) < 1e-8


def test_touching_posture_holds_given_deflections(model):
    e = np.array([1e-3, 0.0, -5e-4, 0.0])
    q = touching_posture(model, ADAM_WALL, NOMINAL, deflections=e)
    np.testing.assert_array_equal(q[model.n_joints:], e)
    assert model.end_effector_position(q)[1] == pytest.approx(0.375, abs=1e-13)


@pytest.mark.parametrize("deflections", [None, np.zeros(4)])
def test_a_wall_out_of_reach_is_an_error_not_a_posture(model, deflections):
    far = Wall((0.0, 1.0, 0.0), 2.0)
    with pytest.raises(statics.TouchingPostureError, match="within reach"):
        touching_posture(model, far, NOMINAL, deflections=deflections)


def test_a_wall_the_joints_cannot_approach_is_an_error(link):
    """The link swings in the x-y plane: a wall z = 0.1 cannot be touched."""
    with pytest.raises(statics.TouchingPostureError, match="no posture"):
        touching_posture(link, Wall((0.0, 0.0, 1.0), 0.1), [0.0])


@pytest.mark.parametrize("deflections", [None, (("dy3", 0.0), ("dz3", 0.0), ("dy5", 0.0),
                                                 ("dz5", 0.0))])
def test_initial_state_refuses_a_wall_out_of_reach(model, deflections):
    """The experiments' touch with given deflections had lost the guard: it returned a posture
    off the wall (or divided by zero) after its iterations ran out."""
    experiment = _experiment(model, Wall((0.0, 1.0, 0.0), 2.0), deflections)
    with pytest.raises(ModelgenError, match="no posture"):
        initial_state(model, experiment)


def test_initial_state_touches_with_given_deflections(model):
    values = (("dy3", 1e-4), ("dz3", 0.0), ("dy5", -2e-4), ("dz5", 0.0))
    state = initial_state(model, _experiment(model, ADAM_WALL, values))
    np.testing.assert_array_equal(state.q[model.n_joints:], [1e-4, 0.0, -2e-4, 0.0])
    assert model.end_effector_position(state.q)[1] == pytest.approx(0.375, abs=1e-13)


def _experiment(model, wall, deflections):
    base = load_experiments(ARMS_DIR / "adam-experiments.yaml")["y"]
    joints = tuple(zip(model.joint_names, NOMINAL.tolist(), strict=True))
    return dataclasses.replace(base, wall=wall,
                               initial=InitialPosture(joints, deflections, touch=True))


def test_the_solver_is_the_one_behind_every_entry_point():
    assert modelgen.static_deflection is statics.static_deflection
    assert issubclass(statics.TouchingPostureError, ModelgenError)


def test_a_failed_touch_states_each_joint_in_its_own_unit():
    """A slide along x then a hinge: the message gives the slide in m, the hinge in deg."""
    from modelgen.model.arm import arm_from_dict
    from modelgen.model.derive import derive

    arm = arm_from_dict({"name": "slider", "end_effector": {"point": [0.3, 0, 0]}, "chain": [
        {"type": "joint", "name": "s", "kind": "prismatic", "axis": [1, 0, 0]},
        {"type": "body", "name": "cart", "mass": 1.0},
        {"type": "joint", "name": "h", "axis": [0, 0, 1]},
        {"type": "point_mass", "name": "bob", "mass": 0.5, "position": [0.3, 0, 0]}]})
    with pytest.raises(statics.TouchingPostureError,
                       match=r"found near s 0\.25 m, h 90 deg:"):
        touching_posture(derive(arm), Wall((0.0, 0.0, 1.0), 0.1), [0.25, math.pi / 2])
