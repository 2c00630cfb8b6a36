"""Reading and writing models and test data as JSON files (SI units).

Model file::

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

Test file::

    {"sensors": [{"node": 3, "dof": "uy"}, ...],
     "modes": [{"frequency": 2.538, "shape": [...one value per sensor...],
                "frequency_std": 0.05, "shape_std": [...]}, ...]}   (std optional)

A test file written by ``cre-nlp identify`` also holds per mode ``damping``,
``damping_std`` and ``mpc`` (checked, unused by the CRE), an
``"identification"`` object (method, settings, how each std was obtained) and
``"segments"``: the same modes identified on each part of the record,
``[{"modes": [{"frequency": f, "shape": [...]} or null, ...]}, ...]`` (null: the
part missed the mode), whose scatter the noise test draws from
(``TestData.segments``).

Test files named ``*.uff`` / ``*.unv`` are universal files instead (see ``cre_nlp.io.uff``).

Every object may also hold a ``"comment"`` key, which is ignored.  Anything
wrong in a file raises ``InputError`` with a one-line message naming the file,
the item and the problem.  Values must also be admissible: the model's as
``cre_nlp.model.frame2d.PROPERTY_LIMITS`` and the ratios after it state, the test's as
``FREQUENCY_RANGE`` and the constants after it state; integer literals longer
than ``MAX_INTEGER_DIGITS`` and ids longer than ``MAX_ID_DIGITS`` are refused
unconverted.  Shapes of an extreme scale are rescaled exactly (a power of two).  Floats are written with ``repr`` precision, so a
saved model loads back exactly.
"""
from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np

from cre_nlp.errors import InputError
from cre_nlp.model.frame2d import DOF_NAMES, ELEMENT_PARAMETER_TYPES, Element, Frame2D, property_problem
from cre_nlp.io.jsonfile import (MAX_ID_DIGITS, MAX_INTEGER_DIGITS, element_item, frame_header, node_item, property_table, support_items)
from cre_nlp.io.jsonfile import Checker as _Checker
from cre_nlp.io.jsonfile import describe as _describe
from cre_nlp.io.jsonfile import known as _known
from cre_nlp.io.jsonfile import plain_int as _plain_int
from cre_nlp.io.jsonfile import read_json as _read_json
from cre_nlp.io.jsonfile import write_json as _write_json
from cre_nlp.data.testdata import MIN_SEGMENTS, SENSOR_DOFS, TestData, segments_to_list

__all__ = [
    "load_model",
    "load_test",
    "model_from_dict",
    "model_to_dict",
    "save_model",
    "save_test",
    "test_from_dict",
    "test_to_dict",
]



# --------------------------------------------------------------------------
# Models
# --------------------------------------------------------------------------
_MODEL_REQUIRED = ("mass", "nodes", "materials", "sections", "elements", "supports")
_MODEL_OPTIONAL = ("name", "rotary_inertia", "point_masses", "springs", "hinges", "parameters")


def load_model(path):
    """Read a model file: ``(Frame2D, candidates)``.

    ``candidates`` is the list of (element_id, type) from ``"parameters"``, or
    None when the file has none (then the default, every element's I and A).
    A file with a ``"matrices"`` object holds FE matrices from another code
    (``cre_nlp.io.matrices``): ``(ParametricModel, None)``.
    """
    data, name = _read_json(path)
    if isinstance(data, dict) and "matrices" in data:  # FE matrices from another code
        from cre_nlp.io.matrices import matrix_model_from_dict

        ck = _Checker(name)
        ck.obj(data, "", ("matrices",), ("name",))
        model_name = ck.string(data["name"], "name") if "name" in data else Path(path).stem
        return matrix_model_from_dict(data["matrices"], Path(path).parent, source=name, name=model_name), None
    return model_from_dict(data, source=name, default_name=Path(path).stem)


