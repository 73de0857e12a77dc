"""The control step (paper Eqs. 10-22), written once over a backend.

The same code runs on floats and NumPy arrays with the model's numeric functions (the reference
implementation, :mod:`modelgen.control.reference`) and on SymPy expressions recorded into a
straight-line program (code emission, :mod:`modelgen.control.symbolic`), the way
:func:`modelgen.model.kinematics.walk_chain` serves SymPy and CasADi. Matrices are the
backend's own (NumPy arrays, SymPy matrices: ``@``, ``.T``, ``+``, ``-``, scalar ``*``,
``A[i, j]``), vectors are columns of them; scalars are whatever the backend computes with
(``+ - * /`` with floats). Every part of the law is here and nowhere else: a new term is one
edit.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from .gains import (
    STATUS_COUPLING_DAMPED,
    STATUS_INTEGRATOR_CLAMPED,
    STATUS_JACOBIAN_DAMPED,
    STATUS_SATURATED,
    Gains,
)
from .law import ControlLaw

Scalar = Any
Vec = list
Mat = Any  # the backend's matrix: NumPy array or SymPy Matrix


class StepBackend(Protocol):
    """What the law needs from a backend. Conditions are whatever :meth:`greater` and its
    kin return (bools, or SymPy relationals); :meth:`name` and :meth:`section` only label the
    computation (a numeric backend returns the value unchanged)."""

    def kinematics(self, theta: Vec, e: Vec) -> tuple[Mat, Mat]:
        """p (3, 1) [m] and J_theta = dp/dtheta (3, n_j) [m/rad] at the measured deflections."""

    def rigid_dynamics(self, theta: Vec) -> tuple[Mat, Vec]:
        """M (n, n) and g (n,) with the deflections set to zero."""

    def matrix(self, rows: Sequence[Sequence[Scalar]]) -> Mat: ...
    def eye(self, k: int) -> Mat: ...

    def gradient(self, p: Vec, t: Scalar) -> Vec:
        """grad phi (3,) at ``p`` and time ``t``."""

    def sqrt(self, x: Scalar) -> Scalar: ...
    def abs(self, x: Scalar) -> Scalar: ...
    def max(self, x: Scalar, y: Scalar) -> Scalar: ...
    def clip(self, x: Scalar, lo: Scalar, hi: Scalar) -> Scalar: ...
    def select(self, cond: Any, x: Scalar, y: Scalar) -> Scalar: ...
    def greater(self, x: Scalar, y: Scalar) -> Any: ...
    def less(self, x: Scalar, y: Scalar) -> Any: ...
    def less_equal(self, x: Scalar, y: Scalar) -> Any: ...
    def equal(self, x: Scalar, y: Scalar) -> Any: ...
    def any(self, conds: Sequence[Any]) -> Any: ...
    def square_sum(self, v: Vec) -> Scalar:
        """``v_0 v_0 + v_1 v_1 + ...`` in that order (as the plausibility check compares)."""

    def product(self, x: Scalar, y: Scalar) -> Scalar: ...
    def det(self, G: Mat, A: Mat | None = None) -> Scalar:
        """Determinant of a symmetric positive semi-definite matrix (a Gram matrix), ``A``
        the matrix it is the Gram matrix of, where known (a backend may use it: for a
        square ``A``, det G = (det A)^2)."""

    def solve(self, G: Mat, B: Mat) -> Mat:
        """``G^-1 B`` for a symmetric positive definite ``G`` (k, k) and ``B`` (k, c): the
        damped Gram matrix's solve (emitted code: a fixed-size LDL^T)."""

    def name(self, x: Scalar, hint: str | None = None) -> Scalar: ...
    def name_matrix(self, A: Mat, names: Sequence[Sequence[str | None]]) -> Mat:
        """``A`` with every entry held as a value, entry (i, j) named ``names[i][j]``."""

    def section(self, heading: str) -> None: ...


