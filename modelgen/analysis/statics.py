"""Statics of a flexible arm: one batched Newton solver over the kernels of
:mod:`modelgen.analysis.kernels`.

Every static problem of the package is the same iteration, :func:`solve`, on a batch of
configurations ``Q`` (N, n) (joints first, then the ``m`` deflections):

* the *deflections*, by Newton steps on the deflection rows of the static equations (paper
  Eqs. 9-10)::

      dV_e/de (q) + g_e(q) + j_phi_e(q)^T lambda(q) = 0,   lambda = f_n / |grad phi(p(q))|

  with the exact derivative ``K22 + d g_e / de`` (automatic differentiation) and, for a
  contact force ``f_n != 0``, the contact term's derivative by central differences; or held
  at their given values;
* the *joints*, when a surface ``phi(p, t) = 0`` is given, by minimum-norm Gauss-Newton steps
  (at most :data:`MAX_STEP` rad each) that bring the end-effector onto it, and with
  ``targets`` onto the point of the surface nearest each target; else held.

Both move together, one step each per iteration, for at most ``max_iter`` iterations; a
configuration stops when it has converged (or turned non-finite). On top of it:

* :func:`static_deflection`: the deflections at given joint angles under gravity and an
  optional contact force (paper Eqs. 9-10; exported as ``modelgen.static_deflection``);
* :func:`postures_on_constraint`: configurations brought onto a constraint (the samples of
  :func:`modelgen.analysis.decompose.decompose`);
* :func:`touching_posture`: the least-norm joint change that puts the end-effector on a
  surface (a plane wall) at zero force, the deflections static under gravity or held; raises
  :class:`TouchingPostureError` when it finds none (an unreachable wall).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import ConstraintError, ModelgenError
from .kernels import Kernels, kernels

if TYPE_CHECKING:  # pragma: no cover
    from ..model.numeric import Model
    from .constraint import Constraint

#: Distance to the surface ``|phi| / |grad phi|`` [m] counted as on it.
PHI_TOL = 1e-10
#: Static residual counted as zero, relative to the largest generalised force acting (gravity,
#: contact; at least 1) [N, N m].
STATIC_TOL = 1e-10
#: Path tracking error [m] counted as on the target.
TARGET_TOL = 1e-9
#: The largest joint step of one Gauss-Newton iteration [rad].
MAX_STEP = 0.3
#: Iterations of :func:`solve` by default.
MAX_ITER = 60
#: Distance to the wall [m] within which :func:`touching_posture` counts as touching.
TOUCH_TOL = 1e-13
#: Iterations of :func:`touching_posture` by default.
TOUCH_MAX_ITER = 30

_FD_STEP = 1e-7        # central-difference step of the contact term's derivative [m, rad]


class StaticsError(ModelgenError):
    """A static problem (deflections, a posture on a surface) has no solution found."""


class StaticDeflectionError(StaticsError):
    """The static deflection (paper Eqs. 9-10) could not be found."""


class TouchingPostureError(StaticsError):
    """No posture touching the wall at zero force was found near the given joint angles."""


class StaticsInputError(StaticsError, ValueError):
    """Bad input to a statics function (e.g. the wrong number of joint angles)."""


@dataclass(frozen=True)
class StaticSolution:
    """What :func:`solve` found: the configurations ``q`` (N, n), which converged (N,) bool,
    the distance to the surface ``|phi| / |grad phi|`` (N,) [m] (0 without a surface), the
    largest static residual (N,) [N, N m] (0 with the deflections held) and the iterations
    used."""

    q: np.ndarray
    converged: np.ndarray
    distance: np.ndarray
    residual: np.ndarray
    iterations: int


@dataclass(frozen=True)
class _Problem:
    """The fixed data of one :func:`solve` call."""

    kern: Kernels
    surface: Constraint | None
    targets: np.ndarray | None
    static: bool
    contact: Constraint | None
    f_n: float
    t: float
    phi_tol: float
    static_tol: float
    target_tol: float


def solve(kern: Kernels, Q: Any, *, surface: Constraint | None = None,
          targets: Any = None, static: bool = True, contact: Constraint | None = None,
          f_n: float = 0.0, t: float = 0.0, max_iter: int = MAX_ITER,
          phi_tol: float = PHI_TOL, static_tol: float = STATIC_TOL,
          target_tol: float = TARGET_TOL, max_step: float = MAX_STEP) -> StaticSolution:
    """Solve the statics at each row of ``Q`` (N, n), starting from it (see the module text).

    ``surface``: the joints bring the end-effector onto ``phi = 0`` (None: joints held);
    ``targets`` (N, 3) [m]: onto the surface point nearest each; ``static``: the deflections
    solve the static equations (else held); ``contact`` and ``f_n`` [N]: the normal force
    acting through that constraint (``f_n > 0`` pushes along ``-n``); ``t`` [s] the time of
    rheonomous constraints. At most ``max_iter`` iterations (bounded)."""
    Q = np.array(Q, dtype=float, ndmin=2)
    N, nj = len(Q), kern.nj
    prob = _Problem(kern, surface, None if targets is None else np.asarray(targets, float),
                    static and kern.m > 0, contact if f_n != 0.0 else None, float(f_n), t,
                    phi_tol, static_tol, target_tol)
    active = np.ones(N, dtype=bool)
    converged = np.zeros(N, dtype=bool)
    dist = np.full(N, np.inf if surface is not None else 0.0)
    resid = np.zeros(N)
    scale: np.ndarray | None = None
    iteration = 0
    for iteration in range(max(int(max_iter), 0) + 1):
        idx = np.flatnonzero(active)
        if idx.size == 0:
            break
        Qa = Q[idx]
        finite = np.all(np.isfinite(Qa), axis=1)
        ok = finite.copy()
        if surface is not None:
            s_ok, s_finite, dist[idx], rows, rhs = _surface_terms(prob, Qa, idx)
            ok &= s_ok
            finite &= s_finite
        if prob.static:
            res, dres, load = _static_terms(prob, Qa)
            if scale is None:
                scale = np.ones(N)
                scale[idx] = np.maximum(1.0, load)
            with np.errstate(invalid="ignore"):
                resid[idx] = np.abs(res).max(axis=1)
            finite &= np.isfinite(resid[idx])
            ok &= resid[idx] <= static_tol * scale[idx]
        ok &= finite
        converged[idx] = ok
        if iteration == max_iter:
            break
        active[idx[ok | ~finite]] = False
        sel = np.flatnonzero(~ok & finite)
        if surface is not None:
            Q[idx[sel], :nj] += _joint_step(rows[sel], rhs[sel], max_step)
        if prob.static:
            Q[idx[sel], nj:] += _deflection_step(dres[sel], res[sel])
    return StaticSolution(Q, converged, dist, resid, iteration)


def _surface_terms(prob: _Problem, Qa: np.ndarray, idx: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """For the rows ``Qa`` (rows ``idx`` of the batch): on the surface (and target) (K,),
    finite (K,), distance (K,) [m], and the Gauss-Newton rows (K, r, n_joints) and right-hand
    sides (K, r) of the joint step."""
    assert prob.surface is not None
    nj = prob.kern.nj
    p, J = prob.kern.kinematics(Qa)
    with np.errstate(all="ignore"):
        phi = prob.surface.value(p, prob.t)
        grad = prob.surface.gradient(p, prob.t)
        gnorm = np.linalg.norm(grad, axis=1)
        d = np.abs(phi) / gnorm
    finite = np.isfinite(d) & (gnorm > 1e-14)
    d = np.where(finite, d, np.inf)
    ok = d <= prob.phi_tol
    rows = np.einsum("ni,nij->nj", grad, J[:, :, :nj])[:, None, :]
    rhs = -phi[:, None]
    if prob.targets is not None:
        normal = grad / np.where(gnorm > 0, gnorm, 1.0)[:, None]
        proj = np.eye(3)[None] - normal[:, :, None] * normal[:, None, :]
        err = np.einsum("nij,nj->ni", proj, prob.targets[idx] - p)
        ok &= np.linalg.norm(err, axis=1) <= prob.target_tol
        rows = np.concatenate([np.einsum("nij,njk->nik", proj, J[:, :, :nj]), rows], axis=1)
        rhs = np.concatenate([err, rhs], axis=1)
    return ok, finite, d, rows, rhs


def _static_terms(prob: _Problem, Qa: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The static residual of the deflection rows (K, m), its derivative in the deflections
    (K, m, m) and the largest generalised force acting per row (K,) (gravity, contact)."""
    res, dres, grav = prob.kern.static(Qa)
    load = np.abs(grav).max(axis=1, initial=0.0)
    if prob.contact is None:
        return res, dres, load
    c = _contact_force(prob, Qa)
    nj, m = prob.kern.nj, prob.kern.m
    dres = dres.copy()
    for k in range(m):
        step = np.zeros(prob.kern.n)
        step[nj + k] = _FD_STEP
        dres[:, :, k] += (_contact_force(prob, Qa + step) - _contact_force(prob, Qa - step)) \
            / (2 * _FD_STEP)
    return res + c, dres, np.maximum(load, np.abs(c).max(axis=1, initial=0.0))


