"""The view's scene data, checked without a browser: positions against hand-computed
kinematics and the derived model's CasADi functions (another evaluation path than the view's
float walk), ADAM's first modes moving link 5 in the plane the paper says, a replayed run's
frames and end-effector path against its CSV, and bad run files refused in one line."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

import modelgen
from modelgen.model import catalogue
from modelgen.viewer.build import view_scene
from modelgen.viewer.pose import pose_at
from modelgen.viewer.run import RunFileError, read_run, run_animation
from modelgen.viewer.scene import SHOWN_FRACTION

ADAM = catalogue.ARMS_DIR / "adam.yaml"

PLANAR = {
    "name": "planar", "gravity": [0.0, -9.81, 0.0],
    "chain": [
        {"type": "joint", "name": "a", "axis": [0, 0, 1], "drive_inertia": 0.1},
        {"type": "offset", "translation": [0.5, 0.0, 0.0]},
        {"type": "joint", "name": "b", "axis": [0, 0, 1], "drive_inertia": 0.1},
        {"type": "elastic_link", "name": "tip", "length": 0.3, "elastic_length": 0.2,
         "EI": 50.0, "tip_mass": 0.4, "deflections": ["dy", "dz"]},
    ],
    "end_effector": {"point": [0.1, 0.0, 0.0]},
}


def test_a_planar_arm_is_where_the_hand_computation_puts_it() -> None:
    """Joints, link ends and end-effector of a two-joint arm (0.5 m rigid link, a 0.3 m
    elastic link, a 0.1 m tool) at a = 30, b = 45 deg with a tip deflection dy = 1 mm: by
    hand, and the end-effector also by the model's CasADi function."""
    arm = modelgen.arm_from_dict(PLANAR)
    a, b, dy = math.radians(30.0), math.radians(45.0), 1e-3
    q = np.array([a, b, dy, 0.0])
    pose = pose_at(arm, q)
    elbow = 0.5 * np.array([math.cos(a), math.sin(a), 0.0])
    ux = np.array([math.cos(a + b), math.sin(a + b), 0.0])
    uy = np.array([-math.sin(a + b), math.cos(a + b), 0.0])
    tip = elbow + 0.3 * ux + dy * uy
    slope = 3.0 * dy / (2.0 * 0.2)  # the cantilever's tip slope turns the tool
    tool = 0.1 * (math.cos(slope) * ux + math.sin(slope) * uy)
    np.testing.assert_allclose([j.position for j in pose.joints], [np.zeros(3), elbow],
                               atol=1e-15)
    np.testing.assert_allclose(pose.joints[1].axis, [0.0, 0.0, 1.0])
    np.testing.assert_allclose(pose.end_effector, tip + tool, atol=1e-15)
    model = modelgen.derive(arm)
    np.testing.assert_allclose(pose.end_effector, model.end_effector_position(q), atol=1e-14)
    kinds = [(line.name, line.kind) for line in pose.links]
    assert kinds == [("offset 1", "rigid"), ("tip (rigid part)", "rigid"),
                     ("tip", "elastic")]
    line = pose.links[2].points
    np.testing.assert_allclose(line[0], elbow + 0.1 * ux, atol=1e-15)  # elastic part's root
    np.testing.assert_allclose(line[-1], tip, atol=1e-15)
    np.testing.assert_allclose(pose.masses[0].position, tip, atol=1e-15)


@pytest.fixture(scope="module")
def adam() -> modelgen.Model:
    return modelgen.derive(modelgen.load_arm(ADAM))


def test_every_drawn_station_is_the_models(adam: modelgen.Model) -> None:
    """At random configurations the tips and the end-effector the view draws are the derived
    model's (CasADi) ``station_positions`` and ``end_effector_position``."""
    rng = np.random.default_rng(3)
    for _ in range(3):
        q = np.concatenate([rng.uniform(-2, 2, adam.n_joints), rng.normal(0, 0.01, 4)])
        pose = pose_at(adam.arm, q)
        np.testing.assert_allclose(pose.end_effector, adam.end_effector_position(q),
                                   atol=1e-14)
        stations = adam.station_positions(q)
        for mass in pose.masses:
            np.testing.assert_allclose(mass.position, stations[mass.name.split()[0]],
                                       atol=1e-14)


