"""Test vectors shipped with emitted C: inputs and the reference outputs, for the folder's
``<arm>_check.c`` (``make check``) to compare the emitted code against on any target.

A controller's vectors are steps of :class:`~modelgen.control.ReferenceController` (its pure
``compute``: each case starts from its own integrator state): postures around the nominal one,
singular postures (exactly stretched or aligned joints, found by the reference's damping
flags), a large position error (saturation), integrators at their bound, and refused inputs
(NaN, infinite, beyond a limit). A model-only emission's vectors are the model's functions
(:class:`~modelgen.model.numeric.Model`, CasADi) at random coordinates, and a NaN argument
that the forward dynamics must refuse. Inputs are rounded to 6 significant digits and the
references written with 10, so the files do not depend on the last bit of the machine that
wrote them; the tolerances below are far above that rounding.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:  # pragma: no cover - the controller's vectors import the control package
    from ..control import ControlLaw
    from ..model.numeric import Model

#: The worst difference ``make check`` accepts, relative to max(1, the largest reference
#: value of the case): double precision (the references carry 10 significant digits) ...
TOLERANCE_DOUBLE = 1e-8
#: ... and single precision: float's epsilon is 1.2e-7, but near a singular M21f its damped
#: pseudo-inverse M21f / (|M21f|^2 + mu^2) amplifies the rounding of M21f by up to
#: 1/singular_coupling^2 (1e4 by default); elsewhere the difference stays below 1e-4.
TOLERANCE_SINGLE = 1e-2
#: Random postures of a controller's vectors, random coordinates of a model's.
RANDOM_CASES = 24
SEED = 25


@dataclass(frozen=True)
class Vectors:
    """Test cases as arrays: ``names`` (one line of text per case), ``arrays`` by key, each
    (cases, size) float: for a controller ``in.<input>``, ``state.<member>`` (the state
    before), ``want.<output>``, ``next.<member>`` (the state after) and ``status``; for a
    model ``arg.<q|qd|tau>``, ``want.<function>`` and ``ret.<function>`` (0 or -1)."""

    unit: str
    names: tuple[str, ...]
    arrays: dict[str, np.ndarray]
    tolerance_double: float = TOLERANCE_DOUBLE
    tolerance_single: float = TOLERANCE_SINGLE


def _round(values: Any, digits: int = 6) -> np.ndarray:
    return np.array([float(f"{float(v):.{digits}g}") for v in np.ravel(values)])


def controller_vectors(law: ControlLaw, inputs: tuple[str, ...], outputs: tuple[str, ...],
                       state: tuple[str, ...]) -> Vectors:
    """The step's test vectors (see the module notes); ``inputs``, ``outputs`` and ``state``
    are the emitted records' members, in order."""
    from ..control import ReferenceController
    from ..control.reference import ControllerState
    from ..control.step import parameter_values

    model = law.model
    nj, m, mf = model.n_joints, model.n - model.n_joints, len(law.free_deflection_index)
    P = parameter_values(law.gains)
    ref = ReferenceController(law)
    rng = np.random.default_rng(SEED)
    nominal = np.asarray(law.decomposition.nominal, dtype=float)[:nj]
    theta_limit = np.asarray(P["theta_limit"])
    e_scale = np.minimum(0.01, 0.2 * np.asarray(P["deflection_limit"]))
    f_d = min(10.0, 0.5 * P["force_limit"][0])
    cases: list[tuple[str, dict[str, np.ndarray], ControllerState]] = []
    zero = ControllerState(np.zeros(3), 0.0, np.zeros(mf), False)

    def inputs_at(theta: Any, e: Any, offset: Any, f_n: float, t: float) -> dict[str, Any]:
        theta, e = _round(theta), _round(e)
        p = model.end_effector_position(np.concatenate([theta, e]))
        p_d = _round(np.clip(p + offset, -0.9 * P["reach_limit"][0], 0.9 * P["reach_limit"][0]))
        return {"theta": theta, "e": e, "p_d": p_d, "f_n": _round([f_n]),
                "f_d": _round([f_d]), "t": _round([t])}

    def random_state() -> ControllerState:
        lim = np.asarray(P["integrator_limit"])
        return ControllerState(_round(rng.uniform(-0.2, 0.2, 3) * lim[0]),
                               float(_round([rng.uniform(-0.2, 0.2) * lim[1]])[0]),
                               _round(rng.uniform(-0.2, 0.2, mf) * lim[2]), False)

    cases.append(("nominal posture", inputs_at(nominal, np.zeros(m), np.zeros(3), f_d, 0.0),
                  zero))
    for k in range(RANDOM_CASES):
        theta = np.clip(nominal + rng.uniform(-0.6, 0.6, nj), -0.9 * theta_limit,
                        0.9 * theta_limit)
        cases.append((f"random posture {k}", inputs_at(
            theta, rng.uniform(-1, 1, m) * e_scale, rng.uniform(-0.02, 0.02, 3),
            rng.uniform(0.5, 1.5) * f_d, 0.01 * k), random_state()))
    cases += _singular_cases(ref, nominal, zero, lambda theta: inputs_at(
        theta, np.zeros(m), np.zeros(3), f_d, 0.0))
    direction = rng.normal(size=3)
    cases.append(("large position error (saturation)", inputs_at(
        nominal, np.zeros(m), 0.3 * direction / np.linalg.norm(direction), f_d, 0.0), zero))
    lim = np.asarray(P["integrator_limit"])
    cases.append(("integrators at their bound", inputs_at(nominal, np.zeros(m), [0.02] * 3,
                                                         0.2 * f_d, 0.0),
                  ControllerState(_round(lim[0] * np.ones(3)), float(_round([lim[1]])[0]),
                                  _round(lim[2] * np.ones(mf)), False)))
    bad = inputs_at(nominal, np.zeros(m), np.zeros(3), f_d, 0.0)
    for what, key, value in (("a NaN joint angle", "theta", np.nan),
                             ("an infinite contact force", "f_n", np.inf),
                             ("a joint angle beyond theta_limit", "theta",
                              float(_round([theta_limit[0] + 0.1])[0]))):
        case = {k: v.copy() for k, v in bad.items()}
        case[key][0] = value
        cases.append((f"refused: {what}", case, random_state()))
    return _controller_arrays(ref, cases, inputs, outputs, state)


