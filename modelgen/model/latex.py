"""LaTeX views of derived equations, for reading, for notebooks and for ``modelgen show``.

:func:`equations_latex` lays out the entries :func:`modelgen.model.readable.build_view`
selects (M, h, g and K entry by entry, then the intermediates the compact entries use), one
entry per ``align*`` environment, each broken into lines of a bounded width at the sums
(:func:`broken_lines`), so no line overflows the page or pdflatex's input buffer. With
``standalone`` the text is a whole document (``amsmath`` only) that compiles with pdflatex as
it is.
"""

from __future__ import annotations

import re

import sympy as sp

from .numeric import Model
from .readable import SHOWN, Entry, View, build_view, rounded

_GREEK = {"alpha", "beta", "gamma", "delta", "epsilon", "zeta", "eta", "theta", "iota", "kappa",
          "lambda", "mu", "nu", "xi", "pi", "rho", "sigma", "tau", "upsilon", "phi", "chi", "psi",
          "omega"}
#: Parameter name prefixes (see :mod:`modelgen.model.parameters`) and their LaTeX quantity.
_QUANTITIES = (("rho_I_x_", r"\rho I", "x"), ("rho_I_y_", r"\rho I", "y"),
               ("rho_I_z_", r"\rho I", "z"), ("EI_y_", "EI", "y"), ("EI_z_", "EI", "z"),
               ("l_e_", "l", "e"), ("GJ_", "GJ", ""), ("zeta_", r"\zeta", ""),
               ("beta_", r"\beta", ""), ("phi_", r"\varphi", ""), ("mu_", r"\mu", ""),
               *((f"I_{a}{b}_", "I", f"{a}{b}") for a in "xyz" for b in "xyz"),
               ("J_", "J", ""), ("m_", "m", ""), ("l_", "l", ""), ("x_", "x", ""),
               ("y_", "y", ""), ("z_", "z", ""), ("s_", "s", ""), ("b_", "b", ""))
#: Width of a line of math [characters as printed, roughly].
LINE_WIDTH = 80
#: Preamble of a standalone document: amsmath only (in every LaTeX installation).
PREAMBLE = r"""\documentclass[10pt]{article}
\usepackage{amsmath}
\setlength{\textwidth}{17cm}
\setlength{\oddsidemargin}{-0.5cm}
\setlength{\textheight}{24cm}
\setlength{\topmargin}{-1.5cm}
\allowdisplaybreaks
\begin{document}
"""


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


def parameter_latex(name: str) -> str:
    """``m_link3`` -> ``m_{\\mathrm{link3}}``, ``l_e_link3`` -> ``l_{e,\\mathrm{link3}}``,
    ``J_theta1`` -> ``J_{\\theta_{1}}``, ``g`` -> ``g``."""
    if name == "g":
        return "g"
    for prefix, quantity, index in _QUANTITIES:
        if name.startswith(prefix) and len(name) > len(prefix):
            owner = coordinate_latex(name[len(prefix):])
            return f"{quantity}_{{{index + ',' if index else ''}{owner}}}"
    return coordinate_latex(name)


def symbol_names(model: Model) -> dict[sp.Symbol, str]:
    """LaTeX names for the coordinates and their rates, the intermediates and the
    parameters."""
    names: dict[sp.Symbol, str] = {}
    for q, qd in zip(model.symbolic.q, model.symbolic.qd, strict=True):
        names[q] = coordinate_latex(q.name)
        names[qd] = rf"\dot{{{coordinate_latex(q.name)}}}"
    for symbol, _ in model.symbolic.definitions:
        names[symbol] = rf"v_{{{symbol.name[2:]}}}"
    for symbol, _ in model.symbolic.parameters:
        names[symbol] = parameter_latex(symbol.name)
    return names


# ---- line breaking --------------------------------------------------------------------------

_OPEN, _CLOSE = r"\left(", r"\right)"


def _visible_width(text: str) -> int:
    """Rough printed width of LaTeX math ``text`` [characters]."""
    text = re.sub(r"\\(left|right|mathrm|operatorname|dot)\b", "", text)
    text = re.sub(r"\\(cos|sin|tan)\b", "sin", text)
    text = re.sub(r"\\[A-Za-z]+", "x", text)
    return len(re.sub(r"[{}_^ ]", "", text))


def _pieces(expr: sp.Expr, names: dict, width: int) -> list[str]:
    """LaTeX fragments of ``expr``; a line may break between any two. Sums break between
    terms, and a product or power of a sum breaks inside its parentheses."""
    text = sp.latex(expr, symbol_names=names)
    if _visible_width(text) <= width // 2:
        return [text]
    if expr.is_Add:
        out: list[str] = []
        for k, term in enumerate(expr.as_ordered_terms()):
            negative = term.could_extract_minus_sign()
            sign = "-" if negative else ("+" if k else "")
            parts = _pieces(-term if negative else term, names, width)
            out.extend([f"{sign} {parts[0]}".strip(), *parts[1:]])
        return out
    if expr.is_Pow and expr.base.is_Add and expr.exp.is_Integer and expr.exp > 0:
        return [_OPEN, *_pieces(expr.base, names, width),
                f"{_CLOSE}^{{{sp.latex(expr.exp)}}}"]
    if expr.is_Mul:
        sums = [f for f in expr.args if f.is_Add or (f.is_Pow and f.base.is_Add
                                                       and f.exp.is_Integer and f.exp > 0)]
        if sums:
            rest = sp.Mul(*[f for f in expr.args if f not in sums])
            head = [] if rest == 1 else (["-"] if rest == -1 else
                                         [sp.latex(rest, symbol_names=names)])
            out = list(head)
            for factor in sums:
                if factor.is_Add:
                    out += [_OPEN, *_pieces(factor, names, width), _CLOSE]
                else:
                    out += _pieces(factor, names, width)
            return out
    return [text]


