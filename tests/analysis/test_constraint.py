"""Constraints phi(p, t) = 0: parsing, the constraint Jacobian (paper Eq. 4), the normal and the
multiplier (Eq. 5), the task section and the static deflections (Eqs. 9-10)."""

from __future__ import annotations

import math
import pickle
import re

import numpy as np
import pytest
import sympy as sp
import yaml

import modelgen
from modelgen.analysis import constraint
from modelgen.analysis.statics import StaticDeflectionError
from modelgen.errors import ArmError, ConstraintError
from modelgen.model import catalogue
from modelgen.model.expression import T
from modelgen.model.expression_text import FUNCTION_NAMES
from modelgen.model.settings import TaskConstraintError, TaskSettings

WALL = "y - 0.375"
NOMINAL = np.radians([0.0, 30.0, -30.0])


@pytest.fixture(scope="module")
def adam() -> modelgen.Model:
    return modelgen.derive(catalogue.adam())


@pytest.fixture(scope="module")
def chain3() -> modelgen.Model:
    return modelgen.derive(catalogue.flexible_chain(3))


def _random_q(model: modelgen.Model, rng: np.random.Generator) -> np.ndarray:
    return np.concatenate([rng.uniform(-1.5, 1.5, model.n_joints),
                           rng.uniform(-0.02, 0.02, model.n - model.n_joints)])


# ---- parsing ---------------------------------------------------------------------------------


@pytest.mark.parametrize("text, p, value", [
    ("y - 0.375", (0.1, 0.5, -2.0), 0.125),
    ("x^2 + y**2 + z**2 - 1", (0.6, 0.8, 0.0), 0.0),
    ("sqrt(x**2 + z**2) - 2*Abs(y) + exp(0) - cos(pi)", (3.0, -1.0, 4.0), 5.0),
    ("x - 0.1*sin(2*pi*t)", (0.0, 0.0, 0.0), 0.0),
    ("1/2*x + E*y - log(E)", (2.0, 0.0, 0.0), 0.0),
])
def test_parse_and_value(text: str, p: tuple, value: float) -> None:
    c = modelgen.Constraint(text)
    assert c.value(p) == pytest.approx(value, abs=1e-12)
    assert c.value(np.array([p, p])).shape == (2,)
    assert str(c) == text


def test_gradient_normal_multiplier() -> None:
    wall = modelgen.Constraint(WALL)
    p = np.array([-0.933, 0.375, 0.0])
    np.testing.assert_allclose(wall.gradient(p), [0.0, 1.0, 0.0])
    np.testing.assert_allclose(wall.normal(p), [0.0, 1.0, 0.0])
    assert wall.multiplier(10.0, p) == pytest.approx(10.0)
    # the environment pushes the end-effector back along -n (the arm is on phi < 0)
    np.testing.assert_allclose(wall.contact_force(10.0, p), [0.0, -10.0, 0.0])
    assert wall.is_linear and not wall.is_rheonomous

    scaled = modelgen.Constraint("2*y - 0.75")  # the same wall, |grad phi| = 2
    np.testing.assert_allclose(scaled.normal(p), [0.0, 1.0, 0.0])
    assert scaled.multiplier(10.0, p) == pytest.approx(5.0)

    sphere = modelgen.Constraint("x**2 + y**2 + z**2 - 1")
    q = np.array([0.6, 0.8, 0.0])
    np.testing.assert_allclose(sphere.gradient(q), 2 * q)
    np.testing.assert_allclose(sphere.normal(q), q)
    assert sphere.multiplier(3.0, q) == pytest.approx(1.5)
    assert not sphere.is_linear
    pts = np.array([[0.6, 0.8, 0.0], [0.0, 0.0, 2.0]])
    np.testing.assert_allclose(sphere.normal(pts), [[0.6, 0.8, 0.0], [0.0, 0.0, 1.0]])
    np.testing.assert_allclose(sphere.multiplier(4.0, pts), [2.0, 1.0])
    with pytest.raises(ConstraintError, match="grad phi vanishes"):
        sphere.normal([0.0, 0.0, 0.0])
    assert modelgen.Constraint("x - t").is_rheonomous


