"""The plant at rest: the static equations with the wall and the drives' torques, the static
deflections and the posture touching the wall.

:func:`static_equilibrium` solves the full static equations of the plant (joints and
deflections, the wall's penalty spring, the drives' torques at rest) with SciPy's ``hybr``;
the deflections alone (:func:`static_deflections`) and the touching posture
(:func:`touching_posture`) are the solver of :mod:`modelgen.analysis.statics`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import optimize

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


__all__ = ["StaticEquilibrium", "static_deflections", "static_equilibrium", "static_residual",
           "touching_posture"]
