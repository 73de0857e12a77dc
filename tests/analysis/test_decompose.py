"""The automatic constrained/free decomposition (paper Section 3, Eqs. 7-8 and 26)."""

from __future__ import annotations

import math
import pickle
import time

import numpy as np
import pytest
import yaml
from helpers import task_decompose

import modelgen
from modelgen.analysis.constraint import Constraint
from modelgen.analysis.decompose import DEFAULT_THRESHOLD
from modelgen.errors import ConstraintError
from modelgen.model import catalogue
from modelgen.model.settings import DecompositionSettings, TaskSettings

FREE = ("theta1", "dz3", "dz5")
CONSTRAINED = ("theta2", "theta4", "dy3", "dy5")


@pytest.fixture(scope="module")
def adam() -> modelgen.Model:
    return modelgen.derive(catalogue.adam())


@pytest.fixture(scope="module")
def adam_split(adam: modelgen.Model) -> modelgen.Decomposition:
    return task_decompose(adam)  # constraint and nominal posture from arms/adam.yaml


def _tilted_adam(angle_deg: float, toward: str) -> modelgen.Model:
    """ADAM with joint 1's axis (the wall normal y) tilted by ``angle_deg`` toward the link
    frame's z axis (along the wall) or x axis (vertical)."""
    raw = yaml.safe_load((catalogue.ARMS_DIR / "adam.yaml").read_text())
    a = math.radians(angle_deg)
    axis = {"z": [0.0, math.cos(a), math.sin(a)], "x": [math.sin(a), math.cos(a), 0.0]}[toward]
    raw["chain"][0]["axis"] = axis
    raw["name"] = "adam_tilted"
    return modelgen.derive(modelgen.arm_from_dict(raw), use_cache=False)


# ---- ADAM (paper Eq. 26) ---------------------------------------------------------------------


def test_adam_split(adam_split: modelgen.Decomposition) -> None:
    d = adam_split
    assert d.constraint == "y - 0.375"
    assert set(d.free) == set(FREE) and set(d.constrained) == set(CONSTRAINED)
    assert d.free_joints == ("theta1",) and d.free_deflections == ("dz3", "dz5")
    assert d.constrained_joints == ("theta2", "theta4")
    assert d.constrained_deflections == ("dy3", "dy5")
    # index arrays into the model's coordinates (theta1 theta2 theta4 dy3 dz3 dy5 dz5)
    assert d.free_joint_indices.tolist() == [0]
    assert d.constrained_joint_indices.tolist() == [1, 2]
    assert d.free_deflection_indices.tolist() == [4, 6]
    assert d.constrained_deflection_indices.tolist() == [3, 5]
    assert d.free_indices.tolist() == [0, 4, 6]
    assert d.constrained_indices.tolist() == [1, 2, 3, 5]
    # joint 1's axis is the wall normal: its entry vanishes identically
    assert d.magnitudes["theta1"] < 1e-12
    assert d.raw_magnitudes["theta1"] < 1e-12
    # the z deflections feel only what the static sag across the arm's plane gives them
    assert d.magnitudes["dz3"] < 0.01 and d.magnitudes["dz5"] < 0.01
    for name in CONSTRAINED:
        assert d.magnitudes[name] > 5 * DEFAULT_THRESHOLD
    assert d.magnitudes["theta2"] == pytest.approx(1.0)
    assert d.magnitudes["dy3"] == pytest.approx(1.0)
    assert d.drives["theta1"] == ("dz3", "dz5")
    assert d.notes == ()
    assert d.n_samples == d.n_requested == 200
    # the nominal posture, brought back onto the wall after the static sag
    np.testing.assert_allclose(d.nominal, np.radians([0.0, 30.0, -30.0]), atol=1e-3)


