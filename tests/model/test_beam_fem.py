"""modelgen's elastic links (the paper's lumped cantilever field) against the test-only frame
FEM and closed forms: where they must agree (the last link under a massless hand, a twist with
tip inertia, a rod's own mass on a single link) and, measured as numbers, where the lumped field
is known to be wrong (ADAM's link 3 carries link 5's lever arm: a moment and a torque at the
elbow that the zero-tip-moment cantilever leaves out)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
import scipy.linalg
import scipy.optimize
import yaml
from frame_fem import (
    STEEL_DENSITY,
    FrameModel,
    Section,
    adam_frame,
    adam_locked_frequencies,
)
from helpers import D5, EI5, GJ5, L5, LE5, M5, link5_alone

import modelgen
from modelgen.analysis.modes import deflection_modes
from modelgen.model import catalogue


def _single_link(**extra: Any) -> modelgen.Arm:
    """Link 5 alone, clamped (a locked joint) at its root, a massless hand after its tip."""
    return link5_alone(**extra)


def _fem_link5(n_elements: int, density: float = 0.0, tip_inertia: Any = None
               ) -> tuple[FrameModel, int]:
    """The FEM of :func:`_single_link`: along x, clamped at the origin, rigid proximal part."""
    fem = FrameModel()
    root = fem.node([0.0, 0.0, 0.0])
    fem.clamp(root)
    start = fem.node([L5 - LE5, 0.0, 0.0])
    fem.rigid(root, start)
    tip = fem.node([L5, 0.0, 0.0])
    fem.beam(start, tip, Section.round_rod(EI5, GJ5, D5, density), n_elements)
    fem.point_mass(tip, M5, tip_inertia)
    hand = fem.node([L5 + 0.125, 0.0, 0.0])
    fem.rigid(tip, hand)
    return fem, tip


def _locked(model: modelgen.Model, q: Any = None) -> np.ndarray:
    return deflection_modes(model, np.zeros(model.n) if q is None else q).frequencies_hz


def test_last_link_under_a_massless_hand_is_exact() -> None:
    """The paper's link is the exact condensation of a massless beam onto its tip deflection
    under zero tip moment: the last link under a massless hand."""
    model = modelgen.derive(_single_link())
    fem_f, _ = _fem_link5(3)[0].modes()
    np.testing.assert_allclose(_locked(model), fem_f[:2], rtol=1e-10)


def _planes(model: modelgen.Model, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """ADAM's in-plane (dy3, dy5) and out-of-plane (dz3, dz5) locked frequencies [Hz]; at
    theta1 = 0 the two planes decouple exactly (checked)."""
    M, K = model.mass_matrix(q), model.stiffness_matrix(q)
    idx = [[model.coordinates.index(n) for n in names]
           for names in (("dy3", "dy5"), ("dz3", "dz5"))]
    assert np.abs(M[np.ix_(idx[0], idx[1])]).max() < 1e-12
    out = []
    for i in idx:
        w2 = scipy.linalg.eigh(K[np.ix_(i, i)], M[np.ix_(i, i)], eigvals_only=True)
        out.append(np.sqrt(w2) / (2.0 * math.pi))
    return out[0], out[1]


# The lumped (cantilever) field's excess over the exact frame, measured: f_modelgen / f_FEM - 1
# for (in-plane 1, out-of-plane 1, in-plane 2, out-of-plane 2). Out of plane the error grows
# with the elbow angle (link 3's torsion under link 5's lever arm is missing).
CANTILEVER_EXCESS = {
    (30.0, -30.0): (0.0476, 0.1039, 0.1235, 0.2097),
    (10.0, 0.0): (0.0462, 0.0462, 0.1249, 0.1249),
    (30.0, -90.0): (0.0627, 0.5502, 0.1076, 0.1132),
}
CANTILEVER_EXCESS_ROD = {  # with the rods' mass
    (30.0, -30.0): (0.0471, 0.1034, 0.0985, 0.1537),
}


def _excess(model: modelgen.Model, posture: tuple[float, float], density: float
            ) -> np.ndarray:
    q = np.zeros(model.n)
    q[1:3] = np.radians(posture)
    mg_in, mg_out = _planes(model, q)
    fe_in, fe_out = adam_locked_frequencies(*np.radians(posture), density=density,
                                            n_elements=8 if density else 1)
    # the in-plane order of the lumped model's second pair flips at large elbow angles
    mg = np.array([mg_in[0], mg_out[0], mg_in[1], mg_out[1]])
    fe = np.array([fe_in[0], fe_out[0], fe_in[1], fe_out[1]])
    return mg / fe - 1.0


@pytest.mark.parametrize("posture", list(CANTILEVER_EXCESS))
def test_cantilever_field_known_error(adam_model: modelgen.Model,
                                      posture: tuple[float, float]) -> None:
    """Not a pass of the right physics: the measured error of the paper's lumped field, which
    this test pins so that a change to it is seen (a beam field would bring it to ~0)."""
    np.testing.assert_allclose(_excess(adam_model, posture, 0.0), CANTILEVER_EXCESS[posture],
                               atol=1e-4)


@pytest.mark.parametrize("posture", [(30.0, -30.0), (10.0, 0.0), (30.0, -90.0),
                                     (30.0, -120.0), (60.0, -45.0), (0.0, -60.0)])
def test_exact_stiffness_in_the_station_coordinates(adam_model: modelgen.Model,
                                                    posture: tuple[float, float]) -> None:
    """What a beam field must build: with the model's own coordinates and mass matrix (the
    station deflections dy3, dz3, dy5, dz5 and the walk's kinematics), the posture-dependent
    stiffness K(theta) = T^T K_t T, where K_t is the frame's stiffness over the tip
    translations (every rotation condensed: it carries no inertia) and T the tips' motion per
    deflection, gives the exact frame's frequencies (to the 0.02 % of its axial compliance,
    which the station coordinates leave out)."""
    q = np.zeros(adam_model.n)
    q[1:3] = np.radians(posture)
    nj, h = adam_model.n_joints, 1e-7
    T = np.zeros((6, adam_model.n - nj))
    for k in range(adam_model.n - nj):
        dq = np.zeros(adam_model.n)
        dq[nj + k] = h
        plus, minus = adam_model.station_positions(q + dq), adam_model.station_positions(q - dq)
        T[:, k] = np.concatenate([(plus[s] - minus[s]) / (2.0 * h) for s in ("link3", "link5")])
    fem = adam_frame(*np.radians(posture))
    K_t = fem.translation_stiffness([fem.labels["tip1"], fem.labels["tip2"]])
    M22 = adam_model.mass_matrix(q)[nj:, nj:]
    w2 = scipy.linalg.eigh(T.T @ K_t @ T, M22, eigvals_only=True)
    fem_f = np.sort(fem.modes()[0])[:4]
    np.testing.assert_allclose(np.sqrt(w2) / (2.0 * math.pi), fem_f, rtol=2e-4)


# ---- torsion -----------------------------------------------------------------------------------


def test_twist_with_tip_inertia_is_pure_torsion() -> None:
    """A twist coordinate with a polar tip inertia J: sqrt(GJ / (l_e J)), as the FEM; the
    tip's rotary inertia about z also enters the in-plane bending through the tip slope
    3 / (2 l_e): omega^2 = (3 EI / l_e^3) / (m + (3 / (2 l_e))^2 I_z)."""
    J, Iy, Iz = 2.0e-3, 1.0e-3, 1.5e-3
    model = modelgen.derive(_single_link(twist=True, tip_inertia=[J, Iy, Iz]))
    modes = deflection_modes(model, np.zeros(model.n))
    twist = int(np.argmax(np.abs(modes.shapes["tw_link5"])))
    fem, tip = _fem_link5(2, tip_inertia=np.diag([J, Iy, Iz]))
    fem_f, shapes = fem.modes()
    fem_twist = fem_f[int(np.argmax(np.abs(shapes[6 * tip + 3])))]
    assert fem_twist == pytest.approx(math.sqrt(GJ5 / (LE5 * J)) / (2.0 * math.pi), rel=1e-10)
    assert modes.frequencies_hz[twist] == pytest.approx(fem_twist, rel=1e-10)
    k, c = 3.0 * EI5 / LE5**3, 1.5 / LE5
    expected = {math.sqrt(k / (M5 + c * c * inertia)) / (2.0 * math.pi) for inertia in (Iy, Iz)}
    bending = sorted(np.delete(modes.frequencies_hz, twist))
    np.testing.assert_allclose(bending, sorted(expected), rtol=1e-10)


# ---- rod mass ----------------------------------------------------------------------------------


def _tip_mass_cantilever_first(mass_ratio: float) -> float:
    """The first root beta of 1 + cos b cosh b + r b (cos b sinh b - sin b cosh b) = 0."""
    def f(b: float) -> float:
        return (1.0 + math.cos(b) * math.cosh(b)
                + mass_ratio * b * (math.cos(b) * math.sinh(b) - math.sin(b) * math.cosh(b)))

    return scipy.optimize.brentq(f, 0.1, 3.0)


@pytest.mark.slow
def test_rod_mass_single_link() -> None:
    """Link 5 as a steel rod (density, diameter): the rod's mass enters M exactly for the
    link's shape N = (3 xi^2 - xi^3) / 2, so the locked frequency is the Rayleigh quotient
    (3 EI / l_e^3) / (m_tip + 33/140 m_rod + rho I (6/5) / l_e); within 0.5 % of the
    continuous beam's first frequency (and of the FEM)."""
    model = modelgen.derive(_single_link(density=STEEL_DENSITY, diameter=D5))
    area, second = math.pi * D5**2 / 4.0, math.pi * D5**4 / 64.0
    m_rod = STEEL_DENSITY * area * LE5
    assert m_rod == pytest.approx(0.243, abs=5e-4)
    m_eff = M5 + 33.0 / 140.0 * m_rod + STEEL_DENSITY * second * 1.2 / LE5
    rayleigh = math.sqrt(3.0 * EI5 / LE5**3 / m_eff) / (2.0 * math.pi)
    f = _locked(model)
    np.testing.assert_allclose(f, [rayleigh, rayleigh], rtol=1e-10)
    beta = _tip_mass_cantilever_first(M5 / m_rod)
    exact = beta**2 * math.sqrt(EI5 / (STEEL_DENSITY * area * LE5**4)) / (2.0 * math.pi)
    fem_f, _ = _fem_link5(16, STEEL_DENSITY)[0].modes()
    assert fem_f[0] == pytest.approx(exact, rel=1e-4)
    assert 0.0 < f[0] / exact - 1.0 < 0.005


