"""Benchmark structures with hidden effects, shared by the tests and the studies.

Three structures:

* ``cantilever()``: the paper's Fig. 1 beam (15 elements, 1.80 m, clamped at
  node 0), sensors uy at nodes 3, 5, ..., 15, 5 modes;
* ``portal()``: our steel portal frame (HEA 200; two 3 m columns, a 4 m beam;
  6 + 8 + 6 elements; bases clamped), 14 sensors, 6 modes;
* ``space_frame()``: our steel space frame (``space_building``: 1 x 1 bays of
  4 m x 3 m, 2 storeys of 3 m, HEB 260 columns, IPE 300 beams, every member
  in 2 elements, bases clamped; 144 DOFs), ux, uy at the 8 floor corners
  and at the corner columns' mid-heights (32 sensors), 4 modes.

``space_building`` also makes the large space frames of the scaling benchmark.

Each ``Effect`` hides one physical cause (or two) in the "real" structure and
states what a diagnosis must report: kind, location and value.
"""
from __future__ import annotations

import itertools
from dataclasses import dataclass

from cre_nlp.errors import InputError
from cre_nlp.model.frame2d import Element, Frame2D
from cre_nlp.model.frame3d import Element3D, Frame3D

# ---------------------------------------------------------------- cantilever
CANTILEVER = {"length": 1.80, "n_elements": 15, "E": 2e11, "A": 1e-4, "I": 8.33e-10, "rho": 7800.0}
CANTILEVER_SENSORS = tuple((n, "uy") for n in (3, 5, 7, 9, 11, 13, 15))
CANTILEVER_MODES = 5


def cantilever():
    return Frame2D.beam(clamp=0, name="cantilever (Ladeveze et al. 1994, Fig. 1)", **CANTILEVER)


# ---------------------------------------------------------------- portal frame
PORTAL = {"E": 2.1e11, "rho": 7850.0, "A": 53.8e-4, "I": 3692e-8, "H": 3.0, "span": 4.0, "n_col": 6, "n_beam": 8}
PORTAL_SENSORS = ((2, "ux"), (4, "ux"), (6, "ux"), *((n, "uy") for n in range(7, 15)),
                  (16, "ux"), (18, "ux"), (14, "ux"))
PORTAL_MODES = 6


def portal(E=PORTAL["E"], rho=PORTAL["rho"], A=PORTAL["A"], I=PORTAL["I"], H=PORTAL["H"], span=PORTAL["span"],
           n_col=PORTAL["n_col"], n_beam=PORTAL["n_beam"]):
    """Portal frame: nodes 0 (left base) .. n_col (left top) .. n_col + n_beam (right top) ..
    2 n_col + n_beam (right base); elements numbered 1.. along that path."""
    nodes = {k: (0.0, H * k / n_col) for k in range(n_col + 1)}
    for k in range(1, n_beam + 1):
        nodes[n_col + k] = (span * k / n_beam, H)
    top_right = n_col + n_beam
    for k in range(1, n_col + 1):
        nodes[top_right + k] = (span, H * (1 - k / n_col))
    n_nodes = top_right + n_col + 1
    elements = tuple(Element(e + 1, (e, e + 1), E, A, I, rho) for e in range(n_nodes - 1))
    return Frame2D(nodes=nodes, elements=elements,
                   supports={0: ("ux", "uy", "rz"), n_nodes - 1: ("ux", "uy", "rz")},
                   name="steel portal frame (HEA 200)")


# ---------------------------------------------------------------- space frames
#: steel of the space frames, and their sections (standard tables: A, I_y strong axis, I_z weak
#: axis, St-Venant J): HEB 260 columns, IPE 300 beams
STEEL_3D = {"E": 2.1e11, "G": 8.1e10, "rho": 7850.0}
HEB260 = {"A": 118.4e-4, "Iy": 14920e-8, "Iz": 5135e-8, "J": 123.8e-8}
IPE300 = {"A": 53.81e-4, "Iy": 8356e-8, "Iz": 603.8e-8, "J": 20.12e-8}
#: column and beam orientation (``vecxz``): a column's local z along global X (strong axis I_y
#: bends it in the x-z plane), a beam's local z vertical (I_y bends it in the vertical plane)
COLUMN_VECXZ, BEAM_VECXZ = (1.0, 0.0, 0.0), (0.0, 0.0, 1.0)
FULL_FIXITY = ("ux", "uy", "uz", "rx", "ry", "rz")