@dataclass(frozen=True)
class StepValues:
    """One step's arguments in a backend's scalars: inputs, state and ``params`` (group ->
    list, a scalar parameter as a list of one). ``t`` [s] matters to moving constraints."""

    theta: Vec
    e: Vec
    p_d: Vec
    f_n: Scalar
    f_d: Scalar
    t: Scalar
    I_p: Vec
    I_f: Scalar
    I_e: Vec
    saturated: Scalar
    params: dict[str, Vec]


@dataclass(frozen=True)
class StepOutcome:
    """The outputs (``theta_dot_com``, ``theta_dot_t``, ``theta_dot_f``, ``theta_dot_e``,
    ``V_ref`` when the gains give G_r and K_sv; each (n_j,)), the next state (``I_p``,
    ``I_f``, ``I_e``, ``saturated`` as lists), one condition per warning status bit, and the
    vibration gain K_ep (free joints x free deflections, None without suppression)."""

    outputs: dict[str, list]
    next_state: dict[str, list]
    flags: dict[int, Any]
    K_ep: Mat | None


def parameter_values(g: Gains) -> dict[str, list[float]]:
    """The step's parameters as group -> values (a scalar as a list of one), in record order;
    ``G_r`` and ``K_sv`` only when both are given."""
    values: dict[str, list[float]] = {
        "period": [g.period], "K_tp": list(g.K_tp), "K_ti": list(g.K_ti), "K_fp": [g.K_fp],
        "K_fi": [g.K_fi], "K_v": list(g.K_v), "K_p": list(g.K_p), "Lambda": list(g.Lambda),
        "theta_dot_limit": list(g.theta_dot_limit), "integrator_limit": list(g.integrator_limit),
        "theta_limit": list(g.theta_limit), "deflection_limit": list(g.deflection_limit),
        "force_limit": [g.force_limit], "reach_limit": [g.reach_limit],
        "singular_jacobian": [g.singular_jacobian], "singular_coupling": [g.singular_coupling]}
    if g.G_r is not None and g.K_sv is not None:
        values["G_r"], values["K_sv"] = list(g.G_r), list(g.K_sv)
    return values


#: Below this, the damping's scale (trace/k)^(k-1) counts as zero (full damping): its
#: reciprocal stays finite (below 2^1000).
SCALE_FLOOR = 2.0**-1000


# ---- the law -------------------------------------------------------------------------------


def _col(b: StepBackend, items: Sequence[Scalar]) -> Mat:
    return b.matrix([[x] for x in items])


def _names(b: StepBackend, v: Mat, hint: str | None = None) -> Mat:
    """Column ``v`` held as values of the computation, named ``<hint>_<i>`` if a hint."""
    return b.name_matrix(v, [[None if hint is None else f"{hint}_{i}"]
                             for i in range(v.shape[0])])


def _name_rows(b: StepBackend, A: Mat, hint: str | None = None) -> Mat:
    """``A`` held as values of the computation, named ``<hint>_<i>_<j>`` if a hint."""
    return b.name_matrix(A, [[None if hint is None else f"{hint}_{i}_{j}"
                              for j in range(A.shape[1])] for i in range(A.shape[0])])


def _diag_right(b: StepBackend, A: Mat, d: Sequence[Scalar]) -> Mat:
    """``A diag(d)``."""
    return b.matrix([[A[i, j] * d[j] for j in range(A.shape[1])] for i in range(A.shape[0])])


