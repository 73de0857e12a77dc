"""``modelgen export-fmu``: an arm file and one of its experiments to the plant's FMU
(:mod:`modelgen.sim.fmu_archive`), written under the rules of :mod:`modelgen.output`."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from ..errors import ModelgenError
from .experiment_data import Experiment
from .fmu_archive import PlantFmu, model_identifier, plant_fmu, platform_folder


def select_experiment(arm_path: str | Path, name: str | None,
                      experiments: str | Path | None = None) -> Experiment:
    """The experiment ``name`` (None: the file's first) of ``experiments`` (default:
    ``<arm>-experiments.yaml`` beside the arm file), its names checked against the arm's
    before anything is derived. Raises :class:`~modelgen.errors.ModelgenError`."""
    from ..analysis.constraint import Constraint
    from ..model.arm import load_arm
    from .experiment_file import load_experiments
    from .reproduce import experiments_file

    arm = load_arm(arm_path)
    path = Path(experiments) if experiments is not None else experiments_file(arm_path)
    found = load_experiments(path, constraint=Constraint.from_task(arm.task, arm.source))
    if not found:
        raise ModelgenError(f"{path}: no experiments")
    if name is None:
        name = next(iter(found))
    elif name not in found:
        raise ModelgenError(f"{path}: no experiment named {name[:80]}; known: "
                            f"{', '.join(found)}")
    experiment = found[name]
    experiment.check_names(arm.name, arm.joint_names, arm.deflection_names)
    return experiment


def export_fmu(arm_path: str | Path, out: str | Path, *, experiment: str | None = None,
               experiments: str | Path | None = None, force: bool = False,
               progress: Callable[[str], None] = print) -> tuple[Path, PlantFmu]:
    """Write the FMU of ``experiment``'s plant (None: the experiments file's first) of the
    arm file ``arm_path`` to ``out`` (a ``.fmu`` file name; an existing file only if
    modelgen wrote it, or with ``force``): the arm, the experiment, the output path and the
    platform are checked before anything is derived. Returns the path and the FMU."""
    from ..model.arm import load_arm
    from ..model.derive import derive
    from ..output import check_file, write_file

    check_file(out, force=force, suffix=".fmu", what="FMU")
    platform_folder()
    arm = load_arm(arm_path)
    model_identifier(arm.name)
    chosen = select_experiment(arm_path, experiment, experiments)
    progress(f"modelgen export-fmu: {arm_path}, experiment {chosen.name} "
             f"({chosen.drive.kind.value} drive, wall k_e {chosen.wall.stiffness:g} N/m, "
             f"mu {chosen.wall.friction:g})")
    model = derive(arm)
    fmu = plant_fmu(model, chosen)
    path = write_file(out, fmu.data, force=force, suffix=".fmu", what="FMU")
    inputs = sum(v.causality == "input" for v in fmu.variables)
    outputs = sum(v.causality == "output" for v in fmu.variables)
    parameters = sum(v.causality == "parameter" for v in fmu.variables)
    progress(f"wrote {path} (FMI 2.0 co-simulation, model identifier {fmu.identifier}: "
             f"{inputs} inputs, {outputs} outputs, {parameters} parameters; "
             f"{len(fmu.data)} bytes)")
    return path, fmu


__all__ = ["export_fmu", "select_experiment"]
