"""The derivation and library cache holds data only and trusts nothing it did not write."""

from __future__ import annotations

import copy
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
from helpers import reseal

import modelgen
from modelgen import cache, expr_format
from modelgen.compile import compile_library, compiler
from modelgen.emit.cbinding import STRICT_FLAGS, CController, compile_shared
from modelgen.model import catalogue
from modelgen.model.cached import cache_key
from modelgen.model.derive import derive_symbolic
from modelgen.model.symbolic import SymbolicModel

ROOT = Path(__file__).resolve().parent.parent
ADAM_C = ROOT / "generated" / "adam" / "c"
NEEDS_CC = pytest.mark.needs_cc  # skipped where there is no C compiler (conftest)


@pytest.fixture(autouse=True)
def _every_test_fresh(fresh):
    """Every test here with its own cache folder (conftest's ``fresh``)."""
    return fresh


def entry_path(folder: Path, arm: modelgen.Arm) -> Path:
    (path,) = folder.glob(f"{arm.name}-*.json")
    return path


# ---- the expression format ------------------------------------------------------------------


def test_a_float_nodes_value_is_mpmaths_without_mpmath():
    """The value the format checks a float node by (its range, a power's exponent) is the
    node's number correctly rounded to a double: within one unit in the last place of
    mpmath's (not correctly rounded) conversion, and refused exactly where mpmath's is zero or
    infinite, over random normal-form floats of every size."""
    import math
    import random

    from mpmath.libmp import to_float

    rng = random.Random(3)
    for _ in range(5000):
        bits = rng.randint(1, 300)
        mantissa = rng.getrandbits(bits) | 1 | (1 << (bits - 1))
        exponent = rng.randint(-1400, 1100)
        node = ["F", 0, mantissa, exponent, bits, max(bits, 53)]
        low, high = -1073, 1024
        theirs = (to_float((0, mantissa, exponent, bits)) if low <= exponent + bits <= high
                  else math.inf)
        if theirs == 0.0 or not math.isfinite(theirs):
            with pytest.raises(expr_format.ExprFormatError):
                expr_format._float_value(node)
        else:
            assert abs(expr_format._float_value(node) - theirs) <= math.ulp(theirs)


def float_bits(expr: sp.Basic) -> list:
    return [(f._mpf_, f._prec) for f in sp.preorder_traversal(expr) if isinstance(f, sp.Float)]


@pytest.mark.slow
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
             sp.Integer(2) ** 62 * sp.exp(-x), sp.pi * sp.E * sp.atan2(x, 2),
             sp.Float(-2.5e-300), sp.Float(0.0)]
    enc = expr_format.ExprEncoder()
    ids = [enc.add(e) for e in exprs]
    back = expr_format.decode_exprs(json.loads(json.dumps(enc.nodes)))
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
    [["I", 2 ** 63]],                                   # beyond a C integer constant
    [["Q", 1, 2 ** 63]], [["Q", 2, 4]], [["Q", 3, 1]],  # big, or not in lowest terms
    [["S", "x", {}]] + [["f", "sin", i] for i in range(expr_format.MAX_DEPTH + 1)],  # too deep
    {"nodes": []},                                      # not a table
    [["C", ["pi"]]],                                    # a constant's name not a string
    [["S", "x", {}], ["f", ["sin"], 0]],                # a function's name not a string
])
def test_decoder_rejects_anything_outside_the_format(nodes):
    with pytest.raises(expr_format.ExprFormatError):
        expr_format.decode_exprs(nodes)



X_NODE = ["S", "x", {}]
BIG = 2 ** 62


