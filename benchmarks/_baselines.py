"""The baselines of ``derive.py``: an arm's equations of motion by sympy.physics.mechanics'
Kane's and Lagrange's methods, each run in a fresh process under a time cap.

The construction of each element is described in ``derive.py``'s docstring.
"""

from __future__ import annotations

import math
import multiprocessing as mp
import sys
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import sympy as sp
from sympy.core.cache import clear_cache
from sympy.physics.mechanics import (
    KanesMethod,
    LagrangesMethod,
    Lagrangian,
    Particle,
    Point,
    ReferenceFrame,
    RigidBody,
    dynamicsymbols,
    inertia,
)

from modelgen.model.arm import Arm
from modelgen.model.elements import ElasticLink, Joint, Offset, PointMass
from modelgen.model.elements import RigidBody as BodyElement


@dataclass
class MechanicsSystem:
    """The arm as sympy.physics.mechanics objects."""

    N: ReferenceFrame
    q: list
    u: list
    kd: list
    bodies: list = field(default_factory=list)
    loads: list = field(default_factory=list)
    strain_energy: Any = sp.S.Zero
    lagrangian: Any = None


def _number(x: float) -> sp.Expr:
    """An integer-valued float as an exact Integer (keeps 0 and 1 out of the products)."""
    return sp.Integer(int(x)) if float(x).is_integer() else sp.Float(x)


def _angle(a: float) -> sp.Expr:
    """A fixed angle; multiples of pi/2 exactly, so cos(pi/2) is 0 and not 6e-17."""
    k = a / (math.pi / 2)
    if abs(k - round(k)) < 1e-12:
        return sp.pi * sp.Integer(round(k)) / 2
    return sp.Float(a)


def _vector(components: tuple[float, float, float], frame: ReferenceFrame) -> Any:
    return sum((_number(c) * e for c, e in zip(components, (frame.x, frame.y, frame.z), strict=True)
                if c != 0), start=0 * frame.x)


def build_mechanics(arm: Arm) -> MechanicsSystem:
    """The mechanical system of ``arm`` in sympy.physics.mechanics, walking ``arm.chain``."""
    q = [dynamicsymbols(name) for name in arm.coordinates]
    u = [dynamicsymbols(f"u_{name}") for name in arm.coordinates]
    index = {name: i for i, name in enumerate(arm.coordinates)}
    N = ReferenceFrame("N")
    origin = Point("O")
    origin.set_vel(N, 0)
    kd = [qi.diff() - ui for qi, ui in zip(q, u, strict=True)]
    system = MechanicsSystem(N=N, q=q, u=u, kd=kd)
    gravity = _vector(arm.gravity, N)
    counter = iter(range(10**6))

    def frame_turned(parent: ReferenceFrame, axis: Any, angle: Any, hint: str) -> ReferenceFrame:
        return parent.orientnew(f"F{next(counter)}_{hint}", "Axis", (angle, axis))

    def add_mass(name: str, point: Point, frame: ReferenceFrame, mass: float,
                 tip_inertia: Any = None) -> None:
        if tip_inertia is None:
            body = Particle(name, point, _number(mass))
        else:
            dyadic = inertia(frame, *(_number(tip_inertia[i][i]) for i in range(3)),
                             _number(tip_inertia[0][1]), _number(tip_inertia[1][2]),
                             _number(tip_inertia[0][2]))
            body = RigidBody(name, point, frame, _number(mass), (dyadic, point))
        body.potential_energy = -body.mass * gravity.dot(point.pos_from(origin))
        system.bodies.append(body)
        system.loads.append((point, body.mass * gravity))

    point = origin
    if any(arm.base_translation):
        point = origin.locatenew("base", _vector(arm.base_translation, N))
        point.set_vel(N, 0)
    frame = N
    if arm.base_angle != 0:
        frame = frame_turned(N, _vector(arm.base_axis, N), _angle(arm.base_angle), "base")

    for element in arm.chain:
        if isinstance(element, Joint) and element.is_prismatic:
            point = _prismatic(system, element, index, point, frame)
        elif isinstance(element, Joint):
            if element.is_coordinate:
                qk = q[index[element.name]]
                frame = frame_turned(frame, _vector(element.axis, frame), qk, element.name)
                if element.drive_inertia:
                    rotor = N.orientnew(f"rotor_{element.name}", "Axis", (qk, N.z))
                    J = _number(element.drive_inertia)
                    system.bodies.append(RigidBody(f"drive_{element.name}", origin, rotor, 0,
                                                   (inertia(rotor, 0, 0, J), origin)))
            elif element.fixed_angle != 0:
                frame = frame_turned(frame, _vector(element.axis, frame),
                                     _angle(element.fixed_angle), element.name)
        elif isinstance(element, Offset):
            if any(element.translation):
                moved = point.locatenew(f"P{next(counter)}", _vector(element.translation, frame))
                moved.v2pt_theory(point, N, frame)
                point = moved
            if element.angle != 0:
                frame = frame_turned(frame, _vector(element.axis, frame), _angle(element.angle),
                                     "offset")
        elif isinstance(element, PointMass):
            at = point.locatenew(element.name, _vector(element.position, frame))
            at.v2pt_theory(point, N, frame)
            add_mass(element.name, at, frame, element.mass)
        elif isinstance(element, BodyElement):
            # the centre of mass is fixed in the current frame; the inertia is about it
            at = point.locatenew(element.name, _vector(element.com, frame))
            at.v2pt_theory(point, N, frame)
            add_mass(element.name, at, frame, element.mass,
                     element.inertia if element.has_rotary_inertia else None)
        elif isinstance(element, ElasticLink):
            point, frame = _elastic_link(system, element, index, point, frame, frame_turned,
                                         add_mass)
        else:
            raise TypeError(f"unknown chain element {element!r}")
    system.lagrangian = Lagrangian(N, *system.bodies) - system.strain_energy
    return system


