"""The compiled plant's Radau IIA integrator (modelgen/native/radau_iia.c) on linear
systems with a held input, against their exact solution by the matrix exponential, and its
order, tolerances, carried state, bounds, failures and warnings."""

from __future__ import annotations

import subprocess

import casadi as ca
import numpy as np
import pytest
from scipy.linalg import expm

from modelgen import arm_from_dict, derive
from modelgen.compile import compiler
from modelgen.native import (
    CONFIG_HEADER,
    RADAU_SOURCE,
    config_header,
    integrator_source,
    radau_coefficients,
)
from modelgen.sim.drive import Drive
from modelgen.sim.plant import Plant
from modelgen.sim.plant_library import (
    CompiledIntegrator,
    PlantEquations,
    compile_plant_library,
    is_second_order,
)
from modelgen.sim.simulate import State, simulate
from modelgen.sim.wall import Wall

pytestmark = pytest.mark.needs_cc

PERIOD = 0.01


def linear_system(omega: float, zeta: float, coupling: float, rate: float
                  ) -> tuple[np.ndarray, np.ndarray]:
    """A damped oscillator driven through a first-order lag of ``rate`` [1/s] from the held
    input u: x = [q, v, s], q' = v, v' = -omega^2 q - 2 zeta omega v + coupling s,
    s' = rate (u - s). Returns A (3, 3) and b (3,) of x' = A x + b u."""
    A = np.array([[0.0, 1.0, 0.0], [-omega ** 2, -2 * zeta * omega, coupling],
                  [0.0, 0.0, -rate]])
    return A, np.array([0.0, 0.0, rate])


def linear_equations(A: np.ndarray, b: np.ndarray) -> PlantEquations:
    x, p = ca.SX.sym("x", 3), ca.SX.sym("p", 1)
    ode = ca.mtimes(ca.DM(A), x) + ca.DM(b) * p[0]
    q = x[:1]
    return PlantEquations(x, p, ode, ca.jacobian(ode, x), q, ca.vertcat(q, 0, 0), q[0] * p[0])


#: Two masses (1 kg) on springs [N/m], the first behind a stiff velocity servo (1e3 N s/m,
#: eigenvalue about -1e3 /s) driven by u, the second coupled to it and lightly damped.
STIFFNESS = np.array([[400.0, -100.0], [-100.0, 2.5e4]])
DAMPING = np.array([[1.0e3, 0.0], [0.0, 5.0]])
SERVO = np.array([1.0e3, 0.0])


def second_order_equations() -> tuple[PlantEquations, np.ndarray, np.ndarray]:
    """x = [q; v], q' = v, v' = -K q - C v + b u: the plant's structure, with A and b."""
    q, v, p = ca.SX.sym("q", 2), ca.SX.sym("v", 2), ca.SX.sym("p", 1)
    x = ca.vertcat(q, v)
    ode = ca.vertcat(v, -ca.mtimes(ca.DM(STIFFNESS), q) - ca.mtimes(ca.DM(DAMPING), v)
                     + ca.DM(SERVO) * p[0])
    A = np.block([[np.zeros((2, 2)), np.eye(2)], [-STIFFNESS, -DAMPING]])
    eq = PlantEquations(x, p, ode, ca.jacobian(ode, x), q, ca.vertcat(q, 0), q[1] * p[0])
    return eq, A, np.r_[0.0, 0.0, SERVO]


@pytest.fixture(scope="module")
def library(tmp_path_factory):
    """One compiled library per system: stiff (lag 1e4 /s: the velocity servo's scale) and
    non-stiff (for the order), both with a 30 Hz oscillator; and the second-order system."""
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("MODELGEN_CACHE_DIR", str(tmp_path_factory.mktemp("cache")))
        built = {}
        for kind, rate in (("stiff", 1.0e4), ("smooth", 50.0)):
            A, b = linear_system(2 * np.pi * 30.0, 0.02, 50.0, rate)
            lib, _ = compile_plant_library(linear_equations(A, b), f"linear_{kind}",
                                           f"linear_{kind}")
            built[kind] = (lib, A, b)
        eq, A, b = second_order_equations()
        built["second_order"] = (compile_plant_library(eq, "masses", "masses")[0], A, b)
        return built