@pytest.mark.parametrize("nodes", [
    [["I", 10], ["I", 10 ** 1000], ["P", 0, 1]],                   # 10**(10**1000)
    [["I", 10], ["I", 65], ["P", 0, 1]],                           # an exponent beyond 64
    [["I", 10], ["Q", 1, 65], ["P", 0, 1]],                        # its denominator too
    [X_NODE, ["F", 0, 1, 7, 1, 53], ["P", 0, 1]],                  # a float exponent of 128
    [["I", 10], ["I", 64], ["P", 0, 1], ["P", 2, 1], ["P", 3, 1]],  # powers of powers
    [X_NODE, ["I", 64], ["P", 0, 1], ["P", 2, 1], ["P", 3, 1]],   # x**(64**3)
    [["I", BIG], ["M", *[0] * 600]],                               # a product of big integers
    [["Q", 1, BIG]] + [["Q", 1, BIG - i] for i in range(1, 600)]
    + [["A", *range(600)]],                                        # a sum of rationals
    [X_NODE, ["F", 0, 3, 0, 4000, 53], ["M", 0, 1]],               # a mantissa's bits mismatched
    [["F", 0, 4, 0, 3, 53]], [["F", 0, -3, 0, 2, 53]],            # even, negative mantissas
    [["F", 0, 2 ** 60 + 1, 0, 61, 53]],                            # more bits than precision
    [["F", 0, 1, 0, 1, 4096]],                                     # precision beyond 1024 bits
    [["F", 1, 0, 0, 0, 53]], [["F", 0, 0, -123, -1, 53]],          # a signed zero, mpmath's nan
    [["F", -1, 1, 0, 1, 53]],                                      # a sign that is not 0 or 1
    [X_NODE, ["F", 0, 1, 2 ** 31, 1, 53], ["M", 0, 1]],            # 2**(2**31): inf as a double
    [["F", 0, 1, 1024, 1, 53]], [["F", 0, 1, -1100, 1, 53]],       # beyond a double's range
])
def test_decoder_bounds_the_values_not_just_the_sizes(nodes):
    with pytest.raises(expr_format.ExprFormatError):
        expr_format.decode_exprs(nodes)


def test_values_at_the_bounds_are_held():
    x = sp.Symbol("x")
    exprs = [sp.Integer(BIG), sp.Rational(-BIG, BIG + 1), x ** 64,
             sp.Pow(x ** 64, 64, evaluate=False), sp.Float(2.0 ** 1023), sp.Float(5e-324),
             sp.Float("1.5", 300) * x,
             sp.Pow(x, sp.Rational(-63, 64), evaluate=False)]
    enc = expr_format.ExprEncoder()
    ids = [enc.add(e) for e in exprs]
    back = expr_format.decode_exprs(json.loads(json.dumps(enc.nodes)))
    assert [back[i] for i in ids] == exprs


@pytest.mark.parametrize("expr", [sp.Integer(2) ** 64, sp.Pow(10, 65, evaluate=False),
                                  sp.Pow(sp.Symbol("x"), 10 ** 6), sp.Float("1e400"),
                                  sp.Float("1e-400"), sp.Float(1.0, 2000)])
def test_encoder_never_writes_what_the_decoder_refuses(expr):
    with pytest.raises(expr_format.ExprFormatError):
        expr_format.ExprEncoder().add(expr)

# ---- derivation entries ---------------------------------------------------------------------


def test_cache_folder_is_created_private_and_entries_are_data(fresh):
    arm = catalogue.flexible_chain(1)
    modelgen.derive(arm)
    assert stat.S_IMODE(fresh.stat().st_mode) == 0o700
    entry = entry_path(fresh, arm)
    assert stat.S_IMODE(entry.stat().st_mode) == 0o600
    assert json.loads(entry.read_bytes())["key"] == cache_key(arm)
    assert modelgen.derive(arm).from_cache


@pytest.mark.slow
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
    reseal(path, "entry", entry)  # a valid MAC: the decoder's checks stop it
    with caplog.at_level(logging.WARNING):
        model = modelgen.derive(arm)
    assert not model.from_cache and "rebuilding" in caplog.text
    assert model.symbolic.compact == first.symbolic.compact
    assert modelgen.derive(arm).from_cache


# ---- the cache key and the MAC --------------------------------------------------------------


