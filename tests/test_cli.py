"""The command line: reports, JSON files, one-line errors with exit status 2."""
import json
import pathlib

import pytest

from cre_nlp.cli.app import main
from cre_nlp.data.simulate import simulate_test
from cre_nlp.io import models as io
from cre_nlp.io import testfiles

ROOT = pathlib.Path(__file__).resolve().parents[1]


@pytest.fixture
def files(tmp_path, cantilever, sensors):
    model = tmp_path / "model.json"
    test = tmp_path / "test.json"
    io.save_model(model, cantilever)
    testfiles.save_test(test, simulate_test(cantilever.with_factors({(11, "I"): 0.6}), sensors, 5))
    return model, test


def test_update_from_files_finds_the_hidden_change_and_writes_outputs(files, tmp_path, capsys):
    model, test = files
    out, upd = tmp_path / "report.json", tmp_path / "updated.json"
    assert main(["update", str(model), str(test), "--json", str(out), "--updated-model", str(upd), "--quiet"]) == 0
    text = capsys.readouterr().out
    assert "element 11: bending stiffness EI is 0.60 times the model's" in text
    d = json.loads(out.read_text())
    assert [(f["element"], f["type"]) for f in d["findings"]] == [(11, "I")]
    # the updated model reloads and reproduces the updated frequencies
    frame, _ = io.load_model(upd)
    f = frame.parametric().modes(5).freq
    assert f == pytest.approx(d["frequencies"]["updated"], rel=1e-8)


def test_run_case_prints_the_diagnosis(capsys):
    assert main(["run", str(ROOT / "cases" / "cantilever.py"), "--quiet"]) == 0
    text = capsys.readouterr().out
    assert "element 8: bending stiffness EI is 2.00 times the model's" in text
    assert "rank  zone" in text and "#" in text  # the ranked error map with its bar chart


@pytest.mark.parametrize("edit,words", [
    (lambda d: d["elements"][2].update(material="stel"), "unknown material"),
    (lambda d: d["elements"][0].update(nodes=[0, 99]), "unknown node"),
    (lambda d: d["sections"]["s1"].update(I=-1.0), "I"),
    (lambda d: d.update(supports=[]), "mechanism"),
])
def test_bad_model_is_one_line_error_with_status_2(files, capsys, edit, words):
    model, test = files
    d = json.loads(model.read_text())
    edit(d)
    model.write_text(json.dumps(d))
    assert main(["update", str(model), str(test), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error:") and len(err.splitlines()) == 1 and words in err


def test_sensor_on_clamped_dof_and_wrong_shape_length_are_one_line_errors(files, capsys):
    model, test = files
    d = json.loads(test.read_text())
    d["sensors"][0] = {"node": 0, "dof": "uy"}
    test.write_text(json.dumps(d))
    assert main(["update", str(model), str(test), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert "fixed by a support" in err and len(err.splitlines()) == 1
    d["modes"][1]["shape"] = d["modes"][1]["shape"][:-1]
    test.write_text(json.dumps(d))
    assert main(["update", str(model), str(test), "--quiet"]) == 2
    assert "shape has 6 values but there are 7 sensors" in capsys.readouterr().err


def test_r_outside_unit_interval_on_the_command_line(files, capsys):
    model, test = files
    assert main(["update", str(model), str(test), "--r", "1.5", "--quiet"]) == 2
    assert "between 0 and 1" in capsys.readouterr().err