def test_adam_samples_lie_on_the_wall(adam: modelgen.Model,
                                      adam_split: modelgen.Decomposition) -> None:
    d = adam_split
    wall = modelgen.Constraint("y - 0.375")
    Q = d.samples_q
    assert Q.shape == (d.n_samples, adam.n)
    p = np.array([adam.end_effector_position(q) for q in Q[::20]])
    np.testing.assert_allclose(p[:, 1], 0.375, atol=1e-9)
    # deflections at their static values under gravity (Eq. 10)
    for q in Q[::40]:
        e = modelgen.static_deflection(adam, q[:3])
        np.testing.assert_allclose(q[3:], e, atol=1e-10)
    np.testing.assert_allclose(d.samples_jphi[5], wall.jacobian(adam, Q[5]), atol=1e-14)
    # per sample, each group's largest normalised entry is 1
    norm = d.samples_normalised
    np.testing.assert_allclose(norm[:, :3].max(axis=1), 1.0)
    np.testing.assert_allclose(norm[:, 3:].max(axis=1), 1.0)
    # joint angles stay within +-2 range of the nominal posture
    spread = np.abs(Q[:, :3] - d.nominal).max()
    assert math.radians(10) < spread <= math.radians(40)


def test_adam_inertia_coupling(adam: modelgen.Model, adam_split: modelgen.Decomposition) -> None:
    """Eqs. 7-8 neglect the inertia coupling between the subsystems: for ADAM it is exactly
    zero at zero deflections (the arm's plane contains the wall normal) and below 1e-3 with
    the static sag."""
    assert 0.0 < adam_split.inertia_coupling < 1e-3
    assert adam_split.inertia_coupling_pair is not None
    a, b = adam_split.inertia_coupling_pair
    assert a in CONSTRAINED and b in FREE
    rigid = task_decompose(adam, deflections="zero")
    assert set(rigid.free) == set(FREE)
    assert rigid.inertia_coupling < 1e-12
    # within the free subsystem theta1 is strongly coupled to the z deflections
    i, k = adam.coordinates.index("theta1"), adam.coordinates.index("dz3")
    assert adam_split.coupling[i, k] > 0.5


def test_adam_is_fast_and_deterministic(adam: modelgen.Model,
                                        adam_split: modelgen.Decomposition) -> None:
    start = time.perf_counter()
    again = task_decompose(adam)
    assert time.perf_counter() - start < 1.0
    np.testing.assert_array_equal(again.samples_q, adam_split.samples_q)
    other = task_decompose(adam, seed=5, samples=60, range_deg=30)
    assert set(other.free) == set(FREE)
    assert not np.array_equal(other.samples_q[1:], adam_split.samples_q[1:60])


def test_explicit_constraint_and_nominal(adam: modelgen.Model) -> None:
    d = task_decompose(adam, modelgen.Constraint.plane([0, 1, 0], 0.375),
                           nominal={"theta2": math.radians(30), "theta4": math.radians(-30)})
    assert set(d.free) == set(FREE)
    d = task_decompose(adam, "y - 0.375", nominal=np.radians([0, 25, -20]), samples=30)
    assert set(d.free) == set(FREE)


def test_the_task_is_given_as_arguments(adam: modelgen.Model,
                                       adam_split: modelgen.Decomposition) -> None:
    """The constraint, the nominal posture and the options are arguments; nothing is read
    from the arm file (the pipeline passes the task's)."""
    task = adam.arm.task
    same = modelgen.decompose(adam, Constraint.from_task(task), nominal=task.nominal,
                              options=task.decomposition)
    np.testing.assert_array_equal(same.samples_q, adam_split.samples_q)
    mine = TaskSettings.from_task(
        {"constraint": "y - 0.37", "nominal_posture_deg": {"theta2": 25, "theta4": -25},
         "decomposition": {"samples": 12, "range_deg": 10, "threshold": 0.1, "seed": 4}},
        joint_names=adam.joint_names)
    d = modelgen.decompose(adam, Constraint.from_task(mine), nominal=mine.nominal,
                           options=mine.decomposition)
    assert (d.constraint, d.n_requested, d.range_deg, d.threshold, d.seed) == \
        ("y - 0.37", 12, 10.0, 0.1, 4)
    assert set(d.free) == set(FREE)
    fewer = DecompositionSettings(samples=5, threshold=0.2, range_deg=10, seed=4)
    assert modelgen.decompose(adam, "y - 0.37", nominal=mine.nominal,
                              options=fewer).n_requested == 5
    defaults = modelgen.decompose(adam, "y - 0.375", nominal=task.nominal,
                                  options=DecompositionSettings())
    assert (defaults.n_requested, defaults.range_deg, defaults.threshold, defaults.seed) == \
        (200, 20.0, DEFAULT_THRESHOLD, 0)
    with pytest.raises(ConstraintError, match="no constraint given"):
        modelgen.decompose(adam, None, nominal=task.nominal, options=DecompositionSettings())
    with pytest.raises(TypeError):
        modelgen.decompose(adam, "y - 0.375")  # type: ignore[call-arg]


