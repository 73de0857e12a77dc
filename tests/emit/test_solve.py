"""The fixed-size solves of emitted code (an unrolled LDL^T, any size up to MAX_SOLVE) against
NumPy, and a controller whose free subsystem is 4 x 4: a 7-joint arm with three elastic links
in a wall task (tests/data/seven_joint_flex.yaml), emitted, compiled strictly and stepped in
C, Python and the reference implementation."""

from __future__ import annotations

import subprocess
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import sympy as sp
from helpers import NEEDS_CC
from oracle import damped_pinv as oracle_pinv
from test_emit import load_module, step_scale

from modelgen.compile import compiler
from modelgen.control import ReferenceController
from modelgen.control import step as law_step
from modelgen.control.symbolic import SymbolicBackend
from modelgen.emit import Target, build_spec, emit
from modelgen.emit.cbinding import STRICT_FLAGS, CController
from modelgen.emit.targets import PYTHON, _program_lines
from modelgen.errors import ModelgenError
from modelgen.pipeline import build_pipeline
from modelgen.program import (
    MAX_SOLVE,
    Program,
    ProgramBuilder,
    adjugate_solve,
    check_solve_size,
    cofactor_det,
    ldlt,
    ldlt_solve,
)

SEVEN = Path(__file__).resolve().parents[1] / "data" / "seven_joint_flex.yaml"


def _python_function(program: Program, inputs: str) -> Any:
    """``program`` printed by the emitted Python's printer, as a function of one list
    ``inputs`` (its symbols are named ``<inputs>[i]``) returning the outputs by name."""
    lines, printer = _program_lines(program, {}, PYTHON, headings=False)
    body = "\n".join("    " + line for line in lines)
    outs = ", ".join(f"{name!r}: [{', '.join(printer.doprint(e) for e in exprs)}]"
                     for name, exprs in program.outputs.items())
    scope: dict[str, Any] = {"sqrt": np.sqrt}
    exec(f"def f({inputs}):\n{body}\n    return {{{outs}}}\n", scope)
    return scope["f"]


def _spd(rng: np.random.Generator, k: int) -> np.ndarray:
    A = rng.normal(size=(k, k + 2))
    return A @ A.T + 0.1 * np.eye(k)


def _symbols(name: str, shape: tuple[int, int]) -> sp.Matrix:
    return sp.Matrix(*shape, [sp.Symbol(f"{name}[{i}]", real=True)
                              for i in range(shape[0] * shape[1])])


@pytest.mark.parametrize("k", [1, 2, 3, 4, 5, 7, 10])
def test_unrolled_ldlt_solve_agrees_with_numpy(k):
    rng = np.random.default_rng(k)
    G, B = _symbols("G", (k, k)), _symbols("B", (k, 2))
    b = ProgramBuilder()
    X = ldlt_solve(b, ldlt(b, G), B)
    f = _python_function(b.build({"X": X}), "G, B")
    for _ in range(5):
        Gv, Bv = _spd(rng, k), rng.normal(size=(k, 2))
        # only the lower triangle is read: an upper triangle of garbage changes nothing
        Gv_lower = np.tril(Gv) + np.triu(np.full((k, k), 1e300), 1)
        x = np.array(f(list(Gv_lower.ravel()), list(Bv.ravel()))["X"]).reshape(k, 2)
        expected = np.linalg.solve(Gv, Bv)
        cond = np.linalg.cond(Gv)
        np.testing.assert_allclose(x, expected, rtol=0,
                                   atol=50 * k * cond * 2.2e-16 * np.abs(expected).max())


@pytest.mark.parametrize("k", [1, 2, 3])
def test_adjugate_solve_and_cofactor_determinant_agree_with_numpy(k):
    """The closed forms of the small solves (the step's damped Gram matrices up to 3 x 3):
    adj(G) B / det G against NumPy's solve, well and badly conditioned, only the lower
    triangle read; det A by cofactors against NumPy's LU determinant; and the emission
    backend's det of a square matrix's Gram matrix, (det A)^2, against det(A A^T)."""
    rng = np.random.default_rng(30 + k)
    G, B, A = _symbols("G", (k, k)), _symbols("B", (k, 2)), _symbols("A", (k, k))
    b = ProgramBuilder()
    X = adjugate_solve(b, G, B)
    gram_det = SymbolicBackend(None, b).det(A * A.T, A)
    f = _python_function(b.build({"X": X}), "G, B")
    g = _python_function(b.build({"det": [cofactor_det(b, A)], "gram": [gram_det]}), "A")
    for scale in (1.0, 1e-3, 1e-6):
        Av = rng.normal(size=(k, k))
        Av[-1] = Av[0] + scale * rng.normal(size=k) if k > 1 else scale * Av[-1]
        Gv, Bv = Av @ Av.T + 1e-9 * np.eye(k), rng.normal(size=(k, 2))
        Gv_lower = np.tril(Gv) + np.triu(np.full((k, k), 1e300), 1)
        x = np.array(f(list(Gv_lower.ravel()), list(Bv.ravel()))["X"]).reshape(k, 2)
        expected = np.linalg.solve(Gv, Bv)
        atol = 50 * k * np.linalg.cond(Gv) * 2.2e-16 * np.abs(expected).max()
        np.testing.assert_allclose(x, expected, rtol=0, atol=atol)
        out = g(list(Av.ravel()))
        det = np.linalg.det(Av)
        tol = 20 * np.linalg.cond(Av) * 2.2e-16 * abs(det)
        assert abs(out["det"][0] - det) <= tol
        assert abs(out["gram"][0] - det**2) <= 2.5 * tol * abs(det)
    for bad in ((k + 1, k), (k, k + 1)):
        with pytest.raises(ValueError, match="square matrix"):
            adjugate_solve(b, _symbols("G", bad), B)
    with pytest.raises(ValueError, match="square matrix"):
        cofactor_det(b, _symbols("A", (4, 4)))


