"""Arm descriptions: every rejection names the file, the field path and the problem."""

from __future__ import annotations

import copy
import math
from pathlib import Path
from typing import Any

import pytest
import yaml

from modelgen import ArmError, ElasticLink, Joint, arm_from_dict, load_arm

ADAM = Path(__file__).resolve().parents[2] / "arms" / "adam.yaml"

DELETE = object()  # marks a field to remove
MARK = "@@raw@@"  # a value replaced by raw YAML text after dumping


def base_arm() -> dict[str, Any]:
    """A small valid arm; the tests break one field at a time.

    chain[0] joint theta1, chain[1] link1 (default deflections), chain[2] joint theta2,
    chain[3] link2 (named deflections), chain[4] point mass.
    """
    return {
        "name": "testarm",
        "gravity": [0.0, 0.0, -9.81],
        "base": {"translation": [0.0, 0.0, 0.1],
                 "rotation": {"axis": [0, 1, 0], "angle_deg": 180}},
        "chain": [
            {"type": "joint", "name": "theta1", "axis": [0, 0, 1], "drive_inertia": 0.1},
            {"type": "elastic_link", "name": "link1", "length": 0.5, "elastic_length": 0.4,
             "EI": 288.1, "tip_mass": 0.7},
            {"type": "joint", "name": "theta2", "axis": [0, 1, 0]},
            {"type": "elastic_link", "name": "link2", "length": 0.4, "elastic_length": 0.3,
             "EI": 100.8, "GJ": 78.5, "tip_mass": 0.5, "deflections": ["dy2", "dz2"]},
            {"type": "offset", "translation": [0.1, 0.0, 0.0],
             "rotation": {"axis": [0, 0, 1], "angle": 0.5}},
            {"type": "point_mass", "name": "payload", "mass": 0.2, "position": [0.05, 0, 0]},
        ],
        "end_effector": {"point": [0.0, 0.0, 0.0]},
    }


def edited(*edits: tuple[tuple[Any, ...], Any], data: dict[str, Any] | None = None) -> dict:
    """A copy of ``data`` (default :func:`base_arm`) with ``(path, value)`` edits applied."""
    data = copy.deepcopy(base_arm() if data is None else data)
    for path, value in edits:
        parent = data
        for key in path[:-1]:
            parent = parent[key]
        if value is DELETE:
            del parent[path[-1]]
        else:
            parent[path[-1]] = value
    return data


def write(tmp_path: Path, content: dict | str, name: str = "arm.yaml") -> Path:
    path = tmp_path / name
    text = content if isinstance(content, str) else yaml.safe_dump(content, sort_keys=False)
    path.write_text(text, encoding="utf-8")
    return path


def raw_yaml(path: tuple[Any, ...], raw: str) -> str:
    """The base arm as YAML text with the value at ``path`` written literally as ``raw``."""
    text = yaml.safe_dump(edited((path, MARK)), sort_keys=False)
    assert text.count(f"'{MARK}'") == 1
    return text.replace(f"'{MARK}'", raw)


def load_error(tmp_path: Path, content: dict | str) -> tuple[ArmError, Path]:
    """Load ``content`` from a file and return the ArmError it raises (and the file)."""
    path = write(tmp_path, content)
    with pytest.raises(ArmError) as info:
        load_arm(path)
    return info.value, path


def check(err: ArmError, source: Path | None, field: str | None, *problem: str) -> None:
    """The error is a plain ArmError naming ``source``, exactly ``field`` and the problem."""
    assert type(err) is ArmError
    assert err.source == (str(source) if source is not None else None)
    assert err.field == field
    prefix = ": ".join(str(p) for p in (source, field) if p is not None)
    message = str(err)
    assert message == f"{prefix}: {err.problem}" if prefix else message == err.problem
    for part in problem:
        assert part in err.problem
    # nothing leaks from deep inside: no exception chain, no Python internals in the text
    assert err.__cause__ is None
    assert err.__suppress_context__ or err.__context__ is None
    for leak in ("Traceback", "KeyError", "TypeError", "ValueError", "yaml.", "\n"):
        assert leak not in err.problem


def expect(tmp_path: Path, content: dict | str, field: str | None, *problem: str) -> ArmError:
    err, path = load_error(tmp_path, content)
    check(err, path, field, *problem)
    return err


# ---- the base arm is valid ------------------------------------------------------------------


def test_base_arm_is_valid(tmp_path):
    arm = load_arm(write(tmp_path, base_arm()))
    assert arm.coordinates == ("theta1", "theta2", "dy_link1", "dz_link1", "dy2", "dz2")
    assert arm.source == str(tmp_path / "arm.yaml")


# ---- missing fields, unknown keys, duplicate keys -------------------------------------------


