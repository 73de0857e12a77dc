"""A deep serial chain (a yaw joint, then six pitch joints each with an elastic link bending in
both planes: 19 coordinates, the smallest of the derivation benchmark's deep chains): M, h, g
and the strain force against an independent NumPy model of the same chain (its own forward
kinematics, station Jacobians by complex-step differentiation, h = Mdot qd - dT/dq by central
differences of that M)."""

from __future__ import annotations

import numpy as np
import pytest

import modelgen

LINKS = 6
LENGTH, ELASTIC_LENGTH, EI, TIP_MASS, DRIVE = 0.4, 0.3, 200.0, 0.5, 0.05
GRAVITY = np.array([0.0, 0.0, -9.81])


def deep_chain(n: int) -> modelgen.Arm:
    chain: list[dict] = [{"type": "joint", "name": "yaw", "axis": [0, 0, 1],
                          "drive_inertia": DRIVE}]
    for k in range(1, n + 1):
        chain.append({"type": "joint", "name": f"p{k}", "axis": [0, 1, 0],
                      "drive_inertia": DRIVE})
        chain.append({"type": "elastic_link", "name": f"l{k}", "length": LENGTH,
                      "elastic_length": ELASTIC_LENGTH, "EI": EI, "tip_mass": TIP_MASS,
                      "deflections": [f"dy{k}", f"dz{k}"]})
    return modelgen.arm_from_dict({"name": f"deep{n}", "gravity": list(GRAVITY),
                                   "chain": chain, "end_effector": {"point": [0, 0, 0]}})


def _rotation(axis: str, angle, sign: float = 1.0) -> np.ndarray:
    """The rotation by ``sign * angle`` about x, y or z (complex angles allowed)."""
    c, s = np.cos(angle), sign * np.sin(angle)
    one, zero = np.ones_like(c), np.zeros_like(c)
    if axis == "y":
        return np.array([[c, zero, s], [zero, one, zero], [-s, zero, c]])
    return np.array([[c, -s, zero], [s, c, zero], [zero, zero, one]])


def tips(q: np.ndarray, n: int = LINKS) -> np.ndarray:
    """The tip positions (n, 3) of the chain at ``q = [yaw, p1..pn, dy1, dz1, ..., dyn, dzn]``:
    each link's tip at (length, dy, dz) in its frame, the frame past it turned by the
    cantilever slopes 3 d / (2 l_e), about -y for dz, then about the new z for dy."""
    R = _rotation("z", q[0])
    p = np.zeros(3, dtype=q.dtype)
    out = []
    slope = 3.0 / (2.0 * ELASTIC_LENGTH)
    for k in range(n):
        dy, dz = q[1 + n + 2 * k], q[2 + n + 2 * k]
        R = R @ _rotation("y", q[1 + k])
        p = p + R @ np.array([LENGTH, dy, dz])
        out.append(p)
        R = R @ _rotation("y", slope * dz, -1.0) @ _rotation("z", slope * dy)
    return np.array(out)


def tip_jacobians(q: np.ndarray) -> np.ndarray:
    """d tips / dq (n, 3, len(q)) by complex-step differentiation (exact to rounding)."""
    h = 1e-30
    cols = []
    for k in range(len(q)):
        x = q.astype(complex)
        x[k] += 1j * h
        cols.append(tips(x).imag / h)
    return np.stack(cols, axis=-1)


def mass_matrix(q: np.ndarray) -> np.ndarray:
    J = tip_jacobians(q)
    M = np.einsum("sik,sil->kl", J, J) * TIP_MASS
    M[np.arange(1 + LINKS), np.arange(1 + LINKS)] += DRIVE
    return M


def bias(q: np.ndarray, qd: np.ndarray, h: float = 1e-6) -> np.ndarray:
    """h = Mdot qd - dT/dq, T = qd^T M qd / 2 (central differences of M)."""
    Mdot = (mass_matrix(q + h * qd) - mass_matrix(q - h * qd)) / (2 * h)
    dT = np.empty(len(q))
    for k in range(len(q)):
        dq = np.zeros(len(q))
        dq[k] = h
        dT[k] = qd @ (mass_matrix(q + dq) - mass_matrix(q - dq)) @ qd / (4 * h)
    return Mdot @ qd - dT


@pytest.fixture(scope="module")
def model() -> modelgen.Model:
    return modelgen.derive(deep_chain(LINKS), use_cache=False)


def _state(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    q = np.concatenate([rng.uniform(-np.pi, np.pi, 1 + LINKS),
                        rng.uniform(-0.03, 0.03, 2 * LINKS)])
    return q, rng.uniform(-1.5, 1.5, len(q))


def test_deep_chain_matches_an_independent_model(model):
    assert len(model.coordinates) == 3 * LINKS + 1
    assert model.coordinates[:1 + LINKS] == ("yaw", *(f"p{k}" for k in range(1, LINKS + 1)))
    rng = np.random.default_rng(20261223)
    k = 3 * EI / ELASTIC_LENGTH**3
    for _ in range(2):
        q, qd = _state(rng)
        J = tip_jacobians(q)
        np.testing.assert_allclose(model.end_effector_position(q), tips(q)[-1], atol=1e-13)
        M = mass_matrix(q)
        np.testing.assert_allclose(model.mass_matrix(q), M, atol=1e-12 * np.abs(M).max())
        g = -TIP_MASS * np.einsum("sik,i->k", J, GRAVITY)
        np.testing.assert_allclose(model.gravity_vector(q), g, atol=1e-11)
        h = bias(q, qd)
        np.testing.assert_allclose(model.bias_vector(q, qd), h, atol=1e-6 * np.abs(h).max())
        elastic = np.concatenate([np.zeros(1 + LINKS), k * q[1 + LINKS:]])
        np.testing.assert_allclose(model.elastic_force(q), elastic, rtol=1e-13, atol=1e-12)
