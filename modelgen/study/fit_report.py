"""The report of a fit: ``fit.md`` (the keys' table with initial, fitted and +- sigma, the
correlations, the residual of every measured mode) and a plot of measured against fitted
frequencies over the postures; and the header of the fitted arm file."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .fit import POOR_FIT, FitResult
from .fit_series import SeriesFitResult


def header_lines(result: FitResult) -> list[str]:
    """The comment lines the fitted arm file starts with (without ``#``): what was fitted,
    to which data files (by SHA-256) and the residual."""
    field = f" in the {result.field} field" if result.field else ""
    lines = [f"modelgen fit{field}: {', '.join(result.keys)} fitted to {len(result.points)} "
             f"measured modes, frequency residual rms {100 * result.residual_rms:.3f} %"]
    for d in result.data:
        lines.append(f"  data {Path(d.source).name} sha256 {d.sha256}")
    for k in result.keys:
        lines.append(f"  {k} = {result.estimates[k]:.6g} +- {result.standard_errors[k]:.3g} "
                     f"(was {result.initial[k]:.6g})")
    return lines


def _posture_label(result: FitResult, i: int) -> str:
    return ", ".join(f"{j} {math.degrees(v):.1f}" for j, v in
                     zip(result.joints, result.thetas[i], strict=True))


def report_text(result: FitResult, plot_name: str | None = None) -> str:
    """``fit.md``."""
    out = ["# Fit of the arm's parameters to measured modes", ""]
    for line in header_lines(result)[1:]:
        if line.strip().startswith("data "):
            out.append(f"- {line.strip()}")
    out += [f"- elastic field: {result.field or 'as in the arm file'}",
            f"- {len(result.points)} measured modes; frequency residual rms "
            f"{100 * result.residual_rms:.3f} %; {result.evaluations} model evaluations in "
            f"{result.seconds:.1f} s", *([f"- {result.table().splitlines()[-1]}"]
                                          if result.residual_rms > POOR_FIT else []), "",
            "| key | initial | fitted | ± σ | σ / fitted |", "|---|---:|---:|---:|---:|"]
    for k in result.keys:
        est, se = result.estimates[k], result.standard_errors[k]
        rel = f"{100 * se / abs(est):.2f} %" if est else "-"
        out.append(f"| `{k}` | {result.initial[k]:.6g} | {est:.6g} | {se:.3g} | {rel} |")
    out += ["", "Correlations of the estimates:", "",
            "| | " + " | ".join(f"`{k}`" for k in result.keys) + " |",
            "|---|" + "---:|" * len(result.keys)]
    for i, k in enumerate(result.keys):
        out.append(f"| `{k}` | " + " | ".join(f"{result.correlation[i, j]:+.3f}"
                                              for j in range(len(result.keys))) + " |")
    out += ["", "Residuals (model − measured, relative to measured):", "",
            "| data row | posture [deg] | condition | mode | paired by | f measured [Hz] | "
            "initial | fitted | residual | ζ measured | ζ fitted |",
            "|---|---|---|---:|---|---:|---:|---:|---:|---:|---:|"]
    for i, p in enumerate(result.points):
        res = (result.fitted_hz[i] - p.f_hz) / p.f_hz
        zeta = "" if p.zeta is None else f"{p.zeta:.5f}"
        paired = ("the file" if p.mode is not None else f"MAC {result.macs[i]:.3f}"
                  if p.shape is not None else "frequency order")
        out.append(f"| {Path(p.source).name}:{p.line} | {_posture_label(result, i)} | "
                   f"{p.condition} | {result.ranks[i]} | {paired} | {p.f_hz:.5g} | "
                   f"{result.initial_hz[i]:.5g} | {result.fitted_hz[i]:.5g} | "
                   f"{100 * res:+.3f} % | {zeta} | {result.fitted_zeta[i]:.5f} |")
    if plot_name is not None:
        out += ["", f"![measured and fitted frequencies]({plot_name})"]
    return "\n".join(out) + "\n"


def plot(result: FitResult, path: str | Path, *, force: bool = False) -> Path:
    """Measured (dots), initial (faint) and fitted (crosses) frequencies over the postures,
    one colour per mode rank and condition; returns the file written (PNG)."""
    from ..figures import check_plot, new_figure, write_plot

    check_plot(path, force=force)
    labels: list[str] = []
    x = np.empty(len(result.points))
    for i in range(len(result.points)):
        label = _posture_label(result, i)
        if label not in labels:
            labels.append(label)
        x[i] = labels.index(label)
    fig, axes = new_figure(2, 1, (max(6.0, 1.1 * len(labels) + 3.0), 6.4))
    ax, low = axes[0, 0], axes[1, 0]
    kinds = sorted({(p.condition, r) for p, r in zip(result.points, result.ranks, strict=True)})
    for c, (condition, rank) in enumerate(kinds):
        idx = [i for i, (p, r) in enumerate(zip(result.points, result.ranks, strict=True))
               if (p.condition, r) == (condition, rank)]
        color = f"C{c % 10}"
        ax.plot(x[idx], [result.points[i].f_hz for i in idx], "o", color=color,
                label=f"mode {rank} ({condition}) measured")
        ax.plot(x[idx], result.fitted_hz[idx], "x", color=color, markersize=9)
        ax.plot(x[idx], result.initial_hz[idx], "_", color=color, alpha=0.5, markersize=12)
        measured = np.array([result.points[i].f_hz for i in idx])
        low.plot(x[idx], 100 * (result.fitted_hz[idx] - measured) / measured, "x",
                 color=color)
        low.plot(x[idx], 100 * (result.initial_hz[idx] - measured) / measured, "_",
                 color=color, alpha=0.5, markersize=12)
    low.set_xticks(range(len(labels)))
    low.set_xticklabels([lab.replace(", ", "\n") for lab in labels], fontsize=7)
    low.set_ylabel("model - measured [%]")
    low.axhline(0.0, color="k", linewidth=0.6)
    low.grid(True, alpha=0.3)
    ax.set_ylabel("natural frequency [Hz]")
    ax.set_yscale("log")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, loc="best")
    ax.set_title("measured (o), fitted (x) and initial (-) frequencies; rms residual "
                 f"{100 * result.residual_rms:.2f} %", fontsize=9)
    return write_plot(path, fig, force=force)


def series_header_lines(result: SeriesFitResult) -> list[str]:
    """The comment lines the fitted experiments file starts with (without ``#``)."""
    lines = [f"modelgen fit: {', '.join(result.keys)} of experiment {result.experiment} fitted "
             f"to a recorded run ({len(result.data.t)} samples), output error rms "
             f"{result.residual_rms:.4f} of each channel's spread",
             f"  data {Path(result.data.source).name} sha256 {result.data.sha256}"]
    for k in result.keys:
        lines.append(f"  {k} = {result.estimates[k]:.6g} +- {result.standard_errors[k]:.3g} "
                     f"(was {result.initial[k]:.6g})")
    return lines


def series_report_text(result: SeriesFitResult, plot_name: str | None = None) -> str:
    """``fit.md`` of a time-series fit."""
    out = ["# Fit of the plant's parameters to a recorded run", "",
           f"- data {Path(result.data.source).name} sha256 {result.data.sha256}",
           f"- experiment {result.experiment} of {Path(result.experiments_source).name}; "
           f"the recorded commands replayed through its plant; {result.evaluations} replays "
           f"in {result.seconds:.1f} s",
           f"- output error rms {result.residual_rms:.4f} of each channel's spread (channels: "
           f"{', '.join(result.data.channels)})", "",
           "| key | initial | fitted | ± σ | σ / fitted |", "|---|---:|---:|---:|---:|"]
    for k in result.keys:
        est, se = result.estimates[k], result.standard_errors[k]
        out.append(f"| `{k}` | {result.initial[k]:.6g} | {est:.6g} | {se:.3g} | "
                   f"{100 * se / abs(est):.2f} % |")
    out += ["", "Correlations of the estimates:", "",
            "| | " + " | ".join(f"`{k}`" for k in result.keys) + " |",
            "|---|" + "---:|" * len(result.keys)]
    for i, k in enumerate(result.keys):
        out.append(f"| `{k}` | " + " | ".join(f"{result.correlation[i, j]:+.3f}"
                                              for j in range(len(result.keys))) + " |")
    out += ["", "| channel | rms error before | rms error after | spread |", "|---|---:|---:|---:|"]
    for name, measured in result.data.channels.items():
        before = np.sqrt(np.mean((result.initial_outputs[name] - measured) ** 2))
        after = np.sqrt(np.mean((result.fitted_outputs[name] - measured) ** 2))
        out.append(f"| {name} | {before:.4g} | {after:.4g} | {np.std(measured):.4g} |")
    if plot_name is not None:
        out += ["", f"![measured and replayed channels]({plot_name})"]
    return "\n".join(out) + "\n"


def series_plot(result: SeriesFitResult, path: str | Path, *, force: bool = False) -> Path:
    """Each measured channel over time with the replays before (faint) and after the fit."""
    from ..figures import check_plot, new_figure, write_plot

    check_plot(path, force=force)
    names = list(result.data.channels)
    fig, axes = new_figure(len(names), 1, (7.5, 1.8 * len(names) + 0.8))
    t = result.data.t
    for ax, name in zip(axes[:, 0], names, strict=True):
        ax.plot(t, result.data.channels[name], ".", color="k", markersize=2, label="measured")
        ax.plot(t, result.initial_outputs[name], "-", color="C0", alpha=0.4, label="initial")
        ax.plot(t, result.fitted_outputs[name], "-", color="C3", label="fitted")
        ax.set_ylabel(name, fontsize=8)
        ax.grid(True, alpha=0.3)
    axes[0, 0].legend(fontsize=7, loc="best")
    axes[-1, 0].set_xlabel("time [s]")
    axes[0, 0].set_title(f"{', '.join(result.keys)}: recorded run and replays", fontsize=9)
    return write_plot(path, fig, force=force)


__all__ = ["header_lines", "plot", "report_text", "series_header_lines", "series_plot",
           "series_report_text"]
