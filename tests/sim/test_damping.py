"""Structural damping of elastic links (stiffness-proportional, D = sum beta_l K_l): the damping
matrix, the decay of a free vibration against the requested ratio (logarithmic decrement),
the energy balance, the modes, and experiment y without wall friction."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
import pytest
import scipy.integrate
import scipy.signal
import sympy as sp
import yaml
from helpers import free_swing_energy

import modelgen
from modelgen.analysis.modes import deflection_modes
from modelgen.errors import ArmError
from modelgen.model import catalogue

EI5, LE5, M5 = 100.8, 0.394, 0.5  # ADAM's link 5: N m^2, m, kg


def _single_link(**extra: Any) -> modelgen.Arm:
    """ADAM's link 5 alone, clamped at its root (a locked joint), a massless wrist after it."""
    return modelgen.arm_from_dict({
        "name": "damped_link", "gravity": [0.0, 0.0, 0.0],
        "chain": [{"type": "joint", "name": "root", "axis": [0, 0, 1], "fixed_angle": 0.0},
                  {"type": "elastic_link", "name": "link5", "length": 0.5,
                   "elastic_length": LE5, "EI": EI5, "tip_mass": M5, **extra},
                  {"type": "joint", "name": "wrist", "axis": [0, 0, 1], "drive_inertia": 0.01}],
        "end_effector": {"point": [0.0, 0.0, 0.0]}})


def _adam(**extra: Any) -> modelgen.Arm:
    """ADAM with ``extra`` keys on both elastic links."""
    text = (catalogue.ARMS_DIR / "adam.yaml").read_text()
    for defl in ("[dy3, dz3]", "[dy5, dz5]"):
        assert text.count(f"deflections: {defl}") == 1
        keys = "".join(f"{k}: {v}\n    " for k, v in extra.items())
        text = text.replace(f"deflections: {defl}", f"{keys}deflections: {defl}")
    return modelgen.arm_from_dict(yaml.safe_load(text))


def test_no_damping_by_default(adam_model: modelgen.Model) -> None:
    q = np.array([0.1, 0.5, -0.4, 1e-3, -2e-3, 3e-3, 1e-3])
    assert not adam_model.damping_matrix(q).any()
    assert adam_model.symbolic.damping_matrix.is_zero_matrix


def test_rayleigh_beta_is_stiffness_proportional() -> None:
    beta = 2.0e-3
    model = modelgen.derive(_single_link(rayleigh_beta=beta), use_cache=False)
    q = np.array([0.3, 1e-3, -1e-3])
    k = 3.0 * EI5 / LE5**3
    np.testing.assert_allclose(model.damping_matrix(q), np.diag([0.0, beta * k, beta * k]),
                               rtol=1e-12)
    symbolic = model.symbolic.damping_matrix - beta * model.symbolic.stiffness_matrix
    assert all(abs(float(x)) < 1e-9 for x in sp.Matrix(symbolic))


def _peaks_ratio(t: np.ndarray, x: np.ndarray) -> float:
    """The damping ratio from the logarithmic decrement of the peaks of ``x``:
    delta = ln(x_k / x_{k+n}) / n, zeta = delta / sqrt(4 pi^2 + delta^2)."""
    idx, _ = scipy.signal.find_peaks(x)
    peaks = x[idx]
    assert len(peaks) >= 6
    delta = math.log(peaks[0] / peaks[-1]) / (len(peaks) - 1)
    return delta / math.sqrt(4.0 * math.pi**2 + delta * delta)


@pytest.mark.slow
@pytest.mark.parametrize("rod", [{}, {"density": 7850.0, "diameter": 0.010}])
def test_free_vibration_decays_at_the_requested_ratio(rod: dict) -> None:
    """damping_ratio is the ratio of the link's own first mode: a free vibration of the link
    alone decays with that logarithmic decrement (integrated, peaks measured), and the modes
    report it with the damped frequency f sqrt(1 - zeta^2)."""
    zeta = 0.02
    model = modelgen.derive(_single_link(damping_ratio=zeta, **rod), use_cache=False)
    modes = deflection_modes(model, np.zeros(model.n))
    np.testing.assert_allclose(modes.damping_ratios, [zeta, zeta], rtol=1e-9)
    np.testing.assert_allclose(modes.damped_frequencies_hz,
                               modes.frequencies_hz * math.sqrt(1.0 - zeta**2), rtol=1e-9)
    n = model.n

    def rhs(_t: float, x: np.ndarray) -> np.ndarray:
        return np.concatenate([x[n:], model.forward_dynamics(x[:n], x[n:])])

    period = 1.0 / modes.frequencies_hz[0]
    x0 = np.zeros(2 * n)
    x0[1] = 1e-3  # dy: a tip deflection of 1 mm, released at rest
    t = np.linspace(0.0, 8.0 * period, 1601)
    sol = scipy.integrate.solve_ivp(rhs, (0.0, t[-1]), x0, t_eval=t, rtol=1e-10, atol=1e-13,
                                    method="DOP853")
    assert sol.success
    assert _peaks_ratio(sol.t, sol.y[1]) == pytest.approx(zeta, rel=2e-3)


