"""Helpers shared by the CLI tests."""

from __future__ import annotations

from typing import Any

from modelgen.cli import main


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
