"""The readers of an experiments file's sections (see :mod:`modelgen.sim.experiment_file`):
the wall (its plane from the task's constraint, found when first needed), the drive, the
initial posture, the references, the gain overrides and the figures of merit's windows, each
checked with the one field reader (:class:`~modelgen.model.reader.FieldReader`)."""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ..analysis.constraint import Constraint
from ..model.arm import load_arm
from ..model.reader import MAX_NAME_LENGTH, FieldReader
from ..model.settings import AXES
from .drive import Drive, DriveKind
from .experiment_data import (
    GAIN_NAMES,
    MAX_FRICTION,
    MAX_FRICTION_BAND,
    MAX_SERVO_GAIN,
    MAX_STIFFNESS,
    MAX_WINDOWS,
    MIN_FRICTION_BAND,
    PLANE_TOLERANCE,
    Change,
    InitialPosture,
    Profile,
    Reference,
)
from .merit import MeritWindows
from .wall import Wall

#: The keys of a wall and of the figures of merit's section.
WALL_KEYS = {"normal", "offset", "stiffness", "friction", "friction_band"}
MERIT_KEYS = {"rms_windows", "settled_window", "decay_fraction"}


def wall_plane(constraint: Constraint) -> tuple[tuple[float, float, float], float]:
    """The plane of a planar, time-independent constraint as a wall's unit ``normal`` (3,) and
    ``offset`` [m] (``normal . p = offset``, the arm on the side ``normal . p < offset``, as
    phi < 0). Raises :class:`~modelgen.errors.ConstraintError` for any other constraint."""
    from ..errors import ConstraintError

    if constraint.is_rheonomous or not constraint.is_linear:
        raise ConstraintError(f"the task's constraint {constraint.expression!r} is not a fixed "
                              "plane (it is curved or moves with t); the simulated wall is a "
                              "plane: give a constraint such as 'y - 0.375'")
    grad = constraint.gradient(np.zeros(3))
    norm = float(np.linalg.norm(grad))
    normal = tuple(float(g) / norm for g in grad)
    return normal, -constraint.value(np.zeros(3)) / norm  # type: ignore[return-value]


class TaskPlane:
    """The task's wall plane for an experiments file, found when first needed: from the
    constraint given, else from the task section of the arm file the experiments file names."""

    def __init__(self, r: FieldReader, constraint: Constraint | None,
                 arm_path: Path | None):
        self.r, self.constraint, self.arm_path = r, constraint, arm_path
        self._looked = constraint is not None

    def get(self) -> Constraint | None:
        if not self._looked:
            self._looked = True
            if self.arm_path is not None:
                from ..errors import ModelgenError

                try:
                    arm = load_arm(self.arm_path)
                    self.constraint = Constraint.from_task(arm.task, arm.source)
                except ModelgenError as exc:
                    raise self.r.fail("arm", f"the wall's plane comes from the arm file's "
                                             f"task.constraint, which cannot be read: "
                                             f"{_without_content(exc, self.arm_path)}"
                                      ) from None
        return self.constraint


def _without_content(exc: Exception, path: Path) -> str:
    """Why the arm file ``path`` cannot be read, quoting nothing of what it holds (it may be
    any file: ``arm: /etc/passwd``): the field path and the problem up to its first quote,
    ", got" or line break."""
    field = getattr(exc, "field", None)
    problem = str(getattr(exc, "problem", "") or exc)
    problem = re.split(r"[\n'\"`]|, got |: got ", problem, maxsplit=1)[0].strip(" :;,(")
    if problem.count("(") > problem.count(")"):
        problem = problem.rsplit("(", 1)[0].strip()
    problem = problem[:200] or "not an arm description"
    return f"{path}: " + (f"{field}: " if field else "") + problem


