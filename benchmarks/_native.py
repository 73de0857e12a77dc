"""The native loops of ``model_calls.py``: the emitted C model functions (M, h, the forward
dynamics) and Pinocchio's C++ CRBA, RNEA and ABA, each in a loop of K calls built at
``-O3 -march=native``, the two drivers run alternately repeat by repeat (so that both see the
same load). The C++ driver is built against the headers the ``pin`` wheel ships (Pinocchio,
Boost; Eigen from CasADi's wheel where no other is found) and its model is Pinocchio's model of
the same pruned URDF, written into the source as numbers (joint types and placements, body
inertias, armature): no Pinocchio library is linked. Either driver is skipped, with the reason,
where its headers or compiler are missing or the build fails.
"""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path
from typing import Any

import numpy as np

FLAGS = ["-O3", "-march=native"]
#: What each driver's loop calls, by quantity: (emitted function, Pinocchio algorithm).
QUANTITIES = {"M": ("mass_matrix", "crba"), "h": ("bias_vector", "rnea, g = 0"),
              "FD": ("forward_dynamics", "aba")}

_LOOP = """
    for (i = 0; i < iterations; ++i) {
        for (j = 0; j < @N@; ++j) { @VARY@ }
        @CALL@
        sink += @OUT@;
    }
"""

DRIVER_C = """#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "@HEADER@"

static double now(void) {
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

int main(int argc, char **argv) {
    const double q0[@N@] = @Q0@, qd0[@N@] = @QD0@, tau0[@N@] = @TAU0@;
    double q[@N@], qd[@N@], tau[@N@], M[@N@ * @N@], h[@N@], qdd[@N@];
    volatile double sink = 0.0;
    long i, iterations = argc > 1 ? atol(argv[1]) : 1000000;
    int j;
    double start;
    @P@_mass_matrix(q0, M);
    @P@_bias_vector(q0, qd0, h);
    @P@_forward_dynamics(q0, qd0, tau0, qdd);
    printf("check M");
    for (j = 0; j < @N@ * @N@; ++j) printf(" %.17g", M[j]);
    printf("\\ncheck h");
    for (j = 0; j < @N@; ++j) printf(" %.17g", h[j]);
    printf("\\ncheck FD");
    for (j = 0; j < @N@; ++j) printf(" %.17g", qdd[j]);
    printf("\\n");
@LOOPS@
    return sink == 12345.678;
}
"""

DRIVER_CPP = """#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <pinocchio/multibody.hpp>
#include <pinocchio/algorithm/crba.hpp>
#include <pinocchio/algorithm/rnea.hpp>
#include <pinocchio/algorithm/aba.hpp>

namespace pin = pinocchio;

static double now() {
    return std::chrono::duration<double>(
        std::chrono::steady_clock::now().time_since_epoch()).count();
}

static pin::SE3 placement(const double R[9], const double p[3]) {
    Eigen::Matrix3d r;
    r << R[0], R[1], R[2], R[3], R[4], R[5], R[6], R[7], R[8];
    return pin::SE3(r, Eigen::Vector3d(p[0], p[1], p[2]));
}

static pin::Inertia inertia(double m, const double c[3], const double I[9]) {
    Eigen::Matrix3d i;
    i << I[0], I[1], I[2], I[3], I[4], I[5], I[6], I[7], I[8];
    return pin::Inertia(m, Eigen::Vector3d(c[0], c[1], c[2]), i);
}

int main(int argc, char **argv) {
    pin::Model model;
@BUILD@
    pin::Model model0 = model;
    model0.gravity.setZero();
    pin::Data data(model), data0(model0);
    const double q0[@N@] = @Q0@, qd0[@N@] = @QD0@, tau0[@N@] = @TAU0@;
    Eigen::VectorXd q(@N@), qd(@N@), tau(@N@), zero = Eigen::VectorXd::Zero(@N@);
    for (int j = 0; j < @N@; ++j) { q[j] = q0[j]; qd[j] = qd0[j]; tau[j] = tau0[j]; }
    volatile double sink = 0.0;
    long i, iterations = argc > 1 ? std::atol(argv[1]) : 1000000;
    int j;
    double start;
    pin::crba(model, data, q);
    std::printf("check M");
    for (int r = 0; r < @N@; ++r)
        for (int c = 0; c < @N@; ++c) std::printf(" %.17g", r <= c ? data.M(r, c) : data.M(c, r));
    pin::rnea(model0, data0, q, qd, zero);
    std::printf("\\ncheck h");
    for (j = 0; j < @N@; ++j) std::printf(" %.17g", data0.tau[j]);
    pin::aba(model, data, q, qd, tau);
    std::printf("\\ncheck FD");
    for (j = 0; j < @N@; ++j) std::printf(" %.17g", data.ddq[j]);
    std::printf("\\n");
@LOOPS@
    return sink == 12345.678;
}
"""