def model_from_dict(data, source="model", default_name="frame"):
    """``(Frame2D, candidates)`` from the parsed JSON structure of a model file;
    ``(Frame3D, candidates)`` for a space frame (``"dim": 3``, ``cre_nlp.io.frame3d``)."""
    if isinstance(data, dict) and "dim" in data and data["dim"] != 2:
        if isinstance(data["dim"], bool) or data["dim"] not in (2, 3):
            _Checker(source).bad("dim", f"must be 2 (a plane frame) or 3 (a space frame), got {_describe(data['dim'])}")
        from cre_nlp.model.frame3d import ELEMENT_TYPES_3D
        from cre_nlp.io.frame3d import frame3d_from_dict

        frame, raw = frame3d_from_dict(data, source=source, default_name=default_name)
        if raw is None:
            return frame, None
        candidates, groups, bounds = _parse_parameters(_Checker(source), raw, {e.id for e in frame.elements},
                                                       types=ELEMENT_TYPES_3D)
        return replace(frame, groups=groups, bounds=bounds), candidates
    ck = _Checker(source)
    ck.obj(data, "", _MODEL_REQUIRED, _MODEL_OPTIONAL + ("dim",))

    name, mass, rotary = frame_header(ck, data, default_name)

    # nodes
    nodes = {}
    for k, item in enumerate(ck.lst(data["nodes"], "nodes", nonempty=True)):
        where = f"nodes[{k}]"
        ck.obj(item, where, ("id", "x", "y"))
        nid = ck.integer(item["id"], f"{where}: id")
        where = f"node {nid}"
        if nid in nodes:
            ck.fail("nodes", f"duplicate node id {nid}")
        nodes[nid] = (ck.number(item["x"], f"{where}: x"), ck.number(item["y"], f"{where}: y"))

    # materials and sections
    def table(key, fields):
        out = property_table(ck, data, key, fields)
        for nm, props in out.items():
            for f, v in props.items():
                problem = property_problem(f, v)
                if problem:
                    ck.fail(f"{key[:-1]} {nm!r}", problem)
        return out

    materials = table("materials", ("E", "rho"))
    sections = table("sections", ("A", "I"))

    # elements
    elements = []
    seen = set()
    for k, item in enumerate(ck.lst(data["elements"], "elements", nonempty=True)):
        eid, ends, mat, sec = element_item(ck, item, k, nodes, materials, sections, seen)
        m, s = materials[mat], sections[sec]
        elements.append(Element(eid, ends, m["E"], s["A"], s["I"], m["rho"]))

    supports = support_items(ck, data["supports"], nodes, DOF_NAMES)

    # point masses (several on one node add up)
    point_masses = {}
    for k, item in enumerate(ck.lst(data.get("point_masses", []), "point_masses")):
        where = f"point_masses[{k}]"
        ck.obj(item, where, ("node", "m"))
        nid = node_item(ck, item, where, nodes)
        where = f"point mass at node {nid}"
        point_masses[nid] = point_masses.get(nid, 0.0) + ck.number(item["m"], f"{where}: m", nonnegative=True)

    # springs to ground
    springs = []
    for k, item in enumerate(ck.lst(data.get("springs", []), "springs")):
        where = f"springs[{k}]"
        ck.obj(item, where, ("node", "dof", "k"))
        nid = node_item(ck, item, where, nodes)
        where = f"spring at node {nid}"
        d = ck.dof(item["dof"], where)
        if d in supports.get(nid, ()):
            ck.fail(f"{where} {d}", "that dof is fixed by a support")
        springs.append((nid, d, ck.number(item["k"], f"{where} {d}: k", positive=True)))

    # hinges: flexible connection of an element's end rotation to its node
    hinges = []
    element_nodes = {e.id: e.nodes for e in elements}
    for k, item in enumerate(ck.lst(data.get("hinges", []), "hinges")):
        where = f"hinges[{k}]"
        ck.obj(item, where, ("node", "element", "k"))
        nid = ck.integer(item["node"], f"{where}: node")
        eid = ck.integer(item["element"], f"{where}: element")
        if nid not in nodes:
            ck.fail(where, f"unknown node {nid}; known: {_known(nodes)}")
        if eid not in element_nodes:
            ck.fail(where, f"unknown element {eid}; known: {_known(sorted(element_nodes))}")
        where = f"hinge at node {nid}, element {eid}"
        if nid not in element_nodes[eid]:
            ck.fail(where, f"element {eid} does not end at node {nid}")
        if (nid, eid) in {(h[0], h[1]) for h in hinges}:
            ck.fail(where, "listed twice")
        hinges.append((nid, eid, ck.number(item["k"], f"{where}: k", positive=True)))

    # nodes on no element: their free dofs have no stiffness
    connected = {n for e in elements for n in e.nodes}
    sprung = {(n, d) for n, d, _ in springs}
    for nid in nodes:
        if nid not in connected:
            loose = [d for d in DOF_NAMES if d not in supports.get(nid, ()) and (nid, d) not in sprung]
            if loose:
                ck.bad(f"node {nid}", f"is on no element and its {', '.join(loose)} "
                                       f"{'is' if len(loose) == 1 else 'are'} neither supported nor on a "
                                       f"spring, so the stiffness matrix would be singular")

    # candidate parameters
    candidates, groups, bounds = None, {}, {}
    if "parameters" in data:
        candidates, groups, bounds = _parse_parameters(ck, data["parameters"], seen)

    frame = Frame2D(nodes=nodes, elements=tuple(elements), supports=supports, point_masses=point_masses,
                    springs=tuple(springs), hinges=tuple(hinges), mass=mass, rotary_inertia=rotary, name=name,
                    source=source, groups=groups, bounds=bounds)
    return frame, candidates