@pytest.mark.parametrize(("path", "field"), [
    (("name",), "name"),
    (("chain",), "chain"),
    (("end_effector",), "end_effector"),
    (("chain", 1, "EI"), "chain[1].EI"),
    (("chain", 0, "axis"), "chain[0].axis"),
    (("chain", 0, "name"), "chain[0].name"),
    (("chain", 3, "tip_mass"), "chain[3].tip_mass"),
    (("chain", 3, "elastic_length"), "chain[3].elastic_length"),
    (("chain", 5, "mass"), "chain[5].mass"),
    (("base", "rotation", "axis"), "base.rotation.axis"),
])
def test_missing_required_field(tmp_path, path, field):
    expect(tmp_path, edited((path, DELETE)), field, "missing required field")


def test_missing_rotation_angle(tmp_path):
    data = edited((("base", "rotation", "angle_deg"), DELETE))
    expect(tmp_path, data, "base.rotation.angle", "missing required field", "angle_deg")


def test_missing_element_type(tmp_path):
    err = expect(tmp_path, edited((("chain", 2, "type"), DELETE)), "chain[2].type",
                 "must be one of", "joint", "elastic_link", "got nothing")
    assert "point_mass" in err.problem


def test_unknown_key_typo_suggests_the_key(tmp_path):
    text = yaml.safe_dump(base_arm(), sort_keys=False).replace("tip_mass: 0.5", "tip_mas: 0.5")
    err = expect(tmp_path, text, "chain[3].tip_mas", "unknown key", "did you mean 'tip_mass'?")
    assert "allowed:" in err.problem and "elastic_length" in err.problem
    assert "chain[3].tip_mas:" in str(err)


@pytest.mark.parametrize(("key", "hint"), [
    ("gravty", "gravity"),
    ("colour", None),
])
def test_unknown_top_level_key(tmp_path, key, hint):
    data = {**base_arm(), key: 1}
    err = expect(tmp_path, data, key, "unknown key", "allowed:", "end_effector")
    if hint:
        assert f"did you mean {hint!r}?" in err.problem
    else:
        assert "did you mean" not in err.problem


@pytest.mark.parametrize(("path", "key", "field"), [
    (("end_effector",), "pointt", "end_effector.pointt"),
    (("base", "rotation"), "angel", "base.rotation.angel"),
    (("chain", 0), "fixed_angel", "chain[0].fixed_angel"),
    (("chain", 5), "masss", "chain[5].masss"),
])
def test_unknown_nested_key(tmp_path, path, key, field):
    expect(tmp_path, edited((path + (key,), 1.0)), field, "unknown key", "did you mean")


def test_key_not_allowed_for_element_type(tmp_path):
    # EI belongs to elastic links, not to joints
    expect(tmp_path, edited((("chain", 0, "EI"), 1.0)), "chain[0].EI", "unknown key")


@pytest.mark.parametrize(("text", "field", "line"), [
    ("name: a1\nname: a2\nchain: []\nend_effector: {}\n", "name", 2),
    ("name: a1\nchain:\n  - {type: joint, name: theta1, axis: [0, 0, 1], axis: [1, 0, 0]}\n"
     "end_effector: {}\n", "chain[0].axis", 3),
    ("name: a1\n"
     "chain:\n"
     "  - {type: joint, name: theta1, axis: [0, 0, 1]}\n"
     "  - {type: joint, name: theta2, axis: [0, 0, 1]}\n"
     "  - {type: joint, name: theta3, axis: [0, 0, 1]}\n"
     "  - type: elastic_link\n"
     "    name: link1\n"
     "    length: 0.5\n"
     "    elastic_length: 0.4\n"
     "    EI: 288.1\n"
     "    tip_mass: 0.7\n"
     "    EI: 100.0\n"
     "end_effector: {}\n", "chain[3].EI", 12),
    ("name: a1\nchain: []\nend_effector: {point: [0, 0, 0]}\nbase: {translation: [0, 0, 0],\n"
     "  rotation: {axis: [0, 0, 1], angle: 0, angle: 1}}\n", "base.rotation.angle", 5),
], ids=["top-level", "flow-mapping-in-chain", "block-mapping-in-chain", "nested-mapping"])
def test_key_given_twice(tmp_path, text, field, line):
    expect(tmp_path, text, field, "given twice", f"(line {line})", repr(field.split(".")[-1]))


# ---- numbers --------------------------------------------------------------------------------


@pytest.mark.parametrize(("path", "value"), [
    (("chain", 1, "length"), 0),
    (("chain", 1, "length"), -0.5),
    (("chain", 1, "elastic_length"), 0.0),
    (("chain", 1, "elastic_length"), -0.1),
    (("chain", 1, "EI"), 0.0),
    (("chain", 1, "EI"), -288.1),
    (("chain", 3, "GJ"), 0),
    (("chain", 3, "GJ"), -78.5),
    (("chain", 5, "mass"), 0.0),
    (("chain", 5, "mass"), -0.2),
])
def test_non_positive_value(tmp_path, path, value):
    field = f"chain[{path[1]}].{path[2]}"
    expect(tmp_path, edited((path, value)), field, "must be positive", f"got {value}")


def test_negative_tip_mass(tmp_path):
    # 0 is allowed (a massless tip), a negative mass is not
    expect(tmp_path, edited((("chain", 3, "tip_mass"), -0.5)), "chain[3].tip_mass",
           "must not be negative", "got -0.5")


