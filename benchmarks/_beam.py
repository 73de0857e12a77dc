"""The beam-field plants for ``benchmarks/simulate.py --beam``: ADAM's three experiments with
the controller made from ``arms/adam.yaml`` (emitted Python, as ``reproduce`` runs it) against
the precise plant of ``arms/adam-plant.yaml`` in 4 and 5 elements a link, all node
coordinates (43 and 53) and reduced to ``modes: 2`` (17), the compiled plant built before
timing. Per plant and experiment: wall time, the integrator's steps per sample, and the
largest relative difference of the figures of merit (those both plants have: the named
coordinates') of the reduced plant against the full one with the same elements."""

from __future__ import annotations

import math
import statistics
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml
from _common import ARM_FILE, EXPERIMENTS_FILE

#: The experiments (those ``reproduce`` runs against the plant: no sensors in the loop).
EXPERIMENTS = ("y", "z", "z-suppressed")
#: (label, elements a link, modes or None for every node)
PLANTS = (("4 elements, all nodes", 4, None), ("4 elements, modes: 2", 4, 2),
          ("5 elements, all nodes", 5, None), ("5 elements, modes: 2 (adam-plant.yaml)", 5, 2))


@dataclass
class BeamRow:
    plant: str
    elements: int
    modes: int | None
    coordinates: int
    experiment: str
    wall: list[float] = field(default_factory=list)
    cpu: list[float] = field(default_factory=list)
    steps: float = 0.0
    merits: dict[str, float] = field(default_factory=dict)


def _plant_arm(elements: int, modes: int | None) -> Any:
    import modelgen

    data = yaml.safe_load((ARM_FILE.parent / "adam-plant.yaml").read_text())
    for element in data["chain"]:
        if element.get("type") == "elastic_link":
            element["elements"] = elements
            element.pop("modes", None)
            if modes is not None:
                element["modes"] = modes
    return modelgen.arm_from_dict(data)


def beam_rows(repeat: int, work: Path) -> list[BeamRow]:
    """Every plant x experiment, ``repeat`` times (interleaved)."""
    from modelgen.emit import Target, emit
    from modelgen.model.derive import derive
    from modelgen.pipeline import build_pipeline
    from modelgen.sim.controllers import make_controller
    from modelgen.sim.experiment_file import load_experiments
    from modelgen.sim.experiments import run_experiment
    from modelgen.sim.merit import figures_of_merit
    from modelgen.sim.plant import Plant
    from modelgen.sim.plant_model import MappedController, sensor_map

    pipe = build_pipeline(ARM_FILE)
    emitted = {"python": work / "beam" / "python"}
    emit(pipe.law, Target.PYTHON, emitted["python"])
    free = pipe.decomposition.free_deflections
    experiments = {name: exp for name, exp in load_experiments(EXPERIMENTS_FILE).items()
                   if name in EXPERIMENTS}
    runs = []
    for label, elements, modes in PLANTS:
        arm = _plant_arm(elements, modes)
        model, sensors = derive(arm), sensor_map(pipe.arm, arm)
        for name, exp in experiments.items():
            plant = Plant(model, exp.wall, exp.drive, period=exp.period,
                          output_substeps=exp.output_substeps, compiled=True)
            runs.append((BeamRow(label, elements, modes, model.n, name), exp, model, sensors,
                         plant))
    for _ in range(repeat):
        for row, exp, model, sensors, plant in runs:
            ctl = MappedController(make_controller("python", pipe, emitted,
                                                   exp.resolved_gains(free)), sensors)
            before = plant.step_statistics()
            start, cpu = time.perf_counter(), time.process_time()
            result = run_experiment(model, ctl, exp, plant=plant)
            row.wall.append(time.perf_counter() - start)
            row.cpu.append(time.process_time() - cpu)
            after = plant.step_statistics()
            row.steps = (after["steps"] - before["steps"]) / max(
                after["samples"] - before["samples"], 1.0)
            row.merits = figures_of_merit(result, name=row.experiment,
                                          **exp.merit_arguments()).as_dict()
    return [row for row, *_ in runs]


def _difference(a: float, b: float, floor: float = 1e-9) -> float:
    """|a - b| / max(|a|, |b|), or |a - b| when both are below ``floor``."""
    if a == b:
        return 0.0
    if not (math.isfinite(a) and math.isfinite(b)):
        return math.inf
    scale = max(abs(a), abs(b))
    return abs(a - b) / scale if scale >= floor else abs(a - b)


def _worst(reduced: dict[str, float], full: dict[str, float]) -> tuple[float, str]:
    worst = (0.0, "-")
    for key in sorted(reduced.keys() & full.keys()):
        d = _difference(reduced[key], full[key])
        if d > worst[0]:
            worst = (d, key)
    return worst


def beam_table(rows: list[BeamRow]) -> str:
    """The plants' rows, each experiment's and the three together, with the ratio and the
    figures' largest difference against the full plant with the same elements."""
    full = {(r.elements, r.experiment): r for r in rows if r.modes is None}
    out = ["| plant | coordinates | experiment | wall [s] (median) | CPU [s] | steps per "
           "sample | speed-up vs all nodes (CPU) | largest rel. diff. of the figures vs all "
           "nodes |", "|---|--:|---|--:|--:|--:|--:|---|"]
    totals: dict[str, list[float]] = {}
    for r in rows:
        base = full[(r.elements, r.experiment)]
        median, cpu = statistics.median(r.wall), statistics.median(r.cpu)
        base_cpu = statistics.median(base.cpu)
        total = totals.setdefault(r.plant, [0.0, 0.0, 0.0])
        total[0] += median
        total[1] += cpu
        total[2] += base_cpu
        diff = "-" if r is base else "{:.1e} ({})".format(*_worst(r.merits, base.merits))
        out.append(f"| {r.plant} | {r.coordinates} | {r.experiment} | {median:.2f} | "
                   f"{cpu:.2f} | {r.steps:.1f} | {base_cpu / cpu:.1f}x | {diff} |")
    for plant, (wall, cpu, base_cpu) in totals.items():
        out.append(f"| {plant} | | **all three** | **{wall:.2f}** | **{cpu:.2f}** | | "
                   f"{base_cpu / cpu:.1f}x | |")
    return "\n".join(out)
