"""Batched numeric kernels of a derived model: CasADi functions mapped over N configurations.

The statics (:mod:`modelgen.analysis.statics`), the decomposition and
:meth:`~modelgen.analysis.constraint.Constraint.jacobian_many` evaluate the same few quantities
at many configurations at once. :func:`kernels` gives, per model (built once, cached while the
model lives), CasADi functions fused from the model's own functions, expanded to SX where
possible and mapped over a batch:

* :meth:`Kernels.kinematics`: end-effector position ``p`` and Jacobian ``j_q``;
* :meth:`Kernels.static`: the deflection rows of the static equations under gravity,
  ``dV_e/de + g_e``, their derivative in the deflections (``K22 + d g_e / de``, exact by
  automatic differentiation) and the gravity rows ``g_e`` alone;
* :meth:`Kernels.mass`: the mass matrix ``M``.

Configurations are rows: ``Q`` has shape (N, n), ordered as ``model.coordinates`` (joints
first, then the ``m = n - n_joints`` deflections).
"""

from __future__ import annotations

import weakref
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

if TYPE_CHECKING:  # pragma: no cover
    from ..model.numeric import Model


class Kernels:
    """CasADi functions of one model, fused and mapped over batches of configurations.

    Attributes ``n`` (coordinates), ``nj`` (joints) and ``m`` (deflections). Build with
    :func:`kernels` (cached per model) rather than directly."""

    def __init__(self, model: Model):
        n, nj = model.n, model.n_joints
        q = ca.MX.sym("q", n)
        f = model.functions
        p = f["end_effector_position"](q)
        jac = f["end_effector_jacobian"](q)
        g = f["gravity_vector"](q)
        force = f["elastic_force"](q)
        stiff = f["stiffness_matrix"](q)
        defl = list(range(nj, n))
        resid = (force + g)[defl]
        d_resid = stiff[defl, defl] + ca.jacobian(g, q)[defl, defl]
        self.n, self.nj, self.m = n, nj, n - nj
        self._kin = self._expand(ca.Function("kin", [q], [p, jac]))
        self._static = self._expand(ca.Function("static", [q], [resid, d_resid, g[defl]]))
        self._mass = f["mass_matrix"]
        self._maps: dict[tuple[str, int], ca.Function] = {}

    @staticmethod
    def _expand(fn: ca.Function) -> ca.Function:
        try:
            return fn.expand()
        except RuntimeError:  # pragma: no cover - a model with MX functions
            return fn

    def _mapped(self, key: str, fn: ca.Function, N: int) -> ca.Function:
        if (key, N) not in self._maps:
            self._maps[(key, N)] = fn.map(N)
        return self._maps[(key, N)]

    def kinematics(self, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """End-effector position ``p`` shape (N, 3) [m] and Jacobian ``j_q`` shape (N, 3, n)
        [m/rad, m/m] at the configurations ``Q`` (N, n)."""
        N = len(Q)
        p, jac = self._mapped("kin", self._kin, N)(Q.T)
        p = np.asarray(p).T
        jac = np.asarray(jac).reshape(3, N, self.n).transpose(1, 0, 2)
        return p, jac

    def static(self, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """At the configurations ``Q`` (N, n): the deflection rows of ``dV_e/dq + g`` shape
        (N, m) [N, N m], their derivative in the deflections (N, m, m) and the gravity rows
        ``g_e`` alone (N, m)."""
        N = len(Q)
        res, dres, grav = self._mapped("static", self._static, N)(Q.T)
        res = np.asarray(res).T.reshape(N, self.m)
        dres = np.asarray(dres).reshape(self.m, N, self.m).transpose(1, 0, 2)
        grav = np.asarray(grav).T.reshape(N, self.m)
        return res, dres, grav

    def mass(self, Q: np.ndarray) -> np.ndarray:
        """The mass matrix ``M`` at the configurations ``Q`` (N, n): shape (N, n, n)."""
        N = len(Q)
        out = np.asarray(self._mapped("mass", self._mass, N)(Q.T))
        return out.reshape(self.n, N, self.n).transpose(1, 0, 2)


_KERNELS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def kernels(model: Model) -> Kernels:
    """The :class:`Kernels` of ``model``, built on first use and cached while it lives."""
    try:
        return _KERNELS[model]
    except KeyError:
        kern = _KERNELS[model] = Kernels(model)
        return kern


__all__ = ["Kernels", "kernels"]
