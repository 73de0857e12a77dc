"""The derivation and library cache holds data only and trusts nothing it did not write."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
import os
import pickle
import shutil
import stat
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import sympy as sp

import modelgen
from modelgen import cache
from modelgen.emit.cbinding import STRICT_FLAGS, CController, compile_shared, compiler
from modelgen.model import catalogue
from modelgen.model.derive import SymbolicModel, cache_key, derive_symbolic

ROOT = Path(__file__).resolve().parent.parent
ADAM_C = ROOT / "generated" / "adam" / "c"
NEEDS_CC = pytest.mark.skipif(compiler() is None, reason="no C compiler (cc/gcc) on PATH")


@pytest.fixture(autouse=True)
def _every_test_fresh(fresh):
    """Every test here with its own cache folder (conftest's ``fresh``)."""
    return fresh


def entry_path(folder: Path, arm: modelgen.Arm) -> Path:
    (path,) = folder.glob(f"{arm.name}-*.json")
    return path


# ---- the expression format ------------------------------------------------------------------


def float_bits(expr: sp.Basic) -> list:
    return [(f._mpf_, f._prec) for f in sp.preorder_traversal(expr) if isinstance(f, sp.Float)]


@pytest.mark.parametrize("arm", [catalogue.adam(), catalogue.flexible_chain(2)],
                         ids=lambda a: a.name)
def test_symbolic_model_round_trips_exactly(arm):
    sym = derive_symbolic(arm)
    back = SymbolicModel.from_data(json.loads(json.dumps(sym.to_data())))
    assert back.q == sym.q and back.qd == sym.qd
    assert back.definitions == sym.definitions
    assert back.compact.keys() == sym.compact.keys()
    for key, mat in sym.compact.items():
        assert back.compact[key] == mat and back.compact[key].shape == mat.shape
        assert [sp.ccode(x) for x in back.compact[key]] == [sp.ccode(x) for x in mat]
        assert sp.srepr(back.compact[key]) == sp.srepr(mat)
    for (_, e1), (_, e2) in zip(back.definitions, sym.definitions, strict=True):
        assert sp.srepr(e1) == sp.srepr(e2) and float_bits(e1) == float_bits(e2)


def test_unusual_numbers_and_symbols_round_trip():
    x = sp.Symbol("x", real=True, positive=True)
    exprs = [sp.Float("0.1", 30) * x, sp.Rational(-3, 7) + x ** sp.Rational(1, 3),
             sp.Integer(2) ** 300 * sp.exp(-x), sp.pi * sp.E * sp.atan2(x, 2),
             sp.Float(-2.5e-300), sp.Float(0.0)]
    enc = cache.ExprEncoder()
    ids = [enc.add(e) for e in exprs]
    back = cache.decode_exprs(json.loads(json.dumps(enc.nodes)))
    for i, e in zip(ids, exprs, strict=True):
        assert back[i] == e and sp.srepr(back[i]) == sp.srepr(e)
        assert float_bits(back[i]) == float_bits(e)


@pytest.mark.parametrize("nodes", [
    [["S", "x", {}], ["f", "__import__", 0]],           # a name outside the known functions
    [["S", "x", {}], ["Lambda", 0, 0]],                 # a node type outside the whitelist
    [["S", "x", {"__class__": True}]],                  # an unknown assumption
    [["S", "x);exit(1", {}]],                           # a name that is not an identifier
    [["S", "x", {}], ["A", 0, 2]],                      # a forward reference (a cycle)
    [["I", 10 ** 2000]],                                # an unbounded integer
    [["S", "x", {}]] + [["f", "sin", i] for i in range(cache.MAX_DEPTH + 1)],  # too deep
    {"nodes": []},                                      # not a table
    [["C", ["pi"]]],                                    # a constant's name not a string
    [["S", "x", {}], ["f", ["sin"], 0]],                # a function's name not a string
])
def test_decoder_rejects_anything_outside_the_format(nodes):
    with pytest.raises(cache.ExprFormatError):
        cache.decode_exprs(nodes)


# ---- derivation entries ---------------------------------------------------------------------


def test_cache_folder_is_created_private_and_entries_are_data(fresh):
    arm = catalogue.flexible_chain(1)
    modelgen.derive(arm)
    assert stat.S_IMODE(fresh.stat().st_mode) == 0o700
    entry = entry_path(fresh, arm)
    assert stat.S_IMODE(entry.stat().st_mode) == 0o600
    assert json.loads(entry.read_bytes())["key"] == cache_key(arm)
    assert modelgen.derive(arm).from_cache


def test_emitted_code_from_a_cached_model_is_identical(fresh, tmp_path):
    from modelgen.emit import Target, emit
    from modelgen.pipeline import build_pipeline

    arm_file = ROOT / "arms" / "adam.yaml"
    out = []
    for run in ("derived", "cached"):
        pipe = build_pipeline(arm_file)
        assert pipe.model.from_cache == (run == "cached")
        emit(pipe.law, Target.C, tmp_path / run)
        out.append({p.name: p.read_bytes() for p in (tmp_path / run).iterdir()})
    assert out[0] == out[1]


class _Touch:
    """A pickle payload that creates a file when unpickled."""

    def __init__(self, path: Path):
        self.path = path

    def __reduce__(self):
        return (Path.touch, (self.path,))


@pytest.mark.parametrize("suffix", [".pkl", ".json"])
def test_planted_pickle_entry_does_not_run(fresh, tmp_path, suffix):
    arm = catalogue.flexible_chain(1)
    key = cache_key(arm)
    marker = tmp_path / "marker"
    fresh.mkdir(mode=0o700)
    (fresh / f"{arm.name}-{key[:20]}{suffix}").write_bytes(
        pickle.dumps({"key": key, "payload": _Touch(marker)}))
    model = modelgen.derive(arm)
    assert not marker.exists()
    assert not model.from_cache
    assert modelgen.derive(arm).from_cache


@pytest.mark.parametrize("edit", ["import-node", "code-in-a-name", "stray-symbol",
                                  "renamed-definition"])
def test_entry_with_hostile_node_is_rebuilt(fresh, caplog, edit):
    arm = catalogue.flexible_chain(1)
    first = modelgen.derive(arm)
    path = entry_path(fresh, arm)
    entry = json.loads(path.read_bytes())
    sym = entry["symbolic"]
    if edit == "import-node":
        sym["nodes"][-1] = ["f", "__import__", 0]
    elif edit == "code-in-a-name":
        sym["nodes"][sym["q"][0]] = ["S", 'theta1; system("x")', {}]
    elif edit == "stray-symbol":  # an identifier, but not an input or an intermediate
        sym["nodes"].append(["S", "injected", {}])
        sym["compact"]["mass_matrix"][2][0] = len(sym["nodes"]) - 1
    else:
        sym["nodes"][sym["definitions"][0][0]] = ["S", "injected", {}]
    path.write_text(json.dumps(entry))
    with caplog.at_level(logging.WARNING):
        model = modelgen.derive(arm)
    assert not model.from_cache and "rebuilding" in caplog.text
    assert model.symbolic.compact == first.symbolic.compact
    assert modelgen.derive(arm).from_cache


@pytest.mark.parametrize("spoil", ["other-uid", "other-writable", "group-writable", "symlink"])
def test_untrusted_entry_is_refused(fresh, tmp_path, spoil, caplog):
    arm = catalogue.flexible_chain(1)
    modelgen.derive(arm)
    path = entry_path(fresh, arm)
    if spoil == "other-uid":
        os.chown(path, 65534, -1)
    elif spoil == "other-writable":
        path.chmod(0o666)
    elif spoil == "group-writable":
        path.chmod(0o620)
    else:
        elsewhere = tmp_path / "elsewhere.json"
        shutil.copy(path, elsewhere)
        path.unlink()
        path.symlink_to(elsewhere)
    with caplog.at_level(logging.WARNING):
        model = modelgen.derive(arm)
    assert not model.from_cache
    assert "refusing" in caplog.text
    # the rebuilt entry replaced the refused one and is used again
    assert not path.is_symlink() and path.stat().st_uid == os.getuid()
    assert modelgen.derive(arm).from_cache


@pytest.mark.parametrize("spoil", ["other-uid", "other-writable", "symlink", "a-file"])
def test_untrusted_cache_folder_means_no_cache(fresh, tmp_path, monkeypatch, spoil, caplog):
    arm = catalogue.flexible_chain(1)
    if spoil == "a-file":
        fresh.write_text("not a folder")
    elif spoil == "symlink":
        (tmp_path / "real").mkdir(mode=0o700)
        fresh.symlink_to(tmp_path / "real")
    else:
        fresh.mkdir(mode=0o700)
        if spoil == "other-uid":
            os.chown(fresh, 65534, -1)
        else:
            fresh.chmod(0o777)
    with caplog.at_level(logging.WARNING):
        first = modelgen.derive(arm)
        second = modelgen.derive(arm)
    assert not first.from_cache and not second.from_cache
    assert "working without the cache" in caplog.text
    assert caplog.text.count("working without the cache") == 1  # warned once
    if spoil != "a-file":
        assert not any(Path(os.path.realpath(fresh)).iterdir())
    q = np.full(first.n, 0.1)
    np.testing.assert_array_equal(first.mass_matrix(q), second.mass_matrix(q))


def test_other_user_is_refused_through_getuid(fresh, monkeypatch, caplog):
    arm = catalogue.flexible_chain(1)
    modelgen.derive(arm)
    monkeypatch.setattr(os, "getuid", lambda: 12345)
    with caplog.at_level(logging.WARNING):
        assert not modelgen.derive(arm).from_cache
    assert "not by the current user" in caplog.text


@pytest.mark.parametrize("length", [63, 240])
def test_long_arm_names_give_short_file_names(fresh, length):
    base = catalogue.flexible_chain(1)
    arm = dataclasses.replace(base, name="a" * length)
    assert not modelgen.derive(arm).from_cache
    (entry,) = fresh.iterdir()
    assert len(entry.name) <= cache.STEM_MAX + 30
    assert modelgen.derive(arm).from_cache


def test_unwritable_cache_entry_is_a_warning(fresh, monkeypatch, caplog):
    def refuse(path, data):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(sys.modules["modelgen.model.cached"], "write_atomic", refuse)
    with caplog.at_level(logging.WARNING):
        assert not modelgen.derive(catalogue.flexible_chain(1)).from_cache
    assert "could not write the cache entry" in caplog.text


# ---- compiled libraries ---------------------------------------------------------------------

TINY_H = """#ifndef TINY_CONTROLLER_H
#define TINY_CONTROLLER_H
typedef struct { double k; } tiny_params;
typedef struct { double x; tiny_params params; } tiny_state;
typedef struct { double u; } tiny_inputs;
typedef struct { double y; } tiny_outputs;
void tiny_controller_init(tiny_state *s);
int tiny_controller_step(tiny_state *s, const tiny_inputs *in, tiny_outputs *out);
#endif
"""
TINY_C = """#include "tiny_controller.h"
void tiny_controller_init(tiny_state *s) { s->x = 0.0; s->params.k = 2.0; }
int tiny_controller_step(tiny_state *s, const tiny_inputs *in, tiny_outputs *out) {
    s->x += s->params.k * in->u;
    out->y = s->x;
    return 0;
}
"""
MARKER_C = """#include <stdio.h>
__attribute__((constructor)) static void planted(void) {
    FILE *f = fopen("%s", "w");
    if (f) { fputs("ran", f); fclose(f); }
}
"""


@pytest.fixture
def tiny(tmp_path) -> Path:
    """A minimal emitted C folder (same layout as the emitter's)."""
    folder = tmp_path / "tiny"
    folder.mkdir()
    (folder / "tiny_controller.h").write_text(TINY_H)
    (folder / "tiny_controller.c").write_text(TINY_C)
    layout = {"params": [["k", None]], "state": [["x", None]], "inputs": [["u", None]],
              "outputs": [["y", None]], "functions": []}
    (folder / "manifest.json").write_text(json.dumps({"arm": "tiny", "layout": layout}))
    return folder


def check_tiny(c_dir: Path) -> None:
    c = CController(c_dir)
    c.set_inputs(u=1.5)
    assert c.call_step() == 0 and c.outputs.y == 3.0


def planted_library(tmp_path: Path, marker: Path) -> bytes:
    src = tmp_path / "planted.c"
    src.write_text(MARKER_C % marker)
    out = tmp_path / "planted.so"
    subprocess.run([compiler(), "-shared", "-fPIC", "-o", str(out), str(src)], check=True)
    return out.read_bytes()


def record_of(fresh: Path) -> tuple[Path, Path]:
    (record,) = (fresh / "clib").glob("*.json")
    return record, fresh / "clib" / json.loads(record.read_text())["library"]


@NEEDS_CC
def test_library_is_recorded_and_reused(fresh, tiny):
    first = compile_shared(tiny)
    record, library = record_of(fresh)
    assert library == first
    assert json.loads(record.read_text())["sha256"] == hashlib.sha256(
        library.read_bytes()).hexdigest()
    assert stat.S_IMODE((fresh / "clib").stat().st_mode) == 0o700
    mtime = library.stat().st_mtime_ns
    assert compile_shared(tiny) == first and library.stat().st_mtime_ns == mtime
    check_tiny(tiny)
    assert not list((fresh / "clib").glob(".tmp-*"))


@NEEDS_CC
def test_planted_library_at_the_old_name_is_not_loaded(fresh, tiny, tmp_path):
    marker = tmp_path / "marker"
    digest = hashlib.sha256((tiny / "tiny_controller.c").read_bytes()
                            + (tiny / "tiny_controller.h").read_bytes()
                            + " ".join(STRICT_FLAGS).encode()).hexdigest()[:16]
    (fresh / "clib").mkdir(parents=True, mode=0o700)
    (fresh / "clib" / f"libtiny_controller-{digest}.so").write_bytes(
        planted_library(tmp_path, marker))
    check_tiny(tiny)
    assert not marker.exists()


@NEEDS_CC
@pytest.mark.parametrize("spoil", ["content", "other-uid", "other-writable", "record-other-uid"])
def test_planted_library_at_the_recorded_name_is_not_loaded(fresh, tiny, tmp_path, spoil):
    marker = tmp_path / "marker"
    compile_shared(tiny)
    record, library = record_of(fresh)
    planted = planted_library(tmp_path, marker)
    library.write_bytes(planted)
    if spoil != "content":  # a consistent record: only the ownership rules stop it
        entry = json.loads(record.read_text())
        entry["sha256"] = hashlib.sha256(planted).hexdigest()
        record.write_text(json.dumps(entry))
    if spoil == "other-uid":
        os.chown(library, 65534, -1)
    elif spoil == "other-writable":
        library.chmod(0o757)
    elif spoil == "record-other-uid":
        os.chown(record, 65534, -1)
    check_tiny(tiny)
    assert not marker.exists()
    assert record.stat().st_uid == os.getuid()
    _, rebuilt = record_of(fresh)
    assert hashlib.sha256(rebuilt.read_bytes()).hexdigest() != hashlib.sha256(
        planted).hexdigest()


@NEEDS_CC
@pytest.mark.parametrize("recorded", [False, True])
def test_corrupt_library_is_rebuilt(fresh, tiny, recorded):
    library = compile_shared(tiny)
    library.write_bytes(b"\x7fELF corrupt")
    if recorded:  # the record matches the corrupt file: only dlopen finds out
        record, _ = record_of(fresh)
        entry = json.loads(record.read_text())
        entry["sha256"] = hashlib.sha256(b"\x7fELF corrupt").hexdigest()
        record.write_text(json.dumps(entry))
    check_tiny(tiny)
    check_tiny(tiny)


@NEEDS_CC
def test_cache_dir_naming_a_file_still_binds(fresh, tmp_path, caplog):
    fresh.write_text("not a folder")
    c_dir = tmp_path / "adam_c"
    shutil.copytree(ADAM_C, c_dir)
    with caplog.at_level(logging.WARNING):
        c = CController(c_dir)
        model = modelgen.derive(catalogue.adam())
    assert "working without the cache" in caplog.text
    q = np.linspace(-0.3, 0.3, model.n)
    np.testing.assert_allclose(c.function("mass_matrix", q), model.mass_matrix(q), rtol=1e-9,
                               atol=1e-12)
    assert fresh.read_text() == "not a folder"


BIND_ROUNDS = """
import os, sys, time
from pathlib import Path
from modelgen.emit.cbinding import CController
c_dir, base, me, n = Path(sys.argv[1]), Path(sys.argv[2]), sys.argv[3], int(sys.argv[4])
errors = []
for r in range(5):
    sync = base / f"sync{r}"
    sync.mkdir(parents=True, exist_ok=True)
    (sync / me).touch()
    deadline = time.monotonic() + 60
    while len(list(sync.iterdir())) < n and time.monotonic() < deadline:
        time.sleep(0.001)
    os.environ["MODELGEN_CACHE_DIR"] = str(base / f"round{r}")
    try:  # every round runs, so that the others never wait for a failed process
        c = CController(c_dir)
        c.set_inputs(u=1.5)
        assert c.call_step() == 0 and c.outputs.y == 3.0
    except Exception as exc:
        errors.append(f"round {r}: {exc!r}")
sys.exit("\\n".join(errors) or None)
"""


@NEEDS_CC
def test_concurrent_bindings_all_succeed(tiny, tmp_path):
    """4 processes bind the same emitted C 5 times, each time into an empty cache together."""
    base = tmp_path / "shared"
    procs = [subprocess.Popen([sys.executable, "-c", BIND_ROUNDS, str(tiny), str(base), str(i),
                               "4"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for i in range(4)]
    results = [p.communicate(timeout=120) for p in procs]
    assert [p.returncode for p in procs] == [0, 0, 0, 0], [err for _, err in results]
    for r in range(5):
        clib = base / f"round{r}" / "clib"
        assert len(list(clib.glob("*.json"))) == 1
        assert not list(clib.glob(".tmp-*"))
