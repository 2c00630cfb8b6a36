"""The smallest detectable change of each hypothesis, in its own unit.

A hypothesis is detected at the stated power once the change it makes in the
whitened data reaches the noncentrality ``lam*`` (``power.needed_noncentrality``).
Its change is searched along its own parameter with the modes of the changed
model (``ritz.Curve``), from the first-order estimate sqrt(lam*) / |d_j|:

* a factor (element, group, substructure): the increase 1 + delta (a factor
  1.3 for 0.3) and, apart, the decrease 1 - delta;
* a point mass: the mass m (kg) added at its node;
* a support or hinge spring (nominally rigid): the stiffness k (N/m or N m/rad)
  at or below which the softened support or joint is detected;
* a spring to ground (nominally absent): the stiffness k at or above which it is.

``relative`` puts them on one scale to rank the blind spots: delta for a factor (the smaller
of its increase and decrease),
m over the structure's mass, the DOF's own diagonal stiffness over k for a
spring that softens, k over it for one added; inf when no change in the kind's
range is detected (``undetectable``).
"""
from __future__ import annotations

import functools
import math

import numpy as np

from cre_nlp.hypotheses.frame import RIGID
from cre_nlp.hypotheses.kinds import kind_of
from cre_nlp.planning.ritz import BLOCK

#: the largest factor increase searched (a factor of 1 + FACTOR_MAX)
FACTOR_MAX = 9.0
#: the smallest change searched (a factor's, or p of a point mass or a spring to ground)
SMALLEST = 1e-6
#: the largest point mass searched, in structure masses
MASS_MAX = 10.0
#: the softest spring searched, relative to its nominal (rigid) stiffness
SPRING_MIN = 1e-14
#: the stiffest spring to ground searched, in units of its scale
GROUND_MAX = 1e8
#: bisection steps in log p (the widest range, 1e-14 .. 1, to a relative 0.8 %; a factor to 0.4 %)
STEPS = 12


def searches(pars):
    """Per parameter, the searches of its detectable change: [(column, which, a, b, lo, hi)] with
    p = a exp(x) + b for x in [lo, hi]; ``which`` "up" (the change, rising in x), "down" (a
    factor's decrease, rising in x) or "soft" (a spring softened, falling in x)."""
    out = []
    for col, par in enumerate(pars):
        k = kind_of(par)
        if k.is_factor:
            out.append((col, "up", 1.0, 0.0, math.log(SMALLEST), math.log(FACTOR_MAX)))
            out.append((col, "down", -1.0, 0.0, math.log(SMALLEST), math.log(1.0 - 1e-6)))
        elif k.name == "point_mass":
            out.append((col, "up", 1.0, 0.0, math.log(SMALLEST), math.log(MASS_MAX / 0.05)))
        elif k.is_spring:
            out.append((col, "soft", 1.0, -1.0, math.log(SPRING_MIN), 0.0))
        else:
            out.append((col, "up", 1.0, 0.0, math.log(SMALLEST), math.log(GROUND_MAX)))
    return out


def solve(batch_of, cols, rows, lam_star, S, f0, m0, noise):
    """{(column, which): p at the detectable change, or None} for the searches ``rows``
    (``searches``) of the hypothesis columns ``cols``, by bisection in lockstep over each block
    (``batch_of(parameter indices)`` -> ``ritz.Batch``)."""
    out = {}
    for a in range(0, len(rows), 2 * BLOCK):
        blk = rows[a:a + 2 * BLOCK]
        uniq = list(dict.fromkeys(r[0] for r in blk))
        where = {c: i for i, c in enumerate(uniq)}
        batch = batch_of([cols[c] for c in uniq])
        pick = np.array([where[r[0]] for r in blk])
        A = np.array([r[2] for r in blk])
        B = np.array([r[3] for r in blk])
        sgn = np.array([-1.0 if r[1] == "soft" else 1.0 for r in blk])
        lo = np.array([r[4] for r in blk])
        hi = np.array([r[5] for r in blk])

        g = functools.partial(_excess, batch, A, B, pick, lam_star, (S, f0, m0, noise))
        rising = sgn > 0
        never = g(np.where(rising, hi, lo)) < 0  # the largest change searched is not detected
        always = g(np.where(rising, lo, hi)) >= 0  # the smallest is
        x_lo, x_hi = lo.copy(), hi.copy()
        for _ in range(STEPS):
            mid = 0.5 * (x_lo + x_hi)
            det = g(mid) >= 0
            to_hi = det == rising  # rising and detected, or falling and missed: the answer is below mid
            x_hi = np.where(to_hi, mid, x_hi)
            x_lo = np.where(to_hi, x_lo, mid)
        x = np.where(rising, x_hi, x_lo)  # the detected end of the bracket
        x = np.where(always, np.where(rising, lo, hi), x)
        for i, r in enumerate(blk):
            out[(r[0], r[1])] = None if never[i] else float(A[i] * math.exp(x[i]) + B[i])
    return out


def _excess(batch, A, B, pick, lam_star, data, x):
    """lam - lam* of every search at x (a factor searched up and down: two passes, each
    hypothesis at most once per pass)."""
    lam = np.empty(len(x))
    for half in (A > 0, A < 0):
        if np.any(half):
            lam[half] = batch.noncentrality(A[half] * np.exp(x[half]) + B[half], *data, sel=pick[half])
    return lam - lam_star


def value_of(par, p):
    """The physical value of ``par`` at ``p`` (factor, kg, N/m, N m/rad), None for None."""
    return None if p is None else kind_of(par).value(par, p)


def change_of(par, p):
    """``detectable_change``: delta for a factor (relative), else the value (kg, N/m, N m/rad)."""
    if p is None:
        return None
    return float(p) if kind_of(par).is_factor else float(value_of(par, p))


def relative(par, p):
    """The detectable change on one scale across kinds (see the module); inf when undetectable."""
    if p is None:
        return math.inf
    k = kind_of(par)
    if k.is_factor:
        return abs(float(p))
    if k.name == "point_mass":
        return float(p) * 0.05  # scale = 5 % of the structure's mass
    if k.is_spring:
        return (1.0 / RIGID) / max(1.0 + float(p), 1e-300)
    return float(p)


def twins(D, names, detectable, cos_min=0.99, limit=50):
    """Pairs of detectable hypotheses whose whitened directions (columns of ``D``) are nearly
    parallel: [(a, b, |cos|)], largest first, at most ``limit``."""
    idx = np.flatnonzero(detectable)
    if idx.size < 2:
        return []
    U = D[:, idx]
    nrm = np.linalg.norm(U, axis=0)
    U = U / np.where(nrm > 0, nrm, 1.0)
    out = []
    for a in range(0, idx.size, 1024):
        C = np.abs(U[:, a:a + 1024].T @ U)
        ii, jj = np.nonzero(C > cos_min)
        for i, j in zip(ii, jj):
            if a + i < j:
                out.append((names[idx[a + i]], names[idx[j]], float(C[i, j])))
    out.sort(key=lambda t: -t[2])
    return out[:limit]
