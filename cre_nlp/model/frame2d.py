"""2D frame finite elements (bar + Euler-Bernoulli bending) and their assembly.

Element matrices are small pure functions of (E, A, I, rho, L, c, s); assembly
is separate and vectorised.  Units are SI throughout: m, m^2, m^4, Pa, kg/m^3,
kg, N/m, N m/rad.  DOFs per node: ``ux``, ``uy``, ``rz``.

The model never stores results: ``Frame2D.assemble()`` and
``Frame2D.parametric()`` return new objects.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import ClassVar
from functools import cached_property

import numpy as np
import scipy.sparse as sp

from cre_nlp.errors import InputError
from cre_nlp.hypotheses.kinds import (ELEMENT_TYPES, EXTENSIONS, GROUP, GROUP_TAG, HINGE_SPRING, POINT_MASS, SUPPORT_SPRING)
from cre_nlp.model.linalg import symmetric_lu

DOF_NAMES = ("ux", "uy", "rz")
#: keys of model-extension parameters: ("mass", node), ("spring", node, dof), ("hinge", node, element)
EXTENSION_KINDS = tuple(EXTENSIONS)
#: factor bounds of a spring parameter relative to its stiffness in the model (softening only)
SPRING_FACTOR_BOUNDS = (1e-9, 1.0)
ELEMENT_PARAMETER_TYPES = ELEMENT_TYPES
PARAMETER_WORDS = {
    "I": "bending stiffness EI",
    "A": "cross-section area A (axial stiffness EA and mass)",
    "E": "Young's modulus E (axial and bending stiffness)",
    "rho": "density rho (mass)",
}

#: Admissible values of a frame model (SI units), checked by ``Frame2D.validate``
#: (so by every constructor) and, naming the material or section, when a model
#: file is read (``cre_nlp.io.models``).  Each property is finite and within:
#:
#: * E 1e-3 ... 1e13 Pa, rho 1e-3 ... 1e5 kg/m^3, A 1e-14 ... 1e4 m^2,
#:   I 1e-30 ... 1e6 m^4: wide around physical values (gels to diamond at
#:   1.2e12 Pa, aerogels to osmium at 22,590 kg/m^3, a 100 nm wire to a dam),
#:   with 1 inside every range so that a nondimensional model is accepted;
#: * node coordinates within +-1e6 m; the model's size (the diagonal of the
#:   box around its nodes) at least 1e-6 m, every element at least
#:   ``MIN_LENGTH_FRACTION`` of that size long.
#:
#: Beyond these, products such as E I / L^3 or rho A L^3 overflow or fall out
#: of double precision.  The ratios within a model are bounded too (the ``MAX_*``
#: constants): a factor 1e10 leaves about 6 of the 16 digits of a double to the
#: smaller stiffness once it is added to the larger one.
PROPERTY_LIMITS = {"E": (1e-3, 1e13, "Pa"), "rho": (1e-3, 1e5, "kg/m^3"),
                   "A": (1e-14, 1e4, "m^2"), "I": (1e-30, 1e6, "m^4")}
MAX_COORDINATE = 1e6  # m, |x| and |y|
MIN_MODEL_SIZE = 1e-6  # m, diagonal of the nodes' bounding box
MIN_LENGTH_FRACTION = 1e-6  # shortest element / model size
#: largest / smallest element stiffness k_e = max(EA/L, 12 EI/L^3) (N/m)
MAX_STIFFNESS_SPREAD = 1e10
#: a spring to ground or a hinge / the largest element stiffness of its kind:
#: N/m (ux, uy) against k_e, N m/rad (rz, hinges) against 4 EI/L
MAX_SPRING_RATIO = 1e10
#: a point mass / the mass of all elements
MAX_MASS_RATIO = 1e10
#: a pivot of K below this fraction of its diagonal entry counts as zero
PIVOT_TOLERANCE = 1e-12


def property_problem(name, value):
    """Why ``value`` is not admissible for property ``name`` (E, rho, A, I), or None.

    The text continues a sentence that names the item: ``E = 1e-300 Pa is below ...``."""
    lo, hi, unit = PROPERTY_LIMITS[name]
    if value < lo:
        return f"{name} = {value:.6g} {unit} is below the admissible {lo:g} {unit} (SI units)"
    if value > hi:
        return f"{name} = {value:.6g} {unit} is above the admissible {hi:g} {unit} (SI units)"
    return None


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


def _is_number(v):
    """A real number, not a bool (``True`` is an int in Python)."""
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, (bool, np.bool_))


def _finite(v):
    """``v`` converts to a finite float (a huge int overflows: not finite)."""
    try:
        return math.isfinite(float(v))
    except (OverflowError, TypeError, ValueError):
        return False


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


def _with_unit_springs(frame, edofs, blocks, index, n):
    """K of element ``blocks`` plus every spring and hinge of ``frame`` at its DOF's diagonal
    entry (the unit-value model of ``Frame2D.singular_stiffness_message``)."""
    from cre_nlp.model.parametric import coo_from_blocks

    K = coo_from_blocks(edofs, blocks, n).tolil()
    diag = K.diagonal()
    for nid, d, _ in frame.springs:
        i = index.get((nid, d))
        if i is not None:
            K[i, i] += diag[i] if diag[i] > 0 else 1.0
    for nid, eid, _ in frame.hinges:
        a, b = index[(nid, "rz")], index[(nid, f"rz@{eid}")]
        k = max(diag[b], 1e-300)
        K[a, a] += k
        K[b, b] += k
        K[a, b] -= k
        K[b, a] -= k
    return K.tocsc()


def _weak_pivot(K):
    """None if every pivot of K, scaled to a unit diagonal and factorised by sparse LU in a
    symmetric ordering, is above ``PIVOT_TOLERANCE``; else the smallest pivot (0.0 for an
    exactly singular K or a zero diagonal entry)."""

    K = sp.csc_matrix(K)
    K.sort_indices()
    d = np.abs(K.diagonal())
    if not np.all(d > 0):
        return 0.0
    scale = sp.diags(1 / np.sqrt(d))
    Ks = (scale @ K @ scale).tocsc()
    Ks.sort_indices()
    try:
        lu = symmetric_lu(Ks)
    except RuntimeError:
        return 0.0
    ratio = float(np.min(np.abs(lu.U.diagonal())))
    return ratio if ratio < PIVOT_TOLERANCE else None


# --------------------------------------------------------------------------
# The model
# --------------------------------------------------------------------------
@dataclass(frozen=True)
class Element:
    id: int
    nodes: tuple
    E: float
    A: float
    I: float
    rho: float


@dataclass(frozen=True)
class Frame2D:
    """A plane frame: nodes, elements, supports, point masses and springs.

    ``nodes`` maps node id -> (x, y); ``supports`` maps node id -> tuple of
    fixed DOF names; ``point_masses`` maps node id -> kg (translational);
    ``springs`` is a tuple of (node, dof, k) to ground; ``hinges`` is a tuple
    of (node, element, k_rot): the element's end rotation at that node is its
    own DOF ``rz@<element>``, joined to the node's ``rz`` by a rotational
    spring k_rot (N m/rad) -- a semi-rigid (flexible) joint.  ``mass`` is ``"lumped"`` or
    ``"consistent"``; ``rotary_inertia`` selects rhoAL^3/78 (True) or zero
    rotary inertia (False) for lumped mass.

    ``groups`` maps a group name to a tuple of element ids: the parameter
    ``("group", name, type)`` is one factor on that property of all of them
    (deck, piers, ...).  ``bounds`` maps parameter keys to their own factor
    bounds ``(low, high)``, 0 <= low < 1 < high (default: the strategy's).
    """

    #: the Model protocol (``cre_nlp.model.protocol``): nodes, supports and joints are known
    is_frame: ClassVar[bool] = True

    nodes: dict
    elements: tuple
    supports: dict = field(default_factory=dict)
    point_masses: dict = field(default_factory=dict)
    springs: tuple = ()
    hinges: tuple = ()
    mass: str = "lumped"
    rotary_inertia: bool = True
    name: str = "frame"
    groups: dict = field(default_factory=dict)
    bounds: dict = field(default_factory=dict)
    source: str = "model"  # used in error messages (a file name or "model")
    #: the plane frame's DOFs, translations, rotations and element parameter types
    dim = 2
    dof_names = DOF_NAMES
    translations = ("ux", "uy")
    rotations = ("rz",)
    element_types = ELEMENT_PARAMETER_TYPES
    extension_kinds = EXTENSION_KINDS

    def __post_init__(self):
        self.validate()

    # ---------------------------------------------------------------- build
    @classmethod
    def beam(cls, length, n_elements, E, A, I, rho, clamp=0, mass="lumped",
             rotary_inertia=True, name="beam"):
        """Straight beam along x, nodes 0..n, element k joins nodes k-1 and k."""
        if isinstance(n_elements, (bool, np.bool_)) or not isinstance(n_elements, (int, np.integer)) or n_elements < 1:
            raise InputError(f"beam: n_elements must be an integer >= 1, got {n_elements!r}")
        if not (_is_number(length) and _finite(length) and length > 0):
            raise InputError(f"beam: length must be a finite positive number of metres, got {length!r}")
        nodes = {i: (length * i / n_elements, 0.0) for i in range(n_elements + 1)}
        elements = tuple(Element(k, (k - 1, k), E, A, I, rho) for k in range(1, n_elements + 1))
        supports = {} if clamp is None else {clamp: DOF_NAMES}
        return cls(nodes=nodes, elements=elements, supports=supports, mass=mass,
                   rotary_inertia=rotary_inertia, name=name)

    def with_factors(self, factors):
        """A copy with element properties multiplied: ``{(8, "I"): 2.0}``; a group's
        key ``("group", name, type)`` multiplies that property of each of its elements."""
        by_id = {e.id: e for e in self.elements}
        new = dict(by_id)
        for key, f in factors.items():
            if not (_is_number(f) and _finite(f)):
                raise InputError(f"{self.source}: with_factors: the factor of {key!r} must be a finite number, got {f!r}")
            for eid, typ in self._element_keys(key, by_id, "with_factors"):
                e = new[eid]
                new[eid] = dataclasses.replace(e, **{typ: getattr(e, typ) * float(f)})
        return dataclasses.replace(self, elements=tuple(new[e.id] for e in self.elements))

    def _element_keys(self, key, known, where):
        """The (element, type) keys a parameter key acts on: itself, or a group's members."""
        if isinstance(key, tuple) and len(key) == 3 and key[0] == GROUP_TAG:
            _, name, typ = key
            if name not in self.groups:
                known_groups = ", ".join(map(str, self.groups)) or "none"
                raise InputError(f"{self.source}: {where}: unknown group {name!r} (groups: {known_groups})")
            if typ not in self.element_types:
                raise InputError(f"{self.source}: unknown parameter type {typ!r} for group {name!r}; "
                                 f"choose from {', '.join(self.element_types)}")
            return [(eid, typ) for eid in self.groups[name]]
        return [self._check_parameter(key, known, where)]

    def _check_parameter(self, key, known, where):
        if not isinstance(key, tuple) or len(key) != 2:
            raise InputError(f"{self.source}: {where}: a parameter is an (element id, type) pair, got {key!r}")
        eid, typ = key
        if eid not in known:
            raise InputError(f"{self.source}: {where}: unknown element {eid}")
        if typ not in self.element_types:
            raise InputError(f"{self.source}: unknown parameter type {typ!r} for element {eid}; "
                             f"choose from {', '.join(self.element_types)}")
        return eid, typ

    def with_point_masses(self, masses):
        pm = dict(self.point_masses)
        for n, m in masses.items():
            pm[n] = pm.get(n, 0.0) + float(m)
        return dataclasses.replace(self, point_masses=pm)

    def with_springs(self, springs):
        return dataclasses.replace(self, springs=tuple(self.springs) + tuple(springs))

    def with_supports(self, supports):
        return dataclasses.replace(self, supports=dict(supports))

    def with_hinges(self, hinges):
        """A copy with flexible joints added: ``[(node, element, k_rot), ...]``."""
        return dataclasses.replace(self, hinges=tuple(self.hinges) + tuple((int(n), int(e), float(k))
                                                                           for n, e, k in hinges))

    def diagonal_stiffness(self):
        """{(node, dof): diagonal stiffness} from the elements alone, with the supports released
        (what a rigid support spring is scaled by)."""
        free = self.with_supports({})
        index, _ = free.dof_map()
        ka, kb, _ = free.element_parts()
        edofs = free.element_dofs(index)
        d = np.zeros(len(index))
        np.add.at(d, edofs.reshape(-1), np.einsum("eii->ei", ka + kb).reshape(-1))
        return {lab: d[i] for lab, i in index.items()}

    @cached_property
    def _element_rows(self):
        """({element id: row}, element lengths), computed once per model (derived data)."""
        return {e.id: k for k, e in enumerate(self.elements)}, self.element_geometry()[0]

    def hinge_stiffness(self, node, element, dof="rz"):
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

    def mass_scale(self):
        """Reference mass (kg) of a point-mass parameter: 5 % of the structure's mass."""
        L, _, _ = self.element_geometry()
        total = float(sum(e.rho * e.A * l for e, l in zip(self.elements, L)))
        return 0.05 * total

    # ------------------------------------------------------------- validate
    def validate(self):
        """Check the model: a problem is an InputError naming the item and the value.

        Beyond types and references, the values must lie in the admissible
        ranges of ``PROPERTY_LIMITS`` and the ``MAX_*`` ratios (module
        docstring of the constants): they keep K and M finite and solvable in
        double precision."""
        self._validate_kinds()
        self._validate_elements()
        self._validate_attachments()
        self._validate_hinges()
        self._validate_scales()
        validate_groups(self)

    def _validate_kinds(self):
        src = self.source
        if not self.elements:
            raise InputError(f"{src}: the model has no elements")
        for what, items in (("point mass", self.point_masses.values()), ("spring", [k for *_, k in self.springs])):
            for v in items:
                if not _is_number(v):
                    raise InputError(f"{src}: {what}: value must be a number, got {v!r}")
        for nid, dofs in self.supports.items():
            if isinstance(dofs, str):
                raise InputError(f"{src}: support at node {nid}: dofs must be a list such as ['ux', 'uy'], got {dofs!r}")
        if self.mass not in ("lumped", "consistent"):
            raise InputError(f"{src}: mass must be 'lumped' or 'consistent', got {self.mass!r}")
        for nid, xy in self.nodes.items():
            if len(xy) != 2 or not all(_is_number(v) for v in xy) or not all(_finite(v) for v in xy):
                raise InputError(f"{src}: node {nid}: coordinates must be two finite numbers, got {xy!r}")
            for axis, v in zip("xy", xy):
                if abs(float(v)) > MAX_COORDINATE:
                    raise InputError(f"{src}: node {nid}: {axis} = {float(v):.6g} m is beyond the admissible "
                                     f"+-{MAX_COORDINATE:g} m (SI units: metres)")

    def _validate_elements(self):
        src = self.source
        seen = set()
        for e in self.elements:
            if e.id in seen:
                raise InputError(f"{src}: duplicate element id {e.id}")
            seen.add(e.id)
            if len(e.nodes) != 2:
                raise InputError(f"{src}: element {e.id}: needs exactly 2 nodes, got {e.nodes!r}")
            for n in e.nodes:
                if n not in self.nodes:
                    raise InputError(f"{src}: element {e.id}: unknown node {n}")
            if e.nodes[0] == e.nodes[1]:
                raise InputError(f"{src}: element {e.id}: both ends are node {e.nodes[0]}")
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

    def _validate_attachments(self):
        src = self.source
        for nid, dofs in self.supports.items():
            if nid not in self.nodes:
                raise InputError(f"{src}: support: unknown node {nid}")
            for d in dofs:
                if d not in DOF_NAMES:
                    raise InputError(f"{src}: support at node {nid}: unknown dof {d!r}; choose from ux, uy, rz")
        for nid, m in self.point_masses.items():
            if nid not in self.nodes:
                raise InputError(f"{src}: point mass: unknown node {nid}")
            if not (_finite(m) and m >= 0):
                raise InputError(f"{src}: point mass at node {nid}: must be finite and >= 0, got {m!r}")
        for (nid, d, k) in self.springs:
            if nid not in self.nodes:
                raise InputError(f"{src}: spring: unknown node {nid}")
            if d not in DOF_NAMES:
                raise InputError(f"{src}: spring at node {nid}: unknown dof {d!r}; choose from ux, uy, rz")
            if not (_finite(k) and k > 0):
                raise InputError(f"{src}: spring at node {nid} {d}: k must be finite and > 0, got {k!r}")

    def _validate_hinges(self):
        src = self.source
        by_id = {e.id: e for e in self.elements}
        seen_h = set()
        for (nid, eid, k) in self.hinges:
            where = f"{src}: hinge at node {nid}, element {eid}"
            if nid not in self.nodes:
                raise InputError(f"{where}: unknown node {nid}")
            if eid not in by_id:
                raise InputError(f"{where}: unknown element {eid}")
            if nid not in by_id[eid].nodes:
                raise InputError(f"{where}: element {eid} does not end at node {nid} (its nodes are {by_id[eid].nodes})")
            if not (_is_number(k) and _finite(k) and k > 0):
                raise InputError(f"{where}: k_rot must be finite and > 0, got {k!r}")
            if "rz" in self.supports.get(nid, ()):
                raise InputError(f"{where}: the node's rotation is fixed by a support; use a support spring instead")
            if (nid, eid) in seen_h:
                raise InputError(f"{where}: listed twice")
            seen_h.add((nid, eid))
        by_node = {}
        for e in self.elements:
            for nd in e.nodes:
                by_node.setdefault(nd, []).append(e.id)
        for nid in {n for n, _ in seen_h}:
            attached = by_node.get(nid, [])
            if all((nid, e) in seen_h for e in attached) and not any(n == nid and d == "rz" for n, d, _ in self.springs):
                raise InputError(f"{src}: hinges at node {nid}: every element there is hinged, so the node's "
                                 f"rotation has no stiffness; leave one element rigidly connected")

    def _validate_scales(self):
        """The model's size, element lengths and the ratios of stiffnesses and masses."""
        src = self.source
        xy = np.array([self.nodes[n] for e in self.elements for n in e.nodes], float)
        size = float(np.hypot(*(xy.max(axis=0) - xy.min(axis=0))))
        if size < MIN_MODEL_SIZE:
            raise InputError(f"{src}: the model's size (the diagonal of the box around its nodes) is {size:.3g} m, "
                             f"below the admissible {MIN_MODEL_SIZE:g} m (SI units: metres)")
        L, _, _ = self.element_geometry()
        kt, kr = element_stiffness_scales(self.elements, L)
        check_lengths_and_spread(self, L, size, kt)
        self._validate_springs(float(kt.max()), float(kr.max()))
        total = float(sum(e.rho * e.A * l for e, l in zip(self.elements, L)))
        check_point_masses(self, self.point_masses, total)

    def _validate_springs(self, kt_max, kr_max):
        src = self.source
        items = [(f"spring at node {n} {d}", k, kr_max if d == "rz" else kt_max, "N m/rad" if d == "rz" else "N/m")
                 for n, d, k in self.springs]
        items += [(f"hinge at node {n}, element {e}", k, kr_max, "N m/rad") for n, e, k in self.hinges]
        for what, k, ref, unit in items:
            if k > MAX_SPRING_RATIO * ref:
                kind = "rotational stiffness 4EI/L" if unit == "N m/rad" else "element stiffness"
                raise InputError(f"{src}: {what}: stiffness {k:.3g} {unit} is {k / ref:.3g} x the model's largest "
                                 f"{kind} ({ref:.3g} {unit}); the model cannot be solved in double precision "
                                 f"(at most {MAX_SPRING_RATIO:g} x)")

    # ----------------------------------------------------------------- dofs
    def dof_map(self):
        """(free_index, labels): free_index[(node, dof)] -> row in K; labels list.

        A hinge (node, element, k) adds the DOF ``(node, "rz@<element>")``
        right after the node's own DOFs."""
        labels = []
        hinged = {}
        for nid, eid, _ in self.hinges:
            hinged.setdefault(nid, []).append(eid)
        for nid in self.nodes:
            fixed = set(self.supports.get(nid, ()))
            for d in DOF_NAMES:
                if d not in fixed:
                    labels.append((nid, d))
            for eid in hinged.get(nid, ()):
                labels.append((nid, f"rz@{eid}"))
        return {lab: i for i, lab in enumerate(labels)}, labels

    def element_geometry(self):
        """Arrays (L, c, s) per element, in element order."""
        xy = np.array([[*self.nodes[e.nodes[0]], *self.nodes[e.nodes[1]]] for e in self.elements], float)
        dx, dy = xy[:, 2] - xy[:, 0], xy[:, 3] - xy[:, 1]
        L = np.hypot(dx, dy)
        return L, dx / L, dy / L

    def element_dofs(self, index):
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
    def element_parts(self):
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
        n = len(L)
        m = np.zeros((n, 6, 6))
        ral = rho * A * L
        if self.mass == "consistent":
            for (i, j), v in {(0, 0): 2, (0, 3): 1, (3, 0): 1, (3, 3): 2}.items():
                m[:, i, j] = v * ral / 6
            cm = [[156, 22, 54, -13], [22, 4, 13, -3], [54, 13, 156, -22], [-13, -3, -22, 4]]
            for a_, i in enumerate(_BENDING_DOFS):
                for b_, j in enumerate(_BENDING_DOFS):
                    m[:, i, j] = cm[a_][b_] * ral / 420 * L ** _L_POWERS[a_][b_]
            m = _rotate(T, m)
        else:  # lumped: invariant under rotation
            for i in (0, 1, 3, 4):
                m[:, i, i] = ral / 2
            if self.rotary_inertia:
                m[:, 2, 2] = m[:, 5, 5] = ral * L**2 / 78
        return ka, kb, m

    def singular_stiffness_message(self):
        """Why this model's K failed its pivot check, in one line.

        A mechanism moves without strain whatever the stiffness values: the
        same connectivity, supports, springs and hinges with every element's
        EA/L = 12 EI/L^3 and every spring at its DOF's diagonal entry is
        singular too.  Otherwise the values are out of range for double
        precision, and the message names the extreme ones."""
        src = self.source
        index, labels = self.dof_map()
        L, c, s = self.element_geometry()
        ka, kb = _stiffness_blocks(np.ones_like(L), np.full_like(L, 1 / 12), L, _rotations(c, s))
        n = len(labels)
        K = _with_unit_springs(self, self.element_dofs(index), ka + kb, index, n)
        if _weak_pivot(K) is not None:
            return (f"{src}: the stiffness matrix is singular: the structure is a mechanism "
                    f"(add supports or check connectivity)")
        kt, kr = element_stiffness_scales(self.elements, L)
        lo, hi = int(np.argmin(kt)), int(np.argmax(kt))
        what = []
        if kt[hi] > 1e3 * kt[lo]:
            what.append(f"element stiffnesses max(EA/L, 12EI/L^3) span {kt[lo]:.3g} N/m (element "
                        f"{self.elements[lo].id}) to {kt[hi]:.3g} N/m (element {self.elements[hi].id})")
        unit = {"rz": "N m/rad"}
        soft = [(k / (kr.max() if d == "rz" else kt[hi]), f"spring at node {nd} {d} ({k:.3g} {unit.get(d, 'N/m')})")
                for nd, d, k in self.springs]
        soft += [(k / kr.max(), f"hinge at node {nd}, element {e} ({k:.3g} N m/rad)") for nd, e, k in self.hinges]
        if soft and min(soft)[0] < 1e-6:
            ratio, name = min(soft)
            what.append(f"the {name} is {ratio:.3g} x the largest element stiffness of its kind")
        if not what:
            what.append("a part of the structure is held by stiffnesses far below those of the rest")
        return (f"{src}: the stiffness matrix is singular in double precision, although the structure is not a "
                f"mechanism: the stiffness values are out of range ({'; '.join(what)}); bring them closer together")

    def parametric(self, parameters=None):
        """The affine parametric model K(p) = K0 + sum p_j dK_j, M(p) likewise.

        ``parameters``: iterable of (element_id, type) with type in I, A, E,
        rho; default every element's I and A (the paper's choice).
        """
        from cre_nlp.model.parametric import ParametricModel, ZoneSet, coo_from_blocks

        index, labels = self.dof_map()
        if not labels:
            raise InputError(f"{self.source}: every DOF is fixed: nothing can vibrate")
        n = len(labels)
        edofs = self.element_dofs(index)
        ka, kb, me = self.element_parts()
        K = coo_from_blocks(edofs, ka + kb, n)
        M = coo_from_blocks(edofs, me, n)
        # springs to ground and hinge springs: 2x2 / 1x1 blocks on the free DOFs
        spring_blocks = []  # (key, dofs, block)
        for nid, d, kval in self.springs:
            i = index.get((nid, d))
            if i is None:
                raise InputError(f"{self.source}: spring at node {nid} {d}: that DOF is fixed by a support")
            spring_blocks.append(((SUPPORT_SPRING.tag, nid, d), np.array([i]), np.array([[kval]])))
        for nid, eid, kval in self.hinges:
            a, b = index[(nid, "rz")], index[(nid, f"rz@{eid}")]
            spring_blocks.append(((HINGE_SPRING.tag, nid, eid), np.array([a, b]), kval * np.array([[1.0, -1.0], [-1.0, 1.0]])))
        pm_rows = []
        for nid, mval in self.point_masses.items():
            for d in ("ux", "uy"):
                i = index.get((nid, d))
                if i is not None:
                    pm_rows.append((i, mval))
        if spring_blocks:  # all spring blocks in one sparse sum (one by one grows with their number squared)
            r = np.concatenate([np.repeat(dofs, len(dofs)) for _, dofs, _ in spring_blocks])
            c = np.concatenate([np.tile(dofs, len(dofs)) for _, dofs, _ in spring_blocks])
            v = np.concatenate([blk.reshape(-1) for _, _, blk in spring_blocks])
            K = (K + sp.csc_matrix((v, (r, c)), shape=(n, n))).tocsc()
        if pm_rows:
            M = M + sp.csc_matrix(([v for _, v in pm_rows], ([i for i, _ in pm_rows], [i for i, _ in pm_rows])), shape=(n, n))
        if not (np.all(np.isfinite(K.data)) and np.all(np.isfinite(M.data))):
            raise InputError(f"{self.source}: the assembled K or M is not finite (overflow: check units and coordinates)")

        if parameters is None:
            parameters = [(e.id, t) for e in self.elements for t in ("I", "A")]
        springs_by_key = {key: (dofs, blk) for key, dofs, blk in spring_blocks}
        params = frame_parameters(self, parameters, index, edofs, springs_by_key, n,
                                  dk={"I": kb, "A": ka, "E": ka + kb, "rho": None},
                                  dm={"I": None, "A": me, "E": None, "rho": me})
        zones = ZoneSet.from_blocks([e.id for e in self.elements], edofs, ka + kb, n)
        if spring_blocks:
            rr = np.concatenate([np.repeat(d, len(d)) for _, d, _ in spring_blocks])
            cc = np.concatenate([np.tile(d, len(d)) for _, d, _ in spring_blocks])
            vv = np.concatenate([b.reshape(-1) for _, _, b in spring_blocks])
            zones = zones.with_extra("springs", sp.csc_matrix((vv, (rr, cc)), shape=(n, n)))
        coords = np.array([self.nodes[nid] for nid, _ in labels], float)
        return ParametricModel(K0=K.tocsc(), M0=M.tocsc(), parameters=tuple(params), zones=zones,
                               dof_labels=tuple(labels), name=self.name, source=self.source,
                               dof_coords=coords, frame=self, groups=dict(self.groups))


# --------------------------------------------------------------------------
# Groups of elements and per-parameter bounds (plane and space frames)
# --------------------------------------------------------------------------
def check_lengths_and_spread(frame, L, size, kt):
    """Every element of ``frame`` (plane or space) at least ``MIN_LENGTH_FRACTION`` of the
    model's ``size`` long, and their stiffnesses ``kt`` (N/m) within ``MAX_STIFFNESS_SPREAD``:
    one-line errors naming the element (the odd one out of the spread)."""
    src = frame.source
    k = int(np.argmin(L))
    if L[k] < MIN_LENGTH_FRACTION * size:
        raise InputError(f"{src}: element {frame.elements[k].id}: length {L[k]:.3g} m is below "
                         f"{MIN_LENGTH_FRACTION:g} of the model's size ({size:.3g} m); merge its nodes "
                         f"or check the coordinates")
    lo, hi = int(np.argmin(kt)), int(np.argmax(kt))
    if kt[hi] > MAX_STIFFNESS_SPREAD * kt[lo]:
        med = np.median(np.log(kt))
        odd, other = (hi, lo) if np.log(kt[hi]) - med >= med - np.log(kt[lo]) else (lo, hi)
        raise InputError(f"{src}: element {frame.elements[odd].id}: stiffness {kt[odd]:.3g} N/m is "
                         f"{kt[odd] / kt[other]:.3g} x that of element {frame.elements[other].id} "
                         f"({kt[other]:.3g} N/m); element stiffnesses max(EA/L, 12EI/L^3) must lie within a "
                         f"factor {MAX_STIFFNESS_SPREAD:g} for the model to be solved in double precision")


def frame_parameters(frame, parameters, index, edofs, springs_by_key, n, dk, dm):
    """The ``Parameter`` of every key of ``parameters`` of ``frame`` (plane or space):
    element ``(id, type)``, group ``("group", name, type)`` or extension keys.  ``dk``,
    ``dm``: per type, the stacked element blocks (n_el, k, k) it scales in K and M, or None;
    ``edofs`` the elements' DOFs, ``n`` the model's."""
    from cre_nlp.model.parametric import Parameter

    eid_pos = {e.id: k for k, e in enumerate(frame.elements)}
    adjacent = {}
    for e in frame.elements:
        for nd in e.nodes:
            adjacent.setdefault(nd, e.id)
    size = edofs.shape[1]
    zero = np.zeros((size, size))
    zero.flags.writeable = False  # shared by the parameters that leave K or M alone
    words = getattr(frame, "parameter_words", PARAMETER_WORDS)
    types = set(frame.element_types)
    params, seen = [], set()
    m_ref = None  # the point masses' reference mass (computed once)
    for item in parameters:
        item = tuple(item)
        if item in seen:
            raise InputError(f"{frame.source}: parameter {item!r} is listed twice")
        seen.add(item)
        if item and item[0] in frame.extension_kinds:
            if m_ref is None:
                m_ref = frame.mass_scale()
            params.append(extension_parameter(frame, item, index, springs_by_key, adjacent, m_ref))
            continue
        if item and item[0] == GROUP_TAG:
            members = frame._element_keys(item, eid_pos, "parameter")
            params.append(group_parameter(frame, item, members, eid_pos, edofs, dk, dm, n))
            continue
        if len(item) == 2 and item[1] in types and item[0] in eid_pos:  # the common case, checked fast
            eid, typ = item
        else:
            eid, typ = frame._check_parameter(item, eid_pos, "parameter")
        k = eid_pos[eid]
        params.append(Parameter(key=(eid, typ), zone=eid, dofs=edofs[k],
                                dK=zero if dk[typ] is None else dk[typ][k],
                                dM=zero if dm[typ] is None else dm[typ][k],
                                bounds=frame.bounds.get((eid, typ)), text=f"element {eid}: {words[typ]}"))
    return params


def check_point_masses(frame, masses, total):
    """Every point mass (``masses``: node -> kg) at most ``MAX_MASS_RATIO`` x the elements'
    mass ``total``: one-line errors naming the node."""
    for nid, m in masses.items():
        if m > MAX_MASS_RATIO * total:
            raise InputError(f"{frame.source}: point mass at node {nid}: {m:.3g} kg is {m / total:.3g} x the mass "
                             f"of the model's elements ({total:.3g} kg); at most {MAX_MASS_RATIO:g} x can be "
                             f"solved in double precision")


def validate_groups(frame):
    """The groups and per-parameter bounds of a frame (``Frame2D``, ``Frame3D``): one-line errors."""
    src = frame.source
    ids = {e.id for e in frame.elements}
    owner = {}
    for name, members in frame.groups.items():
        if not isinstance(name, str) or not name:
            raise InputError(f"{src}: a group name must be a non-empty string, got {name!r}")
        if isinstance(members, (str, bytes)) or not len(members):
            raise InputError(f"{src}: group {name!r}: needs a non-empty list of element ids")
        if len(set(members)) != len(members):
            raise InputError(f"{src}: group {name!r}: an element is listed twice")
        for eid in members:
            if eid not in ids:
                raise InputError(f"{src}: group {name!r}: unknown element {eid}")
            owner.setdefault(eid, name)
    for key, b in frame.bounds.items():
        ok = (isinstance(b, (tuple, list)) and len(b) == 2 and all(_is_number(v) and _finite(v) for v in b)
              and 0 <= b[0] < 1 < b[1])
        if not ok:
            raise InputError(f"{src}: bounds of parameter {key!r} must be (low, high) factors with "
                             f"0 <= low < 1 < high, got {b!r}")


def group_parameter(frame, key, members, eid_pos, edofs, dk, dm, n):
    """The ``Parameter`` of group ``key = ("group", name, type)``: the sum of its members'
    element parts, as sparse matrices on the free DOFs (``members``: its (element, type) keys)."""
    from cre_nlp.model.parametric import Parameter, coo_from_blocks

    _, name, typ = key
    rows = np.array([eid_pos[eid] for eid, _ in members], dtype=np.int64)
    zero = sp.csc_matrix((n, n))
    dK = zero if dk[typ] is None else coo_from_blocks(edofs[rows], dk[typ][rows], n)
    dM = zero if dm[typ] is None else coo_from_blocks(edofs[rows], dm[typ][rows], n)
    words = getattr(frame, "parameter_words", PARAMETER_WORDS)[typ]
    return Parameter(key=key, zone=name, dK_sparse=dK.tocsc(), dM_sparse=dM.tocsc(), kind=GROUP.name,
                     element=tuple(frame.groups[name]), bounds=frame.bounds.get(key),
                     text=f"group {name} ({len(members)} elements): {words}")


def extension_parameter(frame, key, index, springs_by_key, adjacent, m_ref):
    """The ``Parameter`` of a model extension of ``frame`` (plane or space): ``("mass", node)``
    on the node's free translations (``m_ref`` kg per unit p), or a spring or hinge the model
    has (``springs_by_key``: key -> (DOFs, block)); a space frame's hinge key names its axis,
    ``("hinge", node, element, dof)``."""
    from cre_nlp.model.parametric import Parameter

    src = frame.source
    kind = EXTENSIONS.get(key[0])
    if kind is POINT_MASS:
        if len(key) != 2 or key[1] not in frame.nodes:
            raise InputError(f"{src}: parameter {key!r}: a point mass needs a known node, e.g. ('mass', 11)")
        nid = key[1]
        dofs = np.array([index[(nid, d)] for d in frame.translations if (nid, d) in index], dtype=np.int64)
        if not len(dofs):
            raise InputError(f"{src}: parameter {key!r}: every translation of node {nid} is fixed")
        return Parameter(key=key, zone=adjacent.get(nid), dofs=dofs, dK=np.zeros((len(dofs), len(dofs))),
                         dM=m_ref * np.eye(len(dofs)), bounds=(1.0, 21.0), kind=POINT_MASS.name, node=nid,
                         scale=m_ref, text=f"point mass at node {nid}")
    if kind is not None and kind.is_spring:
        if key not in springs_by_key:
            hinge = "hinge (node, element, dof)" if frame.dim == 3 else "hinge (node, element)"
            what = "spring (node, dof)" if kind is SUPPORT_SPRING else hinge
            raise InputError(f"{src}: parameter {key!r}: the model has no such {what}")
        dofs, blk = springs_by_key[key]
        nid = key[1]
        k0 = float(abs(blk[0, 0]))
        if kind is SUPPORT_SPRING:
            return Parameter(key=key, zone=adjacent.get(nid), dofs=dofs, dK=blk.copy(), dM=np.zeros_like(blk),
                             bounds=SPRING_FACTOR_BOUNDS, kind=SUPPORT_SPRING.name, node=nid, dof=key[2],
                             scale=k0, rebase=True, text=f"spring at node {nid} {key[2]}")
        eid, d = key[2], (key[3] if len(key) == 4 else "rz")
        about = f" ({d})" if len(key) == 4 else ""
        return Parameter(key=key, zone=eid, dofs=dofs, dK=blk.copy(), dM=np.zeros_like(blk),
                         bounds=SPRING_FACTOR_BOUNDS, kind=HINGE_SPRING.name, node=nid, dof=d,
                         element=eid, scale=k0, rebase=True, text=f"joint of element {eid} at node {nid}{about}")
    choices = ", ".join(frame.extension_kinds)
    raise InputError(f"{src}: unknown parameter kind {key[0]!r}; choose from {choices}")
