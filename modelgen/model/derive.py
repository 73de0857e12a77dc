"""Equations of motion of an arm by Hamilton's principle, in SymPy and CasADi.

One construction (:func:`modelgen.model.kinematics.walk_chain` and
:func:`modelgen.model.kinematics.equations_of_motion`) runs on two backends:

* SymPy, where every intermediate (a rotation entry, a Jacobian column, a bias acceleration)
  becomes a fresh symbol with its definition recorded. The result is a straight-line program,
  like the output of common-subexpression elimination, built without any ``simplify``; the
  fully substituted matrices are available on request (:class:`SymbolicModel`).
* CasADi SX, which shares subexpressions by construction and gives fast numeric functions and
  C code.

The equations of motion are (paper Eqs. 2-3, nothing dropped)::

    M(q) qdd + h(q, qd) + g(q) + dV_e/dq = tau_gen

with ``q = [theta; e]`` ordered as ``arm.coordinates``, ``V_e`` the strain energy and
``K = d^2 V_e / dq^2`` the stiffness matrix.
"""

from __future__ import annotations

import hashlib
import json
import logging
import re
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np
import sympy as sp

from .._version import __version__
from ..cache import (  # noqa: F401 - part of this module's interface
    CACHE_ENV,
    ExprEncoder,
    UntrustedError,
    cache_dir,
    decode_exprs,
    read_trusted,
    safe_stem,
    trusted_dir,
    write_atomic,
)
from .arm import Arm, ElasticLink, PointMass
from .elastic import ELASTIC_MODELS, CantileverLumpedModel, ElasticLinkModel
from .kinematics import ChainKinematics, Dynamics, equations_of_motion, walk_chain

log = logging.getLogger(__name__)

#: Bump when the cached content changes shape.
CACHE_FORMAT = 2
#: Largest cache entry read [bytes].
CACHE_ENTRY_MAX_BYTES = 64 * 2**20

#: The outputs every model has; the order is the order of the CasADi functions' outputs.
OUTPUTS = ("mass_matrix", "bias_vector", "gravity_vector", "elastic_force", "stiffness_matrix",
           "end_effector_position", "end_effector_jacobian", "station_positions",
           "gravity_potential", "strain_energy")


# ---- backends -------------------------------------------------------------------------------


class SympyBackend:
    """SymPy scalars; every compound intermediate becomes a symbol ``_v<N>``."""

    def __init__(self) -> None:
        self.definitions: list[tuple[sp.Symbol, sp.Expr]] = []

    sin = staticmethod(sp.sin)
    cos = staticmethod(sp.cos)

    @staticmethod
    def is_zero(x: Any) -> bool:
        return x == 0

    def name(self, x: Any, hint: str) -> Any:
        if isinstance(x, (int, float)) or x.is_Atom:
            return x
        if x.is_Mul and len(x.args) == 2 and x.args[0].is_Number and x.args[1].is_Atom:
            return x
        symbol = sp.Symbol(f"_v{len(self.definitions)}")
        self.definitions.append((symbol, x))
        return symbol


class CasadiBackend:
    """CasADi SX scalars, shared by construction."""

    sin = staticmethod(ca.sin)
    cos = staticmethod(ca.cos)

    @staticmethod
    def is_zero(x: Any) -> bool:
        if isinstance(x, (int, float)):
            return x == 0
        return bool(x.is_zero())

    @staticmethod
    def name(x: Any, hint: str) -> Any:
        return x


# ---- the symbolic model ---------------------------------------------------------------------


