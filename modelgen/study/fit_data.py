"""Measured modal data for ``modelgen fit``: a CSV file with one row per measured mode.

Columns (docs/fit.md), in any order, each at most once:

* the posture: one column per joint, ``theta2 [deg]`` (or ``theta2 [rad]``); joints without a
  column sit at the task's nominal posture; an empty cell is the nominal angle too;
* ``f [Hz]``: the measured natural frequency (required, above 0);
* ``zeta``: its damping ratio (optional, 0 < zeta < 1; an empty cell: not measured);
* ``mode``: its rank in ascending frequency at that posture and condition (1 is the lowest);
  without it a row with a measured shape is paired with the model's mode of the largest modal
  assurance criterion (MAC), and the other rows of one posture and condition take the ranks no
  row names, in the order of their frequencies;
* ``shape <coordinate>`` (``shape dy3``): the measured mode shape's component along a
  coordinate of the model (any scale; the cells of one row together are the shape);
* ``condition``: ``locked`` (joints held, the default) or ``servo`` (the velocity servo of the
  arm file's controller in the loop).

The file is bounded (:data:`MAX_ROWS` rows, :data:`MAX_COLUMNS` columns, 1 MiB) and every cell
is validated; a problem raises :class:`FitDataError` naming the file, the row (its line in the
file) and the column.
"""

from __future__ import annotations

import csv
import hashlib
import io
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from ..errors import FieldError, read_user_file

#: The most data rows one file may have.
MAX_ROWS = 10_000
#: The most columns one file may have.
MAX_COLUMNS = 64
#: The longest cell [characters].
MAX_CELL = 100
#: The largest joint angle [deg] a posture may give.
MAX_ANGLE_DEG = 720.0
#: The conditions a mode may be measured in.
CONDITIONS = ("locked", "servo")

_SHAPE_COLUMN = re.compile(r"\s*shape\s+([A-Za-z_][A-Za-z0-9_]*)\s*\Z")
_JOINT_COLUMN = re.compile(r"\s*([A-Za-z_][A-Za-z0-9_]*)\s*\[\s*(deg|rad)\s*\]\s*\Z")
_NUMBER = re.compile(r"\s*[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?\s*\Z")


class FitDataError(FieldError):
    """A data file of a fit is not valid (``<file>: row N, column 'C': problem``)."""


@dataclass(frozen=True)
class ModalPoint:
    """One measured mode.

    Attributes
    ----------
    source : str
        The file it was read from.
    line : int
        Its line in the file (the header is line 1).
    posture : Mapping[str, float]
        The joint angles the file gives [rad] (other joints: the task's nominal posture).
    f_hz : float
        Measured natural frequency [Hz].
    zeta : float or None
        Measured damping ratio [-], None when not measured.
    mode : int or None
        Rank in ascending frequency at its posture and condition (1: the lowest), or None.
    condition : str
        ``locked`` or ``servo``.
    shape : Mapping[str, float] or None
        The measured shape's components by coordinate name, None when not measured.
    """

    source: str
    line: int
    posture: Mapping[str, float]
    f_hz: float
    zeta: float | None
    mode: int | None
    condition: str
    shape: Mapping[str, float] | None = None

    @property
    def where(self) -> str:
        return f"{self.source}: row {self.line}"


@dataclass(frozen=True)
class ModalData:
    """The rows of one data file and its SHA-256 (hex, of the file's bytes as read)."""

    source: str
    sha256: str
    points: tuple[ModalPoint, ...]


def _fail(source: str, line: int | None, column: str | None, problem: str) -> FitDataError:
    where = ", ".join(part for part in (
        f"row {line}" if line is not None else None,
        f"column {column!r}" if column is not None else None) if part)
    return FitDataError(problem, source=source, field=where or None)