def test_non_positive_EI_entry(tmp_path):
    data = edited((("chain", 1, "EI"), {"y": 100.0, "z": -1.0}))
    expect(tmp_path, data, "chain[1].EI.z", "must be positive", "got -1.0")


def test_negative_drive_inertia(tmp_path):
    data = edited((("chain", 0, "drive_inertia"), -0.1))
    expect(tmp_path, data, "chain[0].drive_inertia", "must not be negative", "got -0.1")


def test_zero_drive_inertia_is_allowed(tmp_path):
    arm = load_arm(write(tmp_path, edited((("chain", 0, "drive_inertia"), 0))))
    assert arm.chain[0].drive_inertia == 0.0


def test_elastic_length_longer_than_link(tmp_path):
    data = edited((("chain", 1, "elastic_length"), 0.6))
    expect(tmp_path, data, "chain[1].elastic_length", "longer than the link", "0.6 m", "0.5 m")


def test_elastic_length_equal_to_link_is_allowed(tmp_path):
    arm = load_arm(write(tmp_path, edited((("chain", 1, "elastic_length"), 0.5))))
    assert arm.chain[1].elastic_length == arm.chain[1].length == 0.5


@pytest.mark.parametrize(("path", "raw", "problem"), [
    (("chain", 1, "length"), "abc", "must be a number, got str 'abc'"),
    (("chain", 1, "length"), '"0.5"', "must be a number, got str '0.5'"),
    (("chain", 1, "EI"), "true", "must be a number, got the boolean True"),
    (("chain", 1, "EI"), "no", "must be a number, got the boolean False"),
    (("chain", 1, "EI"), "null", "must be a number, got nothing"),
    (("chain", 1, "EI"), "~", "must be a number, got nothing"),
    (("chain", 1, "EI"), "[1, 2]", "must be a number, got list"),
    (("chain", 1, "tip_mass"), ".nan", "must be finite, got nan"),
    (("chain", 1, "length"), ".inf", "must be finite, got inf"),
    (("chain", 1, "tip_mass"), "-.inf", "must be finite, got -inf"),
    (("chain", 0, "drive_inertia"), ".NaN", "must be finite"),
    (("chain", 5, "mass"), "1" + "0" * 400, "(401 digits) is too large"),  # beyond a float
    (("chain", 0, "fixed_angle"), "abc", "must be a number"),
    (("base", "rotation", "angle_deg"), ".inf", "must be finite"),
])
def test_bad_number(tmp_path, path, raw, problem):
    field = ".".join(f"[{p}]" if isinstance(p, int) else p for p in path).replace(".[", "[")
    expect(tmp_path, raw_yaml(path, raw), field, problem)


@pytest.mark.parametrize(("path", "raw", "field"), [
    (("chain", 0, "axis"), "[0, abc, 1]", "chain[0].axis[1]"),
    (("gravity",), "[0, 0, .nan]", "gravity[2]"),
    (("chain", 5, "position"), "[0, true, 0]", "chain[5].position[1]"),
    (("end_effector", "point"), "[null, 0, 0]", "end_effector.point[0]"),
])
def test_bad_vector_entry(tmp_path, path, raw, field):
    err = expect(tmp_path, raw_yaml(path, raw), field)
    assert err.problem.startswith("must be")


# ---- vectors and rotations ------------------------------------------------------------------


@pytest.mark.parametrize(("path", "field"), [
    (("chain", 0, "axis"), "chain[0].axis"),
    (("chain", 2, "axis"), "chain[2].axis"),
    (("base", "rotation", "axis"), "base.rotation.axis"),
    (("chain", 4, "rotation", "axis"), "chain[4].rotation.axis"),
])
def test_zero_axis(tmp_path, path, field):
    expect(tmp_path, edited((path, [0, 0, 0])), field, "must not be the zero vector")


def test_tiny_axis_is_zero(tmp_path):
    data = edited((("chain", 0, "axis"), [1e-14, 0, 0]))
    expect(tmp_path, data, "chain[0].axis", "zero vector")


@pytest.mark.parametrize(("path", "value", "field"), [
    (("chain", 0, "axis"), [0, 1], "chain[0].axis"),
    (("chain", 0, "axis"), [0, 0, 1, 0], "chain[0].axis"),
    (("chain", 0, "axis"), 1, "chain[0].axis"),
    (("chain", 0, "axis"), "z", "chain[0].axis"),
    (("gravity",), [0, -9.81], "gravity"),
    (("base", "translation"), [], "base.translation"),
    (("chain", 4, "translation"), [0.1, 0.0], "chain[4].translation"),
    (("chain", 5, "position"), {"x": 0}, "chain[5].position"),
    (("end_effector", "point"), [0, 0], "end_effector.point"),
])
def test_wrong_vector_size(tmp_path, path, value, field):
    expect(tmp_path, edited((path, value)), field, "must be a list of 3 numbers")


def test_joint_axis_is_normalised(tmp_path):
    arm = load_arm(write(tmp_path, edited((("chain", 0, "axis"), [0, 0, 2]))))
    assert arm.chain[0].axis == (0.0, 0.0, 1.0)


