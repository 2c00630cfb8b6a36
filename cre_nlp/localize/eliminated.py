"""The eliminated CRE: E^2(p) = sum_i E_i^2 with (u_i, w_i) eliminated (eq. 16 summed over modes).

Used by the sparse selection (``sparse.py``) and by the paper's own correction
route (``formulations/cre_eliminated.py``).  With A_i(p) the KKT matrix of mode
i (``cre_nlp.localize.kkt``), b_i its right-hand side and x_i = A_i^-1 b_i = (u_i, w_i):

    E_i^2 = c um_i^T K_r um_i - b_i^T x_i
    dE_i^2/dp_j = x_i^T dA_j x_i
    d2E_i^2/dp_j dp_k = -2 (dA_j x_i)^T A_i^-1 (dA_k x_i)

(A is affine in p), so the Hessian over all candidates costs one solve of
A_i with as many right-hand sides as candidates, per mode.
"""
from __future__ import annotations

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
from scipy.linalg import lapack

from cre_nlp.localize.error_map import normalise_shapes
from cre_nlp.localize.kkt import CRESystem
from cre_nlp.model.linalg import MODAL_LIMIT


class EliminatedCRE:
    """E^2(p) = sum_i E_i^2 (eq. 12 at the localization optimum, eq. 16) with
    exact gradient and Hessian over a subset of parameters; K_r = G fixed (the
    stage's), as in ``localize.objective_at``.

    Up to MODAL_LIMIT DOFs the KKT systems are solved in the K-orthonormal modal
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
        self.modal = self.n <= MODAL_LIMIT
        self._ops = {}
        self._last = None
        self.evaluations = 0  # KKT solves of all modes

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
        system = CRESystem(K, M, self.lam, self.idx, self.G, self.c, method="direct")
        U, W = system.pairs(self.um)
        return system.objective(U, W, self.um), ("sparse", system), np.vstack([U, W])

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
                H -= 2.0 * (B.T @ fac[1].solve(i, B))
        return f, g, (0.5 * (H + H.T) if hessian else None)
