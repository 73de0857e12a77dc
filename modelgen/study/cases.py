"""One case of a sweep, run where a Dask worker runs it: plain data in, plain data out.

:func:`run_case` receives the case's inputs (:func:`modelgen.study.keys.case_inputs`: the arm
description, the experiment and the controller overrides as plain data), derives the arm once
per process (memoised by the arm data; the derivation cache on disk makes the first time
cheap too), builds the plant once per process and (arm, wall, drive, period), runs the
experiment with the emitted C controller, built once per process and arm (the reference
controller with ``inputs["reference"]``: ``sweep --controller reference``; on another plant,
through its map, when the case has one: ``inputs["plant"]``) and returns a flat row: the
figures of merit (over the experiment's windows,
:attr:`~modelgen.sim.experiment_data.Experiment.merit_windows`, as ``simulate`` takes them),
the settled force and the verdict (``status``, ``reason``: the one
classifier of :mod:`modelgen.sim.verdict`, as ``simulate`` and ``reproduce`` give it). Nothing
raises: a case that fails is a row with its reason (``failed``; ``integrator failure`` when
the plant's integrator gave up). With ``inputs["linear"]`` (``sweep --linear``) the row also
has the linearized loop's prediction: ``linear_status``, ``spectral_radius``.

:data:`RESULT_VERSION` is part of every case's hash: raise it when what a case computes
changes, so that a sweep started again does not reuse rows computed by other rules.
"""

from __future__ import annotations

import hashlib
import json
import time
from collections import OrderedDict
from collections.abc import Mapping
from pathlib import Path
from typing import Any

#: The version of the rules of a case's row (part of the case's hash).
RESULT_VERSION = 5
#: The most arms and plants a worker keeps in memory.
MAX_ARMS = 8
MAX_PLANTS = 32
#: Failure messages are cut to this many characters.
MAX_MESSAGE = 400

_PIPELINES: OrderedDict[str, Any] = OrderedDict()
_PLANTS: OrderedDict[tuple, Any] = OrderedDict()
_CONTROLLERS: OrderedDict[tuple, Any] = OrderedDict()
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


def _arm_key(arm_data: Mapping[str, Any]) -> str:
    return hashlib.sha256(json.dumps(arm_data, sort_keys=True, default=str).encode()).hexdigest()


def pipeline_for(arm_data: Mapping[str, Any], source: str) -> Any:
    """The pipeline (model, decomposition, law) of an arm given as plain data, built once per
    process and arm (memoised by the data's SHA-256)."""
    from ..model.arm import arm_from_dict
    from ..pipeline import build_pipeline

    key = _arm_key(arm_data)

    def build() -> Any:
        DERIVATIONS["count"] += 1
        return build_pipeline(arm_from_dict(arm_data, source=source))

    return _remember(_PIPELINES, key, build, MAX_ARMS)


def _plant(model: Any, experiment: Any) -> Any:
    from ..sim.plant import Plant

    key = (id(model), experiment.wall, experiment.drive, experiment.period,
           experiment.output_substeps)
    return _remember(_PLANTS, key, lambda: Plant(
        model, experiment.wall, experiment.drive, period=experiment.period,
        output_substeps=experiment.output_substeps), MAX_PLANTS)


def emitted_controller(pipe: Any, law: Any, arm_key: str) -> Any:
    """The emitted C controller of ``pipe``'s arm (what a user compiles) with ``law``'s gains:
    emitted into a private temporary folder (its files rendered once per arm and kept in the
    cache: :mod:`modelgen.emit.reuse`) and built (the library cached by its source's hash)
    once per process, thread and arm, its parameters set from ``law`` for each case."""
    import atexit
    import shutil
    import tempfile
    import threading

    from ..control.step import parameter_values
    from ..emit import emit
    from ..emit.cbinding import CController
    from ..sim.controllers import set_parameters

    def build() -> Any:
        folder = Path(tempfile.mkdtemp(prefix="modelgen-case-c-"))
        atexit.register(shutil.rmtree, folder, True)
        emit(pipe.law, "c", folder, reuse=True)  # rendered once per arm, not per worker
        return CController(folder)

    ctl = _remember(_CONTROLLERS, (arm_key, threading.get_ident()), build, MAX_ARMS)
    ctl.reset()
    values = parameter_values(law.gains)
    set_parameters(ctl.state.params, {k: v[0] if isinstance(getattr(ctl.state.params, k), float)
                                      else v for k, v in values.items()})
    return ctl


def plant_model_for(pipe: Any, plant: Mapping[str, Any]) -> tuple[Any, Any]:
    """The plant of a case that is another model than its controller's (``inputs["plant"]``,
    see :func:`modelgen.sim.plant_model.plant_from_data`): its derived model, once per process and
    description, and the map of what the controller senses."""
    from ..model.derive import derive
    from ..sim.plant_model import plant_from_data, sensor_map

    key = "plant:" + hashlib.sha256(json.dumps(plant, sort_keys=True, default=str).encode()
                                    ).hexdigest()
    model = _remember(_PIPELINES, key, lambda: derive(plant_from_data(pipe.arm, plant)), MAX_ARMS)
    return model, sensor_map(pipe.arm, model.arm)


