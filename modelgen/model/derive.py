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
``K = d^2 V_e / dq^2`` the stiffness matrix. :func:`derive` runs both through the disk cache
(:mod:`modelgen.model.cached`) and returns the numeric :class:`~modelgen.model.numeric.Model`.
"""

from __future__ import annotations

import contextlib
import functools
import gc
import logging
import threading
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from typing import TYPE_CHECKING, Any

import casadi as ca

from ..cache import trusted_dir
from ..errors import ArmError, ModelgenError
from .arm import Arm
from .backends import CasadiBackend
from .cached import (
    cache_key,
    entry_path,
    load_entry,
    store_entry,
)
from .fields import check_fields, field_of, strain_energy
from .kinematics import (
    ChainKinematics,
    Dynamics,
    composite_quantities,
    equations_of_motion,
    recursive_quantities,
    walk_chain,
)
from .numeric import Model
from .parameters import exact_numbers, parameterise
from .singular import (
    check_mass_matrix,
    checked_solve,
    refuse_without_inertia,
)
from .symbolic import SymbolicModel

if TYPE_CHECKING:  # pragma: no cover
    from pathlib import Path

    import sympy as sp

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
    import sympy as sp

    from .sympy_backend import SympyBackend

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
    # the forms of M, h and g chosen on the numbers (the expanded sums with symbolic
    # parameters: each entry a sum over the masses it sees, which simplifies)
    none: frozenset[str] = frozenset()
    dyn = equations_of_motion(walked, b, kin,
                              none if symbolic_parameters else recursive_quantities(arm),
                              none if symbolic_parameters else composite_quantities(arm))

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
    import sympy as sp

    terms = expr.args if isinstance(expr, sp.Add) else (expr,)
    wanted = set(qs)
    by_symbol: dict = {}
    for term in terms:
        for s in term.free_symbols & wanted:
            by_symbol.setdefault(s, []).append(term)
    return [sp.Add(*[sp.diff(t, s) for t in by_symbol[s]]) if s in by_symbol else sp.S.Zero
            for s in qs]


def derive_casadi(arm: Arm) -> LazyFunctions:
    """Run the construction on the CasADi backend and wrap the outputs as Functions (the
    Coriolis matrix's on first use: :func:`_coriolis_function`)."""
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
    M = exprs["mass_matrix"]
    return LazyFunctions(functions, {"coriolis_matrix": lambda: _coriolis_function(M, q, qd)})


def _coriolis_function(M: ca.SX, q: ca.SX, qd: ca.SX) -> ca.Function:
    """The Coriolis matrix from Christoffel symbols of ``M`` (automatic differentiation; used
    to check the bias vector, which the walk builds without differentiating):
    ``C_ij = 1/2 sum_k (dM_ij/dq_k + dM_ik/dq_j - dM_jk/dq_i) qd_k = 1/2 (Mdot + A - A^T)_ij``
    with ``Mdot = sum_k dM/dq_k qd_k`` and ``A = d(M qd)/dq`` at fixed ``qd``. Its graph grows
    as n^4 (2.4e6 instructions at 43 coordinates, most of a derivation's CasADi time), so
    :func:`derive_casadi` builds it only when first asked for (:class:`LazyFunctions`)."""
    Mdot = ca.jtimes(M, q, qd)
    A = ca.jacobian(ca.mtimes(M, qd), q)
    C = 0.5 * (Mdot + A - A.T)
    return ca.Function("coriolis_matrix", [q, qd], [C], ["q", "qd"], ["coriolis_matrix"])


class LazyFunctions(Mapping[str, ca.Function]):
    """The numeric functions of a model by name: ``built`` ones, and ``lazy`` ones (name ->
    a function making it) built on first access (under a lock, once). Iterating gives the
    names in order, built first; reading every value (``items()``) builds them all."""

    def __init__(self, built: dict[str, ca.Function],
                 lazy: dict[str, Callable[[], ca.Function]]) -> None:
        self._built = dict(built)
        self._lazy = dict(lazy)
        self._names = (*self._built, *(k for k in self._lazy if k not in self._built))
        self._lock = threading.Lock()

    def __getitem__(self, key: str) -> ca.Function:
        try:
            return self._built[key]
        except KeyError:
            pass
        with self._lock:
            if key not in self._built:
                self._built[key] = self._lazy[key]()  # KeyError for an unknown name
            return self._built[key]

    def __contains__(self, key: object) -> bool:
        return key in self._built or key in self._lazy

    def __iter__(self) -> Iterator[str]:
        return iter(self._names)

    def __len__(self) -> int:
        return len(self._names)


def _sx_matrix(rows: list) -> ca.SX:
    out = ca.SX.zeros(len(rows), len(rows[0]) if rows else 0)
    for i, row in enumerate(rows):
        for j, x in enumerate(row):
            if not (isinstance(x, (int, float)) and x == 0):
                out[i, j] = x
    return out


# ---- derive with a cache --------------------------------------------------------------------


#: The most coordinates :func:`derive` takes unless told otherwise. The derivation's time grows
#: about as n^3 from some 40 coordinates on (a rigid chain of 40 joints: about 2 s, of 80:
#: about 15 s, on 2 cores), so 200 takes minutes and a URDF of thousands of joints would run
#: for days.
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
                       "that derive takes (the derivation's time grows about as n^3: 80 "
                       f"coordinates take about 15 s); to derive it anyway set "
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
            data = load_entry(path, key, lambda data: _checked(data, arm, symbolic_parameters))
            if data is not None:
                functions = derive_casadi(arm)
                return Model(arm, functools.partial(_built, data, arm, symbolic_parameters,
                                                    path, key),
                             functions, time.perf_counter() - start, from_cache=True)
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


def _checked(data: Any, arm: Arm, symbolic_parameters: bool = False) -> Any:
    """A cache entry's data, checked without building it (:meth:`SymbolicModel.check_data`)
    and checked to be in ``arm``'s coordinates (and to carry parameters exactly when asked for
    them); raises ValueError otherwise."""
    SymbolicModel.check_data(data)
    nodes = data["nodes"]
    expected = ({p.name for p in parameterise(arm).parameters} if symbolic_parameters
                else set())
    if not {nodes[s][1] for s, _ in data.get("parameters", [])} <= expected:
        raise ValueError("the entry's parameters are not the arm's")
    if ([nodes[i][1] for i in data["q"]] != list(arm.coordinates)
            or [nodes[i][1] for i in data["qd"]] != [f"{c}_dot" for c in arm.coordinates]):
        raise ValueError("the entry's coordinates are not the arm's")
    return data


def _built(data: Any, arm: Arm, symbolic_parameters: bool, path: Path, key: str
           ) -> SymbolicModel:
    """The symbolic model of a checked cache entry's data (:func:`_checked`), built when a
    model read from the cache is first asked for its equations; an entry that still does not
    build (what only SymPy can tell) is warned about, derived afresh and stored again."""
    try:
        with _cyclic_gc_paused():
            return SymbolicModel.from_data(data)
    except Exception as exc:  # noqa: BLE001 - a broken entry is rebuilt, never fatal
        log.warning("ignoring unreadable cache entry %s (%s); rebuilding", path, str(exc)[:200])
    symbolic = derive_symbolic(arm, symbolic_parameters=symbolic_parameters)
    store_entry(path, key, symbolic.to_data)
    return symbolic


def numeric_model(arm: Arm, *, max_coordinates: int | None = None) -> Model:
    """The numeric :class:`Model` of ``arm`` from the CasADi construction alone (no SymPy
    program: its :attr:`Model.symbolic` is empty), for a tool that evaluates many variants of
    one arm (a fit's parameter steps) and never reads or prints the equations; a fraction of
    :func:`derive`'s time on a cache miss, and nothing written to the cache."""
    check_coordinate_count(arm, max_coordinates)
    start = time.perf_counter()
    with _cyclic_gc_paused():
        functions = derive_casadi(arm)
    empty = SymbolicModel(q=(), qd=(), definitions=(), compact={})
    return Model(arm, empty, functions, time.perf_counter() - start, from_cache=False)
