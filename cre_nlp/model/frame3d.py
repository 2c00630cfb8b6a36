"""3D space frame finite elements (Euler-Bernoulli beam-column with St-Venant
torsion) and their assembly: the 3D counterpart of ``cre_nlp.model.frame2d.Frame2D``.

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
from dataclasses import dataclass, field
from typing import ClassVar
from functools import cached_property

import numpy as np
import scipy.sparse as sp

from cre_nlp.errors import InputError
from cre_nlp.model.frame2d import (MAX_COORDINATE, MAX_SPRING_RATIO, MIN_MODEL_SIZE, PROPERTY_LIMITS, Frame2D, _finite, _is_number, _weak_pivot, check_lengths_and_spread, check_point_masses, frame_parameters, validate_groups)
from cre_nlp.hypotheses.kinds import EXTENSIONS, HINGE_SPRING, SUPPORT_SPRING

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
#: keys of the extension parameters: ("mass", node), ("spring", node, dof), ("hinge", node, element, dof)
EXTENSION_KINDS_3D = tuple(EXTENSIONS)

#: Admissible element properties (SI units): ``fe.PROPERTY_LIMITS`` with G as E
#: and Iy, Iz, J, Ip as I.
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


def property_problem_3d(name, value):
    """Why ``value`` is not admissible for property ``name`` (E, G, rho, A, Iy, Iz, J, Ip), or None.

    The text continues a sentence that names the item: ``J = 1e-300 m^4 is below ...``."""
    lo, hi, unit = PROPERTY_LIMITS_3D[name]
    if value < lo:
        return f"{name} = {value:.6g} {unit} is below the admissible {lo:g} {unit} (SI units)"
    if value > hi:
        return f"{name} = {value:.6g} {unit} is above the admissible {hi:g} {unit} (SI units)"
    return None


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
class Frame3D:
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
    and ``bounds``: named groups of elements and per-parameter factor bounds,
    as ``Frame2D``'s.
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
    source: str = "model"  # used in error messages (a file name or "model")
    groups: dict = field(default_factory=dict)
    bounds: dict = field(default_factory=dict)

    dim = 3
    dof_names = DOF_NAMES_3D
    translations = TRANSLATIONS_3D
    rotations = ROTATIONS_3D
    element_types = ELEMENT_TYPES_3D
    extension_kinds = EXTENSION_KINDS_3D

    def __post_init__(self):
        self.validate()

    # ---------------------------------------------------------------- build
    @classmethod
    def beam(cls, length, n_elements, E, G, A, Iy, Iz, J, rho, clamp=0, mass="lumped",
             rotary_inertia=True, Ip=None, name="beam"):
        """Straight beam along x, nodes 0..n, element k joins nodes k-1 and k; node
        ``clamp`` (None: none) fixed in all six DOFs; default orientation (local y = Y)."""
        if isinstance(n_elements, (bool, np.bool_)) or not isinstance(n_elements, (int, np.integer)) or n_elements < 1:
            raise InputError(f"beam: n_elements must be an integer >= 1, got {n_elements!r}")
        if not (_is_number(length) and _finite(length) and length > 0):
            raise InputError(f"beam: length must be a finite positive number of metres, got {length!r}")
        nodes = {i: (length * i / n_elements, 0.0, 0.0) for i in range(n_elements + 1)}
        elements = tuple(Element3D(k, (k - 1, k), E, G, A, Iy, Iz, J, rho, Ip=Ip) for k in range(1, n_elements + 1))
        supports = {} if clamp is None else {clamp: DOF_NAMES_3D}
        return cls(nodes=nodes, elements=elements, supports=supports, mass=mass,
                   rotary_inertia=rotary_inertia, name=name)

    def with_factors(self, factors):
        """A copy with element properties multiplied: ``{(8, "Iz"): 2.0}``.

        ``E`` multiplies E and G; ``Iy``, ``Iz`` leave the torsional mass as it
        was (an ``Ip`` of None is fixed at Iy + Iz first)."""
        by_id = {e.id: e for e in self.elements}
        new = dict(by_id)
        for key, f in factors.items():
            if not (_is_number(f) and _finite(f)):
                raise InputError(f"{self.source}: with_factors: the factor of {key!r} must be a finite number, got {f!r}")
            for eid, typ in self._element_keys(key, by_id, "with_factors"):
                e, f = new[eid], float(f)
                if typ == "E":
                    e = dataclasses.replace(e, E=e.E * f, G=e.G * f)
                elif typ in ("Iy", "Iz"):
                    e = dataclasses.replace(e, Ip=e.polar_moment, **{typ: getattr(e, typ) * f})
                else:
                    e = dataclasses.replace(e, **{typ: getattr(e, typ) * f})
                new[eid] = e
        return dataclasses.replace(self, elements=tuple(new[e.id] for e in self.elements))

    _element_keys = Frame2D._element_keys
    parameter_words = PARAMETER_WORDS_3D

    def _check_parameter(self, key, known, where):
        if not isinstance(key, tuple) or len(key) != 2:
            raise InputError(f"{self.source}: {where}: a parameter is an (element id, type) pair, got {key!r}")
        eid, typ = key
        if eid not in known:
            raise InputError(f"{self.source}: {where}: unknown element {eid}")
        if typ not in ELEMENT_TYPES_3D:
            raise InputError(f"{self.source}: unknown parameter type {typ!r} for element {eid}; "
                             f"choose from {', '.join(ELEMENT_TYPES_3D)}")
        return eid, typ

    def point_mass(self, nid):
        """(m, Ix, Iy, Iz) of the point mass at node ``nid`` (zeros if none)."""
        v = self.point_masses.get(nid, 0.0)
        if isinstance(v, (tuple, list, np.ndarray)):
            return tuple(float(x) for x in v)
        return (float(v), 0.0, 0.0, 0.0)

    def with_point_masses(self, masses):
        """A copy with point masses added: ``{node: m}`` or ``{node: (m, Ix, Iy, Iz)}``."""
        pm = dict(self.point_masses)
        for n, m in masses.items():
            add = m if isinstance(m, (tuple, list, np.ndarray)) else (m, 0.0, 0.0, 0.0)
            if len(add) != 4 or not all(_is_number(v) for v in add):
                raise InputError(f"{self.source}: point mass at node {n}: give m or (m, Ix, Iy, Iz), got {m!r}")
            total = tuple(a + float(b) for a, b in zip(self.point_mass(n), add))
            pm[n] = total[0] if not any(total[1:]) else total
        return dataclasses.replace(self, point_masses=pm)

    def with_springs(self, springs):
        return dataclasses.replace(self, springs=tuple(self.springs) + tuple(springs))

    def with_supports(self, supports):
        return dataclasses.replace(self, supports=dict(supports))

    def with_hinges(self, hinges):
        """A copy with flexible joints added: ``[(node, element, dof, k_rot), ...]``."""
        return dataclasses.replace(self, hinges=tuple(self.hinges) + tuple((int(n), int(e), str(d), float(k))
                                                                           for n, e, d, k in hinges))

    def mass_scale(self):
        """Reference mass (kg) of a point-mass parameter: 5 % of the structure's mass."""
        L, _ = self.element_geometry()
        return 0.05 * float(np.sum(_stack(self.elements, "rho") * _stack(self.elements, "A") * L))

    # ------------------------------------------------------------- validate
    def validate(self):
        self._validate_all()
        validate_groups(self)

    def _validate_all(self):
        """Check the model: a problem is an InputError naming the item and the value.

        Beyond types and references, the values must lie in the admissible
        ranges of ``PROPERTY_LIMITS_3D`` and the ``fe.MAX_*`` ratios: they keep
        K and M finite and solvable in double precision."""
        self._validate_kinds()
        self._validate_elements()
        self._validate_attachments()
        self._validate_hinges()
        self._validate_scales()

    def _validate_kinds(self):
        src = self.source
        if not self.elements:
            raise InputError(f"{src}: the model has no elements")
        for nid, dofs in self.supports.items():
            if not isinstance(dofs, (tuple, list, set, frozenset)):
                raise InputError(f"{src}: support at node {nid}: dofs must be a list such as ['ux', 'uy'], got {dofs!r}")
        if self.mass not in ("lumped", "consistent"):
            raise InputError(f"{src}: mass must be 'lumped' or 'consistent', got {self.mass!r}")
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

    def _validate_elements(self):
        src = self.source
        seen = set()
        for e in self.elements:
            if not isinstance(e, Element3D):
                raise InputError(f"{src}: an element must be an Element3D, got {e!r}")
            if e.id in seen:
                raise InputError(f"{src}: duplicate element id {e.id}")
            seen.add(e.id)
            if not isinstance(e.nodes, (tuple, list)) or len(e.nodes) != 2:
                raise InputError(f"{src}: element {e.id}: needs exactly 2 nodes, got {e.nodes!r}")
            for n in e.nodes:
                if n not in self.nodes:
                    raise InputError(f"{src}: element {e.id}: unknown node {n}")
            if e.nodes[0] == e.nodes[1]:
                raise InputError(f"{src}: element {e.id}: both ends are node {e.nodes[0]}")
            if e.vecxz is not None:
                v = e.vecxz
                if (not isinstance(v, (tuple, list, np.ndarray)) or len(v) != 3
                        or not all(_is_number(c) and _finite(c) for c in v)):
                    raise InputError(f"{src}: element {e.id}: orientation vector vecxz must be three finite "
                                     f"numbers or None, got {v!r}")
        # types and admissible values, checked on arrays (fast for large models)
        for name in _PROPERTIES + ("Ip",):
            col = [getattr(e, name) for e in self.elements]
            given = [v for v in col if v is not None] if name == "Ip" else col
            if not _all_numbers(given):
                for e, v in zip(self.elements, col):
                    if not (v is None and name == "Ip") and not (_is_number(v) and _finite(v)):
                        raise InputError(f"{src}: element {e.id}: {name} must be a finite positive number, "
                                         f"got {v!r}")
            vals = np.array([np.nan if v is None else v for v in col], float)
            bad = np.flatnonzero(vals <= 0)
            if len(bad):
                e = self.elements[int(bad[0])]
                raise InputError(f"{src}: element {e.id}: {name} must be a finite positive number, got {col[bad[0]]!r}")
            lo, hi, _ = PROPERTY_LIMITS_3D[name]
            bad = np.flatnonzero((vals < lo) | (vals > hi))
            if len(bad):
                k = int(bad[0])
                raise InputError(f"{src}: element {self.elements[k].id}: {property_problem_3d(name, float(vals[k]))}")
        ends = self._end_coordinates()
        d = ends[:, 1] - ends[:, 0]
        L = np.linalg.norm(d, axis=1)
        zero = np.flatnonzero(L <= 0)
        if len(zero):
            e = self.elements[int(zero[0])]
            raise InputError(f"{src}: element {e.id}: zero length (nodes {e.nodes[0]} and {e.nodes[1]} coincide)")
        given = [k for k, e in enumerate(self.elements) if e.vecxz is not None]
        if given:
            v = np.array([self.elements[k].vecxz for k in given], float).reshape(-1, 3)
            nv = np.linalg.norm(v, axis=1)
            para = np.linalg.norm(np.cross(v, d[given] / L[given, None]), axis=1) <= PARALLEL_TOLERANCE * nv
            for j in np.flatnonzero((nv <= 0) | para):
                e = self.elements[given[j]]
                if nv[j] <= 0:
                    raise InputError(f"{src}: element {e.id}: orientation vector vecxz = {tuple(e.vecxz)} is zero")
                x = tuple(float(c) for c in np.round(d[given[j]] / L[given[j]], 6))
                raise InputError(f"{src}: element {e.id}: orientation vector vecxz = {tuple(e.vecxz)} is parallel "
                                 f"to the element axis {x}; it must give the local x-z plane")

    def _validate_attachments(self):
        src = self.source
        choose = ", ".join(DOF_NAMES_3D)
        for nid, dofs in self.supports.items():
            if nid not in self.nodes:
                raise InputError(f"{src}: support: unknown node {nid}")
            for d in dofs:
                if d not in DOF_NAMES_3D:
                    raise InputError(f"{src}: support at node {nid}: unknown dof {d!r}; choose from {choose}")
        for nid, m in self.point_masses.items():
            if nid not in self.nodes:
                raise InputError(f"{src}: point mass: unknown node {nid}")
            seq = isinstance(m, (tuple, list, np.ndarray))
            vals = m if seq else (m,)
            if (seq and len(vals) != 4) or not all(_is_number(v) and _finite(v) and v >= 0 for v in vals):
                raise InputError(f"{src}: point mass at node {nid}: must be m or (m, Ix, Iy, Iz), finite "
                                 f"and >= 0, got {m!r}")
        for item in self.springs:
            if not isinstance(item, (tuple, list)) or len(item) != 3:
                raise InputError(f"{src}: spring: must be (node, dof, k), got {item!r}")
            nid, d, k = item
            if nid not in self.nodes:
                raise InputError(f"{src}: spring: unknown node {nid}")
            if d not in DOF_NAMES_3D:
                raise InputError(f"{src}: spring at node {nid}: unknown dof {d!r}; choose from {choose}")
            if not (_is_number(k) and _finite(k) and k > 0):
                raise InputError(f"{src}: spring at node {nid} {d}: k must be finite and > 0, got {k!r}")

    def _validate_hinges(self):
        src = self.source
        by_id = {e.id: e for e in self.elements}
        seen = set()
        for item in self.hinges:
            if not isinstance(item, (tuple, list)) or len(item) != 4:
                raise InputError(f"{src}: hinge: must be (node, element, dof, k), got {item!r}")
            nid, eid, d, k = item
            where = f"{src}: hinge at node {nid}, element {eid}"
            if nid not in self.nodes:
                raise InputError(f"{where}: unknown node {nid}")
            if eid not in by_id:
                raise InputError(f"{where}: unknown element {eid}")
            if nid not in by_id[eid].nodes:
                raise InputError(f"{where}: element {eid} does not end at node {nid} (its nodes are {by_id[eid].nodes})")
            if d not in ROTATIONS_3D:
                raise InputError(f"{where}: dof {d!r} is not a rotation; choose from {', '.join(ROTATIONS_3D)}")
            if not (_is_number(k) and _finite(k) and k > 0):
                raise InputError(f"{where} {d}: k_rot must be finite and > 0, got {k!r}")
            if d in self.supports.get(nid, ()):
                raise InputError(f"{where} {d}: the node's rotation {d} is fixed by a support; use a support "
                                 f"spring instead")
            if (nid, eid, d) in seen:
                raise InputError(f"{where} {d}: listed twice")
            seen.add((nid, eid, d))
        by_node = {}
        for e in self.elements:
            for nd in e.nodes:
                by_node.setdefault(nd, []).append(e.id)
        sprung = {(n, d) for n, d, _ in self.springs}
        for nid, d in sorted({(n, d) for n, _, d in seen}, key=repr):
            if all((nid, e, d) in seen for e in by_node.get(nid, [])) and (nid, d) not in sprung:
                raise InputError(f"{src}: hinges at node {nid} {d}: every element there is hinged about {d}, so "
                                 f"the node's rotation {d} has no stiffness; leave one element rigidly connected")

    def _end_coordinates(self):
        """(n_el, 2, 3) coordinates of the element ends."""
        pos = {nid: k for k, nid in enumerate(self.nodes)}
        X = np.array([self.nodes[nid] for nid in self.nodes], float).reshape(-1, 3)
        conn = np.array([[pos[n] for n in e.nodes] for e in self.elements], dtype=np.int64)
        return X[conn]

    def _stiffness_scales(self, L):
        """Per element (k_t, k_r): the largest translational stiffness max(EA/L, 12 E Iy/L^3,
        12 E Iz/L^3) (N/m) and rotational stiffness max(4 E Iy/L, 4 E Iz/L, G J/L) (N m/rad)."""
        E, G, A, Iy, Iz, J = (_stack(self.elements, nm) for nm in ("E", "G", "A", "Iy", "Iz", "J"))
        Imax = np.maximum(Iy, Iz)
        return np.maximum(E * A / L, 12 * E * Imax / L**3), np.maximum(4 * E * Imax / L, G * J / L)

    def _validate_scales(self):
        """The model's size, element lengths and the ratios of stiffnesses and masses."""
        src = self.source
        xyz = self._end_coordinates().reshape(-1, 3)
        size = float(np.linalg.norm(xyz.max(axis=0) - xyz.min(axis=0)))
        if size < MIN_MODEL_SIZE:
            raise InputError(f"{src}: the model's size (the diagonal of the box around its nodes) is {size:.3g} m, "
                             f"below the admissible {MIN_MODEL_SIZE:g} m (SI units: metres)")
        L, _ = self.element_geometry()
        kt, kr = self._stiffness_scales(L)
        check_lengths_and_spread(self, L, size, kt)
        self._validate_springs(float(kt.max()), float(kr.max()))
        total = float(np.sum(_stack(self.elements, "rho") * _stack(self.elements, "A") * L))
        check_point_masses(self, {nid: self.point_mass(nid)[0] for nid in self.point_masses}, total)

    def _validate_springs(self, kt_max, kr_max):
        src = self.source
        items = [(f"spring at node {n} {d}", k, kr_max if d in ROTATIONS_3D else kt_max,
                  "N m/rad" if d in ROTATIONS_3D else "N/m") for n, d, k in self.springs]
        items += [(f"hinge at node {n}, element {e} {d}", k, kr_max, "N m/rad") for n, e, d, k in self.hinges]
        for what, k, ref, unit in items:
            if k > MAX_SPRING_RATIO * ref:
                kind = "element rotational stiffness" if unit == "N m/rad" else "element stiffness"
                raise InputError(f"{src}: {what}: stiffness {k:.3g} {unit} is {k / ref:.3g} x the model's largest "
                                 f"{kind} ({ref:.3g} {unit}); the model cannot be solved in double precision "
                                 f"(at most {MAX_SPRING_RATIO:g} x)")

    # ----------------------------------------------------------------- dofs
    def _dof_map(self, supports):
        labels = []
        hinged = {}
        for nid, eid, d, _ in self.hinges:
            hinged.setdefault(nid, []).append(f"{d}@{eid}")
        for nid in self.nodes:
            fixed = set(supports.get(nid, ()))
            labels.extend((nid, d) for d in DOF_NAMES_3D if d not in fixed)
            labels.extend((nid, h) for h in hinged.get(nid, ()))
        return {lab: i for i, lab in enumerate(labels)}, labels

    def dof_map(self):
        """(free_index, labels): free_index[(node, dof)] -> row in K; labels list.

        A hinge (node, element, dof, k) adds the DOF ``(node, f"{dof}@{element}")``
        right after the node's own DOFs."""
        return self._dof_map(self.supports)

    def element_geometry(self):
        """(L, R): lengths (n_el,) and local axes R (n_el, 3, 3), rows local x, y, z."""
        ends = self._end_coordinates()
        d = ends[:, 1] - ends[:, 0]
        L = np.linalg.norm(d, axis=1)
        v = np.array([(np.nan,) * 3 if e.vecxz is None else e.vecxz for e in self.elements], float).reshape(-1, 3)
        return L, local_axes(d / L[:, None], v)

    def element_dofs(self, index):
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
    def element_parts(self, unit=False):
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

    def diagonal_stiffness(self):
        """{(node, dof): diagonal stiffness} from the elements alone, supports released
        (hinge DOFs ``f"{dof}@{element}"`` included; springs and hinge springs left out)."""
        index, labels = self._dof_map({})
        _, diag = self._element_diagonals
        d = np.zeros(len(labels))
        np.add.at(d, self.element_dofs(index).reshape(-1), diag.reshape(-1))
        return {lab: float(d[i]) for lab, i in index.items()}

    @cached_property
    def _element_diagonals(self):
        """({element id: row}, (n_el, 12) diagonals of the global element stiffness), computed
        once per model (derived data, like the factorizations cached on a ParametricModel)."""
        parts = self.element_parts()
        diag = sum(np.einsum("eii->ei", parts[k]) for k in ("k_axial", "k_bend_y", "k_bend_z", "k_torsion"))
        return {e.id: k for k, e in enumerate(self.elements)}, diag

    def hinge_stiffness(self, node, element, dof):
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

    def singular_stiffness_message(self):
        """Why this model's K failed its pivot check, in one line.

        A mechanism moves without strain whatever the stiffness values: the
        same connectivity, supports, springs and hinges with every element's
        EA/L = 12 EI/L^3 = 1, G J/L = 4 EI/L and every spring at its DOF's
        diagonal entry is singular too.  Otherwise the values are out of range
        for double precision, and the message names the extreme ones."""
        from cre_nlp.model.parametric import coo_from_blocks

        src = self.source
        index, labels = self.dof_map()
        parts = self.element_parts(unit=True)
        blocks = parts["k_axial"] + parts["k_bend_y"] + parts["k_bend_z"] + parts["k_torsion"]
        n = len(labels)
        K = coo_from_blocks(self.element_dofs(index), blocks, n).tolil()
        diag = K.diagonal()
        for nid, d, _ in self.springs:
            i = index.get((nid, d))
            if i is not None:
                K[i, i] += diag[i] if diag[i] > 0 else 1.0
        for nid, eid, d, _ in self.hinges:
            a, b = index.get((nid, d)), index[(nid, f"{d}@{eid}")]
            k = max(diag[b], 1e-300)
            K[b, b] += k
            if a is not None:
                K[a, a] += k
                K[a, b] -= k
                K[b, a] -= k
        if _weak_pivot(K.tocsc()) is not None:
            return (f"{src}: the stiffness matrix is singular: the structure is a mechanism "
                    f"(add supports or check connectivity)")
        L, _ = self.element_geometry()
        kt, kr = self._stiffness_scales(L)
        lo, hi = int(np.argmin(kt)), int(np.argmax(kt))
        what = []
        if kt[hi] > 1e3 * kt[lo]:
            what.append(f"element stiffnesses max(EA/L, 12EI/L^3) span {kt[lo]:.3g} N/m (element "
                        f"{self.elements[lo].id}) to {kt[hi]:.3g} N/m (element {self.elements[hi].id})")
        soft = [(k / (kr.max() if d in ROTATIONS_3D else kt[hi]),
                 f"spring at node {nd} {d} ({k:.3g} {'N m/rad' if d in ROTATIONS_3D else 'N/m'})")
                for nd, d, k in self.springs]
        soft += [(k / kr.max(), f"hinge at node {nd}, element {e} {d} ({k:.3g} N m/rad)")
                 for nd, e, d, k in self.hinges]
        if soft and min(soft)[0] < 1e-6:
            ratio, name = min(soft)
            what.append(f"the {name} is {ratio:.3g} x the largest element stiffness of its kind")
        if not what:
            what.append("a part of the structure is held by stiffnesses far below those of the rest")
        return (f"{src}: the stiffness matrix is singular in double precision, although the structure is not a "
                f"mechanism: the stiffness values are out of range ({'; '.join(what)}); bring them closer together")

    # ----------------------------------------------------------- parametric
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

    def parametric(self, parameters=None):
        """The affine parametric model K(p) = K0 + sum p_j dK_j, M(p) likewise.

        ``parameters``: iterable of (element_id, type) with type in A, Iy, Iz,
        J, E, rho (module docstring), or extension keys ``("mass", node)``,
        ``("spring", node, dof)``, ``("hinge", node, element, dof)`` of springs
        and hinges the model has; default every element's A, Iy, Iz and J.
        """
        from cre_nlp.model.parametric import ParametricModel, ZoneSet, coo_from_blocks

        index, labels = self.dof_map()
        if not labels:
            raise InputError(f"{self.source}: every DOF is fixed: nothing can vibrate")
        n = len(labels)
        edofs = self.element_dofs(index)
        parts = self.element_parts()
        ka, kby, kbz, kt, mA, mt = (parts[k] for k in ("k_axial", "k_bend_y", "k_bend_z", "k_torsion", "m_A", "m_t"))
        k_el = ka + kby + kbz + kt
        m_el = mA + mt
        K = coo_from_blocks(edofs, k_el, n)
        M = coo_from_blocks(edofs, m_el, n)
        spring_blocks = self._spring_blocks(index)
        springs = None
        if spring_blocks:  # all spring blocks in one sparse sum
            r = np.concatenate([np.repeat(dofs, len(dofs)) for _, dofs, _ in spring_blocks])
            c = np.concatenate([np.tile(dofs, len(dofs)) for _, dofs, _ in spring_blocks])
            v = np.concatenate([blk.reshape(-1) for _, _, blk in spring_blocks])
            springs = sp.csc_matrix((v, (r, c)), shape=(n, n))
            K = (K + springs).tocsc()
        rows, vals = [], []
        for nid in self.point_masses:
            for d, mval in zip(DOF_NAMES_3D, np.repeat(self.point_mass(nid), [3, 1, 1, 1])):
                i = index.get((nid, d))
                if i is not None and mval != 0:
                    rows.append(i)
                    vals.append(mval)
        if rows:
            M = M + sp.csc_matrix((vals, (rows, rows)), shape=(n, n))
        if not (np.all(np.isfinite(K.data)) and np.all(np.isfinite(M.data))):
            raise InputError(f"{self.source}: the assembled K or M is not finite (overflow: check units and coordinates)")

        if parameters is None:
            parameters = [(e.id, t) for e in self.elements for t in ("A", "Iy", "Iz", "J")]
        springs_by_key = {key: (dofs, blk) for key, dofs, blk in spring_blocks}
        params = frame_parameters(self, parameters, index, edofs, springs_by_key, n,
                                  dk={"A": ka, "Iy": kby, "Iz": kbz, "J": kt, "E": k_el, "rho": None},
                                  dm={"A": mA, "rho": m_el, "Iy": None, "Iz": None, "J": None, "E": None})
        zones = ZoneSet.from_blocks([e.id for e in self.elements], edofs, k_el, n)
        if springs is not None:
            zones = zones.with_extra("springs", springs)
        pos = {nid: k for k, nid in enumerate(self.nodes)}
        X = np.array(list(self.nodes.values()), float).reshape(-1, 3)
        coords = X[np.array([pos[nid] for nid, _ in labels], dtype=np.int64)]
        return ParametricModel(K0=K.tocsc(), M0=M.tocsc(), parameters=tuple(params), zones=zones,
                               dof_labels=tuple(labels), name=self.name, source=self.source,
                               dof_coords=coords, frame=self, groups=dict(self.groups))
