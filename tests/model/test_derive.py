"""Physics and numerics of the derived equations of motion, against independent results."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.integrate
import scipy.optimize
from helpers import copy_of_the_package

import modelgen
from modelgen.model import catalogue
from modelgen.model.elements import ElasticLink, PointMass

RNG = np.random.default_rng(20261213)


def derive(arm):
    return modelgen.derive(arm, use_cache=False)


def twisty_arm() -> modelgen.Arm:
    """A spatial arm with a twist coordinate, a tip rotary inertia and a point mass."""
    return modelgen.arm_from_dict({
        "name": "twisty", "gravity": [0, 0, -9.81],
        "chain": [
            {"type": "joint", "name": "q1", "axis": [0, 0, 1], "drive_inertia": 0.05},
            {"type": "joint", "name": "q2", "axis": [0, 1, 0], "drive_inertia": 0.05},
            {"type": "elastic_link", "name": "l1", "length": 0.4, "elastic_length": 0.3,
             "EI": {"y": 10.0, "z": 15.0}, "GJ": 1.0, "twist": True, "tip_mass": 0.6,
             "tip_inertia": [[0.02, 0.002, 0], [0.002, 0.015, 0], [0, 0, 0.01]]},
            {"type": "joint", "name": "q3", "axis": [1, 1, 0], "drive_inertia": 0.02},
            {"type": "offset", "translation": [0.05, 0, 0.02],
             "rotation": {"axis": [0, 0, 1], "angle_deg": 20}},
            {"type": "elastic_link", "name": "l2", "length": 0.3, "elastic_length": 0.3,
             "EI": 30.0, "tip_mass": 0.4, "slope_coupling": False},
            {"type": "point_mass", "name": "tool", "mass": 0.2, "position": [0.05, 0.01, 0]},
        ],
        "end_effector": {"point": [0.1, 0, 0]},
    })


def rods_arm(field: str) -> modelgen.Arm:
    """Two elastic rods with their own mass (steel, 10 and 8 mm) turned about skew axes, a tip
    body with rotary inertia and a tool: in the beam field (2 elements per rod, 20 node
    coordinates) or the cantilever field (bending in both planes and a twist)."""
    def rod(name: str, length: float, diameter: float, tip: dict) -> dict:
        extra = ({"elements": 2} if field == "beam"
                 else {"twist": True, "bending": ["y", "z"]})
        return {"type": "elastic_link", "name": name, "length": length,
                "elastic_length": 0.8 * length, "EI": 80.0, "GJ": 60.0, "field": field,
                "density": 7850.0, "diameter": diameter, **tip, **extra}

    return modelgen.arm_from_dict({
        "name": f"rods_{field}", "gravity": [0, 0, -9.81],
        "chain": [
            {"type": "joint", "name": "q1", "axis": [0, 0, 1], "drive_inertia": 0.05},
            {"type": "joint", "name": "q2", "axis": [0, 1, 0], "drive_inertia": 0.05},
            rod("l1", 0.4, 0.010, {"tip_mass": 0.5,
                                   "tip_inertia": [[2e-3, 2e-4, 0], [2e-4, 1e-3, 0],
                                                   [0, 0, 1.5e-3]]}),
            {"type": "joint", "name": "q3", "axis": [1, 1, 0], "drive_inertia": 0.02},
            {"type": "offset", "translation": [0.03, 0, 0.01],
             "rotation": {"axis": [0, 0, 1], "angle_deg": 25}},
            rod("l2", 0.3, 0.008, {"tip_mass": 0.3}),
            {"type": "point_mass", "name": "tool", "mass": 0.2, "position": [0.05, 0.01, 0]},
        ],
        "end_effector": {"point": [0.1, 0, 0]},
    })


MODELS = {
    "adam": catalogue.adam,
    "rods_beam": lambda: rods_arm("beam"),
    "rods_cantilever": lambda: rods_arm("cantilever"),
    "chain3": lambda: catalogue.flexible_chain(3),
    "twisty": twisty_arm,
    "planar2": catalogue.planar_two_link,
    "planar2_file": lambda: modelgen.load_arm(catalogue.ARMS_DIR / "planar2.yaml"),
}


SHARED = {"adam": "adam_model", "planar2": "planar_model"}  # derived once, in conftest.py


@pytest.fixture(scope="module", params=sorted(MODELS))
def model(request):
    if request.param in SHARED:
        return request.getfixturevalue(SHARED[request.param])
    return derive(MODELS[request.param]())


def random_state(model, deflection=0.02):
    nj = model.n_joints
    q = np.concatenate([RNG.uniform(-math.pi, math.pi, nj),
                        RNG.uniform(-deflection, deflection, model.n - nj)])
    qd = np.concatenate([RNG.uniform(-2, 2, nj), RNG.uniform(-0.3, 0.3, model.n - nj)])
    return q, qd


def fd(f, x, h=1e-6):
    """Central finite-difference Jacobian of f at x: shape f(x).shape + (len(x),)."""
    cols = []
    for k in range(len(x)):
        dx = np.zeros_like(x)
        dx[k] = h
        cols.append((np.asarray(f(x + dx)) - np.asarray(f(x - dx))) / (2 * h))
    return np.stack(cols, axis=-1)


# ---- closed-form results --------------------------------------------------------------------


@pytest.mark.parametrize("EI, le, m, hz", [(288.1, 0.359, 0.7, 26.0), (100.8, 0.394, 0.5, 15.8)])
def test_single_link_frequency_is_cantilever_closed_form(EI, le, m, hz):
    mdl = derive(catalogue.single_link(EI=EI, elastic_length=le, length=0.5, tip_mass=m))
    e = [mdl.coordinates.index(n) for n in mdl.deflection_names]
    M = mdl.mass_matrix(np.zeros(mdl.n))[np.ix_(e, e)]
    K = mdl.stiffness_matrix()[np.ix_(e, e)]
    omega = np.sqrt(np.linalg.eigvals(np.linalg.solve(M, K)).real)
    expected = math.sqrt(3 * EI / (m * le**3))
    np.testing.assert_allclose(omega, [expected, expected], rtol=1e-12)
    assert round(expected / (2 * math.pi), 1) == hz  # adam-reference.md §3


def test_horizontal_cantilever_sags_m_g_l3_over_3EI():
    EI, le, m, g = 288.1, 0.359, 0.7, 9.81
    mdl = derive(catalogue.single_link(EI=EI, elastic_length=le, tip_mass=m,
                                       gravity=(0.0, -g, 0.0)))
    e = [mdl.coordinates.index(n) for n in mdl.deflection_names]

    def residual(x):
        q = np.zeros(mdl.n)
        q[e] = x
        return (mdl.elastic_force(q) + mdl.gravity_vector(q))[e]

    sol = scipy.optimize.root(residual, np.zeros(len(e)), tol=1e-14)
    dy, dz = sol.x
    assert dy == pytest.approx(-m * g * le**3 / (3 * EI), rel=1e-10)
    assert abs(dz) < 1e-15


def test_stiff_planar_arm_joint_block_is_rigid_textbook():
    m1, m2, l1, l2, J1, J2, g = 1.0, 0.8, 0.5, 0.4, 0.02, 0.01, 9.81
    mdl = derive(catalogue.planar_two_link(EI=1e8, masses=(m1, m2), lengths=(l1, l2),
                                           drive_inertia=(J1, J2), gravity=(0, -g, 0)))
    th, e = [0, 1], [2, 3]
    for _ in range(5):
        q = np.zeros(4)
        q[th] = RNG.uniform(-math.pi, math.pi, 2)

        def residual(x, q=q):
            qq = q.copy()
            qq[e] = x
            return (mdl.elastic_force(qq) + mdl.gravity_vector(qq))[e]

        q[e] = scipy.optimize.root(residual, np.zeros(2), tol=1e-14).x  # static sag, ~1e-8 m
        assert np.max(np.abs(q[e])) < 1e-7
        c2, s2 = math.cos(q[1]), math.sin(q[1])
        c1, c12 = math.cos(q[0]), math.cos(q[0] + q[1])
        M_rigid = np.array([
            [m1 * l1**2 + m2 * (l1**2 + l2**2 + 2 * l1 * l2 * c2) + J1,
             m2 * (l2**2 + l1 * l2 * c2)],
            [m2 * (l2**2 + l1 * l2 * c2), m2 * l2**2 + J2]])
        np.testing.assert_allclose(mdl.mass_matrix(q)[np.ix_(th, th)], M_rigid, rtol=1e-6)
        qd = np.zeros(4)
        qd[th] = RNG.uniform(-2, 2, 2)
        h_rigid = np.array([-m2 * l1 * l2 * s2 * (2 * qd[0] * qd[1] + qd[1] ** 2),
                            m2 * l1 * l2 * s2 * qd[0] ** 2])
        np.testing.assert_allclose(mdl.bias_vector(q, qd)[th], h_rigid, rtol=1e-5, atol=1e-9)
        g_rigid = np.array([(m1 + m2) * g * l1 * c1 + m2 * g * l2 * c12, m2 * g * l2 * c12])
        np.testing.assert_allclose(mdl.gravity_vector(q)[th], g_rigid, rtol=1e-6, atol=1e-9)


def test_adam_end_effector_at_nominal_posture(adam_model):
    adam = adam_model
    q = np.zeros(7)
    q[1], q[2] = math.radians(30), math.radians(-30)
    np.testing.assert_allclose(adam.end_effector_position(q), [-0.933, 0.375, 0.0], atol=5e-4)
    np.testing.assert_allclose(adam.end_effector_position(q)[0], -0.5 * math.cos(math.pi / 6) - 0.5,
                               rtol=1e-14)
    assert adam.coordinates == ("theta1", "theta2", "theta4", "dy3", "dz3", "dy5", "dz5")


def test_adam_stiffness_is_3EI_over_l3(adam_model):
    adam = adam_model
    k3, k5 = 3 * 288.1 / 0.359**3, 3 * 100.8 / 0.394**3
    np.testing.assert_allclose(adam.stiffness_matrix(), np.diag([0, 0, 0, k3, k3, k5, k5]),
                               rtol=1e-14)


def test_twist_stiffness_is_GJ_over_l():
    mdl = derive(twisty_arm())
    k = np.diag(mdl.stiffness_matrix())
    le = 0.3
    np.testing.assert_allclose(k[mdl.coordinates.index("tw_l1")], 1.0 / le, rtol=1e-14)
    np.testing.assert_allclose(k[mdl.coordinates.index("dy_l1")], 3 * 10.0 / le**3, rtol=1e-14)
    np.testing.assert_allclose(k[mdl.coordinates.index("dz_l1")], 3 * 15.0 / le**3, rtol=1e-14)


# ---- structure of the equations -------------------------------------------------------------


@pytest.mark.slow
def test_mass_matrix_symmetric_positive_definite(model):
    for _ in range(20):
        q, _ = random_state(model)
        M = model.mass_matrix(q)
        np.testing.assert_allclose(M, M.T, atol=1e-14)
        assert np.linalg.eigvalsh(M).min() > 0


def test_mass_matrix_from_station_jacobians(model):
    """M = sum m J_s^T J_s + drive inertia + rotary terms; checked where there are no rotary
    terms, with J_s by finite differences of the station positions."""
    arm = model.arm
    if any(isinstance(e, ElasticLink) and e.tip_inertia is not None for e in arm.chain):
        pytest.skip("this arm has rotary station inertia (covered by energy conservation)")
    masses = {e.name: (e.tip_mass if isinstance(e, ElasticLink) else e.mass)
              for e in arm.chain if isinstance(e, (ElasticLink, PointMass))}
    drive = np.array([j.drive_inertia for j in arm.joints] + [0.0] * len(model.deflection_names))
    for _ in range(5):
        q, _ = random_state(model)
        M = np.diag(drive)
        for name in model.station_names:
            J = fd(lambda x, name=name: model.station_positions(x)[name], q)
            M = M + masses[name] * J.T @ J
        np.testing.assert_allclose(model.mass_matrix(q), M, atol=1e-8)


def test_bias_vector_is_christoffel_coriolis_times_rate(model):
    for _ in range(10):
        q, qd = random_state(model)
        np.testing.assert_allclose(model.coriolis_matrix(q, qd) @ qd, model.bias_vector(q, qd),
                                   atol=1e-10)


def test_mdot_minus_2c_is_skew_symmetric(model):
    for _ in range(10):
        q, qd = random_state(model)
        h = 1e-6
        Mdot = (model.mass_matrix(q + h * qd) - model.mass_matrix(q - h * qd)) / (2 * h)
        N = Mdot - 2 * model.coriolis_matrix(q, qd)
        scale = np.abs(Mdot).max() + 1.0
        assert np.abs(N + N.T).max() < 1e-7 * scale


def test_bias_vector_against_lagrangian_finite_differences(model):
    """h = Mdot qd - dT/dq, both sides by finite differences of M and T."""
    for _ in range(5):
        q, qd = random_state(model)
        h = 1e-6
        Mdot = (model.mass_matrix(q + h * qd) - model.mass_matrix(q - h * qd)) / (2 * h)
        dTdq = fd(lambda x, qd=qd: model.kinetic_energy(x, qd), q)
        np.testing.assert_allclose(model.bias_vector(q, qd), Mdot @ qd - dTdq, atol=1e-6)


def test_jacobians_against_finite_differences(model):
    for _ in range(5):
        q, _ = random_state(model)
        np.testing.assert_allclose(model.end_effector_jacobian(q),
                                   fd(model.end_effector_position, q), atol=1e-8)
        grav = fd(lambda x: model.potential_energy(x) - _strain(model, x), q)
        np.testing.assert_allclose(model.gravity_vector(q), grav, atol=1e-6)
        np.testing.assert_allclose(model.elastic_force(q), fd(lambda x: _strain(model, x), q),
                                   atol=1e-5)
        np.testing.assert_allclose(model.stiffness_matrix(q), fd(model.elastic_force, q),
                                   rtol=1e-7, atol=1e-6)


def _strain(model, q):
    return np.asarray(model.functions["strain_energy"](q)).item()


def test_slope_coupling_turns_the_distal_frame():
    """d p_ee / d dy3 is the link's y axis, plus the tip-slope rotation 3/(2 l_e) about z_3
    acting on the lever from the station to the end-effector when slope coupling is on."""
    q = np.zeros(7)
    q[1], q[2] = math.radians(30), math.radians(-30)
    for coupled in (True, False):
        arm = catalogue.adam()
        chain = tuple(e if not isinstance(e, ElasticLink) else
                      type(e)(**{**e.__dict__, "slope_coupling": coupled}) for e in arm.chain)
        mdl = derive(type(arm)(**{**arm.__dict__, "chain": chain}))
        J = mdl.end_effector_jacobian(q)
        y3 = np.array([math.sin(math.radians(30)), math.cos(math.radians(30)), 0.0])
        z3 = np.array([0.0, 0.0, -1.0])
        lever = mdl.end_effector_position(q) - mdl.station_positions(q)["link3"]
        expected = y3 + (3 / (2 * 0.359) * np.cross(z3, lever) if coupled else 0)
        np.testing.assert_allclose(J[:, mdl.coordinates.index("dy3")], expected, atol=1e-12)


# ---- energy ---------------------------------------------------------------------------------


@pytest.mark.slow
@pytest.mark.parametrize("name, duration", [("adam", 2.0), ("planar2_file", 2.0), ("twisty", 0.5),
                                            ("rods_cantilever", 0.2)])
def test_unforced_motion_conserves_energy(name, duration, request):
    """Relative energy drift below 1e-6 with an explicit 8th-order integrator (the twist
    arm, whose fast tumbling needs many small steps, over a shorter time to keep the suite
    quick)."""
    mdl = (request.getfixturevalue(SHARED[name]) if name in SHARED else derive(MODELS[name]()))
    q0, qd0 = random_state(mdl, deflection=0.01)
    n = mdl.n

    def rhs(_t, x):
        return np.concatenate([x[n:], mdl.forward_dynamics(x[:n], x[n:])])

    def energy(x):
        return mdl.kinetic_energy(x[:n], x[n:]) + mdl.potential_energy(x[:n])

    sol = scipy.integrate.solve_ivp(rhs, (0.0, duration), np.concatenate([q0, qd0]),
                                    method="DOP853", rtol=1e-10, atol=1e-11)
    assert sol.success
    E = np.array([energy(x) for x in sol.y.T])
    scale = np.abs(E).max()
    drift = np.abs(E - E[0]).max() / scale
    assert drift < 1e-6
    # the motion really exchanges energy between its forms
    kinetic = np.array([mdl.kinetic_energy(x[:n], x[n:]) for x in sol.y.T])
    assert kinetic.max() - kinetic.min() > 1e-3 * scale


# ---- SymPy and CasADi agree -----------------------------------------------------------------


@pytest.mark.slow
def test_sympy_and_casadi_paths_agree(model):
    keys = ["mass_matrix", "bias_vector", "gravity_vector", "elastic_force", "stiffness_matrix",
            "end_effector_position", "end_effector_jacobian", "station_positions"]
    numeric = {k: model.symbolic.lambdify(k) for k in keys}
    for _ in range(10):
        q, qd = random_state(model)
        casadi_values = {
            "mass_matrix": model.mass_matrix(q), "bias_vector": model.bias_vector(q, qd),
            "gravity_vector": model.gravity_vector(q), "elastic_force": model.elastic_force(q),
            "stiffness_matrix": model.stiffness_matrix(q),
            "end_effector_position": model.end_effector_position(q),
            "end_effector_jacobian": model.end_effector_jacobian(q),
            "station_positions": np.stack(list(model.station_positions(q).values()), axis=1),
        }
        for key in keys:
            sym = np.asarray(numeric[key](q, qd), dtype=float).reshape(casadi_values[key].shape)
            np.testing.assert_allclose(sym, casadi_values[key], rtol=1e-10, atol=1e-10,
                                       err_msg=key)


@pytest.mark.slow
def test_expanded_sympy_matrices_agree_with_casadi(adam_model):
    adam = adam_model
    import sympy as sp

    sym = adam.symbolic
    args = list(sym.q) + list(sym.qd)
    M = sp.lambdify(args, sym.mass_matrix, "numpy")
    h = sp.lambdify(args, sym.bias_vector, "numpy")
    p = sp.lambdify(args, sym.end_effector_position, "numpy")
    assert sym.mass_matrix.free_symbols <= set(sym.q)
    for _ in range(5):
        q, qd = random_state(adam)
        x = list(q) + list(qd)
        np.testing.assert_allclose(np.array(M(*x), float), adam.mass_matrix(q), rtol=1e-10,
                                   atol=1e-12)
        np.testing.assert_allclose(np.array(h(*x), float).ravel(), adam.bias_vector(q, qd),
                                   rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(np.array(p(*x), float).ravel(), adam.end_effector_position(q),
                                   rtol=1e-10)


# ---- cache ----------------------------------------------------------------------------------


def test_cache_reuses_rebuilds_and_is_relocatable(tmp_path, monkeypatch, caplog):
    monkeypatch.setenv("MODELGEN_CACHE_DIR", str(tmp_path / "cache"))
    arm = catalogue.flexible_chain(2)
    first = modelgen.derive(arm)
    assert not first.from_cache
    entries = list((tmp_path / "cache").glob("*.json"))
    assert len(entries) == 1
    second = modelgen.derive(arm)
    assert second.from_cache and second.derive_seconds < 1.0
    q, qd = random_state(first)
    np.testing.assert_array_equal(first.bias_vector(q, qd), second.bias_vector(q, qd))
    assert second.symbolic.mass_matrix == first.symbolic.mass_matrix

    entries[0].write_bytes(b"not a cache entry")
    with caplog.at_level("WARNING"):
        third = modelgen.derive(arm)
    assert not third.from_cache and "working it out afresh" in caplog.text
    assert modelgen.derive(arm).from_cache  # the rebuilt entry was stored again

    other = catalogue.flexible_chain(2, EI=201.0)
    assert not modelgen.derive(other).from_cache
    assert len(list((tmp_path / "cache").glob("*.json"))) == 2


def test_a_changed_construction_never_reuses_an_entry(monkeypatch, tmp_path):
    """The entry's key covers every module of the derivation, wherever it lives: a byte of
    the composite sums or of a field's strain energy changed in a copy of the package gives
    another key (a hand-kept list of modules had missed both)."""
    from modelgen import cache
    from modelgen.model.cached import cache_key

    arm = catalogue.flexible_chain(6)
    before = cache_key(arm)
    copy = copy_of_the_package(tmp_path)
    monkeypatch.setattr(cache, "__file__", str(copy / "cache.py"))
    cache.package_fingerprint.cache_clear()
    try:
        keys = [cache_key(arm)]
        assert keys == [before]
        for path in (copy / "model" / "composite.py", copy / "model" / "fields" / "strain.py"):
            path.write_bytes(path.read_bytes() + b"\n")
            cache.package_fingerprint.cache_clear()
            keys.append(cache_key(arm))
            assert keys[-1] not in keys[:-1], path.name
    finally:
        monkeypatch.undo()
        cache.package_fingerprint.cache_clear()
    assert cache_key(arm) == before


def test_stale_cache_entry_is_rebuilt(tmp_path, monkeypatch):
    import json

    monkeypatch.setenv("MODELGEN_CACHE_DIR", str(tmp_path))
    arm = catalogue.flexible_chain(1)
    modelgen.derive(arm)
    (entry,) = tmp_path.glob("*.json")
    data = json.loads(entry.read_bytes())
    data["key"] = "0" * 64
    entry.write_text(json.dumps(data))
    assert not modelgen.derive(arm).from_cache
    assert modelgen.derive(arm).from_cache


# ---- the coordinate limit ----------------------------------------------------------------


def _long_chain(n: int) -> dict:
    """A chain of ``n`` continuous joints, each with a small body (as a URDF of many joints
    imports)."""
    chain: list[dict] = []
    for i in range(n):
        chain += [{"type": "joint", "name": f"j{i}", "axis": [0, 0, 1]},
                  {"type": "offset", "translation": [0.01, 0, 0]},
                  {"type": "body", "name": f"b{i}", "mass": 0.1, "com": [0.005, 0, 0],
                   "inertia": [1e-5, 1e-5, 1e-5, 0, 0, 0]}]
    return {"name": "many_joints", "chain": chain, "end_effector": {"point": [0, 0, 0]}}


@pytest.mark.slow
def test_derive_refuses_more_coordinates_than_the_limit(monkeypatch: pytest.MonkeyPatch
                                                        ) -> None:
    """Reproducer: a URDF of 9,800 continuous joints imported in 6 s and derive then ran for
    minutes. More than 200 coordinates are refused at once, naming the limit and both ways to
    raise it."""
    import time

    from modelgen.model.derive import MAX_COORDINATES, MAX_COORDINATES_ENV

    monkeypatch.delenv(MAX_COORDINATES_ENV, raising=False)
    arm = modelgen.arm_from_dict(_long_chain(9800), source="robot.yaml")
    start = time.perf_counter()
    with pytest.raises(modelgen.ArmError) as info:
        modelgen.derive(arm, use_cache=False)
    assert time.perf_counter() - start < 1.0
    message = str(info.value)
    assert message.startswith("robot.yaml: chain: 9800 coordinates (9800 joints, 0 deflections) "
                              f"exceed the limit of {MAX_COORDINATES}")
    assert f"{MAX_COORDINATES_ENV}=9800" in message and "max_coordinates=9800" in message
    small = modelgen.arm_from_dict(_long_chain(3))
    with pytest.raises(modelgen.ArmError, match="3 coordinates .* the limit of 2"):
        modelgen.derive(small, use_cache=False, max_coordinates=2)
    monkeypatch.setenv(MAX_COORDINATES_ENV, "2")
    with pytest.raises(modelgen.ArmError, match="the limit of 2"):
        modelgen.derive(small, use_cache=False)
    assert modelgen.derive(small, use_cache=False, max_coordinates=3).n == 3   # the keyword wins
    monkeypatch.setenv(MAX_COORDINATES_ENV, "many")
    with pytest.raises(modelgen.ModelgenError, match=f"{MAX_COORDINATES_ENV}: expected an "
                                                      "integer >= 1, got 'many'"):
        modelgen.derive(small, use_cache=False)
    with pytest.raises(modelgen.ModelgenError, match="max_coordinates: expected an integer"):
        modelgen.derive(small, use_cache=False, max_coordinates=0)


def test_one_coordinate_arm_keeps_matrix_shapes() -> None:
    """Reproducer: M of a one-coordinate arm came out with shape (1,) instead of (1, 1) (and
    K, D and J as vectors), on the CasADi and on the compiled path."""
    arm = modelgen.arm_from_dict({
        "name": "pendulum", "chain": [
            {"type": "joint", "name": "a", "axis": [0, 0, 1]},
            {"type": "offset", "translation": [0.3, 0, 0]},
            {"type": "point_mass", "name": "bob", "mass": 2.0}],
        "end_effector": {"point": [0, 0, 0]}})
    model = modelgen.derive(arm, use_cache=False)
    q, Q = np.array([0.4]), np.full((5, 1), 0.4)
    for compiled in (False, True):
        if compiled and not model.compile():
            pytest.skip("no C compiler")
        assert model.mass_matrix(q).shape == (1, 1)
        assert model.mass_matrix(Q).shape == (5, 1, 1)
        assert model.stiffness_matrix().shape == model.damping_matrix().shape == (1, 1)
        assert model.end_effector_jacobian(q).shape == (3, 1)
        assert model.end_effector_jacobian(Q).shape == (5, 3, 1)
        assert model.bias_vector(q, q).shape == model.gravity_vector(q).shape == (1,)
        assert model.forward_dynamics(q, q).shape == (1,)
        assert model.end_effector_position(q).shape == (3,)
        np.testing.assert_allclose(model.mass_matrix(q), [[2.0 * 0.3**2]], rtol=1e-14)
        assert model.kinetic_energy(q, [2.0]) == pytest.approx(0.5 * 0.18 * 4.0, rel=1e-14)
