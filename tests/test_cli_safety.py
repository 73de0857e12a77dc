"""The command line never shows a traceback, never loses a user's file and checks every number:
each case ends in one line ``modelgen: error: ...`` on standard error and exit code 2."""

from __future__ import annotations

import time
from pathlib import Path

import pytest
from helpers import cli_error

import modelgen.cli.equations as equations
from modelgen.analysis.constraint import Constraint
from modelgen.analysis.decompose import decompose
from modelgen.cli import main
from modelgen.errors import ConstraintError
from modelgen.model.arm import load_arm
from modelgen.model.derive import derive
from modelgen.model.settings import MAX_SAMPLES, DecompositionSettings

ROOT = Path(__file__).resolve().parent.parent
ADAM = ROOT / "arms" / "adam.yaml"
PNG = b"\x89PNG\r\n\x1a\n"


def fails(capsys, argv: list[str], *fragments: str) -> str:
    """Run ``main(argv)``; it must return 2 with one error line containing ``fragments``."""
    line = cli_error(capsys, *argv)
    for fragment in fragments:
        assert fragment in line, (fragment, line)
    return line + "\n"


# ---- numbers from the command line -----------------------------------------------------------


@pytest.mark.parametrize(("option", "value", "expected"), [
    ("--samples", "100000000", "an integer from 1 to 100000"),
    ("--samples", "0", "an integer from 1 to 100000"),
    ("--samples", "1.5", "not an integer"),
    ("--range", "1e308", "at most 180"),
    ("--range", "nan", "positive angle"),
    ("--range", "inf", "positive angle"),
    ("--range", "-5", "positive angle"),
    ("--range", "0", "positive angle"),
    ("--range", "twenty", "not a number"),
    ("--threshold", "0", "between 0 and 1"),
    ("--threshold", "1", "between 0 and 1"),
    ("--threshold", "nan", "between 0 and 1"),
])
def test_decompose_numbers_are_checked(capsys, option, value, expected):
    fails(capsys, ["decompose", ADAM, option, value], f"{option}: ", expected)


def test_decompose_bounds_hold_from_python_too():
    model = derive(load_arm(ADAM))
    wall, nominal = Constraint.from_task(model.arm.task), model.arm.task.nominal
    with pytest.raises(ConstraintError, match="integer >= 1 and <= 100000"):
        decompose(model, wall, nominal=nominal,
                  options=DecompositionSettings(samples=MAX_SAMPLES + 1))
    with pytest.raises(ConstraintError, match="at most 180"):
        decompose(model, wall, nominal=nominal, options=DecompositionSettings(range_deg=1e308))


@pytest.mark.slow
@pytest.mark.parametrize(("posture", "expected"), [
    ("theta2=30,theta2=40", "theta2 is given twice"),
    (",,,", "empty item"),
    ("theta2=30,,theta1=0", "empty item"),
    ("", "empty"),
    ("theta2=nan", "finite angle"),
    ("theta2=inf", "finite angle"),
    ("theta2=1e9", "within +-720"),
    ("theta2=thirty", "not a number"),
    ("theta9=3", "NAME one of theta1, theta2, theta4"),
])
def test_modes_posture_is_checked(capsys, posture, expected):
    fails(capsys, ["modes", ADAM, "--posture", posture], "--posture: ", expected)


def test_modes_posture_accepts_good_values(capsys):
    assert main(["modes", str(ADAM), "--posture", " theta2 = 30 , theta4=-30"]) == 0
    assert "theta2 30.00, theta4 -30.00 deg" in capsys.readouterr().out


# ---- file targets ---------------------------------------------------------------------------


def test_show_into_a_missing_folder_creates_it(capsys, tmp_path):
    target = tmp_path / "missing" / "dir" / "x.tex"
    assert main(["show", str(ADAM), "--latex", "--compact", "-o", str(target)]) == 0
    assert target.read_text(encoding="utf-8").startswith("% adam: ")


def test_show_to_a_folder_is_refused(capsys, tmp_path):
    fails(capsys, ["show", ADAM, "--latex", "-o", tmp_path], str(tmp_path), "is a folder")


@pytest.mark.slow
def test_show_refuses_a_users_file_unless_forced(capsys, tmp_path):
    target = tmp_path / "paper.tex"
    target.write_text("my paper\n")
    fails(capsys, ["show", ADAM, "--latex", "--compact", "-o", target], "refusing to overwrite",
          str(target), "--force")
    assert target.read_text() == "my paper\n"
    assert main(["show", str(ADAM), "--latex", "--compact", "-o", str(target), "--force"]) == 0
    assert target.read_text().startswith("% adam: ")
    # written by modelgen now: rewritten without --force
    assert main(["show", str(ADAM), "--latex", "--compact", "-o", str(target)]) == 0