def test_both_fixed_angle_and_fixed_angle_deg(tmp_path):
    data = edited((("chain", 2, "fixed_angle"), 0.5), (("chain", 2, "fixed_angle_deg"), 30))
    expect(tmp_path, data, "chain[2].fixed_angle_deg", "'fixed_angle'", "'fixed_angle_deg'",
           "not both")


def test_both_angle_and_angle_deg(tmp_path):
    data = edited((("base", "rotation", "angle"), 3.14))
    expect(tmp_path, data, "base.rotation.angle_deg", "not both")


# ---- names ----------------------------------------------------------------------------------


HOSTILE_NAMES = [
    ("a b", "is not a valid name"),
    ("1abc", "is not a valid name"),
    ("theta-1", "is not a valid name"),
    ("θ1", "is not a valid name"),
    ('x"y', "is not a valid name"),
    ("a\nb", "is not a valid name"),
    ("*/", "is not a valid name"),
    ("/*", "is not a valid name"),
    ("a;b", "is not a valid name"),
    ("theta1 ", "is not a valid name"),
    ("_private", "is not a valid name"),
    ("_", "is not a valid name"),
    ("", "is not a valid name"),
    ("class", "is a keyword of C or Python"),
    ("int", "is a keyword of C or Python"),
    ("double", "is a keyword of C or Python"),
    ("return", "is a keyword of C or Python"),
    ("lambda", "is a keyword of C or Python"),
    ("None", "is a keyword of C or Python"),
    ("NULL", "is a keyword of C or Python"),
    ("true", "is a keyword of C or Python"),
    ("match", "is a keyword of C or Python"),  # Python soft keyword
    ("case", "is a keyword of C or Python"),  # Python soft keyword
    ("type", "is a keyword of C or Python"),  # Python soft keyword (3.12)
    ("pi", "is reserved by modelgen"),
    ("q", "is reserved by modelgen"),
    ("sin", "is reserved by modelgen"),
    (123, "must be a name (a string), got int 123"),
    (1.5, "must be a name (a string), got float 1.5"),
    (True, "must be a name (a string), got the boolean True"),
    (None, "must be a name (a string), got nothing"),
    (["theta1"], "must be a name (a string), got list"),
]


@pytest.mark.parametrize(("name", "problem"), HOSTILE_NAMES, ids=repr)
def test_hostile_joint_name(tmp_path, name, problem):
    err = expect(tmp_path, edited((("chain", 0, "name"), name)), "chain[0].name", problem)
    if isinstance(name, str):
        assert err.problem.startswith(repr(name))


@pytest.mark.parametrize(("path", "field"), [
    (("name",), "name"),
    (("chain", 1, "name"), "chain[1].name"),
    (("chain", 2, "name"), "chain[2].name"),
    (("chain", 3, "deflections", 1), "chain[3].deflections[1]"),
    (("chain", 5, "name"), "chain[5].name"),
])
@pytest.mark.parametrize(("name", "problem"), [
    ("a b", "is not a valid name"),
    ("class", "is a keyword"),
    ("match", "is a keyword"),
    ("x", "is reserved"),
    (7, "must be a name"),
])
def test_hostile_name_anywhere(tmp_path, path, field, name, problem):
    expect(tmp_path, edited((path, name)), field, problem)


def test_hostile_name_without_a_file():
    with pytest.raises(ArmError) as info:
        arm_from_dict(edited((("chain", 2, "name"), "*/ int x; /*")))
    check(info.value, None, "chain[2].name", "is not a valid name")
    assert str(info.value).startswith("chain[2].name: ")


def test_duplicate_joint_names(tmp_path):
    expect(tmp_path, edited((("chain", 2, "name"), "theta1")), "chain[2].name",
           "duplicate name 'theta1'", "already used at chain[0].name")


def test_deflection_named_like_a_joint(tmp_path):
    expect(tmp_path, edited((("chain", 3, "deflections"), ["theta1", "dz2"])),
           "chain[3].deflections[0]", "duplicate name 'theta1'", "already used at chain[0].name")


def test_deflection_named_like_a_default_deflection(tmp_path):
    expect(tmp_path, edited((("chain", 3, "deflections"), ["dy2", "dz_link1"])),
           "chain[3].deflections[1]", "duplicate name 'dz_link1'",
           "already used at chain[1].deflections[1]")


def test_two_deflections_of_one_link_share_a_name(tmp_path):
    expect(tmp_path, edited((("chain", 3, "deflections"), ["dy2", "dy2"])),
           "chain[3].deflections[1]", "duplicate name 'dy2'", "chain[3].deflections[0]")


def test_point_mass_named_like_a_link(tmp_path):
    expect(tmp_path, edited((("chain", 5, "name"), "link2")), "chain[5].name",
           "duplicate name 'link2'", "already used at chain[3].name")


def test_element_named_like_the_arm(tmp_path):
    expect(tmp_path, edited((("chain", 5, "name"), "testarm")), "chain[5].name",
           "duplicate name 'testarm'", "already used at name")


# ---- the chain ------------------------------------------------------------------------------


