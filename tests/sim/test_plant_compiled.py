"""The compiled plant: the right-hand side and Jacobian as C, checked against NumPy, finite
differences and the interpreted (CVODES) plant, and built and trusted like the rest of the
cache. The integrator itself is checked against closed forms in test_plant_integrator.py."""

from __future__ import annotations

import hashlib
import json
import logging
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from modelgen import arm_from_dict, derive
from modelgen.compile import CompileError, compiler
from modelgen.control import ReferenceController
from modelgen.model.catalogue import ARMS_DIR
from modelgen.sim import plant as plant_module
from modelgen.sim import plant_library
from modelgen.sim.drive import Drive
from modelgen.sim.equilibrium import touching_posture
from modelgen.sim.experiment_file import load_experiments
from modelgen.sim.experiments import run_experiment
from modelgen.sim.merit import figures_of_merit
from modelgen.sim.plant import PLANT_ENV, Plant
from modelgen.sim.simulate import State, simulate
from modelgen.sim.wall import Wall, generalised_wall_force

NEEDS_CC = pytest.mark.needs_cc  # skipped where there is no C compiler (conftest)
LAMBDA = {"theta1": 300.0, "theta2": 300.0, "theta4": 75.0}
ADAM_WALL = Wall((0.0, 1.0, 0.0), 0.375, 1.0e4, 0.2, 1.0e-3)


def pusher(name: str = "pusher", rayleigh_beta: float | None = None):
    """One joint about z and one elastic link along x bending in y (2 coordinates)."""
    link = {"type": "elastic_link", "name": "link1", "length": 0.5, "elastic_length": 0.359,
            "EI": 288.1, "tip_mass": 0.7, "bending": ["y"], "deflections": ["dy1"]}
    if rayleigh_beta is not None:
        link["rayleigh_beta"] = rayleigh_beta
    return derive(arm_from_dict({
        "name": name, "gravity": [0.0, -9.81, 0.0],
        "chain": [{"type": "joint", "name": "theta1", "axis": [0, 0, 1], "drive_inertia": 0.01},
                  link],
        "end_effector": {"point": [0.0, 0.0, 0.0]}}), use_cache=False)


def numpy_acceleration(model, wall, q, qd, tau):
    """M^-1 (tau + J^T (F + F_f) - h - g - dV/dq - D qd) from the model's numeric pieces."""
    rhs = (tau + generalised_wall_force(model, wall, q, qd) - model.bias_vector(q, qd)
           - model.gravity_vector(q) - model.elastic_force(q) - model.damping_matrix(q) @ qd)
    return np.linalg.solve(model.mass_matrix(q), rhs)


def random_states(model, q0, rng, count=4):
    for _ in range(count):
        q = q0 + rng.normal(scale=np.r_[np.full(model.n_joints, 0.02),
                                        np.full(model.n - model.n_joints, 1e-3)])
        q[1] += 0.01                                                 # into the wall
        yield q, rng.normal(scale=0.05, size=model.n), rng.normal(scale=0.1,
                                                                 size=model.n_joints)


# ---- the equations ----------------------------------------------------------------------------


@NEEDS_CC
def test_compiled_servo_plant_matches_numpy_dynamics(adam_model):
    model = adam_model
    q_touch = touching_posture(model, ADAM_WALL, np.radians([0.0, 30.0, -30.0]))
    plant = Plant(model, ADAM_WALL, Drive.velocity_servo(LAMBDA), period=0.01, compiled=True)
    assert plant.compiled
    for q, qd, u in random_states(model, q_touch, np.random.default_rng(5)):
        tau = np.zeros(model.n)
        tau[:3] = plant.gains * (u - qd[:3])
        expected = numpy_acceleration(model, ADAM_WALL, q, qd, tau)
        np.testing.assert_allclose(plant.acceleration(q, qd, u), expected, rtol=1e-9,
                                   atol=1e-9 * np.abs(expected).max())
        p, f_n = plant.sense(q)
        np.testing.assert_allclose(p, model.end_effector_position(q), rtol=0, atol=1e-14)
        assert f_n == pytest.approx(ADAM_WALL.normal_force(p), rel=1e-12)


