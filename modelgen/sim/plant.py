"""The plant of the closed loop: the joint drives (paper Eq. 11) and the CVODES integrator of
the full nonlinear model against the wall (see :mod:`modelgen.sim.simulate`).

The right-hand side is one CasADi SX expression per (model, drive structure) whose numbers
that vary from run to run are inputs, not constants: the held command, the servo gains, the
wall's stiffness, friction, friction band, normal and offset (:func:`plant_parameters`). It is
evaluated in one of two ways:

compiled (the default where a C compiler exists)
    The right-hand side, its Jacobian (by the state: what CVODES's Newton iterations need; and
    by the parameters) and the sensing function are generated to C with CasADi's code generator,
    compiled once per (model, drive structure) into a shared library in the cache folder
    (:mod:`modelgen.compile`: keyed by the SHA-256 of the C, the library's own SHA-256 recorded
    and checked before it is loaded), loaded with :func:`casadi.external` and handed to
    ``cvodes``. One library serves every wall, gain and period.
interpreted (the fallback)
    The same expression evaluated by CasADi's virtual machine, the Jacobian by automatic
    differentiation: the path taken where there is no C compiler (warned once), with
    ``compiled=False``, or with ``MODELGEN_PLANT=interpreted`` in the environment.

Both paths integrate the same equations with the same tolerances; their results agree to the
integrator's tolerance.
"""

from __future__ import annotations

import enum
import hashlib
import logging
import math
import os
import time
import weakref
from collections import OrderedDict
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from ..cache import safe_stem, warn_once
from ..compile import CompileError, compile_library, compiler, load_library
from ..model.derive import Model
from .wall import WALL_PARAMETERS, Wall, contact_terms, wall_parameters

log = logging.getLogger(__name__)

#: Default relative and absolute tolerances of the integrator (halving them changes the
#: figures of merit of the ADAM experiments by far less than 1 %; see the tests).
DEFAULT_RTOL = 1e-7
DEFAULT_ATOL = 1e-10
#: Environment variable choosing the plant's evaluation: ``interpreted`` or ``compiled``
#: (unset: compiled where a C compiler exists).
PLANT_ENV = "MODELGEN_PLANT"
#: Compiler flags of the plant library (``-O1``: most of ``-O2``'s speed here for about half
#: its compile time on the generated code).
PLANT_FLAGS = ("-O1",)
#: Above this much generated C [bytes] the plant is built without optimisation (``-O0``): gcc's
#: optimiser grows much faster than the source (the Panda with two elastic links, 2.9 MB: 52 s
#: at -O1, 4 s at -O0), while the unoptimised plant runs only about 15 % slower (ADAM).
PLANT_OPTIMISE_MAX_BYTES = 1_000_000


def plant_flags(source: str) -> tuple[str, ...]:
    """The compiler flags for a plant's generated C ``source`` (see
    :data:`PLANT_OPTIMISE_MAX_BYTES`)."""
    return PLANT_FLAGS if len(source) <= PLANT_OPTIMISE_MAX_BYTES else ("-O0",)
#: The most integrators kept for reuse (one per model, drive structure, grid and tolerances).
MAX_INTEGRATORS = 32


class DriveKind(enum.Enum):
    """How the joint torques arise from the velocity command."""

    VELOCITY_SERVO = "velocity_servo"
    IDEAL = "ideal"
    FREE = "free"


