"""Greedy selection: free, one at a time, the candidate that alone removes most of the CRE.

Every candidate is scored by the share of the stage's CRE it removes if
freed alone (``scoring``): the leading ones by the first-order gain and the
error map are screened exactly.  Spring extensions still rigid are screened
one by one, each in the working model where only it is released, from
SPRING_SCREEN_REF times its rigid nominal (a stiff nominal spring would
swamp the Woodbury update's precision).

With ``max_per_stage`` > 1 the later picks of a stage are conditional: each
pick is set to its 1-D optimum, the model relocalized and the candidates
screened again, so that a parameter merely mimicking one already picked is
not taken as well.

Under rule "level" (a stated noise) the likelihood-ratio test decides whether
the stage finds anything: whether one of the ``gate.top`` best-ranked passes
it.  Which candidate is taken is then the data's choice (``choose``): the CRE
removed by near twins differs by less than a percent (a column's stiffness, the
joint above it, the base below), while their maximum-likelihood fits under the
stated noise can differ by a chi2 of hundreds.  Among the ``CHOICE``
best-ranked candidates that pass the test, the one whose fit has the least
chi2 is taken, if that fit is consistent with the data (its chi2 within the
noise test's threshold for the model's); those within
``lr.alternative_margin`` of it are recorded as what the data cannot tell it
from.  When no fit with one more parameter is consistent with the data (two
effects or more, each explaining part), a single fit's chi2 favours a
compromise, and the CRE's localization keeps the choice: the best-ranked that
passes.
"""
from __future__ import annotations

import multiprocessing
from dataclasses import replace

import numpy as np

from cre_nlp.localize.working import working
from cre_nlp.model.linalg import SYMMETRIC_LIMIT
from cre_nlp.parallel import map_draws, workers
from cre_nlp.select.base import Picks
from cre_nlp.select.scoring import Screener, SpringScorer, ZoneMap, shortlist
from cre_nlp.select.symmetric import SymmetricScreener

#: the best-ranked candidates among which the maximum-likelihood fits choose (rule "level"), and
#: whose fits name the alternatives: 12 -- with 6, the truth was left out of the named set in 3 of
#: 40 noisy runs of the pairing study (a column and its mirror twin; studies/pairing_check.py),
#: with 12 in none of them
CHOICE = 12
#: a released spring is screened around this factor of its rigid nominal (1e-3 to 1e6 times it)
SPRING_SCREEN_REF = 1e-6




def make_scorer(pm, test, L, p):
    """The scorer for this model: the symmetric screener where it applies, else Woodbury."""
    try:
        if pm.n_dofs <= SYMMETRIC_LIMIT and SymmetricScreener.applies(pm):
            return SymmetricScreener(pm, test, L, p)
    except np.linalg.LinAlgError:  # lam_i exactly an eigenvalue of the model: K - lam_i M singular
        pass
    return Screener(pm, test, L, p)


def score_candidates(pm, test, L, p, active, refs, settings):
    """Selection records of every candidate not in ``active``, best first.
    ``L``: the localization at p of ``working(pm, active, refs)``."""
    w = working(pm, active, refs)
    if L.U.shape[0] != w.model.n_dofs:
        raise ValueError("score_candidates: L must be localized on the working model")
    wm, q = w.model, w.p(p)
    zones = ZoneMap(wm, L)
    on = set(w.indices(active))
    cand = shortlist(wm, L, test.lam, [k for k in range(wm.n_params) if k not in on], settings.screen, zones)
    scorer = make_scorer(wm, test, L, q)
    springs = _rigid_springs(pm, test, L, p, settings, w)
    system = getattr(scorer, "system", None)
    if springs is not None and system is not None and springs[0].system is system and system.blocks_by_schur():
        system.reserve(springs[0].rows(springs[1]))  # the springs' block of A^-1 comes with the candidates'
    scorer.prepare(cand)
    fb = w.bounds(settings.bounds)
    scores = []
    for k, (rem, fac) in zip(cand, _best_of_each(wm, scorer, cand, fb)):
        s = zones.record(wm, k, rem, fac)
        scores.append(replace(s, index=int(w.keep_p[k]), factor_alone=float(fac * w.ref[k])))
    if springs is not None:
        scores += _score_springs(pm, L, settings, *springs)
    scores.sort(key=lambda s: -s.removal)
    return scores


#: a model with at least this many DOFs and candidates has its candidates scored on all cores
PARALLEL_DOFS, PARALLEL_CANDIDATES = 500, 8


