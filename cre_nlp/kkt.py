"""The CRE admissible-pair system of every measured mode, and its solvers.

For mode i (lam_i, Pi u_meas,i), the pair (u_i, v_i) minimizing eq. 12 under
eq. 13 satisfies, with w_i = u_i - v_i (the multiplier of K v = lam M u) and
c = r/(1-r), the symmetric KKT system

    A_i [u; w] = b_i,   A_i = [[c Pi^T G Pi, Z_i], [Z_i, -K]],   Z_i = K - lam_i M,
                        b_i = [c Pi^T G um_i; 0]

(G: the norm on the measured DOFs, the Guyan stiffness K_r or the std
weighting).  Eliminating w gives eq. 15.  This module is the only place that
assembles A_i.  ``CRESystem`` holds A_i of every mode at one parameter point
and solves with it, by the method chosen by size in ``choose_method``:

* ``"dense"``  (n <= DENSE_LIMIT): the explicit inverse of A_i (candidate
  scoring then costs matrix products);
* ``"direct"`` (n <= DIRECT_LIMIT, and a sparse enough norm G): a sparse
  symmetric factorization of A_i without pivoting, in K's fill-reducing
  order with each DOF's (w_k, u_k) pair adjacent, w first, and the sensors
  last.  A_i is then close to quasi-definite (the w block -K is negative
  definite, the Schur complement on u, c Pi^T G Pi + Z K^-1 Z, positive
  definite), so the pivots are -k_kk and z_kk^2 / k_kk + ..., and the fill is
  that of K four times over (far below SuperLU's own COLAMD ordering with
  pivoting; see studies/results/README.md).  Every solve is checked by its
  residual, refined once, and redone with a pivoting LU if still inaccurate;
* ``"pcg"``    (above): the pairs by the deflated PCG of ``krylov`` on one
  factorization of K; solves with other right-hand sides (candidate scoring)
  factorize A_i as in "direct", once per mode, on first use.

Every consumer (localization, candidate scoring, the eliminated CRE, the
Monte Carlo loops) goes through one ``CRESystem`` per parameter point, so a
factorization is made once and reused.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .errors import SolverError

#: DOFs up to which the KKT systems are solved densely
DENSE_LIMIT = 120
#: DOFs up to which the admissible pairs are solved by the sparse factorization (deflated PCG above)
DIRECT_LIMIT = 50000
#: a dense norm G on more sensors than this makes the factorization's last block too big: PCG pairs
DENSE_NORM_SENSORS = 300
#: relative residual of a KKT solve that is accepted (else refined once, then a pivoting LU)
SOLVE_TOL = 1e-9


def choose_method(n, method="auto", G=None):
    """The solver for a model of ``n`` DOFs: "dense", "direct" or "pcg"."""
    if method != "auto":
        if method not in ("dense", "direct", "pcg"):
            raise ValueError(f"KKT method must be 'auto', 'dense', 'direct' or 'pcg', got {method!r}")
        return method
    if n <= DENSE_LIMIT:
        return "dense"
    G = None if G is None else np.asarray(G)
    dense_norm = G is not None and np.count_nonzero(G - np.diag(np.diag(G))) and len(G) > DENSE_NORM_SENSORS
    return "direct" if n <= DIRECT_LIMIT and not dense_norm else "pcg"


def kkt_ordering(lu_K, idx, n):
    """The symmetric ordering of A_i's unknowns [u; w]: K's fill-reducing order (from its
    factorization ``lu_K``), sensors last, each DOF's w before its u."""
    order = np.argsort(lu_K.perm_c)
    sensor = np.zeros(n, dtype=bool)
    sensor[idx] = True
    order = np.concatenate([order[~sensor[order]], order[sensor[order]]])
    perm = np.empty(2 * n, dtype=np.int64)
    perm[0::2] = n + order
    perm[1::2] = order
    return perm


def measurement_block(n, idx, G, c):
    """c Pi^T G Pi as a sparse (n, n) matrix."""
    m = len(idx)
    Pt = sp.csc_matrix((np.ones(m), (idx, np.arange(m))), shape=(n, m))
    return (Pt @ sp.csc_matrix(c * np.asarray(G)) @ Pt.T).tocsc()


def kkt_matrix(K, M, lam, A11):
    """A_i for one mode (sparse, CSC, sorted indices); ``A11`` from ``measurement_block``."""
    Z = (K - lam * M).tocsc()
    A = sp.bmat([[A11, Z], [Z, -K]], format="csc")
    A.sort_indices()
    return A