def _contact_force(prob: _Problem, Q: np.ndarray) -> np.ndarray:
    """The contact term of the deflection rows ``j_phi_e^T lambda`` (K, m) [N, N m]."""
    assert prob.contact is not None
    nj = prob.kern.nj
    p, J = prob.kern.kinematics(Q)
    grad = prob.contact.gradient(p, prob.t)
    norm = np.linalg.norm(grad, axis=1)
    if np.any(~(norm >= 1e-14)):
        raise ConstraintError(f"constraint {prob.contact.expression!r}: grad phi vanishes "
                              "at the end-effector")
    return np.einsum("ni,nij->nj", grad, J[:, :, nj:]) * (prob.f_n / norm)[:, None]


def _joint_step(rows: np.ndarray, rhs: np.ndarray, max_step: float) -> np.ndarray:
    """Minimum-norm Gauss-Newton joint steps (K, n_joints), each at most ``max_step`` [rad]."""
    with np.errstate(all="ignore"):
        dtheta = np.einsum("nij,nj->ni", np.linalg.pinv(rows, rcond=1e-10), rhs)
    size = np.linalg.norm(dtheta, axis=1)
    return dtheta * np.minimum(1.0, max_step / np.maximum(size, 1e-300))[:, None]


def _deflection_step(dres: np.ndarray, res: np.ndarray) -> np.ndarray:
    """Newton steps of the deflections (K, m) (least squares where the derivative is
    singular)."""
    try:
        return np.linalg.solve(dres, -res[:, :, None])[:, :, 0]
    except np.linalg.LinAlgError:
        return np.einsum("nij,nj->ni", np.linalg.pinv(dres), -res)


