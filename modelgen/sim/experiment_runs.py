"""The experiment runs of :func:`modelgen.sim.reproduce.reproduce` and ``modelgen simulate``:
the timed steps, the controller emitted (and checked), the experiments run on one derived arm
with their figures of merit, verdicts, CSV files, plots and settled forces, and the
convergence study (tolerances halved)."""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from ..emit import Target, emit
from ..errors import ModelgenError
from ..model.numeric import Model
from ..pipeline import Pipeline
from .controllers import check_c_against_python, make_controller
from .experiment_data import Experiment
from .experiment_file import ExperimentSet
from .experiments import run_experiment
from .merit import FiguresOfMerit, figures_of_merit
from .plant_library import DEFAULT_ATOL, DEFAULT_RTOL
from .plant_model import MappedController, SensorMap
from .report import coordinate_units, named_deflections, write_outputs
from .settled_force import SettledForce, static_settled_force
from .simulate import SimulationResult
from .verdict import Verdict, classify, deflection_bounds

#: Below these a figure of merit is compared absolutely: deflections [m], forces [N], times [s].
_FLOORS = {"rms": 1e-7, "peak": 1e-7, "f_n": 1e-3, "t10": 1e-2, "settled": 1e-7}


def merit_change(base: FiguresOfMerit, other: FiguresOfMerit) -> tuple[float, str]:
    """The largest relative change between two sets of figures of merit, and its name.

    A value is compared relative to its size, or to a floor (:data:`_FLOORS`) where it is
    smaller; deflections that the run does not excite (peak below the figures' floor) are
    left out, their decay time being undefined."""
    a, b = base.as_dict(), other.as_dict()
    quiet = {d.name for d in base.deflections if d.peak < base.floor}
    worst, where = 0.0, ""
    for key, value in a.items():
        if key.split("_")[0] in quiet or not math.isfinite(value):
            continue
        floor = next((f for k, f in _FLOORS.items() if k in key), 1e-7)
        change = abs(b[key] - value) / max(abs(value), floor)
        if change > worst:
            worst, where = change, key
    return worst, where


class Steps:
    """The timings of :func:`~modelgen.sim.reproduce.reproduce`'s steps, each reported through
    ``progress``."""

    def __init__(self, progress: Callable[[str], None]) -> None:
        self.progress = progress
        self.timings: dict[str, float] = {}
        self.t0 = self.start = time.perf_counter()

    def begin(self) -> None:
        self.t0 = time.perf_counter()

    def done(self, label: str) -> None:
        self.timings[label] = time.perf_counter() - self.t0
        self.progress(f"  {label:<32} {self.timings[label]:7.2f} s")


def emit_and_check(pipe: Pipeline, out: Path, controller: str, force: bool, steps: Steps, *,
                   check: bool = True) -> tuple[dict[str, Path], float | None]:
    """Emit the controller into ``out/generated``: with ``check``, both C and Python, the C
    compiled and compared with the Python (a failure is only reported, unless the C is the
    controller in the loop); without, only the language of ``controller`` (nothing for the
    reference implementation). An unchanged law's files come from the cache folder
    (:mod:`modelgen.emit.reuse`)."""
    emitted = {"c": out / "generated" / "c", "python": out / "generated" / "python"}
    languages = ("c", "python") if check else (() if controller == "reference"
                                                else (controller,))
    if not languages:
        return emitted, None
    steps.begin()
    steps.progress(f"  emitting the controller ({' and '.join(languages)}) ...")
    for lang in languages:
        emit(pipe.law, Target.C if lang == "c" else Target.PYTHON, emitted[lang], force=force,
             reuse=True)
    steps.done(f"emit {' and '.join(languages)}")
    if not check:
        return emitted, None
    steps.begin()
    steps.progress("  compiling the C and checking it against the Python on 200 inputs ...")
    try:
        difference = check_c_against_python(emitted, pipe)
    except ModelgenError as exc:
        if controller == "c":
            raise
        steps.progress(f"  C not checked: {exc}")
        return emitted, None
    steps.done("compile C, check against Python")
    steps.progress(f"  emitted C vs Python on 200 inputs: max relative difference "
                   f"{difference:.1e}")
    return emitted, difference


def convergence_changes(experiments: Mapping[str, Experiment], names: tuple[str, ...],
                        run: Callable[..., SimulationResult],
                        figures: Mapping[str, FiguresOfMerit],
                        progress: Callable[[str], None]) -> dict[str, tuple[float, str]]:
    """For each experiment, the largest change of its figures of merit (same windows) when
    the integrator tolerances are halved (see :func:`merit_change`)."""
    convergence: dict[str, tuple[float, str]] = {}
    for name in names:
        progress(f"  convergence: experiment {name} again with the integrator tolerances "
                 "halved ...")
        exp = experiments[name]
        finer = run(exp, rtol=DEFAULT_RTOL / 2, atol=DEFAULT_ATOL / 2)
        convergence[name] = merit_change(figures[name], figures_of_merit(
            finer, name=name, **exp.merit_arguments()))
    return convergence