@pytest.mark.parametrize("k", [2, 4, 6])
def test_guarded_determinant_is_exact_enough_and_never_divides_by_zero(k):
    """The damping rule's det G: the product of guarded LDL^T pivots, against NumPy's LU
    determinant; exactly singular PSD matrices (with zero pivots) give 0, not NaN."""
    rng = np.random.default_rng(10 + k)
    G = _symbols("G", (k, k))
    b = ProgramBuilder()
    backend = SymbolicBackend(None, b)
    f = _python_function(b.build({"det": [backend.det(G)]}), "G")
    for _ in range(5):
        Gv = _spd(rng, k)
        det = f(list(Gv.ravel()))["det"][0]
        assert det == pytest.approx(np.linalg.det(Gv), rel=1e-12 * np.linalg.cond(Gv))
    for rank in range(k):
        A = rng.normal(size=(k, rank))
        for Gv in (A @ A.T, np.zeros((k, k))):
            with np.errstate(all="raise"):  # no division by zero or overflow on the way
                det = f([float(x) for x in Gv.ravel()])["det"][0]
            assert np.isfinite(det) and 0.0 <= det <= 1e-12 * max(1.0, np.abs(Gv).max()) ** k


@pytest.mark.slow
@pytest.mark.parametrize("shape", [(4, 4), (4, 6), (6, 5), (5, 5), (7, 7), (2, 9)])
def test_the_emitted_damped_pseudo_inverse_agrees_with_the_oracle(shape):
    """Step.damped_pinv on the emission backend (det, LDL^T solve, damping) for Gram
    matrices beyond 3 x 3, against the oracle, near and at singularity."""
    rng = np.random.default_rng(sum(shape))
    A = _symbols("A", shape)
    b = ProgramBuilder()
    pinv, damped = law_step.damped_pinv(SymbolicBackend(None, b), A, sp.Float(0.02), "A")
    f = _python_function(b.build({"pinv": pinv, "damped": [damped]}), "A")
    r = min(shape)
    cases = [rng.normal(size=shape) for _ in range(5)]
    cases.append(np.zeros(shape))                                             # ref = 0
    cases.append(rng.normal(size=(shape[0], 1)) @ rng.normal(size=(1, shape[1])))  # rank 1
    cases.append(rng.normal(size=(shape[0], r - 1)) @ rng.normal(size=(r - 1, shape[1])))
    cases.append(1e-3 * rng.normal(size=shape))  # below sigma0 everywhere
    seen = set()
    for Av in cases:
        out = f([float(x) for x in Av.ravel()])
        mine = np.array(out["pinv"], dtype=float).reshape(shape[1], shape[0])
        theirs, damped_too = oracle_pinv(Av, 0.02)
        assert bool(out["damped"][0]) == damped_too
        seen.add(damped_too)
        np.testing.assert_allclose(mine, theirs, rtol=0,
                                   atol=1e-10 * max(1.0, np.abs(theirs).max()))
    assert seen == {True, False}


def test_solves_beyond_the_bound_are_refused_with_the_size():
    check_solve_size(MAX_SOLVE, "a matrix")
    for k in (0, MAX_SOLVE + 1):
        with pytest.raises(ModelgenError, match=f"is {k}x{k}; emitted code factorises "
                                                f"matrices of 1x1 up to {MAX_SOLVE}x"):
            check_solve_size(k, "the Gram matrix")
    big = _symbols("G", (MAX_SOLVE + 1, MAX_SOLVE + 1))
    with pytest.raises(ModelgenError, match="Gram matrix of a damped pseudo-inverse is 65x65"):
        SymbolicBackend(None, ProgramBuilder()).solve(big, big[:, :1])


