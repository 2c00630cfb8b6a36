"""FE matrices from other codes as models (cre_nlp.io.matrices): reading Matrix Market, MATLAB and
Nastran OP4 files, the one-line errors of bad input, the export of a frame and its round trip
(the same matrices exactly, the same update), the hypotheses of a matrix model, modes kept in .mat.
"""
import importlib.util
import json
import sys
from dataclasses import replace

import numpy as np
import pytest
import scipy.io as sio
import scipy.sparse as sp

from cre_nlp import Frame2D, InputError, Staged, simulate_test, update
from cre_nlp.hypotheses.matrix import (
    GROUND_SPRING_BOUNDS,
    POINT_MASS_BOUNDS,
    matrix_hypotheses,
)
from cre_nlp.io.matrices import (
    load_mat_test,
    load_matrix_model,
    matrix_model_from_dict,
    test_from_mat,
)
from cre_nlp.io.matrix_export import export_matrix_model
from cre_nlp.io.matrix_files import read_matrix

HAVE_PYNASTRAN = importlib.util.find_spec("pyNastran") is not None
FORMATS = ["mtx", "mat", pytest.param("op4", marks=pytest.mark.skipif(not HAVE_PYNASTRAN,
                                                                       reason="pyNastran is not installed"))]


# --------------------------------------------------------------------------- a small frame
@pytest.fixture(scope="module")
def beam():
    """Cantilever of 8 elements (24 DOFs), every element's E a parameter: each parameter is a
    whole element stiffness, as a substructure of another code would be."""
    frame = Frame2D.beam(length=1.80, n_elements=8, E=2e11, A=1e-4, I=8.33e-10, rho=7800, clamp=0)
    return frame.parametric([(e.id, "E") for e in frame.elements])


@pytest.fixture(scope="module")
def beam_test(beam):
    """Exact modes of the beam with element 5's E lowered by 30 % (the hidden change)."""
    p = np.zeros(beam.n_params)
    p[beam.param_index((5, "E"))] = -0.3
    return simulate_test(beam, sensors=[(n, "uy") for n in (2, 4, 6, 8)], n_modes=4, p=p)


def same(a, b):
    """Exactly equal sparse matrices (tolerance 0)."""
    return a.shape == b.shape and (sp.csc_matrix(a) != sp.csc_matrix(b)).nnz == 0


def part(pm, j, which):
    return pm.triplets(which).matrix(pm.n_dofs, select=[j])


# --------------------------------------------------------------------------- round trip
@pytest.mark.parametrize("fmt", FORMATS)
def test_export_reads_back_exactly(beam, fmt, tmp_path):
    """Tolerance 0 in every format: Matrix Market writes each double's shortest repr, MATLAB
    stores doubles, OP4 (ASCII) 17 significant digits."""
    path = export_matrix_model(beam, tmp_path, fmt=fmt)
    pm = load_matrix_model(path)
    assert same(pm.K0, beam.K0) and same(pm.M0, beam.M0)
    assert pm.n_params == beam.n_params
    for j in range(beam.n_params):
        assert same(part(pm, j, "K"), part(beam, j, "K")) and same(part(pm, j, "M"), part(beam, j, "M"))
    assert [p.key for p in pm.parameters] == [(f"element_{e}_E",) for e in range(1, 9)]
    assert pm.dof_labels == beam.dof_labels
    assert pm.dof_coords.shape == (24, 3)
    assert np.array_equal(pm.dof_coords[:, :2], beam.dof_coords) and np.all(pm.dof_coords[:, 2] == 0)
    assert pm.zones.names == [p.key[0] for p in pm.parameters]


def test_update_of_the_exported_model_is_the_frames(beam, beam_test, tmp_path):
    """update on the frame and on its matrices read back from .mtx and .mat: the same p."""
    ref = update(beam, beam_test)
    assert ref.p[beam.param_index((5, "E"))] == pytest.approx(-0.3, abs=1e-6)
    for fmt in ("mtx", "mat"):
        pm = load_matrix_model(export_matrix_model(beam, tmp_path / fmt, fmt=fmt))
        res = update(pm, beam_test)
        assert np.max(np.abs(res.p - ref.p)) < 1e-8
        assert [f["name"] for f in res.findings()] == ["element_5_E"]


