"""Matrix files of a matrix model: Matrix Market, MATLAB and Nastran OP4 matrices, and tables.

``MatrixFiles`` resolves the file names of one model or test file (relative to
its folder, or by name from a data folder) and reads each file once: a
``.mtx`` file holds one matrix, a ``.mat`` file (MATLAB v4-v7) or an ASCII
``.op4`` file (Nastran OUTPUT4; needs pyNastran) several, picked by name.
``read_matrix`` gives one of them as a float CSC matrix, 2-D, real and
finite; ``table_rows`` reads a ``.csv`` / ``.txt`` table (the DOF map, the
node coordinates).  Anything wrong is an ``InputError`` of one line naming
the model file, the item and the problem.  The model file itself is read by
``cre_nlp.io.matrices``.
"""
from __future__ import annotations

import io
import re
from pathlib import Path

import numpy as np
import scipy.io as sio
import scipy.sparse as sp

from cre_nlp.errors import InputError, require
from cre_nlp.io.files import read_bytes
from cre_nlp.io.jsonfile import Checker, describe, known

__all__ = ["DOF_NAMES", "FORMATS", "NUMBERED_DOF", "MatrixFiles", "matrix_error", "read_checked", "read_matrix",
           "table_rows"]

#: the DOF names of a matrix row: translations, then rotations
DOF_NAMES = ("ux", "uy", "uz", "rx", "ry", "rz")
#: the label dof of every row of a "numbered" model
NUMBERED_DOF = "dof"
#: matrix file formats by suffix
FORMATS = {".mtx": "Matrix Market", ".mat": "MATLAB", ".op4": "Nastran OP4"}


def matrix_error(source: str, where: str, problem: str, sep: str = ": ") -> InputError:
    """The one-line ``InputError`` "source: where: problem" (``where`` may be empty)."""
    msg = f"{source}: {where}{sep}{problem}" if where else f"{source}: {problem}"
    return InputError(" ".join(msg.split()))  # one line whatever the input held


def _known(names, limit=30):
    return known(names, limit)


class MatrixFiles:
    """The files of one model or test: paths resolved once, each file read once
    (a .mat or .op4 file holds several matrices)."""

    def __init__(self, base_dir: str | Path, source: str, data_dir: str | Path | None = None):
        self.base_dir = Path(base_dir)
        self.data_dir = None if data_dir is None else Path(data_dir)
        self.source = source
        self._read = {}

    def path(self, file: str, what: str) -> Path:
        """The path of ``file`` (relative to the model file's folder, or by name in the data folder)."""
        if not isinstance(file, str) or not file.strip():
            raise matrix_error(self.source, what, f"the file must be a file name, got {describe(file)}")
        if self.data_dir is not None:
            return self.data_dir / Path(file).name
        return self.base_dir / file

    def variables(self, file: str, what: str) -> tuple:
        """{name: array or sparse matrix} of a .mat or .op4 file; one matrix {None: ...} for .mtx."""
        path = self.path(file, what)
        suffix = path.suffix.lower()
        if suffix not in FORMATS:
            raise matrix_error(self.source, what, f"{path.name}: unknown matrix file type {path.suffix or '(none)'!r}; "
                                                  f"use {', '.join(f'{s} ({t})' for s, t in FORMATS.items())}")
        key = str(path)
        if key not in self._read:
            reader = {".mtx": _read_mtx, ".mat": _read_mat, ".op4": _read_op4}[suffix]
            try:
                self._read[key] = reader(path)
            except InputError as exc:
                raise matrix_error(self.source, what, str(exc)) from None
        return self._read[key], path.name

    def matrix(self, ref: str | dict, what: str) -> tuple:
        """(array or sparse, description) of ``ref``: a file name or {"file": ..., "name": ...}."""
        if isinstance(ref, dict):
            ck = Checker(self.source)
            ck.obj(ref, what, ("file",), ("name",))
            file, name = ref["file"], ref.get("name")
            if name is not None:
                ck.string(name, f"{what}: name")
        elif isinstance(ref, str):
            file, name = ref, None
        else:
            raise matrix_error(self.source, what, f"must be a file name or {{\"file\": ..., \"name\": ...}}, "
                                                  f"got {describe(ref)}")
        found, fname = self.variables(file, what)
        if None in found:  # a Matrix Market file holds one matrix
            if name is not None:
                raise matrix_error(self.source, what, f"{fname}: a Matrix Market file holds one matrix; remove \"name\"")
            return found[None], fname
        if name is None:
            matrices = [k for k, v in found.items() if _is_matrix(v)]
            if len(matrices) != 1:
                raise matrix_error(self.source, what, f"{fname} holds {len(matrices)} matrices ({_known(matrices)}); "
                                                      f"pick one with {{\"file\": \"{file}\", \"name\": ...}}")
            name = matrices[0]
        if name not in found:
            raise matrix_error(self.source, what, f"{fname} has no variable {name!r}; known: {_known(sorted(found))}")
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
            raise matrix_error(source, what, f"is not a matrix (a {type(value).__name__})")
        kind = value.dtype.kind
        if kind in "biuf" and value.ndim != 2:
            raise matrix_error(source, what, f"is a {value.ndim}-D array of shape {value.shape}, not a matrix")
        mat = value
    if kind == "c":
        raise matrix_error(source, what, "has complex entries; a mass or stiffness matrix is real")
    if kind not in "biuf":
        raise matrix_error(source, what, f"is not a numeric matrix (numpy dtype {mat.dtype}: a MATLAB struct, cell or "
                                         f"char array?)")
    out = sp.csc_matrix(mat, dtype=float)
    out.sum_duplicates()
    out.eliminate_zeros()
    if not np.all(np.isfinite(out.data)):
        c = out.tocoo()
        k = int(np.flatnonzero(~np.isfinite(c.data))[0])
        raise matrix_error(source, what, f"has NaN or inf entries (the first at row {c.row[k] + 1}, column "
                                         f"{c.col[k] + 1}: {c.data[k]})")
    out.sort_indices()
    return out


