"""The test-only frame FEM (tests/frame_fem.py) against closed forms, and its ADAM frequencies
against the reference table of the beam field (locked joints, nominal and straight postures,
massless rods and with the rods' mass)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.optimize
from frame_fem import STEEL_DENSITY, FrameModel, Section, adam_locked_frequencies

EI, GJ, LENGTH = 288.1, 224.32, 0.359  # N m^2, N m^2, m (ADAM's link 3)


def _section(density: float = 0.0) -> Section:
    return Section.round_rod(EI, GJ, 0.013, density)


def _cantilever(axis: np.ndarray, n_elements: int = 1, density: float = 0.0,
                offset: float = 0.0) -> tuple[FrameModel, int]:
    """A cantilever along the unit ``axis``, clamped at the origin; ``offset`` [m] of rigid
    proximal part before the elastic rod of length LENGTH. Returns the model and its tip."""
    fem = FrameModel()
    root = fem.node([0.0, 0.0, 0.0])
    fem.clamp(root)
    start = root
    if offset:
        start = fem.node(offset * axis)
        fem.rigid(root, start)
    tip = fem.node((offset + LENGTH) * axis)
    fem.beam(start, tip, _section(density), n_elements)
    return fem, tip


@pytest.mark.parametrize("axis", [(1.0, 0.0, 0.0), (0.0, 0.0, 1.0), (-0.6, 0.48, 0.64)])
def test_cantilever_tip_load_closed_form(axis: tuple[float, float, float]) -> None:
    """delta = F l^3 / (3 EI) and tip slope F l^2 / (2 EI) (turning toward the load), for a
    load across the rod in any direction, with a rigid proximal part."""
    a = np.array(axis)
    fem, tip = _cantilever(a, n_elements=3, offset=0.141)
    across = np.cross(a, [0.3, -0.5, 0.81])
    across /= np.linalg.norm(across)
    F = 10.0
    u = fem.static_displacement({tip: np.concatenate([F * across, np.zeros(3)])})
    translation, rotation = u[6 * tip:6 * tip + 3], u[6 * tip + 3:6 * tip + 6]
    np.testing.assert_allclose(translation, F * LENGTH**3 / (3.0 * EI) * across, atol=1e-12)
    np.testing.assert_allclose(rotation, F * LENGTH**2 / (2.0 * EI) * np.cross(a, across),
                               atol=1e-12)


def test_lever_arm_twists_the_rod() -> None:
    """An L-frame: a cantilever along x and a rigid arm of length a along y at its tip. A load
    F along z at the arm's end deflects it by F l^3 / (3 EI) + F a^2 l / GJ (bending plus
    the twist of the rod under the torque F a); the rigid arm is a constraint, not a spring."""
    fem, tip = _cantilever(np.array([1.0, 0.0, 0.0]), n_elements=2)
    a = 0.25
    end = fem.node([LENGTH, a, 0.0])
    fem.rigid(tip, end)
    F = 5.0
    u = fem.static_displacement({end: np.array([0.0, 0.0, F, 0.0, 0.0, 0.0])})
    expected = F * LENGTH**3 / (3.0 * EI) + F * a * a * LENGTH / GJ
    assert u[6 * end + 2] == pytest.approx(expected, rel=1e-12)
    assert u[6 * end + 3] == pytest.approx(F * a * LENGTH / GJ, rel=1e-12)  # the twist


def test_cantilever_tip_mass_massless_rod_frequency() -> None:
    """A massless rod with a tip mass: one bending frequency per plane, sqrt(3 EI / (m l^3))."""
    fem, tip = _cantilever(np.array([0.0, 1.0, 0.0]), n_elements=4, offset=0.1)
    fem.point_mass(tip, 0.7)
    f, _ = fem.modes()
    expected = math.sqrt(3.0 * EI / (0.7 * LENGTH**3)) / (2.0 * math.pi)
    np.testing.assert_allclose(f[:2], [expected, expected], rtol=1e-10)


def _tip_mass_cantilever_roots(mass_ratio: float, count: int) -> list[float]:
    """Roots beta of 1 + cos b cosh b + r b (cos b sinh b - sin b cosh b) = 0 (a uniform
    Euler-Bernoulli cantilever with a tip point mass r times the rod's mass)."""
    def f(b: float) -> float:
        return (1.0 + math.cos(b) * math.cosh(b)
                + mass_ratio * b * (math.cos(b) * math.sinh(b) - math.sin(b) * math.cosh(b)))

    grid = np.linspace(0.05, 12.0, 2400)
    roots = [scipy.optimize.brentq(f, x0, x1) for x0, x1 in zip(grid[:-1], grid[1:],
                                                                strict=True)
             if f(x0) * f(x1) < 0]
    return roots[:count]


def test_cantilever_tip_and_rod_mass_first_two_bending_frequencies() -> None:
    tip_mass = 0.7
    fem, tip = _cantilever(np.array([1.0, 0.0, 0.0]), n_elements=16, density=STEEL_DENSITY)
    fem.point_mass(tip, tip_mass)
    rho_a = _section(STEEL_DENSITY).rho_A
    betas = _tip_mass_cantilever_roots(tip_mass / (rho_a * LENGTH), 2)
    expected = [b * b * math.sqrt(EI / (rho_a * LENGTH**4)) / (2.0 * math.pi) for b in betas]
    in_plane, out_of_plane = fem.plane_modes(np.array([0.0, 0.0, 1.0]))
    np.testing.assert_allclose(in_plane[:2], expected, rtol=2e-4)
    np.testing.assert_allclose(out_of_plane[:2], expected, rtol=2e-4)


def test_pure_torsion_frequency() -> None:
    """A massless rod with a rotary inertia J at its tip twists at sqrt(GJ / (l J))."""
    fem, tip = _cantilever(np.array([0.0, 0.0, 1.0]), n_elements=3)
    J = 2.0e-3  # kg m^2 about the rod's axis (z)
    fem.point_mass(tip, 0.0, np.diag([1.0e-3, 1.0e-3, J]))
    f, shapes = fem.modes()
    expected = math.sqrt(GJ / (LENGTH * J)) / (2.0 * math.pi)
    twist = [k for k in range(len(f)) if abs(shapes[6 * tip + 5, k]) > 0.99
             * np.abs(shapes[:, k]).max()]
    assert len(twist) == 1
    assert f[twist[0]] == pytest.approx(expected, rel=1e-12)


# ---- the reference table of ADAM's locked-joint frequencies -----------------------------------

REFERENCE = [
    # theta2, theta4 [deg], density, (in-plane 1, out-of-plane 1, in-plane 2, out-of-plane 2)
    (30.0, -30.0, 0.0, (7.93, 7.83, 40.60, 39.33)),
    (10.0, 0.0, 0.0, (7.76, 7.76, 45.05, 45.05)),
    (30.0, -30.0, STEEL_DENSITY, (7.22, 7.13, 34.82, 34.27)),
    (10.0, 0.0, STEEL_DENSITY, (7.06, 7.06, 37.99, 37.99)),
]


@pytest.mark.parametrize("theta2, theta4, density, table", REFERENCE)
def test_adam_reference_table(theta2: float, theta4: float, density: float,
                              table: tuple[float, ...]) -> None:
    n_elements = 8 if density else 1
    in_plane, out_of_plane = adam_locked_frequencies(math.radians(theta2), math.radians(theta4),
                                                     density=density, n_elements=n_elements)
    got = (in_plane[0], out_of_plane[0], in_plane[1], out_of_plane[1])
    assert [round(float(f), 2) for f in got] == list(table)
