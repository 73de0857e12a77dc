"""The emission spec: everything a target needs, prepared once from the control law.

A spec is target-neutral data: sizes, the members of the parameter, state, input and output
records (with defaults), the step as a straight-line program and the model functions. A target
(:mod:`modelgen.emit.targets`) prints it; templates only lay the printed lines out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import sympy as sp

from ..control import (
    NONNEGATIVE_PARAMS,
    POSITIVE_PARAMS,
    STATUS_BAD_PARAMETER,
    STATUS_COUPLING_DAMPED,
    STATUS_IMPLAUSIBLE_INPUT,
    STATUS_INTEGRATOR_CLAMPED,
    STATUS_JACOBIAN_DAMPED,
    STATUS_NOT_FINITE,
    STATUS_SATURATED,
    ControlLaw,
    symbolic_step,
)
from ..errors import ModelgenError
from ..model.numeric import Model
from ..program import Program


class SpecError(ModelgenError):
    """The emission spec is inconsistent (e.g. a value the step uses has no storage)."""


@dataclass(frozen=True)
class Member:
    """A record member: ``size`` None for a scalar; ``defaults`` for parameters; the step's
    ``symbols`` for it (one for a scalar, else row-major) and its ``shape`` (``()`` for a
    scalar)."""

    name: str
    size: int | None
    doc: str
    defaults: tuple[float, ...] = ()
    symbols: tuple[sp.Symbol, ...] = ()
    shape: tuple[int, ...] = ()

    @property
    def length(self) -> int:
        return 1 if self.size is None else self.size


@dataclass(frozen=True)
class FunctionSpec:
    """A model function: arguments (``"q"``, ``"theta"`` arrays, or ``"params"``), one output
    array ``output`` of ``shape``, computed by ``program``; ``arg_members`` are the members
    each argument holds (an array argument is one member, ``params`` every parameter)."""

    name: str
    doc: str
    args: tuple[tuple[str, int | None], ...]
    output: str
    shape: tuple[int, ...]
    program: Program
    arg_members: dict[str, tuple[Member, ...]] = field(default_factory=dict)
    #: the program output holding one condition under which the result is valid (else the
    #: function reports failure: C returns -1 with the output zero, Python raises
    #: ValueError), and what a failure means
    check: str | None = None
    check_doc: str = ""

    @property
    def size(self) -> int:
        return math.prod(self.shape)


@dataclass(frozen=True)
class EmissionSpec:
    """What the templates of every target are rendered from.

    ``constraint`` is the constraint's canonical text (printed from the parsed expression).
    ``param_rules`` maps each parameter group to ``">"`` (finite and positive) or ``">="``
    (finite and non-negative): the step refuses a record breaking them. ``input_bounds`` are
    the SymPy conditions (in the input and parameter symbols) of plausible inputs.
    Every text (arm, coordinates, constraint, law, docs) goes through the target's
    ``text`` escape before it reaches a comment or docstring."""

    arm: str
    prefix: str
    sizes: dict[str, int]
    coordinates: tuple[str, ...]
    joints: tuple[str, ...]
    deflections: tuple[str, ...]
    free_joints: tuple[str, ...]
    free_deflections: tuple[str, ...]
    constraint: str
    law: str
    params: tuple[Member, ...]
    state: tuple[Member, ...]
    inputs: tuple[Member, ...]
    outputs: tuple[Member, ...]
    step: Program
    step_inputs: dict[str, list[sp.Symbol]]
    step_state: dict[str, list[sp.Symbol]]
    step_params: dict[str, list[sp.Symbol]]
    functions: tuple[FunctionSpec, ...]
    status: tuple[tuple[str, int, str], ...]
    param_rules: dict[str, str]
    input_bounds: tuple[sp.Expr, ...]
    #: False for a model-only emission (an arm without a task): the model functions alone,
    #: no controller records or step
    controller: bool = True

    @property
    def unit(self) -> str:
        """The emitted files' stem after the prefix: ``controller`` or ``model``."""
        return "controller" if self.controller else "model"


