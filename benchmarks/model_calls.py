"""Model functions of the Franka Panda from Python: modelgen (CasADi, compiled) and Pinocchio.

Run from anywhere (with modelgen installed, e.g. ``pip install -e .``)::

    python benchmarks/model_calls.py [--repeat N] [--target S] [--batch B] [--iterations K]
                                     [--urdf PANDA.urdf]

The Panda is ``panda_description/urdf/panda.urdf`` of the ``example-robot-data`` package (or
``--urdf``), pruned to the serial chain ``panda_link0`` ... ``panda_link8`` (the hand, its
fingers and the TCP frame removed: a branched file needs ``import-urdf --tip``, and the pruned
file gives Pinocchio the same 7-joint model), then imported with
``modelgen import-urdf PRUNED.urdf --flex FLEX.yaml`` (no elastic links) and derived.

It prints the machine and one Markdown table of nanoseconds per configuration, the median of N
repeats (default 7) taken in this one run, each repeat a loop calibrated to about ``--target``
seconds cycling over 64 random configurations, for M(q) and h(q, qd) (Coriolis and
centrifugal terms, no gravity):

* modelgen, the CasADi path (``model.mass_matrix(q)`` before :meth:`Model.compile`);
* modelgen, compiled, one configuration per call (after ``model.compile()``);
* modelgen, compiled, batched: one call on ``B`` configurations (default 1000), divided by B;
* Pinocchio from Python: ``pin.crba`` for M, and for h ``pin.rnea(q, qd, 0)`` on a copy of
  the model with gravity set to zero (so that it computes h alone);
* the Panda's emitted C M(q) (``modelgen emit --lang c``, model-only), in a C loop of K calls
  per repeat (default 1e6; driver and emitted file compiled with ``cc -O2 -std=c99`` as
  separate translation units, the input changed every iteration, the output summed into a
  ``volatile`` sink); skipped with a note where emission or the build fails.

Ratios are to Pinocchio's call of the same quantity; a second ratio column gives how much
faster per configuration a batch is than a Python loop of single calls. The Pinocchio rows are
left out (with a note) where ``import pinocchio`` fails; Pinocchio is not a modelgen
dependency. Pinocchio's C++ CRBA is not timed in a C++ loop here (that needs a C++ build
against its headers): the emitted C row stands beside ``pin.crba`` called from Python. Checks
below the table: the compiled path and the emitted C against the CasADi path, and modelgen's M
and h against Pinocchio's.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib.metadata
import io
import logging
import statistics
import sys
import tempfile
import time
import xml.etree.ElementTree as ET
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from _common import cpu_model, cycling, load_average, nproc, time_python, tool_version, versions

PANDA_URDF = "cmeel.prefix/share/example-robot-data/robots/panda_description/urdf/panda.urdf"
#: The links kept: the serial chain from the base to the flange.
CHAIN_LINKS = tuple(f"panda_link{i}" for i in range(9))
VARIANTS = 64  # random configurations each loop cycles over


def panda_urdf(given: str | None) -> Path:
    """The Panda URDF: ``given``, else the one ``example-robot-data`` ships."""
    if given:
        return Path(given)
    try:
        path = Path(str(importlib.metadata.distribution("example-robot-data")
                        .locate_file(PANDA_URDF)))
    except importlib.metadata.PackageNotFoundError:
        raise SystemExit("example-robot-data is not installed (pip install "
                         "example-robot-data), or give --urdf") from None
    if not path.is_file():
        raise SystemExit(f"no Panda URDF at {path}; give --urdf")
    return path


def prune(urdf: Path, out: Path) -> None:
    """Write ``urdf`` with only :data:`CHAIN_LINKS` and the joints between them to ``out``."""
    tree = ET.parse(urdf)
    root = tree.getroot()
    for element in list(root):
        if element.tag == "link" and element.get("name") not in CHAIN_LINKS:
            root.remove(element)
        elif element.tag == "joint":
            child, parent = element.find("child"), element.find("parent")
            if (child is None or parent is None or child.get("link") not in CHAIN_LINKS
                    or parent.get("link") not in CHAIN_LINKS):
                root.remove(element)
    tree.write(out)


def quiet_cli(argv: list[str]) -> tuple[int, str]:
    """``modelgen ARGV`` in this process, its output and warnings captured: the status and
    the last line it wrote to standard error."""
    from modelgen.cli import main as modelgen_main

    err = io.StringIO()
    logging.disable(logging.WARNING)
    try:
        with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err):
            status = modelgen_main(argv)
    finally:
        logging.disable(logging.NOTSET)
    lines = err.getvalue().strip().splitlines()
    return status, lines[-1] if lines else ""


def import_panda(urdf: Path, work: Path) -> tuple[Any, Path, Path, float]:
    """Prune, ``modelgen import-urdf`` and derive: the model, the pruned URDF, the arm file
    and the derive time [s]. The importer's warnings are kept out of the table's output."""
    import modelgen

    pruned, flex, arm_file = work / "panda.urdf", work / "flex.yaml", work / "panda.yaml"
    prune(urdf, pruned)
    flex.write_text("elastic_links: {}\n")
    status, err = quiet_cli(["import-urdf", str(pruned), "--flex", str(flex), "-o",
                             str(arm_file), "--force"])
    if status != 0:
        raise SystemExit(f"modelgen import-urdf failed on the pruned {urdf.name}: {err}")
    start = time.perf_counter()
    model = modelgen.derive(modelgen.load_arm(arm_file))
    return model, pruned, arm_file, time.perf_counter() - start


#: The C loop over the emitted M(q): @NAME@ placeholders filled in by emitted_c_mass_matrix.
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
    const double q0[@N@] = @Q0@;
    double q[@N@], M[@N@ * @N@];
    volatile double sink = 0.0;
    long i, iterations = argc > 1 ? atol(argv[1]) : 1000000;
    int j, r, repeat = argc > 2 ? atoi(argv[2]) : 7;
    @FUNCTION@(q0, M);
    printf("check");
    for (j = 0; j < @N@ * @N@; ++j) printf(" %.17g", M[j]);
    printf("\\n");
    for (r = 0; r < repeat; ++r) {
        double start = now();
        for (i = 0; i < iterations; ++i) {
            for (j = 0; j < @N@; ++j) q[j] = q0[j] + 1e-7 * (double)(i % 1024);
            @FUNCTION@(q, M);
            sink += M[0];
        }
        printf("ns %.3f\\n", (now() - start) / (double)iterations * 1e9);
    }
    return sink == 12345.678;
}
"""


