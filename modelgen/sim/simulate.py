"""Closed-loop simulation of a flexible arm against a compliant wall.

The plant is the full nonlinear model of :mod:`modelgen.model.derive` (paper Eqs. 2-3, nothing
dropped)::

    M(q) qdd + h(q, qd) + g(q) + dV_e/dq = L tau + tau_gen,     tau_gen = J_ee^T (F + F_f)

with ``q = [theta; e]`` (joints, then deflections), ``L = [I; 0]`` (only joints are driven) and
``J_ee`` the 3 x n end-effector Jacobian over joints *and* deflections.

Wall (:class:`Wall`)
    A plane ``n . p = offset`` with the arm on the side ``n . p < offset``. The penetration is
    ``delta = n . p - offset``; the contact force is a unilateral penalty spring
    ``F = -k_e max(delta, 0) n`` (``f_n = k_e max(delta, 0) >= 0``), with Coulomb friction in
    the paper's linear band (Sec. 5.3): ``F_f = -mu f_n v_t / max(|v_t|, band)``, ``v_t`` the
    end-effector velocity tangential to the wall. The spring stores ``0.5 k_e max(delta, 0)^2``
    and is conservative; friction only dissipates.

Drives (:class:`Drive`)
    * ``velocity_servo``: paper Eq. 11, ``tau = Lambda (theta_dot_com - theta_dot)``, continuous,
      on the joint rows only (the deflection rows get no actuator torque);
    * ``ideal``: ``theta_dot = theta_dot_com`` exactly (a servo of infinite stiffness). Inside a
      sample ``theta`` moves at the held command (``theta_dd = 0``) and only the deflections are
      dynamic, from the elastic rows of the equations of motion::

          M_ee e_dd = -(M_etheta theta_dd + h_e + g_e + dV_e/de - tau_gen,e),  theta_dd = 0

      At a sample instant the command changes by ``d theta_dot``: the joints jump in velocity
      and the impulse form of the elastic rows (no impulsive force acts on them) gives the jump
      of the deflection rates, ``d e_dot = -M_ee^{-1} M_etheta d theta_dot``. The joint rows
      (whatever torque the ideal servo needs) are not computed;
    * ``free``: zero joint torque (for energy checks).

Sampled loop
    The controller (:class:`Controller`) runs every ``period`` [s]; its command is held (zero
    order hold) until the next sample. Sensors are ideal and sampled at the controller
    instants: joint angles ``theta``, deflections ``e``, the normal contact force ``f_n``; the
    end-effector position is logged. Samples are at ``t_k = start_time + k period`` up to
    ``duration``; row ``k`` of a :class:`SimulationResult` is the state at ``t_k`` and the
    command computed there (held over ``[t_k, t_k+1)``). For the ideal drive the logged
    velocity is the one just after the jump at ``t_k``.

Integration
    A CasADi ``cvodes`` integrator (variable-order BDF with Newton iterations and an exact
    Jacobian by automatic differentiation), built once per (model, wall, drive, period,
    tolerances) as a :class:`Plant` from SX expressions of the model's CasADi functions, and
    called once per sample with the held command as its parameter. The plant is stiff (wall
    mode ~27 Hz, bending modes to ~45 Hz, servo poles Lambda/M, a friction band of
    ``mu f_n / band`` ~ 2000 N s/m), which BDF handles without step-size limits.
"""

from __future__ import annotations

import enum
import logging
import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import casadi as ca
import numpy as np
from scipy import optimize

from ..model.derive import Model

log = logging.getLogger(__name__)

#: Default relative and absolute tolerances of the integrator (halving them changes the
#: figures of merit of the ADAM experiments by far less than 1 %; see the tests).
DEFAULT_RTOL = 1e-7
DEFAULT_ATOL = 1e-10


