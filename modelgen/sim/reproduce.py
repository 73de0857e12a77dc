"""The paper end to end: derive, decompose, emit, compile, check and run the experiments.

:func:`reproduce` is what ``modelgen reproduce`` runs: for an arm (ADAM by default) and its
experiments file it writes, into one folder, the emitted C and Python, one CSV and one plot per
experiment, a comparison plot, and ``report.md`` with the decomposition, the figures of merit
and the settled force checked against an independent static equilibrium.

The experiment runs are :mod:`modelgen.sim.experiment_runs`, the settled force against the
static equilibrium :mod:`modelgen.sim.settled_force`, the other field's runs and their
comparison :mod:`modelgen.sim.reproduce_fields`, the summary and the report's notes
:mod:`modelgen.sim.reproduce_report`; this module chains the steps.
"""

from __future__ import annotations

import dataclasses
import logging
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from ..analysis.constraint import Constraint
from ..errors import ModelgenError
from ..model.arm import Arm, load_arm
from ..model.catalogue import ARMS_DIR
from ..output import OutputFolder
from ..pipeline import Pipeline, build_pipeline
from ..viewer.picture import ARM_PICTURE
from . import fields
from .controllers import CONTROLLERS
from .experiment_file import ExperimentSet, load_experiments
from .experiment_runs import (
    FieldRun,
    Runs,
    Steps,
    check_gains,
    convergence_changes,
    emit_and_check,
)
from .merit import FiguresOfMerit
from .plant_model import SensorMap, models_text, plant_arm, sensor_map
from .report import coordinate_units, output_names, suppression_statement, write_report
from .reproduce_fields import in_other_field
from .reproduce_plant import (
    PLANT_FOLDER,
    against_plant,
    derived_plant,
    kept_groups,
    plant_file,
)
from .reproduce_report import report_notes, summary_table
from .sensed_report import sensed_statements
from .settled_force import SettledForce
from .simulate import SimulationResult
from .verdict import Verdict

log = logging.getLogger(__name__)

DEFAULT_ARM = ARMS_DIR / "adam.yaml"


def experiments_file(arm_path: str | Path) -> Path:
    """The experiments file that goes with an arm file: ``<stem>-experiments.yaml``."""
    arm_path = Path(arm_path)
    return arm_path.with_name(f"{arm_path.stem}-experiments.yaml")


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
    #: With the plant check: the figures of merit against the plant, by experiment.
    plant_figures: dict[str, FiguresOfMerit] | None = None
    #: The experiments file's experiments, as read for the runs (by name).
    experiments: ExperimentSet | None = None

    @property
    def stable(self) -> bool:
        """Whether every run is stable (``--strict`` exits 1 otherwise)."""
        return all(v.stable for v in self.verdicts.values())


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


