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

* ``"dense"``  (n <= DENSE_LIMIT): LU of the dense A_i, all modes batched for
  the pairs;
* ``"direct"`` (n <= DIRECT_LIMIT): sparse LU of A_i (SuperLU, COLAMD);
* ``"pcg"``    (above): the pairs by the deflated PCG of ``krylov`` on one
  factorization of K; solves with other right-hand sides (candidate scoring)
  still factorize A_i sparsely, once per mode, on first use.

Every consumer (localization, candidate scoring, the eliminated CRE, the
Monte Carlo loops) goes through one ``CRESystem`` per parameter point, so a
factorization is made once and reused.
"""
from __future__ import annotations

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .errors import SolverError

#: DOFs up to which the KKT systems are solved densely
DENSE_LIMIT = 400
#: DOFs up to which the admissible pairs are solved by sparse LU (deflated PCG above)
DIRECT_LIMIT = 2000


def choose_method(n, method="auto"):
    """The solver for a model of ``n`` DOFs: "dense", "direct" or "pcg"."""
    if method != "auto":
        if method not in ("dense", "direct", "pcg"):
            raise ValueError(f"KKT method must be 'auto', 'dense', 'direct' or 'pcg', got {method!r}")
        return method
    return "dense" if n <= DENSE_LIMIT else "direct" if n <= DIRECT_LIMIT else "pcg"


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
        self.method = choose_method(self.n, method)
        self.lu_K = lu_K
        self._fac = [None] * self.q
        self._A11 = None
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

    def factor(self, i):
        """The factorization of A_i (made on first use, then reused)."""
        f = self._fac[i]
        if f is None:
            self.factorizations += 1
            if self.method == "dense":
                A = self.matrix(i).toarray()
                try:
                    f = ("dense", sla.lu_factor(A, check_finite=False))
                except (ValueError, sla.LinAlgError):
                    raise SolverError(f"CRE localization: KKT system of mode {i + 1} is singular") from None
                if not np.all(np.isfinite(f[1][0])) or np.min(np.abs(np.diag(f[1][0]))) == 0.0:
                    raise SolverError(f"CRE localization: KKT system of mode {i + 1} is singular")
            else:
                try:
                    f = ("sparse", spla.splu(self.matrix(i), permc_spec="COLAMD"))
                except RuntimeError as exc:
                    raise SolverError(f"CRE localization: KKT system of mode {i + 1} is singular ({exc})") from None
            self._fac[i] = f
        return f

    def solve(self, i, rhs):
        """A_i^-1 rhs (rhs: (2n,) or (2n, k))."""
        kind, f = self.factor(i)
        x = sla.lu_solve(f, rhs, check_finite=False) if kind == "dense" else f.solve(np.asarray(rhs, float))
        if not np.all(np.isfinite(x)):
            raise SolverError(f"CRE localization: KKT solve of mode {i + 1} gave non-finite values")
        return x

    # ------------------------------------------------------------ the pairs
    def pairs(self, um):
        """Admissible pairs of every mode for measured shapes ``um`` (m, q): (U, W), W = U - V."""
        n = self.n
        um = np.asarray(um, float)
        if self.method == "pcg" and all(f is None for f in self._fac):
            from .krylov import solve_pairs_pcg

            return solve_pairs_pcg(self.K, self.M, self.lam, self.idx, self.G, um, self.c, lu=self.lu_K)
        if self.method == "dense" and all(f is None for f in self._fac):
            return self._pairs_batched(um)
        b = self.rhs(um)
        X = np.column_stack([self.solve(i, b[:, i]) for i in range(self.q)])
        return X[:n].copy(), X[n:].copy()

    def _pairs_batched(self, um):
        """Dense, all modes in one batched solve (no factorization kept)."""
        K, M = self.K.toarray(), self.M.toarray()
        n, q = self.n, self.q
        A = np.zeros((q, 2 * n, 2 * n))
        Z = K[None, :, :] - self.lam[:, None, None] * M[None, :, :]
        A[:, :n, n:] = Z
        A[:, n:, :n] = Z
        A[:, n:, n:] = -K
        A[:, self.idx[:, None], self.idx[None, :]] += self.c * self.G
        b = self.rhs(um).T
        try:
            x = np.linalg.solve(A, b[:, :, None])[:, :, 0]
        except np.linalg.LinAlgError:
            raise SolverError("CRE localization: a KKT system is singular") from None
        if not np.all(np.isfinite(x)):
            raise SolverError("CRE localization: a KKT solve gave non-finite values")
        return x[:, :n].T.copy(), x[:, n:].T.copy()

    def objective(self, U, W, um):
        """sum_i E_i^2 (eq. 12) of the pairs (U, W)."""
        res = U[self.idx, :] - um
        return float(np.einsum("ij,ij->", W, self.K @ W) + self.c * np.einsum("ij,ik,kj->", res, self.G, res))
