"""Gains must be finite; the limits default to finite values derived from the arm; the emitted
C and Python and the reference refuse bad parameters and implausible inputs alike."""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest
from helpers import ADAM, ROOT

import modelgen
from modelgen.compile import compiler
from modelgen.control import (
    STATUS_BAD_PARAMETER,
    STATUS_IMPLAUSIBLE_INPUT,
    STATUS_INTEGRATOR_CLAMPED,
    STATUS_NOT_FINITE,
    STATUS_SATURATED,
    ControllerState,
    Gains,
    ReferenceController,
    default_limits,
)
from modelgen.emit import Target, emit
from modelgen.emit.cbinding import CController
from modelgen.errors import ArmError
from modelgen.model import catalogue
from modelgen.pipeline import build_pipeline
from modelgen.sim.controllers import make_controller
from modelgen.sim.experiment_file import load_experiments
from modelgen.sim.experiments import run_experiment

HAS_CC = compiler() is not None
OUTPUTS = ("theta_dot_com", "theta_dot_t", "theta_dot_f", "theta_dot_e")
GOOD = (np.radians([0.0, 30.0, -30.0]), np.full(4, 1e-3), 5.0, np.array([-0.9, 0.37, 0.05]),
        10.0)


def _load_module(path: Path):
    spec = importlib.util.spec_from_file_location(f"limits_{abs(hash(path))}", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def emitted(tmp_path_factory):
    pipe = build_pipeline(ADAM, overrides={"K_v": 32.0, "K_ti": 1.0, "K_fi": 0.1})
    out = tmp_path_factory.mktemp("limits")
    emit(pipe.law, Target.PYTHON, out / "python")
    if HAS_CC:
        emit(pipe.law, Target.C, out / "c")
    return pipe, out


class Probe:
    """One interface over the reference, the emitted Python and the emitted C."""

    def __init__(self, kind: str, pipe, out: Path, law=None):
        self.kind = kind
        if kind == "reference":
            self.ctl = ReferenceController(law or pipe.law)
        elif kind == "python":
            self.ctl = _load_module(out / "python" / "adam_controller.py").Controller()
        else:
            self.ctl = CController(out / "c")

    def step(self, t, *args) -> int:
        self.ctl.step(t, *args)
        return self.ctl.last.status if self.kind == "reference" else self.ctl.status

    def outputs(self) -> np.ndarray:
        if self.kind == "reference":
            return np.array([getattr(self.ctl.last, n) for n in OUTPUTS])
        if self.kind == "python":
            return np.array([getattr(self.ctl.outputs, n) for n in OUTPUTS])
        return np.array([self.ctl.output(n) for n in OUTPUTS])

    def state(self) -> np.ndarray:
        s = self.ctl.state
        return np.r_[np.array(s.I_p[:]), float(s.I_f), np.array(s.I_e[:]), float(s.saturated)]


def _probes(emitted) -> list[Probe]:
    pipe, out = emitted
    kinds = ["reference", "python"] + (["c"] if HAS_CC else [])
    return [Probe(k, pipe, out) for k in kinds]


# ---- gains must be finite -------------------------------------------------------------------


def _gains(arm: modelgen.Arm, **overrides) -> Gains:
    return Gains.from_section(arm.controller, joints=arm.joint_names,
                              free_deflections=("dz3", "dz5"), deflections=arm.deflection_names,
                              source="adam.yaml", overrides=overrides,
                              defaults=default_limits(arm))


@pytest.mark.parametrize("key, value, field", [
    ("period", math.inf, "controller.period"),
    ("K_fp", math.inf, "controller.K_fp"),
    ("K_fi", math.nan, "controller.K_fi"),
    ("Lambda", {"theta1": math.inf, "theta2": 300.0, "theta4": 75.0}, "controller.Lambda.theta1"),
    ("K_tp", [4.0, -math.inf, 4.0], "controller.K_tp[1]"),
    ("theta_dot_limit", math.inf, "controller.theta_dot_limit"),
    ("integrator_limit", {"force": math.inf}, "controller.integrator_limit.force"),
    ("force_limit", math.inf, "controller.force_limit"),
    ("K_fp", 10**400, "controller.K_fp"),
    ("period", -(10**400), "controller.period"),
])
def test_non_finite_and_huge_gains_are_refused_naming_the_field(key, value, field) -> None:
    arm = catalogue.adam()
    with pytest.raises(ArmError) as info:
        _gains(arm, **{key: value})
    assert info.value.field == field
    assert "finite" in info.value.problem
    assert str(info.value).startswith(f"adam.yaml: {field}: ")


def test_an_inf_gain_in_the_arm_file_is_refused(tmp_path: Path) -> None:
    text = ADAM.read_text().replace("K_fp: 0.4 ", "K_fp: .inf ")
    assert ".inf" in text
    path = tmp_path / "adam.yaml"
    path.write_text(text)
    with pytest.raises(ArmError, match="controller.K_fp: must be finite, got inf"):
        build_pipeline(path)
    with pytest.raises(ArmError, match=r"controller.K_fi: the integer is too large \(401 "
                                       r"digits\): numbers must be finite"):
        build_pipeline(ADAM, overrides={"K_fi": 10**400})


# ---- finite defaults derived from the arm ---------------------------------------------------


def test_adam_default_limits() -> None:
    g = build_pipeline(ADAM).law.gains
    assert g.theta_dot_limit == (2.0, 2.0, 3.6)        # 2 R / r_j, R = 1.125 m
    assert g.theta_limit == (6.28,) * 3
    assert g.deflection_limit == (0.359, 0.359, 0.394, 0.394)   # elastic lengths
    assert g.force_limit == 1950.0                      # 3 EI / l_e^2 of link 5
    assert g.reach_limit == 2.25                        # 2 R
    assert g.integrator_limit == (22.5, 19500.0, 3.94)  # the above times 10 s
    assert g.problem() is None


def test_default_limit_rules_on_other_arms() -> None:
    planar = default_limits(catalogue.planar_two_link())  # R = 0.9 m, EI = 1000
    assert planar["theta_dot_limit"] == {"theta1": 2.0, "theta2": 4.5}
    assert planar["force_limit"] == 18700.0             # 3 * 1000 / 0.4^2, 3 significant digits
    assert planar["reach_limit"] == 1.8
    assert planar["deflection_limit"] == {"dy1": 0.4, "dy2": 0.3}
    twist = default_limits(catalogue.single_link(twist=True))  # bending in m, twist in rad
    assert twist["deflection_limit"] == {"dy_link1": 0.359, "dz_link1": 0.359, "tw_link1": 1.57}
    rigid = modelgen.arm_from_dict({
        "name": "rigid", "gravity": [0.0, 0.0, -9.81],
        "base": {"translation": [0.0, 0.0, 0.3]},
        "chain": [{"type": "joint", "name": "theta1", "axis": [0, 0, 1]},
                  {"type": "offset", "translation": [0.5, 0.0, 0.0]},
                  {"type": "point_mass", "name": "load", "mass": 2.0},
                  {"type": "joint", "name": "theta2", "axis": [0, 0, 1]}],
        "end_effector": {"point": [0.0, 0.0, 0.0]}})
    limits = default_limits(rigid)
    assert limits["force_limit"] == 1960.0               # 100 m g with m = 2 kg
    assert limits["theta_dot_limit"] == {"theta1": 2.0, "theta2": 20.0}   # r = 0: R / 10
    assert limits["reach_limit"] == 1.3                  # |b| + 2 R
    assert limits["integrator_limit"]["deflection"] == 10.0


@pytest.mark.slow
def test_the_default_limits_clip_nothing_in_adams_experiment() -> None:
    """The limits must leave ADAM's experiments as they were: no step saturates, clamps an
    integrator or is refused, with a wide margin to the command limits."""
    pipe = build_pipeline(ADAM)
    experiment = load_experiments(ROOT / "arms" / "adam-experiments.yaml")["z-suppressed"]
    # the golden emitted Python, with the experiment's gains, as `modelgen reproduce` runs it
    ctl = make_controller("python", pipe, {"python": ROOT / "generated" / "adam" / "python"},
                          experiment.gain_overrides)
    statuses, peak = set(), np.zeros(3)

    class Recording:
        def reset(self, theta=None, e=None):
            ctl.reset(theta, e)

        def step(self, t, theta, e, f_n, p_d, f_d):
            command = ctl.step(t, theta, e, f_n, p_d, f_d)
            statuses.add(ctl.status)
            peak[:] = np.maximum(peak, np.abs(command))
            return command

    run_experiment(pipe.model, Recording(), experiment)
    assert all(s >= 0 and not s & (STATUS_SATURATED | STATUS_INTEGRATOR_CLAMPED)
               for s in statuses), statuses
    assert np.all(peak < 0.25 * np.asarray(pipe.law.gains.theta_dot_limit))


# ---- implausible inputs ---------------------------------------------------------------------


@pytest.mark.slow
@pytest.mark.parametrize("which, value", [
    ("theta", 1e300), ("theta", -7.0), ("e", 1e300), ("e", 0.4), ("f_n", 1e300),
    ("f_n", -2000.0), ("f_d", -1e300), ("p_d", 1e300), ("p_d", 2.3),
])
def test_implausible_inputs_give_their_status_with_zero_outputs(emitted, which, value) -> None:
    """One 1e300 sensor value used to give status 0 and commands of 1e305 rad/s."""
    for probe in _probes(emitted):
        assert probe.step(0.0, *GOOD) >= 0
        assert np.abs(probe.outputs()).max() > 0
        before = probe.state()
        theta, e, f_n, p_d, f_d = (np.array(GOOD[0]), np.array(GOOD[1]), GOOD[2],
                                   np.array(GOOD[3]), GOOD[4])
        if which == "theta":
            theta[1] = value
        elif which == "e":
            e[2] = value
        elif which == "p_d":
            p_d[2] = value
        elif which == "f_n":
            f_n = value
        else:
            f_d = value
        status = probe.step(0.01, theta, e, f_n, p_d, f_d)
        assert status == STATUS_IMPLAUSIBLE_INPUT, probe.kind
        assert np.all(probe.outputs() == 0.0), probe.kind
        np.testing.assert_array_equal(probe.state(), before)


def test_inputs_at_the_bounds_are_accepted(emitted) -> None:
    g = emitted[0].law.gains
    theta = np.array([0.0, math.radians(30), -g.theta_limit[2]])
    e = np.array([0.0, 0.0, 0.0, g.deflection_limit[3]])
    for probe in _probes(emitted):
        status = probe.step(0.0, theta, e, g.force_limit, GOOD[3], -g.force_limit)
        assert status >= 0, probe.kind
        assert probe.step(0.0, theta, e, math.nextafter(g.force_limit, math.inf), GOOD[3],
                          0.0) == STATUS_IMPLAUSIBLE_INPUT


@pytest.mark.parametrize("name, index, value", [
    ("period", None, 0.0), ("period", None, -0.01), ("Lambda", 1, -1.0), ("Lambda", 0, 0.0),
    ("K_fp", None, math.nan), ("theta_dot_limit", 0, math.inf), ("integrator_limit", 2, 0.0),
    ("K_v", 1, -0.5), ("force_limit", None, math.nan), ("reach_limit", None, 0.0),
    ("singular_jacobian", None, 0.0), ("theta_limit", 2, -math.inf),
])
def test_bad_parameters_written_into_the_record_are_refused(emitted, name, index,
                                                            value) -> None:
    pipe, out = emitted
    g = pipe.law.gains
    current = getattr(g, name)
    if index is None:
        changed = value
    else:
        changed = tuple(value if i == index else v for i, v in enumerate(current))
    ref = Probe("reference", pipe, out, law=pipe.law.with_gains(g.replace(**{name: changed})))
    assert ref.step(0.0, *GOOD) == STATUS_BAD_PARAMETER
    assert np.all(ref.outputs() == 0.0) and np.all(ref.state() == 0.0)
    for probe in _probes(emitted)[1:]:  # the parameter record of the emitted Python and C
        assert probe.step(0.0, *GOOD) >= 0
        before = probe.state()
        params = probe.ctl.state.params
        if index is None:
            setattr(params, name, value)
        else:
            getattr(params, name)[index] = value
        assert probe.step(0.01, *GOOD) == STATUS_BAD_PARAMETER, probe.kind
        assert np.all(probe.outputs() == 0.0), probe.kind
        np.testing.assert_array_equal(probe.state(), before)
        if index is None:
            setattr(params, name, current)
        else:
            getattr(params, name)[index] = current[index]
        assert probe.step(0.02, *GOOD) >= 0, probe.kind


@pytest.mark.slow
@pytest.mark.skipif(not HAS_CC, reason="no C compiler")
def test_the_c_step_never_computes_with_parameters_it_has_not_checked(emitted) -> None:
    """The C step checks its parameter record again wherever it differs, bit for bit, from
    the last one a completed step accepted (state.checked): a valid change takes effect at
    the next step (the same command as a controller made with it, against the reference),
    a bad one is refused at once, also after a refused step, and after init the record is
    checked again."""
    pipe, out = emitted
    g = pipe.law.gains
    c = CController(out / "c")

    def status(t, *args):
        c.step(t, *args)
        return c.status

    assert status(0.0, *GOOD) >= 0 and c.state.params_checked == 1.0
    assert bytes(c.state.checked) == bytes(c.state.params)
    faster = tuple(2.0 * k for k in g.K_tp)
    ref = ReferenceController(pipe.law.with_gains(g.replace(K_tp=faster)))
    ref.step(0.0, *GOOD)
    c.reset()
    for i, k in enumerate(faster):
        c.state.params.K_tp[i] = k
    assert c.state.params_checked == 0.0
    c.step(0.0, *GOOD)
    np.testing.assert_allclose(c.output("theta_dot_t"), ref.last.theta_dot_t, rtol=1e-12,
                               atol=1e-15)
    c.state.params.K_tp[0] = 3.0  # written after a completed step, before the next
    ref = ReferenceController(pipe.law.with_gains(g.replace(K_tp=(3.0, *faster[1:]))))
    ref.state = ControllerState(np.array(c.state.I_p[:]), float(c.state.I_f),
                                np.array(c.state.I_e[:]), bool(c.state.saturated))
    ref.step(0.01, *GOOD)
    c.step(0.01, *GOOD)
    np.testing.assert_allclose(c.output("theta_dot_t"), ref.last.theta_dot_t, rtol=1e-12,
                               atol=1e-15)
    bad = (np.array(GOOD[0]), np.array(GOOD[1]), math.nan, np.array(GOOD[3]), GOOD[4])
    c.state.params.K_fp = -1.0
    assert status(0.01, *bad) == STATUS_BAD_PARAMETER  # refused before the input's NaN
    assert status(0.01, *GOOD) == STATUS_BAD_PARAMETER  # and again: nothing was recorded
    c.state.params.K_fp = g.K_fp
    assert status(0.01, *bad) == STATUS_NOT_FINITE
    assert status(0.02, *GOOD) >= 0


def test_reference_python_and_c_agree_on_mixed_inputs(emitted) -> None:
    pipe, _ = emitted
    g = pipe.law.gains
    probes = _probes(emitted)
    rng = np.random.default_rng(11)
    seen = set()
    for k in range(300):
        theta = np.radians([0.0, 30.0, -30.0]) + rng.uniform(-0.5, 0.5, 3)
        e = rng.uniform(-0.01, 0.01, 4)
        p_d = pipe.model.end_effector_position(np.r_[theta, e]) + rng.uniform(-0.05, 0.05, 3)
        f_n, f_d = rng.uniform(0, 20), rng.uniform(5, 15)
        kind = k % 6
        if kind == 1:
            theta[rng.integers(3)] = rng.choice([-1, 1]) * g.theta_limit[0] * rng.uniform(1, 3)
        elif kind == 2:
            e[rng.integers(4)] = rng.choice([1e300, -0.5, 0.36])
        elif kind == 3:
            f_n = rng.choice([1e300, -1e10, 1950.5, -1950.0])
        elif kind == 4:
            p_d = p_d * rng.uniform(1.0, 4.0)
        elif kind == 5:
            p_d[rng.integers(3)] = rng.choice([np.nan, np.inf])
        results = [(p.step(0.01 * k, theta, e, f_n, p_d, f_d), p.outputs()) for p in probes]
        statuses = {s for s, _ in results}
        assert len(statuses) == 1, (k, [(p.kind, s) for p, (s, _) in zip(probes, results,
                                                                          strict=True)])
        seen |= statuses
        scale = max(np.abs(results[0][1]).max(), 1e-300)
        for _, outputs in results[1:]:
            assert np.abs(outputs - results[0][1]).max() <= 1e-12 * scale
    assert {STATUS_IMPLAUSIBLE_INPUT, STATUS_NOT_FINITE} <= seen
    assert any(s >= 0 for s in seen)
