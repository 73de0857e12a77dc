"""``modelgen export-fmu``: ADAM's plant as an FMI 2.0 co-simulation FMU.

Checked with fmpy (a test dependency only): its validator finds no problem in the FMU, and a
closed loop of the FMU with the emitted Python controller, stepped by fmpy, reproduces the
figures of merit of the simulator's own loop (``modelgen simulate``) of the same experiment.
"""

from __future__ import annotations

import dataclasses
import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pytest
from helpers import ADAM, cli_error

from modelgen import cli

fmpy = pytest.importorskip("fmpy")

#: The experiment of the closed-loop comparison (the force step of paper Fig. 5), shortened.
EXPERIMENT, DURATION = "y", 1.5


@pytest.fixture(scope="module")
def experiment():
    from modelgen.sim.fmu_export import select_experiment

    return dataclasses.replace(select_experiment(ADAM, EXPERIMENT), duration=DURATION)


@pytest.fixture(scope="module")
def fmu_file(adam_pipeline, tmp_path_factory) -> Path:
    """ADAM's FMU of experiment y (its whole duration: the FMU ``export-fmu`` writes by
    default, so that the command's test finds its library built)."""
    from modelgen.sim.fmu_archive import plant_fmu
    from modelgen.sim.fmu_export import select_experiment

    path = tmp_path_factory.mktemp("fmu") / "adam_plant.fmu"
    path.write_bytes(plant_fmu(adam_pipeline.model, select_experiment(ADAM, EXPERIMENT)).data)
    return path


@pytest.fixture(scope="module")
def emitted(adam_pipeline, tmp_path_factory) -> dict[str, Path]:
    """ADAM's emitted Python controller (what ``modelgen emit --lang python`` writes)."""
    from modelgen.emit import Target, emit

    folder = tmp_path_factory.mktemp("emitted") / "python"
    emit(adam_pipeline.law, Target.PYTHON, folder)
    return {"python": folder}


class FmuPlant:
    """The FMU stepped by fmpy's FMU2Slave: ``outputs()`` reads the sensed variables,
    ``step(u, h)`` holds the commands ``u`` over ``h`` [s]."""

    def __init__(self, path: Path, start: float, **parameters: float):
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import FMU2Slave

        md = read_model_description(str(path), validate=False)
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path)),
                             modelIdentifier=md.coSimulation.modelIdentifier,
                             instanceName="plant")
        self.fmu.instantiate()
        self.fmu.setupExperiment(tolerance=1e-7, startTime=start)
        self.fmu.enterInitializationMode()
        if parameters:
            self.fmu.setReal([self.vr[k] for k in parameters], list(parameters.values()))
        self.fmu.exitInitializationMode()
        self.t = start

    def read(self, names) -> np.ndarray:
        return np.array(self.fmu.getReal([self.vr[n] for n in names]))

    def step(self, names, u, h: float) -> None:
        self.fmu.setReal([self.vr[n] for n in names], list(u))
        self.fmu.doStep(currentCommunicationPoint=self.t, communicationStepSize=h)
        self.t += h

    def close(self) -> None:
        self.fmu.terminate()
        self.fmu.freeInstance()


