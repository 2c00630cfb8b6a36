"""How many candidates the noise test's likelihood ratio covers, on the data and on the draws.

The portal frame with a point mass of 6 kg hidden at node 10 (0.5 % / 3 % channel noise,
the std stated, seed 3): the CRE ranks the hypotheses; the statistic of the test is the
largest likelihood ratio of the ``likelihood.TOP`` best-ranked, on the data as on every
noise draw, and under rule "level" no share of the CRE is asked of a candidate on top."""
from types import SimpleNamespace

import numpy as np
import pytest

from cre_nlp.data.simulate import simulate_test
from cre_nlp.decide.gate import LikelihoodGate
from cre_nlp.decide.likelihood import TOP, candidate_lr, residual_at, statistics, weights
from cre_nlp.decide.rules import LevelRule, noise_test
from cre_nlp.hypotheses import extension
from cre_nlp.lab import STRUCTURES, Effect
from cre_nlp.pipeline.settings import Staged
from cre_nlp.pipeline.stage import Localizer
from cre_nlp.select.greedy import CHOICE
from formulations import resolve


@pytest.fixture(scope="module")
def portal():
    build, sensors, n_modes = STRUCTURES["portal"]
    model = build()
    real = Effect("mass", "portal", masses=((10, 6.0),)).real(model)
    test = simulate_test(real, sensors=[tuple(s) for s in sensors], n_modes=n_modes, noise=(0.005, 0.03), seed=3,
                         noise_model="channel")
    pm = extension(model).pm
    loc = Localizer(pm, test, Staged(floor_rule="level"), resolve(None))
    p0 = np.zeros(pm.n_params)
    scores = loc.score(loc.localize(p0, (), {}, 0.5), p0, (), {})
    return pm, test, p0, list(scores)


def test_the_statistic_covers_the_top_candidates_in_the_cre_order(portal):
    """The statistic is the largest ratio among the first TOP of the CRE's order: a candidate
    moved to the 6th place still counts (it did not with the 3 of before), one moved beyond
    TOP does not."""
    pm, test, p0, scores = portal
    wts = weights(test)
    r0 = residual_at(pm, test, p0, (), {}, wts)
    lrs = [candidate_lr(pm, test, p0, (), {}, s, wts, r0) for s in scores[:TOP + 4]]
    best = int(np.argmax(lrs))
    assert lrs[best] > 20.0  # the hidden mass explains far more than noise (chi-square(1)'s 99.5 % is 7.9)
    others = [s for k, s in enumerate(scores[:TOP + 4]) if k != best]
    sixth = others[:5] + [scores[best]] + others[5:]
    chi2, lr = statistics(pm, test, p0, sixth, wts)
    assert lr == pytest.approx(lrs[best], rel=1e-9)
    assert chi2 == pytest.approx(float(r0 @ r0), rel=1e-12)
    beyond = others[:TOP] + [scores[best]]
    _, lr_beyond = statistics(pm, test, p0, beyond, wts)
    assert lr_beyond == pytest.approx(max(lrs[k] for k in range(len(lrs)) if scores[k] in others[:TOP]), rel=1e-9)
    assert lr_beyond < lrs[best]


def test_the_gate_tests_as_many_as_the_draws_and_the_choice(portal):
    """The stage's gate tries the TOP best-ranked (the multiplicity of the draws' statistic), the
    greedy choice looks among as many, and at stage 1 the gate's ratio is the draws' statistic."""
    pm, test, p0, scores = portal
    wts = weights(test)
    floor = SimpleNamespace(lr_threshold=10.0)
    gate = LikelihoodGate(pm, floor, test, wts, (0.05, 10.0)).gate()
    assert gate.top == TOP == CHOICE == 12
    ratios = [gate(s, p0, (), {}) for s in scores[:TOP]]
    r0 = residual_at(pm, test, p0, (), {}, wts)
    for s, (lr, ok) in zip(scores[:TOP], ratios):
        assert lr == pytest.approx(candidate_lr(pm, test, p0, (), {}, s, wts, r0), rel=1e-9)
        assert ok == (lr > 10.0)
    assert any(ok for _, ok in ratios)


def test_rule_level_asks_no_share_of_the_cre():
    """Under rule "level" the likelihood ratio decides: no share of the CRE is asked of a
    candidate (the CRE ranks); rule "max" keeps ``min_gain``."""
    rule = noise_test("level", 0.01)
    assert isinstance(rule, LevelRule)
    assert rule.need(None, 0.1, 0.05) == 0.0
    assert rule.stage_need(None, 0.1, 0.3, 0.05, "share") == 0.0
