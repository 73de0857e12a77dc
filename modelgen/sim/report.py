"""CSV time series, plots and the Markdown report of the experiments, with their figures of
merit (:mod:`modelgen.sim.merit`, whose names are importable from here too).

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
from pathlib import Path
from typing import Any

import numpy as np

from ..figures import new_figure, png_bytes
from ..output import OutputFolder, check_file, write_file
from .merit import (
    FiguresOfMerit,
    display_unit,
    figures_of_merit,
    figures_table,
)
from .simulate import SimulationResult

log = logging.getLogger(__name__)

#: The report's file name in its folder.
REPORT = "report.md"

# ---- CSV ------------------------------------------------------------------------------------


def csv_columns(result: SimulationResult) -> list[str]:
    """The CSV columns: ``t, f_n, x, y, z``, the deflections, the joint coordinates, then the
    joint velocity commands ``<joint>_com`` (the names of :meth:`SimulationResult.column`)."""
    return (["t", "f_n", "x", "y", "z"] + list(result.deflection_names)
            + list(result.joint_names) + [f"{j}_com" for j in result.joint_names])


def coordinate_units(arm: Any) -> dict[str, str]:
    """The unit of each coordinate of ``arm`` (a :class:`~modelgen.model.arm.Arm`): ``rad``
    for revolute joints, twists and beam nodes' rotations, ``m`` for prismatic joints and
    displacements (bending deflections, beam nodes' displacements)."""
    units = {j.name: j.unit for j in arm.joints}
    for link in arm.elastic_links:
        units.update(zip(link.deflections, link.coordinate_units, strict=True))
    return units


def named_deflections(arm: Any) -> tuple[str, ...]:
    """The deflections the arm file names (:attr:`ElasticLink.named_deflections`: each link's
    tip deflections and twist), in coordinate order: what summaries and plots show unless
    every coordinate is asked for. A beam-field link with rod mass has many more coordinates
    (its nodes'), generated from these."""
    return tuple(name for link in arm.elastic_links for name in link.named_deflections)


def csv_header(result: SimulationResult, units: Mapping[str, str] | None = None) -> list[str]:
    """The CSV header row: each column of :func:`csv_columns` with its unit, ``t [s]``,
    ``f_n [N]``, ``x [m]`` ..., each coordinate with ``units[name]`` (see
    :func:`coordinate_units`; default rad for joints, m for deflections), the commands in that
    unit per second."""
    units = units or {}
    out = []
    for name in csv_columns(result):
        if name == "t":
            unit = "s"
        elif name == "f_n":
            unit = "N"
        elif name in ("x", "y", "z"):
            unit = "m"
        elif name.endswith("_com") and name[:-4] in result.joint_names:
            unit = units.get(name[:-4], "rad") + "/s"
        else:
            unit = units.get(name, "m" if name in result.deflection_names else "rad")
        out.append(f"{name} [{unit}]")
    return out


def csv_text(result: SimulationResult, *, start: float = 0.0,
             units: Mapping[str, str] | None = None) -> str:
    """The CSV of the samples with ``t >= start`` [s]: one header row (:func:`csv_header`:
    names with units), SI units, ``\r\n`` line ends (the csv module's default)."""
    columns = csv_columns(result)
    data = np.column_stack([result.column(c) for c in columns])
    data = data[result.t >= start - 1e-12]
    buf = io.StringIO(newline="")
    writer = csv.writer(buf)
    writer.writerow(csv_header(result, units))
    for row in data:
        writer.writerow([f"{v:.10g}" for v in row])
    return buf.getvalue()


def write_csv(result: SimulationResult, path: str | Path, *, start: float = 0.0,
              units: Mapping[str, str] | None = None, force: bool = False) -> Path:
    """Write the samples with ``t >= start`` [s] (default: from the start event) to ``path``:
    one header row (:func:`csv_header`), SI units (s, N, m, rad, rad/s). Refuses
    (:class:`~modelgen.output.OutputError`) to overwrite a file modelgen did not write, unless
    ``force`` (see :mod:`modelgen.output`)."""
    path = write_file(path, csv_text(result, start=start, units=units), force=force,
                      what="CSV file")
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
        if fig.get_layout_engine() is None:  # a fixed grid: room for the title's lines
            lines = title.count("\n") + 1
            fig.subplots_adjust(top=1.0 - (0.15 + 0.24 * lines) / fig.get_figheight())
    return png_bytes(fig, dpi)


def _save(fig: Any, axes: Any, path: Path, title: str, dpi: int, force: bool) -> Path:
    """Finish the figure and write it to ``path`` (see :mod:`modelgen.output`)."""
    path = write_file(path, _finish(fig, axes, title, dpi), force=force, suffix=".png",
                      what="plot")
    log.info("wrote %s", path)
    return path


def plot_experiment(result: SimulationResult, path: str | Path, *, title: str = "",
                    start: float = 0.0, predicted_force: float | None = None, dpi: int = 120,
                    force: bool = False, shown: Sequence[str] | None = None,
                    units: Mapping[str, str] | None = None) -> Path:
    """Plot one run in the style of the paper's Figs. 5-7: contact force (with f_d and, when
    given, the predicted settled force [N]), end-effector position (change from t = start, mm)
    and each deflection of ``shown`` (default: all; mm, rotations in mrad by ``units``) over
    time; writes a PNG (the name must end in .png; a file modelgen did not write is refused
    unless ``force``)."""
    path = Path(path)
    check_file(path, force=force, suffix=".png", what="plot")
    return _save(*_experiment_figure(result, start, predicted_force, shown, units), path,
                 title, dpi, force)


def _grid(panels: int) -> tuple[int, int, float]:
    """Rows, columns and the figure's width [inch] for ``panels`` panels: two columns, four
    beyond 12 panels."""
    cols = 2 if panels <= 12 else 4
    return math.ceil(panels / cols), cols, 9.0 if cols == 2 else 16.0


def _scaled(name: str, units: Mapping[str, str]) -> tuple[float, str]:
    """Display scale and unit of a coordinate: mm for metres, mrad for radians."""
    return 1e3, display_unit(units.get(name, "m"))


def _experiment_figure(result: SimulationResult, start: float,
                       predicted_force: float | None = None,
                       shown: Sequence[str] | None = None,
                       units: Mapping[str, str] | None = None) -> tuple[Any, Any]:
    """The figure of :func:`plot_experiment`, without the time labels and title."""
    t, q, f_n, p = _after(result, start)
    units = units or {}
    names = tuple(n for n in result.deflection_names if shown is None or n in shown)
    n_panels = 2 + len(names)
    rows, cols, width = _grid(n_panels)
    fig, axes = new_figure(rows, cols, (width, 2.3 * rows + 0.4), fixed=True)
    ax = axes.flat
    ax[0].plot(t, f_n, color="k", lw=1.0, label="f_n")
    keep = result.t >= start - 1e-12
    if np.any(result.f_d[keep] != 0):
        ax[0].step(result.t[keep], result.f_d[keep], where="post", color="0.5", lw=0.8,
                   ls="--", label="f_d (desired)")
    if predicted_force is not None and math.isfinite(predicted_force):
        ax[0].axhline(predicted_force, color="C3", lw=0.8, ls=":",
                      label=f"predicted settled f_n = {predicted_force:.3g} N (statics)")
    if ax[0].get_legend_handles_labels()[0][1:]:
        ax[0].legend(loc="best", fontsize=8)
    ax[0].set_ylabel("contact force [N]")
    for i, (axis, color) in enumerate(zip("xyz", ("C0", "C1", "C2"), strict=True)):
        ax[1].plot(t, 1e3 * (p[:, i] - p[0, i]), color=color, lw=1.0, label=axis)
    ax[1].set_ylabel("end-effector\nchange [mm]")
    ax[1].legend(loc="best", fontsize=8, ncols=3)
    for k, dname in enumerate(names):
        a = ax[2 + k]
        scale, unit = _scaled(dname, units)
        y = scale * q[:, result.index(dname)]
        a.plot(t, y, color="k", lw=1.0)
        a.set_ylabel(f"{_label(dname)} [{unit}]")
        _min_span(a, y)
    for a in list(ax)[n_panels:]:
        a.set_visible(False)
    for a in list(ax)[:n_panels]:
        a.grid(True, lw=0.3)
    return fig, axes


def plot_comparison(results: Mapping[str, SimulationResult], path: str | Path, *,
                    names: Sequence[str] | None = None, title: str = "",
                    start: float = 0.0, dpi: int = 120, force: bool = False,
                    units: Mapping[str, str] | None = None) -> Path:
    """Overlay the deflections of several runs (mm, rotations in mrad by ``units``), one
    panel per deflection of ``names`` (default: all; e.g. z against z-suppressed); writes a
    PNG (the name must end in .png; a file modelgen did not write is refused unless
    ``force``)."""
    path = Path(path)
    check_file(path, force=force, suffix=".png", what="plot")
    return _save(*_comparison_figure(results, names, start, units), path, title, dpi, force)


def _comparison_figure(results: Mapping[str, SimulationResult], names: Sequence[str] | None,
                       start: float, units: Mapping[str, str] | None = None
                       ) -> tuple[Any, Any]:
    """The figure of :func:`plot_comparison`, without the time labels and title."""
    first = next(iter(results.values()))
    names = tuple(names) if names is not None else first.deflection_names
    units = units or {}
    rows, cols, width = _grid(len(names))
    fig, axes = new_figure(rows, cols, (width, 2.5 * rows + 0.4), fixed=True)
    for k, dname in enumerate(names):
        a = axes.flat[k]
        scale, unit = _scaled(dname, units)
        for i, (label, res) in enumerate(results.items()):
            t, q, _, _ = _after(res, start)
            a.plot(t, scale * q[:, res.index(dname)], lw=1.0, color=f"C{i}", label=label)
        _min_span(a, np.concatenate([scale * _after(r, start)[1][:, r.index(dname)]
                                     for r in results.values()]))
        a.set_ylabel(f"{_label(dname)} [{unit}]")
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
                 csv_files: Sequence[str | Path] = (),
                 sections: Sequence[tuple[str, str]] = (), force: bool = False,
                 verdicts: Mapping[str, Any] | None = None,
                 shown: Sequence[str] | None = None) -> Path:
    """Write ``report.md`` in ``directory``: the decomposition table (Markdown text), the
    figures of merit (a table, or FiguresOfMerit per experiment, with each run's verdict from
    ``verdicts`` leading its row and the deflections of ``shown``, default all), the plots
    (linked relative to the report), optional notes and CSV links, and further
    ``(title, Markdown)`` ``sections`` at the end. Returns the report's path. Refuses
    (:class:`~modelgen.output.OutputError`) to overwrite a ``report.md`` that modelgen did not
    write, unless ``force`` (see :mod:`modelgen.output`)."""
    directory = Path(directory)
    OutputFolder(directory, force=force).check([REPORT])
    table = figures if isinstance(figures, str) else figures_table(figures, verdicts,
                                                                   shown=shown)
    parts = [f"# {title}", ""]
    if notes:
        parts += [notes.strip(), ""]
    parts += ["## Decomposition", "", decomposition.strip(), "",
              "## Figures of merit", "",
              "RMS of each deflection about its settled value (its mean over the settled "
              "window, stated per experiment: by default the last second of the run, the last "
              "third when it is shorter than 3 s), envelope = running maximum of the deviation "
              "over the remaining time; the 10 % time is when it falls below 10 % of its peak "
              "(the fraction an experiment may set). t = 0 is the start event. Displacements "
              "in mm, rotations in mrad. The verdict of each run: see the experiments "
              "format's *Verdicts*.", "",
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
    for heading, body in sections:
        parts += [f"## {heading}", "", body.strip(), ""]
    path = OutputFolder(directory, force=force).write({REPORT: "\n".join(parts)})[0]
    log.info("wrote %s", path)
    return path


def _relative(path: Path, directory: Path) -> str:
    try:
        return path.resolve().relative_to(directory.resolve()).as_posix()
    except ValueError:
        return path.as_posix()


def comparison_name(group: Sequence[str]) -> str:
    """The file stem of the comparison plot of experiments ``group``: ``a-vs-b``."""
    return "-vs-".join(group)


def _present(comparisons: Sequence[Sequence[str]], names: Sequence[str]) -> list[tuple[str, ...]]:
    """The comparisons all of whose experiments are among ``names``."""
    return [tuple(g) for g in comparisons if all(c in names for c in g)]


def output_names(names: Sequence[str], *, comparisons: Sequence[Sequence[str]] = (),
                 report: bool = True) -> list[str]:
    """The file names :func:`write_outputs` (and, with ``report``, :func:`write_report`)
    write for runs called ``names``: to check the targets before running anything."""
    out = [f"{name}{ext}" for name in names for ext in (".csv", ".png")]
    out += [f"{comparison_name(g)}.png" for g in _present(comparisons, names)]
    return out + ([REPORT] if report else [])


def plot_title(name: str, description: str = "", width: int = 100,
               verdict: Any | None = None) -> str:
    """A plot title: the verdict (a :class:`~modelgen.sim.verdict.Verdict`: ``[stable]``, or
    ``NOT STABLE: <status>: <its first finding>`` on at most two lines of their own, the
    count of further findings), the experiment's name and its description, wrapped to
    ``width``."""
    import textwrap

    text = f"{name}: {description}" if description else name
    lines = textwrap.wrap(text, width)[:3]
    if verdict is None:
        return "\n".join(lines)
    if verdict.stable:
        return "\n".join([f"[stable] {lines[0]}", *lines[1:]])
    first, _, rest = verdict.reason.partition("; ")
    more = f" (and {rest.count('; ') + 1} more: see the report)" if rest else ""
    head = textwrap.wrap(f"NOT STABLE: {verdict.status}" + (f": {first}" if first else "")
                         + more, width)
    if len(head) > 2:
        head = head[:2]
        head[1] = head[1][:width - 3].rstrip() + "..."
    return "\n".join(head + lines[:2])


def write_outputs(results: Mapping[str, SimulationResult], directory: str | Path, *,
                  comparisons: Sequence[Sequence[str]] = (),
                  descriptions: Mapping[str, str] | None = None,
                  predicted_forces: Mapping[str, float] | None = None,
                  units: Mapping[str, str] | None = None, force: bool = False,
                  figures: Mapping[str, FiguresOfMerit] | None = None,
                  verdicts: Mapping[str, Any] | None = None,
                  shown: Sequence[str] | None = None,
                  ) -> tuple[dict[str, FiguresOfMerit], list[Path], list[Path]]:
    """For each run: ``<name>.csv``, ``<name>.png`` (titled with its verdict when
    ``verdicts`` has one, and its description; the force panel showing f_d and the predicted
    settled force when given [N]; the deflections of ``shown``, default all) and its figures
    of merit (``figures``, else computed with the windows for the run's duration); plus
    ``<a>-vs-<b>.png`` comparing the deflections of each group in ``comparisons`` whose runs
    are all present. Returns ``(figures, plot paths, csv paths)``. The targets are checked
    before anything is rendered: a file modelgen did not write is refused
    (:class:`~modelgen.output.OutputError`) unless ``force`` (see :mod:`modelgen.output`)."""
    folder = OutputFolder(directory, force=force)
    folder.check(output_names(list(results), comparisons=comparisons, report=False))
    descriptions = descriptions or {}
    predicted_forces = predicted_forces or {}
    verdicts = verdicts or {}
    given = figures or {}
    figures = {}
    files: dict[str, bytes | str] = {}
    for name, res in results.items():
        files[f"{name}.csv"] = csv_text(res, units=units)
        figure = _experiment_figure(res, 0.0, predicted_forces.get(name), shown, units)
        files[f"{name}.png"] = _finish(*figure, plot_title(name, descriptions.get(name, ""),
                                                           verdict=verdicts.get(name)), 120)
        figures[name] = given.get(name) or figures_of_merit(res, name=name, units=units)
    for group in _present(comparisons, list(results)):
        names = shown if shown is not None else None
        fig, axes = _comparison_figure({c: results[c] for c in group}, names, 0.0, units)
        files[f"{comparison_name(group)}.png"] = _finish(
            fig, axes, "Deflections: " + " against ".join(group), 120)
    written = folder.write(files)
    for path in written:
        log.info("wrote %s", path)
    plots = [p for p in written if p.suffix == ".png"]
    csvs = [p for p in written if p.suffix == ".csv"]
    return figures, plots, csvs


def suppression_statement(figures: Mapping[str, FiguresOfMerit], group: Sequence[str],
                          window: int = 1, shown: Sequence[str] | None = None) -> str:
    """One sentence on how the RMS of each deflection (of ``shown``, default all) over RMS
    window ``window`` (default 0.5-1 s) changes from the first run of ``group`` to each
    other, e.g. "From z to z-suppressed the RMS of the deflections over 0.5-1 s falls 18.4x
    (dz3) and 8.5x (dz5)."; a rise is said as such, and deflections that change alike (below
    the floor, unchanged) are named together."""
    base = figures[group[0]]
    window = min(window, len(base.windows) - 1)
    a, b = base.windows[window]
    parts = []
    for other in group[1:]:
        changes: dict[str, list[str]] = {}
        for d0, d1 in zip(base.deflections, figures[other].deflections, strict=True):
            if shown is not None and d0.name not in shown:
                continue
            r0, r1 = d0.rms[window], d1.rms[min(window, len(d1.rms) - 1)]
            unit = display_unit(d0.unit)
            if r0 <= base.floor and r1 <= base.floor:
                phrase = f"stays below {1e3 * base.floor:.2g} {unit}"
            elif r1 <= 0.0:
                phrase = "falls to zero"
            elif abs(r0 / r1 - 1.0) < 0.01:
                phrase = "is unchanged"
            elif r0 >= r1:
                phrase = f"falls {r0 / r1:.3g}x"
            else:
                phrase = f"rises {r1 / r0:.3g}x"
            changes.setdefault(phrase, []).append(d0.name)
        said = [f"{phrase} ({_names(names)})" for phrase, names in changes.items()]
        if not said:
            continue
        joined = ", ".join(said[:-1]) + (" and " if len(said) > 1 else "") + said[-1]
        parts.append(f"From {group[0]} to {other} the RMS of the deflections over "
                     f"{a:g}-{b:g} s {joined}.")
    return " ".join(parts)


def _names(names: Sequence[str], most: int = 6) -> str:
    """``a, b, c`` or, for many, ``33 coordinates: a, b, ... z``."""
    if len(names) <= most:
        return ", ".join(names)
    return f"{len(names)} coordinates: {', '.join(names[:3])}, ..., {names[-1]}"


__all__ = ["comparison_name", "coordinate_units", "csv_columns", "csv_header", "csv_text",
           "named_deflections", "output_names", "plot_comparison", "plot_experiment", "plot_title",
           "suppression_statement", "write_csv", "write_outputs", "write_report"]
