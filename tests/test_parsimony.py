"""A member that may vanish (lower bound 0), factors at a bound said so, and the backward
test: a parameter stays accepted only if the final fit needs it.

The structure is the braced frame of ``lab.braced`` made small: 1 x 1 bay, 2 storeys
(8 braces, the columns and the beams of each storey: 12 substructures, 48 DOFs)."""
import numpy as np
import pytest
from scipy.stats import chi2

from cre_nlp.data.testdata import TestData
from cre_nlp.decide.gate import LikelihoodGate
from cre_nlp.lab.braced import braced_frame, braced_model, braced_sensors, braced_test
from cre_nlp.pipeline.diagnose import diagnose
from cre_nlp.pipeline.findings import at_bound, hypotheses, parsimony
from cre_nlp.pipeline.settings import Staged
from cre_nlp.pipeline.update import update
from cre_nlp.select.scoring import search_1d

BAYS, STOREYS, MODES = (1, 1), 2, 4
REMOVED = 2  # brace_2: storey 1, the facade y = 3 m


@pytest.fixture(scope="module")
def frame():
    return braced_frame(bays=BAYS, storeys=STOREYS)


def _test(frame, noise=(0.0, 0.0), seed=0, stated=True, removed=(REMOVED,)):
    return braced_test(removed, (), noise=noise, seed=seed, stated=stated, n_modes=MODES, frame=frame,
                       sensors=braced_sensors(BAYS, STOREYS))


def _index(pm, name):
    return pm.param_index((name,))


def test_search_1d_reaches_a_lower_bound_of_zero():
    """The 1-D search on log(factor) with a lower bound 0: no math domain error, and the factor 0
    itself is found when the objective is least there (and not when it is not)."""
    removal, f = search_1d(lambda d: (1.0 + d) ** 2, 1.0, 1.0, (0.0, 10.0))
    assert f == 0.0 and removal == pytest.approx(1.0)
    removal, f = search_1d(lambda d: (0.3 - (1.0 + d)) ** 2, 0.49, 1.0, (0.0, 10.0))
    assert f == pytest.approx(0.3, rel=1e-4) and removal == pytest.approx(1.0, abs=1e-8)


def test_bound_zero_diagnose_and_update_find_the_member_gone(frame):
    """Bounds (0, 10) on every substructure (as a model file gives them): diagnose and update
    under the noise test's level run through (no traceback) and fit the removed brace at 0,
    said to be at its lower bound, in the words and the JSON."""
    pm = braced_model(frame, bounds=(0.0, 10.0))
    j = _index(pm, f"brace_{REMOVED}")
    test = _test(frame)
    for selection in ("greedy", "sparse"):
        dg = diagnose(pm, test, kinds=("element",),
                      strategy=Staged(max_stages=4, selection=selection, floor_rule="level"))
        acc = {h.key: h for h in dg.accepted}
        assert (f"brace_{REMOVED}",) in acc, selection
        h = acc[(f"brace_{REMOVED}",)]
        assert h.value == pytest.approx(0.0, abs=1e-6)
        assert "at its lower bound 0: the data ask for less" in h.text
        found = [d for d in dg.to_dict()["findings"] if d["name"] == f"brace_{REMOVED}"]
        assert found[0]["at_bound"] == "lower"
        assert len(acc) == 1, (selection, list(acc))
    res = update(pm, test, Staged(max_stages=3, floor_rule="level", assumed_noise=(0.005, 0.03)))
    assert res.changed() == [j] and res.p[j] == pytest.approx(-1.0, abs=1e-6)


def test_at_the_default_bound_the_words_say_the_data_ask_for_less(frame):
    """With the default lower bound 0.05 a removed brace cannot be fitted: its factor is at the
    bound, and the findings say so ("lower" in the JSON); a factor inside its bounds has None."""
    pm = braced_model(frame)
    dg = diagnose(pm, _test(frame, noise=(0.005, 0.03), seed=3), kinds=("element",))
    h = {h.key: h for h in dg.accepted}[(f"brace_{REMOVED}",)]
    assert h.value == pytest.approx(0.05)
    assert "at its lower bound 0.05: the data ask for less" in h.text
    assert h.to_dict()["at_bound"] == "lower"
    res = dg.result
    j, other = _index(pm, f"brace_{REMOVED}"), _index(pm, "brace_1")
    assert at_bound(res, j) == "lower" and at_bound(res, other) is None
    assert at_bound(res, other, p=9.0) == "upper" and at_bound(res, other, p=0.5) is None


