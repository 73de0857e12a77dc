"""The typed ``task:`` and ``controller:`` sections of an arm file, validated when it is loaded.

:func:`read_task` and :func:`read_controller` check every key (a typo gets "did you mean"),
every number (finite, in range), every joint and deflection name and every vector's length, so
that a mistake fails in :func:`modelgen.load_arm`, before any derivation. What depends on the
decomposition waits for it: the per-deflection gains ``K_v``/``K_p`` are checked against the
deflection names here and assigned to the free deflections by
:meth:`ControllerSettings.deflection_gains`; the limits the section leaves out are derived from
the arm when the control law is built (:func:`modelgen.control.gains.default_limits`).

Both settings are also read-only mappings of the keys the file gave (their validated values as
written), for code that looks a key up.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

from ..errors import ArmError, ConstraintError, FieldError
from .constraint_form import constraint_form
from .expression_text import plane_expression
from .reader import MAX_INTEGER, FieldReader, Vector3

#: The control laws: Eq. (17)-(18) and Eq. (16).
LAWS = ("simplified", "full")
#: The keys of ``task:``.
TASK_KEYS = frozenset({"constraint", "plane", "nominal_posture", "nominal_posture_deg",
                       "decomposition"})
#: The keys of ``task.decomposition``.
DECOMPOSITION_KEYS = frozenset({"range_deg", "samples", "threshold", "deflections", "seed"})
#: The keys of ``controller:``.
CONTROLLER_KEYS = frozenset({
    "period", "law", "K_tp", "K_ti", "K_fp", "K_fi", "K_v", "K_p", "Lambda", "theta_dot_limit",
    "integrator_limit", "theta_limit", "deflection_limit", "force_limit", "reach_limit",
    "singular_jacobian", "singular_coupling", "G_r", "K_sv"})
#: The entries of ``controller.integrator_limit``.
INTEGRATOR_KEYS = ("position", "force", "deflection")
#: The most configurations a decomposition samples (memory grows with samples x coordinates).
MAX_SAMPLES = 100_000
#: The widest sampled joint range around the nominal posture [deg].
MAX_RANGE_DEG = 180.0
AXES = ("x", "y", "z")


class TaskConstraintError(ArmError, ConstraintError):
    """A problem in an arm file's ``task:`` section (both an
    :class:`~modelgen.errors.ArmError` naming the field and a
    :class:`~modelgen.errors.ConstraintError`)."""


class _SectionView:
    """A validated section; ``given`` keeps the keys and values as the file gave them."""

    given: Mapping[str, Any]

    def to_dict(self) -> dict[str, Any]:
        """The typed settings as plain data (JSON-serialisable)."""
        data = asdict(self)  # type: ignore[call-overload]
        data.pop("given", None)
        return data


# ---- the task -------------------------------------------------------------------------------


@dataclass(frozen=True)
class Plane:
    """The plane ``normal . p = offset`` as the file gave it (``normal`` (3,), not normalised;
    ``offset`` [m] once the normal is normalised)."""

    normal: Vector3
    offset: float


@dataclass(frozen=True)
class DecompositionSettings:
    """``task.decomposition``: None where the file gives nothing (the library defaults apply).

    ``range_deg`` in (0, 180] [deg], ``samples`` 1 to :data:`MAX_SAMPLES`, ``threshold`` in
    (0, 1), ``deflections`` ``"static"`` or ``"zero"``, ``seed`` an integer >= 0."""

    range_deg: float | None = None
    samples: int | None = None
    threshold: float | None = None
    deflections: str | None = None
    seed: int | None = None

    @classmethod
    def checked(cls, *, range_deg: Any = None, samples: Any = None, threshold: Any = None,
                deflections: Any = None, seed: Any = None, source: str | None = None,
                path: str = "task.decomposition",
                error: type[FieldError] = TaskConstraintError) -> DecompositionSettings:
        """Check options given in Python (None: not given) with the bounds of the file
        format; raises ``error`` naming ``<path>.<option>``."""
        given = {k: v for k, v in (("range_deg", range_deg), ("samples", samples),
                                   ("threshold", threshold), ("deflections", deflections),
                                   ("seed", seed)) if v is not None}
        return _decomposition(FieldReader(source, error), given, path)


@dataclass(frozen=True)
class TaskSettings(_SectionView):
    """An arm file's ``task:`` section, validated.

    ``expression`` is the constraint phi as text (``constraint:``, or the plane's phi for
    ``plane:``), checked by the constraint parser; ``plane`` the plane when given so;
    ``nominal`` maps joint names to angles [rad] (joints not named: 0). The one class of task
    settings: ``arm.task`` and the ``settings`` of :func:`modelgen.decompose`;
    :meth:`modelgen.Constraint.from_task` builds its constraint."""

    expression: str | None = None
    plane: Plane | None = None
    nominal: Mapping[str, float] = field(default_factory=dict)
    decomposition: DecompositionSettings = field(default_factory=DecompositionSettings)
    source: str | None = field(default=None, compare=False)
    given: Mapping[str, Any] = field(default_factory=dict, repr=False, compare=False)

    @classmethod
    def from_arm(cls, arm: Any) -> TaskSettings:
        """The task settings of ``arm`` (an :class:`~modelgen.model.arm.Arm`, validated when
        it was loaded): ``arm.task`` itself."""
        return arm.task

    @classmethod
    def from_task(cls, task: Mapping[str, Any] | None, source: str | None = None,
                  joint_names: Sequence[str] | None = None) -> TaskSettings:
        """Read and validate a ``task:`` mapping (:func:`read_task`; joint names checked
        against ``joint_names`` when given). Raises :class:`TaskConstraintError`."""
        return read_task(task, source=source, joint_names=joint_names)

    @property
    def constraint_field(self) -> str | None:
        """The field the constraint came from (``task.plane``, ``task.constraint``), or None."""
        if self.plane is not None:
            return "task.plane"
        return "task.constraint" if self.expression is not None else None

    # the decomposition options, flat
    @property
    def range_deg(self) -> float | None:
        return self.decomposition.range_deg

    @property
    def samples(self) -> int | None:
        return self.decomposition.samples

    @property
    def threshold(self) -> float | None:
        return self.decomposition.threshold

    @property
    def deflections(self) -> str | None:
        return self.decomposition.deflections

    @property
    def seed(self) -> int | None:
        return self.decomposition.seed


def read_task(value: Any, *, source: str | None = None,
              joint_names: Sequence[str] | None = None,
              prismatic: Sequence[str] = ()) -> TaskSettings:
    """Validate a ``task:`` mapping (None: no task); joint names are checked against
    ``joint_names`` when given. Raises :class:`TaskConstraintError` naming ``task.<key>``."""
    r = FieldReader(source, TaskConstraintError)
    data = r.mapping({} if value is None else value, "task", TASK_KEYS)
    if "constraint" in data and "plane" in data:
        raise r.fail("task.plane", "give 'constraint' or 'plane', not both")
    expression, plane = None, None
    if "constraint" in data:
        expression = _expression(r, data["constraint"], "task.constraint")
    elif "plane" in data:
        p = r.mapping(data["plane"], "task.plane", {"normal", "offset"}, {"normal", "offset"})
        plane = Plane(r.vector(p["normal"], "task.plane.normal", nonzero=True),
                      r.number(p["offset"], "task.plane.offset"))
        expression = _expression(r, plane_expression(plane.normal, plane.offset), "task.plane")
    decomposition = DecompositionSettings()
    if "decomposition" in data:
        decomposition = _decomposition(r, data["decomposition"], "task.decomposition")
    return TaskSettings(expression=expression, plane=plane,
                        nominal=_nominal(r, data, joint_names, prismatic),
                        decomposition=decomposition,
                        source=source, given=data)


def _expression(r: FieldReader, text: Any, path: str) -> str:
    try:
        constraint_form(text)
    except ConstraintError as exc:
        raise r.fail(path, str(exc)) from None
    return text


def _nominal(r: FieldReader, data: Mapping, joint_names: Sequence[str] | None,
             prismatic: Sequence[str] = ()) -> dict[str, float]:
    nominal: dict[str, float] = {}
    for key, scale in (("nominal_posture", 1.0), ("nominal_posture_deg", None)):
        if key not in data:
            continue
        path = f"task.{key}"
        posture = data[key]
        if not isinstance(posture, Mapping):
            raise r.fail(path, "must be a mapping from joint name to angle")
        names = list(joint_names) if joint_names is not None else [str(k) for k in posture]
        for name in posture:
            if name in nominal:
                raise r.fail(f"{path}.{name}", "given in both 'nominal_posture' and "
                                               "'nominal_posture_deg'")
        angles = r.per_name(posture, path, names, what="joint", complete=False)
        for name in angles:
            if scale is None and name in prismatic:
                raise r.fail(f"{path}.{name}", f"{name} is a prismatic joint (m): give it in "
                                               "task.nominal_posture")
        for name, angle in angles.items():
            nominal[name] = angle * scale if scale is not None else math.radians(angle)
    return nominal


def _decomposition(r: FieldReader, value: Any, path: str) -> DecompositionSettings:
    d = r.mapping(value, path, DECOMPOSITION_KEYS)
    options: dict[str, Any] = {}
    if "range_deg" in d:
        number = r.number(d["range_deg"], f"{path}.range_deg")
        if not 0.0 < number <= MAX_RANGE_DEG:
            raise r.fail(f"{path}.range_deg", f"must be positive and at most "
                                              f"{MAX_RANGE_DEG:g} degrees, got {d['range_deg']}")
        options["range_deg"] = number
    if "threshold" in d:
        number = r.number(d["threshold"], f"{path}.threshold")
        if not 0.0 < number < 1.0:
            raise r.fail(f"{path}.threshold",
                         f"must be between 0 and 1 (exclusive), got {d['threshold']}")
        options["threshold"] = number
    if "samples" in d:
        options["samples"] = r.integer(d["samples"], f"{path}.samples", 1, MAX_SAMPLES)
    if "seed" in d:
        options["seed"] = r.integer(d["seed"], f"{path}.seed", 0, MAX_INTEGER)
    if "deflections" in d:
        if d["deflections"] not in ("zero", "static"):
            raise r.fail(f"{path}.deflections",
                         f"must be 'zero' or 'static', got {d['deflections']!r}")
        options["deflections"] = d["deflections"]
    return DecompositionSettings(**options)


# ---- the controller -------------------------------------------------------------------------

#: K_v or K_p as given: one gain for every free deflection, gains by deflection name (free
#: deflections not named: 0), or a list in the order of the free deflections.
DeflectionGains = float | Mapping[str, float] | tuple[float, ...]


@dataclass(frozen=True)
class ControllerSettings(_SectionView):
    """An arm file's ``controller:`` section, validated (units: see
    :class:`modelgen.control.Gains`).

    Per-joint vectors are resolved against ``joints`` (joint order); ``K_tp``/``K_ti`` are per
    Cartesian axis. The limits are as given (a per-name mapping may leave names out; None or
    empty: derived from the arm when the law is built). ``K_v``/``K_p`` are
    :data:`DeflectionGains`, assigned by :meth:`deflection_gains`."""

    period: float
    Lambda: tuple[float, ...]
    joints: tuple[str, ...]
    deflections: tuple[str, ...] = ()
    law: str = "simplified"
    K_tp: Vector3 = (0.0, 0.0, 0.0)
    K_ti: Vector3 = (0.0, 0.0, 0.0)
    K_fp: float = 0.0
    K_fi: float = 0.0
    K_v: DeflectionGains = 0.0
    K_p: DeflectionGains = 0.0
    theta_dot_limit: Mapping[str, float] = field(default_factory=dict)
    theta_limit: Mapping[str, float] = field(default_factory=dict)
    deflection_limit: Mapping[str, float] = field(default_factory=dict)
    integrator_limit: Mapping[str, float] = field(default_factory=dict)
    force_limit: float | None = None
    reach_limit: float | None = None
    singular_jacobian: float = 0.02
    singular_coupling: float = 0.01
    G_r: tuple[float, ...] | None = None
    K_sv: tuple[float, ...] | None = None
    other_field_deflections: tuple[str, ...] = ()
    source: str | None = field(default=None, compare=False)
    given: Mapping[str, Any] = field(default_factory=dict, repr=False, compare=False)

    def _not_free(self, name: str, free: Sequence[str]) -> str:
        """Why ``name`` (a deflection a gain or limit names) has no place here."""
        if name in self.other_field_deflections and name not in self.deflections:
            return (f"{name!r} is a coordinate of this arm in its other elastic field, not of "
                    f"this model (its deflections: {', '.join(self.deflections) or 'none'})")
        return (f"{name!r} is not a free deflection of this decomposition (free: "
                f"{', '.join(free) or 'none'})")

    def check_deflection_limit(self) -> None:
        """Raise :class:`~modelgen.errors.ArmError` naming ``controller.deflection_limit.
        <name>`` when the limit names a coordinate of the arm's other elastic field (accepted
        when the field was changed, refused where the law uses it)."""
        for name in self.deflection_limit:
            if name not in self.deflections:
                raise ArmError(self._not_free(name, self.deflections), source=self.source,
                               field=f"controller.deflection_limit.{name}")

    def deflection_gains(self, key: str, free: Sequence[str]) -> tuple[float, ...]:
        """``K_v`` or ``K_p`` (``key``) for the ``free`` deflections (in that order), once the
        decomposition is known. Raises :class:`~modelgen.errors.ArmError` naming
        ``controller.<key>`` when a gain is given for a deflection that is not free, or a list
        does not have one entry per free deflection."""
        value = getattr(self, key)
        path = f"controller.{key}"
        if isinstance(value, Mapping):
            for name in value:
                if name not in free:
                    raise ArmError(self._not_free(name, free), source=self.source,
                                   field=f"{path}.{name}")
            return tuple(float(value.get(name, 0.0)) for name in free)
        if isinstance(value, tuple):
            if len(value) != len(free):
                raise ArmError(f"must have {len(free)} entries, one per free deflection "
                               f"({', '.join(free) or 'none'}), got {len(value)}",
                               source=self.source, field=path)
            return value
        return tuple(float(value) for _ in free)

    def with_overrides(self, overrides: Mapping[str, Any] | None) -> ControllerSettings:
        """These settings with ``overrides`` (keys of ``controller:``, e.g. ``{"K_v": 32}``)
        on top, validated like the file (errors name ``controller.<key>``)."""
        if not overrides:
            return self
        return read_controller({**self.given, **overrides}, joints=self.joints,
                               deflections=self.deflections, source=self.source,
                               other_deflections=self.other_field_deflections)


def read_controller(value: Any, *, joints: Sequence[str], deflections: Sequence[str] = (),
                    source: str | None = None, error: type[FieldError] = ArmError,
                    other_deflections: Sequence[str] = ()) -> ControllerSettings:
    """Validate a ``controller:`` mapping against the arm's ``joints`` and ``deflections``
    (names). ``other_deflections`` are the coordinates the arm has in its other elastic field
    only (an arm put into another field, :func:`modelgen.model.fields.arm_with_field`):
    ``K_v``, ``K_p`` and ``deflection_limit`` may name them too, and they are refused where
    the control law uses them, not here (so that ``modes --field`` needs only the servo
    gains). Raises ``error`` naming ``controller.<key>``."""
    r = FieldReader(source, error)
    d = r.mapping(value, "controller", CONTROLLER_KEYS, {"period", "Lambda"})
    joints, deflections = tuple(joints), tuple(deflections)
    other = tuple(n for n in dict.fromkeys(other_deflections) if n not in deflections)
    known = deflections + other
    if ("G_r" in d) != ("K_sv" in d):
        raise r.fail(f"controller.{'K_sv' if 'G_r' in d else 'G_r'}",
                     "missing: G_r and K_sv go together (Eq. 12)")

    def per_joint(key: str, complete: bool = True) -> dict[str, float]:
        return r.per_name(d[key], f"controller.{key}", joints, what="joint", positive=True,
                          complete=complete)

    def number(key: str, default: float | None, positive: bool = True) -> float | None:
        if key not in d:
            return default
        return r.number(d[key], f"controller.{key}", positive=positive, non_negative=True)

    def optional(key: str, names: Sequence[str], what: str) -> dict[str, float]:
        if key not in d:
            return {}
        return r.per_name(d[key], f"controller.{key}", names, what=what, positive=True,
                          complete=False)

    def axes(key: str) -> Vector3:
        given = r.per_name(d.get(key, 0.0), f"controller.{key}", AXES, what="axis",
                           non_negative=True, complete=False)
        return tuple(given.get(a, 0.0) for a in AXES)  # type: ignore[return-value]

    return ControllerSettings(
        period=r.number(d["period"], "controller.period", positive=True),
        Lambda=tuple(per_joint("Lambda").values()), joints=joints, deflections=deflections,
        law=r.choice(d.get("law", "simplified"), "controller.law", LAWS),
        K_tp=axes("K_tp"), K_ti=axes("K_ti"),
        K_fp=number("K_fp", 0.0, positive=False), K_fi=number("K_fi", 0.0, positive=False),
        K_v=_deflection_gains(r, d, "K_v", known),
        K_p=_deflection_gains(r, d, "K_p", known),
        theta_dot_limit=optional("theta_dot_limit", joints, "joint"),
        theta_limit=optional("theta_limit", joints, "joint"),
        deflection_limit=optional("deflection_limit", known, "deflection"),
        integrator_limit=_integrator_limit(r, d),
        force_limit=number("force_limit", None), reach_limit=number("reach_limit", None),
        singular_jacobian=number("singular_jacobian", 0.02),  # type: ignore[arg-type]
        singular_coupling=number("singular_coupling", 0.01),  # type: ignore[arg-type]
        G_r=tuple(per_joint("G_r").values()) if "G_r" in d else None,
        K_sv=tuple(per_joint("K_sv").values()) if "K_sv" in d else None,
        other_field_deflections=other, source=source, given=d)


def _deflection_gains(r: FieldReader, d: Mapping, key: str, deflections: Sequence[str]
                      ) -> DeflectionGains:
    path = f"controller.{key}"
    value = d.get(key, 0.0)
    if isinstance(value, Mapping):
        return r.per_name(value, path, deflections, what="deflection", non_negative=True,
                          complete=False)
    if isinstance(value, (list, tuple)):
        gains = r.numbers(value, path, non_negative=True)
        if len(gains) > len(deflections):
            raise r.fail(path, f"has {len(gains)} entries but the arm has "
                               f"{len(deflections)} deflections ({', '.join(deflections)})")
        return gains
    return r.number(value, path, non_negative=True)


def _integrator_limit(r: FieldReader, d: Mapping) -> dict[str, float]:
    if "integrator_limit" not in d:
        return {}
    path = "controller.integrator_limit"
    limits = r.mapping(d["integrator_limit"], path, INTEGRATOR_KEYS)
    return {k: r.number(limits[k], f"{path}.{k}", positive=True) for k in INTEGRATOR_KEYS
            if k in limits}


__all__ = ["AXES", "CONTROLLER_KEYS", "DECOMPOSITION_KEYS", "INTEGRATOR_KEYS", "LAWS",
           "MAX_RANGE_DEG", "MAX_SAMPLES", "TASK_KEYS", "ControllerSettings",
           "DecompositionSettings", "DeflectionGains", "Plane", "TaskConstraintError",
           "TaskSettings", "read_controller", "read_task"]
