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

Once the update has stopped, ``LikelihoodGate.backward`` asks of every
parameter of the final fit whether that fit needs it (the forward steps
took each one in a context of fewer parameters, and a later one may have
taken over its part): at the noise test's level (``Staged.level``, 1 % by
default),

* (b) its deviation from the model's value must exceed ``z`` times its
  Laplace std at the fit (the inverse Gauss-Newton Hessian of the chi2: the
  Cramer-Rao bound at the estimate), ``z`` the normal (1 - level / 2)
  quantile (2.58 at 1 %);
* (a) the maximum-likelihood refit without it must raise the chi2 by more
  than the larger of the chi-square(1) quantile at level / k (Bonferroni
  over the k parameters of the final fit) and the noise test's Monte Carlo
  threshold of a candidate's likelihood ratio (``NoiseFloor.lr_threshold``,
  when the noise test drew one): removing it must cost more than a
  candidate is allowed to explain of noise alone.

The least needed parameter (the smallest ratio of deviation to std) that
fails either is set back to its model value, the rest refitted, and the
test repeated until every parameter left passes both (``Backward``).
"""
from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from scipy.special import chdtri, ndtri

from cre_nlp.data.draws import with_relative_std
from cre_nlp.data.testdata import TestData
from cre_nlp.decide.likelihood import (
    TOP,
    alternative_margin,
    candidate_lr,
    refine,
    residual,
    residual_at,
    residual_jacobian,
    weights,
    with_candidate,
)
from cre_nlp.decide.rules import NoiseFloor
from cre_nlp.localize.working import working


@dataclass(frozen=True)
class Dropped:
    """A parameter the final fit does not need (``LikelihoodGate.backward``): its index, its
    p at the fit it was tested in, the chi2 its refit without it added (``chi2_up``), its
    deviation over its std (``ratio``) and which condition it ``failed``, "chi2" (a) or "std" (b)."""

    index: int
    p: float
    chi2_up: float
    ratio: float
    std: float
    failed: str


@dataclass(frozen=True)
class Backward:
    """The backward test's outcome: the parameters ``p`` of the final maximum-likelihood fit
    of the parameters kept (``active``, spring nominals ``refs``), its ``chi2``, the
    ``Dropped`` ones in the order dropped, per kept parameter (chi2 its removal adds, its
    deviation over its std), and the rule's ``threshold`` (chi2) and ``z``."""

    p: np.ndarray
    active: tuple
    refs: dict
    chi2: float
    dropped: tuple
    kept: dict = field(default_factory=dict)
    threshold: float = float("nan")
    z: float = float("nan")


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

    @classmethod
    def of(cls, res):
        """The gate of an update's result ``res`` (``UpdateResult``) under its stated std, or
        the assumed one (``Staged.assumed_noise``) of a test that states none, as the update
        made it; None without a std or for a test that does not belong to the model.  Its
        ``floor`` is the update's noise floor (None without one)."""
        if res.mismatch is not None:
            return None
        test = res.test
        assumed = res.settings.assumed_noise
        if test.freq_std is None and test.shape_std is None and assumed and any(assumed):
            test = with_relative_std(test, *assumed)
        wts = weights(test)
        if wts is None:
            return None
        return cls(res.model, res.noise_floor, test, wts, res.settings.bounds)

    def backward_threshold(self, level: float, k: int) -> float:
        """The chi2 a parameter's removal must add for the final fit to need it: the larger of
        the chi-square(1) quantile at ``level`` / ``k`` and the noise test's Monte Carlo
        threshold of a candidate's likelihood ratio (if it drew one)."""
        thr = float(chdtri(1, level / max(k, 1)))
        floor = self.floor
        if floor is not None and floor.test.tests_data and floor.lr_draws:
            mc = float(floor.lr_threshold)
            if math.isfinite(mc):
                thr = max(thr, mc)
        return thr

    def laplace_std(self, p: np.ndarray, active, refs: dict) -> dict:
        """{parameter: std of its p} at ``p``: the inverse Gauss-Newton Hessian of the chi2 in
        the free parameters ``active`` (exact mode derivatives; central differences where
        they fail), inf for a parameter the data cannot fix."""
        w = working(self.pm, active, refs)
        act = w.indices(active)
        q = w.p(p)
        _, J = residual_jacobian(w.model, q, self.test, self.wts, act)
        if J is None:
            J = np.empty((0, len(act)))
            cols = []
            for k in act:
                h = 1e-6 * max(1.0, abs(1.0 + q[k]))
                qp, qm = q.copy(), q.copy()
                qp[k] += h
                qm[k] -= h
                cols.append((residual(w.model, qp, self.test, self.wts)
                             - residual(w.model, qm, self.test, self.wts)) / (2 * h))
            J = np.array(cols).T
        if not np.all(np.isfinite(J)):
            return {int(j): float("inf") for j in active}
        try:
            cov = np.linalg.inv(J.T @ J)
        except np.linalg.LinAlgError:
            return {int(j): float("inf") for j in active}
        d = np.diag(cov)
        return {int(j): (float(np.sqrt(d[k]) * w.ref[kw]) if d[k] >= 0 else float("inf"))
                for k, (j, kw) in enumerate(zip(active, act))}

    def backward(self, p: np.ndarray, active, refs: dict, level: float) -> Backward:
        """The backward test of the module's text over the free parameters ``active`` (spring
        nominals ``refs``) from ``p``, their maximum-likelihood fit (``ml_fit``): every
        parameter left passes (a) and (b) at ``level``; those dropped are at their model
        values and the others refitted without them."""
        active = tuple(int(j) for j in active)
        refs = {int(j): float(f) for j, f in refs.items() if int(j) in active}

        def refit(q, on, rf):
            fit = self.ml_fit(q, on, rf)
            return fit[0], fit[2]

        thr = self.backward_threshold(level, len(active))
        z = float(ndtri(1.0 - level / 2.0))
        p = np.array(p, float)
        r0 = residual_at(self.pm, self.test, p, active, refs, self.wts)
        c = float(r0 @ r0)
        dropped, kept = [], {}
        while active:
            sd = self.laplace_std(p, active, refs)
            ratio = {j: (abs(p[j]) / sd[j] if sd[j] > 0 else float("inf")) for j in active}
            order = sorted(active, key=lambda j: (ratio[j], j))
            kept, out = {}, None
            for j in order:
                on = tuple(i for i in active if i != j)
                rf = {i: f for i, f in refs.items() if i != j}
                q = p.copy()
                q[j] = 0.0
                q, c_without = refit(q, on, rf)
                up = float(c_without - c)
                if ratio[j] <= z or not up > thr:
                    out = (Dropped(j, float(p[j]), up, float(ratio[j]), float(sd[j]),
                                   "std" if ratio[j] <= z else "chi2"), q, on, rf, float(c_without))
                    break
                kept[j] = (up, float(ratio[j]))
            if out is None:
                break
            d, p, active, refs, c = out
            dropped.append(d)
            kept = {}
        return Backward(p=p, active=active, refs=refs, chi2=c, dropped=tuple(dropped), kept=kept, threshold=thr, z=z)