def test_rod_polar_inertia_gives_the_twist_inertia() -> None:
    """A twist under a massless hand moves only the rod's polar inertia, turned linearly
    along the rod (xi tw): omega^2 = (GJ / l_e) / (rho J_p l_e / 3)."""
    model = modelgen.derive(_single_link(twist=True, density=STEEL_DENSITY, diameter=D5))
    modes = deflection_modes(model, np.zeros(model.n))
    twist = int(np.argmax(np.abs(modes.shapes["tw_link5"])))
    rho_jp = STEEL_DENSITY * math.pi * D5**4 / 32.0
    expected = math.sqrt(GJ5 / LE5 / (rho_jp * LE5 / 3.0)) / (2.0 * math.pi)
    assert modes.frequencies_hz[twist] == pytest.approx(expected, rel=1e-10)


def _adam_with_rods() -> modelgen.Arm:
    text = (catalogue.ARMS_DIR / "adam.yaml").read_text()
    for defl, diameter in (("[dy3, dz3]", 0.013), ("[dy5, dz5]", 0.010)):
        assert text.count(f"deflections: {defl}") == 1
        text = text.replace(f"deflections: {defl}", f"density: {STEEL_DENSITY}\n    "
                            f"diameter: {diameter}\n    deflections: {defl}")
    return modelgen.arm_from_dict(yaml.safe_load(text))


