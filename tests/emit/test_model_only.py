"""An arm without a task (and without a controller): ``derive``, ``modes`` and ``emit`` work,
and emission writes the model functions alone (M, h, g, p, J, forward dynamics) in C and
Python, which agree with the derived model."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
import yaml
from helpers import NEEDS_CC, ROOT, cli_error
from test_emit import load_module
from test_emitted_fast_math import FLAG_SETS, guard_nominal, guard_summary, run_guard

import modelgen
from modelgen.cli import main
from modelgen.compile import CompileError, compiler
from modelgen.emit import Target, emit_model
from modelgen.emit.cbinding import STRICT_FLAGS, CModel

PLANAR = ROOT / "arms" / "planar2.yaml"
GUARD = ROOT / "tests" / "data" / "nan_guard_model.c"


def _task_less(folder: Path) -> Path:
    """arms/planar2.yaml without its task: and controller: sections."""
    data = yaml.safe_load(PLANAR.read_text())
    del data["task"], data["controller"]
    path = folder / "planar_bare.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


@pytest.fixture(scope="module")
def bare(tmp_path_factory):
    folder = tmp_path_factory.mktemp("bare")
    path = _task_less(folder)
    model = modelgen.derive(modelgen.load_arm(path))
    assert main(["emit", str(path), "--lang", "c", "--out", str(folder / "c")]) == 0
    assert main(["emit", str(path), "--lang", "python", "--out", str(folder / "python")]) == 0
    return path, model, folder


@pytest.mark.slow
def test_emit_without_a_task_writes_the_model_functions_only(bare, capsys):
    _, model, folder = bare
    assert sorted(p.name for p in (folder / "c").iterdir()) == [
        "Makefile", "manifest.json", "planar2_check.c", "planar2_model.c", "planar2_model.h",
        "planar2_test_vectors.h"]
    assert sorted(p.name for p in (folder / "python").iterdir()) == [
        "manifest.json", "planar2_model.py"]
    source = (folder / "c" / "planar2_model.c").read_text()
    assert "controller_step" not in source and "malloc" not in source
    module = load_module(folder / "python" / "planar2_model.py")
    assert not hasattr(module, "Controller")
    for name in ("mass_matrix", "bias_vector", "gravity_vector", "end_effector_position",
                 "end_effector_jacobian", "forward_dynamics"):
        assert callable(getattr(module, name)), name
        assert f"int planar2_{name}(" in source, name


@pytest.mark.slow
@NEEDS_CC
@pytest.mark.skipif(shutil.which("make") is None, reason="no make on PATH")
def test_model_only_make_check_passes_in_both_precisions(bare, tmp_path):
    """The model's functions (CasADi) as shipped test vectors: random coordinates and a NaN
    one the forward dynamics must refuse, run by make check in double and single."""
    path, _, folder = bare
    header = (folder / "c" / "planar2_test_vectors.h").read_text()
    assert "refused: a NaN coordinate" in header and "planar2_tv_want_forward_dynamics" in header
    assert main(["emit", str(path), "--lang", "c", "--out", str(tmp_path / "single"),
                 "--precision", "single"]) == 0
    for sub, label in ((folder / "c", "(double)"), (tmp_path / "single", "(single)")):
        work = tmp_path / f"check_{label[1:-1]}"
        shutil.copytree(sub, work)
        result = subprocess.run(["make", "-s", "check"], cwd=work, capture_output=True,
                                text=True)
        assert result.returncode == 0, result.stdout + result.stderr
        assert label in result.stdout and result.stdout.strip().endswith(": pass")


@NEEDS_CC
def test_the_model_only_c_compiles_warning_free(bare):
    _, _, folder = bare
    result = subprocess.run([compiler(), *STRICT_FLAGS, "-c", "-o", str(folder / "m.o"),
                             str(folder / "c" / "planar2_model.c")],
                            capture_output=True, text=True)
    assert result.returncode == 0 and result.stderr == "", result.stderr


@NEEDS_CC
def test_model_only_functions_agree_with_the_model(bare):
    _, model, folder = bare
    py = load_module(folder / "python" / "planar2_model.py")
    c = CModel(folder / "c")
    n, nj = model.n, model.n_joints
    rng = np.random.default_rng(4)
    for _ in range(30):
        q = np.r_[rng.uniform(-np.pi, np.pi, nj), rng.uniform(-0.05, 0.05, n - nj)]
        qd = rng.normal(0, 2, n)
        tau = rng.normal(0, 5, n)
        M, h, g = model.mass_matrix(q), model.bias_vector(q, qd), model.gravity_vector(q)
        # the forward dynamics from its definition, solved here by NumPy
        rhs = tau - h - g - model.elastic_force(q) - model.damping_matrix(q) @ qd
        expected = {"mass_matrix": (M, (q,)), "bias_vector": (h, (q, qd)),
                    "gravity_vector": (g, (q,)),
                    "end_effector_position": (model.end_effector_position(q), (q,)),
                    "end_effector_jacobian": (model.end_effector_jacobian(q), (q,)),
                    "forward_dynamics": (np.linalg.solve(M, rhs), (q, qd, tau))}
        for name, (value, args) in expected.items():
            scale = max(np.abs(value).max(), 1e-300)
            np.testing.assert_allclose(getattr(py, name)(*args), value, rtol=0,
                                       atol=1e-12 * scale, err_msg=name)
            np.testing.assert_allclose(c.function(name, *args), value, rtol=0,
                                       atol=1e-12 * scale, err_msg=name)
            assert c.last_status == 0, name
        np.testing.assert_allclose(c.function("forward_dynamics", q, qd, tau),
                                   model.forward_dynamics(q, qd, tau), rtol=1e-10, atol=1e-12)


@NEEDS_CC
def test_forward_dynamics_reports_a_failed_factorisation_instead_of_a_number(bare):
    """A coordinate that is not a number fails every pivot test: C returns -1 with qdd zero,
    Python raises; neither returns NaN as if it were a result."""
    _, model, folder = bare
    py = load_module(folder / "python" / "planar2_model.py")
    c = CModel(folder / "c")
    q = np.zeros(model.n)
    q[0] = np.nan
    qdd = c.function("forward_dynamics", q, np.zeros(model.n), np.zeros(model.n))
    assert c.last_status == -1 and np.all(qdd == 0.0)
    with pytest.raises(ValueError, match="forward_dynamics: M\\(q\\) is singular"):
        with np.errstate(invalid="ignore"):
            py.forward_dynamics(q, np.zeros(model.n), np.zeros(model.n))


@NEEDS_CC
@pytest.mark.parametrize("which", ["qd", "tau"])
def test_forward_dynamics_refuses_a_non_finite_rate_or_force(bare, which):
    """A NaN in qd or tau leaves M regular: the old check passed it and both returned NaN
    accelerations as a result (C with 0). Now C returns -1 with qdd zero, Python raises, as
    the model's own forward dynamics refuses a result that is not finite."""
    _, model, folder = bare
    py = load_module(folder / "python" / "planar2_model.py")
    c = CModel(folder / "c")
    args = {"q": np.r_[0.3, -0.6, 0.01, -0.02], "qd": np.zeros(model.n),
            "tau": np.ones(model.n)}
    args[which][1] = np.nan
    qdd = c.function("forward_dynamics", args["q"], args["qd"], args["tau"])
    assert c.last_status == -1 and np.all(qdd == 0.0)
    with pytest.raises(ValueError, match="or an argument or the result is not finite"):
        with np.errstate(invalid="ignore"):
            py.forward_dynamics(args["q"], args["qd"], args["tau"])


