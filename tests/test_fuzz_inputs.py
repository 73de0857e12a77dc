"""Fuzzing the inputs a user controls: arm, experiment and flex files, and command lines.

Hypothesis mutates the shipped files (a value replaced by a hostile one, a key dropped or
added, a snippet spliced into the text) and builds command lines from the CLI's options with
hostile values. Every case must end in a result or a :class:`~modelgen.errors.ModelgenError`
that names what is wrong (for the CLI: one ``modelgen: error:`` line, or argparse's usage
error), never another exception, a traceback or a hang (each case runs under a time limit).
1,000 cases in all, derandomised so that a failure reproduces.
"""

from __future__ import annotations

import contextlib
import io
import math
import os
import shutil
import signal
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import yaml

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from modelgen.cli import main  # noqa: E402
from modelgen.control import Gains  # noqa: E402
from modelgen.errors import FieldError, ModelgenError  # noqa: E402
from modelgen.model import catalogue  # noqa: E402
from modelgen.model.arm import load_arm  # noqa: E402
from modelgen.model.settings import TaskSettings  # noqa: E402
from modelgen.model.urdf import import_urdf  # noqa: E402
from modelgen.sim.experiment_file import load_experiments  # noqa: E402

ARMS = catalogue.ARMS_DIR
ADAM = ARMS / "adam.yaml"
ADAM_EXPERIMENTS = ARMS / "adam-experiments.yaml"
URDF = ARMS / "urdf" / "two_link_flex.urdf"
FLEX = ARMS / "urdf" / "two_link_flex.flex.yaml"
#: Seconds a single case may take (loading is milliseconds; a CLI case may derive ADAM).
CASE_SECONDS = 20

_BASE = settings(derandomize=True, deadline=None, database=None, print_blob=True,
                 suppress_health_check=list(HealthCheck))


def fuzz(cases: int) -> settings:
    """Hypothesis settings for ``cases`` derandomised examples."""
    return settings(_BASE, max_examples=cases)


@contextlib.contextmanager
def time_limit(seconds: int = CASE_SECONDS) -> Iterator[None]:
    """Fail the case (not hang the suite) when it runs longer than ``seconds``."""
    def expired(signum: int, frame: Any) -> None:
        raise TimeoutError(f"a fuzz case ran over {seconds} s")

    previous = signal.signal(signal.SIGALRM, expired)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)


# ---- hostile values and mutations -------------------------------------------------------------

HOSTILE_TEXT = [
    "", " ", "*/", '"""', "'''", "\\N", "\\", "\x00", "\x1b[2J", "\t", "\n", "a" * 300,
    "y - 0.375 # */ int x;", 'y - 0.375 # """', "(y - 0.375 # c\n)", "sin(" * 150 + "x" + ")" * 150,
    "__import__('os').system('true')", "x.__class__", "lambda: 0", "9**9**9", "1/0", "y = 0",
    "../../etc/passwd", "theta1", "static", "touch", "velocity_servo", "NaN", ".inf", "1e400",
    "é", "😀", "%s%n", "{{ 7*7 }}", "{% raw %}", "&a", "*a", "!!python/object:os.system",
]

numbers = st.one_of(
    st.integers(min_value=-(10**400), max_value=10**400),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0, -1, 1, 1e-300, 1e300, 2**63, -(2**63), 0.5, 1e308]),
)
scalars = st.one_of(numbers, st.booleans(), st.none(), st.sampled_from(HOSTILE_TEXT),
                    st.text(max_size=40))


def _nested(depth: int) -> Any:
    value: Any = 1
    for _ in range(depth):
        value = [value]
    return value


hostile_values = st.one_of(
    scalars,
    st.lists(scalars, max_size=5),
    st.dictionaries(st.sampled_from(["x", "y", "z", "type", "name", "EI", "normal"]), scalars,
                    max_size=3),
    st.integers(min_value=20, max_value=60).map(_nested),
)

SNIPPETS = ["&a [1, 2]", "*a", "<<: *a", "\t", "\x00", "!!python/object:os.system ['true']",
            "{", "]", ": :", "? ", "---", "...", "%YAML 1.1", "x" * 5000, "\n" + "- " * 300,
            "[" * 200, "{a: " * 100, "'", '"', "#", "\ufeff", "\r"]


