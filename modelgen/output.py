"""Safe file output: the one writer behind every file modelgen writes.

Rules (:class:`OutputFolder`):

* A file counts as modelgen's own when a manifest in its folder records its name and the
  file's current SHA-256 equals the recorded hash. The manifests are ``manifest.json`` (written
  by :func:`modelgen.emit.emit` beside the emitted code) and :data:`FILES_MANIFEST` (written by
  this module for every other output: reports, CSVs, plots, LaTeX); both have the schema
  ``{"generator": {...}, "files": {name: sha256}}``, by which a manifest itself is recognised.
* Any other existing file (no record, or edited since: the hash differs) is refused unless
  ``force``. A symbolic link at a target name is refused; with ``force`` the link itself is
  replaced, never its target. A folder in the way is always refused.
* Each file is written as a temporary file in the target folder and moved into place with
  ``os.replace`` (atomic; never follows a link at the target name).
* The output folder must be a folder: a file there, or a path under a file, is a clear error.
* A write that records its files (the check, the files and the manifest's read-merge-write)
  holds an exclusive lock (``flock``) on :data:`LOCK_FILE` in the folder (removed again when
  released), so that processes writing into one folder at once keep each other's records; a
  writer waits at most :data:`LOCK_TIMEOUT` seconds for it, and then writes nothing.

Every problem raises an :class:`OutputError` (or the ``error`` class given), never an OSError.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import re
import stat
import tempfile
import time
from collections.abc import Iterable, Iterator, Mapping
from pathlib import Path

from .errors import ModelgenError

#: The manifest of the files written through this module (reports, CSVs, plots, LaTeX).
FILES_MANIFEST = ".modelgen-files.json"
#: The manifest :func:`modelgen.emit.emit` writes beside the emitted code (same ``files`` map).
EMIT_MANIFEST = "manifest.json"
#: Manifests consulted for the record of a file (in this order).
MANIFESTS = (FILES_MANIFEST, EMIT_MANIFEST)
#: The lock file beside the manifest, held while the manifest is read, merged and written.
LOCK_FILE = ".modelgen-files.lock"
#: The longest wait for the manifest's lock [s].
LOCK_TIMEOUT = 30.0
#: A manifest larger than this [bytes] is not one of modelgen's.
_MAX_MANIFEST_BYTES = 16 * 1024 * 1024
_SHA256 = re.compile(r"[0-9a-f]{64}")

__all__ = ["EMIT_MANIFEST", "FILES_MANIFEST", "LOCK_FILE", "OutputError", "OutputFolder",
           "check_file", "is_manifest", "sha256", "write_file", "write_files"]


class OutputError(ModelgenError):
    """Writing an output file was refused or failed (a user's file, a link or a folder in the
    way, a file where a folder should be, an unwritable folder)."""


def sha256(data: bytes) -> str:
    """The hex SHA-256 of ``data``."""
    return hashlib.sha256(data).hexdigest()


def _open_regular(path: Path, limit: int | None = None) -> int | None:
    """A descriptor of a regular file opened without following a link and without blocking
    on a FIFO, or None when it is missing, not a regular file or larger than ``limit``."""
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0)
                     | getattr(os, "O_NONBLOCK", 0))
    except OSError:
        return None
    try:
        info = os.fstat(fd)
        if stat.S_ISREG(info.st_mode) and (limit is None or info.st_size <= limit):
            return fd
    except OSError:
        pass
    os.close(fd)
    return None


def read_regular_file(path: Path, limit: int) -> bytes | None:
    """The bytes of a regular file of at most ``limit`` bytes (not following a link), or
    None when it is missing, not a regular file, unreadable or larger."""
    fd = _open_regular(path, limit)
    if fd is None:
        return None
    try:
        data = os.read(fd, limit + 1)
        return data if len(data) <= limit else None
    except OSError:
        return None
    finally:
        os.close(fd)


def _file_sha256(path: Path) -> str | None:
    """The hex SHA-256 of a regular file's content (not following a link), or None."""
    fd = _open_regular(path)
    if fd is None:
        return None
    try:
        digest = hashlib.sha256()
        while chunk := os.read(fd, 1 << 20):
            digest.update(chunk)
        return digest.hexdigest()
    except OSError:
        return None
    finally:
        os.close(fd)