def emitted_c_mass_matrix(arm_file: Path, work: Path, q0: np.ndarray, iterations: int,
                          repeat: int) -> tuple[list[float] | None, np.ndarray | None, str]:
    """``modelgen emit --lang c`` of the arm and its M(q) timed in a C loop (driver and emitted
    file compiled with ``cc -O2 -std=c99`` as separate translation units; the input changes
    every iteration, the output goes to a volatile sink): ns per call per repeat, M at
    ``q0`` and a note; None and why where emission or the build fails."""
    import json
    import shutil
    import subprocess

    out = work / "emitted"
    status, err = quiet_cli(["emit", str(arm_file), "--lang", "c", "--out", str(out),
                             "--force"])
    if status != 0:
        return None, None, f"emitted C M(q): not timed (emit failed: {err})"
    manifest = json.loads((out / "manifest.json").read_text())
    prefix, n = manifest["arm"], len(q0)
    functions = {f[0]: f for f in manifest.get("layout", {}).get("functions", [])}
    if functions.get("mass_matrix", [None, None])[1] != [["q", n]]:
        return None, None, "emitted C M(q): not timed (no mass_matrix(q) in the manifest)"
    (header,) = [f for f in out.glob("*.h")]
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        return None, None, "emitted C M(q): not timed (no C compiler)"
    values = {"HEADER": header.name, "N": str(n), "FUNCTION": f"{prefix}_mass_matrix",
              "Q0": "{" + ", ".join(f"{v:.17g}" for v in q0) + "}"}
    source = DRIVER_C
    for name, value in values.items():
        source = source.replace(f"@{name}@", value)
    (work / "driver.c").write_text(source)
    exe = work / "driver"
    cmd = [cc, "-O2", "-std=c99", "-I", str(out), "-o", str(exe), str(work / "driver.c"),
           *[str(c) for c in out.glob("*.c")], "-lm"]
    built = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if built.returncode != 0:
        return None, None, f"emitted C M(q): not timed (build failed: {built.stderr[-200:]})"
    run = subprocess.run([str(exe), str(iterations), str(repeat)], capture_output=True,
                         text=True, check=True)
    times, check = [], None
    for line in run.stdout.splitlines():
        name, *numbers = line.split()
        if name == "check":
            check = np.array([float(v) for v in numbers]).reshape(n, n)
        elif name == "ns":
            times.append(float(numbers[0]))
    return times, check, f"emitted C M(q): `{prefix}_mass_matrix` of `modelgen emit --lang c`"


