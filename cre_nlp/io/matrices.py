"""FE matrices from other codes as models: Matrix Market, MATLAB and Nastran OP4 files.

Model file (SI units; file names relative to the model file's folder)::

    {"name": "...",
     "matrices": {"K0": REF, "M0": REF,
                  "substructures": [{"name": "deck_1", "K": REF, "M": REF,      (K, M or both)
                                     "bounds": [0.5, 2.0],                    (optional)
                                     "factor": 1.2}, ...],                    (optional, default 1)
                  "dofs": [[1, "ux"], [1, "uy"], ...] | "dofs.csv" | "numbered",
                  "nodes": [{"id": 1, "x": 0.0, "y": 0.0, "z": 0.0}, ...] | "nodes.csv"}}  (optional)

``REF`` is ``"K.mtx"`` (Matrix Market), ``"K.mat"`` (MATLAB v4-v7: the file's
only matrix variable) or ``"K.op4"`` (Nastran OUTPUT4, ASCII; needs
pyNastran), or ``{"file": "model.mat", "name": "K_Frame"}`` to pick one
matrix of a file that holds several.  Integer-typed matrices are cast to float.

    K(p) = K0 + sum_j p_j K_j,     M(p) = M0 + sum_j p_j M_j

with one factor 1 + p_j per substructure on its K_j and M_j (built by
``ParametricModel.from_matrices``); a substructure's ``factor`` f (an updated
model, as ``cre-nlp update --updated-model`` writes it) makes the model's
nominal K0 + (f - 1) K_j, M0 + (f - 1) M_j, with p_j = 0 there and its bounds
still on the factor from the file's K0; the substructures' stiffness matrices are
also the zones of the error map.  Every matrix must be symmetric (to
``SYMMETRY_TOLERANCE``), finite and of K0's size, and a substructure may act
only on rows where K0 has entries.  Row k
of every matrix is the DOF ``dofs[k]`` = (node, dof), dof in ux, uy, uz, rx,
ry, rz; ``"numbered"`` labels row k ``(k + 1, "dof")`` when the DOF map is
unknown.  ``nodes`` gives coordinates (``ParametricModel.dof_coords``, NaN
without them).

Test file of modes kept in a .mat file (``test_from_mat``)::

    {"mat": {"file": "modes.mat",
             "frequencies": VAR (Hz) | "eigenvalues": VAR ((rad/s)^2),
             "frequency_std": VAR | "eigenvalue_std": VAR,            (optional)
             "shapes": VAR (n_sensors x n_modes), "shape_std": VAR,   (optional)
             "sensors": {"file": "model.mat", "name": VAR} | [[node, dof], ...]}}

``VAR`` names a variable of ``file``; sensors given as a variable are 1-based
matrix rows, i.e. the DOFs ``(k, "dof")`` of a ``"numbered"`` model.

Anything wrong raises ``InputError`` with one line naming the file, the item
and the problem.  The matrix files themselves are read by
``cre_nlp.io.matrix_files``; ``cre_nlp.io.matrix_export.export_matrix_model``
writes a ``ParametricModel`` (e.g. a frame's) in these formats, and
``cre_nlp.hypotheses.matrix.matrix_hypotheses`` adds the model-form hypotheses
``diagnose`` screens (point masses, springs to ground) to a matrix model whose
DOFs are mapped to nodes.
"""
from __future__ import annotations

import math
import os
import re
from dataclasses import replace
from pathlib import Path

import numpy as np
import scipy.sparse as sp

from cre_nlp.data.testdata import TestData
from cre_nlp.errors import InputError
from cre_nlp.io.jsonfile import Checker as _Check
from cre_nlp.io.jsonfile import describe as _describe
from cre_nlp.io.jsonfile import read_json as _read_json
from cre_nlp.io.matrix_files import DOF_NAMES, NUMBERED_DOF
from cre_nlp.io.matrix_files import MatrixFiles as _Files
from cre_nlp.io.matrix_files import matrix_error as _fail
from cre_nlp.io.matrix_files import read_checked as _read
from cre_nlp.io.matrix_files import table_rows as _table_rows
from cre_nlp.model.parametric import ParametricModel

