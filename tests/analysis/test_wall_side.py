"""The wall's sign: the arm lives on the side phi < 0. A constraint with the other sign is refused
with the expression to write; the experiments' wall is the task's plane, never restated with
another normal."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml
from helpers import cli_error, task_decompose

import modelgen
from modelgen import arm_from_dict, load_arm
from modelgen.analysis.constraint import Constraint
from modelgen.analysis.wall_side import arm_points, check_side
from modelgen.errors import ConstraintError, ExperimentError
from modelgen.model import catalogue
from modelgen.model.catalogue import ARMS_DIR
from modelgen.model.settings import TaskConstraintError
from modelgen.pipeline import build_pipeline
from modelgen.sim.experiment_file import experiments_from_dict, load_experiments
from modelgen.sim.experiment_sections import wall_plane

ADAM = ARMS_DIR / "adam.yaml"
PLANAR2 = ARMS_DIR / "planar2.yaml"
ADAM_NOMINAL = np.radians([0.0, 30.0, -30.0])


def _arm_with_task(path: Path, tmp_path: Path, task_line: str) -> Path:
    text = path.read_text(encoding="utf-8")
    old = next(line for line in text.splitlines() if line.startswith("  constraint:"))
    out = tmp_path / path.name
    out.write_text(text.replace(old, f"  {task_line}"), encoding="utf-8")
    return out


# ---- the side of the arm ----------------------------------------------------------------------


@pytest.mark.parametrize(("path", "theta"), [(ADAM, ADAM_NOMINAL),
                                             (PLANAR2, np.radians([30.0, -60.0]))])
def test_the_shipped_arms_are_on_the_free_side(path, theta):
    arm = load_arm(path)
    check_side(modelgen.derive(arm), Constraint.from_task(arm.task, arm.source), theta,
               task_field="task.constraint")


def test_a_wrong_side_task_constraint_is_refused_with_the_corrected_sign(tmp_path, capsys):
    path = _arm_with_task(ADAM, tmp_path, 'constraint: "z + 0.3"')
    model = modelgen.derive(load_arm(path))
    with pytest.raises(TaskConstraintError) as info:
        task_decompose(model)
    err = info.value
    assert err.source == str(path) and err.field == "task.constraint"
    assert "has the wrong sign" in str(err) and "phi = 0.3 > 0" in str(err)
    assert "Write '-z - 0.3' instead" in str(err)
    line = cli_error(capsys, "decompose", str(path))
    assert f"{path}: task.constraint: constraint 'z + 0.3' has the wrong sign" in line
    assert "'-z - 0.3'" in line


def test_the_pipeline_refuses_the_restated_wrong_sign_of_adams_wall(tmp_path):
    path = _arm_with_task(ADAM, tmp_path, 'constraint: "0.375 - y"')
    with pytest.raises(TaskConstraintError, match="Write 'y - 0.375' instead"):
        build_pipeline(path)


def test_a_wrong_side_plane_gives_the_normal_and_offset_to_write(tmp_path):
    path = _arm_with_task(ADAM, tmp_path, "plane: {normal: [0, -1, 0], offset: -0.375}")
    with pytest.raises(TaskConstraintError) as info:
        task_decompose(modelgen.derive(load_arm(path)))
    assert info.value.field == "task.plane"
    assert "Write 'plane: {normal: [0, 1, 0], offset: 0.375}' instead" in str(info.value)


def test_a_wrong_side_constraint_argument_is_a_constraint_error(capsys, adam_model):
    model = adam_model
    with pytest.raises(ConstraintError) as info:
        task_decompose(model, "0.375 - y")
    assert not isinstance(info.value, TaskConstraintError)
    assert "Write 'y - 0.375' instead" in str(info.value)
    line = cli_error(capsys, "decompose", str(ADAM), "--constraint", "0.375 - y")
    assert "wrong sign" in line


def test_a_side_that_cannot_be_decided_is_refused():
    model = modelgen.derive(catalogue.adam())  # ADAM's stations lie in z = 0 at this posture
    with pytest.raises(ConstraintError, match="cannot be decided: at the nominal posture the "
                                              "base and every station"):
        check_side(model, Constraint("z"), ADAM_NOMINAL)
    with pytest.raises(ConstraintError, match="phi is not finite at the arm's base"):
        check_side(model, Constraint("log(z) + x"), ADAM_NOMINAL)  # z = 0 throughout


def test_with_the_base_on_the_surface_the_farthest_point_decides():
    model = modelgen.derive(catalogue.planar_two_link())
    theta = [0.0, 0.0]  # stretched along +x, the base on the plane x = 0
    check_side(model, Constraint("-x"), theta)
    with pytest.raises(ConstraintError, match="Write '-x' instead"):
        check_side(model, Constraint("x"), theta)


def test_a_hand_slightly_across_the_plane_does_not_decide(planar_model):
    model = planar_model
    d = task_decompose(model, "x - 0.6")  # a station lies just past x = 0.6 here
    points = arm_points(model, d.nominal[:model.n_joints])
    assert max(p.position[0] for p in points) > 0.6


def test_curved_surfaces_use_the_same_rule():
    model = modelgen.derive(catalogue.adam())
    check_side(model, Constraint("x**2 + y**2 + z**2 - 4"), ADAM_NOMINAL)  # inside a sphere
    with pytest.raises(ConstraintError, match=r"Write 'x\*\*2 \+ y\*\*2 \+ z\*\*2 - 4'"):
        check_side(model, Constraint("4 - x**2 - y**2 - z**2"), ADAM_NOMINAL)


# ---- the experiments' wall is the task's plane ------------------------------------------------


def test_experiments_without_normal_and_offset_take_the_tasks_plane():
    adam = load_experiments(ARMS_DIR / "adam-experiments.yaml")
    for exp in adam.values():
        assert exp.wall.normal == (0.0, 1.0, 0.0) and exp.wall.offset == 0.375
        assert exp.wall.stiffness == 1.0e4 and exp.wall.friction == 0.2
    planar = load_experiments(ARMS_DIR / "planar2-experiments.yaml")
    for exp in planar.values():
        assert exp.wall.normal == (1.0, 0.0, 0.0) and exp.wall.offset == pytest.approx(0.85)
    given = load_experiments(ARMS_DIR / "adam-experiments.yaml",
                             constraint=Constraint("2*y - 0.8"))
    assert given["y"].wall.normal == (0.0, 1.0, 0.0)
    assert given["y"].wall.offset == pytest.approx(0.4)


def _data(**wall) -> dict:
    data = yaml.safe_load((ARMS_DIR / "adam-experiments.yaml").read_text(encoding="utf-8"))
    data["arm"] = str(ADAM)
    data["defaults"]["wall"].update(wall)
    return data


def test_a_restated_wall_must_be_the_tasks_plane_and_side():
    same = experiments_from_dict(_data(normal=[0, 2, 0], offset=0.375))
    assert same["y"].wall.normal == (0.0, 1.0, 0.0)
    with pytest.raises(ExperimentError) as info:
        experiments_from_dict(_data(normal=[0, -1, 0], offset=-0.375), source="e.yaml")
    message = str(info.value)
    assert message.startswith("e.yaml: experiments.y.wall.normal: normal [0, -1, 0], offset "
                              "-0.375 does not match")
    assert "the same plane with the other side free" in message
    assert "'y - 0.375' (normal [0, 1, 0], offset 0.375)" in message
    with pytest.raises(ExperimentError, match="experiments.y.wall.normal: .* a different plane"):
        experiments_from_dict(_data(normal=[1, 0, 0], offset=0.375))
    with pytest.raises(ExperimentError, match="experiments.y.wall.offset: .* a different plane"):
        experiments_from_dict(_data(normal=[0, 1, 0], offset=0.4))


def test_the_wall_needs_a_plane():
    data = _data()
    del data["arm"]
    with pytest.raises(ExperimentError, match="experiments.y.wall.normal: missing: give the "
                                              "wall's 'normal' and 'offset', or the arm file"):
        experiments_from_dict(data)
    assert experiments_from_dict(data, constraint=Constraint("y - 0.375"))["y"].wall.offset \
        == 0.375
    alone = _data(normal=[0, 1, 0], offset=0.3)
    del alone["arm"]
    alone = experiments_from_dict(alone)
    assert alone["y"].wall.offset == 0.3   # no task to compare with: taken as given
    with pytest.raises(ExperimentError, match="experiments.y.wall: the task's constraint "
                                              "'x\\*\\*2 \\+ y\\*\\*2 - 1' is not a fixed plane"):
        experiments_from_dict(data, constraint=Constraint("x**2 + y**2 - 1"))
    with pytest.raises(ExperimentError, match="not a fixed plane"):
        experiments_from_dict(data, constraint=Constraint("y - 0.375 - 0.01*t"))
    data["arm"] = "missing.yaml"
    with pytest.raises(ExperimentError, match="arm: the wall's plane comes from the arm file's "
                                              "task.constraint, which cannot be read"):
        experiments_from_dict(data, base_dir=Path("/nonexistent"))


def test_wall_plane_inverts_constraint_plane():
    for normal, offset in (([0, 1, 0], 0.375), ([1, -2, 2], -0.3), ([0, 0, -1], 0.0)):
        n, d = wall_plane(Constraint.plane(normal, offset))
        np.testing.assert_allclose(n, np.array(normal) / np.linalg.norm(normal), atol=1e-15)
        assert d == pytest.approx(offset, abs=1e-15)


def test_simulate_checks_the_experiments_wall_against_the_pipelines_constraint(tmp_path, capsys):
    experiments = tmp_path / "planar2-experiments.yaml"  # no 'arm:': reproduce gives the task
    experiments.write_text(
        "defaults:\n  duration: 3.0\n  period: 0.01\n"
        "  wall: {normal: [-1, 0, 0], offset: -0.85, stiffness: 10000.0}\n"
        "  drive: {type: velocity_servo, gains: {theta1: 200.0, theta2: 100.0}}\n"
        "  initial: {joints_deg: {theta1: 30.0, theta2: -60.0}}\n"
        "experiments:\n  force: {}\n", encoding="utf-8")
    line = cli_error(capsys, "simulate", str(PLANAR2), "--experiments", str(experiments),
                     "--experiment", "force", "--out", str(tmp_path / "out"))
    assert f"{experiments}: experiments.force.wall.normal:" in line
    assert "the other side free" in line and "'x - 0.85'" in line


def test_arm_from_dict_arms_keep_working_with_a_task_plane():
    data = yaml.safe_load(PLANAR2.read_text(encoding="utf-8"))
    data["task"] = {"plane": {"normal": [2, 0, 0], "offset": 0.85},
                    "nominal_posture_deg": {"theta1": 30, "theta2": -60}}
    model = modelgen.derive(arm_from_dict(data))
    assert task_decompose(model).constrained == model.coordinates
