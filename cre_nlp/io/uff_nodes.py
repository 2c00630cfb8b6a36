"""Where the nodes of a universal file are: coordinate systems, node coordinates, and the test
nodes mapped onto a model's nodes (``cre_nlp.io.uff`` reads the modes).

Datasets 18 and 2420 define cartesian coordinate systems (nested ones resolved
to the global system), datasets 15 and 2411 the nodes in them, dataset 164 the
length unit.  ``to_global`` turns shape values given in a node's displacement
system to global axes.  ``model_view`` takes what the mapping needs of a
model (its dimension, nodes, supports, free DOFs), ``map_nodes`` maps test
nodes to model nodes by id or by nearest coordinates within a tolerance
(default ``DEFAULT_TOL_FRACTION`` of the model's size).
"""
from __future__ import annotations

import math
import warnings
from typing import NamedTuple

import numpy as np

from cre_nlp.io.uff_format import COMPONENTS, WORDS, UFFWarning, fail, g6

__all__ = ["DEFAULT_TOL_FRACTION", "IN_PLANE", "ModelView", "Systems", "map_nodes", "metres", "model_view",
           "node_coordinates", "short_list", "to_global", "xyz_text"]

IN_PLANE = (0, 1, 5)  # ux, uy, rz: the plane frame's dofs
_CS_TYPES = {0: "cartesian", 1: "cylindrical", 2: "spherical"}
#: A value after the turn to global axes at most this fraction of the largest
#: in its triple is round-off of the turn: it is set to zero (so that a plane
#: frame's z translations stay zero after a turn about z, say).
_ROUND_OFF = 1e-12
#: Default node tolerance for mapping by coordinates: this fraction of the
#: model's bounding-box diagonal.
DEFAULT_TOL_FRACTION = 0.01


def metres(x: float) -> str:
    """A distance in metres, 4 digits."""
    return f"{x:.4g} m"


def xyz_text(c: np.ndarray) -> str:
    """Coordinates ``(x, y, z)`` with 6 significant digits."""
    return "(" + ", ".join(g6(float(v)) for v in c) + ")"


def _int_ids(name, where, values):
    out = []
    for v in np.asarray(values, dtype=float).reshape(-1):
        if not math.isfinite(v) or v != round(v):
            fail(name, f"{where}: node number {v!r} is not an integer")
        out.append(round(v))
    return out


class Systems:
    """The file's coordinate systems (datasets 18 and 2420), resolved to global ones on demand."""

    def __init__(self, name: str, sets: list):
        self.name, self.raw, self.done, self.undefined = name, {}, {}, set()
        for t, k, d in sets:
            where = f"dataset {t} record {k}"
            try:
                if t == 18:
                    for j, c in enumerate(_int_ids(name, where, d["cs_num"])):
                        self._add(c, where, (int(d["cs_type"][j]), int(d["ref_cs_num"][j]),
                                             ("points", np.asarray(d["ref_o"][j], float),
                                              np.asarray(d["x_point"][j], float), np.asarray(d["xz_point"][j], float))))
                elif t == 2420:
                    labels, types, mats = d["CS_sys_labels"], d["CS_types"], d["CS_matrices"]
                    if not len(labels) == len(types) == len(mats):
                        raise ValueError
                    for c, typ, mat in zip(_int_ids(name, where, labels), types, mats):
                        mat = np.asarray(mat, float)
                        if mat.shape != (4, 3):
                            raise ValueError
                        self._add(c, where, (int(typ), 0, ("matrix", mat)))
            except (KeyError, IndexError, TypeError, ValueError):
                fail(name, f"{where}: incomplete coordinate system definition")

    def _add(self, c, where, definition):
        if c in self.raw:
            before, first = self.raw[c]
            same = before[:2] == definition[:2] and before[2][0] == definition[2][0] and all(
                np.array_equal(x, y) for x, y in zip(before[2][1:], definition[2][1:]))
            if not same:
                fail(self.name, f"coordinate system {c} is defined twice, differently ({first} and {where})")
            return
        self.raw[c] = (definition, where)

    def resolve(self, c: int, chain: tuple = ()) -> tuple:
        """(origin (3,), axes A (3, 3), type, where) of system ``c``: A's columns its axes in global."""
        if c in self.done:
            return self.done[c]
        if c not in self.raw:  # system 0, or a number the file does not define: the global system
            if c not in (0, 1):
                self.undefined.add(c)
            return np.zeros(3), np.eye(3), 0, ""
        if c in chain:
            fail(self.name, f"coordinate systems {' -> '.join(map(str, chain + (c,)))} refer to each other in a loop")
        (typ, ref, (how, *values)), where = self.raw[c]
        if not all(np.all(np.isfinite(v)) for v in values):
            fail(self.name, f"{where}: coordinate system {c} has NaN or inf in its definition")
        if how == "points":  # dataset 18: origin, a point on +x and one in the +xz half-plane, in system ref
            o, xp, xzp = values
            e1, v = xp - o, xzp - o
            e2 = -np.cross(e1, v)
            if np.linalg.norm(e1) == 0 or np.linalg.norm(e2) <= 1e-12 * np.linalg.norm(e1) * np.linalg.norm(v):
                fail(self.name, f"{where}: coordinate system {c}: its origin, +x point and +xz-plane point are "
                                f"collinear")
            e1 = e1 / np.linalg.norm(e1)
            e2 = e2 / np.linalg.norm(e2)
            A = np.column_stack([e1, e2, np.cross(e1, e2)])
        else:  # dataset 2420: rows 1-3 the axes in global, row 4 the origin
            A, o = values[0][:3].T, values[0][3]
            err = float(np.max(np.abs(A.T @ A - np.eye(3))))
            if err > 1e-6:
                fail(self.name, f"{where}: coordinate system {c}: rows 1-3 of its transformation matrix are not "
                                f"orthonormal axes (off by {g6(err)})")
            if np.linalg.det(A) < 0:
                fail(self.name, f"{where}: coordinate system {c}: its axes (rows 1-3 of the transformation "
                                f"matrix) are left-handed")
        o_ref, A_ref, _, _ = self.resolve(ref, chain + (c,))
        self.done[c] = (o_ref + A_ref @ o, A_ref @ A, typ, where)
        return self.done[c]

    def cartesian(self, c: int, what: str) -> tuple:
        """(origin, axes) of system ``c``; one that is not cartesian is an error naming ``what`` uses it."""
        o, A, typ, where = self.resolve(c)
        if typ != 0:
            kind = _CS_TYPES.get(typ, f"of type {typ}")
            fail(self.name, f"{what} coordinate system {c} ({where}), which is {kind}: unsupported, only "
                            f"cartesian systems can be read")
        return o, A


