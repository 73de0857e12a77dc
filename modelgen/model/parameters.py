"""Physical parameters as named symbols: the description with its numbers replaced.

:func:`parameterise` turns an :class:`~modelgen.model.arm.Arm` into a copy whose physical data
(masses, lengths, rigidities, drive inertias, the gravity magnitude, positions, inertias,
angles that are not multiples of 90 degrees) are SymPy symbols, with a table of their values.
The walk of :mod:`modelgen.model.kinematics` runs on that copy unchanged (it takes any scalar
that supports ``+ - *``), so the SymPy equations come out in named parameters (``m_link3``,
``l_e_link3``, ``EI_y_link3``, ``J_theta1``, ``g`` ...) and simplify like textbook entries.

What is structure stays a number, exactly: unit axes, zeros (a massless tip, a zero offset
component), fixed angles that are multiples of pi/2 (the walk snaps their cosines and sines
onto 0 and +-1), the gravity direction. :func:`exact_numbers` then turns every float left in the
equations (the ``3/2`` of a cantilever's tip slope, the ``2`` of a Coriolis term, an axis
component) into an exact SymPy number of the data's precision, so that nothing blocks a
cancellation; a number computed from the data (not one of its values) stays a float.

Names follow ``<quantity>_<owner>``: ``m_`` mass [kg], ``l_`` length [m], ``l_e_`` elastic
length [m], ``EI_y_``/``EI_z_`` flexural rigidity [N m^2], ``GJ_`` torsional rigidity
[N m^2], ``J_`` drive inertia [kg m^2, or kg for a prismatic joint], ``I_xx_`` ... rotary
inertia [kg m^2], ``x_``/``y_``/``z_`` a position component [m], ``phi_`` a fixed angle [rad],
``s_`` a fixed prismatic position [m], ``b_`` joint damping, ``mu_`` and ``rho_I_x_`` ... an
elastic rod's mass and rotary inertia per length [kg/m, kg m], ``zeta_`` a damping ratio,
``beta_`` a stiffness-proportional damping time [s]; ``g`` is the gravity magnitude
[m/s^2]. Offsets,
which have no name, are numbered along the chain (``x_offset1``); the base and the
end-effector point are ``base`` and ``ee``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from functools import lru_cache
from typing import TYPE_CHECKING, Any

from ..errors import ArmError
from .arm import Arm
from .elements import ElasticLink, Joint, Offset, PointMass, RigidBody

if TYPE_CHECKING:  # pragma: no cover
    import sympy as sp

_AXES = "xyz"
#: Largest denominator an exact number of the data's precision may have (data carry at most a
#: few significant digits; a float beyond this is written through its shortest decimal form).
MAX_DENOMINATOR = 10**6


@dataclass(frozen=True)
class Parameter:
    """One named physical parameter: its symbol, value, unit and what it is."""

    symbol: sp.Symbol
    value: float
    unit: str
    meaning: str

    @property
    def name(self) -> str:
        return self.symbol.name


@dataclass(frozen=True)
class ParameterisedArm:
    """An arm whose physical numbers are symbols (:attr:`arm`, for the SymPy walk only: not a
    valid description for numeric use) and the table of those symbols (:attr:`parameters`,
    in chain order)."""

    arm: Arm
    parameters: tuple[Parameter, ...]

    @property
    def values(self) -> dict[sp.Symbol, float]:
        """Symbol -> value [SI]."""
        return {p.symbol: p.value for p in self.parameters}


#: The fields of each element type that :func:`parameterise` handles (as data or as
#: structure: names, axes, flags, the limits the equations do not use); an element of another
#: type, or with a field not listed, is refused rather than left with numbers in it.
_KNOWN_FIELDS: dict[type, set[str]] = {
    Joint: {"name", "axis", "fixed_angle", "drive_inertia", "kind", "fixed_position", "lower",
            "upper", "velocity_limit", "effort_limit", "damping", "friction"},
    Offset: {"translation", "axis", "angle"},
    ElasticLink: {"name", "length", "elastic_length", "EI", "tip_mass", "deflections",
                  "bending", "GJ", "twist", "slope_coupling", "tip_inertia", "mass_per_length",
                  "rod_inertia", "damping_ratio", "rayleigh_beta", "field", "elements",
                  "modes"},
    PointMass: {"name", "mass", "position"},
    RigidBody: {"name", "mass", "com", "inertia"},
}


class _Table:
    """Collects parameters, refusing a name given twice or one that is a coordinate's."""

    def __init__(self, arm: Arm):
        self.taken = {c: "a coordinate" for c in arm.coordinates}
        self.taken.update({f"{c}_dot": "a coordinate rate" for c in arm.coordinates})
        self.source = arm.source
        self.parameters: list[Parameter] = []

    def add(self, name: str, value: float, unit: str, meaning: str, *,
            positive: bool = False) -> Any:
        """The symbol ``name`` standing for ``value`` (returned unchanged when it is 0:
        structure, not data)."""
        import sympy as sp

        if value == 0:
            return value
        if name in self.taken:
            raise ArmError(f"symbolic parameters: the name {name!r} of the {meaning} is "
                           f"already {self.taken[name]}; rename that element", source=self.source)
        self.taken[name] = f"the parameter of the {meaning}"
        symbol = sp.Symbol(name, positive=True) if positive else sp.Symbol(name, real=True)
        self.parameters.append(Parameter(symbol, float(value), unit, meaning))
        return symbol

    def vector(self, values: tuple[float, ...], owner: str, what: str) -> tuple[Any, ...]:
        return tuple(self.add(f"{a}_{owner}", v, "m", f"{a} of {what}")
                     for a, v in zip(_AXES, values, strict=True))

    def inertia(self, rows: Any, owner: str, what: str) -> tuple[tuple[Any, ...], ...]:
        out = [[rows[i][j] for j in range(3)] for i in range(3)]
        for i in range(3):
            for j in range(i, 3):
                symbol = self.add(f"I_{_AXES[i]}{_AXES[j]}_{owner}", rows[i][j], "kg m^2",
                                  f"inertia {_AXES[i]}{_AXES[j]} of {what}",
                                  positive=i == j)
                out[i][j] = out[j][i] = symbol
        return tuple(tuple(row) for row in out)

    def angle(self, angle: float, name: str, what: str) -> Any:
        """A fixed angle: kept as the number when it is a multiple of pi/2 (structure)."""
        quarter = angle / (math.pi / 2)
        if abs(quarter - round(quarter)) < 1e-12:
            return angle
        return self.add(name, angle, "rad", what)


