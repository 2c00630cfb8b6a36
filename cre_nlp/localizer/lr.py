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
distributions are drawn by ``noise.null_draws``.
"""
from __future__ import annotations

import math
import warnings

import numpy as np

from ..testdata import PairingWarning, pair_modes
from .working import working

#: the best-ranked candidates (by the CRE they remove) whose likelihood ratio is computed
TOP = 3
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


def residual(pm_w, q, test, wts):
    """The whitened residual of the working model ``pm_w`` at ``q`` against ``test`` (weights
    ``wts``): frequencies, then each mode's shape residual with the model's shape scaled to the
    measured one by weighted least squares; chi2 is its squared norm."""
    n_mass = int(np.count_nonzero(abs(pm_w.M0).sum(axis=0)))
    modes = pm_w.modes(min(test.n_modes + 4, n_mass, pm_w.n_dofs), p=q)
    idx = pm_w.sensor_index(test.sensors, test.source)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PairingWarning)
        pr = pair_modes(test.shapes, modes.phi[idx, :], warn=False)
    f, phi = modes.freq[pr.fe], modes.phi[np.ix_(idx, pr.fe)]
    wf, ws = wts
    out = [(f - test.freq) * wf]
    for i in range(test.n_modes):
        m, y, w = phi[:, i], test.shapes[:, i], ws[:, i]
        den = float(np.sum((w * m) ** 2))
        a = float(np.sum(w * w * m * y)) / den if den > 0 else 0.0
        out.append(w * (y - a * m))
    r = np.concatenate(out)
    return r if np.all(np.isfinite(r)) else np.full_like(r, np.inf)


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


def statistics(pm, test, p, scores, wts, top=TOP):
    """(chi2 of the model at p, the largest likelihood ratio of the ``top`` best-ranked candidates ``scores``)."""
    r0 = residual_at(pm, test, p, (), {}, wts)
    lrs = [candidate_lr(pm, test, p, (), {}, s, wts, r0) for s in scores[:top]]
    return float(r0 @ r0), (max(lrs) if lrs else 0.0)


#: Levenberg-Marquardt iterations of ``refine`` at most, and its relative chi2 tolerance
REFINE_ITERATIONS = 20
REFINE_TOL = 1e-10


def refine(pm, test, p, active, refs, wts, bounds):
    """The maximum-likelihood values of the free parameters ``active`` under the stated noise,
    from the CRE correction's p: Levenberg-Marquardt on the whitened residual (finite-difference
    Jacobian in the working model's parameters, factor bounds ``bounds`` kept).  Returns
    (p, chi2 before, chi2 after).  The CRE localizes and gives the start; the statistical
    estimate is the one the modal data and their std support best, whose std is the
    Cramer-Rao bound (``uncertainty.crb``).  When the fit from the CRE's start ends above the
    model with the free factors at their nominal values (the CRE's optimum can lie in another
    basin of the chi2 -- real data whose shapes dominate the CRE), the fit from there is
    taken if it ends lower: a maximum-likelihood fit never ends worse than the nominal model."""
    w = working(pm, active, refs)
    act = np.asarray(w.indices(active), dtype=np.int64)
    lo, hi = np.asarray(w.bounds(bounds), float)[act].T
    q0 = np.array(w.p(p), float)

    def res(qq):
        return residual(w.model, qq, test, wts)

    r0 = res(q0)
    c0 = float(r0 @ r0)
    if not np.isfinite(c0) or act.size == 0:
        return np.array(p, float), c0, c0
    q, c = _levenberg_marquardt(res, q0, r0, act, lo, hi)
    factor = np.array([pm.parameters[j].hyp.is_factor for j in active], dtype=bool)
    if factor.any():
        qn = q.copy()
        qn[act[factor]] = np.clip(1.0, lo[factor], hi[factor]) - 1.0
        rn = res(qn)
        cn = float(rn @ rn)
        if np.isfinite(cn) and cn < c:
            qb, cb = _levenberg_marquardt(res, qn, rn, act, lo, hi)
            if cb < c:
                q, c = qb, cb
    return w.full(q, p), c0, c


def _levenberg_marquardt(res, q, r, act, lo, hi):
    """(q, chi2) of Levenberg-Marquardt on ``res`` in the components ``act`` from ``q``
    (residual ``r`` there), factors kept in [lo, hi]."""
    c = float(r @ r)
    mu = 1e-3
    done = False
    for _ in range(REFINE_ITERATIONS):
        J = np.empty((r.size, act.size))
        for k, j in enumerate(act):
            h = 1e-6 * max(1.0, abs(1.0 + q[j]))
            qq = q.copy()
            qq[j] += h
            J[:, k] = (res(qq) - r) / h
        g, H = J.T @ r, J.T @ J
        improved = False
        for _ in range(8):
            step = np.linalg.solve(H + mu * np.diag(np.diag(H) + 1e-12), -g)
            qt = q.copy()
            qt[act] = np.clip(1.0 + q[act] + step, lo, hi) - 1.0
            rt = res(qt)
            ct = float(rt @ rt)
            if np.isfinite(ct) and ct < c:
                improved, mu = True, max(mu / 3.0, 1e-9)
                done = c - ct <= REFINE_TOL * max(c, 1.0)
                q, r, c = qt, rt, ct
                break
            mu *= 4.0
        if not improved or done:
            break
    return q, c
