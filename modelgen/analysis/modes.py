"""Modal analysis of the deflections: natural frequencies, damping ratios and mode shapes.

Two problems at a configuration ``q`` (shape ``(n,)``, ordered as ``model.coordinates``):

* **Joints locked** (``servo=None``): the deflection block of the linearised equations of
  motion, ``K22 phi = omega^2 M22 phi`` with ``M22`` the deflection block of ``M(q)`` and
  ``K22`` that of the stiffness matrix. Without structural damping every mode is undamped and
  the frequencies are real; with it (``model.damping_matrix``, the elastic links'
  ``damping_ratio`` or ``rayleigh_beta``) the deflection block ``M22 edd + D22 ed + K22 e = 0``
  is solved in first-order form like the servo problem below, and each mode reports its
  undamped natural frequency, damping ratio and (``Modes.damped_frequencies_hz``) damped
  frequency.
* **Servo in the loop** (``servo`` = per-joint velocity gains ``Lambda`` [N m s/rad]): each
  joint is driven by the velocity servo ``tau = Lambda (theta_dot_com - theta_dot)`` with
  ``theta_dot_com = 0``, so the whole linearised system is::

      M(q) qdd + D qd + K_lin(q) q = 0,   D = diag(Lambda, 0) + D_s(q),
      K_lin = d/dq [g(q) + dV_e/dq(q)] = K + dg/dq          (gravity stiffness included)

  with ``D_s`` the structural damping matrix (zero by default).

  (the Coriolis terms are quadratic in ``qd`` and drop out of the linearisation). Its
  first-order form ``B xd = A x`` with ``x = [q; qd]``, ``A = [[0, I], [-K_lin, -D]]``,
  ``B = diag(I, M)`` has eigenvalues ``s``. **Rule**: a mode is *oscillatory* when ``s`` is
  complex, ``Im s > IMAG_TOL * |s|``; one mode is reported per conjugate pair (the one with
  ``Im s > 0``), with the undamped natural frequency ``|s| / (2 pi)`` [Hz] and the damping ratio
  ``zeta = -Re s / |s|``. Eigenvalues within ``RIGID_TOL`` times the largest finite ``|s|`` of
  zero count as rigid (a zero double root splits numerically into a tiny spurious pair). Real
  eigenvalues (the rigid-body motion of a joint with no position
  stiffness, overdamped joint motion, or a statically unstable direction) are not modes; they
  are kept in :attr:`Modes.non_oscillatory` for inspection.

``gravity_stiffness`` chooses whether ``dg/dq`` enters the stiffness: by default it does with
the servo and does not with locked joints (the plain ``K22``/``M22`` problem). With very stiff
servos (``Lambda -> infinity``) the servo-in-loop frequencies tend to the locked ones computed
*with the same* stiffness, so compare like with like when it matters (for ADAM the gravity
stiffness moves the deflection frequencies by well under 1 %).

A mass matrix that is singular (a coordinate that moves no inertia, such as a twist under a
massless hand) has no modes: :class:`~modelgen.errors.SingularMassMatrixError` names the
coordinate instead of returning frequencies from it.

``q`` should normally be a static equilibrium (the deflections from
:func:`modelgen.static_deflection`); the linearisation is about ``q`` whatever it is.
Modes along a path of configurations: :mod:`modelgen.analysis.modes_path` (its
:func:`modes_along` and :class:`ModesAlongPath` are importable from here too).
"""

from __future__ import annotations

import logging
import math
import weakref
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from ..errors import ArmError, ModelgenError, SingularMassMatrixError
from ..model.numeric import Model
from ..model.settings import ControllerSettings
from ..model.singular import PIVOT_TOLERANCE, singular_coordinates

log = logging.getLogger(__name__)

#: An eigenvalue ``s`` of the servo-in-loop system is oscillatory when ``Im s > IMAG_TOL |s|``.
IMAG_TOL = 1e-9

#: Eigenvalues with ``|s| <= RIGID_TOL * max |s|`` are rigid-body motion, not modes.
RIGID_TOL = 1e-7

_LINEAR_STIFFNESS: weakref.WeakKeyDictionary[Model, ca.Function] = weakref.WeakKeyDictionary()