def read_merit(r: FieldReader, value: Any, path: str, duration: float) -> MeritWindows:
    """The ``merit:`` section: ``rms_windows`` (a list of [start, end] [s]), ``settled_window``
    ([start, end] [s]) and ``decay_fraction`` (0 < f < 1), every window inside [0, duration]."""
    m = r.mapping(value, path, MERIT_KEYS, set())
    rms = None
    if "rms_windows" in m:
        given = m["rms_windows"]
        where = f"{path}.rms_windows"
        if not isinstance(given, list) or not 1 <= len(given) <= MAX_WINDOWS:
            raise r.fail(where, f"must be a list of 1 to {MAX_WINDOWS} windows [start, end] "
                                f"[s], got {given!r}"[:300])
        rms = tuple(_window(r, w, f"{where}[{i}]", duration) for i, w in enumerate(given))
    settled = (_window(r, m["settled_window"], f"{path}.settled_window", duration)
               if "settled_window" in m else None)
    fraction = (r.between(m["decay_fraction"], f"{path}.decay_fraction", 0.0, 1.0,
                          high_open=True) if "decay_fraction" in m else 0.1)
    return MeritWindows(rms, settled, fraction)


def _window(r: FieldReader, value: Any, path: str, duration: float) -> tuple[float, float]:
    """A window ``[start, end]`` [s] with 0 <= start < end <= duration."""
    if not isinstance(value, list) or len(value) != 2:
        raise r.fail(path, f"must be a window [start, end] in seconds after the start event, "
                           f"got {value!r}"[:300])
    a, b = (r.number(v, f"{path}[{i}]") for i, v in enumerate(value))
    if not 0.0 <= a < b <= duration + 1e-9:
        raise r.fail(path, f"[{a:g}, {b:g}] s is not inside the run: a window needs "
                           f"0 <= start < end <= the duration ({duration:g} s)")
    return (a, min(b, duration))


def read_wall(r: FieldReader, value: Any, path: str, task_plane: TaskPlane) -> Wall:
    w = r.mapping(value, path, WALL_KEYS, {"stiffness"})
    normal = r.unit_vector(w["normal"], f"{path}.normal") if "normal" in w else None
    offset = r.number(w["offset"], f"{path}.offset") if "offset" in w else None
    if (normal is None) != (offset is None):
        raise r.fail(f"{path}.{'offset' if offset is None else 'normal'}",
                     "missing: give 'normal' and 'offset' together, or neither (the wall is "
                     "then the task's constraint)")
    given = (normal, offset) if normal is not None and offset is not None else None
    constraint = task_plane.get()
    if constraint is None and given is None:
        raise r.fail(f"{path}.normal", "missing: give the wall's 'normal' and 'offset', or the "
                                       "arm file ('arm:') whose task.constraint is the wall")
    if constraint is not None:
        from ..errors import ConstraintError

        try:
            plane = wall_plane(constraint)
        except ConstraintError as exc:
            raise r.fail(path, str(exc)) from None
        if given is not None:
            _same_plane(r, path, given, plane, constraint)
    normal, offset = given if given is not None else plane
    return Wall(normal=normal, offset=offset,  # type: ignore[arg-type]
                stiffness=_at_most(r, r.number(w["stiffness"], f"{path}.stiffness",
                                               positive=True), MAX_STIFFNESS,
                                   f"{path}.stiffness", "N/m"),
                friction=_at_most(r, r.number(w.get("friction", 0.0), f"{path}.friction",
                                              non_negative=True), MAX_FRICTION,
                                  f"{path}.friction", "(Coulomb coefficient)"),
                friction_band=r.between(w.get("friction_band", 1e-3), f"{path}.friction_band",
                                        MIN_FRICTION_BAND, MAX_FRICTION_BAND, low_open=False,
                                        unit=" m/s (the friction's linear band)"))


def _at_most(r: FieldReader, value: float, limit: float, path: str, unit: str) -> float:
    if value > limit:
        raise r.fail(path, f"{value:g} is out of range: at most {limit:g} {unit}")
    return value


