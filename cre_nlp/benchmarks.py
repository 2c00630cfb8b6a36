"""Benchmark structures with hidden effects, shared by the tests and the studies.

Two structures:

* ``cantilever()``: the paper's Fig. 1 beam (15 elements, 1.80 m, clamped at
  node 0), sensors uy at nodes 3, 5, ..., 15, 5 modes;
* ``portal()``: our steel portal frame (HEA 200; two 3 m columns, a 4 m beam;
  6 + 8 + 6 elements; bases clamped), 14 sensors, 6 modes.

Each ``Effect`` hides one physical cause (or two) in the "real" structure and
states what a diagnosis must report: kind, location and value.
"""
from __future__ import annotations

import itertools
from dataclasses import dataclass

from .errors import InputError
from .fe import Element, Frame2D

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


STRUCTURES = {
    "cantilever": (cantilever, CANTILEVER_SENSORS, CANTILEVER_MODES),
    "portal": (portal, PORTAL_SENSORS, PORTAL_MODES),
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
    hinges: tuple = ()  # ((node, element, k_rot), ...)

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
        out += [Expected("hinge_spring", {"node": n, "element": e}, k) for n, e, k in self.hinges]
        return out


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
)


def simulated(effect, noise=(0.0, 0.0), seed=0):
    """(nominal model, simulated test) of an effect."""
    from .testdata import simulate_test

    build, sensors, n_modes = STRUCTURES[effect.structure]
    model = build()
    return model, simulate_test(effect.real(model), sensors=list(sensors), n_modes=n_modes, noise=noise, seed=seed)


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