def space_joint(bays, ix, iy, j):
    """Node id of the joint at column line (``ix``, ``iy``) (0 .. bays) and floor ``j`` (0 = base)."""
    nx, ny = bays
    return j * (nx + 1) * (ny + 1) + iy * (nx + 1) + ix


def _space_members(bays, storeys):
    """(start joint, end joint, "column" | "beam_x" | "beam_y") in member order: the columns
    storey by storey, then per floor the beams along x, then those along y."""
    nx, ny = bays
    out = [(space_joint(bays, ix, iy, j - 1), space_joint(bays, ix, iy, j), "column")
           for j in range(1, storeys + 1) for iy in range(ny + 1) for ix in range(nx + 1)]
    for j in range(1, storeys + 1):
        out += [(space_joint(bays, ix, iy, j), space_joint(bays, ix + 1, iy, j), "beam_x")
                for iy in range(ny + 1) for ix in range(nx)]
        out += [(space_joint(bays, ix, iy, j), space_joint(bays, ix, iy + 1, j), "beam_y")
                for ix in range(nx + 1) for iy in range(ny)]
    return out


def space_member_elements(bays, storeys, split, start, end):
    """Element ids of the member from joint ``start`` to joint ``end``, from ``start`` on."""
    for m, (a, b, _) in enumerate(_space_members(bays, storeys)):
        if (a, b) == (start, end):
            return tuple(range(m * split + 1, m * split + split + 1))
    raise InputError(f"space_building: no member from joint {start} to joint {end}")


def space_building(bays=(1, 1), storeys=2, split=2, bay=(4.0, 3.0), storey=3.0, column=HEB260, beam=IPE300,
                   steel=STEEL_3D, mass="lumped", name=None):
    """Space frame of ``bays`` = (n_x, n_y) bays and ``storeys``, bases clamped, every member
    in ``split`` elements.

    Numbering: the joints first (``space_joint``), then each member's internal nodes in
    member order (``_space_members``: columns storey by storey, then per floor the beams
    along x and along y); each member's elements are numbered consecutively from its start,
    from 1 (``space_member_elements``).  Vectorised: a frame of 10^5 DOFs builds in seconds.
    """
    if not (isinstance(storeys, int) and isinstance(split, int) and len(bays) == 2
            and all(isinstance(b, int) for b in bays)):
        raise InputError("space_building: bays must be two integers, storeys and split integers")
    nx, ny = bays
    if min(nx, ny, storeys, split) < 1:
        raise InputError(f"space_building: bays, storeys and split must be >= 1, got {bays}, {storeys}, {split}")
    nodes = {space_joint(bays, ix, iy, j): (ix * bay[0], iy * bay[1], j * storey)
             for j in range(storeys + 1) for iy in range(ny + 1) for ix in range(nx + 1)}
    sections = {"column": (column, COLUMN_VECXZ), "beam_x": (beam, BEAM_VECXZ), "beam_y": (beam, BEAM_VECXZ)}
    elements = []
    next_node = len(nodes)
    for a, b, kind in _space_members(bays, storeys):
        pa, pb = nodes[a], nodes[b]
        chain = [a]
        for k in range(1, split):
            nodes[next_node] = tuple(xa + (xb - xa) * k / split for xa, xb in zip(pa, pb))
            chain.append(next_node)
            next_node += 1
        chain.append(b)
        sec, vec = sections[kind]
        for n1, n2 in itertools.pairwise(chain):
            elements.append(Element3D(len(elements) + 1, (n1, n2), steel["E"], steel["G"], sec["A"], sec["Iy"],
                                      sec["Iz"], sec["J"], steel["rho"], vecxz=vec))
    supports = {space_joint(bays, ix, iy, 0): FULL_FIXITY for iy in range(ny + 1) for ix in range(nx + 1)}
    return Frame3D(nodes=nodes, elements=tuple(elements), supports=supports, mass=mass,
                   name=name or f"steel space frame, {nx} x {ny} bays x {storeys} storeys (HEB 260 / IPE 300)")


