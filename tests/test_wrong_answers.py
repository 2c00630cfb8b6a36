"""No confident wrong answer: data that cannot fit, inconsistent data and failed solves.

* A test that does not belong to the model (frequencies 30x or 0.001x the
  model's, random shapes) gives no finding, and the stop reason and the
  verdict say that the test does not match, with the checks.
* Inconsistent test data (a frequency given to two modes, a mode given
  twice, frequencies swapped between shapes, one sensor for five modes,
  shapes the sensors cannot tell apart) are an ``InputError`` naming the
  modes, before anything is fitted (exit status 2).
* A stage whose correction does not lower the error is reverted: no finding.
* A failed or non-finite solve is a ``SolverError`` carrying IPOPT's status
  and a hint (exit status 3).

The cantilever of Ladeveze et al. (1994), Fig. 1, with I_8 doubled, exact data
(cre_nlp.lab.structures) unless stated.
"""
import dataclasses
import json
import warnings

import numpy as np
import pytest

from cre_nlp.cli.app import main
from cre_nlp.data.simulate import PAPER_NOISE, simulate_test
from cre_nlp.data.testdata import PairingWarning, TestData, check_modes, mac
from cre_nlp.decide.acceptance import no_gain
from cre_nlp.errors import InputError, SolverError
from cre_nlp.io import models as io
from cre_nlp.io import testfiles
from cre_nlp.lab.structures import (
    CANTILEVER_SENSORS,
    PORTAL_SENSORS,
    cantilever,
    portal,
)
from cre_nlp.pipeline.diagnose import diagnose
from cre_nlp.pipeline.settings import Staged
from cre_nlp.pipeline.update import update
from formulations import Stats, cre_joint, failure_hint


@pytest.fixture(scope="module")
def model():
    return cantilever()


@pytest.fixture(scope="module")
def test(model):
    return simulate_test(model.with_factors({(8, "I"): 2.0}), list(CANTILEVER_SENSORS), 5)


def _with(test, freq=None, shapes=None):
    return TestData(test.sensors, test.freq if freq is None else freq, test.shapes if shapes is None else shapes)


def _random_shapes(test, seed=0):
    return _with(test, shapes=np.random.default_rng(seed).standard_normal(test.shapes.shape))


def _files(tmp_path, model, test):
    mpath, tpath = tmp_path / "model.json", tmp_path / "test.json"
    io.save_model(mpath, model)
    testfiles.save_test(tpath, test)
    return str(mpath), str(tpath)


# ---------------------------------------------------------------- data that cannot fit
@pytest.mark.parametrize("scale,said", [(30.0, "the test frequencies are 30"), (0.001, "the test frequencies are 0.001")])
def test_frequencies_far_from_the_model_give_no_finding_and_say_so(model, test, scale, said):
    bad = _with(test, freq=test.freq * scale)
    res = update(model, bad, Staged(max_stages=20))
    assert res.findings() == [] and not np.any(res.p)
    assert res.mismatch is not None and said in res.stop_reason
    assert "does not match this model" in res.stop_reason and "(mode 1: " in res.stop_reason
    assert all(st.solver is None for st in res.stages)  # nothing was fitted
    assert "Findings: none" in res.summary() and said in res.summary()
    dg = diagnose(model, bad, draws=0)
    assert dg.verdict == "no match" and dg.findings() == [] and dg.updated_model is not None
    assert dg.verdict_text.startswith("The test does not match this model") and said in dg.verdict_text
    assert "checks: test/model frequency ratio" in dg.verdict_text
    assert "NO MATCH" in dg.summary() and "nothing to change" in dg.summary()


def test_random_shapes_give_no_finding_and_say_so(model, test):
    bad = _random_shapes(test)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PairingWarning)
        res = update(model, bad)
        dg = diagnose(model, bad, draws=0)
    assert res.findings() == [] and "does not match this model" in res.stop_reason
    assert "pair with no model mode" in res.stop_reason
    assert dg.verdict == "no match" and dg.findings() == [] and "pair with no model mode" in dg.verdict_text


def test_frequencies_30x_through_the_command_line_exit_0_with_the_verdict(tmp_path, capsys, model, test):
    mpath, tpath = _files(tmp_path, model, _with(test, freq=test.freq * 30))
    out = tmp_path / "report.json"
    rc = main(["update", mpath, tpath, "--json", str(out), "--quiet"])
    text = capsys.readouterr().out
    assert rc == 0 and "does not match this model: the test frequencies are 30" in text
    d = json.loads(out.read_text())
    assert d["findings"] == [] and "does not match" in d["stop_reason"]


# ---------------------------------------------------------------- a stage that does not lower the error
@pytest.fixture
def wrong_correction(monkeypatch):
    """cre_joint's correction, its parameters replaced by the upper bound (factor 10):
    a solve that "succeeds" on a wrong answer."""
    real = cre_joint.Formulation.correct

    def wrong(self, pm, test, active, p, r, bounds, **kw):
        c = real(self, pm, test, active, p, r, bounds, **kw)
        return dataclasses.replace(c, p_active=np.asarray(bounds, float)[:, 1] - 1.0)

    monkeypatch.setattr(cre_joint.Formulation, "correct", wrong)


