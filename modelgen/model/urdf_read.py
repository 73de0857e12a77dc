"""What the URDF import computes with: its error (:class:`UrdfError`), the geometry helpers
(roll-pitch-yaw, axis-angle, rigid transforms), the numbers written (:func:`rounded`), the
names made identifiers, and link masses and inertias. The XML is read by
:mod:`modelgen.model.urdf_xml`, the chain picked out of the tree by
:mod:`modelgen.model.urdf_tree`, and :mod:`modelgen.model.urdf` builds an arm description from
them."""

from __future__ import annotations

import keyword
import logging
import math
import re
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import FieldError
from .reader import (
    C_KEYWORDS,
    MAX_NAME_LENGTH,
    PYTHON_SOFT_KEYWORDS,
    RESERVED_NAMES,
)

log = logging.getLogger(__name__)

_IDENTIFIER = re.compile(r"[A-Za-z][A-Za-z0-9_]*\Z")


class UrdfError(FieldError):
    """A URDF or flex file cannot be imported.

    The message names the file, the field or element (e.g. ``elastic_links.forearm.EI``,
    ``joint 'slider'``) and the problem.
    """


# ---- small helpers ------------------------------------------------------------------------------


def rpy_matrix(rpy: Any) -> np.ndarray:
    """The URDF rotation ``R = Rz(yaw) Ry(pitch) Rx(roll)``, shape (3, 3), from
    ``rpy = (roll, pitch, yaw)`` [rad]."""
    r, p, y = (float(v) for v in rpy)
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), \
        math.cos(y), math.sin(y)
    Rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    Ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    Rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    return Rz @ Ry @ Rx


def axis_angle(R: np.ndarray) -> tuple[list[float], float]:
    """A unit axis and an angle in [0, pi] [rad] with ``R = Rot(axis, angle)``; the axis is
    ``[0, 0, 1]`` for the identity."""
    from scipy.spatial.transform import Rotation

    rotvec = Rotation.from_matrix(np.asarray(R, dtype=float)).as_rotvec()
    angle = float(np.linalg.norm(rotvec))
    if angle < 1e-15:
        return [0.0, 0.0, 1.0], 0.0
    return [float(v) for v in rotvec / angle], angle


def vec(values: Any, default: tuple[float, float, float]) -> np.ndarray:
    return np.array(default if values is None else [float(v) for v in values], dtype=float)


def clean(x: float) -> float:
    """``x`` to 15 significant digits, and exact zeros for values at rounding level (keeps the
    written file readable; changes a value by at most 5e-16 of it)."""
    return 0.0 if abs(x) < 1e-15 else float(f"{float(x):.15g}")


#: Significant digits of every number in an arm file that the import writes. The last bits of
#: what the import computes (products of rotations, axis-angle, parallel axes) differ between
#: CPUs (NumPy's and BLAS's vector code paths); rounded to 12 digits, a value moves by at most
#: 5e-13 of itself, and the same URDF and flex file give the same file on any machine (but
#: for a value within a few 1e-16 of a rounding boundary, about one in a thousand).
SIGNIFICANT_DIGITS = 12


