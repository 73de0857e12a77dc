"""One case of a sweep, run where a Dask worker runs it: plain data in, plain data out.

:func:`run_case` receives the case's inputs (:func:`modelgen.study.keys.case_inputs`: the arm
description, the experiment and the controller overrides as plain data), derives the arm once
per process (memoised by the arm data; the derivation cache on disk makes the first time
cheap too), builds the plant once per process and (arm, wall, drive, period), runs the
experiment with the reference controller and returns a flat row: the figures of merit, the
settled force and the verdict (:func:`classify`). Nothing raises: a case that fails is a row
with its reason.

Verdicts (``status``), the first that applies:

* ``failed``: the case could not be set up or run (the message says why);
* ``integrator failure``: the plant's integrator gave up;
* ``divergence``: a state is not finite, or a deflection still oscillates at the end: its RMS
  about the settled value over the last window is above :data:`DIVERGENCE_FLOOR` and at least
  :data:`DIVERGENCE_RATIO` of its RMS over the second window (a decaying response falls by
  far more; ADAM's runs that converge fall by 7x or more), while the end-effector stays on
  the wall at least ``1 - CONTACT_LOST_MAJOR`` of the time;
* ``contact lost``: the contact force is zero at some output instant after it first pushed
  (at or after the start; a run that never pushes after the start has lost contact too).
  Off the wall more than :data:`CONTACT_LOST_MAJOR` of the time, this is the verdict even
  when a deflection also grows (the arm then bounces on the wall); the reason says both;
* ``stable``.

:data:`RESULT_VERSION` is part of every case's hash: raise it when what a case computes
changes, so that a sweep started again does not reuse rows computed by other rules.
"""

from __future__ import annotations

import hashlib
import json
import time
from collections import OrderedDict
from collections.abc import Mapping
from typing import Any

import numpy as np

#: A deflection whose RMS over the last window is at least this fraction of its RMS over the
#: second window (and above the floor) has not decayed: divergence.
DIVERGENCE_RATIO = 0.5
#: Below this RMS [m] over the last window a deflection counts as settled.
DIVERGENCE_FLOOR = 1e-5
#: Off the wall more than this fraction of the time after the start, a run has lost contact
#: whatever else it does.
CONTACT_LOST_MAJOR = 0.05
#: The version of the rules of a case's row (part of the case's hash).
RESULT_VERSION = 2
#: The figures of merit's windows for a run of 3 s or more (those of the paper's
#: experiments); a shorter run scales them to its duration.
WINDOWS = ((0.0, 0.5), (0.5, 1.0), (2.0, 3.0))
#: The most arms and plants a worker keeps in memory.
MAX_ARMS = 8
MAX_PLANTS = 32
#: Failure messages are cut to this many characters.
MAX_MESSAGE = 400

_PIPELINES: OrderedDict[str, Any] = OrderedDict()
_PLANTS: OrderedDict[tuple, Any] = OrderedDict()
#: How many times this process derived an arm (memo misses), for tests and benchmarks.
DERIVATIONS = {"count": 0}


def _remember(memo: OrderedDict, key: Any, build: Any, size: int) -> Any:
    if key in memo:
        memo.move_to_end(key)
        return memo[key]
    value = build()
    memo[key] = value
    while len(memo) > size:
        memo.popitem(last=False)
    return value


def pipeline_for(arm_data: Mapping[str, Any], source: str) -> Any:
    """The pipeline (model, decomposition, law) of an arm given as plain data, built once per
    process and arm (memoised by the data's SHA-256)."""
    from ..model.arm import arm_from_dict
    from ..pipeline import build_pipeline

    key = hashlib.sha256(json.dumps(arm_data, sort_keys=True, default=str).encode()).hexdigest()

    def build() -> Any:
        DERIVATIONS["count"] += 1
        return build_pipeline(arm_from_dict(arm_data, source=source))

    return _remember(_PIPELINES, key, build, MAX_ARMS)


def _plant(pipe: Any, experiment: Any) -> Any:
    from ..sim.plant import Plant

    key = (id(pipe.model), experiment.wall, experiment.drive, experiment.period,
           experiment.output_substeps)
    return _remember(_PLANTS, key, lambda: Plant(
        pipe.model, experiment.wall, experiment.drive, period=experiment.period,
        output_substeps=experiment.output_substeps), MAX_PLANTS)


def worker_derivations() -> int:
    """How many arms this process has derived for cases (a Dask worker: run it with
    ``client.run``), for tests and benchmarks."""
    return DERIVATIONS["count"]


def windows_for(duration: float) -> tuple[tuple[tuple[float, float], ...], tuple[float, float]]:
    """The RMS windows and the settled window [s] for a run of ``duration`` [s]: the paper's
    (0-0.5, 0.5-1, 2-3 s; settled 2-3 s) from 3 s on, else scaled to the duration (to three
    significant digits, the last window ending at the end)."""
    if duration >= 3.0:
        return WINDOWS, WINDOWS[-1]
    scale = duration / 3.0
    windows = tuple((float(f"{a * scale:.3g}"), float(f"{b * scale:.3g}"))
                    for a, b in WINDOWS[:-1])
    windows += ((float(f"{WINDOWS[-1][0] * scale:.3g}"), duration),)
    return windows, windows[-1]


