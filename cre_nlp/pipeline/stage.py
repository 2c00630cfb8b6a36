"""The localizer: one entry point per stage -- the error map and the scored candidates.

``Localizer(pm, test, settings, formulation)`` works on the working model of
each stage (``working.py``: spring extensions not in play tied rigid, free
springs rebased).  ``localize`` is the localization stage (eqs. 10-16);
``score`` ranks every candidate by the CRE it removes if freed alone
(``scoring``); ``plan`` is one stage's selection by its ``Selector``: greedy
(``greedy``) or by the sparse joint fit (``sparse``); ``noise_floor`` is what the stated noise
alone produces on the model (``noise``), the threshold a finding must beat.

A formulation that localizes in its own basis (``own_localization``, e.g.
``cre_reduced``) provides that basis, ``basis``: the localization and the
scores are made in it (``localize(..., basis=...)``, ``score_in_basis``).
"""
from __future__ import annotations

import itertools
from dataclasses import dataclass, field

import numpy as np

from cre_nlp.errors import InputError
from cre_nlp.localize.error_map import localize, measurement_norm
from cre_nlp.select import score_candidates, score_in_basis, selector
from cre_nlp.decide.likelihood import (alternative_margin, candidate_lr, refine, residual_at, weights, with_candidate)
from cre_nlp.decide.likelihood import statistics as lr_statistics
from cre_nlp.decide.noise import NoiseFloor, decisive, has_std, map_draws, null_draws, upper
from cre_nlp.localize.working import working

#: the selection methods: "auto" resolves to one of the others (``resolve_selection``)
SELECTIONS = ("auto", "greedy", "sparse")


def resolve_selection(selection, pm, formulation, test):
    """"auto": the sparse joint fit for data that state no std (taken as exact), the greedy
    selection otherwise, and for models with spring extensions (their factors span decades:
    an L1 weight on them means nothing) or formulations that localize in their own basis.

    Measured (studies/selection_auto.py, studies/results/README.md): on exact data the
    sparse fit recovers simultaneous effects that greedy picks mimic for (the truss's
    Table 1, the cantilever's I_2 x 0.7 with A_13 x 1.4); on noisy data with stated std
    it made more false findings than greedy (cantilever, 20 seeds)."""
    if selection not in SELECTIONS:
        raise InputError(f"selection must be one of {', '.join(SELECTIONS)}, got {selection!r}")
    if selection != "auto":
        return selection
    has_springs = any(par.hyp.spans_decades for par in pm.parameters)
    return "greedy" if has_springs or formulation.own_localization or has_std(test) else "sparse"


@dataclass(frozen=True)
class Plan:
    """One stage's selection: what the correction frees and where it starts."""

    L: object  # the stage's Localization (working model)
    scores: tuple  # scored candidates, best first (greedy)
    picked: tuple  # Selection records of the parameters new in this stage
    active: tuple  # parameters free in the stage's correction (user's numbering)
    p_start: np.ndarray  # the correction's start (user's numbering)
    refs: dict = field(default_factory=dict)  # spring nominals of the working model
    near_solution: bool = False  # the start is already a refit (sparse): start IPOPT's barrier small
    stop: str | None = None  # why nothing is corrected, or None


