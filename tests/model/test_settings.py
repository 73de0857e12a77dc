"""The task and controller sections are typed and validated when the arm file is loaded: a typo
fails in ``load_arm`` with the field path and a suggestion, and through the CLI as one line."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from helpers import cli_error

import modelgen
from modelgen import ArmError, load_arm
from modelgen.control import Gains, build_control_law, default_limits
from modelgen.errors import ConstraintError, FieldError
from modelgen.model import catalogue
from modelgen.model.reader import FieldReader
from modelgen.model.settings import (
    ControllerSettings,
    DecompositionSettings,
    Plane,
    TaskConstraintError,
    TaskSettings,
    read_controller,
    read_task,
)
from modelgen.pipeline import build_pipeline

ADAM = Path(__file__).resolve().parents[2] / "arms" / "adam.yaml"
JOINTS = ("theta1", "theta2", "theta4")
DEFLECTIONS = ("dy3", "dz3", "dy5", "dz5")


def _adam(tmp_path: Path, old: str, new: str) -> Path:
    text = ADAM.read_text(encoding="utf-8")
    assert text.count(old) == 1, old
    path = tmp_path / "arm.yaml"
    path.write_text(text.replace(old, new), encoding="utf-8")
    return path


# ---- typos and bad values fail in load_arm, naming the field ---------------------------------


@pytest.mark.parametrize(("old", "new", "field", "problem"), [
    ("  K_fi: 0.0 ", "  K_fii: 0.0 ", "controller.K_fii", "did you mean 'K_fi'?"),
    ("  nominal_posture_deg:", "  nominal_posture_dg:", "task.nominal_posture_dg",
     "did you mean 'nominal_posture_deg'?"),
    ("  nominal_posture_deg:", "  decompositon: {samples: 10}\n  nominal_posture_deg:",
     "task.decompositon", "did you mean 'decomposition'?"),
    ("Lambda: {theta1: 300.0,", "Lambda: {theta_1: 300.0,", "controller.Lambda.theta_1",
     "unknown joint (did you mean 'theta1'?)"),
    ("  K_v: 0.0 ", "  K_v: {dy3: 1.0, dz33: 2.0} ", "controller.K_v.dz33",
     "unknown deflection (did you mean 'dz3'?)"),
    ("  K_tp: 4.0 ", "  K_tp: [4.0, 4.0] ", "controller.K_tp", "must have 3 entries"),
    ("Lambda: {theta1: 300.0, theta2: 300.0, theta4: 75.0}", "Lambda: [300.0, 75.0]",
     "controller.Lambda", "must have 3 entries, one per joint"),
    ("  K_fp: 0.4 ", "  K_fp: .inf ", "controller.K_fp", "must be finite, got inf"),
    ("  period: 0.01 ", "  period: -0.01 ", "controller.period", "must be positive"),
    ("  law: simplified ", "  law: ful ", "controller.law", "did you mean 'full'?"),
    ('constraint: "y - 0.375"', 'constraint: "y - 0.375 +"', "task.constraint",
     "does not parse"),
    ("  nominal_posture_deg: {theta1: 0,", "  nominal_posture_deg: {theta7: 0,",
     "task.nominal_posture_deg.theta7", "unknown joint"),
    ("  nominal_posture_deg:", "  decomposition: {samples: 0}\n  nominal_posture_deg:",
     "task.decomposition.samples", "integer >= 1 and <= 100000"),
    ("  nominal_posture_deg:", "  decomposition: {range_deg: 181}\n  nominal_posture_deg:",
     "task.decomposition.range_deg", "at most 180"),
    ("  nominal_posture_deg:", "  decomposition: {threshold: 1.0}\n  nominal_posture_deg:",
     "task.decomposition.threshold", "between 0 and 1"),
])
def test_a_mistake_in_task_or_controller_fails_in_load_arm(tmp_path, capsys, old, new, field,
                                                           problem):
    path = _adam(tmp_path, old, new)
    with pytest.raises(ArmError) as info:
        load_arm(path)
    err = info.value
    assert (err.source, err.field) == (str(path), field)
    assert problem in err.problem
    line = cli_error(capsys, "derive", path)
    assert line.startswith(f"modelgen: error: {path}: {field}: ") and problem in line


def test_task_errors_are_constraint_errors_too(tmp_path):
    with pytest.raises(ConstraintError):
        load_arm(_adam(tmp_path, '"y - 0.375"', '"w - 1"'))


def test_wrong_kinds_of_sections(tmp_path):
    for section, raw, problem in (("task", "[1, 2]", "must be a mapping, got list"),
                                  ("controller", "3", "must be a mapping, got int 3")):
        text = ADAM.read_text(encoding="utf-8").replace(f"\n{section}:", f"\nold_{section}:")
        text = text.replace(f"old_{section}:", f"{section}: {raw}\nignored_{section}:")
        path = tmp_path / "arm.yaml"
        path.write_text(text.split(f"ignored_{section}:")[0], encoding="utf-8")
        with pytest.raises(ArmError, match=f"{section}: {problem}"):
            load_arm(path)


# ---- the typed settings ---------------------------------------------------------------------


def test_adam_settings_are_typed():
    arm = load_arm(ADAM)
    task, ctl = arm.task, arm.controller
    assert isinstance(task, TaskSettings) and isinstance(ctl, ControllerSettings)
    assert task.expression == "y - 0.375" and task.plane is None
    assert task.constraint_field == "task.constraint"
    assert task.nominal == pytest.approx({"theta1": 0.0, "theta2": math.radians(30),
                                          "theta4": math.radians(-30)})
    assert task.decomposition == DecompositionSettings()
    assert ctl.period == 0.01 and ctl.law == "simplified"
    assert ctl.Lambda == (300.0, 300.0, 75.0) and ctl.joints == JOINTS
    assert ctl.K_tp == (4.0, 4.0, 4.0) and ctl.K_fp == 0.4
    assert ctl.theta_limit == {} and ctl.force_limit is None  # defaults come later
    assert "Lambda" in ctl.given and "theta_limit" not in ctl.given  # the keys as given
    assert len(arm.fingerprint()) == 64
    data = arm.to_dict()
    assert data["task"]["expression"] == "y - 0.375" and data["controller"]["period"] == 0.01


def test_a_plane_is_kept_with_its_expression():
    task = read_task({"plane": {"normal": [0, 2, 0], "offset": 0.375}})
    assert task.plane == Plane((0.0, 2.0, 0.0), 0.375)
    assert task.expression == "y - 0.375" and task.constraint_field == "task.plane"
    assert modelgen.Constraint.from_task(task) == modelgen.Constraint("y - 0.375")


def test_limits_are_kept_as_given_and_defaults_applied_with_the_law():
    ctl = read_controller({"period": 0.01, "Lambda": 1.0, "theta_limit": {"theta2": 1.5},
                           "integrator_limit": {"force": 7.0}}, joints=JOINTS,
                          deflections=DEFLECTIONS)
    assert ctl.theta_limit == {"theta2": 1.5} and ctl.integrator_limit == {"force": 7.0}
    gains = Gains.from_settings(ctl, free_deflections=("dz3",),
                                defaults=default_limits(catalogue.adam()))
    assert gains.theta_limit == (6.28, 1.5, 6.28)
    assert gains.integrator_limit == (22.5, 7.0, 3.94)
    assert gains.Lambda == (1.0, 1.0, 1.0)


def test_deflection_gains_wait_for_the_decomposition():
    ctl = read_controller({"period": 0.01, "Lambda": 1.0, "K_v": {"dz3": 32.0}, "K_p": [1, 2]},
                          joints=JOINTS, deflections=DEFLECTIONS, source="arm.yaml")
    assert ctl.deflection_gains("K_v", ("dz3", "dz5")) == (32.0, 0.0)
    assert ctl.deflection_gains("K_p", ("dz3", "dz5")) == (1.0, 2.0)
    with pytest.raises(ArmError, match=r"arm.yaml: controller.K_v.dz3: 'dz3' is not a free "
                                       r"deflection of this decomposition \(free: dy5\)"):
        ctl.deflection_gains("K_v", ("dy5",))
    with pytest.raises(ArmError, match="controller.K_p: must have 1 entries"):
        ctl.deflection_gains("K_p", ("dy5",))


def test_the_law_takes_the_settings_as_an_argument():
    pipe = build_pipeline(ADAM)
    settings = pipe.arm.controller.with_overrides({"K_fp": 0.8, "K_v": 32.0})
    law = build_control_law(pipe.model, pipe.constraint, pipe.decomposition, settings=settings)
    assert law.gains.K_fp == 0.8 and set(law.gains.K_v) == {32.0}
    assert pipe.law.gains.K_fp == 0.4  # the arm's own settings are unchanged
    with pytest.raises(ArmError, match="controller.K_fii: unknown key"):
        pipe.arm.controller.with_overrides({"K_fii": 1.0})


def test_an_arm_without_controller_loads_and_the_law_says_what_is_missing():
    arm = catalogue.planar_two_link()
    assert arm.controller is None
    with pytest.raises(ArmError, match="controller: missing"):
        Gains.from_settings(arm.controller, free_deflections=())


def test_decomposition_options_given_in_python_are_checked_with_the_same_bounds():
    assert DecompositionSettings.checked(samples=5).samples == 5
    with pytest.raises(TaskConstraintError, match="decomposition.samples: must be an integer"):
        DecompositionSettings.checked(samples=100_001, path="decomposition")


# ---- the reader -----------------------------------------------------------------------------


def test_the_reader_raises_its_error_class_with_suggestions():
    class MyError(FieldError):
        pass

    r = FieldReader("f.yaml", MyError)
    with pytest.raises(MyError, match=r"f.yaml: a.colour: unknown key \(did you mean "
                                      r"'color'\?\); allowed: color, size"):
        r.mapping({"colour": 1}, "a", {"color", "size"})
    assert r.per_name([1, 2], "g", ("p", "q")) == {"p": 1.0, "q": 2.0}
    assert r.per_name(3, "g", ("p", "q")) == {"p": 3.0, "q": 3.0}
    with pytest.raises(MyError, match="g: missing entries for q"):
        r.per_name({"p": 1}, "g", ("p", "q"))
    with pytest.raises(MyError, match="the integer is too large"):
        r.number(10**400, "n")
