"""Arm descriptions: typed, validated objects read from YAML.

An arm is a serial chain of elements, walked from the base frame outwards:

* ``joint``: a revolute joint about ``axis`` (in the current frame); a coordinate unless it
  has a ``fixed_angle`` (then it is locked at that angle);
* ``offset``: a rigid transform (``translation`` [m], optional ``rotation``);
* ``elastic_link``: a rigid proximal part and a massless elastic distal part of length
  ``elastic_length`` ending at a lumped tip mass (a *station*), with bending deflections along
  the link frame's y and/or z axes and an optional twist about its x axis;
* ``point_mass``: a point mass [kg] at a point of the current frame.

The end-effector is a point of the frame reached at the end of the chain. All units are SI
(m, kg, rad, N m^2, kg m^2). The format is documented in ``docs/arm-format.md``.
"""

from __future__ import annotations

import hashlib
import json
import keyword
import math
import re
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import yaml

from ..errors import ArmError, FieldError, read_user_file

Vector3 = tuple[float, float, float]
Matrix3 = tuple[Vector3, Vector3, Vector3]

#: Keywords of C99 (and the common C11 ones) that a name in emitted C code must avoid.
C_KEYWORDS = frozenset(
    """auto break case char const continue default do double else enum extern float for goto
    if inline int long register restrict return short signed sizeof static struct switch
    typedef union unsigned void volatile while _Bool _Complex _Imaginary _Alignas _Alignof
    _Atomic _Generic _Noreturn _Static_assert _Thread_local bool true false NULL main""".split()
)
#: Python's soft keywords, fixed here so that validation does not depend on the interpreter
#: (``type`` is one from Python 3.12 on).
PYTHON_SOFT_KEYWORDS = frozenset(keyword.softkwlist) | {"_", "case", "match", "type"}
#: Names the emitted code and the math namespace use themselves.
RESERVED_NAMES = frozenset(
    "t x y z q qd np math sin cos tan sqrt exp log pi e I inputs outputs state params".split()
)
_IDENTIFIER = re.compile(r"[A-Za-z][A-Za-z0-9_]*\Z")


@dataclass(frozen=True)
class Joint:
    """A revolute joint: rotation about the unit ``axis`` of the current frame.

    ``fixed_angle`` [rad] locks the joint (no coordinate); ``drive_inertia`` [kg m^2] is the
    reflected rotor inertia, kinetic energy ``0.5 * drive_inertia * qd**2``.
    """

    name: str
    axis: Vector3
    fixed_angle: float | None = None
    drive_inertia: float = 0.0

    @property
    def is_coordinate(self) -> bool:
        return self.fixed_angle is None


@dataclass(frozen=True)
class Offset:
    """A rigid transform: first ``translation`` [m], then a rotation by ``angle`` [rad]
    about ``axis`` (both in the current frame)."""

    translation: Vector3 = (0.0, 0.0, 0.0)
    axis: Vector3 = (0.0, 0.0, 1.0)
    angle: float = 0.0


@dataclass(frozen=True)
class ElasticLink:
    """A lumped-parameter elastic link along the x axis of the current frame.

    The rigid part (``length - elastic_length``) is proximal; the elastic part is a massless
    spring ending at the tip station, which carries ``tip_mass`` [kg] and optionally a rotary
    inertia ``tip_inertia`` [kg m^2] (3x3, in the station frame). ``EI`` maps a bending
    direction (``"y"``, ``"z"``: the direction of the tip deflection) to its flexural rigidity
    [N m^2]; ``GJ`` [N m^2] is the torsional rigidity, used when ``twist`` is on.
    ``deflections`` names the coordinates: one per bending direction (in the order of
    ``bending``), then the twist.
    """

    name: str
    length: float
    elastic_length: float
    EI: tuple[tuple[str, float], ...]
    tip_mass: float
    deflections: tuple[str, ...]
    bending: tuple[str, ...] = ("y", "z")
    GJ: float | None = None
    twist: bool = False
    slope_coupling: bool = True
    tip_inertia: Matrix3 | None = None

    def flexural_rigidity(self, direction: str) -> float:
        return dict(self.EI)[direction]


