"""What the benchmark scripts share: the repository's files, the machine description and
median timing. Imported by the scripts as ``_common`` (they run as ``python benchmarks/X.py``,
which puts this folder on the path); the standard library only, so that a helper interpreter
without modelgen (the Pinocchio worker of ``emitted.py``) can import it too."""

from __future__ import annotations

import importlib
import itertools
import os
import platform
import statistics
import subprocess
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parent.parent
ARM_FILE = REPO / "arms" / "adam.yaml"
EXPERIMENTS_FILE = REPO / "arms" / "adam-experiments.yaml"


def nproc() -> int:
    """The processors this process may run on (all of the machine's where that is unknown)."""
    if hasattr(os, "sched_getaffinity"):
        return len(os.sched_getaffinity(0))
    return os.cpu_count() or 0


def load_average() -> str | None:
    """``"1m, 5m, 15m"``, the load average now (other work shows up in a timing's spread), or
    None where the system does not tell."""
    if not hasattr(os, "getloadavg"):
        return None
    return ", ".join(f"{x:.2f}" for x in os.getloadavg())


def versions(*modules: str) -> str:
    """``"casadi 3.7.0, sympy 1.14.0, ..."`` for the named (importable) modules."""
    return ", ".join(f"{name} {importlib.import_module(name).__version__}" for name in modules)


def cpu_model() -> str:
    """The processor's model name (``/proc/cpuinfo``, else what :mod:`platform` says)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def tool_version(cmd: list[str]) -> str:
    """The first line ``cmd`` (e.g. ``[cc, "--version"]``) prints, or ``"unavailable"``."""
    try:
        out = subprocess.run(cmd, capture_output=True, text=True, check=False).stdout
    except OSError:
        return "unavailable"
    return out.splitlines()[0].strip() if out else "unavailable"


def median_time(fn: Callable[[], Any], repeat: int, *,
                before: Callable[[], Any] | None = None) -> tuple[float, Any]:
    """The median wall time [s] of ``repeat`` calls of ``fn`` (``before`` runs, untimed, before
    each), and the last call's result."""
    times, result = [], None
    for _ in range(repeat):
        if before is not None:
            before()
        start = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times), result


def calibrate(call: Callable[[], Any], target: float) -> int:
    """How many calls of ``call`` take about ``target`` seconds."""
    n = 1
    while True:
        start = time.perf_counter()
        for _ in range(n):
            call()
        elapsed = time.perf_counter() - start
        if elapsed >= 0.02 or n >= 1 << 24:
            return max(1, int(n * target / max(elapsed, 1e-9)))
        n *= 4


def _time_once(call: Callable[[], Any], n: int) -> float:
    start = time.perf_counter_ns()
    for _ in range(n):
        call()
    return (time.perf_counter_ns() - start) / n


def time_python(benches: dict[str, Callable[[], Any]], repeat: int, target: float
                ) -> dict[str, list[float]]:
    """ns/call of each callable, ``repeat`` times, interleaved (one round over all, then the
    next)."""
    counts = {name: calibrate(call, target) for name, call in benches.items()}
    out: dict[str, list[float]] = {name: [] for name in benches}
    for _ in range(repeat):
        for name, call in benches.items():
            out[name].append(_time_once(call, counts[name]))
    return out


def cycling(fn: Callable[..., Any], argument_sets: list[tuple]) -> Callable[[], Any]:
    """A call of ``fn`` on the next of ``argument_sets`` (round robin) per call."""
    it = itertools.cycle(argument_sets)
    return lambda: fn(*next(it))
