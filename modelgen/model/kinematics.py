"""Recursive kinematics of a serial chain, written once for any scalar backend.

The walk goes from the base outwards and carries, in world (base) coordinates, the frame's
rotation ``R`` and origin ``p``, the linear and angular velocity Jacobians ``Jv``, ``Jw``
(sparse: a dict from coordinate index to a 3-vector), the angular velocity ``w = Jw qd`` and
the *bias accelerations* ``a_bias = Jv' qd``, ``alpha_bias = Jw' qd`` (the accelerations with
``qdd = 0``). These give the equations of motion without differentiating anything:

* ``M = sum m Jv^T Jv + Jw^T I Jw + drive inertia``,
* ``h = sum m Jv^T a_bias + Jw^T (I alpha_bias + w x I w)`` (Kane's form of Hamilton's principle),
* ``g = -sum m Jv^T g_vec``.

A revolute joint turns the frame about its axis (a ``Jw`` column, and ``Jv`` columns for the
points beyond it); a prismatic joint moves the origin along its axis (a ``Jv`` column, the world
axis, and no ``Jw`` column: the ``2 w x rdot`` term of :func:`_translate` is its Coriolis
acceleration). Point masses, bodies (at the centre of mass, with their inertia) and elastic-link
tips are the stations; an elastic rod's own mass enters through whole-rod integrals at the
link's root (:mod:`modelgen.model.rod`).

Where they are shorter (rules of the description, per arm and quantity), the lumped masses'
terms come instead from the composite-rigid-body and Newton-Euler recursions of
:mod:`modelgen.model.recursive` (M and h: :func:`recursive_quantities`) or from the
composite sums of :mod:`modelgen.model.composite` (M and g: :func:`composite_quantities`);
the rods' terms stay as above.

The walk is written over a scalar backend and the vector algebra of
:mod:`modelgen.model.algebra` (which says what a backend supplies).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

from .algebra import (
    Backend,
    Scalar,
    Vec,
    add,
    cross,
    dot,
    is_zero_vec,
    matmul,
    matvec,
    mul,
    rotation_matrix,
    vadd,
    vscale,
)
from .arm import Arm
from .composite import COMPOSITE, composite_terms
from .elements import ElasticLink, Joint, Matrix3, Offset, PointMass, RigidBody
from .fields import TipMotion, field_of
from .reader import Vector3
from .recursive import bias_terms, composite_mass_terms
from .rod import RodMass, rod_integrals, rod_terms

Columns = dict  # coordinate index -> Vec


# ---- the walk -------------------------------------------------------------------------------


@dataclass
class Frame:
    """World-frame kinematic state of a body frame during the walk."""

    R: list
    p: Vec
    Jv: Columns
    Jw: Columns
    w: Vec
    a_bias: Vec
    alpha_bias: Vec


@dataclass
class Station:
    """A lumped mass met on the walk: its world position, Jacobians and bias acceleration."""

    name: str
    mass: float
    frame: Frame
    inertia: Matrix3 | None = None


@dataclass
class ChainKinematics:
    """Everything the walk produces, in the backend's scalars."""

    stations: list[Station] = field(default_factory=list)
    rods: list[RodMass] = field(default_factory=list)  # the elastic rods' own mass
    end_effector: Frame | None = None
    drive_inertia: dict[int, float] = field(default_factory=dict)
    q: list = field(default_factory=list)  # the coordinates and rates walked with
    qd: list = field(default_factory=list)