def reproduce(arm: str | Path = DEFAULT_ARM, *, out: str | Path | None = None,
              experiments: str | Path | None = None, controller: str = "python",
              only: tuple[str, ...] = (), progress: Callable[[str], None] = print,
              force: bool = False, convergence: bool = True,
              field: str | None = None, all_coordinates: bool = False,
              plant: str | Path | None = None, plant_field: str | None = None,
              plant_elements: int | None = None, plant_check: bool = True) -> ReproduceResult:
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
    beam-field link with rod mass has many node coordinates).

    The paper's check: with ``plant`` (another description of the arm), ``plant_field`` or
    ``plant_elements`` (as for :func:`simulate_experiments`), or else the arm file's precise
    plant ``<stem>-plant.yaml`` where it exists (:func:`~.reproduce_plant.plant_file`; ADAM's
    is the beam field with the steel rods' mass, five elements per link and structural
    damping), the experiments run a second time with the same controller against that plant,
    into ``out/plant``, and the report sets both sets of figures side by side
    (:mod:`.reproduce_plant`). ``plant_check=False`` leaves the check out."""
    return _run(arm, out=out, experiments=experiments, controller=controller, only=only,
                progress=progress, force=force, check=True, convergence=convergence,
                command="reproduce", field=field, all_coordinates=all_coordinates,
                plant=(plant, plant_field, plant_elements), plant_check=plant_check)


def simulate_experiments(arm: str | Path, names: tuple[str, ...], *,
                         out: str | Path | None = None, experiments: str | Path | None = None,
                         controller: str = "python", progress: Callable[[str], None] = print,
                         force: bool = False, all_coordinates: bool = False,
                         plant: str | Path | None = None, plant_field: str | None = None,
                         plant_elements: int | None = None) -> ReproduceResult:
    """Run the experiments ``names`` of ``arm`` (what ``modelgen simulate`` runs): the names
    are checked before any work; the arm is derived and decomposed, only the controller in
    the loop is emitted (none for the reference implementation), and each experiment's CSV
    and plot, the comparison plots among them and ``report.md`` are written into ``out``. No
    C-against-Python check and no convergence study (see :func:`reproduce`).

    With ``plant`` (another description of the arm), ``plant_field`` (the plant's links in
    that field) or ``plant_elements`` (its beam elements per rod with mass) the plant is
    another model than the controller's (:mod:`modelgen.sim.plant_model`): derived from that
    description, sensed through a map by name, printed at the start and named in the report."""
    if not names:
        raise ModelgenError("simulate: name at least one experiment")
    return _run(arm, out=out, experiments=experiments, controller=controller, only=names,
                progress=progress, force=force, check=False, convergence=False,
                command="simulate", all_coordinates=all_coordinates,
                plant=(plant, plant_field, plant_elements))


def _run(arm: str | Path, *, out: str | Path | None, experiments: str | Path | None,
         controller: str, only: tuple[str, ...], progress: Callable[[str], None], force: bool,
         check: bool, convergence: bool, command: str, field: str | None = None,
         all_coordinates: bool = False,
         plant: tuple[str | Path | None, str | None, int | None] = (None, None, None),
         plant_check: bool = False) -> ReproduceResult:
    """The steps of :func:`reproduce` and :func:`simulate_experiments`."""
    _check_controller(controller)
    steps = Steps(progress)
    arm = Path(arm)
    arm_data = load_arm(arm)
    other_arm = fields.arm_in_field(arm_data, field) if field is not None else None
    exp_path = Path(experiments) if experiments is not None else experiments_file(arm)
    all_experiments, names = _select(exp_path, arm_data, tuple(dict.fromkeys(only)))
    if plant_check and plant == (None, None, None) and plant_file(arm).is_file():
        plant = (plant_file(arm), None, None)
    plant_data, sensors = _plant_setup(arm_data, plant, all_experiments, names)
    checking = plant_data is not None and command == "reproduce"  # else the plant replaces
    out = Path(out) if out is not None else Path("modelgen-out") / arm_data.name
    comparisons = all_experiments.comparisons
    _check_targets(out, names, comparisons, field, other_arm is not None, force, checking)
    progress(f"modelgen {command}: {arm}" + (f", experiment{'s' if len(names) > 1 else ''} "
                                             f"{', '.join(names)}" if command != "reproduce"
                                             else ""))
    progress("  deriving the equations of motion and decomposing ...")
    pipe = build_pipeline(arm_data)
    steps.done("derive and decompose")
    check_gains(pipe, all_experiments, names)
    progress(f"\n{pipe.decomposition.report()}\n")
    plant_side = None
    if plant_data is not None and sensors is not None and not checking:
        plant_side = derived_plant(plant_data, sensors, steps, "  the plant:")
    emitted, difference = emit_and_check(pipe, out, controller, force, steps, check=check)
    runs = Runs(all_experiments, names, controller, force, steps, all_coordinates)
    first = runs.run(pipe, emitted, out, plant=plant_side)
    changes = (_convergence_study(all_experiments, names, first, steps) if convergence
               else {})
    present = [g for g in comparisons if all(c in first.figures for c in g)]
    statements = [suppression_statement(first.figures, g, shown=first.shown) for g in present]
    statements += sensed_statements(first.figures, all_experiments, present, pipe.arm,
                                    shown=first.shown)
    sections: list[tuple[str, str]] = []
    if command == "reproduce":
        sections.append(("The arm", _arm_picture(pipe, out, force, steps)))
    if plant_side is not None and sensors is not None and plant_data is not None:
        sections.append(("Controller and plant", models_text(arm_data, arm, plant_data,
                                                             plant[0], sensors)))
    second = checked = None
    if checking and sensors is not None and plant_data is not None:
        checked, text = against_plant(pipe, arm, plant_data, plant[0], sensors, runs, first,
                                      emitted, out, present)
        sections.append(("The controller against the precise plant", text))
    if other_arm is not None and field is not None:
        second, text = in_other_field(arm_data, other_arm, field, runs, first, out, present)
        sections.append(("Elastic fields compared", text))
    notes = report_notes(pipe, names, first.results, first.settled, difference, controller,
                         changes, statements)
    report = write_report(out, decomposition="```\n" + pipe.decomposition.report() + "\n```",
                          figures=first.figures, plots=first.plots, csv_files=first.csvs,
                          title=f"modelgen {command}: {pipe.arm.name}", notes=notes,
                          sections=sections, force=force, verdicts=first.verdicts,
                          shown=first.shown)
    steps.timings["total"] = time.perf_counter() - steps.start
    progress("\n" + "\n".join([summary_table(first.figures, first.settled, first.verdicts,
                                             shown=first.shown), *statements]))
    verdicts = dict(first.verdicts)
    if checked is not None and plant_data is not None:
        verdicts.update(_summary(progress, f"the same controller against the plant "
                                           f"{plant_data.name}:", checked, present,
                                 PLANT_FOLDER))
    if second is not None and field is not None:
        verdicts.update(_summary(progress, f"with every elastic link in the {field} field:",
                                 second, present, field))
    progress(f"wrote {report} and {len(first.plots)} plots, {len(first.csvs)} CSV files in {out}"
             f" ({steps.timings['total']:.1f} s)")
    return ReproduceResult(out, pipe, first.results, first.figures, first.settled, changes,
                           difference, report, steps.timings,
                           second.figures if second is not None else None, verdicts,
                           checked.figures if checked is not None else None,
                           all_experiments)


def _check_controller(controller: str) -> None:
    if controller not in CONTROLLERS:
        raise ModelgenError(f"unknown controller {controller!r}; choose from "
                            f"{', '.join(CONTROLLERS)}")


def _plant_setup(arm: Arm, plant: tuple[str | Path | None, str | None, int | None],
                 experiments: ExperimentSet, names: tuple[str, ...]
                 ) -> tuple[Arm | None, SensorMap | None]:
    """The plant's description from the options (None: the controller's model) and the map
    of what the controller senses of it, the experiments' names checked against it."""
    plant_data = plant_arm(arm, plant=plant[0], field=plant[1], elements=plant[2])
    if plant_data is None:
        return None, None
    sensors = sensor_map(arm, plant_data)   # the joints first: a missing one named as such
    for name in names:
        experiments[name].check_names(plant_data.name, plant_data.joint_names,
                                      plant_data.deflection_names)
    return plant_data, sensors


