"""The one ctypes binding of modelgen's libraries: entry points bound from a table, a missing
one refused by name, and a call that keeps the GIL returning the same as one that drops it."""

from __future__ import annotations

import ctypes
import subprocess

import pytest
from helpers import NEEDS_CC

from modelgen.compile import compiler
from modelgen.native import EntryPoint, NativeLibrary

SOURCE = "int twice(int x) { return 2 * x; }\nint forty_two(void) { return 42; }\n"


@pytest.fixture(scope="module")
def library_file(tmp_path_factory):
    folder = tmp_path_factory.mktemp("binding")
    (folder / "tiny.c").write_text(SOURCE)
    out = folder / "libtiny.so"
    subprocess.run([compiler(), "-shared", "-fPIC", "-o", str(out), str(folder / "tiny.c")],
                   check=True, timeout=120)
    return out


@NEEDS_CC
def test_entry_points_are_bound_with_their_types(library_file) -> None:
    lib = NativeLibrary(library_file, [EntryPoint("twice", (ctypes.c_int,)),
                                       EntryPoint("forty_two", (), holds_gil=True)])
    assert lib["twice"](21) == 42 and lib["forty_two"]() == 42
    assert "twice" in lib and "thrice" not in lib
    assert lib["twice"].argtypes == [ctypes.c_int]


@NEEDS_CC
def test_a_missing_entry_point_is_refused_by_name(library_file) -> None:
    with pytest.raises(RuntimeError, match=r"libtiny\.so has no thrice$"):
        NativeLibrary(library_file, [EntryPoint("twice"), EntryPoint("thrice")])
