"""Targets as data: a printer, the storage conventions, statement forms and templates.

Adding a language adds one :class:`TargetConfig` here and one template folder; nothing else
branches on the language.
"""

from __future__ import annotations

import math
import re
import textwrap
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import sympy as sp

from ..errors import ModelgenError
from ..program import Clamp, Program
from .printers import CPrinter, PythonPrinter, _float_literal, single_literal
from .spec import EmissionSpec, FunctionSpec, Member, SpecError
from .target_kinds import PRECISIONS, Target, check_precision


@dataclass(frozen=True)
class TargetConfig:
    """How one language is written."""

    name: str
    printer: type[CPrinter] | type[PythonPrinter]
    template_dir: str
    files: tuple[tuple[str, str], ...]          # (template, name with {prefix}, {unit})
    access: str                                 # "{record}->{member}" or "{record}.{member}"
    params_in_state: str                        # how the step reaches parameters
    let: str                                    # a local assignment
    store: str                                  # writing a computed value
    comment: str                                # line comment prefix
    inf: str
    param_check: str                            # a parameter finite and {op} 0
    status_macro: str                           # a status bit by name: {P}, {name}
    heading: tuple[str, str, str]               # section comment: first, further lines, end
    check_files: tuple[tuple[str, str], ...] = ()  # the test vectors and their check
    #: a sine and cosine of one argument computed together: the pair ({name}, {code}) and
    #: each part ({pair}); None where the language has no such helper
    sincos: tuple[str, str, str] | None = None
    #: the test that {x} is finite as one comparison of its bits (joined by ``&`` into one
    #: pass without branches); None where the language tests finiteness otherwise
    finite_bits: str | None = None
    #: the bit test that {x} is not NaN (of a clamp's argument: its result is then finite)
    not_nan_bits: str | None = None

    def section(self, text: str, width: int = 88) -> list[str]:
        """The comment lines of a section heading ``text`` (wrapped, then escaped)."""
        first, more, end = self.heading
        lines = textwrap.wrap(text, width) or [""]
        out = [(first if i == 0 else more) + self.text(line) for i, line in enumerate(lines)]
        out[-1] += end
        return out

    def member(self, record: str, member: str) -> str:
        return self.access.format(record=record, member=member)

    def text(self, value: str) -> str:
        """``value`` escaped for any comment or docstring of this language (the printer's
        escape): what templates place as free text."""
        return self.printer.text(value)


C = TargetConfig(
    name="c", printer=CPrinter, template_dir="c",
    files=(("header.h.jinja", "{prefix}_{unit}.h"),
           ("source.c.jinja", "{prefix}_{unit}.c"),
           ("Makefile.jinja", "Makefile")),
    access="{record}->{member}", params_in_state="mg_params->{member}",
    let="const {real} {name} = {code};", store="{target} = {code};", comment="/*",
    inf="HUGE_VAL", param_check="mg_finite({x}) && {x} {op} {zero}",
    status_macro="{P}_STATUS_{name}",
    heading=("/* ---- ", " *      ", " */"),
    check_files=(("test_vectors.h.jinja", "{prefix}_test_vectors.h"),
                 ("check.c.jinja", "{prefix}_check.c")),
    sincos=("const mg_sincos_pair {name} = mg_sincos({code});", "{pair}.s", "{pair}.c"),
    finite_bits="(mg_bits({x}) & MG_MAGNITUDE) < MG_EXPONENT",
    not_nan_bits="(mg_bits({x}) & MG_MAGNITUDE) <= MG_EXPONENT")

PYTHON = TargetConfig(
    name="python", printer=PythonPrinter, template_dir="python",
    files=(("module.py.jinja", "{prefix}_{unit}.py"),),
    access="{record}.{member}", params_in_state="state.params.{member}",
    let="{name} = {code}", store="{target} = {code}", comment="#", inf="inf",
    param_check="{x} {op} {zero} and {x} < inf", status_macro="STATUS_{name}",
    heading=("# ---- ", "#      ", ""))