def exact_run(A, b, x0, inputs, period, n_out):
    """The exact states (len(inputs) * n_out, nx) on the output grid, u held per sample."""
    nx = len(b)
    aug = np.zeros((nx + 1, nx + 1))
    aug[:nx, :nx] = A
    out, x = [], np.asarray(x0, dtype=float)
    for u in inputs:
        aug[:nx, nx] = b * u
        step = expm(aug * period / n_out)
        for _ in range(n_out):
            x = (step @ np.r_[x, 1.0])[:nx]
            out.append(x)
    return np.array(out)


def integrated_run(integrator, x0, inputs, period, n_out):
    out, x = [], np.asarray(x0, dtype=float)
    for u in inputs:
        xs = integrator.advance(x, [u], period, n_out)
        out.extend(xs)
        x = xs[-1]
    return np.array(out)


INPUTS = np.sin(0.7 * np.arange(40)) + 0.3     # a held input that jumps every sample
X0 = np.array([1e-3, 0.0, 0.0])


def test_method_coefficients_are_radau_iia():
    """The transformation block-diagonalises A^-1; the nodes are the Radau points."""
    k = radau_coefficients()
    s6 = np.sqrt(6.0)
    assert (k["c1"], k["c2"]) == pytest.approx(((4 - s6) / 10, (4 + s6) / 10), rel=1e-15)
    A = np.array([[(88 - 7 * s6) / 360, (296 - 169 * s6) / 1800, (-2 + 3 * s6) / 225],
                  [(296 + 169 * s6) / 1800, (88 + 7 * s6) / 360, (-2 - 3 * s6) / 225],
                  [(16 - s6) / 36, (16 + s6) / 36, 1 / 9]])
    block = np.array([[k["gamma"], 0, 0], [0, k["alpha"], -k["beta"]],
                      [0, k["beta"], k["alpha"]]])
    np.testing.assert_allclose(k["ti"] @ np.linalg.inv(A) @ k["t"], block, atol=1e-12)
    # the eigenvalues of A^-1 in closed form and the transformation as printed in Hairer's
    # RADAU5 (same normalisation: the last row of T is [1, 1, 0])
    assert k["gamma"] == pytest.approx(30 / (6 + 81 ** (1 / 3) - 9 ** (1 / 3)), rel=1e-13)
    alpha, beta = (12 - 81 ** (1 / 3) + 9 ** (1 / 3)) / 60, (81 ** (1 / 3) + 9 ** (1 / 3)) \
        * np.sqrt(3) / 60
    norm = alpha ** 2 + beta ** 2
    assert (k["alpha"], k["beta"]) == pytest.approx((alpha / norm, beta / norm), rel=1e-13)
    np.testing.assert_allclose(
        [k["t"][0, 1], k["t"][0, 2], k["t"][1, 1], k["t"][1, 2], *k["ti"][1], *k["ti"][2]],
        [-0.14125529502095420843, -3.0029194105147424492e-2, 0.20412935229379993199,
         0.38294211275726193779, -4.1787185915519047273, -0.32768282076106238708,
         0.47662355450055045196, -0.50287263494578687595, 2.5719269498556054292,
         -0.59603920482822492497], rtol=1e-13)
    np.testing.assert_array_equal(k["t"][2], [1.0, 1.0, 0.0])


