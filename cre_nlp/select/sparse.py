"""Sparse selection of the parameters a stage frees (``Staged(selection="sparse")``).

The greedy selection (``greedy.py``) frees, one at a time, the
parameter that alone removes most of the CRE.  When several effects act at
once and each is mimicked by a neighbour (the truss of the paper's Table 1:
A_6, A_7, A_8 and I_6, I_7 in one bay), the one-at-a-time choice takes the
mimics.  Here every candidate is fitted *jointly* instead, in the eliminated
form of the CRE (eq. 16 summed over modes, (u_i, w_i) eliminated through the
KKT system of the localization), with a sparsity penalty:

    minimize_p   E^2(p) / E^2(p_stage)  +  alpha * sum_j w_j |p_j - c_j|

(|.| smoothed by DELTA; c_j = 0, the nominal model, except for parameters
freed in earlier stages, whose correction is kept: c_j = p_stage_j) over all
candidates (or the top-ranked zones' candidates for large models), by damped
Newton with the exact Hessian.  The parameters it moves form the support;
they are refitted without the penalty and pruned backwards, one at a time
(a parameter is dropped if the refit without it still meets the target).
The joint CasADi/IPOPT NLP then corrects the stage on that support,
warm-started from the refit.

Exact data (the test states no std): w_j = 1, alpha = ALPHA_EXACT (a
tie-breaker), and the target of the pruning is the stage's eps_tol.
Noisy data: w_j = sqrt(H_jj / E^2) with H the Hessian at p for the model's
own modes (the data's sensitivity to p_j, "Fisher" weights), and alpha just
above the largest weighted gradient that the stated noise alone gives on
the current model (NOISE_QUANTILE of Monte Carlo draws, as in
the noise floor): pure noise would free nothing, to first order.  A
parameter is then pruned if the refit without it loses less than alpha^2/2
of the stage's E^2, what noise alone gives the best single parameter.

Why a penalty is needed even on exact data: when I and A of every element
are candidates, a common factor on all of them scales K and M together and
changes no eigenvalue or shape, so the unpenalized fit over all candidates
has an exact null direction (on the truss it lands on a common multiple of
the truth).  The L1 term picks the sparsest point on that line.

Derivatives are exact and cheap.  With A_i(p) the KKT matrix of mode i
(localize.py), b_i its right-hand side and x_i = A_i^-1 b_i = (u_i, w_i):

    E_i^2 = c um_i^T K_r um_i - b_i^T x_i
    dE_i^2/dp_j = x_i^T dA_j x_i
    d2E_i^2/dp_j dp_k = -2 (dA_j x_i)^T A_i^-1 (dA_k x_i)

(A is affine in p), so the Hessian over all candidates costs one solve of
A_i with as many right-hand sides as candidates, per mode (done in the
model's modal basis for small models, see eliminated.EliminatedCRE).

Why it is used where effects act together: on the noise-free truss of
cases/garteur_truss.py (HYPOTHETICAL geometry, 156 candidates) the greedy
selection takes A_9, A_11 for A_7, A_8 and misses Table 1, while this one
frees exactly Table 1's 11 parameters in one stage; the cantilever's I_2 x 0.7
with A_13 x 1.4, where the greedy selection ends on three wrong parameters,
is found exactly (figures in studies/results/README.md).
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from cre_nlp.data.draws import null_draws
from cre_nlp.data.testdata import TestData, has_std, own_modes
from cre_nlp.localize.eliminated import EliminatedCRE
from cre_nlp.select.base import Picks
from cre_nlp.select.scoring import Selection, ZoneMap

#: candidates fitted jointly; beyond this many the top-ranked zones' candidates are used
MAX_CANDIDATES = 400
#: smoothing of |p| in the penalty, and the |p| above which a parameter is in the support
DELTA = 1e-3
SUPPORT = 5e-3
#: noisy data: the L1 weight is this quantile over noise draws of the largest weighted gradient
NOISE_QUANTILE = 0.9
#: Newton iterations of a refit on a noisy support (the NLP corrects after it anyway)
REFIT_ITER = 30
#: noisy data: refits tried by the backward pruning per stage
PRUNE_TRIES = 6
#: exact data: the L1 weight (relative to the stage's E^2); small, it only breaks ties
ALPHA_EXACT = 1e-5


def penalized_fit(E, p0, subset, scale, alpha=0.0, weights=None, bounds=None, delta=DELTA, max_iter=80,
                  rtol=1e-10, centre=None):
    """Minimize E^2(p)/scale + alpha sum_j w_j sqrt((p_j - centre_j)^2 + delta^2) over p[subset]
    (centre: 0, the nominal model, unless given).

    Damped Newton with the exact Hessian (shifted to be positive definite:
    the CRE is not convex far from its minimum), steps clipped to the bounds.
    Returns (p, E^2(p), iterations).
    """
    p = np.array(p0, float)
    subset = np.asarray(subset, dtype=np.int64)
    if len(subset) == 0:
        return p, E.value(p), 0
    w = np.ones(len(subset)) if weights is None else np.asarray(weights, float)
    c0 = np.zeros(len(subset)) if centre is None else np.asarray(centre, float)
    lo = np.full(len(subset), -np.inf) if bounds is None else bounds[subset, 0] - 1.0
    hi = np.full(len(subset), np.inf) if bounds is None else bounds[subset, 1] - 1.0
    p[subset] = np.clip(p[subset], lo, hi)

    def pen(x):
        x = x - c0
        s = np.sqrt(x**2 + delta**2)
        return alpha * float(np.sum(w * (s - delta))), alpha * w * x / s, alpha * w * delta**2 / s**3

    f, g, H = E.evaluate(p, subset)
    F = f / scale + pen(p[subset])[0]
    mu = 0.0
    it = 0
    for it in range(1, max_iter + 1):
        _, pg, ph = pen(p[subset])
        gt = g / scale + pg
        Ht = H / scale + np.diag(ph)
        lam, V = np.linalg.eigh(Ht)
        big = max(float(np.abs(lam).max()), 1e-300)
        mu = max(mu, -lam[0] + 1e-12 * big, 1e-14 * big)
        gv = V.T @ gt
        accepted = False
        for _ in range(50):
            pn = p.copy()
            pn[subset] = np.clip(p[subset] - V @ (gv / (lam + mu)), lo, hi)
            d = pn[subset] - p[subset]
            pred = -(gt @ d + 0.5 * d @ (Ht @ d))
            try:
                fn = E.value(pn)
            except np.linalg.LinAlgError:  # K(p) singular there (members at factor 0 that held others up)
                fn = np.inf
            Fn = fn / scale + pen(pn[subset])[0]
            if Fn < F:
                accepted = True
                break
            mu = max(4.0 * mu, 1e-8 * big)
        if not accepted:
            break
        gain = F - Fn
        rho = gain / pred if pred > 0 else 0.0
        p, F = pn, Fn
        f, g, H = E.evaluate(p, subset)
        # trust-region style update of the shift: a good model prediction earns a longer step
        mu = mu / 8.0 if rho > 0.75 else mu if rho > 0.25 else 2.0 * mu
        if gain <= rtol * max(F, 1e-300):
            break
    return p, f, it


@dataclass(frozen=True)
class SparseSelection:
    support: tuple  # parameters to free in the stage's NLP (earlier ones included)
    p: np.ndarray  # warm start: the refit on the support (others at 0)
    objective_start: float  # the stage's E^2
    objective_penalized: float  # E^2 at the L1 fit
    objective: float  # E^2 of the refit on the support
    alpha: float
    alpha_reason: str
    removal: dict  # j -> share of the stage's E^2 the refit would lose without j (quadratic model)
    threshold: float  # a parameter must be worth at least this share (noise alone), else pruned
    pruned: tuple
    candidates: int
    evaluations: int
    seconds: float


def fisher_weights(pm, test, r, p, idx, G, candidates, scale):
    """w_j = sqrt(H_jj / scale) with H the Hessian of E^2 at p for data that
    are the model's own modes at p (a zero-residual point, so H >= 0): the
    data's sensitivity to p_j.  With these weights, (alpha w_j)^2 / 2 is
    (to second order) the share of the CRE that freeing p_j alone removes
    when its gradient just reaches the L1 threshold."""
    f, s = own_modes(pm, test, p)
    exact = TestData(test.sensors, f, s, source="model's own modes")
    _, _, H = EliminatedCRE(pm, exact, r, idx, G).evaluate(p, candidates)
    w = np.sqrt(np.maximum(np.diag(H), 0.0) / scale)
    pos = w[w > 0]
    return np.maximum(w, 1e-3 * (np.median(pos) if pos.size else 1.0))


def noise_gradients(pm, test, r, p, idx, G, candidates, draws=8, seed=0):
    """What the stated noise alone gives (``noise.null_draws`` on the model at p):
    per draw, the gradient of E^2 over the candidates.  None if the test states no std."""
    if not has_std(test):
        return None
    return np.asarray([EliminatedCRE(pm, t, r, idx, G).evaluate(p, candidates, hessian=False)[1]
                       for t in null_draws(pm, test, p, draws, seed)])


def _candidates(pm, L, active, allowed, limit=MAX_CANDIDATES):
    """The candidates fitted jointly: all allowed ones, or the top-ranked zones' when too many."""
    allowed = np.asarray(allowed, dtype=np.int64)
    if len(allowed) <= limit:
        return allowed
    order = ZoneMap(pm, L).order(allowed.tolist())
    keep = list(dict.fromkeys([j for j in active if j in set(allowed.tolist())] + order))[:max(limit, len(active))]
    return np.array(sorted(keep), dtype=np.int64)


