"""Iterative solution of the CRE admissible pairs for large models.

For every measured mode i (lam_i, Pi u_meas,i) the localization stage needs
(``localize.py``; Ladeveze, Nedjar & Reynier 1994, eqs. 12-15)

    A_i u = b_i,   A_i = Z_i K^-1 Z_i + c Pi^T K_r Pi,   b_i = c Pi^T K_r Pi u_meas,i,
    Z_i = K - lam_i M,   w_i = K^-1 Z_i u_i   (v_i = u_i - w_i),

with c = r/(1-r) and K_r the norm on the measured DOFs (the Guyan stiffness,
or the weighting of ``localize.measurement_norm``).  A_i is symmetric
positive definite.  It is solved by preconditioned conjugate gradients with
a one-level preconditioner S and a coarse-space (deflation) correction, in
the A-DEF2 form of Tang, Nabben, Vuik & Erlangga (J. Sci. Comput. 2009),
which stays stable when the coarse matrices are ill-conditioned (the DEF
form of Saad et al. 2000 diverged here at small residuals).
S = K when K_r is the Guyan stiffness, else S = K + c Pi^T K_r Pi (by the
Woodbury formula; a weighting far from the Guyan stiffness would otherwise
spread the spectrum).  ONE sparse factorization of K serves every mode and
every step.

Why it converges.  With (Lam_k, phi_k) the modes of (K, M),
K^-1 Z_i phi_k = (1 - lam_i/Lam_k) phi_k, so K^-1 Z_i K^-1 Z_i has
eigenvalues (1 - lam_i/Lam_k)^2: tiny near the measured mode, large for
Lam_k << lam_i, and in [(1 - lam_i/Lam_{m+1})^2, 1) above the m lowest
modes.  With K_r the Guyan stiffness Pi^T K_r Pi <= K, so once the low modes
are deflated the spectrum of S^-1 A (S = K) lies in
[(1 - lam_i/Lam_{m+1})^2, 1 + c]; with S = K + c Pi^T K_r Pi it lies in
[(1 - lam_i/Lam_{m+1})^2, 1] for any K_r: a handful of iterations once
Lam_{m+1} is a few times max lam_i (studies/results/README.md).

The deflation space W comes from block Lanczos on N = K^-1 M with the same
factorization (K inner product; it grows until the Ritz pairs below
``ratio`` * max lam_i have converged to ``tol_ritz``, and keeps the Ritz
vectors up to ``keep`` * ``ratio`` * max lam_i), or is given by the caller
as modes (Lam, Phi) or a ``Deflation``.  Everything involving W is exact for
any W: with NW = K^-1 M W,

    W^T A_i W = W^T K W - 2 lam_i W^T M W + lam_i^2 (M W)^T NW + c (Pi W)^T K_r (Pi W),
    W^T A_i z = W^T (K z - 2 lam_i M z) + lam_i^2 NW^T M z + c (Pi W)^T K_r Pi z,

so nothing of size n x dim(W) is stored per mode.  All modes run together:
every K^-1 is one ``lu.solve`` on a Fortran-ordered block of right-hand
sides.  Massless DOFs (singular M) are fine: only K is factorized.

Accuracy.  Residuals are measured in the S^-1 norm, ||b - A u||_S^-1 /
||b||_S^-1 (the norm PCG controls; the Euclidean one mixes forces and
moments).  W = K^-1 Z U is accumulated along the iterations (each step
solves K^-1 Z p anyway), so the final check is that of the KKT system
c Pi^T K_r Pi u + Z w = b with K w = Z u.  CG stops at ``tol``; the
recomputed residual must be below max(100 tol, 1e-8), or at the rounding
level of evaluating A u (estimated from two ways of computing K^-1 Z u,
capped at 1e-6); otherwise ``SolverError``.  w is a small difference
(||w|| << ||u|| for a nearly right model and noise-free data), so its
relative accuracy is limited by rounding whatever the solver, while u
itself agrees closely with the direct solve (studies/results/README.md).
"""
from __future__ import annotations

import time

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp

from cre_nlp.errors import InputError, SolverError
from cre_nlp.model.linalg import symmetric_lu

