"""Hand-written C that modelgen compiles with generated code, the plant's Radau IIA integrator
(:mod:`.radau`, :file:`radau_iia.c`), and the one ctypes binding of every library modelgen
loads (:mod:`.binding`)."""

from .binding import EntryPoint, NativeLibrary
from .radau import CONFIG_HEADER, RADAU_SOURCE, config_header, integrator_source, radau_coefficients

__all__ = ["CONFIG_HEADER", "RADAU_SOURCE", "EntryPoint", "NativeLibrary", "config_header",
           "integrator_source", "radau_coefficients"]
