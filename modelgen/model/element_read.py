"""Reading the elements of an arm's chain from YAML data: one mapping per element, its keys
checked (a typo gets "did you mean"), its values typed and in range, into the dataclasses of
:mod:`modelgen.model.elements`. :func:`read_element` reads any element; the inertias are
checked by :mod:`modelgen.model.checks`."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import replace
from typing import Any

from .checks import body_inertia, check_realisable, rotary_inertia
from .elements import (
    DEFAULT_BEAM_ELEMENTS,
    ELASTIC_FIELDS,
    JOINT_KINDS,
    MAX_BEAM_ELEMENTS,
    ZERO_INERTIA,
    ElasticLink,
    Element,
    Joint,
    Offset,
    PointMass,
    RigidBody,
    beam_coordinate_names,
    interior_coordinates,
)
from .reader import MAX_NAME_LENGTH, FieldReader, Vector3, join
from .reader import kind as _kind

_ELEMENT_KEYS = {
    "joint": ({"type", "name", "axis", "kind", "fixed_angle", "fixed_angle_deg",
               "fixed_position", "drive_inertia", "limits", "damping", "friction"},
              {"type", "name", "axis"}),
    "offset": ({"type", "translation", "rotation"}, {"type"}),
    "elastic_link": (
        {"type", "name", "length", "elastic_length", "EI", "GJ", "tip_mass", "tip_inertia",
         "bending", "twist", "slope_coupling", "deflections", "density", "diameter", "area",
         "second_moments", "mass_per_length", "damping_ratio", "rayleigh_beta", "field",
         "elements", "modes"},
        {"type", "name", "length", "elastic_length", "EI", "tip_mass"},
    ),
    "point_mass": ({"type", "name", "mass", "position"}, {"type", "name", "mass"}),
    "body": ({"type", "name", "mass", "com", "inertia"}, {"type", "name", "mass"}),
}
_LIMIT_KEYS = {"lower", "upper", "velocity", "effort"}


def read_rotation(r: FieldReader, value: Any, path: str) -> tuple[Vector3, float]:
    rot = r.mapping(value, path, {"axis", "angle", "angle_deg"}, {"axis"})
    axis = r.unit_vector(rot["axis"], join(path, "axis"))
    angle = r.angle(rot, path, "angle", None)
    if angle is None:
        raise r.fail(join(path, "angle"), "missing required field (or give 'angle_deg')")
    return axis, angle


def read_element(r: FieldReader, item: Any, path: str, default_field: str) -> Element:
    """The chain element at ``path`` (a mapping with a ``type``); an elastic link without a
    ``field`` of its own is in ``default_field``."""
    if not isinstance(item, Mapping):
        raise r.fail(path, f"must be a mapping with a 'type', got {_kind(item)}")
    kind = item.get("type")
    if not isinstance(kind, str) or kind not in _ELEMENT_KEYS:
        raise r.fail(join(path, "type"),
                     f"must be one of {', '.join(sorted(_ELEMENT_KEYS))}, got {_kind(kind)}")
    allowed, required = _ELEMENT_KEYS[kind]
    d = r.mapping(item, path, allowed, required)
    p = lambda key: join(path, key)  # noqa: E731 - a local path builder

    if kind == "joint":
        return _joint(r, d, path)
    if kind == "offset":
        axis, angle = (0.0, 0.0, 1.0), 0.0
        if "rotation" in d:
            axis, angle = read_rotation(r, d["rotation"], p("rotation"))
        translation = r.vector(d.get("translation", [0.0, 0.0, 0.0]), p("translation"))
        return Offset(translation=translation, axis=axis, angle=angle)
    if kind == "point_mass":
        return PointMass(
            name=r.name(d["name"], p("name")),
            mass=r.number(d["mass"], p("mass"), positive=True),
            position=r.vector(d.get("position", [0.0, 0.0, 0.0]), p("position")),
        )
    if kind == "body":
        return RigidBody(
            name=r.name(d["name"], p("name")),
            mass=r.number(d["mass"], p("mass"), non_negative=True),
            com=r.vector(d.get("com", [0.0, 0.0, 0.0]), p("com")),
            inertia=(body_inertia(r, d["inertia"], p("inertia")) if "inertia" in d
                     else ZERO_INERTIA),
        )
    return _elastic_link(r, d, path, default_field)


def _joint(r: FieldReader, d: dict, path: str) -> Joint:
    """A ``joint`` element: revolute (default) or prismatic, with optional limits."""
    p = lambda key: join(path, key)  # noqa: E731
    kind = r.choice(d.get("kind", "revolute"), p("kind"), JOINT_KINDS)
    prismatic = kind == "prismatic"
    if prismatic:
        for key in ("fixed_angle", "fixed_angle_deg"):
            if key in d:
                raise r.fail(p(key), "a prismatic joint is locked with 'fixed_position' [m], "
                                     "not an angle")
        fixed_angle = None
        fixed_position = (r.number(d["fixed_position"], p("fixed_position"))
                          if "fixed_position" in d else None)
    else:
        if "fixed_position" in d:
            raise r.fail(p("fixed_position"), "only a prismatic joint has a fixed position "
                                              "(give 'kind: prismatic', or 'fixed_angle' for a "
                                              "revolute joint)")
        fixed_angle = r.angle(d, path, "fixed_angle", None)
        fixed_position = None
    lower = upper = velocity = effort = None
    if "limits" in d:
        lim = r.mapping(d["limits"], p("limits"), _LIMIT_KEYS, set())
        lp = lambda key: join(p("limits"), key)  # noqa: E731
        lower = r.number(lim["lower"], lp("lower")) if "lower" in lim else None
        upper = r.number(lim["upper"], lp("upper")) if "upper" in lim else None
        if lower is not None and upper is not None and not lower < upper:
            raise r.fail(lp("upper"), f"must be above the lower limit {lower:g}, got {upper:g}")
        velocity = (r.number(lim["velocity"], lp("velocity"), positive=True)
                    if "velocity" in lim else None)
        effort = (r.number(lim["effort"], lp("effort"), positive=True)
                  if "effort" in lim else None)
    return Joint(
        name=r.name(d["name"], p("name")),
        axis=r.unit_vector(d["axis"], p("axis")),
        fixed_angle=fixed_angle,
        drive_inertia=r.number(d.get("drive_inertia", 0.0), p("drive_inertia"),
                               non_negative=True),
        kind=kind,
        fixed_position=fixed_position,
        lower=lower, upper=upper, velocity_limit=velocity, effort_limit=effort,
        damping=r.number(d.get("damping", 0.0), p("damping"), non_negative=True),
        friction=r.number(d.get("friction", 0.0), p("friction"), non_negative=True),
    )


def _elastic_link(r: FieldReader, d: dict, path: str, default_field: str) -> ElasticLink:
    """An ``elastic_link`` element (:class:`~modelgen.model.elements.ElasticLink`)."""
    p = lambda key: join(path, key)  # noqa: E731
    name = r.name(d["name"], p("name"))
    length = r.number(d["length"], p("length"), positive=True)
    elastic_length = r.number(d["elastic_length"], p("elastic_length"), positive=True)
    if elastic_length > length:
        raise r.fail(p("elastic_length"),
                     f"elastic length {elastic_length} m is longer than the link "
                     f"({length} m)")
    bending, twist = _bending(r, d, path)
    EI, GJ = _rigidities(r, d, path, bending, twist)

    tip_inertia = None
    if "tip_inertia" in d:
        tip_inertia = rotary_inertia(r, d["tip_inertia"], p("tip_inertia"))
        check_realisable(r, tip_inertia, p("tip_inertia"))

    deflections = _deflections(r, d, path, name, bending, twist)
    mass_per_length, rod_inertia = _rod_mass(r, d, path)
    damping_ratio, rayleigh_beta = _damping(r, d, path)

    link = ElasticLink(
        name=name, length=length, elastic_length=elastic_length, EI=EI,
        tip_mass=r.number(d["tip_mass"], p("tip_mass"), non_negative=True),
        deflections=deflections, bending=bending, GJ=GJ, twist=twist,
        slope_coupling=r.boolean(d.get("slope_coupling", True), p("slope_coupling")),
        tip_inertia=tip_inertia, mass_per_length=mass_per_length, rod_inertia=rod_inertia,
        damping_ratio=damping_ratio, rayleigh_beta=rayleigh_beta,
        field=r.choice(d.get("field", default_field), p("field"), ELASTIC_FIELDS),
    )
    return _with_beam_nodes(r, link, d, path)


def _bending(r: FieldReader, d: dict, path: str) -> tuple[tuple[str, ...], bool]:
    """The link's bending directions and whether it twists (one of the two at least)."""
    p = lambda key: join(path, key)  # noqa: E731
    bending_data = d.get("bending", ["y", "z"])
    if not isinstance(bending_data, list) or not all(b in ("y", "z") for b in bending_data) \
            or len(set(bending_data)) != len(bending_data):
        raise r.fail(p("bending"), "must be a list of distinct directions from 'y', 'z'")
    bending = tuple(bending_data)
    twist = r.boolean(d.get("twist", False), p("twist"))
    if not bending and not twist:
        raise r.fail(p("bending"), "an elastic link needs a bending direction or 'twist: true'")
    return bending, twist


