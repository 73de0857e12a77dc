"""The mass matrix by the composite-rigid-body recursion (modelgen.model.recursive) against the
expanded sum over the stations (an independent construction: Jacobians of every station, no
composite inertias) at seeded random postures, for ADAM (point masses), the rigid Panda (URDF
bodies, right-angle geometry), the flexible Panda (elastic links among bodies) and a beam-field
arm (rods with mass and tip inertia, a prismatic joint, a locked joint, a turned offset); and
the rigid Panda's recursion against Pinocchio's CRBA where Pinocchio is installed."""

from __future__ import annotations

from pathlib import Path

import casadi as ca
import numpy as np
import pytest

import modelgen
from modelgen.model.backends import CasadiBackend
from modelgen.model.fields import check_fields
from modelgen.model.kinematics import equations_of_motion, uses_recursion, walk_chain

ARMS = Path(modelgen.__file__).resolve().parent.parent / "arms"
POSTURES = 12


def _mass_matrix(arm: modelgen.Arm, recursive: bool) -> ca.Function:
    """M(q) of ``arm`` on the CasADi backend, by the recursion or the expanded sum."""
    n = len(arm.coordinates)
    q = ca.SX.sym("q", n)
    b = CasadiBackend()
    check_fields(arm)
    kin = walk_chain(arm, b, [q[i] for i in range(n)], [0] * n)
    rows = equations_of_motion(arm, b, kin, recursive).mass_matrix
    M = ca.vertcat(*[ca.horzcat(*[ca.SX(x) for x in row]) for row in rows])
    return ca.Function("M", [q], [M])


def _rigid_panda() -> modelgen.Arm:
    pytest.importorskip("urdf_parser_py", reason="the URDF import needs urdf-parser-py")
    from modelgen.model.urdf import import_urdf

    return modelgen.arm_from_dict(import_urdf(ARMS / "urdf" / "panda.urdf", tip="panda_link8"))


def _beam_arm() -> modelgen.Arm:
    """A slide, a shoulder, a steel rod in 2 beam elements (tip inertia), a locked joint, a
    turned offset, an elbow and an off-axis body."""
    return modelgen.arm_from_dict({
        "name": "beam_slide", "gravity": [0.0, -9.81, 0.0], "field": "beam",
        "chain": [
            {"type": "joint", "name": "slide", "kind": "prismatic", "axis": [1, 0, 0],
             "drive_inertia": 0.5},
            {"type": "joint", "name": "shoulder", "axis": [0, 0, 1], "drive_inertia": 0.02},
            {"type": "elastic_link", "name": "rod", "length": 0.4, "elastic_length": 0.3,
             "EI": 100.8, "GJ": 78.54, "tip_mass": 0.3, "tip_inertia": [2e-4, 1e-4, 1e-4],
             "density": 7850.0, "diameter": 0.010, "elements": 2},
            {"type": "joint", "name": "wrist", "axis": [1, 0, 0], "fixed_angle": 0.3},
            {"type": "offset", "translation": [0.02, 0.01, 0.0],
             "rotation": {"axis": [0, 1, 0], "angle": 0.7}},
            {"type": "joint", "name": "elbow", "axis": [0, 1, 0], "drive_inertia": 0.01},
            {"type": "body", "name": "hand", "mass": 0.4, "com": [0.1, 0.02, 0.05],
             "inertia": [1e-3, 2e-3, 2e-3, 1e-4, 0, 2e-4]}],
        "end_effector": {"point": [0.15, 0.0, 0.0]}})


ARM_MAKERS = {
    "adam": lambda: modelgen.load_arm(ARMS / "adam.yaml"),
    "panda": _rigid_panda,
    "panda_flex": lambda: modelgen.load_arm(ARMS / "panda-flex.yaml"),
    "beam": _beam_arm,
}


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(ARM_MAKERS))
def test_recursion_equals_the_expanded_mass_matrix(name: str) -> None:
    arm = ARM_MAKERS[name]()
    expanded, recursive = _mass_matrix(arm, False), _mass_matrix(arm, True)
    rng = np.random.default_rng(7)
    n = len(arm.coordinates)
    for q in rng.uniform(-np.pi, np.pi, (POSTURES, n)) * np.where(
            [c in arm.joint_names for c in arm.coordinates], 1.0, 0.01):
        want, got = np.array(expanded(q)), np.array(recursive(q))
        # the recursion takes the fixed rotations' 12-digit right angles as exact
        assert np.abs(got - want).max() <= 1e-10 * np.abs(want).max(), name
        assert np.allclose(got, got.T, rtol=0, atol=1e-14 * np.abs(want).max())


@pytest.mark.slow
def test_the_shorter_form_is_chosen() -> None:
    for arm in (_rigid_panda(), modelgen.load_arm(ARMS / "adam.yaml")):
        counts = [_mass_matrix(arm, r).n_instructions() for r in (False, True)]
        assert uses_recursion(arm) == (counts[1] < counts[0])
    assert uses_recursion(_rigid_panda())  # 684 instructions against 2,613


@pytest.mark.slow
@pytest.mark.pinocchio
def test_recursion_against_pinocchio_crba() -> None:
    pin = pytest.importorskip("pinocchio", reason="the reference is Pinocchio")
    arm = _rigid_panda()
    full = pin.buildModelFromUrdf(str(ARMS / "urdf" / "panda.urdf"))
    locked = [j for j in range(1, full.njoints) if full.names[j] not in arm.coordinates]
    model = pin.buildReducedModel(full, locked, pin.neutral(full))
    assert list(model.names)[1:] == list(arm.coordinates)
    data = model.createData()
    M_of = _mass_matrix(arm, True)
    rng = np.random.default_rng(3)
    for q in rng.uniform(-np.pi, np.pi, (POSTURES, model.nq)):
        upper = np.array(pin.crba(model, data, q))
        want = np.triu(upper) + np.triu(upper, 1).T
        got = np.array(M_of(q))
        assert np.abs(got - want).max() <= 1e-10 * np.abs(want).max()
