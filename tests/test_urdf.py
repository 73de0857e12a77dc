"""URDF import: the shipped test arm against rigid-body dynamics computed here directly from the
URDF's numbers (homogeneous transforms from xyz/rpy, not modelgen), and the error cases."""

from __future__ import annotations

import logging
import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

import modelgen
from modelgen.model import catalogue

pytest.importorskip("urdf_parser_py", reason="the URDF import needs urdf-parser-py")

from modelgen.model.urdf import UrdfError, cmd_import_urdf, import_urdf, write_arm_yaml  # noqa: E402

URDF = catalogue.ARMS_DIR / "urdf" / "two_link_flex.urdf"
FLEX = catalogue.ARMS_DIR / "urdf" / "two_link_flex.flex.yaml"
RIGID = {"elastic_links": {}}
RNG = np.random.default_rng(20261214)
GRAVITY = np.array([0.0, 0.0, -9.81])


def derive(description: dict) -> modelgen.Model:
    return modelgen.derive(modelgen.arm_from_dict(description), use_cache=False)


# ---- an independent rigid-body model, straight from the XML -------------------------------------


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


class RigidUrdf:
    """Forward kinematics and rigid-body mass matrix of a serial URDF (read with ElementTree)."""

    def __init__(self, path: Path):
        root = ET.parse(path).getroot()
        self.links = {}
        for link in root.findall("link"):
            inertial = link.find("inertial")
            if inertial is None:
                continue
            origin = inertial.find("origin")
            I = inertial.find("inertia").attrib  # noqa: E741
            tensor = np.array([[I["ixx"], I["ixy"], I["ixz"]], [I["ixy"], I["iyy"], I["iyz"]],
                               [I["ixz"], I["iyz"], I["izz"]]], dtype=float)
            self.links[link.get("name")] = (
                float(inertial.find("mass").get("value")),
                _floats(origin.get("xyz") if origin is not None else None, "0 0 0"),
                _rot(_floats(origin.get("rpy") if origin is not None else None, "0 0 0")),
                tensor)
        joints = {j.find("parent").get("link"): j for j in root.findall("joint")}
        children = {j.find("child").get("link") for j in joints.values()}
        link = next(name for name in self.links if name not in children)
        self.order = [(None, link)]
        while link in joints:
            j = joints[link]
            origin = j.find("origin")
            axis = j.find("axis")
            spec = (j.get("type"), _floats(origin.get("xyz"), "0 0 0"),
                    _rot(_floats(origin.get("rpy"), "0 0 0")),
                    _floats(axis.get("xyz") if axis is not None else None, "1 0 0"))
            link = j.find("child").get("link")
            self.order.append((spec, link))
        self.n = sum(1 for spec, _ in self.order if spec and spec[0] != "fixed")

    def frames(self, theta: np.ndarray) -> tuple[dict, list, np.ndarray]:
        """Link frames (4x4, world), the moving joints' (world axis, world origin), and the
        last frame."""
        T = np.eye(4)
        frames, axes, k = {}, [], 0
        for spec, link in self.order:
            if spec is not None:
                kind, xyz, R, axis = spec
                T = T @ _homogeneous(R, xyz)
                if kind != "fixed":
                    axes.append((T[:3, :3] @ axis / np.linalg.norm(axis), T[:3, 3].copy()))
                    T = T @ _homogeneous(_axis_rotation(axis, theta[k]), np.zeros(3))
                    k += 1
            frames[link] = T.copy()
        return frames, axes, T

    def mass_matrix(self, theta: np.ndarray, *, rotary: bool = False) -> np.ndarray:
        """sum m J_c^T J_c (point masses at the centres of mass); with ``rotary``, only the
        rotary-inertia terms sum J_w^T R I R^T J_w instead."""
        frames, axes, _ = self.frames(theta)
        M = np.zeros((self.n, self.n))
        upstream = 0
        for spec, link in self.order:
            if spec is not None and spec[0] != "fixed":
                upstream += 1
            if link not in self.links:
                continue
            m, com, R_in, tensor = self.links[link]
            T = frames[link]
            c = T[:3, :3] @ com + T[:3, 3]
            Jv = np.zeros((3, self.n))
            Jw = np.zeros((3, self.n))
            for i in range(upstream):
                a, o = axes[i]
                Jv[:, i] = np.cross(a, c - o)
                Jw[:, i] = a
            if rotary:
                R = T[:3, :3] @ R_in
                M += Jw.T @ (R @ tensor @ R.T) @ Jw
            else:
                M += m * Jv.T @ Jv
        return M

    def gravity_vector(self, theta: np.ndarray) -> np.ndarray:
        frames, axes, _ = self.frames(theta)
        g = np.zeros(self.n)
        upstream = 0
        for spec, link in self.order:
            if spec is not None and spec[0] != "fixed":
                upstream += 1
            if link not in self.links:
                continue
            m, com, _, _ = self.links[link]
            c = frames[link][:3, :3] @ com + frames[link][:3, 3]
            for i in range(upstream):
                a, o = axes[i]
                g[i] -= m * np.cross(a, c - o) @ GRAVITY
        return g


