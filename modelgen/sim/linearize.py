"""The sampled closed loop linearized about an experiment's operating point: is it stable?

The loop of :func:`modelgen.sim.simulate.simulate`: at every sample ``t_k`` the controller
reads ``y_k = [theta; e; f_n]`` and its state ``z_k`` (the integrators ``I_p`` (3), ``I_f``,
``I_e`` (m_f)), returns the command ``u_k`` and the next state; the command is held (zero-order
hold) while the plant ``xdot = f(x, u)``, ``x = [q; qd]`` (the velocity servo of Eq. 11 and
the wall in its rows), integrates one period ``T``. About a fixed point ``(x*, z*, u*)``::

    x_{k+1} = Phi x_k + Gamma u_k,     Phi = expm(A T),  Gamma = int_0^T expm(A s) ds B
    y_k     = C x_k                    (D = 0: the sensors read q only)
    u_k     = Dc y_k + Cc z_k + Dr r_k
    z_{k+1} = Bc y_k + Ac z_k + Br r_k,    r = [p_d; f_d]

with ``A, B, C`` the Jacobians of the plant's CasADi right-hand side and sensing
(:func:`modelgen.sim.plant_rhs.plant_equations`), ``Phi`` and ``Gamma`` from one exponential of the
augmented matrix ``[[A, B], [0, 0]] T``, and the controller's matrices the Jacobians of the
law's step on CasADi scalars (:mod:`modelgen.control.casadi_step`). The closed loop over
``[x; z]`` is ``[[Phi + Gamma Dc C, Gamma Cc], [Bc C, Ac]]``; it is stable when its spectral
radius is below 1, the margin being ``1 - radius``.

Integrators that cannot act (their gain zero: ``K_ti = 0``, ``K_fi = 0``, ``K_p = 0``, or the
component of ``I_p`` along the wall's normal, which the projection removes) are the controller
state that is unobservable in the command; each is an eigenvalue 1 that never reaches the
plant, so they are left out (named in :attr:`Linearization.inert_states`) and the verdict is
that of the loop they cannot touch.

The operating point (:func:`operating_point`) is the fixed point of the loop under the
experiment's references at its end (``t = duration``; a ramp still under way then is held at
that value, so the point is a fixed point of the loop with the reference held): the static
equations of the plant, ``qd = 0`` and ``g + dV_e/dq - J^T F_wall = L Lambda u(q, z)``, with
the command of the law at rest, and the integrators that act at rest (their increment zero),
solved by SciPy's ``hybr`` from the experiment's initial posture (or a given guess, e.g. the end
state of a run). The contact there: the wall's penalty spring ``k_e`` while the end-effector
presses (penetration > 0); friction in the model's linear band: at rest the tangential speed
is zero, below the band ``v_b``, where the smooth Coulomb law is ``F_f = -(mu f_n / v_b) v_t``
exactly, so the wall acts as a tangential damper of ``mu f_n / v_b`` [N s/m] and holds no
static tangential force. (The model has no stiction: a stuck contact is this band's creep.) The
linear loop is valid while the tangential speed stays below ``v_b``; a transient above it
meets less damping (Coulomb's constant force), so the linear decay rates are those of the
last, small oscillations.

The drive must be the velocity servo (or free); the ideal servo's velocity jump at each
sample is not covered.
"""

from __future__ import annotations

import dataclasses
import io
import math
import time
import weakref
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np
from scipy import linalg, optimize

from ..analysis.constraint import Constraint
from ..control import ControllerState, ReferenceController
from ..control.casadi_step import casadi_step
from ..errors import ModelgenError
from ..model.arm import Arm, load_arm
from ..model.derive import Model
from ..output import OutputFolder
from ..pipeline import Pipeline, build_pipeline
from .drive import Drive, DriveKind
from .equilibrium import static_residual
from .experiment_data import Experiment
from .experiment_file import load_experiments
from .experiments import initial_state
from .plant_rhs import plant_equations, plant_parameters
from .wall import Wall

