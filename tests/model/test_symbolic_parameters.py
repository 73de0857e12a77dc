"""Symbolic parameters: the SymPy equations in named physical parameters (m_link3, l_e_link3,
EI_y_link3, J_theta1, g ...) with exact numbers, equal to the numeric equations once the values
are substituted, and simple enough to simplify: the inertia about a base joint's axis does not
depend on that joint's angle, and equals the sum of m rho^2 over the lumped masses."""

from __future__ import annotations

import math
import re
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pytest
import sympy as sp

import modelgen
from modelgen.errors import ArmError
from modelgen.model import catalogue
from modelgen.model.parameters import exact_number, parameterise
from modelgen.model.readable import simplify_entry
from modelgen.model.symbolic import SymbolicModel

THREE_LINK = Path(__file__).resolve().parents[1] / "data" / "three_link.yaml"


@pytest.fixture(scope="module")
def adam_symbolic():
    return modelgen.derive(catalogue.adam(), use_cache=False, symbolic_parameters=True)


@pytest.fixture(scope="module")
def three_link():
    arm = modelgen.load_arm(THREE_LINK)
    return (modelgen.derive(arm, use_cache=False),
            modelgen.derive(arm, use_cache=False, symbolic_parameters=True))


def _states(n: int, count: int = 3) -> list[np.ndarray]:
    rng = np.random.default_rng(13)
    return [np.r_[rng.uniform(-1.5, 1.5, 3), rng.uniform(-0.02, 0.02, n - 3)]
            for _ in range(count)]


def _numeric(symbolic: SymbolicModel, key: str):
    """``key`` fully substituted with the parameter values, as a NumPy function of q."""
    expr = symbolic.expanded(key).xreplace(symbolic.parameter_values)
    assert not expr.free_symbols - set(symbolic.q)
    return sp.lambdify([list(symbolic.q)], expr, modules="numpy")


def test_adam_parameters_are_named_with_their_values(adam_symbolic):
    p = adam_symbolic.parameters
    assert p["m_link3"] == 0.7 and p["l_e_link3"] == 0.359 and p["EI_y_link3"] == 288.1
    assert p["J_theta1"] == 0.1 and p["g"] == pytest.approx(9.81) and p["l_link5"] == 0.5
    assert adam_symbolic.symbolic.compact["mass_matrix"].free_symbols - set(
        adam_symbolic.symbolic.q) - {s for s, _ in adam_symbolic.symbolic.definitions} <= {
        s for s, _ in adam_symbolic.symbolic.parameters}


def test_adam_equations_hold_exact_numbers_only(adam_symbolic):
    S = adam_symbolic.symbolic
    floats = set().union(*(e.atoms(sp.Float) for _, e in S.definitions),
                         *(m.atoms(sp.Float) for m in S.compact.values()))
    assert not floats
    # the cantilever stiffness 3 EI / l_e^3, textbook form
    EI, le = sp.Symbol("EI_z_link5", positive=True), sp.Symbol("l_e_link5", positive=True)
    k = S.expanded("stiffness_matrix")[6, 6]
    assert sp.simplify(k - 3 * EI / le**3) == 0


@pytest.mark.slow
def test_adam_values_substituted_give_todays_equations(adam_symbolic, adam_model):
    S = adam_symbolic.symbolic
    M, g = _numeric(S, "mass_matrix"), _numeric(S, "gravity_vector")
    for q in _states(adam_model.n):
        assert np.max(np.abs(np.array(M(q), dtype=float) - adam_model.mass_matrix(q))) < 1e-12
        assert np.max(np.abs(np.array(g(q), dtype=float).ravel()
                             - adam_model.gravity_vector(q))) < 1e-12
    assert np.allclose(np.array(_numeric(S, "stiffness_matrix")(q), dtype=float),
                       adam_model.stiffness_matrix(), rtol=1e-13, atol=0)
    # the CasADi functions stay numeric, built from the numeric arm
    assert np.array_equal(adam_symbolic.mass_matrix(q), adam_model.mass_matrix(q))
    # the program with the values in (for emission) has inputs and intermediates only
    numeric = S.with_values()
    inputs = set(S.q) | set(S.qd) | {s for s, _ in S.definitions}
    assert not numeric.parameters
    assert all(m.free_symbols <= inputs for m in numeric.compact.values())
    assert np.max(np.abs(numeric.lambdify("mass_matrix")(q, q * 0)
                         - adam_model.mass_matrix(q))) < 1e-12