def _paths(data: Any, prefix: tuple = ()) -> list[tuple]:
    """Every path (keys and indices) into nested data."""
    out = [prefix]
    if isinstance(data, dict):
        for key, value in data.items():
            out += _paths(value, prefix + (key,))
    elif isinstance(data, list):
        for i, value in enumerate(data):
            out += _paths(value, prefix + (i,))
    return out


def _set(data: Any, path: tuple, value: Any) -> Any:
    if not path:
        return value
    head, rest = path[0], path[1:]
    data[head] = _set(data[head], rest, value)
    return data


def _delete(data: Any, path: tuple) -> Any:
    parent = data
    for key in path[:-1]:
        parent = parent[key]
    del parent[path[-1]]
    return data


@st.composite
def mutated_text(draw: st.DrawFn, original: str) -> str:
    """The text of ``original`` (YAML) with one structural or textual mutation."""
    kind = draw(st.sampled_from(["replace", "replace", "delete", "add", "splice", "splice"]))
    if kind == "splice":
        at = draw(st.integers(min_value=0, max_value=len(original)))
        return original[:at] + draw(st.sampled_from(SNIPPETS)) + original[at:]
    data = yaml.safe_load(original)
    paths = _paths(data)
    path = draw(st.sampled_from(paths))
    if kind == "replace":
        data = _set(data, path, draw(hostile_values))
    elif kind == "delete" and path:
        data = _delete(data, path)
    else:
        target = data
        for key in path:
            target = target[key]
        if isinstance(target, dict):
            target[draw(st.sampled_from(["K_fii", "EII", "typo", "normal", "x", "__class__"]))] \
                = draw(hostile_values)
        elif isinstance(target, list):
            target.append(draw(hostile_values))
    return yaml.safe_dump(data, allow_unicode=True, width=10**6)


def _assert_names_the_problem(exc: ModelgenError, source: Path) -> None:
    message = str(exc)
    assert message.strip(), "an error without a message"
    assert "\n" not in message.strip() or isinstance(exc, FieldError), message
    if isinstance(exc, FieldError):
        assert exc.source == str(source) or exc.field, message


@pytest.fixture(scope="module")
def workdir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("fuzz")
    shutil.copy(ADAM, root / "adam.yaml")
    shutil.copy(URDF, root / URDF.name)
    return root


# ---- files --------------------------------------------------------------------------------------


@pytest.mark.slow
@fuzz(350)
@given(data=st.data())
def test_mutated_arm_files_load_or_fail_clearly(workdir: Path, data: st.DataObject) -> None:
    path = workdir / "arm.yaml"
    path.write_text(data.draw(mutated_text(ADAM.read_text(encoding="utf-8"))), encoding="utf-8")
    with time_limit():
        try:
            arm = load_arm(path)
            TaskSettings.from_arm(arm)
            Gains.from_section(arm.controller, joints=arm.joint_names,
                               free_deflections=arm.deflection_names, source=arm.source)
        except ModelgenError as exc:
            _assert_names_the_problem(exc, path)


@pytest.mark.slow
@fuzz(250)
@given(data=st.data())
def test_mutated_experiment_files_load_or_fail_clearly(workdir: Path, adam_model: Any,
                                                        data: st.DataObject) -> None:
    path = workdir / "adam-experiments.yaml"
    text = data.draw(mutated_text(ADAM_EXPERIMENTS.read_text(encoding="utf-8")))
    path.write_text(text, encoding="utf-8")
    with time_limit():
        try:
            experiments = load_experiments(path)
        except ModelgenError as exc:
            _assert_names_the_problem(exc, path)
        else:
            for experiment in experiments.values():
                try:
                    experiment.check(adam_model)
                except ModelgenError as exc:
                    _assert_names_the_problem(exc, path)
                assert math.isfinite(experiment.duration) and experiment.duration > 0
                assert math.isfinite(experiment.period) and experiment.period > 0


@pytest.mark.slow
@fuzz(150)
@given(data=st.data())
def test_mutated_flex_files_import_or_fail_clearly(workdir: Path, data: st.DataObject) -> None:
    path = workdir / "flex.yaml"
    path.write_text(data.draw(mutated_text(FLEX.read_text(encoding="utf-8"))), encoding="utf-8")
    with time_limit():
        try:
            import_urdf(workdir / URDF.name, path)
        except ModelgenError as exc:
            _assert_names_the_problem(exc, path)


# ---- command lines ------------------------------------------------------------------------------

NUMBER_TEXT = ["nan", "inf", "-inf", "-1", "0", "1e308", "abc", "", "0.5", "30", "1e9",
               "100000000", "5", "0x10", "1_000", " 2", "-0"]