def _best_of_each(pm_w, scorer, cand, fb):
    """``scorer.best`` of every candidate, in order.  On a large model they are shared among
    the cores (``noise.map_draws``: forked processes that inherit the scorer; the same numbers
    as in one process), largest candidates first to the least loaded core; not from a process
    that is itself one of those workers (a noise draw)."""
    n = min(workers(), len(cand))
    if (n < 2 or pm_w.n_dofs < PARALLEL_DOFS or len(cand) < PARALLEL_CANDIDATES
            or multiprocessing.current_process().daemon):
        return [scorer.best(k, tuple(fb[k])) for k in cand]
    t = pm_w.triplets("K")
    pairs = np.unique(t.owner.astype(np.int64) * pm_w.n_dofs + t.rows)  # (candidate, DOF) once each
    size = np.bincount(pairs // pm_w.n_dofs, minlength=pm_w.n_params)[cand].astype(float)  # its DOFs
    chunks, load = [[] for _ in range(n)], np.zeros(n)
    for i in np.argsort(-size, kind="stable"):
        c = int(np.argmin(load))
        chunks[c].append(cand[i])
        load[c] += size[i] ** 3  # the decomposition's cost grows like the candidate's rank cubed
    parts = map_draws(lambda chunk: [scorer.best(k, tuple(fb[k])) for k in chunk], [c for c in chunks if c])
    best = {k: b for chunk, part in zip([c for c in chunks if c], parts) for k, b in zip(chunk, part)}
    return [best[k] for k in cand]


def _rigid_springs(pm, test, L, p, settings, w):
    """(SpringScorer, the springs it scores exactly) of the rigid spring extensions, or None:
    all ranked by the first-order decrease and by the map, the leading ones kept."""
    if not w.rigid:
        return None
    scorer = SpringScorer(pm, w, test, L, p)
    limit = settings.screen // 2
    rigid = list(w.rigid)
    if len(rigid) > limit:
        g = scorer.first_order()
        by_g = [rigid[k] for k in np.argsort(-np.abs(g))[: limit // 2]]
        rigid = list(dict.fromkeys(by_g + ZoneMap(pm, L).order(rigid)[: limit - len(by_g)]))
    return scorer, rigid


def _score_springs(pm, L, settings, scorer, rigid):
    """Selection records of the springs ``rigid``, scored exactly by bordering (``SpringScorer``)."""
    zones = ZoneMap(pm, L)
    scorer.prepare(rigid)
    out = []
    for j in rigid:
        rem, fac = scorer.best(j, pm.parameters[j].bounds or settings.bounds, SPRING_SCREEN_REF)
        out.append(zones.record(pm, j, rem, fac))
    return out


def reason(s, n_screened, par, conditional=False, pm=None):
    """Why a candidate was picked, in words (``pm``: the model, to name its alternatives)."""
    where = (f"its zone ranks {s.zone_rank} in the error map with {100 * s.zone_share:.1f}% of eps^2"
             if s.zone_rank > 0 else "its zone is not in the error map")
    best = (f"best factor {s.factor_alone:.3f}" if par.hyp.is_factor else f"best value {s.value_alone:.3g} {par.unit}")
    of = "of the CRE left once the stage's earlier picks are set" if conditional else "of the stage's CRE"
    out = f"freeing it alone removes {100 * s.removal:.1f}% {of} ({best}), "
    if s.chosen == "fit":
        out += (f"of the {CHOICE} best-ranked of {n_screened} candidates, the one passing the noise test that the "
                f"modal data fit best (chi2 {s.chi2:.4g})")
        if s.alternatives and pm is not None:
            out += "; the data cannot tell it from " + ", ".join(
                f"{pm.parameters[j].text} (chi2 +{above:.2g})" for j, _, above in s.alternatives)
    elif s.chosen != "rank":
        out += (f"best of {n_screened} candidates (no maximum-likelihood fit of it or of the other best-ranked "
                f"that pass the noise test is consistent with the data: chi2 {s.chi2:.4g} at best)")
    else:
        out += f"best of {n_screened} candidates"
    return out + f"; {where}"


def greedy_picks(loc, L, p, active, refs, need, gate=None, fit=None):
    """The stage's conditional picks: (scores, picked, p_start, refs) with the picks at
    their 1-D optima in p_start (springs also as the nominal of the working model).
    ``gate``: rule "level"'s likelihood-ratio test (``decide.gate.LikelihoodGate.gate``): a pick is made when
    one of the ``gate.top`` best-ranked passes it, each tried one's statistic recorded.
    ``fit``: the maximum-likelihood fit with a candidate freed (``decide.gate.LikelihoodGate.fit``): the pick is
    then the one the data support best among the ``CHOICE`` best-ranked that pass (``choose``)."""
    settings, pm = loc.settings, loc.pm
    scores = loc.score(L, p, active, refs)
    picked, p_try, refs_try = [], np.array(p, float), dict(refs)
    more = scores
    while more and more[0].removal >= need and len(picked) < settings.max_per_stage:
        s, more = _next(more, need, gate, p_try, list(active) + [q.index for q in picked], refs_try, fit)
        if not picked:
            scores = more if gate is not None else scores
        if s is None:
            break
        par = pm.parameters[s.index]
        picked.append(replace(s, reason=reason(s, len(more), par, conditional=bool(picked), pm=pm)))
        p_try[s.index] = s.factor_alone - 1.0
        if par.hyp.is_spring:
            refs_try[s.index] = s.factor_alone
        if len(picked) >= settings.max_per_stage:
            break
        on = list(active) + [q.index for q in picked]
        more = loc.score(loc.localize(p_try, on, refs_try, L.r, G=L.G), p_try, on, refs_try)
    return scores, picked, p_try, refs_try


class GreedySelector:
    """The greedy selection as a ``base.Selector``: the stage's conditional picks
    (``greedy_picks``).  When nothing is picked, ``Picks.stop`` is left None: the
    caller words why (the best candidate's removal, or its noise test)."""

    name = "greedy"

    def pick(self, loc, L, p: np.ndarray, active: tuple, refs: dict, *, need: float, eps_tol: float | None = None,
             gate=None, fit=None, say=None) -> Picks:
        """The stage's ``Picks``: the picks at their 1-D optima in ``p_start``."""
        scores, picked, p_start, refs2 = greedy_picks(loc, L, p, active, refs, need, gate, fit)
        if not picked:
            return Picks(tuple(scores), (), tuple(active), np.array(p, float), dict(refs), proceed=False)
        return Picks(tuple(scores), tuple(picked), tuple(active) + tuple(s.index for s in picked), p_start, refs2)


def _next(more, need, gate, p, active, refs, fit=None):
    """(the next pick or None, ``more`` with the likelihood ratios computed written in)."""
    if gate is None:
        return more[0], more
    more = list(more)
    for k, s in enumerate(more[:gate.top]):
        if s.removal < need:
            break
        lr, ok = gate(s, p, active, refs)
        more[k] = replace(s, test_statistic=float(lr))
        if ok:
            return (choose(more, k, need, gate, fit, p, active, refs) if fit is not None else more[k]), more
    return None, more


def choose(more, k, need, gate, fit, p, active, refs):
    """The pick once ``more[k]``, the best-ranked candidate that passes the test, is found:
    among the ``CHOICE`` best-ranked that remove at least ``need`` and pass it, the one whose
    maximum-likelihood fit (``fit``: candidate, p, active, refs -> (chi2, its value)) has the
    least chi2, with ``alternatives`` = the others within ``fit.margin`` of it (index, value,
    chi2 above) -- provided that fit is consistent with the data (chi2 at most
    ``fit.consistent``); else ``more[k]``.  ``more`` gets the statistics and chi2 computed
    written in."""
    passing = [k]
    for i in range(k + 1, min(CHOICE, len(more))):
        s = more[i]
        if s.removal < need:
            break
        lr, ok = gate(s, p, active, refs)
        more[i] = replace(s, test_statistic=float(lr))
        if ok:
            passing.append(i)
    if len(passing) == 1:  # no other candidate explains more than noise: nothing to choose
        return more[k]
    fits = {}
    for i in passing:
        fits[i] = fit(more[i], p, active, refs)
        more[i] = replace(more[i], chi2=float(fits[i][0]))
    order = sorted(passing, key=lambda i: (fits[i][0], i))
    best, c = order[0], fits[order[0]][0]
    if not c <= fit.consistent:  # no single fit explains the data: the CRE's pick
        more[k] = replace(more[k], chosen="rank: no consistent fit")
        return more[k]
    alts = tuple((more[i].index, float(fits[i][1]), float(fits[i][0] - c)) for i in order[1:]
                 if fits[i][0] - c <= fit.margin)
    more[best] = replace(more[best], alternatives=alts, chosen="fit")
    return more[best]
