"""The ``sensors:`` section and the measurement model: one-line rejections naming the field;
the section leaves the mechanics alone; a gauge's strain of a cantilever under a tip load (the
model's own static deflection) against the closed form ``F (l - x) c / EI`` in both fields;
the SymPy form against the CasADi one, and the force reading against a rotation built here."""

from __future__ import annotations

import copy
import math
from typing import Any

import numpy as np
import pytest
import yaml

import modelgen
from modelgen.errors import ArmError
from modelgen.model import catalogue
from modelgen.model.measurement import (
    measurement_casadi,
    measurement_model,
    measurement_symbolic,
    measurement_text,
)

EI, GJ, L, LE, C = 100.8, 78.54, 0.5, 0.394, 0.005  # N m^2, N m^2, m, m, m


def _adam() -> dict[str, Any]:
    return yaml.safe_load((catalogue.ARMS_DIR / "adam.yaml").read_text())


def one_link(field: str = "cantilever", gauges: list | None = None, **link: Any) -> dict:
    """A joint and one elastic link pointing along x, no gravity, the hand at the link's end."""
    elastic = {"type": "elastic_link", "name": "rod", "length": L, "elastic_length": LE,
               "EI": EI, "GJ": GJ, "tip_mass": 0.5, "deflections": ["dy", "dz"],
               "field": field, **link}
    return {"name": "rod_arm", "gravity": [0.0, 0.0, 0.0],
            "chain": [{"type": "joint", "name": "theta1", "axis": [0, 0, 1]}, elastic],
            "end_effector": {"point": [0.0, 0.0, 0.0]},
            "sensors": {"strain_gauges": gauges or []}}


def test_adam_sensors_leave_the_mechanics_alone() -> None:
    with_sensors = modelgen.arm_from_dict(_adam())
    data = _adam()
    del data["sensors"]
    without = modelgen.arm_from_dict(data)
    assert with_sensors.fingerprint() == without.fingerprint()
    assert without.sensors.empty and not with_sensors.sensors.empty
    assert [g.name for g in with_sensors.sensors.strain_gauges] == ["sg3y", "sg3z", "sg5y",
                                                                    "sg5z"]
    assert with_sensors.sensors.estimator == "kalman"
    assert with_sensors.to_dict()["sensors"]["force"]["cutoff"] == 20.0


@pytest.mark.parametrize(("edit", "field", "problem"), [
    (lambda s: s.update(extra=1), "sensors.extra", "unknown key"),
    (lambda s: s["strain_gauges"][0].update(link="link4"), "sensors.strain_gauges[0].link",
     "not an elastic link"),
    (lambda s: s["strain_gauges"][0].update(direction="x"),
     "sensors.strain_gauges[0].direction", "must be one of"),
    (lambda s: s["strain_gauges"][0].update(direction="torsion"),
     "sensors.strain_gauges[0].direction", "no twist"),
    (lambda s: s["strain_gauges"][1].update(at=0.359), "sensors.strain_gauges[1].at",
     "below the link's elastic length"),
    (lambda s: s["strain_gauges"][1].update(fibre=0), "sensors.strain_gauges[1].fibre",
     "positive"),
    (lambda s: s["strain_gauges"][1].update(noise=-1e-6), "sensors.strain_gauges[1].noise",
     "negative"),
    (lambda s: s["strain_gauges"][1].update(offset=0.5), "sensors.strain_gauges[1].offset",
     "outside the gauge's range"),
    (lambda s: s["strain_gauges"][1].update(name="sg3y"), "sensors.strain_gauges[1].name",
     "already a name"),
    (lambda s: s["strain_gauges"][1].update(name="int"), "sensors.strain_gauges[1].name",
     "keyword"),
    (lambda s: s["encoders"][0].update(joint="joint3"), "sensors.encoders[0].joint",
     "not a moving joint"),
    (lambda s: s["encoders"][0].update(noise=1e-4), "sensors.encoders[0]", "exactly one"),
    (lambda s: s["encoders"][0].update(counts_per_turn=1), "sensors.encoders[0].counts_per_turn",
     "integer >= 2"),
    (lambda s: s["encoders"].append({"joint": "theta1", "noise": 0.0}),
     "sensors.encoders[3].joint", "two encoders"),
    (lambda s: s["force"].update(axes=["x", "x"]), "sensors.force.axes", "distinct axes"),
    (lambda s: s["force"].update(cutoff=60.0), "sensors.force.cutoff", "Nyquist"),
    (lambda s: s.update(rate_cutoff=50.0), "sensors.rate_cutoff", "Nyquist"),
    (lambda s: s.update(estimator="ekf"), "sensors.estimator", "static, kalman"),
    (lambda s: s.update(strain_gauges=[{}] * 65), "sensors.strain_gauges", "at most 64"),
])
def test_bad_sensors_name_the_field(edit: Any, field: str, problem: str) -> None:
    data = _adam()
    edit(data["sensors"])
    with pytest.raises(ArmError) as info:
        modelgen.arm_from_dict(data, source="adam.yaml")
    message = str(info.value)
    assert "\n" not in message
    assert f"adam.yaml: {field}:" in message, message
    assert problem in message, message


