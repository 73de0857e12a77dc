"""The control law's step in C for benchmarks/emitted.py: the emitted ADAM step in double
(``generated/adam/c``, run-time parameters), its fixed-parameter build (``-DADAM_FIXED_PARAMS``
on files emitted with the benchmark's gains into the temporary folder, so that its constants
are CasADi's) and single precision (``modelgen emit --precision single``, written to the
temporary folder) beside CasADi's code generation of the same law
(:func:`modelgen.control.casadi_step.casadi_step`, its gains constants), each in a tight loop
of ``emitted_law_driver.c`` compiled with ``-O2``; each step is in one executable with
CasADi's function, the two alternating repeat by repeat."""

from __future__ import annotations

import os
import subprocess
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

LAW_DRIVER = Path(__file__).resolve().parent / "emitted_law_driver.c"
FIXED_MACRO = "ADAM_FIXED_PARAMS"  # the emitted step's fixed-parameter build


def run_law(law: Any, values: dict[str, str], c_dir: Path, work: Path, cc: str,
            iterations: int, repeat: int, c_array: Callable[[Sequence[float]], str]
            ) -> tuple[dict[str, list[float]], dict[str, np.ndarray], str]:
    """Per-repeat ns/call of ``double_step``, ``fixed_step``, ``single_step`` and
    ``casadi_law`` (all its repeats; ``casadi_law_<step>`` those beside each step), their
    commands at the operating point (``check_*``), and the double build's compile command
    (the temporary folder shown as TMP). ``law`` carries the benchmark's gains (CasADi's
    constants); ``values`` fills the driver's placeholders."""
    import casadi

    from modelgen.control.casadi_step import casadi_step
    from modelgen.emit import Target, emit

    gen = casadi.CodeGenerator("casadi_law.c", {"with_header": True})
    gen.add(casadi_step(law).function)
    gen.generate(str(work) + os.sep)
    single_dir, fixed_dir = work / "single", work / "fixed"
    emit(law, Target.C, single_dir, precision="single")
    emit(law, Target.C, fixed_dir)
    casadi = ["-DWITH_CASADI", str(work / "casadi_law.c")]
    times: dict[str, list[float]] = {}
    checks: dict[str, np.ndarray] = {}
    shown = ""
    for name, real, folder, extra in (
            ("double_step", "double", c_dir, casadi),
            ("fixed_step", "double", fixed_dir, [f"-D{FIXED_MACRO}", *casadi]),
            ("single_step", "float", single_dir, casadi)):
        source = LAW_DRIVER.read_text().replace("@NAME@", name)
        for key, value in values.items():
            source = source.replace(f"@{key}@", value)
        driver = work / f"law_{name}.c"
        driver.write_text(source)
        exe = work / f"law_{name}"
        cmd = [cc, "-O2", "-std=c99", f"-DMG_REAL={real}", "-I", str(folder), "-I", str(work),
               "-o", str(exe), str(driver), str(folder / "adam_controller.c"), *extra, "-lm"]
        result = subprocess.run(cmd, capture_output=True, text=True, check=False)
        if result.returncode != 0:
            raise SystemExit(f"compiling the law driver failed:\n{' '.join(cmd)}\n"
                             f"{result.stderr}")
        run = subprocess.run([str(exe), str(iterations), str(repeat)], capture_output=True,
                             text=True, check=True)
        for line in run.stdout.splitlines():
            key, *numbers = line.split()
            if key.startswith("check_"):
                checks[key] = np.array([float(v) for v in numbers])
            else:
                times.setdefault(key, []).append(float(numbers[0]))
                if key == "casadi_law":  # alternating with this step in its executable
                    times.setdefault(f"casadi_law_{name}", []).append(float(numbers[0]))
        if name == "double_step":
            shown = " ".join(Path(c).name if i == 0 else c for i, c in enumerate(cmd))
            shown = shown.replace(str(work), "TMP").replace(str(c_dir), "generated/adam/c")
    return times, checks, shown