def test_export_mass_parameters_and_bounds(tmp_path):
    """An A parameter (stiffness and mass), a rho parameter (mass only) and bounds survive."""
    frame = Frame2D.beam(length=1.0, n_elements=3, E=2e11, A=1e-4, I=8.33e-10, rho=7800, clamp=0)
    pm = frame.parametric([(1, "A"), (2, "rho"), (3, "I")])
    pm = replace(pm, parameters=(replace(pm.parameters[0], bounds=(0.5, 2.0)),) + pm.parameters[1:], _cache={})
    for fmt in ("mtx", "mat"):
        back = load_matrix_model(export_matrix_model(pm, tmp_path / fmt, fmt=fmt, name="three elements"))
        assert back.name == "three elements"
        for j in range(3):
            assert same(part(back, j, "K"), part(pm, j, "K")) and same(part(back, j, "M"), part(pm, j, "M"))
        assert [p.bounds for p in back.parameters] == [(0.5, 2.0), None, None]
        assert back.parameters[1].text == "substructure element_2_rho: mass"
        spec = json.loads((tmp_path / fmt / "three_elements.json").read_text())["matrices"]
        assert "K" not in spec["substructures"][1] and "M" not in spec["substructures"][2]


def test_export_refuses_what_a_matrix_model_cannot_hold(beam, tmp_path):
    ext, _ = matrix_hypotheses(beam, kinds=("point_mass",))
    with pytest.raises(InputError, match=r"parameter \('mass', 1\) is a point_mass"):
        export_matrix_model(ext, tmp_path)
    with pytest.raises(InputError, match="unknown matrix format 'csv'"):
        export_matrix_model(beam, tmp_path, fmt="csv")
    hinged = Frame2D.beam(length=1.0, n_elements=2, E=2e11, A=1e-4, I=8.33e-10, rho=7800, clamp=0)
    hinged = hinged.with_hinges([(1, 2, 1e3)]).parametric([(1, "E")])
    with pytest.raises(InputError, match=r"DOF \(1, 'rz@2'\) cannot be written"):
        export_matrix_model(hinged, tmp_path)


# --------------------------------------------------------------------------- reading
def write_model(tmp_path, matrices=None, name="model.json", **spec):
    """A model file in tmp_path: ``matrices`` {file: matrix} written as .mtx, ``spec`` the
    "matrices" object."""
    for file, A in (matrices or {}).items():
        sio.mmwrite(tmp_path / file, sp.csc_matrix(A))
    (tmp_path / name).write_text(json.dumps({"name": "m", "matrices": spec}))
    return tmp_path / name


def spring_chain(n=4):
    """K0 of n masses on springs (fixed at one end), M0 = I, and the two halves as substructures."""
    K = np.zeros((n, n))
    for e in range(n):
        i, j = e - 1, e
        for a, b, v in ((i, i, 1), (j, j, 1), (i, j, -1), (j, i, -1)):
            if a >= 0 and b >= 0:
                K[a, b] += v * 1e3
    half = n // 2
    K1 = np.zeros((n, n))
    for e in range(half):
        i, j = e - 1, e
        for a, b, v in ((i, i, 1), (j, j, 1), (i, j, -1), (j, i, -1)):
            if a >= 0 and b >= 0:
                K1[a, b] += v * 1e3
    return K, np.eye(n), K1, K - K1


@pytest.fixture
def chain(tmp_path):
    K, M, K1, K2 = spring_chain()
    mats = {"K.mtx": K, "M.mtx": M, "K1.mtx": K1, "K2.mtx": K2}
    for file, A in mats.items():
        sio.mmwrite(tmp_path / file, sp.csc_matrix(A))
    base = {"K0": "K.mtx", "M0": "M.mtx", "dofs": [[k + 1, "ux"] for k in range(4)],
            "substructures": [{"name": "left", "K": "K1.mtx", "bounds": [0.5, 2.0]}, {"name": "right", "K": "K2.mtx"}]}
    return tmp_path, base, {"K": K, "M": M, "K1": K1, "K2": K2}


