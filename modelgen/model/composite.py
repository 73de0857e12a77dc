"""M and g of the lumped masses as sums over composite bodies, written once for any scalar
backend (used where :func:`~modelgen.model.kinematics.composite_quantities` says).

Along a serial chain everything beyond the place where a coordinate ``k`` enters moves
rigidly with it: a station ``s`` beyond another station ``r`` has the columns
``Jv_k(s) = Jv_k(r) + Jw_k x (x_s - x_r)`` and ``Jw_k(s) = Jw_k(r)``. So the stations a
coordinate reaches are nested: those from the first whose Jacobians have its column on. For
each such first station ``r`` the composite of the stations from ``r`` on is summed about
``r``'s position: mass ``m``, first moment ``c = sum m y`` and inertia
``J = sum R I R^T + m (|y|^2 E - y y^T)``, ``y = x_s - x_r`` (``R I R^T`` a body's or tip's
world inertia). With the columns ``a_k = Jv_k(r)``, ``w_k = Jw_k(r)`` read at ``r``:

* ``M_kl = a_k . f_l + w_k . n_l`` with ``f_l = m a_l + w_l x c`` and ``n_l = c x a_l + J w_l``
  (the composite's momentum at a unit rate of ``l``), ``r`` the first station of ``l``, the
  one of the two coordinates that reaches fewer stations;
* ``g_k = -(m a_k . g + w_k . (c x g))``, ``r`` the first station of ``k``.

An entry of M costs two 3-vector dot products, where the expanded sums of
:func:`~modelgen.model.kinematics.equations_of_motion` cost one product of columns per
station the entry sums over: a deep chain's M grows as the square of its coordinates, not the
cube. The sums about each first station (not the world origin) keep the terms relative, as
the expanded form's are: the equations simplify as well. The rods' own mass and the drives'
inertia are not here, as for the other forms.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from .algebra import Backend, Vec, add, cross, dot, matmul, matvec, mul, sub, vadd, vscale

#: The quantities this form can build.
COMPOSITE = frozenset({"mass_matrix", "gravity_vector"})
_ZERO = (0, 0, 0)


@dataclass
class _Composite:
    """The stations from one on, about that one's position (see the module docstring)."""

    mass: float
    moment: Vec
    inertia: list  # 3 x 3, symmetric


@dataclass
class CompositeTerms:
    """Each entry's terms (lists to be summed), by quantity; those not asked for are empty."""

    mass: list     # n x n, the upper triangle filled
    gravity: list  # n


def _name(b: Backend, v: Sequence, hint: str) -> Vec:
    return [b.name(x, hint) for x in v]


def _world_inertia(b: Backend, station: object) -> list | None:
    """``R I R^T`` of a station with rotary inertia, named; None for a point mass."""
    inertia = station.inertia  # type: ignore[attr-defined]
    if inertia is None:
        return None
    R = station.frame.R  # type: ignore[attr-defined]
    Rt = [[R[j][i] for j in range(3)] for i in range(3)]
    return [_name(b, row, f"I_{station.name}")  # type: ignore[attr-defined]
            for row in matmul(b, matmul(b, R, inertia), Rt)]


def _composite(b: Backend, stations: Sequence[object], r: int, rotary: dict,
               with_inertia: bool) -> _Composite:
    """The composite of ``stations[r:]`` about ``stations[r]``'s position (``J`` only
    ``with_inertia``)."""
    origin = stations[r].frame.p  # type: ignore[attr-defined]
    hint = f"C_{stations[r].name}"  # type: ignore[attr-defined]
    mass = 0.0
    moment: list = [[], [], []]
    inertia: list = [[[] for _ in range(3)] for _ in range(3)]
    for s in range(r, len(stations)):
        m = stations[s].mass  # type: ignore[attr-defined]
        mass += m
        if s != r:
            x = stations[s].frame.p  # type: ignore[attr-defined]
            y = _name(b, [sub(b, x[i], origin[i]) for i in range(3)], hint)
            my = [mul(b, m, yi) for yi in y]
            for i in range(3):
                moment[i].append(my[i])
            if with_inertia:
                for i in range(3):
                    j, k = (i + 1) % 3, (i + 2) % 3
                    inertia[i][i] += [mul(b, my[j], y[j]), mul(b, my[k], y[k])]
                    for jj in range(i + 1, 3):
                        inertia[i][jj].append(mul(b, -1.0, mul(b, my[i], y[jj])))
        if with_inertia and rotary.get(s) is not None:
            for i in range(3):
                for jj in range(i, 3):
                    inertia[i][jj].append(rotary[s][i][jj])
    upper = [[b.name(add(b, *inertia[i][j]), hint) if j >= i else 0 for j in range(3)]
             for i in range(3)]
    return _Composite(mass, _name(b, [add(b, *t) for t in moment], hint),
                      [[upper[min(i, j)][max(i, j)] for j in range(3)] for i in range(3)])


def composite_terms(b: Backend, n: int, stations: Sequence[object], gravity: Sequence[float],
                    quantities: frozenset[str]) -> CompositeTerms:
    """The lumped ``stations``' terms of M (``"mass_matrix"``) and g (``"gravity_vector"``,
    for the world ``gravity`` [m/s^2]) among ``quantities``, for ``n`` coordinates (see the
    module docstring)."""
    terms = CompositeTerms([[[] for _ in range(n)] for _ in range(n)], [[] for _ in range(n)])
    first: dict[int, int] = {}
    for s, station in enumerate(stations):
        frame = station.frame  # type: ignore[attr-defined]
        for k in (*frame.Jv, *frame.Jw):
            first.setdefault(k, s)
    if not first or not quantities:
        return terms
    with_inertia = "mass_matrix" in quantities
    rotary = {s: _world_inertia(b, st) for s, st in enumerate(stations)} if with_inertia else {}
    composite = {r: _composite(b, stations, r, rotary, with_inertia)
                 for r in sorted(set(first.values()))}

    def columns(k: int, r: int) -> tuple[Vec, Vec]:
        frame = stations[r].frame  # type: ignore[attr-defined]
        return list(frame.Jv.get(k, _ZERO)), list(frame.Jw.get(k, _ZERO))

    if with_inertia:
        wrench = {}  # coordinate -> (f, n) at its first station
        for k, r in first.items():
            c, (a, w) = composite[r], columns(k, r)
            f = vadd(b, vscale(b, c.mass, a), cross(b, w, c.moment))
            moment = vadd(b, cross(b, c.moment, a), matvec(b, c.inertia, w))
            wrench[k] = _name(b, f, "f") + _name(b, moment, "n")
        for k in first:
            for j in first:
                if j < k:
                    continue
                # the one that reaches fewer stations carries the composite
                near, far = (k, j) if first[k] <= first[j] else (j, k)
                a, w = columns(near, first[far])
                terms.mass[k][j].append(dot(b, a + w, wrench[far]))
    if "gravity_vector" in quantities:
        g = list(gravity)
        load: dict[int, Vec] = {}
        for k, r in first.items():
            if r not in load:
                c = composite[r]
                load[r] = [-c.mass * gi for gi in g] + _name(b, cross(b, g, c.moment), "G")
            a, w = columns(k, r)
            terms.gravity[k].append(dot(b, a + w, load[r]))
    return terms
