"""The units of the controller's gains: one table (:data:`modelgen.emit.law_spec.PARAM_UNITS`)
gives them to the emitted C header and the emitted Python, and docs/arm-format.md documents
the same. The header used to give K_p in 1/s where the docs (and Eq. 14) say 1/s^2."""

from __future__ import annotations

import re

import pytest
from helpers import ADAM, GOLDEN, ROOT

from modelgen.emit import Target, build_spec, render
from modelgen.emit.law_spec import PARAM_UNITS
from modelgen.pipeline import build_pipeline


def documented_units() -> dict[str, str]:
    """Key -> unit from the controller table of docs/arm-format.md (``–`` as ``-``, ``²`` as
    ``^2``; a row of two keys, ``G_r``, ``K_sv``, gives one unit each)."""
    text = (ROOT / "docs" / "arm-format.md").read_text(encoding="utf-8")
    table = text[text.index("| key | per | unit | bounds | default |"):]
    table = table[:table.index("\n\n")]
    units: dict[str, str] = {}
    for row in table.splitlines()[2:]:
        keys, _, unit = (cell.strip() for cell in row.strip("|").split("|")[:3])
        names = re.findall(r"`(\w+)`", keys)
        unit = re.sub(r"\s*\(.*\)$", "", unit).replace("–", "-").replace("²", "^2")
        values = [u.strip() for u in unit.split(",")] if len(names) > 1 else [unit]
        if unit and len(values) == len(names):
            units.update(zip(names, values, strict=True))
    return units


def _comment_units(text: str, pattern: str) -> dict[str, str]:
    return {name: unit for name, unit in re.findall(pattern, text)}


@pytest.fixture(scope="module")
def emitted_with_servo_data():
    """ADAM's C header and Python module with G_r and K_sv given (so every gain is there)."""
    law = build_pipeline(ADAM, overrides={"G_r": [100, 100, 50],
                                          "K_sv": [0.02, 0.02, 0.03]}).law
    return {f.name: f.text for target in Target for f in render(build_spec(law), target)}


def test_the_docs_table_gives_every_gain_its_unit() -> None:
    documented = documented_units()
    gains = ("period", "Lambda", "K_tp", "K_ti", "K_fp", "K_fi", "K_v", "K_p",
             "singular_jacobian", "singular_coupling", "G_r", "K_sv")
    assert set(documented) == set(gains), documented
    assert {k: PARAM_UNITS[k] for k in gains} == documented
    # Eq. 14 (the target dynamics of the free deflections): K_v a rate, K_p a rate squared
    assert (documented["K_v"], documented["K_p"]) == ("1/s", "1/s^2")


@pytest.mark.slow
def test_the_emitted_header_and_python_state_the_documented_units(
        emitted_with_servo_data) -> None:
    documented = documented_units()
    header = emitted_with_servo_data["adam_controller.h"]
    params = header[header.index("typedef struct {"):header.index("} adam_params;")]
    in_c = _comment_units(params, r"double (\w+)(?:\[\d+\])?; /\* [^*\n]*\[([^\]]+)\]")
    module = emitted_with_servo_data["adam_controller.py"]
    params = module[module.index("class Params:"):module.index("class State:")]
    in_python = _comment_units(params, r"self\.(\w+) = .*  # [^#\n]*\[([^\]]+)\]")
    assert set(in_c) == set(in_python) == set(PARAM_UNITS)
    assert in_c == in_python == PARAM_UNITS
    assert {k: in_c[k] for k in documented} == documented
    # and the golden header is emitted from the same table
    golden = (GOLDEN / "c" / "adam_controller.h").read_text()
    assert "double K_p[2]; /* vibration position gain per free deflection [1/s^2]" in golden
