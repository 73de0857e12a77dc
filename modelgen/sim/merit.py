"""Figures of merit of an experiment's run, and the signal measures they are made of.

Figures of merit (:func:`figures_of_merit`), per experiment, with ``t = 0`` the start event:

* the *settled value* of a signal: its time average over the settled window (default the last
  second, 2-3 s);
* the RMS of each deflection about its settled value, ``sqrt(1/T int (e - e_settled)^2 dt)``,
  over the windows 0-0.5, 0.5-1.0 and 2-3 s (trapezoidal rule on the finest output grid);
* the *envelope* of a deflection: ``env(t) = max_{s >= t} |e(s) - e_settled|``, the running
  maximum of the deviation over the remaining time (non-increasing; a signal that has settled
  at time t never again leaves the band env(t)). Its peak is ``env(0)``; the *10 % time* is the
  first time the envelope falls below 10 % of its peak, i.e. the last time the deviation
  reaches 10 % of the peak (linear interpolation between samples); ``inf`` if it never does
  inside the record, 0 if the deviation is zero throughout;
* the settled contact force f_n [N] and end-effector position p [m] (time averages over the
  settled window), and the peak contact force after the start.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .simulate import SimulationResult

#: The RMS windows [s] after the start event.
DEFAULT_WINDOWS: tuple[tuple[float, float], ...] = ((0.0, 0.5), (0.5, 1.0), (2.0, 3.0))
#: The window [s] over which settled values are averaged.
DEFAULT_SETTLED_WINDOW: tuple[float, float] = (2.0, 3.0)


# ---- signal measures --------------------------------------------------------------------------


def _window(t: np.ndarray, x: np.ndarray, a: float, b: float) -> tuple[np.ndarray, np.ndarray]:
    """Samples of ``x`` on [a, b], with the ends linearly interpolated."""
    t = np.asarray(t, dtype=float)
    x = np.asarray(x, dtype=float)
    if not b > a:
        raise ValueError(f"empty window [{a}, {b}]")
    if a < t[0] - 1e-12 or b > t[-1] + 1e-12:
        raise ValueError(f"window [{a}, {b}] s is outside the record [{t[0]}, {t[-1]}] s")
    inside = (t > a) & (t < b)
    tw = np.concatenate([[a], t[inside], [b]])
    xw = np.concatenate([[np.interp(a, t, x)], x[inside], [np.interp(b, t, x)]])
    return tw, xw


def _trapezoid(y: np.ndarray, x: np.ndarray) -> float:
    return float(np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(x)))


def settled_value(t: Any, x: Any, window: tuple[float, float] = DEFAULT_SETTLED_WINDOW
                  ) -> float:
    """Time average of ``x`` over ``window`` [s] (trapezoidal rule); ``t``, ``x`` shape (N,)."""
    tw, xw = _window(np.asarray(t), np.asarray(x), *window)
    return _trapezoid(xw, tw) / (tw[-1] - tw[0])


def window_rms(t: Any, x: Any, window: tuple[float, float], reference: float = 0.0) -> float:
    """RMS of ``x - reference`` over ``window`` [s]: sqrt(1/T int (x - ref)^2 dt)."""
    tw, xw = _window(np.asarray(t), np.asarray(x), *window)
    return math.sqrt(_trapezoid((xw - reference) ** 2, tw) / (tw[-1] - tw[0]))


def envelope(t: Any, x: Any, reference: float = 0.0, start: float = 0.0
             ) -> tuple[np.ndarray, np.ndarray]:
    """The running-maximum envelope ``env(t_i) = max_{j >= i} |x_j - reference|`` for
    ``t_i >= start``. Returns ``(t, env)`` restricted to ``t >= start``."""
    t = np.asarray(t, dtype=float)
    keep = t >= start - 1e-12
    dev = np.abs(np.asarray(x, dtype=float)[keep] - reference)
    return t[keep], np.maximum.accumulate(dev[::-1])[::-1]


def decay_time(t: Any, x: Any, *, fraction: float = 0.1, reference: float = 0.0,
               start: float = 0.0) -> float:
    """Time after ``start`` [s] at which the envelope of ``x - reference`` falls below
    ``fraction`` of its peak (see the module docstring); ``inf`` if it does not inside the
    record, 0.0 if the deviation is zero throughout."""
    tk, env = envelope(t, x, reference, start)
    dev = np.abs(np.asarray(x, dtype=float)[np.asarray(t, dtype=float) >= start - 1e-12]
                 - reference)
    peak = float(env[0]) if env.size else 0.0
    if peak == 0.0:
        return 0.0
    level = fraction * peak
    above = np.nonzero(dev >= level)[0]
    last = int(above[-1])
    if last == len(tk) - 1:
        return math.inf
    # |x| crosses the level between samples last and last + 1
    d0, d1 = dev[last], dev[last + 1]
    s = (d0 - level) / (d0 - d1) if d0 != d1 else 0.0
    return float(tk[last] + s * (tk[last + 1] - tk[last]) - start)


# ---- figures of merit -------------------------------------------------------------------------


@dataclass(frozen=True)
class DeflectionMerit:
    """Figures of merit of one deflection: ``settled`` [m], ``rms`` per window [m] (about the
    settled value), ``peak`` deviation [m] and ``decay_time`` [s] (10 % of the peak)."""

    name: str
    settled: float
    rms: tuple[float, ...]
    peak: float
    decay_time: float


@dataclass(frozen=True)
class FiguresOfMerit:
    """Figures of merit of one run (see the module docstring). ``windows`` [s] are those of
    :attr:`DeflectionMerit.rms`; forces [N], positions [m]. Deflections whose peak deviation
    is below ``floor`` [m] count as not excited (decay time 0)."""

    name: str
    windows: tuple[tuple[float, float], ...]
    settled_window: tuple[float, float]
    fraction: float
    deflections: tuple[DeflectionMerit, ...]
    settled_force: float
    peak_force: float
    settled_position: tuple[float, float, float]

    floor: float = 1e-9

    def deflection(self, name: str) -> DeflectionMerit:
        """The figures of deflection ``name``."""
        for d in self.deflections:
            if d.name == name:
                return d
        raise KeyError(f"no deflection {name!r}")

    def as_dict(self) -> dict[str, float]:
        """Flat ``{key: value}``: ``f_n_settled``, ``f_n_peak``, ``x_settled`` ...,
        ``<defl>_rms_<a>_<b>``, ``<defl>_peak``, ``<defl>_t10``."""
        out = {"f_n_settled": self.settled_force, "f_n_peak": self.peak_force}
        out.update({f"{a}_settled": v for a, v in zip("xyz", self.settled_position,
                                                      strict=True)})
        for d in self.deflections:
            for (a, b), v in zip(self.windows, d.rms, strict=True):
                out[f"{d.name}_rms_{a:g}_{b:g}"] = v
            out[f"{d.name}_peak"] = d.peak
            out[f"{d.name}_t{round(100 * self.fraction)}"] = d.decay_time
        return out


def figures_of_merit(result: SimulationResult, *, name: str = "",
                     windows: Sequence[tuple[float, float]] = DEFAULT_WINDOWS,
                     settled_window: tuple[float, float] = DEFAULT_SETTLED_WINDOW,
                     fraction: float = 0.1, deflections: Sequence[str] | None = None,
                     floor: float = 1e-9) -> FiguresOfMerit:
    """The figures of merit of ``result`` (on its finest output grid), t = 0 the start event.

    Parameters
    ----------
    result : a :class:`~modelgen.sim.simulate.SimulationResult` whose record covers the windows.
    name : a label (the experiment's name).
    windows : RMS windows [s].
    settled_window : window [s] of the settled values.
    fraction : envelope threshold for the decay time (0.1: 10 %).
    deflections : names (default: all the model's deflections).
    floor : [m] a deflection whose peak deviation is below this is not excited (numerical
        noise); its decay time is reported as 0.
    """
    t, q, f_n, p = result.signals()
    names = tuple(deflections) if deflections is not None else result.deflection_names
    merits = []
    for dname in names:
        x = q[:, result.index(dname)]
        ref = settled_value(t, x, settled_window)
        rms = tuple(window_rms(t, x, w, ref) for w in windows)
        _, env = envelope(t, x, ref, 0.0)
        peak = float(env[0])
        decay = decay_time(t, x, fraction=fraction, reference=ref) if peak >= floor else 0.0
        merits.append(DeflectionMerit(dname, ref, rms, peak, decay))
    after = t >= -1e-12
    return FiguresOfMerit(
        name=name, windows=tuple(tuple(w) for w in windows),  # type: ignore[misc]
        settled_window=tuple(settled_window), fraction=fraction,  # type: ignore[arg-type]
        deflections=tuple(merits), settled_force=settled_value(t, f_n, settled_window),
        peak_force=float(np.max(f_n[after])),
        settled_position=tuple(settled_value(t, p[:, i], settled_window)  # type: ignore
                               for i in range(3)), floor=floor)


def figures_table(figures: Mapping[str, FiguresOfMerit] | Sequence[FiguresOfMerit]) -> str:
    """Markdown tables of the figures of merit: contact force and position per experiment, then
    one row per (experiment, deflection) with the RMS per window, the peak and the decay time.
    Deflections in mm, times in s."""
    items = list(figures.values()) if isinstance(figures, Mapping) else list(figures)
    if not items:
        return ""
    lines = ["| experiment | settled f_n [N] | peak f_n [N] | settled x [m] | settled y [m] "
             "| settled z [m] |", "|---|---:|---:|---:|---:|---:|"]
    for f in items:
        x, y, z = f.settled_position
        lines.append(f"| {f.name} | {f.settled_force:.4g} | {f.peak_force:.4g} | {x:.5f} | "
                     f"{y:.5f} | {z:.5f} |")
    windows = items[0].windows
    pct = round(100 * items[0].fraction)
    head = " | ".join(f"RMS {a:g}-{b:g} s [mm]" for a, b in windows)
    lines += ["", f"| experiment | deflection | settled [mm] | {head} | peak [mm] | "
                  f"{pct} % time [s] |",
              "|---|---|---:|" + "---:|" * len(windows) + "---:|---:|"]
    for f in items:
        for d in f.deflections:
            rms = " | ".join(f"{1e3 * v:.4g}" for v in d.rms)
            decay = ("never" if math.isinf(d.decay_time) else "-" if d.peak < f.floor
                     else f"{d.decay_time:.3f}")
            lines.append(f"| {f.name} | {d.name} | {1e3 * d.settled:.4g} | {rms} | "
                         f"{1e3 * d.peak:.4g} | {decay} |")
    return "\n".join(lines) + "\n"
