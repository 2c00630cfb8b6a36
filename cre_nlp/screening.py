"""Candidate screening: the CRE each parameter would remove if freed alone.

At the localization optimum the modified error of a mode has the closed form
(from eq. 15, as the paper's e^2 expression after it)

    E_i^2 = c um_i^T K_r (um_i - Pi u_i),      c = r/(1-r)

so only the measured part of u_i is needed.  Freeing parameter j by d
changes the KKT matrix A_i of mode i by a low-rank term supported on the
parameter's DOFs e (both the u and the w blocks):

    dA_i = d U_e D_ij U_e^T,   D_ij = [[0, dK_j - lam_i dM_j], [dK_j - lam_i dM_j, -dK_j]]

and Woodbury's identity gives Pi u_i(d) from one inverse of A_i reused for
every candidate and every trial d:  with Q = U_e^T A^-1 U_e, S = Pi A^-1 U_e,

    Pi u(d) = Pi u(0) - S (I + d D Q)^-1 d D x_e(0).

Each trial costs a (2k x 2k) solve (k = DOFs of the parameter); the 1-D
minimization over d is a batched grid search on log(factor), refined.
"""
from __future__ import annotations

import math

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

INVERSE_LIMIT = 1500  # DOFs up to which the KKT inverse of each mode is formed densely


def _local_blocks(pm, j):
    """(dofs, dK_loc, dM_loc) of parameter j, dense on its own DOFs."""
    tk, tm = pm.triplets("K"), pm.triplets("M")
    mk, mm = tk.owner == j, tm.owner == j
    dofs = np.unique(np.concatenate([tk.rows[mk], tk.cols[mk], tm.rows[mm], tm.cols[mm]]))
    k = len(dofs)
    dk = np.zeros((k, k))
    dm = np.zeros((k, k))
    np.add.at(dk, (np.searchsorted(dofs, tk.rows[mk]), np.searchsorted(dofs, tk.cols[mk])), tk.vals[mk])
    np.add.at(dm, (np.searchsorted(dofs, tm.rows[mm]), np.searchsorted(dofs, tm.cols[mm])), tm.vals[mm])
    return dofs, dk, dm


def _kkt(K, M, lam, idx, G, c):
    n = K.shape[0]
    m = len(idx)
    Pt = sp.csc_matrix((np.ones(m), (idx, np.arange(m))), shape=(n, m))
    A11 = Pt @ sp.csc_matrix(c * G) @ Pt.T
    Z = K - lam * M
    return sp.bmat([[A11, Z], [Z, -K]], format="csc")


