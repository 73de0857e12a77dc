"""Targets as data: a printer, the storage conventions, statement forms and templates.

Adding a language adds one :class:`TargetConfig` here and one template folder; nothing else
branches on the language.
"""

from __future__ import annotations

import enum
import re
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import sympy as sp

from ..errors import ModelgenError
from .printers import CPrinter, PythonPrinter, _float_literal
from .spec import EmissionSpec, FunctionSpec


@dataclass(frozen=True)
class TargetConfig:
    """How one language is written."""

    name: str
    printer: type[CPrinter] | type[PythonPrinter]
    template_dir: str
    files: tuple[tuple[str, str], ...]          # (template, output name with {prefix})
    access: str                                 # "{record}->{member}" or "{record}.{member}"
    params_in_state: str                        # how the step reaches parameters
    let: str                                    # a local assignment
    store: str                                  # writing a computed value
    comment: str                                # line comment prefix
    inf: str
    param_check: str                            # a parameter {op} 0 and below +inf (so finite)

    def member(self, record: str, member: str) -> str:
        return self.access.format(record=record, member=member)

    def text(self, value: str) -> str:
        """``value`` escaped for any comment or docstring of this language (the printer's
        escape): what templates place as free text."""
        return self.printer.text(value)


C = TargetConfig(
    name="c", printer=CPrinter, template_dir="c",
    files=(("header.h.jinja", "{prefix}_controller.h"),
           ("source.c.jinja", "{prefix}_controller.c"),
           ("Makefile.jinja", "Makefile")),
    access="{record}->{member}", params_in_state="state->params.{member}",
    let="const double {name} = {code};", store="{target} = {code};", comment="/*", inf="HUGE_VAL",
    param_check="{x} {op} 0.0 && {x} < HUGE_VAL")

PYTHON = TargetConfig(
    name="python", printer=PythonPrinter, template_dir="python",
    files=(("module.py.jinja", "{prefix}_controller.py"),),
    access="{record}.{member}", params_in_state="state.params.{member}",
    let="{name} = {code}", store="{target} = {code}", comment="#", inf="inf",
    param_check="{x} {op} 0.0 and {x} < inf")


class Target(enum.Enum):
    """The languages modelgen emits."""

    C = "c"
    PYTHON = "python"

    @property
    def config(self) -> TargetConfig:
        return {Target.C: C, Target.PYTHON: PYTHON}[self]


def _storage(groups: dict[str, list[sp.Symbol]], record: Callable[[str], str]
             ) -> dict[sp.Symbol, str]:
    """Map each symbol (``theta[0]`` or ``f_n``) to ``<record access>`` + its index."""
    out = {}
    for group, symbols in groups.items():
        for s in symbols:
            index = s.name[len(group):]  # "[0]" or ""
            out[s] = record(group) + index
    return out


def _literal(value: float, cfg: TargetConfig) -> str:
    if value == float("inf"):
        return cfg.inf
    return _float_literal(value)


_IDENTIFIER = re.compile(r"[A-Za-z][A-Za-z0-9_]*\Z")


def escaped_texts(spec: EmissionSpec, cfg: TargetConfig) -> EmissionSpec:
    """``spec`` with every free text (arm name, coordinate names, constraint, law, the docs of
    members, functions and statuses) passed through ``cfg.text``: the spec the templates
    see, so whatever they place in a comment or docstring is escaped."""
    t = cfg.text

    def names(values: tuple[str, ...]) -> tuple[str, ...]:
        return tuple(t(v) for v in values)

    def members(values: tuple[Any, ...]) -> tuple[Any, ...]:
        return tuple(replace(m, doc=t(m.doc)) for m in values)

    return replace(
        spec, arm=t(spec.arm), coordinates=names(spec.coordinates), joints=names(spec.joints),
        deflections=names(spec.deflections), free_joints=names(spec.free_joints),
        free_deflections=names(spec.free_deflections), constraint=t(spec.constraint),
        law=t(spec.law), params=members(spec.params), state=members(spec.state),
        inputs=members(spec.inputs), outputs=members(spec.outputs),
        functions=members(spec.functions),
        status=tuple((name, value, t(doc)) for name, value, doc in spec.status))


