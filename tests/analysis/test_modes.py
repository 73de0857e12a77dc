"""Modal analysis of the deflections (joints locked and with the velocity servo in the loop),
against closed forms computed here from the arm's numbers, not from the model."""

from __future__ import annotations

import math

import numpy as np
import pytest
import yaml
from helpers import task_decompose

import modelgen
from modelgen.analysis.modes import (
    Modes,
    ModesError,
    deflection_modes,
    linear_stiffness,
    servo_gains,
)
from modelgen.analysis.modes_path import modes_along
from modelgen.analysis.modes_report import FREE_ARM, modes_report
from modelgen.errors import ArmError, SingularMassMatrixError
from modelgen.model import catalogue

ADAM_LAMBDA = (300.0, 300.0, 75.0)  # N m s/rad, arms/adam.yaml controller.Lambda


def derive(arm: modelgen.Arm) -> modelgen.Model:
    return modelgen.derive(arm, use_cache=False)


@pytest.fixture(scope="module")
def adam_nominal(adam_model: modelgen.Model) -> np.ndarray:
    """ADAM at (theta1, theta2, theta4) = (0, 30, -30) deg with the static sag under gravity."""
    theta = np.radians([0.0, 30.0, -30.0])
    return np.concatenate([theta, modelgen.static_deflection(adam_model, theta)])


# ---- closed forms ---------------------------------------------------------------------------


def test_single_link_locked_frequency() -> None:
    EI, le, m = 288.1, 0.359, 0.7
    model = derive(catalogue.single_link(EI=EI, elastic_length=le, tip_mass=m))
    modes = deflection_modes(model, np.zeros(model.n))
    expected = math.sqrt(3.0 * EI / (m * le**3)) / (2.0 * math.pi)
    assert expected == pytest.approx(26.0, abs=0.05)
    assert modes.n_modes == 2  # y and z bending, same stiffness and mass
    np.testing.assert_allclose(modes.frequencies_hz, [expected, expected], rtol=1e-12)
    np.testing.assert_array_equal(modes.damping_ratios, [0.0, 0.0])
    assert modes.locked and modes.servo is None
    assert set(modes.shapes) == set(model.coordinates)
    np.testing.assert_array_equal(modes.shapes["wrist"], [0.0, 0.0])


def test_planar_two_link_locked_closed_form() -> None:
    """Two tip masses on two serial cantilevers (in-plane bending, slope coupling on).

    At dy = 0 the tip of link 1 moves along y1 (the link-1 frame's y axis) per unit dy1; the
    tip slope 3 dy1 / (2 le1) turns link 2, moving its tip by L2 along y12 (the link-2 frame's
    y axis, at angle theta2 to y1); dy2 moves the tip of link 2 along y12. Hence
    M22 = [[m1 + m2 |y1 + c y12|^2, m2 (y1 + c y12).y12], [., m2]] with c = 3 L2 / (2 le1) and
    y1 . y12 = cos(theta2), and K22 = diag(3 EI / le1^3, 3 EI / le2^3).
    """
    EI, (L1, L2), (le1, le2), (m1, m2) = 1.0e3, (0.5, 0.4), (0.4, 0.3), (1.0, 0.8)
    model = derive(catalogue.planar_two_link(EI=EI, lengths=(L1, L2), elastic_lengths=(le1, le2),
                                             masses=(m1, m2), drive_inertia=(0.02, 0.01)))
    theta1, theta2 = 0.3, 0.7
    c = 3.0 * L2 / (2.0 * le1)
    a11 = m1 + m2 * (1.0 + 2.0 * c * math.cos(theta2) + c * c)
    a12 = m2 * (math.cos(theta2) + c)
    a22 = m2
    k1, k2 = 3.0 * EI / le1**3, 3.0 * EI / le2**3
    # det(K - w^2 M) = 0: det(M) w^4 - (k1 a22 + k2 a11) w^2 + k1 k2 = 0
    det, b = a11 * a22 - a12 * a12, k1 * a22 + k2 * a11
    root = math.sqrt(b * b - 4.0 * det * k1 * k2)
    omega2 = np.array([(b - root) / (2.0 * det), (b + root) / (2.0 * det)])

    modes = deflection_modes(model, [theta1, theta2, 0.0, 0.0])
    np.testing.assert_allclose(modes.frequencies_hz, np.sqrt(omega2) / (2.0 * math.pi),
                               rtol=1e-10)
    # the shapes solve (K - w^2 M) phi = 0, scaled to a largest entry of 1
    M = np.array([[a11, a12], [a12, a22]])
    for k in range(2):
        phi = np.array([modes.shapes["dy1"][k], modes.shapes["dy2"][k]])
        assert np.max(np.abs(phi)) == pytest.approx(1.0)
        residual = (np.diag([k1, k2]) - omega2[k] * M) @ phi
        assert np.linalg.norm(residual) < 1e-8 * k2
    assert modes.shapes["theta1"].tolist() == [0.0, 0.0]