#: The files :meth:`Linearization.save` writes.
LINEAR_FILES = ("linear.npz", "linear.mat")
#: Below this (relative to the largest singular value, and at least absolutely) a direction
#: of the controller state is unobservable in the command.
OBSERVABILITY_TOLERANCE = 1e-9
#: A spectral radius within this of 1 is marginal (an eigenvalue on the unit circle: a
#: direction of fixed points, e.g. an integrator that balances a proportional loop): not
#: asymptotically stable.
MARGINAL_TOLERANCE = 1e-6
#: The fixed point's residual must fall below this (scaled: torques [N m], deflection rows
#: divided by their stiffness [m], integrator rates [per s]).
FIXED_POINT_TOLERANCE = 1e-8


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
    states left out (see the module docstring).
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


# ---- the plant ---------------------------------------------------------------------------


_PLANT_LINEAR: weakref.WeakKeyDictionary[Model, ca.Function] = weakref.WeakKeyDictionary()


def _plant_function(model: Model) -> ca.Function:
    """``(x, p) -> (xdot, A, B, y, C)`` of the velocity-servo plant, built once per model."""
    found = _PLANT_LINEAR.get(model)
    if found is not None:
        return found
    eq = plant_equations(model, False)
    u = eq.p[:model.n_joints]
    y = ca.vertcat(eq.q, eq.normal_force)
    fn = ca.Function("modelgen_plant_linear", [eq.x, eq.p],
                     [eq.ode, eq.jac_x, ca.jacobian(eq.ode, u), y, ca.jacobian(y, eq.x)],
                     ["x", "p"], ["xdot", "A", "B", "y", "C"])
    _PLANT_LINEAR[model] = fn
    return fn


def _check_drive(drive: Drive) -> None:
    if drive.kind is DriveKind.IDEAL:
        raise LinearizationError("drive.type: ideal: the linearization covers the velocity "
                                 "servo (Eq. 11) and the free drive, not the ideal servo's "
                                 "velocity jump at each sample")