@pytest.mark.slow
@NEEDS_CC
def test_compiled_ideal_plant_matches_numpy_deflection_dynamics(adam_model):
    """The ideal drive: theta_dot = u, e_dd from the elastic rows with theta_dd = 0."""
    model = adam_model
    q_touch = touching_posture(model, ADAM_WALL, np.radians([0.0, 30.0, -30.0]))
    plant = Plant(model, ADAM_WALL, Drive.ideal(), period=0.01, compiled=True)
    for q, qd, u in random_states(model, q_touch, np.random.default_rng(6)):
        qd = np.r_[u, qd[3:]]
        M = model.mass_matrix(q)
        r = (generalised_wall_force(model, ADAM_WALL, q, qd) - model.bias_vector(q, qd)
             - model.gravity_vector(q) - model.elastic_force(q))[3:]
        expected = np.r_[np.zeros(3), np.linalg.solve(M[3:, 3:], r)]
        np.testing.assert_allclose(plant.acceleration(q, qd, u), expected, rtol=1e-9,
                                   atol=1e-9 * np.abs(expected).max())


@NEEDS_CC
@pytest.mark.parametrize("drive", [Drive.velocity_servo(LAMBDA), Drive.ideal()],
                         ids=["servo", "ideal"])
def test_compiled_jacobian_matches_finite_differences(adam_model, drive):
    """The Jacobian the integrator's Newton iterations use (by the chain rule through M^-1)
    against central differences of the compiled right-hand side."""
    model = adam_model
    plant = Plant(model, ADAM_WALL, drive, period=0.01, compiled=True)
    q_touch = touching_posture(model, ADAM_WALL, np.radians([0.0, 30.0, -30.0]))
    rng = np.random.default_rng(7)
    q, qd, u = next(random_states(model, q_touch, rng))
    qd[:3] += [0.3, -0.2, 0.25]                   # tangential speed well outside the band
    x = np.r_[q, qd[3:]] if drive.kind.value == "ideal" else np.r_[q, qd]
    exact = plant.rhs_jacobian(x, u)
    numeric = np.empty_like(exact)
    for j in range(x.size):
        step = 1e-6 * max(1.0, abs(x[j]))
        up, down = x.copy(), x.copy()
        up[j] += step
        down[j] -= step
        numeric[:, j] = (plant.rhs(up, u) - plant.rhs(down, u)) / (2 * step)
    scale = np.abs(exact).max(axis=1, keepdims=True) + 1e-12
    assert np.abs(exact).max() > 1.0
    np.testing.assert_allclose(exact / scale, numeric / scale, rtol=0, atol=2e-6)


@NEEDS_CC
def test_structural_damping_enters_the_plant(fresh):
    model = pusher("damped_pusher", rayleigh_beta=2e-3)
    assert np.abs(model.damping_matrix(np.zeros(2))).max() > 0
    wall = Wall((0.0, 1.0, 0.0), 0.0, 1.0e4, friction=0.2)
    plant = Plant(model, wall, Drive.velocity_servo({"theta1": 10.0}), period=0.01,
                  compiled=True)
    rng = np.random.default_rng(8)
    for _ in range(3):
        q, qd, u = rng.normal(scale=0.02, size=2), rng.normal(scale=0.5, size=2), [0.1]
        tau = np.r_[10.0 * (u[0] - qd[0]), 0.0]
        np.testing.assert_allclose(plant.acceleration(q, qd, u),
                                   numpy_acceleration(model, wall, q, qd, tau), rtol=1e-9)


# ---- against the interpreted plant -----------------------------------------------------------


@pytest.mark.slow
@NEEDS_CC
def test_adam_experiment_agrees_with_the_cvodes_plant(adam_pipeline):
    """Experiment y of arms/adam-experiments.yaml in full on the compiled plant (Radau IIA)
    and the interpreted one (CVODES, BDF), same tolerances: every figure of merit to 1e-4
    relative (values below 1e-12 in magnitude, numerical noise of unexcited deflections, to
    1e-12 absolute). benchmarks/simulate.py compares all three experiments."""
    pipe = adam_pipeline
    exp = load_experiments(ARMS_DIR / "adam-experiments.yaml", constraint=pipe.constraint)["y"]
    merits = {}
    for compiled in (True, False):
        plant = Plant(pipe.model, exp.wall, exp.drive, period=exp.period,
                      output_substeps=exp.output_substeps, compiled=compiled)
        assert plant.compiled is compiled
        controller = ReferenceController(pipe.law.with_overrides(exp.gain_overrides))
        result = run_experiment(pipe.model, controller, exp, plant=plant)
        merits[compiled] = figures_of_merit(result, name="y").as_dict()
    assert merits[True]["f_n_peak"] > 1.0                           # in contact
    for key, value in merits[False].items():
        assert merits[True][key] == pytest.approx(value, rel=1e-4, abs=1e-12), key


