"""The emitted C step's fixed-parameter build (``-DADAM_FIXED_PARAMS``): the step computes with
the parameters as emitted (constants the compiler folds) and reads no ``state->params``. It
runs the shipped test vectors (``make check-fixed``), agrees with the default build and the
reference controller, ignores a changed parameter record, stays warning-free under the strict
and single-precision flags, fails closed under -ffast-math and is clean under the sanitizers."""

from __future__ import annotations

import dataclasses
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from helpers import ADAM, GOLDEN, NEEDS_CC
from test_emit import BUSY, _random_inputs, step_scale
from test_emitted_fast_math import guard_nominal, guard_summary, run_guard

from modelgen.compile import compiler
from modelgen.control import STATUS_BAD_PARAMETER, ReferenceController
from modelgen.emit import Target, emit
from modelgen.emit.cbinding import SINGLE_FLAGS, STRICT_FLAGS, CController
from modelgen.emit.law_spec import build_spec
from modelgen.emit.targets import render_context
from modelgen.errors import ModelgenError
from modelgen.pipeline import build_pipeline

MACRO = "-DADAM_FIXED_PARAMS"
DATA = Path(__file__).resolve().parents[1] / "data"


@pytest.fixture(scope="module")
def busy_c(tmp_path_factory) -> tuple[object, Path]:
    """ADAM with every term of the law active (the NaN-guard harness's gains), emitted C."""
    pipe = build_pipeline(ADAM, overrides=BUSY)
    out = tmp_path_factory.mktemp("fixed") / "c"
    emit(pipe.law, Target.C, out)
    return pipe, out


@pytest.mark.slow
@NEEDS_CC
@pytest.mark.skipif(shutil.which("make") is None, reason="no make on PATH")
def test_make_check_fixed_runs_every_test_vector(tmp_path: Path) -> None:
    """All 32 shipped vectors (none changes the parameters, so none is skipped) pass through
    the fixed-parameter build, with -ffast-math too, under the strict warnings."""
    work = tmp_path / "c"
    shutil.copytree(GOLDEN / "c", work)
    for extra in ("-O2", "-O2 -ffast-math"):
        flags = " ".join((*STRICT_FLAGS, *extra.split()))
        result = subprocess.run(["make", "-B", f"CFLAGS={flags}", "check-fixed"], cwd=work,
                                capture_output=True, text=True)
        assert result.returncode == 0 and result.stderr == "", result.stdout + result.stderr
        assert MACRO in result.stdout
        assert re.search(r"\(double, fixed parameters\): 32 cases, .*: pass$", result.stdout,
                         re.M), result.stdout


@pytest.mark.slow
@NEEDS_CC
def test_fixed_build_agrees_and_ignores_a_changed_record(busy_c) -> None:
    """On random inputs (a third near singular postures) the fixed build gives the default
    build's statuses and outputs and the reference controller's within 1e-12 of the step's
    scale; then with a NaN position gain and zero vibration gains written into its record
    it computes as before, where the default build refuses the record."""
    pipe, out = busy_c
    ref = ReferenceController(pipe.law)
    default, fixed = CController(out), CController(out, fixed_params=True)
    rng = np.random.default_rng(11)
    inputs = [_random_inputs(pipe.model, rng, k) for k in range(120)]
    seen = 0
    for k, args in enumerate(inputs):
        if k == 60:  # the record changed: the fixed build must not read it
            for ctl in (default, fixed):
                ctl.state.params.K_tp[0] = float("nan")
                ctl.state.params.K_v[0] = ctl.state.params.K_v[1] = 0.0
        a, c, x = ref.step(0.01 * k, *args), default.step(0.01 * k, *args), \
            fixed.step(0.01 * k, *args)
        scale = step_scale(ref.last)
        assert np.abs(x - a).max() <= 1e-12 * scale, (k, a, x)
        assert fixed.status == ref.last.status, k
        for name in ("theta_dot_t", "theta_dot_f", "theta_dot_e"):
            np.testing.assert_allclose(fixed.output(name), getattr(ref.last, name),
                                       rtol=0, atol=1e-12 * scale)
        if k < 60:
            assert default.status == fixed.status and np.abs(c - x).max() <= 1e-13 * scale
        else:
            assert default.status == STATUS_BAD_PARAMETER and np.all(c == 0.0), k
        seen |= max(fixed.status, 0)
    assert seen  # damped or saturated steps were met
    np.testing.assert_allclose(fixed.state.I_p[:], ref.state.I_p, rtol=1e-10, atol=1e-15)
    assert np.isnan(fixed.state.params.K_tp[0])  # the record is left as written


