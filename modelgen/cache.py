"""The on-disk cache folder and the trust rules for everything read from it.

The cache holds data only (JSON derivations, compiled libraries with a recorded SHA-256, and
small sealed JSON records: emitted files, a constraint's worked-out form, the library of a
plant; :func:`load_record` and :func:`store_record`, keyed by hashes that include
:func:`package_fingerprint` or the code concerned and :func:`library_version`). A folder or
file is trusted only if it is not a symlink, is owned by the current user and is not writable
by group or others; the folder is created with mode 0700. When the
folder cannot be trusted (or is not a folder at all) modelgen warns once and works without
the cache. Files are written to unique temporary names and moved into place with
:func:`os.replace`, so concurrent processes never see a half-written file.

**Authentication.** Whoever can write a file of the cache can write the record beside it, so
the trust rules alone cannot tell a file modelgen wrote from a planted one. Every derivation
entry and every library record is therefore sealed with an HMAC-SHA256 (:func:`seal`,
checked by :func:`unseal` with :func:`hmac.compare_digest` before the file is parsed) keyed by
a random per-user secret of :data:`KEY_BYTES` bytes that the cache folder does not hold: the
key file (:func:`key_path`: ``$MODELGEN_CACHE_KEY``, else ``$XDG_CONFIG_HOME/modelgen/cache-key``,
else ``~/.config/modelgen/cache-key``), created on first use with mode 0600 in a folder of mode
0700, and read under the same rules as the cache (not a symlink, owned by the current user, not
writable by group or others, its folder likewise) and, being a secret, only if group and others
cannot read it. The MAC covers the kind of file, its name and its whole JSON text, so an entry
or record that was changed, written under another key, or copied to another name does not
verify and is rebuilt, never used. When the key file cannot be used modelgen warns once and
works without the cache. A sealed file is one JSON object whose first member is ``"mac"``
(64 hexadecimal digits), followed by the members of the sealed object as written.

What a derivation entry holds, SymPy expressions as data, is :mod:`modelgen.expr_format`'s.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import hmac
import logging
import os
import re
import secrets
import stat
import tempfile
from collections.abc import Iterator
from pathlib import Path

log = logging.getLogger(__name__)

#: Environment variable that sets the cache folder.
CACHE_ENV = "MODELGEN_CACHE_DIR"
#: Environment variable that sets the key file authenticating the cache (see :func:`key_path`).
KEY_ENV = "MODELGEN_CACHE_KEY"
#: Length of the cache's secret key [bytes] (stored as twice as many hexadecimal digits).
KEY_BYTES = 32
#: Longest name part of a cache file built from user text (an arm name) [characters].
STEM_MAX = 40

_warned: set[str] = set()


class UntrustedError(OSError):
    """A cache file or folder fails the trust rules (symlink, owner, permissions, size)."""


def cache_dir() -> Path:
    """The configured cache folder: $MODELGEN_CACHE_DIR, else $XDG_CACHE_HOME/modelgen, else
    ~/.cache/modelgen (not created or checked; see :func:`trusted_dir`)."""
    if os.environ.get(CACHE_ENV):
        return Path(os.environ[CACHE_ENV])
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "modelgen"


def warn_once(message: str) -> None:
    """Log ``message`` as a warning the first time it is seen in this process."""
    if message not in _warned:
        _warned.add(message)
        log.warning("%s", message)


def safe_stem(name: str) -> str:
    """A short file-name part from user text: letters, digits, ``_`` and ``-`` only, at most
    :data:`STEM_MAX` characters (uniqueness comes from the hash that follows it)."""
    return re.sub(r"[^A-Za-z0-9_-]", "_", name)[:STEM_MAX] or "_"


def untrusted_reason(st: os.stat_result) -> str | None:
    """Why a file or folder with status ``st`` (from lstat/fstat) is not trusted, or None."""
    if stat.S_ISLNK(st.st_mode):
        return "is a symlink"
    if st.st_uid != os.getuid():
        return f"is owned by uid {st.st_uid}, not by the current user (uid {os.getuid()})"
    if st.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
        return f"is writable by group or others (mode {stat.S_IMODE(st.st_mode):04o})"
    return None


_unused = [0]  # how many :func:`unused` blocks are open


@contextlib.contextmanager
def unused() -> Iterator[None]:
    """Inside this block the cache is not used at all (``derive --no-cache``): no folder, no
    key (:func:`trusted_dir` and :func:`cache_secret` give None, without a warning), so
    nothing is read from it or written to it."""
    _unused[0] += 1
    try:
        yield
    finally:
        _unused[0] -= 1


def trusted_dir(sub: str | None = None) -> Path | None:
    """The cache folder (or its subfolder ``sub``), created with mode 0700 if missing.

    Returns None, warning once, when the folder is not usable: not a folder, a symlink, not
    owned by the current user, writable by group or others, or not creatable (and, without
    a warning, inside :func:`unused`)."""
    if _unused[0]:
        return None
    folders = [cache_dir()]
    if sub is not None:
        folders.append(folders[0] / sub)
    for folder in folders:
        try:
            folder.mkdir(mode=0o700, parents=folder is folders[0], exist_ok=True)
        except OSError as exc:
            warn_once(f"cache folder {folder} is not usable ({exc.strerror or exc}); "
                      "working without the cache")
            return None
        try:
            st = os.lstat(folder)
        except OSError as exc:  # pragma: no cover - removed between mkdir and lstat
            warn_once(f"cache folder {folder} is not usable ({exc}); working without the cache")
            return None
        reason = untrusted_reason(st)
        if reason is None and not stat.S_ISDIR(st.st_mode):
            reason = "is not a folder"
        if reason is not None:
            warn_once(f"cache folder {folder} {reason}; working without the cache")
            return None
    return folders[-1]


def read_trusted(path: Path, max_bytes: int, *, secret: bool = False) -> bytes | None:
    """The bytes of the cache file ``path``, or None if there is none.

    Opened without following symlinks and checked on the open file: a regular file owned by
    the current user, not writable by group or others (with ``secret``, not readable by them
    either), at most ``max_bytes`` long; otherwise raises :class:`UntrustedError`."""
    flags = (os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_CLOEXEC", 0)
             | getattr(os, "O_NONBLOCK", 0))  # a planted FIFO must not block the open
    try:
        fd = os.open(path, flags)
    except FileNotFoundError:
        return None
    except OSError as exc:
        if os.path.islink(path):
            raise UntrustedError(f"{path} is a symlink") from None
        raise UntrustedError(f"{path} cannot be opened ({exc.strerror or exc})") from None
    with os.fdopen(fd, "rb") as fh:
        st = os.fstat(fh.fileno())
        reason = untrusted_reason(st)
        if reason is None and not stat.S_ISREG(st.st_mode):
            reason = "is not a regular file"
        if reason is None and secret and st.st_mode & (stat.S_IRGRP | stat.S_IROTH):
            reason = f"is readable by group or others (mode {stat.S_IMODE(st.st_mode):04o})"
        if reason is None and st.st_size > max_bytes:
            reason = f"is larger than {max_bytes} bytes"
        if reason is not None:
            raise UntrustedError(f"{path} {reason}")
        data = fh.read(max_bytes + 1)
    if len(data) > max_bytes:
        raise UntrustedError(f"{path} is larger than {max_bytes} bytes")
    return data


def write_atomic(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a unique temporary file (mode 0600) in the same
    folder and :func:`os.replace`; raises OSError."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".tmp-", suffix=path.suffix)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


# ---- the key that authenticates the cache ---------------------------------------------------

_MAC_PREFIX = b'{"mac":"'
_MAC_HEX = 2 * hashlib.sha256().digest_size


def key_path() -> Path:
    """The key file that authenticates the cache: $MODELGEN_CACHE_KEY, else
    $XDG_CONFIG_HOME/modelgen/cache-key, else ~/.config/modelgen/cache-key (outside the cache
    folder; not created or checked, see :func:`cache_secret`)."""
    if os.environ.get(KEY_ENV):
        return Path(os.environ[KEY_ENV])
    base = os.environ.get("XDG_CONFIG_HOME") or str(Path.home() / ".config")
    return Path(base) / "modelgen" / "cache-key"


def _create_key(path: Path) -> None:
    """Write a new random key to ``path`` unless a file is there (a concurrent creator wins:
    the key is written in full to a temporary file first, then linked into place; where the
    file system has no hard links, created exclusively and written)."""
    text = secrets.token_hex(KEY_BYTES).encode() + b"\n"
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".tmp-key-")  # mode 0600
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(text)
        try:
            os.link(tmp, path)
        except FileExistsError:
            pass
        except OSError:  # no hard links here
            flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0)
            try:
                out = os.open(path, flags, 0o600)
            except FileExistsError:
                return
            with os.fdopen(out, "wb") as fh:
                fh.write(text)
    finally:
        os.unlink(tmp)


def _read_key(path: Path) -> bytes:
    """The secret in the key file ``path``, created if missing; raises OSError."""
    folder = path.parent
    folder.mkdir(mode=0o700, parents=True, exist_ok=True)
    reason = untrusted_reason(os.lstat(folder))
    if reason is None and not folder.is_dir():
        reason = "is not a folder"
    if reason is not None:
        raise UntrustedError(f"{folder} {reason}")
    data = read_trusted(path, 4 * KEY_BYTES, secret=True)
    if data is None:
        _create_key(path)
        data = read_trusted(path, 4 * KEY_BYTES, secret=True)
    text = (data or b"").strip()
    if not re.fullmatch(rb"[0-9a-f]{%d}" % (2 * KEY_BYTES), text):
        raise UntrustedError(f"{path} is not a modelgen cache key ({2 * KEY_BYTES} lowercase "
                             "hexadecimal digits)")
    return bytes.fromhex(text.decode())


def cache_secret() -> bytes | None:
    """The per-user secret (:data:`KEY_BYTES` bytes) that authenticates the cache, read from
    :func:`key_path` (created on first use: mode 0600 in a folder of mode 0700), or None,
    warning once, when the key file is untrusted, malformed or cannot be created (the caller
    then works without the cache); None inside :func:`unused`."""
    if _unused[0]:
        return None
    path = key_path()
    try:
        return _read_key(path)
    except OSError as exc:
        detail = str(exc) if isinstance(exc, UntrustedError) else f"{path}: {exc.strerror or exc}"
        warn_once(f"the cache key is not usable ({detail}); working without the cache")
        return None


def _mac(path: Path, kind: str, payload: bytes, key: bytes) -> bytes:
    message = b"modelgen-cache-1\0" + kind.encode() + b"\0" + path.name.encode() + b"\0"
    return hmac.new(key, message + payload, hashlib.sha256).hexdigest().encode()


def seal(path: Path, kind: str, payload: bytes, key: bytes) -> bytes:
    """The text of the cache file ``path`` holding the JSON object ``payload`` (bytes, at least
    one member) under an HMAC-SHA256 keyed by ``key`` over ``kind`` (what the file is), the
    file's name and ``payload``: ``{"mac":"<64 hex>",`` then ``payload`` after its ``{``."""
    if not (payload.startswith(b"{") and payload.endswith(b"}")) or payload.strip() == b"{}":
        raise ValueError("a sealed payload must be a JSON object with members")
    return _MAC_PREFIX + _mac(path, kind, payload, key) + b'",' + payload[1:]


