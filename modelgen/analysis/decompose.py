"""The automatic split into constrained and free subsystems (paper Section 3, Eqs. 7-8).

In a constrained task the contact force reaches coordinate ``k`` through ``j_phi_k lambda``
(paper Eqs. 2-3). Joints whose axes are normal to the environment, and the deflections they
carry, have ``j_phi_k`` close to zero over the constrained workspace: they form the *free*
subsystem, whose vibrations force control cannot damp. :func:`decompose` finds that split from
the magnitudes of ``j_phi`` over sampled configurations on the constraint, for any arm and any
constraint.

Method
------
1. *Sampling.* Joint angles are drawn uniformly (a seeded generator) within ``+-range_deg``
   around the nominal posture (``nominal``: the task's ``task.nominal_posture`` when the
   pipeline decomposes), itself first brought onto the constraint. Each sample is projected
   onto ``phi = 0`` by minimum-norm Gauss-Newton steps in joint space. The deflections are held at
   their static values under gravity (paper Eq. 10), updated by Newton steps in the same
   iteration (``deflections="static"``, the default: the arm as it rests on the surface), or
   at zero (``deflections="zero"``, the rigid-link geometry that Eqs. 7-8 assume). Samples that
   do not converge, or whose projection leaves ``+-2 range_deg`` around the nominal posture
   (another branch of the arm's inverse kinematics), are dropped.
2. *Normalisation.* Joint columns of ``j_phi`` are in m/rad, bending-deflection columns in m/m
   (for phi in metres), so each group is normalised on its own: at every sample, joint
   columns are divided by the largest joint ``|j_phi|`` and bending columns by the largest
   bending ``|j_phi|`` at that sample. Twist deflections (m/rad, rotations like the joints)
   are divided by the joint scale. Normalising per sample makes the measure the coordinate's
   share of the contact force *at that configuration*, independent of how the overall
   magnitude of ``j_phi`` varies across the workspace (it would otherwise let a large share at
   a configuration where all columns are small go unnoticed) and of the scaling of phi. A
   prismatic joint's column (m/m) is multiplied by the arm's reach R (:attr:`Arm.reach
   <modelgen.model.arm.Arm.reach>`, m) and normalised with the revolute joints: a slide of
   one reach weighs as a turn of one radian. Prismatic joints are sampled within
   ``+-``:data:`PRISMATIC_RANGE` of the nominal posture, inside their limits where given.
3. *Classification.* A coordinate is free when its normalised ``|j_phi|`` stays below
   ``threshold`` (default :data:`DEFAULT_THRESHOLD` = 0.05: the contact force reaches it with
   less than 5 % of the share of the most loaded coordinate of its kind) at every sample;
   otherwise it is constrained.
4. *Grouping and checks.* From the mass matrix's coupling blocks, the normalised inertia
   coupling ``c_ij = |M_ij| / sqrt(M_ii M_jj)`` (max over the samples) says which deflections
   a joint drives: joint ``j`` drives the deflections with ``c_jk >= 0.5 max_k c_jk``. A free
   joint whose most strongly coupled deflection is constrained, or a free deflection that no
   free joint drives (so the suppression law, Eq. 16, cannot act on it), is reported in
   ``notes``. The inertia coupling *between* the subsystems, ``max c_ij`` over ``i``
   constrained and ``j`` free, measures how well Eqs. 7-8 (which drop it) hold.
"""

from __future__ import annotations

import functools
import logging
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import ConstraintError
from ..model.settings import DecompositionSettings
from .constraint import Constraint
from .decomposition import JOINT_KINDS, PRISMATIC_RANGE, Decomposition, constraint_path
from .kernels import kernels
from .statics import postures_on_constraint
from .wall_side import check_side

if TYPE_CHECKING:  # pragma: no cover
    from ..model.numeric import Model

log = logging.getLogger(__name__)

#: Half-width of the sampled joint range around the nominal posture [deg].
DEFAULT_RANGE_DEG = 20.0

#: Number of sampled configurations (the nominal posture is the first).
DEFAULT_SAMPLES = 200
#: A coordinate is free when its normalised |j_phi| stays below this at every sample.
DEFAULT_THRESHOLD = 0.05
#: Deflections at the samples: "static" (under gravity, Eq. 10) or "zero".
DEFAULT_DEFLECTIONS = "static"
#: A joint drives the deflections whose coupling is at least this fraction of its strongest.
COUPLING_FRACTION = 0.5
#: Inertia coupling between the subsystems above which the notes warn about Eqs. 7-8.
COUPLING_WARNING = 0.1



