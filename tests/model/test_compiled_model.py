"""The compiled path of the model functions (modelgen.model.compiled): equal to the CasADi
path, batched over configurations, refused when tampered with, and absent without a compiler."""

from __future__ import annotations

import copy
import hashlib
import json
import logging
import subprocess
from pathlib import Path

import numpy as np
import pytest
from helpers import NEEDS_CC

import modelgen
from modelgen import cache
from modelgen import compile as compile_module
from modelgen.model import compiled as compiled_module
from modelgen.model.compiled import COMPILED_FUNCTIONS, generate_source

#: A library that, once loaded, writes a marker file (planted in place of a cached one).
MARKER_C = """#include <stdio.h>
__attribute__((constructor)) static void planted(void) {
    FILE *f = fopen("%s", "w");
    if (f) { fputs("ran", f); fclose(f); }
}
"""
N_POINTS = 5
#: A rigid arm with full body inertias and a prismatic joint: no deflections, so K and
#: dV_e/dq are structurally zero (an empty sparsity in CasADi, dense zeros compiled).
RIGID = {"name": "rigid3", "gravity": [0, 0, -9.81], "end_effector": {"point": [0.05, 0, 0]},
         "chain": [
             {"type": "joint", "name": "th1", "axis": [0, 0, 1]},
             {"type": "body", "name": "b1", "mass": 2.0, "com": [0.1, 0, 0.05],
              "inertia": [0.02, 0.03, 0.04, 0.001, 0.002, 0.003]},
             {"type": "offset", "translation": [0.3, 0, 0]},
             {"type": "joint", "name": "th2", "axis": [0, 1, 0]},
             {"type": "body", "name": "b2", "mass": 1.0, "com": [0.15, 0, 0],
              "inertia": [0.01, 0.02, 0.02, 0, 0, 0]},
             {"type": "offset", "translation": [0.3, 0, 0]},
             {"type": "joint", "name": "s3", "kind": "prismatic", "axis": [1, 0, 0]},
             {"type": "body", "name": "b3", "mass": 0.5,
              "inertia": [0.001, 0.001, 0.001, 0, 0, 0]}]}


@pytest.fixture(scope="module")
def rigid_model():
    return modelgen.derive(modelgen.arm_from_dict(RIGID))


def twin(model: modelgen.Model) -> modelgen.Model:
    """A second handle on ``model``'s functions whose compiled path is its own."""
    other = copy.copy(model)
    other._compiled = None
    return other


def points(model: modelgen.Model, count: int, seed: int) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    size = (count, model.n)
    return {"q": rng.uniform(-1.0, 1.0, size), "qd": rng.uniform(-2.0, 2.0, size),
            "tau": rng.uniform(-5.0, 5.0, size)}


