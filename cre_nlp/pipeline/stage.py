"""The localizer: one entry point per stage -- the error map and the scored candidates.

``Localizer(pm, test, settings, formulation)`` works on the working model of
each stage (``working.py``: spring extensions not in play tied rigid, free
springs rebased).  ``localize`` is the localization stage (eqs. 10-16);
``score`` ranks every candidate by the CRE it removes if freed alone
(``scoring``); ``plan`` is one stage's selection by its ``Selector``: greedy
(``greedy``) or by the sparse joint fit (``sparse``); ``noise_floor`` is what the stated noise
alone produces on the model, the draws localized and screened like real data
and read by the settings' noise test (``decide.rules``): the threshold a
finding must beat.  Once a noise test of the data's own statistics has drawn,
``gate`` (``decide.gate.LikelihoodGate``) is the likelihood-ratio test the
greedy selection receives.  Selection and decision meet here.

A formulation that localizes in its own basis (``own_localization``, e.g.
``cre_reduced``) provides that basis, ``basis``: the localization and the
scores are made in it (``localize(..., basis=...)``, ``score_in_basis``).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from cre_nlp.data.draws import null_draws
from cre_nlp.data.testdata import has_std
from cre_nlp.decide.likelihood import statistics as lr_statistics
from cre_nlp.decide.likelihood import weights
from cre_nlp.decide.noise import upper
from cre_nlp.decide.rules import NoiseFloor
from cre_nlp.errors import InputError
from cre_nlp.localize.error_map import localize, measurement_norm
from cre_nlp.localize.working import working
from cre_nlp.pipeline.settings import SELECTIONS
from cre_nlp.select import score_candidates, score_in_basis, selector


def resolve_selection(selection, pm, formulation, test, assumed_noise=None):
    """"auto": the sparse joint fit for data taken as exact (no std stated, none assumed: noise
    (0, 0)), the greedy selection otherwise -- each pick then passes the noise test's likelihood
    ratio --, and for models with spring extensions (their factors span decades:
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
    noisy = has_std(test) or bool(assumed_noise and any(assumed_noise))
    return "greedy" if has_springs or formulation.own_localization or noisy else "sparse"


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
        #: the likelihood-ratio test of candidates (``decide.gate.LikelihoodGate``) once a noise
        #: test that tests the data's own statistics has drawn, else None
        self.gate = None
        self._last_scores = None  # (L, key, scores) of the last ``score``
        self.selection = resolve_selection(settings.selection, pm, formulation, test, settings.assumed_noise)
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
        scores are kept: a noise test of the data's statistics scores stage 1 before its draws, and the stage again)."""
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
        gate = self.gate
        picks = self.selector.pick(self, L, p, active, refs, need=need, eps_tol=eps_tol,
                                   gate=gate and gate.gate(), fit=gate and gate.fit(), say=say)
        if picks.proceed:
            return Plan(L, picks.scores, picks.picked, picks.support, picks.p_start, picks.refs,
                        near_solution=picks.near_solution)
        if picks.stop is not None:
            return Plan(L, picks.scores, (), tuple(active), np.array(p, float), dict(refs), stop=picks.stop)
        scores, picked = picks.scores, picks.picked
        if not picked and gate is not None and scores and scores[0].removal >= need:
            return Plan(L, tuple(scores), (), tuple(active), np.array(p, float), dict(refs),
                        stop=gate.no_finding(scores))
        if not picked:
            best = scores[0] if scores else None
            floor = self.settings.min_gain < need
            why = f"{100 * need:.1f}%, what the best candidate removes from noise alone" if floor else \
                f"{100 * self.settings.min_gain:.0f}%"
            stop = ("nothing more can be explained: the best candidate "
                    + (f"({self.pm.parameters[best.index].text}) removes {100 * best.removal:.1f}% "
                       f"of the CRE (< {why})" if best else "set is empty"))
            return Plan(L, tuple(scores), (), tuple(active), np.array(p, float), dict(refs), stop=stop)

    # ------------------------------------------------------------ the noise floor
    def noise_floor(self, test, p, r, G=None, weighting=None, meanwhile=None, data=None):
        """Monte Carlo null on the nominal model: its own modes perturbed with the
        (stated or assumed) std of ``test``, localized and screened like real data.
        None if ``test`` states no std.  ``meanwhile``: optional work to do while the
        draws run in other processes (``parallel.map_draws``).

        Under a noise test of the data's own statistics (``tests_data``, rule "level")
        ``noise_floor_draws`` is the most drawn; with ``data`` = (chi2 of the model, largest
        likelihood ratio of its best candidates; ``likelihood.statistics``) of the test
        itself, the draws stop as soon as each test is decided (sequential Monte Carlo
        test, ``draws.sequential_draws``): a few draws for data within the noise.  ``data`` may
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

        nt = settings.noise_test

        def one(t):
            L = localize(wm, t, r=r, p=q, sensor_idx=idx, G=G, weighting=weighting or "auto")
            sc = score_candidates(self.pm, t, L, p, (), {}, settings)
            chi2, lr = lr_statistics(self.pm, t, p, sc, weights(t)) if nt.tests_data else (0.0, 0.0)
            return L.eps, (sc[0].removal if sc else 0.0), chi2, lr

        n = settings.noise_floor_draws
        out = nt.draw(one, null_draws(wm, test, q, n, settings.seed), n, data, meanwhile)
        eps, rem = [o[0] for o in out], [o[1] for o in out]
        return NoiseFloor(eps=float(np.median(eps)), eps_draws=tuple(eps),
                          removal=upper(rem, nt.upper_rule) if rem else float("nan"),
                          removal_draws=tuple(rem), test=nt, planned=n,
                          chi2_draws=tuple(o[2] for o in out), lr_draws=tuple(o[3] for o in out),
                          data=tuple(data() if callable(data) else data) if nt.tests_data and data is not None
                          else None)
