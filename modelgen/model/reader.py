"""The one reader of fields in files the user wrote (arm, task, controller, experiments, flex).

:class:`FieldReader` checks one value at a time (a mapping's keys, a number, a vector, a name,
per-name values) and raises its ``error`` class (an :class:`~modelgen.errors.FieldError`
subclass: ``ArmError``, ``ExperimentError``, ``UrdfError`` ...) naming the file, the field path
and the problem; an unknown key or name comes with a "did you mean" suggestion.
"""

from __future__ import annotations

import difflib
import keyword
import math
import re
from collections.abc import Collection, Mapping, Sequence
from typing import Any

from ..errors import ArmError, FieldError

Vector3 = tuple[float, float, float]

#: Keywords of C99 (and the common C11 ones) that a name in emitted C code must avoid.
C_KEYWORDS = frozenset(
    """auto break case char const continue default do double else enum extern float for goto
    if inline int long register restrict return short signed sizeof static struct switch
    typedef union unsigned void volatile while _Bool _Complex _Imaginary _Alignas _Alignof
    _Atomic _Generic _Noreturn _Static_assert _Thread_local bool true false NULL main""".split()
)
#: Python's soft keywords, fixed here so that validation does not depend on the interpreter
#: (``type`` is one from Python 3.12 on).
PYTHON_SOFT_KEYWORDS = frozenset(keyword.softkwlist) | {"_", "case", "match", "type"}
#: Names the emitted code and the math namespace use themselves.
RESERVED_NAMES = frozenset(
    "t x y z q qd np math sin cos tan sqrt exp log pi e I inputs outputs state params".split()
)
#: The largest magnitude of an integer accepted in a file the user wrote (a C int64).
MAX_INTEGER = 2**63 - 1
#: The longest name accepted (C99 guarantees 63 significant characters in an identifier).
MAX_NAME_LENGTH = 63
_IDENTIFIER = re.compile(r"[A-Za-z][A-Za-z0-9_]*\Z")


def join(path: str, key: str) -> str:
    """``path.key`` (just ``key`` at the top level)."""
    return f"{path}.{key}" if path else key


def kind(value: Any) -> str:
    """How a value is described in a message: ``nothing``, ``str 'a'``, ``list`` ..."""
    if value is None:
        return "nothing"
    if isinstance(value, bool):
        return f"the boolean {value}"
    if isinstance(value, (int, float, str)):
        return f"{type(value).__name__} {value!r}"
    return type(value).__name__


def closest(key: str, allowed: Collection[str]) -> str | None:
    """The allowed key most like ``key`` (a likely typo), or None."""
    match = difflib.get_close_matches(key, sorted(allowed), n=1, cutoff=0.6)
    return match[0] if match else None


def did_you_mean(key: str, allowed: Collection[str]) -> str:
    """`` (did you mean 'x'?)`` for a likely typo of one of ``allowed``, else ``""``."""
    hint = closest(key, allowed)
    return f" (did you mean {hint!r}?)" if hint else ""