@dataclass(frozen=True)
class Drive:
    """The joint drives.

    ``gains`` are the velocity-feedback gains Lambda [N m s/rad] of paper Eq. 11, one per joint,
    as ``(joint name, gain)`` pairs; used by :attr:`DriveKind.VELOCITY_SERVO` only. Build one
    with :meth:`velocity_servo`, :meth:`ideal` or :meth:`free`.
    """

    kind: DriveKind = DriveKind.VELOCITY_SERVO
    gains: tuple[tuple[str, float], ...] = ()

    @classmethod
    def velocity_servo(cls, gains: Mapping[str, float]) -> Drive:
        """tau = Lambda (theta_dot_com - theta_dot), Lambda = diag(gains) [N m s/rad]."""
        pairs = tuple((str(k), float(v)) for k, v in gains.items())
        for name, value in pairs:
            if not math.isfinite(value) or value < 0:
                raise ValueError(f"servo gain of {name} must be a non-negative number, "
                                 f"got {value}")
        return cls(DriveKind.VELOCITY_SERVO, pairs)

    @classmethod
    def ideal(cls) -> Drive:
        """theta_dot = theta_dot_com exactly."""
        return cls(DriveKind.IDEAL)

    @classmethod
    def free(cls) -> Drive:
        """No joint torque at all (for energy checks)."""
        return cls(DriveKind.FREE)

    def gain_vector(self, model: Model) -> np.ndarray:
        """Lambda as a vector over ``model.joint_names``, shape (n_joints,) [N m s/rad]."""
        if self.kind is not DriveKind.VELOCITY_SERVO:
            return np.zeros(model.n_joints)
        given = dict(self.gains)
        missing = [j for j in model.joint_names if j not in given]
        extra = [j for j in given if j not in model.joint_names]
        if missing or extra:
            raise ValueError(f"servo gains must name exactly the joints {model.joint_names}; "
                             f"missing {missing}, unknown {extra}")
        return np.array([given[j] for j in model.joint_names])


def joint_torques(model: Model, drive: Drive, qd: Any, theta_dot_com: Any) -> np.ndarray:
    """Drive torques, shape (n_joints,) [N m]: Lambda (theta_dot_com - theta_dot) (Eq. 11)."""
    qd = np.asarray(qd, dtype=float).reshape(-1)
    return drive.gain_vector(model) * (np.asarray(theta_dot_com, dtype=float)
                                       - qd[:model.n_joints])


# ---- the parametric right-hand side ------------------------------------------------------------


def plant_parameters(model: Model, wall: Wall | None, drive: Drive) -> np.ndarray:
    """The plant's parameter vector, shape (2 n_joints + 7,): ``[u (n_j), Lambda (n_j)
    [N m s/rad], the wall's numbers (7, see :data:`~modelgen.sim.wall.WALL_PARAMETERS`)]``, the
    command ``u`` [rad/s] left zero (it is set every sample)."""
    nj = model.n_joints
    return np.concatenate([np.zeros(nj), drive.gain_vector(model), wall_parameters(wall)])


@dataclass(frozen=True)
class PlantEquations:
    """The plant's SX expressions for one model and drive structure.

    ``x`` the state (``[q; qd]``, or ``[theta; e; e_dot]`` for the ideal drive), ``p`` the
    parameters (:func:`plant_parameters`), ``ode`` dx/dt, ``jac_x`` its Jacobian with respect
    to ``x`` and ``jac_p`` with respect to ``p`` (by the chain rule through M^-1, not by
    differentiating a symbolic factorisation), ``q`` the coordinates, ``position`` the
    end-effector position (3,) and ``normal_force`` f_n, both functions of ``q`` and ``p``.
    """

    x: ca.SX
    p: ca.SX
    ode: ca.SX
    jac_x: ca.SX
    jac_p: ca.SX
    q: ca.SX
    position: ca.SX
    normal_force: ca.SX


