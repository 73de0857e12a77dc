"""Finished cases of a sweep, one small JSON file each, named by the hash of the case's inputs.

The folder (``<out>/cases``) is written through :mod:`modelgen.output` (its manifest records
every file's SHA-256), in batches as results arrive (at least every :data:`FLUSH_SECONDS`, and
when the sweep ends or is interrupted; a process killed outright loses at most that much).
A sweep started again reads back the cases it finds and runs only the others. A sweep killed
between writing a case file and recording it in the manifest leaves a file without a record:
when that file is a case file of this sweep (its schema below, the hash inside equal to its
name) it is not trusted either, but run again and overwritten without ``--force`` (any other
unrecorded file is still refused). A file is trusted no further than this: it must be a regular
file recorded in the manifest with its current hash, at most :data:`MAX_CASE_BYTES`, JSON (no
NaN or Infinity literals) with the schema below, numbers finite or one of the strings
``"inf"``, ``"-inf"``, ``"nan"``, strings and names bounded, and the hash inside equal to its
name. Anything else counts as not finished (the case runs again).

Schema: ``{"format": "modelgen-sweep-case", "version": 1, "hash": <64 hex>,
"parameters": {key: number}, "numbers": {name: number}, "text": {name: string},
"flags": {name: bool}}``.
"""

from __future__ import annotations

import json
import math
import re
import time
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from ..output import OutputFolder, read_regular_file

FORMAT = "modelgen-sweep-case"
VERSION = 1
#: The largest case file read back [bytes].
MAX_CASE_BYTES = 64 * 1024
#: The most entries of one section, the longest name and text [characters].
MAX_ENTRIES = 512
MAX_NAME = 100
MAX_TEXT = 1000
#: Results are written at least this often [s] while a sweep runs (and at its end).
FLUSH_SECONDS = 1.0

_HASH = re.compile(r"[0-9a-f]{64}\Z")
_NON_FINITE = {"inf": math.inf, "-inf": -math.inf, "nan": math.nan}


def _encode_number(value: float) -> float | str:
    if math.isfinite(value):
        return value
    return "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf")


def encode(digest: str, parameters: Mapping[str, float], row: Mapping[str, Any]) -> str:
    """The JSON text of one finished case."""
    numbers, text, flags = {}, {}, {}
    for key, value in row.items():
        if key == "hash":
            continue
        if isinstance(value, bool):
            flags[key] = value
        elif isinstance(value, (int, float)):
            numbers[key] = _encode_number(float(value))
        else:
            text[key] = str(value)[:MAX_TEXT]
    document = {"format": FORMAT, "version": VERSION, "hash": digest,
                "parameters": {k: _encode_number(float(v)) for k, v in parameters.items()},
                "numbers": numbers, "text": text, "flags": flags}
    return json.dumps(document, sort_keys=True, allow_nan=False) + "\n"


def _refuse_constant(name: str) -> Any:
    raise ValueError(f"{name} is not allowed")


def _section(document: Mapping, name: str, check: Any) -> dict[str, Any] | None:
    section = document.get(name)
    if not isinstance(section, dict) or len(section) > MAX_ENTRIES:
        return None
    out = {}
    for key, value in section.items():
        if not isinstance(key, str) or not 0 < len(key) <= MAX_NAME:
            return None
        value = check(value)
        if value is None:
            return None
        out[key] = value
    return out


def _number(value: Any) -> float | None:
    if isinstance(value, bool):
        return None
    if isinstance(value, (int, float)):
        return float(value) if math.isfinite(value) else None
    return _NON_FINITE.get(value) if isinstance(value, str) else None


def _text(value: Any) -> str | None:
    return value if isinstance(value, str) and len(value) <= MAX_TEXT else None


def _flag(value: Any) -> bool | None:
    return value if isinstance(value, bool) else None


def decode(text: str, digest: str) -> tuple[dict[str, float], dict[str, Any]] | None:
    """``(parameters, row)`` of a case file's text, or None when it is not a valid case file
    for ``digest`` (the module docstring's rules)."""
    try:
        document = json.loads(text, parse_constant=_refuse_constant)
    except (ValueError, RecursionError):
        return None
    if not isinstance(document, dict) or document.get("format") != FORMAT \
            or document.get("version") != VERSION or document.get("hash") != digest:
        return None
    parameters = _section(document, "parameters", _number)
    numbers = _section(document, "numbers", _number)
    texts = _section(document, "text", _text)
    flags = _section(document, "flags", _flag)
    if parameters is None or numbers is None or texts is None or flags is None:
        return None
    return parameters, {"hash": digest, **numbers, **texts, **flags}


class CaseStore:
    """The finished cases of a sweep in ``folder`` (see the module docstring). ``force``
    lets a case overwrite a file modelgen did not write (or that changed since)."""

    def __init__(self, folder: str | Path, *, force: bool = False) -> None:
        self.folder = OutputFolder(folder, force=force)
        self._pending: dict[str, str] = {}
        #: Case files of this sweep without a record (a sweep killed before recording them):
        #: run again and overwritten.
        self._orphans: set[str] = set()
        self._last_flush = time.monotonic()

    @staticmethod
    def name(digest: str) -> str:
        if not _HASH.match(digest):
            raise ValueError(f"not a case hash: {digest!r}")
        return f"{digest}.json"

    def load(self, digests: Iterable[str]) -> dict[str, dict[str, Any]]:
        """The rows of the finished cases among ``digests`` that can be trusted."""
        folder = self.folder.folder
        if not folder.is_dir() or folder.is_symlink():
            return {}
        records = self.folder.records()
        out: dict[str, dict[str, Any]] = {}
        for digest in digests:
            name = self.name(digest)
            if name not in records:
                path = folder / name
                text = None if path.is_symlink() else _read_bounded(path)
                if text is not None and decode(text, digest) is not None:
                    self._orphans.add(name)
                continue
            text = _read_bounded(folder / name)
            if text is None or not self.folder.is_own(name, records):
                continue
            decoded = decode(text, digest)
            if decoded is not None:
                out[digest] = decoded[1]
        return out

    def check(self, digests: Iterable[str]) -> None:
        """Raise :class:`~modelgen.output.OutputError` unless every case file could be
        written (nothing is written)."""
        self.folder.check([n for n in map(self.name, digests) if n not in self._orphans])

    def add(self, digest: str, parameters: Mapping[str, float], row: Mapping[str, Any]) -> None:
        """Keep a finished case; written with the next :meth:`flush` (at the latest after
        :data:`FLUSH_SECONDS`)."""
        self._pending[self.name(digest)] = encode(digest, parameters, row)
        if time.monotonic() - self._last_flush >= FLUSH_SECONDS:
            self.flush()

    def flush(self) -> None:
        """Write the cases kept since the last flush."""
        orphans = {n: t for n, t in self._pending.items() if n in self._orphans}
        others = {n: t for n, t in self._pending.items() if n not in self._orphans}
        if others:
            self.folder.write(others)
        if orphans:  # case files of this sweep, checked when loaded: replaced
            OutputFolder(self.folder.folder, force=True).write(orphans)
            self._orphans -= set(orphans)
        self._pending = {}
        self._last_flush = time.monotonic()


def _read_bounded(path: Path) -> str | None:
    """The text of a regular file (not a link) of at most :data:`MAX_CASE_BYTES`, or None."""
    data = read_regular_file(path, MAX_CASE_BYTES)
    try:
        return None if data is None else data.decode("utf-8")
    except UnicodeDecodeError:
        return None


__all__ = ["FORMAT", "MAX_CASE_BYTES", "CaseStore", "decode", "encode"]
