"""The control step as straight-line SymPy programs, for code emission."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import sympy as sp

from ..analysis.constraint import T, X, Y, Z
from ..errors import ModelgenError
from ..program import Program, ProgramBuilder
from .gains import (
    STATUS_COUPLING_DAMPED,
    STATUS_INTEGRATOR_CLAMPED,
    STATUS_JACOBIAN_DAMPED,
    STATUS_SATURATED,
)
from .law import ControlLaw


@dataclass(frozen=True)
class SymbolicStep:
    """The controller step and the model functions as straight-line SymPy programs.

    ``inputs``, ``state``, ``params`` map a group name to its symbols (flat, row-major);
    ``step`` computes the outputs ``theta_dot_com``, ``theta_dot_t``, ``theta_dot_f``,
    ``theta_dot_e`` (and ``V_ref``), the next state (``next_<group>``) and one boolean per
    status bit (``flag_<bit>``). ``functions`` are the model functions emitted beside the
    step: name -> (input groups, program). ``input_bounds`` are the conditions under which
    finite inputs are plausible (all must hold, else :data:`STATUS_IMPLAUSIBLE_INPUT`).
    """

    inputs: dict[str, list[sp.Symbol]]
    state: dict[str, list[sp.Symbol]]
    params: dict[str, list[sp.Symbol]]
    param_values: dict[str, list[float]]
    step: Program
    functions: dict[str, tuple[tuple[str, ...], Program]]
    input_bounds: tuple[sp.Expr, ...] = ()


def _syms(prefix: str, n: int) -> list[sp.Symbol]:
    return [sp.Symbol(f"{prefix}[{i}]", real=True) for i in range(n)]


def _max(a: Any, b: Any) -> sp.Expr:
    return sp.Max(a, b, evaluate=False)


def _min(a: Any, b: Any) -> sp.Expr:
    return sp.Min(a, b, evaluate=False)


def _abs(a: Any) -> sp.Expr:
    return sp.Abs(a, evaluate=False)


def _det(G: sp.Matrix) -> sp.Expr:
    k = G.shape[0]
    if k == 1:
        return G[0, 0]
    if k == 2:
        return G[0, 0] * G[1, 1] - G[0, 1] * G[1, 0]
    return (G[0, 0] * (G[1, 1] * G[2, 2] - G[1, 2] * G[2, 1])
            - G[0, 1] * (G[1, 0] * G[2, 2] - G[1, 2] * G[2, 0])
            + G[0, 2] * (G[1, 0] * G[2, 1] - G[1, 1] * G[2, 0]))


def _sym_damped_pinv(b: ProgramBuilder, A: sp.Matrix, sigma0: sp.Symbol
                     ) -> tuple[sp.Matrix, sp.Expr]:
    """Symbolic damped pseudo-inverse (Gram matrix up to 3x3) and the 'damped' condition."""
    r, c = A.shape
    G = b.let_matrix(A * A.T if r <= c else A.T * A)
    k = G.shape[0]
    if k > 3:
        raise ModelgenError(
            f"the controller needs the pseudo-inverse of a {r}x{c} matrix, a {k}x{k} solve; "
            "code generation supports up to 3x3 (at most 3 joints, or 3 free joints or free "
            "deflections)")
    det = b.let(_det(G))
    trace = sum(G[i, i] for i in range(k))
    ref = b.let(sigma0**2 * (trace / k) ** (k - 1))
    # ref = 0 only where G = 0 (then det = 0 too): full damping, without dividing by zero.
    ratio = b.let(sp.Piecewise((det / ref, sp.StrictGreaterThan(ref, 0)), (0, True)))
    mu2 = b.let(sigma0**2 * _max(0, 1 - ratio))
    Gd = b.let_matrix(G + mu2 * sp.eye(k))
    if k == 1:
        adj = sp.Matrix([[1]])
    else:
        adj = b.let_matrix(Gd.adjugate(method="berkowitz"))
    inv_det = b.let(1 / _det(Gd))
    inv = b.let_matrix(adj * inv_det)
    pinv = b.let_matrix(A.T * inv if r <= c else inv * A.T)
    return pinv, sp.StrictLessThan(det, ref) | sp.Eq(ref, 0)


def _parameters(law: ControlLaw) -> tuple[dict[str, list[sp.Symbol]], dict[str, list[float]]]:
    g = law.gains
    nj, mf = law.model.n_joints, len(law.free_deflection_index)
    values: dict[str, list[float]] = {
        "period": [g.period], "K_tp": list(g.K_tp), "K_ti": list(g.K_ti), "K_fp": [g.K_fp],
        "K_fi": [g.K_fi], "K_v": list(g.K_v), "K_p": list(g.K_p), "Lambda": list(g.Lambda),
        "theta_dot_limit": list(g.theta_dot_limit), "integrator_limit": list(g.integrator_limit),
        "theta_limit": list(g.theta_limit), "deflection_limit": list(g.deflection_limit),
        "force_limit": [g.force_limit], "reach_limit": [g.reach_limit],
        "singular_jacobian": [g.singular_jacobian], "singular_coupling": [g.singular_coupling]}
    if g.G_r is not None and g.K_sv is not None:
        values["G_r"], values["K_sv"] = list(g.G_r), list(g.K_sv)
    sizes = {"K_v": mf, "K_p": mf, "Lambda": nj, "theta_dot_limit": nj, "G_r": nj, "K_sv": nj,
             "theta_limit": nj, "deflection_limit": law.model.n - nj}
    symbols = {k: ([sp.Symbol(k, real=True)] if k in SCALAR_PARAMS else
                   _syms(k, sizes.get(k, len(v)))) for k, v in values.items()}
    return symbols, values


#: Parameters that are scalars (the others are arrays).
SCALAR_PARAMS = ("period", "K_fp", "K_fi", "force_limit", "reach_limit", "singular_jacobian",
                 "singular_coupling")


def symbolic_step(law: ControlLaw) -> SymbolicStep:
    """The step and the model functions of ``law`` as straight-line SymPy programs."""
    model, g = law.model, law.gains
    S = model.symbolic
    nj, m = model.n_joints, model.n - model.n_joints
    fj, fe = law.free_joint_index, law.free_deflection_index
    mf = len(fe)
    P, values = _parameters(law)
    par = {k: (v[0] if k in SCALAR_PARAMS else v) for k, v in P.items()}

    theta, e, p_d = _syms("theta", nj), _syms("e", m), _syms("p_d", 3)
    f_n, f_d, t = (sp.Symbol(s, real=True) for s in ("f_n", "f_d", "t"))
    I_p, I_e = _syms("I_p", 3), _syms("I_e", mf)
    I_f, sat = sp.Symbol("I_f", real=True), sp.Symbol("saturated", real=True)

    b = ProgramBuilder()
    keys = ("end_effector_position", "end_effector_jacobian")
    sub = b.import_model(S.used_definitions(keys), dict(zip(S.q, theta + e, strict=True)))
    p = b.let_matrix(S.compact["end_effector_position"].xreplace(sub))
    J = b.let_matrix(S.compact["end_effector_jacobian"].xreplace(sub)[:, :nj])

    grad_expr = list(law.constraint.symbolic_gradient)
    if all(gi.is_Number for gi in grad_expr):  # a plane: the normal is a constant
        gv = np.asarray(grad_expr, dtype=float).ravel()
        n = sp.Matrix([float(v) for v in gv / np.linalg.norm(gv)])
    else:
        at_p = {X: p[0], Y: p[1], Z: p[2], T: t}
        grad = b.let_matrix(sp.Matrix([gi.xreplace(at_p) for gi in grad_expr]))
        n = b.let_matrix(grad / sp.sqrt((grad.T * grad)[0]))

    gate = b.let(1 - sat)
    per = par["period"]
    lim_p, lim_f, lim_e = P["integrator_limit"]
    err_p = b.let_matrix(sp.Matrix(p_d) - p)
    err_f = b.let(f_d - f_n)
    raw_p = [b.let(I_p[i] + per * gate * err_p[i]) for i in range(3)]
    raw_f = b.let(I_f + per * gate * err_f)
    new_I_p = [b.let(_min(_max(v, -lim_p), lim_p)) for v in raw_p]
    new_I_f = b.let(_min(_max(raw_f, -lim_f), lim_f))
    clamp_flags = [sp.StrictGreaterThan(_abs(v), lim_p) for v in raw_p]
    clamp_flags.append(sp.StrictGreaterThan(_abs(raw_f), lim_f))

    motion = b.let_matrix(sp.Matrix([P["K_tp"][i] * err_p[i] + P["K_ti"][i] * new_I_p[i]
                                     for i in range(3)]))
    v_t = b.let_matrix((sp.eye(3) - n * n.T) * motion)
    J_pinv, j_damped = _sym_damped_pinv(b, J, par["singular_jacobian"])
    theta_dot_t = b.let_matrix(J_pinv * v_t)
    force = b.let(par["K_fp"] * err_f + par["K_fi"] * new_I_f)
    Jn = b.let_matrix(J.T * n)
    theta_dot_f = [b.let(Jn[i] * force / P["Lambda"][i]) for i in range(nj)]

    theta_dot_e: list[Any] = [sp.S.Zero] * nj
    new_I_e: list[Any] = []
    flags: dict[int, Any] = {STATUS_JACOBIAN_DAMPED: j_damped}
    functions: dict[str, tuple[tuple[str, ...], Program]] = {}
    if law.has_suppression:
        keys0 = ("mass_matrix", "gravity_vector")
        q0 = {**dict(zip(S.q[:nj], theta, strict=True)), **{s: 0 for s in S.q[nj:]}}
        sub0 = b.import_model(S.used_definitions(keys0), q0)
        rows = [nj + int(i) for i in fe]
        M0 = S.compact["mass_matrix"]
        M21f = b.let_matrix(sp.Matrix([[M0[r, int(c)] for c in fj] for r in rows]).xreplace(sub0))
        M22f = b.let_matrix(sp.Matrix([[M0[r, c] for c in rows] for r in rows]).xreplace(sub0))
        g2f = [S.compact["gravity_vector"][r].xreplace(sub0) for r in rows]
        K22f = law.free_stiffness
        K22f_inv = np.linalg.inv(K22f)
        e0f = [b.let(-sum(float(K22f_inv[i, k]) * g2f[k] for k in range(mf)))
               for i in range(mf)]
        de = [b.let(e[int(fe[i])] - e0f[i]) for i in range(mf)]
        raw_e = [b.let(I_e[i] + per * gate * de[i]) for i in range(mf)]
        new_I_e = [b.let(_min(_max(v, -lim_e), lim_e)) for v in raw_e]
        clamp_flags += [sp.StrictGreaterThan(_abs(v), lim_e) for v in raw_e]
        M21_pinv, m_damped = _sym_damped_pinv(b, M21f, par["singular_coupling"])
        flags[STATUS_COUPLING_DAMPED] = m_damped
        B = b.let_matrix(M21_pinv * M22f)
        K_ep = b.let_matrix(B * sp.diag(*P["K_v"]))
        if g.law == "full":
            K_ei = b.let_matrix(M21_pinv * (M22f * sp.diag(*P["K_p"])
                                            - sp.Matrix(K22f.tolist())))
        else:
            K_ei = b.let_matrix(B * sp.diag(*P["K_p"]))
        te = b.let_matrix(K_ep * sp.Matrix(de) + K_ei * sp.Matrix(new_I_e))
        for k, j in enumerate(fj):
            theta_dot_e[int(j)] = te[k]
        gain_program = b.build({"K_ep": K_ep})
        functions["vibration_gain"] = (("theta", "params"), gain_program)

    free = law.free_joint_mask
    u = [b.let(theta_dot_t[i] + (theta_dot_e[i] if free[i] else theta_dot_f[i]))
         for i in range(nj)]
    lim = P["theta_dot_limit"]
    command = [b.let(_min(_max(u[i], -lim[i]), lim[i])) for i in range(nj)]
    sat_any = sp.Or(*[sp.StrictGreaterThan(_abs(u[i]), lim[i]) for i in range(nj)])
    flags[STATUS_SATURATED] = sat_any
    flags[STATUS_INTEGRATOR_CLAMPED] = sp.Or(*clamp_flags)

    outputs: dict[str, Any] = {
        "theta_dot_com": command, "theta_dot_t": list(theta_dot_t),
        "theta_dot_f": [theta_dot_f[i] if not free[i] else sp.S.Zero for i in range(nj)],
        "theta_dot_e": [theta_dot_e[i] if free[i] else sp.S.Zero for i in range(nj)],
    }
    if "G_r" in P:
        outputs["V_ref"] = [P["G_r"][i] * P["K_sv"][i] * command[i] for i in range(nj)]
    outputs.update({"next_I_p": new_I_p, "next_I_f": [new_I_f], "next_I_e": new_I_e,
                    "next_saturated": [sp.Piecewise((1, sat_any), (0, True))]})
    outputs.update({f"flag_{bit}": [cond] for bit, cond in sorted(flags.items())})
    step = b.build(outputs)

    q_all = _syms("q", model.n)
    qmap = dict(zip(S.q, q_all, strict=True))
    for name, key, out, cols in (("mass_matrix", "mass_matrix", "M", None),
                                 ("gravity_vector", "gravity_vector", "g", None),
                                 ("end_effector_position", "end_effector_position", "p", None),
                                 ("joint_jacobian", "end_effector_jacobian", "J", nj)):
        fb = ProgramBuilder()
        fsub = fb.import_model(S.used_definitions((key,)), qmap)
        mat = S.compact[key].xreplace(fsub)
        if cols is not None:
            mat = mat[:, :cols]
        functions[name] = (("q",), fb.build({out: fb.let_matrix(mat)}))

    inputs = {"theta": theta, "e": e, "p_d": p_d, "f_n": [f_n], "f_d": [f_d]}
    if law.constraint.is_rheonomous:
        inputs["t"] = [t]
    state = {"I_p": I_p, "I_f": [I_f], "I_e": I_e, "saturated": [sat]}
    # the same comparisons as plausible_inputs, in the same order of operations
    bounds = [sp.LessThan(_abs(x), lim) for x, lim in zip(theta, P["theta_limit"], strict=True)]
    bounds += [sp.LessThan(_abs(x), lim) for x, lim in zip(e, P["deflection_limit"],
                                                            strict=True)]
    bounds += [sp.LessThan(_abs(f), par["force_limit"]) for f in (f_n, f_d)]
    bounds += [sp.LessThan(_abs(x), par["reach_limit"]) for x in p_d]  # before the squares
    squares = sp.Add(*[sp.Mul(x, x, evaluate=False) for x in p_d], evaluate=False)
    bounds.append(sp.LessThan(squares, sp.Mul(par["reach_limit"], par["reach_limit"],
                                              evaluate=False)))
    return SymbolicStep(inputs=inputs, state=state, params=P, param_values=values, step=step,
                        functions=dict(sorted(functions.items())), input_bounds=tuple(bounds))
