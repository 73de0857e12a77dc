"""The result of :func:`modelgen.analysis.decompose.decompose` (:class:`Decomposition`: the
constrained/free split, its table, summary and plot) and the path on the constraint it plots
(:func:`constraint_path`)."""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..errors import ConstraintError
from ..figures import check_plot, new_figure, write_plot
from .kernels import kernels
from .statics import postures_on_constraint

if TYPE_CHECKING:  # pragma: no cover
    from ..model.numeric import Model
    from .constraint import Constraint


#: The kinds of the joint coordinates (revolute, prismatic; see
#: :func:`modelgen.analysis.decompose.coordinate_kinds`).
JOINT_KINDS = ("joint", "slide")
#: Half-width of a prismatic joint's sampled range around the nominal posture [m].
PRISMATIC_RANGE = 0.05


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
    constraint through the nominal posture (for :meth:`plot`; computed when first asked for,
    :meth:`with_path`).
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

    def with_path(self, path: Callable[[], tuple[np.ndarray, np.ndarray, np.ndarray, str]]
                  ) -> Decomposition:
        """This decomposition with the path on the constraint that :meth:`plot` draws: the
        ``(path_s, path_q, path_jphi, path_label)`` that ``path()`` computes when one of them
        is first asked for (:func:`constraint_path`, a third of a decomposition's time, which
        a run of the law never needs)."""
        object.__setattr__(self, "_path_source", path)
        return self

    def __getstate__(self) -> dict:
        """Pickled as data: the path computed first (its source holds the model)."""
        state = dict(self.__dict__)
        if "_path_source" in state:
            state["_path_value"] = self._path()
            del state["_path_source"]
        return state

    def _path(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, str]:
        found = self.__dict__.get("_path_value")
        if found is None:
            source = self.__dict__.get("_path_source")
            found = (source() if source is not None
                     else (np.zeros(0), np.zeros((0, 0)), np.zeros((0, 0)), ""))
            object.__setattr__(self, "_path_value", found)
        return found

    @property
    def path_s(self) -> np.ndarray:
        """The path's abscissa (N,) [m, or rad along a joint-space line]."""
        return self._path()[0]

    @property
    def path_q(self) -> np.ndarray:
        """The configurations along the path (N, n)."""
        return self._path()[1]

    @property
    def path_jphi(self) -> np.ndarray:
        """``j_phi`` along the path (N, n)."""
        return self._path()[2]

    @property
    def path_label(self) -> str:
        """What the path's abscissa is, for a plot's axis."""
        return self._path()[3]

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
            f"deflections {self.deflections}, joints within +-{self.range_deg:g} deg"
            + (f" (prismatic +-{PRISMATIC_RANGE:g} m)" if "slide" in self.kinds else "")
            + " of",
            "              the nominal posture ("
            + ", ".join(f"{n} {a:.3f} m" if k == "slide" else f"{n} {math.degrees(a):.1f}"
                        for n, a, k in zip(self.coordinates, self.nominal, self.kinds,
                                           strict=False))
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

    def __str__(self) -> str:
        """The :meth:`report`: what ``print(decomposition)`` shows."""
        return self.report()

    def __repr__(self) -> str:
        return (f"Decomposition(phi={self.constraint!r}, constrained={self.constrained}, "
                f"free={self.free})")

    def plot(self, path: str | Path, *, force: bool = False) -> Path:
        """Draw the components of ``j_phi`` along the sampled path on the constraint (in the
        style of the paper's Fig. 4): joints (top) and deflections (bottom), one line per
        coordinate, free coordinates dashed. Writes a PNG (Agg backend; the name must end in
        .png); a file there that modelgen did not write is refused
        (:class:`~modelgen.output.OutputError`) unless ``force``. Returns its path."""
        check_plot(path, force=force)
        if len(self.path_s) == 0:
            raise ConstraintError("no path on the constraint to plot")
        joint_units = "m/rad" if "slide" not in self.kinds else "m/rad, prismatic m/m"
        groups = [("joints", [i for i, k in enumerate(self.kinds) if k in JOINT_KINDS],
                   joint_units),
                  ("deflections", [i for i, k in enumerate(self.kinds) if k not in JOINT_KINDS],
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


_UNITS = {"joint": "m/rad", "slide": "m/m", "bending": "m/m", "twist": "m/rad",
          "rotation": "m/rad"}


def constraint_path(model: Model, constraint: Constraint, centre: np.ndarray, t: float,
                    static: bool, half: float, direction: Sequence[float] | None,
                    path_length: float | None, points: int
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, str]:
    """j_phi along a straight line on the constraint's tangent plane through the nominal
    end-effector position (the surface point nearest each point of the line), or, when the
    arm cannot follow such a line, along a line in joint space projected onto the surface."""
    nj = model.n_joints
    points = max(int(points), 3)
    p, J = kernels(model).kinematics(centre[None, :])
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
        sol = postures_on_constraint(model, constraint, np.tile(centre, (points, 1)), t,
                                     static=static, targets=targets)
        Q, ok = sol.q, sol.converged
        lo, hi = _run(ok, mid)
        if hi - lo >= 5:
            jphi = constraint.jacobian_many(model, Q[lo:hi], t)
            label = ("path parameter s [m] along the constraint, direction ("
                     + ", ".join(f"{round(float(v), 3) + 0.0:.3g}" for v in d)
                     + ") from the nominal posture")
            return s[lo:hi], Q[lo:hi], jphi, label
    return _joint_space_path(model, constraint, centre, t, static, half, points,
                             tangent_proj @ jt)


def _joint_space_path(model: Model, constraint: Constraint, centre: np.ndarray, t: float,
                      static: bool, half: float, points: int, tangent_jac: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray, str]:
    """The fallback of :func:`constraint_path`: a line of +-``half`` [rad] through the centre
    along the joint direction that moves the end-effector most along the surface (from
    ``tangent_jac``, the joint Jacobian projected on the tangent plane (3, n_joints)),
    projected onto phi = 0."""
    nj = model.n_joints
    mid = points // 2
    dq = np.linalg.svd(tangent_jac)[2][0]
    sj = np.linspace(-half, half, points)
    Q0 = np.tile(centre, (points, 1))
    Q0[:, :nj] += sj[:, None] * dq[None, :]
    sol = postures_on_constraint(model, constraint, Q0, t, static=static)
    Q, ok = sol.q, sol.converged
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


__all__ = ["Decomposition", "constraint_path"]