def _same_plane(r: FieldReader, path: str, given: tuple[Any, float],
                plane: tuple[Any, float], constraint: Constraint) -> None:
    """Refuse a wall whose plane or side differs from the task's constraint."""
    (n, d), (m, e) = given, plane
    same_normal = max(abs(a - b) for a, b in zip(n, m, strict=True)) <= PLANE_TOLERANCE
    if same_normal and abs(d - e) <= PLANE_TOLERANCE:
        return
    flipped = max(abs(a + b) for a, b in zip(n, m, strict=True)) <= PLANE_TOLERANCE \
        and abs(d + e) <= PLANE_TOLERANCE
    what = ("the same plane with the other side free (the arm lives on the side "
            "normal . p < offset)" if flipped else "a different plane")

    def fmt(normal: Any, offset: float) -> str:  # (+ 0.0: no "-0")
        return f"normal [{', '.join(f'{x + 0.0:.6g}' for x in normal)}], offset {offset:.6g}"

    expected = fmt(m, e)
    raise r.fail(f"{path}.{'offset' if same_normal else 'normal'}",
                 f"{fmt(n, d)} does not "
                 f"match the task's constraint {constraint.expression!r} ({expected}): it "
                 f"is {what}; leave 'normal' and 'offset' out to use the task's wall")


def read_drive(r: FieldReader, value: Any, path: str) -> Drive:
    d = r.mapping(value, path, {"type", "gains"}, {"type"})
    kinds = {k.value: k for k in DriveKind}
    kind = kinds.get(d["type"]) if isinstance(d["type"], str) else None
    if kind is None:
        raise r.fail(f"{path}.type", f"must be one of {', '.join(kinds)}, got {d['type']!r}")
    if kind is DriveKind.VELOCITY_SERVO:
        if "gains" not in d:
            raise r.fail(f"{path}.gains", "missing required field (Lambda per joint, "
                                          "N m s/rad)")
        gains = _named_numbers(r, d["gains"], f"{path}.gains", positive=True)
        for name, gain in gains:
            _at_most(r, gain, MAX_SERVO_GAIN, f"{path}.gains.{name}",
                     "N m s/rad (a stiffer servo is the ideal drive: type: ideal)")
        return Drive.velocity_servo(dict(gains))
    if "gains" in d:
        raise r.fail(f"{path}.gains", f"a drive of type {kind.value!r} takes no gains")
    return Drive.ideal() if kind is DriveKind.IDEAL else Drive.free()


def _named_numbers(r: FieldReader, value: Any, path: str, *, positive: bool = False,
                   non_negative: bool = False) -> tuple[tuple[str, float], ...]:
    if not isinstance(value, Mapping) or not value:
        raise r.fail(path, "must be a non-empty mapping from names to numbers")
    out = []
    for key, number in value.items():
        if not isinstance(key, str) or len(key) > MAX_NAME_LENGTH:
            raise r.fail(path, f"key {str(key)[:MAX_NAME_LENGTH]!r} must be a name")
        out.append((key, r.number(number, f"{path}.{key}", positive=positive,
                                  non_negative=non_negative)))
    return tuple(out)


def read_initial(r: FieldReader, value: Any, path: str) -> InitialPosture:
    d = r.mapping(value, path, {"joints", "joints_deg", "deflections", "contact"}, set())
    if ("joints" in d) == ("joints_deg" in d):
        raise r.fail(f"{path}.joints", "give 'joints' [rad] or 'joints_deg' [deg], one of them")
    if "joints" in d:
        joints = _named_numbers(r, d["joints"], f"{path}.joints")
    else:
        joints = tuple((k, math.radians(v)) for k, v in
                       _named_numbers(r, d["joints_deg"], f"{path}.joints_deg"))
    deflections = d.get("deflections", "static")
    if deflections == "static":
        defl = None
    elif isinstance(deflections, Mapping):
        defl = _named_numbers(r, deflections, f"{path}.deflections")
    else:
        raise r.fail(f"{path}.deflections", "must be 'static' or a mapping from deflection "
                                            f"names to values [m], got {deflections!r}")
    contact = d.get("contact", "touch")
    if contact not in ("touch", "none"):
        raise r.fail(f"{path}.contact", f"must be 'touch' or 'none', got {contact!r}")
    return InitialPosture(joints=joints, deflections=defl, touch=contact == "touch",
                          in_degrees="joints_deg" in d)


