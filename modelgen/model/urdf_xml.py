"""Reading a URDF file safely: the XML checks that come before any parsing (no DOCTYPE or
entity declarations, bounded nesting), the parse by urdf_parser_py (its messages to the debug
log, its errors as :class:`~modelgen.model.urdf_read.UrdfError`) and what the parser does not
keep (:class:`UrdfExtras`: non-standard ``<dynamics>`` attributes, transmission reductions)."""

from __future__ import annotations

import contextlib
import io
import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..errors import read_user_file
from .urdf_read import UrdfError

log = logging.getLogger(__name__)


def parse_urdf(path: Path) -> tuple[Any, UrdfExtras]:
    """Parse with urdf_parser_py (its messages about tags it does not know go to the debug
    log, never to the user's terminal; its errors become :class:`UrdfError`), and read what
    it does not keep (:func:`read_extras`)."""
    try:
        import urdf_parser_py.xml_reflection as xmlr
        import urdf_parser_py.xml_reflection.core as xmlr_core
        from urdf_parser_py.urdf import URDF
    except ImportError:  # pragma: no cover - a declared dependency
        raise UrdfError("the URDF import needs the package 'urdf-parser-py' "
                        "(pip install urdf-parser-py)") from None
    source = str(path)
    text = read_user_file(path, UrdfError)
    _check_xml(text.encode("utf-8"), source)
    extras = read_extras(text, source)

    def on_error(message: str) -> None:
        log.debug("%s: %s", path.name, message)

    saved = (xmlr_core.on_error, xmlr.on_error)
    xmlr_core.on_error = xmlr.on_error = on_error
    stray = io.StringIO()
    try:
        with contextlib.redirect_stderr(stray):
            robot = URDF.from_xml_string(text.encode("utf-8"))
    except Exception as exc:  # noqa: BLE001 - the parser raises anything from asserts to XML
        message = " ".join(str(exc).split()) or type(exc).__name__
        raise UrdfError(f"not a valid URDF: {message}", source=source) from None
    finally:
        xmlr_core.on_error, xmlr.on_error = saved
        if stray.getvalue():
            log.debug("%s: %s", path.name, stray.getvalue()[:10_000])
    return robot, extras


#: The deepest element nesting accepted in a URDF (robots nest a few levels).
MAX_XML_DEPTH = 64


class _UnsafeXmlError(Exception):
    pass


def _check_xml(data: bytes, source: str) -> None:
    """Refuse what could make the XML parser hang or blow memory before it builds anything: a
    DOCTYPE or ENTITY declaration (entity expansion, the "billion laughs") and nesting deeper
    than :data:`MAX_XML_DEPTH`. urdf_parser_py parses with ``xml.etree.ElementTree`` (expat),
    which would expand internal entities; this pass uses expat too, stopping at the first
    declaration."""
    import xml.parsers.expat as expat

    parser = expat.ParserCreate()
    depth = 0

    def refuse(what: str) -> None:
        raise _UnsafeXmlError(f"{what} (line {parser.CurrentLineNumber}) is not accepted in a URDF "
                         "(entity expansion could exhaust memory)")

    def start(*_: Any) -> None:
        nonlocal depth
        depth += 1
        if depth > MAX_XML_DEPTH:
            raise _UnsafeXmlError(f"elements nested more than {MAX_XML_DEPTH} levels deep (line "
                             f"{parser.CurrentLineNumber})")

    def end(*_: Any) -> None:
        nonlocal depth
        depth -= 1

    parser.StartDoctypeDeclHandler = lambda *_: refuse("a DOCTYPE declaration")
    parser.EntityDeclHandler = lambda *_: refuse("an ENTITY declaration")
    parser.StartElementHandler = start
    parser.EndElementHandler = end
    try:
        parser.Parse(data, True)
    except _UnsafeXmlError as exc:
        raise UrdfError(str(exc), source=source) from None
    except expat.ExpatError as exc:
        raise UrdfError(f"not a valid URDF: {exc}", source=source) from None


#: The ``<dynamics>`` attributes of the URDF standard (others are reported, not modelled).
_DYNAMICS_KEYS = frozenset({"damping", "friction"})
#: At most this many elements are looked at in the raw XML (a URDF of 1 MiB has far fewer).
MAX_XML_ELEMENTS = 200_000


@dataclass(frozen=True)
class UrdfExtras:
    """What the URDF says that the import does not model, by joint name: the non-standard
    ``<dynamics>`` attributes (e.g. a joint stiffness ``K``) and the transmissions'
    mechanical reductions (``None`` where a transmission gives none)."""

    dynamics: dict[str, dict[str, str]]
    reductions: dict[str, list[str | None]]


def read_extras(text: str, source: str) -> UrdfExtras:
    """Read :class:`UrdfExtras` from the URDF text (already checked by :func:`_check_xml`: no
    DOCTYPE or entities, bounded depth)."""
    import xml.etree.ElementTree as ET

    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise UrdfError(f"not a valid URDF: {exc}", source=source) from None
    dynamics: dict[str, dict[str, str]] = {}
    reductions: dict[str, list[str | None]] = {}
    for count, element in enumerate(root.iter()):
        if count > MAX_XML_ELEMENTS:
            raise UrdfError(f"more than {MAX_XML_ELEMENTS} XML elements", source=source)
        if element.tag == "joint" and element.get("name"):
            for dyn in element.findall("dynamics"):
                extra = {k: v for k, v in dyn.attrib.items() if k not in _DYNAMICS_KEYS}
                if extra:
                    dynamics[element.get("name", "")] = extra
        elif element.tag == "transmission":
            factors = [r.text.strip() if r.text else None
                       for r in element.iter("mechanicalReduction")]
            for joint in element.findall("joint"):
                reductions.setdefault(joint.get("name", ""), []).extend(factors or [None])
    return UrdfExtras(dynamics, reductions)
