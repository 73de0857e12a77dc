"""The beam field reduced to modes (``modes: N`` on a beam-field rod with mass): the rod's
interior nodes replaced by its N lowest clamped-clamped modes on the tip node's static shapes
(Craig-Bampton). Checked against closed forms (the interior's clamped-clamped frequencies, the
cantilever with a tip mass, a root gauge under a tip force), the test-only frame FEM (ADAM,
joints locked) and, for the plant, the full node model's figures of merit."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
import scipy.optimize
import yaml
from frame_fem import STEEL_DENSITY, adam_locked_frequencies
from helpers import D5, EI5, GJ5, LE5, M5, link5_alone

import modelgen
from modelgen.analysis.modes import deflection_modes
from modelgen.errors import ArmError, ModelgenError
from modelgen.model import catalogue
from modelgen.model.fields import field_of, reduction
from modelgen.model.fields.strain import gauge_coefficients
from modelgen.model.sensors import StrainGauge
from modelgen.sim.plant_model import with_elements

AREA = math.pi * D5**2 / 4.0
POLAR = math.pi * D5**4 / 32.0


def _rod(elements: int, modes: int, **extra: Any) -> modelgen.Arm:
    """ADAM's link 5 alone as a steel rod reduced to ``modes`` modes."""
    return link5_alone(field="beam", density=STEEL_DENSITY, diameter=D5, elements=elements,
                       modes=modes, **extra)


def test_the_interior_modes_are_the_clamped_clamped_rods() -> None:
    """The reported modes of the interior (16 elements): bending (bL)^2 sqrt(EI / (rho A
    L^4)) with bL = 4.7300, 7.8532 in each plane within 0.2 % (the sections' rotary inertia
    lowers them a little), torsion the linear twist elements' exact discrete frequencies
    (near (k pi / L) sqrt(GJ / (rho J))); the coordinates are the tip node's five, then
    the modes."""
    arm = _rod(16, 6)
    link = arm.elastic_links[0]
    basis = reduction(link)
    bending = math.sqrt(EI5 / (STEEL_DENSITY * AREA * LE5**4)) / (2.0 * math.pi)
    expected = [4.730041**2 * bending, 7.853205**2 * bending]
    by_kind = {k: [f for f, kind in zip(basis.frequencies, basis.kinds, strict=True)
                   if kind == k] for k in "xyz"}
    for plane in "yz":
        np.testing.assert_allclose(by_kind[plane][:2], expected, rtol=2e-3)
    # linear twist elements with consistent mass, fixed at both ends: exactly
    # omega^2 = (c / h)^2 6 (1 - cos t) / (2 + cos t), t = k pi / n, c^2 = GJ / (rho J)
    h, t = LE5 / 16, np.array([1.0, 2.0]) * math.pi / 16
    torsion = (math.sqrt(GJ5 / (STEEL_DENSITY * POLAR)) / h
               * np.sqrt(6.0 * (1.0 - np.cos(t)) / (2.0 + np.cos(t))) / (2.0 * math.pi))
    np.testing.assert_allclose(by_kind["x"][:2], torsion, rtol=1e-8)
    continuous = math.sqrt(GJ5 / (STEEL_DENSITY * POLAR)) / (2.0 * LE5)  # (k pi / L) c
    np.testing.assert_allclose(torsion, [continuous, 2.0 * continuous], rtol=1e-2)
    assert basis.frequencies[:4] == pytest.approx(sorted(expected * 2), rel=2e-3)
    assert basis.kinds[:4] == ("y", "z", "y", "z") and basis.kept == 6
    assert link.deflections == ("dy_link5", "dz_link5", "link5_rx16", "link5_ry16",
                                "link5_rz16", *(f"link5_m{k}" for k in range(1, 7)))
    assert field_of(link).name == "beam-modes"


def test_a_rod_with_a_tip_mass_keeps_its_first_two_bending_frequencies() -> None:
    """Link 5 with its tip mass, 4 elements reduced to 2 modes, against the continuous
    Euler-Bernoulli cantilever with a tip mass: 1 + cos(b) cosh(b) + (m_tip / m_rod) b
    (cos(b) sinh(b) - sin(b) cosh(b)) = 0; both planes' first two within 0.5 %."""
    model = modelgen.derive(_rod(4, 2))
    ratio = M5 / (STEEL_DENSITY * AREA * LE5)

    def f(b: float) -> float:
        return (1.0 + math.cos(b) * math.cosh(b)
                + ratio * b * (math.cos(b) * math.sinh(b) - math.sin(b) * math.cosh(b)))

    roots = [scipy.optimize.brentq(f, a, b) for a, b in ((0.5, 3.0), (3.0, 6.0))]
    scale = math.sqrt(EI5 / (STEEL_DENSITY * AREA * LE5**4)) / (2.0 * math.pi)
    exact = np.repeat([b * b * scale for b in roots], 2)  # y and z
    found = deflection_modes(model, np.zeros(model.n)).frequencies_hz
    bending = np.sort(found)[[0, 1, 2, 3]]
    np.testing.assert_allclose(bending, exact, rtol=5e-3)
    assert model.n == 1 + 5 + 2


def test_a_root_gauge_reads_the_tip_force_curvature() -> None:
    """A tip force bends a cantilever into a cubic, which the tip node's static shapes hold
    exactly: with the tip at delta and its slope 3 delta / (2 L) (the tip-force cantilever's),
    no modal amplitude, the root gauge reads c 3 delta / L^2 (the root curvature F L / EI)."""
    link = _rod(4, 3).elastic_links[0]
    gauge = StrainGauge(name="sg", link="link5", at=0.0, direction="y", fibre=D5 / 2.0)
    coefficients = gauge_coefficients(link, gauge)
    delta = 1e-3
    e = np.zeros(len(link.deflections))
    e[link.deflections.index("dy_link5")] = delta
    e[link.deflections.index("link5_rz4")] = 1.5 * delta / LE5
    strain = sum(c * e[k] for k, c in coefficients.items())
    assert strain == pytest.approx(D5 / 2.0 * 3.0 * delta / LE5**2, rel=1e-9)