@dataclass(frozen=True)
class PointMass:
    """A point mass [kg] at ``position`` [m] in the current frame."""

    name: str
    mass: float
    position: Vector3 = (0.0, 0.0, 0.0)


Element = Joint | Offset | ElasticLink | PointMass


@dataclass(frozen=True)
class Arm:
    """A validated arm description. Build one with :func:`load_arm` or :func:`arm_from_dict`."""

    name: str
    gravity: Vector3
    base_translation: Vector3
    base_axis: Vector3
    base_angle: float
    chain: tuple[Element, ...]
    end_effector: Vector3
    task: Mapping[str, Any] = field(default_factory=dict)
    controller: Mapping[str, Any] = field(default_factory=dict)
    description: str = ""
    source: str | None = None

    @property
    def joints(self) -> tuple[Joint, ...]:
        """The joints that are coordinates, in chain order."""
        return tuple(e for e in self.chain if isinstance(e, Joint) and e.is_coordinate)

    @property
    def elastic_links(self) -> tuple[ElasticLink, ...]:
        return tuple(e for e in self.chain if isinstance(e, ElasticLink))

    @property
    def joint_names(self) -> tuple[str, ...]:
        return tuple(j.name for j in self.joints)

    @property
    def deflection_names(self) -> tuple[str, ...]:
        return tuple(n for link in self.elastic_links for n in link.deflections)

    @property
    def coordinates(self) -> tuple[str, ...]:
        """All generalised coordinates: joint angles in chain order, then deflections."""
        return self.joint_names + self.deflection_names

    def to_dict(self) -> dict[str, Any]:
        """A plain, JSON-serialisable form (the source path left out)."""
        data = asdict(self)
        data.pop("source")
        data["chain"] = [{"type": _TYPE_OF[type(e)], **asdict(e)} for e in self.chain]
        return data

    def fingerprint(self) -> str:
        """SHA-256 of the mechanical description: everything the equations of motion depend
        on (independent of file layout, comments, the description text and the task and
        controller sections)."""
        data = self.to_dict()
        for key in ("description", "task", "controller"):
            data.pop(key)
        text = json.dumps(data, sort_keys=True, default=list)
        return hashlib.sha256(text.encode()).hexdigest()


_TYPE_OF = {Joint: "joint", Offset: "offset", ElasticLink: "elastic_link", PointMass: "point_mass"}


# --------------------------------------------------------------------------------------------
# Loading and validation
# --------------------------------------------------------------------------------------------


class _UniqueKeyLoader(yaml.SafeLoader):
    """A YAML loader that rejects a key given twice in one mapping.

    It tracks the field path of the node being built (``arm_path``) so that the error names it.
    """

    arm_path = ""

    def __init__(self, stream: Any):
        super().__init__(stream)
        self._open_paths: list[str] = []  # field paths of the collections being composed

    def compose_node(self, parent: yaml.Node | None, index: Any) -> yaml.Node:
        """Compose one node, refusing anchors and aliases (before anything is expanded) and
        nesting deeper than :data:`MAX_YAML_DEPTH` (before the recursive composer recurses)."""
        path = self._child_path(parent, index)
        event = self.peek_event()
        if event.anchor is not None:
            alias = isinstance(event, yaml.AliasEvent)
            raise ArmError(
                f"YAML {'alias' if alias else 'anchor'} {'*' if alias else '&'}{event.anchor} "
                f"(line {event.start_mark.line + 1}): anchors and aliases are not accepted; "
                "write the value out", field=path or None)
        if not isinstance(event, (yaml.MappingStartEvent, yaml.SequenceStartEvent)):
            return super().compose_node(parent, index)
        if len(self._open_paths) >= MAX_YAML_DEPTH:
            raise ArmError(f"nested more than {MAX_YAML_DEPTH} levels deep (line "
                           f"{event.start_mark.line + 1})", field=path or None)
        self._open_paths.append(path)
        try:
            return super().compose_node(parent, index)
        finally:
            self._open_paths.pop()

    def _child_path(self, parent: yaml.Node | None, index: Any) -> str:
        if parent is None or not self._open_paths:
            return ""
        here = self._open_paths[-1]
        if isinstance(parent, yaml.SequenceNode):
            return f"{here}[{index}]"
        if isinstance(index, yaml.ScalarNode):  # the value of a mapping entry
            return _join(here, str(index.value)[:MAX_NAME_LENGTH])
        return here  # a mapping key (or a complex key)