def node_coordinates(name: str, sets: list, systems: Systems) -> tuple[dict, dict]:
    """(test node -> global coordinates (3,) in metres, or {} when the file has none;
    test node -> (displacement coordinate system, the dataset that says so))."""
    length = 1.0
    for t, k, d in sets:
        if t == 164:
            f = float(d.get("length", 1.0))
            if not (math.isfinite(f) and f > 0):
                fail(name, f"dataset 164 record {k}: the length unit factor must be > 0, got {f!r}")
            length = f
    found = {15: {}, 2411: {}}  # node -> (coordinates, displacement cs, where), per dataset type
    for t, k, d in sets:
        if t not in (15, 2411):
            continue
        where = f"dataset {t} record {k}"
        try:
            ids = _int_ids(name, where, d["node_nums"])
            xyz = np.column_stack([np.asarray(d[c], float).reshape(-1) for c in ("x", "y", "z")])
            def_cs = np.asarray(d.get("def_cs", np.zeros(len(ids))), float).reshape(-1)
            dcs = np.asarray(d.get("disp_cs", np.zeros(len(ids))), float).reshape(-1)
        except (KeyError, TypeError, ValueError):
            fail(name, f"{where}: incomplete node records")
        if xyz.shape[0] != len(ids):
            fail(name, f"{where}: {len(ids)} node numbers but {xyz.shape[0]} coordinate triples")
        if len(def_cs) != len(ids) or len(dcs) != len(ids):
            fail(name, f"{where}: {len(ids)} node numbers but {len(def_cs)} definition and {len(dcs)} "
                       f"displacement coordinate system numbers")
        for j, n in enumerate(ids):
            if not np.all(np.isfinite(xyz[j])):
                fail(name, f"{where}: node {n}: coordinates {xyz_text(xyz[j])} are not finite")
            o, A = systems.cartesian(int(def_cs[j]), f"{where}: node {n} is defined in")
            g = (o + A @ xyz[j]) / length
            prev = found[t].get(n)
            if prev is not None and np.max(np.abs(prev[0] - g)) > 1e-9 * max(1.0, np.max(np.abs(g))):
                fail(name, f"{where}: node {n} is listed twice, at {xyz_text(prev[0])} and {xyz_text(g)}")
            found[t][n] = (g, int(dcs[j]), where)
    both = {**found[15], **found[2411]}  # dataset 2411 (double precision) takes precedence over 15
    return {n: v[0] for n, v in both.items()}, {n: v[1:] for n, v in both.items()}