# --------------------------------------------------------------------------------------------
# The problems the package solves
# --------------------------------------------------------------------------------------------


def _joint_angles(model: Model, theta: Any) -> np.ndarray:
    theta = np.asarray(theta, dtype=float).reshape(-1)
    if theta.shape != (model.n_joints,):
        raise StaticsInputError(f"expected {model.n_joints} joint angles {model.joint_names}, "
                                f"got {theta.shape}")
    return theta


def static_deflection(model: Model, theta: Any, *, constraint: Constraint | None = None,
                      f_n: float = 0.0, t: float = 0.0, e0: Any = None, tol: float = 1e-12,
                      max_iter: int = 50) -> np.ndarray:
    """Static deflections ``e_0`` at joint angles ``theta`` (paper Eqs. 9-10).

    Solves ``dV_e/de + g_2 + j_phi_e^T lambda = 0`` for the deflections with the joints held
    (``K22 e + g2(theta, e) + j_phi_e^T lambda = 0`` for the lumped cantilever model, nonlinear
    in ``e`` when the tip slope turns the distal links) by :func:`solve`.

    Parameters
    ----------
    model : Model
    theta : array_like, shape (n_joints,)
        Joint angles [rad].
    constraint : Constraint, optional
        Needed when ``f_n != 0``.
    f_n : float
        Normal contact force [N]; ``f_n > 0`` pushes the end-effector along ``-n`` (out of the
        environment). 0 gives the deflection under gravity alone (Eq. 10).
    t : float
        Time [s] for rheonomous constraints.
    e0 : array_like, shape (m,), optional
        Starting guess (default zeros).
    tol : float
        Convergence tolerance on the residual, relative to the largest generalised force
        acting (gravity, contact) [N, N m].
    max_iter : int
        The most Newton steps.

    Returns
    -------
    numpy.ndarray, shape (m,)
        The deflections, ordered as ``model.deflection_names`` [m, rad].

    Raises
    ------
    StaticDeflectionError
        Newton's method did not converge (e.g. a link too soft to carry its load).
    """
    nj, m = model.n_joints, model.n - model.n_joints
    theta = _joint_angles(model, theta)
    f_n = float(f_n)
    if f_n != 0.0 and constraint is None:
        raise ConstraintError("a contact force f_n needs a constraint")
    if m == 0:
        return np.zeros(0)
    e = np.zeros(m) if e0 is None else np.asarray(e0, dtype=float).reshape(m)
    sol = solve(kernels(model), np.concatenate([theta, e]), contact=constraint, f_n=f_n, t=t,
                max_iter=max_iter, static_tol=tol)
    if not sol.converged[0]:
        raise StaticDeflectionError(
            f"static deflection of {model.arm.name!r} at theta = "
            f"{np.round(theta, 6).tolist()} rad (f_n = {f_n} N) did not converge in "
            f"{max_iter} Newton steps; residual {float(sol.residual[0]):.3g}: is a link too "
            "soft for its load?")
    return sol.q[0, nj:].copy()