def _construct_int(loader: _UniqueKeyLoader, node: yaml.ScalarNode) -> int:
    """An integer, refused (naming the field) when its magnitude is beyond
    :data:`MAX_INTEGER`: no field means such a number and ``float()`` or C would overflow."""
    digits = str(node.value).replace("_", "").lstrip("+-")
    value = None
    if len(digits) <= 40:
        value = yaml.constructor.SafeConstructor.construct_yaml_int(loader, node)
    if value is None or abs(value) > MAX_INTEGER:
        raise ArmError(f"the integer {str(node.value)[:24]}{'...' if len(digits) > 24 else ''} "
                       f"({len(digits)} digits) is too large: numbers must be below "
                       f"{float(MAX_INTEGER):.3g} in magnitude (line {node.start_mark.line + 1})",
                       field=loader.arm_path or None)
    return value


#: The deepest nesting of mappings and lists accepted in a YAML file the user wrote.
MAX_YAML_DEPTH = 32
#: The largest magnitude of an integer accepted in a file the user wrote (a C int64).
MAX_INTEGER = 2**63 - 1
#: The longest name accepted (C99 guarantees 63 significant characters in an identifier).
MAX_NAME_LENGTH = 63

_UniqueKeyLoader.add_constructor("tag:yaml.org,2002:int", _construct_int)

# YAML 1.1 (PyYAML) reads ``2.1e11`` or ``1e-3`` as strings; an engineer means numbers.
_UniqueKeyLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9_]+)[eE][-+]?[0-9]+$"),
    list("-+0123456789."),
)


def _construct_mapping(loader: _UniqueKeyLoader, node: yaml.MappingNode) -> dict[Any, Any]:
    path = loader.arm_path
    mapping: dict[Any, Any] = {}
    for key_node, value_node in node.value:
        key = loader.construct_object(key_node, deep=True)
        try:
            duplicate = key in mapping
        except TypeError:
            raise yaml.constructor.ConstructorError(
                "while constructing a mapping", node.start_mark,
                f"found an unhashable key ({type(key).__name__})", key_node.start_mark,
            ) from None
        key_path = _join(path, str(key))
        if duplicate:
            raise ArmError(
                f"key {key!r} given twice (line {key_node.start_mark.line + 1})",
                field=key_path,
            )
        loader.arm_path = key_path
        try:
            mapping[key] = loader.construct_object(value_node, deep=True)
        finally:
            loader.arm_path = path
    return mapping


def _construct_sequence(loader: _UniqueKeyLoader, node: yaml.SequenceNode) -> list[Any]:
    path = loader.arm_path
    items: list[Any] = []
    for i, item_node in enumerate(node.value):
        loader.arm_path = f"{path}[{i}]"
        try:
            items.append(loader.construct_object(item_node, deep=True))
        finally:
            loader.arm_path = path
    return items


_UniqueKeyLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)
_UniqueKeyLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_SEQUENCE_TAG,
                                 _construct_sequence)


def load_yaml(path: str | Path, error: type[FieldError] = ArmError) -> Any:
    """Read a YAML file the user wrote: a key given twice is an error, ``1e-3`` is a number.

    Hostile input is refused before it can hang or exhaust anything: a file that is not a
    regular file or is larger than 1 MiB (:func:`~modelgen.errors.read_user_file`), anchors
    and aliases (``&a``/``*a``, the "billion laughs"), nesting deeper than
    :data:`MAX_YAML_DEPTH` and integers beyond :data:`MAX_INTEGER` in magnitude. Any problem
    raises ``error`` naming the file (and the field and line where known)."""
    source = str(path)
    text = read_user_file(path, error)
    try:
        return yaml.load(text, Loader=_UniqueKeyLoader)  # noqa: S506 - a SafeLoader subclass
    except ArmError as exc:
        raise error(exc.problem, source=source, field=exc.field) from None
    except yaml.YAMLError as exc:
        raise error(f"not valid YAML: {_yaml_problem(exc)}", source=source) from None


