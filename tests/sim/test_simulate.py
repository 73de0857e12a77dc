"""The closed-loop plant: wall and friction laws, energy, statics, drives, convergence."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import optimize

from modelgen import arm_from_dict, derive
from modelgen.model.catalogue import adam, flexible_chain, single_link
from modelgen.sim.drive import Drive
from modelgen.sim.equilibrium import static_deflections, static_equilibrium, touching_posture
from modelgen.sim.merit import figures_of_merit
from modelgen.sim.plant import Plant
from modelgen.sim.simulate import ConstantReference, State, energy, simulate
from modelgen.sim.wall import Wall, generalised_wall_force

LAMBDA = {"theta1": 300.0, "theta2": 300.0, "theta4": 75.0}
ADAM_WALL = Wall((0.0, 1.0, 0.0), 0.375, 1.0e4, 0.2, 1.0e-3)
NOMINAL = np.radians([0.0, 30.0, -30.0])


@pytest.fixture(scope="module")
def model():
    return derive(adam(), use_cache=False)


@pytest.fixture(scope="module")
def q_touch(model):
    return touching_posture(model, ADAM_WALL, NOMINAL)


class Zero:
    """No command."""

    def reset(self, theta, e):
        pass

    def step(self, t, theta, e, f_n, p_d, f_d):
        return np.zeros(len(theta))


class Constant:
    def __init__(self, u):
        self.u = np.asarray(u, dtype=float)

    def reset(self, theta, e):
        pass

    def step(self, t, theta, e, f_n, p_d, f_d):
        return self.u.copy()


class HybridP:
    """A memoryless hybrid law (the paper's Eq. 22 with K_ti = K_fi = 0, no suppression):
    position P along the wall, force P along the normal."""

    def __init__(self, model, gains, k_tp=4.0, k_fp=0.4, normal=(0.0, 1.0, 0.0)):
        self.model, self.k_tp, self.k_fp = model, k_tp, k_fp
        self.lam = np.array([gains[j] for j in model.joint_names])
        self.n = np.asarray(normal)

    def reset(self, theta, e):
        pass

    def command(self, q, p_d, f_d, f_n):
        p = self.model.end_effector_position(q)
        j = self.model.end_effector_jacobian(q)[:, :self.model.n_joints]
        tangent = np.eye(3) - np.outer(self.n, self.n)
        return (np.linalg.solve(j, tangent @ (self.k_tp * (p_d - p)))
                + (j.T @ self.n) * self.k_fp * (f_d - f_n) / self.lam)

    def step(self, t, theta, e, f_n, p_d, f_d):
        return self.command(np.concatenate([theta, e]), p_d, f_d, f_n)


# ---- the wall: penetration, force law, friction band ------------------------------------------


def test_wall_force_law_is_unilateral_along_the_normal():
    wall = Wall((0.0, 2.0, 0.0), 0.375, 1.0e4)
    assert wall.normal == (0.0, 1.0, 0.0)
    assert wall.penetration([0.0, 0.376, 0.0]) == pytest.approx(1e-3)
    assert wall.normal_force([0.3, 0.376, -1.0]) == pytest.approx(10.0)
    np.testing.assert_allclose(wall.contact_force([0.0, 0.376, 0.0]), [0.0, -10.0, 0.0])
    assert wall.normal_force([0.0, 0.374, 0.0]) == 0.0          # outside: no pull
    np.testing.assert_array_equal(wall.contact_force([0.0, 0.374, 0.0]), np.zeros(3))
    assert wall.energy([0.0, 0.377, 0.0]) == pytest.approx(0.5 * 1e4 * 2e-3 ** 2)
    tilted = Wall((1.0, 1.0, 0.0), 0.0, 100.0)
    p = np.array([0.01, 0.01, 0.0])                              # depth 0.02 / sqrt(2)
    np.testing.assert_allclose(tilted.contact_force(p), -100 * 0.01 * np.array([1, 1, 0]))


def test_friction_saturates_outside_the_band_and_is_linear_inside():
    wall = Wall((0.0, 1.0, 0.0), 0.0, 1.0e4, friction=0.2, friction_band=1e-3)
    p = np.array([0.0, 1e-3, 0.0])                               # f_n = 10 N
    fast = wall.friction_force(p, [0.3, 5.0, 0.4])              # normal velocity ignored
    np.testing.assert_allclose(fast, -2.0 * np.array([0.6, 0.0, 0.8]))
    slow = wall.friction_force(p, [0.0, -1.0, 4e-4])
    np.testing.assert_allclose(slow, [0.0, 0.0, -2.0 * 0.4])     # mu f_n v_t / band
    at_band = wall.friction_force(p, [1e-3, 0.0, 0.0])
    np.testing.assert_allclose(at_band, [-2.0, 0.0, 0.0])
    np.testing.assert_array_equal(wall.friction_force([0, -1e-3, 0], [1, 0, 0]), np.zeros(3))
    with pytest.raises(ValueError):
        Wall((0.0, 0.0, 0.0))
    with pytest.raises(ValueError):
        Wall(friction_band=0.0)


def test_plant_dynamics_match_the_model_with_numpy_contact_forces(model, q_touch):
    """The SX right-hand side against M^-1 (tau + J^T (F + F_f) - h - g - dV/dq) in NumPy."""
    plant = Plant(model, ADAM_WALL, Drive.velocity_servo(LAMBDA), period=0.01)
    rng = np.random.default_rng(3)
    for _ in range(5):
        q = q_touch + rng.normal(scale=[0.02, 0.02, 0.02, 1e-3, 1e-3, 1e-3, 1e-3])
        q[1] += 0.01                                             # into the wall
        qd = rng.normal(scale=0.05, size=model.n)
        u = rng.normal(scale=0.1, size=3)
        tau = np.zeros(model.n)
        tau[:3] = plant.gains * (u - qd[:3])
        tau += generalised_wall_force(model, ADAM_WALL, q, qd)
        expected = model.forward_dynamics(q, qd, tau)
        np.testing.assert_allclose(plant.acceleration(q, qd, u), expected, rtol=1e-9,
                                   atol=1e-9 * np.abs(expected).max())


# ---- energy ----------------------------------------------------------------------------------


def test_energy_is_conserved_without_servo_friction_or_control(model, q_touch):
    """Free drive, frictionless penalty wall: the arm swings under gravity and hits the wall."""
    wall = Wall((0.0, 1.0, 0.0), 0.375, 1.0e4, friction=0.0)
    qd0 = np.array([0.3, 0.5, 0.4, 0.01, -0.02, 0.01, 0.03])
    res = simulate(model, Zero(), wall=wall, drive=Drive.free(), duration=2.0, period=0.01,
                   initial_state=State(q_touch, qd0), rtol=1e-10, atol=1e-13)
    assert res.f_n.max() > 10.0                                  # it did press into the wall
    e = np.array([energy(model, q, qd, wall) for q, qd in zip(res.q, res.qd, strict=True)])
    scale = max(model.kinetic_energy(q, qd) for q, qd in zip(res.q, res.qd, strict=True))
    assert np.ptp(e) / scale < 1e-7


@pytest.mark.slow
def test_energy_is_conserved_for_a_free_spatial_chain():
    """No wall: the drift is the integrator's (BDF) numerical dissipation and shrinks with the
    tolerance."""
    chain = derive(flexible_chain(2), use_cache=False)
    q0 = np.array([0.3, -0.4, 0.01, -0.02, 0.005, 0.01])
    qd0 = np.array([1.0, -0.5, 0.0, 0.1, 0.0, -0.1])

    def drift(rtol):
        res = simulate(chain, Zero(), wall=None, drive=Drive.free(), duration=1.0, period=0.01,
                       initial_state=State(q0, qd0), rtol=rtol, atol=rtol * 1e-3)
        e = np.array([energy(chain, q, qd) for q, qd in zip(res.q, res.qd, strict=True)])
        kinetic = max(chain.kinetic_energy(q, qd) for q, qd in zip(res.q, res.qd, strict=True))
        return np.ptp(e) / kinetic

    loose, tight = drift(1e-8), drift(1e-10)
    assert tight < 1e-5
    assert tight < 0.1 * loose


def test_servo_and_friction_only_dissipate(model, q_touch):
    """tau = -Lambda theta_dot and friction: the total energy never grows."""
    qd0 = np.array([0.1, 0.3, -0.2, 0.0, 0.02, 0.0, -0.02])
    res = simulate(model, Zero(), wall=ADAM_WALL, drive=Drive.velocity_servo(LAMBDA),
                   duration=0.5, period=0.01, initial_state=State(q_touch, qd0), rtol=1e-9,
                   atol=1e-12)
    e = np.array([energy(model, q, qd, ADAM_WALL) for q, qd in zip(res.q, res.qd, strict=True)])
    assert res.f_n.max() > 0
    assert np.all(np.diff(e) < 1e-9)
    assert e[-1] < e[0] - 1e-3


# ---- statics -----------------------------------------------------------------------------------


def _pusher():
    """One joint about z, one elastic link along x bending in y, the end-effector at its tip."""
    return derive(arm_from_dict({
        "name": "pusher", "gravity": [0.0, 0.0, 0.0],
        "chain": [{"type": "joint", "name": "theta1", "axis": [0, 0, 1], "drive_inertia": 0.01},
                  {"type": "elastic_link", "name": "link1", "length": 0.5,
                   "elastic_length": 0.359, "EI": 288.1, "tip_mass": 0.7, "bending": ["y"],
                   "deflections": ["dy1"]}],
        "end_effector": {"point": [0.0, 0.0, 0.0]}}), use_cache=False)


def _pusher_by_hand(tau, wall_offset=0.0, k_e=1e4):
    """Moment balance of the pusher against the wall y = offset, from its geometry
    p = (L c - dy s, L s + dy c): tau = f_n (L c - dy s), k dy = -f_n c, f_n = k_e (p_y - off)."""
    length, k = 0.5, 3 * 288.1 / 0.359 ** 3

    def eqs(x):
        th, dy, fn = x
        c, s = math.cos(th), math.sin(th)
        return [tau - fn * (length * c - dy * s), k * dy + fn * c,
                fn - k_e * (length * s + dy * c - wall_offset)]

    return optimize.fsolve(eqs, [0.0, 0.0, tau / length], xtol=1e-14)


def test_static_equilibrium_of_a_link_pushed_by_a_constant_torque():
    pusher = _pusher()
    wall = Wall((0.0, 1.0, 0.0), 0.0, 1.0e4, friction=0.2)
    th, dy, fn = _pusher_by_hand(2.5)
    sol = static_equilibrium(pusher, wall, [0.0], None, lambda q: [2.5])
    assert sol.f_n == pytest.approx(fn, rel=1e-9)
    assert fn == pytest.approx(2.5 / 0.5, rel=1e-3)              # the rigid-link moment balance
    np.testing.assert_allclose(sol.q, [th, dy], rtol=1e-8)
    assert sol.residual < 1e-9


def test_newton_finds_a_closed_form_root_and_reports_none_without_one():
    from modelgen.sim.equilibrium import newton_root

    root = newton_root(lambda x: np.array([x[0] ** 3 - 8.0, x[0] + x[1] - 5.0]),
                       np.array([1.0, 0.0]))
    np.testing.assert_allclose(root, [2.0, 3.0], rtol=1e-9)  # the last step within 1e-10
    assert newton_root(lambda x: np.array([x[0] ** 2 + 1.0]), np.array([0.5])) is None
    assert newton_root(lambda x: np.array([np.nan]), np.array([0.0])) is None


def test_the_static_equilibrium_is_hybrs_where_newton_gives_up(monkeypatch):
    """With Newton's method out of the way the solution comes from SciPy's hybr, and equals
    Newton's."""
    from modelgen.sim import equilibrium

    pusher = _pusher()
    wall = Wall((0.0, 1.0, 0.0), 0.0, 1.0e4, friction=0.2)
    newton = static_equilibrium(pusher, wall, [0.0], None, lambda q: [2.5])
    monkeypatch.setattr(equilibrium, "newton_root", lambda *a, **k: None)
    hybr = static_equilibrium(pusher, wall, [0.0], None, lambda q: [2.5])
    np.testing.assert_allclose(hybr.q, newton.q, rtol=1e-9, atol=1e-12)
    assert hybr.f_n == pytest.approx(newton.f_n, rel=1e-9)


@pytest.mark.slow
def test_settled_push_matches_the_static_equilibrium():
    """A constant velocity command against the servo presses with tau = Lambda u at rest."""
    pusher = _pusher()
    wall = Wall((0.0, 1.0, 0.0), 0.0, 1.0e4, friction=0.2)
    lam, tau = 10.0, 2.5
    res = simulate(pusher, Constant([tau / lam]), wall=wall,
                   drive=Drive.velocity_servo({"theta1": lam}), duration=1.0, period=0.01,
                   initial_state=np.zeros(2))
    sol = static_equilibrium(pusher, wall, [0.0], None, lambda q: [tau])
    assert res.f_n[-1] == pytest.approx(sol.f_n, rel=5e-3)
    assert res.f_n[-1] == pytest.approx(_pusher_by_hand(tau)[2], rel=5e-3)


def test_settled_adam_under_a_force_loop_matches_the_static_equilibrium(model, q_touch):
    """ADAM under a memoryless hybrid law settles where g + dV/dq - J^T F = Lambda u(q)."""
    law = HybridP(model, LAMBDA)
    p0 = model.end_effector_position(q_touch)
    ref = ConstantReference(tuple(p0), 10.0)
    res = simulate(model, law, wall=ADAM_WALL, drive=Drive.velocity_servo(LAMBDA),
                   duration=2.5, period=0.01, reference=ref, initial_state=q_touch)

    def torque(q):
        f_n = ADAM_WALL.normal_force(model.end_effector_position(q))
        return law.lam * law.command(q, p0, 10.0, f_n)

    sol = static_equilibrium(model, ADAM_WALL, q_touch[:3], q_touch[3:], torque)
    assert 0.5 < sol.f_n < 10.0                     # a velocity servo with K_fi = 0 falls short
    assert res.f_n[-1] == pytest.approx(sol.f_n, rel=5e-3)
    np.testing.assert_allclose(res.q[-1], sol.q, atol=1e-5)


def test_static_deflection_of_a_horizontal_cantilever():
    """Tip sag m g l^3 / (3 EI) under gravity, with the joints held."""
    link = derive(single_link(gravity=(0.0, -9.81, 0.0)), use_cache=False)
    e = static_deflections(link, np.zeros(link.n_joints))
    sag = 0.7 * 9.81 * 0.359 ** 3 / (3 * 288.1)
    np.testing.assert_allclose(e, [-sag, 0.0], atol=1e-15)


def test_touching_posture_touches_with_zero_force_and_static_deflections(model, q_touch):
    p = model.end_effector_position(q_touch)
    assert abs(p[1] - 0.375) < 1e-12
    assert ADAM_WALL.normal_force(p) < 1e-8
    elastic_rows = (model.gravity_vector(q_touch) + model.elastic_force(q_touch))[3:]
    np.testing.assert_allclose(elastic_rows, 0.0, atol=1e-9)
    assert np.abs(np.degrees(q_touch[:3] - NOMINAL)).max() < 0.1


# ---- drives ------------------------------------------------------------------------------------


class Sines:
    def reset(self, theta, e):
        pass

    def step(self, t, theta, e, f_n, p_d, f_d):
        return 0.05 * np.array([math.sin(3 * t), math.cos(2 * t), -math.sin(5 * t)])


def test_ideal_servo_joints_follow_the_integral_of_the_command(model, q_touch):
    res = simulate(model, Sines(), wall=ADAM_WALL, drive=Drive.ideal(), duration=0.5,
                   period=0.01, initial_state=q_touch, output_substeps=4)
    integral = q_touch[:3] + np.vstack([np.zeros(3),
                                        np.cumsum(res.theta_dot_com[:-1] * 0.01, axis=0)])
    np.testing.assert_allclose(res.theta, integral, rtol=0, atol=1e-12)
    np.testing.assert_allclose(res.qd[:, :3], res.theta_dot_com, atol=0)
    assert res.f_n.max() > 1.0


def test_ideal_servo_is_the_limit_of_a_stiff_velocity_servo(model, q_touch):
    """Lambda -> infinity: the deflections (and their rate jumps) converge to the ideal drive."""
    ideal = simulate(model, Sines(), wall=ADAM_WALL, drive=Drive.ideal(), duration=0.3,
                     period=0.01, initial_state=q_touch, output_substeps=4)
    stiff = simulate(model, Sines(), wall=ADAM_WALL,
                     drive=Drive.velocity_servo(dict.fromkeys(LAMBDA, 1e5)), duration=0.3,
                     period=0.01, initial_state=q_touch, output_substeps=4)
    excursion = np.abs(ideal.fine.q - q_touch).max(axis=0)
    error = np.abs(stiff.fine.q - ideal.fine.q).max(axis=0)
    assert np.all(error < 0.02 * excursion)


def test_zero_order_hold_and_sample_grid(model, q_touch):
    seen = []

    class Recorder(Zero):
        def step(self, t, theta, e, f_n, p_d, f_d):
            seen.append((t, f_d))
            return np.zeros(3)

    res = simulate(model, Recorder(), wall=ADAM_WALL, drive=Drive.velocity_servo(LAMBDA),
                   duration=0.05, period=0.01, start_time=-0.03, initial_state=q_touch,
                   reference=ConstantReference((0.0, 0.0, 0.0), 4.0))
    np.testing.assert_allclose(res.t, np.linspace(-0.03, 0.05, 9), atol=1e-15)
    np.testing.assert_allclose([s[0] for s in seen], res.t)
    assert all(s[1] == 4.0 for s in seen)
    assert res.column("theta2_com").shape == (9,)
    np.testing.assert_array_equal(res.column("dy3"), res.q[:, 3])
    np.testing.assert_array_equal(res.column("y"), res.p[:, 1])


def test_bad_inputs_are_rejected(model, q_touch):
    drive = Drive.velocity_servo(LAMBDA)
    with pytest.raises(ValueError, match="3 finite joint velocity commands"):
        simulate(model, Constant([1.0, 2.0]), wall=ADAM_WALL, drive=drive, duration=0.02,
                 period=0.01, initial_state=q_touch)
    with pytest.raises(ValueError, match="multiple of the period"):
        simulate(model, Zero(), wall=ADAM_WALL, drive=drive, duration=0.015, period=0.01,
                 initial_state=q_touch)
    with pytest.raises(ValueError, match="exactly the joints"):
        Plant(model, ADAM_WALL, Drive.velocity_servo({"theta1": 1.0}), period=0.01)


# ---- convergence -------------------------------------------------------------------------------


def test_figures_of_merit_converge_when_tolerances_or_steps_are_halved(model, q_touch):
    """A z step along the wall in contact (short): < 1 % change in the figures of merit."""
    law = HybridP(model, LAMBDA)
    p0 = model.end_effector_position(q_touch)

    class StepZ:
        def p_d(self, t):
            return p0 + (np.array([0.0, 0.0, 0.05]) if t >= 0 else 0.0)

        def f_d(self, t):
            return 10.0

    def merits(**kw):
        res = simulate(model, law, wall=ADAM_WALL, drive=Drive.velocity_servo(LAMBDA),
                       duration=1.0, period=0.01, reference=StepZ(), initial_state=q_touch,
                       start_time=-0.2, output_substeps=5, **kw)
        fom = figures_of_merit(res, windows=((0.0, 0.5), (0.5, 1.0)),
                               settled_window=(0.8, 1.0))
        values = {"f_n": fom.settled_force, "f_n_peak": fom.peak_force}
        for name in ("dz3", "dz5", "dy3"):
            d = fom.deflection(name)
            values.update({f"{name}_rms0": d.rms[0], f"{name}_rms1": d.rms[1],
                           f"{name}_peak": d.peak})
        return values

    base = merits()
    assert base["dz3_rms0"] > 1e-5                                # the motion excites dz
    for other in (merits(rtol=0.5e-7, atol=0.5e-10), merits(max_step=1e-3)):
        for key, value in base.items():
            assert other[key] == pytest.approx(value, rel=1e-2), key
    fine, finer = merits(max_step=1e-3), merits(max_step=5e-4)
    for key, value in fine.items():
        assert finer[key] == pytest.approx(value, rel=1e-2), key
