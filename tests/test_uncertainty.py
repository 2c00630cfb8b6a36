"""The noise test at a stated level, the per-mode consistency and the Cramer-Rao bound.

The level itself and the coverage of the stds are measured by studies
(studies/calibration.py, studies/coverage.py; studies/results/README.md);
here: the pieces they rest on, and what diagnose reports.
"""
from __future__ import annotations

import json

import numpy as np
import pytest

from cre_nlp import diagnose
from cre_nlp.cli.app import main
from cre_nlp.data.simulate import MODERATE_NOISE, simulate_test
from cre_nlp.data.testdata import TestData
from cre_nlp.decide.noise import critical, draws_for, p_value, sequential_p
from cre_nlp.decide.uncertainty import crb, mode_consistency
from cre_nlp.io.models import save_model
from cre_nlp.io.testfiles import save_test
from cre_nlp.lab.structures import CANTILEVER_SENSORS, EFFECTS, cantilever, simulated


def test_monte_carlo_p_value_and_critical_value():
    draws = np.arange(1.0, 200.0)  # 199 draws: 1 .. 199
    assert p_value(199.5, draws) == pytest.approx(1 / 200)
    assert p_value(100.0, draws) == pytest.approx(101 / 200)
    assert critical(draws, 0.005) == 199.0  # must beat every draw at 0.5 %
    assert critical(draws, 0.05) == 190.0  # floor(0.05 x 200) = 10: the 10th largest
    assert critical(draws[:50], 0.005) == float("inf")  # 50 draws cannot reach 0.5 %
    assert draws_for(0.005) == 199
    # after a sequential stop, a statistic beyond every draw gets the fitted tail instead of 1/(n + 1)
    rng = np.random.default_rng(0)
    chi2 = rng.chisquare(10, 24)
    assert sequential_p(80.0, chi2, complete=False) < 1e-6
    assert sequential_p(5.0, chi2, complete=False) == p_value(5.0, chi2)


def test_a_level_the_draws_cannot_reach_is_refused():
    from cre_nlp.errors import InputError
    from cre_nlp.pipeline.settings import Staged

    with pytest.raises(InputError, match="needs noise_floor_draws >= 199"):
        Staged(floor_rule="level", level=0.01, noise_floor_draws=12)
    assert Staged(floor_rule="level", level=0.05, noise_floor_draws=39).level == 0.05


def _exact_test(real, std=(0.005, 0.03)):
    t = simulate_test(real, list(CANTILEVER_SENSORS), 5)
    return TestData(t.sensors, t.freq, t.shapes, freq_std=std[0] * t.freq, shape_std=std[1] * np.abs(t.shapes).max(axis=0)
                    * np.ones_like(t.shapes), source="exact")


def test_mode_consistency_measures_the_residuals_in_stated_std():
    model = cantilever()
    t = _exact_test(model)
    pm = model.parametric()
    rows, _ = mode_consistency(pm, t, np.zeros(pm.n_params), (t.freq_std, t.shape_std))
    assert all(abs(r["freq_z"]) < 1e-6 and r["shape_chi2"] < 1e-10 and r["dof"] == 6 for r in rows)
    # mode 2 off by 3 frequency std, mode 4's shape off by 4 std at one sensor
    f, s = t.freq.copy(), t.shapes.copy()
    f[1] += 3 * t.freq_std[1]
    s[2, 3] += 4 * t.shape_std[2, 3]
    rows, _ = mode_consistency(pm, TestData(t.sensors, f, s, t.freq_std, t.shape_std), np.zeros(pm.n_params),
                               (t.freq_std, t.shape_std))
    assert rows[1]["freq_z"] == pytest.approx(-3.0, rel=1e-6)
    # the scale profiled out takes a share of the offset: what is left is 16 (1 - w), w the sensor's weight
    w = t.shapes[2, 3] ** 2 / np.sum(t.shapes[:, 3] ** 2)
    assert rows[3]["shape_chi2"] == pytest.approx(16 * (1 - w), rel=1e-3)
    assert all(r["shape_chi2"] < 1e-10 for k, r in enumerate(rows) if k != 3)


