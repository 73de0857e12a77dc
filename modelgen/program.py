"""Straight-line programs: the intermediate form of everything modelgen emits (the controller
step, the model functions), with hash-consing and common-subexpression elimination, and the
fixed-size LDL^T factorisation and solve unrolled into a program (the damped Gram matrices of
the step beyond 3 x 3, the mass matrix of the model-only forward dynamics), with the closed
forms of the small ones (the adjugate solve and the cofactor determinant, up to 3 x 3)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import sympy as sp
from sympy.logic.boolalg import BooleanFunction

from .errors import ModelgenError


class Clamp(sp.Function):
    """``Clamp(x, lo, hi)``: ``x`` limited to ``[lo, hi]`` (``lo <= hi``), kept unevaluated so
    that printers can write it as one helper call; ``Min(Max(x, lo), hi)`` in value (a NaN
    ``x`` stays NaN, for the step's finiteness check to refuse)."""

    nargs = 3

    def _eval_is_real(self) -> bool | None:
        return all(a.is_real for a in self.args) or None


class Finite(BooleanFunction):
    """``Finite(x)``: ``x`` is neither infinite nor NaN, kept unevaluated so that printers
    write their own test (C: on the bits of the double, which no compiler flag assumes away;
    Python: ``isfinite``)."""

    nargs = 1


@dataclass(frozen=True)
class Program:
    """Straight-line code: ``assignments`` (symbol, expression) in evaluation order, then
    ``outputs`` (name -> flat row-major list of expressions) with their ``shapes``.

    ``names`` maps some assigned symbols to a readable name (a landmark such as ``p_0``);
    ``sections`` maps each assigned symbol to the heading of the part of the computation it
    belongs to (e.g. the paper's equation), for printers to place as comments."""

    assignments: tuple[tuple[sp.Symbol, sp.Expr], ...]
    outputs: dict[str, list[sp.Expr]]
    shapes: dict[str, tuple[int, ...]]
    names: dict[sp.Symbol, str] = field(default_factory=dict)
    sections: dict[sp.Symbol, str] = field(default_factory=dict)

    def operation_count(self) -> int:
        return int(sum(sp.count_ops(e) for _, e in self.assignments)
                   + sum(sp.count_ops(x) for v in self.outputs.values() for x in v))

    def with_values(self, values: dict[sp.Symbol, Any]) -> Program:
        """This program with the inputs ``values`` (symbol -> number) substituted, every
        assignment that becomes a number substituted into the later ones in turn (so terms
        such as ``0 * x`` fold away, as CasADi folds a constant), and the assignments nothing
        uses any more left out; the same symbols, names and sections for what is kept."""
        known = {s: sp.sympify(v) for s, v in values.items()}
        assignments = []
        for symbol, expr in self.assignments:
            expr = expr.xreplace(known)
            if expr.is_Number:
                known[symbol] = expr
            else:
                assignments.append((symbol, expr))
        outputs = {k: [x.xreplace(known) for x in v] for k, v in self.outputs.items()}
        needed: set = set().union(*(x.free_symbols for v in outputs.values() for x in v))
        kept = []
        for symbol, expr in reversed(assignments):
            if symbol in needed:
                kept.append((symbol, expr))
                needed |= expr.free_symbols
        kept.reverse()
        names = {s for s, _ in kept}
        return Program(tuple(kept), outputs, dict(self.shapes),
                       {s: n for s, n in self.names.items() if s in names},
                       {s: h for s, h in self.sections.items() if s in names})


class ProgramBuilder:
    """Builds a :class:`Program`; identical expressions get one symbol (hash-consing).

    :meth:`let` may give a value a readable ``name`` and :meth:`section` starts a new heading;
    both are carried to the built program (:attr:`Program.names`, :attr:`Program.sections`).
    """

    def __init__(self, prefix: str = "w"):
        self.prefix = prefix
        self.assignments: list[tuple[sp.Symbol, sp.Expr]] = []
        self._known: dict[sp.Expr, sp.Symbol] = {}
        self._names: dict[sp.Symbol, str] = {}
        self._taken: set[str] = set()
        self._sections: dict[sp.Symbol, str] = {}
        self._section = ""

    def section(self, heading: str) -> None:
        """Start a new part of the computation: later new assignments carry ``heading``."""
        self._section = heading

    def let(self, expr: Any, name: str | None = None) -> Any:
        """``expr`` as a symbol of the program (atoms stay themselves unless ``name``d)."""
        expr = sp.sympify(expr)
        if expr.is_Atom or (expr.is_Mul and len(expr.args) == 2 and expr.args[0] == -1
                            and expr.args[1].is_Atom):
            if name is None or not isinstance(expr, sp.Symbol):
                return expr
            if expr in self._sections and expr not in self._names:
                self._name(expr, name)
                return expr
            return self._alias(expr, name)  # an input, a parameter or a second name
        if expr in self._known:
            symbol = self._known[expr]
            if name is not None and symbol not in self._names:
                self._name(symbol, name)
            elif name is not None and self._names[symbol] != name:
                return self._alias(symbol, name)
            return symbol
        symbol = sp.Symbol(f"{self.prefix}{len(self._known)}", real=True)
        self._append(symbol, expr, name)
        self._known[expr] = symbol
        return symbol

    def _alias(self, original: sp.Symbol, name: str) -> sp.Symbol:
        """A new symbol ``name`` for ``original``. Its internal name is the original's with
        primes, so that it sorts where the original does: SymPy orders the terms of a sum by
        their symbols' names, and the printed order of evaluation stays as without names."""
        internal = original.name + "'"
        while sp.Symbol(internal, real=True) in self._sections:
            internal += "'"
        symbol = sp.Symbol(internal, real=True)
        self._append(symbol, original, name)
        return symbol

    def _append(self, symbol: sp.Symbol, expr: sp.Expr, name: str | None) -> None:
        self.assignments.append((symbol, expr))
        self._sections[symbol] = self._section
        if name is not None:
            self._name(symbol, name)

    def _name(self, symbol: sp.Symbol, name: str) -> None:
        if not name.isidentifier() or not name.isascii():
            raise ValueError(f"a value's name must be an ASCII identifier, not {name!r}")
        if name in self._taken:
            raise ValueError(f"the program already has a value named {name!r}")
        self._taken.add(name)
        self._names[symbol] = name

    def let_matrix(self, mat: sp.Matrix, names: Sequence[Sequence[str | None]] | None = None
                   ) -> sp.Matrix:
        """Every entry of ``mat`` as a symbol (in SymPy's order of its entries), then
        ``names[i][j]`` given to entry (i, j) where not None."""
        out = mat.applyfunc(self.let)
        if names is not None:
            for i in range(out.rows):
                for j in range(out.cols):
                    if names[i][j] is not None:
                        out[i, j] = self.let(out[i, j], names[i][j])
        return out

    def import_model(self, definitions: Sequence[tuple[sp.Symbol, sp.Expr]],
                     substitution: Mapping[sp.Symbol, Any]) -> dict[sp.Symbol, Any]:
        """Add the model's straight-line definitions with the coordinates replaced as in
        ``substitution``; returns the mapping for the model's intermediate symbols."""
        sub = dict(substitution)
        for symbol, expr in definitions:
            sub[symbol] = self.let(expr.xreplace(sub))
        return sub

    def build(self, outputs: Mapping[str, Any]) -> Program:
        flat: dict[str, list[sp.Expr]] = {}
        shapes: dict[str, tuple[int, ...]] = {}
        for name, value in outputs.items():
            if isinstance(value, sp.MatrixBase):
                shapes[name] = tuple(value.shape) if value.shape[1] != 1 else (value.shape[0],)
                flat[name] = [sp.sympify(x) for x in value]
            else:
                items = [sp.sympify(x) for x in value]
                shapes[name] = (len(items),)
                flat[name] = items
        used = set().union(*(x.free_symbols for v in flat.values() for x in v)) if flat else set()
        keep = []
        for symbol, expr in reversed(self.assignments):
            if symbol in used:
                keep.append((symbol, expr))
                used |= expr.free_symbols
        program = _eliminate_common(keep[::-1], flat, shapes, self.prefix)
        return _labelled(program, self._names, self._sections)


def _eliminate_common(assignments: list[tuple[sp.Symbol, sp.Expr]],
                      outputs: dict[str, list[sp.Expr]], shapes: dict[str, tuple[int, ...]],
                      prefix: str) -> Program:
    """SymPy's common-subexpression elimination across the whole program, then a stable
    topological order: each new temporary just before the first assignment that uses it."""
    flat = [e for _, e in assignments] + [x for v in outputs.values() for x in v]
    names = sp.numbered_symbols(f"{prefix}c", real=True)
    temps, reduced = sp.cse(flat, symbols=names, optimizations=None, order="none")
    n = len(assignments)
    defs = {s: e for s, e in temps}
    key: dict[sp.Symbol, float] = {}
    for i, (symbol, _) in enumerate(assignments):
        defs[symbol] = reduced[i]
        key[symbol] = float(i)
    users: dict[sp.Symbol, list[float]] = {t: [] for t, _ in temps}
    for i, expr in enumerate(reduced):  # assignments and then outputs, in order
        for t in expr.free_symbols & users.keys():
            users[t].append(float(i))
    for t, expr in reversed(temps):  # a temporary's users come after it in the list
        key[t] = min(users[t], default=float(len(reduced))) - 0.5
        for u in expr.free_symbols & users.keys():
            users[u].append(key[t])
    order: list[tuple[sp.Symbol, sp.Expr]] = []
    done: set[sp.Symbol] = set()

    def place(symbol: sp.Symbol) -> None:
        if symbol in done:
            return
        for dep in sorted(defs[symbol].free_symbols & defs.keys(), key=key.__getitem__):
            place(dep)
        done.add(symbol)
        order.append((symbol, defs[symbol]))

    for symbol in sorted(defs, key=key.__getitem__):
        place(symbol)
    out_exprs = iter(reduced[n:])
    new_outputs = {k: [next(out_exprs) for _ in v] for k, v in outputs.items()}
    return Program(tuple(order), new_outputs, shapes)


def _labelled(program: Program, names: Mapping[sp.Symbol, str],
              sections: Mapping[sp.Symbol, str]) -> Program:
    """``program`` with the names and sections of its assignments; a common subexpression
    belongs to the section of the next assignment (its first user), or of the last one."""
    symbols = [s for s, _ in program.assignments]
    labels: dict[sp.Symbol, str] = {}
    following = None
    for symbol in reversed(symbols):
        following = sections.get(symbol, following)
        labels[symbol] = following
    previous = ""
    for symbol in symbols:
        if labels[symbol] is None:
            labels[symbol] = previous
        previous = labels[symbol]
    return Program(program.assignments, program.outputs, program.shapes,
                   {s: names[s] for s in symbols if s in names},
                   {s: labels[s] or "" for s in symbols})


# ---- the fixed-size LDL^T of emitted code ----------------------------------------------------


#: The largest matrix emitted code factorises (k x k): Gram matrices of the damped
#: pseudo-inverses, the mass matrix of the forward dynamics.
MAX_SOLVE = 64


def check_solve_size(k: int, what: str) -> None:
    """Refuse (:class:`~modelgen.errors.ModelgenError`) a ``k`` x ``k`` solve beyond
    :data:`MAX_SOLVE` in emitted code; ``what`` names the matrix."""
    if not 1 <= k <= MAX_SOLVE:
        raise ModelgenError(
            f"{what} is {k}x{k}; emitted code factorises matrices of 1x1 up to "
            f"{MAX_SOLVE}x{MAX_SOLVE}")


@dataclass(frozen=True)
class LDLT:
    """``G = L D L^T`` as program values: ``L[(i, j)]`` (i > j, unit diagonal implied),
    ``D[j]`` the pivots and ``inv_D[j]`` their reciprocals (or 0 where a guarded pivot was
    not positive)."""

    L: dict[tuple[int, int], Any]
    D: list[Any]
    inv_D: list[Any]

    @property
    def k(self) -> int:
        return len(self.D)


def ldlt(b: ProgramBuilder, G: sp.Matrix, *, guarded: bool = False) -> LDLT:
    """The LDL^T factorisation of the symmetric ``G`` (k, k), unrolled into ``b`` (only the
    lower triangle is read). Without pivoting: meant for positive (semi-)definite matrices.

    ``guarded``: a pivot that is not positive (a singular positive semi-definite matrix, or
    rounding) gets ``inv_D = 0`` and zeros below it in ``L`` -- exact for a singular PSD
    matrix, whose Schur complement column is zero there -- and nothing is divided by it, so
    the program never divides by zero. Unguarded (for matrices positive definite by
    construction, such as a damped Gram matrix), a zero pivot would give inf in C, which the
    emitted step reports as outputs that are not finite."""
    k = G.shape[0]
    L: dict[tuple[int, int], Any] = {}
    W: dict[tuple[int, int], Any] = {}  # L[i, j] D[j], before the division
    D: list[Any] = []
    inv_D: list[Any] = []
    for j in range(k):
        d = b.let(G[j, j] - sp.Add(*[W[j, m] * L[j, m] for m in range(j)]))
        if guarded:
            positive = sp.StrictGreaterThan(d, 0)
            safe = b.let(sp.Piecewise((d, positive), (1, True)))  # never divide by d <= 0
            inv = b.let(sp.Piecewise((1 / safe, positive), (0, True)))
        else:
            inv = b.let(1 / d)
        D.append(d)
        inv_D.append(inv)
        for i in range(j + 1, k):
            W[i, j] = b.let(G[i, j] - sp.Add(*[W[i, m] * L[j, m] for m in range(j)]))
            L[i, j] = b.let(W[i, j] * inv)
    return LDLT(L, D, inv_D)


def ldlt_solve(b: ProgramBuilder, f: LDLT, B: sp.Matrix) -> sp.Matrix:
    """``G^-1 B`` (k, c) from the factorisation ``f`` of G: forward substitution with L, the
    pivots, back substitution with L^T, one column of ``B`` at a time, unrolled into ``b``."""
    k, c = B.shape
    if k != f.k:
        raise ValueError(f"a {f.k}x{f.k} factorisation cannot solve {k} rows")
    X = sp.zeros(k, c)
    for col in range(c):
        y: list[Any] = []
        for i in range(k):
            y.append(b.let(B[i, col] - sp.Add(*[f.L[i, m] * y[m] for m in range(i)])))
        x: list[Any] = [0] * k
        for i in reversed(range(k)):
            x[i] = b.let(y[i] * f.inv_D[i]
                         - sp.Add(*[f.L[m, i] * x[m] for m in range(i + 1, k)]))
        for i in range(k):
            X[i, col] = x[i]
    return X


# ---- closed forms of the small solves ----------------------------------------------------------


#: The largest symmetric matrix :func:`adjugate_solve` inverts in closed form (k x k); larger
#: ones go through the LDL^T.
MAX_ADJUGATE = 3


def cofactor_det(b: ProgramBuilder, A: sp.Matrix) -> Any:
    """det A of a square ``A`` (k, k), k <= :data:`MAX_ADJUGATE`, by cofactor expansion along
    the first row (the 2 x 2 minors of the last two rows named in ``b``); zero entries of
    ``A`` drop their terms. No division."""
    k = A.shape[0]
    if A.shape != (k, k) or not 1 <= k <= MAX_ADJUGATE:
        raise ValueError(f"cofactor_det: a square matrix of 1 to {MAX_ADJUGATE} rows, not "
                         f"{A.shape}")
    if k == 1:
        return A[0, 0]
    if k == 2:
        return A[0, 0] * A[1, 1] - A[0, 1] * A[1, 0]
    minors = [b.let(A[1, (j + 1) % 3] * A[2, (j + 2) % 3] - A[1, (j + 2) % 3] * A[2, (j + 1) % 3])
              for j in range(3)]
    return sp.Add(*[A[0, j] * minors[j] for j in range(3)])


def adjugate_solve(b: ProgramBuilder, G: sp.Matrix, B: sp.Matrix) -> sp.Matrix:
    """``G^-1 B`` for the symmetric positive definite ``G`` (k, k), k <= :data:`MAX_ADJUGATE`
    (only its lower triangle read), as ``adj(G) B / det G``: the cofactors and one reciprocal
    of the determinant (expanded along the first row, with the cofactors), unrolled into
    ``b``. One division where the LDL^T has k in a dependent chain; as accurate for these
    sizes (error of order eps cond(G), like the factorisation's)."""
    k = G.shape[0]
    if G.shape != (k, k) or not 1 <= k <= MAX_ADJUGATE:
        raise ValueError(f"adjugate_solve: a square matrix of 1 to {MAX_ADJUGATE} rows, not "
                         f"{G.shape}")
    if B.shape[0] != k:
        raise ValueError(f"a {k}x{k} matrix cannot solve {B.shape[0]} rows")

    def g(i: int, j: int) -> Any:
        return G[max(i, j), min(i, j)]

    if k == 1:
        inv = b.let(1 / g(0, 0))
        return b.let_matrix(B * inv)
    C: dict[tuple[int, int], Any] = {}
    if k == 2:
        C[0, 0], C[0, 1], C[1, 1] = g(1, 1), -g(0, 1), g(0, 0)
    else:
        for i, j in ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)):
            r, c = [x for x in range(3) if x != i], [x for x in range(3) if x != j]
            sign = -1 if (i + j) % 2 else 1
            C[i, j] = b.let(sign * (g(r[0], c[0]) * g(r[1], c[1])
                                    - g(r[0], c[1]) * g(r[1], c[0])))
    inv = b.let(1 / sp.Add(*[g(0, j) * C[0, j] for j in range(k)]))
    X = sp.zeros(k, B.shape[1])
    for col in range(B.shape[1]):
        for i in range(k):
            X[i, col] = b.let(inv * sp.Add(*[C[min(i, j), max(i, j)] * B[j, col]
                                             for j in range(k)]))
    return X
