"""Emitted C for real targets: single precision, the shipped test vectors and ``make check``,
the Cortex-M4F build, the single-precision check under qemu-arm, cppcheck, and external
names that C99 cannot confuse. Reference values: the reference controller (NumPy and
CasADi, through the shipped vectors), the double build, NumPy's float32 rounding."""

from __future__ import annotations

import ctypes
import dataclasses
import json
import re
import shutil
import subprocess

import numpy as np
import pytest
from helpers import ADAM, GOLDEN, NEEDS_CC, ROOT, cli_error
from test_emit import BUSY, _random_inputs

from modelgen.compile import compiler
from modelgen.control import STATUS_COUPLING_DAMPED
from modelgen.emit import Target, render
from modelgen.emit.cbinding import SINGLE_FLAGS, CController
from modelgen.emit.law_spec import build_spec
from modelgen.emit.printers import single_literal
from modelgen.emit.targets import C_NAME_LIMIT
from modelgen.emit.vectors import TOLERANCE_SINGLE, controller_vectors
from modelgen.pipeline import build_pipeline

PANDA = ROOT / "arms" / "panda-flex.yaml"
HAS_MAKE = pytest.mark.skipif(shutil.which("make") is None, reason="no make on PATH")


def write_emission(pipe, folder, precision, mcu=False, spec=None, vectors=None):
    """Render ``pipe``'s controller as C in ``precision`` into ``folder`` (the spec and
    vectors reused where given, as ``emit`` would compute them)."""
    spec = spec or build_spec(pipe.law)
    vectors = vectors or controller_vectors(pipe.law, tuple(m.name for m in spec.inputs),
                                            tuple(m.name for m in spec.outputs),
                                            tuple(m.name for m in spec.state))
    folder.mkdir(parents=True, exist_ok=True)
    for f in render(spec, Target.C, precision, vectors, mcu=mcu):
        (folder / f.name).write_text(f.text)
    return spec, vectors


@pytest.fixture(scope="module")
def adam(tmp_path_factory):
    """ADAM's pipeline, the golden double folder (a copy) and a single-precision one."""
    pipe = build_pipeline(ADAM)
    root = tmp_path_factory.mktemp("targets")
    shutil.copytree(GOLDEN / "c", root / "double")
    write_emission(pipe, root / "single", "single", mcu=True)
    return pipe, root


def _code(path):
    """The C of ``path`` without its comments."""
    return re.sub(r"/\*.*?\*/", "", path.read_text(), flags=re.S)


def test_single_literals_read_back_as_the_nearest_float():
    rng = np.random.default_rng(3)
    values = np.concatenate([rng.normal(size=200) * 10.0 ** rng.integers(-30, 30, 200),
                             [0.0, 1.0, -0.5, 0.1, 1e-40, 3.0e38, 4.178272980501393]])
    for v in values:
        text = single_literal(v)
        assert text.endswith("f") and re.fullmatch(r"-?\d+(\.\d*)?(e-?\d+)?f", text), text
        assert np.float32(float(text[:-1])) == np.float32(v), (v, text)
        # the shortest: one digit fewer no longer reads back (unless the value is a round one)
        assert len(text) <= len(repr(float(np.float32(v)))) + 2
    with pytest.raises(ValueError, match="single precision"):
        single_literal(1e39)


@NEEDS_CC
def test_single_precision_is_float_throughout_and_warning_free(adam):
    _, root = adam
    code = _code(root / "single" / "adam_controller.c")
    header = _code(root / "single" / "adam_controller.h")
    assert not re.search(r"\bdouble\b", code + header)
    assert not re.search(r"\b(sin|cos|sqrt|fabs|fmin|fmax|pow)\(", code)
    assert "sinf(" in code and "cosf(" in code and "fabsf(" in code
    # every floating literal carries the f suffix
    unsuffixed = re.findall(r"(?<![\w.])\d+\.\d*(?:e[-+]?\d+)?(?![\w.])", code)
    assert unsuffixed == []
    assert json.loads((root / "single" / "manifest.json").read_text())["precision"] == "single"
    for name in ("adam_controller.c", "adam_check.c"):
        result = subprocess.run([compiler(), *SINGLE_FLAGS, "-Wconversion", "-c", "-o",
                                 str(root / "x.o"), str(root / "single" / name)],
                                capture_output=True, text=True)
        assert result.returncode == 0 and result.stderr == "", result.stderr


