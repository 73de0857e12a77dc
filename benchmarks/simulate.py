"""Wall time of ADAM's closed-loop experiments and of ``modelgen reproduce``, cold and warm.

Run from anywhere (with modelgen installed, e.g. ``pip install -e .``)::

    python benchmarks/simulate.py [--repeat N] [--reproduce-repeat R] [--no-reproduce]

It prints a Markdown table of medians over repeats, with the targets (each experiment <= 5 s,
``modelgen reproduce`` cold <= 60 s). Measured:

* each experiment of ``arms/adam-experiments.yaml`` (y, z, z-suppressed), as ``reproduce``
  runs it: ``run_experiment(model, controller, experiment)`` with the emitted Python controller
  (``make_controller("python", ...)``, the experiment's gain overrides), emitted afresh into a
  temporary folder like ``reproduce`` does; median of N runs (default 3), the experiments
  interleaved. The wall time covers everything ``run_experiment`` does: the initial posture
  (the touch correction and static deflections), building the plant integrator, the settle
  phase (z and z-suppressed settle 3 s before their 3 s) and the run. Besides the wall time
  the table shows the part spent in the controller's ``step`` calls (timed by a wrapper) and
  the plant build time the simulator reports;
* experiment y with the reference controller (``ReferenceController``) and with the emitted C
  through ctypes (``CController``, compiled and cached before timing) in the loop;
* ``python -m modelgen.cli reproduce --out TMP`` in a subprocess (interpreter start-up and
  imports included), cold with a fresh empty ``MODELGEN_CACHE_DIR`` (derivation, C compilation
  and everything else from scratch), then warm with the same cache again into a fresh output
  folder; median of R cold/warm pairs (default 2). The stage times ``reproduce`` prints are
  shown below the table (medians).

The derivation for the experiments uses the normal modelgen cache (built if missing; not timed).
"""

from __future__ import annotations

import argparse
import os
import platform
import re
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from _common import ARM_FILE, EXPERIMENTS_FILE, load_average, nproc, versions

TARGET_EXPERIMENT_S = 5.0
TARGET_REPRODUCE_COLD_S = 60.0
STAGE_LINE = re.compile(r"^  (\S.*?)\s+(\d+\.\d+) s$")


@dataclass
class Row:
    """One line of the table: wall times [s] per repeat and the details worth showing."""

    what: str
    controller: str
    simulated: float | None
    target: float | None
    wall: list[float] = field(default_factory=list)
    in_controller: list[float] = field(default_factory=list)
    plant_build: list[float] = field(default_factory=list)

    @property
    def median(self) -> float:
        return statistics.median(self.wall)


class TimedController:
    """Wraps a controller of the simulator protocol and adds up the time of its steps."""

    def __init__(self, inner: Any):
        self.inner = inner
        self.seconds = 0.0
        self.calls = 0

    def reset(self, theta: Any = None, e: Any = None) -> None:
        self.inner.reset(theta, e)

    def step(self, t: float, theta: Any, e: Any, f_n: float, p_d: Any, f_d: float) -> np.ndarray:
        start = time.perf_counter()
        try:
            return self.inner.step(t, theta, e, f_n, p_d, f_d)
        finally:
            self.seconds += time.perf_counter() - start
            self.calls += 1


# ---- experiments ------------------------------------------------------------------------------


def run_experiments(repeat: int, work: Path) -> tuple[list[Row], int]:
    """The experiment rows (emitted Python for all, reference and C for y) and the number of
    controller samples of y."""
    from modelgen.emit import Target, emit
    from modelgen.pipeline import build_pipeline
    from modelgen.sim.experiments import load_experiments, run_experiment
    from modelgen.sim.reproduce import make_controller

    pipe = build_pipeline(ARM_FILE)
    experiments = load_experiments(EXPERIMENTS_FILE)
    emitted = {"c": work / "generated" / "c", "python": work / "generated" / "python"}
    emit(pipe.law, Target.C, emitted["c"])
    emit(pipe.law, Target.PYTHON, emitted["python"])
    make_controller("c", pipe, emitted, {})  # compile (and cache) the shared library now

    runs: list[tuple[Row, str, str]] = []
    for name, exp in experiments.items():
        runs.append((Row(f"experiment {name}", "emitted Python", exp.settle + exp.duration,
                         TARGET_EXPERIMENT_S), name, "python"))
    y = experiments["y"]
    for kind, label in (("reference", "ReferenceController"), ("c", "emitted C (ctypes)")):
        runs.append((Row("experiment y", label, y.settle + y.duration, TARGET_EXPERIMENT_S),
                     "y", kind))
    samples = 0
    for _ in range(repeat):
        for row, name, kind in runs:
            exp = experiments[name]
            ctl = TimedController(make_controller(kind, pipe, emitted, exp.gain_overrides))
            start = time.perf_counter()
            result = run_experiment(pipe.model, ctl, exp)
            row.wall.append(time.perf_counter() - start)
            row.in_controller.append(ctl.seconds)
            row.plant_build.append(float(result.info.get("plant_build_seconds", float("nan"))))
            if name == "y":
                samples = ctl.calls
    return [row for row, _, _ in runs], samples


