"""The control law written once: its reference (NumPy) and emitted (C, Python) forms against an
independent oracle (tests/oracle.py, the earlier hand-written NumPy step); the program IR's
names and sections; the emission spec's own checks; an emitted step that reads like the paper."""

from __future__ import annotations

import importlib.util
import re
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import sympy as sp
from helpers import ADAM, GOLDEN, NEEDS_CC
from oracle import OracleController
from oracle import damped_pinv as oracle_pinv

from modelgen.control import (
    STATUS_COUPLING_DAMPED,
    STATUS_JACOBIAN_DAMPED,
    ReferenceController,
    damped_pinv,
    symbolic_step,
)
from modelgen.emit import Target, build_spec, emit, render
from modelgen.emit import law_spec as spec_module
from modelgen.emit.cbinding import CController
from modelgen.emit.spec import SpecError
from modelgen.emit.targets import PYTHON, C
from modelgen.errors import ModelgenError
from modelgen.pipeline import build_pipeline
from modelgen.program import Clamp, ProgramBuilder

BUSY = {"K_v": 32.0, "K_p": 2.0, "K_ti": 1.0, "K_fi": 0.1}
OUTPUTS = ("theta_dot_com", "theta_dot_t", "theta_dot_f", "theta_dot_e")


def _load(path: Path):
    spec = importlib.util.spec_from_file_location(f"law_{abs(hash(path))}", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _inputs(model, rng, k):
    """Around the workspace; every third near j_theta's singularity, every third near
    M21f ~ 0, every fifth with large deflections."""
    if k % 3 == 0:
        theta = rng.uniform(-np.pi, np.pi, 3)
    elif k % 3 == 1:
        theta = np.array([rng.uniform(-3, 3), np.pi / 2 + rng.normal(0, 1e-3),
                          rng.normal(0, 1e-3)])
    else:
        theta = np.array([rng.uniform(-3, 3), rng.uniform(-3, 3), rng.normal(0, 1e-2)])
    e = rng.uniform(-0.05, 0.05, 4) if k % 5 == 0 else rng.uniform(-0.01, 0.01, 4)
    p_d = model.end_effector_position(np.r_[theta, e]) + rng.uniform(-0.05, 0.05, 3)
    return theta, e, rng.uniform(0, 20), p_d, rng.uniform(5, 15)


@pytest.fixture(scope="module")
def busy():
    return build_pipeline(ADAM, overrides=BUSY)


@pytest.mark.slow
@pytest.mark.parametrize("law", ["simplified", "full"])
def test_the_reference_agrees_with_the_oracle(law):
    pipe = build_pipeline(ADAM, overrides={**BUSY, "law": law})
    ref, oracle = ReferenceController(pipe.law), OracleController(pipe.law)
    rng = np.random.default_rng(21)
    seen = 0
    for k in range(300):
        args = _inputs(pipe.model, rng, k)
        a, b = ref.step(0.01 * k, *args), oracle.step(0.01 * k, *args)
        scale = np.abs(b).max()
        assert ref.last.status == oracle.last.status, k
        for name in OUTPUTS:
            np.testing.assert_allclose(getattr(ref.last, name), getattr(oracle.last, name),
                                       rtol=0, atol=1e-12 * scale, err_msg=f"{k} {name}")
        assert np.abs(a - b).max() <= 1e-12 * scale
        seen |= ref.last.status
    assert seen & STATUS_JACOBIAN_DAMPED and seen & STATUS_COUPLING_DAMPED
    np.testing.assert_allclose(ref.state.I_p, oracle.state.I_p, rtol=1e-10)
    np.testing.assert_allclose(ref.state.I_e, oracle.state.I_e, rtol=1e-10)


@pytest.mark.slow
@NEEDS_CC
def test_emitted_c_and_python_agree_with_the_oracle(busy, tmp_path):
    emit(busy.law, Target.C, tmp_path / "c")
    emit(busy.law, Target.PYTHON, tmp_path / "python")
    c = CController(tmp_path / "c")
    py = _load(tmp_path / "python" / "adam_controller.py").Controller()
    oracle = OracleController(busy.law)
    rng = np.random.default_rng(8)
    for k in range(1000):
        args = _inputs(busy.model, rng, k)
        t = 0.01 * k
        a, b, d = oracle.step(t, *args), py.step(t, *args), c.step(t, *args)
        scale = np.abs(a).max()
        assert np.abs(b - a).max() <= 1e-12 * scale, (k, a, b)
        assert np.abs(d - a).max() <= 1e-12 * scale, (k, a, d)
        assert oracle.last.status == py.status == c.status, k
    np.testing.assert_allclose(np.array(c.state.I_e[:]), oracle.state.I_e, rtol=1e-10)


@pytest.mark.parametrize("shape", [(3, 3), (1, 2), (2, 1), (2, 3), (3, 2), (1, 1)])
def test_the_laws_damped_pseudo_inverse_agrees_with_the_oracle(shape):
    rng = np.random.default_rng(sum(shape))
    cases = [rng.normal(size=shape) for _ in range(20)]
    cases.append(np.zeros(shape))  # ref = 0: full damping without dividing by zero
    u, v = rng.normal(size=(shape[0], 1)), rng.normal(size=(1, shape[1]))
    cases.append(u @ v)  # rank one
    cases.append(1e-3 * rng.normal(size=shape))  # below sigma0 everywhere
    for A in cases:
        mine, damped = damped_pinv(A, 0.02)
        theirs, damped_too = oracle_pinv(A, 0.02)
        assert damped == damped_too
        np.testing.assert_allclose(mine, theirs, rtol=1e-10, atol=1e-12 * max(1, np.abs(
            theirs).max()))


# ---- the program IR: names and sections -----------------------------------------------------


def test_names_and_sections_reach_the_program_and_leave_the_order_of_terms_alone():
    x, y, z, lim = sp.symbols("x y z lim", real=True)
    plain, named = ProgramBuilder(), ProgramBuilder()
    outs = []
    for b, naming in ((plain, False), (named, True)):
        b.section("Eq. 1: first")
        s = b.let(x * y + z, "s" if naming else None)
        limit = b.let(lim, "s_limit" if naming else None)
        b.section("Eq. 2: second")
        t = b.let(s * s + x + y + Clamp(s, -limit, limit), "t" if naming else None)
        outs.append(b.build({"out": [t]}))
    plain_p, named_p = outs
    assert named_p.names == {named_p.assignments[0][0]: "s",
                             named_p.assignments[1][0]: "s_limit",
                             named_p.assignments[2][0]: "t"}
    assert [named_p.sections[s] for s, _ in named_p.assignments] == \
        ["Eq. 1: first", "Eq. 1: first", "Eq. 2: second"]
    # the alias of the parameter sorts where the parameter did: the same printed order
    last = [str(e) for _, e in plain_p.assignments][-1]
    aliased = str(named_p.assignments[-1][1]).replace("lim'", "lim")
    assert aliased == last


def test_a_name_is_an_identifier_and_given_once():
    b = ProgramBuilder()
    x = sp.Symbol("x", real=True)
    b.let(x + 1, "one")
    with pytest.raises(ValueError, match="already"):
        b.let(x + 2, "one")
    with pytest.raises(ValueError, match="identifier"):
        b.let(x + 3, "*/ x")


def test_section_headings_are_escaped_comments():
    text = "Eq. 22: */ int evil; /* and \"\"\" a docstring end " * 3
    c_lines, py_lines = C.section(text), PYTHON.section(text)
    assert c_lines[0].startswith("/* ---- ") and c_lines[-1].endswith(" */")
    assert all("*/" not in line[:-3] for line in c_lines)
    assert all(line.startswith("#") and '"""' not in line for line in py_lines)
    assert len(c_lines) > 1 and all(len(line) <= 100 for line in c_lines)


# ---- the spec checks itself -----------------------------------------------------------------


def test_a_step_using_a_value_without_storage_is_refused_naming_it(busy, monkeypatch):
    sym = symbolic_step(busy.law)
    ghost = sp.Symbol("ghost", real=True)
    outputs = dict(sym.step.outputs)
    outputs["theta_dot_t"] = [e + ghost for e in outputs["theta_dot_t"]]
    broken = replace(sym, step=replace(sym.step, outputs=outputs))
    monkeypatch.setattr(spec_module, "symbolic_step", lambda law: broken)
    with pytest.raises(SpecError, match="output theta_dot_t\\[0\\] uses ghost") as err:
        build_spec(busy.law)
    assert isinstance(err.value, ModelgenError)


def test_a_model_function_using_an_unknown_symbol_is_refused(busy, monkeypatch):
    sym = symbolic_step(busy.law)
    args, program = sym.functions["mass_matrix"]
    stray = sp.Symbol("theta[0]", real=True)  # looks like storage, but is not an argument
    out = {"M": [program.outputs["M"][0] + stray] + program.outputs["M"][1:]}
    functions = {**sym.functions, "mass_matrix": (args, replace(program, outputs=out))}
    monkeypatch.setattr(spec_module, "symbolic_step",
                        lambda law: replace(sym, functions=functions))
    with pytest.raises(SpecError, match="function mass_matrix: output M\\[0\\] uses theta"):
        build_spec(busy.law)


def test_members_carry_their_symbols_and_shapes(busy):
    spec = build_spec(busy.law)
    members = {m.name: m for m in spec.params + spec.state + spec.inputs}
    assert members["f_n"].shape == () and members["f_n"].size is None
    assert members["theta"].shape == (3,) and len(members["theta"].symbols) == 3
    assert members["K_v"].shape == (2,) and members["K_fp"].shape == ()
    assert members["theta"].symbols == tuple(spec.step_inputs["theta"])


# ---- the emitted step reads like the paper --------------------------------------------------


FOLDED = "        /* the fixed-parameter build: the emitted parameters folded in"


def _step_body(text: str, fixed: bool = False) -> str:
    """The C step's text, with the body of one build: the default (run-time parameters) or,
    with ``fixed``, the fixed-parameter build's folded one."""
    start = text.index("int adam_controller_step(")
    body = text[start:text.index("refuse:", start)]
    folded = body.index(FOLDED)
    other = body.index("#else\n", folded)
    end = body.index("#endif\n", other)
    if fixed:
        return body[:folded] + body[folded:other] + body[end + len("#endif\n"):]
    return body[:folded] + body[other + len("#else\n"):end] + body[end + len("#endif\n"):]


def test_the_emitted_c_step_names_its_landmarks_and_equations():
    body = _step_body((GOLDEN / "c" / "adam_controller.c").read_text())
    for landmark in ("p_0", "J_theta_0_0", "err_p_0", "next_I_p_0", "J_theta_pinv_0_0",
                     "theta_dot_t_0", "theta_dot_f_1", "M21f_0_0", "Delta_e_f_0",
                     "theta_dot_e_0", "theta_dot_com_0"):
        assert re.search(rf"const double {landmark} = ", body), landmark
    sections = re.findall(r"/\* ---- (Eqs?\. [0-9, -]+)", body)
    assert sections[0] == "Eq. 22" and "Eqs. 20-21" in sections and "Eqs. 10, 13" in sections
    eq22 = body.index("Eq. 22: theta_dot_t")
    assert eq22 < body.index("const double theta_dot_t_0 = ")
    # status bits by their macros, clamps by the helper, limits by name
    assert re.findall(r"status \|= (\w+);", body) == [
        "ADAM_STATUS_JACOBIAN_DAMPED", "ADAM_STATUS_COUPLING_DAMPED", "ADAM_STATUS_SATURATED",
        "ADAM_STATUS_INTEGRATOR_CLAMPED"]
    assert "const double I_f_limit = mg_params->integrator_limit[1];" in body
    assert "next_I_f_0 = mg_clamp(raw_I_f, -I_f_limit, I_f_limit);" in body
    assert "integrator_limit[" not in body[body.index("I_e_limit = ") + 60:]
    assert max(len(line) for line in body.splitlines() if "mg_clamp" in line) < 150


def test_the_fixed_parameter_body_folds_the_emitted_parameters():
    """The fixed-parameter build's body has the same landmarks and status bits, reads no
    gain from the record, and leaves out the terms of ADAM's zero gains (K_ti, K_fi, K_p)
    that the default body computes."""
    text = (GOLDEN / "c" / "adam_controller.c").read_text()
    fixed, default = _step_body(text, fixed=True), _step_body(text)
    for landmark in ("p_0", "J_theta_0_0", "err_p_0", "next_I_p_0", "theta_dot_t_0",
                     "theta_dot_f_1", "theta_dot_com_0"):
        assert re.search(rf"const double {landmark} = ", fixed), landmark
    assert (re.findall(r"status \|= (\w+);", fixed)
            == re.findall(r"status \|= (\w+);", default))
    body = fixed[fixed.index(FOLDED):]
    for gain in ("K_ti", "K_fi", "K_p[", "K_tp", "Lambda"):
        assert f"mg_params->{gain}" in default and f"mg_params->{gain}" not in body, gain
    assert "const double v_t_0 = 4.0*err_p_0;" in body


def test_the_emitted_python_step_has_the_same_landmarks():
    text = (GOLDEN / "python" / "adam_controller.py").read_text()
    body = text[text.index("def controller_step("):text.index("def _refuse(")]
    assert "# ---- Eq. 22: theta_dot_t" in body
    assert "status |= STATUS_JACOBIAN_DAMPED" in body
    assert re.search(r"next_I_p_0 = min\(max\(raw_I_p_0, \w+\), I_p_limit\)", body)


def test_rendering_does_not_depend_on_symbol_names(busy):
    """Storage comes from the members, not from parsing ``theta[0]``: renaming every input
    symbol (so that it sorts as before) leaves the emitted text as it was."""
    spec = build_spec(busy.law)
    rename = {s: sp.Symbol(s.name + "'", real=True) for m in spec.inputs for s in m.symbols}

    def sub(e):
        return e.xreplace(rename)

    step = replace(spec.step, assignments=tuple((s, sub(e)) for s, e in spec.step.assignments),
                   outputs={k: [sub(e) for e in v] for k, v in spec.step.outputs.items()})
    inputs = tuple(replace(m, symbols=tuple(rename[s] for s in m.symbols)) for m in spec.inputs)
    renamed = replace(spec, step=step, inputs=inputs,
                      input_bounds=tuple(sub(b) for b in spec.input_bounds))

    def text(s) -> list[str]:  # xreplace evaluates the unevaluated squares of |p_d|^2
        return [line for line in render(s, Target.C)[1].text.splitlines()
                if "reach_limit*" not in line]

    assert text(renamed) == text(spec)