#: At most this many postures are tried in the search for singular ones.
SINGULAR_CANDIDATES = 200


def _singular_cases(ref: Any, nominal: np.ndarray, state: Any, inputs_at: Any
                    ) -> list[tuple[str, dict[str, np.ndarray], Any]]:
    """Up to two postures where the reference damps the j_theta inverse and two where it
    damps the M21f pseudo-inverse: the nominal posture with one joint, then two, set to 0 or
    +-pi/2 (stretched or aligned links), in order, at most :data:`SINGULAR_CANDIDATES`."""
    from itertools import combinations, product

    from ..control import STATUS_COUPLING_DAMPED, STATUS_JACOBIAN_DAMPED

    values = (0.0, np.pi / 2, -np.pi / 2)
    nj = len(nominal)
    candidates = [((j,), (v,)) for j in range(nj) for v in values]
    candidates += [(pair, vs) for pair in combinations(range(nj), 2)
                   for vs in product(values, repeat=2)]
    found = {STATUS_JACOBIAN_DAMPED: 0, STATUS_COUPLING_DAMPED: 0}
    out = []
    for joints, vs in candidates[:SINGULAR_CANDIDATES]:
        theta = nominal.copy()
        theta[list(joints)] = vs
        case = inputs_at(theta)
        status = _compute(ref, state, case).status
        new = [bit for bit in found if status >= 0 and status & bit and found[bit] < 2]
        if new:
            for bit in new:
                found[bit] += 1
            what = " and ".join(name for bit, name in ((STATUS_JACOBIAN_DAMPED, "j_theta"),
                                                        (STATUS_COUPLING_DAMPED, "M21f"))
                                if status & bit)
            where = ", ".join(f"joint {j} at {v:.4f} rad" for j, v in zip(joints, vs,
                                                                            strict=True))
            out.append((f"singular posture ({what} damped): {where}", case, state))
        if all(n == 2 for n in found.values()):
            break
    return out