def test_cramer_rao_bound_equals_the_fisher_information_of_the_modal_data():
    """I_8 alone free, exact modes of the cantilever with I_8 x 2, std 0.5 % / 3 % of each mode's
    largest component: the bound against the Fisher information written out here (frequency
    derivatives by finite differences, shape derivatives projected off the unknown scale)."""
    real = cantilever().with_factors({(8, "I"): 2.0})
    t = _exact_test(real)
    pm = cantilever().parametric([(8, "I")])
    got = crb(pm, t, np.array([1.0]), lambda q: q, [0], (t.freq_std, t.shape_std), {0: 1.0})[0]
    idx = pm.sensor_index(t.sensors)
    h = 1e-4
    up, dn = pm.modes(5, p=np.array([1.0 + h])), pm.modes(5, p=np.array([1.0 - h]))
    mid = pm.modes(5, p=np.array([1.0]))
    info = np.sum(((up.freq - dn.freq) / (2 * h) / t.freq_std) ** 2)
    for i in range(5):
        m = mid.phi[idx, i]
        u, w = up.phi[idx, i], dn.phi[idx, i]
        dm = (u * np.sign(u @ m) - w * np.sign(w @ m)) / (2 * h)
        a = (m @ t.shapes[:, i]) / (m @ m)  # one std per mode: plain least squares
        d = a * dm / t.shape_std[:, i]
        v = m / t.shape_std[:, i]
        d = d - v * (v @ d) / (v @ v)
        info += d @ d
    assert got == pytest.approx(1 / np.sqrt(info), rel=1e-3)