def test_model_only_emission_from_python_and_the_binding_kinds(bare, tmp_path):
    _, model, _ = bare
    written = emit_model(model, Target.PYTHON, tmp_path / "py")
    assert [p.name for p in written] == ["planar2_model.py", "manifest.json"]
    with pytest.raises(CompileError, match="not a model-only emission"):
        CModel(ROOT / "generated" / "adam" / "c")


def test_derive_and_modes_work_without_a_task(bare, capsys):
    path, _, _ = bare
    assert main(["derive", str(path)]) == 0
    assert "coordinates   4: theta1, theta2, dy1, dy2" in capsys.readouterr().out
    posture = "theta1=30,theta2=-60"
    assert main(["modes", str(path), "--posture", posture]) == 0
    bare_out = capsys.readouterr().out
    assert "no controller: section" in bare_out
    assert main(["modes", str(PLANAR), "--posture", posture]) == 0
    with_task = capsys.readouterr().out
    # the joints-locked modes are the model's alone: the same with or without the task
    locked = bare_out.split("\n\n")[0]
    assert "modes of the free arm (touching nothing), joints locked:" in locked
    assert locked == with_task.split("\n\n")[0]


def test_modes_plot_without_a_task_is_a_clear_error(bare, capsys, tmp_path):
    path, _, _ = bare
    line = cli_error(capsys, "modes", path, "--plot", tmp_path / "m.png")
    assert "--plot" in line and "no task constraint" in line
    assert not (tmp_path / "m.png").exists()


@pytest.mark.slow
@NEEDS_CC
@pytest.mark.parametrize("flags", FLAG_SETS)
def test_forward_dynamics_refuses_non_finite_arguments_under_any_flags(bare, flags):
    """Each entry of q, qd and tau alone NaN, +inf or -inf: -1 with qdd zero, also under
    -ffast-math (where the old pivot test, a comparison, passed a NaN M and returned 0)."""
    _, _, folder = bare
    source = folder / "c" / "planar2_model.c"
    stdout = run_guard(GUARD, source, flags, folder)
    assert guard_summary(stdout) == (3 * 4 * 3, 0), stdout  # q, qd, tau x 4 x 3 values
    status, qdd = guard_nominal(stdout)
    ref_status, ref_qdd = guard_nominal(run_guard(GUARD, source, "-O0", folder))
    assert status == ref_status == 0
    assert np.abs(qdd - ref_qdd).max() <= 1e-9 * np.abs(ref_qdd).max(), flags



def test_model_only_emission_never_imports_the_control_package(tmp_path):
    """Deriving an arm and emitting its model functions (C and Python) loads nothing of
    modelgen.control: the LDL^T lives with the program IR, the law's spec in emit.law_spec."""
    import sys

    code = ("import sys\nimport modelgen\nfrom modelgen.emit import Target, emit_model\n"
            "from modelgen.model import catalogue\n"
            "model = modelgen.derive(catalogue.planar_two_link(), use_cache=False)\n"
            f"emit_model(model, Target.C, {str(tmp_path / 'c')!r})\n"
            f"emit_model(model, Target.PYTHON, {str(tmp_path / 'py')!r})\n"
            "print('control:', sorted(m for m in sys.modules if m.startswith('modelgen.control')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, timeout=300).stdout.splitlines()[-1]
    assert out == "control: []", out
