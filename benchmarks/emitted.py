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
  show where the step's time goes: its libm calls alone, the sine and cosine of its 7 angles
  (one ``sincos`` call each) and its 20 ``fmin``/``fmax``, which gcc leaves as library calls
  at -O2 (their NaN and signed-zero rules differ from the minsd/maxsd instructions).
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

Checks below the table: the C step against the emitted Python step, the emitted C and the
CasADi-generated M(q) against CasADi, and Pinocchio's M and end-effector position against the
model's joint block and forward kinematics at e = 0.

This file is also the Pinocchio worker (``--pinocchio-worker SPEC``): that mode needs only
NumPy and Pinocchio, which is why modelgen, CasADi and SymPy are imported inside functions.
"""

from __future__ import annotations

import argparse
import itertools
import json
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

REPO = Path(__file__).resolve().parent.parent
ARM_FILE = REPO / "arms" / "adam.yaml"
C_DIR = REPO / "generated" / "adam" / "c"
PY_DIR = REPO / "generated" / "adam" / "python"
TARGET_C_STEP_NS = 150.0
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


DRIVER = r"""
#define _POSIX_C_SOURCE 199309L
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "adam_controller.h"
#include "casadi_mass_matrix.h"

static volatile double sink;

static const double THETA0[3] = @THETA@;
static const double E0[4] = @E@;
static const double PD0[3] = @PD@;
static const double F_N0 = @FN@;
static const double F_D0 = @FD@;
static const double K_V = @KV@;
#define DELTA @DELTA@

static double now_ns(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec * 1e9 + (double)ts.tv_nsec;
}

static void fresh(adam_controller_state *st, adam_inputs *in)
{
    int k;
    adam_controller_init(st);
    st->params.K_v[0] = K_V;
    st->params.K_v[1] = K_V;
    for (k = 0; k < 3; ++k) in->theta[k] = THETA0[k];
    for (k = 0; k < 4; ++k) in->e[k] = E0[k];
    for (k = 0; k < 3; ++k) in->p_d[k] = PD0[k];
    in->f_n = F_N0;
    in->f_d = F_D0;
}

/* the step's loop without the call: input changes and sink only */
static double time_overhead(long n)
{
    adam_controller_state st;
    adam_inputs in;
    long i;
    double t0;
    fresh(&st, &in);
    t0 = now_ns();
    for (i = 0; i < n; ++i) {
        const double d = DELTA * (double)(i & 1023);
        in.theta[0] = THETA0[0] + d;
        in.theta[1] = THETA0[1] - d;
        in.theta[2] = THETA0[2] + d;
        in.e[0] = E0[0] + 0.01 * d;
        in.e[1] = E0[1] + 0.01 * d;
        in.e[2] = E0[2] + 0.01 * d;
        in.e[3] = E0[3] + 0.01 * d;
        in.p_d[0] = PD0[0] + d;
        in.p_d[1] = PD0[1] + d;
        in.p_d[2] = PD0[2] + d;
        in.f_n = F_N0 + d;
        sink += in.theta[0] + in.e[3] + in.f_n;
    }
    return (now_ns() - t0) / (double)n;
}

/* the libm calls of the step alone, on independent arguments: sin and cos of its 7 angles
 * (gcc merges each pair into one sincos call) ... */
static double time_trig(long n)
{
    long i;
    int k;
    double t0 = now_ns();
    for (i = 0; i < n; ++i) {
        const double d = DELTA * (double)(i & 1023);
        double s = 0.0;
        for (k = 0; k < 3; ++k) s += sin(THETA0[k] + d) + cos(THETA0[k] + d);
        for (k = 0; k < 4; ++k) s += sin(4.0 * E0[k] + 0.04 * d) + cos(4.0 * E0[k] + 0.04 * d);
        sink += s;
    }
    return (now_ns() - t0) / (double)n;
}

/* ... and its 20 fmin/fmax, which -O2 leaves as calls (NaN and signed-zero semantics) */
static double time_minmax(long n)
{
    long i;
    int k;
    double t0 = now_ns();
    for (i = 0; i < n; ++i) {
        const double d = DELTA * (double)(i & 1023);
        double s = 0.0;
        for (k = 0; k < 10; ++k) s += fmin(F_D0 + k * d, 12.0) + fmax(F_N0 - k * d, -12.0);
        sink += s;
    }
    return (now_ns() - t0) / (double)n;
}

