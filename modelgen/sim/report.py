"""Figures of merit, CSV time series, plots and the Markdown report of the experiments.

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

Outputs: one CSV per experiment (``<name>.csv``: header row, SI units, t = 0 at the start event),
PNG plots in the style of the paper's Figs. 5-7 (Matplotlib's Agg canvas, no pyplot state),
and ``report.md`` tying them together.
"""

from __future__ import annotations

import csv
import io
import logging
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..figures import new_figure, png_bytes
from ..output import OutputFolder, check_file, write_file
from .simulate import SimulationResult

log = logging.getLogger(__name__)

#: The report's file name in its folder.
REPORT = "report.md"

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


# ---- CSV ------------------------------------------------------------------------------------


def csv_columns(result: SimulationResult) -> list[str]:
    """The CSV header: ``t, f_n, x, y, z``, the deflections, the joint angles, then the joint
    velocity commands ``<joint>_com``."""
    return (["t", "f_n", "x", "y", "z"] + list(result.deflection_names)
            + list(result.joint_names) + [f"{j}_com" for j in result.joint_names])


def csv_text(result: SimulationResult, *, start: float = 0.0) -> str:
    """The CSV of the samples with ``t >= start`` [s]: one header row (:func:`csv_columns`),
    SI units (s, N, m, rad, rad/s), ``\r\n`` line ends (the csv module's default)."""
    columns = csv_columns(result)
    data = np.column_stack([result.column(c) for c in columns])
    data = data[result.t >= start - 1e-12]
    buf = io.StringIO(newline="")
    writer = csv.writer(buf)
    writer.writerow(columns)
    for row in data:
        writer.writerow([f"{v:.10g}" for v in row])
    return buf.getvalue()


def write_csv(result: SimulationResult, path: str | Path, *, start: float = 0.0,
              force: bool = False) -> Path:
    """Write the samples with ``t >= start`` [s] (default: from the start event) to ``path``:
    one header row (:func:`csv_columns`), SI units (s, N, m, rad, rad/s). Refuses
    (:class:`~modelgen.output.OutputError`) to overwrite a file modelgen did not write, unless
    ``force`` (see :mod:`modelgen.output`)."""
    path = write_file(path, csv_text(result, start=start), force=force, what="CSV file")
    log.info("wrote %s", path)
    return path


# ---- plots ----------------------------------------------------------------------------------


def _after(result: SimulationResult, start: float) -> tuple[np.ndarray, np.ndarray,
                                                             np.ndarray, np.ndarray]:
    t, q, f_n, p = result.signals()
    keep = t >= start - 1e-12
    return t[keep], q[keep], f_n[keep], p[keep]


def _finish(fig: Any, axes: Any, title: str, dpi: int) -> bytes:
    """Label the bottom row's time axes, title the figure and render it as PNG."""
    for a in axes[-1]:
        a.set_xlabel("time [s]")
    if title:
        fig.suptitle(title)
    return png_bytes(fig, dpi)


def _save(fig: Any, axes: Any, path: Path, title: str, dpi: int, force: bool) -> Path:
    """Finish the figure and write it to ``path`` (see :mod:`modelgen.output`)."""
    path = write_file(path, _finish(fig, axes, title, dpi), force=force, suffix=".png",
                      what="plot")
    log.info("wrote %s", path)
    return path


def plot_experiment(result: SimulationResult, path: str | Path, *, title: str = "",
                    start: float = 0.0, dpi: int = 120, force: bool = False) -> Path:
    """Plot one run in the style of the paper's Figs. 5-7: contact force, end-effector position
    (change from t = start, mm) and each deflection (mm) over time; writes a PNG (the name
    must end in .png; a file modelgen did not write is refused unless ``force``)."""
    path = Path(path)
    check_file(path, force=force, suffix=".png", what="plot")
    return _save(*_experiment_figure(result, start), path, title, dpi, force)


