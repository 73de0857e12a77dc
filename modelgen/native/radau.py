"""The plant's Radau IIA integrator as real C (:file:`radau_iia.c` beside this module),
configured for one plant by a small generated header (:func:`config_header`).

The integrator is one C file that compiles, lints and steps through like any other: every
number and name that depends on the plant (its sizes, the work sizes and names of its
generated functions, the entry points' prefix) and the method's coefficients come from
``radau_iia_config.h``. A plant library's source is CasADi's generated functions followed by
:func:`integrator_source` (the header's text, then the C file's), one translation unit.
"""

from __future__ import annotations

import functools
import math
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

#: The integrator's C source.
RADAU_SOURCE = Path(__file__).resolve().parent / "radau_iia.c"
#: The name of its generated configuration header.
CONFIG_HEADER = "radau_iia_config.h"
_IDENTIFIER = re.compile(r"[A-Za-z_][A-Za-z0-9_]{0,63}")


@functools.lru_cache(maxsize=1)
def radau_coefficients() -> dict[str, Any]:
    """The numbers of the 3-stage Radau IIA method (order 5) as the integrator uses them:
    nodes ``c1``, ``c2`` (c3 = 1); the real eigenvalue ``gamma`` and the complex pair
    ``alpha`` +- i ``beta`` of A^-1; ``t`` (3, 3) with ``T^-1 A^-1 T = [gamma 0 0; 0 alpha
    -beta; 0 beta alpha]`` and ``ti`` = T^-1; ``dd`` (3,), the weights of the error estimate
    ``(gamma/h I - J)^-1 (f(y0) + sum dd_i Z_i / h)`` (the embedded order-3 formula with
    b0 = 1/gamma, Hairer and Wanner IV.8)."""
    s6 = math.sqrt(6.0)
    A = np.array([[(88 - 7 * s6) / 360, (296 - 169 * s6) / 1800, (-2 + 3 * s6) / 225],
                  [(296 + 169 * s6) / 1800, (88 + 7 * s6) / 360, (-2 - 3 * s6) / 225],
                  [(16 - s6) / 36, (16 + s6) / 36, 1 / 9]])
    c = np.array([(4 - s6) / 10, (4 + s6) / 10, 1.0])
    inverse = np.linalg.inv(A)
    values, vectors = np.linalg.eig(inverse)
    real, pair = int(np.argmin(np.abs(values.imag))), int(np.argmin(values.imag))
    v1, v2 = vectors[:, real] / vectors[2, real], vectors[:, pair] / vectors[2, pair]
    t = np.column_stack([v1.real, v2.real, v2.imag])  # last row [1, 1, 0], as in RADAU5
    gamma0 = 1.0 / values[real].real
    b_hat = np.linalg.solve(np.vstack([np.ones(3), c, c ** 2]), [1 - gamma0, 0.5, 1 / 3])
    dd = (b_hat - A[2]) @ inverse / gamma0
    return {"c1": c[0], "c2": c[1], "gamma": values[real].real, "alpha": values[pair].real,
            "beta": -values[pair].imag, "t": t, "ti": np.linalg.inv(t), "dd": dd}


def config_header(prefix: str, *, nx: int, nq: int, n_parameters: int,
                  functions: Mapping[str, ca.Function], second_order: bool = False) -> str:
    """The configuration header of the integrator for a plant of ``nx`` states, the first
    ``nq`` the coordinates, and ``n_parameters`` parameters, calling the generated
    ``functions`` ``{"rhs": (x, p) -> dx/dt, "jac": (x, p) -> dense df/dx, "sense": (q, p) ->
    (position, f_n)}`` (by their names); entry points ``<prefix>_...``. ``second_order``:
    ``x = [q; v]`` with ``dq/dt = v`` (``nx = 2 nq``), whose Newton systems the integrator
    reduces to the velocities (half the size). Raises ``ValueError`` for a name that is not a
    C identifier or sizes that do not fit."""
    names = {key: functions[key].name() for key in ("rhs", "jac", "sense")}
    for name in (prefix, *names.values()):
        if not _IDENTIFIER.fullmatch(name):
            raise ValueError(f"not a C identifier: {name[:70]!r}")
    sizes = [int(n) for n in (nx, nq, n_parameters)]
    if not (sizes[0] >= 1 and 0 <= sizes[1] <= sizes[0] and sizes[2] >= 1) \
            or (second_order and sizes[0] != 2 * sizes[1]):
        raise ValueError(f"bad integrator sizes nx={nx}, nq={nq}, n_parameters={n_parameters}"
                         f"{' (second order)' if second_order else ''}")
    k = radau_coefficients()

    def number(value: float) -> str:
        value = float(value)
        if not math.isfinite(value):
            raise ValueError("a coefficient of the method is not finite")
        return repr(value)

    def row(values: Any) -> str:
        return "{ " + ", ".join(number(v) for v in values) + " }"

    fs = list(functions.values())
    work = {"ARG": max(int(f.sz_arg()) for f in fs), "RES": max(int(f.sz_res()) for f in fs),
            "IW": max(int(f.sz_iw()) for f in fs), "W": max(int(f.sz_w()) for f in fs)}
    lines = [
        f"/* {CONFIG_HEADER}: the integrator's configuration for the plant {prefix}, generated",
        " * by modelgen (do not edit). */",
        "#define MG_RADAU_CONFIGURED 1",
        f"#define MG_PREFIX {prefix}",
        f"#define MG_FN_RHS {names['rhs']}",
        f"#define MG_FN_JAC {names['jac']}",
        f"#define MG_FN_SENSE {names['sense']}",
        f"#define MG_NX {sizes[0]}          /* states */",
        f"#define MG_NQ {sizes[1]}          /* coordinates (the first MG_NQ states) */",
        f"#define MG_NP {sizes[2]}          /* parameters */",
        f"#define MG_SECOND_ORDER {1 if second_order else 0} /* x = [q; v] with q' = v */",
        *(f"#define MG_SZ_{key} {value}" for key, value in work.items()),
        f"#define MG_C1 {number(k['c1'])}",
        f"#define MG_C2 {number(k['c2'])}",
        f"#define MG_GAMMA {number(k['gamma'])}",
        f"#define MG_ALPHA {number(k['alpha'])}",
        f"#define MG_BETA {number(k['beta'])}",
        f"#define MG_DD {row(k['dd'])}",
        "#define MG_T { " + ", ".join(row(r) for r in k["t"]) + " }",
        "#define MG_TI { " + ", ".join(row(r) for r in k["ti"]) + " }",
    ]
    return "\n".join(lines) + "\n"


def integrator_source(prefix: str, *, nx: int, nq: int, n_parameters: int,
                      functions: Mapping[str, ca.Function], second_order: bool = False) -> str:
    """The integrator's C for one plant, as one text: :func:`config_header` (same arguments)
    followed by :data:`RADAU_SOURCE`, ready to follow the generated functions in a plant
    library's source."""
    header = config_header(prefix, nx=nx, nq=nq, n_parameters=n_parameters,
                           functions=functions, second_order=second_order)
    return header + "\n" + RADAU_SOURCE.read_text()
