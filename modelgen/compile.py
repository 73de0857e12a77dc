"""C source to a shared library in the cache folder, under the cache's rules of trust.

A library is keyed by the SHA-256 of what determines it (the C source, the headers it
includes, the compiler and its flags) and lives in the ``clib`` folder of the cache (see
:mod:`modelgen.cache`) as ``lib<name>-<key>-<sha>.so``, beside a JSON record
``lib<name>-<key>.json`` of its name and its own SHA-256, sealed with the cache's MAC
(:func:`modelgen.cache.seal`, kind ``"clib"``; it covers the record's name, hence the key, the
library's name and its SHA-256). A cached library is used only if it and its record pass the
trust rules (not a symlink, owned by the current user, not writable by group or others), the
record's MAC verifies, the record names the library of its own key, and the library's bytes
have the recorded SHA-256; otherwise it is rebuilt, never loaded.

No check and load race (TOCTOU): the library is read once, through a descriptor opened without
following symlinks and checked on the open file; those bytes are hashed and compared with the
record, and then written to a fresh file in a folder private to this process (created with
:func:`tempfile.mkdtemp`, mode 0700, inside the same trusted folder, removed at exit), whose
path :func:`compile_library` returns for loading. A library replaced or rewritten in the cache
after the check is therefore never the one loaded; a freshly built library is handed over the
same way, from the bytes that were hashed for its record.

A build compiles a private copy of the sources into a unique temporary file that is moved into
place with :func:`os.replace` (the record likewise), so concurrent builds of the same source
all succeed. When the cache folder or its key cannot be used, libraries go to a private
temporary folder of this process instead, their records sealed with a key of this process.

:func:`compile_library` raises :class:`CompileError`; :func:`compiled_library` is the same for
callers that have a fallback: it warns once and returns None (no compiler, a failed build).
"""

from __future__ import annotations

import atexit
import hashlib
import hmac
import json
import os
import re
import secrets
import shutil
import subprocess
import tempfile
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import TypeVar