def _link5_motion(animation) -> np.ndarray:
    """The range (3,) [m] of link 5's tip over an animation's frames."""
    tips = np.array([next(line.points[-1] for line in pose.links if line.name == "link5")
                     for pose in animation.poses])
    return np.ptp(tips, axis=0)


def test_adams_first_modes_move_link5_as_the_paper_says(adam: modelgen.Model) -> None:
    """Against the wall (the experiments' 10 kN/m) the first locked mode moves link 5's tip
    along z, the free direction at the nominal posture, and hardly in the x-y plane of the
    arm; the free arm's first locked mode is the in-plane one (y deflection, 8.3 Hz below
    the out-of-plane 8.65 Hz), moving the tip in x-y and not along z."""
    scene = view_scene(adam.arm, modes=1, contact=1e4, model=adam)
    locked = scene.animations[0]
    assert locked.name == "locked mode 1" and "8.65 Hz" in locked.label
    span = _link5_motion(locked)
    assert span[2] > 50 * max(span[0], span[1])
    shown = 2 * SHOWN_FRACTION * scene.reach  # the hand, past link 5, moves the most
    assert 0.8 * shown < span[2] <= 1.001 * shown
    free = view_scene(adam.arm, modes=1, model=adam).animations[0]
    span = _link5_motion(free)
    assert "8.31 Hz" in free.label and span[2] < 1e-3 * max(span[0], span[1])


def _write_run(path: Path, model: modelgen.Model, Q: np.ndarray) -> np.ndarray:
    """A run CSV in simulate's format (header with units, t f_n x y z, deflections, joints,
    commands) with x, y, z from the model's CasADi end-effector function; returns them."""
    nj = model.n_joints
    names = ["t [s]", "f_n [N]", "x [m]", "y [m]", "z [m]"]
    names += [f"{d} [m]" for d in model.deflection_names]
    names += [f"{j} [rad]" for j in model.joint_names]
    names += [f"{j}_com [rad/s]" for j in model.joint_names]
    ee = model.end_effector_position(Q)
    rows = [",".join(names)]
    for k, q in enumerate(Q):
        values = [0.01 * k, 5.0 + np.sin(k), *ee[k], *q[nj:], *q[:nj], *np.zeros(nj)]
        rows.append(",".join(f"{v:.10g}" for v in values))
    path.write_text("\r\n".join(rows) + "\r\n")
    return ee


def test_a_replayed_run_has_a_frame_per_sample_and_the_csvs_path(
        adam: modelgen.Model, tmp_path: Path) -> None:
    """A 40-sample run named z-suppressed: 40 frames at the CSV's times, the end-effector
    path (the view's kinematics of the joint and deflection columns) equal to the CSV's
    x, y, z to its 10 digits, a force arrow per frame along -y (the wall's -n) of the
    stated scale."""
    k = 40
    t = np.arange(k) / k
    Q = np.zeros((k, adam.n))
    Q[:, :3] = np.radians([0.0, 30.0, -30.0]) + np.outer(np.sin(6 * t), [0.0, 0.05, -0.04])
    Q[:, 4] = 0.003 * np.sin(40 * t)  # dz3
    Q[:, 6] = 0.004 * np.cos(40 * t)  # dz5
    csv = tmp_path / "z-suppressed.csv"
    ee = _write_run(csv, adam, Q)
    run = read_run(csv, adam.arm)
    constraint = modelgen.Constraint("y - 0.375")
    anim = run_animation(adam, run, constraint=constraint, reach=1.0)
    assert len(anim.poses) == k and anim.name == "run z-suppressed"
    np.testing.assert_allclose(anim.times, 0.01 * np.arange(k))
    np.testing.assert_allclose(anim.end_effector, ee, atol=1e-9)
    assert anim.force is not None and len(anim.force) == k
    f = 5.0 + np.sin(np.arange(k))
    lengths = np.array([np.linalg.norm(a.vector) for a in anim.force])
    np.testing.assert_allclose(lengths, 0.2 * f / f.max(), rtol=1e-9)
    assert all(a.vector[1] < 0 and abs(a.vector[0]) + abs(a.vector[2]) < 1e-12
               for a in anim.force)
    factor = float(anim.label.split("deflections x ")[1].split(";")[0])
    assert factor > 1.0
    np.testing.assert_allclose(anim.poses[5].q[3:], factor * Q[5, 3:], rtol=1e-9)