def walk_chain(arm: Arm, b: Backend, q: Sequence[Scalar], qd: Sequence[Scalar],
               trace: list[tuple[object, Frame]] | None = None) -> ChainKinematics:
    """Walk ``arm``'s chain with coordinates ``q`` and rates ``qd`` (ordered as
    ``arm.coordinates``) and collect the stations, the rods and the end-effector frame; each
    elastic link moves as its field says (:func:`~modelgen.model.fields.field_of`). The
    fields' checks (:func:`~modelgen.model.fields.check_fields`) come first, in the caller.
    ``trace``, when given, receives ``("base", frame)`` and then ``(element, frame)`` with the
    frame past each chain element (at a body or point mass: the frame at its position), for
    drawing the arm (:mod:`modelgen.model.frames`)."""
    index = {name: i for i, name in enumerate(arm.coordinates)}
    out = ChainKinematics(q=list(q), qd=list(qd))
    frame = Frame(R=[[1.0 if i == j else 0.0 for j in range(3)] for i in range(3)],
                  p=[0.0, 0.0, 0.0], Jv={}, Jw={}, w=[0, 0, 0], a_bias=[0, 0, 0],
                  alpha_bias=[0, 0, 0])
    frame = _translate(b, frame, list(arm.base_translation), {}, qd, "base")
    frame = _rotate(b, frame, arm.base_axis, arm.base_angle, {}, qd, "base")
    if trace is not None:
        trace.append(("base", frame))

    for element in arm.chain:
        if isinstance(element, Joint):
            frame = _joint(b, frame, element, index, q, qd, out)
        elif isinstance(element, Offset):
            frame = _translate(b, frame, list(element.translation), {}, qd, "offset")
            frame = _rotate(b, frame, element.axis, element.angle, {}, qd, "offset")
        elif isinstance(element, PointMass):
            at = _translate(b, frame, list(element.position), {}, qd, element.name)
            out.stations.append(Station(element.name, element.mass, at))
            if trace is not None:
                trace.append((element, at))
        elif isinstance(element, RigidBody):
            at = _translate(b, frame, list(element.com), {}, qd, element.name)
            inertia = element.inertia if element.has_rotary_inertia else None
            out.stations.append(Station(element.name, element.mass, at, inertia))
            if trace is not None:
                trace.append((element, at))
        elif isinstance(element, ElasticLink):
            ids = [index[n] for n in element.deflections]
            e = [q[i] for i in ids]
            field = field_of(element)
            stations = field.rod_stations(element)
            if stations:  # the rod's mass, in whole-rod integrals at the link root
                out.rods.append(RodMass(element.name, frame, ids, e, [qd[i] for i in ids],
                                        rod_integrals(stations, len(ids)),
                                        element.mass_per_length, tuple(element.rod_inertia)))
            # the tip body turns with the tip (slope, twist): its inertia sees the rotations
            frame = _elastic_motion(b, frame, field.tip_motion(element), ids, e, qd,
                                    element.name)
            out.stations.append(Station(element.name, element.tip_mass, frame,
                                        element.tip_inertia))
        else:  # pragma: no cover - the description layer admits no other element
            raise TypeError(f"unknown chain element {element!r}")
        if trace is not None and isinstance(element, (Joint, Offset, ElasticLink)):
            trace.append((element, frame))

    out.end_effector = _translate(b, frame, list(arm.end_effector), {}, qd, "ee")
    return out


def _joint(b: Backend, frame: Frame, joint: Joint, index: dict[str, int],
           q: Sequence[Scalar], qd: Sequence[Scalar], out: ChainKinematics) -> Frame:
    """The frame past ``joint``: turned about its axis (revolute) or moved along it
    (prismatic), by the coordinate or the fixed value."""
    if not joint.is_coordinate:
        if joint.is_prismatic:
            assert joint.fixed_position is not None
            r = vscale(b, joint.fixed_position, list(joint.axis))
            return _translate(b, frame, r, {}, qd, joint.name)
        return _rotate(b, frame, joint.axis, joint.fixed_angle, {}, qd, joint.name)
    k = index[joint.name]
    out.drive_inertia[k] = joint.drive_inertia
    if joint.is_prismatic:
        axis = list(joint.axis)
        return _translate(b, frame, vscale(b, q[k], axis), {k: axis}, qd, joint.name)
    return _rotate(b, frame, joint.axis, q[k], {k: 1.0}, qd, joint.name)


def _elastic_motion(b: Backend, frame: Frame, motion: TipMotion, ids: list[int],
                    e: list[Scalar], qd: Sequence[Scalar], hint: str) -> Frame:
    """The frame of an elastic link's station: ``frame`` (at the link root) moved by the
    station's translation (affine in the link's deflections ``e``, coordinate indices ``ids``),
    then turned by its rotations, in order."""
    r0 = list(motion.translation)
    rates = {ids[k]: list(v) for k, v in motion.translation_rates.items()}
    r = vadd(b, r0, *(vscale(b, e[k], v) for k, v in motion.translation_rates.items()))
    frame = _translate(b, frame, r, rates, qd, hint)
    for axis, coeffs in motion.rotations:
        angle = add(b, *(mul(b, c, e[k]) for k, c in coeffs.items()))
        frame = _rotate(b, frame, axis, angle, {ids[k]: c for k, c in coeffs.items()}, qd, hint)
    return frame


