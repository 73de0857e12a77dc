"""modelgen's version (read by the package metadata and recorded in caches and manifests)."""

__version__ = "0.1.0"
