"""The variables of a plant's FMU (:mod:`modelgen.sim.fmu_archive`) and its FMI 2.0
``modelDescription.xml``.

The variables are one array indexed by value reference, in blocks (:class:`FmuLayout`):
the joint velocity commands (inputs), what the controller senses and the simulator logs
(outputs: coordinates, their rates, the normal contact force, the end-effector position), and
the numbers a study sweeps (parameters, fixed after initialization: the start state, the servo
gains, the wall's stiffness, friction, friction band, normal and offset). Names follow the
columns of a simulation's CSV (``theta1``, ``dy3_dot``, ``f_n``, ``x``, ``theta1_com``).
"""

from __future__ import annotations

import hashlib
import math
import re
import uuid
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from ..errors import ModelgenError

#: FMI 2.0 base-unit exponents of the units the plant's variables carry.
UNITS: Mapping[str, Mapping[str, int]] = {
    "rad": {"rad": 1}, "rad/s": {"rad": 1, "s": -1}, "m": {"m": 1}, "m/s": {"m": 1, "s": -1},
    "N": {"kg": 1, "m": 1, "s": -2}, "N/m": {"kg": 1, "s": -2},
    "N.m.s/rad": {"kg": 1, "m": 2, "s": -1, "rad": -1}, "N.s/m": {"kg": 1, "s": -1},
}
#: The wall's parameters: (name, unit, description), in the plant's order
#: (:data:`~modelgen.sim.wall.WALL_PARAMETERS`).
WALL_VARIABLES = (
    ("wall_stiffness", "N/m", "penalty stiffness k_e of the wall"),
    ("wall_friction", None, "Coulomb friction coefficient mu"),
    ("wall_friction_band", "m/s", "tangential speed below which friction is linear"),
    ("wall_normal_x", None, "wall normal, x (normalised by the FMU)"),
    ("wall_normal_y", None, "wall normal, y (normalised by the FMU)"),
    ("wall_normal_z", None, "wall normal, z (normalised by the FMU)"),
    ("wall_offset", "m", "the wall is the plane normal . p = offset"),
)
_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]{0,63}")
#: Significant digits of the numbers written into the FMU (start values, parameters).
DIGITS = 12


@dataclass(frozen=True)
class FmuVariable:
    """One scalar Real variable: ``name``, value ``reference``, ``causality`` (input, output,
    parameter), ``variability`` (continuous, fixed), ``unit`` (a key of :data:`UNITS` or
    None), ``start`` (None for an output: calculated) and ``description``."""

    name: str
    reference: int
    causality: str
    variability: str
    unit: str | None
    start: float | None
    description: str

    @property
    def initial(self) -> str | None:
        """FMI 2.0 ``initial``: exact for parameters, calculated for outputs, none for
        inputs."""
        return {"parameter": "exact", "output": "calculated"}.get(self.causality)


@dataclass(frozen=True)
class FmuLayout:
    """The offsets of the variable blocks (value references): the commands first (``nj``,
    from 0), ``q`` and ``qd`` the coordinates and rates (``n`` each), ``f_n``, ``position`` (3),
    ``q0`` and ``qd0`` the start state (``n`` each), ``gains`` the servo gains (``nj``; -1
    when the drive has none), ``wall`` its 7 numbers; ``size`` the number of variables."""

    n: int
    nj: int
    has_gains: bool

    @property
    def q(self) -> int:
        return self.nj

    @property
    def qd(self) -> int:
        return self.nj + self.n

    @property
    def f_n(self) -> int:
        return self.nj + 2 * self.n

    @property
    def position(self) -> int:
        return self.f_n + 1

    @property
    def q0(self) -> int:
        return self.position + 3

    @property
    def qd0(self) -> int:
        return self.q0 + self.n

    @property
    def gains(self) -> int:
        return self.qd0 + self.n if self.has_gains else -1

    @property
    def wall(self) -> int:
        return self.qd0 + self.n + (self.nj if self.has_gains else 0)

    @property
    def size(self) -> int:
        return self.wall + len(WALL_VARIABLES)


