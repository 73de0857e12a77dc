"""A lean path from Python to compiled model functions (M, h, g, K, p, J, forward dynamics).

A CasADi ``Function`` called from NumPy spends almost all of its time in the generic call path
(argument conversion, dispatch), not in the arithmetic. Here the model's CasADi functions
(:data:`COMPILED_FUNCTIONS`) are generated to C with CasADi's code generator, each behind the
entry points of a thin C layer::

    int modelgen_<name>(const double *q[, const double *qd, const double *tau], double *out);
    int modelgen_<name>_batch(long long count, const double *q[, ...], double *out);
    void modelgen_<name>_bind(const double *q[, ...], double *out);
    int modelgen_<name>_bound(void);

``out`` is row-major (NumPy's layout) and dense; the batch entry point loops over ``count``
configurations stored one after the other (row-major ``(count, n)`` inputs, ``(count, *shape)``
output). ``_bound`` is the single call on the buffers given once to ``_bind``: a ctypes call
without arguments (and without releasing the GIL) costs a fraction of one with pointers. Work
arrays are sized from CasADi's work sizes and live on the C stack (no allocation anywhere); a
function whose work would exceed :data:`WORK_MAX_BYTES` is not compiled and keeps the CasADi
path.

The source is compiled once per model with the system C compiler into the ``clib`` folder of
the cache, keyed by the SHA-256 of the generated source, compiler and flags, under the trust
rules of :mod:`modelgen.compile` (the library's SHA-256 recorded beside it in a record sealed
with the cache's MAC and checked before it is loaded, from a private copy of the checked bytes;
unique temporary names, :func:`os.replace`). A library is loaded once per
process (one :class:`CompiledModel` per library, since the bound buffers live in its static
pointers). Single calls copy into the bound input buffers and out of the bound output buffer
under a lock, so a model may be shared between threads; batched calls use fresh arrays.
"""

from __future__ import annotations

import ctypes
import threading
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..cache import warn_once
from ..compile import CompileError, compile_library, load_library
from ..native import EntryPoint, NativeLibrary
from .symbolic import result_shape

#: The model functions given a compiled path (every one takes vectors of the n coordinates).
COMPILED_FUNCTIONS = ("mass_matrix", "bias_vector", "gravity_vector", "elastic_force",
                      "stiffness_matrix", "damping_matrix", "end_effector_position",
                      "end_effector_jacobian", "forward_dynamics")
#: Largest stack use of one entry point's work arrays [bytes]; larger functions stay in CasADi.
WORK_MAX_BYTES = 256 * 1024
#: Compiler flags of the model library (CasADi's generated C is not written for -Werror).
COMPILE_FLAGS = ("-std=c99", "-O2")
#: The libraries loaded in this process, by path, and the lock that guards loading.
_LOADED: dict[str, CompiledModel] = {}
_LOADED_LOCK = threading.Lock()
#: Prefix of the CasADi-generated functions inside the library.
_KERNEL = "mg_"
_CASADI_INT_BYTES = 8  # the generator's default ``long long int``


@dataclass(frozen=True)
class CompiledFunction:
    """What the Python side knows of one compiled function: its inputs' names (each a vector
    of the n coordinates), its result's shape (:func:`~modelgen.model.symbolic.result_shape`:
    a matrix stays one when n is 1) and the C work sizes it was generated with."""

    name: str
    inputs: tuple[str, ...]
    shape: tuple[int, ...]
    n_arg: int
    n_res: int
    n_iw: int
    n_w: int

    @property
    def size(self) -> int:
        """Number of doubles in one result."""
        return int(np.prod(self.shape))


def _describe(key: str, function: ca.Function, n: int) -> CompiledFunction:
    for i in range(function.n_in()):
        if function.size_in(i) != (n, 1) or not function.sparsity_in(i).is_dense():
            raise ValueError(f"{key}: input {function.name_in(i)!r} is not a vector of the "
                             f"{n} coordinates")
    if function.n_out() != 1:
        raise ValueError(f"{key}: expected one output, got {function.n_out()}")
    return CompiledFunction(
        name=key, inputs=tuple(function.name_in()), shape=result_shape(key, *function.size_out(0)),
        n_arg=int(function.sz_arg()), n_res=int(function.sz_res()), n_iw=int(function.sz_iw()),
        n_w=int(function.sz_w()))


def _dense_row_major(key: str, function: ca.Function) -> ca.Function:
    """``function`` with a dense output stored row-major (CasADi stores columns, sparse)."""
    inputs = [ca.SX.sym(function.name_in(i), function.size1_in(i))
              for i in range(function.n_in())]
    out = function(*inputs)
    return ca.Function(f"{_KERNEL}{key}", inputs, [ca.densify(out).T],
                       list(function.name_in()), [key])