def _tip_load_strains(field: str, at: list[float], force: float, direction: str,
                      **link: Any) -> np.ndarray:
    """The gauges' strains (bridge factor 1) at ``at`` [m] from the elastic root, the link
    held at the deflection the derived model's stiffness gives under ``force`` [N] at the
    hand along ``direction``."""
    gauges = [{"name": f"g{i}", "link": "rod", "at": x, "direction": direction, "fibre": C}
              for i, x in enumerate(at)]
    arm = modelgen.arm_from_dict(one_link(field, gauges, **link))
    model = modelgen.derive(arm)
    q = np.zeros(model.n)
    J = model.end_effector_jacobian(q)
    load = np.array([0.0, force if direction == "y" else 0.0, force if direction == "z" else 0.0])
    K = model.stiffness_matrix(q)[1:, 1:]
    q[1:] = np.linalg.solve(K, J[:, 1:].T @ load)
    return measurement_model(arm).gauge_readings(q)


@pytest.mark.parametrize("direction", ["y", "z"])
def test_cantilever_strain_under_a_tip_load_is_the_closed_form(direction: str) -> None:
    at, force = [0.0, 0.1, 0.25], 7.5
    strains = _tip_load_strains("cantilever", at, force, direction)
    expected = [force * (LE - x) * C / EI for x in at]   # M(x) = F (l - x), eps = c M / EI
    np.testing.assert_allclose(strains, expected, rtol=1e-10)


@pytest.mark.parametrize("direction", ["y", "z"])
def test_beam_node_strain_under_a_tip_load_is_the_closed_form(direction: str) -> None:
    # A tip-loaded beam deflects as a cubic, which the elements' Hermite shapes hold exactly:
    # the curvature is exact everywhere, in every element.
    at, force = [0.0, 0.05, 0.1, 0.2, 0.3, 0.39], -4.0
    strains = _tip_load_strains("beam", at, force, direction, density=7850.0, diameter=0.01,
                                elements=3)
    expected = [force * (LE - x) * C / EI for x in at]
    np.testing.assert_allclose(strains, expected, rtol=1e-9, atol=1e-15)


def test_torsion_gauge_reads_half_the_shear_strain() -> None:
    gauges = [{"name": "gt", "link": "rod", "at": 0.1, "direction": "torsion", "fibre": C,
               "bridge_factor": 4.0}]
    arm = modelgen.arm_from_dict(one_link("cantilever", gauges, twist=True,
                                          deflections=["dy", "dz", "tw"]))
    torque = 0.8                                   # N m: twist T l / GJ, shear c T / GJ
    q = np.array([0.0, 0.0, 0.0, torque * LE / GJ])
    np.testing.assert_allclose(measurement_model(arm).gauge_readings(q),
                               [4.0 * 0.5 * C * torque / GJ], rtol=1e-12)


