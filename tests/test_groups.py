"""Grouped parameters: one factor on a property of a named group of elements, per-parameter
bounds, the error map and the report per group, the model file's syntax and its errors."""
import dataclasses
import json

import numpy as np
import pytest

from cre_nlp import Frame2D, simulate_test, update
from cre_nlp.cli.app import main
from cre_nlp.errors import InputError
from cre_nlp.io.models import load_model, model_from_dict, model_to_dict
from cre_nlp.io.testfiles import save_test

GROUPS = {"root": (1, 2, 3), "mid": (7, 8, 9), "tip": (13, 14, 15)}
SENSORS = [(n, "uy") for n in range(1, 16, 2)]


def beam(**kw):
    f = Frame2D.beam(length=1.8, n_elements=15, E=2e11, A=1e-4, I=8.33e-10, rho=7800)
    return dataclasses.replace(f, groups=dict(GROUPS), **kw)


def candidates():
    return [("group", g, t) for g in GROUPS for t in ("I", "A")]


def test_group_parameter_is_the_sum_of_its_elements():
    f = beam()
    pm = f.parametric(candidates())
    j = pm.param_index(("group", "mid", "I"))
    p = np.zeros(pm.n_params)
    p[j] = 0.6
    ref = f.with_factors({(e, "I"): 1.6 for e in GROUPS["mid"]}).parametric(candidates())
    assert abs(pm.K(p) - ref.K0).max() <= 1e-12 * abs(ref.K0).max()
    assert abs(pm.M(p) - ref.M0).max() == 0.0
    # the group key in with_factors multiplies each member
    assert abs(f.with_factors({("group", "mid", "I"): 1.6}).parametric().K0 - ref.K0).max() == 0.0


def test_update_finds_the_group_factor_noise_free():
    f = beam()
    real = f.with_factors({("group", "mid", "I"): 1.6})
    test = simulate_test(real, sensors=SENSORS, n_modes=5, noise=(0, 0), seed=0)
    res = update(f, test, candidates=candidates())
    found = {key: fac for _, key, fac in res.corrections()}
    assert set(found) == {("group", "mid", "I")}
    assert found[("group", "mid", "I")] == pytest.approx(1.6, rel=1e-6)  # exact data: round-off only
    # the error map per group: the changed group carries the largest share at stage 1
    groups = res.to_dict()["stages"][0]["group_errors"]
    assert max(groups, key=groups.get) == "mid"
    assert "group" in res.summary() and "mid" in res.summary()


def test_per_parameter_bounds_cap_the_factor():
    f = beam(bounds={("group", "mid", "I"): (0.5, 1.3)})
    real = f.with_factors({("group", "mid", "I"): 1.6})
    test = simulate_test(real, sensors=SENSORS, n_modes=5, noise=(0, 0), seed=0)
    res = update(f, test, candidates=[("group", "mid", "I"), ("group", "tip", "I")])
    found = {key: fac for _, key, fac in res.corrections()}
    assert found[("group", "mid", "I")] <= 1.3 + 1e-6  # at or within its own bound
    assert found[("group", "mid", "I")] == pytest.approx(1.3, abs=1e-3)


MODEL = {
    "name": "beam", "mass": "lumped",
    "nodes": [{"id": i, "x": 0.12 * i, "y": 0.0} for i in range(16)],
    "materials": {"steel": {"E": 2e11, "rho": 7800}},
    "sections": {"bar": {"A": 1e-4, "I": 8.33e-10}},
    "elements": [{"id": k, "nodes": [k - 1, k], "material": "steel", "section": "bar"} for k in range(1, 16)],
    "supports": [{"node": 0, "dofs": ["ux", "uy", "rz"]}],
    "parameters": [
        {"group": "mid", "elements": [7, 8, 9], "type": "I", "bounds": [0.5, 3.0]},
        {"group": "mid", "type": "A"},
        {"group": "tip", "elements": [13, 14, 15], "type": "I"},
        {"element": 2, "type": "I", "bounds": [0.8, 1.2]},
    ],
}


def test_model_file_groups_round_trip():
    frame, cands = model_from_dict(json.loads(json.dumps(MODEL)), source="beam.json")
    assert cands == [("group", "mid", "I"), ("group", "mid", "A"), ("group", "tip", "I"), (2, "I")]
    assert frame.groups == {"mid": (7, 8, 9), "tip": (13, 14, 15)}
    assert frame.bounds == {("group", "mid", "I"): (0.5, 3.0), (2, "I"): (0.8, 1.2)}
    d = model_to_dict(frame, cands)
    again, cands2 = model_from_dict(json.loads(json.dumps(d)), source="again.json")
    assert cands2 == cands and again.groups == frame.groups and again.bounds == frame.bounds
    pm = frame.parametric(cands)
    assert pm.factor_bounds((0.1, 10.0)).tolist() == [[0.5, 3.0], [0.1, 10.0], [0.1, 10.0], [0.8, 1.2]]


