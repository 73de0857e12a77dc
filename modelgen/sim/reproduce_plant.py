"""The paper's check, for :func:`modelgen.sim.reproduce.reproduce`: the controller made from
the arm file (the lumped model) run again against a more precise plant (for ADAM the shipped
``adam-plant.yaml``: the beam field, the steel rods' mass, five elements per link and
structural damping, as the paper's ADAMS model), into ``out/plant``, and the report's section
with both sets of figures of merit side by side."""

from __future__ import annotations

import dataclasses
from pathlib import Path

from ..model.arm import Arm
from ..model.derive import derive
from ..model.numeric import Model
from ..pipeline import Pipeline
from . import fields
from .experiment_runs import FieldRun, Runs, Steps
from .plant_model import SensorMap, models_text
from .report import suppression_statement

#: The folder of the plant runs, inside reproduce's output folder.
PLANT_FOLDER = "plant"


def plant_file(arm_path: str | Path) -> Path:
    """The precise plant that goes with an arm file: ``<stem>-plant.yaml`` beside it (which
    ``reproduce`` runs the experiments against when it exists)."""
    arm_path = Path(arm_path)
    return arm_path.with_name(f"{arm_path.stem}-plant.yaml")


def kept_groups(groups: list[tuple[str, ...]], names: tuple[str, ...] | list[str]
                ) -> list[tuple[str, ...]]:
    """The comparison groups with only the runs of ``names``, those left with two or more."""
    kept = [tuple(n for n in g if n in names) for g in groups]
    return [g for g in kept if len(g) > 1]


def derived_plant(plant: Arm, sensors: SensorMap, steps: Steps, intro: str
                  ) -> tuple[Model, SensorMap]:
    """The plant's model derived (timed), after ``intro``, the plant's name, field and size
    and the map of what the controller senses are printed."""
    steps.progress(f"{intro} {plant.name}, field {fields.field_label(plant)}, "
                   f"{len(plant.coordinates)} coordinates; the controller senses:")
    for line in sensors.lines:
        steps.progress(f"    {line}")
    steps.begin()
    model = derive(plant)
    steps.done("derive the plant")
    return model, sensors


def against_plant(pipe: Pipeline, arm_path: Path, plant: Arm, plant_path: str | Path | None,
                  sensors: SensorMap, runs: Runs, first: FieldRun, emitted: dict[str, Path],
                  out: Path, comparisons: list[tuple[str, ...]]) -> tuple[FieldRun, str]:
    """The experiments again with ``pipe``'s controller (emitted into ``emitted``) on the
    plant ``plant`` (sensed through ``sensors``), into ``out/plant``; returns those runs and
    the report section: both models, the figures of merit of the controller's own model and
    of the plant side by side (the settled force against each one's static equilibrium under
    the law) and the suppression statements of both. Runs with sensors in the loop are not
    repeated (their readings come from the controller's model), which the section says."""
    steps = runs.steps
    names = tuple(n for n in runs.names if runs.experiments[n].sensors is None)
    skipped = [n for n in runs.names if n not in names]
    note = (f"The runs with sensors in the loop ({', '.join(skipped)}) are not repeated on "
            "the plant: their readings come from the controller's model." if skipped else "")
    if skipped:
        runs = dataclasses.replace(runs, names=names)
        first = dataclasses.replace(
            first, figures={n: f for n, f in first.figures.items() if n in names},
            settled={n: v for n, v in first.settled.items() if n in names})
        comparisons = kept_groups(comparisons, names)
    steps.progress("")
    plant_side = derived_plant(plant, sensors, steps, "  the experiments again, the same "
                               "controller against the plant")
    second = runs.run(pipe, emitted, out / PLANT_FOLDER, plant=plant_side)
    labels = (f"own model ({pipe.arm.name})", f"plant ({plant.name})")
    table = fields.merit_table(labels, first.figures, second.figures,
                               ({n: s.static for n, s in first.settled.items()},
                                {n: s.static for n, s in second.settled.items()}))
    statements = [f"{label}: {suppression_statement(run.figures, g, shown=run.shown)}"
                  for label, run in ((labels[0], first), (labels[1], second))
                  for g in comparisons]
    verdicts = ", ".join(f"{n} {v.status}" for n, v in second.verdicts.items())
    plots = [p.relative_to(out).as_posix() for p in second.plots]
    text = "\n".join([
        f"The experiments again with the controller made from {arm_path.name} (derived, "
        f"decomposed and emitted from it, unchanged) against another model of the arm as the "
        f"plant; CSV and plots in `{PLANT_FOLDER}/`. The paper checks its law the same way, "
        "on a precise model of the arm (ADAMS: beam elements, the rods' mass, friction).", "",
        models_text(pipe.arm, arm_path, plant, plant_path, sensors), "",
        f"Verdicts against the plant: {verdicts}.", *([note] if note else []), "", table, "",
        *[s for s in statements if s], "",
        *[f"![{p.rsplit('/', 1)[-1].rsplit('.', 1)[0]}]({p})" for p in plots]])
    return second, text


__all__ = ["PLANT_FOLDER", "against_plant", "kept_groups", "plant_file"]
