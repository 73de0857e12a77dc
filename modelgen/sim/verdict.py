"""The verdict of a closed-loop run: one classifier for ``simulate``, ``reproduce`` and ``sweep``.

:func:`classify` looks at a finished run (its finest output grid, t = 0 the start event) and
its figures of merit (:mod:`modelgen.sim.merit`) and returns a :class:`Verdict`. Statuses, the
first that applies:

* ``failed``: the run could not be set up (decided by the caller, e.g. a sweep's case);
* ``integrator failure``: the plant's integrator gave up
  (:class:`~modelgen.errors.SimulationError`; decided by the caller);
* ``diverged``: a state or the contact force is not finite;
* ``contact lost``: the contact force is zero at some output instant after it first pushed at
  or after the start (a run that never pushes after the start, while a force is asked for,
  has lost contact too); the reason says when (the first instant) and for how long (the time
  off the wall after the start, in seconds and as a share). Off the wall more than
  :data:`CONTACT_LOST_MAJOR` of the time this is the verdict even when a deflection also
  grows (the arm then bounces on the wall); below it a growing deflection wins;
* ``diverged``: a deflection grows: its RMS about the settled value over the last window is
  above :data:`SETTLED_FLOOR` and above its RMS over every earlier window;
* ``large deflection``: a deflection leaves the elastic model's small-deflection range
  (:func:`deflection_bounds`): a displacement above :data:`DISPLACEMENT_BOUND` of its link's
  elastic length, a rotation (twist, beam-node rotation) above :data:`ROTATION_BOUND` rad.
  The lumped and beam fields are linear in the deflections; beyond this their figures are
  not the arm's. The reason names the coordinate, its largest value and the bound;
* ``not settled``: still moving at the end: a deflection's RMS over the last window is above
  :data:`SETTLED_FLOOR` and at least :data:`SETTLED_RATIO` of its RMS over the second window
  (a decaying response falls by far more; ADAM's paper runs fall by 7x or more);
* ``stable``.

Whatever the verdict, its reason lists the other findings too (``; `` separated).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

#: A deflection whose RMS over the last window is at least this fraction of its RMS over the
#: second window (and above the floor) has not settled.
SETTLED_RATIO = 0.5
#: Below this RMS [m or rad] over the last window a deflection counts as settled.
SETTLED_FLOOR = 1e-5
#: Off the wall more than this fraction of the time after the start, a run has lost contact
#: whatever else it does.
CONTACT_LOST_MAJOR = 0.05
#: The small-deflection range: a displacement at most this fraction of the link's elastic
#: length [-], a rotation at most this many radians.
DISPLACEMENT_BOUND = 0.10
ROTATION_BOUND = 0.1

STABLE = "stable"
NOT_SETTLED = "not settled"
CONTACT_LOST = "contact lost"
DIVERGED = "diverged"
LARGE_DEFLECTION = "large deflection"
INTEGRATOR_FAILURE = "integrator failure"
FAILED = "failed"
#: Every verdict, the stable one first.
STATUSES = (STABLE, NOT_SETTLED, CONTACT_LOST, DIVERGED, LARGE_DEFLECTION, INTEGRATOR_FAILURE,
            FAILED)


@dataclass(frozen=True)
class DeflectionBound:
    """The small-deflection bound of one coordinate: ``limit`` in ``unit`` (m or rad) and what
    it is (e.g. "10 % of link5's elastic length 0.394 m")."""

    name: str
    limit: float
    unit: str
    what: str


def deflection_bounds(arm: Any) -> dict[str, DeflectionBound]:
    """The bound of every deflection of ``arm`` (a :class:`~modelgen.model.arm.Arm`): a
    displacement :data:`DISPLACEMENT_BOUND` of its link's elastic length [m], a rotation
    :data:`ROTATION_BOUND` [rad]."""
    out: dict[str, DeflectionBound] = {}
    for link in arm.elastic_links:
        for name, unit in zip(link.deflections, link.coordinate_units, strict=True):
            if unit == "m":
                limit = DISPLACEMENT_BOUND * link.elastic_length
                what = (f"{100 * DISPLACEMENT_BOUND:g} % of {link.name}'s elastic length "
                        f"{link.elastic_length:g} m")
            else:
                limit, what = ROTATION_BOUND, f"{ROTATION_BOUND:g} rad"
            out[name] = DeflectionBound(name, limit, unit, what)
    return out


@dataclass(frozen=True)
class Verdict:
    """What became of a run: ``status`` (one of :data:`STATUSES`), the ``reason`` (empty when
    stable), the share of the time after the start spent off the wall, the first instant off
    it [s] (None if never) and the time off it [s]."""

    status: str
    reason: str = ""
    contact_lost_fraction: float = 0.0
    contact_lost_at: float | None = None
    contact_lost_seconds: float = 0.0

    @property
    def stable(self) -> bool:
        return self.status == STABLE

    def line(self) -> str:
        """``stable``, or ``<status>: <reason>``."""
        return f"{self.status}: {self.reason}" if self.reason else self.status


def failure(status: str, reason: str) -> Verdict:
    """The verdict of a run that did not finish (``failed`` or ``integrator failure``)."""
    return Verdict(status, " ".join(str(reason).split()) or status, 1.0)


def _contact(t: np.ndarray, f_n: np.ndarray, asked: bool) -> tuple[str, float, float | None,
                                                                    float]:
    """(what, fraction off the wall, first instant off it, seconds off it) after the start."""
    after_start = t >= -1e-12
    touching = np.flatnonzero(after_start & (f_n > 0.0))
    if not touching.size:
        if not asked:
            return "", 0.0, None, 0.0
        span = float(t[-1] - max(float(t[0]), 0.0))
        return "no contact force after the start", 1.0, 0.0, span
    tt, ff = t[touching[0]:], f_n[touching[0]:]
    off = ff <= 0.0
    if not np.any(off):
        return "", 0.0, None, 0.0
    dt = np.diff(tt, append=tt[-1])
    seconds = float(np.sum(dt[off]))
    span = float(t[-1] - max(float(t[0]), 0.0))
    fraction = float(np.mean(off))
    first = float(tt[np.argmax(off)])
    return (f"off the wall from t = {first:.3f} s, {seconds:.3g} s in all "
            f"({100 * fraction:.3g} % of the time after the start)"
            if span > 0 else "off the wall"), fraction, first, seconds


def _unit(d: Any) -> tuple[float, str]:
    """The display scale and unit of a deflection's figures: mm for metres, mrad for rad."""
    return (1e3, "mrad") if getattr(d, "unit", "m") == "rad" else (1e3, "mm")


