"""The emission spec of a control law: its parameter, state, input and output records, the step
and the model functions beside it, the status codes (see :mod:`modelgen.emit.spec` for the
types; the model-only spec needs nothing of the control package)."""

from __future__ import annotations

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
from .spec import (
    FUNCTION_DOCS,
    EmissionSpec,
    FunctionSpec,
    Member,
    SpecError,
    check_program,
    check_symbols,
)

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
        check_symbols(bound, {s for m in params + inputs for s in m.symbols},
                       f"input bound {i}")
    arrays = {"q": Member("q", nq, "coordinates", symbols=tuple(sym.coordinates),
                          shape=(nq,)),
              "theta": next(m for m in inputs if m.name == "theta")}
    functions = []
    for name, (args, program) in sym.functions.items():
        doc, out = FUNCTION_DOCS[name]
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