__all__ = ["load_mat_test", "load_matrix_model", "matrix_model_from_dict", "test_from_mat", "updated_model_dict"]

#: a matrix is symmetric when max |A - A^T| <= SYMMETRY_TOLERANCE max |A| (round-off of the exporting code)
SYMMETRY_TOLERANCE = 1e-8

_MATRICES_REQUIRED = ("K0", "M0", "substructures", "dofs")
_MATRICES_OPTIONAL = ("nodes",)


# --------------------------------------------------------------------------
# DOF map and nodes
# --------------------------------------------------------------------------
def _label_text(label):
    node, dof = label
    return f"dof {node}" if dof == NUMBERED_DOF else f"node {node} {dof}"


def _parse_pairs(ck, items, where):
    """[(node, dof)] from a list of [node, dof] pairs."""
    ck.lst(items, where, nonempty=True)
    out, first = [], {}
    for k, item in enumerate(items):
        at = f"{where}[{k}]"
        if not isinstance(item, list) or len(item) != 2:
            ck.bad(at, f"must be a [node, dof] pair, got {_describe(item)}")
        node = ck.integer(item[0], f"{at}: node")
        dof = item[1]
        if not isinstance(dof, str) or dof not in DOF_NAMES:
            ck.fail(at, f"unknown dof {_describe(dof)} of node {node}; choose from {', '.join(DOF_NAMES)}")
        if (node, dof) in first:
            ck.fail(at, f"node {node} {dof} is listed twice (also row {first[(node, dof)] + 1})")
        first[(node, dof)] = k
        out.append((node, dof))
    return out


def _parse_dofs(ck, files, spec, n):
    """Row labels (node, dof) of the matrices; ``spec``: "numbered", a list of pairs or a file."""
    if spec == "numbered":
        return [(k + 1, NUMBERED_DOF) for k in range(n)], False
    if isinstance(spec, str):
        suffix = Path(spec).suffix.lower()
        if suffix == ".json":
            path = files.path(spec, "dofs")
            try:
                items, name = _read_json(path)
            except InputError as exc:
                raise _fail(files.source, "dofs", str(exc)) from None
            labels = _parse_pairs(ck, items, f"dofs ({name})")
        elif suffix in (".csv", ".txt"):
            rows, name = _table_rows(files, spec, "dofs", (2,))
            items = []
            for line, (node, dof) in rows:
                if not re.fullmatch(r"[+-]?\d{1,15}", node):
                    ck.fail(f"dofs ({name} line {line})", f"node must be an integer, got {node!r}")
                items.append([int(node), dof])
            labels = _parse_pairs(ck, items, f"dofs ({name})")
        else:
            ck.bad("dofs", f"must be \"numbered\", a list of [node, dof] pairs or a .json, .csv or .txt file, "
                            f"got {_describe(spec)}")
    else:
        labels = _parse_pairs(ck, spec, "dofs")
    if len(labels) != n:
        ck.fail("dofs", f"maps {len(labels)} rows but K0 has {n}")
    return labels, True


def _parse_nodes(ck, files, spec):
    """{node: (x, y, z)} from a list of {"id", "x", "y", "z"} (z optional) or a .csv/.txt table."""
    out = {}
    if isinstance(spec, str):
        rows, name = _table_rows(files, spec, "nodes", (3, 4))
        for line, fields in rows:
            where = f"nodes ({name} line {line})"
            try:
                nid, xyz = int(fields[0]), [float(f) for f in fields[1:]]
            except ValueError:
                ck.fail(where, f"expected id, x, y, z numbers, got {', '.join(fields)}")
            if not all(math.isfinite(v) for v in xyz):
                ck.fail(where, "coordinates must be finite")
            if nid in out:
                ck.fail(where, f"duplicate node id {nid}")
            out[nid] = tuple(xyz + [0.0] * (3 - len(xyz)))
        return out
    for k, item in enumerate(ck.lst(spec, "nodes", nonempty=True)):
        where = f"nodes[{k}]"
        ck.obj(item, where, ("id", "x", "y"), ("z",))
        nid = ck.integer(item["id"], f"{where}: id")
        if nid in out:
            ck.fail("nodes", f"duplicate node id {nid}")
        out[nid] = tuple(ck.number(item[c], f"node {nid}: {c}") if c in item else 0.0 for c in ("x", "y", "z"))
    return out