def render_context(spec: EmissionSpec, target: Target) -> dict[str, Any]:
    """The printed lines and names the templates of ``target`` lay out."""
    cfg = target.config
    if not _IDENTIFIER.match(spec.prefix):
        raise ModelgenError(f"the emitted names' prefix {spec.prefix!r} is not an identifier")
    storage: dict[sp.Symbol, str] = {}
    storage.update(_storage(spec.step_inputs, lambda g: cfg.member("inputs", g)))
    storage.update(_storage(spec.step_state, lambda g: cfg.member("state", g)))
    storage.update(_storage(spec.step_params, lambda g: cfg.params_in_state.format(member=g)))
    printer = cfg.printer(storage)
    step_lines = [cfg.let.format(name=s.name, code=printer.doprint(e))
                  for s, e in spec.step.assignments]
    locals_: list[str] = []
    output_writes: list[tuple[str, str]] = []
    state_writes: list[tuple[str, str]] = []
    flags: list[tuple[int, str]] = []
    for name, exprs in spec.step.outputs.items():
        if name.startswith("flag_"):
            flags.append((int(name[5:]), printer.doprint(exprs[0])))
            continue
        for i, e in enumerate(exprs):
            local = f"{name}_{i}"
            step_lines.append(cfg.let.format(name=local, code=printer.doprint(e)))
            locals_.append(local)
            if name.startswith("next_"):
                group = name[5:]
                scalar = len(spec.step_state[group]) == 1 and "[" not in \
                    spec.step_state[group][0].name
                target_name = cfg.member("state", group) + ("" if scalar else f"[{i}]")
                state_writes.append((target_name, local))
            else:
                output_writes.append((cfg.member("outputs", name) + f"[{i}]", local))
    input_checks = [storage[s] for group in spec.step_inputs.values() for s in group]
    param_checks = [cfg.param_check.format(x=storage[s], op=spec.param_rules[group])
                    for group, symbols in spec.step_params.items() for s in symbols]
    bound_checks = [printer.doprint(b) for b in spec.input_bounds]
    functions = [_function_context(f, cfg) for f in spec.functions]
    texts = escaped_texts(spec, cfg)
    defaults = [(m, [_literal(v, cfg) for v in m.defaults]) for m in texts.params]
    return {
        "spec": texts, "P": spec.prefix.upper(), "prefix": spec.prefix,
        "step_lines": step_lines, "step_ops": spec.step.operation_count(),
        "flags": flags, "locals": locals_, "output_writes": output_writes,
        "state_writes": state_writes, "input_checks": input_checks,
        "param_checks": param_checks, "bound_checks": bound_checks,
        "functions": functions, "param_defaults": defaults,
        "comment": cfg.comment,
    }


def _function_context(f: FunctionSpec, cfg: TargetConfig) -> dict[str, Any]:
    defined = {s for s, _ in f.program.assignments}
    used = set().union(*(e.free_symbols for _, e in f.program.assignments),
                       *(x.free_symbols for v in f.program.outputs.values() for x in v))
    storage: dict[sp.Symbol, str] = {}
    for symbol in used - defined:
        group = symbol.name.split("[")[0]
        storage[symbol] = symbol.name if group in ("q", "theta") else \
            cfg.member("params", symbol.name)
    printer = cfg.printer(storage)
    lines = [cfg.let.format(name=s.name, code=printer.doprint(e))
             for s, e in f.program.assignments]
    writes = [(f"{f.output}[{i}]", printer.doprint(e))
              for i, e in enumerate(f.program.outputs[f.output])]
    return {"name": f.name, "doc": cfg.text(f.doc), "args": f.args, "output": f.output,
            "shape": f.shape, "size": f.size, "lines": lines, "writes": writes,
            "ops": f.program.operation_count()}