def _parse_parameters(ck, items, element_ids, types=ELEMENT_PARAMETER_TYPES):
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
        is_group = isinstance(item, dict) and "group" in item
        if is_group:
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
            what, key = f"group {name!r}", ("group", name, item["type"])
        else:
            ck.obj(item, where, ("element", "type"), ("bounds",))
            eid = ck.integer(item["element"], f"{where}: element")
            typ = item["type"]
            if not isinstance(typ, str) or typ not in types:
                ck.fail(where, f"unknown parameter type {_describe(typ)} for element {eid}; "
                               f"choose from {', '.join(types)}")
            if eid not in element_ids:
                ck.fail(where, f"parameter {typ} on unknown element {eid}; "
                               f"known: {_known(sorted(element_ids))}")
            what, key = f"element {eid}", (eid, item["type"])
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


def model_to_dict(frame, candidates=None):
    """The JSON structure of a model file (see ``load_model``); a space frame's
    (``Frame3D``) with ``"dim": 3`` (``cre_nlp.io.frame3d.frame3d_to_dict``).

    Materials and sections are deduplicated: elements with equal (E, rho)
    share a material ``m1``, ``m2``, ... and equal (A, I) a section ``s1``, ...
    """
    if getattr(frame, "dim", 2) == 3:
        from cre_nlp.io.frame3d import frame3d_to_dict

        out = frame3d_to_dict(frame)
        if candidates is not None:
            out["parameters"] = parameters_to_list(frame, candidates)
        return out
    src = frame.source
    materials, sections = {}, {}
    mat_of, sec_of = {}, {}
    elements = []
    for e in frame.elements:
        mkey, skey = (float(e.E), float(e.rho)), (float(e.A), float(e.I))
        if mkey not in mat_of:
            mat_of[mkey] = f"m{len(mat_of) + 1}"
            materials[mat_of[mkey]] = {"E": mkey[0], "rho": mkey[1]}
        if skey not in sec_of:
            sec_of[skey] = f"s{len(sec_of) + 1}"
            sections[sec_of[skey]] = {"A": skey[0], "I": skey[1]}
        elements.append({"id": _plain_int(e.id, "element id", src),
                         "nodes": [_plain_int(n, "node id", src) for n in e.nodes],
                         "material": mat_of[mkey], "section": sec_of[skey]})
    out = {"name": str(frame.name), "mass": frame.mass}
    if frame.mass == "lumped":
        out["rotary_inertia"] = bool(frame.rotary_inertia)
    out["nodes"] = [{"id": _plain_int(n, "node id", src), "x": float(x), "y": float(y)}
                    for n, (x, y) in frame.nodes.items()]
    out["materials"] = materials
    out["sections"] = sections
    out["elements"] = elements
    out["supports"] = [{"node": _plain_int(n, "node id", src), "dofs": [str(d) for d in dofs]}
                       for n, dofs in frame.supports.items() if len(dofs)]
    if frame.point_masses:
        out["point_masses"] = [{"node": _plain_int(n, "node id", src), "m": float(m)}
                               for n, m in frame.point_masses.items()]
    if frame.springs:
        out["springs"] = [{"node": _plain_int(n, "node id", src), "dof": str(d), "k": float(k)}
                          for n, d, k in frame.springs]
    if frame.hinges:
        out["hinges"] = [{"node": _plain_int(n, "node id", src), "element": _plain_int(e, "element id", src),
                          "k": float(k)} for n, e, k in frame.hinges]
    if candidates is not None:
        out["parameters"] = parameters_to_list(frame, candidates)
    return out


