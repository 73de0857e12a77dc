"""Import a robot's URDF as a modelgen arm description, with elastic links from a side file.

The URDF gives the tree of links and joints and the rigid-body data; a small YAML side file
(the *flex file*) says which links are elastic and how. :func:`import_urdf` returns a plain
description (a dict, loadable with :func:`modelgen.arm_from_dict`);
:func:`~modelgen.model.urdf_write.write_arm_yaml` writes it, and :func:`import_urdf_file` does
both (``modelgen import-urdf``). Only the URDF is read: meshes (``package://`` or not) are
never opened, since nothing of the model depends on them.

The import's parts: :mod:`~modelgen.model.urdf_xml` reads the XML,
:mod:`~modelgen.model.urdf_tree` picks the chain out of the tree,
:mod:`~modelgen.model.urdf_flex` reads the flex file, :mod:`~modelgen.model.urdf_build` turns
the chain into elements (merging the branches), :mod:`~modelgen.model.urdf_write` writes the
arm file; :mod:`~modelgen.model.urdf_read` holds the error, the geometry and the mass
properties they share.

What the import keeps and how (all SI: m, kg, rad, kg m^2)
-----------------------------------------------------------
* **The chain.** The serial chain from ``base`` (default: the tree's root link) to ``tip``
  (which may be left out when the tree has a single end link) is picked out of the tree. Its
  ``revolute`` and ``continuous`` joints become revolute ``joint`` elements, its
  ``prismatic`` joints ``kind: prismatic`` ones (a coordinate each, in chain order); its
  ``fixed`` joints fold into the offsets and bodies around them. A ``floating``, ``planar``
  or mimic joint on the chain is an error.
* **Branches.** Every link below the base that is not on the chain (a gripper, fingers, a
  camera frame, links past the tip) is locked with all its joints at their neutral position
  (0) and its mass and inertia are added to the chain link it hangs on (a note names them), so
  that the model is the whole tree's with those joints locked. Links that are not below the
  base (e.g. a ``world`` link above it) are the world the arm stands in: the base's placement
  in the root frame (at the joints' neutral positions) becomes the description's ``base``.
* **Joint origins.** A URDF joint origin is ``T = Trans(xyz) Rot(rpy)`` with the fixed-axis
  roll-pitch-yaw rotation ``R = Rz(yaw) Ry(pitch) Rx(roll)``; the origins between two moving
  joints, composed, become one ``offset`` element: the translation, then the single axis-angle
  rotation equal to the composed rotation. A joint then moves about (along) its ``axis``
  (default ``[1, 0, 0]``) in that frame.
* **Limits, damping, friction.** ``<limit>`` becomes the joint's ``limits`` (``lower`` and
  ``upper`` unless the joint is continuous or they are equal, ``velocity`` and ``effort`` where
  positive); ``<dynamics>`` its ``damping`` and ``friction``. Non-standard ``<dynamics>``
  attributes (e.g. a joint stiffness ``K``) and the transmissions' mechanical reductions are
  not modelled and are reported (the reflected rotor inertia is the flex file's
  ``drive_inertia``); ``<safety_controller>`` and ``<calibration>`` are not used.
* **Rigid bodies.** Each rigid piece between two moving joints (the links joined by fixed
  joints and the branches hanging on them) becomes one ``body`` element with its mass, centre
  of mass and full inertia tensor (parallel-axis theorem, rotated into the piece's frame),
  named after its first link with mass. Pieces without mass or inertia are left out.
* **Elastic links** (those the flex file names; a link on the chain with a child joint on the
  chain). The link runs from its frame's origin to its child joint's origin ``d`` (any
  direction): the import turns the frame by the smallest rotation ``R_a`` that takes its x axis
  onto ``d``, puts an ``elastic_link`` of length ``|d|`` there and turns back by ``R_a^T``, so
  the rest of the chain is unchanged at zero deflection. The bending directions y and z are
  those of the turned frame (``R_a`` times the link frame's y and z axes). The link's own mass
  and inertia stay a rigid body where the URDF puts them; the tip station carries only the
  flex file's ``tip_mass`` (default 0) and ``tip_inertia`` (default none), e.g. a motor at the
  far end.
* **Gravity** is ``[0, 0, -9.81]`` in the root link's frame (the ROS convention, z up) unless
  the flex file gives ``gravity``. The end-effector is the origin of the tip link's frame.

**Numbers written.** :func:`~modelgen.model.urdf_write.write_arm_yaml` (and so ``modelgen
import-urdf``) writes every number rounded to
:data:`~modelgen.model.urdf_read.SIGNIFICANT_DIGITS` (12) significant digits: what the import
computes differs between CPUs in the last bits, and rounded it does not, so a rerun on any
machine writes the same file. A written value is within 5e-13 of itself relative to the
import's (:func:`import_urdf` returns the values unrounded); compare an arm read back with a
fresh import within a tolerance (:func:`modelgen.model.arm.mechanical_differences`), not by
fingerprint.

Names become identifiers in emitted code: characters other than ASCII letters, digits and
``_`` are replaced by ``_``, a name that is a keyword, reserved or already used gets a suffix,
and every such change is logged. The body of a piece named after an elastic link is named
``<link>_rigid``.

The flex file
-------------
::

    elastic_links:              # required (may be empty: {}): URDF link name -> parameters
      upper_arm:
        elastic_length: 0.32    # m, required (<= the distance to the child joint)
        EI: 250.0               # N m^2, required; or {y: ..., z: ...}
        GJ: 190.0               # N m^2, needed with twist: true
        twist: false
        slope_coupling: true
        bending: [y, z]
        tip_mass: 0.0           # kg, a lumped mass at the link tip (default 0)
        tip_inertia: [0, 0, 0]  # kg m^2, its rotary inertia (default none)
        deflections: [dy_upper, dz_upper]
    gravity: [0, 0, -9.81]      # optional, m/s^2 in the root link's frame
    drive_inertia: {joint1: 0.05}   # optional, kg m^2 (kg) per moving joint of the chain

The meaning of the per-link keys is that of ``docs/arm-format.md``. Unknown keys are errors.
"""

