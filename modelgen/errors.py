"""Errors raised by modelgen for bad user input."""

from __future__ import annotations


class ModelgenError(Exception):
    """Base class of every error modelgen raises for bad input."""


class ArmError(ModelgenError):
    """An arm description is invalid.

    The message names the file, the field path (e.g. ``chain[3].EI``) and the problem.
    """

    def __init__(self, problem: str, *, source: str | None = None, field: str | None = None):
        self.source = source
        self.field = field
        self.problem = problem
        where = ": ".join(part for part in (source, field) if part)
        super().__init__(f"{where}: {problem}" if where else problem)


class ConstraintError(ModelgenError):
    """A constraint expression or a decomposition request is invalid."""


class ExperimentError(ModelgenError):
    """An experiment description is invalid.

    The message names the file, the field path (e.g. ``experiments.y.wall.stiffness``) and the
    problem.
    """

    def __init__(self, problem: str, *, source: str | None = None, field: str | None = None):
        self.source = source
        self.field = field
        self.problem = problem
        where = ": ".join(part for part in (source, field) if part)
        super().__init__(f"{where}: {problem}" if where else problem)
