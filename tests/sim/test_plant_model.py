"""``simulate --plant``, ``--plant-field``, ``--plant-elements``: the plant another model than
the controller's, sensed through a map by name, checked against the plant's own tip
positions."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

import modelgen
from modelgen.errors import ModelgenError
from modelgen.model.arm import load_arm
from modelgen.model.fields.registry import arm_with_field
from modelgen.sim.plant_model import plant_arm, sensor_map
from modelgen.sim.reproduce import simulate_experiments

ROOT = Path(__file__).resolve().parents[2]
ADAM = ROOT / "arms" / "adam.yaml"


def _short_experiments(tmp_path: Path) -> Path:
    """ADAM's experiments with z-suppressed shortened: 0.2 s settling, 0.5 s after the step."""
    data = yaml.safe_load((ROOT / "arms" / "adam-experiments.yaml").read_text())
    data["arm"] = str(ADAM)
    data["experiments"]["z-suppressed"].update(settle=0.2, duration=0.5)
    path = tmp_path / "short-experiments.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def _adam_variant(tmp_path: Path, name: str, edit) -> Path:
    """arms/adam.yaml with ``edit`` applied to its data, written as ``name`` (without its
    sensors section: a plant's description needs none)."""
    data = yaml.safe_load(ADAM.read_text())
    data.pop("sensors")
    edit(data)
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def _links(data: dict) -> list[dict]:
    return [e for e in data["chain"] if e.get("type") == "elastic_link"]


def _run(tmp_path: Path, out: str, **plant) -> tuple[object, list[str]]:
    lines: list[str] = []
    result = simulate_experiments(ADAM, ("z-suppressed",), out=tmp_path / out,
                                  experiments=_short_experiments(tmp_path),
                                  controller="reference", progress=lines.append, **plant)
    return result, lines


def test_a_beam_plant_runs_prints_the_map_and_the_report_names_both_models(tmp_path):
    result, lines = _run(tmp_path, "beam", plant_field="beam")
    text = "\n".join(lines)
    assert "the plant: adam, field beam, 7 coordinates; the controller senses:" in text
    for line in ("theta1 <- theta1 [rad]", "dz3 <- dz3 [m]", "dy5 <- dy5 [m]"):
        assert f"    {line}" in lines, line
    report = (result.out / "report.md").read_text()
    section = report.split("## Controller and plant", 1)[1]
    assert "- controller: adam (adam.yaml), field cantilever, 7 coordinates" in section
    assert "- plant: adam (adam.yaml), field beam, 7 coordinates (4 elastic)" in section
    assert result.verdicts["z-suppressed"].stable


def test_the_same_description_as_plant_is_the_plain_run(tmp_path):
    plain, _ = _run(tmp_path, "plain")
    same, lines = _run(tmp_path, "same", plant=ADAM)
    assert any(line.startswith("  the plant: adam, field cantilever") for line in lines)
    a = np.loadtxt(plain.out / "z-suppressed.csv", delimiter=",", skiprows=1)
    b = np.loadtxt(same.out / "z-suppressed.csv", delimiter=",", skiprows=1)
    assert np.array_equal(a, b)
    assert "## Controller and plant" not in (plain.out / "report.md").read_text()


def _without_theta2(data: dict, rename: str | None) -> None:
    """theta2 renamed ``rename`` (None: held at 0.5 rad), the task and gains to match."""
    data["chain"][1].update(name=rename) if rename else data["chain"][1].update(fixed_angle=0.5)
    for section in (data["task"]["nominal_posture_deg"], data["controller"]["Lambda"]):
        value = section.pop("theta2")
        if rename:
            section[rename] = value


@pytest.mark.parametrize("edit, named", [
    (lambda d: _without_theta2(d, "shoulder"), "lacks the joint theta2 and has the joint "
                                               "shoulder that adam lacks"),
    (lambda d: _without_theta2(d, None), "lacks the joint theta2:"),
])
def test_a_plant_with_other_joints_is_refused_naming_them(tmp_path, edit, named):
    plant = _adam_variant(tmp_path, "other.yaml", edit)
    with pytest.raises(ModelgenError, match=named) as info:
        _run(tmp_path, "refused", plant=plant)
    assert "\n" not in str(info.value)
    assert not (tmp_path / "refused" / "report.md").exists()


