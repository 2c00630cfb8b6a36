"""The pick among near twins (``select.greedy.choose``): the maximum-likelihood fits choose
among the best-ranked candidates that pass the noise test, and those within the margin of the
test's level are reported as alternatives."""
import math
from dataclasses import replace

import pytest

from cre_nlp.decide.likelihood import alternative_margin
from cre_nlp.select.greedy import CHOICE, choose
from cre_nlp.select.scoring import Selection


def _cands(n, removal=0.8):
    return [Selection(index=k, key=(k, "I"), removal=removal - 0.001 * k, factor_alone=0.5, zone_rank=1,
                      zone_share=0.1, reason="") for k in range(n)]


def test_margin_is_the_squared_normal_quantile():
    assert alternative_margin(0.01) == pytest.approx(2.3263478740408408 ** 2)
    assert alternative_margin(0.05) == pytest.approx(1.6448536269514722 ** 2)


def test_margin_bounds_the_chance_of_leaving_the_truth_out():
    """Linearized: the truth's chi2 exceeds a candidate's at distance s (in std) by
    -s^2 + 2 s Z; over s, the chance it exceeds the margin is at most the level."""
    from scipy.stats import norm

    c = alternative_margin(0.01)
    worst = max(norm.sf((c + s * s) / (2 * s)) for s in [0.1 * k for k in range(1, 200)])
    assert worst == pytest.approx(0.01, rel=1e-3)


def _fit(chi2):
    def fit(s, p, active, refs):
        return chi2[s.index], 1.0 + 0.1 * s.index

    fit.margin = alternative_margin(0.01)
    fit.consistent = float("inf")
    return fit


def test_the_least_chi2_among_those_that_pass_is_taken():
    more = _cands(CHOICE + 2)
    beyond = CHOICE + 1  # passes, but is beyond the CHOICE best-ranked: never tried
    passing = {0, 2, 3, 5, beyond}
    gate = lambda s, p, a, r: (100.0 if s.index in passing else 1.0, s.index in passing)
    chi2 = {0: 220.0, 1: 10.0, 2: 107.0, 3: 111.0, 4: 0.0, 5: 300.0} | {k: 0.0 for k in range(6, CHOICE + 2)}
    s = choose(more, 0, 0.5, gate, _fit(chi2), None, (), {})
    assert CHOICE == 12
    assert s.index == 2 and s.chi2 == 107.0 and s.chosen == "fit"
    assert s.alternatives == ((3, pytest.approx(1.3), pytest.approx(4.0)),)
    assert more[1].chi2 != more[1].chi2  # failing the test: not fitted (nan)
    assert more[0].chi2 == 220.0 and math.isnan(more[beyond].test_statistic)


def test_candidates_below_the_need_are_not_chosen():
    more = _cands(4)
    more[2] = replace(more[2], removal=0.1)
    more[3] = replace(more[3], removal=0.05)
    gate = lambda s, p, a, r: (100.0, True)
    s = choose(more, 0, 0.5, gate, _fit({0: 50.0, 1: 49.0, 2: 1.0, 3: 1.0}), None, (), {})
    assert s.index == 1 and [a[0] for a in s.alternatives] == [0]


def test_a_lone_passing_candidate_is_not_refitted():
    more = _cands(3)
    gate = lambda s, p, a, r: (100.0 if s.index == 1 else 0.0, s.index == 1)

    def fit(s, p, active, refs):
        raise AssertionError("no fit needed")

    fit.margin = 5.0
    s = choose(more, 1, 0.5, gate, fit, None, (), {})
    assert s.index == 1 and s.alternatives == () and s.chosen == "rank"


def test_no_fit_consistent_with_the_data_keeps_the_cre_pick():
    """Two effects: each single fit leaves a chi2 far above the model test's threshold, and the
    least of them is a compromise; the best-ranked that passes stays the pick, with no
    alternatives."""
    more = _cands(4)
    gate = lambda s, p, a, r: (100.0, True)
    fit = _fit({0: 18820.0, 1: 18452.0, 2: 19822.0, 3: 18090.0})
    fit.consistent = 170.0
    s = choose(more, 0, 0.5, gate, fit, None, (), {})
    assert s.index == 0 and s.alternatives == () and s.chosen == "rank: no consistent fit"
    fit.consistent = 20000.0  # were they consistent, the least chi2 would be taken
    assert choose(_cands(4), 0, 0.5, gate, fit, None, (), {}).index == 3