def test_plane_shortcut() -> None:
    wall = modelgen.Constraint.plane([0, 1, 0], 0.375)
    assert wall.expression == WALL
    assert wall == modelgen.Constraint(WALL)
    tilted = modelgen.Constraint.plane([3.0, 0.0, -4.0], -1.0)
    p = np.array([0.2, 5.0, 0.7])
    assert tilted.value(p) == pytest.approx((3 * 0.2 - 4 * 0.7) / 5 + 1.0, abs=1e-15)
    np.testing.assert_allclose(tilted.normal(p), [0.6, 0.0, -0.8])
    assert tilted.multiplier(7.0, p) == pytest.approx(7.0)
    assert modelgen.Constraint.plane([0, 0, -1], 0).expression == "-z"
    with pytest.raises(ConstraintError, match="zero vector"):
        modelgen.Constraint.plane([0, 0, 0], 1.0)
    with pytest.raises(ConstraintError, match="3 numbers"):
        modelgen.Constraint.plane([0, 1], 1.0)


def test_pickle_roundtrip() -> None:
    c = modelgen.Constraint("x**2 - sin(y) + z")
    back = pickle.loads(pickle.dumps(c))
    assert back == c
    assert back.value((1.0, 0.0, 2.0)) == pytest.approx(3.0)


@pytest.mark.parametrize("text, problem", [
    ("y -", "does not parse"),
    ("y - (0.375", "does not parse"),
    ("", "empty"),
    ("y = 0.375", "not an equation"),
    ("y == 0.375", "not an equation or comparison"),
    ("w - 1", "unknown name 'w'"),
    ("x + theta1", "unknown name 'theta1'"),
    ("__import__('os')", "unknown function '__import__'"),
    ("__import__('os').system('true')", "attribute access"),
    ("x.conjugate()", "attribute access"),
    ("(lambda: 1)() + x", "lambda"),
    ("[x][0]", "not allowed"),
    ("x if y else z", "not allowed"),
    ("eval('1') + x", "unknown function 'eval'"),
    ("sin + x", "must be called"),
    ("sin(x, y)", "exactly one argument"),
    ("x + 'a'", "not a real number"),
    ("x + 1j", "not a real number"),
    ("x & y", "not allowed"),
    ("1 + 2", "is constant"),
    ("sin(1) * pi", "is constant"),
    ("t - 1", "is constant"),
    ("x + sqrt(-1)", "not a finite real"),
    ("x + 1/0", "not a finite real"),
    ("x + 9**9**9", "too large"),
])
def test_bad_expressions(text: str, problem: str) -> None:
    with pytest.raises(ConstraintError, match="constraint|expression") as info:
        modelgen.Constraint(text)
    assert problem in str(info.value)
    if text:
        assert repr(text) in str(info.value)  # the message names the expression


def test_not_a_string() -> None:
    with pytest.raises(ConstraintError, match="expression string"):
        modelgen.Constraint(0.375)  # type: ignore[arg-type]


#: A comment that closes the C header's comment and defines a constructor run on dlopen.
C_PAYLOAD = ('(y - 0.375 # */ __attribute__((constructor)) static void pwn(void) '
             '{ remove("x"); } /*\n)')
#: A comment that closes the Python module's docstring and runs code on import.
PY_PAYLOAD = '(y - 0.375 # """\nimport os; os.remove("x")\n"""\n)'


