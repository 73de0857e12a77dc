"""The measurement model ``y = h(q, f_n, n)``: what an arm's sensors (its ``sensors:`` section,
:mod:`modelgen.model.sensors`) read at the coordinates ``q``, for a contact force ``f_n`` [N]
pressing the hand along the world unit normal ``n``, noise-free.

The readings, in order (:attr:`MeasurementModel.names`):

* each strain gauge: ``bridge_factor * strain + offset`` [-], the strain linear in the link's
  coordinates as the link's field says (:func:`~modelgen.model.fields.strain.
  gauge_coefficients`: the same field as the dynamics);
* each encoder: its joint's coordinate [rad or m] (quantised in simulation, not here);
* each axis the force sensor reads: ``f_n (R_ee^T n)_axis`` [N], the force the hand presses
  with, in the end-effector frame (the frame reached at the end of the chain, ``R_ee`` its
  world orientation); a frictionless wall exerts nothing else.

:func:`measurement_model` gives the numbers (the gauge matrix, offsets, noise levels),
:func:`measurement_symbolic` the SymPy form (what ``modelgen show`` prints) and
:func:`measurement_casadi` a CasADi function ``h(q, f_n, n)``.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from .arm import Arm
from .fields.strain import gauge_coefficients

_AXIS_INDEX = {"x": 0, "y": 1, "z": 2}


@dataclass(frozen=True)
class MeasurementModel:
    """The numbers of an arm's measurement model (module docstring).

    ``names``, ``kinds`` (``strain``, ``encoder``, ``force``), ``units`` and ``noise`` (the
    standard deviation of each reading, in its unit) per reading; ``gauge_matrix`` (G, n) the
    gauge readings per unit coordinate (bridge factor included), ``gauge_offset`` (G,) and
    ``gauge_range`` (G,) [-]; ``encoder_index`` the coordinate each encoder reads and
    ``encoder_resolution`` its quantisation step (0 for one given by its noise);
    ``force_axes`` the end-effector axes (0, 1, 2) the force sensor reads, ``force_cutoff``
    [Hz] its filter's cut-off (0 without a force sensor)."""

    names: tuple[str, ...]
    kinds: tuple[str, ...]
    units: tuple[str, ...]
    noise: np.ndarray
    gauge_matrix: np.ndarray
    gauge_offset: np.ndarray
    gauge_range: np.ndarray
    encoder_index: tuple[int, ...]
    encoder_resolution: np.ndarray
    force_axes: tuple[int, ...]
    force_cutoff: float

    @property
    def n_gauges(self) -> int:
        return len(self.gauge_offset)

    @property
    def n_readings(self) -> int:
        return len(self.names)

    def gauge_readings(self, q: Any) -> np.ndarray:
        """The gauges' noise-free readings (G,) at the coordinates ``q`` (n,)."""
        return self.gauge_matrix @ np.asarray(q, dtype=float) + self.gauge_offset


def measurement_model(arm: Arm) -> MeasurementModel:
    """The numbers of ``arm``'s measurement model (empty arrays for an arm without sensors).
    Raises :class:`~modelgen.errors.ArmError` for a gauge its link's field does not cover."""
    s = arm.sensors
    index = {name: i for i, name in enumerate(arm.coordinates)}
    links = {link.name: link for link in arm.elastic_links}
    G = np.zeros((len(s.strain_gauges), len(arm.coordinates)))
    for row, gauge in enumerate(s.strain_gauges):
        link = links[gauge.link]
        for k, c in gauge_coefficients(link, gauge).items():
            G[row, index[link.deflections[k]]] += gauge.bridge_factor * c
    units = {j.name: j.unit for j in arm.joints}
    force = s.force
    names = tuple(g.name for g in s.strain_gauges) + tuple(e.joint for e in s.encoders) + (
        tuple(f"force_{a}" for a in force.axes) if force else ())
    kinds = (("strain",) * len(s.strain_gauges) + ("encoder",) * len(s.encoders)
             + (("force",) * len(force.axes) if force else ()))
    readings_units = (("-",) * len(s.strain_gauges) + tuple(units[e.joint] for e in s.encoders)
                      + (("N",) * len(force.axes) if force else ()))
    noise = ([g.noise for g in s.strain_gauges]
             + [e.noise if e.noise is not None else e.resolution / np.sqrt(12.0)
                for e in s.encoders]
             + ([force.noise] * len(force.axes) if force else []))
    return MeasurementModel(
        names=names, kinds=kinds, units=readings_units, noise=np.array(noise, dtype=float),
        gauge_matrix=G, gauge_offset=np.array([g.offset for g in s.strain_gauges]),
        gauge_range=np.array([g.range for g in s.strain_gauges]),
        encoder_index=tuple(index[e.joint] for e in s.encoders),
        encoder_resolution=np.array([e.resolution or 0.0 for e in s.encoders]),
        force_axes=tuple(_AXIS_INDEX[a] for a in force.axes) if force else (),
        force_cutoff=force.cutoff if force else 0.0)


