"""Rigid bodies with full inertia, prismatic joints, joint limits and a singular mass matrix:
the derived equations against closed forms and an independent NumPy reference."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
import scipy.integrate
import scipy.optimize
from helpers import NEEDS_CC, task_decompose

import modelgen
from modelgen.control.gains import default_limits
from modelgen.errors import ArmError, SingularMassMatrixError
from modelgen.model import catalogue
from modelgen.model.arm import arm_from_dict
from modelgen.model.elements import RigidBody

RNG = np.random.default_rng(20261216)
GRAVITY = 9.81


def derive(data: dict) -> modelgen.Model:
    return modelgen.derive(arm_from_dict(data), use_cache=False)


def random_inertia(rng: np.random.Generator, scale: float = 0.02) -> np.ndarray:
    """A random physical inertia (positive definite, triangle inequalities) with full
    off-diagonal terms: a random rotation of random principal moments."""
    a, b = rng.uniform(0.3, 1.0, 2)
    moments = scale * np.array([a + b, a + 1.0, b + 1.0])  # each below the sum of the others
    Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    return Q @ np.diag(moments) @ Q.T


def six(inertia: np.ndarray) -> list[float]:
    """[ixx, iyy, izz, ixy, ixz, iyz] of a 3x3 inertia."""
    J = inertia
    return [float(v) for v in (J[0, 0], J[1, 1], J[2, 2], J[0, 1], J[0, 2], J[1, 2])]


def unit(v: Any) -> np.ndarray:
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v)


def rodrigues(axis: Any, angle: float) -> np.ndarray:
    u = unit(axis)
    K = np.array([[0, -u[2], u[1]], [u[2], 0, -u[0]], [-u[1], u[0], 0]])
    return np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * K @ K


# ---- an independent reference: geometric Jacobians of the description ------------------------


class Reference:
    """Equations of motion of a chain of joints (revolute, prismatic), offsets and bodies,
    from the textbook geometric Jacobians (``Jv_k = u_k x (p - o_k)`` or ``u_k``,
    ``Jw_k = u_k``) built here from the description's plain data; the time derivatives of the
    Jacobians by central differences along ``q + t qd``."""

    def __init__(self, data: dict):
        self.chain = data["chain"]
        self.gravity = np.asarray(data.get("gravity", [0, 0, -GRAVITY]), dtype=float)
        self.n = sum(1 for e in self.chain if e["type"] == "joint")
        self.drive = np.array([e.get("drive_inertia", 0.0) for e in self.chain
                               if e["type"] == "joint"])

    def bodies(self, q: np.ndarray) -> list[tuple[float, np.ndarray, np.ndarray, np.ndarray,
                                                  np.ndarray, np.ndarray]]:
        """(mass, COM p, world inertia, Jv (3, n), Jw (3, n)) per body at ``q``."""
        R, p = np.eye(3), np.zeros(3)
        axes: list[tuple[str, np.ndarray, np.ndarray]] = []  # kind, world axis, origin
        out = []
        k = 0
        for e in self.chain:
            if e["type"] == "joint":
                u = R @ unit(e["axis"])
                kind = e.get("kind", "revolute")
                axes.append((kind, u, p.copy()))
                if kind == "prismatic":
                    p = p + u * q[k]
                else:
                    R = R @ rodrigues(e["axis"], q[k])
                k += 1
            elif e["type"] == "offset":
                p = p + R @ np.asarray(e.get("translation", [0, 0, 0]), dtype=float)
                rot = e.get("rotation")
                if rot:
                    R = R @ rodrigues(rot["axis"], rot["angle"])
            elif e["type"] == "body":
                c = p + R @ np.asarray(e.get("com", [0, 0, 0]), dtype=float)
                I_local = np.asarray(e.get("inertia", np.zeros((3, 3))), dtype=float)
                if I_local.shape == (6,):
                    ixx, iyy, izz, ixy, ixz, iyz = I_local
                    I_local = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
                Jv, Jw = np.zeros((3, self.n)), np.zeros((3, self.n))
                for j, (kind, u, o) in enumerate(axes):
                    if kind == "prismatic":
                        Jv[:, j] = u
                    else:
                        Jv[:, j] = np.cross(u, c - o)
                        Jw[:, j] = u
                out.append((float(e["mass"]), c, R @ I_local @ R.T, Jv, Jw))
        return out

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        M = np.diag(self.drive)
        for m, _, inertia, Jv, Jw in self.bodies(q):
            M = M + m * Jv.T @ Jv + Jw.T @ inertia @ Jw
        return M

    def bias(self, q: np.ndarray, qd: np.ndarray, dt: float = 1e-6) -> np.ndarray:
        """h = sum m Jv^T (dJv/dt qd) + Jw^T (I dJw/dt qd + w x I w)."""
        now = self.bodies(q)
        ahead, behind = self.bodies(q + dt * qd), self.bodies(q - dt * qd)
        h = np.zeros(self.n)
        for (m, _, inertia, Jv, Jw), fwd, bwd in zip(now, ahead, behind, strict=True):
            dJv = (fwd[3] - bwd[3]) / (2 * dt)
            dJw = (fwd[4] - bwd[4]) / (2 * dt)
            w = Jw @ qd
            h += m * Jv.T @ (dJv @ qd) + Jw.T @ (inertia @ (dJw @ qd)
                                                 + np.cross(w, inertia @ w))
        return h

    def gravity_vector(self, q: np.ndarray) -> np.ndarray:
        return -sum(m * Jv.T @ self.gravity for m, _, _, Jv, _ in self.bodies(q))


def random_arm(rng: np.random.Generator, *, prismatic: bool) -> dict:
    """Three joints (the second prismatic when asked) with offsets and three bodies of random
    mass, centre of mass and full inertia."""
    chain: list[dict] = []
    kinds = ["revolute", "prismatic" if prismatic else "revolute", "revolute"]
    for k, kind in enumerate(kinds):
        chain.append({"type": "joint", "name": f"j{k + 1}",
                      "axis": unit(rng.normal(size=3)).tolist(), "kind": kind,
                      "drive_inertia": float(rng.uniform(0, 0.05))})
        chain.append({"type": "body", "name": f"b{k + 1}", "mass": float(rng.uniform(0.5, 2)),
                      "com": rng.uniform(-0.2, 0.2, 3).tolist(),
                      "inertia": six(random_inertia(rng))})
        chain.append({"type": "offset", "translation": rng.uniform(-0.3, 0.3, 3).tolist(),
                      "rotation": {"axis": unit(rng.normal(size=3)).tolist(),
                                   "angle": float(rng.uniform(-1, 1))}})
    return {"name": "bodies3", "gravity": (rng.normal(size=3) * 4).tolist(), "chain": chain,
            "end_effector": {"point": [0.1, 0.0, 0.0]}}


@pytest.fixture(scope="module", params=[False, True], ids=["revolute", "with_prismatic"])
def random_case(request) -> tuple[modelgen.Model, Reference]:
    data = random_arm(np.random.default_rng(7 + request.param), prismatic=request.param)
    return derive(data), Reference(data)


# ---- closed forms ----------------------------------------------------------------------------


def test_compound_pendulum_mass_matrix_about_any_axis():
    """One body on a joint about an arbitrary axis (after a rotated offset): M = a^T I a +
    m |a x c|^2 at every angle, with I and c in the joint's frame."""
    J, c, m = random_inertia(RNG), RNG.uniform(-0.3, 0.3, 3), 1.7
    axis = unit(RNG.normal(size=3))
    data = {"name": "pendulum", "chain": [
        {"type": "offset", "translation": [0.1, 0.2, 0.3],
         "rotation": {"axis": [1, 2, 3], "angle": 0.7}},
        {"type": "joint", "name": "phi", "axis": axis.tolist()},
        {"type": "body", "name": "bob", "mass": m, "com": c.tolist(), "inertia": J.tolist()}],
        "end_effector": {"point": [0, 0, 0]}}
    model = derive(data)
    expected = axis @ J @ axis + m * np.linalg.norm(np.cross(axis, c)) ** 2
    for angle in RNG.uniform(-math.pi, math.pi, 4):
        M = np.asarray(model.mass_matrix([angle])).reshape(-1)  # 1 x 1
        np.testing.assert_allclose(M, [expected], rtol=1e-12)


