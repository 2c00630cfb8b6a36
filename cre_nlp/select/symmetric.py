"""Exact candidate screening for stiffness-only, positive semi-definite parameters.

The same numbers as the Woodbury ``Screener`` of ``scoring`` (the CRE each
parameter would remove if freed alone), for the common case where every
parameter acts on stiffness only with dK_j = B_j B_j^T (an element or
substructure stiffness) and the mass matrix is diagonal (lumped, possibly
with massless DOFs).  Then the KKT system of the localization can be eliminated to the
sensors in closed form and every trial factor costs small dense products
instead of a non-symmetric eigen-decomposition of size 2 rank(dK_j).

Per mode, with Z = K - lam M, C = c G (c = r/(1-r), G the norm on the
sensors) and X = Z^-1 Pi^T: eliminating w = K^-1 Z u from the KKT system
(``cre_nlp.localize.error_map``) leaves (Pi^T C Pi + Z K^-1 Z) u = Pi^T C um, and
Woodbury's identity on the sensor block gives

    Pi u = F (C^-1 + F)^-1 um,    E^2 = c um^T G (um - Pi u) = um^T (C^-1 + F)^-1 um,
    F = Pi Z^-1 K Z^-1 Pi^T = Pi Z^-1 Pi^T + lam X^T M X        (K = Z + lam M).

Freeing p_j by d (M unchanged) gives Z(d) = Z + d B B^T.  With
N = B^T Z^-1 B = V diag(nu) V^T (symmetric: one ``eigh`` per candidate and
mode) and w_k = d / (1 + d nu_k),

    Z(d)^-1 = Z^-1 - (Z^-1 B V) diag(w) (Z^-1 B V)^T,

so with Bx = (Pi Z^-1 B V)^T (rho x m) and Y = M^1/2 Z^-1 B V (mass DOFs only)

    F(d) = Pi Z^-1 Pi^T - Bx^T diag(w) Bx + lam R^T R,     R = M^1/2 X - Y diag(w) Bx.

A trial costs O(min(n_mass, rho) rho m + m^3) (rho = rank dK_j, m sensors):
R^T R is formed from Y or from the Gram matrices Y^T Y, (M^1/2 X)^T Y,
whichever is cheaper.  For 2 rho < m, F(d) - F(0) = U D(d) U^T with
U = [Bx^T, (M^1/2 X)^T Y] (m x 2 rho) and
D = [[-W + lam W Y^T Y W, -lam W], [-lam W, 0]], W = diag(w), so with
A0 = C^-1 + F(0), Q = U^T A0^-1 U and g = U^T A0^-1 um (Woodbury again)

    E^2(d) = E^2(0) - g^T (I + D Q)^-1 D g,

a (2 rho x 2 rho) solve per trial.  1 + d nu_k = 0 means Z(d) is singular:
that trial is infinite and the search skips it (as ``Screener`` skips a
Woodbury breakdown).  ``scoring.search_1d`` is that search, the same as
``Screener.best``.

The closed form needs every Z_i = K - lam_i M invertible.  When lam_i is (to
working accuracy) an eigenvalue of the model, the KKT system itself may still
be regular: the constructor then raises ``SingularShiftError`` and the caller
falls back to ``Screener``.  ``NotApplicableError`` says that the model is
outside the method's assumptions (``SymmetricScreener.applies``).
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.linalg import lapack

from cre_nlp.errors import CreError, SolverError
from cre_nlp.model.linalg import INVERSE_LIMIT
from cre_nlp.select.scoring import search_1d

PSD_TOL = 1e-9  # an eigenvalue of dK_j below -PSD_TOL * max eigenvalue: dK_j is not PSD
RANK_TOL = 1e-12  # eigenvalues of dK_j below RANK_TOL * max eigenvalue are dropped from B_j
SYMMETRY_TOL = 1e-12  # relative asymmetry above which dK_j is not symmetric
#: Z_i counts as singular when rcond(Z_i) < SHIFT_RCOND * rcond(K): lam_i then lies within about
#: this relative distance of an eigenvalue of the model and the closed form loses its digits
SHIFT_RCOND = 1e-8


class SymmetricScreenerError(CreError):
    """The symmetric screener cannot be used here: use the Woodbury ``Screener``."""


class NotApplicableError(SymmetricScreenerError, ValueError):
    """A parameter acts on mass or is not a PSD stiffness, or M is not diagonal."""


class SingularShiftError(SymmetricScreenerError, SolverError, np.linalg.LinAlgError):
    """K - lam_i M is singular (lam_i an eigenvalue of the model, to working accuracy)."""


def _sym(a):
    return 0.5 * (a + a.swapaxes(-1, -2))


def mass_diagonal(pm):
    """The diagonal of M when the parameters leave M alone and M0 is diagonal and >= 0, else None."""
    for par in pm.parameters:
        if np.count_nonzero(par.triplets("M")[2]):
            return None
    M0 = sp.coo_matrix(pm.M0)
    off = (M0.row != M0.col) & (M0.data != 0)
    if np.any(off):
        return None
    diag = np.asarray(pm.M0.diagonal(), float)
    if np.any(diag < 0) or not np.all(np.isfinite(diag)):
        return None
    return diag


def psd_factors(pm):
    """Per parameter (dofs, B) with dK_j = B B^T on ``dofs``; None when the method does not apply.

    Applies when every parameter is stiffness-only with a symmetric positive
    semi-definite dK_j and M is diagonal.  Kept on the model (``memo``):
    ``applies`` followed by the constructor computes it once."""
    return pm.memo("psd_factors", lambda: _psd_factors(pm))


def _psd_factors(pm):
    if mass_diagonal(pm) is None:
        return None
    out = []
    for par in pm.parameters:
        rows, cols, vals = par.triplets("K")
        dofs = np.unique(np.concatenate([rows, cols])).astype(np.int64)
        k = len(dofs)
        dk = np.zeros((k, k))
        np.add.at(dk, (np.searchsorted(dofs, rows), np.searchsorted(dofs, cols)), vals)
        scale = float(np.abs(dk).max()) if k else 0.0
        if scale == 0.0:
            out.append(_frozen(dofs[:0], np.zeros((0, 0))))
            continue
        if np.abs(dk - dk.T).max() > SYMMETRY_TOL * scale:
            return None
        s, u = np.linalg.eigh(_sym(dk))
        top = max(float(s.max()), 0.0)
        if top == 0.0 or s.min() < -PSD_TOL * top:
            return None
        keep = s > RANK_TOL * top
        B = u[:, keep] * np.sqrt(s[keep])
        used = np.abs(B).max(axis=1) > 0  # DOFs the factor does not touch
        out.append(_frozen(dofs[used], B[used]))
    return tuple(out)


def _frozen(dofs, B):
    dofs, B = np.ascontiguousarray(dofs), np.ascontiguousarray(B)
    dofs.setflags(write=False)
    B.setflags(write=False)
    return dofs, B


def _rcond_dense(A):
    """(LDL^T factorization data, 1-norm reciprocal condition) of a dense symmetric A; rcond 0 if singular."""
    n = A.shape[0]
    lwork = int(lapack.dsytrf_lwork(n)[0]) if n else 1
    ldu, ipiv, info = lapack.dsytrf(A, lwork=max(lwork, 1))
    if info != 0:
        return ldu, ipiv, 0.0
    rc, info = lapack.dsycon(ldu, ipiv, float(np.abs(A).sum(axis=0).max()))
    return ldu, ipiv, float(rc) if info == 0 else 0.0


def _rcond_sparse(A, lu):
    """1-norm reciprocal condition of sparse symmetric A from its LU (inverse norm estimated)."""
    n = A.shape[0]
    op = spla.LinearOperator((n, n), matvec=lu.solve, rmatvec=lambda x: lu.solve(x, trans="T"), dtype=float)
    inv_norm = spla.onenormest(op)
    a_norm = float(abs(A).sum(axis=0).max())
    return 1.0 / (a_norm * inv_norm) if inv_norm > 0 and a_norm > 0 else 0.0


def _finite_or_inf(v):
    return np.where(np.isfinite(v), v, np.inf)


def _solve_stack(A, b):
    """x_k = A_k^-1 b_k for a stack (n, k, k), (n, k); NaN where A_k is not finite or singular."""
    x = np.full(b.shape, np.nan)
    ok = np.all(np.isfinite(A), axis=(1, 2)) & np.all(np.isfinite(b), axis=1)
    if not ok.any():
        return x
    try:
        x[ok] = np.linalg.solve(A[ok], b[ok][..., None])[..., 0]
    except np.linalg.LinAlgError:  # one singular trial: take them one by one
        for k in np.flatnonzero(ok):
            try:
                x[k] = np.linalg.solve(A[k], b[k])
            except np.linalg.LinAlgError:
                pass
    return x


def _splu(A):
    A = sp.csc_matrix(A)
    A.sort_indices()
    return spla.splu(A, permc_spec="COLAMD")


class SymmetricScreener:
    """Screening at one localization point (model at p, one r), exact for PSD stiffness parameters.

    Same use as the Woodbury ``Screener``: ``base`` (E_i^2 per mode at
    p), ``objective(j, deltas)``, ``best(j, bounds)``.  ``factors``: the
    result of ``SymmetricScreener.psd_factors(pm)`` when already known (it
    depends on the model only, not on p, the test or r).  ``method``:
    "dense" (Z_i^-1 formed), "sparse" (LU of Z_i) or "auto" (dense up to
    ``INVERSE_LIMIT`` DOFs).
    """

    psd_factors = staticmethod(psd_factors)

    def prepare(self, js):
        """Nothing to batch: each candidate's decomposition is made on first use."""

    @staticmethod
    def applies(pm):
        """True when every parameter is stiffness-only and PSD and M is diagonal."""
        return psd_factors(pm) is not None

    @classmethod
    def from_factors(cls, pm, test, L, p, factors, method="auto"):
        """The screener with precomputed ``psd_factors(pm)``."""
        return cls(pm, test, L, p, factors=factors, method=method)

    def __init__(self, pm, test, L, p, factors=None, method="auto"):
        if factors is None:
            factors = psd_factors(pm)
            if factors is None:
                raise NotApplicableError(f"{pm.name}: the symmetric screener needs stiffness-only, positive "
                                         f"semi-definite parameters and a diagonal mass matrix")
        mdiag = mass_diagonal(pm)
        if mdiag is None or len(factors) != pm.n_params:
            raise NotApplicableError(f"{pm.name}: factors for {len(factors)} parameters, model has "
                                     f"{pm.n_params}, or M is not diagonal")
        if method not in ("auto", "dense", "sparse"):
            raise ValueError(f"method must be 'auto', 'dense' or 'sparse', got {method!r}")
        self.pm, self.test, self.L = pm, test, L
        self.factors = factors
        self.p = np.asarray(p, float)
        self.c = L.r / (1 - L.r)
        self.idx = np.asarray(L.sensor_idx)
        self.um = L.um
        n = pm.n_dofs
        self.n = n
        self.dense = n <= INVERSE_LIMIT if method == "auto" else method == "dense"
        self.mass = np.flatnonzero(mdiag)
        self.sqm = np.sqrt(mdiag[self.mass])
        G = _sym(np.asarray(L.G, float))
        self.Cinv = _sym(np.linalg.inv(G)) / self.c
        K = pm.K(self.p)
        M = sp.diags(mdiag).tocsc()
        self._inv, self._lu = [], []
        if self.dense:
            Kd = K.toarray()
            rc_k = _rcond_dense(Kd)[2]
        else:
            try:
                rc_k = _rcond_sparse(K, _splu(K))
            except RuntimeError:  # K singular (a free body): only exact singularity of Z counts
                rc_k = 0.0
        limit = SHIFT_RCOND * max(rc_k, np.finfo(float).eps)
        self.H0, self.Xm, self.F0 = [], [], []
        for i, lam in enumerate(test.lam):
            if self.dense:
                Z = Kd - lam * np.diag(mdiag)
                ldu, ipiv, rc = _rcond_dense(Z)
                if rc < limit:
                    self._singular(i, lam, rc, rc_k)
                zi, info = lapack.dsytri(ldu, ipiv)
                if info != 0 or not np.all(np.isfinite(zi)):
                    self._singular(i, lam, 0.0, rc_k)
                zi = np.triu(zi)
                zi = zi + np.triu(zi, 1).T
                self._inv.append(zi)
                X = zi[:, self.idx]
            else:
                Z = (K - lam * M).tocsc()
                try:
                    lu = _splu(Z)
                except RuntimeError:
                    self._singular(i, lam, 0.0, rc_k)
                rc = _rcond_sparse(Z, lu)
                if rc < limit:
                    self._singular(i, lam, rc, rc_k)
                self._lu.append(lu)
                rhs = np.zeros((n, len(self.idx)))
                rhs[self.idx, np.arange(len(self.idx))] = 1.0
                X = lu.solve(rhs)
            Xm = self.sqm[:, None] * X[self.mass]
            H0 = _sym(X[self.idx])
            self.Xm.append(Xm)
            self.H0.append(H0)
            self.F0.append(_sym(H0 + lam * (Xm.T @ Xm)))
        # A0 = C^-1 + F(0) (symmetric positive definite) and E_i^2 at p
        self.A0inv = [_sym(np.linalg.inv(self.Cinv + F0)) for F0 in self.F0]
        self.base = np.array([self._energy(i, self.F0[i][None])[0] for i in range(test.n_modes)])
        if not np.all(np.isfinite(self.base)):
            raise SingularShiftError(f"{pm.name}: the closed-form CRE at p is not finite")
        self._dec = {}

    def _singular(self, i, lam, rc, rc_k):
        raise SingularShiftError(
            f"{self.pm.name}: K - lam M is singular for test mode {i + 1} (lam = {lam:.6g}, rcond {rc:.2e} "
            f"vs {rc_k:.2e} for K): lam is an eigenvalue of the model; use the Woodbury Screener")

    # ---------------------------------------------------------------- per candidate
    def _z_solve(self, i, dofs, B):
        """Z_i^-1 E_dofs B, (n, rho)."""
        if self.dense:
            return self._inv[i][:, dofs] @ B
        rhs = np.zeros((self.n, B.shape[1]))
        rhs[dofs] = B
        return self._lu[i].solve(rhs)

    def _decomposition(self, j):
        """Per mode, for candidate j (cached): None (no stiffness), ("low", nu, YtY, Q, g) for
        2 rho < m, else ("full", nu, Bx, Y, YtY, XtY) with Y or the Gram pair (YtY, XtY) None."""
        dec = self._dec.get(j)
        if dec is not None:
            return dec
        dofs, B = self.factors[j]
        rho, m, nm = B.shape[1], len(self.idx), len(self.mass)
        low = 2 * rho < m
        gram = rho * rho + 2 * rho * m < nm * (rho + m)  # per-trial cost of T^T (Y^T Y) T vs (Xm - Y T)
        dec = []
        rows = np.concatenate([self.idx, self.mass])  # only the sensors' and the masses' rows are used
        for i in range(self.test.n_modes):
            if rho == 0:
                dec.append(None)
                continue
            W = self._z_solve(i, dofs, B)
            nu, V = np.linalg.eigh(_sym(B.T @ W[dofs]))
            WV = W[rows] @ V
            Bx = WV[:m].T
            Y = self.sqm[:, None] * WV[m:]
            if low:
                U = np.hstack([Bx.T, self.Xm[i].T @ Y])  # (m, 2 rho)
                AU = self.A0inv[i] @ U
                dec.append(("low", nu, _sym(Y.T @ Y), _sym(U.T @ AU), AU.T @ self.um[:, i]))
            elif gram:
                dec.append(("full", nu, Bx, None, _sym(Y.T @ Y), self.Xm[i].T @ Y))
            else:
                dec.append(("full", nu, Bx, Y, None, None))
        self._dec[j] = dec
        return dec

    @staticmethod
    def _weights(deltas, nu):
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            return deltas[:, None] / (1.0 + deltas[:, None] * nu[None, :])  # (n_trials, rho)

    def _F(self, i, deltas, dec):
        """F(d) of mode i for every d of ``deltas``: (n_trials, m, m)."""
        _, nu, Bx, Y, YtY, XtY = dec
        lam = self.test.lam[i]
        nd, (rho, m) = len(deltas), Bx.shape
        w = self._weights(deltas, nu)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            T = (w.T[:, :, None] * Bx[:, None, :]).reshape(rho, nd * m)  # diag(w) Bx for every trial, side by side
            S = (Bx.T @ T).reshape(m, nd, m).transpose(1, 0, 2)  # Bx^T diag(w) Bx
            if Y is None:
                T3 = T.reshape(rho, nd, m).transpose(1, 0, 2)
                XYT = (XtY @ T).reshape(m, nd, m).transpose(1, 0, 2)
                Q = (YtY @ T).reshape(rho, nd, m).transpose(1, 0, 2)
                RtR = -XYT - XYT.transpose(0, 2, 1) + T3.transpose(0, 2, 1) @ Q
                F = self.F0[i][None] - S + lam * RtR
            else:
                R = self.Xm[i][:, None, :] - (Y @ T).reshape(len(self.mass), nd, m)
                R = R.transpose(1, 0, 2)
                F = self.H0[i][None] - S + lam * (R.transpose(0, 2, 1) @ R)
        return _sym(F)

    def _energy(self, i, F):
        """um_i^T (C^-1 + F_k)^-1 um_i for a stack F (n_trials, m, m); inf where not finite or singular."""
        u = self.um[:, i]
        x = _solve_stack(self.Cinv[None] + F, np.broadcast_to(u, (len(F), len(u))))
        return _finite_or_inf(x @ u)

    def _energy_low(self, i, deltas, dec):
        """E_i^2(d) = E_i^2(0) - g^T (I + D Q)^-1 D g for every d (the rank-2 rho update)."""
        _, nu, YtY, Q, g = dec
        lam = self.test.lam[i]
        rho = len(nu)
        w = self._weights(deltas, nu)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            D = np.zeros((len(deltas), 2 * rho, 2 * rho))
            D[:, :rho, :rho] = lam * w[:, :, None] * YtY[None] * w[:, None, :]
            ar = np.arange(rho)
            D[:, ar, ar] -= w
            D[:, ar, rho + ar] = D[:, rho + ar, ar] = -lam * w
            x = _solve_stack(np.eye(2 * rho)[None] + D @ Q[None], D @ g)
            return _finite_or_inf(self.base[i] - x @ g)

    # ---------------------------------------------------------------- the Screener interface
    def objective(self, j, deltas):
        """Sum over modes of E_i^2 when p_j is changed by each of ``deltas``."""
        deltas = np.atleast_1d(np.asarray(deltas, float))
        total = np.zeros(len(deltas))
        for i, dec in enumerate(self._decomposition(j)):
            if dec is None:  # a parameter with no stiffness: nothing changes
                total += self.base[i]
            elif dec[0] == "low":
                total += self._energy_low(i, deltas, dec)
            else:
                total += self._energy(i, self._F(i, deltas, dec))
        return total

    def best(self, j, bounds=(0.05, 10.0), points=13):
        """(share of the CRE removed, best factor) when p_j alone is freed."""
        return search_1d(lambda d: self.objective(j, d), float(self.base.sum()), 1.0 + self.p[j], bounds, points)