# ---- ADAM -------------------------------------------------------------------------------------


def test_adam_locked(adam_model: modelgen.Model, adam_nominal: np.ndarray) -> None:
    modes = deflection_modes(adam_model, adam_nominal)
    assert isinstance(modes, Modes)
    assert modes.n_modes == 4
    f = modes.frequencies_hz
    assert np.all(f > 0) and np.all(np.diff(f) > 0)
    np.testing.assert_array_equal(modes.damping_ratios, np.zeros(4))
    assert all(np.all(modes.shapes[j] == 0.0) for j in adam_model.joint_names)


def test_adam_locked_closed_form(adam_model: modelgen.Model) -> None:
    """ADAM's deflection block from its geometry (arms/adam.yaml), at zero deflection.

    In the link-3 frame: dy3, dz3 move the elbow station (0.7 kg) along y, z. Link 5 (0.5 m,
    after theta4 about z) ends at r = 0.5 x5 from the elbow, x5 = (cos t4, sin t4, 0),
    y5 = (-sin t4, cos t4, 0), z5 = z. The elbow slope (3 / (2 le3) per metre of deflection)
    turns link 5 about z for dy3 and about -y for dz3, so the hand station (0.5 kg) moves by
    y + c z x r per dy3, z + c (-y) x r per dz3, and along y5, z5 per dy5, dz5.
    """
    t4 = math.radians(-30.0)
    c = 3.0 / (2.0 * 0.359)
    x, y, z = np.eye(3)
    r = 0.5 * np.array([math.cos(t4), math.sin(t4), 0.0])
    y5 = np.array([-math.sin(t4), math.cos(t4), 0.0])
    J_elbow = np.column_stack([y, z, np.zeros(3), np.zeros(3)])
    J_hand = np.column_stack([y + c * np.cross(z, r), z + c * np.cross(-y, r), y5, z])
    M22 = 0.7 * J_elbow.T @ J_elbow + 0.5 * J_hand.T @ J_hand
    k3, k5 = 3.0 * 288.1 / 0.359**3, 3.0 * 100.8 / 0.394**3
    K22 = np.diag([k3, k3, k5, k5])
    omega2 = np.sort(np.linalg.eigvals(np.linalg.solve(M22, K22)).real)
    q = np.concatenate([np.radians([0.0, 30.0, -30.0]), np.zeros(4)])
    modes = deflection_modes(adam_model, q)
    np.testing.assert_allclose(modes.frequencies_hz, np.sqrt(omega2) / (2.0 * math.pi),
                               rtol=1e-10)


