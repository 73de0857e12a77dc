"""Modes along a path of configurations, each mode followed through crossings by its shape.

:func:`modes_along` runs :func:`modelgen.analysis.modes.deflection_modes` (joints locked, and
with the servo when gains are given) at each configuration; :class:`ModesAlongPath` holds the
results as path arrays and draws them.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..figures import check_plot, new_figure, write_plot
from ..model.derive import Model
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
        its shape to the previous configuration's (the modal assurance criterion); column
        ``k`` is the ``k``-th lowest mode at the first configuration. Without tracking the
        orders are the identity (columns sorted by frequency at every configuration).
    """

    s: np.ndarray
    q: np.ndarray
    locked: tuple[Modes, ...]
    servo: tuple[Modes, ...] | None
    s_label: str = "path parameter"
    locked_order: tuple[np.ndarray, ...] | None = None
    servo_order: tuple[np.ndarray, ...] | None = None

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
        ax.set_title("deflection modes along the path")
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


def _track(modes: Sequence[Modes]) -> tuple[np.ndarray, ...]:
    """Follow each mode along a path by its shape (see :class:`ModesAlongPath`)."""
    from scipy.optimize import linear_sum_assignment

    orders: list[np.ndarray] = []
    previous: np.ndarray | None = None
    for m in modes:
        phi = m.shape_matrix().astype(complex)
        if previous is None or previous.shape[1] != phi.shape[1]:
            order = np.arange(m.n_modes)  # start, or a change in the number of modes: restart
        else:
            norms = np.outer(np.linalg.norm(previous, axis=0), np.linalg.norm(phi, axis=0))
            mac = np.abs(previous.conj().T @ phi) ** 2 / np.maximum(norms, 1e-300) ** 2
            rows, cols = linear_sum_assignment(-mac)
            order = cols[np.argsort(rows)]
        orders.append(order)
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
                track: bool = True) -> ModesAlongPath:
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
    gains = None if servo is None else _servo_vector(model, servo)
    locked = tuple(deflection_modes(model, q, gravity_stiffness=gravity_stiffness)
                   for q in path)
    with_servo = None if gains is None else tuple(
        deflection_modes(model, q, servo=gains, gravity_stiffness=gravity_stiffness)
        for q in path)
    return ModesAlongPath(
        s=s_arr, q=path, locked=locked, servo=with_servo, s_label=s_label,
        locked_order=_track(locked) if track else None,
        servo_order=_track(with_servo) if track and with_servo is not None else None)