def test_key_path_is_outside_the_cache(monkeypatch, tmp_path):
    monkeypatch.setenv(cache.KEY_ENV, str(tmp_path / "k"))
    assert cache.key_path() == tmp_path / "k"
    monkeypatch.delenv(cache.KEY_ENV)
    monkeypatch.setenv("XDG_CONFIG_HOME", str(tmp_path / "config"))
    assert cache.key_path() == tmp_path / "config" / "modelgen" / "cache-key"
    monkeypatch.delenv("XDG_CONFIG_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert cache.key_path() == tmp_path / "home" / ".config" / "modelgen" / "cache-key"


def test_key_file_is_created_private_and_entries_are_sealed(fresh, tmp_path, monkeypatch):
    key_file = tmp_path / "config" / "modelgen" / "cache-key"
    monkeypatch.setenv(cache.KEY_ENV, str(key_file))
    arm = catalogue.flexible_chain(1)
    assert not modelgen.derive(arm).from_cache
    assert stat.S_IMODE(key_file.stat().st_mode) == 0o600
    assert stat.S_IMODE(key_file.parent.stat().st_mode) == 0o700
    assert len(bytes.fromhex(key_file.read_text())) == cache.KEY_BYTES
    entry = json.loads(entry_path(fresh, arm).read_bytes())
    assert list(entry)[0] == "mac" and len(entry["mac"]) == 64
    assert modelgen.derive(arm).from_cache


def test_a_cache_without_its_key_file_is_rebuilt(fresh, tmp_path, monkeypatch, caplog):
    """A cache carried to another key (another user's or machine's) is derived again."""
    arm = catalogue.flexible_chain(1)
    modelgen.derive(arm)
    monkeypatch.setenv(cache.KEY_ENV, str(tmp_path / "other" / "cache-key"))
    with caplog.at_level(logging.WARNING):
        assert not modelgen.derive(arm).from_cache
    assert "MAC does not verify" in caplog.text
    assert modelgen.derive(arm).from_cache


def test_concurrent_first_uses_agree_on_one_key(tmp_path, monkeypatch):
    monkeypatch.setenv(cache.KEY_ENV, str(tmp_path / "keys" / "cache-key"))
    script = "from modelgen import cache; print(cache.cache_secret().hex())"
    procs = [subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE,
                              text=True) for _ in range(4)]
    keys = {p.communicate(timeout=60)[0].strip() for p in procs}
    assert keys == {(tmp_path / "keys" / "cache-key").read_text().strip()}
    assert not list((tmp_path / "keys").glob(".tmp-*"))



def test_key_file_without_hard_links(tmp_path, monkeypatch):
    def no_links(src, dst):
        raise PermissionError(1, "Operation not permitted")

    key_file = tmp_path / "keys" / "cache-key"
    monkeypatch.setenv(cache.KEY_ENV, str(key_file))
    monkeypatch.setattr(os, "link", no_links)
    secret = cache.cache_secret()
    assert secret is not None and len(secret) == cache.KEY_BYTES
    assert stat.S_IMODE(key_file.stat().st_mode) == 0o600
    assert cache.cache_secret() == secret and not list(key_file.parent.glob(".tmp-*"))

@pytest.mark.parametrize("spoil", ["group-readable", "other-writable", "other-uid", "symlink",
                                   "folder-other-writable", "malformed"])
def test_untrusted_key_file_means_no_cache(fresh, tmp_path, monkeypatch, caplog, spoil):
    folder = tmp_path / "keys"
    folder.mkdir(mode=0o700)
    key_file = folder / "cache-key"
    key_file.write_text("ab" * cache.KEY_BYTES)
    key_file.chmod(0o600)
    if spoil == "group-readable":
        key_file.chmod(0o640)
    elif spoil == "other-writable":
        key_file.chmod(0o602)
    elif spoil == "other-uid":
        os.chown(key_file, 65534, -1)
    elif spoil == "symlink":
        key_file.rename(folder / "real")
        key_file.symlink_to(folder / "real")
    elif spoil == "folder-other-writable":
        folder.chmod(0o777)
    else:
        key_file.write_text("not a key")
    monkeypatch.setenv(cache.KEY_ENV, str(key_file))
    arm = catalogue.flexible_chain(1)
    with caplog.at_level(logging.WARNING):
        assert not modelgen.derive(arm).from_cache
        assert not modelgen.derive(arm).from_cache
    assert caplog.text.count("the cache key is not usable") == 1
    assert not list(fresh.glob("*.json"))