def parameters_to_list(frame, candidates):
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


def save_model(path, frame, candidates=None):
    """Write ``frame`` (and the candidate parameters, if given) to ``path``; returns ``path``."""
    return _write_json(path, model_to_dict(frame, candidates))


# --------------------------------------------------------------------------
# Test data
# --------------------------------------------------------------------------
#: Admissible test data.  Frequencies: 1e-6 Hz (a period of 11 days) to 1e9 Hz.
#: A frequency_std at most 0.2 x its frequency: the noise draws of the update
#: scale the frequency by 1 + (std / f) z with z standard normal, and at 0.2 a
#: draw is <= 0 with probability 3e-7; modal identification states a few
#: percent at most.  A shape_std at most 10 x the largest shape component of
#: its mode (beyond, the data say nothing about the shape).
FREQUENCY_RANGE = (1e-6, 1e9)
MAX_FREQUENCY_STD_FRACTION = 0.2
MAX_SHAPE_STD_RATIO = 10.0
#: Shapes may have any scale: a mode whose largest component lies outside this
#: band is rescaled (with its shape_std) by a power of two, which is exact, so
#: that squares and products of components stay finite; within the band the
#: values are kept as they are.  Below ``MIN_SHAPE_SCALE`` the components fall
#: into the subnormal floats and lose their digits: an error.
SHAPE_SCALE_BAND = (1e-30, 1e30)
MIN_SHAPE_SCALE = 1e-290


def load_test(path, model=None, tol=None):
    """Read a test file: ``TestData`` (frequencies in Hz, shapes per sensor).

    ``.uff`` / ``.unv`` files are universal files (``cre_nlp.io.uff.load_test_uff``):
    ``model`` (a ``Frame2D``) maps their nodes to the model's, by id or by
    coordinates within ``tol`` metres.  Other files are JSON (``model`` unused).
    Either is checked against ``FREQUENCY_RANGE`` and ``MIN_SHAPE_SCALE``, and
    shapes of an extreme scale are rescaled exactly (``SHAPE_SCALE_BAND``).
    """
    if Path(path).suffix.lower() in (".uff", ".unv"):
        from cre_nlp.io.uff import load_test_uff
        test = load_test_uff(path, model=model, tol=tol)
        return _admissible_modes(test, test.source)
    data, name = _read_json(path)
    if tol is not None:
        raise InputError(f"{name}: a node tolerance applies to UFF test files (.uff, .unv) only; "
                         f"a JSON test names the model's nodes")
    if isinstance(data, dict) and "mat" in data:  # identified modes kept in a MATLAB file
        from cre_nlp.io.matrices import test_from_mat

        _Checker(name).obj(data, "", ("mat",))
        return _admissible_modes(test_from_mat(data["mat"], Path(path).parent, source=name), name)
    return test_from_dict(data, source=name)


def _admissible_modes(test, name):
    """``test`` (read from a universal file) checked against ``FREQUENCY_RANGE`` and
    ``MIN_SHAPE_SCALE``, its shapes rescaled as in JSON files (``SHAPE_SCALE_BAND``)."""
    ck = _Checker(name)
    factor = np.ones(test.n_modes)
    for k in range(test.n_modes):
        ck.in_range(float(test.freq[k]), f"mode {k + 1}: frequency", *FREQUENCY_RANGE, "Hz")
        peak = float(np.max(np.abs(test.shapes[:, k])))
        if peak < MIN_SHAPE_SCALE:
            ck.bad(f"mode {k + 1}: shape", f"has no component above {MIN_SHAPE_SCALE:g} in magnitude (largest "
                                           f"{peak:.3g}): too small to keep its digits in double precision")
        if not SHAPE_SCALE_BAND[0] <= peak <= SHAPE_SCALE_BAND[1]:
            factor[k] = 2.0 ** -math.frexp(peak)[1]  # exact: only the exponent changes
    if np.all(factor == 1.0):
        return test
    std = None if test.shape_std is None else test.shape_std * factor
    return TestData(test.sensors, test.freq, test.shapes * factor, test.freq_std, std, source=test.source)


