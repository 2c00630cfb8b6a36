"""Measured modes from universal files (UFF / UNV), as modal-test software writes them.

Read with ``pyuff``.  What is used:

* dataset 55 (data at nodes): every record with modal data is one mode --
  analysis type 2 (normal mode; frequency in Hz from record 8) or 3 / 7
  (complex eigenvalue; natural frequency |s| / 2 pi with the eigenvalue s in
  rad/s, and the complex shape turned into the real one closest to it);
  3 values per node (x, y, z translations) or 6 (and rotations about x, y, z).
  A node missing from a record is zero in that mode (UFF convention).
* dataset 15 or 2411 (nodes): coordinates, to map test nodes to model nodes,
  and each node's definition and displacement coordinate systems;
* dataset 18 or 2420 (coordinate systems, cartesian): node coordinates given
  in a local system, and shape values given in a node's displacement system,
  are turned into global ones (translations and rotations alike are rotated
  by the system's axes).  A dataset 18 system may be defined relative to
  another one (nested, to any depth); a dataset 2420 system is relative to the
  global one, its transformation matrix holding the local x, y, z axes in
  global coordinates in rows 1-3 and the origin in row 4.  A node on a
  cylindrical or spherical system is an error; a system number the file does
  not define is the global system (with a warning, except 1: I-DEAS's global);
* dataset 164 (units): coordinates are divided by its length factor (to metres).

The model sets which components are kept.  A plane frame in the x-y plane (a
``Frame2D``, or no model): x -> ``ux``, y -> ``uy``, rotation about z -> ``rz``;
non-zero out-of-plane components (z translation, rotations about x and y),
after the turn to global axes, are ignored with a ``UFFWarning``.  A 3D model
(``dim == 3``, or 3 coordinates per node: a ``Frame3D``, or a
``ParametricModel`` with ``dof_coords`` of 3 columns) keeps all six: ``ux uy
uz rx ry rz``, those its DOF labels name.  Test nodes map to model nodes in x,
y, z.  A component that is zero in every mode was not measured and is
dropped.  Anything wrong in a file raises ``InputError`` with one line naming
the file, the item and the problem.

``save_test_uff`` writes dataset 15 (when a model gives the coordinates) and
one dataset 55 (normal mode) per mode, in global axes: 3 values per node (x, y,
z translations), or 6 when a sensor is a rotation (``rx``, ``ry`` or ``rz``).
pyuff writes record values in the standard E13.5 format, i.e. 6 significant
digits: a round trip reproduces frequencies and every shape component to 5e-6
of its value.

A file is split into its datasets and checked before pyuff reads it by
``cre_nlp.io.uff_format``; coordinate systems, node coordinates and the
mapping of test nodes to model nodes are ``cre_nlp.io.uff_nodes``'s.
"""
from __future__ import annotations

import math
import warnings
from pathlib import Path

import numpy as np

from cre_nlp.data.testdata import TestData
from cre_nlp.errors import InputError, require
from cre_nlp.io.files import read_bytes
from cre_nlp.io.uff_format import (
    COMPONENTS,
    MODAL,
    WORDS,
    UFFWarning,
    check_dataset,
    fail,
    g6,
    pyuff_sets,
    split_datasets,
)
from cre_nlp.io.uff_nodes import (
    IN_PLANE,
    Systems,
    map_nodes,
    model_view,
    node_coordinates,
    to_global,
)

__all__ = ["load_test_uff", "save_test_uff"]

_PLURAL = ("x translations", "y translations", "z translations",
           "rotations about x", "rotations about y", "rotations about z")
_ANALYSIS = {0: "unknown", 1: "static", 2: "normal mode", 3: "complex eigenvalue", 4: "transient",
             5: "frequency response", 6: "buckling", 7: "complex eigenvalue (second order)"}
_WANTED = (15, 18, 55, 164, 2411, 2420)  # the datasets we read; others (58 FRFs, ...) are skipped unread