class FieldReader:
    """Reads the fields of a file the user wrote; every problem raises ``error``.

    ``source`` is the file (None for data given in Python); paths are field paths such as
    ``chain[3].EI`` or ``controller.Lambda.theta1``."""

    def __init__(self, source: str | None, error: type[FieldError] = ArmError):
        self.source = source
        self.error = error

    def fail(self, path: str, problem: str) -> FieldError:
        """The error (to raise) for the field at ``path``."""
        return self.error(problem, source=self.source, field=path or None)

    # ---- structure ----

    def mapping(self, value: Any, path: str, allowed: Collection[str],
                required: Collection[str] = ()) -> dict:
        """A mapping with only ``allowed`` keys (a typo gets "did you mean") and every
        ``required`` one."""
        if not isinstance(value, Mapping):
            raise self.fail(path, f"must be a mapping, got {kind(value)}")
        for key in value:
            if key not in allowed:
                raise self.fail(join(path, str(key)),
                                f"unknown key{did_you_mean(str(key), allowed)}; "
                                f"allowed: {', '.join(sorted(allowed))}")
        for key in sorted(required):
            if key not in value:
                raise self.fail(join(path, key), "missing required field")
        return dict(value)

    def choice(self, value: Any, path: str, choices: Sequence[str]) -> str:
        """One of ``choices`` (strings)."""
        if not isinstance(value, str) or value not in choices:
            hint = did_you_mean(value, choices) if isinstance(value, str) else ""
            raise self.fail(path, f"must be one of {', '.join(choices)}, got "
                                  f"{kind(value)}{hint}")
        return value

    def text(self, value: Any, path: str) -> str:
        if not isinstance(value, str):
            raise self.fail(path, f"must be text, got {kind(value)}")
        return value

    # ---- numbers ----

    def number(self, value: Any, path: str, *, positive: bool = False,
               non_negative: bool = False) -> float:
        """A finite number (a bool is not one), optionally > 0 or >= 0."""
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.fail(path, f"must be a number, got {kind(value)}")
        if isinstance(value, int) and abs(value) > MAX_INTEGER:
            raise self.fail(path, f"the integer is too large ({len(str(abs(value)))} digits): "
                                  f"numbers must be finite and below {float(MAX_INTEGER):.3g} "
                                  "in magnitude")
        number = float(value)
        if not math.isfinite(number):
            raise self.fail(path, f"must be finite, got {value}")
        if positive and number <= 0:
            raise self.fail(path, f"must be positive, got {value}")
        if non_negative and number < 0:
            raise self.fail(path, f"must not be negative, got {value}")
        return number

    def between(self, value: Any, path: str, low: float, high: float, *,
                low_open: bool = True, high_open: bool = False, unit: str = "") -> float:
        """A finite number in the interval from ``low`` to ``high`` (open or closed ends)."""
        number = self.number(value, path)
        if (number <= low if low_open else number < low) or \
                (number >= high if high_open else number > high):
            left, right = "(" if low_open else "[", ")" if high_open else "]"
            raise self.fail(path, f"must be in {left}{low:g}, {high:g}{right}{unit}, "
                                  f"got {value}")
        return number

    def integer(self, value: Any, path: str, low: int, high: int) -> int:
        """A whole number from ``low`` to ``high``."""
        if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
            raise self.fail(path, f"must be an integer >= {low} and <= {high}, "
                                  f"got {kind(value)}")
        return value

    def vector(self, value: Any, path: str, *, nonzero: bool = False) -> Vector3:
        """Three finite numbers."""
        if not isinstance(value, (list, tuple)) or len(value) != 3:
            raise self.fail(path, f"must be a list of 3 numbers, got {kind(value)}")
        vec = tuple(self.number(v, f"{path}[{i}]") for i, v in enumerate(value))
        if nonzero and math.sqrt(sum(v * v for v in vec)) < 1e-12:
            raise self.fail(path, "must not be the zero vector")
        return vec  # type: ignore[return-value]

    def unit_vector(self, value: Any, path: str) -> Vector3:
        vec = self.vector(value, path, nonzero=True)
        norm = math.sqrt(sum(v * v for v in vec))
        return tuple(v / norm for v in vec)  # type: ignore[return-value]

    def numbers(self, value: Any, path: str, *, positive: bool = False,
                non_negative: bool = False) -> tuple[float, ...]:
        """A non-empty list of finite numbers."""
        if not isinstance(value, (list, tuple)) or not value:
            raise self.fail(path, f"must be a non-empty list of numbers, got {kind(value)}")
        return tuple(self.number(v, f"{path}[{i}]", positive=positive,
                                 non_negative=non_negative) for i, v in enumerate(value))

    def per_name(self, value: Any, path: str, names: Sequence[str], *, what: str = "name",
                 positive: bool = False, non_negative: bool = False,
                 complete: bool = True) -> dict[str, float]:
        """Values per name (e.g. per joint): a number for every name, a list in the order of
        ``names`` or a mapping from names to numbers (a misspelt name gets "did you mean";
        with ``complete`` every name must be given). Returns name -> value."""
        opts = {"positive": positive, "non_negative": non_negative}
        if isinstance(value, Mapping):
            for key in value:
                if key not in names:
                    raise self.fail(join(path, str(key)),
                                    f"unknown {what}{did_you_mean(str(key), names)}; the "
                                    f"{what}s are {', '.join(names)}")
            missing = [n for n in names if n not in value]
            if complete and missing:
                raise self.fail(path, f"missing entries for {', '.join(missing)} (give one "
                                      f"per {what}: {', '.join(names)})")
            return {n: self.number(value[n], join(path, n), **opts) for n in names
                    if n in value}
        if isinstance(value, (list, tuple)):
            if len(value) != len(names):
                raise self.fail(path, f"must have {len(names)} entries, one per {what} "
                                      f"({', '.join(names)}), got {len(value)}")
            return {n: self.number(v, f"{path}[{i}]", **opts)
                    for i, (n, v) in enumerate(zip(names, value, strict=True))}
        number = self.number(value, path, **opts)
        return dict.fromkeys(names, number)

    def boolean(self, value: Any, path: str) -> bool:
        if not isinstance(value, bool):
            raise self.fail(path, f"must be true or false, got {kind(value)}")
        return value

    def angle(self, data: Mapping, path: str, key: str, default: float | None) -> float | None:
        """An angle given as ``key`` [rad] or ``key_deg`` [deg], not both."""
        deg_key = f"{key}_deg"
        if key in data and deg_key in data:
            raise self.fail(join(path, deg_key), f"give {key!r} or {deg_key!r}, not both")
        if key in data:
            return self.number(data[key], join(path, key))
        if deg_key in data:
            return math.radians(self.number(data[deg_key], join(path, deg_key)))
        return default

    # ---- names ----

    def name(self, value: Any, path: str) -> str:
        """A name that can be an identifier in emitted C and Python."""
        if not isinstance(value, str):
            raise self.fail(path, f"must be a name (a string), got {kind(value)}")
        if len(value) > MAX_NAME_LENGTH:
            raise self.fail(path, f"{value[:24]!r}... is {len(value)} characters long: a name "
                                  f"may have at most {MAX_NAME_LENGTH} (C99's limit for "
                                  "identifiers)")
        if not _IDENTIFIER.match(value):
            raise self.fail(
                path,
                f"{value!r} is not a valid name: use ASCII letters, digits and '_', "
                "starting with a letter (it becomes an identifier in emitted C and Python)",
            )
        if keyword.iskeyword(value) or value in PYTHON_SOFT_KEYWORDS or value in C_KEYWORDS:
            raise self.fail(path, f"{value!r} is a keyword of C or Python; choose another name")
        if value in RESERVED_NAMES:
            raise self.fail(path, f"{value!r} is reserved by modelgen; choose another name")
        return value


__all__ = ["C_KEYWORDS", "MAX_INTEGER", "MAX_NAME_LENGTH", "PYTHON_SOFT_KEYWORDS",
           "RESERVED_NAMES", "FieldReader", "closest", "did_you_mean", "join", "kind"]