def plant_linearization(model: Model, wall: Wall | None, drive: Drive, x: Any, u: Any
                        ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The continuous plant's ``A`` (2n, 2n), ``B`` (2n, n_j), ``C`` (n + 1, 2n), ``D``
    (n + 1, n_j) at the state ``x = [q; qd]`` and command ``u`` (n_j,) [rad/s]; outputs
    ``[q; f_n]``. The velocity-servo or free drive only."""
    _check_drive(drive)
    p = plant_parameters(model, wall, drive)
    p[:model.n_joints] = np.asarray(u, dtype=float).reshape(-1)
    out = _plant_function(model)(np.asarray(x, dtype=float).reshape(-1), p)
    A, B, C = (np.array(out[i], dtype=float) for i in (1, 2, 4))
    return A, B, C, np.zeros((C.shape[0], B.shape[1]))


def discretize(A: np.ndarray, B: np.ndarray, period: float) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order-hold discretization over ``period`` [s]: ``Phi = expm(A T)`` and
    ``Gamma = int_0^T expm(A s) ds B`` from one exponential of ``[[A, B], [0, 0]] T``."""
    nx, nu = B.shape
    M = np.zeros((nx + nu, nx + nu))
    M[:nx, :nx], M[:nx, nx:] = A, B
    E = linalg.expm(M * period)
    return E[:nx, :nx], E[:nx, nx:]


# ---- the controller ----------------------------------------------------------------------


def controller_state_names(law: Any) -> tuple[str, ...]:
    """The names of the controller's state: ``I_p_x``, ``I_p_y``, ``I_p_z``, ``I_f``, then
    ``I_e_<free deflection>``."""
    defl = law.model.deflection_names
    return ("I_p_x", "I_p_y", "I_p_z", "I_f",
            *(f"I_e_{defl[i]}" for i in law.free_deflection_index))


def _split_state(z: np.ndarray) -> ControllerState:
    return ControllerState(np.array(z[:3], dtype=float), float(z[3]),
                           np.array(z[4:], dtype=float), False)


@dataclass(frozen=True)
class _ControllerJacobians:
    u: np.ndarray           # (nj,)
    z_next: np.ndarray      # (nz,)
    Du_y: np.ndarray        # (nj, ny)
    Du_z: np.ndarray        # (nj, nz)
    Du_r: np.ndarray        # (nj, 4)
    Dz_y: np.ndarray        # (nz, ny)
    Dz_z: np.ndarray        # (nz, nz)
    Dz_r: np.ndarray        # (nz, 4)




_LINEAR_STEPS: weakref.WeakKeyDictionary[Any, ca.Function] = weakref.WeakKeyDictionary()


def _controller_function(law: Any) -> ca.Function:
    """``(y, z, r, t) -> (u, z+, du/dy, du/dz, du/dr, dz+/dy, dz+/dz, dz+/dr)``."""
    cached = _LINEAR_STEPS.get(law)
    if cached is not None:
        return cached
    step = casadi_step(law)
    f, sizes = step.function, step.sizes
    nj, m, mf = sizes["theta"], sizes["e"], sizes["I_e"]
    y = ca.SX.sym("y", nj + m + 1)
    z = ca.SX.sym("z", 4 + mf)
    r = ca.SX.sym("r", 4)
    t = ca.SX.sym("t")
    u, ip, i_f, ie = f(y[:nj], y[nj:nj + m], y[nj + m], r[:3], r[3], t, z[:3], z[3], z[4:], 0)
    zn = ca.vertcat(ip, i_f, ie)
    jac = ca.Function("linear_step", [y, z, r, t],
                      [u, zn, ca.jacobian(u, y), ca.jacobian(u, z), ca.jacobian(u, r),
                       ca.jacobian(zn, y), ca.jacobian(zn, z), ca.jacobian(zn, r)])
    _LINEAR_STEPS[law] = jac
    return jac


def controller_jacobians(law: Any, y: Any, z: Any, r: Any, t: float) -> _ControllerJacobians:
    """The law's step and its Jacobians at the measurement ``y = [theta; e; f_n]``, state
    ``z``, references ``r = [p_d; f_d]`` and time ``t`` [s] (not saturated)."""
    out = _controller_function(law)(np.asarray(y, dtype=float), np.asarray(z, dtype=float),
                                    np.asarray(r, dtype=float), float(t))
    arr = [np.array(o, dtype=float) for o in out]
    return _ControllerJacobians(arr[0].reshape(-1), arr[1].reshape(-1), *arr[2:])


def observable_basis(Az: np.ndarray, Cz: np.ndarray, names: tuple[str, ...]
                     ) -> tuple[np.ndarray, tuple[str, ...], tuple[str, ...]]:
    """The controller-state directions that reach the command: rows ``V`` (r, nz), orthonormal,
    spanning the observable subspace of ``(Az, Cz)``, their names, and the names of the
    states left out. A coordinate direction in that subspace keeps its state's name."""
    nz = Az.shape[0]
    if nz == 0:
        return np.zeros((0, 0)), (), ()
    blocks, power = [], Cz.copy()
    for _ in range(nz):
        blocks.append(power)
        power = power @ Az
    obs = np.vstack(blocks)
    _, s, vh = np.linalg.svd(obs)
    tol = OBSERVABILITY_TOLERANCE * max(1.0, float(s[0]) if s.size else 0.0)
    rank = int(np.sum(s > tol))
    V = vh[:rank]
    proj = V.T @ V
    coordinate = [i for i in range(nz) if np.linalg.norm(proj[:, i] - np.eye(nz)[:, i]) < 1e-9]
    if len(coordinate) == rank:
        V = np.eye(nz)[coordinate]
        kept = tuple(names[i] for i in coordinate)
        inert = tuple(n for i, n in enumerate(names) if i not in coordinate)
    else:
        kept = tuple(_combination(row, names) for row in V)
        inert = tuple(_combination(row, names) for row in _complement(V, nz))
    return V, kept, inert


def _combination(row: np.ndarray, names: tuple[str, ...]) -> str:
    """A direction of the controller state as text, e.g. ``0.707 I_e_dz3 - 0.707 I_e_dz5``
    (terms below 1e-3 left out)."""
    row = row * (1.0 if row[np.argmax(np.abs(row))] > 0 else -1.0)
    terms = [(c, n) for c, n in zip(row, names, strict=True) if abs(c) >= 1e-3]
    text = " ".join(f"{'-' if c < 0 else '+'} {abs(c):.3g} {n}" for c, n in terms)
    return text[2:] if text.startswith("+ ") else text


# ---- the operating point -----------------------------------------------------------------


def _experiment_with(experiment: Experiment, period: float | None) -> Experiment:
    return experiment if period is None else dataclasses.replace(experiment, period=period)


def operating_point(pipe: Pipeline, law: Any, experiment: Experiment, *,
                    guess: Any = None) -> OperatingPoint:
    """The loop's fixed point under the references at ``t = experiment.duration`` (see the
    module docstring), from ``guess`` (q (n,)) or the experiment's initial posture. Raises
    :class:`LinearizationError` when none is found or the controller saturates there."""
    model, wall = pipe.model, experiment.wall
    if law.constraint.is_rheonomous:
        raise LinearizationError("task.constraint: a moving constraint (it depends on t) has "
                                 "no fixed point to linearize about")
    _check_drive(experiment.drive)
    nj, n = model.n_joints, model.n
    state0 = initial_state(model, experiment)
    q0 = state0.q if guess is None else np.asarray(guess, dtype=float).reshape(n)
    reference = experiment.reference.resolve(model.end_effector_position(state0.q))
    t_end = float(experiment.duration)
    p_d, f_d = reference.p_d(t_end), float(reference.f_d(t_end))
    r = np.r_[p_d, f_d]
    servo = experiment.drive.gain_vector(model)
    names = controller_state_names(law)
    nz = len(names)
    controller = ReferenceController(law)

    def sense(q: np.ndarray) -> tuple[np.ndarray, float]:
        p = model.end_effector_position(q)
        return p, (wall.normal_force(p) if wall is not None else 0.0)

    def y_of(q: np.ndarray) -> np.ndarray:
        return np.r_[q, sense(q)[1]]

    jac0 = controller_jacobians(law, y_of(q0), np.zeros(nz), r, t_end)
    V, _, _ = observable_basis(jac0.Dz_z, jac0.Du_z, names)
    W = _complement(V, nz)
    K = np.diag(model.stiffness_matrix(q0))
    scale = np.ones(n)
    scale[nj:] = np.where(K[nj:] > 0, 1.0 / np.maximum(K[nj:], 1e-300), 1.0)
    period = law.gains.period

    def step(q: np.ndarray, z: np.ndarray) -> tuple[Any, ControllerState]:
        _, f_n = sense(q)
        return controller.compute(_split_state(z), t_end, q[:nj], q[nj:], f_n, p_d, f_d)

    def residual(v: np.ndarray) -> np.ndarray:
        q, z = v[:n], v[n:]
        result, nxt = step(q, z)
        res = static_residual(model, wall, q, lambda _q: servo * result.theta_dot_com) * scale
        z_next = np.r_[nxt.I_p, nxt.I_f, nxt.I_e]
        return np.r_[res, V @ (z_next - z) / period, W @ z]

    v, res, message = np.r_[q0, np.zeros(nz)], math.inf, ""
    # hybr first; Levenberg-Marquardt where hybr stalls (a family of fixed points makes the
    # equations' Jacobian singular)
    for method in ("hybr", "lm"):
        sol = optimize.root(residual, v if math.isfinite(res) else np.r_[q0, np.zeros(nz)],
                            method=method, tol=1e-12)
        if np.all(np.isfinite(sol.x)):
            trial = float(np.linalg.norm(residual(sol.x)))
            if trial < res:
                v, res = sol.x, trial
        message = " ".join(str(sol.message).split())
        if res <= FIXED_POINT_TOLERANCE:
            break
    if res > FIXED_POINT_TOLERANCE:
        raise LinearizationError(f"experiments.{experiment.name}: no fixed point of the loop "
                                 f"near the {'guess' if guess is not None else 'initial posture'}"
                                 f" ({message}; residual {res:.3g})")
    q, z = v[:n], v[n:]
    result, _ = step(q, z)
    if result.status < 0:
        raise LinearizationError(f"experiments.{experiment.name}: the controller refuses the "
                                 f"fixed point (status {result.status})")
    u = result.theta_dot_com
    limit = np.asarray(law.gains.theta_dot_limit, dtype=float)
    if np.any(np.abs(u) >= limit):
        raise LinearizationError(f"experiments.{experiment.name}: the command saturates at "
                                 "the fixed point (theta_dot_limit); the loop is not linear "
                                 "there")
    p, f_n = sense(q)
    return OperatingPoint(q=q, z=z, u=u, p=p, f_n=f_n, p_d=p_d, f_d=f_d, t=t_end,
                          residual=res, regime=_regime(wall, f_n))


def _complement(V: np.ndarray, nz: int) -> np.ndarray:
    """Orthonormal rows spanning the complement of the rows of ``V`` (r, nz)."""
    if nz == 0:
        return np.zeros((0, 0))
    if V.shape[0] == 0:
        return np.eye(nz)
    _, _, vh = np.linalg.svd(V, full_matrices=True)
    return vh[V.shape[0]:]


def _regime(wall: Wall | None, f_n: float) -> str:
    if wall is None:
        return "no wall"
    if f_n <= 0.0:
        return "off the wall: the wall does not enter the linear plant"
    text = f"in contact: f_n = {f_n:.4g} N, the wall's spring k_e = {wall.stiffness:g} N/m"
    if wall.friction > 0:
        damper = wall.friction * f_n / wall.friction_band
        text += (f"; friction in its linear band (at rest v_t = 0 < {wall.friction_band:g} "
                 f"m/s): a tangential damper mu f_n / v_b = {damper:.4g} N s/m")
    return text


# ---- the whole loop ----------------------------------------------------------------------


def linearize_experiment(pipe: Pipeline, experiment: Experiment, *,
                         overrides: Mapping[str, Any] | None = None,
                         guess: Any = None) -> Linearization:
    """Linearize the sampled loop of ``experiment`` on ``pipe`` (see the module docstring),
    with the experiment's gain overrides and ``overrides`` on top (``period`` [s] sets the
    controller's period and the sample period together, as a sweep does)."""
    start = time.perf_counter()
    gains = {**experiment.resolved_gains(pipe.decomposition.free_deflections),
             **dict(overrides or {})}
    period = gains.get("period")
    experiment = _experiment_with(experiment, None if period is None else float(period))
    law = pipe.law.with_overrides(gains)
    model = pipe.model
    n = model.n
    op = operating_point(pipe, law, experiment, guess=guess)
    x = np.r_[op.q, np.zeros(n)]
    A, B, C, D = plant_linearization(model, experiment.wall, experiment.drive, x, op.u)
    T = float(experiment.period)
    Phi, Gamma = discretize(A, B, T)
    names = controller_state_names(law)
    r = np.r_[op.p_d, op.f_d]
    jac = controller_jacobians(law, np.r_[op.q, op.f_n], op.z, r, op.t)
    if np.max(np.abs(jac.u - op.u)) > 1e-9 * max(1.0, float(np.max(np.abs(op.u)))):
        raise LinearizationError("the CasADi form of the control step disagrees with the "
                                 "reference implementation at the fixed point")
    V, kept, inert = observable_basis(jac.Dz_z, jac.Du_z, names)
    Ac, Bc, Br = V @ jac.Dz_z @ V.T, V @ jac.Dz_y, V @ jac.Dz_r
    Cc, Dc, Dr = jac.Du_z @ V.T, jac.Du_y, jac.Du_r
    nr = len(kept)
    N = 2 * n + nr
    cl = np.zeros((N, N))
    cl[:2 * n, :2 * n] = Phi + Gamma @ Dc @ C
    cl[:2 * n, 2 * n:] = Gamma @ Cc
    cl[2 * n:, :2 * n] = Bc @ C
    cl[2 * n:, 2 * n:] = Ac
    cl_in = np.vstack([Gamma @ Dr, Br])
    cl_out = np.hstack([C, np.zeros((C.shape[0], nr))])
    coords = tuple(model.coordinates)
    state_names = coords + tuple(f"{c}_dot" for c in coords)
    gains_used = {k: getattr(law.gains, k) for k in ("period", "K_tp", "K_ti", "K_fp", "K_fi",
                                                      "K_v", "K_p")}
    return Linearization(
        arm=model.arm.name, experiment=experiment.name, period=T, state_names=state_names,
        input_names=tuple(f"{j}_com" for j in model.joint_names),
        output_names=coords + ("f_n",), A=A, B=B, C=C, D=D, Phi=Phi, Gamma=Gamma,
        controller_state_names=kept, inert_states=inert, Ac=Ac, Bc=Bc, Br=Br, Cc=Cc, Dc=Dc,
        Dr=Dr, closed_loop=cl, closed_loop_input=cl_in, closed_loop_output=cl_out,
        closed_loop_names=state_names + kept, eigenvalues=np.linalg.eigvals(cl),
        operating_point=op, gains=gains_used, seconds=time.perf_counter() - start)


def experiment_named(arm: Arm, name: str, experiments: str | Path | None = None
                     ) -> Experiment:
    """The experiment ``name`` of the experiments file ``experiments`` (default:
    ``<arm>-experiments.yaml`` beside the arm file), the wall's plane from the arm's task.
    Raises :class:`~modelgen.errors.ModelgenError` naming the file when there is none."""
    from .reproduce import experiments_file

    if experiments is None:
        if arm.source is None:
            raise LinearizationError("experiments: give the experiments file (the arm was "
                                     "not read from a file)")
        experiments = experiments_file(arm.source)
    found = load_experiments(experiments, constraint=Constraint.from_task(arm.task,
                                                                          arm.source))
    if name not in found:
        raise ModelgenError(f"{experiments}: no experiment named {name}; known: "
                            f"{', '.join(found)}")
    return found[name]


def linearize(arm: Pipeline | Arm | str | Path, experiment: str | Experiment, *,
              experiments: str | Path | None = None,
              overrides: Mapping[str, Any] | None = None, guess: Any = None
              ) -> Linearization:
    """Linearize the sampled closed loop of an experiment about its fixed point.

    ``arm`` is an arm file or :class:`~modelgen.model.arm.Arm` (derived and decomposed here)
    or a built :class:`Pipeline`; ``experiment`` a name in ``experiments`` (default:
    ``<arm>-experiments.yaml`` beside the arm file, see :func:`experiment_named`) or an
    :class:`Experiment`; ``overrides`` gains on top of the experiment's (``K_v``, ``period``
    ...); ``guess`` a starting q (n,) for the fixed point (default: the experiment's initial
    posture). Returns a :class:`Linearization`."""
    if isinstance(arm, Pipeline):
        arm_data = arm.arm
    else:
        arm_data = arm if isinstance(arm, Arm) else load_arm(arm)
    if not isinstance(experiment, Experiment):
        experiment = experiment_named(arm_data, experiment, experiments)
    pipe = arm if isinstance(arm, Pipeline) else build_pipeline(arm_data)
    return linearize_experiment(pipe, experiment, overrides=overrides, guess=guess)


__all__ = ["FIXED_POINT_TOLERANCE", "LINEAR_FILES", "MARGINAL_TOLERANCE", "Linearization",
           "LinearizationError", "OperatingPoint", "Pole", "controller_jacobians",
           "controller_state_names", "discretize", "experiment_named", "linearize",
           "linearize_experiment",
           "observable_basis", "operating_point", "plant_linearization"]
