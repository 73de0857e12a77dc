"""The checks of an arm's elements beyond the types of their fields: inertias (read as
principal moments, six numbers or a 3x3 matrix; symmetric, positive semidefinite and
physically realisable) and names (unique along the chain, at least one moving joint). Each
raises the :class:`~modelgen.model.reader.FieldReader`'s error at the field's path."""

from __future__ import annotations

from typing import Any

from .elements import ElasticLink, Element, Joint, Matrix3, PointMass, RigidBody
from .reader import FieldReader
from .reader import kind as _kind


def body_inertia(r: FieldReader, value: Any, path: str) -> Matrix3:
    """A body's inertia about its centre of mass [kg m^2]: six numbers
    ``[ixx, iyy, izz, ixy, ixz, iyz]`` or a symmetric 3x3 matrix; positive semidefinite and
    physically realisable (each principal moment at most the sum of the other two)."""

    if isinstance(value, list) and len(value) == 6 \
            and not any(isinstance(v, list) for v in value):
        ixx, iyy, izz, ixy, ixz, iyz = (r.number(v, f"{path}[{i}]") for i, v in enumerate(value))
        rows: Matrix3 = ((ixx, ixy, ixz), (ixy, iyy, iyz), (ixz, iyz, izz))
    elif isinstance(value, list) and len(value) == 3 \
            and all(isinstance(v, list) for v in value):
        rows = rotary_inertia(r, value, path)
    else:
        raise r.fail(path, "must be 6 numbers [ixx, iyy, izz, ixy, ixz, iyz] or a 3x3 matrix "
                           f"[kg m^2], got {_kind(value)}")
    check_realisable(r, rows, path)
    return rows


def check_realisable(r: FieldReader, rows: Matrix3, path: str) -> None:
    """Raise ``r``'s error at ``path`` unless the symmetric inertia ``rows`` (3x3) [kg m^2]
    is positive semidefinite and physically realisable: each principal moment at most the
    sum of the other two (the triangle inequality every body satisfies)."""
    import numpy as np

    eig = np.linalg.eigvalsh(np.array(rows))
    scale = max(1.0, float(np.abs(eig).max()))
    if eig.min() < -1e-12 * scale:
        raise r.fail(path, f"must be positive semidefinite (smallest principal moment "
                           f"{eig.min():.3g} kg m^2)")
    if 2.0 * eig.max() > eig.sum() + 1e-12 * scale:
        raise r.fail(path, "violates the triangle inequality: a principal moment "
                           f"({eig.max():.6g} kg m^2) exceeds the sum of the other two, which "
                           "no body has")


def rotary_inertia(r: FieldReader, value: Any, path: str) -> Matrix3:
    """A rotary inertia [kg m^2]: 3 principal moments or a symmetric 3x3 matrix (checked by
    :func:`check_realisable` where it is used)."""
    if isinstance(value, list) and len(value) == 3 and not any(isinstance(v, list) for v in value):
        diag = r.vector(value, path)
        rows = tuple(tuple(diag[i] if i == j else 0.0 for j in range(3)) for i in range(3))
    elif isinstance(value, list) and len(value) == 3:
        rows = tuple(r.vector(row, f"{path}[{i}]") for i, row in enumerate(value))
    else:
        raise r.fail(path, "must be 3 principal moments or a 3x3 matrix [kg m^2]")
    for i in range(3):
        for j in range(3):
            if abs(rows[i][j] - rows[j][i]) > 1e-12 * (1 + abs(rows[i][j])):
                raise r.fail(path, "must be symmetric")
    return rows  # type: ignore[return-value]


def check_chain(r: FieldReader, arm_name: str, chain: tuple[Element, ...]) -> None:
    """Raise ``r``'s error unless the chain has a moving joint and every name in the arm
    (``arm_name``, the elements', the deflections', the beam nodes' generated ones) is unique."""
    if not any(isinstance(e, Joint) and e.is_coordinate for e in chain):
        raise r.fail("chain", "has no moving joint (every arm needs at least one joint "
                              "without 'fixed_angle' or 'fixed_position')")
    seen: dict[str, str] = {}

    def claim(name: str, path: str) -> None:
        if name in seen:
            raise r.fail(path, f"duplicate name {name!r} (already used at {seen[name]})")
        seen[name] = path

    claim(arm_name, "name")
    for i, element in enumerate(chain):
        path = f"chain[{i}]"
        if isinstance(element, (Joint, PointMass, RigidBody)):
            claim(element.name, f"{path}.name")
        elif isinstance(element, ElasticLink):
            claim(element.name, f"{path}.name")
            named = len(element.named_deflections)
            for k, defl in enumerate(element.deflections[:named]):
                claim(defl, f"{path}.deflections[{k}]")
            for defl in element.deflections[named:]:
                if defl in seen:
                    raise r.fail(seen[defl], f"the name {defl!r} is taken: {path} (a beam-field "
                                             "link with rod mass) names its node coordinates "
                                             "<link>_<dof><node>; rename one of the two")
                seen[defl] = f"{path}.elements (a generated node coordinate name)"
