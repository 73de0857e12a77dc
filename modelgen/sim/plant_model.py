"""The plant as another model than the controller's (``modelgen simulate --plant``,
``--plant-field``, ``--plant-elements``).

The controller is derived from the arm file; the plant from another description of the same
arm (same joint names; other or more elastic coordinates allowed) or from the arm file put in
another elastic field (:func:`~modelgen.model.fields.arm_with_field`). What the controller
senses of the plant is mapped by name (:func:`sensor_map`): the joint angles by joint name;
a deflection by its name where the plant has that coordinate, else by the tip deflection it
means (a link's tip deflection along y or z, or its twist: the plant link of the same name's
tip node ``u_y``, ``u_z``, ``r_x``, which the beam field names after the link's
``deflections``); the contact force as it is. :class:`MappedController` feeds the
controller through the map and returns its commands in the plant's joint order.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ModelgenError
from ..model.arm import Arm, load_arm
from ..model.elements import (
    MAX_BEAM_ELEMENTS,
    ElasticLink,
    beam_coordinate_names,
    interior_coordinates,
)
from ..model.fields.registry import arm_with_field
from .fields import field_label
from .report import coordinate_units
from .simulate import Controller


def plant_arm(arm: Arm, *, plant: str | Path | None = None, field: str | None = None,
              elements: int | None = None) -> Arm | None:
    """The plant's description: ``plant`` (a file; else ``arm``) in ``field`` (None: its own)
    with ``elements`` beam elements per rod with mass (only with ``field="beam"``); None when
    no option is given (the plant is the controller's model). Raises :class:`ModelgenError`
    (one line) for a bad option (an unknown field: :func:`arm_with_field`'s ArmError)."""
    if plant is None and field is None and elements is None:
        return None
    if elements is not None and field != "beam":
        raise ModelgenError("--plant-elements: only with --plant-field beam")
    out = load_arm(plant) if plant is not None else arm
    if field is not None:
        out = arm_with_field(out, field)
    if elements is not None:
        out = with_elements(out, elements)
    return out


def plant_from_data(controller: Arm, plant: Mapping[str, Any]) -> Arm:
    """A plant given as plain data (a sweep case's: ``{"arm": description, "source": its
    file, "field": None or a field, "elements": None or a count}``) read and put in its field
    (:func:`plant_arm`), checked to have the joints ``controller`` senses
    (:func:`sensor_map`). Raises a one-line :class:`ModelgenError`."""
    from ..model.arm import arm_from_dict

    arm = arm_from_dict(plant["arm"], source=str(plant["source"]))
    out = plant_arm(arm, field=plant["field"], elements=plant["elements"]) or arm
    sensor_map(controller, out)
    return out


def with_elements(arm: Arm, elements: int) -> Arm:
    """``arm`` with ``elements`` beam elements on every beam-field rod with mass, its nodes'
    coordinates renamed to match (as :func:`~modelgen.model.elements.elastic_link_in_field`
    names them; a link reduced to ``modes`` keeps them). Raises :class:`ModelgenError` for a
    count out of 1 .. :data:`MAX_BEAM_ELEMENTS`, fewer interior coordinates than a link's
    ``modes`` or an arm without such a rod."""
    if not 1 <= elements <= MAX_BEAM_ELEMENTS:
        raise ModelgenError(f"--plant-elements: expected 1 .. {MAX_BEAM_ELEMENTS} elements per "
                            f"link, got {elements}")
    if not any(link.has_beam_nodes for link in arm.elastic_links):
        raise ModelgenError(f"--plant-elements: {arm.name} has no rod with mass in the beam "
                            "field (a massless rod's one element is exact)")

    def link_with(link: ElasticLink) -> ElasticLink:
        most = interior_coordinates(elements)
        if link.modes is not None and link.modes > most:
            raise ModelgenError(f"--plant-elements: {link.name} keeps modes: {link.modes}, more "
                                f"than the {most} clamped modes of {elements} element(s)")
        names = beam_coordinate_names(link.name, link.named_deflections, elements, link.twist,
                                      link.modes)
        return replace(link, elements=elements, deflections=names)

    return replace(arm, chain=tuple(link_with(e) if isinstance(e, ElasticLink)
                                    and e.has_beam_nodes else e for e in arm.chain))


@dataclass(frozen=True)
class SensorMap:
    """Where each controller input is in the plant's coordinates: ``joints`` (the plant's
    index of each controller joint), ``deflections`` (the plant's deflection index of each
    controller deflection), ``lines`` (one per input, ``dz3 <- dz3 [m]``)."""

    joints: tuple[int, ...]
    deflections: tuple[int, ...]
    lines: tuple[str, ...]

    def text(self) -> str:
        """The mapping, one line per controller input."""
        return "\n".join(self.lines)


def sensor_map(controller: Arm, plant: Arm) -> SensorMap:
    """The map from ``plant``'s coordinates to what the controller derived from
    ``controller`` senses (see the module). Raises :class:`ModelgenError` (one line) for a
    joint one arm lacks, or a controller input the plant cannot provide."""
    missing = [j for j in controller.joint_names if j not in plant.joint_names]
    extra = [j for j in plant.joint_names if j not in controller.joint_names]
    if missing or extra:
        parts = ([f"lacks the joint{'s' if len(missing) > 1 else ''} {', '.join(missing)}"]
                 if missing else []) + (
            [f"has the joint{'s' if len(extra) > 1 else ''} {', '.join(extra)} that "
             f"{controller.name} lacks"] if extra else [])
        raise ModelgenError(f"the plant {plant.name} {' and '.join(parts)}: the plant must "
                            f"have the controller's joints {', '.join(controller.joint_names)}")
    units = coordinate_units(controller)
    joints = tuple(plant.joint_names.index(j) for j in controller.joint_names)
    lines = [f"{j} <- {j} [{units[j]}]" for j in controller.joint_names]
    deflections = []
    for name in controller.deflection_names:
        source, how = _source(controller, plant, name)
        deflections.append(plant.deflection_names.index(source))
        lines.append(f"{name} <- {source}{how} [{units[name]}]")
    return SensorMap(joints, tuple(deflections), tuple(lines))


def _source(controller: Arm, plant: Arm, name: str) -> tuple[str, str]:
    """The plant coordinate that gives the controller's deflection ``name``, and how (empty:
    by name)."""
    if name in plant.deflection_names:
        return name, ""
    link = next(x for x in controller.elastic_links if name in x.deflections)
    k = link.deflections.index(name)
    meaning = (f"u_{link.bending[k]}" if k < len(link.bending)
               else "r_x" if k == len(link.bending) and link.twist else None)
    other = next((x for x in plant.elastic_links if x.name == link.name), None)
    source = None
    if other is not None and meaning == "r_x" and other.twist:
        source = other.named_deflections[len(other.bending)]
    elif other is not None and meaning is not None and meaning[2:] in other.bending:
        source = other.named_deflections[other.bending.index(meaning[2:])]
    if source is None:
        raise ModelgenError(
            f"the plant {plant.name} cannot provide the controller's input {name}"
            + (f" ({link.name}'s tip {meaning})" if meaning else " (a beam node's coordinate)")
            + (f": it has no elastic link {link.name}" if other is None else ""))
    return source, f" ({link.name} tip node {meaning})"


def sensed_indices(n_joints: int, n: int, sensors: SensorMap | None
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Where the controller's joints and deflections are in a plant's joint and deflection
    vectors (``n_joints`` joints, ``n`` coordinates), and the order that puts the controller's
    commands in the plant's joint order: identities without ``sensors`` (the plant is the
    controller's model)."""
    if sensors is None:
        joints, deflections = np.arange(n_joints), np.arange(n - n_joints)
    else:
        joints = np.asarray(sensors.joints, dtype=int)
        deflections = np.asarray(sensors.deflections, dtype=int)
    return joints, deflections, np.argsort(joints)


class MappedController:
    """``controller`` (derived from another model) fed the plant's sensed joint angles and
    deflections through ``sensors``; its commands [rad/s] returned in the plant's joint
    order."""

    def __init__(self, controller: Controller, sensors: SensorMap) -> None:
        self.controller = controller
        self.sensors = sensors
        n_joints = len(sensors.joints)
        self._joints, self._deflections, self.order = sensed_indices(
            n_joints, n_joints + len(sensors.deflections), sensors)

    def reset(self, theta: np.ndarray, e: np.ndarray) -> None:
        self.controller.reset(*self._sensed(theta, e))

    def step(self, t: float, theta: np.ndarray, e: np.ndarray, f_n: float, p_d: np.ndarray,
             f_d: float) -> np.ndarray:
        u = np.asarray(self.controller.step(t, *self._sensed(theta, e), f_n, p_d, f_d),
                       dtype=float).reshape(-1)
        return u[self.order]

    def _sensed(self, theta: np.ndarray, e: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return theta[self._joints], e[self._deflections]  # fancy indexing copies


def models_text(controller: Arm, controller_path: str | Path, plant: Arm,
                plant_path: str | Path | None, sensors: SensorMap) -> str:
    """The report's section naming both models and the map between them."""
    return "\n".join([
        f"- controller: {controller.name} ({Path(controller_path).name}), field "
        f"{field_label(controller)}, {len(controller.coordinates)} coordinates",
        f"- plant: {plant.name} ({Path(plant_path or controller_path).name}), field "
        f"{field_label(plant)}, {len(plant.coordinates)} coordinates "
        f"({len(plant.deflection_names)} elastic)",
        "", "The runs' CSV, figures and plots are the plant's coordinates; the static "
        "settled force is the plant's equilibrium under the law. What the controller senses "
        "of the plant (the contact force as it is):", "",
        "```", sensors.text(), "```"])


__all__ = ["MappedController", "SensorMap", "models_text", "plant_arm", "plant_from_data",
           "sensed_indices", "sensor_map", "with_elements"]