def plant_equations(model: Model, ideal: bool) -> PlantEquations:
    """The SX right-hand side of the plant (paper Eqs. 2-3 with Eq. 11 and Eq. 25)::

        M qdd = tau + J_ee^T (F + F_f) - h - g - dV_e/dq - D qd

    ``D`` is the model's damping matrix where it has one (zero otherwise); for the ideal drive
    only the deflection rows are integrated, the joint rates being the command."""
    f = model.functions
    n, nj = model.n, model.n_joints
    u = ca.SX.sym("u", nj)
    lam = ca.SX.sym("Lambda", nj)
    wall_p = ca.SX.sym("wall", len(WALL_PARAMETERS))
    p = ca.vertcat(u, lam, wall_p)
    if ideal:
        theta, e, ed = ca.SX.sym("theta", nj), ca.SX.sym("e", n - nj), ca.SX.sym("ed", n - nj)
        q, qd, x = ca.vertcat(theta, e), ca.vertcat(u, ed), ca.vertcat(theta, e, ed)
    else:
        q, qd = ca.SX.sym("q", n), ca.SX.sym("qd", n)
        x = ca.vertcat(q, qd)
    M = f["mass_matrix"](q)
    position = f["end_effector_position"](q)
    J = f["end_effector_jacobian"](q)
    force, normal_force = contact_terms(position, ca.mtimes(J, qd), wall_p)
    # the generalised force sum (everything but M qdd)
    rhs = ca.mtimes(J.T, force) - f["bias_vector"](q, qd) - f["gravity_vector"](q) \
        - f["elastic_force"](q)
    damping = f.get("damping_matrix")
    if damping is not None:
        D = damping(q)
        if not D.is_zero():
            rhs = rhs - ca.mtimes(D, qd)
    if ideal:
        rows = slice(nj, n)
        M_e, r_e = M[rows, rows], rhs[rows]
        edd = _spd_solve(M_e, r_e)
        ode = ca.vertcat(u, ed, edd)
        # d edd/dy = M_ee^-1 (dr_e/dy - d(M_ee a)/dy |a=edd)
        nx, npar = x.numel(), p.numel()
        if n > nj:
            a = ca.SX.sym("a", n - nj)
            lhs = ca.mtimes(M_e, a)
            dx = ca.substitute(ca.jacobian(r_e, x) - ca.jacobian(lhs, x), a, edd)
            dp = ca.substitute(ca.jacobian(r_e, p) - ca.jacobian(lhs, p), a, edd)
            sol = _spd_solve(M_e, ca.horzcat(dx, dp))
        else:  # a rigid arm: nothing but the joints, which follow the command
            sol = ca.SX(0, nx + npar)
        jac_x = ca.vertcat(ca.SX.zeros(nj, nx), ca.horzcat(ca.SX.zeros(n - nj, n),
                                                          ca.SX.eye(n - nj)), sol[:, :nx])
        jac_p = ca.vertcat(ca.horzcat(ca.SX.eye(nj), ca.SX.zeros(nj, npar - nj)),
                           ca.SX.zeros(n - nj, npar), sol[:, nx:])
    else:
        tau = ca.vertcat(lam * (u - qd[:nj]), ca.SX.zeros(n - nj))
        r = tau + rhs
        qdd = _spd_solve(M, r)
        ode = ca.vertcat(qd, qdd)
        a = ca.SX.sym("a", n)
        lhs = ca.mtimes(M, a)
        dx = ca.substitute(ca.jacobian(r, x) - ca.jacobian(lhs, x), a, qdd)
        sol = _spd_solve(M, ca.horzcat(dx, ca.jacobian(r, p)))
        jac_x = ca.vertcat(ca.horzcat(ca.SX.zeros(n, n), ca.SX.eye(n)), sol[:, :2 * n])
        jac_p = ca.vertcat(ca.SX.zeros(n, p.numel()), sol[:, 2 * n:])
    return PlantEquations(x, p, ode, jac_x, jac_p, q, position, normal_force)


def _spd_solve(M: ca.SX, B: ca.SX) -> ca.SX:
    """``M^-1 B`` for a symmetric positive definite ``M`` (n, n) and ``B`` (n, k), by an
    ``L D L^T`` factorisation written out in SX (a few hundred operations for n = 7, against
    over a thousand for CasADi's general symbolic QR)."""
    n = M.shape[0]
    L: list[list[Any]] = [[None] * n for _ in range(n)]
    d: list[Any] = []
    inv_d: list[Any] = []
    for j in range(n):
        dj = M[j, j]
        for k in range(j):
            dj = dj - L[j][k] * L[j][k] * d[k]
        d.append(dj)
        inv_d.append(1 / dj)
        for i in range(j + 1, n):
            lij = M[i, j]
            for k in range(j):
                lij = lij - L[i][k] * L[j][k] * d[k]
            L[i][j] = lij * inv_d[j]
    y: list[Any] = []
    for i in range(n):  # L y = B
        row = B[i, :]
        for k in range(i):
            row = row - L[i][k] * y[k]
        y.append(row)
    x: list[Any] = [None] * n
    for i in reversed(range(n)):  # D L^T x = y
        row = y[i] * inv_d[i]
        for k in range(i + 1, n):
            row = row - L[k][i] * x[k]
        x[i] = row
    return ca.vertcat(*x)