def _pyuff():
    """pyuff, or the one-line error of the missing extra [uff]."""
    return require("pyuff", "uff", "reading or writing UFF files")


def _open(path):
    """(name, list of (type, number among its type, dset)) of the datasets we use."""
    p = Path(path)
    raw, name = read_bytes(p)
    if not raw.strip():
        raise InputError(f"{name}: the file is empty")
    pyuff = _pyuff()
    blocks = split_datasets(name, raw)
    for ds in blocks:
        if ds.type in _WANTED:
            check_dataset(name, ds)
    uff, types = pyuff_sets(pyuff, p, name, blocks)
    sets = []
    for j, ds in enumerate(blocks):
        if ds.type not in _WANTED:
            continue
        try:
            d = uff.read_sets(j)
        except Exception as exc:  # noqa: BLE001  (pyuff: any failure becomes a one-line error)
            fail(name, f"{ds.where()}: cannot be read (the dataset from line {ds.line} on; pyuff: {exc}); "
                       f"is the record garbled?")
        sets.append((ds.type, ds.k, d))
    if not any(t == 55 for t in types):
        found = {}
        for t in types:
            found[t] = found.get(t, 0) + 1
        listing = ", ".join(f"{t} (x{n})" if n > 1 else str(t) for t, n in found.items())
        fail(name, f"no dataset 55 (data at nodes: the mode shapes) in the file; it holds dataset{'s' if len(found) > 1 else ''} {listing}")
    return name, sets


def _real_shape(v):
    """(real shape, relative size of the imaginary part left) of a complex shape."""
    flat = v.reshape(-1)
    s = np.sum(flat * flat)
    w = flat * np.exp(-0.5j * np.angle(s)) if s != 0 else flat
    norm = np.linalg.norm(w)
    return w.real.reshape(v.shape), (np.linalg.norm(w.imag) / norm if norm > 0 else 0.0)


def _modes(name, sets):
    """Every modal dataset-55 record: list of dict(label, freq, values {node: (6,) array})."""
    modes, skipped = [], {}
    for t, k, d in sets:
        if t != 55:
            continue
        try:
            at = int(d["analysis_type"])
        except (KeyError, TypeError, ValueError):
            fail(name, f"dataset 55 record {k}: no analysis type in record 6")
        if at not in MODAL:
            skipped[at] = skipped.get(at, 0) + 1
            continue
        mode_n = d.get("mode_n")
        label = f"dataset 55 record {k}" + (f" (mode {mode_n})" if mode_n is not None else "")
        ndv = int(d.get("n_data_per_node", 0))
        if ndv not in (3, 6):
            fail(name, f"{label}: {ndv} values per node; mode shapes need 3 (x, y, z translations) "
                       f"or 6 (translations and rotations)")
        # frequency (Hz)
        if at == 2:
            f = float(d.get("freq", float("nan")))
            what = "frequency"
        else:
            eig = complex(d.get("eig", complex("nan")))
            if not (math.isfinite(eig.real) and math.isfinite(eig.imag)):
                fail(name, f"{label}: eigenvalue {eig} is NaN or inf")
            f = abs(eig) / (2 * math.pi)
            what = f"frequency |eigenvalue| / 2 pi (eigenvalue {eig})"
        if not math.isfinite(f):
            fail(name, f"{label}: {what} is {f}; it must be a finite number of Hz")
        if not f > 0:
            fail(name, f"{label}: {what} must be > 0 Hz, got {g6(f)}")
        # shape
        try:
            nodes = [int(n) for n in np.asarray(d["node_nums"]).reshape(-1)]
            vals = np.column_stack([np.asarray(d[f"r{c + 1}"]).reshape(-1) for c in range(ndv)])
        except (KeyError, TypeError, ValueError):
            fail(name, f"{label}: incomplete node data")
        if not nodes:
            fail(name, f"{label}: no node data (every value zero)")
        if vals.shape[0] != len(nodes):
            fail(name, f"{label}: {len(nodes)} node numbers but {vals.shape[0]} value sets")
        bad = ~np.isfinite(vals)
        if bad.any():
            j, c = np.argwhere(bad)[0]
            v = vals[j, c]
            kind = "NaN" if (np.isnan(v.real) or np.isnan(getattr(v, "imag", 0.0))) else "inf"
            fail(name, f"{label}: shape of node {nodes[j]} is {kind} ({WORDS[COMPONENTS[c]]})")
        first = {}
        for j, n in enumerate(nodes):
            if n in first:
                fail(name, f"{label}: node {n} appears twice")
            first[n] = j
        if np.iscomplexobj(vals):
            vals, imag = _real_shape(vals)
            if imag > 0.1:
                warnings.warn(f"{name}: {label}: the mode shape is complex (imaginary part {100 * imag:.0f} % "
                              f"of it after the best rotation); using its real part", UFFWarning, stacklevel=3)
        full = np.zeros((len(nodes), 6))
        full[:, :ndv] = vals.real
        modes.append({"label": label, "freq": f, "values": dict(zip(nodes, full))})
    if not modes:
        kinds = ", ".join(f"{n} of analysis type {a} ({_ANALYSIS.get(a, 'unknown')})" for a, n in skipped.items())
        fail(name, f"dataset 55 holds no modes (analysis type 2 normal mode, or 3 / 7 complex eigenvalue): "
                   f"its records: {kinds}")
    if skipped:
        kinds = ", ".join(f"{n} of analysis type {a} ({_ANALYSIS.get(a, 'unknown')})" for a, n in skipped.items())
        warnings.warn(f"{name}: ignored the dataset 55 records that are not modes: {kinds}", UFFWarning, stacklevel=3)
    return modes


