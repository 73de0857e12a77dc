"""The paper end to end: derive, decompose, emit, compile, check and run the experiments.

:func:`reproduce` is what ``modelgen reproduce`` runs: for an arm (ADAM by default) and its
experiments file it writes, into one folder, the emitted C and Python, one CSV and one plot per
experiment, a comparison plot, and ``report.md`` with the decomposition, the figures of merit
and the settled force checked against an independent static equilibrium.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..analysis.constraint import Constraint
from ..control import ControllerState, ReferenceController
from ..emit import Target, emit
from ..errors import ModelgenError
from ..model.arm import Arm, load_arm
from ..model.catalogue import ARMS_DIR
from ..model.fields import FIELDS
from ..output import OutputFolder
from ..pipeline import Pipeline, build_pipeline
from . import fields
from .controllers import (
    CONTROLLERS,
    check_c_against_python,
    make_controller,
)
from .drive import DriveKind
from .equilibrium import static_equilibrium
from .experiment_data import Experiment
from .experiment_file import ExperimentSet, load_experiments
from .experiments import initial_state, run_experiment
from .merit import FiguresOfMerit, display_unit, figures_of_merit
from .plant_library import DEFAULT_ATOL, DEFAULT_RTOL
from .report import (
    coordinate_units,
    named_deflections,
    output_names,
    suppression_statement,
    write_outputs,
    write_report,
)
from .simulate import SimulationResult
from .verdict import Verdict, classify, deflection_bounds

log = logging.getLogger(__name__)

DEFAULT_ARM = ARMS_DIR / "adam.yaml"


def experiments_file(arm_path: str | Path) -> Path:
    """The experiments file that goes with an arm file: ``<stem>-experiments.yaml``."""
    arm_path = Path(arm_path)
    return arm_path.with_name(f"{arm_path.stem}-experiments.yaml")


@dataclass(frozen=True)
class SettledForce:
    """The settled contact force of a run against the static equilibrium of the plant under
    the control law's steady state (or f_d, when an integral term removes the error)."""

    simulated: float
    static: float
    how: str

    @property
    def relative_error(self) -> float:
        return abs(self.simulated - self.static) / max(abs(self.static), 1e-12)


def static_settled_force(pipe: Pipeline, experiment: Experiment) -> tuple[float, str]:
    """Solve the static equations of the plant (q_dot = 0) with the joint torques of the
    velocity servo driven by the control law at rest, ``tau = Lambda_servo theta_dot_com(q)``,
    for the experiment's final references. Returns (f_n [N], how it was obtained)."""
    law = pipe.law.with_overrides(experiment.resolved_gains(pipe.decomposition.free_deflections))
    g = law.gains
    end = experiment.duration
    state0 = initial_state(pipe.model, experiment)
    reference = experiment.reference.resolve(pipe.model.end_effector_position(state0.q))
    f_d, p_d = reference.f_d(end), reference.p_d(end)
    if g.K_fi > 0:
        return float(f_d), "f_d (the force integral K_fi removes the error)"
    if experiment.drive.kind is not DriveKind.VELOCITY_SERVO:
        return float(f_d), "f_d (an ideal servo integrates the force error)"
    controller = ReferenceController(law)
    nj = pipe.model.n_joints
    servo = experiment.drive.gain_vector(pipe.model)
    wall = experiment.wall
    zero = ControllerState(np.zeros(3), 0.0, np.zeros(len(law.free_deflection_index)))

    def joint_torques(q: np.ndarray) -> np.ndarray:
        f_n = wall.normal_force(pipe.model.end_effector_position(q))
        step, _ = controller.compute(zero, end, q[:nj], q[nj:], f_n, p_d, f_d)
        return servo * step.theta_dot_com

    try:
        eq = static_equilibrium(pipe.model, wall, state0.q[:nj], state0.q[nj:], joint_torques)
    except RuntimeError:
        # e.g. a redundant arm whose servo does not hold its self-motion against gravity:
        # the law then has no rest state near the start posture.
        return math.nan, ("none: no static equilibrium with tau = Lambda theta_dot_com(q) near "
                          "the initial posture")
    return float(eq.f_n), "static equilibrium with tau = Lambda theta_dot_com(q)"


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


