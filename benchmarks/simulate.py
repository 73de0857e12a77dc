"""Wall time of ADAM's closed-loop experiments with the plant before the compiled plant, the
interpreted plant (CVODES) and the compiled plant (Radau IIA in C), and of ``modelgen
reproduce``, cold and warm.

Run from anywhere (with modelgen installed, e.g. ``pip install -e .``)::

    python benchmarks/simulate.py [--repeat N] [--reproduce-repeat R] [--no-reproduce]
                                  [--profile] [--beam] [--beam-only]

It prints, from one run, Markdown tables of medians over N repeats (default 3), the runs
interleaved:

* **plants**: each experiment of ``arms/adam-experiments.yaml`` (y, z, z-suppressed), as
  ``reproduce`` runs it (``run_experiment(model, controller, experiment, plant=...)``, the
  controller with the experiment's gain overrides), with three plants:

  - *before*: the plant as it was before the compiled plant (kept below as
    :class:`PlantBefore`: the wall's and drive's numbers baked into the SX expressions, the
    mass matrix inverted by CasADi's symbolic QR, the Jacobian by CasADi's automatic
    differentiation, everything evaluated by CasADi's virtual machine and called through the
    ordinary Function call);
  - *interpreted*: today's fallback (``Plant(..., compiled=False)``: CasADi's ``cvodes`` on
    the parametric right-hand side);
  - *compiled*: ``Plant(..., compiled=True)``, the right-hand side, its Jacobian and the
    Radau IIA integrator in one C library (one ctypes call per sample), compiled before
    timing;

  each with the emitted Python controller (what ``reproduce`` uses) and the emitted C
  controller through ctypes. The wall time covers all of ``run_experiment``: the initial
  posture, the settle phase (z and z-suppressed settle 3 s before their 3 s) and the run;
  building the plant is not in it (it is built once before the repeats and shown separately).
  CPU time (``time.process_time``) is shown beside it: on a loaded machine it is the steadier
  of the two. The ratio is the *before* plant's median over the row's, same controller;
* **step statistics** of the compiled integrator per sample (steps tried, accepted,
  rejected, right-hand sides, Jacobians, factorisations, Newton iterations);
* **figures of merit** of every experiment with each plant (emitted Python controller) side by
  side and the largest relative difference against *before* (values below 1e-12 in magnitude
  in both runs compared absolutely), and a *reference*: the interpreted plant at tolerances
  100 times tighter (rtol 1e-9, atol 1e-12; run once, not timed), to show which of two plants
  that differ is the nearer to the converged figures;
* with ``--profile``: where the time of experiment z with the compiled plant goes (cProfile);
* ``python -m modelgen.cli reproduce --out TMP`` in a subprocess (interpreter start-up and
  imports included), cold with a fresh empty ``MODELGEN_CACHE_DIR`` (derivation, C compilation
  and everything else from scratch), then warm with the same cache into a fresh output
  folder; median of R cold/warm pairs (default 2), and the stage times ``reproduce`` prints;
* with ``--beam`` (``--beam-only``: nothing else): the experiments against ADAM's beam-field
  plants, all node coordinates and reduced to ``modes: 2`` (:mod:`_beam`).

The derivation for the experiments uses the normal modelgen cache (built if missing; not timed).
"""

from __future__ import annotations

import argparse
import cProfile
import io
import math
import os
import platform
import pstats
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

import casadi as ca
import numpy as np
from _beam import beam_rows, beam_table
from _common import ARM_FILE, EXPERIMENTS_FILE, load_average, nproc, versions

from modelgen.sim.drive import Drive, DriveKind
from modelgen.sim.plant import Plant
from modelgen.sim.plant_library import DEFAULT_ATOL, DEFAULT_RTOL, STATISTICS
from modelgen.sim.wall import Wall

TARGET_RATIO = 10.0
TARGET_Z_S = 0.3
TARGET_REPRODUCE_COLD_S = 60.0
STAGE_LINE = re.compile(r"^  (\S.*?)\s+(\d+\.\d+) s$")
PLANTS = ("before", "interpreted", "compiled")
#: The reference plant's tolerances (the interpreted plant, 100 times tighter).
REFERENCE_RTOL, REFERENCE_ATOL = 1e-9, 1e-12
CONTROLLERS = {"python": "emitted Python", "c": "emitted C (ctypes)"}


