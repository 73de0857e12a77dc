"""Calling emitted C from Python: compile it to a shared library and bind it with ctypes.

The record layouts come from the ``manifest.json`` written beside the C files, so a binding
needs only the emitted folder.
"""

from __future__ import annotations

import ctypes
import hashlib
import json
import shutil
import subprocess
from pathlib import Path
from typing import Any

import numpy as np

from ..derive import cache_dir
from ..errors import ModelgenError

STRICT_FLAGS = ("-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-O2")


class CompileError(ModelgenError):
    """The C compiler is missing or rejected the emitted code."""


def compiler() -> str | None:
    """The C compiler on PATH (``cc`` or ``gcc``), or None."""
    return shutil.which("cc") or shutil.which("gcc")


def compile_shared(c_dir: str | Path, *, flags: tuple[str, ...] = STRICT_FLAGS) -> Path:
    """Compile ``<prefix>_controller.c`` in ``c_dir`` into a shared library (cached by the
    source's hash); raises :class:`CompileError` with the compiler's message."""
    c_dir = Path(c_dir)
    manifest = json.loads((c_dir / "manifest.json").read_text())
    prefix = manifest["arm"]
    source = c_dir / f"{prefix}_controller.c"
    cc = compiler()
    if cc is None:
        raise CompileError("no C compiler (cc or gcc) on PATH")
    digest = hashlib.sha256(source.read_bytes() + (c_dir / f"{prefix}_controller.h").read_bytes()
                            + " ".join(flags).encode()).hexdigest()[:16]
    out = cache_dir() / "clib" / f"lib{prefix}_controller-{digest}.so"
    if out.exists():
        return out
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix(".tmp.so")
    cmd = [cc, *flags, "-shared", "-fPIC", "-o", str(tmp), str(source), "-lm"]
    result = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if result.returncode != 0:
        raise CompileError(f"{' '.join(cmd)} failed:\n{result.stderr}")
    tmp.replace(out)
    return out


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
        manifest = json.loads((c_dir / "manifest.json").read_text())
        layout = manifest["layout"]
        self.prefix = prefix = manifest["arm"]
        self.layout = layout
        self.lib = ctypes.CDLL(str(compile_shared(c_dir)))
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
