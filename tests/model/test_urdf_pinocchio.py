"""URDF import against Pinocchio: four robots of example-robot-data (UR5, Franka Panda, Kinova
Gen2, xArm7) imported straight from the shipped files with a tip link, compared with Pinocchio's
model of the whole file reduced with every joint off the chain locked at neutral.

At 100 seeded random configurations and velocities: M, h (rnea with zero acceleration minus
gravity), g, the tip's position and its Jacobian (LOCAL_WORLD_ALIGNED, linear part) agree to a
relative 1e-10 (the largest difference over the largest reference entry, per quantity and
configuration), and M is positive definite (a Cholesky factorisation exists). Skipped where
Pinocchio or the example-robot-data URDFs are not installed."""

from __future__ import annotations

import importlib.metadata
from pathlib import Path

import numpy as np
import pytest

import modelgen

pin = pytest.importorskip("pinocchio", reason="the reference is Pinocchio")
pytest.importorskip("urdf_parser_py", reason="the URDF import needs urdf-parser-py")

from modelgen.model.urdf import import_urdf  # noqa: E402

#: Robot -> (URDF under example-robot-data's robots folder, tip link).
ROBOTS = {
    "ur5": ("ur_description/urdf/ur5_robot.urdf", "tool0"),
    "panda": ("panda_description/urdf/panda.urdf", "panda_link8"),
    "kinova": ("kinova_description/robots/kinova.urdf", "j2s6s200_end_effector"),
    "xarm7": ("xarm_description/urdf/xarm7.urdf", "link_eef"),
}
CONFIGURATIONS = 100
TOLERANCE = 1e-10


def robots_folder() -> Path | None:
    """example-robot-data's ``robots`` folder: from the distribution's file list, else
    relative to Pinocchio's cmeel prefix; None when neither has it."""
    marker = ROBOTS["ur5"][0]
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError:
        dist = None
    for file in (dist.files or []) if dist is not None else []:
        if str(file).replace("\\", "/").endswith(f"robots/{marker}"):
            path = Path(str(dist.locate_file(file)))
            if path.is_file():
                return path.parents[len(Path(marker).parts) - 1]
    for parent in Path(pin.__file__).resolve().parents:
        if parent.name == "cmeel.prefix":
            folder = parent / "share" / "example-robot-data" / "robots"
            return folder if (folder / marker).is_file() else None
    return None


ROBOTS_FOLDER = robots_folder()
pytestmark = [pytest.mark.pinocchio,
              pytest.mark.skipif(ROBOTS_FOLDER is None,
                                 reason="example-robot-data's URDFs are not installed")]


def reduced_model(urdf: Path, tip: str) -> tuple[object, int]:
    """Pinocchio's model of the whole file with the joints that do not carry ``tip`` locked at
    neutral, and the tip frame's id in it."""
    full = pin.buildModelFromUrdf(str(urdf))
    joint = full.frames[full.getFrameId(tip)].parentJoint
    carrying = set()
    while joint > 0:
        carrying.add(joint)
        joint = full.parents[joint]
    locked = [j for j in range(1, full.njoints) if j not in carrying]
    model = pin.buildReducedModel(full, locked, pin.neutral(full)) if locked else full
    return model, model.getFrameId(tip)


def pin_configuration(model: object, theta: np.ndarray) -> np.ndarray:
    """Pinocchio's q for joint angles ``theta`` (a continuous joint is (cos, sin))."""
    q = np.zeros(model.nq)
    for k in range(1, model.njoints):
        joint = model.joints[k]
        angle = theta[joint.idx_v]
        if joint.nq == 2:
            q[joint.idx_q:joint.idx_q + 2] = np.cos(angle), np.sin(angle)
        else:
            q[joint.idx_q] = angle
    return q


def relative(actual: np.ndarray, expected: np.ndarray) -> float:
    return float(np.abs(actual - expected).max() / np.abs(expected).max())


@pytest.fixture(scope="module", params=sorted(ROBOTS))
def robot(request: pytest.FixtureRequest) -> tuple[str, modelgen.Model, object, int]:
    """One robot imported and derived (once per session through the derivation cache), and
    Pinocchio's reduced model of it."""
    file, tip = ROBOTS[request.param]
    urdf = ROBOTS_FOLDER / file
    model = modelgen.derive(modelgen.arm_from_dict(import_urdf(urdf, tip=tip)))
    reference, frame = reduced_model(urdf, tip)
    return request.param, model, reference, frame


@pytest.mark.slow
def test_matches_pinocchio(robot: tuple[str, modelgen.Model, object, int],
                           record_property) -> None:
    name, model, reference, frame = robot
    n = model.n
    assert model.coordinates == tuple(reference.names[1:]) and reference.nv == n
    rng = np.random.default_rng(12)
    theta = rng.uniform(-np.pi, np.pi, (CONFIGURATIONS, n))
    qd = rng.normal(0.0, 1.0, (CONFIGURATIONS, n))
    f = model.functions
    batch = {
        "M": np.asarray(f["mass_matrix"].map(CONFIGURATIONS)(theta.T)),
        "h": np.asarray(f["bias_vector"].map(CONFIGURATIONS)(theta.T, qd.T)),
        "g": np.asarray(f["gravity_vector"].map(CONFIGURATIONS)(theta.T)),
        "p": np.asarray(f["end_effector_position"].map(CONFIGURATIONS)(theta.T)),
        "J": np.asarray(f["end_effector_jacobian"].map(CONFIGURATIONS)(theta.T)),
    }
    data = reference.createData()
    worst = dict.fromkeys(batch, 0.0)
    for k in range(CONFIGURATIONS):
        q = pin_configuration(reference, theta[k])
        M = pin.crba(reference, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        g = pin.computeGeneralizedGravity(reference, data, q).copy()
        h = pin.rnea(reference, data, q, qd[k], np.zeros(n)) - g
        pin.framesForwardKinematics(reference, data, q)
        p = data.oMf[frame].translation.copy()
        J = pin.computeFrameJacobian(reference, data, q, frame,
                                     pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)[:3]
        ours = {"M": batch["M"][:, k * n:(k + 1) * n], "h": batch["h"][:, k],
                "g": batch["g"][:, k], "p": batch["p"][:, k],
                "J": batch["J"][:, k * n:(k + 1) * n]}
        for key, expected in (("M", M), ("h", h), ("g", g), ("p", p), ("J", J)):
            worst[key] = max(worst[key], relative(ours[key], expected))
        np.linalg.cholesky(ours["M"])          # raises unless M is positive definite
    for key, value in worst.items():
        record_property(f"{name}_{key}_relative_error", value)
    assert max(worst.values()) <= TOLERANCE, worst


def test_panda_import_is_quiet(tmp_path: Path, capfd: pytest.CaptureFixture,
                               caplog: pytest.LogCaptureFixture) -> None:
    """The parser's own complaints about tags and attributes it does not know (dozens on the
    Panda) never reach the terminal; modelgen's warning on what it does not model (the joints'
    stiffness K) is logged once."""
    from modelgen.cli import main

    out = tmp_path / "panda.yaml"
    urdf = ROBOTS_FOLDER / ROBOTS["panda"][0]
    assert main(["import-urdf", str(urdf), "--tip", "panda_link8", "-o", str(out)]) == 0
    err = capfd.readouterr().err
    assert all(line.startswith("modelgen: ") for line in err.splitlines()), err
    warnings = [r.getMessage() for r in caplog.records if r.levelname == "WARNING"]
    assert len(warnings) == 1 and "panda_joint1 (D=1, K=7000" in warnings[0], warnings
