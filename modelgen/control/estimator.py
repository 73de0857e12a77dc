"""The estimator: raw sensor readings in, the joint angles, deflections, their rates and the
contact force the control law uses out, designed at generation time from the arm's
``sensors:`` section and the model (:func:`design_estimator`), run here in NumPy
(:class:`ReferenceEstimator`, the reference the emitted estimator is checked against).

Every sample (period T of the controller):

* joints: the encoders' angles; rates by a filtered difference
  ``w <- a w + (1 - a) (theta - theta_prev) / T`` with ``a = exp(-2 pi f_c T)``, ``f_c`` the
  section's ``rate_cutoff``;
* deflections, ``estimator: static`` (the paper's way): ``e = E (y - offset)``, ``E`` the
  pseudo-inverse of the gauges' matrix over the deflections (the static strain relation of
  :mod:`modelgen.model.measurement`), rates by the same filtered difference;
* deflections, ``estimator: kalman``: a steady-state Kalman filter on the deflections'
  dynamics linearized at the posture, joints held: state ``x = (e, e_dot, e_eq)``,
  ``M_ee e_ddot = -K (e - e_eq) - D e_dot + w``, the equilibrium ``e_eq`` (gravity, contact,
  the joints' accelerations) a random walk; the acceleration noise ``w`` of intensity
  :data:`ACCELERATION_NOISE`, the walk :data:`EQUILIBRIUM_NOISE`, the gauges' noise from the
  description (at least :data:`MIN_GAUGE_NOISE`). The transition ``Phi`` and gain ``L`` are
  computed for the postures of a grid over the joints ``M_ee`` depends on (Chebyshev points
  over the nominal posture +- :data:`GRID_HALF_WIDTH`, :data:`GRID_POINTS` per joint) and
  interpolated by the polynomial through them (in the joint clamped to the grid);
* the contact force: ``f_n = (a . y_f) / (a . a)``, ``a = (R_ee^T n)`` on the sensor's axes
  at the estimated ``q``, ``n`` the wall's unit normal at the nominal posture (exact for a
  plane wall), ``a . a`` at least :data:`MIN_FORCE_PROJECTION`; 0 without a force sensor.

Status bits (warnings, the outputs still valid): :data:`ESTIMATOR_GAUGE_RANGE` (a reading
beyond its gauge's range), :data:`ESTIMATOR_INNOVATION` (a Kalman innovation beyond
:data:`INNOVATION_LIMIT` of its standard deviation); :data:`ESTIMATOR_NOT_FINITE` (negative)
refuses a sample with a reading that is not finite (the state unchanged, outputs zero).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import ArmError
from .law import ControlLaw

#: Status bits of the estimator (positive: warnings; negative: the sample refused).
ESTIMATOR_GAUGE_RANGE = 1
ESTIMATOR_INNOVATION = 2
ESTIMATOR_NOT_FINITE = -1
ESTIMATOR_STATUS = (("GAUGE_RANGE", ESTIMATOR_GAUGE_RANGE, "a gauge reading beyond its range"),
                    ("INNOVATION", ESTIMATOR_INNOVATION,
                     "a Kalman innovation beyond its limit"),
                    ("NOT_FINITE", ESTIMATOR_NOT_FINITE, "a reading is not finite"))
#: Intensity of the deflections' unmodelled acceleration [m/s^2/sqrt(Hz)] (Kalman).
ACCELERATION_NOISE = 1.0
#: Intensity of the equilibrium deflection's random walk [m/s/sqrt(Hz)] (Kalman).
EQUILIBRIUM_NOISE = 0.02
#: The gauge noise the Kalman filter assumes at least [strain] (so that noise-free gauges
#: still give a well-posed filter).
MIN_GAUGE_NOISE = 1e-8
#: An innovation beyond this many of its standard deviations sets ESTIMATOR_INNOVATION.
INNOVATION_LIMIT = 6.0
#: The least ``a . a`` the force estimate divides by (axes nearly along the wall give a
#: small force, never a division by zero).
MIN_FORCE_PROJECTION = 1e-6
#: The gain grid: half its width about the nominal posture [rad] and its points per joint.
GRID_HALF_WIDTH = math.radians(30.0)
GRID_POINTS = 7
#: The most postures of a gain grid (the points per joint are lowered to stay below it).
MAX_GRID = 64
#: A joint whose angle changes M_ee by less than this (relative) is left off the grid.
GRID_SENSITIVITY = 1e-9


@dataclass(frozen=True)
class EstimatorDesign:
    """Everything the estimator runs with (module docstring), computed at generation time.

    Sizes: NJ joints, NE deflections, G gauges, NF force axes, S = 3 NE Kalman states,
    P monomials. ``encoder_order[j]`` is the encoder reading joint ``j``; ``E`` (NE, G) the
    static map, ``Ge`` (G, NE) the gauges over the deflections; ``grid_joints`` the joint
    indices the gains depend on, normalised by ``u = clip((theta - centre) / half, -1, 1)``;
    ``exponents`` (P tuples) the monomials ``prod u_j^k_j``; ``phi`` (S, S, P), ``gain``
    (S, G, P) and ``sigma`` (G, P) their coefficients (the innovations' standard
    deviations); ``force_normal`` (3,) the wall's unit normal."""

    kind: str
    period: float
    joints: tuple[str, ...]
    deflections: tuple[str, ...]
    gauges: tuple[str, ...]
    force_axes: tuple[int, ...]
    encoder_order: tuple[int, ...]
    offset: np.ndarray
    range: np.ndarray
    E: np.ndarray
    Ge: np.ndarray
    rate_alpha: float
    grid_joints: tuple[int, ...]
    centre: np.ndarray
    half: np.ndarray
    exponents: tuple[tuple[int, ...], ...]
    phi: np.ndarray
    gain: np.ndarray
    sigma: np.ndarray
    force_normal: np.ndarray

    @property
    def sizes(self) -> dict[str, int]:
        return {"NJ": len(self.joints), "NE": len(self.deflections), "NG": len(self.gauges),
                "NF": len(self.force_axes)}

    def monomials(self, theta: np.ndarray) -> np.ndarray:
        """The interpolation's monomials (P,) at the joint angles ``theta`` (NJ,)."""
        u = np.clip((theta[list(self.grid_joints)] - self.centre) / self.half, -1.0, 1.0)
        return np.array([math.prod(u[j] ** k for j, k in enumerate(ks))
                         for ks in self.exponents])