#: The unit of each controller parameter as the emitted records' comments and docstrings give
#: it (``-``: dimensionless), the one source of them; docs/arm-format.md's tables say the same
#: (a test compares them). K_v and K_p are the rate and position gains of the target dynamics
#: of Eq. 14, so 1/s and 1/s^2; with Lambda in N m s/rad, Eq. 22 makes K_fp dimensionless and
#: K_fi 1/s (the paper's experiment section writes K_p in 1/s, K_fp in m, K_fi in m/s).
PARAM_UNITS = {
    "period": "s", "K_tp": "1/s", "K_ti": "1/s^2", "K_fp": "-", "K_fi": "1/s", "K_v": "1/s",
    "K_p": "1/s^2", "Lambda": "N m s/rad", "theta_dot_limit": "rad/s",
    "integrator_limit": "m s, N s, m s", "theta_limit": "rad", "deflection_limit": "m, rad",
    "force_limit": "N", "reach_limit": "m", "singular_jacobian": "m/rad",
    "singular_coupling": "kg m", "G_r": "-", "K_sv": "V s/rad",
}

#: What each parameter is; its unit ({unit}) from :data:`PARAM_UNITS`.
_PARAM_DOCS = {
    "period": "sampling period T [{unit}]",
    "K_tp": "position gain per axis [{unit}] (Eq. 22)",
    "K_ti": "position integral gain per axis [{unit}] (Eq. 22)",
    "K_fp": "force gain [{unit}] (Eq. 22)",
    "K_fi": "force integral gain [{unit}] (Eq. 22)",
    "K_v": "vibration rate gain per free deflection [{unit}] (Eq. 14)",
    "K_p": "vibration position gain per free deflection [{unit}] (Eq. 14)",
    "Lambda": "servo velocity gains [{unit}] (Eq. 11)",
    "theta_dot_limit": "command limits [{unit}]",
    "integrator_limit": "integrator bounds: position, force, deflection [{unit}]",
    "theta_limit": "plausible |theta| per joint [{unit}]",
    "deflection_limit": "plausible |e| per deflection [{unit}]",
    "force_limit": "plausible |f_n| and |f_d| [{unit}]",
    "reach_limit": "plausible |p_d| [{unit}]",
    "singular_jacobian": "damping threshold of the j_theta inverse [{unit}]",
    "singular_coupling": "damping threshold of the M21f pseudo-inverse [{unit}]",
    "G_r": "gear reduction ratios [{unit}] (Eq. 12)",
    "K_sv": "voltage/velocity coefficients [{unit}] (Eq. 12)",
}

_FUNCTION_DOCS = {
    "mass_matrix": ("M(q), row-major [kg, kg m, kg m^2]", "M"),
    "gravity_vector": ("g(q) = dV_g/dq [N m, N]", "g"),
    "end_effector_position": ("p(q) in the base frame [m]", "p"),
    "joint_jacobian": ("j_theta(q) = dp/dtheta, 3 x n_joints row-major [m/rad]", "J"),
    "vibration_gain": ("K_ep(theta) = M21f^+ M22f K_v, free joints x free deflections "
                       "(Eq. 19)", "K_ep"),
    "bias_vector": ("h(q, qd): Coriolis and centrifugal terms [N m, N]", "h"),
    "end_effector_jacobian": ("J(q) = dp/dq, 3 x n row-major [m/rad, m/m]", "J"),
    "forward_dynamics": ("qdd from M qdd = tau - h - g - dV_e/dq - D qd [rad/s^2, m/s^2], "
                         "by a fixed-size LDL^T of M", "qdd"),
}


