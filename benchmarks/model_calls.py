"""Model functions of the Franka Panda from Python: modelgen (CasADi, compiled) and Pinocchio.

Run from anywhere (with modelgen installed, e.g. ``pip install -e .``)::

    python benchmarks/model_calls.py [--repeat N] [--target S] [--batch B] [--iterations K]
                                     [--urdf PANDA.urdf]

The Panda is ``panda_description/urdf/panda.urdf`` of the ``example-robot-data`` package (or
``--urdf``), pruned to the serial chain ``panda_link0`` ... ``panda_link8`` (the hand, its
fingers and the TCP frame removed: a branched file needs ``import-urdf --tip``, and the pruned
file gives Pinocchio the same 7-joint model), then imported with
``modelgen import-urdf PRUNED.urdf --flex FLEX.yaml`` (no elastic links) and derived.

It prints the machine and two Markdown tables of nanoseconds per configuration, the median of N
repeats (default 7) taken in this one run, each repeat a loop calibrated to about ``--target``
seconds cycling over 64 random configurations, for M(q) and h(q, qd) (Coriolis and
centrifugal terms, no gravity):

* modelgen, the CasADi path (``model.mass_matrix(q)`` before :meth:`Model.compile`);
* modelgen, compiled, one configuration per call (after ``model.compile()``);
* modelgen, compiled, batched: one call on ``B`` configurations (default 1000), divided by B;
* Pinocchio from Python: ``pin.crba`` for M, and for h ``pin.rnea(q, qd, 0)`` on a copy of
  the model with gravity set to zero (so that it computes h alone);
* in native loops of K calls per repeat (default 1e6), built at ``-O3 -march=native``
  (:mod:`_native`): the Panda's emitted C M(q), h(q, qd) and forward dynamics (``modelgen emit
  --lang c``, model-only; driver and emitted file as separate translation units) beside
  Pinocchio's C++ CRBA, RNEA (gravity zero, qdd = 0) and ABA, from a C++ driver built against
  the headers of the ``pin`` wheel (skipped with a note where they, a compiler or the build
  are missing); the two drivers run alternately repeat by repeat. The input changes every
  iteration, the output is summed into a ``volatile`` sink.

Ratios are to Pinocchio's call of the same quantity (from Python for the Python rows, its C++
for the native ones); a second ratio column gives how much faster per configuration a batch
is than a Python loop of single calls. The Pinocchio rows are left out (with a note) where
``import pinocchio`` fails; Pinocchio is not a modelgen dependency. Checks below the tables:
the compiled path and both native drivers against the CasADi path, and modelgen's M and h
against Pinocchio's.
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


def native(arm_file: Path, work: Path, pm: Any, inputs: dict[str, np.ndarray],
           iterations: int, repeat: int) -> tuple[dict[str, list[float]], dict, list[str]]:
    """``modelgen emit --lang c`` of the arm, its M, h and forward dynamics and Pinocchio's
    CRBA, RNEA (g = 0) and ABA in native loops (:mod:`_native`): ns per call by
    ``"<emitted|pinocchio> <M|h|FD>"``, each driver's values at ``inputs`` and notes."""
    import json

    import _native

    out = work / "emitted"
    notes, exes = [], {}
    status, err = quiet_cli(["emit", str(arm_file), "--lang", "c", "--out", str(out),
                             "--force"])
    if status != 0:
        notes.append(f"emitted C: not timed (emit failed: {err})")
    else:
        prefix = json.loads((out / "manifest.json").read_text())["arm"]
        header = min(out.glob("*.h"), key=lambda f: f.name.endswith("_test_vectors.h"))
        exe, note = _native.build_emitted(out, prefix, header.name, len(inputs["q"]), inputs,
                                          work)
        notes.append(note)
        if exe is not None:
            exes["emitted"] = exe
    exe, note = _native.build_pinocchio(pm, inputs, work)
    notes.append(note)
    if exe is not None:
        exes["pinocchio"] = exe
    times, values = _native.run_alternately(exes, iterations, repeat)
    return times, values, notes


