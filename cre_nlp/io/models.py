"""Reading and writing model files as JSON (SI units): plane and space frames on one parser.

Plane frame file (no ``"dim"``, or ``"dim": 2``)::

    {"name": "...", "mass": "lumped" | "consistent",
     "rotary_inertia": true,                         (optional, lumped mass only)
     "nodes": [{"id": 0, "x": 0.0, "y": 0.0}, ...],
     "materials": {"steel": {"E": 2e11, "rho": 7800}},
     "sections": {"bar": {"A": 1e-4, "I": 8.33e-10}},
     "elements": [{"id": 1, "nodes": [0, 1], "material": "steel", "section": "bar"}, ...],
     "supports": [{"node": 0, "dofs": ["ux", "uy", "rz"]}],
     "point_masses": [{"node": 5, "m": 0.1}],       (optional)
     "springs": [{"node": 0, "dof": "rz", "k": 1e4}],  (optional)
     "hinges": [{"node": 6, "element": 7, "k": 2e3}],  (optional: flexible joint, N m/rad)
     "parameters": [{"element": 8, "type": "I"}, ...]  (optional)}

Space frame file (``"dim": 3``; ``cre_nlp.model.frame3d``), the same keys with::

     "nodes": [{"id": 1, "x": 0.0, "y": 0.0, "z": 0.0}, ...],
     "materials": {"steel": {"E": 2.1e11, "G": 8.1e10, "rho": 7850}},   (G or "nu", not both)
     "sections": {"col": {"A": 1e-2, "Iy": 1e-4, "Iz": 2e-4, "J": 1e-5, "Ip": 3e-4}},  (Ip optional)
     "elements": [{"id": 1, "nodes": [1, 2], "material": "steel", "section": "col",
                   "orientation": [0, 0, 1]}, ...],  (optional: vecxz, see cre_nlp.model.frame3d)
     "supports": [{"node": 1, "dofs": ["ux", "uy", "uz", "rx", "ry", "rz"]}],
     "point_masses": [{"node": 5, "m": 120.0, "Ix": 0, "Iy": 0, "Iz": 0}],  (I's optional, kg m^2)
     "springs": [{"node": 1, "dof": "ry", "k": 1e7}],          (any of the six dofs)
     "hinges": [{"node": 3, "element": 7, "dof": "ry", "k": 1e6}],  (semi-rigid joint, N m/rad)
     "parameters": [{"element": 8, "type": "Iz"}, ...]

With ``"nu"`` the shear modulus is G = E / (2 (1 + nu)), -1 < nu <= 0.5.  What
differs between the dimensions is a small table (``PLANE``, ``SPACE``) and the
readers of materials, elements and point masses it names; the rest is read
once for both.  A file with a ``"matrices"`` object holds FE matrices from
another code (``cre_nlp.io.matrices``); ``load_model`` reads any of them.

Every object may also hold a ``"comment"`` key, which is ignored.  Anything
wrong in a file raises ``InputError`` with a one-line message naming the file,
the item and the problem.  Values must also be admissible, as
``cre_nlp.model.frame.PROPERTY_LIMITS`` and the ratios after it state; integer
literals longer than ``cre_nlp.io.jsonfile.MAX_INTEGER_DIGITS`` and ids longer
than ``MAX_ID_DIGITS`` are refused unconverted.  Floats are written with ``repr``
precision, so a saved model loads back exactly.  Test files are
``cre_nlp.io.testfiles``'.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from cre_nlp.errors import InputError
from cre_nlp.io.jsonfile import Checker as _Checker
from cre_nlp.io.jsonfile import describe as _describe
from cre_nlp.io.jsonfile import (
    element_item,
    frame_header,
    node_item,
    property_table,
    support_items,
)
from cre_nlp.io.jsonfile import known as _known
from cre_nlp.io.jsonfile import plain_int as _plain_int
from cre_nlp.io.jsonfile import read_json as _read_json
from cre_nlp.io.jsonfile import write_json as _write_json
from cre_nlp.model.frame import PROPERTY_LIMITS, property_problem
from cre_nlp.model.frame2d import DOF_NAMES, ELEMENT_PARAMETER_TYPES, Element, Frame2D
from cre_nlp.model.frame3d import (
    DOF_NAMES_3D,
    ELEMENT_TYPES_3D,
    PROPERTY_LIMITS_3D,
    ROTATIONS_3D,
    Element3D,
    Frame3D,
)

__all__ = ["load_model", "model_from_dict", "model_to_dict", "parameters_to_list", "save_model"]

_REQUIRED = ("mass", "nodes", "materials", "sections", "elements", "supports")
_OPTIONAL = ("name", "rotary_inertia", "point_masses", "springs", "hinges", "parameters")


# --------------------------------------------------------------------------
# What differs between plane and space frames
# --------------------------------------------------------------------------
def _plane_element(ck, item, eid, ends, m, s):
    return Element(eid, ends, m["E"], s["A"], s["I"], m["rho"])


def _space_element(ck, item, eid, ends, m, s):
    where = f"element {eid}"
    vecxz = None
    if "orientation" in item:
        vecxz = tuple(ck.numbers(item["orientation"], f"{where}: orientation", 3, "values",
                                 "an orientation vector has 3 (x, y, z)"))
        if not any(vecxz):
            ck.bad(f"{where}: orientation", "is the zero vector; give a vector in the local x-z plane")
    return Element3D(eid, ends, m["E"], m["G"], s["A"], s["Iy"], s["Iz"], s["J"], m["rho"],
                     vecxz=vecxz, Ip=s.get("Ip"))


def _shear_modulus(ck, where, m):
    """A space frame's material with its shear modulus G, given or from Poisson's ratio nu."""
    if ("G" in m) == ("nu" in m):
        ck.fail(where, "give the shear modulus G or Poisson's ratio nu (one of them)")
    if "nu" in m:
        nu = m.pop("nu")
        if not -1 < nu <= 0.5:
            ck.bad(f"{where}: nu", f"= {nu:.6g} is outside the admissible -1 < nu <= 0.5")
        m["G"] = m["E"] / (2 * (1 + nu))
    return m


def _plane_mass(ck, item, where, old):
    return (old or 0.0) + ck.number(item["m"], f"{where}: m", nonnegative=True)


def _space_mass(ck, item, where, old):
    vals = [ck.number(item.get(f, 0.0), f"{where}: {f}", nonnegative=True) for f in ("m", "Ix", "Iy", "Iz")]
    return tuple(a + b for a, b in zip(old or (0.0, 0.0, 0.0, 0.0), vals))


@dataclass(frozen=True)
class Dimension:
    """What a model file of one dimension holds: its keys, DOFs, properties and builders."""

    dim: int
    frame: type
    required: tuple
    optional: tuple
    axes: str
    dofs: tuple
    rotations: tuple
    types: tuple
    material: tuple  # (required, optional) fields of a material
    section: tuple  # (required, optional) fields of a section
    element_keys: tuple  # optional keys of an element
    mass_keys: tuple  # optional keys of a point mass
    limits: dict
    element: Callable
    point_mass: Callable


PLANE = Dimension(2, Frame2D, _REQUIRED, _OPTIONAL + ("dim",), "xy", DOF_NAMES, ("rz",), ELEMENT_PARAMETER_TYPES,
                  (("E", "rho"), ()), (("A", "I"), ()), (), (), PROPERTY_LIMITS, _plane_element, _plane_mass)
SPACE = Dimension(3, Frame3D, ("dim",) + _REQUIRED, _OPTIONAL, "xyz", DOF_NAMES_3D, ROTATIONS_3D, ELEMENT_TYPES_3D,
                  (("E", "rho"), ("G", "nu")), (("A", "Iy", "Iz", "J"), ("Ip",)), ("orientation",),
                  ("Ix", "Iy", "Iz"), PROPERTY_LIMITS_3D, _space_element, _space_mass)


# --------------------------------------------------------------------------
# Reading
# --------------------------------------------------------------------------
def load_model(path) -> tuple:
    """Read a model file: ``(model, candidates)``.

    A plane frame (``Frame2D``) or a space frame (``"dim": 3``, ``Frame3D``),
    with ``candidates`` the list of parameter keys from ``"parameters"``, or
    None when the file has none (then the default, every element's I and A in
    a plane frame).  A file with a ``"matrices"`` object holds FE matrices from
    another code (``cre_nlp.io.matrices``): ``(ParametricModel, None)``.
    """
    data, name = _read_json(path)
    if isinstance(data, dict) and "matrices" in data:  # FE matrices from another code
        from cre_nlp.io.matrices import matrix_model_from_dict

        ck = _Checker(name)
        ck.obj(data, "", ("matrices",), ("name",))
        model_name = ck.string(data["name"], "name") if "name" in data else Path(path).stem
        return matrix_model_from_dict(data["matrices"], Path(path).parent, source=name, name=model_name), None
    return model_from_dict(data, source=name, default_name=Path(path).stem)


def model_from_dict(data, source: str = "model", default_name: str = "frame") -> tuple:
    """``(Frame2D, candidates)`` from the parsed JSON structure of a model file;
    ``(Frame3D, candidates)`` for a space frame (``"dim": 3``)."""
    spec = PLANE
    if isinstance(data, dict) and "dim" in data and data["dim"] != 2:
        if isinstance(data["dim"], bool) or data["dim"] not in (2, 3):
            _Checker(source).bad("dim", f"must be 2 (a plane frame) or 3 (a space frame), got {_describe(data['dim'])}")
        spec = SPACE
    ck = _Checker(source)
    ck.obj(data, "", spec.required, spec.optional)
    name, mass, rotary = frame_header(ck, data, default_name)
    nodes = _nodes(ck, data, spec.axes)
    materials = _table(ck, data, "materials", spec)
    sections = _table(ck, data, "sections", spec)
    elements = []
    seen = set()
    for k, item in enumerate(ck.lst(data["elements"], "elements", nonempty=True)):
        eid, ends, mat, sec = element_item(ck, item, k, nodes, materials, sections, seen, spec.element_keys)
        elements.append(spec.element(ck, item, eid, ends, materials[mat], sections[sec]))
    supports = support_items(ck, data["supports"], nodes, spec.dofs)
    point_masses = _point_masses(ck, data, nodes, spec)
    springs = _springs(ck, data, nodes, supports, spec)
    hinges = _hinges(ck, data, nodes, {e.id: e.nodes for e in elements}, spec)
    _check_loose_nodes(ck, nodes, elements, supports, springs, spec)
    candidates, groups, bounds = None, {}, {}
    if "parameters" in data:
        candidates, groups, bounds = _parse_parameters(ck, data["parameters"], seen, spec.types)
    frame = spec.frame(nodes=nodes, elements=tuple(elements), supports=supports, point_masses=point_masses,
                       springs=tuple(springs), hinges=tuple(hinges), mass=mass, rotary_inertia=rotary, name=name,
                       source=source, groups=groups, bounds=bounds)
    return frame, candidates


def _nodes(ck, data, axes):
    nodes = {}
    for k, item in enumerate(ck.lst(data["nodes"], "nodes", nonempty=True)):
        where = f"nodes[{k}]"
        ck.obj(item, where, ("id",) + tuple(axes))
        nid = ck.integer(item["id"], f"{where}: id")
        if nid in nodes:
            ck.fail("nodes", f"duplicate node id {nid}")
        nodes[nid] = tuple(ck.number(item[a], f"node {nid}: {a}") for a in axes)
    return nodes


def _table(ck, data, key, spec):
    """The ``materials`` or ``sections`` table, each value admissible (a space frame's
    materials with their shear modulus)."""
    required, optional = spec.material if key == "materials" else spec.section
    out = {}
    for nm, props in property_table(ck, data, key, required, optional).items():
        where = f"{key[:-1]} {nm!r}"
        if key == "materials" and spec is SPACE:
            props = _shear_modulus(ck, where, props)
        for f, v in props.items():
            problem = property_problem(f, v, spec.limits)
            if problem:
                ck.fail(where, problem)
        out[nm] = props
    return out


def _point_masses(ck, data, nodes, spec):
    """{node: mass} (several on one node add up); a space frame's (m, Ix, Iy, Iz) where it has rotary
    inertia."""
    point_masses = {}
    for k, item in enumerate(ck.lst(data.get("point_masses", []), "point_masses")):
        where = f"point_masses[{k}]"
        ck.obj(item, where, ("node", "m"), spec.mass_keys)
        nid = node_item(ck, item, where, nodes)
        point_masses[nid] = spec.point_mass(ck, item, f"point mass at node {nid}", point_masses.get(nid))
    if spec is SPACE:
        point_masses = {n: (v if any(v[1:]) else v[0]) for n, v in point_masses.items()}
    return point_masses


def _springs(ck, data, nodes, supports, spec):
    springs = []
    for k, item in enumerate(ck.lst(data.get("springs", []), "springs")):
        where = f"springs[{k}]"
        ck.obj(item, where, ("node", "dof", "k"))
        nid = node_item(ck, item, where, nodes)
        where = f"spring at node {nid}"
        d = ck.dof(item["dof"], where, names=spec.dofs)
        if d in supports.get(nid, ()):
            ck.fail(f"{where} {d}", "that dof is fixed by a support")
        springs.append((nid, d, ck.number(item["k"], f"{where} {d}: k", positive=True)))
    return springs


def _hinges(ck, data, nodes, element_nodes, spec):
    """Flexible connections of an element's end rotation to its node: (node, element, k) in a
    plane frame, (node, element, dof, k) about a global axis in a space frame."""
    hinges, listed = [], set()
    axis = spec is SPACE
    for k, item in enumerate(ck.lst(data.get("hinges", []), "hinges")):
        where = f"hinges[{k}]"
        ck.obj(item, where, ("node", "element", "dof", "k") if axis else ("node", "element", "k"))
        nid = ck.integer(item["node"], f"{where}: node")
        eid = ck.integer(item["element"], f"{where}: element")
        if nid not in nodes:
            ck.fail(where, f"unknown node {nid}; known: {_known(nodes)}")
        if eid not in element_nodes:
            ck.fail(where, f"unknown element {eid}; known: {_known(sorted(element_nodes))}")
        where = f"hinge at node {nid}, element {eid}"
        if nid not in element_nodes[eid]:
            ck.fail(where, f"element {eid} does not end at node {nid}")
        d = item["dof"] if axis else spec.rotations[0]
        if not isinstance(d, str) or d not in spec.rotations:
            ck.fail(where, f"dof {_describe(d)} is not a rotation; choose from {', '.join(spec.rotations)}")
        about = f" {d}" if axis else ""
        if (nid, eid, d) in listed:
            ck.fail(f"{where}{about}", "listed twice")
        listed.add((nid, eid, d))
        kval = ck.number(item["k"], f"{where}{about}: k", positive=True)
        hinges.append((nid, eid, d, kval) if axis else (nid, eid, kval))
    return hinges


def _check_loose_nodes(ck, nodes, elements, supports, springs, spec):
    """Nodes on no element: their free dofs have no stiffness."""
    connected = {n for e in elements for n in e.nodes}
    sprung = {(n, d) for n, d, _ in springs}
    for nid in nodes:
        if nid not in connected:
            loose = [d for d in spec.dofs if d not in supports.get(nid, ()) and (nid, d) not in sprung]
            if loose:
                ck.bad(f"node {nid}", f"is on no element and its {', '.join(loose)} "
                                       f"{'is' if len(loose) == 1 else 'are'} neither supported nor on a "
                                       f"spring, so the stiffness matrix would be singular")


def _parse_parameters(ck, items, element_ids, types):
    """``(candidates, groups, bounds)`` from a model file's ``"parameters"`` list.

    An item is ``{"element": 8, "type": "I"}`` or a group, one factor on the
    property of all its elements: ``{"group": "deck", "elements": [1, 2, 3],
    "type": "E"}``; either may carry ``"bounds": [low, high]`` (factors,
    0 <= low < 1 < high).  A group named in several items (one per type)
    lists the same elements each time, or lists them once."""
    ck.lst(items, "parameters")
    if not items:
        ck.bad("parameters", "is an empty list; leave the key out to use the default "
                              "(every element's I and A)")
    out, groups, bounds = [], {}, {}
    for k, item in enumerate(items):
        where = f"parameters[{k}]"
        if isinstance(item, dict) and "group" in item:
            what, key = _group_item(ck, item, where, element_ids, groups)
        else:
            what, key = _element_parameter(ck, item, where, element_ids, types)
        typ = item["type"]
        if not isinstance(typ, str) or typ not in types:
            ck.fail(where, f"unknown parameter type {_describe(typ)} for {what}; choose from {', '.join(types)}")
        if key in out:
            ck.fail(where, f"parameter {typ} of {what} is listed twice")
        if "bounds" in item:
            b = ck.lst(item["bounds"], f"{where}: bounds")
            b = tuple(ck.number(v, f"{where}: bounds") for v in b)
            if len(b) != 2 or not (0 <= b[0] < 1 < b[1]):
                ck.bad(f"{what}: bounds", f"must be [low, high] factors with 0 <= low < 1 < high, got {list(b)}")
            bounds[key] = b
        out.append(key)
    return out, groups, bounds


def _group_item(ck, item, where, element_ids, groups):
    """(what, key) of a group parameter item; its elements recorded in ``groups``."""
    ck.obj(item, where, ("group", "type"), ("elements", "bounds"))
    name = ck.string(item["group"], f"{where}: group")
    if "elements" in item:
        ids = ck.lst(item["elements"], f"{where}: elements", nonempty=True)
        ids = tuple(ck.integer(e, f"{where}: elements") for e in ids)
        for eid in ids:
            if eid not in element_ids:
                ck.fail(f"group {name!r}", f"unknown element {eid}; known: {_known(sorted(element_ids))}")
        if len(set(ids)) != len(ids):
            ck.fail(f"group {name!r}", "an element is listed twice")
        if name in groups and groups[name] != ids:
            ck.fail(f"group {name!r}", "is listed again with other elements")
        groups[name] = ids
    elif name not in groups:
        ck.fail(f"group {name!r}", "needs \"elements\": a list of element ids (in its first item)")
    return f"group {name!r}", ("group", name, item["type"])


def _element_parameter(ck, item, where, element_ids, types):
    """(what, key) of an element parameter item."""
    ck.obj(item, where, ("element", "type"), ("bounds",))
    eid = ck.integer(item["element"], f"{where}: element")
    typ = item["type"]
    if not isinstance(typ, str) or typ not in types:
        ck.fail(where, f"unknown parameter type {_describe(typ)} for element {eid}; "
                       f"choose from {', '.join(types)}")
    if eid not in element_ids:
        ck.fail(where, f"parameter {typ} on unknown element {eid}; "
                       f"known: {_known(sorted(element_ids))}")
    return f"element {eid}", (eid, item["type"])


# --------------------------------------------------------------------------
# Writing
# --------------------------------------------------------------------------
def model_to_dict(frame, candidates=None) -> dict:
    """The JSON structure of a model file (see ``load_model``); a space frame's
    (``Frame3D``) with ``"dim": 3``.

    Materials and sections are deduplicated: elements with equal (E, rho) --
    (E, G, rho) in a space frame -- share a material ``m1``, ``m2``, ... and
    equal (A, I) -- (A, Iy, Iz, J, Ip) -- a section ``s1``, ...; a space
    frame's G is written (not nu), so the model loads back exactly.
    """
    space = getattr(frame, "dim", 2) == 3
    src = frame.source
    mat_fields = ("E", "G", "rho") if space else ("E", "rho")
    sec_fields = ("A", "Iy", "Iz", "J", "Ip") if space else ("A", "I")
    materials, sections = {}, {}
    mat_of, sec_of = {}, {}
    elements = []
    for e in frame.elements:
        mkey = tuple(float(getattr(e, f)) for f in mat_fields)
        skey = tuple(None if getattr(e, f) is None else float(getattr(e, f)) for f in sec_fields)
        if mkey not in mat_of:
            mat_of[mkey] = f"m{len(mat_of) + 1}"
            materials[mat_of[mkey]] = dict(zip(mat_fields, mkey))
        if skey not in sec_of:
            sec_of[skey] = f"s{len(sec_of) + 1}"
            sections[sec_of[skey]] = {f: v for f, v in zip(sec_fields, skey) if v is not None}
        item = {"id": _plain_int(e.id, "element id", src),
                "nodes": [_plain_int(n, "node id", src) for n in e.nodes],
                "material": mat_of[mkey], "section": sec_of[skey]}
        if space and e.vecxz is not None:
            item["orientation"] = [float(v) for v in e.vecxz]
        elements.append(item)
    out = {"dim": 3} if space else {}
    out.update({"name": str(frame.name), "mass": frame.mass})
    if frame.mass == "lumped":
        out["rotary_inertia"] = bool(frame.rotary_inertia)
    axes = "xyz" if space else "xy"
    out["nodes"] = [{"id": _plain_int(n, "node id", src), **{a: float(v) for a, v in zip(axes, xyz)}}
                    for n, xyz in frame.nodes.items()]
    out["materials"] = materials
    out["sections"] = sections
    out["elements"] = elements
    out["supports"] = [{"node": _plain_int(n, "node id", src), "dofs": [str(d) for d in dofs]}
                       for n, dofs in frame.supports.items() if len(dofs)]
    _attachments_to_dict(frame, out)
    if candidates is not None:
        out["parameters"] = parameters_to_list(frame, candidates)
    return out


def _attachments_to_dict(frame, out):
    """The point masses, springs and hinges of ``frame`` into the model file structure ``out``."""
    src = frame.source
    if frame.point_masses:
        pms = []
        for n, m in frame.point_masses.items():
            item = {"node": _plain_int(n, "node id", src)}
            if frame.dim == 3:
                m, ix, iy, iz = frame.point_mass(n)
                item["m"] = m
                if ix or iy or iz:
                    item.update({"Ix": ix, "Iy": iy, "Iz": iz})
            else:
                item["m"] = float(m)
            pms.append(item)
        out["point_masses"] = pms
    if frame.springs:
        out["springs"] = [{"node": _plain_int(n, "node id", src), "dof": str(d), "k": float(k)}
                          for n, d, k in frame.springs]
    if frame.hinges:
        out["hinges"] = [{"node": _plain_int(h[0], "node id", src), "element": _plain_int(h[1], "element id", src),
                          **({"dof": str(h[2])} if len(h) == 4 else {}), "k": float(h[-1])} for h in frame.hinges]


def parameters_to_list(frame, candidates) -> list:
    """The ``"parameters"`` list of a model file: element and group items, with their bounds."""
    src = frame.source
    ids = {e.id for e in frame.elements}
    types = frame.element_types
    params, listed = [], set()
    for key in candidates:
        key = tuple(key)
        if len(key) == 3 and key[0] == "group":
            _, name, typ = key
            if name not in frame.groups:
                raise InputError(f"{src}: parameter {typ} of unknown group {name!r}")
            item = {"group": str(name), "type": typ}
            if name not in listed:
                item["elements"] = [_plain_int(e, "element id", src) for e in frame.groups[name]]
                listed.add(name)
        elif len(key) == 2:
            eid, typ = key
            if eid not in ids:
                raise InputError(f"{src}: parameter {typ} on unknown element {eid}")
            item = {"element": _plain_int(eid, "element id", src), "type": typ}
        else:
            raise InputError(f"{src}: parameter {key!r} cannot be written to a model file "
                             f"(element or group parameters only)")
        if typ not in types:
            raise InputError(f"{src}: unknown parameter type {typ!r} in {key!r}; choose from {', '.join(types)}")
        if key in frame.bounds:
            item["bounds"] = [float(v) for v in frame.bounds[key]]
        params.append(item)
    return params


def save_model(path, frame, candidates=None) -> str | Path:
    """Write ``frame`` (and the candidate parameters, if given) to ``path``; returns ``path``."""
    return _write_json(path, model_to_dict(frame, candidates))
