"""The held-out benchmark's cases: random structures, sensors, noise and hidden effects.

Two sets, each from its own base seed (``DEVELOPMENT_SEED``, ``HELD_OUT_SEED``,
fixed here before any rule was tuned on them): case i of a set has the seed
``numpy.random.SeedSequence([base, i])``'s first word (``case_seed``), and
everything about the case follows from that seed alone (``describe(seed)``).
Nothing here reads what ``diagnose`` answers: the one library result the
cases depend on is the test planner's detectable change (``cre_nlp.plan``),
which sizes the hidden effects.

A case, drawn in this order (every draw is made before the planner is asked,
so no draw depends on its numbers):

* the structure (``STRUCTURE_SHARES``):
  - *plane frame*: 1-3 bays of 3.5-8 m, 1-4 storeys of 2.8-4.5 m, each
    storey's columns and each floor's beams a random steel section (HEA/HEB,
    IPE), every member's section times 0.9-1.1, 1-3 elements per member,
    bases clamped (75 %) or pinned, floor masses at the joints in half the
    frames;
  - *space frame*: 1-2 x 1-2 bays of 3-6 m, 1-3 storeys of 2.8-4 m,
    sections and member variations as above, 1-2 elements per member, bases
    clamped (80 %) or pinned (``cre_nlp.lab.space_building``);
  - *truss*: a plane Warren or Pratt truss of 4-10 panels of 1-3 m, 0.8-2.5 m
    deep, steel or aluminium tubes (frame elements, one per member), pinned
    at one end and on a roller or pinned at the other;
  - *matrix model*: one of the above exported as K0, M0 and one stiffness
    substructure per member (``ParametricModel.from_matrices``), written to
    Matrix Market files and read back (``export_matrix_model``,
    ``load_matrix_model``) as a user's FE matrices would be;
  at most ``MAX_DOFS`` free DOFs (fewer elements per member when more); in
  ``LARGE_SHARE`` of the cases a larger one (plane frames of 3-6 bays and 4-8
  storeys, space frames of 2-3 x 2-3 bays and 2-4 storeys, trusses of 12-24
  panels) of at most ``MAX_DOFS_LARGE``;
* 3-8 target modes and a random set of translational sensors (at least as
  many as modes; in a quarter of the cases at most two more, so that some
  modes may look alike at the sensors -- kept, the refusal is a result);
* the noise (``NOISE_SHARES``), frequency std 0.2-1 %, shape std 1-5 %
  (log-uniform):
  - *channel*: additive, one std per sensor channel (the shape std times
    the mode's largest component, times 0.5-2 per sensor), stated as drawn;
  - *multiplicative*: each component times 1 + std z, stated as drawn
    (``simulate_test``);
  - *optimistic*: channel noise 1.5-3 x the std the test states;
  - *records*: ambient acceleration records (1-2 % damping, sensor noise of
    the shape std times each channel's rms) identified by SSI
    (``cre_nlp.identify.identify``): the test states the identified std;
* the hidden effects: none (``NULL_SHARE``), one or two, each of a kind the
  structure has (frames and trusses: an element's stiffness factor up or
  down -- in three of four a frame's bending stiffness, a truss's axial one
  --, a point mass, a support spring, a joint spring, at a joint where
  members meet at an angle in three of four; matrix models: a
  substructure's factor, a point mass, a spring to ground), at a random place
  and a size of 0.5-5 x (log-uniform) its detectable change (``plan`` of the
  case's sensors, modes and drawn noise, level 1 %, power 0.8): a factor
  1 + m delta or 1 - m delta, a mass m x the detectable mass, a spring of the
  detectable stiffness / m (m times its compliance), a spring to ground
  m x the detectable stiffness.  A place whose size is not detectable or
  would leave the bounds ``diagnose`` searches is passed over for the next
  drawn place (none left: the effect is dropped, and said so).

``describe(seed)`` gives the case as plain values (JSON); ``build(desc)`` the
nominal model and the simulated test; ``case(set_name, index)`` both.
"""
from __future__ import annotations

