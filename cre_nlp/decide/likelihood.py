"""The likelihood-ratio statistics of the noise test at a stated level (rule "level").

The CRE ranks the candidates; whether the best of them explains more than noise
is judged on the modal data themselves, in their stated std: with r(p) the
whitened residual (frequency errors over their std, then each mode's shape
residual over its std, the model's shape scaled to the measured one by
weighted least squares) and chi2(p) = |r(p)|^2, the likelihood ratio of
candidate j is taken along its CRE direction: with d = r(p_j at its CRE
optimum, ``Selection.factor_alone``) - r(p),

    LR_j = (r . d)^2 / (d . d),

the chi2 removed by the best point of the line r + t d: a score (Rao) test
along the direction the CRE found, never negative, about chi-square(1) on
noise alone, and as large as the data allow when a candidate explains them
only in part (its CRE optimum alone may fit the data worse than the nominal
model when another effect is present).

A CRE error in a few shape components weighs as much as a frequency error of
many std (the CRE's equilibrium residual of a frequency error within 1 % is
small); the chi-square gives each datum the weight its stated std gives it.
Two statistics go into the test: chi2 of the model itself (is the model
consistent with the data?) and the largest LR_j of the ``TOP`` best-ranked
candidates (does one of them explain more than noise would?); their null
distributions are drawn by ``draws.null_draws``.
"""
from __future__ import annotations

import math

import numpy as np
from scipy.optimize import least_squares
from scipy.special import ndtri

from cre_nlp.data.testdata import paired_model_modes
from cre_nlp.localize.working import working
from cre_nlp.model.sensitivity import derivative_matrices, mode_derivatives

#: the best-ranked candidates (by the CRE they remove) whose likelihood ratio is computed: as
#: many as the greedy selection chooses among (``select.greedy.CHOICE``).  With 3, effects the
#: CRE ranks 4th-12th were never tested, and on the portal and space frame the test detected
#: 12-41 % of the changes ``cre-nlp plan`` predicts it detects in 80 % (77-82 % with 12:
#: studies/plan_check.py); the draws' statistic is the largest of as many, so the level
#: accounts for the multiplicity
TOP = 12
#: a spring's working nominal is rounded to this many steps per decade (bounded cache of models)
STEPS_PER_DECADE = 8
#: the smallest std relative to the mode's largest |value| (a zero std is not exactness)
FLOOR = 1e-6


def weights(test):
    """(1 / frequency std, 1 / shape std) of ``test``'s stated std, or None without std."""
    if test.freq_std is None or test.shape_std is None:
        return None
    fs = np.maximum(np.asarray(test.freq_std, float), FLOOR * np.abs(test.freq))
    ss = np.asarray(test.shape_std, float)
    ss = np.maximum(np.where(np.isfinite(ss) & (ss > 0), ss, 0.0), FLOOR * np.abs(test.shapes).max(axis=0)[None, :])
    return 1.0 / fs, 1.0 / ss


def _paired(pm_w, q, test):
    """(modes of ``pm_w`` at q, the pairing with ``test``'s modes, the sensor rows)."""
    modes, idx, pr = paired_model_modes(pm_w, test, q, test.n_modes + 4)
    return modes, pr, idx


def _shape_scale(m, y, w):
    """(den, a): the weighted least-squares scale a of model shape m onto measured y (weights
    w), and its denominator sum (w m)^2 (a = 0 when it is 0)."""
    den = float(np.sum((w * m) ** 2))
    return den, (float(np.sum(w * w * m * y)) / den if den > 0 else 0.0)


def _whitened(f, phi, test, wts):
    """The whitened residual of model frequencies ``f`` and sensor shapes ``phi`` (paired)."""
    wf, ws = wts
    out = [(f - test.freq) * wf]
    for i in range(test.n_modes):
        m, y, w = phi[:, i], test.shapes[:, i], ws[:, i]
        out.append(w * (y - _shape_scale(m, y, w)[1] * m))
    r = np.concatenate(out)
    return r if np.all(np.isfinite(r)) else np.full_like(r, np.inf)


def residual(pm_w, q, test, wts):
    """The whitened residual of the working model ``pm_w`` at ``q`` against ``test`` (weights
    ``wts``): frequencies, then each mode's shape residual with the model's shape scaled to the
    measured one by weighted least squares; chi2 is its squared norm."""
    modes, pr, idx = _paired(pm_w, q, test)
    return _whitened(modes.freq[pr.fe], modes.phi[np.ix_(idx, pr.fe)], test, wts)