class CRESystem:
    """A_i of every mode at one point: K, M (sparse), lam (q,), sensor DOFs
    ``idx``, norm ``G`` (m, m), ``c`` = r/(1-r).  ``lu_K``: a factorization of
    K for the PCG path (made when needed)."""

    def __init__(self, K, M, lam, idx, G, c, method="auto", lu_K=None):
        self.K, self.M = sp.csc_matrix(K), sp.csc_matrix(M)
        self.lam = np.asarray(lam, float).reshape(-1)
        self.idx = np.asarray(idx, dtype=np.int64)
        self.G = np.asarray(G, float)
        self.c = float(c)
        self.n = self.K.shape[0]
        self.q = len(self.lam)
        self.method = choose_method(self.n, method, self.G)
        self.lu_K = lu_K
        self._fac = [None] * self.q
        self._A11 = None
        self._checked = [False] * self.q  # the ordered factorization of mode i passed its residual check
        self._order = self._inverse_order = None
        self.factorizations = 0  # counts the KKT factorizations made (for tests and benchmarks)

    # ------------------------------------------------------------ pieces
    def rhs(self, um):
        """b_i of every mode as (2n, q)."""
        b = np.zeros((2 * self.n, self.q))
        b[self.idx, :] = self.c * (self.G @ np.asarray(um, float))
        return b

    def matrix(self, i):
        if self._A11 is None:
            self._A11 = measurement_block(self.n, self.idx, self.G, self.c)
        return kkt_matrix(self.K, self.M, self.lam[i], self._A11)

    def _perm(self):
        if self._order is None:
            if self.lu_K is None:
                K = self.K.copy()
                K.sort_indices()
                self.lu_K = spla.splu(K, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                                      options={"SymmetricMode": True})
            self._order = kkt_ordering(self.lu_K, self.idx, self.n)
            self._inverse_order = np.argsort(self._order)
        return self._order

    def factor(self, i, pivoting=False):
        """The factorization of A_i (made on first use, then reused)."""
        f = self._fac[i]
        if f is None or (pivoting and f[0] == "ordered"):
            self.factorizations += 1
            if self.method == "dense":
                A = self.matrix(i).toarray()
                try:
                    inv = np.linalg.inv(A)
                except np.linalg.LinAlgError:
                    raise SolverError(f"CRE localization: KKT system of mode {i + 1} is singular") from None
                if not np.all(np.isfinite(inv)):
                    raise SolverError(f"CRE localization: KKT system of mode {i + 1} is singular")
                f = ("inverse", inv)
            elif pivoting:
                try:
                    f = ("pivoting", spla.splu(self.matrix(i), permc_spec="COLAMD"))
                except RuntimeError as exc:
                    raise SolverError(f"CRE localization: KKT system of mode {i + 1} is singular ({exc})") from None
            else:
                perm = self._perm()
                A = self.matrix(i)[perm][:, perm].tocsc()
                A.sort_indices()
                try:
                    f = ("ordered", spla.splu(A, permc_spec="NATURAL", diag_pivot_thresh=0.0,
                                              options={"SymmetricMode": True}))
                except RuntimeError:  # a zero pivot: the pivoting LU
                    return self.factor(i, pivoting=True)
            self._fac[i] = f
        return f

    def solve(self, i, rhs):
        """A_i^-1 rhs (rhs: (2n,) or (2n, k)), checked by its residual."""
        rhs = np.asarray(rhs, float)
        kind, f = self.factor(i)
        if kind == "inverse":
            x = f @ rhs
        elif kind == "pivoting":
            x = f.solve(rhs)
        else:
            x = self._ordered_solve(i, f, rhs)
        if not np.all(np.isfinite(x)):
            raise SolverError(f"CRE localization: KKT solve of mode {i + 1} gave non-finite values")
        return x

    def _ordered_solve(self, i, f, rhs):
        """Solve without pivoting; the first solve of each factorization is checked by its
        residual (a factorization's backward error does not depend on the right-hand side)."""
        perm, inv = self._perm(), self._inverse_order
        x = f.solve(rhs[perm])[inv]
        if self._checked[i]:
            return x
        A = self.matrix(i)
        scale = max(float(np.abs(rhs).max()), 1e-300)
        r = rhs - A @ x
        if np.abs(r).max() > SOLVE_TOL * scale:
            x = x + f.solve(r[perm])[inv]  # one step of refinement
            r = rhs - A @ x
            if np.abs(r).max() > SOLVE_TOL * scale:  # not accurate without pivoting: factorize with it
                return self.factor(i, pivoting=True)[1].solve(rhs)
        self._checked[i] = True
        return x

    # ------------------------------------------------------------ the pairs
    def pairs(self, um):
        """Admissible pairs of every mode for measured shapes ``um`` (m, q): (U, W), W = U - V."""
        n = self.n
        um = np.asarray(um, float)
        if self.method == "pcg" and all(f is None for f in self._fac):
            from .krylov import solve_pairs_pcg

            return solve_pairs_pcg(self.K, self.M, self.lam, self.idx, self.G, um, self.c, lu=self.lu_K)
        b = self.rhs(um)
        X = np.column_stack([self.solve(i, b[:, i]) for i in range(self.q)])
        return X[:n].copy(), X[n:].copy()

    def objective(self, U, W, um):
        """sum_i E_i^2 (eq. 12) of the pairs (U, W)."""
        res = U[self.idx, :] - um
        return float(np.einsum("ij,ij->", W, self.K @ W) + self.c * np.einsum("ij,ik,kj->", res, self.G, res))