def _rigidities(r: FieldReader, d: dict, path: str, bending: tuple[str, ...],
                twist: bool) -> tuple[tuple[tuple[str, float], ...], float | None]:
    """``EI`` by bending direction [N m^2] (one number for all, or keyed by direction) and
    ``GJ`` [N m^2] (None when not given; a twist needs it)."""
    p = lambda key: join(path, key)  # noqa: E731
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
    return EI, GJ


def _deflections(r: FieldReader, d: dict, path: str, name: str, bending: tuple[str, ...],
                 twist: bool) -> tuple[str, ...]:
    """The names of the link's coordinates: one per bending direction, then the twist (the
    defaults ``d<dir>_<link>``, ``tw_<link>``)."""
    p = lambda key: join(path, key)  # noqa: E731
    n_defl = len(bending) + int(twist)
    if "deflections" in d:
        names = d["deflections"]
        if not isinstance(names, list) or len(names) != n_defl:
            raise r.fail(p("deflections"),
                         f"must be a list of {n_defl} names (one per bending direction "
                         f"{list(bending)}{', then the twist' if twist else ''})")
        return tuple(r.name(n, f"{p('deflections')}[{i}]") for i, n in enumerate(names))
    return tuple(f"d{b}_{name}" for b in bending) + ((f"tw_{name}",) if twist else ())