def target_config(target: Target) -> TargetConfig:
    """How ``target``'s language is written."""
    return {Target.C: C, Target.PYTHON: PYTHON}[target]


def _storage(members: tuple[Member, ...], record: Callable[[str], str]
             ) -> dict[sp.Symbol, str]:
    """Map each member's symbols to ``<record access>`` (a scalar) or with its index."""
    out = {}
    for m in members:
        base = record(m.name)
        if m.size is None:
            out[m.symbols[0]] = base
        else:
            out.update({s: f"{base}[{i}]" for i, s in enumerate(m.symbols)})
    return out


def _program_lines(program: Program, storage: dict[sp.Symbol, str], cfg: TargetConfig,
                   single: bool = False, headings: bool = True) -> tuple[list[str], Any]:
    """The assignments of ``program`` as lines (with their section headings) and the printer
    (which prints an assigned symbol by its name, a landmark's readable one if it has it)."""
    storage = {**storage, **{s: program.names.get(s, s.name) for s, _ in program.assignments}}
    printer = _printer(cfg, storage, single)
    pairs = _sincos_arguments(program) if cfg.sincos else {}
    taken = set(storage.values())
    pair_names: dict[sp.Expr, str] = {}
    lines: list[str] = []
    current = ""
    for symbol, expr in program.assignments:
        section = program.sections.get(symbol, "")
        if headings and section and section != current:
            lines.extend(cfg.section(section))
        current = section
        code = None
        if isinstance(expr, (sp.sin, sp.cos)) and expr.args[0] in pairs:
            arg = expr.args[0]
            if arg not in pair_names:  # the pair where its first part is assigned
                name = _fresh(f"mg_sc{len(pair_names)}", taken)
                pair_names[arg] = name
                lines.append(cfg.sincos[0].format(name=name, code=printer.doprint(arg)))
            part = cfg.sincos[1] if isinstance(expr, sp.sin) else cfg.sincos[2]
            code = part.format(pair=pair_names[arg])
        lines.append(cfg.let.format(name=storage[symbol], code=code or printer.doprint(expr),
                                    real=_real(single)))
    return lines, printer


def _sincos_arguments(program: Program) -> set[sp.Expr]:
    """The arguments whose sine and cosine are both whole assignments of ``program``: each
    pair is computed by one call (the small-angle polynomials or one ``sincos``), where
    separate calls of the two cost twice the library's argument reduction."""
    sines = {e.args[0] for _, e in program.assignments if isinstance(e, sp.sin)}
    cosines = {e.args[0] for _, e in program.assignments if isinstance(e, sp.cos)}
    return sines & cosines


def _fresh(name: str, taken: set[str]) -> str:
    while name in taken:
        name += "_"
    taken.add(name)
    return name


def _printer(cfg: TargetConfig, storage: dict[sp.Symbol, str], single: bool) -> Any:
    return cfg.printer(storage, single=True) if single else cfg.printer(storage)


def _real(single: bool) -> str:
    return PRECISIONS["single" if single else "double"]


def _literal(value: float, cfg: TargetConfig, single: bool = False) -> str:
    if value == float("inf"):
        return cfg.inf
    return single_literal(value) if single else _float_literal(value)


_IDENTIFIER = re.compile(r"[A-Za-z][A-Za-z0-9_]*\Z")
#: C99 guarantees 31 significant initial characters of an external name (5.2.4.1).
C_NAME_LIMIT = 31


def external_names(spec: EmissionSpec, prefix: str | None = None) -> list[str]:
    """The names of the emitted C's functions with external linkage, with ``prefix`` (by
    default the spec's)."""
    p = spec.prefix if prefix is None else prefix
    names = [f"{p}_controller_init", f"{p}_controller_step"] if spec.controller else []
    return names + [f"{p}_{f.name}" for f in spec.functions]


