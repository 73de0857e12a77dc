"""The summary and the notes of :func:`modelgen.sim.reproduce.reproduce`'s report: one line per
experiment with its verdict, settled force and deflections, and the report's notes (the arm,
the controller, the settled forces against the static equilibrium, the integration and the
convergence)."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path

from ..pipeline import Pipeline
from .merit import FiguresOfMerit, display_unit
from .plant_library import DEFAULT_ATOL, DEFAULT_RTOL
from .settled_force import SettledForce
from .simulate import SimulationResult
from .verdict import Verdict


def summary_table(figures: Mapping[str, FiguresOfMerit],
                  settled: Mapping[str, SettledForce],
                  verdicts: Mapping[str, Verdict] | None = None, *,
                  shown: Sequence[str] | None = None) -> str:
    """One line per experiment, its verdict first (when ``verdicts`` has it): settled force
    (simulated, static), the RMS of the deflections of ``shown`` (default all) over the second
    RMS window (mm, rotations mrad) and their decay times; then, for each run that is not
    stable, its verdict's reason on a line of its own."""
    verdicts = verdicts or {}
    first = next(iter(figures.values())).deflections if figures else ()
    defl = [d for d in first if shown is None or d.name in shown]
    width = max([len("verdict")] + [len(v.status) for v in verdicts.values()])
    lead = f"{'verdict':<{width}}  " if verdicts else ""
    column = max([14] + [len(name) + 1 for name in figures])
    head = (f"{lead}{'experiment':<{column}}{'f_n [N]':>9}{'static':>9}{'err':>9}  "
            + "  ".join(f"{d.name + ' rms':>12}" for d in defl)
            + "  " + "  ".join(f"{d.name + ' t10':>8}" for d in defl))
    lines = [head, "-" * len(head)]
    notes = []
    for name, f in figures.items():
        s = settled[name]
        by_name = {d.name: d for d in f.deflections}
        rms, decay = [], []
        for d0 in defl:
            d = by_name.get(d0.name)
            if d is None or len(d.rms) < 2:
                rms.append(f"{'-':>12}")
            else:
                rms.append(f"{1e3 * d.rms[1]:>8.3f}{display_unit(d.unit):<4}")
            decay.append(f"{'-':>8}" if d is None else f"{'never':>8}"
                         if math.isinf(d.decay_time) else f"{d.decay_time:>7.2f}s")
        verdict = verdicts.get(name)
        cell = f"{verdict.status:<{width}}  " if verdict is not None else \
            (" " * (width + 2) if verdicts else "")
        lines.append(f"{cell}{name:<{column}}{s.simulated:>9.3f}{s.static:>9.3f}"
                     f"{100 * s.relative_error:>8.2f}%  " + "  ".join(rms) + "  "
                     + "  ".join(decay))
        if verdict is not None and not verdict.stable:
            notes.append(f"{name}: {verdict.line()}")
    if figures:
        def span(w: tuple[float, float]) -> str:
            return f"{w[0]:g}-{w[1]:g} s"

        second = {n: span(f.windows[min(1, len(f.windows) - 1)]) for n, f in figures.items()}
        rms = (next(iter(second.values())) if len(set(second.values())) == 1
               else ", ".join(f"{n} {w}" for n, w in second.items()))
        lines.append(f"(rms over {rms}; settled over "
                     + ", ".join(f"{n} {span(f.settled_window)}" for n, f in figures.items())
                     + ")")
    hidden = len(first) - len(defl)
    if hidden:
        lines.append(f"({hidden} further coordinates left out: --all-coordinates shows them)")
    return "\n".join(lines + notes)


def report_notes(pipe: Pipeline, names: tuple[str, ...],
                 results: Mapping[str, SimulationResult], settled: Mapping[str, SettledForce],
                 difference: float | None, controller: str,
                 convergence: Mapping[str, tuple[float, str]], suppression: list[str]) -> str:
    source = Path(pipe.arm.source or pipe.arm.name)
    try:
        source = source.resolve().relative_to(Path.cwd().resolve())
    except ValueError:
        pass
    lines = [f"Arm `{source}`; constraint `phi = {pipe.constraint.canonical}`; "
             f"controller in the loop: emitted {controller}."
             if controller != "reference" else
             f"Arm `{source}`; controller in the loop: the reference implementation.",
             ""]
    if difference is not None:
        lines.append(f"Emitted C and Python agree on 200 random inputs to {difference:.1e} "
                     "(relative).")
        lines.append("")
    lines.append("Settled contact force against the static equilibrium:")
    lines.append("")
    lines.append("| experiment | simulated [N] | static [N] | difference | static from |")
    lines.append("|---|---|---|---|---|")
    for name in names:
        s = settled[name]
        lines.append(f"| {name} | {s.simulated:.4f} | {s.static:.4f} | "
                     f"{100 * s.relative_error:.2f} % | {s.how} |")
    lines.append("")
    if suppression:
        lines += ["Vibration suppression: " + " ".join(suppression), ""]
    compiled = {bool(r.info.get("plant_compiled")) for r in results.values()}
    method = {frozenset({True}): "Radau IIA compiled to C",
              frozenset({False}): "CVODES, interpreted"}.get(frozenset(compiled),
                                                           "Radau IIA compiled to C, and CVODES")
    lines.append(f"Integration: {method}, relative tolerance {DEFAULT_RTOL:g}, absolute "
                 f"{DEFAULT_ATOL:g}.")
    lines.append("")
    if convergence:
        lines.append("Halving both tolerances "
                     "changes the figures of merit by at most "
                     + ", ".join(f"{100 * c:.2g} % ({n}, {k})"
                                 for n, (c, k) in convergence.items()) + ".")
        lines.append("")
    short = [n for n in names if not settled[n].how.startswith("f_d")]
    if short:
        lines.append(
            f"In {_and(short)} the law runs with a velocity servo of finite gain and no force "
            "integral (K_fi = 0), so it settles below f_d: at rest the servo torque Lambda "
            "theta_dot_com must balance gravity and the contact force, so a force error "
            "remains. Set `K_fi` in the arm file's controller section (or the experiment's "
            "`controller:`) to remove it.")
    return "\n".join(lines)


def _and(names: Sequence[str]) -> str:
    """``a``, ``a and b``, ``a, b and c``."""
    return names[0] if len(names) == 1 else ", ".join(names[:-1]) + " and " + names[-1]


__all__ = ["report_notes", "summary_table"]