def residual_jacobian(pm_w, q, test, wts, act, paired=None):
    """(residual, its Jacobian in q[act]) of ``residual``, from the modes' exact derivatives
    (``cre_nlp.model.sensitivity``: dlam from the Rayleigh quotient, dphi by Nelson's method), the
    pairing held and the shape scale's own derivative included.  A Jacobian that is not
    finite (near-repeated modes) is None.  ``paired``: ``_paired(pm_w, q, test)`` if known."""
    modes, pr, idx = paired or _paired(pm_w, q, test)
    f, phi = modes.freq[pr.fe], modes.phi[np.ix_(idx, pr.fe)]
    r = _whitened(f, phi, test, wts)
    if not np.all(np.isfinite(r)):
        return r, None
    K, M = pm_w.K(q), pm_w.M(q)
    act = tuple(int(j) for j in act)
    dK, dM = pm_w.memo(("derivative_matrices", act), lambda: derivative_matrices(pm_w, act))
    wf, ws = wts
    nq, m = test.n_modes, len(idx)
    J = np.empty((r.size, len(act)))
    for i in range(nq):
        k = pr.fe[i]
        dlam, dphi = mode_derivatives(K, M, modes.lam[k], modes.phi[:, k], dK, dM)
        J[i] = wf[i] * dlam / (2.0 * (2.0 * np.pi) ** 2 * f[i])
        mi, y, w = phi[:, i], test.shapes[:, i], ws[:, i]
        dm = dphi[idx]
        den, a = _shape_scale(mi, y, w)
        da = ((w * w * y) @ dm - 2.0 * a * ((w * w * mi) @ dm)) / den if den > 0 else np.zeros(len(act))
        J[nq + i * m: nq + (i + 1) * m] = -w[:, None] * (np.outer(mi, da) + a * dm)
    return r, (J if np.all(np.isfinite(J)) else None)


def residual_at(pm, test, p, active, refs, wts):
    w = working(pm, active, refs)
    return residual(w.model, w.p(p), test, wts)


def _grid(f):
    """A spring's factor rounded to the grid of working nominals."""
    return float(10.0 ** (round(math.log10(max(f, 1e-300)) * STEPS_PER_DECADE) / STEPS_PER_DECADE))


def with_candidate(pm, p, active, refs, s):
    """(p, active, refs) with candidate ``s`` at its 1-D optimum."""
    par = pm.parameters[s.index]
    q = np.array(p, float)
    q[s.index] = s.factor_alone - 1.0
    refs2 = dict(refs)
    if par.hyp.is_spring:
        refs2[s.index] = _grid(s.factor_alone)
    return q, tuple(active) + (s.index,), refs2


def candidate_lr(pm, test, p, active, refs, s, wts, base=None, point=False):
    """The likelihood ratio of candidate ``s``, linearized along its CRE direction: with r0 the
    residual at (p, active, refs) (``base``, if known) and r1 with the candidate at its CRE
    optimum, the chi2 removed by the best point of the line r0 + t (r1 - r0):
    (r0 . d)^2 / (d . d), d = r1 - r0 -- never negative, about chi-square(1) on noise alone.
    ``point``: the chi2 removed at the CRE optimum itself, |r0|^2 - |r1|^2 (at most the line's:
    what the stage's correction, which moves there, gains)."""
    r0 = residual_at(pm, test, p, active, refs, wts) if base is None else base
    q, on, refs2 = with_candidate(pm, p, active, refs, s)
    r1 = residual_at(pm, test, q, on, refs2, wts)
    if point:
        return float(r0 @ r0 - r1 @ r1)
    d = r1 - r0
    dd = float(d @ d)
    if not (np.isfinite(dd) and dd > 0):
        return 0.0
    return float((r0 @ d) ** 2 / dd)


def alternative_margin(level):
    """The chi2 within which another candidate's maximum-likelihood fit is reported as one the
    data cannot tell from the pick: z^2 with z the normal (1 - ``level``) quantile (5.41 at 1 %).
    Linearized, with s the distance (in std) between two candidates' predictions, the truth's
    chi2 exceeds the other's by -s^2 + 2 s Z (Z standard normal); that exceeds z^2 with
    probability at most ``level``, reached at s = z.  The truth is left out of the reported set
    at most at ``level`` per candidate that fits better than it."""
    return float(ndtri(1.0 - level) ** 2)


def statistics(pm, test, p, scores, wts, top=TOP):
    """(chi2 of the model at p, the largest likelihood ratio of the ``top`` best-ranked candidates ``scores``)."""
    r0 = residual_at(pm, test, p, (), {}, wts)
    lrs = [candidate_lr(pm, test, p, (), {}, s, wts, r0) for s in scores[:top]]
    return float(r0 @ r0), (max(lrs) if lrs else 0.0)