def c_prefix(spec: EmissionSpec) -> str:
    """The prefix of the emitted C's names: the spec's where its external names are distinct
    in their first :data:`C_NAME_LIMIT` characters, else shortened until every external name
    fits in them (its trailing underscores dropped). Raises :class:`ModelgenError` where no
    prefix of one letter or more fits."""
    names = external_names(spec)
    if len({n[:C_NAME_LIMIT] for n in names}) == len(names):
        return spec.prefix
    longest = max(len(n) for n in names) - len(spec.prefix)
    prefix = spec.prefix[:max(0, C_NAME_LIMIT - longest)].rstrip("_")
    if not prefix:
        raise ModelgenError(f"the emitted C's names cannot be made distinct in "
                            f"{C_NAME_LIMIT} characters (the longest function name leaves "
                            "no room for a prefix)")
    return prefix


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


def render_context(spec: EmissionSpec, target: Target, precision: str = "double"
                   ) -> dict[str, Any]:
    """The printed lines and names the templates of ``target`` lay out, every real in
    ``precision`` (``double``, or ``single``: C only)."""
    cfg = target_config(target)
    single = check_precision(precision, target)
    if not _IDENTIFIER.match(spec.prefix):
        raise ModelgenError(f"the emitted names' prefix {spec.prefix!r} is not an identifier")
    if spec.controller:
        _check_defaults(spec)
    storage: dict[sp.Symbol, str] = {}
    storage.update(_storage(spec.inputs, lambda g: cfg.member("inputs", g)))
    storage.update(_storage(spec.state, lambda g: cfg.member("state", g)))
    storage.update(_storage(spec.params, lambda g: cfg.params_in_state.format(member=g)))
    body = _step_body(spec, storage, cfg, single)
    fixed = None
    if spec.controller and cfg.name == "c":
        # the fixed-parameter build's body: the emitted parameters folded in (module text)
        values = {sym: float(v) for m in spec.params
                  for sym, v in zip(m.symbols, m.defaults, strict=True)}
        fixed = _step_body(replace(spec, step=spec.step.with_values(values)), storage, cfg,
                           single)
        if fixed["writes"] != body["writes"]:  # pragma: no cover - the same outputs and state
            raise SpecError("the fixed-parameter step writes other values")
        fixed = {k: v for k, v in fixed.items() if k in ("lines", "flags", "checks")}
    printer = body["printer"]
    finite = cfg.printer.finite
    input_checks = [finite(storage[s]) for m in spec.inputs for s in m.symbols]
    zero = _literal(0.0, cfg, single)
    one = _literal(1.0, cfg, single)
    param_checks = [cfg.param_check.format(x=storage[s], op=spec.param_rules[m.name],
                                           zero=zero)
                    for m in spec.params for s in m.symbols]
    bound_checks = [printer.doprint(b) for b in spec.input_bounds]
    fast_checks = _fast_input_checks(spec, storage, printer) if cfg.name == "c" else []
    functions = [_function_context(f, cfg, single) for f in spec.functions]
    texts = escaped_texts(spec, cfg)
    defaults = [(m, [_literal(v, cfg, single) for v in m.defaults]) for m in texts.params]
    output_writes, state_writes = body["writes"]
    return {
        "spec": texts, "P": spec.prefix.upper(), "prefix": spec.prefix,
        "step_lines": body["lines"], "step_ops": spec.step.operation_count(),
        "flags": body["flags"], "output_checks": body["checks"],
        "fixed_step": fixed, "output_writes": output_writes,
        "state_writes": state_writes, "input_checks": input_checks,
        "param_checks": param_checks, "bound_checks": bound_checks,
        "fast_checks": fast_checks,
        "functions": functions, "param_defaults": defaults,
        "comment": cfg.comment, "controller": spec.controller, "unit": spec.unit,
        "real": _real(single), "single": single, "zero": zero, "one": one,
        "precision": precision, "fixed_macro": f"{spec.prefix.upper()}_FIXED_PARAMS",
        "fixed_params": [f".{m.name} = {{{', '.join(values)}}}" if m.size is not None
                         else f".{m.name} = {values[0]}" for m, values in defaults],
    }


