"""Errors raised by modelgen for bad user input."""

from __future__ import annotations

from pathlib import Path


class ModelgenError(Exception):
    """Base class of every error modelgen raises for bad input."""


class FieldError(ModelgenError):
    """A problem with one field of a file the user wrote: the message is
    ``<file>: <field path>: <problem>`` (either part left out when unknown)."""

    def __init__(self, problem: str, *, source: str | None = None, field: str | None = None):
        self.source = source
        self.field = field
        self.problem = problem
        where = ": ".join(part for part in (source, field) if part)
        super().__init__(f"{where}: {problem}" if where else problem)


def read_user_file(path: str | Path, error: type[FieldError]) -> str:
    """The text of a file the user named; a missing or unreadable file raises ``error`` naming
    it (never an OSError traceback)."""
    source = str(path)
    try:
        return Path(path).read_text(encoding="utf-8")
    except FileNotFoundError:
        raise error("file not found", source=source) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise error(f"cannot read the file ({exc})", source=source) from None


class ArmError(FieldError):
    """An arm description is invalid.

    The message names the file, the field path (e.g. ``chain[3].EI``) and the problem.
    """


class ConstraintError(ModelgenError):
    """A constraint expression or a decomposition request is invalid."""


class ExperimentError(FieldError):
    """An experiment description is invalid.

    The message names the file, the field path (e.g. ``experiments.y.wall.stiffness``) and the
    problem.
    """