def test_adam_servo_in_loop(adam_model: modelgen.Model, adam_nominal: np.ndarray) -> None:
    np.testing.assert_array_equal(servo_gains(adam_model, settings=adam_model.arm.controller),
                                  ADAM_LAMBDA)
    modes = deflection_modes(adam_model, adam_nominal, servo=ADAM_LAMBDA)
    assert not modes.locked and modes.gravity_stiffness
    assert modes.n_modes >= 4
    assert np.all(np.diff(modes.frequencies_hz) >= 0)
    assert np.all((modes.damping_ratios > 0) & (modes.damping_ratios < 1))
    # the rule: what is kept is complex, what is dropped is real (n = 7: 14 eigenvalues)
    assert np.all(modes.eigenvalues.imag > 0)
    assert np.all(modes.non_oscillatory.imag == 0)
    assert 2 * modes.n_modes + len(modes.non_oscillatory) == 2 * adam_model.n
    s = modes.eigenvalues
    np.testing.assert_allclose(np.abs(s) / (2 * math.pi), modes.frequencies_hz, rtol=1e-12)
    np.testing.assert_allclose(-s.real / np.abs(s), modes.damping_ratios, rtol=1e-12)
    # each kept eigenpair solves the second-order problem (s^2 M + s D + K_lin) phi = 0
    M = adam_model.mass_matrix(adam_nominal)
    K = linear_stiffness(adam_model, adam_nominal)
    D = np.diag([*ADAM_LAMBDA, 0.0, 0.0, 0.0, 0.0])
    for k in range(modes.n_modes):
        phi = np.array([modes.shapes[c][k] for c in adam_model.coordinates])
        residual = (s[k] ** 2 * M + s[k] * D + K) @ phi
        assert np.linalg.norm(residual) < 1e-8 * np.abs(s[k]) ** 2 * np.linalg.norm(M)
    # the same gains by name, and by the arm file
    by_name = deflection_modes(adam_model, adam_nominal, servo=dict(zip(adam_model.joint_names,
                                                                  ADAM_LAMBDA, strict=True)))
    np.testing.assert_allclose(by_name.frequencies_hz, modes.frequencies_hz, rtol=1e-12)


def test_stiff_servo_tends_to_locked(adam_model: modelgen.Model, adam_nominal: np.ndarray) -> None:
    locked = deflection_modes(adam_model, adam_nominal)
    stiff = deflection_modes(adam_model, adam_nominal, servo=1e6)
    assert stiff.n_modes == locked.n_modes == 4
    np.testing.assert_allclose(stiff.frequencies_hz, locked.frequencies_hz, rtol=0.01)
    assert np.all(stiff.damping_ratios < 1e-3)
    # like with like (gravity stiffness in both): far closer
    locked_g = deflection_modes(adam_model, adam_nominal, gravity_stiffness=True)
    np.testing.assert_allclose(stiff.frequencies_hz, locked_g.frequencies_hz, rtol=1e-6)


def test_gravity_stiffness_is_the_hessian_of_gravity(adam_model: modelgen.Model,
                                                     adam_nominal: np.ndarray) -> None:
    K_lin = linear_stiffness(adam_model, adam_nominal)
    h = 1e-6
    fd = np.empty_like(K_lin)
    for j in range(adam_model.n):
        dq = np.zeros(adam_model.n)
        dq[j] = h
        force = lambda q: adam_model.gravity_vector(q) + adam_model.elastic_force(q)  # noqa: E731
        fd[:, j] = (force(adam_nominal + dq) - force(adam_nominal - dq)) / (2 * h)
    np.testing.assert_allclose(K_lin, fd, atol=1e-5 * np.abs(K_lin).max())
    np.testing.assert_array_equal(linear_stiffness(adam_model, adam_nominal, gravity=False),
                                  adam_model.stiffness_matrix(adam_nominal))