def _step_body(spec: EmissionSpec, storage: dict[sp.Symbol, str], cfg: TargetConfig,
               single: bool) -> dict[str, Any]:
    """The printed body of ``spec``'s step: its ``lines`` (the assignments and the outputs'
    locals), the status ``flags`` (macro, condition), the outputs' finiteness ``checks`` and
    the ``writes`` (to the outputs, to the state)."""
    lines, printer = _program_lines(spec.step, storage, cfg, single=single)
    lines.extend(cfg.section("outputs and the next state"))
    locals_, output_writes, state_writes = _output_lines(spec, cfg, printer, lines,
                                                         _real(single))
    macros = {value: cfg.status_macro.format(P=spec.prefix.upper(), name=name)
              for name, value, _ in spec.status}
    flags = [(macros[int(name[5:])], printer.doprint(exprs[0]))
             for name, exprs in spec.step.outputs.items() if name.startswith("flag_")]
    if cfg.finite_bits is None or cfg.not_nan_bits is None:
        checks = [cfg.printer.finite(local) for local, _ in locals_]
    else:
        checks = _output_bit_checks(spec, locals_, printer, cfg)
    return {"lines": lines, "flags": flags, "checks": checks,
            "writes": (output_writes, state_writes), "printer": printer}


def _output_bit_checks(spec: EmissionSpec, locals_: list[tuple[str, sp.Expr]], printer: Any,
                       cfg: TargetConfig) -> list[str]:
    """The C step's one pass over its results, true exactly when no output is infinite or
    NaN: every output finite, except those finite by their form (:func:`_always_finite`) and
    clamp results; every clamp's argument not NaN (``mg_clamp`` has no NaN rule of its own;
    its limits are finite, so its result is then finite), except an argument that is a sum of
    outputs tested finite (never NaN: a sum of finite numbers at worst overflows)."""
    values = dict(spec.step.assignments)
    if any(f.program.assignments and any(e.has(Clamp) for _, e in f.program.assignments)
           for f in spec.functions):  # pragma: no cover - no model function limits a value
        raise SpecError("a model function clamps a value: its NaN would not be tested")
    finite = [(local, e) for local, e in locals_
              if not (isinstance(values.get(e, e), Clamp) or _always_finite(values.get(e, e)))]
    tested = {e for _, e in finite}
    checks: dict[str, None] = {}
    for _, expr in spec.step.assignments:
        for clamp in sorted(expr.atoms(Clamp), key=str):
            x = clamp.args[0]
            total = values.get(x, x)
            if not (isinstance(total, sp.Add) and all(t in tested for t in total.args)):
                checks[cfg.not_nan_bits.format(x=printer.doprint(x))] = None
    checks.update((cfg.finite_bits.format(x=local), None) for local, _ in finite)
    return list(checks)


def _always_finite(expr: sp.Expr) -> bool:
    """Whether ``expr`` is finite whatever its symbols: a finite number, or a piecewise
    choice between finite numbers (a flag)."""
    if isinstance(expr, sp.Piecewise):
        return all(_always_finite(arg.expr) for arg in expr.args)
    return bool(expr.is_Number) and bool(expr.is_finite)


def _check_defaults(spec: EmissionSpec) -> None:
    """Raise :class:`ModelgenError` where a parameter's default (the value the C step's
    fixed-parameter build computes with, unchecked at run time) is not finite or breaks its
    range rule (``>`` or ``>=`` 0), as the step's run-time check would refuse it."""
    for m in spec.params:
        rule = spec.param_rules[m.name]
        for v in m.defaults:
            if not (math.isfinite(v) and (v > 0.0 if rule == ">" else v >= 0.0)):
                raise ModelgenError(f"parameter {m.name}: default {v!r} is not finite and "
                                    f"{rule} 0")


