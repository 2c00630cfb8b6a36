"""Hypotheses at a finite change: the target modes of K0 + p dK_j, M0 + p dM_j in Ritz bases.

A first-order sensitivity says nothing of a nominally rigid spring (its
effect grows with its compliance, not its stiffness) and too little of a
factor changed by tens of percent.  The modes of the changed model are taken
in the basis of the nominal model's lowest modes and, per target mode, the
static response to its first-order load (K0 + s M0)^-1 (dK_j - lam_i dM_j)
phi_i, M-orthogonalized against the modes -- for a spring, its static
correction, which holds the local deformation a softened joint allows (the
residual flexibility of component mode synthesis).  One factorization of
K0 + s M0 serves every hypothesis; a block's loads act on its hypotheses' own
DOFs, so one static response per DOF of the block serves them all, and a change is then a small dense eigenproblem, solved for a
whole block of hypotheses at once (``Batch.noncentrality``).
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from cre_nlp.model.linalg import symmetric_lu
from cre_nlp.planning.jacobian import columns

#: basis vectors whose squared M-norm after orthogonalization is below this share of the
#: static responses' before it are replaced by
#: decoupled padding (a stiff, massless-coupled coordinate that never pairs with a target)
DROP = 1e-10
#: hypotheses per block (memory: block x n_pool x basis size doubles)
BLOCK = 512


class Ritz:
    """The Ritz bases of ``pm``'s hypotheses around its nominal modes ``modes`` (M-normalised,
    the first ``n_targets`` the target modes), their shapes read at the DOFs ``pool``."""

    def __init__(self, pm, modes, n_targets, pool):
        self.pm = pm
        self.K0, self.M0 = pm.K().tocsr(), pm.M().tocsr()  # row-major: fast products with dense blocks
        self.Phi = np.asarray(modes.phi)
        self.MPhi = self.M0 @ self.Phi
        self.lam = np.asarray(modes.lam, float)
        self.nt = n_targets
        self.pool = np.asarray(pool, dtype=np.int64)
        A = (self.K0 + 0.1 * max(self.lam[0], 1e-12) * self.M0).tocsc()
        A.sort_indices()
        self._solve = symmetric_lu(A).solve
        n = pm.n_dofs
        tK, tM = pm.triplets("K"), pm.triplets("M")
        self.G = [(columns(tK, self.Phi[:, i], n) - self.lam[i] * columns(tM, self.Phi[:, i], n)).tocsc()
                  for i in range(n_targets)]
        self._owned = {w: _by_owner(t) for w, t in (("K", tK), ("M", tM))}

    def batch(self, js) -> Batch:
        """The ``Batch`` of the hypotheses ``js`` (parameter indices)."""
        js = np.asarray(js, dtype=np.int64)
        H, nt, m = len(js), self.nt, self.Phi.shape[1]
        Fs = sp.hstack([self.G[i][:, js] for i in range(nt)]).tocsr()  # column i * H + h
        D = np.flatnonzero(np.diff(Fs.indptr))  # the rows the block's loads touch: its DOFs
        if len(D) < Fs.shape[1]:  # one static response per DOF, shared by the block's hypotheses
            E = np.zeros((Fs.shape[0], len(D)))
            E[D, np.arange(len(D))] = 1.0
            X = np.asarray((Fs[D].T @ self._solve(E).T).T)  # each load has a few nonzeros
        else:
            X = self._solve(Fs.toarray())
        X = np.ascontiguousarray(X)
        MX = self.M0 @ X  # the one product with M: the projection's is M Phi's
        size = np.einsum("ni,ni->i", X, MX).reshape(nt, H).sum(axis=0)  # before the projection
        C = self.Phi.T @ MX
        X -= self.Phi @ C
        MX -= self.MPhi @ C
        X3 = X.reshape(-1, nt, H).transpose(2, 0, 1)  # (H, n, nt)
        MX3 = MX.reshape(-1, nt, H).transpose(2, 0, 1)
        g, Q = np.linalg.eigh(np.matmul(X3.transpose(0, 2, 1), MX3))
        keep = g > DROP * np.maximum(size[:, None], 1e-300)
        Xn = np.matmul(X3, Q * np.where(keep, 1.0 / np.sqrt(np.where(keep, g, 1.0)), 0.0)[:, None, :])
        KXn = (self.K0 @ np.ascontiguousarray(Xn.transpose(1, 0, 2)).reshape(-1, H * nt)).reshape(-1, H, nt)
        KXn = KXn.transpose(1, 0, 2)
        k = m + nt
        Kr = np.zeros((H, k, k))
        Kr[:, np.arange(m), np.arange(m)] = self.lam
        Kr[:, m:, m:] = np.matmul(Xn.transpose(0, 2, 1), KXn)
        Kr = 0.5 * (Kr + Kr.transpose(0, 2, 1))
        pad = np.flatnonzero(~keep.ravel())
        hh, ii = np.divmod(pad, nt)
        Kr[hh, m + ii, m + ii] = 1e6 * max(self.lam.max(), 1.0)
        dK = np.empty((H, k, k))
        dM = np.empty((H, k, k))
        for a, j in enumerate(js):
            for out, w in ((dK, "K"), (dM, "M")):
                r, c, v = self._owned[w](j)
                Vr = np.hstack([self.Phi[r], Xn[a][r]])
                Vc = np.hstack([self.Phi[c], Xn[a][c]])
                out[a] = (Vr * v[:, None]).T @ Vc
        Vpool = np.concatenate([np.broadcast_to(self.Phi[self.pool], (H, len(self.pool), m)), Xn[:, self.pool]],
                               axis=2)
        return Batch(Kr, dK, dM, Vpool, nt)


def _by_owner(t):
    """j -> (rows, cols, vals) of the triplets ``t`` owned by parameter j."""
    order = np.argsort(t.owner, kind="stable")
    starts = np.searchsorted(t.owner[order], np.arange(t.n_owners + 1))

    def owned(j):
        sel = order[starts[j]:starts[j + 1]]
        return t.rows[sel], t.cols[sel], t.vals[sel]
    return owned


class Batch:
    """The target modes of a block of hypotheses in their Ritz bases (``Ritz.batch``)."""

    def __init__(self, Kr, dKr, dMr, Vpool, nt):
        self.Kr, self.dKr, self.dMr, self.Vpool, self.nt = Kr, dKr, dMr, Vpool, nt

    def modes(self, p, sel=slice(None)):
        """(frequencies (H, n_t) Hz, shapes at the pool (H, n_pool, n_t)) of the target modes at
        p_j = ``p`` (H,) of the hypotheses ``sel`` of the block, each the mode of largest
        M-overlap with its nominal target."""
        K = self.Kr[sel] + p[:, None, None] * self.dKr[sel]
        M = np.eye(self.Kr.shape[1])[None] + p[:, None, None] * self.dMr[sel]
        L = np.linalg.cholesky(0.5 * (M + M.transpose(0, 2, 1)))
        Li = np.linalg.inv(L)
        A = Li @ K @ Li.transpose(0, 2, 1)
        lam, Y = np.linalg.eigh(0.5 * (A + A.transpose(0, 2, 1)))
        X = Li.transpose(0, 2, 1) @ Y
        C = np.abs((M @ X)[:, : self.nt, :])
        order = np.argmax(C, axis=2)  # (H, n_t)
        lam_t = np.take_along_axis(lam, order, axis=1)
        Xt = np.take_along_axis(X, order[:, None, :], axis=2)
        return np.sqrt(np.maximum(lam_t, 0.0)) / (2 * np.pi), self.Vpool[sel] @ Xt

    def noncentrality(self, p, S, f0, m0, noise, sel=slice(None)) -> np.ndarray:
        """(H,): the squared whitened change in the data at the sensors ``S`` (pool indices) made
        by each hypothesis at p_j = ``p`` (nominal frequencies ``f0``, sensor shapes ``m0``),
        each mode's shape scale fitted as the noise test fits it; ``sel``: those of the block's
        hypotheses only (``p`` is theirs)."""
        f, Y = self.modes(np.asarray(p, float), sel)
        y = Y[:, S, :]
        out = np.sum(((f - f0) / (noise.freq * f)) ** 2, axis=1)
        w = 1.0 / noise.shape_std_batch(y)
        wm, wy = w * m0[None], w * y
        den = np.sum(wm * wm, axis=1)
        a = np.sum(wm * wy, axis=1) / np.where(den > 0, den, 1.0)
        return out + np.sum((wy - a[:, None, :] * wm) ** 2, axis=(1, 2))
