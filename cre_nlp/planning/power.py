"""The noise test's thresholds before the test, and its power against one hypothesis.

``diagnose`` judges a model by two Monte Carlo tests at ``level`` / 2 each
(``decide.rules.LevelRule``): the model's chi2 in the stated std (whitened
frequency errors, then each mode's shape residual with the model's shape scaled
to the measured one) and the largest likelihood ratio of its best candidates.
Before the test, both null laws follow from the linearized data: with N the
whitened residual's degrees of freedom (n_modes frequencies plus n_sensors - 1
per mode, one taken by each mode's shape scale), chi2 is chi-square(N), its
threshold ``t_c`` = chi2.isf(alpha, N); a candidate's ratio is (u_j . z)^2 with
u_j its unit whitened direction and z the noise, so the threshold of the
largest, ``t_l``, is the (1 - alpha) quantile of max_j (u_j . z)^2 over the
candidates, drawn here (``lr_threshold``) with the candidates' own
correlations -- their multiplicity is in it.

A hypothesis at noncentrality lam (the squared whitened norm of the change it
makes in the data, after the shape scales) gives, with g ~ N(0, 1) along its
direction and Q ~ chi-square(N - 1) across it, LR = (g + sqrt(lam))^2 and
chi2 = LR + Q; the test does not detect it when both stay below their
thresholds:

    P(missed) = E_g[ 1{(g + sqrt lam)^2 <= t_l} F_{N-1}(t_c - (g + sqrt lam)^2) ],

and the smallest detectable change is the one whose lam gives P(missed) = 1 -
power (``needed_noncentrality``).  The other candidates' ratios, which can
only add detections, are left out: the prediction errs on the safe side.
"""
from __future__ import annotations

import numpy as np
from scipy import optimize, stats

#: noise draws of the largest likelihood ratio's null law (``lr_threshold``)
LR_DRAWS = 4000
#: candidates' directions per block of the draws (memory)
LR_BLOCK = 2048
#: the grid of g (std) of the power integral
_G = np.linspace(-9.0, 9.0, 3601)
_PHI = stats.norm.pdf(_G) * (_G[1] - _G[0])


def chi2_threshold(dof: int, alpha: float) -> float:
    """The model's chi2 exceeds this with probability ``alpha`` on noise alone."""
    return float(stats.chi2.isf(alpha, dof))


def lr_threshold(U: np.ndarray, alpha: float, draws: int = LR_DRAWS, seed: int = 0) -> float:
    """The (1 - ``alpha``) quantile of max_j (u_j . z)^2 for z ~ N(0, I) and the unit columns
    ``U`` (rows: whitened residual, columns: candidates), by ``draws`` seeded draws in the
    columns' span (a QR of ``U``: the draws need only its rank's dimensions)."""
    U = np.asarray(U, float)
    if U.shape[1] == 0:
        return float(stats.chi2.isf(alpha, 1))
    if U.shape[0] > U.shape[1]:
        _, R = np.linalg.qr(U, mode="reduced")
    else:
        R = U
    rng = np.random.default_rng(seed)
    best = np.zeros(draws)
    for a in range(0, draws, LR_BLOCK):
        b = min(a + LR_BLOCK, draws)
        Z = rng.standard_normal((b - a, R.shape[0]))
        best[a:b] = np.max((Z @ R) ** 2, axis=1)
    return float(np.quantile(best, 1.0 - alpha))


def missed(lam: float, t_c: float, t_l: float, dof: int) -> float:
    """The chance that the noise test misses a change of noncentrality ``lam``."""
    x = (_G + np.sqrt(max(lam, 0.0))) ** 2
    inside = x <= t_l
    cdf = stats.chi2.cdf(np.maximum(t_c - x, 0.0), max(dof - 1, 1)) if dof > 1 else (x <= t_c).astype(float)
    return float(np.sum(_PHI * inside * cdf))


def needed_noncentrality(power: float, t_c: float, t_l: float, dof: int) -> float:
    """The noncentrality at which the noise test detects a change with probability ``power``."""
    target = 1.0 - power
    def f(lam):
        return missed(lam, t_c, t_l, dof) - target

    hi = max(t_l, 1.0)
    while f(hi) > 0:
        hi *= 2.0
    return float(optimize.brentq(f, 0.0, hi, xtol=1e-6, rtol=1e-8))
