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

import logging
import time
from typing import Any

import casadi as ca
import numpy as np
import sympy as sp

from ..cache import (  # noqa: F401 - part of this module's interface
    CACHE_ENV,
    ExprEncoder,
    cache_dir,
    decode_exprs,
    trusted_dir,
)
from .arm import Arm, ElasticLink, PointMass
from .cached import (  # noqa: F401 - part of this module's interface
    CACHE_ENTRY_MAX_BYTES,
    CACHE_FORMAT,
    cache_key,
    entry_path,
    load_entry,
    store_entry,
)
from .elastic import ELASTIC_MODELS, CantileverLumpedModel, ElasticLinkModel
from .kinematics import ChainKinematics, Dynamics, equations_of_motion, walk_chain
from .symbolic import OUTPUTS, SymbolicModel  # noqa: F401 - part of this module's interface

log = logging.getLogger(__name__)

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
        path = entry_path(folder, arm, key)
        symbolic = load_entry(path, key, lambda data: _decode(data, arm))
        if symbolic is not None:
            functions = derive_casadi(arm, model_impl)
            return Model(arm, symbolic, functions, elastic_model,
                         time.perf_counter() - start, from_cache=True)
    symbolic = derive_symbolic(arm, model_impl)
    functions = derive_casadi(arm, model_impl)
    if path is not None and key is not None:
        store_entry(path, key, symbolic.to_data)
    return Model(arm, symbolic, functions, elastic_model, time.perf_counter() - start,
                 from_cache=False)


def _decode(data: Any, arm: Arm) -> SymbolicModel:
    """The symbolic model of a cache entry's data, checked to be in ``arm``'s coordinates."""
    symbolic = SymbolicModel.from_data(data)
    if ([s.name for s in symbolic.q] != list(arm.coordinates)
            or [s.name for s in symbolic.qd] != [f"{c}_dot" for c in arm.coordinates]):
        raise ValueError("the entry's coordinates are not the arm's")
    return symbolic
