"""The controller of the sampled loop linearized: the names of its state, the law's step and
its Jacobians on CasADi scalars (:mod:`modelgen.control.casadi_step`), and the directions of
its state that reach the command (the others, integrators that cannot act, are left out; see
:mod:`modelgen.sim.linearize`)."""

from __future__ import annotations

import weakref
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from ..control.casadi_step import casadi_step

#: Below this (relative to the largest singular value, and at least absolutely) a direction
#: of the controller state is unobservable in the command.
OBSERVABILITY_TOLERANCE = 1e-9


def controller_state_names(law: Any) -> tuple[str, ...]:
    """The names of the controller's state: ``I_p_x``, ``I_p_y``, ``I_p_z``, ``I_f``, then
    ``I_e_<free deflection>``."""
    defl = law.model.deflection_names
    return ("I_p_x", "I_p_y", "I_p_z", "I_f",
            *(f"I_e_{defl[i]}" for i in law.free_deflection_index))


@dataclass(frozen=True)
class _ControllerJacobians:
    u: np.ndarray           # (nj,)
    z_next: np.ndarray      # (nz,)
    Du_y: np.ndarray        # (nj, ny)
    Du_z: np.ndarray        # (nj, nz)
    Du_r: np.ndarray        # (nj, 4)
    Dz_y: np.ndarray        # (nz, ny)
    Dz_z: np.ndarray        # (nz, nz)
    Dz_r: np.ndarray        # (nz, 4)


_LINEAR_STEPS: weakref.WeakKeyDictionary[Any, ca.Function] = weakref.WeakKeyDictionary()


def _controller_function(law: Any) -> ca.Function:
    """``(y, z, r, t) -> (u, z+, du/dy, du/dz, du/dr, dz+/dy, dz+/dz, dz+/dr)``."""
    cached = _LINEAR_STEPS.get(law)
    if cached is not None:
        return cached
    step = casadi_step(law)
    f, sizes = step.function, step.sizes
    nj, m, mf = sizes["theta"], sizes["e"], sizes["I_e"]
    y = ca.SX.sym("y", nj + m + 1)
    z = ca.SX.sym("z", 4 + mf)
    r = ca.SX.sym("r", 4)
    t = ca.SX.sym("t")
    u, ip, i_f, ie = f(y[:nj], y[nj:nj + m], y[nj + m], r[:3], r[3], t, z[:3], z[3], z[4:], 0)
    zn = ca.vertcat(ip, i_f, ie)
    jac = ca.Function("linear_step", [y, z, r, t],
                      [u, zn, ca.jacobian(u, y), ca.jacobian(u, z), ca.jacobian(u, r),
                       ca.jacobian(zn, y), ca.jacobian(zn, z), ca.jacobian(zn, r)])
    _LINEAR_STEPS[law] = jac
    return jac


def controller_jacobians(law: Any, y: Any, z: Any, r: Any, t: float) -> _ControllerJacobians:
    """The law's step and its Jacobians at the measurement ``y = [theta; e; f_n]``, state
    ``z``, references ``r = [p_d; f_d]`` and time ``t`` [s] (not saturated)."""
    out = _controller_function(law)(np.asarray(y, dtype=float), np.asarray(z, dtype=float),
                                    np.asarray(r, dtype=float), float(t))
    arr = [np.array(o, dtype=float) for o in out]
    return _ControllerJacobians(arr[0].reshape(-1), arr[1].reshape(-1), *arr[2:])


def observable_basis(Az: np.ndarray, Cz: np.ndarray, names: tuple[str, ...]
                     ) -> tuple[np.ndarray, tuple[str, ...], tuple[str, ...]]:
    """The controller-state directions that reach the command: rows ``V`` (r, nz), orthonormal,
    spanning the observable subspace of ``(Az, Cz)``, their names, and the names of the
    states left out. A coordinate direction in that subspace keeps its state's name."""
    nz = Az.shape[0]
    if nz == 0:
        return np.zeros((0, 0)), (), ()
    blocks, power = [], Cz.copy()
    for _ in range(nz):
        blocks.append(power)
        power = power @ Az
    obs = np.vstack(blocks)
    _, s, vh = np.linalg.svd(obs)
    tol = OBSERVABILITY_TOLERANCE * max(1.0, float(s[0]) if s.size else 0.0)
    rank = int(np.sum(s > tol))
    V = vh[:rank]
    proj = V.T @ V
    coordinate = [i for i in range(nz) if np.linalg.norm(proj[:, i] - np.eye(nz)[:, i]) < 1e-9]
    if len(coordinate) == rank:
        V = np.eye(nz)[coordinate]
        kept = tuple(names[i] for i in coordinate)
        inert = tuple(n for i, n in enumerate(names) if i not in coordinate)
    else:
        kept = tuple(_combination(row, names) for row in V)
        inert = tuple(_combination(row, names) for row in complement(V, nz))
    return V, kept, inert


def _combination(row: np.ndarray, names: tuple[str, ...]) -> str:
    """A direction of the controller state as text, e.g. ``0.707 I_e_dz3 - 0.707 I_e_dz5``
    (terms below 1e-3 left out)."""
    row = row * (1.0 if row[np.argmax(np.abs(row))] > 0 else -1.0)
    terms = [(c, n) for c, n in zip(row, names, strict=True) if abs(c) >= 1e-3]
    text = " ".join(f"{'-' if c < 0 else '+'} {abs(c):.3g} {n}" for c, n in terms)
    return text[2:] if text.startswith("+ ") else text


def complement(V: np.ndarray, nz: int) -> np.ndarray:
    """Orthonormal rows spanning the complement of the rows of ``V`` (r, nz)."""
    if nz == 0:
        return np.zeros((0, 0))
    if V.shape[0] == 0:
        return np.eye(nz)
    _, _, vh = np.linalg.svd(V, full_matrices=True)
    return vh[V.shape[0]:]


__all__ = ["OBSERVABILITY_TOLERANCE", "complement", "controller_jacobians",
           "controller_state_names", "observable_basis"]