def test_chain_without_a_joint(tmp_path):
    chain = [e for e in base_arm()["chain"] if e["type"] != "joint"]
    expect(tmp_path, edited((("chain",), chain)), "chain", "has no moving joint")


def test_chain_with_all_joints_locked(tmp_path):
    data = edited((("chain", 0, "fixed_angle"), 0.0), (("chain", 2, "fixed_angle_deg"), 90))
    expect(tmp_path, data, "chain", "has no moving joint", "fixed_angle")


@pytest.mark.parametrize(("raw", "kind"), [
    ("[]", "got list"),
    ("null", "got nothing"),
    ("{type: joint, name: theta1, axis: [0, 0, 1]}", "got dict"),
    ("theta1", "got str 'theta1'"),
    ("3", "got int 3"),
])
def test_chain_empty_or_not_a_list(tmp_path, raw, kind):
    expect(tmp_path, raw_yaml(("chain",), raw), "chain", "must be a non-empty list", kind)


@pytest.mark.parametrize(("value", "problem"), [
    ("joint", "must be a mapping with a 'type', got str 'joint'"),
    ([1, 2], "must be a mapping with a 'type', got list"),
    (None, "must be a mapping with a 'type', got nothing"),
])
def test_chain_element_not_a_mapping(tmp_path, value, problem):
    expect(tmp_path, edited((("chain", 2), value)), "chain[2]", problem)


@pytest.mark.parametrize(("value", "kind"), [
    ("spring", "got str 'spring'"),
    ("Joint", "got str 'Joint'"),
    (["joint"], "got list"),
    ({"joint": 1}, "got dict"),
    (1, "got int 1"),
])
def test_unknown_element_type(tmp_path, value, kind):
    expect(tmp_path, edited((("chain", 2, "type"), value)), "chain[2].type",
           "must be one of body, elastic_link, joint, offset, point_mass", kind)


# ---- elastic links --------------------------------------------------------------------------


@pytest.mark.parametrize("bending", [["x"], "y", ["y", "y"], [["y"]], ["y", "z", "x"], [None],
                                     {"y": 1}])
def test_bad_bending(tmp_path, bending):
    expect(tmp_path, edited((("chain", 1, "bending"), bending)), "chain[1].bending",
           "must be a list of distinct directions from 'y', 'z'")


def test_no_bending_and_no_twist(tmp_path):
    expect(tmp_path, edited((("chain", 1, "bending"), [])), "chain[1].bending",
           "needs a bending direction or 'twist: true'")


@pytest.mark.parametrize(("edits", "problem"), [
    (((("chain", 3, "deflections"), ["dy2"]),), "must be a list of 2 names"),
    (((("chain", 3, "deflections"), ["dy2", "dz2", "dx2"]),), "must be a list of 2 names"),
    (((("chain", 3, "deflections"), []),), "must be a list of 2 names"),
    (((("chain", 3, "deflections"), "dy2"),), "must be a list of 2 names"),
    (((("chain", 3, "deflections"), {"y": "dy2", "z": "dz2"}),), "must be a list of 2 names"),
    (((("chain", 3, "bending"), ["z"]),), "must be a list of 1 names"),
    (((("chain", 3, "twist"), True),), "must be a list of 3 names"),
])
def test_deflections_of_wrong_length(tmp_path, edits, problem):
    err = expect(tmp_path, edited(*edits), "chain[3].deflections", problem)
    assert ("then the twist" in err.problem) == ("3 names" in problem)


def test_twist_without_GJ(tmp_path):
    expect(tmp_path, edited((("chain", 1, "twist"), True)), "chain[1].GJ",
           "missing required field", "twist coordinate needs GJ")


@pytest.mark.parametrize(("key", "value"), [
    ("twist", 1), ("twist", "true"), ("slope_coupling", None), ("slope_coupling", 0),
])
def test_flag_not_a_boolean(tmp_path, key, value):
    expect(tmp_path, edited((("chain", 1, key), value)), f"chain[1].{key}",
           "must be true or false")


@pytest.mark.parametrize(("value", "field", "problem"), [
    ([[1, 0.1, 0], [0, 1, 0], [0, 0, 1]], "chain[1].tip_inertia", "must be symmetric"),
    ([[1, 0, 0.2], [0, 1, 0], [0.3, 0, 1]], "chain[1].tip_inertia", "must be symmetric"),
    ([1, -1, 1], "chain[1].tip_inertia", "must be positive semidefinite"),
    ([[1, 2, 0], [2, 1, 0], [0, 0, 1]], "chain[1].tip_inertia", "must be positive semidefinite"),
    ([[1, 0], [0, 1]], "chain[1].tip_inertia", "3 principal moments or a 3x3 matrix"),
    (1.0, "chain[1].tip_inertia", "3 principal moments or a 3x3 matrix"),
    ({"xx": 1}, "chain[1].tip_inertia", "3 principal moments or a 3x3 matrix"),
    ([[1, 0, 0], [0, 1, 0], [0, 0]], "chain[1].tip_inertia[2]", "must be a list of 3 numbers"),
    ([1, [0, 1, 0], 1], "chain[1].tip_inertia[0]", "must be a list of 3 numbers"),
    ([1, "a", 1], "chain[1].tip_inertia[1]", "must be a number"),
    # reproducer: a tip inertia skipped the check a body's gets (no body has these moments)
    ([1e-3, 0, 0], "chain[1].tip_inertia", "violates the triangle inequality: a principal "
                                           "moment (0.001 kg m^2) exceeds the sum of the other"),
    ([[2, 0, 0], [0, 0.5, 0.4], [0, 0.4, 0.5]], "chain[1].tip_inertia", "triangle inequality"),
    ([1, float("nan"), 1], "chain[1].tip_inertia[1]", "must be finite"),
])
def test_bad_tip_inertia(tmp_path, value, field, problem):
    expect(tmp_path, edited((("chain", 1, "tip_inertia"), value)), field, problem)


