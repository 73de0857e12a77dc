"""The languages modelgen emits (:class:`Target`) and the precisions of emitted C, without
the printers (:mod:`.targets`, whose :func:`~modelgen.emit.targets.target_config` says how
each is written), so that choosing a target imports no SymPy."""

from __future__ import annotations

import enum

from ..errors import ModelgenError

#: The precisions of emitted C: the C type of every real and the printer's ``single`` flag.
PRECISIONS = {"double": "double", "single": "float"}


def check_precision(precision: str, target: Target) -> bool:
    """Whether ``precision`` is single (raises :class:`ModelgenError` for an unknown one, or
    single precision for a target other than C)."""
    if precision not in PRECISIONS:
        raise ModelgenError(f"precision: unknown {precision!r} (double or single)")
    if precision == "single" and target is not Target.C:
        raise ModelgenError("precision: single precision is for --lang c only (the emitted "
                            "Python computes in NumPy's double)")
    return precision == "single"


class Target(enum.Enum):
    """The languages modelgen emits."""

    C = "c"
    PYTHON = "python"


__all__ = ["PRECISIONS", "Target", "check_precision"]