@pytest.mark.parametrize("text, what, column", [
    (C_PAYLOAD, "a comment ('#')", 12),
    (PY_PAYLOAD, "a comment ('#')", 12),
    ("y - 0.375 # see */", "a comment ('#')", 11),
    ("y - 0.375 # \\N", "a comment ('#')", 11),
    ("(y - 0.375\n)", "a line break ('\\n')", 11),
    ("y - 0.375\r", "a line break ('\\r')", 10),
    ("y -\t0.375", "the character '\\t' (U+0009)", 4),
    ("y - 0.375\x00", "the character '\\x00' (U+0000)", 10),
    ("y - 0.375\u2028", "the character '\\u2028' (U+2028)", 10),
    ("\u03b8 - y", "the character '\u03b8' (U+03B8)", 1),
    ("x + 1_000*y", "the character '_' (U+005F)", 6),  # valid syntax, not a needed character
])
def test_comments_line_breaks_and_other_characters_are_refused(text: str, what: str,
                                                               column: int) -> None:
    """The syntax tree never shows comments: the text itself must be one plain line."""
    with pytest.raises(ConstraintError) as info:
        modelgen.Constraint(text)
    message = str(info.value)
    assert f"{what} at column {column} is not allowed" in message
    assert "\n" not in message  # one line, whatever the text holds


@pytest.mark.parametrize("payload", [C_PAYLOAD, PY_PAYLOAD])
def test_payloads_are_refused_from_an_arm_files_task(payload: str) -> None:
    with pytest.raises(TaskConstraintError) as info:
        modelgen.Constraint.from_task({"constraint": payload}, source="arm.yaml")
    assert info.value.field == "task.constraint"
    assert "a comment ('#') at column 12 is not allowed" in str(info.value)
    raw = yaml.safe_load((catalogue.ARMS_DIR / "adam.yaml").read_text())
    raw["task"]["constraint"] = payload
    with pytest.raises(ConstraintError, match="task.constraint"):
        TaskSettings.from_arm(modelgen.arm_from_dict(raw, source="adam-copy.yaml"))


def _nested(function: str, depth: int) -> str:
    return f"{function}(" * depth + "x" + ")" * depth


@pytest.mark.parametrize("text, problem", [
    (_nested("sin", 150), "more than 32 levels of parentheses"),
    (_nested("", 40) + " + y", "more than 32 levels of parentheses"),
    ("**".join(["x"] * 40), "more than 32 levels deep"),
    ("-" * 40 + "x", "more than 32 levels deep"),
    ("x" + "*(x+x" * 20 + ")" * 20, "more than 32 levels deep"),
])
def test_deep_nesting_is_refused_up_front(text: str, problem: str) -> None:
    """150 nested sin() ended in a RecursionError inside SymPy; now a ConstraintError."""
    with pytest.raises(ConstraintError, match=problem):
        modelgen.Constraint(text)


def test_the_deepest_accepted_nesting_and_long_sums_work() -> None:
    deep = modelgen.Constraint(_nested("sin", 32))
    value = 0.3
    for _ in range(32):
        value = math.sin(value)
    assert deep.value((0.3, 0.0, 0.0)) == pytest.approx(value, rel=1e-14)
    assert deep.gradient((0.3, 0.0, 0.0))[0] > 0
    long_sum = modelgen.Constraint("+".join(["x"] * 600) + "-y")  # a flat sum: one level
    np.testing.assert_allclose(long_sum.gradient((0.0, 0.0, 0.0)), [600.0, -1.0, 0.0])


@pytest.mark.parametrize("text, canonical", [
    ("y - 0.375", "y - 0.375"),
    ("  y-0.375 ", "y - 0.375"),
    ("x^2 + y**2 + z**2 - 1", "x**2 + y**2 + z**2 - 1"),
    ("1/2*x + E*y - log(E)", "x/2 + E*y - 1"),
    ("1e-20*x + 1e20*y", "1e-20*x + 1e+20*y"),
    ("x - 0.1*sin(2*pi*t)", "x - 0.1*sin(2*pi*t)"),
    ("x**-2 + 1/sqrt(y) + Abs(z)", None),
    ("exp(x) + E**y + atan(tanh(z))", None),
    ("0.1*x + 0.2*y + 1.0000000000000002*z", None),
])
def test_canonical_text_is_printed_from_the_expression(text: str, canonical: str | None
                                                       ) -> None:
    c = modelgen.Constraint(text)
    if canonical is not None:
        assert c.canonical == canonical
    tokens = re.findall(r"[A-Za-z]+", c.canonical)
    assert set(tokens) <= {"x", "y", "z", "t", "pi", "E", "e", *FUNCTION_NAMES}
    assert set(c.canonical) <= set("xyztpiE0123456789.+-*/() e" + "".join(FUNCTION_NAMES))
    again = modelgen.Constraint(c.canonical)  # parses back to the same expression
    assert sp.simplify(again.expr - c.expr) == 0
    assert again.canonical == c.canonical


