"""A data-only encoding of SymPy expressions for the cache, and its bounds.

Expressions are stored as a node table: each node is a JSON list ``[tag, ...]`` whose
arguments are indices of earlier nodes, so shared subexpressions are stored once and the
decoder never recurses. Only the node types below are known; the decoder builds each node
through its own constructor without re-evaluation, so a loaded expression is structurally
identical (``==``, hash and printed code) to the stored one. Nothing read is ever evaluated
as code.

A table small to store can still be unbounded to compute once SymPy evaluates, rebuilds or
prints it (``10**(10**1000)``; powers of powers; a float whose mantissa does not match its
bit count, on which mpmath never returns; a float beyond the range of a double, printed as
``inf``). So the values are bounded too, by :func:`node_cost`, on writing (an expression
outside the bounds is not cached) and on reading: the numbers themselves (integers, both
parts of a rational, a float's precision, and its value that of a double), the exponents of
powers, and for every node a degree and a count of exact bits, upper bounds of what expanding
it and evaluating its exact numbers could produce. A derivation's own tables are far inside
them (the arms of the benchmarks: integers of 3 bits, exponents -3 to 4, degrees up to 52 and
exact bits up to 1459, nesting up to 13).

The format is what :meth:`modelgen.model.symbolic.SymbolicModel.to_data` writes into a cache
entry; the entry's file, its trust rules and its seal are :mod:`modelgen.cache`'s.
"""

from __future__ import annotations

import json
import math
import re

#: Limits on an expression table: its size and nesting.
MAX_NODES = 2_000_000
MAX_DEPTH = 200
#: Largest magnitude of an integer, and of a rational's numerator and denominator: below
#: 2**MAX_INT_BITS (they print as C integer constants).
MAX_INT_BITS = 63
#: Largest precision of a float [bits]; its value must be zero or within the range of a double.
MAX_FLOAT_PRECISION = 1024
#: Largest magnitude of a power's numeric exponent (of both parts of a rational exponent).
MAX_EXPONENT = 64
#: Largest degree of a node: products add their factors' degrees, a power by a number
#: multiplies its base's by the exponent's magnitude, anything else takes its largest argument's.
MAX_DEGREE = 4096
#: Largest count of exact bits of a node: an upper bound of the bits of the rational number its
#: exact numbers evaluate to (sums and products add their arguments', a power by a number
#: multiplies its base's by the exponent's magnitude).
MAX_EXACT_BITS = 32768

#: Symbol names: identifiers only (they end up in emitted code).
_IDENTIFIER = re.compile(r"[A-Za-z_][A-Za-z0-9_]{0,199}")
_FUNCTIONS = ("sin", "cos", "tan", "asin", "acos", "atan", "atan2", "sinh", "cosh", "tanh",
              "exp", "log", "Abs", "sign")
_CONSTANTS = ("pi", "E")
_OPERATIONS = {"A": 1, "M": 1, "P": 1, "f": 2}  # tag -> index of the first argument
#: Smallest and largest binary exponent (of the leading bit, plus one) of a finite, nonzero
#: double: 2**-1074 to just below 2**1024.
_DOUBLE_EXPONENTS = (-1073, 1024)


class ExprFormatError(ValueError):
    """An expression table holds something outside the known node types or limits."""


#: What :func:`node_cost` tracks of a node: its depth, degree and exact bits.
Cost = tuple[int, int, int]


def _int(x: object, what: str, bits: int = MAX_INT_BITS) -> int:
    if type(x) is not int or x.bit_length() > bits:
        raise ExprFormatError(f"bad {what}: {str(x)[:40]!r} (an integer of at most {bits} "
                              "bits)")
    return x