def design_estimator(law: ControlLaw, kind: str | None = None) -> EstimatorDesign:
    """The estimator of ``law``'s arm (``kind``: ``static`` or ``kalman``, default the
    section's ``estimator``). Raises :class:`ArmError` naming the ``sensors`` field when the
    sensors cannot give the law its inputs."""
    from ..model.measurement import measurement_model

    model, arm = law.model, law.model.arm
    s = arm.sensors
    kind = kind or s.estimator
    mm = measurement_model(arm)
    nj = model.n_joints
    by_joint = {e.joint: k for k, e in enumerate(s.encoders)}
    missing = [j for j in model.joint_names if j not in by_joint]
    if missing:
        raise ArmError(f"the estimator needs an encoder on every moving joint; none on "
                       f"{', '.join(missing)}", source=arm.source, field="sensors.encoders")
    Ge = mm.gauge_matrix[:, nj:]
    if model.n > nj and (not len(Ge) or np.linalg.matrix_rank(Ge) < model.n - nj):
        raise ArmError("the strain gauges do not determine the deflections "
                       f"{', '.join(model.deflection_names)} (give gauges whose strains "
                       "tell every deflection apart)", source=arm.source,
                       field="sensors.strain_gauges")
    T = float(law.gains.period)
    q0 = _nominal_q(law)
    normal = np.asarray(law.constraint.normal(model.end_effector_position(q0)), dtype=float)
    grid_joints, centre, half, exponents, nodes = _grid(law, q0)
    ne = model.n - nj
    phi = np.zeros((3 * ne, 3 * ne, len(nodes)))
    gain = np.zeros((3 * ne, len(Ge), len(nodes)))
    sigma = np.zeros((len(Ge), len(nodes)))
    if kind == "kalman":
        R = np.diag(np.maximum(mm.noise[:len(Ge)], MIN_GAUGE_NOISE) ** 2)
        for k, node in enumerate(nodes):
            q = q0.copy()
            q[list(grid_joints)] = centre + half * np.asarray(node)
            phi[:, :, k], gain[:, :, k], sigma[:, k] = _kalman_at(model, q, Ge, R, T)
    V = np.array([[math.prod(u ** e for u, e in zip(node, ks, strict=True)) for ks in exponents]
                  for node in nodes]) if nodes else np.ones((1, 1))
    Vinv = np.linalg.inv(V)
    return EstimatorDesign(
        kind=kind, period=T, joints=model.joint_names, deflections=model.deflection_names,
        gauges=tuple(g.name for g in s.strain_gauges), force_axes=mm.force_axes,
        encoder_order=tuple(by_joint[j] for j in model.joint_names),
        offset=mm.gauge_offset, range=mm.gauge_range, E=_rounded(np.linalg.pinv(Ge)), Ge=Ge,
        rate_alpha=float(_rounded(math.exp(-2.0 * math.pi * s.rate_cutoff * T))),
        grid_joints=grid_joints, centre=centre, half=half, exponents=exponents,
        phi=_polynomial(phi @ Vinv.T), gain=_polynomial(gain @ Vinv.T),
        sigma=_polynomial(sigma @ Vinv.T), force_normal=_rounded(normal / np.linalg.norm(normal)))


