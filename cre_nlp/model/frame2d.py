"""2D frame finite elements (bar + Euler-Bernoulli bending) and what only a plane frame has.

Element matrices are small pure functions of (E, A, I, rho, L, c, s); assembly
is separate and vectorised.  Units are SI throughout: m, m^2, m^4, Pa, kg/m^3,
kg, N/m, N m/rad.  DOFs per node: ``ux``, ``uy``, ``rz``.  The fields, edits,
checks, DOF map and assembly that plane and space frames share are
``cre_nlp.model.frame.FrameBase``'s; ``Frame2D`` gives it the plane element,
its geometry and its checks of nodes and elements.

The model never stores results: ``Frame2D.parametric()`` returns a new object.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from cre_nlp.errors import InputError
from cre_nlp.hypotheses.kinds import ELEMENT_TYPES, HINGE_SPRING, SUPPORT_SPRING
from cre_nlp.model.frame import (
    MAX_COORDINATE,
    FrameBase,
    _finite,
    _is_number,
    property_problem,
)

DOF_NAMES = ("ux", "uy", "rz")
ELEMENT_PARAMETER_TYPES = ELEMENT_TYPES
PARAMETER_WORDS = {
    "I": "bending stiffness EI",
    "A": "cross-section area A (axial stiffness EA and mass)",
    "E": "Young's modulus E (axial and bending stiffness)",
    "rho": "density rho (mass)",
}

# --------------------------------------------------------------------------
# Element matrices, local axes: [u1, v1, th1, u2, v2, th2]
# --------------------------------------------------------------------------
def bar_stiffness_local(EA, L):
    """Axial part of the frame element stiffness, local axes (6x6)."""
    k = np.zeros((6, 6))
    k[np.ix_([0, 3], [0, 3])] = EA / L * np.array([[1.0, -1.0], [-1.0, 1.0]])
    return k


def bending_stiffness_local(EI, L):
    """Euler-Bernoulli bending part of the frame element stiffness (6x6)."""
    k = np.zeros((6, 6))
    b = EI / L**3 * np.array([
        [12.0, 6 * L, -12.0, 6 * L],
        [6 * L, 4 * L**2, -6 * L, 2 * L**2],
        [-12.0, -6 * L, 12.0, -6 * L],
        [6 * L, 2 * L**2, -6 * L, 4 * L**2],
    ])
    k[np.ix_([1, 2, 4, 5], [1, 2, 4, 5])] = b
    return k


def consistent_mass_local(rhoA, L):
    """Consistent mass matrix of the frame element, local axes (6x6)."""
    m = np.zeros((6, 6))
    m[np.ix_([0, 3], [0, 3])] = rhoA * L / 6 * np.array([[2.0, 1.0], [1.0, 2.0]])
    m[np.ix_([1, 2, 4, 5], [1, 2, 4, 5])] = rhoA * L / 420 * np.array([
        [156.0, 22 * L, 54.0, -13 * L],
        [22 * L, 4 * L**2, 13 * L, -3 * L**2],
        [54.0, 13 * L, 156.0, -22 * L],
        [-13 * L, -3 * L**2, -22 * L, 4 * L**2],
    ])
    return m


def lumped_mass_local(rhoA, L, rotary=True):
    """Lumped mass: rhoAL/2 per translation; rotary rhoAL^3/78 (HRZ-style) or 0."""
    d = np.zeros(6)
    d[[0, 1, 3, 4]] = rhoA * L / 2
    if rotary:
        d[[2, 5]] = rhoA * L**3 / 78
    return np.diag(d)


def rotation(c, s):
    """Local-to-global transformation T (6x6): u_local = T u_global."""
    r = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
    t = np.zeros((6, 6))
    t[:3, :3] = r
    t[3:, 3:] = r
    return t


def frame_element_parts(E, A, I, rho, L, c, s, mass="lumped", rotary=True):
    """Global-axes element matrices split into the parts parameters act on.

    Returns ``(k_axial, k_bending, m)``; the element stiffness is their sum of
    the first two.  ``A`` scales ``k_axial`` and ``m``; ``I`` scales
    ``k_bending``; ``E`` both stiffness parts; ``rho`` the mass.
    """
    t = rotation(c, s)
    ka = t.T @ bar_stiffness_local(E * A, L) @ t
    kb = t.T @ bending_stiffness_local(E * I, L) @ t
    if mass == "consistent":
        m = t.T @ consistent_mass_local(rho * A, L) @ t
    else:
        m = lumped_mass_local(rho * A, L, rotary)  # invariant under rotation
    return ka, kb, m



def element_stiffness_scales(elements, L):
    """Per element (k_t, k_r): the largest translational stiffness max(EA/L, 12 EI/L^3)
    (N/m) and the rotational stiffness 4 EI/L (N m/rad) it gives its nodes."""
    E = np.array([e.E for e in elements], float)
    A = np.array([e.A for e in elements], float)
    I = np.array([e.I for e in elements], float)
    return np.maximum(E * A / L, 12 * E * I / L**3), 4 * E * I / L


_BENDING_DOFS = (1, 2, 4, 5)
_L_POWERS = ((0, 1, 0, 1), (1, 2, 1, 2), (0, 1, 0, 1), (1, 2, 1, 2))  # powers of L in the bending blocks


def _rotations(c, s):
    """(n_el, 6, 6) local-to-global transformations of elements with direction cosines (c, s)."""
    T = np.zeros((len(c), 6, 6))
    for o in (0, 3):
        T[:, o, o] = T[:, o + 1, o + 1] = c
        T[:, o, o + 1] = s
        T[:, o + 1, o] = -s
        T[:, o + 2, o + 2] = 1.0
    return T


def _rotate(T, k):
    """T^T k T for every element."""
    return np.einsum("eji,ejk,ekl->eil", T, k, T)


def _stiffness_blocks(ea, ei, L, T):
    """Global (k_axial, k_bending), each (n_el, 6, 6), from EA/L and EI/L^3 per element."""
    n = len(L)
    ka = np.zeros((n, 6, 6))
    for (i, j), v in {(0, 0): 1, (0, 3): -1, (3, 0): -1, (3, 3): 1}.items():
        ka[:, i, j] = v * ea
    kb = np.zeros((n, 6, 6))
    bend = [[12, 6, -12, 6], [6, 4, -6, 2], [-12, -6, 12, -6], [6, 2, -6, 4]]
    for a_, i in enumerate(_BENDING_DOFS):
        for b_, j in enumerate(_BENDING_DOFS):
            kb[:, i, j] = bend[a_][b_] * ei * L ** _L_POWERS[a_][b_]
    return _rotate(T, ka), _rotate(T, kb)



# --------------------------------------------------------------------------
# The model
# --------------------------------------------------------------------------
@dataclass(frozen=True)
class Element:
    """A plane-frame element: ``E`` (Pa), ``A`` (m^2), ``I`` (m^4), ``rho`` (kg/m^3) between two nodes."""

    id: int
    nodes: tuple
    E: float
    A: float
    I: float
    rho: float


@dataclass(frozen=True)
class Frame2D(FrameBase):
    """A plane frame: nodes, elements, supports, point masses, springs and hinges.

    ``nodes`` maps node id -> (x, y); ``elements`` is a tuple of ``Element``;
    ``supports`` maps node id -> tuple of fixed DOF names; ``point_masses``
    maps node id -> kg (translational); ``springs`` is a tuple of (node, dof,
    k) to ground; ``hinges`` is a tuple of (node, element, k_rot): the
    element's end rotation at that node is its own DOF ``rz@<element>``,
    joined to the node's ``rz`` by a rotational spring k_rot (N m/rad) -- a
    semi-rigid (flexible) joint.  ``mass`` is ``"lumped"`` or
    ``"consistent"``; ``rotary_inertia`` selects rhoAL^3/78 (True) or zero
    rotary inertia (False) for lumped mass.  ``groups`` and ``bounds``: named
    groups of elements and per-parameter factor bounds (``FrameBase``).
    """

    #: the plane frame's DOFs, translations, rotations and element parameter types
    dim = 2
    dof_names = DOF_NAMES
    translations = ("ux", "uy")
    rotations = ("rz",)
    element_types = ELEMENT_PARAMETER_TYPES
    parameter_words = PARAMETER_WORDS
    default_types = ("I", "A")
    hinge_form = "(node, element, k)"
    rotational_stiffness_words = "rotational stiffness 4EI/L"

    # ---------------------------------------------------------------- build
    @classmethod
    def beam(cls, length: float, n_elements: int, E: float, A: float, I: float, rho: float, clamp=0,
             mass: str = "lumped", rotary_inertia: bool = True, name: str = "beam") -> Frame2D:
        """Straight beam along x, nodes 0..n, element k joins nodes k-1 and k."""
        nodes = cls._beam_nodes(length, n_elements, 2)
        elements = tuple(Element(k, (k - 1, k), E, A, I, rho) for k in range(1, n_elements + 1))
        supports = {} if clamp is None else {clamp: DOF_NAMES}
        return cls(nodes=nodes, elements=elements, supports=supports, mass=mass,
                   rotary_inertia=rotary_inertia, name=name)

    @staticmethod
    def _factored(e, typ, f):
        return dataclasses.replace(e, **{typ: getattr(e, typ) * f})

    @staticmethod
    def _hinge_tuple(n, e, k):
        return (int(n), int(e), float(k))

    def with_point_masses(self, masses: dict) -> Frame2D:
        """A copy with point masses added (kg): ``{node: m}``."""
        pm = dict(self.point_masses)
        for n, m in masses.items():
            pm[n] = pm.get(n, 0.0) + float(m)
        return dataclasses.replace(self, point_masses=pm)

    @cached_property
    def _element_rows(self):
        """({element id: row}, element lengths), computed once per model (derived data)."""
        return {e.id: k for k, e in enumerate(self.elements)}, self.element_geometry()[0]

    def hinge_stiffness(self, node, element, dof: str = "rz") -> float:
        """The element's own rotational stiffness 4 EI/L at its end at ``node`` (N m/rad): what
        a rigid hinge spring there is scaled by."""
        rows, lengths = self._element_rows
        if element not in rows:
            raise InputError(f"{self.source}: hinge_stiffness: unknown element {element}")
        k = rows[element]
        e = self.elements[k]
        if node not in e.nodes or dof != "rz":
            raise InputError(f"{self.source}: element {element} has no end rotation {dof!r} at node {node}")
        return 4.0 * e.E * e.I / lengths[k]

    # ------------------------------------------------------------- validate
    def _check_values(self):
        for what, items in (("point mass", self.point_masses.values()), ("spring", [k for *_, k in self.springs])):
            for v in items:
                if not _is_number(v):
                    raise InputError(f"{self.source}: {what}: value must be a number, got {v!r}")

    @staticmethod
    def _is_dof_list(dofs):
        return not isinstance(dofs, str)

    @staticmethod
    def _is_node_pair(nodes):
        return len(nodes) == 2

    def _check_coordinates(self):
        src = self.source
        for nid, xy in self.nodes.items():
            if len(xy) != 2 or not all(_is_number(v) for v in xy) or not all(_finite(v) for v in xy):
                raise InputError(f"{src}: node {nid}: coordinates must be two finite numbers, got {xy!r}")
            for axis, v in zip("xy", xy):
                if abs(float(v)) > MAX_COORDINATE:
                    raise InputError(f"{src}: node {nid}: {axis} = {float(v):.6g} m is beyond the admissible "
                                     f"+-{MAX_COORDINATE:g} m (SI units: metres)")

    def _check_element(self, e):
        """The element's properties admissible and its length not zero."""
        src = self.source
        for name in ("E", "A", "I", "rho"):
            v = getattr(e, name)
            if not (_is_number(v) and _finite(v) and v > 0):
                raise InputError(f"{src}: element {e.id}: {name} must be a finite positive number, got {v!r}")
            problem = property_problem(name, float(v))
            if problem:
                raise InputError(f"{src}: element {e.id}: {problem}")
        (x1, y1), (x2, y2) = self.nodes[e.nodes[0]], self.nodes[e.nodes[1]]
        if math.hypot(x2 - x1, y2 - y1) <= 0:
            raise InputError(f"{src}: element {e.id}: zero length (nodes {e.nodes[0]} and {e.nodes[1]} coincide)")

    @staticmethod
    def _point_mass_problem(m):
        return None if _finite(m) and m >= 0 else "must be finite and >= 0"

    def _model_size(self):
        xy = np.array([self.nodes[n] for e in self.elements for n in e.nodes], float)
        return float(np.hypot(*(xy.max(axis=0) - xy.min(axis=0))))

    def _stiffness_scales(self, L):
        return element_stiffness_scales(self.elements, L)

    def _element_mass(self, L):
        return float(sum(e.rho * e.A * l for e, l in zip(self.elements, L)))

    def _translational_masses(self):
        return self.point_masses

    # ----------------------------------------------------------------- dofs
    def element_geometry(self) -> tuple:
        """Arrays (L, c, s) per element, in element order."""
        xy = np.array([[*self.nodes[e.nodes[0]], *self.nodes[e.nodes[1]]] for e in self.elements], float)
        dx, dy = xy[:, 2] - xy[:, 0], xy[:, 3] - xy[:, 1]
        L = np.hypot(dx, dy)
        return L, dx / L, dy / L

    def element_dofs(self, index: dict) -> np.ndarray:
        """(n_elements, 6) free-DOF indices, -1 where the DOF is fixed."""
        out = np.full((len(self.elements), 6), -1, dtype=np.int64)
        hinged = {(n, e) for n, e, _ in self.hinges}
        for k, e in enumerate(self.elements):
            for a, n in enumerate(e.nodes):
                for b, d in enumerate(DOF_NAMES):
                    if d == "rz" and (n, e.id) in hinged:
                        d = f"rz@{e.id}"
                    out[k, 3 * a + b] = index.get((n, d), -1)
        return out

    # ------------------------------------------------------------ matrices
    def element_parts(self) -> tuple:
        """Stacked global element matrices: (k_axial, k_bending, m), each (n_el, 6, 6).

        Vectorised over elements: the same matrices as ``frame_element_parts``.
        """
        L, c, s = self.element_geometry()
        E = np.array([e.E for e in self.elements], float)
        A = np.array([e.A for e in self.elements], float)
        I = np.array([e.I for e in self.elements], float)
        rho = np.array([e.rho for e in self.elements], float)
        T = _rotations(c, s)
        ka, kb = _stiffness_blocks(E * A / L, E * I / L**3, L, T)
        return ka, kb, _mass_blocks(rho * A * L, L, T, self.mass, self.rotary_inertia)

    def _stiffness_diagonals(self):
        ka, kb, _ = self.element_parts()
        return np.einsum("eii->ei", ka + kb)

    def _unit_stiffness(self):
        """Element stiffnesses with EA/L = 12 EI/L^3 = 1 (``singular_stiffness_message``)."""
        L, c, s = self.element_geometry()
        ka, kb = _stiffness_blocks(np.ones_like(L), np.full_like(L, 1 / 12), L, _rotations(c, s))
        return ka + kb

    def _assembly(self):
        """(K blocks, M blocks, dK per type, dM per type) of the elements."""
        ka, kb, me = self.element_parts()
        return (ka + kb, me, {"I": kb, "A": ka, "E": ka + kb, "rho": None},
                {"I": None, "A": me, "E": None, "rho": me})

    def _spring_blocks(self, index):
        """[(key, dofs, block)] of the springs to ground and the hinges, in the model's order."""
        blocks = []
        for nid, d, kval in self.springs:
            i = index.get((nid, d))
            if i is None:
                raise InputError(f"{self.source}: spring at node {nid} {d}: that DOF is fixed by a support")
            blocks.append(((SUPPORT_SPRING.tag, nid, d), np.array([i]), np.array([[kval]])))
        for nid, eid, kval in self.hinges:
            a, b = index[(nid, "rz")], index[(nid, f"rz@{eid}")]
            blocks.append(((HINGE_SPRING.tag, nid, eid), np.array([a, b]), kval * np.array([[1.0, -1.0], [-1.0, 1.0]])))
        return blocks

    def _point_mass_rows(self, index):
        rows, vals = [], []
        for nid, mval in self.point_masses.items():
            for d in ("ux", "uy"):
                i = index.get((nid, d))
                if i is not None:
                    rows.append(i)
                    vals.append(mval)
        return rows, vals


def _mass_blocks(ral, L, T, mass, rotary):
    """Global element mass matrices (n_el, 6, 6) from rho A L per element: consistent, or lumped
    (rhoAL/2 per translation, rhoAL^3/78 rotary if ``rotary``; invariant under rotation)."""
    m = np.zeros((len(L), 6, 6))
    if mass == "consistent":
        for (i, j), v in {(0, 0): 2, (0, 3): 1, (3, 0): 1, (3, 3): 2}.items():
            m[:, i, j] = v * ral / 6
        cm = [[156, 22, 54, -13], [22, 4, 13, -3], [54, 13, 156, -22], [-13, -3, -22, 4]]
        for a_, i in enumerate(_BENDING_DOFS):
            for b_, j in enumerate(_BENDING_DOFS):
                m[:, i, j] = cm[a_][b_] * ral / 420 * L ** _L_POWERS[a_][b_]
        return _rotate(T, m)
    for i in (0, 1, 3, 4):
        m[:, i, i] = ral / 2
    if rotary:
        m[:, 2, 2] = m[:, 5, 5] = ral * L**2 / 78
    return m
