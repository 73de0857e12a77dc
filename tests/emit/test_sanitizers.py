"""The emitted C of ADAM under AddressSanitizer and UndefinedBehaviorSanitizer: 10,000 random,
near-singular, boundary, huge, NaN and infinite inputs and bad parameter records
(tests/data/sanitize_adam.c) with no sanitizer report, no non-finite output with status >= 0
and the step's refusal statuses where its contract says."""

from __future__ import annotations

import os
import re
import subprocess
from pathlib import Path

import pytest

from modelgen.compile import compiler

ROOT = Path(__file__).resolve().parents[2]
GOLDEN = ROOT / "generated" / "adam" / "c"
HARNESS = Path(__file__).resolve().parents[1] / "data" / "sanitize_adam.c"
FLAGS = ("-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-fsanitize=address,undefined",
         "-fno-sanitize-recover=all", "-g")
ENV = {**os.environ, "ASAN_OPTIONS": "abort_on_error=0:halt_on_error=1:detect_leaks=1",
       "UBSAN_OPTIONS": "print_stacktrace=1:halt_on_error=1"}


def _sanitizers_link(tmp: Path) -> bool:
    """Whether a trivial program compiles and links with the sanitizer flags."""
    cc = compiler()
    if cc is None:
        return False
    source = tmp / "trivial.c"
    source.write_text("int main(void) { return 0; }\n")
    result = subprocess.run([cc, *FLAGS, "-o", str(tmp / "trivial"), str(source)],
                            capture_output=True, text=True)
    return result.returncode == 0


@pytest.fixture(scope="module")
def harness(tmp_path_factory) -> Path:
    tmp = tmp_path_factory.mktemp("sanitizers")
    if not _sanitizers_link(tmp):
        pytest.skip("the C compiler cannot build with -fsanitize=address,undefined here")
    exe = tmp / "sanitize_adam"
    result = subprocess.run([compiler(), *FLAGS, f"-I{GOLDEN}", "-o", str(exe), str(HARNESS),
                             str(GOLDEN / "adam_controller.c"), "-lm"],
                            capture_output=True, text=True)
    assert result.returncode == 0 and result.stderr == "", result.stderr
    return exe


@pytest.mark.slow
def test_emitted_c_is_clean_under_address_and_undefined_sanitizers(harness: Path) -> None:
    result = subprocess.run([str(harness)], capture_output=True, text=True, env=ENV,
                            timeout=120)
    assert result.stderr == "", result.stderr  # no sanitizer report
    assert result.returncode == 0, result.stdout
    summary = re.search(r"samples (\d+) ok (\d+) damped (\d+) not_finite (\d+) "
                        r"bad_parameter (\d+) implausible (\d+) failures (\d+)", result.stdout)
    assert summary, result.stdout
    samples, ok, damped, not_finite, bad, implausible, failures = map(int, summary.groups())
    assert samples == 10_000 and failures == 0
    assert ok + not_finite + bad + implausible == samples
    # every path was taken: nominal and damped steps and each refusal
    assert min(ok, damped, not_finite, bad, implausible) > 100, result.stdout
