"""The eigen-solutions of a parametric model: its lowest modes and the factorization of K(p).

    K(p) x = lam M(p) x,   x^T M(p) x = 1,

solved densely up to ``EIGEN_DENSE_LIMIT`` DOFs (``cre_nlp.model.linalg``, the size
policy) and above by shift-invert Lanczos about sigma = 0 on our own sparse LU of
K(p).  M may be singular (massless rotations); K must be positive definite, and a
K that fails its pivot check is a mechanism or, for a frame, stiffness values out
of double precision's range (``FrameBase.singular_stiffness_message``).
``ParametricModel.modes`` and ``ParametricModel.factor_K`` call these.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
import scipy.sparse.linalg as spla

from cre_nlp.errors import InputError, SolverError
from cre_nlp.model.linalg import EIGEN_DENSE_LIMIT, symmetric_lu


@dataclass(frozen=True)
class Modes:
    """Eigen-solution of a model: ``lam`` (rad/s)^2, ``freq`` Hz, ``phi`` (n_dofs, n_modes), M-normalised."""

    lam: np.ndarray
    phi: np.ndarray

    @property
    def freq(self):
        return np.sqrt(np.maximum(self.lam, 0.0)) / (2 * math.pi)


def lowest_modes(pm, n_modes: int, p=None) -> Modes:
    """Lowest ``n_modes`` modes of K(p) x = lam M(p) x of the parametric model ``pm`` (M may be
    singular), M-normalised with their largest component positive."""
    if not isinstance(n_modes, (int, np.integer)) or n_modes < 1:
        raise InputError(f"{pm.source}: the number of modes must be a positive integer, got {n_modes!r}")
    K, M = pm.K(p), pm.M(p)
    n = pm.n_dofs
    n_mass = int(np.count_nonzero(abs(M).sum(axis=0)))
    if n_modes > n_mass:
        raise InputError(f"{pm.source}: asked for {n_modes} modes but the model has only "
                         f"{n_mass} DOFs with mass")
    if n <= EIGEN_DENSE_LIMIT:
        lam, y = _dense_modes(pm, K, M, n_modes)
    else:
        lu = pm.factor_K(p)
        # shift-invert about sigma = 0 with our own factorization of K: ARPACK's mode 3
        # keeps the problem symmetric in the M inner product (M may be semi-definite)
        opinv = spla.LinearOperator((n, n), matvec=lambda x: lu.solve(np.asarray(x, float).ravel()),
                                    dtype=float)
        try:
            lam, y = spla.eigsh(K, k=n_modes, M=M, sigma=0.0, which="LM", OPinv=opinv, tol=1e-12)
        except spla.ArpackError as exc:
            raise SolverError(f"{pm.source}: eigen-solution failed: {exc}") from None
        order = np.argsort(lam)
        lam, y = lam[order], y[:, order]
    # M-normalise and fix the sign (largest component positive)
    mnorm = np.sqrt(np.einsum("ij,ij->j", y, M @ y))
    y = y / mnorm
    big = np.argmax(np.abs(y), axis=0)
    y = y * np.sign(y[big, np.arange(y.shape[1])])
    return Modes(lam=lam, phi=y)


def _dense_modes(pm, K, M, n_modes):
    """(lam, y) of the ``n_modes`` lowest modes by a dense solve of M x = mu K x (lam = 1/mu)."""
    n = pm.n_dofs
    Kd, Md = K.toarray(), M.toarray()
    try:
        # M x = mu K x with K positive definite; lam = 1/mu.  Works for singular M.
        c = sla.cholesky(Kd, lower=True)
    except sla.LinAlgError:
        raise singular_error(pm) from None
    dk = np.diag(Kd)
    # each pivot against its own diagonal (stiff springs of model extensions make the
    # largest diagonal entry a poor yardstick)
    if np.min(np.abs(np.diag(c)) ** 2 / np.maximum(np.abs(dk), 1e-300)) < 1e-12:
        raise singular_error(pm)
    mu, y = sla.eigh(Md, Kd, subset_by_index=[n - n_modes, n - 1], driver="gvx")
    mu, y = mu[::-1], y[:, ::-1]
    return 1.0 / mu, y


def singular_error(pm) -> InputError:
    """The InputError of a K that failed its pivot check: a mechanism or, for a frame,
    possibly stiffness values out of range (``FrameBase.singular_stiffness_message``)."""
    if pm.frame is not None:
        return InputError(pm.frame.singular_stiffness_message())
    return InputError(f"{pm.source}: the stiffness matrix is singular: the structure is a "
                      f"mechanism (add supports or check connectivity)")


def factor_stiffness(pm, p=None):
    """Sparse LU of K(p) of ``pm`` (symmetric ordering), cached on the model; raises InputError
    for a mechanism."""
    key = ("luK", None if p is None else np.asarray(p).tobytes())
    cache = pm._cache
    lu = cache.get(key)
    if lu is None:
        K = pm.K(p)
        K.sort_indices()
        try:
            lu = symmetric_lu(K)
        except RuntimeError:
            raise singular_error(pm) from None
        # pivot j belongs to column argsort(perm_c)[j] of K (SuperLU: Pr K Pc = L U, Pc[i, perm_c[i]] = 1)
        d = np.abs(lu.U.diagonal()) / np.maximum(np.abs(K.diagonal()[np.argsort(lu.perm_c)]), 1e-300)
        if d.min() < 1e-13:
            raise singular_error(pm)
        for old in [k for k in list(cache) if isinstance(k, tuple)][:-2]:
            cache.pop(old, None)  # keep the last few factorizations only (safe across threads)
        cache[key] = lu
    return lu
