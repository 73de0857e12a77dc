"""The reference implementation of the control step: the law of :mod:`modelgen.control.step`
on floats, with the model's numeric (CasADi) functions and NumPy's small solves."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from . import step
from .gains import STATUS_BAD_PARAMETER, STATUS_IMPLAUSIBLE_INPUT, STATUS_NOT_FINITE, Gains
from .law import ControlLaw

# ---- reference implementation ---------------------------------------------------------------


@dataclass
class ControllerState:
    """Integrator states and the previous step's saturation flag."""

    I_p: np.ndarray
    I_f: float
    I_e: np.ndarray
    saturated: bool = False


@dataclass(frozen=True)
class StepResult:
    """One step's outputs: the command [rad/s], its parts, V_ref [V] (or None), status."""

    theta_dot_com: np.ndarray
    theta_dot_t: np.ndarray
    theta_dot_f: np.ndarray
    theta_dot_e: np.ndarray
    V_ref: np.ndarray | None
    status: int


class NumericBackend:
    """The law's backend (:class:`~modelgen.control.step.StepBackend`) on floats: the model's
    numeric (CasADi) functions and NumPy's determinant and solve."""

    def __init__(self, law: ControlLaw | None = None):
        self.law = law

    def kinematics(self, theta: list, e: list) -> tuple[list, list]:
        model = self.law.model
        q = np.array(theta + e, dtype=float)
        J = model.end_effector_jacobian(q)[:, :model.n_joints]
        return model.end_effector_position(q).reshape(3, 1), J

    def rigid_dynamics(self, theta: list) -> tuple[list, list]:
        model = self.law.model
        q0 = np.r_[np.asarray(theta, dtype=float), np.zeros(model.n - model.n_joints)]
        return model.mass_matrix(q0), list(model.gravity_vector(q0))

    @staticmethod
    def matrix(rows: list) -> np.ndarray:
        return np.array(rows, dtype=float)

    @staticmethod
    def eye(k: int) -> np.ndarray:
        return np.eye(k)

    def gradient(self, p: list, t: float) -> list:
        return [np.float64(x) for x in self.law.constraint.gradient(np.asarray(p), t)]

    sqrt = staticmethod(math.sqrt)
    abs = staticmethod(abs)
    max = staticmethod(max)
    any = staticmethod(any)

    @staticmethod
    def clip(x: float, lo: float, hi: float) -> float:
        return min(max(x, lo), hi)

    @staticmethod
    def select(cond: bool, x: float, y: float) -> float:
        return x if cond else y

    @staticmethod
    def greater(x: float, y: float) -> bool:
        return x > y

    @staticmethod
    def less(x: float, y: float) -> bool:
        return x < y

    @staticmethod
    def less_equal(x: float, y: float) -> bool:
        return x <= y

    @staticmethod
    def equal(x: float, y: float) -> bool:
        return x == y

    @staticmethod
    def square_sum(v: list) -> float:
        return sum(x * x for x in v)

    @staticmethod
    def product(x: float, y: float) -> float:
        return x * y

    @staticmethod
    def det(G: np.ndarray, A: np.ndarray | None = None) -> float:
        return np.linalg.det(G)

    @staticmethod
    def solve(G: np.ndarray, B: np.ndarray) -> np.ndarray:
        return np.linalg.solve(G, B)

    @staticmethod
    def name(x: float, hint: str | None = None) -> float:
        return x

    @staticmethod
    def name_matrix(A: np.ndarray, names: Any) -> np.ndarray:
        return A

    @staticmethod
    def section(heading: str) -> None:
        return None


