"""Readable views of derived equations: which entries to show and in what form.

The shown matrices (M, h, g, K) are listed entry by entry (the upper triangle of the symmetric
M and K), each either fully substituted in the coordinates (and the parameters, when derived
with symbolic parameters) or, when that would be large, in the intermediates of the compact
program, whose definitions follow. Sizes are estimated from the program without expanding it
(:func:`expanded_sizes`), so a large model costs nothing to decide about. With
``simplify``, entries up to a size bound are simplified (:func:`simplify_entry`) within an
overall time budget; the joint block at zero deflection, M(theta), the paper's approximation
of M(q), is given simplified too.

:func:`text_summary` is the plain-text form ``modelgen show`` prints; :mod:`modelgen.model.latex`
lays the same entries out as LaTeX.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import sympy as sp

from .numeric import Model

#: The matrices shown, with their plain-text and LaTeX names.
SHOWN = (("mass_matrix", "M", "M(q)"), ("bias_vector", "h", r"h(q,\dot q)"),
         ("gravity_vector", "g", "g(q)"), ("stiffness_matrix", "K", "K"))
#: An entry whose fully substituted form would have more nodes than this is shown in
#: intermediates.
MAX_EXPANDED_NODES = 400
#: The largest entry (SymPy operations) that is simplified.
MAX_SIMPLIFY_OPS = 300
#: Seconds of simplification in one view; entries after it is spent are shown as they are.
SIMPLIFY_BUDGET = 5.0
#: Significant digits of floats shown (numbers of the data, not of the arithmetic).
DIGITS = 6


@dataclass(frozen=True)
class Entry:
    """One shown entry: ``matrix[row, col]`` as ``expr``; ``compact`` when ``expr`` is in the
    intermediates ``_v<N>``; ``ops`` SymPy operations of the entry with the intermediates it
    needs; ``simplified`` when :func:`simplify_entry` was applied."""

    key: str
    row: int
    col: int
    expr: sp.Expr
    ops: int
    compact: bool
    simplified: bool = False


@dataclass(frozen=True)
class View:
    """What a view shows: the entries of each shown matrix (zeros left out), the definitions
    of the intermediates they use, and, with simplification, the joint block at zero
    deflection."""

    entries: dict[str, list[Entry]]
    definitions: list[tuple[sp.Symbol, sp.Expr]]
    rigid: list[Entry]
    simplify_seconds: float


def expanded_sizes(model: Model) -> dict[sp.Symbol, int]:
    """Estimated node count of each intermediate fully substituted (a tree size computed over
    the program, without building any expression)."""
    sizes: dict[sp.Symbol, int] = {}
    for symbol, expr in model.symbolic.definitions:
        sizes[symbol] = _tree_size(expr, sizes)
    return sizes


def _tree_size(expr: sp.Expr, sizes: dict[sp.Symbol, int]) -> int:
    total = 0
    for node in sp.preorder_traversal(expr):
        total += sizes.get(node, 1) if node.is_Symbol else 1
    return total


def rounded(expr: sp.Expr, digits: int = DIGITS) -> sp.Expr:
    """``expr`` with every float shown to ``digits`` significant digits (display only)."""
    floats = expr.atoms(sp.Float)
    return expr.xreplace({f: sp.Float(f, digits) for f in floats}) if floats else expr


def simplify_entry(expr: sp.Expr) -> sp.Expr:
    """A readable form of an entry, term by term of the sum: ``trigsimp``; where ``trigsimp``
    after expanding leaves fewer symbols (an angle that cancels only once the squares are
    multiplied out, such as a base joint's angle in its own inertia), the term does not depend
    on them, so they are set to 0 and the term is simplified again, which keeps its squares."""
    terms = []
    for term in sp.Add.make_args(expr):
        direct = sp.trigsimp(term)
        candidates = [direct]
        if any(isinstance(f, (sp.sin, sp.cos)) for f in direct.atoms(sp.Function)):
            expanded = sp.trigsimp(sp.expand(direct))
            candidates.append(expanded)
            cancelled = direct.free_symbols - expanded.free_symbols
            if cancelled:  # an identity: the term is the same at any value of those
                candidates.append(sp.trigsimp(direct.xreplace({s: 0 for s in cancelled})))
        terms.append(min(candidates, key=lambda r: (len(r.free_symbols), sp.count_ops(r))))
    return sp.Add(*terms)


def _ops(model: Model, expr: sp.Expr, compact: bool) -> int:
    if not compact:
        return int(sp.count_ops(expr))
    needed = set(expr.free_symbols)
    total = int(sp.count_ops(expr))
    for symbol, definition in reversed(model.symbolic.definitions):
        if symbol in needed:
            total += int(sp.count_ops(definition))
            needed |= definition.free_symbols
    return total


def build_view(model: Model, *, compact: bool | None = None, simplify: bool = False,
               budget: float = SIMPLIFY_BUDGET) -> View:
    """The entries of M, h, g and K to show.

    ``compact`` True shows every entry in intermediates, False every entry fully substituted,
    None (default) decides per entry by its estimated size (:data:`MAX_EXPANDED_NODES`).
    ``simplify`` adds the joint block of M at zero deflection and simplifies substituted
    entries of up to :data:`MAX_SIMPLIFY_OPS` operations, that block first, then the others
    from the smallest, until ``budget`` seconds are spent (checked between entries)."""
    S = model.symbolic
    sizes = expanded_sizes(model)
    start = time.perf_counter()
    entries: dict[str, list[Entry]] = {}
    used: set[sp.Symbol] = set()
    for key, _, _ in SHOWN:
        matrix = S.compact[key]
        expanded = None
        out = []
        for i in range(matrix.rows):
            for j in range(matrix.cols):
                if key in ("mass_matrix", "stiffness_matrix") and j < i or matrix[i, j] == 0:
                    continue
                small = _tree_size(matrix[i, j], sizes) <= MAX_EXPANDED_NODES
                as_compact = compact if compact is not None else not small
                if as_compact:
                    expr = matrix[i, j]
                    used |= expr.free_symbols
                else:
                    expanded = S.expanded(key) if expanded is None else expanded
                    expr = expanded[i, j]
                out.append(Entry(key, i, j, expr, _ops(model, expr, as_compact), as_compact))
        entries[key] = out
    rigid: list[Entry] = []
    if simplify:
        nj = model.n_joints
        at_rest = S.expanded("mass_matrix", at={s: 0 for s in S.q[nj:]})
        rigid = [Entry("mass_matrix", i, j, at_rest[i, j], int(sp.count_ops(at_rest[i, j])),
                       False) for i in range(nj) for j in range(i, nj) if at_rest[i, j] != 0]
        order = [(0, e.ops, rigid, k) for k, e in enumerate(rigid)]
        order += [(1, e.ops, out, k) for out in entries.values() for k, e in enumerate(out)
                  if not e.compact]
        for _, ops, where, k in sorted(order, key=lambda item: item[:2]):
            if ops > MAX_SIMPLIFY_OPS or time.perf_counter() - start > budget:
                continue
            simplified = simplify_entry(where[k].expr)
            where[k] = replace(where[k], expr=simplified, ops=int(sp.count_ops(simplified)),
                               simplified=True)
    definitions = [(s, e) for s, e in S.used_definitions(tuple(k for k, _, _ in SHOWN))
                   if s in _closure(S.definitions, used)]
    return View(entries, definitions, rigid, time.perf_counter() - start)


def _closure(definitions: tuple[tuple[sp.Symbol, sp.Expr], ...],
             used: set[sp.Symbol]) -> set[sp.Symbol]:
    needed = set(used)
    for symbol, expr in reversed(definitions):
        if symbol in needed:
            needed |= expr.free_symbols
    return needed


def entry_label(model: Model, entry: Entry) -> str:
    """``M[theta1, dy3]``: the entry by coordinate names (vectors: ``g[theta2]``)."""
    names = model.coordinates
    if entry.key in ("mass_matrix", "stiffness_matrix"):
        return f"{_short(entry.key)}[{names[entry.row]}, {names[entry.col]}]"
    return f"{_short(entry.key)}[{names[entry.row]}]"


def _short(key: str) -> str:
    return next(short for k, short, _ in SHOWN if k == key)


def text_summary(model: Model, view: View) -> str:
    """The plain-text summary ``modelgen show`` prints: sizes, coordinates, the parameters (if
    any), the simplified joint block (when computed), each nonzero entry with its operation
    count, and the intermediates the compact entries use."""
    S = model.symbolic
    n = model.n
    lines = [f"{model.arm.name}: {n} coordinates q = ({', '.join(model.coordinates)})",
             f"  joints {', '.join(model.joint_names)}; deflections "
             f"{', '.join(model.deflection_names) or 'none'}",
             f"  M {n}x{n} (symmetric: upper triangle), h {n}, g {n}, K {n}x{n} (symmetric); "
             f"zero entries left out",
             f"  SymPy program: {len(S.definitions)} intermediates _v<N>, "
             f"{S.operation_count()} operations; ops below: SymPy operations of the entry "
             "with the intermediates it needs"]
    if S.parameters:
        lines += ["", "parameters:"]
        lines += parameter_lines(model)
    if view.rigid:
        lines += ["", "M(theta): the joint block at zero deflection, simplified:"]
        lines += [f"  {entry_label(model, e)} ({e.ops} ops"
                  f"{'' if e.simplified else ', not simplified: large or out of time'}) = "
                  f"{rounded(e.expr)}" for e in view.rigid]
    for key, short, _ in SHOWN:
        lines += ["", f"{short}:"]
        for entry in view.entries[key]:
            form = "in intermediates" if entry.compact else (
                "simplified" if entry.simplified else "in the coordinates")
            lines.append(f"  {entry_label(model, entry)} ({entry.ops} ops, {form}) = "
                         f"{rounded(entry.expr)}")
    if view.definitions:
        lines += ["", "intermediates (in evaluation order):"]
        lines += [f"  {s} = {rounded(e)}" for s, e in view.definitions]
    return "\n".join(lines) + "\n"


def parameter_lines(model: Model) -> list[str]:
    """``name = value unit  meaning`` per physical parameter of a symbolic-parameter model."""
    from .parameters import parameterise

    info = {p.name: p for p in parameterise(model.arm).parameters}
    width = max((len(name) for name in model.parameters), default=0)
    out = []
    for name, value in model.parameters.items():
        p = info.get(name)
        unit, meaning = (p.unit, p.meaning) if p is not None else ("", "")
        out.append(f"  {name:<{width}} = {value:.{DIGITS}g} {unit:<7} {meaning}")
    return out
