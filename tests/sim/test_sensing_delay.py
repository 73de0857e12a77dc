"""A sensing delay (``sensing_delay`` in an experiments file): the controller is given the
plant's readings of an earlier sample, in the simulated loop and in its linearization, which
predicts the delayed nonlinear loop as it does the undelayed one."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from modelgen.control import ReferenceController
from modelgen.errors import ExperimentError
from modelgen.model.catalogue import ARMS_DIR
from modelgen.model.yamlfile import load_yaml
from modelgen.sim.experiment_file import experiments_from_dict
from modelgen.sim.linearize import experiment_named, linearize_experiment
from modelgen.sim.simulate import ConstantReference, State, simulate

ARM = ARMS_DIR / "adam.yaml"
EXPERIMENTS = ARMS_DIR / "adam-experiments.yaml"


class _Recording(ReferenceController):
    """The reference controller, recording the joints and force it is given."""

    def step(self, t, theta, e, f_n, p_d, f_d):
        self.seen.append((np.array(theta), float(f_n)))
        return super().step(t, theta, e, f_n, p_d, f_d)

    def reset(self, theta=None, e=None):
        self.seen = []
        super().reset(theta, e)


@pytest.fixture(scope="module")
def zsup(adam_pipeline):
    return experiment_named(adam_pipeline.arm, "z-suppressed", EXPERIMENTS)


@pytest.mark.parametrize("delay", [1, 2])
def test_the_controller_sees_the_readings_of_earlier_samples(adam_pipeline, zsup, delay):
    exp = dataclasses.replace(zsup, settle=0.0, duration=0.1, sensing_delay=delay)
    from modelgen.sim.experiments import run_experiment

    ctl = _Recording(adam_pipeline.law.with_overrides(exp.gain_overrides))
    result = run_experiment(adam_pipeline.model, ctl, exp)
    nj = adam_pipeline.model.n_joints
    for k, (theta, f_n) in enumerate(ctl.seen):
        seen = max(k - delay, 0)
        np.testing.assert_array_equal(theta, result.q[seen, :nj])
        assert f_n == result.f_n[seen]
    assert not np.array_equal(result.q[delay + 2, :nj], result.q[2, :nj])


def test_the_delayed_linear_loop_predicts_the_delayed_run(adam_pipeline, zsup):
    """As the undelayed test: a small perturbation of the fixed point, propagated by the
    delayed closed loop (its state holds the previous sample's readings, started at the
    first's), against the nonlinear loop over 30 samples with the same delay; the undelayed
    loop's prediction misses that run (the delay matters at this size)."""
    exp = dataclasses.replace(zsup, sensing_delay=1)
    lin = linearize_experiment(adam_pipeline, exp)
    plain = linearize_experiment(adam_pipeline, zsup)
    assert lin.closed_loop.shape[0] == plain.closed_loop.shape[0] + adam_pipeline.model.n + 1
    assert lin.closed_loop_names[-1] == "f_n[k-1]"
    model, op = adam_pipeline.model, lin.operating_point
    law = adam_pipeline.law.with_overrides(exp.gain_overrides)
    dq = np.zeros(model.n)
    dq[model.coordinates.index("dz5")] = 2e-7
    dq[model.coordinates.index("theta2")] = 2e-6
    steps = 30
    result = simulate(model, ReferenceController(law), wall=exp.wall, drive=exp.drive,
                      duration=op.t + steps * exp.period, period=exp.period,
                      reference=ConstantReference(tuple(op.p_d), op.f_d),
                      initial_state=State(op.q + dq, np.zeros(model.n)), start_time=op.t,
                      rtol=1e-10, atol=1e-14, sensing_delay=1)
    nx = 2 * model.n
    x = np.zeros(lin.closed_loop.shape[0])
    x[:model.n] = dq
    x[-(model.n + 1):] = lin.C @ x[:nx]       # y[k-1] at k = 0: the first reading
    simulated = result.q - op.q

    def error(closed_loop, x):
        predicted = [x]
        for _ in range(steps):
            x = closed_loop @ x
            predicted.append(x)
        predicted = np.array(predicted)[:, :model.n]
        return np.abs(predicted - simulated).max(axis=0) / np.abs(predicted).max(axis=0)

    err = error(lin.closed_loop, x)
    assert err.max() < 0.02, dict(zip(model.coordinates, err, strict=True))
    undelayed = np.zeros(plain.closed_loop.shape[0])
    undelayed[:model.n] = dq
    assert error(plain.closed_loop, undelayed).max() > 0.1


@pytest.mark.parametrize("value", [-1, 11, 0.5, True, "1"])
def test_a_bad_delay_is_refused_naming_the_field(value):
    data = load_yaml(EXPERIMENTS)
    data["arm"] = str(ARM)
    data["experiments"]["y"]["sensing_delay"] = value
    with pytest.raises(ExperimentError, match=r"experiments\.y\.sensing_delay: must be a whole "
                                              r"number of samples from 0 to 10"):
        experiments_from_dict(data)
