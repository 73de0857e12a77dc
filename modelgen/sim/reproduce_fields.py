"""The experiments again with every elastic link in the other field, for
:func:`modelgen.sim.reproduce.reproduce` with ``field``: the runs and the report's section
comparing both fields, with the plot of their locked-joint frequencies."""

from __future__ import annotations

import dataclasses
from pathlib import Path

from ..model.arm import Arm
from ..model.fields import FIELDS
from ..model.fields.strain import uncovered_gauges
from ..pipeline import build_pipeline
from . import fields
from .experiment_runs import FieldRun, Runs, check_gains, emit_and_check
from .report import suppression_statement


def in_other_field(arm: Arm, other: Arm, field: str, runs: Runs, first: FieldRun,
                   out: Path, comparisons: list[tuple[str, ...]]) -> tuple[FieldRun, str]:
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
    runs, first, comparisons, note = _without_sensed(runs, first, comparisons, pipe.model.arm,
                                                     field)
    check_gains(pipe, runs.experiments, runs.names)
    emitted, _ = emit_and_check(pipe, out / field, runs.controller, runs.force, steps,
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
    if note:
        statements.append(note)
    return second, fields.section(labels, table, statements, comparison.table(), plots)


def _without_sensed(runs: Runs, first: FieldRun, comparisons: list[tuple[str, ...]],
                    other: Arm, field: str
                    ) -> tuple[Runs, FieldRun, list[tuple[str, ...]], str]:
    """The runs, first results and comparisons without the runs with sensors in the loop
    when ``other``'s field gives no strain at its gauges, and the note that says so (all as
    they are, and no note, otherwise)."""
    uncovered = uncovered_gauges(other)
    names = tuple(n for n in runs.names if runs.experiments[n].sensors is None)
    if not uncovered or names == runs.names:
        return runs, first, comparisons, ""
    skipped = ", ".join(n for n in runs.names if n not in names)
    note = (f"The runs with sensors in the loop ({skipped}) are not repeated in the {field} "
            f"field: its massless rods give no strain at the gauges ({', '.join(uncovered)}).")
    runs.steps.progress("  " + note)
    first = dataclasses.replace(first, figures={n: f for n, f in first.figures.items()
                                                if n in names},
                                settled={n: v for n, v in first.settled.items() if n in names})
    return (dataclasses.replace(runs, names=names), first,
            [g for g in comparisons if all(n in names for n in g)], note)


__all__ = ["in_other_field"]