@pytest.mark.slow
@pytest.mark.parametrize("n_out", [1, 5])
def test_stiff_linear_system_matches_the_matrix_exponential(library, n_out):
    lib, A, b = library["stiff"]
    integrator = CompiledIntegrator(lib, rtol=1e-7, atol=1e-10)
    got = integrated_run(integrator, X0, INPUTS, PERIOD, n_out)
    exact = exact_run(A, b, X0, INPUTS, PERIOD, n_out)
    scale = np.abs(exact).max(axis=0)
    assert np.abs(exact[:, 0]).max() > 1e-3                    # the input drives the oscillator
    np.testing.assert_allclose(got / scale, exact / scale, rtol=0, atol=1e-6)
    stats = dict(zip(("steps", "accepted"), integrator.statistics[:2], strict=False))
    assert stats["accepted"] >= n_out * len(INPUTS)             # lands on every grid point


def test_second_order_system_is_reduced_and_matches_the_matrix_exponential(library):
    """The plant's structure (x = [q; v], q' = v), whose Newton systems the integrator
    reduces to the velocities, against the matrix exponential."""
    assert is_second_order(second_order_equations()[0])
    assert not is_second_order(linear_equations(*linear_system(1.0, 0.1, 1.0, 1.0)))
    lib, A, b = library["second_order"]
    x0 = np.array([1e-3, -2e-4, 0.0, 0.0])
    integrator = CompiledIntegrator(lib)
    got = integrated_run(integrator, x0, INPUTS, PERIOD, 5)
    exact = exact_run(A, b, x0, INPUTS, PERIOD, 5)
    scale = np.abs(exact).max(axis=0)
    assert scale.min() > 1e-4
    np.testing.assert_allclose(got / scale, exact / scale, rtol=0, atol=1e-6)
    # J is exact and constant: one Jacobian serves every step of every sample
    assert integrator.statistics[4] == 1 and integrator.statistics[1] > 5 * len(INPUTS)


def test_global_error_follows_the_tolerance(library):
    """The tolerances bound the global error (RADAU5's meaning of rtol), and tighter ones
    shrink it."""
    lib, A, b = library["stiff"]
    exact = exact_run(A, b, X0, INPUTS, PERIOD, 1)
    scale = np.abs(exact).max(axis=0)
    errors = {}
    for rtol in (1e-5, 1e-8):
        integrator = CompiledIntegrator(lib, rtol=rtol, atol=rtol * 1e-3)
        got = integrated_run(integrator, X0, INPUTS, PERIOD, 1)
        errors[rtol] = np.abs((got - exact) / scale).max()
        assert errors[rtol] < 10 * rtol
    assert errors[1e-8] < errors[1e-5] / 50


def test_order_five_at_fixed_steps(library):
    """Steps fixed by max_step (the tolerance too loose to matter): halving the step divides
    the error by about 2^5."""
    lib, A, b = library["smooth"]
    exact = exact_run(A, b, X0, INPUTS[:10], PERIOD, 1)
    errors = []
    for per_sample in (4, 8):
        integrator = CompiledIntegrator(lib, rtol=0.5, atol=1.0, max_step=PERIOD / per_sample)
        x3 = integrated_run(integrator, X0, INPUTS[:3], PERIOD, 1)[-1]  # steps grow to max_step
        before = integrator.statistics[:3].copy()
        got = integrated_run(integrator, x3, INPUTS[3:10], PERIOD, 1)
        steps, accepted, rejected = integrator.statistics[:3] - before
        assert (steps, accepted, rejected) == (7 * per_sample, 7 * per_sample, 0)  # fixed
        errors.append(np.abs(got - exact[3:]).max())
    order = np.log2(errors[0] / errors[1])
    assert 4.5 < order < 5.5, errors


def test_max_step_bounds_the_step(library):
    lib, _, _ = library["smooth"]
    free = CompiledIntegrator(lib)
    integrated_run(free, X0, INPUTS[:10], PERIOD, 1)
    per_sample = int(np.ceil(2 * free.statistics[1] / 10))    # twice the steps it takes
    bounded = CompiledIntegrator(lib, max_step=PERIOD / per_sample)
    integrated_run(bounded, X0, INPUTS[:10], PERIOD, 1)
    assert bounded.statistics[1] >= 10 * per_sample