def _float_value(node: list) -> float:
    """The value as a double of a float node ``["F", sign, mantissa, exponent, bits,
    precision]``, checked to be mpmath's normal form (an odd mantissa of exactly ``bits`` bits,
    at most ``precision``, or the zero ``0, 0, 0, 0``) with a value that is zero or within the
    range of a double."""
    sign = _int(node[1], "float sign", 1)
    man = _int(node[2], "float mantissa", MAX_FLOAT_PRECISION)
    exp = _int(node[3], "float exponent", 16)
    bc = _int(node[4], "float bit count", 16)
    prec = _int(node[5], "float precision", 16)
    if sign < 0:
        raise ExprFormatError(f"bad float sign {sign} (0 or 1)")
    if not 1 <= prec <= MAX_FLOAT_PRECISION:
        raise ExprFormatError(f"bad float precision {prec} (1 to {MAX_FLOAT_PRECISION} bits)")
    if man == 0:
        if (sign, exp, bc) != (0, 0, 0):
            raise ExprFormatError("bad float: a zero mantissa with a sign, exponent or bits")
        return 0.0
    if man < 0:
        raise ExprFormatError("bad float: a negative mantissa (the sign is its own field)")
    if man % 2 == 0:
        raise ExprFormatError("bad float: an even mantissa (not mpmath's normal form)")
    if bc != man.bit_length():
        raise ExprFormatError(f"bad float: a mantissa of {man.bit_length()} bits recorded as "
                              f"{bc} bits")
    if bc > prec:
        raise ExprFormatError(f"bad float: a mantissa of {bc} bits beyond its precision of "
                              f"{prec} bits")
    low, high = _DOUBLE_EXPONENTS
    value = math.inf
    if low <= exp + bc <= high:  # Python's integer conversions are correctly rounded
        try:
            value = float(man << exp) if exp >= 0 else man / (1 << -exp)
        except OverflowError:  # rounds up to 2**1024
            value = math.inf
    if value == 0.0 or not math.isfinite(value):
        raise ExprFormatError(f"bad float: {'-' if sign else ''}{man}*2**{exp} is outside the "
                              "range of a double")
    return value


def _leaf_cost(node: list) -> Cost | None:
    """The cost of a leaf node, its values checked (see :func:`node_cost`); None when ``node``
    is not a leaf."""
    tag = node[0]
    if tag == "S":
        return 1, 1, 0
    if tag == "C":
        if len(node) != 2 or node[1] not in _CONSTANTS:
            raise ExprFormatError(f"unknown constant {str(node)[:60]}")
        return 1, 1, 0
    if tag == "I":
        if len(node) != 2:
            raise ExprFormatError("bad integer node")
        return 1, 0, abs(_int(node[1], "integer")).bit_length()
    if tag == "Q":
        if len(node) != 3:
            raise ExprFormatError("bad rational node")
        p, q = _int(node[1], "numerator"), _int(node[2], "denominator")
        if q < 2 or math.gcd(p, q) != 1:
            raise ExprFormatError(f"bad rational {p}/{q} (not in lowest terms with a "
                                  "denominator above 1)")
        return 1, 0, max(abs(p).bit_length(), q.bit_length())
    if tag == "F":
        if len(node) != 6:
            raise ExprFormatError("bad float node")
        _float_value(node)
        return 1, 0, 0
    return None


def _exponent(node: list) -> int | None:
    """How many times a power whose exponent is the number ``node`` multiplies its base's
    degree and exact bits (``|p|`` of ``p/q``, the rounded-up magnitude of a float, at least
    1), the exponent checked against :data:`MAX_EXPONENT`; None when it is not a number."""
    if node[0] == "I":
        times, size = abs(node[1]), abs(node[1])
    elif node[0] == "Q":
        times, size = abs(node[1]), max(abs(node[1]), node[2])
    elif node[0] == "F":
        times = size = math.ceil(abs(_float_value(node)))
    else:
        return None
    if size > MAX_EXPONENT:
        raise ExprFormatError(f"a power's exponent is larger than {MAX_EXPONENT} in magnitude "
                              "(or in a rational's parts)")
    return max(times, 1)


