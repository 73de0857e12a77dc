"""Sensors in the loop: the readings the plant gives (quantised encoders, seeded noise, the
force filter, an unknown offset, a one-sample delay), an experiment's ``sensors:`` section
read and refused naming the field, and in the closed loop with the noise off the estimator's
deflections settling on the plant's within 1 %."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
import pytest
import yaml

from modelgen.control import ReferenceController
from modelgen.errors import ExperimentError
from modelgen.model import catalogue
from modelgen.model.measurement import measurement_model
from modelgen.sim.experiment_file import experiments_from_dict, load_experiments
from modelgen.sim.experiments import run_experiment
from modelgen.sim.sensed import SensedController
from modelgen.sim.sensed_options import SensedOptions

THETA = np.radians([0.0, 30.0, -30.0])
E = np.array([1e-5, -4e-4, 2e-5, -6e-4])


class Hold:
    """A controller that records what it is given and commands nothing."""

    def __init__(self) -> None:
        self.seen: list[tuple] = []

    def reset(self, theta: Any = None, e: Any = None) -> None:
        self.seen.clear()

    def step(self, t: float, theta: Any, e: Any, f_n: float, p_d: Any, f_d: float) -> Any:
        self.seen.append((np.array(theta), np.array(e), f_n))
        return np.zeros(3)


def _sensed(adam_pipeline: Any, **options: Any) -> tuple[SensedController, Hold]:
    inner = Hold()
    ctl = SensedController(inner, adam_pipeline.law, SensedOptions(**options), "test")
    ctl.reset()
    return ctl, inner


def test_noise_free_readings_are_h_with_quantised_encoders(adam_pipeline: Any) -> None:
    ctl, _ = _sensed(adam_pipeline, noise=0.0, estimator="static")
    theta = THETA + 1.234e-5
    gauges, encoders, force = ctl.readings(theta, E, 10.0)
    mm = measurement_model(adam_pipeline.model.arm)
    np.testing.assert_allclose(gauges, mm.gauge_matrix[:, 3:] @ E, rtol=1e-14)
    step = 2 * math.pi / 65536
    np.testing.assert_allclose(encoders, np.round(theta / step) * step, rtol=0, atol=1e-15)
    assert np.all(np.abs(encoders - theta) <= step / 2)
    assert np.linalg.norm(force) == pytest.approx(10.0, rel=1e-12)   # all three axes read


def test_the_force_filter_is_first_order_at_its_cutoff(adam_pipeline: Any) -> None:
    ctl, _ = _sensed(adam_pipeline, noise=0.0)
    ctl.readings(THETA, E, 0.0)
    T, fc = 0.01, 20.0
    b = math.exp(-2 * math.pi * fc * T)
    for k in range(1, 6):
        _, _, force = ctl.readings(THETA, E, 10.0)
        assert np.linalg.norm(force) == pytest.approx(10.0 * (1 - b**k), rel=1e-12)


def test_noise_is_seeded_and_scaled(adam_pipeline: Any) -> None:
    a, _ = _sensed(adam_pipeline, noise=1.0)
    b, _ = _sensed(adam_pipeline, noise=1.0)
    c, _ = _sensed(adam_pipeline, noise=1.0, seed=5)
    draws = [np.concatenate(ctl.readings(THETA, E, 10.0)[:1]) for ctl in (a, b, c)]
    np.testing.assert_array_equal(draws[0], draws[1])
    assert not np.array_equal(draws[0], draws[2])
    many = np.array([a.readings(THETA, E, 10.0)[0] for _ in range(400)])
    mm = measurement_model(adam_pipeline.model.arm)
    np.testing.assert_allclose(many.std(axis=0), 2e-6, rtol=0.15)
    np.testing.assert_allclose(many.mean(axis=0), mm.gauge_matrix[:, 3:] @ E, atol=3e-7)


def test_offset_and_delay_reach_the_controller(adam_pipeline: Any) -> None:
    ctl, inner = _sensed(adam_pipeline, noise=0.0, estimator="static", gauge_offset=1e-4,
                         delay=True)
    ctl.step(0.0, THETA, E, 10.0, np.zeros(3), 10.0)
    ctl.step(0.01, THETA, 2 * E, 10.0, np.zeros(3), 10.0)
    ctl.step(0.02, THETA, 3 * E, 10.0, np.zeros(3), 10.0)
    mm = measurement_model(adam_pipeline.model.arm)
    shift = np.linalg.pinv(mm.gauge_matrix[:, 3:]) @ np.full(4, 1e-4)
    np.testing.assert_allclose(inner.seen[0][1], E + shift, rtol=1e-9)
    np.testing.assert_allclose(inner.seen[1][1], E + shift, rtol=1e-9)      # a sample late
    np.testing.assert_allclose(inner.seen[2][1], 2 * E + shift, rtol=1e-9)


def test_experiment_sensors_are_read_and_refused_by_field() -> None:
    data = yaml.safe_load((catalogue.ARMS_DIR / "adam-experiments.yaml").read_text())
    data.pop("arm")
    data["defaults"]["wall"].update(normal=[0, 1, 0], offset=0.375)
    exps = experiments_from_dict(data, source="mine.yaml")
    assert exps["z-suppressed-sensed"].sensors == SensedOptions(estimator="kalman")
    data["experiments"]["z-suppressed-sensed"]["sensors"]["estimator"] = "ekf"
    with pytest.raises(ExperimentError, match=r"mine.yaml: experiments.z-suppressed-sensed."
                                              r"sensors.estimator: must be one of static"):
        experiments_from_dict(data, source="mine.yaml")
    data["experiments"]["z-suppressed-sensed"]["sensors"] = {"nois": 1}
    with pytest.raises(ExperimentError, match="did you mean 'noise'"):
        experiments_from_dict(data, source="mine.yaml")


@pytest.mark.slow
def test_noise_free_estimates_settle_on_the_plant_in_the_loop(adam_pipeline: Any) -> None:
    exps = load_experiments(catalogue.ARMS_DIR / "adam-experiments.yaml")
    exp = dataclasses.replace(exps["z-suppressed-sensed"], duration=1.0, settle=0.5)
    law = adam_pipeline.law.with_overrides(exp.resolved_gains(
        adam_pipeline.decomposition.free_deflections))
    trace = []

    class Recorded(SensedController):
        def step(self, t: float, theta: Any, e: Any, *rest: Any) -> Any:
            u = super().step(t, theta, e, *rest)
            trace.append((t, np.array(e), self.last.e.copy()))
            return u

    ctl = Recorded(ReferenceController(law), adam_pipeline.law, SensedOptions(noise=0.0),
                   exp.name)
    run_experiment(adam_pipeline.model, ctl, exp)
    late = [(e, est) for t, e, est in trace if t >= 0.5]
    scale = max(np.abs(e).max() for e, _ in late)
    assert scale > 1e-4                                    # the arm does deflect
    for e, est in late:
        assert np.abs(est - e).max() <= 0.01 * scale


def test_linearize_refuses_a_sensed_experiment(adam_pipeline: Any) -> None:
    from modelgen.errors import ModelgenError
    from modelgen.sim.linearize import linearize_experiment

    exps = load_experiments(catalogue.ARMS_DIR / "adam-experiments.yaml")
    with pytest.raises(ModelgenError, match="covers the full-state loop only"):
        linearize_experiment(adam_pipeline, exps["z-suppressed-sensed"])


@pytest.mark.slow
def test_the_kalman_loop_keeps_most_of_the_full_state_suppression(adam_pipeline: Any) -> None:
    from modelgen.sim.merit import figures_of_merit

    exps = load_experiments(catalogue.ARMS_DIR / "adam-experiments.yaml")
    free = adam_pipeline.decomposition.free_deflections
    rms = {}
    for name in ("z", "z-suppressed", "z-suppressed-sensed"):
        exp = exps[name]
        law = adam_pipeline.law.with_overrides(exp.resolved_gains(free))
        ctl: Any = ReferenceController(law)
        if exp.sensors is not None:
            ctl = SensedController(ctl, law, exp.sensors, name)
        fig = figures_of_merit(run_experiment(adam_pipeline.model, ctl, exp), name=name,
                               **exp.merit_arguments())
        rms[name] = {d.name: d.rms[1] for d in fig.deflections}       # 0.5-1 s
    for d in ("dz3", "dz5"):
        full = rms["z"][d] / rms["z-suppressed"][d]
        sensed = rms["z"][d] / rms["z-suppressed-sensed"][d]
        assert full > 5.0 and sensed >= 0.8 * full, (d, full, sensed)
