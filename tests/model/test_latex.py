"""``modelgen show``: the plain-text summary, and LaTeX that compiles with pdflatex as it is
(skipped where no pdflatex is installed), with no line running off the page."""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import pytest
import sympy as sp

import modelgen
from modelgen.cli import main
from modelgen.model.latex import broken_lines, equations_latex, parameter_latex, symbol_names
from modelgen.model.readable import build_view, text_summary

ROOT = Path(__file__).resolve().parents[2]
ADAM = ROOT / "arms" / "adam.yaml"
THREE_LINK = ROOT / "tests" / "data" / "three_link.yaml"
#: A float printed with more significant digits than the data carry.
LONG_FLOAT = re.compile(r"\d\.?\d{7,}")


@pytest.fixture(scope="module")
def three_link_parameters():
    """The three-link arm in named parameters and its simplified view (a short budget: the
    smallest entries, M[theta1, theta1] among them, come first)."""
    model = modelgen.derive(modelgen.load_arm(THREE_LINK), use_cache=False,
                            symbolic_parameters=True)
    return model, build_view(model, simplify=True, budget=2.0)


def _pdflatex(tex: Path) -> str:
    """Compile ``tex`` with pdflatex (stopping at the first error); the log."""
    pdflatex = shutil.which("pdflatex")
    if pdflatex is None:
        pytest.skip("pdflatex is not installed (e.g. apt-get install texlive-latex-base)")
    run = subprocess.run([pdflatex, "-interaction=nonstopmode", "-halt-on-error",
                          "-no-shell-escape", tex.name], cwd=tex.parent, capture_output=True,
                         text=True, timeout=300)
    log = tex.with_suffix(".log").read_text(encoding="utf-8", errors="replace")
    assert run.returncode == 0, log[-3000:]
    assert tex.with_suffix(".pdf").stat().st_size > 0
    return log


@pytest.mark.slow
@pytest.mark.parametrize("options", [[], ["--parameters"], ["--compact"]],
                         ids=["default", "parameters", "compact"])
@pytest.mark.latex
def test_adam_standalone_compiles_and_fits_the_page(options, tmp_path, capsys):
    target = tmp_path / "adam.tex"
    assert main(["show", str(ADAM), "--latex", "--standalone", *options, "-o",
                 str(target)]) == 0
    assert capsys.readouterr().out.startswith(f"wrote {target}")
    text = target.read_text(encoding="utf-8")
    assert text.startswith(r"\documentclass") and r"\usepackage{amsmath}" in text
    assert not LONG_FLOAT.search(text)
    log = _pdflatex(target)
    assert "Overfull \\hbox" not in log


@pytest.mark.slow
@pytest.mark.latex
def test_three_link_standalone_compiles(three_link_parameters, tmp_path):
    model, view = three_link_parameters
    target = tmp_path / "three_link.tex"
    target.write_text(equations_latex(model, standalone=True, view=view), encoding="utf-8")
    log = _pdflatex(target)
    assert "Overfull \\hbox" not in log
    assert r"m_{\mathrm{link3}}" in target.read_text(encoding="utf-8")


def test_long_expressions_break_into_balanced_lines(adam_model):
    names = symbol_names(adam_model)
    entry = adam_model.symbolic.expanded("mass_matrix")[5, 6]
    lines = broken_lines(entry, names, width=80)
    assert len(lines) > 3
    for line in lines:
        assert line.count(r"\left") == line.count(r"\right"), line
        assert len(line) < 1000
    # nothing lost: the lines hold every symbol of the entry
    text = " ".join(lines)
    for symbol in entry.free_symbols:
        assert names[symbol] in text


@pytest.mark.slow
def test_large_entries_go_in_intermediates_by_default(adam_model):
    view = build_view(adam_model)
    h = view.entries["bias_vector"]
    assert h and all(e.compact for e in h)  # h of ADAM is large fully substituted
    k = view.entries["stiffness_matrix"]
    assert [(e.row, e.col) for e in k] == [(i, i) for i in range(3, 7)]
    assert not any(e.compact for e in k)
    assert view.definitions  # the intermediates the compact entries need follow
    assert len(equations_latex(adam_model, view=view)) < 64_000


@pytest.mark.slow
def test_show_without_a_flag_prints_a_summary(capsys):
    assert main(["show", str(ADAM)]) == 0
    out, err = capsys.readouterr()
    assert out.startswith("adam: 7 coordinates q = (theta1, theta2, theta4, dy3, dz3, dy5, "
                          "dz5)\n")
    assert re.search(r"^  M\[theta1, theta1\] \(\d+ ops, [a-z ]+\) = ", out, re.MULTILINE)
    # K in the data's precision: 3 EI / l_e^3 of link 3 is 18767.1 N/m, not 18767.0617...
    stiffness = 3 * 288.1 / 0.359**3
    assert re.search(rf"^  K\[dy3, dy3\] \(\d+ ops, in the coordinates\) = "
                     rf"{stiffness:.6g}$", out, re.MULTILINE)
    assert not LONG_FLOAT.search(out)
    assert "Traceback" not in err


def test_show_parameters_prints_the_table_and_the_simplified_joint_block(
        three_link_parameters):
    text = text_summary(*three_link_parameters)
    assert re.search(r"^  m_link3 += 0\.3 kg +tip mass of link3$", text, re.MULTILINE)
    assert re.search(r"^  EI_z_link3 += 80 N m\^2 +flexural rigidity of link3", text,
                     re.MULTILINE)
    block = text.split("M(theta): the joint block at zero deflection, simplified:\n")[1]
    m00 = block.splitlines()[0]
    assert m00.startswith("  M[theta1, theta1] (") and "J_theta1 + m_link2*(" in m00
    assert "theta1)" not in m00.split(" = ", 1)[1]  # the waist angle cancels


def test_show_option_errors(capsys):
    assert main(["show", str(ADAM), "--standalone"]) == 2
    assert "show: --standalone needs --latex" in capsys.readouterr().err
    assert main(["show", str(ADAM), "--compact", "--full"]) == 2
    assert "give --compact or --full, not both" in capsys.readouterr().err


@pytest.mark.parametrize(("name", "latex"), [
    ("m_link3", r"m_{\mathrm{link3}}"), ("l_e_link3", r"l_{e,\mathrm{link3}}"),
    ("EI_y_link3", r"EI_{y,\mathrm{link3}}"), ("J_theta1", r"J_{\theta_{1}}"), ("g", "g"),
    ("I_xy_tool", r"I_{xy,\mathrm{tool}}"), ("x_offset1", r"x_{\mathrm{offset1}}")])
def test_parameter_names_in_latex(name, latex):
    assert parameter_latex(name) == latex
    assert sp.latex(sp.Symbol(name), symbol_names={sp.Symbol(name): latex}) == latex