from .cache import (
    UntrustedError,
    cache_secret,
    read_trusted,
    safe_stem,
    seal,
    trusted_dir,
    unseal,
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
_SHA256 = re.compile(r"[0-9a-f]{64}")
#: What the MAC of a library record names it (see :func:`modelgen.cache.seal`).
RECORD_KIND = "clib"
_private_dir: Path | None = None
#: The key of the records in :data:`_private_dir` (that folder lives only as long as this process).
_PROCESS_KEY = secrets.token_bytes(32)
#: Per library folder, the folder private to this process that holds the copies it loads.
_loaded_dirs: dict[Path, Path] = {}


class CompileError(ModelgenError):
    """The C compiler is missing or rejected the code."""


def compiler() -> str | None:
    """The C compiler on PATH (``cc`` or ``gcc``), or None."""
    return shutil.which("cc") or shutil.which("gcc")


def _remove_at_exit(folder: Path) -> None:
    """Remove ``folder`` when this process exits (not when a forked child does)."""
    pid = os.getpid()
    atexit.register(lambda: os.getpid() == pid and shutil.rmtree(folder, ignore_errors=True))


def _library_place() -> tuple[Path, bytes]:
    """The folder libraries are built in and the key of their records: the trusted ``clib``
    cache folder and the cache key, or (warning once) a private temporary folder of this
    process and a key of this process when either cannot be used."""
    global _private_dir
    folder = trusted_dir("clib")
    if folder is not None:
        secret = cache_secret()
        if secret is not None:
            return folder, secret
    if _private_dir is None:
        _private_dir = Path(tempfile.mkdtemp(prefix="modelgen-clib-"))
        _remove_at_exit(_private_dir)
    return _private_dir, _PROCESS_KEY


def library_folder() -> Path:
    """The trusted ``clib`` cache folder, or (warning once) a private temporary folder of this
    process when the cache folder or its key cannot be used."""
    return _library_place()[0]


def _loadable_copy(folder: Path, name: str, data: bytes) -> Path:
    """``data`` (a library's checked bytes) written as ``name`` in a folder private to this
    process inside ``folder`` (mode 0700, removed at exit): the file to load."""
    loaded = _loaded_dirs.get(folder)
    if loaded is None or not loaded.is_dir():
        loaded = _loaded_dirs[folder] = Path(tempfile.mkdtemp(dir=folder, prefix=".loaded-"))
        _remove_at_exit(loaded)
    path = loaded / name
    write_atomic(path, data)
    return path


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


def _recorded_library(folder: Path, record: Path, secret: bytes) -> Path | None:
    """A private copy (:func:`_loadable_copy`) of the library the record names, if both are
    trusted, the record's MAC verifies under ``secret``, it names the library of its own key
    and the library's bytes have the recorded SHA-256; else None (warned about, unless there
    is no record or no library)."""
    try:
        data = read_trusted(record, 4096)
        if data is None:
            return None
        entry = json.loads(unseal(record, RECORD_KIND, data, secret))
        name, digest = entry["library"], entry["sha256"]
        if not isinstance(name, str) or not _LIBRARY_NAME.fullmatch(name):
            raise ValueError("bad library name")
        if not isinstance(digest, str) or not _SHA256.fullmatch(digest):
            raise ValueError("bad SHA-256")
        if name != f"{record.stem}-{digest[:16]}.so":
            raise ValueError(f"it names {name}, not the library of its own key {record.stem}")
        library = folder / name
        content = read_trusted(library, LIBRARY_MAX_BYTES)  # read once: these bytes are loaded
        if content is None:
            return None
        if not hmac.compare_digest(hashlib.sha256(content).hexdigest(), digest):
            raise ValueError(f"{library} does not match its recorded SHA-256")
        return _loadable_copy(folder, name, content)
    except UntrustedError as exc:
        warn_once(f"refusing the compiled library ({exc}); rebuilding")
    except (OSError, ValueError, KeyError, TypeError) as exc:
        warn_once(f"ignoring the compiled library recorded in {record} ({exc}); rebuilding")
    return None


def _build(cmd_prefix: list[str], sources: Mapping[str, bytes], main: str, folder: Path,
           stem: str, record: Path, secret: bytes) -> Path:
    """Compile a private copy of ``sources`` (``main`` the file compiled) into a unique
    temporary file, then move it to its content-addressed name and record its SHA-256 in a
    record sealed with ``secret`` (both with :func:`os.replace`: a concurrent build of the same
    source just replaces one good library with another); returns the private copy of the
    bytes hashed (:func:`_loadable_copy`)."""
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
        content = tmp.read_bytes()
        digest = hashlib.sha256(content).hexdigest()
        library = folder / f"{stem}-{digest[:16]}.so"
        os.replace(tmp, library)
    finally:
        tmp.unlink(missing_ok=True)
    payload = json.dumps({"library": library.name, "sha256": digest}).encode()
    write_atomic(record, seal(record, RECORD_KIND, payload, secret))
    return _loadable_copy(folder, library.name, content)


def compile_library(source: str | bytes, name: str, *,
                    headers: Mapping[str, str | bytes] | None = None,
                    flags: Sequence[str] = FAST_FLAGS, rebuild: bool = False) -> Path:
    """The shared library of the C ``source``, built once and cached (see the module notes).

    ``name`` names the library (sanitised to letters, digits, ``_`` and ``-``); ``headers``
    maps file names (``foo.h``) to the text of headers the source includes; ``flags`` are the
    compiler flags (``-shared -fPIC`` and ``-lm`` are added); ``rebuild`` skips the cached
    library (a library that failed to load). Returns the path to load: a private copy of this
    process, made from the very bytes checked against the authenticated record (see the
    module notes). Raises :class:`CompileError` with the compiler's message, or when there is
    no compiler or the library cannot be written."""
    headers = dict(headers or {})
    for header in headers:
        if not isinstance(header, str) or not _FILE_NAME.fullmatch(header):
            raise CompileError(f"bad header file name {str(header)[:60]!r}")
    cc = compiler()
    if cc is None:
        raise CompileError("no C compiler (cc or gcc) on PATH")
    flags = tuple(str(f) for f in flags)
    stem = f"lib{safe_stem(name)}-{library_key(source, headers, cc, flags)}"
    folder, secret = _library_place()
    record = folder / f"{stem}.json"
    if not rebuild:
        library = _recorded_library(folder, record, secret)
        if library is not None:
            return library
    main = f"{safe_stem(name)}.c"
    sources = {h: _as_bytes(text, h) for h, text in headers.items()}
    if main in sources:
        raise CompileError(f"a header is named like the source {main}")
    sources[main] = _as_bytes(source, "the C source")
    try:
        return _build([cc, *flags, "-shared", "-fPIC"], sources, main, folder, stem, record,
                      secret)
    except OSError as exc:
        raise CompileError(f"cannot build the C library in {folder} ({exc})") from None


def recorded_library(name: str, key: str) -> Path | None:
    """The library :func:`compile_library` built for ``name`` under the key ``key``
    (:func:`library_key` of its source, headers, compiler and flags), checked and copied as it
    checks a cached one, without its source; None when there is none or it fails a check."""
    if not re.fullmatch(r"[0-9a-f]{16}", key):
        return None
    folder, secret = _library_place()
    stem = f"lib{safe_stem(name)}-{key}"
    return _recorded_library(folder, folder / f"{stem}.json", secret)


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
           "compiled_library", "compiler", "library_folder", "library_key", "load_library",
           "recorded_library"]