def _summary(progress: Callable[[str], None], title: str, run: FieldRun,
             groups: list[tuple[str, ...]], prefix: str) -> dict[str, Verdict]:
    """Print another set of runs' summary (the plant check's, the other field's) with the
    suppression of the comparison groups' runs it has; its verdicts, named ``prefix/run``."""
    progress("")
    progress(title)
    progress(summary_table(run.figures, run.settled, run.verdicts, shown=run.shown))
    for g in kept_groups(groups, list(run.figures)):   # the sensed runs may not be repeated
        progress(suppression_statement(run.figures, g, shown=run.shown))
    return {f"{prefix}/{n}": v for n, v in run.verdicts.items()}


def _arm_picture(pipe: Pipeline, out: Path, force: bool, steps: Steps) -> str:
    """The arm at its nominal posture drawn into ``out/arm.png`` (the view's scene of the
    model, drawn with Matplotlib: :mod:`modelgen.viewer.scene`, :mod:`modelgen.viewer.picture`,
    which read the model only); the report's text for it."""
    import numpy as np

    from ..analysis.statics import StaticsError, static_deflection
    from ..viewer.picture import write_picture
    from ..viewer.scene import build_scene

    steps.begin()
    model, theta = pipe.model, np.asarray(pipe.decomposition.nominal, dtype=float)
    how = "the task's nominal posture on the constraint, deflections static under gravity"
    try:
        e = static_deflection(model, theta)
    except StaticsError:
        e, how = np.zeros(model.n - model.n_joints), how.replace("static under gravity",
                                                                 "zero (no static solution)")
    units = coordinate_units(pipe.arm)
    posture = ", ".join(f"{n} {v:.3f} m" if units[n] == "m" else f"{n} {np.degrees(v):.1f} deg"
                        for n, v in zip(model.joint_names, theta, strict=True))
    scene = build_scene(pipe.arm, np.r_[theta, e], constraint=pipe.constraint,
                        title=pipe.arm.name, posture_label=f"{posture}: {how}")
    write_picture(scene, out / ARM_PICTURE, force=force)
    steps.done("the arm's picture")
    return (f"![the arm]({ARM_PICTURE})\n\n{pipe.arm.name} at {scene.posture_label}; "
            f"{scene.static_label}. Grey: rigid parts (dotted: undeformed), orange: elastic "
            "parts, blue: the moving joints and their axes, green: the wall and the side the "
            "arm is on, red star: the end-effector. `modelgen view` draws it in 3-D.")


def _check_targets(out: Path, names: tuple[str, ...], comparisons: tuple[tuple[str, ...], ...],
                   field: str | None, modes_plot: bool, force: bool, plant: bool) -> None:
    """Every target is checked before anything is written or simulated: a refusal costs
    nothing (``out/<field>`` too with ``field``, the modes' plot with ``modes_plot``,
    ``out/plant`` with ``plant``)."""
    OutputFolder(out, force=force).check(
        output_names(names, comparisons=comparisons)
        + ([fields.MODES_PLOT] if modes_plot else []) + [ARM_PICTURE])
    for folder in ([field] if field is not None else []) + ([PLANT_FOLDER] if plant else []):
        OutputFolder(out / folder, force=force).check(
            output_names(names, comparisons=comparisons, report=False))


def _convergence_study(experiments: ExperimentSet, names: tuple[str, ...], first: FieldRun,
                       steps: Steps) -> dict[str, tuple[float, str]]:
    """The experiments again with the integrator tolerances halved (timed), and the largest
    change reported: the changes by experiment (see
    :func:`~modelgen.sim.experiment_runs.convergence_changes`)."""
    steps.begin()
    changes = convergence_changes(experiments, names, first.run, first.figures, steps.progress)
    steps.done("convergence (tolerances halved)")
    worst = max(changes.items(), key=lambda kv: kv[1][0])
    steps.progress(f"  halving the integrator tolerances changes every figure of merit by at "
                   f"most {100 * worst[1][0]:.2g} % ({worst[0]}: {worst[1][1]})")
    return changes