#: Significant digits of the numbers the design computes (a factorisation's last bits differ
#: between CPUs; rounded, the emitted numbers do not).
DIGITS = 10


def _rounded(a: Any) -> np.ndarray:
    """``a`` rounded to :data:`DIGITS` significant digits, entries below 1e-13 of its largest
    set to zero."""
    a = np.asarray(a, dtype=float)
    top = np.abs(a).max() if a.size else 0.0
    out = np.array([float(f"{v:.{DIGITS}g}") for v in a.ravel()]).reshape(a.shape)
    out[np.abs(a) < 1e-13 * top] = 0.0
    return out


def _polynomial(coeffs: np.ndarray) -> np.ndarray:
    """Interpolation coefficients (..., P) cleaned: in each entry those below 1e-11 of its
    largest (a constant entry's fitting noise) zero, then :func:`_rounded`."""
    out = coeffs.copy()
    top = np.abs(out).max(axis=-1, keepdims=True)
    out[np.abs(out) < 1e-11 * top] = 0.0
    return _rounded(out)


def _nominal_q(law: ControlLaw) -> np.ndarray:
    """The nominal posture (joints from the task, deflections zero), (n,)."""
    model = law.model
    q = np.zeros(model.n)
    nominal = law.model.arm.task.nominal
    for i, name in enumerate(model.joint_names):
        q[i] = float(nominal.get(name, 0.0))
    return q


def _grid(law: ControlLaw, q0: np.ndarray) -> tuple[tuple[int, ...], np.ndarray, np.ndarray,
                                                   tuple[tuple[int, ...], ...], list]:
    """The joints M_ee depends on, the grid's centre and half-width, the monomials' exponents
    and the grid's nodes (normalised, in [-1, 1]^d)."""
    model = law.model
    nj = model.n_joints
    M0 = model.mass_matrix(q0)[nj:, nj:]
    joints = []
    for j in range(nj):
        q = q0.copy()
        q[j] += 0.3
        Mj = model.mass_matrix(q)[nj:, nj:]
        if np.abs(Mj - M0).max() > GRID_SENSITIVITY * np.abs(M0).max():
            joints.append(j)
    d = len(joints)
    points = GRID_POINTS
    while d and points > 2 and points**d > MAX_GRID:
        points -= 1
    cheb = [math.cos(math.pi * (2 * i + 1) / (2 * points)) for i in range(points)]
    nodes = [tuple(p) for p in itertools.product(cheb, repeat=d)] if d else [()]
    exponents = tuple(itertools.product(range(points), repeat=d)) if d else ((),)
    return (tuple(joints), q0[joints], np.full(d, GRID_HALF_WIDTH), exponents, nodes)


