"""Hostile input files cannot hang or crash modelgen: every one is a one-line error naming the
file (and the field), fast, for arm, experiments, flex and URDF files."""

from __future__ import annotations

import os
import threading
import time
from pathlib import Path

import pytest
import yaml
from helpers import cli_error

from modelgen import ArmError, arm_from_dict, load_arm
from modelgen.errors import MAX_FILE_BYTES, ExperimentError, read_user_file
from modelgen.model.catalogue import ARMS_DIR
from modelgen.sim.experiment_file import load_experiments

ADAM = ARMS_DIR / "adam.yaml"
ADAM_EXPERIMENTS = ARMS_DIR / "adam-experiments.yaml"
URDF = ARMS_DIR / "urdf" / "two_link_flex.urdf"
FLEX = ARMS_DIR / "urdf" / "two_link_flex.flex.yaml"

BILLION_LAUGHS_YAML = """\
a: &a ["lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol"]
b: &b [*a, *a, *a, *a, *a, *a, *a, *a, *a]
c: &c [*b, *b, *b, *b, *b, *b, *b, *b, *b]
d: &d [*c, *c, *c, *c, *c, *c, *c, *c, *c]
e: &e [*d, *d, *d, *d, *d, *d, *d, *d, *d]
f: &f [*e, *e, *e, *e, *e, *e, *e, *e, *e]
g: &g [*f, *f, *f, *f, *f, *f, *f, *f, *f]
h: &h [*g, *g, *g, *g, *g, *g, *g, *g, *g]
i: &i [*h, *h, *h, *h, *h, *h, *h, *h, *h]
name: laughs
chain: *i
"""
DEEP_YAML = "name: deep\nchain: " + "[" * 3000 + "]" * 3000 + "\n"


def _write(tmp_path: Path, name: str, text: str) -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def _adam_text(**replace: str) -> str:
    text = ADAM.read_text(encoding="utf-8")
    for old, new in replace.items():
        assert old in text
        text = text.replace(old, new)
    return text


# ---- YAML: aliases, nesting, huge integers ----------------------------------------------------


def test_billion_laughs_arm_fails_fast(tmp_path, capsys):
    assert "*h" in BILLION_LAUGHS_YAML and len(BILLION_LAUGHS_YAML) < 1024
    path = _write(tmp_path, "laughs.yaml", BILLION_LAUGHS_YAML)
    start = time.perf_counter()
    with pytest.raises(ArmError, match="anchors and aliases are not accepted") as info:
        load_arm(path)
    assert time.perf_counter() - start < 1.0
    assert info.value.source == str(path) and info.value.field == "a"
    assert "anchor &a (line 1)" in str(info.value)
    assert "anchors and aliases" in cli_error(capsys, "derive", str(path))


def test_a_lone_anchor_is_refused_too(tmp_path):
    path = _write(tmp_path, "arm.yaml", _adam_text(**{"gravity: ": "gravity: &g "}))
    with pytest.raises(ArmError, match=r"gravity: YAML anchor &g \(line \d+\)"):
        load_arm(path)


@pytest.mark.slow
def test_3000_deep_yaml_is_refused_without_recursion_error(tmp_path, capsys):
    path = _write(tmp_path, "deep.yaml", DEEP_YAML)
    with pytest.raises(ArmError, match="nested more than 32 levels deep") as info:
        load_arm(path)
    assert info.value.field.startswith("chain[0][0]")
    assert "nested more than 32" in cli_error(capsys, "derive", str(path))


def test_32_levels_are_read_33_are_not(tmp_path):
    def nested(lists: int) -> str:  # the file's mapping and controller: 2 levels, then lists
        return _adam_text(**{"controller:": "controller:\n  note: " + "[" * lists + "1"
                             + "]" * lists + "\n"})

    with pytest.raises(ArmError, match=r"controller.note: unknown key"):  # read, then checked
        load_arm(_write(tmp_path, "ok.yaml", nested(30)))
    with pytest.raises(ArmError, match=r"controller.note(\[0\]){30}: nested more than 32"):
        load_arm(_write(tmp_path, "deep.yaml", nested(31)))