def fmu_loop(path: Path, model, controller, experiment):
    """The sampled loop of :func:`modelgen.sim.simulate.simulate` with the FMU as the plant:
    the controller at every period, the FMU stepped ``output_substeps`` times per period
    (the simulator's output grid); returns a SimulationResult."""
    from modelgen.sim.simulate import FineOutput, SimulationResult

    coords, joints = model.coordinates, model.joint_names
    commands = [f"{j}_com" for j in joints]
    sensed = [*coords, *(f"{c}_dot" for c in coords), "f_n", "x", "y", "z"]
    n, nj, period = model.n, model.n_joints, experiment.period
    substeps = experiment.output_substeps
    plant = FmuPlant(path, -experiment.settle)
    rows = int(round((experiment.duration + experiment.settle) / period)) + 1
    ts = -experiment.settle + period * np.arange(rows)
    first = plant.read(sensed)
    reference = experiment.reference.resolve(first[2 * n + 1:])
    controller.reset(first[:nj], first[nj:n])
    keep = {key: [] for key in ("q", "qd", "f_n", "p", "u", "p_d", "f_d")}
    fine = []
    for k, t in enumerate(ts):
        y = plant.read(sensed)
        p_d, f_d = reference.p_d(t), reference.f_d(t)
        u = controller.step(t, y[:nj], y[nj:n], y[2 * n], p_d, f_d)
        for key, value in zip(keep, (y[:n], y[n:2 * n], y[2 * n], y[2 * n + 1:], u, p_d, f_d),
                              strict=True):
            keep[key].append(value)
        fine.append((t, y))
        if k == rows - 1:
            break
        for i in range(substeps):
            plant.step(commands, u, period / substeps)
            if i < substeps - 1:
                fine.append((t + period * (i + 1) / substeps, plant.read(sensed)))
    plant.close()
    fy = np.array([row[1] for row in fine])
    return SimulationResult(
        t=ts, q=np.array(keep["q"]), qd=np.array(keep["qd"]), f_n=np.array(keep["f_n"]),
        p=np.array(keep["p"]), theta_dot_com=np.array(keep["u"]), p_d=np.array(keep["p_d"]),
        f_d=np.array(keep["f_d"]), coordinates=tuple(coords), joint_names=tuple(joints),
        deflection_names=tuple(model.deflection_names), period=period,
        fine=FineOutput(np.array([row[0] for row in fine]), fy[:, :n], fy[:, n:2 * n],
                        fy[:, 2 * n], fy[:, 2 * n + 1:]))


@pytest.mark.needs_cc
@pytest.mark.slow
def test_fmpy_finds_no_problem_in_adam_s_fmu(fmu_file, tmp_path):
    from fmpy import read_model_description
    from fmpy.validation import validate_fmu

    from modelgen.compile import compiler

    assert validate_fmu(str(fmu_file)) == []
    md = read_model_description(str(fmu_file))
    assert md.fmiVersion == "2.0" and md.coSimulation is not None
    causality = {v.name: v.causality for v in md.modelVariables}
    assert [n for n, c in causality.items() if c == "input"] == [
        "theta1_com", "theta2_com", "theta4_com"]
    assert {"theta1", "dz5", "dz5_dot", "f_n", "x"} <= {n for n, c in causality.items()
                                                         if c == "output"}
    assert {"wall_stiffness", "wall_friction", "Lambda_theta4", "dy3_start"} <= {
        n for n, c in causality.items() if c == "parameter"}
    with zipfile.ZipFile(fmu_file) as archive:
        names = set(archive.namelist())
        archive.extractall(tmp_path)
    assert {"binaries/linux64/adam_plant.so", "sources/adam_plant.c", "sources/plant.c",
            "sources/fmu_interface.c", "sources/fmu_config.h", "sources/fmi2Functions.h"} <= names
    # the sources are complete, and the interface is warning-free on its own
    cc, sources = compiler(), tmp_path / "sources"
    for flags, source in ((["-std=c99"], "adam_plant.c"),
                          (["-std=c99", "-Wall", "-Wextra", "-pedantic", "-Werror"],
                           "fmu_interface.c")):
        done = subprocess.run([cc, *flags, "-fsyntax-only", source], cwd=sources,
                              capture_output=True, text=True, timeout=120, check=False)
        assert done.returncode == 0, done.stderr