# ---- the wall ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class Wall:
    """A compliant plane wall with Coulomb friction (paper Sec. 5.3, Eq. 25).

    Parameters
    ----------
    normal : (3,) unit vector; the wall is the plane ``normal . p = offset`` and the arm lives
        on the side ``normal . p < offset``. Normalised on construction.
    offset : [m]
    stiffness : k_e [N/m], the penalty spring.
    friction : Coulomb coefficient mu [-].
    friction_band : [m/s], the tangential speed below which friction is linear in the speed.
    """

    normal: tuple[float, float, float] = (0.0, 1.0, 0.0)
    offset: float = 0.0
    stiffness: float = 1.0e4
    friction: float = 0.0
    friction_band: float = 1.0e-3

    def __post_init__(self) -> None:
        n = np.asarray(self.normal, dtype=float).reshape(-1)
        if n.shape != (3,) or not np.all(np.isfinite(n)) or np.linalg.norm(n) < 1e-12:
            raise ValueError(f"wall normal must be a nonzero 3-vector, got {self.normal!r}")
        object.__setattr__(self, "normal", tuple(float(x) for x in n / np.linalg.norm(n)))
        for name in ("offset", "stiffness", "friction", "friction_band"):
            value = float(getattr(self, name))
            if not math.isfinite(value):
                raise ValueError(f"wall {name} must be finite, got {value}")
            object.__setattr__(self, name, value)
        if self.stiffness < 0 or self.friction < 0:
            raise ValueError("wall stiffness and friction must not be negative")
        if self.friction_band <= 0:
            raise ValueError(f"wall friction_band must be positive, got {self.friction_band}")

    @property
    def n(self) -> np.ndarray:
        """The unit normal, shape (3,)."""
        return np.asarray(self.normal)

    def penetration(self, p: Any) -> float:
        """delta = n . p - offset [m] (positive inside the wall); ``p`` shape (3,) [m]."""
        return float(self.n @ np.asarray(p, dtype=float) - self.offset)

    def normal_force(self, p: Any) -> float:
        """f_n = k_e max(delta, 0) [N], the magnitude of the contact force (>= 0)."""
        return self.stiffness * max(self.penetration(p), 0.0)

    def contact_force(self, p: Any) -> np.ndarray:
        """F = -f_n n [N], the normal force the wall exerts on the end-effector, shape (3,)."""
        return -self.normal_force(p) * self.n

    def friction_force(self, p: Any, v: Any) -> np.ndarray:
        """F_f = -mu f_n v_t / max(|v_t|, band) [N], shape (3,); ``v`` the end-effector
        velocity (3,) [m/s], ``v_t = (I - n n^T) v``."""
        v = np.asarray(v, dtype=float)
        vt = v - self.n * (self.n @ v)
        return -self.friction * self.normal_force(p) * vt / max(np.linalg.norm(vt),
                                                                 self.friction_band)

    def energy(self, p: Any) -> float:
        """Energy stored in the penalty spring, 0.5 k_e max(delta, 0)^2 [J]."""
        return 0.5 * self.stiffness * max(self.penetration(p), 0.0) ** 2


# ---- the drives -------------------------------------------------------------------------------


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


# ---- the controller and the reference ---------------------------------------------------------


@runtime_checkable
class Controller(Protocol):
    """What :func:`simulate` needs from a controller.

    ``reset(theta, e)`` is called once at the start with the initial joint angles
    (n_joints,) [rad] and deflections (m,) [m]. ``step(t, theta, e, f_n, p_d, f_d)`` is called
    at every sample instant ``t`` [s] with the sensed joint angles, deflections, normal contact
    force ``f_n`` [N] and the reference ``p_d`` (3,) [m], ``f_d`` [N]; it returns the joint
    velocity command theta_dot_com, shape (n_joints,) [rad/s], held until the next sample.
    """

    def reset(self, theta: np.ndarray, e: np.ndarray) -> None: ...

    def step(self, t: float, theta: np.ndarray, e: np.ndarray, f_n: float, p_d: np.ndarray,
             f_d: float) -> np.ndarray: ...


class ReferenceProfile(Protocol):
    """A reference: desired end-effector position p_d(t) (3,) [m] and contact force f_d(t) [N]."""

    def p_d(self, t: float) -> np.ndarray: ...

    def f_d(self, t: float) -> float: ...


@dataclass(frozen=True)
class ConstantReference:
    """A constant reference ``p_d`` (3,) [m], ``f_d`` [N]."""

    position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    force: float = 0.0

    def p_d(self, t: float) -> np.ndarray:
        return np.asarray(self.position, dtype=float)

    def f_d(self, t: float) -> float:
        return float(self.force)


