"""The modes a fit compares with measured ones, and their sensitivities to the fitted keys.

For one value of the keys the arm is read again from its data (every value validated by the
arm file's reader), put in the elastic field asked for and built as a numeric model
(:func:`modelgen.model.derive.numeric_model`). At each measured posture the deflections are
static under gravity and the modes are those of ``modelgen modes``
(:func:`modelgen.analysis.modes.deflection_modes`): joints locked (the deflection block, no
gravity stiffness) or with the controller's velocity servo in the loop (every coordinate,
gravity stiffness included).

**Sensitivities.** Each mode solves the symmetric quadratic eigenproblem
``(s^2 M + s D + K) x = 0``; for a change of a parameter its eigenvalue moves by::

    ds = - x^T (s^2 dM + s dD + dK) x / x^T (2 s M + D) x

(left and right eigenvectors are equal, transposed, since M, D, K are symmetric). Undamped
(``s = i omega``, ``x`` real) this is ``d(omega^2) = phi^T (dK - omega^2 dM) phi`` for a
mass-normalised ``phi``. From ``s``: ``omega = |s|``, ``zeta = -Re s / |s|``. The matrix
derivatives dM, dK, dD come from the model of the arm with that one parameter stepped
(:data:`RELATIVE_STEP` of its scale); they are exact where the matrices are linear in it
(M in a mass, K in a rigidity) and first-order otherwise, and include the static deflection's
change. One model per key per step, instead of one per mode and key.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import ModelgenError
from .fit_data import ModalPoint
from .fit_keys import FitError, FitKey, with_values

#: The step of a parameter for its matrix derivatives, relative to its scale.
RELATIVE_STEP = 1e-6


@dataclass(frozen=True)
class Group:
    """One posture and condition of the data: the joint angles [rad] (n_joints,) and whether
    the servo is in the loop."""

    theta: tuple[float, ...]
    servo: bool


@dataclass(frozen=True, eq=False)
class GroupState:
    """The modal problem of one :class:`Group` for one value of the keys: the matrices over
    the coordinates of the problem (the deflections when locked, all with the servo) and the
    modes (:class:`~modelgen.analysis.modes.Modes`)."""

    M: np.ndarray
    K: np.ndarray
    D: np.ndarray
    block: slice
    modes: Any


def groups_of(points: Sequence[ModalPoint], joints: Sequence[str],
              nominal: Mapping[str, float]) -> tuple[tuple[Group, ...], tuple[int, ...],
                                                       tuple[int, ...]]:
    """The distinct postures and conditions of ``points``, each point's group index and its
    mode's rank (0-based): the rank the file gives; -1 for a point with a measured shape (to
    be paired by :func:`pair_by_shape`); else the ranks no row of its group names, in the
    order of the measured frequencies."""
    groups: list[Group] = []
    index: list[int] = []
    for p in points:
        theta = tuple(float(p.posture.get(j, nominal.get(j, 0.0))) for j in joints)
        group = Group(theta, p.condition == "servo")
        if group not in groups:
            groups.append(group)
        index.append(groups.index(group))
    ranks = [-1] * len(points)
    for g in range(len(groups)):
        members = [i for i in range(len(points)) if index[i] == g]
        given = {points[i].mode - 1 for i in members if points[i].mode is not None}
        free = iter(r for r in range(len(points) + len(given)) if r not in given)
        for i in members:
            if points[i].mode is not None:
                ranks[i] = points[i].mode - 1
        for i in sorted((i for i in members if points[i].mode is None
                         and points[i].shape is None), key=lambda i: points[i].f_hz):
            ranks[i] = next(free)
    return tuple(groups), tuple(index), tuple(ranks)


def mac(model_shape: np.ndarray, measured: np.ndarray) -> float:
    """The modal assurance criterion |a^H b|^2 / (|a|^2 |b|^2) of two shapes (same length)."""
    top = abs(np.vdot(measured, model_shape)) ** 2
    bottom = float(np.vdot(model_shape, model_shape).real * np.vdot(measured, measured).real)
    return float(top / bottom) if bottom > 0 else 0.0


def pair_by_shape(states: Sequence[GroupState], points: Sequence[ModalPoint],
                  index: Sequence[int], ranks: Sequence[int], coordinates: Sequence[str]
                  ) -> tuple[tuple[int, ...], tuple[float, ...]]:
    """The ranks with each -1 (a point with a shape) replaced by the model mode of its group
    (at ``states``, the initial values) with the largest MAC over the coordinates it gives,
    greedily by MAC, each mode at most once per group; and each point's MAC (NaN when not
    paired by shape)."""
    out, macs = list(ranks), [math.nan] * len(points)
    for g, st in enumerate(states):
        taken = {out[i] for i in range(len(points)) if index[i] == g and out[i] >= 0}
        pending = [i for i in range(len(points)) if index[i] == g and out[i] < 0]
        shapes = st.modes.shape_matrix()
        scores = []
        for i in pending:
            shape = points[i].shape or {}
            rows = [coordinates.index(c) for c in shape]
            measured = np.array(list(shape.values()), dtype=complex)
            scores += [(mac(shapes[rows, r], measured), i, r) for r in range(st.modes.n_modes)]
        for score, i, r in sorted(scores, reverse=True):
            if out[i] < 0 and r not in taken:
                out[i], macs[i] = r, score
                taken.add(r)
        for i in pending:
            if out[i] < 0:
                raise FitError(f"{points[i].where}: no model mode is left to pair with its "
                               "shape (more measured modes than the model has)")
    return tuple(out), tuple(macs)


def arm_of(arm_data: Mapping[str, Any], keys: Sequence[FitKey], values: Sequence[float],
           source: str, field: str | None) -> Any:
    """The :class:`~modelgen.model.arm.Arm` with the keys at ``values`` [SI], in ``field``."""
    from ..model.arm import arm_from_dict
    from ..model.fields import arm_with_field

    try:
        arm = arm_from_dict(with_values(arm_data, keys, values), source=source)
        return arm if field is None else arm_with_field(arm, field)
    except ModelgenError as exc:
        shown = ", ".join(f"{k.key}={v:.6g}" for k, v in zip(keys, values, strict=True))
        raise FitError(f"the arm with {shown} is not valid: {exc}") from None


def group_states(arm: Any, groups: Sequence[Group]) -> list[GroupState]:
    """The modal problem of each group for ``arm``."""
    from ..analysis.modes import deflection_modes, linear_stiffness, servo_gains
    from ..analysis.statics import static_deflection
    from ..model.derive import numeric_model

    model = numeric_model(arm)
    nj = model.n_joints
    gains = None
    if any(g.servo for g in groups):
        gains = servo_gains(model, settings=arm.controller)
    out = []
    for group in groups:
        theta = np.array(group.theta)
        q = np.concatenate([theta, static_deflection(model, theta)])
        M = model.mass_matrix(q)
        K = linear_stiffness(model, q, gravity=group.servo)
        D = model.damping_matrix(q).copy()
        if group.servo:
            assert gains is not None
            D[np.arange(nj), np.arange(nj)] += gains
            block = slice(0, model.n)
        else:
            block = slice(nj, model.n)
        modes = deflection_modes(model, q, servo=gains if group.servo else None)
        out.append(GroupState(M[block, block], K[block, block], D[block, block], block,
                              modes))
    return out


def predictions(states: Sequence[GroupState], points: Sequence[ModalPoint],
                index: Sequence[int], ranks: Sequence[int]) -> tuple[np.ndarray, np.ndarray]:
    """Each point's model frequency [Hz] and damping ratio [-], shape (N,) each."""
    f = np.empty(len(points))
    zeta = np.empty(len(points))
    for i, (g, r) in enumerate(zip(index, ranks, strict=True)):
        modes = states[g].modes
        if r >= modes.n_modes:
            p = points[i]
            raise FitError(f"{p.where}: mode {r + 1} ({p.condition}) but the model has "
                           f"{modes.n_modes} modes at this posture")
        f[i] = modes.frequencies_hz[r]
        zeta[i] = modes.damping_ratios[r]
    return f, zeta