# --------------------------------------------------------------------------
# Checking matrices
# --------------------------------------------------------------------------
def _check_square(ck, A, what, n=None):
    r, c = A.shape
    if r != c:
        ck.fail(what, f"is {r} x {c}, not square")
    if n is not None and r != n:
        ck.fail(what, f"is {r} x {r} but K0 is {n} x {n}")


def _check_symmetric(ck, A, what, labels):
    """Symmetric to ``SYMMETRY_TOLERANCE`` of the largest entry; else say where the largest asymmetry is."""
    D = (A - A.T).tocoo()
    if D.nnz == 0:
        return
    big = float(abs(A).max())
    k = int(np.argmax(np.abs(D.data)))
    gap = abs(float(D.data[k]))
    if gap <= SYMMETRY_TOLERANCE * big:
        return
    i, j = sorted((int(D.row[k]), int(D.col[k])))
    ck.fail(what, f"is not symmetric: entry (row {i + 1}, column {j + 1}) = {A[i, j]:.6g} but (row {j + 1}, "
                  f"column {i + 1}) = {A[j, i]:.6g} ({_label_text(labels[i])} / {_label_text(labels[j])}); "
                  f"the asymmetry is {gap / big:.3g} of the largest entry (at most {SYMMETRY_TOLERANCE:g})")


def _check_inside(ck, A, what, k0_rows, labels):
    """No entry of A on a row (or column) where K0 has no entries at all."""
    used = np.zeros(A.shape[0], dtype=bool)
    c = A.tocoo()
    used[c.row] = True
    used[c.col] = True
    outside = np.flatnonzero(used & ~k0_rows)
    if len(outside):
        i = int(outside[0])
        more = f" (and {len(outside) - 1} more)" if len(outside) > 1 else ""
        ck.fail(what, f"has entries on row {i + 1} ({_label_text(labels[i])}){more}, where K0 has none: a "
                      f"substructure acts on DOFs of K0 only")


def _check_bounds(ck, b, where):
    ck.lst(b, where)
    if len(b) != 2:
        ck.bad(where, f"must be [low, high], got {len(b)} values")
    lo, hi = (ck.number(v, f"{where} value {k + 1}") for k, v in enumerate(b))
    if not (0 <= lo < 1 < hi):
        ck.bad(where, f"must be factors with 0 <= low < 1 < high, got [{lo:g}, {hi:g}]")
    return lo, hi


# --------------------------------------------------------------------------
# The model
# --------------------------------------------------------------------------
def matrix_model_from_dict(spec: dict, base_dir: str | Path, source: str, name: str,
                           data_dir: str | Path | None = None) -> ParametricModel:
    """``ParametricModel`` from the "matrices" object of a model file.

    ``base_dir``: the model file's folder (file names are relative to it);
    ``source``: the model file's name in messages; ``name``: the model's name.
    ``data_dir``: read every matrix and table file by its name from this
    folder instead (data kept elsewhere)."""
    ck = _Check(source)
    ck.obj(spec, "matrices", _MATRICES_REQUIRED, _MATRICES_OPTIONAL)
    files = _Files(base_dir, source, data_dir)

    K0, item = _read(files, spec["K0"], "K0")
    _check_square(ck, K0, item)
    n = K0.shape[0]
    labels, mapped = _parse_dofs(ck, files, spec["dofs"], n)
    _check_symmetric(ck, K0, item, labels)
    M0, item = _read(files, spec["M0"], "M0")
    _check_square(ck, M0, item, n)
    _check_symmetric(ck, M0, item, labels)
    k0_rows = np.diff(K0.indptr) > 0  # K0 symmetric: its nonempty columns are its nonempty rows

    parts, masses, bounds, stiff, factors = _substructures(ck, files, spec["substructures"], n, labels, k0_rows)
    pm = ParametricModel.from_matrices(K0, M0, parts, dof_labels=labels, name=name, source=source, bounds=bounds)
    pm = _with_masses_and_factors(pm, masses, stiff, factors)
    coords = _dof_coords(ck, files, spec, labels, mapped)
    return replace(pm, dof_coords=coords, _cache={})


