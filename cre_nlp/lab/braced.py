"""A braced steel space frame given as FE matrices: 40 substructures, braces that may be missing.

The frame: ``space_building`` with 2 x 2 bays of 4 m x 3 m and 4 storeys of
3 m, HEB 260 columns and IPE 300 beams, every member one element (bases
clamped), a floor mass of ``FLOOR_MASS`` kg at every floor joint, plan
bracing in every floor bay (both diagonals, as a slab's in-plane stiffness:
the floors move as diaphragms, the low modes are the building's sway and
torsion), and one diagonal brace (a steel tube, CHS 139.7 x 8, one frame
element) in every bay of the four facades: 8 braces per storey, 32 in all.
36 free joints, 216 DOFs; 6.1, 6.8, 8.5 Hz (sway y, sway x, torsion), then
their second modes at 17.7, 19.8, 24.3 Hz.

Its matrix model (``braced_model``) is what a user with an FE code's matrices
has: a ``ParametricModel`` of 40 stiffness substructures, each a factor on
its matrix,

* ``brace_1`` ... ``brace_32``: each brace alone, storey by storey; within a
  storey the facade y = 0 (its bays along x), y = 6 m, x = 0 (its bays along
  y), x = 8 m (``brace_members``: brace -> (start joint, end joint));
* ``columns_1`` ... ``columns_4``: the nine columns of a storey;
* ``beams_1`` ... ``beams_4``: the twelve beams of a floor (above its storey) and its
  plan bracing,

and a DOF map of (node, dof) rows, so that diagnose may also put point masses
and springs to ground at its nodes.  ``BRACED_SENSORS``: ux and uy at two
opposite corners of every floor (16 horizontal sensors, the corners telling
torsion from sway); ``BRACED_MODES`` = 6.

The "real" structure (``braced_real``) lacks some braces (removed: factor 0)
and has beam-column joints released (``braced_joint``: the beam's end
rotation about its bending axis joined to the joint by a spring of
``RELEASED`` times the beam's 4 E I / L, a hinge the matrix model cannot
represent); ``braced_test`` gives its modes at the sensors.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from cre_nlp.errors import InputError
from cre_nlp.lab.structures import STEEL_3D, _space_members, space_building, space_joint
from cre_nlp.model.frame3d import Element3D

#: the braced frame: bays (n_x, n_y), storeys, bay sizes (m), storey height (m)
BRACED = {"bays": (2, 2), "storeys": 4, "bay": (4.0, 3.0), "storey": 3.0}
#: a brace's section: a steel tube CHS 139.7 x 8 (A, I about either axis, St-Venant J)
CHS140 = {"A": 33.1e-4, "Iy": 720e-8, "Iz": 720e-8, "J": 1440e-8}
#: kg at every floor joint (a slab's share)
FLOOR_MASS = 1500.0
#: a released joint's rotational spring, as a fraction of the beam's 4 E I / L
RELEASED = 1e-4
BRACED_MODES = 6


def _braces(bays, storeys):
    """(start joint, end joint, vecxz) of every brace in brace order (see the module's text)."""
    nx, ny = bays
    out = []
    for j in range(1, storeys + 1):
        for iy in (0, ny):
            out += [(space_joint(bays, ix, iy, j - 1), space_joint(bays, ix + 1, iy, j), (0.0, 1.0, 0.0))
                    for ix in range(nx)]
        for ix in (0, nx):
            out += [(space_joint(bays, ix, iy, j - 1), space_joint(bays, ix, iy + 1, j), (1.0, 0.0, 0.0))
                    for iy in range(ny)]
    return out


def brace_members(bays=BRACED["bays"], storeys=BRACED["storeys"]) -> dict:
    """{brace number (from 1): (start joint, end joint)} of the braced frame."""
    return {k + 1: (a, b) for k, (a, b, _) in enumerate(_braces(bays, storeys))}


def braced_frame(bays=BRACED["bays"], storeys=BRACED["storeys"], bay=BRACED["bay"], storey=BRACED["storey"],
                 brace=CHS140, floor_mass=FLOOR_MASS):
    """The braced frame as a ``Frame3D`` with its substructures as groups: ``brace_k`` (one
    element each), ``columns_j`` and ``beams_j`` (storey / floor j, the floor's plan bracing
    with its beams).  Elements: the members of ``space_building(split=1)`` (columns storey by
    storey, then the beams floor by floor), the plan bracing floor by floor, then the braces
    in brace order."""
    base = space_building(bays=tuple(bays), storeys=storeys, split=1, bay=tuple(bay), storey=storey,
                          name=f"braced steel space frame, {bays[0]} x {bays[1]} bays x {storeys} storeys")
    members = _space_members(tuple(bays), storeys)
    per_floor = (bays[0] + 1) * (bays[1] + 1)
    groups = {}
    for m, (a, _, kind) in enumerate(members):
        if kind == "column":
            groups.setdefault(f"columns_{a // per_floor + 1}", []).append(m + 1)
    for m, (a, _, kind) in enumerate(members):
        if kind != "column":
            groups.setdefault(f"beams_{a // per_floor}", []).append(m + 1)
    elements = list(base.elements)
    nx, ny = bays
    for j in range(1, storeys + 1):  # the floor's plan bracing (a diaphragm's in-plane stiffness), with its beams
        for ix in range(nx):
            for iy in range(ny):
                for a, b in ((space_joint(tuple(bays), ix, iy, j), space_joint(tuple(bays), ix + 1, iy + 1, j)),
                             (space_joint(tuple(bays), ix + 1, iy, j), space_joint(tuple(bays), ix, iy + 1, j))):
                    eid = len(elements) + 1
                    elements.append(Element3D(eid, (a, b), STEEL_3D["E"], STEEL_3D["G"], brace["A"], brace["Iy"],
                                              brace["Iz"], brace["J"], STEEL_3D["rho"], vecxz=(0.0, 0.0, 1.0)))
                    groups[f"beams_{j}"].append(eid)
    for k, (a, b, vec) in enumerate(_braces(tuple(bays), storeys)):
        eid = len(elements) + 1
        elements.append(Element3D(eid, (a, b), STEEL_3D["E"], STEEL_3D["G"], brace["A"], brace["Iy"], brace["Iz"],
                                  brace["J"], STEEL_3D["rho"], vecxz=vec))
        groups[f"brace_{k + 1}"] = [eid]
    floors = {nid: floor_mass for nid in base.nodes if nid >= per_floor} if floor_mass else {}
    order = [f"brace_{k + 1}" for k in range(len(_braces(tuple(bays), storeys)))]
    order += [f"columns_{j}" for j in range(1, storeys + 1)] + [f"beams_{j}" for j in range(1, storeys + 1)]
    return dataclasses.replace(base, elements=tuple(elements), point_masses=floors,
                               groups={g: tuple(groups[g]) for g in order})


def braced_model(frame=None, bounds=None):
    """The braced frame's matrix model: a ``ParametricModel`` of K0, M0 and one stiffness
    substructure per group of ``frame`` (default ``braced_frame()``), named after it, rows
    labelled (node, dof).  ``bounds``: (low, high) factor bounds of every substructure (e.g.
    (0, 10): a member that may vanish), or {name: (low, high)}; None: the strategy's."""
    from cre_nlp.model.parametric import ParametricModel

    frame = braced_frame() if frame is None else frame
    names = list(frame.groups)
    pm = frame.parametric([("group", g, "E") for g in names])
    parts = [(g, par.dK_sparse) for g, par in zip(names, pm.parameters)]
    if bounds is not None and not isinstance(bounds, dict):
        bounds = {g: tuple(bounds) for g in names}
    return ParametricModel.from_matrices(pm.K0, pm.M0, parts, dof_labels=pm.dof_labels, name=frame.name,
                                         source="braced frame", bounds=bounds)


def braced_sensors(bays=BRACED["bays"], storeys=BRACED["storeys"]) -> tuple:
    """ux, uy at the corners (0, 0) and (n_x, n_y) of every floor."""
    nx, ny = bays
    return tuple((space_joint(tuple(bays), ix, iy, j), d) for j in range(1, storeys + 1)
                 for ix, iy in ((0, 0), (nx, ny)) for d in ("ux", "uy"))


BRACED_SENSORS = braced_sensors()


def braced_joint(floor=1, bays=BRACED["bays"], storeys=BRACED["storeys"]):
    """(node, beam element) of the default released joint on ``floor``: the end at column
    line (1, 0) of the x beam from the corner (0, 0) -- its bending axis is global y."""
    if isinstance(floor, bool) or not isinstance(floor, (int, np.integer)) or not 1 <= floor <= storeys:
        raise InputError(f"braced_joint: floor must be 1..{storeys}, got {floor!r}")
    a, b = space_joint(tuple(bays), 0, 0, floor), space_joint(tuple(bays), 1, 0, floor)
    m = _space_members(tuple(bays), storeys).index((a, b, "beam_x"))
    return b, m + 1


def braced_real(removed=(), released=(), frame=None):
    """The "real" braced frame as matrices (a ``ParametricModel`` whose nominal is the real
    structure, its substructures as in ``braced_model``): the braces ``removed`` (numbers,
    ``brace_members``) at stiffness factor 0 (their mass kept: the model's substructure
    factor 0 is then exact) and the beam-column joints ``released`` ((node, beam element)
    pairs, e.g. ``braced_joint()``) hinged about the beam's bending axis, held by
    ``RELEASED`` times the beam's 4 E I / L (the hinge's rotation a DOF of its own)."""
    frame = braced_frame() if frame is None else frame
    names = list(frame.groups)
    n_braces = sum(g.startswith("brace_") for g in names)
    for k in removed:
        if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or not 1 <= k <= n_braces:
            raise InputError(f"braced_real: brace {k!r} is not a brace number (1..{n_braces})")
    by_id = {e.id: e for e in frame.elements}
    hinges = []
    for item in released:
        node, eid = item if len(item) == 2 else (None, None)
        e = by_id.get(eid)
        if e is None or node not in e.nodes:
            raise InputError(f"braced_real: a released joint is (node, beam element) with the beam ending at the "
                             f"node, got {item!r}")
        xa, xb = (np.asarray(frame.nodes[n], float) for n in e.nodes)
        length = float(np.linalg.norm(xb - xa))
        axis = "ry" if abs(xb[0] - xa[0]) > 0.5 * length else "rx"  # a beam along x bends about y, along y about x
        hinges.append((node, eid, axis, RELEASED * 4 * e.E * e.Iy / length))
    real = dataclasses.replace(frame.with_hinges(hinges) if hinges else frame, name=frame.name + " (real)")
    pm = real.parametric([("group", g, "E") for g in names])
    p = np.zeros(pm.n_params)
    gone = [names.index(f"brace_{k}") for k in removed]
    p[gone] = -1.0
    return pm.rebased(p, gone)[0]


def braced_test(removed=(), released=(), noise=(0.0, 0.0), seed=0, stated=True, n_modes=BRACED_MODES, frame=None,
                sensors=BRACED_SENSORS):
    """The "measured" modes of ``braced_real(removed, released, frame)`` at ``sensors``:
    frequencies times 1 + z f_std, shapes plus additive channel noise (``simulate_test``'s
    "channel" model); ``stated``: the std kept in the test, else dropped (a test without std)."""
    from cre_nlp.data.simulate import simulate_test
    from cre_nlp.data.testdata import TestData

    t = simulate_test(braced_real(removed, released, frame), sensors=list(sensors), n_modes=n_modes, noise=noise,
                      seed=seed, noise_model="channel")
    if stated:
        return t
    return TestData(t.sensors, t.freq, t.shapes, source=t.source)
