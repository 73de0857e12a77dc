"""Figures of merit of an experiment's run, and the signal measures they are made of.

Figures of merit (:func:`figures_of_merit`), per experiment, with ``t = 0`` the start event and
``T`` the experiment's duration [s]:

* the *settled value* of a signal: its time average over the settled window, by default the
  last second ``[T - 1, T]`` (the last third ``[2T/3, T]`` when T is under 3 s;
  :func:`default_windows`);
* the RMS of each deflection about its settled value, ``sqrt(1/T int (e - e_settled)^2 dt)``,
  over the RMS windows (trapezoidal rule on the finest output grid), by default 0-0.5, 0.5-1
  and ``T - 1``-``T`` s from 3 s on (the paper's 0-0.5, 0.5-1, 2-3 s at 3 s), the same scaled
  by ``T / 3`` below;
* the *envelope* of a deflection: ``env(t) = max_{s >= t} |e(s) - e_settled|``, the running
  maximum of the deviation over the remaining time (non-increasing; a signal that has settled
  at time t never again leaves the band env(t)). Its peak is ``env(0)``; the *10 % time* is the
  first time the envelope falls below 10 % (the decay fraction) of its peak, i.e. the last
  time the deviation reaches that level (linear interpolation between samples); ``inf`` if it
  never does inside the record, 0 if the deviation is zero throughout. The settled value is
  the decay's reference;
* the settled contact force f_n [N] and end-effector position p [m] (time averages over the
  settled window), and the peak contact force after the start.

An experiments file may set the windows and the fraction per experiment (``merit:``,
:class:`MeritWindows`), checked against the duration when the file is read.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .simulate import SimulationResult

#: The RMS windows [s] after the start event of a run of 3 s (the paper's).
DEFAULT_WINDOWS: tuple[tuple[float, float], ...] = ((0.0, 0.5), (0.5, 1.0), (2.0, 3.0))
#: The window [s] over which the settled values of a run of 3 s are averaged.
DEFAULT_SETTLED_WINDOW: tuple[float, float] = (2.0, 3.0)
#: The decay time's level: this fraction of the envelope's peak.
DEFAULT_FRACTION = 0.1
#: The length [s] of the last window (settled values, last RMS window) of a run of 3 s or more.
SETTLED_SECONDS = 1.0

Window = tuple[float, float]


def _sig(x: float) -> float:
    """``x`` to three significant digits (window ends of a scaled run read well)."""
    return float(f"{x:.3g}")


def default_windows(duration: float) -> tuple[tuple[Window, ...], Window]:
    """The RMS windows and the settled window [s] of a run of ``duration`` [s] after its start
    event: from 3 s on 0-0.5, 0.5-1 s and the last second, settled over the last second;
    shorter, the paper's windows scaled by ``duration / 3`` (ends to three significant
    digits, the last window ending at the end), settled over the last third."""
    if not duration > 0:
        raise ValueError(f"the duration must be positive, got {duration}")
    if duration >= 3.0:
        last = (duration - SETTLED_SECONDS, duration)
        return DEFAULT_WINDOWS[:-1] + (last,), last
    scale = duration / 3.0
    windows = tuple((_sig(a * scale), _sig(b * scale)) for a, b in DEFAULT_WINDOWS[:-1])
    last = (_sig(DEFAULT_WINDOWS[-1][0] * scale), float(duration))
    return windows + (last,), last


@dataclass(frozen=True)
class MeritWindows:
    """The windows of an experiment's figures of merit as its file gives them: the RMS windows
    ``rms`` and the ``settled`` window [s] after the start event (None: the default for the
    duration, :func:`default_windows`) and the decay ``fraction`` (0 < fraction < 1)."""

    rms: tuple[Window, ...] | None = None
    settled: Window | None = None
    fraction: float = DEFAULT_FRACTION

    def resolve(self, duration: float) -> MeritWindows:
        """Every window set: the defaults for ``duration`` [s] where none is given."""
        rms, settled = default_windows(duration)
        return MeritWindows(self.rms if self.rms is not None else rms,
                            self.settled if self.settled is not None else settled,
                            self.fraction)

    def arguments(self, duration: float) -> dict[str, Any]:
        """The keyword arguments of :func:`figures_of_merit` for a run of ``duration`` [s]."""
        full = self.resolve(duration)
        return {"windows": full.rms, "settled_window": full.settled, "fraction": full.fraction}

    def describe(self, duration: float) -> str:
        """``settled over 2-3 s; RMS over 0-0.5, 0.5-1, 2-3 s; 10 % time`` (resolved)."""
        full = self.resolve(duration)
        a, b = full.settled  # type: ignore[misc]
        rms = ", ".join(f"{x:g}-{y:g}" for x, y in full.rms)  # type: ignore[union-attr]
        return (f"settled over {a:g}-{b:g} s; RMS over {rms} s; "
                f"{100 * full.fraction:g} % time")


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
    """Figures of merit of one deflection: ``settled`` [m or rad, see ``unit``], ``rms`` per
    window (about the settled value), ``peak`` deviation and ``decay_time`` [s] (10 % of the
    peak)."""

    name: str
    settled: float
    rms: tuple[float, ...]
    peak: float
    decay_time: float
    #: The coordinate's unit: ``m`` (a displacement) or ``rad`` (a rotation); the figures
    #: are in it.
    unit: str = "m"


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
        values = [self.settled_force, self.peak_force, *self.settled_position]
        for d in self.deflections:
            values += [*d.rms, d.peak, d.decay_time]
        names = merit_names([d.name for d in self.deflections], self.windows, self.fraction)
        return dict(zip(names, values, strict=True))


def merit_names(deflections: Sequence[str], windows: Sequence[tuple[float, float]],
                fraction: float = DEFAULT_FRACTION) -> list[str]:
    """The keys of :meth:`FiguresOfMerit.as_dict`, in order, for ``deflections`` and RMS
    ``windows`` [s]: ``f_n_settled``, ``f_n_peak``, ``x_settled`` ..., then per deflection
    ``<defl>_rms_<a>_<b>`` per window, ``<defl>_peak`` and ``<defl>_t<percent>``."""
    out = ["f_n_settled", "f_n_peak", "x_settled", "y_settled", "z_settled"]
    for name in deflections:
        out += [f"{name}_rms_{a:g}_{b:g}" for a, b in windows]
        out += [f"{name}_peak", f"{name}_t{round(100 * fraction)}"]
    return out


def record_duration(result: SimulationResult) -> float:
    """The time [s] from the start event to the end of ``result``'s record."""
    t = result.signals()[0]
    return float(round(float(t[-1]), 9))


