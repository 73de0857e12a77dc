"""The compiled plant: the plant's equations generated to C by CasADi and, in the same
source, the Radau IIA integrator (:mod:`modelgen.native`: real C with a generated
configuration header), built into one
shared library and called through :mod:`ctypes` (see :mod:`modelgen.sim.plant`, which decides
when it is used).

Radau IIA of order 5 (after Hairer's RADAU5): L-stable and a one-step method, so it needs no
restart when the held command jumps at a sample instant; the Jacobian and its factorisations
are kept across steps and samples while Newton converges, and the step size carries over from
one sample to the next.
"""

from __future__ import annotations

import ctypes
import hashlib
import json
import re
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import casadi as ca
import numpy as np

from ..cache import (
    cache_secret,
    load_record,
    package_fingerprint,
    safe_stem,
    store_record,
    trusted_dir,
)
from ..compile import compile_library, compiler, library_key, load_library, recorded_library
from ..native import EntryPoint, NativeLibrary, integrator_source

if TYPE_CHECKING:  # pragma: no cover
    from ..model.arm import Arm

#: Default relative and absolute tolerances of the integrator (halving them changes the
#: figures of merit of the ADAM experiments by far less than 1 %; see the tests).
DEFAULT_RTOL = 1e-7
DEFAULT_ATOL = 1e-10
#: Compiler flags of the plant library (``-O1``: most of ``-O2``'s speed here for about half
#: its compile time on the generated code).
PLANT_FLAGS = ("-O1",)
#: Above this much generated C [bytes] the plant is built without optimisation (``-O0``): gcc's
#: optimiser grows much faster than the source (the Panda with two elastic links, 2.9 MB: 52 s
#: at -O1, 4 s at -O0), while the unoptimised plant runs only about 15 % slower (ADAM).
PLANT_OPTIMISE_MAX_BYTES = 1_000_000


@dataclass(frozen=True)
class PlantEquations:
    """The plant's SX expressions for one model and drive structure.

    ``x`` the state (``[q; qd]``, or ``[theta; e; e_dot]`` for the ideal drive), ``p`` the
    parameters (:func:`modelgen.sim.plant_rhs.plant_parameters`), ``ode`` dx/dt, ``jac_x`` its
    Jacobian with respect to ``x`` (by the chain rule through M^-1, not by differentiating a
    symbolic factorisation), ``q`` the coordinates, ``position`` the end-effector position (3,) and
    ``normal_force`` f_n, both functions of ``q`` and ``p``.
    """

    x: ca.SX
    p: ca.SX
    ode: ca.SX
    jac_x: ca.SX
    q: ca.SX
    position: ca.SX
    normal_force: ca.SX


def plant_flags(source: str) -> tuple[str, ...]:
    """The compiler flags for a plant's generated C ``source`` (see
    :data:`PLANT_OPTIMISE_MAX_BYTES`)."""
    return PLANT_FLAGS if len(source) <= PLANT_OPTIMISE_MAX_BYTES else ("-O0",)


#: The counts of the compiled integrator, in the order of its counters.
STATISTICS = ("steps", "accepted", "rejected", "rhs_evaluations", "jacobians",
              "factorisations", "newton_iterations")
#: What each status of the compiled integrator means.
INTEGRATOR_STATUS = {
    1: "too many steps within one sample (max_num_steps)",
    2: "the step size fell below 1e-12 of the period",
    3: "a state or its derivative is not finite",
    4: "a generated function of the plant returned an error",
    5: "a bad argument (tolerances, max_step, max_num_steps, period or sizes)",
}


def equations_source(eq: PlantEquations, name: str,
                     extra: tuple[ca.Function, ...] = ()) -> str:
    """The C source of a plant library: the generated ``<name>_rhs`` (x, p) -> dx/dt,
    ``<name>_jac`` (x, p) -> df/dx (dense) and ``<name>_sense`` (q, p) -> (position, f_n) of
    ``eq`` (and the ``extra`` functions, generated with them), followed by the integrator
    calling them (entry points ``<name>_advance`` and the others of
    :func:`integrator_source`)."""
    functions = _generated_functions(eq, name)
    generator = ca.CodeGenerator(f"{name}.c", {"with_header": False})
    for function in (*functions.values(), *extra):
        generator.add(function)
    return generator.dump() + "\n" + integrator_source(
        name, nx=eq.x.numel(), nq=eq.q.numel(), n_parameters=eq.p.numel(), functions=functions,
        second_order=is_second_order(eq))


def is_second_order(eq: PlantEquations) -> bool:
    """Whether ``eq`` is ``x = [q; v]`` with ``dq/dt = v`` exactly (the servo and free drives;
    not the ideal drive, whose joint angles follow the command)."""
    nq = eq.q.numel()
    return eq.x.numel() == 2 * nq and all(
        ca.is_equal(eq.ode[i], eq.x[nq + i]) and ca.is_equal(eq.q[i], eq.x[i])
        for i in range(nq))