#: the automatic deflation space holds the modes of (K, M) below RATIO * max(lam)
RATIO = 3.0
#: cap on the dimension of the automatic deflation space
MAX_DEFLATION = 240
#: Ritz vectors are converged at this relative residual
TOL_RITZ = 1e-2
#: the deflation space keeps the Ritz vectors with Lam <= KEEP * RATIO * max(lam)
KEEP = 1.5
#: a residual above the tolerance is accepted at the rounding level, if below this
ROUNDING_CAP = 1e-6


def factor_stiffness(K):
    """Sparse LU of the SPD stiffness with a symmetric ordering (as ``ParametricModel.factor_K``)."""
    K = sp.csc_matrix(K, dtype=float)
    K.sort_indices()
    try:
        return symmetric_lu(K)
    except RuntimeError:
        raise InputError("CRE localization (pcg): the stiffness matrix is singular: the structure is a "
                         "mechanism (add supports or check connectivity)") from None


def _solver(lu, counter=None):
    def solve(B):
        if counter is not None:
            counter.append(B.shape[1] if B.ndim == 2 else 1)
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
    w, Q = sla.eigh(Gs)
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
        self.solves = []  # widths of the block solves that built W (when known)

    @property
    def dim(self):
        return self.W.shape[1]

    def coarse(self, lam, c):
        return self.Gk - 2 * lam * self.Gm + lam**2 * self.Gn + c * self.Gb


def _sym(a):
    return 0.5 * (a + a.T)


def _multiplier(A):
    """x -> A x; a diagonal (lumped) matrix is applied as a vector."""
    A = sp.csc_matrix(A)
    d = A.diagonal()
    if A.nnz == np.count_nonzero(d) and np.count_nonzero(A.data) == A.nnz:
        return lambda X: d[:, None] * X if X.ndim == 2 else d * X
    return lambda X: A @ X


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
    V = np.empty((n, max_dim), order="F")  # column blocks V[:, :d] stay contiguous
    NV = np.empty((n, max_dim), order="F")
    H = np.zeros((max_dim, max_dim))
    Mx = _multiplier(M)
    V0 = _k_orthonormal(solve(Mx(rng.standard_normal((n, block)))), K)
    dp, d0, d = 0, 0, V0.shape[1]  # previous block V[:, dp:d0], last block V[:, d0:d]
    V[:, :d] = V0
    target = ratio * lam_max
    while True:
        Vj = V[:, d0:d]
        MVj = Mx(Vj)
        Y = solve(MVj)
        NV[:, d0:d] = Y
        Vd = V[:, :d]
        ynorm = np.sqrt(np.maximum(np.einsum("ij,ij->j", Y, MVj), 0.0))  # Y^T K Y = Y^T M V_j
        # Gram-Schmidt in the K inner product: first against the last two blocks only (the
        # block three-term recurrence: V^T K Y = V^T M V_j vanishes on older blocks in exact
        # arithmetic), then once against all of V.  The coefficients add up to H's new column.
        col = np.zeros((d, d - d0))
        col[dp:d] = V[:, dp:d].T @ MVj
        R = Y - V[:, dp:d] @ col[dp:d]
        C2 = Vd.T @ (K @ R)
        R -= Vd @ C2
        col += C2
        # Rayleigh-Ritz of N on span(V): V^T K N V = V^T M V = H; with full
        # reorthogonalization N V = V H + R E^T, R the part of N V_last outside V
        H[:d, d0:d] = col
        H[d0:d, :d] = col.T
        theta, S = sla.eigh(_sym(H[:d, :d]))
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
        dp, d0, d = d0, d, d + Vn.shape[1]
        V[:, d0:d] = Vn
    if keep is None:
        return V[:, :d], NV[:, :d], None, reach
    k = max(1, int(np.count_nonzero(ritz <= keep * target)))  # ritz is ascending
    return V[:, :d] @ S[:, :k], NV[:, :d] @ S[:, :k], ritz[:k], reach