def test_a_model_file_with_bounds_zero_runs_diagnose_and_update_level(frame, tmp_path, capsys):
    """The matrix model written with bounds [0, 10] on every substructure (the model file's
    check admits them): ``cre-nlp diagnose`` and ``cre-nlp update --level`` exit 0 with no
    traceback, and the removed brace's factor is 0 to the JSON's precision."""
    import json

    from cre_nlp.cli.app import main
    from cre_nlp.io.matrix_export import export_matrix_model
    from cre_nlp.io.testfiles import save_test

    path = export_matrix_model(braced_model(frame, bounds=(0.0, 10.0)), tmp_path / "m")
    assert json.loads(path.read_text())["matrices"]["substructures"][0]["bounds"] == [0.0, 10.0]
    save_test(tmp_path / "t.json", _test(frame))
    for cmd in (["diagnose"], ["update", "--level", "0.01"]):
        code = main([cmd[0], str(path), str(tmp_path / "t.json"), "--quiet", *cmd[1:], "--json",
                     str(tmp_path / "out.json")])
        err = capsys.readouterr().err
        assert code == 0 and "Traceback" not in err, err
        found = {f["name"]: f for f in json.loads((tmp_path / "out.json").read_text())["findings"]}
        assert list(found) == [f"brace_{REMOVED}"]
        assert found[f"brace_{REMOVED}"]["factor" if cmd[0] == "update" else "value"] == pytest.approx(0.0, abs=1e-6)


@pytest.fixture(scope="module")
def fitted(frame):
    """The update of a noisy test of the removed brace (stated std), bounds (0, 10)."""
    pm = braced_model(frame, bounds=(0.0, 10.0))
    test = _test(frame, noise=(0.005, 0.03), seed=5)
    return update(pm, test, Staged(max_stages=3, floor_rule="level"))


def test_the_backward_test_drops_a_parameter_the_fit_does_not_need(fitted):
    """To the update's one finding a parameter the data do not need is added (a column storey
    at 1.01): the backward test drops it -- the refit without it raises the chi2 within the
    noise -- keeps the removed brace, and the kept one's value is its refit alone."""
    res = fitted
    pm = res.model
    j, extra = _index(pm, f"brace_{REMOVED}"), _index(pm, "columns_2")
    assert res.changed() == [j]
    p = res.p.copy()
    p[extra] = 0.01
    from dataclasses import replace

    padded = replace(res, p=p, active=(j, extra))
    needed = parsimony(padded)
    assert needed.keep == [j]
    assert set(needed.dropped) == {extra}
    _, why = needed.dropped[extra]
    assert why.startswith("not needed by the final fit") and "chi2 +" in why
    assert needed.result.changed() == [j]
    assert needed.result.p[j] == pytest.approx(res.p[j], abs=1e-6)
    # the findings: the extra one not accepted, with the reason
    hyps = hypotheses(padded, [j, extra], {}, 0.0)
    by_key = {h.key: h for h in hyps}
    assert by_key[(f"brace_{REMOVED}",)].accepted
    assert not by_key[("columns_2",)].accepted
    assert "not accepted: not needed by the final fit" in by_key[("columns_2",)].text


def test_the_backward_test_keeps_what_the_fit_needs(fitted, frame):
    """Two real changes (the brace removed, brace 5 at 0.5): both are needed,
    neither is dropped; the rule's threshold is at least the chi-square(1) quantile at
    level / k."""
    pm = fitted.model
    j, col = _index(pm, f"brace_{REMOVED}"), _index(pm, "brace_5")
    p_real = np.zeros(pm.n_params)
    p_real[[j, col]] = (-1.0, -0.5)
    from cre_nlp.data.simulate import simulate_test

    t = simulate_test(pm, sensors=list(braced_sensors(BAYS, STOREYS)), n_modes=MODES, p=p_real,
                      noise=(0.005, 0.03), seed=7, noise_model="channel")
    from dataclasses import replace

    res = replace(fitted, test=t, p=p_real.copy(), active=(j, col))
    gate = LikelihoodGate.of(res)
    fit = gate.ml_fit(res.p, (j, col), {})
    bk = gate.backward(fit[0], (j, col), {}, 0.01)
    assert bk.dropped == () and set(bk.active) == {j, col}
    assert bk.threshold >= chi2.isf(0.01 / 2, 1) - 1e-9
    assert all(up > bk.threshold and ratio > bk.z for up, ratio in bk.kept.values())
    assert bk.p[col] == pytest.approx(-0.5, abs=0.1)


def test_no_std_no_backward_test(fitted):
    """Exact data diagnosed as exact (no std, no assumed noise): there is no likelihood to
    test against, and nothing is dropped."""
    res = fitted
    t = res.test
    from dataclasses import replace

    bare = replace(res, test=TestData(t.sensors, t.freq, t.shapes, source=t.source),
                   settings=replace(res.settings, assumed_noise=None))
    assert LikelihoodGate.of(bare) is None
    needed = parsimony(bare)
    assert needed.dropped == {} and needed.result is bare