class ModesError(ModelgenError):
    """A modal analysis cannot be done (bad gains, a deflection that moves no mass)."""


@dataclass(frozen=True, eq=False)
class Modes:
    """Modes at one configuration, sorted by increasing frequency.

    Attributes
    ----------
    frequencies_hz : numpy.ndarray, shape (k,)
        Undamped natural frequencies [Hz] (``|s| / 2 pi`` with the servo).
    damping_ratios : numpy.ndarray, shape (k,)
        Damping ratios ``zeta = -Re s / |s|`` [-]; zeros with the joints locked and no
        structural damping.
    shapes : Mapping[str, numpy.ndarray]
        Coordinate name -> its component in each mode, shape (k,) [rad or m per unit mode],
        over all of ``model.coordinates`` (joint components zero when locked). Each mode is
        scaled so that its largest-magnitude component is exactly 1. Real when locked without
        damping; complex otherwise (the phase of each component relative to that largest one).
    q : numpy.ndarray, shape (n,)
        The configuration [rad, m].
    servo : numpy.ndarray or None, shape (n_joints,)
        The velocity gains ``Lambda`` [N m s/rad]; None when the joints are locked.
    eigenvalues : numpy.ndarray, shape (k,), complex
        ``s`` of each mode [rad/s] (``i omega`` when locked).
    non_oscillatory : numpy.ndarray, shape (r,), complex
        The eigenvalues the rule dropped (real or infinite) [rad/s]; empty when locked without
        damping.
    gravity_stiffness : bool
        Whether ``dg/dq`` was part of the stiffness.
    """

    frequencies_hz: np.ndarray
    damping_ratios: np.ndarray
    shapes: Mapping[str, np.ndarray]
    q: np.ndarray
    servo: np.ndarray | None
    eigenvalues: np.ndarray
    non_oscillatory: np.ndarray
    gravity_stiffness: bool

    @property
    def n_modes(self) -> int:
        return int(self.frequencies_hz.shape[0])

    @property
    def locked(self) -> bool:
        return self.servo is None

    @property
    def damped_frequencies_hz(self) -> np.ndarray:
        """Damped frequencies ``Im s / 2 pi`` [Hz], shape (k,)."""
        return self.eigenvalues.imag / (2.0 * math.pi)

    def shape_matrix(self, coordinates: Sequence[str] | None = None) -> np.ndarray:
        """The mode shapes as columns, shape (len(coordinates), k) (default: all coordinates
        in model order)."""
        names = list(self.shapes) if coordinates is None else list(coordinates)
        return np.array([self.shapes[name] for name in names])

    def table(self, where: str = "of the free arm (touching nothing)") -> str:
        """A plain-text table: one line per mode (numbered by frequency from 1) with
        frequency, damping and dominant coordinate, under a title saying whose modes they are
        (``where``) and whether the joints are locked or servoed."""
        kind = "joints locked" if self.locked else "velocity servo in the loop"
        lines = [f"{self.n_modes} modes {where}, {kind}:",
                 f"{'mode':>4}  {'f [Hz]':>10}  {'zeta':>8}  dominant"]
        names = list(self.shapes)
        for k in range(self.n_modes):
            column = np.abs(np.array([self.shapes[n][k] for n in names]))
            lines.append(f"{k + 1:>4}  {self.frequencies_hz[k]:>10.4f}  "
                         f"{self.damping_ratios[k]:>8.5f}  {names[int(np.argmax(column))]}")
        return "\n".join(lines)


# ---- what a field leaves out -------------------------------------------------------------------


def torsion_left_out(arm: Any) -> tuple[str, ...]:
    """The elastic links of ``arm`` (an :class:`~modelgen.model.arm.Arm`) that have a
    torsional rigidity ``GJ`` but no twist coordinate in their field, so that their torsion
    modes are missing from a modal analysis: a cantilever link without ``twist: true``, and a
    massless rod in the beam field (its torsion is condensed). A beam-field rod with mass
    (its nodes twist) and a twisting cantilever keep theirs."""
    return tuple(link.name for link in arm.elastic_links
                 if link.GJ is not None and not link.twist and not link.has_beam_nodes)