@pytest.mark.slow
def test_modes_along_and_plot(adam_model: modelgen.Model, tmp_path) -> None:
    theta2 = np.radians(np.linspace(10.0, 50.0, 5))
    path = np.zeros((5, adam_model.n))
    path[:, 1], path[:, 2] = theta2, -theta2
    along = modes_along(adam_model, path, servo=ADAM_LAMBDA, s=np.degrees(theta2),
                        s_label="theta2 = -theta4 [deg]")
    assert along.locked_frequencies_hz.shape == (5, 4)
    assert along.servo_frequencies_hz is not None and along.servo_frequencies_hz.shape[0] == 5
    for k, q in enumerate(path):
        np.testing.assert_allclose(along.locked_frequencies_hz[k],
                                   deflection_modes(adam_model, q).frequencies_hz, rtol=1e-12)
    png = along.plot(tmp_path / "modes.png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    locked_only = modes_along(adam_model, path[:2])
    assert locked_only.servo is None and locked_only.servo_frequencies_hz is None
    locked_only.plot(tmp_path / "locked.png")


def test_bad_input(adam_model: modelgen.Model, adam_nominal: np.ndarray,
                   planar_model: modelgen.Model) -> None:
    with pytest.raises(ModesError, match="expected 3 servo gains"):
        deflection_modes(adam_model, adam_nominal, servo=[1.0, 2.0])
    with pytest.raises(ModesError, match="non-negative"):
        deflection_modes(adam_model, adam_nominal, servo=[1.0, -2.0, 3.0])
    with pytest.raises(ModesError, match="missing"):
        deflection_modes(adam_model, adam_nominal, servo={"theta1": 1.0})
    with pytest.raises(ValueError, match="expected 7 coordinates"):
        deflection_modes(adam_model, np.zeros(3))
    bare = planar_model
    with pytest.raises(ArmError, match="controller.Lambda"):
        servo_gains(bare, settings=bare.arm.controller)


def test_no_modes_from_a_singular_mass_matrix() -> None:
    """A twist of link 3 without rotary inertia anywhere: out of the arm's plane three
    deflections (dz3, tw3, dz5) move two point masses, so a combination of them moves no
    inertia at every posture. The modes name a coordinate of it instead of returning
    frequencies; a disk's tip inertia at the elbow gives the twist its inertia."""
    text = (catalogue.ARMS_DIR / "adam.yaml").read_text()
    assert text.count("deflections: [dy3, dz3]") == 1
    text = text.replace("deflections: [dy3, dz3]", "twist: true\n    deflections: [dy3, dz3, tw3]")
    model = derive(modelgen.arm_from_dict(yaml.safe_load(text)))
    for posture in ((30.0, -30.0), (10.0, 0.0)):
        q = np.zeros(model.n)
        q[1:3] = np.radians(posture)
        for servo in (None, ADAM_LAMBDA):
            with pytest.raises(SingularMassMatrixError, match="moves no inertia") as info:
                deflection_modes(model, q, servo=servo)
            assert len(info.value.coordinates) == 1
            assert info.value.coordinates[0] in ("dz3", "tw3", "dz5")
    text = text.replace("twist: true", "twist: true\n    tip_inertia: [1.0e-3, 5.0e-4, 5.0e-4]")
    model = derive(modelgen.arm_from_dict(yaml.safe_load(text)))
    q = np.zeros(model.n)
    q[1:3] = np.radians([30.0, -30.0])
    modes = deflection_modes(model, q)
    assert modes.n_modes == 5 and np.all(np.isfinite(modes.frequencies_hz))


def test_modes_tracked_through_a_crossing(adam_model: modelgen.Model) -> None:
    """Near theta2 = -theta4 = 8 deg ADAM's two upper servo-in-loop modes cross in frequency:
    sorted by frequency their damping ratios jump; tracked by shape they run on smoothly."""
    theta2 = np.radians(np.linspace(4.0, 14.0, 11))
    path = np.zeros((len(theta2), adam_model.n))
    path[:, 1], path[:, 2] = theta2, -theta2
    tracked = modes_along(adam_model, path, servo=ADAM_LAMBDA)
    sorted_ = modes_along(adam_model, path, servo=ADAM_LAMBDA, track=False)
    jump = lambda a: np.max(np.abs(np.diff(a, axis=0)))  # noqa: E731
    assert jump(sorted_.servo_damping_ratios) > 0.01
    assert jump(tracked.servo_damping_ratios) < 0.002
    # the same modes, only the columns differ
    np.testing.assert_allclose(np.sort(tracked.servo_frequencies_hz, axis=1),
                               sorted_.servo_frequencies_hz, rtol=1e-12)
    np.testing.assert_array_equal(tracked.servo_order[0], np.arange(4))


# ---- one arm file for both fields (modes --field) ---------------------------------------------


def _adam_file(tmp_path, name: str, *, rods: bool = False, field: str | None = None,
               K_v: object = 0.0, deflection_limit: object = None) -> str:
    """arms/adam.yaml with steel rods (1 element per link: few coordinates), a top-level
    field, K_v and a deflection limit as given, and a quick decomposition."""
    data = yaml.safe_load((catalogue.ARMS_DIR / "adam.yaml").read_text())
    if rods:
        for element in data["chain"]:
            if element.get("type") == "elastic_link":
                element.update(density=7850.0, diameter=0.013, damping_ratio=0.01)
                if field == "beam":
                    element["elements"] = 1
    if field is not None:
        data["field"] = field
    data["controller"]["K_v"] = K_v
    if deflection_limit is not None:
        data["controller"]["deflection_limit"] = deflection_limit
    data["task"]["decomposition"] = {"samples": 12}
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return str(path)


@pytest.mark.slow
def test_modes_in_the_other_field_need_only_the_servo_gains(tmp_path, capsys) -> None:
    """Reproducer: ``modes --field`` refused an arm file whose gains name the coordinates of
    the file's own field (K_v per free deflection of the cantilever, or naming a beam node);
    modes need only the servo gains, and the law refuses such gains where it is built."""
    from modelgen.cli import main
    from modelgen.control.law import build_control_law
    from modelgen.model.fields import arm_with_field

    assert main(["modes", str(catalogue.ARMS_DIR / "adam.yaml"), "--field", "beam"]) == 0
    listed = _adam_file(tmp_path, "listed.yaml", rods=True, K_v=[32.0, 32.0])
    assert main(["modes", listed, "--field", "beam"]) == 0          # K_v: one per dz3, dz5
    beam = _adam_file(tmp_path, "beam.yaml", rods=True, field="beam",
                      K_v={"dz3": 32.0, "link3_ry1": 1.0},
                      deflection_limit={"link3_ry1": 0.1})
    assert main(["modes", beam, "--field", "cantilever"]) == 0
    assert "elastic field cantilever" in capsys.readouterr().out
    arm = arm_with_field(modelgen.load_arm(beam), "cantilever")
    assert arm.controller is not None and "link3_ry1" not in arm.controller.deflections
    model = modelgen.derive(arm)
    dec = task_decompose(model, samples=12)
    wall = modelgen.Constraint.from_task(arm.task)
    with pytest.raises(ArmError, match=r"controller\.deflection_limit\.link3_ry1: 'link3_ry1' "
                                       r"is a coordinate of this arm in its other elastic "
                                       r"field, not of this model \(its deflections: dy3"):
        build_control_law(model, wall, dec, settings=arm.controller)
    with pytest.raises(ArmError, match=r"controller\.K_v\.link3_ry1: .* other elastic field"):
        build_control_law(model, wall, dec, settings=arm.controller,
                          overrides={"deflection_limit": {"dy3": 0.1}})
    assert build_control_law(model, wall, dec, settings=arm.controller,
                             overrides={"K_v": 32.0, "deflection_limit": {}}) is not None
    with pytest.raises(ArmError, match=r"controller\.K_v\.dz9: unknown deflection"):
        modelgen.load_arm(_adam_file(tmp_path, "typo.yaml", K_v={"dz9": 1.0}))


@pytest.mark.slow
def test_compare_fields_with_rods_of_mass(tmp_path, capsys) -> None:
    """Reproducer: ``modes --compare-fields`` of an arm with rods of mass ended in "zip()
    argument 2 is longer than argument 1": the beam field has more modes than the
    cantilever; the excess is that of the modes both have."""
    from modelgen.cli import main

    rods = _adam_file(tmp_path, "rods.yaml", rods=True)
    assert main(["modes", rods, "--compare-fields"]) == 0
    row = capsys.readouterr().out.splitlines()[1]
    assert len(row.split("|")[-1].split()) == 4


@pytest.mark.slow
def test_modes_name_the_torsion_the_field_leaves_out(tmp_path, capsys) -> None:
    """Reproducer: modes said nothing of the torsion modes that the links' GJ implies and
    the field in use leaves out (the cantilever without twist: ADAM's links 3 and 5)."""
    from modelgen.analysis.modes import torsion_left_out
    from modelgen.cli import main
    from modelgen.model.fields import arm_with_field

    assert main(["modes", str(catalogue.ARMS_DIR / "adam.yaml")]) == 0
    note = capsys.readouterr().out.splitlines()[-1]
    assert note.startswith("note: link3, link5 have GJ but no torsion coordinate")
    assert "--compare-fields" in note
    adam = catalogue.adam()
    assert torsion_left_out(arm_with_field(adam, "beam")) == ("link3", "link5")  # condensed
    rods = modelgen.load_arm(_adam_file(tmp_path, "rods.yaml", rods=True, field="beam"))
    assert torsion_left_out(rods) == ()                       # the nodes twist
    text = (catalogue.ARMS_DIR / "adam.yaml").read_text().replace(
        "deflections: [dy3, dz3]", "twist: true\n    tip_inertia: [1.0e-3, 5.0e-4, 5.0e-4]\n"
        "    deflections: [dy3, dz3, tw3]")
    twisted = tmp_path / "twisted.yaml"
    twisted.write_text(text)
    assert main(["modes", str(twisted)]) == 0
    assert capsys.readouterr().out.splitlines()[-1].startswith("note: link5 has GJ but no")


# ---- the report modelgen modes prints ---------------------------------------------------------


def test_modes_report_is_what_the_command_prints(tmp_path, capsys) -> None:
    """:func:`modes_report` chains what ``modelgen modes`` runs: the task's decomposition for
    the posture, the static deflections, both tables; the command prints its text."""
    from modelgen.cli import main

    adam = catalogue.ARMS_DIR / "adam.yaml"
    report = modes_report(adam, contact=1e4)
    dec = report.decomposition
    assert dec is not None and report.constraint is not None
    assert report.constraint.expression == "y - 0.375" and report.wall_stiffness == 1e4
    np.testing.assert_array_equal(report.q[:3], dec.nominal)
    np.testing.assert_allclose(report.q[3:], modelgen.static_deflection(report.model, dec.nominal))
    np.testing.assert_array_equal(report.servo, ADAM_LAMBDA)
    assert report.locked.locked and report.servoed is not None and not report.servoed.locked
    assert report.where.startswith("against the wall phi = ")
    assert main(["modes", str(adam), "--contact", "10000"]) == 0
    assert capsys.readouterr().out == report.text() + "\n"
    free = modes_report(modelgen.load_arm(adam), posture={"theta2": math.radians(40.0)})
    assert free.where == FREE_ARM and free.q[1] == pytest.approx(math.radians(40.0))
    assert free.q[2] == pytest.approx(dec.nominal[2])
    assert main(["modes", str(adam), "--posture", "theta2=40"]) == 0
    assert capsys.readouterr().out == free.text() + "\n"
    assert free.plot(tmp_path / "m.png").read_bytes()[:4] == b"\x89PNG"
    with pytest.raises(ModesError, match="posture: unknown joint"):
        modes_report(adam, posture={"theta9": 0.0})


def test_modes_report_without_task_or_controller() -> None:
    bare = catalogue.planar_two_link()
    report = modes_report(bare)
    assert report.decomposition is None and report.servoed is None and report.servo is None
    np.testing.assert_array_equal(report.q[:2], [bare.task.nominal.get(n, 0.0)
                                                 for n in bare.joint_names])
    assert "no controller: section, so no servo gains" in report.text()
    with pytest.raises(ModesError, match="contact: needs the task's constraint"):
        modes_report(bare, contact=1e4)
    with pytest.raises(ModesError, match="needs the task's constraint"):
        report.plot("never.png")