def damped_pinv(b: StepBackend, A: Mat, sigma0: Scalar, hint: str) -> tuple[Mat, Any]:
    """The damped pseudo-inverse of ``A`` (r, c) as (c, r) (see :mod:`modelgen.control`) and
    the condition 'damping was active'; ``hint`` names the result ``<hint>_pinv_<i>_<j>``."""
    r, c = A.shape
    G = _name_rows(b, A @ A.T if r <= c else A.T @ A)
    k = G.shape[0]
    det = b.name(b.det(G, A), f"{hint}_gram_det")
    trace = sum(G[i, i] for i in range(k))
    scale = (trace / k) ** (k - 1)
    ref = b.name(sigma0**2 * scale, f"{hint}_gram_ref")
    # mu^2 = sigma0^2 max(0, 1 - det/ref) = max(0, sigma0^2 - det/scale): the reciprocal of
    # scale is taken beside det (no division after it, no branch); scale = 1 for one row.
    # A scale below SCALE_FLOOR (G about 0) is taken as SCALE_FLOOR, so that the reciprocal
    # stays finite: there det/scale <= trace/k is about 0 too, hence (nearly) full damping.
    if k == 1:
        mu2 = b.name(b.max(0, sigma0**2 - det), f"{hint}_mu2")
    else:
        inverse = b.name(1 / b.max(scale, SCALE_FLOOR))
        mu2 = b.name(b.max(0, sigma0**2 - det * inverse), f"{hint}_mu2")
    Gd = _name_rows(b, G + mu2 * b.eye(k))
    # A^T Gd^-1 = (Gd^-1 A)^T, Gd being symmetric
    pinv = _name_rows(b, b.solve(Gd, A).T if r <= c else b.solve(Gd, A.T), f"{hint}_pinv")
    return pinv, b.any([b.less(det, ref), b.equal(ref, 0)])


def _normal(b: StepBackend, p: Mat, t: Scalar) -> Mat:
    b.section("Eq. 22: the constraint normal n = grad phi / |grad phi| at p")
    grad = _names(b, _col(b, b.gradient([p[i, 0] for i in range(3)], t)), "grad_phi")
    return _names(b, grad / b.sqrt((grad.T @ grad)[0, 0]), "n")


def control_step(law: ControlLaw, b: StepBackend, v: StepValues) -> StepOutcome:
    """One step of ``law`` (the refusals excepted) on backend ``b``."""
    P = v.params
    nj = law.model.n_joints
    b.section("Eq. 22: the end-effector position p(theta, e) and j_theta = dp/dtheta, with the "
              "measured deflections")
    p, J = b.kinematics(v.theta, v.e)
    p, J = _names(b, p, "p"), _name_rows(b, J, "J_theta")
    n = _normal(b, p, v.t)

    b.section("Eq. 22: errors and integrators (forward Euler over the period; frozen while the "
              "previous command was saturated, clamped to integrator_limit)")
    gate = b.name(1 - v.saturated, "gate")
    rate = P["period"][0] * gate
    lim_p, lim_f, lim_e = (b.name(x, f"I_{k}_limit") for x, k in zip(P["integrator_limit"],
                                                                      "pfe", strict=True))
    err_p = _names(b, _col(b, v.p_d) - p, "err_p")
    err_f = b.name(v.f_d - v.f_n, "err_f")
    raw_p = [b.name(v.I_p[i] + rate * err_p[i, 0], f"raw_I_p_{i}") for i in range(3)]
    raw_f = b.name(v.I_f + rate * err_f, "raw_I_f")
    I_p = [b.name(b.clip(x, -lim_p, lim_p), f"next_I_p_{i}") for i, x in enumerate(raw_p)]
    I_f = b.name(b.clip(raw_f, -lim_f, lim_f), "next_I_f_0")
    clamped = [b.greater(b.abs(x), lim_p) for x in raw_p] + [b.greater(b.abs(raw_f), lim_f)]

    b.section("Eq. 22: theta_dot_t = j_theta^+ (I - n n^T) (K_tp (p_d - p) + K_ti I_p), with "
              "the damped pseudo-inverse of j_theta")
    motion = _names(b, _col(b, [P["K_tp"][i] * err_p[i, 0] + P["K_ti"][i] * I_p[i]
                                for i in range(3)]))
    v_t = _names(b, (b.eye(3) - n @ n.T) @ motion, "v_t")
    J_pinv, j_damped = damped_pinv(b, J, P["singular_jacobian"][0], "J_theta")
    theta_dot_t = _names(b, J_pinv @ v_t, "theta_dot_t")

    b.section("Eq. 22: theta_dot_f = Lambda^-1 j_theta^T n (K_fp (f_d - f_n) + K_fi I_f)")
    force = b.name(P["K_fp"][0] * err_f + P["K_fi"][0] * I_f, "force")
    Jn = _names(b, J.T @ n, "Jt_n")
    free = [bool(x) for x in law.free_joint_mask]
    # 1/Lambda beside the force (a constant where the parameters are): no division after it
    theta_dot_f = [b.name(Jn[i, 0] * force * b.name(1 / P["Lambda"][i]),
                          None if free[i] else f"theta_dot_f_{i}") for i in range(nj)]

    flags: dict[int, Any] = {STATUS_JACOBIAN_DAMPED: j_damped}
    theta_dot_e: list[Scalar] = [0] * nj
    next_I_e: list[Scalar] = []
    K_ep = None
    if law.has_suppression:
        theta_dot_e, next_I_e, K_ep, more, m_damped = _suppression(law, b, v, rate, lim_e)
        clamped += more
        flags[STATUS_COUPLING_DAMPED] = m_damped
    return _command(law, b, v, [theta_dot_t[i, 0] for i in range(nj)], theta_dot_f,
                    theta_dot_e, flags, clamped, {"I_p": I_p, "I_f": [I_f], "I_e": next_I_e},
                    K_ep)