def unseal(path: Path, kind: str, data: bytes, key: bytes) -> bytes:
    """The JSON object (bytes) sealed in ``data``, the text of the cache file ``path`` (see
    :func:`seal`); raises :class:`UntrustedError` when there is no MAC or it does not verify
    (compared with :func:`hmac.compare_digest`)."""
    start = len(_MAC_PREFIX)
    given = data[start:start + _MAC_HEX]
    if not data.startswith(_MAC_PREFIX) or data[start + _MAC_HEX:start + _MAC_HEX + 2] != b'",':
        raise UntrustedError(f"{path} has no MAC (not written by modelgen under this cache key)")
    payload = b"{" + data[start + _MAC_HEX + 2:]
    if not hmac.compare_digest(given, _mac(path, kind, payload, key)):
        raise UntrustedError(f"{path}: its MAC does not verify (changed since modelgen wrote "
                             "it, written under another cache key, or copied from another name)")
    return payload


def library_version(name: str) -> str:
    """The installed version of the Python distribution ``name`` (e.g. ``"sympy"``), for the
    keys of cached results: the imported module's ``__version__`` when it is loaded, else
    the name of its ``<name>-<version>.dist-info`` folder beside the package (found without
    importing it, which for SymPy takes a fraction of a second), else the module's
    ``__version__`` after all; ``"unknown"`` when it is not installed."""
    import importlib
    import importlib.util
    import sys

    module = sys.modules.get(name)
    if module is not None and isinstance(getattr(module, "__version__", None), str):
        return module.__version__
    try:
        spec = importlib.util.find_spec(name)
    except (ImportError, ValueError):
        spec = None
    if spec is None or spec.origin is None:
        return "unknown"
    wanted = re.sub(r"[-_.]+", "_", name).lower()
    for info in sorted(Path(spec.origin).parent.parent.glob("*.dist-info")):
        stem, _, version = info.name[:-len(".dist-info")].partition("-")
        if re.sub(r"[-_.]+", "_", stem).lower() == wanted and version:
            return version
    return str(getattr(importlib.import_module(name), "__version__", "unknown"))


