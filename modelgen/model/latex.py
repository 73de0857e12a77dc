"""LaTeX views of derived equations, for reading and for notebooks."""

from __future__ import annotations

import re

import sympy as sp

from .derive import Model

_GREEK = {"alpha", "beta", "gamma", "delta", "epsilon", "zeta", "eta", "theta", "iota", "kappa",
          "lambda", "mu", "nu", "xi", "pi", "rho", "sigma", "tau", "upsilon", "phi", "chi", "psi",
          "omega"}


def coordinate_latex(name: str) -> str:
    """``theta1`` -> ``\\theta_{1}``, ``dy3`` -> ``\\delta_{y3}``, other names upright."""
    m = re.fullmatch(r"([A-Za-z]+?)_?(\d+)", name)
    if m and m.group(1) in _GREEK:
        return rf"\{m.group(1)}_{{{m.group(2)}}}"
    m = re.fullmatch(r"d([yz])_?([A-Za-z0-9]+)", name)
    if m:
        return rf"\delta_{{{m.group(1)}{m.group(2)}}}"
    escaped = name.replace("_", "\\_")
    return rf"\mathrm{{{escaped}}}"


def symbol_names(model: Model) -> dict[sp.Symbol, str]:
    """LaTeX names for the coordinates and their rates."""
    names: dict[sp.Symbol, str] = {}
    for q, qd in zip(model.symbolic.q, model.symbolic.qd, strict=True):
        names[q] = coordinate_latex(q.name)
        names[qd] = rf"\dot{{{coordinate_latex(q.name)}}}"
    for symbol, _ in model.symbolic.definitions:
        names[symbol] = rf"v_{{{symbol.name[2:]}}}"
    return names


#: The matrices ``modelgen show`` writes, with their LaTeX names.
SHOWN = (("mass_matrix", "M(q)"), ("stiffness_matrix", "K"), ("gravity_vector", "g(q)"),
         ("bias_vector", r"h(q,\dot q)"))


def equations_latex(model: Model, *, compact: bool = False) -> str:
    """A LaTeX document body with M, K, g and h.

    ``compact=False`` gives every entry fully in the coordinates (large for spatial arms);
    ``compact=True`` gives the matrices in intermediate quantities ``v_k`` followed by the
    straight-line program that defines them.
    """
    names = symbol_names(model)
    coords = ", ".join(coordinate_latex(c) for c in model.coordinates)
    lines = [f"% {model.arm.name}: q = ({', '.join(model.coordinates)})",
             rf"\noindent Coordinates $q = ({coords})$.", ""]
    for key, title in SHOWN:
        mat = model.symbolic.compact[key] if compact else model.symbolic.expanded(key)
        lines.append(rf"\[ {title} = {sp.latex(mat, symbol_names=names)} \]")
        lines.append("")
    if compact:
        keys = tuple(k for k, _ in SHOWN)
        lines.append(r"\noindent where")
        lines.append(r"\begin{align*}")
        for symbol, expr in model.symbolic.used_definitions(keys):
            lines.append(rf"{names[symbol]} &= {sp.latex(expr, symbol_names=names)} \\")
        lines.append(r"\end{align*}")
    return "\n".join(lines) + "\n"