def is_manifest(document: object) -> bool:
    """Whether a parsed JSON document has the schema of modelgen's manifests: an object with a
    ``generator`` object and a ``files`` object mapping file names to SHA-256 hex digests."""
    if not isinstance(document, dict) or not isinstance(document.get("generator"), dict):
        return False
    files = document.get("files")
    return isinstance(files, dict) and all(
        isinstance(k, str) and isinstance(v, str) and _SHA256.fullmatch(v)
        for k, v in files.items())


def _read_manifest(path: Path) -> dict[str, str] | None:
    """The ``files`` map of the manifest at ``path`` (a regular file, not a link), or None when
    there is none or it is not one of modelgen's."""
    try:
        info = os.lstat(path)
    except OSError:
        return None
    if not stat.S_ISREG(info.st_mode) or info.st_size > _MAX_MANIFEST_BYTES:
        return None
    try:
        document = json.loads(path.read_bytes().decode("utf-8"))
    except (OSError, ValueError, RecursionError):
        return None
    return dict(document["files"]) if is_manifest(document) else None


def _check_name(name: str, error: type[ModelgenError]) -> None:
    if not name or name in (".", "..") or "/" in name or "\\" in name or "\0" in name:
        raise error(f"{name!r} is not a plain file name")


class OutputFolder:
    """One output folder and the rules for writing into it (see the module docstring).

    ``manifest`` is the file name under which :meth:`write` records what it wrote (``None``:
    record nothing, because the files written include their own manifest, as ``emit`` does).
    ``error`` is the :class:`~modelgen.errors.ModelgenError` subclass raised.
    """

    def __init__(self, folder: str | Path, *, force: bool = False,
                 manifest: str | None = FILES_MANIFEST,
                 error: type[ModelgenError] = OutputError) -> None:
        self.folder = Path(folder)
        self.force = force
        self.manifest = manifest
        self.error = error

    # ---- what is there ---------------------------------------------------------------------

    def records(self) -> dict[str, str]:
        """``{name: sha256}`` of the files modelgen recorded in this folder's manifests."""
        out: dict[str, str] = {}
        for name in reversed(MANIFESTS):
            out.update(_read_manifest(self.folder / name) or {})
        return out

    def is_own(self, name: str, records: Mapping[str, str] | None = None) -> bool:
        """Whether ``name`` in this folder is modelgen's: a manifest (by its schema), or a
        regular file whose current hash is the one recorded for it."""
        path = self.folder / name
        if name in MANIFESTS:
            return _read_manifest(path) is not None
        recorded = (self.records() if records is None else records).get(name)
        return recorded is not None and _file_sha256(path) == recorded

    def _check_folder(self) -> None:
        """The folder is a folder, or can be made one (no file on the way to it)."""
        folder = self.folder
        if folder.exists():
            if not folder.is_dir():
                raise self.error(f"{folder}: not a folder (a file is in the way); give the "
                                 "path of a folder")
            return
        for parent in folder.parents:
            if parent.exists() or parent.is_symlink():
                if not parent.is_dir():
                    raise self.error(f"{folder}: cannot create the folder: {parent} is a file, "
                                     "not a folder")
                return

    def check(self, names: Iterable[str]) -> None:
        """Raise ``error`` unless every name can be written under the rules (nothing is
        written). Call it before long computations, so that a refusal costs nothing."""
        names = list(dict.fromkeys(names))
        for name in names:
            _check_name(name, self.error)
            if name == self.manifest or (self.manifest and name == LOCK_FILE):
                raise self.error(f"{self.folder / name}: the name is reserved for modelgen's "
                                 "record of the files it wrote; choose another")
        self._check_folder()
        if not self.folder.is_dir():
            return
        targets = names + ([self.manifest] if self.manifest and self.manifest not in names
                           else [])
        records = self.records()
        foreign, links, folders = [], [], []
        for name in targets:
            path = self.folder / name
            try:
                info = os.lstat(path)
            except FileNotFoundError:
                continue
            except OSError as exc:
                raise self.error(f"{path}: cannot check the file ({exc.strerror})") from None
            if stat.S_ISLNK(info.st_mode):
                if not self.force:
                    links.append(str(path))
            elif stat.S_ISDIR(info.st_mode):
                folders.append(str(path))
            elif not self.force and not self.is_own(name, records):
                foreign.append(str(path))
        problems = []
        if folders:
            problems.append(f"cannot write {', '.join(folders)}: a folder is in the way")
        if links:
            problems.append("refusing to write through symbolic links: " + ", ".join(links)
                            + " (use --force to replace the links themselves)")
        if foreign:
            problems.append("refusing to overwrite files modelgen did not generate (or that "
                            "changed since it wrote them): " + ", ".join(foreign)
                            + " (use --force to overwrite)")
        if problems:
            raise self.error("; ".join(problems))

    # ---- writing ---------------------------------------------------------------------------

    def write(self, files: Mapping[str, bytes | str]) -> list[Path]:
        """Write ``{name: content}`` (text is UTF-8) into the folder under the rules, then
        record their hashes in the manifest (a file that already holds its content is left
        untouched, its time kept). Returns the written paths, in order."""
        self.check(files)
        try:
            self.folder.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise self.error(f"{self.folder}: cannot create the folder "
                             f"({exc.strerror or exc})") from None
        data = {name: content.encode("utf-8") if isinstance(content, str) else bytes(content)
                for name, content in files.items()}
        if not self.manifest:
            return [self._replace(name, content) for name, content in data.items()]
        with self._locked():  # the check, the files and their records: one writer at a time
            self.check(files)
            written = [self.folder / name if self._holds(name, content)
                       else self._replace(name, content) for name, content in data.items()]
            self._record({name: sha256(content) for name, content in data.items()})
        return written

    def _record(self, hashes: Mapping[str, str]) -> None:
        """Merge ``{name: sha256}`` into the manifest (the caller holds the folder's lock)."""
        assert self.manifest is not None
        from ._version import __version__

        old = _read_manifest(self.folder / self.manifest) or {}
        files = {name: digest for name, digest in old.items()
                 if (self.folder / name).is_file() and name not in hashes}
        files.update(hashes)
        document = {"generator": {"modelgen": __version__},
                    "files": dict(sorted(files.items()))}
        self._replace(self.manifest, (json.dumps(document, indent=2, sort_keys=True)
                                      + "\n").encode("utf-8"))

    @contextlib.contextmanager
    def _locked(self) -> Iterator[None]:
        """Hold an exclusive ``flock`` on :data:`LOCK_FILE` in the folder, waiting at most
        :data:`LOCK_TIMEOUT` s. The file is created (never followed through a link) and
        removed again by its holder, so no lock file stays behind: a lock taken on a file
        that was removed meanwhile is dropped and taken again on the new one. Without
        ``fcntl`` (not POSIX) no lock is taken."""
        try:
            import fcntl
        except ImportError:  # pragma: no cover - POSIX has it
            yield
            return
        path = self.folder / LOCK_FILE
        deadline = time.monotonic() + LOCK_TIMEOUT
        delay = 0.001
        while True:
            try:
                fd = os.open(path, os.O_RDWR | os.O_CREAT | getattr(os, "O_NOFOLLOW", 0)
                             | getattr(os, "O_NONBLOCK", 0), 0o600)
            except OSError as exc:
                raise self.error(f"{path}: cannot open the manifest's lock "
                                 f"({exc.strerror or exc}; a symbolic link is refused)"
                                 ) from None
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                os.close(fd)
                if time.monotonic() > deadline:
                    raise self.error(f"{path}: another process has held the manifest's lock "
                                     f"for more than {LOCK_TIMEOUT:g} s; try again when it "
                                     "has finished") from None
                time.sleep(delay)
                delay = min(2 * delay, 0.005)
                continue
            except OSError as exc:
                os.close(fd)
                raise self.error(f"{path}: cannot lock the manifest ({exc.strerror or exc})"
                                 ) from None
            try:
                held, named = os.fstat(fd), os.lstat(path)
            except OSError:
                named = None
            if named is not None and stat.S_ISREG(held.st_mode) \
                    and (held.st_dev, held.st_ino) == (named.st_dev, named.st_ino):
                break
            os.close(fd)     # removed (or replaced) by its holder meanwhile: take it again
        try:
            yield
        finally:
            try:
                os.unlink(path)
            except OSError:
                pass
            os.close(fd)

    def _holds(self, name: str, content: bytes) -> bool:
        """Whether ``name`` is a regular file (not a link) of this folder that already holds
        exactly ``content``: left as it is (its time kept, so what was built from it, such as
        Python's byte code of an emitted module, stays valid)."""
        path = self.folder / name
        try:
            st = os.lstat(path)
            if not stat.S_ISREG(st.st_mode) or st.st_size != len(content):
                return False
            with open(path, "rb") as fh:
                return fh.read(len(content) + 1) == content
        except OSError:
            return False

    def _replace(self, name: str, content: bytes) -> Path:
        """Write ``content`` to a temporary file in the folder and move it to ``name``."""
        path = self.folder / name
        try:
            fd, tmp = tempfile.mkstemp(dir=self.folder, prefix=f".{name}.", suffix=".tmp")
        except OSError as exc:
            raise self.error(f"{path}: cannot write ({exc.strerror or exc})") from None
        try:
            with os.fdopen(fd, "wb") as fh:
                fh.write(content)
                os.fchmod(fh.fileno(), 0o666 & ~_umask())
            os.replace(tmp, path)
        except OSError as exc:
            try:
                os.unlink(tmp)
            except OSError:
                pass
            raise self.error(f"{path}: cannot write ({exc.strerror or exc})") from None
        return path


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def write_files(folder: str | Path, files: Mapping[str, bytes | str], *, force: bool = False,
                error: type[ModelgenError] = OutputError) -> list[Path]:
    """Write ``{name: content}`` into ``folder`` (see :class:`OutputFolder`), recorded in
    :data:`FILES_MANIFEST`. Returns the written paths."""
    return OutputFolder(folder, force=force, error=error).write(files)


