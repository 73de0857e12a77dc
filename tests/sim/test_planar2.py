"""The second arm end to end: arms/planar2.yaml, a planar two-link flexible arm against a wall
in its own plane, through the same commands as ADAM."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from modelgen.compile import compiler
from modelgen.control import ReferenceController
from modelgen.emit import Target, emit
from modelgen.emit.cbinding import STRICT_FLAGS, CController
from modelgen.pipeline import build_pipeline
from modelgen.sim.controllers import load_emitted_python

ROOT = Path(__file__).resolve().parents[2]
ARM = ROOT / "arms" / "planar2.yaml"


@pytest.fixture(scope="module")
def pipe():
    return build_pipeline(ARM)


def test_joint_block_at_zero_deflection_is_the_rigid_textbook_matrix(pipe):
    m1, m2, l1, l2, J1, J2 = 0.8, 0.5, 0.5, 0.4, 0.05, 0.03
    for theta2 in np.linspace(-2.5, 2.5, 7):
        q = np.array([0.3, theta2, 0.0, 0.0])
        c2 = math.cos(theta2)
        expected = np.array([
            [m1 * l1**2 + m2 * (l1**2 + l2**2 + 2 * l1 * l2 * c2) + J1,
             m2 * (l2**2 + l1 * l2 * c2)],
            [m2 * (l2**2 + l1 * l2 * c2), m2 * l2**2 + J2]])
        np.testing.assert_allclose(pipe.model.mass_matrix(q)[:2, :2], expected, rtol=1e-13,
                                   atol=1e-15)
    np.testing.assert_allclose(np.diag(pipe.model.stiffness_matrix())[2:],
                               [3 * 150.0 / 0.4**3, 3 * 80.0 / 0.35**3], rtol=1e-14)


def test_decomposition_finds_no_free_subsystem(pipe):
    dec = pipe.decomposition
    assert dec.free_joints == () and dec.free_deflections == ()
    assert set(dec.constrained_joints) == {"theta1", "theta2"}
    assert not pipe.law.has_suppression


@pytest.mark.slow
@pytest.mark.needs_cc
def test_emitted_c_compiles_strictly_and_agrees_with_python_and_reference(pipe, tmp_path):
    emit(pipe.law, Target.C, tmp_path / "c")
    emit(pipe.law, Target.PYTHON, tmp_path / "python")
    result = subprocess.run([compiler(), *STRICT_FLAGS, "-c", "-o", str(tmp_path / "a.o"),
                             str(tmp_path / "c" / "planar2_controller.c")],
                            capture_output=True, text=True)
    assert result.returncode == 0 and result.stderr == "", result.stderr
    header = (tmp_path / "c" / "planar2_controller.h").read_text()
    assert "I_e" not in header and "K_v" not in header  # no free subsystem, nothing emitted
    c = CController(tmp_path / "c")
    py = load_emitted_python(tmp_path / "python" / "planar2_controller.py").Controller()
    ref = ReferenceController(pipe.law)
    rng = np.random.default_rng(11)
    for k in range(300):
        theta = rng.uniform(-math.pi, math.pi, 2)
        e = rng.uniform(-0.005, 0.005, 2)
        p_d = pipe.model.end_effector_position(np.r_[theta, e]) + rng.uniform(-0.05, 0.05, 3)
        args = (0.01 * k, theta, e, rng.uniform(0, 20), p_d, 10.0)
        a, b, d = ref.step(*args), py.step(*args), c.step(*args)
        scale = np.abs(a).max()
        assert np.abs(b - a).max() <= 1e-12 * scale
        assert np.abs(d - a).max() <= 1e-12 * scale
        assert ref.last.status == py.status == c.status


@pytest.mark.slow
def test_simulate_command_runs_the_force_experiment(tmp_path):
    result = subprocess.run([sys.executable, "-m", "modelgen.cli", "simulate", str(ARM),
                             "--experiment", "force", "--out", str(tmp_path)],
                            capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    assert "modelgen simulate:" in result.stdout and "experiment force" in result.stdout
    # only the controller in the loop is emitted, only the named experiment runs, no C check
    assert (tmp_path / "generated" / "python").is_dir()
    assert not (tmp_path / "generated" / "c").exists()
    assert not (tmp_path / "along-wall.csv").exists() and "convergence" not in result.stdout
    table = np.genfromtxt(tmp_path / "force.csv", delimiter=",", skip_header=1)
    with (tmp_path / "force.csv").open() as fh:
        header = [name.split(" [")[0] for name in fh.readline().strip().split(",")]
    rows = {name: table[:, k] for k, name in enumerate(header)}
    settled = rows["f_n"][rows["t"] >= 2.0].mean()
    assert settled == pytest.approx(10.0, rel=0.02)  # K_fi > 0 removes the force error
    assert np.all(np.isfinite(rows["dy1"])) and np.abs(rows["dy1"]).max() < 0.01
