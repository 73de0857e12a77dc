"""The control step as straight-line SymPy programs, for code emission."""

from __future__ import annotations

import weakref
from dataclasses import dataclass, field
from typing import Any

import sympy as sp

from ..model.expression import T, X, Y, Z
from ..program import (
    MAX_ADJUGATE,
    Clamp,
    Program,
    ProgramBuilder,
    adjugate_solve,
    check_solve_size,
    cofactor_det,
    ldlt,
    ldlt_solve,
)
from .law import ControlLaw
from .step import StepValues, control_step, input_bounds, parameter_values


@dataclass(frozen=True)
class SymbolicStep:
    """The controller step and the model functions as straight-line SymPy programs.

    ``inputs``, ``state``, ``params`` map a group name to its symbols (flat, row-major);
    ``step`` computes the outputs ``theta_dot_com``, ``theta_dot_t``, ``theta_dot_f``,
    ``theta_dot_e`` (and ``V_ref``), the next state (``next_<group>``) and one boolean per
    status bit (``flag_<bit>``). ``functions`` are the model functions emitted beside the
    step: name -> (input groups, program). ``input_bounds`` are the conditions under which
    finite inputs are plausible (all must hold, else :data:`STATUS_IMPLAUSIBLE_INPUT`).
    ``coordinates`` are the symbols ``q`` of the model functions' argument; ``scalars`` the
    groups of inputs, state and parameters that are scalars (the others are arrays).
    """

    inputs: dict[str, list[sp.Symbol]]
    state: dict[str, list[sp.Symbol]]
    params: dict[str, list[sp.Symbol]]
    param_values: dict[str, list[float]]
    step: Program
    functions: dict[str, tuple[tuple[str, ...], Program]]
    input_bounds: tuple[sp.Expr, ...] = ()
    coordinates: list[sp.Symbol] = field(default_factory=list)
    scalars: frozenset[str] = frozenset()


def _syms(prefix: str, n: int) -> list[sp.Symbol]:
    return [sp.Symbol(f"{prefix}[{i}]", real=True) for i in range(n)]


def _det(b: ProgramBuilder, G: sp.Matrix) -> sp.Expr:
    """det G of a symmetric positive semi-definite ``G``: the product of its guarded LDL^T
    pivots (a pivot that is not positive counts as 0). Backward stable, like the LU
    determinant of the reference: near a singularity, where det G is a tiny difference of
    large products, the closed-form (cofactor) expansion loses digits the damping rule
    needs (its error is eps |G|^k, against eps cond(G) det G here)."""
    if G.shape[0] == 1:
        return G[0, 0]
    f = ldlt(b, G, guarded=True)
    return sp.Mul(*[sp.Max(d, 0, evaluate=False) for d in f.D], evaluate=False)


