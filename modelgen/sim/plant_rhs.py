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


def plant_parameters(model: Model, wall: Wall | None, drive: Drive) -> np.ndarray:
    """The plant's parameter vector, shape (2 n_joints + 7,): ``[u (n_j), Lambda (n_j)
    [N m s/rad], the wall's numbers (7, see :data:`~modelgen.sim.wall.WALL_PARAMETERS`)]``, the
    command ``u`` [rad/s] left zero (it is set every sample)."""
    nj = model.n_joints
    return np.concatenate([np.zeros(nj), drive.gain_vector(model), wall_parameters(wall)])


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
        tau = ca.vertcat(lam * (u - qd[:nj]), ca.SX.zeros(n - nj))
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


__all__ = ["plant_equations", "plant_parameters"]
