"""The README's Python: every ```python block runs as written (from a folder holding the
repository's ``arms``), so a documented call that fails is a failing test."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from modelgen.model import catalogue

README = Path(__file__).resolve().parents[1] / "README.md"


def python_blocks(text: str) -> list[str]:
    """The code of every ```python fenced block of ``text``, in order."""
    return re.findall(r"^```python\n(.*?)^```", text, flags=re.S | re.M)


def test_readme_has_python() -> None:
    blocks = python_blocks(README.read_text())
    assert blocks and "nominal=task.nominal" in blocks[0]


@pytest.mark.slow
@pytest.mark.parametrize("index", range(len(python_blocks(README.read_text()))))
def test_readme_python_runs(index: int, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                            capsys: pytest.CaptureFixture) -> None:
    """Reproducer: ``decompose(model, wall, settings=arm.task)`` raised AttributeError (the
    arm's TaskSettings was not the class decompose expected)."""
    (tmp_path / "arms").symlink_to(catalogue.ARMS_DIR)
    monkeypatch.chdir(tmp_path)
    code = python_blocks(README.read_text())[index]
    exec(compile(code, f"README.md python block {index + 1}", "exec"), {"__name__": "readme"})
    if 'emit(pipe.law, "c", "out/c")' in code:
        assert (tmp_path / "out" / "c" / "adam_controller.c").is_file()
