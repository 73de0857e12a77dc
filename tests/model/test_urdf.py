"""URDF import: the shipped test arm and a hand-written robot tree (tests/data) against rigid-body
dynamics computed here directly from the URDF's numbers (a recursive Newton-Euler pass over the
whole tree in 4x4 transforms, read with ElementTree, not modelgen), and the error cases."""

from __future__ import annotations

import argparse
import logging
import math
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
import yaml

import modelgen
from modelgen.cli import main
from modelgen.cli.urdf import cmd_import_urdf
from modelgen.model import catalogue
from modelgen.model.arm import mechanical_differences

pytest.importorskip("urdf_parser_py", reason="the URDF import needs urdf-parser-py")

from modelgen.model.urdf import import_urdf, read_urdf  # noqa: E402
from modelgen.model.urdf_build import x_onto  # noqa: E402
from modelgen.model.urdf_read import UrdfError  # noqa: E402
from modelgen.model.urdf_write import write_arm_yaml  # noqa: E402

URDF = catalogue.ARMS_DIR / "urdf" / "two_link_flex.urdf"
FLEX = catalogue.ARMS_DIR / "urdf" / "two_link_flex.flex.yaml"
TREE = Path(__file__).resolve().parents[1] / "data" / "branched_prismatic.urdf"
TREE_TIP = "tool"
RIGID = {"elastic_links": {}}
RNG = np.random.default_rng(20261214)
GRAVITY = np.array([0.0, 0.0, -9.81])


def derive(description: dict) -> modelgen.Model:
    return modelgen.derive(modelgen.arm_from_dict(description), use_cache=False)


# ---- an independent rigid-body model of a URDF tree, straight from the XML ----------------------


def _floats(text: str | None, default: str) -> np.ndarray:
    return np.array([float(v) for v in (text or default).split()])


def _rot(rpy: np.ndarray) -> np.ndarray:
    """URDF fixed-axis roll-pitch-yaw: Rz(yaw) Ry(pitch) Rx(roll)."""
    r, p, y = rpy
    Rx = np.array([[1, 0, 0], [0, math.cos(r), -math.sin(r)], [0, math.sin(r), math.cos(r)]])
    Ry = np.array([[math.cos(p), 0, math.sin(p)], [0, 1, 0], [-math.sin(p), 0, math.cos(p)]])
    Rz = np.array([[math.cos(y), -math.sin(y), 0], [math.sin(y), math.cos(y), 0], [0, 0, 1]])
    return Rz @ Ry @ Rx


