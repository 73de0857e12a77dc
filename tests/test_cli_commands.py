"""What the commands say and do: help without arguments, experiment names checked before any
work, the experiments file's comparison plots, ``print(decomposition)``."""

from __future__ import annotations

import numpy as np
import pytest
import yaml
from helpers import ADAM, ROOT, cli_error

from modelgen import cli
from modelgen.errors import ExperimentError
from modelgen.sim.experiment_file import experiments_from_dict, load_experiments

EXPERIMENTS = ROOT / "arms" / "adam-experiments.yaml"


def test_modelgen_without_arguments_prints_the_help(capsys):
    assert cli.main([]) == 0
    out = capsys.readouterr().out
    assert out.startswith("usage: modelgen")
    for command in ("derive", "show", "decompose", "emit", "reproduce", "simulate", "modes",
                    "import-urdf"):
        assert command in out


def test_every_option_has_help_text():
    parser = cli.build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    for name, command in sub.choices.items():
        for action in command._actions:
            if action.dest == "help":
                continue
            assert action.help, f"modelgen {name}: {action.option_strings or action.dest}"


def test_simulate_checks_the_experiment_name_before_deriving(capsys, monkeypatch, tmp_path):
    import modelgen.pipeline as pipeline

    def no_derivation(*args, **kwargs):
        raise AssertionError("derived before the experiment name was checked")

    monkeypatch.setattr(pipeline, "derive", no_derivation)
    line = cli_error(capsys, "simulate", ADAM, "--experiment", "nope", "--out", tmp_path)
    assert ("no experiment named nope; known: y, z, z-suppressed, z-suppressed-sensed, "
            "z-suppressed-static") in line
    assert not any(tmp_path.iterdir())


def test_the_adam_file_declares_its_comparison():
    assert load_experiments(EXPERIMENTS).comparisons == (
        ("z", "z-suppressed"), ("z", "z-suppressed", "z-suppressed-sensed", "z-suppressed-static"))


def _data() -> dict:
    data = yaml.safe_load(EXPERIMENTS.read_text(encoding="utf-8"))
    data.pop("arm")
    data["defaults"]["wall"].update(normal=[0, 1, 0], offset=0.375)
    return data


@pytest.mark.parametrize(("compare", "expected"), [
    ([["y", "z"], ["z", "z-suppressed", "y"]], (("y", "z"), ("z", "z-suppressed", "y"))),
    (None, ()),
])
def test_comparisons_are_read(compare, expected):
    data = _data()
    data.pop("compare", None)
    if compare is not None:
        data["compare"] = compare
    assert experiments_from_dict(data, source="mine.yaml").comparisons == expected


@pytest.mark.parametrize(("compare", "message"), [
    (["z"], "compare: a comparison needs 2 to 6 experiments, got 1"),
    (["z", "w"], "compare[1]: 'w' is not an experiment of this file (y, z, z-suppressed, "
                 "z-suppressed-sensed, z-suppressed-static)"),
    (["z", "z"], "compare: names an experiment twice"),
    ("z", "compare: must be a list of experiment names"),
    ([["y", "z"]] * 9, "compare: at most 8 comparison plots, got 9"),
    ([["y", "z"], ["y", 3]], "compare[1][1]: '3' is not an experiment"),
])
def test_bad_comparisons_name_the_field(compare, message):
    data = _data()
    data["compare"] = compare
    with pytest.raises(ExperimentError) as info:
        experiments_from_dict(data, source="mine.yaml")
    assert f"mine.yaml: {message}" in str(info.value)


def test_print_of_a_decomposition_is_its_table(adam_pipeline):
    dec = adam_pipeline.decomposition
    assert str(dec) == dec.report() and str(dec).startswith(dec.table())
    assert "array(" not in str(dec) and "array(" not in repr(dec)
    assert repr(dec) == (f"Decomposition(phi={dec.constraint!r}, constrained={dec.constrained}, "
                         f"free={dec.free})")


def _readme_rows() -> dict[str, str]:
    """The rows of the README's command table, by command name."""
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    section = text.split("## Commands", 1)[1].split("\n## ", 1)[0]
    rows = {}
    for line in section.splitlines():
        if line.startswith("| `modelgen "):
            rows[line.split()[2].rstrip("`")] = line
    return rows