def _kalman_at(model: Any, q: np.ndarray, Ge: np.ndarray, R: np.ndarray,
               T: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The discrete transition (S, S), the steady-state Kalman gain (S, G) and the
    innovations' standard deviations (G,) at the posture ``q``."""
    import scipy.linalg

    nj = model.n_joints
    ne = model.n - nj
    M = model.mass_matrix(q)[nj:, nj:]
    K = model.stiffness_matrix(q)[nj:, nj:]
    D = model.damping_matrix(q)[nj:, nj:]
    Minv = np.linalg.inv(M)
    Z, eye = np.zeros((ne, ne)), np.eye(ne)
    A = np.block([[Z, eye, Z], [-Minv @ K, -Minv @ D, Minv @ K], [Z, Z, Z]])
    Qc = np.diag(np.concatenate([np.zeros(ne), np.full(ne, ACCELERATION_NOISE**2),
                                 np.full(ne, EQUILIBRIUM_NOISE**2)]))
    S = 3 * ne
    van_loan = scipy.linalg.expm(np.block([[-A, Qc], [np.zeros((S, S)), A.T]]) * T)
    Phi = van_loan[S:, S:].T
    Qd = Phi @ van_loan[:S, S:]
    Qd = 0.5 * (Qd + Qd.T)
    H = np.hstack([Ge, np.zeros((len(Ge), 2 * ne))])
    P = scipy.linalg.solve_discrete_are(Phi.T, H.T, Qd, R)   # the predicted covariance
    innovation = H @ P @ H.T + R
    L = P @ H.T @ np.linalg.inv(innovation)
    return Phi, L, np.sqrt(np.diag(innovation))


@dataclass
class EstimatorState:
    """What the estimator carries between samples."""

    started: bool
    theta: np.ndarray
    theta_dot: np.ndarray
    x: np.ndarray             # static: (e, e_dot) (2 NE); kalman: (e, e_dot, e_eq) (3 NE)


@dataclass(frozen=True)
class Estimate:
    """One sample's estimate: ``theta`` (NJ) [rad], ``theta_dot`` [rad/s], ``e`` (NE) [m, rad],
    ``e_dot``, ``f_n`` [N] and the status bits."""

    theta: np.ndarray
    theta_dot: np.ndarray
    e: np.ndarray
    e_dot: np.ndarray
    f_n: float
    status: int


class ReferenceEstimator:
    """The estimator in NumPy (module docstring); ``force_coefficients(q)`` gives
    ``R_ee(q)^T n`` on the sensor's axes (NF,), e.g. from the measurement model."""

    def __init__(self, design: EstimatorDesign, force_coefficients: Any):
        self.d = design
        self.force_coefficients = force_coefficients
        self.reset()

    def reset(self) -> None:
        nj, ne = len(self.d.joints), len(self.d.deflections)
        self.state = EstimatorState(False, np.zeros(nj), np.zeros(nj),
                                    np.zeros((3 if self.d.kind == "kalman" else 2) * ne))

    def step(self, gauges: Any, encoders: Any, force: Any) -> Estimate:
        """One sample: the gauges' readings (G,) [-], the encoders' (in the section's order)
        [rad] and the force sensor's (NF,) [N]."""
        d, st = self.d, self.state
        y, enc, yf = (np.asarray(v, dtype=float).ravel() for v in (gauges, encoders, force))
        nj, ne = len(d.joints), len(d.deflections)
        if not all(np.all(np.isfinite(v)) for v in (y, enc, yf)):
            zero = np.zeros(nj)
            return Estimate(zero, zero, np.zeros(ne), np.zeros(ne), 0.0, ESTIMATOR_NOT_FINITE)
        a, T = d.rate_alpha, d.period
        theta = enc[list(d.encoder_order)]
        strain = y - d.offset
        status = ESTIMATOR_GAUGE_RANGE if np.any(np.abs(y) > d.range) else 0
        e_static = d.E @ strain
        if not st.started:
            theta_dot = np.zeros(nj)
            x = np.concatenate([e_static, np.zeros(ne)] + ([e_static] if d.kind == "kalman"
                                                           else []))
        else:
            theta_dot = a * st.theta_dot + (1.0 - a) * (theta - st.theta) / T
            if d.kind == "static":
                rate = a * st.x[ne:] + (1.0 - a) * (e_static - st.x[:ne]) / T
                x = np.concatenate([e_static, rate])
            else:
                m = d.monomials(theta)
                xp = (d.phi @ m) @ st.x
                nu = strain - d.Ge @ xp[:ne]
                x = xp + (d.gain @ m) @ nu
                if np.any(np.abs(nu) > INNOVATION_LIMIT * (d.sigma @ m)):
                    status |= ESTIMATOR_INNOVATION
        f_n = 0.0
        if d.force_axes:
            c = np.asarray(self.force_coefficients(np.concatenate([theta, x[:ne]])),
                           dtype=float).ravel()
            f_n = float(c @ yf / max(c @ c, MIN_FORCE_PROJECTION))
        self.state = EstimatorState(True, theta, theta_dot, x)
        return Estimate(theta, theta_dot, x[:ne].copy(), x[ne:2 * ne].copy(), f_n, status)


def force_coefficients(law: ControlLaw, design: EstimatorDesign) -> Any:
    """``q -> (R_ee(q)^T n)`` on the force sensor's axes (NF,), from the CasADi measurement
    model at the design's normal."""
    from ..model.measurement import measurement_casadi

    h = measurement_casadi(law.model.arm)
    first = len(design.gauges) + len(design.joints)
    normal = design.force_normal

    def coefficients(q: np.ndarray) -> np.ndarray:
        return np.array(h(q, 1.0, normal)).ravel()[first:]

    return coefficients