#: The status codes: (macro suffix, value, meaning).
_STATUS = (
    ("OK", 0, "nominal"),
    ("JACOBIAN_DAMPED", STATUS_JACOBIAN_DAMPED, "j_theta near-singular: damped inverse"),
    ("COUPLING_DAMPED", STATUS_COUPLING_DAMPED, "M21f near-singular: damped pseudo-inverse"),
    ("SATURATED", STATUS_SATURATED, "a command was limited"),
    ("INTEGRATOR_CLAMPED", STATUS_INTEGRATOR_CLAMPED, "an integrator hit its bound"),
    ("NOT_FINITE", STATUS_NOT_FINITE, "an input or output was not finite: outputs zero, "
                                      "state unchanged"),
    ("BAD_PARAMETER", STATUS_BAD_PARAMETER, "a parameter not finite or out of range: "
                                            "outputs zero, state unchanged"),
    ("IMPLAUSIBLE_INPUT", STATUS_IMPLAUSIBLE_INPUT, "an input beyond its *_limit: outputs "
                                                    "zero, state unchanged"),
)


def _members(groups: dict[str, list[sp.Symbol]], docs: dict[str, str], scalars: frozenset[str],
             defaults: dict[str, list[float]] | None = None) -> tuple[Member, ...]:
    out = []
    for name, symbols in groups.items():
        if not symbols:
            continue
        scalar = name in scalars
        if scalar and len(symbols) != 1:
            raise SpecError(f"the scalar {name!r} has {len(symbols)} symbols")
        out.append(Member(name, None if scalar else len(symbols), docs.get(name, ""),
                          tuple(defaults[name]) if defaults else (), tuple(symbols),
                          () if scalar else (len(symbols),)))
    return tuple(out)


def check_program(program: Program, known: set[sp.Symbol], what: str) -> None:
    """Raise :class:`SpecError` naming the first symbol that ``program`` uses before it is an
    input, a parameter or assigned (``known`` holds the inputs and parameters)."""
    defined = set(known)
    for symbol, expr in program.assignments:
        _check_symbols(expr, defined, f"{what}: the assignment of {symbol}")
        defined.add(symbol)
    for name, exprs in program.outputs.items():
        for i, expr in enumerate(exprs):
            _check_symbols(expr, defined, f"{what}: output {name}[{i}]")


def _check_symbols(expr: sp.Expr, defined: set[sp.Symbol], where: str) -> None:
    unknown = sorted(expr.free_symbols - defined, key=str)
    if unknown:
        raise SpecError(f"{where} uses {unknown[0]}, which is neither an input, a parameter "
                        "nor assigned before it")