# ---- building, caching, trust, fallback -------------------------------------------------------


def plant_records(folder):
    return sorted((folder / "clib").glob("*modelgen_plant*.json"))


@NEEDS_CC
def test_one_library_serves_every_wall_gain_and_period(fresh):
    model = pusher()
    soft = Wall((0.0, 1.0, 0.0), 0.0, 1.0e3, friction=0.0)
    stiff = Wall((0.0, 1.0, 0.0), 0.01, 2.0e4, friction=0.3, friction_band=2e-3)
    a = Plant(model, soft, Drive.velocity_servo({"theta1": 10.0}), period=0.01, compiled=True)
    b = Plant(model, stiff, Drive.velocity_servo({"theta1": 40.0}), period=0.02,
              compiled=True)
    assert a.functions is b.functions and len(plant_records(fresh)) == 1
    q, qd = np.array([0.02, 1e-3]), np.array([0.3, -0.1])
    for plant, wall, gain in ((a, soft, 10.0), (b, stiff, 40.0)):
        tau = np.r_[gain * (0.1 - qd[0]), 0.0]
        np.testing.assert_allclose(plant.acceleration(q, qd, [0.1]),
                                   numpy_acceleration(model, wall, q, qd, tau), rtol=1e-9)
    # a fresh process's view: the same description gives the same C and reuses the library
    again = pusher()
    c = Plant(again, soft, Drive.free(), period=0.01, compiled=True)
    assert c.functions is not a.functions and len(plant_records(fresh)) == 1


BUILD_PLANT = """
import json, sys
import numpy as np
sys.path.insert(0, sys.argv[1])
from test_plant_compiled import pusher
from modelgen.sim.drive import Drive
from modelgen.sim.plant import Plant
from modelgen.sim.wall import Wall
plant = Plant(pusher(), Wall((0.0, 1.0, 0.0), 0.0, 1.0e4, friction=0.2),
              Drive.velocity_servo({"theta1": 10.0}), period=0.01, compiled=True)
qdd = plant.acceleration([0.01, 1e-3], [0.2, 0.0], [0.1])
print(json.dumps({"compiled": plant.compiled, "qdd": qdd.tolist()}))
"""


def build_in_a_process(folder):
    """A plant built in a fresh process (a library loaded here would stay mapped)."""
    env = {**os.environ, "MODELGEN_CACHE_DIR": str(folder)}
    here = str(Path(__file__).resolve().parent)
    out = subprocess.run([sys.executable, "-c", BUILD_PLANT, here],
                         capture_output=True, text=True, env=env, check=True, timeout=300)
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.mark.slow
@NEEDS_CC
@pytest.mark.parametrize("recorded", [False, True])
def test_tampered_plant_library_is_refused_and_rebuilt(fresh, recorded):
    first = build_in_a_process(fresh)
    (record,) = plant_records(fresh)
    library = record.parent / json.loads(record.read_text())["library"]
    library.write_bytes(b"\x7fELF corrupt")
    if recorded:  # a record for the corrupt file, its MAC no longer verifying
        entry = json.loads(record.read_text())
        entry["sha256"] = hashlib.sha256(b"\x7fELF corrupt").hexdigest()
        record.write_text(json.dumps(entry))
    second = build_in_a_process(fresh)
    assert first["compiled"] and second["compiled"]
    (record,) = plant_records(fresh)
    rebuilt = record.parent / json.loads(record.read_text())["library"]
    assert hashlib.sha256(rebuilt.read_bytes()).hexdigest() == json.loads(
        record.read_text())["sha256"] != hashlib.sha256(b"\x7fELF corrupt").hexdigest()
    np.testing.assert_allclose(second["qdd"], first["qdd"], rtol=1e-12)


def test_without_a_compiler_the_plant_runs_interpreted_after_one_warning(fresh, monkeypatch,
                                                                          caplog):
    monkeypatch.delenv(PLANT_ENV, raising=False)
    monkeypatch.setattr(plant_module, "compiler", lambda: None)
    model = pusher()
    wall = Wall((0.0, 1.0, 0.0), 0.0, 1.0e4)
    with caplog.at_level(logging.WARNING):
        plants = [Plant(model, wall, Drive.free(), period=0.01) for _ in range(2)]
    assert not any(p.compiled for p in plants)
    warnings = [r for r in caplog.records if "no C compiler" in r.getMessage()]
    assert len(warnings) == 1
    res = simulate(model, Zero(), wall=None, drive=Drive.free(), duration=0.05,
                   initial_state=State(np.array([0.0, 1e-3]), np.zeros(2)))
    assert res.info["plant_compiled"] is False
    assert np.ptp(res.q[:, 1]) > 1e-4                              # the link vibrates


