"""What the report says of the runs with sensors in the loop (:mod:`modelgen.sim.sensed`):
for each comparison whose later runs hold a full-state run and runs fed by the sensors, the
suppression ratio of each (the RMS of a deflection over the window 0.5-1 s in the first run
over its RMS in this one) and the share of the full-state ratio a sensed run keeps; and the
sensors' noise the runs used."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from ..model.arm import Arm
from .merit import FiguresOfMerit


def sensed_statements(figures: Mapping[str, FiguresOfMerit], experiments: Mapping[str, Any],
                      groups: Sequence[Sequence[str]], arm: Arm,
                      shown: Sequence[str] | None = None, window: int = 1) -> list[str]:
    """One sentence per sensed run of ``groups`` (comparisons whose runs all ran), then one on
    the sensors' noise; empty when no group holds a sensed and a full-state run."""
    out: list[str] = []
    for group in groups:
        full = [n for n in group[1:] if experiments[n].sensors is None]
        sensed = [n for n in group[1:] if experiments[n].sensors is not None]
        if not full or not sensed:
            continue
        base, reference = figures[group[0]], figures[full[0]]
        w = min(window, len(base.windows) - 1)
        a, b = base.windows[w]
        for name in sensed:
            parts = []
            for d0, df, ds in zip(base.deflections, reference.deflections,
                                  figures[name].deflections, strict=True):
                if (shown is not None and d0.name not in shown) or d0.rms[w] <= base.floor:
                    continue
                ratio_f, ratio_s = d0.rms[w] / df.rms[w], d0.rms[w] / ds.rms[w]
                parts.append(f"{d0.name} {ratio_s:.3g}x against {ratio_f:.3g}x "
                             f"({100 * ratio_s / ratio_f:.0f} %)")
            if parts:
                opts = experiments[name].sensors
                out.append(f"{name} ({opts.estimator or arm.sensors.estimator} estimator) "
                           f"suppresses over {a:g}-{b:g} s: " + ", ".join(parts)
                           + f" of {full[0]}'s full-state ratio.")
    if out:
        out.append(noise_text(arm))
    return out


def noise_text(arm: Arm) -> str:
    """The sensors' noise as the description gives it, one sentence."""
    s = arm.sensors
    gauges = ", ".join(f"{g.name} {g.noise:g}" for g in s.strain_gauges)
    encoders = ", ".join(f"{e.joint} {e.counts_per_turn} counts/turn" if e.counts_per_turn
                         else f"{e.joint} {e.noise:g} rad" for e in s.encoders)
    force = (f"; the force sensor {s.force.noise:g} N through a {s.force.cutoff:g} Hz filter"
             if s.force else "")
    return (f"Sensor noise (standard deviations, times each run's noise scale): gauges "
            f"{gauges or 'none'} (strain); encoders {encoders or 'none'}{force}.")
