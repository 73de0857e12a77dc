"""The control step as a CasADi function, for differentiation (the law of
:mod:`modelgen.control.step` on SX scalars).

:func:`casadi_step` runs :func:`~modelgen.control.step.control_step` once on a backend whose
scalars are CasADi ``SX`` (the model's kinematics and rigid dynamics are its CasADi
functions, the constraint's gradient its canonical texts evaluated on SX) and wraps the result
as a :class:`casadi.Function` of the measured signals, the references and the controller's
state. Its value is the reference implementation's (the refusals excepted: a refused step is
not differentiable); its Jacobians, by automatic differentiation, are the linear controller of
:mod:`modelgen.sim.linearize`. Conditions (saturation, integrator clamps, damping of the
pseudo-inverses) become ``if_else``, ``fmin`` and ``fmax``, whose derivatives are those of
the branch taken.
"""

from __future__ import annotations

import math
import weakref
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import casadi as ca

from . import step
from .law import ControlLaw

#: The elementary functions of a constraint as CasADi functions (the names of
#: :data:`modelgen.model.expression_text.FUNCTION_NAMES`, as SymPy's printer names them).
_CASADI_FUNCTIONS: dict[str, Any] = {
    "sin": ca.sin, "cos": ca.cos, "tan": ca.tan, "exp": ca.exp, "log": ca.log,
    "sqrt": ca.sqrt, "Abs": ca.fabs, "abs": ca.fabs, "asin": ca.asin, "acos": ca.acos,
    "atan": ca.atan, "sinh": ca.sinh, "cosh": ca.cosh, "tanh": ca.tanh, "sign": ca.sign,
    "pi": math.pi, "E": math.e}

#: The inputs of :func:`casadi_step`'s function, in order, with their sizes as functions of
#: (n_joints, m deflections, m_f free deflections).
STEP_INPUTS = ("theta", "e", "f_n", "p_d", "f_d", "t", "I_p", "I_f", "I_e", "saturated")
#: Its outputs, in order.
STEP_OUTPUTS = ("theta_dot_com", "next_I_p", "next_I_f", "next_I_e")


class CasadiStepBackend:
    """The law's backend (:class:`~modelgen.control.step.StepBackend`) on CasADi SX scalars."""

    def __init__(self, law: ControlLaw):
        self.law = law
        f = law.model.functions
        self._position, self._jacobian = f["end_effector_position"], f["end_effector_jacobian"]
        self._mass, self._gravity = f["mass_matrix"], f["gravity_vector"]
        _, parts = law.constraint.functions(_CASADI_FUNCTIONS, [_CASADI_FUNCTIONS])
        self._gradient = lambda *a: [part(*a) for part in parts]

    def kinematics(self, theta: list, e: list) -> tuple[ca.SX, ca.SX]:
        q = ca.vertcat(*theta, *e)
        nj = self.law.model.n_joints
        return self._position(q), self._jacobian(q)[:, :nj]

    def rigid_dynamics(self, theta: list) -> tuple[ca.SX, list]:
        model = self.law.model
        q0 = ca.vertcat(*theta, ca.SX.zeros(model.n - model.n_joints))
        g = self._gravity(q0)
        return self._mass(q0), [g[i] for i in range(model.n)]

    @staticmethod
    def matrix(rows: Sequence[Sequence[Any]]) -> ca.SX:
        return ca.vertcat(*[ca.horzcat(*[ca.SX(x) for x in row]) for row in rows])

    @staticmethod
    def eye(k: int) -> ca.SX:
        return ca.SX.eye(k)

    def gradient(self, p: list, t: Any) -> list:
        return [ca.SX(x) for x in self._gradient(p[0], p[1], p[2], t)]

    sqrt = staticmethod(ca.sqrt)
    abs = staticmethod(ca.fabs)
    max = staticmethod(ca.fmax)

    @staticmethod
    def clip(x: Any, lo: Any, hi: Any) -> Any:
        return ca.fmin(ca.fmax(x, lo), hi)

    @staticmethod
    def select(cond: Any, x: Any, y: Any) -> Any:
        return ca.if_else(cond, x, y)

    @staticmethod
    def greater(x: Any, y: Any) -> Any:
        return ca.SX(x) > y

    @staticmethod
    def less(x: Any, y: Any) -> Any:
        return ca.SX(x) < y

    @staticmethod
    def less_equal(x: Any, y: Any) -> Any:
        return ca.SX(x) <= y

    @staticmethod
    def equal(x: Any, y: Any) -> Any:
        return ca.SX(x) == y

    @staticmethod
    def any(conds: Sequence[Any]) -> Any:
        out = ca.SX(0)
        for c in conds:
            out = ca.logic_or(out, c)
        return out

    @staticmethod
    def square_sum(v: list) -> Any:
        return sum((x * x for x in v), ca.SX(0))

    @staticmethod
    def product(x: Any, y: Any) -> Any:
        return x * y

    @staticmethod
    def det(G: ca.SX, A: ca.SX | None = None) -> Any:
        return ca.det(G)

    @staticmethod
    def solve(G: ca.SX, B: ca.SX) -> ca.SX:
        return ca.solve(G, B)

    @staticmethod
    def name(x: Any, hint: str | None = None) -> Any:
        return x

    @staticmethod
    def name_matrix(A: Any, names: Any) -> Any:
        return A

    @staticmethod
    def section(heading: str) -> None:
        return None


