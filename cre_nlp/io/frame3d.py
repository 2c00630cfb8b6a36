"""Reading and writing 3D space-frame models (``cre_nlp.model.frame3d.Frame3D``) as JSON (SI units).

Model file (``"dim": 3``; the 2D format of ``cre_nlp.io.models`` has no ``dim``)::

    {"dim": 3, "name": "...", "mass": "lumped" | "consistent",
     "rotary_inertia": true,                          (optional, lumped mass only)
     "nodes": [{"id": 1, "x": 0.0, "y": 0.0, "z": 0.0}, ...],
     "materials": {"steel": {"E": 2.1e11, "G": 8.1e10, "rho": 7850}},   (G or "nu", not both)
     "sections": {"col": {"A": 1e-2, "Iy": 1e-4, "Iz": 2e-4, "J": 1e-5, "Ip": 3e-4}},  (Ip optional)
     "elements": [{"id": 1, "nodes": [1, 2], "material": "steel", "section": "col",
                   "orientation": [0, 0, 1]}, ...],  (optional: vecxz, see cre_nlp.model.frame3d)
     "supports": [{"node": 1, "dofs": ["ux", "uy", "uz", "rx", "ry", "rz"]}],
     "point_masses": [{"node": 5, "m": 120.0, "Ix": 0, "Iy": 0, "Iz": 0}],  (optional; I's optional, kg m^2)
     "springs": [{"node": 1, "dof": "ry", "k": 1e7}],          (optional, any of the six dofs)
     "hinges": [{"node": 3, "element": 7, "dof": "ry", "k": 1e6}],  (optional: semi-rigid joint, N m/rad)
     "parameters": ...}                               (optional; not read here: returned as is)

With ``"nu"`` the shear modulus is G = E / (2 (1 + nu)), -1 < nu <= 0.5.
Every object may also hold a ``"comment"`` key, which is ignored.  Anything
wrong raises ``InputError`` with a one-line message naming the file, the item
and the problem; values must be admissible (``cre_nlp.model.frame3d.PROPERTY_LIMITS_3D``
and the ratios of ``cre_nlp.model.frame2d``).  Floats are written with ``repr``
precision, so a saved model loads back exactly.
"""
from __future__ import annotations

from cre_nlp.model.frame3d import DOF_NAMES_3D, ROTATIONS_3D, Element3D, Frame3D, property_problem_3d
from cre_nlp.io.jsonfile import Checker as _Checker
from cre_nlp.io.jsonfile import describe as _describe
from cre_nlp.io.jsonfile import element_item, frame_header, node_item, property_table, support_items
from cre_nlp.io.jsonfile import known as _known
from cre_nlp.io.jsonfile import plain_int as _plain_int

__all__ = ["frame3d_from_dict", "frame3d_to_dict"]

_REQUIRED = ("dim", "mass", "nodes", "materials", "sections", "elements", "supports")
_OPTIONAL = ("name", "rotary_inertia", "point_masses", "springs", "hinges", "parameters")


def _dof(ck, v, where, choices=DOF_NAMES_3D):
    if not isinstance(v, str) or v not in choices:
        ck.fail(where, f"unknown dof {_describe(v)}; choose from {', '.join(choices)}")
    return v


def _materials(ck, data):
    out = {}
    for nm, m in property_table(ck, data, "materials", ("E", "rho"), ("G", "nu")).items():
        where = f"material {nm!r}"
        if ("G" in m) == ("nu" in m):
            ck.fail(where, "give the shear modulus G or Poisson's ratio nu (one of them)")
        if "nu" in m:
            nu = m.pop("nu")
            if not -1 < nu <= 0.5:
                ck.bad(f"{where}: nu", f"= {nu:.6g} is outside the admissible -1 < nu <= 0.5")
            m["G"] = m["E"] / (2 * (1 + nu))
        for f, v in m.items():
            problem = property_problem_3d(f, v)
            if problem:
                ck.fail(where, problem)
        out[nm] = m
    return out


def _sections(ck, data):
    out = property_table(ck, data, "sections", ("A", "Iy", "Iz", "J"), ("Ip",))
    for nm, s in out.items():
        for f, v in s.items():
            problem = property_problem_3d(f, v)
            if problem:
                ck.fail(f"section {nm!r}", problem)
    return out


