"""Call cost of the emitted ADAM controller and model functions against their baselines.

Run from anywhere (with modelgen installed, e.g. ``pip install -e .``)::

    python benchmarks/emitted.py [--repeat N] [--iterations K] [--pinocchio-python PY]
                                 [--no-pinocchio]

It prints the machine (Python, gcc, CasADi, SymPy, NumPy versions, CPU count) and a Markdown
table of nanoseconds per call, the median of N repeats (default 7) taken in this one run, with
the ratio to the emitted C controller step. Measured:

* C, in a tight loop (a driver written to a temporary folder and compiled with
  ``gcc -O2 -std=c99 ... -lm``; the driver, ``generated/adam/c/adam_controller.c`` and the
  CasADi-generated file are separate translation units, so nothing is inlined into the loop):
  ``adam_controller_step`` and ``adam_mass_matrix`` of the committed ``generated/adam/c``,
  and CasADi's own C code generation (``CodeGenerator`` of ``model.functions["mass_matrix"]``)
  of M(q) as a baseline for the emitted M(q). Each of K iterations (default 1e6) changes every
  input slightly, ``x0 + 1e-7 (i mod 1024)``, so no call can be hoisted, and adds outputs into a
  ``volatile`` sink; ``clock_gettime(CLOCK_MONOTONIC)`` around the loop; a loop with the same
  input changes and sink but no call is reported as the loop overhead (not subtracted). The
  step runs with the gains of experiment ``z-suppressed`` (K_v = 32), so the vibration part is
  live, at the nominal posture with small deflections, f_n = 5 N, f_d = 10 N. Two more C rows
  time library calls alone: the sine and cosine of the step's 7 angles (one ``sincos`` call
  each, as CasADi's code of the law makes them; the emitted step calls none: the 4 small
  slope angles by Taylor polynomials, the joint angles by its inline reduction and kernel
  polynomials) and 20
  ``fmin``/``fmax``, which gcc leaves as library calls at -O2 (their NaN and signed-zero
  rules differ from the minsd/maxsd instructions): the emitted step compares inline,
  CasADi's code of the law calls them. The estimator
  (``generated/adam/c/adam_estimator.c``, Kalman) runs alone on changing readings (the
  gauges' noise-free readings at the operating point, the encoders, 5 N on the force sensor)
  and then as one sensed sample: the estimator, its estimate into the step.
* The control law (benchmarks/_law.py, ``emitted_law_driver.c``): the emitted step in double
  with run-time parameters (``generated/adam/c``), its fixed-parameter build
  (``-DADAM_FIXED_PARAMS``, from files emitted with the benchmark's gains into the temporary
  folder) and in single precision (``emit(..., precision="single")``) beside CasADi's code
  generation of the same law (``modelgen.control.casadi_step``, gains as constants, no input
  or parameter checks), in a second table with the ratio to CasADi's (each step in one
  executable with CasADi's function, alternating, the ratio to CasADi's median there); the
  target, at most 0.6 times CasADi's, is read on the fixed-parameter step: like CasADi's
  function it has the gains and limits as constants. Per call CasADi's function computes the
  command and the next integrators from the measurements, references and integrators (zero
  gains drop their terms). The emitted step computes the same plus the parts theta_dot_t,
  theta_dot_f, theta_dot_e, the saturation flag and the status bits, and checks every input
  (finite, within its bound) and every output; with run-time parameters it reads its gains
  and limits from the parameter record and checks the record where it differs from the last
  one a completed step accepted (here: a comparison of the record with that copy).
* Python, ``time.perf_counter_ns`` around a loop calibrated to about ``--target`` seconds per
  repeat, cycling over 64 precomputed slightly different inputs: the CasADi Functions of M(q)
  and of the forward kinematics p(q) (``model.functions[...](q)``, returning a DM); SymPy
  ``lambdify`` of M(q), of the fully expanded ``model.symbolic.mass_matrix`` in q (called with
  NumPy floats) and of the compact program with its intermediates (``model.symbolic.lambdify``);
  the emitted Python ``Controller().step(...)`` and ``mass_matrix(q)`` of
  ``generated/adam/python/adam_controller.py``; the :class:`modelgen.control.ReferenceController`
  step (CasADi functions and NumPy linear algebra).
* Pinocchio's ``crba`` on ADAM's rigid equivalent, called from Python: the three moving joints
  with the point masses 0.7 kg and 0.5 kg at the link tips, joint placements taken from
  ``arms/adam.yaml`` at zero deflection, the drive inertias as armature; M at e = 0 (3 x 3). It
  runs in this interpreter when ``import pinocchio`` works, else in ``--pinocchio-python``, else
  in a throwaway virtual environment in a temporary folder where ``pip install pin`` is tried
  (deleted afterwards); when that fails the row is skipped with "pinocchio: not installable
  here". Pinocchio is not a modelgen dependency.

A second table times the Franka Panda imported from its URDF (``arms/urdf/panda.urdf`` cut at
``panda_link8``, rigid: 7 joints, 8 bodies with full inertia; :func:`panda_arm`): its emitted C
``panda_mass_matrix`` (``modelgen.emit.emit_model``, the model functions ``modelgen emit``
writes for an arm without a task) in a C loop like the one above, beside Pinocchio's ``crba``
on the same rigid chain called from Python (Pinocchio's C++ is not timed from C here: that
needs its headers and a C++ build) and modelgen's ``model.mass_matrix(q)`` from Python. The
emitted C M(q) is checked against the model, and Pinocchio's M and end-effector position
against the model at three configurations. ``--no-panda`` skips it.

Checks below the table: the C step against the emitted Python step, the emitted C and the
CasADi-generated M(q) against CasADi, and Pinocchio's M and end-effector position against the
model's joint block and forward kinematics at e = 0.

This file is also the Pinocchio worker (``--pinocchio-worker SPEC``): that mode needs only
NumPy and Pinocchio, which is why modelgen, CasADi and SymPy are imported inside functions.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from _common import (
    ARM_FILE,
    REPO,
    cpu_model,
    cycling,
    load_average,
    nproc,
    time_python,
    tool_version,
    versions,
)
from _law import FIXED_MACRO, run_law
from _pinocchio import rigid_spec, run_pinocchio, worker

C_DIR = REPO / "generated" / "adam" / "c"
PY_DIR = REPO / "generated" / "adam" / "python"
TARGET_C_STEP_NS = 150.0
TARGET_LAW_RATIO = 0.6  # the emitted double step against CasADi's codegen of the same law
#: Gains of the operating point: experiment z-suppressed (vibration suppression on).
GAINS = {"K_v": 32.0}
DELTA = 1e-7  # input change per iteration step (C loop): x0 + DELTA * (i mod 1024)
VARIANTS = 64  # distinct inputs the Python loops cycle over


@dataclass
class Row:
    """One line of the table."""

    what: str
    caller: str
    samples: list[float]  # ns per call, one per repeat

    @property
    def median(self) -> float:
        return statistics.median(self.samples)


# ---- the operating point --------------------------------------------------------------------


@dataclass(frozen=True)
class Point:
    """Controller inputs at the nominal posture (and q = [theta; e] for the model functions)."""

    theta: np.ndarray
    e: np.ndarray
    p_d: np.ndarray
    f_n: float
    f_d: float

    @property
    def q(self) -> np.ndarray:
        return np.concatenate([self.theta, self.e])

    def shifted(self, d: float) -> Point:
        """The point with every input moved by about ``d`` (as the C loop does)."""
        return Point(self.theta + np.array([d, -d, d]), self.e + 0.01 * d,
                     self.p_d + d, self.f_n + d, self.f_d)


def operating_point(pipe: Any) -> Point:
    nj = pipe.model.n_joints
    theta = np.asarray(pipe.decomposition.nominal, dtype=float)[:nj]
    e = np.array([1.0e-3, -2.0e-3, 0.5e-3, -1.0e-3])[: pipe.model.n - nj]
    p = pipe.model.end_effector_position(np.concatenate([theta, e]))
    return Point(theta, e, p + np.array([0.0, 0.01, 0.02]), 5.0, 10.0)


# ---- C ----------------------------------------------------------------------------------------


def _c_array(values: Sequence[float]) -> str:
    return "{" + ", ".join(f"{float(v):.17g}" for v in values) + "}"


#: The C timing driver, with @NAME@ placeholders for the operating point (see run_c).
DRIVER_FILE = Path(__file__).resolve().parent / "emitted_driver.c"


def c_compiler() -> str:
    cc = os.environ.get("CC") or shutil.which("gcc") or shutil.which("cc")
    if cc is None:
        raise SystemExit("no C compiler: need gcc (or cc, or $CC)")
    return cc


def gauge_readings(model: Any, point: Point) -> np.ndarray:
    """The strain gauges' noise-free readings at the operating point (the estimator's
    input)."""
    from modelgen.model.measurement import measurement_model

    return measurement_model(model.arm).gauge_readings(point.q)


def run_c(model: Any, point: Point, work: Path, iterations: int, repeat: int
          ) -> tuple[dict[str, list[float]], dict[str, np.ndarray], str]:
    """Write, compile and run the C driver; per-repeat ns/call by name, the check outputs and
    the compile command (with the temporary folder shown as TMP)."""
    import casadi

    gen = casadi.CodeGenerator("casadi_mass_matrix.c", {"with_header": True})
    gen.add(model.functions["mass_matrix"])
    gen.generate(str(work) + os.sep)
    values = {"THETA": _c_array(point.theta), "E": _c_array(point.e), "PD": _c_array(point.p_d),
              "FN": f"{point.f_n:.17g}", "FD": f"{point.f_d:.17g}",
              "KV": f"{GAINS['K_v']:.17g}", "DELTA": f"{DELTA:.17g}",
              "GAUGES": _c_array(gauge_readings(model, point))}
    source = DRIVER_FILE.read_text()
    for name, value in values.items():
        source = source.replace(f"@{name}@", value)
    (work / "driver.c").write_text(source)
    exe = work / "bench"
    cmd = [c_compiler(), "-O2", "-std=c99", "-I", str(C_DIR), "-I", str(work), "-o", str(exe),
           str(work / "driver.c"), str(C_DIR / "adam_controller.c"),
           str(C_DIR / "adam_estimator.c"),
           str(work / "casadi_mass_matrix.c"), "-lm"]
    result = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if result.returncode != 0:
        raise SystemExit(f"compiling the C driver failed:\n{' '.join(cmd)}\n{result.stderr}")
    run = subprocess.run([str(exe), str(iterations), str(repeat)], capture_output=True,
                         text=True, check=True)
    times: dict[str, list[float]] = {}
    checks: dict[str, np.ndarray] = {}
    for line in run.stdout.splitlines():
        name, *values = line.split()
        if name.startswith("check_"):
            checks[name] = np.array([float(v) for v in values])
        else:
            times.setdefault(name, []).append(float(values[0]))
    shown = " ".join(Path(c).name if i == 0 else c for i, c in enumerate(cmd))
    shown = shown.replace(str(work), "TMP").replace(str(REPO) + os.sep, "")
    return times, checks, shown


def law_rows(pipe: Any, point: Point, work: Path, args: argparse.Namespace
             ) -> tuple[list[tuple[Row, float]], list[str], str]:
    """The control law's rows (the emitted step with fixed and with run-time parameters in
    double, with run-time parameters in single; CasADi's codegen of the same law), each with
    its ratio to CasADi's repeats in its own executable, the check lines and the compile
    command shown."""
    from modelgen.pipeline import build_pipeline

    law = build_pipeline(ARM_FILE, overrides=GAINS).law
    values = {"THETA": _c_array(point.theta), "E": _c_array(point.e), "PD": _c_array(point.p_d),
              "FN": f"{point.f_n:.17g}", "FD": f"{point.f_d:.17g}",
              "KV": f"{GAINS['K_v']:.17g}", "DELTA": f"{DELTA:.17g}"}
    times, checks, shown = run_law(law, values, C_DIR, work, c_compiler(), args.iterations,
                                   args.repeat, _c_array)

    def ratio(key: str) -> float:
        return statistics.median(times[key]) / statistics.median(times[f"casadi_law_{key}"])

    rows = [(Row(f"emitted C step, double, fixed parameters (`-D{FIXED_MACRO}`)", "C loop",
                 times["fixed_step"]), ratio("fixed_step")),
            (Row("emitted C step, double, run-time parameters", "C loop",
                 times["double_step"]), ratio("double_step")),
            (Row("emitted C step, single, run-time parameters (`--precision single`)",
                 "C loop", times["single_step"]), ratio("single_step")),
            (Row("CasADi codegen of the same law (`casadi_step`, gains constant)", "C loop",
                 times["casadi_law"]), 1.0)]
    d, x, f, c = (checks[f"check_{k}"]
                  for k in ("double_step", "fixed_step", "single_step", "casadi_law"))
    lines = [f"- law: emitted double step vs CasADi's codegen: max |diff| "
             f"{np.abs(d - c).max():.1e} rad/s; fixed-parameter vs CasADi's "
             f"{np.abs(x - c).max():.1e} rad/s; single vs double {np.abs(f - d).max():.1e} "
             "rad/s"]
    return rows, lines, shown


def print_law(law_table: tuple[list[tuple[Row, float]], list[str], str],
              args: argparse.Namespace) -> None:
    """The law's table (ratios to CasADi's codegen of the law), its target and checks."""
    rows, checks, cmd = law_table
    print("\n## The control law in C: emitted step (fixed and run-time parameters) and "
          "CasADi's codegen\n")
    print(f"- {args.repeat} repeats, {args.iterations:,} calls per repeat, `{cmd}` (the "
          f"fixed-parameter step alike with `-D{FIXED_MACRO}`, from files emitted with the "
          "benchmark's gains; the single step with `-DMG_REAL=float`). Each step is in its "
          "own executable with CasADi's function, the two alternating repeat by repeat; the "
          "ratio is to CasADi's median in that executable (CasADi's row: all its repeats)\n")
    print("| what | caller | ns/call (median) | min - max | x CasADi law |")
    print("|---|---|--:|--:|--:|")
    for r, x in rows:
        print(f"| {r.what} | {r.caller} | {_fmt(r.median)} | "
              f"{_fmt(min(r.samples))} - {_fmt(max(r.samples))} | {x:.2f} |")
    fixed, runtime, single = (x for _, x in rows[:3])
    verdict = "met" if fixed <= TARGET_LAW_RATIO else "NOT met"
    print(f"\nTarget, read on the fixed-parameter double step (like for like: CasADi's "
          f"function has the same gains and limits as constants): <= {TARGET_LAW_RATIO} x "
          f"CasADi's codegen of the law: {verdict} ({fixed:.2f}); with run-time parameters "
          f"(read from the record, checked where it changed): double {runtime:.2f}, single "
          f"{single:.2f}")
    print("\n".join(checks))


# ---- the Panda -------------------------------------------------------------------------------

#: The C timing loop of the Panda's emitted M(q): @Q@ the posture, @DELTA@ the input step.
PANDA_DRIVER = r"""
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include "panda_model.h"

