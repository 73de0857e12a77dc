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
    Built once per (model, wall, drive, period, tolerances) as a :class:`Plant` from SX
    expressions of the model's CasADi functions, and called once per sample with the held
    command as its parameter. Where a C compiler exists the right-hand side, its Jacobian and
    a Radau IIA integrator (order 5, L-stable, one step: no restart when the command jumps)
    run as one compiled library (:mod:`modelgen.sim.plant_library`); else CasADi's ``cvodes``
    (BDF) integrates the interpreted expressions (see :mod:`modelgen.sim.plant`). Both
    integrate the same equations. The plant is stiff (wall mode ~27 Hz, bending modes to
    ~45 Hz, servo poles Lambda/M, a friction band of ``mu f_n / band`` ~ 2000 N s/m), which
    both methods handle without step-size limits.

Modules
    The wall is :mod:`modelgen.sim.wall`, the drives :mod:`modelgen.sim.drive`, the
    integrator :mod:`modelgen.sim.plant`, the plant at rest (static equilibrium, static
    deflections, the touching posture) :mod:`modelgen.sim.equilibrium`; this module holds the
    sampled loop and re-exports their names.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np

from ..errors import SimulationError
from ..model.numeric import Model
from .drive import Drive, DriveKind
from .plant import Plant
from .plant_library import DEFAULT_ATOL, DEFAULT_RTOL
from .wall import Wall

log = logging.getLogger(__name__)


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



def simulate(model: Model, controller: Controller, *, wall: Wall | None, drive: Drive,
             duration: float, period: float = 0.01,
             reference: ReferenceProfile | None = None,
             initial_state: State | Any, start_time: float = 0.0,
             rtol: float = DEFAULT_RTOL, atol: float = DEFAULT_ATOL,
             output_substeps: int = 1, max_step: float | None = None,
             plant: Plant | None = None, compiled: bool | None = None,
             sensing_delay: int = 0) -> SimulationResult:
    """Run the sampled closed loop from ``start_time`` to ``duration`` [s].

    Parameters
    ----------
    model, wall, drive : the derived arm, the wall (or ``None``), the joint drives (Eq. 11).
    controller : see :class:`Controller`; ``reset`` is called with the initial state.
    duration, period : end time [s] (samples at ``start_time + k period`` up to it,
        inclusive) and the controller's sample period [s].
    reference : p_d(t), f_d(t) (default: hold the start position, zero force).
    initial_state : a :class:`State` or a coordinate vector q (n,) (at rest).
    start_time : first sample time [s]; negative for a settling phase before t = 0.
    rtol, atol : integrator tolerances.
    output_substeps : if > 1, also return the state on a grid ``period / output_substeps``.
    max_step : bound on the integrator's internal step [s] (None: none).
    plant : a prebuilt :class:`Plant` (matching model, wall, drive, period); built if None,
        with ``rtol``, ``atol``, ``output_substeps``, ``max_step`` and ``compiled``.
    compiled : the plant's evaluation when built here (:class:`Plant`; None: where possible).
    sensing_delay : the controller at sample k is given the plant's joints, deflections and
        contact force of sample k - ``sensing_delay`` (those of the first sample before
        that); 0 (default) senses the present. The results record the plant's own state.

    Returns
    -------
    SimulationResult
    """
    wall_start = time.perf_counter()
    plant = _plant_for(plant, model, wall, drive, period, rtol=rtol, atol=atol,
                       output_substeps=output_substeps, max_step=max_step, compiled=compiled)
    q, qd = _start(model, initial_state)
    ts = _sample_times(start_time, duration, period)
    rows, n_steps = len(ts), len(ts) - 1
    nj = model.n_joints
    p0, _ = plant.sense(q)
    if reference is None:
        reference = ConstantReference(tuple(p0), 0.0)
    controller.reset(q[:nj].copy(), q[nj:].copy())
    Q, QD = np.empty((rows, model.n)), np.empty((rows, model.n))
    FN, P = np.empty(rows), np.empty((rows, 3))
    U, PD, FD = np.empty((rows, nj)), np.empty((rows, 3)), np.empty(rows)
    substeps = plant.output_substeps
    fine = [] if substeps > 1 else None
    _check_delay(sensing_delay)
    for k in range(rows):
        t = float(ts[k])
        p, fn = plant.sense(q)
        p_d = np.asarray(reference.p_d(t), dtype=float).reshape(3)
        f_d = float(reference.f_d(t))
        seen = max(k - sensing_delay, 0)   # the sample whose readings the controller gets
        u = _command(controller, model, t, Q[seen] if seen < k else q,
                     FN[seen] if seen < k else fn, p_d, f_d)
        if drive.kind is DriveKind.IDEAL:
            qd = plant.command_jump(q, qd, u)
        Q[k], QD[k], FN[k], P[k], U[k], PD[k], FD[k] = q, qd, fn, p, u, p_d, f_d
        if fine is not None:
            fine.append((t, q, qd))
        if k == rows - 1:
            break
        qs, qds = _advance(plant, model, t, q, qd, u)
        if fine is not None:
            for i in range(substeps - 1):
                fine.append((t + period * (i + 1) / substeps, qs[i], qds[i]))
        q, qd = qs[-1].copy(), qds[-1].copy()
    fine_out = _fine_output(plant, fine) if fine is not None else None
    seconds = time.perf_counter() - wall_start
    log.info("simulated %s for %.3f s in %.3f s (%d samples)", model.arm.name,
             duration - start_time, seconds, n_steps)
    return SimulationResult(t=ts, q=Q, qd=QD, f_n=FN, p=P, theta_dot_com=U, p_d=PD, f_d=FD,
                            coordinates=tuple(model.coordinates),
                            joint_names=tuple(model.joint_names),
                            deflection_names=tuple(model.deflection_names),
                            period=float(period), fine=fine_out, wall_seconds=seconds,
                            info=_run_info(plant, drive))