import dataclasses
import itertools
import json
import math
import tempfile
from pathlib import Path

import numpy as np

#: the base seeds of the two sets, fixed before any decision rule was tuned on them
DEVELOPMENT_SEED = 20261225
HELD_OUT_SEED = 90731
SETS = {"development": DEVELOPMENT_SEED, "held-out": HELD_OUT_SEED}

STRUCTURE_SHARES = {"plane frame": 0.35, "space frame": 0.2, "truss": 0.2, "matrix model": 0.25}
NOISE_SHARES = {"channel": 0.35, "multiplicative": 0.25, "optimistic": 0.25, "records": 0.15}
NULL_SHARE = 0.3
TWO_SHARE = 0.2
MAX_DOFS = 300
MAX_DOFS_LARGE = 700
LARGE_SHARE = 0.05
MULTIPLE_RANGE = (0.5, 5.0)
FREQ_STD_RANGE = (0.002, 0.01)
SHAPE_STD_RANGE = (0.01, 0.05)
OPTIMISM_RANGE = (1.5, 3.0)
#: places drawn per effect (the first whose size is detectable and within bounds is taken)
PLACE_DRAWS = 24
#: the bounds ``diagnose`` searches (``Staged.bounds`` (0.05, 10) on factors; a point mass at most
#: 20 x 5 % of the structure's mass; a spring to ground at most 1000 x 1 % of its DOF's stiffness),
#: kept clear of
FACTOR_UP_MAX, FACTOR_DOWN_MIN = 8.0, 0.1
MASS_MAX_SHARE = 0.8
GROUND_MAX_RELATIVE = 800.0
LEVEL, POWER = 0.01, 0.8

STEEL = {"E": 2.1e11, "G": 8.1e10, "rho": 7850.0}
ALUMINIUM = {"E": 0.7e11, "G": 2.6e10, "rho": 2700.0}
#: sections: A (m^2), I_y strong axis, I_z weak axis, J (m^4), from the standard tables
COLUMNS = {"HEA 200": (53.8e-4, 3692e-8, 1336e-8, 21.0e-8), "HEA 240": (76.8e-4, 7763e-8, 2769e-8, 41.6e-8),
           "HEB 200": (78.1e-4, 5696e-8, 2003e-8, 59.3e-8), "HEB 260": (118.4e-4, 14920e-8, 5135e-8, 123.8e-8),
           "HEB 300": (149.1e-4, 25170e-8, 8563e-8, 185.0e-8)}
BEAMS = {"IPE 240": (39.1e-4, 3892e-8, 283.6e-8, 12.9e-8), "IPE 300": (53.8e-4, 8356e-8, 603.8e-8, 20.1e-8),
         "IPE 360": (72.7e-4, 16270e-8, 1043e-8, 37.3e-8), "IPE 400": (84.5e-4, 23130e-8, 1318e-8, 51.1e-8)}
KIND_UNITS = {"element": "factor", "substructure": "factor", "point_mass": "kg"}


# ------------------------------------------------------------------ seeds
def case_seed(set_name: str, index: int) -> int:
    """The seed of case ``index`` of ``set_name``: SeedSequence([base, index])'s first word."""
    if set_name not in SETS:
        raise ValueError(f"set must be one of {', '.join(SETS)}, got {set_name!r}")
    return int(np.random.SeedSequence([SETS[set_name], int(index)]).generate_state(1)[0])


def _loguniform(rng, lo, hi, size=None):
    return np.exp(rng.uniform(math.log(lo), math.log(hi), size))


def _pick(rng, shares):
    names = list(shares)
    return names[int(rng.choice(len(names), p=np.array(list(shares.values())) / sum(shares.values())))]