def removal_costs(E, q, support):
    """Quadratic-model estimate of the E^2 increase if each support parameter
    were fixed at 0 and the others refitted: p_j^2 / (2 [H^-1]_jj)."""
    S = np.asarray(support, dtype=np.int64)
    if len(S) == 0:
        return np.zeros(0)
    _, _, H = E.evaluate(q, S)
    lam, V = np.linalg.eigh(H)
    lam = np.maximum(lam, 1e-14 * max(abs(lam).max(), 1e-300))
    Hinv_diag = np.einsum("ij,j,ij->i", V, 1.0 / lam, V)
    return 0.5 * q[S] ** 2 / Hinv_diag


def _penalty(pm, test, L, p, cand, settings, eps_tol, f_start):
    """(weights, alpha, target, threshold, why) of the stage's L1 fit (see the module docstring)."""
    grads = noise_gradients(pm, test, L.r, p, L.sensor_idx, L.G, cand, settings.noise_floor_draws, settings.seed)
    if grads is None:
        # uniform weights: the fewest and smallest relative changes (the Fisher weights below
        # make insensitive parameters cheap, and on the exact truss the fit then took too many parameters)
        target = f_start * (eps_tol / max(L.eps, 1e-300)) ** 2
        why = (f"exact data: a tie-breaking L1 weight; support pruned while the refit keeps E^2 below "
               f"(eps_tol / eps^q)^2 = {target / f_start:.1e} of the stage's")
        return np.ones(len(cand)), ALPHA_EXACT, target, 0.0, why
    w = fisher_weights(pm, test, L.r, p, L.sensor_idx, L.G, cand, f_start)
    # the L1 fit of pure noise on this model would free nothing (first order): alpha above
    # the noise's largest weighted gradient in NOISE_QUANTILE of the draws
    z = np.max(np.abs(grads) / f_start / w[None, :], axis=1)
    alpha = float(np.quantile(z, NOISE_QUANTILE))
    threshold = 0.5 * alpha**2
    why = (f"noisy data: L1 weight above the largest weighted gradient that the stated noise alone gives "
           f"({100 * NOISE_QUANTILE:.0f}% quantile of {len(z)} draws); a parameter must be worth "
           f"{100 * threshold:.3g}% of the stage's E^2, what noise alone gives one parameter")
    return w, alpha, 0.0, threshold, why


