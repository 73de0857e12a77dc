"""The beam field with rod mass (``field: beam`` with ``density`` and a section): each elastic
part ``elements`` Euler-Bernoulli elements whose nodes' displacements and rotations are the
link's coordinates. Checked against the test-only frame FEM (ADAM, joints locked, over
postures), the reference table, the closed-form frequencies of a uniform cantilever with a tip
mass (bending) and a tip inertia (torsion), energy conservation and monotone decay with
structural damping, and the SymPy program against CasADi."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
import scipy.integrate
import scipy.linalg
import scipy.optimize
import yaml
from frame_fem import ADAM_LINKS, STEEL_DENSITY, adam_locked_frequencies
from helpers import D5, EI5, GJ5, LE5, M5, free_swing_energy, link5_alone

import modelgen
from modelgen.analysis.modes import deflection_modes
from modelgen.errors import ArmError
from modelgen.model import catalogue
from modelgen.model.fields import arm_with_field

# ADAM's link 5: EI, GJ [N m^2], length, elastic length [m], tip mass [kg], rod diameter [m]
J_TIP = 2.0e-4  # kg m^2: a polar tip inertia for the torsion case
ELEMENTS = 4


def _adam_rods(elements: int = ELEMENTS, arm_wide: bool = True) -> dict:
    """ADAM (arms/adam.yaml) with its steel rods in the beam field, as plain data."""
    data = yaml.safe_load((catalogue.ARMS_DIR / "adam.yaml").read_text())
    if arm_wide:
        data["field"] = "beam"
    diameters = iter(link[5] for link in ADAM_LINKS)
    for element in data["chain"]:
        if element.get("type") == "elastic_link":
            element.update(density=STEEL_DENSITY, diameter=next(diameters), elements=elements)
            if not arm_wide:
                element["field"] = "beam"
    return data


@pytest.fixture(scope="module")
def adam_rods() -> modelgen.Model:
    return modelgen.derive(modelgen.arm_from_dict(_adam_rods()))


def _locked(model: modelgen.Model, theta2: float, theta4: float) -> np.ndarray:
    q = np.zeros(model.n)
    q[1:3] = np.radians([theta2, theta4])
    return deflection_modes(model, q).frequencies_hz[:4]


@pytest.mark.slow
@pytest.mark.parametrize("theta2, theta4", [(30.0, -30.0), (10.0, 0.0), (30.0, -90.0),
                                            (30.0, -120.0), (60.0, -45.0), (0.0, -60.0)])
def test_adam_with_rod_mass_matches_the_frame_fem(adam_rods: modelgen.Model, theta2: float,
                                                  theta4: float) -> None:
    """The four lowest locked-joint frequencies against the FEM with the same elements per
    link and the rods' rotary and polar inertia: within 0.05 % at every posture (the FEM's
    axial compliance, which the rigid-axial nodes leave out, is the difference)."""
    in_plane, out_of_plane = adam_locked_frequencies(
        math.radians(theta2), math.radians(theta4), density=STEEL_DENSITY,
        n_elements=ELEMENTS, rotary_inertia=True)
    fem = np.sort(np.concatenate([in_plane, out_of_plane]))
    np.testing.assert_allclose(_locked(adam_rods, theta2, theta4), fem, rtol=5e-4)


def test_adam_with_rod_mass_reference_table(adam_rods: modelgen.Model) -> None:
    """The nominal posture: 7.13 / 7.22 / 34.3 / 34.8 Hz (out-of-plane 1, in-plane 1,
    out-of-plane 2, in-plane 2) within 1 %; the coordinates keep the description's names for
    the tip nodes; M is symmetric positive definite at random postures."""
    np.testing.assert_allclose(_locked(adam_rods, 30.0, -30.0), [7.13, 7.22, 34.3, 34.8],
                               rtol=1e-2)
    coordinates = adam_rods.coordinates
    assert coordinates[:5] == ("theta1", "theta2", "theta4", "dy3", "dz3")
    assert len(coordinates) == 3 + 2 * 5 * ELEMENTS
    assert {"link3_uy1", "link3_rz4", "dy5", "link5_rx4"} <= set(coordinates)
    rng = np.random.default_rng(11)
    for _ in range(3):
        q = np.concatenate([rng.uniform(-math.pi, math.pi, 3),
                            rng.normal(0.0, 2e-3, adam_rods.n - 3)])
        M = adam_rods.mass_matrix(q)
        np.testing.assert_allclose(M, M.T, rtol=0, atol=1e-14)
        assert np.linalg.eigvalsh(M).min() > 0.0


# ---- one uniform cantilever: closed forms ----------------------------------------------------


def _single_link(elements: int, **extra: Any) -> modelgen.Arm:
    """ADAM's link 5 alone as a steel rod in ``elements`` beam elements, clamped at its root
    (a locked joint), a massless hand after its tip on a wrist joint."""
    return link5_alone(field="beam", density=STEEL_DENSITY, diameter=D5, elements=elements,
                       **extra)


@pytest.fixture(scope="module")
def rod_alone() -> modelgen.Model:
    """The single rod with its tip mass and 2 % damping of its own first mode."""
    return modelgen.derive(_single_link(ELEMENTS, damping_ratio=0.02))


@pytest.fixture(scope="module")
def rod_twisting() -> modelgen.Model:
    """The single rod with a thin disk at its tip: polar inertia J_TIP, J_TIP / 2 about the
    bending axes (a tip inertia must be one a body can have)."""
    return modelgen.derive(_single_link(ELEMENTS, tip_inertia=[J_TIP, J_TIP / 2, J_TIP / 2]))


def _subsystem(model: modelgen.Model, dofs: tuple[str, ...]) -> np.ndarray:
    """Frequencies [Hz] of the link's coordinates of the kinds ``dofs`` (e.g. in-plane:
    ``uy``, ``rz``) at q = 0, after checking that they decouple exactly from the others."""
    link = model.arm.elastic_links[0]
    names = [n for n, (_, dof) in zip(link.deflections, link.beam_dofs(), strict=True)
             if dof in dofs]
    idx = [model.coordinates.index(n) for n in names]
    rest = [i for i in range(model.n) if i not in idx]
    M, K = model.mass_matrix(np.zeros(model.n)), model.stiffness_matrix(np.zeros(model.n))
    assert np.abs(M[np.ix_(idx, rest)]).max() < 1e-12
    assert np.abs(K[np.ix_(idx, rest)]).max() < 1e-9
    w2 = scipy.linalg.eigh(K[np.ix_(idx, idx)], M[np.ix_(idx, idx)], eigvals_only=True)
    return np.sqrt(w2) / (2.0 * math.pi)


def _roots(f: Any, count: int, upper: float) -> list[float]:
    """The first ``count`` roots of ``f`` on (0, upper), bracketed on a fine grid."""
    grid = np.linspace(1e-3, upper, 4000)
    values = [f(x) for x in grid]
    roots = [scipy.optimize.brentq(f, a, b) for a, b, fa, fb
             in zip(grid[:-1], grid[1:], values[:-1], values[1:], strict=True)
             if fa * fb < 0 and abs(fa) < 1e3 and abs(fb) < 1e3]
    assert len(roots) >= count
    return roots[:count]


def test_cantilever_with_tip_mass_first_two_bending_frequencies(rod_alone: modelgen.Model
                                                                ) -> None:
    """The rod with its tip mass against the continuous Euler-Bernoulli beam:
    1 + cos(bL) cosh(bL) + (m_tip / m_rod) bL (cos(bL) sinh(bL) - sin(bL) cosh(bL)) = 0,
    omega = (bL)^2 sqrt(EI / (rho A L^4)); the first two within 0.5 % in both planes."""
    area = math.pi * D5**2 / 4.0
    m_rod = STEEL_DENSITY * area * LE5
    ratio = M5 / m_rod

    def f(b: float) -> float:
        return (1.0 + math.cos(b) * math.cosh(b)
                + ratio * b * (math.cos(b) * math.sinh(b) - math.sin(b) * math.cosh(b)))

    scale = math.sqrt(EI5 / (STEEL_DENSITY * area * LE5**4)) / (2.0 * math.pi)
    exact = np.array([b * b * scale for b in _roots(f, 2, 8.0)])
    for plane in (("uy", "rz"), ("uz", "ry")):
        np.testing.assert_allclose(_subsystem(rod_alone, plane)[:2], exact, rtol=5e-3)


def test_pure_torsion_with_tip_inertia(rod_twisting: modelgen.Model) -> None:
    """The twist of a shaft of polar inertia I_r = rho J_p l carrying a tip inertia J:
    b tan b = I_r / J, omega = (b / l) sqrt(GJ / (rho J_p)); within 0.5 %, and within
    I_r / (3 J) of the massless shaft's sqrt(GJ / (l J))."""
    rho_jp = STEEL_DENSITY * math.pi * D5**4 / 32.0
    inertia_ratio = rho_jp * LE5 / J_TIP
    (b,) = _roots(lambda x: x * math.tan(x) - inertia_ratio, 1, 1.5)
    exact = b / LE5 * math.sqrt(GJ5 / rho_jp) / (2.0 * math.pi)
    f = _subsystem(rod_twisting, ("rx",))[0]
    assert f == pytest.approx(exact, rel=5e-3)
    massless = math.sqrt(GJ5 / (LE5 * J_TIP)) / (2.0 * math.pi)
    assert f / massless == pytest.approx(1.0, abs=inertia_ratio / 3.0)
    assert f == pytest.approx(math.sqrt(GJ5 / (LE5 * (J_TIP + rho_jp * LE5 / 3.0)))
                              / (2.0 * math.pi), rel=1e-3)


