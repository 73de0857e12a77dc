"""The plant at rest: the static equations with the wall and the drives' torques, the static
deflections and the posture touching the wall.

:func:`static_equilibrium` solves the full static equations of the plant (joints and
deflections, the wall's penalty spring, the drives' torques at rest) by Newton's method (a
finite-difference Jacobian, kept while it converges, and halved steps), and with SciPy's
``hybr`` where Newton does not converge; the deflections alone (:func:`static_deflections`)
and the touching posture (:func:`touching_posture`) are the solver of
:mod:`modelgen.analysis.statics`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..analysis import statics
from ..model.numeric import Model
from .wall import Wall, generalised_wall_force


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
    tol : relative tolerance on the solution's last step (Newton's, or
        scipy.optimize.root's 'hybr' where Newton does not converge).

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

    q = newton_root(fun, x0, tol=tol)
    message = "Newton's method converged"
    if q is None:
        from scipy import optimize

        sol = optimize.root(fun, x0, method="hybr", tol=tol)
        q, message = sol.x, sol.message if not sol.success else ""
    residual = float(np.linalg.norm(static_residual(model, wall, q, joint_torque_fn)))
    if message and residual > 1e-6:
        raise RuntimeError(f"static equilibrium not found: {message} "
                           f"(residual {residual:.3g})")
    p = model.end_effector_position(q)
    f_n = wall.normal_force(p) if wall is not None else 0.0
    tau = (np.asarray(joint_torque_fn(q), dtype=float).reshape(-1) if joint_torque_fn
           else np.zeros(nj))
    return StaticEquilibrium(q=q, p=p, f_n=f_n, tau=tau, residual=residual)


#: The most iterations (each one residual, plus n for a new Jacobian) Newton's method takes.
NEWTON_MAX_ITER = 60


def newton_root(fun: Callable[[np.ndarray], np.ndarray], x0: np.ndarray, *, tol: float = 1e-10,
                max_iter: int = NEWTON_MAX_ITER) -> np.ndarray | None:
    """A root of ``fun`` (n,) -> (n,) near ``x0`` (n,) by Newton's method, or None where it
    does not converge within ``max_iter`` iterations.

    The Jacobian is a forward difference (steps of sqrt(eps) relative, 1e-3 at least in
    magnitude), kept from step to step while the residual at least halves (the chord method)
    and formed anew otherwise; a step that does not lower the residual is halved (at most 20
    times). Converged when the last step is within ``tol`` of the solution's size
    (``|dx| <= tol (|x| + tol)``, MINPACK's test) or the residual is exactly zero."""
    x = np.array(x0, dtype=float).reshape(-1)
    r = np.asarray(fun(x), dtype=float)
    norm = float(np.linalg.norm(r))
    jacobian = None
    for _ in range(max_iter):
        if not math.isfinite(norm):
            return None
        if norm == 0.0:
            return x
        if jacobian is None:
            jacobian = _forward_jacobian(fun, x, r)
        try:
            dx = np.linalg.solve(jacobian, -r)
        except np.linalg.LinAlgError:
            return None
        for _halving in range(20):
            x_new = x + dx
            r_new = np.asarray(fun(x_new), dtype=float)
            norm_new = float(np.linalg.norm(r_new))
            if norm_new < norm:
                break
            dx = 0.5 * dx
        else:
            return None
        if norm_new > 0.5 * norm:
            jacobian = None  # slow progress: a fresh Jacobian at the next iterate
        x, r, norm = x_new, r_new, norm_new
        if float(np.linalg.norm(dx)) <= tol * (float(np.linalg.norm(x)) + tol):
            return x
    return None


def _forward_jacobian(fun: Callable[[np.ndarray], np.ndarray], x: np.ndarray,
                      r: np.ndarray) -> np.ndarray:
    """d fun / dx at ``x`` (fun(x) = ``r``) by forward differences, shape (n, n)."""
    jacobian = np.empty((r.size, x.size))
    for j in range(x.size):
        h = math.sqrt(np.finfo(float).eps) * max(abs(x[j]), 1e-3)
        shifted = x.copy()
        shifted[j] += h
        jacobian[:, j] = (np.asarray(fun(shifted), dtype=float) - r) / (shifted[j] - x[j])
    return jacobian


def static_deflections(model: Model, theta: Any, e_guess: Any = None) -> np.ndarray:
    """Deflections at rest under gravity alone for fixed joint angles ``theta`` (n_joints,)
    [rad]: the elastic rows ``g_e(q) + dV_e/de = 0`` (paper Eq. 10 for every deflection), shape
    (m,) [m, rad], from the starting guess ``e_guess`` (m,) (default zeros).

    :func:`modelgen.analysis.statics.static_deflection` without contact; raises its
    :class:`~modelgen.analysis.statics.StaticDeflectionError` when it does not converge."""
    return statics.static_deflection(model, theta, e0=e_guess)


def touching_posture(model: Model, wall: Wall, theta: Any, *, deflections: Any = None,
                     iterations: int = statics.TOUCH_MAX_ITER) -> np.ndarray:
    """A rest posture touching ``wall`` with zero force, close to the joint angles ``theta``
    (n_joints,) [rad]. Returns q (n,).

    The deflections are at their static values under gravity, or held at ``deflections`` (m,)
    when given; the joints get the smallest (least-norm) correction that puts the end-effector
    on the wall plane, ``n . p(q) = offset`` (:func:`modelgen.analysis.statics.
    touching_posture`, at most ``iterations`` iterations). Raises
    :class:`~modelgen.analysis.statics.TouchingPostureError` when the wall is out of reach."""
    return statics.touching_posture(model, wall.constraint(), theta, deflections=deflections,
                                    max_iter=iterations)


__all__ = ["NEWTON_MAX_ITER", "StaticEquilibrium", "newton_root", "static_deflections",
           "static_equilibrium", "static_residual", "touching_posture"]
