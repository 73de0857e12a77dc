"""The beam field (``field: beam``): each elastic link an exact Euler-Bernoulli element (both
bending planes, torsion), its tip rotations condensed, in the model's own station coordinates.
Checked against the test-only frame FEM over postures, the reference table, energy
conservation, and the SymPy program against CasADi."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.integrate
import yaml
from frame_fem import adam_locked_frequencies

import modelgen
from modelgen.analysis.modes import deflection_modes
from modelgen.errors import ArmError
from modelgen.model import catalogue


def _adam_text(**extra: str) -> str:
    text = (catalogue.ARMS_DIR / "adam.yaml").read_text()
    for defl in ("[dy3, dz3]", "[dy5, dz5]"):
        assert text.count(f"deflections: {defl}") == 1
        keys = "".join(f"{k}: {v}\n    " for k, v in {"field": "beam", **extra}.items())
        text = text.replace(f"deflections: {defl}", f"{keys}deflections: {defl}")
    return text


@pytest.fixture(scope="module")
def adam_beam() -> modelgen.Model:
    return modelgen.derive(modelgen.arm_from_dict(yaml.safe_load(_adam_text())))


def _locked(model: modelgen.Model, theta: tuple[float, float, float]) -> np.ndarray:
    q = np.zeros(model.n)
    q[:3] = np.radians(theta)
    return deflection_modes(model, q).frequencies_hz


@pytest.mark.slow
@pytest.mark.parametrize("theta2, theta4", [(30.0, -30.0), (10.0, 0.0), (30.0, -90.0),
                                            (30.0, -120.0), (60.0, -45.0), (0.0, -60.0)])
def test_beam_field_matches_the_frame_fem(adam_beam: modelgen.Model, theta2: float,
                                          theta4: float) -> None:
    """Within 0.02 % of the FEM at every posture (the FEM's axial compliance, which the station
    coordinates leave out, is the difference), the out-of-plane mode lowest."""
    in_plane, out_of_plane = adam_locked_frequencies(math.radians(theta2), math.radians(theta4))
    f = _locked(adam_beam, (0.0, theta2, theta4))
    np.testing.assert_allclose(f, np.sort(np.concatenate([in_plane, out_of_plane])), rtol=2e-4)
    assert f[0] == pytest.approx(out_of_plane[0], rel=2e-4)


def test_beam_field_reference_table(adam_beam: modelgen.Model) -> None:
    """ADAM at the nominal posture, massless rods: 7.93 / 7.83 / 40.60 / 39.33 Hz (in-plane 1,
    out-of-plane 1, in-plane 2, out-of-plane 2), within 0.5 %; the frequencies do not depend
    on theta1 (the structure turns rigidly about the shoulder)."""
    f = _locked(adam_beam, (0.0, 30.0, -30.0))
    np.testing.assert_allclose(f, [7.83, 7.93, 39.33, 40.60], rtol=5e-3)
    np.testing.assert_allclose(_locked(adam_beam, (40.0, 30.0, -30.0)), f, rtol=1e-10)


@pytest.mark.slow
def test_beam_field_conserves_energy_and_keeps_the_mass_matrix(adam_beam: modelgen.Model,
                                                               adam_model: modelgen.Model
                                                               ) -> None:
    """The field changes the stiffness only (M is the cantilever field's, K depends on the
    posture); a free swing under gravity conserves the total energy."""
    n = adam_beam.n
    q0 = np.concatenate([np.radians([10.0, 30.0, -60.0]), [2e-3, -1e-3, 2e-3, 1e-3]])
    np.testing.assert_allclose(adam_beam.mass_matrix(q0), adam_model.mass_matrix(q0),
                               rtol=1e-14, atol=1e-15)
    K = [adam_beam.stiffness_matrix(np.concatenate([np.radians([0.0, 30.0, t4]), [0.0] * 4]))
         for t4 in (-30.0, -90.0)]
    assert np.abs(K[0] - K[1]).max() > 10.0  # N/m: posture-dependent

    def rhs(_t: float, x: np.ndarray) -> np.ndarray:
        return np.concatenate([x[n:], adam_beam.forward_dynamics(x[:n], x[n:])])

    sol = scipy.integrate.solve_ivp(rhs, (0.0, 0.3), np.concatenate([q0, np.zeros(n)]),
                                    t_eval=np.linspace(0.0, 0.3, 301), rtol=1e-10, atol=1e-12,
                                    method="DOP853")
    assert sol.success
    energy = [adam_beam.kinetic_energy(x[:n], x[n:]) + adam_beam.potential_energy(x[:n])
              for x in sol.y.T]
    assert np.ptp(energy) < 1e-7 * (abs(energy[0]) + 1.0)


def test_beam_field_symbolic_program_agrees_with_casadi(adam_beam: modelgen.Model) -> None:
    q = np.array([0.2, 0.6, -0.9, 2e-3, -1e-3, 3e-3, 1e-3])
    qd = np.zeros(adam_beam.n)
    for key in ("stiffness_matrix", "elastic_force"):
        symbolic = np.asarray(adam_beam.symbolic.lambdify(key)(q, qd), dtype=float)
        np.testing.assert_allclose(symbolic.reshape(-1),
                                   np.asarray(getattr(adam_beam, key)(q)).reshape(-1),
                                   rtol=1e-10, atol=1e-9)


@pytest.mark.parametrize("extra, message", [
    ({"density": "7850.0", "diameter": "0.01"}, "in the beam field with a massless rod"),
    ({"twist": "true", "deflections": "[a, b, c]"}, "no twist coordinate"),
    ({"slope_coupling": "false"}, "slope_coupling: true"),
])
def test_beam_field_refuses_what_it_does_not_cover(extra: dict, message: str) -> None:
    text = (catalogue.ARMS_DIR / "adam.yaml").read_text()
    keys = "".join(f"{k}: {v}\n    " for k, v in {"field": "beam", **extra}.items()
                   if k != "deflections")
    defl = extra.get("deflections", "[dy5, dz5]")
    text = text.replace("slope_coupling: true\n    deflections: [dy5, dz5]",
                        f"{keys}deflections: {defl}")
    text = text.replace("deflections: [dy3, dz3]", "field: beam\n    deflections: [dy3, dz3]")
    with pytest.raises(ArmError, match=message):
        modelgen.derive(modelgen.arm_from_dict(yaml.safe_load(text)), use_cache=False)


def test_beam_field_refuses_mixed_fields_and_offsets_between_links() -> None:
    text = (catalogue.ARMS_DIR / "adam.yaml").read_text()
    mixed = text.replace("deflections: [dy3, dz3]", "field: beam\n    deflections: [dy3, dz3]")
    with pytest.raises(ArmError, match="every elastic link of the arm in the beam field"):
        modelgen.derive(modelgen.arm_from_dict(yaml.safe_load(mixed)), use_cache=False)
    offset = _adam_text().replace(
        "  - {type: joint, name: joint5,",
        "  - {type: offset, translation: [0.0, 0.05, 0.0]}\n  - {type: joint, name: joint5,")
    with pytest.raises(ArmError,
                       match=r"chain\[5\]: the beam field with massless rods takes only revolute"):
        modelgen.derive(modelgen.arm_from_dict(yaml.safe_load(offset)), use_cache=False)
    with pytest.raises(ArmError, match="field: must be one of cantilever, beam"):
        modelgen.arm_from_dict(yaml.safe_load(_adam_text().replace("field: beam",
                                                                   "field: shell")))


def test_arm_with_field_is_the_file_key(adam_beam: modelgen.Model) -> None:
    from modelgen.model.fields import arm_with_field

    arm = arm_with_field(catalogue.adam(), "beam")
    assert arm.fingerprint() == adam_beam.arm.fingerprint()
    assert arm_with_field(arm, "cantilever").fingerprint() == catalogue.adam().fingerprint()
    with pytest.raises(ArmError, match="unknown elastic field 'plate'"):
        arm_with_field(arm, "plate")



@pytest.mark.slow
def test_compare_fields_over_the_elbow(tmp_path) -> None:
    """The two fields side by side over theta4 (paper Fig. 4 style): the beam column is the
    frame FEM's, the cantilever's first out-of-plane mode +55 % above it at theta4 = -90 deg."""
    from modelgen.analysis.modes import ModesError
    from modelgen.analysis.modes_path import compare_fields

    angles = np.radians([-30.0, -90.0, -120.0])
    comparison = compare_fields(catalogue.adam(), "theta4", angles)
    for i, angle in enumerate(angles):
        in_plane, out_of_plane = adam_locked_frequencies(math.radians(30.0), angle)
        np.testing.assert_allclose(comparison.frequencies_hz["beam"][i],
                                   np.sort(np.concatenate([in_plane, out_of_plane])),
                                   rtol=2e-4)
    assert comparison.frequencies_hz["cantilever"][1, 1] / _out_of_plane_first(-90.0) - 1.0 \
        == pytest.approx(0.55, abs=0.005)
    text = comparison.table()
    assert len(text.splitlines()) == 1 + len(angles) and "-90.00 deg" in text
    png = comparison.plot(tmp_path / "fields.png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(ModesError, match="unknown joint 'theta3'"):
        compare_fields(catalogue.adam(), "theta3", angles)
    with pytest.raises(ModesError, match="1 to 2000 finite angles"):
        compare_fields(catalogue.adam(), "theta4", [])


def _out_of_plane_first(theta4_deg: float) -> float:
    """The frame FEM's first out-of-plane frequency [Hz] at theta2 = 30 deg."""
    return float(adam_locked_frequencies(math.radians(30.0), math.radians(theta4_deg))[1][0])


def test_beam_field_refuses_inertia_past_the_first_link() -> None:
    """A body past the first elastic link would turn with the condensed tip rotations."""
    text = _adam_text().replace(
        "  - {type: joint, name: joint5,",
        "  - {type: body, name: elbow, mass: 0.0, inertia: [1.0e-3, 1.0e-3, 1.0e-3, 0, 0, 0]}\n"
        "  - {type: joint, name: joint5,")
    with pytest.raises(ArmError,
                       match=r"chain\[5\]: the beam field with massless rods takes no mass past"):
        modelgen.derive(modelgen.arm_from_dict(yaml.safe_load(text)), use_cache=False)