def test_compound_pendulum_small_oscillation_frequency():
    """A body with full inertia on a horizontal axis: omega^2 = m g d / (I_axis + m d^2),
    d the distance of the centre of mass from the axis, about the equilibrium found from g."""
    J, c, m = random_inertia(RNG, 0.05), np.array([0.12, 0.07, -0.3]), 2.3
    data = {"name": "pendulum", "gravity": [0, 0, -GRAVITY], "chain": [
        {"type": "joint", "name": "phi", "axis": [0, 1, 0]},
        {"type": "body", "name": "bob", "mass": m, "com": c.tolist(), "inertia": six(J)}],
        "end_effector": {"point": [0, 0, 0]}}
    model = derive(data)
    d = math.hypot(c[0], c[2])
    rest = scipy.optimize.brentq(lambda a: model.gravity_vector([a])[0], -1.0, 1.0, xtol=1e-14)
    h = 1e-6
    stiffness = (model.gravity_vector([rest + h])[0]
                 - model.gravity_vector([rest - h])[0]) / (2 * h)
    omega2 = stiffness / np.asarray(model.mass_matrix([rest])).reshape(-1)[0]
    np.testing.assert_allclose(omega2, m * GRAVITY * d / (J[1, 1] + m * d * d), rtol=1e-8)
    # at rest the centre of mass hangs straight below the axis
    com = model.station_positions([rest])["bob"]
    np.testing.assert_allclose(com[[0, 2]], [0.0, -d], atol=1e-12)


