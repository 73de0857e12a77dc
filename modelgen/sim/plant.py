"""The plant of the closed loop: the joint drives (paper Eq. 11) and the CVODES integrator of
the full nonlinear model against the wall (see :mod:`modelgen.sim.simulate`)."""

from __future__ import annotations

import enum
import logging
import math
import time
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from ..model.derive import Model
from .wall import Wall, wall_terms

log = logging.getLogger(__name__)

#: Default relative and absolute tolerances of the integrator (halving them changes the
#: figures of merit of the ADAM experiments by far less than 1 %; see the tests).
DEFAULT_RTOL = 1e-7
DEFAULT_ATOL = 1e-10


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
        force, _ = wall_terms(wall, p, ca.mtimes(J, qd))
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
        self._sense = ca.Function("sense", [q], [p, wall_terms(wall, p, ca.SX.zeros(3))[1]])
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


__all__ = ["DEFAULT_ATOL", "DEFAULT_RTOL", "Drive", "DriveKind", "Plant", "joint_torques"]
