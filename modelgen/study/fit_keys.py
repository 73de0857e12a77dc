"""The keys a fit identifies: where each number sits in the arm file and its physical bounds.

A fit key is a sweep key of the arm (:mod:`modelgen.study.keys`): ``<element>.<field>`` for a
number of a named chain element (``link3.EI`` sets every bending direction to one value, as a
sweep does; ``link3.EI.y`` one of them; ``link5.tip_mass``, ``link3.damping_ratio``,
``theta1.drive_inertia`` ...) or ``Lambda.<joint>``, the controller's servo velocity gain
(which the modes with the servo in the loop use). A key must name a number the arm file
gives, so that the fit starts from it and the fitted file changes exactly that number.

Bounds keep every value physical: rigidities, lengths and gains above 0, masses, inertias and
damping at or above 0, a damping ratio below 1 (:func:`bounds_of`).
"""

from __future__ import annotations

import copy
import difflib
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from ..errors import ModelgenError
from .keys import GAIN_KEYS, MAX_KEY_LENGTH, RUN_KEYS, WALL_KEYS

#: The most keys one fit may identify.
MAX_FIT_KEYS = 16
#: Fields whose values must stay above 0.
POSITIVE = frozenset({"EI", "GJ", "length", "elastic_length", "diameter", "area",
                      "second_moments", "Lambda"})
#: Fields whose values must stay at or above 0.
NON_NEGATIVE = frozenset({"tip_mass", "mass", "drive_inertia", "mass_per_length", "density",
                          "rayleigh_beta", "damping", "friction", "tip_inertia",
                          "rod_inertia", "damping_ratio"})
#: A positive value may move at most this factor from its initial value either way.
RANGE_FACTOR = 1e3

_KEY = re.compile(r"[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*){1,2}\Z")

Path = tuple[Any, ...]


class FitError(ModelgenError):
    """A fit cannot be done as asked (one line naming the key, the option or the data)."""


@dataclass(frozen=True)
class FitKey:
    """One identified parameter.

    Attributes
    ----------
    key : str
        As given (``link3.EI``).
    paths : tuple of paths
        Where its number sits in the arm file's data: ``("chain", 3, "EI")`` or
        ``("controller", "Lambda", "theta2")``; several for a mapping set to one value.
    initial : float
        The file's value [SI].
    lower, upper : float
        The bounds [SI].
    scale : float
        The value the fit divides by (the initial magnitude, 1 for 0).
    """

    key: str
    paths: tuple[Path, ...]
    initial: float
    lower: float
    upper: float
    scale: float


def get_path(data: Any, path: Path) -> Any:
    """The value at ``path`` in nested plain data."""
    for part in path:
        data = data[part]
    return data


def set_path(data: Any, path: Path, value: float) -> None:
    """Set the value at ``path`` in nested plain data (in place)."""
    for part in path[:-1]:
        data = data[part]
    data[path[-1]] = value


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) \
        and math.isfinite(value)


def bounds_of(field: str, initial: float) -> tuple[float, float]:
    """The physical bounds [SI] of a parameter of the field ``field`` starting at
    ``initial``."""
    magnitude = abs(initial)
    if field == "damping_ratio":
        return 0.0, 0.999
    if field in POSITIVE:
        return magnitude / RANGE_FACTOR, magnitude * RANGE_FACTOR
    if field in NON_NEGATIVE:
        return 0.0, max(magnitude, 1.0) * RANGE_FACTOR
    return -math.inf, math.inf


def _element(arm_data: Mapping[str, Any], key: str, name: str) -> tuple[int, dict]:
    chain = arm_data.get("chain")
    names = []
    for i, element in enumerate(chain if isinstance(chain, list) else []):
        if isinstance(element, dict) and isinstance(element.get("name"), str):
            if element["name"] == name:
                return i, element
            names.append(element["name"])
    close = difflib.get_close_matches(name, names, n=1)
    hint = f" (did you mean {close[0]}?)" if close else ""
    raise FitError(f"--fit {key}: the arm has no chain element {name!r}{hint}; named "
                   f"elements: {', '.join(names) or 'none'}")