def load_record(path: Path, kind: str, key: str, max_bytes: int) -> dict | None:
    """The members of the sealed JSON record at ``path`` (:func:`seal`, ``kind``) made under
    ``key`` (its ``"key"`` member), or None: when there is no usable cache key or no record,
    and, warned about, when the record is untrusted, does not verify, is not JSON or is of
    another key (the caller then works the content out afresh). The caller checks the
    members it uses."""
    import json

    secret = cache_secret()
    if secret is None:
        return None
    try:
        data = read_trusted(path, max_bytes)
        if data is None:
            return None
        record = json.loads(unseal(path, kind, data, secret))
        if not isinstance(record, dict) or record.get("key") != key:
            raise ValueError("not a record of this key")
        return record
    except UntrustedError as exc:
        log.warning("refusing the %s record %s; working it out afresh", kind, exc)
    except (OSError, ValueError) as exc:
        log.warning("ignoring the unreadable %s record %s (%s); working it out afresh", kind,
                    path, str(exc)[:200])
    return None


def store_record(path: Path, kind: str, key: str, members: dict, max_bytes: int) -> None:
    """Keep ``members`` (JSON data) with ``"key": key`` as a sealed record at ``path``; nothing
    without a usable cache key, and a record larger than ``max_bytes`` or a write that fails
    is skipped (the cache is an optimisation, never fatal)."""
    import json

    secret = cache_secret()
    if secret is None:
        return
    payload = json.dumps({"key": key, **members}, separators=(",", ":")).encode()
    if len(payload) > max_bytes - 200:
        log.info("not keeping the %s record %s (%d bytes)", kind, path.name, len(payload))
        return
    try:
        write_atomic(path, seal(path, kind, payload, secret))
    except OSError as exc:
        log.warning("could not keep the %s record %s (%s)", kind, path, exc)


#: Largest package file hashed into :func:`package_fingerprint` [bytes] (the package's own
#: sources).
_SOURCE_MAX_BYTES = 4 * 2**20


@functools.cache
def package_fingerprint() -> str:
    """SHA-256 over the names and contents of every file of this package (``modelgen/``: its
    modules, templates and bundled data, sorted by path; byte code left out)."""
    root = Path(__file__).resolve().parent
    digest = hashlib.sha256()
    paths = sorted(p for p in root.rglob("*") if "__pycache__" not in p.parts
                   and p.suffix != ".pyc" and p.is_file() and not p.is_symlink())
    for path in paths:
        with path.open("rb") as fh:
            data = fh.read(_SOURCE_MAX_BYTES + 1)
        digest.update(str(path.relative_to(root)).encode() + b"\0")
        digest.update(hashlib.sha256(data).digest())
    return digest.hexdigest()
