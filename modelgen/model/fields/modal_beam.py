"""The beam field of a rod with mass reduced to a few modes (``modes: N`` on a beam-field link
with rod mass): a Craig-Bampton projection of the node model (:class:`ModalBeamField`).

The node model (:class:`~modelgen.model.fields.beam_nodes.BeamNodesField`) has five
coordinates per node; most of them describe the rod's own high modes, which the controller
cannot see and which set the integrator's step. The modal field keeps the tip node's five
coordinates ``e_b`` (the boundary: the next link, the tip mass and the sensors' tip
deflections attach there, so they keep their names) and replaces the interior nodes' ``e_i``
by the ``N`` lowest modes ``Phi`` of the rod clamped at both ends (root and tip: the
fixed-interface modes) on top of the static shapes ``Psi = -K_ii^-1 K_ib`` the tip coordinates
impose::

    e = T [e_b; eta],   T = [[1, 0], [Psi, Phi]]

Every quantity of the node model that is linear in ``e`` (the tip's and the rod stations'
motion, a strain gauge's reading) becomes linear in the reduced coordinates through ``T``; the
stiffness becomes ``T^T K T`` (exact in statics for any ``N``: ``Psi`` are the static
shapes), the rod's mass ``T^T M T`` by the same quadrature. ``N = 0`` is Guyan's reduction onto
the tip node; ``N`` = every interior coordinate is the node model in other coordinates.

The interior problem separates exactly into in-plane bending (``u_y``, ``r_z``), out-of-plane
bending (``u_z``, ``r_y``) and torsion (``r_x``); each is solved on its own (a round rod's two
bending planes have equal frequencies, which one joint problem would mix), the modes sorted by
frequency (in-plane first on a tie). Each mode is scaled so that its modal mass is the rod's
mass (its amplitude ``eta`` [m] is then the root-mean-square displacement of the rod's
material) and signed so that its first component of at least half its largest is positive.
Structural damping is the node model's: ``beta`` of the full link's first mode, on ``T^T K T``.
:func:`reduction` reports the retained modes' frequencies and the first dropped one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import lru_cache
from typing import Any

import numpy as np

from ...errors import ArmError
from ..elements import ElasticLink, beam_coordinate_names, interior_coordinates
from .base import TipMotion
from .beam_nodes import BeamNodesField

#: The interior problem's three separate groups of node coordinates.
GROUPS = (("uy", "rz"), ("uz", "ry"), ("rx",))
#: Entries of the projected matrices and motions below this fraction of their scale are
#: rounding (the exact zeros of the Craig-Bampton structure): set to zero.
CLEAN = 1e-12

NODES = BeamNodesField()


def nodal_link(link: ElasticLink) -> ElasticLink:
    """``link`` with every node kept (its coordinates the node model's, as without
    ``modes``)."""
    names = beam_coordinate_names(link.name, link.named_deflections, link.elements, link.twist)
    return replace(link, modes=None, deflections=names)


@dataclass(frozen=True)
class ModalReduction:
    """A link's Craig-Bampton basis: ``basis`` (n_nodes, n) maps the reduced coordinates
    (ordered as the modal link's ``deflections``) to the node model's (ordered as
    :func:`nodal_link`'s); ``frequencies`` [Hz] every clamped-clamped mode of the interior
    (ascending), of which the first ``kept`` are retained; ``kinds`` each mode's group
    (``"y"``, ``"z"`` bending, ``"x"`` torsion)."""

    basis: np.ndarray
    frequencies: tuple[float, ...]
    kinds: tuple[str, ...]
    kept: int

    @property
    def first_dropped(self) -> float:
        """The lowest clamped-clamped frequency left out [Hz] (inf when none is)."""
        return self.frequencies[self.kept] if self.kept < len(self.frequencies) else math.inf


def reduction(link: ElasticLink) -> ModalReduction:
    """The Craig-Bampton basis of a modal link (module docstring); cached per link."""
    return _reduction(link)


@lru_cache(maxsize=64)
def _reduction(link: ElasticLink) -> ModalReduction:
    full = nodal_link(link)
    M, K = NODES.own_matrices(full)
    dofs = full.beam_dofs()
    boundary = [k for k, (node, _) in enumerate(dofs) if node == link.elements]
    interior = [k for k, (node, _) in enumerate(dofs) if node != link.elements]
    n_modes = link.modes or 0
    basis = np.zeros((len(dofs), len(boundary) + n_modes))
    basis[boundary, range(len(boundary))] = 1.0
    if interior:
        K_ii = K[np.ix_(interior, interior)]
        basis[np.ix_(interior, range(len(boundary)))] = -np.linalg.solve(
            K_ii, K[np.ix_(interior, boundary)])
    modes = []
    rod_mass = link.rod_mass if link.rod_mass > 0 else 1.0
    for g, group in enumerate(GROUPS):
        rows = [k for k in interior if dofs[k][1] in group]
        if not rows:
            continue
        import scipy.linalg

        values, vectors = scipy.linalg.eigh(K[np.ix_(rows, rows)], M[np.ix_(rows, rows)])
        for value, vector in zip(values, vectors.T, strict=True):
            vector = vector * math.sqrt(rod_mass / float(vector @ M[np.ix_(rows, rows)] @ vector))
            big = np.flatnonzero(np.abs(vector) >= 0.5 * np.abs(vector).max())[0]
            full_vector = np.zeros(len(dofs))
            full_vector[rows] = vector * math.copysign(1.0, vector[big])
            frequency = math.sqrt(max(float(value), 0.0)) / (2.0 * math.pi)
            modes.append((float(f"{frequency:.9e}"), g, full_vector))
    modes.sort(key=lambda m: (m[0], m[1]))
    for j, (_, _, vector) in enumerate(modes[:n_modes]):
        basis[:, len(boundary) + j] = vector
    return ModalReduction(_cleaned(basis), tuple(m[0] for m in modes),
                          tuple("yzx"[m[1]] for m in modes), n_modes)


def _cleaned(A: np.ndarray) -> np.ndarray:
    """``A`` with the entries below :data:`CLEAN` of its largest set to zero."""
    out = A.copy()
    out[np.abs(out) < CLEAN * max(float(np.abs(A).max()), 1e-300)] = 0.0
    return out


def project_motion(motion: TipMotion, basis: np.ndarray) -> TipMotion:
    """A section's motion in the node coordinates turned into the reduced ones: each rate
    and rotation coefficient ``c`` (per node coordinate) becomes ``basis^T c``."""
    n = basis.shape[1]
    rates = np.zeros((3, n))
    for k, rate in motion.translation_rates.items():
        rates += np.outer(rate, basis[k])
    translation_rates = {}
    scale = max(float(np.abs(rates).max()), 1e-300)
    for j in range(n):
        if np.abs(rates[:, j]).max() > CLEAN * scale:
            translation_rates[j] = tuple(float(v) for v in rates[:, j])
    rotations = []
    for axis, coeffs in motion.rotations:
        row = sum((c * basis[k] for k, c in coeffs.items()), np.zeros(n))
        top = max(float(np.abs(row).max()), 1e-300)
        reduced = {j: float(row[j]) for j in range(n) if abs(row[j]) > CLEAN * top}
        if reduced:
            rotations.append((axis, reduced))
    return TipMotion(translation=motion.translation, translation_rates=translation_rates,
                     rotations=tuple(rotations))


def project_coefficients(coeffs: dict[int, float], basis: np.ndarray) -> dict[int, float]:
    """Coefficients of a linear form in the node coordinates (by index) in the reduced ones."""
    row = sum((c * basis[k] for k, c in coeffs.items()), np.zeros(basis.shape[1]))
    top = max(float(np.abs(row).max()), 1e-300)
    return {j: float(row[j]) for j in range(len(row)) if abs(row[j]) > CLEAN * top}


class ModalBeamField(BeamNodesField):
    """A beam-field rod with mass reduced to its tip node and ``modes`` clamped-clamped modes
    (module docstring)."""

    name = "beam-modes"

    def tip_motion(self, link: ElasticLink) -> TipMotion:
        """The tip node's motion (the boundary coordinates: unchanged but for the order)."""
        return project_motion(NODES.tip_motion(nodal_link(link)), reduction(link).basis)

    def station_motion(self, link: ElasticLink, element: int, xi: float) -> TipMotion:
        """The node model's section motion (:meth:`BeamNodesField.station_motion`) in the
        reduced coordinates."""
        return project_motion(NODES.station_motion(nodal_link(link), element, xi),
                              reduction(link).basis)

    def stiffness_matrix(self, link: ElasticLink) -> np.ndarray:
        """``T^T K T`` (n, n), ``K`` the node model's root-clamped stiffness."""
        T = reduction(link).basis
        K = T.T @ NODES.stiffness_matrix(nodal_link(link)) @ T
        K = 0.5 * (K + K.T)
        scale = np.sqrt(np.outer(np.diag(K), np.diag(K)))
        K[np.abs(K) < CLEAN * scale] = 0.0
        return K

    def rayleigh_beta(self, link: ElasticLink) -> float:
        """The node model's damping coefficient (of the full link's first mode) [s]."""
        return NODES.rayleigh_beta(nodal_link(link))

    def check(self, arm: Any, link: ElasticLink, path: str) -> None:
        """The node model's checks, and ``modes`` within the interior's coordinates."""
        NODES.check(arm, nodal_link(link), path)
        most = interior_coordinates(link.elements)
        if not 0 <= (link.modes or 0) <= most:
            raise ArmError(f"modes: {link.modes} is more than the {most} clamped modes of "
                           f"{link.elements} element(s)", source=arm.source,
                           field=f"{path}.modes")
        if len(link.deflections) != 5 + (link.modes or 0):
            raise ArmError(f"field: beam with modes needs the tip node's 5 coordinates and "
                           f"one per mode (it has {len(link.deflections)}; a link built in code "
                           "gets them from modelgen.model.elements.elastic_link_in_field)",
                           source=arm.source, field=path)
