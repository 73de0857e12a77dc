"""The Pinocchio rows of ``emitted.py``: an arm's rigid equivalent (e = 0: ADAM's three moving
joints and point masses, the Panda's seven joints and bodies) in Pinocchio, its mass matrix and
end-effector position checked against the model and ``crba`` timed.

Pinocchio runs in this interpreter when ``import pinocchio`` works, else in a given one, else
in a throwaway virtual environment; the other interpreters run this file as a script
(``python _pinocchio.py --pinocchio-worker SPEC.json``), which needs NumPy and Pinocchio only.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from _common import cycling, time_python


def _rotation(axis: Sequence[float], angle: float) -> np.ndarray:
    """Rodrigues: the child frame turned by ``angle`` about the unit ``axis`` (parent frame)."""
    a = np.asarray(axis, dtype=float)
    a = a / np.linalg.norm(a)
    K = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
    return np.eye(3) + math.sin(angle) * K + (1.0 - math.cos(angle)) * (K @ K)


def rigid_spec(arm: Any) -> dict[str, Any]:
    """An arm's rigid equivalent at e = 0, walking ``arm.chain``: one revolute or prismatic
    joint per joint coordinate (placement: everything since the previous moving joint), a
    locked joint folded into the placement (turned by its angle, moved by its position), a
    point mass per link tip and per PointMass, a rigid body (mass, centre of mass and inertia
    turned into the joint's frame) per RigidBody, the drive inertias as armature, and the
    end-effector placement. Masses before the first moving joint hang on the fixed base
    (Pinocchio's joint 0): they add nothing to M."""
    from modelgen.model.elements import ElasticLink, Joint, Offset, PointMass, RigidBody

    R, p = np.eye(3), np.asarray(arm.base_translation, dtype=float)
    if arm.base_angle:
        R = _rotation(arm.base_axis, arm.base_angle)
    joints: list[dict[str, Any]] = []
    bodies: list[dict[str, Any]] = []

    def body(mass: float, at: np.ndarray, inertia: np.ndarray | None = None) -> None:
        turned = np.zeros((3, 3)) if inertia is None else R @ inertia @ R.T
        bodies.append({"joint": len(joints), "mass": float(mass), "lever": at.tolist(),
                       "inertia": turned.tolist()})

    for el in arm.chain:
        if isinstance(el, Joint):
            axis = np.asarray(el.axis, dtype=float)
            if el.is_coordinate:
                joints.append({"name": el.name, "axis": list(el.axis), "R": R.tolist(),
                               "p": p.tolist(), "armature": float(el.drive_inertia),
                               "kind": el.kind})
                R, p = np.eye(3), np.zeros(3)
            elif el.is_prismatic:
                p = p + R @ (axis * float(el.fixed_position or 0.0))
            elif el.fixed_angle:
                R = R @ _rotation(el.axis, el.fixed_angle)
        elif isinstance(el, Offset):
            p = p + R @ np.asarray(el.translation, dtype=float)
            if el.angle:
                R = R @ _rotation(el.axis, el.angle)
        elif isinstance(el, ElasticLink):
            p = p + R @ np.array([el.length, 0.0, 0.0])
            if el.tip_inertia is not None or el.mass_per_length:
                raise ValueError(f"{el.name}: tip inertia and rod mass are not supported by "
                                 "this rigid equivalent")
            body(el.tip_mass, p)
        elif isinstance(el, PointMass):
            body(el.mass, p + R @ np.asarray(el.position, dtype=float))
        elif isinstance(el, RigidBody):
            body(el.mass, p + R @ np.asarray(el.com, dtype=float),
                 np.asarray(el.inertia, dtype=float))
        else:
            raise ValueError(f"unknown chain element {el!r}")
    ee = p + R @ np.asarray(arm.end_effector, dtype=float)
    return {"joints": joints, "bodies": bodies, "ee_joint": len(joints), "ee": ee.tolist()}


def pinocchio_measure(spec: dict[str, Any]) -> dict[str, Any]:
    """Build the Pinocchio model of ``spec``, evaluate M and the end-effector position at the
    check points and time ``crba`` (runs where Pinocchio is importable)."""
    import pinocchio as pin

    model = pin.Model()
    parent = 0
    aligned = {"revolute": {(1.0, 0.0, 0.0): pin.JointModelRX, (0.0, 1.0, 0.0): pin.JointModelRY,
                            (0.0, 0.0, 1.0): pin.JointModelRZ},
               "prismatic": {(1.0, 0.0, 0.0): pin.JointModelPX, (0.0, 1.0, 0.0): pin.JointModelPY,
                             (0.0, 0.0, 1.0): pin.JointModelPZ}}
    unaligned = {"revolute": pin.JointModelRevoluteUnaligned,
                 "prismatic": pin.JointModelPrismaticUnaligned}
    for j in spec["joints"]:
        axis = np.asarray(j["axis"], dtype=float)
        kind_name = j.get("kind", "revolute")
        kind = aligned[kind_name].get(tuple(axis.tolist()))
        jm = kind() if kind is not None else unaligned[kind_name](*axis)
        parent = model.addJoint(parent, jm, pin.SE3(np.asarray(j["R"]), np.asarray(j["p"])),
                                j["name"])
    for b in spec["bodies"]:
        inertia = np.asarray(b.get("inertia", np.zeros((3, 3))), dtype=float)
        model.appendBodyToJoint(b["joint"], pin.Inertia(b["mass"], np.asarray(b["lever"]),
                                                        inertia), pin.SE3.Identity())
    model.armature = np.array([j["armature"] for j in spec["joints"]])
    data = model.createData()
    checks = []
    for q in spec["check_q"]:
        q = np.asarray(q, dtype=float)
        M = np.array(pin.crba(model, data, q))
        M = np.triu(M) + np.triu(M, 1).T
        pin.forwardKinematics(model, data, q)
        oMj = data.oMi[spec["ee_joint"]]
        ee = oMj.rotation @ np.asarray(spec["ee"]) + oMj.translation
        checks.append({"M": M.tolist(), "ee": ee.tolist()})
    qs = [(np.asarray(q, dtype=float),) for q in spec["time_q"]]
    times = time_python({"crba": cycling(lambda q: pin.crba(model, data, q), qs)},
                        spec["repeat"], spec["target"])["crba"]
    return {"version": pin.__version__, "ns": times, "checks": checks}


def worker(spec_file: str) -> int:
    """Measure the spec in ``spec_file`` (JSON) and print the result as one JSON line."""
    spec = json.loads(Path(spec_file).read_text())
    print(json.dumps(pinocchio_measure(spec)))
    return 0


def _pinocchio_subprocess(python: str, spec: dict[str, Any], work: Path) -> dict[str, Any]:
    spec_file = work / "pinocchio-spec.json"
    spec_file.write_text(json.dumps(spec))
    run = subprocess.run([python, str(Path(__file__).resolve()), "--pinocchio-worker",
                          str(spec_file)], capture_output=True, text=True, check=False)
    if run.returncode != 0:
        raise RuntimeError(run.stderr.strip().splitlines()[-1] if run.stderr else "failed")
    return json.loads(run.stdout.strip().splitlines()[-1])


def run_pinocchio(pinocchio_python: str | None, spec: dict[str, Any], work: Path
                  ) -> tuple[dict[str, Any] | None, str]:
    """Pinocchio's results and where they came from (or None and why not)."""
    try:
        import pinocchio  # noqa: F401

        return pinocchio_measure(spec), "this interpreter"
    except ImportError:
        pass
    if pinocchio_python:
        try:
            return _pinocchio_subprocess(pinocchio_python, spec, work), "--pinocchio-python"
        except (RuntimeError, OSError) as exc:
            return None, f"pinocchio: the given interpreter failed ({exc})"
    venv = work / "pin-venv"
    start = time.perf_counter()
    made = subprocess.run([sys.executable, "-m", "venv", str(venv)], capture_output=True,
                          check=False)
    python = venv / ("Scripts" if os.name == "nt" else "bin") / "python"
    if made.returncode == 0:
        made = subprocess.run([str(python), "-m", "pip", "install", "-q", "pin"],
                              capture_output=True, check=False)
    if made.returncode != 0:
        return None, "pinocchio: not installable here"
    seconds = time.perf_counter() - start
    try:
        return (_pinocchio_subprocess(str(python), spec, work),
                f"a throwaway venv, `pip install pin` took {seconds:.0f} s")
    except (RuntimeError, OSError) as exc:
        return None, f"pinocchio: installed but failed to run ({exc})"


if __name__ == "__main__":
    if len(sys.argv) != 3 or sys.argv[1] != "--pinocchio-worker":
        sys.exit("usage: python _pinocchio.py --pinocchio-worker SPEC.json")
    sys.exit(worker(sys.argv[2]))
