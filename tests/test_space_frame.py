"""Hidden effects in a space frame (cre_nlp.lab.structures: 1 x 1 bays, 2 storeys, 144 DOFs, ux, uy
at the 8 floor corners and the corner columns' mid-heights, 4 modes): a column's I_y, an eccentric mass at a floor corner, a
flexible base about one axis, a semi-rigid joint about one axis -- each found with the right
kind, place and axis; the exact model adequate; the same from the command line."""
import json

import pytest

from cre_nlp.cli.app import main
from cre_nlp.data.simulate import MODERATE_NOISE, simulate_test
from cre_nlp.data.testdata import COVER_RATIO, covering_modes, pairing_count
from cre_nlp.io.models import load_model, save_model
from cre_nlp.io.testfiles import save_test
from cre_nlp.lab.structures import EFFECTS, STRUCTURES, simulated
from cre_nlp.pipeline.diagnose import diagnose

SPACE = [e for e in EFFECTS if e.structure == "space frame"]


def _found(dg, effect):
    """The accepted hypotheses that match each expected cause (kind, place, axis)."""
    acc = dg.findings()
    return [[h for h in acc if ex.matches(h)] for ex in effect.expected()], acc


@pytest.mark.parametrize("effect", SPACE, ids=[e.name for e in SPACE])
def test_hidden_effect_found_noise_free(effect):
    model, test = simulated(effect)
    dg = diagnose(model, test, noise=(0, 0), draws=0)
    matches, acc = _found(dg, effect)
    assert all(len(m) == 1 for m in matches), [h["text"] for h in acc]
    assert len(acc) == len(effect.expected())  # nothing else accepted
    for ex, (h,) in zip(effect.expected(), matches):
        # exact data: the NLP's tolerance (the springs' values span decades: relative 1e-4)
        assert h["value"] == pytest.approx(ex.value, rel=1e-4)
    want = "parameter error" if all(ex.kind == "element" for ex in effect.expected()) else "model-form error"
    assert dg.verdict == want


def test_exact_space_frame_is_adequate_noise_free_and_noisy():
    build, sensors, n_modes = STRUCTURES["space frame"]
    model = build()
    for noise in ((0.0, 0.0), MODERATE_NOISE):
        test = simulate_test(model, list(sensors), n_modes, noise=noise, seed=3)
        dg = diagnose(model, test, noise=noise, draws=0)
        assert dg.verdict == "adequate" and not dg.findings(), (noise, [h["text"] for h in dg.findings()])


def test_a_test_that_skips_local_modes_pairs_with_the_model():
    """The horizontal sensors see modes 1-4 and 17 of the space frame; modes 5-16 are local
    (at most 20 % of their largest component at a sensor).  A test of modes 1-4 and 17 pairs
    with the model's modes 1-4 and 17 (the pairing looks beyond the first max(n + 4, 2 n)
    model modes until it passes 1.1 x the test's highest frequency), and the exact model is
    adequate at 0.5 % / 3 % noise.  Before, only the first 10 were looked at and the exact
    model was judged a model-form error."""
    build, sensors, _ = STRUCTURES["space frame"]
    model = build()
    test = simulate_test(model, list(sensors), 5, noise=MODERATE_NOISE, seed=0, mode_list=[0, 1, 2, 3, 16])
    modes = covering_modes(model.parametric(), test)
    assert len(modes.lam) > 17 and modes.freq[-1] >= COVER_RATIO * test.freq.max()
    dg = diagnose(model, test)
    assert list(dg.result.initial_pairing.fe) == [0, 1, 2, 3, 16]
    assert dg.verdict == "adequate" and not dg.findings(), dg.verdict_text


def test_covering_modes_computes_no_more_when_the_first_reach():
    """The cantilever's 5 modes: its first 10 model modes reach 4 times the test's highest
    frequency, so no more are computed (the pairing of every benchmark test is unchanged)."""
    build, sensors, n_modes = STRUCTURES["cantilever"]
    model = build()
    test = simulate_test(model, list(sensors), n_modes)
    assert len(covering_modes(model.parametric(), test).lam) == pairing_count(test) == 10


