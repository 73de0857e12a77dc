"""The controller in the closed loop: the emitted Python or C (through ctypes), or the
reference implementation, with an experiment's gain overrides; and the check of the emitted C
against the emitted Python on random inputs."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ..control import ReferenceController
from ..emit.cbinding import CController
from ..errors import ModelgenError
from ..pipeline import Pipeline

#: The controllers that can run in the loop.
CONTROLLERS = ("python", "c", "reference")


def load_emitted_python(path: str | Path) -> Any:
    """Import an emitted Python controller module from its file."""
    import importlib.util

    path = Path(path)
    spec = importlib.util.spec_from_file_location(f"modelgen_emitted_{path.stem}", path)
    if spec is None or spec.loader is None:  # pragma: no cover - a file we just wrote
        raise ModelgenError(f"cannot import {path}")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def set_parameters(params: Any, overrides: Mapping[str, Any]) -> None:
    """Set gains on an emitted parameter record (Python object or C struct): a number is
    broadcast over an array parameter, a sequence is copied."""
    for name, value in overrides.items():
        if not hasattr(params, name):
            raise ModelgenError(f"the emitted controller has no parameter {name!r}")
        current = getattr(params, name)
        if isinstance(current, float):
            setattr(params, name, float(value))
            continue
        size = len(current)
        values = np.broadcast_to(np.asarray(value, dtype=float), (size,))
        for i in range(size):
            current[i] = float(values[i])


def make_controller(kind: str, pipe: Pipeline, emitted: Mapping[str, Path],
                    overrides: Mapping[str, Any]) -> Any:
    """A controller for the simulator: the emitted Python (default), the emitted C through
    ctypes, or the reference implementation; with the experiment's gain overrides."""
    if kind == "reference":
        return ReferenceController(pipe.law.with_overrides(overrides))
    if kind == "c":
        ctl = CController(emitted["c"])
    elif kind == "python":
        ctl = load_emitted_python(emitted["python"] / f"{pipe.arm.name}_controller.py").Controller()
    else:
        raise ModelgenError(f"unknown controller {kind!r}; choose from {', '.join(CONTROLLERS)}")
    set_parameters(ctl.state.params, overrides)
    return ctl


def check_c_against_python(emitted: Mapping[str, Path], pipe: Pipeline, *, samples: int = 200,
                           seed: int = 1) -> float:
    """Run the emitted C and Python steps on the same random test vector; the largest
    difference of the commands relative to their size."""
    rng = np.random.default_rng(seed)
    c = make_controller("c", pipe, emitted, {})
    py = make_controller("python", pipe, emitted, {})
    model = pipe.model
    nj, m = model.n_joints, model.n - model.n_joints
    theta0 = np.asarray(pipe.decomposition.nominal, dtype=float)[:nj]
    worst = 0.0
    for k in range(samples):
        theta = theta0 + rng.uniform(-0.3, 0.3, nj)
        e = rng.uniform(-0.01, 0.01, m)
        p_d = model.end_effector_position(np.r_[theta, e]) + rng.uniform(-0.02, 0.02, 3)
        args = (0.01 * k, theta, e, rng.uniform(0, 20), p_d, rng.uniform(0, 20))
        a, b = c.step(*args), py.step(*args)
        if c.status != py.status:
            raise ModelgenError(f"emitted C and Python disagree on the status at sample {k}: "
                                f"{c.status} vs {py.status}")
        worst = max(worst, float(np.abs(a - b).max() / max(np.abs(b).max(), 1e-300)))
    return worst


__all__ = ["CONTROLLERS", "check_c_against_python", "load_emitted_python", "make_controller",
           "set_parameters"]