# ------------------------------------------------------------------ structures
def _plane_frame_spec(rng, large=False):
    bays, storeys = (int(rng.integers(3, 7)), int(rng.integers(4, 9))) if large else \
        (int(rng.integers(1, 4)), int(rng.integers(1, 5)))
    return {"type": "plane frame", "widths": [round(float(w), 2) for w in rng.uniform(3.5, 8.0, bays)],
            "heights": [round(float(h), 2) for h in rng.uniform(2.8, 4.5, storeys)],
            "columns": [str(rng.choice(list(COLUMNS))) for _ in range(storeys)],
            "beams": [str(rng.choice(list(BEAMS))) for _ in range(storeys)],
            "variation": [round(float(v), 4) for v in rng.uniform(0.9, 1.1, (bays + 1) * storeys + bays * storeys)],
            "split": int(rng.integers(1, 4)), "base": "clamped" if rng.random() < 0.75 else "pinned",
            "floor_mass": round(float(rng.uniform(300.0, 2500.0)), 1) if rng.random() < 0.5 else 0.0}


def _space_frame_spec(rng, large=False):
    bays, storeys = ([int(rng.integers(2, 4)), int(rng.integers(2, 4))], int(rng.integers(2, 5))) if large else \
        ([int(rng.integers(1, 3)), int(rng.integers(1, 3))], int(rng.integers(1, 4)))
    n_members = (bays[0] + 1) * (bays[1] + 1) * storeys + storeys * (bays[0] * (bays[1] + 1) + bays[1] * (bays[0] + 1))
    return {"type": "space frame", "bays": bays, "bay": [round(float(b), 2) for b in rng.uniform(3.0, 6.0, 2)],
            "storeys": storeys, "storey": round(float(rng.uniform(2.8, 4.0)), 2),
            "column": str(rng.choice(list(COLUMNS))), "beam": str(rng.choice(list(BEAMS))),
            "variation": [round(float(v), 4) for v in rng.uniform(0.9, 1.1, n_members)],
            "split": int(rng.integers(1, 3)), "base": "clamped" if rng.random() < 0.8 else "pinned",
            "floor_mass": round(float(rng.uniform(300.0, 2500.0)), 1) if rng.random() < 0.5 else 0.0}


def _truss_spec(rng, large=False):
    chord_a = float(_loguniform(rng, 5e-4, 3e-3))
    panels = int(rng.integers(12, 25) if large else rng.integers(4, 11))
    return {"type": "truss", "style": str(rng.choice(["warren", "pratt"])), "panels": panels,
            "panel": round(float(rng.uniform(1.0, 3.0)), 2), "depth": round(float(rng.uniform(0.8, 2.5)), 2),
            "material": "steel" if rng.random() < 0.6 else "aluminium", "chord_A": chord_a,
            "chord_r": float(rng.uniform(0.03, 0.08)), "web_ratio": float(rng.uniform(0.3, 0.7)),
            "right": "roller" if rng.random() < 0.6 else "pinned",
            "variation": [round(float(v), 4) for v in rng.uniform(0.9, 1.1, 4 * panels)]}


def _plane_frame_dofs(spec, split):
    bays, storeys = len(spec["widths"]), len(spec["heights"])
    members = (bays + 1) * storeys + bays * storeys
    nodes_free = (bays + 1) * storeys + (split - 1) * members
    return 3 * nodes_free + (bays + 1) * (spec["base"] == "pinned")


def _space_frame_dofs(spec, split):
    nx, ny = spec["bays"]
    joints = (nx + 1) * (ny + 1) * spec["storeys"]
    return 6 * (joints + (split - 1) * len(spec["variation"])) + 3 * (nx + 1) * (ny + 1) * (spec["base"] == "pinned")


def _fit_split(spec, cap):
    """The largest number of elements per member, at most the drawn one, within ``cap`` DOFs."""
    count = _plane_frame_dofs if spec["type"] == "plane frame" else _space_frame_dofs
    split = spec["split"]
    while split > 1 and count(spec, split) > cap:
        split -= 1
    return dict(spec, split=split)


