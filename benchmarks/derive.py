"""Cold derivation times: modelgen against sympy.physics.mechanics (Kane and Lagrange).

Run from the repository root (with modelgen installed, e.g. ``pip install -e .``)::

    python benchmarks/derive.py [--max-links N] [--cap SECONDS] [--repeat R] [--warm]

With ``--warm`` it prints only warm derivation times: ``modelgen.model.derive(arm)`` loading from a
cache in a temporary folder (median of R runs), next to the one cold derivation that filled it.

For ADAM (``modelgen.model.catalogue.adam()``) and the spatial chains ``flexible_chain(n)``,
n = 1..N, it prints a Markdown table of

* modelgen: ``modelgen.model.derive(arm, use_cache=False)`` (SymPy and CasADi sides together) and
  its two parts, ``derive_symbolic`` and ``derive_casadi``, each the median of R runs, with
  SymPy's internal cache cleared before every run (a cold derivation);
* the same mechanical system built with ``sympy.physics.mechanics`` and formulated with
  ``KanesMethod(...).kanes_equations(...)`` and with
  ``LagrangesMethod(L, q).form_lagranges_equations()``, each followed by reading
  ``mass_matrix`` and ``forcing`` (no simplification). Each runs once, in a fresh process that
  is killed at the cap. Only the formulation is timed; building the frames, points, bodies,
  loads and the Lagrangian is timed separately and reported in the checks table;
* "M agrees": the largest absolute difference between Kane's mass matrix and
  ``model.mass_matrix(q)`` at one random configuration.

The baseline is built here, not in the library, from the same :class:`modelgen.Arm` by walking
``arm.chain``; it shares no code with modelgen's derivation, so the checks table (mass matrix
and forcing of both baselines against modelgen at one random (q, qd)) shows that all three
describe one system. The baseline model:

* ``Joint``: a frame turned about ``axis`` by the coordinate (or by ``fixed_angle``); the drive
  inertia is a massless rotor body whose frame turns about a fixed axis of the inertial frame
  by the same coordinate, inertia J about that axis only, so it adds exactly
  ``0.5 * J * qd**2``;
* ``Offset``: a point fixed in the current frame, then a fixed rotation;
* ``ElasticLink``: the tip point at ``(length, dy, dz)`` in the link frame, moving in it
  (``v1pt_theory``), with a particle of ``tip_mass`` (a rigid body in the link frame if there
  is a ``tip_inertia``); past the tip the frame turns by ``3 dz / (2 le)`` about -y, then by
  ``3 dy / (2 le)`` about the new z (slope coupling), then by the twist about x; each bending
  spring ``3 EI / le**3`` (twist ``GJ / le``) is, for Kane, a force pair between the tip and the
  point of the link frame at the undeflected tip (with the reaction torque on the link frame
  that makes the pair derive from the potential), and for Lagrange the potential energy
  ``0.5 k e**2``;
* ``PointMass``: a particle at a point fixed in the current frame;
* gravity ``arm.gravity``: loads ``m g`` for Kane, particle potential energies for Lagrange.
"""

from __future__ import annotations

import argparse
import math
import multiprocessing as mp
import os
import platform
import statistics
import sys
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import casadi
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

import modelgen
from modelgen.model.arm import Arm, ElasticLink, Joint, Offset, PointMass
from modelgen.model.catalogue import adam, flexible_chain
from modelgen.model.derive import derive_casadi, derive_symbolic
from modelgen.model.elastic import CantileverLumpedModel

SEED = 20240611


# ---- the sympy.physics.mechanics baseline ---------------------------------------------------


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
        if isinstance(element, Joint):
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
        elif isinstance(element, ElasticLink):
            point, frame = _elastic_link(system, element, index, point, frame, frame_turned,
                                         add_mass)
        else:
            raise TypeError(f"unknown chain element {element!r}")
    system.lagrangian = Lagrangian(N, *system.bodies) - system.strain_energy
    return system


def _elastic_link(system: MechanicsSystem, link: ElasticLink, index: dict[str, int],
                  root: Point, L: ReferenceFrame, frame_turned: Callable,
                  add_mass: Callable) -> tuple[Point, ReferenceFrame]:
    N = system.N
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


# ---- modelgen -------------------------------------------------------------------------------


