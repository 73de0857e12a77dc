"""Cold derivation times: modelgen against sympy.physics.mechanics (Kane and Lagrange).

Run from the repository root (with modelgen installed, e.g. ``pip install -e .``)::

    python benchmarks/derive.py [--max-links N] [--cap SECONDS] [--repeat R] [--warm]

With ``--warm`` it prints only warm derivation times: ``modelgen.model.derive(arm)`` loading from a
cache in a temporary folder (median of R runs), next to the one cold derivation that filled it.

For ADAM (``modelgen.model.catalogue.adam()``), the spatial chains ``flexible_chain(n)``,
n = 1..N, and the Franka Panda imported from its URDF (``arms/urdf/panda.urdf``, chain
``panda_link0`` to ``panda_link8``, the hand locked on it: :func:`panda_arms`), rigid
(``panda``: 7 joints, 8 bodies with full inertia) and with the two long links elastic
(``panda_flex``: the flex file ``arms/urdf/panda.flex.yaml``, 11 coordinates), it prints a
Markdown table of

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
* ``RigidBody``: a rigid body at its centre of mass, fixed in the current frame, with its
  inertia dyadic about it;
* a prismatic ``Joint``: a point moved along ``axis`` by the coordinate (its drive inertia a
  particle moving at the coordinate's rate, outside gravity);
* gravity ``arm.gravity``: loads ``m g`` for Kane, particle potential energies for Lagrange.

ADAM also runs in the beam field (:func:`beam_arms`): ``adam_beam`` (massless rods: one exact
element per link, the tip rotations condensed) and ``adam_beam_rods`` (the steel rods' mass,
4 elements per link: 40 node coordinates), beside the cantilever field's ``adam``; the
baselines model the cantilever field only, so they are not run on these rows ("n/a").

The deep chains ``deep6``, ``deep10``, ``deep14`` (:func:`deep_chain`: a yaw joint, then n
times a pitch joint and an elastic link bending in both planes, 3n + 1 = 19, 31, 43
coordinates) measure how the derivation grows with the depth of a chain.

``--arms`` picks rows by name (e.g. ``--arms panda,panda_flex``). Targets: ADAM <= 0.2 s,
ADAM in the beam field with the rods' mass <= 1 s, six links <= 2 s, the Panda <= 2 s rigid
and <= 4 s flexible, the deep chain of 31 coordinates <= 2 s and of 43 <= 4 s, and from 19 to
43 coordinates a growth of at most the square of the coordinate ratio (cold, modelgen total).
"""

from __future__ import annotations

import argparse
import logging
import math
import os
import platform
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import yaml
from _baselines import BaselineResult, run_baseline
from _common import load_average, median_time, nproc, versions
from sympy.core.cache import clear_cache

import modelgen
from modelgen.model.arm import Arm
from modelgen.model.catalogue import ARMS_DIR, adam, flexible_chain
from modelgen.model.derive import derive_casadi, derive_symbolic
from modelgen.model.fields import arm_with_field
from modelgen.model.urdf import import_urdf

SEED = 20240611
#: Cold-derivation targets [s] by arm name (modelgen total).
TARGETS = {"adam": 0.2, "adam_beam_rods": 1.0, "chain6": 2.0, "panda": 2.0, "panda_flex": 4.0,
           "deep10": 2.0, "deep14": 4.0}
#: The deep chains' links (19, 31 and 43 coordinates) and the pair whose growth is bounded by
#: the square of their coordinate ratio.
DEEP_LINKS = (6, 10, 14)
GROWTH = ("deep6", "deep14")
#: ADAM's rods (paper): steel, 13 mm (link 3) and 10 mm (link 5).
ADAM_RODS = {"link3": 0.013, "link5": 0.010}
STEEL_DENSITY = 7850.0  # kg/m^3
#: Rows the baselines do not model (the beam field).
NO_BASELINE = {"adam_beam", "adam_beam_rods"}


def beam_arms() -> list[Arm]:
    """ADAM in the beam field: massless rods (``adam_beam``), and with the steel rods' mass
    (density and diameter on each elastic link) in 4 elements per link (``adam_beam_rods``,
    the default element count)."""
    massless = replace(arm_with_field(adam(), "beam"), name="adam_beam")
    data = yaml.safe_load((ARMS_DIR / "adam.yaml").read_text())
    data.update(name="adam_beam_rods", field="beam")  # the arm-wide field key
    for element in data["chain"]:
        if element.get("type") == "elastic_link":
            element.update(density=STEEL_DENSITY, diameter=ADAM_RODS[element["name"]],
                           elements=4)
    return [massless, modelgen.arm_from_dict(data)]


def deep_chain(n: int) -> Arm:
    """A yaw joint (about z), then ``n`` times a pitch joint (about y) and an elastic link
    (0.4 m, 0.3 m elastic, EI 200 N m^2 in both planes, a 0.5 kg tip): 3n + 1 coordinates."""
    chain: list[dict[str, Any]] = [{"type": "joint", "name": "yaw", "axis": [0, 0, 1],
                                    "drive_inertia": 0.05}]
    for k in range(1, n + 1):
        chain.append({"type": "joint", "name": f"p{k}", "axis": [0, 1, 0],
                      "drive_inertia": 0.05})
        chain.append({"type": "elastic_link", "name": f"l{k}", "length": 0.4,
                      "elastic_length": 0.3, "EI": 200.0, "tip_mass": 0.5,
                      "deflections": [f"dy{k}", f"dz{k}"]})
    return modelgen.arm_from_dict({"name": f"deep{n}", "gravity": [0, 0, -9.81],
                                   "chain": chain, "end_effector": {"point": [0, 0, 0]}})