def plane_frame(spec):
    """The plane frame of ``spec``: joints first (``j (bays + 1) + i``), then each member's internal
    nodes; members: the columns storey by storey, then the beams floor by floor."""
    from cre_nlp.model import Element, Frame2D

    widths, heights, split = spec["widths"], spec["heights"], spec["split"]
    bays, storeys = len(widths), len(heights)
    xs, ys = np.concatenate([[0.0], np.cumsum(widths)]), np.concatenate([[0.0], np.cumsum(heights)])
    joint = lambda i, j: j * (bays + 1) + i
    nodes = {joint(i, j): (float(xs[i]), float(ys[j])) for j in range(storeys + 1) for i in range(bays + 1)}
    members = [(joint(i, j - 1), joint(i, j), COLUMNS[spec["columns"][j - 1]])
               for j in range(1, storeys + 1) for i in range(bays + 1)]
    members += [(joint(i, j), joint(i + 1, j), BEAMS[spec["beams"][j - 1]])
                for j in range(1, storeys + 1) for i in range(bays)]
    elements, groups = [], {}
    for m, (a, b, sec) in enumerate(members):
        chain = [a] + [len(nodes) + k for k in range(split - 1)]
        for k in range(1, split):
            nodes[chain[k]] = tuple(pa + (pb - pa) * k / split for pa, pb in zip(nodes[a], nodes[b]))
        chain.append(b)
        v = spec["variation"][m]
        ids = []
        for n1, n2 in itertools.pairwise(chain):
            ids.append(len(elements) + 1)
            elements.append(Element(ids[-1], (n1, n2), STEEL["E"], sec[0] * v, sec[1] * v, STEEL["rho"]))
        groups[f"member {m + 1}"] = tuple(ids)
    fixed = ("ux", "uy", "rz") if spec["base"] == "clamped" else ("ux", "uy")
    masses = {joint(i, j): spec["floor_mass"] for j in range(1, storeys + 1) for i in range(bays + 1)} \
        if spec["floor_mass"] else {}
    frame = Frame2D(nodes=nodes, elements=tuple(elements), supports={joint(i, 0): fixed for i in range(bays + 1)},
                    point_masses=masses, name=f"plane frame, {bays} bays x {storeys} storeys")
    return frame, groups