def run_all(experiments: Mapping[str, Experiment], names: tuple[str, ...],
            run: Callable[..., SimulationResult], steps: Steps) -> dict[str, SimulationResult]:
    """Run the experiments ``names``, timing each."""
    results: dict[str, SimulationResult] = {}
    for name in names:
        exp = experiments[name]
        steps.begin()
        steps.progress(f"  experiment {name}: {exp.settle:g} s settling + {exp.duration:g} s "
                       "...")
        results[name] = run(exp)
        steps.done(f"experiment {name}")
    return results


def check_gains(pipe: Pipeline, experiments: Mapping[str, Experiment],
                names: Sequence[str]) -> None:
    """Check the gain overrides of the experiments ``names`` against the decomposition's free
    deflections: right after decomposing, before anything is emitted or simulated (the file's
    loader does not know the law). Raises :class:`~modelgen.errors.ExperimentError`."""
    for name in names:
        experiments[name].resolved_gains(pipe.decomposition.free_deflections)


@dataclass
class FieldRun:
    """The experiments of one derived arm: results, figures, plots, CSV files, settled
    forces, and ``run`` (an experiment with given tolerances, for the convergence study)."""

    results: dict[str, SimulationResult]
    figures: dict[str, FiguresOfMerit]
    plots: list[Path]
    csvs: list[Path]
    settled: dict[str, SettledForce]
    run: Callable[..., SimulationResult]
    verdicts: dict[str, Verdict]
    #: The deflections summaries and plots show (None: all).
    shown: tuple[str, ...] | None


@dataclass
class Runs:
    """What every arm's experiments share: the experiments, the names to run, the controller
    in the loop and the step reporter."""

    experiments: ExperimentSet
    names: tuple[str, ...]
    controller: str
    force: bool
    steps: Steps
    all_coordinates: bool = False

    def run(self, pipe: Pipeline, emitted: Mapping[str, Path], out: Path,
            plant: tuple[Model, SensorMap] | None = None) -> FieldRun:
        """Run the experiments on ``pipe`` with the emitted controller (on ``plant``, another
        model sensed through its map, when given; else on ``pipe``'s model); their figures
        of merit (each experiment's windows) and verdicts; write the CSV files and plots into
        ``out``; the settled forces against the plant's static equilibrium under the law."""
        steps, names = self.steps, self.names
        free = pipe.decomposition.free_deflections
        model = pipe.model if plant is None else plant[0]

        def run(exp: Experiment, **tolerances: float) -> SimulationResult:
            ctl = make_controller(self.controller, pipe, emitted, exp.resolved_gains(free))
            if exp.sensors is not None:
                from .sensed import SensedController

                ctl = SensedController(ctl, pipe.law.with_overrides(exp.resolved_gains(free)),
                                       exp.sensors, exp.name,
                                       emitted.get("python") if self.controller == "python"
                                       else None)
            if plant is not None:
                ctl = MappedController(ctl, plant[1])
            return run_experiment(model, ctl, exp, **tolerances)

        results = run_all(self.experiments, names, run, steps)
        steps.begin()
        steps.progress("  settled forces from the static equilibrium ...")
        static = {name: static_settled_force(pipe, self.experiments[name], plant)
                  for name in names}
        steps.progress("  figures of merit, verdicts, plots and CSV ...")
        units = coordinate_units(model.arm)
        bounds = deflection_bounds(model.arm)
        figures = {n: figures_of_merit(r, name=n, units=units,
                                       **self.experiments[n].merit_arguments())
                   for n, r in results.items()}
        verdicts = {n: classify(r, figures[n], bounds=bounds) for n, r in results.items()}
        named = named_deflections(model.arm)
        shown = None if self.all_coordinates or len(named) == len(model.deflection_names) \
            else named
        figures, plots, csvs = write_outputs(
            results, out, comparisons=self.experiments.comparisons, force=self.force,
            descriptions={n: self.experiments[n].description for n in names},
            predicted_forces={n: f for n, (f, _) in static.items()},
            units=units, figures=figures, verdicts=verdicts, shown=shown)
        settled = {name: SettledForce(figures[name].settled_force, *static[name])
                   for name in results}
        steps.done("settled forces, plots, CSV")
        return FieldRun(results, figures, plots, csvs, settled, run, verdicts, shown)


__all__ = ["FieldRun", "Runs", "Steps", "check_gains", "convergence_changes", "emit_and_check",
           "merit_change", "run_all"]