def _rigid_inertia_about_base_axis(model, theta, axis_point, axis):
    """J + sum of m rho^2 over the stations, rho the distance from the first joint's axis
    (closed form of a body's moment of inertia about a fixed axis)."""
    q = np.r_[theta, np.zeros(model.n - len(theta))]
    axis = np.asarray(axis, dtype=float)
    total = model.arm.joints[0].drive_inertia
    masses = {e.name: (e.tip_mass if hasattr(e, "tip_mass") else e.mass)
              for e in model.arm.chain if hasattr(e, "tip_mass") or hasattr(e, "mass")}
    for name, p in model.station_positions(q).items():
        r = p - np.asarray(axis_point)
        rho2 = r @ r - (r @ axis) ** 2
        total += masses[name] * rho2
    return total


@pytest.mark.slow
@pytest.mark.parametrize("case", ["adam", "three_link"])
def test_rigid_inertia_about_the_base_axis_simplifies_free_of_its_angle(
        case, adam_symbolic, adam_model, three_link):
    numeric, symbolic = (adam_model, adam_symbolic) if case == "adam" else three_link
    S = symbolic.symbolic
    nj = symbolic.n_joints
    m00 = S.expanded("mass_matrix", at={s: 0 for s in S.q[nj:]})[0, 0]
    theta1 = S.q[0]
    assert theta1 in m00.free_symbols  # before simplification the angle is there
    start = time.perf_counter()
    simplified = sp.trigsimp(m00) if case == "adam" else simplify_entry(m00)
    seconds = time.perf_counter() - start
    print(f"{case}: M[0,0] at zero deflection simplified in {seconds:.2f} s: {simplified}")
    assert theta1 not in simplified.free_symbols
    assert set(p.name for p in simplified.free_symbols) <= set(symbolic.parameters) | {
        s.name for s in S.q[:nj]}
    # the value is the inertia about the base axis, from the masses' positions
    base = numeric.arm
    axis_point, axis = ((0, 0, 0), (0, 1, 0)) if case == "adam" else (
        base.base_translation, (0, 0, 1))
    f = sp.lambdify([list(S.q[:nj])], simplified.xreplace(S.parameter_values))
    for q in _states(numeric.n):
        expected = _rigid_inertia_about_base_axis(numeric, q[:nj], axis_point, axis)
        assert float(f(q[:nj])) == pytest.approx(expected, rel=1e-12)


def test_the_cache_keeps_parameters_apart(tmp_path, monkeypatch):
    monkeypatch.setenv("MODELGEN_CACHE_DIR", str(tmp_path))
    arm = catalogue.planar_two_link()
    first = modelgen.derive(arm, symbolic_parameters=True)
    again = modelgen.derive(arm, symbolic_parameters=True)
    plain = modelgen.derive(arm)
    assert not first.from_cache and again.from_cache and not plain.from_cache
    assert again.parameters == first.parameters and "m_link1" in again.parameters
    assert again.symbolic.compact == first.symbolic.compact
    assert plain.parameters == {}


def test_the_decoder_refuses_a_parameter_named_like_a_coordinate(adam_symbolic):
    data = adam_symbolic.symbolic.to_data()
    assert SymbolicModel.from_data(data).parameters == adam_symbolic.symbolic.parameters
    node = data["parameters"][0][0]
    data["nodes"][node] = ["S", "theta1", {}]
    with pytest.raises(ValueError):
        SymbolicModel.from_data(data)
    data = adam_symbolic.symbolic.to_data()
    data["parameters"][0][1] = float("inf")
    with pytest.raises(ValueError, match="parameter value"):
        SymbolicModel.from_data(data)