def test_a_400_digit_integer_in_controller_names_the_field(tmp_path, capsys):
    path = _write(tmp_path, "arm.yaml", _adam_text(**{"K_fp: 0.4": "K_fp: " + "9" * 400}))
    with pytest.raises(ArmError, match=r"\(400 digits\) is too large") as info:
        load_arm(path)
    assert info.value.field == "controller.K_fp"
    line = cli_error(capsys, "derive", str(path))
    assert f"{path}: controller.K_fp: the integer 9999" in line


def test_huge_integers_given_as_data_are_refused():
    data = yaml.safe_load(ADAM.read_text(encoding="utf-8"))
    data["controller"]["K_fp"] = 10 ** 400
    with pytest.raises(ArmError, match="controller.K_fp: the integer is too large"):
        arm_from_dict(data)


def test_an_integer_with_5000_digits_is_refused_before_int_parses_it(tmp_path):
    path = _write(tmp_path, "arm.yaml", _adam_text(**{"K_fp: 0.4": "K_fp: " + "9" * 5000}))
    with pytest.raises(ArmError, match=r"controller.K_fp: the integer .*\(5000 digits\)"):
        load_arm(path)


# ---- names ------------------------------------------------------------------------------------


def test_a_230_character_arm_name_is_refused(tmp_path, capsys):
    long = "a" * 230
    path = _write(tmp_path, "arm.yaml", _adam_text(**{"name: adam": f"name: {long}"}))
    with pytest.raises(ArmError, match="is 230 characters long: a name may have at most 63"):
        load_arm(path)
    line = cli_error(capsys, "derive", str(path))
    assert f"{path}: name: " in line and "ENAMETOOLONG" not in line and "Errno" not in line


def test_names_of_63_characters_are_accepted_and_longer_element_names_refused():
    data = yaml.safe_load(ADAM.read_text(encoding="utf-8"))
    data["name"] = "a" * 63
    assert arm_from_dict(data).name == "a" * 63
    data["chain"][0]["name"] = "j" * 64
    with pytest.raises(ArmError, match=r"chain\[0\]\.name: .* is 64 characters long"):
        arm_from_dict(data)


# ---- files: FIFOs, size ---------------------------------------------------------------------


def error_reading_fifo(fifo: Path, load) -> BaseException | None:
    """What ``load(fifo)`` raises, run with a timeout: a load blocked on the FIFO is
    unblocked (a writer opens and closes it) and the test fails."""
    outcome: list[BaseException | None] = []

    def run() -> None:
        try:
            load(fifo)
            outcome.append(None)
        except BaseException as exc:  # noqa: BLE001 - reported to the caller
            outcome.append(exc)

    worker = threading.Thread(target=run, daemon=True)
    worker.start()
    worker.join(5.0)
    if worker.is_alive():
        os.close(os.open(fifo, os.O_WRONLY | os.O_NONBLOCK))
        worker.join(5.0)
        pytest.fail(f"reading the FIFO {fifo.name} blocked")
    return outcome[0]


def test_a_fifo_is_refused_without_blocking(tmp_path, capsys):
    fifo = tmp_path / "arm.yaml"
    os.mkfifo(fifo)
    error = error_reading_fifo(fifo, load_arm)
    assert isinstance(error, ArmError) and "not a regular file (a FIFO)" in str(error)
    assert "a FIFO" in cli_error(capsys, "derive", str(fifo))


def test_a_2_mb_file_is_refused(tmp_path, capsys):
    path = tmp_path / "arm.yaml"
    path.write_text(ADAM.read_text(encoding="utf-8") + "#" * (2 * 1024 * 1024) + "\n")
    with pytest.raises(ArmError, match="file too large"):
        load_arm(path)
    assert "file too large" in cli_error(capsys, "derive", str(path))


def test_the_size_limit_is_exact(tmp_path):
    path = tmp_path / "f.txt"
    path.write_bytes(b"x" * MAX_FILE_BYTES)
    assert len(read_user_file(path, ArmError)) == MAX_FILE_BYTES
    path.write_bytes(b"x" * (MAX_FILE_BYTES + 1))
    with pytest.raises(ArmError, match="file too large"):
        read_user_file(path, ArmError)


def test_a_directory_and_a_device_are_refused(tmp_path):
    with pytest.raises(ArmError, match="not a regular file \\(a directory\\)"):
        read_user_file(tmp_path, ArmError)
    if os.path.exists("/dev/zero"):  # endless: would be read until memory runs out
        with pytest.raises(ArmError, match="a character device"):
            read_user_file("/dev/zero", ArmError)


# ---- experiments files ------------------------------------------------------------------------