from __future__ import annotations

import logging
import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..errors import ArmError
from .arm import arm_from_dict
from .urdf_build import ChainBuilder
from .urdf_flex import Flex
from .urdf_read import UrdfError, clean, plain
from .urdf_tree import MOVING, ChainSelection, select_chain
from .urdf_write import printable, write_arm_yaml
from .urdf_xml import UrdfExtras, parse_urdf

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class UrdfImport:
    """An imported description and the notes on what the import did with the tree (branches
    merged, links left out, data not modelled), one line each."""

    description: dict[str, Any]
    notes: tuple[str, ...]


def import_urdf(urdf_path: str | Path,
                flex_path_or_mapping: str | Path | Mapping[str, Any] | None = None, *,
                tip: str | None = None, base: str | None = None,
                name: str | None = None) -> dict[str, Any]:
    """Build a modelgen arm description from a URDF and a flex file.

    Parameters
    ----------
    urdf_path : str or Path
        The URDF file.
    flex_path_or_mapping : str, Path, Mapping or None
        The flex file (YAML), or its content as a mapping; None (or ``{"elastic_links": {}}``)
        imports every link as rigid. See the module docstring for the format.
    tip : str, optional
        The URDF link that ends the chain (its origin is the end-effector); needed when the
        tree below ``base`` has more than one end link.
    base : str, optional
        The URDF link the chain starts from (default: the tree's root).
    name : str, optional
        The arm's name (default: the URDF robot's name, made an identifier).

    Returns
    -------
    dict
        A plain description (YAML-serialisable), already validated with
        :func:`modelgen.arm_from_dict`. Coordinates: the chain's moving joints in order, then
        the elastic links' deflections. The notes of :func:`read_urdf` are logged (INFO).

    Raises
    ------
    UrdfError
        An unreadable or invalid URDF, two links or two joints of one name, an unknown tip
        or base, a tree without ``tip``, a
        floating/planar/mimic joint on the chain, no moving joint, an elastic link off the
        chain or without length, or a flex file with an unknown key, a link the URDF does not
        have, or an invalid value (named by its field path, e.g.
        ``elastic_links.forearm.elastic_length``).
    """
    result = read_urdf(urdf_path, flex_path_or_mapping, tip=tip, base=base, name=name)
    for note in result.notes:
        log.info("%s", note)
    return result.description


def read_urdf(urdf_path: str | Path,
              flex_path_or_mapping: str | Path | Mapping[str, Any] | None = None, *,
              tip: str | None = None, base: str | None = None,
              name: str | None = None) -> UrdfImport:
    """:func:`import_urdf`, returning the notes beside the description (see there)."""
    urdf_path = Path(urdf_path)
    source = str(urdf_path)
    robot, extras = parse_urdf(urdf_path)
    chain = select_chain(robot, source, tip=tip, base=base)
    if not any(j.type in MOVING for j in chain.joints):
        raise UrdfError(f"the chain from {chain.base!r} to {chain.tip!r} has no revolute, "
                        "continuous or prismatic joint (an arm needs one moving joint)",
                        source=source)
    flex = Flex.read(flex_path_or_mapping, robot, chain)
    builder = ChainBuilder(robot, chain, flex, source)
    arm_name = builder.names.claim(name or robot.name or urdf_path.stem, "robot", "arm")
    builder.build()
    _report_extras(extras, chain, builder.notes)
    description: dict[str, Any] = {
        "name": arm_name,
        "description": (f"imported from the URDF {urdf_path.name} (robot {robot.name!r}, "
                        f"chain {chain.base!r} to {chain.tip!r})"
                        + (f" with the flex file {Path(flex.source).name}" if flex.source
                           else "")),
        "gravity": flex.gravity,
    }
    if builder.base_offset is not None:
        description["base"] = builder.base_offset
    description["chain"] = builder.chain
    description["end_effector"] = {"point": [clean(v) for v in builder.end_effector]}
    description = plain(description)
    _validate(description, builder.origin_of, builder.urdf_of, flex.source, source)
    return UrdfImport(description, tuple(builder.notes))