def native_table(times: dict[str, list[float]]) -> str:
    """The Markdown table of the native loops: ns per call (medians) and the ratio of the
    emitted C to Pinocchio's C++."""
    import _native

    rows = ["| quantity | emitted C | ns/call (median) | min - max | Pinocchio C++ | ns/call "
            "(median) | min - max | emitted / Pinocchio |", "|---|---|--:|--:|---|--:|--:|--:|"]
    what = {"M": "M(q)", "h": "h(q, qd)", "FD": "forward dynamics"}
    for quantity, (function, algorithm) in _native.QUANTITIES.items():
        cells, medians = [], []
        for driver, label in (("emitted", f"`{function}`"), ("pinocchio", f"`{algorithm}`")):
            samples = times.get(f"{driver} {quantity}")
            if samples is None:
                cells += [label, "-", "-"]
                continue
            medians.append(statistics.median(samples))
            cells += [label, _fmt(medians[-1]), f"{_fmt(min(samples))} - {_fmt(max(samples))}"]
        ratio = f"{medians[0] / medians[1]:.2f}" if len(medians) == 2 else "-"
        rows.append(f"| {what[quantity]} | " + " | ".join(cells) + f" | {ratio} |")
    return "\n".join(rows)


def native_checks(model: Any, inputs: dict[str, np.ndarray], values: dict) -> list[str]:
    """Agreement lines: each native driver's M, h and forward dynamics at ``inputs`` against
    the CasADi path."""
    q, qd, tau = inputs["q"], inputs["qd"], inputs["tau"]
    reference = {"M": np.ravel(model.mass_matrix(q)), "h": np.ravel(model.bias_vector(q, qd)),
                 "FD": np.ravel(model.forward_dynamics(q, qd, tau))}
    lines = []
    for driver, got in values.items():
        diffs = ", ".join(f"{k} {np.abs(got[k] - v).max() / np.abs(v).max():.1e}"
                          for k, v in reference.items() if k in got)
        lines.append(f"- {driver} (native) vs the CasADi path at one configuration: max |diff|"
                     f" / max |value| {diffs}")
    return lines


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
              "pinocchio": "Pinocchio from Python (one per call)"}
    calls = {"M": {"pinocchio": "`pin.crba`"}, "h": {"pinocchio": "`pin.rnea(q, qd, 0)`, g = 0"}}
    rows = ["| quantity | path | ns/config (median) | min - max | x Pinocchio | "
            "x faster than a loop of singles |", "|---|---|--:|--:|--:|--:|"]
    for quantity in ("M", "h"):
        base = per_config.get(f"{quantity} pinocchio")
        for path in ("casadi", "single", "batched", "pinocchio"):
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
                        help="calls per repeat in the native loops, default 1e6")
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
        inputs = {"q": qs[0], "qd": qds[0], "tau": rng.uniform(-5.0, 5.0, model.n)}
        native_ns, native_values, native_notes = native(
            arm_file, Path(tmp), pin[0] if pin else None, inputs, args.iterations, args.repeat)
    times = time_python(benches(model, casadi_model, pin, qs, qds, args.batch), args.repeat,
                        args.target)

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
    print(f"\n## Panda model functions in native loops ({args.iterations:,} calls per "
          f"repeat, {args.repeat} repeats, alternating): ns per call\n")
    print(native_table(native_ns))
    print()
    for line in native_notes + native_checks(casadi_model, inputs, native_values):
        print(f"- {line}" if not line.startswith("- ") else line)
    print("- each native loop changes q every call (included in the time); h is Pinocchio's "
          "RNEA with gravity zero and qdd = 0; FD is ABA against the emitted LDL^T solve "
          "(tau - h - g)")
    print(f"- setup, not timed above: derive {derive_s:.2f} s, compile (or load from the "
          f"cache) {compile_s:.2f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