def _prune(E, pm, S, q, fq, f_start, target, threshold, bounds, noisy, say):
    """Backward pruning, one parameter at a time (correlated parameters are each cheap to
    drop, not all together), cheapest first by the quadratic model of the refit without it:
    exact data: drop it if the refit without it still meets the target; noisy data: drop it
    if the refit without it loses less than what noise alone gives one parameter (at most
    PRUNE_TRIES refits: on noisy data the CRE is not convex and the quadratic model is poor
    for factors far from 1, so each drop is checked by a refit).  Returns (S, q, fq, pruned, tries)."""
    pruned, tries = [], 0
    iters = REFIT_ITER if noisy else 80
    while len(S) > 1 and (not noisy or tries < PRUNE_TRIES):
        limit = max(target, fq)
        cost = removal_costs(E, q, S)
        accepted = False
        for k in np.argsort(cost):
            if not noisy and fq + cost[k] > 4.0 * limit:
                break  # the quadratic model says: needed (and so are the rest)
            if noisy and tries >= PRUNE_TRIES:
                break
            j = S[k]
            rest = [i for i in S if i != j]
            start = q.copy()
            start[j] = 0.0
            qq, fqq, _ = penalized_fit(E, start, np.array(rest, dtype=np.int64), f_start, bounds=bounds,
                                       max_iter=iters)
            tries += 1
            if (fqq - fq < threshold * f_start) if noisy else (fqq <= limit * (1 + 1e-9)):
                say(f"    pruned {pm.parameters[j].text}: the refit without it loses "
                    f"{100 * (fqq - fq) / f_start:.3g}% of the stage's E^2")
                S, q, fq = rest, qq, fqq
                pruned.append(j)
                accepted = True
                break
        if not accepted:
            break
    return S, q, fq, pruned, tries


