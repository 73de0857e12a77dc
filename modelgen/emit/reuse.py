"""Emitted files kept in the cache folder, so that an unchanged controller is not emitted again.

Emitting ADAM's controller (the symbolic step, its printing, the estimator's design and the
templates) takes about a second; ``modelgen simulate`` and ``reproduce`` emit the same files
on every run of an unchanged arm. :func:`emitted_files` returns the files of an earlier
emission when its key matches, else renders them and stores them.

The key (:func:`emission_key`) is a SHA-256 over everything the files are made from: the whole
arm description (its task, controller and sensor sections among it), the constraint, the
decomposition, the gains and the controller settings, the target, the precision, whether the
Cortex-M4F build is recorded (and the toolchain found for it), the versions of the libraries
that print and render (SymPy, CasADi, NumPy, Jinja2) and the text of every module and template
of this package (:func:`package_fingerprint`), so a changed generator never reuses what the
old one wrote.

A record is one sealed JSON object in the cache's ``emitted`` folder (the rules of
:mod:`modelgen.cache`: a file that is not the current user's, is writable by others, is larger
than :data:`RECORD_MAX_BYTES` or whose MAC does not verify is refused and the files are emitted
afresh). The record holds text only; the files are written into the output folder by the
caller exactly as a fresh emission writes them.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
import math
import re
import shutil
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

from .._version import __version__
from ..cache import (
    cache_secret,
    library_version,
    load_record,
    package_fingerprint,
    safe_stem,
    store_record,
    trusted_dir,
)

if TYPE_CHECKING:  # pragma: no cover
    from ..control import ControlLaw

log = logging.getLogger(__name__)

#: What the MAC of a record names it (see :func:`modelgen.cache.seal`).
RECORD_KIND = "emitted"
#: Version of the record's layout.
RECORD_FORMAT = 1
#: Largest record read [bytes].
RECORD_MAX_BYTES = 32 * 2**20
#: The libraries that print and render, whose versions are in the key.
LIBRARIES = ("sympy", "casadi", "numpy", "jinja2")
#: Most files a record may hold.
MAX_FILES = 64
#: A file name a record may hold: one plain name in the output folder (no folder, no dot first).
_FILE_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.-]{0,127}")


def _plain(value: Any, depth: int = 0) -> Any:
    """``value`` as JSON data with every number exact (floats by ``repr``), for the key:
    dataclasses by their fields, arrays by dtype, shape and entries, mappings by sorted key."""
    if depth > 20:
        raise ValueError("nested too deeply for an emission key")
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {"__type__": type(value).__name__,
                **{f.name: _plain(getattr(value, f.name), depth + 1)
                   for f in dataclasses.fields(value)}}
    if isinstance(value, bool) or value is None or isinstance(value, (int, str)):
        return value
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else str(value)
    if isinstance(value, Mapping):
        return {"__map__": sorted(([str(k), _plain(v, depth + 1)] for k, v in value.items()))}
    if isinstance(value, (list, tuple)):
        return [_plain(v, depth + 1) for v in value]
    if isinstance(value, Path):
        return str(value)
    tolist = getattr(value, "tolist", None)
    if callable(tolist):  # a NumPy array or scalar
        return {"__array__": str(getattr(value, "dtype", "")),
                "shape": list(getattr(value, "shape", ())),
                "data": _plain(tolist(), depth + 1)}
    return {"__repr__": f"{type(value).__module__}.{type(value).__qualname__}",
            "text": repr(value)}


def emission_key(law: ControlLaw, target: str, precision: str, mcu: bool) -> str:
    """The key of ``law``'s files for ``target`` (``c`` or ``python``) in ``precision`` (module
    docstring)."""
    toolchain = shutil.which("arm-none-eabi-gcc") if mcu else None
    data = {
        "format": RECORD_FORMAT, "modelgen": __version__, "package": package_fingerprint(),
        "libraries": [library_version(name) for name in LIBRARIES],
        "target": target, "precision": precision, "mcu": mcu, "toolchain": toolchain,
        "arm": _plain(law.model.arm), "constraint": law.constraint.canonical,
        "decomposition": _plain(law.decomposition), "gains": _plain(law.gains),
        "settings": _plain(law.settings), "name": law.name,
    }
    text = json.dumps(data, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def _record_path(folder: Path, law: ControlLaw, key: str) -> Path:
    return folder / f"{safe_stem(law.model.arm.name)}-{key[:24]}.json"


#: A file as the record holds it: its name (relative to the output folder) and its text.
NamedText = tuple[str, str]


def _load(path: Path, key: str) -> list[NamedText] | None:
    record = load_record(path, RECORD_KIND, key, RECORD_MAX_BYTES)
    if record is None:
        return None
    files = record.get("files")
    if record.get("format") != RECORD_FORMAT or not (
            isinstance(files, list) and 0 < len(files) <= MAX_FILES and all(
                isinstance(f, list) and len(f) == 2 and all(isinstance(s, str) for s in f)
                and _FILE_NAME.fullmatch(f[0]) for f in files)):
        log.warning("ignoring the emitted-files record %s (not a list of (file name, text) "
                    "pairs of this format); emitting afresh", path)
        return None
    return [(name, text) for name, text in files]


def _store(path: Path, key: str, files: list[NamedText]) -> None:
    store_record(path, RECORD_KIND, key,
                 {"format": RECORD_FORMAT, "files": [list(f) for f in files]}, RECORD_MAX_BYTES)


def emitted_files(law: ControlLaw, target: str, precision: str, mcu: bool,
                  render: Callable[[], list[NamedText]]) -> tuple[list[NamedText], bool]:
    """The files (name, text) of ``law`` for ``target`` in ``precision``: an earlier
    emission's from the cache when its key matches (:func:`emission_key`), else ``render()``'s,
    kept for the next time. Returns the files and whether they came from the cache. Without
    a usable cache folder or key it renders every time."""
    secret = cache_secret()
    folder = trusted_dir("emitted") if secret is not None else None
    if secret is None or folder is None:
        return render(), False
    key = emission_key(law, target, precision, mcu)
    path = _record_path(folder, law, key)
    files = _load(path, key)
    if files is not None:
        return files, True
    files = render()
    _store(path, key, files)
    return files, False


__all__ = ["LIBRARIES", "MAX_FILES", "NamedText", "RECORD_FORMAT", "RECORD_KIND",
           "RECORD_MAX_BYTES", "emission_key", "emitted_files"]