def test_a_name_clash_is_refused_with_the_name():
    arm = modelgen.arm_from_dict({
        "name": "clash", "gravity": [0, 0, -9.81],
        "chain": [{"type": "joint", "name": "g", "axis": [0, 0, 1], "drive_inertia": 0.1},
                  {"type": "point_mass", "name": "tip", "mass": 1.0, "position": [1, 0, 0]}],
        "end_effector": {"point": [0, 0, 0]}})
    with pytest.raises(ArmError, match="'g'.*already a coordinate"):
        parameterise(arm)


def test_an_unknown_element_is_refused_not_left_numeric():
    @dataclass(frozen=True)
    class Spring:
        name: str
        stiffness: float

    arm = replace(catalogue.planar_two_link(),
                  chain=(*catalogue.planar_two_link().chain, Spring("s", 3.0)))
    with pytest.raises(ArmError, match=r"chain\[4\].*Spring element is not known"):
        parameterise(arm)


def test_structure_stays_exact_and_other_angles_become_parameters():
    arm = modelgen.arm_from_dict({
        "name": "angles", "gravity": [0, 0, -9.81],
        "chain": [{"type": "joint", "name": "theta1", "axis": [0, 0, 1]},
                  {"type": "joint", "name": "held", "axis": [1, 0, 0], "fixed_angle_deg": 90},
                  {"type": "offset", "translation": [0.3, 0, 0],
                   "rotation": {"axis": [0, 1, 0], "angle": 0.25}},
                  {"type": "point_mass", "name": "tip", "mass": 2.0}],
        "end_effector": {"point": [0, 0, 0]}})
    table = {p.name: p.value for p in parameterise(arm).parameters}
    assert table == {"g": 9.81, "x_offset1": 0.3, "phi_offset1": 0.25, "m_tip": 2.0}
    model = modelgen.derive(arm, use_cache=False, symbolic_parameters=True)
    assert set(model.parameters) <= set(table)
    m00 = sp.trigsimp(model.symbolic.expanded("mass_matrix")[0, 0])
    x, m = sp.Symbol("x_offset1", real=True), sp.Symbol("m_tip", positive=True)
    assert sp.simplify(m00 - m * x**2) == 0


@pytest.mark.parametrize(("value", "exact"), [
    (1.5, sp.Rational(3, 2)), (0.359, sp.Rational(359, 1000)), (-2.0, sp.Integer(-2)),
    (math.sqrt(0.5), sp.sqrt(2) / 2), (math.sqrt(3) / 2, sp.sqrt(3) / 2)])
def test_exact_numbers_of_the_datas_precision(value, exact):
    assert exact_number(value) == exact


def test_an_arbitrary_float_stays_equal():
    x = math.pi / 7
    assert float(exact_number(x)) == x


