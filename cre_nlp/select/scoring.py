"""Candidate scoring: the CRE each parameter would remove if freed alone.

At the localization optimum the modified error of a mode has the closed form
(from eq. 15, as the paper's e^2 expression after it)

    E_i^2 = c um_i^T G (um_i - Pi u_i),      c = r/(1-r)

so only the measured part of u_i is needed.  Freeing parameter j by d
changes the KKT matrix A_i of mode i (``cre_nlp.localize.kkt``) by a low-rank term
supported on the parameter's DOFs e (both the u and the w blocks):

    dA_i = d U_e D_ij U_e^T,   D_ij = [[0, dK_j - lam_i dM_j], [dK_j - lam_i dM_j, -dK_j]]

and Woodbury's identity gives Pi u_i(d) from the one factorization of A_i
(the localization's, reused for every candidate and every trial d): with
Q = U_e^T A^-1 U_e, S = Pi A^-1 U_e,

    Pi u(d) = Pi u(0) - S (I + d D Q)^-1 d D x_e(0).

Only (G um)^T S is needed, and since A is symmetric and x(0) = A^-1 [c Pi^T G um; 0],
it is x_e(0)^T / c: no solve.  Q is the candidates' block of A^-1, taken from the
trailing factors of a factorization that orders their DOFs last
(``CRESystem.inverse_block``; by solves when A_i is already factorized).

Each trial costs a (2k x 2k) solve (k = rank of the parameter); the 1-D
minimization over d is a batched grid search on log(factor), refined by
Brent's method (``search_1d``).

Scorers share one interface: ``scorer(pm, test, L, p)`` with ``base`` (E_i^2
at p), ``objective(j, deltas)`` and ``best(j, bounds)``.  ``greedy.make_scorer``
chooses: the symmetric screener (``symmetric.py``) for stiffness-only PSD
parameters with a diagonal mass (substructure models: its cost does not grow
with the rank of dK_j the way the eigen-decomposition below does), else the
Woodbury screener.

All candidates are first ranked by the first-order (adjoint) decrease of the
CRE, ``first_order_gain``, and by the error map; only the leading ones are
screened exactly.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize_scalar

from cre_nlp.localize.error_map import localize
from cre_nlp.localize.kkt import CRESystem
from cre_nlp.localize.reduced import owner_slices, reduced_model


@dataclass(frozen=True)
class Selection:
    """A scored candidate (and, once picked, why)."""

    index: int
    key: tuple
    removal: float  # share of the stage objective removed when freed alone
    factor_alone: float  # its best factor when freed alone
    zone_rank: int  # rank (1 = worst) of its zone in the eps^q(s) map
    zone_share: float  # eps^q(s)^2 / (eps^q)^2 of its zone
    reason: str
    value_alone: float = float("nan")  # physical value at factor_alone (factor, kg, N/m, N m/rad)
    test_statistic: float = float("nan")  # its likelihood ratio (rule "level", ``lr``), if computed
    chi2: float = float("nan")  # chi2 of the maximum-likelihood fit with it freed (rule "level"), if computed
    #: the candidates the data cannot tell from it (``greedy.choose``): (index, value, chi2 above its own)
    alternatives: tuple = ()
    #: how it was picked (``greedy.choose``): "rank" (the best-ranked that passes), "fit" (the least chi2 of
    #: those that pass) or "rank: no consistent fit" (no fit was consistent with the data)
    chosen: str = "rank"


class ZoneMap:
    """The error map's ranks and shares, per zone and per parameter."""

    def __init__(self, pm, L):
        n = len(L.zone_names)
        self.rank = np.empty(n, dtype=int)
        self.rank[L.ranking()] = np.arange(1, n + 1)
        self.share = L.zone_eps**2 / max(L.eps**2, 1e-300)
        self.pz = pm.param_zones()
        self.members = pm.param_zone_members() if pm.groups else None

    def of(self, j):
        """(zone rank, zone share) of parameter j; (-1, 0) if its zone is not in the map.
        A group parameter: its best-ranked member's rank and the sum of its members' shares."""
        z = self.pz[j]
        if z >= 0:
            return int(self.rank[z]), float(self.share[z])
        if self.members is not None and len(self.members[j]):
            m = self.members[j]
            return int(self.rank[m].min()), float(self.share[m].sum())
        return -1, 0.0

    def order(self, cands):
        """``cands`` by their zone's rank (worst first)."""
        def rank(j):
            r = self.of(j)[0]
            return r if r >= 0 else 10**9
        return sorted(cands, key=rank)

    def record(self, pm, j, removal, factor, reason=""):
        rank, share = self.of(j)
        return Selection(index=int(j), key=pm.parameters[j].key, removal=float(removal), factor_alone=float(factor),
                         zone_rank=rank, zone_share=share, reason=reason,
                         value_alone=pm.parameters[j].value(factor - 1.0))