def damped_pinv(A: np.ndarray, sigma0: float) -> tuple[np.ndarray, bool]:
    """Damped pseudo-inverse (see :mod:`modelgen.control`) of ``A`` (r, c) as (c, r), and
    whether damping was active: the law's own (:func:`modelgen.control.step.damped_pinv`)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        pinv, damped = step.damped_pinv(NumericBackend(), np.asarray(A, dtype=float),
                                        np.float64(sigma0), "A")
    return np.array(pinv, dtype=float), bool(damped)


def _values(g: Gains, theta: Any, e: Any, f_n: float, p_d: Any, f_d: float, t: float = 0.0,
            state: ControllerState | None = None) -> step.StepValues:
    # NumPy floats: the law's select() evaluates both branches, and a division by zero in
    # the branch not taken must give inf, not raise
    params = {k: [np.float64(x) for x in v] for k, v in step.parameter_values(g).items()}
    I_p, I_f, I_e, sat = ((state.I_p, state.I_f, state.I_e, float(state.saturated))
                          if state is not None else ([0.0] * 3, 0.0, [], 0.0))
    return step.StepValues(
        [float(x) for x in theta], [float(x) for x in e], [float(x) for x in p_d],
        np.float64(f_n), np.float64(f_d), float(t), [float(x) for x in I_p], float(I_f),
        [float(x) for x in I_e], sat, params)


def plausible_inputs(g: Gains, theta: np.ndarray, e: np.ndarray, f_n: float, p_d: np.ndarray,
                     f_d: float) -> bool:
    """Whether finite inputs are within the gains' plausibility bounds
    (:func:`modelgen.control.step.input_bounds`: ``|theta_i| <= theta_limit_i``, ``|e_i| <=
    deflection_limit_i``, ``|f_n|, |f_d| <= force_limit``, ``|p_d| <= reach_limit``)."""
    values = _values(g, theta, e, f_n, p_d, f_d)
    return all(step.input_bounds(NumericBackend(), values))


class ReferenceController:
    """The control law on the model's numeric (CasADi) functions and NumPy linear algebra.

    Implements the simulator's controller protocol: ``reset(theta, e)`` and
    ``step(t, theta, e, f_n, p_d, f_d) -> theta_dot_com``; the last step's parts are in
    :attr:`last`.
    """

    def __init__(self, law: ControlLaw):
        self.law = law
        self.state = self._fresh_state()
        self.last: StepResult | None = None
        model = law.model
        self._nj = model.n_joints
        self._bad_gains = law.gains.problem() is not None

    def _fresh_state(self) -> ControllerState:
        return ControllerState(np.zeros(3), 0.0, np.zeros(len(self.law.free_deflection_index)))

    def reset(self, theta: Any = None, e: Any = None) -> None:
        """Zero the integrators and the saturation flag."""
        self.state = self._fresh_state()
        self.last = None

    def step(self, t: float, theta: Any, e: Any, f_n: float, p_d: Any, f_d: float) -> np.ndarray:
        """One sampling step; returns theta_dot_com (n_j,) [rad/s]."""
        result, state = self.compute(self.state, t, theta, e, f_n, p_d, f_d)
        if result.status >= 0:
            self.state = state
        self.last = result
        return result.theta_dot_com

    def compute(self, state: ControllerState, t: float, theta: Any, e: Any, f_n: float,
                p_d: Any, f_d: float) -> tuple[StepResult, ControllerState]:
        """The step as a pure function of the state: (outputs, new state)."""
        law, g, model = self.law, self.law.gains, self.law.model
        nj = self._nj
        theta = np.asarray(theta, dtype=float).reshape(nj)
        e = np.asarray(e, dtype=float).reshape(model.n - nj)
        p_d = np.asarray(p_d, dtype=float).reshape(3)
        zero = np.zeros(nj)

        def refuse(status: int) -> tuple[StepResult, ControllerState]:
            return StepResult(zero, zero, zero, zero, None if g.G_r is None else zero,
                              status), state

        if self._bad_gains:
            return refuse(STATUS_BAD_PARAMETER)
        if not np.all(np.isfinite(np.concatenate([theta, e, p_d, [f_n, f_d, t]]))):
            return refuse(STATUS_NOT_FINITE)
        values = _values(g, theta, e, f_n, p_d, f_d, t, state)
        backend = NumericBackend(law)
        if not all(step.input_bounds(backend, values)):
            return refuse(STATUS_IMPLAUSIBLE_INPUT)
        with np.errstate(divide="ignore", invalid="ignore"):
            out = step.control_step(law, backend, values)
        result = {k: np.array(v, dtype=float) for k, v in out.outputs.items()}
        if not all(np.all(np.isfinite(x)) for x in result.values()):  # pragma: no cover
            return refuse(STATUS_NOT_FINITE)
        status = sum(bit for bit, cond in out.flags.items() if cond)
        nxt = out.next_state
        new_state = ControllerState(np.array(nxt["I_p"], dtype=float), float(nxt["I_f"][0]),
                                    np.array(nxt["I_e"], dtype=float),
                                    bool(nxt["saturated"][0]))
        return StepResult(result["theta_dot_com"], result["theta_dot_t"], result["theta_dot_f"],
                          result["theta_dot_e"], result.get("V_ref"), status), new_state
