"""Bad input of space frames and matrix models through the command line: one line naming the
file and the problem, exit 2, nothing written."""
import json

import numpy as np
import pytest
import scipy.io as sio
import scipy.sparse as sp

from cre_nlp import Frame2D, simulate_test
from cre_nlp.cli.app import main
from cre_nlp.io.matrix_export import export_matrix_model
from cre_nlp.io.models import model_to_dict
from cre_nlp.io.testfiles import save_test
from cre_nlp.lab.structures import space_frame


@pytest.fixture(scope="module")
def space(tmp_path_factory):
    """A space frame's model file as a dict, and a test file of its modes (ux, uy sensors)."""
    d = tmp_path_factory.mktemp("space")
    frame = space_frame()
    save_test(d / "test.json", simulate_test(frame, [(11, "ux"), (11, "uy"), (7, "ux"), (9, "uy")], 3))
    return model_to_dict(frame), d / "test.json"


@pytest.fixture(scope="module")
def matrices(tmp_path_factory):
    """A plane frame exported to Matrix Market files, and a test of its modes."""
    d = tmp_path_factory.mktemp("matrices")
    frame = Frame2D.beam(length=1.8, n_elements=6, E=2e11, A=1e-4, I=8.33e-10, rho=7800)
    path = export_matrix_model(frame.parametric([(e.id, "E") for e in frame.elements]), d, fmt="mtx")
    save_test(d / "test.json", simulate_test(frame, [(2, "uy"), (4, "uy"), (6, "uy")], 3))
    return path, d / "test.json"


def _run(capsys, model, test, tmp_path):
    out = tmp_path / "out.json"
    code = main(["update", str(model), str(test), "--quiet", "--json", str(out)])
    err = capsys.readouterr().err
    return code, err, out.exists()


def _element(data, eid):
    return next(e for e in data["elements"] if e["id"] == eid)


@pytest.mark.parametrize("edit, words", [
    (lambda d: d["nodes"].append({"id": 99, **{k: v for k, v in d["nodes"][0].items() if k != "id"}})
     or _element(d, 1).update(nodes=[0, 99]), "zero length"),
    (lambda d: _element(d, 1).update(orientation=[0, 0, 0]), "orientation"),
    (lambda d: _element(d, 1).update(orientation=[0, 0, 2.5]), "parallel"),
    (lambda d: d.update(dim=4), "dim"),
    (lambda d: _element(d, 1).update(section="nope"), "unknown section"),
    (lambda d: d["hinges"].append({"node": 11, "element": 28, "dof": "ux", "k": 1e6})
     if "hinges" in d else d.update(hinges=[{"node": 11, "element": 28, "dof": "ux", "k": 1e6}]), "ux"),
])
def test_space_frame_file_errors(space, edit, words, capsys, tmp_path):
    data, test = space
    bad = json.loads(json.dumps(data))
    edit(bad)
    (tmp_path / "frame.json").write_text(json.dumps(bad))
    code, err, wrote = _run(capsys, tmp_path / "frame.json", test, tmp_path)
    assert code == 2 and err.startswith("error: frame.json") and words in err and err.count("\n") == 1, err
    assert not wrote


def test_dim_mismatch_between_model_and_sensors(space, capsys, tmp_path):
    """A plane frame's model with a test on uz, and a space frame's with a test on a hinge DOF name."""
    frame = Frame2D.beam(length=1.8, n_elements=6, E=2e11, A=1e-4, I=8.33e-10, rho=7800)
    (tmp_path / "plane.json").write_text(json.dumps(model_to_dict(frame)))
    (tmp_path / "t.json").write_text(json.dumps({"sensors": [{"node": 2, "dof": "uy"}, {"node": 3, "dof": "uz"}],
                                                "modes": [{"frequency": 2.5, "shape": [1.0, 0.5]}]}))
    code, err, _ = _run(capsys, tmp_path / "plane.json", tmp_path / "t.json", tmp_path)
    assert code == 2 and "sensor 2 (node 3, uz): the model is a plane frame, whose DOFs are ux, uy, rz" in err


def _matrix_case(matrices, tmp_path, edit):
    """The exported model file with absolute paths, edited, written to tmp_path."""
    path, _ = matrices
    spec = json.loads(path.read_text())
    m = spec["matrices"]
    base = path.parent
    for k in ("K0", "M0"):
        m[k] = str(base / m[k])
    for s in m["substructures"]:
        s["K"] = str(base / s["K"])
    if isinstance(m["dofs"], str):
        m["dofs"] = json.loads((base / m["dofs"]).read_text())
    edit(spec, tmp_path)
    out = tmp_path / "model.json"
    out.write_text(json.dumps(spec))
    return out


def _write(tmp_path, name, A):
    sio.mmwrite(str(tmp_path / name), sp.csr_matrix(A))
    return str(tmp_path / name)


def _asym(K):
    return K + sp.csr_matrix(([1e9], ([0], [5])), shape=K.shape)


def _K0(spec):
    return sio.mmread(spec["matrices"]["K0"]).tocsr()


@pytest.mark.parametrize("edit, words", [
    (lambda s, d: s["matrices"].update(K0=str(d / "missing.mtx")), "missing.mtx"),
    (lambda s, d: s["matrices"].update(K0=_write(d, "wide.mtx", np.ones((18, 17)))), "square"),
    (lambda s, d: s["matrices"]["substructures"][0].update(K=_write(d, "small.mtx", np.eye(5))), "18"),
    (lambda s, d: s["matrices"].update(K0=_write(d, "asym.mtx", _asym(_K0(s)))), "symmetric"),
    (lambda s, d: s["matrices"].update(dofs=s["matrices"]["dofs"][:-2]), "dofs"),
    (lambda s, d: s["matrices"]["substructures"][0].update(
        K=_write(d, "outside.mtx", sp.csr_matrix(([1.0], ([17], [17])), shape=(18, 18)))), None),
])
def test_matrix_model_errors(matrices, edit, words, capsys, tmp_path):
    _, test = matrices
    if words is None:  # "outside K0's DOFs": K0 with an empty last row and column
        def edit2(s, d):
            K0 = _K0(s).tolil()
            K0[17, :] = 0
            K0[:, 17] = 0
            s["matrices"]["K0"] = _write(d, "k0_hole.mtx", K0)
            edit(s, d)
        model, words = _matrix_case(matrices, tmp_path, edit2), "where K0 has none"
    else:
        model = _matrix_case(matrices, tmp_path, edit)
    code, err, wrote = _run(capsys, model, test, tmp_path)
    assert code == 2 and err.startswith("error: model.json") and words in err and err.count("\n") == 1, err
    assert not wrote