def _substructures(ck, files, items, n, labels, k0_rows):
    """The substructures, checked: (parts [(name, K_j)], {name: M_j}, {name: bounds}, the names
    with a stiffness matrix, {name: factor})."""
    parts, masses, bounds, seen, stiff, factors = [], {}, {}, set(), set(), {}
    for k, item in enumerate(ck.lst(items, "substructures", nonempty=True)):
        where = f"substructures[{k}]"
        ck.obj(item, where, ("name",), ("K", "M", "bounds", "factor"))
        nm = ck.string(item["name"], f"{where}: name")
        if not nm.strip():
            ck.bad(f"{where}: name", "is empty")
        where = f"substructure {nm!r}"
        if nm in seen:
            ck.fail("substructures", f"duplicate substructure name {nm!r}")
        seen.add(nm)
        if "K" not in item and "M" not in item:
            ck.fail(where, "needs a stiffness matrix \"K\", a mass matrix \"M\" or both")
        mats = {}
        for which in ("K", "M"):
            if which in item:
                A, what = _read(files, item[which], f"{where}: {which}")
                _check_square(ck, A, what, n)
                _check_symmetric(ck, A, what, labels)
                _check_inside(ck, A, what, k0_rows, labels)
                mats[which] = A
        parts.append((nm, mats.get("K", sp.csc_matrix((n, n)))))
        if "K" in mats:
            stiff.add(nm)
        if "M" in mats:
            masses[nm] = mats["M"]
        if "bounds" in item:
            bounds[nm] = _check_bounds(ck, item["bounds"], f"{where}: bounds")
        if "factor" in item:
            f = ck.number(item["factor"], f"{where}: factor")
            lo, hi = bounds.get(nm, (0.0, math.inf))
            if not (f > 0 and lo <= f <= hi):
                ck.bad(f"{where}: factor", f"must be positive and within its bounds [{lo:g}, {hi:g}], got {f:g}")
            factors[nm] = f
    return parts, masses, bounds, stiff, factors


def _with_masses_and_factors(pm, masses, stiff, factors):
    """``pm`` with each substructure's mass matrix on its parameter, and the nominal of each
    substructure with a ``factor`` moved to it."""
    if masses:
        params = []
        for par in pm.parameters:
            nm = par.key[0]
            if nm in masses:
                words = "stiffness and mass" if nm in stiff else "mass"
                par = replace(par, dM_sparse=masses[nm], text=f"substructure {nm}: {words}")
            params.append(par)
        pm = replace(pm, parameters=tuple(params), _cache={})
    if factors:  # an updated model: K0 + (f - 1) K_j, the substructure's nominal moved to f
        p = np.zeros(pm.n_params)
        at = [pm.param_index((nm,)) for nm in factors]
        p[at] = [factors[nm] - 1.0 for nm in factors]
        pm, _ = pm.rebased(p, at)
    return pm


def _dof_coords(ck, files, spec, labels, mapped):
    """(n_dofs, 3) coordinates of every row's node from ``spec["nodes"]``; NaN without them."""
    coords = np.full((len(labels), 3), np.nan)
    if "nodes" in spec:
        if not mapped:
            ck.fail("nodes", "need a dofs map of [node, dof] pairs; \"numbered\" rows have no nodes")
        xyz = _parse_nodes(ck, files, spec["nodes"])
        for i, (node, _) in enumerate(labels):
            if node not in xyz:
                ck.fail("nodes", f"node {node} (row {i + 1} of dofs) has no coordinates")
            coords[i] = xyz[node]
    return coords


