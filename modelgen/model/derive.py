"""Equations of motion of an arm by Hamilton's principle, in SymPy and CasADi.

One construction (:func:`modelgen.model.kinematics.walk_chain` and
:func:`modelgen.model.kinematics.equations_of_motion`) runs on two backends
(:mod:`modelgen.model.backends`):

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

import contextlib
import gc
import logging
import math
import time
from collections.abc import Iterator, Sequence
from typing import Any

import casadi as ca
import numpy as np
import sympy as sp

from ..cache import (
    trusted_dir,
)
from ..errors import ArmError, ModelgenError, SingularMassMatrixError
from .arm import Arm
from .backends import CasadiBackend, SympyBackend
from .cached import (
    cache_key,
    entry_path,
    load_entry,
    store_entry,
)
from .elements import MASS_ELEMENTS, ElasticLink
from .fields import check_fields, field_of, strain_energy
from .kinematics import ChainKinematics, Dynamics, equations_of_motion, walk_chain
from .parameters import exact_numbers, parameterise
from .singular import (
    PIVOT_TOLERANCE,
    check_mass_matrix,
    checked_solve,
    refuse_without_inertia,
    singular_coordinates,
)
from .symbolic import SymbolicModel, result_shape

log = logging.getLogger(__name__)

def rayleigh_betas(arm: Arm) -> dict[str, float]:
    """Each elastic link's stiffness-proportional damping coefficient [s], by link name."""
    return {link.name: float(field_of(link).rayleigh_beta(link)) for link in arm.elastic_links}


def _damping_potential(arm: Arm, betas: dict[str, float], q: list) -> Any:
    """``sum beta_l V_l(e_l)`` over the damped links, ``V_l`` the link's own strain energy:
    its Hessian is the damping matrix ``D = sum beta_l K_l`` (0 when no link is damped)."""
    index = {name: i for i, name in enumerate(arm.coordinates)}
    total: Any = 0
    for link in arm.elastic_links:
        if betas[link.name]:
            e = [q[index[name]] for name in link.deflections]
            total = total + betas[link.name] * field_of(link).strain_energy(link, e)
    return total


def _outputs(arm: Arm, kin: ChainKinematics, dyn: Dynamics, energy: Any, q: list, zero: Any,
             hessian: Any, damping_potential: Any) -> dict[str, Any]:
    """Collect the walk's results as nested lists (rows) per output name."""
    n = len(arm.coordinates)
    ee = kin.end_effector
    assert ee is not None
    jac = [[ee.Jv.get(k, [zero] * 3)[i] for k in range(n)] for i in range(3)]
    stations = [[st.frame.p[i] for st in kin.stations] for i in range(3)]
    grad, hess = hessian(energy, q)
    _, damping = hessian(damping_potential, q)
    return {
        "mass_matrix": dyn.mass_matrix,
        "bias_vector": [[x] for x in dyn.bias],
        "gravity_vector": [[x] for x in dyn.gravity],
        "elastic_force": grad,
        "stiffness_matrix": hess,
        "damping_matrix": damping,
        "end_effector_position": [[x] for x in ee.p],
        "end_effector_jacobian": jac,
        "station_positions": stations,
        "gravity_potential": [[dyn.gravity_potential]],
        "strain_energy": [[energy]],
    }