def test_bad_run_files_are_refused_in_one_line(adam: modelgen.Model, tmp_path: Path) -> None:
    bad = tmp_path / "bad.csv"
    bad.write_text("t [s],f_n [N],x [m],y [m],z [m]\r\n0,0,0,0,0\r\n")
    with pytest.raises(RunFileError, match="no column 'theta1'"):
        read_run(bad, adam.arm)
    Q = np.zeros((3, adam.n))
    _write_run(bad, adam, Q)
    bad.write_text(bad.read_text().replace("0.02,", "nan,", 1))
    with pytest.raises(RunFileError, match="row 4"):
        read_run(bad, adam.arm)
    with pytest.raises(RunFileError, match="file not found"):
        read_run(tmp_path / "none.csv", adam.arm)


@pytest.mark.slow
def test_beam_nodes_lie_on_the_drawn_centre_line(tmp_path: Path) -> None:
    """ADAM with steel rods in the beam field, 2 elements per link, every node displaced: each
    drawn node is the link root plus (x_i, u_y, u_z) of that node in the root frame; the tip
    node is the model's (CasADi) station; an element's midpoint is the cubic Hermite of its
    nodes' displacements and slopes, by hand."""
    import yaml

    data = yaml.safe_load(ADAM.read_text())
    data["field"] = "beam"
    for element in data["chain"]:
        if element.get("type") == "elastic_link":
            element.update(density=7850.0, diameter=0.02, elements=2)
    arm = modelgen.arm_from_dict(data)
    model = modelgen.derive(arm)
    rng = np.random.default_rng(5)
    q = np.concatenate([np.radians([10.0, 30.0, -40.0]), rng.normal(0.0, 3e-3, model.n - 3)])
    pose = pose_at(arm, q)
    from modelgen.model.frames import arm_frames

    frames = {e.name: e for e in arm_frames(arm, q).elements if e.kind == "elastic"}
    values = dict(zip(model.coordinates, q, strict=True))
    drawn = iter(pose.nodes)
    for link in arm.elastic_links:
        dofs = dict(zip(link.beam_dofs(), link.deflections, strict=True))
        root = frames[link.name]
        h = link.elastic_length / link.elements
        rigid = link.length - link.elastic_length
        for node in range(1, link.elements + 1):
            local = [rigid + h * node, values[dofs[(node, "uy")]], values[dofs[(node, "uz")]]]
            np.testing.assert_allclose(next(drawn), root.p0 + root.R0 @ local, atol=1e-14)
        line = next(x.points for x in pose.links if x.name == link.name)
        w_b, t_b = values[dofs[(1, "uy")]], values[dofs[(1, "rz")]]  # element 1: root clamped
        mid = [rigid + h / 2, 0.5 * w_b - h / 8 * t_b, None]
        w_b, t_b = values[dofs[(1, "uz")]], -values[dofs[(1, "ry")]]  # r_y = -du_z/dx
        mid[2] = 0.5 * w_b - h / 8 * t_b
        np.testing.assert_allclose(line[2], root.p0 + root.R0 @ mid, atol=1e-14)
        tip = model.station_positions(q)[link.name]
        np.testing.assert_allclose(line[-1], tip, atol=1e-14)


def test_the_wall_and_its_side(adam: modelgen.Model) -> None:
    """ADAM's plane: the patch's corners on phi = 0, centred where the end-effector meets it,
    the side arrow into phi < 0; a curved surface sampled on a grid that straddles it."""
    from modelgen.viewer.scene import wall_of

    scene = view_scene(adam.arm, model=adam)
    wall = scene.wall
    assert wall is not None and wall.corners is not None and wall.label.startswith("phi = y")
    np.testing.assert_allclose(wall.corners[:, 1], 0.375, atol=1e-12)
    q = scene.static.q.copy()
    q[adam.n_joints:] /= scene.static_factor  # the true static deflections
    np.testing.assert_allclose(wall.corners.mean(axis=0), adam.end_effector_position(q),
                               atol=1e-6)
    assert (wall.side.origin + wall.side.vector)[1] < 0.375
    sphere = modelgen.Constraint("x**2 + y**2 + z**2 - 1")
    box = np.array([[-1.5, -1.5, -1.5], [1.5, 1.5, 1.5]])
    curved = wall_of(sphere, np.array([0.0, 0.8, 0.0]), 1.0, box)
    assert curved.corners is None and curved.values is not None
    assert curved.values.min() < 0.0 < curved.values.max()
    tip = curved.side.origin + curved.side.vector
    assert float(sphere.value(tip)) < 0.0
    np.testing.assert_allclose(curved.side.origin, [0.0, 0.8 + 0.36 / 1.6, 0.0])