def _compute(ref: Any, state: Any, case: dict[str, np.ndarray]) -> Any:
    result, _ = ref.compute(state, case["t"][0], case["theta"], case["e"], case["f_n"][0],
                            case["p_d"], case["f_d"][0])
    return result


def _controller_arrays(ref: Any, cases: list[tuple[str, dict[str, np.ndarray], Any]],
                       inputs: tuple[str, ...], outputs: tuple[str, ...],
                       state: tuple[str, ...]) -> Vectors:
    rows: dict[str, list[np.ndarray]] = {}

    def add(key: str, values: Any) -> None:
        rows.setdefault(key, []).append(np.atleast_1d(np.asarray(values, dtype=float)))

    for _, case, before in cases:
        result, after = ref.compute(before, case["t"][0], case["theta"], case["e"],
                                    case["f_n"][0], case["p_d"], case["f_d"][0])
        if result.status < 0:
            after = before
        for name in inputs:
            add(f"in.{name}", case[name])
        for name in state:
            add(f"state.{name}", _state_value(before, name))
            add(f"next.{name}", _round(_state_value(after, name), 10))
        for name in outputs:
            add(f"want.{name}", _round(getattr(result, name), 10))
        add("status", [result.status])
    return Vectors("controller", tuple(name for name, _, _ in cases),
                   {k: np.vstack(v) for k, v in rows.items()})


def _state_value(state: Any, name: str) -> Any:
    value = getattr(state, name)
    return float(value) if name == "saturated" else value


def model_vectors(model: Model, functions: tuple[tuple[str, tuple[str, ...]], ...]
                  ) -> Vectors:
    """The model functions' test vectors: ``functions`` are (name, argument names)."""
    rng = np.random.default_rng(SEED)
    n, nj = model.n, model.n_joints
    names, args = [], {"q": [], "qd": [], "tau": []}
    for k in range(RANDOM_CASES):
        q = np.concatenate([rng.uniform(-np.pi, np.pi, nj), rng.uniform(-0.01, 0.01, n - nj)])
        names.append(f"random coordinates {k}")
        for name, value in (("q", q), ("qd", rng.uniform(-1, 1, n)),
                            ("tau", rng.uniform(-5, 5, n))):
            args[name].append(_round(value))
    names.append("refused: a NaN coordinate (forward dynamics only)")
    for name in args:
        args[name].append(args[name][0].copy())
    args["q"][-1][0] = np.nan
    arrays = {f"arg.{k}": np.vstack(v) for k, v in args.items()}
    for name, fargs in functions:
        want, ret = [], []
        for i in range(len(names)):
            values = [arrays[f"arg.{a}"][i] for a in fargs]
            value, ok = _model_value(model, name, values)
            want.append(_round(value, 10))
            ret.append([0.0 if ok else -1.0])
        arrays[f"want.{name}"], arrays[f"ret.{name}"] = np.vstack(want), np.vstack(ret)
    return Vectors("model", tuple(names), arrays)


def _model_value(model: Model, name: str, args: list[np.ndarray]) -> tuple[np.ndarray, bool]:
    """The reference of one model function (flattened row-major) and whether it is valid;
    a function other than the forward dynamics is not checked at a NaN argument (NaN out)."""
    if not all(np.all(np.isfinite(a)) for a in args):
        size = {"mass_matrix": model.n ** 2, "end_effector_position": 3,
                "end_effector_jacobian": 3 * model.n}.get(name, model.n)
        return (np.zeros(size), False) if name == "forward_dynamics" \
            else (np.full(size, np.nan), True)
    if name == "forward_dynamics":
        try:
            return np.ravel(model.forward_dynamics(*args)), True
        except (ValueError, ArithmeticError):  # a singular M: refused
            return np.zeros(model.n), False
    return np.ravel(np.asarray(getattr(model, name)(*args), dtype=float)), True