def test_failures_return_a_status_not_a_hang(library):
    lib, _, _ = library["stiff"]
    with pytest.raises(RuntimeError, match="integrator failed: a state or its derivative "
                                           "is not finite"):
        CompiledIntegrator(lib).advance(X0, [np.nan], PERIOD)
    with pytest.raises(RuntimeError, match="integrator failed: too many steps"):
        CompiledIntegrator(lib, max_num_steps=2).advance(X0, [1.0], PERIOD)
    with pytest.raises(ValueError, match="refuses its settings"):
        CompiledIntegrator(lib, rtol=0.0)
    with pytest.raises(RuntimeError, match="integrator failed: a bad argument"):
        CompiledIntegrator(lib).advance(X0, [1.0], -PERIOD)


@pytest.mark.slow
@pytest.mark.parametrize("second_order", [False, True], ids=["dense", "second_order"])
def test_integrator_compiles_without_warnings(tmp_path, second_order):
    """The integrator's C, as rendered for a 3-state system and for a second-order 4-state
    one, under -Wall -Wextra -pedantic."""
    if second_order:
        eq = second_order_equations()[0]
    else:
        eq = linear_equations(*linear_system(10.0, 0.1, 1.0, 10.0))
    opts = {"cse": True}
    functions = {"rhs": ca.Function("w_rhs", [eq.x, eq.p], [eq.ode], opts),
                 "jac": ca.Function("w_jac", [eq.x, eq.p], [ca.densify(eq.jac_x)], opts),
                 "sense": ca.Function("w_sense", [eq.q, eq.p], [eq.position, eq.normal_force],
                                      opts)}
    source = tmp_path / "integrator.c"
    source.write_text(integrator_source("w", nx=eq.x.numel(), nq=eq.q.numel(), n_parameters=1,
                                        functions=functions, second_order=second_order))
    assert ("MG_SECOND_ORDER 1" in source.read_text()) is second_order
    result = subprocess.run([compiler(), "-std=c99", "-Wall", "-Wextra", "-pedantic",
                             "-Werror", "-O2", "-c", str(source), "-o",
                             str(tmp_path / "integrator.o")],
                            capture_output=True, text=True, check=False, timeout=120)
    assert result.returncode == 0, result.stderr
    assert result.stderr == ""


def test_the_integrator_compiles_as_a_file_of_its_own(tmp_path):
    """modelgen/native/radau_iia.c compiles strict-clean where it lies, beside nothing but a
    configuration header (no rendering): the file a reader lints and steps through."""
    eq = second_order_equations()[0]
    f = {"rhs": ca.Function("w_rhs", [eq.x, eq.p], [eq.ode]),
         "jac": ca.Function("w_jac", [eq.x, eq.p], [ca.densify(eq.jac_x)]),
         "sense": ca.Function("w_sense", [eq.q, eq.p], [eq.position, eq.normal_force])}
    (tmp_path / CONFIG_HEADER).write_text(config_header(
        "w", nx=eq.x.numel(), nq=eq.q.numel(), n_parameters=1, functions=f, second_order=True))
    result = subprocess.run([compiler(), "-std=c99", "-Wall", "-Wextra", "-pedantic", "-Werror",
                             "-O2", "-I", str(tmp_path), "-c", str(RADAU_SOURCE), "-o",
                             str(tmp_path / "radau.o")],
                            capture_output=True, text=True, check=False, timeout=120)
    assert result.returncode == 0, result.stderr
    symbols = subprocess.run(["nm", str(tmp_path / "radau.o")], capture_output=True, text=True,
                             check=False).stdout
    assert all(f" w_{entry}" in symbols or f" T w_{entry}" in symbols
               for entry in ("memory_bytes", "setup", "advance", "rhs_at", "jacobian_at",
                             "sense_rows")), symbols