def _fill(source: str, values: dict[str, str]) -> str:
    for name, value in values.items():
        source = source.replace(f"@{name}@", value)
    return source


def _array(v: Any) -> str:
    return "{" + ", ".join(f"{float(x):.17g}" for x in np.ravel(v)) + "}"


def _loops(n: int, calls: dict[str, tuple[str, str]], vary: str) -> str:
    """The timed loops, one per quantity: ``calls[quantity] = (call, output's first entry)``."""
    out = []
    for quantity, (call, first) in calls.items():
        loop = _fill(_LOOP, {"N": str(n), "VARY": vary, "CALL": call, "OUT": first})
        out.append(f"    start = now();{loop}    printf(\"ns {quantity} %.3f\\n\", "
                   "(now() - start) / (double)iterations * 1e9);")
    return "\n".join(out)


def _build_model(pm: Any) -> str:
    """C++ statements building Pinocchio's model ``pm`` (a serial chain of one-axis joints)."""
    lines = []
    for i in range(1, pm.njoints):
        joint = pm.joints[i]
        kind = joint.shortname()
        M = pm.jointPlacements[i]
        if kind in ("JointModelRevoluteUnaligned", "JointModelPrismaticUnaligned"):
            axis = ", ".join(f"{x:.17g}" for x in joint.axis)
            model = f"pin::{kind}({axis})"
        else:
            model = f"pin::{kind}()"
        Y = pm.inertias[i]
        lines.append(f"    {{ const double R[9] = {_array(M.rotation)}, p[3] = "
                     f"{_array(M.translation)}, c[3] = {_array(Y.lever)}, I[9] = "
                     f"{_array(Y.inertia)};\n      pin::JointIndex id = model.addJoint("
                     f"{pm.parents[i]}, {model}, placement(R, p), \"j{i}\");\n"
                     f"      model.appendBodyToJoint(id, inertia({Y.mass:.17g}, c, I), "
                     "pin::SE3::Identity()); }")
    lines.append(f"    {{ const double a[{pm.nv}] = {_array(pm.armature)};\n"
                 f"      for (int k = 0; k < {pm.nv}; ++k) model.armature[k] = a[k]; }}")
    return "\n".join(lines)


def _pinocchio_includes() -> list[str] | None:
    """The include folders for Pinocchio's headers (the wheel's prefix, and an Eigen), or
    None where they are not found."""
    try:
        import casadi
        import pinocchio
    except ImportError:
        return None
    prefix = Path(pinocchio.__file__).resolve()
    while prefix.parent != prefix and not (prefix / "cmeel.prefix").is_dir():
        prefix = prefix.parent
    include = prefix / "cmeel.prefix" / "include"
    if not (include / "pinocchio" / "algorithm" / "crba.hpp").is_file():
        return None
    folders = [str(include)]
    if not (include / "Eigen").is_dir() and not (include / "eigen3").is_dir():
        eigen = Path(casadi.__file__).resolve().parent / "include" / "eigen3"
        if not eigen.is_dir():
            return None
        folders.append(str(eigen))
    elif (include / "eigen3").is_dir():
        folders.append(str(include / "eigen3"))
    return folders


def _compile(cmd: list[str]) -> str | None:
    built = subprocess.run(cmd, capture_output=True, text=True, check=False)
    return None if built.returncode == 0 else built.stderr.strip()[-300:]


