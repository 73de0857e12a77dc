"""The equations of motion in SymPy as a straight-line program (:class:`SymbolicModel`):
its definitions, its outputs in them, the outputs fully substituted on request, and a
data-only form for the cache (:mod:`modelgen.expr_format`).

Built by :func:`modelgen.model.derive.derive_symbolic`.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from ..expr_format import ExprEncoder, check_table, decode_exprs

if TYPE_CHECKING:  # pragma: no cover
    import sympy as sp

#: The outputs every model has; the order is the order of the CasADi functions' outputs.
OUTPUTS = ("mass_matrix", "bias_vector", "gravity_vector", "elastic_force", "stiffness_matrix",
           "damping_matrix", "end_effector_position", "end_effector_jacobian",
           "station_positions", "gravity_potential", "strain_energy")
#: The numeric functions that are matrices, (n, n) or (3, n), also when n is 1; the others
#: (h, g, dV_e/dq, p, the forward dynamics) are vectors.
MATRIX_OUTPUTS = frozenset({"mass_matrix", "stiffness_matrix", "damping_matrix",
                            "end_effector_jacobian", "coriolis_matrix"})


def result_shape(key: str, rows: int, cols: int) -> tuple[int, ...]:
    """The shape of the numeric function ``key``'s result of ``rows`` x ``cols``: ``(rows,
    cols)`` for :data:`MATRIX_OUTPUTS` (M of a one-coordinate arm is (1, 1), not (1,)) and
    whatever has more than one column, else ``(rows,)``."""
    return (rows, cols) if key in MATRIX_OUTPUTS or cols != 1 else (rows,)


@dataclass
class SymbolicModel:
    """The equations of motion in SymPy.

    ``definitions`` is a straight-line program: ``(symbol, expression)`` pairs in evaluation
    order, each expression in ``q``, ``qd`` and earlier symbols. ``compact`` holds every output
    (see :data:`OUTPUTS`) as a SymPy Matrix in those symbols. The properties
    (``mass_matrix`` ...) give the outputs fully substituted, in ``q`` and ``qd`` only.

    ``parameters`` (empty unless derived with symbolic parameters) pairs each physical
    parameter symbol (``m_link3`` ...) that the expressions use with its value [SI]; the
    expressions are then in ``q``, ``qd`` and those symbols, with exact numbers only.
    """

    q: tuple[sp.Symbol, ...]
    qd: tuple[sp.Symbol, ...]
    definitions: tuple[tuple[sp.Symbol, sp.Expr], ...]
    compact: dict[str, sp.Matrix]
    parameters: tuple[tuple[sp.Symbol, float], ...] = ()
    _expanded: dict[str, sp.Matrix] = field(default_factory=dict, repr=False)

    def used_definitions(
            self, names: tuple[str, ...] | None = None) -> list[tuple[sp.Symbol, sp.Expr]]:
        """The definitions the named outputs (default: all) depend on, in order."""
        needed: set[sp.Symbol] = set()
        for key in names or tuple(self.compact):
            needed |= self.compact[key].free_symbols
        keep = []
        for symbol, expr in reversed(self.definitions):
            if symbol in needed:
                keep.append((symbol, expr))
                needed |= expr.free_symbols
        return keep[::-1]

    def expanded(self, key: str, at: dict[sp.Symbol, Any] | None = None) -> sp.Matrix:
        """Output ``key`` with every intermediate substituted (memoised); ``at`` gives values
        of inputs (coordinates, parameters) substituted on the way, e.g. zero deflections
        (not memoised)."""
        if at is None and key in self._expanded:
            return self._expanded[key]
        sub: dict[sp.Symbol, Any] = dict(at or {})
        for symbol, expr in self.used_definitions((key,)):
            sub[symbol] = expr.xreplace(sub)
        out = self.compact[key].xreplace(sub)
        if at is None:
            self._expanded[key] = out
        return out

    @property
    def parameter_values(self) -> dict[sp.Symbol, sp.Float]:
        """Each parameter symbol -> its value as a SymPy float (to substitute)."""
        import sympy as sp

        return {s: sp.Float(v) for s, v in self.parameters}

    def with_values(self) -> SymbolicModel:
        """This program with the parameter values substituted (itself when it has no
        parameters): what code emission and numeric use need."""
        if not self.parameters:
            return self
        values = self.parameter_values
        return SymbolicModel(q=self.q, qd=self.qd,
                             definitions=tuple((s, e.xreplace(values))
                                               for s, e in self.definitions),
                             compact={k: m.xreplace(values) for k, m in self.compact.items()})

    def lambdify(self, key: str) -> Any:
        """A NumPy function ``f(q, qd)`` of output ``key``, evaluated from the compact program
        (SymPy's code printer, independent of CasADi)."""
        import sympy as sp

        values = self.parameter_values
        defs = [(s, e.xreplace(values)) for s, e in self.used_definitions((key,))]
        return sp.lambdify([list(self.q), list(self.qd)], self.compact[key].xreplace(values),
                           modules="numpy", cse=lambda exprs: (defs, exprs))

    def operation_count(self, keys: tuple[str, ...] | None = None) -> int:
        """Operations in the compact program for ``keys`` (default: all outputs)."""
        import sympy as sp

        keys = keys or tuple(self.compact)
        defs = self.used_definitions(keys)
        return int(sum(sp.count_ops(e) for _, e in defs)
                   + sum(sp.count_ops(self.compact[k]) for k in keys))

    def to_data(self) -> dict[str, Any]:
        """A JSON-ready, data-only form of the program (see
        :class:`modelgen.expr_format.ExprEncoder`); raises ValueError for a node type the format
        does not know."""
        enc = ExprEncoder()
        q = [enc.add(s) for s in self.q]
        qd = [enc.add(s) for s in self.qd]
        definitions = [[enc.add(s), enc.add(e)] for s, e in self.definitions]
        compact = {k: [m.rows, m.cols, [enc.add(x) for x in m]] for k, m in self.compact.items()}
        parameters = [[enc.add(s), float(v)] for s, v in self.parameters]
        return {"nodes": enc.nodes, "q": q, "qd": qd, "definitions": definitions,
                "compact": compact, "parameters": parameters}

    @staticmethod
    def check_data(data: Any) -> None:
        """Check :meth:`to_data` output without building it (so without SymPy): the node
        table (:func:`~modelgen.expr_format.check_table`), every reference, that coordinates,
        definitions and parameters are symbols, that no other symbol occurs, the names of
        intermediates (``_v<N>``) and parameters, the parameter values and the matrices'
        sizes. Raises ValueError (or another Exception) for malformed data."""
        nodes = data["nodes"]
        check_table(nodes)

        def ref(i: Any, symbol: bool = False) -> int:
            if type(i) is not int or not 0 <= i < len(nodes):
                raise ValueError(f"bad node reference {str(i)[:40]!r}")
            if symbol and nodes[i][0] != "S":
                raise ValueError("a coordinate or definition is not a symbol")
            return i

        def identity(node: list) -> tuple[str, str]:  # what tells two symbols apart
            return node[1], json.dumps(node[2], sort_keys=True)

        q = [ref(i, True) for i in data["q"]]
        qd = [ref(i, True) for i in data["qd"]]
        definitions = [(ref(s, True), ref(e)) for s, e in data["definitions"]]
        parameters = [(ref(s, True), _finite(v)) for s, v in data.get("parameters", [])]
        symbols = q + qd + [s for s, _ in definitions] + [s for s, _ in parameters]
        allowed = {identity(nodes[i]) for i in symbols}
        if any(node[0] == "S" and identity(node) not in allowed for node in nodes):
            raise ValueError("a symbol that is neither an input nor a definition")
        if any(not re.fullmatch(r"_v\d+", nodes[s][1]) for s, _ in definitions):
            raise ValueError("a definition symbol that is not an intermediate _v<N>")
        inputs = {nodes[i][1] for i in q + qd}
        names = [nodes[s][1] for s, _ in parameters]
        if (len(set(names)) != len(names)
                or any(n in inputs or re.fullmatch(r"_v\d+", n) for n in names)):
            raise ValueError("a parameter named like a coordinate, an intermediate or another "
                             "parameter")
        for key in OUTPUTS:
            rows, cols, flat = data["compact"][key]
            if type(rows) is not int or type(cols) is not int or len(flat) != rows * cols:
                raise ValueError(f"bad matrix {key}")
            for i in flat:
                ref(i)

    @classmethod
    def from_data(cls, data: Any) -> SymbolicModel:
        """The model of :meth:`to_data` output, structurally identical to the original, after
        :meth:`check_data`'s checks; raises ValueError (or another Exception) for malformed
        data."""
        import sympy as sp

        cls.check_data(data)
        nodes = decode_exprs(data["nodes"])
        q = tuple(nodes[i] for i in data["q"])
        qd = tuple(nodes[i] for i in data["qd"])
        definitions = tuple((nodes[s], nodes[e]) for s, e in data["definitions"])
        parameters = tuple((nodes[s], float(v)) for s, v in data.get("parameters", []))
        compact = {key: sp.Matrix(rows, cols, [nodes[i] for i in flat])
                   for key in OUTPUTS for rows, cols, flat in (data["compact"][key],)}
        return cls(q=q, qd=qd, definitions=definitions, compact=compact, parameters=parameters)

    mass_matrix = property(lambda self: self.expanded("mass_matrix"))
    bias_vector = property(lambda self: self.expanded("bias_vector"))
    gravity_vector = property(lambda self: self.expanded("gravity_vector"))
    stiffness_matrix = property(lambda self: self.expanded("stiffness_matrix"))
    damping_matrix = property(lambda self: self.expanded("damping_matrix"))
    elastic_force = property(lambda self: self.expanded("elastic_force"))
    end_effector_position = property(lambda self: self.expanded("end_effector_position"))
    end_effector_jacobian = property(lambda self: self.expanded("end_effector_jacobian"))
    station_positions = property(lambda self: self.expanded("station_positions"))


def _finite(value: Any) -> float:
    """A parameter value read from the cache: a finite number, else ValueError."""
    if type(value) not in (int, float) or not math.isfinite(value):
        raise ValueError(f"bad parameter value {str(value)[:40]!r}")
    return float(value)
