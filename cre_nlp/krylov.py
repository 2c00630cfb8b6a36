"""Iterative solution of the CRE admissible pairs for large models.

For every measured mode i (lam_i, Pi u_meas,i) the localization stage needs
(see ``localize.py``; Ladeveze, Nedjar & Reynier 1994, eqs. 12-15)

    A_i u = c Pi^T K_r Pi u_meas,i,     A_i = Z_i K^-1 Z_i + c Pi^T K_r Pi,
    Z_i = K - lam_i M,                  w = K^-1 Z_i u   (v = u - w),

with c = r/(1-r).  A_i is symmetric positive definite.  We solve it by
deflated preconditioned conjugate gradients (Saad, Yeung, Erhel & Guyomarc'h
2000) with preconditioner K^-1, using ONE sparse factorization of K for every
mode and every step.

Why it converges.  With (Lam_k, phi_k) the modes of (K, M),
K^-1 Z_i phi_k = (1 - lam_i/Lam_k) phi_k, so K^-1 Z_i K^-1 Z_i has
eigenvalues (1 - lam_i/Lam_k)^2: tiny near the measured mode, large for
Lam_k << lam_i, and in [(1 - lam_i/Lam_{m+1})^2, 1) for every mode above the
m lowest ones.  Since K_r is the Guyan (static) stiffness on the sensors,
Pi^T K_r Pi <= K, and once the low modes are deflated the spectrum of the
preconditioned operator lies in [(1 - lam_i/Lam_{m+1})^2, 1 + c]: a handful
of iterations.

The deflation space W is a block Krylov space of N = K^-1 M (K-orthonormal,
built with the same factorization; its Ritz values tell how far up the
spectrum it reaches and it grows until Lam_{m+1} >= ``ratio`` * max lam_i),
or modes (Lam, Phi) given by the caller.  Everything that involves W is exact
for any W: with NW = K^-1 M W,

    W^T A_i W = W^T K W - 2 lam_i W^T M W + lam_i^2 (M W)^T NW + c (Pi W)^T K_r (Pi W),
    W^T A_i z = W^T (K z - 2 lam_i M z) + lam_i^2 NW^T M z + c (Pi W)^T K_r Pi z,

so no n x dim(W) array is stored per mode.  All modes run together: every
K^-1 is one ``lu.solve`` on a Fortran-ordered block of right-hand sides.
Massless DOFs (singular M) are fine: only K is factorized, and N maps them
to zero.
"""
from __future__ import annotations

import time

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .errors import InputError, SolverError

#: default target: deflate every mode of (K, M) below RATIO * max(lam)
RATIO = 6.0
#: cap on the dimension of the automatic deflation space
MAX_DEFLATION = 240
#: Ritz vectors are converged at this relative residual
TOL_RITZ = 1e-6
#: the deflation space keeps the Ritz vectors with Lam <= KEEP * RATIO * max(lam)
KEEP = 1.5


def factor_stiffness(K):
    """Sparse LU of the SPD stiffness with a symmetric ordering (as ``ParametricModel.factor_K``)."""
    K = sp.csc_matrix(K, dtype=float)
    K.sort_indices()
    try:
        return spla.splu(K, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                         options={"SymmetricMode": True})
    except RuntimeError as exc:
        raise SolverError(f"CRE localization (pcg): the stiffness matrix is singular ({exc})") from None


def _solver(lu):
    def solve(B):
        X = lu.solve(np.asfortranarray(B))
        return X.reshape(B.shape)
    return solve


def _k_orthonormal(Y, K, ref=None, drop=1e-10):
    """SVQB: K-orthonormal basis of span(Y).

    Directions with a tiny K-norm are dropped: relative to the other
    directions of Y, and (columnwise) relative to ``ref``, the K-norms of the
    vectors Y was orthogonalized from.
    """
    G = Y.T @ (K @ Y)
    G = 0.5 * (G + G.T)
    d = np.sqrt(np.maximum(np.diag(G), 0.0))
    ok = d > 0 if ref is None else d > 1e-6 * ref
    if not ok.all():
        Y, G, d = Y[:, ok], G[np.ix_(ok, ok)], d[ok]
    if Y.shape[1] == 0:
        return Y
    Gs = G / np.outer(d, d)
    w, Q = np.linalg.eigh(Gs)
    keep = w > drop * max(w.max(), 1e-300)
    Q = Q[:, keep] / np.sqrt(w[keep])
    return (Y / d) @ Q


