"""Controller gains and limits: what the arm file's ``controller:`` section gives, the
default limits derived from the arm, and the step's status codes."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from ..errors import ArmError
from ..model.arm import Arm
from ..model.elements import MASS_ELEMENTS, ElasticLink, Joint, Offset
from ..model.settings import (
    INTEGRATOR_KEYS,
    ControllerSettings,
    read_controller,
)

#: Status bits returned by a controller step (0: nominal).
STATUS_JACOBIAN_DAMPED = 1
STATUS_COUPLING_DAMPED = 2
STATUS_SATURATED = 4
STATUS_INTEGRATOR_CLAMPED = 8
#: Returned (negative) when an input or a computed output is not finite; outputs are zero and
#: the state is unchanged.
STATUS_NOT_FINITE = -1
#: Returned (negative) when a parameter is not finite or out of its range (see
#: :data:`POSITIVE_PARAMS`, :data:`NONNEGATIVE_PARAMS`); outputs zero, state unchanged.
STATUS_BAD_PARAMETER = -2
#: Returned (negative) when a finite input is implausible: ``|theta_i| > theta_limit_i``,
#: ``|e_i| > deflection_limit_i``, ``|f_n|`` or ``|f_d| > force_limit`` or
#: ``|p_d| > reach_limit``; outputs zero, state unchanged.
STATUS_IMPLAUSIBLE_INPUT = -3

#: Parameters that must be finite and positive.
POSITIVE_PARAMS = ("period", "Lambda", "theta_dot_limit", "integrator_limit", "theta_limit",
                   "deflection_limit", "force_limit", "reach_limit", "singular_jacobian",
                   "singular_coupling", "G_r", "K_sv")
#: Parameters that must be finite and non-negative.
NONNEGATIVE_PARAMS = ("K_tp", "K_ti", "K_fp", "K_fi", "K_v", "K_p")
#: The horizon of the default integrator limits [s]: the largest plausible integrand held
#: this long (see :func:`default_limits`).
INTEGRATOR_HORIZON = 10.0
#: Arm-independent limits for :meth:`Gains.from_section` called without ``defaults`` (a
#: control law is always built with :func:`default_limits` of its arm instead).
GENERIC_LIMITS: dict[str, Any] = {
    "theta_dot_limit": 2 * math.pi, "theta_limit": 2 * math.pi, "deflection_limit": 1.0,
    "force_limit": 1.0e4, "reach_limit": 10.0,
    "integrator_limit": {"position": 100.0, "force": 1.0e5, "deflection": 10.0},
}



# ---- gains ----------------------------------------------------------------------------------


@dataclass(frozen=True)
class Gains:
    """Controller gains and limits (units as in the paper, Section 6).

    Vectors are per Cartesian axis (``K_tp``, ``K_ti``: (3,) [1/s], [1/s^2]), per joint
    (``Lambda`` [N m s/rad], ``theta_dot_limit`` [rad/s], ``G_r``, ``K_sv`` [V s/rad]) or per
    free deflection (``K_v`` [1/s], ``K_p`` [1/s^2], the rate and position gains of the
    target dynamics Eq. 14).
    ``integrator_limit`` bounds the integrator states (position [m s], force [N s],
    deflection [m s]); ``singular_jacobian`` [m/rad] and ``singular_coupling`` [kg m] are the
    ``sigma0`` of the damped pseudo-inverses. ``theta_limit`` (per joint [rad]),
    ``deflection_limit`` (per deflection [m, rad]), ``force_limit`` [N] (for ``f_n`` and
    ``f_d``) and ``reach_limit`` [m] (for ``|p_d|``) bound plausible inputs: a step with an
    input beyond them returns :data:`STATUS_IMPLAUSIBLE_INPUT`. Every limit is finite; the
    arm file's ``controller:`` section may give them, else :func:`default_limits` derives
    them from the arm.
    """

    period: float
    K_tp: tuple[float, float, float]
    K_ti: tuple[float, float, float]
    K_fp: float
    K_fi: float
    K_v: tuple[float, ...]
    K_p: tuple[float, ...]
    Lambda: tuple[float, ...]
    theta_dot_limit: tuple[float, ...]
    integrator_limit: tuple[float, float, float]
    theta_limit: tuple[float, ...]
    deflection_limit: tuple[float, ...]
    force_limit: float
    reach_limit: float
    singular_jacobian: float = 0.02
    singular_coupling: float = 0.01
    G_r: tuple[float, ...] | None = None
    K_sv: tuple[float, ...] | None = None
    law: str = "simplified"

    @classmethod
    def from_settings(cls, settings: ControllerSettings | None, *,
                      free_deflections: Sequence[str],
                      defaults: Mapping[str, Any] | None = None) -> Gains:
        """The gains of an arm's typed ``controller:`` settings (``arm.controller``), with
        ``K_v``/``K_p`` assigned to the decomposition's ``free_deflections`` and the limits the
        settings leave out taken from ``defaults`` (:func:`default_limits` of the arm; without
        it :data:`GENERIC_LIMITS`). Raises :class:`ArmError` naming ``controller.<key>``."""
        if settings is None:
            raise ArmError("missing: the arm file has no controller section (give at least "
                           "'period' and 'Lambda')", field="controller")
        defaults = dict(GENERIC_LIMITS if defaults is None else defaults)
        settings.check_deflection_limit()
        return cls(
            period=settings.period, K_tp=settings.K_tp, K_ti=settings.K_ti,
            K_fp=settings.K_fp, K_fi=settings.K_fi,
            K_v=settings.deflection_gains("K_v", free_deflections),
            K_p=settings.deflection_gains("K_p", free_deflections),
            Lambda=settings.Lambda,
            theta_dot_limit=_limits(settings, "theta_dot_limit", settings.joints, defaults),
            integrator_limit=_limits(settings, "integrator_limit", INTEGRATOR_KEYS,
                                     defaults),  # type: ignore[arg-type]
            theta_limit=_limits(settings, "theta_limit", settings.joints, defaults),
            deflection_limit=_limits(settings, "deflection_limit", settings.deflections,
                                     defaults),
            force_limit=_scalar_limit(settings, "force_limit", defaults),
            reach_limit=_scalar_limit(settings, "reach_limit", defaults),
            singular_jacobian=settings.singular_jacobian,
            singular_coupling=settings.singular_coupling,
            G_r=settings.G_r, K_sv=settings.K_sv, law=settings.law)

    @classmethod
    def from_section(cls, section: Mapping[str, Any] | ControllerSettings | None, *,
                     joints: Sequence[str],
                     free_deflections: Sequence[str], deflections: Sequence[str] = (),
                     source: str | None = None, overrides: Mapping[str, Any] | None = None,
                     defaults: Mapping[str, Any] | None = None) -> Gains:
        """Read a ``controller:`` mapping (with ``overrides`` on top) for the ``joints`` and
        ``deflections`` (names) and build the gains (:meth:`from_settings`): a shortcut for
        Python callers; typed settings are read again from what their file gave. Raises
        :class:`ArmError` naming ``controller.<key>``."""
        if isinstance(section, ControllerSettings):
            section = section.given
        data = {**dict(section or {}), **dict(overrides or {})}
        settings = read_controller(data, joints=joints, deflections=deflections,
                                   source=source)
        return cls.from_settings(settings, free_deflections=free_deflections,
                                 defaults=defaults)

    def replace(self, **changes: Any) -> Gains:
        return replace(self, **changes)

    def problem(self) -> str | None:
        """What makes these gains unusable by a step (a parameter not finite, or not positive
        or non-negative as required), or None; the step then returns
        :data:`STATUS_BAD_PARAMETER`."""
        for name in POSITIVE_PARAMS + NONNEGATIVE_PARAMS:
            value = getattr(self, name)
            if value is None:
                continue
            values = np.atleast_1d(np.asarray(value, dtype=float))
            positive = name in POSITIVE_PARAMS
            if not np.all(np.isfinite(values)) or not np.all(values > 0 if positive
                                                             else values >= 0):
                return f"{name} must be finite and {'positive' if positive else 'non-negative'}"
        return None


def _limits(settings: ControllerSettings, key: str, names: Sequence[str],
            defaults: Mapping[str, Any]) -> tuple[float, ...]:
    """A per-name limit: what the settings give, else the default (a number or by name)."""
    given = getattr(settings, key)
    default = defaults.get(key)
    out = []
    for name in names:
        value = given.get(name)
        if value is None:
            value = default.get(name) if isinstance(default, Mapping) else default
        if value is None:
            raise ArmError(f"missing entry for {name!r} (no default)", source=settings.source,
                           field=f"controller.{key}")
        out.append(float(value))
    return tuple(out)


def _scalar_limit(settings: ControllerSettings, key: str, defaults: Mapping[str, Any]
                  ) -> float:
    value = getattr(settings, key)
    if value is None:
        value = defaults.get(key)
    if value is None:
        raise ArmError("missing required field", source=settings.source,
                       field=f"controller.{key}")
    return float(value)


# ---- default limits -------------------------------------------------------------------------


def _segment_lengths(arm: Arm) -> list[tuple[str | None, float]]:
    """The chain from the base as (joint name or None, length [m]) entries: a joint, then
    the lengths of the offsets and elastic links after it; the end-effector point last. A
    prismatic joint is as long as its range ``max(|lower|, |upper|)`` (0 without limits), a
    locked one as ``|fixed_position|``."""
    out: list[tuple[str | None, float]] = []
    for element in arm.chain:
        if isinstance(element, Joint) and element.is_prismatic:
            span = [abs(v) for v in (element.lower, element.upper, element.fixed_position)
                    if v is not None]
            out.append((element.name if element.is_coordinate else None, max(span, default=0.0)))
        elif isinstance(element, Joint) and element.is_coordinate:
            out.append((element.name, 0.0))
        elif isinstance(element, Offset):
            out.append((None, float(np.linalg.norm(element.translation))))
        elif isinstance(element, ElasticLink):
            out.append((None, float(element.length)))
    out.append((None, float(np.linalg.norm(arm.end_effector))))
    return out


def default_limits(arm: Arm) -> dict[str, Any]:
    """The limits an arm file's ``controller:`` section may leave out, derived from the arm.

    With the reach ``R`` (the sum of the lengths of the offsets, elastic links and prismatic
    joint ranges from the base to the end-effector point, an upper bound of the end-effector's
    distance from the base frame's origin before the base translation ``b``) and ``r_j`` the
    same sum after joint j:

    * ``theta_dot_limit_j = 2 R / max(r_j, R / 10)`` [rad/s] (the joint rate that moves the
      farthest point beyond the joint by two reach lengths per second; 2 to 20 rad/s); for a
      prismatic joint ``2 R`` [m/s] (2 m/s when ``R`` is 0); a joint's own velocity limit
      (``limits.velocity``) when the description gives one;
    * ``theta_limit_j = 2 pi`` [rad] (one turn either way), for a prismatic joint ``2 R`` [m]
      (1 m when ``R`` is 0); the joint's range ``max(|lower|, |upper|)`` instead when that is
      wider;
    * ``deflection_limit``: a bending deflection's link elastic length [m], a twist pi/2 [rad];
    * ``force_limit = min 3 EI / l_e^2`` [N] over the elastic links and bending directions
      (the tip force that would bend the softest link by its whole elastic length ``l_e``);
      without bending links ``100 m g`` with the arm's lumped mass ``m`` (at least 1 kg) and
      ``g = 9.81 m/s^2``;
    * ``reach_limit = |b| + 2 R`` [m] (``p_d`` farther than twice the reach is implausible);
    * ``integrator_limit``: position ``reach_limit``, force ``force_limit`` and deflection the
      largest ``deflection_limit`` (1 without deflections), each times
      :data:`INTEGRATOR_HORIZON` = 10 s [m s, N s, m s].

    Each derived value is rounded to three significant digits (a value the description
    gives is kept as given). For ADAM: theta_dot_limit 2, 2,
    3.6 rad/s; theta_limit 6.28 rad; deflection_limit 0.359, 0.359, 0.394, 0.394 m;
    force_limit 1950 N; reach_limit 2.25 m; integrator_limit 22.5 m s, 19500 N s, 3.94 m s.
    """
    segments = _segment_lengths(arm)
    reach = sum(length for _, length in segments)
    theta_dot: dict[str, float] = {}
    for index, (name, _) in enumerate(segments):
        if name is None:
            continue
        beyond = sum(length for _, length in segments[index + 1:])
        theta_dot[name] = 2.0 * reach / max(beyond, reach / 10) if reach > 0 else 2.0
    theta_dot = {name: _round3(v) for name, v in theta_dot.items()}
    theta: dict[str, float] = {}
    for joint in arm.joints:
        if joint.is_prismatic:
            theta_dot[joint.name] = _round3(2.0 * reach if reach > 0 else 2.0)
            theta[joint.name] = _round3(2.0 * reach if reach > 0 else 1.0)
        else:
            theta[joint.name] = _round3(2.0 * math.pi)
        if joint.velocity_limit is not None:  # the description's own value, not rounded
            theta_dot[joint.name] = joint.velocity_limit
        span = [abs(v) for v in (joint.lower, joint.upper) if v is not None]
        theta[joint.name] = max([theta[joint.name], *span])
    deflection, force = _deflection_and_force_limits(arm)
    reach_limit = float(np.linalg.norm(arm.base_translation)) + 2.0 * reach
    if reach_limit <= 0:
        reach_limit = 1.0
    deflection = {name: _round3(v) for name, v in deflection.items()}
    force, reach_limit = _round3(force), _round3(reach_limit)
    horizon = INTEGRATOR_HORIZON
    return {
        "theta_dot_limit": theta_dot,
        "theta_limit": theta,
        "deflection_limit": deflection,
        "force_limit": force,
        "reach_limit": reach_limit,
        "integrator_limit": {
            "position": _round3(reach_limit * horizon), "force": _round3(force * horizon),
            "deflection": _round3(max(deflection.values(), default=1.0) * horizon)},
    }


def _deflection_and_force_limits(arm: Arm) -> tuple[dict[str, float], float]:
    """:func:`default_limits`'s ``deflection_limit`` by deflection and ``force_limit``, not
    rounded."""
    deflection: dict[str, float] = {}
    stiff: list[float] = []
    mass = 0.0
    for element in arm.chain:
        if isinstance(element, ElasticLink):
            mass += element.tip_mass
            units = element.coordinate_units
            for k, (name, unit) in enumerate(zip(element.deflections, units, strict=True)):
                if unit == "m":  # a displacement (a bending deflection or a node's)
                    deflection[name] = float(element.elastic_length)
                    if k < len(element.bending):
                        ei = element.flexural_rigidity(element.bending[k])
                        stiff.append(3.0 * ei / element.elastic_length**2)
                else:  # a twist or a node's rotation
                    deflection[name] = math.pi / 2
        elif isinstance(element, MASS_ELEMENTS):
            mass += element.mass
    force = min(stiff) if stiff else 100.0 * max(mass, 1.0) * 9.81
    return deflection, force


def _round3(value: float) -> float:
    return float(f"{value:.3g}")
