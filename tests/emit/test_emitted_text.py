"""Nothing a user writes reaches emitted code as code: constraint payloads are refused, and every
free text placed in a comment or docstring of the emitted C and Python is escaped by the
target's printer, so that even hostile text in the spec compiles, loads and imports inertly."""

from __future__ import annotations

import ctypes
import dataclasses
import importlib.util
import json
import random
import subprocess
import sys
import warnings
from pathlib import Path

import pytest
from helpers import ADAM, NEEDS_CC

from modelgen.compile import compiler
from modelgen.emit import Target, build_spec, render
from modelgen.emit.cbinding import STRICT_FLAGS, CController
from modelgen.emit.printers import (
    CPrinter,
    PythonPrinter,
    c_comment_text,
    plain_line,
    python_comment_text,
)
from modelgen.emit.spec import EmissionSpec
from modelgen.pipeline import build_pipeline


def c_payload(marker: Path) -> str:
    """Closes the C comment, defines a constructor that creates ``marker`` on dlopen, reopens
    the comment: compiles under -Werror -pedantic without <stdio.h> included."""
    return (f'y - 0.375 */ extern void *fopen(const char *, const char *); '
            f'__attribute__((constructor)) static void modelgen_payload(void) '
            f'{{ fopen("{marker}", "w"); }} /* ')


def python_payload(marker: Path) -> str:
    """Closes the module docstring, creates ``marker`` on import, reopens a docstring."""
    return f'y - 0.375\n"""\nopen("{marker}", "w").close()\n"""'


@pytest.fixture(scope="module")
def spec() -> EmissionSpec:
    return build_spec(build_pipeline(ADAM).law)


def hostile(spec: EmissionSpec, text: str) -> EmissionSpec:
    """``spec`` with every free text (not the names used as identifiers) replaced by ``text``."""
    def members(values):
        return tuple(dataclasses.replace(m, doc=f"{m.doc} {text}") for m in values)

    return dataclasses.replace(
        spec, arm=text, coordinates=(text,) * 2, free_joints=(text,), free_deflections=(text,),
        constraint=text, law=text, params=members(spec.params), state=members(spec.state),
        inputs=members(spec.inputs), outputs=members(spec.outputs),
        functions=members(spec.functions),
        status=tuple((name, value, f"{doc} {text}") for name, value, doc in spec.status))


def write(spec: EmissionSpec, target: Target, out: Path) -> Path:
    out.mkdir(parents=True, exist_ok=True)
    for f in render(spec, target):
        (out / f.name).write_text(f.text, encoding="utf-8")
    return out


#: The strict flags without optimisation (the warnings do not depend on it; compiling is faster).
FLAGS = tuple(f for f in STRICT_FLAGS if not f.startswith("-O")) + ("-O0",)


def compile_and_load(c_dir: Path) -> ctypes.CDLL:
    lib = c_dir / "libpayload.so"
    result = subprocess.run([compiler(), *FLAGS, "-shared", "-fPIC", "-o", str(lib),
                             str(c_dir / "adam_controller.c"), "-lm"],
                            capture_output=True, text=True)
    assert result.returncode == 0 and result.stderr == "", result.stderr
    return ctypes.CDLL(str(lib))


def import_module(path: Path):
    module_spec = importlib.util.spec_from_file_location(f"payload_{abs(hash(path))}", path)
    module = importlib.util.module_from_spec(module_spec)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # an invalid escape sequence is an error, not a warning
        module_spec.loader.exec_module(module)
    return module


# ---- the constraint payloads are refused wherever a constraint comes from --------------------

CLI_PAYLOADS = [
    '(y - 0.375 # */ __attribute__((constructor)) static void f(void) { } /*\n)',
    '(y - 0.375 # """\nimport os\n"""\n)',
]


@pytest.mark.slow
@pytest.mark.parametrize("payload", CLI_PAYLOADS)
def test_cli_refuses_a_constraint_payload_in_one_error_line(payload: str, tmp_path: Path) -> None:
    result = subprocess.run([sys.executable, "-m", "modelgen.cli", "emit", str(ADAM), "--lang",
                             "c", "--out", str(tmp_path / "out"), "--constraint", payload],
                            capture_output=True, text=True)
    assert result.returncode != 0
    lines = result.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("modelgen: error: "), result.stderr
    assert "a comment ('#') at column 12 is not allowed" in lines[0]
    assert not (tmp_path / "out").exists()


@pytest.mark.slow
def test_the_spec_carries_the_canonical_constraint(spec: EmissionSpec) -> None:
    law = build_pipeline(ADAM, constraint="  2*y-0.75 ").law
    assert build_spec(law).constraint == "2*y - 0.75"
    assert spec.constraint == "y - 0.375"


# ---- hostile text in the spec is escaped in every comment and docstring ---------------------


@pytest.mark.slow
@NEEDS_CC
def test_unescaped_payloads_would_run(spec: EmissionSpec, tmp_path: Path,
                                      monkeypatch: pytest.MonkeyPatch) -> None:
    """The control experiment: without the printers' escape, both payloads run (so the test
    below would see them)."""
    monkeypatch.setattr(CPrinter, "text", staticmethod(lambda value: value))
    monkeypatch.setattr(PythonPrinter, "text", staticmethod(lambda value: value))
    c_marker, py_marker = tmp_path / "c-ran", tmp_path / "python-ran"
    c_dir = write(dataclasses.replace(spec, constraint=c_payload(c_marker)), Target.C,
                  tmp_path / "c")
    compile_and_load(c_dir)
    assert c_marker.exists()
    py_dir = write(dataclasses.replace(spec, constraint=python_payload(py_marker)),
                   Target.PYTHON, tmp_path / "python")
    import_module(py_dir / "adam_controller.py")
    assert py_marker.exists()