def _columns(header: Sequence[str], joints: Sequence[str], source: str,
             coordinates: Sequence[str] | None) -> dict[str, tuple[int, str]]:
    """Column role -> (index, header text); roles ``f``, ``zeta``, ``mode``, ``condition``,
    ``joint:<name>`` and ``shape:<coordinate>``."""
    if len(header) > MAX_COLUMNS:
        raise _fail(source, 1, None, f"{len(header)} columns; at most {MAX_COLUMNS}")
    roles: dict[str, tuple[int, str]] = {}
    for i, text in enumerate(header):
        name = text.strip()
        if len(name) > MAX_CELL:
            raise _fail(source, 1, name[:40] + "...", "the column name is too long")
        plain = name.lower().replace(" ", "")
        match = _JOINT_COLUMN.match(name)
        shape = _SHAPE_COLUMN.match(name)
        if shape and coordinates is not None and shape.group(1) not in coordinates:
            raise _fail(source, 1, name, f"{shape.group(1)!r} is not a coordinate of the "
                        f"model ({', '.join(coordinates)})")
        if shape:
            role = f"shape:{shape.group(1)}"
        elif plain == "f[hz]":
            role = "f"
        elif plain in ("zeta", "mode", "condition"):
            role = plain
        elif match and match.group(1) in joints:
            role = f"joint:{match.group(1)}"
        elif plain in ("t[s]", "time[s]", "time"):
            raise _fail(source, 1, name, "a time series: give --experiment NAME (the run it "
                        "records) to fit it; without it the fit takes modal data (one row per "
                        "measured mode)")
        elif match:
            raise _fail(source, 1, name, f"{match.group(1)!r} is not a joint of the arm "
                        f"({', '.join(joints)})")
        else:
            raise _fail(source, 1, name, "unknown column; expected 'f [Hz]', 'zeta', 'mode', "
                        "'condition', 'shape <coordinate>' or a joint angle such as "
                        "'theta2 [deg]'")
        if role in roles:
            raise _fail(source, 1, name, f"given twice (also column {roles[role][0] + 1})")
        roles[role] = (i, name)
    if "f" not in roles:
        raise _fail(source, 1, None, "no column 'f [Hz]' (the measured frequencies)")
    return roles


def _number(text: str, source: str, line: int, column: str) -> float:
    if not _NUMBER.match(text):
        raise _fail(source, line, column, f"{text.strip()[:40]!r} is not a number")
    value = float(text)
    if not math.isfinite(value):
        raise _fail(source, line, column, f"{text.strip()[:40]!r} is not a finite number")
    return value


def _point(cells: Sequence[str], roles: Mapping[str, tuple[int, str]], source: str,
           line: int) -> ModalPoint:
    def cell(role: str) -> tuple[str, str] | None:
        if role not in roles:
            return None
        index, column = roles[role]
        text = cells[index]
        if len(text) > MAX_CELL:
            raise _fail(source, line, column, "the cell is too long")
        return (text, column) if text.strip() else None

    got = cell("f")
    if got is None:
        raise _fail(source, line, roles["f"][1], "empty: every row needs its frequency")
    f_hz = _number(got[0], source, line, got[1])
    if not 0.0 < f_hz <= 1e6:
        raise _fail(source, line, got[1], f"must be above 0 and at most 1e6 Hz, got {f_hz:g}")
    posture: dict[str, float] = {}
    for role in roles:
        if role.startswith("joint:") and (got := cell(role)) is not None:
            value = _number(got[0], source, line, got[1])
            deg = got[1].replace(" ", "").endswith("[deg]")
            if abs(value if deg else math.degrees(value)) > MAX_ANGLE_DEG:
                raise _fail(source, line, got[1], f"|angle| must be at most {MAX_ANGLE_DEG:g} "
                            f"deg, got {value:g}")
            posture[role.split(":")[1]] = math.radians(value) if deg else value
    zeta = None
    if (got := cell("zeta")) is not None:
        zeta = _number(got[0], source, line, got[1])
        if not 0.0 < zeta < 1.0:
            raise _fail(source, line, got[1], f"a damping ratio must be above 0 and below 1, "
                        f"got {zeta:g}")
    mode = None
    if (got := cell("mode")) is not None:
        if not got[0].strip().isdigit() or not 1 <= int(got[0]) <= 1000:
            raise _fail(source, line, got[1], f"a mode's rank is a whole number from 1 to "
                        f"1000, got {got[0].strip()[:40]!r}")
        mode = int(got[0])
    condition = "locked"
    if (got := cell("condition")) is not None:
        condition = got[0].strip().lower()
        if condition not in CONDITIONS:
            raise _fail(source, line, got[1], f"expected one of {', '.join(CONDITIONS)}, got "
                        f"{got[0].strip()[:40]!r}")
    shape = {role.split(":")[1]: _number(got[0], source, line, got[1]) for role in roles
             if role.startswith("shape:") and (got := cell(role)) is not None}
    if shape and not any(shape.values()):
        raise _fail(source, line, None, "the measured shape is zero")
    return ModalPoint(source=source, line=line, posture=posture, f_hz=f_hz, zeta=zeta,
                      mode=mode, condition=condition, shape=shape or None)


