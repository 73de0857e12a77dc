"""Calling emitted C from Python: compile it to a shared library and bind it with ctypes.

The record layouts come from the ``manifest.json`` written beside the C files, so a binding
needs only the emitted folder.

Libraries are cached in the ``clib`` folder of the cache (see :mod:`modelgen.cache`) under a
name with their own SHA-256, beside a JSON record of it; a library is loaded only if it and its
record pass the trust rules and the hash matches. Builds go to unique temporary files moved
into place with :func:`os.replace`, so concurrent bindings of the same C all succeed.
"""

from __future__ import annotations

import atexit
import ctypes
import hashlib
import json
import os
import re
import shutil
import subprocess
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from ..cache import (
    UntrustedError,
    read_trusted,
    safe_stem,
    sha256_file,
    trusted_dir,
    warn_once,
    write_atomic,
)
from ..errors import ModelgenError

STRICT_FLAGS = ("-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-O2")


class CompileError(ModelgenError):
    """The C compiler is missing or rejected the emitted code."""


def compiler() -> str | None:
    """The C compiler on PATH (``cc`` or ``gcc``), or None."""
    return shutil.which("cc") or shutil.which("gcc")


#: Largest compiled library or library record read from the cache [bytes].
LIBRARY_MAX_BYTES = 256 * 2**20
_LIBRARY_NAME = re.compile(r"lib[A-Za-z0-9_-]+-[0-9a-f]{16}-[0-9a-f]{16}\.so")
_private_dir: Path | None = None


def _read_manifest(c_dir: Path) -> dict[str, Any]:
    path = c_dir / "manifest.json"
    try:
        manifest = json.loads(path.read_text(encoding="utf-8"))
        if not isinstance(manifest, dict) or not isinstance(manifest.get("arm"), str):
            raise ValueError("no arm name")
    except (OSError, ValueError) as exc:
        raise CompileError(f"{path}: not an emitted C folder's manifest ({exc})") from None
    return manifest


def _library_folder() -> Path:
    """The trusted ``clib`` cache folder, or (warning once) a private temporary folder of this
    process when the cache folder cannot be trusted."""
    global _private_dir
    folder = trusted_dir("clib")
    if folder is not None:
        return folder
    if _private_dir is None:
        _private_dir = Path(tempfile.mkdtemp(prefix="modelgen-clib-"))
        atexit.register(shutil.rmtree, _private_dir, ignore_errors=True)
    return _private_dir


def _recorded_library(folder: Path, record: Path) -> Path | None:
    """The library the record names, if both are trusted and the library's SHA-256 matches the
    record; else None."""
    try:
        data = read_trusted(record, 4096)
        if data is None:
            return None
        entry = json.loads(data)
        name, digest = entry["library"], entry["sha256"]
        if not isinstance(name, str) or not _LIBRARY_NAME.fullmatch(name):
            raise ValueError("bad library name")
        library = folder / name
        actual = sha256_file(library, LIBRARY_MAX_BYTES)
        if actual is None:
            return None
        if actual != digest:
            raise ValueError(f"{library} does not match its recorded SHA-256")
        return library
    except UntrustedError as exc:
        warn_once(f"refusing the compiled library ({exc}); rebuilding")
    except (OSError, ValueError, KeyError, TypeError) as exc:
        warn_once(f"ignoring the compiled library recorded in {record} ({exc}); rebuilding")
    return None


def _build(cmd_prefix: list[str], source: Path, folder: Path, stem: str, record: Path) -> Path:
    """Compile into a unique temporary file, then move it to its content-addressed name and
    record its SHA-256 (both with :func:`os.replace`: a concurrent build of the same source
    just replaces one good library with another)."""
    fd, tmp_name = tempfile.mkstemp(dir=folder, prefix=f".tmp-{stem}-", suffix=".so")
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        cmd = [*cmd_prefix, "-o", str(tmp), str(source), "-lm"]
        result = subprocess.run(cmd, capture_output=True, text=True, check=False)
        if result.returncode != 0:
            raise CompileError(f"{' '.join(cmd)} failed:\n{result.stderr}")
        os.chmod(tmp, 0o700)
        digest = hashlib.sha256(tmp.read_bytes()).hexdigest()
        library = folder / f"{stem}-{digest[:16]}.so"
        os.replace(tmp, library)
    finally:
        tmp.unlink(missing_ok=True)
    write_atomic(record, json.dumps({"library": library.name, "sha256": digest}).encode())
    return library


def _locate(c_dir: Path, flags: tuple[str, ...], rebuild: bool) -> Path:
    manifest = _read_manifest(c_dir)
    prefix = manifest["arm"]
    source = c_dir / f"{prefix}_controller.c"
    header = c_dir / f"{prefix}_controller.h"
    cc = compiler()
    if cc is None:
        raise CompileError("no C compiler (cc or gcc) on PATH")
    try:
        text = source.read_bytes() + header.read_bytes()
    except OSError as exc:
        raise CompileError(f"cannot read the emitted C ({exc})") from None
    digest = hashlib.sha256(text + " ".join(flags).encode()).hexdigest()[:16]
    stem = f"lib{safe_stem(prefix)}_controller-{digest}"
    folder = _library_folder()
    record = folder / f"{stem}.json"
    if not rebuild:
        library = _recorded_library(folder, record)
        if library is not None:
            return library
    try:
        return _build([cc, *flags, "-shared", "-fPIC"], source, folder, stem, record)
    except OSError as exc:
        raise CompileError(f"cannot build the C library in {folder} ({exc})") from None


