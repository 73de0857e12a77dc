"""The serial chain picked out of a URDF tree (:func:`select_chain`): the tree's checks (one
name per link and per joint, defined links, one parent per link, one root, every link
connected), the chain from ``base`` to ``tip``, the branches that hang on it and the links
above the base."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from .reader import did_you_mean
from .urdf_read import UrdfError

#: The joint types that are coordinates of the arm.
MOVING = ("revolute", "continuous", "prismatic")

#: Joint types the import reads; on the chosen path only :data:`_PATH_TYPES` are accepted.
_JOINT_TYPES = ("revolute", "continuous", "prismatic", "fixed", "floating", "planar")
_PATH_TYPES = ("revolute", "continuous", "prismatic", "fixed")


@dataclass(frozen=True)
class ChainSelection:
    """The serial chain picked out of a URDF tree, from ``base`` to ``tip``.

    ``links`` are the path's links from ``base`` to ``tip`` and ``joints`` the joints between
    them (``joints[k]`` joins ``links[k]`` to ``links[k + 1]``). ``hanging`` maps a path link
    to the joints of the branches that hang on it (off the path, or past the tip), whose
    subtrees are locked at their neutral positions; ``to_base`` are the joints from the root
    down to ``base`` (empty when ``base`` is the root) and ``outside`` the links that are not
    below ``base`` (the world the arm stands in).
    """

    root: str
    base: str
    tip: str
    links: tuple[str, ...]
    joints: tuple[Any, ...]
    hanging: dict[str, tuple[Any, ...]]
    children: dict[str, tuple[Any, ...]]
    to_base: tuple[Any, ...]
    outside: tuple[str, ...]


def select_chain(robot: Any, source: str, *, tip: str | None, base: str | None) -> ChainSelection:
    """Pick the serial chain from ``base`` (default: the tree's root) to ``tip`` out of the
    URDF tree (``tip`` may be left out only when the tree below ``base`` has one leaf).

    Raises :class:`UrdfError` for two links or two joints of one name, an undefined link, a
    link with two parents, several roots
    or links not connected to the root, an unknown ``tip`` or ``base`` (with the candidates),
    a tip not below the base, and a floating, planar or mimic joint on the path.
    """
    links = [link.name for link in robot.links]
    root, parent_of, children = _tree(robot, links, source)
    base = root if base is None else _known_link(base, links, source, "base")
    below_base = _below(base, children)
    if tip is None:
        leaves = [name for name in below_base if not children[name]]
        if len(leaves) != 1:
            raise UrdfError(f"the tree below {base!r} has {len(leaves)} end links: give the "
                            f"end of the chain with --tip (candidates: {', '.join(leaves)}; "
                            "any link of the tree may be the tip)", source=source)
        tip = leaves[0]
    else:
        tip = _known_link(tip, links, source, "tip")
    path_joints: list[Any] = []
    link = tip
    while link != base:
        if link not in parent_of:
            raise UrdfError(f"the tip {tip!r} is not below the base {base!r} (links below "
                            f"it: {', '.join(below_base)})", source=source)
        path_joints.append(parent_of[link])
        link = parent_of[link].parent
    path_joints.reverse()
    to_base: list[Any] = []
    link = base
    while link != root:
        to_base.append(parent_of[link])
        link = parent_of[link].parent
    to_base.reverse()
    _check_path(path_joints, base, tip, source)
    path_links = (base, *(j.child for j in path_joints))
    on_path = {j.name for j in path_joints}
    hanging = {name: tuple(j for j in children[name] if j.name not in on_path)
               for name in path_links}
    inside = set(below_base)
    return ChainSelection(root=root, base=base, tip=tip, links=path_links,
                          joints=tuple(path_joints),
                          hanging={k: v for k, v in hanging.items() if v},
                          children={k: tuple(v) for k, v in children.items()},
                          to_base=tuple(to_base),
                          outside=tuple(name for name in links if name not in inside))


def _tree(robot: Any, links: list[str], source: str
          ) -> tuple[str, dict[str, Any], dict[str, list[Any]]]:
    """The URDF tree's root, each link's parent joint and each link's child joints (in file
    order), after its checks: one name per link and per joint, defined links, known joint
    types, one parent per link, one root, every link below it."""
    for what, names in (("link", links), ("joint", [joint.name for joint in robot.joints])):
        _refuse_duplicates(what, names, source)
    link_set = set(links)
    parent_of: dict[str, Any] = {}
    children: dict[str, list[Any]] = {name: [] for name in links}
    for joint in robot.joints:
        for role, link in (("parent", joint.parent), ("child", joint.child)):
            if link not in link_set:
                raise UrdfError(f"joint {joint.name!r}: its {role} link {link!r} is not "
                                "defined", source=source)
        if joint.type not in _JOINT_TYPES:
            raise UrdfError(f"joint {joint.name!r} has the unknown type {joint.type!r} (URDF "
                            f"types: {', '.join(_JOINT_TYPES)})", source=source)
        if joint.child in parent_of:
            raise UrdfError(f"link {joint.child!r} is the child of two joints "
                            f"({parent_of[joint.child].name!r}, {joint.name!r})",
                            source=source)
        parent_of[joint.child] = joint
        children[joint.parent].append(joint)
    roots = sorted(link_set - set(parent_of))
    if len(roots) != 1:
        raise UrdfError(f"expected one root link (a link that is no joint's child), found "
                        f"{len(roots)}: {roots}", source=source)
    root = roots[0]
    below_root = _below(root, children)
    if len(below_root) != len(link_set):
        raise UrdfError(f"links not connected to the root {root!r}: "
                        f"{sorted(link_set - set(below_root))}", source=source)
    return root, parent_of, children


def _check_path(path_joints: list[Any], base: str, tip: str, source: str) -> None:
    """Refuse a joint on the chain that cannot be a coordinate: floating, planar or mimic."""
    for joint in path_joints:
        if joint.type not in _PATH_TYPES:
            raise UrdfError(f"joint {joint.name!r} on the chain from {base!r} to {tip!r} is "
                            f"{joint.type}: only revolute, continuous, prismatic and fixed "
                            "joints can be coordinates (choose --base/--tip around it)",
                            source=source)
        if getattr(joint, "mimic", None) is not None:
            raise UrdfError(f"joint {joint.name!r} on the chain from {base!r} to {tip!r} is a "
                            f"mimic joint (it follows {joint.mimic.joint!r}): not supported "
                            "on the chain (off it, it is locked at its neutral position)",
                            source=source)


def _refuse_duplicates(what: str, names: list[str], source: str) -> None:
    """Raise :class:`UrdfError` when two ``<what>`` elements share a name (the parser keeps
    both and a lookup by name would silently take one)."""
    seen: set[str] = set()
    for name in names:
        if name in seen:
            count = names.count(name)
            raise UrdfError(f"{count} <{what}> elements are named {name!r}: every {what} "
                            "needs its own name (rename or remove the others)", source=source)
        seen.add(name)


def _below(link: str, children: Mapping[str, list[Any]]) -> list[str]:
    """``link`` and every link below it (depth first, in file order); each visited once."""
    out: list[str] = []
    stack, seen = [link], {link}
    while stack:
        name = stack.pop()
        out.append(name)
        for joint in reversed(children[name]):
            if joint.child not in seen:
                seen.add(joint.child)
                stack.append(joint.child)
    return out


def _known_link(name: str, links: list[str], source: str, option: str) -> str:
    if name not in links:
        shown = ", ".join(links[:40]) + (", ..." if len(links) > 40 else "")
        raise UrdfError(f"the URDF has no link {name!r}{did_you_mean(name, links)} (links: "
                        f"{shown})", source=source, field=option)
    return name