@pytest.fixture(scope="module")
def reference() -> RigidUrdf:
    return RigidUrdf(URDF)


@pytest.fixture(scope="module")
def rigid() -> modelgen.Model:
    return derive(import_urdf(URDF, RIGID))


# ---- the shipped arm -------------------------------------------------------------------------


def test_shipped_import_loads(tmp_path: Path) -> None:
    description = import_urdf(URDF, FLEX)
    arm = modelgen.arm_from_dict(description)
    assert arm.name == "two_link_flex"
    assert arm.joint_names == ("joint1", "joint2", "joint3")
    assert arm.deflection_names == ("dy_upper", "dz_upper", "dy_fore", "dz_fore")
    upper, fore = arm.elastic_links
    assert (upper.name, upper.length, upper.elastic_length, upper.tip_mass) == \
        ("upper_arm", 0.4, 0.32, 1.2)
    assert (fore.name, fore.length, dict(fore.EI), fore.tip_mass) == \
        ("forearm", 0.35, {"y": 90.0, "z": 110.0}, 0.6)
    assert [j.drive_inertia for j in arm.joints] == [0.05, 0.05, 0.02]
    out = write_arm_yaml(description, tmp_path / "arm.yaml")
    assert modelgen.load_arm(out).fingerprint() == arm.fingerprint()
    assert str(tmp_path) not in out.read_text()  # no machine paths in the file


def test_rigid_mass_matrix_matches_independent_dynamics(rigid: modelgen.Model,
                                                        reference: RigidUrdf) -> None:
    assert rigid.coordinates == ("joint1", "joint2", "joint3")
    for _ in range(6):
        theta = RNG.uniform(-math.pi, math.pi, 3)
        np.testing.assert_allclose(rigid.mass_matrix(theta), reference.mass_matrix(theta),
                                   rtol=0, atol=1e-10)
        np.testing.assert_allclose(rigid.gravity_vector(theta), reference.gravity_vector(theta),
                                   rtol=0, atol=1e-10)
        _, _, T_tool = reference.frames(theta)
        np.testing.assert_allclose(rigid.end_effector_position(theta), T_tool[:3, 3],
                                   rtol=0, atol=1e-12)


def test_dropped_rotary_inertia(reference: RigidUrdf, caplog: pytest.LogCaptureFixture,
                                record_property) -> None:
    """The import keeps point masses only; the URDF's inertia tensors are dropped and said so.
    How much they would add is recorded (``dropped_rotary_share``) and bounded here."""
    with caplog.at_level(logging.WARNING, logger="modelgen.model.urdf"):
        model = derive(import_urdf(URDF, RIGID))
    message = " ".join(r.getMessage() for r in caplog.records)
    assert "rotary inertia of rigid links dropped" in message
    for link in ("shoulder", "upper_arm", "forearm", "tool"):
        assert f"{link} (" in message
    assert "base_link (" not in message   # fixed to the root: nothing is lost
    theta = RNG.uniform(-math.pi, math.pi, 3)
    rotary = reference.mass_matrix(theta, rotary=True)
    kept = model.mass_matrix(theta)
    share = np.linalg.norm(rotary) / np.linalg.norm(kept + rotary)
    record_property("dropped_rotary_share", share)
    assert 1e-3 < share < 0.2
    np.testing.assert_allclose(kept, reference.mass_matrix(theta), atol=1e-10)


def test_elastic_links_at_zero_deflection(reference: RigidUrdf) -> None:
    """With the flex file: at e = 0 the joint block is the rigid dynamics of the lumped masses
    (each elastic link's mass at its tip, its inertia tensor as the tip inertia) plus the drive
    inertias; K22 is 3 EI / l_e^3 per bending direction."""
    model = derive(import_urdf(URDF, FLEX))
    lumped = RigidUrdf(URDF)
    for link, tip in (("upper_arm", 0.4), ("forearm", 0.35)):
        m, _, R_in, tensor = lumped.links[link]
        lumped.links[link] = (m, np.array([tip, 0.0, 0.0]), R_in, tensor)
    elastic_only = RigidUrdf(URDF)
    elastic_only.links = {k: lumped.links[k] for k in ("upper_arm", "forearm")}
    drive = np.diag([0.05, 0.05, 0.02])
    for _ in range(3):
        theta = RNG.uniform(-math.pi, math.pi, 3)
        M11 = model.mass_matrix(np.concatenate([theta, np.zeros(4)]))[:3, :3]
        expected = (lumped.mass_matrix(theta) + elastic_only.mass_matrix(theta, rotary=True)
                    + drive)
        np.testing.assert_allclose(M11, expected, rtol=0, atol=1e-10)
    K22 = model.stiffness_matrix()[3:, 3:]
    np.testing.assert_allclose(np.diag(K22), [3 * 250.0 / 0.32**3, 3 * 250.0 / 0.32**3,
                                              3 * 90.0 / 0.3**3, 3 * 110.0 / 0.3**3])


