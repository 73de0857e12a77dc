"""``reproduce --field``: the experiments again in a second elastic field, compared in the
report; checked against the static equilibrium and the frame-model frequencies."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

from modelgen.analysis.modes_path import sweep_angles, sweep_joint
from modelgen.errors import ModelgenError
from modelgen.model.arm import load_arm
from modelgen.sim import fields
from modelgen.sim.reproduce import reproduce

ROOT = Path(__file__).resolve().parents[2]
ADAM = ROOT / "arms" / "adam.yaml"


@pytest.fixture(scope="module")
def compared(tmp_path_factory):
    out = tmp_path_factory.mktemp("fields") / "out"
    return reproduce(ADAM, out=out, only=("z", "z-suppressed"), field="beam", plant_check=False,
                     controller="reference", convergence=False, progress=lambda _: None)


@pytest.mark.slow
def test_the_beam_runs_settle_at_their_own_static_equilibrium(compared):
    beam = compared.other_field_figures
    assert set(beam) == {"z", "z-suppressed"}
    report = (compared.out / "report.md").read_text()
    table = report.split("## Elastic fields compared", 1)[1]
    for name, fom in beam.items():
        row = re.search(rf"^\| {name} \| static f_n \[N\] \| ([\d.]+) \| ([\d.]+) \|", table,
                        re.M)
        assert row is not None, name
        assert fom.settled_force == pytest.approx(float(row.group(2)), rel=2e-3)
        # the file's (cantilever) run stays what reproduce reports without --field
        assert compared.figures[name].settled_force == pytest.approx(float(row.group(1)),
                                                                     rel=2e-3)


def test_the_report_compares_both_fields_with_the_frame_model_frequencies(compared):
    out = compared.out
    report = (out / "report.md").read_text()
    section = report.split("## Elastic fields compared", 1)[1]
    assert "| cantilever (the file's) | beam |" in section
    assert "beam: From z to z-suppressed" in section
    assert (out / fields.MODES_PLOT).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    for name in ("z.csv", "z.png", "z-suppressed.csv", "z-vs-z-suppressed.png"):
        assert (out / "beam" / name).is_file(), name
    # theta4 = -30 deg (nominal): the exact frame model's 7.84 / 7.93 / 39.3 / 40.6 Hz for
    # massless rods, and the lumped cantilever's 8.31 / 8.65 / 45.6 / 47.6 Hz (issue text)
    row = re.search(r"^\s*-30\.00 deg(.*)$", section, re.M)
    assert row is not None
    cantilever, beam, _ = row.group(1).split("|")
    assert [float(v) for v in cantilever.split()] == pytest.approx([8.31, 8.65, 45.6, 47.6],
                                                                    rel=5e-3)
    assert [float(v) for v in beam.split()] == pytest.approx([7.835, 7.932, 39.33, 40.60],
                                                              rel=5e-3)


def test_the_sweep_turns_the_elbow_through_minus_120_degrees():
    arm = load_arm(ADAM)
    assert sweep_joint(arm) == "theta4"
    angles = sweep_angles(arm, "theta4")
    assert angles.min() == pytest.approx(-2.0944, abs=1e-4)
    assert any(abs(a + 1.5708) < 1e-4 for a in angles)


def test_a_field_the_file_already_uses_is_refused_before_any_work(tmp_path):
    out = tmp_path / "out"
    with pytest.raises(ModelgenError, match="cantilever field already"):
        reproduce(ADAM, out=out, field="cantilever", progress=lambda _: None)
    with pytest.raises(ModelgenError, match="unknown elastic field 'plate'"):
        reproduce(ADAM, out=out, field="plate", progress=lambda _: None)
    assert not out.exists()


@pytest.mark.slow
def test_modes_compare_fields_prints_and_plots_the_sweep(tmp_path):
    plot = tmp_path / "fields.png"
    result = subprocess.run([sys.executable, "-m", "modelgen.cli", "modes", str(ADAM),
                             "--compare-fields", "--posture", "theta2=30", "--plot", str(plot)],
                            capture_output=True, text=True, cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    assert "over theta4 (cantilever | beam" in result.stdout
    assert re.search(r"^\s*-120\.00 deg", result.stdout, re.M)
    assert plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    refused = subprocess.run([sys.executable, "-m", "modelgen.cli", "modes", str(ADAM),
                              "--compare-fields", "--contact", "1e4"],
                             capture_output=True, text=True, cwd=tmp_path)
    assert refused.returncode != 0
    assert "--contact: not with --compare-fields" in refused.stderr