def compile_plant_library(eq: PlantEquations, name: str, library_name: str
                          ) -> tuple[PlantLibrary, str]:
    """Build (or take from the cache) and load the plant library of ``eq`` (C prefix
    ``name``, library file named after ``library_name``); returns it and the SHA-256 of its
    source. Raises :class:`~modelgen.compile.CompileError`."""
    library, sha, _ = _compiled(eq, name, library_name)
    return library, sha


def _compiled(eq: PlantEquations, name: str, library_name: str
              ) -> tuple[PlantLibrary, str, dict[str, Any]]:
    """:func:`compile_plant_library` and the record that finds the library again without
    its source (:func:`plant_library`)."""
    source = equations_source(eq, name)
    sizes = (eq.x.numel(), eq.q.numel(), eq.p.numel())
    flags = plant_flags(source)
    library = load_library(
        lambda rebuild: compile_library(source, library_name, flags=flags, rebuild=rebuild),
        lambda path: PlantLibrary(path, name, *sizes))
    sha = hashlib.sha256(source.encode()).hexdigest()
    cc = compiler() or ""
    return library, sha, {"library_key": library_key(source, {}, cc, flags), "source_sha": sha,
                          "sizes": list(sizes)}


#: What the MAC of a plant record names it (see :func:`modelgen.cache.seal`).
PLANT_RECORD_KIND = "plant"
#: Version of a plant record's layout.
PLANT_RECORD_FORMAT = 1


def plant_library(arm: Arm, ideal: bool, name: str, library_name: str,
                  equations: Callable[[], PlantEquations]) -> tuple[PlantLibrary, str]:
    """The plant library of ``arm``'s plant (the ideal drive's with ``ideal``; C prefix
    ``name``, file named after ``library_name``) and the SHA-256 of its source, as
    :func:`compile_plant_library` of ``equations()`` gives them; but when the cache holds
    the record of an earlier build of the same plant by the same code, the library it names
    is loaded without building the equations or generating their source (a tenth of a second
    for ADAM). The record (sealed, kind :data:`PLANT_RECORD_KIND`, in the cache's ``plants``
    folder) is keyed by a hash of the whole arm description, ``ideal``, the names, every file
    of this package (:func:`modelgen.cache.package_fingerprint`), CasADi's version and the C
    compiler; it names the library by its own key, which :mod:`modelgen.compile` checks and
    loads under its rules. Raises :class:`~modelgen.compile.CompileError`."""
    folder = trusted_dir("plants") if cache_secret() is not None else None
    key = _plant_key(arm, ideal, name, library_name)
    path = None if folder is None else folder / f"{safe_stem(library_name)}-{key[:24]}.json"
    if path is not None:
        found = _recorded_plant(path, key, name, library_name)
        if found is not None:
            return found
    library, sha, record = _compiled(equations(), name, library_name)
    if path is not None:
        store_record(path, PLANT_RECORD_KIND, key, {"format": PLANT_RECORD_FORMAT, **record},
                     4096)
    return library, sha


def _plant_key(arm: Arm, ideal: bool, name: str, library_name: str) -> str:
    text = json.dumps({"format": PLANT_RECORD_FORMAT, "arm": arm.to_dict(), "ideal": ideal,
                       "name": name, "library": library_name,
                       "package": package_fingerprint(), "casadi": ca.__version__,
                       "cc": compiler() or ""}, sort_keys=True, default=list)
    return hashlib.sha256(text.encode()).hexdigest()


def _recorded_plant(path: Path, key: str, name: str, library_name: str
                    ) -> tuple[PlantLibrary, str] | None:
    """The library a plant record names, loaded, and its source's SHA-256; None when there
    is no usable record or library (then it is built)."""
    record = load_record(path, PLANT_RECORD_KIND, key, 4096)
    if record is None or record.get("format") != PLANT_RECORD_FORMAT:
        return None
    library_id, sha, sizes = (record.get(k) for k in ("library_key", "source_sha", "sizes"))
    if not (isinstance(library_id, str) and re.fullmatch(r"[0-9a-f]{16}", library_id)
            and isinstance(sha, str) and re.fullmatch(r"[0-9a-f]{64}", sha)
            and isinstance(sizes, list) and len(sizes) == 3
            and all(type(v) is int and 0 <= v <= 1_000_000 for v in sizes)):
        return None
    library = recorded_library(library_name, library_id)
    if library is None:
        return None
    try:
        return PlantLibrary(library, name, *sizes), sha
    except (OSError, RuntimeError):
        return None


def _generated_functions(eq: PlantEquations, name: str) -> dict[str, ca.Function]:
    opts = {"cse": True}
    return {"rhs": ca.Function(f"{name}_rhs", [eq.x, eq.p], [eq.ode], ["x", "p"], ["ode"],
                               opts),
            "jac": ca.Function(f"{name}_jac", [eq.x, eq.p], [ca.densify(eq.jac_x)], ["x", "p"],
                               ["jac_ode_x"], opts),
            "sense": ca.Function(f"{name}_sense", [eq.q, eq.p], [eq.position, eq.normal_force],
                                 ["q", "p"], ["position", "f_n"], opts)}