class Localizer:
    """Localization, scoring and selection for one model and one test."""

    def __init__(self, pm, test, settings, formulation):
        self.pm, self.test, self.settings, self.form = pm, test, settings, formulation
        self.gate = None  # rule "level": (NoiseFloor, the test with its std, lr.weights) once drawn
        self._last_scores = None  # (L, key, scores) of the last ``score``
        self._fits = {}  # rule "level": the maximum-likelihood fit of each set of free parameters
        self.selection = resolve_selection(settings.selection, pm, formulation, test)
        self.selector = selector(self.selection)
        if formulation.own_localization and (self.selection != "greedy" or any(p.hyp.is_spring for p in pm.parameters)):
            raise InputError(f"formulation {formulation.name!r} localizes in its own basis: it runs with the greedy "
                             f"selection and without extension hypotheses (masses, springs, hinges); use cre_joint")

    # ------------------------------------------------------------ the pieces
    def working(self, active, refs):
        return working(self.pm, active, refs)

    def localize(self, p, active, refs, r, G=None):
        """The localization of the working model at p (U, V on its DOFs)."""
        w = self.working(active, refs)
        idx = w.model.sensor_index(self.test.sensors, self.test.source)
        basis = self.form.basis if self.form.own_localization else None
        return localize(w.model, self.test, r=r, p=w.p(p), sensor_idx=idx, G=G, weighting=self.settings.weighting,
                        basis=basis)

    def score(self, L, p, active, refs):
        """Every candidate scored by the CRE it removes if freed alone, best first (the last
        scores are kept: rule "level" scores stage 1 before its draws, and the stage again)."""
        key = (np.asarray(p, float).tobytes(), tuple(active), tuple(sorted(refs.items())))
        last = self._last_scores
        if last is not None and last[0] is L and last[1] == key:
            return last[2]
        if self.form.own_localization:
            w = self.working(active, refs)
            scores = score_in_basis(self.form.basis, w.model, self.test, L, w.p(p), w.indices(active), self.settings)
        else:
            scores = score_candidates(self.pm, self.test, L, p, active, refs, self.settings)
        self._last_scores = (L, key, scores)
        return scores

    # ------------------------------------------------------------ one stage
    def plan(self, L, p, active, refs, need, eps_tol, say):
        """The stage's selection at localization L (greedy or sparse), as a ``Plan``."""
        picks = self.selector.pick(self, L, p, active, refs, need=need, eps_tol=eps_tol, gate=self._gate(),
                                   fit=self._fit(), say=say)
        if picks.proceed:
            return Plan(L, picks.scores, picks.picked, picks.support, picks.p_start, picks.refs,
                        near_solution=picks.near_solution)
        if picks.stop is not None:
            return Plan(L, picks.scores, (), tuple(active), np.array(p, float), dict(refs), stop=picks.stop)
        scores, picked = picks.scores, picks.picked
        if not picked and self.gate is not None and scores and scores[0].removal >= need:
            floor = self.gate[0]
            tried = [s for s in scores if np.isfinite(s.test_statistic)]
            best = max(tried, key=lambda s: s.test_statistic) if tried else scores[0]
            stop = (f"nothing more can be explained: the best-ranked candidates' likelihood ratio is at most "
                    f"{best.test_statistic:.3g} ({self.pm.parameters[best.index].text}), p = "
                    f"{floor.p_lr(best.test_statistic):.3g} against noise alone, above the test's {floor.alpha:g}")
            return Plan(L, tuple(scores), (), tuple(active), np.array(p, float), dict(refs), stop=stop)
        if not picked:
            best = scores[0] if scores else None
            floor = self.settings.min_gain < need
            why = f"{100 * need:.1f}%, what the best candidate removes from noise alone" if floor else \
                f"{100 * self.settings.min_gain:.0f}%"
            stop = ("nothing more can be explained: the best candidate "
                    + (f"({self.pm.parameters[best.index].text}) removes {100 * best.removal:.1f}% "
                       f"of the CRE (< {why})" if best else "set is empty"))
            return Plan(L, tuple(scores), (), tuple(active), np.array(p, float), dict(refs), stop=stop)

    def _gate(self):
        """Rule "level": the likelihood-ratio test of a candidate (``lr``), as
        (candidate, p, active, refs) -> its likelihood ratio and whether it passes; else None.
        At the first stage the ratio along the candidate's direction (the statistic of the
        draws); at later ones the nested ratio of maximum-likelihood fits (``lr.refine``)."""
        if self.gate is None:
            return None
        floor, test, wts = self.gate
        threshold = floor.lr_threshold

        def gate(s, p, active, refs):
            if not active:  # the first stage: the ratio along the candidate's direction, as in the draws
                lr = candidate_lr(self.pm, test, p, active, refs, s, wts)
                return lr, bool(lr > threshold)
            # later: the nested likelihood ratio, both sides at their maximum-likelihood values from
            # the CRE's -- the CRE estimate of the parameters so far may be biased beyond the noise,
            # and a candidate that only takes that bias up is no finding
            p_b, _, c_b = self.ml_fit(p, active, refs)
            q, on, refs2 = with_candidate(self.pm, p_b, active, refs, s)
            lr = c_b - self.ml_fit(q, on, refs2)[2]
            return lr, bool(lr > threshold)

        return gate

    def _fit(self):
        """Rule "level": the maximum-likelihood fit with a candidate freed, as (candidate, p,
        active, refs) -> (chi2, the candidate's value), the parameters so far at their own
        fit (``ml_fit``); its ``margin`` is ``lr.alternative_margin`` at the test's level, and
        ``consistent`` the chi2 below which a fitted model is consistent with the data (the
        noise test's own threshold for the model's chi2).  Else None."""
        if self.gate is None:
            return None

        def fit(s, p, active, refs):
            base = self.ml_fit(p, active, refs)[0] if active else np.asarray(p, float)
            q, on, refs2 = with_candidate(self.pm, base, active, refs, s)
            p_fit, _, c = self.ml_fit(q, on, refs2)
            return c, self.pm.parameters[s.index].value(p_fit[s.index])

        fit.margin = alternative_margin(self.settings.level)
        fit.consistent = self.gate[0].chi2_threshold
        return fit

    def ml_fit(self, p, active, refs):
        """(p, chi2 at p, chi2 at the fit): the maximum-likelihood fit of the free parameters
        ``active`` under the stated noise of rule "level" (``lr.refine`` from p), made once per
        set of free parameters: the set a stage's nested ratio fits with its candidate is the
        next stage's base, and the last one is the final refinement."""
        _, test, wts = self.gate
        key = (tuple(sorted(int(j) for j in active)), tuple(sorted(refs.items())))
        fit = self._fits.get(key)
        if fit is None:
            fit = self._fits[key] = refine(self.pm, test, p, active, refs, wts, self.settings.bounds)
            return fit
        r = residual_at(self.pm, test, p, active, refs, wts)
        return fit[0], float(r @ r), fit[2]

    # ------------------------------------------------------------ the noise floor
    def noise_floor(self, test, p, r, G=None, weighting=None, meanwhile=None, data=None):
        """Monte Carlo null on the nominal model: its own modes perturbed with the
        (stated or assumed) std of ``test``, localized and screened like real data.
        None if ``test`` states no std.  ``meanwhile``: optional work to do while the
        draws run in other processes (``noise.map_draws``).

        Rule "level": ``noise_floor_draws`` is the most drawn; with ``data`` = (chi2 of the
        model, largest likelihood ratio of its best candidates; ``lr.statistics``) of the
        test itself, the draws stop as soon as each test is decided (sequential Monte
        Carlo test, ``_sequential``): a few draws for data within the noise.  ``data`` may
        be a function that returns them (the ``meanwhile`` work computes them while the
        first draws run)."""
        settings = self.settings
        if not has_std(test) or settings.noise_floor_draws < 1:
            return None
        w = self.working((), {})
        wm, q = w.model, w.p(p)
        idx = wm.sensor_index(test.sensors, test.source)
        G = G if w.is_plain else None
        if G is None and (w.is_plain or weighting == "guyan"):
            # one norm for every draw: the test's own (the model is the working model), or K_r of
            # the nominal working model
            G = measurement_norm(wm.factor_K(q), wm.n_dofs, idx, self.test,
                                 settings.weighting if w.is_plain else "guyan", K=wm.K(q))

        level = settings.floor_rule == "level"

        def one(t):
            L = localize(wm, t, r=r, p=q, sensor_idx=idx, G=G, weighting=weighting or "auto")
            sc = score_candidates(self.pm, t, L, p, (), {}, settings)
            chi2, lr = lr_statistics(self.pm, t, p, sc, weights(t)) if level else (0.0, 0.0)
            return L.eps, (sc[0].removal if sc else 0.0), chi2, lr

        n = settings.noise_floor_draws
        draws = null_draws(wm, test, q, n, settings.seed)
        rule = settings.floor_rule
        if rule != "level" or data is None:
            out = map_draws(one, draws, meanwhile=meanwhile)
        else:
            out = self._sequential(one, draws, n, data, meanwhile)
        eps, rem = [o[0] for o in out], [o[1] for o in out]
        return NoiseFloor(eps=float(np.median(eps)), eps_draws=tuple(eps),
                          removal=upper(rem, "z99" if level else rule) if rem else float("nan"),
                          removal_draws=tuple(rem), rule=rule,
                          level=settings.level if level else None, planned=n,
                          chi2_draws=tuple(o[2] for o in out), lr_draws=tuple(o[3] for o in out),
                          data=tuple(data() if callable(data) else data) if level and data is not None else None)

    def _sequential(self, one, draws, n, data, meanwhile):
        """The draws of ``one`` in growing batches until each test of rule "level" is decided:
        it cannot reject any more (a test at alpha with n draws rejects only if fewer than
        floor(alpha (n + 1)) draws reach the data's statistic), or it rejects beyond doubt
        (``noise.decisive``)."""
        alpha = 0.5 * self.settings.level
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
