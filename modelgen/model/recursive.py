"""M by the composite-rigid-body recursion and h by the recursive Newton-Euler algorithm,
written once for any scalar backend (used where
:func:`~modelgen.model.kinematics.recursive_quantities` says).

The chain is cut into *elementary joints*: each joint coordinate (a turn about its axis or a
move along it) and each elastic link's motion (its tip's translation, affine in the link's
deflections, and each of its rotations, by an angle linear in them). Everything between two
elementary joints is fixed geometry, folded into one transform in floats; every lumped mass
(point masses, bodies, elastic-link tips) belongs to the elementary joint before it, with its
mass, first moment and inertia about that joint's frame in floats. A backward pass
accumulates each joint's composite spatial inertia (mass ``m``, first moment ``h = m c``,
inertia ``I`` about the frame's origin, all in the joint's frame); then for each column ``S_b``
of joint ``b`` the spatial force ``F = I_c(b) S_b`` is carried towards the base and
``M_kl += S_a . F`` at each joint ``a`` on the way (Featherstone's CRBA). A column is
``(coordinate k, angular part w, linear part v)`` in its joint's frame: a revolute joint has
one, ``(k, axis, 0)``, a translation one ``(k, 0, rate)`` per coordinate, a rotation of an
elastic link one ``(k, c_k axis, 0)`` per coordinate in its angle.

Exact zeros and ones are trimmed by the algebra (:mod:`modelgen.model.algebra`), and the
fixed geometry is folded in floats, so that an axis-aligned offset or body costs no
multiplications; a fixed rotation's entries within :data:`GEOMETRY_SNAP` of 0 or +-1 are
taken as those, as the walk takes them (a right angle's cosine in floats). The rods' own mass
and the drives' inertia are not here: :func:`~modelgen.model.kinematics.equations_of_motion`
adds them, as for the expanded form. :func:`bias_terms` builds h (the Coriolis and
centrifugal terms) over the same elementary joints: each joint's velocity ``v = X v_parent +
S qd`` and bias acceleration ``a = X a_parent + v x S qd`` outwards, its masses' force ``f = I a
+ v x* I v`` inwards, summed towards the base, and ``h_k += S_k . f``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

from .algebra import Backend, Scalar, Vec, add, cross, dot, mul, rotation_matrix, vadd
from .arm import Arm
from .elements import ElasticLink, Joint, Offset, PointMass, RigidBody
from .fields import field_of

#: Fixed rotations' entries this close to 0 or +-1 are taken as those (as in the walk's
#: :func:`~modelgen.model.algebra.rotation_matrix`: cos(pi/2) = 6e-17 is 0; a URDF's
#: 1.57079632679 leaves 4.9e-12, kept).
GEOMETRY_SNAP = 1e-14
_EYE = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
Column = tuple[int, Vec, Vec]  # (coordinate index, angular part, linear part)


def _snap(x: float) -> float:
    for target in (0.0, 1.0, -1.0):
        if abs(x - target) < GEOMETRY_SNAP:
            return target
    return x


def _fmat(a: Sequence[Sequence[float]], c: Sequence[Sequence[float]]) -> list:
    return [[sum(a[i][k] * c[k][j] for k in range(3)) for j in range(3)] for i in range(3)]


def _fvec(a: Sequence[Sequence[float]], v: Sequence[float]) -> list:
    return [sum(a[i][k] * v[k] for k in range(3)) for i in range(3)]


@dataclass
class _Elementary:
    """One elementary joint: its frame in the frame of the joint before (``x_parent = R (rot
    x) + p``; ``rot`` the joint's own turn, None for a translation, ``R`` floats), its columns
    and the lumped masses it carries (floats, in its frame)."""

    rot: list | None
    R: list
    p: Vec
    columns: list[Column]
    mass: float = 0.0
    moment: list = field(default_factory=lambda: [0.0, 0.0, 0.0])
    inertia: list = field(default_factory=lambda: [[0.0] * 3 for _ in range(3)])


class _Cut:
    """The chain cut into elementary joints (see the module docstring)."""

    def __init__(self) -> None:
        self.joints: list[_Elementary] = []
        self.R: list = [list(r) for r in _EYE]  # the fixed transform since the last joint
        self.p: list = [0.0, 0.0, 0.0]

    def fixed(self, b: Backend, translation: Sequence[float], axis: Sequence[float] = (1, 0, 0),
              angle: float = 0.0) -> None:
        """Move by ``translation``, then turn about ``axis`` by ``angle`` (floats)."""
        self.p = [x + d for x, d in zip(self.p, _fvec(self.R, translation), strict=True)]
        if angle:
            self.R = [[_snap(x) for x in row]
                      for row in _fmat(self.R, rotation_matrix(b, axis, float(angle)))]

    def joint(self, rot: list | None, p: Vec, columns: list[Column]) -> None:
        self.joints.append(_Elementary(rot, self.R, p, columns))
        self.R, self.p = [list(r) for r in _EYE], [0.0, 0.0, 0.0]

    def body(self, mass: float, at: Sequence[float], inertia: Sequence | None) -> None:
        """A lumped mass at ``at`` (current frame) with ``inertia`` about its centre (in the
        current frame's axes), added to the last joint's (dropped before the first)."""
        if not self.joints or not mass and inertia is None:
            return
        J = self.joints[-1]
        c = [x + d for x, d in zip(self.p, _fvec(self.R, at), strict=True)]
        turned = ([[0.0] * 3 for _ in range(3)] if inertia is None else
                  _fmat(_fmat(self.R, inertia), [list(r) for r in zip(*self.R, strict=True)]))
        cc = sum(x * x for x in c)
        J.mass += mass
        J.moment = [h + mass * x for h, x in zip(J.moment, c, strict=True)]
        J.inertia = [[J.inertia[i][j] + turned[i][j]
                      + mass * ((cc if i == j else 0.0) - c[i] * c[j]) for j in range(3)]
                     for i in range(3)]


def _cut_chain(arm: Arm, b: Backend, q: Sequence[Scalar]) -> _Cut:
    """The chain of ``arm`` at coordinates ``q`` as elementary joints, as
    :func:`~modelgen.model.kinematics.walk_chain` walks it."""
    index = {name: i for i, name in enumerate(arm.coordinates)}
    cut = _Cut()
    cut.fixed(b, arm.base_translation, arm.base_axis, arm.base_angle)
    zero: Vec = [0, 0, 0]
    for el in arm.chain:
        if isinstance(el, Joint):
            axis = list(el.axis)
            if not el.is_coordinate:
                if el.is_prismatic:
                    cut.fixed(b, [float(el.fixed_position or 0.0) * a for a in axis])
                else:
                    cut.fixed(b, (0.0, 0.0, 0.0), el.axis, el.fixed_angle)
                continue
            k = index[el.name]
            if el.is_prismatic:
                move = [b.name(x, "p") for x in vadd(b, cut.p, _mv(b, cut.R, [mul(b, q[k], a)
                                                                             for a in axis]))]
                cut.joint(None, move, [(k, zero, axis)])
            else:
                cut.joint(rotation_matrix(b, el.axis, q[k]), cut.p, [(k, axis, zero)])
        elif isinstance(el, Offset):
            cut.fixed(b, el.translation, el.axis, el.angle)
        elif isinstance(el, PointMass):
            cut.body(el.mass, el.position, None)
        elif isinstance(el, RigidBody):
            cut.body(el.mass, el.com, el.inertia if el.has_rotary_inertia else None)
        elif isinstance(el, ElasticLink):
            _cut_elastic(b, cut, el, [index[n] for n in el.deflections], q)
        else:  # pragma: no cover - the description layer admits no other element
            raise TypeError(f"unknown chain element {el!r}")
    return cut


def _mv(b: Backend, m: Sequence[Sequence[Scalar]], v: Sequence[Scalar]) -> Vec:
    return [dot(b, row, v) for row in m]


def _cut_elastic(b: Backend, cut: _Cut, el: ElasticLink, ids: list[int],
                 q: Sequence[Scalar]) -> None:
    """An elastic link's motion (its field's tip motion): a translation joint where the tip
    moves with the deflections, a turning joint per rotation, then the tip's mass."""
    motion = field_of(el).tip_motion(el)
    zero: Vec = [0, 0, 0]
    if motion.translation_rates:
        r = vadd(b, list(motion.translation),
                 *([mul(b, q[ids[k]], x) for x in v] for k, v in motion.translation_rates.items()))
        move = [b.name(x, "p") for x in vadd(b, cut.p, _mv(b, cut.R, r))]
        cut.joint(None, move, [(ids[k], zero, list(v))
                               for k, v in motion.translation_rates.items()])
    else:
        cut.fixed(b, motion.translation)
    for axis, coeffs in motion.rotations:
        if not coeffs:
            continue
        angle = add(b, *(mul(b, c, q[ids[k]]) for k, c in coeffs.items()))
        cut.joint(rotation_matrix(b, axis, angle), cut.p,
                  [(ids[k], [c * a for a in axis], zero) for k, c in coeffs.items()])
    cut.body(el.tip_mass, (0.0, 0.0, 0.0), el.tip_inertia)


# ---- spatial algebra in backend scalars -----------------------------------------------------


def _sum(b: Backend, *terms: Scalar) -> Scalar:
    """The sum, with the plain numbers among ``terms`` added in floats first."""
    numbers = [t for t in terms if isinstance(t, (int, float))]
    rest = [t for t in terms if not isinstance(t, (int, float))]
    constant = float(sum(numbers))
    return add(b, constant, *rest) if rest else constant


def _dot(b: Backend, u: Sequence[Scalar], v: Sequence[Scalar]) -> Scalar:
    return _sum(b, *(mul(b, x, y) for x, y in zip(u, v, strict=True)))


def _matvec(b: Backend, m: Sequence[Sequence[Scalar]], v: Sequence[Scalar]) -> Vec:
    return [_dot(b, row, v) for row in m]


def _sandwich(b: Backend, R: Sequence[Sequence[Scalar]], inr: Sequence[Sequence[Scalar]],
              hint: str) -> list:
    """``R inr R^T`` of a symmetric ``inr`` (the upper entries computed, mirrored)."""
    A = [[_dot(b, R[i], [inr[k][j] for k in range(3)]) for j in range(3)] for i in range(3)]
    out: list = [[0] * 3 for _ in range(3)]
    for i in range(3):
        for j in range(i, 3):
            out[i][j] = out[j][i] = b.name(_dot(b, A[i], R[j]), hint)
    return out


def _name(b: Backend, v: Sequence[Scalar], hint: str) -> Vec:
    return [b.name(x, hint) for x in v]


def _to_parent(b: Backend, J: _Elementary, m: float, h: Vec, inr: list) -> tuple[Vec, list]:
    """A composite's first moment and inertia in ``J``'s frame, taken to the frame before."""
    if J.rot is not None:
        h, inr = _name(b, _matvec(b, J.rot, h), "hc"), _sandwich(b, J.rot, inr, "Ic")
    g = _name(b, _matvec(b, J.R, h), "hc")
    inr = _sandwich(b, J.R, inr, "Ic")
    p = J.p
    pp, pg = _dot(b, p, p), _dot(b, p, g)
    diag = _sum(b, mul(b, m, pp), mul(b, 2.0, pg))
    out: list = [[0] * 3 for _ in range(3)]
    for i in range(3):
        for j in range(i, 3):
            terms = [inr[i][j], mul(b, -m, mul(b, p[i], p[j])), -mul(b, g[i], p[j]),
                     -mul(b, p[i], g[j])]
            if i == j:
                terms.append(diag)
            out[i][j] = out[j][i] = b.name(_sum(b, *terms), "Ic")
    hp = [b.name(_sum(b, g[i], mul(b, m, p[i])), "hc") for i in range(3)]
    return hp, out


def _force_to_parent(b: Backend, J: _Elementary, n: Vec, f: Vec) -> tuple[Vec, Vec]:
    """A spatial force (moment ``n`` about the origin, force ``f``) in ``J``'s frame, in the
    frame before."""
    if J.rot is not None:
        n, f = _name(b, _matvec(b, J.rot, n), "n"), _name(b, _matvec(b, J.rot, f), "f")
    f = _name(b, _matvec(b, J.R, f), "f")
    n = _name(b, vadd(b, _matvec(b, J.R, n), cross(b, J.p, f)), "n")
    return n, f


def composite_mass_terms(arm: Arm, b: Backend, q: Sequence[Scalar]) -> list:
    """The lumped masses' terms of M (n x n lists of terms, upper triangle ``i <= j``; the
    lower one empty) by the composite-rigid-body recursion (module docstring)."""
    n = len(arm.coordinates)
    joints = _cut_chain(arm, b, q).joints
    terms: list = [[[] for _ in range(n)] for _ in range(n)]
    composite: list = [None] * len(joints)
    for a in range(len(joints) - 1, -1, -1):
        J = joints[a]
        m, h, inr = J.mass, list(J.moment), [list(r) for r in J.inertia]
        if a + 1 < len(joints):
            mc, hc, Ic = composite[a + 1]
            hp, Ip = _to_parent(b, joints[a + 1], mc, hc, Ic)
            m = m + mc
            h = [_sum(b, x, y) for x, y in zip(h, hp, strict=True)]
            inr = [[_sum(b, inr[i][j], Ip[i][j]) for j in range(3)] for i in range(3)]
        composite[a] = (m, _name(b, h, "hc"), [_name(b, row, "Ic") for row in inr])

    def put(k: int, k2: int, t: Scalar, twice: bool) -> None:
        if not b.is_zero(t):
            terms[min(k, k2)][max(k, k2)].extend([t, t] if twice else [t])

    for a, J in enumerate(joints):
        m, h, inr = composite[a]
        for col, (k, w, v) in enumerate(J.columns):
            # F = I_c S: f = m v + w x h, n = I w + h x v
            f = _name(b, vadd(b, [mul(b, m, x) for x in v], cross(b, w, h)), "f")
            nn = _name(b, vadd(b, _matvec(b, inr, w), cross(b, h, v)), "n")
            for k2, w2, v2 in J.columns[col:]:
                put(k, k2, _sum(b, _dot(b, w2, nn), _dot(b, v2, f)), False)
            for up in range(a - 1, -1, -1):
                nn, f = _force_to_parent(b, joints[up + 1], nn, f)
                for k2, w2, v2 in joints[up].columns:
                    put(k, k2, _sum(b, _dot(b, w2, nn), _dot(b, v2, f)), k == k2)
    return terms


# ---- h by the recursive Newton-Euler algorithm ----------------------------------------------


def _motion_to_child(b: Backend, J: _Elementary, w: Vec, v: Vec) -> tuple[Vec, Vec]:
    """A spatial motion (angular ``w``, the origin's velocity ``v``) in the frame before ``J``,
    in ``J``'s frame (``x_parent = R (rot x) + p``)."""
    v = vadd(b, v, cross(b, w, J.p))
    RT = [list(r) for r in zip(*J.R, strict=True)]
    w, v = _matvec(b, RT, w), _matvec(b, RT, v)
    if J.rot is not None:
        rotT = [list(r) for r in zip(*J.rot, strict=True)]
        w, v = _matvec(b, rotT, w), _matvec(b, rotT, v)
    return _name(b, w, "w"), _name(b, v, "v")


def _momentum(b: Backend, m: float, h: Vec, inr: list, w: Vec, v: Vec) -> tuple[Vec, Vec]:
    """The spatial momentum (angular about the origin, linear) of inertia ``(m, h, inr)``
    moving with ``(w, v)``."""
    n = vadd(b, _matvec(b, inr, w), cross(b, h, v))
    f = vadd(b, [mul(b, m, x) for x in v], cross(b, w, h))
    return n, f


def bias_terms(arm: Arm, b: Backend, q: Sequence[Scalar], qd: Sequence[Scalar]) -> list:
    """The lumped masses' terms of h (n lists of terms: Coriolis and centrifugal, gravity
    and ``qdd`` zero) by the recursive Newton-Euler algorithm over the elementary joints
    (module docstring): velocities and bias accelerations outwards, forces inwards,
    ``h_k += S_k . f``."""
    joints = _cut_chain(arm, b, q).joints
    terms: list = [[] for _ in range(len(arm.coordinates))]
    zero: Vec = [0, 0, 0]
    w, v, dw, dv = zero, zero, zero, zero
    forces = []
    for J in joints:
        w, v = _motion_to_child(b, J, w, v)
        dw, dv = _motion_to_child(b, J, dw, dv)
        sw = vadd(b, *([mul(b, qd[k], x) for x in cw] for k, cw, _ in J.columns))
        sv = vadd(b, *([mul(b, qd[k], x) for x in cv] for k, _, cv in J.columns))
        # a = X a_parent + v x (S qd), with v the joint's velocity after its own motion
        w, v = _name(b, vadd(b, w, sw), "w"), _name(b, vadd(b, v, sv), "v")
        dw = _name(b, vadd(b, dw, cross(b, w, sw)), "dw")
        dv = _name(b, vadd(b, dv, cross(b, w, sv), cross(b, v, sw)), "dv")
        # f = I a + v x* (I v)
        inr = J.inertia
        pn, pf = _momentum(b, J.mass, J.moment, inr, w, v)
        an, af = _momentum(b, J.mass, J.moment, inr, dw, dv)
        n = vadd(b, an, cross(b, w, pn), cross(b, v, pf))
        f = vadd(b, af, cross(b, w, pf))
        forces.append((_name(b, n, "n"), _name(b, f, "f")))
    for a in range(len(joints) - 1, -1, -1):
        n, f = forces[a]
        for k, cw, cv in joints[a].columns:
            terms[k].append(_sum(b, _dot(b, cw, n), _dot(b, cv, f)))
        if a > 0:
            n_up, f_up = _force_to_parent(b, joints[a], n, f)
            pn, pf = forces[a - 1]
            forces[a - 1] = (_name(b, vadd(b, pn, n_up), "n"), _name(b, vadd(b, pf, f_up), "f"))
    return terms
