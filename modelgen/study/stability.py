"""The linear stability verdict of the sampled loop against the simulated one, cell by cell.

For each gain setting (e.g. ``K_v`` and ``period``) :func:`compare_cell` linearizes the loop
about its fixed point (:func:`modelgen.sim.linearize.linearize_experiment`) and runs the same
experiment through the nonlinear plant with the reference controller, classified by the
classifier every run gets (:func:`modelgen.sim.verdict.classify`: ``stable``, ``not
settled``, ``contact lost``, ``diverged``, ``large deflection``; an integrator that gives up
counts as not stable). :func:`stability_grid` does it over a grid.
"""

from __future__ import annotations

import dataclasses
import itertools
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from ..control import ReferenceController
from ..errors import SimulationError
from ..pipeline import Pipeline
from ..sim.experiment_data import Experiment
from ..sim.experiments import run_experiment
from ..sim.linearization import Linearization
from ..sim.linearize import linearize_experiment
from ..sim.merit import figures_of_merit
from ..sim.simulate import SimulationResult
from ..sim.verdict import classify, deflection_bounds


@dataclass(frozen=True)
class CellComparison:
    """One cell: its ``overrides``, the linearization, the simulated ``status`` and its
    ``reason``, the run (None when the integrator gave up) and the seconds each took."""

    overrides: Mapping[str, Any]
    linear: Linearization
    status: str
    reason: str
    result: SimulationResult | None
    linear_seconds: float
    simulation_seconds: float

    @property
    def simulated_stable(self) -> bool:
        return self.status == "stable"

    @property
    def agree(self) -> bool:
        """Whether the linear verdict is the simulated one."""
        return self.linear.stable == self.simulated_stable


def compare_cell(pipe: Pipeline, experiment: Experiment, overrides: Mapping[str, Any]
                 ) -> CellComparison:
    """Linearize and simulate ``experiment`` with ``overrides`` (gains; ``period`` [s] sets
    the controller's and the experiment's period together)."""
    start = time.perf_counter()
    linear = linearize_experiment(pipe, experiment, overrides=overrides)
    linear_seconds = time.perf_counter() - start
    gains = {**experiment.resolved_gains(pipe.decomposition.free_deflections),
             **dict(overrides)}
    if "period" in gains:
        experiment = dataclasses.replace(experiment, period=float(gains["period"]))
    law = pipe.law.with_overrides(gains)
    start = time.perf_counter()
    try:
        result = run_experiment(pipe.model, ReferenceController(law), experiment)
    except SimulationError as exc:
        return CellComparison(dict(overrides), linear, "integrator failure", str(exc), None,
                              linear_seconds, time.perf_counter() - start)
    figures = figures_of_merit(result, name=experiment.name, **experiment.merit_arguments())
    verdict = classify(result, figures, bounds=deflection_bounds(pipe.arm))
    return CellComparison(dict(overrides), linear, verdict.status, verdict.reason, result,
                          linear_seconds, time.perf_counter() - start)


def stability_grid(pipe: Pipeline, experiment: Experiment, axes: Mapping[str, Sequence[float]]
                   ) -> list[CellComparison]:
    """:func:`compare_cell` over every combination of ``axes`` (key -> values)."""
    keys = list(axes)
    return [compare_cell(pipe, experiment, dict(zip(keys, values, strict=True)))
            for values in itertools.product(*(axes[k] for k in keys))]


def grid_table(cells: Sequence[CellComparison]) -> str:
    """The cells as text: overrides, spectral radius, linear and simulated verdicts."""
    lines = [f"{'cell':<28}{'radius':>10}  {'linear':<9}{'simulated':<20}{'agree':<6}"
             f"{'lin [s]':>8}{'sim [s]':>8}"]
    for c in cells:
        label = ", ".join(f"{k}={v:g}" for k, v in c.overrides.items())
        lines.append(f"{label:<28}{c.linear.spectral_radius:10.5f}  "
                     f"{'stable' if c.linear.stable else 'unstable':<9}{c.status:<20}"
                     f"{'yes' if c.agree else 'NO':<6}{c.linear_seconds:8.2f}"
                     f"{c.simulation_seconds:8.2f}")
    return "\n".join(lines)


__all__ = ["CellComparison", "compare_cell", "grid_table", "stability_grid"]