def deflation_space(K, M, lam, idx, G, lu=None, ratio=RATIO, tol_ritz=TOL_RITZ, keep=KEEP, block=None):
    """The automatic ``Deflation`` of ``solve_pairs_pcg``, to reuse across calls with the same
    K, M, sensors and G (and measured eigenvalues no larger than max(lam))."""
    K = sp.csc_matrix(K)
    M = sp.csc_matrix(M)
    lu = factor_stiffness(K) if lu is None else lu
    q = len(np.atleast_1d(lam))
    b = block if block is not None else int(np.clip(q // 2, 4, 8))
    counter = []
    W, NW, ritz, reach = krylov_deflation(K, M, _solver(lu, counter), float(np.max(lam)), b, ratio=ratio,
                                          tol_ritz=tol_ritz, keep=keep)
    D = Deflation(W, NW, K, M, np.asarray(idx, dtype=np.int64), np.asarray(G, float), ritz=ritz,
                  reach=reach, Gk=np.eye(W.shape[1]))
    D.solves = counter
    return D


def solve_pairs_pcg(K, M, lam: np.ndarray, idx: np.ndarray, G: np.ndarray, um: np.ndarray, c: float, lu=None,
                    tol: float = 1e-10, maxiter: int = 500, deflation=None, ratio: float = RATIO,
                    block: int | None = None, info: dict | None = None, tol_ritz: float = TOL_RITZ,
                    keep: float = KEEP) -> tuple[np.ndarray, np.ndarray]:
    """Admissible pairs (U, W = U - V) of every mode by deflated PCG.

    Same inputs and outputs as ``localize.solve_pairs``: ``lam`` (q,), ``idx``
    sensor DOFs (m,), ``G`` = K_r (m, m), ``um`` (m, q), ``c`` = r/(1-r);
    returns U, W (n, q).  ``lu``: a factorization of K with a ``solve``
    method (e.g. ``ParametricModel.factor_K``; made here if None).
    ``deflation``: None (block Lanczos with ``ratio``, ``tol_ritz``, ``keep``,
    ``block``), a ``Deflation`` (see ``deflation_space``; reusable for the
    same K, M, sensors and G; any W gives the right answer, a poor one only
    more iterations) or (Lam, Phi), low modes of (K, M).  ``tol``: relative
    residual ||b - A u||_S^-1 / ||b||_S^-1 at which CG stops.
    ``info``: optional dict, filled with iterations per mode, deflation
    size, final residuals (in the S^-1 norm, S = K or K + c Pi^T K_r Pi, see
    the module docstring), rounding levels, block solves and timings.
    """
    K = sp.csc_matrix(K)
    M = sp.csc_matrix(M)
    lam = np.asarray(lam, float).reshape(-1)
    idx = np.asarray(idx, dtype=np.int64)
    G = np.asarray(G, float)
    um = np.asarray(um, float).reshape(len(idx), len(lam))
    if not c > 0:
        raise InputError(f"CRE localization (pcg): c = r/(1-r) must be > 0, got {c!r}")
    if lu is None:
        lu = factor_stiffness(K)
    counter = []
    solve = _solver(lu, counter)
    t0 = time.perf_counter()
    D = _deflation(deflation, K, M, lam, idx, G, lu, solve, ratio, tol_ritz, keep, block)
    t1 = time.perf_counter()
    pcg = _PairsPCG(K, M, lam, idx, G, um, c, D, solve, tol, maxiter)
    pcg.run()
    if info is not None:
        info.update({"iterations": pcg.iters.copy(), "deflation_dim": D.dim, "reach": D.reach,
                     "ritz": None if D.ritz is None else np.asarray(D.ritz).copy(),
                     "relative_residual": pcg.relres.copy(), "rounding_level": pcg.noise,
                     "seconds_deflation": t1 - t0, "seconds_cg": time.perf_counter() - t1,
                     "solves": (getattr(D, "solves", []), counter), "preconditioner": pcg.preconditioner})
    return pcg.result()


def _deflation(deflation, K, M, lam, idx, G, lu, solve, ratio, tol_ritz, keep, block):
    """The ``Deflation`` of ``solve_pairs_pcg``: built (None), given, or from modes (Lam, Phi)."""
    if deflation is None:
        return deflation_space(K, M, lam, idx, G, lu=lu, ratio=ratio, tol_ritz=tol_ritz, keep=keep, block=block)
    if isinstance(deflation, Deflation):
        return deflation
    n = K.shape[0]
    Lam, Phi = deflation
    Phi = np.asarray(Phi, float)
    Lam = np.atleast_1d(np.asarray(Lam, float))
    if Phi.ndim != 2 or Phi.shape[0] != n or Phi.shape[1] != len(Lam):
        raise InputError(f"CRE localization (pcg): deflation modes Phi must be (n_dofs, n_modes) = "
                         f"({n}, {len(Lam)}), got {Phi.shape}")
    return Deflation(Phi, solve(_multiplier(M)(Phi)), K, M, idx, G, ritz=Lam,
                     reach=float(np.max(Lam)) if len(Lam) else 0.0)


class _PairsPCG:
    """The deflated PCG of every mode's A_i u_i = b_i (see the module docstring), all
    modes as columns of one block: X = U, T = K^-1 Z X (= W), R = B - A X, Z = S^-1 R."""

    def __init__(self, K, M, lam, idx, G, um, c, D, solve, tol, maxiter):
        n, q = K.shape[0], len(lam)
        self.K, self.lam, self.idx, self.G, self.c, self.D = K, lam, idx, G, c, D
        self.solve, self.Mx = solve, _multiplier(M)
        self.tol, self.maxiter = tol, maxiter
        self.Ef = self._coarse_factors()
        Bv = np.zeros((n, q))
        Bv[idx, :] = c * (G @ um)
        if not np.all(np.any(Bv != 0, axis=0)):
            raise InputError("CRE localization (pcg): a measured shape is zero")
        self.Bv = Bv
        self.iters = np.zeros(q, dtype=int)
        KB = self._one_level(um)
        # coarse initial guess x0 = W E^-1 W^T b (so W^T r0 = 0).  A x0 is evaluated like every
        # other product with A (not from the Gram matrices), so that the recursive and the true
        # residuals stay consistent.
        self.X = D.W @ self.coarse_solve(D.W.T @ Bv, range(q))
        AX, self.T = self.apply_A(self.X, lam)
        self.R = Bv - AX
        self.Z = self.precond(self.R)
        self.bnorm = np.sqrt(np.maximum(np.einsum("ij,ij->j", Bv, self.precond(Bv, KB)), 0.0))  # ||b||_{S^-1}
        self.relres = np.sqrt(np.maximum(np.einsum("ij,ij->j", self.R, self.Z), 0.0)) / self.bnorm
        self.check = max(100 * tol, 1e-8)
        self.noise = np.zeros(q)
        self.stale = np.ones(q, dtype=bool)  # noise[i] not computed for the current u_i

    @property
    def preconditioner(self):
        return "K + c Pi^T K_r Pi" if self.sensor_term else "K"

    # ------------------------------------------------------------ the operators
    def _coarse_factors(self):
        """Cholesky factors of the coarse matrices E_i = W^T A_i W (small, dense)."""
        Ef = []
        for i in range(len(self.lam)):
            E = self.D.coarse(self.lam[i], self.c)
            try:
                Ef.append(sla.cho_factor(E))
            except sla.LinAlgError:
                raise SolverError(f"CRE localization (pcg): coarse matrix of mode {i + 1} is not positive "
                                  f"definite (deflation space of dimension {self.D.dim} is degenerate)") from None
        return Ef

    def _one_level(self, um):
        """Choose the one-level preconditioner S; returns K^-1 B.

        S = K, or K + c Pi^T K_r Pi when K_r is far from the Guyan stiffness.  If
        K_r = (Pi K^-1 Pi^T)^-1, then b^T K^-1 b = c^2 um^T K_r um for every mode (and
        Pi^T K_r Pi <= K, so K is enough); otherwise (e.g. the weighting by the stated noise,
        whose eigenvalues relative to the Guyan stiffness span many decades) the sensor term
        would spread the spectrum and S = K + c Pi^T K_r Pi is used, applied by the Woodbury
        formula with X = K^-1 Pi^T (one more block solve of m columns):
        S^-1 r = K^-1 r - X (I + c K_r F)^-1 c K_r (K^-1 r)[idx],  F = Pi K^-1 Pi^T = X[idx]."""
        c, G, idx, n = self.c, self.G, self.idx, self.K.shape[0]
        KB = self.solve(self.Bv)
        guyan = np.einsum("ij,ij->j", self.Bv, KB) / (c * c * np.einsum("ij,ik,kj->j", um, G, um))
        self.sensor_term = not np.allclose(guyan, 1.0, rtol=1e-6, atol=0.0)
        if self.sensor_term:
            Pt = np.zeros((n, len(idx)))
            Pt[idx, np.arange(len(idx))] = 1.0
            self.Xs = self.solve(Pt)
            del Pt
            Fs = _sym(self.Xs[idx, :])
            self.wood = sla.solve(np.eye(len(idx)) + c * (G @ Fs), c * G)
        return KB

    def apply_A(self, X, lams):
        """A_i x_i for every column; returns (A X, K^-1 Z X).  A x = Z x - lam M K^-1 Z x + c B x
        (= Z K^-1 Z x, with K (K^-1 Z x) = Z x used once more)."""
        ZX = self.K @ X - self.Mx(X) * lams
        T = self.solve(ZX)
        AX = ZX - self.Mx(T) * lams
        AX[self.idx, :] += self.c * (self.G @ X[self.idx, :])
        return AX, T

    def coarse_solve(self, Rk, cols):
        out = np.empty_like(Rk)
        for j, i in enumerate(cols):
            out[:, j] = sla.cho_solve(self.Ef[i], Rk[:, j])
        return out

    def precond(self, Rb, Zb=None):
        """S^-1 r for every column (Zb = K^-1 r if already known)."""
        Zb = self.solve(Rb) if Zb is None else Zb
        if self.sensor_term:
            Zb = Zb - self.Xs @ (self.wood @ Zb[self.idx, :])
        return Zb

    def precondition(self, Zc, lams, cols):
        """A-DEF2 two-level preconditioner: y = P^T S^-1 r + Q r, Q = W E^-1 W^T, P^T = I - Q A.
        With z = S^-1 r: W^T A z - W^T r = W^T (-2 lam M z) + lam^2 NW^T M z (+ c (Pi W)^T K_r Pi z
        if S = K; the term cancels for S = K + c Pi^T K_r Pi), and y = z - W E^-1 (W^T A z - W^T r)."""
        D = self.D
        Mz = self.Mx(Zc)
        rhs = (D.W.T @ Mz) * (-2 * lams) + (D.NW.T @ Mz) * lams**2
        if not self.sensor_term:
            rhs += self.c * (D.PW.T @ (self.G @ Zc[self.idx, :]))
        return Zc - D.W @ self.coarse_solve(rhs, cols)

    # ------------------------------------------------------------ the iterations
    def cg(self, cols):
        """PCG (A-DEF2 preconditioner) on columns ``cols`` from X, T, R, Z; updates X and T
        in place (T accumulated from the K^-1 Z p of every step).

        A column stops at ||r||_{K^-1} <= tol ||b||_{K^-1}, or when rounding
        dominates: the residual stalls for 3 steps, or grows tenfold in one step
        (then that step is undone).
        """
        X, T, iters, tol, bnorm = self.X, self.T, self.iters, self.tol, self.bnorm
        cols = np.asarray(cols)
        lams = self.lam[cols]
        Xc = X[:, cols].copy()
        Tc = T[:, cols].copy()
        Rc, Zc = self.R[:, cols], self.Z[:, cols]
        Pc = self.precondition(Zc, lams, cols)
        rz = np.einsum("ij,ij->j", Rc, Pc)
        best = np.sqrt(np.maximum(np.einsum("ij,ij->j", Rc, Zc), 0.0)) / bnorm[cols]
        stall = np.zeros(len(cols), dtype=int)
        while len(cols):
            AP, TP = self.apply_A(Pc, lams)
            pap = np.einsum("ij,ij->j", Pc, AP)
            alpha = np.where(pap > 0, rz / np.where(pap > 0, pap, 1.0), 0.0)
            Xc += Pc * alpha
            Tc += TP * alpha
            Rc = Rc - AP * alpha
            iters[cols] += 1
            Zc = self.precond(Rc)
            rel = np.sqrt(np.maximum(np.einsum("ij,ij->j", Rc, Zc), 0.0)) / bnorm[cols]
            better = rel < best
            grew = rel > 10 * best
            if grew.any():  # rounding took over: undo this step
                Xc[:, grew] -= Pc[:, grew] * alpha[grew]
                Tc[:, grew] -= TP[:, grew] * alpha[grew]
            best = np.where(better, rel, best)
            stall = np.where(better, 0, stall + 1)
            stop = (rel <= tol) | grew | (stall >= 3) | (pap <= 0) | (iters[cols] >= self.maxiter)
            if stop.any():
                X[:, cols[stop]] = Xc[:, stop]
                T[:, cols[stop]] = Tc[:, stop]
                live = ~stop
                cols, lams, Xc, Tc, Rc, Zc, Pc = (cols[live], lams[live], Xc[:, live], Tc[:, live],
                                                  Rc[:, live], Zc[:, live], Pc[:, live])
                rz, best, stall = rz[live], best[live], stall[live]
                if not len(cols):
                    return
            Yc = self.precondition(Zc, lams, cols)
            rz_new = np.einsum("ij,ij->j", Rc, Yc)
            beta = rz_new / rz
            rz = rz_new
            Pc = Yc + Pc * beta

    def true_residual(self, cols):
        """Recompute R = B - A U (A u = Z u - lam M T + c B u with the accumulated T = K^-1 Z u),
        Z = K^-1 R and the relative residual of columns ``cols``."""
        lc = self.lam[cols]
        Xc = self.X[:, cols]
        AX = self.K @ Xc - self.Mx(Xc) * lc - self.Mx(self.T[:, cols]) * lc
        AX[self.idx, :] += self.c * (self.G @ Xc[self.idx, :])
        self.R[:, cols] = self.Bv[:, cols] - AX
        self.Z[:, cols] = self.precond(self.R[:, cols])
        self.relres[cols] = (np.sqrt(np.maximum(np.einsum("ij,ij->j", self.R[:, cols], self.Z[:, cols]), 0.0))
                             / self.bnorm[cols])

    def rounding_level(self, cols):
        """Relative size of rounding in the residual of columns ``cols``: the difference between
        two ways of evaluating it (K^-1 Z u as a solve of Z u, and as u - lam K^-1 M u)."""
        lc = self.lam[cols]
        Dt = self.X[:, cols] - self.solve(self.Mx(self.X[:, cols])) * lc - self.T[:, cols]
        DR = self.K @ Dt - self.Mx(Dt) * lc
        self.noise[cols] = np.sqrt(np.maximum(np.einsum("ij,ij->j", DR, self.precond(DR)), 0.0)) / self.bnorm[cols]
        self.stale[cols] = False

    def failing(self, cols):
        """Columns whose residual is above the tolerance and above the rounding level."""
        cols = cols[self.relres[cols] > self.check]
        if len(cols):
            if self.stale[cols].any():
                self.rounding_level(cols[self.stale[cols]])
            cols = cols[self.relres[cols] > np.minimum(self.noise[cols], ROUNDING_CAP)]
        return cols

    def run(self):
        """CG, then restarts from the true residual while they help."""
        todo = np.flatnonzero(self.relres > self.tol)
        for attempt in range(4):
            if not len(todo):
                break
            before = self.relres[todo].copy()
            self.cg(todo)
            self.stale[todo] = True
            self.true_residual(todo)
            progress = self.relres[todo] < 0.5 * before
            todo = self.failing(todo[progress & (self.iters[todo] < self.maxiter)])
        self.bad = self.failing(np.flatnonzero(self.relres > self.check))

    def result(self):
        """(U, W), or ``SolverError`` for a mode that did not converge or non-finite values."""
        if len(self.bad):
            i = self.bad[0]
            raise SolverError(f"CRE localization (pcg): mode {i + 1} did not converge: relative residual "
                              f"||b - A u||_S^-1 / ||b||_S^-1 = {self.relres[i]:.2e} after {self.iters[i]} "
                              f"iterations (tolerance {self.check:.0e}, rounding level {self.noise[i]:.1e}, "
                              f"maxiter {self.maxiter}, deflation space of dimension {self.D.dim}, "
                              f"preconditioner S = {self.preconditioner}); try a larger deflation space "
                              f"(ratio) or method='direct'")
        if not (np.all(np.isfinite(self.X)) and np.all(np.isfinite(self.T))):
            raise SolverError("CRE localization (pcg): non-finite values in the solution")
        return self.X, self.T