def rounded(value: Any, digits: int = SIGNIFICANT_DIGITS) -> Any:
    """Plain data (:func:`plain`) with every finite float rounded to ``digits`` significant
    digits (-0.0 as 0.0); booleans, integers, text and non-finite floats unchanged."""
    if isinstance(value, Mapping):
        return {str(k): rounded(v, digits) for k, v in value.items()}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [rounded(v, digits) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and math.isfinite(value):
        return float(f"{value:.{digits}g}") + 0.0
    return value


def plain(value: Any) -> Any:
    """Plain YAML data: tuples to lists, NumPy scalars and arrays to floats and lists."""
    if isinstance(value, Mapping):
        return {str(k): plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [plain(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    return value


def _origin(joint_or_inertial: Any) -> tuple[np.ndarray, np.ndarray]:
    origin = getattr(joint_or_inertial, "origin", None)
    if origin is None:
        return np.zeros(3), np.zeros(3)
    return vec(origin.xyz, (0.0, 0.0, 0.0)), vec(origin.rpy, (0.0, 0.0, 0.0))


class Names:
    """Turns URDF names into unique modelgen identifiers, logging each change."""

    def __init__(self) -> None:
        self.used: set[str] = set()

    def claim(self, raw: str, what: str, suffix: str, *, announce: bool = True) -> str:
        """A unique identifier for ``raw`` (a URDF ``what``: link, joint, robot); a changed
        name is logged unless ``announce`` is false."""
        name = re.sub(r"[^A-Za-z0-9_]", "_", str(raw)[:4 * MAX_NAME_LENGTH])
        if not name or not name[0].isalpha():
            name = f"{suffix}_{name}".rstrip("_")
        name = name[:MAX_NAME_LENGTH]  # C99's limit; modelgen refuses longer names
        base = name

        def tagged(tail: str) -> str:
            return f"{base[:MAX_NAME_LENGTH - len(tail)]}{tail}"

        if _reserved(name) or name in self.used:
            name = tagged(f"_{suffix}")
        k = 2
        while _reserved(name) or name in self.used:
            name = tagged(f"_{suffix}{k}")
            k += 1
        if name != raw and announce:
            log.warning("URDF %s %r is named %r in the arm description", what, raw, name)
        assert _IDENTIFIER.match(name)
        self.used.add(name)
        return name


def _reserved(name: str) -> bool:
    return (keyword.iskeyword(name) or name in PYTHON_SOFT_KEYWORDS or name in C_KEYWORDS
            or name in RESERVED_NAMES)


# ---- rigid transforms and mass properties ---------------------------------------------------


@dataclass(frozen=True)
class Transform:
    """A rigid transform ``x -> R x + p``: rotation ``R`` (3, 3), translation ``p`` (3,) [m]."""

    R: np.ndarray
    p: np.ndarray

    @staticmethod
    def identity() -> Transform:
        return Transform(np.eye(3), np.zeros(3))

    def __matmul__(self, other: Transform) -> Transform:
        return Transform(self.R @ other.R, self.R @ other.p + self.p)

    def is_identity(self) -> bool:
        return bool(np.all(self.p == 0.0)) and bool(np.all(self.R == np.eye(3)))


def joint_origin(joint: Any, source: str) -> Transform:
    """The joint's origin (the child frame at the joint's neutral position) in the parent
    link's frame; raises :class:`UrdfError` unless its numbers are finite."""
    xyz, rpy = _origin(joint)
    if not (np.all(np.isfinite(xyz)) and np.all(np.isfinite(rpy))):
        raise UrdfError(f"joint {joint.name!r}: the origin's xyz and rpy must be finite, got "
                        f"{xyz.tolist()}, {rpy.tolist()}", source=source)
    return Transform(rpy_matrix(rpy), xyz)


@dataclass(frozen=True)
class MassProperties:
    """Mass [kg], centre of mass ``com`` (3,) [m] and inertia (3, 3) [kg m^2] about the
    centre of mass, all in one frame's axes."""

    mass: float
    com: np.ndarray
    inertia: np.ndarray

    @staticmethod
    def zero() -> MassProperties:
        return MassProperties(0.0, np.zeros(3), np.zeros((3, 3)))

    def is_zero(self) -> bool:
        return self.mass == 0.0 and not np.any(self.inertia)

    def moved(self, T: Transform) -> MassProperties:
        """The same body seen from the frame in which ``T`` places this one."""
        return MassProperties(self.mass, T.R @ self.com + T.p, T.R @ self.inertia @ T.R.T)

    def __add__(self, other: MassProperties) -> MassProperties:
        """Two bodies rigidly joined (parallel-axis theorem about the joint centre of mass)."""
        mass = self.mass + other.mass
        if mass == 0.0:
            return MassProperties(0.0, np.zeros(3), self.inertia + other.inertia)
        com = (self.mass * self.com + other.mass * other.com) / mass
        inertia = self.inertia + other.inertia
        for part in (self, other):
            d = part.com - com
            inertia = inertia + part.mass * (float(d @ d) * np.eye(3) - np.outer(d, d))
        return MassProperties(mass, com, 0.5 * (inertia + inertia.T))


def link_mass_properties(link: Any, source: str) -> MassProperties:
    """A URDF link's inertial in the link frame (zero without ``<inertial>``); raises
    :class:`UrdfError` for a negative mass."""
    mass, com, inertia = _mass_and_inertia(link)
    if not (math.isfinite(mass) and np.all(np.isfinite(com)) and np.all(np.isfinite(inertia))):
        raise UrdfError(f"link {link.name!r}: the inertial's mass, origin and inertia must be "
                        "finite", source=source)
    if mass < 0:
        raise UrdfError(f"link {link.name!r} has a negative mass {mass} kg", source=source)
    return MassProperties(mass, com, inertia)


def _mass_and_inertia(link: Any) -> tuple[float, np.ndarray, np.ndarray]:
    """Mass [kg], centre of mass in the link frame [m] and the inertia about it in the link
    frame [kg m^2] (3x3)."""
    inertial = getattr(link, "inertial", None)
    if inertial is None:
        return 0.0, np.zeros(3), np.zeros((3, 3))
    xyz, rpy = _origin(inertial)
    mass = float(inertial.mass or 0.0)
    inertia = np.zeros((3, 3))
    if inertial.inertia is not None:
        inertia = np.array(inertial.inertia.to_matrix(), dtype=float)
    R = rpy_matrix(rpy)
    inertia = R @ inertia @ R.T
    return mass, xyz, 0.5 * (inertia + inertia.T)