def _median_time(fn: Callable[[], Any], repeat: int) -> tuple[float, Any]:
    times, result = [], None
    for _ in range(repeat):
        clear_cache()
        start = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times), result


@dataclass
class Row:
    arm: Arm
    total: float
    sympy_part: float
    casadi_part: float
    kane: BaselineResult
    lagrange: BaselineResult
    M_ref: np.ndarray
    forcing_ref: np.ndarray


def benchmark_arm(arm: Arm, args: argparse.Namespace, skip: set[str],
                  rng: np.random.Generator) -> Row:
    elastic = CantileverLumpedModel()
    total, model = _median_time(lambda: modelgen.derive(arm, use_cache=False), args.repeat)
    sympy_part, _ = _median_time(lambda: derive_symbolic(arm, elastic), args.repeat)
    casadi_part, _ = _median_time(lambda: derive_casadi(arm, elastic), args.repeat)

    n_joints = len(arm.joint_names)
    q = np.concatenate([rng.uniform(-math.pi, math.pi, n_joints),
                        rng.uniform(-0.05, 0.05, model.n - n_joints)])
    qd = rng.uniform(-1.0, 1.0, model.n)
    M_ref = model.mass_matrix(q)
    forcing_ref = -(model.bias_vector(q, qd) + model.gravity_vector(q) + model.elastic_force(q))
    kane, lagrange = (BaselineResult(status="skipped") if method in skip
                      else run_baseline(method, arm, q, qd, args.cap)
                      for method in ("kane", "lagrange"))
    return Row(arm, total, sympy_part, casadi_part, kane, lagrange, M_ref, forcing_ref)


# ---- output ---------------------------------------------------------------------------------


def _seconds(t: float) -> str:
    if t < 1:
        return f"{t:.3f}"
    if t < 100:
        return f"{t:.2f}"
    return f"{t:.0f}"


def _baseline_cell(r: BaselineResult, cap: float) -> str:
    if r.seconds is not None:
        return _seconds(r.seconds)
    return {"cap": f"> {cap:g} s", "skipped": f"> {cap:g} s *", "error": "error"}[r.status]


def _ratio(r: BaselineResult, total: float, cap: float) -> str:
    if r.seconds is not None:
        x = r.seconds / total
        return f"{x:.1f}x" if x < 10 else f"{x:.0f}x"
    if r.status in ("cap", "skipped"):
        return f"> {cap / total:.0f}x"
    return "-"


def _agreement(r: BaselineResult, which: str, ref: np.ndarray) -> str:
    if r.seconds is None:
        return "-"
    if r.status == "eval-cap":
        return "eval > cap"
    value = r.M if which == "M" else r.forcing
    if value is None or value.shape != ref.shape:
        return "shape?" if value is not None else "error"
    diff = float(np.max(np.abs(value - ref)))
    if which != "M":  # relative: the spring forces are large (k ~ 2e4 N/m)
        diff /= max(float(np.max(np.abs(ref))), 1e-300)
    return f"{diff:.0e}"


def print_report(rows: list[Row], args: argparse.Namespace) -> None:
    header = ["arm", "coordinates", "modelgen [s]", "modelgen SymPy [s]", "modelgen CasADi [s]",
              "KanesMethod [s]", "LagrangesMethod [s]", "Kane / modelgen", "M agrees"]
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    for row in rows:
        cells = [row.arm.name, str(len(row.arm.coordinates)), _seconds(row.total),
                 _seconds(row.sympy_part), _seconds(row.casadi_part),
                 _baseline_cell(row.kane, args.cap), _baseline_cell(row.lagrange, args.cap),
                 _ratio(row.kane, row.total, args.cap), _agreement(row.kane, "M", row.M_ref)]
        lines.append("| " + " | ".join(cells) + " |")
    print("\n".join(lines))
    print()
    print(f"Cold derivations (use_cache=False, SymPy cache cleared); modelgen columns: median of "
          f"{args.repeat} runs; Kane and Lagrange: one run each in a fresh process, formulation "
          f"only (equations, mass_matrix, forcing), killed at {args.cap:g} s. "
          "M agrees: max |M_Kane - M_modelgen| at one random configuration.")
    if any(r.kane.status == "skipped" for r in rows):
        print("* not run: a smaller chain already exceeded the cap (use --no-skip to run).")
    print()
    print("Baseline checks at the same random (q, qd): max abs difference from modelgen of the "
          "mass matrix, and max abs difference of the forcing -(h + g + dV_e/dq) relative to its "
          "largest entry; build = time to set up the mechanics model (frames, points, bodies, "
          "loads, Lagrangian), not counted above.")
    print()
    header = ["arm", "Kane M", "Kane forcing", "Lagrange M", "Lagrange forcing", "build [s]"]
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    for row in rows:
        build = row.kane.build if row.kane.build is not None else row.lagrange.build
        cells = [row.arm.name,
                 _agreement(row.kane, "M", row.M_ref),
                 _agreement(row.kane, "f", row.forcing_ref),
                 _agreement(row.lagrange, "M", row.M_ref),
                 _agreement(row.lagrange, "f", row.forcing_ref),
                 _seconds(build) if build is not None else "-"]
        lines.append("| " + " | ".join(cells) + " |")
    print("\n".join(lines))


