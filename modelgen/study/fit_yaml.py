"""The fitted arm file: the user's text with only the fitted numbers changed.

The YAML is composed again (PyYAML keeps each scalar's start and end in the text); each fitted
number is found at its path (``chain[3].EI``, ``controller.Lambda.theta2``), checked to be a
plain number that reads back as the value the fit started from, and replaced in place by the
fitted value (six significant digits: the file does not depend on the last bit). Everything
else, comments, order, spacing and flow style included, is kept byte for byte; a header
comment names the data files by their SHA-256 and the fit's residual. A number that cannot be
edited safely (written as an anchor's alias, quoted, or not found at its path) is refused with
:class:`~modelgen.study.fit_keys.FitError` rather than written somewhere else.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import yaml

from .fit_keys import FitError, FitKey

#: Significant digits of a fitted number in the file.
DIGITS = 6


def format_number(value: float) -> str:
    """``value`` with :data:`DIGITS` significant digits, as YAML reads a number."""
    if not math.isfinite(value):
        raise FitError(f"the fitted value {value} is not a finite number")
    text = f"{value:.{DIGITS}g}"
    return text if text not in ("-0",) else "0"


def _node_at(root: yaml.Node, path: Sequence[Any], where: str) -> yaml.ScalarNode:
    node = root
    for part in path:
        if isinstance(node, yaml.MappingNode) and isinstance(part, str):
            found = [v for k, v in node.value
                     if isinstance(k, yaml.ScalarNode) and k.value == part]
            if len(found) != 1:
                raise FitError(f"the fitted file: {where} is not found in the arm file's text")
            node = found[0]
        elif isinstance(node, yaml.SequenceNode) and isinstance(part, int) \
                and 0 <= part < len(node.value):
            node = node.value[part]
        else:
            raise FitError(f"the fitted file: {where} is not found in the arm file's text")
    if not isinstance(node, yaml.ScalarNode) or node.style is not None:
        raise FitError(f"the fitted file: {where} is not a plain number in the arm file's "
                       "text, so it cannot be changed in place; write it as a plain number")
    return node


def _printable(line: str) -> str:
    """``line`` with every character that is not printable (a line break in a file's name)
    as ``?``, so that a header comment stays one comment line."""
    return "".join(c if c.isprintable() else "?" for c in line)


def _where(path: Sequence[Any]) -> str:
    out = ""
    for part in path:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out


def _keep_comment_column(rest: str, longer: int) -> str:
    """The text after a replaced number, its spaces before a comment on that line widened or
    narrowed (to one at least) by ``longer`` characters, so that the comment stays where it
    was."""
    spaces = len(rest) - len(rest.lstrip(" "))
    if spaces == 0 or not rest[spaces:].startswith("#"):
        return rest
    return " " * max(1, spaces - longer) + rest[spaces:]


def rewrite(text: str, keys: Sequence[FitKey], values: Sequence[float],
            header: Sequence[str]) -> str:
    """``text`` (the arm file) with each key's numbers set to its value and the comment lines
    ``header`` (without ``#``) put first."""
    try:
        root = yaml.compose(text, Loader=yaml.SafeLoader)
    except yaml.YAMLError as exc:
        raise FitError(f"the fitted file: the arm file's text cannot be composed again "
                       f"({' '.join(str(exc).split())[:120]})") from None
    if root is None:
        raise FitError("the fitted file: the arm file is empty")
    edits: list[tuple[int, int, str]] = []
    for key, value in zip(keys, values, strict=True):
        for path in key.paths:
            where = _where(path)
            node = _node_at(root, path, where)
            start, end = node.start_mark.index, node.end_mark.index
            try:
                old = float(text[start:end])
            except ValueError:
                raise FitError(f"the fitted file: {where} reads {text[start:end][:40]!r}, not "
                               "a plain number") from None
            if not math.isclose(old, key.initial, rel_tol=1e-12, abs_tol=0.0):
                raise FitError(f"the fitted file: {where} in the text ({old:g}) is not the "
                               f"value the fit started from ({key.initial:g})")
            edits.append((start, end, format_number(float(value))))
    edits.sort()
    for (_, end_a, _), (start_b, _, _) in zip(edits, edits[1:], strict=False):
        if start_b < end_a:  # pragma: no cover - two paths at one node are refused earlier
            raise FitError("the fitted file: two fitted numbers overlap in the text")
    out = text
    for start, end, new in reversed(edits):
        out = out[:start] + new + _keep_comment_column(out[end:], len(new) - (end - start))
    lines = "".join(f"# {_printable(line)}\n" for line in header)
    return lines + out


__all__ = ["DIGITS", "format_number", "rewrite"]