# ---- the compiled functions ----------------------------------------------------------------


@dataclass(frozen=True)
class PlantFunctions:
    """The plant's functions for one model and drive structure: ``dae`` (CasADi's DAE
    signature ``t, x, z, p, u -> ode, alg, quad, zero``; what ``cvodes`` integrates),
    ``sense`` ``(q, p) -> (position, f_n)`` and ``rhs`` ``(x, p) -> ode``; ``compiled`` tells
    whether they run as compiled C."""

    dae: ca.Function
    sense: ca.Function
    rhs: ca.Function
    compiled: bool
    source_sha: str | None = None


_functions: weakref.WeakKeyDictionary[Model, dict[tuple[bool, bool], PlantFunctions]] = \
    weakref.WeakKeyDictionary()
_failures: weakref.WeakKeyDictionary[Model, dict[bool, CompileError]] = \
    weakref.WeakKeyDictionary()
_integrators: OrderedDict[tuple, tuple[ca.Function, ca.Function]] = OrderedDict()


def plant_source(model: Model, ideal: bool, name: str) -> str:
    """The C source of the plant library: ``<name>`` (the DAE right-hand side),
    ``jac_<name>`` (its Jacobian, CasADi's naming convention for an external function's
    derivative), ``<name>_sense`` and ``<name>_rhs``."""
    eq = plant_equations(model, ideal)
    dae, sense, rhs = _symbolic_functions(eq, name, cse=True)
    reference = dae.jacobian()  # the signature and sparsity CasADi expects of jac_<name>
    inputs = [ca.SX.sym("t"), eq.x, ca.SX.sym("z", 0), eq.p, ca.SX.sym("u", 0),
              *(ca.SX.sym(reference.name_in(i), reference.sparsity_in(i))
                for i in range(5, reference.n_in()))]
    exact = {"jac_ode_x": eq.jac_x, "jac_ode_p": eq.jac_p}
    outputs = []
    for i in range(reference.n_out()):
        block, sparsity = reference.name_out(i), reference.sparsity_out(i)
        # derivatives of the empty outputs, or by t, z, u, are empty or zero
        outputs.append(ca.project(exact[block], sparsity) if block in exact
                       else ca.SX(sparsity))
    jac = ca.Function(f"jac_{name}", inputs, outputs, reference.name_in(),
                      reference.name_out(), {"cse": True})
    generator = ca.CodeGenerator(f"{name}.c", {"with_header": False})
    for function in (dae, jac, sense, rhs):
        generator.add(function)
    return generator.dump()


def _symbolic_functions(eq: PlantEquations, name: str, cse: bool = False
                        ) -> tuple[ca.Function, ca.Function, ca.Function]:
    """The DAE, sensing and right-hand-side Functions of ``eq`` (``cse``: merge common
    subexpressions, for generated code)."""
    empty = ca.SX(0, 1)
    opts = {"cse": cse}
    dae = ca.Function(name, [ca.SX.sym("t"), eq.x, ca.SX.sym("z", 0), eq.p, ca.SX.sym("u", 0)],
                      [eq.ode, empty, empty, empty], ca.dyn_in(), ca.dyn_out(), opts)
    sense = ca.Function(f"{name}_sense", [eq.q, eq.p], [eq.position, eq.normal_force],
                        ["q", "p"], ["position", "f_n"], opts)
    rhs = ca.Function(f"{name}_rhs", [eq.x, eq.p], [eq.ode], ["x", "p"], ["ode"], opts)
    return dae, sense, rhs


