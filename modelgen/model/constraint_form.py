"""What the text of a constraint phi(x, y, z, t) is, worked out once and kept: its canonical
form, its gradient, whether it moves with time and whether it is a plane.

Working this out takes SymPy (:mod:`modelgen.model.expression`: parse, differentiate, print),
whose import alone costs a fraction of a second; every command that reads an arm file needs
it. So the result is kept in the cache folder, one sealed JSON record per text
(:data:`RECORD_KIND`, the rules of :mod:`modelgen.cache`), keyed by a hash of the text exactly
as written, of this package's version, of the code that parses and prints it and of SymPy's
version; a later run reads the record instead of importing SymPy. A record's texts are
evaluated only by :func:`modelgen.model.expression_text.text_function`, which admits the
constraint grammar alone, and its canonical form passes the same token check as a fresh one:
a record that is not authentic, or holds anything else, is worked out afresh.

The text always passes :func:`~modelgen.model.expression_text.checked_tree` first, so a text
with a character, name or nesting that is not allowed is refused with the same message whether
or not a record exists.
"""

from __future__ import annotations

import functools
import hashlib
import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .._version import __version__
from ..cache import cache_secret, library_version, load_record, store_record, trusted_dir
from .expression_text import NUMPY_FUNCTIONS, canonical_tokens_only, checked_tree, text_function

log = logging.getLogger(__name__)

#: What the MAC of a record names it (see :func:`modelgen.cache.seal`).
RECORD_KIND = "constraint"
#: Version of the record's layout.
RECORD_FORMAT = 1
#: Largest record read [bytes] (a constraint is at most 2,000 characters; its gradient's
#: texts are longer).
RECORD_MAX_BYTES = 2**20
#: The modules whose code decides a record's content, hashed into its key.
CODE = ("expression.py", "expression_text.py", "constraint_form.py")


@dataclass(frozen=True)
class ConstraintForm:
    """A constraint's text worked out.

    ``canonical`` is phi printed from the parsed expression (only x, y, z, t, the functions
    and constants of the grammar, numbers, operators, parentheses and spaces; floats as their
    shortest exact decimal): what emitted code contains. ``gradient`` is d phi / dx, dy, dz
    printed the same way (they may call ``sign``), or None when a derivative prints outside
    the grammar (then it is evaluated from SymPy's expression). ``rheonomous``: phi depends on
    t; ``linear``: phi is affine in the position (a plane)."""

    canonical: str
    gradient: tuple[str, str, str] | None
    rheonomous: bool
    linear: bool


def constraint_form(text: Any) -> ConstraintForm:
    """The :class:`ConstraintForm` of the constraint ``text``: from its record in the cache
    folder when there is one (module docstring), else worked out with SymPy and kept; the
    same text again in one process is looked up once. Raises ConstraintError for a text that
    is not a valid constraint (the messages of
    :func:`modelgen.model.expression.parse_constraint`)."""
    checked_tree(text)
    return _form_of(text)


@functools.lru_cache(maxsize=64)
def _form_of(text: str) -> ConstraintForm:
    folder = trusted_dir("constraints") if cache_secret() is not None else None
    key = record_key(text)
    path = None if folder is None else folder / f"{key[:32]}.json"
    if path is not None:
        form = _load(path, key)
        if form is not None:
            return form
    form = _work_out(text)
    if path is not None:
        _store(path, key, form)
    return form


def record_key(text: str) -> str:
    """The key of ``text``'s record: SHA-256 of the record format, this package's version,
    SymPy's version, the code of :data:`CODE` and the text."""
    here = Path(__file__).resolve().parent
    digest = hashlib.sha256(f"{RECORD_FORMAT}|{__version__}|{library_version('sympy')}|"
                            .encode())
    for name in CODE:
        digest.update((here / name).read_bytes())
    digest.update(b"|" + text.encode())
    return digest.hexdigest()


def _work_out(text: str) -> ConstraintForm:
    import sympy as sp

    from .expression import T, X, Y, Z, canonical_text, parse_constraint, printed

    expr = parse_constraint(text)
    canonical = canonical_text(expr)
    derivatives = [sp.diff(expr, s) for s in (X, Y, Z)]
    gradient: tuple[str, str, str] | None = (printed(derivatives[0]), printed(derivatives[1]),
                                             printed(derivatives[2]))
    try:
        for part in (canonical, *gradient):
            text_function(part, NUMPY_FUNCTIONS)
    except ValueError:
        gradient = None
    linear = all(not d.free_symbols & {X, Y, Z} for d in derivatives)
    return ConstraintForm(canonical, gradient, T in expr.free_symbols, linear)


def _load(path: Path, key: str) -> ConstraintForm | None:
    record = load_record(path, RECORD_KIND, key, RECORD_MAX_BYTES)
    if record is None:
        return None
    try:
        if record.get("format") != RECORD_FORMAT:
            raise ValueError("a record of another format")
        return _form(record)
    except (ValueError, TypeError) as exc:
        log.warning("ignoring the constraint record %s (%s); working it out afresh", path,
                    str(exc)[:200])
    return None


def _form(record: dict[str, Any]) -> ConstraintForm:
    """The form a record holds, every text checked (ValueError otherwise)."""
    canonical, gradient = record.get("canonical"), record.get("gradient")
    rheonomous, linear = record.get("rheonomous"), record.get("linear")
    if not (isinstance(canonical, str) and canonical_tokens_only(canonical)):
        raise ValueError("the canonical form is not in the constraint grammar")
    if gradient is not None and not (isinstance(gradient, list) and len(gradient) == 3
                                     and all(isinstance(g, str) for g in gradient)):
        raise ValueError("the gradient is not three texts")
    if not (isinstance(rheonomous, bool) and isinstance(linear, bool)):
        raise ValueError("the flags are not booleans")
    for part in (canonical, *(gradient or ())):
        text_function(part, NUMPY_FUNCTIONS)  # ValueError outside the grammar
    return ConstraintForm(canonical, None if gradient is None else tuple(gradient),
                          rheonomous, linear)


def _store(path: Path, key: str, form: ConstraintForm) -> None:
    store_record(path, RECORD_KIND, key, {
        "format": RECORD_FORMAT, "canonical": form.canonical,
        "gradient": None if form.gradient is None else list(form.gradient),
        "rheonomous": form.rheonomous, "linear": form.linear}, RECORD_MAX_BYTES)


__all__ = ["CODE", "RECORD_FORMAT", "RECORD_KIND", "RECORD_MAX_BYTES", "ConstraintForm",
           "constraint_form", "record_key"]