static double time_step(long n)
{
    adam_controller_state st;
    adam_inputs in;
    adam_outputs out;
    long i;
    double t0;
    fresh(&st, &in);
    t0 = now_ns();
    for (i = 0; i < n; ++i) {
        const double d = DELTA * (double)(i & 1023);
        int status;
        in.theta[0] = THETA0[0] + d;
        in.theta[1] = THETA0[1] - d;
        in.theta[2] = THETA0[2] + d;
        in.e[0] = E0[0] + 0.01 * d;
        in.e[1] = E0[1] + 0.01 * d;
        in.e[2] = E0[2] + 0.01 * d;
        in.e[3] = E0[3] + 0.01 * d;
        in.p_d[0] = PD0[0] + d;
        in.p_d[1] = PD0[1] + d;
        in.p_d[2] = PD0[2] + d;
        in.f_n = F_N0 + d;
        status = adam_controller_step(&st, &in, &out);
        sink += out.theta_dot_com[0] + out.theta_dot_com[1] + out.theta_dot_com[2]
            + (double)status;
    }
    return (now_ns() - t0) / (double)n;
}

static void set_q(double q[7], double d)
{
    q[0] = THETA0[0] + d;
    q[1] = THETA0[1] - d;
    q[2] = THETA0[2] + d;
    q[3] = E0[0] + 0.01 * d;
    q[4] = E0[1] + 0.01 * d;
    q[5] = E0[2] + 0.01 * d;
    q[6] = E0[3] + 0.01 * d;
}

static double time_mass_matrix(long n)
{
    double q[7], M[49];
    long i;
    double t0 = now_ns();
    for (i = 0; i < n; ++i) {
        set_q(q, DELTA * (double)(i & 1023));
        adam_mass_matrix(q, M);
        sink += M[0] + M[24] + M[48];
    }
    return (now_ns() - t0) / (double)n;
}

typedef struct {
    const casadi_real **arg;
    casadi_real **res;
    casadi_int *iw;
    casadi_real *w;
    casadi_int nnz;
} casadi_work;

static casadi_work casadi_setup(void)
{
    casadi_work cw;
    casadi_int sz_arg, sz_res, sz_iw, sz_w;
    const casadi_int *sp = mass_matrix_sparsity_out(0);
    mass_matrix_work(&sz_arg, &sz_res, &sz_iw, &sz_w);
    cw.arg = malloc(sizeof(*cw.arg) * (size_t)(sz_arg > 0 ? sz_arg : 1));
    cw.res = malloc(sizeof(*cw.res) * (size_t)(sz_res > 0 ? sz_res : 1));
    cw.iw = malloc(sizeof(*cw.iw) * (size_t)(sz_iw > 0 ? sz_iw : 1));
    cw.w = malloc(sizeof(*cw.w) * (size_t)(sz_w > 0 ? sz_w : 1));
    /* compressed column storage; colind[0] == 1 is CasADi's mark of a dense matrix */
    cw.nnz = sp[2] == 1 ? sp[0] * sp[1] : sp[2 + sp[1]];
    return cw;
}

static double time_casadi(long n)
{
    casadi_work cw = casadi_setup();
    double q[7], M[49];
    long i;
    double t0;
    cw.arg[0] = q;
    cw.res[0] = M;
    t0 = now_ns();
    for (i = 0; i < n; ++i) {
        set_q(q, DELTA * (double)(i & 1023));
        mass_matrix(cw.arg, cw.res, cw.iw, cw.w, 0);
        sink += M[0] + M[cw.nnz / 2] + M[cw.nnz - 1];
    }
    t0 = (now_ns() - t0) / (double)n;
    free(cw.arg);
    free(cw.res);
    free(cw.iw);
    free(cw.w);
    return t0;
}