@pytest.mark.parametrize("noise_model", ["multiplicative", "channel"])
def test_corner_mass_found_in_noisy_data(noise_model):
    """0.5 % / 3 % noise (seed 0), per component and per channel: the 200 kg mass at the
    corner, within 20 % (the hit-rate study's tolerance: its 95th percentile error is below
    it, studies/results/README.md) and within 4 resampling std of the truth."""
    effect = next(e for e in SPACE if e.name == "corner mass")
    model, test = simulated(effect, noise=MODERATE_NOISE, seed=0, noise_model=noise_model)
    dg = diagnose(model, test, draws=6)
    (matches,), acc = _found(dg, effect)
    assert len(acc) == 1 and len(matches) == 1, [h["text"] for h in acc]
    m = matches[0]
    assert abs(m["value"] - 200.0) <= 0.2 * 200.0
    assert abs(m["value"] - 200.0) <= 4 * m["std"] + 1e-9
    assert dg.verdict == "model-form error"


def test_semi_rigid_joint_chosen_by_the_data_over_its_twins():
    """0.5 % / 3 % noise per component, seed 1: the CRE removed by the beam element next to the
    joint (element 28's I_y), the joint itself and the column below (element 16's I_y) differs by
    0.2 %; the joint's maximum-likelihood fit has a chi2 about 110 below element 28's (the
    best-ranked, taken before) and 4 below element 16's.  The joint is taken, within 20 % (the
    hit-rate study's tolerance for springs is 30 %), and element 28 is not reported as an
    alternative: its fit is far beyond the noise of the joint's."""
    effect = next(e for e in SPACE if e.name == "semi-rigid joint")
    model, test = simulated(effect, noise=MODERATE_NOISE, seed=1)
    dg = diagnose(model, test, draws=0)
    (matches,), acc = _found(dg, effect)
    assert len(acc) == 1 and len(matches) == 1, [h["text"] for h in acc]
    h = matches[0]
    assert abs(h["value"] - effect.expected()[0].value) <= 0.2 * effect.expected()[0].value
    assert all(a.get("element") != 28 for a in h["alternatives"]), h["alternatives"]
    first = dg.result.stages[0].selected[0]
    others = {dg.result.model.parameters[s.index].key: s.chi2 for s in dg.result.stages[0].scores[:6]}
    assert others[(28, "Iy")] - first.chi2 > 50.0


def test_twins_the_data_cannot_tell_apart_are_reported():
    """Seed 3 (per component): the joint's and element 16's fits are within a chi2 of 1, below
    the margin z^2 = 5.41 of the 1 % level: the accepted joint names element 16's I_y (x 0.05)
    as the alternative the data cannot tell it from, in its text and in the JSON report."""
    effect = next(e for e in SPACE if e.name == "semi-rigid joint")
    model, test = simulated(effect, noise=MODERATE_NOISE, seed=3)
    dg = diagnose(model, test, draws=0)
    (h,) = dg.findings()
    assert effect.expected()[0].matches(h)
    (alt,) = h["alternatives"]
    assert alt["kind"] == "element" and alt["element"] == 16 and alt["type"] == "Iy"
    assert 0.0 <= alt["chi2_above"] <= 5.41 and alt["value"] == pytest.approx(0.05, abs=0.01)
    assert "cannot tell it from element 16" in h["text"]
    assert json.loads(json.dumps(dg.to_dict()))["findings"][0]["alternatives"][0]["element"] == 16


def test_space_frame_from_the_command_line(tmp_path, capsys):
    """A "dim": 3 model file and a JSON test: diagnose finds the semi-rigid joint about ry, the
    report draws the frame (an oblique view), and the written model (its hinge about ry) loads
    back with the test's frequencies."""
    pytest.importorskip("matplotlib")
    effect = next(e for e in SPACE if e.name == "semi-rigid joint")
    model, test = simulated(effect)
    save_model(tmp_path / "frame.json", model)
    save_test(tmp_path / "test.json", test)
    assert json.loads((tmp_path / "frame.json").read_text())["dim"] == 3
    code = main(["diagnose", str(tmp_path / "frame.json"), str(tmp_path / "test.json"), "--noise", "0", "0",
                 "--draws", "0", "--quiet", "--updated-model", str(tmp_path / "extended.json"),
                 "--report", str(tmp_path / "report")])
    out = capsys.readouterr()
    assert code == 0, out.err
    assert "the joint at node 11 is flexible (connection of element 28, about ry)" in out.out
    assert (tmp_path / "report" / "structure.png").stat().st_size > 10_000
    ext, _ = load_model(tmp_path / "extended.json")
    assert [(n, e, d) for n, e, d, _ in ext.hinges] == [(11, 28, "ry")]
    f = ext.parametric().modes(test.n_modes).freq
    assert f == pytest.approx(test.freq, rel=1e-6)