# ---- reproduce --------------------------------------------------------------------------------


def run_reproduce(out: Path, cache: Path) -> tuple[float, dict[str, float]]:
    """One ``modelgen reproduce`` in a subprocess: wall time [s] and the stage times it
    prints."""
    env = {**os.environ, "MODELGEN_CACHE_DIR": str(cache), "MPLBACKEND": "Agg"}
    cmd = [sys.executable, "-m", "modelgen.cli", "reproduce", "--out", str(out)]
    start = time.perf_counter()
    result = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=out.parent,
                            check=False)
    seconds = time.perf_counter() - start
    if result.returncode != 0:
        raise SystemExit(f"modelgen reproduce failed ({result.returncode}):\n"
                         f"{result.stdout[-2000:]}\n{result.stderr[-4000:]}")
    stages = {}
    for line in result.stdout.splitlines():
        match = STAGE_LINE.match(line)
        if match:
            stages[match.group(1)] = float(match.group(2))
    return seconds, stages


def reproduce_rows(repeat: int, work: Path) -> tuple[list[Row], dict[str, dict[str, list]]]:
    cold = Row("`modelgen reproduce` cold (empty cache)", "emitted Python", None,
               TARGET_REPRODUCE_COLD_S)
    warm = Row("`modelgen reproduce` warm (same cache)", "emitted Python", None, None)
    stages: dict[str, dict[str, list]] = {"cold": {}, "warm": {}}
    for r in range(repeat):
        cache = work / f"cache-{r}"
        cache.mkdir()
        for row, kind in ((cold, "cold"), (warm, "warm")):
            seconds, parts = run_reproduce(work / f"out-{kind}-{r}", cache)
            row.wall.append(seconds)
            for label, value in parts.items():
                stages[kind].setdefault(label, []).append(value)
    return [cold, warm], stages


# ---- report -----------------------------------------------------------------------------------


def _med(values: Sequence[float]) -> str:
    return f"{statistics.median(values):.2f}" if values else "-"


def table(rows: list[Row]) -> str:
    out = ["| run | controller in the loop | simulated [s] | wall [s] (median) | min - max | "
           "in controller [s] | plant build [s] | target | met |",
           "|---|---|--:|--:|--:|--:|--:|--:|:-:|"]
    for r in rows:
        target = f"<= {r.target:g} s" if r.target is not None else "-"
        met = "-" if r.target is None else ("yes" if r.median <= r.target else "**no**")
        simulated = f"{r.simulated:g}" if r.simulated is not None else "-"
        out.append(f"| {r.what} | {r.controller} | {simulated} | {r.median:.2f} | "
                   f"{min(r.wall):.2f} - {max(r.wall):.2f} | {_med(r.in_controller)} | "
                   f"{_med(r.plant_build)} | {target} | {met} |")
    return "\n".join(out)


def machine_info() -> str:
    lines = [f"- python {platform.python_version()}, {platform.system()} {platform.machine()}, "
             f"nproc {nproc()}",
             f"- {versions('casadi', 'sympy', 'numpy', 'scipy')}"]
    load = load_average()
    if load is not None:
        lines.append(f"- load average at start (1, 5, 15 min): {load}")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    parser.add_argument("--repeat", type=int, default=3,
                        help="runs per experiment row (median), default 3")
    parser.add_argument("--reproduce-repeat", type=int, default=2,
                        help="cold/warm pairs of `modelgen reproduce` (median), default 2")
    parser.add_argument("--no-reproduce", action="store_true",
                        help="skip the `modelgen reproduce` rows")
    args = parser.parse_args(argv)
    if args.repeat < 1 or args.reproduce_repeat < 1:
        parser.error("--repeat and --reproduce-repeat must be >= 1")

    info = machine_info()
    with tempfile.TemporaryDirectory(prefix="modelgen-simbench-") as tmp:
        work = Path(tmp)
        rows, samples = run_experiments(args.repeat, work / "experiments")
        stages: dict[str, dict[str, list]] = {}
        if not args.no_reproduce:
            more, stages = reproduce_rows(args.reproduce_repeat, work)
            rows += more

    print("## ADAM experiments and `modelgen reproduce`: wall time\n")
    print(info)
    how = f"- experiments: median of {args.repeat}"
    if not args.no_reproduce:
        how += (f"; reproduce: median of {args.reproduce_repeat} cold/warm pairs (`python -m "
                "modelgen.cli reproduce --out TMP`, `MODELGEN_CACHE_DIR` a fresh folder per pair)")
    print(how + "\n")
    print(table(rows))
    print(f"\nExperiment y: {samples} controller samples per run (period 0.01 s).")
    for kind, parts in stages.items():
        if parts:
            print(f"\n`reproduce` {kind}, stage times it prints (median, s): "
                  + "; ".join(f"{label} {_med(v)}" for label, v in parts.items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
