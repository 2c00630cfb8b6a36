"""Localization stage: the CRE admissible pairs and the error map.

For each measured mode (lam_i, Pi u_i) we find (u_i, v_i) minimizing (eq. 12)

    E_i^2 = ||u - v||_K^2 + r/(1-r) ||Pi u - Pi u_meas||_{K_r}^2
    subject to  K v = lam_i M u                                    (eq. 13)

with K_r the Guyan reduction of K on the measured DOFs (paper's remark after
eq. 13; computed as (Pi K^-1 Pi^T)^-1, which is the same matrix).  With
w = u - v and the multiplier of the constraint equal to w, stationarity gives
the symmetric KKT system

    [ c Pi^T K_r Pi    K - lam M ] [u]   [ c Pi^T K_r Pi u_meas ]
    [ K - lam M          -K      ] [w] = [          0           ]

(c = r/(1-r)); eliminating w gives eq. 15.  It is solved sparsely: never with
a dense inverse of K.  Global and local errors are eqs. 10-11 and eta^q(s).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np
import scipy.sparse as sp

from cre_nlp.errors import InputError
from cre_nlp.localize.kkt import CRESystem, trailing_schur
from cre_nlp.model.linalg import KKT_DIRECT_LIMIT, symmetric_lu


def check_r(r):
    if not (isinstance(r, (int, float, np.floating)) and 0.0 < float(r) < 1.0):
        raise InputError(f"confidence r must be strictly between 0 and 1, got {r!r}")
    return float(r)


@dataclass(frozen=True)
class Localization:
    """Result of the localization stage at parameter vector ``p``.

    ``U``, ``V``: (n_dofs, n_modes) admissible fields; ``um``: the measured
    shapes as used (normalised to unit K_r-norm); ``eps_modes`` eps_i;
    ``eps`` the global eps^q (eq. 10); ``zone_eps`` eps^q(s) and
    ``zone_eta`` eta^q(s) per zone; ``E2`` the modified error (eq. 12) per
    mode, measurement term included.
    """

    p: np.ndarray
    r: float
    U: np.ndarray
    V: np.ndarray
    um: np.ndarray
    G: np.ndarray
    sensor_idx: np.ndarray
    eps_modes: np.ndarray
    eps: float
    zone_eps: np.ndarray
    zone_eta: np.ndarray
    zone_names: tuple
    E2: np.ndarray
    seconds: float
    weighting: str = "guyan"  # what G is: "guyan" (K_r of K(p)) or "std"
    system: object = field(default=None, compare=False, repr=False)  # the kkt.CRESystem at p (reusable)

    @property
    def objective(self):
        return float(self.E2.sum())

    def ranking(self):
        """Zone positions sorted by decreasing eps^q(s)."""
        return np.argsort(-self.zone_eps, kind="stable")


#: sensors from which K_r is taken from a factorization of K with the sensors last
SCHUR_SENSORS = 50


def guyan_stiffness(lu, n, idx, K=None):
    """K_r on the measured DOFs: with K given and many sensors, the Schur complement of the
    other DOFs, K_mm - K_ms K_ss^-1 K_sm, as the trailing block L_22 U_22 of a factorization
    of K in its fill-reducing order (``lu``'s) with the sensors last (no solve: 9,990 DOFs,
    1,170 sensors, 1.1 s instead of 3.3 s, equal to 3e-14); else (Pi K^-1 Pi^T)^-1, one
    solve per sensor."""
    idx = np.asarray(idx, dtype=np.int64)
    m = len(idx)
    if K is not None and m >= SCHUR_SENSORS and m < n:
        order = np.argsort(lu.perm_c)
        sensor = np.zeros(n, dtype=bool)
        sensor[idx] = True
        perm = np.concatenate([order[~sensor[order]], idx])
        A = sp.csc_matrix(K)[perm][:, perm].tocsc()
        A.sort_indices()
        try:
            G = trailing_schur(symmetric_lu(A, "NATURAL"), m)
        except RuntimeError:
            G = None
        if G is not None:
            return 0.5 * (G + G.T)
    rhs = np.zeros((n, m))
    rhs[idx, np.arange(len(idx))] = 1.0
    X = lu.solve(rhs)
    F = X[idx, :]
    F = 0.5 * (F + F.T)
    G = np.linalg.inv(F)
    return 0.5 * (G + G.T)


def measurement_norm(lu, n, idx, test, weighting="auto", K=None):
    """The norm on the measured DOFs: K_r (Guyan, the paper's choice) or, when
    the test states shape standard deviations (``weighting="auto"``/``"std"``),
    diag(1/sigma_k^2) with sigma_k the rms over modes of sensor k's relative std,
    scaled so that the measured shapes have the same total norm as with K_r
    (which keeps the meaning of r).  ``K``: the stiffness ``lu`` factorizes, for the
    faster K_r on many sensors (``guyan_stiffness``)."""
    Kr = guyan_stiffness(lu, n, idx, K)
    if weighting not in ("auto", "guyan", "std"):
        raise InputError(f"weighting must be 'auto', 'guyan' or 'std', got {weighting!r}")
    if weighting == "guyan" or (weighting == "auto" and test.shape_std is None):
        return Kr
    if test.shape_std is None:
        raise InputError(f"{test.source}: weighting 'std' needs shape_std in the test data")
    rel = test.shape_std / np.linalg.norm(test.shapes, axis=0)[None, :]
    sig = np.sqrt(np.mean(rel**2, axis=1))
    pos = sig[sig > 0]
    if pos.size == 0:
        return Kr
    sig = np.where(sig > 0, sig, pos.min())  # an exact sensor gets the best stated accuracy
    G = np.diag(1.0 / sig**2)
    u = test.shapes / np.linalg.norm(test.shapes, axis=0)[None, :]
    scale = np.einsum("ij,ik,kj->", u, Kr, u) / np.einsum("ij,ik,kj->", u, G, u)
    return G * scale


def normalise_shapes(shapes, G):
    """Scale the measured shapes to equal K_r-norm (sign kept), largest component 1."""
    nrm = np.sqrt(np.einsum("ij,ik,kj->j", shapes, G, shapes))
    out = shapes / nrm
    return out / np.abs(out).max()  # one common factor: components O(1) for the NLP


def solve_pairs(K, M, lam, idx, G, um, c, method="auto", lu=None):
    """Admissible pairs for every mode: returns (U, W) with W = U - V (``kkt.CRESystem``)."""
    return CRESystem(K, M, lam, idx, G, c, method=method, lu_K=lu).pairs(um)


def objective_from(K, M, lam, idx, G, um, c, method="auto", lu=None):
    """Sum of E_i^2 (eq. 12) for given matrices (measured shapes ``um`` already normalised)."""
    system = CRESystem(K, M, lam, idx, G, c, method=method, lu_K=lu)
    return system.objective(*system.pairs(um), um)


def localize(pm, test, r: float = 0.1, p: np.ndarray | None = None, sensor_idx: np.ndarray | None = None,
             method: str = "auto", G: np.ndarray | None = None, weighting: str = "auto",
             basis=None) -> Localization:
    """The localization stage (eqs. 10-16) for model ``pm`` at parameters ``p``: the
    admissible pairs of every measured mode and the error map.

    ``G``: the norm on the measured DOFs (default from ``measurement_norm``).
    ``basis``: a reduced-basis back-end (``reduced.ReducedBasis``): the pairs are
    sought in its basis at p and expanded to the full model for the error map.
    """
    import time

    t0 = time.perf_counter()
    r = check_r(r)
    c = r / (1 - r)
    p = np.zeros(pm.n_params) if p is None else np.asarray(p, float)
    idx = pm.sensor_index(test.sensors, test.source) if sensor_idx is None else sensor_idx
    if basis is not None:
        b, pmr = basis.project(pm, test, p, idx)
        Lr = localize(pmr, test, r=r, sensor_idx=np.arange(b.m), method=method, G=G, weighting=weighting)
        return replace(basis.expand(pm, b, Lr, p, idx), seconds=time.perf_counter() - t0)
    K, M = pm.K(p), pm.M(p)
    lu = pm.factor_K(p)
    n = pm.n_dofs
    if G is None:
        G = measurement_norm(lu, n, idx, test, weighting, K=K)
    used = "std" if (weighting == "std" or (weighting == "auto" and test.shape_std is not None)) else "guyan"
    um = normalise_shapes(test.shapes, G)
    system = CRESystem(K, M, test.lam, idx, G, c, method=method, lu_K=lu)
    U, W = system.pairs(um)
    V = U - W
    eu = np.einsum("ij,ij->j", U, K @ U)
    ev = np.einsum("ij,ij->j", V, K @ V)
    ew = np.einsum("ij,ij->j", W, K @ W)
    denom = 0.5 * (eu + ev)
    eps_modes = np.sqrt(np.maximum(ew, 0) / denom)
    res = U[idx, :] - um
    E2 = ew + c * np.einsum("ij,ik,kj->j", res, G, res)
    zw = pm.zone_energies(W, p)
    zu = pm.zone_energies(U, p)
    zv = pm.zone_energies(V, p)
    zone_eps = np.sqrt(np.maximum(zw, 0) / denom[None, :]).__pow__(2).sum(axis=1) ** 0.5
    with np.errstate(invalid="ignore", divide="ignore"):
        loc = np.where(zu + zv > 0, np.maximum(zw, 0) / (0.5 * (zu + zv)), 0.0)
    zone_eta = np.sqrt(loc.sum(axis=1))
    return Localization(p=p, r=r, U=U, V=V, um=um, G=G, sensor_idx=idx, eps_modes=eps_modes,
                        eps=float(math.sqrt(np.sum(eps_modes**2))), zone_eps=zone_eps, zone_eta=zone_eta,
                        zone_names=tuple(pm.zones.names), E2=E2, seconds=time.perf_counter() - t0, weighting=used,
                        system=system)


def objective_at(pm, test, p, r, idx, G, method="auto"):
    """Sum of E_i^2 (eq. 12) at parameters p, with the stage's fixed K_r = G."""
    big = pm.n_dofs > KKT_DIRECT_LIMIT
    return objective_from(pm.K(p), pm.M(p), test.lam, idx, G, normalise_shapes(test.shapes, G), r / (1 - r),
                          method=method, lu=pm.factor_K(p) if big else None)