def _readings(arm: Arm, b: Any, q: list, f_n: Any, normal: list) -> list:
    """The readings on backend ``b`` (the walk gives ``R_ee`` when the force is read)."""
    from .fields import check_fields
    from .kinematics import walk_chain

    mm = measurement_model(arm)
    out: list = []
    for row in range(mm.n_gauges):
        value: Any = float(mm.gauge_offset[row])
        for col in np.flatnonzero(mm.gauge_matrix[row]):
            value = value + float(mm.gauge_matrix[row, col]) * q[col]
        out.append(value)
    out += [q[i] for i in mm.encoder_index]
    if mm.force_axes:
        check_fields(arm)
        R = walk_chain(arm, b, q, [0] * len(q)).end_effector.R
        for axis in mm.force_axes:
            out.append(f_n * sum(R[k][axis] * normal[k] for k in range(3)))
    return out


def measurement_symbolic(arm: Arm) -> tuple[tuple[Any, ...], Any, tuple[Any, ...], Any]:
    """``h`` in SymPy: ``(q, f_n, n, y)``, ``q`` the coordinates' symbols (named as in the
    model), ``f_n`` and ``n = (n_x, n_y, n_z)`` symbols and ``y`` a column Matrix of the
    readings, every intermediate substituted."""
    import sympy as sp

    from .sympy_backend import SympyBackend

    q = tuple(sp.Symbol(name) for name in arm.coordinates)
    f_n = sp.Symbol("f_n")
    n = sp.symbols("n_x n_y n_z")
    b = SympyBackend()
    y = sp.Matrix(_readings(arm, b, list(q), f_n, list(n)))
    sub: dict = {}
    for symbol, expr in b.definitions:
        sub[symbol] = expr.xreplace(sub)
    return q, f_n, n, y.xreplace(sub)


def force_program(arm: Arm, normal: Any) -> tuple[tuple[Any, ...], list, list]:
    """The force sensor's coefficients ``(R_ee^T n)`` on its axes, for the unit normal
    ``normal`` (3 numbers), as a SymPy straight-line program: ``(q, definitions, exprs)``,
    ``definitions`` the walk's ``(symbol, expression)`` pairs in order, ``exprs`` (NF) in
    them and the coordinates' symbols ``q``; none without a force sensor."""
    import sympy as sp

    from .fields import check_fields
    from .kinematics import walk_chain
    from .sympy_backend import SympyBackend

    q = tuple(sp.Symbol(name) for name in arm.coordinates)
    mm = measurement_model(arm)
    if not mm.force_axes:
        return q, [], []
    check_fields(arm)
    b = SympyBackend()
    R = walk_chain(arm, b, list(q), [0] * len(q)).end_effector.R
    exprs = [sum(sp.sympify(R[k][axis]) * float(normal[k]) for k in range(3))
             for axis in mm.force_axes]
    return q, list(b.definitions), exprs


def measurement_casadi(arm: Arm) -> Any:
    """``h`` as a CasADi Function ``h(q[n], f_n, n[3]) -> y[readings]``."""
    import casadi as ca

    from .backends import CasadiBackend

    size = len(arm.coordinates)
    q, f_n, n = ca.SX.sym("q", size), ca.SX.sym("f_n"), ca.SX.sym("n", 3)
    y = _readings(arm, CasadiBackend(), [q[i] for i in range(size)], f_n,
                  [n[i] for i in range(3)])
    return ca.Function("h", [q, f_n, n], [ca.vertcat(*y) if y else ca.SX(0, 1)],
                       ["q", "f_n", "n"], ["y"])


def measurement_text(arm: Arm) -> str:
    """``h`` as plain text, one reading a line (what ``modelgen show`` appends for an arm with
    sensors), a force reading in the entries ``R_ee[k, axis]`` of the end-effector frame's
    world orientation (the walk's kinematics); empty for an arm without sensors."""
    if arm.sensors.empty:
        return ""
    import sympy as sp

    mm = measurement_model(arm)
    q = [sp.Symbol(name) for name in arm.coordinates]
    f_n, n = sp.Symbol("f_n"), sp.symbols("n_x n_y n_z")
    rows = _readings(replace(arm, sensors=replace(arm.sensors, force=None)), None, q, f_n,
                     list(n))
    for axis in mm.force_axes:
        rows.append(f_n * sum(sp.Symbol(f"R_ee[{k},{axis}]") * n[k] for k in range(3)))
    lines = ["", "measurement model y = h(q, f_n, n) (n: the wall's unit normal, world frame; "
                 "R_ee: the end-effector frame's orientation)"]
    from .readable import rounded

    for name, unit, expr in zip(mm.names, mm.units, rows, strict=True):
        lines.append(f"  {name} [{unit}] = {rounded(expr)}")  # in the data's precision
    return "\n".join(lines) + "\n"