def _homogeneous(R: np.ndarray, p: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, p
    return T


def _axis_rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    u = axis / np.linalg.norm(axis)
    K = np.array([[0, -u[2], u[1]], [u[2], 0, -u[0]], [-u[1], u[0], 0]])
    return np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * K @ K


def _origin(element: ET.Element) -> np.ndarray:
    origin = element.find("origin")
    get = (lambda key: None) if origin is None else origin.get
    return _homogeneous(_rot(_floats(get("rpy"), "0 0 0")), _floats(get("xyz"), "0 0 0"))


class TreeReference:
    """Rigid-body dynamics of a URDF tree with the joints from the root to ``tip`` as
    coordinates and every other joint held at 0: recursive Newton-Euler in world coordinates
    over every link (M by unit accelerations, g by a base accelerated against gravity)."""

    def __init__(self, path: Path, tip: str):
        root = ET.parse(path).getroot()
        self.inertial: dict[str, tuple[float, np.ndarray, np.ndarray]] = {}
        for link in root.findall("link"):
            inertial = link.find("inertial")
            if inertial is None:
                continue
            I = inertial.find("inertia").attrib  # noqa: E741
            tensor = np.array([[I["ixx"], I["ixy"], I["ixz"]], [I["ixy"], I["iyy"], I["iyz"]],
                               [I["ixz"], I["iyz"], I["izz"]]], dtype=float)
            T = _origin(inertial)
            self.inertial[link.get("name")] = (float(inertial.find("mass").get("value")),
                                               T[:3, 3], T[:3, :3] @ tensor @ T[:3, :3].T)
        self.joint_of: dict[str, dict] = {}
        for j in root.findall("joint"):
            axis = j.find("axis")
            self.joint_of[j.find("child").get("link")] = {
                "name": j.get("name"), "type": j.get("type"),
                "parent": j.find("parent").get("link"), "origin": _origin(j),
                "axis": _floats(axis.get("xyz") if axis is not None else None, "1 0 0")}
        names = [link.get("name") for link in root.findall("link")]
        self.root = next(n for n in names if n not in self.joint_of)
        self.order = [self.root]           # parents before children
        for name in self.order:
            self.order.extend(c for c, j in self.joint_of.items() if j["parent"] == name)
        path_joints, link = [], tip
        while link != self.root:
            path_joints.append(self.joint_of[link]["name"])
            link = self.joint_of[link]["parent"]
        moving = [j for j in (self.joint_of[c] for c in self.order[1:])
                  if j["name"] in path_joints and j["type"] != "fixed"]
        self.coordinates = [j["name"] for j in moving]
        self.prismatic = [j["type"] == "prismatic" for j in moving]
        self.n = len(moving)
        self.tip = tip

    def _pass(self, q, qd, qdd, base_acceleration):
        """Forward pass (frames, velocities, accelerations) and backward pass (forces); the
        generalised forces and the world frames of every link."""
        index = {name: k for k, name in enumerate(self.coordinates)}
        zero = np.zeros(3)
        T = {self.root: np.eye(4)}
        w, alpha, a = {self.root: zero}, {self.root: zero}, {self.root: base_acceleration}
        axes = {}
        for link in self.order[1:]:
            j = self.joint_of[link]
            p = j["parent"]
            Tj = T[p] @ j["origin"]
            u = j["axis"] / np.linalg.norm(j["axis"])
            z = Tj[:3, :3] @ u
            k = index.get(j["name"])
            value, rate, acc = (0.0, 0.0, 0.0) if k is None else (q[k], qd[k], qdd[k])
            if j["type"] == "prismatic":
                T[link] = Tj @ _homogeneous(np.eye(3), u * value)
            elif j["type"] in ("revolute", "continuous"):
                T[link] = Tj @ _homogeneous(_axis_rotation(u, value), np.zeros(3))
            else:
                T[link] = Tj
            r = T[link][:3, 3] - T[p][:3, 3]
            a[link] = a[p] + np.cross(alpha[p], r) + np.cross(w[p], np.cross(w[p], r))
            if j["type"] == "prismatic":
                w[link], alpha[link] = w[p], alpha[p]
                a[link] = a[link] + 2 * np.cross(w[p], z * rate) + z * acc
            else:
                w[link] = w[p] + z * rate
                alpha[link] = alpha[p] + z * acc + np.cross(w[p], z * rate)
            axes[link] = (z, T[link][:3, 3], j["type"] == "prismatic", k)
        f = {name: zero for name in self.order}
        n = {name: zero for name in self.order}
        tau = np.zeros(self.n)
        for link in reversed(self.order[1:]):
            o = T[link][:3, 3]
            if link in self.inertial:
                m, com, I_link = self.inertial[link]
                R = T[link][:3, :3]
                c = o + R @ com
                I_world = R @ I_link @ R.T
                a_c = a[link] + np.cross(alpha[link], c - o) \
                    + np.cross(w[link], np.cross(w[link], c - o))
                F = m * a_c
                f[link] = f[link] + F
                n[link] = n[link] + I_world @ alpha[link] \
                    + np.cross(w[link], I_world @ w[link]) + np.cross(c - o, F)
            z, _, prismatic, k = axes[link]
            if k is not None:
                tau[k] = z @ (f[link] if prismatic else n[link])
            p = self.joint_of[link]["parent"]
            f[p] = f[p] + f[link]
            n[p] = n[p] + n[link] + np.cross(o - T[p][:3, 3], f[link])
        return tau, T, axes

    def mass_matrix(self, q) -> np.ndarray:
        zero = np.zeros(self.n)
        return np.column_stack([self._pass(q, zero, np.eye(self.n)[k], np.zeros(3))[0]
                                for k in range(self.n)])

    def bias(self, q, qd) -> np.ndarray:
        return self._pass(q, qd, np.zeros(self.n), np.zeros(3))[0]

    def gravity(self, q) -> np.ndarray:
        zero = np.zeros(self.n)
        return self._pass(q, zero, zero, -GRAVITY)[0]

    def frames(self, q) -> dict[str, np.ndarray]:
        zero = np.zeros(self.n)
        return self._pass(q, zero, zero, np.zeros(3))[1]

    def tip_position(self, q) -> np.ndarray:
        return self.frames(q)[self.tip][:3, 3]

    def tip_jacobian(self, q) -> np.ndarray:
        zero = np.zeros(self.n)
        _, T, axes = self._pass(q, zero, zero, np.zeros(3))
        p = T[self.tip][:3, 3]
        J = np.zeros((3, self.n))
        for z, o, prismatic, k in axes.values():
            if k is not None:
                J[:, k] = z if prismatic else np.cross(z, p - o)
        return J

    def sample(self, rng: np.random.Generator) -> np.ndarray:
        """A random configuration: angles in [-pi, pi], prismatic positions in [-0.1, 0.15] m."""
        return np.array([rng.uniform(-0.1, 0.15) if pr else rng.uniform(-math.pi, math.pi)
                         for pr in self.prismatic])


def assert_matches(model: modelgen.Model, ref: TreeReference, q_joints: np.ndarray,
                   deflections: int = 0, scale: float = 1.0) -> None:
    """M, h, g, p, J of the joint block (deflections at 0) against the reference; ``scale``
    widens every tolerance (an arm read from a written file: its numbers have 12 digits)."""
    nj = ref.n
    q = np.concatenate([q_joints, np.zeros(deflections)])
    qd = np.concatenate([RNG.normal(size=nj), np.zeros(deflections)])
    M = model.mass_matrix(q)
    np.testing.assert_allclose(M[:nj, :nj], ref.mass_matrix(q_joints), rtol=0,
                               atol=1e-12 * scale)
    np.testing.assert_allclose(model.bias_vector(q, qd)[:nj], ref.bias(q_joints, qd[:nj]),
                               rtol=0, atol=1e-11 * scale)
    np.testing.assert_allclose(model.gravity_vector(q)[:nj], ref.gravity(q_joints),
                               rtol=0, atol=1e-11 * scale)
    np.testing.assert_allclose(model.end_effector_position(q), ref.tip_position(q_joints),
                               rtol=0, atol=1e-13 * scale)
    np.testing.assert_allclose(model.end_effector_jacobian(q)[:, :nj],
                               ref.tip_jacobian(q_joints), rtol=0, atol=1e-13 * scale)
    assert np.linalg.eigvalsh(M).min() > 0


@pytest.fixture(scope="module")
def tree_reference() -> TreeReference:
    return TreeReference(TREE, TREE_TIP)


@pytest.fixture(scope="module")
def tree_model() -> modelgen.Model:
    return derive(import_urdf(TREE, tip=TREE_TIP))


# ---- the reference itself -----------------------------------------------------------------------


def test_reference_is_consistent(tree_reference: TreeReference) -> None:
    """The reference's M is the Hessian of its kinetic energy: h from M's Christoffel symbols
    (central differences) equals its Newton-Euler h, and g is the gradient of the potential."""
    ref = tree_reference
    q, qd = ref.sample(RNG), RNG.normal(size=ref.n)
    eps = 1e-6
    dM = [(ref.mass_matrix(q + eps * e) - ref.mass_matrix(q - eps * e)) / (2 * eps)
          for e in np.eye(ref.n)]
    h = np.array([qd @ sum(dM[k][i] * qd[k] for k in range(ref.n))
                  - 0.5 * qd @ dM[i] @ qd for i in range(ref.n)])
    np.testing.assert_allclose(ref.bias(q, qd), h, atol=1e-7)

    def potential(x: np.ndarray) -> float:
        frames = ref.frames(x)
        return sum(-m * GRAVITY @ (frames[name][:3, :3] @ com + frames[name][:3, 3])
                   for name, (m, com, _) in ref.inertial.items())

    grad = [(potential(q + eps * e) - potential(q - eps * e)) / (2 * eps) for e in np.eye(ref.n)]
    np.testing.assert_allclose(ref.gravity(q), grad, atol=1e-7)


# ---- the hand-written tree ----------------------------------------------------------------------


def test_tree_matches_the_reference(tree_model: modelgen.Model,
                                    tree_reference: TreeReference) -> None:
    """Full inertias, a prismatic joint, fixed joints, a camera branch with its own joint and
    fingers past the tip: the imported chain is the whole tree with the branches locked."""
    assert tree_model.coordinates == ("yaw", "lift", "shoulder", "elbow")
    assert tree_model.arm.prismatic_joint_names == ("lift",)
    for _ in range(8):
        assert_matches(tree_model, tree_reference, tree_reference.sample(RNG))


def test_tree_description(caplog: pytest.LogCaptureFixture, capfd: pytest.CaptureFixture) -> None:
    """What the import writes beside the dynamics: limits, damping and friction; one body per
    rigid piece; notes on the branches; warnings on what it does not model; nothing from the
    parser on the terminal (the file has a tag URDF does not know and a package:// mesh)."""
    with caplog.at_level(logging.INFO, logger="modelgen.model.urdf"):
        result = read_urdf(TREE, tip=TREE_TIP)
    assert capfd.readouterr().err == ""
    chain = result.description["chain"]
    joints = {e["name"]: e for e in chain if e["type"] == "joint"}
    assert joints["yaw"]["limits"] == {"lower": -2.9, "upper": 2.9, "velocity": 2.5,
                                       "effort": 40.0}
    assert (joints["yaw"]["damping"], joints["yaw"]["friction"]) == (0.2, 0.05)
    assert joints["lift"]["kind"] == "prismatic"
    assert joints["lift"]["limits"]["lower"] == -0.1
    assert (joints["elbow"]["damping"], joints["elbow"]["friction"]) == (0.5, 0.1)
    bodies = [e["name"] for e in chain if e["type"] == "body"]
    assert bodies == ["base", "column", "carriage", "upper", "forearm"]   # fixed joints folded
    upper = next(e for e in chain if e.get("name") == "upper")
    masses = {"upper": 1.3, "camera": 0.25, "lens": 0.05, "elbow_housing": 0.4}
    assert upper["mass"] == pytest.approx(sum(masses.values()), abs=1e-15)
    notes = " | ".join(result.notes)
    assert "upper carries the links off the chain (camera, lens) at their neutral position, " \
        "joints camera_tilt locked at 0" in notes
    assert "tool carries the links past the tip (finger_left, finger_right) at their neutral " \
        "position, joints finger_left_joint, finger_right_joint locked at 0" in notes
    warnings = " ".join(r.getMessage() for r in caplog.records if r.levelno == logging.WARNING)
    assert "elbow (K=1000)" in warnings
    assert "shoulder (50)" in warnings
    assert "not_a_urdf_tag" not in caplog.text and "rotary inertia" not in caplog.text


def test_tree_from_another_base(tree_reference: TreeReference) -> None:
    """--base: the links above the base are the world; the base's placement keeps the model
    in the root frame (gravity there too)."""
    result = read_urdf(TREE, tip=TREE_TIP, base="base")
    assert "base" in result.description
    assert any("the world and left out: world" in note for note in result.notes)
    model = derive(result.description)
    assert_matches(model, tree_reference, tree_reference.sample(RNG))
    upper = derive(import_urdf(TREE, tip="upper", base="carriage"))
    assert upper.coordinates == ("shoulder",)
    ref = TreeReference(TREE, "upper")
    q = np.array([0.0, 0.0, 0.7])          # yaw and lift at 0: the carriage is the base
    np.testing.assert_allclose(upper.mass_matrix(q[2:]).reshape(1, 1), ref.mass_matrix(q)[2:, 2:],
                               rtol=0, atol=1e-12)
    np.testing.assert_allclose(upper.gravity_vector(q[2:]), ref.gravity(q)[2:], rtol=0,
                               atol=1e-12)
    np.testing.assert_allclose(upper.end_effector_position(q[2:]), ref.tip_position(q),
                               rtol=0, atol=1e-13)


@pytest.mark.slow
def test_elastic_link_in_any_direction(tree_reference: TreeReference) -> None:
    """The upper link runs to (0.05, 0.02, 0.3), not along x. Made elastic: at zero deflection
    the model is the rigid one (its mass stays where the URDF puts it, no tip mass); the tip
    station is at the elbow housing's origin and moves, per unit deflection, by unit vectors
    square to the link and to each other; the stiffness is 3 EI / l_e^3."""
    flex = {"elastic_links": {"upper": {"elastic_length": 0.25, "EI": {"y": 300.0, "z": 400.0}}}}
    model = derive(import_urdf(TREE, flex, tip=TREE_TIP))
    assert model.deflection_names == ("dy_upper", "dz_upper")
    link = next(e for e in model.arm.elastic_links)
    assert link.length == pytest.approx(math.sqrt(0.05**2 + 0.02**2 + 0.3**2), abs=1e-15)
    assert link.tip_mass == 0.0
    ref = tree_reference
    for _ in range(4):
        q = ref.sample(RNG)
        assert_matches(model, ref, q, deflections=2)
        frames = ref.frames(q)

        def station(e: np.ndarray, q: np.ndarray = q) -> np.ndarray:
            return model.station_positions(np.concatenate([q, e]))["upper"]

        np.testing.assert_allclose(station(np.zeros(2)), frames["elbow_housing"][:3, 3],
                                   atol=1e-13)
        along = frames["elbow_housing"][:3, 3] - frames["upper"][:3, 3]
        moves = np.column_stack([(station(1e-3 * e) - station(-1e-3 * e)) / 2e-3
                                 for e in np.eye(2)])
        np.testing.assert_allclose(moves.T @ moves, np.eye(2), atol=1e-9)
        np.testing.assert_allclose(moves.T @ along, 0.0, atol=1e-12)
    np.testing.assert_allclose(np.diag(model.stiffness_matrix())[4:],
                               [3 * 300.0 / 0.25**3, 3 * 400.0 / 0.25**3])


def test_x_onto() -> None:
    for direction in ([1, 0, 0], [-1, 0, 0], [0, 0, 1], [0.3, -0.4, 0.5], [-1, 1e-13, 0]):
        u = np.array(direction, dtype=float) / np.linalg.norm(direction)
        R = x_onto(u)
        np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-15)
        assert np.linalg.det(R) == pytest.approx(1.0)
        np.testing.assert_allclose(R[:, 0], u, atol=1e-12)


