"""MCMC posterior of a diagnosis' accepted parameters (``cre_nlp.decide.posterior``, ``diagnose(posterior=N)``).

The case: the paper's cantilever with element 3's I halved, moderate noise (0.5 % on
frequencies, 3 % of each mode's largest component on shapes, stated).  The estimate's
relative std is about 3 %: the modal data are nearly linear in the factor over a few std,
so the posterior is nearly the Gaussian of the Laplace approximation at the
maximum-likelihood estimate (median at it, std = std_fisher).
"""
from __future__ import annotations

import importlib.util
import json
import sys

import numpy as np
import pytest

from cre_nlp import diagnose
from cre_nlp.cli.app import main
from cre_nlp.data.simulate import MODERATE_NOISE
from cre_nlp.decide.posterior import TAU_LENGTHS, sample
from cre_nlp.errors import InputError
from cre_nlp.io.models import save_model
from cre_nlp.io.testfiles import save_test
from cre_nlp.lab.structures import EFFECTS, simulated

needs_emcee = pytest.mark.skipif(importlib.util.find_spec("emcee") is None,
                                 reason="needs emcee: pip install 'cre_nlp[posterior]'")
FIELDS = {"unit", "value", "std_fisher", "mean", "std", "median", "q05", "q95", "tau"}
OVERALL = {"parameters", "n_samples", "walkers", "steps", "burn", "thin", "acceptance", "tau", "n_effective",
           "seconds", "seed", "warning"}
#: samples of the posterior of (a): at least TAU_LENGTHS x 8 walkers, for a reliable tau
N_SAMPLES = 500


@pytest.fixture(scope="module")
def case():
    effect = next(e for e in EFFECTS if e.structure == "cantilever" and e.name == "stiffness down")
    return simulated(effect, noise=MODERATE_NOISE, seed=0, noise_model="channel")


@pytest.fixture(scope="module")
def sampled(case):
    return diagnose(*case, posterior=N_SAMPLES)


@needs_emcee
def test_the_posterior_agrees_with_the_laplace_std_on_a_nearly_linear_case(sampled):
    (h,) = sampled.accepted
    assert h.key == (3, "I")
    ps = sampled.posterior
    (d,) = ps.parameters
    assert ps.n_samples == N_SAMPLES and ps.warning is None and N_SAMPLES >= TAU_LENGTHS * ps.walkers
    # thinned by tau: the samples are nearly independent (n_effective about n_samples)
    assert ps.thin == max(1, round(ps.tau)) and ps.n_effective >= 0.8 * N_SAMPLES
    assert 0.2 < ps.acceptance < 0.9
    sf = h.std_fisher
    # Monte Carlo error of the median of n_eff >= 400 draws: 1.25 sf / sqrt(400) = 0.06 sf; 0.25 sf
    # leaves four of them and a skew of the posterior up to 0.1 sf
    assert abs(d["median"] - h.value) < 0.25 * sf
    # Monte Carlo error of the std: 1 / sqrt(2 n_eff) = 3.5 %; a factor 1.2 leaves five of them
    # and a change of the data's sensitivity to the factor of a few % over the posterior
    assert 1 / 1.2 < d["std"] / sf < 1.2
    assert d["q05"] < h.value < d["q95"]
    # the 90 % interval of a near Gaussian: 2 x 1.645 std wide
    assert (d["q95"] - d["q05"]) / (2 * 1.645 * sf) == pytest.approx(1.0, abs=0.2)
    text = sampled.summary()
    assert "posterior median" in text and "90 % credible interval" in text and "std_fisher" in text


@needs_emcee
def test_the_report_has_the_posterior_only_when_asked(case, sampled):
    d = sampled.to_dict()["posterior"]
    assert set(d) == OVERALL and len(d["parameters"]) == 1
    p = d["parameters"][0]
    assert FIELDS <= set(p) and p["kind"] == "element" and p["element"] == 3 and p["type"] == "I"
    assert p["q05"] <= p["median"] <= p["q95"]
    json.dumps(d, allow_nan=False)
    plain = diagnose(*case)
    assert plain.posterior is None and plain.to_dict()["posterior"] is None
    assert "posterior" not in plain.summary()
    assert plain.accepted[0].value == sampled.accepted[0].value  # sampling changes nothing else
    # a short chain: reproducible with its seed, and said to be too short for a reliable tau
    a, b = sample(sampled, 16, seed=3), sample(sampled, 16, seed=3)
    assert a.n_samples == 16 and np.array_equal(a.samples, b.samples)
    assert "autocorrelation" in a.warning


def test_bad_posterior_values_are_one_line_errors(case, tmp_path, capsys):
    save_model(tmp_path / "m.json", case[0])
    save_test(tmp_path / "t.json", case[1])
    for bad in ("-3", "abc"):
        assert main(["diagnose", str(tmp_path / "m.json"), str(tmp_path / "t.json"), "--quiet",
                     "--posterior", bad]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "--posterior" in err[0] and repr(bad) in err[0]
    for bad in (-3, 2.5, True):
        with pytest.raises(InputError, match="posterior"):
            diagnose(*case, posterior=bad)


def test_without_emcee_the_error_names_the_extra(case, tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "emcee", None)  # import emcee: ImportError
    with pytest.raises(InputError, match=r"pip install 'cre_nlp\[posterior\]'") as exc:
        diagnose(*case, posterior=10)
    assert "\n" not in str(exc.value)
    save_model(tmp_path / "m.json", case[0])
    save_test(tmp_path / "t.json", case[1])
    assert main(["diagnose", str(tmp_path / "m.json"), str(tmp_path / "t.json"), "--quiet", "--posterior", "10"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "cre_nlp[posterior]" in err[0]