def calls(model: modelgen.Model, x: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Every compiled-capable method at the points ``x`` (single points or batches)."""
    out = {
        "mass_matrix": model.mass_matrix(x["q"]),
        "bias_vector": model.bias_vector(x["q"], x["qd"]),
        "gravity_vector": model.gravity_vector(x["q"]),
        "elastic_force": model.elastic_force(x["q"]),
        "stiffness_matrix": model.stiffness_matrix(x["q"]),
        "end_effector_position": model.end_effector_position(x["q"]),
        "end_effector_jacobian": model.end_effector_jacobian(x["q"]),
        "forward_dynamics": model.forward_dynamics(x["q"], x["qd"], x["tau"]),
    }
    if "damping_matrix" in model.functions:
        out["damping_matrix"] = model.damping_matrix(x["q"])
    return out


def assert_close(a: np.ndarray, b: np.ndarray, what: str) -> None:
    assert a.shape == b.shape, what
    np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12 * max(1.0, np.abs(b).max()),
                               err_msg=what)


@pytest.mark.slow
@NEEDS_CC
@pytest.mark.parametrize("which", ["adam_model", "planar_model", "rigid_model"])
def test_compiled_equals_casadi_single_and_batched(which, request):
    reference = request.getfixturevalue(which)
    model = twin(reference)
    assert model.compile() and model.compiled and not reference.compiled
    expected_names = set(COMPILED_FUNCTIONS) & set(model.functions)
    assert set(model._compiled.specs) == expected_names == set(calls(model, points(model, 1, 0)))
    x = points(model, N_POINTS, seed=3)
    batched = calls(model, x)
    for i in range(N_POINTS):
        one = {k: v[i] for k, v in x.items()}
        single, expected = calls(model, one), calls(reference, one)
        for key in expected_names:
            assert_close(single[key], expected[key], f"{key} at point {i}")
            assert_close(batched[key][i], expected[key], f"batched {key} at point {i}")
    # the compiled forward dynamics solves the compiled equations of motion (paper Eq. 2)
    residual = (np.einsum("nij,nj->ni", batched["mass_matrix"], batched["forward_dynamics"])
                + batched["bias_vector"] + batched["gravity_vector"] + batched["elastic_force"]
                - x["tau"])
    if "damping_matrix" in batched:  # structural damping: - D qd
        residual += np.einsum("nij,nj->ni", batched["damping_matrix"], x["qd"])
    assert np.abs(residual).max() < 1e-9 * max(1.0, np.abs(x["tau"]).max())
    assert_close(model.mass_matrix(np.asfortranarray(x["q"])), batched["mass_matrix"],
                 "a batch in Fortran order")
    assert_close(model.gravity_vector(x["q"][0].tolist()), batched["gravity_vector"][0],
                 "a list")
    assert model.stiffness_matrix().shape == (model.n, model.n)
    assert model.forward_dynamics(x["q"], x["qd"]).shape == (N_POINTS, model.n)


def test_batches_without_compiling_have_the_same_shapes(planar_model):
    x = points(planar_model, 3, seed=4)
    out = calls(planar_model, x)
    n = planar_model.n
    assert out["mass_matrix"].shape == (3, n, n) and out["bias_vector"].shape == (3, n)
    assert out["end_effector_jacobian"].shape == (3, 3, n)
    np.testing.assert_array_equal(out["gravity_vector"][1],
                                  planar_model.gravity_vector(x["q"][1]))
    assert planar_model.mass_matrix(np.zeros((0, n))).shape == (0, n, n)


@pytest.mark.parametrize("compiled", [False, True])
def test_bad_shapes_are_named(planar_model, compiled):
    model = twin(planar_model)
    if compiled and not model.compile():
        pytest.skip("no compiled path here")
    n = model.n
    with pytest.raises(ValueError, match=rf"mass_matrix: q must have shape \({n},\) or "
                                         rf"\(N, {n}\).*got shape \({n + 1},\)"):
        model.mass_matrix(np.zeros(n + 1))
    with pytest.raises(ValueError, match=rf"got shape \(2, 3, {n}\)"):
        model.gravity_vector(np.zeros((2, 3, n)))
    with pytest.raises(ValueError, match=rf"bias_vector: qd has shape \({n},\) but q has "
                                         rf"shape \(4, {n}\)"):
        model.bias_vector(np.zeros((4, n)), np.zeros(n))
    with pytest.raises(ValueError, match="forward_dynamics: tau"):
        model.forward_dynamics(np.zeros((4, n)), np.zeros((4, n)), np.zeros((3, n)))


@pytest.mark.parametrize("compiled", [False, True])
def test_non_finite_coordinates_give_non_finite_results_on_both_paths(planar_model, compiled):
    model = twin(planar_model)
    if compiled and not model.compile():
        pytest.skip("no compiled path here")
    q = np.zeros((2, model.n))
    q[1, 0] = np.nan
    M = model.mass_matrix(q)
    assert np.all(np.isfinite(M[0])) and not np.all(np.isfinite(M[1]))


def test_functions_over_the_work_limit_keep_the_casadi_path(planar_model, monkeypatch):
    _, all_specs = generate_source(planar_model.functions, planar_model.n)
    work = {s.name: compiled_module._work_bytes(s) for s in all_specs}
    limit = work["elastic_force"]
    assert work["mass_matrix"] > limit
    monkeypatch.setattr(compiled_module, "WORK_MAX_BYTES", limit)
    source, specs = generate_source(planar_model.functions, planar_model.n)
    names = {s.name for s in specs}
    assert "elastic_force" in names and "mass_matrix" not in names
    assert "modelgen_mass_matrix" not in source and "modelgen_elastic_force_batch" in source


def test_no_compiler_means_the_casadi_path_with_one_warning(planar_model, fresh, monkeypatch,
                                                            caplog):
    monkeypatch.setattr(compile_module, "compiler", lambda: None)
    first, second = twin(planar_model), twin(planar_model)
    with caplog.at_level(logging.WARNING):
        assert not first.compile() and not second.compile()
    warnings = [r for r in caplog.records if "CasADi path" in r.getMessage()]
    assert len(warnings) == 1 and "no C compiler" in warnings[0].getMessage()
    x = points(planar_model, 2, seed=5)
    for key, value in calls(first, x).items():
        assert_close(value, calls(planar_model, x)[key], key)
    assert not (fresh / "clib").exists() or not list((fresh / "clib").glob("*.so"))


@NEEDS_CC
def test_failed_build_means_the_casadi_path(planar_model, fresh, monkeypatch, caplog):
    monkeypatch.setattr(compiled_module, "COMPILE_FLAGS", ("-fno-such-flag-for-modelgen",))
    model = twin(planar_model)
    with caplog.at_level(logging.WARNING):
        assert not model.compile()
    assert "compiled model functions unavailable" in caplog.text
    q = np.linspace(-0.5, 0.5, model.n)
    assert_close(model.mass_matrix(q), planar_model.mass_matrix(q), "mass_matrix")


def only_library(fresh: Path) -> tuple[Path, Path]:
    (record,) = (fresh / "clib").glob("*.json")
    return record, fresh / "clib" / json.loads(record.read_text())["library"]


def planted_library(tmp_path: Path, marker: Path) -> bytes:
    src = tmp_path / "planted.c"
    src.write_text(MARKER_C % marker)
    out = tmp_path / "planted.so"
    subprocess.run([compile_module.compiler(), "-shared", "-fPIC", "-o", str(out), str(src)],
                   check=True)
    return out.read_bytes()


@NEEDS_CC
def test_library_is_cached_and_reused(planar_model, fresh):
    assert twin(planar_model).compile()
    record, library = only_library(fresh)
    assert json.loads(record.read_text())["sha256"] == hashlib.sha256(
        library.read_bytes()).hexdigest()
    mtime = library.stat().st_mtime_ns
    again = twin(planar_model)
    # what is loaded is a private copy of the checked bytes, named like the library
    assert again.compile() and again._compiled.path.name == library.name
    assert library.stat().st_mtime_ns == mtime


@pytest.mark.slow
@NEEDS_CC
@pytest.mark.parametrize("spoil", ["content", "consistent-record-other-writable", "corrupt"])
def test_tampered_library_is_refused_and_rebuilt(planar_model, fresh, tmp_path, spoil):
    source, _ = generate_source(planar_model.functions, planar_model.n)
    built = compile_module.compile_library(source, f"{planar_model.arm.name}_model",
                                           flags=compiled_module.COMPILE_FLAGS)  # not loaded
    record, library = only_library(fresh)
    assert built.name == library.name and built.read_bytes() == library.read_bytes()
    marker = tmp_path / "marker"
    planted = b"\x7fELF corrupt" if spoil == "corrupt" else planted_library(tmp_path, marker)
    library.write_bytes(planted)
    if spoil != "content":  # a sealed record for it: only the ownership rules or dlopen stop it
        digest = hashlib.sha256(planted).hexdigest()
        library = library.rename(library.with_name(f"{record.stem}-{digest[:16]}.so"))
        content = json.dumps({"library": library.name, "sha256": digest}).encode()
        record.write_bytes(cache.seal(record, compile_module.RECORD_KIND, content,
                                      cache.cache_secret()))
    if spoil == "consistent-record-other-writable":
        library.chmod(0o757)
    model = twin(planar_model)
    assert model.compile()
    assert not marker.exists()
    _, rebuilt = only_library(fresh)
    assert hashlib.sha256(rebuilt.read_bytes()).hexdigest() != hashlib.sha256(
        planted).hexdigest()
    q = np.linspace(-0.4, 0.4, model.n)
    assert_close(model.mass_matrix(q), planar_model.mass_matrix(q), "mass_matrix")

