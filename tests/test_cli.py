"""The ``modelgen`` command, in-process and as a subprocess."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

from modelgen.cli import main

ADAM = Path(__file__).parent.parent / "arms" / "adam.yaml"

GOOD_ARM = """\
name: onelink
chain:
  - {type: joint, name: theta1, axis: [0, 0, 1], drive_inertia: 0.1}
  - type: elastic_link
    name: link1
    length: 0.5
    elastic_length: 0.4
    EI: 288.1
    tip_mass: 0.7
end_effector: {point: [0, 0, 0]}
"""

#: Broken arm files: (text, the field path the error must name, the problem).
BAD_ARMS = {
    "negative-EI": (GOOD_ARM.replace("EI: 288.1", "EI: -288.1"), "chain[1].EI",
                    "must be positive"),
    "typo": (GOOD_ARM.replace("tip_mass", "tip_mas"), "chain[1].tip_mas",
             "did you mean 'tip_mass'?"),
    "key-twice": (GOOD_ARM.replace("length: 0.5", "length: 0.5\n    length: 0.6"),
                  "chain[1].length", "given twice"),
    "hostile-name": (GOOD_ARM.replace("name: theta1", "name: 'a*/b'"), "chain[0].name",
                     "is not a valid name"),
    "unhashable-type": (GOOD_ARM.replace("type: joint", "type: [joint]"), "chain[0].type",
                        "must be one of"),
}


@pytest.fixture(autouse=True)
def cache_dir(tmp_path, monkeypatch) -> Path:
    """Every test caches into its own folder, never the user's cache."""
    folder = tmp_path / "cache"
    monkeypatch.setenv("MODELGEN_CACHE_DIR", str(folder))
    return folder


def run(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "modelgen.cli", *args], cwd=cwd,
                          capture_output=True, text=True, timeout=300, check=False)


def check_summary(out: str) -> None:
    assert "arm           adam (" in out
    assert "coordinates   7: theta1, theta2, theta4, dy3, dz3, dy5, dz5" in out
    assert "joints      3: theta1, theta2, theta4" in out
    assert "deflections 4: dy3, dz3, dy5, dz5" in out
    assert re.search(r"quantity\s+size\s+CasADi ops", out)
    for key, size in [("mass_matrix", "7x7"), ("stiffness_matrix", "7x7"),
                      ("bias_vector", "7"), ("gravity_vector", "7"),
                      ("end_effector_position", "3"), ("end_effector_jacobian", "3x7")]:
        row = re.search(rf"^{key}\s+(\S+)\s+(\d+)$", out, re.MULTILINE)
        assert row, key
        assert row.group(1) == size, key
        assert int(row.group(2)) > 0, key
    assert re.search(r"^symbolic program \d+ intermediates, \d+ SymPy operations$", out,
                     re.MULTILINE)
    assert re.search(r"^time\s+\d+\.\d{3} s \((derived|loaded from cache)\)$", out, re.MULTILINE)


# ---- derive ---------------------------------------------------------------------------------


def test_derive_adam(capsys, cache_dir):
    assert main(["derive", str(ADAM)]) == 0
    out, err = capsys.readouterr()
    check_summary(out)
    assert "(derived)" in out
    assert "Traceback" not in err
    assert list(cache_dir.glob("adam-*.json")), "the cache went to MODELGEN_CACHE_DIR"

    assert main(["derive", str(ADAM)]) == 0
    out, _ = capsys.readouterr()
    check_summary(out)
    assert "(loaded from cache)" in out


def test_derive_no_cache(capsys, cache_dir):
    assert main(["derive", str(ADAM), "--no-cache"]) == 0
    out, _ = capsys.readouterr()
    check_summary(out)
    assert "(derived)" in out
    assert not cache_dir.exists() or not any(cache_dir.iterdir())


@pytest.mark.parametrize("case", sorted(BAD_ARMS))
def test_derive_bad_arm(capsys, tmp_path, case):
    text, field, problem = BAD_ARMS[case]
    path = tmp_path / "bad.yaml"
    path.write_text(text, encoding="utf-8")
    assert main(["derive", str(path)]) == 2
    out, err = capsys.readouterr()
    assert out == ""
    assert err.startswith("modelgen: error: ")
    assert f"{path}: {field}: " in err
    assert problem in err
    assert "Traceback" not in err
    assert len(err.strip().splitlines()) == 1