def load(tmp_path, spec):
    return matrix_model_from_dict(spec, tmp_path, "model.json", "m")


def test_a_matrix_model_reads(chain):
    tmp_path, spec, m = chain
    pm = load(tmp_path, spec)
    K, M, K1 = m["K"], m["M"], m["K1"]
    assert np.array_equal(pm.K0.toarray(), K) and np.array_equal(pm.M0.toarray(), M)
    assert [p.key for p in pm.parameters] == [("left",), ("right",)]
    assert pm.parameters[0].bounds == (0.5, 2.0) and pm.parameters[1].bounds is None
    assert pm.dof_labels == tuple((k + 1, "ux") for k in range(4))
    assert np.all(np.isnan(pm.dof_coords)) and pm.dof_coords.shape == (4, 3)
    assert np.allclose(pm.K(np.array([1.0, 0.0])).toarray(), K + K1)
    assert pm.modes(2).lam[0] > 0


def test_dofs_and_nodes_from_files(chain):
    tmp_path, spec, _ = chain
    (tmp_path / "dofs.csv").write_text("node,dof\n" + "".join(f"{k + 1},ux\n" for k in range(4)))
    (tmp_path / "dofs.json").write_text(json.dumps([[k + 1, "ux"] for k in range(4)]))
    (tmp_path / "nodes.csv").write_text("# id x y z\n" + "".join(f"{k + 1} {k}.5 0 1\n" for k in range(4)))
    for dofs in ("dofs.csv", "dofs.json"):
        pm = load(tmp_path, {**spec, "dofs": dofs, "nodes": "nodes.csv"})
        assert pm.dof_labels == tuple((k + 1, "ux") for k in range(4))
        assert pm.dof_coords.tolist() == [[k + 0.5, 0.0, 1.0] for k in range(4)]
    pm = load(tmp_path, {**spec, "nodes": [{"id": k + 1, "x": k, "y": 1.0} for k in range(4)]})
    assert pm.dof_coords[3].tolist() == [3.0, 1.0, 0.0]
    pm = load(tmp_path, {**spec, "dofs": "numbered"})
    assert pm.dof_labels == tuple((k + 1, "dof") for k in range(4))


def test_mat_files_single_variable_named_variable_and_integer_types(chain):
    tmp_path, spec, m = chain
    K, M, K1, K2 = m["K"], m["M"], m["K1"], m["K2"]
    sio.savemat(tmp_path / "K.mat", {"K_all": sp.csc_matrix(K)})
    sio.savemat(tmp_path / "parts.mat", {"K_left": K1, "K_right": K2, "M_int": M.astype(np.uint8)})
    pm = load(tmp_path, {**spec, "K0": "K.mat", "M0": {"file": "parts.mat", "name": "M_int"},
                         "substructures": [{"name": "left", "K": {"file": "parts.mat", "name": "K_left"}},
                                           {"name": "right", "K": {"file": "parts.mat", "name": "K_right"}}]})
    assert pm.M0.dtype == np.float64 and np.array_equal(pm.M0.toarray(), M)
    assert np.array_equal(pm.K0.toarray(), K)
    A = read_matrix({"file": "parts.mat", "name": "M_int"}, tmp_path, "model.json", "M0")
    assert sp.issparse(A) and A.format == "csc" and A.dtype == np.float64


