"""The model functions of a model-only emission (an arm without a task or controller) as
straight-line programs: M(q), h(q, qd), g(q), p(q), J(q) = dp/dq and the forward dynamics.

The forward dynamics solves ``M qdd = tau - h - g - dV_e/dq - D qd`` by the emitted fixed-size
LDL^T (:func:`modelgen.program.ldlt`, guarded: it never divides by a pivot that is
not positive) and reports, beside ``qdd``, whether every pivot passed the model's own test
(:data:`modelgen.model.singular.PIVOT_TOLERANCE` times the largest diagonal entry of M), the
rule by which :meth:`Model.forward_dynamics <modelgen.model.numeric.Model.forward_dynamics>`
refuses a singular M; the condition also asks every argument, pivot and result to be finite
(tested on the bits in C, so it holds under ``-ffast-math``), as that method refuses a result
that is not.
"""

from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

from ..model.numeric import Model
from ..model.singular import PIVOT_TOLERANCE
from ..program import Finite, Program, ProgramBuilder, check_solve_size, ldlt, ldlt_solve


@dataclass(frozen=True)
class ModelFunction:
    """One emitted model function: its argument names (arrays of ``n`` coordinates), its
    program (output ``output``) and, for the forward dynamics, the program output ``ok``
    (one condition: the result is valid)."""

    args: tuple[str, ...]
    output: str
    program: Program
    check: str | None = None


def _vector(prefix: str, n: int) -> list[sp.Symbol]:
    return [sp.Symbol(f"{prefix}[{i}]", real=True) for i in range(n)]


#: The pivot test's tolerance for code computing in single precision: the model's
#: (:data:`~modelgen.model.singular.PIVOT_TOLERANCE`, for doubles) scaled by the ratio of the
#: two machine epsilons, 2^29 (about 5.4e-6).
SINGLE_PIVOT_TOLERANCE = PIVOT_TOLERANCE * 2.0 ** 29


def model_functions(model: Model, single: bool = False
                    ) -> tuple[dict[str, ModelFunction], dict[str, list[sp.Symbol]]]:
    """The model functions of ``model`` (name -> :class:`ModelFunction`) and the symbols of
    their array arguments (``q``, ``qd``, ``tau``: n each); named parameters are substituted
    by their values. ``single``: the forward dynamics' pivot test for code computing in
    single precision (:data:`SINGLE_PIVOT_TOLERANCE`)."""
    S = model.symbolic.with_values()
    n = model.n
    args = {"q": _vector("q", n), "qd": _vector("qd", n), "tau": _vector("tau", n)}
    coords = {**dict(zip(S.q, args["q"], strict=True)), **dict(zip(S.qd, args["qd"],
                                                                   strict=True))}
    out: dict[str, ModelFunction] = {}
    for name, key, symbol, inputs in (
            ("mass_matrix", "mass_matrix", "M", ("q",)),
            ("bias_vector", "bias_vector", "h", ("q", "qd")),
            ("gravity_vector", "gravity_vector", "g", ("q",)),
            ("end_effector_position", "end_effector_position", "p", ("q",)),
            ("end_effector_jacobian", "end_effector_jacobian", "J", ("q",))):
        b = ProgramBuilder()
        sub = b.import_model(S.used_definitions((key,)), coords)
        out[name] = ModelFunction(inputs, symbol, b.build({symbol: b.let_matrix(
            S.compact[key].xreplace(sub))}))
    out["forward_dynamics"] = _forward_dynamics(
        model, args, coords, SINGLE_PIVOT_TOLERANCE if single else PIVOT_TOLERANCE)
    return dict(sorted(out.items())), args


def _forward_dynamics(model: Model, args: dict[str, list[sp.Symbol]],
                      coords: dict[sp.Symbol, sp.Symbol], tolerance: float) -> ModelFunction:
    """qdd (n,) from ``M qdd = tau - h - g - dV_e/dq - D qd`` and the condition 'the
    arguments are finite, M passed the pivot test (every pivot above ``tolerance`` times the
    largest diagonal entry) and qdd is finite'."""
    S = model.symbolic
    n = model.n
    check_solve_size(n, "the mass matrix of the forward dynamics")
    keys = tuple(k for k in ("mass_matrix", "bias_vector", "gravity_vector", "elastic_force",
                             "damping_matrix") if k in S.compact)
    b = ProgramBuilder()
    sub = b.import_model(S.used_definitions(keys), coords)
    M = b.let_matrix(S.compact["mass_matrix"].xreplace(sub))
    rhs = sp.Matrix(args["tau"]) - S.compact["bias_vector"].xreplace(sub) \
        - S.compact["gravity_vector"].xreplace(sub) - S.compact["elastic_force"].xreplace(sub)
    if "damping_matrix" in S.compact:
        D = S.compact["damping_matrix"].xreplace(sub)
        if not D.is_zero_matrix:
            rhs = rhs - D @ sp.Matrix(args["qd"])
    rhs = b.let_matrix(rhs)
    factor = ldlt(b, M, guarded=True)
    qdd = b.let_matrix(ldlt_solve(b, factor, rhs))
    largest = sp.Max(*[M[i, i] for i in range(n)], evaluate=False) if n > 1 else M[0, 0]
    bound = b.let(sp.Float(tolerance) * largest)
    finite = [Finite(x) for name in ("q", "qd", "tau") for x in args[name]]
    finite += [Finite(d) for d in factor.D] + [Finite(x) for x in qdd]
    ok = sp.And(*finite, *[sp.StrictGreaterThan(d, bound) for d in factor.D])
    return ModelFunction(("q", "qd", "tau"), "qdd", b.build({"qdd": qdd, "ok": [ok]}), "ok")