def _yaml_problem(exc: yaml.YAMLError) -> str:
    """PyYAML's multi-line message as one line: where, what, and the context it was in."""
    def at(mark: Any) -> str:
        return f"line {mark.line + 1}, column {mark.column + 1}"

    if not isinstance(exc, yaml.MarkedYAMLError):
        return " ".join(str(exc).split())
    parts = []
    if exc.problem_mark is not None:
        parts.append(f"at {at(exc.problem_mark)}:")
    parts.append(exc.problem or "invalid syntax")
    if exc.context:
        where = f" at {at(exc.context_mark)}" if exc.context_mark is not None else ""
        parts.append(f"({exc.context}{where})")
    return " ".join(" ".join(parts).split())


def load_arm(path: str | Path) -> Arm:
    """Read and validate an arm description (YAML). Raises :class:`ArmError`."""
    return arm_from_dict(load_yaml(path, ArmError), source=str(path))


class _Reader:
    """Reads fields of a mapping, collecting the path for error messages."""

    def __init__(self, source: str | None):
        self.source = source

    def fail(self, path: str, problem: str) -> ArmError:
        return ArmError(problem, source=self.source, field=path or None)

    def mapping(self, value: Any, path: str, allowed: set[str], required: set[str]) -> dict:
        if not isinstance(value, Mapping):
            raise self.fail(path, f"must be a mapping, got {_kind(value)}")
        for key in value:
            if key not in allowed:
                hint = _closest(str(key), allowed)
                raise self.fail(
                    _join(path, str(key)),
                    f"unknown key{f' (did you mean {hint!r}?)' if hint else ''}; "
                    f"allowed: {', '.join(sorted(allowed))}",
                )
        for key in sorted(required):
            if key not in value:
                raise self.fail(_join(path, key), "missing required field")
        return dict(value)

    def number(self, value: Any, path: str, *, positive: bool = False,
               non_negative: bool = False) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.fail(path, f"must be a number, got {_kind(value)}")
        try:
            number = float(value)
        except OverflowError:
            raise self.fail(path, "must be finite, got a number too large") from None
        if not math.isfinite(number):
            raise self.fail(path, f"must be finite, got {value}")
        if positive and number <= 0:
            raise self.fail(path, f"must be positive, got {value}")
        if non_negative and number < 0:
            raise self.fail(path, f"must not be negative, got {value}")
        return number

    def vector(self, value: Any, path: str, *, nonzero: bool = False) -> Vector3:
        if not isinstance(value, (list, tuple)) or len(value) != 3:
            raise self.fail(path, f"must be a list of 3 numbers, got {_kind(value)}")
        vec = tuple(self.number(v, f"{path}[{i}]") for i, v in enumerate(value))
        if nonzero and math.sqrt(sum(v * v for v in vec)) < 1e-12:
            raise self.fail(path, "must not be the zero vector")
        return vec  # type: ignore[return-value]

    def unit_vector(self, value: Any, path: str) -> Vector3:
        vec = self.vector(value, path, nonzero=True)
        norm = math.sqrt(sum(v * v for v in vec))
        return tuple(v / norm for v in vec)  # type: ignore[return-value]

    def boolean(self, value: Any, path: str) -> bool:
        if not isinstance(value, bool):
            raise self.fail(path, f"must be true or false, got {_kind(value)}")
        return value

    def name(self, value: Any, path: str) -> str:
        if not isinstance(value, str):
            raise self.fail(path, f"must be a name (a string), got {_kind(value)}")
        if len(value) > MAX_NAME_LENGTH:
            raise self.fail(path, f"{value[:24]!r}... is {len(value)} characters long: a name "
                                  f"may have at most {MAX_NAME_LENGTH} (C99's limit for "
                                  "identifiers)")
        if not _IDENTIFIER.match(value):
            raise self.fail(
                path,
                f"{value!r} is not a valid name: use ASCII letters, digits and '_', "
                "starting with a letter (it becomes an identifier in emitted C and Python)",
            )
        if keyword.iskeyword(value) or value in PYTHON_SOFT_KEYWORDS or value in C_KEYWORDS:
            raise self.fail(path, f"{value!r} is a keyword of C or Python; choose another name")
        if value in RESERVED_NAMES:
            raise self.fail(path, f"{value!r} is reserved by modelgen; choose another name")
        return value

    def angle(self, data: Mapping, path: str, key: str, default: float | None) -> float | None:
        """An angle given as ``key`` [rad] or ``key_deg`` [deg], not both."""
        deg_key = f"{key}_deg"
        if key in data and deg_key in data:
            raise self.fail(_join(path, deg_key), f"give {key!r} or {deg_key!r}, not both")
        if key in data:
            return self.number(data[key], _join(path, key))
        if deg_key in data:
            return math.radians(self.number(data[deg_key], _join(path, deg_key)))
        return default


