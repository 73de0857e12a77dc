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
   around the nominal posture (``nominal``, else the arm file's ``task.nominal_posture``, else
   zeros), itself first brought onto the constraint. Each sample is projected onto
   ``phi = 0`` by minimum-norm Gauss-Newton steps in joint space. The deflections are held at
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
   a configuration where all columns are small go unnoticed) and of the scaling of phi.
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

import logging
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import ConstraintError
from ..figures import check_plot, new_figure, write_plot
from .constraint import Constraint, TaskSettings, _Kernels, _kernels
from .wall_side import check_side

if TYPE_CHECKING:  # pragma: no cover
    from ..model.derive import Model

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

_PHI_TOL = 1e-10       # distance to the surface |phi| / |grad phi| [m] counted as on it
_STATIC_TOL = 1e-10    # static residual, relative to the gravity load
_TARGET_TOL = 1e-9     # path tracking error [m]
_MAX_STEP = 0.3        # largest joint step per Gauss-Newton iteration [rad]


@dataclass(frozen=True, eq=False)
class Decomposition:
    """The constrained/free split of one arm under one constraint (paper Eqs. 7-8, 26).

    Names are tuples in model order; ``*_indices`` index ``coordinates`` (the model's ``q``).
    ``magnitudes`` is the max normalised ``|j_phi|`` per coordinate over the samples,
    ``raw_magnitudes`` the max ``|j_phi|`` [m/rad, m/m]. ``samples_q`` (N, n) are the accepted
    configurations on the constraint, ``samples_jphi`` (N, n) ``j_phi`` there (signed) and
    ``samples_normalised`` (N, n) the normalised magnitudes. ``coupling`` (n, n) is the max
    over the samples of ``|M_ij| / sqrt(M_ii M_jj)``; ``inertia_coupling`` its largest entry
    between a constrained and a free coordinate (``inertia_coupling_pair``). ``drives`` maps
    each joint to the deflections it drives most. ``path_*`` hold ``j_phi`` along a path on the
    constraint through the nominal posture (for :meth:`plot`).
    """

    constraint: str
    coordinates: tuple[str, ...]
    kinds: tuple[str, ...]
    constrained_joints: tuple[str, ...]
    constrained_deflections: tuple[str, ...]
    free_joints: tuple[str, ...]
    free_deflections: tuple[str, ...]
    constrained_joint_indices: np.ndarray
    constrained_deflection_indices: np.ndarray
    free_joint_indices: np.ndarray
    free_deflection_indices: np.ndarray
    magnitudes: Mapping[str, float]
    raw_magnitudes: Mapping[str, float]
    threshold: float
    range_deg: float
    deflections: str
    seed: int
    nominal: np.ndarray
    samples_q: np.ndarray
    samples_jphi: np.ndarray
    samples_normalised: np.ndarray
    n_requested: int
    coupling: np.ndarray
    inertia_coupling: float
    inertia_coupling_pair: tuple[str, str] | None
    drives: Mapping[str, tuple[str, ...]]
    notes: tuple[str, ...] = ()
    path_s: np.ndarray = field(default_factory=lambda: np.zeros(0))
    path_q: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    path_jphi: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    path_label: str = ""

    @property
    def constrained(self) -> tuple[str, ...]:
        """q_c: constrained joints then deflections (paper Eq. 26)."""
        return self.constrained_joints + self.constrained_deflections

    @property
    def free(self) -> tuple[str, ...]:
        """q_f: free joints then deflections (paper Eq. 26)."""
        return self.free_joints + self.free_deflections

    @property
    def constrained_indices(self) -> np.ndarray:
        return np.concatenate([self.constrained_joint_indices,
                               self.constrained_deflection_indices]).astype(int)

    @property
    def free_indices(self) -> np.ndarray:
        return np.concatenate([self.free_joint_indices, self.free_deflection_indices]).astype(int)

    @property
    def n_samples(self) -> int:
        """Accepted samples on the constraint."""
        return len(self.samples_q)

    def is_free(self, name: str) -> bool:
        return name in self.free

    def table(self) -> str:
        """Plain-text table: coordinate, kind, unit, max |j_phi|, max normalised, class."""
        header = ("coordinate", "kind", "unit", "max |j_phi|", "max normalised", "class")
        rows = [header]
        for name, kind in zip(self.coordinates, self.kinds, strict=True):
            rows.append((name, kind, _UNITS[kind], f"{self.raw_magnitudes[name]:.4f}",
                         f"{self.magnitudes[name]:.4f}",
                         "free" if name in self.free else "constrained"))
        widths = [max(len(row[i]) for row in rows) for i in range(len(header))]
        right = {3, 4}
        lines = ["  ".join(cell.rjust(w) if i in right else cell.ljust(w)
                           for i, (cell, w) in enumerate(zip(row, widths, strict=True))).rstrip()
                 for row in rows]
        lines.insert(1, "  ".join("-" * w for w in widths))
        return "\n".join(lines)

    def summary(self) -> str:
        """The split, the settings and the diagnostics, as text."""
        def names(xs: Sequence[str]) -> str:
            return ", ".join(xs) if xs else "(none)"

        lines = [
            f"constraint    phi = {self.constraint} = 0",
            f"samples       {self.n_samples} of {self.n_requested} on the constraint, "
            f"deflections {self.deflections}, joints within +-{self.range_deg:g} deg of",
            "              the nominal posture ("
            + ", ".join(f"{n} {math.degrees(a):.1f}"
                        for n, a in zip(self.coordinates, self.nominal, strict=False))
            + " deg)",
            f"threshold     {self.threshold:g} (free: normalised |j_phi| below it at every "
            "sample)",
            f"constrained   {names(self.constrained)}",
            f"free          {names(self.free)}",
        ]
        if self.inertia_coupling_pair is None:
            lines.append("coupling      (no free or no constrained subsystem)")
        else:
            a, b = self.inertia_coupling_pair
            lines.append(f"coupling      max |M_cf| / sqrt(M_cc M_ff) = "
                         f"{self.inertia_coupling:.3g} ({a}, {b}); Eqs. 7-8 neglect it")
        for joint in self.free_joints:
            lines.append(f"  {joint} drives {names(self.drives[joint])}")
        lines.extend(f"note          {note}" for note in self.notes)
        return "\n".join(lines)

    def report(self) -> str:
        """:meth:`table` followed by :meth:`summary`."""
        return f"{self.table()}\n\n{self.summary()}"

    def plot(self, path: str | Path, *, force: bool = False) -> Path:
        """Draw the components of ``j_phi`` along the sampled path on the constraint (in the
        style of the paper's Fig. 4): joints (top) and deflections (bottom), one line per
        coordinate, free coordinates dashed. Writes a PNG (Agg backend; the name must end in
        .png); a file there that modelgen did not write is refused
        (:class:`~modelgen.output.OutputError`) unless ``force``. Returns its path."""
        check_plot(path, force=force)
        if len(self.path_s) == 0:
            raise ConstraintError("no path on the constraint to plot")
        groups = [("joints", [i for i, k in enumerate(self.kinds) if k == "joint"], "m/rad"),
                  ("deflections", [i for i, k in enumerate(self.kinds) if k != "joint"],
                   "m/m")]
        groups = [g for g in groups if g[1]]
        fig, axes = new_figure(len(groups), 1, (7.0, 6.0))
        axes = axes[:, 0]
        for ax, (title, idx, unit) in zip(axes, groups, strict=True):
            for i in idx:
                name = self.coordinates[i]
                free = name in self.free
                ax.plot(self.path_s, self.path_jphi[:, i], "--" if free else "-",
                        label=f"{name} ({'free' if free else 'constrained'})")
            ax.axhline(0.0, color="0.6", linewidth=0.6)
            ax.set_ylabel(f"j_phi, {title} [{unit}]")
            ax.grid(True, alpha=0.3)
            ax.legend(fontsize=8, loc="best")
        axes[0].set_title(f"constraint Jacobian, phi = {self.constraint}")
        axes[-1].set_xlabel(self.path_label)
        return write_plot(path, fig, force=force)