def test_from_dict(data, source="test data"):
    """``TestData`` from the parsed JSON structure of a test file (admissible values:
    ``FREQUENCY_RANGE`` and the constants after it)."""
    ck = _Checker(source)
    ck.obj(data, "", ("sensors", "modes"), ("identification", "segments"))
    if "identification" in data:  # how the modes were identified (cre-nlp identify): kept for the reader
        ck.obj(data["identification"], "identification", any_keys=True)
    sensors = _parse_sensors(ck, data["sensors"])
    n = len(sensors)
    count = f"there {'is' if n == 1 else 'are'} {n} sensor{'' if n == 1 else 's'}"
    freq, shapes, fstd, sstd, factors = [], [], [], [], []
    for k, item in enumerate(ck.lst(data["modes"], "modes", nonempty=True)):
        f, shape, f_std, s_std, factor = _parse_mode(ck, item, f"mode {k + 1}", n, count)
        freq.append(f)
        shapes.append(shape)
        fstd.append(f_std)
        sstd.append(s_std)
        factors.append(factor)
    for key, vals in (("frequency_std", fstd), ("shape_std", sstd)):
        have = [v is not None for v in vals]
        if any(have) and not all(have):
            k = have.index(not have[0])
            ck.bad(f"mode {k + 1}", f"{'has' if have[k] else 'has no'} {key} but mode 1 "
                                     f"{'has' if have[0] else 'has none'}; give it for every mode or none")
    segments = None
    if "segments" in data:
        if fstd[0] is None or sstd[0] is None:
            ck.bad("segments", "need frequency_std and shape_std in every mode (the scatter is theirs)")
        segments = _parse_segments(ck, data["segments"], len(freq), n, count, factors)
    return TestData(tuple(sensors), np.array(freq), np.array(shapes).T,
                    np.array(fstd) if fstd[0] is not None else None,
                    np.array(sstd).T if sstd[0] is not None else None, source=source, segments=segments)


def _parse_segments(ck, items, m, n, count, factors):
    """``"segments"``: one object per record part, ``{"modes": [{"frequency": f, "shape": [...]}
    or null (the part missed the mode), one per mode]}``; (freq (S, m), shapes (S, n, m)) with
    NaN where missed, each mode's shapes rescaled as its own (``factors``)."""
    items = ck.lst(items, "segments", nonempty=True)
    if len(items) < MIN_SEGMENTS:
        ck.bad("segments", f"has {len(items)} parts; a scatter needs at least {MIN_SEGMENTS}")
    fseg, sseg = np.full((len(items), m), np.nan), np.full((len(items), n, m), np.nan)
    for j, part in enumerate(items):
        where = f"segments: part {j + 1}"
        ck.obj(part, where, ("modes",))
        modes = ck.lst(part["modes"], f"{where}: modes")
        if len(modes) != m:
            ck.bad(f"{where}: modes", f"has {len(modes)} entries; the test has {m} modes (null for a mode "
                                      f"the part missed)")
        for i, item in enumerate(modes):
            if item is None:
                continue
            w = f"{where}, mode {i + 1}"
            ck.obj(item, w, ("frequency", "shape"))
            f = ck.number(item["frequency"], f"{w}: frequency", positive=True)
            fseg[j, i] = f
            sseg[j, :, i] = np.array(ck.numbers(item["shape"], f"{w}: shape", n, "values", count)) * factors[i]
    return fseg, sseg


def _parse_sensors(ck, items):
    sensors = []
    first = {}
    for k, item in enumerate(ck.lst(items, "sensors", nonempty=True)):
        where = f"sensor {k + 1}"
        ck.obj(item, where, ("node", "dof"))
        node = ck.integer(item["node"], f"{where}: node")
        dof = ck.dof(item["dof"], f"{where} (node {node})", names=SENSOR_DOFS)
        if (node, dof) in first:
            ck.fail(where, f"node {node} {dof} is listed twice (also sensor {first[(node, dof)] + 1})")
        first[(node, dof)] = k
        sensors.append((node, dof))
    return sensors


