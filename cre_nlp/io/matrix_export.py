"""Writing a ``ParametricModel`` as a matrix model that ``cre_nlp.io.matrices`` reads back.

``export_matrix_model`` writes K0, M0 and every parameter's dK_j, dM_j in
Matrix Market, MATLAB or Nastran OP4 files, and the model JSON file that
references them with its DOF map and node coordinates (e.g. a frame's, to run
it through the matrix path, or to hand it to another code).
"""
from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import scipy.io as sio
import scipy.sparse as sp

from cre_nlp.errors import InputError, require
from cre_nlp.io.matrix_files import DOF_NAMES, NUMBERED_DOF
from cre_nlp.model.parametric import ParametricModel

__all__ = ["export_matrix_model"]


def _substructure_name(par):
    key = par.key
    if len(key) == 1:
        return str(key[0])
    if par.hyp.name == "element":
        return f"element_{key[0]}_{key[1]}"
    return "_".join(str(k) for k in key)


def _slug(text):
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", str(text)).strip("_.") or "model"


def export_matrix_model(pm: ParametricModel, folder: str | Path, fmt: str = "mtx", name: str | None = None) -> Path:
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
    out = {"name": model_name, "comment": f"written by cre_nlp.io.matrix_export.export_matrix_model from {src}",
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