def test_tip_inertia_accepted_forms(tmp_path):
    diag = load_arm(write(tmp_path, edited((("chain", 1, "tip_inertia"), [1e-3, 2e-3, 1e-3]))))
    assert diag.chain[1].tip_inertia == ((1e-3, 0.0, 0.0), (0.0, 2e-3, 0.0), (0.0, 0.0, 1e-3))
    full = [[2, 0.5, 0], [0.5, 2, 0], [0, 0, 1.5]]
    arm = load_arm(write(tmp_path, edited((("chain", 1, "tip_inertia"), full)), "full.yaml"))
    assert arm.chain[1].tip_inertia == ((2.0, 0.5, 0.0), (0.5, 2.0, 0.0), (0.0, 0.0, 1.5))


@pytest.mark.parametrize(("EI", "field", "problem"), [
    ({"y": 100.0}, "chain[1].EI.z", "missing required field"),
    ({"y": 100.0, "z": 100.0, "x": 1.0}, "chain[1].EI.x", "unknown key"),
    ({"y": 100.0, "z": "stiff"}, "chain[1].EI.z", "must be a number"),
    ({"y": True, "z": 100.0}, "chain[1].EI.y", "must be a number, got the boolean True"),
])
def test_bad_EI_mapping(tmp_path, EI, field, problem):
    expect(tmp_path, edited((("chain", 1, "EI"), EI)), field, problem)


def test_EI_entry_of_unused_direction_is_still_checked(tmp_path):
    data = edited((("chain", 1, "bending"), ["y"]), (("chain", 1, "EI"), {"y": 1.0, "z": "abc"}))
    expect(tmp_path, data, "chain[1].EI.z", "must be a number, got str 'abc'")


# ---- the task and controller sections ------------------------------------------------------


@pytest.mark.parametrize(("raw", "field", "problem"), [
    ("[1, 2]", "task", "must be a mapping, got list"),
    ("{when: 2024-01-01}", "task.when", "unknown key; allowed: constraint, decomposition"),
    ("{1: stiff}", "task.1", "unknown key"),
    ("{constraint: [1, !!binary aGk=]}", "task.constraint", "must be an expression string"),
    ("{constraint: 'x', nominal_posture: {theta3: 1}}", "task.nominal_posture.theta3",
     "unknown joint (did you mean 'theta2'?); the joints are theta1, theta2"),
])
def test_bad_task(tmp_path, raw, field, problem):
    text = yaml.safe_dump(base_arm(), sort_keys=False) + f"task: {raw}\n"
    err, path = load_error(tmp_path, text)
    assert (err.source, err.field) == (str(path), field)
    assert problem in err.problem and str(err) == f"{path}: {field}: {err.problem}"


@pytest.mark.parametrize(("controller", "field", "problem"), [
    ({"period": 0.01}, "controller.Lambda", "missing required field"),
    ({"period": 0.01, "Lambda": 1, "gains": [1, 2.5]}, "controller.gains", "unknown key"),
    ({"period": 0.01, "Lambda": [1, 2, 3]}, "controller.Lambda", "must have 2 entries"),
    ({"period": 0.01, "Lambda": 1, "K_v": {"dy_link1": 1, "dz_link": 2}},
     "controller.K_v.dz_link", "did you mean 'dz_link1'?"),
    ({"period": 0.01, "Lambda": 1, "K_p": [1, 2, 3, 4, 5]}, "controller.K_p",
     "has 5 entries but the arm has 4 deflections"),
    ({"period": 0.01, "Lambda": 1, "G_r": 2}, "controller.K_sv", "go together"),
    ({"period": 0.01, "Lambda": 1, "integrator_limit": 3}, "controller.integrator_limit",
     "must be a mapping"),
    ({"period": 0.01, "Lambda": 1, "force_limit": 0}, "controller.force_limit",
     "must be positive"),
    ({"period": 0.01, "Lambda": 1, "K_fi": -1}, "controller.K_fi", "must not be negative"),
    ({"period": 0.01, "Lambda": True}, "controller.Lambda", "must be a number, got the boolean"),
])
def test_bad_controller(tmp_path, controller, field, problem):
    expect(tmp_path, {**base_arm(), "controller": controller}, field, problem)