def _name_vec(b: Backend, v: Sequence[Scalar], hint: str) -> Vec:
    return [b.name(x, hint) for x in v]


def _name_cols(b: Backend, cols: Columns, hint: str) -> Columns:
    return {k: _name_vec(b, v, hint) for k, v in cols.items() if not is_zero_vec(b, v)}


def _rotate(b: Backend, f: Frame, axis: Vector3, angle: Scalar, rates: dict[int, float],
            qd: Sequence[Scalar], hint: str) -> Frame:
    """Turn the frame about its local unit ``axis`` by ``angle``; ``rates`` maps coordinate
    index to d(angle)/dq for the angle's rate."""
    if not rates and isinstance(angle, (int, float)) and angle == 0.0:
        return f
    R = [_name_vec(b, row, f"R_{hint}") for row in matmul(b, f.R, rotation_matrix(b, axis, angle))]
    if not rates:
        return Frame(R, f.p, f.Jv, f.Jw, f.w, f.a_bias, f.alpha_bias)
    w_axis = _name_vec(b, matvec(b, f.R, axis), f"u_{hint}")
    Jw = dict(f.Jw)
    w_rel: Vec = [0, 0, 0]
    for k, c in rates.items():
        col = vscale(b, c, w_axis)
        Jw[k] = vadd(b, Jw[k], col) if k in Jw else col
        w_rel = vadd(b, w_rel, vscale(b, qd[k], col))
    w = _name_vec(b, vadd(b, f.w, w_rel), f"w_{hint}")
    alpha = _name_vec(b, vadd(b, f.alpha_bias, cross(b, f.w, w_rel)), f"al_{hint}")
    return Frame(R, f.p, f.Jv, _name_cols(b, Jw, f"Jw_{hint}"), w, f.a_bias, alpha)


def _translate(b: Backend, f: Frame, r: Vec, rates: dict[int, Vec], qd: Sequence[Scalar],
               hint: str) -> Frame:
    """Move the origin by the local vector ``r`` (affine in the coordinates: d r / d q_k =
    ``rates[k]``), keeping the orientation."""
    if is_zero_vec(b, r) and not rates:
        return f
    d = _name_vec(b, matvec(b, f.R, r), f"d_{hint}")
    p = _name_vec(b, vadd(b, f.p, d), f"p_{hint}")
    Jv = dict(f.Jv)
    for k, col in f.Jw.items():
        Jv[k] = vadd(b, Jv.get(k, [0, 0, 0]), cross(b, col, d))
    rdot: Vec = [0, 0, 0]
    for k, v in rates.items():
        col = matvec(b, f.R, v)
        Jv[k] = vadd(b, Jv[k], col) if k in Jv else col
        rdot = vadd(b, rdot, vscale(b, qd[k], col))
    a = vadd(b, f.a_bias, cross(b, f.alpha_bias, d), cross(b, f.w, cross(b, f.w, d)),
             vscale(b, 2.0, cross(b, f.w, rdot)))
    return Frame(f.R, p, _name_cols(b, Jv, f"Jv_{hint}"), f.Jw, f.w,
                 _name_vec(b, a, f"a_{hint}"), f.alpha_bias)


# ---- equations of motion from the walk ------------------------------------------------------


#: The quantities the recursions can build (:mod:`modelgen.model.recursive`).
RECURSIVE = frozenset({"mass_matrix", "bias_vector"})
#: Mean station depths (:func:`station_depth`) above which h of point masses comes from the
#: Newton-Euler recursion, and M and g from the composite sums (where no recursion takes
#: them): the crossovers of the CasADi instruction counts (flexible chains of 3 links, depth
#: 1.60: h 603 expanded / 575 recursive; of 6 links, depth 2.58: M 4,038 / 3,626 composite,
#: g 674 / 590; the notebooks' three-joint bench arm, depth 2.36: M 716 / 800).
RECURSIVE_BIAS_DEPTH = 1.5
COMPOSITE_DEPTH = 2.5