class Screener:
    """Reusable screening at one localization point (model at p, one r)."""

    def __init__(self, pm, test, L, p):
        self.pm, self.test, self.L = pm, test, L
        self.c = L.r / (1 - L.r)
        self.p = np.asarray(p, float)
        K, M = pm.K(self.p), pm.M(self.p)
        n = pm.n_dofs
        self.n = n
        self.idx = L.sensor_idx
        self.x0 = [np.concatenate([L.U[:, i], L.U[:, i] - L.V[:, i]]) for i in range(test.n_modes)]
        self.Gum = [L.G @ L.um[:, i] for i in range(test.n_modes)]
        self.base = np.array([self.c * self.Gum[i] @ (L.um[:, i] - L.U[self.idx, i]) for i in range(test.n_modes)])
        self.dense = n <= INVERSE_LIMIT
        self._blocks = {}
        self.inv = []
        self.lu = []
        self._eig = {}
        if self.dense:
            Kd, Md = K.toarray(), M.toarray()
            A11 = np.zeros((n, n))
            A11[np.ix_(self.idx, self.idx)] = self.c * np.asarray(L.G)
            A = np.zeros((2 * n, 2 * n))
            A[:n, :n] = A11
            A[n:, n:] = -Kd
        for i, lam in enumerate(test.lam):
            if self.dense:
                Z = Kd - lam * Md
                A[:n, n:] = Z
                A[n:, :n] = Z
                self.inv.append(np.linalg.inv(A))
                continue
            A = _kkt(K, M, lam, self.idx, L.G, self.c)
            A.sort_indices()
            self.lu.append(spla.splu(A, permc_spec="COLAMD"))

    def _columns(self, i, basis_cols, basis):
        """A_i^-1 U for U = basis placed on ``basis_cols``: rows at those columns and at the sensors."""
        if self.dense:
            X = self.inv[i][:, basis_cols] @ basis
        else:
            rhs = np.zeros((2 * self.n, basis.shape[1]))
            rhs[basis_cols, :] = basis
            X = self.lu[i].solve(rhs)
        return basis.T @ X[basis_cols, :], X[self.idx, :]

    def _reduced(self, j):
        """Parameter j's DOFs and an orthonormal basis R of range([dK dM]) (rank rho <= k)."""
        cached = self._blocks.get(j)
        if cached is None:
            dofs, dk, dm = _local_blocks(self.pm, j)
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
        so every trial d costs O(n_sensors * rho).
        """
        deltas = np.asarray(deltas, float)
        total = np.zeros(len(deltas))
        for i, (mu, g, SVG, base_i) in enumerate(self._decomposed(j)):
            with np.errstate(divide="ignore", invalid="ignore"):
                wts = deltas[:, None] / (1.0 + deltas[:, None] * mu[None, :])
            # c (um - Pi u(d))^T G um  with  Pi u(d) = Pi u(0) - S V (wts * g)
            total += base_i + self.c * np.real((wts * g[None, :]) @ SVG)
        return total

    def _decomposed(self, j):
        """Per mode: eigenvalues mu, coefficients g, (S V)^T G um and the base E_i^2 (cached per candidate)."""
        out = self._eig.get(j)
        if out is not None:
            return out
        dofs, R, dkr, dmr = self._reduced(j)
        n, rho = self.n, R.shape[1]
        cols = np.concatenate([dofs, n + dofs])
        basis = np.zeros((2 * len(dofs), 2 * rho))
        basis[: len(dofs), :rho] = R
        basis[len(dofs):, rho:] = R
        out = []
        D = np.zeros((2 * rho, 2 * rho))
        for i, lam in enumerate(self.test.lam):
            Q, S = self._columns(i, cols, basis)
            dz = dkr - lam * dmr
            D[:rho, rho:] = dz
            D[rho:, :rho] = dz
            D[rho:, rho:] = -dkr
            xt = basis.T @ self.x0[i][cols]
            mu, V = np.linalg.eig(D @ Q)
            g = np.linalg.solve(V, D @ xt)
            SVG = (S @ V).T @ self.Gum[i]
            out.append((mu, g, SVG, float(self.base[i])))
        self._eig[j] = out
        return out

    def best(self, j, bounds=(0.05, 10.0), levels=5, points=13):
        """(share of the CRE removed, best factor) when p_j alone is freed."""
        base = float(self.base.sum())
        f0 = 1.0 + self.p[j]
        lo, hi = math.log(bounds[0] / f0), math.log(bounds[1] / f0)
        best_val, best_x = base, 0.0
        for _ in range(levels):
            xs = np.linspace(lo, hi, points)
            vals = self.objective(j, f0 * (np.exp(xs) - 1.0))
            # E^2 >= 0: a negative value is a Woodbury breakdown (near-singular update), not a fit
            vals = np.where(np.isfinite(vals) & (vals >= -1e-9 * max(base, 1e-300)), vals, np.inf)
            a = int(np.argmin(vals))
            if vals[a] < best_val:
                best_val, best_x = float(vals[a]), float(xs[a])
            step = xs[1] - xs[0]
            lo, hi = max(best_x - step, lo), min(best_x + step, hi)
        removal = max(0.0, (base - best_val) / base) if base > 0 else 0.0
        return removal, f0 * math.exp(best_x)


def screen(pm, test, L, p, candidates, bounds=(0.05, 10.0)):
    """[(j, removal, factor)] for every candidate index, unsorted."""
    sc = Screener(pm, test, L, p)
    return [(j, *sc.best(j, bounds)) for j in candidates]