def rounded(value: float) -> float:
    """``value`` to :data:`DIGITS` significant digits (what the FMU's files hold, so that
    they do not depend on the last bit of the machine that computed them)."""
    value = float(value)
    if not math.isfinite(value):
        raise ModelgenError(f"a number of the FMU is not finite ({value})")
    return float(f"{value:.{DIGITS}g}") + 0.0


def plant_variables(layout: FmuLayout, *, coordinates: Sequence[str], joints: Sequence[str],
                    units: Mapping[str, str], start_q: Sequence[float],
                    start_qd: Sequence[float], gains: Sequence[float],
                    wall: Sequence[float]) -> list[FmuVariable]:
    """The FMU's variables in value-reference order (see :class:`FmuLayout`); ``units`` the
    unit of each coordinate (``rad`` or ``m``), the start state, gains [N m s/rad] and wall
    numbers the parameters' start values. Raises :class:`ModelgenError` for a name that is
    not an identifier or that two variables would share."""
    out: list[FmuVariable] = []

    def add(name: str, causality: str, unit: str | None, start: float | None,
            description: str) -> None:
        variability = "fixed" if causality == "parameter" else "continuous"
        out.append(FmuVariable(name, len(out), causality, variability, unit,
                               None if start is None else rounded(start), description))

    rate = {"rad": "rad/s", "m": "m/s"}
    for j in joints:
        add(f"{j}_com", "input", rate[units[j]], 0.0, f"velocity command of joint {j}")
    for c in coordinates:
        add(c, "output", units[c], None, f"coordinate {c}")
    for c in coordinates:
        add(f"{c}_dot", "output", rate[units[c]], None, f"rate of coordinate {c}")
    add("f_n", "output", "N", None, "normal contact force")
    for axis in "xyz":
        add(axis, "output", "m", None, f"end-effector position, {axis}")
    for c, value in zip(coordinates, start_q, strict=True):
        add(f"{c}_start", "parameter", units[c], value, f"{c} at the start")
    for c, value in zip(coordinates, start_qd, strict=True):
        add(f"{c}_dot_start", "parameter", rate[units[c]], value, f"rate of {c} at the start")
    if layout.has_gains:
        gain = {"rad": "N.m.s/rad", "m": "N.s/m"}
        for j, value in zip(joints, gains, strict=True):
            add(f"Lambda_{j}", "parameter", gain[units[j]], value,
                f"velocity servo gain of joint {j}")
    for (name, unit, description), value in zip(WALL_VARIABLES, wall, strict=True):
        add(name, "parameter", unit, value, description)
    if len(out) != layout.size:
        raise ModelgenError("the FMU's variables do not fit their layout")  # pragma: no cover
    names = [v.name for v in out]
    for name in names:
        if not _NAME.fullmatch(name):
            raise ModelgenError(f"the FMU variable {name[:70]!r} is not an identifier")
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise ModelgenError(f"two FMU variables would be named {', '.join(twice)}: rename "
                            "the coordinate in the arm file")
    return out


@dataclass(frozen=True)
class DefaultExperiment:
    """The FMU's default experiment: ``start`` and ``stop`` [s], the ``step`` [s] (the
    controller's period) and the integrator's relative ``tolerance``."""

    start: float
    stop: float
    step: float
    tolerance: float


def _text(value: str, limit: int = 400) -> str:
    """``value`` with what XML 1.0 cannot hold (control characters) replaced by spaces, at
    most ``limit`` characters."""
    return "".join(ch if ch.isprintable() else " " for ch in value)[:limit]


def _number(value: float) -> str:
    return repr(rounded(value))


