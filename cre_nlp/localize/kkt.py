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

* ``"dense"``  (n <= KKT_DENSE_LIMIT): the explicit inverse of A_i (candidate
  scoring then costs matrix products);
* ``"direct"`` (n <= KKT_DIRECT_LIMIT, and a sparse enough norm G): a sparse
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

A Guyan norm G = K_r (the paper's choice) is dense on the sensors: in A_i it
is a dense m x m block, which the factorization must order last, and whose
fill reaches every row (at 10^4 DOFs and 1,170 sensors: 8.9 M nonzeros).  When
G is the Guyan reduction of A_i's own K (checked, ``is_guyan``), the
factorization uses instead the sparse system with the slave DOFs' static
displacements s as extra unknowns: since x_m^T K_r x_m = min_s [x_m; s]^T K
[x_m; s],

    [[c Pi^T K_mm Pi, Z_i, c Pi^T K_ms],
     [Z_i,           -K,   0         ],  [u; w; s] = [b_u; b_w; 0]
     [c K_sm Pi,      0,   c K_ss    ]]

has the same (u, w) for any right-hand side, and K's pattern in every block:
2.0 M nonzeros at 10^4 DOFs, factorized 6x faster (``augmented``).  Its
solves are checked against A_i itself like the others.

Every consumer (localization, candidate scoring, the eliminated CRE, the
Monte Carlo loops) goes through one ``CRESystem`` per parameter point, so a
factorization is made once and reused.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from cre_nlp.errors import SolverError
from cre_nlp.model.linalg import (
    DENSE_NORM_SENSORS,
    KKT_DENSE_LIMIT,
    KKT_DIRECT_LIMIT,
    symmetric_lu,
)

#: relative residual of a KKT solve that is accepted (else refined once, then a pivoting LU)
SOLVE_TOL = 1e-9
#: sensors from which a Guyan norm is factorized through K (the sparse augmented system): the
#: 6 modes' factorizations and inverse blocks of the building frames took 0.07 s dense vs 0.12 s
#: augmented at 49 sensors (357 DOFs), 0.22 vs 0.17 s at 99 (759), 3.2 vs 1.1 s at 360 (3,000)
AUGMENTED_SENSORS = 75
#: relative agreement of G with K's Guyan reduction for the augmented system to be used
GUYAN_MATCH = 1e-9


def is_diagonal(G):
    """Whether the matrix G has no off-diagonal entry."""
    G = np.asarray(G)
    return not np.count_nonzero(G - np.diag(np.diag(G)))


def choose_method(n, method="auto", G=None):
    """The solver for a model of ``n`` DOFs: "dense", "direct" or "pcg"."""
    if method != "auto":
        if method not in ("dense", "direct", "pcg"):
            raise ValueError(f"KKT method must be 'auto', 'dense', 'direct' or 'pcg', got {method!r}")
        return method
    if n <= KKT_DENSE_LIMIT:
        return "dense"
    G = None if G is None else np.asarray(G)
    dense_norm = G is not None and not is_diagonal(G) and len(G) > DENSE_NORM_SENSORS
    return "direct" if n <= KKT_DIRECT_LIMIT and not dense_norm else "pcg"


def kkt_ordering(lu_K, idx, n, sensors_last=True):
    """The symmetric ordering of A_i's unknowns [u; w]: K's fill-reducing order (from its
    factorization ``lu_K``), each DOF's w before its u, and the sensors last when
    ``sensors_last`` (a norm G with off-diagonal entries couples them all: its block is
    dense).  A diagonal G adds nothing to K's pattern, so K's order serves as it is (at
    10^4 DOFs a ninth of the fill of the sensors-last order; studies/results/README.md)."""
    order = np.argsort(lu_K.perm_c)
    if sensors_last:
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


def trailing_schur(lu, k):
    """The Schur complement of all but the last ``k`` unknowns of a matrix factorized by
    SuperLU without pivoting (``lu``): the trailing blocks' product L_22 U_22 (dense k x k);
    None if SuperLU did pivot (a zero diagonal) or the product is not finite."""
    if not np.array_equal(lu.perm_r, np.arange(lu.shape[0])):
        return None
    S = lu.L[-k:, -k:].toarray() @ lu.U[-k:, -k:].toarray()
    return S if np.all(np.isfinite(S)) else None


def is_guyan(K, idx, G, tol=GUYAN_MATCH):
    """Whether G is the Guyan reduction of K on the DOFs ``idx`` (K_mm - K_ms K_ss^-1 K_sm),
    checked on three random vectors to relative ``tol``."""
    K = sp.csc_matrix(K)
    n, idx = K.shape[0], np.asarray(idx, dtype=np.int64)
    slave = np.setdiff1d(np.arange(n), idx)
    G = np.asarray(G, float)
    if G.shape != (len(idx), len(idx)) or not slave.size:
        return False
    x = np.random.default_rng(0).standard_normal((len(idx), 3))
    Kss = K[slave][:, slave].tocsc()
    try:
        y = spla.splu(Kss).solve(np.asarray((K[slave][:, idx] @ x), float))
    except RuntimeError:  # K_ss singular: no Guyan reduction
        return False
    Kr_x = K[idx][:, idx] @ x - K[idx][:, slave] @ y
    return bool(np.abs(Kr_x - G @ x).max() <= tol * max(np.abs(Kr_x).max(), 1e-300))


class _Augmented:
    """A_i with the Guyan norm through K's slave block (see the module's text): the constant
    blocks, and the ordering of [u; w; s] (K's fill-reducing order, each DOF's w, s, u)."""

    def __init__(self, K, idx, c, lu_K):
        n = K.shape[0]
        self.n, self.slave = n, np.setdiff1d(np.arange(n), idx)
        m, ns = len(idx), len(self.slave)
        Em = sp.csc_matrix((np.ones(m), (idx, np.arange(m))), shape=(n, m))
        Es = sp.csc_matrix((np.ones(ns), (self.slave, np.arange(ns))), shape=(n, ns))
        KEs = K @ Es
        self.uu = (c * (Em @ (Em.T @ K @ Em) @ Em.T)).tocsc()
        self.us = (c * (Em @ (Em.T @ KEs))).tocsc()
        self.ss = (c * (Es.T @ KEs)).tocsc()
        order = np.argsort(lu_K.perm_c)
        s_of = np.full(n, -1, dtype=np.int64)
        s_of[self.slave] = 2 * n + np.arange(ns)
        per_dof = np.stack([n + order, s_of[order], order], axis=1).ravel()  # w, s, u of each DOF
        self.perm = per_dof[per_dof >= 0]

    def matrix(self, K, Z):
        """The augmented matrix of one mode (unknowns u, w, s; not reordered)."""
        return sp.bmat([[self.uu, Z, self.us], [Z, -K, None], [self.us.T, None, self.ss]], format="csc")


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
        self.diagonal = is_diagonal(self.G)  # a diagonal norm: K's order, no augmented system
        self.method = choose_method(self.n, method, self.G)
        self.lu_K = lu_K
        self._fac = [None] * self.q
        self._A11 = None
        self._checked = [False] * self.q  # the ordered factorization of mode i passed its residual check
        self._order = None
        self._aug = None  # the augmented system (``_augmented``), False when it does not apply
        self._reserved = np.zeros(0, dtype=np.int64)  # unknowns every inverse block also covers
        self._blocks = [None] * self.q  # per mode: (sorted unknowns, their block of A_i^-1)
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
                self.lu_K = symmetric_lu(K)
            self._order = kkt_ordering(self.lu_K, self.idx, self.n, sensors_last=not self.diagonal)
        return self._order

    def _augmented(self):
        """The augmented system for a Guyan norm of this K on many sensors, or None."""
        if self._aug is None:
            self._aug = False
            if len(self.idx) >= AUGMENTED_SENSORS and not self.diagonal and is_guyan(self.K, self.idx, self.G):
                self._perm()
                self._aug = _Augmented(self.K, self.idx, self.c, self.lu_K)
        return self._aug or None

    def factor(self, i, pivoting=False, last=None):
        """The factorization of A_i (made on first use, then reused): (kind, factor,
        ordering).  ``last``: unknowns of [u; w] ordered last in a new factorization without
        pivoting, which replaces the one made before (``inverse_block``)."""
        f = self._fac[i]
        if f is None or (pivoting and f[0] in ("ordered", "augmented")) or (last is not None and not pivoting):
            self.factorizations += 1
            if self.method == "dense":
                A = self.matrix(i).toarray()
                try:
                    inv = np.linalg.inv(A)
                except np.linalg.LinAlgError:
                    raise SolverError(f"CRE localization: KKT system of mode {i + 1} is singular") from None
                if not np.all(np.isfinite(inv)):
                    raise SolverError(f"CRE localization: KKT system of mode {i + 1} is singular")
                f = ("inverse", inv, None)
            elif pivoting:
                try:
                    f = ("pivoting", spla.splu(self.matrix(i), permc_spec="COLAMD"), None)
                except RuntimeError as exc:
                    raise SolverError(f"CRE localization: KKT system of mode {i + 1} is singular ({exc})") from None
            else:
                aug = self._augmented()
                if aug is not None:
                    kind, A, perm = "augmented", aug.matrix(self.K, (self.K - self.lam[i] * self.M).tocsc()), aug.perm
                else:
                    kind, A, perm = "ordered", self.matrix(i), self._perm()
                if last is not None:  # moved last in their own order (each DOF's w before its u)
                    at_end = np.zeros(A.shape[0], dtype=bool)
                    at_end[np.asarray(last)] = True
                    perm = np.concatenate([perm[~at_end[perm]], perm[at_end[perm]]])
                A = A[perm][:, perm].tocsc()
                A.sort_indices()
                try:
                    f = (kind, symmetric_lu(A, "NATURAL"), perm)
                except RuntimeError:  # a zero pivot: the pivoting LU
                    return self.factor(i, pivoting=True)
                self._checked[i] = False
            self._fac[i] = f
        return f

    def solve(self, i, rhs):
        """A_i^-1 rhs (rhs: (2n,) or (2n, k)), checked by its residual."""
        rhs = np.asarray(rhs, float)
        f = self.factor(i)
        if f[0] == "inverse":
            x = f[1] @ rhs
        elif f[0] == "pivoting":
            x = f[1].solve(rhs)
        else:
            x = self._ordered_solve(i, f, rhs)
        if not np.all(np.isfinite(x)):
            raise SolverError(f"CRE localization: KKT solve of mode {i + 1} gave non-finite values")
        return x

    def _raw(self, f, rhs):
        """A solve with a factorization without pivoting (of A_i or its augmented system)."""
        _, lu, perm = f
        full = np.zeros((len(perm),) + rhs.shape[1:])
        full[: 2 * self.n] = rhs
        x = np.empty_like(full)
        x[perm] = lu.solve(full[perm])
        return x[: 2 * self.n]

    def _ordered_solve(self, i, f, rhs):
        """Solve without pivoting; the first solve of each factorization is checked by its
        residual (a factorization's backward error does not depend on the right-hand side)."""
        x = self._raw(f, rhs)
        if self._checked[i]:
            return x
        A = self.matrix(i)
        scale = max(float(np.abs(rhs).max()), 1e-300)
        r = rhs - A @ x
        if np.abs(r).max() > SOLVE_TOL * scale:
            x = x + self._raw(f, r)  # one step of refinement
            r = rhs - A @ x
            if np.abs(r).max() > SOLVE_TOL * scale:  # not accurate without pivoting: factorize with it
                return self.factor(i, pivoting=True)[1].solve(rhs)
        self._checked[i] = True
        return x

    def blocks_by_schur(self):
        """Whether inverse blocks will come from trailing factors (sparse, and no mode needed
        the pivoting LU), so that reserving more unknowns costs a larger trailing block, not solves."""
        return self.method != "dense" and not any(f is not None and f[0] == "pivoting" for f in self._fac)

    def reserve(self, rows):
        """Unknowns of [u; w] that the next inverse blocks also cover (e.g. the spring
        extensions' DOFs next to the candidates'): one factorization serves both."""
        self._reserved = np.union1d(self._reserved, np.asarray(rows, dtype=np.int64))

    def covers(self, i, rows):
        """Whether mode i's inverse block is made and covers ``rows``."""
        b = self._blocks[i]
        return b is not None and np.isin(np.asarray(rows, dtype=np.int64), b[0]).all()

    def inverse_block(self, i, rows):
        """(A_i^-1)[rows][:, rows] for a few unknowns ``rows`` of [u; w].

        A new factorization of A_i (also when one in another order serves its pairs) orders
        ``rows`` (with the ``reserve``d ones) last: with A = L U and the trailing blocks L_22, U_22, the Schur
        complement of the other unknowns is L_22 U_22, and (A^-1)_22 its inverse -- no
        solve (on the 10^4-DOF frame, for the 260 unknowns of 80 candidates, 0.1 s instead
        of 2.7 s of solves).  The factorization's accuracy is checked by a solve's residual
        first (``_ordered_solve``).  Otherwise (dense, or the pivoting LU): solves with unit
        columns.  The block is kept: a later request within it costs nothing."""
        rows = np.asarray(rows, dtype=np.int64)
        if not self.covers(i, rows):
            self._blocks[i] = self._make_block(i, np.union1d(rows, self._reserved))
        have, inv = self._blocks[i]
        at = np.searchsorted(have, rows)
        return inv[np.ix_(at, at)]

    def _make_block(self, i, rows):
        """(rows, (A_i^-1)[rows][:, rows]) for sorted ``rows`` (``inverse_block``)."""
        k = len(rows)
        made = self._fac[i]
        if self.method != "dense" and (made is None or made[0] != "pivoting"):
            # a new factorization with ``rows`` last, also when mode i is factorized already (for
            # its pairs): one factorization costs far less than k solves with unit columns
            f = self.factor(i, last=rows)
            self.solve(i, np.random.default_rng(i).standard_normal(2 * self.n))  # the residual check
            S = trailing_schur(f[1], k) if self._fac[i] is f and f[0] != "pivoting" else None
            if S is not None:
                try:
                    inv = np.linalg.inv(S)
                except np.linalg.LinAlgError:
                    inv = None
                if inv is not None:
                    tail = f[2][-k:]  # ``rows`` in the factorization's order
                    order = np.argsort(tail)[np.searchsorted(np.sort(tail), rows)]  # each row's place in it
                    return rows, inv[np.ix_(order, order)]
        e = np.zeros((2 * self.n, k))
        e[rows, np.arange(k)] = 1.0
        return rows, self.solve(i, e)[rows]

    # ------------------------------------------------------------ the pairs
    def pairs(self, um):
        """Admissible pairs of every mode for measured shapes ``um`` (m, q): (U, W), W = U - V."""
        n = self.n
        um = np.asarray(um, float)
        if self.method == "pcg" and all(f is None for f in self._fac):
            from cre_nlp.localize.krylov import solve_pairs_pcg

            return solve_pairs_pcg(self.K, self.M, self.lam, self.idx, self.G, um, self.c, lu=self.lu_K)
        b = self.rhs(um)
        X = np.column_stack([self.solve(i, b[:, i]) for i in range(self.q)])
        return X[:n].copy(), X[n:].copy()

    def objective(self, U, W, um):
        """sum_i E_i^2 (eq. 12) of the pairs (U, W)."""
        res = U[self.idx, :] - um
        return float(np.einsum("ij,ij->", W, self.K @ W) + self.c * np.einsum("ij,ik,kj->", res, self.G, res))