@dataclass
class SymbolicModel:
    """The equations of motion in SymPy.

    ``definitions`` is a straight-line program: ``(symbol, expression)`` pairs in evaluation
    order, each expression in ``q``, ``qd`` and earlier symbols. ``compact`` holds every output
    (see :data:`OUTPUTS`) as a SymPy Matrix in those symbols. The properties
    (``mass_matrix`` ...) give the outputs fully substituted, in ``q`` and ``qd`` only.
    """

    q: tuple[sp.Symbol, ...]
    qd: tuple[sp.Symbol, ...]
    definitions: tuple[tuple[sp.Symbol, sp.Expr], ...]
    compact: dict[str, sp.Matrix]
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

    def expanded(self, key: str) -> sp.Matrix:
        """Output ``key`` with every intermediate substituted (memoised)."""
        if key not in self._expanded:
            sub: dict[sp.Symbol, sp.Expr] = {}
            for symbol, expr in self.used_definitions((key,)):
                sub[symbol] = expr.xreplace(sub)
            self._expanded[key] = self.compact[key].xreplace(sub)
        return self._expanded[key]

    def lambdify(self, key: str) -> Any:
        """A NumPy function ``f(q, qd)`` of output ``key``, evaluated from the compact program
        (SymPy's code printer, independent of CasADi)."""
        defs = self.used_definitions((key,))
        return sp.lambdify([list(self.q), list(self.qd)], self.compact[key], modules="numpy",
                           cse=lambda exprs: (defs, exprs))

    def operation_count(self, keys: tuple[str, ...] | None = None) -> int:
        """Operations in the compact program for ``keys`` (default: all outputs)."""
        keys = keys or tuple(self.compact)
        defs = self.used_definitions(keys)
        return int(sum(sp.count_ops(e) for _, e in defs)
                   + sum(sp.count_ops(self.compact[k]) for k in keys))

    def to_data(self) -> dict[str, Any]:
        """A JSON-ready, data-only form of the program (see :class:`modelgen.cache.ExprEncoder`);
        raises ValueError for a node type the format does not know."""
        enc = ExprEncoder()
        q = [enc.add(s) for s in self.q]
        qd = [enc.add(s) for s in self.qd]
        definitions = [[enc.add(s), enc.add(e)] for s, e in self.definitions]
        compact = {k: [m.rows, m.cols, [enc.add(x) for x in m]] for k, m in self.compact.items()}
        return {"nodes": enc.nodes, "q": q, "qd": qd, "definitions": definitions,
                "compact": compact}

    @classmethod
    def from_data(cls, data: Any) -> SymbolicModel:
        """The model of :meth:`to_data` output, structurally identical to the original; raises
        ValueError (or another Exception) for malformed data."""
        nodes = decode_exprs(data["nodes"])

        def node(i: Any, symbol: bool = False) -> Any:
            if type(i) is not int or not 0 <= i < len(nodes):
                raise ValueError(f"bad node reference {str(i)[:40]!r}")
            if symbol and not isinstance(nodes[i], sp.Symbol):
                raise ValueError("a coordinate or definition is not a symbol")
            return nodes[i]

        q = tuple(node(i, True) for i in data["q"])
        qd = tuple(node(i, True) for i in data["qd"])
        definitions = tuple((node(s, True), node(e)) for s, e in data["definitions"])
        allowed = set(q) | set(qd) | {s for s, _ in definitions}
        if any(isinstance(x, sp.Symbol) and x not in allowed for x in nodes):
            raise ValueError("a symbol that is neither an input nor a definition")
        if any(not re.fullmatch(r"_v\d+", s.name) for s, _ in definitions):
            raise ValueError("a definition symbol that is not an intermediate _v<N>")
        compact = {}
        for key in OUTPUTS:
            rows, cols, flat = data["compact"][key]
            if type(rows) is not int or type(cols) is not int or len(flat) != rows * cols:
                raise ValueError(f"bad matrix {key}")
            compact[key] = sp.Matrix(rows, cols, [node(i) for i in flat])
        return cls(q=q, qd=qd, definitions=definitions, compact=compact)

    mass_matrix = property(lambda self: self.expanded("mass_matrix"))
    bias_vector = property(lambda self: self.expanded("bias_vector"))
    gravity_vector = property(lambda self: self.expanded("gravity_vector"))
    stiffness_matrix = property(lambda self: self.expanded("stiffness_matrix"))
    elastic_force = property(lambda self: self.expanded("elastic_force"))
    end_effector_position = property(lambda self: self.expanded("end_effector_position"))
    end_effector_jacobian = property(lambda self: self.expanded("end_effector_jacobian"))
    station_positions = property(lambda self: self.expanded("station_positions"))


def _outputs(arm: Arm, kin: ChainKinematics, dyn: Dynamics, q: list, zero: Any,
             hessian: Any) -> dict[str, Any]:
    """Collect the walk's results as nested lists (rows) per output name."""
    n = len(arm.coordinates)
    ee = kin.end_effector
    assert ee is not None
    jac = [[ee.Jv.get(k, [zero] * 3)[i] for k in range(n)] for i in range(3)]
    stations = [[st.frame.p[i] for st in kin.stations] for i in range(3)]
    grad, hess = hessian(dyn.strain_energy, q)
    return {
        "mass_matrix": dyn.mass_matrix,
        "bias_vector": [[x] for x in dyn.bias],
        "gravity_vector": [[x] for x in dyn.gravity],
        "elastic_force": grad,
        "stiffness_matrix": hess,
        "end_effector_position": [[x] for x in ee.p],
        "end_effector_jacobian": jac,
        "station_positions": stations,
        "gravity_potential": [[dyn.gravity_potential]],
        "strain_energy": [[dyn.strain_energy]],
    }


