"""``modelgen.fit``: an arm's parameters identified from measured modes.

The residuals are relative: ``(f_model - f_measured) / f_measured`` for every measured mode
and ``(zeta_model - zeta_measured) / zeta_measured`` for every measured damping ratio; each
kind is weighted by the inverse of its own scatter, estimated from a first unweighted fit, so
that precise frequencies are not drowned by rough damping ratios. scipy's ``least_squares``
(trust region, bounds of :func:`modelgen.study.fit_keys.bounds_of`) minimises them with the
Jacobian of :mod:`modelgen.study.fit_modal` (eigenvector sensitivities).

**An honest answer.** The standard errors are ``s sqrt(diag((J^T J)^-1))``, ``s^2`` the
weighted residuals' sum of squares over ``N - p``; the correlations are those of that
covariance. Before the fit and at its end the keys are checked to be identifiable from the
data: with the Jacobian's columns scaled to unit length, a (near) null direction (singular
value below :data:`~modelgen.study.fit_stats.SINGULAR_TOLERANCE` of the largest) or a
correlation above :data:`~modelgen.study.fit_stats.MAX_CORRELATION` in magnitude means the
data cannot separate two keys, and the fit refuses, naming the two that the null direction or
the correlation involves most.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .fit_data import ModalData, ModalPoint, read_modal_csv
from .fit_keys import FitError, FitKey, resolve_keys, with_values
from .fit_modal import (
    RELATIVE_STEP,
    arm_of,
    group_states,
    groups_of,
    pair_by_shape,
    predictions,
    sensitivities,
)
from .fit_stats import MAX_EVALUATIONS, check_identifiable, correlation

#: A frequency residual rms above this [-] is reported as a poor fit.
POOR_FIT = 0.05
#: The most data points a fit takes (all files together).
MAX_POINTS = 10_000


@dataclass(frozen=True, eq=False)
class FitResult:
    """What a fit found.

    Attributes
    ----------
    keys : tuple of str
        The fitted keys, in the order given.
    initial, estimates, standard_errors : dict key -> float
        The arm file's values, the fitted ones and their standard errors [SI].
    correlation : numpy.ndarray, shape (p, p)
        The estimates' correlation matrix, rows and columns in the order of ``keys``.
    arm : Arm
        The fitted arm (in the field the fit used).
    arm_data : dict
        The arm file's data with the fitted values.
    points : tuple of ModalPoint
        The measured modes, all files together.
    ranks : tuple of int
        Each point's mode rank (1: the lowest at its posture and condition).
    macs : tuple of float
        The MAC of each point paired by its shape (NaN for the others).
    thetas : numpy.ndarray, shape (N, n_joints)
        Each point's posture [rad].
    initial_hz, fitted_hz : numpy.ndarray, shape (N,)
        The model's frequencies before and after the fit [Hz].
    initial_zeta, fitted_zeta : numpy.ndarray, shape (N,)
        The model's damping ratios before and after [-].
    residual_rms : float
        RMS of the relative frequency residuals after the fit [-].
    data : tuple of ModalData
    field : str or None
        The elastic field of the fit (None: the arm file's).
    joints : tuple of str
        The arm's joints, the columns of ``thetas``.
    evaluations : int
        Model evaluations (one per value of the keys, each key's step included).
    seconds : float
        Wall time of the fit [s].
    fit_keys : tuple of FitKey
        The keys with their places in the arm file and their initial values.
    """

    keys: tuple[str, ...]
    initial: dict[str, float]
    estimates: dict[str, float]
    standard_errors: dict[str, float]
    correlation: np.ndarray
    arm: Any
    arm_data: dict[str, Any]
    points: tuple[ModalPoint, ...]
    ranks: tuple[int, ...]
    macs: tuple[float, ...]
    thetas: np.ndarray
    initial_hz: np.ndarray
    fitted_hz: np.ndarray
    initial_zeta: np.ndarray
    fitted_zeta: np.ndarray
    residual_rms: float
    data: tuple[ModalData, ...]
    field: str | None
    joints: tuple[str, ...]
    evaluations: int
    seconds: float
    fit_keys: tuple[FitKey, ...]

    def table(self) -> str:
        """One line per key: initial, fitted, +- sigma (and sigma relative)."""
        lines = [f"{'key':<24} {'initial':>12} {'fitted':>12} {'+- sigma':>12} {'rel':>8}"]
        for k in self.keys:
            est, se = self.estimates[k], self.standard_errors[k]
            rel = f"{100 * se / abs(est):.2f} %" if est else "-"
            lines.append(f"{k:<24} {self.initial[k]:>12.6g} {est:>12.6g} {se:>12.3g} {rel:>8}")
        lines.append(f"{len(self.points)} modes, frequency residual rms "
                     f"{100 * self.residual_rms:.3f} %, {self.evaluations} model evaluations, "
                     f"{self.seconds:.1f} s")
        if self.residual_rms > POOR_FIT:
            lines.append(f"note: the model does not fit the data well (frequency residual rms "
                         f"{100 * self.residual_rms:.1f} % > {100 * POOR_FIT:g} %): check the "
                         "pairing of the modes (the 'mode' column), the postures and the keys; "
                         "the standard errors assume the model is right")
        return "\n".join(lines)


class _ModalProblem:
    """The residuals and their Jacobian as functions of the scaled keys ``x = p / scale``."""

    def __init__(self, arm_data: Mapping[str, Any], source: str, keys: Sequence[FitKey],
                 points: Sequence[ModalPoint], field: str | None):
        self.arm_data, self.source, self.keys, self.field = arm_data, source, keys, field
        self.points = points
        first = arm_of(arm_data, keys, [k.initial for k in keys], source, field)
        self.joints = first.joint_names
        self.groups, self.index, self.ranks = groups_of(points, self.joints, first.task.nominal)
        self.scale = np.array([k.scale for k in keys])
        self.evaluations = 0
        self._states: dict[tuple[float, ...], list] = {}
        self.macs: tuple[float, ...] = (math.nan,) * len(points)
        if min(self.ranks, default=0) < 0:
            self.ranks, self.macs = pair_by_shape(self.states([k.initial for k in keys]),
                                                  points, self.index, self.ranks,
                                                  first.coordinates)
        self.f_meas = np.array([p.f_hz for p in points])
        self.has_zeta = np.array([p.zeta is not None for p in points])
        self.zeta_meas = np.array([p.zeta for p in points if p.zeta is not None], dtype=float)
        self.weights = np.ones(2)  # frequency, damping

    def values(self, x: np.ndarray) -> np.ndarray:
        return np.asarray(x, dtype=float) * self.scale

    def states(self, p: Sequence[float]) -> list:
        key = tuple(float(v) for v in p)
        if key not in self._states:
            if len(self._states) > 4 * (len(self.keys) + 1):
                self._states.clear()
            arm = arm_of(self.arm_data, self.keys, key, self.source, self.field)
            self._states[key] = group_states(arm, self.groups)
            self.evaluations += 1
        return self._states[key]

    def model(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return predictions(self.states(self.values(x)), self.points, self.index, self.ranks)

    def residuals(self, x: np.ndarray, weighted: bool = True) -> np.ndarray:
        f, zeta = self.model(x)
        w = self.weights if weighted else np.ones(2)
        return np.concatenate([w[0] * (f - self.f_meas) / self.f_meas,
                               w[1] * (zeta[self.has_zeta] - self.zeta_meas) / self.zeta_meas])

    def jacobian(self, x: np.ndarray, weighted: bool = True) -> np.ndarray:
        p = self.values(x)
        base = self.states(p)
        steps, stepped = [], []
        for j, k in enumerate(self.keys):
            h = RELATIVE_STEP * k.scale
            if p[j] + h > k.upper:
                h = -h
            q = p.copy()
            q[j] += h
            steps.append(h)
            stepped.append(self.states(q))
        df, dz = sensitivities(base, stepped, steps, self.index, self.ranks)
        w = self.weights if weighted else np.ones(2)
        jac = np.vstack([w[0] * df / self.f_meas[:, None],
                         w[1] * dz[self.has_zeta] / self.zeta_meas[:, None]])
        return jac * self.scale[None, :]

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return (np.array([k.lower for k in self.keys]) / self.scale,
                np.array([k.upper for k in self.keys]) / self.scale)

    def reweight(self, x: np.ndarray) -> None:
        """Weights 1/scatter of each kind of residual (the frequencies', the damping
        ratios'), from the unweighted residuals at ``x``."""
        r = self.residuals(x, weighted=False)
        n_f = len(self.points)
        parts = [r[:n_f], r[n_f:]]
        total, dof = len(r), max(len(r) - len(self.keys), 1)
        for i, part in enumerate(parts):
            if len(part):
                share = dof * len(part) / total
                sigma = math.sqrt(float(part @ part) / max(share, 1.0))
                self.weights[i] = 1.0 / max(sigma, 1e-12)


def _data(data: Any, joints: Sequence[str], coordinates: Sequence[str]
          ) -> tuple[ModalData, ...]:
    items = data if isinstance(data, (list, tuple)) else [data]
    if not items:
        raise FitError("no data: give at least one data file")
    out = tuple(d if isinstance(d, ModalData) else read_modal_csv(d, joints, coordinates)
                for d in items)
    if sum(len(d.points) for d in out) > MAX_POINTS:
        raise FitError(f"the data files hold more than {MAX_POINTS} modes together")
    return out


def _arm_data(arm: Any) -> tuple[dict[str, Any], str]:
    from ..errors import ArmError
    from ..model.yamlfile import load_yaml

    if isinstance(arm, Mapping):
        return dict(arm), "the arm data"
    if isinstance(arm, (str, Path)):
        data = load_yaml(arm, ArmError)
        if not isinstance(data, dict):
            raise ArmError("expected a mapping at the top of the file", source=str(arm))
        return data, str(arm)
    raise FitError("fit: the arm is an arm file's path or its data (a mapping), got "
                   f"{type(arm).__name__}")


def fit(arm: Any, data: Any, keys: Sequence[str] | str, *, field: str | None = None,
        experiment: str | None = None, experiments: str | Path | None = None) -> Any:
    """Identify the ``keys`` of ``arm`` from the measured modes ``data`` (a
    :class:`FitResult`); with ``experiment``, the plant keys from a recorded run of it
    (:func:`modelgen.study.fit_series.fit_series`, a ``SeriesFitResult``).

    Parameters
    ----------
    arm : path or mapping
        The arm file (or its data as read from YAML); every key starts from its value there.
    data : path, ModalData or a list of them
        Modal data files (:mod:`modelgen.study.fit_data`).
    keys : sequence of str or ``"KEY,KEY"``
        Arm keys (:mod:`modelgen.study.fit_keys`): ``link3.EI``, ``link5.tip_mass``,
        ``link3.damping_ratio``, ``Lambda.theta2`` ...
    field : str, optional
        The elastic field of every link (default: the file's).
    experiment : str, optional
        ``data`` is a recorded run of this experiment (one CSV file in the columns of the
        experiment CSVs); ``keys`` are then plant keys (``servo.<joint>``, ``stiffness`` ...).
    experiments : path, optional
        The experiments file (default: ``<arm>-experiments.yaml`` beside the arm file).

    Raises
    ------
    FitError
        A key that is not an arm number, data the model cannot pair, keys the data cannot
        separate, too few data for the keys.
    """
    if experiment is not None:
        from .fit_series import fit_series

        if field is not None or not isinstance(arm, (str, Path)):
            raise FitError("fit: a recorded run is fitted in the arm file's own field (give "
                           "the arm file's path and no field)")
        return fit_series(arm, experiment, data, keys, experiments=experiments)
    start = time.perf_counter()
    arm_data, source = _arm_data(arm)
    fit_keys = resolve_keys(arm_data, keys)
    names = [k.key for k in fit_keys]
    first = arm_of(arm_data, fit_keys, [k.initial for k in fit_keys], source, field)
    datasets = _data(data, first.joint_names, first.coordinates)
    points = tuple(p for d in datasets for p in d.points)
    if any(p.condition == "servo" for p in points) and first.controller is None:
        raise FitError(f"{source}: the data have servo modes but the arm file has no "
                       "controller section (its Lambda)")
    problem = _ModalProblem(arm_data, source, fit_keys, points, field)
    x0 = np.ones(len(fit_keys)) * np.array([k.initial for k in fit_keys]) / problem.scale
    check_identifiable(problem.jacobian(x0, weighted=False), names, "at the initial values")
    n_res = len(points) + int(problem.has_zeta.sum())
    if n_res <= len(fit_keys):
        raise FitError(f"{n_res} measured values for {len(fit_keys)} keys: the standard errors "
                       "need more data than keys")
    initial_hz, initial_zeta = problem.model(x0)
    x = _solve(problem, x0)
    if problem.has_zeta.any():
        problem.reweight(x)
        x = _solve(problem, x)
    jac = problem.jacobian(x)
    check_identifiable(jac, names, "at the fitted values")
    r = problem.residuals(x)
    s2 = float(r @ r) / (len(r) - len(fit_keys))
    cov = s2 * np.linalg.inv(jac.T @ jac) * np.outer(problem.scale, problem.scale)
    values = problem.values(x)
    fitted_hz, fitted_zeta = problem.model(x)
    rel = (fitted_hz - problem.f_meas) / problem.f_meas
    arm_fitted = arm_of(arm_data, fit_keys, values, source, field)
    thetas = np.array([problem.groups[g].theta for g in problem.index])
    return FitResult(
        keys=tuple(names), initial={k.key: k.initial for k in fit_keys},
        estimates=dict(zip(names, map(float, values), strict=True)),
        standard_errors=dict(zip(names, map(float, np.sqrt(np.diag(cov))), strict=True)),
        correlation=correlation(cov), arm=arm_fitted,
        arm_data=with_values(arm_data, fit_keys, values), points=points,
        ranks=tuple(r + 1 for r in problem.ranks), macs=problem.macs, thetas=thetas,
        initial_hz=initial_hz, fitted_hz=fitted_hz, initial_zeta=initial_zeta,
        fitted_zeta=fitted_zeta,
        residual_rms=float(np.sqrt(np.mean(rel**2))), data=datasets, field=field,
        joints=tuple(first.joint_names), evaluations=problem.evaluations,
        seconds=time.perf_counter() - start, fit_keys=fit_keys)


def _solve(problem: _ModalProblem, x0: np.ndarray) -> np.ndarray:
    from scipy.optimize import least_squares

    lower, upper = problem.bounds()
    x0 = np.clip(x0, lower, upper)
    out = least_squares(problem.residuals, x0, jac=problem.jacobian, bounds=(lower, upper),
                        method="trf", x_scale=1.0, xtol=1e-6, ftol=1e-8, gtol=1e-8,
                        max_nfev=MAX_EVALUATIONS)
    if out.status <= 0:
        raise FitError(f"the least-squares fit did not converge in {MAX_EVALUATIONS} "
                       f"evaluations ({out.message})")
    return np.asarray(out.x, dtype=float)


__all__ = ["MAX_POINTS", "POOR_FIT", "FitResult", "fit"]