static volatile double sink;
static const double Q0[7] = @Q@;
#define DELTA @DELTA@

static double now_ns(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec * 1e9 + (double)ts.tv_nsec;
}

int main(int argc, char **argv)
{
    long n, i;
    int repeat, r, k;
    double q[7], M[49], t0;
    if (argc != 3) return 2;
    n = atol(argv[1]);
    repeat = atoi(argv[2]);
    for (r = 0; r < repeat; ++r) {
        t0 = now_ns();
        for (i = 0; i < n; ++i) {
            const double d = DELTA * (double)(i & 1023);
            for (k = 0; k < 7; ++k) q[k] = Q0[k] + d;
            panda_mass_matrix(q, M);
            sink += M[0] + M[48];
        }
        printf("panda_mass_matrix %.6f\n", (now_ns() - t0) / (double)n);
        t0 = now_ns();
        for (i = 0; i < n; ++i) {
            const double d = DELTA * (double)(i & 1023);
            for (k = 0; k < 7; ++k) q[k] = Q0[k] + d;
            sink += q[0] + q[6];
        }
        printf("panda_overhead %.6f\n", (now_ns() - t0) / (double)n);
    }
    for (k = 0; k < 7; ++k) q[k] = Q0[k];
    panda_mass_matrix(q, M);
    printf("check_panda_M");
    for (k = 0; k < 49; ++k) printf(" %.17g", M[k]);
    printf("\n");
    return 0;
}
"""
#: The Panda's operating point [rad]: the posture of arms/panda-flex.yaml's wall task.
PANDA_Q = np.radians([0.0, -20.0, 0.0, -120.0, 0.0, 100.0, 45.0])


def panda_arm() -> Any:
    """The rigid Panda of ``arms/urdf/panda.urdf``, chain ``panda_link0`` to ``panda_link8``
    (what ``modelgen import-urdf panda.urdf --tip panda_link8`` writes)."""
    import logging

    import modelgen
    from modelgen.model.catalogue import ARMS_DIR
    from modelgen.model.urdf import import_urdf

    quiet = logging.getLogger("modelgen")
    level = quiet.level
    quiet.setLevel(logging.ERROR)  # the URDF's non-standard <dynamics> attributes: reported
    try:
        description = import_urdf(ARMS_DIR / "urdf" / "panda.urdf", tip="panda_link8")
    finally:
        quiet.setLevel(level)
    return modelgen.arm_from_dict(description)


def run_panda(args: argparse.Namespace, work: Path) -> tuple[list[Row], list[str], str]:
    """The Panda table's rows (emitted C M(q) in a C loop, Pinocchio's crba and modelgen's
    ``mass_matrix`` from Python), the check lines and the compile command shown."""
    import modelgen
    from modelgen.emit import Target, emit_model

    arm = panda_arm()
    model = modelgen.derive(arm)
    out = work / "panda_c"
    emit_model(model, Target.C, out)
    source = PANDA_DRIVER.replace("@Q@", _c_array(PANDA_Q)).replace("@DELTA@", f"{DELTA:.17g}")
    (work / "panda_driver.c").write_text(source)
    exe = work / "panda_bench"
    cmd = [c_compiler(), "-O2", "-std=c99", "-I", str(out), "-o", str(exe),
           str(work / "panda_driver.c"), str(out / "panda_model.c"), "-lm"]
    result = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if result.returncode != 0:
        raise SystemExit(f"compiling the Panda driver failed:\n{' '.join(cmd)}\n{result.stderr}")
    run = subprocess.run([str(exe), str(args.iterations), str(args.repeat)],
                         capture_output=True, text=True, check=True)
    times: dict[str, list[float]] = {}
    M_c = np.zeros(49)
    for line in run.stdout.splitlines():
        name, *values = line.split()
        if name == "check_panda_M":
            M_c = np.array([float(v) for v in values])
        else:
            times.setdefault(name, []).append(float(values[0]))
    header = (out / "panda_model.h").read_text()
    ops = re.search(r"mass_matrix: .*?; (\d+) operations", header)
    rows = [Row(f"emitted C `panda_mass_matrix` M(q) ({ops.group(1) if ops else '?'} ops)",
                "C loop", times["panda_mass_matrix"]),
            Row("C loop overhead (input changes + sink, no call)", "C loop",
                times["panda_overhead"])]
    M_ref = model.mass_matrix(PANDA_Q)
    scale = float(np.abs(M_ref).max())
    checks = [f"- Panda: emitted C M(q) vs the model at the operating point: max |diff| "
              f"{np.abs(M_c.reshape(7, 7) - M_ref).max() / scale:.1e} (relative)"]
    qs = [(PANDA_Q + DELTA * 16 * k,) for k in range(VARIANTS)]
    py = time_python({"mass_matrix": cycling(model.mass_matrix, qs)}, args.repeat, args.target)
    rows.append(Row("modelgen `model.mass_matrix(q)`", "Python", py["mass_matrix"]))
    if not args.no_pinocchio:
        rng = np.random.default_rng(11)
        check_q = [PANDA_Q] + [rng.uniform(-2.5, 2.5, 7) for _ in range(2)]
        spec = rigid_spec(arm)
        spec.update(check_q=[q.tolist() for q in check_q], time_q=[q.tolist() for (q,) in qs],
                    repeat=args.repeat, target=args.target)
        pin_result, pin_note = run_pinocchio(args.pinocchio_python, spec, work)
        if pin_result is None:
            checks.append(f"- Panda: {pin_note}")
        else:
            rows.append(Row(f"Pinocchio {pin_result['version']} `crba` (same rigid chain)",
                            "Python", pin_result["ns"]))
            dm = max(float(np.abs(np.asarray(got["M"]) - model.mass_matrix(q)).max())
                     for q, got in zip(check_q, pin_result["checks"], strict=True)) / scale
            dp = max(float(np.abs(np.asarray(got["ee"]) - model.end_effector_position(q)).max())
                     for q, got in zip(check_q, pin_result["checks"], strict=True))
            checks.append(f"- Panda: Pinocchio M vs the model ({len(check_q)} postures): max "
                          f"|diff| {dm:.1e} (relative); end-effector position {dp:.1e} m")
    shown = " ".join(Path(c).name if i == 0 else c for i, c in enumerate(cmd))
    return rows, checks, shown.replace(str(work), "TMP")


def panda_table(rows: list[Row]) -> str:
    """The Panda's rows with their ratio to the emitted C M(q)."""
    base = rows[0].median
    out = ["| what | caller | ns/call (median) | min - max | x emitted C M(q) |",
           "|---|---|--:|--:|--:|"]
    for r in rows:
        ratio = r.median / base
        shown = f"{ratio:.2f}" if ratio < 10 else f"{ratio:,.0f}"
        out.append(f"| {r.what} | {r.caller} | {_fmt(r.median)} | "
                   f"{_fmt(min(r.samples))} - {_fmt(max(r.samples))} | {shown} |")
    return "\n".join(out)