_UNITS = {"joint": "m/rad", "bending": "m/m", "twist": "m/rad"}


# --------------------------------------------------------------------------------------------


def _coordinate_kinds(model: Model) -> tuple[str, ...]:
    kinds = {name: "joint" for name in model.joint_names}
    for link in model.arm.elastic_links:
        for k, name in enumerate(link.deflections):
            kinds[name] = "bending" if k < len(link.bending) else "twist"
    return tuple(kinds[name] for name in model.coordinates)


def _wrap(angle: np.ndarray) -> np.ndarray:
    return (angle + np.pi) % (2 * np.pi) - np.pi


def _solve_on_constraint(kern: _Kernels, constraint: Constraint, Q: np.ndarray, t: float, *,
                         static: bool, targets: np.ndarray | None = None,
                         max_iter: int = 60) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Bring each row of ``Q`` (N, n) onto phi = 0 by min-norm Gauss-Newton steps in the joints
    (and, with ``targets`` (N, 3), onto the point of the surface nearest each target along the
    surface), the deflections by Newton steps towards their static values under gravity when
    ``static``. Returns the configurations, a converged mask (N,) and the distance to the
    surface |phi| / |grad phi| [m] (N,)."""
    Q = np.array(Q, dtype=float)
    nj = kern.nj
    N = len(Q)
    active = np.ones(N, dtype=bool)
    converged = np.zeros(N, dtype=bool)
    dist = np.full(N, np.inf)
    static_scale: np.ndarray | None = None
    for iteration in range(max_iter + 1):
        idx = np.flatnonzero(active)
        if idx.size == 0:
            break
        Qa = Q[idx]
        p, J = kern.kinematics(Qa)
        with np.errstate(all="ignore"):
            phi = constraint.value(p, t)
            grad = constraint.gradient(p, t)
            gnorm = np.linalg.norm(grad, axis=1)
            d = np.abs(phi) / gnorm
        finite = np.isfinite(d) & np.all(np.isfinite(Qa), axis=1) & (gnorm > 1e-14)
        d = np.where(finite, d, np.inf)
        dist[idx] = d
        ok = d <= _PHI_TOL
        jt = np.einsum("ni,nij->nj", grad, J[:, :, :nj])
        rows = jt[:, None, :]
        rhs = -phi[:, None]
        if targets is not None:
            normal = grad / np.where(gnorm > 0, gnorm, 1.0)[:, None]
            proj = np.eye(3)[None] - normal[:, :, None] * normal[:, None, :]
            err = np.einsum("nij,nj->ni", proj, targets[idx] - p)
            ok &= np.linalg.norm(err, axis=1) <= _TARGET_TOL
            rows = np.concatenate([np.einsum("nij,njk->nik", proj, J[:, :, :nj]), rows], axis=1)
            rhs = np.concatenate([err, rhs], axis=1)
        if static and kern.m:
            res, dres = kern.static(Qa)
            if static_scale is None:
                static_scale = np.ones(N)
                static_scale[idx] = np.maximum(1.0, np.abs(res).max(axis=1))
            ok &= np.abs(res).max(axis=1) <= _STATIC_TOL * static_scale[idx]
        ok &= finite
        converged[idx] = ok
        if iteration == max_iter:
            break
        step_rows = ~ok & finite
        active[idx[~finite]] = False
        active[idx[ok]] = False
        if not step_rows.any():
            break
        sel = np.flatnonzero(step_rows)
        with np.errstate(all="ignore"):
            dtheta = np.einsum("nij,nj->ni", np.linalg.pinv(rows[sel], rcond=1e-10), rhs[sel])
        size = np.linalg.norm(dtheta, axis=1)
        dtheta *= np.minimum(1.0, _MAX_STEP / np.maximum(size, 1e-300))[:, None]
        Q[idx[sel], :nj] += dtheta
        if static and kern.m:
            try:
                de = np.linalg.solve(dres[sel], -res[sel][:, :, None])[:, :, 0]
            except np.linalg.LinAlgError:
                de = np.einsum("nij,nj->ni", np.linalg.pinv(dres[sel]), -res[sel])
            Q[idx[sel], nj:] += de
    return Q, converged, dist


def _nominal_vector(model: Model, nominal: Any, settings: TaskSettings) -> np.ndarray:
    nj = model.n_joints
    if nominal is None:
        nominal = settings.nominal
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


#: The most configurations :func:`decompose` samples (memory grows with samples x coordinates).
MAX_SAMPLES = 100_000
#: The widest sampled joint range around the nominal posture [deg].
MAX_RANGE_DEG = 180.0


def _check_settings(range_deg: Any, samples: Any, threshold: Any, deflections: Any) -> None:
    if isinstance(threshold, bool) or not isinstance(threshold, (int, float)) \
            or not 0.0 < float(threshold) < 1.0:
        raise ConstraintError(f"the decomposition threshold must be a number between 0 and 1 "
                              f"(exclusive), got {threshold!r}")
    if isinstance(range_deg, bool) or not isinstance(range_deg, (int, float)) \
            or not math.isfinite(range_deg) or not 0 < range_deg <= MAX_RANGE_DEG:
        raise ConstraintError(f"the sampling range must be a positive number of degrees, at "
                              f"most {MAX_RANGE_DEG:g}, got {range_deg!r}")
    if isinstance(samples, bool) or not isinstance(samples, (int, np.integer)) \
            or not 1 <= samples <= MAX_SAMPLES:
        raise ConstraintError(f"the number of samples must be an integer >= 1 and <= "
                              f"{MAX_SAMPLES}, got {samples!r}")
    if deflections not in ("static", "zero"):
        raise ConstraintError(f"deflections must be 'static' or 'zero', got {deflections!r}")


def decompose(model: Model, constraint: Constraint | str | None = None, *,
              nominal: Mapping[str, float] | Sequence[float] | None = None,
              range_deg: float | None = None, samples: int | None = None,
              threshold: float | None = None, deflections: str | None = None,
              seed: int | None = None, t: float = 0.0,
              direction: Sequence[float] | None = None, path_length: float | None = None,
              path_points: int = 81) -> Decomposition:
    """Split the coordinates into the constrained and free subsystems (paper Section 3).

    Parameters
    ----------
    model : Model
    constraint : Constraint or str, optional
        The constraint (an expression string is parsed); default: the arm file's
        ``task.constraint`` / ``task.plane``.
    nominal : mapping joint name -> angle [rad], or sequence (n_joints,), optional
        Centre of the sampling; default ``task.nominal_posture`` (missing joints at 0).
    range_deg : float, optional
        Half-width of the uniform joint sampling [deg], > 0; default ``task.decomposition`` or
        :data:`DEFAULT_RANGE_DEG`.
    samples : int, optional
        Number of samples (>= 1, the nominal posture first); default :data:`DEFAULT_SAMPLES`.
    threshold : float, optional
        In (0, 1); a coordinate whose normalised ``|j_phi|`` stays below it at every sample is
        free. Default :data:`DEFAULT_THRESHOLD`.
    deflections : {"static", "zero"}, optional
        Deflections at the samples (see the module docstring); default "static".
    seed : int, optional
        Seed of the sampling (default 0); the result is deterministic.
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
    settings = TaskSettings.from_arm(model.arm)
    if constraint is None:
        constraint = settings.constraint
        if constraint is None:
            raise ConstraintError(f"arm {model.arm.name!r}: no constraint given and the arm "
                                  "file has no task.constraint (or task.plane)")
    elif isinstance(constraint, str):
        constraint = Constraint(constraint)
    range_deg = settings.range_deg if range_deg is None else range_deg
    range_deg = DEFAULT_RANGE_DEG if range_deg is None else range_deg
    samples = settings.samples if samples is None else samples
    samples = DEFAULT_SAMPLES if samples is None else samples
    threshold = settings.threshold if threshold is None else threshold
    threshold = DEFAULT_THRESHOLD if threshold is None else threshold
    deflections = deflections or settings.deflections or DEFAULT_DEFLECTIONS
    seed = settings.seed if seed is None else seed
    seed = 0 if seed is None else int(seed)
    _check_settings(range_deg, samples, threshold, deflections)
    range_deg, threshold, samples = float(range_deg), float(threshold), int(samples)
    static = deflections == "static"

    kern = _kernels(model)
    n, nj = model.n, model.n_joints
    kinds = _coordinate_kinds(model)
    theta0 = _nominal_vector(model, nominal, settings)
    half = math.radians(range_deg)

    # 1. the nominal posture on the constraint, then samples around it
    q0 = np.concatenate([theta0, np.zeros(n - nj)])[None, :]
    q0, ok0, _ = _solve_on_constraint(kern, constraint, q0, t, static=static)
    early_notes: list[str] = []
    if ok0[0]:
        centre = q0[0]
    else:
        early_notes.append("the nominal posture could not be brought onto the constraint; "
                           "sampled around it as given")
        centre = np.concatenate([theta0, np.zeros(n - nj)])
    from_task = settings.constraint is not None \
        and settings.constraint.expression == constraint.expression
    check_side(model.arm, constraint, centre[:nj], t=t,
               task_field=("task.plane" if "plane" in model.arm.task else "task.constraint")
               if from_task else None)
    rng = np.random.default_rng(seed)
    Q = np.tile(centre, (samples, 1))
    if samples > 1:
        Q[1:, :nj] += rng.uniform(-half, half, size=(samples - 1, nj))
    Q, conv, dist = _solve_on_constraint(kern, constraint, Q, t, static=static)
    within = np.all(np.abs(_wrap(Q[:, :nj] - centre[:nj])) <= 2 * half + 1e-12, axis=1)
    jphi = constraint.jacobian_many(model, Q, t)
    absj = np.abs(jphi)
    joints = np.array([k == "joint" for k in kinds])
    bending = np.array([k == "bending" for k in kinds])
    twist = np.array([k == "twist" for k in kinds])
    joint_scale = absj[:, joints].max(axis=1)
    singular = ~(joint_scale > 1e-9 * max(float(np.nanmax(joint_scale, initial=0.0)), 1e-300))
    keep = conv & within & ~singular & np.all(np.isfinite(jphi), axis=1)
    if not keep.any() and (conv & within).any():
        raise ConstraintError(
            f"the constraint {constraint.expression!r} is reached, but at every sample no "
            "joint moves the end-effector across it (j_phi is zero for all joints): the "
            "contact force would act on no joint")
    if not keep.any():
        closest = float(np.min(dist)) if np.isfinite(dist).any() else float("inf")
        raise ConstraintError(
            f"no sampled configuration reaches the constraint {constraint.expression!r}: "
            f"0 of {samples} samples within +-{range_deg:g} deg of the nominal posture "
            f"({', '.join(f'{math.degrees(a):.1f}' for a in theta0)} deg) converged onto "
            f"phi = 0 ({int(conv.sum())} converged, {int((conv & ~within).sum())} of them "
            f"outside +-{2 * range_deg:g} deg, {int((conv & singular).sum())} where no joint "
            f"moves the end-effector across the surface; closest approach {closest:.3g} m). "
            "Is the "
            "surface within reach? Check the expression, the nominal posture "
            "(task.nominal_posture_deg) or widen the range.")
    dropped = samples - int(keep.sum())
    if dropped:
        log.info("decompose: %d of %d samples dropped (%d not on the constraint, %d outside "
                 "the range, %d singular)", dropped, samples, int((~conv).sum()),
                 int((conv & ~within).sum()), int((conv & singular).sum()))
    Q, jphi, absj = Q[keep], jphi[keep], absj[keep]

    # 2. normalisation per sample, per group
    norm = np.zeros_like(absj)
    jscale = absj[:, joints].max(axis=1)
    norm[:, joints] = absj[:, joints] / jscale[:, None]
    norm[:, twist] = absj[:, twist] / jscale[:, None]
    if bending.any():
        bscale = absj[:, bending].max(axis=1)
        tiny = 1e-12 * max(float(bscale.max()), 1e-300)
        safe = np.where(bscale > tiny, bscale, np.inf)
        norm[:, bending] = absj[:, bending] / safe[:, None]

    # 3. classification
    peak = norm.max(axis=0)
    free = peak < threshold
    names = model.coordinates
    joint_idx = np.flatnonzero(joints)
    defl_idx = np.flatnonzero(~joints)

    def pick(idx: np.ndarray, is_free: bool) -> np.ndarray:
        return np.array([i for i in idx if bool(free[i]) == is_free], dtype=int)

    cj, cd = pick(joint_idx, False), pick(defl_idx, False)
    fj, fd = pick(joint_idx, True), pick(defl_idx, True)

    # 4. inertia coupling, grouping and checks
    M = kern.mass(Q)
    diag = np.sqrt(np.clip(np.einsum("nii->ni", M), 0.0, None))
    denom = diag[:, :, None] * diag[:, None, :]
    with np.errstate(all="ignore"):
        C = np.where(denom > 0, np.abs(M) / np.where(denom > 0, denom, 1.0), 0.0)
    coupling = C.max(axis=0)
    c_idx = np.concatenate([cj, cd]).astype(int)
    f_idx = np.concatenate([fj, fd]).astype(int)
    pair: tuple[str, str] | None = None
    inertia = 0.0
    if c_idx.size and f_idx.size:
        block = coupling[np.ix_(c_idx, f_idx)]
        a, b = np.unravel_index(int(np.argmax(block)), block.shape)
        inertia = float(block[a, b])
        pair = (names[c_idx[a]], names[f_idx[b]])
    drives: dict[str, tuple[str, ...]] = {}
    for j in joint_idx:
        row = coupling[j, defl_idx] if defl_idx.size else np.zeros(0)
        best = float(row.max(initial=0.0))
        drives[names[j]] = tuple(names[k] for k, c in zip(defl_idx, row, strict=True)
                                 if best > 1e-9 and c >= COUPLING_FRACTION * best)

    notes = early_notes + _notes(names, free, peak, threshold, fj, fd, defl_idx, coupling,
                                 drives, inertia, pair)
    for note in notes:
        log.info("decompose: %s", note)

    path_s, path_q, path_jphi, label = _path(model, kern, constraint, centre, t, static, half,
                                             direction, path_length, path_points)
    return Decomposition(
        constraint=constraint.expression, coordinates=tuple(names), kinds=kinds,
        constrained_joints=tuple(names[i] for i in cj),
        constrained_deflections=tuple(names[i] for i in cd),
        free_joints=tuple(names[i] for i in fj), free_deflections=tuple(names[i] for i in fd),
        constrained_joint_indices=cj, constrained_deflection_indices=cd,
        free_joint_indices=fj, free_deflection_indices=fd,
        magnitudes={names[i]: float(peak[i]) for i in range(n)},
        raw_magnitudes={names[i]: float(absj[:, i].max()) for i in range(n)},
        threshold=threshold, range_deg=range_deg, deflections=deflections, seed=seed,
        nominal=centre[:nj].copy(), samples_q=Q, samples_jphi=jphi, samples_normalised=norm,
        n_requested=samples, coupling=coupling, inertia_coupling=inertia,
        inertia_coupling_pair=pair, drives=drives, notes=tuple(notes), path_s=path_s,
        path_q=path_q, path_jphi=path_jphi, path_label=label)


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