def to_global(name: str, modes: list, disp_cs: dict, systems: Systems, kept: tuple) -> None:
    """Shape values given in their node's displacement coordinate system, turned to global axes in place.

    A local component zero in every mode was not measured; when a kept global component (``kept``:
    indices into ``COMPONENTS``) takes both a measured and an unmeasured one, it is incomplete: warned."""
    partial = []
    for n, (c, where) in disp_cs.items():
        rows = [m["values"][n] for m in modes if n in m["values"]]
        if not c or not rows:
            continue
        _, A = systems.cartesian(c, f"{where}: node {n} has its displacements in")
        local = np.array(rows)
        on = np.abs(A) > _ROUND_OFF
        for first, words in ((0, "translations"), (3, "rotations")):
            part = slice(first, first + 3)
            measured = np.any(local[:, part] != 0, axis=0)
            mixed = [g for g in range(3) if first + g in kept and on[g, measured].any() and on[g, ~measured].any()]
            if mixed:
                which = " and ".join(WORDS[COMPONENTS[first + i]] for i in np.flatnonzero(measured))
                partial.append((n, c, words, which))
            for v in rows:
                g = A @ v[part]
                g[np.abs(g) <= _ROUND_OFF * np.max(np.abs(v[part]))] = 0.0
                v[part] = g
    if partial:
        n, c, words, which = partial[0]
        warnings.warn(f"{name}: at {len(partial)} node(s) the displacement coordinate system is turned from the "
                      f"global axes and only some of its {words} are measured (test node {n}, system {c}: "
                      f"{which} only); their global components mix the measured ones with the others, taken "
                      f"as zero", UFFWarning, stacklevel=3)


# --------------------------------------------------------------------------
# The model: its dimension, nodes and dofs
# --------------------------------------------------------------------------
class ModelView(NamedTuple):
    """What the mapping needs of a model: ``dim`` (2: a plane frame in x-y, 3); ``nodes`` {id: global
    (x, y, z)}, NaN when unknown; ``supports`` {node: fixed dofs}; ``free`` the (node, dof) labels of
    its free dofs, or None (every dof a support does not fix); ``kept`` the components it has (indices
    into ``COMPONENTS``)."""
    dim: int
    nodes: dict
    supports: dict
    free: frozenset | None
    kept: tuple
    name: str


def _padded(c):
    c = [float(v) for v in np.asarray(c, float).reshape(-1)[:3]]
    return np.array(c + [0.0] * (3 - len(c)))


def _dim_of(model, width, names, name, source):
    """2 or 3: ``model.dim``, else the width of its node coordinates, else its dof names."""
    dim = getattr(model, "dim", None)
    if dim is None and width in (2, 3):
        dim = width
    if dim is None:
        dim = 3 if names & {"uz", "rx", "ry"} else 2
    if dim not in (2, 3):
        fail(name, f"model {source}: dimension {dim!r}; test data map onto 2D (x-y) or 3D models only")
    return int(dim)


def model_view(model: object | None, name: str) -> ModelView | None:
    """The model (a frame with ``nodes`` and ``supports``, or a ``ParametricModel``) as ``ModelView``;
    ``name``: the UFF file's, for the messages."""
    if model is None:
        return None
    source = getattr(model, "source", None) or getattr(model, "name", None) or "model"
    if hasattr(model, "dof_labels"):  # a ParametricModel: its labels are its free dofs
        labels = tuple(tuple(lab) for lab in model.dof_labels)
        frame = getattr(model, "frame", None)
        coords = getattr(model, "dof_coords", None)
        coords = None if coords is None else np.asarray(coords, float)
        if coords is not None and (coords.ndim != 2 or coords.shape[0] != len(labels)):
            fail(name, f"model {source}: dof_coords has shape {coords.shape}, expected ({len(labels)}, 3)")
        nodes = {}
        for i, (n, _) in enumerate(labels):
            if n not in nodes or (coords is not None and not np.all(np.isfinite(nodes[n]))):
                nodes[n] = np.full(3, np.nan) if coords is None else _padded(coords[i])
        if frame is not None and hasattr(frame, "nodes"):
            nodes.update({n: _padded(c) for n, c in frame.nodes.items()})
        names = {d for _, d in labels}
        width = None if coords is None else coords.shape[1]
        dim = _dim_of(model if hasattr(model, "dim") else frame, width, names, name, source)
        supports = dict(getattr(frame, "supports", {}) or {})
        free = frozenset(labels)
    elif hasattr(model, "nodes") and hasattr(model, "supports"):  # a frame
        nodes = {n: _padded(c) for n, c in model.nodes.items()}
        first = next(iter(model.nodes.values()), ())
        names = set(getattr(model, "dof_names", ()) or ())
        dim = _dim_of(model, len(first), names, name, source)
        supports, free = dict(model.supports), None
        names = names or set(COMPONENTS if dim == 3 else (COMPONENTS[c] for c in IN_PLANE))
    else:
        fail(name, f"the model to map the test nodes onto must be a frame model (with nodes and supports) "
                   f"or a ParametricModel, got {type(model).__name__}")
    allowed = range(6) if dim == 3 else IN_PLANE
    kept = tuple(c for c in allowed if COMPONENTS[c] in names)
    if not kept:
        fail(name, f"model {source}: no dof is named {', '.join(COMPONENTS[c] for c in allowed)} (its dof "
                   f"names: {short_list(sorted({str(d) for _, d in free or ()}))}), so the test data cannot be "
                   f"mapped onto it")
    return ModelView(dim, nodes, supports, free, kept, getattr(model, "name", None) or source)


