"""The data of an experiment: the reference profiles, the initial posture and the experiment
itself (what :mod:`modelgen.sim.experiment_file` reads from an experiments file)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ExperimentError
from ..model.numeric import Model
from .drive import Drive, DriveKind
from .merit import MeritWindows
from .sensed_options import SensedOptions
from .wall import Wall

#: Gain names an experiment may override (the paper's Eq. 22 and Eq. 19 names).
GAIN_NAMES = frozenset({"K_tp", "K_ti", "K_fp", "K_fi", "K_v", "K_p"})
#: Characters an experiment name may use (it names output files, e.g. ``z-suppressed.csv``).
#: Times closer than this [s] count as equal when a profile changes (sample-grid rounding).
TIME_TOLERANCE = 1e-9
#: The most controller periods an experiment may span (settle and duration together).
MAX_PERIODS = 1_000_000
#: The most output points per controller period.
MAX_OUTPUT_SUBSTEPS = 1000
#: The most output points of one run (settle and duration, every substep): each holds the
#: coordinates and their rates, so a million points of a 43-coordinate arm are 0.7 GB.
MAX_OUTPUT_POINTS = 1_000_000
#: The narrowest and widest friction band accepted [m/s]: below 1 um/s the band's linear
#: damping mu f_n / band (1e5 N s/m at 10 N) only makes the integration fail.
MIN_FRICTION_BAND, MAX_FRICTION_BAND = 1e-6, 10.0
#: The largest velocity-servo gain Lambda accepted [N m s/rad] (the Panda's are 1.6e3; a
#: servo of 1e6 is ideal for any arm modelgen describes: use ``type: ideal`` beyond).
MAX_SERVO_GAIN = 1e6
#: The most RMS windows of one experiment.
MAX_WINDOWS = 8
#: A wall given in an experiments file must match the task's plane to this [-, m].
PLANE_TOLERANCE = 1e-9
#: The stiffest wall accepted [N/m] (steel on steel is about 1e8-1e9; stiffer only makes the
#: integration take forever).
MAX_STIFFNESS = 1e10
#: The largest Coulomb friction coefficient accepted [-].
MAX_FRICTION = 10.0


# ---- reference profiles -----------------------------------------------------------------------


@dataclass(frozen=True)
class Change:
    """From ``time`` [s] the value moves linearly to ``value`` over ``ramp`` [s] (0: a step)."""

    time: float
    value: tuple[float, ...]
    ramp: float = 0.0


@dataclass(frozen=True)
class Profile:
    """A piecewise-linear signal: ``initial`` until the first change, then the ``changes`` in
    order (steps or ramps). Values are tuples (length 1 for a scalar)."""

    initial: tuple[float, ...]
    changes: tuple[Change, ...] = ()

    def __post_init__(self) -> None:
        end = -math.inf
        for c in self.changes:
            if len(c.value) != len(self.initial):
                raise ValueError("every change must have the size of the initial value")
            if c.ramp < 0 or c.time < end - 1e-12:
                raise ValueError("changes must be in time order, ramps must not overlap")
            end = c.time + c.ramp

    def value(self, t: float) -> np.ndarray:
        """The signal at time ``t`` [s], shape (len(initial),). A change applies from
        ``t >= time - 1e-9`` (robust to rounding of the sample grid)."""
        current = np.asarray(self.initial, dtype=float)
        for c in self.changes:
            if t < c.time - TIME_TOLERANCE:
                break
            target = np.asarray(c.value, dtype=float)
            if c.ramp > 0 and t < c.time + c.ramp:
                return current + (target - current) * max(t - c.time, 0.0) / c.ramp
            current = target
        return current


@dataclass(frozen=True)
class Reference:
    """Desired contact force f_d(t) [N] and end-effector position p_d(t) = origin + offset(t)
    [m]. ``origin`` None means the end-effector position at the beginning of the simulation:
    bind it with :meth:`resolve`."""

    force: Profile = field(default_factory=lambda: Profile((0.0,)))
    position: Profile = field(default_factory=lambda: Profile((0.0, 0.0, 0.0)))
    origin: tuple[float, float, float] | None = None

    def resolve(self, p_start: Any) -> ResolvedReference:
        """The reference with its origin fixed; ``p_start`` (3,) [m] is used when ``origin`` is
        the start position."""
        origin = self.origin if self.origin is not None else tuple(
            float(x) for x in np.asarray(p_start, dtype=float).reshape(3))
        return ResolvedReference(self, origin)  # type: ignore[arg-type]


@dataclass(frozen=True)
class ResolvedReference:
    """A :class:`Reference` with a fixed origin (a
    :class:`modelgen.sim.simulate.ReferenceProfile`)."""

    reference: Reference
    origin: tuple[float, float, float]

    def p_d(self, t: float) -> np.ndarray:
        """p_d(t), shape (3,) [m]."""
        return np.asarray(self.origin) + self.reference.position.value(t)

    def f_d(self, t: float) -> float:
        """f_d(t) [N]."""
        return float(self.reference.force.value(t)[0])


# ---- experiments ------------------------------------------------------------------------------


@dataclass(frozen=True)
class InitialPosture:
    """The posture at the start of a run (at rest).

    ``joints``: (name, angle [rad]) pairs; ``deflections``: ``None`` for the static values under
    gravity, else (name, value) pairs; ``touch``: correct the joints by the least-norm change
    that puts the end-effector on the wall with zero force.
    """

    joints: tuple[tuple[str, float], ...]
    deflections: tuple[tuple[str, float], ...] | None = None
    touch: bool = True
    #: Whether the joints were given in degrees (``joints_deg``: no prismatic joint then).
    in_degrees: bool = False


@dataclass(frozen=True)
class Experiment:
    """One closed-loop experiment (adam-reference.md §6).

    ``duration`` [s] after the start event t = 0, ``settle`` [s] before it, ``period`` [s] the
    controller's sample period, ``output_substeps`` the finer output per sample, ``gains`` the
    controller gain overrides (name, then a number, a tuple of numbers, or for ``K_v``/``K_p``
    a tuple of (deflection, gain) pairs), ``arm_path`` the arm file named in the experiments
    file (resolved), ``source`` that file, ``merit`` the windows of the figures of merit as
    given (:attr:`merit_windows` resolves them for the duration), ``sensing_delay`` the
    samples by which what the controller senses lags the plant (the full-state loop's),
    ``sensors`` the sensors and estimator the controller steps on (None: the plant's state,
    the full-state loop).
    """

    name: str
    description: str
    duration: float
    period: float
    settle: float
    output_substeps: int
    wall: Wall
    drive: Drive
    initial: InitialPosture
    reference: Reference
    gains: tuple[tuple[str, float | tuple[float, ...]], ...] = ()
    arm_path: Path | None = None
    source: str | None = None
    merit: MeritWindows = field(default_factory=MeritWindows)
    #: The samples by which the controller's readings lag the plant (0: none).
    sensing_delay: int = 0
    sensors: SensedOptions | None = None

    @property
    def gain_overrides(self) -> dict[str, Any]:
        """The controller gain overrides as a dict (``K_v``/``K_p`` given by deflection name
        as a dict, as the arm file's ``controller:`` takes them)."""
        out: dict[str, Any] = {}
        for key, value in self.gains:
            named = isinstance(value, tuple) and value and isinstance(value[0], tuple)
            out[key] = dict(value) if named else value  # type: ignore[arg-type]
        return out

    @property
    def merit_windows(self) -> MeritWindows:
        """The windows of the figures of merit, resolved for :attr:`duration`."""
        return self.merit.resolve(self.duration)

    def merit_arguments(self) -> dict[str, Any]:
        """Keyword arguments of :func:`~modelgen.sim.merit.figures_of_merit` for this
        experiment's run."""
        return self.merit.arguments(self.duration)

    def resolved_gains(self, free: Sequence[str]) -> dict[str, Any]:
        """The gain overrides for a law whose free deflections are ``free`` (in order):
        ``K_v``/``K_p`` by deflection name become one gain per free deflection (a free
        deflection not named: 0, as in the arm file). Call it once the decomposition is known,
        before emitting anything: raises :class:`ExperimentError` naming
        ``experiments.<name>.controller.<key>`` for a gain the law does not have (``K_v`` or
        ``K_p`` when no deflection is free), a name that is not a free deflection or a list
        of the wrong length."""
        from ..model.reader import did_you_mean

        where = f"experiments.{self.name}.controller"
        out = self.gain_overrides
        for key in ("K_v", "K_p"):
            if key not in out:
                continue
            value = out[key]
            if not free:
                raise ExperimentError(
                    f"the control law has no {key}: the decomposition leaves no deflection "
                    f"free ({key} acts on the free subsystem's deflections only); remove the "
                    "override", source=self.source, field=f"{where}.{key}")
            if isinstance(value, dict):
                for name in value:
                    if name not in free:
                        raise ExperimentError(
                            f"{name!r} is not a free deflection of this decomposition"
                            f"{did_you_mean(name, free)}; free: {', '.join(free)}",
                            source=self.source, field=f"{where}.{key}.{name}")
                out[key] = tuple(float(value.get(name, 0.0)) for name in free)
            elif isinstance(value, tuple) and len(value) != len(free):
                raise ExperimentError(f"must have {len(free)} entries, one per free deflection "
                                      f"({', '.join(free)}), got {len(value)}",
                                      source=self.source, field=f"{where}.{key}")
        return out

    def check(self, model: Model) -> None:
        """Check the names against ``model`` (joints, deflections, drive gains); raises
        :class:`ExperimentError`."""
        self.check_names(model.arm.name, model.joint_names, model.deflection_names)

    def check_names(self, arm: str, joints: Sequence[str], deflections: Sequence[str]) -> None:
        """Check the joint and deflection names (the initial posture, the initial deflections,
        the servo gains) against those of the arm ``arm``, e.g. from its file before anything
        is derived: each once, a misspelt one with "did you mean"; raises
        :class:`ExperimentError` naming the field."""
        where = f"experiments.{self.name}"
        self._names([n for n, _ in self.initial.joints], joints, f"{where}.initial.joints",
                     f"must give every joint of {arm} once", "joint")
        if self.initial.deflections is not None:
            self._names([n for n, _ in self.initial.deflections], deflections,
                        f"{where}.initial.deflections",
                        f"must give every deflection of {arm} once", "deflection")
        if self.drive.kind is DriveKind.VELOCITY_SERVO:
            self._names([n for n, _ in self.drive.gains], joints, f"{where}.drive.gains",
                        f"must give a gain for every joint of {arm}", "joint")

    def _names(self, given: Sequence[str], names: Sequence[str], path: str, rule: str,
               what: str) -> None:
        from ..model.reader import did_you_mean

        for name in given:
            if name not in names:
                raise ExperimentError(f"{name!r} is not a {what} of the arm"
                                      f"{did_you_mean(name, names)}; {rule}: "
                                      f"{', '.join(names)}", source=self.source,
                                      field=f"{path}.{name}")
        if sorted(given) != sorted(names):
            raise ExperimentError(f"{rule}: {', '.join(names)} (got {', '.join(given)})",
                                  source=self.source, field=path)


__all__ = [
    "GAIN_NAMES", "MAX_FRICTION", "MAX_FRICTION_BAND", "MAX_OUTPUT_POINTS", "MAX_SERVO_GAIN",
    "MAX_WINDOWS", "MIN_FRICTION_BAND", "MAX_OUTPUT_SUBSTEPS", "MAX_PERIODS", "MAX_STIFFNESS",
    "PLANE_TOLERANCE", "TIME_TOLERANCE", "Change", "Experiment", "InitialPosture", "Profile",
    "Reference", "ResolvedReference",
]
