"""Paths and helpers shared by the tests."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from modelgen.cli import main
from modelgen.emit.cbinding import compiler

#: The repository, ADAM's arm file and the golden emitted code.
ROOT = Path(__file__).resolve().parent.parent
ADAM = ROOT / "arms" / "adam.yaml"
GOLDEN = ROOT / "generated" / "adam"
#: Skip a test that compiles C where no compiler is installed.
NEEDS_CC = pytest.mark.skipif(compiler() is None, reason="no C compiler (cc/gcc) on PATH")


def cli_error(capsys: Any, *argv: Any) -> str:
    """Run ``modelgen ARGV``: it must return 2 with exactly one line on standard error,
    ``modelgen: error: ...``, and no traceback. Returns that line."""
    assert main([str(a) for a in argv]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("modelgen: error: "), err
    assert err.endswith("\n") and err.count("\n") == 1, err
    return lines[0]