class Deflation:
    """A deflation space W with NW = K^-1 M W and the small Gram matrices of A_i.

    ``ritz`` holds the Ritz values of (K, M) on W (ascending) when known, and
    ``reach`` the eigenvalue up to which the space is trusted to contain the
    modes (Lam_{m+1} estimate).
    """

    def __init__(self, W, NW, K, M, idx, G, ritz=None, reach=np.inf, Gk=None, Gm=None):
        self.W, self.NW = W, NW
        MW = M @ W
        self.Gk = _sym(W.T @ (K @ W)) if Gk is None else Gk
        self.Gm = _sym(W.T @ MW) if Gm is None else Gm
        self.Gn = _sym(MW.T @ NW)
        self.PW = W[idx, :]
        self.Gb = _sym(self.PW.T @ G @ self.PW)
        self.ritz = ritz
        self.reach = reach

    @property
    def dim(self):
        return self.W.shape[1]

    def coarse(self, lam, c):
        return self.Gk - 2 * lam * self.Gm + lam**2 * self.Gn + c * self.Gb


def _sym(a):
    return 0.5 * (a + a.T)


def krylov_deflation(K, M, solve, lam_max, block, ratio=RATIO, max_dim=MAX_DEFLATION, seed=0,
                     tol_ritz=TOL_RITZ, keep=KEEP):
    """Low modes of (K, M) by block Lanczos on N = K^-1 M (K inner product, full
    reorthogonalization), as a deflation space.

    The Krylov space grows block by block until every Ritz pair with Lam
    below ratio * lam_max has converged (relative residual ||N x - theta x||_K
    / theta below ``tol_ritz``) and the first unconverged Ritz value lies
    above ratio * lam_max, or ``max_dim`` is reached.  The space returned is
    spanned by the Ritz vectors with Lam <= keep * ratio * lam_max (all of it
    if keep is None): W K-orthonormal, W^T M W = diag(1/ritz), and NW = K^-1 M W
    exactly (N is linear, so N (V S) = (N V) S).  Returns (W, NW, ritz, reach)
    with ``reach`` the Lam_{m+1} estimate (first unconverged Ritz value).
    """
    n = K.shape[0]
    rng = np.random.default_rng(seed)
    max_dim = int(min(max_dim, n))
    block = max(1, min(block, max_dim))
    V = np.empty((n, max_dim))
    NV = np.empty((n, max_dim))
    H = np.zeros((max_dim, max_dim))
    V0 = _k_orthonormal(solve(M @ rng.standard_normal((n, block))), K)
    d0, d = 0, V0.shape[1]
    V[:, :d] = V0
    target = ratio * lam_max
    while True:
        Vj = V[:, d0:d]
        MVj = M @ Vj
        Y = solve(MVj)
        NV[:, d0:d] = Y
        Vd = V[:, :d]
        col = Vd.T @ MVj
        H[:d, d0:d] = col
        H[d0:d, :d] = col.T
        # Rayleigh-Ritz of N on span(V): V^T K N V = V^T M V = H; with full
        # reorthogonalization N V = V H + R E^T, R the part of N V_last outside V
        ynorm = np.sqrt(np.maximum(np.einsum("ij,ij->j", Y, K @ Y), 0.0))
        R = Y
        for _ in range(2):  # classical Gram-Schmidt, twice
            R = R - Vd @ (Vd.T @ (K @ R))
        theta, S = np.linalg.eigh(_sym(H[:d, :d]))
        theta, S = theta[::-1], S[:, ::-1]  # largest theta = lowest Lam
        SL = S[d0:d, :]
        rn = np.sqrt(np.maximum(np.einsum("ij,ik,kj->j", SL, _sym(R.T @ (K @ R)), SL), 0.0))
        ritz = np.where(theta > 0, 1.0 / np.maximum(theta, 1e-300), np.inf)
        conv = rn <= tol_ritz * np.abs(theta)
        first_bad = int(np.argmax(~conv)) if not conv.all() else len(conv)
        reach = ritz[first_bad] if first_bad < len(ritz) else np.inf
        if reach > target or d + block > max_dim:
            break
        Vn = _k_orthonormal(R, K, ref=ynorm)
        if Vn.shape[1] == 0:  # invariant subspace: V spans the whole range of N
            reach = np.inf
            break
        d0, d = d, d + Vn.shape[1]
        V[:, d0:d] = Vn
    if keep is None:
        return V[:, :d], NV[:, :d], None, reach
    k = max(1, int(np.count_nonzero(ritz <= keep * target)))  # ritz is ascending
    return V[:, :d] @ S[:, :k], NV[:, :d] @ S[:, :k], ritz[:k], reach


