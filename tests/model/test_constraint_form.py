"""A constraint's text worked out once (canonical form, gradient, flags), kept in the cache
and evaluated from its texts: equal to SymPy's expression and derivatives, and a record that
is forged or holds anything outside the grammar is never used."""

from __future__ import annotations

import json
import logging
import subprocess
import sys

import numpy as np
import pytest
import sympy as sp
from helpers import reseal

from modelgen import cache
from modelgen.errors import ConstraintError
from modelgen.model import constraint_form as form_mod
from modelgen.model.expression import T, X, Y, Z, parse_constraint, printed
from modelgen.model.expression_text import NUMPY_FUNCTIONS, text_function

TEXTS = ["y - 0.375", "x**2 + y**2 - 0.25", "z - 0.1*sin(3*t)", "Abs(x) + 2*y - 1",
         "sqrt(x**2 + z**2) - exp(-y)", "log(1 + x**2) + atan(y) - tanh(z)",
         "asin(x/2) + acos(y/3) + cosh(z) - sinh(t) + tan(x/4)", "y^3 - E*x + pi/10",
         "-(x - 1)/(y + 3) + z"]


@pytest.fixture(autouse=True)
def _fresh_forms(fresh):
    """A private cache folder, and the in-process memo of forms emptied around each test."""
    form_mod._form_of.cache_clear()
    yield fresh
    form_mod._form_of.cache_clear()


def _reference(text: str) -> tuple[sp.Expr, list[sp.Expr]]:
    expr = parse_constraint(text)
    return expr, [sp.diff(expr, s) for s in (X, Y, Z)]


@pytest.mark.parametrize("text", TEXTS)
def test_the_texts_evaluate_as_sympys_expression_and_derivatives(text):
    """phi and grad phi evaluated from the record's texts equal SymPy's lambdify of the parsed
    expression and of its derivatives (an independent printer and evaluator) at random points."""
    form = form_mod.constraint_form(text)
    expr, grad = _reference(text)
    rng = np.random.default_rng(7)
    x, y, z, t = (rng.uniform(-0.9, 0.9, 64) for _ in range(4))
    for ours, theirs in zip((form.canonical, *form.gradient), (expr, *grad), strict=True):
        got = np.broadcast_to(text_function(ours, NUMPY_FUNCTIONS)(x, y, z, t), x.shape)
        want = np.broadcast_to(sp.lambdify((X, Y, Z, T), theirs, "numpy")(x, y, z, t), x.shape)
        np.testing.assert_allclose(got, want, rtol=1e-13, atol=1e-13)
    assert form.rheonomous == (T in expr.free_symbols)
    assert form.linear == all(not d.free_symbols & {X, Y, Z} for d in grad)
    assert form.canonical == printed(expr)


def test_a_record_is_kept_and_read_back(fresh):
    first = form_mod.constraint_form("x**2 + y - 1")
    (record,) = (fresh / "constraints").glob("*.json")
    form_mod._form_of.cache_clear()
    calls = []
    real = form_mod._work_out
    form_mod._work_out = lambda text: calls.append(text) or real(text)
    try:
        again = form_mod.constraint_form("x**2 + y - 1")
    finally:
        form_mod._work_out = real
    assert again == first and not calls
    assert json.loads(record.read_text())["canonical"] == "x**2 + y - 1"


@pytest.mark.parametrize("edit", ["forged", "code", "name", "flag"])
def test_a_bad_record_is_not_used(fresh, caplog, edit):
    """A record changed without the key (its MAC fails), or sealed with the key but holding a
    text outside the grammar (an attribute access, an unknown name) or a flag that is not a
    boolean, is refused and the form worked out afresh."""
    text = "y - 0.375"
    form_mod.constraint_form(text)
    (path,) = (fresh / "constraints").glob("*.json")
    record = json.loads(path.read_text())
    if edit == "forged":
        path.write_text(path.read_text().replace('"y - 0.375"', '"y - 0.5"'))
    else:
        record.update({"code": {"canonical": "y.__class__"},
                       "name": {"gradient": ["0", "__import__('os')", "0"]},
                       "flag": {"linear": "yes"}}[edit])
        reseal(path, form_mod.RECORD_KIND, record)
    form_mod._form_of.cache_clear()
    with caplog.at_level(logging.WARNING):
        form = form_mod.constraint_form(text)
    assert form.canonical == "y - 0.375" and form.gradient == ("0", "1", "0")
    assert "constraint record" in caplog.text


