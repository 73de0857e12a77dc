"""The numeric model: the derived equations of motion of one arm, evaluated with NumPy arrays.

:class:`Model` wraps the CasADi functions that :func:`modelgen.model.derive.derive` builds (and
the SymPy program beside them): M, h, g, dV_e/dq, K, D, the end-effector position and Jacobian
and the forward dynamics, at one configuration or a batch, through CasADi's interpreter or,
after :meth:`Model.compile`, compiled C (:mod:`modelgen.model.compiled`). A singular mass
matrix met in the forward dynamics is named (:mod:`modelgen.model.singular`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import casadi as ca
import numpy as np

from ..errors import SingularMassMatrixError
from .arm import Arm
from .elements import MASS_ELEMENTS, ElasticLink
from .singular import PIVOT_TOLERANCE, singular_coordinates
from .symbolic import SymbolicModel, result_shape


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

    def __init__(self, arm: Arm, symbolic: SymbolicModel | Callable[[], SymbolicModel],
                 functions: dict[str, ca.Function], derive_seconds: float, from_cache: bool):
        self.arm = arm
        self._symbolic = symbolic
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
    def symbolic(self) -> SymbolicModel:
        """The equations in SymPy (:class:`~modelgen.model.symbolic.SymbolicModel`); a model
        read from the cache builds them from the entry when first asked for."""
        if not isinstance(self._symbolic, SymbolicModel):
            self._symbolic = self._symbolic()
        return self._symbolic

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