def test_a_correction_that_does_not_lower_the_error_is_reverted(wrong_correction, model, test):
    res = update(model, test, Staged(selection="greedy"))
    assert res.findings() == [] and not np.any(res.p) and res.changed() == []
    last = res.stages[-1]
    assert last.rejected and last.solver is not None and np.array_equal(last.p_after, last.p_before)
    assert "was rejected and reverted" in res.stop_reason and "element 8" in res.stop_reason
    assert res.global_error_final == pytest.approx(res.global_error_initial, rel=1e-9)
    _f_meas, f_init, f_upd = res.frequencies()
    assert np.array_equal(f_init, f_upd)


def test_diagnose_accepts_no_hypothesis_whose_refit_is_rejected(wrong_correction, model, test):
    dg = diagnose(model, test, kinds=("element", "point_mass"), draws=0, held_out=None,
                  strategy=Staged(max_stages=2, selection="greedy", floor_rule="max", noise_floor_draws=4))
    assert dg.findings() == [] and dg.verdict == "model-form error"
    assert "was rejected and reverted" in dg.verdict_text
    assert any("its refit was rejected" in h.text for h in dg.hypotheses)
    assert dg.gain["global_error"][0] == dg.gain["global_error"][1]


def test_an_accepted_set_that_does_not_improve_the_fit_is_dropped():
    gain = {"global_error": [0.5, 0.6], "max_abs_frequency_error_pct": [3.0, 2.0], "min_mac": [0.99, 0.99]}
    assert "eps^q is 0.6, above the model's 0.5" in no_gain(gain, 0.0)
    gain = {"global_error": [0.5, 0.51], "max_abs_frequency_error_pct": [3.0, 2.0], "min_mac": [0.99, 0.99]}
    assert no_gain(gain, 0.0) is None  # within EPS_SLACK: eps^q is not the objective the refit minimizes
    gain = {"global_error": [0.5, 0.2], "max_abs_frequency_error_pct": [3.0, 40.0], "min_mac": [0.99, 0.99]}
    assert "largest frequency error from 3% to 40%" in no_gain(gain, 0.0)
    gain = {"global_error": [3.162, 3.161], "max_abs_frequency_error_pct": [3.0, 2.0], "min_mac": [0.9987, 0.6836]}
    assert "lowest MAC from 0.9987 to 0.6836" in no_gain(gain, 0.0)
    gain = {"global_error": [0.5, 0.01], "max_abs_frequency_error_pct": [3.0, 0.1], "min_mac": [0.99, 0.999]}
    assert no_gain(gain, 0.0) is None


# ---------------------------------------------------------------- inconsistent test data
def test_two_modes_with_one_frequency_are_an_input_error(model, test):
    f = test.freq.copy()
    f[1] = f[0]
    with pytest.raises(InputError, match="modes 1 and 2 have the same frequency"):
        update(model, _with(test, freq=f))