def _changed_number(entry: dict) -> dict:
    """``entry`` with its first float node (a physical number) scaled by 1.5."""
    nodes = entry["symbolic"]["nodes"]
    i = next(i for i, n in enumerate(nodes) if n[0] == "F" and n[2] > 1)
    value = sp.Float._new(tuple(nodes[i][1:5]), nodes[i][5])
    enc = expr_format.ExprEncoder()
    enc.add(sp.Float(float(value) * 1.5, precision=nodes[i][5]))
    nodes[i] = enc.nodes[0]
    return entry


@pytest.mark.parametrize("forgery", ["changed-number", "resealed-with-another-key",
                                     "copied-from-another-arm", "unsealed"])
def test_changed_or_forged_entry_is_refused(fresh, caplog, forgery):
    arm = catalogue.flexible_chain(1)
    first = modelgen.derive(arm)
    path = entry_path(fresh, arm)
    entry = json.loads(path.read_bytes())
    if forgery == "changed-number":  # the old MAC kept
        path.write_text(json.dumps(_changed_number(entry), separators=(",", ":")))
    elif forgery == "resealed-with-another-key":
        reseal(path, "entry", _changed_number(entry), key=os.urandom(cache.KEY_BYTES))
    elif forgery == "copied-from-another-arm":  # sealed by modelgen, for another name
        other = dataclasses.replace(arm, name="other")
        modelgen.derive(other)
        path.write_bytes(entry_path(fresh, other).read_bytes())
    else:  # an entry as written before entries were sealed
        del entry["mac"]
        path.write_text(json.dumps(_changed_number(entry)))
    with caplog.at_level(logging.WARNING):
        model = modelgen.derive(arm)
    assert not model.from_cache and "refusing" in caplog.text
    assert model.symbolic.compact == first.symbolic.compact
    assert modelgen.derive(arm).from_cache



@pytest.mark.parametrize("forged", [
    lambda n: [["I", 10], ["I", 10 ** 1000], ["P", n, n + 1]],   # emit ran past 90 s
    lambda n: [["F", 0, 3, 0, 4000, 53]],                        # derive hung in mpmath
    lambda n: [["F", 0, 1, 2 ** 31, 1, 53]],                     # emit wrote M[0] = inf;
], ids=["huge-power", "float-bits-mismatched", "float-beyond-double"])
def test_entry_with_costly_numbers_is_rebuilt(fresh, caplog, forged):
    """An entry under a valid MAC (as a key holder could write it) reaches the decoder, which
    refuses values that would cost without bound: warned, derived again. ``forged`` gives the
    nodes appended to the table (starting at index ``n``); the last is M[0, 0]."""
    arm = catalogue.flexible_chain(1)
    first = modelgen.derive(arm)
    path = entry_path(fresh, arm)
    entry = json.loads(path.read_bytes())
    sym = entry["symbolic"]
    nodes = sym["nodes"]
    nodes.extend(forged(len(nodes)))
    sym["compact"]["mass_matrix"][2][0] = len(nodes) - 1
    reseal(path, "entry", entry)
    with caplog.at_level(logging.WARNING):
        model = modelgen.derive(arm)
    assert not model.from_cache
    assert "ignoring unreadable cache entry" in caplog.text and "rebuilding" in caplog.text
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

    monkeypatch.setattr(cache, "write_atomic", refuse)  # the sealed-record writer's
    with caplog.at_level(logging.WARNING):
        assert not modelgen.derive(catalogue.flexible_chain(1)).from_cache
    assert "could not keep the entry record" in caplog.text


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


def record_of(fresh: Path, pattern: str = "*.json") -> tuple[Path, Path]:
    (record,) = (fresh / "clib").glob(pattern)
    return record, fresh / "clib" / json.loads(record.read_text())["library"]