def build_emitted(emitted: Path, prefix: str, header: str, n: int, inputs: dict[str, Any],
                  work: Path) -> tuple[Path | None, str]:
    """The emitted C driver's executable (or None) and a note."""
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        return None, "emitted C: not timed (no C compiler)"
    calls = {"M": (f"{prefix}_mass_matrix(q, M);", "M[0]"),
             "h": (f"{prefix}_bias_vector(q, qd, h);", "h[0]"),
             "FD": (f"{prefix}_forward_dynamics(q, qd, tau, qdd);", "qdd[0]")}
    vary = ("q[j] = q0[j] + 1e-7 * (double)(i % 1024); qd[j] = qd0[j]; "
            "tau[j] = tau0[j];")
    source = _fill(DRIVER_C, {"LOOPS": _loops(n, calls, vary), "HEADER": header, "N": str(n),
                              "P": prefix, "Q0": _array(inputs["q"]),
                              "QD0": _array(inputs["qd"]), "TAU0": _array(inputs["tau"])})
    (work / "driver.c").write_text(source)
    exe = work / "driver"
    sources = [str(c) for c in emitted.glob("*.c") if not c.name.endswith("_check.c")]
    error = _compile([cc, *FLAGS, "-std=c99", "-I", str(emitted), "-o", str(exe),
                      str(work / "driver.c"), *sources, "-lm"])
    if error:
        return None, f"emitted C: not timed (build failed: {error})"
    return exe, f"emitted C: `{prefix}_*` of `modelgen emit --lang c`, cc {' '.join(FLAGS)}"


def build_pinocchio(pm: Any, inputs: dict[str, Any], work: Path) -> tuple[Path | None, str]:
    """The Pinocchio C++ driver's executable (or None) and a note."""
    cxx = shutil.which("c++") or shutil.which("g++")
    includes = _pinocchio_includes()
    if cxx is None or includes is None or pm is None:
        return None, "Pinocchio C++: not timed (no C++ compiler, or no Pinocchio headers)"
    n = pm.nv
    calls = {"M": ("pin::crba(model, data, q);", "data.M(0, 0)"),
             "h": ("pin::rnea(model0, data0, q, qd, zero);", "data0.tau[0]"),
             "FD": ("pin::aba(model, data, q, qd, tau);", "data.ddq[0]")}
    vary = "q[j] = q0[j] + 1e-7 * (double)(i % 1024);"
    source = _fill(DRIVER_CPP, {"BUILD": _build_model(pm), "LOOPS": _loops(n, calls, vary),
                                "N": str(n), "Q0": _array(inputs["q"]),
                                "QD0": _array(inputs["qd"]), "TAU0": _array(inputs["tau"])})
    (work / "driver.cpp").write_text(source)
    exe = work / "driver_pinocchio"
    defines = ["-DNDEBUG", "-DBOOST_MPL_LIMIT_LIST_SIZE=30", "-DBOOST_MPL_LIMIT_VECTOR_SIZE=30",
               "-DBOOST_MPL_CFG_NO_PREPROCESSED_HEADERS", "-DBOOST_FUSION_INVOKE_MAX_ARITY=12"]
    error = _compile([cxx, *FLAGS, "-std=c++17", *defines,
                      *[f"-I{folder}" for folder in includes], "-o", str(exe),
                      str(work / "driver.cpp")])
    if error:
        return None, f"Pinocchio C++: not timed (build failed: {error})"
    return exe, f"Pinocchio C++: its headers, c++ {' '.join(FLAGS)} (no library linked)"


def run_alternately(exes: dict[str, Path], iterations: int, repeat: int
                    ) -> tuple[dict[str, list[float]], dict[str, dict[str, np.ndarray]]]:
    """Run each driver ``repeat`` times, alternating: ns per call by ``"<driver> <quantity>"``
    and each driver's check values by quantity."""
    times: dict[str, list[float]] = {}
    checks: dict[str, dict[str, np.ndarray]] = {}
    for _ in range(repeat):
        for name, exe in exes.items():
            run = subprocess.run([str(exe), str(iterations)], capture_output=True, text=True,
                                 check=True)
            for line in run.stdout.splitlines():
                kind, quantity, *numbers = line.split()
                if kind == "check":
                    checks.setdefault(name, {})[quantity] = np.array([float(v)
                                                                      for v in numbers])
                elif kind == "ns":
                    times.setdefault(f"{name} {quantity}", []).append(float(numbers[0]))
    return times, checks
