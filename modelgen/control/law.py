"""The control law of one arm, task and decomposition (what the reference implementation and
emission are built from)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..analysis.constraint import Constraint
from ..analysis.decomposition import Decomposition
from ..errors import ArmError
from ..model.numeric import Model
from ..model.settings import ControllerSettings
from .gains import Gains, default_limits

# ---- the law --------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class ControlLaw:
    """The controller for one arm, task and decomposition; what emission and the reference
    implementation are built from. ``settings`` are the controller settings the gains were
    built from (:func:`build_control_law`), which :meth:`with_overrides` starts from."""

    model: Model
    constraint: Constraint
    decomposition: Decomposition
    gains: Gains
    name: str = ""
    settings: ControllerSettings | None = None

    @property
    def joints(self) -> tuple[str, ...]:
        return self.model.joint_names

    @property
    def deflections(self) -> tuple[str, ...]:
        return self.model.deflection_names

    @property
    def free_joint_mask(self) -> np.ndarray:
        """Boolean (n_j,): which joints take theta_dot_e (Eq. 21) instead of theta_dot_f."""
        return np.array([j in self.decomposition.free_joints for j in self.joints])

    @property
    def free_joint_index(self) -> np.ndarray:
        return np.flatnonzero(self.free_joint_mask)

    @property
    def free_deflection_index(self) -> np.ndarray:
        """Indices into e (not q) of the free deflections, in model order."""
        return np.array([i for i, d in enumerate(self.deflections)
                         if d in self.decomposition.free_deflections], dtype=int)

    @property
    def has_suppression(self) -> bool:
        return self.free_joint_index.size > 0 and self.free_deflection_index.size > 0

    @property
    def free_stiffness(self) -> np.ndarray:
        """K22f (m_f, m_f) at the nominal posture with zero deflections (the stiffness of the
        beam field depends on the joint angles; the cantilever's does not)."""
        nj = self.model.n_joints
        idx = nj + self.free_deflection_index
        q = np.zeros(self.model.n)
        q[:nj] = np.asarray(self.decomposition.nominal, dtype=float)[:nj]
        return self.model.stiffness_matrix(q)[np.ix_(idx, idx)]

    def with_gains(self, gains: Gains) -> ControlLaw:
        return ControlLaw(self.model, self.constraint, self.decomposition, gains, self.name,
                          self.settings)

    def with_overrides(self, overrides: Mapping[str, Any]) -> ControlLaw:
        """The same law from its settings with ``overrides`` on top."""
        return build_control_law(self.model, self.constraint, self.decomposition,
                                 settings=self.settings, overrides=overrides)


def build_control_law(model: Model, constraint: Constraint, decomposition: Decomposition, *,
                      settings: ControllerSettings | None,
                      overrides: Mapping[str, Any] | None = None) -> ControlLaw:
    """The control law for ``model`` from the typed controller ``settings`` (the arm file's
    are ``arm.controller``; None, an arm without a ``controller:`` section, is refused) with
    ``overrides`` on top (e.g. ``{"K_v": 32}``, validated like the file), ``K_v``/``K_p``
    assigned to the decomposition's free deflections and the limits left out derived from the
    arm (:func:`default_limits`). Raises :class:`~modelgen.errors.ArmError` naming
    ``controller.<key>``. A law with other gains: :meth:`ControlLaw.with_gains`."""
    if settings is None:
        raise ArmError("missing: the arm file has no controller section (give at least "
                       "'period' and 'Lambda')", source=model.arm.source, field="controller")
    if settings.joints != model.joint_names or settings.deflections != model.deflection_names:
        raise ValueError("the controller settings were read for another arm's joints or "
                         "deflections")
    gains = Gains.from_settings(settings.with_overrides(overrides),
                                free_deflections=decomposition.free_deflections,
                                defaults=default_limits(model.arm))
    if len(gains.K_v) != len(decomposition.free_deflections):
        raise ValueError("K_v must have one entry per free deflection")
    if len(gains.deflection_limit) != model.n - model.n_joints:
        raise ValueError("deflection_limit must have one entry per deflection")
    for name in ("Lambda", "theta_dot_limit", "theta_limit"):
        if len(getattr(gains, name)) != model.n_joints:
            raise ValueError(f"{name} must have one entry per joint")
    return ControlLaw(model, constraint, decomposition, gains, name=model.arm.name,
                      settings=settings)