@dataclass(frozen=True)
class ReproduceResult:
    """What :func:`reproduce` produced."""

    out: Path
    pipeline: Pipeline
    results: dict[str, SimulationResult]
    figures: dict[str, FiguresOfMerit]
    settled: dict[str, SettledForce]
    convergence: dict[str, tuple[float, str]]
    c_python_max_difference: float | None
    report: Path
    timings: dict[str, float]
    #: With ``field``: the figures of merit in that field, by experiment (else None).
    other_field_figures: dict[str, FiguresOfMerit] | None = None
    #: The verdict of each run (:mod:`modelgen.sim.verdict`), by experiment; with ``field``
    #: the other field's too, as ``<field>/<name>``.
    verdicts: dict[str, Verdict] = dataclasses.field(default_factory=dict)

    @property
    def stable(self) -> bool:
        """Whether every run is stable (``--strict`` exits 1 otherwise)."""
        return all(v.stable for v in self.verdicts.values())


class _Steps:
    """The timings of :func:`reproduce`'s steps, each reported through ``progress``."""

    def __init__(self, progress: Callable[[str], None]) -> None:
        self.progress = progress
        self.timings: dict[str, float] = {}
        self.t0 = self.start = time.perf_counter()

    def begin(self) -> None:
        self.t0 = time.perf_counter()

    def done(self, label: str) -> None:
        self.timings[label] = time.perf_counter() - self.t0
        self.progress(f"  {label:<32} {self.timings[label]:7.2f} s")


def _select(exp_path: Path, arm: Arm,
            only: tuple[str, ...]) -> tuple[ExperimentSet, tuple[str, ...]]:
    """The experiments of ``exp_path`` (the wall's plane from ``arm``'s task) and the names to
    run (``only``, else all, in order), their joint and deflection names checked against the
    arm file's: read before anything is derived, so that an unknown name costs nothing."""
    experiments = load_experiments(exp_path, constraint=Constraint.from_task(arm.task,
                                                                             arm.source))
    names = only or tuple(experiments)
    unknown = [n for n in names if n not in experiments]
    if unknown:
        raise ModelgenError(f"{exp_path}: no experiment named {', '.join(unknown)}; "
                            f"known: {', '.join(experiments)}")
    for name in names:
        experiments[name].check_names(arm.name, arm.joint_names, arm.deflection_names)
    return experiments, names


def _emit_and_check(pipe: Pipeline, out: Path, controller: str, force: bool,
                    steps: _Steps, *, check: bool = True) -> tuple[dict[str, Path], float | None]:
    """Emit the controller into ``out/generated``: with ``check``, both C and Python, the C
    compiled and compared with the Python (a failure is only reported, unless the C is the
    controller in the loop); without, only the language of ``controller`` (nothing for the
    reference implementation)."""
    emitted = {"c": out / "generated" / "c", "python": out / "generated" / "python"}
    languages = ("c", "python") if check else (() if controller == "reference"
                                                else (controller,))
    if not languages:
        return emitted, None
    steps.begin()
    steps.progress(f"  emitting the controller ({' and '.join(languages)}) ...")
    for lang in languages:
        emit(pipe.law, Target.C if lang == "c" else Target.PYTHON, emitted[lang], force=force)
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


