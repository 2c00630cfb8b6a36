"""Sparse selection of the parameters a stage frees (``Staged(selection="sparse")``).

The greedy selection (strategy.select_candidates) frees, one at a time, the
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
strategy.noise_floor): pure noise would free nothing, to first order.  A
parameter is then pruned if the refit without it loses less than alpha^2/2
of the stage's E^2, what noise alone gives the best single parameter.

Why a penalty is needed even on exact data: when I and A of every element
are candidates, a common factor on all of them scales K and M together and
changes no eigenvalue or shape, so the unpenalized fit over all candidates
has an exact null direction (we measured the truss fit landing on truth
x 0.94).  The L1 term picks the sparsest point on that line.

Derivatives are exact and cheap.  With A_i(p) the KKT matrix of mode i
(localize.py), b_i its right-hand side and x_i = A_i^-1 b_i = (u_i, w_i):

    E_i^2 = c um_i^T K_r um_i - b_i^T x_i
    dE_i^2/dp_j = x_i^T dA_j x_i
    d2E_i^2/dp_j dp_k = -2 (dA_j x_i)^T A_i^-1 (dA_k x_i)

(A is affine in p), so the Hessian over all candidates costs one solve of
A_i with as many right-hand sides as candidates, per mode (done in the
model's modal basis below DENSE_KKT DOFs, see EliminatedCRE).

Measured (noise-free, HYPOTHETICAL truss of cases/garteur_truss.py, 156
candidates): the greedy selection takes A_9, A_11 for A_7, A_8 and misses
Table 1; this selection frees exactly Table 1's 11 parameters in one stage
(L1 fit 56 Newton iterations, refit 6, 111 KKT solves of all modes, 2.6-6 s
here), the NLP confirms them (3 IPOPT iterations, about 1 s).  The cantilever's I_2 x 0.7 with A_13 x 1.4, where the greedy
selection ends on three wrong parameters, is found exactly.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.linalg import lapack

from .localize import normalise_shapes
from .testdata import TestData, pair_modes

#: DOFs up to which the KKT systems are factorized densely (sparse LU above)
DENSE_KKT = 400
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
#: IPOPT options of the stage's NLP when it starts from the sparse refit (close to its solution):
#: the default barrier start mu_init = 0.1 cost 33-49 iterations on the exact truss, 1e-6 cost 3-6
IPOPT_WARM = {"mu_init": 1e-6}
#: exact data: the L1 weight (relative to the stage's E^2); small, it only breaks ties
ALPHA_EXACT = 1e-5


class EliminatedCRE:
    """E^2(p) = sum_i E_i^2 (eq. 12 at the localization optimum, eq. 16) with
    exact gradient and Hessian over a subset of parameters; K_r = G fixed (the
    stage's), as in ``localize.objective_at``.

    Up to DENSE_KKT DOFs the KKT systems are solved in the K-orthonormal modal
    basis of the model at p (M Phi = K Phi diag(mu), Phi^T K Phi = I; M may be
    singular): there A_i becomes [[c F^T G F, D_i], [D_i, -I]] with
    D_i = I - lam_i diag(mu) and F = Pi Phi, so each mode costs one Cholesky of
    S_i = c F^T G F + D_i^2 (n x n) instead of an LU of the 2n x 2n KKT matrix,
    and the Hessian's right-hand sides dA_j x_i, local to parameter j's DOFs,
    are projected sparsely.  Above, sparse LU of the KKT matrix per mode.
    """

    def __init__(self, pm, test, r, idx, G):
        self.pm = pm
        self.c = r / (1 - r)
        self.idx = np.asarray(idx)
        self.G = np.asarray(G)
        self.um = normalise_shapes(test.shapes, self.G)
        self.lam = np.asarray(test.lam, float)
        self.Gum = self.G @ self.um
        self.n = pm.n_dofs
        self.modal = self.n <= DENSE_KKT
        self._ops = {}
        self._last = None
        self.evaluations = 0  # KKT solves of all modes
        m = len(self.idx)
        Pt = sp.csc_matrix((np.ones(m), (self.idx, np.arange(m))), shape=(self.n, m))
        self._A11 = (Pt @ sp.csc_matrix(self.c * self.G) @ Pt.T).tocsc()

    def _operators(self, subset):
        """For the subset: the (DOF, parameter) pairs where dK_j, dM_j have rows, and the
        sparse maps from X to the values (dK_j X)[pair], (dM_j X)[pair]."""
        key = tuple(subset)
        ops = self._ops.get(key)
        if ops is None:
            n, ns = self.n, len(subset)
            where = -np.ones(self.pm.n_params, dtype=np.int64)
            where[np.asarray(subset, dtype=np.int64)] = np.arange(ns)
            parts = []
            for which in ("K", "M"):
                t = self.pm.triplets(which)
                keep = where[t.owner] >= 0
                parts.append((where[t.owner[keep]], t.rows[keep], t.cols[keep], t.vals[keep]))
            pair_keys = np.unique(np.concatenate([o * n + r for o, r, _, _ in parts]))
            maps = []
            for o, r, c, v in parts:  # value at pair k = sum over triplets (o, r, c, v) of v X[c]
                k = np.searchsorted(pair_keys, o * n + r)
                maps.append(sp.csr_matrix((v, (k, c)), shape=(len(pair_keys), n)))
            cols = pair_keys // n  # parameter (position in subset) of each pair
            rows = pair_keys % n  # DOF of each pair
            order = np.argsort(cols, kind="stable")
            assert np.all(order == np.arange(len(order)))  # keys sorted by parameter already
            indptr = np.searchsorted(cols, np.arange(ns + 1))
            ops = (maps[0], maps[1], rows, cols, indptr)
            if len(self._ops) > 64:
                self._ops.clear()
            self._ops[key] = ops
        return ops

    # ----------------------------------------------------------- solves
    def _solve_modal(self, K, M):
        n, c = self.n, self.c
        mu, Phi = sla.eigh(M.toarray(), K.toarray(), driver="gvd", check_finite=False)
        F = Phi[self.idx, :]
        C = c * (F.T @ self.G @ F)
        rhs = c * (F.T @ self.Gum)  # Phi^T b_i for every mode
        Ahat = np.empty((n, len(self.lam)))
        facs = []
        f = 0.0
        for i, lam in enumerate(self.lam):
            dz = 1.0 - lam * mu
            S = C.copy()
            S[np.diag_indices(n)] += dz**2
            Lc, info = lapack.dpotrf(S, lower=1)
            if info != 0:
                raise np.linalg.LinAlgError(f"CRE elimination: S of mode {i + 1} is not positive definite")
            a = lapack.dpotrs(Lc, rhs[:, i], lower=1)[0]
            b = dz * a
            res = F @ a - self.um[:, i]
            f += float(b @ b + c * res @ (self.G @ res))
            Ahat[:, i] = a
            facs.append((Lc, dz))
        U = Phi @ Ahat
        Bhat = np.stack([dz for _, dz in facs], axis=1) * Ahat
        W = Phi @ Bhat
        return f, ("modal", Phi, facs), np.vstack([U, W])

    def _solve_sparse(self, K, M):
        n, c = self.n, self.c
        facs, X = [], np.empty((2 * n, len(self.lam)))
        f = 0.0
        for i, lam in enumerate(self.lam):
            b = np.zeros(2 * n)
            b[self.idx] = c * self.Gum[:, i]
            Z = (K - lam * M).tocsc()
            A = sp.bmat([[self._A11, Z], [Z, -K]], format="csc")
            A.sort_indices()
            fac = spla.splu(A, permc_spec="COLAMD")
            x = fac.solve(b)
            u, w = x[:n], x[n:]
            res = u[self.idx] - self.um[:, i]
            f += float(w @ (K @ w) + c * res @ (self.G @ res))
            facs.append(fac)
            X[:, i] = x
        return f, ("sparse", facs), X

    def _solved(self, p):
        """The KKT solution at p, reusing the last one (a line search's accepted trial is evaluated next)."""
        key = np.asarray(p, float).tobytes()
        if self._last is None or self._last[0] != key:
            self.evaluations += 1
            K, M = self.pm.K(p), self.pm.M(p)
            self._last = (key, *(self._solve_modal(K, M) if self.modal else self._solve_sparse(K, M)))
        return self._last[1:]

    def value(self, p):
        return self._solved(p)[0]

    def evaluate(self, p, subset, hessian=True):
        """(E^2, gradient, Hessian or None) at p with respect to p[subset]."""
        subset = np.asarray(subset, dtype=np.int64)
        n, ns = self.n, len(subset)
        f, fac, X = self._solved(p)
        if ns == 0:
            return f, np.zeros(0), (np.zeros((0, 0)) if hessian else None)
        mapK, mapM, rows, cols, indptr = self._operators(subset)
        U, W = X[:n], X[n:]
        KU, KW, MU, MW = mapK @ U, mapK @ W, mapM @ U, mapM @ W  # (n_pairs, q)
        g = np.zeros(ns)
        H = np.zeros((ns, ns))
        for i, lam in enumerate(self.lam):
            # dA_j x = [dZ_j w ; dZ_j u - dK_j w],  dZ_j = dK_j - lam dM_j, on parameter j's DOFs
            top = KW[:, i] - lam * MW[:, i]
            bot = KU[:, i] - lam * MU[:, i] - KW[:, i]
            g += np.bincount(cols, weights=top * U[rows, i] + bot * W[rows, i], minlength=ns)
            if not hessian:
                continue
            if fac[0] == "modal":
                Phi, (Lc, dz) = fac[1], fac[2][i]
                # Phi^T [top | bot] as (ns x n): sparse (pairs -> parameters) times Phi's rows
                Qt = sp.csr_matrix((top, rows, indptr), shape=(ns, n))
                Qb = sp.csr_matrix((bot, rows, indptr), shape=(ns, n))
                B1 = np.asarray((Qt @ Phi).T)
                B2 = np.asarray((Qb @ Phi).T)
                Y = sla.solve_triangular(Lc, B1 + dz[:, None] * B2, lower=True, check_finite=False)
                H -= 2.0 * (Y.T @ Y - B2.T @ B2)
            else:
                B = np.zeros((2 * n, ns))
                B[rows, cols] = top
                B[n + rows, cols] = bot
                H -= 2.0 * (B.T @ fac[1][i].solve(B))
        return f, g, (0.5 * (H + H.T) if hessian else None)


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
            fn = E.value(pn)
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


def own_modes(pm, test, p, idx):
    """The model's own modes at p paired to the test: (frequencies, shapes at the sensors)."""
    n_mass = int(np.count_nonzero(abs(pm.M0).sum(axis=0)))
    modes = pm.modes(min(test.n_modes + 4, n_mass), p=p)
    pr = pair_modes(test.shapes, modes.phi[idx, :], warn=False)
    return modes.freq[pr.fe], modes.phi[np.ix_(idx, pr.fe)]


def fisher_weights(pm, test, r, p, idx, G, candidates, scale):
    """w_j = sqrt(H_jj / scale) with H the Hessian of E^2 at p for data that
    are the model's own modes at p (a zero-residual point, so H >= 0): the
    data's sensitivity to p_j.  With these weights, (alpha w_j)^2 / 2 is
    (to second order) the share of the CRE that freeing p_j alone removes
    when its gradient just reaches the L1 threshold."""
    f, s = own_modes(pm, test, p, idx)
    exact = TestData(test.sensors, f, s, source="model's own modes")
    _, _, H = EliminatedCRE(pm, exact, r, idx, G).evaluate(p, candidates)
    w = np.sqrt(np.maximum(np.diag(H), 0.0) / scale)
    pos = w[w > 0]
    return np.maximum(w, 1e-3 * (np.median(pos) if pos.size else 1.0))


def noise_gradients(pm, test, r, p, idx, G, candidates, draws=8, seed=0):
    """What the stated noise alone gives: the model's own modes at p perturbed
    with the test's std (as strategy.noise_floor); per draw, the gradient of
    E^2 over the candidates.  None if the test states no std."""
    if test.freq_std is None and test.shape_std is None:
        return None
    f_model, s_model = own_modes(pm, test, p, idx)
    rel_f = np.zeros(test.n_modes) if test.freq_std is None else test.freq_std / test.freq
    if test.shape_std is None:
        sd = np.zeros_like(test.shapes)
    else:
        sd = test.shape_std * (np.linalg.norm(s_model, axis=0) / np.linalg.norm(test.shapes, axis=0))[None, :]
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(draws):
        f = f_model * (1 + rel_f * rng.standard_normal(test.n_modes))
        s = s_model + sd * rng.standard_normal(s_model.shape)
        t = TestData(test.sensors, f, s, freq_std=test.freq_std, shape_std=sd, source="noise draw")
        out.append(EliminatedCRE(pm, t, r, idx, G).evaluate(p, candidates, hessian=False)[1])
    return np.asarray(out)


def _candidates(pm, L, active, allowed, limit=MAX_CANDIDATES):
    """The candidates fitted jointly: all allowed ones, or the top-ranked zones' when too many."""
    allowed = np.asarray(allowed, dtype=np.int64)
    if len(allowed) <= limit:
        return allowed
    pz = pm.param_zones()
    rank = np.empty(len(L.zone_names), dtype=np.int64)
    rank[L.ranking()] = np.arange(len(L.zone_names))
    order = sorted(allowed.tolist(), key=lambda j: rank[pz[j]] if pz[j] >= 0 else 10**9)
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


def quadratic_backward(H, x, threshold):
    """Backward elimination on the quadratic model f(x + d) = f + d^T H d / 2 at a
    minimum x (gradient 0): repeatedly fix at 0 the parameter whose removal (the
    others re-optimized) costs least, x_j^2 / (2 [H^-1]_jj), while that cost is
    below ``threshold``.  Returns (positions kept, total cost)."""
    keep = list(range(len(x)))
    x = np.array(x, float)
    total = 0.0
    while keep:
        Hs = H[np.ix_(keep, keep)]
        lam, V = np.linalg.eigh(Hs)
        lam = np.maximum(lam, 1e-12 * max(float(np.abs(lam).max()), 1e-300))
        Hi = (V / lam) @ V.T
        xs = x[keep]
        cost = 0.5 * xs**2 / np.diag(Hi)
        k = int(np.argmin(cost))
        if cost[k] >= threshold:
            break
        total += float(cost[k])
        x[keep] = xs - Hi[:, k] * (xs[k] / Hi[k, k])  # the others re-optimized, x_k -> 0
        keep.pop(k)
    return keep, total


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
    idx = L.sensor_idx
    E = EliminatedCRE(pm, test, L.r, idx, L.G)
    bounds = pm.factor_bounds(settings.bounds)
    p = np.asarray(p, float)
    f_start = E.value(p)
    scale = f_start
    allowed = np.arange(pm.n_params) if candidates is None else np.asarray(candidates, dtype=np.int64)
    cand = _candidates(pm, L, active, allowed)
    grads = noise_gradients(pm, test, L.r, p, idx, L.G, cand, settings.noise_floor_draws, settings.seed)
    if grads is None:
        # uniform weights: the fewest and smallest relative changes (the Fisher weights below
        # make insensitive parameters cheap, and on the exact truss the fit then took 20)
        w = np.ones(len(cand))
        alpha = ALPHA_EXACT
        target = f_start * (eps_tol / max(L.eps, 1e-300)) ** 2
        threshold = 0.0
        why = (f"exact data: a tie-breaking L1 weight; support pruned while the refit keeps E^2 below "
               f"(eps_tol / eps^q)^2 = {target / f_start:.1e} of the stage's")
    else:
        w = fisher_weights(pm, test, L.r, p, idx, L.G, cand, scale)
        # the L1 fit of pure noise on this model would free nothing (first order): alpha above
        # the noise's largest weighted gradient in NOISE_QUANTILE of the draws
        z = np.max(np.abs(grads) / scale / w[None, :], axis=1)
        alpha = float(np.quantile(z, NOISE_QUANTILE))
        target = 0.0
        threshold = 0.5 * alpha**2
        why = (f"noisy data: L1 weight above the largest weighted gradient that the stated noise alone gives "
               f"({100 * NOISE_QUANTILE:.0f}% quantile of {len(z)} draws); a parameter must be worth "
               f"{100 * threshold:.3g}% of the stage's E^2, what noise alone gives one parameter")
    base = p.copy()
    base[cand] = 0.0  # the penalty measures the change from the nominal model

    def done(S, q, fq, fx, pruned=()):
        removal = {}
        if S:
            removal = {int(j): float(c) / f_start for j, c in zip(S, removal_costs(E, q, S))}
        return SparseSelection(tuple(sorted(S)), q, f_start, fx, fq, alpha, why, removal, threshold,
                               tuple(pruned), len(cand), E.evaluations, time.perf_counter() - t0)

    if f_start <= target:
        return done([], p.copy(), f_start, f_start)
    # the penalty: changes from the nominal model, except for parameters freed in earlier
    # stages (their correction is accepted: moving them again is what costs)
    centre = np.where(np.isin(cand, list(active)), p[cand], 0.0)
    x, fx, _ = penalized_fit(E, p, cand, scale, alpha=alpha, weights=w, bounds=bounds, centre=centre)
    S = [int(j) for j in cand if abs(x[j]) > SUPPORT]
    start = base.copy()
    start[S] = x[S]
    q, fq, _ = penalized_fit(E, start, np.array(S, dtype=np.int64), scale, bounds=bounds,
                             max_iter=80 if grads is None else REFIT_ITER)
    say(f"    L1 fit of {len(cand)} candidates (alpha {alpha:.2e}): {len(S)} parameters, "
        f"E^2 {fx / f_start:.3g} of the stage's, {fq / f_start:.3g} refitted without the penalty")
    if not S:
        return done([], p.copy(), f_start, fx)
    # backward pruning, one parameter at a time (correlated parameters are each cheap to drop,
    # not all together), cheapest first by the quadratic model of the refit without it:
    # exact data: drop it if the refit without it still meets the target;
    # noisy data: drop it if the refit without it loses less than what noise alone gives one
    # parameter (at most PRUNE_TRIES refits: on noisy data the CRE is not convex and the
    # quadratic model is poor for factors far from 1, so each drop is checked by a refit)
    pruned = []
    tries = 0
    while len(S) > 1 and (grads is None or tries < PRUNE_TRIES):
        limit = max(target, fq)
        cost = removal_costs(E, q, S)
        accepted = False
        for k in np.argsort(cost):
            if grads is None and fq + cost[k] > 4.0 * limit:
                break  # the quadratic model says: needed (and so are the rest)
            if grads is not None and tries >= PRUNE_TRIES:
                break
            j = S[k]
            rest = [i for i in S if i != j]
            start = q.copy()
            start[j] = 0.0
            qq, fqq, _ = penalized_fit(E, start, np.array(rest, dtype=np.int64), scale, bounds=bounds,
                                       max_iter=80 if grads is None else REFIT_ITER)
            tries += 1
            ok = fqq <= limit * (1 + 1e-9) if grads is None else fqq - fq < threshold * f_start
            if ok:
                say(f"    pruned {pm.parameters[j].text}: the refit without it loses "
                    f"{100 * (fqq - fq) / f_start:.3g}% of the stage's E^2")
                S, q, fq = rest, qq, fqq
                pruned.append(j)
                accepted = True
                break
        if not accepted:
            break
    if grads is not None and len(S) == 1 and tries < PRUNE_TRIES:
        start = q.copy()
        start[S] = 0.0
        if (E.value(start) - fq) < threshold * f_start:
            return done([], p.copy(), f_start, fx, pruned + S)
    return done(S, q, fq, fx, pruned)


@dataclass(frozen=True)
class SparseStage:
    """What ``strategy.update`` needs from the sparse selection of one stage."""

    picked: tuple  # strategy.Selection records of the parameters new in this stage
    support: tuple  # parameters free in the stage's NLP (pm numbering), earlier ones included
    dropped: tuple  # earlier parameters the joint fit no longer needs (set back to 0)
    p: np.ndarray  # the warm start of the NLP: the refit on the support
    proceed: bool  # False: nothing to correct in this stage
    stop_reason: str
    detail: SparseSelection


def sparse_scale(pm, p, L):
    """The NLP's objective scale after a sparse selection: the modal energy
    sum_i (||u_i||_K^2 + ||v_i||_K^2) / 2 at the stage's start (the denominator
    of eps^q), so that the scaled objective is about (eps^q)^2.  Scaling by the
    stage's E^2 instead (the greedy path) made the NLP's Hessian 100-10000 x
    larger for small modifications: started at the refit (already optimal on
    exact data), IPOPT then needed Hessian regularization 1e-2 at every
    iteration and stalled at a dual infeasibility of 1e-8 (truss, I_70 x 0.7:
    16 iterations, 24 s CPU; with this scale 3 iterations, about 3 s)."""
    K = pm.K(p)
    return float(0.5 * (np.einsum("ij,ij->", L.U, K @ L.U) + np.einsum("ij,ij->", L.V, K @ L.V)))


def _working(pm, active):
    try:  # rigid spring extensions tied (strategy.working), when the model has any
        from .strategy import working
    except ImportError:
        return None
    w = working(pm, active)
    return None if w.model is pm else w


def sparse_stage(pm, test, L, p, active, settings, eps_tol, say=None):
    """One stage's selection by the sparse joint fit, in strategy.update's terms.

    ``L`` is the stage's localization (of the working model when ``pm`` has
    rigid spring extensions; spring extensions still rigid are not candidates
    here: their factor spans decades, an L1 weight on it means nothing)."""
    from .strategy import Selection

    say = say or (lambda s: None)
    p = np.asarray(p, float)
    w = _working(pm, active)
    keep = np.arange(pm.n_params) if w is None else np.asarray(w.keep_p)
    model = pm if w is None else w.model
    pos = {int(j): k for k, j in enumerate(keep)}
    allowed = [k for k, j in enumerate(keep) if not getattr(pm.parameters[j], "rebase", False) or j in active]
    act = [pos[j] for j in active if j in pos]
    sel = select_sparse(model, test, L, p[keep], act, settings, eps_tol, candidates=allowed, say=say)
    support = tuple(int(keep[k]) for k in sel.support)
    q = p.copy()
    q[keep] = sel.p
    new = [j for j in support if j not in active]
    dropped = tuple(j for j in active if j not in support)
    gain = 1.0 - sel.objective / sel.objective_start if sel.objective_start > 0 else 0.0
    zone_rank = np.empty(len(L.zone_names), dtype=int)
    zone_rank[L.ranking()] = np.arange(1, len(L.zone_names) + 1)
    share = L.zone_eps**2 / max(L.eps**2, 1e-300)
    pz = model.param_zones()
    picked = []
    for j in sorted(new, key=lambda j: -sel.removal.get(pos[j], 0.0)):
        k = pos[j]
        z = pz[k]
        rem = sel.removal.get(k, 0.0)
        reason = (f"in the sparse joint fit of {sel.candidates} candidates (L1 weight "
                  f"{sel.alpha:.2g}), refitted factor {1 + q[j]:.3f}; without it the refit's CRE "
                  f"would rise by about {100 * rem:.3g}% of the stage's")
        if z >= 0:
            reason += f"; its zone ranks {zone_rank[z]} in the error map with {100 * share[z]:.1f}% of eps^2"
        picked.append(Selection(index=int(j), key=pm.parameters[j].key, removal=rem, factor_alone=1.0 + q[j],
                                zone_rank=int(zone_rank[z]) if z >= 0 else -1,
                                zone_share=float(share[z]) if z >= 0 else 0.0, reason=reason))
    if not support:
        stop = ("nothing more can be explained: eps^q is below the data's accuracy"
                if sel.threshold == 0.0 else
                "nothing more can be explained: the sparse joint fit frees no parameter beyond what "
                "the stated noise alone would free")
        return SparseStage((), (), dropped, q, False, stop, sel)
    if not new and not dropped and gain < settings.min_gain:
        stop = (f"nothing more can be explained: the sparse joint fit keeps the same {len(support)} parameters "
                f"and removes {100 * gain:.1f}% more of the CRE (< {100 * settings.min_gain:.0f}%)")
        return SparseStage((), support, (), q, False, stop, sel)
    if gain < 0:
        stop = (f"nothing more can be explained: the sparse joint fit's support ({len(support)} parameters) "
                f"does not improve on the stage's parameters (its refit leaves E^2 {100 * -gain:.1f}% higher)")
        return SparseStage((), support, dropped, q, False, stop, sel)
    if gain < settings.min_gain:
        stop = (f"nothing more can be explained: the sparse joint fit removes {100 * gain:.1f}% of the CRE "
                f"(< {100 * settings.min_gain:.0f}%)")
        return SparseStage((), support, dropped, q, False, stop, sel)
    for j in dropped:
        say(f"  dropped {pm.parameters[j].text}: the joint fit no longer needs it")
    say(f"  sparse selection: {len(support)} parameters, refitted E^2 {sel.objective / sel.objective_start:.3g} "
        f"of the stage's ({sel.alpha_reason}); "
        f"{sel.evaluations} evaluations, {sel.seconds:.1f} s")
    return SparseStage(tuple(picked), support, dropped, q, True, "", sel)