def test_plane_canonical_text() -> None:
    assert modelgen.Constraint.plane([0, 1, 0], 0.375).canonical == "y - 0.375"
    assert modelgen.Constraint.plane([3, 0, -4], -1).canonical == "0.6*x - 0.8*z + 1.0"


# ---- the constraint Jacobian (paper Eq. 4) ----------------------------------------------------


def _fd_jacobian(model: modelgen.Model, c: modelgen.Constraint, q: np.ndarray,
                 h: float = 1e-6) -> np.ndarray:
    out = np.empty(model.n)
    for k in range(model.n):
        dq = np.zeros(model.n)
        dq[k] = h
        out[k] = (c.value(model.end_effector_position(q + dq))
                  - c.value(model.end_effector_position(q - dq))) / (2 * h)
    return out


@pytest.mark.parametrize("which", ["adam", "chain3"])
@pytest.mark.parametrize("text", [WALL, "x**2 + 0.5*y*z - 0.3*sin(2*z) - 0.1", "z - 0.2"])
def test_jacobian_matches_finite_differences(which: str, text: str,
                                             request: pytest.FixtureRequest) -> None:
    model = request.getfixturevalue(which)
    c = modelgen.Constraint(text)
    rng = np.random.default_rng(7)
    for _ in range(5):
        q = _random_q(model, rng)
        j = model.constraint_jacobian(q, c)
        assert j.shape == (model.n,)
        np.testing.assert_allclose(j, _fd_jacobian(model, c, q), atol=1e-7, rtol=0)
        np.testing.assert_allclose(j, c.jacobian(model, q), atol=0, rtol=0)


def test_jacobian_many(chain3: modelgen.Model) -> None:
    c = modelgen.Constraint("x*y - z**2")
    rng = np.random.default_rng(3)
    Q = np.array([_random_q(chain3, rng) for _ in range(6)])
    many = c.jacobian_many(chain3, Q)
    assert many.shape == (6, chain3.n)
    for q, row in zip(Q, many, strict=True):
        np.testing.assert_allclose(row, c.jacobian(chain3, q), atol=1e-13)


@pytest.mark.slow
@pytest.mark.parametrize("which", ["adam", "chain3"])
def test_symbolic_jacobian_matches_numeric(which: str, request: pytest.FixtureRequest) -> None:
    model = request.getfixturevalue(which)
    c = modelgen.Constraint("x**2 + y - 0.3*sin(z - t)")
    row = c.symbolic_jacobian(model)
    assert row.shape == (1, model.n)
    assert row.free_symbols <= set(model.symbolic.q) | {T}
    f = sp.lambdify([list(model.symbolic.q), T], row, modules="numpy")
    phi = sp.lambdify([list(model.symbolic.q), T], c.symbolic_value(model), modules="numpy")
    rng = np.random.default_rng(11)
    for time in (0.0, 0.4):
        q = _random_q(model, rng)
        np.testing.assert_allclose(np.asarray(f(q, time), dtype=float).ravel(),
                                   c.jacobian(model, q, time), atol=1e-12)
        assert phi(q, time) == pytest.approx(c.value(model.end_effector_position(q), time))