def _linear(pipe: Any, experiment: Any, overrides: Mapping[str, Any]) -> dict[str, Any]:
    """The linear prediction of a case (``sweep --linear``): ``linear_status`` (stable,
    unstable, marginal, or failed with ``linear_reason``) and ``spectral_radius``."""
    from ..sim.linearize import linearize_experiment

    try:
        lin = linearize_experiment(pipe, experiment, overrides=overrides)
    except Exception as exc:  # noqa: BLE001 - a prediction that fails is said in the row
        text = " ".join(f"{type(exc).__name__}: {exc}".split())[:MAX_MESSAGE]
        return {"linear_status": "failed", "linear_reason": text,
                "spectral_radius": float("nan")}
    status = "stable" if lin.stable else "marginal" if lin.marginal else "unstable"
    return {"linear_status": status, "linear_reason": "",
            "spectral_radius": float(lin.spectral_radius)}


def worker_derivations() -> int:
    """How many arms this process has derived for cases (a Dask worker: run it with
    ``client.run``), for tests and benchmarks."""
    return DERIVATIONS["count"]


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
    from ..errors import SimulationError
    from ..sim.experiment_file import experiments_from_dict
    from ..sim.experiments import run_experiment
    from ..sim.merit import figures_of_merit
    from ..sim.plant_model import MappedController
    from ..sim.report import coordinate_units
    from ..sim.verdict import INTEGRATOR_FAILURE, classify, deflection_bounds

    start = time.perf_counter()
    try:
        pipe = pipeline_for(inputs["arm"], str(inputs["arm_source"]))
        name = str(inputs["experiment_name"])
        experiment = experiments_from_dict({"experiments": {name: inputs["experiment"]}},
                                           source="the sweep's experiment",
                                           constraint=pipe.constraint)[name]
        gains = experiment.resolved_gains(pipe.decomposition.free_deflections)
        law = pipe.law.with_overrides({**gains, **inputs["controller"]})
        if inputs.get("reference"):
            controller: Any = ReferenceController(law)
        else:   # the emitted C, as the user will compile it
            controller = emitted_controller(pipe, law, _arm_key(inputs["arm"]))
        if experiment.sensors is not None:    # the sensors and estimator in the loop
            if inputs.get("plant") is not None:
                raise ValueError("an experiment with sensors reads them from the controller's "
                                 "model; it does not run on another plant")
            from ..sim.sensed import SensedController

            controller = SensedController(controller, law, experiment.sensors, name)
        model = pipe.model
        if inputs.get("plant") is not None:
            model, sensors = plant_model_for(pipe, inputs["plant"])
            controller = MappedController(controller, sensors)
        plant = _plant(model, experiment)
    except Exception as exc:  # noqa: BLE001 - a case that cannot be set up is a row
        return _failure(inputs, "failed", f"{type(exc).__name__}: {exc}",
                        time.perf_counter() - start)
    try:
        result = run_experiment(model, controller, experiment, plant=plant)
    except SimulationError as exc:
        return _failure(inputs, INTEGRATOR_FAILURE, str(exc), time.perf_counter() - start)
    except Exception as exc:  # noqa: BLE001 - a case that fails is a row
        return _failure(inputs, "failed", f"{type(exc).__name__}: {exc}",
                        time.perf_counter() - start)
    try:
        figures = figures_of_merit(result, name=name, units=coordinate_units(model.arm),
                                   **experiment.merit_arguments())
        verdict = classify(result, figures, bounds=deflection_bounds(model.arm))
    except Exception as exc:  # noqa: BLE001
        return _failure(inputs, "failed", f"figures of merit: {type(exc).__name__}: {exc}",
                        time.perf_counter() - start)
    row: dict[str, Any] = {"hash": inputs["hash"], "status": verdict.status,
                           "stable": verdict.stable, "reason": verdict.reason,
                           "seconds": time.perf_counter() - start,
                           "contact_lost_fraction": verdict.contact_lost_fraction,
                           "contact_lost_seconds": verdict.contact_lost_seconds}
    row.update({k: float(v) for k, v in figures.as_dict().items()})
    row["f_n_final"] = float(result.f_n[-1])
    row["plant_compiled"] = bool(result.info.get("plant_compiled", False))
    row["controller"] = "reference" if inputs.get("reference") else "c"
    if inputs.get("linear"):
        row.update(_linear(pipe, experiment, inputs["controller"]))
    return row


__all__ = ["RESULT_VERSION", "emitted_controller", "pipeline_for", "plant_model_for",
           "run_case", "worker_derivations"]