# ---- states and results -----------------------------------------------------------------------


@dataclass(frozen=True)
class State:
    """A state of the arm: coordinates ``q`` (n,) [rad, m] and rates ``qd`` (n,)."""

    q: np.ndarray
    qd: np.ndarray

    @classmethod
    def at_rest(cls, q: Any) -> State:
        q = np.asarray(q, dtype=float).reshape(-1)
        return cls(q, np.zeros_like(q))


@dataclass(frozen=True)
class SimulationResult:
    """Time series of a closed-loop run, sampled at the controller instants.

    Arrays (N the number of samples, n coordinates, j joints): ``t`` (N,) [s]; ``q``, ``qd``
    (N, n) [rad, m; rad/s, m/s]; ``f_n`` (N,) [N]; ``p`` (N, 3) end-effector position [m];
    ``theta_dot_com`` (N, j) [rad/s], the command computed at ``t`` and held until the next
    sample; ``p_d`` (N, 3) [m] and ``f_d`` (N,) [N], the reference given to the controller.
    ``fine`` holds the same quantities (without commands and references) on the finer output
    grid when one was asked for (``output_substeps > 1``), else ``None``.
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    f_n: np.ndarray
    p: np.ndarray
    theta_dot_com: np.ndarray
    p_d: np.ndarray
    f_d: np.ndarray
    coordinates: tuple[str, ...]
    joint_names: tuple[str, ...]
    deflection_names: tuple[str, ...]
    period: float
    fine: FineOutput | None = None
    wall_seconds: float = 0.0
    info: Mapping[str, Any] = field(default_factory=dict)

    def index(self, name: str) -> int:
        """Position of coordinate ``name`` in ``q``."""
        try:
            return self.coordinates.index(name)
        except ValueError:
            raise KeyError(f"no coordinate {name!r}; coordinates: {self.coordinates}") from None

    def coordinate(self, name: str) -> np.ndarray:
        """Column of ``q`` for coordinate ``name``, shape (N,)."""
        return self.q[:, self.index(name)]

    def rate(self, name: str) -> np.ndarray:
        """Column of ``qd`` for coordinate ``name``, shape (N,)."""
        return self.qd[:, self.index(name)]

    def command(self, joint: str) -> np.ndarray:
        """The velocity command of ``joint``, shape (N,) [rad/s]."""
        if joint not in self.joint_names:
            raise KeyError(f"no joint {joint!r}; joints: {self.joint_names}")
        return self.theta_dot_com[:, self.joint_names.index(joint)]

    @property
    def theta(self) -> np.ndarray:
        """Joint angles, shape (N, j) [rad]."""
        return self.q[:, :len(self.joint_names)]

    @property
    def e(self) -> np.ndarray:
        """Deflections, shape (N, m) [m, rad]."""
        return self.q[:, len(self.joint_names):]

    def column(self, name: str) -> np.ndarray:
        """A column by name: a coordinate, ``<coordinate>_dot``, ``<joint>_com``, ``f_n``,
        ``x``/``y``/``z`` (end-effector), ``t``, ``f_d``, ``x_d``/``y_d``/``z_d``."""
        simple = {"t": self.t, "f_n": self.f_n, "f_d": self.f_d}
        if name in simple:
            return simple[name]
        axes = {"x": 0, "y": 1, "z": 2}
        if name in axes:
            return self.p[:, axes[name]]
        if name.endswith("_d") and name[:-2] in axes:
            return self.p_d[:, axes[name[:-2]]]
        if name in self.coordinates:
            return self.coordinate(name)
        if name.endswith("_dot") and name[:-4] in self.coordinates:
            return self.rate(name[:-4])
        if name.endswith("_com") and name[:-4] in self.joint_names:
            return self.command(name[:-4])
        raise KeyError(f"no column {name!r}")

    def signals(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(t, q, f_n, p)`` on the finest grid available (``fine`` if present)."""
        if self.fine is not None:
            return self.fine.t, self.fine.q, self.fine.f_n, self.fine.p
        return self.t, self.q, self.f_n, self.p