@pytest.mark.skipif(not HAVE_PYNASTRAN, reason="pyNastran is not installed")
def test_op4_named_matrix(chain):
    from pyNastran.op2.result_objects.matrix import Matrix
    from pyNastran.op4.op4 import OP4

    tmp_path, spec, m = chain
    K, M = m["K"], m["M"]
    mats = {"KAA": Matrix("KAA", 6, sp.coo_matrix(K)), "MAA": Matrix("MAA", 6, M)}
    OP4().write_op4(str(tmp_path / "m.op4"), mats, name_order=["KAA", "MAA"], precision="double", is_binary=False)
    pm = load(tmp_path, {**spec, "K0": {"file": "m.op4", "name": "KAA"}, "M0": {"file": "m.op4", "name": "MAA"}})
    assert np.array_equal(pm.K0.toarray(), K) and np.array_equal(pm.M0.toarray(), M)
    with pytest.raises(InputError, match=r"^model.json: K0: m.op4 holds 2 matrices \(KAA, MAA\); pick one"):
        load(tmp_path, {**spec, "K0": "m.op4"})
    (tmp_path / "bad.op4").write_text("garbage\nmore\n")
    with pytest.raises(InputError) as e:
        load(tmp_path, {**spec, "K0": "bad.op4"})
    one_line(e, "K0: bad.op4: cannot read the Nastran OP4 file")


def test_op4_without_pynastran_is_a_one_line_error(chain, monkeypatch):
    tmp_path, spec, _ = chain
    (tmp_path / "m.op4").write_text("not read\n")
    monkeypatch.setitem(sys.modules, "pyNastran.op4.op4", None)  # import fails as if not installed
    with pytest.raises(InputError, match=r"^model.json: K0: reading Nastran OP4 files needs pyNastran: "
                                         r"pip install --no-deps pyNastran cpylog \(pyNastran 1.4 "
                                         r"pins numpy < 2\)$"):
        load(tmp_path, {**spec, "K0": "m.op4"})


def one_line(exc_info, *parts):
    msg = str(exc_info.value)
    assert "\n" not in msg and msg.startswith("model.json: ")
    for p in parts:
        assert p in msg, msg
    return msg


def test_missing_unreadable_and_unknown_files(chain):
    tmp_path, spec, _ = chain
    (tmp_path / "bad.mtx").write_text("this is not a matrix\n")
    (tmp_path / "bad.mat").write_bytes(b"\x00" * 300)
    (tmp_path / "K.txt").write_text("1 2\n")
    (tmp_path / "folder.mtx").mkdir()
    cases = [("nothere.mtx", ["K0: nothere.mtx: file not found"]),
             ("bad.mtx", ["K0: bad.mtx: cannot read the Matrix Market file"]),
             ("bad.mat", ["K0: bad.mat: cannot read the MATLAB file"]),
             ("folder.mtx", ["K0: folder.mtx: is a directory"]),
             ("K.txt", ["K0: K.txt: unknown matrix file type '.txt'", ".mtx", ".mat", ".op4"]),
             (3, ["K0: must be a file name or"])]
    for ref, parts in cases:
        with pytest.raises(InputError) as e:
            load(tmp_path, {**spec, "K0": ref})
        one_line(e, *parts)


def test_matlab_v73_is_refused_with_the_fix(chain):
    tmp_path, spec, _ = chain
    header = b"MATLAB 7.3 MAT-file, Platform: GLNXA64, Created on: Mon Jan 1 00:00:00 2024 HDF5 schema 1.00 ."
    (tmp_path / "v73.mat").write_bytes(header.ljust(512, b" ") + b"\x89HDF\r\n\x1a\n" + b"\x00" * 64)
    with pytest.raises(InputError) as e:
        load(tmp_path, {**spec, "K0": "v73.mat"})
    one_line(e, "K0: v73.mat: MATLAB v7.3 (HDF5) files are not supported", "-v7")


def test_mat_variables_unknown_or_ambiguous(chain):
    tmp_path, spec, m = chain
    sio.savemat(tmp_path / "parts.mat", {"K_left": m["K1"], "K_right": m["K2"], "label": "text"})
    with pytest.raises(InputError) as e:
        load(tmp_path, {**spec, "K0": {"file": "parts.mat", "name": "K_lft"}})
    one_line(e, "K0: parts.mat has no variable 'K_lft'; known: K_left, K_right, label")
    with pytest.raises(InputError) as e:
        load(tmp_path, {**spec, "K0": "parts.mat"})
    one_line(e, "parts.mat holds 2 matrices (K_left, K_right)", '{"file": "parts.mat", "name": ...}')
    with pytest.raises(InputError) as e:
        load(tmp_path, {**spec, "K0": {"file": "parts.mat", "name": "label"}})
    one_line(e, "K0 (parts.mat:label): is not a numeric matrix")
    with pytest.raises(InputError) as e:
        load(tmp_path, {**spec, "K0": {"file": "K.mtx", "name": "K"}})
    one_line(e, "a Matrix Market file holds one matrix")


