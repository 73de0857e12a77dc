"""The plant of the closed loop: the integrator of the full nonlinear model against the wall
(see :mod:`modelgen.sim.simulate`), its drives (paper Eq. 11) from :mod:`modelgen.sim.drive`.

The right-hand side (:mod:`modelgen.sim.plant_rhs`) is one CasADi SX expression per (model,
drive structure) whose numbers that vary from run to run are inputs, not constants: the held
command, the servo gains, the wall's stiffness, friction, friction band, normal and offset
(:func:`~modelgen.sim.plant_rhs.plant_parameters`). It is integrated in one of two ways:

compiled (the default where a C compiler exists)
    The right-hand side, its Jacobian by the state (by the chain rule through M^-1) and the
    sensing function are generated to C with CasADi's code generator, followed in the same
    source by a Radau IIA integrator (:mod:`modelgen.native`, :file:`radau_iia.c`: order 5,
    L-stable, one step method, so it needs no restart when the held command jumps at a
    sample instant, the Jacobian and its factorisations kept across steps and samples while
    Newton converges), compiled once per (model, drive structure) into a shared library in
    the cache folder (:mod:`modelgen.compile`: keyed by the SHA-256 of the C, the library's
    own SHA-256 in an authenticated record, checked before it is loaded) and called through
    :mod:`ctypes`, one call per sample. One library serves every wall, gain and period.
interpreted (the fallback)
    The same expression evaluated by CasADi's virtual machine and integrated by ``cvodes``
    (BDF), the Jacobian by automatic differentiation: the path taken where there is no C
    compiler (warned once), with ``compiled=False``, or with ``MODELGEN_PLANT=interpreted`` in
    the environment.

Both integrate the same equations to the same tolerances; the figures of merit of the ADAM
experiments agree to 1e-4 relative (see the tests and ``benchmarks/simulate.py``).
"""

from __future__ import annotations

import logging
import math
import os
import time
import weakref
from collections import OrderedDict
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from ..cache import safe_stem, warn_once
from ..compile import CompileError, compiler
from ..model.numeric import Model
from .drive import Drive, DriveKind
from .plant_library import (
    DEFAULT_ATOL,
    DEFAULT_RTOL,
    INTEGRATOR_STATUS,
    STATISTICS,
    CompiledIntegrator,
    PlantEquations,
    PlantLibrary,
    array_address,
    plant_library,
)
from .plant_rhs import plant_equations, plant_parameters
from .wall import Wall

log = logging.getLogger(__name__)

#: Environment variable choosing the plant's evaluation: ``interpreted`` or ``compiled``
#: (unset: compiled where a C compiler exists).
PLANT_ENV = "MODELGEN_PLANT"
#: The most integrators kept for reuse (one per model, drive structure, grid and tolerances).
MAX_INTEGRATORS = 32


@dataclass(frozen=True)
class PlantFunctions:
    """The plant's functions for one model and drive structure. Interpreted
    (``compiled`` False): CasADi Functions ``dae`` (CasADi's DAE signature ``t, x, z, p, u ->
    ode, alg, quad, zero``; what ``cvodes`` integrates), ``sense`` ``(q, p) -> (position,
    f_n)``, ``rhs`` ``(x, p) -> ode`` and ``jac`` ``(x, p) -> df/dx``. Compiled: ``library``,
    the :class:`PlantLibrary` (its integrator, right-hand side, Jacobian and sensing), and
    ``source_sha``, the SHA-256 of its C source."""

    compiled: bool
    dae: ca.Function | None = None
    sense: ca.Function | None = None
    rhs: ca.Function | None = None
    jac: ca.Function | None = None
    library: PlantLibrary | None = None
    source_sha: str | None = None


_functions: weakref.WeakKeyDictionary[Model, dict[tuple[bool, bool], PlantFunctions]] = \
    weakref.WeakKeyDictionary()
_failures: weakref.WeakKeyDictionary[Model, dict[bool, CompileError]] = \
    weakref.WeakKeyDictionary()
_integrators: OrderedDict[tuple, tuple[ca.Function, ca.Function]] = OrderedDict()