# --------------------------------------------------------------------------------------------


def coordinate_kinds(model: Model) -> tuple[str, ...]:
    """Each coordinate's kind, ordered as ``model.coordinates``: ``"joint"`` (revolute),
    ``"slide"`` (a prismatic joint [m]), ``"bending"`` (a deflection along a bending
    direction, or a beam node's displacement [m]), ``"twist"`` (a twist about the link
    [rad]) or ``"rotation"`` (a beam node's rotation about the link's y or z axis [rad])."""
    prismatic = set(model.arm.prismatic_joint_names)
    kinds = {name: "slide" if name in prismatic else "joint" for name in model.joint_names}
    for link in model.arm.elastic_links:
        dofs = dict(zip(link.deflections, (dof for _, dof in link.beam_dofs()), strict=False))
        for name, unit in zip(link.deflections, link.coordinate_units, strict=True):
            dof = dofs.get(name, "")
            kinds[name] = ("bending" if unit == "m" else
                           "rotation" if dof in ("ry", "rz") else "twist")
    return tuple(kinds[name] for name in model.coordinates)


def _wrap(angle: np.ndarray) -> np.ndarray:
    return (angle + np.pi) % (2 * np.pi) - np.pi


def _solve(model: Model, constraint: Constraint, Q: np.ndarray, t: float, *, static: bool,
           targets: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rows of ``Q`` (N, n) brought onto phi = 0 (:func:`~modelgen.analysis.statics.
    postures_on_constraint`): the configurations, a converged mask (N,) and the distance to
    the surface (N,) [m]."""
    sol = postures_on_constraint(model, constraint, Q, t, static=static, targets=targets)
    return sol.q, sol.converged, sol.distance


@dataclass(frozen=True)
class _Options:
    """The resolved settings of one decomposition (the options over the library
    defaults)."""

    constraint: Constraint
    task_field: str | None      # the arm-file field that gave the constraint, if it did
    theta0: np.ndarray          # the nominal joint angles as given [rad]
    range_deg: float
    samples: int
    threshold: float
    deflections: str
    seed: int

    @property
    def static(self) -> bool:
        return self.deflections == "static"

    @property
    def half(self) -> float:
        """Half-width of the sampled joint range [rad]."""
        return math.radians(self.range_deg)


def _first(*values: Any) -> Any:
    return next(v for v in values if v is not None)


def _options(model: Model, constraint: Constraint | str, nominal: Any,
             options: DecompositionSettings) -> _Options:
    """Resolve and check the arguments (the options over the library defaults)."""
    if isinstance(constraint, str):
        constraint = Constraint(constraint)
    elif not isinstance(constraint, Constraint):
        raise ConstraintError("decompose: no constraint given" if constraint is None else
                              f"decompose: the constraint must be a Constraint or an "
                              f"expression, got {type(constraint).__name__}")
    if not isinstance(options, DecompositionSettings):
        raise ConstraintError(f"decompose: options must be decomposition settings "
                              f"(arm.task.decomposition, or DecompositionSettings(...)), got "
                              f"{type(options).__name__}")
    range_deg = _first(options.range_deg, DEFAULT_RANGE_DEG)
    samples = _first(options.samples, DEFAULT_SAMPLES)
    threshold = _first(options.threshold, DEFAULT_THRESHOLD)
    deflections = options.deflections or DEFAULT_DEFLECTIONS
    seed = int(_first(options.seed, 0))
    DecompositionSettings.checked(range_deg=range_deg, samples=samples, threshold=threshold,
                                  deflections=deflections, path="decompose")
    return _Options(constraint, constraint.task_field, _nominal_vector(model, nominal),
                    float(range_deg), int(samples), float(threshold), deflections, seed)


def _sample(model: Model, opts: _Options, t: float) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """Step 1a: the nominal posture brought onto the constraint (the centre, (n,)), the side
    check there, and the starting configurations (samples, n): the centre, then uniform draws
    of the joints within +-range_deg of it. Also the notes so far."""
    n, nj = model.n, model.n_joints
    start = np.concatenate([opts.theta0, np.zeros(n - nj)])
    q0, ok0, _ = _solve(model, opts.constraint, start[None, :], t, static=opts.static)
    notes: list[str] = []
    if ok0[0]:
        centre = q0[0]
    else:
        notes.append("the nominal posture could not be brought onto the constraint; "
                     "sampled around it as given")
        centre = start
    check_side(model, opts.constraint, centre[:nj], t=t, task_field=opts.task_field)
    rng = np.random.default_rng(opts.seed)
    Q = np.tile(centre, (opts.samples, 1))
    if opts.samples > 1:
        half = _half_widths(model, opts)
        Q[1:, :nj] += rng.uniform(-1.0, 1.0, size=(opts.samples - 1, nj)) * half
        low, high = _joint_limits(model)
        Q[1:, :nj] = np.clip(Q[1:, :nj], low, high)
    return centre, Q, notes


def _half_widths(model: Model, opts: _Options) -> np.ndarray:
    """The sampled half-width of each joint (n_joints,): ``range_deg`` [rad] for a revolute
    joint, :data:`PRISMATIC_RANGE` [m] for a prismatic one."""
    prismatic = set(model.arm.prismatic_joint_names)
    return np.array([PRISMATIC_RANGE if name in prismatic else opts.half
                     for name in model.joint_names])


def _joint_limits(model: Model) -> tuple[np.ndarray, np.ndarray]:
    """A prismatic joint's limits (n_joints,) [m] where given, else unbounded (revolute)."""
    joints = [{j.name: j for j in model.arm.joints}[n] for n in model.joint_names]
    bound = [(j.lower, j.upper) if j.is_prismatic else (None, None) for j in joints]
    return (np.array([-np.inf if a is None else a for a, _ in bound], dtype=float),
            np.array([np.inf if b is None else b for _, b in bound], dtype=float))


def _on_constraint(model: Model, opts: _Options, centre: np.ndarray, Q: np.ndarray, t: float,
                   joints: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Step 1b: the samples ``Q`` solved onto the constraint; those that converged, stayed
    within +-2 range_deg of the centre and where some joint moves the end-effector across the
    surface are kept. Returns their configurations (K, n) and ``j_phi`` there (K, n)."""
    nj = model.n_joints
    Q, conv, dist = _solve(model, opts.constraint, Q, t, static=opts.static)
    prismatic = np.array([n in model.arm.prismatic_joint_names for n in model.joint_names])
    change = Q[:, :nj] - centre[:nj]
    change = np.where(prismatic, change, _wrap(change))
    within = np.all(np.abs(change) <= 2 * _half_widths(model, opts) + 1e-12, axis=1)
    jphi = opts.constraint.jacobian_many(model, Q, t)
    joint_scale = np.abs(jphi)[:, joints].max(axis=1)
    singular = ~(joint_scale > 1e-9 * max(float(np.nanmax(joint_scale, initial=0.0)), 1e-300))
    keep = conv & within & ~singular & np.all(np.isfinite(jphi), axis=1)
    if not keep.any():
        raise _unreached(opts, conv, within, singular, dist)
    dropped = opts.samples - int(keep.sum())
    if dropped:
        log.info("decompose: %d of %d samples dropped (%d not on the constraint, %d outside "
                 "the range, %d singular)", dropped, opts.samples, int((~conv).sum()),
                 int((conv & ~within).sum()), int((conv & singular).sum()))
    return Q[keep], jphi[keep]


def _unreached(opts: _Options, conv: np.ndarray, within: np.ndarray, singular: np.ndarray,
               dist: np.ndarray) -> ConstraintError:
    """The error when no sample is kept."""
    expr = opts.constraint.expression
    if (conv & within).any():
        return ConstraintError(
            f"the constraint {expr!r} is reached, but at every sample no "
            "joint moves the end-effector across it (j_phi is zero for all joints): the "
            "contact force would act on no joint")
    closest = float(np.min(dist)) if np.isfinite(dist).any() else float("inf")
    return ConstraintError(
        f"no sampled configuration reaches the constraint {expr!r}: "
        f"0 of {opts.samples} samples within +-{opts.range_deg:g} deg of the nominal posture "
        f"({', '.join(f'{math.degrees(a):.1f}' for a in opts.theta0)} deg) converged onto "
        f"phi = 0 ({int(conv.sum())} converged, {int((conv & ~within).sum())} of them "
        f"outside +-{2 * opts.range_deg:g} deg, {int((conv & singular).sum())} where no joint "
        f"moves the end-effector across the surface; closest approach {closest:.3g} m). "
        "Is the surface within reach? Check the expression, the nominal posture "
        "(task.nominal_posture_deg) or widen the range.")


def normalised_magnitudes(absj: np.ndarray, kinds: Sequence[str],
                          reach: float = 1.0) -> np.ndarray:
    """Step 2 of the decomposition: ``|j_phi|`` (K, n) normalised per sample and group:
    joints (a prismatic joint's entry times ``reach`` [m]), twists and node rotations by the
    largest joint entry, bending deflections by the largest bending entry."""
    absj = np.where(np.array([k == "slide" for k in kinds])[None, :], absj * reach, absj)
    joints = np.array([k in JOINT_KINDS for k in kinds])
    bending = np.array([k == "bending" for k in kinds])
    twist = np.array([k in ("twist", "rotation") for k in kinds])
    norm = np.zeros_like(absj)
    jscale = absj[:, joints].max(axis=1)
    norm[:, joints] = absj[:, joints] / jscale[:, None]
    norm[:, twist] = absj[:, twist] / jscale[:, None]
    if bending.any():
        bscale = absj[:, bending].max(axis=1)
        tiny = 1e-12 * max(float(bscale.max()), 1e-300)
        safe = np.where(bscale > tiny, bscale, np.inf)
        norm[:, bending] = absj[:, bending] / safe[:, None]
    return norm


@dataclass(frozen=True)
class _Split:
    """Step 3's result: the peak normalised magnitude (n,), the free mask (n,) and the
    indices of the constrained (cj, cd) and free (fj, fd) joints and deflections."""

    peak: np.ndarray
    free: np.ndarray
    cj: np.ndarray
    cd: np.ndarray
    fj: np.ndarray
    fd: np.ndarray


def _classify(norm: np.ndarray, threshold: float, joints: np.ndarray) -> _Split:
    """Step 3: a coordinate is free when its normalised |j_phi| stays below ``threshold`` at
    every sample."""
    peak = norm.max(axis=0)
    free = peak < threshold

    def pick(idx: np.ndarray, is_free: bool) -> np.ndarray:
        return np.array([i for i in idx if bool(free[i]) == is_free], dtype=int)

    joint_idx, defl_idx = np.flatnonzero(joints), np.flatnonzero(~joints)
    return _Split(peak, free, pick(joint_idx, False), pick(defl_idx, False),
                  pick(joint_idx, True), pick(defl_idx, True))


@dataclass(frozen=True)
class _Coupling:
    """Step 4's inertia coupling: ``matrix`` (n, n), its largest constrained-free entry
    ``inertia`` and that pair, and the deflections each joint drives."""

    matrix: np.ndarray
    inertia: float
    pair: tuple[str, str] | None
    drives: dict[str, tuple[str, ...]]


def _coupling(model: Model, Q: np.ndarray, split: _Split, joints: np.ndarray) -> _Coupling:
    """Step 4: ``max |M_ij| / sqrt(M_ii M_jj)`` over the samples ``Q`` (K, n), its largest
    entry between the subsystems, and which deflections each joint drives."""
    names = model.coordinates
    M = kernels(model).mass(Q)
    diag = np.sqrt(np.clip(np.einsum("nii->ni", M), 0.0, None))
    denom = diag[:, :, None] * diag[:, None, :]
    with np.errstate(all="ignore"):
        C = np.where(denom > 0, np.abs(M) / np.where(denom > 0, denom, 1.0), 0.0)
    coupling = C.max(axis=0)
    c_idx = np.concatenate([split.cj, split.cd]).astype(int)
    f_idx = np.concatenate([split.fj, split.fd]).astype(int)
    pair: tuple[str, str] | None = None
    inertia = 0.0
    if c_idx.size and f_idx.size:
        block = coupling[np.ix_(c_idx, f_idx)]
        a, b = np.unravel_index(int(np.argmax(block)), block.shape)
        inertia = float(block[a, b])
        pair = (names[c_idx[a]], names[f_idx[b]])
    defl_idx = np.flatnonzero(~joints)
    drives: dict[str, tuple[str, ...]] = {}
    for j in np.flatnonzero(joints):
        row = coupling[j, defl_idx] if defl_idx.size else np.zeros(0)
        best = float(row.max(initial=0.0))
        drives[names[j]] = tuple(names[k] for k, c in zip(defl_idx, row, strict=True)
                                 if best > 1e-9 and c >= COUPLING_FRACTION * best)
    return _Coupling(coupling, inertia, pair, drives)


def _nominal_vector(model: Model, nominal: Any) -> np.ndarray:
    nj = model.n_joints
    if isinstance(nominal, Mapping):
        unknown = [k for k in nominal if k not in model.joint_names]
        if unknown:
            raise ConstraintError(f"nominal posture names unknown joints {unknown}; the arm's "
                                  f"joints are {', '.join(model.joint_names)}")
        return np.array([float(nominal.get(name, 0.0)) for name in model.joint_names])
    vec = np.asarray(nominal, dtype=float).reshape(-1)
    if vec.shape != (nj,) or not np.all(np.isfinite(vec)):
        raise ConstraintError(f"the nominal posture must be {nj} finite joint angles [rad] "
                              f"({', '.join(model.joint_names)}), got {nominal!r}")
    return vec


def decompose(model: Model, constraint: Constraint | str, *,
              nominal: Mapping[str, float] | Sequence[float],
              options: DecompositionSettings, t: float = 0.0,
              direction: Sequence[float] | None = None, path_length: float | None = None,
              path_points: int = 81) -> Decomposition:
    """Split the coordinates into the constrained and free subsystems (paper Section 3).

    Every setting is an argument: nothing is read from the arm file (the pipeline passes the
    task's, ``decompose(model, Constraint.from_task(arm.task), nominal=arm.task.nominal,
    options=arm.task.decomposition)``).

    Parameters
    ----------
    model : Model
    constraint : Constraint or str
        The constraint (an expression string is parsed). A constraint read from the arm file
        (:meth:`Constraint.from_task`) has its errors name the file's field.
    nominal : mapping joint name -> angle [rad], or sequence (n_joints,)
        Centre of the sampling (a mapping leaves the joints it does not name at 0), e.g. the
        task's ``arm.task.nominal``.
    options : DecompositionSettings
        ``range_deg`` (half-width of the uniform joint sampling [deg], > 0; default
        :data:`DEFAULT_RANGE_DEG`), ``samples`` (>= 1, the nominal posture first; default
        :data:`DEFAULT_SAMPLES`), ``threshold`` (in (0, 1): a coordinate whose normalised
        ``|j_phi|`` stays below it at every sample is free; default :data:`DEFAULT_THRESHOLD`),
        ``deflections`` ("static" or "zero", the deflections at the samples, see the module
        docstring; default "static") and ``seed`` (of the sampling, default 0; the result is
        deterministic); None where the library default applies, e.g. the task's
        ``arm.task.decomposition`` or ``DecompositionSettings(samples=50)``
        (:class:`modelgen.model.settings.DecompositionSettings`, checked here with the bounds
        of the arm file).
    t : float
        Time [s] for rheonomous constraints.
    direction : 3 floats, optional
        Base-frame direction of the path drawn by :meth:`Decomposition.plot` (projected onto
        the constraint's tangent plane); default: the base axis most nearly tangent to the
        surface (z, then x, then y on ties) that the joints can move the end-effector along.
    path_length : float, optional
        Half-length of that path [m]; default 0.2 x the end-effector's distance from the base.
    path_points : int
        Points along the path.

    Returns
    -------
    Decomposition

    Raises
    ------
    ConstraintError
        Invalid settings (threshold not in (0, 1), range <= 0, samples < 1), no constraint,
        no sampled configuration reaches the constraint, or the arm is on the side phi > 0
        (or its side cannot be decided) at the nominal posture
        (:func:`modelgen.analysis.wall_side.check_side`; a task constraint's error names
        ``task.constraint``).
    """
    opts = _options(model, constraint, nominal, options)
    kinds = coordinate_kinds(model)
    joints = np.array([k in JOINT_KINDS for k in kinds])
    centre, Q, notes = _sample(model, opts, t)
    Q, jphi = _on_constraint(model, opts, centre, Q, t, joints)
    absj = np.abs(jphi)
    norm = normalised_magnitudes(absj, kinds, model.arm.reach)
    split = _classify(norm, opts.threshold, joints)
    coupling = _coupling(model, Q, split, joints)
    names = model.coordinates
    notes += _notes(names, split.free, split.peak, opts.threshold, split.fj, split.fd,
                    np.flatnonzero(~joints), coupling.matrix, coupling.drives,
                    coupling.inertia, coupling.pair)
    for note in notes:
        log.info("decompose: %s", note)
    result = _result(model, opts, kinds, split, coupling, centre, Q, jphi, norm, notes)
    return result.with_path(functools.partial(
        constraint_path, model, opts.constraint, centre.copy(), t, opts.static, opts.half,
        direction, path_length, path_points))


def _result(model: Model, opts: Any, kinds: tuple[str, ...], split: Any, coupling: Any,
            centre: np.ndarray, Q: np.ndarray, jphi: np.ndarray, norm: np.ndarray,
            notes: list[str]) -> Decomposition:
    """The :class:`Decomposition` of :func:`decompose`'s steps (its path still to add)."""
    names = model.coordinates
    absj = np.abs(jphi)
    return Decomposition(
        constraint=opts.constraint.expression, coordinates=tuple(names), kinds=kinds,
        constrained_joints=tuple(names[i] for i in split.cj),
        constrained_deflections=tuple(names[i] for i in split.cd),
        free_joints=tuple(names[i] for i in split.fj),
        free_deflections=tuple(names[i] for i in split.fd),
        constrained_joint_indices=split.cj, constrained_deflection_indices=split.cd,
        free_joint_indices=split.fj, free_deflection_indices=split.fd,
        magnitudes={names[i]: float(split.peak[i]) for i in range(model.n)},
        raw_magnitudes={names[i]: float(absj[:, i].max()) for i in range(model.n)},
        threshold=opts.threshold, range_deg=opts.range_deg, deflections=opts.deflections,
        seed=opts.seed, nominal=centre[:model.n_joints].copy(), samples_q=Q, samples_jphi=jphi,
        samples_normalised=norm, n_requested=opts.samples, coupling=coupling.matrix,
        inertia_coupling=coupling.inertia, inertia_coupling_pair=coupling.pair,
        drives=coupling.drives, notes=tuple(notes))


def _notes(names: Sequence[str], free: np.ndarray, peak: np.ndarray, threshold: float,
           fj: np.ndarray, fd: np.ndarray, defl_idx: np.ndarray, coupling: np.ndarray,
           drives: Mapping[str, tuple[str, ...]], inertia: float,
           pair: tuple[str, str] | None) -> list[str]:
    notes: list[str] = []
    if not fj.size and not fd.size:
        notes.append("no free subsystem: the contact force reaches every coordinate (as for a "
                     "planar arm in contact in its own plane), so force control alone acts on "
                     "all the vibrations")
    index = {name: i for i, name in enumerate(names)}
    for j in fj:
        if defl_idx.size == 0:
            continue
        row = coupling[j, defl_idx]
        strongest = int(defl_idx[int(np.argmax(row))])
        constrained = [d for d in drives[names[j]] if not free[index[d]]]
        if row.max() <= 1e-9:
            notes.append(f"free joint {names[j]} drives no deflection (zero inertia coupling)")
        elif not free[strongest]:
            notes.append(f"free joint {names[j]} is most strongly coupled to the constrained "
                         f"deflection {names[strongest]} (|M| / sqrt(M_ii M_jj) = "
                         f"{row.max():.3g}): the split is not consistent")
        elif constrained:
            notes.append(f"free joint {names[j]} also drives the constrained deflection(s) "
                         f"{', '.join(constrained)}: the subsystems are not separate")
    driven = {d for j in fj for d in drives[names[j]]}
    for k in fd:
        if names[k] not in driven:
            notes.append(f"free deflection {names[k]} is driven by no free joint, so the "
                         "vibration suppression law (Eq. 16) cannot act on it")
    for i, value in enumerate(peak):
        if 0.5 * threshold <= value < 2.0 * threshold:
            notes.append(f"{names[i]} is near the threshold (max normalised |j_phi| "
                         f"{value:.3g} vs {threshold:g}): its class depends on the threshold "
                         "and the range")
    if pair is not None and inertia > COUPLING_WARNING:
        notes.append(f"the inertia coupling between the subsystems reaches {inertia:.3g} "
                     f"({pair[0]}, {pair[1]}): Eqs. 7-8, which neglect it, are a poor "
                     "approximation")
    return notes