def _report_extras(extras: UrdfExtras, chain: ChainSelection, notes: list[str]) -> None:
    """Warn about the chain joints' non-standard dynamics and transmission reductions other
    than 1; note reductions of 1 (none is modelled)."""
    on_chain = [j.name for j in chain.joints if j.type in MOVING]
    dynamics = [f"{name} ({', '.join(f'{k}={v}' for k, v in sorted(attrs.items()))})"
                for name in on_chain if (attrs := extras.dynamics.get(name))]
    if dynamics:
        log.warning("joint <dynamics> attributes that are not standard URDF are not modelled "
                    "(a joint stiffness K, say, would be an elastic joint): %s",
                    "; ".join(dynamics))
    reductions = {name: extras.reductions[name] for name in on_chain
                  if name in extras.reductions}
    unit = all(f is not None and _is_one(f) for fs in reductions.values() for f in fs)
    if reductions:
        shown = ", ".join(f"{name} ({'/'.join(f or '?' for f in fs)})"
                          for name, fs in reductions.items())
        text = ("transmission reductions are not modelled (give the reflected rotor inertia "
                f"as drive_inertia in the flex file): {shown}")
        if unit:
            notes.append(text)
        else:
            log.warning("%s", text)


def _is_one(text: str) -> bool:
    try:
        return float(text) == 1.0
    except ValueError:
        return False


def _validate(description: dict[str, Any], origin_of: dict[int, str], urdf_of: dict[int, str],
              flex_source: str | None, urdf_source: str) -> None:
    """Run the description through :func:`arm_from_dict`, naming the flex field or the URDF
    part on error."""
    try:
        arm_from_dict(description)
    except ArmError as exc:
        field = exc.field or ""
        match = re.match(r"chain\[(\d+)\](?:\.(.*))?\Z", field)
        index = int(match.group(1)) if match else -1
        rest = match.group(2) if match else None
        if index in origin_of:
            is_joint = description["chain"][index]["type"] == "joint"
            if not is_joint or rest == "drive_inertia":
                where = origin_of[index] if is_joint or not rest else f"{origin_of[index]}.{rest}"
                raise UrdfError(exc.problem, source=flex_source, field=where) from None
        if field == "gravity" or field.startswith("gravity["):
            raise UrdfError(exc.problem, source=flex_source, field=field) from None
        part = f"{urdf_of[index]}{f' ({rest})' if rest else ''}" if index in urdf_of \
            else f"the imported description at {field or 'the top'}"
        raise UrdfError(f"{part}: {exc.problem}", source=urdf_source) from None


@dataclass(frozen=True)
class UrdfArmFile:
    """An arm file written by :func:`import_urdf_file`: its ``path`` and the ``summary`` of
    what it holds, one printable line each (the arm, its joints, deflections and bodies, then
    the import's notes)."""

    path: Path
    summary: tuple[str, ...]


def import_urdf_file(urdf_path: str | Path,
                     flex_path_or_mapping: str | Path | Mapping[str, Any] | None,
                     out_path: str | Path, *, force: bool = False, tip: str | None = None,
                     base: str | None = None) -> UrdfArmFile:
    """Import the chain from ``base`` to ``tip`` of ``urdf_path`` with the flex file (None:
    every link rigid; see :func:`import_urdf`) and write it as the arm file ``out_path``
    (:func:`~modelgen.model.urdf_write.write_arm_yaml`, the import's notes at its top): what
    ``modelgen import-urdf`` does.

    Raises :class:`UrdfError` on any problem, including an existing ``out_path`` that
    modelgen did not write, without ``force``.
    """
    result = read_urdf(urdf_path, flex_path_or_mapping, tip=tip, base=base)
    description = result.description
    out = write_arm_yaml(description, out_path, force=force, notes=result.notes)
    arm = arm_from_dict(description)
    bodies = [e for e in description["chain"] if e["type"] == "body"]
    summary = [
        f"wrote {out}: arm {arm.name!r} from {printable(Path(urdf_path).name)}",
        f"  joints      {len(arm.joint_names)}: {', '.join(arm.joint_names)}",
        f"  deflections {len(arm.deflection_names)}: {', '.join(arm.deflection_names) or '-'}",
        f"  bodies      {len(bodies)}: "
        + ", ".join(f"{e['name']} ({e['mass']:.4g} kg)" for e in bodies),
    ]
    summary += [f"  note: {printable(note)}" for note in result.notes]
    return UrdfArmFile(out, tuple(summary))
