"""The emitted C fails closed under any compiler flags: its finiteness tests look at the bits of
each double, so -ffast-math, -ffinite-math-only or -Ofast (which let gcc fold ``isfinite`` to
true) cannot turn a NaN input into a full-speed command or integrators at their bounds; and a
NaN reaching a clamp is refused (the step tests every clamp's argument on its bits, as the
reference and the emitted Python refuse the NaN the clamp passes on) instead of commanding a
limit. tests/emit/test_emitted_fixed_params.py runs the same harness on the fixed-parameter
build."""

from __future__ import annotations

import functools
import json
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from helpers import ADAM, GOLDEN, NEEDS_CC
from test_emit import BUSY, load_module

from modelgen.compile import compiler
from modelgen.control import STATUS_NOT_FINITE, ReferenceController
from modelgen.emit import Target, emit
from modelgen.emit.cbinding import CController
from modelgen.pipeline import build_pipeline

HARNESS = Path(__file__).resolve().parents[1] / "data" / "nan_guard_adam.c"
WARNINGS = ("-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic")
#: What a user may put into the emitted Makefile's CFLAGS (beside the warnings above).
FLAG_SETS = ("-O0", "-O2", "-O3 -march=native", "-Ofast", "-O2 -ffast-math",
             "-O2 -ffinite-math-only", "-O3 -ffast-math -funroll-loops")


@functools.cache
def run_guard(harness: Path, source: Path, flags: str, folder: Path) -> str:
    """Build the C ``harness`` with the emitted ``source`` (its folder holds the header) under
    the warnings and ``flags`` (it must be warning-free), once per flag set, and run it: its
    standard output (exit status 0 required)."""
    exe = folder / (source.stem + re.sub(r"[^A-Za-z0-9]+", "_", flags))
    build = subprocess.run([compiler(), *WARNINGS, *flags.split(), f"-I{source.parent}", "-o",
                            str(exe), str(harness), str(source), "-lm"],
                           capture_output=True, text=True)
    assert build.returncode == 0 and build.stderr == "", (flags, build.stderr)
    result = subprocess.run([str(exe)], capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, (flags, result.stdout)
    return result.stdout


def guard_summary(stdout: str) -> tuple[int, int]:
    """The harness's count of cases and of broken ones."""
    found = re.search(r"^cases (\d+) failures (\d+)$", stdout, re.M)
    assert found, stdout
    return int(found.group(1)), int(found.group(2))


def guard_nominal(stdout: str) -> tuple[int, np.ndarray]:
    """The status and outputs of the harness's nominal call."""
    words = re.search(r"^nominal (.*)$", stdout, re.M).group(1).split()
    return int(words[0]), np.array([float.fromhex(w) for w in words[1:]])


def _run(flags: str, folder: Path) -> str:
    return run_guard(HARNESS, GOLDEN / "c" / "adam_controller.c", flags, folder)


@pytest.fixture(scope="module")
def folder(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("fast_math")


@pytest.mark.slow
@NEEDS_CC
@pytest.mark.parametrize("flags", FLAG_SETS)
def test_the_step_refuses_non_finite_values_under_any_flags(flags: str, folder: Path) -> None:
    """Every input alone NaN, +inf or -inf, all inputs NaN, each integrator NaN, each
    parameter non-finite and an overflowing force gain: NOT_FINITE (BAD_PARAMETER), all
    outputs zero, the state unchanged byte for byte. The old code gave status 1, commands of
    +-theta_dot_limit and integrators at their bounds under -O2 -ffast-math for all-NaN
    inputs, and clamped a NaN integrator to its bound even at -O2."""
    stdout = _run(flags, folder)
    cases, failures = guard_summary(stdout)
    assert failures == 0, stdout
    layout = json.loads((GOLDEN / "c" / "manifest.json").read_text())["layout"]
    n_in, n_state, n_params = (sum(size or 1 for _, size in layout[k])
                               for k in ("inputs", "state", "params"))
    assert (n_in, n_state, n_params) == (12, 7, 33)
    # each input x 3 values, all inputs NaN, each state value, each parameter x 3, overflow
    assert cases == n_in * 3 + 1 + n_state + n_params * 3 + 1
    # the nominal step still computes the law: as without optimisation, to rounding
    status, outputs = guard_nominal(stdout)
    ref_status, ref_outputs = guard_nominal(_run("-O0", folder))
    assert status == ref_status and status >= 0
    scale = np.abs(ref_outputs).max()
    assert np.abs(outputs - ref_outputs).max() <= 1e-9 * scale, flags


@pytest.mark.slow
@NEEDS_CC
@pytest.mark.skipif(shutil.which("make") is None, reason="no make on PATH")
def test_the_library_the_makefile_builds_with_fast_math_fails_closed(tmp_path: Path) -> None:
    """The user's path: ``make CFLAGS=...-ffast-math``, then a program linked with the
    library."""
    work = tmp_path / "c"
    shutil.copytree(GOLDEN / "c", work)
    cflags = " ".join((*WARNINGS, "-O2", "-ffast-math"))
    make = subprocess.run(["make", f"CFLAGS={cflags}"], cwd=work, capture_output=True,
                          text=True)
    assert make.returncode == 0 and "-ffast-math" in make.stdout, make.stderr
    exe = tmp_path / "guard"
    build = subprocess.run([compiler(), *cflags.split(), f"-I{work}", "-o", str(exe),
                            str(HARNESS), str(work / "libadam_controller.a"), "-lm"],
                           capture_output=True, text=True)
    assert build.returncode == 0 and build.stderr == "", build.stderr
    result = subprocess.run([str(exe)], capture_output=True, text=True, timeout=60)
    assert result.returncode == 0 and guard_summary(result.stdout)[1] == 0, result.stdout


def test_the_emitted_c_tests_finiteness_on_the_bits() -> None:
    text = (GOLDEN / "c" / "adam_controller.c").read_text()
    assert "isfinite(" not in text and "isnan(" not in text  # (named in a comment only)
    assert text.count("mg_finite(inputs->") == 12
    header = (GOLDEN / "c" / "adam_controller.h").read_text()
    assert "-ffast-math" in header.split("*/")[0]  # the guarantee, in the header's comment


@pytest.mark.slow
@NEEDS_CC
def test_a_nan_integrator_is_refused_by_reference_python_and_c(tmp_path: Path) -> None:
    """A NaN written into the state: the reference and the emitted Python refused it, the C
    clamped it to the integrator's bound and went on (status >= 0)."""
    pipe = build_pipeline(ADAM, overrides=BUSY)
    emit(pipe.law, Target.C, tmp_path / "c")
    emit(pipe.law, Target.PYTHON, tmp_path / "python")
    controllers = {"reference": ReferenceController(pipe.law),
                   "python": load_module(tmp_path / "python" / "adam_controller.py").Controller(),
                   "c": CController(tmp_path / "c")}
    good = (np.radians([0.0, 30.0, -30.0]), np.full(4, 1e-3), 5.0, np.array([-0.9, 0.37, 0.05]),
            10.0)
    for name, ctl in controllers.items():
        for member, index in (("I_p", 0), ("I_f", None), ("I_e", 1), ("saturated", None)):
            ctl.reset()
            ctl.step(0.0, *good)
            if index is None:
                setattr(ctl.state, member, np.nan)
            else:
                getattr(ctl.state, member)[index] = np.nan
            command = ctl.step(0.01, *good)
            status = ctl.last.status if name == "reference" else ctl.status
            assert status == STATUS_NOT_FINITE, (name, member)
            assert np.all(command == 0.0), (name, member)