def test_adam_jacobian_at_nominal(adam: modelgen.Model) -> None:
    """Joint 1's axis is the wall normal: its entry is zero, and so are the z deflections'."""
    wall = modelgen.Constraint(WALL)
    q = np.concatenate([NOMINAL, np.zeros(4)])
    np.testing.assert_allclose(adam.end_effector_position(q), [-0.9330127, 0.375, 0.0],
                               atol=1e-7)
    j = dict(zip(adam.coordinates, adam.constraint_jacobian(q, wall), strict=True))
    for name in ("theta1", "dz3", "dz5"):
        assert abs(j[name]) < 1e-14
    for name in ("theta2", "theta4", "dy3", "dy5"):
        assert abs(j[name]) > 0.1


# ---- the task section ------------------------------------------------------------------------


def test_adam_task_section() -> None:
    arm = catalogue.adam()
    settings = TaskSettings.from_arm(arm)
    assert modelgen.Constraint.from_task(settings) == modelgen.Constraint(WALL)
    assert dict(settings.nominal) == pytest.approx(
        {"theta1": 0.0, "theta2": math.radians(30), "theta4": math.radians(-30)})
    assert modelgen.Constraint.from_task(arm.task, arm.source) == modelgen.Constraint(WALL)


def test_task_plane_and_options() -> None:
    task = {"plane": {"normal": [0, 2, 0], "offset": 0.375},
            "nominal_posture": {"theta2": 0.5}, "nominal_posture_deg": {"theta4": -30},
            "decomposition": {"range_deg": 10, "samples": 50, "threshold": 0.1,
                              "deflections": "zero", "seed": 3}}
    s = TaskSettings.from_task(task, joint_names=("theta1", "theta2", "theta4"))
    assert modelgen.Constraint.from_task(s) == modelgen.Constraint(WALL)
    assert dict(s.nominal) == pytest.approx({"theta2": 0.5, "theta4": math.radians(-30)})
    assert (s.range_deg, s.samples, s.threshold, s.deflections, s.seed) == (
        10.0, 50, 0.1, "zero", 3)


@pytest.mark.parametrize("task, field, problem", [
    ({"constraint": WALL, "wall": 1}, "task.wall", "unknown key"),
    ({"constrain": WALL}, "task.constrain", "did you mean 'constraint'"),
    ({"constraint": "w - 1"}, "task.constraint", "unknown name 'w'"),
    ({"constraint": "1 + 2"}, "task.constraint", "is constant"),
    ({"constraint": WALL, "plane": {"normal": [0, 1, 0], "offset": 0}}, "task.plane",
     "not both"),
    ({"plane": {"normal": [0, 0, 0], "offset": 1}}, "task.plane.normal", "zero vector"),
    ({"plane": {"normal": [0, 1, 0]}}, "task.plane.offset", "missing"),
    ({"nominal_posture_deg": {"theta9": 3}}, "task.nominal_posture_deg.theta9",
     "unknown joint"),
    ({"nominal_posture_deg": {"theta2": "a"}}, "task.nominal_posture_deg.theta2",
     "must be a number"),
    ({"nominal_posture": {"theta2": 0.1}, "nominal_posture_deg": {"theta2": 3}},
     "task.nominal_posture_deg.theta2", "both"),
    ({"decomposition": {"threshold": 1.5}}, "task.decomposition.threshold", "between 0 and 1"),
    ({"decomposition": {"samples": 0}}, "task.decomposition.samples", "integer >= 1"),
    ({"decomposition": {"range_deg": -1}}, "task.decomposition.range_deg", "positive"),
    ({"decomposition": {"deflections": "rigid"}}, "task.decomposition.deflections",
     "'zero' or 'static'"),
    ({"decomposition": {"sample": 3}}, "task.decomposition.sample", "unknown key"),
])
def test_task_errors(task: dict, field: str, problem: str) -> None:
    with pytest.raises(TaskConstraintError) as info:
        TaskSettings.from_task(task, source="arm.yaml", joint_names=("theta1", "theta2"))
    err = info.value
    assert isinstance(err, ArmError) and isinstance(err, ConstraintError)
    assert err.field == field
    assert problem in str(err)
    assert str(err).startswith(f"arm.yaml: {field}")