def _experiment_figure(result: SimulationResult, start: float) -> tuple[Any, Any]:
    """The figure of :func:`plot_experiment`, without the time labels and title."""
    t, q, f_n, p = _after(result, start)
    names = result.deflection_names
    n_panels = 2 + len(names)
    cols = 2
    rows = math.ceil(n_panels / cols)
    fig, axes = new_figure(rows, cols, (9.0, 2.3 * rows))
    ax = axes.flat
    ax[0].plot(t, f_n, color="k", lw=1.0, label="f_n")
    keep = result.t >= start - 1e-12
    if np.any(result.f_d[keep] != 0):
        ax[0].step(result.t[keep], result.f_d[keep], where="post", color="0.5", lw=0.8,
                   ls="--", label="f_d")
        ax[0].legend(loc="best", fontsize=8)
    ax[0].set_ylabel("contact force [N]")
    for i, (axis, color) in enumerate(zip("xyz", ("C0", "C1", "C2"), strict=True)):
        ax[1].plot(t, 1e3 * (p[:, i] - p[0, i]), color=color, lw=1.0, label=axis)
    ax[1].set_ylabel("end-effector\nchange [mm]")
    ax[1].legend(loc="best", fontsize=8, ncols=3)
    for k, dname in enumerate(names):
        a = ax[2 + k]
        y = 1e3 * q[:, result.index(dname)]
        a.plot(t, y, color="k", lw=1.0)
        a.set_ylabel(f"{_label(dname)} [mm]")
        _min_span(a, y)
    for a in list(ax)[n_panels:]:
        a.set_visible(False)
    for a in list(ax)[:n_panels]:
        a.grid(True, lw=0.3)
    return fig, axes


def plot_comparison(results: Mapping[str, SimulationResult], path: str | Path, *,
                    names: Sequence[str] | None = None, title: str = "",
                    start: float = 0.0, dpi: int = 120, force: bool = False) -> Path:
    """Overlay the deflections (mm) of several runs, one panel per deflection (e.g. z against
    z-suppressed); writes a PNG (the name must end in .png; a file modelgen did not write is
    refused unless ``force``)."""
    path = Path(path)
    check_file(path, force=force, suffix=".png", what="plot")
    return _save(*_comparison_figure(results, names, start), path, title, dpi, force)


def _comparison_figure(results: Mapping[str, SimulationResult], names: Sequence[str] | None,
                       start: float) -> tuple[Any, Any]:
    """The figure of :func:`plot_comparison`, without the time labels and title."""
    first = next(iter(results.values()))
    names = tuple(names) if names is not None else first.deflection_names
    cols = 2
    rows = math.ceil(len(names) / cols)
    fig, axes = new_figure(rows, cols, (9.0, 2.5 * rows))
    for k, dname in enumerate(names):
        a = axes.flat[k]
        for i, (label, res) in enumerate(results.items()):
            t, q, _, _ = _after(res, start)
            a.plot(t, 1e3 * q[:, res.index(dname)], lw=1.0, color=f"C{i}", label=label)
        _min_span(a, np.concatenate([1e3 * _after(r, start)[1][:, r.index(dname)]
                                     for r in results.values()]))
        a.set_ylabel(f"{_label(dname)} [mm]")
        a.grid(True, lw=0.3)
        a.legend(loc="best", fontsize=8)
    for a in list(axes.flat)[len(names):]:
        a.set_visible(False)
    return fig, axes


def _min_span(ax: Any, y: np.ndarray, span: float = 1e-3) -> None:
    """Keep at least ``span`` (1 um in mm) on the y axis, so numerical noise stays flat."""
    if y.size and np.ptp(y) < span:
        mid = 0.5 * (float(np.max(y)) + float(np.min(y)))
        ax.set_ylim(mid - span, mid + span)


def _label(name: str) -> str:
    """``dy3`` -> ``δy3`` for axis labels."""
    return f"δ{name[1:]}" if len(name) > 1 and name[0] == "d" and name[1] in "yz" else name


# ---- the report -----------------------------------------------------------------------------