def torsion_note(arm: Any) -> str | None:
    """One line naming the links of :func:`torsion_left_out` (None when there are none)."""
    links = torsion_left_out(arm)
    if not links:
        return None
    return (f"note: {', '.join(links)} {'has' if len(links) == 1 else 'have'} GJ but no "
            "torsion coordinate in this elastic field (a cantilever without 'twist: true', or "
            "a massless rod in the beam field), so their torsion modes are left out of these "
            "tables; --compare-fields compares the fields, and 'twist: true' or a rod's mass "
            "in the beam field gives the torsion its coordinates")


# ---- gains ------------------------------------------------------------------------------------


def servo_gains(model: Model, *, settings: ControllerSettings | None) -> np.ndarray:
    """The velocity gains ``Lambda`` [N m s/rad] of the controller ``settings`` (the arm
    file's are ``arm.controller``), shape (n_joints,), in joint order. Raises
    :class:`ArmError` naming ``controller.Lambda`` when there are none (None: an arm file
    without a ``controller:`` section)."""
    if settings is None:
        raise ArmError("missing required field (the servo velocity gains)",
                       source=model.arm.source, field="controller.Lambda")
    return _servo_vector(model, settings.Lambda)


def _servo_vector(model: Model, servo: Any) -> np.ndarray:
    """Gains from an array (n_joints,), a scalar, a mapping joint -> gain or an object with a
    ``Lambda`` attribute (:class:`modelgen.control.Gains`)."""
    names = model.joint_names
    if hasattr(servo, "Lambda"):
        servo = servo.Lambda
    if isinstance(servo, Mapping):
        unknown = sorted(set(map(str, servo)) - set(names))
        missing = [n for n in names if n not in servo]
        if unknown or missing:
            raise ModesError(f"servo gains by joint name need exactly {list(names)}"
                             f"{f'; unknown {unknown}' if unknown else ''}"
                             f"{f'; missing {missing}' if missing else ''}")
        servo = [servo[n] for n in names]
    try:
        gains = np.asarray(servo, dtype=float)
    except (TypeError, ValueError):
        raise ModesError(f"servo gains must be numbers, got {servo!r}") from None
    if gains.ndim == 0:
        gains = np.full(len(names), float(gains))
    if gains.shape != (len(names),):
        raise ModesError(f"expected {len(names)} servo gains {list(names)}, got shape "
                         f"{gains.shape}")
    if not np.all(np.isfinite(gains)) or np.any(gains < 0):
        raise ModesError(f"servo gains must be finite and non-negative [N m s/rad], got "
                         f"{gains.tolist()}")
    return gains


# ---- the analysis -----------------------------------------------------------------------------


def linear_stiffness(model: Model, q: Any, *, gravity: bool = True) -> np.ndarray:
    """The linearised stiffness ``K_lin = d/dq [dV_e/dq + g]`` at ``q``, shape (n, n)
    [N/m, N, N m/rad]; without ``gravity`` just ``K``. Exact (CasADi automatic
    differentiation), symmetrised (it is a Hessian of the potential energy)."""
    q = model._q(q)
    if not gravity:
        return model.stiffness_matrix(q)
    fn = _LINEAR_STIFFNESS.get(model)
    if fn is None:
        qs = ca.SX.sym("q", model.n)
        force = model.functions["gravity_vector"](qs) + model.functions["elastic_force"](qs)
        fn = ca.Function("linear_stiffness", [qs], [ca.jacobian(force, qs)], ["q"], ["K_lin"])
        _LINEAR_STIFFNESS[model] = fn
    K = np.asarray(fn(q), dtype=float)
    return 0.5 * (K + K.T)