@NEEDS_CC
def test_library_is_recorded_and_reused(fresh, tiny):
    first = compile_shared(tiny)
    record, library = record_of(fresh)
    # what is loaded is a private copy of the checked bytes, named like the library
    assert first.name == library.name and first.read_bytes() == library.read_bytes()
    assert first.parent.parent == library.parent
    assert stat.S_IMODE(first.parent.stat().st_mode) == 0o700
    entry = json.loads(record.read_text())
    assert entry["sha256"] == hashlib.sha256(library.read_bytes()).hexdigest()
    assert len(entry["mac"]) == 64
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


@pytest.mark.slow
@NEEDS_CC
@pytest.mark.parametrize("spoil", ["content", "other-uid", "other-writable", "record-other-uid"])
def test_planted_library_at_the_recorded_name_is_not_loaded(fresh, tiny, tmp_path, spoil):
    marker = tmp_path / "marker"
    compile_shared(tiny)
    record, library = record_of(fresh)
    planted = planted_library(tmp_path, marker)
    library.write_bytes(planted)
    if spoil != "content":  # a record sealed for it: only the ownership rules stop it
        digest = hashlib.sha256(planted).hexdigest()
        library = library.rename(library.with_name(f"{record.stem}-{digest[:16]}.so"))
        reseal(record, "clib", {"library": library.name, "sha256": digest})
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


@pytest.fixture(scope="module")
def one_link():
    """A one-link elastic arm derived without the cache (2 coordinates)."""
    return modelgen.derive(catalogue.flexible_chain(1), use_cache=False)


def load_library_of(kind: str, tiny: Path, model: modelgen.Model) -> str:
    """Build (or take from the cache) and load the library of ``kind`` through its own path;
    returns the glob of its record."""
    if kind == "controller":
        check_tiny(tiny)
        return "libtiny_controller-*.json"
    if kind == "model":
        other = copy.copy(model)
        other._compiled = None
        assert other.compile()
        q = np.full(model.n, 0.2)
        np.testing.assert_allclose(other.mass_matrix(q), model.functions["mass_matrix"](q),
                                   rtol=1e-12)
        return "*_model-*.json"
    from modelgen.sim.plant_library import compile_plant_library
    from modelgen.sim.plant_rhs import plant_equations

    library, _ = compile_plant_library(plant_equations(model, False), "modelgen_plant",
                                       f"{model.arm.name}_modelgen_plant")
    assert library.memory_bytes_value > 0
    return "*_modelgen_plant-*.json"


@pytest.mark.slow
@NEEDS_CC
@pytest.mark.parametrize("record_kind", ["unsealed", "sealed-with-another-key",
                                         "copied-from-another-library"])
@pytest.mark.parametrize("kind", ["controller", "model", "plant"])
def test_planted_library_with_any_record_is_never_loaded(fresh, tiny, tmp_path, one_link,
                                                          caplog, kind, record_kind):
    """A library whose constructor writes a marker, planted with a record that vouches for it,
    is refused and rebuilt: the marker never appears."""
    marker = tmp_path / "marker"
    pattern = load_library_of(kind, tiny, one_link)
    record, genuine = record_of(fresh, pattern)
    planted = planted_library(tmp_path, marker)
    digest = hashlib.sha256(planted).hexdigest()
    if record_kind == "copied-from-another-library":
        # modelgen builds the planted source itself (without loading it): a record it sealed
        compile_library(MARKER_C % marker, "planted")
        donor, _ = record_of(fresh, "libplanted-*.json")
        record.write_bytes(donor.read_bytes())
    else:
        library = genuine.with_name(f"{record.stem}-{digest[:16]}.so")
        library.write_bytes(planted)
        content = {"library": library.name, "sha256": digest}
        if record_kind == "unsealed":
            record.write_text(json.dumps(content))
        else:
            reseal(record, "clib", content, key=os.urandom(cache.KEY_BYTES))
    with caplog.at_level(logging.WARNING):
        load_library_of(kind, tiny, one_link)
    assert "refusing the compiled library" in caplog.text
    assert not marker.exists()
    _, rebuilt = record_of(fresh, pattern)
    assert rebuilt == genuine and rebuilt.read_bytes() != planted
    load_library_of(kind, tiny, one_link)
    assert not marker.exists()


OTHER_C = """int other_function(void) { return 1; }
"""


