"""Experiments as data: the ADAM file, validation messages, profiles, initial states, runs."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from modelgen import derive
from modelgen.errors import ExperimentError, ModelgenError
from modelgen.model.catalogue import ARMS_DIR, adam
from modelgen.sim.drive import DriveKind
from modelgen.sim.experiment_data import Change, Profile
from modelgen.sim.experiment_file import experiments_from_dict, load_experiments
from modelgen.sim.experiments import initial_state, run_experiment

ADAM_EXPERIMENTS = ARMS_DIR / "adam-experiments.yaml"


@pytest.fixture(scope="module")
def model():
    return derive(adam(), use_cache=False)


@pytest.fixture(scope="module")
def experiments():
    return load_experiments(ADAM_EXPERIMENTS)


def _data():
    """The ADAM experiments, their ``arm:`` made absolute (the data is written elsewhere)."""
    data = yaml.safe_load(ADAM_EXPERIMENTS.read_text(encoding="utf-8"))
    data["arm"] = str(ARMS_DIR / data["arm"])
    data.pop("compare")   # it names the file's experiments, which tests replace
    return data


def _write(tmp_path: Path, data) -> Path:
    path = tmp_path / "bad-experiments.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    return path


# ---- the ADAM file -----------------------------------------------------------------------------


def test_adam_file_holds_the_three_experiments_of_the_paper(experiments):
    assert list(experiments) == ["y", "z", "z-suppressed", "z-suppressed-sensed",
                                 "z-suppressed-static"]
    for exp in experiments.values():
        assert exp.duration == 3.0 and exp.period == 0.01
        assert exp.wall.normal == (0.0, 1.0, 0.0)
        assert (exp.wall.offset, exp.wall.stiffness, exp.wall.friction,
                exp.wall.friction_band) == (0.375, 1e4, 0.2, 1e-3)
        assert exp.drive.kind is DriveKind.VELOCITY_SERVO
        assert dict(exp.drive.gains) == {"theta1": 300.0, "theta2": 300.0, "theta4": 75.0}
        joints = dict(exp.initial.joints)
        assert joints["theta1"] == 0.0
        assert joints["theta2"] == pytest.approx(math.radians(30))
        assert joints["theta4"] == pytest.approx(math.radians(-30))
        assert exp.initial.deflections is None and exp.initial.touch
        assert exp.arm_path is not None and exp.arm_path.resolve() == ARMS_DIR / "adam.yaml"
    y, z, zs = experiments["y"], experiments["z"], experiments["z-suppressed"]
    assert y.settle == 0.0 and z.settle >= 2.0 and zs.settle == z.settle
    assert y.sensors is None and z.sensors is None and zs.sensors is None
    for name, estimator in (("z-suppressed-sensed", "kalman"), ("z-suppressed-static", "static")):
        sensed = experiments[name]
        assert sensed.sensors is not None and sensed.sensors.estimator == estimator
        assert sensed.sensors.noise == 1.0 and not sensed.sensors.delay
        assert (sensed.reference, sensed.gains, sensed.settle) == (zs.reference, zs.gains,
                                                                   zs.settle)
    assert y.gain_overrides == {"K_v": 0.0}
    assert z.gain_overrides == {"K_v": 0.0}
    assert zs.gain_overrides == {"K_v": 32.0}
    start = np.array([0.1, 0.375, -0.2])
    ry, rz = y.reference.resolve(start), z.reference.resolve(start)
    assert ry.f_d(-0.01) == 0.0 and ry.f_d(0.0) == 10.0 and ry.f_d(2.9) == 10.0
    np.testing.assert_allclose(ry.p_d(1.0), start)
    assert rz.f_d(-3.0) == 10.0 and rz.f_d(1.0) == 10.0
    np.testing.assert_allclose(rz.p_d(-0.01), start)
    np.testing.assert_allclose(rz.p_d(0.0), start + [0.0, 0.0, 0.1])


def test_profiles_step_and_ramp():
    profile = Profile((0.0,), (Change(1.0, (2.0,), ramp=0.5), Change(2.0, (-1.0,))))
    assert profile.value(0.99)[0] == 0.0
    assert profile.value(1.0)[0] == 0.0
    assert profile.value(1.25)[0] == pytest.approx(1.0)
    assert profile.value(1.5)[0] == 2.0
    assert profile.value(1.99)[0] == 2.0
    assert profile.value(2.0)[0] == -1.0
    with pytest.raises(ValueError):
        Profile((0.0,), (Change(1.0, (1.0,), ramp=1.0), Change(1.5, (2.0,))))


def test_a_user_experiment_merges_over_the_defaults():
    data = _data()
    data["experiments"] = {"slow-push": {
        "description": "a ramp", "duration": 0.5,
        "wall": {"stiffness": 5000.0},
        "reference": {"force": {"initial": 0.0,
                                "changes": [{"time": 0.0, "value": 5.0, "ramp": 0.2}]}},
        "controller": {"K_fi": 0.1, "K_tp": [4.0, 4.0, 2.0]}}}
    exp = experiments_from_dict(data)["slow-push"]
    assert exp.wall.stiffness == 5000.0 and exp.wall.offset == 0.375   # merged, not replaced
    assert exp.duration == 0.5 and exp.period == 0.01
    assert exp.gain_overrides == {"K_fi": 0.1, "K_tp": (4.0, 4.0, 2.0)}
    assert exp.reference.resolve(np.zeros(3)).f_d(0.1) == pytest.approx(2.5)


# ---- validation --------------------------------------------------------------------------------


def _error(tmp_path, data) -> str:
    path = _write(tmp_path, data)
    with pytest.raises(ExperimentError) as info:
        load_experiments(path)
    assert isinstance(info.value, ModelgenError)
    message = str(info.value)
    assert str(path) in message
    return message


def test_unknown_keys_are_named_with_their_path_and_a_hint(tmp_path):
    data = _data()
    data["experiments"]["y"]["wall"] = {"stifness": 1.0}
    message = _error(tmp_path, data)
    assert "experiments.y.wall.stifness" in message and "did you mean 'stiffness'" in message
    data = _data()
    data["defaults"]["drive"]["gain"] = {}
    assert "defaults.drive.gain: unknown key" in _error(tmp_path, data)
    data = _data()
    data["experiments"]["z"]["controller"] = {"K_x": 1.0}
    message = _error(tmp_path, data)
    assert "experiments.z.controller.K_x" in message and "K_tp" in message
    data = _data()
    data["bogus"] = 1
    assert "bogus: unknown key" in _error(tmp_path, data)


def test_missing_fields_are_named(tmp_path):
    data = _data()
    del data["defaults"]["period"]
    assert "experiments.y.period: missing required field" in _error(tmp_path, data)
    data = _data()
    data["defaults"]["wall"]["normal"] = [0.0, 1.0, 0.0]
    assert "experiments.y.wall.offset: missing: give 'normal' and 'offset' together" \
        in _error(tmp_path, data)
    data = _data()
    del data["defaults"]["drive"]["gains"]
    assert "experiments.y.drive.gains: missing required field" in _error(tmp_path, data)


def _with_y(where: tuple, value: object) -> dict:
    """The bundled experiments with experiment y's entry at ``where`` (keys) set to ``value``."""
    data = _data()
    entry = data["experiments"]["y"]
    for key in where[:-1]:
        entry = entry.setdefault(key, {})
    entry[where[-1]] = value
    return data