def test_the_arms_task_settings_are_the_settings(adam: modelgen.Model,
                                                 adam_split: modelgen.Decomposition) -> None:
    """Reproducer: ``decompose(model, wall, settings=arm.task)`` raised AttributeError: the
    arm's TaskSettings and the one decompose took were two classes of one name."""
    assert isinstance(adam.arm.task, TaskSettings)
    assert TaskSettings.from_arm(adam.arm) is adam.arm.task
    d = modelgen.decompose(adam, "y - 0.375", nominal=adam.arm.task.nominal,
                           options=adam.arm.task.decomposition)
    np.testing.assert_array_equal(d.samples_q, adam_split.samples_q)
    with pytest.raises(ConstraintError, match="options must be decomposition settings.*dict"):
        modelgen.decompose(adam, "y - 0.375", nominal={}, options={"samples": 5})


# ---- tilted joint axis: "close to zero" ------------------------------------------------------


def test_tilted_axis_slightly_is_still_free() -> None:
    """Tilting joint 1's axis toward z by a gives j_phi_theta1 ~ sin(a) times the lever of
    joint 2: with the default threshold 0.05 it switches at asin(0.05) = 2.87 deg."""
    d = task_decompose(_tilted_adam(1.0, "z"), "y - 0.375")
    assert set(d.free) == set(FREE)
    assert d.magnitudes["theta1"] == pytest.approx(math.sin(math.radians(1.0)), rel=0.05)


@pytest.mark.slow
def test_tilted_axis_far_is_constrained() -> None:
    d = task_decompose(_tilted_adam(30.0, "z"), "y - 0.375")
    assert "theta1" in d.constrained_joints
    assert d.magnitudes["theta1"] == pytest.approx(0.5, rel=0.05)
    # the z deflections stay free, but no free joint is left to damp them
    assert d.free_deflections == ("dz3", "dz5")
    assert any("driven by no free joint" in note for note in d.notes)
    # a larger threshold, set by the user, takes joint 1 back into the free subsystem
    assert "theta1" in task_decompose(_tilted_adam(30.0, "z"), "y - 0.375",
                                          threshold=0.6).free_joints


@pytest.mark.parametrize("angle, free", [(2.5, True), (3.2, False)])
def test_tilt_switches_at_asin_threshold(angle: float, free: bool) -> None:
    d = task_decompose(_tilted_adam(angle, "z"), "y - 0.375")
    assert ("theta1" in d.free_joints) is free


def test_tilt_toward_vertical() -> None:
    """Tilting toward x matters only through theta1 != 0 (the tip's z): joint 1 stays free to
    about 9 deg, and at 30 deg nothing is free."""
    assert set(task_decompose(_tilted_adam(5.0, "x"), "y - 0.375").free) == set(FREE)
    assert task_decompose(_tilted_adam(30.0, "x"), "y - 0.375").free == ()


# ---- planar arms: no free subsystem ----------------------------------------------------------


@pytest.mark.parametrize("expr, nominal", [
    ("x - 0.6", None), ("x - 0.6", [-0.5, 1.2]), ("x + 0.5*y - 0.5", None), ("-y - 0.3", None),
])
def test_planar_arm_has_no_free_subsystem(expr: str, nominal: list | None) -> None:
    model = modelgen.derive(catalogue.planar_two_link())
    d = task_decompose(model, expr, nominal=nominal)
    assert d.free == ()
    assert d.constrained == model.coordinates
    assert d.inertia_coupling == 0.0 and d.inertia_coupling_pair is None
    assert any("no free subsystem" in note for note in d.notes)


def test_spatial_chain_consistency_notes() -> None:
    model = modelgen.derive(catalogue.flexible_chain(3))
    d = task_decompose(model, "z - 0.3")
    assert "theta1" in d.free_joints
    assert d.inertia_coupling > 0.1
    assert any("poor approximation" in note for note in d.notes)
    assert any("near the threshold" in note for note in d.notes)


# ---- report and picture ----------------------------------------------------------------------