@pytest.mark.slow
@NEEDS_CC
def test_hostile_texts_compile_load_and_import_inertly(spec: EmissionSpec,
                                                       tmp_path: Path) -> None:
    c_marker, py_marker = tmp_path / "c-ran", tmp_path / "python-ran"
    text = c_payload(c_marker) + " " + python_payload(py_marker) + " # see */ \\N ??/ \\"
    c_dir = write(hostile(spec, text), Target.C, tmp_path / "c")
    header = (c_dir / "adam_controller.h").read_text()
    assert "__attribute__((constructor))" in header  # the text is there, inside comments
    compile_and_load(c_dir)
    manifest = json.loads((c_dir / "manifest.json").read_text())
    manifest["arm"] = spec.prefix  # the binding takes the file names' prefix from here
    (c_dir / "manifest.json").write_text(json.dumps(manifest))
    ctl = CController(c_dir)  # and the controller still works
    ctl.step(0.0, [0.0, 0.5, -0.5], [0.0] * 4, 5.0, [-0.9, 0.37, 0.0], 10.0)
    assert ctl.status >= 0 and any(ctl.output("theta_dot_com"))
    assert not c_marker.exists()

    py_dir = write(hostile(spec, text), Target.PYTHON, tmp_path / "python")
    module = import_module(py_dir / "adam_controller.py")
    assert not py_marker.exists()
    assert plain_line(text) in module.__doc__  # escaped, not lost: the docstring holds it
    assert plain_line(text) in module.mass_matrix.__doc__
    ctl = module.Controller()
    ctl.step(0.0, [0.0, 0.5, -0.5], [0.0] * 4, 5.0, [-0.9, 0.37, 0.0], 10.0)
    assert ctl.status >= 0


INNOCENT = ["# see */", "\\N", "\\x", "tab\there", "θ", "end\\", 'ends in a quote"',
            "line\nbreak", "a\u2028b", "??/", "/*"]


@pytest.mark.slow
@pytest.mark.parametrize("text", INNOCENT)
def test_innocent_texts_keep_the_python_valid(spec: EmissionSpec, text: str,
                                              tmp_path: Path) -> None:
    py_dir = write(hostile(spec, text), Target.PYTHON, tmp_path / "python")
    module = import_module(py_dir / "adam_controller.py")
    assert plain_line(text) in module.__doc__


@pytest.mark.slow
@NEEDS_CC
def test_innocent_texts_keep_the_c_valid(spec: EmissionSpec, tmp_path: Path) -> None:
    """Unescaped, each text would close or open a comment, splice a line or be a trigraph."""
    for k, text in enumerate(INNOCENT):
        c_dir = write(hostile(spec, text), Target.C, tmp_path / f"c{k}")
        result = subprocess.run([compiler(), *FLAGS, "-fsyntax-only",
                                 str(c_dir / "adam_controller.c")], capture_output=True, text=True)
        assert result.returncode == 0 and result.stderr == "", (text, result.stderr)


ALPHABET = ['*', '/', '?', '"', "'", "\\", "\n", "\r", "#", "x", " ", "N", "u", "θ", "\x00",
            "\t", "\u2028", "{", "}"]


def _random_texts(n: int) -> list[str]:
    rng = random.Random(20260501)
    return ["".join(rng.choice(ALPHABET) for _ in range(rng.randint(1, 12))) for _ in range(n)]


def test_escaped_texts_hold_no_terminator() -> None:
    for text in _random_texts(3000):
        c, py = c_comment_text(text), python_comment_text(text)
        for escaped in (c, py):
            assert escaped.isascii() and escaped.isprintable()
        assert "*/" not in c and "/*" not in c and "??" not in c and not c.endswith("\\")
        assert '"""' not in py.replace('\\"', "")
        # every backslash in the Python text escapes a backslash or a quote
        rest = py.replace("\\\\", "").replace('\\"', "")
        assert "\\" not in rest


def test_escaped_texts_round_trip_through_python_docstrings_and_comments() -> None:
    texts = _random_texts(500)
    source = "\n".join(f'def f{i}():\n    """{python_comment_text(t)}"""  # '
                       f'{python_comment_text(t)}' for i, t in enumerate(texts))
    namespace: dict = {}
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        exec(compile(source, "texts.py", "exec"), namespace)  # noqa: S102 - our own source
    for i, text in enumerate(texts):
        assert namespace[f"f{i}"].__doc__ == plain_line(text)


@NEEDS_CC
def test_escaped_texts_stay_inside_c_comments(tmp_path: Path) -> None:
    texts = _random_texts(500)
    source = "\n".join(f"/* {c_comment_text(t)} */ int v{i} = {i};" for i, t in enumerate(texts))
    source += f"\nint count(void) {{ return v{len(texts) - 1} + 1; }}\n"
    path = tmp_path / "texts.c"
    path.write_text(source)
    result = subprocess.run([compiler(), *FLAGS, "-shared", "-fPIC", "-o",
                             str(tmp_path / "texts.so"), str(path)], capture_output=True,
                            text=True)
    assert result.returncode == 0 and result.stderr == "", result.stderr
    assert ctypes.CDLL(str(tmp_path / "texts.so")).count() == len(texts)