def test_massless_rod_in_the_beam_field_is_refused() -> None:
    gauges = [{"name": "g0", "link": "rod", "at": 0.0, "direction": "y", "fibre": C}]
    arm = modelgen.arm_from_dict(one_link("beam", gauges))
    with pytest.raises(ArmError, match="massless rod in the beam field"):
        measurement_model(arm)


def test_sympy_and_casadi_agree_and_the_force_is_read_in_the_hand_frame() -> None:
    data = _adam()
    data["sensors"]["strain_gauges"][1]["offset"] = 1e-4
    arm = modelgen.arm_from_dict(data)
    q_sym, f_sym, n_sym, y_sym = measurement_symbolic(arm)
    h = measurement_casadi(arm)
    rng = np.random.default_rng(3)
    for _ in range(3):
        q = rng.uniform(-0.3, 0.3, len(q_sym))
        f_n, n = rng.uniform(1, 20), rng.normal(size=3)
        sub = {**dict(zip(q_sym, q, strict=True)), f_sym: f_n,
               **dict(zip(n_sym, n, strict=True))}
        y_a = np.array([float(v) for v in y_sym.xreplace(sub)])
        y_b = np.array(h(q, f_n, n)).ravel()
        np.testing.assert_allclose(y_a, y_b, rtol=1e-12, atol=1e-15)
    # At zero deflections the hand frame of ADAM is the base frame turned by pi about y and
    # then by the joints about its z (theta2 + theta4 + joint6) and y (theta1) axes.
    q = np.zeros(len(q_sym))
    q[:3] = [0.2, 0.5, -0.3]                       # theta1, theta2, theta4
    n = np.array([0.0, 1.0, 0.0])
    y = np.array(h(q, 10.0, n)).ravel()[-3:]

    def rot(axis: int, a: float) -> np.ndarray:
        c, s = math.cos(a), math.sin(a)
        i, j = [(1, 2), (2, 0), (0, 1)][axis]
        R = np.eye(3)
        R[i, i], R[i, j], R[j, i], R[j, j] = c, -s, s, c
        return R

    R = rot(1, math.pi) @ rot(1, 0.2) @ rot(2, 0.5) @ rot(2, -0.3) @ rot(2, math.pi / 2)
    np.testing.assert_allclose(y, 10.0 * R.T @ n, atol=1e-12)
    mm = measurement_model(arm)
    assert mm.names[-3:] == ("force_x", "force_y", "force_z")
    assert mm.noise[4] == pytest.approx(2 * math.pi / 65536 / math.sqrt(12))


def test_show_prints_the_measurement_model(capsys: pytest.CaptureFixture[str],
                                           tmp_path: Any) -> None:
    gauges = [{"name": "g0", "link": "rod", "at": 0.1, "direction": "z", "fibre": C,
               "bridge_factor": 2.0, "offset": 1e-5}]
    path = tmp_path / "rod.yaml"
    path.write_text(yaml.safe_dump(one_link("cantilever", copy.deepcopy(gauges))))
    from modelgen.cli import main

    assert main(["show", str(path)]) == 0
    out = capsys.readouterr().out
    coefficient = 2.0 * 3 * C * (LE - 0.1) / LE**3
    assert f"g0 [-] = {coefficient:.6g}*dz + 1.0e-5" in out   # in the data's precision
    assert measurement_text(modelgen.arm_from_dict(one_link())) == ""


def test_the_urdf_import_writes_no_sensors() -> None:
    from modelgen.model.urdf import import_urdf

    urdf = catalogue.ARMS_DIR / "urdf"
    data = import_urdf(urdf / "two_link_flex.urdf", urdf / "two_link_flex.flex.yaml")
    assert "sensors" not in data
    assert modelgen.arm_from_dict(data).sensors.empty