def node_cost(node: list, nodes: list, costs: list[Cost]) -> Cost:
    """The cost (depth, degree, exact bits; see :data:`MAX_DEGREE`, :data:`MAX_EXACT_BITS`) of
    ``node`` of an expression table whose earlier nodes are ``nodes`` with costs ``costs``;
    raises :class:`ExprFormatError` for a malformed node, a value outside the bounds of the
    format (see the notes above) or a cost beyond them."""
    if not isinstance(node, list) or not node or not isinstance(node[0], str):
        raise ExprFormatError("a node is not a tagged list")
    cost = _leaf_cost(node)
    if cost is None:
        start = _OPERATIONS.get(node[0])
        if start is None or len(node) < start + (2 if node[0] in "AMP" else 1) or (
                node[0] == "P" and len(node) != 3):
            raise ExprFormatError(f"unknown node {str(node)[:60]}")
        if node[0] == "f" and node[1] not in _FUNCTIONS:
            raise ExprFormatError(f"unknown function {str(node[1])[:40]!r}")
        args = node[start:]
        for i in args:
            if type(i) is not int or not 0 <= i < len(costs):
                raise ExprFormatError(f"bad argument reference {str(i)[:40]!r}")
        depth = 1 + max(costs[i][0] for i in args)
        if node[0] == "P":
            (_, base_degree, base_bits), (_, exp_degree, exp_bits) = costs[args[0]], costs[args[1]]
            times = _exponent(nodes[args[1]])
            if times is None:
                cost = depth, max(base_degree, exp_degree), base_bits + exp_bits
            else:
                cost = depth, base_degree * times, base_bits * times + exp_bits
        else:
            degree = (sum if node[0] == "M" else max)(costs[i][1] for i in args)
            cost = depth, degree, sum(costs[i][2] for i in args)
    if cost[0] > MAX_DEPTH:
        raise ExprFormatError(f"an expression is nested deeper than {MAX_DEPTH}")
    if cost[1] > MAX_DEGREE:
        raise ExprFormatError(f"an expression's degree exceeds {MAX_DEGREE} (products and "
                              "powers of powers)")
    if cost[2] > MAX_EXACT_BITS:
        raise ExprFormatError(f"an expression's exact numbers would exceed {MAX_EXACT_BITS} "
                              "bits (products, sums and powers of integers and rationals)")
    return cost


class ExprEncoder:
    """Collects SymPy expressions into one node table; :meth:`add` returns a node index and
    raises :class:`ExprFormatError` for a node or value the format does not hold."""

    def __init__(self) -> None:
        import sympy as sp

        self.nodes: list[list] = []
        self._costs: list[Cost] = []
        self._index: dict[str, int] = {}
        self._by_id: dict[int, tuple[object, int]] = {}
        self._sp = sp
        self._functions = {getattr(sp, name): name for name in _FUNCTIONS}
        self._constants = {getattr(sp.S, "Pi" if name == "pi" else "Exp1"): name
                           for name in _CONSTANTS}

    def add(self, expr: object) -> int:
        """Index of ``expr`` (a SymPy expression) in :attr:`nodes`, adding it if new."""
        seen = self._by_id.get(id(expr))
        if seen is not None:
            return seen[1]
        sp = self._sp
        if not isinstance(expr, sp.Basic):
            raise ExprFormatError(f"not a SymPy expression: {type(expr).__name__}")
        node: list
        if isinstance(expr, sp.Symbol) and type(expr) is sp.Symbol:
            if not _IDENTIFIER.fullmatch(expr.name):
                raise ExprFormatError(f"cannot store the symbol name {expr.name[:40]!r}")
            given = getattr(expr, "_assumptions_orig", None)  # as passed to Symbol()
            node = ["S", expr.name, dict(expr.assumptions0 if given is None else given)]
        elif isinstance(expr, sp.Integer):
            node = ["I", int(expr)]
        elif isinstance(expr, sp.Rational):
            node = ["Q", int(expr.p), int(expr.q)]
        elif isinstance(expr, sp.Float):
            sign, man, exp, bc = expr._mpf_
            node = ["F", int(sign), int(man), int(exp), int(bc), int(expr._prec)]
        elif expr in self._constants:
            node = ["C", self._constants[expr]]
        elif type(expr) in (sp.Add, sp.Mul, sp.Pow):
            tag = {sp.Add: "A", sp.Mul: "M", sp.Pow: "P"}[type(expr)]
            node = [tag, *(self.add(a) for a in expr.args)]
        elif type(expr) in self._functions:
            node = ["f", self._functions[type(expr)], *(self.add(a) for a in expr.args)]
        else:
            raise ExprFormatError(f"cannot store a {type(expr).__name__} node")
        # exact identity: the node's own data and its arguments' indices (SymPy's == would
        # merge e.g. floats of different precision)
        key = json.dumps(node, sort_keys=True)
        index = self._index.get(key)
        if index is None:
            self._costs.append(node_cost(node, self.nodes, self._costs))
            index = self._index[key] = len(self.nodes)
            self.nodes.append(node)
        self._by_id[id(expr)] = (expr, index)  # holding expr keeps its id unique
        return index