def read_modal_csv(path: str | Path, joints: Sequence[str],
                   coordinates: Sequence[str] | None = None) -> ModalData:
    """Read and validate a modal data file for an arm with the joints ``joints`` (and the
    coordinates ``coordinates`` that shapes may name; None: not checked).

    Raises :class:`FitDataError` naming the file, the row and the column of the problem."""
    source = str(path)
    text = read_user_file(path, FitDataError)
    digest = hashlib.sha256(text.encode()).hexdigest()
    try:
        rows = list(csv.reader(io.StringIO(text, newline=""), strict=True))
    except csv.Error as exc:
        raise _fail(source, None, None, f"not valid CSV ({exc})") from None
    rows = [r for r in rows if any(c.strip() for c in r) and not r[0].lstrip().startswith("#")]
    if not rows:
        raise _fail(source, None, None, "empty: expected a header and one row per mode")
    if len(rows) - 1 > MAX_ROWS:
        raise _fail(source, None, None, f"{len(rows) - 1} rows; at most {MAX_ROWS}")
    roles = _columns(rows[0], joints, source, coordinates)
    lines = _data_lines(text)
    points = []
    for k, cells in enumerate(rows[1:]):
        line = lines[k] if k < len(lines) else k + 2
        if len(cells) != len(rows[0]):
            raise _fail(source, line, None, f"{len(cells)} cells; the header has "
                        f"{len(rows[0])}")
        points.append(_point(cells, roles, source, line))
    if not points:
        raise _fail(source, None, None, "no data rows under the header")
    _check_ranks(points)
    return ModalData(source=source, sha256=digest, points=tuple(points))


def _data_lines(text: str) -> list[int]:
    """The line numbers of the data rows (blank and ``#`` lines skipped, the header not
    counted), for the messages; a quoted cell spanning lines is counted by its first."""
    out = []
    header_seen = False
    for number, line in enumerate(text.splitlines(), start=1):
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        if not header_seen:
            header_seen = True
            continue
        out.append(number)
    return out


def _check_ranks(points: Sequence[ModalPoint]) -> None:
    """A rank given twice at one posture and condition is refused."""
    seen: dict[tuple, ModalPoint] = {}
    for p in points:
        if p.mode is None:
            continue
        key = (tuple(sorted(p.posture.items())), p.condition, p.mode)
        if key in seen:
            raise _fail(p.source, p.line, "mode", f"mode {p.mode} at this posture and "
                        f"condition is also row {seen[key].line}")
        seen[key] = p


__all__ = ["CONDITIONS", "MAX_COLUMNS", "MAX_ROWS", "FitDataError", "ModalData", "ModalPoint",
           "read_modal_csv"]