def test_the_readme_command_table_lists_every_command_and_option():
    parser = cli.build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    rows = _readme_rows()
    for name, command in sub.choices.items():
        assert name in rows, f"README: no row for modelgen {name}"
        for action in command._actions:
            if action.dest == "help" or not action.option_strings:
                continue
            longest = max(action.option_strings, key=len)
            assert longest in rows[name], f"README: modelgen {name} row lacks {longest}"


# ---- modes: free arm or against the wall, numbered the same in table and plot ----------------


def test_contact_stiffness_is_the_wall_forces_derivative(adam_pipeline):
    """k_w j_n^T j_n against a central difference of the generalised wall force
    -k_w J^T n (n . p - offset) about a posture on the wall."""
    from modelgen.analysis.modes import contact_stiffness
    from modelgen.analysis.statics import static_deflection

    model, constraint = adam_pipeline.model, adam_pipeline.constraint
    theta = np.array(adam_pipeline.decomposition.nominal, dtype=float)[:model.n_joints]
    q0 = np.concatenate([theta, static_deflection(model, theta)])
    n, offset = np.array([0.0, 1.0, 0.0]), 0.375    # phi = y - 0.375
    k_w = 1e4

    def force(q):
        return -k_w * model.end_effector_jacobian(q).T @ n * (n @ model.end_effector_position(q)
                                                               - offset)

    h = 1e-6
    fd = np.column_stack([(force(q0 + h * e) - force(q0 - h * e)) / (2 * h)
                          for e in np.eye(model.n)])
    np.testing.assert_allclose(contact_stiffness(model, q0, constraint, k_w), -fd,
                               rtol=1e-6, atol=1e-6 * k_w)


@pytest.mark.slow
def test_modes_against_the_wall_are_stiffer_and_say_so(capsys):
    assert cli.main(["modes", str(ADAM), "--contact", "10000"]) == 0
    out = capsys.readouterr().out
    assert "modes against the wall phi = y - 0.375 (k_w = 10000 N/m" in out
    first = [float(line.split()[1]) for line in out.splitlines()
             if line.strip().startswith("1 ")]
    assert cli.main(["modes", str(ADAM)]) == 0
    free = capsys.readouterr().out
    assert "4 modes of the free arm (touching nothing), joints locked:" in free
    free_first = [float(line.split()[1]) for line in free.splitlines()
                  if line.strip().startswith("1 ")]
    assert all(c > f for c, f in zip(first, free_first, strict=True))
    line = cli_error(capsys, "modes", ADAM, "--contact", "-3")
    assert "--contact: expected a wall stiffness in N/m" in line


def test_plot_numbers_the_modes_as_the_table_does(adam_pipeline):
    from modelgen.analysis.modes import deflection_modes
    from modelgen.analysis.modes_path import modes_along

    model = adam_pipeline.model
    path = np.asarray(adam_pipeline.decomposition.path_q)[::8]
    start = len(path) // 2
    along = modes_along(model, path, start=start)
    table = deflection_modes(model, path[start]).frequencies_hz
    np.testing.assert_allclose(along.locked_frequencies_hz[start], table)
    assert along.start == start
    with pytest.raises(ValueError, match="start must index the path"):
        modes_along(model, path, start=len(path))


@pytest.mark.slow
def test_a_closed_pipe_ends_quietly(tmp_path) -> None:
    """Reproducer: ``modelgen modes ... | head`` ended with "modelgen: error: Broken pipe".
    The reader gone, modelgen exits with 141 (128 + SIGPIPE) and says nothing."""
    import os
    import subprocess
    import sys

    for argv in (["derive", str(ADAM)], []):
        read, write = os.pipe()
        os.close(read)                                   # the reader has gone before any output
        try:
            done = subprocess.run([sys.executable, "-m", "modelgen.cli", *argv], stdout=write,
                                  stderr=subprocess.PIPE, text=True, timeout=120,
                                  cwd=tmp_path)
        finally:
            os.close(write)
        # 141 (argparse's help swallows the error itself: 0)
        assert done.returncode == (141 if argv else 0) and done.stderr == "", argv