def test_wrong_shapes(chain):
    tmp_path, spec, _ = chain
    sio.mmwrite(tmp_path / "rect.mtx", sp.csc_matrix(np.ones((4, 3))))
    sio.mmwrite(tmp_path / "small.mtx", sp.csc_matrix(np.eye(3)))
    cases = [({"K0": "rect.mtx"}, "K0 (rect.mtx): is 4 x 3, not square"),
             ({"M0": "small.mtx"}, "M0 (small.mtx): is 3 x 3 but K0 is 4 x 4"),
             ({"substructures": [{"name": "left", "K": "small.mtx"}]}, "substructure 'left': K (small.mtx): is 3 x 3 but K0 is 4 x 4"),
             ({"substructures": [{"name": "left", "K": "K1.mtx", "M": "rect.mtx"}]},
              "substructure 'left': M (rect.mtx): is 4 x 3, not square")]
    for change, text in cases:
        with pytest.raises(InputError) as e:
            load(tmp_path, {**spec, **change})
        one_line(e, text)


def test_asymmetry_says_where(chain):
    tmp_path, spec, m = chain
    K = m["K"]
    bad = K.copy()
    bad[1, 2] *= 1.001
    sio.mmwrite(tmp_path / "bad.mtx", sp.csc_matrix(bad), symmetry="general")
    ok = K.copy()
    ok[1, 2] *= 1 + 1e-12  # round-off of the exporting code: accepted
    sio.mmwrite(tmp_path / "ok.mtx", sp.csc_matrix(ok), symmetry="general")
    load(tmp_path, {**spec, "K0": "ok.mtx"})
    with pytest.raises(InputError) as e:
        load(tmp_path, {**spec, "K0": "bad.mtx"})
    one_line(e, "K0 (bad.mtx): is not symmetric", "row 2, column 3", "row 3, column 2", "node 2 ux / node 3 ux",
             "of the largest entry (at most 1e-08)")
    with pytest.raises(InputError) as e:
        load(tmp_path, {**spec, "M0": "bad.mtx"})
    one_line(e, "M0 (bad.mtx): is not symmetric")
    with pytest.raises(InputError) as e:
        load(tmp_path, {**spec, "substructures": [{"name": "left", "K": "bad.mtx"}]})
    one_line(e, "substructure 'left': K (bad.mtx): is not symmetric")


def test_nan_and_inf_entries(chain):
    tmp_path, spec, _ = chain
    (tmp_path / "nan.mtx").write_text("%%MatrixMarket matrix coordinate real general\n4 4 2\n1 1 1.0\n3 2 nan\n")
    (tmp_path / "inf.mtx").write_text("%%MatrixMarket matrix coordinate real general\n4 4 1\n2 2 inf\n")
    with pytest.raises(InputError) as e:
        load(tmp_path, {**spec, "K0": "nan.mtx"})
    one_line(e, "K0 (nan.mtx): has NaN or inf entries (the first at row 3, column 2: nan)")
    with pytest.raises(InputError) as e:
        load(tmp_path, {**spec, "substructures": [{"name": "left", "K": "inf.mtx"}]})
    one_line(e, "substructure 'left': K (inf.mtx): has NaN or inf entries")