def _check_symbol(node: list) -> None:
    """A symbol node ``["S", name, assumptions]``: an identifier and a mapping of names to
    booleans (which names SymPy knows is checked when it is built)."""
    if (len(node) != 3 or not isinstance(node[1], str) or not _IDENTIFIER.fullmatch(node[1])
            or not isinstance(node[2], dict)):
        raise ExprFormatError("bad symbol node")
    if any(not isinstance(k, str) or type(v) is not bool for k, v in node[2].items()):
        raise ExprFormatError("bad symbol assumptions")


def _symbol(node: list) -> object:
    """The symbol of a checked symbol node."""
    import sympy as sp
    from sympy.core.assumptions import _assume_defined

    assumptions = node[2]
    if any(k not in _assume_defined for k in assumptions):
        raise ExprFormatError("bad symbol assumptions")
    return sp.Symbol(node[1], **assumptions)


def _build(node: list, out: list) -> object:
    """The expression of ``node`` (already checked by :func:`node_cost`) over the expressions
    ``out`` decoded so far."""
    import sympy as sp

    tag = node[0]
    if tag == "S":
        return _symbol(node)
    if tag == "I":
        return sp.Integer(node[1])
    if tag == "Q":
        return sp.Rational(node[1], node[2])
    if tag == "F":
        return sp.Float._new(tuple(node[1:5]), node[5], zero=False)
    if tag == "C":
        return sp.pi if node[1] == "pi" else sp.E
    args = tuple(out[i] for i in node[_OPERATIONS[tag]:])
    if tag == "A":
        return sp.Add._from_args(args)
    if tag == "M":
        return sp.Mul._from_args(args)
    if tag == "P":
        return sp.Pow(*args, evaluate=False)
    return getattr(sp, node[1])(*args, evaluate=False)


def check_table(nodes: object) -> None:
    """Check a node table (as written by :class:`ExprEncoder`) without building it, so without
    SymPy: raises :class:`ExprFormatError` for anything unknown, malformed or beyond the
    limits (sizes and values: see :func:`node_cost`)."""
    if not isinstance(nodes, list) or len(nodes) > MAX_NODES:
        raise ExprFormatError("the node table is not a list of at most "
                              f"{MAX_NODES} nodes")
    costs: list[Cost] = []
    for node in nodes:
        costs.append(node_cost(node, nodes, costs))
        if node[0] == "S":
            _check_symbol(node)


def decode_exprs(nodes: object) -> list:
    """The SymPy expressions of a node table (as written by :class:`ExprEncoder`), after
    :func:`check_table`'s checks (raising :class:`ExprFormatError`)."""
    check_table(nodes)
    out: list = []
    for node in nodes:  # type: ignore[union-attr]
        out.append(_build(node, out))
    return out
