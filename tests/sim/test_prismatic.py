"""A prismatic joint through the decomposition, the law, emission and simulation: a linear
axis normal to a wall, a roll joint about that axis and one elastic link hanging down
(tests/data/slider/slider.yaml). The slide carries the contact force, the roll moves the hand
along the wall and drives the link's tangential bending; at rest the slide's drive force is
the contact force, so the settled force has the closed form of the force loop."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest

from modelgen.errors import ArmError, ExperimentError
from modelgen.model.arm import arm_from_dict, load_arm
from modelgen.model.yamlfile import load_yaml
from modelgen.pipeline import build_pipeline
from modelgen.sim.experiment_file import load_experiments
from modelgen.sim.reproduce import reproduce

SLIDER = Path(__file__).resolve().parents[1] / "data" / "slider" / "slider.yaml"


@pytest.fixture(scope="module")
def pipe():
    return build_pipeline(load_arm(SLIDER))


def test_the_slide_is_constrained_and_the_roll_free(pipe):
    d = pipe.decomposition
    assert d.constrained == ("x1", "dz3") and d.free == ("theta2", "dy3")
    assert d.kinds[:2] == ("slide", "joint")
    assert d.raw_magnitudes["x1"] == pytest.approx(1.0, abs=1e-9)   # dphi/dx1 = 1 m/m
    assert d.drives["theta2"] == ("dy3",)
    row = next(line.split() for line in d.table().splitlines() if line.startswith("x1"))
    assert row[:3] == ["x1", "slide", "m/m"]
    assert "(prismatic +-0.05 m)" in d.summary() and "x1 0.050 m" in d.summary()


@pytest.mark.slow
@pytest.mark.needs_cc
def test_the_linear_axis_arm_end_to_end(tmp_path):
    """reproduce on the slider: emitted C and Python agree, the push settles at the closed
    form f_n = K_fp f_d / (1 + K_fp) (the slide at rest: its drive's force Lambda_x u_x is
    the contact force, and the law's force term at rest asks for K_fp (f_d - f_n)), the
    CSV gives the slide in m."""
    result = reproduce(SLIDER, out=tmp_path / "out", only=("push", "tangent"),
                       convergence=False, plant_check=False, progress=lambda _: None)
    assert result.c_python_max_difference < 1e-9
    K_fp, f_d = 0.4, 10.0
    assert result.figures["push"].settled_force == pytest.approx(K_fp * f_d / (1 + K_fp),
                                                                 rel=1e-3)
    assert result.verdicts["push"].stable
    with (tmp_path / "out" / "push.csv").open() as fh:
        header = next(csv.reader(fh))
    assert "x1 [m]" in header and "theta2 [rad]" in header and "x1_com [m/s]" in header
    # the tangential motion: the roll joint moves the hand along y toward p_d (short of it
    # by the standing error of a velocity servo holding the link against gravity: 3 mm)
    tangent = result.results["tangent"]
    assert tangent.p[-1, 1] - tangent.p[0, 1] == pytest.approx(0.05, rel=0.1)


def test_degrees_are_refused_for_a_prismatic_joint(tmp_path):
    data = load_yaml(SLIDER)
    data["task"] = {**data["task"], "nominal_posture_deg": {"x1": 3.0}}
    del data["task"]["nominal_posture"]
    with pytest.raises(ArmError, match=r"task\.nominal_posture_deg\.x1: x1 is a prismatic "
                                       r"joint \(m\): give it in task\.nominal_posture"):
        arm_from_dict(data)
    exp = load_yaml(SLIDER.with_name("slider-experiments.yaml"))
    exp["defaults"]["initial"] = {"joints_deg": {"x1": 3.0, "theta2": 0.0}}
    exp["arm"] = str(SLIDER)
    path = tmp_path / "e.yaml"
    import yaml

    path.write_text(yaml.safe_dump(exp))
    experiments = load_experiments(path)
    model = build_pipeline(load_arm(SLIDER)).model
    from modelgen.sim.experiments import initial_state

    with pytest.raises(ExperimentError, match=r"initial\.joints_deg\.x1: x1 is a prismatic "
                                              r"joint \(m\): give it in initial\.joints"):
        initial_state(model, experiments["push"])
    assert model.arm.reach == pytest.approx(0.3 + 0.5 + 0.1)   # travel, link, hand