def panda_arms() -> list[Arm]:
    """The Panda of ``arms/urdf/panda.urdf`` cut at ``panda_link8``: rigid, and with the two
    elastic links of ``arms/urdf/panda.flex.yaml`` (what ``modelgen import-urdf`` writes)."""
    urdf = ARMS_DIR / "urdf" / "panda.urdf"
    quiet = logging.getLogger("modelgen")
    level = quiet.level
    quiet.setLevel(logging.ERROR)  # the URDF's non-standard <dynamics> attributes: reported
    try:
        return [modelgen.arm_from_dict(import_urdf(urdf, tip="panda_link8", name="panda")),
                modelgen.arm_from_dict(import_urdf(urdf, ARMS_DIR / "urdf" / "panda.flex.yaml",
                                                   tip="panda_link8", name="panda_flex"))]
    finally:
        quiet.setLevel(level)


# ---- modelgen -------------------------------------------------------------------------------


def _median_time(fn: Callable[[], Any], repeat: int) -> tuple[float, Any]:
    """:func:`_common.median_time` with SymPy's cache cleared before every run."""
    return median_time(fn, repeat, before=clear_cache)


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
    total, model = _median_time(lambda: modelgen.derive(arm, use_cache=False), args.repeat)
    sympy_part, _ = _median_time(lambda: derive_symbolic(arm), args.repeat)
    casadi_part, _ = _median_time(lambda: derive_casadi(arm), args.repeat)

    n_joints = len(arm.joint_names)
    q = np.concatenate([rng.uniform(-math.pi, math.pi, n_joints),
                        rng.uniform(-0.05, 0.05, model.n - n_joints)])
    qd = rng.uniform(-1.0, 1.0, model.n)
    M_ref = model.mass_matrix(q)
    forcing_ref = -(model.bias_vector(q, qd) + model.gravity_vector(q) + model.elastic_force(q))
    kane, lagrange = (BaselineResult(status="n/a") if arm.name in NO_BASELINE
                      else BaselineResult(status="skipped") if method in skip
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
    return {"cap": f"> {cap:g} s", "skipped": f"> {cap:g} s *", "error": "error",
            "n/a": "n/a"}[r.status]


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
    verdicts = [f"{row.arm.name} <= {TARGETS[row.arm.name]:g} s "
                f"{'met' if row.total <= TARGETS[row.arm.name] else 'NOT met'} "
                f"({_seconds(row.total)} s)" for row in rows if row.arm.name in TARGETS]
    by_name = {row.arm.name: row for row in rows}
    if all(name in by_name for name in GROWTH):
        small, large = (by_name[name] for name in GROWTH)
        ratio = large.total / small.total
        bound = (len(large.arm.coordinates) / len(small.arm.coordinates)) ** 2
        verdicts.append(f"{GROWTH[1]} / {GROWTH[0]} <= {bound:.2f} (coordinates "
                        f"{len(large.arm.coordinates)} / {len(small.arm.coordinates)}, squared) "
                        f"{'met' if ratio <= bound else 'NOT met'} ({ratio:.2f})")
    if verdicts:
        print("Targets (cold, modelgen total): " + "; ".join(verdicts) + ".")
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
    load = load_average()
    return (f"python {platform.python_version()}, {versions('sympy', 'casadi', 'numpy')}, "
            f"modelgen {modelgen.__version__}, nproc {nproc()}, "
            f"{platform.system()} {platform.machine()}"
            + (f", load average {load} (1, 5, 15 min)" if load is not None else ""))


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
    parser.add_argument("--arms", metavar="NAMES",
                        help="comma-separated arm names to run (default: all), e.g. "
                             "adam,panda,panda_flex")
    args = parser.parse_args(argv)
    if args.max_links < 1 or args.repeat < 1 or args.cap <= 0:
        parser.error("--max-links and --repeat must be at least 1, --cap positive")

    arms = ([adam(), *beam_arms()] + [flexible_chain(n) for n in range(1, args.max_links + 1)]
            + panda_arms() + [deep_chain(n) for n in DEEP_LINKS])
    if args.arms:
        wanted = [name.strip() for name in args.arms.split(",") if name.strip()]
        unknown = sorted(set(wanted) - {arm.name for arm in arms})
        if unknown:
            parser.error(f"--arms: unknown {', '.join(unknown)}; known: "
                         f"{', '.join(arm.name for arm in arms)}")
        arms = [arm for arm in arms if arm.name in wanted]
    print(machine_info())
    print()
    rng = np.random.default_rng(SEED)
    if args.warm:
        warm_report(arms, args.repeat)
        return 0
    rows: list[Row] = []
    capped: dict[str, set[str]] = {}  # methods that exceeded the cap on a chain, by family
    for arm in arms:
        family = next((f for f in ("chain", "deep") if arm.name.startswith(f)), None)
        skip = capped.setdefault(family, set()) if family and not args.no_skip else set()
        row = benchmark_arm(arm, args, skip, rng)
        if family:
            capped[family] |= {m for m, r in (("kane", row.kane), ("lagrange", row.lagrange))
                               if r.status == "cap"}
        print(f"[{arm.name}] modelgen {row.total:.3f} s, Kane {_baseline_cell(row.kane, args.cap)}"
              f", Lagrange {_baseline_cell(row.lagrange, args.cap)}", file=sys.stderr, flush=True)
        rows.append(row)
    print_report(rows, args)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