def eigenvalue_derivative(s: complex, x: np.ndarray, M: np.ndarray, D: np.ndarray,
                          dM: np.ndarray, dD: np.ndarray, dK: np.ndarray) -> complex:
    """``ds`` of the eigenvalue ``s`` [rad/s] with eigenvector ``x`` (n,) of
    ``(s^2 M + s D + K) x = 0`` (symmetric M, D, K) for the matrix changes dM, dD, dK."""
    top = x @ ((s * s) * dM + s * dD + dK) @ x
    bottom = x @ (2.0 * s * M + D) @ x
    return complex(-top / bottom)


def frequency_damping_derivatives(s: complex, ds: complex) -> tuple[float, float]:
    """``(d f [Hz], d zeta)`` of a mode with eigenvalue ``s`` for its change ``ds``."""
    omega = abs(s)
    d_omega = (s.conjugate() * ds).real / omega
    d_zeta = -(ds.real * omega - s.real * d_omega) / omega**2
    return d_omega / (2.0 * math.pi), d_zeta


def sensitivities(base: Sequence[GroupState], stepped: Sequence[Sequence[GroupState]],
                  steps: Sequence[float], index: Sequence[int], ranks: Sequence[int]
                  ) -> tuple[np.ndarray, np.ndarray]:
    """d f / d p [Hz per unit] and d zeta / d p, shape (N, p) each, from the states at the
    keys' values (``base``) and with key j stepped by ``steps[j]`` (``stepped[j]``)."""
    n_points, n_keys = len(index), len(steps)
    df = np.zeros((n_points, n_keys))
    dz = np.zeros((n_points, n_keys))
    for j, (states_j, h) in enumerate(zip(stepped, steps, strict=True)):
        for g, (st, sj) in enumerate(zip(base, states_j, strict=True)):
            dM, dK, dD = (sj.M - st.M) / h, (sj.K - st.K) / h, (sj.D - st.D) / h
            shapes = st.modes.shape_matrix()[st.block]
            for i in (i for i in range(n_points) if index[i] == g):
                r = ranks[i]
                s = complex(st.modes.eigenvalues[r])
                ds = eigenvalue_derivative(s, shapes[:, r], st.M, st.D, dM, dD, dK)
                df[i, j], dz[i, j] = frequency_damping_derivatives(s, ds)
    return df, dz


__all__ = ["RELATIVE_STEP", "Group", "GroupState", "arm_of", "eigenvalue_derivative",
           "frequency_damping_derivatives", "group_states", "groups_of", "mac",
           "pair_by_shape", "predictions", "sensitivities"]