def test_the_checks_run_before_any_record(fresh):
    """A text that is not allowed is refused with the same message with or without records
    (the checks run before the lookup); a record is never made of it."""
    for bad in ("y - 0.375 # comment", "y.real", "__import__('os')", "x" * 2001):
        with pytest.raises(ConstraintError):
            form_mod.constraint_form(bad)
    assert not list((fresh / "constraints").glob("*.json"))


def test_the_key_names_the_text_exactly():
    assert form_mod.record_key("y - 0.375") != form_mod.record_key("y-0.375")
    assert form_mod.record_key("y - 0.375") == form_mod.record_key("y - 0.375")


@pytest.mark.parametrize("text", ["y.real", "f(x)", "x if y else z", "[x]", "x < y", "sign(x, y)"])
def test_text_function_admits_the_grammar_only(text):
    with pytest.raises(ValueError):
        text_function(text, NUMPY_FUNCTIONS)


def test_library_version_without_importing():
    import casadi
    import numpy

    assert cache.library_version("sympy") == sp.__version__
    assert cache.library_version("numpy") == numpy.__version__
    assert cache.library_version("casadi") == casadi.__version__
    assert cache.library_version("no_such_package_here") == "unknown"


@pytest.mark.slow
def test_a_second_pipeline_and_run_import_neither_sympy_nor_scipy(fresh, tmp_path):
    """ADAM's pipeline built again in a new process (the derivation, the constraint from the
    cache), the reference law stepped and the emitted files taken from the cache: neither
    SymPy nor SciPy (nor Jinja2) is imported."""
    code = ("import sys\n"
            "from modelgen.pipeline import build_pipeline\n"
            "from modelgen.model.catalogue import ARMS_DIR\n"
            "from modelgen.control import ReferenceController, ControllerState\n"
            "from modelgen.emit import emit\n"
            "import numpy as np\n"
            "pipe = build_pipeline(ARMS_DIR / 'adam.yaml')\n"
            "law = pipe.law\n"
            "c = ReferenceController(law)\n"
            "state = ControllerState(np.zeros(3), 0.0, np.zeros(len(law.free_deflection_index)))\n"
            "c.compute(state, 0.0, np.zeros(law.model.n_joints), "
            "np.zeros(law.model.n - law.model.n_joints), 1.0, np.zeros(3), 1.0)\n"
            f"emit(law, 'python', {str(tmp_path / 'out')!r}, force=True, reuse=True)\n"
            "print(sorted(m for m in ('sympy', 'scipy', 'jinja2') if m in sys.modules))\n")
    for _run in ("first", "second"):
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                             check=True).stdout.split("\n")[-2]
    assert out == "[]", out


def test_a_gradient_outside_the_grammar_is_evaluated_from_sympy():
    """Where a derivative would print outside the grammar (the form has no gradient), the
    constraint evaluates phi and its gradient from SymPy's expression: the same values."""
    import dataclasses

    from modelgen.analysis.constraint import Constraint

    c = Constraint("x**2 + sin(y) - z*t - 1")
    texts = c.functions(NUMPY_FUNCTIONS, "numpy")
    object.__setattr__(c, "_form", dataclasses.replace(c._form, gradient=None))
    symbolic = c.functions(NUMPY_FUNCTIONS, "numpy")
    point = (0.3, -0.2, 0.5, 0.7)
    assert symbolic[0](*point) == pytest.approx(texts[0](*point), rel=1e-15)
    for ours, theirs in zip(symbolic[1], texts[1], strict=True):
        assert ours(*point) == pytest.approx(theirs(*point), rel=1e-15, abs=1e-15)