def test_single_precision_is_for_c_only(capsys):
    line = cli_error(capsys, "emit", ADAM, "--lang", "python", "--out", "unused",
                     "--precision", "single")
    assert "precision" in line and "--lang c" in line


def _make_check(folder, cflags=None):
    args = ["make", "-s", "check"] + ([f"CFLAGS={cflags}"] if cflags else [])
    result = subprocess.run(args, cwd=folder, capture_output=True, text=True)
    assert result.returncode == 0, result.stdout + result.stderr
    last = result.stdout.strip().splitlines()[-1]
    assert last.endswith(": pass") and "worst difference" in last, last
    return last


@pytest.mark.slow
@NEEDS_CC
@HAS_MAKE
def test_make_check_passes_for_adam_in_both_precisions(adam):
    _, root = adam
    assert "(double)" in _make_check(root / "double")
    # single, also under -ffast-math: the NaN and infinite cases are still refused
    assert "(single)" in _make_check(root / "single", " ".join(SINGLE_FLAGS) + " -ffast-math")
    header = (root / "double" / "adam_test_vectors.h").read_text()
    for case in ("singular posture (j_theta", "saturation", "integrators at their bound",
                 "refused: a NaN joint angle", "refused: an infinite contact force"):
        assert case in header


@pytest.mark.slow
@NEEDS_CC
@HAS_MAKE
def test_make_check_passes_for_the_panda_in_both_precisions(tmp_path):
    panda = build_pipeline(PANDA)
    spec, vectors = write_emission(panda, tmp_path / "double", "double")
    write_emission(panda, tmp_path / "single", "single", spec=spec, vectors=vectors)
    # -O0: the Panda's step is large and -O2 takes seconds (the flags are the user's)
    quick = "-std=c99 -Wall -Wextra -Werror -pedantic -Wdouble-promotion -Wfloat-conversion -O0"
    assert "(double)" in _make_check(tmp_path / "double", quick)
    assert "(single)" in _make_check(tmp_path / "single", quick)


@pytest.mark.slow
@NEEDS_CC
def test_single_agrees_with_double_on_10000_random_inputs(adam):
    pipe, root = adam
    controllers = [CController(root / p) for p in ("double", "single")]
    for c in controllers:  # every term of the law active (test_emit's BUSY gains)
        for name, value in BUSY.items():
            field = getattr(c.state.params, name)
            if isinstance(field, float):
                setattr(c.state.params, name, value)
            else:
                field[:] = [value] * len(field)
    assert controllers[1].real is ctypes.c_float
    rng = np.random.default_rng(11)
    worst = {True: 0.0, False: 0.0}
    for k in range(10_000):
        args = _random_inputs(pipe.model, rng, k)
        out = []
        for c in controllers:
            c.reset()
            out.append(c.step(0.0, *args))
        double = controllers[0]
        scale = max(1.0, max(np.abs(double.output(n)).max() for n in (
            "theta_dot_com", "theta_dot_t", "theta_dot_f", "theta_dot_e")))
        coupling = bool(double.status >= 0 and double.status & STATUS_COUPLING_DAMPED)
        worst[coupling] = max(worst[coupling], float(np.abs(out[1] - out[0]).max()) / scale)
    assert max(worst.values()) <= TOLERANCE_SINGLE, worst
    # away from M21f singularities (whose damped pseudo-inverse amplifies float's rounding
    # by up to 1/singular_coupling^2) single precision is far better than its tolerance
    assert worst[False] <= 1e-3, worst


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("arm-none-eabi-gcc") is None,
                    reason="no arm-none-eabi-gcc on PATH")