def _wrapper(spec: CompiledFunction, n: int) -> str:
    """The C entry points of one generated function: single, batched, and bound (a call
    without arguments on the buffers given once to ``_bind``: the cheapest call from
    ctypes)."""
    ins = [f"in{i}" for i in range(len(spec.inputs))]
    params = "".join(f"const double *{x}, " for x in ins)
    work = (f"    const casadi_real *arg[{max(spec.n_arg, 1)}];\n"
            f"    casadi_real *res[{max(spec.n_res, 1)}];\n"
            f"    casadi_int iw[{max(spec.n_iw, 1)}];\n"
            f"    casadi_real w[{max(spec.n_w, 1)}];\n")
    call = f"{_KERNEL}{spec.name}(arg, res, iw, w, 0)"
    single_args = "".join(f"    arg[{i}] = {x};\n" for i, x in enumerate(ins))
    batch_args = "".join(f"        arg[{i}] = {x} + i * {n};\n" for i, x in enumerate(ins))
    return (
        f"\n/* {spec.name}: inputs {', '.join(spec.inputs)} ({n} each), result "
        f"{'x'.join(map(str, spec.shape))} row-major */\n"
        f"CASADI_SYMBOL_EXPORT int modelgen_{spec.name}({params}double *out) {{\n"
        f"{work}{single_args}    res[0] = out;\n    return {call};\n}}\n\n"
        f"CASADI_SYMBOL_EXPORT int modelgen_{spec.name}_batch(long long count, {params}"
        f"double *out) {{\n{work}    long long i;\n    int status;\n"
        f"    for (i = 0; i < count; ++i) {{\n{batch_args}"
        f"        res[0] = out + i * {spec.size};\n        status = {call};\n"
        f"        if (status != 0) return status;\n    }}\n    return 0;\n}}\n\n"
        f"static const double *bound_{spec.name}_in[{len(ins)}];\n"
        f"static double *bound_{spec.name}_out;\n\n"
        f"CASADI_SYMBOL_EXPORT void modelgen_{spec.name}_bind({params}double *out) {{\n"
        + "".join(f"    bound_{spec.name}_in[{i}] = {x};\n" for i, x in enumerate(ins))
        + f"    bound_{spec.name}_out = out;\n}}\n\n"
        f"CASADI_SYMBOL_EXPORT int modelgen_{spec.name}_bound(void) {{\n"
        f"    return modelgen_{spec.name}("
        + "".join(f"bound_{spec.name}_in[{i}], " for i in range(len(ins)))
        + f"bound_{spec.name}_out);\n}}\n")


def _work_bytes(spec: CompiledFunction) -> int:
    pointer = ctypes.sizeof(ctypes.c_void_p)
    return 8 * spec.n_w + _CASADI_INT_BYTES * spec.n_iw + pointer * (spec.n_arg + spec.n_res)


def generate_source(functions: Mapping[str, ca.Function], n: int
                    ) -> tuple[str, tuple[CompiledFunction, ...]]:
    """The C source of the model library for the :data:`COMPILED_FUNCTIONS` among
    ``functions`` (those within :data:`WORK_MAX_BYTES`), and what each compiled function is."""
    generator = ca.CodeGenerator("modelgen_model.c", {"with_header": False})
    specs = []
    for key in COMPILED_FUNCTIONS:
        if key not in functions:
            continue
        dense = _dense_row_major(key, functions[key])
        spec = _describe(key, dense, n)
        spec = CompiledFunction(key, spec.inputs, _describe(key, functions[key], n).shape,
                                spec.n_arg, spec.n_res, spec.n_iw, spec.n_w)
        if _work_bytes(spec) > WORK_MAX_BYTES:
            continue
        generator.add(dense)
        specs.append(spec)
    source = generator.dump() + "".join(_wrapper(spec, n) for spec in specs)
    return source, tuple(specs)


def library_entries(specs: Sequence[CompiledFunction]) -> tuple[EntryPoint, ...]:
    """The entry points of a compiled model library: per function ``modelgen_<name>_batch``
    (count, the arguments' and the result's addresses), ``modelgen_<name>_bind`` (the single
    call's buffers) and ``modelgen_<name>_bound`` (the single call, holding the GIL)."""
    out: list[EntryPoint] = []
    for spec in specs:
        pointers = (ctypes.c_void_p,) * (len(spec.inputs) + 1)
        out += [EntryPoint(f"modelgen_{spec.name}_batch", (ctypes.c_longlong, *pointers)),
                EntryPoint(f"modelgen_{spec.name}_bind", pointers, restype=None),
                EntryPoint(f"modelgen_{spec.name}_bound", (), holds_gil=True)]
    return tuple(out)