def test_diagnose_reports_its_level_p_values_and_uncertainties(tmp_path, capsys):
    effect = next(e for e in EFFECTS if e.structure == "cantilever" and e.name == "missing mass")
    model, test = simulated(effect, noise=MODERATE_NOISE, seed=0, noise_model="channel")
    dg = diagnose(model, test)
    d = dg.to_dict()
    assert d["level"] == 0.01 and d["model_p_value"] <= 0.005
    (h,) = d["findings"]
    assert h["kind"] == "point_mass" and h["node"] == 11 and h["value"] == pytest.approx(0.10, abs=3 * h["crb"])
    assert h["p_value"] <= 0.005 and h["test_statistic"] > 0
    assert h["std_fisher"] == pytest.approx(h["crb"], rel=1e-9)  # the refined estimate: its Laplace std
    rows = d["mode_consistency"]
    assert [r["mode"] for r in rows] == [1, 2, 3, 4, 5] and all(r["dof"] == 6 for r in rows)
    assert 0.5 < d["noise_scale"] < 1.5  # the corrected model is within the stated noise
    json.dumps(d)
    # the command line's options, and their bad values
    save_model(tmp_path / "m.json", model)
    save_test(tmp_path / "t.json", test)
    for bad, what in ((["--level", "0.7"], "--level"), (["--noise-scale", "-2"], "--noise-scale")):
        assert main(["diagnose", str(tmp_path / "m.json"), str(tmp_path / "t.json"), "--quiet", *bad]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and what in err[0]


def test_update_names_the_modes_its_stop_leaves_beyond_the_stated_std(tmp_path, capsys):
    """Two effects (I_4 x 0.5 and 0.1 kg at node 15), noise-free data with a stated std, the
    update allowed one stage: the corrected model leaves what the second effect does beyond the
    std, and the report says which mode and why (the stop); allowed more stages, every mode
    ends within its std."""
    from cre_nlp import Staged, update

    effect = next(e for e in EFFECTS if e.structure == "cantilever" and e.name == "two effects")
    model, t = simulated(effect)
    test = TestData(t.sensors, t.freq, t.shapes, freq_std=0.005 * t.freq,
                    shape_std=0.03 * np.abs(t.shapes).max(axis=0) * np.ones_like(t.shapes), source="two")
    from cre_nlp.hypotheses.frame import extend

    ext, cands = extend(model, kinds=("element", "point_mass"))
    pm = ext.parametric(cands)
    kw = {"floor_rule": "level", "noise_floor_draws": 199, "max_per_stage": 1}
    one = update(pm, test, Staged(max_stages=1, **kw))
    assert len(one.mode_consistency) == 5 and any(r["beyond"] for r in one.mode_consistency)
    text = one.summary()
    assert "Beyond the stated std at the stop: mode" in text and "reached max_stages" in text
    full = update(pm, test, Staged(max_stages=4, **kw))
    assert not any(r["beyond"] for r in full.mode_consistency), full.mode_consistency
    assert "Every mode is within its stated std at the stop." in full.summary()
    d = full.to_dict()
    assert [r["mode"] for r in d["mode_consistency"]] == [1, 2, 3, 4, 5] and d["noise_scale"] < 0.1
    assert {(f["kind"], f.get("element", f.get("node"))) for f in full.findings()} == {("element", 4),
                                                                                       ("point_mass", 15)}
    # the command line: --level chooses this rule; bad values are one-line errors
    save_model(tmp_path / "m.json", model)
    save_test(tmp_path / "t.json", test)
    for bad in (["--level", "1.5"], ["--min-gain", "-0.1"]):
        assert main(["update", str(tmp_path / "m.json"), str(tmp_path / "t.json"), "--quiet", *bad]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and bad[0] in err[0]


def test_residual_jacobian_is_the_derivative_and_refine_reaches_the_minimum():
    """The exact Jacobian of the whitened residual (Rayleigh quotient and Nelson's method,
    the shape scale profiled) against central differences, with a stiffness and a mass
    parameter free; and the maximum-likelihood fit ends where the chi2's gradient vanishes
    (projected on the bounds) with the hidden factor close to its value."""
    from cre_nlp.decide import likelihood as lr

    beam = cantilever()
    pm = beam.parametric()
    test = simulate_test(beam.with_factors({(8, "I"): 2.0}), CANTILEVER_SENSORS, 5, noise=MODERATE_NOISE, seed=4)
    wts = lr.weights(test)
    act = [pm.param_index((8, "I")), pm.param_index((3, "A")), pm.param_index((12, "I"))]
    q = np.zeros(pm.n_params)
    q[act] = [0.6, -0.1, 0.05]
    r, J = lr.residual_jacobian(pm, q, test, wts, act)
    assert np.array_equal(r, lr.residual(pm, q, test, wts))
    for c, j in enumerate(act):
        h = 1e-5
        qp, qm = q.copy(), q.copy()
        qp[j] += h
        qm[j] -= h
        fd = (lr.residual(pm, qp, test, wts) - lr.residual(pm, qm, test, wts)) / (2 * h)
        # central differences of an eigen-solution to 1e-12: error O(h^2) + 1e-12 / h
        assert np.max(np.abs(J[:, c] - fd)) <= 1e-5 * np.max(np.abs(fd)), j
    i8 = pm.param_index((8, "I"))
    p, c0, c1 = lr.refine(pm, test, np.zeros(pm.n_params), (i8,), {}, wts, (0.05, 10.0))
    assert c1 < c0
    r1, J1 = lr.residual_jacobian(pm, p, test, wts, [i8])
    assert float(r1 @ r1) == pytest.approx(c1, rel=1e-12)
    assert abs(float(J1[:, 0] @ r1)) <= 1e-6 * np.linalg.norm(J1[:, 0]) * np.linalg.norm(r1)  # stationary
    # within 3 Cramer-Rao stds of these data (about 0.14 for I_8 alone at 0.5 % / 3 %)
    assert 1 + p[i8] == pytest.approx(2.0, abs=0.45)