def test_cortex_m4f_build_is_warning_free_and_recorded(adam, tmp_path):
    _, root = adam
    for folder in (root / "single", GOLDEN / "c"):
        report = json.loads((folder / "manifest.json").read_text())["cortex_m4f"]
        assert "error" not in report, report
        assert "-mfpu=fpv4-sp-d16" in report["flags"] and "-Werror" in report["flags"]
        stack = report["stack_bytes"]
        assert 0 < stack["adam_controller_step"] < 4096
        # the size recorded is the size of the files written, built here again
        obj = tmp_path / f"{folder.name}.o"
        subprocess.run(["arm-none-eabi-gcc", *report["flags"], "-c", "-o", str(obj),
                        str(folder / "adam_controller.c")], check=True)
        size = subprocess.run(["arm-none-eabi-size", "-B", str(obj)], capture_output=True,
                              text=True, check=True).stdout.splitlines()[1].split()
        assert int(size[0]) == report["text_bytes"] > 0
    single = json.loads((root / "single" / "manifest.json").read_text())["cortex_m4f"]
    double = json.loads((GOLDEN / "c" / "manifest.json").read_text())["cortex_m4f"]
    assert "-Wdouble-promotion" in single["flags"]
    # the FPU computes floats: the single step is far smaller than the soft-float double one
    assert single["text_bytes"] < 0.6 * double["text_bytes"]


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("arm-linux-gnueabihf-gcc") is None
                    or shutil.which("qemu-arm") is None,
                    reason="no arm-linux-gnueabihf-gcc or qemu-arm on PATH")
def test_single_precision_check_passes_under_qemu_arm(adam, tmp_path):
    _, root = adam
    exe = tmp_path / "adam_check"
    folder = root / "single"
    subprocess.run(["arm-linux-gnueabihf-gcc", *SINGLE_FLAGS, "-mfpu=vfpv3-d16",
                    "-mfloat-abi=hard", "-static", f"-I{folder}", "-o", str(exe),
                    str(folder / "adam_check.c"), str(folder / "adam_controller.c"), "-lm"],
                   check=True, capture_output=True)
    result = subprocess.run(["qemu-arm", "-L", "/usr/arm-linux-gnueabihf", str(exe)],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "(single)" in result.stdout and result.stdout.strip().endswith(": pass")


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("cppcheck") is None, reason="no cppcheck on PATH")
def test_cppcheck_reports_nothing_on_the_emitted_code(adam):
    _, root = adam
    result = subprocess.run(
        ["cppcheck", "--enable=warning,style,performance,portability", "--std=c99",
         "--quiet", "--error-exitcode=1", "adam_controller.c", "adam_check.c"],
        cwd=root / "single", capture_output=True, text=True, timeout=300)
    assert result.returncode == 0 and result.stdout + result.stderr == "", \
        result.stdout + result.stderr


@pytest.mark.slow
@NEEDS_CC
def test_a_long_arm_name_gets_c_names_distinct_in_31_characters(adam, tmp_path):
    pipe, root = adam
    long = "a_flexible_arm_with_a_very_long_descriptive_name"
    spec = dataclasses.replace(build_spec(pipe.law), arm=long, prefix=long)
    write_emission(pipe, tmp_path, "double", spec=spec)
    manifest = json.loads((tmp_path / "manifest.json").read_text())
    prefix = manifest["prefix"]
    assert manifest["arm"] == long and long.startswith(prefix) and prefix != long
    header = _code(tmp_path / f"{prefix}_controller.h")
    names = re.findall(r"^(?:int|void) (\w+)\(", header, flags=re.M)
    assert len(names) == 2 + len(spec.functions)
    assert len({n[:C_NAME_LIMIT] for n in names}) == len(names)
    assert all(len(n) <= C_NAME_LIMIT for n in names)
    # the binding finds the shortened names through the manifest
    c = CController(tmp_path)
    golden = CController(root / "double")
    args = _random_inputs(pipe.model, np.random.default_rng(5), 0)
    np.testing.assert_array_equal(c.step(0.0, *args), golden.step(0.0, *args))
    # a short name is kept as it is
    assert json.loads((GOLDEN / "c" / "manifest.json").read_text())["prefix"] == "adam"
