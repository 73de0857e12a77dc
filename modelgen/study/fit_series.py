"""A time-series fit: the plant's numbers identified from a recorded run (output error).

The data file is a CSV in the columns of modelgen's own experiment CSVs
(:func:`modelgen.sim.report.csv_text`): ``t [s]``, ``f_n [N]``, the deflections, the joints
and the joint velocity commands ``<joint>_com [rad/s]``, one row per sample of the
experiment's period. The fit replays the recorded commands through the experiment's plant
(the compiled plant of :mod:`modelgen.sim.plant`: the arm, its velocity servo, the wall with
friction) from the experiment's initial state and minimises the output error: the simulated
contact force and deflections against the measured ones, each channel scaled by its own
spread over the record (a constant channel is left out). The keys are the plant's sweep keys
(:mod:`modelgen.study.keys`): ``servo.<joint>`` (the servo's gain Lambda [N m s/rad]),
``stiffness`` [N/m], ``mu`` and ``friction_band`` of the wall. The Jacobian is a forward
difference of whole replays (:data:`RELATIVE_STEP`); standard errors and correlations as in
:mod:`modelgen.study.fit`.
"""

from __future__ import annotations

import csv
import hashlib
import io
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import read_user_file
from .fit_data import FitDataError
from .fit_keys import MAX_FIT_KEYS, FitError, FitKey, get_path
from .fit_stats import MAX_EVALUATIONS, check_identifiable

#: The keys a time-series fit takes, and their lower bounds' factor of the initial value.
PLANT_KEYS = ("stiffness", "mu", "friction", "friction_band")
#: The step of a key for the replays' forward differences, relative to its value.
RELATIVE_STEP = 1e-5
#: The most samples a record may have.
MAX_SAMPLES = 100_000


@dataclass(frozen=True)
class SeriesData:
    """A recorded run: sample times [s] (N,), the commands [rad/s] (N, n_joints) and the
    measured channels by name (each (N,)), with the file's name and SHA-256."""

    source: str
    sha256: str
    t: np.ndarray
    commands: np.ndarray
    channels: dict[str, np.ndarray]


def read_series_csv(path: str | Path, joints: Sequence[str], outputs: Sequence[str]
                    ) -> SeriesData:
    """The record in ``path``: the commands of ``joints`` and the channels ``outputs``
    (``f_n`` and deflection names) that the file has (at least one). Bounded and
    validated like the modal data (:class:`~modelgen.study.fit_data.FitDataError` naming the
    file, the row and the column)."""
    source = str(path)
    text = read_user_file(path, FitDataError)
    try:
        rows = [r for r in csv.reader(io.StringIO(text, newline=""), strict=True) if r]
    except csv.Error as exc:
        raise FitDataError(f"not valid CSV ({exc})", source=source) from None
    if len(rows) < 3 or len(rows) - 1 > MAX_SAMPLES:
        raise FitDataError(f"expected a header and 2 to {MAX_SAMPLES} samples, got "
                           f"{len(rows) - 1}", source=source)
    names = [h.split("[")[0].strip() for h in rows[0]]
    if len(names) > 1024 or len(set(names)) != len(names):
        raise FitDataError("a column is given twice (or more than 1024 columns)", source=source)
    wanted = ["t", *[f"{j}_com" for j in joints]]
    missing = [w for w in wanted if w not in names]
    if missing:
        raise FitDataError(f"no column {missing[0]!r} (a record needs the time and every "
                           "joint's command)", source=source, field="row 1")
    found = [o for o in outputs if o in names]
    if not found:
        raise FitDataError(f"none of the outputs {', '.join(outputs)} is a column",
                           source=source, field="row 1")
    data = np.empty((len(rows) - 1, len(names)))
    for i, row in enumerate(rows[1:]):
        if len(row) != len(names):
            raise FitDataError(f"{len(row)} cells; the header has {len(names)}", source=source,
                               field=f"row {i + 2}")
        for j, cell in enumerate(row):
            try:
                data[i, j] = float(cell) if len(cell) <= 40 else math.nan
            except ValueError:
                data[i, j] = math.nan
            if not math.isfinite(data[i, j]):
                raise FitDataError(f"{cell[:40]!r} is not a finite number", source=source,
                                   field=f"row {i + 2}, column {rows[0][j].strip()!r}")
    col = {n: data[:, names.index(n)] for n in (*wanted, *found)}
    digest = hashlib.sha256(text.encode()).hexdigest()
    return SeriesData(source=source, sha256=digest, t=col["t"],
                      commands=np.column_stack([col[f"{j}_com"] for j in joints]),
                      channels={o: col[o] for o in found})