class SymbolicBackend:
    """The law's backend (:class:`~modelgen.control.step.StepBackend`) on SymPy: every named
    value becomes an assignment of the program ``builder`` records; the model's quantities
    come from its compact symbolic program."""

    def __init__(self, law: ControlLaw | None, builder: ProgramBuilder):
        """``law`` may be None for the linear algebra alone (no kinematics, dynamics or
        gradient)."""
        self.law, self.b = law, builder
        # named parameters (derive(..., symbolic_parameters=True)) are numbers in emitted code
        self.S = law.model.symbolic.with_values() if law is not None else None
        self.nj = law.model.n_joints if law is not None else 0

    def kinematics(self, theta: list, e: list) -> tuple[list, list]:
        S, b = self.S, self.b
        keys = ("end_effector_position", "end_effector_jacobian")
        sub = b.import_model(S.used_definitions(keys), dict(zip(S.q, theta + e, strict=True)))
        p = b.let_matrix(S.compact["end_effector_position"].xreplace(sub))
        J = b.let_matrix(S.compact["end_effector_jacobian"].xreplace(sub)[:, :self.nj])
        return p, J

    def rigid_dynamics(self, theta: list) -> tuple[list, list]:
        S = self.S
        keys = ("mass_matrix", "gravity_vector")
        q0 = {**dict(zip(S.q[:self.nj], theta, strict=True)), **{s: 0 for s in S.q[self.nj:]}}
        sub = self.b.import_model(S.used_definitions(keys), q0)
        M = S.compact["mass_matrix"].xreplace(sub)
        return M, list(S.compact["gravity_vector"].xreplace(sub))

    def matrix(self, rows: list) -> sp.Matrix:
        return sp.Matrix(rows)

    def eye(self, k: int) -> sp.Matrix:
        return sp.eye(k)

    def gradient(self, p: list, t: Any) -> list:
        at_p = {X: p[0], Y: p[1], Z: p[2], T: t}
        return [gi.xreplace(at_p) for gi in self.law.constraint.symbolic_gradient]

    def sqrt(self, x: Any) -> Any:
        return sp.sqrt(x)

    def abs(self, x: Any) -> Any:
        return sp.Abs(x, evaluate=False)

    def max(self, x: Any, y: Any) -> Any:
        return sp.Max(x, y, evaluate=False)

    def clip(self, x: Any, lo: Any, hi: Any) -> Any:
        return Clamp(x, lo, hi)

    def select(self, cond: Any, x: Any, y: Any) -> Any:
        return sp.Piecewise((x, cond), (y, True))

    def greater(self, x: Any, y: Any) -> Any:
        return sp.StrictGreaterThan(x, y)

    def less(self, x: Any, y: Any) -> Any:
        return sp.StrictLessThan(x, y)

    def less_equal(self, x: Any, y: Any) -> Any:
        return sp.LessThan(x, y)

    def equal(self, x: Any, y: Any) -> Any:
        return sp.Eq(x, y)

    def any(self, conds: Any) -> Any:
        return sp.Or(*conds)

    def square_sum(self, v: list) -> Any:
        return sp.Add(*[sp.Mul(x, x, evaluate=False) for x in v], evaluate=False)

    def product(self, x: Any, y: Any) -> Any:
        return sp.Mul(x, y, evaluate=False)

    def det(self, G: sp.Matrix, A: sp.Matrix | None = None) -> Any:
        """det G; for the Gram matrix of a square ``A`` of up to :data:`MAX_ADJUGATE` rows,
        (det A)^2 by cofactors (no division, and det A's error is of order eps cond(A)
        against cond(A)^2 for any expansion of G), else the guarded LDL^T pivots."""
        check_solve_size(G.shape[0], "the Gram matrix of a damped pseudo-inverse")
        if A is not None and A.shape == G.shape and G.shape[0] <= MAX_ADJUGATE:
            d = self.b.let(cofactor_det(self.b, A))
            return sp.Mul(d, d, evaluate=False)
        return _det(self.b, G)

    def solve(self, G: sp.Matrix, B: sp.Matrix) -> sp.Matrix:
        """``G^-1 B`` for the symmetric positive definite ``G``: up to :data:`MAX_ADJUGATE`
        rows by its adjugate and one reciprocal of det G, beyond by an unrolled LDL^T."""
        check_solve_size(G.shape[0], "the Gram matrix of a damped pseudo-inverse")
        if G.shape[0] <= MAX_ADJUGATE:
            return self.b.let_matrix(adjugate_solve(self.b, G, B))
        return self.b.let_matrix(ldlt_solve(self.b, ldlt(self.b, G), B))

    def name(self, x: Any, hint: str | None = None) -> Any:
        return self.b.let(x, hint)

    def name_matrix(self, A: sp.Matrix, names: Any) -> sp.Matrix:
        return self.b.let_matrix(A, names)

    def section(self, heading: str) -> None:
        self.b.section(heading)


def _parameters(law: ControlLaw) -> tuple[dict[str, list[sp.Symbol]], dict[str, list[float]]]:
    g = law.gains
    nj, mf = law.model.n_joints, len(law.free_deflection_index)
    values = parameter_values(g)
    sizes = {"K_v": mf, "K_p": mf, "Lambda": nj, "theta_dot_limit": nj, "G_r": nj, "K_sv": nj,
             "theta_limit": nj, "deflection_limit": law.model.n - nj}
    symbols = {k: ([sp.Symbol(k, real=True)] if k in SCALAR_PARAMS else
                   _syms(k, sizes.get(k, len(v)))) for k, v in values.items()}
    return symbols, values