def build_spec(law: ControlLaw) -> EmissionSpec:
    """Prepare the emission spec of ``law`` (SymPy programs with their shapes and names)."""
    model = law.model
    sym = symbolic_step(law)
    nj, nq = model.n_joints, model.n
    nfe = len(law.free_deflection_index)
    sizes = {"NQ": nq, "NJ": nj, "NE": nq - nj, "NFJ": len(law.free_joint_index), "NFE": nfe}
    input_docs = {"theta": "joint angles [rad]", "e": "deflections [m, rad]",
                  "p_d": "desired end-effector position [m]", "f_n": "measured normal "
                  "contact force [N]", "f_d": "desired contact force [N]", "t": "time [s]"}
    state_docs = {"I_p": "integral of p_d - p [m s]", "I_f": "integral of f_d - f_n [N s]",
                  "I_e": "integral of the free deflections' Delta e [m s]",
                  "saturated": "1 when the previous command was limited"}
    output_docs = {"theta_dot_com": "joint velocity command [rad/s] (Eqs. 20-21)",
                   "theta_dot_t": "positioning part [rad/s] (Eq. 22)",
                   "theta_dot_f": "force part, constrained joints [rad/s] (Eq. 22)",
                   "theta_dot_e": "vibration suppression part, free joints [rad/s] (Eq. 18)",
                   "V_ref": "servo voltage commands [V] (Eq. 12)"}
    outputs = tuple(Member(k, nj, output_docs[k]) for k in sym.step.outputs
                    if not k.startswith(("next_", "flag_")))
    param_docs = {k: doc.format(unit=PARAM_UNITS[k]) for k, doc in _PARAM_DOCS.items()}
    params = _members(sym.params, param_docs, sym.scalars, sym.param_values)
    state = _members(sym.state, state_docs, sym.scalars)
    inputs = _members(sym.inputs, input_docs, sym.scalars)
    check_program(sym.step, {s for m in params + state + inputs for s in m.symbols},
                  "the control step")
    for i, bound in enumerate(sym.input_bounds):
        _check_symbols(bound, {s for m in params + inputs for s in m.symbols},
                       f"input bound {i}")
    arrays = {"q": Member("q", nq, "coordinates", symbols=tuple(sym.coordinates),
                          shape=(nq,)),
              "theta": next(m for m in inputs if m.name == "theta")}
    functions = []
    for name, (args, program) in sym.functions.items():
        doc, out = _FUNCTION_DOCS[name]
        arg_sizes = tuple((a, {"q": nq, "theta": nj}.get(a)) for a in args)
        held = {a: params if a == "params" else (arrays[a],) for a in args}
        check_program(program, {s for ms in held.values() for m in ms for s in m.symbols},
                      f"function {name}")
        functions.append(FunctionSpec(name, doc, arg_sizes, out, program.shapes[out], program,
                                      held))
    rules = {name: ">" if name in POSITIVE_PARAMS else ">=" for name in sym.params}
    unknown = set(rules) - set(POSITIVE_PARAMS) - set(NONNEGATIVE_PARAMS)
    if unknown:  # pragma: no cover - a parameter added without its rule
        raise ValueError(f"parameters without a range rule: {sorted(unknown)}")
    return EmissionSpec(
        arm=model.arm.name, prefix=model.arm.name, sizes=sizes, coordinates=model.coordinates,
        joints=model.joint_names, deflections=model.deflection_names,
        free_joints=tuple(law.decomposition.free_joints),
        free_deflections=tuple(law.decomposition.free_deflections),
        constraint=law.constraint.canonical, law=law.gains.law,
        params=params, state=state, inputs=inputs,
        outputs=outputs, step=sym.step, step_inputs=sym.inputs, step_state=sym.state,
        step_params=sym.params, functions=tuple(functions), status=_STATUS,
        param_rules=rules, input_bounds=sym.input_bounds)


def build_model_spec(model: Model) -> EmissionSpec:
    """The emission spec of ``model``'s functions alone (an arm without a task or
    controller): M(q), h(q, qd), g(q), p(q), J(q) and the forward dynamics (see
    :mod:`modelgen.emit.model_programs`); no records, no step."""
    from .model_programs import model_functions

    n, nj = model.n, model.n_joints
    programs, arrays = model_functions(model)
    docs = {"q": "coordinates", "qd": "coordinate rates", "tau": "generalised forces"}
    members = {a: Member(a, n, docs[a], symbols=tuple(s), shape=(n,))
               for a, s in arrays.items()}
    functions = []
    for name, f in programs.items():
        doc, out = _FUNCTION_DOCS[name]
        held = {a: (members[a],) for a in f.args}
        check_program(f.program, {s for ms in held.values() for m in ms for s in m.symbols},
                      f"function {name}")
        functions.append(FunctionSpec(
            name, doc, tuple((a, n) for a in f.args), out, f.program.shapes[out], f.program,
            held, check=f.check,
            check_doc="" if f.check is None else "M(q) is singular (a pivot of its "
                                                 "LDL^T fails the model's test) or an "
                                                 "argument or the result is not finite"))
    empty = Program((), {}, {})
    return EmissionSpec(
        arm=model.arm.name, prefix=model.arm.name, sizes={"NQ": n, "NJ": nj, "NE": n - nj},
        coordinates=model.coordinates, joints=model.joint_names,
        deflections=model.deflection_names, free_joints=(), free_deflections=(),
        constraint="", law="", params=(), state=(), inputs=(), outputs=(), step=empty,
        step_inputs={}, step_state={}, step_params={}, functions=tuple(functions), status=(),
        param_rules={}, input_bounds=(), controller=False)
