"""modelgen: equations of motion and controller code for flexible robot arms in contact.

The pipeline, one subpackage per stage: :mod:`modelgen.model` (descriptions, derivation) ->
:mod:`modelgen.analysis` (constraints, decomposition, modes) -> :mod:`modelgen.control` (the
control law) -> :mod:`modelgen.emit` (C and Python code) -> :mod:`modelgen.sim` (plant,
experiments, reports), with :mod:`modelgen.pipeline` and :mod:`modelgen.cli` on top.
"""

from ._version import __version__
from .analysis.constraint import Constraint
from .analysis.decompose import Decomposition, decompose
from .analysis.statics import static_deflection
from .errors import ArmError, ModelgenError, SingularMassMatrixError
from .model.arm import (
    Arm,
    ElasticLink,
    Joint,
    Offset,
    PointMass,
    RigidBody,
    arm_from_dict,
    load_arm,
)
from .model.derive import Model, SymbolicModel, derive

__all__ = [
    "Arm", "ArmError", "Constraint", "Decomposition", "ElasticLink", "Joint", "Model",
    "ModelgenError", "Offset", "PointMass", "RigidBody", "SingularMassMatrixError",
    "SymbolicModel", "__version__", "arm_from_dict",
    "decompose", "derive", "load_arm", "static_deflection",
]