static void check(void)
{
    adam_controller_state st;
    adam_inputs in;
    adam_outputs out;
    casadi_work cw = casadi_setup();
    const casadi_int *sp = mass_matrix_sparsity_out(0);
    double q[7], M[49], nz[49], dense[49];
    int status, k, c;
    fresh(&st, &in);
    status = adam_controller_step(&st, &in, &out);
    printf("check_step %d", status);
    for (k = 0; k < 3; ++k) printf(" %.17g", out.theta_dot_com[k]);
    printf("\n");
    set_q(q, 0.0);
    adam_mass_matrix(q, M);
    printf("check_M");
    for (k = 0; k < 49; ++k) printf(" %.17g", M[k]);
    printf("\n");
    cw.arg[0] = q;
    cw.res[0] = nz;
    mass_matrix(cw.arg, cw.res, cw.iw, cw.w, 0);
    memset(dense, 0, sizeof(dense));
    if (sp[2] == 1) {  /* dense, column-major */
        for (c = 0; c < 7; ++c)
            for (k = 0; k < 7; ++k)
                dense[k * 7 + c] = nz[c * 7 + k];
    } else {  /* column-compressed: colind at sp + 2, row indices after it */
        for (c = 0; c < sp[1]; ++c)
            for (k = (int)sp[2 + c]; k < (int)sp[3 + c]; ++k)
                dense[sp[3 + sp[1] + k] * 7 + c] = nz[k];
    }
    printf("check_casadi_M");
    for (k = 0; k < 49; ++k) printf(" %.17g", dense[k]);
    printf("\n");
    free(cw.arg);
    free(cw.res);
    free(cw.iw);
    free(cw.w);
}