def _suppression(law: ControlLaw, b: StepBackend, v: StepValues, rate: Scalar, lim_e: Scalar
                 ) -> tuple[list, list, Mat, list, Any]:
    """theta_dot_e (n_j,), the next I_e, K_ep, the 'clamped' and 'damped' conditions."""
    P, g = v.params, law.gains
    nj = law.model.n_joints
    fj, fe = [int(j) for j in law.free_joint_index], [int(i) for i in law.free_deflection_index]
    rows, mf = [nj + i for i in fe], len(fe)
    b.section("Eqs. 10, 13: M(theta) and g(theta) at zero deflection; e_0f = -K22f^-1 g2f "
              "and Delta e_f = e_f - e_0f")
    M, grav = b.rigid_dynamics(v.theta)
    M21f = _name_rows(b, b.matrix([[M[r, c] for c in fj] for r in rows]), "M21f")
    M22f = _name_rows(b, b.matrix([[M[r, c] for c in rows] for r in rows]), "M22f")
    K22f = law.free_stiffness
    K22f_inv = np.linalg.inv(K22f)
    e0f = [b.name(-sum(float(K22f_inv[i, k]) * grav[rows[k]] for k in range(mf)), f"e_0f_{i}")
           for i in range(mf)]
    de = [b.name(v.e[fe[i]] - e0f[i], f"Delta_e_f_{i}") for i in range(mf)]
    raw_e = [b.name(v.I_e[i] + rate * de[i], f"raw_I_e_{i}") for i in range(mf)]
    I_e = [b.name(b.clip(x, -lim_e, lim_e), f"next_I_e_{i}") for i, x in enumerate(raw_e)]
    clamped = [b.greater(b.abs(x), lim_e) for x in raw_e]

    b.section("Eqs. 16-19: K_ep = M21f^+ M22f K_v and K_ei = M21f^+ M22f K_p (or, law: full, "
              "M21f^+ (M22f K_p - K22f)), with the damped pseudo-inverse of M21f")
    M21_pinv, m_damped = damped_pinv(b, M21f, P["singular_coupling"][0], "M21f")
    B = _name_rows(b, M21_pinv @ M22f)
    K_ep = _name_rows(b, _diag_right(b, B, P["K_v"]), "K_ep")
    if g.law == "full":
        K_ei = _name_rows(b, M21_pinv @ (_diag_right(b, M22f, P["K_p"])
                                         - b.matrix(K22f.tolist())), "K_ei")
    else:
        K_ei = _name_rows(b, _diag_right(b, B, P["K_p"]), "K_ei")

    b.section("Eq. 18: theta_dot_e = K_ep Delta e_f + K_ei I_e on the free joints")
    te = b.name_matrix(K_ep @ _col(b, de) + K_ei @ _col(b, I_e),
                       [[f"theta_dot_e_{j}"] for j in fj])
    theta_dot_e: list[Scalar] = [0] * nj
    for k, j in enumerate(fj):
        theta_dot_e[j] = te[k, 0]
    return theta_dot_e, I_e, K_ep, clamped, m_damped


