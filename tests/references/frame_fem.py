"""A small, independent 3-D frame finite-element model (NumPy only), the tests' oracle for
elastic links.

Euler-Bernoulli frame elements with 12 degrees of freedom (per node: translations u, v, w [m]
and rotations rx, ry, rz [rad], all in the global frame), written once in the element's local
frame (x along the element) and rotated into the global one:

* stiffness: axial ``EA``, torsion ``GJ``, bending in both local planes (``EI_y`` for the
  deflection along local z, ``EI_z`` for the deflection along local y); one planar Hermite
  bending element serves both planes (the local x-z plane through a sign change, since
  ``ry = -dw/dx`` there);
* consistent mass: translational (Hermite cubic shapes, linear axial shapes), the polar inertia
  ``rho J_p`` for torsion and optionally the rotary (Rayleigh) inertia ``rho I`` of the
  section in bending;
* point masses with an optional rotary inertia (3x3, global axes) at nodes;
* rigid offsets as exact kinematic constraints: a slave node moves with its master,
  ``u_s = u_m + r_m x (x_s - x_m)``, ``r_s = r_m`` (a master-slave transformation of the
  degrees of freedom, not a stiff spring);
* clamped nodes (every degree of freedom zero).

Coordinates that carry no inertia (for example the rotations of massless rods' nodes) are
condensed statically and exactly before the eigenvalue problem is solved.
Nothing here uses modelgen.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg


def hermite_bending(EI: float, rho_A: float, rho_I: float, length: float
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Stiffness and consistent mass of a planar Euler-Bernoulli element, DOFs
    ``(w1, t1, w2, t2)`` with ``t = dw/dx`` [m, rad]; ``rho_I`` [kg m] the rotary inertia per
    length (0 for a Bernoulli beam without rotary inertia)."""
    L = length
    k = EI / L**3 * np.array([[12, 6 * L, -12, 6 * L],
                              [6 * L, 4 * L * L, -6 * L, 2 * L * L],
                              [-12, -6 * L, 12, -6 * L],
                              [6 * L, 2 * L * L, -6 * L, 4 * L * L]])
    m = rho_A * L / 420.0 * np.array([[156, 22 * L, 54, -13 * L],
                                     [22 * L, 4 * L * L, 13 * L, -3 * L * L],
                                     [54, 13 * L, 156, -22 * L],
                                     [-13 * L, -3 * L * L, -22 * L, 4 * L * L]])
    m_rot = rho_I / (30.0 * L) * np.array([[36, 3 * L, -36, 3 * L],
                                          [3 * L, 4 * L * L, -3 * L, -L * L],
                                          [-36, -3 * L, 36, -3 * L],
                                          [3 * L, -L * L, -3 * L, 4 * L * L]])
    return k, m + m_rot


def _bar(stiffness_per_length: float, mass_per_length: float, length: float
         ) -> tuple[np.ndarray, np.ndarray]:
    """Two-node element with linear shapes (axial or torsion): stiffness, consistent mass."""
    k = stiffness_per_length / length * np.array([[1.0, -1.0], [-1.0, 1.0]])
    m = mass_per_length * length / 6.0 * np.array([[2.0, 1.0], [1.0, 2.0]])
    return k, m


@dataclass(frozen=True)
class Section:
    """Rigidities [N, N m^2] and inertia per length [kg/m, kg m] of a beam section."""

    EA: float
    GJ: float
    EI_y: float
    EI_z: float
    rho_A: float = 0.0
    rho_Jp: float = 0.0
    rho_Iy: float = 0.0
    rho_Iz: float = 0.0

    @classmethod
    def round_rod(cls, EI: float, GJ: float, diameter: float, density: float = 0.0,
                  rotary_inertia: bool = False) -> Section:
        """A solid round rod of ``diameter`` [m]: ``E = EI / I``, ``EA = E A``; the mass terms
        from ``density`` [kg/m^3] (bending rotary inertia only with ``rotary_inertia``)."""
        area = math.pi * diameter**2 / 4.0
        second_moment = math.pi * diameter**4 / 64.0
        rho_i = density * second_moment if rotary_inertia else 0.0
        return cls(EA=EI / second_moment * area, GJ=GJ, EI_y=EI, EI_z=EI,
                   rho_A=density * area, rho_Jp=density * 2.0 * second_moment,
                   rho_Iy=rho_i, rho_Iz=rho_i)