def _split(path: str | Path, suffix: str | None, what: str,
           error: type[ModelgenError]) -> tuple[Path, str]:
    path = Path(path)
    if str(path) in ("", ".") or path.name in ("", ".", "..") \
            or (path.is_dir() and not path.is_symlink()):
        raise error(f"{path}: is a folder; give the name of the {what} to write")
    if suffix is not None and path.suffix.lower() != suffix:
        raise error(f"{path}: the {what} is written as {suffix[1:].upper()}: the file name "
                    f"must end in {suffix}")
    return path.parent, path.name


def check_file(path: str | Path, *, force: bool = False, suffix: str | None = None,
               what: str = "file", error: type[ModelgenError] = OutputError) -> None:
    """Raise ``error`` unless :func:`write_file` could write ``path`` (a file name ending in
    ``suffix``, e.g. ".png", when given); writes nothing."""
    folder, name = _split(path, suffix, what, error)
    OutputFolder(folder, force=force, error=error).check([name])


def write_file(path: str | Path, content: bytes | str, *, force: bool = False,
               suffix: str | None = None, what: str = "file",
               error: type[ModelgenError] = OutputError) -> Path:
    """Write one file under the rules of :class:`OutputFolder` (its folder is created);
    ``suffix`` (e.g. ".png"): the name must end in it. Returns the path."""
    folder, name = _split(path, suffix, what, error)
    return OutputFolder(folder, force=force, error=error).write({name: content})[0]