class _Replay:
    """A controller that returns the recorded command of each sample."""

    def __init__(self, t: np.ndarray, commands: np.ndarray, period: float):
        self.t0, self.commands, self.period = float(t[0]), commands, period

    def reset(self, theta: np.ndarray, e: np.ndarray) -> None:
        """Nothing to reset."""

    def step(self, t: float, theta: Any, e: Any, f_n: float, p_d: Any, f_d: float
             ) -> np.ndarray:
        k = int(round((t - self.t0) / self.period))
        return self.commands[min(max(k, 0), len(self.commands) - 1)].copy()


@dataclass(frozen=True, eq=False)
class SeriesFitResult:
    """What a time-series fit found: ``keys``, ``initial``, ``estimates``,
    ``standard_errors`` (dicts key -> value [SI]), ``correlation`` (p, p), the record
    (``data``), the replayed channels before and after (``initial_outputs``,
    ``fitted_outputs``: name -> (N,)), the RMS of the scaled output error after the fit
    (``residual_rms``, in units of each channel's spread), ``evaluations`` (replays),
    ``seconds``, the experiment's name and its file."""

    keys: tuple[str, ...]
    initial: dict[str, float]
    estimates: dict[str, float]
    standard_errors: dict[str, float]
    correlation: np.ndarray
    data: SeriesData
    initial_outputs: dict[str, np.ndarray]
    fitted_outputs: dict[str, np.ndarray]
    residual_rms: float
    evaluations: int
    seconds: float
    experiment: str
    experiments_source: str


def _initial(setup: Any, key: str) -> float:
    entry = setup.experiment_data
    if key.startswith("servo."):
        gains = (entry.get("drive") or {}).get("gains") or {}
        value = gains.get(key.split(".", 1)[1])
    else:
        value = (entry.get("wall") or {}).get({"mu": "friction"}.get(key, key))
    if not isinstance(value, (int, float)) or isinstance(value, bool) or not value > 0:
        raise FitError(f"--fit {key}: the experiment gives no positive number for it to start "
                       "from")
    return float(value)


def file_keys(experiments_data: Any, experiment: str, result: SeriesFitResult
              ) -> tuple[FitKey, ...]:
    """Where each fitted key's number sits in the experiments file's data: the experiment's
    own entry when it gives it, else ``defaults`` (:class:`FitError` when neither does)."""
    out = []
    for key in result.keys:
        tail = (("drive", "gains", key.split(".", 1)[1]) if key.startswith("servo.") else
                ("wall", {"mu": "friction"}.get(key, key)))
        for head in (("experiments", experiment), ("defaults",)):
            try:
                value = get_path(experiments_data, (*head, *tail))
            except (KeyError, TypeError, IndexError):
                continue
            path = (*head, *tail)
            break
        else:
            raise FitError(f"the fitted file: the experiments file gives {key} neither in "
                           f"experiments.{experiment} nor in defaults")
        if not isinstance(value, (int, float)) or isinstance(value, bool):
            raise FitError(f"the fitted file: {'.'.join(map(str, path))} is not a number")
        out.append(FitKey(key, (path,), float(value), 0.0, math.inf, abs(float(value)) or 1.0))
    return tuple(out)


class _SeriesProblem:
    """Replays of the record as a function of the scaled keys ``x = p / p0``."""

    def __init__(self, setup: Any, keys: Sequence[str], data: SeriesData):
        from ..model.derive import numeric_model
        from .keys import validate_case

        self.setup, self.keys, self.data = setup, tuple(keys), data
        self.p0 = np.array([_initial(setup, k) for k in keys])
        arm, exp, _ = validate_case(self._inputs(self.p0))
        steps = np.diff(data.t)
        if not np.allclose(steps, exp.period, rtol=1e-6, atol=1e-9):
            bad = int(np.argmax(np.abs(steps - exp.period)))
            raise FitDataError(f"the samples must be {exp.period:g} s apart (the experiment's "
                               f"period), got {steps[bad]:g} s", source=data.source,
                               field=f"row {bad + 3}, column 't [s]'")
        self.model = numeric_model(arm)
        self.names = tuple(n for n, v in data.channels.items() if np.ptp(v) > 0)
        if not self.names:
            raise FitError(f"{data.source}: every output channel is constant: nothing to fit")
        self.measured = np.concatenate([data.channels[n] for n in self.names])
        self.spread = np.concatenate([np.full(len(data.t), float(np.std(
            data.channels[n]))) for n in self.names])
        self.evaluations = 0
        self._memo: dict[tuple[float, ...], np.ndarray] = {}

    def _inputs(self, p: np.ndarray) -> dict[str, Any]:
        from .keys import case_inputs

        return case_inputs(self.setup, dict(zip(self.keys, map(float, p), strict=True)))

    def outputs(self, p: np.ndarray) -> np.ndarray:
        """The replayed channels at ``p`` [SI], concatenated (len(names) N,)."""
        from ..sim.experiments import initial_state
        from ..sim.simulate import simulate
        from .keys import validate_case

        key = tuple(float(v) for v in p)
        if key not in self._memo:
            if len(self._memo) > 4 * (len(self.keys) + 1):
                self._memo.clear()
            _, exp, _ = validate_case(self._inputs(p))
            t = self.data.t
            result = simulate(self.model, _Replay(t, self.data.commands, exp.period),
                              wall=exp.wall, drive=exp.drive, duration=float(t[-1]),
                              period=exp.period, initial_state=initial_state(self.model, exp),
                              start_time=float(t[0]))
            if len(result.t) != len(t):
                raise FitError(f"{self.data.source}: the record's samples do not fall on the "
                               f"experiment's period {exp.period:g} s")
            self._memo[key] = np.concatenate([result.column(n) for n in self.names])
            self.evaluations += 1
        return self._memo[key]

    def residuals(self, x: np.ndarray) -> np.ndarray:
        return (self.outputs(x * self.p0) - self.measured) / self.spread

    def jacobian(self, x: np.ndarray) -> np.ndarray:
        base = self.residuals(x)
        cols = []
        for j in range(len(self.keys)):
            step = np.zeros(len(self.keys))
            step[j] = RELATIVE_STEP * x[j]
            cols.append((self.residuals(x + step) - base) / step[j])
        return np.column_stack(cols)