def element_matrices(section: Section, length: float) -> tuple[np.ndarray, np.ndarray]:
    """12x12 stiffness and consistent mass in the local frame, node DOFs
    ``(u, v, w, rx, ry, rz)``."""
    K = np.zeros((12, 12))
    M = np.zeros((12, 12))

    def place(k: np.ndarray, m: np.ndarray, dofs: list[int], signs: list[float]) -> None:
        s = np.diag(signs)
        K[np.ix_(dofs, dofs)] += s @ k @ s
        M[np.ix_(dofs, dofs)] += s @ m @ s

    place(*_bar(section.EA, section.rho_A, length), [0, 6], [1, 1])
    place(*_bar(section.GJ, section.rho_Jp, length), [3, 9], [1, 1])
    # deflection along local y, slope dv/dx = rz
    place(*hermite_bending(section.EI_z, section.rho_A, section.rho_Iz, length),
          [1, 5, 7, 11], [1, 1, 1, 1])
    # deflection along local z, slope dw/dx = -ry
    place(*hermite_bending(section.EI_y, section.rho_A, section.rho_Iy, length),
          [2, 4, 8, 10], [1, -1, 1, -1])
    return K, M


def local_axes(axis: np.ndarray, reference: np.ndarray | None = None) -> np.ndarray:
    """Rows: the element's local x (along ``axis``), y and z in global coordinates. Local z is
    ``x cross reference`` normalised (the reference defaults to global z, or global y when the
    element is along z)."""
    ex = axis / np.linalg.norm(axis)
    if reference is None:
        reference = np.array([0.0, 0.0, 1.0])
        if abs(ex @ reference) > 0.9:
            reference = np.array([0.0, 1.0, 0.0])
    ey = reference - (reference @ ex) * ex
    ey /= np.linalg.norm(ey)
    ez = np.cross(ex, ey)
    return np.array([ex, ey, ez])


def _skew(r: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]])