def _command(law: ControlLaw, b: StepBackend, v: StepValues, theta_dot_t: list,
             theta_dot_f: list, theta_dot_e: list, flags: dict[int, Any], clamped: list,
             next_state: dict[str, list], K_ep: Mat | None) -> StepOutcome:
    P, g = v.params, law.gains
    nj = law.model.n_joints
    free = [bool(x) for x in law.free_joint_mask]
    b.section("Eqs. 20-21: theta_dot_com = theta_dot_t + theta_dot_f (constrained joints) or "
              "+ theta_dot_e (free joints), clamped to +-theta_dot_limit")
    u = [b.name(theta_dot_t[i] + (theta_dot_e[i] if free[i] else theta_dot_f[i]), f"u_{i}")
         for i in range(nj)]
    lim = P["theta_dot_limit"]
    command = [b.name(b.clip(u[i], -lim[i], lim[i]), f"theta_dot_com_{i}") for i in range(nj)]
    # the next saturation flag, named, and the status bit read from it (one comparison)
    saturated = b.name(b.select(b.any([b.greater(b.abs(u[i]), lim[i]) for i in range(nj)]),
                                1, 0), "next_saturated_0")
    flags[STATUS_SATURATED] = b.greater(saturated, 0)
    flags[STATUS_INTEGRATOR_CLAMPED] = b.any(clamped)
    outputs: dict[str, list] = {
        "theta_dot_com": command, "theta_dot_t": theta_dot_t,
        "theta_dot_f": [0 if free[i] else theta_dot_f[i] for i in range(nj)],
        "theta_dot_e": [theta_dot_e[i] if free[i] else 0 for i in range(nj)]}
    if g.G_r is not None and g.K_sv is not None:
        b.section("Eq. 12: V_ref = G_r K_sv theta_dot_com")
        outputs["V_ref"] = [b.name(P["G_r"][i] * P["K_sv"][i] * command[i], f"V_ref_{i}")
                            for i in range(nj)]
    next_state = {**next_state, "saturated": [saturated]}
    return StepOutcome(outputs, next_state, flags, K_ep)


def input_bounds(b: StepBackend, v: StepValues) -> list[Any]:
    """The conditions under which finite inputs are plausible (all must hold, else
    :data:`~modelgen.control.STATUS_IMPLAUSIBLE_INPUT`): ``|theta_i| <= theta_limit_i``,
    ``|e_i| <= deflection_limit_i``, ``|f_n|, |f_d| <= force_limit``, ``|p_d| <=
    reach_limit`` (first per axis, so that the squares cannot overflow, then squared)."""
    P = v.params
    out = [b.less_equal(b.abs(x), lim) for x, lim in zip(v.theta, P["theta_limit"], strict=True)]
    out += [b.less_equal(b.abs(x), lim) for x, lim in zip(v.e, P["deflection_limit"],
                                                          strict=True)]
    force, reach = P["force_limit"][0], P["reach_limit"][0]
    out += [b.less_equal(b.abs(f), force) for f in (v.f_n, v.f_d)]
    out += [b.less_equal(b.abs(x), reach) for x in v.p_d]
    out.append(b.less_equal(b.square_sum(v.p_d), b.product(reach, reach)))
    return out
