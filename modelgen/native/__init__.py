"""Hand-written C that modelgen compiles with generated code: the plant's Radau IIA
integrator (:mod:`.radau`, :file:`radau_iia.c`)."""

from .radau import CONFIG_HEADER, RADAU_SOURCE, config_header, integrator_source, radau_coefficients

__all__ = ["CONFIG_HEADER", "RADAU_SOURCE", "config_header", "integrator_source",
           "radau_coefficients"]