@pytest.mark.slow
def test_every_element_type_gives_the_numeric_equations_back():
    """Base rotation, a prismatic joint, an offset about a skew axis, an elastic link with tip
    inertia, rod mass, twist and damping, a rigid body and a point mass: named, then with the
    values substituted, equal to the numeric model (CasADi) at a random state."""
    arm = modelgen.arm_from_dict({
        "name": "every", "gravity": [0, -3.0, -9.0],
        "base": {"translation": [0.1, 0, 0.2], "rotation": {"axis": [0, 0, 1], "angle": 0.4}},
        "chain": [
            {"type": "joint", "name": "theta1", "axis": [0, 0, 1], "drive_inertia": 0.01},
            {"type": "joint", "name": "s1", "kind": "prismatic", "axis": [1, 0, 0],
             "drive_inertia": 0.2},
            {"type": "offset", "translation": [0.05, 0.02, 0],
             "rotation": {"axis": [1, 1, 0], "angle": 0.3}},
            {"type": "joint", "name": "theta2", "axis": [0, 1, 0]},
            {"type": "elastic_link", "name": "link1", "length": 0.5, "elastic_length": 0.4,
             "EI": {"y": 50.0, "z": 70.0}, "tip_mass": 0.3,
             "tip_inertia": [0.001, 0.002, 0.003], "mass_per_length": 0.8,
             "rayleigh_beta": 0.002, "twist": True, "GJ": 30.0},
            {"type": "body", "name": "hand", "mass": 0.4, "com": [0.03, 0, 0.01],
             "inertia": [0.002, 0.003, 0.004, 0.0001, 0, 0]},
            {"type": "point_mass", "name": "tool", "mass": 0.1, "position": [0.05, 0, 0]}],
        "end_effector": {"point": [0.06, 0, 0]}})
    named = modelgen.derive(arm, use_cache=False, symbolic_parameters=True)
    numeric = modelgen.derive(arm, use_cache=False)
    for name in ("phi_base", "J_s1", "phi_offset1", "GJ_link1", "I_yy_link1", "mu_link1",
                 "I_xy_hand", "z_hand", "x_tool", "x_ee"):
        assert name in named.parameters
    assert named.parameters["g"] == pytest.approx(math.hypot(3.0, 9.0))
    S = named.symbolic
    q = np.random.default_rng(5).uniform(-0.05, 0.05, numeric.n)
    for key in ("mass_matrix", "bias_vector", "gravity_vector", "stiffness_matrix",
                "damping_matrix", "end_effector_position"):
        if key not in S.compact:
            continue
        f = S.lambdify(key)  # the compact program, the values substituted
        function = numeric.functions[key]
        expected = (function(q, q) if function.n_in() == 2 else function(q)).full()
        got = np.array(f(q, q), dtype=float).reshape(expected.shape)
        assert np.max(np.abs(got - expected)) < 1e-10 * (1 + np.max(np.abs(expected))), key


@pytest.mark.slow
def test_emission_from_named_parameters_prints_numbers(tmp_path):
    """A law built on a model in named parameters emits numbers, not parameter names, and
    its emitted step equals the numeric model's at random inputs."""
    from helpers import ADAM

    from modelgen.control.law import build_control_law
    from modelgen.emit import emit
    from modelgen.pipeline import build_pipeline
    from modelgen.sim.controllers import load_emitted_python

    numeric = build_pipeline(ADAM)
    arm = numeric.arm
    named = modelgen.derive(arm, symbolic_parameters=True)
    law = build_control_law(named, numeric.constraint, numeric.decomposition,
                            settings=arm.controller)
    for lang in ("c", "python"):
        emit(numeric.law, lang, tmp_path / f"numeric-{lang}")
        emit(law, lang, tmp_path / f"named-{lang}")
    def identifiers(which: str) -> set[str]:
        text = (tmp_path / f"{which}-c" / "adam_controller.c").read_text()
        return set(re.findall(r"[A-Za-z_][A-Za-z0-9_]*", text)) - set(
            re.findall(r"\bw[0-9]+\b", text))   # less the numbered intermediates

    assert identifiers("named") - identifiers("numeric") == set()   # no parameter names
    steps = [load_emitted_python(tmp_path / f"{which}-python" / "adam_controller.py")
             .Controller() for which in ("numeric", "named")]
    rng = np.random.default_rng(3)
    theta0 = np.radians([0.0, 30.0, -30.0])
    for k in range(50):
        args = (0.01 * k, theta0 + rng.uniform(-0.2, 0.2, 3), rng.uniform(-1e-3, 1e-3, 4),
                rng.uniform(0, 20), numeric.model.end_effector_position(
                    np.r_[theta0, np.zeros(4)]) + rng.uniform(-0.01, 0.01, 3), 10.0)
        a, b = (step.step(*args) for step in steps)
        assert np.abs(a - b).max() <= 1e-12 * max(np.abs(a).max(), 1.0)
