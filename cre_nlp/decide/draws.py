"""The noise tests' draws in growing batches: ``sequential_draws`` runs draws (``cre_nlp.data.draws``)
on the cores (``cre_nlp.parallel.map_draws``) until the Monte Carlo tests are decided
(``decide.noise.decisive``); ``noise_draws_text`` says where a test's draws come from.
"""
from __future__ import annotations

import itertools

import numpy as np

from cre_nlp.data.testdata import TestData
from cre_nlp.decide.noise import decisive
from cre_nlp.parallel import map_draws


def sequential_draws(one, draws, n, data, alpha, meanwhile=None):
    """``one`` of the ``draws`` (at most ``n``) in growing batches until each of the two
    Monte Carlo tests at ``alpha`` (the model's chi2, the best candidates' likelihood
    ratio; ``one`` returns (eps, removal, chi2, lr)) is decided for the data's statistics
    ``data`` (chi2, lr, or a function giving them): it cannot reject any more (a test at
    alpha with n draws rejects only if fewer than floor(alpha (n + 1)) draws reach the
    data's statistic), or it rejects beyond doubt (``noise.decisive``)."""
    allowed = int(np.floor(alpha * (n + 1) + 1e-9))
    out, batch = [], 8
    while len(out) < n:
        take = list(itertools.islice(draws, min(batch, n - len(out))))
        if not take:
            break
        out += map_draws(one, take, meanwhile=meanwhile)
        meanwhile, batch = None, 2 * batch
        chi2_data, lr_data = data() if callable(data) else data
        chi2 = [o[2] for o in out]
        lrs = [o[3] for o in out]
        done_model = sum(c >= chi2_data for c in chi2) >= allowed or decisive(chi2_data, chi2, alpha)
        done_lr = sum(x >= lr_data for x in lrs) >= allowed or decisive(lr_data, lrs, alpha)
        if done_model and done_lr:
            break
    return out


def noise_draws_text(test: TestData) -> str:
    """How the noise test draws the test's noise (``null_draws``), in words."""
    if test.segments is not None:
        return f"from the scatter of its {len(test.segments[0])} record parts (correlations kept)"
    return "independent per frequency and shape component"