def _join(path: str, key: str) -> str:
    return f"{path}.{key}" if path else key


def _kind(value: Any) -> str:
    if value is None:
        return "nothing"
    if isinstance(value, bool):
        return f"the boolean {value}"
    if isinstance(value, (int, float, str)):
        return f"{type(value).__name__} {value!r}"
    return type(value).__name__


def _closest(key: str, allowed: set[str]) -> str | None:
    import difflib

    match = difflib.get_close_matches(key, sorted(allowed), n=1, cutoff=0.6)
    return match[0] if match else None


_TOP_KEYS = {"name", "description", "gravity", "base", "chain", "end_effector", "task",
             "controller"}
_ELEMENT_KEYS = {
    "joint": ({"type", "name", "axis", "fixed_angle", "fixed_angle_deg", "drive_inertia"},
              {"type", "name", "axis"}),
    "offset": ({"type", "translation", "rotation"}, {"type"}),
    "elastic_link": (
        {"type", "name", "length", "elastic_length", "EI", "GJ", "tip_mass", "tip_inertia",
         "bending", "twist", "slope_coupling", "deflections"},
        {"type", "name", "length", "elastic_length", "EI", "tip_mass"},
    ),
    "point_mass": ({"type", "name", "mass", "position"}, {"type", "name", "mass"}),
}


def arm_from_dict(data: Any, *, source: str | None = None) -> Arm:
    """Validate a description given as plain data (as read from YAML). Raises ArmError."""
    r = _Reader(source)
    top = r.mapping(data, "", _TOP_KEYS, {"name", "chain", "end_effector"})
    name = r.name(top["name"], "name")
    gravity = r.vector(top.get("gravity", [0.0, 0.0, -9.81]), "gravity")

    base_translation: Vector3 = (0.0, 0.0, 0.0)
    base_axis: Vector3 = (0.0, 0.0, 1.0)
    base_angle = 0.0
    if "base" in top:
        base = r.mapping(top["base"], "base", {"translation", "rotation"}, set())
        if "translation" in base:
            base_translation = r.vector(base["translation"], "base.translation")
        if "rotation" in base:
            base_axis, base_angle = _rotation(r, base["rotation"], "base.rotation")

    chain_data = top["chain"]
    if not isinstance(chain_data, list) or not chain_data:
        raise r.fail("chain", f"must be a non-empty list of elements, got {_kind(chain_data)}")
    chain = tuple(_element(r, item, f"chain[{i}]") for i, item in enumerate(chain_data))

    ee = r.mapping(top["end_effector"], "end_effector", {"point"}, set())
    end_effector = r.vector(ee.get("point", [0.0, 0.0, 0.0]), "end_effector.point")

    task = top.get("task", {}) or {}
    controller = top.get("controller", {}) or {}
    if not isinstance(task, Mapping):
        raise r.fail("task", f"must be a mapping, got {_kind(task)}")
    if not isinstance(controller, Mapping):
        raise r.fail("controller", f"must be a mapping, got {_kind(controller)}")
    _plain_data(r, task, "task")
    _plain_data(r, controller, "controller")

    description = top.get("description", "")
    if not isinstance(description, str):
        raise r.fail("description", f"must be text, got {_kind(description)}")
    arm = Arm(name=name, gravity=gravity, base_translation=base_translation,
              base_axis=base_axis, base_angle=base_angle, chain=chain,
              end_effector=end_effector, task=task, controller=controller,
              description=description, source=source)
    _check_chain(r, arm)
    return arm