def test_task_without_constraint() -> None:
    with pytest.raises(ArmError, match="task.constraint: missing"):
        modelgen.Constraint.from_task({"nominal_posture": {}})


def test_arm_file_task_is_checked() -> None:
    raw = yaml.safe_load((catalogue.ARMS_DIR / "adam.yaml").read_text())
    raw["task"] = {"constraint": WALL, "colour": "red"}
    with pytest.raises(ArmError, match="adam-copy.yaml: task.colour: unknown key"):
        modelgen.arm_from_dict(raw, source="adam-copy.yaml")  # checked when the arm is read


# ---- static deflections (paper Eqs. 9-10) ----------------------------------------------------


@pytest.mark.parametrize("slope_coupling", [True, False])
def test_cantilever_sag(slope_coupling: bool) -> None:
    """A horizontal cantilever (link along x, gravity along -y) sags m g l_e^3 / (3 EI)."""
    EI, le, m, g = 288.1, 0.359, 0.7, 9.81
    model = modelgen.derive(catalogue.single_link(EI=EI, elastic_length=le, tip_mass=m,
                                                  gravity=(0.0, -g, 0.0),
                                                  slope_coupling=slope_coupling))
    e = modelgen.static_deflection(model, np.zeros(model.n_joints))
    expected = m * g * le**3 / (3 * EI)
    assert e[0] == pytest.approx(-expected, rel=1e-10)  # dy: down, along -y
    assert e[1] == pytest.approx(0.0, abs=1e-15)  # dz: no load


def test_adam_static_deflection_under_gravity(adam: modelgen.Model) -> None:
    e = modelgen.static_deflection(adam, NOMINAL)
    q = np.concatenate([NOMINAL, e])
    residual = (adam.elastic_force(q) + adam.gravity_vector(q))[adam.n_joints:]
    assert np.abs(residual).max() < 1e-9
    # slope coupling makes g2 depend on e: the solution is not the linear K22^-1 g2(theta, 0)
    q0 = np.concatenate([NOMINAL, np.zeros(4)])
    linear = -adam.gravity_vector(q0)[3:] / np.diag(adam.stiffness_matrix())[3:]
    assert np.abs(e - linear).max() > 1e-9
    np.testing.assert_allclose(e, linear, atol=1e-5)
    # with theta1 off zero, gravity (along -x) has a component across the arm's plane
    e1 = modelgen.static_deflection(adam, np.radians([15.0, 30.0, -30.0]))
    assert abs(e1[1]) > 1e-5 and abs(e1[3]) > 1e-5


def test_adam_static_deflection_under_contact(adam: modelgen.Model) -> None:
    """Eq. 9: with f_n > 0 the wall pushes the end-effector back along -y."""
    wall = modelgen.Constraint(WALL)
    f_n = 10.0
    e_g = modelgen.static_deflection(adam, NOMINAL)
    e_c = modelgen.static_deflection(adam, NOMINAL, constraint=wall, f_n=f_n)
    q = np.concatenate([NOMINAL, e_c])
    lam = wall.multiplier(f_n, adam.end_effector_position(q))
    residual = ((adam.elastic_force(q) + adam.gravity_vector(q))[3:]
                + wall.jacobian(adam, q)[3:] * lam)
    assert np.abs(residual).max() < 1e-9
    p_g = adam.end_effector_position(np.concatenate([NOMINAL, e_g]))
    p_c = adam.end_effector_position(q)
    assert p_c[1] < p_g[1] - 1e-3  # moved toward -y, away from the wall
    assert abs(p_c[2] - p_g[2]) < 1e-12  # nothing across the arm's plane
    # the deflection change is close to the linear estimate -K22^-1 j_phi_e^T lambda
    j_e = wall.jacobian(adam, np.concatenate([NOMINAL, e_g]))[3:]
    linear = -j_e * lam / np.diag(adam.stiffness_matrix())[3:]
    np.testing.assert_allclose(e_c - e_g, linear, rtol=0.05, atol=1e-6)
    # the z deflections feel no contact force (free subsystem, Eq. 10)
    assert abs(e_c[1]) < 1e-12 and abs(e_c[3]) < 1e-12
    # f_n = 0 is the gravity-only deflection
    np.testing.assert_allclose(
        modelgen.static_deflection(adam, NOMINAL, constraint=wall, f_n=0.0), e_g, atol=1e-15)