def test_task_and_controller_are_typed_and_out_of_the_fingerprint(tmp_path):
    data = {**base_arm(), "task": {"plane": {"normal": [0, 1, 0], "offset": 0.3}},
            "controller": {"period": 0.01, "Lambda": {"theta1": 2, "theta2": 3}, "K_v": 1}}
    arm = load_arm(write(tmp_path, data))
    assert arm.task.expression == "y - 0.3" and arm.task.plane.offset == 0.3
    assert arm.controller.Lambda == (2.0, 3.0) and arm.controller.K_v == 1.0
    assert arm.controller.deflections == ("dy_link1", "dz_link1", "dy2", "dz2")
    bare = load_arm(write(tmp_path, base_arm(), "bare.yaml"))
    assert bare.controller is None and bare.task.expression is None
    assert arm.fingerprint() == bare.fingerprint()


# ---- the file -------------------------------------------------------------------------------


def test_file_does_not_exist(tmp_path):
    path = tmp_path / "nowhere" / "arm.yaml"
    with pytest.raises(ArmError) as info:
        load_arm(path)
    check(info.value, path, None, "file not found")
    assert str(info.value) == f"{path}: file not found"


def test_path_is_a_folder(tmp_path):
    with pytest.raises(ArmError) as info:
        load_arm(tmp_path)
    check(info.value, tmp_path, None, "not a regular file (a directory)")


def test_file_is_not_utf8(tmp_path):
    path = tmp_path / "arm.yaml"
    path.write_bytes(b"name: \xff\xfe\n")
    with pytest.raises(ArmError) as info:
        load_arm(path)
    check(info.value, path, None, "cannot read the file")


@pytest.mark.parametrize("text", [
    "name: [unclosed\n",
    "name: a1\n  chain: x\n: y\n",
    "chain:\n\t- {type: joint}\n",
    "? [a, b]\n: 1\n",  # an unhashable key
])
def test_file_is_not_valid_yaml(tmp_path, text):
    err, path = load_error(tmp_path, text)
    assert type(err) is ArmError
    assert err.source == str(path) and err.field is None
    assert str(err).startswith(f"{path}: not valid YAML: ")


@pytest.mark.parametrize(("text", "line"), [
    ("name: a1\nchain: *nowhere\n", 2),
    ("chain: &c [1, *c]\n", 1),  # a recursive structure
])
def test_anchors_and_aliases_are_refused_naming_the_line(tmp_path, text, line):
    err, path = load_error(tmp_path, text)
    assert type(err) is ArmError and err.field == "chain"
    assert f"(line {line}): anchors and aliases are not accepted" in str(err)


@pytest.mark.parametrize(("text", "kind"), [
    ("- name: a1\n- chain: []\n", "got list"),
    ("just a string\n", "got str 'just a string'"),
    ("42\n", "got int 42"),
    ("", "got nothing"),
    ("# only a comment\n", "got nothing"),
])
def test_top_level_not_a_mapping(tmp_path, text, kind):
    expect(tmp_path, text, None, "must be a mapping", kind)


# ---- valid descriptions ---------------------------------------------------------------------


def test_adam_loads():
    arm = load_arm(ADAM)
    assert arm.name == "adam"
    assert arm.coordinates == ("theta1", "theta2", "theta4", "dy3", "dz3", "dy5", "dz5")
    assert arm.joint_names == ("theta1", "theta2", "theta4")
    assert arm.deflection_names == ("dy3", "dz3", "dy5", "dz5")
    assert [link.name for link in arm.elastic_links] == ["link3", "link5"]
    assert arm.gravity == (-9.81, 0.0, 0.0)
    assert arm.base_angle == pytest.approx(math.pi, abs=1e-15)
    assert arm.source == str(ADAM)
    link3 = arm.chain[3]
    assert isinstance(link3, ElasticLink)
    assert (link3.length, link3.elastic_length, link3.tip_mass) == (0.5, 0.359, 0.7)
    assert link3.EI == (("y", 288.1), ("z", 288.1)) and link3.GJ == 224.32
    assert load_arm(str(ADAM)) == arm


def test_fixed_angle_deg_is_radians():
    joint6 = load_arm(ADAM).chain[7]
    assert isinstance(joint6, Joint) and joint6.name == "joint6"
    assert joint6.fixed_angle == pytest.approx(math.pi / 2, rel=0, abs=1e-15)
    assert not joint6.is_coordinate


@pytest.mark.parametrize(("deg", "rad"), [(90, math.pi / 2), (-45, -math.pi / 4), (0, 0.0),
                                          (180.0, math.pi)])
def test_fixed_angle_deg_conversion(tmp_path, deg, rad):
    arm = load_arm(write(tmp_path, edited((("chain", 2, "fixed_angle_deg"), deg))))
    assert arm.chain[2].fixed_angle == pytest.approx(rad, rel=0, abs=1e-15)
    assert arm.joint_names == ("theta1",)


