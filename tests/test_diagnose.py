"""diagnose(): hidden effects in the data must be found -- right kind, right place, right value.

Two structures (the paper's cantilever and our portal frame, cre_nlp.lab.structures),
six hidden effects each (stiffness up, stiffness down, a missing point mass,
a clamp replaced by a rotational spring, a flexible joint, two simultaneous
effects), noise-free and at moderate noise (0.5 % frequencies, 3 % shapes,
seed 0).  Null tests: the exact model with noise is "adequate" over seeds.

Tolerances:
* noise-free: 0.5 % on every value (the recovery is exact to ~1e-5; the
  extensions' rigid nominal is within ~1e-7 of rigid);
* moderate noise: |value - true| <= 20 % (elements, point masses) or 30 %
  (springs, whose effect on the modes saturates as they stiffen), and within
  4 reported resampling std or 10 %, whichever is larger.  The 50-seed study
  (studies/diagnose_hit_rate.py, README) measured 95th percentiles of the
  relative error below these bounds for every effect found.
"""
import json
import math

import numpy as np
import pytest

from cre_nlp.cli.app import main
from cre_nlp.data.simulate import MODERATE_NOISE, simulate_test
from cre_nlp.errors import InputError
from cre_nlp.io import models as io
from cre_nlp.io import testfiles
from cre_nlp.lab.structures import EFFECTS, STRUCTURES, simulated
from cre_nlp.pipeline.diagnose import diagnose

IDS = [f"{e.structure}-{e.name.replace(' ', '-')}" for e in EFFECTS]


def _check(dg, effect, rel_tol, std_factor=None):
    acc = dg.findings()
    exp = effect.expected()
    for ex in exp:
        hits = [h for h in acc if ex.matches(h)]
        assert hits, f"{effect.name}: {ex.kind} at {ex.location} not found; accepted: {[h['text'] for h in acc]}"
        v = hits[0]["value"]
        err = abs(v - ex.value)
        tol = rel_tol * abs(ex.value)
        if std_factor is not None:
            sd = hits[0]["std"]
            assert sd is not None and 0 < sd < 0.5 * abs(ex.value), f"std {sd} is not a usable uncertainty"
            tol = min(tol, max(std_factor * sd, 0.10 * abs(ex.value)))
        assert err <= tol, f"{effect.name}: {ex.kind} value {v:.5g}, true {ex.value:.5g} (tolerance {tol:.3g})"
    # nothing else accepted
    extra = [h["text"] for h in acc if not any(ex.matches(h) for ex in exp)]
    assert not extra, f"{effect.name}: wrong findings {extra}"
    want = "parameter error" if all(ex.kind == "element" for ex in exp) else "model-form error"
    assert dg.verdict == want


@pytest.mark.parametrize("effect", EFFECTS, ids=IDS)
def test_hidden_effect_is_found_noise_free(effect):
    model, test = simulated(effect)
    dg = diagnose(model, test, draws=0)
    _check(dg, effect, rel_tol=0.005)
    # the gain: the corrected/extended model reproduces the data
    assert dg.gain["max_abs_frequency_error_pct"][1] < 0.01
    assert dg.gain["min_mac"][1] > 0.9999
    ho = dg.gain["held_out"]["per_mode"]
    assert ho and abs(ho[0]["frequency_error_pct"][1]) < 0.01


@pytest.mark.parametrize("effect", EFFECTS, ids=IDS)
def test_hidden_effect_is_found_at_moderate_noise(effect):
    rel = 0.30 if any(ex.kind.endswith("spring") for ex in effect.expected()) else 0.20
    model, test = simulated(effect, noise=MODERATE_NOISE, seed=0)
    dg = diagnose(model, test, draws=6)
    _check(dg, effect, rel_tol=rel, std_factor=4.0)
    g = dg.gain
    assert g["global_error"][1] < g["global_error"][0]
    assert g["max_abs_frequency_error_pct"][1] < g["max_abs_frequency_error_pct"][0]


@pytest.mark.parametrize("structure", sorted(STRUCTURES))
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_exact_model_with_noise_is_adequate(structure, seed):
    build, sensors, n_modes = STRUCTURES[structure]
    model = build()
    test = simulate_test(model, list(sensors), n_modes, noise=MODERATE_NOISE, seed=seed)
    dg = diagnose(model, test, draws=0)
    assert dg.verdict == "adequate", dg.verdict_text
    assert dg.findings() == []
    assert dg.noise_floor is not None and dg.noise_source == "stated"
    assert all(not h.accepted for h in dg.hypotheses)


def test_exact_data_of_the_exact_model_is_adequate():
    model, test = simulated(EFFECTS[0])
    test = simulate_test(model, [(n, "uy") for n in (3, 5, 7, 9, 11, 13, 15)], 5)
    dg = diagnose(model, test, draws=0)
    assert dg.verdict == "adequate" and dg.findings() == []
    assert dg.noise_source == "assumed"  # no std stated: the default 0.5 % / 3 % is assumed and said


