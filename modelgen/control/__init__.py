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

The subpackage: :mod:`~modelgen.control.gains` (gains, limits, statuses),
:mod:`~modelgen.control.law` (:class:`ControlLaw`, :func:`build_control_law`), and the law
itself, written once in :mod:`~modelgen.control.step` over a small backend, run by
:mod:`~modelgen.control.reference` (NumPy and the model's CasADi functions:
:class:`ReferenceController`) and by :mod:`~modelgen.control.symbolic` (the program builder:
:func:`~modelgen.control.symbolic.symbolic_step`, for code emission).
"""

from typing import Any

from ..model.settings import LAWS
from .gains import (
    GENERIC_LIMITS,
    INTEGRATOR_HORIZON,
    NONNEGATIVE_PARAMS,
    POSITIVE_PARAMS,
    STATUS_BAD_PARAMETER,
    STATUS_COUPLING_DAMPED,
    STATUS_IMPLAUSIBLE_INPUT,
    STATUS_INTEGRATOR_CLAMPED,
    STATUS_JACOBIAN_DAMPED,
    STATUS_NOT_FINITE,
    STATUS_SATURATED,
    Gains,
    default_limits,
)
from .law import ControlLaw, build_control_law
from .reference import (
    ControllerState,
    ReferenceController,
    StepResult,
    damped_pinv,
    plausible_inputs,
)

#: Names of :mod:`.symbolic` (the program builder for code emission, on SymPy), imported when
#: first used, so that a run of the law never imports SymPy.
_SYMBOLIC = ("SCALAR_PARAMS", "SymbolicStep", "symbolic_step")


def __getattr__(name: str) -> Any:
    if name in _SYMBOLIC:
        from . import symbolic

        return getattr(symbolic, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "GENERIC_LIMITS", "INTEGRATOR_HORIZON", "LAWS", "NONNEGATIVE_PARAMS", "POSITIVE_PARAMS",
    "SCALAR_PARAMS", "STATUS_BAD_PARAMETER", "STATUS_COUPLING_DAMPED",
    "STATUS_IMPLAUSIBLE_INPUT", "STATUS_INTEGRATOR_CLAMPED", "STATUS_JACOBIAN_DAMPED",
    "STATUS_NOT_FINITE", "STATUS_SATURATED", "ControlLaw", "ControllerState", "Gains",
    "ReferenceController", "StepResult", "SymbolicStep", "build_control_law", "damped_pinv",
    "default_limits", "plausible_inputs", "symbolic_step",
]
