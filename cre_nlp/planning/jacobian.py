"""The first derivatives of the target modes at the candidate sensors, for every hypothesis.

For the target modes (lam_i, phi_i) of the extended model at p = 0 and every
hypothesis parameter p_j (``Parameter``: K(p) = K0 + sum p_j dK_j, the same
for M), the eigenvalue derivatives dlam_ij = phi_i^T (dK_j - lam_i dM_j) phi_i
and the shape derivatives dphi_ij by Nelson's method (as
``cre_nlp.model.sensitivity.nelson``: one factorization of K - lam_i M per mode
serves every hypothesis), kept at the candidate sensor DOFs only: the right-hand
shapes are read at the candidate DOFs through the adjoint (``mode_sensitivities``): the
number of solves is the number of candidate DOFs, whatever the number of hypotheses.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp

from cre_nlp.model.linalg import SENSITIVITY_DENSE_LIMIT, symmetric_lu


@dataclass(frozen=True)
class Sensitivities:
    """The target modes and their derivatives (``sensitivities``).

    ``lam``, ``freq`` (n_t,): the target modes; ``phi`` (n_pool, n_t): their shapes at the
    pool DOFs ``pool`` (indices into the model's DOFs); ``dfreq`` (n_t, n_hyp): Hz per unit
    p_j; ``dphi`` (n_t, n_pool, n_hyp): shape derivatives at the pool DOFs (M-normalised modes)."""

    lam: np.ndarray
    phi: np.ndarray
    dfreq: np.ndarray
    dphi: np.ndarray
    pool: np.ndarray

    @property
    def freq(self) -> np.ndarray:
        return np.sqrt(np.maximum(self.lam, 0.0)) / (2.0 * np.pi)


def columns(trip, x, n):
    """The sparse (n, n_owners) matrix whose column j is dK_j x for the triplets ``trip``."""
    v = trip.vals * x[trip.cols]
    return sp.csc_matrix((v, (trip.rows, trip.owner)), shape=(n, trip.n_owners))


def _pinned(Z, k, n):
    """K - lam M with row and column k replaced by the identity's: dense or a sparse LU."""
    if n <= SENSITIVITY_DENSE_LIMIT or not sp.issparse(Z):
        Zd = Z.toarray() if sp.issparse(Z) else np.array(Z)
        Zd[k, :] = 0.0
        Zd[:, k] = 0.0
        Zd[k, k] = 1.0
        lu = sla.lu_factor(Zd)
        return lambda F: sla.lu_solve(lu, F)
    keep = np.ones(n)
    keep[k] = 0.0
    D = sp.diags(keep)
    Zs = (D @ Z @ D + sp.csc_matrix(([1.0], ([k], [k])), shape=(n, n))).tocsc()
    Zs.sort_indices()
    lu = symmetric_lu(Zs)
    return lu.solve


def mode_sensitivities(pm, K, M, lam, phi, pool, hyps):
    """(dlam (n_hyp,), dphi at ``pool`` (n_pool, n_hyp)) of the M-normalised mode (lam, phi) for
    the parameters ``hyps`` of ``pm``: Nelson's dphi = x + c phi read at the pool rows through
    the adjoint -- with Z the pinned K - lam M (symmetric), x[pool] = (Z^-1 E_pool)^T F and
    phi^T M x = (Z^-1 M phi)^T F, so n_pool + 1 solves serve every hypothesis."""
    n = pm.n_dofs
    tK, tM = pm.triplets("K"), pm.triplets("M")
    GK = columns(tK, phi, n)[:, hyps].tocsc()
    GM = columns(tM, phi, n)[:, hyps].tocsc()
    dK_phi = np.asarray(GK.T @ phi).ravel()
    dM_phi = np.asarray(GM.T @ phi).ravel()
    dlam = dK_phi - lam * dM_phi
    k = int(np.argmax(np.abs(phi)))
    Mphi = M @ phi
    solve = _pinned((K - lam * M).tocsr() if sp.issparse(K) else K - lam * M, k, n)
    R = np.zeros((n, len(pool) + 1))
    R[pool, np.arange(len(pool))] = 1.0
    R[:, -1] = Mphi
    R[k, :] = 0.0  # the pinned row: x_k = 0
    W = solve(R)  # (n, n_pool + 1): Z^-1 [E_pool, M phi]
    Fk = np.asarray((-GK[k, :] + lam * GM[k, :]).todense()).ravel() + Mphi[k] * dlam
    WF = (-(GK.T @ W).T + lam * (GM.T @ W).T) + np.outer(W.T @ Mphi, dlam) - np.outer(W[k], Fk)
    V_pool, MphiV = WF[:-1], WF[-1]
    c = -MphiV - 0.5 * dM_phi
    return dlam, V_pool + np.outer(phi[pool], c)


def sensitivities(pm, modes, n_targets, pool, hyps):
    """``Sensitivities`` of the first ``n_targets`` of ``modes`` (of ``pm`` at p = 0) at the
    DOFs ``pool`` for the parameters ``hyps``."""
    K, M = pm.K(), pm.M()
    pool = np.asarray(pool, dtype=np.int64)
    hyps = np.asarray(hyps, dtype=np.int64)
    lam = np.asarray(modes.lam[:n_targets], float)
    dfreq = np.empty((n_targets, len(hyps)))
    dphi = np.empty((n_targets, len(pool), len(hyps)))
    for i in range(n_targets):
        dl, dp = mode_sensitivities(pm, K, M, lam[i], modes.phi[:, i], pool, hyps)
        f = np.sqrt(max(lam[i], 0.0)) / (2 * np.pi)
        dfreq[i] = dl / (8.0 * np.pi ** 2 * f) if f > 0 else 0.0
        dphi[i] = dp
    return Sensitivities(lam, modes.phi[np.ix_(pool, range(n_targets))].copy(), dfreq, dphi, pool)
