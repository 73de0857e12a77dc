"""The languages modelgen emits (:class:`Target`) and the precisions of emitted C, without
the printers (:mod:`.targets`), so that choosing a target imports no SymPy."""

from __future__ import annotations

import enum
from typing import TYPE_CHECKING

from ..errors import ModelgenError

if TYPE_CHECKING:  # pragma: no cover
    from .targets import TargetConfig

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

    @property
    def config(self) -> TargetConfig:
        """How the language is written (:mod:`.targets`, imported here: its printers are
        SymPy's, which an emission taken from the cache never needs)."""
        from .targets import PYTHON, C

        return {Target.C: C, Target.PYTHON: PYTHON}[self]


__all__ = ["PRECISIONS", "Target", "check_precision"]