def test_frames_on_request(adam: modelgen.Model) -> None:
    """With ``frames`` the figure carries each frame's x, y, z axes of the stated length: the
    base and ADAM's 7 joints and 2 elastic-link tips, each axis a unit column of the frame's
    rotation (orthonormal); without, none."""
    from modelgen.viewer.render import figure

    scene = view_scene(adam.arm, model=adam, frames=True)
    traces = [t for t in figure(scene)["data"] if t["meta"]["kind"] == "frames"]
    assert [t["meta"]["axis"] for t in traces] == ["x", "y", "z"]
    count = 1 + 7 + 2
    axes = []
    for t in traces:
        xyz = np.array([t["x"], t["y"], t["z"]], dtype=float).T  # (3 per frame, 3), gaps NaN
        assert xyz.shape == (3 * count, 3)
        axes.append((xyz[1::3] - xyz[0::3]) / (0.08 * scene.reach))
    for k in range(count):
        R = np.column_stack([a[k] for a in axes])
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-4)  # rounded to 1 um
    plain = figure(view_scene(adam.arm, model=adam))["data"]
    assert not [t for t in plain if t["meta"]["kind"] == "frames"]


def test_names_from_files_reach_the_page_as_text(adam: modelgen.Model, tmp_path: Path) -> None:
    """A run file named with markup: its name in the page keeps only letters, digits and
    ``._-``; the titles escape what they quote."""
    from modelgen.viewer.render import figure

    Q = np.zeros((3, adam.n))
    Q[:, :3] = np.radians([0.0, 30.0, -30.0])
    csv = tmp_path / "<img src=x onerror=alert(1)>.csv"
    _write_run(csv, adam, Q)
    run = read_run(csv, adam.arm)
    assert run.name == "_img_src_x_onerror_alert_1__"
    scene = view_scene(adam.arm, model=adam, run=csv)
    text = json.dumps(figure(scene))
    assert "<img" not in text and "onerror=alert(1)>" not in text


@pytest.mark.parametrize("arm_file", ["arms/adam.yaml", "modelgen/arms/adam-plant.yaml",
                                      "tests/data/slider/slider.yaml"])
def test_the_walk_of_many_configurations_at_once_is_each_ones_walk(arm_file: str) -> None:
    """arm_frames_many (one walk over arrays, what replays and mode animations draw) gives
    every configuration's frames, centre lines and beam nodes as its own float walk does:
    the cantilever, the beam field with rod mass and a prismatic joint; a zero column (the
    first configuration at the zero posture) is not dropped from the others."""
    from modelgen.model.frames import arm_frames, arm_frames_many

    arm = modelgen.load_arm(Path(__file__).resolve().parents[2] / arm_file)
    rng = np.random.default_rng(7)
    qs = 0.3 * rng.standard_normal((4, len(arm.coordinates)))
    qs[0] = 0.0
    many = arm_frames_many(arm, qs)
    assert len(many) == len(qs)
    for batch, q in zip(many, qs, strict=True):
        one = arm_frames(arm, q)
        assert [e.name for e in batch.elements] == [e.name for e in one.elements]
        np.testing.assert_allclose(batch.end_effector, one.end_effector, atol=1e-14)
        for a, b in zip(batch.elements, one.elements, strict=True):
            for attr in ("R0", "p0", "R", "p", "axis", "centre", "nodes"):
                x, y = getattr(a, attr), getattr(b, attr)
                assert (x is None) == (y is None)
                if x is not None:
                    np.testing.assert_allclose(x, y, atol=1e-14, err_msg=f"{a.name}.{attr}")
    assert arm_frames_many(arm, np.zeros((0, len(arm.coordinates)))) == []
    with pytest.raises(ValueError, match="coordinates"):
        arm_frames_many(arm, np.zeros((2, len(arm.coordinates) + 1)))