def _prismatic(system: MechanicsSystem, joint: Joint, index: dict[str, int], point: Point,
               frame: ReferenceFrame) -> Point:
    """The point past a prismatic joint: moved along ``axis`` (current frame) by the coordinate
    (or by ``fixed_position``); the frame does not turn. The drive inertia J [kg] is a particle
    moving with the coordinate's rate along a fixed axis, outside gravity, so it adds exactly
    ``0.5 * J * qd**2``."""
    N = system.N
    axis = _vector(joint.axis, frame)
    if not joint.is_coordinate:
        if not joint.fixed_position:
            return point
        moved = point.locatenew(f"{joint.name}_fixed", _number(joint.fixed_position) * axis)
        moved.v2pt_theory(point, N, frame)
        return moved
    s = system.q[index[joint.name]]
    moved = point.locatenew(joint.name, s * axis)
    moved.set_vel(frame, s.diff() * axis)
    moved.v1pt_theory(point, N, frame)
    if joint.drive_inertia:
        slider = Point(f"drive_{joint.name}")
        slider.set_vel(N, s.diff() * N.x)
        system.bodies.append(Particle(f"drive_{joint.name}", slider,
                                      _number(joint.drive_inertia)))
    return moved


def _elastic_link(system: MechanicsSystem, link: ElasticLink, index: dict[str, int],
                  root: Point, L: ReferenceFrame, frame_turned: Callable,
                  add_mass: Callable) -> tuple[Point, ReferenceFrame]:
    N = system.N
    if link.mass_per_length or link.field != "cantilever":
        raise ValueError(f"{link.name}: rod mass and beam fields are not modelled by this "
                         "baseline")
    le = _number(link.elastic_length)
    bending_names = link.deflections[:len(link.bending)]
    e = {d: system.q[index[name]] for d, name in zip(link.bending, bending_names, strict=True)}
    unit = {"y": L.y, "z": L.z}
    rest = root.locatenew(f"{link.name}_rest", _number(link.length) * L.x)
    rest.v2pt_theory(root, N, L)
    r = sum((e[d] * unit[d] for d in link.bending), start=0 * L.x)
    tip = rest.locatenew(link.name, r)
    tip.set_vel(L, r.dt(L))
    tip.v1pt_theory(root, N, L)
    add_mass(link.name, tip, L, link.tip_mass, link.tip_inertia)

    force = 0 * L.x
    for d in link.bending:
        k = 3 * _number(link.flexural_rigidity(d)) / le**3
        force -= k * e[d] * unit[d]
        system.strain_energy += k * e[d] ** 2 / 2
    system.loads += [(tip, force), (rest, -force)]
    torque = -(r ^ force)  # zero for equal stiffnesses; keeps the pair conservative otherwise
    if torque != 0 * L.x:
        system.loads.append((L, torque))

    frame = L
    slope = sp.Integer(3) / (2 * le)
    if link.slope_coupling:
        if "z" in e:
            frame = frame_turned(frame, -frame.y, slope * e["z"], f"{link.name}_sz")
        if "y" in e:
            frame = frame_turned(frame, frame.z, slope * e["y"], f"{link.name}_sy")
    if link.twist:
        tw = system.q[index[link.deflections[len(link.bending)]]]
        kt = _number(link.GJ) / le
        before = frame
        frame = frame_turned(before, before.x, tw, f"{link.name}_tw")
        system.loads += [(frame, -kt * tw * frame.x), (before, kt * tw * before.x)]
        system.strain_energy += kt * tw**2 / 2
    return tip, frame