def local_blocks(pm, j):
    """(dofs, dK_loc, dM_loc) of parameter j, dense on its own DOFs."""
    parts = []
    for which in ("K", "M"):
        rows, cols, vals, starts = owner_slices(pm, which)
        a, b = starts[j], starts[j + 1]
        parts.append((rows[a:b], cols[a:b], vals[a:b]))
    dofs = np.unique(np.concatenate([np.concatenate([r, c]) for r, c, _ in parts]))
    out = []
    for r, c, v in parts:
        blk = np.zeros((len(dofs), len(dofs)))
        np.add.at(blk, (np.searchsorted(dofs, r), np.searchsorted(dofs, c)), v)
        out.append(blk)
    return dofs, out[0], out[1]


def first_order_gain(pm, L, lam, chunk=1 << 20):
    """dE^2/dp_j at L for every parameter, summed over modes (adjoint: the
    multiplier of K v = lam M u is w itself), triplet by triplet in chunks:
    dE^2/dp_j = sum_i w_i^T dK_j (w_i + 2 v_i) - 2 lam_i w_i^T dM_j u_i."""
    W = L.U - L.V
    X = W + 2 * L.V
    g = np.zeros(pm.n_params)
    for which, A, B, wts in (("K", W, X, None), ("M", W, L.U, -2 * np.asarray(lam))):
        t = pm.triplets(which)
        for a in range(0, t.vals.size, chunk):
            r, c = t.rows[a:a + chunk], t.cols[a:a + chunk]
            prod = A[r, :] * B[c, :]
            d = prod.sum(axis=1) if wts is None else prod @ wts
            g += np.bincount(t.owner[a:a + chunk], weights=t.vals[a:a + chunk] * d, minlength=pm.n_params)
    return g


