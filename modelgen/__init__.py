"""modelgen: equations of motion and controller code for flexible robot arms in contact.

The pipeline, one subpackage per stage: :mod:`modelgen.model` (descriptions, derivation) ->
:mod:`modelgen.analysis` (constraints, decomposition, modes) -> :mod:`modelgen.control` (the
control law) -> :mod:`modelgen.emit` (C and Python code) -> :mod:`modelgen.sim` (plant,
experiments, reports) -> :mod:`modelgen.viewer` (the 3-D view), with :mod:`modelgen.pipeline`
and :mod:`modelgen.cli` on top.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from ._version import __version__
from .errors import ArmError, ModelgenError, SingularMassMatrixError

if TYPE_CHECKING:  # pragma: no cover - the names below, for type checkers and readers
    from .analysis.constraint import Constraint
    from .analysis.decompose import decompose
    from .analysis.decomposition import Decomposition
    from .analysis.statics import static_deflection
    from .model.arm import Arm, arm_from_dict, load_arm
    from .model.derive import derive
    from .model.elements import ElasticLink, Joint, Offset, PointMass, RigidBody
    from .model.numeric import Model
    from .model.symbolic import SymbolicModel
    from .study.fit import fit
    from .viewer.build import view

#: Where each public name is defined: imported on first use, so that ``import modelgen`` and
#: the command line's help do not load SymPy, SciPy and CasADi.
_HOMES = {
    "Constraint": "analysis.constraint", "Decomposition": "analysis.decomposition",
    "decompose": "analysis.decompose", "static_deflection": "analysis.statics",
    **dict.fromkeys(("Arm", "arm_from_dict", "load_arm"), "model.arm"),
    **dict.fromkeys(("ElasticLink", "Joint", "Offset", "PointMass", "RigidBody"),
                    "model.elements"),
    "Model": "model.numeric", "SymbolicModel": "model.symbolic", "derive": "model.derive",
    "fit": "study.fit",
    "view": "viewer.build",
}

__all__ = [
    "Arm", "ArmError", "Constraint", "Decomposition", "ElasticLink", "Joint", "Model",
    "ModelgenError", "Offset", "PointMass", "RigidBody", "SingularMassMatrixError",
    "SymbolicModel", "__version__", "arm_from_dict",
    "decompose", "derive", "fit", "load_arm", "static_deflection", "view",
]


def __getattr__(name: str) -> Any:
    """A public name of :data:`_HOMES`, imported from its module on first use."""
    if name not in _HOMES:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{_HOMES[name]}", __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(__all__)