@pytest.mark.parametrize(("edits", "names"), [
    ((), ("dy_link1", "dz_link1")),
    (((("chain", 1, "bending"), ["z"]),), ("dz_link1",)),
    (((("chain", 1, "bending"), ["z", "y"]),), ("dz_link1", "dy_link1")),
    (((("chain", 1, "twist"), True), (("chain", 1, "GJ"), 50.0)),
     ("dy_link1", "dz_link1", "tw_link1")),
    (((("chain", 1, "bending"), []), (("chain", 1, "twist"), True), (("chain", 1, "GJ"), 50.0)),
     ("tw_link1",)),
])
def test_default_deflection_names(tmp_path, edits, names):
    arm = load_arm(write(tmp_path, edited(*edits)))
    assert arm.chain[1].deflections == names
    assert arm.coordinates == ("theta1", "theta2", *names, "dy2", "dz2")


def test_EI_as_a_mapping(tmp_path):
    arm = load_arm(write(tmp_path, edited((("chain", 1, "EI"), {"z": 200.0, "y": 100.0}))))
    link = arm.chain[1]
    assert link.EI == (("y", 100.0), ("z", 200.0))
    assert link.flexural_rigidity("y") == 100.0 and link.flexural_rigidity("z") == 200.0


def test_EI_mapping_needs_only_the_bending_directions(tmp_path):
    data = edited((("chain", 1, "bending"), ["z"]), (("chain", 1, "EI"), {"z": 50}))
    assert load_arm(write(tmp_path, data)).chain[1].EI == (("z", 50.0),)


def test_EI_as_a_number_applies_to_every_direction(tmp_path):
    link = load_arm(write(tmp_path, base_arm())).chain[1]
    assert link.EI == (("y", 288.1), ("z", 288.1))


# ---- fingerprint ----------------------------------------------------------------------------


def _relaid(text: str) -> str:
    """ADAM's text without comments, in another layout and with keys in another order."""
    return yaml.safe_dump(yaml.safe_load(text), sort_keys=True, default_flow_style=True,
                          width=60, indent=4)


def test_fingerprint_ignores_layout(tmp_path):
    text = ADAM.read_text(encoding="utf-8")
    reference = load_arm(ADAM).fingerprint()
    no_comments = "\n".join(line.split(" #")[0].rstrip() for line in text.splitlines()
                            if not line.lstrip().startswith("#"))
    assert "#" not in no_comments
    spaced = text.replace(": ", ":    ").replace("\n", "\n\n")
    reordered = text.replace("{type: joint, name: theta1, axis: [0, 1, 0], drive_inertia: 0.1}",
                             "{drive_inertia: 0.10, axis: [0.0, 1.0, 0], name: theta1, "
                             "type: joint}")
    assert reordered != text
    variants = {"no_comments": no_comments, "spaced": spaced, "reordered": reordered,
                "relaid": _relaid(text)}
    for name, variant in variants.items():
        arm = load_arm(write(tmp_path, variant, f"{name}.yaml"))
        assert arm.fingerprint() == reference, name
        assert arm.source != str(ADAM)


@pytest.mark.parametrize(("old", "new"), [
    ("tip_mass: 0.7 ", "tip_mass: 0.71 "),
    ("EI: 100.8", "EI: 100.9"),
    ("elastic_length: 0.359", "elastic_length: 0.36"),
    ("drive_inertia: 0.05", "drive_inertia: 0.06"),
    ("fixed_angle_deg: 90", "fixed_angle_deg: 89"),
    ("translation: [0.125, 0.0, 0.0]", "translation: [0.126, 0.0, 0.0]"),
    ("gravity: [-9.81, 0.0, 0.0]", "gravity: [-9.80, 0.0, 0.0]"),
])
def test_fingerprint_changes_with_a_number(tmp_path, old, new):
    text = ADAM.read_text(encoding="utf-8")
    assert text.count(old) == 1
    changed = load_arm(write(tmp_path, text.replace(old, new)))
    assert changed.fingerprint() != load_arm(ADAM).fingerprint()


def test_exponent_numbers_without_dot_are_numbers(tmp_path):
    """PyYAML alone reads ``2.881e2`` / ``3e-1`` as strings; descriptions read them as numbers."""
    text = ADAM.read_text().replace("EI: 288.1", "EI: 2.881e2")
    text = text.replace("elastic_length: 0.359", "elastic_length: 359e-3")
    path = tmp_path / "exp.yaml"
    path.write_text(text)
    link = load_arm(path).elastic_links[0]
    assert link.flexural_rigidity("y") == pytest.approx(288.1)
    assert link.elastic_length == pytest.approx(0.359)


def test_fingerprint_covers_the_mechanics_only():
    """Tuning gains or editing the task must not invalidate a cached derivation."""
    import yaml as _yaml

    data = _yaml.safe_load(ADAM.read_text())
    base = arm_from_dict(data).fingerprint()
    data["controller"]["K_fp"] = 0.8
    data["task"]["constraint"] = "y - 0.4"
    data["description"] = "another text"
    assert arm_from_dict(data).fingerprint() == base
    data["chain"][3]["tip_mass"] = 0.71
    assert arm_from_dict(data).fingerprint() != base
    assert arm_from_dict(data).description == "another text"