int main(int argc, char **argv)
{
    long n = argc > 1 ? atol(argv[1]) : 1000000L;
    int repeat = argc > 2 ? atoi(argv[2]) : 5;
    int r;
    check();
    time_step(n / 10);  /* warm-up */
    time_mass_matrix(n / 10);
    time_casadi(n / 10);
    for (r = 0; r < repeat; ++r) {
        printf("overhead %.4f\n", time_overhead(n));
        printf("c_step %.4f\n", time_step(n));
        printf("trig %.4f\n", time_trig(n));
        printf("minmax %.4f\n", time_minmax(n));
        printf("c_mass_matrix %.4f\n", time_mass_matrix(n));
        printf("casadi_c_mass_matrix %.4f\n", time_casadi(n));
    }
    return 0;
}
"""


def c_compiler() -> str:
    cc = os.environ.get("CC") or shutil.which("gcc") or shutil.which("cc")
    if cc is None:
        raise SystemExit("no C compiler: need gcc (or cc, or $CC)")
    return cc


def run_c(model: Any, point: Point, work: Path, iterations: int, repeat: int
          ) -> tuple[dict[str, list[float]], dict[str, np.ndarray], str]:
    """Write, compile and run the C driver; per-repeat ns/call by name, the check outputs and
    the compile command (with the temporary folder shown as TMP)."""
    import casadi

    gen = casadi.CodeGenerator("casadi_mass_matrix.c", {"with_header": True})
    gen.add(model.functions["mass_matrix"])
    gen.generate(str(work) + os.sep)
    source = (DRIVER.replace("@THETA@", _c_array(point.theta)).replace("@E@", _c_array(point.e))
              .replace("@PD@", _c_array(point.p_d)).replace("@FN@", f"{point.f_n:.17g}")
              .replace("@FD@", f"{point.f_d:.17g}").replace("@KV@", f"{GAINS['K_v']:.17g}")
              .replace("@DELTA@", f"{DELTA:.17g}"))
    (work / "driver.c").write_text(source)
    exe = work / "bench"
    cmd = [c_compiler(), "-O2", "-std=c99", "-I", str(C_DIR), "-I", str(work), "-o", str(exe),
           str(work / "driver.c"), str(C_DIR / "adam_controller.c"),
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


# ---- Python -----------------------------------------------------------------------------------


def _calibrate(call: Callable[[], Any], target: float) -> int:
    n = 1
    while True:
        start = time.perf_counter()
        for _ in range(n):
            call()
        elapsed = time.perf_counter() - start
        if elapsed >= 0.02 or n >= 1 << 24:
            return max(1, int(n * target / max(elapsed, 1e-9)))
        n *= 4


def _time_once(call: Callable[[], Any], n: int) -> float:
    start = time.perf_counter_ns()
    for _ in range(n):
        call()
    return (time.perf_counter_ns() - start) / n


def time_python(benches: dict[str, Callable[[], Any]], repeat: int, target: float
                ) -> dict[str, list[float]]:
    """ns/call of each callable, ``repeat`` times, interleaved (one round over all, then the
    next)."""
    counts = {name: _calibrate(call, target) for name, call in benches.items()}
    out: dict[str, list[float]] = {name: [] for name in benches}
    for _ in range(repeat):
        for name, call in benches.items():
            out[name].append(_time_once(call, counts[name]))
    return out


def _cycling(fn: Callable[..., Any], argument_sets: list[tuple]) -> Callable[[], Any]:
    it = itertools.cycle(argument_sets)
    return lambda: fn(*next(it))


def python_benches(pipe: Any, point: Point) -> tuple[dict[str, Callable[[], Any]],
                                                      dict[str, float]]:
    """The Python callables to time and the setup times worth reporting [s]."""
    import sympy as sp

    from modelgen.sim.reproduce import load_emitted_python, make_controller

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
        "casadi_mass_matrix": _cycling(model.functions["mass_matrix"], qs),
        "casadi_fk": _cycling(model.functions["end_effector_position"], qs),
        "lambdify_expanded": _cycling(expanded, [tuple(q) for (q,) in qs]),
        "lambdify_compact": _cycling(compact, [(list(q), zeros) for (q,) in qs]),
        "py_step": _cycling(py_ctl.step, steps),
        "py_mass_matrix": _cycling(py_module.mass_matrix, qs),
        "reference_step": _cycling(ref_ctl.step, steps),
    }
    return benches, setup


# ---- Pinocchio --------------------------------------------------------------------------------


def _rotation(axis: Sequence[float], angle: float) -> np.ndarray:
    """Rodrigues: the child frame turned by ``angle`` about the unit ``axis`` (parent frame)."""
    a = np.asarray(axis, dtype=float)
    a = a / np.linalg.norm(a)
    K = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
    return np.eye(3) + math.sin(angle) * K + (1.0 - math.cos(angle)) * (K @ K)


def rigid_spec(arm: Any) -> dict[str, Any]:
    """ADAM's rigid equivalent at e = 0, walking ``arm.chain``: one revolute joint per joint
    coordinate (placement: everything since the previous moving joint), a point mass per link
    tip (and per PointMass), the drive inertias as armature, and the end-effector placement."""
    from modelgen.model.arm import ElasticLink, Joint, Offset, PointMass

    R, p = np.eye(3), np.asarray(arm.base_translation, dtype=float)
    if arm.base_angle:
        R = _rotation(arm.base_axis, arm.base_angle)
    joints: list[dict[str, Any]] = []
    bodies: list[dict[str, Any]] = []

    def body(mass: float, at: np.ndarray) -> None:
        if not joints:
            raise ValueError("a mass before the first joint does not move: not supported")
        bodies.append({"joint": len(joints), "mass": float(mass), "lever": at.tolist()})

    for el in arm.chain:
        if isinstance(el, Joint):
            if el.is_coordinate:
                joints.append({"name": el.name, "axis": list(el.axis), "R": R.tolist(),
                               "p": p.tolist(), "armature": float(el.drive_inertia)})
                R, p = np.eye(3), np.zeros(3)
            elif el.fixed_angle:
                R = R @ _rotation(el.axis, el.fixed_angle)
        elif isinstance(el, Offset):
            p = p + R @ np.asarray(el.translation, dtype=float)
            if el.angle:
                R = R @ _rotation(el.axis, el.angle)
        elif isinstance(el, ElasticLink):
            p = p + R @ np.array([el.length, 0.0, 0.0])
            if el.tip_inertia is not None:
                raise ValueError("tip inertia: not supported by this rigid equivalent")
            body(el.tip_mass, p)
        elif isinstance(el, PointMass):
            body(el.mass, p + R @ np.asarray(el.position, dtype=float))
    ee = p + R @ np.asarray(arm.end_effector, dtype=float)
    return {"joints": joints, "bodies": bodies, "ee_joint": len(joints), "ee": ee.tolist()}


def pinocchio_measure(spec: dict[str, Any]) -> dict[str, Any]:
    """Build the Pinocchio model of ``spec``, evaluate M and the end-effector position at the
    check points and time ``crba`` (runs where Pinocchio is importable)."""
    import pinocchio as pin

    model = pin.Model()
    parent = 0
    for j in spec["joints"]:
        axis = np.asarray(j["axis"], dtype=float)
        kinds = {(1.0, 0.0, 0.0): pin.JointModelRX, (0.0, 1.0, 0.0): pin.JointModelRY,
                 (0.0, 0.0, 1.0): pin.JointModelRZ}
        kind = kinds.get(tuple(axis.tolist()))
        jm = kind() if kind is not None else pin.JointModelRevoluteUnaligned(*axis)
        parent = model.addJoint(parent, jm, pin.SE3(np.asarray(j["R"]), np.asarray(j["p"])),
                                j["name"])
    for b in spec["bodies"]:
        model.appendBodyToJoint(b["joint"], pin.Inertia(b["mass"], np.asarray(b["lever"]),
                                                        np.zeros((3, 3))), pin.SE3.Identity())
    model.armature = np.array([j["armature"] for j in spec["joints"]])
    data = model.createData()
    checks = []
    for q in spec["check_q"]:
        q = np.asarray(q, dtype=float)
        M = np.array(pin.crba(model, data, q))
        M = np.triu(M) + np.triu(M, 1).T
        pin.forwardKinematics(model, data, q)
        oMj = data.oMi[spec["ee_joint"]]
        ee = oMj.rotation @ np.asarray(spec["ee"]) + oMj.translation
        checks.append({"M": M.tolist(), "ee": ee.tolist()})
    qs = [(np.asarray(q, dtype=float),) for q in spec["time_q"]]
    times = time_python({"crba": _cycling(lambda q: pin.crba(model, data, q), qs)},
                        spec["repeat"], spec["target"])["crba"]
    return {"version": pin.__version__, "ns": times, "checks": checks}


def _worker(spec_file: str) -> int:
    spec = json.loads(Path(spec_file).read_text())
    print(json.dumps(pinocchio_measure(spec)))
    return 0


def _pinocchio_subprocess(python: str, spec: dict[str, Any], work: Path) -> dict[str, Any]:
    spec_file = work / "pinocchio-spec.json"
    spec_file.write_text(json.dumps(spec))
    run = subprocess.run([python, str(Path(__file__).resolve()), "--pinocchio-worker",
                          str(spec_file)], capture_output=True, text=True, check=False)
    if run.returncode != 0:
        raise RuntimeError(run.stderr.strip().splitlines()[-1] if run.stderr else "failed")
    return json.loads(run.stdout.strip().splitlines()[-1])


def run_pinocchio(args: argparse.Namespace, spec: dict[str, Any], work: Path
                  ) -> tuple[dict[str, Any] | None, str]:
    """Pinocchio's results and where they came from (or None and why not)."""
    try:
        import pinocchio  # noqa: F401

        return pinocchio_measure(spec), "this interpreter"
    except ImportError:
        pass
    if args.pinocchio_python:
        try:
            return _pinocchio_subprocess(args.pinocchio_python, spec, work), "--pinocchio-python"
        except (RuntimeError, OSError) as exc:
            return None, f"pinocchio: the given interpreter failed ({exc})"
    venv = work / "pin-venv"
    start = time.perf_counter()
    made = subprocess.run([sys.executable, "-m", "venv", str(venv)], capture_output=True,
                          check=False)
    python = venv / ("Scripts" if os.name == "nt" else "bin") / "python"
    if made.returncode == 0:
        made = subprocess.run([str(python), "-m", "pip", "install", "-q", "pin"],
                              capture_output=True, check=False)
    if made.returncode != 0:
        return None, "pinocchio: not installable here"
    seconds = time.perf_counter() - start
    try:
        return (_pinocchio_subprocess(str(python), spec, work),
                f"a throwaway venv, `pip install pin` took {seconds:.0f} s")
    except (RuntimeError, OSError) as exc:
        return None, f"pinocchio: installed but failed to run ({exc})"


