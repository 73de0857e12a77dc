"""Reading YAML files the user wrote: a key given twice is an error, ``1e-3`` is a number, and
hostile input (anchors and aliases, deep nesting, huge integers, large or special files) is
refused before it can hang or exhaust anything."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import yaml

from ..errors import ArmError, FieldError, read_user_file
from .reader import MAX_INTEGER, MAX_NAME_LENGTH
from .reader import join as _join


class _UniqueKeyLoader(yaml.SafeLoader):
    """A YAML loader that rejects a key given twice in one mapping.

    It tracks the field path of the node being built (``arm_path``) so that the error names it.
    """

    arm_path = ""

    def __init__(self, stream: Any):
        super().__init__(stream)
        self._open_paths: list[str] = []  # field paths of the collections being composed

    def compose_node(self, parent: yaml.Node | None, index: Any) -> yaml.Node:
        """Compose one node, refusing anchors and aliases (before anything is expanded) and
        nesting deeper than :data:`MAX_YAML_DEPTH` (before the recursive composer recurses)."""
        path = self._child_path(parent, index)
        event = self.peek_event()
        if event.anchor is not None:
            alias = isinstance(event, yaml.AliasEvent)
            raise ArmError(
                f"YAML {'alias' if alias else 'anchor'} {'*' if alias else '&'}{event.anchor} "
                f"(line {event.start_mark.line + 1}): anchors and aliases are not accepted; "
                "write the value out", field=path or None)
        if not isinstance(event, (yaml.MappingStartEvent, yaml.SequenceStartEvent)):
            return super().compose_node(parent, index)
        if len(self._open_paths) >= MAX_YAML_DEPTH:
            raise ArmError(f"nested more than {MAX_YAML_DEPTH} levels deep (line "
                           f"{event.start_mark.line + 1})", field=path or None)
        self._open_paths.append(path)
        try:
            return super().compose_node(parent, index)
        finally:
            self._open_paths.pop()

    def _child_path(self, parent: yaml.Node | None, index: Any) -> str:
        if parent is None or not self._open_paths:
            return ""
        here = self._open_paths[-1]
        if isinstance(parent, yaml.SequenceNode):
            return f"{here}[{index}]"
        if isinstance(index, yaml.ScalarNode):  # the value of a mapping entry
            return _join(here, str(index.value)[:MAX_NAME_LENGTH])
        return here  # a mapping key (or a complex key)


def _construct_int(loader: _UniqueKeyLoader, node: yaml.ScalarNode) -> int:
    """An integer, refused (naming the field) when its magnitude is beyond
    :data:`MAX_INTEGER`: no field means such a number and ``float()`` or C would overflow."""
    digits = str(node.value).replace("_", "").lstrip("+-")
    value = None
    if len(digits) <= 40:
        value = yaml.constructor.SafeConstructor.construct_yaml_int(loader, node)
    if value is None or abs(value) > MAX_INTEGER:
        raise ArmError(f"the integer {str(node.value)[:24]}{'...' if len(digits) > 24 else ''} "
                       f"({len(digits)} digits) is too large: numbers must be below "
                       f"{float(MAX_INTEGER):.3g} in magnitude (line {node.start_mark.line + 1})",
                       field=loader.arm_path or None)
    return value


#: The deepest nesting of mappings and lists accepted in a YAML file the user wrote.
MAX_YAML_DEPTH = 32

_UniqueKeyLoader.add_constructor("tag:yaml.org,2002:int", _construct_int)

# YAML 1.1 (PyYAML) reads ``2.1e11`` or ``1e-3`` as strings; an engineer means numbers.
_UniqueKeyLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9_]+)[eE][-+]?[0-9]+$"),
    list("-+0123456789."),
)


def _construct_mapping(loader: _UniqueKeyLoader, node: yaml.MappingNode) -> dict[Any, Any]:
    path = loader.arm_path
    mapping: dict[Any, Any] = {}
    for key_node, value_node in node.value:
        key = loader.construct_object(key_node, deep=True)
        try:
            duplicate = key in mapping
        except TypeError:
            raise yaml.constructor.ConstructorError(
                "while constructing a mapping", node.start_mark,
                f"found an unhashable key ({type(key).__name__})", key_node.start_mark,
            ) from None
        key_path = _join(path, str(key))
        if duplicate:
            raise ArmError(
                f"key {key!r} given twice (line {key_node.start_mark.line + 1})",
                field=key_path,
            )
        loader.arm_path = key_path
        try:
            mapping[key] = loader.construct_object(value_node, deep=True)
        finally:
            loader.arm_path = path
    return mapping


def _construct_sequence(loader: _UniqueKeyLoader, node: yaml.SequenceNode) -> list[Any]:
    path = loader.arm_path
    items: list[Any] = []
    for i, item_node in enumerate(node.value):
        loader.arm_path = f"{path}[{i}]"
        try:
            items.append(loader.construct_object(item_node, deep=True))
        finally:
            loader.arm_path = path
    return items


_UniqueKeyLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)
_UniqueKeyLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_SEQUENCE_TAG,
                                 _construct_sequence)


def load_yaml(path: str | Path, error: type[FieldError] = ArmError) -> Any:
    """Read a YAML file the user wrote: a key given twice is an error, ``1e-3`` is a number.

    Hostile input is refused before it can hang or exhaust anything: a file that is not a
    regular file or is larger than 1 MiB (:func:`~modelgen.errors.read_user_file`), anchors
    and aliases (``&a``/``*a``, the "billion laughs"), nesting deeper than
    :data:`MAX_YAML_DEPTH` and integers beyond :data:`MAX_INTEGER` in magnitude. Any problem
    raises ``error`` naming the file (and the field and line where known)."""
    source = str(path)
    text = read_user_file(path, error)
    try:
        return yaml.load(text, Loader=_UniqueKeyLoader)  # noqa: S506 - a SafeLoader subclass
    except ArmError as exc:
        raise error(exc.problem, source=source, field=exc.field) from None
    except yaml.YAMLError as exc:
        raise error(f"not valid YAML: {_yaml_problem(exc)}", source=source) from None


def _yaml_problem(exc: yaml.YAMLError) -> str:
    """PyYAML's multi-line message as one line: where, what, and the context it was in."""
    def at(mark: Any) -> str:
        return f"line {mark.line + 1}, column {mark.column + 1}"

    if not isinstance(exc, yaml.MarkedYAMLError):
        return " ".join(str(exc).split())
    parts = []
    if exc.problem_mark is not None:
        parts.append(f"at {at(exc.problem_mark)}:")
    parts.append(exc.problem or "invalid syntax")
    if exc.context:
        where = f" at {at(exc.context_mark)}" if exc.context_mark is not None else ""
        parts.append(f"({exc.context}{where})")
    return " ".join(" ".join(parts).split())


__all__ = ["MAX_YAML_DEPTH", "load_yaml"]