def _damping(r: FieldReader, d: dict, path: str) -> tuple[float | None, float | None]:
    """The structural damping: ``damping_ratio`` [-] or ``rayleigh_beta`` [s], at most one
    (None where not given)."""
    p = lambda key: join(path, key)  # noqa: E731
    damping_ratio = rayleigh_beta = None
    if "damping_ratio" in d and "rayleigh_beta" in d:
        raise r.fail(p("rayleigh_beta"), "give either 'damping_ratio' or 'rayleigh_beta', not "
                                         "both")
    if "damping_ratio" in d:
        damping_ratio = r.number(d["damping_ratio"], p("damping_ratio"), non_negative=True)
        if damping_ratio > 1.0:
            raise r.fail(p("damping_ratio"), f"must be at most 1 (a fraction of critical "
                                             f"damping, 0.01 for 1 %), got {damping_ratio:g}")
    if "rayleigh_beta" in d:
        rayleigh_beta = r.number(d["rayleigh_beta"], p("rayleigh_beta"), non_negative=True)
    return damping_ratio, rayleigh_beta


def _with_beam_nodes(r: FieldReader, link: ElasticLink, d: dict, path: str) -> ElasticLink:
    """``link`` with its ``elements`` and its nodes' coordinates when it has beam nodes; an
    ``elements`` key anywhere else is refused."""
    p = lambda key: join(path, key)  # noqa: E731
    name, deflections, twist = link.name, link.deflections, link.twist
    for key in ("elements", "modes"):
        if key in d and not link.has_beam_nodes:
            why = (f"the cantilever field has no {key} (give 'field: beam')"
                   if link.field == "cantilever" else
                   f"a massless rod in the beam field is one exact element (condensed); {key} "
                   "divide a rod with mass ('density' with a section, or 'mass_per_length')")
            raise r.fail(p(key), f"has no effect here: {why}")
    if not link.has_beam_nodes:
        return link
    _check_beam_nodes(r, link, d, path)
    elements = r.integer(d.get("elements", DEFAULT_BEAM_ELEMENTS), p("elements"), 1,
                         MAX_BEAM_ELEMENTS)
    if len(name) + 6 > MAX_NAME_LENGTH:  # the longest suffix: _<dof><node>, e.g. _rz16
        raise r.fail(p("name"), f"a beam-field link with rod mass names its node coordinates "
                                f"<link>_<dof><node> (e.g. {name[:8]}..._rz{elements}): the "
                                f"link's name may have at most {MAX_NAME_LENGTH - 6} "
                                f"characters, got {len(name)}")
    modes = None
    if "modes" in d:  # the interior nodes reduced to their lowest clamped modes
        most, raw = interior_coordinates(elements), d["modes"]
        if isinstance(raw, int) and not isinstance(raw, bool) and raw > most:
            raise r.fail(p("modes"), f"must be at most {most}, the clamped modes of the "
                                     f"interior nodes of {elements} element(s) (5 a node), "
                                     f"got {raw}")
        modes = r.integer(raw, p("modes"), 0, most)
    names = beam_coordinate_names(name, deflections, elements, twist, modes)
    return replace(link, elements=elements, modes=modes, deflections=names)


