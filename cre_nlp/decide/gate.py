"""The likelihood-ratio test of a stage's candidates, under a noise test with a stated level.

Once the noise test of rule "level" (``rules.LevelRule``) has drawn its null
distribution, a candidate is a finding only if its likelihood ratio under
the stated noise exceeds the draws' threshold (``NoiseFloor.lr_threshold``):

* at the first stage, the ratio along the candidate's direction
  (``likelihood.candidate_lr``; the statistic of the draws);
* at later ones, the nested ratio of maximum-likelihood fits
  (``likelihood.refine``): both sides at their maximum-likelihood values from
  the CRE's -- the CRE estimate of the parameters so far may be biased beyond
  the noise, and a candidate that only takes that bias up is no finding.

``LikelihoodGate`` holds the draws, the test with its std and one
maximum-likelihood fit per set of free parameters; the selection receives
its ``gate`` and ``fit`` functions (the pipeline passes them on).
"""
from __future__ import annotations

from collections.abc import Callable

import numpy as np

from cre_nlp.data.testdata import TestData
from cre_nlp.decide.likelihood import (
    TOP,
    alternative_margin,
    candidate_lr,
    refine,
    residual_at,
    with_candidate,
)
from cre_nlp.decide.rules import NoiseFloor


class LikelihoodGate:
    """The likelihood-ratio test of candidates for the model ``pm`` and the test ``test``
    (with its std; ``wts``: ``likelihood.weights``), against the draws of ``floor``;
    ``bounds``: the factor bounds of the fits."""

    def __init__(self, pm, floor: NoiseFloor, test: TestData, wts, bounds: tuple):
        self.pm, self.floor, self.test, self.wts, self.bounds = pm, floor, test, wts, bounds
        self._fits = {}  # the maximum-likelihood fit of each set of free parameters

    def gate(self) -> Callable:
        """The test of a candidate, as (candidate, p, active, refs) -> (its likelihood ratio,
        whether it passes); its ``top`` is how many best-ranked candidates a stage tests
        (``likelihood.TOP``, the multiplicity the draws' statistic accounts for)."""
        threshold = self.floor.lr_threshold

        def gate(s, p, active, refs):
            if not active:  # the first stage: the ratio along the candidate's direction, as in the draws
                lr = candidate_lr(self.pm, self.test, p, active, refs, s, self.wts)
                return lr, bool(lr > threshold)
            p_b, _, c_b = self.ml_fit(p, active, refs)
            q, on, refs2 = with_candidate(self.pm, p_b, active, refs, s)
            lr = c_b - self.ml_fit(q, on, refs2)[2]
            return lr, bool(lr > threshold)

        gate.top = TOP
        return gate

    def fit(self) -> Callable:
        """The maximum-likelihood fit with a candidate freed, as (candidate, p, active, refs) ->
        (chi2, the candidate's value), the parameters so far at their own fit (``ml_fit``); its
        ``margin`` is ``likelihood.alternative_margin`` at the test's level, and ``consistent``
        the chi2 below which a fitted model is consistent with the data (the noise test's own
        threshold for the model's chi2)."""

        def fit(s, p, active, refs):
            base = self.ml_fit(p, active, refs)[0] if active else np.asarray(p, float)
            q, on, refs2 = with_candidate(self.pm, base, active, refs, s)
            p_fit, _, c = self.ml_fit(q, on, refs2)
            return c, self.pm.parameters[s.index].value(p_fit[s.index])

        fit.margin = alternative_margin(self.floor.level)
        fit.consistent = self.floor.chi2_threshold
        return fit

    def ml_fit(self, p: np.ndarray, active, refs: dict) -> tuple:
        """(p, chi2 at p, chi2 at the fit): the maximum-likelihood fit of the free parameters
        ``active`` under the stated noise (``likelihood.refine`` from p), made once per set of
        free parameters: the set a stage's nested ratio fits with its candidate is the next
        stage's base, and the last one is the final refinement."""
        key = (tuple(sorted(int(j) for j in active)), tuple(sorted(refs.items())))
        fit = self._fits.get(key)
        if fit is None:
            fit = self._fits[key] = refine(self.pm, self.test, p, active, refs, self.wts, self.bounds)
            return fit
        r = residual_at(self.pm, self.test, p, active, refs, self.wts)
        return fit[0], float(r @ r), fit[2]

    def no_finding(self, scores: list) -> str:
        """Why the stage finds nothing when none of the best-ranked ``scores`` passes (a sentence)."""
        floor = self.floor
        tried = [s for s in scores if np.isfinite(s.test_statistic)]
        best = max(tried, key=lambda s: s.test_statistic) if tried else scores[0]
        return (f"nothing more can be explained: the best-ranked candidates' likelihood ratio is at most "
                f"{best.test_statistic:.3g} ({self.pm.parameters[best.index].text}), p = "
                f"{floor.p_lr(best.test_statistic):.3g} against noise alone, above the test's {floor.alpha:g}")