@pytest.mark.parametrize(("where", "value", "expected"), [
    (("wall", "stiffness"), -1.0, "experiments.y.wall.stiffness: must be positive"),
    (("wall", "friction"), "high", "experiments.y.wall.friction: must be a number"),
    (("wall", "normal"), [0, 0, 0], "experiments.y.wall.normal: must not be the zero vector"),
    (("period",), 0.0, "experiments.y.period: must be positive"),
    (("duration",), 0.015, "experiments.y.duration: must be a whole number of periods"),
    (("drive", "type"), "hydraulic", "experiments.y.drive.type: must be one of"),
    (("drive", "gains", "theta1"), float("nan"), "experiments.y.drive.gains.theta1: must be"),
    (("initial", "contact"), "glued", "experiments.y.initial.contact: must be 'touch'"),
    (("output_substeps",), 0, "experiments.y.output_substeps: must be a whole number"),
])
def test_bad_values_are_rejected_with_the_field_path(tmp_path, where, value, expected):
    assert expected in _error(tmp_path, _with_y(where, value))


def test_bad_reference_changes_are_rejected(tmp_path):
    data = _data()
    data["experiments"]["y"]["reference"]["force"]["changes"] = [
        {"time": 1.0, "value": 1.0}, {"time": 0.5, "value": 2.0}]
    assert "experiments.y.reference.force.changes[1].time" in _error(tmp_path, data)
    data = _data()
    data["experiments"]["z"]["reference"]["position"]["changes"] = [
        {"time": 0.0, "offset": [0.0, 0.1]}]
    message = _error(tmp_path, data)
    assert "experiments.z.reference.position.changes[0].offset: must be a list of 3" in message


