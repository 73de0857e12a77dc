"""``reproduce``'s paper check: the controller made from the arm file run again against a more
precise plant, beside its own model; the settled force of the plant runs checked against the
plant's static equilibrium, not the controller model's."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from modelgen.model.arm import load_arm
from modelgen.model.derive import derive
from modelgen.sim.equilibrium import static_equilibrium
from modelgen.sim.experiment_file import load_experiments
from modelgen.sim.plant_model import sensor_map
from modelgen.sim.reproduce import reproduce
from modelgen.sim.reproduce_plant import plant_file
from modelgen.sim.settled_force import static_settled_force

ROOT = Path(__file__).resolve().parents[2]
ADAM = ROOT / "arms" / "adam.yaml"


def _experiments(tmp_path: Path) -> Path:
    """ADAM's experiments, y alone kept at full length (its force settles), z and
    z-suppressed shortened to 0.5 s settling and 1 s after the step."""
    data = yaml.safe_load((ROOT / "arms" / "adam-experiments.yaml").read_text())
    data["arm"] = str(ADAM)
    for name in ("z", "z-suppressed"):
        data["experiments"][name].update(settle=0.5, duration=1.0)
    path = tmp_path / "experiments.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def _heavier_hand(tmp_path: Path) -> Path:
    """ADAM with a 0.8 kg hand (0.5 kg in the controller's model): a plant the controller's
    statics get wrong."""
    data = yaml.safe_load(ADAM.read_text())
    data["name"] = "adam_heavy_hand"
    link5 = next(e for e in data["chain"] if e.get("name") == "link5")
    link5["tip_mass"] = 0.8
    path = tmp_path / "adam-heavy.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


@pytest.mark.slow
def test_reproduce_runs_the_controller_against_the_plant_beside_its_own_model(tmp_path):
    out = tmp_path / "out"
    result = reproduce(ADAM, out=out, experiments=_experiments(tmp_path), convergence=False,
                       plant=_heavier_hand(tmp_path), progress=lambda _: None)
    assert set(result.plant_figures) == {"y", "z", "z-suppressed"}
    assert {f"plant/{n}" for n in ("y", "z", "z-suppressed")} <= set(result.verdicts)
    for name in ("y", "z", "z-suppressed"):
        assert (out / "plant" / f"{name}.csv").is_file()
    report = (out / "report.md").read_text()
    assert "## The controller against the precise plant" in report
    # the report shows the arm at its nominal posture (issue: a picture for reports)
    assert (out / "arm.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "![the arm](arm.png)" in report and "theta2 30.0 deg" in report
    assert "plant: adam_heavy_hand (adam-heavy.yaml)" in report
    # The heavier hand settles at a smaller force (1.54 N against 1.81 N): the plant's
    # settled force is its own static equilibrium's, not the controller model's.
    own, plant = result.figures["y"].settled_force, result.plant_figures["y"].settled_force
    assert plant < 0.9 * own
    pipe = result.pipeline
    experiment = load_experiments(_experiments(tmp_path))["y"]
    model = derive(load_arm(_heavier_hand(tmp_path)))
    static, how = static_settled_force(pipe, experiment,
                                       (model, sensor_map(pipe.arm, model.arm)))
    assert "of the plant adam_heavy_hand" in how
    assert plant == pytest.approx(static, rel=0.02)
    assert f"| y | static f_n [N] | {result.settled['y'].static:.4f} | {static:.4f} |" in report


def test_the_plants_static_force_is_its_own_equilibrium(adam_pipeline, tmp_path):
    """static_settled_force with a plant solves the plant's statics under the law: the same
    as the plant's equilibrium found directly with the law's torques at that posture."""
    pipe = adam_pipeline
    experiment = load_experiments(ROOT / "arms" / "adam-experiments.yaml")["y"]
    model = derive(load_arm(_heavier_hand(tmp_path)))
    sensors = sensor_map(pipe.arm, model.arm)
    static, _ = static_settled_force(pipe, experiment, (model, sensors))
    own, _ = static_settled_force(pipe, experiment)
    assert abs(static - own) > 0.02 * own
    # independently: the plant's q at which the law's servo torques balance it, then f_n
    # from the wall at that q
    from modelgen.control import ControllerState, ReferenceController
    law = pipe.law.with_overrides(experiment.resolved_gains(pipe.decomposition.free_deflections))
    controller = ReferenceController(law)
    servo = experiment.drive.gain_vector(model)
    nj = model.n_joints
    zero = ControllerState(np.zeros(3), 0.0, np.zeros(len(law.free_deflection_index)))
    q0 = np.radians([0.0, 30.0, -30.0])
    p_d = model.end_effector_position(np.concatenate([q0, np.zeros(model.n - nj)]))

    def torques(q):
        f_n = experiment.wall.normal_force(model.end_effector_position(q))
        step, _ = controller.compute(zero, experiment.duration, q[:nj], q[nj:], f_n, p_d, 10.0)
        return servo * np.asarray(step.theta_dot_com)

    eq = static_equilibrium(model, experiment.wall, q0, np.zeros(model.n - nj), torques)
    assert static == pytest.approx(float(eq.f_n), rel=1e-3)


def test_adam_ships_its_precise_plant():
    """arms/adam-plant.yaml: the beam field, the steel rods (13 and 10 mm) with mass, five
    elements per link and damping; the same joints, every controller input mapped to the
    tip node it means."""
    path = plant_file(ADAM)
    assert path.name == "adam-plant.yaml" and path.is_file()
    plant = load_arm(path)
    assert plant.joint_names == load_arm(ADAM).joint_names
    links = {link.name: link for link in plant.elastic_links}
    assert {n: links[n].field for n in links} == {"link3": "beam", "link5": "beam"}
    assert links["link3"].elements == 5 and links["link5"].elements == 5
    for name, d in (("link3", 0.013), ("link5", 0.010)):
        mass = links[name].mass_per_length
        assert mass == pytest.approx(7850.0 * np.pi * d ** 2 / 4, rel=1e-9)
    sensors = sensor_map(load_arm(ADAM), plant)
    assert sensors.lines[3:] == ("dy3 <- dy3 [m]", "dz3 <- dz3 [m]", "dy5 <- dy5 [m]",
                                 "dz5 <- dz5 [m]")