@pytest.fixture(scope="module")
def adam_rods() -> modelgen.Model:
    return modelgen.derive(_adam_with_rods())


@pytest.mark.slow
def test_adam_rod_mass(adam_rods: modelgen.Model) -> None:
    """The rods' masses (0.374 and 0.243 kg) and the lumped field's measured excess over the
    frame FEM with the rods' mass (the same defect as without it); M stays SPD."""
    masses = [link.rod_mass for link in adam_rods.arm.elastic_links]
    np.testing.assert_allclose(masses, [0.374, 0.243], atol=5e-4)
    for posture, excess in CANTILEVER_EXCESS_ROD.items():
        np.testing.assert_allclose(_excess(adam_rods, posture, STEEL_DENSITY), excess,
                                   atol=1e-4)
    rng = np.random.default_rng(3)
    for _ in range(3):
        q = np.concatenate([rng.uniform(-math.pi, math.pi, 3), rng.normal(0.0, 5e-3, 4)])
        assert np.linalg.eigvalsh(adam_rods.mass_matrix(q)).min() > 0.0


def test_adam_rod_mass_station_positions_unchanged(adam_rods: modelgen.Model,
                                                   adam_model: modelgen.Model) -> None:
    """The rod's quadrature stations are not named stations: the station positions are the
    tips', as without rod mass, and the end effector is where it was."""
    q = np.array([0.1, 0.5, -0.4, 1e-3, -2e-3, 3e-3, 1e-3])
    assert adam_rods.station_names == adam_model.station_names
    for name, p in adam_model.station_positions(q).items():
        np.testing.assert_allclose(adam_rods.station_positions(q)[name], p, atol=1e-15)
    np.testing.assert_allclose(adam_rods.end_effector_position(q),
                               adam_model.end_effector_position(q), atol=1e-15)


def test_rod_mass_symbolic_program_agrees_with_casadi() -> None:
    """The SymPy program (the cache's and the emitters' source) and the CasADi functions of a
    link with rod mass, rotary inertia and a twist are the same M, D and K."""
    model = modelgen.derive(_single_link(twist=True, density=STEEL_DENSITY, diameter=D5,
                                         tip_inertia=[1e-4, 2e-4, 3e-4], damping_ratio=0.02),
                            use_cache=False)
    q = np.array([0.4, 2e-3, -1e-3, 0.02])
    qd = np.zeros(model.n)
    for key in ("mass_matrix", "stiffness_matrix", "damping_matrix"):
        symbolic = np.asarray(model.symbolic.lambdify(key)(q, qd), dtype=float)
        np.testing.assert_allclose(symbolic, getattr(model, key)(q), rtol=1e-12, atol=1e-15)