def test_a_failed_build_falls_back_to_the_interpreted_plant(fresh, monkeypatch, caplog):
    monkeypatch.delenv(PLANT_ENV, raising=False)

    def failing(*args, **kwargs):
        raise CompileError("cc failed: planted error")

    monkeypatch.setattr(plant_library, "compile_library", failing)
    monkeypatch.setattr(plant_module, "compiler", lambda: "/usr/bin/cc")
    model = pusher()
    with caplog.at_level(logging.WARNING):
        plant = Plant(model, None, Drive.free(), period=0.01)
        again = Plant(model, None, Drive.free(), period=0.01)
    assert not plant.compiled and not again.compiled
    assert sum("planted error" in r.getMessage() for r in caplog.records) == 1
    with pytest.raises(CompileError, match="planted error"):
        Plant(model, None, Drive.free(), period=0.01, compiled=True)


@pytest.mark.parametrize(("value", "expected"), [("interpreted", False), ("Compiled", True)])
def test_environment_variable_chooses_the_plant(monkeypatch, value, expected):
    if expected and compiler() is None:
        pytest.skip("no C compiler (cc/gcc) on PATH")
    monkeypatch.setenv(PLANT_ENV, value)
    assert plant_module.use_compiled(None) is expected
    assert plant_module.use_compiled(not expected) is (not expected)  # the argument wins


def test_bad_period_is_refused(adam_model):
    for period in (0.0, -0.01, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="period must be a positive number"):
            Plant(adam_model, None, Drive.free(), period=period, compiled=False)


class Zero:
    def reset(self, theta, e):
        pass

    def step(self, t, theta, e, f_n, p_d, f_d):
        return np.zeros(len(theta))


@pytest.mark.slow
@NEEDS_CC
def test_rigid_arm_on_both_drives(fresh):
    """No deflections at all: the ideal drive integrates the command exactly and the free
    pendulum swings as the closed form of small oscillations says (T = 2 pi sqrt(l/g))."""
    arm = arm_from_dict({
        "name": "rigid", "gravity": [0.0, -9.81, 0.0],
        "chain": [{"type": "joint", "name": "theta1", "axis": [1, 0, 0]},
                  {"type": "offset", "translation": [0.0, -0.5, 0.0]},
                  {"type": "point_mass", "name": "bob", "mass": 1.0}],
        "end_effector": {"point": [0.0, 0.0, 0.0]}})
    model = derive(arm, use_cache=False)

    class Ramp(Zero):
        def step(self, t, theta, e, f_n, p_d, f_d):
            return np.array([0.1 + t])

    ideal = simulate(model, Ramp(), wall=None, drive=Drive.ideal(), duration=0.5,
                     initial_state=np.zeros(1), compiled=True)
    held = 0.1 + ideal.t[:-1]                                    # zero-order hold
    np.testing.assert_allclose(ideal.q[1:, 0], np.cumsum(held * 0.01), rtol=1e-12, atol=1e-15)
    period = 2 * np.pi * np.sqrt(0.5 / 9.81)
    free = simulate(model, Zero(), wall=None, drive=Drive.free(), duration=1.5,
                    initial_state=np.array([1e-3]), compiled=True)
    expected = 1e-3 * np.cos(2 * np.pi * free.t / period)
    np.testing.assert_allclose(free.q[:, 0], expected, rtol=0, atol=1e-7)


def test_a_large_plant_is_built_without_optimisation():
    """gcc's optimiser takes minutes on megabytes of generated C: above the bound the plant is
    built at -O0 (ADAM's plant, about 0.3 MB, keeps -O1)."""
    from modelgen.sim.plant_library import PLANT_FLAGS, PLANT_OPTIMISE_MAX_BYTES, plant_flags

    assert plant_flags("x" * PLANT_OPTIMISE_MAX_BYTES) == PLANT_FLAGS
    assert plant_flags("x" * (PLANT_OPTIMISE_MAX_BYTES + 1)) == ("-O0",)