@dataclass
class FrameModel:
    """A frame structure: nodes, beam elements, point masses, rigid offsets, clamps."""

    nodes: list[np.ndarray] = field(default_factory=list)
    elements: list[tuple[int, int, Section, np.ndarray | None]] = field(default_factory=list)
    masses: list[tuple[int, float, np.ndarray]] = field(default_factory=list)
    masters: dict[int, int] = field(default_factory=dict)
    clamped: set[int] = field(default_factory=set)
    labels: dict[str, int] = field(default_factory=dict)  # named nodes

    def node(self, position: np.ndarray | list[float]) -> int:
        """Add a node at ``position`` [m]; returns its index."""
        self.nodes.append(np.asarray(position, dtype=float))
        return len(self.nodes) - 1

    def beam(self, start: int, end: int, section: Section, n_elements: int = 1,
             reference: np.ndarray | None = None) -> list[int]:
        """A straight beam from node ``start`` to node ``end`` in ``n_elements`` equal
        elements; returns its node indices in order (both ends included)."""
        a, b = self.nodes[start], self.nodes[end]
        chain = [start]
        for k in range(1, n_elements):
            chain.append(self.node(a + (b - a) * k / n_elements))
        chain.append(end)
        for i, j in zip(chain[:-1], chain[1:], strict=True):
            self.elements.append((i, j, section, reference))
        return chain

    def point_mass(self, node: int, mass: float, inertia: np.ndarray | None = None) -> None:
        """A point mass [kg] at ``node``, with an optional rotary inertia [kg m^2] (global)."""
        self.masses.append((node, mass, np.zeros((3, 3)) if inertia is None
                            else np.asarray(inertia, dtype=float)))

    def rigid(self, master: int, slave: int) -> None:
        """Tie ``slave`` rigidly to ``master`` (an exact kinematic constraint)."""
        if slave in self.masters or slave in self.clamped:
            raise ValueError(f"node {slave} is already constrained")
        self.masters[slave] = master

    def clamp(self, node: int) -> None:
        self.clamped.add(node)

    # ---- assembly -----------------------------------------------------------------------

    def transformation(self) -> np.ndarray:
        """T with ``u_all = T u_free``: shape (6 n_nodes, n_free)."""
        n = len(self.nodes)
        free = [i for i in range(n) if i not in self.masters and i not in self.clamped]
        column = {node: 6 * k for k, node in enumerate(free)}
        n_free = 6 * len(free)
        blocks: dict[int, np.ndarray] = {}

        def block(i: int, depth: int = 0) -> np.ndarray:
            if depth > n:
                raise ValueError("a cycle of rigid constraints")
            if i in blocks:
                return blocks[i]
            if i in self.clamped:
                out = np.zeros((6, n_free))
            elif i in self.masters:
                m = self.masters[i]
                r = self.nodes[i] - self.nodes[m]
                A = np.eye(6)
                A[:3, 3:] = -_skew(r)  # u_s = u_m + theta_m x r = u_m - r x theta_m
                out = A @ block(m, depth + 1)
            else:
                out = np.zeros((6, n_free))
                out[:, column[i]:column[i] + 6] = np.eye(6)
            blocks[i] = out
            return out

        return np.vstack([block(i) for i in range(n)])

    def assemble(self) -> tuple[np.ndarray, np.ndarray]:
        """Global stiffness and mass over all node DOFs, shape (6 n_nodes, 6 n_nodes)."""
        size = 6 * len(self.nodes)
        K = np.zeros((size, size))
        M = np.zeros((size, size))
        for i, j, section, reference in self.elements:
            axis = self.nodes[j] - self.nodes[i]
            k_loc, m_loc = element_matrices(section, float(np.linalg.norm(axis)))
            R = local_axes(axis, reference)
            T = scipy.linalg.block_diag(R, R, R, R)
            dofs = [*range(6 * i, 6 * i + 6), *range(6 * j, 6 * j + 6)]
            K[np.ix_(dofs, dofs)] += T.T @ k_loc @ T
            M[np.ix_(dofs, dofs)] += T.T @ m_loc @ T
        for node, mass, inertia in self.masses:
            M[6 * node:6 * node + 3, 6 * node:6 * node + 3] += mass * np.eye(3)
            M[6 * node + 3:6 * node + 6, 6 * node + 3:6 * node + 6] += inertia
        return K, M

    def reduced(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(K, M, T)`` over the free DOFs after the rigid constraints and clamps."""
        K, M = self.assemble()
        T = self.transformation()
        return T.T @ K @ T, T.T @ M @ T, T

    def translation_stiffness(self, nodes: list[int]) -> np.ndarray:
        """The stiffness over the translations of the free ``nodes`` (3 per node, global
        axes, in order) with every other free DOF condensed statically (the stiffness those
        translations see when nothing else is loaded): shape (3 k, 3 k)."""
        K, _, _ = self.reduced()
        free = [i for i in range(len(self.nodes))
                if i not in self.masters and i not in self.clamped]
        kept = [6 * free.index(i) + a for i in nodes for a in range(3)]
        rest = [j for j in range(K.shape[0]) if j not in kept]
        K_kr = K[np.ix_(kept, rest)]
        return K[np.ix_(kept, kept)] - K_kr @ np.linalg.solve(K[np.ix_(rest, rest)], K_kr.T)

    def static_displacement(self, loads: dict[int, np.ndarray]) -> np.ndarray:
        """Node displacements (6 n_nodes,) under node loads ``{node: (Fx, Fy, Fz, Mx, My,
        Mz)}`` [N, N m]."""
        K, _, T = self.reduced()
        f = np.zeros(6 * len(self.nodes))
        for node, load in loads.items():
            f[6 * node:6 * node + 6] += load
        return T @ np.linalg.solve(K, T.T @ f)

    def modes(self, mass_tol: float = 1e-12, subspace: np.ndarray | None = None
              ) -> tuple[np.ndarray, np.ndarray]:
        """Natural frequencies [Hz] (sorted) and mode shapes over all node DOFs (columns).

        ``subspace`` (n_free, k) restricts the free DOFs to ``u_free = S a`` (exact for a
        subspace the structure does not couple out of, see :meth:`plane_modes`).
        Coordinates that carry no inertia are condensed statically: with ``M = V diag(l) V^T``
        split into its range ``V_r`` and null space ``V_n``, the stiffness seen by the inertial
        coordinates is ``K_rr - K_rn K_nn^-1 K_nr`` (exact for the massless directions)."""
        K, M, T = self.reduced()
        if subspace is not None:
            K, M, T = subspace.T @ K @ subspace, subspace.T @ M @ subspace, T @ subspace
        lam, V = np.linalg.eigh(M)
        inertial = lam > mass_tol * lam.max()
        Vr, Vn = V[:, inertial], V[:, ~inertial]
        Krr, Krn, Knn = Vr.T @ K @ Vr, Vr.T @ K @ Vn, Vn.T @ K @ Vn
        condense = np.linalg.solve(Knn, Krn.T) if Vn.shape[1] else np.zeros((0, Vr.shape[1]))
        K_red = Krr - Krn @ condense
        M_red = np.diag(lam[inertial])
        w2, a = scipy.linalg.eigh(0.5 * (K_red + K_red.T), M_red)
        shapes = T @ (Vr @ a - Vn @ (condense @ a))
        return np.sqrt(np.maximum(w2, 0.0)) / (2.0 * math.pi), shapes

    def plane_modes(self, normal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """For a structure lying in the plane with unit ``normal`` (nodes, element axes and
        masses in it, sections symmetric about it): the in-plane frequencies [Hz] (translations
        in the plane, rotations about ``normal``) and the out-of-plane ones (translation along
        ``normal``, rotations about in-plane axes), each sorted. The two sets decouple exactly;
        solving them apart keeps equal frequencies (a straight posture) apart too."""
        n = np.asarray(normal, dtype=float) / np.linalg.norm(normal)
        a = local_axes(n)[1:]  # two unit vectors in the plane
        n_free = self.reduced()[0].shape[0] // 6
        in_node = np.zeros((6, 3))
        in_node[:3, :2] = a.T
        in_node[3:, 2] = n
        out_node = np.zeros((6, 3))
        out_node[:3, 0] = n
        out_node[3:, 1:] = a.T
        eye = np.eye(n_free)
        return (self.modes(subspace=np.kron(eye, in_node))[0],
                self.modes(subspace=np.kron(eye, out_node))[0])


# ---- ADAM with its joints locked (the structure of the reference frequencies) ----------------

ADAM_LINKS = (
    # length, elastic length, EI, GJ, tip mass, rod diameter
    (0.5, 0.359, 288.1, 224.32, 0.7, 0.013),
    (0.5, 0.394, 100.8, 78.54, 0.5, 0.010),
)
STEEL_DENSITY = 7850.0  # kg/m^3


def adam_frame(theta2: float, theta4: float, *, density: float = 0.0, n_elements: int = 1,
               rotary_inertia: bool = False) -> FrameModel:
    """ADAM's links with the joints locked at ``theta2``, ``theta4`` [rad] (theta1 = 0):
    base clamped at the shoulder (x up), each link a rigid proximal part and an elastic rod
    ending at its tip mass, the hand rigid and massless. ``density`` [kg/m^3] gives the rods
    their mass (elastic parts only). The tips (elbow, wrist) are labelled ``tip1``, ``tip2``."""
    fem = FrameModel()
    root = fem.node([0.0, 0.0, 0.0])
    fem.clamp(root)
    angle = 0.0
    for (length, elastic, EI, GJ, tip_mass, diameter), turn in zip(
            ADAM_LINKS, (theta2, theta4), strict=True):
        angle += turn
        d = np.array([-math.cos(angle), math.sin(angle), 0.0])
        start = fem.node(fem.nodes[root] + (length - elastic) * d)
        fem.rigid(root, start)
        tip = fem.node(fem.nodes[root] + length * d)
        section = Section.round_rod(EI, GJ, diameter, density, rotary_inertia)
        fem.beam(start, tip, section, n_elements)
        fem.point_mass(tip, tip_mass)
        fem.labels[f"tip{len(fem.labels) + 1}"] = tip
        root = tip
    return fem


def adam_locked_frequencies(theta2: float, theta4: float, **kwargs: object
                            ) -> tuple[np.ndarray, np.ndarray]:
    """(in-plane, out-of-plane) locked-joint bending frequencies [Hz] of :func:`adam_frame`,
    each sorted (the axial modes, far above, are left out: the two lowest of each)."""
    fem = adam_frame(theta2, theta4, **kwargs)  # type: ignore[arg-type]
    in_plane, out_of_plane = fem.plane_modes(np.array([0.0, 0.0, 1.0]))
    return in_plane[:2], out_of_plane[:2]
