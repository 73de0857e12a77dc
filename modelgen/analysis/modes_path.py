"""Modes along a path of configurations, each mode followed through crossings by its shape.

:func:`modes_along` runs :func:`modelgen.analysis.modes.deflection_modes` (joints locked, and
with the servo when gains are given) at each configuration; :class:`ModesAlongPath` holds the
results as path arrays and draws them. :func:`compare_fields` sets the elastic fields
(cantilever, beam) side by side over a sweep of one joint (:class:`FieldComparison`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..figures import check_plot, new_figure, write_plot
from ..model.arm import Arm
from ..model.derive import derive
from ..model.elements import ElasticLink, Joint
from ..model.fields import FIELDS, arm_with_field
from ..model.numeric import Model
from .modes import Modes, ModesError, _servo_vector, deflection_modes


@dataclass(frozen=True, eq=False)
class ModesAlongPath:
    """Modes at each configuration of a path.

    Attributes
    ----------
    s : numpy.ndarray, shape (N,)
        The path parameter (see ``s_label``).
    q : numpy.ndarray, shape (N, n)
        The configurations [rad, m].
    locked : tuple of Modes, length N
        Joints locked.
    servo : tuple of Modes or None, length N
        Servo in the loop, when gains were given.
    s_label : str
        Axis label of ``s``.
    locked_order, servo_order : tuple of numpy.ndarray (int), length N
        Mode tracking: column ``k`` of the path arrays (``locked_frequencies_hz`` ...) is mode
        ``order[i][k]`` of ``locked[i]`` (or ``servo[i]``). With tracking (the default of
        :func:`modes_along`) a column follows one mode through crossings by the similarity of
        its shape to the neighbouring configuration's (the modal assurance criterion), both
        ways from configuration ``start``; column ``k`` is the ``k``-th lowest mode there
        (mode ``k + 1`` in the plot, numbered as a table of that configuration numbers it).
        Without tracking the orders are the identity (columns sorted by frequency at every
        configuration).
    start : int
        The configuration whose frequency order numbers the tracked modes.
    """

    s: np.ndarray
    q: np.ndarray
    locked: tuple[Modes, ...]
    servo: tuple[Modes, ...] | None
    s_label: str = "path parameter"
    locked_order: tuple[np.ndarray, ...] | None = None
    servo_order: tuple[np.ndarray, ...] | None = None
    start: int = 0

    def _column(self, which: str, attr: str) -> np.ndarray | None:
        modes = self.locked if which == "locked" else self.servo
        if modes is None:
            return None
        orders = self.locked_order if which == "locked" else self.servo_order
        if orders is None:
            orders = tuple(np.arange(m.n_modes) for m in modes)
        return _stack([getattr(m, attr)[o] for m, o in zip(modes, orders, strict=True)])

    @property
    def locked_frequencies_hz(self) -> np.ndarray:
        """Locked frequencies [Hz], shape (N, m) (m deflections), columns by
        ``locked_order``."""
        out = self._column("locked", "frequencies_hz")
        assert out is not None
        return out

    @property
    def servo_frequencies_hz(self) -> np.ndarray | None:
        """Servo-in-loop frequencies [Hz], shape (N, k_max), columns by ``servo_order``, NaN
        where a configuration has fewer oscillatory modes."""
        return self._column("servo", "frequencies_hz")

    @property
    def servo_damping_ratios(self) -> np.ndarray | None:
        """Servo-in-loop damping ratios [-], shape (N, k_max), like the frequencies."""
        return self._column("servo", "damping_ratios")

    def plot(self, path: str | Path, *, force: bool = False) -> Path:
        """Draw the frequencies along the path (locked: solid, servo in the loop: dashed) and,
        with the servo, the damping ratios below; one colour per tracked mode. Writes a PNG
        (Agg backend; the name must end in .png); a file there that modelgen did not write is
        refused (:class:`~modelgen.output.OutputError`) unless ``force``. Returns its path."""
        check_plot(path, force=force)
        if len(self.s) == 0:
            raise ModesError("no configurations to plot")
        rows = 1 if self.servo is None else 2
        fig, axes = new_figure(rows, 1, (7.0, 3.2 * rows + 0.6))
        axes = axes[:, 0]
        ax = axes[0]
        locked = self.locked_frequencies_hz
        for k in range(locked.shape[1]):
            ax.plot(self.s, locked[:, k], "-", color=f"C{k % 10}", label=f"mode {k + 1}, locked")
        servo_f = self.servo_frequencies_hz
        if servo_f is not None:
            for k in range(servo_f.shape[1]):
                ax.plot(self.s, servo_f[:, k], "--", color=f"C{k % 10}",
                        label=f"mode {k + 1}, servo")
        ax.set_ylabel("natural frequency [Hz]")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8, loc="best", ncol=2)
        ax.set_title("deflection modes of the free arm along the path\n(numbered by frequency "
                     f"at {self.s_label.split(' [')[0]} = {self.s[self.start]:.3g})",
                     fontsize=10)
        if servo_f is not None:
            zeta = self.servo_damping_ratios
            assert zeta is not None
            for k in range(zeta.shape[1]):
                axes[1].plot(self.s, zeta[:, k], "--", color=f"C{k % 10}", label=f"mode {k + 1}")
            axes[1].set_ylabel("damping ratio (servo) [-]")
            axes[1].grid(True, alpha=0.3)
            axes[1].legend(fontsize=8, loc="best", ncol=2)
        axes[-1].set_xlabel(self.s_label)
        return write_plot(path, fig, force=force)


def _track(modes: Sequence[Modes], start: int = 0) -> tuple[np.ndarray, ...]:
    """Follow each mode along a path by its shape, both ways from configuration ``start``
    (see :class:`ModesAlongPath`)."""
    from scipy.optimize import linear_sum_assignment

    orders: list[np.ndarray] = [np.arange(m.n_modes) for m in modes]
    for steps in (range(start + 1, len(modes)), range(start - 1, -1, -1)):
        previous = modes[start].shape_matrix().astype(complex)
        for i in steps:
            phi = modes[i].shape_matrix().astype(complex)
            if previous.shape[1] != phi.shape[1]:
                order = np.arange(modes[i].n_modes)  # the number of modes changed: restart
            else:
                norms = np.outer(np.linalg.norm(previous, axis=0),
                                 np.linalg.norm(phi, axis=0))
                mac = np.abs(previous.conj().T @ phi) ** 2 / np.maximum(norms, 1e-300) ** 2
                rows, cols = linear_sum_assignment(-mac)
                order = cols[np.argsort(rows)]
            orders[i] = order
            previous = phi[:, order]
    return tuple(orders)


def _stack(rows: Sequence[np.ndarray]) -> np.ndarray:
    width = max((len(r) for r in rows), default=0)
    out = np.full((len(rows), width), np.nan)
    for i, r in enumerate(rows):
        out[i, :len(r)] = r
    return out


def modes_along(model: Model, path_q: Any, *, servo: Any = None, s: Any = None,
                s_label: str = "path parameter", gravity_stiffness: bool | None = None,
                track: bool = True, start: int = 0) -> ModesAlongPath:
    """Modes (locked, and with the servo when ``servo`` is given) at each configuration of a
    path.

    Parameters
    ----------
    model : Model
    path_q : array_like, shape (N, n)
        Configurations [rad, m], ordered as ``model.coordinates``.
    servo : optional
        Servo gains as for :func:`deflection_modes`; None computes the locked modes only.
    s : array_like, shape (N,), optional
        The path parameter (default ``linspace(0, 1, N)``), labelled ``s_label``.
    gravity_stiffness : bool, optional
        As for :func:`deflection_modes`, applied to both problems when given.
    track : bool
        Follow modes through crossings by their shapes (see :class:`ModesAlongPath`); False
        keeps every configuration's modes sorted by frequency.
    start : int
        The configuration whose frequency order numbers the tracked modes (e.g. the one a
        table was printed for), 0 <= start < N.

    Returns
    -------
    ModesAlongPath
    """
    path = np.asarray(path_q, dtype=float)
    if path.ndim != 2 or path.shape[1] != model.n:
        raise ValueError(f"expected a path of shape (N, {model.n}) over {model.coordinates}, "
                         f"got shape {path.shape}")
    N = path.shape[0]
    s_arr = np.linspace(0.0, 1.0, N) if s is None else np.asarray(s, dtype=float).reshape(-1)
    if s_arr.shape != (N,):
        raise ValueError(f"s must have shape ({N},), got {s_arr.shape}")
    if not 0 <= start < N:
        raise ValueError(f"start must index the path (0 to {N - 1}), got {start}")
    gains = None if servo is None else _servo_vector(model, servo)
    locked = tuple(deflection_modes(model, q, gravity_stiffness=gravity_stiffness)
                   for q in path)
    with_servo = None if gains is None else tuple(
        deflection_modes(model, q, servo=gains, gravity_stiffness=gravity_stiffness)
        for q in path)
    return ModesAlongPath(
        s=s_arr, q=path, locked=locked, servo=with_servo, s_label=s_label,
        locked_order=_track(locked, start) if track else None,
        servo_order=_track(with_servo, start) if track and with_servo is not None else None,
        start=start)


# ---- the elastic fields side by side ------------------------------------------------------------

#: Most postures a field comparison sweeps (each derives nothing, solves one small eigenproblem).
MAX_SWEEP = 2000


@dataclass(frozen=True, eq=False)
class FieldComparison:
    """Locked-joint frequencies of one arm in each elastic field over a sweep of one joint.

    Attributes
    ----------
    joint : str
        The swept joint.
    angles : numpy.ndarray, shape (N,)
        Its angles [rad]; the other joints at ``posture``.
    posture : numpy.ndarray, shape (n_joints,)
        The joint angles of the sweep's other joints [rad].
    frequencies_hz : Mapping[str, numpy.ndarray]
        Field name -> locked frequencies [Hz], shape (N, m), sorted at each angle.
    """

    joint: str
    angles: np.ndarray
    posture: np.ndarray
    frequencies_hz: dict[str, np.ndarray]

    def table(self) -> str:
        """One line per angle: each field's frequencies, and the first field's excess over the
        last [%] (cantilever over beam by default) for the modes both have (the lowest: a
        rod with mass in the beam field has more)."""
        names = list(self.frequencies_hz)
        first, last = self.frequencies_hz[names[0]], self.frequencies_hz[names[-1]]
        lines = [f"locked-joint frequencies [Hz] over {self.joint} ({' | '.join(names)} | "
                 f"{names[0]} / {names[-1]} - 1 [%])"]
        for i, angle in enumerate(self.angles):
            parts = [" ".join(f"{f:7.3f}" for f in self.frequencies_hz[n][i]) for n in names]
            both = min(first.shape[1], last.shape[1])
            excess = " ".join(f"{100.0 * (a / b - 1.0):+6.1f}" for a, b in
                              zip(first[i, :both], last[i, :both], strict=True))
            lines.append(f"{np.degrees(angle):8.2f} deg  " + "  |  ".join(parts)
                         + f"  |  {excess}")
        return "\n".join(lines)

    def plot(self, path: str | Path, *, force: bool = False) -> Path:
        """Frequency against the swept angle, one line style per field (paper Fig. 4 style).
        Writes a PNG (see :meth:`ModesAlongPath.plot` for the file rules); returns its path."""
        check_plot(path, force=force)
        fig, axes = new_figure(1, 1, (7.0, 4.2))
        ax = axes[0, 0]
        styles = ("-", "--", ":", "-.")
        for f_index, (name, freqs) in enumerate(self.frequencies_hz.items()):
            for k in range(freqs.shape[1]):
                ax.plot(np.degrees(self.angles), freqs[:, k], styles[f_index % len(styles)],
                        color=f"C{k % 10}", label=f"{name}, mode {k + 1}")
        ax.set_xlabel(f"{self.joint} [deg]")
        ax.set_ylabel("natural frequency, joints locked [Hz]")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, loc="best", ncol=2)
        ax.set_title("deflection modes: elastic fields compared")
        return write_plot(path, fig, force=force)


#: The default sweep of :func:`compare_fields`: this far either side of the joint's nominal
#: angle [rad], in this many postures.
SWEEP_HALF_WIDTH = math.radians(90.0)
SWEEP_POINTS = 37


def sweep_joint(arm: Arm) -> str:
    """The joint the frequency sweep turns: the last joint coordinate before the last elastic
    link (the elbow that sets the lever arm of the outer link on the inner ones; theta4 for
    ADAM), else the first joint coordinate. Raises :class:`ModesError` without one."""
    last = None
    for element in arm.chain:
        if isinstance(element, Joint) and element.is_coordinate and not element.is_prismatic:
            last = element.name
        elif isinstance(element, ElasticLink) and element is arm.elastic_links[-1]:
            break
    if last is None:
        revolute = [j.name for j in arm.joints if not j.is_prismatic]
        if not revolute:
            raise ModesError(f"{arm.name} has no revolute joint to sweep the modes over")
        last = revolute[0]
    return last


def sweep_angles(arm: Arm, joint: str) -> np.ndarray:
    """:data:`SWEEP_POINTS` angles [rad] of ``joint`` within :data:`SWEEP_HALF_WIDTH` of its
    nominal angle (the task's, else 0), inside its limits where it has them."""
    spec = next(j for j in arm.joints if j.name == joint)
    centre = float(arm.task.nominal.get(joint, 0.0))
    lo, hi = centre - SWEEP_HALF_WIDTH, centre + SWEEP_HALF_WIDTH
    if spec.lower is not None:
        lo = max(lo, spec.lower)
    if spec.upper is not None:
        hi = min(hi, spec.upper)
    return np.linspace(lo, hi, SWEEP_POINTS)


def compare_fields(arm: Any, joint: str, angles: Any, *, posture: Any = None,
                   fields: Sequence[str] = FIELDS) -> FieldComparison:
    """Locked-joint frequencies of ``arm`` with every elastic link in each of ``fields``
    (:func:`modelgen.model.fields.arm_with_field`), sweeping ``joint`` over ``angles`` [rad]
    with the other joints at ``posture`` [rad] (shape (n_joints,); default: the task's
    nominal posture, else 0), about the undeformed arm (deflections 0, gravity stiffness
    left out). Raises :class:`ModesError` for an unknown joint or a bad sweep, and what
    deriving the arm in a field raises (a chain the beam field does not cover)."""

    names = list(arm.joint_names)
    if joint not in names:
        raise ModesError(f"unknown joint {joint!r}; the arm's joints: {names}")
    sweep = np.asarray(angles, dtype=float).reshape(-1)
    if not 0 < sweep.size <= MAX_SWEEP or not np.all(np.isfinite(sweep)):
        raise ModesError(f"the sweep needs 1 to {MAX_SWEEP} finite angles, got {sweep.size}")
    if posture is None:
        theta = np.array([arm.task.nominal.get(n, 0.0) for n in names], dtype=float)
    else:
        theta = np.asarray(posture, dtype=float).reshape(-1)
        if theta.shape != (len(names),) or not np.all(np.isfinite(theta)):
            raise ModesError(f"posture: expected {len(names)} finite joint angles {names}")
    out: dict[str, np.ndarray] = {}
    for field in fields:
        model = derive(arm_with_field(arm, field))
        rows = []
        for angle in sweep:
            q = np.zeros(model.n)
            q[:len(names)] = theta
            q[names.index(joint)] = angle
            rows.append(deflection_modes(model, q).frequencies_hz)
        out[field] = _stack(rows)
    return FieldComparison(joint=joint, angles=sweep, posture=theta, frequencies_hz=out)