def test_file_level_problems(tmp_path):
    with pytest.raises(ExperimentError, match="file not found"):
        load_experiments(tmp_path / "missing.yaml")
    path = tmp_path / "dup.yaml"
    path.write_text("experiments:\n  y: {}\n  y: {}\n", encoding="utf-8")
    with pytest.raises(ExperimentError, match="given twice"):
        load_experiments(path)
    data = _data()
    data["experiments"] = {"bad name": {}}
    assert "not a valid experiment name" in _error(tmp_path, data)


def test_names_are_checked_against_the_model(model, experiments):
    data = _data()
    data["defaults"]["initial"]["joints_deg"] = {"theta1": 0.0, "theta2": 30.0, "theta3": 0.0}
    exp = experiments_from_dict(data, source="mine.yaml")["y"]
    with pytest.raises(ExperimentError, match="mine.yaml: experiments.y.initial.joints"):
        exp.check(model)
    experiments["y"].check(model)


# ---- initial states and runs -------------------------------------------------------------------


def test_initial_state_touches_the_wall_at_rest_with_static_deflections(model, experiments):
    state = initial_state(model, experiments["y"])
    q = state.q
    np.testing.assert_array_equal(state.qd, np.zeros(model.n))
    assert model.end_effector_position(q)[1] == pytest.approx(0.375, abs=1e-12)
    np.testing.assert_allclose((model.gravity_vector(q) + model.elastic_force(q))[3:], 0.0,
                               atol=1e-9)
    np.testing.assert_allclose(np.degrees(q[:3]), [0.0, 30.0, -30.0], atol=0.1)


def test_run_experiment_settles_first_and_feeds_the_reference(model):
    data = _data()
    data["experiments"] = {"short": {
        "duration": 0.05, "settle": 0.03, "output_substeps": 2,
        "reference": {"force": {"initial": 3.0, "changes": [{"time": 0.0, "value": 5.0}]},
                      "position": {"origin": "start",
                                   "changes": [{"time": 0.02, "offset": [0.0, 0.0, 0.01]}]}}}}
    exp = experiments_from_dict(data)["short"]
    seen = []

    class Recorder:
        def reset(self, theta, e):
            seen.append(("reset", theta.copy()))

        def step(self, t, theta, e, f_n, p_d, f_d):
            seen.append((t, p_d.copy(), f_d))
            return np.zeros(3)

    res = run_experiment(model, Recorder(), exp)
    np.testing.assert_allclose(res.t, np.linspace(-0.03, 0.05, 9), atol=1e-12)
    assert res.fine is not None and len(res.fine.t) == 2 * 8 + 1
    start = res.p[0]
    steps = seen[1:]
    assert [f for _, _, f in steps] == [3.0] * 3 + [5.0] * 6
    for t, p_d, _ in steps:
        np.testing.assert_allclose(p_d, start + ([0, 0, 0.01] if t >= 0.02 - 1e-12 else 0.0))


@pytest.mark.parametrize(("gains", "expected"), [
    ({"K_fii": 0.1}, "experiments.z.controller.K_fii: unknown key (did you mean 'K_fi'?)"),
    ({"K_tp": [4.0, 4.0]}, "experiments.z.controller.K_tp: must have 3 entries, one per axis"),
    ({"K_tp": {"x": 1.0, "w": 2.0}}, "experiments.z.controller.K_tp.w: unknown axis"),
    ({"K_v": []}, "experiments.z.controller.K_v: must be a non-empty list of numbers"),
    ({"K_p": [1.0, -2.0]}, "experiments.z.controller.K_p[1]: must not be negative"),
])
def test_gain_overrides_are_read_like_the_arm_files_controller(tmp_path, gains, expected):
    data = _data()
    data["experiments"]["z"]["controller"] = gains
    assert expected in _error(tmp_path, data)


def test_gain_overrides_per_axis_become_three_numbers():
    data = _data()
    data["experiments"]["z"]["controller"] = {"K_tp": {"x": 1.0, "y": 2.0, "z": 3.0},
                                              "K_v": [1, 2]}
    exp = experiments_from_dict(data)["z"]
    assert exp.gain_overrides == {"K_tp": (1.0, 2.0, 3.0), "K_v": (1.0, 2.0)}