def shortlist(pm, L, lam, cands, limit, zones=None):
    """At most ``limit`` of ``cands`` for the exact scores: half by |first-order gain|,
    half by the error map (all of them if few)."""
    if len(cands) <= limit:
        return list(cands)
    zones = zones or ZoneMap(pm, L)
    g = np.abs(first_order_gain(pm, L, lam))
    by_g = sorted(cands, key=lambda j: -g[j])[: limit // 2]
    return list(dict.fromkeys(by_g + zones.order(cands)[: limit // 2]))


#: the 1-D search's resolution on log(factor) (about 2e-5 relative in the factor)
SEARCH_XTOL = 2e-5
#: a lower bound of 0 (a member that may vanish): the log grid starts at this fraction of the
#: current factor, and the bound itself is one more trial
ZERO_FLOOR = 1e-3


def search_1d(objective, base, f0, bounds, points=13, xtol=SEARCH_XTOL):
    """(share removed, best factor) of a 1-D objective E^2(delta) over factors in ``bounds``:
    a grid of ``points`` on log(factor) (one batched call), then Brent's bounded minimization
    between the best grid point's neighbours to ``xtol`` on log(factor).  Trials that are
    not finite or negative (a Woodbury breakdown: a near-singular update, not a fit) are
    skipped.  A lower bound of 0 cannot be on a log grid: the grid starts at ``ZERO_FLOOR``
    times the current factor ``f0``, and the factor 0 itself is tried too (taken if it
    removes more).  (It replaced five nested 13-point grids: the same shares to 2e-5
    relative on the footbridge, in 0.65 of the time.)"""
    if not f0 > 0:
        raise ValueError(f"search_1d: the current factor must be positive, got {f0!r}")
    zero = not bounds[0] > 0
    lo = math.log(ZERO_FLOOR if zero else bounds[0] / f0)
    hi = math.log(bounds[1] / f0)
    floor = -1e-9 * max(base, 1e-300)

    def valid(vals):
        return np.where(np.isfinite(vals) & (vals >= floor), vals, np.inf)

    xs = np.linspace(lo, hi, points)
    vals = valid(objective(f0 * (np.exp(xs) - 1.0)))
    best_val, best_x = base, 0.0
    a = int(np.argmin(vals))
    if vals[a] < best_val:
        best_val, best_x = float(vals[a]), float(xs[a])
    if np.isfinite(vals[a]) and points > 1:
        step = xs[1] - xs[0]
        finite = vals[np.isfinite(vals)]
        big = 10.0 * max(abs(base), float(np.max(np.abs(finite))), 1e-300)  # a skipped trial, for Brent

        def f(x):
            v = float(valid(objective(np.array([f0 * (math.exp(x) - 1.0)])))[0])
            return v if np.isfinite(v) else big

        res = minimize_scalar(f, bounds=(max(xs[a] - step, lo), min(xs[a] + step, hi)), method="bounded",
                              options={"xatol": xtol})
        if res.fun < best_val:
            best_val, best_x = float(res.fun), float(res.x)
    best_f = f0 * math.exp(best_x)
    if zero:  # the member gone: the bound itself
        v0 = float(valid(objective(np.array([-f0])))[0])
        if v0 < best_val:
            best_val, best_f = v0, 0.0
    removal = max(0.0, (base - best_val) / base) if base > 0 else 0.0
    return removal, best_f


def stage_system(pm, test, L, p):
    """The KKT systems at L (reused from the localization when it matches p and the test)."""
    s = L.system
    if s is not None and np.array_equal(L.p, p) and np.array_equal(s.lam, test.lam):
        return s
    return CRESystem(pm.K(p), pm.M(p), test.lam, L.sensor_idx, L.G, L.r / (1 - L.r))


class Screener:
    """Woodbury screening at one localization point (model at p, one r)."""

    def __init__(self, pm, test, L, p):
        self.pm, self.test, self.L = pm, test, L
        self.c = L.r / (1 - L.r)
        self.p = np.asarray(p, float)
        self.system = stage_system(pm, test, L, self.p)
        self.n = pm.n_dofs
        self.idx = L.sensor_idx
        self.x0 = [np.concatenate([L.U[:, i], L.U[:, i] - L.V[:, i]]) for i in range(test.n_modes)]
        self.Gum = [L.G @ L.um[:, i] for i in range(test.n_modes)]
        self.base = np.array([self.c * self.Gum[i] @ (L.um[:, i] - L.U[self.idx, i]) for i in range(test.n_modes)])
        self._blocks = {}
        self._eig = {}

    def _reduced(self, j):
        """Parameter j's DOFs and an orthonormal basis R of range([dK dM]) (rank rho <= k)."""
        cached = self._blocks.get(j)
        if cached is None:
            dofs, dk, dm = local_blocks(self.pm, j)
            parts = [a / np.abs(a).max() for a in (dk, dm) if np.abs(a).max() > 0]
            u, sv, _ = np.linalg.svd(np.hstack(parts) if parts else np.zeros((len(dofs), 1)))
            R = u[:, sv > 1e-10 * max(sv.max(), 1e-300)]
            cached = (dofs, R, R.T @ dk @ R, R.T @ dm @ R)
            self._blocks[j] = cached
        return cached

    def objective(self, j, deltas):
        """Sum over modes of E_i^2 when p_j is changed by each of ``deltas``.

        With D~ Q = V diag(mu) V^-1 (eigen-decomposition, once per mode and
        candidate), (I + d D~ Q)^-1 d D~ x~ = V diag(d / (1 + d mu)) V^-1 D~ x~,
        so every trial d costs O(n_modes * rho), all modes at once.
        """
        deltas = np.asarray(deltas, float)
        mu, gs, base = self._decomposed(j)  # (q, 2 rho), (q, 2 rho): g times (S V)^T G um, (q,)
        with np.errstate(divide="ignore", invalid="ignore"):
            wts = deltas[:, None, None] / (1.0 + deltas[:, None, None] * mu[None, :, :])
        # c (um - Pi u(d))^T G um  with  Pi u(d) = Pi u(0) - S V (wts * g)
        return base + self.c * np.real(np.einsum("dqk,qk->d", wts, gs))

    def prepare(self, js):
        """Decompose the candidates ``js`` at once: per mode, one solve with a unit column
        for each DOF of their union (u and w blocks), shared by every candidate on it."""
        todo = [j for j in dict.fromkeys(js) if j not in self._eig]
        for chunk in range(0, len(todo), self.CHUNK):
            self._decompose(todo[chunk:chunk + self.CHUNK])

    #: candidates decomposed together (their union of DOFs is one block of unit columns)
    CHUNK = 128

    def _decomposed(self, j):
        if j not in self._eig:
            self._decompose([j])
        return self._eig[j]

    def _decompose(self, js):
        """Per candidate: eigenvalues mu and the weights g (S V)^T G um of every mode."""
        n, q = self.n, self.test.n_modes
        blocks = [(j, *self._reduced(j)) for j in js]
        union = np.unique(np.concatenate([b[1] for b in blocks]))
        rows = np.concatenate([union, n + union])  # the unknowns (u and w) of the candidates' DOFs
        mus = {j: np.zeros((q, 2 * b[2].shape[1]), complex) for j, *b in blocks}
        gss = {j: np.zeros_like(mus[j]) for j in mus}
        for i, lam in enumerate(self.test.lam):
            X = self.system.inverse_block(i, rows)  # (2 nu, 2 nu)
            by_size = {}
            for j, dofs, R, dkr, dmr in blocks:
                by_size.setdefault(R.shape[1], []).append((j, dofs, R, dkr, dmr))
            for rho, group in by_size.items():
                self._decompose_group(i, lam, X, union, group, rho, mus, gss)
        for j, mu in mus.items():
            self._eig[j] = (mu, gss[j], float(self.base.sum()))

    def _decompose_group(self, i, lam, X, union, group, rho, mus, gss):
        """The candidates of ``group`` (all of rank rho) for mode i, eigen-decomposed as one stack."""
        nu = len(union)
        DQ, Dx, SG = [], [], []
        for j, dofs, R, dkr, dmr in group:
            pos = np.searchsorted(union, dofs)
            ru = np.concatenate([pos, nu + pos])  # u then w rows of the candidate's DOFs
            Rb = np.zeros((2 * len(dofs), 2 * rho))
            Rb[: len(dofs), :rho] = R
            Rb[len(dofs):, rho:] = R
            Xj = np.hstack([X[:, pos] @ R, X[:, nu + pos] @ R])  # A^-1 U_e on the candidates' rows
            Q = Rb.T @ Xj[ru]
            xe = Rb.T @ self.x0[i][np.concatenate([dofs, self.n + dofs])]
            D = np.zeros((2 * rho, 2 * rho))
            dz = dkr - lam * dmr
            D[:rho, rho:] = dz
            D[rho:, :rho] = dz
            D[rho:, rho:] = -dkr
            DQ.append(D @ Q)
            Dx.append(D @ xe)
            SG.append(xe / self.c)  # S^T G um = Rb^T U_e^T A^-1 [Pi^T G um; 0] = Rb^T U_e^T x0 / c
        mu, V = np.linalg.eig(np.array(DQ))
        g = np.linalg.solve(V, np.array(Dx)[:, :, None])[:, :, 0]
        svg = np.einsum("jak,ja->jk", V, np.array(SG))  # (S V)^T G um
        for k, (j, *_) in enumerate(group):
            mus[j][i] = mu[k]
            gss[j][i] = g[k] * svg[k]

    def best(self, j, bounds=(0.05, 10.0), points=13):
        """(share of the CRE removed, best factor) when p_j alone is freed."""
        return search_1d(lambda d: self.objective(j, d), float(self.base.sum()), 1.0 + self.p[j], bounds, points)


def score_in_basis(basis, pm, test, L, p: np.ndarray, active, settings) -> list[Selection]:
    """The candidates not in ``active`` scored like ``greedy.score_candidates`` (the same
    shortlist), by the exact 1-D removal scores of the Woodbury screening of the model
    projected on the reduced basis ``basis`` (``cre_nlp.localize.reduced.ReducedBasis``)
    at p; ``L``: the localization at p in that basis.  Selection records, best first."""
    zones = ZoneMap(pm, L)
    cand = shortlist(pm, L, test.lam, [j for j in range(pm.n_params) if j not in set(active)],
                     settings.screen, zones)
    b = basis.at(pm, test, p, L.sensor_idx)
    pmr, pr = reduced_model(pm, b, cand)
    Lr = localize(pmr, test, r=L.r, p=pr, sensor_idx=np.arange(b.m), G=L.G)
    scr = Screener(pmr, test, Lr, pr)  # caches each candidate's eigen-decomposition
    fb = pm.factor_bounds(settings.bounds)
    scores = [zones.record(pm, j, *scr.best(k, tuple(fb[j]))) for k, j in enumerate(cand)]
    scores.sort(key=lambda s: -s.removal)
    return scores


class SpringScorer:
    """Exact 1-D scores of the spring extensions tied rigid in a working model, by
    bordering its KKT systems: no model and no factorization per candidate.

    Releasing spring j (stiffness k) adds one DOF delta to the working model (a
    support's DOF, or a joint's relative rotation theta_b - theta_a): with the
    element stiffness K_e and mass of the user's model, kc = T^T K_e e_d,
    kdd = e_d^T K_e e_d (mc, mdd from M) and T the tie map, the KKT matrix of
    mode i is bordered by B = [[0, z], [z, -kc]] (z = kc - lam_i mc) and
    C(k) = [[0, a + k], [a + k, -(kdd + k)]] (a = kdd - lam_i mdd).  With
    x0 = A^-1 b the working model's pairs, Y = A^-1 B (two solves, on the
    localization's factorization) and beta = B^T x0,

        x_delta(k) = -S(k)^-1 beta,   S(k) = C(k) - B^T Y,
        E_i^2(k) = E_i^2(rigid) + c (G um_i)^T Pi Y_u x_delta(k),

    a 2 x 2 solve per trial k.  As k -> infinity, dE^2/d(1/k) ->
    -(beta_1^2 + 2 beta_1 beta_2): the first-order (adjoint) ranking, free.
    """

    def __init__(self, pm, w, test, L, p):
        self.pm, self.w, self.test, self.L = pm, w, test, L
        self.c = L.r / (1 - L.r)
        self.system = stage_system(w.model, test, L, w.p(p))
        self.idx = L.sensor_idx
        self.Gum = L.G @ L.um
        self.base = self.c * np.einsum("ij,ij->j", self.Gum, L.um - L.U[self.idx, :])
        self.x0 = np.vstack([L.U, L.U - L.V])
        mapping = pm.memo(("tie_map", w.rigid), lambda: pm.tie_map(w.rigid)[0])
        self.rigid = list(w.rigid)
        rows = np.flatnonzero(mapping >= 0)
        n_pm, self.nt = pm.n_dofs, w.model.n_dofs
        Tt = _csr_map(mapping[rows], rows, self.nt, n_pm)  # T^T: pm DOFs -> working DOFs
        d = np.array([_own_dof(pm.parameters[j]) for j in self.rigid], dtype=np.int64)
        wts = np.zeros(pm.n_params)
        wts[self.rigid] = 1.0
        pf = np.array(p, float)
        Ke = (pm.K(pf) - pm.triplets("K").matrix(n_pm, weights=wts)).tocsc()[:, d]
        Me = pm.M(pf).tocsc()[:, d]
        self.kc, self.mc = (Tt @ Ke).tocsc(), (Tt @ Me).tocsc()  # (n_t, n_springs), sparse
        self.kdd = np.asarray(Ke[d, np.arange(len(d))]).ravel()
        self.mdd = np.asarray(Me[d, np.arange(len(d))]).ravel()
        self.pos = {j: k for k, j in enumerate(self.rigid)}
        self._cache = {}

    def _betas(self, i):
        """(beta_1, beta_2) of every spring for mode i."""
        nt, lam = self.nt, self.test.lam[i]
        u, w_ = self.x0[:nt, i], self.x0[nt:, i]
        Z = self.kc - lam * self.mc
        return Z.T @ w_, Z.T @ u - self.kc.T @ w_

    def first_order(self):
        """-dE^2/d(1/k) at the rigid nominal, times the DOF's own element stiffness kdd:
        the first-order decrease of the CRE for a spring as stiff as its DOF, per spring."""
        out = np.zeros(len(self.rigid))
        for i in range(self.test.n_modes):
            b1, b2 = self._betas(i)
            out += b1 * b1 + 2.0 * b1 * b2
        return out / np.maximum(np.abs(self.kdd), 1e-300)

    def _support(self, ks):
        """The working model's DOFs where springs ``ks``' bordering columns are not zero."""
        parts = [self.kc[:, ks].tocoo().row, self.mc[:, ks].tocoo().row]
        return np.unique(np.concatenate(parts)).astype(np.int64)

    def rows(self, js):
        """The unknowns of [u; w] the bordering of springs ``js`` touches (``CRESystem.reserve``)."""
        d = self._support([self.pos[j] for j in js])
        return np.concatenate([d, self.nt + d])

    def prepare(self, js):
        """The bordering terms of springs ``js`` at once: from the system's block of A^-1 on
        their DOFs when it has one (``CRESystem.reserve``), else one solve per mode with 2
        columns each.  The sensor term needs no solve either way: A is symmetric and
        x0 = A^-1 [c Pi^T G um; 0], so c (G um)^T Pi A^-1 B = x0^T B."""
        ks = [self.pos[j] for j in dict.fromkeys(js) if self.pos[j] not in self._cache]
        if not ks:
            return
        rows = self.rows([self.rigid[k] for k in ks])
        half = len(rows) // 2  # u rows, then the same DOFs' w rows
        by_block = all(self.system.covers(i, rows) for i in range(self.test.n_modes))
        kc, mc = self.kc[:, ks].toarray()[rows[:half]], self.mc[:, ks].toarray()[rows[:half]]
        got = {k: [] for k in ks}
        for i, lam in enumerate(self.test.lam):
            b1, b2 = self._betas(i)
            z = kc - lam * mc
            B = np.zeros((len(rows), 2 * len(ks)))  # the bordering columns on ``rows`` (zero elsewhere)
            B[half:, 0::2] = z
            B[:half, 1::2] = z
            B[half:, 1::2] = -kc
            if by_block:
                Y = self.system.inverse_block(i, rows) @ B
            else:
                full = np.zeros((2 * self.nt, B.shape[1]))
                full[rows] = B
                Y = self.system.solve(i, full)[rows]
            h = self.x0[rows, i] @ B
            for c, k in enumerate(ks):
                Bk, Yk = B[:, 2 * c:2 * c + 2], Y[:, 2 * c:2 * c + 2]
                got[k].append((self.kdd[k] - lam * self.mdd[k], Bk.T @ Yk, np.array([b1[k], b2[k]]),
                               h[2 * c:2 * c + 2]))
        for k, terms in got.items():  # stacked over modes: a (q,), B^T Y (q, 2, 2), beta (q, 2), h (q, 2)
            self._cache[k] = tuple(np.array(t) for t in zip(*terms))

    def _terms(self, k):
        if k not in self._cache:
            self.prepare([self.rigid[k]])
        return self._cache[k]

    def objective(self, j, deltas, f0):
        """sum_i E_i^2 with spring j at factor f0 + delta of its rigid nominal, for each delta."""
        k = self.pos[j]
        stiff = self.pm.parameters[j].scale * (f0 + np.asarray(deltas, float))[:, None]
        a, BtY, beta, h = self._terms(k)
        s11 = -BtY[:, 0, 0]
        s12 = (a + stiff) - BtY[:, 0, 1]
        s22 = -(self.kdd[k] + stiff) - BtY[:, 1, 1]
        det = s11 * s22 - s12 * s12
        with np.errstate(divide="ignore", invalid="ignore"):
            x1 = -(s22 * beta[:, 0] - s12 * beta[:, 1]) / det
            x2 = -(-s12 * beta[:, 0] + s11 * beta[:, 1]) / det
        return float(self.base.sum()) + (h[:, 0] * x1 + h[:, 1] * x2).sum(axis=1)

    def best(self, j, bounds, f0):
        """(share removed, best factor of the rigid nominal) when spring j alone is released."""
        return search_1d(lambda d: self.objective(j, d, f0), float(self.base.sum()), f0, bounds)


def _own_dof(par):
    """The DOF a spring extension releases: the support's DOF, or the joint's element-end rotation."""
    return int(par.dofs[-1])


def _csr_map(target, source, n_rows, n_cols):
    import scipy.sparse as sp

    return sp.csr_matrix((np.ones(len(source)), (target, source)), shape=(n_rows, n_cols))