def _experiments_text(**replace: str) -> str:
    text = ADAM_EXPERIMENTS.read_text(encoding="utf-8").replace(
        "arm: adam.yaml", f"arm: {ADAM}")
    for old, new in replace.items():
        assert old in text, old
        text = text.replace(old, new, 1)
    return text


@pytest.mark.parametrize(("text", "expected"), [
    (BILLION_LAUGHS_YAML, "a: YAML anchor &a (line 1): anchors and aliases are not accepted"),
    ("experiments:\n  y: " + "{a: " * 40 + "1" + "}" * 40 + "\n", "nested more than 32"),
    (DEEP_YAML, "nested more than 32"),
])
def test_hostile_yaml_in_an_experiments_file(tmp_path, text, expected):
    path = _write(tmp_path, "experiments.yaml", text)
    with pytest.raises(ExperimentError) as info:
        load_experiments(path)
    assert expected in str(info.value) and str(path) in str(info.value)


@pytest.mark.parametrize(("old", "new", "expected"), [
    ("duration: 3.0", "duration: .inf", "experiments.y.duration: must be finite"),
    ("settle: 0.0", "settle: .nan", "experiments.y.settle: must be finite"),
    ("stiffness: 10000.0", "stiffness: .inf", "experiments.y.wall.stiffness: must be finite"),
    ("friction: 0.2", "friction: 1e400", "experiments.y.wall.friction: must be finite"),
    ("theta1: 300.0", "theta1: .nan", "experiments.y.drive.gains.theta1: must be finite"),
    ("controller: {K_v: 0.0}", "controller: {K_v: .inf}",
     "experiments.y.controller.K_v: must be finite"),
    ("controller: {K_v: 0.0}", "controller: {K_v: " + "1" * 400 + "}",
     "experiments.y.controller.K_v: the integer 1111"),
    ("duration: 3.0", "duration: 100000000.0", "experiments.y.duration: 100000000.0 s is more "
                                               "than 1000000 periods"),
    ("stiffness: 10000.0", "stiffness: 1.0e300",
     "experiments.y.wall.stiffness: 1e+300 is out of range: at most 1e+10 N/m"),
    ("friction: 0.2", "friction: 1000", "experiments.y.wall.friction: 1000 is out of range"),
    ("output_substeps: 5", "output_substeps: 1000000000000",
     "experiments.y.output_substeps: must be a whole number from 1 to 1000"),
])
def test_numbers_in_an_experiments_file_are_finite_and_in_range(tmp_path, old, new, expected):
    path = _write(tmp_path, "experiments.yaml", _experiments_text(**{old: new}))
    with pytest.raises(ExperimentError) as info:
        load_experiments(path)
    assert expected in str(info.value)


def test_a_230_character_experiment_name_is_refused(tmp_path):
    path = _write(tmp_path, "experiments.yaml", _experiments_text(**{"\n  y:\n": "\n  "
                                                                     + "y" * 230 + ":\n"}))
    with pytest.raises(ExperimentError, match="230 characters long: a name may have at most 63"):
        load_experiments(path)


def test_an_experiments_fifo_is_refused(tmp_path):
    fifo = tmp_path / "experiments.yaml"
    os.mkfifo(fifo)
    error = error_reading_fifo(fifo, load_experiments)
    assert isinstance(error, ExperimentError) and "not a regular file" in str(error)


# ---- flex and URDF files ----------------------------------------------------------------------

urdf = pytest.importorskip("modelgen.model.urdf")

from modelgen.model.urdf_read import UrdfError  # noqa: E402


def test_hostile_flex_files(tmp_path):
    laughs = _write(tmp_path, "laughs.flex.yaml", BILLION_LAUGHS_YAML)
    with pytest.raises(UrdfError, match="anchors and aliases are not accepted"):
        urdf.import_urdf(URDF, laughs)
    deep = _write(tmp_path, "deep.flex.yaml", "elastic_links: " + "[" * 3000 + "]" * 3000)
    with pytest.raises(UrdfError, match="nested more than 32"):
        urdf.import_urdf(URDF, deep)
    text = FLEX.read_text(encoding="utf-8")
    big = _write(tmp_path, "big.flex.yaml", text.replace("EI: 250.0", "EI: " + "7" * 400))
    with pytest.raises(UrdfError, match=r"elastic_links.upper_arm.EI: the integer 777"):
        urdf.import_urdf(URDF, big)
    long = _write(tmp_path, "long.flex.yaml", text.replace("dy_upper", "d" * 230))
    with pytest.raises(UrdfError, match=r"elastic_links.upper_arm.deflections\[0\]: .*230 "
                                             "characters long"):
        urdf.import_urdf(URDF, long)
    fifo = tmp_path / "fifo.flex.yaml"
    os.mkfifo(fifo)
    error = error_reading_fifo(fifo, lambda path: urdf.import_urdf(URDF, path))
    assert isinstance(error, UrdfError) and "not a regular file" in str(error)


