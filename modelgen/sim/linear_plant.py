"""The plant of the sampled loop linearized: the Jacobians of the velocity-servo plant's
CasADi right-hand side and sensing (:mod:`modelgen.sim.plant_rhs`) at a state and command,
and their zero-order-hold discretization over one period (see
:mod:`modelgen.sim.linearize`)."""

from __future__ import annotations

import weakref
from typing import Any

import casadi as ca
import numpy as np
from scipy import linalg

from ..model.numeric import Model
from .drive import Drive, DriveKind
from .linearization import LinearizationError
from .plant_rhs import plant_equations, plant_parameters
from .wall import Wall

_PLANT_LINEAR: weakref.WeakKeyDictionary[Model, ca.Function] = weakref.WeakKeyDictionary()


def _plant_function(model: Model) -> ca.Function:
    """``(x, p) -> (xdot, A, B, y, C)`` of the velocity-servo plant, built once per model."""
    found = _PLANT_LINEAR.get(model)
    if found is not None:
        return found
    eq = plant_equations(model, False)
    u = eq.p[:model.n_joints]
    y = ca.vertcat(eq.q, eq.normal_force)
    fn = ca.Function("modelgen_plant_linear", [eq.x, eq.p],
                     [eq.ode, eq.jac_x, ca.jacobian(eq.ode, u), y, ca.jacobian(y, eq.x)],
                     ["x", "p"], ["xdot", "A", "B", "y", "C"])
    _PLANT_LINEAR[model] = fn
    return fn


def check_drive(drive: Drive) -> None:
    """Refuse the ideal servo (:class:`LinearizationError`): its velocity jump at each sample
    is not covered."""
    if drive.kind is DriveKind.IDEAL:
        raise LinearizationError("drive.type: ideal: the linearization covers the velocity "
                                 "servo (Eq. 11) and the free drive, not the ideal servo's "
                                 "velocity jump at each sample")


def plant_linearization(model: Model, wall: Wall | None, drive: Drive, x: Any, u: Any
                        ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The continuous plant's ``A`` (2n, 2n), ``B`` (2n, n_j), ``C`` (n + 1, 2n), ``D``
    (n + 1, n_j) at the state ``x = [q; qd]`` and command ``u`` (n_j,) [rad/s]; outputs
    ``[q; f_n]``. The velocity-servo or free drive only."""
    check_drive(drive)
    p = plant_parameters(model, wall, drive)
    p[:model.n_joints] = np.asarray(u, dtype=float).reshape(-1)
    out = _plant_function(model)(np.asarray(x, dtype=float).reshape(-1), p)
    A, B, C = (np.array(out[i], dtype=float) for i in (1, 2, 4))
    return A, B, C, np.zeros((C.shape[0], B.shape[1]))


def discretize(A: np.ndarray, B: np.ndarray, period: float) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order-hold discretization over ``period`` [s]: ``Phi = expm(A T)`` and
    ``Gamma = int_0^T expm(A s) ds B`` from one exponential of ``[[A, B], [0, 0]] T``."""
    nx, nu = B.shape
    M = np.zeros((nx + nu, nx + nu))
    M[:nx, :nx], M[:nx, nx:] = A, B
    E = linalg.expm(M * period)
    return E[:nx, :nx], E[:nx, nx:]


__all__ = ["check_drive", "discretize", "plant_linearization"]