@pytest.mark.parametrize("edit, words", [
    (lambda d: d["parameters"][0].update(elements=[7, 99]), "group 'mid': unknown element 99"),
    (lambda d: d["parameters"][0].update(elements=[7, 7]), "group 'mid': an element is listed twice"),
    (lambda d: d["parameters"][1].update(elements=[1, 2]), "group 'mid': is listed again with other elements"),
    (lambda d: d["parameters"][2].pop("elements"), "group 'tip': needs \"elements\""),
    (lambda d: d["parameters"][0].update(bounds=[1.5, 3.0]), "0 <= low < 1 < high"),
    (lambda d: d["parameters"][3].update(bounds=[0.5]), "0 <= low < 1 < high"),
    (lambda d: d["parameters"][0].update(type="Iy"), "unknown parameter type 'Iy' for group 'mid'"),
    (lambda d: d["parameters"].append({"group": "mid", "type": "I"}), "listed twice"),
    (lambda d: d["parameters"][0].update(group=""), "group"),
])
def test_model_file_group_errors(edit, words):
    d = json.loads(json.dumps(MODEL))
    edit(d)
    with pytest.raises(InputError) as exc:
        model_from_dict(d, source="beam.json")
    msg = str(exc.value)
    assert "\n" not in msg and msg.startswith("beam.json") and words in msg


def test_frame_rejects_bad_groups():
    f = Frame2D.beam(length=1.8, n_elements=15, E=2e11, A=1e-4, I=8.33e-10, rho=7800)
    with pytest.raises(InputError, match="group 'g': unknown element 40"):
        dataclasses.replace(f, groups={"g": (1, 40)})
    with pytest.raises(InputError, match="unknown group 'nope'"):
        f.with_factors({("group", "nope", "I"): 2.0})


def test_cli_update_on_a_grouped_model_file(tmp_path, capsys):
    model = tmp_path / "beam.json"
    model.write_text(json.dumps(MODEL))
    frame, _ = load_model(model)
    real = frame.with_factors({("group", "mid", "I"): 1.6})
    save_test(tmp_path / "test.json", simulate_test(real, sensors=SENSORS, n_modes=5, noise=(0, 0), seed=0))
    code = main(["update", str(model), str(tmp_path / "test.json"), "--json", str(tmp_path / "r.json"),
                 "--updated-model", str(tmp_path / "updated.json"), "--quiet"])
    assert code == 0
    out = capsys.readouterr().out
    assert "group mid (3 elements): bending stiffness EI is 1.60 times the model's" in out
    updated, cands = load_model(tmp_path / "updated.json")
    assert [e.I for e in updated.elements if e.id in (7, 8, 9)] == pytest.approx([1.6 * 8.33e-10] * 3, rel=1e-6)
    assert ("group", "mid", "I") in cands  # the groups survive in the written model


def test_space_frame_groups_and_bounds_round_trip():
    """A space frame's group (the first storey's columns, I_y) with its bounds: K(p) is its members'
    factor, the "dim": 3 model file keeps group and bounds, and update finds the group's factor."""
    from cre_nlp.lab.structures import SPACE_MODES, SPACE_SENSORS, space_frame

    f = space_frame()
    cols = tuple(range(1, 9))  # first storey: 4 columns of 2 elements
    f = dataclasses.replace(f, groups={"columns_1": cols}, bounds={("group", "columns_1", "Iy"): (0.5, 2.0)})
    cands = [("group", "columns_1", "Iy"), ("group", "columns_1", "Iz")]
    pm = f.parametric(cands)
    p = np.zeros(2)
    p[0] = -0.3
    ref = f.with_factors({(e, "Iy"): 0.7 for e in cols}).parametric(cands)
    assert abs(pm.K(p) - ref.K0).max() <= 1e-12 * abs(ref.K0).max()
    back, cands2 = model_from_dict(json.loads(json.dumps(model_to_dict(f, cands))), source="frame3d.json")
    assert cands2 == cands and back.groups == f.groups and back.bounds == f.bounds
    test = simulate_test(f.with_factors({("group", "columns_1", "Iy"): 0.7}), sensors=list(SPACE_SENSORS),
                         n_modes=SPACE_MODES, noise=(0, 0))
    res = update(f, test, candidates=cands)
    found = {key: fac for _, key, fac in res.corrections()}
    assert found == pytest.approx({("group", "columns_1", "Iy"): 0.7}, rel=1e-6)
