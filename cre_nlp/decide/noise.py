"""The Monte Carlo test's arithmetic: p-values, critical values, thresholds of the draws.

``upper`` is the threshold of the share rules ("max", "z99") taken from the
null draws; ``critical`` and ``p_value`` the exact Monte Carlo test at a
stated level (rule "level"): with n draws exchangeable with the data under the
null (the model exact, the noise as stated), p = (1 + #{draws >= statistic}) /
(1 + n) is a valid p-value, and "reject when p <= level" has a false-alarm rate
of at most ``level`` whatever the statistic's distribution (Barnard 1963;
Besag & Clifford 1991, whose sequential form stops drawing once the answer
cannot change: ``decisive``, ``sequential_threshold``, ``sequential_p``).
The draws themselves are ``data.draws`` (run by ``decide.draws``); the rules that read them,
``decide.rules``.
"""
from __future__ import annotations

import math

import numpy as np
from scipy import special

#: one-sided normal quantile of the noise-floor thresholds (99 %)
FLOOR_QUANTILE_Z = 2.33

#: a share threshold above this is out of reach for a real finding (``NoiseFloor.need``)
REACH = 0.9

#: the default level of the noise test of rule "level" (``diagnose``): the chance that an
#: exact model with its noise as stated is not judged adequate
LEVEL = 0.01


def p_value(statistic, draws):
    """The Monte Carlo p-value of ``statistic`` against the null ``draws``:
    (1 + #{draws >= statistic}) / (1 + n); 1 with no draws."""
    d = np.asarray(draws, float)
    return float((1 + np.count_nonzero(d >= statistic)) / (1 + d.size))


def critical(draws, alpha):
    """The value a statistic must exceed for ``p_value`` <= ``alpha``: the k-th largest draw,
    k = floor(alpha (n + 1)); +inf when the draws are too few for that level (k = 0)."""
    d = np.sort(np.asarray(draws, float))[::-1]
    k = int(np.floor(alpha * (d.size + 1) + 1e-9))
    return float(d[k - 1]) if k >= 1 else float("inf")


def draws_for(alpha):
    """The fewest draws with which a Monte Carlo test can reject at ``alpha``."""
    return int(np.ceil(1.0 / alpha - 1.0 - 1e-9))


#: the fewest draws before a decisive rejection may stop the sequential test early
EARLY_DRAWS = 24
#: with fewer draws (at least this many), a rejection is decisive only far beyond them: the
#: normal fit's prediction interval for one more draw (Student t with the fit's n - 1 degrees
#: of freedom) is used instead of the normal tail -- a model many times beyond its noise
#: (a real structure's first model) is then judged in the first batch of draws
FIRST_DRAWS = 8
#: a rejection is decisive when the statistic is beyond every draw and beyond the normal
#: fit of the draws' cube roots at a p-value EARLY_FACTOR times smaller than the test's level
EARLY_FACTOR = 0.01


def tail_z(statistic, draws):
    """How many std of the cube roots of the draws ``statistic``'s cube root lies above their
    mean: the Wilson-Hilferty transform, which makes chi-square-like statistics (the model's
    chi2, a likelihood ratio) nearly normal (for chi-square(1), z = 3.9 is p = 4e-5 where the
    normal tail gives 5e-5)."""
    d = np.cbrt(np.asarray(draws, float))
    if d.size < 3:
        return float("-inf")
    sd = d.std(ddof=1)
    return float((np.cbrt(statistic) - d.mean()) / sd) if sd > 0 else float("inf")


def decisive(statistic, draws, alpha):
    """Whether ``statistic`` rejects at ``alpha`` beyond doubt after the draws so far: above all
    of them and, in the normal fit of their cube roots (``tail_z``), at a p-value below
    EARLY_FACTOR x ``alpha`` -- the normal tail from EARLY_DRAWS draws on, the t prediction
    interval from FIRST_DRAWS (8 draws: 8.4 std of the cube roots at level 1 %)."""
    d = np.asarray(draws, float)
    if d.size < FIRST_DRAWS or not statistic > d.max():
        return False
    q = EARLY_FACTOR * alpha
    z = tail_z(statistic, d)
    if d.size >= EARLY_DRAWS and z > -special.ndtri(q):
        return True
    return bool(z > -special.stdtrit(d.size - 1, q) * math.sqrt(1.0 + 1.0 / d.size))


def sequential_threshold(draws, alpha, complete):
    """The value a statistic must exceed at ``alpha``: ``critical`` with every planned draw
    (``complete``); after a sequential stop, the quantile of the cube-root normal fit
    (``tail_z``), never below the largest draw."""
    if complete:
        return critical(draws, alpha)
    d = np.asarray(draws, float)
    if d.size < 3:
        return float(d.max()) if d.size else float("inf")
    c = np.cbrt(d)
    q = float((c.mean() + -special.ndtri(alpha) * c.std(ddof=1)) ** 3)
    return max(float(d.max()), q)


def sequential_p(statistic, draws, complete):
    """``p_value``; after a sequential stop, for a statistic beyond every draw, the tail
    probability of the cube-root normal fit instead (the draws cannot resolve it)."""
    d = np.asarray(draws, float)
    if complete or d.size == 0 or not statistic > d.max():
        return p_value(statistic, d)
    return float(min(p_value(statistic, d), special.ndtr(-tail_z(statistic, d))))


def upper(draws, rule="z99"):
    """The threshold of the draws: their maximum ("max"), or ("z99") mean +
    2.33 std (the 99 % one-sided normal quantile), never below the maximum.

    The maximum of a dozen draws alone is a noisy estimate of a high quantile:
    on null tests of the portal frame it was exceeded too often
    (studies/results/README.md)."""
    d = np.asarray(draws, float)
    if d.size == 0:
        return float("nan")
    if rule == "max" or d.size < 2:
        return float(d.max())
    return float(max(d.max(), d.mean() + FLOOR_QUANTILE_Z * d.std(ddof=1)))