def solve_pairs_pcg(K, M, lam, idx, G, um, c, lu=None, tol=1e-10, maxiter=500, deflation=None,
                    ratio=RATIO, block=None, info=None, tol_ritz=TOL_RITZ, keep=KEEP):
    """Admissible pairs (U, W = U - V) of every mode by deflated PCG.

    Same inputs and outputs as ``localize.solve_pairs``.  ``lu``: a
    factorization of K with a ``solve`` method (made here if None);
    ``deflation``: None (automatic block Krylov space), a ``Deflation``, or
    (Lam, Phi) low modes of (K, M); ``tol``: relative residual of A_i u = b_i
    at which CG stops (the final, recomputed residual must be below
    max(100 tol, 1e-8)); ``info``: optional dict filled with iteration
    counts, deflation size and residuals.
    """
    K = sp.csc_matrix(K)
    M = sp.csc_matrix(M)
    n = K.shape[0]
    lam = np.asarray(lam, float).reshape(-1)
    q = len(lam)
    idx = np.asarray(idx, dtype=np.int64)
    G = np.asarray(G, float)
    um = np.asarray(um, float).reshape(len(idx), q)
    if not c > 0:
        raise InputError(f"CRE localization (pcg): c = r/(1-r) must be > 0, got {c!r}")
    if lu is None:
        lu = factor_stiffness(K)
    solve = _solver(lu)
    t0 = time.perf_counter()

    # ------------------------------------------------------------ deflation space
    if deflation is None:
        b = block if block is not None else max(q, 8)
        Wd, NW, ritz, reach = krylov_deflation(K, M, solve, float(np.max(lam)), b, ratio=ratio,
                                               tol_ritz=tol_ritz, keep=keep)
        D = Deflation(Wd, NW, K, M, idx, G, ritz=ritz, reach=reach, Gk=np.eye(Wd.shape[1]),
                      Gm=None if ritz is None else np.diag(1.0 / ritz))
    elif isinstance(deflation, Deflation):
        D = deflation
    else:
        Lam, Phi = deflation
        Phi = np.asarray(Phi, float).reshape(n, -1)
        D = Deflation(Phi, solve(M @ Phi), K, M, idx, G, ritz=np.asarray(Lam, float),
                      reach=float(np.max(Lam)) if len(Lam) else 0.0)
    Wd, NW, PW = D.W, D.NW, D.PW
    t1 = time.perf_counter()

    def apply_A(X, lams):
        """A_i x_i for every column; returns (A X, K^-1 Z X)."""
        T = solve(K @ X - (M @ X) * lams)
        AX = K @ T - (M @ T) * lams
        AX[idx, :] += c * (G @ X[idx, :])
        return AX, T

    def wta(Zb, lams):
        """W^T A_i z_i per column (dim x cols)."""
        Mz = M @ Zb
        out = Wd.T @ (K @ Zb - 2 * Mz * lams) + NW.T @ (Mz * lams**2)
        out += c * (PW.T @ (G @ Zb[idx, :]))
        return out

    # coarse matrices E_i = W^T A_i W (small, dense) and their factors
    Ef = []
    for i in range(q):
        E = D.coarse(lam[i], c)
        try:
            Ef.append(sla.cho_factor(E))
        except sla.LinAlgError:
            raise SolverError(f"CRE localization (pcg): coarse matrix of mode {i + 1} is not positive "
                              f"definite (deflation space of dimension {D.dim} is degenerate)") from None

    def coarse_solve(Rk, cols):
        out = np.empty_like(Rk)
        for j, i in enumerate(cols):
            out[:, j] = sla.cho_solve(Ef[i], Rk[:, j])
        return out

    Bv = np.zeros((n, q))
    Bv[idx, :] = c * (G @ um)
    iters = np.zeros(q, dtype=int)

    def cg(X, R, Z, cols):
        """Deflated PCG on columns ``cols`` from X, R = B - A X, Z = K^-1 R (X updated in place).

        A column stops at ||r||_{K^-1} <= tol ||b||_{K^-1}, or when rounding
        dominates (the residual grows or stalls); its best iterate is kept.
        """
        cols = np.asarray(cols)
        lams = lam[cols]
        Xc = X[:, cols].copy()
        Rc, Zc = R[:, cols], Z[:, cols]
        Pc = Zc - Wd @ coarse_solve(wta(Zc, lams), cols)
        rz = np.einsum("ij,ij->j", Rc, Zc)
        best = np.sqrt(np.maximum(rz, 0.0)) / bnorm[cols]
        Xbest = Xc.copy()
        stall = np.zeros(len(cols), dtype=int)
        while len(cols):
            AP, _ = apply_A(Pc, lams)
            pap = np.einsum("ij,ij->j", Pc, AP)
            alpha = np.where(pap > 0, rz / np.where(pap > 0, pap, 1.0), 0.0)
            Xc += Pc * alpha
            Rc = Rc - AP * alpha
            iters[cols] += 1
            Zc = solve(Rc)
            rz_new = np.einsum("ij,ij->j", Rc, Zc)
            rel = np.sqrt(np.maximum(rz_new, 0.0)) / bnorm[cols]
            better = rel < best
            Xbest[:, better] = Xc[:, better]
            best = np.where(better, rel, best)
            stall = np.where(better, 0, stall + 1)
            stop = (rel <= tol) | (rel > 10 * best) | (stall >= 3) | (pap <= 0) | (iters[cols] >= maxiter)
            if stop.any():
                X[:, cols[stop]] = Xbest[:, stop]
                keep = ~stop
                cols, lams, Xc, Xbest, Rc, Zc, Pc = (cols[keep], lams[keep], Xc[:, keep], Xbest[:, keep],
                                                     Rc[:, keep], Zc[:, keep], Pc[:, keep])
                rz, rz_new, best, stall = rz[keep], rz_new[keep], best[keep], stall[keep]
                if not len(cols):
                    return
            beta = rz_new / rz
            rz = rz_new
            Pc = Zc + Pc * beta - Wd @ coarse_solve(wta(Zc, lams), cols)

    def true_residual(cols):
        """Recompute R, Z = K^-1 R, T = K^-1 Z U and the relative residual of columns ``cols``."""
        AX, T[:, cols] = apply_A(X[:, cols], lam[cols])
        R[:, cols] = Bv[:, cols] - AX
        Z[:, cols] = solve(R[:, cols])
        relres[cols] = np.sqrt(np.maximum(np.einsum("ij,ij->j", R[:, cols], Z[:, cols]), 0.0)) / bnorm[cols]

    # coarse initial guess x0 = W E^-1 W^T b (so W^T r0 = 0); A x0 and K^-1 Z x0 need no solve
    Y0 = coarse_solve(Wd.T @ Bv, range(q))
    X = Wd @ Y0
    T = X - (NW @ Y0) * lam
    R = Bv - (K @ T - (M @ T) * lam)
    R[idx, :] -= c * (G @ X[idx, :])
    ZB = solve(np.hstack([R, Bv]))
    Z = ZB[:, :q]
    bnorm = np.sqrt(np.maximum(np.einsum("ij,ij->j", Bv, ZB[:, q:]), 0.0))  # ||b||_{K^-1}
    if np.any(bnorm == 0):
        raise InputError("CRE localization (pcg): a measured shape is zero")
    del ZB
    relres = np.sqrt(np.maximum(np.einsum("ij,ij->j", R, Z), 0.0)) / bnorm
    check = max(100 * tol, 1e-8)
    todo = np.flatnonzero(relres > tol)
    for attempt in range(4):  # CG, then restarts from the true residual while they help
        if not len(todo):
            break
        before = relres[todo].copy()
        cg(X, R, Z, todo)
        true_residual(todo)  # its solve also gives W = K^-1 Z U
        todo = todo[(relres[todo] > check) & (relres[todo] < 0.5 * before) & (iters[todo] < maxiter)]
    # columns above the tolerance: accept them if they are at the rounding level, estimated
    # as the difference between two ways of evaluating the residual (K^-1 Z u = u - lam K^-1 M u)
    noise = np.zeros(q)
    bad = np.flatnonzero(relres > check)
    if len(bad):
        lb = lam[bad]
        T2 = X[:, bad] - solve(M @ X[:, bad]) * lb
        D_ = T2 - T[:, bad]
        DR = K @ D_ - (M @ D_) * lb  # = r_A - r_B
        noise[bad] = np.sqrt(np.maximum(np.einsum("ij,ij->j", DR, solve(DR)), 0.0)) / bnorm[bad]
        bad = bad[relres[bad] > 10 * noise[bad]]
    if info is not None:
        info.update({"iterations": iters.copy(), "deflation_dim": D.dim, "reach": D.reach,
                     "ritz": None if D.ritz is None else np.asarray(D.ritz).copy(),
                     "relative_residual": relres.copy(), "rounding_level": noise,
                     "seconds_deflation": t1 - t0, "seconds_cg": time.perf_counter() - t1})
    if len(bad):
        i = bad[0]
        raise SolverError(f"CRE localization (pcg): mode {i + 1} did not converge: relative residual "
                          f"||b - A u||_K^-1 / ||b||_K^-1 = {relres[i]:.2e} after {iters[i]} iterations "
                          f"(tolerance {check:.0e}, rounding level {noise[i]:.1e}, maxiter {maxiter}, "
                          f"deflation space of dimension {D.dim}); try a larger deflation space or "
                          f"method='direct'")
    if not (np.all(np.isfinite(X)) and np.all(np.isfinite(T))):
        raise SolverError("CRE localization (pcg): non-finite values in the solution")
    return X, T