def test_report_keys_and_written_model_reproduces_the_updated_frequencies(tmp_path):
    effect = next(e for e in EFFECTS if e.structure == "cantilever" and e.name == "flexible joint")
    model, test = simulated(effect, noise=MODERATE_NOISE, seed=0)
    dg = diagnose(model, test, draws=3)
    d = json.loads(json.dumps(dg.to_dict()))  # JSON-serializable
    assert isinstance(d["noise_floor"], float)
    assert d["verdict"] in ("adequate", "parameter error", "model-form error")
    for h in d["hypotheses"]:
        assert {"kind", "value", "std", "error_removed", "accepted", "text"} <= set(h)
        if h["kind"] == "element":
            assert {"element", "type"} <= set(h)
        else:
            assert "node" in h
        if h["kind"].endswith("spring"):
            assert h["dof"] in ("ux", "uy", "rz")
    acc = [h for h in d["hypotheses"] if h["accepted"]]
    assert acc == d["findings"] and acc[0]["kind"] == "hinge_spring" and acc[0]["node"] == 6
    g = d["gain"]
    assert len(g["global_error"]) == 2 and len(g["max_abs_frequency_error_pct"]) == 2 and len(g["min_mac"]) == 2
    assert g["held_out"]["modes"] == [5] and len(g["held_out"]["max_abs_frequency_error_pct"]) == 2
    # the written-out model reloads and reproduces the updated frequencies exactly
    path = tmp_path / "updated.json"
    io.save_model(path, dg.updated_model)
    back, _ = io.load_model(path)
    assert back.hinges and back.hinges[0][:2] == (6, 7)
    f_back = back.parametric().modes(test.n_modes + 2).freq
    f_after = np.array(g["frequencies"]["after"])
    assert np.allclose(np.sort(f_back)[: len(f_after)], np.sort(f_after), rtol=1e-12, atol=0)


def test_support_spring_is_written_as_a_released_support(tmp_path):
    effect = next(e for e in EFFECTS if e.structure == "cantilever" and e.name == "flexible support")
    model, test = simulated(effect)
    dg = diagnose(model, test, draws=0)
    upd = dg.updated_model
    assert upd.supports[0] == ("ux", "uy") and upd.springs[0][:2] == (0, "rz")
    assert math.isclose(upd.springs[0][2], effect.support_springs[0][2], rel_tol=1e-3)


def test_diagnose_cli_end_to_end_and_bad_input(tmp_path, capsys):
    effect = next(e for e in EFFECTS if e.structure == "cantilever" and e.name == "missing mass")
    model, test = simulated(effect, noise=MODERATE_NOISE, seed=0)
    mpath, tpath = tmp_path / "model.json", tmp_path / "test.json"
    io.save_model(mpath, model)
    testfiles.save_test(tpath, test)
    out, upd = tmp_path / "out.json", tmp_path / "upd.json"
    rc = main(["diagnose", str(mpath), str(tpath), "--json", str(out), "--updated-model", str(upd), "--quiet",
               "--draws", "2"])
    text = capsys.readouterr().out
    assert rc == 0
    assert "verdict: MODEL-FORM ERROR" in text and "missing at node 11" in text
    d = json.loads(out.read_text())
    assert d["findings"][0]["kind"] == "point_mass" and d["findings"][0]["node"] == 11
    back, _ = io.load_model(upd)
    assert 11 in back.point_masses
    # a test with fewer modes than asked: one line naming the file
    rc = main(["diagnose", str(mpath), str(tpath), "--n-modes", "9", "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "test.json" in err[0] and "9 modes asked for but the test has 5" in err[0]
    rc = main(["diagnose", str(mpath), str(tpath), "--kinds", "magic", "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "unknown hypothesis kind 'magic'" in err[0]


def test_kinds_can_be_restricted_and_then_the_cause_is_mimicked_or_not_found():
    """Without point-mass hypotheses a missing mass cannot be named as such."""
    effect = next(e for e in EFFECTS if e.structure == "cantilever" and e.name == "missing mass")
    model, test = simulated(effect)
    dg = diagnose(model, test, kinds=("element",), draws=0)
    assert all(h["kind"] == "element" for h in dg.findings())


def test_n_modes_and_held_out_arguments_are_checked():
    model, test = simulated(EFFECTS[0])
    with pytest.raises(InputError, match="6 modes asked for but the test has 5"):
        diagnose(model, test, n_modes=6)
    with pytest.raises(InputError, match="held_out: mode 7 is not a test mode"):
        diagnose(model, test, held_out=[7])
    with pytest.raises(InputError, match="unknown hypothesis kind"):
        diagnose(model, test, kinds=("element", "crack"))


def test_report_directory_of_a_diagnosis(tmp_path):
    pytest.importorskip("matplotlib")
    from cre_nlp.report.write import write_report

    effect = next(e for e in EFFECTS if e.structure == "cantilever" and e.name == "flexible support")
    model, test = simulated(effect)
    dg = diagnose(model, test, draws=0)
    out = write_report(dg, tmp_path / "rep")
    d = json.loads((tmp_path / "rep" / "report.json").read_text())
    assert d["verdict"] == dg.verdict == "model-form error"
    assert [h["text"] for h in d["hypotheses"]] == [h.text for h in dg.hypotheses]
    assert d["findings"][0]["kind"] == "support_spring"
    md = (tmp_path / "rep" / "report.md").read_text()
    assert "## Diagnosis" in md and "the support at node 0 is not rigid in rz" in md
    for f in out["figures"].values():
        assert (tmp_path / "rep" / f.split("/")[-1]).stat().st_size > 1000


def test_matrices_model_gets_its_own_parameters_as_hypotheses():
    """A ParametricModel (e.g. from another FE code) is diagnosed with its own parameters only."""
    model, test = simulated(EFFECTS[0])
    dg = diagnose(model.parametric(), test, draws=0)
    assert [(h["kind"], h["element"], h["type"]) for h in dg.findings()] == [("element", 8, "I")]
    assert dg.updated_model is None and dg.verdict == "parameter error"
    assert dg.gain["max_abs_frequency_error_pct"][1] < 0.01
    assert abs(dg.gain["held_out"]["per_mode"][0]["frequency_error_pct"][1]) < 0.01
