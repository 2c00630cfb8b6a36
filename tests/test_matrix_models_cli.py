"""FE matrices from the command line: a plane frame exported to .mtx / .mat substructure
matrices gives the frame model's update and diagnosis; the updated model file; bad input."""
import json

import numpy as np
import pytest

from cre_nlp import Frame2D, simulate_test
from cre_nlp.cli.app import main
from cre_nlp.io.matrix_export import export_matrix_model
from cre_nlp.io.models import load_model, save_model
from cre_nlp.io.testfiles import save_test
from cre_nlp.pipeline.diagnose import diagnose

SENSORS = [(n, "uy") for n in (2, 4, 6, 8)] + [(8, "ux")]


@pytest.fixture(scope="module")
def frame():
    """An L-shaped plane frame (a column and a beam, 10 elements): a corner, a support."""
    nodes = {i: (0.0, 0.4 * i) for i in range(6)} | {5 + i: (0.5 * i, 2.0) for i in range(1, 6)}
    from cre_nlp.model.frame2d import Element
    elements = tuple(Element(k, (k - 1, k), 2e11, 2e-4, 2e-8, 7800) for k in range(1, 11))
    return Frame2D(nodes=nodes, elements=elements, supports={0: ("ux", "uy", "rz")}, name="L frame")


def _cands(frame):
    return [(e.id, "E") for e in frame.elements]


@pytest.fixture(scope="module")
def files(frame, tmp_path_factory):
    """The frame's model file (E of every element a parameter), its matrices exported to
    .mtx and .mat, and a test with element 3's E at 0.7 (exact modes)."""
    d = tmp_path_factory.mktemp("matrices")
    save_model(d / "frame.json", frame, _cands(frame))
    pm = frame.parametric(_cands(frame))
    out = {"frame": d / "frame.json"}
    for fmt in ("mtx", "mat"):
        (d / fmt).mkdir()
        out[fmt] = export_matrix_model(pm, d / fmt, fmt=fmt)
    real = frame.with_factors({(3, "E"): 0.7})
    save_test(d / "test.json", simulate_test(real, sensors=SENSORS, n_modes=5, noise=(0, 0), seed=0))
    out["test"] = d / "test.json"
    return out


def _update(capsys, model, test, *extra):
    code = main(["update", str(model), str(test), "--quiet", *map(str, extra)])
    return code, capsys.readouterr()


@pytest.mark.parametrize("fmt", ["mtx", "mat"])
def test_cli_update_of_exported_matrices_equals_the_frames(files, fmt, capsys, tmp_path):
    code, out = _update(capsys, files["frame"], files["test"], "--json", tmp_path / "f.json")
    assert code == 0, out.err
    code, out2 = _update(capsys, files[fmt], files["test"], "--json", tmp_path / "m.json",
                         "--updated-model", tmp_path / "updated.json")
    assert code == 0, out2.err
    f = json.loads((tmp_path / "f.json").read_text())
    m = json.loads((tmp_path / "m.json").read_text())
    ff = {c["element"]: c["factor"] for c in f["findings"]}
    mf = {c["name"].split("_")[1]: c["factor"] for c in m["findings"]}
    assert ff == pytest.approx({3: 0.7}, rel=1e-6)
    assert {int(k): v for k, v in mf.items()} == pytest.approx(ff, rel=1e-8)
    assert m["frequencies"]["updated"] == pytest.approx(f["frequencies"]["updated"], rel=1e-10)
    # the updated model file: the factor written in, loading back gives the updated matrices
    upd = json.loads((tmp_path / "updated.json").read_text())
    factors = {s["name"]: s.get("factor", 1.0) for s in upd["matrices"]["substructures"]}
    assert factors.pop("element_3_E") == pytest.approx(0.7, rel=1e-6)
    assert set(factors.values()) == {1.0}
    pm_upd, _ = load_model(tmp_path / "updated.json")
    frame_upd, _ = load_model(files["frame"])
    ref = frame_upd.with_factors({(3, "E"): ff[3]}).parametric()
    assert abs(pm_upd.K0 - ref.K0).max() <= 1e-12 * abs(ref.K0).max()


def test_diagnose_of_exported_matrices_equals_the_frames(frame, files):
    """Hidden: a point mass of 0.6 kg at node 8 (noise-free).  The frame's diagnosis with the
    element hypotheses E (whole element stiffness, as the substructures) and point masses,
    and the matrices' with substructure factors and point masses: the same finding, same value."""
    real = frame.with_point_masses({8: 0.6})
    test = simulate_test(real, sensors=SENSORS, n_modes=5, noise=(0, 0), seed=0)
    d_frame = diagnose(frame, test, kinds=("element", "point_mass"), element_types=("E",), noise=(0, 0),
                       draws=0)
    pm, _ = load_model(files["mtx"])
    d_mat = diagnose(pm, test, kinds=("element", "point_mass"), noise=(0, 0), draws=0)
    assert d_frame.verdict == d_mat.verdict == "model-form error"
    (hf,), (hm,) = d_frame.accepted, d_mat.accepted
    assert hf.kind == hm.kind == "point_mass" and hf.location["node"] == hm.location["node"] == 8
    assert hf.value == pytest.approx(0.6, rel=1e-4)  # exact data: the NLP's tolerance
    assert hm.value == pytest.approx(hf.value, rel=1e-6)


