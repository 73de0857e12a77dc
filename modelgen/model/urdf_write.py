"""Writing an arm description as an arm YAML file (:func:`write_arm_yaml`: one chain element
per line, every number rounded to
:data:`~modelgen.model.urdf_read.SIGNIFICANT_DIGITS` significant digits) and the
URDF's names made printable for a terminal or a file (:func:`printable`)."""

from __future__ import annotations

import logging
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import yaml

from ..errors import ArmError
from ..output import write_file
from .arm import arm_from_dict
from .urdf_read import UrdfError, rounded

log = logging.getLogger(__name__)


def _flow(value: Any) -> str:
    return yaml.safe_dump(value, default_flow_style=True, sort_keys=False,
                          width=10_000).strip()


def write_arm_yaml(description: Mapping[str, Any], out_path: str | Path, *,
                   force: bool = False, notes: Sequence[str] = ()) -> Path:
    """Write a description as an arm YAML file (one chain element per line), every number
    rounded to :data:`~modelgen.model.urdf_read.SIGNIFICANT_DIGITS` (12) significant digits
    (the same file on every machine; see the module docstring).

    Parameters
    ----------
    description : Mapping
        A plain description, e.g. from :func:`import_urdf`; validated before writing.
    out_path : str or Path
        The file to write (its folder is created).
    force : bool
        Overwrite a file modelgen did not write (never through a symbolic link).
    notes : sequence of str
        Lines written as comments at the top (e.g.
        :attr:`modelgen.model.urdf.UrdfImport.notes`), each made
        printable ASCII on one line.

    Returns
    -------
    Path
        ``out_path``.

    Raises
    ------
    UrdfError
        The file exists and modelgen did not write it (see :mod:`modelgen.output`) and
        ``force`` is false, or the description is invalid.
    """
    out = Path(out_path)
    description = rounded(description)
    try:
        arm_from_dict(description)
    except ArmError as exc:
        raise UrdfError(f"not a valid arm description: {exc}", source=str(out)) from None
    lines = ["# Arm description written by modelgen.urdf (see docs/arm-format.md)."]
    lines.extend(f"# note: {printable(note)}" for note in notes)
    for key, value in description.items():
        if key == "chain":
            lines.append("chain:")
            lines.extend(f"  - {_flow(element)}" for element in value)
        elif isinstance(value, (Mapping, list)):
            lines.append(f"{key}: {_flow(value)}")
        else:
            lines.append(_flow({key: value}).removeprefix("{").removesuffix("}"))
    text = "\n".join(lines) + "\n"
    write_file(out, text, force=force, suffix=None, what="arm description", error=UrdfError)
    log.info("wrote %s", out)
    return out


def printable(text: str, limit: int = 2000) -> str:
    """``text`` on one line of printable ASCII (other characters as ``?``), at most ``limit``
    characters: URDF names are the user's, never to reach a terminal or a file raw."""
    flat = re.sub(r"[^\x20-\x7e]", "?", str(text))
    return flat if len(flat) <= limit else flat[:limit - 3] + "..."
