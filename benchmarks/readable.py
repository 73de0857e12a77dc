"""Readable equations: how long the steps of ``modelgen show --parameters`` take.

Run from the repository root (with modelgen installed, e.g. ``pip install -e .``)::

    python benchmarks/readable.py [--repeat R]

For ADAM (``arms/adam.yaml``) and the three-link arm written from the format's documentation
(``tests/data/three_link.yaml``) it prints a Markdown table, each time the median of R runs:

* ``derive``: ``modelgen.derive(arm, use_cache=False)`` with numeric parameters (the baseline)
  and with ``symbolic_parameters=True``;
* ``trigsimp M00``: ``sympy.trigsimp`` of M[0, 0] at zero deflection, in each form, with the
  operation count after it and whether the base joint's angle is left (it must cancel);
* ``simplify_entry M00``: modelgen's per-term simplifier on the same entry (what ``show``
  uses: ``trigsimp``, or ``trigsimp`` after expanding where that removes a symbol);
* ``view``: :func:`modelgen.model.readable.build_view` with simplification (its time budget
  is :data:`modelgen.model.readable.SIMPLIFY_BUDGET`);
* ``LaTeX``: the standalone document's size, and pdflatex's time on it where installed.
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import sympy as sp
from _common import REPO, load_average, median_time, nproc, versions

import modelgen
from modelgen.model.latex import equations_latex
from modelgen.model.readable import build_view, simplify_entry

ARMS = {"adam": REPO / "arms" / "adam.yaml",
        "three_link": REPO / "tests" / "data" / "three_link.yaml"}


def _rigid_m00(model: modelgen.Model) -> sp.Expr:
    S = model.symbolic
    return S.expanded("mass_matrix", at={s: 0 for s in S.q[model.n_joints:]})[0, 0]


def _pdflatex_seconds(text: str, repeat: int) -> str:
    pdflatex = shutil.which("pdflatex")
    if pdflatex is None:
        return "no pdflatex"
    with tempfile.TemporaryDirectory() as folder:
        tex = Path(folder) / "eq.tex"
        tex.write_text(text, encoding="utf-8")

        def run() -> int:
            return subprocess.run([pdflatex, "-interaction=nonstopmode", "-halt-on-error",
                                   tex.name], cwd=folder, capture_output=True,
                                  timeout=600).returncode

        seconds, code = median_time(run, repeat)
    return f"{seconds:.2f} s" + ("" if code == 0 else " (FAILED)")


def _row(name: str, arm: modelgen.Arm, symbolic: bool, repeat: int) -> str:
    """One table row: the arm with numeric or named parameters."""
    seconds, model = median_time(
        lambda: modelgen.derive(arm, use_cache=False, symbolic_parameters=symbolic), repeat)
    m00 = _rigid_m00(model)
    trig_s, trig = median_time(lambda: sp.trigsimp(m00), repeat)
    simp_s, _ = median_time(lambda: simplify_entry(m00), repeat)
    view_s, view = median_time(lambda: build_view(model, simplify=symbolic), 1)
    text = equations_latex(model, standalone=True, view=view)
    left = "yes" if model.symbolic.q[0] in trig.free_symbols else "no"
    return (f"| {name} | {'named' if symbolic else 'numeric'} | {seconds:.3f} | "
            f"{trig_s:.2f} | {sp.count_ops(trig)} | {left} | {simp_s:.2f} | {view_s:.2f} | "
            f"{len(text) / 1000:.0f} | {_pdflatex_seconds(text, 1)} |")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeat", type=int, default=3, help="runs per timing (median)")
    args = parser.parse_args(argv)
    print(f"python {sys.version.split()[0]}, {versions('sympy', 'casadi')}, {nproc()} CPUs, "
          f"load {load_average()}")
    print()
    print("| arm | parameters | derive [s] | trigsimp M00 [s] | ops | base angle left | "
          "simplify_entry M00 [s] | view [s] | LaTeX [kB] | pdflatex |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for name, path in ARMS.items():
        arm = modelgen.load_arm(path)
        for symbolic in (False, True):
            print(_row(name, arm, symbolic, args.repeat))
    return 0


if __name__ == "__main__":
    sys.exit(main())