POSTURES = ["theta2=30", "theta2=30,theta2=40", ",,,", "theta2=nan", "theta2=1e308",
            "nope=3", "theta2", "=3", "theta1=0,theta2=30,theta4=-30", "theta4=inf"]
CONSTRAINTS = ["y - 0.375", "z", "-y + 0.375", "", "y - 0.375 # */", "sin(" * 150 + "y" + ")" * 150,
               "x**2 + y**2 - 1", "__import__('os')", "y = 0.375", "1", "y - 1e400"]


@st.composite
def command_lines(draw: st.DrawFn, root: Path) -> list[str]:
    """A command line of ``modelgen`` with hostile option values."""
    arms = [str(root / "adam.yaml"), str(root / "missing.yaml"), str(root), str(root / "bad.yaml"),
            os.devnull, ""]
    outs = [str(root / "out" / draw(st.sampled_from(["a", "b", "c"]))), str(root / "adam.yaml"),
            str(root / "adam.yaml" / "sub"), str(root / "link"), str(root), "",
            str(root / "plot.txt"), str(root / "plot.png"), str(root / "missing" / "x.png"),
            str(root / "eq.tex")]
    arm = draw(st.sampled_from(arms))
    command = draw(st.sampled_from(["derive", "show", "decompose", "emit", "modes", "simulate",
                                    "import-urdf", "bogus"]))
    argv = [command]
    options: dict[str, list[list[str]]] = {
        "derive": [[arm]],
        "show": [[arm], ["--latex"], ["--compact"], ["-o", draw(st.sampled_from(outs))]],
        "decompose": [[arm], ["--constraint", draw(st.sampled_from(CONSTRAINTS))],
                      ["--threshold", draw(st.sampled_from(NUMBER_TEXT))],
                      ["--range", draw(st.sampled_from(NUMBER_TEXT))],
                      ["--samples", draw(st.sampled_from(NUMBER_TEXT))],
                      ["--plot", draw(st.sampled_from(outs))]],
        "emit": [[arm], ["--lang", draw(st.sampled_from(["c", "python", "rust", ""]))],
                 ["--out", draw(st.sampled_from(outs))],
                 ["--constraint", draw(st.sampled_from(CONSTRAINTS))], ["--force"]],
        "modes": [[arm], ["--posture", draw(st.sampled_from(POSTURES))],
                  ["--plot", draw(st.sampled_from(outs))]],
        "simulate": [[arm], ["--experiment", draw(st.sampled_from(["nope", "", "../x", "y"]))],
                     ["--experiments", str(root / draw(st.sampled_from(["bad.yaml",
                                                                         "missing.yaml"])))],
                     ["--out", draw(st.sampled_from(outs))]],
        "import-urdf": [[draw(st.sampled_from([str(root / URDF.name), arm]))],
                        ["--flex", draw(st.sampled_from([str(FLEX), arm]))],
                        ["-o", draw(st.sampled_from(outs))], ["--force"]],
        "bogus": [[arm]],
    }
    for group in options[command]:
        if group == options[command][0] or draw(st.booleans()):
            argv += group
    return argv


@pytest.mark.slow
@fuzz(250)
@given(data=st.data())
def test_hostile_command_lines_end_in_one_clear_line(workdir: Path, data: st.DataObject) -> None:
    (workdir / "bad.yaml").write_text("name: [unclosed\n", encoding="utf-8")
    link = workdir / "link"
    if not link.is_symlink():   # an earlier example may have written a file there (--force)
        if link.is_dir():
            shutil.rmtree(link)
        link.unlink(missing_ok=True)
        link.symlink_to(workdir / "nowhere" / "target")
    argv = data.draw(command_lines(workdir))
    out, err = io.StringIO(), io.StringIO()
    with time_limit(), contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main(argv)
        except SystemExit as exc:  # argparse: a usage error
            code = exc.code
            assert code in (0, 2), (argv, err.getvalue())
            assert code == 0 or "usage:" in err.getvalue(), (argv, err.getvalue())
            return
    text = err.getvalue()
    assert "Traceback" not in text, (argv, text)
    assert not (workdir / "nowhere").exists(), f"{argv} wrote through a dangling link"
    if code != 0:
        assert code == 2, (argv, code, text)
        errors = [line for line in text.splitlines() if line.startswith("modelgen: error:")]
        assert len(errors) == 1, (argv, text)