def derive_symbolic(arm: Arm, *, symbolic_parameters: bool = False) -> SymbolicModel:
    """Run the construction on the SymPy backend.

    With ``symbolic_parameters`` the walk runs on :func:`~modelgen.model.parameters.parameterise`'s
    copy of ``arm`` (physical numbers as named symbols, their values kept in
    :attr:`SymbolicModel.parameters`) and every float of the data's precision is made exact."""
    parameters: tuple[tuple[sp.Symbol, float], ...] = ()
    walked = arm
    if symbolic_parameters:
        table = parameterise(arm)
        walked = table.arm
        parameters = tuple((p.symbol, p.value) for p in table.parameters)
    q = tuple(sp.Symbol(name) for name in arm.coordinates)
    qd = tuple(sp.Symbol(f"{name}_dot") for name in arm.coordinates)
    b = SympyBackend()
    check_fields(walked)
    kin = walk_chain(walked, b, q, qd)
    energy = strain_energy(walked, b, q)
    dyn = equations_of_motion(walked, b, kin)

    def hessian(energy: Any, qs: list) -> tuple[list, list]:
        energy = sp.sympify(energy)
        grad = _gradient(energy, qs)
        return [[x] for x in grad], [_gradient(gi, qs) for gi in grad]

    damping = _damping_potential(walked, rayleigh_betas(arm), list(q))
    raw = _outputs(walked, kin, dyn, energy, list(q), sp.S.Zero, hessian, damping)
    compact = {k: sp.Matrix(v).applyfunc(sp.sympify) for k, v in raw.items()}
    definitions = tuple(b.definitions)
    if symbolic_parameters:
        definitions = tuple((s, exact_numbers(e)) for s, e in definitions)
        compact = {k: m.applyfunc(exact_numbers) for k, m in compact.items()}
        used = set().union(*(e.free_symbols for _, e in definitions),
                           *(m.free_symbols for m in compact.values()))
        parameters = tuple((s, v) for s, v in parameters if s in used)
    allowed = set(q) | set(qd) | {s for s, _ in definitions} | {s for s, _ in parameters}
    for key, mat in compact.items():
        stray = mat.free_symbols - allowed
        if stray:  # pragma: no cover - a construction bug, not a user error
            raise RuntimeError(f"{key} uses symbols that are not inputs: {sorted(map(str, stray))}")
    return SymbolicModel(q=q, qd=qd, definitions=definitions, compact=compact,
                         parameters=parameters)


def _gradient(expr: sp.Expr, qs: Sequence[sp.Symbol]) -> list:
    """``[d expr / d q for q in qs]``; a sum is differentiated term by term, each term only by
    the coordinates in it (a strain energy of many coordinates has many short terms)."""
    terms = expr.args if isinstance(expr, sp.Add) else (expr,)
    wanted = set(qs)
    by_symbol: dict = {}
    for term in terms:
        for s in term.free_symbols & wanted:
            by_symbol.setdefault(s, []).append(term)
    return [sp.Add(*[sp.diff(t, s) for t in by_symbol[s]]) if s in by_symbol else sp.S.Zero
            for s in qs]


