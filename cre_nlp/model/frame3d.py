"""3D space frame finite elements (Euler-Bernoulli beam-column with St-Venant
torsion) and what only a space frame has: the 3D counterpart of ``cre_nlp.model.frame2d.Frame2D``.
The fields, edits, checks, DOF map and assembly that plane and space frames share
are ``cre_nlp.model.frame.FrameBase``'s.

DOFs per node, global axes: ``ux``, ``uy``, ``uz``, ``rx``, ``ry``, ``rz``.
Units are SI throughout: m, m^2, m^4, Pa, kg/m^3, kg, kg m^2, N/m, N m/rad.

**Element.**  Two nodes, 12 DOFs in the order [ux uy uz rx ry rz] at node 1,
then at node 2.  Local axes are those of OpenSees ``geomTransf Linear`` with
the orientation vector ``vecxz``::

    x = (X2 - X1) / L,   y = normalize(vecxz x x),   z = x x y

``vecxz`` lies in the local x-z plane.  When an element gives none, it is
global Z (0, 0, 1), unless the element is parallel to Z (|x . Z| > 1 - 1e-9);
then global X (1, 0, 0).  ``Iz`` is the bending inertia in the local x-y
plane (about local z), ``Iy`` in the local x-z plane (about local y); the
torsional stiffness is G J / L.  The matrices per element:

* stiffness: axial E A / L; bending E Iz / L^3 [12, 6L, -12, 6L; ...] on
  (uy, rz) and E Iy / L^3 on (uz, ry) with the signs of the x-z plane
  (ry = -dw/dx); torsion G J / L on rx;
* consistent mass: axial rho A L / 6 [[2, 1], [1, 2]]; bending in both planes
  rho A L / 420 [156, 22L, 54, -13L; ...] (signs per plane); torsion
  rho Ip L / 6 [[2, 1], [1, 2]] with the polar moment ``Ip`` (default
  Iy + Iz).  OpenSees ``elasticBeamColumn -cMass`` uses J for the polar
  moment: set ``Ip = J`` to match it;
* lumped mass: rho A L / 2 on each translation of each node; with
  ``rotary_inertia`` also rho A L^3 / 78 about both bending axes (as
  ``Frame2D``) and rho Ip L / 2 about the element axis; without it
  translations only (OpenSees ``elasticBeamColumn``'s default mass).

**Parameters** (factor 1 + p on an element property, key ``(element, type)``):

* ``A`` scales the axial stiffness and the mass terms proportional to A
  (translational and bending-rotary, ``m_A``);
* ``Iy``, ``Iz`` scale the bending stiffness in their plane;
* ``J`` scales the torsional stiffness;
* ``E`` scales every stiffness part (axial, both bendings, torsion: G moves
  with E at a fixed Poisson ratio);
* ``rho`` scales the whole element mass (``m_A`` and the torsional ``m_t``).

The polar moment ``Ip`` is no parameter: ``with_factors`` on Iy or Iz keeps
the torsional mass of an element whose ``Ip`` is None (it fixes Ip = Iy + Iz
at its value before the factor), so that the factored model equals K(p), M(p).

The model never stores results: ``Frame3D.parametric()`` returns a new object.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from cre_nlp.errors import InputError
from cre_nlp.hypotheses.kinds import HINGE_SPRING, SUPPORT_SPRING
from cre_nlp.model.frame import (
    MAX_COORDINATE,
    PROPERTY_LIMITS,
    FrameBase,
    _finite,
    _is_number,
    property_problem,
)

DOF_NAMES_3D = ("ux", "uy", "uz", "rx", "ry", "rz")
TRANSLATIONS_3D = DOF_NAMES_3D[:3]
ROTATIONS_3D = DOF_NAMES_3D[3:]
#: element property types an element factor may act on
ELEMENT_TYPES_3D = ("A", "Iy", "Iz", "J", "E", "rho")
PARAMETER_WORDS_3D = {
    "A": "cross-section area A (axial stiffness EA and mass)",
    "Iy": "bending stiffness E Iy (local x-z plane)",
    "Iz": "bending stiffness E Iz (local x-y plane)",
    "J": "torsional stiffness G J",
    "E": "Young's modulus E (axial, bending and torsional stiffness)",
    "rho": "density rho (mass)",
}

#: Admissible element properties (SI units): ``cre_nlp.model.frame.PROPERTY_LIMITS`` with G
#: as E and Iy, Iz, J, Ip as I.
PROPERTY_LIMITS_3D = {
    "E": PROPERTY_LIMITS["E"], "G": PROPERTY_LIMITS["E"], "rho": PROPERTY_LIMITS["rho"],
    "A": PROPERTY_LIMITS["A"], "Iy": PROPERTY_LIMITS["I"], "Iz": PROPERTY_LIMITS["I"],
    "J": PROPERTY_LIMITS["I"], "Ip": PROPERTY_LIMITS["I"],
}
#: tolerance of the default orientation (element parallel to Z) and of a
#: ``vecxz`` parallel to the element axis (|vecxz x x| <= this |vecxz|)
PARALLEL_TOLERANCE = 1e-9
#: element properties in the order of ``Element3D``'s fields
_PROPERTIES = ("E", "G", "A", "Iy", "Iz", "J", "rho")



def property_problem_3d(name: str, value: float) -> str | None:
    """Why ``value`` is not admissible for property ``name`` (E, G, rho, A, Iy, Iz, J, Ip), or None.

    The text continues a sentence that names the item: ``J = 1e-300 m^4 is below ...``."""
    return property_problem(name, value, PROPERTY_LIMITS_3D)


# --------------------------------------------------------------------------
# Element matrices: stacked (n_el, 12, 12), vectorised over elements
# --------------------------------------------------------------------------
# bending blocks on (w1, th1, w2, th2): coefficients and powers of L
_BEND = np.array([[12, 6, -12, 6], [6, 4, -6, 2], [-12, -6, 12, -6], [6, 2, -6, 4]], float)
_CMASS = np.array([[156, 22, 54, -13], [22, 4, 13, -3], [54, 13, 156, -22], [-13, -3, -22, 4]], float)
_POW = np.array([[0, 1, 0, 1], [1, 2, 1, 2], [0, 1, 0, 1], [1, 2, 1, 2]])
_PLANE_XY = np.array([1, 5, 7, 11])  # uy, rz at both ends: bending about local z (Iz)
_PLANE_XZ = np.array([2, 4, 8, 10])  # uz, ry at both ends: bending about local y (Iy)
_FLIP_XZ = np.outer([1, -1, 1, -1], [1, -1, 1, -1])  # ry = -dw/dx: the x-z plane's signs
_AXIAL = np.array([0, 6])
_TORSION = np.array([3, 9])
_ROD = np.array([[1.0, -1.0], [-1.0, 1.0]])
_ROD_MASS = np.array([[2.0, 1.0], [1.0, 2.0]]) / 6


PART_NAMES = ("k_axial", "k_bend_y", "k_bend_z", "k_torsion", "m_A", "m_t")
_STIFFNESS_PARTS = PART_NAMES[:4]


def _block_terms(dofs, coef, scale, L=None):
    """[(i, j, values)] of the block scale * coef (* L^_POW for 4x4 bending blocks) on ``dofs``."""
    out = []
    for a, i in enumerate(dofs):
        for b, j in enumerate(dofs):
            if coef[a, b] != 0:
                v = coef[a, b] * scale
                out.append((int(i), int(j), v if L is None else v * L ** int(_POW[a, b])))
    return out


def local_terms(L, EA, EIy, EIz, GJ, rhoA, rhoIp, mass="lumped", rotary=True):
    """The nonzero entries of the element matrices in local axes, per part.

    All arguments but ``mass`` and ``rotary`` are arrays over the elements.
    Returns {part: [(i, j, values over the elements)]} for the parts
    ``k_axial``, ``k_bend_y`` (Iy, x-z plane), ``k_bend_z`` (Iz, x-y plane),
    ``k_torsion``, ``m_A`` (mass terms proportional to A) and ``m_t``
    (torsional mass, proportional to Ip); ``local_parts`` gives them dense."""
    ral = rhoA * L
    terms = {
        "k_axial": _block_terms(_AXIAL, _ROD, EA / L),
        "k_bend_y": _block_terms(_PLANE_XZ, _BEND * _FLIP_XZ, EIy / L**3, L),
        "k_bend_z": _block_terms(_PLANE_XY, _BEND, EIz / L**3, L),
        "k_torsion": _block_terms(_TORSION, _ROD, GJ / L),
    }
    if mass == "consistent":
        terms["m_A"] = (_block_terms(_AXIAL, _ROD_MASS, ral) + _block_terms(_PLANE_XY, _CMASS, ral / 420, L)
                        + _block_terms(_PLANE_XZ, _CMASS * _FLIP_XZ, ral / 420, L))
        terms["m_t"] = _block_terms(_TORSION, _ROD_MASS, rhoIp * L)
    else:
        terms["m_A"] = [(i, i, ral / 2) for i in (0, 1, 2, 6, 7, 8)]
        terms["m_t"] = []
        if rotary:
            terms["m_A"] += [(i, i, ral * L**2 / 78) for i in (4, 5, 10, 11)]
            terms["m_t"] = [(i, i, rhoIp * L / 2) for i in (3, 9)]
    return terms


def local_parts(L, EA, EIy, EIz, GJ, rhoA, rhoIp, mass="lumped", rotary=True):
    """The element matrices of ``local_terms`` in local axes: {part: (n_el, 12, 12)}."""
    n = len(L)
    out = {}
    for name, terms in local_terms(L, EA, EIy, EIz, GJ, rhoA, rhoIp, mass, rotary).items():
        k = np.zeros((n, 12, 12))
        for i, j, v in terms:
            k[:, i, j] += v
        out[name] = k
    return out


def to_global(R, terms):
    """T^T k T for every element, T = blockdiag(R, R, R, R), from the local entries
    ``terms`` [(i, j, values)] (``local_terms``); ``R`` (n_el, 3, 3) has rows local x,
    y, z (u_local = R u_global).  Returns (n_el, 12, 12).

    Entry (i, j) adds k_ij r_a r_b^T to the 3x3 block of (i, j), r_a the local
    axis of DOF i in global axes: a few dozen products per part, computed with
    the elements on the last (contiguous) axis."""
    n = len(R)
    r = np.ascontiguousarray(R.transpose(1, 2, 0))  # (local axis, global component, element)
    outer = {}
    out = np.zeros((4, 3, 4, 3, n))
    for i, j, v in terms:
        a, b = i % 3, j % 3
        if (a, b) not in outer:
            outer[(a, b)] = r[a][:, None, :] * r[b][None, :, :]
        out[i // 3, :, j // 3, :, :] += v * outer[(a, b)]
    return np.ascontiguousarray(out.reshape(144, n).T).reshape(n, 12, 12)


def local_axes(x, vecxz=None):
    """(n_el, 3, 3) rows local x, y, z from unit element axes ``x`` (n_el, 3) and
    orientation vectors ``vecxz`` (n_el, 3; None or NaN rows: the default, module docstring)."""
    x = np.asarray(x, float)
    v = np.full_like(x, np.nan) if vecxz is None else np.array(vecxz, float)
    dflt = np.isnan(v).any(axis=1)
    along_z = np.abs(x[:, 2]) > 1 - PARALLEL_TOLERANCE
    v[dflt] = np.where(along_z[dflt, None], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0])
    y = np.cross(v, x)
    y /= np.linalg.norm(y, axis=1)[:, None]
    z = np.cross(x, y)
    return np.stack([x, y, z], axis=1)


# --------------------------------------------------------------------------
# The model
# --------------------------------------------------------------------------
@dataclass(frozen=True)
class Element3D:
    """A space-frame element: ``E``, ``G`` (Pa), ``A`` (m^2), ``Iy``, ``Iz``, ``J`` (m^4),
    ``rho`` (kg/m^3); ``vecxz`` the orientation vector (None: the default of the module
    docstring); ``Ip`` the polar moment of the torsional mass (None: Iy + Iz)."""

    id: int
    nodes: tuple
    E: float
    G: float
    A: float
    Iy: float
    Iz: float
    J: float
    rho: float
    vecxz: tuple | None = None
    Ip: float | None = None

    @property
    def polar_moment(self):
        """Ip, or Iy + Iz when ``Ip`` is None."""
        return self.Iy + self.Iz if self.Ip is None else self.Ip


def _stack(elements, name):
    return np.array([getattr(e, name) for e in elements], float)


_NUMBER_TYPES = (int, float, np.float64, np.float32, np.int64, np.int32)


def _all_numbers(values):
    """Every value a finite real number (not a bool): a fast check over large lists."""
    if not {type(v) for v in values} <= set(_NUMBER_TYPES):
        return False
    try:
        return bool(np.all(np.isfinite(np.array(values, float))))
    except OverflowError:  # an int beyond the largest float
        return False


@dataclass(frozen=True)
class Frame3D(FrameBase):
    """A space frame: nodes, elements, supports, point masses, springs and hinges.

    ``nodes`` maps node id -> (x, y, z); ``elements`` is a tuple of
    ``Element3D``; ``supports`` maps node id -> tuple of fixed DOF names;
    ``point_masses`` maps node id -> kg, or -> (m, Ix, Iy, Iz) with rotary
    inertias about the global axes (kg m^2); ``springs`` is a tuple of
    (node, dof, k) to ground on any of the six DOFs (N/m or N m/rad);
    ``hinges`` is a tuple of (node, element, dof, k) with dof in rx, ry, rz
    (global axes): the element's end rotation about that axis at that node is
    its own DOF ``f"{dof}@{element}"``, joined to the node's ``dof`` by a
    rotational spring k (N m/rad) -- a semi-rigid joint.  ``mass`` is
    ``"lumped"`` or ``"consistent"``; ``rotary_inertia`` (lumped mass only)
    adds the rotary and torsional terms of the module docstring.  ``groups``
    and ``bounds``: named groups of elements and per-parameter factor bounds
    (``FrameBase``).
    """

    #: the space frame's DOFs, translations, rotations and element parameter types
    dim = 3
    dof_names = DOF_NAMES_3D
    translations = TRANSLATIONS_3D
    rotations = ROTATIONS_3D
    element_types = ELEMENT_TYPES_3D
    parameter_words = PARAMETER_WORDS_3D
    default_types = ("A", "Iy", "Iz", "J")
    hinge_form = "(node, element, dof, k)"
    rotational_stiffness_words = "element rotational stiffness"

    # ---------------------------------------------------------------- build
    @classmethod
    def beam(cls, length: float, n_elements: int, E: float, G: float, A: float, Iy: float, Iz: float, J: float,
             rho: float, clamp=0, mass: str = "lumped", rotary_inertia: bool = True, Ip: float | None = None,
             name: str = "beam") -> Frame3D:
        """Straight beam along x, nodes 0..n, element k joins nodes k-1 and k; node
        ``clamp`` (None: none) fixed in all six DOFs; default orientation (local y = Y)."""
        nodes = cls._beam_nodes(length, n_elements, 3)
        elements = tuple(Element3D(k, (k - 1, k), E, G, A, Iy, Iz, J, rho, Ip=Ip) for k in range(1, n_elements + 1))
        supports = {} if clamp is None else {clamp: DOF_NAMES_3D}
        return cls(nodes=nodes, elements=elements, supports=supports, mass=mass,
                   rotary_inertia=rotary_inertia, name=name)

    @staticmethod
    def _factored(e, typ, f):
        """``E`` multiplies E and G; ``Iy``, ``Iz`` leave the torsional mass as it was (an
        ``Ip`` of None is fixed at Iy + Iz first)."""
        if typ == "E":
            return dataclasses.replace(e, E=e.E * f, G=e.G * f)
        if typ in ("Iy", "Iz"):
            return dataclasses.replace(e, Ip=e.polar_moment, **{typ: getattr(e, typ) * f})
        return dataclasses.replace(e, **{typ: getattr(e, typ) * f})

    @staticmethod
    def _hinge_tuple(n, e, d, k):
        return (int(n), int(e), str(d), float(k))

    def point_mass(self, nid) -> tuple:
        """(m, Ix, Iy, Iz) of the point mass at node ``nid`` (zeros if none)."""
        v = self.point_masses.get(nid, 0.0)
        if isinstance(v, (tuple, list, np.ndarray)):
            return tuple(float(x) for x in v)
        return (float(v), 0.0, 0.0, 0.0)

    def with_point_masses(self, masses: dict) -> Frame3D:
        """A copy with point masses added: ``{node: m}`` or ``{node: (m, Ix, Iy, Iz)}``."""
        pm = dict(self.point_masses)
        for n, m in masses.items():
            add = m if isinstance(m, (tuple, list, np.ndarray)) else (m, 0.0, 0.0, 0.0)
            if len(add) != 4 or not all(_is_number(v) for v in add):
                raise InputError(f"{self.source}: point mass at node {n}: give m or (m, Ix, Iy, Iz), got {m!r}")
            total = tuple(a + float(b) for a, b in zip(self.point_mass(n), add))
            pm[n] = total[0] if not any(total[1:]) else total
        return dataclasses.replace(self, point_masses=pm)

    # ------------------------------------------------------------- validate
    @staticmethod
    def _is_dof_list(dofs):
        return isinstance(dofs, (tuple, list, set, frozenset))

    @staticmethod
    def _is_node_pair(nodes):
        return isinstance(nodes, (tuple, list)) and len(nodes) == 2

    def _check_coordinates(self):
        src = self.source
        triples = all(isinstance(xyz, (tuple, list, np.ndarray)) and len(xyz) == 3 for xyz in self.nodes.values())
        if not (triples and _all_numbers([v for xyz in self.nodes.values() for v in xyz])):
            for nid, xyz in self.nodes.items():
                if (not isinstance(xyz, (tuple, list, np.ndarray)) or len(xyz) != 3
                        or not all(_is_number(v) and _finite(v) for v in xyz)):
                    raise InputError(f"{src}: node {nid}: coordinates must be three finite numbers, got {xyz!r}")
        X = np.array(list(self.nodes.values()), float).reshape(-1, 3)
        far = np.flatnonzero(np.abs(X) > MAX_COORDINATE)
        if len(far):
            k, axis = divmod(int(far[0]), 3)
            nid = list(self.nodes)[k]
            raise InputError(f"{src}: node {nid}: {'xyz'[axis]} = {X[k, axis]:.6g} m is beyond the admissible "
                             f"+-{MAX_COORDINATE:g} m (SI units: metres)")

    def _check_element_kind(self, e):
        if not isinstance(e, Element3D):
            raise InputError(f"{self.source}: an element must be an Element3D, got {e!r}")

    def _check_element(self, e):
        """The element's orientation vector, if given, three finite numbers."""
        v = e.vecxz
        if v is not None and (not isinstance(v, (tuple, list, np.ndarray)) or len(v) != 3
                              or not all(_is_number(c) and _finite(c) for c in v)):
            raise InputError(f"{self.source}: element {e.id}: orientation vector vecxz must be three finite "
                             f"numbers or None, got {v!r}")

    def _check_all_elements(self):
        _check_properties(self)
        _check_orientations(self)

    @staticmethod
    def _point_mass_problem(m):
        seq = isinstance(m, (tuple, list, np.ndarray))
        vals = m if seq else (m,)
        if (seq and len(vals) != 4) or not all(_is_number(v) and _finite(v) and v >= 0 for v in vals):
            return "must be m or (m, Ix, Iy, Iz), finite and >= 0"
        return None

    def _model_size(self):
        xyz = self._end_coordinates().reshape(-1, 3)
        return float(np.linalg.norm(xyz.max(axis=0) - xyz.min(axis=0)))

    def _stiffness_scales(self, L):
        """Per element (k_t, k_r): the largest translational stiffness max(EA/L, 12 E Iy/L^3,
        12 E Iz/L^3) (N/m) and rotational stiffness max(4 E Iy/L, 4 E Iz/L, G J/L) (N m/rad)."""
        E, G, A, Iy, Iz, J = (_stack(self.elements, nm) for nm in ("E", "G", "A", "Iy", "Iz", "J"))
        Imax = np.maximum(Iy, Iz)
        return np.maximum(E * A / L, 12 * E * Imax / L**3), np.maximum(4 * E * Imax / L, G * J / L)

    def _element_mass(self, L):
        return float(np.sum(_stack(self.elements, "rho") * _stack(self.elements, "A") * L))

    def _translational_masses(self):
        return {nid: self.point_mass(nid)[0] for nid in self.point_masses}

    # ----------------------------------------------------------------- dofs
    def _end_coordinates(self):
        """(n_el, 2, 3) coordinates of the element ends."""
        pos = {nid: k for k, nid in enumerate(self.nodes)}
        X = np.array([self.nodes[nid] for nid in self.nodes], float).reshape(-1, 3)
        conn = np.array([[pos[n] for n in e.nodes] for e in self.elements], dtype=np.int64)
        return X[conn]

    def element_geometry(self) -> tuple:
        """(L, R): lengths (n_el,) and local axes R (n_el, 3, 3), rows local x, y, z."""
        ends = self._end_coordinates()
        d = ends[:, 1] - ends[:, 0]
        L = np.linalg.norm(d, axis=1)
        v = np.array([(np.nan,) * 3 if e.vecxz is None else e.vecxz for e in self.elements], float).reshape(-1, 3)
        return L, local_axes(d / L[:, None], v)

    def element_dofs(self, index: dict) -> np.ndarray:
        """(n_elements, 12) free-DOF indices, -1 where the DOF is fixed."""
        pos = {nid: k for k, nid in enumerate(self.nodes)}
        base = np.array([[index.get((nid, d), -1) for d in DOF_NAMES_3D] for nid in self.nodes],
                        dtype=np.int64).reshape(-1, 6)
        conn = np.array([[pos[n] for n in e.nodes] for e in self.elements], dtype=np.int64)
        out = base[conn].reshape(-1, 12)
        row = {e.id: k for k, e in enumerate(self.elements)}
        for nid, eid, d, _ in self.hinges:
            k = row[eid]
            end = self.elements[k].nodes.index(nid)
            out[k, 6 * end + DOF_NAMES_3D.index(d)] = index.get((nid, f"{d}@{eid}"), -1)
        return out

    # ------------------------------------------------------------ matrices
    def element_parts(self, unit: bool = False) -> dict:
        """Stacked global element matrices, each (n_el, 12, 12), as a dict: ``k_axial``,
        ``k_bend_y``, ``k_bend_z``, ``k_torsion``, ``m_A``, ``m_t`` (``local_terms``).

        ``unit``: the stiffness of the unit-value model of
        ``singular_stiffness_message`` instead (EA/L = 12 EI/L^3 = 1, GJ/L = 4EI/L)."""
        L, R = self.element_geometry()
        els = self.elements
        if unit:
            EA, EIy, GJ = L, L**3 / 12, L**3 / 3
            EIz = EIy
        else:
            E, G, A = _stack(els, "E"), _stack(els, "G"), _stack(els, "A")
            EA, EIy, EIz, GJ = E * A, E * _stack(els, "Iy"), E * _stack(els, "Iz"), G * _stack(els, "J")
        rho = _stack(els, "rho")
        Ip = np.array([e.polar_moment for e in els], float)
        terms = local_terms(L, EA, EIy, EIz, GJ, rho * _stack(els, "A"), rho * Ip, self.mass, self.rotary_inertia)
        return {k: to_global(R, v) for k, v in terms.items()}

    @cached_property
    def _element_diagonals(self):
        """({element id: row}, (n_el, 12) diagonals of the global element stiffness), computed
        once per model (derived data, like the factorizations cached on a ParametricModel)."""
        parts = self.element_parts()
        diag = sum(np.einsum("eii->ei", parts[k]) for k in _STIFFNESS_PARTS)
        return {e.id: k for k, e in enumerate(self.elements)}, diag

    def _stiffness_diagonals(self):
        return self._element_diagonals[1]

    def hinge_stiffness(self, node, element, dof: str) -> float:
        """The element's own diagonal rotational stiffness (N m/rad) about global ``dof``
        (rx, ry, rz) at its end ``node``: the scale of a rigid hinge spring."""
        rows, diag = self._element_diagonals
        if element not in rows:
            raise InputError(f"{self.source}: hinge_stiffness: unknown element {element}")
        e = self.elements[rows[element]]
        if node not in e.nodes:
            raise InputError(f"{self.source}: hinge_stiffness: element {element} does not end at node {node}")
        if dof not in ROTATIONS_3D:
            raise InputError(f"{self.source}: hinge_stiffness: dof {dof!r} is not a rotation; "
                             f"choose from {', '.join(ROTATIONS_3D)}")
        return float(diag[rows[element], 6 * e.nodes.index(node) + DOF_NAMES_3D.index(dof)])

    def _unit_stiffness(self):
        """Element stiffnesses with EA/L = 12 EI/L^3 = 1, G J/L = 4 EI/L (``singular_stiffness_message``)."""
        parts = self.element_parts(unit=True)
        return parts["k_axial"] + parts["k_bend_y"] + parts["k_bend_z"] + parts["k_torsion"]

    def _assembly(self):
        """(K blocks, M blocks, dK per type, dM per type) of the elements (module docstring)."""
        parts = self.element_parts()
        ka, kby, kbz, kt, mA, mt = (parts[k] for k in PART_NAMES)
        k_el = ka + kby + kbz + kt
        m_el = mA + mt
        return (k_el, m_el, {"A": ka, "Iy": kby, "Iz": kbz, "J": kt, "E": k_el, "rho": None},
                {"A": mA, "rho": m_el, "Iy": None, "Iz": None, "J": None, "E": None})

    def _spring_blocks(self, index):
        """[(key, dofs, block)] of the springs to ground (those on one DOF summed) and hinges."""
        blocks = {}
        for nid, d, kval in self.springs:
            i = index.get((nid, d))
            if i is None:
                raise InputError(f"{self.source}: spring at node {nid} {d}: that DOF is fixed by a support")
            key = (SUPPORT_SPRING.tag, nid, d)
            old = blocks[key][1][0, 0] if key in blocks else 0.0
            blocks[key] = (np.array([i]), np.array([[old + float(kval)]]))
        for nid, eid, d, kval in self.hinges:
            a, b = index[(nid, d)], index[(nid, f"{d}@{eid}")]
            blocks[(HINGE_SPRING.tag, nid, eid, d)] = (np.array([a, b]), float(kval) * _ROD)
        return [(key, dofs, blk) for key, (dofs, blk) in blocks.items()]

    def _point_mass_rows(self, index):
        rows, vals = [], []
        for nid in self.point_masses:
            for d, mval in zip(DOF_NAMES_3D, np.repeat(self.point_mass(nid), [3, 1, 1, 1])):
                i = index.get((nid, d))
                if i is not None and mval != 0:
                    rows.append(i)
                    vals.append(mval)
        return rows, vals