def _evaluate(matrix: sp.Matrix, values: dict) -> np.ndarray:
    return np.array(matrix.xreplace(values).evalf(), dtype=float)


def _baseline_worker(method: str, arm: Arm, q_num: list[float], qd_num: list[float],
                     conn: Any) -> None:
    """Child process: build, formulate (timed), then evaluate M and forcing at (q, qd)."""
    try:
        clear_cache()
        start = time.perf_counter()
        system = build_mechanics(arm)
        conn.send(("built", time.perf_counter() - start))
        start = time.perf_counter()
        if method == "kane":
            kane = KanesMethod(system.N, q_ind=system.q, u_ind=system.u, kd_eqs=system.kd)
            kane.kanes_equations(system.bodies, system.loads)
            M, forcing = kane.mass_matrix, kane.forcing
        else:
            lagrange = LagrangesMethod(system.lagrangian, system.q, frame=system.N)
            lagrange.form_lagranges_equations()
            M, forcing = lagrange.mass_matrix, lagrange.forcing
        conn.send(("formulated", time.perf_counter() - start))
        values: dict = {}
        for qi, ui, a, b in zip(system.q, system.u, q_num, qd_num, strict=True):
            values[qi.diff()] = sp.Float(b)
            values[ui] = sp.Float(b)
            values[qi] = sp.Float(a)
        conn.send(("evaluated", (_evaluate(M, values), _evaluate(forcing, values).reshape(-1))))
    except Exception:  # noqa: BLE001 - reported to the parent, which prints it
        conn.send(("error", traceback.format_exc()))
    finally:
        conn.close()


@dataclass
class BaselineResult:
    build: float | None = None
    seconds: float | None = None
    M: np.ndarray | None = None
    forcing: np.ndarray | None = None
    status: str = "ok"  # ok | cap | eval-cap | error | skipped


def run_baseline(method: str, arm: Arm, q: np.ndarray, qd: np.ndarray,
                 cap: float) -> BaselineResult:
    """Run one baseline in a fresh process; each stage (build, formulate, evaluate) gets
    ``cap`` seconds (process start-up and imports do not count)."""
    ctx = mp.get_context("spawn")
    receiver, sender = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_baseline_worker, args=(method, arm, list(q), list(qd), sender),
                       daemon=True)
    proc.start()
    sender.close()
    out = BaselineResult()
    try:
        # start-up (a fresh interpreter importing sympy) gets a generous extra allowance
        for stage, timeout in (("built", cap + 60.0), ("formulated", cap), ("evaluated", cap)):
            if not receiver.poll(timeout):
                out.status = {"built": "cap", "formulated": "cap"}.get(stage, "eval-cap")
                return out
            try:
                kind, payload = receiver.recv()
            except EOFError:
                out.status = "error"
                print(f"[{method} {arm.name}] the process died (exit {proc.exitcode})",
                      file=sys.stderr)
                return out
            if kind == "error":
                out.status = "error"
                print(f"[{method} {arm.name}] {payload}", file=sys.stderr)
                return out
            if kind == "built":
                out.build = payload
            elif kind == "formulated":
                out.seconds = payload
            else:
                out.M, out.forcing = payload
        return out
    finally:
        if proc.is_alive():
            proc.kill()
        proc.join()
        receiver.close()