def frame3d_from_dict(data, source="model", default_name="frame"):
    """``(Frame3D, parameters)`` from the parsed JSON structure of a 3D model file;
    ``parameters`` is ``data["parameters"]`` unread (None when absent)."""
    ck = _Checker(source)
    ck.obj(data, "", _REQUIRED, _OPTIONAL)
    dim = data["dim"]
    if isinstance(dim, bool) or dim != 3:
        ck.bad("dim", f"must be 3 for a space frame, got {_describe(dim)}")

    name, mass, rotary = frame_header(ck, data, default_name)

    # nodes
    nodes = {}
    for k, item in enumerate(ck.lst(data["nodes"], "nodes", nonempty=True)):
        where = f"nodes[{k}]"
        ck.obj(item, where, ("id", "x", "y", "z"))
        nid = ck.integer(item["id"], f"{where}: id")
        if nid in nodes:
            ck.fail("nodes", f"duplicate node id {nid}")
        nodes[nid] = tuple(ck.number(item[a], f"node {nid}: {a}") for a in "xyz")

    materials = _materials(ck, data)
    sections = _sections(ck, data)

    # elements
    elements = []
    seen = set()
    for k, item in enumerate(ck.lst(data["elements"], "elements", nonempty=True)):
        eid, ends, mat, sec = element_item(ck, item, k, nodes, materials, sections, seen, ("orientation",))
        where = f"element {eid}"
        vecxz = None
        if "orientation" in item:
            vecxz = tuple(ck.numbers(item["orientation"], f"{where}: orientation", 3, "values",
                                     "an orientation vector has 3 (x, y, z)"))
            if not any(vecxz):
                ck.bad(f"{where}: orientation", "is the zero vector; give a vector in the local x-z plane")
        m, s = materials[mat], sections[sec]
        elements.append(Element3D(eid, ends, m["E"], m["G"], s["A"], s["Iy"], s["Iz"], s["J"], m["rho"],
                                  vecxz=vecxz, Ip=s.get("Ip")))

    supports = support_items(ck, data["supports"], nodes, DOF_NAMES_3D)

    # point masses (several on one node add up)
    point_masses = {}
    for k, item in enumerate(ck.lst(data.get("point_masses", []), "point_masses")):
        where = f"point_masses[{k}]"
        ck.obj(item, where, ("node", "m"), ("Ix", "Iy", "Iz"))
        nid = node_item(ck, item, where, nodes)
        where = f"point mass at node {nid}"
        vals = [ck.number(item.get(f, 0.0), f"{where}: {f}", nonnegative=True) for f in ("m", "Ix", "Iy", "Iz")]
        old = point_masses.get(nid, (0.0, 0.0, 0.0, 0.0))
        point_masses[nid] = tuple(a + b for a, b in zip(old, vals))
    point_masses = {n: (v if any(v[1:]) else v[0]) for n, v in point_masses.items()}

    # springs to ground
    springs = []
    for k, item in enumerate(ck.lst(data.get("springs", []), "springs")):
        where = f"springs[{k}]"
        ck.obj(item, where, ("node", "dof", "k"))
        nid = node_item(ck, item, where, nodes)
        where = f"spring at node {nid}"
        d = _dof(ck, item["dof"], where)
        if d in supports.get(nid, ()):
            ck.fail(f"{where} {d}", "that dof is fixed by a support")
        springs.append((nid, d, ck.number(item["k"], f"{where} {d}: k", positive=True)))

    # hinges: semi-rigid connection of an element's end rotation about a global axis to its node
    hinges = []
    element_nodes = {e.id: e.nodes for e in elements}
    for k, item in enumerate(ck.lst(data.get("hinges", []), "hinges")):
        where = f"hinges[{k}]"
        ck.obj(item, where, ("node", "element", "dof", "k"))
        nid = ck.integer(item["node"], f"{where}: node")
        eid = ck.integer(item["element"], f"{where}: element")
        if nid not in nodes:
            ck.fail(where, f"unknown node {nid}; known: {_known(nodes)}")
        if eid not in element_nodes:
            ck.fail(where, f"unknown element {eid}; known: {_known(sorted(element_nodes))}")
        where = f"hinge at node {nid}, element {eid}"
        if nid not in element_nodes[eid]:
            ck.fail(where, f"element {eid} does not end at node {nid}")
        d = item["dof"]
        if not isinstance(d, str) or d not in ROTATIONS_3D:
            ck.fail(where, f"dof {_describe(d)} is not a rotation; choose from {', '.join(ROTATIONS_3D)}")
        if (nid, eid, d) in {h[:3] for h in hinges}:
            ck.fail(f"{where} {d}", "listed twice")
        hinges.append((nid, eid, d, ck.number(item["k"], f"{where} {d}: k", positive=True)))

    # nodes on no element: their free dofs have no stiffness
    connected = {n for e in elements for n in e.nodes}
    sprung = {(n, d) for n, d, _ in springs}
    for nid in nodes:
        if nid not in connected:
            loose = [d for d in DOF_NAMES_3D if d not in supports.get(nid, ()) and (nid, d) not in sprung]
            if loose:
                ck.bad(f"node {nid}", f"is on no element and its {', '.join(loose)} "
                                       f"{'is' if len(loose) == 1 else 'are'} neither supported nor on a "
                                       f"spring, so the stiffness matrix would be singular")

    frame = Frame3D(nodes=nodes, elements=tuple(elements), supports=supports, point_masses=point_masses,
                    springs=tuple(springs), hinges=tuple(hinges), mass=mass, rotary_inertia=rotary, name=name,
                    source=source)
    return frame, data.get("parameters")


