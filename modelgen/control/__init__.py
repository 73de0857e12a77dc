"""The hybrid position/force controller with vibration suppression (paper Section 4).

One sampling step, with ``theta`` (n_j,) [rad], ``e`` (m,) [m], the measured normal contact
force ``f_n`` [N] and the references ``p_d`` (3,) [m], ``f_d`` [N]:

0. Refusals (outputs zero, state unchanged), in this order: a parameter not finite or out of
   range (:data:`STATUS_BAD_PARAMETER`: ``period``, ``Lambda`` and every limit must be
   positive, the gains non-negative), an input not finite (:data:`STATUS_NOT_FINITE`), an input
   beyond its plausibility bound (:data:`STATUS_IMPLAUSIBLE_INPUT`: ``|theta_i| >
   theta_limit_i``, ``|e_i| > deflection_limit_i``, ``|f_n|`` or ``|f_d| > force_limit``,
   ``|p_d| > reach_limit``). Every limit is finite (defaults: :func:`default_limits`).
1. ``p = p(theta, e)`` and ``j_theta = dp/dtheta`` (3, n_j) from the model's kinematics with the
   measured deflections; ``n = grad phi / |grad phi|`` at ``p`` (Eq. 22).
2. ``M(theta)`` and ``g(theta)`` with the deflections set to zero (the paper's assumption
   ``M(q) ~ M(theta)``, Section 2); the free blocks ``M21f`` (free deflections x free joints)
   and ``M22f``; ``e_0f = -K22f^-1 g2f(theta)`` (Eq. 10) and ``Delta e_f = e_f - e_0f`` (Eq. 13).
3. Integrators (forward Euler over the period ``T``; frozen while the previous command was
   saturated — conditional integration — and clamped to their limits, the anti-windup):
   ``I_p += T (p_d - p)``, ``I_f += T (f_d - f_n)``, ``I_e += T Delta e_f``.
4. ``theta_dot_t = j_theta^+ (I - n n^T) [K_tp (p_d - p) + K_ti I_p]`` (Eq. 22),
   ``theta_dot_f = Lambda^-1 j_theta^T n [K_fp (f_d - f_n) + K_fi I_f]`` (Eq. 22),
   ``theta_dot_e = K_ep Delta e_f + K_ei I_e`` with ``K_ep = M21f^+ M22f K_v`` and
   ``K_ei = M21f^+ M22f K_p`` (Eqs. 18-19, the simplified law of Eq. 17) or
   ``K_ei = M21f^+ (M22f K_p - K22f)`` (``law: full``, Eq. 16 integrated at fixed theta).
5. ``theta_dot_com = theta_dot_t + theta_dot_f`` on constrained joints (Eq. 20) and
   ``theta_dot_t + theta_dot_e`` on free joints (Eq. 21), clamped to ``+-theta_dot_limit``;
   ``V_ref = G_r K_sv theta_dot_com`` (Eq. 12) when the description gives ``G_r`` and ``K_sv``.

Pseudo-inverses are damped near singularities and never divide by zero: for a matrix ``A``
(r x c) with Gram matrix ``G`` (the smaller of ``A A^T`` and ``A^T A``, size k) and
``ref = sigma0^2 (tr G / k)^(k-1)`` (about sigma0^2 times the product of the k-1 largest
squared singular values, so ``det G < ref`` means roughly that the smallest singular value is
below ``sigma0``), ``mu^2 = sigma0^2 max(0, 1 - det(G) / ref)`` and
``A^+ = A^T (A A^T + mu^2 I)^-1`` or ``(A^T A + mu^2 I)^-1 A^T``. Away from singularity
(``det G >= ref``) this is the exact inverse or Moore-Penrose pseudo-inverse; the status
reports when damping was active.

This module holds the control law's description (:class:`Gains`, :class:`ControlLaw`), its
symbolic form for code emission (:meth:`ControlLaw.symbolic_step`) and a reference
implementation on the model's numeric functions (:class:`ReferenceController`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import sympy as sp

from ..analysis.constraint import Constraint, T, X, Y, Z
from ..analysis.decompose import Decomposition
from ..errors import ArmError, ModelgenError
from ..model.arm import Arm, ElasticLink, Joint, Offset, PointMass
from ..model.derive import Model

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

LAWS = ("simplified", "full")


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
    def from_section(cls, section: Mapping[str, Any], *, joints: Sequence[str],
                     free_deflections: Sequence[str], deflections: Sequence[str] = (),
                     source: str | None = None, overrides: Mapping[str, Any] | None = None,
                     defaults: Mapping[str, Any] | None = None) -> Gains:
        """Read the arm file's ``controller:`` section (with ``overrides`` on top, e.g. from an
        experiment). Every number must be finite. ``defaults`` gives the limits the section
        leaves out (:func:`default_limits` of the arm; without it :data:`GENERIC_LIMITS`).
        ``deflections`` names every deflection (for ``deflection_limit``).
        Raises :class:`ArmError` naming ``controller.<key>``."""
        data = {**dict(section or {}), **dict(overrides or {})}
        defaults = dict(GENERIC_LIMITS if defaults is None else defaults)
        allowed = {"period", "law", "K_tp", "K_ti", "K_fp", "K_fi", "K_v", "K_p", "Lambda",
                   "theta_dot_limit", "integrator_limit", "theta_limit", "deflection_limit",
                   "force_limit", "reach_limit", "singular_jacobian", "singular_coupling",
                   "G_r", "K_sv"}
        for key in data:
            if key not in allowed:
                raise ArmError(f"unknown key; allowed: {', '.join(sorted(allowed))}",
                               source=source, field=f"controller.{key}")
        for key in ("period", "Lambda"):
            if key not in data:
                raise ArmError("missing required field", source=source,
                               field=f"controller.{key}")

        def num(key: str, value: Any, *, positive: bool = False, nonneg: bool = True) -> float:
            path = f"controller.{key}"
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ArmError(f"must be a number, got {value!r}", source=source, field=path)
            try:
                number = float(value)
            except OverflowError:
                raise ArmError(f"must be a finite number, got an integer of {len(str(value))} "
                               "digits (beyond the range of a double)", source=source,
                               field=path) from None
            if not math.isfinite(number):
                raise ArmError(f"must be a finite number, got {number}", source=source,
                               field=path)
            if (positive and number <= 0) or (nonneg and number < 0):
                raise ArmError(f"must be {'positive' if positive else 'non-negative'}, "
                               f"got {number}", source=source, field=path)
            return number

        def vec(key: str, value: Any, names: Sequence[str],
                default: float | Mapping[str, float] | None = None,
                positive: bool = False) -> tuple[float, ...]:
            def fallback(n: str) -> float | None:
                return default.get(n) if isinstance(default, Mapping) else default

            if value is None:
                if default is None:
                    raise ArmError("missing required field", source=source,
                                   field=f"controller.{key}")
                return tuple(num(f"{key}.{n}", fallback(n), positive=positive) for n in names)
            if isinstance(value, Mapping):
                unknown = set(value) - set(names)
                if unknown:
                    raise ArmError(f"unknown names {sorted(map(str, unknown))}; expected "
                                   f"{list(names)}", source=source, field=f"controller.{key}")
                missing = [n for n in names if n not in value and fallback(n) is None]
                if missing:
                    raise ArmError(f"missing entries for {missing}", source=source,
                                   field=f"controller.{key}")
                return tuple(num(f"{key}.{n}", value[n] if n in value else fallback(n),
                                 positive=positive) for n in names)
            if isinstance(value, (list, tuple)):
                if len(value) != len(names):
                    raise ArmError(f"must have {len(names)} entries ({list(names)})",
                                   source=source, field=f"controller.{key}")
                return tuple(num(f"{key}[{i}]", v, positive=positive)
                             for i, v in enumerate(value))
            return tuple(num(key, value, positive=positive) for _ in names)

        law = data.get("law", "simplified")
        if law not in LAWS:
            raise ArmError(f"must be one of {', '.join(LAWS)}, got {law!r}", source=source,
                           field="controller.law")
        axes = ("x", "y", "z")
        limits = data.get("integrator_limit", {})
        if not isinstance(limits, Mapping):
            raise ArmError("must be a mapping with position, force, deflection",
                           source=source, field="controller.integrator_limit")
        integ = vec("integrator_limit", {k: v for k, v in limits.items()},
                    ("position", "force", "deflection"),
                    default=defaults.get("integrator_limit"), positive=True)

        def scalar_limit(key: str) -> float:
            if key not in data and key not in defaults:
                raise ArmError("missing required field", source=source,
                               field=f"controller.{key}")
            return num(key, data[key] if key in data else defaults[key], positive=True)
        has_gr, has_ksv = "G_r" in data, "K_sv" in data
        if has_gr != has_ksv:
            raise ArmError("G_r and K_sv go together (Eq. 12)", source=source,
                           field=f"controller.{'K_sv' if has_gr else 'G_r'}")
        return cls(
            period=num("period", data["period"], positive=True),
            K_tp=vec("K_tp", data.get("K_tp"), axes, default=0.0),  # type: ignore[arg-type]
            K_ti=vec("K_ti", data.get("K_ti"), axes, default=0.0),  # type: ignore[arg-type]
            K_fp=num("K_fp", data.get("K_fp", 0.0)),
            K_fi=num("K_fi", data.get("K_fi", 0.0)),
            K_v=vec("K_v", data.get("K_v"), free_deflections, default=0.0),
            K_p=vec("K_p", data.get("K_p"), free_deflections, default=0.0),
            Lambda=vec("Lambda", data["Lambda"], joints, positive=True),
            theta_dot_limit=vec("theta_dot_limit", data.get("theta_dot_limit"), joints,
                                default=defaults.get("theta_dot_limit"), positive=True),
            integrator_limit=integ,  # type: ignore[arg-type]
            theta_limit=vec("theta_limit", data.get("theta_limit"), joints,
                            default=defaults.get("theta_limit"), positive=True),
            deflection_limit=vec("deflection_limit", data.get("deflection_limit"), deflections,
                                 default=defaults.get("deflection_limit"), positive=True),
            force_limit=scalar_limit("force_limit"),
            reach_limit=scalar_limit("reach_limit"),
            singular_jacobian=num("singular_jacobian", data.get("singular_jacobian", 0.02),
                                  positive=True),
            singular_coupling=num("singular_coupling", data.get("singular_coupling", 0.01),
                                  positive=True),
            G_r=vec("G_r", data["G_r"], joints, positive=True) if has_gr else None,
            K_sv=vec("K_sv", data["K_sv"], joints, positive=True) if has_ksv else None,
            law=law,
        )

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


# ---- default limits -------------------------------------------------------------------------


def _segment_lengths(arm: Arm) -> list[tuple[str | None, float]]:
    """The chain from the base as (joint name or None, length [m]) entries: a joint, then
    the lengths of the offsets and elastic links after it; the end-effector point last."""
    out: list[tuple[str | None, float]] = []
    for element in arm.chain:
        if isinstance(element, Joint) and element.is_coordinate:
            out.append((element.name, 0.0))
        elif isinstance(element, Offset):
            out.append((None, float(np.linalg.norm(element.translation))))
        elif isinstance(element, ElasticLink):
            out.append((None, float(element.length)))
    out.append((None, float(np.linalg.norm(arm.end_effector))))
    return out


def default_limits(arm: Arm) -> dict[str, Any]:
    """The limits an arm file's ``controller:`` section may leave out, derived from the arm.

    With the reach ``R`` (the sum of the lengths of the offsets and elastic links from the base
    to the end-effector point, an upper bound of the end-effector's distance from the base
    frame's origin before the base translation ``b``) and ``r_j`` the same sum after joint j:

    * ``theta_dot_limit_j = 2 R / max(r_j, R / 10)`` [rad/s] (the joint rate that moves the
      farthest point beyond the joint by two reach lengths per second; 2 to 20 rad/s);
    * ``theta_limit_j = 2 pi`` [rad] (one turn either way);
    * ``deflection_limit``: a bending deflection's link elastic length [m], a twist pi/2 [rad];
    * ``force_limit = min 3 EI / l_e^2`` [N] over the elastic links and bending directions
      (the tip force that would bend the softest link by its whole elastic length ``l_e``);
      without bending links ``100 m g`` with the arm's lumped mass ``m`` (at least 1 kg) and
      ``g = 9.81 m/s^2``;
    * ``reach_limit = |b| + 2 R`` [m] (``p_d`` farther than twice the reach is implausible);
    * ``integrator_limit``: position ``reach_limit``, force ``force_limit`` and deflection the
      largest ``deflection_limit`` (1 without deflections), each times
      :data:`INTEGRATOR_HORIZON` = 10 s [m s, N s, m s].

    Each value is rounded to three significant digits. For ADAM: theta_dot_limit 2, 2,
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
    deflection: dict[str, float] = {}
    stiff: list[float] = []
    mass = 0.0
    for element in arm.chain:
        if isinstance(element, ElasticLink):
            mass += element.tip_mass
            for k, name in enumerate(element.deflections):
                if k < len(element.bending):
                    deflection[name] = float(element.elastic_length)
                    ei = element.flexural_rigidity(element.bending[k])
                    stiff.append(3.0 * ei / element.elastic_length**2)
                else:
                    deflection[name] = math.pi / 2
        elif isinstance(element, PointMass):
            mass += element.mass
    force = min(stiff) if stiff else 100.0 * max(mass, 1.0) * 9.81
    reach_limit = float(np.linalg.norm(arm.base_translation)) + 2.0 * reach
    if reach_limit <= 0:
        reach_limit = 1.0
    deflection = {name: _round3(v) for name, v in deflection.items()}
    force, reach_limit = _round3(force), _round3(reach_limit)
    horizon = INTEGRATOR_HORIZON
    return {
        "theta_dot_limit": {name: _round3(v) for name, v in theta_dot.items()},
        "theta_limit": {name: _round3(2.0 * math.pi) for name in arm.joint_names},
        "deflection_limit": deflection,
        "force_limit": force,
        "reach_limit": reach_limit,
        "integrator_limit": {
            "position": _round3(reach_limit * horizon), "force": _round3(force * horizon),
            "deflection": _round3(max(deflection.values(), default=1.0) * horizon)},
    }


def _round3(value: float) -> float:
    return float(f"{value:.3g}")


# ---- the law --------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class ControlLaw:
    """The controller for one arm, task and decomposition; what emission and the reference
    implementation are built from."""

    model: Model
    constraint: Constraint
    decomposition: Decomposition
    gains: Gains
    name: str = ""
    _cache: dict = field(default_factory=dict, repr=False)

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
        """K22f at q = 0 (m_f, m_f)."""
        nj = self.model.n_joints
        idx = nj + self.free_deflection_index
        return self.model.stiffness_matrix()[np.ix_(idx, idx)]

    def with_gains(self, gains: Gains) -> ControlLaw:
        return ControlLaw(self.model, self.constraint, self.decomposition, gains, self.name)

    def with_overrides(self, overrides: Mapping[str, Any]) -> ControlLaw:
        """The same law with the arm file's gains and ``overrides`` on top."""
        return build_control_law(self.model, self.constraint, self.decomposition,
                                 overrides=overrides)

    def symbolic_step(self) -> SymbolicStep:
        """The step as SymPy expressions (see :class:`SymbolicStep`); memoised."""
        if "step" not in self._cache:
            self._cache["step"] = _symbolic_step(self)
        return self._cache["step"]


def build_control_law(model: Model, constraint: Constraint, decomposition: Decomposition,
                      gains: Gains | None = None, *, overrides: Mapping[str, Any] | None = None
                      ) -> ControlLaw:
    """The control law for ``model``: with ``gains``, or else with the arm file's controller
    section and ``overrides`` on top (e.g. ``{"K_v": 32}``)."""
    if gains is None:
        gains = Gains.from_section(model.arm.controller, joints=model.joint_names,
                                   free_deflections=decomposition.free_deflections,
                                   deflections=model.deflection_names,
                                   source=model.arm.source, overrides=overrides,
                                   defaults=default_limits(model.arm))
    elif overrides:
        raise ValueError("give gains or overrides of the arm file's gains, not both")
    if len(gains.K_v) != len(decomposition.free_deflections):
        raise ValueError("K_v must have one entry per free deflection")
    if len(gains.deflection_limit) != model.n - model.n_joints:
        raise ValueError("deflection_limit must have one entry per deflection")
    for name in ("Lambda", "theta_dot_limit", "theta_limit"):
        if len(getattr(gains, name)) != model.n_joints:
            raise ValueError(f"{name} must have one entry per joint")
    return ControlLaw(model, constraint, decomposition, gains, name=model.arm.name)


# ---- reference implementation ---------------------------------------------------------------


@dataclass
class ControllerState:
    """Integrator states and the previous step's saturation flag."""

    I_p: np.ndarray
    I_f: float
    I_e: np.ndarray
    saturated: bool = False


@dataclass(frozen=True)
class StepResult:
    """One step's outputs: the command [rad/s], its parts, V_ref [V] (or None), status."""

    theta_dot_com: np.ndarray
    theta_dot_t: np.ndarray
    theta_dot_f: np.ndarray
    theta_dot_e: np.ndarray
    V_ref: np.ndarray | None
    status: int


def damped_pinv(A: np.ndarray, sigma0: float) -> tuple[np.ndarray, bool]:
    """Damped pseudo-inverse (see the module docstring) and whether damping was active."""
    r, c = A.shape
    G = A @ A.T if r <= c else A.T @ A
    k = G.shape[0]
    det = float(np.linalg.det(G))
    ref = sigma0**2 * (np.trace(G) / k) ** (k - 1)
    mu2 = sigma0**2 * max(0.0, 1.0 - det / ref) if ref > 0 else sigma0**2
    damped = bool(ref <= 0 or det < ref)
    if r <= c:
        return A.T @ np.linalg.solve(G + mu2 * np.eye(k), np.eye(k)), damped
    return np.linalg.solve(G + mu2 * np.eye(k), A.T), damped


def plausible_inputs(g: Gains, theta: np.ndarray, e: np.ndarray, f_n: float, p_d: np.ndarray,
                     f_d: float) -> bool:
    """Whether finite inputs are within the gains' plausibility bounds: ``|theta_i| <=
    theta_limit_i``, ``|e_i| <= deflection_limit_i``, ``|f_n|, |f_d| <= force_limit`` and
    ``|p_d| <= reach_limit`` (compared squared, as the emitted code does)."""
    if np.any(np.abs(theta) > np.asarray(g.theta_limit)):
        return False
    if np.any(np.abs(e) > np.asarray(g.deflection_limit)):
        return False
    if abs(f_n) > g.force_limit or abs(f_d) > g.force_limit:
        return False
    x, y, z = (float(v) for v in p_d)
    if max(abs(x), abs(y), abs(z)) > g.reach_limit:  # first per axis: the squares cannot overflow
        return False
    return x * x + y * y + z * z <= g.reach_limit * g.reach_limit


class ReferenceController:
    """The control law on the model's numeric (CasADi) functions and NumPy linear algebra.

    Implements the simulator's controller protocol: ``reset(theta, e)`` and
    ``step(t, theta, e, f_n, p_d, f_d) -> theta_dot_com``; the last step's parts are in
    :attr:`last`.
    """

    def __init__(self, law: ControlLaw):
        self.law = law
        self.state = self._fresh_state()
        self.last: StepResult | None = None
        model = law.model
        self._nj = model.n_joints
        self._fj = law.free_joint_index
        self._fe = law.free_deflection_index
        self._K22f = law.free_stiffness
        self._bad_gains = law.gains.problem() is not None

    def _fresh_state(self) -> ControllerState:
        return ControllerState(np.zeros(3), 0.0, np.zeros(len(self.law.free_deflection_index)))

    def reset(self, theta: Any = None, e: Any = None) -> None:
        """Zero the integrators and the saturation flag."""
        self.state = self._fresh_state()
        self.last = None

    def step(self, t: float, theta: Any, e: Any, f_n: float, p_d: Any, f_d: float) -> np.ndarray:
        """One sampling step; returns theta_dot_com (n_j,) [rad/s]."""
        result, state = self.compute(self.state, t, theta, e, f_n, p_d, f_d)
        if result.status >= 0:
            self.state = state
        self.last = result
        return result.theta_dot_com

    def compute(self, state: ControllerState, t: float, theta: Any, e: Any, f_n: float,
                p_d: Any, f_d: float) -> tuple[StepResult, ControllerState]:
        """The step as a pure function of the state: (outputs, new state)."""
        law, g, model = self.law, self.law.gains, self.law.model
        nj = self._nj
        theta = np.asarray(theta, dtype=float).reshape(nj)
        e = np.asarray(e, dtype=float).reshape(model.n - nj)
        p_d = np.asarray(p_d, dtype=float).reshape(3)
        zero = np.zeros(nj)

        def refuse(status: int) -> tuple[StepResult, ControllerState]:
            return StepResult(zero, zero, zero, zero, None if g.G_r is None else zero,
                              status), state

        if self._bad_gains:
            return refuse(STATUS_BAD_PARAMETER)
        inputs = np.concatenate([theta, e, p_d, [f_n, f_d, t]])
        if not np.all(np.isfinite(inputs)):
            return refuse(STATUS_NOT_FINITE)
        if not plausible_inputs(g, theta, e, float(f_n), p_d, float(f_d)):
            return refuse(STATUS_IMPLAUSIBLE_INPUT)
        q = np.concatenate([theta, e])
        q0 = np.concatenate([theta, np.zeros_like(e)])
        p = model.end_effector_position(q)
        J = model.end_effector_jacobian(q)[:, :nj]
        grad = law.constraint.gradient(p, t)
        n = grad / np.linalg.norm(grad)
        status = 0

        err_p = p_d - p
        err_f = f_d - f_n
        gate = 0.0 if state.saturated else 1.0
        lim_p, lim_f, lim_e = g.integrator_limit
        raw_p = state.I_p + g.period * gate * err_p
        raw_f = state.I_f + g.period * gate * err_f
        I_p = np.clip(raw_p, -lim_p, lim_p)
        I_f = float(np.clip(raw_f, -lim_f, lim_f))
        clamped = bool(np.any(I_p != raw_p) or I_f != raw_f)

        v_t = (np.eye(3) - np.outer(n, n)) @ (np.asarray(g.K_tp) * err_p
                                              + np.asarray(g.K_ti) * I_p)
        J_pinv, damped = damped_pinv(J, g.singular_jacobian)
        status |= STATUS_JACOBIAN_DAMPED if damped else 0
        theta_dot_t = J_pinv @ v_t
        theta_dot_f = (J.T @ n) * (g.K_fp * err_f + g.K_fi * I_f) / np.asarray(g.Lambda)

        theta_dot_e = np.zeros(nj)
        I_e = state.I_e
        if law.has_suppression:
            M = model.mass_matrix(q0)
            gv = model.gravity_vector(q0)
            fe = nj + self._fe
            M21f = M[np.ix_(fe, self._fj)]
            M22f = M[np.ix_(fe, fe)]
            e0f = -np.linalg.solve(self._K22f, gv[fe])
            de = e[self._fe] - e0f
            raw_e = state.I_e + g.period * gate * de
            I_e = np.clip(raw_e, -lim_e, lim_e)
            clamped = clamped or bool(np.any(I_e != raw_e))
            M21_pinv, damped_m = damped_pinv(M21f, g.singular_coupling)
            status |= STATUS_COUPLING_DAMPED if damped_m else 0
            K_ep = M21_pinv @ M22f @ np.diag(g.K_v)
            if g.law == "full":
                K_ei = M21_pinv @ (M22f @ np.diag(g.K_p) - self._K22f)
            else:
                K_ei = M21_pinv @ M22f @ np.diag(g.K_p)
            theta_dot_e[self._fj] = K_ep @ de + K_ei @ I_e

        free = law.free_joint_mask
        u = theta_dot_t + np.where(free, theta_dot_e, theta_dot_f)
        limit = np.asarray(g.theta_dot_limit)
        command = np.clip(u, -limit, limit)
        saturated = bool(np.any(np.abs(u) > limit))
        status |= STATUS_SATURATED if saturated else 0
        status |= STATUS_INTEGRATOR_CLAMPED if clamped else 0
        V_ref = None
        if g.G_r is not None and g.K_sv is not None:
            V_ref = np.asarray(g.G_r) * np.asarray(g.K_sv) * command
        outputs = [command, theta_dot_t, theta_dot_f, theta_dot_e]
        if V_ref is not None:
            outputs.append(V_ref)
        if not all(np.all(np.isfinite(x)) for x in outputs):  # pragma: no cover - guarded
            return refuse(STATUS_NOT_FINITE)
        new_state = ControllerState(I_p, I_f, np.asarray(I_e, dtype=float), saturated)
        return StepResult(command, theta_dot_t, theta_dot_f, np.where(free, theta_dot_e, 0.0),
                          V_ref, status), new_state


# ---- symbolic form for emission -------------------------------------------------------------


@dataclass(frozen=True)
class Program:
    """Straight-line code: ``assignments`` (symbol, expression) in evaluation order, then
    ``outputs`` (name -> flat row-major list of expressions) with their ``shapes``."""

    assignments: tuple[tuple[sp.Symbol, sp.Expr], ...]
    outputs: dict[str, list[sp.Expr]]
    shapes: dict[str, tuple[int, ...]]

    def operation_count(self) -> int:
        return int(sum(sp.count_ops(e) for _, e in self.assignments)
                   + sum(sp.count_ops(x) for v in self.outputs.values() for x in v))


class ProgramBuilder:
    """Builds a :class:`Program`; identical expressions get one symbol (hash-consing)."""

    def __init__(self, prefix: str = "w"):
        self.prefix = prefix
        self.assignments: list[tuple[sp.Symbol, sp.Expr]] = []
        self._known: dict[sp.Expr, sp.Symbol] = {}

    def let(self, expr: Any) -> Any:
        expr = sp.sympify(expr)
        if expr.is_Atom or (expr.is_Mul and len(expr.args) == 2 and expr.args[0] == -1
                            and expr.args[1].is_Atom):
            return expr
        if expr in self._known:
            return self._known[expr]
        symbol = sp.Symbol(f"{self.prefix}{len(self.assignments)}", real=True)
        self.assignments.append((symbol, expr))
        self._known[expr] = symbol
        return symbol

    def let_matrix(self, mat: sp.Matrix) -> sp.Matrix:
        return mat.applyfunc(self.let)

    def import_model(self, definitions: Sequence[tuple[sp.Symbol, sp.Expr]],
                     substitution: Mapping[sp.Symbol, Any]) -> dict[sp.Symbol, Any]:
        """Add the model's straight-line definitions with the coordinates replaced as in
        ``substitution``; returns the mapping for the model's intermediate symbols."""
        sub = dict(substitution)
        for symbol, expr in definitions:
            sub[symbol] = self.let(expr.xreplace(sub))
        return sub

    def build(self, outputs: Mapping[str, Any]) -> Program:
        flat: dict[str, list[sp.Expr]] = {}
        shapes: dict[str, tuple[int, ...]] = {}
        for name, value in outputs.items():
            if isinstance(value, sp.MatrixBase):
                shapes[name] = tuple(value.shape) if value.shape[1] != 1 else (value.shape[0],)
                flat[name] = [sp.sympify(x) for x in value]
            else:
                items = [sp.sympify(x) for x in value]
                shapes[name] = (len(items),)
                flat[name] = items
        used = set().union(*(x.free_symbols for v in flat.values() for x in v)) if flat else set()
        keep = []
        for symbol, expr in reversed(self.assignments):
            if symbol in used:
                keep.append((symbol, expr))
                used |= expr.free_symbols
        return _eliminate_common(keep[::-1], flat, shapes, self.prefix)


def _eliminate_common(assignments: list[tuple[sp.Symbol, sp.Expr]],
                      outputs: dict[str, list[sp.Expr]], shapes: dict[str, tuple[int, ...]],
                      prefix: str) -> Program:
    """SymPy's common-subexpression elimination across the whole program, then a stable
    topological order: each new temporary just before the first assignment that uses it."""
    flat = [e for _, e in assignments] + [x for v in outputs.values() for x in v]
    names = sp.numbered_symbols(f"{prefix}c", real=True)
    temps, reduced = sp.cse(flat, symbols=names, optimizations=None, order="none")
    n = len(assignments)
    defs = {s: e for s, e in temps}
    key: dict[sp.Symbol, float] = {}
    for i, (symbol, _) in enumerate(assignments):
        defs[symbol] = reduced[i]
        key[symbol] = float(i)
    users: dict[sp.Symbol, list[float]] = {t: [] for t, _ in temps}
    for i, expr in enumerate(reduced):  # assignments and then outputs, in order
        for t in expr.free_symbols & users.keys():
            users[t].append(float(i))
    for t, expr in reversed(temps):  # a temporary's users come after it in the list
        key[t] = min(users[t], default=float(len(reduced))) - 0.5
        for u in expr.free_symbols & users.keys():
            users[u].append(key[t])
    order: list[tuple[sp.Symbol, sp.Expr]] = []
    done: set[sp.Symbol] = set()

    def place(symbol: sp.Symbol) -> None:
        if symbol in done:
            return
        for dep in sorted(defs[symbol].free_symbols & defs.keys(), key=key.__getitem__):
            place(dep)
        done.add(symbol)
        order.append((symbol, defs[symbol]))

    for symbol in sorted(defs, key=key.__getitem__):
        place(symbol)
    out_exprs = iter(reduced[n:])
    new_outputs = {k: [next(out_exprs) for _ in v] for k, v in outputs.items()}
    return Program(tuple(order), new_outputs, shapes)


@dataclass(frozen=True)
class SymbolicStep:
    """The controller step and the model functions as straight-line SymPy programs.

    ``inputs``, ``state``, ``params`` map a group name to its symbols (flat, row-major);
    ``step`` computes the outputs ``theta_dot_com``, ``theta_dot_t``, ``theta_dot_f``,
    ``theta_dot_e`` (and ``V_ref``), the next state (``next_<group>``) and one boolean per
    status bit (``flag_<bit>``). ``functions`` are the model functions emitted beside the
    step: name -> (input groups, program). ``input_bounds`` are the conditions under which
    finite inputs are plausible (all must hold, else :data:`STATUS_IMPLAUSIBLE_INPUT`).
    """

    inputs: dict[str, list[sp.Symbol]]
    state: dict[str, list[sp.Symbol]]
    params: dict[str, list[sp.Symbol]]
    param_values: dict[str, list[float]]
    step: Program
    functions: dict[str, tuple[tuple[str, ...], Program]]
    input_bounds: tuple[sp.Expr, ...] = ()


def _syms(prefix: str, n: int) -> list[sp.Symbol]:
    return [sp.Symbol(f"{prefix}[{i}]", real=True) for i in range(n)]


def _max(a: Any, b: Any) -> sp.Expr:
    return sp.Max(a, b, evaluate=False)


def _min(a: Any, b: Any) -> sp.Expr:
    return sp.Min(a, b, evaluate=False)


def _abs(a: Any) -> sp.Expr:
    return sp.Abs(a, evaluate=False)


def _det(G: sp.Matrix) -> sp.Expr:
    k = G.shape[0]
    if k == 1:
        return G[0, 0]
    if k == 2:
        return G[0, 0] * G[1, 1] - G[0, 1] * G[1, 0]
    return (G[0, 0] * (G[1, 1] * G[2, 2] - G[1, 2] * G[2, 1])
            - G[0, 1] * (G[1, 0] * G[2, 2] - G[1, 2] * G[2, 0])
            + G[0, 2] * (G[1, 0] * G[2, 1] - G[1, 1] * G[2, 0]))


def _sym_damped_pinv(b: ProgramBuilder, A: sp.Matrix, sigma0: sp.Symbol
                     ) -> tuple[sp.Matrix, sp.Expr]:
    """Symbolic damped pseudo-inverse (Gram matrix up to 3x3) and the 'damped' condition."""
    r, c = A.shape
    G = b.let_matrix(A * A.T if r <= c else A.T * A)
    k = G.shape[0]
    if k > 3:
        raise ModelgenError(
            f"the controller needs the pseudo-inverse of a {r}x{c} matrix, a {k}x{k} solve; "
            "code generation supports up to 3x3 (at most 3 joints, or 3 free joints or free "
            "deflections)")
    det = b.let(_det(G))
    trace = sum(G[i, i] for i in range(k))
    ref = b.let(sigma0**2 * (trace / k) ** (k - 1))
    # ref = 0 only where G = 0 (then det = 0 too): full damping, without dividing by zero.
    ratio = b.let(sp.Piecewise((det / ref, sp.StrictGreaterThan(ref, 0)), (0, True)))
    mu2 = b.let(sigma0**2 * _max(0, 1 - ratio))
    Gd = b.let_matrix(G + mu2 * sp.eye(k))
    if k == 1:
        adj = sp.Matrix([[1]])
    else:
        adj = b.let_matrix(Gd.adjugate(method="berkowitz"))
    inv_det = b.let(1 / _det(Gd))
    inv = b.let_matrix(adj * inv_det)
    pinv = b.let_matrix(A.T * inv if r <= c else inv * A.T)
    return pinv, sp.StrictLessThan(det, ref) | sp.Eq(ref, 0)


def _parameters(law: ControlLaw) -> tuple[dict[str, list[sp.Symbol]], dict[str, list[float]]]:
    g = law.gains
    nj, mf = law.model.n_joints, len(law.free_deflection_index)
    values: dict[str, list[float]] = {
        "period": [g.period], "K_tp": list(g.K_tp), "K_ti": list(g.K_ti), "K_fp": [g.K_fp],
        "K_fi": [g.K_fi], "K_v": list(g.K_v), "K_p": list(g.K_p), "Lambda": list(g.Lambda),
        "theta_dot_limit": list(g.theta_dot_limit), "integrator_limit": list(g.integrator_limit),
        "theta_limit": list(g.theta_limit), "deflection_limit": list(g.deflection_limit),
        "force_limit": [g.force_limit], "reach_limit": [g.reach_limit],
        "singular_jacobian": [g.singular_jacobian], "singular_coupling": [g.singular_coupling]}
    if g.G_r is not None and g.K_sv is not None:
        values["G_r"], values["K_sv"] = list(g.G_r), list(g.K_sv)
    sizes = {"K_v": mf, "K_p": mf, "Lambda": nj, "theta_dot_limit": nj, "G_r": nj, "K_sv": nj,
             "theta_limit": nj, "deflection_limit": law.model.n - nj}
    symbols = {k: ([sp.Symbol(k, real=True)] if k in SCALAR_PARAMS else
                   _syms(k, sizes.get(k, len(v)))) for k, v in values.items()}
    return symbols, values


#: Parameters that are scalars (the others are arrays).
SCALAR_PARAMS = ("period", "K_fp", "K_fi", "force_limit", "reach_limit", "singular_jacobian",
                 "singular_coupling")


def _symbolic_step(law: ControlLaw) -> SymbolicStep:
    model, g = law.model, law.gains
    S = model.symbolic
    nj, m = model.n_joints, model.n - model.n_joints
    fj, fe = law.free_joint_index, law.free_deflection_index
    mf = len(fe)
    P, values = _parameters(law)
    par = {k: (v[0] if k in SCALAR_PARAMS else v) for k, v in P.items()}

    theta, e, p_d = _syms("theta", nj), _syms("e", m), _syms("p_d", 3)
    f_n, f_d, t = (sp.Symbol(s, real=True) for s in ("f_n", "f_d", "t"))
    I_p, I_e = _syms("I_p", 3), _syms("I_e", mf)
    I_f, sat = sp.Symbol("I_f", real=True), sp.Symbol("saturated", real=True)

    b = ProgramBuilder()
    keys = ("end_effector_position", "end_effector_jacobian")
    sub = b.import_model(S.used_definitions(keys), dict(zip(S.q, theta + e, strict=True)))
    p = b.let_matrix(S.compact["end_effector_position"].xreplace(sub))
    J = b.let_matrix(S.compact["end_effector_jacobian"].xreplace(sub)[:, :nj])

    grad_expr = list(law.constraint.symbolic_gradient)
    if all(gi.is_Number for gi in grad_expr):  # a plane: the normal is a constant
        gv = np.asarray(grad_expr, dtype=float).ravel()
        n = sp.Matrix([float(v) for v in gv / np.linalg.norm(gv)])
    else:
        at_p = {X: p[0], Y: p[1], Z: p[2], T: t}
        grad = b.let_matrix(sp.Matrix([gi.xreplace(at_p) for gi in grad_expr]))
        n = b.let_matrix(grad / sp.sqrt((grad.T * grad)[0]))

    gate = b.let(1 - sat)
    per = par["period"]
    lim_p, lim_f, lim_e = P["integrator_limit"]
    err_p = b.let_matrix(sp.Matrix(p_d) - p)
    err_f = b.let(f_d - f_n)
    raw_p = [b.let(I_p[i] + per * gate * err_p[i]) for i in range(3)]
    raw_f = b.let(I_f + per * gate * err_f)
    new_I_p = [b.let(_min(_max(v, -lim_p), lim_p)) for v in raw_p]
    new_I_f = b.let(_min(_max(raw_f, -lim_f), lim_f))
    clamp_flags = [sp.StrictGreaterThan(_abs(v), lim_p) for v in raw_p]
    clamp_flags.append(sp.StrictGreaterThan(_abs(raw_f), lim_f))

    motion = b.let_matrix(sp.Matrix([P["K_tp"][i] * err_p[i] + P["K_ti"][i] * new_I_p[i]
                                     for i in range(3)]))
    v_t = b.let_matrix((sp.eye(3) - n * n.T) * motion)
    J_pinv, j_damped = _sym_damped_pinv(b, J, par["singular_jacobian"])
    theta_dot_t = b.let_matrix(J_pinv * v_t)
    force = b.let(par["K_fp"] * err_f + par["K_fi"] * new_I_f)
    Jn = b.let_matrix(J.T * n)
    theta_dot_f = [b.let(Jn[i] * force / P["Lambda"][i]) for i in range(nj)]

    theta_dot_e: list[Any] = [sp.S.Zero] * nj
    new_I_e: list[Any] = []
    flags: dict[int, Any] = {STATUS_JACOBIAN_DAMPED: j_damped}
    functions: dict[str, tuple[tuple[str, ...], Program]] = {}
    if law.has_suppression:
        keys0 = ("mass_matrix", "gravity_vector")
        q0 = {**dict(zip(S.q[:nj], theta, strict=True)), **{s: 0 for s in S.q[nj:]}}
        sub0 = b.import_model(S.used_definitions(keys0), q0)
        rows = [nj + int(i) for i in fe]
        M0 = S.compact["mass_matrix"]
        M21f = b.let_matrix(sp.Matrix([[M0[r, int(c)] for c in fj] for r in rows]).xreplace(sub0))
        M22f = b.let_matrix(sp.Matrix([[M0[r, c] for c in rows] for r in rows]).xreplace(sub0))
        g2f = [S.compact["gravity_vector"][r].xreplace(sub0) for r in rows]
        K22f = law.free_stiffness
        K22f_inv = np.linalg.inv(K22f)
        e0f = [b.let(-sum(float(K22f_inv[i, k]) * g2f[k] for k in range(mf)))
               for i in range(mf)]
        de = [b.let(e[int(fe[i])] - e0f[i]) for i in range(mf)]
        raw_e = [b.let(I_e[i] + per * gate * de[i]) for i in range(mf)]
        new_I_e = [b.let(_min(_max(v, -lim_e), lim_e)) for v in raw_e]
        clamp_flags += [sp.StrictGreaterThan(_abs(v), lim_e) for v in raw_e]
        M21_pinv, m_damped = _sym_damped_pinv(b, M21f, par["singular_coupling"])
        flags[STATUS_COUPLING_DAMPED] = m_damped
        B = b.let_matrix(M21_pinv * M22f)
        K_ep = b.let_matrix(B * sp.diag(*P["K_v"]))
        if g.law == "full":
            K_ei = b.let_matrix(M21_pinv * (M22f * sp.diag(*P["K_p"])
                                            - sp.Matrix(K22f.tolist())))
        else:
            K_ei = b.let_matrix(B * sp.diag(*P["K_p"]))
        te = b.let_matrix(K_ep * sp.Matrix(de) + K_ei * sp.Matrix(new_I_e))
        for k, j in enumerate(fj):
            theta_dot_e[int(j)] = te[k]
        gain_program = b.build({"K_ep": K_ep})
        functions["vibration_gain"] = (("theta", "params"), gain_program)

    free = law.free_joint_mask
    u = [b.let(theta_dot_t[i] + (theta_dot_e[i] if free[i] else theta_dot_f[i]))
         for i in range(nj)]
    lim = P["theta_dot_limit"]
    command = [b.let(_min(_max(u[i], -lim[i]), lim[i])) for i in range(nj)]
    sat_any = sp.Or(*[sp.StrictGreaterThan(_abs(u[i]), lim[i]) for i in range(nj)])
    flags[STATUS_SATURATED] = sat_any
    flags[STATUS_INTEGRATOR_CLAMPED] = sp.Or(*clamp_flags)

    outputs: dict[str, Any] = {
        "theta_dot_com": command, "theta_dot_t": list(theta_dot_t),
        "theta_dot_f": [theta_dot_f[i] if not free[i] else sp.S.Zero for i in range(nj)],
        "theta_dot_e": [theta_dot_e[i] if free[i] else sp.S.Zero for i in range(nj)],
    }
    if "G_r" in P:
        outputs["V_ref"] = [P["G_r"][i] * P["K_sv"][i] * command[i] for i in range(nj)]
    outputs.update({"next_I_p": new_I_p, "next_I_f": [new_I_f], "next_I_e": new_I_e,
                    "next_saturated": [sp.Piecewise((1, sat_any), (0, True))]})
    outputs.update({f"flag_{bit}": [cond] for bit, cond in sorted(flags.items())})
    step = b.build(outputs)

    q_all = _syms("q", model.n)
    qmap = dict(zip(S.q, q_all, strict=True))
    for name, key, out, cols in (("mass_matrix", "mass_matrix", "M", None),
                                 ("gravity_vector", "gravity_vector", "g", None),
                                 ("end_effector_position", "end_effector_position", "p", None),
                                 ("joint_jacobian", "end_effector_jacobian", "J", nj)):
        fb = ProgramBuilder()
        fsub = fb.import_model(S.used_definitions((key,)), qmap)
        mat = S.compact[key].xreplace(fsub)
        if cols is not None:
            mat = mat[:, :cols]
        functions[name] = (("q",), fb.build({out: fb.let_matrix(mat)}))

    inputs = {"theta": theta, "e": e, "p_d": p_d, "f_n": [f_n], "f_d": [f_d]}
    if law.constraint.is_rheonomous:
        inputs["t"] = [t]
    state = {"I_p": I_p, "I_f": [I_f], "I_e": I_e, "saturated": [sat]}
    # the same comparisons as plausible_inputs, in the same order of operations
    bounds = [sp.LessThan(_abs(x), lim) for x, lim in zip(theta, P["theta_limit"], strict=True)]
    bounds += [sp.LessThan(_abs(x), lim) for x, lim in zip(e, P["deflection_limit"],
                                                            strict=True)]
    bounds += [sp.LessThan(_abs(f), par["force_limit"]) for f in (f_n, f_d)]
    bounds += [sp.LessThan(_abs(x), par["reach_limit"]) for x in p_d]  # before the squares
    squares = sp.Add(*[sp.Mul(x, x, evaluate=False) for x in p_d], evaluate=False)
    bounds.append(sp.LessThan(squares, sp.Mul(par["reach_limit"], par["reach_limit"],
                                              evaluate=False)))
    return SymbolicStep(inputs=inputs, state=state, params=P, param_values=values, step=step,
                        functions=dict(sorted(functions.items())), input_bounds=tuple(bounds))