def read_reference(r: FieldReader, value: Any, path: str) -> Reference:
    d = r.mapping(value or {}, path, {"force", "position"}, set())
    force = _profile(r, d.get("force", {"initial": 0.0}), f"{path}.force", 1, "value")
    pos = r.mapping(d.get("position", {}) or {}, f"{path}.position",
                    {"origin", "initial", "changes"}, set())
    origin_value = pos.get("origin", "start")
    if origin_value == "start":
        origin = None
    else:
        origin = r.vector(origin_value, f"{path}.position.origin")
    position = _profile(r, {k: v for k, v in pos.items() if k != "origin"},
                        f"{path}.position", 3, "offset")
    return Reference(force=force, position=position, origin=origin)


def _profile(r: FieldReader, value: Any, path: str, size: int, key: str) -> Profile:
    d = r.mapping(value, path, {"initial", "changes"}, set())
    initial = _sized(r, d.get("initial", [0.0] * size if size > 1 else 0.0), f"{path}.initial",
                     size)
    changes_data = d.get("changes", []) or []
    if not isinstance(changes_data, list):
        raise r.fail(f"{path}.changes", "must be a list of {time, " + key + ", ramp}")
    changes = []
    end = -math.inf
    for i, item in enumerate(changes_data):
        cpath = f"{path}.changes[{i}]"
        c = r.mapping(item, cpath, {"time", key, "ramp"}, {"time", key})
        time = r.number(c["time"], f"{cpath}.time")
        ramp = r.number(c.get("ramp", 0.0), f"{cpath}.ramp", non_negative=True)
        if time < end:
            raise r.fail(f"{cpath}.time", f"must not be before the end of the previous change "
                                          f"({end} s)")
        end = time + ramp
        changes.append(Change(time, _sized(r, c[key], f"{cpath}.{key}", size), ramp))
    return Profile(initial, tuple(changes))


def _sized(r: FieldReader, value: Any, path: str, size: int) -> tuple[float, ...]:
    if size == 3:
        return r.vector(value, path)
    return (r.number(value, path),)


def read_gains(r: FieldReader, value: Any, path: str) -> tuple[tuple[str, Any], ...]:
    """Gain overrides: ``K_tp``/``K_ti`` a number or 3 (per axis), ``K_fp``/``K_fi`` a number,
    ``K_v``/``K_p`` a number, a list (one per free deflection) or gains by deflection name
    (``{dz3: 10}``: a tuple of (name, gain) pairs, the names checked against the law's free
    deflections once the decomposition is known); every gain >= 0."""
    g = r.mapping(value, path, GAIN_NAMES)
    out: list[tuple[str, Any]] = []
    for key, given in g.items():
        where = f"{path}.{key}"
        if key in ("K_tp", "K_ti") and not isinstance(given, (int, float)):
            values = r.per_name(given, where, AXES, what="axis", non_negative=True)
            out.append((key, tuple(values[a] for a in AXES)))
        elif key in ("K_v", "K_p") and isinstance(given, list):
            out.append((key, r.numbers(given, where, non_negative=True)))
        elif key in ("K_v", "K_p") and isinstance(given, Mapping):
            out.append((key, _named_numbers(r, given, where, non_negative=True)))
        else:
            out.append((key, r.number(given, where, non_negative=True)))
    return tuple(out)


__all__ = ["MERIT_KEYS", "WALL_KEYS", "TaskPlane", "read_drive", "read_gains", "read_initial",
           "read_merit", "read_reference", "read_wall", "wall_plane"]
