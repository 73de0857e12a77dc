"""M by the composite-rigid-body recursion and h by the recursive Newton-Euler algorithm
(modelgen.model.recursive), and M and g by the sums over composite bodies
(modelgen.model.composite), against the expanded sums over the stations (an independent
construction: Jacobians and bias accelerations of every station, Kane's form; no composite
inertias, no spatial forces) at seeded random postures and rates, for ADAM (point
masses), the rigid Panda (URDF bodies), the flexible Panda (elastic links among bodies), a
beam-field arm (rods with mass and tip inertia, a prismatic joint, a locked joint, a turned
offset) and a chain of six flexible links; the rules that pick a form against the CasADi
instruction counts of all three; and the rigid Panda's recursions against Pinocchio's CRBA and
RNEA where Pinocchio is installed."""

from __future__ import annotations

from pathlib import Path

import casadi as ca
import numpy as np
import pytest

import modelgen
from modelgen.model.backends import CasadiBackend
from modelgen.model.catalogue import flexible_chain
from modelgen.model.composite import COMPOSITE
from modelgen.model.fields import check_fields
from modelgen.model.kinematics import (
    RECURSIVE,
    composite_quantities,
    equations_of_motion,
    recursive_quantities,
    station_depth,
    walk_chain,
)

ARMS = Path(modelgen.__file__).resolve().parent.parent / "arms"
POSTURES = 12


def _functions(arm: modelgen.Arm, form: frozenset[str],
               composite: frozenset[str] = frozenset()) -> tuple[ca.Function, ...]:
    """M(q), h(q, qd) and g(q) of ``arm`` on the CasADi backend, the quantities in ``form`` by
    the recursions, those in ``composite`` by the composite sums, the others expanded."""
    n = len(arm.coordinates)
    q, qd = ca.SX.sym("q", n), ca.SX.sym("qd", n)
    b = CasadiBackend()
    check_fields(arm)
    kin = walk_chain(arm, b, [q[i] for i in range(n)], [qd[i] for i in range(n)])
    dyn = equations_of_motion(arm, b, kin, form, composite)
    M = ca.vertcat(*[ca.horzcat(*[ca.SX(x) for x in row]) for row in dyn.mass_matrix])
    h = ca.vertcat(*[ca.SX(x) for x in dyn.bias])
    g = ca.vertcat(*[ca.SX(x) for x in dyn.gravity])
    return ca.Function("M", [q], [M]), ca.Function("h", [q, qd], [h]), ca.Function("g", [q], [g])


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
    "chain6": lambda: flexible_chain(6),
}


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(ARM_MAKERS))
def test_recursions_and_composites_equal_the_expanded_forms(name: str) -> None:
    arm = ARM_MAKERS[name]()
    (M_exp, h_exp, g_exp) = _functions(arm, frozenset())
    (M_rec, h_rec, _) = _functions(arm, RECURSIVE)
    (M_com, _, g_com) = _functions(arm, frozenset(), COMPOSITE)
    rng = np.random.default_rng(7)
    n = len(arm.coordinates)
    scale = np.where([c in arm.joint_names for c in arm.coordinates], 1.0, 0.01)
    for q, qd in zip(rng.uniform(-np.pi, np.pi, (POSTURES, n)) * scale,
                     rng.uniform(-2.0, 2.0, (POSTURES, n)) * scale, strict=True):
        want = np.array(M_exp(q))
        for got in (np.array(M_rec(q)), np.array(M_com(q))):
            assert np.abs(got - want).max() <= 1e-12 * np.abs(want).max(), name
            assert np.allclose(got, got.T, rtol=0, atol=1e-14 * np.abs(want).max())
        want, got = np.array(h_exp(q, qd)), np.array(h_rec(q, qd))
        assert np.abs(got - want).max() <= 1e-12 * np.abs(want).max(), name
        want, got = np.array(g_exp(q)), np.array(g_com(q))
        assert np.abs(got - want).max() <= 1e-12 * np.abs(want).max(), name


#: How much longer than the shortest form the rules' choice may be (the rules are of the
#: description and do not count instructions: ADAM's g is 134 expanded against 128 composite).
LONGER = 1.05


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(ARM_MAKERS))
def test_the_rules_pick_the_shortest_form(name: str) -> None:
    """recursive_quantities and composite_quantities (rules of the description) against the
    CasADi instructions of each form of M, h and g."""
    arm = ARM_MAKERS[name]()
    rec, com = recursive_quantities(arm), composite_quantities(arm)
    assert not rec & com, name
    forms = {"expanded": _functions(arm, frozenset()), "recursive": _functions(arm, RECURSIVE),
             "composite": _functions(arm, frozenset(), COMPOSITE)}
    for i, quantity in enumerate(("mass_matrix", "bias_vector", "gravity_vector")):
        counts = {form: fs[i].n_instructions() for form, fs in forms.items()
                  if form == "expanded" or quantity in (RECURSIVE if form == "recursive"
                                                         else COMPOSITE)}
        chosen = ("recursive" if quantity in rec else "composite" if quantity in com
                  else "expanded")
        ratio = counts[chosen] / min(counts.values())
        assert ratio <= LONGER, (name, quantity, counts)


@pytest.mark.slow
@pytest.mark.pinocchio
def test_recursions_against_pinocchio() -> None:
    pin = pytest.importorskip("pinocchio", reason="the reference is Pinocchio")
    arm = _rigid_panda()
    full = pin.buildModelFromUrdf(str(ARMS / "urdf" / "panda.urdf"))
    locked = [j for j in range(1, full.njoints) if full.names[j] not in arm.coordinates]
    model = pin.buildReducedModel(full, locked, pin.neutral(full))
    assert list(model.names)[1:] == list(arm.coordinates)
    model.gravity.linear[:] = 0.0
    data = model.createData()
    M_of, h_of, _ = _functions(arm, RECURSIVE)
    rng = np.random.default_rng(3)
    zero = np.zeros(model.nv)
    for q, qd in zip(rng.uniform(-np.pi, np.pi, (POSTURES, model.nq)),
                     rng.uniform(-2.0, 2.0, (POSTURES, model.nv)), strict=True):
        upper = np.array(pin.crba(model, data, q))
        want = np.triu(upper) + np.triu(upper, 1).T
        assert np.abs(np.array(M_of(q)) - want).max() <= 1e-10 * np.abs(want).max()
        want = np.array(pin.rnea(model, data, q, qd, zero))
        got = np.ravel(np.array(h_of(q, qd)))
        assert np.abs(got - want).max() <= 1e-10 * np.abs(want).max()


@pytest.mark.parametrize("name", sorted(ARM_MAKERS))
def test_station_depth_counts_what_the_walk_sums(name: str) -> None:
    """The rules' depth, read from the description, against the walk's own stations: the
    pairs of coordinates with a column at each station with mass, over those of the last."""
    arm = ARM_MAKERS[name]()
    n = len(arm.coordinates)
    q, qd = ca.SX.sym("q", n), ca.SX.sym("qd", n)
    check_fields(arm)
    kin = walk_chain(arm, CasadiBackend(), [q[i] for i in range(n)], [qd[i] for i in range(n)])
    reach = [len({*st.frame.Jv, *st.frame.Jw}) for st in kin.stations
             if st.mass > 0 or st.inertia is not None]
    pairs = [k * (k + 1) / 2 for k in reach]
    assert station_depth(arm) == pytest.approx(sum(pairs) / pairs[-1], rel=1e-12), name