def test_static_deflection_errors(adam: modelgen.Model) -> None:
    with pytest.raises(ConstraintError, match="needs a constraint"):
        modelgen.static_deflection(adam, NOMINAL, f_n=5.0)
    with pytest.raises(StaticDeflectionError, match="did not converge"):
        modelgen.static_deflection(adam, NOMINAL, max_iter=0)
    with pytest.raises(ValueError, match="3 joint angles"):
        modelgen.static_deflection(adam, np.zeros(7))


_EVERY_FUNCTION = ("exp(x/3)*tanh(y) - atan(z) + log(2 + x) - asin(y/2) + acos(z/2) + sinh(x)"
                   " - cosh(y/2) + tan(z/2) + sqrt(1.5 + x*y) + Abs(z - 0.1) + pi*E"
                   " + sin(3*x)*cos(t) + (x - 0.5)^3 - y/(1 + x**2) + 2**(x*t)")


@pytest.mark.parametrize("text", ["y - 0.375", "x**2 + y**2 + z**2 - 0.25", _EVERY_FUNCTION])
def test_values_and_gradients_are_sympys_lambdify(text: str) -> None:
    """The constraint's value and gradient (walked into closures, not printed as code) equal
    SymPy's lambdify of the same expression and its derivatives, on NumPy and on CasADi
    values, for every elementary function a constraint may call (Abs's derivative brings in
    sign)."""
    import casadi as ca

    from modelgen.control.casadi_step import _CASADI_FUNCTIONS
    from modelgen.model.expression import T, X, Y, Z, tree_function

    c = constraint.Constraint(text)
    args = (X, Y, Z, T)
    pts = np.random.default_rng(3).uniform(-0.9, 0.9, (40, 3))
    for t in (0.0, 0.7):
        ref = sp.lambdify(args, c.expr, "numpy")(pts[:, 0], pts[:, 1], pts[:, 2], t)
        np.testing.assert_allclose(c.value(pts, t), ref, rtol=1e-14, atol=1e-14)
        grads = [sp.lambdify(args, sp.diff(c.expr, s), "numpy") for s in (X, Y, Z)]
        ref_g = np.stack([np.broadcast_to(g(pts[:, 0], pts[:, 1], pts[:, 2], t), (40,))
                          for g in grads], axis=1)
        np.testing.assert_allclose(c.gradient(pts, t), ref_g, rtol=1e-14, atol=1e-14)
        sym = [ca.SX.sym(n) for n in "xyzt"]
        for s, ref_col in zip((X, Y, Z), ref_g.T, strict=True):
            fn = ca.Function("g", sym, [tree_function(sp.diff(c.expr, s), args,
                                                      _CASADI_FUNCTIONS)(*sym)])
            got = [float(fn(*p, t)) for p in pts[:5]]
            np.testing.assert_allclose(got, ref_col[:5], rtol=1e-13, atol=1e-14)


def test_a_node_the_walk_does_not_know_is_named() -> None:
    from modelgen.model.expression import NUMPY_FUNCTIONS, X, tree_function

    ramp = sp.Piecewise((X, X > 0), (0, True))
    with pytest.raises(ValueError, match="cannot evaluate a StrictGreaterThan node"):
        tree_function(ramp, (X,), NUMPY_FUNCTIONS)
    # evaluator falls back on SymPy's lambdify for it: max(x, 0)
    from modelgen.model.expression import evaluator

    x = np.array([-1.5, 0.0, 2.5])
    np.testing.assert_array_equal(evaluator(ramp, (X,), NUMPY_FUNCTIONS, "numpy")(x),
                                  [0.0, 0.0, 2.5])