def space_sensors(bays=(1, 1), storeys=2, split=2):
    """ux, uy at the four outer corners of every floor and at the mid-height node of those
    corner columns (``split`` even): horizontal accelerometers, as in a building's ambient
    test.  A corner's uz is the columns' axial motion, tiny in the low modes: its noise
    would cost the axially stiff columns' strain energy in the CRE.  The mid-height ones
    tell a softened column from a flexible base or joint (near twins from the floors alone)."""
    nx, ny = bays
    corners = [(0, 0), (nx, 0), (0, ny), (nx, ny)]
    joints_above = (nx + 1) * (ny + 1) * (storeys + 1)
    members = {(a, b): m for m, (a, b, _) in enumerate(_space_members(bays, storeys))}
    out = []
    for j in range(1, storeys + 1):
        for ix, iy in corners:
            out += [(space_joint(bays, ix, iy, j), d) for d in ("ux", "uy")]
        if split % 2 == 0:
            for ix, iy in corners:
                m = members[(space_joint(bays, ix, iy, j - 1), space_joint(bays, ix, iy, j))]
                mid = joints_above + m * (split - 1) + split // 2 - 1
                out += [(mid, d) for d in ("ux", "uy")]
    return tuple(out)


SPACE = {"bays": (1, 1), "storeys": 2, "split": 2}
SPACE_SENSORS = space_sensors(SPACE["bays"], SPACE["storeys"], SPACE["split"])
SPACE_MODES = 4


def space_frame():
    return space_building(**SPACE)


STRUCTURES = {
    "cantilever": (cantilever, CANTILEVER_SENSORS, CANTILEVER_MODES),
    "portal": (portal, PORTAL_SENSORS, PORTAL_MODES),
    "space frame": (space_frame, SPACE_SENSORS, SPACE_MODES),
}


# ---------------------------------------------------------------- hidden effects
@dataclass(frozen=True)
class Expected:
    kind: str  # element | point_mass | support_spring | hinge_spring
    location: dict  # {"element": 8, "type": "I"} or {"node": 11} or {"node": 0, "dof": "rz"} ...
    value: float  # factor, kg, N/m or N m/rad

    def matches(self, h):
        """Does a hypothesis dict (Diagnosis.findings()) name this cause and place?"""
        return h["kind"] == self.kind and all(h.get(k) == v for k, v in self.location.items())


@dataclass(frozen=True)
class Effect:
    name: str
    structure: str
    factors: tuple = ()  # ((element, type, factor), ...)
    masses: tuple = ()  # ((node, kg), ...)
    support_springs: tuple = ()  # ((node, dof, k), ...): the support's dof released onto a spring
    hinges: tuple = ()  # ((node, element, k_rot), ...); a space frame's ((node, element, dof, k_rot), ...)

    def real(self, frame):
        out = frame
        if self.factors:
            out = out.with_factors({(e, t): f for e, t, f in self.factors})
        if self.masses:
            out = out.with_point_masses(dict(self.masses))
        if self.support_springs:
            rel = {}
            for n, d, _ in self.support_springs:
                rel.setdefault(n, set()).add(d)
            sup = {n: tuple(x for x in dofs if x not in rel.get(n, ())) for n, dofs in out.supports.items()}
            out = out.with_supports({n: d for n, d in sup.items() if d}).with_springs(list(self.support_springs))
        if self.hinges:
            out = out.with_hinges(list(self.hinges))
        return out

    def expected(self):
        out = [Expected("element", {"element": e, "type": t}, f) for e, t, f in self.factors]
        out += [Expected("point_mass", {"node": n}, m) for n, m in self.masses]
        out += [Expected("support_spring", {"node": n, "dof": d}, k) for n, d, k in self.support_springs]
        for h in self.hinges:
            where = {"node": h[0], "element": h[1]} | ({"dof": h[2]} if len(h) == 4 else {})
            out.append(Expected("hinge_spring", where, h[-1]))
        return out


_SPACE_TOP_CORNER = 11  # space_joint((1, 1), 1, 1, 2): the top floor's corner at (4 m, 3 m)
_SPACE_TOP_BEAM = 28  # the element of the top floor's x beam (10 -> 11) that ends there (space_member_elements)
_EI_C = CANTILEVER["E"] * CANTILEVER["I"]
_EI_P = PORTAL["E"] * PORTAL["I"]