def _single_call(name: str, library: NativeLibrary, spec: CompiledFunction, n: int,
                 lock: threading.Lock) -> Callable[..., np.ndarray]:
    """The single call of one function: copy the arguments into preallocated buffers, call
    the bound C entry point, copy the result out (all under ``lock``); a new array of the
    function's shape. The buffers are bound to the library's static pointers once, here."""
    inputs = tuple(np.zeros(n) for _ in spec.inputs)
    out = np.zeros(spec.shape)
    library[f"modelgen_{name}_bind"](*(b.ctypes.data for b in (*inputs, out)))
    fn = library[f"modelgen_{name}_bound"]

    def failed(status: int) -> RuntimeError:  # pragma: no cover - SX functions cannot fail
        return RuntimeError(f"the compiled {name} returned status {status}")

    if len(inputs) == 1:
        (buffer,) = inputs

        def call_one(q: np.ndarray) -> np.ndarray:
            with lock:
                buffer[...] = q
                status = fn()
                result = out.copy()
            if status != 0:  # pragma: no cover
                raise failed(status)
            return result

        return call_one

    if len(inputs) == 2:
        first, second = inputs

        def call_two(q: np.ndarray, qd: np.ndarray) -> np.ndarray:
            with lock:
                first[...] = q
                second[...] = qd
                status = fn()
                result = out.copy()
            if status != 0:  # pragma: no cover
                raise failed(status)
            return result

        return call_two

    def call(*args: np.ndarray) -> np.ndarray:
        with lock:
            for target, value in zip(inputs, args, strict=True):
                target[...] = value
            status = fn()
            result = out.copy()
        if status != 0:  # pragma: no cover
            raise failed(status)
        return result

    return call


class CompiledModel:
    """The compiled functions of one model, called through ctypes.

    :meth:`single` (:attr:`single_calls`) and :meth:`batch` take arrays already checked by the
    caller (:class:`modelgen.model.numeric.Model`): float64 vectors of shape ``(n,)``, or
    C-contiguous float64 arrays of shape ``(N, n)``."""

    def __init__(self, library: NativeLibrary, specs: Sequence[CompiledFunction], n: int):
        self.library = library
        self.path = library.path
        self.n = n
        #: the shape of one configuration's arguments, (n,)
        self.point_shape = (n,)
        self.specs = {spec.name: spec for spec in specs}
        lock = threading.Lock()
        #: name -> the single call (arguments of shape (n,), already checked)
        self.single_calls: dict[str, Callable[..., np.ndarray]] = {}
        self._batch = {spec.name: library[f"modelgen_{spec.name}_batch"] for spec in specs}
        for spec in specs:
            self.single_calls[spec.name] = _single_call(spec.name, library, spec, n, lock)

    def __contains__(self, name: str) -> bool:
        return name in self.specs

    def single(self, name: str, *args: np.ndarray) -> np.ndarray:
        """``name`` at one configuration (each argument shape ``(n,)``); a new array of the
        function's shape."""
        return self.single_calls[name](*args)

    def batch(self, name: str, *args: np.ndarray) -> np.ndarray:
        """``name`` at N configurations (each argument C-contiguous, shape ``(N, n)``); a new
        array of shape ``(N, *shape)``."""
        spec = self.specs[name]
        count = args[0].shape[0]
        out = np.empty((count, *spec.shape))
        status = self._batch[name](count, *(a.ctypes.data for a in args), out.ctypes.data)
        if status != 0:  # pragma: no cover - SX functions have no failing operation
            raise RuntimeError(f"the compiled {name} returned status {status}")
        return out


def compile_functions(name: str, functions: Mapping[str, ca.Function], n: int
                      ) -> CompiledModel | None:
    """Generate, build (or take from the cache) and load the library of ``functions`` for the
    arm ``name`` with ``n`` coordinates; None, with one warning, when there is no C compiler
    or the build fails (the caller keeps the CasADi path)."""
    source, specs = generate_source(functions, n)
    if not specs:
        return None
    with _LOADED_LOCK:
        try:
            return _compile_and_load(name, source, specs, n)
        except CompileError as exc:
            warn_once(f"compiled model functions unavailable ({str(exc).strip()[:300]}); "
                      "using the CasADi path")
            return None


def _compile_and_load(name: str, source: str, specs: tuple[CompiledFunction, ...], n: int
                      ) -> CompiledModel:
    """The loaded library of ``source``: one :class:`CompiledModel` per library in a process,
    because the bound entry points keep their buffers in the library's static pointers (and a
    library loaded twice is the same library)."""
    library = load_library(
        lambda rebuild: compile_library(source, f"{name}_model", flags=COMPILE_FLAGS,
                                        rebuild=rebuild),
        lambda path: NativeLibrary(path, library_entries(specs)))
    key = str(library.path)  # the path names the source's hash: the same functions
    loaded = _LOADED.get(key)
    if loaded is None:
        loaded = _LOADED[key] = CompiledModel(library, specs, n)
    return loaded


__all__ = ["COMPILED_FUNCTIONS", "COMPILE_FLAGS", "WORK_MAX_BYTES", "CompiledFunction",
           "CompiledModel", "compile_functions", "generate_source", "library_entries"]