#: The longest sensing delay a run takes [samples].
MAX_SENSING_DELAY = 10


def _check_delay(delay: int) -> None:
    if not 0 <= delay <= MAX_SENSING_DELAY:
        raise ValueError(f"sensing_delay must be 0 to {MAX_SENSING_DELAY} samples, got {delay}")


def _plant_for(plant: Plant | None, model: Model, wall: Wall | None, drive: Drive,
               period: float, **options: Any) -> Plant:
    """The plant of a run: ``plant`` checked against the run's model, wall, drive and period,
    or, when None, one built with ``options`` (see :class:`Plant`)."""
    if plant is None:
        return Plant(model, wall, drive, period=period, **options)
    if plant.model is not model or plant.wall != wall or plant.drive != drive \
            or abs(plant.period - period) > 1e-15:
        raise ValueError("the plant was built for another model, wall, drive or period")
    return plant


def _command(controller: Controller, model: Model, t: float, q: np.ndarray, fn: float,
             p_d: np.ndarray, f_d: float) -> np.ndarray:
    """The controller's command (n_joints,) [rad/s] at the sample ``t`` [s], checked."""
    nj = model.n_joints
    u = np.asarray(controller.step(t, q[:nj].copy(), q[nj:].copy(), fn, p_d.copy(), f_d),
                   dtype=float).reshape(-1)
    if u.shape != (nj,) or not np.all(np.isfinite(u)):
        raise ValueError(f"the controller returned {u!r} at t = {t:.4f} s; expected "
                         f"{nj} finite joint velocity commands {model.joint_names}")
    return u


def _advance(plant: Plant, model: Model, t: float, q: np.ndarray, qd: np.ndarray,
             u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One period from the sample ``t`` [s] (see :meth:`Plant.advance`); an integrator that
    gives up is a :class:`~modelgen.errors.SimulationError`."""
    try:
        return plant.advance(q, qd, u)
    except RuntimeError as exc:
        raise SimulationError(f"simulation of {model.arm.name} failed in the sample at "
                              f"t = {t:.4f} s: {exc} (verdict: integrator failure)") from None


def _run_info(plant: Plant, drive: Drive) -> dict[str, Any]:
    """What a :class:`SimulationResult`'s ``info`` records of the plant."""
    return {"plant_build_seconds": plant.build_seconds, "plant_compiled": plant.compiled,
            "drive": drive.kind.value, "rtol": plant.rtol, "atol": plant.atol}


def _start(model: Model, initial_state: State | Any) -> tuple[np.ndarray, np.ndarray]:
    """The initial ``q`` and ``qd`` (n,) from a :class:`State` or a coordinate vector."""
    state = initial_state if isinstance(initial_state, State) else State.at_rest(initial_state)
    q = np.asarray(state.q, dtype=float).reshape(-1).copy()
    qd = np.asarray(state.qd, dtype=float).reshape(-1).copy()
    if q.shape != (model.n,) or qd.shape != (model.n,):
        raise ValueError(f"initial state must have {model.n} coordinates {model.coordinates}")
    return q, qd


def _sample_times(start_time: float, duration: float, period: float) -> np.ndarray:
    """The sample instants ``start_time + k period`` up to ``duration`` [s], inclusive."""
    n_steps = int(round((duration - start_time) / period))
    if n_steps < 1 or abs(start_time + n_steps * period - duration) > 1e-9 * max(1.0, duration):
        raise ValueError(f"duration - start_time = {duration - start_time} s must be a positive "
                         f"multiple of the period {period} s")
    rows = n_steps + 1
    k0 = start_time / period
    if abs(k0 - round(k0)) < 1e-9:  # on the grid k * period: t = 0 is exactly a sample
        return (round(k0) + np.arange(rows)) * period
    return start_time + period * np.arange(rows)


def _fine_output(plant: Plant, fine: list[tuple[float, np.ndarray, np.ndarray]]) -> FineOutput:
    """The fine grid's ``(t, q, qd)`` rows with the sensed ``f_n`` and ``p``."""
    ft = np.array([row[0] for row in fine])
    fq = np.array([row[1] for row in fine])
    fqd = np.array([row[2] for row in fine])
    positions, forces = plant.sense_many(fq)
    return FineOutput(ft, fq, fqd, forces, positions)


def energy(model: Model, q: Any, qd: Any, wall: Wall | None = None) -> float:
    """Total mechanical energy [J]: kinetic + gravity + strain, plus the wall's penalty energy
    ``0.5 k_e max(delta, 0)^2`` when a wall is given. ``q``, ``qd`` shape (n,)."""
    q = np.asarray(q, dtype=float).reshape(-1)
    total = model.kinetic_energy(q, qd) + model.potential_energy(q)
    if wall is not None:
        total += wall.energy(model.end_effector_position(q))
    return float(total)


__all__ = ["MAX_SENSING_DELAY", "ConstantReference", "Controller", "FineOutput",
           "ReferenceProfile", "SimulationResult", "State", "energy", "simulate"]