def derive_symbolic(arm: Arm, elastic_model: ElasticLinkModel) -> SymbolicModel:
    """Run the construction on the SymPy backend."""
    q = tuple(sp.Symbol(name) for name in arm.coordinates)
    qd = tuple(sp.Symbol(f"{name}_dot") for name in arm.coordinates)
    b = SympyBackend()
    kin = walk_chain(arm, b, q, qd, elastic_model)
    dyn = equations_of_motion(arm, b, kin)

    def hessian(energy: Any, qs: list) -> tuple[list, list]:
        energy = sp.sympify(energy)
        grad = [sp.diff(energy, s) for s in qs]
        return [[x] for x in grad], [[sp.diff(gi, s) for s in qs] for gi in grad]

    raw = _outputs(arm, kin, dyn, list(q), sp.S.Zero, hessian)
    compact = {k: sp.Matrix(v).applyfunc(sp.sympify) for k, v in raw.items()}
    allowed = set(q) | set(qd) | {s for s, _ in b.definitions}
    for key, mat in compact.items():
        stray = mat.free_symbols - allowed
        if stray:  # pragma: no cover - a construction bug, not a user error
            raise RuntimeError(f"{key} uses symbols that are not inputs: {sorted(map(str, stray))}")
    return SymbolicModel(q=q, qd=qd, definitions=tuple(b.definitions), compact=compact)


def derive_casadi(arm: Arm, elastic_model: ElasticLinkModel) -> dict[str, ca.Function]:
    """Run the construction on the CasADi backend and wrap the outputs as Functions."""
    n = len(arm.coordinates)
    q = ca.SX.sym("q", n)
    qd = ca.SX.sym("qd", n)
    qs = [q[i] for i in range(n)]
    qds = [qd[i] for i in range(n)]
    kin = walk_chain(arm, CasadiBackend(), qs, qds, elastic_model)
    dyn = equations_of_motion(arm, CasadiBackend(), kin)

    def hessian(energy: Any, _: list) -> tuple[Any, Any]:
        energy = ca.SX(energy)
        hess, grad = ca.hessian(energy, q)
        return grad, hess

    raw = _outputs(arm, kin, dyn, qs, ca.SX(0), hessian)
    exprs = {k: (v if isinstance(v, ca.SX) else _sx_matrix(v)) for k, v in raw.items()}
    needs_qd = {"bias_vector"}
    functions = {}
    for key, expr in exprs.items():
        inputs, names = ([q, qd], ["q", "qd"]) if key in needs_qd else ([q], ["q"])
        functions[key] = ca.Function(key, inputs, [expr], names, [key])
    tau = ca.SX.sym("tau", n)
    rhs = tau - exprs["bias_vector"] - exprs["gravity_vector"] - exprs["elastic_force"]
    functions["forward_dynamics"] = ca.Function(
        "forward_dynamics", [q, qd, tau], [ca.solve(exprs["mass_matrix"], rhs)],
        ["q", "qd", "tau"], ["qdd"])
    # Coriolis matrix from Christoffel symbols of M (automatic differentiation; used to check
    # the bias vector, which the walk builds without differentiating).
    M = exprs["mass_matrix"]
    dM = [ca.jacobian(M[:, j], q) for j in range(n)]  # dM[j][i, k] = dM_ij/dq_k
    C = ca.SX.zeros(n, n)
    for i in range(n):
        for j in range(n):
            C[i, j] = 0.5 * ca.dot(_christoffel_row(dM, i, j, n), qd)
    functions["coriolis_matrix"] = ca.Function("coriolis_matrix", [q, qd], [C], ["q", "qd"],
                                               ["coriolis_matrix"])
    return functions


def _christoffel_row(dM: list, i: int, j: int, n: int) -> Any:
    """c_ijk = dM_ij/dq_k + dM_ik/dq_j - dM_jk/dq_i, as a column over k."""
    return ca.vertcat(*[dM[j][i, k] + dM[k][i, j] - dM[k][j, i] for k in range(n)])


def _sx_matrix(rows: list) -> ca.SX:
    out = ca.SX.zeros(len(rows), len(rows[0]) if rows else 0)
    for i, row in enumerate(rows):
        for j, x in enumerate(row):
            if not (isinstance(x, (int, float)) and x == 0):
                out[i, j] = x
    return out


# ---- the numeric model ----------------------------------------------------------------------