def test_tree_errors(tmp_path: Path) -> None:
    with pytest.raises(UrdfError, match=r"the tree below 'world' has 3 end links: give the end "
                                        r"of the chain with --tip \(candidates: lens, "
                                        r"finger_left, finger_right"):
        import_urdf(TREE)
    with pytest.raises(UrdfError, match=r"tip: the URDF has no link 'toll' \(did you mean "
                                        r"'tool'\?\)"):
        import_urdf(TREE, tip="toll")
    with pytest.raises(UrdfError, match="the tip 'camera' is not below the base 'forearm'"):
        import_urdf(TREE, tip="camera", base="forearm")
    with pytest.raises(UrdfError, match="joint 'finger_right_joint' on the chain .* is a mimic "
                                        "joint"):
        import_urdf(TREE, tip="finger_right")
    with pytest.raises(UrdfError, match=r"elastic_links\.camera: link 'camera' is not on the "
                                        r"chain from 'world' to 'tool'"):
        import_urdf(TREE, {"elastic_links": {"camera": {"elastic_length": 0.1, "EI": 1.0}}},
                    tip=TREE_TIP)
    with pytest.raises(UrdfError, match=r"elastic_links\.tool: link 'tool' is the tip"):
        import_urdf(TREE, {"elastic_links": {"tool": {"elastic_length": 0.1, "EI": 1.0}}},
                    tip=TREE_TIP)
    with pytest.raises(UrdfError, match=r"drive_inertia\.camera_tilt: not a moving joint of the "
                                        r"chain"):
        import_urdf(TREE, {"elastic_links": {}, "drive_inertia": {"camera_tilt": 0.1}},
                    tip=TREE_TIP)
    with pytest.raises(UrdfError, match="has no revolute, continuous or prismatic joint"):
        import_urdf(TREE, tip="base")


