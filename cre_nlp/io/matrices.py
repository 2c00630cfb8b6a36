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
and the problem.  ``export_matrix_model`` writes a ``ParametricModel`` (e.g. a
frame's) in these formats, and ``matrix_hypotheses`` adds the model-form
hypotheses ``diagnose`` screens (point masses, springs to ground) to a matrix
model whose DOFs are mapped to nodes.
"""
from __future__ import annotations

import io
import json
import math
import os
import re
from dataclasses import replace
from pathlib import Path

import numpy as np
import scipy.io as sio
import scipy.sparse as sp

from cre_nlp.errors import InputError, require
from cre_nlp.io.files import read_bytes
from cre_nlp.io.jsonfile import Checker as _Check
from cre_nlp.io.jsonfile import describe as _describe
from cre_nlp.io.jsonfile import known
from cre_nlp.io.jsonfile import read_json as _read_json
from cre_nlp.model.parametric import Parameter, ParametricModel
from cre_nlp.data.testdata import TestData

__all__ = ["export_matrix_model", "load_mat_test", "load_matrix_model", "matrix_hypotheses",
           "matrix_model_from_dict", "read_matrix", "test_from_mat"]

#: the DOF names of a matrix row: translations, then rotations
DOF_NAMES = ("ux", "uy", "uz", "rx", "ry", "rz")
TRANSLATIONS = ("ux", "uy", "uz")
#: the label dof of every row of a "numbered" model
NUMBERED_DOF = "dof"
#: a matrix is symmetric when max |A - A^T| <= SYMMETRY_TOLERANCE max |A| (round-off of the exporting code)
SYMMETRY_TOLERANCE = 1e-8
#: matrix file formats by suffix
FORMATS = {".mtx": "Matrix Market", ".mat": "MATLAB", ".op4": "Nastran OP4"}
#: point-mass hypotheses: reference mass m_ref = this fraction of the model's total mass,
#: value m_ref p kg with p in [0, 20] (factor bounds 1 ... 21)
POINT_MASS_FRACTION = 0.05
POINT_MASS_BOUNDS = (1.0, 21.0)
#: spring-to-ground hypotheses: k_ref = this fraction of the DOF's diagonal entry of K0,
#: value k_ref p with p in [0, 1000] (up to 10 x the diagonal entry)
GROUND_SPRING_FRACTION = 1e-2
GROUND_SPRING_BOUNDS = (1.0, 1.0 + 1e3)
#: the hypothesis kinds of a matrix model ("element": the model's own substructure factors)
MATRIX_KINDS = ("element", "point_mass", "ground_spring")

_MATRICES_REQUIRED = ("K0", "M0", "substructures", "dofs")
_MATRICES_OPTIONAL = ("nodes",)


def _fail(source, where, problem, sep=": "):
    msg = f"{source}: {where}{sep}{problem}" if where else f"{source}: {problem}"
    return InputError(" ".join(msg.split()))  # one line whatever the input held


def _known(names, limit=30):
    return known(names, limit)


# --------------------------------------------------------------------------
# Reading matrix files
# --------------------------------------------------------------------------
class _Files:
    """The files of one model or test: paths resolved once, each file read once
    (a .mat or .op4 file holds several matrices)."""

    def __init__(self, base_dir, source, data_dir=None):
        self.base_dir = Path(base_dir)
        self.data_dir = None if data_dir is None else Path(data_dir)
        self.source = source
        self._read = {}

    def path(self, file, what):
        if not isinstance(file, str) or not file.strip():
            raise _fail(self.source, what, f"the file must be a file name, got {_describe(file)}")
        if self.data_dir is not None:
            return self.data_dir / Path(file).name
        return self.base_dir / file

    def variables(self, file, what):
        """{name: array or sparse matrix} of a .mat or .op4 file; one matrix {None: ...} for .mtx."""
        path = self.path(file, what)
        suffix = path.suffix.lower()
        if suffix not in FORMATS:
            raise _fail(self.source, what, f"{path.name}: unknown matrix file type {path.suffix or '(none)'!r}; "
                                           f"use {', '.join(f'{s} ({t})' for s, t in FORMATS.items())}")
        key = str(path)
        if key not in self._read:
            reader = {".mtx": _read_mtx, ".mat": _read_mat, ".op4": _read_op4}[suffix]
            try:
                self._read[key] = reader(path)
            except InputError as exc:
                raise _fail(self.source, what, str(exc)) from None
        return self._read[key], path.name

    def matrix(self, ref, what):
        """(array or sparse, description) of ``ref``: a file name or {"file": ..., "name": ...}."""
        if isinstance(ref, dict):
            ck = _Check(self.source)
            ck.obj(ref, what, ("file",), ("name",))
            file, name = ref["file"], ref.get("name")
            if name is not None:
                ck.string(name, f"{what}: name")
        elif isinstance(ref, str):
            file, name = ref, None
        else:
            raise _fail(self.source, what, f"must be a file name or {{\"file\": ..., \"name\": ...}}, "
                                           f"got {_describe(ref)}")
        found, fname = self.variables(file, what)
        if None in found:  # a Matrix Market file holds one matrix
            if name is not None:
                raise _fail(self.source, what, f"{fname}: a Matrix Market file holds one matrix; remove \"name\"")
            return found[None], fname
        if name is None:
            matrices = [k for k, v in found.items() if _is_matrix(v)]
            if len(matrices) != 1:
                raise _fail(self.source, what, f"{fname} holds {len(matrices)} matrices ({_known(matrices)}); "
                                               f"pick one with {{\"file\": \"{file}\", \"name\": ...}}")
            name = matrices[0]
        if name not in found:
            raise _fail(self.source, what, f"{fname} has no variable {name!r}; known: {_known(sorted(found))}")
        return found[name], f"{fname}:{name}"


def _is_matrix(v):
    return sp.issparse(v) or (isinstance(v, np.ndarray) and v.ndim == 2 and v.dtype.kind in "biuf")


def _read_mtx(path):
    raw, name = read_bytes(path)
    try:
        out = sio.mmread(io.BytesIO(raw))
    except Exception as exc:  # noqa: BLE001  (scipy raises ValueError, IndexError, ... on malformed files)
        raise InputError(f"{name}: cannot read the Matrix Market file: {exc}") from None
    return {None: out}


def _read_mat(path):
    raw, name = read_bytes(path)
    if raw[:20].startswith(b"MATLAB 7.3") or raw[512:520] == b"\x89HDF\r\n\x1a\n":
        raise _v73(name)
    try:
        out = sio.loadmat(io.BytesIO(raw))
    except NotImplementedError:  # scipy: "Please use HDF reader for matlab v7.3 files"
        raise _v73(name) from None
    except Exception as exc:  # noqa: BLE001  (a malformed file: ValueError, TypeError, OSError, ...)
        raise InputError(f"{name}: cannot read the MATLAB file: {exc}") from None
    return {k: v for k, v in out.items() if not k.startswith("__")}


def _v73(name):
    return InputError(f"{name}: MATLAB v7.3 (HDF5) files are not supported; save it with save(..., '-v7')")


def _read_op4(path):
    _, name = read_bytes(path, limit=0)  # a missing or non-regular file: the usual one-line error
    read_op4 = require("pyNastran.op4.op4", "op4", "reading Nastran OP4 files").read_op4
    try:
        found = read_op4(str(path), debug=False)
    except Exception as exc:  # noqa: BLE001  (pyNastran's errors on malformed files are of any type)
        raise InputError(f"{name}: cannot read the Nastran OP4 file: {type(exc).__name__}: {exc}") from None
    return {str(k).strip(): m.data for k, m in found.items()}


def _as_float_csc(value, source, what):
    """``value`` (array or sparse) as a float CSC matrix: 2-D, real, finite."""
    if sp.issparse(value):
        kind = value.dtype.kind
        mat = value
    else:
        if not isinstance(value, np.ndarray):
            raise _fail(source, what, f"is not a matrix (a {type(value).__name__})")
        kind = value.dtype.kind
        if kind in "biuf" and value.ndim != 2:
            raise _fail(source, what, f"is a {value.ndim}-D array of shape {value.shape}, not a matrix")
        mat = value
    if kind == "c":
        raise _fail(source, what, "has complex entries; a mass or stiffness matrix is real")
    if kind not in "biuf":
        raise _fail(source, what, f"is not a numeric matrix (numpy dtype {mat.dtype}: a MATLAB struct, cell or "
                                  f"char array?)")
    out = sp.csc_matrix(mat, dtype=float)
    out.sum_duplicates()
    out.eliminate_zeros()
    if not np.all(np.isfinite(out.data)):
        c = out.tocoo()
        k = int(np.flatnonzero(~np.isfinite(c.data))[0])
        raise _fail(source, what, f"has NaN or inf entries (the first at row {c.row[k] + 1}, column "
                                  f"{c.col[k] + 1}: {c.data[k]})")
    out.sort_indices()
    return out


def read_matrix(ref, base_dir, source, what, data_dir=None, files=None):
    """The matrix ``ref`` as a scipy.sparse CSC float matrix.

    ``ref``: a file name relative to ``base_dir`` (``.mtx``, ``.mat``: its only
    matrix variable, ``.op4``) or ``{"file": ..., "name": ...}``; ``source``
    (the model file) and ``what`` (the item, e.g. "substructure 'deck_1': K")
    name it in errors.  ``data_dir``: read the file by its name from this folder
    instead.  ``files``: a ``_Files`` shared by the matrices of one model."""
    return _read(files or _Files(base_dir, source, data_dir), ref, what)[0]


def _read(files, ref, what):
    """(matrix, item): the float CSC matrix ``ref`` and its name in messages, "K0 (K.mtx)"."""
    value, desc = files.matrix(ref, what)
    item = f"{what} ({desc})"
    return _as_float_csc(value, files.source, item), item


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


def _table_rows(files, ref, what, n_cols):
    """Rows of a .csv / .txt table (comma, semicolon, tab or blank separated; a header line
    and lines starting with # allowed): list of (line number, fields)."""
    path = files.path(ref, what)
    try:
        raw, name = read_bytes(path)
    except InputError as exc:
        raise _fail(files.source, what, str(exc)) from None
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise _fail(files.source, what, f"{name}: not UTF-8 text (byte {exc.start})") from None
    rows = []
    for k, line in enumerate(text.splitlines()):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        fields = [f for f in re.split(r"[,;\s]+", line) if f]
        if not rows and not re.fullmatch(r"[+-]?\d+", fields[0]):
            continue  # header
        if len(fields) not in n_cols:
            raise _fail(files.source, what, f"{name} line {k + 1}: expected {' or '.join(map(str, n_cols))} "
                                            f"columns, got {len(fields)}")
        rows.append((k + 1, fields))
    if not rows:
        raise _fail(files.source, what, f"{name}: no rows")
    return rows, name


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
def matrix_model_from_dict(spec, base_dir, source, name, data_dir=None):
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

    parts, masses, bounds, seen, stiff, factors = [], {}, {}, set(), set(), {}
    for k, item in enumerate(ck.lst(spec["substructures"], "substructures", nonempty=True)):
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

    pm = ParametricModel.from_matrices(K0, M0, parts, dof_labels=labels, name=name, source=source, bounds=bounds)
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

    coords = np.full((n, 3), np.nan)
    if "nodes" in spec:
        if not mapped:
            ck.fail("nodes", "need a dofs map of [node, dof] pairs; \"numbered\" rows have no nodes")
        xyz = _parse_nodes(ck, files, spec["nodes"])
        for i, (node, _) in enumerate(labels):
            if node not in xyz:
                ck.fail("nodes", f"node {node} (row {i + 1} of dofs) has no coordinates")
            coords[i] = xyz[node]
    return replace(pm, dof_coords=coords, _cache={})


def load_matrix_model(path, data_dir=None):
    """Read a model file with a "matrices" object: ``ParametricModel``.

    ``data_dir``: read the referenced files by their names from this folder."""
    data, name = _read_json(path)
    ck = _Check(name)
    ck.obj(data, "", ("matrices",), ("name",))
    model_name = ck.string(data["name"], "name") if "name" in data else Path(path).stem
    return matrix_model_from_dict(data["matrices"], Path(path).parent, source=name, name=model_name,
                                  data_dir=data_dir)


def updated_model_dict(path, factors, out_path):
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
# Writing a model
# --------------------------------------------------------------------------
def _substructure_name(par):
    key = par.key
    if len(key) == 1:
        return str(key[0])
    if par.hyp.name == "element":
        return f"element_{key[0]}_{key[1]}"
    return "_".join(str(k) for k in key)


def _slug(text):
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", str(text)).strip("_.") or "model"


def export_matrix_model(pm, folder, fmt="mtx", name=None):
    """Write ``pm`` as a matrix model: K0, M0 and every parameter's dK_j, dM_j, plus the
    model JSON file referencing them, its dofs and nodes; returns the JSON file's path.

    ``fmt``: "mtx" (one Matrix Market file per matrix), "mat" (one MATLAB file,
    variables K0, M0, K1, M1, ...) or "op4" (one ASCII Nastran OUTPUT4 file,
    same names; needs pyNastran).  Every parameter must be a factor (element,
    group or substructure kind): it becomes a substructure with its bounds.  The
    files are named after ``name`` (default the model's name).  Values are written
    with 17 significant digits (Matrix Market, OP4) or as doubles (MATLAB): they
    read back exactly."""
    if fmt not in ("mtx", "mat", "op4"):
        raise InputError(f"export: unknown matrix format {fmt!r}; choose from mtx, mat, op4")
    src = pm.source
    n = pm.n_dofs
    labels = list(pm.dof_labels)
    numbered = all(lab == (k + 1, NUMBERED_DOF) for k, lab in enumerate(labels))
    if not numbered:
        for lab in labels:
            if len(lab) != 2 or lab[1] not in DOF_NAMES or isinstance(lab[0], bool) \
                    or not isinstance(lab[0], (int, np.integer)):
                raise InputError(f"{src}: export: DOF {lab!r} cannot be written: a matrix model's rows are "
                                 f"(integer node, dof) with dof in {', '.join(DOF_NAMES)}")
    model_name = str(name if name is not None else pm.name)
    stem = _slug(model_name)
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)

    matrices = {"K0": pm.K0, "M0": pm.M0}  # variable name -> matrix
    subs, seen = [], set()
    tK, tM = pm.triplets("K"), pm.triplets("M")
    for j, par in enumerate(pm.parameters):
        if not par.hyp.is_factor:
            raise InputError(f"{src}: export: parameter {par.key!r} is a {par.hyp.name}; only factor parameters "
                             f"(element, group, substructure) can be written as substructures")
        nm = _substructure_name(par)
        if nm in seen:
            raise InputError(f"{src}: export: two parameters are both named {nm!r}")
        seen.add(nm)
        item = {"name": nm}
        for which, trip in (("K", tK), ("M", tM)):
            A = trip.matrix(n, select=[j])
            A.sum_duplicates()
            A.eliminate_zeros()
            if A.nnz:
                matrices[f"{which}{j + 1}"] = A
                item[which] = f"{which}{j + 1}"
        if len(item) == 1:
            raise InputError(f"{src}: export: parameter {par.key!r} changes neither K nor M")
        if par.bounds is not None:
            item["bounds"] = [float(par.bounds[0]), float(par.bounds[1])]
        subs.append(item)

    refs = _write_matrices(matrices, folder, stem, fmt, src)
    for item in subs:
        for which in ("K", "M"):
            if which in item:
                item[which] = refs[item[which]]
    spec = {"K0": refs["K0"], "M0": refs["M0"], "substructures": subs}
    if numbered:
        spec["dofs"] = "numbered"
    else:
        spec["dofs"] = [[int(node), str(dof)] for node, dof in labels]
        coords = pm.dof_coords
        if coords is not None and np.all(np.isfinite(coords)):
            xyz = {}
            for (node, _), c in zip(labels, np.asarray(coords, float)):
                xyz.setdefault(int(node), [float(v) for v in c] + [0.0] * (3 - len(c)))
            spec["nodes"] = [{"id": nid, "x": c[0], "y": c[1], "z": c[2]} for nid, c in xyz.items()]
    out = {"name": model_name, "comment": f"written by cre_nlp.io.matrices.export_matrix_model from {src}",
           "matrices": spec}
    path = folder / f"{stem}.json"
    path.write_text(json.dumps(out, indent=1, allow_nan=False) + "\n", encoding="utf-8")
    return path


def _write_matrices(matrices, folder, stem, fmt, src):
    """Write {variable: matrix}; returns {variable: REF of the model file}."""
    if fmt == "mtx":
        refs = {}
        for var, A in matrices.items():
            file = f"{stem}_{var}.mtx"
            # symmetry "AUTO": stored as symmetric only when exactly symmetric (else a half would be lost)
            sio.mmwrite(folder / file, sp.csc_matrix(A))  # shortest repr of each double: exact
            refs[var] = file
        return refs
    file = f"{stem}.{fmt}"
    if fmt == "mat":
        sio.savemat(folder / file, {var: sp.csc_matrix(A) for var, A in matrices.items()}, do_compression=True)
    else:
        what = "writing Nastran OP4 files"
        Matrix = require("pyNastran.op2.result_objects.matrix", "op4", what).Matrix
        OP4 = require("pyNastran.op4.op4", "op4", what).OP4
        # ASCII, 17 significant digits (format 3E23.16): exact; form 6 = symmetric, 1 = square
        op4 = {var: Matrix(var, 6 if abs(A - A.T).nnz == 0 else 1, sp.coo_matrix(A)) for var, A in matrices.items()}
        OP4().write_op4(str(folder / file), op4, name_order=list(op4), precision="double", is_binary=False)
    return {var: {"file": file, "name": var} for var in matrices}


# --------------------------------------------------------------------------
# Model-form hypotheses of a matrix model
# --------------------------------------------------------------------------
def matrix_hypotheses(pm, kinds=MATRIX_KINDS, nodes=None):
    """``(extended_pm, candidate_keys)``: ``pm`` with the model-form hypotheses of a
    matrix model added as parameters, and the keys ``diagnose`` screens.

    ``kinds``: "element" (the model's own parameters, its substructure factors),
    "point_mass" (a point mass at a node: dM = m_ref I on its ux, uy, uz rows,
    m_ref = ``POINT_MASS_FRACTION`` of the model's total mass, the sum of M0's
    translational diagonal over the number of translation directions present)
    and "ground_spring" (a spring to ground on a DOF: dK = k_ref on its diagonal,
    k_ref = ``GROUND_SPRING_FRACTION`` of K0's entry there; nominal 0).  Only
    rows mapped to a node (dof in ux ... rz) get hypotheses: a ``"numbered"``
    model's candidates are its substructures only.  ``nodes``: restrict the
    hypotheses to these nodes.  A hypothesis's zone is the zone with the most
    stiffness on its DOFs' diagonal."""
    kinds = tuple(kinds)
    for k in kinds:
        if k not in MATRIX_KINDS:
            raise InputError(f"{pm.source}: unknown hypothesis kind {k!r} for a matrix model; "
                             f"choose from {', '.join(MATRIX_KINDS)}")
    n = pm.n_dofs
    rows_of = {}  # node -> {dof: row}
    for i, lab in enumerate(pm.dof_labels):
        if len(lab) == 2 and lab[1] in DOF_NAMES:
            rows_of.setdefault(lab[0], {})[lab[1]] = i
    if nodes is not None:
        nodes = list(nodes)
        for nd in nodes:
            if nd not in rows_of:
                raise InputError(f"{pm.source}: node {nd!r} is not a node of the model's DOF map; "
                                 f"known: {_known(sorted(rows_of, key=str))}")
        rows_of = {nd: rows_of[nd] for nd in nodes}

    # zone stiffness on every DOF's diagonal: (n_zones, n)
    zt = pm.zones.trip
    diag = zt.rows == zt.cols
    zdiag = np.zeros((len(pm.zones.names), n))
    np.add.at(zdiag, (zt.owner[diag], zt.rows[diag]), zt.vals[diag])

    def zone_at(rows):
        s = zdiag[:, rows].sum(axis=1) if len(pm.zones.names) else np.zeros(0)
        return pm.zones.names[int(np.argmax(s))] if len(s) and s.max() > 0 else None

    existing = {par.key for par in pm.parameters}
    new = []
    if "point_mass" in kinds:
        trans = [i for i, lab in enumerate(pm.dof_labels) if len(lab) == 2 and lab[1] in TRANSLATIONS]
        n_dirs = len({pm.dof_labels[i][1] for i in trans})
        m_total = float(pm.M0.diagonal()[trans].sum()) / n_dirs if n_dirs else 0.0
        m_ref = POINT_MASS_FRACTION * m_total
        if m_ref > 0:
            for nd, dofs in rows_of.items():
                rows = [dofs[d] for d in TRANSLATIONS if d in dofs]
                if not rows or ("mass", nd) in existing:
                    continue
                k = len(rows)
                new.append(Parameter(key=("mass", nd), kind="point_mass", zone=zone_at(list(dofs.values())),
                                     dofs=np.array(rows, dtype=np.int64), dK=np.zeros((k, k)),
                                     dM=m_ref * np.eye(k), bounds=POINT_MASS_BOUNDS, node=nd, scale=m_ref,
                                     text=f"point mass at node {nd}"))
    if "ground_spring" in kinds:
        kd = pm.K0.diagonal()
        for nd, dofs in rows_of.items():
            for d in DOF_NAMES:
                i = dofs.get(d)
                if i is None or not kd[i] > 0 or ("ground", nd, d) in existing:
                    continue
                k_ref = GROUND_SPRING_FRACTION * float(kd[i])
                new.append(Parameter(key=("ground", nd, d), kind="ground_spring", zone=zone_at([i]),
                                     dofs=np.array([i], dtype=np.int64), dK=np.array([[k_ref]]),
                                     dM=np.zeros((1, 1)), bounds=GROUND_SPRING_BOUNDS, node=nd, dof=d,
                                     scale=k_ref, text=f"spring to ground at node {nd} {d}"))
    extended = replace(pm, parameters=tuple(pm.parameters) + tuple(new), _cache={})
    keys = ([par.key for par in pm.parameters] if "element" in kinds else []) + [par.key for par in new]
    return extended, keys


# --------------------------------------------------------------------------
# Test data kept in .mat files
# --------------------------------------------------------------------------
_MAT_TEST_REQUIRED = ("file", "shapes", "sensors")
_MAT_TEST_OPTIONAL = ("frequencies", "eigenvalues", "frequency_std", "eigenvalue_std", "shape_std")


def test_from_mat(spec, base_dir, source, data_dir=None):
    """``TestData`` from the "mat" object of a test file (modes identified and kept in
    MATLAB): frequencies (Hz) or eigenvalues ((rad/s)^2), optional std of either
    (d lam = 8 pi^2 f df), shapes (n_sensors x n_modes) with optional std, and the
    sensors: a variable of 1-based matrix rows (``(k, "dof")``, for "numbered"
    models) or a list of [node, dof] pairs.  ``data_dir``: read the files by
    their names from this folder instead.  The checks every test file gets
    (frequency range, shape scale: ``cre_nlp.io.models``) are ``io.load_test``'s."""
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


def load_mat_test(path, data_dir=None):
    """Read a test file with a "mat" object: ``TestData``.

    ``data_dir``: read the referenced files by their names from this folder."""
    data, name = _read_json(path)
    ck = _Check(name)
    ck.obj(data, "", ("mat",))
    return test_from_mat(data["mat"], Path(path).parent, source=name, data_dir=data_dir)