def test_damping_ratio_of_the_first_mode(rod_alone: modelgen.Model) -> None:
    """damping_ratio is that of the link's own first mode: D = beta K with beta = 2 zeta /
    omega_1, the modes report zeta for the first mode and zeta omega_k / omega_1 above."""
    q = np.zeros(rod_alone.n)
    modes = deflection_modes(rod_alone, q)
    omega = 2.0 * math.pi * modes.frequencies_hz
    beta = 2.0 * 0.02 / omega[0]
    np.testing.assert_allclose(rod_alone.damping_matrix(q), beta * rod_alone.stiffness_matrix(q),
                               rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(modes.damping_ratios[:4], beta * omega[:4] / 2.0, rtol=1e-8)
    assert modes.damping_ratios[0] == pytest.approx(0.02, rel=1e-9)


# ---- a small arm swinging: energy, damping, the symbolic program ----------------------------


def _small_arm(**extra: Any) -> modelgen.Arm:
    """A shoulder joint, a steel rod in 2 elements with a tip inertia, an elbow joint and an
    off-axis body: gravity bends, twists and swings it."""
    return modelgen.arm_from_dict({
        "name": "swing", "gravity": [0.0, -9.81, 0.0], "field": "beam",
        "chain": [
            {"type": "joint", "name": "shoulder", "axis": [0, 0, 1], "drive_inertia": 0.02},
            {"type": "elastic_link", "name": "rod", "length": 0.4, "elastic_length": 0.3,
             "EI": 100.8, "GJ": 78.54, "tip_mass": 0.3, "tip_inertia": [2e-4, 1e-4, 1e-4],
             "density": STEEL_DENSITY, "diameter": 0.010, "elements": 2, **extra},
            {"type": "joint", "name": "elbow", "axis": [0, 1, 0], "drive_inertia": 0.01},
            {"type": "body", "name": "hand", "mass": 0.4, "com": [0.1, 0.0, 0.05],
             "inertia": [1e-3, 2e-3, 2e-3, 0, 0, 0]}],
        "end_effector": {"point": [0.15, 0.0, 0.0]}})


@pytest.mark.slow
@pytest.mark.parametrize("zeta", [0.0, 0.01])
def test_free_swing_energy(zeta: float) -> None:
    """Released from a deflected, turned posture under gravity: the total energy is conserved
    without damping (to the integrator's tolerance) and decays monotonically with it."""
    model = modelgen.derive(_small_arm(**({"damping_ratio": zeta} if zeta else {})))
    rng = np.random.default_rng(5)
    q0 = np.concatenate([[0.3, -0.5], rng.normal(0.0, 1e-3, model.n - 2)])
    # 30 ms: the 2-element rod's highest mode (about 6 kHz) bounds the explicit steps
    _, energy, scale = free_swing_energy(model, q0, 0.03, 121, rtol=1e-9)
    if not zeta:
        assert np.ptp(energy) < 1e-7 * scale
        return
    assert np.all(np.diff(energy) < 1e-9 * scale)
    assert energy[0] - energy[-1] > 1e-6 * scale


@pytest.mark.slow
def test_small_arm_symbolic_program_agrees_with_casadi() -> None:
    """The SymPy program (the cache's and the emitters' source) and the CasADi functions of
    the beam field with rod mass, a tip body and damping are the same M, h, K and D."""
    model = modelgen.derive(_small_arm(rayleigh_beta=1e-4), use_cache=False)
    rng = np.random.default_rng(2)
    q = np.concatenate([[0.4, -0.7], rng.normal(0.0, 2e-3, model.n - 2)])
    qd = rng.normal(0.0, 0.5, model.n)
    for key in ("mass_matrix", "bias_vector", "stiffness_matrix", "damping_matrix"):
        symbolic = np.asarray(model.symbolic.lambdify(key)(q, qd), dtype=float)
        numeric = (model.bias_vector(q, qd) if key == "bias_vector"
                   else getattr(model, key)(q))
        np.testing.assert_allclose(symbolic.reshape(-1), np.asarray(numeric).reshape(-1),
                                   rtol=1e-10, atol=1e-10)


# ---- the description ---------------------------------------------------------------------------


def test_field_key_arm_wide_and_per_link() -> None:
    """The arm-wide ``field:`` is every link's default; a link's own ``field`` overrides it;
    node coordinates come with rod mass in the beam field only."""
    arm = modelgen.arm_from_dict(_adam_rods(elements=2))
    assert [link.field for link in arm.elastic_links] == ["beam", "beam"]
    assert [link.elements for link in arm.elastic_links] == [2, 2]
    per_link = modelgen.arm_from_dict(_adam_rods(elements=2, arm_wide=False))
    assert per_link.fingerprint() == arm.fingerprint()
    data = _adam_rods(elements=2)
    data["chain"][3]["field"] = "cantilever"
    del data["chain"][3]["elements"]
    mixed = modelgen.arm_from_dict(data)
    assert mixed.elastic_links[0].deflections == ("dy3", "dz3")
    assert mixed.elastic_links[1].deflections[:2] == ("dy5", "dz5")
    assert len(mixed.elastic_links[1].deflections) == 10
    assert mixed.elastic_links[1].coordinate_units[:5] == ("m", "m", "m", "m", "rad")
    data = _adam_rods(elements=3)
    data["chain"][6].update(twist=True, deflections=["dy5", "dz5", "tw5"])
    twisted = modelgen.arm_from_dict(data).elastic_links[1]
    assert twisted.deflections[:3] == ("dy5", "dz5", "tw5")
    assert twisted.beam_dofs()[:3] == ((3, "uy"), (3, "uz"), (3, "rx"))
    assert len(twisted.deflections) == 15 and "link5_rx3" not in twisted.deflections


def test_arm_with_field_renames_the_node_coordinates() -> None:
    """Putting a description with rod mass in the beam field gives it node coordinates (the
    default 4 elements per link) and the controller section is read for them; back in the
    cantilever field it is the description again."""
    data = _adam_rods()
    data.pop("field")
    for element in data["chain"]:
        element.pop("elements", None)
    cantilever = modelgen.arm_from_dict(data)
    beam = arm_with_field(cantilever, "beam")
    assert beam.deflection_names == modelgen.arm_from_dict(_adam_rods()).deflection_names
    assert beam.controller is not None and beam.controller.deflections == beam.deflection_names
    assert arm_with_field(beam, "cantilever").fingerprint() == cantilever.fingerprint()


@pytest.mark.parametrize("change, field, message", [
    ({"elements": 0}, "chain[3].elements", "must be an integer >= 1 and <= 16"),
    ({"elements": 17}, "chain[3].elements", "must be an integer >= 1 and <= 16"),
    ({"elements": 2.0}, "chain[3].elements", "must be an integer"),
    ({"field": "cantilever"}, "chain[3].elements", "the cantilever field has no elements"),
    ({"density": None, "diameter": None}, "chain[3].elements",
     "a massless rod in the beam field is one exact element"),
    ({"density": None, "diameter": None, "elements": None, "mass_per_length": 0.9},
     "chain[3].mass_per_length", "needs the section's polar inertia"),
    ({"bending": ["y"], "deflections": ["dy3"]}, "chain[3].bending",
     "bends in both directions"),
    ({"GJ": None}, "chain[3].GJ", "its torsional rigidity"),
    ({"slope_coupling": False}, "chain[3].slope_coupling", "leave it true"),
    ({"name": "l" * 60}, "chain[3].name", "may have at most 57 characters"),
])
def test_bad_beam_keys_are_named(change: dict, field: str, message: str) -> None:
    data = _adam_rods()
    for key, value in change.items():
        if value is None:
            data["chain"][3].pop(key, None)
        else:
            data["chain"][3][key] = value
    with pytest.raises(ArmError, match=message) as err:
        modelgen.arm_from_dict(data)
    assert err.value.field == field


def test_generated_names_cannot_collide() -> None:
    """A user name equal to a generated node coordinate name is refused, naming both."""
    data = _adam_rods()
    data["chain"][6]["deflections"] = ["link3_uy1", "dz5"]
    with pytest.raises(ArmError, match=r"duplicate name 'link3_uy1' \(already used at "
                                       r"chain\[3\]\.elements \(a generated"):
        modelgen.arm_from_dict(data)
    data = _adam_rods()
    data["chain"][0]["name"] = "link3_rz2"
    with pytest.raises(ArmError, match="the name 'link3_rz2' is taken: chain\\[3\\]") as err:
        modelgen.arm_from_dict(data)
    assert err.value.field == "chain[0].name"
    with pytest.raises(ArmError, match="field: must be one of cantilever, beam"):
        modelgen.arm_from_dict({**_adam_rods(), "field": "shell"})


def test_massless_beam_links_need_every_link_massless() -> None:
    """The condensed (massless) beam field couples the links' tip rotations over the chain: a
    beam link with rod mass beside it is refused, naming the massless one."""
    data = _adam_rods()
    for key in ("density", "diameter", "elements"):
        data["chain"][3].pop(key)
    with pytest.raises(ArmError, match="every elastic link of the arm in the beam field with "
                                       "a massless rod") as err:
        modelgen.derive(modelgen.arm_from_dict(data), use_cache=False)
    assert err.value.field == "chain[3]"


# ---- the rod's energies against a direct integration ---------------------------------------


def _spun_rod() -> modelgen.Arm:
    """One steel rod in 2 beam elements on a joint about a skew axis, a tip mass."""
    return modelgen.arm_from_dict({
        "name": "spun_rod", "gravity": [0.0, -3.0, -9.0],
        "chain": [
            {"type": "joint", "name": "q1", "axis": [0.3, 0.5, 0.81], "drive_inertia": 0.01},
            {"type": "elastic_link", "name": "rod", "length": 0.5, "elastic_length": 0.4,
             "EI": 100.8, "GJ": 78.54, "tip_mass": 0.2, "field": "beam",
             "density": STEEL_DENSITY, "diameter": 0.012, "elements": 2}],
        "end_effector": {"point": [0.0, 0.0, 0.0]}})


def _rod_energies(arm: modelgen.Arm, q: np.ndarray, qd: np.ndarray, turn_sections: bool = True
                  ) -> tuple[float, float]:
    """Kinetic and gravity energy [J] of :func:`_spun_rod` integrated along the rod here (32
    Gauss points per element on the Hermite interpolation of the nodes), each section a rigid
    body turned by its small rotation vector (Rodrigues; or its inertia kept along the root's
    axes, ``turn_sections=False``), with the tip mass and drive."""
    joint, link = arm.joints[0], arm.elastic_links[0]
    axis = np.asarray(joint.axis) / np.linalg.norm(joint.axis)
    K = np.cross(np.eye(3), axis)
    R = np.eye(3) + math.sin(q[0]) * K + (1.0 - math.cos(q[0])) * K @ K
    omega = qd[0] * axis  # in the joint's (= the rod root's) frame, which turns by R
    node = {dof: (q[1 + k], qd[1 + k]) for k, dof in enumerate(link.beam_dofs())}

    def value(n: int, dof: str) -> tuple[float, float]:
        return node.get((n, dof), (0.0, 0.0))

    def interpolate(a: int, shape: list, w_dof: str, t_dof: str, sign: float
                    ) -> tuple[float, float]:
        """Value and rate on element ``a`` of the Hermite ``shape`` over (w, sign t)."""
        parts = [value(a, w_dof), value(a, t_dof), value(a + 1, w_dof), value(a + 1, t_dof)]
        signs = [1.0, sign, 1.0, sign]
        return (sum(s * c * p[0] for s, c, p in zip(signs, shape, parts, strict=True)),
                sum(s * c * p[1] for s, c, p in zip(signs, shape, parts, strict=True)))

    mu = STEEL_DENSITY * math.pi * 0.012**2 / 4.0
    j_bend = mu * 0.012**2 / 16.0  # per length: about y and z; twice that about x
    h = link.elastic_length / link.elements
    t, w = np.polynomial.legendre.leggauss(32)
    kinetic = 0.5 * joint.drive_inertia * qd[0] ** 2
    gravity = 0.0
    gvec = np.asarray(arm.gravity)
    for a in range(link.elements):
        for ti, wi in zip(t, w, strict=True):
            xi = 0.5 * (ti + 1.0)
            N = [1 - 3 * xi**2 + 2 * xi**3, h * (xi - 2 * xi**2 + xi**3),
                 3 * xi**2 - 2 * xi**3, h * (xi**3 - xi**2)]
            dN = [(6 * xi**2 - 6 * xi) / h, 1 - 4 * xi + 3 * xi**2, (6 * xi - 6 * xi**2) / h,
                  3 * xi**2 - 2 * xi]

            uy, uy_dot = interpolate(a, N, "uy", "rz", 1.0)
            uz, uz_dot = interpolate(a, N, "uz", "ry", -1.0)
            rz, rz_dot = interpolate(a, dN, "uy", "rz", 1.0)
            slope_z, slope_z_dot = interpolate(a, dN, "uz", "ry", -1.0)
            rx0, rx0_dot = value(a, "rx")
            rx1, rx1_dot = value(a + 1, "rx")
            theta = np.array([(1 - xi) * rx0 + xi * rx1, -slope_z, rz])
            theta_dot = np.array([(1 - xi) * rx0_dot + xi * rx1_dot, -slope_z_dot, rz_dot])
            x = link.length - link.elastic_length + h * (a + xi)
            rho = np.array([x, uy, uz])
            velocity = np.cross(omega, rho) + np.array([0.0, uy_dot, uz_dot])
            angle = np.linalg.norm(theta)
            S = np.cross(np.eye(3), theta / angle) if angle else np.zeros((3, 3))
            turn = np.eye(3) + math.sin(angle) * S + (1 - math.cos(angle)) * S @ S
            inertia = np.diag([2 * j_bend, j_bend, j_bend])
            if turn_sections:
                inertia = turn @ inertia @ turn.T
            spin = omega + theta_dot
            weight = 0.5 * wi * h
            kinetic += 0.5 * weight * (mu * velocity @ velocity + spin @ inertia @ spin)
            gravity -= weight * mu * gvec @ (R @ rho)
    tip = np.array([link.length, value(link.elements, "uy")[0], value(link.elements, "uz")[0]])
    tip_rate = np.array([0.0, value(link.elements, "uy")[1], value(link.elements, "uz")[1]])
    tip_velocity = np.cross(omega, tip) + tip_rate
    kinetic += 0.5 * link.tip_mass * tip_velocity @ tip_velocity
    gravity -= link.tip_mass * gvec @ (R @ tip)
    return kinetic, gravity


def test_rod_energies_against_a_direct_integration() -> None:
    """The kinetic energy 1/2 qd^T M(q) qd and the gravity energy of a deflected, spinning,
    vibrating rod against the integral along it. The translation of the rod's mass is exact;
    the sections' rotary inertia follows their turn to first order where it meets the turn
    of the root (a difference of order 1e-7 here), and not where it meets their own rates
    (exact for a root at rest, with the sections' inertia along the root's axes)."""
    arm = _spun_rod()
    model = modelgen.derive(arm, use_cache=False)
    rng = np.random.default_rng(4)
    for _ in range(4):
        q = np.concatenate([[rng.uniform(-math.pi, math.pi)], rng.normal(0.0, 0.01, model.n - 1)])
        qd = np.concatenate([[rng.uniform(2.0, 5.0)], rng.normal(0.0, 0.05, model.n - 1)])
        kinetic, gravity = _rod_energies(arm, q, qd)
        assert model.kinetic_energy(q, qd) == pytest.approx(kinetic, rel=1e-6)
        strain = 0.5 * q @ model.stiffness_matrix(q) @ q
        assert model.potential_energy(q) - strain == pytest.approx(gravity, rel=1e-12, abs=1e-15)
        qd[0] = 0.0
        kinetic, _ = _rod_energies(arm, q, qd, turn_sections=False)
        assert model.kinetic_energy(q, qd) == pytest.approx(kinetic, rel=1e-12)