def deflection_modes(model: Model, q: Any, *, servo: Any = None,
                     gravity_stiffness: bool | None = None,
                     contact: tuple[Any, float] | None = None) -> Modes:
    """Natural frequencies, damping ratios and mode shapes at the configuration ``q``.

    Parameters
    ----------
    model : Model
    q : array_like, shape (n,)
        Configuration ``[theta; e]`` [rad, m], ordered as ``model.coordinates``.
    servo : array_like (n_joints,), float, Mapping[str, float] or Gains, optional
        Per-joint velocity-servo gains ``Lambda`` [N m s/rad] (a mapping by joint name, or a
        :class:`modelgen.control.Gains`; :func:`servo_gains` reads a controller's). None locks
        the joints.
    gravity_stiffness : bool, optional
        Include ``dg/dq`` in the stiffness. Default: True with the servo, False when locked.
    contact : (Constraint, float), optional
        A wall in the loop: the constraint ``phi(p) = 0`` the end-effector touches at ``q`` and
        the wall's normal stiffness ``k_w`` [N/m]. It adds ``k_w j_n^T j_n`` to the stiffness,
        ``j_n = (grad phi / |grad phi|) J`` the normal row of the end-effector Jacobian (a
        bilateral spring: the contact is assumed kept; friction is left out). None: the free
        arm.

    Returns
    -------
    Modes
        Locked: one mode per deflection coordinate (``m`` modes; fewer with structural
        damping when a mode is overdamped). With the servo: the oscillatory modes by the rule
        of the module docstring (at most ``n``).

    Raises
    ------
    ModesError
        Bad gains.
    SingularMassMatrixError
        The mass matrix (its deflection block when locked) is singular at ``q``: the named
        coordinate moves no inertia (e.g. a twist without tip or rod inertia).
    """
    q = model._q(q)
    if gravity_stiffness is None:
        gravity_stiffness = servo is not None
    M = model.mass_matrix(q)
    K = linear_stiffness(model, q, gravity=gravity_stiffness)
    if contact is not None:
        K = K + contact_stiffness(model, q, *contact)
    D = model.damping_matrix(q)
    if servo is None:
        nj = model.n_joints
        _refuse_singular(model, q, M[nj:, nj:], model.deflection_names)
        if not D[nj:, nj:].any():
            return _locked(model, q, M, K, gravity_stiffness)
        return _first_order(model, q, M[nj:, nj:], D[nj:, nj:], K[nj:, nj:], None,
                            gravity_stiffness)
    gains = _servo_vector(model, servo)
    _refuse_singular(model, q, M, model.coordinates)
    D = D.copy()
    D[np.arange(model.n_joints), np.arange(model.n_joints)] += gains
    return _first_order(model, q, M, D, K, gains, gravity_stiffness)


def contact_stiffness(model: Model, q: Any, constraint: Any, stiffness: float) -> np.ndarray:
    """The stiffness a wall of normal stiffness ``stiffness`` [N/m] adds at ``q``,
    ``k_w j_n^T j_n`` with ``j_n`` the unit-normal row of the end-effector Jacobian of the
    constraint ``phi(p) = 0`` (a :class:`~modelgen.analysis.constraint.Constraint`); shape
    (n, n) [N/m, N, N m/rad]."""
    if not (math.isfinite(stiffness) and stiffness > 0):
        raise ModesError(f"the wall stiffness must be a positive number of N/m, got {stiffness}")
    q = model._q(q)
    grad = np.asarray(constraint.gradient(model.end_effector_position(q)), dtype=float)
    norm = float(np.linalg.norm(grad))
    if not norm > 0:
        raise ModesError("the constraint's gradient vanishes at the end-effector: no normal")
    j_n = (grad / norm) @ model.end_effector_jacobian(q)
    return stiffness * np.outer(j_n, j_n)


def _refuse_singular(model: Model, q: np.ndarray, M: np.ndarray,
                     names: Sequence[str]) -> None:
    """Raise :class:`SingularMassMatrixError` when ``M`` (over the coordinates ``names``) is
    numerically singular (:func:`modelgen.model.singular.singular_coordinates`)."""
    if not len(names):
        return
    bad = singular_coordinates(M, names)
    if bad:
        raise SingularMassMatrixError(
            f"no modes of {model.arm.name!r} at q = {np.round(q, 6).tolist()}: the mass "
            f"matrix{' (deflection block)' if len(names) < model.n else ''} is singular "
            f"(cond > {1 / PIVOT_TOLERANCE:.0e}); {', '.join(map(repr, bad))} "
            f"move{'s' if len(bad) == 1 else ''} no inertia (e.g. a twist without tip "
            "inertia, rod inertia or mass carried past the tip)", bad)


