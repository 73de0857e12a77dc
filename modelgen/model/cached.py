"""Derivations in the disk cache: the key of an entry, and reading and writing one entry.

An entry is one JSON file in the trusted cache folder (:func:`modelgen.cache.trusted_dir`),
``{"format": CACHE_FORMAT, "key": <key>, "symbolic": <data>}``, named after the arm and the
key. The key hashes the description (the links' fields among it), modelgen's, SymPy's and CasADi's
versions and every file of the package, so that a changed derivation never reuses an entry
made by the old one. What the data means is the caller's (:mod:`modelgen.model.derive`):
it passes the encoding and decoding in.
"""

from __future__ import annotations

import hashlib
import logging
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

import casadi as ca

from .._version import __version__
from ..cache import (
    cache_secret,
    library_version,
    load_record,
    package_fingerprint,
    safe_stem,
    store_record,
)
from .arm import Arm

log = logging.getLogger(__name__)

T = TypeVar("T")

#: Bump when the cached content changes (3: the damping matrix among the outputs; 4: M by the
#: composite-rigid-body recursion where it is shorter).
CACHE_FORMAT = 4
#: What the MAC of an entry names it (see :func:`modelgen.cache.seal`).
ENTRY_KIND = "entry"
#: Largest cache entry read [bytes].
CACHE_ENTRY_MAX_BYTES = 64 * 2**20
def cache_key(arm: Arm, *, symbolic_parameters: bool = False) -> str:
    """Hash of the description (its links' fields among it), whether the physical parameters
    are kept as symbols, modelgen's version and every file of the package
    (:func:`~modelgen.cache.package_fingerprint`: a changed construction, wherever it lives,
    never reuses an entry made by the old one, even without a version bump)."""
    text = (f"{arm.fingerprint()}|{__version__}|{CACHE_FORMAT}|"
            f"{library_version('sympy')}|{ca.__version__}|{package_fingerprint()}")
    if symbolic_parameters:
        text += "|symbolic-parameters"
    return hashlib.sha256(text.encode()).hexdigest()


def entry_path(folder: Path, arm: Arm, key: str) -> Path:
    """Where the entry of ``arm`` under ``key`` lives in the cache folder ``folder``."""
    return folder / f"{safe_stem(arm.name)}-{key[:20]}.json"


def load_entry(path: Path, key: str, decode: Callable[[Any], T]) -> T | None:
    """``decode`` of the data stored at ``path`` under ``key``, or None when the entry is
    missing, untrusted, unauthenticated, stale or broken (warned about; the caller rebuilds), or
    when there is no usable cache key: the cache's sealed-record reader
    (:func:`modelgen.cache.load_record`) reads it. ``decode`` raises any exception for data
    it cannot use."""
    entry = load_record(path, ENTRY_KIND, key, CACHE_ENTRY_MAX_BYTES)
    if entry is None:
        return None
    try:
        if entry.get("format") != CACHE_FORMAT:
            raise ValueError("not a modelgen cache entry of this format")
        return decode(entry["symbolic"])
    except Exception as exc:  # noqa: BLE001 - any broken entry is rebuilt, never fatal
        log.warning("ignoring unreadable cache entry %s (%s); rebuilding", path,
                    str(exc)[:200])
    return None


def store_entry(path: Path, key: str, encode: Callable[[], Any]) -> None:
    """Store ``encode()`` (JSON data) at ``path`` under ``key`` with the cache's sealed-record
    writer (:func:`modelgen.cache.store_record`); a value the format cannot hold
    (``ValueError``, ``RecursionError`` from ``encode``) or a write that fails is warned
    about and skipped: the cache is an optimisation, never fatal. Nothing is encoded without
    a usable cache key."""
    if cache_secret() is None:
        return
    try:
        store_record(path, ENTRY_KIND, key, {"format": CACHE_FORMAT, "symbolic": encode()},
                     CACHE_ENTRY_MAX_BYTES)
    except (ValueError, RecursionError) as exc:  # a node type the format does not know
        log.warning("not caching %s (%s)", path.name, exc)