def plant_functions(model: Model, ideal: bool, compiled: bool) -> PlantFunctions:
    """The plant's functions (see :class:`PlantFunctions`), built once per model, drive
    structure and evaluation and kept while the model lives. ``compiled`` asks for the
    compiled library; raises :class:`~modelgen.compile.CompileError` where it cannot be
    built or loaded."""
    memo = _functions.setdefault(model, {})
    key = (ideal, compiled)
    if key in memo:
        return memo[key]
    failed = _failures.get(model, {}).get(ideal)
    if compiled and failed is not None:  # not rebuilt for every plant of a failed model
        raise failed
    name = "modelgen_plant_ideal" if ideal else "modelgen_plant"
    if compiled:
        source = plant_source(model, ideal, name)
        library_name = f"{safe_stem(model.arm.name)}_{name}"

        def load(path: Any) -> tuple[ca.Function, ...]:
            return tuple(ca.external(fn, str(path)) for fn in (name, f"{name}_sense",
                                                               f"{name}_rhs"))

        try:
            dae, sense, rhs = load_library(
                lambda rebuild: compile_library(source, library_name,
                                                flags=plant_flags(source), rebuild=rebuild),
                load)
        except CompileError as exc:
            _failures.setdefault(model, {})[ideal] = exc
            raise
        functions = PlantFunctions(dae, sense, rhs, True,
                                   hashlib.sha256(source.encode()).hexdigest())
    else:
        functions = PlantFunctions(*_symbolic_functions(plant_equations(model, ideal), name),
                                   False)
    memo[key] = functions
    return functions


def use_compiled(compiled: bool | None) -> bool:
    """Whether a plant built with ``compiled`` runs compiled: the argument when given, else
    :data:`PLANT_ENV` (``interpreted`` or ``compiled``), else whether a C compiler exists."""
    if compiled is not None:
        return bool(compiled)
    choice = os.environ.get(PLANT_ENV, "").strip().lower()
    if choice in ("interpreted", "compiled"):
        return choice == "compiled"
    if choice:
        warn_once(f"{PLANT_ENV}={choice[:40]!r} is neither 'interpreted' nor 'compiled'; "
                  "ignored")
    if compiler() is None:
        warn_once("no C compiler (cc or gcc) on PATH: the plant runs interpreted (slower)")
        return False
    return True


class _Buffer:
    """A CasADi Function evaluated on preallocated NumPy arrays (no conversions per call):
    ``inputs[i]`` and ``outputs[i]`` hold the nonzeros of input/output ``i``."""

    def __init__(self, function: ca.Function):
        self.function = function
        self.inputs = [np.zeros(function.nnz_in(i)) for i in range(function.n_in())]
        self.outputs = [np.zeros(function.nnz_out(i)) for i in range(function.n_out())]
        self._buffer, self._evaluate = function.buffer()
        for i, a in enumerate(self.inputs):
            self._buffer.set_arg(i, memoryview(a))
        for i, a in enumerate(self.outputs):
            self._buffer.set_res(i, memoryview(a))

    def __call__(self) -> None:
        self._evaluate()
        status = self._buffer.ret()
        if status != 0:
            raise RuntimeError(f"{self.function.name()} returned status {status}")