def test_table_and_report(adam_split: modelgen.Decomposition) -> None:
    table = adam_split.table()
    lines = table.splitlines()
    assert lines[0].split() == ["coordinate", "kind", "unit", "max", "|j_phi|", "max",
                                "normalised", "class"]
    assert len(lines) == 2 + 7
    rows = {line.split()[0]: line.split() for line in lines[2:]}
    assert rows["theta1"][1:3] == ["joint", "m/rad"] and rows["theta1"][-1] == "free"
    assert rows["dy3"][1:3] == ["bending", "m/m"] and rows["dy3"][-1] == "constrained"
    assert float(rows["theta2"][4]) == pytest.approx(1.0)
    report = adam_split.report()
    assert "free          theta1, dz3, dz5" in report
    assert "constrained   theta2, theta4, dy3, dy5" in report
    assert "theta1 drives dz3, dz5" in report


def test_plot(adam_split: modelgen.Decomposition, tmp_path) -> None:
    out = adam_split.plot(tmp_path / "fig" / "jphi.png")
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # the path runs along the wall's horizontal direction z, theta1's column stays zero
    assert "(0, 0, 1)" in adam_split.path_label
    assert len(adam_split.path_s) >= 21
    assert adam_split.path_s.min() < -0.1 and adam_split.path_s.max() > 0.1
    assert np.abs(adam_split.path_jphi[:, 0]).max() < 1e-12
    assert np.abs(adam_split.path_jphi[:, 1]).min() > 0.5


def test_the_path_is_computed_when_asked_for_and_pickles_as_data(adam_split) -> None:
    """A decomposition pickles (its path computed first), and the path it gives then is the
    one computed in place."""
    again = pickle.loads(pickle.dumps(adam_split))
    for name in ("path_s", "path_q", "path_jphi"):
        np.testing.assert_array_equal(getattr(again, name), getattr(adam_split, name))
    assert again.path_label == adam_split.path_label
    assert again.free == adam_split.free


# ---- bad input -------------------------------------------------------------------------------


@pytest.mark.parametrize("kwargs, problem", [
    ({"threshold": 0}, "threshold: must be between 0 and 1"),
    ({"threshold": 1.5}, "threshold: must be between 0 and 1"),
    ({"threshold": 1.0}, "threshold"),
    ({"range_deg": 0}, "range_deg: must be positive and at most 180"),
    ({"range_deg": -5}, "range_deg: must be positive"),
    ({"range_deg": float("inf")}, "range_deg: must be finite"),
    ({"samples": 0}, "samples: must be an integer >= 1 and <= 100000"),
    ({"deflections": "rigid"}, "'zero' or 'static'"),
    ({"nominal": [0.0, 0.1]}, "3 finite joint angles"),
    ({"nominal": {"theta9": 0.1}}, "unknown joints"),
])
def test_bad_settings(adam: modelgen.Model, kwargs: dict, problem: str) -> None:
    with pytest.raises(ConstraintError) as info:
        task_decompose(adam, "y - 0.375", **kwargs)
    assert problem in str(info.value)


def test_unreachable_constraint(adam: modelgen.Model) -> None:
    with pytest.raises(ConstraintError, match="no sampled configuration reaches the "
                                              "constraint 'y - 5'"):
        task_decompose(adam, "y - 5", samples=20)


@pytest.mark.parametrize("expr, problem", [
    ("y - ", "does not parse"), ("w - 1", "unknown name 'w'"),
    ("__import__('os')", "unknown function '__import__'"), ("1 + 2", "is constant"),
])
def test_bad_expression_strings(adam: modelgen.Model, expr: str, problem: str) -> None:
    with pytest.raises(ConstraintError, match="constraint") as info:
        task_decompose(adam, expr)
    assert problem in str(info.value)


def test_no_constraint_anywhere() -> None:
    model = modelgen.derive(catalogue.planar_two_link())
    with pytest.raises(ConstraintError, match="no constraint given"):
        modelgen.decompose(model, None, nominal={}, options=DecompositionSettings())


def test_path_falls_back_to_joint_space_when_the_line_is_out_of_reach(
        adam: modelgen.Model) -> None:
    d = task_decompose(adam, samples=5, direction=(0, 0, 1), path_length=50.0)
    assert d.path_label.startswith("joint-space path parameter s [rad]")
    assert len(d.path_s) >= 5
    p = np.array([adam.end_effector_position(q) for q in d.path_q])
    np.testing.assert_allclose(p[:, 1], 0.375, atol=1e-9)