def test_decompose_plot_must_be_png(capsys, tmp_path):
    fails(capsys, ["decompose", ADAM, "--plot", tmp_path / "x.txt"], "x.txt", "must end in .png")
    assert not (tmp_path / "x.txt").exists()


@pytest.mark.slow
def test_decompose_plot_refuses_a_users_file_unless_forced(capsys, tmp_path):
    target = tmp_path / "jphi.png"
    target.write_bytes(b"my figure")
    fails(capsys, ["decompose", ADAM, "--plot", target], "refusing to overwrite", "jphi.png")
    assert target.read_bytes() == b"my figure"
    assert main(["decompose", str(ADAM), "--samples", "5", "--plot", str(target),
                 "--force"]) == 0
    assert target.read_bytes()[:8] == PNG


def test_modes_plot_is_checked_before_computing(capsys, tmp_path):
    fails(capsys, ["modes", ADAM, "--plot", tmp_path / "modes.pdf"], "must end in .png")
    target = tmp_path / "modes.png"
    target.write_bytes(b"my figure")
    fails(capsys, ["modes", ADAM, "--plot", target], "refusing to overwrite", "modes.png")
    assert target.read_bytes() == b"my figure"


@pytest.mark.slow
def test_modes_plot_with_force(capsys, tmp_path):
    target = tmp_path / "modes.png"
    target.write_bytes(b"my figure")
    assert main(["modes", str(ADAM), "--plot", str(target), "--force"]) == 0
    assert target.read_bytes()[:8] == PNG


@pytest.mark.slow
def test_emit_out_must_be_a_folder(capsys, tmp_path):
    afile = tmp_path / "afile"
    afile.write_text("x")
    fails(capsys, ["emit", ADAM, "--lang", "c", "--out", afile], str(afile), "not a folder")
    fails(capsys, ["emit", ADAM, "--lang", "c", "--out", afile / "sub"],
          "is a file, not a folder")
    assert afile.read_text() == "x"


@pytest.mark.slow
def test_emit_out_with_a_dangling_link(capsys, tmp_path):
    outside = tmp_path / "elsewhere.h"
    out = tmp_path / "out"
    out.mkdir()
    (out / "adam_controller.h").symlink_to(outside)
    fails(capsys, ["emit", ADAM, "--lang", "c", "--out", out], "symbolic link")
    assert not outside.exists()


@pytest.mark.parametrize("user_file", ["report.md", "y.csv", "z.png"])
def test_reproduce_refuses_a_users_file_before_running_anything(capsys, tmp_path, user_file):
    out = tmp_path / "out"
    out.mkdir()
    (out / user_file).write_text("mine\n")
    start = time.perf_counter()
    fails(capsys, ["reproduce", "--out", out], "refusing to overwrite", user_file, "--force")
    assert time.perf_counter() - start < 5.0, "refused up front, before any simulation"
    assert sorted(p.name for p in out.iterdir()) == [user_file], "nothing was written"
    assert (out / user_file).read_text() == "mine\n"


def test_simulate_refuses_a_users_csv_before_running(capsys, tmp_path):
    (tmp_path / "y.csv").write_text("mine\n")
    fails(capsys, ["simulate", ADAM, "--experiment", "y", "--out", tmp_path],
          "refusing to overwrite", "y.csv")
    assert (tmp_path / "y.csv").read_text() == "mine\n"


# ---- the last resort ------------------------------------------------------------------------


@pytest.mark.parametrize(("error", "expected"), [
    (FileNotFoundError(2, "No such file or directory", "gone.yaml"),
     "gone.yaml: No such file or directory"),
    (PermissionError(13, "Permission denied"), "Permission denied"),
    (RecursionError("maximum recursion depth exceeded"), "nested too deeply"),
    (MemoryError(), "out of memory"),
    (ValueError("could not convert\nover two lines"), "could not convert; over two lines"),
])
def test_unexpected_errors_become_one_line(capsys, monkeypatch, error, expected):
    def broken(args):
        raise error

    monkeypatch.setattr(equations, "cmd_derive", broken)
    fails(capsys, ["derive", ADAM], expected)


def test_no_arguments_prints_the_help(capsys):
    assert main([]) == 0
    out, err = capsys.readouterr()
    assert out.startswith("usage: modelgen") and not err