# ---- bounds at load: periods, output points, friction band, servo gains ----------------------


@pytest.mark.parametrize(("where", "value", "expected"), [
    (("duration",), 1e-9, "experiments.y.duration: 1e-09 s is less than one period"),
    (("period",), 1e308, "experiments.y.duration: 3 s is less than one period (1e+308 s)"),
    (("wall", "friction_band"), 1e-300, "experiments.y.wall.friction_band: must be in "
                                        "[1e-06, 10] m/s"),
    (("drive", "gains", "theta2"), 1e308, "experiments.y.drive.gains.theta2: 1e+308 is out of "
                                          "range: at most 1e+06 N m s/rad"),
])
def test_values_without_a_run_or_beyond_physics_fail_at_load(tmp_path, where, value, expected):
    assert expected in _error(tmp_path, _with_y(where, value))


def test_output_points_are_bounded(tmp_path):
    data = _data()
    data["experiments"]["y"].update(duration=1e4, output_substeps=1000)   # 1e6 periods
    message = _error(tmp_path, data)
    assert "experiments.y.output_substeps" in message and "at most 1,000,000" in message
    data["experiments"]["y"].update(duration=10.0, output_substeps=10)     # 10,001 points
    experiments_from_dict(data)


# ---- the windows of the figures of merit --------------------------------------------------------


def test_windows_default_by_duration_and_can_be_set(tmp_path):
    data = _data()
    data["experiments"] = {
        "long": {"duration": 6.0},
        "short": {"duration": 2.0},
        "mine": {"duration": 4.0, "merit": {"rms_windows": [[0.0, 1.0], [3.0, 4.0]],
                                            "settled_window": [3.5, 4.0],
                                            "decay_fraction": 0.05}}}
    experiments = experiments_from_dict(data)
    paper = load_experiments(ADAM_EXPERIMENTS)["y"].merit_windows
    assert paper.rms == ((0.0, 0.5), (0.5, 1.0), (2.0, 3.0)) and paper.settled == (2.0, 3.0)
    long = experiments["long"].merit_windows
    assert long.rms == ((0.0, 0.5), (0.5, 1.0), (5.0, 6.0)) and long.settled == (5.0, 6.0)
    short = experiments["short"].merit_windows
    assert short.settled == (1.33, 2.0) and short.rms[-1] == (1.33, 2.0)
    assert short.rms[:2] == ((0.0, 0.333), (0.333, 0.667))
    mine = experiments["mine"].merit_arguments()
    assert mine == {"windows": ((0.0, 1.0), (3.0, 4.0)), "settled_window": (3.5, 4.0),
                    "fraction": 0.05}


@pytest.mark.parametrize(("merit", "expected"), [
    ({"settled_window": [2.0, 4.0]}, "experiments.y.merit.settled_window: [2, 4] s is not "
                                     "inside the run"),
    ({"rms_windows": [[0, 0.5], [1.0, 0.5]]}, "experiments.y.merit.rms_windows[1]: [1, 0.5] s"),
    ({"rms_windows": [[-1, 0.5]]}, "experiments.y.merit.rms_windows[0]: [-1, 0.5] s"),
    ({"rms_window": [[0, 1]]}, "experiments.y.merit.rms_window: unknown key (did you mean "
                               "'rms_windows'?)"),
    ({"decay_fraction": 1.0}, "experiments.y.merit.decay_fraction: must be in (0, 1)"),
    ({"settled_window": 2.0}, "experiments.y.merit.settled_window: must be a window"),
])
def test_windows_are_checked_against_the_duration_at_load(tmp_path, merit, expected):
    data = _data()
    data["experiments"]["y"]["merit"] = merit
    assert expected in _error(tmp_path, data)


# ---- gains by deflection name ---------------------------------------------------------------