def test_a_mode_given_twice_is_an_input_error(model, test, tmp_path, capsys):
    f, u = test.freq.copy(), test.shapes.copy()
    f[1], u[:, 1] = f[0], u[:, 0]
    with pytest.raises(InputError, match="mode 2 repeats mode 1"):
        diagnose(model, _with(test, freq=f, shapes=u), draws=0)
    mpath, tpath = _files(tmp_path, model, _with(test, freq=f, shapes=u))
    rc = main(["update", mpath, tpath, "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "test.json" in err[0] and "mode 2 repeats mode 1" in err[0]


def test_a_shape_given_to_two_modes_is_an_input_error(model, test):
    u = test.shapes.copy()
    u[:, 3] = 2.0 * u[:, 2]
    with pytest.raises(InputError, match="modes 3 and 4 have the same shape"):
        update(model, _with(test, shapes=u))


def test_shapes_the_sensors_cannot_tell_apart_are_an_input_error(model, test):
    u = test.shapes.copy()
    u[:, 2] = u[:, 1] + 0.25 * np.linalg.norm(u[:, 1]) * test.shapes[:, 2] / np.linalg.norm(test.shapes[:, 2])
    assert 0.9 < mac(u[:, [1]], u[:, [2]])[0, 0] < 0.99
    with pytest.raises(InputError, match="the sensors cannot tell modes 2 and 3 apart"):
        update(model, _with(test, shapes=u))
    # a nearly repeated pair (1 % apart) may look alike at the sensors: valid data
    f = test.freq.copy()
    f[2] = 1.01 * f[1]
    check_modes(_with(test, freq=np.sort(f), shapes=u))


def test_shapes_dependent_at_the_sensors_but_pairwise_distinct_only_warn(test):
    u = test.shapes / np.linalg.norm(test.shapes, axis=0)
    u[:, 4] = u[:, 0] + u[:, 1] + u[:, 2]
    off = mac(u, u) - np.eye(5)
    assert off.max() < 0.9
    with pytest.warns(PairingWarning, match="shapes of modes 1, 2, 3, 5 are linearly dependent"):
        check_modes(_with(test, shapes=u))


def test_frequencies_swapped_between_the_shapes_are_an_input_error(model, test):
    f = test.freq.copy()
    f[[0, 1]] = f[[1, 0]]
    with pytest.raises(InputError, match="test modes 1 and 2: frequency .* swapped"):
        update(model, _with(test, freq=f))


def test_close_modes_reordered_within_the_noise_only_warn():
    """The portal's modes 3 and 4 (138 and 146 Hz) within 2 % of each other, in the other order: a warning."""
    frame = portal()
    t = simulate_test(frame, list(PORTAL_SENSORS), 6)
    f = t.freq.copy()
    f[3] = 0.98 * f[2]
    with pytest.warns(PairingWarning, match="test modes 3 and 4"):
        res = update(frame, _with(t, freq=f), Staged(max_stages=1, selection="greedy"))
    assert res.mismatch is None


def test_one_sensor_for_five_modes_is_an_input_error(model, tmp_path, capsys):
    real = model.with_factors({(8, "I"): 2.0})
    one = simulate_test(real, [(15, "uy")], 5)
    with pytest.raises(InputError, match="5 modes but 1 sensor: the shapes cannot tell modes 1-5 apart"):
        update(model, one)
    mpath, tpath = _files(tmp_path, model, one)
    rc = main(["diagnose", mpath, tpath, "--quiet", "--draws", "0"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "5 modes but 1 sensor" in err[0]


def test_distinct_noisy_modes_pass_the_checks():
    """Real noisy data: distinct modes stay far below the thresholds (the paper's 2 % / 10 %)."""
    for frame, sensors, n in ((cantilever(), CANTILEVER_SENSORS, 5), (portal(), PORTAL_SENSORS, 6)):
        for seed in range(5):
            check_modes(simulate_test(frame, list(sensors), n, noise=PAPER_NOISE, seed=seed))


# ---------------------------------------------------------------- failed solves
def test_too_few_iterations_is_a_solver_error_with_the_status_and_a_hint(model, test, tmp_path, capsys):
    with pytest.raises(SolverError, match="try fewer modes or --ipopt max_iter") as err:
        update(model, test, ipopt_options={"max_iter": 0})
    assert err.value.status == "Maximum_Iterations_Exceeded"
    assert "Maximum_Iterations_Exceeded" in str(err.value) and "stage 1" in str(err.value)
    mpath, tpath = _files(tmp_path, model, test)
    rc = main(["update", mpath, tpath, "--ipopt", "max_iter=0", "--quiet"])
    cap = capsys.readouterr()
    lines = cap.err.strip().splitlines()
    assert rc == 3 and len(lines) == 1 and lines[0].startswith("solver error: stage 1")
    assert "Maximum_Iterations_Exceeded" in lines[0] and "Findings" not in cap.out


@pytest.mark.parametrize("status,hint", [
    ("Invalid_Number_Detected", "non-finite values in the model or data: check the input's magnitudes"),
    ("Restoration_Failed", "check the parameter bounds"),
    ("Infeasible_Problem_Detected", "check the parameter bounds"),
])
def test_a_failed_solve_raises_with_its_hint(monkeypatch, model, test, status, hint):
    real = cre_joint.Formulation.correct

    def failed(self, *a, **kw):
        c = real(self, *a, **kw)
        return dataclasses.replace(c, stats=dataclasses.replace(c.stats, status=status, success=False))

    monkeypatch.setattr(cre_joint.Formulation, "correct", failed)
    with pytest.raises(SolverError, match=hint) as err:
        update(model, test)
    assert err.value.status == status
    with pytest.raises(SolverError, match=status):
        diagnose(model, test, kinds=("element",), draws=0, strategy=Staged(selection="greedy", floor_rule="max", noise_floor_draws=2))


def test_non_finite_parameters_from_the_solver_are_a_solver_error(monkeypatch, model, test):
    real = cre_joint.Formulation.correct

    def nan(self, *a, **kw):
        c = real(self, *a, **kw)
        return dataclasses.replace(c, p_active=np.full_like(c.p_active, np.nan))

    monkeypatch.setattr(cre_joint.Formulation, "correct", nan)
    with pytest.raises(SolverError, match="non-finite parameters"):
        update(model, test)


def test_the_status_table_gives_hints():
    assert Stats("Solve_Succeeded", True, 10, 0.1).hint is None
    assert Stats("Maximum_Iterations_Exceeded", False, 500, 1.0).hint == failure_hint("Maximum_Iterations_Exceeded")
    assert "did not converge" in failure_hint("line search failed")