def test_bad_dof_maps(chain):
    tmp_path, spec, _ = chain
    dofs = [[k + 1, "ux"] for k in range(4)]
    (tmp_path / "dofs.csv").write_text("1,ux\n2,ux\n3,ux\n4,uw\n")
    cases = [(dofs[:3], "dofs: maps 3 rows but K0 has 4"),
             (dofs[:3] + [[4, "uw"]], "dofs[3]: unknown dof 'uw' of node 4; choose from ux, uy, uz, rx, ry, rz"),
             (dofs[:3] + [[2, "ux"]], "dofs[3]: node 2 ux is listed twice (also row 2)"),
             (dofs[:3] + [[4]], "dofs[3] must be a [node, dof] pair"),
             ("dofs.csv", "dofs (dofs.csv)[3]: unknown dof 'uw'"),
             ("numbred", "dofs must be \"numbered\", a list of [node, dof] pairs or a .json, .csv or .txt file")]
    for value, text in cases:
        with pytest.raises(InputError) as e:
            load(tmp_path, {**spec, "dofs": value})
        one_line(e, text)
    with pytest.raises(InputError) as e:
        load(tmp_path, {**spec, "nodes": [{"id": 1, "x": 0, "y": 0}]})
    one_line(e, "nodes: node 2 (row 2 of dofs) has no coordinates")
    with pytest.raises(InputError) as e:
        load(tmp_path, {**spec, "dofs": "numbered", "nodes": [{"id": 1, "x": 0, "y": 0}]})
    one_line(e, "nodes: need a dofs map of [node, dof] pairs")


def test_substructure_outside_the_dofs_of_K0(tmp_path):
    K, M, K1, _ = spring_chain()
    K0 = K.copy()
    K0[3, :] = K0[:, 3] = 0.0  # row 4 of K0 empty
    outside = np.zeros((4, 4))
    outside[3, 3] = 1.0
    path = write_model(tmp_path, {"K.mtx": K0, "M.mtx": M, "K1.mtx": K1, "out.mtx": outside},
                       K0="K.mtx", M0="M.mtx", dofs=[[1, "ux"], [1, "uy"], [2, "ux"], [2, "uy"]],
                       substructures=[{"name": "left", "K": "K1.mtx"}, {"name": "extra", "K": "out.mtx"}])
    with pytest.raises(InputError) as e:
        load_matrix_model(path)
    one_line(e, "substructure 'extra': K (out.mtx): has entries on row 4 (node 2 uy), where K0 has none")


def test_bad_substructures_and_bounds(chain):
    tmp_path, spec, _ = chain
    cases = [([{"name": "left", "K": "K1.mtx", "bounds": [1.2, 2.0]}], "bounds must be factors with 0 <= low < 1 < high"),
             ([{"name": "left", "K": "K1.mtx", "bounds": [0.5]}], "bounds must be [low, high], got 1 values"),
             ([{"name": "left", "K": "K1.mtx", "bounds": ["a", 2]}], "bounds value 1 must be a number"),
             ([{"name": "left", "K": "K1.mtx", "bounds": 2}], "bounds must be a JSON list"),
             ([{"name": "left", "K": "K1.mtx"}, {"name": "left", "K": "K2.mtx"}], "duplicate substructure name 'left'"),
             ([{"name": "left"}], "substructure 'left': needs a stiffness matrix"),
             ([{"name": "left", "K": "K1.mtx", "E": 2}], "unknown key 'E'"),
             ([], "substructures is an empty list")]
    for subs, text in cases:
        with pytest.raises(InputError) as e:
            load(tmp_path, {**spec, "substructures": subs})
        one_line(e, text)
    with pytest.raises(InputError) as e:
        load(tmp_path, {k: v for k, v in spec.items() if k != "dofs"})
    one_line(e, "matrices: missing key 'dofs'")


def test_a_numbered_model_exports_as_numbered(chain):
    tmp_path, spec, _ = chain
    pm = load(tmp_path, {**spec, "dofs": "numbered"})
    path = export_matrix_model(pm, tmp_path / "out", name="chain")
    assert json.loads(path.read_text())["matrices"]["dofs"] == "numbered"
    back = load_matrix_model(path)
    assert back.dof_labels == pm.dof_labels and same(back.K0, pm.K0) and same(back.M0, pm.M0)
    assert [p.bounds for p in back.parameters] == [(0.5, 2.0), None]
    assert all(same(part(back, j, "K"), part(pm, j, "K")) for j in range(2))