def _adam(elements: int, modes: int | None) -> dict:
    """The shipped precise plant (adam-plant.yaml) as data with ``elements`` and ``modes``."""
    data = yaml.safe_load((catalogue.ARMS_DIR / "adam-plant.yaml").read_text())
    for element in data["chain"]:
        if element.get("type") == "elastic_link":
            element["elements"] = elements
            element.pop("modes", None)
            if modes is not None:
                element["modes"] = modes
    return data


@pytest.mark.slow
@pytest.mark.parametrize("modes, rtol", [(0, 1e-3), (2, 3e-4)])
def test_adam_reduced_against_the_frame_fem(modes: int, rtol: float) -> None:
    """ADAM, joints locked at the nominal posture, 4 elements a link reduced to ``modes``:
    the four lowest frequencies against the frame FEM with 16 elements a link and the rods'
    rotary inertia (converged): Guyan's (0 modes) within 0.1 %, 2 modes within 0.03 %."""
    model = modelgen.derive(modelgen.arm_from_dict(_adam(4, modes)))
    assert model.n == 3 + 2 * (5 + modes)
    q = np.zeros(model.n)
    q[1:3] = np.radians([30.0, -30.0])
    in_plane, out_of_plane = adam_locked_frequencies(
        math.radians(30.0), math.radians(-30.0), density=STEEL_DENSITY, n_elements=16,
        rotary_inertia=True)
    fem = np.sort(np.concatenate([in_plane, out_of_plane]))
    np.testing.assert_allclose(deflection_modes(model, q).frequencies_hz[:4], fem, rtol=rtol)
    assert np.linalg.eigvalsh(model.mass_matrix(q)).min() > 0.0


@pytest.mark.parametrize("change, field, message", [
    ({"modes": 16}, "chain[3].modes", "must be at most 15, the clamped modes of the interior "
                                      "nodes of 4 element"),
    ({"modes": -1}, "chain[3].modes", "must be an integer >= 0 and <= 15"),
    ({"modes": 1.5}, "chain[3].modes", "must be an integer"),
    ({"modes": 2, "field": "cantilever", "elements": None},
     "chain[3].modes", "has no effect here: the cantilever field has no modes"),
    ({"modes": 2, "density": None, "diameter": None, "elements": None}, "chain[3].modes",
     "a massless rod in the beam field is one exact element"),
])
def test_bad_modes_are_named(change: dict, field: str, message: str) -> None:
    data = _adam(4, None)
    data.pop("field")
    data["chain"][3]["field"] = "beam"
    for key, value in change.items():
        if value is None:
            data["chain"][3].pop(key, None)
        else:
            data["chain"][3][key] = value
    with pytest.raises(ArmError, match=message) as err:
        modelgen.arm_from_dict(data)
    assert err.value.field == field


def test_fewer_elements_than_the_modes_need_are_refused() -> None:
    arm = modelgen.arm_from_dict(_adam(4, 6))
    assert [len(link.deflections) for link in with_elements(arm, 3).elastic_links] == [11, 11]
    with pytest.raises(ModelgenError, match="link3 keeps modes: 6, more than the 5 clamped "
                                            "modes of 2 element"):
        with_elements(arm, 2)


@pytest.mark.slow
@pytest.mark.needs_cc
def test_the_reduced_plant_keeps_the_full_plants_figures() -> None:
    """Experiment z-suppressed (shortened: 0.1 s settling, 0.4 s after the step) with ADAM's
    controller (the reference implementation) against the precise plant in 2 elements a link,
    every node coordinate (23) and reduced to 2 modes (17), the compiled plant: every figure of
    merit both have (the named coordinates') within 0.5 % (or 1e-6 absolute)."""
    from dataclasses import replace

    from modelgen.pipeline import build_pipeline
    from modelgen.sim.controllers import make_controller
    from modelgen.sim.experiment_file import load_experiments
    from modelgen.sim.experiments import run_experiment
    from modelgen.sim.merit import figures_of_merit
    from modelgen.sim.plant_model import MappedController, sensor_map

    pipe = build_pipeline(catalogue.ARMS_DIR / "adam.yaml")
    exp = load_experiments(catalogue.ARMS_DIR / "adam-experiments.yaml")["z-suppressed"]
    exp = replace(exp, settle=0.1, duration=0.4)
    free = pipe.decomposition.free_deflections
    figures = []
    for modes in (None, 2):
        arm = modelgen.arm_from_dict(_adam(2, modes))
        assert len(arm.coordinates) == (23 if modes is None else 17)
        ctl = MappedController(make_controller("reference", pipe, {},
                                               exp.resolved_gains(free)),
                               sensor_map(pipe.arm, arm))
        result = run_experiment(modelgen.derive(arm), ctl, exp)
        figures.append(figures_of_merit(result, name=exp.name,
                                        **exp.merit_arguments()).as_dict())
    full, reduced = figures
    shared = full.keys() & reduced.keys()  # the full plant's interior nodes have figures too
    assert {"f_n_settled", "dz5_peak"} <= shared and len(shared) > 10
    for key in shared:
        assert reduced[key] == pytest.approx(full[key], rel=5e-3, abs=1e-6), key