@pytest.mark.needs_cc
@pytest.mark.slow
def test_the_fmu_in_a_loop_with_the_emitted_controller_matches_simulate(
        adam_pipeline, experiment, fmu_file, emitted):
    """The figures of merit (RMS and peak deflections, decay times, settled force, over the
    experiment's windows) of the FMU loop stepped by fmpy against those of the simulator's
    run of the same experiment (1.5 s of ``y``: the force steps to 10 N at t = 0), within
    1 %; and the force trajectories within 1 % of the step."""
    from modelgen.sim.controllers import make_controller
    from modelgen.sim.experiment_runs import merit_change
    from modelgen.sim.experiments import run_experiment
    from modelgen.sim.merit import figures_of_merit

    gains = experiment.resolved_gains(adam_pipeline.decomposition.free_deflections)
    model = adam_pipeline.model
    ours = run_experiment(model, make_controller("python", adam_pipeline, emitted, gains),
                          experiment)
    theirs = fmu_loop(fmu_file, model, make_controller("python", adam_pipeline, emitted, gains),
                      experiment)
    arguments = experiment.merit_arguments()
    base = figures_of_merit(ours, name=EXPERIMENT, **arguments)
    other = figures_of_merit(theirs, name=EXPERIMENT, **arguments)
    change, where = merit_change(base, other)
    assert change < 0.01, (where, base.as_dict()[where], other.as_dict()[where])
    assert other.as_dict()["f_n_peak"] > 1.0  # the loop pressed on the wall
    assert np.abs(theirs.f_n - ours.f_n).max() < 0.1
    assert np.abs(theirs.q - ours.q).max() < 1e-4


@pytest.mark.needs_cc
@pytest.mark.slow
def test_the_fmu_refuses_bad_parameters_and_steps(fmu_file):
    from fmpy.fmi1 import FMICallException

    with pytest.raises(FMICallException):
        FmuPlant(fmu_file, 0.0, wall_friction_band=0.0)
    # the wall moved 1 mm towards the arm, which starts touching it: f_n = k_e 1 mm
    plant = FmuPlant(fmu_file, 0.0, wall_stiffness=2e4, wall_offset=0.374)
    assert plant.read(["wall_stiffness"])[0] == 2e4
    assert plant.read(["f_n"])[0] == pytest.approx(20.0, rel=1e-6)
    with pytest.raises(FMICallException):  # fixed after initialization
        plant.fmu.setReal([plant.vr["wall_stiffness"]], [1e4])
    with pytest.raises(FMICallException):  # not the FMU's time
        plant.fmu.doStep(currentCommunicationPoint=1.0, communicationStepSize=0.01)
    with pytest.raises(FMICallException):  # an output is not set
        plant.fmu.setReal([plant.vr["f_n"]], [1.0])
    plant.close()


def test_export_fmu_checks_the_experiment_and_the_output_before_any_work(
        capsys, monkeypatch, tmp_path):
    import modelgen.model.derive as derive

    def no_derivation(*args, **kwargs):
        raise AssertionError("derived before the arguments were checked")

    monkeypatch.setattr(derive, "derive", no_derivation)
    out = tmp_path / "adam.fmu"
    line = cli_error(capsys, "export-fmu", ADAM, "--experiment", "nope", "-o", out)
    assert "no experiment named nope; known: y, z, z-suppressed" in line
    line = cli_error(capsys, "export-fmu", ADAM, "-o", tmp_path / "adam.zip")
    assert "must end in .fmu" in line
    out.write_text("mine")
    line = cli_error(capsys, "export-fmu", ADAM, "-o", out)
    assert "adam.fmu" in line and out.read_text() == "mine"
    link = tmp_path / "link.fmu"
    link.symlink_to(out)
    line = cli_error(capsys, "export-fmu", ADAM, "-o", link)
    assert "link.fmu" in line and out.read_text() == "mine"
    line = cli_error(capsys, "export-fmu", tmp_path / "none.yaml", "-o", tmp_path / "n.fmu")
    assert "none.yaml: file not found" in line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["adam.fmu", "link.fmu"]


