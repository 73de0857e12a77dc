"""What every elastic field supplies, and what follows from it for any field.

An elastic field says, for one elastic link, how the link's coordinates ``e`` move it and
what they store (:class:`ElasticField`):

* :meth:`~ElasticField.tip_motion`: the tip station's translation in the link frame, affine in
  ``e``, and the rotations of the frame carried past it, each about a fixed axis by an angle
  linear in ``e``;
* :meth:`~ElasticField.strain_energy`: the link's own strain energy [J], clamped at its root,
  as an expression in ``e`` (any backend scalar); the derivation takes the elastic forces and
  the stiffness matrix from it by differentiation;
* :meth:`~ElasticField.rod_stations`: quadrature stations of the rod's distributed mass (empty
  for a massless rod), which :mod:`modelgen.model.rod` turns into whole-rod integrals;
* :meth:`~ElasticField.rayleigh_beta`: the stiffness-proportional damping coefficient [s] (the
  damping matrix is ``beta`` times the link's own stiffness);
* :meth:`~ElasticField.check`: refuse, naming the link, what the field does not cover.

A field whose energy couples links (the condensed beam of massless rods) has two more
methods: ``chain_energy(arm, b, q)``, the energy of all its links at once, which then takes
the place of their own energies in the model (their own energies still carry the structural
damping), and ``check_chain(arm)``, its checks of the chain, run once per arm.

:class:`LinkField` gives the methods that follow from the others: the link's own mass and
stiffness matrices at zero deflection, its first frequency and the damping coefficient.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from ...errors import ArmError
from ..elements import ElasticLink, Matrix3
from ..reader import Vector3

#: The link frame's unit axes by name.
AXIS = {"x": (1.0, 0.0, 0.0), "y": (0.0, 1.0, 0.0), "z": (0.0, 0.0, 1.0)}
#: Gauss-Legendre points along a rod: 4 integrate the consistent mass of cubic shapes exactly
#: (the integrand of M is a polynomial of degree 6 in the position along the rod).
ROD_GAUSS_POINTS = 4


@dataclass(frozen=True)
class TipMotion:
    """Kinematics of a tip station relative to the link frame at the link root.

    ``translation`` is the constant part [m]; ``translation_rates[k]`` is the local vector the
    tip moves per unit of deflection ``k`` (an index into the link's ``deflections``).
    ``rotations`` are applied in order after the translation: each is ``(axis, {k: c})``, a
    rotation about the local unit ``axis`` by the angle ``sum(c * e_k)`` [rad].
    """

    translation: Vector3
    translation_rates: dict[int, Vector3]
    rotations: tuple[tuple[Vector3, dict[int, float]], ...]


@dataclass(frozen=True)
class RodStation:
    """A quadrature station of an elastic rod's distributed mass: ``motion`` as for the tip
    (relative to the link frame at the link root), ``mass`` [kg] and ``inertia`` [kg m^2] (3x3,
    in the station's turned frame) its quadrature weights, ``weight`` [m] the length of rod it
    stands for."""

    motion: TipMotion
    mass: float
    inertia: Matrix3 | None
    weight: float


class ElasticField(Protocol):
    """What the derivation needs to know about an elastic link (module docstring)."""

    name: str

    def tip_motion(self, link: ElasticLink) -> TipMotion: ...

    def strain_energy(self, link: ElasticLink, deflections: list[Any]) -> Any: ...

    def rod_stations(self, link: ElasticLink) -> tuple[RodStation, ...]: ...

    def rayleigh_beta(self, link: ElasticLink) -> float: ...

    def check(self, arm: Any, link: ElasticLink, path: str) -> None: ...


class LinkField:
    """The methods of a field that follow from its tip motion, rod stations and own stiffness
    (:meth:`stiffness_matrix`, which a field defines)."""

    name = "link"

    def tip_motion(self, link: ElasticLink) -> TipMotion:  # pragma: no cover - abstract
        raise NotImplementedError

    def rod_stations(self, link: ElasticLink) -> tuple[RodStation, ...]:  # pragma: no cover
        raise NotImplementedError

    def stiffness_matrix(self, link: ElasticLink) -> np.ndarray:  # pragma: no cover
        """The link's own stiffness (m, m) over its coordinates, clamped at its root."""
        raise NotImplementedError

    def check(self, arm: Any, link: ElasticLink, path: str) -> None:
        """Nothing to refuse by default."""

    def own_matrices(self, link: ElasticLink) -> tuple[np.ndarray, np.ndarray]:
        """The link's own mass and stiffness matrices in its deflections, clamped at its root
        and carrying nothing past its tip, at zero deflection: ``(M, K)``, each (m, m)."""
        return (own_mass(link, self.tip_motion(link), self.rod_stations(link)),
                self.stiffness_matrix(link))

    def first_frequency(self, link: ElasticLink) -> float:
        """The link's own fixed-base first natural frequency [rad/s] (:meth:`own_matrices`);
        directions that move no inertia are left out. Raises :class:`ArmError` when no
        direction has inertia."""
        M, K = self.own_matrices(link)
        finite = np.diag(M) > 1e-300
        if not finite.any():
            raise ArmError("the link's own deflections move no mass, so it has no first mode "
                           "to damp; give 'rayleigh_beta' [s] instead",
                           field=f"{link.name}.damping_ratio")
        import scipy.linalg

        values = scipy.linalg.eigh(K[np.ix_(finite, finite)], M[np.ix_(finite, finite)],
                                   eigvals_only=True)
        return float(math.sqrt(values.min()))

    def rayleigh_beta(self, link: ElasticLink) -> float:
        """The stiffness-proportional damping coefficient [s]: ``rayleigh_beta`` as given, or
        ``2 zeta / omega_1`` for a ``damping_ratio`` zeta of the link's own first mode
        (stiffness-proportional damping gives a mode of frequency omega the ratio
        ``beta omega / 2``); 0 without damping."""
        if link.rayleigh_beta is not None:
            return link.rayleigh_beta
        if not link.damping_ratio:
            return 0.0
        return 2.0 * link.damping_ratio / self.first_frequency(link)


def own_mass(link: ElasticLink, tip: TipMotion, rods: Sequence[RodStation]) -> np.ndarray:
    """The mass matrix (m, m) of a link's own deflections at zero deflection, clamped at its
    root: its tip body and rod stations, ``sum m Jv^T Jv + Jw^T I Jw`` with the stations'
    local Jacobians (a turn about the local axis ``a`` by ``c e_k`` is the column ``c a``)."""
    m = len(link.deflections)
    M = np.zeros((m, m))
    bodies = [(tip, link.tip_mass, link.tip_inertia)]
    bodies += [(st.motion, st.mass, st.inertia) for st in rods]
    for motion, mass, inertia in bodies:
        Jv = np.zeros((3, m))
        for k, rate in motion.translation_rates.items():
            Jv[:, k] = rate
        Jw = np.zeros((3, m))
        for axis, coeffs in motion.rotations:
            for k, c in coeffs.items():
                Jw[:, k] += c * np.asarray(axis)
        M += mass * Jv.T @ Jv
        if inertia is not None:
            M += Jw.T @ np.asarray(inertia) @ Jw
    return M


def gauss_points() -> list[tuple[float, float]]:
    """The :data:`ROD_GAUSS_POINTS` Gauss-Legendre points on [0, 1] with their weights (which
    sum to 1)."""
    points, weights = np.polynomial.legendre.leggauss(ROD_GAUSS_POINTS)
    return [(0.5 * (float(t) + 1.0), 0.5 * float(w)) for t, w in zip(points, weights,
                                                                     strict=True)]