def test_cmd_import_urdf(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    out = tmp_path / "sub" / "two_link_flex.yaml"
    assert cmd_import_urdf(str(URDF), str(FLEX), str(out), False) == 0
    printed = capsys.readouterr().out
    assert f"wrote {out}" in printed and "dy_upper" in printed
    # its own file (recorded with its hash) is rewritten without --force
    assert cmd_import_urdf(str(URDF), str(FLEX), str(out), False) == 0
    # a file the user edited since is theirs: refused without --force, replaced with it
    out.write_text(out.read_text() + "# my notes\n")
    before = out.read_text()
    with pytest.raises(UrdfError, match="did not generate.*--force"):
        cmd_import_urdf(str(URDF), str(FLEX), str(out), False)
    with pytest.raises(UrdfError, match="did not generate"):
        write_arm_yaml(import_urdf(URDF, RIGID), out)
    assert out.read_text() == before
    assert cmd_import_urdf(str(URDF), str(FLEX), str(out), True) == 0
    write_arm_yaml(import_urdf(URDF, RIGID), out, force=True)
    assert modelgen.load_arm(out).deflection_names == ()


def test_import_urdf_never_writes_through_a_link(tmp_path: Path) -> None:
    """Reproducer: the output path a dangling symlink (or a link to a user's dotfile)."""
    dotfile = tmp_path / ".profile"
    dotfile.write_text("export KEEP=1\n")
    link = tmp_path / "arm.yaml"
    link.symlink_to(dotfile)
    with pytest.raises(UrdfError, match="symbolic link"):
        cmd_import_urdf(str(URDF), str(FLEX), str(link), False)
    assert cmd_import_urdf(str(URDF), str(FLEX), str(link), True) == 0
    assert dotfile.read_text() == "export KEEP=1\n" and not link.is_symlink()
    dangling = tmp_path / "other.yaml"
    dangling.symlink_to(tmp_path / "elsewhere" / "target.yaml")
    with pytest.raises(UrdfError, match="symbolic link"):
        cmd_import_urdf(str(URDF), str(FLEX), str(dangling), False)
    assert not (tmp_path / "elsewhere").exists()


# ---- variants and errors ---------------------------------------------------------------------


def _link(name: str, mass: float = 0.5, com: str = "0.1 0 0") -> str:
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
    assert [e["name"] for e in description["chain"] if e["type"] == "point_mass"] == \
        ["base", "x_link"]
    assert arm.name == "test_bot"
    assert import_urdf(path, RIGID, name="other")["name"] == "other"


def test_branched_tree(tmp_path: Path) -> None:
    path = _urdf(tmp_path, _link("base"), _link("left"), _link("right"),
                 _joint("j_left", "base", "left"), _joint("j_right", "base", "right"))
    with pytest.raises(UrdfError, match=r"link 'base' has 2 child joints \('j_left', "
                                        r"'j_right'\).*serial chain"):
        import_urdf(path, RIGID)


@pytest.mark.parametrize("kind", ["prismatic", "floating", "planar"])
def test_rejected_joint_types(tmp_path: Path, kind: str) -> None:
    path = _urdf(tmp_path, _link("base"), _link("a"), _link("b"),
                 _joint("j1", "base", "a"), _joint("slider", "a", "b", kind))
    with pytest.raises(UrdfError, match=f"joint 'slider' is {kind}"):
        import_urdf(path, RIGID)


def test_no_moving_joint(tmp_path: Path) -> None:
    path = _urdf(tmp_path, _link("base"), _link("a"), _joint("weld", "base", "a", "fixed"))
    with pytest.raises(UrdfError, match="no revolute or continuous joint"):
        import_urdf(path, RIGID)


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
    with pytest.raises(UrdfError, match=r"drive_inertia\.joint9: not a revolute"):
        import_urdf(URDF, {"elastic_links": {}, "drive_inertia": {"joint9": 0.1}})
    with pytest.raises(UrdfError, match=r"drive_inertia\.joint_1: not a revolute or continuous "
                                        r"joint of the URDF \(did you mean 'joint1'\?\)"):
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


def test_elastic_link_geometry_errors(tmp_path: Path) -> None:
    path = _urdf(tmp_path, _link("base"), _link("a"), _link("b"),
                 _joint("j1", "base", "a", xyz="0 0 0.1"), _joint("j2", "a", "b", xyz="0.3 0.05 0"))
    with pytest.raises(UrdfError, match="link 'a' is not along its x axis"):
        import_urdf(path, {"elastic_links": {"a": {"elastic_length": 0.2, "EI": 1.0}}})
    with pytest.raises(UrdfError, match=r"elastic_links\.b: an elastic link needs a child joint"):
        import_urdf(path, {"elastic_links": {"b": {"elastic_length": 0.2, "EI": 1.0}}})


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