# ---- report -----------------------------------------------------------------------------------


def _version(cmd: list[str]) -> str:
    try:
        out = subprocess.run(cmd, capture_output=True, text=True, check=False).stdout
    except OSError:
        return "unavailable"
    return out.splitlines()[0].strip() if out else "unavailable"


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def machine_info(extra: dict[str, str]) -> str:
    import casadi
    import sympy

    affinity = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None
    lines = [
        f"- python {platform.python_version()} ({platform.python_implementation()}), "
        f"{platform.system()} {platform.release()} {platform.machine()}",
        f"- cpu: {_cpu_model()}; nproc {affinity or os.cpu_count()}",
        f"- gcc: {_version([c_compiler(), '--version'])}",
        f"- casadi {casadi.__version__}, sympy {sympy.__version__}, numpy {np.__version__}",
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


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    parser.add_argument("--repeat", type=int, default=7, help="repeats (median), default 7")
    parser.add_argument("--iterations", type=int, default=1_000_000,
                        help="calls per repeat in the C loops, default 1e6")
    parser.add_argument("--target", type=float, default=0.2,
                        help="seconds per repeat of a Python loop, default 0.2")
    parser.add_argument("--pinocchio-python", metavar="PY",
                        help="a Python interpreter with Pinocchio (pip install pin)")
    parser.add_argument("--no-pinocchio", action="store_true", help="skip the Pinocchio row")
    parser.add_argument("--pinocchio-worker", metavar="SPEC", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.pinocchio_worker:
        return _worker(args.pinocchio_worker)
    if args.repeat < 1 or args.iterations < 10:
        parser.error("--repeat must be >= 1 and --iterations >= 10")

    from modelgen.pipeline import build_pipeline
    from modelgen.sim.reproduce import make_controller

    extra = {}
    if hasattr(os, "getloadavg"):  # other work on the machine shows up in the spread
        extra["load average at start (1, 5, 15 min)"] = ", ".join(
            f"{x:.2f}" for x in os.getloadavg())
    pipe = build_pipeline(ARM_FILE)
    model = pipe.model
    point = operating_point(pipe)
    nj = model.n_joints

    with tempfile.TemporaryDirectory(prefix="modelgen-bench-") as tmp:
        work = Path(tmp)
        c_times, c_checks, compile_cmd = run_c(model, point, work, args.iterations,
                                               args.repeat)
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
            pin_result, pin_note = run_pinocchio(args, spec, work)

    if pin_result is not None:
        extra["pinocchio"] = f"{pin_result['version']} (run in {pin_note})"
    print("## Emitted ADAM controller: ns per call\n")
    print(machine_info(extra))
    print(f"- {args.repeat} repeats; C: {args.iterations:,} calls per repeat, "
          f"`{compile_cmd}`; Python: about {args.target:g} s per repeat\n")

    ops = operation_counts()
    rows = [
        Row(f"emitted C `adam_controller_step` ({ops['step']})", "C loop", c_times["c_step"]),
        Row(f"emitted C `adam_mass_matrix` M(q) ({ops['mass_matrix']})", "C loop",
            c_times["c_mass_matrix"]),
        Row("CasADi codegen M(q) (`CodeGenerator`, -O2)", "C loop",
            c_times["casadi_c_mass_matrix"]),
        Row("the step's 7 sin+cos alone (libm `sincos`)", "C loop", c_times["trig"]),
        Row("the step's 20 fmin/fmax alone (libm calls at -O2)", "C loop", c_times["minmax"]),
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
    c_step = statistics.median(c_times["c_step"])
    print(table(rows, c_step))
    print()
    verdict = "met" if c_step <= TARGET_C_STEP_NS else "NOT met"
    print(f"Target: emitted C controller step <= {TARGET_C_STEP_NS:.0f} ns: {verdict} "
          f"({c_step:.1f} ns median).")
    if pin_result is None:
        print(pin_note)
    print()

    # ---- checks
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
    for name, seconds in setup.items():
        print(f"- setup, not timed above: {name} {seconds:.2f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