def fit_series(arm: str | Path, experiment: str, data: str | Path, keys: Sequence[str] | str,
               *, experiments: str | Path | None = None) -> SeriesFitResult:
    """Identify the plant keys ``keys`` (``servo.<joint>``, ``stiffness``, ``mu``,
    ``friction_band``) of the experiment ``experiment`` of the arm file ``arm`` from the
    recorded run ``data`` (its commands replayed, :mod:`modelgen.study.fit_series`)."""
    from scipy.optimize import least_squares

    from .keys import load_setup

    start = time.perf_counter()
    names = [k.strip() for k in (keys.split(",") if isinstance(keys, str) else keys)]
    if not names or len(names) > MAX_FIT_KEYS or len(set(names)) != len(names):
        raise FitError(f"--fit: 1 to {MAX_FIT_KEYS} distinct keys, got {names[:20]}")
    for k in names:
        if k not in PLANT_KEYS and not k.startswith("servo."):
            raise FitError(f"--fit {k}: a time-series fit takes the plant's keys: servo.<joint>, "
                           f"{', '.join(PLANT_KEYS)}")
    setup = load_setup(arm, experiment, experiments)
    outputs = ("f_n", *setup.arm.deflection_names)
    record = read_series_csv(data, setup.arm.joint_names, outputs)
    problem = _SeriesProblem(setup, names, record)
    x0 = np.ones(len(names))
    initial_out = problem.outputs(problem.p0)
    check_identifiable(problem.jacobian(x0), names, "at the initial values")
    out = least_squares(problem.residuals, x0, jac=problem.jacobian, bounds=(1e-3, 1e3),
                        method="trf", xtol=1e-6, ftol=1e-8, gtol=1e-8, max_nfev=MAX_EVALUATIONS)
    if out.status <= 0:
        raise FitError(f"the time-series fit did not converge ({out.message})")
    x = np.asarray(out.x, dtype=float)
    jac = problem.jacobian(x)
    check_identifiable(jac, names, "at the fitted values")
    r = problem.residuals(x)
    s2 = float(r @ r) / max(len(r) - len(names), 1)
    cov = s2 * np.linalg.inv(jac.T @ jac) * np.outer(problem.p0, problem.p0)
    sd = np.sqrt(np.diag(cov))
    fitted_out = problem.outputs(x * problem.p0)
    n = len(record.t)

    def split(v: np.ndarray) -> dict[str, np.ndarray]:
        return {c: v[i * n:(i + 1) * n] for i, c in enumerate(problem.names)}

    record = SeriesData(record.source, record.sha256, record.t, record.commands,
                        {c: record.channels[c] for c in problem.names})

    return SeriesFitResult(
        keys=tuple(names), initial=dict(zip(names, map(float, problem.p0), strict=True)),
        estimates=dict(zip(names, map(float, x * problem.p0), strict=True)),
        standard_errors=dict(zip(names, map(float, sd), strict=True)),
        correlation=cov / np.outer(sd, sd), data=record, initial_outputs=split(initial_out),
        fitted_outputs=split(fitted_out), residual_rms=float(np.sqrt(np.mean(r**2))),
        evaluations=problem.evaluations, seconds=time.perf_counter() - start,
        experiment=experiment, experiments_source=setup.experiments_source)


__all__ = ["PLANT_KEYS", "SeriesData", "SeriesFitResult", "file_keys", "fit_series",
           "read_series_csv"]