def select_sparse(pm, test, L, p, active, settings, eps_tol, candidates=None, say=None):
    """The sparse selection of one stage (see the module docstring).

    ``L``: the stage's localization of ``pm`` at ``p``; ``active``: parameters
    freed in earlier stages (fitted like the others: they may be dropped);
    ``eps_tol``: the exact-data target on eps^q; ``candidates``: the
    parameters allowed (default all).  Returns a SparseSelection (``support``
    empty when nothing can be explained).
    """
    t0 = time.perf_counter()
    say = say or (lambda s: None)
    E = EliminatedCRE(pm, test, L.r, L.sensor_idx, L.G)
    bounds = pm.factor_bounds(settings.bounds)
    p = np.asarray(p, float)
    f_start = E.value(p)
    allowed = np.arange(pm.n_params) if candidates is None else np.asarray(candidates, dtype=np.int64)
    cand = _candidates(pm, L, active, allowed)
    w, alpha, target, threshold, why = _penalty(pm, test, L, p, cand, settings, eps_tol, f_start)
    noisy = threshold > 0.0

    def done(S, q, fq, fx, pruned=()):
        removal = {int(j): float(c) / f_start for j, c in zip(S, removal_costs(E, q, S))} if S else {}
        return SparseSelection(tuple(sorted(S)), q, f_start, fx, fq, alpha, why, removal, threshold,
                               tuple(pruned), len(cand), E.evaluations, time.perf_counter() - t0)

    if f_start <= target:
        return done([], p.copy(), f_start, f_start)
    # the penalty: changes from the nominal model, except for parameters freed in earlier
    # stages (their correction is accepted: moving them again is what costs)
    centre = np.where(np.isin(cand, list(active)), p[cand], 0.0)
    x, fx, _ = penalized_fit(E, p, cand, f_start, alpha=alpha, weights=w, bounds=bounds, centre=centre)
    S = [int(j) for j in cand if abs(x[j]) > SUPPORT]
    start = p.copy()
    start[cand] = 0.0  # the refit starts from the nominal model off the support
    start[S] = x[S]
    q, fq, _ = penalized_fit(E, start, np.array(S, dtype=np.int64), f_start, bounds=bounds,
                             max_iter=REFIT_ITER if noisy else 80)
    say(f"    L1 fit of {len(cand)} candidates (alpha {alpha:.2e}): {len(S)} parameters, "
        f"E^2 {fx / f_start:.3g} of the stage's, {fq / f_start:.3g} refitted without the penalty")
    if not S:
        return done([], p.copy(), f_start, fx)
    S, q, fq, pruned, tries = _prune(E, pm, S, q, fq, f_start, target, threshold, bounds, noisy, say)
    if noisy and len(S) == 1 and tries < PRUNE_TRIES:
        start = q.copy()
        start[S] = 0.0
        if (E.value(start) - fq) < threshold * f_start:
            return done([], p.copy(), f_start, fx, pruned + S)
    return done(S, q, fq, fx, pruned)


@dataclass(frozen=True)
class SparseStage:
    """What the staged loop needs from the sparse selection of one stage."""

    picked: tuple  # scoring.Selection records of the parameters new in this stage
    support: tuple  # parameters free in the stage's NLP (pm numbering), earlier ones included
    dropped: tuple  # earlier parameters the joint fit no longer needs (set back to 0)
    p: np.ndarray  # the warm start of the NLP: the refit on the support
    proceed: bool  # False: nothing to correct in this stage
    stop_reason: str
    detail: SparseSelection