def broken_lines(expr: sp.Expr, names: dict, width: int = LINE_WIDTH) -> list[str]:
    """``expr`` as LaTeX lines of at most about ``width`` printed characters (a single
    unbreakable piece may be longer); parentheses open at a break are closed with
    ``\\right.`` and reopened with ``\\left.`` so every line is balanced."""
    lines: list[str] = []
    current: list[str] = []
    depth_at_start = 0
    depth = 0
    for piece in _pieces(expr, names, width):
        text = " ".join(current)
        if (current and _visible_width(text + piece) > width
                and not piece.lstrip("+- ").startswith(_CLOSE)):
            lines.append(r"\left." * depth_at_start + text + r"\right." * depth)
            current, depth_at_start = [], depth
        current.append(piece)
        # sympy's own pieces are balanced; the parentheses _pieces opens and closes are not
        depth += piece.count(_OPEN) - piece.count(_CLOSE)
    lines.append(r"\left." * depth_at_start + " ".join(current) + r"\right." * depth)
    return lines


def _align(label: str, expr: sp.Expr, names: dict) -> list[str]:
    """One ``align*`` environment: ``label = expr`` broken into lines."""
    lines = broken_lines(rounded(expr), names)
    out = [r"\begin{align*}", f"{label} ={{}}& {lines[0]}"]
    out += [rf"\\ &\quad {line}" for line in lines[1:]]
    out.append(r"\end{align*}")
    return out


def _entry_label(model: Model, entry: Entry, title: str) -> str:
    base = title.split("(")[0]
    if entry.key in ("mass_matrix", "stiffness_matrix"):
        return f"{base}_{{{entry.row + 1},{entry.col + 1}}}"
    return f"{base}_{{{entry.row + 1}}}"


def equations_latex(model: Model, *, compact: bool | None = None, standalone: bool = False,
                    simplify: bool = False, view: View | None = None) -> str:
    """M, h, g and K as LaTeX: entry by entry, each in its own ``align*``, broken into lines.

    ``compact`` True gives every entry in intermediates ``v_k`` (their definitions follow),
    False every entry fully in the coordinates, None (default) decides per entry by its size
    (large entries in intermediates). ``simplify`` simplifies small entries and adds the joint
    block at zero deflection (:func:`modelgen.model.readable.build_view`). ``standalone``
    wraps the text in a document (:data:`PREAMBLE`) that compiles with pdflatex as is.
    Floats are printed to 6 significant digits."""
    view = view or build_view(model, compact=compact, simplify=simplify)
    names = symbol_names(model)
    coords = ", ".join(coordinate_latex(c) for c in model.coordinates)
    lines = [f"% {model.arm.name}: q = ({', '.join(model.coordinates)})",
             rf"\noindent Coordinates $q = ({coords})$. Entries are numbered by coordinate; "
             r"zero entries and the entries below the diagonal of the symmetric $M$ and $K$ "
             "are left out.", ""]
    if model.symbolic.parameters:
        lines += parameters_latex(model)
    if view.rigid:
        lines.append(r"\subsection*{$M(\theta)$: the joint block at zero deflection, "
                     "simplified}")
        for entry in view.rigid:
            lines += _align(_entry_label(model, entry, "M"), entry.expr, names)
        lines.append("")
    for key, _, title in SHOWN:
        lines.append(rf"\subsection*{{${title}$}}")
        if not view.entries[key]:
            lines.append("All entries are zero.")
        for entry in view.entries[key]:
            lines += _align(_entry_label(model, entry, title), entry.expr, names)
        lines.append("")
    if view.definitions:
        lines.append(r"\subsection*{Intermediates, in evaluation order}")
        for symbol, expr in view.definitions:
            lines += _align(names[symbol], expr, names)
    body = "\n".join(lines) + "\n"
    if standalone:
        title = model.arm.name.replace("_", r"\_")
        return (PREAMBLE + rf"\section*{{Equations of motion of {title}}}" + "\n" + body
                + r"\end{document}" + "\n")
    return body


def parameters_latex(model: Model) -> list[str]:
    """The parameter table as LaTeX lines (a ``tabular``)."""
    from .parameters import parameterise

    info = {p.name: p for p in parameterise(model.arm).parameters}
    lines = [r"\subsection*{Parameters}", r"\begin{tabular}{lrll}"]
    for name, value in model.parameters.items():
        p = info.get(name)
        unit = p.unit.replace("^2", "$^2$") if p else ""
        meaning = p.meaning.replace("_", r"\_") if p else ""
        lines.append(rf"${parameter_latex(name)}$ & {value:.6g} & {unit} & {meaning} \\")
    lines += [r"\end{tabular}", ""]
    return lines