def _ignored(name, data, nodes, modes, view):
    """Warn about components the model does not have that are not zero; return the kept ones."""
    kept = IN_PLANE if view is None else view.kept
    plane = view is None or view.dim == 2
    kept_max = np.abs(data[:, list(kept), :]).max(axis=(0, 1))
    for c in range(6):
        if c in kept:
            continue
        a = np.abs(data[:, c, :])
        if not a.any():
            continue
        i, k = np.unravel_index(int(np.argmax(a)), a.shape)
        ratio = a[i, k] / kept_max[k] if kept_max[k] > 0 else float("inf")
        if plane and c not in IN_PLANE:
            ref, why = "in-plane", "the model is a plane frame in x-y"
        else:
            ref, why = "kept", f"the model has no {WORDS[COMPONENTS[c]]} dofs"
        warnings.warn(f"{name}: {_PLURAL[c]} are not zero at {int(np.count_nonzero(a.any(axis=1)))} node(s) "
                      f"(largest: {g6(ratio)} times the largest {ref} value, node {nodes[i]}, {modes[k]['label']}); "
                      f"{why}, so they are ignored", UFFWarning, stacklevel=3)
    return kept


# --------------------------------------------------------------------------
# Public functions
# --------------------------------------------------------------------------
def load_test_uff(path: str | Path, model: object | None = None, tol: float | None = None,
                  n_modes: int | None = None) -> TestData:
    """Read measured modes from a UFF/UNV file: ``TestData`` (Hz, shapes per sensor).

    ``model``: a ``Frame2D`` (plane frame in x-y: ``ux``, ``uy``, ``rz`` are
    kept), a 3D model (``Frame3D``: all six components) or a
    ``ParametricModel`` (its ``dof_labels`` and ``dof_coords``; 3D when its
    coordinates have 3 columns).  Test nodes map to its nodes -- by id when
    every measured test node id is a model node and ``tol`` is None, else by
    nearest coordinates (dataset 15 / 2411; x, y, z) within ``tol`` metres
    (default 1 % of the model's bounding-box diagonal); no measured dof may be
    fixed by a support or missing from the model's dofs.  Without a model,
    the file is read as for a plane frame and sensors keep the file's node
    ids.  Shape values are turned from each node's displacement coordinate
    system to global axes first.  ``n_modes``: keep the lowest ``n_modes``
    modes.  Modes are sorted by frequency; sensors follow the file's node
    order, components in the order ux, uy, uz, rx, ry, rz per node.
    """
    name, sets = _open(path)
    view = model_view(model, name)
    systems = Systems(name, sets)
    coords, disp_cs = node_coordinates(name, sets, systems)
    modes = _modes(name, sets)
    modes.sort(key=lambda m: m["freq"])
    if n_modes is not None:
        if isinstance(n_modes, bool) or not isinstance(n_modes, (int, np.integer)) or n_modes < 1:
            fail(name, f"the number of modes must be a positive integer, got {n_modes!r}")
        if n_modes > len(modes):
            fail(name, f"{n_modes} modes asked for but the file has {len(modes)}")
        modes = modes[:n_modes]
    to_global(name, modes, disp_cs, systems, IN_PLANE if view is None else view.kept)
    if systems.undefined:
        cs = sorted(systems.undefined)
        warnings.warn(f"{name}: the nodes refer to coordinate system{'s' if len(cs) > 1 else ''} "
                      f"{', '.join(map(str, cs))}, which the file does not define (dataset 18 or 2420); "
                      f"taken as the global system", UFFWarning, stacklevel=2)

    nodes = list(dict.fromkeys(n for m in modes for n in m["values"]))  # file order
    data = np.zeros((len(nodes), 6, len(modes)))
    row = {n: i for i, n in enumerate(nodes)}
    for k, m in enumerate(modes):
        for n, v in m["values"].items():
            data[row[n], :, k] = v
    kept = _ignored(name, data, nodes, modes, view)

    # sensors: kept components not zero in every mode
    sensor_rows = [(i, c) for i in range(len(nodes)) for c in kept if np.any(data[i, c, :])]
    words = ", ".join(WORDS[COMPONENTS[c]] for c in kept)
    if not sensor_rows:
        if kept == IN_PLANE:
            fail(name, "every x translation, y translation and rotation about z is zero: nothing was measured in "
                       "the model's x-y plane")
        fail(name, f"every value the model has a dof for ({words}) is zero: nothing was measured")
    shapes = np.array([data[i, c, :] for i, c in sensor_rows]).reshape(len(sensor_rows), len(modes))
    for k, m in enumerate(modes):
        if not np.any(shapes[:, k]):
            if kept == IN_PLANE:
                fail(name, f"{m['label']}: every in-plane value (x, y translation, rotation about z) is zero")
            fail(name, f"{m['label']}: every value the model has a dof for ({words}) is zero")
    measured = list(dict.fromkeys(nodes[i] for i, _ in sensor_rows))
    mapping = map_nodes(name, measured, coords, view, tol)
    sensors = []
    for i, c in sensor_rows:
        n, dof = nodes[i], COMPONENTS[c]
        mn = mapping[n]
        if view is not None:
            which = f"test node {n}" + (f" (model node {mn})" if mn != n else "")
            k = int(np.argmax(np.abs(data[i, c, :])))
            value = f"measured ({g6(float(data[i, c, k]))} in {modes[k]['label']})"
            if dof in view.supports.get(mn, ()):
                fail(name, f"{which} {dof}: {value} but the model's support fixes that dof; remove it from the "
                           f"file or free it in the model")
            if view.free is not None and (mn, dof) not in view.free:
                fail(name, f"{which} {dof}: {value} but the model {view.name!r} has no free dof {dof} at node "
                           f"{mn}")
        sensors.append((mn, dof))
    return TestData(tuple(sensors), np.array([m["freq"] for m in modes]), shapes, source=name)