@pytest.mark.slow
@pytest.mark.parametrize("zeta", [0.0, 0.01])
def test_energy_balance(zeta: float) -> None:
    """ADAM swinging freely under gravity from a deflected posture: without damping the total
    energy is conserved; with damping it decays monotonically, by exactly the dissipated
    work integral of qd^T D qd."""
    model = modelgen.derive(_adam(damping_ratio=zeta) if zeta else catalogue.adam())
    n = model.n
    q0 = np.concatenate([np.radians([0.0, 30.0, -30.0]), [2e-3, -1e-3, 2e-3, 1e-3]])
    sol, energy, scale = free_swing_energy(model, q0, 0.3, 601)
    if not zeta:
        assert np.ptp(energy) < 1e-7 * scale
        return
    assert np.all(np.diff(energy) < 1e-9 * scale)
    power = np.array([x[n:] @ model.damping_matrix(x[:n]) @ x[n:] for x in sol.y.T])
    dissipated = scipy.integrate.trapezoid(power, sol.t)
    at_rest = model.potential_energy(q0)  # the released posture's energy, at rest
    assert dissipated > 1e-3 * (energy[0] - at_rest + 1e-3)
    assert energy[0] - energy[-1] == pytest.approx(dissipated, rel=1e-3)


def _y_without_friction(arm: modelgen.Arm, duration: float) -> Any:
    """Experiment y with mu = 0 on ``arm``, the reference controller in the loop."""
    from modelgen.control.reference import ReferenceController
    from modelgen.pipeline import build_pipeline
    from modelgen.sim.experiment_file import load_experiments
    from modelgen.sim.experiments import run_experiment

    exp = load_experiments(catalogue.ARMS_DIR / "adam-experiments.yaml")["y"]
    exp = dataclasses.replace(exp, duration=duration,
                              wall=dataclasses.replace(exp.wall, friction=0.0))
    pipe = build_pipeline(arm)
    controller = ReferenceController(pipe.law.with_overrides(exp.gain_overrides))
    return run_experiment(pipe.model, controller, exp)


def _swings(res: Any, starts: Any) -> list[float]:
    """The force's peak-to-peak [N] over one second from each start [s]."""
    return [float(np.ptp(res.f_n[(res.t >= a) & (res.t < a + 1.0)])) for a in starts]


@pytest.mark.slow
def test_experiment_y_without_friction_needs_more_than_one_percent_damping() -> None:
    """Experiment y with mu = 0: without wall friction nothing but structural damping damps
    the force loop's 22 Hz mode of the arm on the wall, which grows (doubling each second
    undamped). At 1 % of each link's own first mode the growth slows but contact is still lost
    (near 6.6 s; undamped near 4.9 s): 1 % is not enough. At 5 % the arm stays on the wall and the
    force oscillation decays; so it does with stiffness-proportional damping of 2 % at the
    arm's first locked-joint mode (beta = 2 zeta / omega_1)."""
    lost = _y_without_friction(_adam(damping_ratio=0.01), 8.0)
    contact = lost.f_n[lost.t >= 0.3] > 1e-9
    assert not contact.all()
    assert lost.t[lost.t >= 0.3][~contact][0] > 5.5  # s: later than without damping
    for extra in ({"damping_ratio": 0.05}, None):
        if extra is None:  # 2 % at the first locked mode of the undamped arm at the start
            model = modelgen.derive(catalogue.adam())
            q0 = np.concatenate([np.radians([0.0, 30.0, -30.0]), np.zeros(4)])
            omega_1 = 2 * math.pi * deflection_modes(model, q0).frequencies_hz[0]
            extra = {"rayleigh_beta": 2 * 0.02 / omega_1}
        res = _y_without_friction(_adam(**extra), 3.0)
        assert res.f_n[res.t >= 0.3].min() > 1.0, extra  # N: in contact throughout
        swing = _swings(res, (1.0, 2.0))
        assert swing[1] < 0.8 * swing[0], extra


@pytest.mark.parametrize("extra, message", [
    ({"damping_ratio": 0.01, "rayleigh_beta": 1e-3}, "rayleigh_beta: give either"),
    ({"damping_ratio": 2.0}, "damping_ratio: must be at most 1"),
    ({"rayleigh_beta": -1.0}, "rayleigh_beta: must not be negative"),
    ({"density": 7850.0}, "density: needs a section"),
    ({"diameter": 0.01}, "diameter: a section gives the rod a mass only with 'density'"),
    ({"mass_per_length": 1.0, "density": 7850.0}, "density: give either 'mass_per_length'"),
    ({"density": 7850.0, "diameter": 0.01, "area": 1e-4}, "area: give either 'diameter'"),
    ({"density": 1e306, "diameter": 100.0}, "density: the rod's mass or rotary inertia"),
    ({"density": 1.0, "diameter": 1e200}, "diameter: must be at most 1000 m"),
    ({"density": 7850.0, "area": 1e-4, "second_moments": {"y": 1e-9}},
     "second_moments.z: missing required field"),
])
def test_bad_damping_and_rod_keys_are_named(extra: dict, message: str) -> None:
    with pytest.raises(ArmError, match=message):
        _single_link(**extra)