EFFECTS = (
    # cantilever: beam mass 1.40 kg, EI = 166.6 N m^2, L = 1.8 m
    Effect("stiffness up", "cantilever", factors=((8, "I", 2.0),)),
    Effect("stiffness down", "cantilever", factors=((3, "I", 0.5),)),
    Effect("missing mass", "cantilever", masses=((11, 0.10),)),
    Effect("flexible support", "cantilever", support_springs=((0, "rz", 5 * _EI_C / 1.8),)),
    Effect("flexible joint", "cantilever", hinges=((6, 7, 20 * _EI_C / 1.8),)),
    Effect("two effects", "cantilever", factors=((4, "I", 0.5),), masses=((15, 0.10),)),
    # portal: frame mass 422 kg, EI = 7.75e6 N m^2
    Effect("stiffness up", "portal", factors=((10, "I", 2.0),)),
    Effect("stiffness down", "portal", factors=((3, "I", 0.5),)),
    Effect("missing mass", "portal", masses=((10, 40.0),)),
    Effect("flexible support", "portal", support_springs=((20, "rz", 5 * _EI_P / 3.0),)),
    Effect("flexible joint", "portal", hinges=((6, 7, 5 * _EI_P / 4.0),)),
    Effect("two effects", "portal", factors=((17, "I", 0.5),), masses=((12, 40.0),)),
    # space frame: mass 3,413 kg; column E Iy = 3.13e7 N m^2 (h = 3 m), beam E Iy = 1.75e7 N m^2 (L = 4 m)
    Effect("column Iy down", "space frame", factors=((1, "Iy", 0.5),)),
    Effect("corner mass", "space frame", masses=((_SPACE_TOP_CORNER, 200.0),)),
    Effect("flexible base", "space frame",
           support_springs=((0, "ry", 5 * STEEL_3D["E"] * HEB260["Iy"] / 3.0),)),
    Effect("semi-rigid joint", "space frame",
           hinges=((_SPACE_TOP_CORNER, _SPACE_TOP_BEAM, "ry", 1.0 * STEEL_3D["E"] * IPE300["Iy"] / 4.0),)),
)


def simulated(effect, noise=(0.0, 0.0), seed=0, noise_model="multiplicative"):
    """(nominal model, simulated test) of an effect (``simulate.simulate_test``'s noise models)."""
    from cre_nlp.data.simulate import simulate_test

    build, sensors, n_modes = STRUCTURES[effect.structure]
    model = build()
    return model, simulate_test(effect.real(model), sensors=list(sensors), n_modes=n_modes, noise=noise, seed=seed,
                                noise_model=noise_model)


# ---------------------------------------------------------------- building frames
#: steel, and the sections of the building frames: HEB 300 columns, IPE 400 beams (strong axis;
#: A and I_y from the standard section tables)
STEEL = {"E": 2.1e11, "rho": 7850.0}
HEB300 = {"A": 149.1e-4, "I": 25170e-8}
IPE400 = {"A": 84.46e-4, "I": 23130e-8}
BUILDING_MODES = 6
#: (bays, storeys) of the scaling frames (split = 2): 48, 153, 357, 759, 3000 and 9990 free DOFs
BUILDING_SIZES = ((2, 2), (5, 3), (5, 7), (7, 11), (16, 20), (24, 45))
#: stiffness of the hidden flexible joint in units of the beam's EI / L (EN 1993-1-8, 5.2.2.5:
#: rigid above 25 EI/L in an unbraced frame, nominally pinned below 0.5 EI/L)
JOINT_STIFFNESS = 1.0


def building_dofs(bays, storeys, split=2):
    """Free DOFs of ``building(bays, storeys, split)``: 3 per node above the clamped bases."""
    members = (2 * bays + 1) * storeys
    return 3 * ((bays + 1) * storeys + (split - 1) * members)


def building_joint(bays, i, j):
    """Node at column line ``i`` (0 .. bays, from the left) and floor ``j`` (0 = base)."""
    return j * (bays + 1) + i


def _beam_member(bays, storeys, i, j):
    """Member number (0-based, columns first) of the beam of bay ``i`` at floor ``j``."""
    return (bays + 1) * storeys + (j - 1) * bays + i


def building_beam_elements(bays, storeys, split, i, j):
    """Element ids of the beam of bay ``i`` (0 .. bays - 1) at floor ``j`` (1 .. storeys), left to right."""
    m = _beam_member(bays, storeys, i, j)
    return tuple(range(m * split + 1, m * split + split + 1))