def classify(result: Any, figures: Any) -> tuple[str, str, float]:
    """``(status, reason, contact-lost fraction)`` of a finished run (the module docstring's
    rules; ``failed`` and ``integrator failure`` are decided by :func:`run_case`)."""
    t, q, f_n, _ = result.signals()
    touching = np.flatnonzero((t >= -1e-12) & (f_n > 0.0))
    after = np.zeros(t.shape, dtype=bool)
    if touching.size:
        after[touching[0]:] = True
    lost = float(np.mean(f_n[after] <= 0.0)) if np.any(after) else 1.0
    if not (np.all(np.isfinite(q)) and np.all(np.isfinite(f_n))):
        return "divergence", "a state is not finite", lost
    growth = ""
    for d in figures.deflections:
        mid, last = d.rms[1], d.rms[-1]
        if last > DIVERGENCE_FLOOR and last >= DIVERGENCE_RATIO * mid:
            growth = (f"{d.name} does not decay: RMS {1e3 * last:.3g} mm over the last window, "
                      f"{1e3 * mid:.3g} mm over the second")
            break
    if not np.any(after):
        contact = "no contact force after the start"
    elif lost > 0:
        first = float(t[after][np.argmax(f_n[after] <= 0.0)])
        contact = (f"no contact {100 * lost:.3g} % of the time after the start (first at "
                   f"t = {first:.3f} s)")
    else:
        contact = ""
    if contact and (lost > CONTACT_LOST_MAJOR or not growth):
        return "contact lost", "; ".join(filter(None, (contact, growth))), lost
    if growth:
        return "divergence", "; ".join(filter(None, (growth, contact))), lost
    return "stable", "", lost


def _failure(inputs: Mapping[str, Any], status: str, message: str, seconds: float
             ) -> dict[str, Any]:
    text = " ".join(str(message).split())[:MAX_MESSAGE] or status
    return {"hash": inputs["hash"], "status": status, "stable": False, "reason": text,
            "seconds": seconds}


def run_case(inputs: Mapping[str, Any]) -> dict[str, Any]:
    """Run one case (see the module docstring); returns ``{"hash", "status", "stable",
    "reason", "seconds", "contact_lost_fraction", <figures of merit>...}`` with plain numbers
    and strings (non-finite numbers stay floats). Never raises for a bad case."""
    from ..control import ReferenceController
    from ..sim.experiment_file import experiments_from_dict
    from ..sim.experiments import run_experiment
    from ..sim.merit import figures_of_merit

    start = time.perf_counter()
    try:
        pipe = pipeline_for(inputs["arm"], str(inputs["arm_source"]))
        name = str(inputs["experiment_name"])
        experiment = experiments_from_dict({"experiments": {name: inputs["experiment"]}},
                                           source="the sweep's experiment",
                                           constraint=pipe.constraint)[name]
        law = pipe.law.with_overrides({**experiment.gain_overrides, **inputs["controller"]})
        plant = _plant(pipe, experiment)
    except Exception as exc:  # noqa: BLE001 - a case that cannot be set up is a row
        return _failure(inputs, "failed", f"{type(exc).__name__}: {exc}",
                        time.perf_counter() - start)
    try:
        result = run_experiment(pipe.model, ReferenceController(law), experiment, plant=plant)
    except RuntimeError as exc:
        status = "integrator failure" if "integrator" in str(exc) else "failed"
        return _failure(inputs, status, str(exc), time.perf_counter() - start)
    except Exception as exc:  # noqa: BLE001 - a case that fails is a row
        return _failure(inputs, "failed", f"{type(exc).__name__}: {exc}",
                        time.perf_counter() - start)
    try:
        windows, settled = windows_for(experiment.duration)
        figures = figures_of_merit(result, name=name, windows=windows, settled_window=settled)
        status, reason, lost = classify(result, figures)
    except Exception as exc:  # noqa: BLE001
        return _failure(inputs, "failed", f"figures of merit: {type(exc).__name__}: {exc}",
                        time.perf_counter() - start)
    row: dict[str, Any] = {"hash": inputs["hash"], "status": status,
                           "stable": status == "stable", "reason": reason,
                           "seconds": time.perf_counter() - start,
                           "contact_lost_fraction": lost}
    row.update({k: float(v) for k, v in figures.as_dict().items()})
    row["f_n_final"] = float(result.f_n[-1])
    row["plant_compiled"] = bool(result.info.get("plant_compiled", False))
    return row


__all__ = ["CONTACT_LOST_MAJOR", "DIVERGENCE_FLOOR", "DIVERGENCE_RATIO", "RESULT_VERSION",
           "classify", "pipeline_for", "run_case", "windows_for", "worker_derivations"]