def save_test_uff(path: str | Path, test: TestData, model: object | None = None) -> str | Path:
    """Write ``test`` (a ``TestData``) as a UFF file; returns ``path``.

    Dataset 15 holds the sensor nodes' coordinates (x, y, z; z = 0 for a
    plane frame) when ``model`` (a frame model or a ``ParametricModel`` with
    ``dof_coords``) gives them; then one dataset 55 (normal mode,
    displacement, global axes) per mode: x, y, z translations per node, and
    rotations about x, y, z when a sensor is a rotation.  Sensors may be any of
    ``ux uy uz rx ry rz``; with a model, only the components it has.  Values
    are written with 6 significant digits (pyuff's E13.5); ``freq_std`` /
    ``shape_std`` have no place in UFF and are not written.
    """
    pyuff = _pyuff()
    p = Path(path)
    name = p.name or str(path)
    src = getattr(test, "source", "test data")
    view = model_view(model, name)
    allowed = COMPONENTS if view is None else tuple(COMPONENTS[c] for c in view.kept)
    nodes, rows = [], {}
    for k, (n, dof) in enumerate(test.sensors):
        if isinstance(n, (bool, np.bool_)) or not isinstance(n, (int, np.integer)):
            raise InputError(f"{src}: sensor {k + 1}: node {n!r}: only integer node ids can be saved to UFF")
        if dof not in allowed:
            of = "" if view is None else f" for the model {view.name!r}"
            raise InputError(f"{src}: sensor {k + 1}: dof {dof!r} cannot be saved to UFF{of}; "
                             f"choose from {', '.join(allowed)}")
        if n not in rows:
            rows[n] = len(nodes)
            nodes.append(int(n))
    rot = any(d in ("rx", "ry", "rz") for _, d in test.sensors)
    ndv = 6 if rot else 3
    if view is not None:
        missing = [n for n in nodes if n not in view.nodes]
        if missing:
            raise InputError(f"{src}: sensor node {missing[0]} is not in the model {getattr(model, 'name', '')!r}")
    if test.freq_std is not None or test.shape_std is not None:
        warnings.warn(f"{name}: UFF has no place for frequency_std / shape_std; they are not written",
                      UFFWarning, stacklevel=2)
    sets = []
    if view is not None:
        xyz = np.array([view.nodes[n] for n in nodes])
        if np.all(np.isfinite(xyz)):
            sets.append({"type": 15, "node_nums": np.array(nodes, dtype=int),
                         "def_cs": np.zeros(len(nodes), dtype=int), "disp_cs": np.zeros(len(nodes), dtype=int),
                         "color": np.zeros(len(nodes), dtype=int),
                         "x": xyz[:, 0].copy(), "y": xyz[:, 1].copy(), "z": xyz[:, 2].copy()})
        else:
            n = nodes[int(np.flatnonzero(~np.all(np.isfinite(xyz), axis=1))[0])]
            warnings.warn(f"{name}: the model gives no coordinates of sensor node {n}; no node coordinates "
                          f"(dataset 15) are written", UFFWarning, stacklevel=2)
    idx = {d: COMPONENTS.index(d) for d in COMPONENTS}
    ident = " ".join(str(src).split())[:80] or "NONE"
    for k in range(test.n_modes):
        vals = np.zeros((len(nodes), 6))
        for s, (n, dof) in enumerate(test.sensors):
            vals[rows[n], idx[dof]] = test.shapes[s, k]
        d = {"type": 55, "id1": "cre_nlp test data", "id2": ident, "id3": "NONE", "id4": f"Mode {k + 1}",
             "id5": "NONE", "model_type": 1, "analysis_type": 2, "data_ch": 3 if rot else 2,
             "spec_data_type": 8, "load_case": 1, "mode_n": k + 1, "freq": float(test.freq[k]),
             "modal_m": 0.0, "modal_damp_vis": 0.0, "modal_damp_his": 0.0,
             "node_nums": np.array(nodes, dtype=int)}
        for c in range(ndv):
            d[f"r{c + 1}"] = vals[:, c].copy()
        sets.append(d)
    try:
        pyuff.UFF(str(p)).write_sets(sets, mode="overwrite")
    except Exception as exc:  # noqa: BLE001  (pyuff: any failure becomes a one-line error)
        fail(name, f"cannot write the UFF file: {exc}")
    return path
