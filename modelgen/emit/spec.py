"""The emission spec: everything a target needs, prepared once from the control law
(:func:`modelgen.emit.law_spec.build_spec`) or from the model alone (:func:`build_model_spec`).

A spec is target-neutral data: sizes, the members of the parameter, state, input and output
records (with defaults), the step as a straight-line program and the model functions. A target
(:mod:`modelgen.emit.targets`) prints it; templates only lay the printed lines out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import sympy as sp

from ..errors import ModelgenError
from ..model.numeric import Model
from ..program import Program
from .model_programs import model_functions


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


FUNCTION_DOCS = {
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


def check_program(program: Program, known: set[sp.Symbol], what: str) -> None:
    """Raise :class:`SpecError` naming the first symbol that ``program`` uses before it is an
    input, a parameter or assigned (``known`` holds the inputs and parameters)."""
    defined = set(known)
    for symbol, expr in program.assignments:
        check_symbols(expr, defined, f"{what}: the assignment of {symbol}")
        defined.add(symbol)
    for name, exprs in program.outputs.items():
        for i, expr in enumerate(exprs):
            check_symbols(expr, defined, f"{what}: output {name}[{i}]")


def check_symbols(expr: sp.Expr, defined: set[sp.Symbol], where: str) -> None:
    unknown = sorted(expr.free_symbols - defined, key=str)
    if unknown:
        raise SpecError(f"{where} uses {unknown[0]}, which is neither an input, a parameter "
                        "nor assigned before it")


def build_model_spec(model: Model, single: bool = False) -> EmissionSpec:
    """The emission spec of ``model``'s functions alone (an arm without a task or
    controller): M(q), h(q, qd), g(q), p(q), J(q) and the forward dynamics (see
    :mod:`modelgen.emit.model_programs`; ``single``: its pivot test for single precision);
    no records, no step."""
    n, nj = model.n, model.n_joints
    programs, arrays = model_functions(model, single)
    docs = {"q": "coordinates", "qd": "coordinate rates", "tau": "generalised forces"}
    members = {a: Member(a, n, docs[a], symbols=tuple(s), shape=(n,))
               for a, s in arrays.items()}
    functions = []
    for name, f in programs.items():
        doc, out = FUNCTION_DOCS[name]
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
