"""The on-disk cache folder and the trust rules for everything read from it.

The cache holds data only (JSON derivations, compiled controller libraries with a recorded
SHA-256). A folder or file is trusted only if it is not a symlink, is owned by the current
user and is not writable by group or others; the folder is created with mode 0700. When the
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
"""

from __future__ import annotations

import hashlib
import hmac
import json
import logging
import math
import os
import re
import secrets
import stat
import tempfile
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


def trusted_dir(sub: str | None = None) -> Path | None:
    """The cache folder (or its subfolder ``sub``), created with mode 0700 if missing.

    Returns None, warning once, when the folder is not usable: not a folder, a symlink, not
    owned by the current user, writable by group or others, or not creatable."""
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


def sha256_file(path: Path, max_bytes: int) -> str | None:
    """SHA-256 (hex) of the trusted cache file ``path`` (see :func:`read_trusted`), or None if
    there is none."""
    data = read_trusted(path, max_bytes)
    return None if data is None else hashlib.sha256(data).hexdigest()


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
    then works without the cache)."""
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


# ---- a data-only encoding of SymPy expressions ----------------------------------------------
#
# Expressions are stored as a node table: each node is a JSON list ``[tag, ...]`` whose
# arguments are indices of earlier nodes, so shared subexpressions are stored once and the
# decoder never recurses. Only the node types below are known; the decoder builds each node
# through its own constructor without re-evaluation, so a loaded expression is structurally
# identical (``==``, hash and printed code) to the stored one. Nothing read is ever evaluated
# as code.
#
# A table small to store can still be unbounded to compute once SymPy evaluates, rebuilds or
# prints it (``10**(10**1000)``; powers of powers; a float whose mantissa does not match its
# bit count, on which mpmath never returns; a float beyond the range of a double, printed as
# ``inf``). So the values are bounded too, by :func:`node_cost`, on writing (an expression
# outside the bounds is not cached) and on reading: the numbers themselves (integers, both
# parts of a rational, a float's precision, and its value that of a double), the exponents of
# powers, and for every node a degree and a count of exact bits, upper bounds of what expanding
# it and evaluating its exact numbers could produce. A derivation's own tables are far inside
# them (the arms of the benchmarks: integers of 3 bits, exponents -3 to 4, degrees up to 52 and
# exact bits up to 1459, nesting up to 13).

#: Limits on an expression table: its size and nesting.
MAX_NODES = 2_000_000
MAX_DEPTH = 200
#: Largest magnitude of an integer, and of a rational's numerator and denominator: below
#: 2**MAX_INT_BITS (they print as C integer constants).
MAX_INT_BITS = 63
#: Largest precision of a float [bits]; its value must be zero or within the range of a double.
MAX_FLOAT_PRECISION = 1024
#: Largest magnitude of a power's numeric exponent (of both parts of a rational exponent).
MAX_EXPONENT = 64
#: Largest degree of a node: products add their factors' degrees, a power by a number
#: multiplies its base's by the exponent's magnitude, anything else takes its largest argument's.
MAX_DEGREE = 4096
#: Largest count of exact bits of a node: an upper bound of the bits of the rational number its
#: exact numbers evaluate to (sums and products add their arguments', a power by a number
#: multiplies its base's by the exponent's magnitude).
MAX_EXACT_BITS = 32768

#: Symbol names: identifiers only (they end up in emitted code).
_IDENTIFIER = re.compile(r"[A-Za-z_][A-Za-z0-9_]{0,199}")
_FUNCTIONS = ("sin", "cos", "tan", "asin", "acos", "atan", "atan2", "sinh", "cosh", "tanh",
              "exp", "log", "Abs", "sign")
_CONSTANTS = ("pi", "E")
_OPERATIONS = {"A": 1, "M": 1, "P": 1, "f": 2}  # tag -> index of the first argument
#: Smallest and largest binary exponent (of the leading bit, plus one) of a finite, nonzero
#: double: 2**-1074 to just below 2**1024.
_DOUBLE_EXPONENTS = (-1073, 1024)


class ExprFormatError(ValueError):
    """An expression table holds something outside the known node types or limits."""


#: What :func:`node_cost` tracks of a node: its depth, degree and exact bits.
Cost = tuple[int, int, int]


def _int(x: object, what: str, bits: int = MAX_INT_BITS) -> int:
    if type(x) is not int or x.bit_length() > bits:
        raise ExprFormatError(f"bad {what}: {str(x)[:40]!r} (an integer of at most {bits} "
                              "bits)")
    return x


def _float_value(node: list) -> float:
    """The value as a double of a float node ``["F", sign, mantissa, exponent, bits,
    precision]``, checked to be mpmath's normal form (an odd mantissa of exactly ``bits`` bits,
    at most ``precision``, or the zero ``0, 0, 0, 0``) with a value that is zero or within the
    range of a double."""
    from mpmath.libmp import to_float

    sign = _int(node[1], "float sign", 1)
    man = _int(node[2], "float mantissa", MAX_FLOAT_PRECISION)
    exp = _int(node[3], "float exponent", 16)
    bc = _int(node[4], "float bit count", 16)
    prec = _int(node[5], "float precision", 16)
    if sign < 0:
        raise ExprFormatError(f"bad float sign {sign} (0 or 1)")
    if not 1 <= prec <= MAX_FLOAT_PRECISION:
        raise ExprFormatError(f"bad float precision {prec} (1 to {MAX_FLOAT_PRECISION} bits)")
    if man == 0:
        if (sign, exp, bc) != (0, 0, 0):
            raise ExprFormatError("bad float: a zero mantissa with a sign, exponent or bits")
        return 0.0
    if man < 0:
        raise ExprFormatError("bad float: a negative mantissa (the sign is its own field)")
    if man % 2 == 0:
        raise ExprFormatError("bad float: an even mantissa (not mpmath's normal form)")
    if bc != man.bit_length():
        raise ExprFormatError(f"bad float: a mantissa of {man.bit_length()} bits recorded as "
                              f"{bc} bits")
    if bc > prec:
        raise ExprFormatError(f"bad float: a mantissa of {bc} bits beyond its precision of "
                              f"{prec} bits")
    low, high = _DOUBLE_EXPONENTS
    value = to_float((sign, man, exp, bc)) if low <= exp + bc <= high else math.inf
    if value == 0.0 or not math.isfinite(value):
        raise ExprFormatError(f"bad float: {'-' if sign else ''}{man}*2**{exp} is outside the "
                              "range of a double")
    return value


def _leaf_cost(node: list) -> Cost | None:
    """The cost of a leaf node, its values checked (see :func:`node_cost`); None when ``node``
    is not a leaf."""
    tag = node[0]
    if tag == "S":
        return 1, 1, 0
    if tag == "C":
        if len(node) != 2 or node[1] not in _CONSTANTS:
            raise ExprFormatError(f"unknown constant {str(node)[:60]}")
        return 1, 1, 0
    if tag == "I":
        if len(node) != 2:
            raise ExprFormatError("bad integer node")
        return 1, 0, abs(_int(node[1], "integer")).bit_length()
    if tag == "Q":
        if len(node) != 3:
            raise ExprFormatError("bad rational node")
        p, q = _int(node[1], "numerator"), _int(node[2], "denominator")
        if q < 2 or math.gcd(p, q) != 1:
            raise ExprFormatError(f"bad rational {p}/{q} (not in lowest terms with a "
                                  "denominator above 1)")
        return 1, 0, max(abs(p).bit_length(), q.bit_length())
    if tag == "F":
        if len(node) != 6:
            raise ExprFormatError("bad float node")
        _float_value(node)
        return 1, 0, 0
    return None


def _exponent(node: list) -> int | None:
    """How many times a power whose exponent is the number ``node`` multiplies its base's
    degree and exact bits (``|p|`` of ``p/q``, the rounded-up magnitude of a float, at least
    1), the exponent checked against :data:`MAX_EXPONENT`; None when it is not a number."""
    if node[0] == "I":
        times, size = abs(node[1]), abs(node[1])
    elif node[0] == "Q":
        times, size = abs(node[1]), max(abs(node[1]), node[2])
    elif node[0] == "F":
        times = size = math.ceil(abs(_float_value(node)))
    else:
        return None
    if size > MAX_EXPONENT:
        raise ExprFormatError(f"a power's exponent is larger than {MAX_EXPONENT} in magnitude "
                              "(or in a rational's parts)")
    return max(times, 1)


def node_cost(node: list, nodes: list, costs: list[Cost]) -> Cost:
    """The cost (depth, degree, exact bits; see :data:`MAX_DEGREE`, :data:`MAX_EXACT_BITS`) of
    ``node`` of an expression table whose earlier nodes are ``nodes`` with costs ``costs``;
    raises :class:`ExprFormatError` for a malformed node, a value outside the bounds of the
    format (see the notes above) or a cost beyond them."""
    if not isinstance(node, list) or not node or not isinstance(node[0], str):
        raise ExprFormatError("a node is not a tagged list")
    cost = _leaf_cost(node)
    if cost is None:
        start = _OPERATIONS.get(node[0])
        if start is None or len(node) < start + (2 if node[0] in "AMP" else 1) or (
                node[0] == "P" and len(node) != 3):
            raise ExprFormatError(f"unknown node {str(node)[:60]}")
        if node[0] == "f" and node[1] not in _FUNCTIONS:
            raise ExprFormatError(f"unknown function {str(node[1])[:40]!r}")
        args = node[start:]
        for i in args:
            if type(i) is not int or not 0 <= i < len(costs):
                raise ExprFormatError(f"bad argument reference {str(i)[:40]!r}")
        depth = 1 + max(costs[i][0] for i in args)
        if node[0] == "P":
            (_, base_degree, base_bits), (_, exp_degree, exp_bits) = costs[args[0]], costs[args[1]]
            times = _exponent(nodes[args[1]])
            if times is None:
                cost = depth, max(base_degree, exp_degree), base_bits + exp_bits
            else:
                cost = depth, base_degree * times, base_bits * times + exp_bits
        else:
            degree = (sum if node[0] == "M" else max)(costs[i][1] for i in args)
            cost = depth, degree, sum(costs[i][2] for i in args)
    if cost[0] > MAX_DEPTH:
        raise ExprFormatError(f"an expression is nested deeper than {MAX_DEPTH}")
    if cost[1] > MAX_DEGREE:
        raise ExprFormatError(f"an expression's degree exceeds {MAX_DEGREE} (products and "
                              "powers of powers)")
    if cost[2] > MAX_EXACT_BITS:
        raise ExprFormatError(f"an expression's exact numbers would exceed {MAX_EXACT_BITS} "
                              "bits (products, sums and powers of integers and rationals)")
    return cost


class ExprEncoder:
    """Collects SymPy expressions into one node table; :meth:`add` returns a node index and
    raises :class:`ExprFormatError` for a node or value the format does not hold."""

    def __init__(self) -> None:
        import sympy as sp

        self.nodes: list[list] = []
        self._costs: list[Cost] = []
        self._index: dict[str, int] = {}
        self._by_id: dict[int, tuple[object, int]] = {}
        self._sp = sp
        self._functions = {getattr(sp, name): name for name in _FUNCTIONS}
        self._constants = {getattr(sp.S, "Pi" if name == "pi" else "Exp1"): name
                           for name in _CONSTANTS}

    def add(self, expr: object) -> int:
        """Index of ``expr`` (a SymPy expression) in :attr:`nodes`, adding it if new."""
        seen = self._by_id.get(id(expr))
        if seen is not None:
            return seen[1]
        sp = self._sp
        if not isinstance(expr, sp.Basic):
            raise ExprFormatError(f"not a SymPy expression: {type(expr).__name__}")
        node: list
        if isinstance(expr, sp.Symbol) and type(expr) is sp.Symbol:
            if not _IDENTIFIER.fullmatch(expr.name):
                raise ExprFormatError(f"cannot store the symbol name {expr.name[:40]!r}")
            given = getattr(expr, "_assumptions_orig", None)  # as passed to Symbol()
            node = ["S", expr.name, dict(expr.assumptions0 if given is None else given)]
        elif isinstance(expr, sp.Integer):
            node = ["I", int(expr)]
        elif isinstance(expr, sp.Rational):
            node = ["Q", int(expr.p), int(expr.q)]
        elif isinstance(expr, sp.Float):
            sign, man, exp, bc = expr._mpf_
            node = ["F", int(sign), int(man), int(exp), int(bc), int(expr._prec)]
        elif expr in self._constants:
            node = ["C", self._constants[expr]]
        elif type(expr) in (sp.Add, sp.Mul, sp.Pow):
            tag = {sp.Add: "A", sp.Mul: "M", sp.Pow: "P"}[type(expr)]
            node = [tag, *(self.add(a) for a in expr.args)]
        elif type(expr) in self._functions:
            node = ["f", self._functions[type(expr)], *(self.add(a) for a in expr.args)]
        else:
            raise ExprFormatError(f"cannot store a {type(expr).__name__} node")
        # exact identity: the node's own data and its arguments' indices (SymPy's == would
        # merge e.g. floats of different precision)
        key = json.dumps(node, sort_keys=True)
        index = self._index.get(key)
        if index is None:
            self._costs.append(node_cost(node, self.nodes, self._costs))
            index = self._index[key] = len(self.nodes)
            self.nodes.append(node)
        self._by_id[id(expr)] = (expr, index)  # holding expr keeps its id unique
        return index


def _symbol(node: list) -> object:
    """A symbol node ``["S", name, assumptions]``."""
    import sympy as sp
    from sympy.core.assumptions import _assume_defined

    if (len(node) != 3 or not isinstance(node[1], str) or not _IDENTIFIER.fullmatch(node[1])
            or not isinstance(node[2], dict)):
        raise ExprFormatError("bad symbol node")
    assumptions = node[2]
    if any(k not in _assume_defined or type(v) is not bool for k, v in assumptions.items()):
        raise ExprFormatError("bad symbol assumptions")
    return sp.Symbol(node[1], **assumptions)


def _build(node: list, out: list) -> object:
    """The expression of ``node`` (already checked by :func:`node_cost`) over the expressions
    ``out`` decoded so far."""
    import sympy as sp

    tag = node[0]
    if tag == "S":
        return _symbol(node)
    if tag == "I":
        return sp.Integer(node[1])
    if tag == "Q":
        return sp.Rational(node[1], node[2])
    if tag == "F":
        return sp.Float._new(tuple(node[1:5]), node[5], zero=False)
    if tag == "C":
        return sp.pi if node[1] == "pi" else sp.E
    args = tuple(out[i] for i in node[_OPERATIONS[tag]:])
    if tag == "A":
        return sp.Add._from_args(args)
    if tag == "M":
        return sp.Mul._from_args(args)
    if tag == "P":
        return sp.Pow(*args, evaluate=False)
    return getattr(sp, node[1])(*args, evaluate=False)


def decode_exprs(nodes: object) -> list:
    """The SymPy expressions of a node table (as written by :class:`ExprEncoder`); raises
    :class:`ExprFormatError` for anything unknown, malformed or beyond the limits (sizes and
    values: see :func:`node_cost`)."""
    if not isinstance(nodes, list) or len(nodes) > MAX_NODES:
        raise ExprFormatError("the node table is not a list of at most "
                              f"{MAX_NODES} nodes")
    out: list = []
    costs: list[Cost] = []
    for node in nodes:
        costs.append(node_cost(node, nodes, costs))
        out.append(_build(node, out))
    return out