def test_data_dir_reads_the_files_by_name_elsewhere(chain, tmp_path_factory):
    tmp_path, spec, m = chain
    K = m["K"]
    other = tmp_path_factory.mktemp("model")
    moved = {**spec, "K0": "../somewhere/K.mtx"}
    (other / "model.json").write_text(json.dumps({"name": "moved", "matrices": moved}))
    with pytest.raises(InputError, match="file not found"):
        load_matrix_model(other / "model.json")
    pm = load_matrix_model(other / "model.json", data_dir=tmp_path)
    assert pm.name == "moved" and np.array_equal(pm.K0.toarray(), K)


# --------------------------------------------------------------------------- hypotheses
def test_hypotheses_of_a_mapped_matrix_model(beam, tmp_path):
    pm = load_matrix_model(export_matrix_model(beam, tmp_path))
    ext, keys = matrix_hypotheses(pm)
    own = [p.key for p in pm.parameters]
    masses = [("mass", n) for n in range(1, 9)]
    springs = [("ground", n, d) for n in range(1, 9) for d in ("ux", "uy", "rz")]
    assert keys == own + masses + springs
    assert [p.key for p in ext.parameters] == keys
    # m_ref: 5 % of the total mass (ux and uy diagonal of M0 over the 2 directions present)
    m_total = 7800 * 1e-4 * 1.80 * (1 - 1 / 16)  # the clamped node's half element is not in M0
    pmass = ext.parameters[ext.param_index(("mass", 4))]
    assert pmass.scale == pytest.approx(0.05 * m_total, rel=1e-12)
    assert pmass.kind == "point_mass" and pmass.bounds == POINT_MASS_BOUNDS and pmass.node == 4
    assert [pm.dof_labels[i] for i in pmass.dofs] == [(4, "ux"), (4, "uy")]
    assert pmass.zone in ("element_4_E", "element_5_E")
    dM = ext.M(np.eye(ext.n_params)[ext.param_index(("mass", 4))]) - pm.M0
    assert dM.sum() == pytest.approx(2 * pmass.scale)
    spring = ext.parameters[ext.param_index(("ground", 8, "uy"))]
    i = pm.dof_labels.index((8, "uy"))
    assert spring.kind == "ground_spring" and spring.bounds == GROUND_SPRING_BOUNDS and spring.dof == "uy"
    assert spring.scale == pytest.approx(1e-2 * pm.K0[i, i]) and spring.zone == "element_8_E"
    assert spring.value(2.0) == pytest.approx(2 * spring.scale)
    assert "spring to ground" in spring.sentence(2.0)
    # kinds and nodes select
    _, keys = matrix_hypotheses(pm, kinds=("point_mass",), nodes=[3])
    assert keys == [("mass", 3)]
    with pytest.raises(InputError, match="unknown hypothesis kind 'hinge_spring' for a matrix model"):
        matrix_hypotheses(pm, kinds=("hinge_spring",))
    with pytest.raises(InputError, match="node 99 is not a node"):
        matrix_hypotheses(pm, nodes=[99])


def test_update_finds_a_point_mass_hidden_in_a_matrix_model(beam, tmp_path):
    """The hypotheses go through update like any parameter: 10 % of the mass added at node 6
    (p = 2 on m_ref = 5 %), 0.5 % / 3 % noise: the point mass is the one finding, within 10 %."""
    pm = load_matrix_model(export_matrix_model(beam, tmp_path))
    ext, _ = matrix_hypotheses(pm)
    j = ext.param_index(("mass", 6))
    p = np.zeros(ext.n_params)
    p[j] = 2.0
    test = simulate_test(ext, sensors=[(n, "uy") for n in (2, 4, 6, 8)], n_modes=4, p=p, noise=(0.005, 0.03), seed=0)
    res = update(ext, test, strategy=Staged(selection="greedy"))
    found = res.findings()
    assert [(f["kind"], f.get("node")) for f in found] == [("point_mass", 6)]
    assert found[0]["value"] == pytest.approx(2.0 * ext.parameters[j].scale, rel=0.1)