@dataclass(frozen=True)
class CasadiStep:
    """The control step of one law as a CasADi function.

    ``function`` maps :data:`STEP_INPUTS` (``theta`` (n_j,) [rad], ``e`` (m,) [m, rad],
    ``f_n`` [N], ``p_d`` (3,) [m], ``f_d`` [N], ``t`` [s], ``I_p`` (3,) [m s], ``I_f``
    [N s], ``I_e`` (m_f,) [m s], ``saturated`` (0 or 1)) to :data:`STEP_OUTPUTS`
    (``theta_dot_com`` (n_j,) [rad/s] and the next integrator states). ``sizes`` gives each
    input's size by name."""

    function: ca.Function
    sizes: dict[str, int]


#: The step of each law, built once while the law lives.
_STEPS: weakref.WeakKeyDictionary[ControlLaw, CasadiStep] = \
    weakref.WeakKeyDictionary()


def casadi_step(law: ControlLaw) -> CasadiStep:
    """The step of ``law`` (its gains as constants) as a CasADi function (see
    :class:`CasadiStep`); memoised on the law."""
    cached = _STEPS.get(law)
    if cached is not None:
        return cached
    model = law.model
    nj, m, mf = model.n_joints, model.n - model.n_joints, len(law.free_deflection_index)
    sizes = {"theta": nj, "e": m, "f_n": 1, "p_d": 3, "f_d": 1, "t": 1, "I_p": 3, "I_f": 1,
             "I_e": mf, "saturated": 1}
    sym = {name: ca.SX.sym(name, size) for name, size in sizes.items()}
    items = {name: [s[i] for i in range(s.numel())] for name, s in sym.items()}
    params = {k: [float(x) for x in v] for k, v in step.parameter_values(law.gains).items()}
    values = step.StepValues(items["theta"], items["e"], items["p_d"], sym["f_n"], sym["f_d"],
                             sym["t"], items["I_p"], sym["I_f"], items["I_e"],
                             sym["saturated"], params)
    out = step.control_step(law, CasadiStepBackend(law), values)
    nxt = out.next_state
    column = lambda xs: ca.vertcat(*[ca.SX(x) for x in xs]) if xs else ca.SX(0, 1)  # noqa: E731
    outputs = [column(out.outputs["theta_dot_com"]), column(nxt["I_p"]), column(nxt["I_f"]),
               column(nxt["I_e"])]
    function = ca.Function(f"{law.name or 'law'}_step", [sym[k] for k in STEP_INPUTS], outputs,
                           list(STEP_INPUTS), list(STEP_OUTPUTS))
    result = CasadiStep(function, sizes)
    _STEPS[law] = result
    return result


__all__ = ["STEP_INPUTS", "STEP_OUTPUTS", "CasadiStepBackend", "CasadiStep", "casadi_step"]