class Model:
    """The derived equations of motion of one arm, evaluated numerically.

    All methods take and return NumPy arrays. Coordinates are ``q = [theta; e]`` with shape
    ``(n,)`` [rad for joints and twists, m for bending deflections], in the order of
    :attr:`coordinates`.
    """

    def __init__(self, arm: Arm, symbolic: SymbolicModel, functions: dict[str, ca.Function],
                 elastic_model_name: str, derive_seconds: float, from_cache: bool):
        self.arm = arm
        self.symbolic = symbolic
        self.functions = functions
        self.elastic_model_name = elastic_model_name
        self.derive_seconds = derive_seconds
        self.from_cache = from_cache
        self.coordinates: tuple[str, ...] = arm.coordinates
        self.joint_names: tuple[str, ...] = arm.joint_names
        self.deflection_names: tuple[str, ...] = arm.deflection_names
        self.station_names: tuple[str, ...] = tuple(
            e.name for e in arm.chain if isinstance(e, (ElasticLink, PointMass)))

    @property
    def n(self) -> int:
        """Number of coordinates."""
        return len(self.coordinates)

    @property
    def n_joints(self) -> int:
        return len(self.joint_names)

    def _q(self, q: Any) -> np.ndarray:
        q = np.asarray(q, dtype=float).reshape(-1)
        if q.shape != (self.n,):
            raise ValueError(
                f"expected {self.n} coordinates {self.coordinates}, got shape {q.shape}")
        return q

    def _call(self, key: str, *args: Any) -> np.ndarray:
        return np.asarray(self.functions[key](*args), dtype=float)

    def mass_matrix(self, q: Any) -> np.ndarray:
        """M(q), shape (n, n) [kg, kg m, kg m^2]."""
        return self._call("mass_matrix", self._q(q))

    def bias_vector(self, q: Any, qd: Any) -> np.ndarray:
        """h(q, qd): Coriolis and centrifugal terms, shape (n,) [N m, N]."""
        return self._call("bias_vector", self._q(q), self._q(qd)).reshape(-1)

    def coriolis_matrix(self, q: Any, qd: Any) -> np.ndarray:
        """C(q, qd) from the Christoffel symbols of M, with C qd = h; shape (n, n)."""
        return self._call("coriolis_matrix", self._q(q), self._q(qd))

    def gravity_vector(self, q: Any) -> np.ndarray:
        """g(q) = dV_g/dq, shape (n,) [N m, N]."""
        return self._call("gravity_vector", self._q(q)).reshape(-1)

    def elastic_force(self, q: Any) -> np.ndarray:
        """dV_e/dq, shape (n,); equals K q for the lumped cantilever model."""
        return self._call("elastic_force", self._q(q)).reshape(-1)

    def stiffness_matrix(self, q: Any = None) -> np.ndarray:
        """K = d^2 V_e / dq^2, shape (n, n) [N/m, N m/rad]; zero rows and columns for joints.
        ``q`` matters only for elastic models whose stiffness depends on the configuration."""
        q = np.zeros(self.n) if q is None else self._q(q)
        return self._call("stiffness_matrix", q)

    def end_effector_position(self, q: Any) -> np.ndarray:
        """p(q) in the base frame, shape (3,) [m]."""
        return self._call("end_effector_position", self._q(q)).reshape(-1)

    def end_effector_jacobian(self, q: Any) -> np.ndarray:
        """dp/dq, shape (3, n) [m/rad, m/m]."""
        return self._call("end_effector_jacobian", self._q(q))

    def station_positions(self, q: Any) -> dict[str, np.ndarray]:
        """World positions [m] of the lumped masses (elastic-link tips and point masses)."""
        pos = self._call("station_positions", self._q(q))
        return {name: pos[:, i] for i, name in enumerate(self.station_names)}

    def constraint_jacobian(self, q: Any, constraint: Any, t: float = 0.0) -> np.ndarray:
        """j_phi = (d phi / d p) j_q over all coordinates, shape (n,) (paper Eq. 4).

        ``constraint`` is a :class:`modelgen.Constraint`; ``t`` [s] the time for rheonomous
        constraints."""
        return constraint.jacobian(self, self._q(q), t)

    def potential_energy(self, q: Any) -> float:
        """Gravity plus strain energy [J]."""
        q = self._q(q)
        return self._call("gravity_potential", q).item() + self._call("strain_energy", q).item()

    def kinetic_energy(self, q: Any, qd: Any) -> float:
        """0.5 qd^T M(q) qd [J]."""
        qd = self._q(qd)
        return float(0.5 * qd @ self.mass_matrix(q) @ qd)

    def forward_dynamics(self, q: Any, qd: Any, tau: Any = None) -> np.ndarray:
        """qdd from M qdd = tau - h - g - dV_e/dq; ``tau`` are generalised forces (n,)."""
        tau = np.zeros(self.n) if tau is None else self._q(tau)
        return self._call("forward_dynamics", self._q(q), self._q(qd), tau).reshape(-1)

    def operation_counts(self) -> dict[str, int]:
        """CasADi instruction count per function."""
        return {k: int(f.n_instructions()) for k, f in self.functions.items()}

    def __repr__(self) -> str:
        return f"Model({self.arm.name!r}, coordinates={self.coordinates})"


