"""Canonical arms, built in code, used by the tests, the benchmarks and the notebooks.

Each builder returns a validated :class:`~modelgen.model.arm.Arm` (through the same validation as a
YAML file), so nothing here bypasses the description layer.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from .arm import Arm, arm_from_dict, load_arm

ARMS_DIR = Path(__file__).resolve().parent.parent / "arms"


def adam() -> Arm:
    """The reference ADAM arm, ``arms/adam.yaml``."""
    return load_arm(ARMS_DIR / "adam.yaml")


def single_link(*, EI: float = 288.1, length: float = 0.5, elastic_length: float = 0.359,
                tip_mass: float = 0.7, gravity: tuple[float, float, float] = (0.0, 0.0, 0.0),
                locked: bool = True, slope_coupling: bool = True, twist: bool = False,
                GJ: float = 224.32, tip_inertia: Any = None) -> Arm:
    """One elastic link along x after one joint about z (locked at 0 when ``locked``)."""
    joint: dict[str, Any] = {"type": "joint", "name": "theta1", "axis": [0, 0, 1]}
    anchor: list[dict[str, Any]] = []
    if locked:
        joint = {**joint, "name": "joint1", "fixed_angle": 0.0}
        # an arm needs one moving joint: a joint after the tip that carries no mass
        anchor = [{"type": "joint", "name": "wrist", "axis": [0, 0, 1], "drive_inertia": 0.01}]
    link: dict[str, Any] = {"type": "elastic_link", "name": "link1", "length": length,
                            "elastic_length": elastic_length, "EI": EI, "tip_mass": tip_mass,
                            "slope_coupling": slope_coupling, "twist": twist, "GJ": GJ}
    if tip_inertia is not None:
        link["tip_inertia"] = tip_inertia
    return arm_from_dict({
        "name": "single_link", "gravity": list(gravity),
        "chain": [joint, link, *anchor],
        "end_effector": {"point": [0.0, 0.0, 0.0]},
    })


def planar_two_link(*, EI: float = 1.0e3, lengths: tuple[float, float] = (0.5, 0.4),
                    elastic_lengths: tuple[float, float] = (0.4, 0.3),
                    masses: tuple[float, float] = (1.0, 0.8),
                    drive_inertia: tuple[float, float] = (0.0, 0.0),
                    gravity: tuple[float, float, float] = (0.0, -9.81, 0.0)) -> Arm:
    """A planar two-link arm in the base x-y plane: joints about z, in-plane bending only."""
    chain: list[dict[str, Any]] = []
    for k in range(2):
        chain.append({"type": "joint", "name": f"theta{k + 1}", "axis": [0, 0, 1],
                      "drive_inertia": drive_inertia[k]})
        chain.append({"type": "elastic_link", "name": f"link{k + 1}", "length": lengths[k],
                      "elastic_length": elastic_lengths[k], "EI": EI, "tip_mass": masses[k],
                      "bending": ["y"], "deflections": [f"dy{k + 1}"]})
    return arm_from_dict({"name": "planar2", "gravity": list(gravity), "chain": chain,
                          "end_effector": {"point": [0.0, 0.0, 0.0]}})


def flexible_chain(n_links: int, *, EI: float = 200.0, length: float = 0.4,
                   elastic_length: float = 0.3, tip_mass: float = 0.5,
                   drive_inertia: float = 0.05) -> Arm:
    """A spatial chain of ``n_links`` joints and elastic links (n joints, 2n deflections).

    Joint axes alternate between the link frame's z and y axes, so the chain is spatial.
    """
    chain: list[dict[str, Any]] = []
    for k in range(n_links):
        axis = [0, 0, 1] if k % 2 == 0 else [0, 1, 0]
        chain.append({"type": "joint", "name": f"theta{k + 1}", "axis": axis,
                      "drive_inertia": drive_inertia})
        chain.append({"type": "elastic_link", "name": f"link{k + 1}", "length": length,
                      "elastic_length": elastic_length, "EI": EI, "tip_mass": tip_mass,
                      "deflections": [f"dy{k + 1}", f"dz{k + 1}"]})
    return arm_from_dict({"name": f"chain{n_links}", "gravity": [0.0, 0.0, -9.81],
                          "chain": chain, "end_effector": {"point": [0.0, 0.0, 0.0]}})
