"""C source to a shared library in the cache folder, under the cache's rules of trust.

A library is keyed by the SHA-256 of what determines it (the C source, the headers it
includes, the compiler and its flags) and lives in the ``clib`` folder of the cache (see
:mod:`modelgen.cache`) as ``lib<name>-<key>-<sha>.so``, beside a JSON record
``lib<name>-<key>.json`` of its own SHA-256. A cached library is returned only if it and its
record pass the trust rules (not a symlink, owned by the current user, not writable by group or
others) and the library's hash matches the record; otherwise it is rebuilt. A build compiles a
private copy of the sources into a unique temporary file that is moved into place with
:func:`os.replace` (the record likewise), so concurrent builds of the same source all succeed.
When the cache folder cannot be trusted, libraries go to a private temporary folder of this
process instead.

:func:`compile_library` raises :class:`CompileError`; :func:`compiled_library` is the same for
callers that have a fallback: it warns once and returns None (no compiler, a failed build).
"""

from __future__ import annotations

import atexit
import hashlib
import json
import os
import re
import shutil
import subprocess
import tempfile
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import TypeVar

from .cache import (
    UntrustedError,
    read_trusted,
    safe_stem,
    sha256_file,
    trusted_dir,
    warn_once,
    write_atomic,
)
from .errors import ModelgenError

T = TypeVar("T")

#: Flags of a library built for speed (no warnings asked for: generated code).
FAST_FLAGS = ("-O2",)
#: Largest compiled library or library record read from the cache [bytes].
LIBRARY_MAX_BYTES = 256 * 2**20
#: Largest source or header compiled [bytes].
SOURCE_MAX_BYTES = 64 * 2**20
#: Longest a compiler run may take [s].
COMPILE_TIMEOUT_S = 900.0

_LIBRARY_NAME = re.compile(r"lib[A-Za-z0-9_-]+-[0-9a-f]{16}-[0-9a-f]{16}\.so")
_FILE_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.-]{0,99}\.[ch]")
_private_dir: Path | None = None


class CompileError(ModelgenError):
    """The C compiler is missing or rejected the code."""


def compiler() -> str | None:
    """The C compiler on PATH (``cc`` or ``gcc``), or None."""
    return shutil.which("cc") or shutil.which("gcc")


def library_folder() -> Path:
    """The trusted ``clib`` cache folder, or (warning once) a private temporary folder of this
    process when the cache folder cannot be trusted."""
    global _private_dir
    folder = trusted_dir("clib")
    if folder is not None:
        return folder
    if _private_dir is None:
        _private_dir = Path(tempfile.mkdtemp(prefix="modelgen-clib-"))
        atexit.register(shutil.rmtree, _private_dir, ignore_errors=True)
    return _private_dir


def _as_bytes(text: str | bytes, what: str) -> bytes:
    data = text.encode() if isinstance(text, str) else bytes(text)
    if len(data) > SOURCE_MAX_BYTES:
        raise CompileError(f"{what} is larger than {SOURCE_MAX_BYTES} bytes")
    return data


def library_key(source: str | bytes, headers: Mapping[str, str | bytes], cc: str,
                flags: Sequence[str]) -> str:
    """The 16-hex-digit key of a library: SHA-256 of the source, the headers (by name), the
    compiler and the flags."""
    digest = hashlib.sha256(_as_bytes(source, "the C source"))
    for name in sorted(headers):
        digest.update(b"\0" + name.encode() + b"\0" + _as_bytes(headers[name], name))
    digest.update(b"\0" + cc.encode() + b"\0" + " ".join(flags).encode())
    return digest.hexdigest()[:16]


def _recorded_library(folder: Path, record: Path) -> Path | None:
    """The library the record names, if both are trusted and the library's SHA-256 matches the
    record; else None."""
    try:
        data = read_trusted(record, 4096)
        if data is None:
            return None
        entry = json.loads(data)
        name, digest = entry["library"], entry["sha256"]
        if not isinstance(name, str) or not _LIBRARY_NAME.fullmatch(name):
            raise ValueError("bad library name")
        library = folder / name
        actual = sha256_file(library, LIBRARY_MAX_BYTES)
        if actual is None:
            return None
        if actual != digest:
            raise ValueError(f"{library} does not match its recorded SHA-256")
        return library
    except UntrustedError as exc:
        warn_once(f"refusing the compiled library ({exc}); rebuilding")
    except (OSError, ValueError, KeyError, TypeError) as exc:
        warn_once(f"ignoring the compiled library recorded in {record} ({exc}); rebuilding")
    return None