def model_description(identifier: str, variables: Sequence[FmuVariable], *, guid: str,
                      description: str, generator: str, sources: Sequence[str],
                      experiment: DefaultExperiment) -> bytes:
    """The ``modelDescription.xml`` of a co-simulation FMU ``identifier`` (its model
    identifier: a C identifier) with ``variables``, ``guid``, the ``sources`` to compile (file
    names in ``sources/``) and the default ``experiment``. Outputs depend on no input
    directly (the commands act through the integrated state); each output's initial value on
    the start parameters."""
    if not _NAME.fullmatch(identifier):
        raise ModelgenError(f"the FMU's model identifier {identifier[:70]!r} is not a C "
                            "identifier")
    root = ET.Element("fmiModelDescription", {
        "fmiVersion": "2.0", "modelName": identifier, "guid": guid,
        "description": _text(description), "generationTool": _text(generator),
        "variableNamingConvention": "flat", "numberOfEventIndicators": "0"})
    cs = ET.SubElement(root, "CoSimulation", {
        "modelIdentifier": identifier, "canHandleVariableCommunicationStepSize": "true",
        "canInterpolateInputs": "false", "maxOutputDerivativeOrder": "0",
        "canRunAsynchronuously": "false", "canBeInstantiatedOnlyOncePerProcess": "false",
        "canNotUseMemoryManagementFunctions": "false", "canGetAndSetFMUstate": "false",
        "canSerializeFMUstate": "false", "providesDirectionalDerivative": "false"})
    files = ET.SubElement(cs, "SourceFiles")
    for name in sources:
        ET.SubElement(files, "File", {"name": name})
    units = ET.SubElement(root, "UnitDefinitions")
    for unit in sorted({v.unit for v in variables if v.unit is not None}):
        element = ET.SubElement(units, "Unit", {"name": unit})
        ET.SubElement(element, "BaseUnit", {k: str(e) for k, e in UNITS[unit].items()})
    categories = ET.SubElement(root, "LogCategories")
    ET.SubElement(categories, "Category", {"name": "logStatusError",
                                           "description": "errors"})
    ET.SubElement(root, "DefaultExperiment", {
        "startTime": _number(experiment.start), "stopTime": _number(experiment.stop),
        "tolerance": _number(experiment.tolerance), "stepSize": _number(experiment.step)})
    mv = ET.SubElement(root, "ModelVariables")
    for v in variables:
        attributes = {"name": v.name, "valueReference": str(v.reference),
                      "description": _text(v.description), "causality": v.causality,
                      "variability": v.variability}
        if v.initial is not None:
            attributes["initial"] = v.initial
        element = ET.SubElement(mv, "ScalarVariable", attributes)
        real = {} if v.unit is None else {"unit": v.unit}
        if v.start is not None:
            real["start"] = repr(v.start)
        ET.SubElement(element, "Real", real)
    structure = ET.SubElement(root, "ModelStructure")
    outputs = ET.SubElement(structure, "Outputs")
    initial = ET.SubElement(structure, "InitialUnknowns")
    parameters = " ".join(str(v.reference + 1) for v in variables
                          if v.causality == "parameter")
    for v in variables:
        if v.causality == "output":  # indices are 1-based positions in ModelVariables
            ET.SubElement(outputs, "Unknown", {"index": str(v.reference + 1),
                                               "dependencies": ""})
            ET.SubElement(initial, "Unknown", {"index": str(v.reference + 1),
                                               "dependencies": parameters})
    ET.indent(root)
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True) + b"\n"


def guid_of(*parts: bytes) -> str:
    """The FMU's GUID: a UUID made of the SHA-256 of ``parts`` (its description with the
    GUID left out, its sources), so that the same plant gets the same GUID."""
    digest = hashlib.sha256(b"\0".join(parts)).digest()
    return "{" + str(uuid.UUID(bytes=digest[:16])) + "}"


__all__ = ["DIGITS", "UNITS", "WALL_VARIABLES", "DefaultExperiment", "FmuLayout",
           "FmuVariable", "guid_of", "model_description", "plant_variables", "rounded"]
