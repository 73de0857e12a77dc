"""The C of the shipped test vectors: what ``<arm>_test_vectors.h`` and ``<arm>_check.c``
lay out (:mod:`modelgen.emit.vectors` computes the cases). The vectors are ``double`` arrays
whatever the emitted precision; the check converts inputs to the emitted type and compares
in double."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .printers import _float_literal, c_comment_text
from .spec import EmissionSpec
from .vectors import Vectors


def _c_number(value: float) -> str:
    if math.isnan(value):
        return "NAN"
    if math.isinf(value):
        return "HUGE_VAL" if value > 0 else "-HUGE_VAL"
    return _float_literal(float(f"{value:.10g}"))


def _array(name: str, values: np.ndarray) -> dict[str, Any]:
    rows = ["{" + ", ".join(_c_number(v) for v in row) + "}" for row in values]
    return {"name": name, "size": values.shape[1], "rows": rows}


def check_context(spec: EmissionSpec, vectors: Vectors, prefix: str) -> dict[str, Any]:
    """The names and arrays the templates ``test_vectors.h`` and ``check.c`` lay out: the
    arrays (C name, row size, rows as initialisers), what the check copies into the records
    (``sets``: target, array, size or None for a scalar) and compares (``compares``: the
    value, array, size, label), the model functions' calls for a model-only emission."""
    tv = f"{prefix}_tv"

    def cname(key: str) -> str:
        return f"{tv}_" + key.replace(".", "_")

    arrays = [_array(cname(k), v) for k, v in vectors.arrays.items()]
    context: dict[str, Any] = {
        "tv": tv, "arrays": arrays, "cases": [c_comment_text(n) for n in vectors.names],
        "n_cases": len(vectors.names), "tolerance_double": repr(vectors.tolerance_double),
        "tolerance_single": repr(vectors.tolerance_single)}
    if spec.controller:
        sets, compares = [], []
        for record, members, key in (("in", spec.inputs, "in"), ("st", spec.state, "state")):
            for m in members:
                sets.append((f"{record}.{m.name}", cname(f"{key}.{m.name}"), m.size))
        for m in spec.outputs:
            compares.append((f"out.{m.name}", cname(f"want.{m.name}"), m.size, m.name))
        for m in spec.state:
            compares.append((f"st.{m.name}", cname(f"next.{m.name}"), m.size,
                             f"next {m.name}"))
        context.update(sets=sets, compares=compares, status=cname("status"))
    else:
        calls = []
        for f in spec.functions:
            args = [(a, n, cname(f"arg.{a}")) for a, n in f.args]
            calls.append({"name": f.name, "args": args, "output": f.output, "size": f.size,
                          "want": cname(f"want.{f.name}"), "ret": cname(f"ret.{f.name}")})
        context.update(calls=calls, arg_sizes=sorted({n for f in spec.functions
                                                       for _, n in f.args}))
    return context
