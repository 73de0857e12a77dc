"""The joints' viscous damping, Coulomb friction and the drives' effort limits act in the plant,
as the closed forms of a rotor under a velocity servo say. The rotor: one joint about the
gravity axis carrying a rigid body, so that nothing but the drive and the joint's own losses
acts on it: J theta_dd = sat(Lambda (u - theta_d)) - b theta_d - tau_c sign(theta_d)."""

from __future__ import annotations

import numpy as np
import pytest

import modelgen
from modelgen.model.arm import arm_from_dict
from modelgen.sim.drive import Drive
from modelgen.sim.plant import Plant
from modelgen.sim.plant_rhs import JOINT_FRICTION_BAND, joint_parameters

LAMBDA = 2.0          # N m s/rad
INERTIA = 0.05        # kg m^2 about the axis: drive 0.01 + body 0.04


def _rotor(**joint):
    data = {"name": "rotor", "gravity": [0.0, 0.0, -9.81],
            "chain": [{"type": "joint", "name": "theta1", "axis": [0, 0, 1],
                       "drive_inertia": 0.01, **joint},
                      {"type": "body", "name": "disc", "mass": 1.0,
                       "inertia": [[0.04, 0, 0], [0, 0.04, 0], [0, 0, 0.04]]}],
            "end_effector": {"point": [0.0, 0.0, 0.0]}}
    return modelgen.derive(arm_from_dict(data), use_cache=False)


def _settled_rate(model, u: float, seconds: float = 3.0, compiled: bool = False) -> float:
    plant = Plant(model, None, Drive.velocity_servo({"theta1": LAMBDA}), period=0.01,
                  compiled=compiled)
    q, qd = np.zeros(1), np.zeros(1)
    for _ in range(int(round(seconds / 0.01))):
        qs, qds = plant.advance(q, qd, np.array([u]))
        q, qd = qs[-1], qds[-1]
    return float(qd[0])


def test_the_rotors_inertia_is_what_the_closed_forms_assume():
    model = _rotor()
    assert np.reshape(model.mass_matrix(np.zeros(1)), (1, 1))[0, 0] == pytest.approx(INERTIA)


def test_without_losses_the_servo_reaches_the_command():
    assert _settled_rate(_rotor(), 1.0) == pytest.approx(1.0, rel=1e-6)


@pytest.mark.parametrize("compiled", [False, pytest.param(True, marks=pytest.mark.needs_cc)])
def test_viscous_damping_and_coulomb_friction_lower_the_settled_rate(compiled):
    b, tau_c, u = 0.5, 0.3, 1.0
    rate = _settled_rate(_rotor(damping=b, friction=tau_c), u, compiled=compiled)
    # Lambda (u - w) = b w + tau_c
    assert rate == pytest.approx((LAMBDA * u - tau_c) / (LAMBDA + b), rel=1e-5)


def test_friction_above_the_servos_torque_holds_the_joint_in_its_band():
    tau_c, u = 1.0, 0.2      # Lambda u = 0.4 N m < tau_c: the joint sticks
    rate = _settled_rate(_rotor(friction=tau_c), u)
    # in the band, friction is linear: Lambda (u - w) = tau_c w / band
    assert rate == pytest.approx(LAMBDA * u / (LAMBDA + tau_c / JOINT_FRICTION_BAND), rel=1e-4)
    assert abs(rate) < JOINT_FRICTION_BAND


def test_the_effort_limit_caps_the_drive():
    u = 1.0
    # below the limit: Lambda (u - w) = b w at w = 0.8, a torque of 0.4 N m < 0.6 N m
    free = _settled_rate(_rotor(damping=0.5, limits={"effort": 0.6}), u)
    assert free == pytest.approx(LAMBDA * u / (LAMBDA + 0.5), rel=1e-5)
    # at the limit: the drive gives 0.5 N m against b w, so w = 0.5 / 2 (the servo would ask
    # Lambda (u - w) = 1.5 N m there)
    limited = _settled_rate(_rotor(damping=2.0, limits={"effort": 0.5}), u)
    assert limited == pytest.approx(0.5 / 2.0, rel=1e-5)


def test_absent_numbers_are_off():
    params = joint_parameters(_rotor())
    assert params[0] == 0.0 and params[1] == 0.0 and params[2] >= 1e30