def _build(cmd_prefix: list[str], sources: Mapping[str, bytes], main: str, folder: Path,
           stem: str, record: Path) -> Path:
    """Compile a private copy of ``sources`` (``main`` the file compiled) into a unique
    temporary file, then move it to its content-addressed name and record its SHA-256 (both
    with :func:`os.replace`: a concurrent build of the same source just replaces one good
    library with another)."""
    fd, tmp_name = tempfile.mkstemp(dir=folder, prefix=f".tmp-{stem}-", suffix=".so")
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        with tempfile.TemporaryDirectory(prefix="modelgen-build-") as build:
            for name, data in sources.items():
                (Path(build) / name).write_bytes(data)
            cmd = [*cmd_prefix, "-o", str(tmp), str(Path(build) / main), "-lm"]
            try:
                result = subprocess.run(cmd, capture_output=True, text=True, check=False,
                                        timeout=COMPILE_TIMEOUT_S)
            except subprocess.TimeoutExpired:
                raise CompileError(f"{' '.join(cmd)} took longer than "
                                   f"{COMPILE_TIMEOUT_S:g} s") from None
            if result.returncode != 0:
                raise CompileError(f"{' '.join(cmd)} failed:\n{result.stderr[-4000:]}")
        os.chmod(tmp, 0o700)
        digest = hashlib.sha256(tmp.read_bytes()).hexdigest()
        library = folder / f"{stem}-{digest[:16]}.so"
        os.replace(tmp, library)
    finally:
        tmp.unlink(missing_ok=True)
    write_atomic(record, json.dumps({"library": library.name, "sha256": digest}).encode())
    return library


def compile_library(source: str | bytes, name: str, *,
                    headers: Mapping[str, str | bytes] | None = None,
                    flags: Sequence[str] = FAST_FLAGS, rebuild: bool = False) -> Path:
    """The shared library of the C ``source``, built once and cached (see the module notes).

    ``name`` names the library (sanitised to letters, digits, ``_`` and ``-``); ``headers``
    maps file names (``foo.h``) to the text of headers the source includes; ``flags`` are the
    compiler flags (``-shared -fPIC`` and ``-lm`` are added); ``rebuild`` skips the cached
    library (a library that failed to load). Raises :class:`CompileError` with the compiler's
    message, or when there is no compiler or the library cannot be written."""
    headers = dict(headers or {})
    for header in headers:
        if not isinstance(header, str) or not _FILE_NAME.fullmatch(header):
            raise CompileError(f"bad header file name {str(header)[:60]!r}")
    cc = compiler()
    if cc is None:
        raise CompileError("no C compiler (cc or gcc) on PATH")
    flags = tuple(str(f) for f in flags)
    stem = f"lib{safe_stem(name)}-{library_key(source, headers, cc, flags)}"
    folder = library_folder()
    record = folder / f"{stem}.json"
    if not rebuild:
        library = _recorded_library(folder, record)
        if library is not None:
            return library
    main = f"{safe_stem(name)}.c"
    sources = {h: _as_bytes(text, h) for h, text in headers.items()}
    if main in sources:
        raise CompileError(f"a header is named like the source {main}")
    sources[main] = _as_bytes(source, "the C source")
    try:
        return _build([cc, *flags, "-shared", "-fPIC"], sources, main, folder, stem, record)
    except OSError as exc:
        raise CompileError(f"cannot build the C library in {folder} ({exc})") from None


def compiled_library(source: str | bytes, name: str, *,
                     headers: Mapping[str, str | bytes] | None = None,
                     flags: Sequence[str] = FAST_FLAGS, rebuild: bool = False) -> Path | None:
    """:func:`compile_library`, or None with one warning where there is no C compiler or the
    build fails (for callers with an interpreted fallback)."""
    try:
        return compile_library(source, name, headers=headers, flags=flags, rebuild=rebuild)
    except CompileError as exc:
        warn_once(f"cannot compile {safe_stem(name)} ({str(exc)[:300]}); using the "
                  "interpreted path")
        return None


def load_library(build: Callable[[bool], Path], load: Callable[[Path], T]) -> T:
    """``load(build(False))``; a library that fails to load (``OSError`` or ``RuntimeError``
    from ``load``: a corrupt file) is rebuilt once with ``build(True)``. Raises
    :class:`CompileError` when the rebuilt library does not load either."""
    library = build(False)
    try:
        return load(library)
    except (OSError, RuntimeError) as exc:
        warn_once(f"the compiled library {library} does not load ({str(exc)[:200]}); "
                  "rebuilding")
    library = build(True)
    try:
        return load(library)
    except (OSError, RuntimeError) as exc:
        raise CompileError(f"the compiled library {library} does not load "
                           f"({str(exc)[:200]})") from None


__all__ = ["FAST_FLAGS", "LIBRARY_MAX_BYTES", "CompileError", "compile_library",
           "compiled_library", "compiler", "library_folder", "library_key", "load_library"]