def _check_properties(frame):
    """Types and admissible values of the element properties, checked on arrays (fast for
    large models)."""
    src = frame.source
    for name in _PROPERTIES + ("Ip",):
        col = [getattr(e, name) for e in frame.elements]
        given = [v for v in col if v is not None] if name == "Ip" else col
        if not _all_numbers(given):
            for e, v in zip(frame.elements, col):
                if not (v is None and name == "Ip") and not (_is_number(v) and _finite(v)):
                    raise InputError(f"{src}: element {e.id}: {name} must be a finite positive number, "
                                     f"got {v!r}")
        vals = np.array([np.nan if v is None else v for v in col], float)
        bad = np.flatnonzero(vals <= 0)
        if len(bad):
            e = frame.elements[int(bad[0])]
            raise InputError(f"{src}: element {e.id}: {name} must be a finite positive number, got {col[bad[0]]!r}")
        lo, hi, _ = PROPERTY_LIMITS_3D[name]
        bad = np.flatnonzero((vals < lo) | (vals > hi))
        if len(bad):
            k = int(bad[0])
            raise InputError(f"{src}: element {frame.elements[k].id}: {property_problem_3d(name, float(vals[k]))}")


def _check_orientations(frame):
    """No element of zero length, and every given ``vecxz`` off its element's axis."""
    src = frame.source
    ends = frame._end_coordinates()
    d = ends[:, 1] - ends[:, 0]
    L = np.linalg.norm(d, axis=1)
    zero = np.flatnonzero(L <= 0)
    if len(zero):
        e = frame.elements[int(zero[0])]
        raise InputError(f"{src}: element {e.id}: zero length (nodes {e.nodes[0]} and {e.nodes[1]} coincide)")
    given = [k for k, e in enumerate(frame.elements) if e.vecxz is not None]
    if given:
        v = np.array([frame.elements[k].vecxz for k in given], float).reshape(-1, 3)
        nv = np.linalg.norm(v, axis=1)
        para = np.linalg.norm(np.cross(v, d[given] / L[given, None]), axis=1) <= PARALLEL_TOLERANCE * nv
        for j in np.flatnonzero((nv <= 0) | para):
            e = frame.elements[given[j]]
            if nv[j] <= 0:
                raise InputError(f"{src}: element {e.id}: orientation vector vecxz = {tuple(e.vecxz)} is zero")
            x = tuple(float(c) for c in np.round(d[given[j]] / L[given[j]], 6))
            raise InputError(f"{src}: element {e.id}: orientation vector vecxz = {tuple(e.vecxz)} is parallel "
                             f"to the element axis {x}; it must give the local x-z plane")