def write_report(directory: str | Path, *, decomposition: str,
                 figures: str | Mapping[str, FiguresOfMerit], plots: Sequence[str | Path],
                 title: str = "Closed-loop experiments", notes: str = "",
                 csv_files: Sequence[str | Path] = (), force: bool = False) -> Path:
    """Write ``report.md`` in ``directory``: the decomposition table (Markdown text), the
    figures of merit (a table, or FiguresOfMerit per experiment), the plots (linked relative
    to the report) and optional notes and CSV links. Returns the report's path. Refuses
    (:class:`~modelgen.output.OutputError`) to overwrite a ``report.md`` that modelgen did not
    write, unless ``force`` (see :mod:`modelgen.output`)."""
    directory = Path(directory)
    OutputFolder(directory, force=force).check([REPORT])
    table = figures if isinstance(figures, str) else figures_table(figures)
    parts = [f"# {title}", ""]
    if notes:
        parts += [notes.strip(), ""]
    parts += ["## Decomposition", "", decomposition.strip(), "",
              "## Figures of merit", "",
              "RMS of each deflection about its settled value (its mean over the last second), "
              "envelope = running maximum of the deviation over the remaining time; the 10 % "
              "time is when it falls below 10 % of its peak. t = 0 is the start event.", "",
              table.strip(), ""]
    if plots:
        parts += ["## Plots", ""]
        for plot in plots:
            rel = _relative(Path(plot), directory)
            parts += [f"![{Path(plot).stem}]({rel})", ""]
    if csv_files:
        parts += ["## Time series", "",
                  "CSV, one header row, SI units (s, N, m, rad, rad/s), t = 0 at the start "
                  "event:", ""]
        parts += [f"- [{Path(c).name}]({_relative(Path(c), directory)})" for c in csv_files]
        parts.append("")
    path = OutputFolder(directory, force=force).write({REPORT: "\n".join(parts)})[0]
    log.info("wrote %s", path)
    return path


def _relative(path: Path, directory: Path) -> str:
    try:
        return path.resolve().relative_to(directory.resolve()).as_posix()
    except ValueError:
        return path.as_posix()


DEFAULT_COMPARE = ("z", "z-suppressed")


def output_names(names: Sequence[str], *, compare: Sequence[str] = DEFAULT_COMPARE,
                 report: bool = True) -> list[str]:
    """The file names :func:`write_outputs` (and, with ``report``, :func:`write_report`)
    write for runs called ``names``: to check the targets before running anything."""
    out = [f"{name}{ext}" for name in names for ext in (".csv", ".png")]
    if compare and all(c in names for c in compare):
        out.append(f"{'-vs-'.join(compare)}.png")
    return out + ([REPORT] if report else [])


def write_outputs(results: Mapping[str, SimulationResult], directory: str | Path, *,
                  compare: Sequence[str] = DEFAULT_COMPARE, force: bool = False,
                  ) -> tuple[dict[str, FiguresOfMerit], list[Path], list[Path]]:
    """For each run: ``<name>.csv``, ``<name>.png`` and its figures of merit; plus
    ``<a>-vs-<b>.png`` comparing the deflections of the runs named in ``compare`` when all are
    present. Returns ``(figures, plot paths, csv paths)``. The targets are checked before
    anything is rendered: a file modelgen did not write is refused
    (:class:`~modelgen.output.OutputError`) unless ``force`` (see :mod:`modelgen.output`)."""
    folder = OutputFolder(directory, force=force)
    folder.check(output_names(list(results), compare=compare, report=False))
    figures: dict[str, FiguresOfMerit] = {}
    files: dict[str, bytes | str] = {}
    for name, res in results.items():
        files[f"{name}.csv"] = csv_text(res)
        files[f"{name}.png"] = _finish(*_experiment_figure(res, 0.0), name, 120)
        figures[name] = figures_of_merit(res, name=name)
    if compare and all(c in results for c in compare):
        title = " vs ".join(compare)
        fig, axes = _comparison_figure({c: results[c] for c in compare}, None, 0.0)
        files[f"{'-vs-'.join(compare)}.png"] = _finish(fig, axes, title, 120)
    written = folder.write(files)
    for path in written:
        log.info("wrote %s", path)
    plots = [p for p in written if p.suffix == ".png"]
    csvs = [p for p in written if p.suffix == ".csv"]
    return figures, plots, csvs


__all__ = [
    "DEFAULT_SETTLED_WINDOW", "DEFAULT_WINDOWS", "DeflectionMerit", "FiguresOfMerit",
    "csv_columns", "csv_text", "decay_time", "envelope", "figures_of_merit", "figures_table",
    "output_names", "plot_comparison", "plot_experiment", "settled_value",
    "window_rms", "write_csv", "write_outputs", "write_report",
]
