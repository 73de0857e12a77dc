"""The result of :mod:`modelgen.sim.linearize`: the operating point, the closed-loop poles and
the linearized plant, controller and sampled loop of one experiment, with their verdict, their
table and their files (``linear.npz``, ``linear.mat``)."""

from __future__ import annotations

import io
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ModelgenError
from ..output import OutputFolder

#: The files :meth:`Linearization.save` writes.
LINEAR_FILES = ("linear.npz", "linear.mat")
#: A spectral radius within this of 1 is marginal (an eigenvalue on the unit circle: a
#: direction of fixed points, e.g. an integrator that balances a proportional loop): not
#: asymptotically stable.
MARGINAL_TOLERANCE = 1e-6


class LinearizationError(ModelgenError):
    """The loop cannot be linearized as asked (an unsupported drive, no fixed point, a
    controller that saturates or refuses there)."""


@dataclass(frozen=True)
class OperatingPoint:
    """The fixed point of the loop: ``q`` (n,) [rad, m] with ``qd = 0``; the controller's
    state ``z`` ([I_p (3) [m s], I_f [N s], I_e (m_f) [m s]]); the held command ``u`` (n_j,)
    [rad/s]; the end-effector position ``p`` (3,) [m] and contact force ``f_n`` [N]; the
    references ``p_d`` (3,) [m], ``f_d`` [N] at the controller's time ``t`` [s]; the scaled
    residual of the fixed-point equations; ``regime``, the contact and friction in words."""

    q: np.ndarray
    z: np.ndarray
    u: np.ndarray
    p: np.ndarray
    f_n: float
    p_d: np.ndarray
    f_d: float
    t: float
    residual: float
    regime: str


@dataclass(frozen=True)
class Pole:
    """One closed-loop eigenvalue ``z`` of the sampled loop and its equivalent continuous pole
    ``s = log(z) / T``: ``magnitude`` |z|, ``frequency`` |s| / 2 pi [Hz] (undamped natural
    frequency), ``damping`` -Re(s) / |s| [-], ``decay_rate`` -Re(s) = -ln|z| / T [1/s]."""

    eigenvalue: complex
    magnitude: float
    frequency: float
    damping: float
    decay_rate: float