def pinocchio_models(urdf: Path) -> tuple[Any, Any, Any, Any, str] | None:
    """Pinocchio's model and data of ``urdf``, the same with gravity zero, and its version;
    None where Pinocchio is not importable."""
    try:
        import pinocchio as pin
    except ImportError:
        return None
    model = pin.buildModelFromUrdf(str(urdf))
    no_gravity = pin.buildModelFromUrdf(str(urdf))
    no_gravity.gravity.linear[:] = 0.0
    return model, model.createData(), no_gravity, no_gravity.createData(), pin.__version__


def benches(model: Any, casadi_model: Any, pin: tuple | None, qs: np.ndarray, qds: np.ndarray,
            batch: int) -> dict[str, Callable[[], Any]]:
    """The timed calls by name (batched ones on ``batch`` configurations per call)."""
    singles = [(q,) for q in qs]
    pairs = list(zip(qs, qds, strict=True))
    reps = -(-batch // len(qs))
    Q, QD = np.tile(qs, (reps, 1))[:batch].copy(), np.tile(qds, (reps, 1))[:batch].copy()
    out: dict[str, Callable[[], Any]] = {
        "M casadi": cycling(casadi_model.mass_matrix, singles),
        "M single": cycling(model.mass_matrix, singles),
        "M batched": lambda: model.mass_matrix(Q),
        "h casadi": cycling(casadi_model.bias_vector, pairs),
        "h single": cycling(model.bias_vector, pairs),
        "h batched": lambda: model.bias_vector(Q, QD),
    }
    if pin is not None:
        import pinocchio

        pm, pd, pm0, pd0, _ = pin
        zero = np.zeros(pm.nv)
        out["M pinocchio"] = cycling(lambda q: pinocchio.crba(pm, pd, q), singles)
        out["h pinocchio"] = cycling(lambda q, qd: pinocchio.rnea(pm0, pd0, q, qd, zero), pairs)
    return out


def _fmt(ns: float) -> str:
    return f"{ns:,.0f}" if ns >= 100 else f"{ns:.1f}"


def table(times: dict[str, list[float]], batch: int) -> str:
    """The Markdown table of ns per configuration (medians) with the ratios."""
    per_config = {k: [t / batch for t in v] if k.endswith("batched") else v
                  for k, v in times.items()}
    labels = {"casadi": "modelgen, CasADi path (one per call)",
              "single": "modelgen, compiled (one per call)",
              "batched": f"modelgen, compiled, batched ({batch} per call)",
              "pinocchio": "Pinocchio from Python (one per call)",
              "emitted": "emitted C `mass_matrix` (`modelgen emit`), C loop"}
    calls = {"M": {"pinocchio": "`pin.crba`"}, "h": {"pinocchio": "`pin.rnea(q, qd, 0)`, g = 0"}}
    rows = ["| quantity | path | ns/config (median) | min - max | x Pinocchio | "
            "x faster than a loop of singles |", "|---|---|--:|--:|--:|--:|"]
    for quantity in ("M", "h"):
        base = per_config.get(f"{quantity} pinocchio")
        for path in ("casadi", "single", "batched", "emitted", "pinocchio"):
            samples = per_config.get(f"{quantity} {path}")
            if samples is None:
                continue
            median = statistics.median(samples)
            ratio = f"{median / statistics.median(base):.2f}" if base else "-"
            speedup = "-"
            if path == "batched":
                single = statistics.median(per_config[f"{quantity} single"])
                casadi = statistics.median(per_config[f"{quantity} casadi"])
                speedup = f"{single / median:.1f} (compiled), {casadi / median:,.0f} (CasADi)"
            what = {"M": "M(q)", "h": "h(q, qd)"}[quantity]
            label = labels[path] + (f" {calls[quantity][path]}" if path in calls[quantity]
                                    else "")
            rows.append(f"| {what} | {label} | {_fmt(median)} | {_fmt(min(samples))} - "
                        f"{_fmt(max(samples))} | {ratio} | {speedup} |")
    return "\n".join(rows)


def checks(model: Any, casadi_model: Any, pin: tuple | None, qs: np.ndarray,
           qds: np.ndarray) -> list[str]:
    """Agreement lines: compiled vs CasADi, modelgen vs Pinocchio."""
    M, h = model.mass_matrix(qs), model.bias_vector(qs, qds)
    M_ref = np.array([casadi_model.mass_matrix(q) for q in qs])
    h_ref = np.array([casadi_model.bias_vector(q, qd) for q, qd in zip(qs, qds, strict=True)])
    lines = [f"- compiled (batched) vs CasADi path at {len(qs)} configurations: max |diff| "
             f"M {np.abs(M - M_ref).max():.1e}, h {np.abs(h - h_ref).max():.1e}"]
    if pin is not None:
        import pinocchio

        pm, pd, pm0, pd0, _ = pin
        zero = np.zeros(pm.nv)
        M_pin = []
        for q in qs:
            upper = np.array(pinocchio.crba(pm, pd, q))
            M_pin.append(np.triu(upper) + np.triu(upper, 1).T)
        h_pin = np.array([pinocchio.rnea(pm0, pd0, q, qd, zero) for q, qd in
                          zip(qs, qds, strict=True)])
        rel_M = np.abs(M - np.array(M_pin)).max() / np.abs(np.array(M_pin)).max()
        rel_h = np.abs(h - h_pin).max() / np.abs(h_pin).max()
        differ = (" (the models differ: the rows compare the same sizes of work, not the "
                  "same physics)" if max(rel_M, rel_h) > 1e-10 else "")
        lines.append(f"- modelgen vs Pinocchio (same pruned URDF): max |diff| / max |value| "
                     f"M {rel_M:.1e}, h {rel_h:.1e}{differ}")
    return lines


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    parser.add_argument("--repeat", type=int, default=7, help="repeats (median), default 7")
    parser.add_argument("--target", type=float, default=0.2,
                        help="seconds per repeat of each loop, default 0.2")
    parser.add_argument("--batch", type=int, default=1000,
                        help="configurations per batched call, default 1000")
    parser.add_argument("--iterations", type=int, default=1_000_000,
                        help="calls per repeat in the C loop of the emitted M(q), default 1e6")
    parser.add_argument("--urdf", help="the Panda URDF (default: example-robot-data's)")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = _parser()
    args = parser.parse_args(argv)
    if args.repeat < 1 or args.batch < 1 or args.iterations < 1 or not 0 < args.target <= 60:
        parser.error("--repeat, --batch and --iterations must be >= 1, --target in (0, 60] s")
    import copy

    load = load_average()
    with tempfile.TemporaryDirectory(prefix="modelgen-bench-") as tmp:
        casadi_model, pruned, arm_file, derive_s = import_panda(panda_urdf(args.urdf),
                                                                Path(tmp))
        model = copy.copy(casadi_model)  # the same functions, with its own compiled path
        start = time.perf_counter()
        if not model.compile():
            raise SystemExit("no compiled path (no C compiler, or the build failed)")
        compile_s = time.perf_counter() - start
        pin = pinocchio_models(pruned)
        rng = np.random.default_rng(12)
        qs = rng.uniform(-np.pi, np.pi, (VARIANTS, model.n))
        qds = rng.uniform(-2.0, 2.0, (VARIANTS, model.n))
        emitted_ns, emitted_M, emitted_note = emitted_c_mass_matrix(
            arm_file, Path(tmp), qs[0], args.iterations, args.repeat)
    times = time_python(benches(model, casadi_model, pin, qs, qds, args.batch), args.repeat,
                        args.target)
    if emitted_ns is not None:
        times["M emitted"] = emitted_ns

    print("## Panda model functions from Python: ns per configuration\n")
    print(f"- python {sys.version.split()[0]}; cpu: {cpu_model()}; nproc {nproc()}"
          + (f"; load average at start {load}" if load else ""))
    print(f"- {versions('casadi', 'numpy')}; cc: {tool_version(['cc', '--version'])}")
    print(f"- pinocchio {pin[4]}" if pin else "- pinocchio: not importable here, rows left out")
    print(f"- the Panda: {model.n} joints, {model.operation_counts()['mass_matrix']} CasADi "
          f"operations in M, {model.operation_counts()['bias_vector']} in h; {args.repeat} "
          f"repeats of about {args.target:g} s per row\n")
    print(table(times, args.batch))
    print()
    for line in checks(model, casadi_model, pin, qs, qds):
        print(line)
    if emitted_M is not None:
        print(f"- {emitted_note} vs the CasADi path at one configuration: max |diff| "
              f"{np.abs(emitted_M - casadi_model.mass_matrix(qs[0])).max():.1e}; its C loop "
              f"({args.iterations:,} calls per repeat) includes changing the input each "
              "iteration (not subtracted); Pinocchio's C++ CRBA is not timed in a C++ loop "
              "here, its row is `pin.crba` from Python")
    else:
        print(f"- {emitted_note}")
    print(f"- setup, not timed above: derive {derive_s:.2f} s, compile (or load from the "
          f"cache) {compile_s:.2f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