BILLION_LAUGHS_XML = """<?xml version="1.0"?>
<!DOCTYPE robot [
  <!ENTITY a "lollollollollollollollollollol">
  <!ENTITY b "&a;&a;&a;&a;&a;&a;&a;&a;&a;&a;">
  <!ENTITY c "&b;&b;&b;&b;&b;&b;&b;&b;&b;&b;">
  <!ENTITY d "&c;&c;&c;&c;&c;&c;&c;&c;&c;&c;">
  <!ENTITY e "&d;&d;&d;&d;&d;&d;&d;&d;&d;&d;">
  <!ENTITY f "&e;&e;&e;&e;&e;&e;&e;&e;&e;&e;">
  <!ENTITY g "&f;&f;&f;&f;&f;&f;&f;&f;&f;&f;">
  <!ENTITY h "&g;&g;&g;&g;&g;&g;&g;&g;&g;&g;">
  <!ENTITY i "&h;&h;&h;&h;&h;&h;&h;&h;&h;&h;">
]>
<robot name="&i;"><link name="&i;"/></robot>
"""


def test_billion_laughs_urdf_is_refused_fast(tmp_path, capsys):
    path = _write(tmp_path, "laughs.urdf", BILLION_LAUGHS_XML)
    start = time.perf_counter()
    with pytest.raises(UrdfError, match=r"a DOCTYPE declaration \(line 2\) is not accepted"):
        urdf.import_urdf(path, None)
    assert time.perf_counter() - start < 1.0
    line = cli_error(capsys, "import-urdf", str(path), "--flex", str(FLEX), "-o",
                     str(tmp_path / "out.yaml"))
    assert "DOCTYPE" in line and not (tmp_path / "out.yaml").exists()


def test_deeply_nested_and_huge_urdf_files_are_refused(tmp_path):
    text = URDF.read_text(encoding="utf-8")
    deep = _write(tmp_path, "deep.urdf", text.replace(
        "</robot>", "<x>" * 3000 + "</x>" * 3000 + "</robot>"))
    with pytest.raises(UrdfError, match="nested more than 64 levels deep"):
        urdf.import_urdf(deep, None)
    big = _write(tmp_path, "big.urdf", text + "<!--" + "x" * (2 * 1024 * 1024) + "-->\n")
    with pytest.raises(UrdfError, match="file too large"):
        urdf.import_urdf(big, None)
    broken = _write(tmp_path, "broken.urdf", text.replace("</robot>", "</robt>"))
    with pytest.raises(UrdfError, match="not a valid URDF: mismatched tag"):
        urdf.import_urdf(broken, None)


def test_long_urdf_names_are_shortened_to_63_characters(tmp_path):
    long = "r" * 230
    path = _write(tmp_path, "long.urdf", URDF.read_text(encoding="utf-8")
                  .replace('robot name="two_link_flex"', f'robot name="{long}"')
                  .replace('"joint1"', f'"{"j" * 100}"'))
    description = urdf.import_urdf(path, None)
    assert description["name"] == "r" * 63
    names = [e["name"] for e in description["chain"] if "name" in e]
    assert "j" * 63 in names and all(len(n) <= 63 for n in names)


@pytest.mark.parametrize("tag", ["!!python/object/apply:os.system", "!!python/name:os.system",
                                 "!!python/object/new:os.system"])
def test_python_tags_in_yaml_never_run(tmp_path, tag):
    """The YAML loader is a SafeLoader subclass: a Python tag is an error, never a call."""
    marker = tmp_path / "ran"
    path = tmp_path / "arm.yaml"
    path.write_text(f'name: {tag} ["touch {marker}"]\n', encoding="utf-8")
    with pytest.raises(ArmError, match="not valid YAML"):
        load_arm(path)
    assert not marker.exists()
