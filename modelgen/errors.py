"""Errors raised by modelgen for bad user input."""

from __future__ import annotations

import os
import stat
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


#: The largest user file modelgen reads [bytes]: arm, experiments, flex and URDF files are a
#: few kilobytes; anything larger is refused rather than parsed.
MAX_FILE_BYTES = 1024 * 1024


def read_user_file(path: str | Path, error: type[FieldError], *,
                   max_bytes: int = MAX_FILE_BYTES) -> str:
    """The text (UTF-8) of a file the user named, at most ``max_bytes`` bytes (default
    :data:`MAX_FILE_BYTES`, for descriptions).

    Only a regular file is read: a FIFO, a device or a directory is refused without blocking
    (opened non-blocking, checked on the open descriptor). A missing, unreadable, too large or
    non-UTF-8 file raises ``error`` naming it (never an OSError traceback)."""
    source = str(path)
    try:
        info = os.stat(path)
    except FileNotFoundError:
        raise error("file not found", source=source) from None
    except (OSError, ValueError) as exc:
        raise error(f"cannot read the file ({exc})", source=source) from None
    if not stat.S_ISREG(info.st_mode):
        raise error(f"not a regular file ({_file_kind(info.st_mode)}); give the path of a "
                    "file", source=source)
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_NOCTTY", 0)
    try:
        fd = os.open(path, flags)
    except FileNotFoundError:
        raise error("file not found", source=source) from None
    except OSError as exc:
        raise error(f"cannot read the file ({exc})", source=source) from None
    try:
        mode = os.fstat(fd).st_mode
        if not stat.S_ISREG(mode):  # replaced between the stat and the open
            raise error(f"not a regular file ({_file_kind(mode)}); give the path of a file",
                        source=source)
        chunks: list[bytes] = []
        size = 0
        while size <= max_bytes:
            chunk = os.read(fd, max_bytes + 1 - size)
            if not chunk:
                break
            chunks.append(chunk)
            size += len(chunk)
    except OSError as exc:
        raise error(f"cannot read the file ({exc})", source=source) from None
    finally:
        os.close(fd)
    if size > max_bytes:
        what = "; a description is a few kilobytes" if max_bytes == MAX_FILE_BYTES else ""
        raise error(f"file too large (more than {max_bytes // 1024} KiB){what}",
                    source=source)
    try:
        return b"".join(chunks).decode("utf-8")
    except UnicodeDecodeError as exc:
        raise error(f"cannot read the file (not UTF-8 text: {exc})", source=source) from None


def _file_kind(mode: int) -> str:
    kinds = ((stat.S_ISDIR, "a directory"), (stat.S_ISFIFO, "a FIFO"),
             (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
             (stat.S_ISSOCK, "a socket"))
    return next((name for test, name in kinds if test(mode)), "a special file")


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


class SimulationError(ModelgenError, RuntimeError):
    """A closed-loop run could not be completed: the plant's integrator gave up (a state or its
    derivative not finite, too many steps within a sample). The message names the arm, the
    sample time [s] and the integrator's reason; a ``RuntimeError`` too, as it was before."""


class SingularMassMatrixError(ModelgenError):
    """The mass matrix is singular: some coordinate moves no inertia (no mass, no rotary
    inertia, no drive inertia), so its acceleration is undetermined. ``coordinates`` names
    them."""

    def __init__(self, message: str, coordinates: tuple[str, ...] = ()):
        self.coordinates = tuple(coordinates)
        super().__init__(message)