# --------------------------------------------------------------------------
# Mapping test nodes to model nodes
# --------------------------------------------------------------------------
def map_nodes(name: str, nodes: list, coords: dict, view: ModelView | None, tol: float | None) -> dict:
    """test node -> model node, for the measured test ``nodes``."""
    if view is None:
        if tol is not None:
            fail(name, "a node tolerance needs a model to map the test nodes to")
        return {n: n for n in nodes}
    ids = [n for n, c in view.nodes.items() if np.all(np.isfinite(c))]  # the nodes with coordinates
    mxyz = np.array([view.nodes[n] for n in ids]).reshape(-1, 3)
    span = float(np.linalg.norm(mxyz.max(axis=0) - mxyz.min(axis=0))) if ids else 0.0
    if tol is None and all(n in view.nodes for n in nodes):
        # by id; say so if the file's coordinates disagree with the model's
        far = [(n, float(np.linalg.norm(coords[n] - view.nodes[n]))) for n in nodes
               if n in coords and np.all(np.isfinite(view.nodes[n]))]
        far = [(n, dist) for n, dist in far if dist > DEFAULT_TOL_FRACTION * span]
        if far:
            n, dist = max(far, key=lambda x: x[1])
            warnings.warn(f"{name}: test nodes mapped to model nodes by id, but {len(far)} of them lie away from "
                          f"the model node of the same id (test node {n} at {xyz_text(coords[n])} is {metres(dist)} "
                          f"from model node {n}); give a node tolerance to map by coordinates instead",
                          UFFWarning, stacklevel=3)
        return {n: n for n in nodes}
    default = tol is None
    if default:
        tol = DEFAULT_TOL_FRACTION * span
    else:
        tol = float(tol)
        if not (math.isfinite(tol) and tol > 0):
            fail(name, f"the node tolerance must be a positive number of metres, got {tol!r}")
    tol_text = (f"{metres(tol)} (the default, 1 % of the model's size {metres(span)})" if default else metres(tol))
    if not coords:
        n = next((n for n in nodes if n not in view.nodes), nodes[0])
        why = "is not a model node" if n not in view.nodes else "must be mapped by coordinates (a tolerance was given)"
        fail(name, f"test node {n} {why}, and the file has no node coordinates (dataset 15 or 2411) to map "
                   f"it by; model nodes: {short_list(list(view.nodes))}")
    if not ids:
        n = next((n for n in nodes if n not in view.nodes), nodes[0])
        fail(name, f"test node {n} must be mapped by coordinates, but the model {view.name!r} has no node "
                   f"coordinates (dof_coords); name its nodes in the file by model node ids")
    hint = ""
    txyz = np.array([coords[n] for n in nodes if n in coords])
    big = float(np.abs(mxyz).max())
    if len(txyz) and big > 0:
        ratio = float(np.abs(txyz).max()) / big
        if ratio > 10 or 0 < ratio < 0.1:
            hint = (f" (the test coordinates are about {float(f'{ratio:.2g}'):g} times the model's"
                    f"{': millimetres?' if 300 < ratio < 3000 else ''} a units dataset 164 "
                    f"converts them to metres)")
    out, by_model = {}, {}
    for n in nodes:
        if n not in coords:
            fail(name, f"test node {n} has shape data but no coordinates in dataset 15 or 2411, so it cannot be "
                       f"mapped to a model node by coordinates")
        dist = np.linalg.norm(mxyz - coords[n], axis=1)
        j = int(np.argmin(dist))
        if dist[j] > tol:
            fail(name, f"test node {n} at {xyz_text(coords[n])} matches no model node within {tol_text}: the nearest "
                       f"is model node {ids[j]} at {xyz_text(mxyz[j][:view.dim])}, {metres(float(dist[j]))} away{hint}")
        m = ids[j]
        if m in by_model:
            o = by_model[m]
            fail(name, f"test nodes {o} and {n} both map to model node {m} ({metres(float(np.linalg.norm(mxyz[j] - coords[o])))} "
                       f"and {metres(float(dist[j]))} away; node tolerance {tol_text})")
        by_model[m] = n
        out[n] = m
    return out


def short_list(ids, limit: int = 12) -> str:
    """Up to ``limit`` ids, comma-separated, with the count of the rest."""
    ids = [str(i) for i in ids]
    return ", ".join(ids[:limit]) + (f", ... ({len(ids)} in all)" if len(ids) > limit else "")