def _check_beam_nodes(r: FieldReader, link: ElasticLink, d: dict, path: str) -> None:
    """What a beam-field link with rod mass needs: both bending directions, GJ, slope
    coupling, and the section's polar inertia (its nodes' twists carry it)."""
    p = lambda key: join(path, key)  # noqa: E731
    what = "a beam-field link with rod mass"
    if link.bending != ("y", "z"):
        raise r.fail(p("bending"), f"{what} bends in both directions: give [y, z] (or leave "
                                   "'bending' out)")
    if link.GJ is None:
        raise r.fail(p("GJ"), f"missing required field ({what} twists: its torsional "
                              "rigidity [N m^2])")
    if not link.slope_coupling:
        raise r.fail(p("slope_coupling"), f"{what} turns the frame past its tip with the tip "
                                          "node's rotations: leave it true")
    if "mass_per_length" in d:
        raise r.fail(p("mass_per_length"), f"{what} needs the section's polar inertia for its "
                                           "nodes' twists: give 'density' with 'diameter', or "
                                           "with 'area' and 'second_moments'")


def _rod_mass(r: FieldReader, d: dict, path: str) -> tuple[float, Vector3]:
    """The elastic rod's mass per length [kg/m] and section mass moments per length about x
    (polar), y, z [kg m]: from ``mass_per_length`` alone (no rotary inertia), or ``density``
    with a ``diameter`` (solid round section) or an ``area`` and ``second_moments`` (keyed like
    ``EI`` by the deflection direction: ``y`` is the moment for bending along y, about z)."""
    p = lambda key: join(path, key)  # noqa: E731
    section_keys = [k for k in ("diameter", "area", "second_moments") if k in d]
    if "mass_per_length" in d:
        for key in [k for k in ("density", *section_keys) if k in d]:
            raise r.fail(p(key), "give either 'mass_per_length' or 'density' with a section, "
                                 "not both")
        return r.number(d["mass_per_length"], p("mass_per_length"), non_negative=True), \
            (0.0, 0.0, 0.0)
    if "density" not in d:
        for key in section_keys:
            raise r.fail(p(key), "a section gives the rod a mass only with 'density' [kg/m^3]")
        return 0.0, (0.0, 0.0, 0.0)
    density = r.number(d["density"], p("density"), non_negative=True)
    if "diameter" in d:
        for key in ("area", "second_moments"):
            if key in d:
                raise r.fail(p(key), "give either 'diameter' or 'area' with 'second_moments', "
                                     "not both")
        diameter = r.number(d["diameter"], p("diameter"), positive=True)
        if diameter > 1e3:
            raise r.fail(p("diameter"), f"must be at most 1000 m, got {diameter:g}")
        area = math.pi * diameter**2 / 4.0
        moment_y = moment_z = math.pi * diameter**4 / 64.0
    elif "area" in d and "second_moments" in d:
        area = r.number(d["area"], p("area"), positive=True)
        moments = r.mapping(d["second_moments"], p("second_moments"), {"y", "z"}, {"y", "z"})
        moment_y = r.number(moments["y"], join(p("second_moments"), "y"), positive=True)
        moment_z = r.number(moments["z"], join(p("second_moments"), "z"), positive=True)
    else:
        raise r.fail(p("density"), "needs a section: 'diameter' [m], or 'area' [m^2] with "
                                   "'second_moments' {y, z} [m^4]")
    # the section turns about z under a y deflection's slope, about y under a z deflection's
    values = (density * area, density * (moment_y + moment_z), density * moment_z,
              density * moment_y)
    if not all(math.isfinite(v) for v in values):
        raise r.fail(p("density"), "the rod's mass or rotary inertia per length is not a "
                                   "finite number (check the density and section)")
    return values[0], (values[1], values[2], values[3])