def parameterise(arm: Arm) -> ParameterisedArm:
    """The arm with its physical numbers replaced by named symbols, and their table.

    Raises :class:`ArmError` when a parameter's name clashes (with a coordinate or another
    parameter) and when the chain holds an element type this module does not know (rather
    than leaving its numbers in the equations)."""
    table = _Table(arm)
    gravity: tuple[Any, ...] = arm.gravity
    magnitude = math.sqrt(sum(v * v for v in arm.gravity))
    if magnitude > 0:
        g = table.add("g", magnitude, "m/s^2", "gravity magnitude", positive=True)
        gravity = tuple(g * exact_number(v / magnitude) if v else 0.0 for v in arm.gravity)
    base_translation = table.vector(arm.base_translation, "base", "the base translation")
    base_angle = table.angle(arm.base_angle, "phi_base", "base rotation angle")
    chain = []
    offsets = 0
    for i, element in enumerate(arm.chain):
        known = _KNOWN_FIELDS.get(type(element))
        unknown = None if known is None else {f.name for f in fields(element)} - known
        if known is None or unknown:
            what = (f"a {type(element).__name__} element is" if known is None else
                    f"the fields {', '.join(sorted(unknown or ()))} are")
            raise ArmError(f"symbolic parameters: {what} not known to the parameteriser "
                           "(derive with symbolic_parameters=False)", source=arm.source,
                           field=f"chain[{i}]")
        if isinstance(element, ElasticLink) and element.modes is not None:
            raise ArmError("symbolic parameters: a link reduced to modes ('modes') has a "
                           "numeric basis (derive with symbolic_parameters=False)",
                           source=arm.source, field=f"chain[{i}].modes")
        if type(element) is Joint:
            chain.append(_joint(table, element))
        elif type(element) is Offset:
            offsets += 1
            owner = f"offset{offsets}"
            chain.append(replace(
                element,
                translation=table.vector(element.translation, owner, f"offset {offsets}"),
                angle=table.angle(element.angle, f"phi_{owner}",
                                  f"rotation angle of offset {offsets}")))
        elif type(element) is ElasticLink:
            if getattr(element, "field", "cantilever") != "cantilever":
                raise ArmError(f"symbolic parameters: elastic link {element.name} uses the "
                               f"{element.field} field, which is numeric; they cover the "
                               "cantilever field (derive with symbolic_parameters=False)",
                               source=arm.source, field=f"chain[{i}].field")
            chain.append(_elastic_link(table, element))
        elif type(element) is PointMass:
            chain.append(replace(
                element,
                mass=table.add(f"m_{element.name}", element.mass, "kg",
                               f"mass of {element.name}", positive=True),
                position=table.vector(element.position, element.name,
                                      f"the position of {element.name}")))
        elif type(element) is RigidBody:
            chain.append(replace(
                element,
                mass=table.add(f"m_{element.name}", element.mass, "kg",
                               f"mass of {element.name}", positive=True),
                com=table.vector(element.com, element.name, f"the centre of mass of "
                                 f"{element.name}"),
                inertia=table.inertia(element.inertia, element.name, element.name)))
    end_effector = table.vector(arm.end_effector, "ee", "the end-effector point")
    walked = replace(arm, gravity=gravity, base_translation=base_translation,
                     base_angle=base_angle, chain=tuple(chain), end_effector=end_effector)
    return ParameterisedArm(walked, tuple(table.parameters))