def figures_of_merit(result: SimulationResult, *, name: str = "",
                     windows: Sequence[tuple[float, float]] | None = None,
                     settled_window: tuple[float, float] | None = None,
                     fraction: float = DEFAULT_FRACTION, deflections: Sequence[str] | None = None,
                     floor: float = 1e-9, units: Mapping[str, str] | None = None
                     ) -> FiguresOfMerit:
    """The figures of merit of ``result`` (on its finest output grid), t = 0 the start event.

    Parameters
    ----------
    result : a :class:`~modelgen.sim.simulate.SimulationResult` whose record covers the windows.
    name : a label (the experiment's name).
    windows : RMS windows [s] (default: :func:`default_windows` of the record's duration).
    settled_window : window [s] of the settled values (default: as ``windows``).
    fraction : envelope threshold for the decay time (0.1: 10 %).
    deflections : names (default: all the model's deflections).
    floor : [m] a deflection whose peak deviation is below this is not excited (numerical
        noise); its decay time is reported as 0.
    units : the unit of each coordinate (``m`` or ``rad``; default ``m``).
    """
    t, q, f_n, p = result.signals()
    default_rms, default_settled = default_windows(record_duration(result))
    windows = tuple(windows) if windows is not None else default_rms
    settled_window = settled_window if settled_window is not None else default_settled
    units = units or {}
    names = tuple(deflections) if deflections is not None else result.deflection_names
    merits = []
    for dname in names:
        x = q[:, result.index(dname)]
        ref = settled_value(t, x, settled_window)
        rms = tuple(window_rms(t, x, w, ref) for w in windows)
        _, env = envelope(t, x, ref, 0.0)
        peak = float(env[0])
        decay = decay_time(t, x, fraction=fraction, reference=ref) if peak >= floor else 0.0
        merits.append(DeflectionMerit(dname, ref, rms, peak, decay, units.get(dname, "m")))
    after = t >= -1e-12
    return FiguresOfMerit(
        name=name, windows=tuple(tuple(w) for w in windows),  # type: ignore[misc]
        settled_window=tuple(settled_window), fraction=fraction,  # type: ignore[arg-type]
        deflections=tuple(merits), settled_force=settled_value(t, f_n, settled_window),
        peak_force=float(np.max(f_n[after])),
        settled_position=tuple(settled_value(t, p[:, i], settled_window)  # type: ignore
                               for i in range(3)), floor=floor)