def derive_casadi(arm: Arm) -> dict[str, ca.Function]:
    """Run the construction on the CasADi backend and wrap the outputs as Functions."""
    n = len(arm.coordinates)
    q = ca.SX.sym("q", n)
    qd = ca.SX.sym("qd", n)
    qs = [q[i] for i in range(n)]
    qds = [qd[i] for i in range(n)]
    check_fields(arm)
    kin = walk_chain(arm, CasadiBackend(), qs, qds)
    energy = strain_energy(arm, CasadiBackend(), qs)
    refuse_without_inertia(arm, kin, CasadiBackend())
    dyn = equations_of_motion(arm, CasadiBackend(), kin)

    def hessian(energy: Any, _: list) -> tuple[Any, Any]:
        energy = ca.SX(energy)
        hess, grad = ca.hessian(energy, q)
        return grad, hess

    damping = _damping_potential(arm, rayleigh_betas(arm), qs)
    raw = _outputs(arm, kin, dyn, energy, qs, ca.SX(0), hessian, damping)
    exprs = {k: (v if isinstance(v, ca.SX) else _sx_matrix(v)) for k, v in raw.items()}
    needs_qd = {"bias_vector"}
    functions = {}
    for key, expr in exprs.items():
        inputs, names = ([q, qd], ["q", "qd"]) if key in needs_qd else ([q], ["q"])
        functions[key] = ca.Function(key, inputs, [expr], names, [key])
    tau = ca.SX.sym("tau", n)
    rhs = tau - exprs["bias_vector"] - exprs["gravity_vector"] - exprs["elastic_force"]
    if not exprs["damping_matrix"].is_zero():  # structural damping: - D(q) qd
        rhs = rhs - ca.mtimes(exprs["damping_matrix"], qd)
    functions["forward_dynamics"] = ca.Function(
        "forward_dynamics", [q, qd, tau], [checked_solve(exprs["mass_matrix"], rhs)],
        ["q", "qd", "tau"], ["qdd"])
    check_mass_matrix(arm, functions["mass_matrix"])
    # Coriolis matrix from Christoffel symbols of M (automatic differentiation; used to check
    # the bias vector, which the walk builds without differentiating):
    # C_ij = 1/2 sum_k (dM_ij/dq_k + dM_ik/dq_j - dM_jk/dq_i) qd_k = 1/2 (Mdot + A - A^T)_ij
    # with Mdot = sum_k dM/dq_k qd_k and A = d(M qd)/dq at fixed qd.
    M = exprs["mass_matrix"]
    Mdot = ca.jtimes(M, q, qd)
    A = ca.jacobian(ca.mtimes(M, qd), q)
    C = 0.5 * (Mdot + A - A.T)
    functions["coriolis_matrix"] = ca.Function("coriolis_matrix", [q, qd], [C], ["q", "qd"],
                                               ["coriolis_matrix"])
    return functions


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
    ``(n,)`` [rad for revolute joints and twists, m for prismatic joints and bending
    deflections], in the order of :attr:`coordinates`. M, h, g, dV_e/dq, K, p, J and the
    forward dynamics also take a batch: arguments of shape ``(N, n)`` give results with a
    leading axis N (``mass_matrix(Q)`` is ``(N, n, n)``). After :meth:`compile` these run as
    compiled C; non-finite coordinates are not refused (on either path they give non-finite
    results).
    """

    def __init__(self, arm: Arm, symbolic: SymbolicModel, functions: dict[str, ca.Function],
                 derive_seconds: float, from_cache: bool):
        self.arm = arm
        self.symbolic = symbolic
        self.functions = functions
        self.derive_seconds = derive_seconds
        self.from_cache = from_cache
        self.coordinates: tuple[str, ...] = arm.coordinates
        self.joint_names: tuple[str, ...] = arm.joint_names
        self.deflection_names: tuple[str, ...] = arm.deflection_names
        self.station_names: tuple[str, ...] = tuple(
            e.name for e in arm.chain if isinstance(e, (ElasticLink, *MASS_ELEMENTS)))
        self._compiled: Any = None  # a modelgen.model.compiled.CompiledModel after compile()

    @property
    def n(self) -> int:
        """Number of coordinates."""
        return len(self.coordinates)

    @property
    def n_joints(self) -> int:
        return len(self.joint_names)

    @property
    def parameters(self) -> dict[str, float]:
        """Name -> value [SI] of each physical parameter the SymPy equations keep as a symbol
        (empty unless derived with ``symbolic_parameters=True``)."""
        return {s.name: v for s, v in self.symbolic.parameters}

    def _q(self, q: Any) -> np.ndarray:
        q = np.asarray(q, dtype=float).reshape(-1)
        if q.shape != (self.n,):
            raise ValueError(
                f"expected {self.n} coordinates {self.coordinates}, got shape {q.shape}")
        return q

    def _call(self, key: str, *args: Any) -> np.ndarray:
        return np.asarray(self.functions[key](*args), dtype=float)

    def compile(self) -> bool:
        """Use compiled C for M, h, g, dV_e/dq, K, p, J and the forward dynamics from now on
        (:mod:`modelgen.model.compiled`); True when the compiled path is in use.

        The library is built once per model and kept in the cache folder (a later process only
        loads it, in tens of milliseconds). Compiling is asked for, not done on first use: a
        build needs a C compiler and takes a second or two for a 7-joint arm, which a model
        evaluated a few times (a decomposition, an emission, a test) should not pay; call this
        before evaluating many times. Without a compiler, or when the build fails, it warns
        once, returns False and the methods keep the CasADi path (results equal to rounding
        either way)."""
        if self._compiled is None:
            from .compiled import compile_functions

            self._compiled = compile_functions(self.arm.name, self.functions, self.n)
        return self._compiled is not None

    @property
    def compiled(self) -> bool:
        """Whether the methods run as compiled C (see :meth:`compile`)."""
        return self._compiled is not None

    def _points(self, key: str, names: tuple[str, ...], args: tuple[Any, ...]
                ) -> tuple[list[np.ndarray], bool]:
        """``args`` as float arrays, all of shape (n,) (one configuration) or all (N, n) (a
        batch, C-contiguous), and whether they are a batch; a clear ValueError otherwise."""
        n = len(self.coordinates)
        one = (n,)
        arrays = []
        for value in args:  # the common case first, checked quickly: one configuration
            a = np.asarray(value, dtype=float)
            if a.shape != one:
                break
            arrays.append(a)
        else:
            return arrays, False
        arrays = []
        batch = False
        for i, (name, value) in enumerate(zip(names, args, strict=True)):
            a = np.asarray(value, dtype=float)
            if a.shape != (n,):
                if a.ndim == 2 and a.shape[1] == n:
                    a = np.ascontiguousarray(a)
                elif a.size == n and a.ndim != 2 or a.shape == (n, 1):  # a column: one point
                    a = a.reshape(n)
                else:
                    raise ValueError(
                        f"{key}: {name} must have shape ({n},) or (N, {n}) over the coordinates "
                        f"{self.coordinates}, got shape {a.shape}")
            if i == 0:
                batch = a.ndim == 2
            elif a.shape != arrays[0].shape:
                raise ValueError(
                    f"{key}: {name} has shape {a.shape} but {names[0]} has shape "
                    f"{arrays[0].shape}: give every argument for one configuration, or every "
                    "one for the same N configurations")
            arrays.append(a)
        return arrays, batch

    def _evaluate(self, key: str, names: tuple[str, ...], *args: Any) -> np.ndarray:
        """The function ``key`` at one configuration (arguments (n,)) or at N (arguments
        (N, n): a leading axis N on the result); vectors come out flat."""
        compiled = self._compiled
        call = None if compiled is None else compiled.single_calls.get(key)
        if call is not None:  # compiled, one configuration: the hot path, checked inline
            one = compiled.point_shape
            if len(args) == 1:
                a = np.asarray(args[0], dtype=float)
                if a.shape == one:
                    return call(a)
            else:
                arrays = []
                for value in args:
                    a = np.asarray(value, dtype=float)
                    if a.shape != one:
                        break
                    arrays.append(a)
                else:
                    return call(*arrays)
        arrays, batch = self._points(key, names, args)
        if call is not None:
            return compiled.batch(key, *arrays) if batch else call(*arrays)
        shape = result_shape(key, *self.functions[key].size_out(0))
        if not batch:
            return self._call(key, *arrays).reshape(shape)
        out = np.empty((arrays[0].shape[0], *shape))
        for i in range(out.shape[0]):
            out[i] = self._call(key, *(a[i] for a in arrays)).reshape(shape)
        return out

    def mass_matrix(self, q: Any) -> np.ndarray:
        """M(q), shape (n, n) [kg, kg m, kg m^2]; (N, n, n) for q of shape (N, n)."""
        return self._evaluate("mass_matrix", ("q",), q)

    def bias_vector(self, q: Any, qd: Any) -> np.ndarray:
        """h(q, qd): Coriolis and centrifugal terms, shape (n,) [N m, N]; (N, n) for q and qd
        of shape (N, n)."""
        return self._evaluate("bias_vector", ("q", "qd"), q, qd)

    def coriolis_matrix(self, q: Any, qd: Any) -> np.ndarray:
        """C(q, qd) from the Christoffel symbols of M, with C qd = h; shape (n, n)."""
        return self._call("coriolis_matrix", self._q(q), self._q(qd))

    def gravity_vector(self, q: Any) -> np.ndarray:
        """g(q) = dV_g/dq, shape (n,) [N m, N]; (N, n) for q of shape (N, n)."""
        return self._evaluate("gravity_vector", ("q",), q)

    def elastic_force(self, q: Any) -> np.ndarray:
        """dV_e/dq, shape (n,); equals K q for the lumped cantilever model; (N, n) for q of
        shape (N, n)."""
        return self._evaluate("elastic_force", ("q",), q)

    def stiffness_matrix(self, q: Any = None) -> np.ndarray:
        """K = d^2 V_e / dq^2, shape (n, n) [N/m, N m/rad]; zero rows and columns for joints;
        (N, n, n) for q of shape (N, n). ``q`` matters only for elastic models whose stiffness
        depends on the configuration."""
        return self._evaluate("stiffness_matrix", ("q",), np.zeros(self.n) if q is None else q)

    def damping_matrix(self, q: Any = None) -> np.ndarray:
        """D = sum over elastic links of beta_l K_l (structural, stiffness-proportional
        damping; the generalised force is -D qd), shape (n, n) [N s/m, N m s/rad]; zero
        without damping; (N, n, n) for q of shape (N, n)."""
        return self._evaluate("damping_matrix", ("q",), np.zeros(self.n) if q is None else q)

    def end_effector_position(self, q: Any) -> np.ndarray:
        """p(q) in the base frame, shape (3,) [m]; (N, 3) for q of shape (N, n)."""
        return self._evaluate("end_effector_position", ("q",), q)

    def end_effector_jacobian(self, q: Any) -> np.ndarray:
        """dp/dq, shape (3, n) [m/rad, m/m]; (N, 3, n) for q of shape (N, n)."""
        return self._evaluate("end_effector_jacobian", ("q",), q)

    def station_positions(self, q: Any) -> dict[str, np.ndarray]:
        """World positions [m] of the lumped masses (elastic-link tips, point masses, body
        centres of mass)."""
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
        """qdd from M qdd = tau - h - g - dV_e/dq; ``tau`` are generalised forces (n,) (zero
        when None); (N, n) for q, qd and tau of shape (N, n)."""
        tau = np.zeros(np.shape(q)) if tau is None else tau
        qdd = self._evaluate("forward_dynamics", ("q", "qd", "tau"), q, qd, tau)
        if not math.isfinite(qdd.sum()):  # NaN from a failed pivot (or a non-finite input)
            self._refuse_singular(q)
        return qdd

    def _refuse_singular(self, q: Any) -> None:
        """Raise :class:`SingularMassMatrixError` naming the coordinate with the failed
        pivot when M is singular at ``q`` (n,) or at one row of ``q`` (N, n)."""
        rows = np.asarray(q, dtype=float).reshape(-1, self.n)
        for row in rows[np.isfinite(rows).all(axis=1)]:
            names = singular_coordinates(np.asarray(self.functions["mass_matrix"](row)),
                                         self.coordinates)
            if names:
                raise SingularMassMatrixError(
                    f"forward dynamics of {self.arm.name!r}: the mass matrix is singular "
                    f"(cond(M) > {1 / PIVOT_TOLERANCE:.0e}) at q = {np.round(row, 6).tolist()}: "
                    f"no acceleration for {', '.join(map(repr, names))}", names)

    def operation_counts(self) -> dict[str, int]:
        """CasADi instruction count per function."""
        return {k: int(f.n_instructions()) for k, f in self.functions.items()}

    def __repr__(self) -> str:
        return f"Model({self.arm.name!r}, coordinates={self.coordinates})"


# ---- derive with a cache --------------------------------------------------------------------


#: The most coordinates :func:`derive` takes unless told otherwise. The derivation's time grows
#: about as n^2.5 (a rigid chain of 40 joints: 35 s on 2 cores), so 200 is about half an hour
#: and a URDF of thousands of joints would run for days.
MAX_COORDINATES = 200
#: The environment variable that sets another limit (an integer >= 1).
MAX_COORDINATES_ENV = "MODELGEN_MAX_COORDINATES"


def coordinate_limit(max_coordinates: int | None = None) -> int:
    """The coordinate limit in force: ``max_coordinates`` when given, else
    ``$MODELGEN_MAX_COORDINATES``, else :data:`MAX_COORDINATES`. Raises
    :class:`~modelgen.errors.ModelgenError` for a limit that is not an integer >= 1."""
    import os

    if max_coordinates is None:
        text = os.environ.get(MAX_COORDINATES_ENV, "").strip()
        if not text:
            return MAX_COORDINATES
        try:
            max_coordinates = int(text, 10)
        except ValueError:
            raise ModelgenError(f"{MAX_COORDINATES_ENV}: expected an integer >= 1, got "
                                f"{text[:40]!r}") from None
        where = MAX_COORDINATES_ENV
    else:
        where = "max_coordinates"
    if isinstance(max_coordinates, bool) or not isinstance(max_coordinates, int) \
            or max_coordinates < 1:
        raise ModelgenError(f"{where}: expected an integer >= 1, got {max_coordinates!r}")
    return max_coordinates


def check_coordinate_count(arm: Arm, max_coordinates: int | None = None) -> None:
    """Refuse (:class:`~modelgen.errors.ArmError` naming ``chain``) an arm with more
    coordinates than :func:`coordinate_limit`, before any work."""
    limit = coordinate_limit(max_coordinates)
    n = len(arm.coordinates)
    if n > limit:
        raise ArmError(f"{n} coordinates ({len(arm.joint_names)} joints, "
                       f"{len(arm.deflection_names)} deflections) exceed the limit of {limit} "
                       "that derive takes (the derivation's time grows about as n^2.5: 40 "
                       f"coordinates take about 35 s); to derive it anyway set "
                       f"{MAX_COORDINATES_ENV}={n} or call derive(..., max_coordinates={n})",
                       source=arm.source, field="chain")


def derive(arm: Arm, *, use_cache: bool = True, symbolic_parameters: bool = False,
           max_coordinates: int | None = None) -> Model:
    """Derive the equations of motion of ``arm`` (SymPy and CasADi), using the disk cache.

    An arm of more than ``max_coordinates`` coordinates (default ``$MODELGEN_MAX_COORDINATES``,
    else :data:`MAX_COORDINATES` = 200) is refused with an :class:`~modelgen.errors.ArmError`
    before any work.

    ``symbolic_parameters`` keeps every physical parameter of the SymPy equations as a named
    symbol (``m_link3``, ``l_e_link3``, ``EI_y_link3``, ``J_theta1``, ``g`` ...; see
    :mod:`modelgen.model.parameters`), with the values in :attr:`Model.parameters`; the CasADi
    functions are numeric either way.

    The cache keeps the SymPy program as data (JSON, see :meth:`SymbolicModel.to_data`); the
    CasADi functions are always rebuilt from the description, never read from disk. An
    unusable cache folder is warned about once and the derivation runs in memory. Each
    elastic link is in the field its description names (:mod:`modelgen.model.fields`)."""
    check_coordinate_count(arm, max_coordinates)
    start = time.perf_counter()
    folder = trusted_dir() if use_cache else None
    path = key = None
    with _cyclic_gc_paused():
        if folder is not None:
            key = cache_key(arm, symbolic_parameters=symbolic_parameters)
            path = entry_path(folder, arm, key)
            symbolic = load_entry(path, key,
                                  lambda data: _decode(data, arm, symbolic_parameters))
            if symbolic is not None:
                functions = derive_casadi(arm)
                return Model(arm, symbolic, functions, time.perf_counter() - start,
                             from_cache=True)
        symbolic = derive_symbolic(arm, symbolic_parameters=symbolic_parameters)
        functions = derive_casadi(arm)
    if path is not None and key is not None:
        store_entry(path, key, symbolic.to_data)
    return Model(arm, symbolic, functions, time.perf_counter() - start, from_cache=False)


@contextlib.contextmanager
def _cyclic_gc_paused() -> Iterator[None]:
    """Pause Python's cyclic garbage collector while a derivation builds its expressions (a
    burst of some 10^5 SymPy objects, none of them garbage, which the collector's passes
    would traverse again and again: a third of a cold derivation of 40 coordinates); the
    collector's state before is restored."""
    was_enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was_enabled:
            gc.enable()


def _decode(data: Any, arm: Arm, symbolic_parameters: bool = False) -> SymbolicModel:
    """The symbolic model of a cache entry's data, checked to be in ``arm``'s coordinates
    (and to carry parameters exactly when asked for them)."""
    symbolic = SymbolicModel.from_data(data)
    expected = ({p.name for p in parameterise(arm).parameters} if symbolic_parameters
                else set())
    if not {s.name for s, _ in symbolic.parameters} <= expected:
        raise ValueError("the entry's parameters are not the arm's")
    if ([s.name for s in symbolic.q] != list(arm.coordinates)
            or [s.name for s in symbolic.qd] != [f"{c}_dot" for c in arm.coordinates]):
        raise ValueError("the entry's coordinates are not the arm's")
    return symbolic