def _first_order(model: Model, q: np.ndarray, M: np.ndarray, D: np.ndarray, K: np.ndarray,
                 gains: np.ndarray | None, gravity_stiffness: bool) -> Modes:
    """The oscillatory modes of ``M xdd + D xd + K x = 0`` (the rule of the module
    docstring): over all coordinates with the servo (``gains`` per joint, already in ``D``),
    over the deflections when locked (``gains`` None)."""
    nj, n = model.n_joints, M.shape[0]
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-K, -D]])
    B = np.block([[np.eye(n), np.zeros((n, n))], [np.zeros((n, n)), M]])
    import scipy.linalg  # here: the modes' callers only

    s, vectors = scipy.linalg.eig(A, B)
    finite = np.isfinite(s)
    scale = np.max(np.abs(s[finite]), initial=0.0)
    nonrigid = finite & (np.abs(s) > RIGID_TOL * scale)
    oscillatory = nonrigid & (s.imag > IMAG_TOL * np.abs(s))
    conjugate = nonrigid & (s.imag < -IMAG_TOL * np.abs(s))
    dropped = s[~oscillatory & ~conjugate]
    if np.any(dropped[np.isfinite(dropped)].real > 0):
        log.warning("the linearised system at q = %s has a statically unstable direction "
                    "(real eigenvalue > 0)", np.array2string(q, precision=4))
    keep = np.flatnonzero(oscillatory)
    keep = keep[np.argsort(np.abs(s[keep]))]
    s_keep = s[keep]
    omega = np.abs(s_keep)
    zeta = -s_keep.real / omega
    if np.any(zeta < -IMAG_TOL):
        log.warning("an oscillatory mode is unstable (negative damping) at q = %s",
                    np.array2string(q, precision=4))
    shapes = _normalise(vectors[:n, keep])
    if gains is None:  # locked: joint components zero
        shapes = np.vstack([np.zeros((nj, shapes.shape[1]), complex), shapes])
    return Modes(frequencies_hz=omega / (2.0 * math.pi), damping_ratios=zeta,
                 shapes={name: shapes[i] for i, name in enumerate(model.coordinates)}, q=q,
                 servo=gains, eigenvalues=s_keep, non_oscillatory=np.sort_complex(dropped),
                 gravity_stiffness=gravity_stiffness)


def _locked(model: Model, q: np.ndarray, M: np.ndarray, K: np.ndarray,
            gravity_stiffness: bool) -> Modes:
    nj, n = model.n_joints, model.n
    M22, K22 = M[nj:, nj:], K[nj:, nj:]
    m = n - nj
    if m == 0:
        values, vectors = np.zeros(0), np.zeros((0, 0))
    else:
        import scipy.linalg

        values, vectors = scipy.linalg.eigh(K22, M22)  # M22 checked positive definite
    if np.any(values <= 0):
        log.warning("dropping %d locked mode(s) with non-positive stiffness at q = %s "
                    "(buckling under gravity?)", int(np.sum(values <= 0)),
                    np.array2string(q, precision=4))
        vectors = vectors[:, values > 0]
        values = values[values > 0]
    omega = np.sqrt(values)
    full = np.zeros((n, len(values)))
    full[nj:, :] = vectors
    shapes = _normalise(full).real + 0.0  # no negative zeros
    return Modes(frequencies_hz=omega / (2.0 * math.pi), damping_ratios=np.zeros(len(values)),
                 shapes={name: shapes[i] for i, name in enumerate(model.coordinates)}, q=q,
                 servo=None, eigenvalues=1j * omega, non_oscillatory=np.zeros(0, complex),
                 gravity_stiffness=gravity_stiffness)


def _normalise(vectors: np.ndarray) -> np.ndarray:
    """Scale each column so that its largest-magnitude entry is exactly 1."""
    out = np.array(vectors, dtype=complex)
    for k in range(out.shape[1]):
        i = int(np.argmax(np.abs(out[:, k])))
        out[:, k] = out[:, k] / out[i, k]
        out[i, k] = 1.0
    return out