def _fast_input_checks(spec: EmissionSpec, storage: dict[sp.Symbol, str], printer: Any
                       ) -> list[str]:
    """The C step's one pass over its inputs, true exactly when every input is finite and
    every input bound holds (the parameters already checked finite and in range): a bound
    ``|x| <= limit`` (a positive finite limit) as one unsigned comparison of the bits,
    ``(bits(x) & magnitude) <= bits(limit)``, which also fails for an infinite or NaN ``x``
    (their magnitude bits exceed every finite number's); the other inputs by ``mg_finite``,
    the other bounds as printed. Only where it fails does the step work out which of
    NOT_FINITE and IMPLAUSIBLE_INPUT it is (the checks in their documented order)."""
    inputs = {s for m in spec.inputs for s in m.symbols}
    params = {s for m in spec.params for s in m.symbols}
    fast: list[str] = []
    bitwise: set[sp.Symbol] = set()
    rest: list[str] = []
    for bound in spec.input_bounds:
        lhs = bound.lhs if isinstance(bound, sp.LessThan) else None
        if (isinstance(lhs, sp.Abs) and lhs.args[0] in inputs and bound.rhs in params):
            x = lhs.args[0]
            fast.append(f"(mg_bits({storage[x]}) & MG_MAGNITUDE) <= mg_bits("
                        f"{storage[bound.rhs]})")
            bitwise.add(x)
        else:
            rest.append(printer.doprint(bound))
    finite = [printer.finite(storage[s]) for m in spec.inputs for s in m.symbols
              if s not in bitwise]
    return finite + fast + rest


def _output_lines(spec: EmissionSpec, cfg: TargetConfig, printer: Any, lines: list[str],
                  real: str) -> tuple[list[tuple[str, sp.Expr]], list[tuple[str, str]],
                                      list[tuple[str, str]]]:
    """Append a local per output and next-state value to ``lines`` (none where the step
    already computes it under that name); the locals (each with its expression) and their
    writes to outputs and state."""
    named = set(spec.step.names.values())
    scalar_state = {m.name for m in spec.state if m.size is None}
    locals_: list[tuple[str, sp.Expr]] = []
    output_writes: list[tuple[str, str]] = []
    state_writes: list[tuple[str, str]] = []
    for name, exprs in spec.step.outputs.items():
        if name.startswith("flag_"):
            continue
        for i, e in enumerate(exprs):
            local = f"{name}_{i}"
            code = printer.doprint(e)
            if code != local:
                if local in named:
                    raise SpecError(f"the step names another value {local!r}")
                lines.append(cfg.let.format(name=local, code=code, real=real))
            locals_.append((local, e))
            if name.startswith("next_"):
                group = name[5:]
                index = "" if group in scalar_state else f"[{i}]"
                state_writes.append((cfg.member("state", group) + index, local))
            else:
                output_writes.append((cfg.member("outputs", name) + f"[{i}]", local))
    return locals_, output_writes, state_writes


def _function_context(f: FunctionSpec, cfg: TargetConfig, single: bool) -> dict[str, Any]:
    storage: dict[sp.Symbol, str] = {}
    for arg, members in f.arg_members.items():
        if arg == "params":
            storage.update(_storage(members, lambda g: cfg.member("params", g)))
        else:
            storage.update(_storage(members, lambda g, arg=arg: arg))
    lines, printer = _program_lines(f.program, storage, cfg, single=single, headings=False)
    writes = [(f"{f.output}[{i}]", printer.doprint(e))
              for i, e in enumerate(f.program.outputs[f.output])]
    check = None if f.check is None else printer.doprint(f.program.outputs[f.check][0])
    return {"name": f.name, "doc": cfg.text(f.doc), "args": f.args, "output": f.output,
            "shape": f.shape, "size": f.size, "lines": lines, "writes": writes,
            "ops": f.program.operation_count(), "check": check,
            "check_doc": cfg.text(f.check_doc)}