def load_matrix_model(path: str | Path, data_dir: str | Path | None = None) -> ParametricModel:
    """Read a model file with a "matrices" object: ``ParametricModel``.

    ``data_dir``: read the referenced files by their names from this folder."""
    data, name = _read_json(path)
    ck = _Check(name)
    ck.obj(data, "", ("matrices",), ("name",))
    model_name = ck.string(data["name"], "name") if "name" in data else Path(path).stem
    return matrix_model_from_dict(data["matrices"], Path(path).parent, source=name, name=model_name,
                                  data_dir=data_dir)


def updated_model_dict(path: str | Path, factors: dict, out_path: str | Path) -> dict:
    """The model file ``path`` (a "matrices" object) with each substructure's ``factor``
    multiplied by ``factors[name]`` (the update's factors on the file's model), its file
    names made relative to ``out_path``'s folder: the updated model's JSON structure."""
    data, _ = _read_json(path)
    base, out_dir = Path(path).resolve().parent, Path(out_path).resolve().parent

    def moved(ref):
        if isinstance(ref, dict) and "file" in ref:
            return {**ref, "file": moved(ref["file"])}
        if isinstance(ref, str) and ref != "numbered":
            return os.path.relpath(base / ref, out_dir)
        return ref

    spec = data["matrices"]
    for key in ("K0", "M0", "dofs", "nodes"):
        if key in spec:
            spec[key] = moved(spec[key])
    for item in spec["substructures"]:
        for which in ("K", "M"):
            if which in item:
                item[which] = moved(item[which])
        f = float(item.get("factor", 1.0)) * float(factors.get(item["name"], 1.0))
        if f != 1.0:
            item["factor"] = f
    return data


# --------------------------------------------------------------------------
# Test data kept in .mat files
# --------------------------------------------------------------------------
_MAT_TEST_REQUIRED = ("file", "shapes", "sensors")
_MAT_TEST_OPTIONAL = ("frequencies", "eigenvalues", "frequency_std", "eigenvalue_std", "shape_std")


