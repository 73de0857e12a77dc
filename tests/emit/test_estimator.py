"""The emitted estimator of ADAM (static and Kalman): the C compiles warning-free under the
strict flags and holds no allocation; C, the emitted Python and the NumPy reference agree to
1e-12 on random readings, status bits included (a gauge out of range, an innovation too large,
a reading that is not finite); the static map inverts the measurement model; the Kalman
filter's estimates settle on deflections that a static load holds, with noise off."""

from __future__ import annotations

import ctypes
import importlib.util
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

import modelgen
from modelgen.control.estimator import (
    ESTIMATOR_GAUGE_RANGE,
    ESTIMATOR_INNOVATION,
    ESTIMATOR_NOT_FINITE,
    ReferenceEstimator,
    force_coefficients,
)
from modelgen.emit import Target
from modelgen.emit.cbinding import STRICT_FLAGS
from modelgen.emit.estimator_spec import build_estimator, estimator_files
from modelgen.model import catalogue
from modelgen.model.measurement import measurement_model
from modelgen.pipeline import build_pipeline

D = ctypes.c_double


@pytest.fixture(scope="module", params=["kalman", "static"])
def emitted(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> Any:
    data = yaml.safe_load((catalogue.ARMS_DIR / "adam.yaml").read_text())
    data["sensors"]["estimator"] = request.param
    pipe = build_pipeline(modelgen.arm_from_dict(data))
    out = tmp_path_factory.mktemp(f"estimator-{request.param}")
    for target in Target:
        for name, text in estimator_files(pipe.law, target):
            (out / name).write_text(text)
    return pipe, out


def _python(out: Path) -> Any:
    spec = importlib.util.spec_from_file_location(f"est_{out.name}", out / "adam_estimator.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _c(out: Path, sizes: dict[str, int]) -> tuple[Any, Any, Any, Any]:
    from modelgen.compile import compile_library

    library = compile_library((out / "adam_estimator.c").read_text(), f"est_{out.name}",
                              headers={"adam_estimator.h": (out / "adam_estimator.h").read_text()},
                              flags=STRICT_FLAGS)
    lib = ctypes.CDLL(str(library))
    nj, ne, ng, nf, ns = (sizes[k] for k in ("NJ", "NE", "NG", "NF", "NS"))

    class Inputs(ctypes.Structure):
        _fields_ = [("gauges", D * ng), ("encoders", D * nj), ("force", D * nf)]

    class State(ctypes.Structure):
        _fields_ = [("started", D), ("theta", D * nj), ("theta_dot", D * nj), ("x", D * ns)]

    class Outputs(ctypes.Structure):
        _fields_ = [("theta", D * nj), ("theta_dot", D * nj), ("e", D * ne), ("e_dot", D * ne),
                    ("f_n", D)]

    return lib, Inputs, State, Outputs


def _sizes(out: Path) -> dict[str, int]:
    header = (out / "adam_estimator.h").read_text()
    return {k: int(v) for k, v in re.findall(r"#define ADAM_ESTIMATOR_(N[A-Z]) (\d+)", header)}


def _outputs(o: Any) -> np.ndarray:
    return np.concatenate([np.asarray(o.theta), np.asarray(o.theta_dot), np.asarray(o.e),
                           np.asarray(o.e_dot), [o.f_n]])


@pytest.mark.slow
@pytest.mark.needs_cc
def test_c_python_and_reference_agree(emitted: Any) -> None:
    pipe, out = emitted
    source = (out / "adam_estimator.c").read_text()
    assert not re.search(r"\b(malloc|calloc|realloc|free|for|while)\b", source)
    sizes = _sizes(out)
    lib, Inputs, State, Outputs = _c(out, sizes)
    py = _python(out).Estimator()
    design, _ = build_estimator(pipe.law)
    ref = ReferenceEstimator(design, force_coefficients(pipe.law, design))
    state, inputs, outputs = State(), Inputs(), Outputs()
    lib.adam_estimator_init(ctypes.byref(state))
    rng = np.random.default_rng(7)
    seen = set()
    for k in range(120):
        gauges = rng.normal(0.0, 3e-4, sizes["NG"])
        if k % 17 == 5:
            gauges[k % sizes["NG"]] = 3e-3                 # beyond the 2e-3 range
        encoders = np.array([0.0, 0.52, -0.52]) + rng.normal(0.0, 0.4, sizes["NJ"])
        force = rng.normal(0.0, 10.0, sizes["NF"])
        if k == 60:
            force[1] = np.nan
        r = ref.step(gauges, encoders, force)
        status_py = py.step(gauges, encoders, force)
        inputs.gauges[:], inputs.encoders[:], inputs.force[:] = gauges, encoders, force
        status_c = lib.adam_estimator_step(ctypes.byref(state), ctypes.byref(inputs),
                                           ctypes.byref(outputs))
        assert r.status == status_py == status_c, k
        seen.add(r.status)
        want = np.concatenate([r.theta, r.theta_dot, r.e, r.e_dot, [r.f_n]])
        np.testing.assert_allclose(_outputs(py.outputs), want, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(_outputs(outputs), want, rtol=1e-12, atol=1e-12)
    assert ESTIMATOR_NOT_FINITE in seen
    assert any(s > 0 and s & ESTIMATOR_GAUGE_RANGE for s in seen)
    if design.kind == "kalman":       # random readings are far from any vibration
        assert any(s > 0 and s & ESTIMATOR_INNOVATION for s in seen)


def test_static_map_inverts_the_measurement_model(emitted: Any) -> None:
    pipe, out = emitted
    design, _ = build_estimator(pipe.law)
    mm = measurement_model(pipe.model.arm)
    rng = np.random.default_rng(2)
    q = np.concatenate([[0.1, 0.5, -0.4], rng.normal(0.0, 1e-3, 4)])
    est = ReferenceEstimator(design, force_coefficients(pipe.law, design))
    reading = est.step(mm.gauge_readings(q), q[:3], 10.0 * force_coefficients(
        pipe.law, design)(q))
    np.testing.assert_allclose(reading.e, q[3:], rtol=1e-9)
    np.testing.assert_allclose(reading.theta, q[:3], rtol=1e-15)
    assert reading.f_n == pytest.approx(10.0, rel=1e-12)


def test_kalman_settles_on_a_held_deflection(adam_pipeline: Any) -> None:
    # Deflections held by a static load, read by noise-free gauges: the estimate must settle
    # on them (the filter's equilibrium state takes the load), from a start 2 mm away.
    design, _ = build_estimator(adam_pipeline.law)
    assert design.kind == "kalman"
    mm = measurement_model(adam_pipeline.model.arm)
    est = ReferenceEstimator(design, lambda q: np.ones(len(design.force_axes)))
    theta = np.radians([0.0, 30.0, -30.0])
    held = np.array([2e-5, -6e-4, 1e-5, -8e-4])
    est.step(mm.gauge_readings(np.concatenate([theta, held + 2e-3])), theta, np.zeros(3))
    for _ in range(150):                                   # 1.5 s at 100 Hz
        out = est.step(mm.gauge_readings(np.concatenate([theta, held])), theta, np.zeros(3))
    assert np.all(np.abs(out.e - held) <= 0.01 * np.abs(held))
    assert np.all(np.abs(out.e_dot) < 1e-6)
