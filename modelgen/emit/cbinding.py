"""Calling emitted C from Python: compile it to a shared library and bind it with ctypes.

The record layouts come from the ``manifest.json`` written beside the C files, so a binding
needs only the emitted folder.

Libraries are built and cached by :mod:`modelgen.compile`: in the ``clib`` folder of the cache
under a name with their own SHA-256, beside a JSON record of it sealed with the cache's MAC; a
library is loaded only if it and its record pass the trust rules, the MAC verifies and the hash
matches, and then from a private copy of the bytes checked. Builds go to unique temporary files
moved into place with :func:`os.replace`, so concurrent bindings of the same C all succeed.
"""

from __future__ import annotations

import ctypes
import json
import re
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

from ..compile import CompileError, compile_library, load_library
from ..native import EntryPoint, NativeLibrary

__all__ = ["SINGLE_FLAGS", "STRICT_FLAGS", "CController", "CModel", "compile_shared",
           "load_shared", "manifest_entries", "real_type"]

STRICT_FLAGS = ("-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-O2")
#: The strict flags and the two warnings about float and double mixing, for single precision.
SINGLE_FLAGS = STRICT_FLAGS[:-1] + ("-Wdouble-promotion", "-Wfloat-conversion", "-O2")


_IDENTIFIER = re.compile(r"[A-Za-z][A-Za-z0-9_]*\Z")


def _read_manifest(c_dir: Path) -> dict[str, Any]:
    path = c_dir / "manifest.json"
    try:
        manifest = json.loads(path.read_text(encoding="utf-8"))
        if not isinstance(manifest, dict) or not isinstance(manifest.get("arm"), str):
            raise ValueError("no arm name")
    except (OSError, ValueError) as exc:
        raise CompileError(f"{path}: not an emitted C folder's manifest ({exc})") from None
    return manifest


def _prefix(manifest: dict[str, Any]) -> str:
    """The emitted names' prefix: the manifest's ``prefix`` (the arm name, or a shortening of
    it), or its arm name where the manifest predates the key."""
    prefix = manifest.get("prefix", manifest["arm"])
    if not isinstance(prefix, str) or not _IDENTIFIER.match(prefix):
        raise CompileError(f"manifest.json: the prefix {prefix!r} is not a C identifier")
    return prefix


def _unit(manifest: dict[str, Any]) -> str:
    """The emitted files' stem after the prefix: ``controller`` (also when the manifest
    predates the key) or ``model`` (a model-only emission)."""
    unit = manifest.get("unit", "controller")
    if unit not in ("controller", "model"):
        raise CompileError(f"manifest.json: unknown unit {unit!r} (controller or model)")
    return unit


#: The ctypes type of a real by the manifest's ``precision`` (a manifest without it: double).
_REALS = {"double": ctypes.c_double, "single": ctypes.c_float}


def real_type(manifest: dict[str, Any]) -> type:
    """The ctypes type of every real of an emitted folder (``c_double`` or ``c_float``)."""
    precision = manifest.get("precision", "double")
    if precision not in _REALS:
        raise CompileError(f"manifest.json: unknown precision {precision!r} (double or single)")
    return _REALS[precision]


def _flags(real: type) -> tuple[str, ...]:
    return SINGLE_FLAGS if real is ctypes.c_float else STRICT_FLAGS


def _locate(c_dir: Path, flags: tuple[str, ...], rebuild: bool) -> Path:
    manifest = _read_manifest(c_dir)
    prefix, unit = _prefix(manifest), _unit(manifest)
    source = c_dir / f"{prefix}_{unit}.c"
    header = c_dir / f"{prefix}_{unit}.h"
    try:
        text, header_text = source.read_bytes(), header.read_bytes()
    except OSError as exc:
        raise CompileError(f"cannot read the emitted C ({exc})") from None
    return compile_library(text, f"{prefix}_{unit}", headers={header.name: header_text},
                           flags=flags, rebuild=rebuild)


def compile_shared(c_dir: str | Path, *, flags: tuple[str, ...] = STRICT_FLAGS) -> Path:
    """Compile ``<prefix>_controller.c`` in ``c_dir`` into a shared library, cached by the
    source's hash with the library's SHA-256 recorded beside it; a cached library is used only
    if it is trusted (owner, permissions) and matches its authenticated record (see
    :mod:`modelgen.compile`). Returns the path to load: this process's private copy of the
    checked library. Raises :class:`CompileError` with the compiler's message."""
    return _locate(Path(c_dir), flags, rebuild=False)


def load_shared(c_dir: str | Path, *, flags: tuple[str, ...] = STRICT_FLAGS,
                entries: Iterable[EntryPoint] = ()) -> NativeLibrary:
    """:func:`compile_shared` and load the library with ``entries`` bound (see
    :class:`~modelgen.native.NativeLibrary`); a library that fails to load (a corrupt file) is
    rebuilt once."""
    wanted = tuple(entries)
    return load_library(lambda rebuild: _locate(Path(c_dir), flags, rebuild),
                        lambda library: NativeLibrary(library, wanted))


