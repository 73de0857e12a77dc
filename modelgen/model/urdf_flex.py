"""The flex file of a URDF import: which links of the chain are elastic and how, the drives'
inertias and the gravity (the format in :mod:`modelgen.model.urdf`), read and checked against
the URDF's links and the chain's joints (:class:`Flex`)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .reader import FieldReader, did_you_mean
from .urdf_read import UrdfError
from .urdf_tree import MOVING, ChainSelection
from .yamlfile import load_yaml

#: Keys of one elastic link in the flex file (required: ``elastic_length``, ``EI``).
FLEX_LINK_KEYS = frozenset({"elastic_length", "EI", "GJ", "twist", "slope_coupling", "bending",
                            "tip_mass", "tip_inertia", "deflections"})
#: Top-level keys of the flex file.
FLEX_TOP_KEYS = frozenset({"elastic_links", "gravity", "drive_inertia"})


def _load_flex(flex: str | Path | Mapping[str, Any] | None) -> tuple[dict[str, Any], str | None]:
    if flex is None:
        return {"elastic_links": {}}, None
    if isinstance(flex, Mapping):
        return dict(flex), None
    return load_yaml(flex, UrdfError), str(flex)


def _check_keys(data: Any, allowed: frozenset[str], required: set[str], *, source: str | None,
                field: str) -> dict[str, Any]:
    """The flex file's mapping at ``field``: only ``allowed`` keys ("did you mean" for a typo),
    every ``required`` one; raises :class:`UrdfError`."""
    return FieldReader(source, UrdfError).mapping(data, field, allowed, required)


@dataclass(frozen=True)
class Flex:
    """A checked flex file: elastic-link parameters by URDF link name, drive inertias by joint
    name [kg m^2], gravity [m/s^2] and the file it came from (None: given as data)."""

    params: dict[str, dict[str, Any]]
    drive: Mapping[str, Any]
    gravity: Any
    source: str | None

    @classmethod
    def read(cls, flex_path_or_mapping: str | Path | Mapping[str, Any] | None, robot: Any,
             chain: ChainSelection) -> Flex:
        """Read and check the flex file against the URDF's links and the chain's joints."""
        data, source = _load_flex(flex_path_or_mapping)
        data = _check_keys(data, FLEX_TOP_KEYS, {"elastic_links"}, source=source, field="")
        elastic = data["elastic_links"] or {}
        if not isinstance(elastic, Mapping):
            raise UrdfError(f"must be a mapping from URDF link names to parameters, got "
                            f"{type(elastic).__name__}", source=source, field="elastic_links")
        links = [link.name for link in robot.links]
        with_child = set(chain.links[:-1])
        for link_name in elastic:
            if link_name not in links:
                shown = ", ".join(links[:40]) + (", ..." if len(links) > 40 else "")
                raise UrdfError(f"the URDF has no link {link_name!r}"
                                f"{did_you_mean(str(link_name), links)} (links: {shown})",
                                source=source, field=f"elastic_links.{link_name}")
            if link_name not in with_child:
                where = ("is the tip: an elastic link needs a child joint on the chain (its "
                         "length is the distance to it)" if link_name == chain.tip else
                         f"is not on the chain from {chain.base!r} to {chain.tip!r} (its links: "
                         f"{', '.join(chain.links)})")
                raise UrdfError(f"link {link_name!r} {where}", source=source,
                                field=f"elastic_links.{link_name}")
        params = {link_name: _check_keys(value, FLEX_LINK_KEYS, {"elastic_length", "EI"},
                                         source=source, field=f"elastic_links.{link_name}")
                  for link_name, value in elastic.items()}
        drive = data.get("drive_inertia") or {}
        if not isinstance(drive, Mapping):
            raise UrdfError("must be a mapping from joint names to inertias [kg m^2]",
                            source=source, field="drive_inertia")
        moving = [j.name for j in chain.joints if j.type in MOVING]
        for joint_name in drive:
            if joint_name not in moving:
                raise UrdfError(f"not a moving joint of the chain"
                                f"{did_you_mean(str(joint_name), moving)} (those are: "
                                f"{', '.join(moving)})", source=source,
                                field=f"drive_inertia.{joint_name}")
        return cls(params, drive, data.get("gravity", [0.0, 0.0, -9.81]), source)