def _stop_reason(sel, support, new, dropped, gain, min_gain):
    """Why the sparse fit ends the update, or None if the stage proceeds."""
    if not support:
        return ("nothing more can be explained: eps^q is below the data's accuracy" if sel.threshold == 0.0 else
                "nothing more can be explained: the sparse joint fit frees no parameter beyond what "
                "the stated noise alone would free")
    if not new and not dropped and gain < min_gain:
        return (f"nothing more can be explained: the sparse joint fit keeps the same {len(support)} parameters "
                f"and removes {100 * gain:.1f}% more of the CRE (< {100 * min_gain:.0f}%)")
    if gain < 0:
        return (f"nothing more can be explained: the sparse joint fit's support ({len(support)} parameters) "
                f"does not improve on the stage's parameters (its refit leaves E^2 {100 * -gain:.1f}% higher)")
    if gain < min_gain:
        return (f"nothing more can be explained: the sparse joint fit removes {100 * gain:.1f}% of the CRE "
                f"(< {100 * min_gain:.0f}%)")
    return None


def sparse_stage(w, test, L, p, active, settings, eps_tol, say=None):
    """One stage's selection by the sparse joint fit, in the staged loop's terms.

    ``w``: the stage's ``working.Working`` model (spring extensions still rigid
    are tied in it, so they are not candidates here: their factor spans
    decades, an L1 weight on it means nothing); ``L`` its localization at p;
    ``p``, ``active``: in the user's model's numbering."""
    say = say or (lambda s: None)
    p = np.asarray(p, float)
    model, keep = w.model, np.asarray(w.keep_p)
    sel = select_sparse(model, test, L, w.p(p), w.indices(active), settings, eps_tol, say=say)
    support = tuple(int(keep[k]) for k in sel.support)
    q = w.full(sel.p, p)
    new = [j for j in support if j not in active]
    dropped = tuple(j for j in active if j not in support)
    gain = 1.0 - sel.objective / sel.objective_start if sel.objective_start > 0 else 0.0
    zones = ZoneMap(model, L)
    picked = []
    for j in sorted(new, key=lambda j: -sel.removal.get(w.index(j), 0.0)):
        k = w.index(j)
        rem = sel.removal.get(k, 0.0)
        rank, share = zones.of(k)
        reason = (f"in the sparse joint fit of {sel.candidates} candidates (L1 weight "
                  f"{sel.alpha:.2g}), refitted factor {1 + q[j]:.3f}; without it the refit's CRE "
                  f"would rise by about {100 * rem:.3g}% of the stage's")
        if rank > 0:
            reason += f"; its zone ranks {rank} in the error map with {100 * share:.1f}% of eps^2"
        picked.append(Selection(index=int(j), key=model.parameters[k].key, removal=rem, factor_alone=1.0 + q[j],
                                zone_rank=rank, zone_share=share, reason=reason))
    stop = _stop_reason(sel, support, new, dropped, gain, settings.min_gain)
    if stop is not None:
        return SparseStage((), support, dropped, q, False, stop, sel)
    for j in dropped:
        say(f"  dropped {model.parameters[w.index(j)].text}: the joint fit no longer needs it")
    say(f"  sparse selection: {len(support)} parameters, refitted E^2 {sel.objective / sel.objective_start:.3g} "
        f"of the stage's ({sel.alpha_reason}); "
        f"{sel.evaluations} evaluations, {sel.seconds:.1f} s")
    return SparseStage(tuple(picked), support, dropped, q, True, "", sel)


class SparseSelector:
    """The sparse joint fit as a ``base.Selector`` (``sparse_stage`` on the stage's working
    model); the correction starts from the refit on the support (``near_solution``)."""

    name = "sparse"

    def pick(self, loc, L, p: np.ndarray, active: tuple, refs: dict, *, need: float | None = None, eps_tol: float,
             gate=None, fit=None, say=None) -> Picks:
        """The stage's ``Picks``: the support of the sparse fit, or why the update ends."""
        st = sparse_stage(loc.working(active, refs), loc.test, L, p, active, loc.settings, eps_tol, say)
        if not st.proceed:
            return Picks((), (), tuple(active), np.array(p, float), dict(refs), proceed=False, stop=st.stop_reason)
        return Picks((), st.picked, tuple(st.support), st.p, dict(refs), near_solution=True)