def manifest_entries(manifest: dict[str, Any], records: dict[str, type] | None = None
                     ) -> tuple[EntryPoint, ...]:
    """The entry points an emitted folder's ``manifest.json`` promises: its model functions
    (``<prefix>_<name>``, returning int), and for a controller, given its ``records`` (the
    ctypes structures ``State``, ``Inputs``, ``Outputs``), ``<prefix>_controller_step`` and
    ``<prefix>_controller_init``."""
    prefix = _prefix(manifest)
    out = [EntryPoint(f"{prefix}_{name}") for name, *_ in manifest["layout"]["functions"]]
    if records is not None:
        state = ctypes.POINTER(records["State"])
        out.append(EntryPoint(f"{prefix}_controller_step",
                              (state, ctypes.POINTER(records["Inputs"]),
                               ctypes.POINTER(records["Outputs"]))))
        out.append(EntryPoint(f"{prefix}_controller_init", (state,)))
    return tuple(out)


def _record(name: str, members: list[list[Any]], extra: list[tuple[str, Any]] = (),
            real: type = ctypes.c_double) -> type:
    fields = [(m, real if size is None else real * size) for m, size in members]
    return type(name, (ctypes.Structure,), {"_fields_": fields + list(extra)})


class CController:
    """The emitted C controller and model functions, called through ctypes.

    Implements the simulator's controller protocol (``reset``, ``step``); :attr:`status` and
    :attr:`outputs` hold the last step's status and outputs.
    """

    def __init__(self, c_dir: str | Path, *, fixed_params: bool = False):
        """Build and load the controller of ``c_dir``; ``fixed_params``: its fixed-parameter
        build (``-D<PREFIX>_FIXED_PARAMS``: the step computes with the emitted parameters and
        ignores :attr:`state` ``.params``)."""
        c_dir = Path(c_dir)
        manifest = _read_manifest(c_dir)
        layout = manifest["layout"]
        self.prefix = prefix = _prefix(manifest)
        self.layout = layout
        self.real = real = real_type(manifest)
        self.Params = _record("Params", layout["params"], real=real)
        records = layout.get("state_records", ["params"])  # "checked": its flag follows
        tail = [(name, self.Params) for name in records]
        if "checked" in records:
            tail.append(("params_checked", real))
        self.State = _record("State", layout["state"], tail, real=real)
        self.Inputs = _record("Inputs", layout["inputs"], real=real)
        self.Outputs = _record("Outputs", layout["outputs"], real=real)
        records = {"State": self.State, "Inputs": self.Inputs, "Outputs": self.Outputs}
        fixed = (f"-D{prefix.upper()}_FIXED_PARAMS",) if fixed_params else ()
        self.lib = load_shared(c_dir, flags=_flags(real) + fixed,
                               entries=manifest_entries(manifest, records))
        self._step = self.lib[f"{prefix}_controller_step"]
        self._init = self.lib[f"{prefix}_controller_init"]
        self.state = self.State()
        self._init(ctypes.byref(self.state))
        self.inputs = self.Inputs()
        self.outputs = self.Outputs()
        self.status = 0
        self._functions = {name: (self.lib[f"{prefix}_{name}"], args, size, tuple(shape))
                           for name, args, size, shape in layout["functions"]}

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
        out = (self.real * size)()
        c_args = []
        it = iter(args)
        for arg_name, n in spec_args:
            if arg_name == "params":
                c_args.append(ctypes.byref(self.state.params))
            else:
                values = np.ravel(next(it)).astype(float)
                c_args.append((self.real * n)(*values))
        fn(*c_args, out)
        return np.array(out[:]).reshape(shape)


class CModel:
    """The model functions of a model-only emission (``<arm>_model.c``), called through
    ctypes: :meth:`function` returns the output, :attr:`last_status` the C return value (0,
    or -1 where the function reports its result invalid, e.g. a singular M)."""

    def __init__(self, c_dir: str | Path):
        c_dir = Path(c_dir)
        manifest = _read_manifest(c_dir)
        if _unit(manifest) != "model":
            raise CompileError(f"{c_dir}: not a model-only emission (use CController)")
        self.prefix = prefix = _prefix(manifest)
        self.layout = manifest["layout"]
        self.real = real_type(manifest)
        self.lib = load_shared(c_dir, flags=_flags(self.real),
                               entries=manifest_entries(manifest))
        self.last_status = 0
        self._functions = {name: (self.lib[f"{prefix}_{name}"], args, size, tuple(shape))
                           for name, args, size, shape in self.layout["functions"]}

    def function(self, name: str, *args: Any) -> np.ndarray:
        """Call a model function with its array arguments in order, e.g.
        ``function("forward_dynamics", q, qd, tau)``."""
        fn, spec_args, size, shape = self._functions[name]
        if len(args) != len(spec_args):
            raise ValueError(f"{name} takes {len(spec_args)} arrays, got {len(args)}")
        c_args = []
        for value, (arg_name, n) in zip(args, spec_args, strict=True):
            values = np.ravel(np.asarray(value, dtype=float))
            if values.shape != (n,):
                raise ValueError(f"{name}: {arg_name} must have {n} entries, got {values.size}")
            c_args.append((self.real * n)(*values))
        out = (self.real * size)()
        self.last_status = int(fn(*c_args, out))
        return np.array(out[:]).reshape(shape)
