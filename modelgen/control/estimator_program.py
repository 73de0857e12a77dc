"""The estimator of :mod:`modelgen.control.estimator` as a straight-line SymPy program, for
emission (:func:`estimator_program`): the same arithmetic as
:class:`~modelgen.control.estimator.ReferenceEstimator`, every bound fixed at generation time.

Inputs are the symbols ``gauges[i]``, ``encoders[i]``, ``force[i]``; the state ``started``,
``theta[i]``, ``theta_dot[i]`` and ``x[i]`` (``(e, e_dot)`` for the static estimator,
``(e, e_dot, e_eq)`` for the Kalman filter). Outputs: ``theta``, ``theta_dot``, ``e``,
``e_dot``, ``f_n``, the next ``x``, the flags ``gauge_range`` and ``innovation`` (1.0 or 0.0)
and ``ok`` (every reading finite).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import sympy as sp

from ..program import Clamp, Finite, Program, ProgramBuilder
from .estimator import INNOVATION_LIMIT, MIN_FORCE_PROJECTION, EstimatorDesign


@dataclass(frozen=True)
class EstimatorProgram:
    """The program and the symbols of its inputs and state, by record member."""

    program: Program
    inputs: dict[str, list[sp.Symbol]]
    state: dict[str, list[sp.Symbol]]


def _vector(name: str, n: int) -> list[sp.Symbol]:
    return [sp.Symbol(f"{name}[{i}]", real=True) for i in range(n)]


def _sum(terms: Any) -> sp.Expr:
    """A sum of SymPy terms in one step (0 for none)."""
    return sp.Add(*list(terms))


def _flag(b: ProgramBuilder, conditions: list, name: str) -> sp.Expr:
    if not conditions:
        return sp.Float(0.0)
    return b.let(sp.Piecewise((1.0, sp.Or(*conditions)), (0.0, True)), name)


def estimator_program(design: EstimatorDesign, force: tuple[tuple[sp.Symbol, ...], list, list]
                      ) -> EstimatorProgram:
    """The program of ``design``; ``force`` the coefficients ``R_ee^T n`` on the force
    sensor's axes as a program in the coordinates
    (:func:`~modelgen.model.measurement.force_program`: ``(q, definitions, exprs)``)."""
    d = design
    nj, ne, ng, nf = (d.sizes[k] for k in ("NJ", "NE", "NG", "NF"))
    ns = (3 if d.kind == "kalman" else 2) * ne
    y, enc, yf = _vector("gauges", ng), _vector("encoders", nj), _vector("force", nf)
    started = sp.Symbol("started", real=True)
    theta0, w0, x0 = _vector("theta", nj), _vector("theta_dot", nj), _vector("x", ns)
    b = ProgramBuilder("v")
    a, T = sp.Float(d.rate_alpha), sp.Float(d.period)
    on = sp.Gt(started, 0.5)

    b.section("the encoders: joint angles, rates by a filtered difference")
    theta = [b.let(enc[d.encoder_order[j]], f"theta_{j}") for j in range(nj)]
    rate = [b.let(sp.Piecewise((a * w0[j] + (1 - a) * (theta[j] - theta0[j]) / T, on),
                               (0.0, True)), f"theta_dot_{j}") for j in range(nj)]

    b.section("the gauges: strains less their offsets, the static strain relation")
    strain = [b.let(y[i] - float(d.offset[i]), f"strain_{i}") for i in range(ng)]
    e_static = [b.let(_sum(float(d.E[k, i]) * strain[i] for i in range(ng)
                           if d.E[k, i] != 0.0), f"e_static_{k}")
                for k in range(ne)]
    range_flag = _flag(b, [sp.Gt(sp.Abs(y[i]), float(d.range[i])) for i in range(ng)],
                       "gauge_range")
    innovation_flag: sp.Expr = sp.Float(0.0)
    if d.kind == "static":
        b.section("static: rates by the filtered difference")
        new = e_static + [b.let(sp.Piecewise(
            (a * x0[ne + k] + (1 - a) * (e_static[k] - x0[k]) / T, on), (0.0, True)),
            f"e_dot_{k}") for k in range(ne)]
    else:
        new, innovation_flag = _kalman(b, d, theta, strain, e_static, x0, on)

    b.section("the contact force along the wall's normal, from the force sensor")
    f_n: sp.Expr = sp.Float(0.0)
    if nf:
        q, definitions, exprs = force
        sub = b.import_model(definitions, dict(zip(q, theta + new[:ne], strict=True)))
        c = [b.let(sp.sympify(expr).xreplace(sub), f"force_axis_{i}")
             for i, expr in enumerate(exprs)]
        f_n = b.let(_sum(c[i] * yf[i] for i in range(nf))
                    / sp.Max(_sum(c[i] * c[i] for i in range(nf)), MIN_FORCE_PROJECTION),
                    "f_n")
    ok = sp.And(*[Finite(s) for s in y + enc + yf])
    program = b.build({"theta": theta, "theta_dot": rate, "e": new[:ne],
                       "e_dot": new[ne:2 * ne], "f_n": [f_n], "x_next": new,
                       "gauge_range": [range_flag], "innovation": [innovation_flag],
                       "ok": [ok]})
    return EstimatorProgram(program, {"gauges": y, "encoders": enc, "force": yf},
                            {"started": [started], "theta": theta0, "theta_dot": w0,
                             "x": x0})


def _kalman(b: ProgramBuilder, d: EstimatorDesign, theta: list, strain: list, e_static: list,
            x0: list[sp.Symbol], on: Any) -> tuple[list, sp.Expr]:
    """The Kalman filter's part of the program: the next state (3 NE) and the innovation
    flag."""
    ne, ng = len(d.deflections), len(d.gauges)
    ns = 3 * ne
    b.section("Kalman: the gains' interpolation in the posture")
    u = [b.let(Clamp((theta[j] - float(d.centre[g])) / float(d.half[g]), -1.0, 1.0),
               f"u_{g}") for g, j in enumerate(d.grid_joints)]
    powers = [[sp.Float(1.0)] + [b.let(u[g] ** k) for k in range(1, 1 + max(
        (ks[g] for ks in d.exponents), default=0))] for g in range(len(u))]
    mono = [b.let(sp.Mul(*[powers[g][k] for g, k in enumerate(ks)]))
            for ks in d.exponents]

    def interpolate(coeffs: np.ndarray) -> sp.Expr:
        return b.let(_sum(float(c) * m for c, m in zip(coeffs, mono, strict=True)
                          if c != 0.0))

    b.section("Kalman: prediction, innovation, update")
    xp = [b.let(_sum(interpolate(d.phi[r, c]) * x0[c] for c in range(ns)
                     if np.any(d.phi[r, c])), f"x_pred_{r}")
          for r in range(ns)]
    nu = [b.let(strain[i] - _sum(float(d.Ge[i, k]) * xp[k] for k in range(ne)
                                 if d.Ge[i, k] != 0.0), f"innovation_{i}")
          for i in range(ng)]
    sigma = [interpolate(d.sigma[i]) for i in range(ng)]
    innovation_flag = _flag(b, [sp.Gt(sp.Abs(nu[i]), INNOVATION_LIMIT * sigma[i])
                                for i in range(ng)], "innovation_large")
    updated = [b.let(xp[r] + _sum(interpolate(d.gain[r, i]) * nu[i] for i in range(ng)
                                  if np.any(d.gain[r, i])))
               for r in range(ns)]
    first = e_static + [sp.Float(0.0)] * ne + e_static
    new = [b.let(sp.Piecewise((updated[r], on), (first[r], True)), f"x_next_{r}")
           for r in range(ns)]
    innovation_flag = b.let(sp.Piecewise((innovation_flag, on), (0.0, True)))

    return new, innovation_flag