def _interpreted_functions(eq: PlantEquations, name: str) -> PlantFunctions:
    empty = ca.SX(0, 1)
    dae = ca.Function(name, [ca.SX.sym("t"), eq.x, ca.SX.sym("z", 0), eq.p, ca.SX.sym("u", 0)],
                      [eq.ode, empty, empty, empty], ca.dyn_in(), ca.dyn_out())
    sense = ca.Function(f"{name}_sense", [eq.q, eq.p], [eq.position, eq.normal_force],
                        ["q", "p"], ["position", "f_n"])
    rhs = ca.Function(f"{name}_rhs", [eq.x, eq.p], [eq.ode], ["x", "p"], ["ode"])
    jac = ca.Function(f"{name}_jac", [eq.x, eq.p], [eq.jac_x], ["x", "p"], ["jac_ode_x"])
    return PlantFunctions(False, dae=dae, sense=sense, rhs=rhs, jac=jac)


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
        try:
            library, sha = plant_library(model.arm, ideal, name,
                                         f"{safe_stem(model.arm.name)}_{name}",
                                         lambda: plant_equations(model, ideal))
        except CompileError as exc:
            _failures.setdefault(model, {})[ideal] = exc
            raise
        functions = PlantFunctions(True, library=library, source_sha=sha)
    else:
        functions = _interpreted_functions(plant_equations(model, ideal), name)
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

    Compiled, it is the Radau IIA integrator of the plant library (see
    :mod:`modelgen.native`), one C call per sample; it carries its step
    size, Jacobian and factorisations from one sample to the next while each sample starts
    where the last one ended (a run started elsewhere starts afresh: its result does not depend
    on what the plant integrated before). Interpreted, it is CasADi's ``cvodes``.

    Parameters
    ----------
    model : the derived arm.
    wall : the wall, or ``None`` for no contact.
    drive : the joint drives.
    period : the sample period [s] (the integrator advances one sample per call).
    rtol, atol : relative and absolute tolerances (CVODES's; the compiled integrator takes
        ``rtol`` as RADAU5 does, about the global error, its local tolerance being
        ``0.1 rtol^(2/3)``, and ``atol`` as given).
    output_substeps : number of equal sub-intervals per sample at which the state is returned
        (the compiled integrator lands a step exactly on each).
    max_step : an upper bound on the integrator's internal step [s] (None: no bound; for
        step-halving checks).
    max_num_steps : the bound on internal steps per sample (the compiled integrator counts
        rejected steps too).
    compiled : True: the compiled plant (raises :class:`~modelgen.compile.CompileError` where
        it cannot be built); False: the interpreted one; None (default): compiled unless
        ``MODELGEN_PLANT=interpreted`` or no C compiler exists, falling back to interpreted
        (warned once) when the build fails.

    Attributes: ``compiled`` (whether it runs compiled), ``functions`` (its
    :class:`PlantFunctions`), ``parameters`` (:func:`plant_parameters`), ``build_seconds``,
    ``statistics`` (the compiled integrator's counts, see :meth:`step_statistics`).
    """

    def __init__(self, model: Model, wall: Wall | None, drive: Drive, *, period: float,
                 rtol: float = DEFAULT_RTOL, atol: float = DEFAULT_ATOL,
                 output_substeps: int = 1, max_step: float | None = None,
                 max_num_steps: int = 100000, compiled: bool | None = None):
        if not (period > 0 and math.isfinite(period)):
            raise ValueError(f"period must be a positive number, got {period}")
        if output_substeps < 1:
            raise ValueError(f"output_substeps must be >= 1, got {output_substeps}")
        if max_step is not None and not (max_step > 0):
            raise ValueError(f"max_step must be a positive number or None, got {max_step}")
        if not (0 < rtol < 1 and atol > 0 and math.isfinite(atol)):
            raise ValueError(f"rtol must be in (0, 1) and atol positive, got {rtol}, {atol}")
        if int(max_num_steps) < 1:
            raise ValueError(f"max_num_steps must be >= 1, got {max_num_steps}")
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
        self._ideal = drive.kind is DriveKind.IDEAL
        self.functions = self._functions(model, self._ideal, compiled)
        self.compiled = self.functions.compiled
        self.parameters = plant_parameters(model, wall, drive)
        nx = 2 * n - (nj if self._ideal else 0)
        self.statistics = np.zeros(len(STATISTICS))
        self.samples = 0
        if self.functions.library is not None:
            self._build_compiled(self.functions.library, nx, int(max_num_steps))
        else:
            self._build_interpreted(nx, int(max_num_steps))
        self.build_seconds = time.perf_counter() - start
        log.info("built the %s %s plant of %s (%d states) in %.3f s",
                 "compiled" if self.compiled else "interpreted", drive.kind.value,
                 model.arm.name, nx, self.build_seconds)

    def _build_compiled(self, library: PlantLibrary, nx: int, max_num_steps: int) -> None:
        self._integrator = CompiledIntegrator(library, rtol=self.rtol, atol=self.atol,
                                              max_step=self.max_step,
                                              max_num_steps=max_num_steps)
        self.statistics = self._integrator.statistics
        self._x0 = np.zeros(nx)
        self._p = self.parameters.copy()
        self._u = self._p[:self.nj]
        self._xf = np.zeros((self.output_substeps, nx))
        self._sense_q, self._sense_p, self._sense_fn = np.zeros(self.n), np.zeros(3), np.zeros(1)
        # the per-sample calls with their addresses bound once
        mem, p = array_address(self._integrator.memory), array_address(self._p)
        advance, sense = library.advance, library.sense_rows
        x0, xf = array_address(self._x0), array_address(self._xf)
        stats = array_address(self.statistics)
        period, substeps = self.period, self.output_substeps
        self._advance = lambda: advance(mem, x0, p, period, substeps, xf, stats)
        q, pos = array_address(self._sense_q), array_address(self._sense_p)
        fn = array_address(self._sense_fn)
        self._sense_one = lambda: sense(mem, q, 1, p, pos, fn)

    def _build_interpreted(self, nx: int, max_num_steps: int) -> None:
        grid = tuple(self.period * (k + 1) / self.output_substeps
                     for k in range(self.output_substeps))
        opts: dict[str, Any] = {"abstol": self.atol, "reltol": self.rtol,
                                "max_num_steps": max_num_steps}
        if self.max_step is not None:
            opts["max_step_size"] = float(self.max_step)
        assert self.functions.dae is not None and self.functions.sense is not None
        integrator = _integrator(self.functions.dae, grid, opts)
        step = _Buffer(integrator)
        self._x0 = step.inputs[integrator.index_in("x0")]
        step.inputs[integrator.index_in("p")][:] = self.parameters
        self._u = step.inputs[integrator.index_in("p")][:self.nj]
        self._xf = step.outputs[integrator.index_out("xf")].reshape(self.output_substeps, nx)
        self._advance = step
        buffer = _Buffer(self.functions.sense)
        buffer.inputs[1][:] = self.parameters
        self._sense_q = buffer.inputs[0]
        self._sense_p, self._sense_fn = buffer.outputs
        self._sense_one = buffer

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
        status = self._sense_one()
        if self.compiled and status:
            raise RuntimeError(f"sensing failed: {INTEGRATOR_STATUS.get(status, status)}")
        return self._sense_p.copy(), float(self._sense_fn[0])

    def sense_many(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`sense` over rows: ``q`` (K, n) gives positions (K, 3) [m] and f_n (K,) [N]."""
        q = np.ascontiguousarray(np.asarray(q, dtype=float).reshape(-1, self.n))
        positions, forces = np.empty((len(q), 3)), np.empty(len(q))
        if self.compiled:
            self._integrator.call_entry("sense_rows", q, len(q), self._p, positions, forces)
            return positions, forces
        for i, row in enumerate(q):
            self._sense_q[:] = row
            self._sense_one()
            positions[i] = self._sense_p
            forces[i] = self._sense_fn[0]
        return positions, forces

    def rhs(self, x: Any, u: Any) -> np.ndarray:
        """The plant's dx/dt (nx,) at the state ``x`` (``[q; qd]``, or ``[q; e_dot]`` for the
        ideal drive) with the command ``u`` (n_joints,)."""
        x, params = self._state_and_parameters(x, u)
        if self.compiled:
            out = np.empty(x.size)
            self._integrator.call_entry("rhs_at", x, params, out)
            return out
        assert self.functions.rhs is not None
        return np.asarray(self.functions.rhs(x, params), dtype=float).reshape(-1)

    def rhs_jacobian(self, x: Any, u: Any) -> np.ndarray:
        """d(dx/dt)/dx (nx, nx) at the state ``x`` with the command ``u`` (see :meth:`rhs`):
        the Jacobian the compiled integrator's Newton iterations use."""
        x, params = self._state_and_parameters(x, u)
        if self.compiled:
            out = np.empty(x.size * x.size)
            self._integrator.call_entry("jacobian_at", x, params, out)
            return out.reshape(x.size, x.size).T.copy()  # generated column-major
        assert self.functions.jac is not None
        return np.asarray(self.functions.jac(x, params), dtype=float)

    def _state_and_parameters(self, x: Any, u: Any) -> tuple[np.ndarray, np.ndarray]:
        x = np.array(x, dtype=float).reshape(-1)
        if x.size != self._x0.size:
            raise ValueError(f"the plant's state has {self._x0.size} entries, got {x.size}")
        params = self.parameters.copy()
        params[:self.nj] = np.asarray(u, dtype=float).reshape(self.nj)
        return x, params

    def acceleration(self, q: Any, qd: Any, u: Any) -> np.ndarray:
        """The plant's qdd (n,) at ``q``, ``qd`` with the command ``u`` (n_joints,): the full
        forward dynamics, or for the ideal drive ``[0; e_dd]`` (joint accelerations zero)."""
        q = np.asarray(q, dtype=float).reshape(-1)
        qd = np.asarray(qd, dtype=float).reshape(-1)
        u = np.asarray(u, dtype=float).reshape(-1)
        if self._ideal:
            qd = np.concatenate([u, qd[self.nj:]])
        xdot = self.rhs(self._pack(q, qd), u)
        if self._ideal:
            return np.concatenate([np.zeros(self.nj), xdot[self.n:]])
        return xdot[self.n:]

    def _pack(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        if self._ideal:
            return np.concatenate([q, qd[self.nj:]])
        return np.concatenate([q, qd])

    def advance(self, q: np.ndarray, qd: np.ndarray, u: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray]:
        """Integrate one period with the command ``u`` (n_joints,) held.

        Returns the states at the output grid points, ``q`` and ``qd`` of shape
        (output_substeps, n) (new arrays); the last row is the state at the end of the period.
        Raises ``RuntimeError`` ("the integrator failed ...") when the integrator gives up.
        """
        n, nj = self.n, self.nj
        self._u[:] = u
        self._x0[:n] = q
        self._x0[n:] = qd[nj:] if self._ideal else qd
        if self.compiled:
            status = self._advance()
            if status:
                raise RuntimeError("the integrator failed: "
                                   f"{INTEGRATOR_STATUS.get(status, status)}")
        else:
            try:
                self._advance()
            except RuntimeError as exc:
                raise RuntimeError(f"the integrator failed ({exc})") from None
        self.samples += 1
        xs = self._xf
        qs = xs[:, :n].copy()
        if self._ideal:
            qds = np.empty((len(xs), n))
            qds[:, :nj] = u
            qds[:, nj:] = xs[:, n:]
        else:
            qds = xs[:, n:].copy()
        return qs, qds

    def step_statistics(self) -> dict[str, float]:
        """The compiled integrator's counts since the plant was built (:data:`STATISTICS`:
        step attempts, accepted and rejected steps, right-hand-side evaluations, Jacobians,
        factorisations (each a real and a complex LU), Newton iterations) and ``samples``,
        the calls of :meth:`advance`; only ``samples`` for the interpreted plant."""
        counts = {"samples": float(self.samples)}
        if self.compiled:
            counts.update(zip(STATISTICS, (float(v) for v in self.statistics), strict=True))
        return counts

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


__all__ = ["PLANT_ENV", "Plant", "PlantFunctions", "plant_functions", "use_compiled"]