#: the most residual evaluations of one fit of ``refine``, and its relative tolerances
REFINE_EVALUATIONS = 200
REFINE_TOL = 1e-10


def refine(pm, test, p, active, refs, wts, bounds):
    """The maximum-likelihood values of the free parameters ``active`` under the stated noise,
    from the CRE correction's p: a bounded least-squares fit of the whitened residual (scipy's
    trust-region reflective method, exact Jacobian from the modes' derivatives, factor bounds
    ``bounds`` kept).  Returns (p, chi2 before, chi2 after).  The CRE localizes and gives the
    start; the statistical estimate is the one the modal data and their std support best, whose
    std is the Cramer-Rao bound (``uncertainty.crb``).  When the fit from the CRE's start ends
    above the model with the free factors at their nominal values (the CRE's optimum can lie in
    another basin of the chi2 -- real data whose shapes dominate the CRE), the fit from there
    is taken if it ends lower: a maximum-likelihood fit never ends worse than the nominal model."""
    w = working(pm, active, refs)
    act = np.asarray(w.indices(active), dtype=np.int64)
    lo, hi = np.asarray(w.bounds(bounds), float)[act].T
    q0 = np.array(w.p(p), float)
    r0 = residual(w.model, q0, test, wts)
    c0 = float(r0 @ r0)
    if not np.isfinite(c0) or act.size == 0:
        return np.array(p, float), c0, c0
    q, c = _fit(w.model, test, wts, q0, c0, act, lo, hi)
    factor = np.array([pm.parameters[j].hyp.is_factor for j in active], dtype=bool)
    if factor.any():
        qn = q.copy()
        qn[act[factor]] = np.clip(1.0, lo[factor], hi[factor]) - 1.0
        rn = residual(w.model, qn, test, wts)
        cn = float(rn @ rn)
        if np.isfinite(cn) and cn < c:
            qb, cb = _fit(w.model, test, wts, qn, cn, act, lo, hi)
            if cb < c:
                q, c = qb, cb
    return w.full(q, p), c0, c


def _fit(pm_w, test, wts, q, c, act, lo, hi):
    """(q, chi2) of the bounded least-squares fit of the whitened residual of ``pm_w`` in the
    components ``act`` from ``q`` (chi2 ``c`` there), factors 1 + q kept in [lo, hi]; never
    worse than the start."""
    free = lo < hi
    if not free.any():
        return q, c
    idx, lo_f, hi_f = act[free], lo[free], hi[free]
    last = {}

    def at(x):
        qq = q.copy()
        qq[idx] = x - 1.0
        return qq

    def fun(x):
        key = x.tobytes()
        if key not in last:
            last.clear()
            paired = _paired(pm_w, at(x), test)
            modes, pr, sidx = paired
            last[key] = (_whitened(modes.freq[pr.fe], modes.phi[np.ix_(sidx, pr.fe)], test, wts), paired, None)
        return last[key][0]

    def jac(x):
        fun(x)
        key = x.tobytes()
        r, paired, J = last[key]
        if J is None:
            r, J = residual_jacobian(pm_w, at(x), test, wts, idx, paired)
            if J is None:  # near-repeated modes: central differences
                J = _fd_jacobian(lambda z: residual(pm_w, at(z), test, wts), x, lo_f, hi_f)
            last[key] = (r, paired, J)
        return J

    x0 = np.clip(1.0 + q[idx], lo_f, hi_f)
    if not np.all(np.isfinite(fun(x0))):
        return q, c
    sol = least_squares(fun, x0, jac=jac, bounds=(lo_f, hi_f), method="trf", x_scale=1.0, ftol=REFINE_TOL,
                        xtol=REFINE_TOL, gtol=REFINE_TOL, max_nfev=REFINE_EVALUATIONS)
    r = fun(sol.x)
    cs = float(r @ r)
    if np.isfinite(cs) and cs < c:
        return at(sol.x), cs
    return q, c


def _fd_jacobian(fun, x, lo, hi):
    """Central-difference Jacobian of ``fun`` at x (one-sided at a bound)."""
    cols = []
    for k in range(len(x)):
        h = 1e-6 * max(1.0, abs(x[k]))
        xp, xm = x.copy(), x.copy()
        xp[k] = min(x[k] + h, hi[k])
        xm[k] = max(x[k] - h, lo[k])
        cols.append((fun(xp) - fun(xm)) / (xp[k] - xm[k]))
    return np.array(cols).T