def _convergence(experiments: Mapping[str, Experiment], names: tuple[str, ...],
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


def _run_all(experiments: Mapping[str, Experiment], names: tuple[str, ...],
             run: Callable[..., SimulationResult], steps: _Steps) -> dict[str, SimulationResult]:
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


def reproduce(arm: str | Path = DEFAULT_ARM, *, out: str | Path | None = None,
              experiments: str | Path | None = None, controller: str = "python",
              only: tuple[str, ...] = (), progress: Callable[[str], None] = print,
              force: bool = False, convergence: bool = True,
              field: str | None = None, all_coordinates: bool = False) -> ReproduceResult:
    """Run the whole pipeline and the experiments; write everything into ``out``
    (default ``./modelgen-out/<arm name>/``): the emitted C and Python (the C compiled and
    checked against the Python), one CSV and plot per experiment, the comparison plots the
    experiments file declares, and ``report.md``.

    ``controller`` is one of :data:`CONTROLLERS`; ``only`` names the experiments to run
    (default: all, in file order; a repeated name runs once); ``convergence`` re-runs each
    experiment with halved integrator tolerances and reports the change. The output targets
    are checked before anything is emitted or simulated: a file there that modelgen did not
    write (or that changed since) or a symbolic link is refused
    (:class:`~modelgen.output.OutputError`, :class:`~modelgen.emit.EmissionError`) unless
    ``force`` (see :mod:`modelgen.output`).

    With ``field`` (one of :data:`modelgen.model.fields.FIELDS`, not the arm file's own) the
    experiments run again with every elastic link in that field, into ``out/<field>``, and the
    report gains a section comparing both: the figures of merit side by side and the
    locked-joint frequencies of both fields over a sweep of one joint (:mod:`.fields`).

    Every run gets a verdict (:mod:`modelgen.sim.verdict`), leading its summary line, its row
    of the report and its plot's title. Summaries and plots show the deflections the arm file
    names (each link's tip deflections and twist); ``all_coordinates`` shows every one (a
    beam-field link with rod mass has many node coordinates)."""
    return _run(arm, out=out, experiments=experiments, controller=controller, only=only,
                progress=progress, force=force, check=True, convergence=convergence,
                command="reproduce", field=field, all_coordinates=all_coordinates)


def simulate_experiments(arm: str | Path, names: tuple[str, ...], *,
                         out: str | Path | None = None, experiments: str | Path | None = None,
                         controller: str = "python", progress: Callable[[str], None] = print,
                         force: bool = False, all_coordinates: bool = False
                         ) -> ReproduceResult:
    """Run the experiments ``names`` of ``arm`` (what ``modelgen simulate`` runs): the names
    are checked before any work; the arm is derived and decomposed, only the controller in
    the loop is emitted (none for the reference implementation), and each experiment's CSV
    and plot, the comparison plots among them and ``report.md`` are written into ``out``. No
    C-against-Python check and no convergence study (see :func:`reproduce`)."""
    if not names:
        raise ModelgenError("simulate: name at least one experiment")
    return _run(arm, out=out, experiments=experiments, controller=controller, only=names,
                progress=progress, force=force, check=False, convergence=False,
                command="simulate", all_coordinates=all_coordinates)


def _run(arm: str | Path, *, out: str | Path | None, experiments: str | Path | None,
         controller: str, only: tuple[str, ...], progress: Callable[[str], None], force: bool,
         check: bool, convergence: bool, command: str, field: str | None = None,
         all_coordinates: bool = False) -> ReproduceResult:
    """The steps of :func:`reproduce` and :func:`simulate_experiments`."""
    if controller not in CONTROLLERS:
        raise ModelgenError(f"unknown controller {controller!r}; choose from "
                            f"{', '.join(CONTROLLERS)}")
    steps = _Steps(progress)
    arm = Path(arm)
    arm_data = load_arm(arm)
    other_arm = fields.arm_in_field(arm_data, field) if field is not None else None
    exp_path = Path(experiments) if experiments is not None else experiments_file(arm)
    all_experiments, names = _select(exp_path, arm_data, tuple(dict.fromkeys(only)))
    out = Path(out) if out is not None else Path("modelgen-out") / arm_data.name
    comparisons = all_experiments.comparisons
    # Every target is checked before anything is written or simulated: a refusal costs nothing.
    OutputFolder(out, force=force).check(
        output_names(names, comparisons=comparisons)
        + ([fields.MODES_PLOT] if other_arm is not None else []))
    if field is not None:
        OutputFolder(out / field, force=force).check(
            output_names(names, comparisons=comparisons, report=False))
    header = f"modelgen {command}: {arm}"
    progress(header + (f", experiment{'s' if len(names) > 1 else ''} {', '.join(names)}"
                       if command != "reproduce" else ""))
    progress("  deriving the equations of motion and decomposing ...")
    pipe = build_pipeline(arm_data)
    steps.done("derive and decompose")
    _check_gains(pipe, all_experiments, names)
    progress("")
    progress(pipe.decomposition.report())
    progress("")
    emitted, difference = _emit_and_check(pipe, out, controller, force, steps, check=check)
    runs = _Runs(all_experiments, names, controller, force, steps, all_coordinates)
    first = runs.run(pipe, emitted, out)

    changes: dict[str, tuple[float, str]] = {}
    if convergence:
        steps.begin()
        changes = _convergence(all_experiments, names, first.run, first.figures, progress)
        steps.done("convergence (tolerances halved)")
        worst = max(changes.items(), key=lambda kv: kv[1][0])
        progress(f"  halving the integrator tolerances changes every figure of merit by at "
                 f"most {100 * worst[1][0]:.2g} % ({worst[0]}: {worst[1][1]})")

    present = [g for g in comparisons if all(c in first.figures for c in g)]
    statements = [suppression_statement(first.figures, g, shown=first.shown) for g in present]
    sections: list[tuple[str, str]] = []
    second = None
    if other_arm is not None and field is not None:
        second, text = _in_other_field(arm_data, other_arm, field, runs, first, out, present)
        sections.append(("Elastic fields compared", text))
    notes = _notes(pipe, names, first.results, first.settled, difference, controller, changes,
                   statements)
    report = write_report(out, decomposition="```\n" + pipe.decomposition.report() + "\n```",
                          figures=first.figures, plots=first.plots, csv_files=first.csvs,
                          title=f"modelgen {command}: {pipe.arm.name}", notes=notes,
                          sections=sections, force=force, verdicts=first.verdicts,
                          shown=first.shown)
    steps.timings["total"] = time.perf_counter() - steps.start
    progress("")
    progress(summary_table(first.figures, first.settled, first.verdicts, shown=first.shown))
    for sentence in statements:
        progress(sentence)
    verdicts = dict(first.verdicts)
    if second is not None:
        progress("")
        progress(f"with every elastic link in the {field} field:")
        progress(summary_table(second.figures, second.settled, second.verdicts,
                               shown=second.shown))
        for g in present:
            progress(suppression_statement(second.figures, g, shown=second.shown))
        verdicts.update({f"{field}/{n}": v for n, v in second.verdicts.items()})
    progress(f"wrote {report} and {len(first.plots)} plots, {len(first.csvs)} CSV files in "
             f"{out} ({steps.timings['total']:.1f} s)")
    return ReproduceResult(out, pipe, first.results, first.figures, first.settled, changes,
                           difference, report, steps.timings,
                           second.figures if second is not None else None, verdicts)


def _check_gains(pipe: Pipeline, experiments: Mapping[str, Experiment],
                 names: Sequence[str]) -> None:
    """Check the gain overrides of the experiments ``names`` against the decomposition's free
    deflections: right after decomposing, before anything is emitted or simulated (the file's
    loader does not know the law). Raises :class:`~modelgen.errors.ExperimentError`."""
    for name in names:
        experiments[name].resolved_gains(pipe.decomposition.free_deflections)


@dataclass
class _FieldRun:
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
class _Runs:
    """What every arm's experiments share: the experiments, the names to run, the controller
    in the loop and the step reporter."""

    experiments: ExperimentSet
    names: tuple[str, ...]
    controller: str
    force: bool
    steps: _Steps
    all_coordinates: bool = False

    def run(self, pipe: Pipeline, emitted: Mapping[str, Path], out: Path) -> _FieldRun:
        """Run the experiments on ``pipe`` with the emitted controller; their figures of
        merit (each experiment's windows) and verdicts; write the CSV files and plots into
        ``out``; the settled forces against the static equilibrium."""
        steps, names = self.steps, self.names
        free = pipe.decomposition.free_deflections

        def run(exp: Experiment, **tolerances: float) -> SimulationResult:
            ctl = make_controller(self.controller, pipe, emitted, exp.resolved_gains(free))
            return run_experiment(pipe.model, ctl, exp, **tolerances)

        results = _run_all(self.experiments, names, run, steps)
        steps.begin()
        steps.progress("  settled forces from the static equilibrium ...")
        static = {name: static_settled_force(pipe, self.experiments[name]) for name in names}
        steps.progress("  figures of merit, verdicts, plots and CSV ...")
        units = coordinate_units(pipe.arm)
        bounds = deflection_bounds(pipe.arm)
        figures = {n: figures_of_merit(r, name=n, units=units,
                                       **self.experiments[n].merit_arguments())
                   for n, r in results.items()}
        verdicts = {n: classify(r, figures[n], bounds=bounds) for n, r in results.items()}
        named = named_deflections(pipe.arm)
        shown = None if self.all_coordinates or len(named) == len(pipe.model.deflection_names) \
            else named
        figures, plots, csvs = write_outputs(
            results, out, comparisons=self.experiments.comparisons, force=self.force,
            descriptions={n: self.experiments[n].description for n in names},
            predicted_forces={n: f for n, (f, _) in static.items()},
            units=units, figures=figures, verdicts=verdicts, shown=shown)
        settled = {name: SettledForce(figures[name].settled_force, *static[name])
                   for name in results}
        steps.done("settled forces, plots, CSV")
        return _FieldRun(results, figures, plots, csvs, settled, run, verdicts, shown)


def _in_other_field(arm: Arm, other: Arm, field: str, runs: _Runs, first: _FieldRun,
                    out: Path, comparisons: list[tuple[str, ...]]) -> tuple[_FieldRun, str]:
    """The experiments again on ``other`` (``arm`` with every elastic link in ``field``),
    into ``out/field``, and the report section comparing both fields, with the plot of their
    locked-joint frequencies over :func:`~modelgen.analysis.modes_path.sweep_joint`."""
    from ..analysis.modes_path import compare_fields, sweep_angles, sweep_joint

    steps = runs.steps
    steps.progress("")
    steps.progress(f"  the experiments again with every elastic link in the {field} field: "
                   "deriving and decomposing ...")
    steps.begin()
    pipe = build_pipeline(other)
    steps.done(f"derive and decompose ({field})")
    _check_gains(pipe, runs.experiments, runs.names)
    emitted, _ = _emit_and_check(pipe, out / field, runs.controller, runs.force, steps,
                                 check=False)
    second = runs.run(pipe, emitted, out / field)
    steps.begin()
    joint = sweep_joint(arm)
    steps.progress(f"  locked-joint frequencies of both fields over {joint} ...")
    own = fields.field_label(arm)
    order = (own, field) if own in FIELDS else FIELDS
    comparison = compare_fields(arm, joint, sweep_angles(arm, joint), fields=order)
    plot = comparison.plot(out / fields.MODES_PLOT, force=runs.force)
    steps.done(f"frequencies over {joint}")
    labels = (f"{own} (the file's)", field)
    table = fields.merit_table(labels, first.figures, second.figures,
                               ({n: s.static for n, s in first.settled.items()},
                                {n: s.static for n, s in second.settled.items()}))
    statements = [f"{label}: {suppression_statement(run.figures, g)}"
                  for label, run in ((labels[0], first), (field, second)) for g in comparisons]
    plots = [p.relative_to(out).as_posix() for p in [plot, *second.plots]]
    return second, fields.section(labels, table, statements, comparison.table(), plots)


def summary_table(figures: Mapping[str, FiguresOfMerit],
                  settled: Mapping[str, SettledForce],
                  verdicts: Mapping[str, Verdict] | None = None, *,
                  shown: Sequence[str] | None = None) -> str:
    """One line per experiment, its verdict first (when ``verdicts`` has it): settled force
    (simulated, static), the RMS of the deflections of ``shown`` (default all) over the second
    RMS window (mm, rotations mrad) and their decay times; then, for each run that is not
    stable, its verdict's reason on a line of its own."""
    verdicts = verdicts or {}
    first = next(iter(figures.values())).deflections if figures else ()
    defl = [d for d in first if shown is None or d.name in shown]
    width = max([len("verdict")] + [len(v.status) for v in verdicts.values()])
    lead = f"{'verdict':<{width}}  " if verdicts else ""
    head = (f"{lead}{'experiment':<14}{'f_n [N]':>9}{'static':>9}{'err':>9}  "
            + "  ".join(f"{d.name + ' rms':>12}" for d in defl)
            + "  " + "  ".join(f"{d.name + ' t10':>8}" for d in defl))
    lines = [head, "-" * len(head)]
    notes = []
    for name, f in figures.items():
        s = settled[name]
        by_name = {d.name: d for d in f.deflections}
        rms, decay = [], []
        for d0 in defl:
            d = by_name.get(d0.name)
            if d is None or len(d.rms) < 2:
                rms.append(f"{'-':>12}")
            else:
                rms.append(f"{1e3 * d.rms[1]:>8.3f}{display_unit(d.unit):<4}")
            decay.append(f"{'-':>8}" if d is None else f"{'never':>8}"
                         if math.isinf(d.decay_time) else f"{d.decay_time:>7.2f}s")
        verdict = verdicts.get(name)
        cell = f"{verdict.status:<{width}}  " if verdict is not None else \
            (" " * (width + 2) if verdicts else "")
        lines.append(f"{cell}{name:<14}{s.simulated:>9.3f}{s.static:>9.3f}"
                     f"{100 * s.relative_error:>8.2f}%  " + "  ".join(rms) + "  "
                     + "  ".join(decay))
        if verdict is not None and not verdict.stable:
            notes.append(f"{name}: {verdict.line()}")
    if figures:
        def span(w: tuple[float, float]) -> str:
            return f"{w[0]:g}-{w[1]:g} s"

        second = {n: span(f.windows[min(1, len(f.windows) - 1)]) for n, f in figures.items()}
        rms = (next(iter(second.values())) if len(set(second.values())) == 1
               else ", ".join(f"{n} {w}" for n, w in second.items()))
        lines.append(f"(rms over {rms}; settled over "
                     + ", ".join(f"{n} {span(f.settled_window)}" for n, f in figures.items())
                     + ")")
    hidden = len(first) - len(defl)
    if hidden:
        lines.append(f"({hidden} further coordinates left out: --all-coordinates shows them)")
    return "\n".join(lines + notes)


def _notes(pipe: Pipeline, names: tuple[str, ...], results: Mapping[str, SimulationResult],
           settled: Mapping[str, SettledForce], difference: float | None, controller: str,
           convergence: Mapping[str, tuple[float, str]], suppression: list[str]) -> str:
    source = Path(pipe.arm.source or pipe.arm.name)
    try:
        source = source.resolve().relative_to(Path.cwd().resolve())
    except ValueError:
        pass
    lines = [f"Arm `{source}`; constraint `phi = {pipe.constraint.canonical}`; "
             f"controller in the loop: emitted {controller}."
             if controller != "reference" else
             f"Arm `{source}`; controller in the loop: the reference implementation.",
             ""]
    if difference is not None:
        lines.append(f"Emitted C and Python agree on 200 random inputs to {difference:.1e} "
                     "(relative).")
        lines.append("")
    lines.append("Settled contact force against the static equilibrium:")
    lines.append("")
    lines.append("| experiment | simulated [N] | static [N] | difference | static from |")
    lines.append("|---|---|---|---|---|")
    for name in names:
        s = settled[name]
        lines.append(f"| {name} | {s.simulated:.4f} | {s.static:.4f} | "
                     f"{100 * s.relative_error:.2f} % | {s.how} |")
    lines.append("")
    if suppression:
        lines += ["Vibration suppression: " + " ".join(suppression), ""]
    compiled = {bool(r.info.get("plant_compiled")) for r in results.values()}
    method = {frozenset({True}): "Radau IIA compiled to C",
              frozenset({False}): "CVODES, interpreted"}.get(frozenset(compiled),
                                                           "Radau IIA compiled to C, and CVODES")
    lines.append(f"Integration: {method}, relative tolerance {DEFAULT_RTOL:g}, absolute "
                 f"{DEFAULT_ATOL:g}.")
    lines.append("")
    if convergence:
        lines.append("Halving both tolerances "
                     "changes the figures of merit by at most "
                     + ", ".join(f"{100 * c:.2g} % ({n}, {k})"
                                 for n, (c, k) in convergence.items()) + ".")
        lines.append("")
    short = [n for n in names if not settled[n].how.startswith("f_d")]
    if short:
        lines.append(
            f"In {_and(short)} the law runs with a velocity servo of finite gain and no force "
            "integral (K_fi = 0), so it settles below f_d: at rest the servo torque Lambda "
            "theta_dot_com must balance gravity and the contact force, so a force error "
            "remains. Set `K_fi` in the arm file's controller section (or the experiment's "
            "`controller:`) to remove it.")
    return "\n".join(lines)


def _and(names: Sequence[str]) -> str:
    """``a``, ``a and b``, ``a, b and c``."""
    return names[0] if len(names) == 1 else ", ".join(names[:-1]) + " and " + names[-1]