# ---- Python -----------------------------------------------------------------------------------


def python_benches(pipe: Any, point: Point) -> tuple[dict[str, Callable[[], Any]],
                                                      dict[str, float]]:
    """The Python callables to time and the setup times worth reporting [s]."""
    import sympy as sp

    from modelgen.sim.controllers import load_emitted_python, make_controller

    model = pipe.model
    points = [point.shifted(DELTA * 16 * k) for k in range(VARIANTS)]
    qs = [(p.q,) for p in points]
    setup: dict[str, float] = {}

    t0 = time.perf_counter()
    expanded = sp.lambdify(list(model.symbolic.q), model.symbolic.mass_matrix, modules="numpy")
    setup["lambdify (expanded M)"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    compact = model.symbolic.lambdify("mass_matrix")
    setup["lambdify (compact M)"] = time.perf_counter() - t0
    zeros = [0.0] * model.n

    emitted = {"python": PY_DIR, "c": C_DIR}
    py_ctl = make_controller("python", pipe, emitted, GAINS)
    ref_ctl = make_controller("reference", pipe, emitted, GAINS)
    py_module = load_emitted_python(PY_DIR / f"{pipe.arm.name}_controller.py")
    steps = [(0.0, p.theta, p.e, p.f_n, p.p_d, p.f_d) for p in points]
    benches = {
        "casadi_mass_matrix": cycling(model.functions["mass_matrix"], qs),
        "casadi_fk": cycling(model.functions["end_effector_position"], qs),
        "lambdify_expanded": cycling(expanded, [tuple(q) for (q,) in qs]),
        "lambdify_compact": cycling(compact, [(list(q), zeros) for (q,) in qs]),
        "py_step": cycling(py_ctl.step, steps),
        "py_mass_matrix": cycling(py_module.mass_matrix, qs),
        "reference_step": cycling(ref_ctl.step, steps),
    }
    return benches, setup


# ---- report -----------------------------------------------------------------------------------


def machine_info(extra: dict[str, str]) -> str:
    lines = [
        f"- python {platform.python_version()} ({platform.python_implementation()}), "
        f"{platform.system()} {platform.release()} {platform.machine()}",
        f"- cpu: {cpu_model()}; nproc {nproc()}",
        f"- gcc: {tool_version([c_compiler(), '--version'])}",
        f"- {versions('casadi', 'sympy', 'numpy')}",
    ]
    lines += [f"- {k}: {v}" for k, v in extra.items()]
    return "\n".join(lines)


def _fmt(ns: float) -> str:
    return f"{ns:,.0f}" if ns >= 100 else f"{ns:.1f}"


def table(rows: list[Row], c_step: float) -> str:
    out = ["| what | caller | ns/call (median) | min - max | x C step |",
           "|---|---|--:|--:|--:|"]
    for r in rows:
        ratio = r.median / c_step
        shown = f"{ratio:.2f}" if ratio < 10 else f"{ratio:,.0f}"
        out.append(f"| {r.what} | {r.caller} | {_fmt(r.median)} | "
                   f"{_fmt(min(r.samples))} - {_fmt(max(r.samples))} | {shown} |")
    return "\n".join(out)


def operation_counts() -> dict[str, str]:
    """The operation counts the emitted C states in its comments (step, mass_matrix)."""
    source = (C_DIR / "adam_controller.c").read_text()
    header = (C_DIR / "adam_controller.h").read_text()
    step = re.search(r"The control step: (\d+) operations", source)
    mass = re.search(r"mass_matrix: .*?; (\d+) operations", header)
    return {"step": f"{step.group(1)} ops" if step else "?",
            "mass_matrix": f"{mass.group(1)} ops" if mass else "?"}


def result_rows(c_times: dict[str, list[float]], py_times: dict[str, list[float]],
                pin_result: dict[str, Any] | None) -> list[Row]:
    """The table's rows: the C loops, the Python calls, Pinocchio when it ran."""
    ops = operation_counts()
    rows = [
        Row(f"emitted C `adam_controller_step` ({ops['step']})", "C loop", c_times["c_step"]),
        Row("emitted C `adam_estimator_step` (Kalman, readings changing)", "C loop",
            c_times["c_estimator"]),
        Row("emitted C estimator + step (one sensed sample)", "C loop", c_times["c_sensed"]),
        Row(f"emitted C `adam_mass_matrix` M(q) ({ops['mass_matrix']})", "C loop",
            c_times["c_mass_matrix"]),
        Row("CasADi codegen M(q) (`CodeGenerator`, -O2)", "C loop",
            c_times["casadi_c_mass_matrix"]),
        Row("the step's 7 sin+cos alone (libm `sincos`)", "C loop", c_times["trig"]),
        Row("20 fmin/fmax alone (libm calls at -O2; the emitted step compares inline, "
            "CasADi's law calls them)", "C loop", c_times["minmax"]),
        Row("C loop overhead (input changes + sink, no call)", "C loop", c_times["overhead"]),
        Row("CasADi Function M(q) `functions['mass_matrix'](q)`", "Python",
            py_times["casadi_mass_matrix"]),
        Row("CasADi Function p(q) `functions['end_effector_position'](q)`", "Python",
            py_times["casadi_fk"]),
        Row("SymPy lambdify M(q), expanded `symbolic.mass_matrix`", "Python",
            py_times["lambdify_expanded"]),
        Row("SymPy lambdify M(q), compact program (`symbolic.lambdify`)", "Python",
            py_times["lambdify_compact"]),
        Row("emitted Python `Controller().step`", "Python", py_times["py_step"]),
        Row("emitted Python `mass_matrix(q)`", "Python", py_times["py_mass_matrix"]),
        Row("`ReferenceController.step` (CasADi + NumPy)", "Python",
            py_times["reference_step"]),
    ]
    if pin_result is not None:
        rows.append(Row("Pinocchio `crba`, rigid equivalent (3x3, e = 0)", "Python",
                        pin_result["ns"]))
    return rows


def print_checks(pipe: Any, point: Point, c_checks: dict[str, np.ndarray],
                 pin_result: dict[str, Any] | None, check_theta: list[np.ndarray]
                 ) -> None:
    """The emitted C, the CasADi-generated C and Pinocchio against the model."""
    from modelgen.sim.controllers import make_controller

    model = pipe.model
    nj = model.n_joints
    ref_py = make_controller("python", pipe, {"python": PY_DIR, "c": C_DIR}, GAINS)
    u_py = ref_py.step(0.0, point.theta, point.e, point.f_n, point.p_d, point.f_d)
    u_c = c_checks["check_step"][1:]
    M_ref = model.mass_matrix(point.q)
    scale = np.abs(M_ref).max()
    print("Checks:")
    print(f"- C step vs emitted Python step at the operating point: max |diff| "
          f"{np.abs(u_c - u_py).max():.1e} rad/s (status C {int(c_checks['check_step'][0])}, "
          f"Python {ref_py.status})")
    print(f"- emitted C M(q) vs CasADi: max |diff| "
          f"{np.abs(c_checks['check_M'].reshape(7, 7) - M_ref).max() / scale:.1e} (relative)")
    print(f"- CasADi-generated C M(q) vs CasADi: max |diff| "
          f"{np.abs(c_checks['check_casadi_M'].reshape(7, 7) - M_ref).max() / scale:.1e} "
          "(relative)")
    if pin_result is not None:
        dm, dp = 0.0, 0.0
        for theta, got in zip(check_theta, pin_result["checks"], strict=True):
            q0 = np.concatenate([theta, np.zeros(model.n - nj)])
            dm = max(dm, float(np.abs(np.asarray(got["M"]) - model.mass_matrix(q0)[:nj, :nj])
                               .max()))
            dp = max(dp, float(np.abs(np.asarray(got["ee"])
                                      - model.end_effector_position(q0)).max()))
        print(f"- Pinocchio M vs the model's joint block M[:3, :3] at e = 0 ({len(check_theta)} "
              f"postures): max |diff| {dm:.1e}; end-effector position {dp:.1e} m")


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    parser.add_argument("--repeat", type=int, default=7, help="repeats (median), default 7")
    parser.add_argument("--iterations", type=int, default=1_000_000,
                        help="calls per repeat in the C loops, default 1e6")
    parser.add_argument("--target", type=float, default=0.2,
                        help="seconds per repeat of a Python loop, default 0.2")
    parser.add_argument("--pinocchio-python", metavar="PY",
                        help="a Python interpreter with Pinocchio (pip install pin)")
    parser.add_argument("--no-pinocchio", action="store_true", help="skip the Pinocchio rows")
    parser.add_argument("--no-panda", action="store_true", help="skip the Panda table")
    parser.add_argument("--pinocchio-worker", metavar="SPEC", help=argparse.SUPPRESS)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = _parser()
    args = parser.parse_args(argv)
    if args.pinocchio_worker:
        return worker(args.pinocchio_worker)
    if args.repeat < 1 or args.iterations < 10:
        parser.error("--repeat must be >= 1 and --iterations >= 10")

    from modelgen.pipeline import build_pipeline

    extra = {}
    load = load_average()
    if load is not None:
        extra["load average at start (1, 5, 15 min)"] = load
    pipe = build_pipeline(ARM_FILE)
    model = pipe.model
    point = operating_point(pipe)
    nj = model.n_joints

    with tempfile.TemporaryDirectory(prefix="modelgen-bench-") as tmp:
        work = Path(tmp)
        c_times, c_checks, compile_cmd = run_c(model, point, work, args.iterations,
                                               args.repeat)
        law_table = law_rows(pipe, point, work, args)
        benches, setup = python_benches(pipe, point)
        py_times = time_python(benches, args.repeat, args.target)

        pin_result: dict[str, Any] | None = None
        pin_note = "pinocchio: skipped (--no-pinocchio)"
        rng = np.random.default_rng(7)
        check_theta = [point.theta] + [rng.uniform(-math.pi, math.pi, nj) for _ in range(2)]
        if not args.no_pinocchio:
            spec = rigid_spec(pipe.arm)
            spec.update(check_q=[t.tolist() for t in check_theta],
                        time_q=[p.theta.tolist() for p in
                                (point.shifted(DELTA * 16 * k) for k in range(VARIANTS))],
                        repeat=args.repeat, target=args.target)
            pin_result, pin_note = run_pinocchio(args.pinocchio_python, spec, work)
        panda = None if args.no_panda else run_panda(args, work)

    if pin_result is not None:
        extra["pinocchio"] = f"{pin_result['version']} (run in {pin_note})"
    print("## Emitted ADAM controller: ns per call\n")
    print(machine_info(extra))
    print(f"- {args.repeat} repeats; C: {args.iterations:,} calls per repeat, "
          f"`{compile_cmd}`; Python: about {args.target:g} s per repeat\n")

    rows = result_rows(c_times, py_times, pin_result)
    c_step = statistics.median(c_times["c_step"])
    print(table(rows, c_step))
    print()
    verdict = "met" if c_step <= TARGET_C_STEP_NS else "NOT met"
    print(f"Target: emitted C controller step <= {TARGET_C_STEP_NS:.0f} ns: {verdict} "
          f"({c_step:.1f} ns median).")
    if pin_result is None:
        print(pin_note)
    print()

    print_checks(pipe, point, c_checks, pin_result, check_theta)
    print_law(law_table, args)
    for name, seconds in setup.items():
        print(f"- setup, not timed above: {name} {seconds:.2f} s")
    if panda is not None:
        panda_rows, panda_checks, panda_cmd = panda
        print("\n## The Franka Panda (rigid, from its URDF): M(q), ns per call\n")
        print(f"- {args.repeat} repeats; C: {args.iterations:,} calls per repeat, `{panda_cmd}`; "
              f"Python: about {args.target:g} s per repeat\n")
        print(panda_table(panda_rows))
        print()
        print("Checks:")
        print("\n".join(panda_checks))
    return 0


if __name__ == "__main__":
    sys.exit(main())