def postures_on_constraint(model: Model, constraint: Constraint, Q: Any, t: float = 0.0, *,
                           static: bool = True, targets: Any = None,
                           max_iter: int = MAX_ITER) -> StaticSolution:
    """Bring each row of ``Q`` (N, n) onto ``phi = 0`` by least-norm joint steps (with
    ``targets`` (N, 3) [m], onto the surface point nearest each), the deflections static under
    gravity when ``static`` else held. Rows that do not converge are flagged, not raised."""
    return solve(kernels(model), Q, surface=constraint, targets=targets, static=static, t=t,
                 max_iter=max_iter)


def touching_posture(model: Model, constraint: Constraint, theta: Any, *,
                     deflections: Any = None, t: float = 0.0,
                     max_iter: int = TOUCH_MAX_ITER, tol: float = TOUCH_TOL) -> np.ndarray:
    """A rest posture on the surface ``phi = 0`` (a plane wall: zero contact force) close to
    the joint angles ``theta`` (n_joints,) [rad]: the least-norm joint change that puts the
    end-effector on it, within ``tol`` [m].

    The deflections are static under gravity, or held at ``deflections`` (m,) when given.
    Returns q (n,). Raises :class:`TouchingPostureError` when no such posture is found in
    ``max_iter`` iterations (a surface out of reach, or joints that cannot move the
    end-effector across it)."""
    m = model.n - model.n_joints
    theta = _joint_angles(model, theta)
    held = deflections is not None
    e = np.asarray(deflections, dtype=float).reshape(-1) if held else np.zeros(m)
    if e.shape != (m,):
        raise StaticsInputError(f"expected {m} deflections {model.deflection_names}, got "
                                f"{e.shape}")
    sol = solve(kernels(model), np.concatenate([theta, e]), surface=constraint, static=not held,
                t=t, max_iter=max_iter, phi_tol=tol, static_tol=1e-12)
    if not sol.converged[0]:
        raise TouchingPostureError(
            f"no posture of {model.arm.name!r} touching phi = {constraint.expression} = 0 "
            f"found near {_joint_values(model, theta)}: after "
            f"{max_iter} iterations the end-effector is {float(sol.distance[0]):.3g} m from "
            f"it (static residual {float(sol.residual[0]):.3g}). Is the wall within reach of "
            "the arm, and can the joints move the end-effector across it?")
    return sol.q[0].copy()


def _joint_values(model: Model, theta: np.ndarray) -> str:
    """``theta1 30 deg, slide 0.1 m``: each joint's value in its unit (degrees for angles)."""
    parts = []
    for joint, value in zip(model.arm.joints, theta, strict=True):
        text = (f"{value:.4g} m" if joint.unit == "m"
                else f"{math.degrees(value):.4g} deg")
        parts.append(f"{joint.name} {text}")
    return ", ".join(parts)


__all__ = [
    "MAX_ITER", "MAX_STEP", "PHI_TOL", "STATIC_TOL", "TARGET_TOL", "TOUCH_MAX_ITER",
    "TOUCH_TOL", "StaticDeflectionError", "StaticSolution", "StaticsError", "StaticsInputError",
    "TouchingPostureError", "postures_on_constraint", "solve", "static_deflection",
    "touching_posture",
]