def test_an_input_the_plant_cannot_provide_is_one_line_before_any_work(tmp_path):
    def no_z(data: dict) -> None:
        _links(data)[0].update(bending=["y"], deflections=["dy3"], EI={"y": 288.1})

    with pytest.raises(ModelgenError) as info:
        sensor_map(load_arm(ADAM), load_arm(_adam_variant(tmp_path, "no-z.yaml", no_z)))
    assert str(info.value) == ("the plant adam cannot provide the controller's input dz3 "
                               "(link3's tip u_z)")


def test_plant_options_are_checked():
    arm = load_arm(ADAM)
    assert plant_arm(arm) is None
    with pytest.raises(ModelgenError, match="only with --plant-field beam"):
        plant_arm(arm, elements=2)
    with pytest.raises(ModelgenError, match="no rod with mass in the beam field"):
        plant_arm(arm, field="beam", elements=2)


def test_plant_elements_set_the_rods_nodes(tmp_path):
    def rods(data: dict) -> None:
        for link in _links(data):
            link.update(density=7850.0, diameter=0.013)

    arm = load_arm(_adam_variant(tmp_path, "rods.yaml", rods))
    plant = plant_arm(arm, field="beam", elements=2)
    assert plant is not None
    assert [link.elements for link in plant.elastic_links] == [2, 2]
    assert len(plant.deflection_names) == 2 * 5 * 2
    assert plant.deflection_names[:3] == ("dy3", "dz3", "link3_uy1")
    sensors = sensor_map(load_arm(ADAM), plant)
    assert "dz5 <- dz5 [m]" in sensors.lines
    with pytest.raises(ModelgenError, match="1 .. 16 elements"):
        plant_arm(arm, field="beam", elements=17)


@pytest.mark.parametrize("rods", [False, True])
def test_cantilever_deflections_map_onto_the_beam_plants_tip_displacements(tmp_path,
                                                                           adam_model, rods):
    """A beam plant whose links name their tip deflections otherwise (massless rods: one
    exact element; rods with mass: 2 elements, nodes' coordinates): each cantilever
    deflection is read from the tip node's displacement, checked against the plant's own tip
    station positions (the controller's cantilever tip at the mapped values). With nodes the
    next link's root turns with the tip node's rotations, which the cantilever ties to its
    deflections: the first link's tip is compared there."""
    def renamed(data: dict) -> None:
        for link, k in zip(_links(data), "35", strict=True):
            link["deflections"] = [f"a{k}", f"b{k}"]
            if rods:
                link.update(density=7850.0, diameter=0.013, elements=2, field="beam")

    plant_data = arm_with_field(load_arm(_adam_variant(tmp_path, "renamed.yaml", renamed)),
                                "beam")
    sensors = sensor_map(adam_model.arm, plant_data)
    assert "dy3 <- a3 (link3 tip node u_y) [m]" in sensors.lines
    assert "dz5 <- b5 (link5 tip node u_z) [m]" in sensors.lines
    plant = modelgen.derive(plant_data)
    m = len(plant.deflection_names)
    rng = np.random.default_rng(3)
    for _ in range(3):
        q = np.r_[np.radians([5.0, 30.0, -30.0]) + rng.uniform(-0.2, 0.2, 3),
                  rng.uniform(-0.01, 0.01, m)]
        sensed = np.r_[q[:3][list(sensors.joints)], q[3:][list(sensors.deflections)]]
        tips = plant.station_positions(q)
        cantilever = adam_model.station_positions(sensed)
        for link in ("link3",) if rods else ("link3", "link5"):
            np.testing.assert_allclose(cantilever[link], tips[link], atol=1e-12)
        # a deflection moves the tip: the check is not vacuous
        assert not np.allclose(plant.station_positions(np.r_[q[:3], np.zeros(m)])["link3"],
                               tips["link3"], atol=1e-4)


@pytest.mark.parametrize("options, message", [
    (["--plant-elements", "2"], "--plant-elements: only with --plant-field beam"),
    (["--plant-field", "beam", "--plant-elements", "2"],
     "--plant-elements: adam has no rod with mass in the beam field"),
])
def test_the_command_refuses_bad_plant_options_in_one_line(capsys, tmp_path, options,
                                                           message):
    from modelgen.cli import main

    assert main(["simulate", str(ADAM), "--experiment", "z-suppressed", "--out",
                 str(tmp_path / "out"), *options]) == 2
    out, err = capsys.readouterr()
    assert err.startswith(f"modelgen: error: {message}")
    assert len(err.strip().splitlines()) == 1
    assert "deriving" not in out