# ---- the plant before the compiled plant (the baseline) ----------------------------------------


def _wall_terms_before(wall: Wall | None, p: Any, v: Any) -> tuple[Any, Any]:
    """The contact force and f_n with the wall's numbers as constants (the baseline's law)."""
    if wall is None or wall.stiffness == 0.0:
        return ca.SX.zeros(3), ca.SX(0)
    n = ca.DM(list(wall.normal))
    fn = wall.stiffness * ca.fmax(ca.dot(n, p) - wall.offset, 0)
    force = -fn * n
    if wall.friction > 0:
        vt = v - n * ca.dot(n, v)
        speed = ca.sqrt(ca.fmax(ca.dot(vt, vt), wall.friction_band ** 2))
        force = force - wall.friction * fn * vt / speed
    return force, fn


class PlantBefore:
    """The plant as it was before the compiled plant, for the baseline rows: the same
    interface as :class:`modelgen.sim.plant.Plant` as far as ``simulate`` uses it."""

    compiled = False

    def __init__(self, model: Any, wall: Wall | None, drive: Drive, *, period: float,
                 output_substeps: int = 1, rtol: float = DEFAULT_RTOL,
                 atol: float = DEFAULT_ATOL):
        start = time.perf_counter()
        self.model, self.wall, self.drive = model, wall, drive
        self.period, self.rtol, self.atol = float(period), rtol, atol
        self.output_substeps = output_substeps
        n, nj = model.n, model.n_joints
        self.n, self.nj = n, nj
        f = model.functions
        u = ca.SX.sym("theta_dot_com", nj)
        ideal = drive.kind is DriveKind.IDEAL
        if ideal:
            theta, e, ed = ca.SX.sym("theta", nj), ca.SX.sym("e", n - nj), ca.SX.sym("ed", n - nj)
            q, qd, x = ca.vertcat(theta, e), ca.vertcat(u, ed), ca.vertcat(theta, e, ed)
        else:
            q, qd = ca.SX.sym("q", n), ca.SX.sym("qd", n)
            x = ca.vertcat(q, qd)
        M, p, J = (f["mass_matrix"](q), f["end_effector_position"](q),
                   f["end_effector_jacobian"](q))
        force, _ = _wall_terms_before(wall, p, ca.mtimes(J, qd))
        r = ca.mtimes(J.T, force) - f["bias_vector"](q, qd) - f["gravity_vector"](q) \
            - f["elastic_force"](q)
        if ideal:
            ode = ca.vertcat(u, ed, ca.solve(M[nj:, nj:], r[nj:]))
        else:
            gains = drive.gain_vector(model)
            tau = ca.vertcat(ca.DM(gains) * (u - qd[:nj]), ca.SX.zeros(n - nj))
            ode = ca.vertcat(qd, ca.solve(M, tau + r))
        grid = [self.period * (k + 1) / output_substeps for k in range(output_substeps)]
        self._integrator = ca.integrator("plant", "cvodes", {"x": x, "p": u, "ode": ode}, 0.0,
                                         grid, {"abstol": atol, "reltol": rtol,
                                                "max_num_steps": 100000})
        self._sense = ca.Function("sense", [q], [p, _wall_terms_before(wall, p,
                                                                       ca.SX.zeros(3))[1]])
        self.build_seconds = time.perf_counter() - start

    def sense(self, q: np.ndarray) -> tuple[np.ndarray, float]:
        p, fn = self._sense(q)
        return np.asarray(p, dtype=float).reshape(-1), float(fn)

    def sense_many(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        sensed = [self.sense(row) for row in q]
        return np.array([s[0] for s in sensed]), np.array([s[1] for s in sensed])

    def advance(self, q: np.ndarray, qd: np.ndarray, u: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray]:
        n, nj = self.n, self.nj
        ideal = self.drive.kind is DriveKind.IDEAL
        x0 = np.concatenate([q, qd[nj:]]) if ideal else np.concatenate([q, qd])
        xs = np.asarray(self._integrator(x0=x0, p=u)["xf"], dtype=float).T
        pairs = [(x[:n], np.concatenate([u, x[n:]]) if ideal else x[n:]) for x in xs]
        return np.array([a for a, _ in pairs]), np.array([b for _, b in pairs])

    def command_jump(self, q: np.ndarray, qd: np.ndarray, u: np.ndarray) -> np.ndarray:
        M = self.model.mass_matrix(q)
        nj = self.nj
        out = qd.copy()
        out[:nj] = u
        out[nj:] = qd[nj:] - np.linalg.solve(M[nj:, nj:], M[nj:, :nj] @ (u - qd[:nj]))
        return out


# ---- the plant rows ---------------------------------------------------------------------------


@dataclass
class Row:
    """One line of the plant table: wall and CPU times [s] per repeat."""

    experiment: str
    plant: str
    controller: str
    simulated: float
    build: float = math.nan
    wall: list[float] = field(default_factory=list)
    cpu: list[float] = field(default_factory=list)
    in_controller: list[float] = field(default_factory=list)
    merits: dict[str, float] = field(default_factory=dict)
    steps: dict[str, float] = field(default_factory=dict)  # per sample, the compiled plant

    @property
    def median(self) -> float:
        return statistics.median(self.wall)


class TimedController:
    """Wraps a controller of the simulator protocol and adds up the time of its steps."""

    def __init__(self, inner: Any):
        self.inner = inner
        self.seconds = 0.0

    def reset(self, theta: Any = None, e: Any = None) -> None:
        self.inner.reset(theta, e)

    def step(self, t: float, theta: Any, e: Any, f_n: float, p_d: Any, f_d: float) -> np.ndarray:
        start = time.perf_counter()
        try:
            return self.inner.step(t, theta, e, f_n, p_d, f_d)
        finally:
            self.seconds += time.perf_counter() - start


def _plant(kind: str, model: Any, exp: Any) -> Any:
    args = (model, exp.wall, exp.drive)
    kw = {"period": exp.period, "output_substeps": exp.output_substeps}
    if kind == "before":
        return PlantBefore(*args, **kw)
    if kind == "reference":
        return Plant(*args, **kw, compiled=False, rtol=REFERENCE_RTOL, atol=REFERENCE_ATOL)
    return Plant(*args, **kw, compiled=kind == "compiled")


def _counts(plant: Any) -> dict[str, float]:
    return plant.step_statistics() if isinstance(plant, Plant) else {}


def run_plants(repeat: int, work: Path) -> tuple[list[Row], Any]:
    """The plant rows (every experiment x plant x controller) and the pipeline."""
    from modelgen.emit import Target, emit
    from modelgen.pipeline import build_pipeline
    from modelgen.sim.controllers import make_controller
    from modelgen.sim.experiment_file import load_experiments
    from modelgen.sim.experiments import run_experiment
    from modelgen.sim.merit import figures_of_merit

    pipe = build_pipeline(ARM_FILE)
    experiments = load_experiments(EXPERIMENTS_FILE)
    emitted = {"c": work / "generated" / "c", "python": work / "generated" / "python"}
    emit(pipe.law, Target.C, emitted["c"])
    emit(pipe.law, Target.PYTHON, emitted["python"])
    make_controller("c", pipe, emitted, {})  # compile (and cache) the controller now
    runs = []
    for name, exp in experiments.items():
        for kind in PLANTS:
            plant = _plant(kind, pipe.model, exp)  # compiled plants are built (cached) here
            for ctl in CONTROLLERS:
                row = Row(name, kind, ctl, exp.settle + exp.duration, plant.build_seconds)
                runs.append((row, exp, plant))
    for _ in range(repeat):
        for row, exp, plant in runs:
            ctl = TimedController(make_controller(row.controller, pipe, emitted,
                                                  exp.gain_overrides))
            counts = _counts(plant)
            start, cpu = time.perf_counter(), time.process_time()
            result = run_experiment(pipe.model, ctl, exp, plant=plant)
            row.wall.append(time.perf_counter() - start)
            row.cpu.append(time.process_time() - cpu)
            row.in_controller.append(ctl.seconds)
            row.merits = figures_of_merit(result, name=row.experiment).as_dict()
            after = _counts(plant)
            samples = after.get("samples", 0.0) - counts.get("samples", 0.0)
            if samples and row.plant == "compiled":
                row.steps = {k: (after[k] - counts[k]) / samples for k in STATISTICS}
    rows = [row for row, _, _ in runs]
    for name, exp in experiments.items():  # the reference figures of merit, once, untimed
        ctl = make_controller("python", pipe, emitted, exp.gain_overrides)
        result = run_experiment(pipe.model, ctl, exp, plant=_plant("reference", pipe.model, exp))
        rows.append(Row(name, "reference", "python", exp.settle + exp.duration,
                        merits=figures_of_merit(result, name=name).as_dict()))
    return rows, pipe


def relative_difference(a: float, b: float, floor: float = 1e-12) -> float:
    """|a - b| / max(|a|, |b|), or |a - b| when both are below ``floor``; 0 for equal
    infinities."""
    if a == b:
        return 0.0
    if not (math.isfinite(a) and math.isfinite(b)):
        return math.inf
    scale = max(abs(a), abs(b))
    return abs(a - b) / scale if scale >= floor else abs(a - b)


def _med(values: Sequence[float], digits: int = 3) -> str:
    return f"{statistics.median(values):.{digits}f}" if values else "-"


def plant_table(rows: list[Row]) -> str:
    base = {(r.experiment, r.controller): r for r in rows if r.plant == "before"}
    rows = [r for r in rows if r.wall]
    out = ["| experiment | simulated [s] | plant | controller | wall [s] (median) | min - max | "
           "CPU [s] | in controller [s] | plant build [s] | wall ratio | CPU ratio |",
           "|---|--:|---|---|--:|--:|--:|--:|--:|--:|--:|"]
    for r in rows:
        b = base[(r.experiment, r.controller)]
        ratio = b.median / r.median
        cpu_ratio = statistics.median(b.cpu) / statistics.median(r.cpu)
        out.append(f"| {r.experiment} | {r.simulated:g} | {r.plant} | "
                   f"{CONTROLLERS[r.controller]} | {r.median:.3f} | {min(r.wall):.3f} - "
                   f"{max(r.wall):.3f} | {_med(r.cpu)} | {_med(r.in_controller)} | "
                   f"{r.build:.3f} | {ratio:.1f}x | {cpu_ratio:.1f}x |")
    return "\n".join(out)


def targets(rows: list[Row]) -> str:
    """The issue's targets against the measured rows."""
    lines = []
    for ctl, label in CONTROLLERS.items():
        by = {(r.experiment, r.plant): r for r in rows if r.controller == ctl}
        ratios = [by[(e, "before")].median / by[(e, "compiled")].median
                  for e in dict.fromkeys(r.experiment for r in rows)]
        z = by[("z", "compiled")].median
        lines.append(f"- {label}: compiled against before {min(ratios):.1f}x - "
                     f"{max(ratios):.1f}x (target >= {TARGET_RATIO:g}x: "
                     f"{'met' if min(ratios) >= TARGET_RATIO else '**not met**'}); experiment "
                     f"z {z:.3f} s (target < {TARGET_Z_S:g} s: "
                     f"{'met' if z < TARGET_Z_S else '**not met**'})")
    return "\n".join(lines)


def step_table(rows: list[Row]) -> str:
    """The compiled integrator's counts per sample, from the last run of each experiment with
    the emitted Python controller."""
    out = ["| experiment | " + " | ".join(k.replace("_", " ") for k in STATISTICS) + " |",
           "|---|" + "--:|" * len(STATISTICS)]
    for r in rows:
        if r.plant == "compiled" and r.controller == "python" and r.steps:
            out.append(f"| {r.experiment} | "
                       + " | ".join(f"{r.steps[k]:.2f}" for k in STATISTICS) + " |")
    return "\n".join(out)


def merit_table(rows: list[Row]) -> tuple[str, dict[str, tuple[float, str]]]:
    """Figures of merit side by side (emitted Python controller); returns the table and, for
    ``compiled`` (against before) and for ``before`` and ``compiled`` against the reference,
    the largest relative difference and where it is."""
    by = {(r.experiment, r.plant): r.merits for r in rows if r.controller == "python"}
    out = ["| experiment | figure of merit | before | interpreted | compiled | reference | "
           "rel. diff. interpreted | rel. diff. compiled | before vs ref. | compiled vs ref. |",
           "|---|---|--:|--:|--:|--:|--:|--:|--:|--:|"]
    worst = {"compiled": (0.0, "-"), "before vs ref.": (0.0, "-"),
             "compiled vs ref.": (0.0, "-")}

    def note(label: str, value: float, where: str) -> None:
        if value > worst[label][0]:
            worst[label] = (value, where)

    for experiment in dict.fromkeys(r.experiment for r in rows):
        before = by[(experiment, "before")]
        for key, value in before.items():
            a, b = by[(experiment, "interpreted")][key], by[(experiment, "compiled")][key]
            ref = by[(experiment, "reference")][key]
            da, db = relative_difference(a, value), relative_difference(b, value)
            d_before, d_compiled = relative_difference(value, ref), relative_difference(b, ref)
            where = f"{experiment} {key}"
            note("compiled", db, where)
            note("before vs ref.", d_before, where)
            note("compiled vs ref.", d_compiled, where)
            out.append(f"| {experiment} | {key} | {value:.6g} | {a:.6g} | {b:.6g} | {ref:.6g} "
                       f"| {da:.1e} | {db:.1e} | {d_before:.1e} | {d_compiled:.1e} |")
    return "\n".join(out), worst


def profile_z(pipe: Any, work: Path) -> str:
    """cProfile of experiment z with the compiled plant and the emitted Python controller."""
    from modelgen.sim.controllers import make_controller
    from modelgen.sim.experiment_file import load_experiments
    from modelgen.sim.experiments import run_experiment

    exp = load_experiments(EXPERIMENTS_FILE)["z"]
    emitted = {"python": work / "generated" / "python"}
    plant = _plant("compiled", pipe.model, exp)
    ctl = make_controller("python", pipe, emitted, exp.gain_overrides)
    profiler = cProfile.Profile()
    profiler.runcall(run_experiment, pipe.model, ctl, exp, plant=plant)
    text = io.StringIO()
    pstats.Stats(profiler, stream=text).sort_stats("tottime").print_stats(12)
    lines = [line for line in text.getvalue().splitlines() if line.strip()]
    start = next(i for i, line in enumerate(lines) if "ncalls" in line)
    return "\n".join(["```", *lines[start - 1:start + 13], "```"])


# ---- reproduce --------------------------------------------------------------------------------


def run_reproduce(out: Path, cache: Path) -> tuple[float, dict[str, float]]:
    """One ``modelgen reproduce`` in a subprocess: wall time [s] and the stage times it
    prints."""
    env = {**os.environ, "MODELGEN_CACHE_DIR": str(cache), "MPLBACKEND": "Agg"}
    cmd = [sys.executable, "-m", "modelgen.cli", "reproduce", "--out", str(out),
           "--no-plant-check"]   # the lumped runs, as the earlier rows (the check: README)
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


def reproduce_rows(repeat: int, work: Path) -> tuple[dict[str, list[float]],
                                                     dict[str, dict[str, list]]]:
    walls: dict[str, list[float]] = {"cold": [], "warm": []}
    stages: dict[str, dict[str, list]] = {"cold": {}, "warm": {}}
    for r in range(repeat):
        cache = work / f"cache-{r}"
        cache.mkdir()
        for kind in ("cold", "warm"):
            seconds, parts = run_reproduce(work / f"out-{kind}-{r}", cache)
            walls[kind].append(seconds)
            for label, value in parts.items():
                stages[kind].setdefault(label, []).append(value)
    return walls, stages


# ---- report -----------------------------------------------------------------------------------


def reproduce_table(walls: dict[str, list[float]], stages: dict[str, dict[str, list]]) -> str:
    """The cold and warm ``reproduce`` rows and the stage times it printed (medians)."""
    out = ["| run | wall [s] (median) | min - max | target | met |", "|---|--:|--:|--:|:-:|"]
    for kind, label in (("cold", "cold (empty cache)"), ("warm", "warm (same cache)")):
        values = walls[kind]
        median = statistics.median(values)
        if kind == "cold":
            target = f"<= {TARGET_REPRODUCE_COLD_S:g} s"
            met = "yes" if median <= TARGET_REPRODUCE_COLD_S else "**no**"
        else:
            target, met = "-", "-"
        out.append(f"| `modelgen reproduce` {label} | {median:.2f} | {min(values):.2f} - "
                   f"{max(values):.2f} | {target} | {met} |")
    for kind, parts in stages.items():
        if parts:
            out.append(f"\n`reproduce` {kind}, stage times it prints (median, s): "
                       + "; ".join(f"{label} {_med(v, 2)}" for label, v in parts.items()))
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
                        help="runs per plant row (median), default 3")
    parser.add_argument("--reproduce-repeat", type=int, default=2,
                        help="cold/warm pairs of `modelgen reproduce` (median), default 2")
    parser.add_argument("--no-reproduce", action="store_true",
                        help="skip the `modelgen reproduce` rows")
    parser.add_argument("--profile", action="store_true",
                        help="profile experiment z with the compiled plant (cProfile)")
    parser.add_argument("--beam", action="store_true",
                        help="add the beam-field plants (all nodes against modes: 2)")
    parser.add_argument("--beam-only", action="store_true",
                        help="only the beam-field plants")
    args = parser.parse_args(argv)
    if args.beam_only:
        with tempfile.TemporaryDirectory(prefix="modelgen-simbench-") as tmp:
            rows = beam_rows(args.repeat, Path(tmp))
        print("## ADAM's experiments against the beam-field plants\n")
        print(machine_info())
        print(f"- median of {args.repeat} runs per row, the rows interleaved\n")
        print(beam_table(rows))
        return 0
    if args.repeat < 1 or args.reproduce_repeat < 1:
        parser.error("--repeat and --reproduce-repeat must be >= 1")

    info = machine_info()
    with tempfile.TemporaryDirectory(prefix="modelgen-simbench-") as tmp:
        work = Path(tmp)
        rows, pipe = run_plants(args.repeat, work / "experiments")
        profile = profile_z(pipe, work / "experiments") if args.profile else ""
        walls: dict[str, list[float]] = {}
        stages: dict[str, dict[str, list]] = {}
        if not args.no_reproduce:
            walls, stages = reproduce_rows(args.reproduce_repeat, work)
        beam = beam_table(beam_rows(args.repeat, work)) if args.beam else ""

    print("## ADAM experiments: the plant before, interpreted and compiled\n")
    print(info)
    print(f"- median of {args.repeat} runs per row, the rows interleaved; ratios against the "
          "plant before, same controller\n")
    print(plant_table(rows))
    print("\nTargets (issue 14):\n")
    print(targets(rows))
    print("\n## The compiled integrator per sample (emitted Python controller)\n")
    print(step_table(rows))
    merits, worst = merit_table(rows)
    print("\n## Figures of merit (emitted Python controller)\n")
    print(f"reference: the interpreted plant at rtol {REFERENCE_RTOL:g}, atol "
          f"{REFERENCE_ATOL:g} (the others at rtol {DEFAULT_RTOL:g}, atol {DEFAULT_ATOL:g})\n")
    print(merits)
    value, where = worst["compiled"]
    print(f"\nLargest relative difference, compiled against before: {value:.1e} ({where}; "
          f"target <= 1e-4: {'met' if value <= 1e-4 else '**not met**'})")
    for label in ("before vs ref.", "compiled vs ref."):
        value, where = worst[label]
        print(f"Largest relative difference, {label.replace(' vs ref.', '')} against the "
              f"reference: {value:.1e} ({where})")
    if profile:
        print("\n## Experiment z, compiled plant, emitted Python controller: cProfile "
              "(by own time)\n")
        print(profile)
    if beam:
        print("\n## ADAM's experiments against the beam-field plants\n")
        print(beam)
    if walls:
        print(f"\n## `modelgen reproduce` (median of {args.reproduce_repeat} cold/warm pairs, "
              "`MODELGEN_CACHE_DIR` a fresh folder per pair)\n")
        print(reproduce_table(walls, stages))
    return 0


if __name__ == "__main__":
    sys.exit(main())
