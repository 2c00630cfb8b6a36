"""One base for plane and space frames: fields, ``with_*`` edits, validation, DOF map, assembly.

``FrameBase`` holds what a plane frame (``cre_nlp.model.frame2d.Frame2D``) and a
space frame (``cre_nlp.model.frame3d.Frame3D``) share: the fields (nodes,
elements, supports, point masses, springs to ground, hinges, mass choice,
groups, per-parameter bounds), the edits that return a new model, the checks
of ``validate``, the map from (node, dof) to the rows of K, and the assembly of
the affine parametric model K(p), M(p) (``parametric``) with its element, group
and extension parameters.  A subclass gives its DOF names and parameter types
(class tables) and its element matrices and geometry (the hooks named in
``FrameBase``'s docstring).

A hinge is ``(node, element, k)`` in a plane frame (a rotation ``rz``) and
``(node, element, dof, k)`` in a space frame; ``FrameBase._hinge_items`` reads
either as ``(node, element, dof, k)``.

Units are SI throughout: m, m^2, m^4, Pa, kg/m^3, kg, N/m, N m/rad.  Both
frames satisfy the Model protocol (``cre_nlp.model.protocol``).
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np
import scipy.sparse as sp

from cre_nlp.errors import InputError
from cre_nlp.hypotheses.kinds import EXTENSIONS, GROUP_TAG
from cre_nlp.model.frame_parameters import frame_parameters
from cre_nlp.model.linalg import symmetric_lu

#: keys of model-extension parameters: ("mass", node), ("spring", node, dof), ("hinge", node,
#: element) in a plane frame, ("hinge", node, element, dof) in a space frame
EXTENSION_KINDS = tuple(EXTENSIONS)

#: Admissible values of a frame model (SI units), checked by ``validate`` (so by
#: every constructor) and, naming the material or section, when a model file is
#: read (``cre_nlp.io.models``).  Each property is finite and within:
#:
#: * E 1e-3 ... 1e13 Pa, rho 1e-3 ... 1e5 kg/m^3, A 1e-14 ... 1e4 m^2,
#:   I 1e-30 ... 1e6 m^4: wide around physical values (gels to diamond at
#:   1.2e12 Pa, aerogels to osmium at 22,590 kg/m^3, a 100 nm wire to a dam),
#:   with 1 inside every range so that a nondimensional model is accepted
#:   (a space frame's G as E, its Iy, Iz, J and Ip as I);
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
MAX_COORDINATE = 1e6  # m, |x|, |y| and |z|
MIN_MODEL_SIZE = 1e-6  # m, diagonal of the nodes' bounding box
MIN_LENGTH_FRACTION = 1e-6  # shortest element / model size
#: largest / smallest element stiffness k_e = max(EA/L, 12 EI/L^3) (N/m)
MAX_STIFFNESS_SPREAD = 1e10
#: a spring to ground or a hinge / the largest element stiffness of its kind:
#: N/m (translations) against k_e, N m/rad (rotations, hinges) against the rotational one
MAX_SPRING_RATIO = 1e10
#: a point mass / the mass of all elements
MAX_MASS_RATIO = 1e10
#: a pivot of K below this fraction of its diagonal entry counts as zero
PIVOT_TOLERANCE = 1e-12


def property_problem(name: str, value: float, limits: dict = PROPERTY_LIMITS) -> str | None:
    """Why ``value`` is not admissible for property ``name`` of ``limits`` (default the plane
    frame's E, rho, A, I), or None.

    The text continues a sentence that names the item: ``E = 1e-300 Pa is below ...``."""
    lo, hi, unit = limits[name]
    if value < lo:
        return f"{name} = {value:.6g} {unit} is below the admissible {lo:g} {unit} (SI units)"
    if value > hi:
        return f"{name} = {value:.6g} {unit} is above the admissible {hi:g} {unit} (SI units)"
    return None


def _is_number(v):
    """A real number, not a bool (``True`` is an int in Python)."""
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, (bool, np.bool_))


def _finite(v):
    """``v`` converts to a finite float (a huge int overflows: not finite)."""
    try:
        return math.isfinite(float(v))
    except (OverflowError, TypeError, ValueError):
        return False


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


def _spring_sum(blocks, n):
    """The (n, n) sparse sum of spring blocks ``[(key, dofs, block)]`` (one call: adding them
    one by one grows with their number squared)."""
    r = np.concatenate([np.repeat(dofs, len(dofs)) for _, dofs, _ in blocks])
    c = np.concatenate([np.tile(dofs, len(dofs)) for _, dofs, _ in blocks])
    v = np.concatenate([blk.reshape(-1) for _, _, blk in blocks])
    return sp.csc_matrix((v, (r, c)), shape=(n, n))


# --------------------------------------------------------------------------
# The base
# --------------------------------------------------------------------------
@dataclass(frozen=True)
class FrameBase:
    """A frame: nodes, elements, supports, point masses, springs and hinges.

    ``nodes`` maps node id -> coordinates; ``supports`` maps node id -> tuple
    of fixed DOF names; ``point_masses`` maps node id -> kg (a space frame's
    may carry rotary inertias); ``springs`` is a tuple of (node, dof, k) to
    ground; ``hinges`` are flexible joints (module docstring): the element's
    end rotation at that node is its own DOF ``f"{dof}@{element}"``, joined to
    the node's by a rotational spring k (N m/rad).  ``mass`` is ``"lumped"`` or
    ``"consistent"``; ``rotary_inertia`` selects the rotary terms of lumped
    mass.  ``groups`` maps a group name to a tuple of element ids: the
    parameter ``("group", name, type)`` is one factor on that property of all
    of them (deck, piers, ...).  ``bounds`` maps parameter keys to their own
    factor bounds ``(low, high)``, 0 <= low < 1 < high (default: the strategy's).

    A subclass sets the class tables (``dim``, ``dof_names``, ``translations``,
    ``rotations``, ``element_types``, ``parameter_words``, ``default_types``,
    ``hinge_form``, ``rotational_stiffness_words``) and the hooks:
    ``element_geometry`` (lengths first), ``element_dofs``, ``_check_values``,
    ``_is_dof_list``, ``_check_coordinates``, ``_check_element_kind``, ``_is_node_pair``,
    ``_check_element``, ``_check_all_elements``, ``_factored``, ``_hinge_tuple``, ``_model_size``,
    ``_stiffness_scales``, ``_element_mass``, ``_translational_masses``,
    ``_point_mass_problem``, ``_stiffness_diagonals``, ``_unit_stiffness``,
    ``_assembly``, ``_spring_blocks``, ``_point_mass_rows``.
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

    extension_kinds: ClassVar[tuple] = EXTENSION_KINDS

    def __post_init__(self):
        self.validate()

    # ---------------------------------------------------------------- build
    @staticmethod
    def _beam_nodes(length, n_elements, dim):
        """Nodes 0..n of a straight beam along x, after checking ``length`` and ``n_elements``."""
        if isinstance(n_elements, (bool, np.bool_)) or not isinstance(n_elements, (int, np.integer)) or n_elements < 1:
            raise InputError(f"beam: n_elements must be an integer >= 1, got {n_elements!r}")
        if not (_is_number(length) and _finite(length) and length > 0):
            raise InputError(f"beam: length must be a finite positive number of metres, got {length!r}")
        return {i: (length * i / n_elements,) + (0.0,) * (dim - 1) for i in range(n_elements + 1)}

    def with_factors(self, factors: dict) -> FrameBase:
        """A copy with element properties multiplied: ``{(8, "I"): 2.0}``; a group's key
        ``("group", name, type)`` multiplies that property of each of its elements."""
        by_id = {e.id: e for e in self.elements}
        new = dict(by_id)
        for key, f in factors.items():
            if not (_is_number(f) and _finite(f)):
                raise InputError(f"{self.source}: with_factors: the factor of {key!r} must be a finite number, got {f!r}")
            for eid, typ in self._element_keys(key, by_id, "with_factors"):
                new[eid] = self._factored(new[eid], typ, float(f))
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
        """``key`` as an (element id, type) pair of a ``known`` element: one-line errors."""
        if not isinstance(key, tuple) or len(key) != 2:
            raise InputError(f"{self.source}: {where}: a parameter is an (element id, type) pair, got {key!r}")
        eid, typ = key
        if eid not in known:
            raise InputError(f"{self.source}: {where}: unknown element {eid}")
        if typ not in self.element_types:
            raise InputError(f"{self.source}: unknown parameter type {typ!r} for element {eid}; "
                             f"choose from {', '.join(self.element_types)}")
        return eid, typ

    def with_springs(self, springs) -> FrameBase:
        """A copy with springs to ground added: ``[(node, dof, k), ...]``."""
        return dataclasses.replace(self, springs=tuple(self.springs) + tuple(springs))

    def with_supports(self, supports: dict) -> FrameBase:
        """A copy with these supports (``{node: fixed dofs}``) in place of the model's."""
        return dataclasses.replace(self, supports=dict(supports))

    def with_hinges(self, hinges) -> FrameBase:
        """A copy with flexible joints added, each in the form ``hinge_form``."""
        return dataclasses.replace(self, hinges=tuple(self.hinges) + tuple(self._hinge_tuple(*h) for h in hinges))

    def _hinge_items(self):
        """The hinges as (node, element, dof, k), whatever the dimension."""
        if len(self.rotations) > 1:
            return self.hinges
        return [(n, e, self.rotations[0], k) for n, e, k in self.hinges]

    def _about(self, dof):
        """The axis of a hinge in messages: " ry" in a space frame, nothing in a plane one."""
        return f" {dof}" if len(self.rotations) > 1 else ""

    def mass_scale(self) -> float:
        """Reference mass (kg) of a point-mass parameter: 5 % of the structure's mass."""
        return 0.05 * self._element_mass(self.element_geometry()[0])

    # ------------------------------------------------------------- validate
    def validate(self) -> None:
        """Check the model: a problem is an InputError naming the item and the value.

        Beyond types and references, the values must lie in the admissible
        ranges of ``PROPERTY_LIMITS`` and the ``MAX_*`` ratios (module
        docstring of the constants): they keep K and M finite and solvable in
        double precision."""
        _check_kinds(self)
        _check_elements(self)
        _check_attachments(self)
        _check_hinges(self)
        self._validate_scales()
        validate_groups(self)

    def _check_values(self):
        """Kinds of values the frame checks before its supports (none here)."""

    def _check_element_kind(self, e):
        """The element's class, where the frame requires one (none here)."""

    def _check_all_elements(self):
        """Checks over all elements at once (none here)."""

    def _validate_scales(self):
        """The model's size, element lengths and the ratios of stiffnesses and masses."""
        size = self._model_size()
        if size < MIN_MODEL_SIZE:
            raise InputError(f"{self.source}: the model's size (the diagonal of the box around its nodes) is "
                             f"{size:.3g} m, below the admissible {MIN_MODEL_SIZE:g} m (SI units: metres)")
        L = self.element_geometry()[0]
        kt, kr = self._stiffness_scales(L)
        check_lengths_and_spread(self, L, size, kt)
        _check_springs(self, float(kt.max()), float(kr.max()))
        check_point_masses(self, self._translational_masses(), self._element_mass(L))

    # ----------------------------------------------------------------- dofs
    def _dof_map(self, supports):
        labels = []
        hinged = {}
        for nid, eid, d, _ in self._hinge_items():
            hinged.setdefault(nid, []).append(f"{d}@{eid}")
        for nid in self.nodes:
            fixed = set(supports.get(nid, ()))
            labels.extend((nid, d) for d in self.dof_names if d not in fixed)
            labels.extend((nid, h) for h in hinged.get(nid, ()))
        return {lab: i for i, lab in enumerate(labels)}, labels

    def dof_map(self) -> tuple[dict, list]:
        """(free_index, labels): free_index[(node, dof)] -> row in K; labels list.

        A hinge at (node, element) about ``dof`` adds the DOF ``(node, f"{dof}@{element}")``
        right after the node's own DOFs."""
        return self._dof_map(self.supports)

    def diagonal_stiffness(self) -> dict:
        """{(node, dof): diagonal stiffness} from the elements alone, supports released (hinge
        DOFs ``f"{dof}@{element}"`` included; springs and hinge springs left out): what a rigid
        support spring is scaled by."""
        index, labels = self._dof_map({})
        d = np.zeros(len(labels))
        np.add.at(d, self.element_dofs(index).reshape(-1), self._stiffness_diagonals().reshape(-1))
        return {lab: float(d[i]) for lab, i in index.items()}

    def _dof_coordinates(self, labels):
        """(n_dofs, dim) coordinates of the node of every DOF label."""
        pos = {nid: k for k, nid in enumerate(self.nodes)}
        X = np.array(list(self.nodes.values()), float).reshape(-1, self.dim)
        return X[np.array([pos[nid] for nid, _ in labels], dtype=np.int64)]

    # ------------------------------------------------------------ matrices
    def singular_stiffness_message(self) -> str:
        """Why this model's K failed its pivot check, in one line.

        A mechanism moves without strain whatever the stiffness values: the
        same connectivity, supports, springs and hinges with unit element
        stiffnesses (``_unit_stiffness``) and every spring at its DOF's
        diagonal entry is singular too.  Otherwise the values are out of range
        for double precision, and the message names the extreme ones."""
        from cre_nlp.model.parametric import coo_from_blocks

        src = self.source
        index, labels = self.dof_map()
        K = coo_from_blocks(self.element_dofs(index), self._unit_stiffness(), len(labels)).tolil()
        diag = K.diagonal()
        for nid, d, _ in self.springs:
            i = index.get((nid, d))
            if i is not None:
                K[i, i] += diag[i] if diag[i] > 0 else 1.0
        for nid, eid, d, _ in self._hinge_items():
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
        return f"{src}: {self._out_of_range()}"

    def _out_of_range(self):
        """The stiffness values of a non-mechanism whose K is singular in double precision."""
        kt, kr = self._stiffness_scales(self.element_geometry()[0])
        lo, hi = int(np.argmin(kt)), int(np.argmax(kt))
        what = []
        if kt[hi] > 1e3 * kt[lo]:
            what.append(f"element stiffnesses max(EA/L, 12EI/L^3) span {kt[lo]:.3g} N/m (element "
                        f"{self.elements[lo].id}) to {kt[hi]:.3g} N/m (element {self.elements[hi].id})")
        rot = self.rotations
        soft = [(k / (kr.max() if d in rot else kt[hi]), (f"spring at node {nd} {d} ({k:.3g} "
                                                           f"{'N m/rad' if d in rot else 'N/m'})"))
                for nd, d, k in self.springs]
        soft += [(k / kr.max(), f"hinge at node {nd}, element {e}{self._about(d)} ({k:.3g} N m/rad)")
                 for nd, e, d, k in self._hinge_items()]
        if soft and min(soft)[0] < 1e-6:
            ratio, name = min(soft)
            what.append(f"the {name} is {ratio:.3g} x the largest element stiffness of its kind")
        if not what:
            what.append("a part of the structure is held by stiffnesses far below those of the rest")
        return (f"the stiffness matrix is singular in double precision, although the structure is not a "
                f"mechanism: the stiffness values are out of range ({'; '.join(what)}); bring them closer together")

    def parametric(self, parameters=None):
        """The affine parametric model K(p) = K0 + sum p_j dK_j, M(p) likewise (the Model protocol).

        ``parameters``: iterable of element keys ``(element_id, type)`` with a
        type of ``element_types``, group keys ``("group", name, type)`` or
        extension keys ``("mass", node)``, ``("spring", node, dof)``,
        ``("hinge", node, element[, dof])`` of springs and hinges the model
        has; default every element's ``default_types`` (the paper's I and A in
        a plane frame).
        """
        from cre_nlp.model.parametric import ParametricModel, ZoneSet, coo_from_blocks

        index, labels = self.dof_map()
        if not labels:
            raise InputError(f"{self.source}: every DOF is fixed: nothing can vibrate")
        n = len(labels)
        edofs = self.element_dofs(index)
        k_el, m_el, dk, dm = self._assembly()
        K = coo_from_blocks(edofs, k_el, n)
        M = coo_from_blocks(edofs, m_el, n)
        spring_blocks = self._spring_blocks(index)
        springs = _spring_sum(spring_blocks, n) if spring_blocks else None
        if springs is not None:
            K = (K + springs).tocsc()
        rows, vals = self._point_mass_rows(index)
        if rows:
            M = M + sp.csc_matrix((vals, (rows, rows)), shape=(n, n))
        if not (np.all(np.isfinite(K.data)) and np.all(np.isfinite(M.data))):
            raise InputError(f"{self.source}: the assembled K or M is not finite (overflow: check units and coordinates)")
        if parameters is None:
            parameters = [(e.id, t) for e in self.elements for t in self.default_types]
        springs_by_key = {key: (dofs, blk) for key, dofs, blk in spring_blocks}
        params = frame_parameters(self, parameters, index, edofs, springs_by_key, n, dk=dk, dm=dm)
        zones = ZoneSet.from_blocks([e.id for e in self.elements], edofs, k_el, n)
        if springs is not None:
            zones = zones.with_extra("springs", springs)
        return ParametricModel(K0=K.tocsc(), M0=M.tocsc(), parameters=tuple(params), zones=zones,
                               dof_labels=tuple(labels), name=self.name, source=self.source,
                               dof_coords=self._dof_coordinates(labels), frame=self, groups=dict(self.groups))


# --------------------------------------------------------------------------
# Checks shared by the dimensions
# --------------------------------------------------------------------------
def _check_kinds(frame):
    """Elements present, values of the right kinds, supports as lists, a known mass choice, then
    the frame's own coordinate checks."""
    src = frame.source
    if not frame.elements:
        raise InputError(f"{src}: the model has no elements")
    frame._check_values()
    for nid, dofs in frame.supports.items():
        if not frame._is_dof_list(dofs):
            raise InputError(f"{src}: support at node {nid}: dofs must be a list such as ['ux', 'uy'], got {dofs!r}")
    if frame.mass not in ("lumped", "consistent"):
        raise InputError(f"{src}: mass must be 'lumped' or 'consistent', got {frame.mass!r}")
    frame._check_coordinates()


def _check_elements(frame):
    """Unique element ids, two known and distinct nodes per element, then the frame's own checks
    of an element (``_check_element``) and of all of them (``_check_all_elements``)."""
    src = frame.source
    seen = set()
    for e in frame.elements:
        frame._check_element_kind(e)
        if e.id in seen:
            raise InputError(f"{src}: duplicate element id {e.id}")
        seen.add(e.id)
        if not frame._is_node_pair(e.nodes):
            raise InputError(f"{src}: element {e.id}: needs exactly 2 nodes, got {e.nodes!r}")
        for n in e.nodes:
            if n not in frame.nodes:
                raise InputError(f"{src}: element {e.id}: unknown node {n}")
        if e.nodes[0] == e.nodes[1]:
            raise InputError(f"{src}: element {e.id}: both ends are node {e.nodes[0]}")
        frame._check_element(e)
    frame._check_all_elements()


def _check_attachments(frame):
    """Supports, point masses and springs on known nodes and DOFs, with admissible values."""
    src = frame.source
    choose = ", ".join(frame.dof_names)
    for nid, dofs in frame.supports.items():
        if nid not in frame.nodes:
            raise InputError(f"{src}: support: unknown node {nid}")
        for d in dofs:
            if d not in frame.dof_names:
                raise InputError(f"{src}: support at node {nid}: unknown dof {d!r}; choose from {choose}")
    for nid, m in frame.point_masses.items():
        if nid not in frame.nodes:
            raise InputError(f"{src}: point mass: unknown node {nid}")
        problem = frame._point_mass_problem(m)
        if problem:
            raise InputError(f"{src}: point mass at node {nid}: {problem}, got {m!r}")
    for item in frame.springs:
        if not isinstance(item, (tuple, list)) or len(item) != 3:
            raise InputError(f"{src}: spring: must be (node, dof, k), got {item!r}")
        nid, d, k = item
        if nid not in frame.nodes:
            raise InputError(f"{src}: spring: unknown node {nid}")
        if d not in frame.dof_names:
            raise InputError(f"{src}: spring at node {nid}: unknown dof {d!r}; choose from {choose}")
        if not (_is_number(k) and _finite(k) and k > 0):
            raise InputError(f"{src}: spring at node {nid} {d}: k must be finite and > 0, got {k!r}")


def _check_hinges(frame):
    """Each hinge on a known element end, about a rotation, stiff, not on a supported rotation
    and listed once; and no node whose elements are all hinged about one axis without a spring."""
    src = frame.source
    by_id = {e.id: e for e in frame.elements}
    seen = set()
    size = len(frame.hinge_form.split(","))
    for item in frame.hinges:
        if not isinstance(item, (tuple, list)) or len(item) != size:
            raise InputError(f"{src}: hinge: must be {frame.hinge_form}, got {item!r}")
    for nid, eid, d, k in frame._hinge_items():
        where = f"{src}: hinge at node {nid}, element {eid}"
        about = frame._about(d)
        if nid not in frame.nodes:
            raise InputError(f"{where}: unknown node {nid}")
        if eid not in by_id:
            raise InputError(f"{where}: unknown element {eid}")
        if nid not in by_id[eid].nodes:
            raise InputError(f"{where}: element {eid} does not end at node {nid} (its nodes are {by_id[eid].nodes})")
        if d not in frame.rotations:
            raise InputError(f"{where}: dof {d!r} is not a rotation; choose from {', '.join(frame.rotations)}")
        if not (_is_number(k) and _finite(k) and k > 0):
            raise InputError(f"{where}{about}: k_rot must be finite and > 0, got {k!r}")
        if d in frame.supports.get(nid, ()):
            raise InputError(f"{where}{about}: the node's rotation{about} is fixed by a support; use a support "
                             f"spring instead")
        if (nid, eid, d) in seen:
            raise InputError(f"{where}{about}: listed twice")
        seen.add((nid, eid, d))
    by_node = {}
    for e in frame.elements:
        for nd in e.nodes:
            by_node.setdefault(nd, []).append(e.id)
    sprung = {(n, d) for n, d, _ in frame.springs}
    for nid, d in sorted({(n, d) for n, _, d in seen}, key=repr):
        if all((nid, e, d) in seen for e in by_node.get(nid, [])) and (nid, d) not in sprung:
            about = frame._about(d)
            raise InputError(f"{src}: hinges at node {nid}{about}: every element there is hinged"
                             f"{' about' + about if about else ''}, so the node's rotation{about} has no "
                             f"stiffness; leave one element rigidly connected")


def _check_springs(frame, kt_max, kr_max):
    """Springs and hinges at most ``MAX_SPRING_RATIO`` x the largest element stiffness of their
    kind (``kt_max`` N/m, ``kr_max`` N m/rad)."""
    rot = frame.rotations
    items = [(f"spring at node {n} {d}", k, kr_max if d in rot else kt_max, "N m/rad" if d in rot else "N/m")
             for n, d, k in frame.springs]
    items += [(f"hinge at node {n}, element {e}{frame._about(d)}", k, kr_max, "N m/rad")
              for n, e, d, k in frame._hinge_items()]
    for what, k, ref, unit in items:
        if k > MAX_SPRING_RATIO * ref:
            kind = frame.rotational_stiffness_words if unit == "N m/rad" else "element stiffness"
            raise InputError(f"{frame.source}: {what}: stiffness {k:.3g} {unit} is {k / ref:.3g} x the model's "
                             f"largest {kind} ({ref:.3g} {unit}); the model cannot be solved in double "
                             f"precision (at most {MAX_SPRING_RATIO:g} x)")


def check_lengths_and_spread(frame: FrameBase, L: np.ndarray, size: float, kt: np.ndarray) -> None:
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


def check_point_masses(frame: FrameBase, masses: dict, total: float) -> None:
    """Every point mass (``masses``: node -> kg) at most ``MAX_MASS_RATIO`` x the elements'
    mass ``total``: one-line errors naming the node."""
    for nid, m in masses.items():
        if m > MAX_MASS_RATIO * total:
            raise InputError(f"{frame.source}: point mass at node {nid}: {m:.3g} kg is {m / total:.3g} x the mass "
                             f"of the model's elements ({total:.3g} kg); at most {MAX_MASS_RATIO:g} x can be "
                             f"solved in double precision")


def validate_groups(frame: FrameBase) -> None:
    """The groups and per-parameter bounds of a frame (``Frame2D``, ``Frame3D``): one-line errors."""
    src = frame.source
    ids = {e.id for e in frame.elements}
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
    for key, b in frame.bounds.items():
        ok = (isinstance(b, (tuple, list)) and len(b) == 2 and all(_is_number(v) and _finite(v) for v in b)
              and 0 <= b[0] < 1 < b[1])
        if not ok:
            raise InputError(f"{src}: bounds of parameter {key!r} must be (low, high) factors with "
                             f"0 <= low < 1 < high, got {b!r}")