@dataclass(frozen=True, eq=False)
class Linearization:
    """The linearized plant, controller and sampled closed loop of one experiment.

    Plant (continuous, states ``state_names`` = ``[q; qd]``, inputs ``input_names`` the joint
    velocity commands [rad/s], outputs ``output_names`` = ``[q; f_n]``): ``A`` (nx, nx), ``B``
    (nx, nj), ``C`` (ny, nx), ``D`` (ny, nj); discrete over ``period`` [s] with the command
    held: ``Phi``, ``Gamma`` (``C``, ``D`` unchanged). Controller (discrete, states
    ``controller_state_names``, the integrators that act): ``Ac``, ``Bc`` (by ``y``), ``Br``
    (by ``r = [p_d; f_d]``), ``Cc``, ``Dc``, ``Dr``. Closed loop over ``closed_loop_names`` =
    ``[x; z]``: ``closed_loop`` (N, N) with ``closed_loop_input`` (N, 4) from ``r`` and
    ``closed_loop_output`` (ny, N); ``eigenvalues`` (N,). ``inert_states`` are the controller
    states left out (see :mod:`modelgen.sim.linearize`).
    """

    arm: str
    experiment: str
    period: float
    state_names: tuple[str, ...]
    input_names: tuple[str, ...]
    output_names: tuple[str, ...]
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    Phi: np.ndarray
    Gamma: np.ndarray
    controller_state_names: tuple[str, ...]
    inert_states: tuple[str, ...]
    Ac: np.ndarray
    Bc: np.ndarray
    Br: np.ndarray
    Cc: np.ndarray
    Dc: np.ndarray
    Dr: np.ndarray
    closed_loop: np.ndarray
    closed_loop_input: np.ndarray
    closed_loop_output: np.ndarray
    closed_loop_names: tuple[str, ...]
    eigenvalues: np.ndarray
    operating_point: OperatingPoint
    gains: Mapping[str, Any] = field(default_factory=dict)
    seconds: float = 0.0

    @property
    def spectral_radius(self) -> float:
        """max |eigenvalue| of the closed loop [-]."""
        return float(np.max(np.abs(self.eigenvalues))) if self.eigenvalues.size else 0.0

    @property
    def stable(self) -> bool:
        """Whether the sampled loop is asymptotically stable: spectral radius below
        ``1 - MARGINAL_TOLERANCE``."""
        return self.spectral_radius < 1.0 - MARGINAL_TOLERANCE

    @property
    def marginal(self) -> bool:
        """Whether the spectral radius is 1 within :data:`MARGINAL_TOLERANCE`."""
        return abs(self.spectral_radius - 1.0) <= MARGINAL_TOLERANCE

    @property
    def margin(self) -> float:
        """``1 - spectral radius`` (negative: unstable)."""
        return 1.0 - self.spectral_radius

    def poles(self) -> list[Pole]:
        """The closed-loop poles, one of each conjugate pair, by magnitude (largest first)."""
        out = []
        for lam in self.eigenvalues:
            if lam.imag < -1e-12 * max(1.0, abs(lam)):
                continue
            out.append(_pole(complex(lam), self.period))
        return sorted(out, key=lambda p: (-p.magnitude, p.frequency))

    def verdict(self) -> str:
        """``stable (margin ...)`` or ``unstable (...)`` in words."""
        rho = self.spectral_radius
        if self.stable:
            return f"stable: spectral radius {rho:.6f} < 1 (margin {self.margin:.3g})"
        if self.marginal:
            return (f"unstable (marginal): spectral radius {rho:.9f}, 1 within "
                    f"{MARGINAL_TOLERANCE:g}: an eigenvalue on the unit circle, a direction "
                    "of fixed points the loop does not restore")
        return f"unstable: spectral radius {rho:.6f} > 1 (exceeds 1 by {-self.margin:.3g})"

    def table(self, limit: int | None = None) -> str:
        """The poles as text: |z|, frequency [Hz], damping ratio, decay rate [1/s]."""
        lines = [f"{'|z|':>10} {'f [Hz]':>10} {'zeta':>9} {'decay [1/s]':>12}  eigenvalue z"]
        poles = self.poles()
        for p in poles[:limit]:
            z = p.eigenvalue
            zs = f"{z.real:+.6f}" + (f" {z.imag:+.6f}j" if abs(z.imag) > 0 else "")
            lines.append(f"{p.magnitude:10.6f} {p.frequency:10.3f} {p.damping:9.4f} "
                         f"{p.decay_rate:12.4f}  {zs}")
        if limit is not None and len(poles) > limit:
            lines.append(f"... {len(poles) - limit} more")
        return "\n".join(lines)

    def to_control(self, which: str = "closed_loop") -> Any:
        """A :class:`control.StateSpace` (python-control, the ``linear`` extra): ``closed_loop``
        (discrete, dt = period, inputs r = [p_d; f_d], outputs y), ``plant`` (continuous) or
        ``discrete_plant`` (dt = period)."""
        try:
            import control
        except ImportError:  # pragma: no cover - the optional extra
            raise ModelgenError("to_control needs python-control: pip install "
                                "'modelgen[linear]'") from None
        if which == "closed_loop":
            n_out = self.closed_loop_output.shape[0]
            return control.ss(self.closed_loop, self.closed_loop_input,
                              self.closed_loop_output,
                              np.zeros((n_out, self.closed_loop_input.shape[1])), self.period)
        if which == "plant":
            return control.ss(self.A, self.B, self.C, self.D)
        if which == "discrete_plant":
            return control.ss(self.Phi, self.Gamma, self.C, self.D, self.period)
        raise ModelgenError(f"to_control: which must be closed_loop, plant or "
                            f"discrete_plant, got {which!r}")

    def arrays(self) -> dict[str, Any]:
        """Everything :meth:`save` writes, by name: the plant continuous (``A, B, C, D``) and
        discrete (``Ad = Phi``, ``Bd = Gamma``, ``Cd = C``, ``Dd = D``), the controller, the
        closed loop, its eigenvalues and spectral radius, the names, the operating point
        and the gains (``gain_<name>``)."""
        op = self.operating_point
        names = {k: np.array(v, dtype=str) for k, v in (
            ("state_names", self.state_names), ("input_names", self.input_names),
            ("output_names", self.output_names),
            ("controller_state_names", self.controller_state_names),
            ("inert_states", self.inert_states), ("closed_loop_names", self.closed_loop_names))}
        return {"A": self.A, "B": self.B, "C": self.C, "D": self.D, "Phi": self.Phi,
                "Gamma": self.Gamma, "Ad": self.Phi, "Bd": self.Gamma, "Cd": self.C,
                "Dd": self.D, "Ac": self.Ac, "Bc": self.Bc, "Br": self.Br,
                "Cc": self.Cc, "Dc": self.Dc, "Dr": self.Dr, "closed_loop": self.closed_loop,
                "closed_loop_input": self.closed_loop_input,
                "closed_loop_output": self.closed_loop_output,
                "eigenvalues": self.eigenvalues, "spectral_radius": self.spectral_radius,
                "period": self.period, "q_op": op.q, "z_op": op.z, "u_op": op.u,
                "f_n_op": op.f_n, "p_op": op.p, "p_d": op.p_d, "f_d": op.f_d, **names,
                **{f"gain_{k}": np.asarray(v, dtype=float) for k, v in self.gains.items()}}

    def files(self) -> dict[str, bytes]:
        """``linear.npz`` (NumPy) and ``linear.mat`` (MATLAB, via scipy.io.savemat) as bytes."""
        from scipy import io as sio

        arrays = self.arrays()
        npz = io.BytesIO()
        np.savez(npz, **arrays)
        mat = io.BytesIO()
        sio.savemat(mat, {k: (np.array(v, dtype=object) if isinstance(v, np.ndarray)
                              and v.dtype.kind == "U" else v) for k, v in arrays.items()},
                    do_compression=True)
        return {"linear.npz": npz.getvalue(), "linear.mat": mat.getvalue()}

    def save(self, folder: str | Path, *, force: bool = False) -> list[Path]:
        """Write :data:`LINEAR_FILES` into ``folder`` under the rules of
        :class:`~modelgen.output.OutputFolder` (never over a file modelgen did not write,
        unless ``force``). Returns the paths."""
        return OutputFolder(folder, force=force).write(self.files())


def _pole(lam: complex, period: float) -> Pole:
    mag = abs(lam)
    if mag == 0.0:
        return Pole(lam, 0.0, math.inf, 1.0, math.inf)
    s = np.log(lam) / period
    wn = abs(s)
    return Pole(lam, mag, wn / (2 * math.pi), (-s.real / wn) if wn > 0 else 1.0, -s.real)


__all__ = ["LINEAR_FILES", "MARGINAL_TOLERANCE", "Linearization", "LinearizationError",
           "OperatingPoint", "Pole"]