def _lambda_key(arm_data: Mapping[str, Any], key: str, joint: str) -> FitKey:
    controller = arm_data.get("controller")
    gains = controller.get("Lambda") if isinstance(controller, dict) else None
    if not isinstance(gains, dict) or not _is_number(gains.get(joint)):
        raise FitError(f"--fit {key}: the arm file gives no number controller.Lambda.{joint} "
                       "(a mapping joint -> gain) to start from")
    value = float(gains[joint])
    lower, upper = bounds_of("Lambda", value)
    return FitKey(key, (("controller", "Lambda", joint),), value, lower, upper,
                  abs(value) or 1.0)


def resolve_key(arm_data: Mapping[str, Any], key: str) -> FitKey:
    """The :class:`FitKey` of ``key`` in the arm file's data; :class:`FitError` naming the key
    when it is not an arm number the file gives."""
    key = key.strip()
    if key in GAIN_KEYS or key in WALL_KEYS or key in RUN_KEYS or key == "period":
        raise FitError(f"--fit {key}: not a parameter of the arm's modes; a modal fit takes "
                       "<element>.<field> (link3.EI, link5.tip_mass, link3.damping_ratio) and "
                       "Lambda.<joint>")
    if len(key) > MAX_KEY_LENGTH or not _KEY.match(key):
        raise FitError(f"--fit {key[:MAX_KEY_LENGTH]!r}: not a key (<element>.<field>, "
                       "<element>.<field>.<direction> or Lambda.<joint>)")
    parts = key.split(".")
    if parts[0] == "Lambda":
        if len(parts) != 2:
            raise FitError(f"--fit {key}: expected Lambda.<joint>")
        return _lambda_key(arm_data, key, parts[1])
    index, element = _element(arm_data, key, parts[0])
    field = parts[1]
    where = f"chain[{index}].{field}"
    if field not in element:
        raise FitError(f"--fit {key}: the arm file does not give {where} ({parts[0]}.{field}); "
                       "write its initial value there to fit it")
    value = element[field]
    if len(parts) == 3:
        if not isinstance(value, dict) or not _is_number(value.get(parts[2])):
            raise FitError(f"--fit {key}: {where} is not a mapping with a number "
                           f"{parts[2]!r}")
        paths: tuple[Path, ...] = (("chain", index, field, parts[2]),)
    elif isinstance(value, dict):
        if not value or not all(_is_number(v) for v in value.values()):
            raise FitError(f"--fit {key}: {where} is not a mapping of numbers")
        paths = tuple(("chain", index, field, sub) for sub in value)
    elif _is_number(value):
        paths = (("chain", index, field),)
    else:
        raise FitError(f"--fit {key}: {where} is not a number")
    initial = float(get_path(arm_data, paths[0]))
    lower, upper = bounds_of(field, initial)
    if not lower <= initial <= upper:
        raise FitError(f"--fit {key}: its value {initial:g} is outside the physical range "
                       f"[{lower:g}, {upper:g}]")
    return FitKey(key, paths, initial, lower, upper, abs(initial) or 1.0)


def resolve_keys(arm_data: Mapping[str, Any], keys: Sequence[str] | str) -> tuple[FitKey, ...]:
    """Every key of ``keys`` (a sequence or ``KEY,KEY``), each at most once, at most
    :data:`MAX_FIT_KEYS`; no two may set the same number."""
    if isinstance(keys, str):
        keys = [k for k in keys.split(",")]
    names = [k.strip() for k in keys]
    if not names or any(not k for k in names):
        raise FitError("--fit: give the keys to identify, KEY[,KEY...] (an empty key)")
    if len(names) > MAX_FIT_KEYS:
        raise FitError(f"--fit: at most {MAX_FIT_KEYS} keys, got {len(names)}")
    out = [resolve_key(arm_data, k) for k in names]
    seen: dict[Path, str] = {}
    for fk in out:
        for path in fk.paths:
            if path in seen:
                raise FitError(f"--fit: {fk.key} and {seen[path]} set the same number")
            seen[path] = fk.key
    return tuple(out)


def with_values(arm_data: Mapping[str, Any], keys: Sequence[FitKey],
                values: Sequence[float]) -> dict[str, Any]:
    """A copy of the arm file's data with each key's numbers set to its value [SI]."""
    data = copy.deepcopy(dict(arm_data))
    for fk, value in zip(keys, values, strict=True):
        for path in fk.paths:
            set_path(data, path, float(value))
    return data


__all__ = ["MAX_FIT_KEYS", "FitError", "FitKey", "bounds_of", "get_path", "resolve_key",
           "resolve_keys", "set_path", "with_values"]