@NEEDS_CC
@pytest.mark.parametrize("record_kind", ["copied", "sealed"])
def test_record_naming_another_library_of_the_cache_is_refused(fresh, tiny, caplog,
                                                               record_kind):
    check_tiny(tiny)
    record, genuine = record_of(fresh, "libtiny_controller-*.json")
    compile_library(OTHER_C, "other")
    donor, other = record_of(fresh, "libother-*.json")
    if record_kind == "copied":
        record.write_bytes(donor.read_bytes())
    else:  # even under a valid MAC, a record must name the library of its own key
        reseal(record, "clib", json.loads(donor.read_text()))
    with caplog.at_level(logging.WARNING):
        check_tiny(tiny)  # not an AttributeError from the other library's symbols
    reason = ("MAC does not verify" if record_kind == "copied"
              else f"names {other.name}, not the library of its own key")
    assert reason in caplog.text and "rebuilding" in caplog.text
    assert record_of(fresh, "libtiny_controller-*.json")[1] == genuine


@NEEDS_CC
@pytest.mark.parametrize("recorded", [False, True])
def test_corrupt_library_is_rebuilt(fresh, tiny, recorded):
    compile_shared(tiny)
    record, library = record_of(fresh)
    library.write_bytes(b"\x7fELF corrupt")
    if recorded:  # a record sealed for the corrupt file: only dlopen finds out
        digest = hashlib.sha256(b"\x7fELF corrupt").hexdigest()
        corrupt = library.with_name(f"{record.stem}-{digest[:16]}.so")
        library.rename(corrupt)
        reseal(record, "clib", {"library": corrupt.name, "sha256": digest})
    check_tiny(tiny)
    check_tiny(tiny)


@pytest.mark.slow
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


@pytest.mark.slow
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


# ---- the plant record -----------------------------------------------------------------------


def _plant(model, calls: list):
    from modelgen.sim.plant_library import plant_library
    from modelgen.sim.plant_rhs import plant_equations

    def equations():
        calls.append(1)
        return plant_equations(model, False)

    return plant_library(model.arm, False, "modelgen_plant", f"{model.arm.name}_modelgen_plant",
                         equations)


@NEEDS_CC
def test_a_plant_record_loads_the_library_without_its_equations(fresh, one_link):
    """The second plant library of one arm comes from its record: the equations are not built
    again, and it computes what the first does."""
    calls: list = []
    first, sha = _plant(one_link, calls)
    again, sha_again = _plant(one_link, calls)
    assert calls == [1] and sha_again == sha
    x = np.linspace(0.1, 0.4, first.nx)
    p = np.zeros(first.n_parameters)
    assert (first.nx, first.nq, first.n_parameters) == (again.nx, again.nq, again.n_parameters)
    from modelgen.sim.plant_library import CompiledIntegrator

    out = [np.zeros(first.nx), np.zeros(first.nx)]
    for library, dx in zip((first, again), out, strict=True):
        CompiledIntegrator(library).call_entry("rhs_at", x, p, dx)
    np.testing.assert_array_equal(out[0], out[1])
    assert np.all(np.isfinite(out[0])) and np.any(out[0] != 0)


@NEEDS_CC
@pytest.mark.parametrize("spoil", ["forged", "unknown-library", "bad-sizes"])
def test_a_bad_plant_record_builds_the_plant_afresh(fresh, one_link, caplog, spoil):
    """A plant record changed without the key, or sealed with it but naming a library that is
    not there or sizes that are not counts, is not used: the equations are built again."""
    calls: list = []
    _plant(one_link, calls)
    (path,) = (fresh / "plants").glob("*.json")
    record = json.loads(path.read_bytes())
    if spoil == "forged":
        path.write_bytes(path.read_bytes().replace(b'"sizes":[', b'"sizes":[1,'))
    else:
        record.update({"unknown-library": {"library_key": "0123456789abcdef"},
                       "bad-sizes": {"sizes": [-1, 2, 3]}}[spoil])
        reseal(path, "plant", record)
    with caplog.at_level(logging.WARNING):
        _plant(one_link, calls)
    assert calls == [1, 1]