def frame3d_to_dict(frame):
    """The JSON structure of a 3D model file (see ``frame3d_from_dict``).

    Materials and sections are deduplicated: elements with equal (E, G, rho)
    share a material ``m1``, ``m2``, ... and equal (A, Iy, Iz, J, Ip) a
    section ``s1``, ...; G is written (not nu), so the model loads back exactly.
    """
    src = frame.source
    materials, sections = {}, {}
    mat_of, sec_of = {}, {}
    elements = []
    for e in frame.elements:
        mkey = (float(e.E), float(e.G), float(e.rho))
        skey = (float(e.A), float(e.Iy), float(e.Iz), float(e.J), None if e.Ip is None else float(e.Ip))
        if mkey not in mat_of:
            mat_of[mkey] = f"m{len(mat_of) + 1}"
            materials[mat_of[mkey]] = dict(zip(("E", "G", "rho"), mkey))
        if skey not in sec_of:
            sec_of[skey] = f"s{len(sec_of) + 1}"
            sections[sec_of[skey]] = {f: v for f, v in zip(("A", "Iy", "Iz", "J", "Ip"), skey) if v is not None}
        item = {"id": _plain_int(e.id, "element id", src),
                "nodes": [_plain_int(n, "node id", src) for n in e.nodes],
                "material": mat_of[mkey], "section": sec_of[skey]}
        if e.vecxz is not None:
            item["orientation"] = [float(v) for v in e.vecxz]
        elements.append(item)
    out = {"dim": 3, "name": str(frame.name), "mass": frame.mass}
    if frame.mass == "lumped":
        out["rotary_inertia"] = bool(frame.rotary_inertia)
    out["nodes"] = [{"id": _plain_int(n, "node id", src), "x": float(x), "y": float(y), "z": float(z)}
                    for n, (x, y, z) in frame.nodes.items()]
    out["materials"] = materials
    out["sections"] = sections
    out["elements"] = elements
    out["supports"] = [{"node": _plain_int(n, "node id", src), "dofs": [str(d) for d in dofs]}
                       for n, dofs in frame.supports.items() if len(dofs)]
    if frame.point_masses:
        pms = []
        for n in frame.point_masses:
            m, ix, iy, iz = frame.point_mass(n)
            item = {"node": _plain_int(n, "node id", src), "m": m}
            if ix or iy or iz:
                item.update({"Ix": ix, "Iy": iy, "Iz": iz})
            pms.append(item)
        out["point_masses"] = pms
    if frame.springs:
        out["springs"] = [{"node": _plain_int(n, "node id", src), "dof": str(d), "k": float(k)}
                          for n, d, k in frame.springs]
    if frame.hinges:
        out["hinges"] = [{"node": _plain_int(n, "node id", src), "element": _plain_int(e, "element id", src),
                          "dof": str(d), "k": float(k)} for n, e, d, k in frame.hinges]
    return out
