"""The plant's parametric right-hand side: one CasADi SX expression per (model, drive
structure), the numbers that vary from run to run (the held command, the servo gains, the
wall) being inputs (:func:`plant_parameters`); what :mod:`modelgen.sim.plant` compiles or
interprets and :mod:`modelgen.sim.linear_plant` differentiates."""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

from ..model.numeric import Model
from .drive import Drive
from .plant_library import PlantEquations
from .wall import WALL_PARAMETERS, Wall, contact_terms, wall_parameters

#: A joint without an effort limit saturates at this torque [N m] (or force [N]): never
#: reached; the plant's parameters must be finite numbers.
NO_EFFORT_LIMIT = 1e30
#: The joint speed [rad/s or m/s] below which a joint's Coulomb friction is linear in the
#: speed (as the wall's friction band: the paper's +-0.001 m/s).
JOINT_FRICTION_BAND = 1e-3


def joint_parameters(model: Model) -> np.ndarray:
    """The joints' numbers of the plant, shape (3 n_joints + 1,): the viscous damping b
    [N m s/rad or N s/m], the Coulomb friction torque tau_c [N m or N] and the drive's effort
    limit [N m or N] of each moving joint (``model.joint_names`` order; from the description
    or URDF, 0, 0 and :data:`NO_EFFORT_LIMIT` where not given), then
    :data:`JOINT_FRICTION_BAND`."""
    joints = {j.name: j for j in model.arm.joints}
    chosen = [joints[name] for name in model.joint_names]
    return np.array([j.damping for j in chosen] + [j.friction for j in chosen]
                    + [NO_EFFORT_LIMIT if j.effort_limit is None else j.effort_limit
                       for j in chosen] + [JOINT_FRICTION_BAND])


def plant_parameters(model: Model, wall: Wall | None, drive: Drive) -> np.ndarray:
    """The plant's parameter vector, shape (5 n_joints + 8,): ``[u (n_j), Lambda (n_j)
    [N m s/rad], the wall's numbers (7, see :data:`~modelgen.sim.wall.WALL_PARAMETERS`), the
    joints' numbers (3 n_j + 1, see :func:`joint_parameters`)]``, the command ``u`` [rad/s]
    left zero (it is set every sample)."""
    nj = model.n_joints
    return np.concatenate([np.zeros(nj), drive.gain_vector(model), wall_parameters(wall),
                           joint_parameters(model)])


def drive_torques(u: ca.SX, lam: ca.SX, rates: ca.SX, joints: ca.SX) -> ca.SX:
    """The torques [N m, or N] on the joints, shape (n_j,): the velocity servo's
    ``Lambda (u - theta_dot)`` (paper Eq. 11) held within the effort limit, less the joint's
    viscous damping ``b theta_dot`` and its Coulomb friction
    ``tau_c theta_dot / max(|theta_dot|, band)``; ``joints`` as :func:`joint_parameters`."""
    nj = u.numel()
    b, tau_c, limit, band = joints[:nj], joints[nj:2 * nj], joints[2 * nj:3 * nj], joints[-1]
    servo = ca.fmin(ca.fmax(lam * (u - rates), -limit), limit)
    speed = ca.sqrt(ca.fmax(rates * rates, band ** 2))
    return servo - b * rates - tau_c * rates / speed


def plant_equations(model: Model, ideal: bool) -> PlantEquations:
    """The SX right-hand side of the plant (paper Eqs. 2-3 with Eq. 11 and Eq. 25)::

        M qdd = tau + J_ee^T (F + F_f) - h - g - dV_e/dq - D qd

    ``tau`` the servo's torques within the effort limits, less the joints' damping and
    friction (:func:`drive_torques`; the ideal drive has none: its joints follow the command).

    ``D`` is the model's damping matrix where it has one (zero otherwise); for the ideal drive
    only the deflection rows are integrated, the joint rates being the command."""
    f = model.functions
    n, nj = model.n, model.n_joints
    u = ca.SX.sym("u", nj)
    lam = ca.SX.sym("Lambda", nj)
    wall_p = ca.SX.sym("wall", len(WALL_PARAMETERS))
    joints_p = ca.SX.sym("joints", 3 * nj + 1)
    p = ca.vertcat(u, lam, wall_p, joints_p)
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
        # d edd/dx = M_ee^-1 (dr_e/dx - d(M_ee a)/dx |a=edd)
        nx = x.numel()
        if n > nj:
            a = ca.SX.sym("a", n - nj)
            lhs = ca.mtimes(M_e, a)
            sol = _spd_solve(M_e, ca.substitute(ca.jacobian(r_e, x) - ca.jacobian(lhs, x),
                                                a, edd))
        else:  # a rigid arm: nothing but the joints, which follow the command
            sol = ca.SX(0, nx)
        jac_x = ca.vertcat(ca.SX.zeros(nj, nx), ca.horzcat(ca.SX.zeros(n - nj, n),
                                                          ca.SX.eye(n - nj)), sol)
    else:
        tau = ca.vertcat(drive_torques(u, lam, qd[:nj], joints_p), ca.SX.zeros(n - nj))
        r = tau + rhs
        qdd = _spd_solve(M, r)
        ode = ca.vertcat(qd, qdd)
        a = ca.SX.sym("a", n)
        lhs = ca.mtimes(M, a)
        sol = _spd_solve(M, ca.substitute(ca.jacobian(r, x) - ca.jacobian(lhs, x), a, qdd))
        jac_x = ca.vertcat(ca.horzcat(ca.SX.zeros(n, n), ca.SX.eye(n)), sol)
    return PlantEquations(x, p, ode, jac_x, q, position, normal_force)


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


__all__ = ["JOINT_FRICTION_BAND", "NO_EFFORT_LIMIT", "joint_parameters", "drive_torques",
           "plant_equations", "plant_parameters"]