class Plant:
    """The integrator of one (model, wall, drive, period, tolerances): build once, step often.

    Parameters
    ----------
    model : the derived arm.
    wall : the wall, or ``None`` for no contact.
    drive : the joint drives.
    period : the sample period [s] (the integrator advances one sample per call).
    rtol, atol : CVODES relative and absolute tolerances.
    output_substeps : number of equal sub-intervals per sample at which the state is returned.
    max_step : an upper bound on the integrator's internal step [s] (None: no bound; for
        step-halving checks).
    max_num_steps : CVODES's bound on internal steps per sample.
    compiled : True: the compiled right-hand side (raises
        :class:`~modelgen.compile.CompileError` where it cannot be built); False: the
        interpreted one; None (default): compiled unless ``MODELGEN_PLANT=interpreted`` or no
        C compiler exists, falling back to interpreted (warned once) when the build fails.

    Attributes: ``compiled`` (whether it runs compiled), ``functions`` (its
    :class:`PlantFunctions`), ``parameters`` (:func:`plant_parameters`), ``build_seconds``.
    """

    def __init__(self, model: Model, wall: Wall | None, drive: Drive, *, period: float,
                 rtol: float = DEFAULT_RTOL, atol: float = DEFAULT_ATOL,
                 output_substeps: int = 1, max_step: float | None = None,
                 max_num_steps: int = 100000, compiled: bool | None = None):
        if not (period > 0 and math.isfinite(period)):
            raise ValueError(f"period must be a positive number, got {period}")
        if output_substeps < 1:
            raise ValueError(f"output_substeps must be >= 1, got {output_substeps}")
        nj = model.n_joints
        if tuple(model.coordinates[:nj]) != tuple(model.joint_names):
            raise ValueError("the model's coordinates must list the joints first")
        start = time.perf_counter()
        self.model, self.wall, self.drive = model, wall, drive
        self.period, self.rtol, self.atol = float(period), float(rtol), float(atol)
        self.output_substeps = int(output_substeps)
        self.max_step = max_step
        self.gains = drive.gain_vector(model)
        n = model.n
        self.n, self.nj, self.ne = n, nj, n - nj
        ideal = drive.kind is DriveKind.IDEAL
        self.functions = self._functions(model, ideal, compiled)
        self.compiled = self.functions.compiled
        self.parameters = plant_parameters(model, wall, drive)
        grid = tuple(self.period * (k + 1) / self.output_substeps
                     for k in range(self.output_substeps))
        opts: dict[str, Any] = {"abstol": self.atol, "reltol": self.rtol,
                                "max_num_steps": int(max_num_steps)}
        if max_step is not None:
            opts["max_step_size"] = float(max_step)
        self._integrator = _integrator(self.functions.dae, grid, opts)
        self._step = _Buffer(self._integrator)
        self._x0 = self._step.inputs[self._integrator.index_in("x0")]
        self._step.inputs[self._integrator.index_in("p")][:] = self.parameters
        self._u = self._step.inputs[self._integrator.index_in("p")][:nj]
        nx = self._x0.size
        self._xf = self._step.outputs[self._integrator.index_out("xf")].reshape(
            self.output_substeps, nx)
        self._sense = _Buffer(self.functions.sense)
        self._sense.inputs[1][:] = self.parameters
        self._sense_q = self._sense.inputs[0]
        self._sense_p, self._sense_fn = self._sense.outputs
        self.build_seconds = time.perf_counter() - start
        log.info("built the %s %s plant of %s (%d states) in %.3f s",
                 "compiled" if self.compiled else "interpreted", drive.kind.value,
                 model.arm.name, nx, self.build_seconds)

    @staticmethod
    def _functions(model: Model, ideal: bool, compiled: bool | None) -> PlantFunctions:
        if not use_compiled(compiled):
            return plant_functions(model, ideal, False)
        try:
            return plant_functions(model, ideal, True)
        except CompileError as exc:
            if compiled:
                raise
            warn_once(f"the compiled plant of {model.arm.name} is not available "
                      f"({str(exc)[:300]}); the plant runs interpreted (slower)")
            return plant_functions(model, ideal, False)

    def sense(self, q: np.ndarray) -> tuple[np.ndarray, float]:
        """End-effector position p (3,) [m] and normal contact force f_n [N] at ``q``."""
        self._sense_q[:] = q
        self._sense()
        return self._sense_p.copy(), float(self._sense_fn[0])

    def sense_many(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`sense` over rows: ``q`` (K, n) gives positions (K, 3) [m] and f_n (K,) [N]."""
        q = np.asarray(q, dtype=float).reshape(-1, self.n)
        positions, forces = np.empty((len(q), 3)), np.empty(len(q))
        for i, row in enumerate(q):
            self._sense_q[:] = row
            self._sense()
            positions[i] = self._sense_p
            forces[i] = self._sense_fn[0]
        return positions, forces

    def acceleration(self, q: Any, qd: Any, u: Any) -> np.ndarray:
        """The plant's qdd (n,) at ``q``, ``qd`` with the command ``u`` (n_joints,): the full
        forward dynamics, or for the ideal drive ``[0; e_dd]`` (joint accelerations zero)."""
        q = np.asarray(q, dtype=float).reshape(-1)
        qd = np.asarray(qd, dtype=float).reshape(-1)
        u = np.asarray(u, dtype=float).reshape(-1)
        if self.drive.kind is DriveKind.IDEAL:
            qd = np.concatenate([u, qd[self.nj:]])
        params = self.parameters.copy()
        params[:self.nj] = u
        xdot = np.asarray(self.functions.rhs(self._pack(q, qd), params),
                          dtype=float).reshape(-1)
        if self.drive.kind is DriveKind.IDEAL:
            return np.concatenate([np.zeros(self.nj), xdot[self.n:]])
        return xdot[self.n:]

    def _pack(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        if self.drive.kind is DriveKind.IDEAL:
            return np.concatenate([q, qd[self.nj:]])
        return np.concatenate([q, qd])

    def advance(self, q: np.ndarray, qd: np.ndarray, u: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray]:
        """Integrate one period with the command ``u`` (n_joints,) held.

        Returns the states at the output grid points, ``q`` and ``qd`` of shape
        (output_substeps, n) (new arrays); the last row is the state at the end of the period.
        """
        n, nj = self.n, self.nj
        self._u[:] = u
        if self.drive.kind is DriveKind.IDEAL:
            self._x0[:n] = q
            self._x0[n:] = qd[nj:]
        else:
            self._x0[:n] = q
            self._x0[n:] = qd
        try:
            self._step()
        except RuntimeError as exc:
            raise RuntimeError(f"the integrator failed ({exc})") from None
        xs = self._xf
        qs = xs[:, :n].copy()
        if self.drive.kind is DriveKind.IDEAL:
            qds = np.empty((len(xs), n))
            qds[:, :nj] = u
            qds[:, nj:] = xs[:, n:]
        else:
            qds = xs[:, n:].copy()
        return qs, qds

    def command_jump(self, q: np.ndarray, qd: np.ndarray, u: np.ndarray) -> np.ndarray:
        """The ideal servo's velocity jump at a sample instant: joints to ``u``, deflection
        rates by ``-M_ee^{-1} M_etheta (u - theta_dot)``; returns the new ``qd`` (n,)."""
        nj = self.nj
        out = qd.copy()
        out[:nj] = u
        if self.ne:
            M = np.reshape(self.model.mass_matrix(q), (self.n, self.n))
            out[nj:] = qd[nj:] - np.linalg.solve(M[nj:, nj:], M[nj:, :nj] @ (u - qd[:nj]))
        return out


def _integrator(dae: ca.Function, grid: tuple[float, ...], opts: dict[str, Any]) -> ca.Function:
    """The ``cvodes`` integrator of ``dae`` over ``grid`` with ``opts``, reused while the same
    function, grid and options come again (each plant evaluates it on its own buffers)."""
    key = (id(dae), grid, tuple(sorted(opts.items())))
    found = _integrators.get(key)
    if found is not None and found[0] is dae:
        _integrators.move_to_end(key)
        return found[1]
    integrator = ca.integrator("plant", "cvodes", dae, 0.0, list(grid), opts)
    _integrators[key] = (dae, integrator)
    while len(_integrators) > MAX_INTEGRATORS:
        _integrators.popitem(last=False)
    return integrator


__all__ = ["DEFAULT_ATOL", "DEFAULT_RTOL", "PLANT_ENV", "Drive", "DriveKind", "Plant",
           "PlantEquations", "PlantFunctions", "joint_torques", "plant_equations",
           "plant_functions", "plant_parameters", "plant_source", "use_compiled"]