@pytest.mark.needs_cc
@pytest.mark.slow
def test_the_ideal_drive_s_fmu_in_the_loop_matches_simulate(adam_pipeline, experiment,
                                                            emitted, tmp_path):
    """The ideal servo (joint rates the held commands, the deflection rates jumping at every
    change of the commands): the FMU loop against the simulator's, 0.5 s of ``y``."""
    from modelgen.sim.controllers import make_controller
    from modelgen.sim.drive import Drive
    from modelgen.sim.experiment_runs import merit_change
    from modelgen.sim.experiments import run_experiment
    from modelgen.sim.fmu_archive import plant_fmu
    from modelgen.sim.merit import figures_of_merit

    ideal = dataclasses.replace(experiment, drive=Drive.ideal(), duration=0.5)
    path = tmp_path / "ideal.fmu"
    path.write_bytes(plant_fmu(adam_pipeline.model, ideal).data)
    gains = ideal.resolved_gains(adam_pipeline.decomposition.free_deflections)
    model = adam_pipeline.model
    ours = run_experiment(model, make_controller("python", adam_pipeline, emitted, gains), ideal)
    theirs = fmu_loop(path, model, make_controller("python", adam_pipeline, emitted, gains),
                      ideal)
    arguments = ideal.merit_arguments()
    base = figures_of_merit(ours, name=EXPERIMENT, **arguments)
    change, where = merit_change(base, figures_of_merit(theirs, name=EXPERIMENT, **arguments))
    assert change < 0.01, where
    assert base.as_dict()["dy5_peak"] > 1e-5  # the jumps shook the links
    assert np.abs(theirs.q - ours.q).max() < 1e-4


def test_names_that_make_no_fmu_are_refused():
    from modelgen.errors import ModelgenError
    from modelgen.sim.fmu_archive import FmuError, model_identifier
    from modelgen.sim.fmu_description import FmuLayout, plant_variables

    assert model_identifier("adam") == "adam_plant"
    for name in ("a-b", "9arm", "x" * 43):
        with pytest.raises(FmuError, match="model identifier"):
            model_identifier(name)
    layout = FmuLayout(2, 1, True)
    arguments = dict(joints=("t1",), units={"t1": "rad", "x": "m"}, start_q=(0.0, 0.0),
                     start_qd=(0.0, 0.0), gains=(1.0,), wall=(1e4, 0, 1e-3, 0, 1, 0, 0.3))
    with pytest.raises(ModelgenError, match="two FMU variables would be named x: rename"):
        plant_variables(layout, coordinates=("t1", "x"), **arguments)
    arguments["units"] = {"t1": "rad", "dx": "m"}
    variables = plant_variables(layout, coordinates=("t1", "dx"), **arguments)
    assert [v.reference for v in variables] == list(range(layout.size))
    assert [v.name for v in variables][:8] == ["t1_com", "t1", "dx", "t1_dot", "dx_dot", "f_n",
                                               "x", "y"]
    assert variables[layout.wall].name == "wall_stiffness"
    assert variables[layout.gains].name == "Lambda_t1"


def test_the_command_is_in_the_help(capsys):
    with pytest.raises(SystemExit):
        cli.main(["export-fmu", "--help"])
    assert "--experiment" in capsys.readouterr().out


@pytest.mark.needs_cc
@pytest.mark.slow
def test_export_fmu_writes_the_same_fmu_again_over_its_own(capsys, fmu_file, tmp_path):
    """Without --experiment the file's first (y): the fixture's FMU, byte for byte."""
    out = tmp_path / "plant.fmu"
    assert cli.main(["export-fmu", str(ADAM), "-o", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "experiment y (velocity_servo drive, wall k_e 10000 N/m, mu 0.2)" in printed
    assert f"wrote {out} (FMI 2.0 co-simulation, model identifier adam_plant: 3 inputs, " \
           "18 outputs, 24 parameters" in printed
    assert out.read_bytes() == fmu_file.read_bytes()
    assert cli.main(["export-fmu", str(ADAM), "--experiment", "y", "-o", str(out)]) == 0
    assert out.read_bytes() == fmu_file.read_bytes()  # its own file replaced