def station_depth(arm: Arm) -> float:
    """The mean number of lumped masses an entry of ``arm``'s M sums over in the expanded
    form: ``sum_s k_s (k_s + 1) / 2`` over the stations with mass (``k_s`` the coordinates
    that move a station: the joints before it and the deflections that move the tips of the
    elastic links before it, its own link's among them) divided by the same for the last
    station; from the description alone (1.0 without stations)."""
    reach, pairs, last = 0, 0, 0
    for el in arm.chain:
        if isinstance(el, Joint) and el.is_coordinate:
            reach += 1
        elif isinstance(el, ElasticLink):  # the deflections that move its tip
            motion = field_of(el).tip_motion(el)
            reach += len(set(motion.translation_rates).union(
                *(coeffs for _, coeffs in motion.rotations)))
        if isinstance(el, (PointMass, RigidBody)) or isinstance(el, ElasticLink) and (
                el.tip_mass > 0 or el.tip_inertia is not None):
            pairs += reach * (reach + 1) // 2
            last = reach
    return pairs / (last * (last + 1) // 2) if last else 1.0


def _turning(arm: Arm) -> bool:
    """Whether some lumped mass turns with rotary inertia (a body's, an elastic link tip's)."""
    return any((isinstance(el, RigidBody) and el.has_rotary_inertia)
               or (isinstance(el, ElasticLink) and el.tip_inertia is not None)
               for el in arm.chain)


def recursive_quantities(arm: Arm) -> frozenset[str]:
    """Which of M and h (``"mass_matrix"``, ``"bias_vector"``) of ``arm`` are built by the
    recursions of :mod:`modelgen.model.recursive` (composite rigid bodies for M, Newton-Euler
    for h) rather than summed over the stations: both where some lumped mass turns with
    rotary inertia (a body's, an elastic link tip's), and h of point masses where the chain
    is deeper than :data:`RECURSIVE_BIAS_DEPTH` (:func:`station_depth`). The expanded sums
    carry each turning station's world inertia ``R I R^T`` and a product of Jacobian columns
    per pair of coordinates and station, the recursions one composite inertia per joint, in
    the joints' frames (fixed geometry folded in floats); the expanded h of a shallow chain of
    point masses shares its Jacobians with g and is as short. Measured as CasADi
    instructions (expanded / recursive; the test of the recursions checks them): the Panda M
    2,405 / 684, h 2,111 / 1,010; the flexible Panda M 4,943 / 2,605, h 3,092 / 1,623; ADAM
    (depth 1.36) M 418 / 484, h 400 / 404; a chain of six flexible links (depth 2.58) h
    1,929 / 1,286 (the planar two-link arm, depth 1.30, keeps M expanded at 128 against
    113). A rule of the description, free to apply: a fit's many variants of one arm
    pay nothing for it, and the choice never depends on what was derived before."""
    if _turning(arm):
        return RECURSIVE
    return frozenset({"bias_vector"}) if station_depth(arm) > RECURSIVE_BIAS_DEPTH \
        else frozenset()


def composite_quantities(arm: Arm) -> frozenset[str]:
    """Which of M and g (``"mass_matrix"``, ``"gravity_vector"``) of ``arm`` are built by
    the composite sums of :mod:`modelgen.model.composite`: those no recursion takes
    (:func:`recursive_quantities`) where the chain is deeper than :data:`COMPOSITE_DEPTH`
    (:func:`station_depth`): an entry of the expanded M then sums over more stations than the
    composite's two dot products cost. Measured as CasADi instructions (expanded /
    composite): the 43-coordinate chain (depth 5.34) M 40,089 / 19,506, g 2,823 / 1,889; the
    Panda (depth 3.00, M and h by the recursions) g 346 / 349; ADAM (depth 1.36) M 418 / 512,
    g 134 / 128. Where the rule keeps a longer form it is by less than 5 % on the arms the
    test of the forms checks (ADAM's g, the Panda's g); further out, a chain of five links of
    the benchmark's deep kind (depth 2.35) keeps M expanded at 3,000 against 2,812."""
    if station_depth(arm) <= COMPOSITE_DEPTH:
        return frozenset()
    return COMPOSITE - recursive_quantities(arm)


@dataclass
class Dynamics:
    """Equations of motion ``M qdd + h + g + dV_e/dq = tau`` in backend scalars (lists); the
    strain energy V_e is the fields' (:func:`~modelgen.model.fields.strain_energy`)."""

    mass_matrix: list          # n x n
    bias: list                 # n   (Coriolis and centrifugal)
    gravity: list              # n
    gravity_potential: Scalar  # J


def equations_of_motion(arm: Arm, b: Backend, kin: ChainKinematics,
                        recursive: frozenset[str] | None = None,
                        composite: frozenset[str] | None = None) -> Dynamics:
    """Assemble M, h, g from the stations of a walk (see the module docstring). Each entry's
    terms are collected over the stations and summed once
    (:func:`~modelgen.model.algebra.add`). ``recursive``: the quantities (of
    :data:`RECURSIVE`) whose lumped masses' terms come from the recursions of
    :mod:`modelgen.model.recursive` instead of the stations' sums (default:
    :func:`recursive_quantities`); ``composite``: those (of
    :data:`~modelgen.model.composite.COMPOSITE`, not taken by the recursions) that come from
    the composite sums of :mod:`modelgen.model.composite` (default:
    :func:`composite_quantities`)."""
    n = len(arm.coordinates)
    gvec = list(arm.gravity)
    if recursive is None:
        recursive = recursive_quantities(arm)
    if composite is None:
        composite = composite_quantities(arm)
    rec_M, rec_h = "mass_matrix" in recursive, "bias_vector" in recursive
    sums = composite_terms(b, n, kin.stations, gvec, composite - recursive)
    M_terms, g_terms = sums.mass, sums.gravity
    h_terms: list = [[] for _ in range(n)]
    V_terms: list = []
    if rec_M:
        M_terms = composite_mass_terms(arm, b, kin.q)
    if rec_h:
        h_terms = bias_terms(arm, b, kin.q, kin.qd)
    exp_M = not rec_M and "mass_matrix" not in composite
    exp_h = not rec_h
    exp_g = "gravity_vector" not in composite
    for k, inertia in kin.drive_inertia.items():
        M_terms[k][k].append(inertia)
    for st in kin.stations:
        f = st.frame
        m = st.mass
        V_terms.append(mul(b, -m, dot(b, gvec, f.p)))
        for i, ci in f.Jv.items():
            if exp_h:
                h_terms[i].append(mul(b, m, dot(b, ci, f.a_bias)))
            if exp_g:
                g_terms[i].append(mul(b, -m, dot(b, ci, gvec)))
            if exp_M:
                for j, cj in f.Jv.items():
                    if j >= i:
                        M_terms[i][j].append(mul(b, m, dot(b, ci, cj)))
        if st.inertia is not None and (exp_M or exp_h):
            Rt = [[f.R[j][i] for j in range(3)] for i in range(3)]
            Iw = [_name_vec(b, row, f"I_{st.name}")
                  for row in matmul(b, matmul(b, f.R, st.inertia), Rt)]
            if exp_h:
                Iw_w = matvec(b, Iw, f.w)
                torque = vadd(b, matvec(b, Iw, f.alpha_bias), cross(b, f.w, Iw_w))
            for i, ci in f.Jw.items():
                if exp_h:
                    h_terms[i].append(dot(b, ci, torque))
                if not exp_M:
                    continue
                Ici = matvec(b, Iw, ci)
                for j, cj in f.Jw.items():
                    if j >= i:
                        M_terms[i][j].append(dot(b, Ici, cj))
    for rod in kin.rods:
        terms = rod_terms(b, rod, gvec)
        for (i, j), values in terms.mass.items():
            M_terms[i][j].extend(values)
        for i, values in terms.bias.items():
            h_terms[i].extend(values)
        for i, values in terms.gravity.items():
            g_terms[i].extend(values)
        V_terms.append(terms.potential)
    M: list = [[0 for _ in range(n)] for _ in range(n)]
    for i in range(n):
        for j in range(i, n):
            M[i][j] = add(b, *M_terms[i][j])
        for j in range(i):
            M[i][j] = M[j][i]
    h = [add(b, *terms) for terms in h_terms]
    g = [add(b, *terms) for terms in g_terms]
    return Dynamics(M, h, g, add(b, *V_terms))