def _joint(table: _Table, joint: Joint) -> Joint:
    prismatic = joint.kind == "prismatic"
    changes: dict[str, Any] = {}
    if joint.is_coordinate:
        changes["drive_inertia"] = table.add(
            f"J_{joint.name}", joint.drive_inertia, "kg" if prismatic else "kg m^2",
            f"drive inertia of {joint.name}", positive=True)
    elif joint.fixed_angle is not None:
        changes["fixed_angle"] = table.angle(joint.fixed_angle, f"phi_{joint.name}",
                                             f"fixed angle of {joint.name}")
    elif joint.fixed_position is not None:
        changes["fixed_position"] = table.add(f"s_{joint.name}", joint.fixed_position, "m",
                                              f"fixed position of {joint.name}")
    if joint.is_coordinate and joint.damping:
        changes["damping"] = table.add(f"b_{joint.name}", joint.damping,
                                       "N s/m" if prismatic else "N m s/rad",
                                       f"damping of {joint.name}", positive=True)
    return replace(joint, **changes)


def _elastic_link(table: _Table, link: ElasticLink) -> ElasticLink:
    name = link.name
    EI = tuple((d, table.add(f"EI_{d}_{name}", v, "N m^2",
                             f"flexural rigidity of {name} ({d} deflection)", positive=True))
               for d, v in link.EI)
    GJ = link.GJ
    if link.twist and GJ is not None:
        GJ = table.add(f"GJ_{name}", GJ, "N m^2", f"torsional rigidity of {name}",
                       positive=True)
    return replace(
        link,
        length=table.add(f"l_{name}", link.length, "m", f"length of {name}", positive=True),
        elastic_length=table.add(f"l_e_{name}", link.elastic_length, "m",
                                 f"elastic length of {name}", positive=True),
        EI=EI, GJ=GJ,
        tip_mass=table.add(f"m_{name}", link.tip_mass, "kg", f"tip mass of {name}",
                           positive=True),
        tip_inertia=(None if link.tip_inertia is None
                     else table.inertia(link.tip_inertia, name, f"the tip of {name}")),
        mass_per_length=table.add(f"mu_{name}", link.mass_per_length, "kg/m",
                                  f"mass per length of {name}", positive=True),
        rod_inertia=tuple(table.add(f"rho_I_{a}_{name}", v, "kg m",
                                    f"rod inertia per length of {name} about {a}",
                                    positive=True)
                          for a, v in zip(_AXES, link.rod_inertia, strict=True)),
        damping_ratio=_optional(table, f"zeta_{name}", link.damping_ratio, "1",
                                f"damping ratio of {name}"),
        rayleigh_beta=_optional(table, f"beta_{name}", link.rayleigh_beta, "s",
                                f"stiffness-proportional damping of {name}"))


def _optional(table: _Table, name: str, value: float | None, unit: str, meaning: str) -> Any:
    """The symbol of an optional positive parameter (None and 0 stay as they are)."""
    return None if value is None else table.add(name, value, unit, meaning, positive=True)


# ---- exact numbers --------------------------------------------------------------------------


@lru_cache(maxsize=4096)
def exact_number(x: float) -> sp.Expr:
    """``x`` as an exact SymPy number: a rational of the data's precision (1.5 -> 3/2,
    0.359 -> 359/1000), else the square root of one that it equals to double precision
    (0.7071... -> sqrt(2)/2, from a normalised axis); any other number (one computed from the
    data, such as a damping coefficient from a natural frequency) stays a float, which views
    print rounded."""
    import sympy as sp

    if x == int(x):
        return sp.Integer(int(x))
    decimal = sp.Rational(repr(float(x)))
    if decimal.q <= MAX_DENOMINATOR:
        return decimal
    square = sp.Rational(x * x).limit_denominator(MAX_DENOMINATOR)
    if abs(float(square) - x * x) <= 4e-16 * x * x:
        return sp.sqrt(square) if x > 0 else -sp.sqrt(square)
    return sp.Float(x)


def exact_numbers(expr: sp.Expr) -> sp.Expr:
    """``expr`` with every float of the data's precision replaced by :func:`exact_number` of
    it."""
    import sympy as sp

    floats = expr.atoms(sp.Float)
    if not floats:
        return expr
    return expr.xreplace({f: exact_number(float(f)) for f in floats})