def _plain_data(r: _Reader, value: Any, path: str) -> None:
    """Free-form settings must be plain data (what :meth:`Arm.fingerprint` can serialise)."""
    if isinstance(value, Mapping):
        for key, item in value.items():
            if not isinstance(key, str):
                raise r.fail(_join(path, str(key)), f"keys must be strings, got {_kind(key)}")
            _plain_data(r, item, _join(path, key))
    elif isinstance(value, (list, tuple)):
        for i, item in enumerate(value):
            _plain_data(r, item, f"{path}[{i}]")
    elif isinstance(value, int) and not isinstance(value, bool) and abs(value) > MAX_INTEGER:
        raise r.fail(path, f"the integer is too large ({len(str(abs(value)))} digits): numbers "
                           f"must be below {float(MAX_INTEGER):.3g} in magnitude")
    elif value is not None and not isinstance(value, (str, int, float, bool)):
        raise r.fail(path, f"must be a string, number, boolean, list or mapping, "
                           f"got {_kind(value)}")


def _rotation(r: _Reader, value: Any, path: str) -> tuple[Vector3, float]:
    rot = r.mapping(value, path, {"axis", "angle", "angle_deg"}, {"axis"})
    axis = r.unit_vector(rot["axis"], _join(path, "axis"))
    angle = r.angle(rot, path, "angle", None)
    if angle is None:
        raise r.fail(_join(path, "angle"), "missing required field (or give 'angle_deg')")
    return axis, angle


def _element(r: _Reader, item: Any, path: str) -> Element:
    if not isinstance(item, Mapping):
        raise r.fail(path, f"must be a mapping with a 'type', got {_kind(item)}")
    kind = item.get("type")
    if not isinstance(kind, str) or kind not in _ELEMENT_KEYS:
        raise r.fail(_join(path, "type"),
                     f"must be one of {', '.join(sorted(_ELEMENT_KEYS))}, got {_kind(kind)}")
    allowed, required = _ELEMENT_KEYS[kind]
    d = r.mapping(item, path, allowed, required)
    p = lambda key: _join(path, key)  # noqa: E731 - a local path builder

    if kind == "joint":
        return Joint(
            name=r.name(d["name"], p("name")),
            axis=r.unit_vector(d["axis"], p("axis")),
            fixed_angle=r.angle(d, path, "fixed_angle", None),
            drive_inertia=r.number(d.get("drive_inertia", 0.0), p("drive_inertia"),
                                   non_negative=True),
        )
    if kind == "offset":
        axis, angle = (0.0, 0.0, 1.0), 0.0
        if "rotation" in d:
            axis, angle = _rotation(r, d["rotation"], p("rotation"))
        translation = r.vector(d.get("translation", [0.0, 0.0, 0.0]), p("translation"))
        return Offset(translation=translation, axis=axis, angle=angle)
    if kind == "point_mass":
        return PointMass(
            name=r.name(d["name"], p("name")),
            mass=r.number(d["mass"], p("mass"), positive=True),
            position=r.vector(d.get("position", [0.0, 0.0, 0.0]), p("position")),
        )
    return _elastic_link(r, d, path)


