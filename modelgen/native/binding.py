"""One binding for every shared library modelgen builds and loads: the emitted controller and
model (:mod:`modelgen.emit.cbinding`), the compiled model functions
(:mod:`modelgen.model.compiled`) and the plant (:mod:`modelgen.sim.plant_library`).

A library is described by its manifest of entry points (:class:`EntryPoint`: the C symbol,
its argument and result types, and whether a call keeps the GIL); :class:`NativeLibrary`
loads the file with :mod:`ctypes` and binds every entry point once, refusing a library that
lacks one with a one-line error instead of an ``AttributeError`` on first use. Where the file
comes from (a build in the trusted, authenticated cache) is :mod:`modelgen.compile`'s.
"""

from __future__ import annotations

import ctypes
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any


@dataclass(frozen=True)
class EntryPoint:
    """One C function of a library: its ``symbol``, ``argtypes`` (None: left unset, for
    functions whose arguments the caller converts) and ``restype`` (ctypes types), and
    ``holds_gil``: called without releasing Python's GIL (for calls of about a microsecond,
    where releasing and taking it back costs more than the call)."""

    symbol: str
    argtypes: tuple[Any, ...] | None = None
    restype: Any = ctypes.c_int
    holds_gil: bool = False


class NativeLibrary:
    """The shared library at ``path`` loaded with :mod:`ctypes`, its ``entries`` bound
    (``library[symbol]`` is the bound function). Raises ``OSError`` when the file cannot be
    loaded and ``RuntimeError`` naming the first entry point it lacks."""

    def __init__(self, path: str | Path, entries: Iterable[EntryPoint]):
        self.path = Path(path)
        self.dll = ctypes.CDLL(str(self.path))
        self._holding_gil: ctypes.PyDLL | None = None
        self.functions: dict[str, Any] = {}
        for entry in entries:
            self.functions[entry.symbol] = self._bind(entry)

    def _bind(self, entry: EntryPoint) -> Any:
        library: ctypes.CDLL = self.dll
        if entry.holds_gil:
            if self._holding_gil is None:  # the same handle, called without releasing the GIL
                self._holding_gil = ctypes.PyDLL(str(self.path), handle=self.dll._handle)
            library = self._holding_gil
        try:
            function = getattr(library, entry.symbol)
        except AttributeError:
            raise RuntimeError(f"{self.path} has no {entry.symbol}") from None
        if entry.argtypes is not None:
            function.argtypes = list(entry.argtypes)
        function.restype = entry.restype
        return function

    def __getitem__(self, symbol: str) -> Any:
        return self.functions[symbol]

    def __contains__(self, symbol: str) -> bool:
        return symbol in self.functions
