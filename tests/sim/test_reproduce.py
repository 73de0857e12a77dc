"""The paper's three claims, on the checked-in emitted controller in the loop, and the main job
end to end."""

from __future__ import annotations

import csv
import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from modelgen.sim.controllers import load_emitted_python, set_parameters
from modelgen.sim.experiment_file import load_experiments
from modelgen.sim.experiments import run_experiment
from modelgen.sim.merit import figures_of_merit
from modelgen.sim.reproduce_report import summary_table
from modelgen.sim.settled_force import static_settled_force

ROOT = Path(__file__).resolve().parents[2]
EMITTED = ROOT / "generated" / "adam" / "python" / "adam_controller.py"


@pytest.fixture(scope="module")
def setup(adam_pipeline):
    return adam_pipeline, load_experiments(ROOT / "arms" / "adam-experiments.yaml")


SHORT = {"windows": ((0.0, 0.5), (0.5, 1.0)), "settled_window": (1.0, 1.5)}


def run(setup, name, merit=None, **changes):
    pipe, experiments = setup
    exp = dataclasses.replace(experiments[name], **changes)
    ctl = load_emitted_python(EMITTED).Controller()
    set_parameters(ctl.state.params, exp.gain_overrides)
    result = run_experiment(pipe.model, ctl, exp)
    return exp, result, figures_of_merit(result, name=name, **(merit or {}))


@pytest.fixture(scope="module")
def runs(setup):
    return {"y": run(setup, "y"),
            "z": run(setup, "z", SHORT, settle=2.0, duration=1.5),
            "z-suppressed": run(setup, "z-suppressed", SHORT, settle=2.0, duration=1.5)}


def test_y_constrained_deflections_settle_within_half_a_second_by_force_control(runs):
    exp, _, fom = runs["y"]
    assert exp.gain_overrides["K_v"] == 0.0
    for name in ("dy3", "dy5"):
        d = fom.deflection(name)
        assert d.peak > 1e-5          # the force step really loads them
        assert d.decay_time < 0.5


def test_z_free_deflections_are_excited_and_decay_far_more_slowly(runs):
    _, _, y = runs["y"]
    _, _, z = runs["z"]
    slowest_constrained_in_y = max(y.deflection(n).decay_time for n in ("dy3", "dy5"))
    for name in ("dz3", "dz5"):
        d = z.deflection(name)
        assert d.peak > 5e-4          # > 0.5 mm
        assert d.decay_time > 2.5 * slowest_constrained_in_y


def test_z_suppressed_cuts_free_vibration_rms_to_a_third(runs):
    _, _, z = runs["z"]
    _, _, zs = runs["z-suppressed"]
    window = z.windows.index((0.5, 1.0))
    for name in ("dz3", "dz5"):
        assert zs.deflection(name).rms[window] <= z.deflection(name).rms[window] / 3


def test_settled_force_matches_the_static_equilibrium(setup, runs):
    pipe, experiments = setup
    _, result, fom = runs["y"]
    static, how = static_settled_force(pipe, experiments["y"])
    assert "static equilibrium" in how
    assert fom.settled_force == pytest.approx(static, rel=0.02)
    assert 0.5 < fom.settled_force < 10.0  # below f_d: the finite servo gain needs an error
    text = summary_table({"y": fom}, {"y": type("S", (), {"simulated": fom.settled_force,
                                                          "static": static,
                                                          "relative_error": 0.0})()})
    assert text.splitlines()[2].startswith("y")


def test_force_integral_removes_the_force_error(setup):
    _, result, fom = run(setup, "y", duration=3.0,
                         gains=(("K_v", 0.0), ("K_fi", 2.0)))
    assert fom.settled_force == pytest.approx(10.0, rel=0.02)


@pytest.mark.slow
def test_modelgen_reproduce_writes_the_paper_outputs(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "z.png").write_text("a user's file: replaced with --force\n")
    (out / "notes.txt").write_text("a user's file reproduce does not write\n")
    # the check against the precise plant has its own test (test_reproduce_plant.py); it
    # runs in the installed wheel's reproduce of CI
    result = subprocess.run([sys.executable, "-m", "modelgen.cli", "reproduce", "--out",
                             str(out), "--force", "--no-plant-check"], capture_output=True,
                            text=True, cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    assert (out / "z.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (out / "notes.txt").read_text() == "a user's file reproduce does not write\n"
    recorded = json.loads((out / ".modelgen-files.json").read_text())["files"]
    assert {"report.md", "y.csv", "z.png", "z-vs-z-suppressed.png"} <= set(recorded)
    assert "notes.txt" not in recorded
    for name in ("report.md", "y.png", "z.png", "z-suppressed.png", "z-vs-z-suppressed.png",
                 "generated/c/adam_controller.c", "generated/python/adam_controller.py",
                 "y.html", "z.html", "z-suppressed.html", "plotly.min.js"):
        assert (out / name).is_file(), name
    for name in ("y", "z", "z-suppressed"):
        with (out / f"{name}.csv").open() as fh:
            rows = list(csv.reader(fh))
        assert rows[0][:9] == ["t [s]", "f_n [N]", "x [m]", "y [m]", "z [m]", "dy3 [m]",
                               "dz3 [m]", "dy5 [m]", "dz5 [m]"]
        assert rows[0][9:] == ["theta1 [rad]", "theta2 [rad]", "theta4 [rad]",
                               "theta1_com [rad/s]", "theta2_com [rad/s]", "theta4_com [rad/s]"]
        t = np.array([float(r[0]) for r in rows[1:]])
        assert t[0] == 0.0 and t[-1] == pytest.approx(3.0)
    report = (out / "report.md").read_text()
    assert "theta1, dz3, dz5" in report and "static equilibrium" in report
    assert "From z to z-suppressed the RMS of the deflections over 0.5-1 s falls" in report
    assert "convergence: experiment z again with the integrator tolerances halved" in \
        result.stdout
    assert "emitted C vs Python" in result.stdout and "experiment z-suppressed" in result.stdout
    assert ("wrote 5 views (y.html, z.html, z-suppressed.html, z-suppressed-sensed.html, "
            "z-suppressed-static.html) and plotly.min.js") in result.stdout
    assert 'src="plotly.min.js"' in (out / "z.html").read_text()