def test_cli_diagnose_on_a_matrix_model(files, frame, capsys, tmp_path):
    real = frame.with_point_masses({8: 0.6})
    save_test(tmp_path / "t.json", simulate_test(real, sensors=SENSORS, n_modes=5, noise=(0, 0), seed=0))
    code = main(["diagnose", str(files["mtx"]), str(tmp_path / "t.json"), "--noise", "0", "0", "--quiet",
                 "--draws", "0"])
    out = capsys.readouterr()
    assert code == 0, out.err
    assert "a mass of 0.6 kg is missing at node 8" in out.out
    # what a matrix model cannot have: named, exit 2, before any work
    code = main(["diagnose", str(files["mtx"]), str(tmp_path / "t.json"), "--kinds", "hinge_spring"])
    err = capsys.readouterr().err
    assert code == 2 and "'hinge_spring' is not a hypothesis kind of a matrix model" in err
    code = main(["diagnose", str(files["mtx"]), str(tmp_path / "t.json"), "--updated-model",
                 str(tmp_path / "x.json")])
    err = capsys.readouterr().err
    assert code == 2 and "is a matrix model" in err and not (tmp_path / "x.json").exists()


@pytest.mark.parametrize("edit, words", [
    (lambda s, d: s["matrices"].update(K0="missing.mtx"), "missing.mtx"),
    (lambda s, d: s["matrices"].update(dofs=s["matrices"]["dofs"][:-1]), "dofs"),
    (lambda s, d: s["matrices"]["substructures"][0].update(K=s["matrices"]["M0"][:-4] + "x.mtx"), "x.mtx"),
])
def test_cli_bad_matrix_model_is_one_line_exit_2(files, edit, words, capsys, tmp_path):
    src = json.loads(files["mtx"].read_text())
    base = files["mtx"].parent
    for k in ("K0", "M0"):
        src["matrices"][k] = str(base / src["matrices"][k])
    for s in src["matrices"]["substructures"]:
        s["K"] = str(base / s["K"])
    if isinstance(src["matrices"]["dofs"], str):
        src["matrices"]["dofs"] = json.loads((base / src["matrices"]["dofs"]).read_text())
    edit(src, tmp_path)
    model = tmp_path / "bad.json"
    model.write_text(json.dumps(src))
    code = main(["update", str(model), str(files["test"]), "--quiet"])
    err = capsys.readouterr().err
    assert code == 2 and err.startswith("error: bad.json") and words in err and err.count("\n") == 1, err


def test_asymmetric_substructure_is_refused(files, capsys, tmp_path):
    import scipy.io as sio
    src = json.loads(files["mtx"].read_text())
    base = files["mtx"].parent
    pm, _ = load_model(files["mtx"])
    A = pm.triplets("K").matrix(pm.n_dofs, select=[0]).tolil()
    i, j = A.nonzero()[0][0], A.nonzero()[1][0]
    if i == j:
        j = (j + 1) % pm.n_dofs
    A[i, j] += 1e3 * abs(A).max()
    sio.mmwrite(str(tmp_path / "asym.mtx"), A.tocsr())
    for k in ("K0", "M0"):
        src["matrices"][k] = str(base / src["matrices"][k])
    for s in src["matrices"]["substructures"]:
        s["K"] = str(base / s["K"])
    src["matrices"]["substructures"][0]["K"] = "asym.mtx"
    if isinstance(src["matrices"]["dofs"], str):
        src["matrices"]["dofs"] = str(base / src["matrices"]["dofs"])
    (tmp_path / "m.json").write_text(json.dumps(src))
    code = main(["update", str(tmp_path / "m.json"), str(files["test"]), "--quiet"])
    err = capsys.readouterr().err
    assert code == 2 and "symmetric" in err and err.count("\n") == 1, err


def test_frame_and_matrix_error_maps_agree(frame, files):
    """The error map of the matrix model (its substructures) is the frame's per element."""
    from cre_nlp.io.testfiles import load_test
    from cre_nlp.localize.error_map import localize
    test = load_test(files["test"])
    pm_f = frame.parametric(_cands(frame))
    pm_m, _ = load_model(files["mtx"])
    Lf, Lm = localize(pm_f, test, r=0.5), localize(pm_m, test, r=0.5)
    assert np.allclose(Lf.zone_eps, Lm.zone_eps, rtol=1e-9, atol=1e-14 * Lf.eps)
    assert int(np.argmax(Lf.zone_eps)) == int(np.argmax(Lm.zone_eps))
