"""The emitted C built for a microcontroller: a Cortex-M4F (single-precision FPU) with
``arm-none-eabi-gcc``, where that toolchain is on PATH, for the manifest's record of the
code size and each function's stack use (``-fstack-usage``).

The build is the strict flags (with ``-Wdouble-promotion -Wfloat-conversion`` for single
precision) and ``-Werror``, so a warning is a failed build, recorded as such. What is
recorded depends only on the source and the compiler (its version line is recorded beside),
never on the machine or the time.
"""

from __future__ import annotations

import shutil
import subprocess
import tempfile
from pathlib import Path
from typing import Any

#: The compiler, and the flags of the Cortex-M4F build.
COMPILER = "arm-none-eabi-gcc"
CPU_FLAGS = ("-mcpu=cortex-m4", "-mthumb", "-mfloat-abi=hard", "-mfpu=fpv4-sp-d16", "-Os")
WARNING_FLAGS = ("-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic")
SINGLE_WARNINGS = ("-Wdouble-promotion", "-Wfloat-conversion")
#: Seconds a build may take.
TIMEOUT = 120


def build_flags(single: bool) -> tuple[str, ...]:
    """The flags of the Cortex-M4F build of code in single (or double) precision."""
    return WARNING_FLAGS + (SINGLE_WARNINGS if single else ()) + CPU_FLAGS


def cortex_m4f_report(source: str, headers: dict[str, str], single: bool,
                      compiler: str | None = None) -> dict[str, Any] | None:
    """Compile ``source`` (with ``headers``: file name -> text) for a Cortex-M4F; None where
    ``arm-none-eabi-gcc`` is not on PATH. Returns ``compiler`` (its version line),
    ``flags``, and either ``text_bytes``, ``data_bytes``, ``bss_bytes`` and
    ``stack_bytes`` (function -> bytes of its frame, all static) or ``error`` (the
    compiler's first message line: a warning or error)."""
    cc = compiler or shutil.which(COMPILER)
    if cc is None:
        return None
    size_tool = shutil.which(Path(cc).name.replace("gcc", "size"))
    version = subprocess.run([cc, "--version"], capture_output=True, text=True,
                             timeout=TIMEOUT).stdout.splitlines()
    flags = build_flags(single)
    report: dict[str, Any] = {"compiler": version[0] if version else COMPILER,
                              "flags": list(flags)}
    with tempfile.TemporaryDirectory(prefix="modelgen-mcu-") as tmp:
        work = Path(tmp)
        (work / "unit.c").write_text(source)
        for name, text in headers.items():
            (work / name).write_text(text)
        result = subprocess.run([cc, *flags, "-fstack-usage", "-c", "-o", "unit.o", "unit.c"],
                                cwd=work, capture_output=True, text=True, timeout=TIMEOUT)
        if result.returncode != 0 or result.stderr.strip():
            lines = (result.stderr.strip() or "failed").splitlines()
            report["error"] = lines[0].replace(str(work), ".")
            return report
        report["stack_bytes"] = _stack_usage((work / "unit.su").read_text())
        if size_tool is not None:
            report.update(_sizes(size_tool, work / "unit.o"))
    return report


def _stack_usage(text: str) -> dict[str, int]:
    """``-fstack-usage`` lines (``file:line:col:function<TAB>bytes<TAB>kind``) as function ->
    bytes (the largest where a name repeats)."""
    out: dict[str, int] = {}
    for line in text.splitlines()[:10_000]:
        parts = line.split("\t")
        if len(parts) < 2 or not parts[1].isdigit():
            continue
        name = parts[0].rsplit(":", 1)[-1]
        out[name] = max(out.get(name, 0), int(parts[1]))
    return dict(sorted(out.items()))


def _sizes(size_tool: str, obj: Path) -> dict[str, int]:
    """The object's section sizes in bytes (Berkeley format: text, data, bss)."""
    result = subprocess.run([size_tool, "-B", str(obj)], capture_output=True, text=True,
                            timeout=TIMEOUT)
    lines = result.stdout.splitlines()
    if result.returncode != 0 or len(lines) < 2:
        return {}
    text, data, bss = (int(x) for x in lines[1].split()[:3])
    return {"text_bytes": text, "data_bytes": data, "bss_bytes": bss}