def test_bad_names_never_reach_the_c(library):
    lib, A, b = library["stiff"]
    eq = linear_equations(A, b)
    f = ca.Function("ok", [eq.x, eq.p], [eq.ode])
    with pytest.raises(ValueError, match="not a C identifier"):
        integrator_source("x; system(1)", nx=3, nq=1, n_parameters=1,
                          functions={"rhs": f, "jac": f, "sense": f})


# ---- on a plant ---------------------------------------------------------------------------------


def pusher():
    """One joint about z and one elastic link bending in y, pushing on a wall."""
    return derive(arm_from_dict({
        "name": "integrator_pusher", "gravity": [0.0, -9.81, 0.0],
        "chain": [{"type": "joint", "name": "theta1", "axis": [0, 0, 1], "drive_inertia": 0.01},
                  {"type": "elastic_link", "name": "link1", "length": 0.5,
                   "elastic_length": 0.359, "EI": 288.1, "tip_mass": 0.7, "bending": ["y"],
                   "deflections": ["dy1"]}],
        "end_effector": {"point": [0.0, 0.0, 0.0]}}), use_cache=False)


class Push:
    def reset(self, theta, e):
        pass

    def step(self, t, theta, e, f_n, p_d, f_d):
        return np.array([0.2 * np.cos(8 * t)])


@pytest.mark.slow
def test_a_run_does_not_depend_on_earlier_runs_and_reuses_the_jacobian(tmp_path, monkeypatch):
    """The step size and Jacobian carry from sample to sample (fewer Jacobians than samples),
    but a run started elsewhere starts afresh: the same run on a used plant is bit for bit the
    run on a new one."""
    monkeypatch.setenv("MODELGEN_CACHE_DIR", str(tmp_path / "cache"))
    model = pusher()
    wall = Wall((0.0, -1.0, 0.0), 0.01, 1.0e4, friction=0.2)
    drive = Drive.velocity_servo({"theta1": 10.0})

    def plant():
        return Plant(model, wall, drive, period=PERIOD, output_substeps=2, compiled=True)

    def run(p):
        return simulate(model, Push(), wall=wall, drive=drive, duration=0.4, period=PERIOD,
                        initial_state=State(np.array([0.0, 1e-3]), np.zeros(2)), plant=p)

    used, new = plant(), plant()
    run(used)
    first = dict(used.step_statistics())
    assert first["samples"] == 40 and first["jacobians"] < first["samples"]
    assert first["jacobians"] < first["accepted"] / 20
    assert first["accepted"] >= 2 * first["samples"]
    again, fresh = run(used), run(new)
    assert np.ptp(fresh.f_n) > 1.0                                   # in and out of contact
    np.testing.assert_array_equal(again.q, fresh.q)
    np.testing.assert_array_equal(again.qd, fresh.qd)


def test_a_failing_sample_raises_a_clear_error(tmp_path, monkeypatch):
    monkeypatch.setenv("MODELGEN_CACHE_DIR", str(tmp_path / "cache"))
    model = pusher()
    drive = Drive.velocity_servo({"theta1": 10.0})
    plant = Plant(model, None, drive, period=PERIOD, max_num_steps=3, compiled=True)
    with pytest.raises(RuntimeError, match=r"failed in the sample at t = 0\.0000 s: the "
                                           r"integrator failed: too many steps within one "
                                           r"sample \(max_num_steps\)"):
        simulate(model, Push(), wall=None, drive=drive, duration=0.1, period=PERIOD,
                 initial_state=np.array([0.0, 1e-3]), plant=plant)
    fine = Plant(model, None, drive, period=PERIOD, compiled=True)
    with pytest.raises(RuntimeError, match="the integrator failed: a state or its derivative "
                                           "is not finite"):
        fine.advance(np.zeros(2), np.zeros(2), np.array([np.nan]))
    with pytest.raises(ValueError, match="rtol must be in"):
        Plant(model, None, drive, period=PERIOD, rtol=2.0, compiled=True)
