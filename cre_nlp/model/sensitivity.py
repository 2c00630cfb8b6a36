"""Eigen-sensitivities of a parametric model: exact first derivatives of its modes.

For an M-normalised mode (lam, phi) of K(p) phi = lam M(p) phi and a parameter
p_j with dK_j = dK/dp_j, dM_j = dM/dp_j:

    dlam = phi^T (dK_j - lam dM_j) phi,

and dphi by Nelson's method (1976): with k the largest component of phi, the
singular system (K - lam M) x = -(dK_j - lam dM_j - dlam M) phi is solved
with x_k = 0 (row and column k replaced by the identity), and the
normalisation phi^T M phi = 1 fixes the component along phi,

    dphi = x + c phi,    c = -phi^T M x - phi^T dM_j phi / 2.

One factorization of K - lam M per mode serves every parameter.  The
derivative is that of the eigenvector as a smooth function of p: a simple
eigenvalue is assumed (near-repeated modes make it large and unreliable).
"""
from __future__ import annotations

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp

from cre_nlp.model.linalg import SENSITIVITY_DENSE_LIMIT, symmetric_lu


def nelson(K, M, lam, phi, dK, dM, dlam):
    """dphi (n, n_par) of the M-normalised mode (lam, phi) for the derivatives ``dK``, ``dM``
    (lists of matrices, one per parameter) with the eigenvalue derivatives ``dlam``."""
    n = K.shape[0]
    k = int(np.argmax(np.abs(phi)))
    Mphi = M @ phi
    F = np.column_stack([-(dk @ phi) + lam * (dm @ phi) + dl * Mphi for dk, dm, dl in zip(dK, dM, dlam)])
    F[k, :] = 0.0
    Z = (K - lam * M).tocsr() if sp.issparse(K) else K - lam * M
    if n <= SENSITIVITY_DENSE_LIMIT or not sp.issparse(Z):
        Zd = Z.toarray() if sp.issparse(Z) else np.array(Z)
        Zd[k, :] = 0.0
        Zd[:, k] = 0.0
        Zd[k, k] = 1.0
        V = sla.solve(Zd, F, assume_a="sym")
    else:
        keep = np.ones(n)
        keep[k] = 0.0
        D = sp.diags(keep)
        Z = (D @ Z @ D + sp.csc_matrix(([1.0], ([k], [k])), shape=(n, n))).tocsc()
        Z.sort_indices()
        V = symmetric_lu(Z).solve(F)
    c = -(Mphi @ V) - 0.5 * np.array([phi @ (dm @ phi) for dm in dM])
    return V + np.outer(phi, c)


def derivative_matrices(pm, params):
    """(dK, dM): the lists of dK/dp_j and dM/dp_j of ``pm`` for the parameters ``params``."""
    n = pm.n_dofs
    return ([pm.triplets("K").matrix(n, select=[j]) for j in params],
            [pm.triplets("M").matrix(n, select=[j]) for j in params])


def mode_derivatives(K, M, lam, phi, dK, dM):
    """(dlam (n_par,), dphi (n, n_par)) of the M-normalised mode (lam, phi)."""
    dlam = np.array([phi @ (dk @ phi) - lam * (phi @ (dm @ phi)) for dk, dm in zip(dK, dM)])
    return dlam, nelson(K, M, lam, phi, dK, dM, dlam)