def display_unit(unit: str) -> str:
    """The unit figures of a coordinate in ``unit`` are shown in: mm for m, mrad for rad (both
    scaled by 1e3)."""
    return "mrad" if unit == "rad" else "mm"


def _windows_text(windows: Sequence[tuple[float, float]]) -> str:
    return ", ".join(f"{a:g}-{b:g}" for a, b in windows) + " s"


def figures_table(figures: Mapping[str, FiguresOfMerit] | Sequence[FiguresOfMerit],
                  verdicts: Mapping[str, Any] | None = None, *,
                  shown: Sequence[str] | None = None) -> str:
    """Markdown tables of the figures of merit: per experiment its verdict (when
    ``verdicts`` holds a :class:`~modelgen.sim.verdict.Verdict` for it), the settled window,
    contact force and position; then one row per (experiment, deflection) with the RMS per
    window, the peak and the decay time, displacements in mm and rotations in mrad, times in
    s. ``shown`` lists the deflections to give rows (default: all); the others are counted."""
    items = list(figures.values()) if isinstance(figures, Mapping) else list(figures)
    if not items:
        return ""
    verdicts = verdicts or {}
    head = "| experiment | " + ("verdict | " if verdicts else "")
    lines = [head + "settled over [s] | settled f_n [N] | peak f_n [N] | settled x [m] | "
             "settled y [m] | settled z [m] |",
             "|---|" + ("---|" if verdicts else "") + "---|---:|---:|---:|---:|---:|"]
    for f in items:
        x, y, z = f.settled_position
        a, b = f.settled_window
        verdict = verdicts.get(f.name)
        cell = f"**{verdict.status}** | " if verdict is not None else ("- | " if verdicts
                                                                      else "")
        lines.append(f"| {f.name} | {cell}{a:g}-{b:g} | {f.settled_force:.4g} | "
                     f"{f.peak_force:.4g} | {x:.5f} | {y:.5f} | {z:.5f} |")
    reasons = [f"- {f.name}: {verdicts[f.name].line()}" for f in items
               if f.name in verdicts and not verdicts[f.name].stable]
    if reasons:
        lines += ["", *reasons]
    same = all(f.windows == items[0].windows for f in items)
    count = max(len(f.windows) for f in items)
    pct = round(100 * items[0].fraction)
    if same:
        heads = " | ".join(f"RMS {a:g}-{b:g} s" for a, b in items[0].windows)
    else:
        heads = " | ".join(f"RMS window {k + 1}" for k in range(count))
        lines += ["", "RMS windows: " + "; ".join(f"{f.name} {_windows_text(f.windows)}"
                                                 for f in items) + "."]
    lines += ["", f"| experiment | deflection | unit | settled | {heads} | peak | "
                  f"{pct} % time [s] |",
              "|---|---|---|---:|" + "---:|" * count + "---:|---:|"]
    hidden: set[str] = set()
    for f in items:
        for d in f.deflections:
            if shown is not None and d.name not in shown:
                hidden.add(d.name)
                continue
            rms = [f"{1e3 * v:.4g}" for v in d.rms] + [""] * (count - len(d.rms))
            decay = ("never" if math.isinf(d.decay_time) else "-" if d.peak < f.floor
                     else f"{d.decay_time:.3f}")
            lines.append(f"| {f.name} | {d.name} | {display_unit(d.unit)} | "
                         f"{1e3 * d.settled:.4g} | {' | '.join(rms)} | {1e3 * d.peak:.4g} | "
                         f"{decay} |")
    if hidden:
        lines += ["", f"{len(hidden)} further coordinates are left out (the CSV files have "
                      "every one; --all-coordinates lists them)."]
    return "\n".join(lines) + "\n"