def test_deflection_gains_by_name_are_resolved_against_the_free_deflections(tmp_path):
    data = _data()
    data["experiments"]["z"]["controller"] = {"K_v": {"dz5": 10.0}, "K_p": [1.0, 2.0]}
    exp = experiments_from_dict(data, source="mine.yaml")["z"]
    assert exp.gain_overrides["K_v"] == {"dz5": 10.0}
    assert exp.resolved_gains(("dz3", "dz5")) == {"K_v": (0.0, 10.0), "K_p": (1.0, 2.0)}
    with pytest.raises(ExperimentError, match=r"mine.yaml: experiments.z.controller.K_v.dz5: "
                                              r"'dz5' is not a free deflection .*did you mean "
                                              r"'dz3'"):
        exp.resolved_gains(("dz3", "dy5"))
    with pytest.raises(ExperimentError, match=r"experiments.z.controller.K_p: must have 3 "):
        exp.resolved_gains(("dz3", "dz5", "dy3"))
    with pytest.raises(ExperimentError, match=r"experiments.z.controller.K_v: the control law "
                                              r"has no K_v: the decomposition leaves no "
                                              r"deflection free"):
        exp.resolved_gains(())
    data["experiments"]["z"]["controller"] = {"K_v": {"dz5": -1.0}}
    assert "experiments.z.controller.K_v.dz5: must not be negative" in _error(tmp_path, data)


def test_a_gain_the_law_lacks_fails_before_anything_is_emitted(capsys, tmp_path, monkeypatch):
    """planar2's decomposition leaves nothing free: K_v fails right after decomposing."""
    from helpers import cli_error

    import modelgen.sim.experiment_runs as experiment_runs

    def no_emission(*args, **kwargs):
        raise AssertionError("emitted before the gains were checked")

    monkeypatch.setattr(experiment_runs, "emit", no_emission)
    data = yaml.safe_load((ARMS_DIR / "planar2-experiments.yaml").read_text(encoding="utf-8"))
    data["arm"] = str(ARMS_DIR / "planar2.yaml")
    data["experiments"]["force"]["controller"] = {"K_v": 5.0}
    path = tmp_path / "planar2-experiments.yaml"
    path.write_text(yaml.safe_dump(data), encoding="utf-8")
    line = cli_error(capsys, "simulate", ARMS_DIR / "planar2.yaml", "--experiment", "force",
                     "--experiments", path, "--out", tmp_path / "out",
                     "--controller", "python")
    assert f"{path}: experiments.force.controller.K_v: the control law has no K_v" in line
    assert not (tmp_path / "out" / "generated").exists()


# ---- the format's documentation -------------------------------------------------------------


def test_the_format_document_lists_every_key_the_loader_takes():
    """Each ``### `path``` section's table of docs/experiments-format.md has one row per key
    of that place, no more, no less."""
    import re

    from modelgen.sim.experiment_file import KEYS

    doc = (Path(__file__).resolve().parents[2] / "docs" / "experiments-format.md"
           ).read_text(encoding="utf-8")
    documented: dict[str, set[str]] = {}
    section = None
    for line in doc.splitlines():
        if line.startswith("## "):
            section = None
        elif line.startswith("### "):
            heading = re.match(r"### (?:`([^`]+)`|Top level)\Z", line)
            assert heading, line
            section = heading.group(1) or ""
            documented[section] = set()
        elif section is not None and line.startswith("| `"):
            documented[section].add(line.split("`")[1])
    assert documented == {path: set(keys) for path, keys in KEYS.items()}


def test_an_error_never_quotes_the_file_arm_names(tmp_path):
    secret = tmp_path / "secret.txt"
    for content in ("root:x:0:0:SECRET-LINE\n", "key: [SECRET-LINE\n", "- SECRET-LINE\n"):
        secret.write_text(content, encoding="utf-8")
        data = _data()
        data["arm"] = str(secret)
        message = _error(tmp_path, data)
        assert f"arm: the wall's plane comes from the arm file's task.constraint, which " \
               f"cannot be read: {secret}" in message
        assert "SECRET" not in message


def test_joint_names_are_checked_against_the_arm_file_before_deriving(capsys, tmp_path,
                                                                      monkeypatch):
    from helpers import cli_error

    import modelgen.pipeline as pipeline

    def no_derivation(*args, **kwargs):
        raise AssertionError("derived before the names were checked")

    monkeypatch.setattr(pipeline, "derive", no_derivation)
    data = _data()
    data["defaults"]["drive"]["gains"] = {"theta1": 300.0, "theta22": 300.0, "theta4": 75.0}
    path = _write(tmp_path, data)
    line = cli_error(capsys, "simulate", ARMS_DIR / "adam.yaml", "--experiment", "z",
                     "--experiments", path, "--out", tmp_path / "out")
    assert (f"{path}: experiments.z.drive.gains.theta22: 'theta22' is not a joint of the arm "
            "(did you mean 'theta2'?); must give a gain for every joint of adam") in line
