"""The emitted C's sine and cosine (``mg_sincos``, ``mg_sin``, ``mg_cos`` of
generated/adam/c/adam_controller.c: Taylor polynomials below 0.1 rad, an inline reduction by
pi/2 and fdlibm's kernel polynomials up to MG_TRIG_REDUCED, the C library beyond) against a
50-digit reference (mpmath) in units in the last place, and against the C library: random
arguments over the whole range, the doubles next to k pi/2 (where the reduction cancels most),
the branch boundaries, and infinities and NaN (NaN out, as the library gives)."""

from __future__ import annotations

import struct
import subprocess

import mpmath
import numpy as np
import pytest
from helpers import GOLDEN, NEEDS_CC

from modelgen.compile import compiler

#: Fed the arguments as hexadecimal bits on standard input; prints, per argument, the bits of
#: mg_sincos's sine and cosine, of mg_sin, mg_cos, and of the C library's sin and cos.
DRIVER = r"""
#include <stdio.h>
#include "adam_controller.c"

static unsigned long long b(double x) { return (unsigned long long)mg_bits(x); }

int main(void)
{
    unsigned long long u;
    while (scanf("%llx", &u) == 1) {
        double x;
        mg_sincos_pair p;
        memcpy(&x, &u, sizeof x);
        p = mg_sincos(x);
        printf("%llx %llx %llx %llx %llx %llx\n", b(p.s), b(p.c), b(mg_sin(x)), b(mg_cos(x)),
               b(sin(x)), b(cos(x)));
    }
    return 0;
}
"""


def _bits(x: float) -> str:
    return format(struct.unpack("<Q", struct.pack("<d", x))[0], "x")


def _double(h: str) -> float:
    return struct.unpack("<d", struct.pack("<Q", int(h, 16)))[0]


def _arguments(rng: np.random.Generator) -> list[float]:
    xs = list(rng.uniform(-100.0, 100.0, 3000)) + list(rng.uniform(-0.1, 0.1, 300))
    xs += list(rng.uniform(-2 * np.pi, 2 * np.pi, 1000))
    xs += list(10.0 ** rng.uniform(-8, 5, 300) * rng.choice([-1.0, 1.0], 300))
    mpmath.mp.dps = 50
    for k in range(1, 64):  # the doubles around k pi/2 below 100
        near = float(k * mpmath.pi / 2)
        for d in range(-2, 3):
            x = near
            for _ in range(abs(d)):
                x = np.nextafter(x, np.inf if d > 0 else -np.inf)
            xs += [x, -x]
    for edge in (0.1, 100.0, np.pi / 4, 0.0):
        xs += [edge, -edge, np.nextafter(edge, 0.0), np.nextafter(edge, 1e9),
               -np.nextafter(edge, 0.0)]
    return [float(x) for x in xs]


def _ulps(got: float, exact: mpmath.mpf) -> float:
    """|got - exact| in units in the last place of the exact value (as a double)."""
    return float(abs(mpmath.mpf(got) - exact) / mpmath.mpf(float(np.spacing(abs(float(exact))))))


@pytest.mark.slow
@NEEDS_CC
def test_emitted_sine_and_cosine_are_within_one_ulp_and_flag_nan(tmp_path):
    cc = compiler()
    (tmp_path / "trig.c").write_text(DRIVER)
    exe = tmp_path / "trig"
    subprocess.run([cc, "-std=c99", "-O2", "-I", str(GOLDEN / "c"), "-o", str(exe),
                    str(tmp_path / "trig.c"), "-lm"], check=True, capture_output=True)
    xs = _arguments(np.random.default_rng(25))
    special = [float("inf"), float("-inf"), float("nan"), 1e300, -1e10]
    run = subprocess.run([str(exe)], input="\n".join(_bits(x) for x in xs + special),
                         capture_output=True, text=True, check=True)
    rows = [[_double(h) for h in line.split()] for line in run.stdout.splitlines()]
    assert len(rows) == len(xs) + len(special)
    mpmath.mp.dps = 50
    worst = {"reduced": 0.0, "taylor": 0.0, "libm": 0.0}
    for x, (s, c, s1, c1, ls, lc) in zip(xs, rows, strict=False):
        assert (s, c) == (s1, c1) or (np.isnan(s) and np.isnan(s1))  # one function
        es, ec = mpmath.sin(mpmath.mpf(x)), mpmath.cos(mpmath.mpf(x))
        err = max(_ulps(s, es), _ulps(c, ec))
        part = "taylor" if abs(x) < 0.1 else "reduced" if abs(x) < 100 else "libm"
        worst[part] = max(worst[part], err)
        # and beside the C library: at most one ulp apart (both near-correctly rounded)
        assert abs(s - ls) <= np.spacing(abs(ls)) and abs(c - lc) <= np.spacing(abs(lc)), x
    assert worst["reduced"] <= 1.0, worst
    assert worst["taylor"] <= 1.0, worst
    for x, (s, c, _, _, ls, lc) in zip(special, rows[len(xs):], strict=True):
        if not np.isfinite(x):  # infinite or NaN in: NaN out, as the library's
            assert np.isnan(s) and np.isnan(c), x
        else:  # beyond MG_TRIG_REDUCED: the library itself
            assert (s, c) == (ls, lc), x
