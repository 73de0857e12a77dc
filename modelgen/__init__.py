"""modelgen: equations of motion and controller code for flexible robot arms in contact.

The pipeline, one stage per module: description (:mod:`modelgen.arm`) -> derivation
(:mod:`modelgen.kinematics`, :mod:`modelgen.derive`).
"""

__version__ = "0.1.0"

from .arm import Arm, ElasticLink, Joint, Offset, PointMass, arm_from_dict, load_arm  # noqa: E402
from .constraint import Constraint, static_deflection  # noqa: E402
from .decompose import Decomposition, decompose  # noqa: E402
from .derive import Model, SymbolicModel, derive  # noqa: E402
from .errors import ArmError, ModelgenError  # noqa: E402

__all__ = [
    "Arm", "ArmError", "Constraint", "Decomposition", "ElasticLink", "Joint", "Model",
    "ModelgenError", "Offset", "PointMass", "SymbolicModel", "__version__", "arm_from_dict",
    "decompose", "derive", "load_arm", "static_deflection",
]