def test_a_numbered_model_has_its_substructures_only(chain):
    tmp_path, spec, _ = chain
    pm = load(tmp_path, {**spec, "dofs": "numbered"})
    ext, keys = matrix_hypotheses(pm)
    assert keys == [("left",), ("right",)] and ext.n_params == 2


# --------------------------------------------------------------------------- modes in .mat
@pytest.fixture
def modes_mat(tmp_path):
    f = np.array([1.5, 4.0, 9.0])
    shapes = np.array([[1.0, 0.5, 0.2], [0.8, -0.4, 1.0], [0.3, -1.0, -0.6], [0.1, 0.2, 0.3]])
    sio.savemat(tmp_path / "modes.mat", {"f": f, "lam": (2 * np.pi * f) ** 2, "df": 0.01 * f,
                                         "dlam": 8 * np.pi**2 * f * 0.01 * f, "phi": shapes,
                                         "dphi": 0.05 * np.abs(shapes), "rows": np.array([[2, 5, 7, 9]], np.uint16)})
    return tmp_path, f, shapes


def test_modes_from_mat(modes_mat):
    tmp_path, f, shapes = modes_mat
    test = test_from_mat({"file": "modes.mat", "frequencies": "f", "frequency_std": "df", "shapes": "phi",
                          "shape_std": "dphi", "sensors": {"name": "rows"}}, tmp_path, "test.json")
    assert test.sensors == ((2, "dof"), (5, "dof"), (7, "dof"), (9, "dof"))
    assert np.array_equal(test.freq, f) and np.array_equal(test.shapes, shapes)
    assert np.array_equal(test.freq_std, 0.01 * f) and test.shape_std.shape == (4, 3)
    (tmp_path / "test.json").write_text(json.dumps({"mat": {"file": "modes.mat", "eigenvalues": "lam",
                                                            "eigenvalue_std": "dlam", "shapes": "phi",
                                                            "sensors": [[1, "ux"], [2, "uy"], [3, "uz"], [4, "rz"]]}}))
    test = load_mat_test(tmp_path / "test.json")
    assert test.freq == pytest.approx(f, rel=1e-14) and test.freq_std == pytest.approx(0.01 * f, rel=1e-12)
    assert test.sensors[1] == (2, "uy") and test.shape_std is None and test.source == "test.json"


def test_bad_modes_in_mat(modes_mat):
    tmp_path, _, _ = modes_mat
    good = {"file": "modes.mat", "frequencies": "f", "shapes": "phi", "sensors": {"name": "rows"}}
    sio.savemat(tmp_path / "bad.mat", {"phiT": np.ones((3, 4)), "rows3": np.array([1, 2, 2, 4.0]),
                                       "neg": np.array([1.0, -2.0, 3.0])})
    cases = [({"eigenvalues": "lam"}, 'give exactly one of "frequencies" (Hz) and "eigenvalues"'),
             ({"frequencies": "g"}, "mat: frequencies: modes.mat has no variable 'g'; known:"),
             ({"shapes": "psi"}, "mat: shapes: modes.mat has no variable 'psi'"),
             ({"file": "bad.mat", "frequencies": "neg", "shapes": "phiT"}, "must be positive values"),
             ({"sensors": [[1, "ux"]]}, "mat: sensors: lists 1 sensors but the shapes have 4 rows"),
             ({"sensors": {"file": "bad.mat", "name": "rows3"}}, "row 2 is listed twice"),
             ({"sensors": "rows"}, "mat: sensors must be"),
             ({"frequency_std": "phi"}, "has 12 values but there are 3 modes")]
    for change, text in cases:
        with pytest.raises(InputError) as e:
            test_from_mat({**good, **change}, tmp_path, "test.json")
        msg = str(e.value)
        assert "\n" not in msg and msg.startswith("test.json: ") and text in msg, msg
    sio.savemat(tmp_path / "t.mat", {"f": np.array([1.0, 2.0, 3.0]), "phi": np.ones((3, 4)), "rows": np.arange(1, 5)})
    with pytest.raises(InputError, match=r"transposed\? rows are sensors, columns modes"):
        test_from_mat({**good, "file": "t.mat"}, tmp_path, "test.json")