def array_address(array: np.ndarray) -> int:
    """The address of a NumPy array's data, for a :mod:`ctypes` pointer argument (the caller
    keeps the array alive, C-contiguous and float64)."""
    return int(array.ctypes.data)


class PlantLibrary:
    """The compiled plant library loaded with :mod:`ctypes`: the entry points of
    :func:`integrator_source` under ``prefix``, for ``nx`` states, ``nq`` coordinates and
    ``n_parameters`` parameters. Raises ``OSError`` (cannot be loaded) or ``RuntimeError`` (an
    entry point is missing)."""

    def __init__(self, path: Path, prefix: str, nx: int, nq: int, n_parameters: int):
        self.path, self.prefix = Path(path), prefix
        self.nx, self.nq, self.n_parameters = nx, nq, n_parameters
        ptr, dbl, i32 = ctypes.c_void_p, ctypes.c_double, ctypes.c_int
        signatures = {
            "memory_bytes": ((), ctypes.c_size_t),
            "setup": ((ptr, dbl, dbl, dbl, ctypes.c_longlong), i32),
            "advance": ((ptr, ptr, ptr, dbl, i32, ptr, ptr), i32),
            "rhs_at": ((ptr, ptr, ptr, ptr), i32),
            "jacobian_at": ((ptr, ptr, ptr, ptr), i32),
            "sense_rows": ((ptr, ptr, i32, ptr, ptr, ptr), i32),
        }
        self._library = NativeLibrary(path, (EntryPoint(f"{prefix}_{entry}", argtypes, restype)
                                             for entry, (argtypes, restype) in signatures.items()))
        for entry in signatures:
            setattr(self, entry, self._library[f"{prefix}_{entry}"])
        self.memory_bytes_value = int(self.memory_bytes())


class CompiledIntegrator:
    """One integration state of a :class:`PlantLibrary` (its own memory: step size, Jacobian
    and factorisations carried from call to call), with tolerances ``rtol``, ``atol`` (see
    :class:`~modelgen.sim.plant.Plant`), ``max_step`` [s] (None: no bound) and
    ``max_num_steps`` (step attempts per call). ``statistics`` (:data:`STATISTICS`) adds up
    over the calls."""

    def __init__(self, library: PlantLibrary, *, rtol: float = DEFAULT_RTOL,
                 atol: float = DEFAULT_ATOL, max_step: float | None = None,
                 max_num_steps: int = 100000):
        self.library = library
        self.memory = np.zeros(library.memory_bytes_value // 8 + 1)
        self.statistics = np.zeros(len(STATISTICS))
        status = library.setup(array_address(self.memory), float(rtol), float(atol),
                               float(max_step or 0.0), int(max_num_steps))
        if status:
            raise ValueError("the compiled integrator refuses its settings (rtol "
                             f"{rtol}, atol {atol}, max_step {max_step}, max_num_steps "
                             f"{max_num_steps}): {INTEGRATOR_STATUS.get(status, status)}")

    def advance(self, x0: Any, p: Any, period: float, n_out: int = 1) -> np.ndarray:
        """The states (n_out, nx) at ``period (k + 1) / n_out`` [s] from ``x0`` (nx,) with the
        parameters ``p`` held. Raises ``RuntimeError`` ("the integrator failed: ...")."""
        lib = self.library
        x0 = np.ascontiguousarray(np.asarray(x0, dtype=float).reshape(lib.nx))
        p = np.ascontiguousarray(np.asarray(p, dtype=float).reshape(lib.n_parameters))
        out = np.empty((int(n_out), lib.nx))
        status = lib.advance(array_address(self.memory), array_address(x0), array_address(p),
                             float(period), int(n_out), array_address(out),
                             array_address(self.statistics))
        if status:
            raise RuntimeError(f"the integrator failed: {INTEGRATOR_STATUS.get(status, status)}")
        return out

    def call_entry(self, entry: str, *args: np.ndarray | int) -> None:
        """Call the library's ``entry`` (``rhs_at``, ``jacobian_at``, ``sense_rows``) on this
        memory with NumPy arrays (C-contiguous, float64, of the sizes the entry expects: the
        caller checks them) or ints; raises ``RuntimeError``."""
        addresses = [a if isinstance(a, int) else array_address(a) for a in args]
        status = getattr(self.library, entry)(array_address(self.memory), *addresses)
        if status:
            raise RuntimeError(f"{entry} failed: {INTEGRATOR_STATUS.get(status, status)}")


__all__ = ["DEFAULT_ATOL", "PlantEquations", "DEFAULT_RTOL", "INTEGRATOR_STATUS", "PLANT_FLAGS",
           "PLANT_OPTIMISE_MAX_BYTES", "STATISTICS", "CompiledIntegrator", "PlantLibrary",
           "PLANT_RECORD_FORMAT", "PLANT_RECORD_KIND", "array_address", "compile_plant_library",
           "equations_source", "is_second_order", "plant_flags", "plant_library"]