def compile_shared(c_dir: str | Path, *, flags: tuple[str, ...] = STRICT_FLAGS) -> Path:
    """Compile ``<prefix>_controller.c`` in ``c_dir`` into a shared library, cached by the
    source's hash with the library's SHA-256 recorded beside it; a cached library is used only
    if it is trusted (owner, permissions) and matches its record. Raises
    :class:`CompileError` with the compiler's message."""
    return _locate(Path(c_dir), flags, rebuild=False)


def load_shared(c_dir: str | Path, *, flags: tuple[str, ...] = STRICT_FLAGS) -> ctypes.CDLL:
    """:func:`compile_shared` and load the library; a library that fails to load (a corrupt
    file) is rebuilt once."""
    library = compile_shared(c_dir, flags=flags)
    try:
        return ctypes.CDLL(str(library))
    except OSError as exc:
        warn_once(f"the compiled library {library} does not load ({exc}); rebuilding")
    library = _locate(Path(c_dir), flags, rebuild=True)
    try:
        return ctypes.CDLL(str(library))
    except OSError as exc:
        raise CompileError(f"the compiled library {library} does not load ({exc})") from None


def _record(name: str, members: list[list[Any]], extra: list[tuple[str, Any]] = ()) -> type:
    fields = [(m, ctypes.c_double if size is None else ctypes.c_double * size)
              for m, size in members]
    return type(name, (ctypes.Structure,), {"_fields_": fields + list(extra)})


class CController:
    """The emitted C controller and model functions, called through ctypes.

    Implements the simulator's controller protocol (``reset``, ``step``); :attr:`status` and
    :attr:`outputs` hold the last step's status and outputs.
    """

    def __init__(self, c_dir: str | Path):
        c_dir = Path(c_dir)
        manifest = _read_manifest(c_dir)
        layout = manifest["layout"]
        self.prefix = prefix = manifest["arm"]
        self.layout = layout
        self.lib = load_shared(c_dir)
        self.Params = _record("Params", layout["params"])
        self.State = _record("State", layout["state"], [("params", self.Params)])
        self.Inputs = _record("Inputs", layout["inputs"])
        self.Outputs = _record("Outputs", layout["outputs"])
        self._step = getattr(self.lib, f"{prefix}_controller_step")
        self._step.restype = ctypes.c_int
        self._step.argtypes = [ctypes.POINTER(self.State), ctypes.POINTER(self.Inputs),
                               ctypes.POINTER(self.Outputs)]
        self._init = getattr(self.lib, f"{prefix}_controller_init")
        self._init.argtypes = [ctypes.POINTER(self.State)]
        self.state = self.State()
        self._init(ctypes.byref(self.state))
        self.inputs = self.Inputs()
        self.outputs = self.Outputs()
        self.status = 0
        self._functions = {}
        for name, args, size, shape in layout["functions"]:
            fn = getattr(self.lib, f"{prefix}_{name}")
            fn.restype = ctypes.c_int
            self._functions[name] = (fn, args, size, tuple(shape))

    def reset(self, theta: Any = None, e: Any = None) -> None:
        """Zero the integrators, keeping the parameters."""
        params = self.Params()
        ctypes.pointer(params)[0] = self.state.params
        self._init(ctypes.byref(self.state))
        self.state.params = params

    def set_inputs(self, **values: Any) -> None:
        for name, size in self.layout["inputs"]:
            if name not in values:
                continue
            if size is None:
                setattr(self.inputs, name, float(values[name]))
            else:
                getattr(self.inputs, name)[:] = [float(v) for v in np.ravel(values[name])]

    def call_step(self) -> int:
        self.status = int(self._step(ctypes.byref(self.state), ctypes.byref(self.inputs),
                                     ctypes.byref(self.outputs)))
        return self.status

    def output(self, name: str) -> np.ndarray:
        return np.array(getattr(self.outputs, name)[:])

    def step(self, t: float, theta: Any, e: Any, f_n: float, p_d: Any, f_d: float) -> np.ndarray:
        """One sampling step; returns theta_dot_com (n_j,) [rad/s]."""
        self.set_inputs(theta=theta, e=e, f_n=f_n, p_d=p_d, f_d=f_d, t=t)
        self.call_step()
        return self.output("theta_dot_com")

    def function(self, name: str, *args: Any) -> np.ndarray:
        """Call an emitted model function, e.g. ``function("mass_matrix", q)``."""
        fn, spec_args, size, shape = self._functions[name]
        out = (ctypes.c_double * size)()
        c_args = []
        it = iter(args)
        for arg_name, n in spec_args:
            if arg_name == "params":
                c_args.append(ctypes.byref(self.state.params))
            else:
                values = np.ravel(next(it)).astype(float)
                c_args.append((ctypes.c_double * n)(*values))
        fn(*c_args, out)
        return np.array(out[:]).reshape(shape)