def _elastic_link(r: _Reader, d: dict, path: str) -> ElasticLink:
    p = lambda key: _join(path, key)  # noqa: E731
    name = r.name(d["name"], p("name"))
    length = r.number(d["length"], p("length"), positive=True)
    elastic_length = r.number(d["elastic_length"], p("elastic_length"), positive=True)
    if elastic_length > length:
        raise r.fail(p("elastic_length"),
                     f"elastic length {elastic_length} m is longer than the link "
                     f"({length} m)")
    bending_data = d.get("bending", ["y", "z"])
    if not isinstance(bending_data, list) or not all(b in ("y", "z") for b in bending_data) \
            or len(set(bending_data)) != len(bending_data):
        raise r.fail(p("bending"), "must be a list of distinct directions from 'y', 'z'")
    bending = tuple(bending_data)
    twist = r.boolean(d.get("twist", False), p("twist"))
    if not bending and not twist:
        raise r.fail(p("bending"), "an elastic link needs a bending direction or 'twist: true'")

    ei = d["EI"]
    if isinstance(ei, Mapping):
        ei_map = r.mapping(ei, p("EI"), {"y", "z"}, set(bending))
        values = {k: r.number(ei_map[k], f"{p('EI')}.{k}", positive=True) for k in sorted(ei_map)}
        EI = tuple((k, values[k]) for k in bending)
    else:
        value = r.number(ei, p("EI"), positive=True)
        EI = tuple((k, value) for k in bending)

    GJ = None
    if "GJ" in d:
        GJ = r.number(d["GJ"], p("GJ"), positive=True)
    if twist and GJ is None:
        raise r.fail(p("GJ"), "missing required field (a twist coordinate needs GJ)")

    tip_inertia = None
    if "tip_inertia" in d:
        tip_inertia = _inertia(r, d["tip_inertia"], p("tip_inertia"))

    n_defl = len(bending) + int(twist)
    if "deflections" in d:
        names = d["deflections"]
        if not isinstance(names, list) or len(names) != n_defl:
            raise r.fail(p("deflections"),
                         f"must be a list of {n_defl} names (one per bending direction "
                         f"{list(bending)}{', then the twist' if twist else ''})")
        deflections = tuple(r.name(n, f"{p('deflections')}[{i}]") for i, n in enumerate(names))
    else:
        deflections = tuple(f"d{b}_{name}" for b in bending) + ((f"tw_{name}",) if twist else ())

    return ElasticLink(
        name=name, length=length, elastic_length=elastic_length, EI=EI,
        tip_mass=r.number(d["tip_mass"], p("tip_mass"), positive=True),
        deflections=deflections, bending=bending, GJ=GJ, twist=twist,
        slope_coupling=r.boolean(d.get("slope_coupling", True), p("slope_coupling")),
        tip_inertia=tip_inertia,
    )


def _inertia(r: _Reader, value: Any, path: str) -> Matrix3:
    """A rotary inertia: 3 principal moments or a 3x3 symmetric positive semidefinite matrix."""
    if isinstance(value, list) and len(value) == 3 and not any(isinstance(v, list) for v in value):
        diag = r.vector(value, path)
        rows = tuple(tuple(diag[i] if i == j else 0.0 for j in range(3)) for i in range(3))
    elif isinstance(value, list) and len(value) == 3:
        rows = tuple(r.vector(row, f"{path}[{i}]") for i, row in enumerate(value))
    else:
        raise r.fail(path, "must be 3 principal moments or a 3x3 matrix [kg m^2]")
    for i in range(3):
        for j in range(3):
            if abs(rows[i][j] - rows[j][i]) > 1e-12 * (1 + abs(rows[i][j])):
                raise r.fail(path, "must be symmetric")
    import numpy as np

    if np.linalg.eigvalsh(np.array(rows)).min() < -1e-12:
        raise r.fail(path, "must be positive semidefinite")
    return rows  # type: ignore[return-value]


def _check_chain(r: _Reader, arm: Arm) -> None:
    if not arm.joints:
        raise r.fail("chain", "has no moving joint (every arm needs at least one joint "
                              "without 'fixed_angle')")
    seen: dict[str, str] = {}

    def claim(name: str, path: str) -> None:
        if name in seen:
            raise r.fail(path, f"duplicate name {name!r} (already used at {seen[name]})")
        seen[name] = path

    claim(arm.name, "name")
    for i, element in enumerate(arm.chain):
        path = f"chain[{i}]"
        if isinstance(element, (Joint, PointMass)):
            claim(element.name, f"{path}.name")
        elif isinstance(element, ElasticLink):
            claim(element.name, f"{path}.name")
            for k, defl in enumerate(element.deflections):
                claim(defl, f"{path}.deflections[{k}]")