# ---- derive with a cache --------------------------------------------------------------------


def _code_fingerprint() -> str:
    """Hash of the modules a derivation runs, so that a changed construction never reuses an
    entry made by the old one (even without a version bump)."""
    here = Path(__file__).resolve().parent
    digest = hashlib.sha256()
    for name in ("arm.py", "elastic.py", "kinematics.py", "derive.py"):
        digest.update((here / name).read_bytes())
    return digest.hexdigest()


def cache_key(arm: Arm, elastic_model: str) -> str:
    """Hash of the description, the elastic model, modelgen's version and derivation code."""
    text = (f"{arm.fingerprint()}|{elastic_model}|{__version__}|{CACHE_FORMAT}|"
            f"{sp.__version__}|{ca.__version__}|{_code_fingerprint()}")
    return hashlib.sha256(text.encode()).hexdigest()


def derive(arm: Arm, *, elastic_model: str = CantileverLumpedModel.name,
           use_cache: bool = True) -> Model:
    """Derive the equations of motion of ``arm`` (SymPy and CasADi), using the disk cache.

    The cache keeps the SymPy program as data (JSON, see :meth:`SymbolicModel.to_data`); the
    CasADi functions are always rebuilt from the description, never read from disk. An
    unusable cache folder is warned about once and the derivation runs in memory."""
    if elastic_model not in ELASTIC_MODELS:
        raise ValueError(f"unknown elastic model {elastic_model!r}; "
                         f"known: {', '.join(ELASTIC_MODELS)}")
    start = time.perf_counter()
    model_impl = ELASTIC_MODELS[elastic_model]()
    folder = trusted_dir() if use_cache else None
    path = key = None
    if folder is not None:
        key = cache_key(arm, elastic_model)
        path = folder / f"{safe_stem(arm.name)}-{key[:20]}.json"
        symbolic = _load(path, key, arm)
        if symbolic is not None:
            functions = derive_casadi(arm, model_impl)
            return Model(arm, symbolic, functions, elastic_model,
                         time.perf_counter() - start, from_cache=True)
    symbolic = derive_symbolic(arm, model_impl)
    functions = derive_casadi(arm, model_impl)
    if path is not None and key is not None:
        _store(path, key, symbolic)
    return Model(arm, symbolic, functions, elastic_model, time.perf_counter() - start,
                 from_cache=False)


def _load(path: Path, key: str, arm: Arm) -> SymbolicModel | None:
    """The symbolic model stored at ``path`` under ``key``, or None (missing, untrusted, stale
    or broken: the caller rebuilds)."""
    try:
        data = read_trusted(path, CACHE_ENTRY_MAX_BYTES)
        if data is None:
            return None
        entry = json.loads(data)
        if not isinstance(entry, dict) or entry.get("format") != CACHE_FORMAT:
            raise ValueError("not a modelgen cache entry of this format")
        if entry.get("key") != key:
            raise ValueError("stale entry (key mismatch)")
        symbolic = SymbolicModel.from_data(entry["symbolic"])
        if ([s.name for s in symbolic.q] != list(arm.coordinates)
                or [s.name for s in symbolic.qd] != [f"{c}_dot" for c in arm.coordinates]):
            raise ValueError("the entry's coordinates are not the arm's")
        return symbolic
    except UntrustedError as exc:
        log.warning("refusing cache entry %s; rebuilding", exc)
    except Exception as exc:  # noqa: BLE001 - any broken entry is rebuilt, never fatal
        log.warning("ignoring unreadable cache entry %s (%s); rebuilding", path,
                    str(exc)[:200])
    return None


def _store(path: Path, key: str, symbolic: SymbolicModel) -> None:
    try:
        entry = {"format": CACHE_FORMAT, "key": key, "symbolic": symbolic.to_data()}
        data = json.dumps(entry, separators=(",", ":")).encode()
    except (ValueError, RecursionError) as exc:  # a node type the format does not know
        log.warning("not caching %s (%s)", path.name, exc)
        return
    try:
        write_atomic(path, data)
    except OSError as exc:
        log.warning("could not write the cache entry %s (%s)", path, exc)
