"""The joint drives of the plant: the velocity servo of paper Eq. 11, the ideal servo and no
drive at all, and the torques they apply (see :mod:`modelgen.sim.plant`)."""

from __future__ import annotations

import enum
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..model.numeric import Model


class DriveKind(enum.Enum):
    """How the joint torques arise from the velocity command."""

    VELOCITY_SERVO = "velocity_servo"
    IDEAL = "ideal"
    FREE = "free"


@dataclass(frozen=True)
class Drive:
    """The joint drives.

    ``gains`` are the velocity-feedback gains Lambda [N m s/rad] of paper Eq. 11, one per joint,
    as ``(joint name, gain)`` pairs; used by :attr:`DriveKind.VELOCITY_SERVO` only. Build one
    with :meth:`velocity_servo`, :meth:`ideal` or :meth:`free`.
    """

    kind: DriveKind = DriveKind.VELOCITY_SERVO
    gains: tuple[tuple[str, float], ...] = ()

    @classmethod
    def velocity_servo(cls, gains: Mapping[str, float]) -> Drive:
        """tau = Lambda (theta_dot_com - theta_dot), Lambda = diag(gains) [N m s/rad]."""
        pairs = tuple((str(k), float(v)) for k, v in gains.items())
        for name, value in pairs:
            if not math.isfinite(value) or value < 0:
                raise ValueError(f"servo gain of {name} must be a non-negative number, "
                                 f"got {value}")
        return cls(DriveKind.VELOCITY_SERVO, pairs)

    @classmethod
    def ideal(cls) -> Drive:
        """theta_dot = theta_dot_com exactly."""
        return cls(DriveKind.IDEAL)

    @classmethod
    def free(cls) -> Drive:
        """No joint torque at all (for energy checks)."""
        return cls(DriveKind.FREE)

    def gain_vector(self, model: Model) -> np.ndarray:
        """Lambda as a vector over ``model.joint_names``, shape (n_joints,) [N m s/rad]."""
        if self.kind is not DriveKind.VELOCITY_SERVO:
            return np.zeros(model.n_joints)
        given = dict(self.gains)
        missing = [j for j in model.joint_names if j not in given]
        extra = [j for j in given if j not in model.joint_names]
        if missing or extra:
            raise ValueError(f"servo gains must name exactly the joints {model.joint_names}; "
                             f"missing {missing}, unknown {extra}")
        return np.array([given[j] for j in model.joint_names])


def joint_torques(model: Model, drive: Drive, qd: Any, theta_dot_com: Any) -> np.ndarray:
    """Drive torques, shape (n_joints,) [N m]: Lambda (theta_dot_com - theta_dot) (Eq. 11)."""
    qd = np.asarray(qd, dtype=float).reshape(-1)
    return drive.gain_vector(model) * (np.asarray(theta_dot_com, dtype=float)
                                       - qd[:model.n_joints])


__all__ = ["Drive", "DriveKind", "joint_torques"]
