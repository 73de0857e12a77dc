"""The wall of the closed-loop plant: a compliant plane with Coulomb friction (paper Sec. 5.3,
Eq. 25), its contact force on the end-effector numerically and as CasADi SX terms, and its
plane as a :class:`~modelgen.analysis.constraint.Constraint`."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import casadi as ca
import numpy as np

from ..analysis.constraint import Constraint

if TYPE_CHECKING:  # pragma: no cover
    from ..model.numeric import Model


@dataclass(frozen=True)
class Wall:
    """A compliant plane wall with Coulomb friction (paper Sec. 5.3, Eq. 25).

    Parameters
    ----------
    normal : (3,) unit vector; the wall is the plane ``normal . p = offset`` and the arm lives
        on the side ``normal . p < offset``. Normalised on construction.
    offset : [m]
    stiffness : k_e [N/m], the penalty spring.
    friction : Coulomb coefficient mu [-].
    friction_band : [m/s], the tangential speed below which friction is linear in the speed.
    """

    normal: tuple[float, float, float] = (0.0, 1.0, 0.0)
    offset: float = 0.0
    stiffness: float = 1.0e4
    friction: float = 0.0
    friction_band: float = 1.0e-3

    def __post_init__(self) -> None:
        n = np.asarray(self.normal, dtype=float).reshape(-1)
        if n.shape != (3,) or not np.all(np.isfinite(n)) or np.linalg.norm(n) < 1e-12:
            raise ValueError(f"wall normal must be a nonzero 3-vector, got {self.normal!r}")
        object.__setattr__(self, "normal", tuple(float(x) for x in n / np.linalg.norm(n)))
        for name in ("offset", "stiffness", "friction", "friction_band"):
            value = float(getattr(self, name))
            if not math.isfinite(value):
                raise ValueError(f"wall {name} must be finite, got {value}")
            object.__setattr__(self, name, value)
        if self.stiffness < 0 or self.friction < 0:
            raise ValueError("wall stiffness and friction must not be negative")
        if self.friction_band <= 0:
            raise ValueError(f"wall friction_band must be positive, got {self.friction_band}")

    @property
    def n(self) -> np.ndarray:
        """The unit normal, shape (3,)."""
        return np.asarray(self.normal)

    def penetration(self, p: Any) -> float:
        """delta = n . p - offset [m] (positive inside the wall); ``p`` shape (3,) [m]."""
        return float(self.n @ np.asarray(p, dtype=float) - self.offset)

    def normal_force(self, p: Any) -> float:
        """f_n = k_e max(delta, 0) [N], the magnitude of the contact force (>= 0)."""
        return self.stiffness * max(self.penetration(p), 0.0)

    def contact_force(self, p: Any) -> np.ndarray:
        """F = -f_n n [N], the normal force the wall exerts on the end-effector, shape (3,)."""
        return -self.normal_force(p) * self.n

    def friction_force(self, p: Any, v: Any) -> np.ndarray:
        """F_f = -mu f_n v_t / max(|v_t|, band) [N], shape (3,); ``v`` the end-effector
        velocity (3,) [m/s], ``v_t = (I - n n^T) v``."""
        v = np.asarray(v, dtype=float)
        vt = v - self.n * (self.n @ v)
        return -self.friction * self.normal_force(p) * vt / max(np.linalg.norm(vt),
                                                                 self.friction_band)

    def energy(self, p: Any) -> float:
        """Energy stored in the penalty spring, 0.5 k_e max(delta, 0)^2 [J]."""
        return 0.5 * self.stiffness * max(self.penetration(p), 0.0) ** 2

    def constraint(self) -> Constraint:
        """The wall's plane as the constraint ``phi = n . p - offset`` (the arm at phi < 0)."""
        return Constraint.plane(self.normal, self.offset)


#: The wall's numbers as the plant's parameters, in this order (see :func:`wall_parameters`).
WALL_PARAMETERS = ("stiffness", "friction", "friction_band", "normal_x", "normal_y", "normal_z",
                   "offset")


def wall_parameters(wall: Wall | None) -> np.ndarray:
    """The wall's numbers in the order of :data:`WALL_PARAMETERS`, shape (7,): k_e [N/m], mu,
    band [m/s], the unit normal, offset [m]. No wall is a wall of zero stiffness."""
    if wall is None:
        return np.array([0.0, 0.0, 1.0, 0.0, 1.0, 0.0, 0.0])
    return np.array([wall.stiffness, wall.friction, wall.friction_band, *wall.normal,
                     wall.offset])


def contact_terms(p: Any, v: Any, parameters: Any) -> tuple[Any, Any]:
    """SX contact force (normal + friction, 3,) [N] on the end-effector at position ``p`` (3,)
    [m] moving at ``v`` (3,) [m/s], and f_n [N]; ``parameters`` the wall's numbers in the
    order of :data:`WALL_PARAMETERS` (symbols or numbers), so that one expression serves
    every wall."""
    stiffness, friction, band = parameters[0], parameters[1], parameters[2]
    normal, offset = parameters[3:6], parameters[6]
    fn = stiffness * ca.fmax(ca.dot(normal, p) - offset, 0)
    vt = v - normal * ca.dot(normal, v)
    # max(|v_t|, band) written as sqrt(max(v_t.v_t, band^2)): differentiable at v_t = 0
    speed = ca.sqrt(ca.fmax(ca.dot(vt, vt), band ** 2))
    return -fn * normal - friction * fn * vt / speed, fn


def generalised_wall_force(model: Model, wall: Wall | None, q: Any, qd: Any = None
                           ) -> np.ndarray:
    """tau_gen = J_ee^T (F + F_f), shape (n,) [N m, N]; friction only when ``qd`` is given."""
    q = np.asarray(q, dtype=float).reshape(-1)
    if wall is None:
        return np.zeros(model.n)
    p = model.end_effector_position(q)
    J = model.end_effector_jacobian(q)
    force = wall.contact_force(p)
    if qd is not None:
        force = force + wall.friction_force(p, J @ np.asarray(qd, dtype=float))
    return J.T @ force


__all__ = ["WALL_PARAMETERS", "Wall", "contact_terms", "generalised_wall_force",
           "wall_parameters"]