def machine_info() -> str:
    try:
        nproc = len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        nproc = os.cpu_count() or 0
    return (f"python {platform.python_version()}, sympy {sp.__version__}, casadi "
            f"{casadi.__version__}, numpy {np.__version__}, modelgen {modelgen.__version__}, "
            f"nproc {nproc}, {platform.system()} {platform.machine()}")


def warm_report(arms: list[Arm], repeat: int) -> None:
    """Warm derivations: ``modelgen.model.derive(arm)`` loading from a cache in a temporary folder
    (filled by one derivation first), SymPy's cache cleared before every run; median of
    ``repeat`` runs."""
    import tempfile

    lines = ["| arm | coordinates | cold [s] | warm [s] |", "|---|---|---|---|"]
    with tempfile.TemporaryDirectory() as folder:
        os.environ["MODELGEN_CACHE_DIR"] = folder
        for arm in arms:
            clear_cache()
            start = time.perf_counter()
            modelgen.derive(arm)
            cold = time.perf_counter() - start

            def warm(arm: Arm = arm) -> modelgen.Model:
                model = modelgen.derive(arm)
                assert model.from_cache
                return model

            seconds, _ = _median_time(warm, repeat)
            lines.append(f"| {arm.name} | {len(arm.coordinates)} | {_seconds(cold)} | "
                         f"{_seconds(seconds)} |")
    print("\n".join(lines))
    print()
    print(f"Warm derivations (from the cache; SymPy cache cleared): median of {repeat} runs.")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--max-links", type=int, default=7, metavar="N",
                        help="largest flexible_chain(n) (default 7)")
    parser.add_argument("--cap", type=float, default=120.0, metavar="SECONDS",
                        help="time limit of each Kane / Lagrange run (default 120)")
    parser.add_argument("--repeat", type=int, default=3, metavar="R",
                        help="runs per modelgen timing; the median is reported (default 3)")
    parser.add_argument("--no-skip", action="store_true",
                        help="run Kane and Lagrange on every chain, even after a smaller chain "
                             "exceeded the cap")
    parser.add_argument("--warm", action="store_true",
                        help="time warm derivations from the cache only (no baselines)")
    args = parser.parse_args(argv)
    if args.max_links < 1 or args.repeat < 1 or args.cap <= 0:
        parser.error("--max-links and --repeat must be at least 1, --cap positive")

    print(machine_info())
    print()
    rng = np.random.default_rng(SEED)
    arms = [adam()] + [flexible_chain(n) for n in range(1, args.max_links + 1)]
    if args.warm:
        warm_report(arms, args.repeat)
        return 0
    rows: list[Row] = []
    capped: set[str] = set()  # methods that exceeded the cap on a chain
    for arm in arms:
        is_chain = arm.name.startswith("chain")
        row = benchmark_arm(arm, args, capped if is_chain and not args.no_skip else set(), rng)
        if is_chain:
            capped |= {m for m, r in (("kane", row.kane), ("lagrange", row.lagrange))
                       if r.status == "cap"}
        print(f"[{arm.name}] modelgen {row.total:.3f} s, Kane {_baseline_cell(row.kane, args.cap)}"
              f", Lagrange {_baseline_cell(row.lagrange, args.cap)}", file=sys.stderr, flush=True)
        rows.append(row)
    print_report(rows, args)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