def classify(result: Any, figures: Any, *,
             bounds: Mapping[str, DeflectionBound] | None = None) -> Verdict:
    """The verdict of a finished run (the module docstring's rules): ``result`` a
    :class:`~modelgen.sim.simulate.SimulationResult`, ``figures`` its
    :class:`~modelgen.sim.merit.FiguresOfMerit`, ``bounds`` the small-deflection bounds by
    coordinate (:func:`deflection_bounds`; none checked without)."""
    t, q, f_n, _ = result.signals()
    if not (np.all(np.isfinite(q)) and np.all(np.isfinite(f_n))):
        bad = [name for k, name in enumerate(result.coordinates)
               if not np.all(np.isfinite(q[:, k]))]
        where = ", ".join(bad[:4]) if bad else "the contact force"
        first = int(np.argmax(~(np.all(np.isfinite(q), axis=1) & np.isfinite(f_n))))
        return Verdict(DIVERGED, f"{where} not finite from t = {float(t[first]):.3f} s", 1.0)
    asked = bool(np.any(np.asarray(result.f_d) > 0.0))
    contact, lost, first_off, seconds_off = _contact(t, f_n, asked)
    growth, moving = "", ""
    for d in figures.deflections:
        scale, unit = _unit(d)
        last = d.rms[-1]
        earlier = max(d.rms[:-1], default=0.0)
        if not growth and len(d.rms) > 1 and last > SETTLED_FLOOR and last > earlier:
            growth = (f"{d.name} grows: RMS {scale * last:.3g} {unit} over the last window, at "
                      f"most {scale * earlier:.3g} {unit} before")
        elif not moving and len(d.rms) > 2 and last > SETTLED_FLOOR \
                and last >= SETTLED_RATIO * d.rms[1]:
            moving = (f"{d.name} still moves at the end: RMS {scale * last:.3g} {unit} over the "
                      f"last window, {scale * d.rms[1]:.3g} {unit} over the second")
    large = _beyond(t, q, result, bounds or {})
    details = {CONTACT_LOST: contact, DIVERGED: growth, LARGE_DEFLECTION: large,
               NOT_SETTLED: moving}
    if contact and (lost > CONTACT_LOST_MAJOR or not growth):
        status = CONTACT_LOST
    else:
        status = next((s for s in (DIVERGED, LARGE_DEFLECTION, NOT_SETTLED) if details[s]),
                      STABLE)
    order = [status] + [s for s in details if s != status]
    reason = "; ".join(details[s] for s in order if details.get(s))
    return Verdict(status, reason, lost, first_off, seconds_off)


def _beyond(t: np.ndarray, q: np.ndarray, result: Any,
            bounds: Mapping[str, DeflectionBound]) -> str:
    """The coordinate furthest beyond its bound (relative), as a phrase; empty if none."""
    after = t >= -1e-12
    worst, text = 1.0, ""
    for name, bound in bounds.items():
        if name not in result.coordinates or bound.limit <= 0:
            continue
        peak = float(np.max(np.abs(q[after, result.index(name)]))) if np.any(after) else 0.0
        if peak / bound.limit > worst:
            worst = peak / bound.limit
            shown = (f"{1e3 * peak:.4g} mm" if bound.unit == "m" else f"{peak:.3g} rad")
            text = (f"{name} reaches {shown}, {worst:.3g}x the small-deflection bound "
                    f"({bound.what})")
    return text


__all__ = ["CONTACT_LOST", "CONTACT_LOST_MAJOR", "DISPLACEMENT_BOUND", "DIVERGED", "FAILED",
           "INTEGRATOR_FAILURE", "LARGE_DEFLECTION", "NOT_SETTLED", "ROTATION_BOUND",
           "SETTLED_FLOOR", "SETTLED_RATIO", "STABLE", "STATUSES", "DeflectionBound", "Verdict",
           "classify", "deflection_bounds", "failure"]