def space_frame(spec):
    """The space frame of ``spec`` (``space_building``), every member's section times its variation."""
    from cre_nlp.lab import space_building

    col, beam = COLUMNS[spec["column"]], BEAMS[spec["beam"]]
    as_dict = lambda s: {"A": s[0], "Iy": s[1], "Iz": s[2], "J": s[3]}
    nx, ny = spec["bays"]
    frame = space_building(bays=(nx, ny), storeys=spec["storeys"], split=spec["split"], bay=tuple(spec["bay"]),
                           storey=spec["storey"], column=as_dict(col), beam=as_dict(beam), steel=STEEL,
                           name=f"space frame, {nx} x {ny} bays x {spec['storeys']} storeys")
    split = spec["split"]
    groups = {f"member {m + 1}": tuple(range(m * split + 1, m * split + split + 1))
              for m in range(len(frame.elements) // split)}
    factors = {(e, t): v for m, v in enumerate(spec["variation"]) for e in groups[f"member {m + 1}"]
               for t in ("A", "Iy", "Iz", "J")}
    frame = frame.with_factors(factors)
    if spec["base"] == "pinned":
        frame = frame.with_supports({n: ("ux", "uy", "uz") for n in frame.supports})
    if spec["floor_mass"]:
        joints = (nx + 1) * (ny + 1)
        frame = frame.with_point_masses({n: spec["floor_mass"] for n in range(joints, joints * (spec["storeys"] + 1))})
    return frame, groups


def truss(spec):
    """The plane truss of ``spec``: bottom chord nodes 0 .. panels, then the top chord's."""
    from cre_nlp.model import Element, Frame2D

    n, L, H = spec["panels"], spec["panel"], spec["depth"]
    mat = STEEL if spec["material"] == "steel" else ALUMINIUM
    nodes = {i: (i * L, 0.0) for i in range(n + 1)}
    bars = [(i, i + 1, "chord") for i in range(n)]
    if spec["style"] == "warren":
        top = {n + 1 + i: ((i + 0.5) * L, H) for i in range(n)}
        nodes.update(top)
        bars += [(n + 1 + i, n + 2 + i, "chord") for i in range(n - 1)]
        bars += [b for i in range(n) for b in ((i, n + 1 + i, "web"), (n + 1 + i, i + 1, "web"))]
    else:  # pratt: top nodes above bottom nodes 1 .. n-1, the diagonals falling towards mid-span
        nodes.update({n + i: (i * L, H) for i in range(1, n)})
        bars += [(n + i, n + i + 1, "chord") for i in range(1, n - 1)]
        bars += [(0, n + 1, "web"), (n + n - 1, n, "web")]
        bars += [(i, n + i, "web") for i in range(1, n)]
        bars += [(n + i, i + 1, "web") if i + 0.5 < n / 2 else (n + i + 1, i, "web") for i in range(1, n - 1)]
    r2 = spec["chord_r"] ** 2
    elements = []
    for k, (a, b, what) in enumerate(bars):
        A = spec["chord_A"] * (1.0 if what == "chord" else spec["web_ratio"]) * spec["variation"][k]
        elements.append(Element(k + 1, (a, b), mat["E"], A, A * r2 * (1.0 if what == "chord" else 0.5), mat["rho"]))
    supports = {0: ("ux", "uy"), n: ("uy",) if spec["right"] == "roller" else ("ux", "uy")}
    frame = Frame2D(nodes=nodes, elements=tuple(elements), supports=supports,
                    name=f"{spec['style']} truss, {n} panels")
    return frame, {f"member {e.id}": (e.id,) for e in elements}


BUILDERS = {"plane frame": plane_frame, "space frame": space_frame, "truss": truss}


def matrix_model(frame, groups):
    """``frame`` as FE matrices: K0, M0 and one stiffness substructure per member, written to
    Matrix Market files and read back."""
    from cre_nlp.io import export_matrix_model, load_matrix_model
    from cre_nlp.model import ParametricModel

    own = frame.parametric([(e.id, "E") for e in frame.elements])
    col = {e.id: j for j, e in enumerate(frame.elements)}
    trip = own.triplets("K")
    parts = [(name.replace(" ", "_"), trip.matrix(own.n_dofs, select=[col[e] for e in ids]))
             for name, ids in groups.items()]
    pm = ParametricModel.from_matrices(own.K0, own.M0, parts, dof_labels=own.dof_labels,
                                       name=f"matrix model of the {frame.name}")
    with tempfile.TemporaryDirectory() as tmp:
        return load_matrix_model(export_matrix_model(pm, tmp, name="matrices"))


def structure(spec):
    """(nominal model, the frame it is or was exported from, member groups) of a structure spec."""
    base = spec.get("base_structure", spec)
    frame, groups = BUILDERS[base["type"]](base)
    if spec["type"] == "matrix model":
        return matrix_model(frame, groups), frame, groups
    return frame, frame, groups


def _structure_spec(rng):
    kind = _pick(rng, STRUCTURE_SHARES)
    large = bool(rng.random() < LARGE_SHARE)
    cap = MAX_DOFS_LARGE if large else MAX_DOFS
    makers = {"plane frame": _plane_frame_spec, "space frame": _space_frame_spec, "truss": _truss_spec}
    base_kind = kind if kind != "matrix model" else str(rng.choice(["plane frame", "space frame", "truss"],
                                                                   p=[0.5, 0.25, 0.25]))
    base = makers[base_kind](rng, large)
    if base_kind != "truss":
        base = _fit_split(base, cap)
    if kind == "matrix model":
        return {"type": "matrix model", "base_structure": base}
    return base


# ------------------------------------------------------------------ sensors and noise
def _sensors(rng, model, frame, n_modes_drawn, sparse_u, count_u, pick_u):
    """(n_modes, sensors): translational sensors at free DOFs, weighted (vertical in a space
    frame and horizontal in a truss less often)."""
    labels = [lab for lab in model.parametric().dof_labels if lab[1] in ("ux", "uy", "uz")]
    if frame.dim == 3:
        w = np.array([0.3 if d == "uz" else 1.0 for _, d in labels])
    elif "truss" in frame.name:
        w = np.array([0.5 if d == "ux" else 1.0 for _, d in labels])
    else:
        w = np.ones(len(labels))
    n_modes = int(min(n_modes_drawn, len(labels) - 1))
    lo = n_modes
    hi = min(len(labels), 4 * n_modes + 4)
    if sparse_u < 0.25:
        hi = min(hi, n_modes + 2)
    else:
        lo = min(hi, n_modes + 2)
    n = int(lo + math.floor(count_u * (hi - lo + 1))) if hi > lo else lo
    n = min(n, hi)
    order = np.argsort(-np.log(pick_u[: len(labels)]) / w)  # weighted sampling without replacement
    chosen = sorted((labels[i] for i in order[:n]), key=lambda s: (s[0], s[1]))
    return n_modes, [[int(a), str(d)] for a, d in chosen]


def _noise_spec(rng):
    kind = _pick(rng, NOISE_SHARES)
    return {"kind": kind, "freq": float(_loguniform(rng, *FREQ_STD_RANGE)),
            "shape": float(_loguniform(rng, *SHAPE_STD_RANGE)), "optimism": float(rng.uniform(*OPTIMISM_RANGE)),
            "sensor_factors": [float(v) for v in _loguniform(rng, 0.5, 2.0, 64)],
            "damping": [float(v) for v in rng.uniform(0.01, 0.02, 2)], "seed": int(rng.integers(2**31))}


# ------------------------------------------------------------------ effects
def _effect_draws(rng):
    return {"kind_u": float(rng.random()), "up": bool(rng.random() < 0.5),
            "multiple": float(_loguniform(rng, *MULTIPLE_RANGE)), "type_u": float(rng.random()),
            "place_u": [float(u) for u in rng.random(PLACE_DRAWS)]}


KINDS = {"frame": ("element", "point_mass", "support_spring", "hinge_spring"),
         "matrix model": ("substructure", "point_mass", "ground_spring")}
BENDING = {2: ("I",), 3: ("Iy", "Iz")}


def _joints(frame):
    """Nodes where elements meet at an angle (beam-to-column joints, truss joints)."""
    d = {}
    for e in frame.elements:
        a, b = (np.array(frame.nodes[n], float) for n in e.nodes)
        u = (b - a) / np.linalg.norm(b - a)
        for n in e.nodes:
            d.setdefault(n, []).append(u)
    return {n for n, us in d.items() if any(abs(float(us[0] @ v)) < 0.99 for v in us[1:])}


def _candidates(rows, kind, draw, frame):
    """The plan's rows of ``kind`` from which the place is drawn (a factor's type and a joint's
    node preferred as ``_effect_draws`` says), in a fixed order."""
    rs = [r for r in rows if r["kind"] == kind]
    if kind == "element":  # a frame's bending stiffness, a truss's axial one, preferred
        bend = [r for r in rs if r["type"] in (("A",) if "truss" in frame.name else BENDING[frame.dim])]
        rs = bend if draw["type_u"] < 0.75 and bend else [r for r in rs if r not in bend] or rs
    if kind == "hinge_spring":
        joints = _joints(frame)
        at = [r for r in rs if r["node"] in joints]
        rs = at if draw["type_u"] < 0.75 and at else rs
    return sorted(rs, key=lambda r: r["label"])


def _sized(row, draw):
    """(value, detectable, direction) of an effect at ``row`` of the size drawn, or None when its
    size is not detectable or beyond the bounds."""
    m, kind = draw["multiple"], row["kind"]
    if kind in ("element", "substructure"):
        det = row["detectable_change"] if draw["up"] else row.get("detectable_decrease")
        if det is None:
            return None
        f = 1.0 + m * det if draw["up"] else 1.0 - m * det
        ok = f <= FACTOR_UP_MAX if draw["up"] else f >= FACTOR_DOWN_MIN
        return (f, det, "up" if draw["up"] else "down") if ok else None
    det = row["detectable_change"]
    if det is None or not det > 0:
        return None
    if kind == "point_mass":
        total = det / row["relative"]  # relative = m / the structure's mass (``planning.detect.relative``)
        return (m * det, det, "added") if m * det <= MASS_MAX_SHARE * total else None
    if kind == "ground_spring":
        return (m * det, det, "added") if m * row["relative"] <= GROUND_MAX_RELATIVE else None
    return det / m, det, "softened"  # support and joint springs: m times the detectable compliance


PLACE_KEYS = ("element", "type", "node", "dof", "name")


def _effects(rows, draws, n_effects, spec, frame):
    kinds = KINDS["matrix model" if spec["type"] == "matrix model" else "frame"]
    out, taken = [], set()
    for draw in draws[:n_effects]:
        kind = kinds[int(draw["kind_u"] * len(kinds))]
        cands = _candidates(rows, kind, draw, frame)
        for u in draw["place_u"] if cands else ():
            row = cands[int(u * len(cands))]
            place = {k: row[k] for k in PLACE_KEYS if k in row and not (k == "type" and kind == "substructure")}
            key = (kind, tuple(sorted(place.items())))
            sized = _sized(row, draw)
            if key in taken or sized is None:
                continue
            taken.add(key)
            value, det, how = sized
            out.append({"kind": kind, "place": place, "label": row["label"], "value": value, "direction": how,
                        "detectable": det, "multiple": draw["multiple"], "unit": KIND_UNITS.get(kind, row["unit"])})
            break
        else:
            out.append({"kind": kind, "dropped": "no drawn place of a detectable size within the bounds"})
    return out


# ------------------------------------------------------------------ the case
def describe(seed: int, set_name: str = "", index: int = -1) -> dict:
    """The case of ``seed`` as plain values: structure, sensors, modes, noise, effects (each with
    its place, true value, the planner's detectable change and the multiple)."""
    import time

    from cre_nlp import plan

    t0 = time.perf_counter()
    rng = np.random.default_rng(seed)
    spec = _structure_spec(rng)
    n_modes_drawn = int(rng.integers(3, 9))
    sparse_u, count_u = float(rng.random()), float(rng.random())
    pick_u = rng.random(4096)
    noise = _noise_spec(rng)
    u_null, u_two = float(rng.random()), float(rng.random())
    draws = [_effect_draws(rng), _effect_draws(rng)]
    n_effects = 0 if u_null < NULL_SHARE else (2 if u_two < TWO_SHARE / (1 - NULL_SHARE) else 1)

    model, frame, _ = structure(spec)
    n_modes, sensors = _sensors(rng, model, frame, n_modes_drawn, sparse_u, count_u, pick_u)
    desc = {"set": set_name, "index": index, "seed": int(seed), "structure": spec, "kind": spec["type"],
            "dofs": int(model.parametric().n_dofs), "n_modes": n_modes, "sensors": sensors, "noise": noise,
            "effects": []}
    if n_effects:
        pl = plan(model, n_modes, noise=(noise["freq"], noise["shape"]), sensors=[tuple(s) for s in sensors],
                  level=LEVEL, power=POWER, noise_model="multiplicative" if noise["kind"] == "multiplicative"
                  else "channel")
        desc["effects"] = _effects(pl.to_dict()["planned"]["hypotheses"], draws, n_effects, spec, frame)
    desc["seconds"] = time.perf_counter() - t0
    return desc


def effects_of(desc) -> list:
    """The effects of ``desc`` that were written into the real structure (not dropped)."""
    return [e for e in desc["effects"] if "dropped" not in e]


def real_structure(desc, frame, groups):
    """The frame the test is simulated on: ``frame`` with the case's effects written in."""
    from cre_nlp.lab import Effect

    factors, masses, supports, hinges, ground = [], [], [], [], []
    for e in effects_of(desc):
        w, v = e["place"], e["value"]
        if e["kind"] == "element":
            factors.append((w["element"], w["type"], v))
        elif e["kind"] == "substructure":  # a member's stiffness: E of its elements
            factors += [(el, "E", v) for el in groups[w["name"].replace("_", " ")]]
        elif e["kind"] == "point_mass":
            masses.append((w["node"], v))
        elif e["kind"] == "support_spring":
            supports.append((w["node"], w["dof"], v))
        elif e["kind"] == "hinge_spring":
            hinges.append((w["node"], w["element"], w["dof"], v) if frame.dim == 3 else (w["node"], w["element"], v))
        elif e["kind"] == "ground_spring":
            ground.append((w["node"], w["dof"], v))
    real = Effect("hidden", desc["kind"], factors=tuple(factors), masses=tuple(masses),
                  support_springs=tuple(supports), hinges=tuple(hinges)).real(frame)
    return real.with_springs(ground) if ground else real


def _simulated(desc, real):
    """The test of ``desc``'s noise kind on the real structure (every kind but records)."""
    from cre_nlp.data import TestData, simulate_test

    nz, sensors, n = desc["noise"], [tuple(s) for s in desc["sensors"]], desc["n_modes"]
    if nz["kind"] == "multiplicative":
        return simulate_test(real, sensors, n, noise=(nz["freq"], nz["shape"]), seed=nz["seed"])
    if nz["kind"] == "optimistic":
        k = nz["optimism"]
        t = simulate_test(real, sensors, n, noise=(k * nz["freq"], k * nz["shape"]), seed=nz["seed"],
                          noise_model="channel")
        return dataclasses.replace(t, freq_std=t.freq_std / k, shape_std=t.shape_std / k,
                                   source="simulated test (stated std optimistic)")
    exact = simulate_test(real, sensors, n)
    rng = np.random.default_rng(nz["seed"])
    freq = exact.freq * (1 + nz["freq"] * rng.standard_normal(n))
    per = np.array(nz["sensor_factors"])[np.arange(len(sensors)) % 64]
    std = nz["shape"] * per[:, None] * np.abs(exact.shapes).max(axis=0)[None, :]
    shapes = exact.shapes + std * rng.standard_normal(exact.shapes.shape)
    return TestData(sensors, freq, shapes, nz["freq"] * np.abs(freq), std, source="simulated test (channel noise)")


def _identified(desc, real):
    """The test identified from ambient records of the real structure (SSI-cov)."""
    from cre_nlp import InputError
    from cre_nlp.data import exact_modes, simulate_ambient
    from cre_nlp.identify import identify
    from cre_nlp.io import load_test

    nz, sensors, n = desc["noise"], [tuple(s) for s in desc["sensors"]], desc["n_modes"]
    f, _ = exact_modes(real, sensors, n + 1)
    top = 0.5 * (f[n - 1] + f[n])
    fs = float(np.ceil(top / 0.45 * 1.25))
    duration = float(min(1500.0 / f[0], 2.0e5 / fs))
    damping = np.linspace(nz["damping"][0], max(nz["damping"]), n + 1)
    rec = simulate_ambient(real, sensors, duration, fs, damping=damping, n_modes=n + 1, noise=nz["shape"],
                           seed=nz["seed"])
    try:
        ident = identify(rec, n_modes=n, band=(0.0, top))
    except InputError as exc:  # fewer stable modes than asked for: the test gives those found, as a user's would
        if "stable ones" not in str(exc):
            raise
        ident = identify(rec, band=(0.0, top))
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "test.json"
        path.write_text(json.dumps(ident.test_dict(sensors)))
        return load_test(path)


def build(desc):
    """(nominal model, test) of the case ``desc``."""
    model, frame, groups = structure(desc["structure"])
    real = real_structure(desc, frame, groups)
    test = _identified(desc, real) if desc["noise"]["kind"] == "records" else _simulated(desc, real)
    return model, test


def case(set_name: str, index: int):
    """(description, nominal model, test) of case ``index`` of ``set_name``."""
    desc = describe(case_seed(set_name, index), set_name, index)
    model, test = build(desc)
    return desc, model, test
