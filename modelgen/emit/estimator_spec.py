"""The emitted estimator (:mod:`modelgen.control.estimator`) beside the step: its program
(:func:`~modelgen.control.estimator_program.estimator_program`) printed for a target and laid
out by the target's ``estimator.*`` templates (:func:`estimator_files`). An arm whose
``sensors:`` section lists no strain gauge gets none.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import TYPE_CHECKING, Any

import jinja2
import sympy as sp

from ..control.estimator import ESTIMATOR_STATUS, EstimatorDesign, design_estimator
from ..control.estimator_program import EstimatorProgram, estimator_program
from ..model.fields.strain import uncovered_gauges
from ..model.measurement import force_program
from ..program import Program
from .target_kinds import Target
from .targets import TargetConfig, target_config

if TYPE_CHECKING:  # pragma: no cover
    from ..control.law import ControlLaw

log = logging.getLogger(__name__)

#: The templates' folder (the package's, as :mod:`modelgen.emit` uses).
TEMPLATES = Path(__file__).resolve().parent.parent / "templates"
#: The templates of each target and the files they become (``{prefix}``: the arm's name).
ESTIMATOR_FILES = {
    "c": (("estimator.h.jinja", "{prefix}_estimator.h"),
          ("estimator.c.jinja", "{prefix}_estimator.c")),
    "python": (("estimator.py.jinja", "{prefix}_estimator.py"),),
}
#: How a local is assigned in each target.
_LET = {"c": "const double {name} = {code};", "python": "{name} = {code}"}


def has_estimator(law: ControlLaw) -> bool:
    """Whether ``law``'s arm gets an emitted estimator: its sensors list a strain gauge and
    the links' fields give every gauge's strain (a gauge on a massless rod in the beam field
    is not covered: then no estimator, and a warning)."""
    arm = law.model.arm
    if not arm.sensors.strain_gauges:
        return False
    uncovered = uncovered_gauges(arm)
    if uncovered:
        log.warning("no estimator emitted: the gauges %s are on massless rods in the beam "
                    "field, whose strain the measurement model does not cover",
                    ", ".join(uncovered))
    return not uncovered


#: The last estimators built, by what they are built from (emitting C and then Python builds
#: one once); at most :data:`_CACHE_SIZE`.
_CACHE: dict[tuple, tuple[EstimatorDesign, EstimatorProgram]] = {}
_CACHE_SIZE = 4


def build_estimator(law: ControlLaw, kind: str | None = None
                    ) -> tuple[EstimatorDesign, EstimatorProgram]:
    """The design and program of ``law``'s estimator (``kind`` default the arm's)."""
    arm = law.model.arm
    key = (arm.fingerprint(), repr(arm.sensors), repr(sorted(arm.task.nominal.items())),
           float(law.gains.period), str(law.constraint), kind)
    if key not in _CACHE:
        design = design_estimator(law, kind)
        force = force_program(arm, design.force_normal)
        while len(_CACHE) >= _CACHE_SIZE:
            _CACHE.pop(next(iter(_CACHE)))
        _CACHE[key] = (design, estimator_program(design, force))
    return _CACHE[key]


def _lines(program: Program, storage: dict[sp.Symbol, str], cfg: TargetConfig,
           let: str) -> tuple[list[str], Any]:
    """The program's assignments as lines under their section headings, and the printer."""
    storage = {**storage, **{s: program.names.get(s, s.name) for s, _ in program.assignments}}
    printer = cfg.printer(storage)
    lines: list[str] = []
    current = ""
    for symbol, expr in program.assignments:
        section = program.sections.get(symbol, "")
        if section and section != current:
            lines.extend(cfg.section(section))
        current = section
        lines.append(let.format(name=storage[symbol], code=printer.doprint(expr)))
    return lines, printer


def estimator_context(law: ControlLaw, target: Target) -> dict[str, Any]:
    """What the estimator templates of ``target`` lay out."""
    cfg = target_config(target)
    design, ep = build_estimator(law)
    prefix = law.model.arm.name
    storage: dict[sp.Symbol, str] = {}
    for group, symbols in ep.inputs.items():
        storage.update({s: f"{cfg.member('inputs', group)}[{i}]"
                        for i, s in enumerate(symbols)})
    for group, symbols in ep.state.items():
        if group == "started":
            storage[symbols[0]] = cfg.member("state", "started")
        else:
            storage.update({s: f"{cfg.member('state', group)}[{i}]"
                            for i, s in enumerate(symbols)})
    let = _LET[cfg.name]
    lines, printer = _lines(ep.program, storage, cfg, let)
    outputs = ep.program.outputs
    writes, state_writes, n = [], [], 0
    for name in ("theta", "theta_dot", "e", "e_dot", "f_n"):
        for i, expr in enumerate(outputs[name]):
            local = f"out_{n}"
            n += 1
            lines.append(let.format(name=local, code=printer.doprint(expr)))
            index = "" if name == "f_n" else f"[{i}]"
            writes.append((cfg.member("outputs", name) + index, local))
    for name, source in (("theta", "theta"), ("theta_dot", "theta_dot"), ("x", "x_next")):
        for i, expr in enumerate(outputs[source]):
            local = f"out_{n}"
            n += 1
            lines.append(let.format(name=local, code=printer.doprint(expr)))
            state_writes.append((f"{cfg.member('state', name)}[{i}]", local))
    t = cfg.text
    sizes = {"NJ": len(design.joints), "NE": len(design.deflections),
             "NG": len(design.gauges), "NF": len(design.force_axes),
             "NS": len(ep.state["x"])}
    return {
        "prefix": prefix, "P": prefix.upper(), "sizes": sizes, "lines": lines,
        "writes": writes, "state_writes": state_writes,
        "ok": printer.doprint(outputs["ok"][0]),
        "flags": [(f"{prefix.upper()}_ESTIMATOR_STATUS_GAUGE_RANGE" if cfg.name == "c"
                   else "ESTIMATOR_GAUGE_RANGE", printer.doprint(outputs["gauge_range"][0])),
                  (f"{prefix.upper()}_ESTIMATOR_STATUS_INNOVATION" if cfg.name == "c"
                   else "ESTIMATOR_INNOVATION", printer.doprint(outputs["innovation"][0]))],
        "status": [(name, value, t(doc)) for name, value, doc in ESTIMATOR_STATUS],
        "kind": design.kind, "ops": len(ep.program.assignments),
        "joints": [t(j) for j in design.joints], "deflections": [t(e) for e in design.deflections],
        "gauges": [t(g) for g in design.gauges],
        "force_axes": ["xyz"[a] for a in design.force_axes],
        "encoders": [t(e.joint) for e in law.model.arm.sensors.encoders],
        "rate_cutoff": f"{law.model.arm.sensors.rate_cutoff:g}",
        "grid": [t(design.joints[j]) for j in design.grid_joints],
        "points": len(design.exponents),
    }


def estimator_files(law: ControlLaw, target: Target) -> list[tuple[str, str]]:
    """``(name, text)`` of each estimator file for ``target`` (none without gauges)."""
    if not has_estimator(law):
        return []
    env = jinja2.Environment(
        loader=jinja2.FileSystemLoader(TEMPLATES / target_config(target).template_dir),
        undefined=jinja2.StrictUndefined, trim_blocks=True, lstrip_blocks=True,
        keep_trailing_newline=True, autoescape=False)
    context = estimator_context(law, target)
    return [(pattern.format(prefix=context["prefix"]),
             env.get_template(template).render(**context))
            for template, pattern in ESTIMATOR_FILES[target.value]]