def test_derive_missing_file(capsys, tmp_path):
    path = tmp_path / "no-such-arm.yaml"
    assert main(["derive", str(path)]) == 2
    out, err = capsys.readouterr()
    assert out == ""
    assert err == f"modelgen: error: {path}: file not found\n"


def test_good_arm_file_derives(capsys, tmp_path):
    path = tmp_path / "good.yaml"
    path.write_text(GOOD_ARM, encoding="utf-8")
    assert main(["derive", str(path)]) == 0
    out, _ = capsys.readouterr()
    assert "coordinates   3: theta1, dy_link1, dz_link1" in out
    assert re.search(r"^mass_matrix\s+3x3\s+\d+$", out, re.MULTILINE)


# ---- show -----------------------------------------------------------------------------------


@pytest.mark.slow
def test_show_latex_compact_to_file(capsys, tmp_path):
    target = tmp_path / "adam.tex"
    assert main(["show", str(ADAM), "--latex", "--compact", "-o", str(target)]) == 0
    out, err = capsys.readouterr()
    text = target.read_text(encoding="utf-8")
    assert out == f"wrote {target} ({len(text)} characters)\n"
    assert "Traceback" not in err
    assert r"\theta_{1}" in text
    assert r"\delta_{y3}" in text
    assert "M(q)" in text
    assert r"h(q,\dot q)" in text
    assert r"\begin{align*}" in text  # compact: the intermediates' definitions follow
    assert text.startswith("% adam: q = (theta1, theta2, theta4, dy3, dz3, dy5, dz5)\n")


# ---- argument errors ------------------------------------------------------------------------


@pytest.mark.parametrize(("argv", "message"), [
    (["derive", "ARM", "--frobnicate"], "unrecognized arguments: --frobnicate"),
    (["show", "ARM", "--latex", "--pdf"], "unrecognized arguments: --pdf"),
    (["--frobnicate"], "the following arguments are required: COMMAND"),
    (["compile", "ARM"], "invalid choice: 'compile'"),
    (["derive"], "the following arguments are required: arm"),
])
def test_bad_arguments(capsys, argv, message):
    argv = [str(ADAM) if a == "ARM" else a for a in argv]
    with pytest.raises(SystemExit) as info:
        main(argv)
    assert info.value.code == 2
    out, err = capsys.readouterr()
    assert out == ""
    assert "usage: modelgen" in err
    assert message in err


def test_version(capsys):
    from modelgen import __version__

    with pytest.raises(SystemExit) as info:
        main(["--version"])
    assert info.value.code == 0
    assert capsys.readouterr().out == f"modelgen {__version__}\n"


# ---- as a subprocess ------------------------------------------------------------------------


@pytest.mark.slow
def test_subprocess_derive_adam(tmp_path, cache_dir):
    result = run("derive", str(ADAM), cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    assert "Traceback" not in result.stderr
    check_summary(result.stdout)
    assert list(cache_dir.glob("adam-*.json")), "the subprocess cached into MODELGEN_CACHE_DIR"


@pytest.mark.slow
@pytest.mark.parametrize("case", ["negative-EI", "key-twice", "missing"])
def test_subprocess_bad_arm(tmp_path, case):
    if case == "missing":
        path, field, problem = tmp_path / "missing.yaml", None, "file not found"
    else:
        text, field, problem = BAD_ARMS[case]
        path = tmp_path / "bad.yaml"
        path.write_text(text, encoding="utf-8")
    result = run("derive", str(path), cwd=tmp_path)
    assert result.returncode != 0
    assert result.returncode == 2
    assert result.stdout == ""
    assert "Traceback" not in result.stderr
    assert result.stderr.startswith("modelgen: error: ")
    where = f"{path}: {field}: " if field else f"{path}: "
    assert where in result.stderr
    assert problem in result.stderr


def test_subprocess_unknown_option(tmp_path):
    result = run("derive", str(ADAM), "--frobnicate", cwd=tmp_path)
    assert result.returncode == 2
    assert "Traceback" not in result.stderr
    assert "unrecognized arguments: --frobnicate" in result.stderr


def test_the_command_line_offers_the_package_s_fields_and_controllers():
    """The CLI keeps its own copies (help needs no model): they must be the package's."""
    from modelgen.cli import options
    from modelgen.model.fields import FIELDS
    from modelgen.sim.controllers import CONTROLLERS

    assert options.FIELDS == FIELDS
    assert options.CONTROLLERS == CONTROLLERS