#: Parameters that are scalars (the others are arrays).
SCALAR_PARAMS = ("period", "K_fp", "K_fi", "force_limit", "reach_limit", "singular_jacobian",
                 "singular_coupling")


#: The symbolic step of each law built so far (a law is immutable; its step is costly).
_STEPS: weakref.WeakKeyDictionary[ControlLaw, SymbolicStep] = weakref.WeakKeyDictionary()


def symbolic_step(law: ControlLaw) -> SymbolicStep:
    """The step and the model functions of ``law`` as straight-line SymPy programs; built once
    per law."""
    if law not in _STEPS:
        _STEPS[law] = _build_step(law)
    return _STEPS[law]


def _build_step(law: ControlLaw) -> SymbolicStep:
    model = law.model
    nj, m = model.n_joints, model.n - model.n_joints
    mf = len(law.free_deflection_index)
    P, values = _parameters(law)
    theta, e, p_d = _syms("theta", nj), _syms("e", m), _syms("p_d", 3)
    f_n, f_d, t = (sp.Symbol(s, real=True) for s in ("f_n", "f_d", "t"))
    I_p, I_e = _syms("I_p", 3), _syms("I_e", mf)
    I_f, sat = sp.Symbol("I_f", real=True), sp.Symbol("saturated", real=True)
    values_in = StepValues(theta, e, p_d, f_n, f_d, t, I_p, I_f, I_e, sat, P)

    b = ProgramBuilder()
    backend = SymbolicBackend(law, b)
    out = control_step(law, backend, values_in)
    functions: dict[str, tuple[tuple[str, ...], Program]] = {}
    if out.K_ep is not None:
        functions["vibration_gain"] = (("theta", "params"), b.build({"K_ep": out.K_ep}))
    outputs: dict[str, Any] = dict(out.outputs)
    outputs.update({f"next_{k}": v for k, v in out.next_state.items()})
    outputs.update({f"flag_{bit}": [cond] for bit, cond in sorted(out.flags.items())})
    step = b.build(outputs)
    q = _syms("q", model.n)
    functions.update(_model_functions(law, q))
    inputs = {"theta": theta, "e": e, "p_d": p_d, "f_n": [f_n], "f_d": [f_d]}
    if law.constraint.is_rheonomous:
        inputs["t"] = [t]
    state = {"I_p": I_p, "I_f": [I_f], "I_e": I_e, "saturated": [sat]}
    bounds = input_bounds(backend, values_in)
    return SymbolicStep(inputs=inputs, state=state, params=P, param_values=values, step=step,
                        functions=dict(sorted(functions.items())), input_bounds=tuple(bounds),
                        coordinates=q, scalars=frozenset(
                            ("f_n", "f_d", "t", "I_f", "saturated", *SCALAR_PARAMS)))


def _model_functions(law: ControlLaw, q: list[sp.Symbol]
                     ) -> dict[str, tuple[tuple[str, ...], Program]]:
    """M(q), g(q), p(q) and j_theta(q) as programs in the coordinates ``q``."""
    S = law.model.symbolic.with_values()
    qmap = dict(zip(S.q, q, strict=True))
    functions = {}
    for name, key, out, cols in (("mass_matrix", "mass_matrix", "M", None),
                                 ("gravity_vector", "gravity_vector", "g", None),
                                 ("end_effector_position", "end_effector_position", "p", None),
                                 ("joint_jacobian", "end_effector_jacobian", "J",
                                  law.model.n_joints)):
        fb = ProgramBuilder()
        fsub = fb.import_model(S.used_definitions((key,)), qmap)
        mat = S.compact[key].xreplace(fsub)
        if cols is not None:
            mat = mat[:, :cols]
        functions[name] = (("q",), fb.build({out: fb.let_matrix(mat)}))
    return functions