def test_cli_import_urdf_tree(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    out = tmp_path / "tree.yaml"
    assert main(["import-urdf", str(TREE), "-o", str(out)]) == 2
    assert "candidates: lens, finger_left, finger_right" in capsys.readouterr().err
    assert main(["import-urdf", str(TREE), "--tip", TREE_TIP, "-o", str(out)]) == 0
    printed = capsys.readouterr()
    assert "note: upper carries the links off the chain (camera, lens)" in printed.out
    assert "not_a_urdf_tag" not in printed.err
    assert "# note: upper carries the links off the chain" in out.read_text()
    assert modelgen.load_arm(out).joint_names == ("yaw", "lift", "shoulder", "elbow")


# ---- the shipped arm -------------------------------------------------------------------------


@pytest.fixture(scope="module")
def reference() -> TreeReference:
    return TreeReference(URDF, "tool")


@pytest.fixture(scope="module")
def rigid() -> modelgen.Model:
    return derive(import_urdf(URDF, RIGID))


def test_shipped_import_loads(tmp_path: Path) -> None:
    description = import_urdf(URDF, FLEX)
    arm = modelgen.arm_from_dict(description)
    assert arm.name == "two_link_flex"
    assert arm.joint_names == ("joint1", "joint2", "joint3")
    assert arm.deflection_names == ("dy_upper", "dz_upper", "dy_fore", "dz_fore")
    upper, fore = arm.elastic_links
    # the links' masses stay rigid bodies where the URDF puts them: no tip mass
    assert (upper.name, upper.length, upper.elastic_length, upper.tip_mass) == \
        ("upper_arm", 0.4, 0.32, 0.0)
    assert (fore.name, fore.length, dict(fore.EI), fore.tip_mass) == \
        ("forearm", 0.35, {"y": 90.0, "z": 110.0}, 0.0)
    assert [j.drive_inertia for j in arm.joints] == [0.05, 0.05, 0.02]
    out = write_arm_yaml(description, tmp_path / "arm.yaml")
    assert mechanical_differences(modelgen.load_arm(out), arm) == []   # 12 digits written
    assert str(tmp_path) not in out.read_text()  # no machine paths in the file


def test_rigid_matches_independent_dynamics(rigid: modelgen.Model,
                                            reference: TreeReference) -> None:
    assert rigid.coordinates == ("joint1", "joint2", "joint3")
    for _ in range(6):
        assert_matches(rigid, reference, RNG.uniform(-math.pi, math.pi, 3))


@pytest.mark.slow
def test_elastic_links_at_zero_deflection(reference: TreeReference) -> None:
    """With the flex file: at e = 0 the joint block is the rigid dynamics of the URDF's bodies
    plus the drive inertias; K22 is 3 EI / l_e^3 per bending direction; a tip mass from the
    flex file adds m Jv^T Jv of the link tip."""
    model = derive(import_urdf(URDF, FLEX))
    drive = np.diag([0.05, 0.05, 0.02])
    for _ in range(3):
        theta = RNG.uniform(-math.pi, math.pi, 3)
        M11 = model.mass_matrix(np.concatenate([theta, np.zeros(4)]))[:3, :3]
        np.testing.assert_allclose(M11, reference.mass_matrix(theta) + drive, rtol=0, atol=1e-12)
    K22 = model.stiffness_matrix()[3:, 3:]
    np.testing.assert_allclose(np.diag(K22), [3 * 250.0 / 0.32**3, 3 * 250.0 / 0.32**3,
                                              3 * 90.0 / 0.3**3, 3 * 110.0 / 0.3**3])
    flex = {"elastic_links": {"forearm": {"elastic_length": 0.3, "EI": 100.0, "tip_mass": 0.5}}}
    loaded = derive(import_urdf(URDF, flex))
    theta = RNG.uniform(-math.pi, math.pi, 3)
    Jv = reference.tip_jacobian(theta)          # the tool's origin is the forearm's tip
    M11 = loaded.mass_matrix(np.concatenate([theta, np.zeros(2)]))[:3, :3]
    np.testing.assert_allclose(M11, reference.mass_matrix(theta) + 0.5 * Jv.T @ Jv, atol=1e-12)


@pytest.mark.slow
def test_shipped_panda_flex() -> None:
    """arms/panda-flex.yaml is what import-urdf makes of the shipped Panda URDF and flex file
    (its task added by hand); at zero deflection it is the rigid Panda of the whole URDF (hand
    and fingers locked on panda_link8), with 3 EI / l_e^3 per bending direction."""
    panda = catalogue.ARMS_DIR / "urdf" / "panda.urdf"
    shipped = modelgen.load_arm(catalogue.ARMS_DIR / "panda-flex.yaml")
    imported = modelgen.arm_from_dict(
        import_urdf(panda, catalogue.ARMS_DIR / "urdf" / "panda.flex.yaml", tip="panda_link8"))
    # within the 12 digits the file is written to, not by fingerprint: the import's last bits
    # depend on the CPU
    assert mechanical_differences(shipped, imported) == []
    assert shipped.task.expression == "x - 0.45"
    model = modelgen.derive(shipped)
    ref = TreeReference(panda, "panda_link8")
    assert model.joint_names == tuple(ref.coordinates)
    for _ in range(3):
        # the file's 12 digits (angles within 5e-12 rad) move M by up to about 1e-11
        assert_matches(model, ref, RNG.uniform(-math.pi, math.pi, 7), deflections=4,
                       scale=100.0)
    np.testing.assert_allclose(np.diag(model.stiffness_matrix())[7:],
                               [3 * 2357.0 / 0.25**3] * 2 + [3 * 2357.0 / 0.3**3] * 2)


PANDA = catalogue.ARMS_DIR / "urdf" / "panda.urdf"
PANDA_FLEX = catalogue.ARMS_DIR / "urdf" / "panda.flex.yaml"


def _noisy(monkeypatch: pytest.MonkeyPatch, seed: int) -> None:
    """Make every rigid transform and mass sum of the import off by up to 2 units in the last
    place, as another CPU's vector code paths may compute them."""
    from modelgen.model import urdf_read

    rng = np.random.default_rng(seed)
    matmul, add = urdf_read.Transform.__matmul__, urdf_read.MassProperties.__add__

    def nudge(a: np.ndarray) -> np.ndarray:
        steps = rng.integers(-2, 3, size=np.shape(a))
        out = np.asarray(a, dtype=float).copy()
        for _ in range(2):
            out = np.where(steps > 0, np.nextafter(out, np.inf), out)
            out = np.where(steps < 0, np.nextafter(out, -np.inf), out)
            steps = steps - np.sign(steps)
        return out

    def noisy_matmul(self: urdf_read.Transform, other: urdf_read.Transform
                     ) -> urdf_read.Transform:
        T = matmul(self, other)
        return urdf_read.Transform(nudge(T.R), nudge(T.p))

    def noisy_add(self: urdf_read.MassProperties, other: urdf_read.MassProperties
                  ) -> urdf_read.MassProperties:
        m = add(self, other)
        return urdf_read.MassProperties(m.mass, nudge(m.com), nudge(m.inertia))

    monkeypatch.setattr(urdf_read.Transform, "__matmul__", noisy_matmul)
    monkeypatch.setattr(urdf_read.MassProperties, "__add__", noisy_add)


def test_written_file_does_not_depend_on_the_last_bits(tmp_path: Path,
                                                       monkeypatch: pytest.MonkeyPatch) -> None:
    """Reproducer: the shipped Panda's merged angle came out 2.22059402765038 on one CPU and
    2.22059402765037 on another. The written file rounds every number to 12 significant
    digits, so last-bit noise in the import writes the same file."""
    from modelgen.model.urdf_read import SIGNIFICANT_DIGITS

    clean = write_arm_yaml(import_urdf(PANDA, PANDA_FLEX, tip="panda_link8"),
                           tmp_path / "clean.yaml").read_text()
    for seed in range(3):
        with monkeypatch.context() as patch:
            _noisy(patch, seed)
            noisy = import_urdf(PANDA, PANDA_FLEX, tip="panda_link8")
        assert write_arm_yaml(noisy, tmp_path / f"noisy{seed}.yaml").read_text() == clean
    numbers = re.findall(r"-?\d+\.\d+(?:e-?\d+)?", clean)
    assert numbers and all(float(n) == float(f"{float(n):.{SIGNIFICANT_DIGITS}g}")
                           for n in numbers)
    assert "2.22059402765}" in clean            # the merged angle of the reproducer


def test_mechanical_differences_name_the_field() -> None:
    arm = catalogue.adam()
    data = yaml.safe_load((catalogue.ARMS_DIR / "adam.yaml").read_text())
    assert mechanical_differences(arm, modelgen.arm_from_dict(data)) == []
    data["chain"][3]["EI"] = data["chain"][3]["EI"] * (1 + 1e-13)    # within the tolerance
    assert mechanical_differences(arm, modelgen.arm_from_dict(data)) == []
    data["chain"][3]["EI"] = data["chain"][3]["EI"] * (1 + 1e-9)
    lines = mechanical_differences(arm, modelgen.arm_from_dict(data))
    assert [line.split(": ")[0] for line in lines] == ["chain[3].EI[0][1]", "chain[3].EI[1][1]"]


def run_import_urdf(urdf: str, flex: str | None, output: str, force: bool) -> int:
    """``modelgen import-urdf URDF [--flex FLEX] -o OUTPUT [--force]``, its errors raised."""
    return cmd_import_urdf(argparse.Namespace(urdf=urdf, flex=flex, output=output, force=force,
                                              tip=None, base=None))


def test_cmd_import_urdf(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    out = tmp_path / "sub" / "two_link_flex.yaml"
    assert run_import_urdf(str(URDF), str(FLEX), str(out), False) == 0
    printed = capsys.readouterr().out
    assert f"wrote {out}" in printed and "dy_upper" in printed
    # its own file (recorded with its hash) is rewritten without --force
    assert run_import_urdf(str(URDF), str(FLEX), str(out), False) == 0
    # a file the user edited since is theirs: refused without --force, replaced with it
    out.write_text(out.read_text() + "# my notes\n")
    before = out.read_text()
    with pytest.raises(UrdfError, match="did not generate.*--force"):
        run_import_urdf(str(URDF), str(FLEX), str(out), False)
    with pytest.raises(UrdfError, match="did not generate"):
        write_arm_yaml(import_urdf(URDF, RIGID), out)
    assert out.read_text() == before
    assert run_import_urdf(str(URDF), str(FLEX), str(out), True) == 0
    write_arm_yaml(import_urdf(URDF, RIGID), out, force=True)
    assert modelgen.load_arm(out).deflection_names == ()
    assert run_import_urdf(str(URDF), None, str(out), True) == 0   # no flex file: rigid
    assert modelgen.load_arm(out).deflection_names == ()


def test_import_urdf_never_writes_through_a_link(tmp_path: Path) -> None:
    """Reproducer: the output path a dangling symlink (or a link to a user's dotfile)."""
    dotfile = tmp_path / ".profile"
    dotfile.write_text("export KEEP=1\n")
    link = tmp_path / "arm.yaml"
    link.symlink_to(dotfile)
    with pytest.raises(UrdfError, match="symbolic link"):
        run_import_urdf(str(URDF), str(FLEX), str(link), False)
    assert run_import_urdf(str(URDF), str(FLEX), str(link), True) == 0
    assert dotfile.read_text() == "export KEEP=1\n" and not link.is_symlink()
    dangling = tmp_path / "other.yaml"
    dangling.symlink_to(tmp_path / "elsewhere" / "target.yaml")
    with pytest.raises(UrdfError, match="symbolic link"):
        run_import_urdf(str(URDF), str(FLEX), str(dangling), False)
    assert not (tmp_path / "elsewhere").exists()


# ---- variants and errors ---------------------------------------------------------------------


def _link(name: str, mass: float | str = 0.5, com: str = "0.1 0 0") -> str:
    return (f'<link name="{name}"><inertial><origin xyz="{com}" rpy="0 0 0"/>'
            f'<mass value="{mass}"/><inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" '
            f'izz="0.001"/></inertial></link>')


def _joint(name: str, parent: str, child: str, kind: str = "revolute", xyz: str = "0.3 0 0",
           rpy: str = "0 0 0", axis: str = "0 0 1") -> str:
    return (f'<joint name="{name}" type="{kind}"><parent link="{parent}"/>'
            f'<child link="{child}"/><origin xyz="{xyz}" rpy="{rpy}"/><axis xyz="{axis}"/>'
            f'<limit lower="-1" upper="1" effort="1" velocity="1"/></joint>')


def _urdf(tmp_path: Path, *parts: str, name: str = "robot.urdf") -> Path:
    path = tmp_path / name
    path.write_text('<?xml version="1.0"?>\n<robot name="test_bot">\n' + "\n".join(parts)
                    + "\n</robot>\n", encoding="utf-8")
    return path


def test_continuous_joint_and_names(tmp_path: Path) -> None:
    path = _urdf(tmp_path, _link("base"), _link("fore-arm"), _link("x"),
                 _joint("spin", "base", "fore-arm", "continuous", xyz="0 0 0.1"),
                 _joint("x", "fore-arm", "x", xyz="0.3 0 0"))
    description = import_urdf(path, {"elastic_links": {"fore-arm": {"elastic_length": 0.2,
                                                                    "EI": 50.0}}})
    arm = modelgen.arm_from_dict(description)
    assert arm.joint_names == ("spin", "x_joint")
    assert arm.elastic_links[0].name == "fore_arm"
    assert arm.deflection_names == ("dy_fore_arm", "dz_fore_arm")
    assert [e["name"] for e in description["chain"] if e["type"] == "body"] == \
        ["base", "fore_arm_rigid", "x_link"]
    spin = arm.joints[0]
    assert (spin.lower, spin.upper, spin.velocity_limit, spin.effort_limit) == \
        (None, None, 1.0, 1.0)                      # continuous: no position limits
    assert arm.name == "test_bot"
    assert import_urdf(path, RIGID, name="other")["name"] == "other"


@pytest.mark.parametrize("kind", ["floating", "planar"])
def test_rejected_joint_types(tmp_path: Path, kind: str) -> None:
    """On the chain a floating or planar joint is an error; off it, it is locked."""
    path = _urdf(tmp_path, _link("base"), _link("a"), _link("b"), _link("c"),
                 _joint("j1", "base", "a"), _joint("slider", "a", "b", kind),
                 _joint("j3", "a", "c"))
    with pytest.raises(UrdfError, match=f"joint 'slider' on the chain from 'base' to 'b' is "
                                        f"{kind}"):
        import_urdf(path, tip="b")
    result = read_urdf(path, tip="c")
    assert "a carries the links off the chain (b) at their neutral position, joints slider " \
        "locked at 0" in result.notes
    assert [e["name"] for e in result.description["chain"] if e["type"] == "joint"] == \
        ["j1", "j3"]


def test_no_moving_joint(tmp_path: Path) -> None:
    path = _urdf(tmp_path, _link("base"), _link("a"), _joint("weld", "base", "a", "fixed"))
    with pytest.raises(UrdfError, match="no revolute, continuous or prismatic joint"):
        import_urdf(path, RIGID)


def test_tree_structure_errors(tmp_path: Path) -> None:
    two_roots = _urdf(tmp_path, _link("base"), _link("a"), _link("b"),
                      _joint("j1", "base", "a"), name="roots.urdf")
    with pytest.raises(UrdfError, match=r"expected one root link .* found 2: \['b', 'base'\]"):
        import_urdf(two_roots)
    two_parents = _urdf(tmp_path, _link("base"), _link("a"), _link("b"),
                        _joint("j1", "base", "a"), _joint("j2", "base", "b"),
                        _joint("j3", "a", "b"), name="parents.urdf")
    with pytest.raises(UrdfError, match=r"link 'b' is the child of two joints"):
        import_urdf(two_parents)


def test_duplicate_names_are_refused(tmp_path: Path) -> None:
    """Reproducer: a second 5 kg link 'arm' silently replaced the first 1 kg one."""
    links = _urdf(tmp_path, _link("base"), _link("arm", mass=1.0), _link("arm", mass=5.0),
                  _joint("j1", "base", "arm"), name="links.urdf")
    with pytest.raises(UrdfError, match=r"links\.urdf: 2 <link> elements are named 'arm': "
                                        r"every link needs its own name"):
        import_urdf(links)
    joints = _urdf(tmp_path, _link("base"), _link("a"), _link("b"), _joint("j1", "base", "a"),
                   _joint("j1", "a", "b"), name="joints.urdf")
    with pytest.raises(UrdfError, match=r"joints\.urdf: 2 <joint> elements are named 'j1'"):
        import_urdf(joints, tip="b")


def test_flex_file_errors(tmp_path: Path) -> None:
    flex = tmp_path / "bad.flex.yaml"
    flex.write_text("elastic_links:\n  upper_arm: {elastic_length: 0.3, EI: 250, tip_mas: 1}\n")
    with pytest.raises(UrdfError, match=r"bad\.flex\.yaml: elastic_links\.upper_arm\.tip_mas: "
                                        r"unknown key \(did you mean 'tip_mass'\?\)"):
        import_urdf(URDF, flex)
    with pytest.raises(UrdfError, match=r"elasticlinks: unknown key"):
        import_urdf(URDF, {"elasticlinks": {}})
    with pytest.raises(UrdfError, match=r"elastic_links\.elbow: the URDF has no link 'elbow'"):
        import_urdf(URDF, {"elastic_links": {"elbow": {"elastic_length": 0.3, "EI": 1.0}}})
    with pytest.raises(UrdfError, match=r"elastic_links\.forearm\.EI: missing required field"):
        import_urdf(URDF, {"elastic_links": {"forearm": {"elastic_length": 0.3}}})
    with pytest.raises(UrdfError, match=r"elastic_links\.forearm\.elastic_length: elastic "
                                        r"length 0\.5 m is longer than the link \(0\.35 m\)"):
        import_urdf(URDF, {"elastic_links": {"forearm": {"elastic_length": 0.5, "EI": 1.0}}})
    with pytest.raises(UrdfError, match=r"drive_inertia\.joint9: not a moving joint"):
        import_urdf(URDF, {"elastic_links": {}, "drive_inertia": {"joint9": 0.1}})
    with pytest.raises(UrdfError, match=r"drive_inertia\.joint_1: not a moving joint of the "
                                        r"chain \(did you mean .joint1.\?\)"):
        import_urdf(URDF, {"elastic_links": {}, "drive_inertia": {"joint_1": 0.1}})
    with pytest.raises(UrdfError, match=r"elastic_links\.fore_arm: the URDF has no link "
                                        r"'fore_arm' \(did you mean 'forearm'\?\)"):
        import_urdf(URDF, {"elastic_links": {"fore_arm": {"elastic_length": 0.3, "EI": 1.0}}})
    with pytest.raises(UrdfError, match=r"bad\.flex\.yaml: elastic_links\.upper_arm: must be a "
                                        r"mapping, got list"):
        flex.write_text("elastic_links:\n  upper_arm: [1]\n")
        import_urdf(URDF, flex)
    with pytest.raises(UrdfError, match=r"drive_inertia\.joint1: must not be negative"):
        import_urdf(URDF, {"elastic_links": {}, "drive_inertia": {"joint1": -0.1}})
    dup = tmp_path / "dup.flex.yaml"
    dup.write_text("elastic_links: {}\nelastic_links: {}\n")
    with pytest.raises(UrdfError, match="given twice"):
        import_urdf(URDF, dup)

def test_elastic_link_without_length(tmp_path: Path) -> None:
    path = _urdf(tmp_path, _link("base"), _link("a"), _link("b"),
                 _joint("j1", "base", "a", xyz="0 0 0.1"), _joint("j2", "a", "b", xyz="0 0 0"))
    with pytest.raises(UrdfError, match=r"elastic_links\.a: link 'a' has no length"):
        import_urdf(path, {"elastic_links": {"a": {"elastic_length": 0.2, "EI": 1.0}}})
    with pytest.raises(UrdfError, match=r"elastic_links\.b: link 'b' is the tip"):
        import_urdf(path, {"elastic_links": {"b": {"elastic_length": 0.2, "EI": 1.0}}})


def test_bad_inertia_names_the_link(tmp_path: Path) -> None:
    bad = ('<link name="a"><inertial><mass value="1"/><inertia ixx="1" ixy="0" ixz="0" '
           'iyy="0.1" iyz="0" izz="0.1"/></inertial></link>')
    path = _urdf(tmp_path, _link("base"), bad, _joint("j1", "base", "a"))
    with pytest.raises(UrdfError, match=r"robot\.urdf: the body of link 'a' \(inertia\): "
                                        r"violates the triangle inequality"):
        import_urdf(path)


def test_non_finite_numbers_name_the_part(tmp_path: Path) -> None:
    nan_mass = _urdf(tmp_path, _link("base"), _link("a", mass="nan"), _joint("j1", "base", "a"))
    with pytest.raises(UrdfError, match="link 'a': the inertial's mass, origin and inertia must "
                                        "be finite"):
        import_urdf(nan_mass)
    huge = _urdf(tmp_path, _link("base"), _link("a", mass="1e308", com="1e308 0 0"),
                 _joint("j1", "base", "a"), name="huge.urdf")
    with pytest.raises(UrdfError, match=r"the body of link 'a' \(com\[0\]\): must be finite"):
        import_urdf(huge)
    far = _urdf(tmp_path, _link("base"), _link("a"), _joint("j1", "base", "a", xyz="inf 0 0"),
                name="far.urdf")
    with pytest.raises(UrdfError, match="joint 'j1': the origin's xyz and rpy must be finite"):
        import_urdf(far)


def test_unreadable_urdf(tmp_path: Path) -> None:
    with pytest.raises(UrdfError, match="file not found"):
        import_urdf(tmp_path / "missing.urdf", RIGID)
    bad = tmp_path / "bad.urdf"
    bad.write_text("<robot name='r'><link name='a'>")
    with pytest.raises(UrdfError, match="bad.urdf: not a valid URDF"):
        import_urdf(bad, RIGID)
    orphan = _urdf(tmp_path, _link("base"), _joint("j1", "base", "nowhere"), name="o.urdf")
    with pytest.raises(UrdfError, match="its child link 'nowhere' is not defined"):
        import_urdf(orphan, RIGID)