# ---- a 7-joint arm with three elastic links and a 4 x 4 free subsystem ----------------------


@pytest.fixture(scope="module")
def seven(tmp_path_factory):
    pipe = build_pipeline(SEVEN)
    out = tmp_path_factory.mktemp("seven")
    emit(pipe.law, Target.C, out / "c")
    emit(pipe.law, Target.PYTHON, out / "python")
    return pipe, out


@pytest.mark.slow
def test_the_seven_joint_wall_task_has_a_four_by_four_free_subsystem(seven):
    pipe, _ = seven
    dec = pipe.decomposition
    assert len(dec.free_joints) >= 4 and len(dec.free_deflections) >= 4
    sizes = build_spec(pipe.law).sizes
    assert min(sizes["NFJ"], sizes["NFE"]) >= 4  # the Gram matrix of M21f is at least 4 x 4


@pytest.mark.slow
@NEEDS_CC
def test_the_seven_joint_controller_compiles_warning_free(seven):
    _, out = seven
    result = subprocess.run([compiler(), *STRICT_FLAGS, "-c", "-o", str(out / "s.o"),
                             str(out / "c" / "seven_flex_controller.c")],
                            capture_output=True, text=True)
    assert result.returncode == 0 and result.stderr == "", result.stderr


def _seven_inputs(pipe, rng, k):
    """Around the task's nominal posture; every fourth anywhere in +-pi (near-singular
    couplings among them)."""
    model = pipe.model
    nominal = np.array(pipe.decomposition.nominal, dtype=float)[:model.n_joints]
    spread = np.pi if k % 4 == 0 else np.radians(15)
    theta = nominal + rng.uniform(-spread, spread, model.n_joints)
    e = rng.uniform(-0.005, 0.005, model.n - model.n_joints)
    p_d = model.end_effector_position(np.r_[theta, e]) + rng.uniform(-0.03, 0.03, 3)
    return theta, e, rng.uniform(0, 20), p_d, rng.uniform(5, 15)


@pytest.mark.slow
@NEEDS_CC
def test_seven_joint_c_python_and_reference_steps_agree(seven):
    pipe, out = seven
    ref = ReferenceController(pipe.law)
    py = load_module(out / "python" / "seven_flex_controller.py").Controller()
    c = CController(out / "c")
    rng = np.random.default_rng(12)
    live = 0.0
    for k in range(200):
        args = _seven_inputs(pipe, rng, k)
        t = 0.005 * k
        a, b, d = ref.step(t, *args), py.step(t, *args), c.step(t, *args)
        scale = step_scale(ref.last)
        assert ref.last.status == py.status == c.status, k
        assert np.abs(b - a).max() <= 1e-12 * scale, (k, a, b)
        assert np.abs(d - a).max() <= 1e-12 * scale, (k, a, d)
        np.testing.assert_allclose(c.output("theta_dot_e"), ref.last.theta_dot_e, rtol=0,
                                   atol=1e-12 * scale)
        live = max(live, np.abs(ref.last.theta_dot_e).max())
    assert live > 0  # the suppression term, through the 4 x 4 solve, is in the commands
    np.testing.assert_allclose(np.array(c.state.I_e[:]), ref.state.I_e, rtol=1e-10)


def test_a_program_with_values_folds_numbers_forward_and_drops_what_is_unused():
    """Inputs replaced by numbers: a value that becomes a number is carried into the later
    ones (0 * x and 1 * x fold), what nothing uses any more is left out, names and sections
    stay on what is kept, and the outputs equal the original's at those inputs."""
    k, g, x, y = sp.symbols("k g x y")
    b = ProgramBuilder()
    b.section("gains")
    scaled = b.let(k * x * sp.sin(y), "scaled")
    gained = b.let(g * sp.cos(x) + 2, "gained")
    out = b.let(scaled + gained * y, "out")
    program = b.build({"u": [out], "v": [scaled]})
    folded = program.with_values({k: 0.0, g: 3.0})
    assert folded.outputs["v"] == [0]
    assert not any(folded.names.get(s) == "scaled" for s, _ in folded.assignments)
    assert {folded.names.get(s) for s, _ in folded.assignments} >= {"gained", "out"}
    assert all(s in folded.sections for s, _ in folded.assignments)

    def value(p: Program, at: dict) -> list[float]:
        env = dict(at)
        for s, e in p.assignments:
            env[s] = e.xreplace(env)
        return [float(e.xreplace(env)) for v in p.outputs.values() for e in v]

    at = {x: 0.3, y: -1.2}
    assert value(folded, at) == pytest.approx(value(program, {**at, k: 0.0, g: 3.0}),
                                               rel=1e-14)