#: keys of an identified mode (``cre-nlp identify``) beside frequency and shape: ratios in [0, 1]
IDENTIFIED_KEYS = ("damping", "damping_std", "mpc")


def _parse_mode(ck, item, where, n, count):
    """(frequency, shape, frequency_std or None, shape_std or None, the rescaling factor) of
    one mode, checked and, when its scale is extreme, rescaled (``SHAPE_SCALE_BAND``)."""
    ck.obj(item, where, ("frequency", "shape"), ("frequency_std", "shape_std") + IDENTIFIED_KEYS)
    for key in IDENTIFIED_KEYS:  # identified damping and MPC: checked, not used by the CRE
        if key in item:
            v = ck.number(item[key], f"{where}: {key}", nonnegative=True)
            if v > 1:
                ck.bad(f"{where}: {key}", f"= {v:.6g} must be at most 1 (a ratio)")
    f = ck.number(item["frequency"], f"{where}: frequency")
    if not f > 0:
        ck.bad(f"{where}: frequency", f"must be > 0 Hz, got {_describe(item['frequency'])}")
    ck.in_range(f, f"{where}: frequency", *FREQUENCY_RANGE, "Hz")
    shape = ck.numbers(item["shape"], f"{where}: shape", n, "values", count)
    if not any(shape):
        ck.bad(f"{where}: shape", "is all zeros")
    f_std = s_std = None
    if "frequency_std" in item:
        f_std = ck.number(item["frequency_std"], f"{where}: frequency_std", nonnegative=True)
        if f_std > MAX_FREQUENCY_STD_FRACTION * f:
            ck.bad(f"{where}: frequency_std", f"= {f_std:.6g} Hz is {f_std / f:.3g} x the frequency {f:.6g} Hz; "
                                              f"at most {MAX_FREQUENCY_STD_FRACTION:g} x is admissible")
    peak = max(abs(v) for v in shape)
    if "shape_std" in item:
        s_std = ck.numbers(item["shape_std"], f"{where}: shape_std", n, "values", count, nonnegative=True)
        k = int(np.argmax(s_std))
        if s_std[k] > MAX_SHAPE_STD_RATIO * peak:
            ck.bad(f"{where}: shape_std value {k + 1}", f"= {s_std[k]:.6g} is {s_std[k] / peak:.3g} x the largest "
                                                       f"shape component of the mode ({peak:.6g}); at most "
                                                       f"{MAX_SHAPE_STD_RATIO:g} x is admissible")
    if peak < MIN_SHAPE_SCALE:
        ck.bad(f"{where}: shape", f"has no component above {MIN_SHAPE_SCALE:g} in magnitude (largest "
                                  f"{peak:.3g}): too small to keep its digits in double precision; rescale it")
    if not SHAPE_SCALE_BAND[0] <= peak <= SHAPE_SCALE_BAND[1]:
        factor = 2.0 ** -math.frexp(peak)[1]  # exact: only the exponent changes
        shape = [v * factor for v in shape]
        s_std = None if s_std is None else [v * factor for v in s_std]
    else:
        factor = 1.0
    return f, shape, f_std, s_std, factor


test_from_dict.__test__ = False  # not a pytest test


def test_to_dict(test):
    """The JSON structure of a test file (see ``load_test``)."""
    modes = []
    for i in range(test.n_modes):
        m = {"frequency": float(test.freq[i]), "shape": [float(v) for v in test.shapes[:, i]]}
        if test.freq_std is not None:
            m["frequency_std"] = float(test.freq_std[i])
        if test.shape_std is not None:
            m["shape_std"] = [float(v) for v in test.shape_std[:, i]]
        modes.append(m)
    sensors = [{"node": _plain_int(n, "sensor node", test.source), "dof": str(d)} for n, d in test.sensors]
    out = {"sensors": sensors, "modes": modes}
    if test.segments is not None:
        out["segments"] = segments_to_list(*test.segments)
    return out


test_to_dict.__test__ = False


def save_test(path, test):
    """Write ``test`` (a ``TestData``) to ``path``; returns ``path``."""
    return _write_json(path, test_to_dict(test))