def building_midspan(bays, storeys, split, i, j):
    """Node at (or, for an odd ``split``, just left of) mid-span of the beam of bay ``i``, floor ``j``."""
    if split == 1:
        raise InputError("building: a beam of one element has no mid-span node; use split >= 2")
    m = _beam_member(bays, storeys, i, j)
    first = (bays + 1) * (storeys + 1) + m * (split - 1)  # its first internal node
    return first + split // 2 - 1


def building(bays, storeys, split=2, bay=6.0, storey=3.5, column=HEB300, beam=IPE400, E=STEEL["E"],
             rho=STEEL["rho"], name=None):
    """Plane steel frame of ``bays`` x ``storeys``, bases clamped, every member in ``split`` elements.

    ``column`` and ``beam`` give each member type's section ({"A": m^2, "I": m^4}).  Numbering:
    the joints first, node ``building_joint(bays, i, j)`` at column line i, floor j; then each
    member's internal nodes in member order.  Members: the columns storey by storey (left to
    right within a storey), then the beams floor by floor (left to right); each member's
    elements are numbered consecutively from its bottom or left end, from 1.
    """
    if not (isinstance(bays, int) and isinstance(storeys, int) and isinstance(split, int)):
        raise InputError("building: bays, storeys and split must be integers")
    if bays < 1 or storeys < 1 or split < 1:
        raise InputError(f"building: bays, storeys and split must be >= 1, got {bays}, {storeys}, {split}")
    nodes = {building_joint(bays, i, j): (i * bay, j * storey)
             for j in range(storeys + 1) for i in range(bays + 1)}
    members = [(building_joint(bays, i, j - 1), building_joint(bays, i, j), column)
               for j in range(1, storeys + 1) for i in range(bays + 1)]
    members += [(building_joint(bays, i, j), building_joint(bays, i + 1, j), beam)
                for j in range(1, storeys + 1) for i in range(bays)]
    elements = []
    next_node = len(nodes)
    for a, b, sec in members:
        (xa, ya), (xb, yb) = nodes[a], nodes[b]
        chain = [a]
        for k in range(1, split):
            nodes[next_node] = (xa + (xb - xa) * k / split, ya + (yb - ya) * k / split)
            chain.append(next_node)
            next_node += 1
        chain.append(b)
        for n1, n2 in itertools.pairwise(chain):
            elements.append(Element(len(elements) + 1, (n1, n2), E, sec["A"], sec["I"], rho))
    supports = {building_joint(bays, i, 0): ("ux", "uy", "rz") for i in range(bays + 1)}
    return Frame2D(nodes=nodes, elements=tuple(elements), supports=supports,
                   name=name or f"steel building frame, {bays} bays x {storeys} storeys (HEB 300 / IPE 400)")


def building_sensors(bays, storeys, split=2):
    """ux at every floor of both outer column lines, uy at every beam's mid-span."""
    out = []
    for j in range(1, storeys + 1):
        out += [(building_joint(bays, 0, j), "ux"), (building_joint(bays, bays, j), "ux")]
        out += [(building_midspan(bays, storeys, split, i, j), "uy") for i in range(bays)]
    return tuple(out)


def building_joint_effect(bays, storeys, split=2, stiffness=JOINT_STIFFNESS, bay=6.0, beam=IPE400, E=STEEL["E"]):
    """A flexible beam-to-column joint hidden in the "real" building.

    The left end of the beam right of column line ``max(1, bays // 2)`` (an interior column when
    ``bays`` >= 2) at the middle floor ``(storeys + 1) // 2`` is joined to the column by a
    rotational spring of ``stiffness`` x EI / L of the beam (L the bay), i.e. a semi-rigid joint
    (default 1 EI/L: between EN 1993-1-8's pinned, 0.5, and rigid, 25, limits).
    """
    i = min(max(1, bays // 2), bays - 1) if bays >= 2 else 0
    j = (storeys + 1) // 2
    node = building_joint(bays, i, j)
    element = building_beam_elements(bays, storeys, split, i, j)[0]
    k = stiffness * E * beam["I"] / bay
    return Effect(f"flexible joint at node {node}", f"building {bays}x{storeys}", hinges=((node, element, k),))