def _path(model: Model, kern: _Kernels, constraint: Constraint, centre: np.ndarray, t: float,
          static: bool, half: float, direction: Sequence[float] | None,
          path_length: float | None, points: int
          ) -> tuple[np.ndarray, np.ndarray, np.ndarray, str]:
    """j_phi along a straight line on the constraint's tangent plane through the nominal
    end-effector position (the surface point nearest each point of the line), or, when the
    arm cannot follow such a line, along a line in joint space projected onto the surface."""
    nj = model.n_joints
    points = max(int(points), 3)
    p, J = kern.kinematics(centre[None, :])
    p, J = p[0], J[0]
    try:
        normal = constraint.normal(p, t)
    except ConstraintError:
        return np.zeros(0), np.zeros((0, model.n)), np.zeros((0, model.n)), ""
    tangent_proj = np.eye(3) - np.outer(normal, normal)
    jt = J[:, :nj]
    if direction is not None:
        d = tangent_proj @ np.asarray(direction, dtype=float).reshape(3)
        if np.linalg.norm(d) < 1e-9:
            raise ConstraintError(f"the path direction {tuple(direction)} is normal to the "
                                  "constraint")
        candidates = [d / np.linalg.norm(d)]
    else:
        axes = [np.array(a, dtype=float) for a in ((0, 0, 1), (1, 0, 0), (0, 1, 0))]
        order = sorted(range(3), key=lambda k: (round(abs(float(axes[k] @ normal)), 9), k))
        t1 = tangent_proj @ axes[order[0]]
        t1 /= np.linalg.norm(t1)
        t2 = np.cross(normal, t1)
        mobility = [float(np.linalg.norm(jt.T @ v)) for v in (t1, t2)]
        candidates = [t1, t2] if mobility[0] >= 0.1 * mobility[1] else [t2, t1]
    base = np.asarray(model.arm.base_translation, dtype=float)
    length = path_length if path_length is not None else 0.2 * max(
        float(np.linalg.norm(p - base)), 0.1)
    s = np.linspace(-length, length, points)
    mid = points // 2
    for d in candidates:
        targets = p[None, :] + s[:, None] * d[None, :]
        Q, ok, _ = _solve_on_constraint(kern, constraint, np.tile(centre, (points, 1)), t,
                                        static=static, targets=targets)
        lo, hi = _run(ok, mid)
        if hi - lo >= 5:
            jphi = constraint.jacobian_many(model, Q[lo:hi], t)
            label = ("path parameter s [m] along the constraint, direction ("
                     + ", ".join(f"{round(float(v), 3) + 0.0:.3g}" for v in d)
                     + ") from the nominal posture")
            return s[lo:hi], Q[lo:hi], jphi, label
    # joint-space fallback: the joint direction that moves the end-effector most along the
    # surface, projected onto phi = 0
    _, sv, vt = np.linalg.svd(tangent_proj @ jt)
    dq = vt[0]
    sj = np.linspace(-half, half, points)
    Q0 = np.tile(centre, (points, 1))
    Q0[:, :nj] += sj[:, None] * dq[None, :]
    Q, ok, _ = _solve_on_constraint(kern, constraint, Q0, t, static=static)
    lo, hi = _run(ok, mid)
    jphi = constraint.jacobian_many(model, Q[lo:hi], t)
    label = ("joint-space path parameter s [rad] along ("
             + ", ".join(f"{round(float(v), 3) + 0.0:.3g}" for v in dq)
             + "), projected onto the constraint")
    return sj[lo:hi], Q[lo:hi], jphi, label


def _run(ok: np.ndarray, mid: int) -> tuple[int, int]:
    """The contiguous run of True around index ``mid`` as [lo, hi)."""
    if not ok[mid]:
        return mid, mid
    lo = mid
    while lo > 0 and ok[lo - 1]:
        lo -= 1
    hi = mid + 1
    while hi < len(ok) and ok[hi]:
        hi += 1
    return lo, hi
