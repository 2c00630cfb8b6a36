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

from dataclasses import dataclass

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