@dataclass(frozen=True)
class FineOutput:
    """The state on a finer grid than the samples: ``t`` (K,), ``q``, ``qd`` (K, n), ``f_n``
    (K,), ``p`` (K, 3)."""

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    f_n: np.ndarray
    p: np.ndarray


# ---- the plant --------------------------------------------------------------------------------


def _wall_terms(wall: Wall | None, p: Any, v: Any) -> tuple[Any, Any]:
    """SX contact force (normal + friction) on the end-effector and f_n."""
    if wall is None or wall.stiffness == 0.0:
        return ca.SX.zeros(3), ca.SX(0)
    n = ca.DM(list(wall.normal))
    delta = ca.dot(n, p) - wall.offset
    fn = wall.stiffness * ca.fmax(delta, 0)
    force = -fn * n
    if wall.friction > 0:
        vt = v - n * ca.dot(n, v)
        # max(|v_t|, band) written as sqrt(max(v_t.v_t, band^2)): differentiable at v_t = 0
        speed = ca.sqrt(ca.fmax(ca.dot(vt, vt), wall.friction_band ** 2))
        force = force - wall.friction * fn * vt / speed
    return force, fn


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
    """

    def __init__(self, model: Model, wall: Wall | None, drive: Drive, *, period: float,
                 rtol: float = DEFAULT_RTOL, atol: float = DEFAULT_ATOL,
                 output_substeps: int = 1, max_step: float | None = None,
                 max_num_steps: int = 100000):
        if period <= 0:
            raise ValueError(f"period must be positive, got {period}")
        if output_substeps < 1:
            raise ValueError(f"output_substeps must be >= 1, got {output_substeps}")
        nj = model.n_joints
        if tuple(model.coordinates[:nj]) != tuple(model.joint_names):
            raise ValueError("the model's coordinates must list the joints first")
        start = time.perf_counter()
        self.model, self.wall, self.drive = model, wall, drive
        self.period, self.rtol, self.atol = float(period), float(rtol), float(atol)
        self.output_substeps = int(output_substeps)
        self.gains = drive.gain_vector(model)
        n = model.n
        self.n, self.nj, self.ne = n, nj, n - nj
        f = model.functions
        u = ca.SX.sym("theta_dot_com", nj)
        if drive.kind is DriveKind.IDEAL:
            theta = ca.SX.sym("theta", nj)
            e = ca.SX.sym("e", self.ne)
            ed = ca.SX.sym("ed", self.ne)
            q = ca.vertcat(theta, e)
            qd = ca.vertcat(u, ed)
            x = ca.vertcat(theta, e, ed)
        else:
            q = ca.SX.sym("q", n)
            qd = ca.SX.sym("qd", n)
            x = ca.vertcat(q, qd)
        M = f["mass_matrix"](q)
        h = f["bias_vector"](q, qd)
        g = f["gravity_vector"](q)
        dV = f["elastic_force"](q)
        p = f["end_effector_position"](q)
        J = f["end_effector_jacobian"](q)
        force, _ = _wall_terms(wall, p, ca.mtimes(J, qd))
        tau_gen = ca.mtimes(J.T, force)
        if drive.kind is DriveKind.IDEAL:
            e_rows = slice(nj, n)
            rhs_e = tau_gen[e_rows] - h[e_rows] - g[e_rows] - dV[e_rows]
            edd = ca.solve(M[e_rows, e_rows], rhs_e)
            ode = ca.vertcat(u, ed, edd)
        else:
            if drive.kind is DriveKind.VELOCITY_SERVO:
                tau = ca.vertcat(ca.DM(self.gains) * (u - qd[:nj]), ca.SX.zeros(self.ne))
            else:
                tau = ca.SX.zeros(n)
            qdd = ca.solve(M, tau + tau_gen - h - g - dV)
            ode = ca.vertcat(qd, qdd)
        grid = [self.period * (k + 1) / self.output_substeps
                for k in range(self.output_substeps)]
        opts: dict[str, Any] = {"abstol": self.atol, "reltol": self.rtol,
                                "max_num_steps": int(max_num_steps)}
        self.max_step = max_step
        if max_step is not None:
            opts["max_step_size"] = float(max_step)
        self._integrator = ca.integrator("plant", "cvodes", {"x": x, "p": u, "ode": ode},
                                         0.0, grid, opts)
        self._rhs = ca.Function("rhs", [x, u], [ode])
        self._sense = ca.Function("sense", [q], [p, _wall_terms(wall, p, ca.SX.zeros(3))[1]])
        self.build_seconds = time.perf_counter() - start
        log.info("built the %s plant of %s (%d states) in %.3f s", drive.kind.value,
                 model.arm.name, x.numel(), self.build_seconds)

    def sense(self, q: np.ndarray) -> tuple[np.ndarray, float]:
        """End-effector position p (3,) [m] and normal contact force f_n [N] at ``q``."""
        p, fn = self._sense(q)
        return np.asarray(p, dtype=float).reshape(-1), float(fn)

    def acceleration(self, q: Any, qd: Any, u: Any) -> np.ndarray:
        """The plant's qdd (n,) at ``q``, ``qd`` with the command ``u`` (n_joints,): the full
        forward dynamics, or for the ideal drive ``[0; e_dd]`` (joint accelerations zero)."""
        q = np.asarray(q, dtype=float).reshape(-1)
        qd = np.asarray(qd, dtype=float).reshape(-1)
        u = np.asarray(u, dtype=float).reshape(-1)
        if self.drive.kind is DriveKind.IDEAL:
            qd = np.concatenate([u, qd[self.nj:]])
        xdot = np.asarray(self._rhs(self._pack(q, qd), u), dtype=float).reshape(-1)
        if self.drive.kind is DriveKind.IDEAL:
            return np.concatenate([np.zeros(self.nj), xdot[self.n:]])
        return xdot[self.n:]

    def _pack(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        if self.drive.kind is DriveKind.IDEAL:
            return np.concatenate([q, qd[self.nj:]])
        return np.concatenate([q, qd])

    def _unpack(self, x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        n = self.n
        if self.drive.kind is DriveKind.IDEAL:
            return x[:n], np.concatenate([u, x[n:]])
        return x[:n], x[n:]

    def advance(self, q: np.ndarray, qd: np.ndarray, u: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray]:
        """Integrate one period with the command ``u`` (n_joints,) held.

        Returns the states at the output grid points, ``q`` and ``qd`` of shape
        (output_substeps, n); the last row is the state at the end of the period.
        """
        try:
            out = self._integrator(x0=self._pack(q, qd), p=u)
        except RuntimeError as exc:
            raise RuntimeError(f"the integrator failed ({exc})") from None
        xs = np.asarray(out["xf"], dtype=float).T
        pairs = [self._unpack(x, u) for x in xs]
        return np.array([a for a, _ in pairs]), np.array([b for _, b in pairs])

    def command_jump(self, q: np.ndarray, qd: np.ndarray, u: np.ndarray) -> np.ndarray:
        """The ideal servo's velocity jump at a sample instant: joints to ``u``, deflection
        rates by ``-M_ee^{-1} M_etheta (u - theta_dot)``; returns the new ``qd`` (n,)."""
        nj = self.nj
        M = self.model.mass_matrix(q)
        dtheta = u - qd[:nj]
        out = qd.copy()
        out[:nj] = u
        out[nj:] = qd[nj:] - np.linalg.solve(M[nj:, nj:], M[nj:, :nj] @ dtheta)
        return out


def simulate(model: Model, controller: Controller, *, wall: Wall | None, drive: Drive,
             duration: float, period: float = 0.01,
             reference: ReferenceProfile | None = None,
             initial_state: State | Any, start_time: float = 0.0,
             rtol: float = DEFAULT_RTOL, atol: float = DEFAULT_ATOL,
             output_substeps: int = 1, max_step: float | None = None,
             plant: Plant | None = None) -> SimulationResult:
    """Run the sampled closed loop from ``start_time`` to ``duration`` [s].

    Parameters
    ----------
    model : the derived arm.
    controller : see :class:`Controller`; ``reset`` is called with the initial state.
    wall : the wall, or ``None``.
    drive : the joint drives (paper Eq. 11 or the ideal servo).
    duration : end time [s]; samples at ``start_time + k period`` up to it, inclusive.
    period : controller sample period [s].
    reference : p_d(t), f_d(t) given to the controller (default: hold the start position,
        zero force).
    initial_state : a :class:`State` or a coordinate vector q (n,) (at rest).
    start_time : first sample time [s]; negative for a settling phase before the start event
        at t = 0.
    rtol, atol : integrator tolerances.
    output_substeps : if > 1, also return the state on a grid ``period / output_substeps``.
    max_step : bound on the integrator's internal step [s] (None: none).
    plant : a prebuilt :class:`Plant` (must match model, wall, drive, period); built if None,
        in which case ``rtol``, ``atol``, ``output_substeps`` and ``max_step`` are used for it.

    Returns
    -------
    SimulationResult
    """
    wall_start = time.perf_counter()
    if plant is None:
        plant = Plant(model, wall, drive, period=period, rtol=rtol, atol=atol,
                      output_substeps=output_substeps, max_step=max_step)
    elif plant.model is not model or plant.wall != wall or plant.drive != drive \
            or abs(plant.period - period) > 1e-15:
        raise ValueError("the plant was built for another model, wall, drive or period")
    state = initial_state if isinstance(initial_state, State) else State.at_rest(initial_state)
    q = np.asarray(state.q, dtype=float).reshape(-1).copy()
    qd = np.asarray(state.qd, dtype=float).reshape(-1).copy()
    if q.shape != (model.n,) or qd.shape != (model.n,):
        raise ValueError(f"initial state must have {model.n} coordinates {model.coordinates}")
    n_steps = int(round((duration - start_time) / period))
    if n_steps < 1 or abs(start_time + n_steps * period - duration) > 1e-9 * max(1.0, duration):
        raise ValueError(f"duration - start_time = {duration - start_time} s must be a positive "
                         f"multiple of the period {period} s")
    nj = model.n_joints
    p0, _ = plant.sense(q)
    if reference is None:
        reference = ConstantReference(tuple(p0), 0.0)
    controller.reset(q[:nj].copy(), q[nj:].copy())

    rows = n_steps + 1
    k0 = start_time / period
    if abs(k0 - round(k0)) < 1e-9:  # on the grid k * period: t = 0 is exactly a sample
        ts = (round(k0) + np.arange(rows)) * period
    else:
        ts = start_time + period * np.arange(rows)
    Q, QD = np.empty((rows, model.n)), np.empty((rows, model.n))
    FN, P = np.empty(rows), np.empty((rows, 3))
    U, PD, FD = np.empty((rows, nj)), np.empty((rows, 3)), np.empty(rows)
    substeps = plant.output_substeps
    fine = [] if substeps > 1 else None
    for k in range(rows):
        t = float(ts[k])
        p, fn = plant.sense(q)
        p_d = np.asarray(reference.p_d(t), dtype=float).reshape(3)
        f_d = float(reference.f_d(t))
        u = np.asarray(controller.step(t, q[:nj].copy(), q[nj:].copy(), fn, p_d.copy(), f_d),
                       dtype=float).reshape(-1)
        if u.shape != (nj,) or not np.all(np.isfinite(u)):
            raise ValueError(f"the controller returned {u!r} at t = {t:.4f} s; expected "
                             f"{nj} finite joint velocity commands {model.joint_names}")
        if drive.kind is DriveKind.IDEAL:
            qd = plant.command_jump(q, qd, u)
        Q[k], QD[k], FN[k], P[k], U[k], PD[k], FD[k] = q, qd, fn, p, u, p_d, f_d
        if fine is not None:
            fine.append((t, q, qd))
        if k == rows - 1:
            break
        try:
            qs, qds = plant.advance(q, qd, u)
        except RuntimeError as exc:
            raise RuntimeError(f"simulation of {model.arm.name} failed in the sample at "
                               f"t = {t:.4f} s: {exc}") from None
        if fine is not None:
            for i in range(substeps - 1):
                fine.append((t + period * (i + 1) / substeps, qs[i], qds[i]))
        q, qd = qs[-1].copy(), qds[-1].copy()
    fine_out = None
    if fine is not None:
        ft = np.array([row[0] for row in fine])
        fq = np.array([row[1] for row in fine])
        fqd = np.array([row[2] for row in fine])
        sensed = [plant.sense(x) for x in fq]
        fine_out = FineOutput(ft, fq, fqd, np.array([s[1] for s in sensed]),
                              np.array([s[0] for s in sensed]))
    seconds = time.perf_counter() - wall_start
    log.info("simulated %s for %.3f s in %.3f s (%d samples)", model.arm.name,
             duration - start_time, seconds, n_steps)
    return SimulationResult(t=ts, q=Q, qd=QD, f_n=FN, p=P, theta_dot_com=U, p_d=PD, f_d=FD,
                            coordinates=tuple(model.coordinates),
                            joint_names=tuple(model.joint_names),
                            deflection_names=tuple(model.deflection_names),
                            period=float(period), fine=fine_out, wall_seconds=seconds,
                            info={"plant_build_seconds": plant.build_seconds,
                                  "drive": drive.kind.value, "rtol": plant.rtol,
                                  "atol": plant.atol})


# ---- energy and statics -----------------------------------------------------------------------


def energy(model: Model, q: Any, qd: Any, wall: Wall | None = None) -> float:
    """Total mechanical energy [J]: kinetic + gravity + strain, plus the wall's penalty energy
    ``0.5 k_e max(delta, 0)^2`` when a wall is given. ``q``, ``qd`` shape (n,)."""
    q = np.asarray(q, dtype=float).reshape(-1)
    total = model.kinetic_energy(q, qd) + model.potential_energy(q)
    if wall is not None:
        total += wall.energy(model.end_effector_position(q))
    return float(total)


def generalised_wall_force(model: Model, wall: Wall | None, q: Any, qd: Any = None
                           ) -> np.ndarray:
    """tau_gen = J_ee^T (F + F_f), shape (n,) [N m, N]; friction only when ``qd`` is given."""
    q = np.asarray(q, dtype=float).reshape(-1)
    if wall is None:
        return np.zeros(model.n)
    p = model.end_effector_position(q)
    J = model.end_effector_jacobian(q)
    force = wall.contact_force(p)
    if qd is not None:
        force = force + wall.friction_force(p, J @ np.asarray(qd, dtype=float))
    return J.T @ force


@dataclass(frozen=True)
class StaticEquilibrium:
    """A solution of the static equations: ``q`` (n,), the end-effector position ``p`` (3,) [m],
    the normal contact force ``f_n`` [N], the joint torques ``tau`` (n_joints,) [N m] and the
    residual norm of the equations."""

    q: np.ndarray
    p: np.ndarray
    f_n: float
    tau: np.ndarray
    residual: float


def static_residual(model: Model, wall: Wall | None, q: Any,
                    joint_torque_fn: Callable[[np.ndarray], Any] | None = None) -> np.ndarray:
    """g(q) + dV_e/dq - J_ee^T F_wall(q) - L tau(q), shape (n,) (the equations of motion at
    rest; friction is zero at rest)."""
    q = np.asarray(q, dtype=float).reshape(-1)
    res = model.gravity_vector(q) + model.elastic_force(q) - generalised_wall_force(model, wall, q)
    if joint_torque_fn is not None:
        res[:model.n_joints] -= np.asarray(joint_torque_fn(q), dtype=float).reshape(-1)
    return res


def static_equilibrium(model: Model, wall: Wall | None, theta_guess: Any, e_guess: Any = None,
                       joint_torque_fn: Callable[[np.ndarray], Any] | None = None, *,
                       tol: float = 1e-10) -> StaticEquilibrium:
    """Solve the full static equations (qd = 0) for q::

        g(q) + dV_e/dq - J_ee^T F_wall(q) = L tau_joint(q)

    Parameters
    ----------
    model, wall : the arm and the wall (``None``: no contact).
    theta_guess : (n_joints,) [rad]; e_guess : (m,) [m] (default zeros).
    joint_torque_fn : tau_joint(q) (n,) -> (n_joints,) [N m], the drives' torques at rest (for
        the paper's law with a velocity servo: ``Lambda theta_dot_com(q)``); None for zero.
    tol : tolerance on the solution (scipy.optimize.root, 'hybr').

    Raises
    ------
    RuntimeError if the solver does not converge.
    """
    nj = model.n_joints
    theta_guess = np.asarray(theta_guess, dtype=float).reshape(-1)
    e_guess = np.zeros(model.n - nj) if e_guess is None else np.asarray(e_guess, dtype=float)
    x0 = np.concatenate([theta_guess, e_guess.reshape(-1)])
    scale = np.ones(model.n)
    K = np.diag(model.stiffness_matrix(x0))
    scale[nj:] = np.where(K[nj:] > 0, 1.0 / np.maximum(K[nj:], 1e-300), 1.0)

    def fun(x: np.ndarray) -> np.ndarray:
        return static_residual(model, wall, x, joint_torque_fn) * scale

    sol = optimize.root(fun, x0, method="hybr", tol=tol)
    q = sol.x
    residual = float(np.linalg.norm(static_residual(model, wall, q, joint_torque_fn)))
    if not sol.success and residual > 1e-6:
        raise RuntimeError(f"static equilibrium not found: {sol.message} "
                           f"(residual {residual:.3g})")
    p = model.end_effector_position(q)
    f_n = wall.normal_force(p) if wall is not None else 0.0
    tau = (np.asarray(joint_torque_fn(q), dtype=float).reshape(-1) if joint_torque_fn
           else np.zeros(nj))
    return StaticEquilibrium(q=q, p=p, f_n=f_n, tau=tau, residual=residual)


def static_deflections(model: Model, theta: Any, e_guess: Any = None) -> np.ndarray:
    """Deflections at rest under gravity alone for fixed joint angles ``theta`` (n_joints,):
    the elastic rows ``g_e(q) + dV_e/de = 0`` (paper Eq. 10 for every deflection), shape (m,)."""
    nj = model.n_joints
    theta = np.asarray(theta, dtype=float).reshape(-1)
    e = np.zeros(model.n - nj) if e_guess is None else np.asarray(e_guess, dtype=float)

    def fun(e: np.ndarray) -> np.ndarray:
        q = np.concatenate([theta, e])
        return (model.gravity_vector(q) + model.elastic_force(q))[nj:]

    sol = optimize.root(fun, e, method="hybr", tol=1e-14)
    if not sol.success and np.linalg.norm(fun(sol.x)) > 1e-8:
        raise RuntimeError(f"static deflections not found: {sol.message}")
    return sol.x


def touching_posture(model: Model, wall: Wall, theta: Any, *,
                     iterations: int = 20) -> np.ndarray:
    """A rest posture touching ``wall`` with zero force, close to the joint angles ``theta``.

    The deflections are at their static values under gravity (:func:`static_deflections`);
    the joints get the smallest (least-norm) correction that puts the end-effector on the
    wall plane, ``n . p(q) = offset``. Returns q (n,).
    """
    nj = model.n_joints
    theta = np.asarray(theta, dtype=float).reshape(-1).copy()
    e = static_deflections(model, theta)
    for _ in range(iterations):
        q = np.concatenate([theta, e])
        gap = wall.penetration(model.end_effector_position(q))
        if abs(gap) < 1e-13:
            break
        row = wall.n @ model.end_effector_jacobian(q)[:, :nj]
        if np.linalg.norm(row) < 1e-12:
            raise RuntimeError("the joints cannot move the end-effector along the wall normal")
        theta = theta - row * gap / (row @ row)
        e = static_deflections(model, theta, e)
    else:
        raise RuntimeError("no touching posture found")
    return np.concatenate([theta, e])


def joint_torques(model: Model, drive: Drive, qd: Any, theta_dot_com: Any) -> np.ndarray:
    """Drive torques, shape (n_joints,) [N m]: Lambda (theta_dot_com - theta_dot) (Eq. 11)."""
    qd = np.asarray(qd, dtype=float).reshape(-1)
    return drive.gain_vector(model) * (np.asarray(theta_dot_com, dtype=float)
                                       - qd[:model.n_joints])


__all__ = [
    "DEFAULT_ATOL", "DEFAULT_RTOL", "ConstantReference", "Controller", "Drive", "DriveKind",
    "FineOutput", "Plant", "ReferenceProfile", "SimulationResult", "State", "StaticEquilibrium",
    "Wall", "energy", "generalised_wall_force", "joint_torques", "simulate", "static_deflections",
    "static_equilibrium", "static_residual", "touching_posture",
]