def test_from_mat(spec: dict, base_dir: str | Path, source: str, data_dir: str | Path | None = None) -> TestData:
    """``TestData`` from the "mat" object of a test file (modes identified and kept in
    MATLAB): frequencies (Hz) or eigenvalues ((rad/s)^2), optional std of either
    (d lam = 8 pi^2 f df), shapes (n_sensors x n_modes) with optional std, and the
    sensors: a variable of 1-based matrix rows (``(k, "dof")``, for "numbered"
    models) or a list of [node, dof] pairs.  ``data_dir``: read the files by
    their names from this folder instead.  The checks every test file gets
    (frequency range, shape scale: ``cre_nlp.io.testfiles``) are ``io.load_test``'s."""
    ck = _Check(source)
    ck.obj(spec, "mat", _MAT_TEST_REQUIRED, _MAT_TEST_OPTIONAL)
    files = _Files(base_dir, source, data_dir)
    file = spec["file"]

    def var(key):
        name = ck.string(spec[key], f"mat: {key}")
        value, desc = files.matrix({"file": file, "name": name}, f"mat: {key}")
        where = f"mat: {key} ({desc})"
        if sp.issparse(value):
            value = value.toarray()
        if not isinstance(value, np.ndarray) or value.dtype.kind not in "biuf":
            kind = "complex" if isinstance(value, np.ndarray) and value.dtype.kind == "c" else "not numeric"
            ck.fail(where, f"must be a real numeric array, got one that is {kind}")
        value = np.asarray(value, dtype=float)
        if not np.all(np.isfinite(value)):
            ck.fail(where, "has NaN or inf entries")
        return value, where

    which = [k for k in ("frequencies", "eigenvalues") if k in spec]
    if len(which) != 1:
        ck.fail("mat", "give exactly one of \"frequencies\" (Hz) and \"eigenvalues\" ((rad/s)^2), got "
                       f"{' and '.join(which) or 'neither'}")
    values, where = var(which[0])
    values = values.ravel()
    if values.size == 0 or not np.all(values > 0):
        ck.fail(where, "must be positive values, one per mode")
    freq = values if which[0] == "frequencies" else np.sqrt(values) / (2 * math.pi)
    n_modes = len(freq)

    stds = [k for k in ("frequency_std", "eigenvalue_std") if k in spec]
    if len(stds) > 1:
        ck.fail("mat", "give at most one of \"frequency_std\" and \"eigenvalue_std\"")
    freq_std = None
    if stds:
        std, where = var(stds[0])
        std = std.ravel()
        if len(std) != n_modes:
            ck.fail(where, f"has {len(std)} values but there are {n_modes} modes")
        if np.any(std < 0):
            ck.fail(where, "must be >= 0")
        freq_std = std if stds[0] == "frequency_std" else std / (8 * math.pi**2 * freq)  # d lam = 8 pi^2 f df

    shapes, where = var("shapes")
    if shapes.ndim == 1:
        shapes = shapes.reshape(-1, 1)
    if shapes.ndim != 2 or shapes.shape[1] != n_modes:
        hint = " (transposed? rows are sensors, columns modes)" if shapes.ndim == 2 and shapes.shape[0] == n_modes \
            else ""
        ck.fail(where, f"has shape {shapes.shape} but must be n_sensors x {n_modes} modes{hint}")
    n_sensors = shapes.shape[0]
    for i in range(n_modes):
        if not np.any(shapes[:, i]):
            ck.fail(where, f"mode {i + 1} is all zeros")
    shape_std = None
    if "shape_std" in spec:
        shape_std, where_s = var("shape_std")
        if shape_std.shape != shapes.shape:
            ck.fail(where_s, f"has shape {shape_std.shape} but the shapes are {shapes.shape}")
        if np.any(shape_std < 0):
            ck.fail(where_s, "must be >= 0")

    sensors = _mat_sensors(ck, files, file, spec["sensors"])
    if len(sensors) != n_sensors:
        ck.fail("mat: sensors", f"lists {len(sensors)} sensors but the shapes have {n_sensors} rows")
    return TestData(tuple(sensors), freq, shapes, freq_std, shape_std, source=source)


test_from_mat.__test__ = False  # not a pytest test


def _mat_sensors(ck, files, file, spec):
    if isinstance(spec, list):
        return _parse_pairs(ck, spec, "mat: sensors")
    if not isinstance(spec, dict):
        ck.bad("mat: sensors", f"must be {{\"file\": ..., \"name\": ...}} (1-based rows) or a list of "
                               f"[node, dof] pairs, got {_describe(spec)}")
    ck.obj(spec, "mat: sensors", ("name",), ("file",))
    name = ck.string(spec["name"], "mat: sensors: name")
    value, desc = files.matrix({"file": spec.get("file", file), "name": name}, "mat: sensors")
    where = f"mat: sensors ({desc})"
    rows = np.asarray(value.toarray() if sp.issparse(value) else value)
    if rows.dtype.kind not in "iuf" or rows.size == 0:
        ck.fail(where, "must be 1-based row numbers")
    rows = rows.astype(float).ravel()
    if not np.all(np.isfinite(rows)) or np.any(rows != np.round(rows)) or np.any(rows < 1):
        ck.fail(where, "must be 1-based row numbers (positive integers)")
    rows = rows.astype(np.int64)
    _, first, counts = np.unique(rows, return_index=True, return_counts=True)
    if np.any(counts > 1):
        k = int(np.flatnonzero(counts > 1)[0])
        ck.fail(where, f"row {rows[first[k]]} is listed twice")
    return [(int(k), NUMBERED_DOF) for k in rows]


def load_mat_test(path: str | Path, data_dir: str | Path | None = None) -> TestData:
    """Read a test file with a "mat" object: ``TestData``.

    ``data_dir``: read the referenced files by their names from this folder."""
    data, name = _read_json(path)
    ck = _Check(name)
    ck.obj(data, "", ("mat",))
    return test_from_mat(data["mat"], Path(path).parent, source=name, data_dir=data_dir)
