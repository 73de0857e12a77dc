"""The independent check of the control law: the NumPy reference step as it was before the law
was written once over backends (modelgen.control.step), kept here unchanged, in tests only, as
the oracle that the reference, the emitted C and the emitted Python are compared against."""

from __future__ import annotations

from typing import Any

import numpy as np

from modelgen.control.gains import (
    STATUS_BAD_PARAMETER,
    STATUS_COUPLING_DAMPED,
    STATUS_IMPLAUSIBLE_INPUT,
    STATUS_INTEGRATOR_CLAMPED,
    STATUS_JACOBIAN_DAMPED,
    STATUS_NOT_FINITE,
    STATUS_SATURATED,
    Gains,
)
from modelgen.control.law import ControlLaw
from modelgen.control.reference import ControllerState, ReferenceController, StepResult

# ---- reference implementation ---------------------------------------------------------------


def damped_pinv(A: np.ndarray, sigma0: float) -> tuple[np.ndarray, bool]:
    """Damped pseudo-inverse (see the module docstring) and whether damping was active."""
    r, c = A.shape
    G = A @ A.T if r <= c else A.T @ A
    k = G.shape[0]
    det = float(np.linalg.det(G))
    ref = sigma0**2 * (np.trace(G) / k) ** (k - 1)
    mu2 = sigma0**2 * max(0.0, 1.0 - det / ref) if ref > 0 else sigma0**2
    damped = bool(ref <= 0 or det < ref)
    if r <= c:
        return A.T @ np.linalg.solve(G + mu2 * np.eye(k), np.eye(k)), damped
    return np.linalg.solve(G + mu2 * np.eye(k), A.T), damped


def plausible_inputs(g: Gains, theta: np.ndarray, e: np.ndarray, f_n: float, p_d: np.ndarray,
                     f_d: float) -> bool:
    """Whether finite inputs are within the gains' plausibility bounds: ``|theta_i| <=
    theta_limit_i``, ``|e_i| <= deflection_limit_i``, ``|f_n|, |f_d| <= force_limit`` and
    ``|p_d| <= reach_limit`` (compared squared, as the emitted code does)."""
    if np.any(np.abs(theta) > np.asarray(g.theta_limit)):
        return False
    if np.any(np.abs(e) > np.asarray(g.deflection_limit)):
        return False
    if abs(f_n) > g.force_limit or abs(f_d) > g.force_limit:
        return False
    x, y, z = (float(v) for v in p_d)
    if max(abs(x), abs(y), abs(z)) > g.reach_limit:  # first per axis: the squares cannot overflow
        return False
    return x * x + y * y + z * z <= g.reach_limit * g.reach_limit


class OracleController(ReferenceController):
    """The control law on the model's numeric (CasADi) functions and NumPy linear algebra,
    written independently of the law's backends (the controller protocol is the reference's;
    :meth:`compute` is the oracle's own)."""

    def __init__(self, law: ControlLaw):
        super().__init__(law)
        self._fj = law.free_joint_index
        self._fe = law.free_deflection_index
        self._K22f = law.free_stiffness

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
        inputs = np.concatenate([theta, e, p_d, [f_n, f_d, t]])
        if not np.all(np.isfinite(inputs)):
            return refuse(STATUS_NOT_FINITE)
        if not plausible_inputs(g, theta, e, float(f_n), p_d, float(f_d)):
            return refuse(STATUS_IMPLAUSIBLE_INPUT)
        q = np.concatenate([theta, e])
        q0 = np.concatenate([theta, np.zeros_like(e)])
        p = model.end_effector_position(q)
        J = model.end_effector_jacobian(q)[:, :nj]
        grad = law.constraint.gradient(p, t)
        n = grad / np.linalg.norm(grad)
        status = 0

        err_p = p_d - p
        err_f = f_d - f_n
        gate = 0.0 if state.saturated else 1.0
        lim_p, lim_f, lim_e = g.integrator_limit
        raw_p = state.I_p + g.period * gate * err_p
        raw_f = state.I_f + g.period * gate * err_f
        I_p = np.clip(raw_p, -lim_p, lim_p)
        I_f = float(np.clip(raw_f, -lim_f, lim_f))
        clamped = bool(np.any(I_p != raw_p) or I_f != raw_f)

        v_t = (np.eye(3) - np.outer(n, n)) @ (np.asarray(g.K_tp) * err_p
                                              + np.asarray(g.K_ti) * I_p)
        J_pinv, damped = damped_pinv(J, g.singular_jacobian)
        status |= STATUS_JACOBIAN_DAMPED if damped else 0
        theta_dot_t = J_pinv @ v_t
        theta_dot_f = (J.T @ n) * (g.K_fp * err_f + g.K_fi * I_f) / np.asarray(g.Lambda)

        theta_dot_e = np.zeros(nj)
        I_e = state.I_e
        if law.has_suppression:
            M = model.mass_matrix(q0)
            gv = model.gravity_vector(q0)
            fe = nj + self._fe
            M21f = M[np.ix_(fe, self._fj)]
            M22f = M[np.ix_(fe, fe)]
            e0f = -np.linalg.solve(self._K22f, gv[fe])
            de = e[self._fe] - e0f
            raw_e = state.I_e + g.period * gate * de
            I_e = np.clip(raw_e, -lim_e, lim_e)
            clamped = clamped or bool(np.any(I_e != raw_e))
            M21_pinv, damped_m = damped_pinv(M21f, g.singular_coupling)
            status |= STATUS_COUPLING_DAMPED if damped_m else 0
            K_ep = M21_pinv @ M22f @ np.diag(g.K_v)
            if g.law == "full":
                K_ei = M21_pinv @ (M22f @ np.diag(g.K_p) - self._K22f)
            else:
                K_ei = M21_pinv @ M22f @ np.diag(g.K_p)
            theta_dot_e[self._fj] = K_ep @ de + K_ei @ I_e

        free = law.free_joint_mask
        u = theta_dot_t + np.where(free, theta_dot_e, theta_dot_f)
        limit = np.asarray(g.theta_dot_limit)
        command = np.clip(u, -limit, limit)
        saturated = bool(np.any(np.abs(u) > limit))
        status |= STATUS_SATURATED if saturated else 0
        status |= STATUS_INTEGRATOR_CLAMPED if clamped else 0
        V_ref = None
        if g.G_r is not None and g.K_sv is not None:
            V_ref = np.asarray(g.G_r) * np.asarray(g.K_sv) * command
        outputs = [command, theta_dot_t, theta_dot_f, theta_dot_e]
        if V_ref is not None:
            outputs.append(V_ref)
        if not all(np.all(np.isfinite(x)) for x in outputs):  # pragma: no cover - guarded
            return refuse(STATUS_NOT_FINITE)
        new_state = ControllerState(I_p, I_f, np.asarray(I_e, dtype=float), saturated)
        return StepResult(command, theta_dot_t, theta_dot_f, np.where(free, theta_dot_e, 0.0),
                          V_ref, status), new_state