@pytest.mark.slow
@NEEDS_CC
@pytest.mark.parametrize("flags", ("-O2 -ffast-math", "-Ofast"))
def test_fixed_build_fails_closed_under_fast_math(flags: str, busy_c, tmp_path: Path) -> None:
    """The NaN-guard harness on the fixed build (emitted with the harness's gains): every
    non-finite input or integrator refused as NOT_FINITE with zero outputs and the state
    unchanged; every non-finite or overflowing value written into the record ignored (the
    step computes as with the record unchanged); the nominal step equals the default build's
    under the same flags to rounding."""
    _, out = busy_c
    stdout = run_guard(DATA / "nan_guard_adam.c", out / "adam_controller.c",
                       f"{flags} {MACRO}", tmp_path)
    cases, failures = guard_summary(stdout)
    assert failures == 0 and cases == 12 * 3 + 1 + 7 + 33 * 3 + 1, stdout
    status, outputs = guard_nominal(stdout)
    ref_status, ref_outputs = guard_nominal(run_guard(DATA / "nan_guard_adam.c",
                                                      out / "adam_controller.c", flags,
                                                      tmp_path))
    assert status == ref_status >= 0
    assert np.abs(outputs - ref_outputs).max() <= 1e-12 * np.abs(ref_outputs).max()


@pytest.mark.slow
@NEEDS_CC
def test_fixed_build_is_warning_free_in_both_precisions(tmp_path: Path) -> None:
    """The golden double file and a single-precision emission, each with -DADAM_FIXED_PARAMS,
    under the strict flags (single: -Wdouble-promotion -Wfloat-conversion -Wconversion)."""
    single = tmp_path / "single"
    emit(build_pipeline(ADAM).law, Target.C, single, precision="single")
    for flags, source in ((STRICT_FLAGS, GOLDEN / "c" / "adam_controller.c"),
                          ((*SINGLE_FLAGS, "-Wconversion"), single / "adam_controller.c")):
        result = subprocess.run([compiler(), *flags, MACRO, "-c", "-o", str(tmp_path / "a.o"),
                                 str(source)], capture_output=True, text=True)
        assert result.returncode == 0 and result.stderr == "", result.stderr
    # the step, preprocessed as each build: only the default one reads the record
    for defines, reads in (((), True), ((MACRO,), False)):
        text = subprocess.run([compiler(), "-E", "-P", *defines, f"-I{GOLDEN / 'c'}",
                               str(GOLDEN / "c" / "adam_controller.c")], capture_output=True,
                              text=True, check=True).stdout
        step = text[text.rindex("int adam_controller_step("):]
        step = step[:step.index("\nint adam_")]
        assert ("state->params" in step) is reads and ("state->checked" in step) is reads


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("arm-none-eabi-gcc") is None,
                    reason="no arm-none-eabi-gcc on PATH")
def test_fixed_build_is_warning_free_for_the_cortex_m4f(tmp_path: Path) -> None:
    import json
    report = json.loads((GOLDEN / "c" / "manifest.json").read_text())["cortex_m4f"]
    result = subprocess.run(["arm-none-eabi-gcc", *report["flags"], MACRO, "-c", "-o",
                             str(tmp_path / "a.o"), str(GOLDEN / "c" / "adam_controller.c")],
                            capture_output=True, text=True)
    assert result.returncode == 0 and result.stderr == "", result.stderr


@pytest.mark.slow
@NEEDS_CC
def test_fixed_build_is_clean_under_the_sanitizers(tmp_path: Path) -> None:
    """The sanitizer stress harness on the fixed build: the step's contract against the
    emitted parameters; every path but the bad record (which the build ignores) taken."""
    from test_sanitizers import ENV, FLAGS, HARNESS, _sanitizers_link
    if not _sanitizers_link(tmp_path):
        pytest.skip("the C compiler cannot build with -fsanitize=address,undefined here")
    exe = tmp_path / "sanitize_fixed"
    build = subprocess.run([compiler(), *FLAGS, MACRO, f"-I{GOLDEN / 'c'}", "-o", str(exe),
                            str(HARNESS), str(GOLDEN / "c" / "adam_controller.c"), "-lm"],
                           capture_output=True, text=True)
    assert build.returncode == 0 and build.stderr == "", build.stderr
    result = subprocess.run([str(exe)], capture_output=True, text=True, env=ENV, timeout=120)
    assert result.stderr == "" and result.returncode == 0, result.stdout + result.stderr
    counts = dict(re.findall(r"(\w+) (\d+)", result.stdout.splitlines()[-1]))
    assert counts["samples"] == "10000" and counts["failures"] == "0", result.stdout
    assert counts["bad_parameter"] == "0"
    assert min(int(counts[k]) for k in ("ok", "damped", "not_finite", "implausible")) > 100


@pytest.mark.slow
def test_emission_refuses_defaults_the_fixed_build_would_use_unchecked() -> None:
    """The fixed-parameter build computes with the emitted defaults and checks none at run
    time: a default out of its range (Lambda > 0, a gain >= 0, a finite limit) is refused at
    emission with the parameter named."""
    spec = build_spec(build_pipeline(ADAM).law)
    for name, value in (("Lambda", 0.0), ("K_v", -1.0), ("force_limit", float("inf"))):
        params = tuple(dataclasses.replace(m, defaults=(value,) * len(m.defaults))
                       if m.name == name else m for m in spec.params)
        with pytest.raises(ModelgenError, match=f"parameter {name}: default"):
            render_context(dataclasses.replace(spec, params=params), Target.C)