def read_matrix(ref: str | dict, base_dir: str | Path, source: str, what: str, data_dir: str | Path | None = None,
                files: MatrixFiles | None = None) -> sp.csc_matrix:
    """The matrix ``ref`` as a scipy.sparse CSC float matrix.

    ``ref``: a file name relative to ``base_dir`` (``.mtx``, ``.mat``: its only
    matrix variable, ``.op4``) or ``{"file": ..., "name": ...}``; ``source``
    (the model file) and ``what`` (the item, e.g. "substructure 'deck_1': K")
    name it in errors.  ``data_dir``: read the file by its name from this folder
    instead.  ``files``: a ``MatrixFiles`` shared by the matrices of one model."""
    return read_checked(files or MatrixFiles(base_dir, source, data_dir), ref, what)[0]


def read_checked(files: MatrixFiles, ref: str | dict, what: str) -> tuple:
    """(matrix, item): the float CSC matrix ``ref`` and its name in messages, "K0 (K.mtx)"."""
    value, desc = files.matrix(ref, what)
    item = f"{what} ({desc})"
    return _as_float_csc(value, files.source, item), item


def table_rows(files: MatrixFiles, ref: str, what: str, n_cols: tuple) -> tuple:
    """Rows of a .csv / .txt table (comma, semicolon, tab or blank separated; a header line
    and lines starting with # allowed): list of (line number, fields)."""
    path = files.path(ref, what)
    try:
        raw, name = read_bytes(path)
    except InputError as exc:
        raise matrix_error(files.source, what, str(exc)) from None
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise matrix_error(files.source, what, f"{name}: not UTF-8 text (byte {exc.start})") from None
    rows = []
    for k, line in enumerate(text.splitlines()):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        fields = [f for f in re.split(r"[,;\s]+", line) if f]
        if not rows and not re.fullmatch(r"[+-]?\d+", fields[0]):
            continue  # header
        if len(fields) not in n_cols:
            raise matrix_error(files.source, what, f"{name} line {k + 1}: expected {' or '.join(map(str, n_cols))} "
                                                   f"columns, got {len(fields)}")
        rows.append((k + 1, fields))
    if not rows:
        raise matrix_error(files.source, what, f"{name}: no rows")
    return rows, name