def test_cart_pendulum_against_its_lagrangian():
    """A cart on a horizontal prismatic joint carrying a pendulum body (full inertia):
    M, h and g against the hand-derived Lagrangian, x = s + cx cos(t) + cz sin(t),
    z = -cx sin(t) + cz cos(t), T = (mc + mp + J) s'^2 / 2 + mp s' t' dx/dt + (mp (cx^2 +
    cz^2) + Iyy) t'^2 / 2."""
    mc, mp, J = 1.4, 0.6, 0.3
    cx, cy, cz = 0.05, 0.02, -0.45
    J_pole = random_inertia(RNG, 0.01)
    data = {"name": "cartpole", "gravity": [0, 0, -GRAVITY], "chain": [
        {"type": "joint", "name": "s", "kind": "prismatic", "axis": [1, 0, 0],
         "drive_inertia": J},
        {"type": "body", "name": "cart", "mass": mc, "inertia": [0.01, 0.02, 0.02, 0, 0, 0]},
        {"type": "joint", "name": "tilt", "axis": [0, 1, 0]},
        {"type": "body", "name": "pole", "mass": mp, "com": [cx, cy, cz], "inertia": six(J_pole)}],
        "end_effector": {"point": [0, 0, 2 * cz]}}
    model = derive(data)
    assert model.coordinates == ("s", "tilt")
    for _ in range(5):
        s, t = RNG.uniform(-1, 1), RNG.uniform(-math.pi, math.pi)
        sd, td = RNG.uniform(-2, 2, 2)
        dx = -cx * math.sin(t) + cz * math.cos(t)
        ddx = -cx * math.cos(t) - cz * math.sin(t)
        M = np.array([[mc + mp + J, mp * dx], [mp * dx, mp * (cx**2 + cz**2) + J_pole[1, 1]]])
        np.testing.assert_allclose(model.mass_matrix([s, t]), M, rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(model.bias_vector([s, t], [sd, td]), [mp * ddx * td**2, 0.0],
                                   rtol=1e-12, atol=1e-13)
        np.testing.assert_allclose(model.gravity_vector([s, t]), [0.0, mp * GRAVITY * ddx],
                                   rtol=1e-12, atol=1e-13)
        p = model.end_effector_position([s, t])
        np.testing.assert_allclose(p, [s + 2 * cz * math.sin(t), 0, 2 * cz * math.cos(t)],
                                   atol=1e-14)


# ---- random bodies against the reference ------------------------------------------------------


def test_bodies_against_the_geometric_reference(random_case):
    model, ref = random_case
    for _ in range(4):
        q = RNG.uniform(-math.pi, math.pi, model.n)
        qd = RNG.uniform(-2, 2, model.n)
        np.testing.assert_allclose(model.mass_matrix(q), ref.mass_matrix(q), rtol=1e-11,
                                   atol=1e-13)
        np.testing.assert_allclose(model.gravity_vector(q), ref.gravity_vector(q), rtol=1e-11,
                                   atol=1e-12)
        np.testing.assert_allclose(model.bias_vector(q, qd), ref.bias(q, qd), rtol=1e-7,
                                   atol=1e-8)


def test_bias_is_the_christoffel_coriolis_matrix_times_the_rates(random_case):
    model, _ = random_case
    for _ in range(4):
        q = RNG.uniform(-math.pi, math.pi, model.n)
        qd = RNG.uniform(-2, 2, model.n)
        np.testing.assert_allclose(model.bias_vector(q, qd), model.coriolis_matrix(q, qd) @ qd,
                                   rtol=1e-11, atol=1e-12)


@pytest.mark.slow
def test_sympy_and_casadi_paths_agree(random_case):
    model, _ = random_case
    keys = ("mass_matrix", "bias_vector", "gravity_vector", "end_effector_jacobian")
    functions = {k: model.symbolic.lambdify(k) for k in keys}
    for _ in range(3):
        q = RNG.uniform(-math.pi, math.pi, model.n)
        qd = RNG.uniform(-2, 2, model.n)
        np.testing.assert_allclose(np.asarray(functions["mass_matrix"](q, qd), dtype=float),
                                   model.mass_matrix(q), rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(
            np.asarray(functions["bias_vector"](q, qd), dtype=float).reshape(-1),
            model.bias_vector(q, qd), rtol=1e-11, atol=1e-13)
        np.testing.assert_allclose(
            np.asarray(functions["gravity_vector"](q, qd), dtype=float).reshape(-1),
            model.gravity_vector(q), rtol=1e-12, atol=1e-13)
        np.testing.assert_allclose(
            np.asarray(functions["end_effector_jacobian"](q, qd), dtype=float),
            model.end_effector_jacobian(q), rtol=1e-12, atol=1e-14)


def test_free_motion_conserves_energy(random_case):
    """No forces but gravity: T + V constant along a tight solve_ivp integration of
    model.forward_dynamics."""
    model, _ = random_case
    q0 = RNG.uniform(-1, 1, model.n)
    qd0 = RNG.uniform(-1, 1, model.n)
    n = model.n

    def rhs(_t: float, x: np.ndarray) -> np.ndarray:
        return np.concatenate([x[n:], model.forward_dynamics(x[:n], x[n:])])

    sol = scipy.integrate.solve_ivp(rhs, (0.0, 1.5), np.concatenate([q0, qd0]), method="DOP853",
                                    rtol=1e-11, atol=1e-12, dense_output=False)
    assert sol.success
    energy = [model.kinetic_energy(x[:n], x[n:]) + model.potential_energy(x[:n])
              for x in sol.y.T]
    scale = max(abs(energy[0]), model.kinetic_energy(q0, qd0), 1.0)
    assert np.ptp(energy) < 1e-8 * scale
    assert np.ptp(sol.y[:n], axis=1).max() > 0.1  # it did move


def test_a_body_without_rotary_inertia_is_a_point_mass():
    point = {"name": "arm1", "chain": [
        {"type": "joint", "name": "a", "axis": [0, 0, 1]},
        {"type": "offset", "translation": [0.4, 0, 0]},
        {"type": "joint", "name": "b", "axis": [0, 1, 0]},
        {"type": "point_mass", "name": "tool", "mass": 0.8, "position": [0.2, 0.1, 0]}],
        "end_effector": {"point": [0, 0, 0]}}
    body = {**point, "chain": [*point["chain"][:3],
                               {"type": "body", "name": "tool", "mass": 0.8, "com": [0.2, 0.1, 0]}]}
    a, b = derive(point), derive(body)
    for _ in range(3):
        q, qd = RNG.uniform(-3, 3, 2), RNG.uniform(-2, 2, 2)
        np.testing.assert_allclose(b.mass_matrix(q), a.mass_matrix(q), rtol=1e-14)
        np.testing.assert_allclose(b.bias_vector(q, qd), a.bias_vector(q, qd), rtol=1e-14,
                                   atol=1e-15)


def test_a_locked_prismatic_joint_is_an_offset():
    locked = {"name": "arm1", "chain": [
        {"type": "joint", "name": "a", "axis": [0, 0, 1]},
        {"type": "joint", "name": "slide", "kind": "prismatic", "axis": [1, 1, 0],
         "fixed_position": 0.3},
        {"type": "body", "name": "tool", "mass": 0.8, "com": [0.1, 0, 0],
         "inertia": [0.01, 0.01, 0.015, 0.001, 0, 0]}],
        "end_effector": {"point": [0, 0, 0]}}
    offset = {**locked, "chain": [locked["chain"][0],
                                  {"type": "offset",
                                   "translation": (0.3 * unit([1, 1, 0])).tolist()},
                                  locked["chain"][2]]}
    a, b = derive(locked), derive(offset)
    assert a.coordinates == ("a",)
    for angle in (0.3, -2.0):
        np.testing.assert_allclose(a.mass_matrix([angle]), b.mass_matrix([angle]), rtol=1e-14)
        np.testing.assert_allclose(a.end_effector_position([angle]),
                                   b.end_effector_position([angle]), atol=1e-15)


def test_massless_elastic_tip_is_allowed():
    """tip_mass 0: the tip adds nothing; the link's deflection still moves the body beyond."""
    data = {"name": "arm1", "gravity": [0, 0, -GRAVITY], "chain": [
        {"type": "joint", "name": "a", "axis": [0, 1, 0]},
        {"type": "elastic_link", "name": "l1", "length": 0.5, "elastic_length": 0.4, "EI": 50.0,
         "tip_mass": 0, "bending": ["z"]},
        {"type": "body", "name": "hand", "mass": 1.2, "com": [0.05, 0, 0],
         "inertia": [0.002, 0.003, 0.003, 0, 0, 0]}],
        "end_effector": {"point": [0, 0, 0]}}
    model = derive(data)
    assert model.coordinates == ("a", "dz_l1")
    M = model.mass_matrix([0.2, 0.01])
    assert np.linalg.eigvalsh(M).min() > 0


# ---- descriptions and errors --------------------------------------------------------------------


def test_body_element_is_read_and_kept():
    J = random_inertia(RNG)
    arm = arm_from_dict({"name": "arm1", "chain": [
        {"type": "joint", "name": "a", "axis": [0, 0, 1]},
        {"type": "body", "name": "link1", "mass": 2.0, "com": [0.1, 0, 0], "inertia": six(J)}],
        "end_effector": {"point": [0, 0, 0]}})
    body = arm.chain[1]
    assert isinstance(body, RigidBody)
    np.testing.assert_allclose(np.array(body.inertia), J, rtol=0, atol=1e-14 * np.abs(J).max())
    entry = arm.to_dict()["chain"][1]
    assert entry["type"] == "body" and entry["mass"] == 2.0
    moved = arm_from_dict({"name": "arm1", "chain": [
        {"type": "joint", "name": "a", "axis": [0, 0, 1]},
        {"type": "body", "name": "link1", "mass": 2.0, "com": [0.1, 0, 0],
         "inertia": six(J + np.diag([1e-6, 0, 0]))}],
        "end_effector": {"point": [0, 0, 0]}})
    assert moved.fingerprint() != arm.fingerprint()


def bad(element: dict, chain_before: tuple = ({"type": "joint", "name": "a",
                                               "axis": [0, 0, 1]},)) -> ArmError:
    with pytest.raises(ArmError) as info:
        arm_from_dict({"name": "arm1", "chain": [*chain_before, element],
                       "end_effector": {"point": [0, 0, 0]}})
    return info.value


@pytest.mark.parametrize(("element", "field", "words"), [
    ({"mass": -1.0}, "chain[1].mass", "must not be negative"),
    ({"mass": float("inf")}, "chain[1].mass", "must be finite"),
    ({"com": [0, 0]}, "chain[1].com", "list of 3 numbers"),
    ({"inertia": [1, 2, 3]}, "chain[1].inertia", "6 numbers"),
    ({"inertia": [[1, 0, 0], [0, 1, 0], [0.5, 0, 1]]}, "chain[1].inertia", "symmetric"),
    ({"inertia": [0.1, 0.1, 0.1, 0.2, 0, 0]}, "chain[1].inertia", "positive semidefinite"),
    ({"inertia": [0.01, 0.01, 0.05, 0, 0, 0]}, "chain[1].inertia", "triangle inequality"),
    ({"inertia": [0.01, 0.01, "x", 0, 0, 0]}, "chain[1].inertia[2]", "must be a number"),
    ({"density": 1.0}, "chain[1].density", "unknown key"),
])
def test_bad_body_fields(element, field, words):
    err = bad({"type": "body", "name": "b", "mass": 1.0, **element})
    assert err.field == field and words in err.problem, str(err)


@pytest.mark.parametrize(("joint", "field", "words"), [
    ({"kind": "prismatc"}, "chain[1].kind", "did you mean 'prismatic'"),
    ({"kind": "prismatic", "fixed_angle": 0.1}, "chain[1].fixed_angle", "fixed_position"),
    ({"fixed_position": 0.1}, "chain[1].fixed_position", "only a prismatic joint"),
    ({"kind": "prismatic", "fixed_position": "far"}, "chain[1].fixed_position", "a number"),
    ({"limits": {"lower": 1.0, "upper": 0.5}}, "chain[1].limits.upper", "above the lower"),
    ({"limits": {"lower": 1.0, "upper": 1.0}}, "chain[1].limits.upper", "above the lower"),
    ({"limits": {"lower": float("nan")}}, "chain[1].limits.lower", "finite"),
    ({"limits": {"velocity": 0}}, "chain[1].limits.velocity", "positive"),
    ({"limits": {"effort": -3}}, "chain[1].limits.effort", "positive"),
    ({"limits": {"speed": 3}}, "chain[1].limits.speed", "unknown key"),
    ({"limits": [1, 2]}, "chain[1].limits", "mapping"),
    ({"damping": -0.1}, "chain[1].damping", "must not be negative"),
    ({"friction": float("inf")}, "chain[1].friction", "finite"),
])
def test_bad_joint_fields(joint, field, words):
    err = bad({"type": "joint", "name": "b", "axis": [1, 0, 0], **joint})
    assert err.field == field and words in err.problem, str(err)


def test_joint_limits_damping_friction_are_kept():
    arm = arm_from_dict({"name": "arm1", "chain": [
        {"type": "joint", "name": "a", "axis": [0, 0, 1],
         "limits": {"lower": -2.5, "upper": 2.0, "velocity": 1.5, "effort": 80},
         "damping": 0.4, "friction": 1.2},
        {"type": "joint", "name": "s", "kind": "prismatic", "axis": [1, 0, 0],
         "limits": {"lower": -0.1, "upper": 0.6}},
        {"type": "body", "name": "b", "mass": 1.0, "com": [0.2, 0, 0]}],
        "end_effector": {"point": [0, 0, 0]}})
    a, s = arm.joints
    assert (a.lower, a.upper, a.velocity_limit, a.effort_limit) == (-2.5, 2.0, 1.5, 80.0)
    assert (a.damping, a.friction, a.kind, a.unit) == (0.4, 1.2, "revolute", "rad")
    assert (s.lower, s.upper, s.velocity_limit, s.effort_limit) == (-0.1, 0.6, None, None)
    assert (s.damping, s.friction, s.kind, s.unit) == (0.0, 0.0, "prismatic", "m")
    assert arm.prismatic_joint_names == ("s",)


def test_default_limits_use_the_joint_limits():
    """A given velocity limit replaces the derived one as given; the plausibility bound
    theta_limit covers the joint's range; a prismatic joint gets limits in m and m/s from the
    reach (which its range extends)."""
    arm = arm_from_dict({"name": "arm1", "chain": [
        {"type": "joint", "name": "a", "axis": [0, 0, 1], "limits": {"velocity": 1.2345}},
        {"type": "offset", "translation": [0.5, 0, 0]},
        {"type": "joint", "name": "s", "kind": "prismatic", "axis": [1, 0, 0],
         "limits": {"lower": -0.2, "upper": 0.3}},
        {"type": "joint", "name": "c", "axis": [0, 0, 1], "limits": {"lower": -7, "upper": 7}},
        {"type": "body", "name": "b", "mass": 1.0, "com": [0.2, 0, 0]}],
        "end_effector": {"point": [0.2, 0, 0]}})
    limits = default_limits(arm)
    reach = 0.5 + 0.3 + 0.2
    assert limits["theta_dot_limit"]["a"] == 1.2345
    assert limits["theta_dot_limit"]["s"] == pytest.approx(2 * reach)
    assert limits["theta_dot_limit"]["c"] == pytest.approx(2 * reach / 0.2)  # r_c: the ee
    assert limits["theta_limit"]["a"] == pytest.approx(2 * math.pi, rel=1e-3)
    assert limits["theta_limit"]["s"] == pytest.approx(2 * reach)
    assert limits["theta_limit"]["c"] == 7.0
    assert limits["reach_limit"] == pytest.approx(2 * reach)


def test_prismatic_joint_refused_in_degrees_and_decomposed():
    data = {"name": "arm1", "chain": [
        {"type": "joint", "name": "a", "axis": [0, 0, 1]},
        {"type": "joint", "name": "s", "kind": "prismatic", "axis": [1, 0, 0]},
        {"type": "body", "name": "b", "mass": 1.0, "com": [0.2, 0, 0]}],
        "end_effector": {"point": [0.2, 0, 0]}, "task": {"constraint": "x - 2"}}
    with pytest.raises(ArmError) as info:
        arm_from_dict({**data, "task": {"constraint": "x - 2", "nominal_posture_deg": {"s": 5}}})
    assert info.value.field == "task.nominal_posture_deg.s" and "prismatic" in info.value.problem
    model = derive(data)
    # the decomposition takes it (sampled in m; tests/sim/test_prismatic.py runs a whole arm):
    # the slide along the wall's normal carries the contact force
    assert "s" in task_decompose(model).constrained_joints


# ---- a singular mass matrix ---------------------------------------------------------------------


def test_a_joint_that_moves_nothing_is_refused_by_structure():
    """The wrist turns about the axis through the only mass beyond it."""
    with pytest.raises(SingularMassMatrixError) as info:
        derive({"name": "arm1", "chain": [
            {"type": "joint", "name": "shoulder", "axis": [0, 0, 1]},
            {"type": "offset", "translation": [0.4, 0, 0]},
            {"type": "joint", "name": "wrist", "axis": [1, 0, 0]},
            {"type": "point_mass", "name": "tool", "mass": 1.0}],
            "end_effector": {"point": [0, 0, 0]}})
    assert info.value.coordinates == ("wrist",)
    assert "'wrist'" in str(info.value) and "no inertia" in str(info.value)


def test_a_joint_that_moves_nothing_is_refused_numerically():
    """The wrist's mass lies on its axis, away from its origin (structurally nonzero
    Jacobian columns that vanish at every configuration)."""
    with pytest.raises(SingularMassMatrixError) as info:
        derive({"name": "arm1", "chain": [
            {"type": "joint", "name": "shoulder", "axis": [0, 0, 1]},
            {"type": "offset", "translation": [0.4, 0, 0]},
            {"type": "joint", "name": "wrist", "axis": [1, 0, 0]},
            {"type": "offset", "translation": [0.1, 0, 0]},
            {"type": "body", "name": "tool", "mass": 1.0, "inertia": [0, 0.01, 0.01, 0, 0, 0]}],
            "end_effector": {"point": [0, 0, 0]}})
    assert info.value.coordinates == ("wrist",)


def test_a_deflection_with_nothing_to_move_is_refused():
    """A massless tip at the end of the chain: the deflection moves no inertia."""
    with pytest.raises(SingularMassMatrixError) as info:
        derive({"name": "arm1", "chain": [
            {"type": "joint", "name": "a", "axis": [0, 0, 1], "drive_inertia": 0.1},
            {"type": "body", "name": "hub", "mass": 1.0, "com": [0.1, 0, 0]},
            {"type": "elastic_link", "name": "l1", "length": 0.5, "elastic_length": 0.4,
             "EI": 50.0, "tip_mass": 0, "bending": ["y"]}],
            "end_effector": {"point": [0, 0, 0]}})
    assert info.value.coordinates == ("dy_l1",)


def test_rotary_inertia_alone_makes_the_joint_move_inertia():
    model = derive({"name": "arm1", "chain": [
        {"type": "joint", "name": "shoulder", "axis": [0, 0, 1]},
        {"type": "offset", "translation": [0.4, 0, 0]},
        {"type": "joint", "name": "wrist", "axis": [1, 0, 0]},
        {"type": "body", "name": "tool", "mass": 1.0, "inertia": [0.004, 0.01, 0.01, 0, 0, 0]}],
        "end_effector": {"point": [0, 0, 0]}})
    np.testing.assert_allclose(model.mass_matrix([0.3, 0.2])[1, 1], 0.004, rtol=1e-14)


def test_forward_dynamics_refuses_a_singular_configuration():
    """The planar two-link arm without drive inertia: its point-mass tips leave M singular at
    zero deflection (each tip moves only across its link there)."""
    model = modelgen.derive(catalogue.planar_two_link(), use_cache=False)
    q = np.array([0.3, 0.5, 0.0, 0.0])
    assert np.linalg.eigvalsh(model.mass_matrix(q))[0] < 1e-14  # independent of the check
    with pytest.raises(SingularMassMatrixError) as info:
        model.forward_dynamics(q, np.zeros(4))
    assert set(info.value.coordinates) <= set(model.deflection_names)
    assert info.value.coordinates and "singular" in str(info.value)
    with pytest.raises(SingularMassMatrixError):  # batched rows too
        model.forward_dynamics(np.array([[0.3, 0.5, 0.01, 0.02], q]), np.zeros((2, 4)))


@NEEDS_CC
def test_compiled_forward_dynamics_refuses_a_singular_configuration():
    model = modelgen.derive(catalogue.planar_two_link(), use_cache=False)
    good = np.array([0.3, 0.5, 0.02, -0.01])
    expected = model.forward_dynamics(good, np.ones(4))
    assert model.compile()
    np.testing.assert_allclose(model.forward_dynamics(good, np.ones(4)), expected, rtol=1e-12)
    with pytest.raises(SingularMassMatrixError):
        model.forward_dynamics(np.array([0.3, 0.5, 0.0, 0.0]), np.zeros(4))


def test_forward_dynamics_is_the_solve_of_m(adam_model):
    model = adam_model
    for _ in range(3):
        q = np.concatenate([RNG.uniform(-1, 1, model.n_joints),
                            RNG.uniform(-0.01, 0.01, model.n - model.n_joints)])
        qd, tau = RNG.uniform(-1, 1, model.n), RNG.uniform(-1, 1, model.n)
        rhs = tau - model.bias_vector(q, qd) - model.gravity_vector(q) - model.elastic_force(q)
        expected = np.linalg.solve(model.mass_matrix(q), rhs)
        np.testing.assert_allclose(model.forward_dynamics(q, qd, tau), expected, rtol=1e-9,
                                   atol=1e-9 * np.abs(expected).max())


@pytest.mark.parametrize("n", [1, 2, 7, 43])
def test_the_symbolic_ldlt_solve_agrees_with_numpy_and_flags_a_failed_pivot(n):
    """The forward dynamics' solve (a column of L per matrix product) on symbolic M and rhs:
    the solution of random SPD systems of 1 to 43 unknowns, and all NaN when a pivot fails."""
    import casadi as ca

    from modelgen.model.singular import checked_solve

    M, rhs = ca.SX.sym("M", n, n), ca.SX.sym("rhs", n)
    solve = ca.Function("solve", [M, rhs], [checked_solve(M, rhs)])
    A = RNG.normal(size=(n, n))
    spd, b = A @ A.T + n * np.eye(n), RNG.normal(size=n)
    np.testing.assert_allclose(np.asarray(solve(spd, b)).ravel(), np.linalg.solve(spd, b),
                               rtol=1e-12, atol=1e-12)
    spd[-1, :] = spd[:, -1] = 0.0  # the last coordinate moves nothing
    assert np.isnan(np.asarray(solve(spd, b))).all()
