"""The reduced basis: a back-end of the localization, u_i = T a_i, v_i = T b_i.

After Deraemaeker, Ladeveze & Leconte, "Reduced bases for model updating in
structural dynamics based on constitutive relation error", CMAME 191 (2002):
the admissible fields of eqs. 12-13 are sought in a basis built from the
current model,

    T = [Psi | X],   Psi = K^-1 Pi^T (Pi K^-1 Pi^T)^-1      static residual vectors of the sensors,
                     X  = orth_K( (I - Psi Pi) [Phi_N, K^-1 M Psi, K^-1 dK_j phi_i, K^-1 dM_j phi_i] ),

with Phi_N the N lowest modes of the current model (a truncated modal
basis), K^-1 M Psi the next term of the sensors' dynamic residual, and, in a
correction, the static responses to the parameter directions of the free
parameters (j active, i = 1..q).  By construction Pi T = [I 0]: the first m
reduced coordinates are the measured DOFs, so the Guyan norm of the reduced
stiffness on them equals the full K_r, and the reduced problem is again an
affine parametric model,

    K_r(p) = T^T K_base T + sum_j p_j T^T dK_j T,   M_r(p) likewise

(sparse triplet algebra; computed once per stage and basis, ``reduced_model``)
on which the localization, the screening and the joint NLP run unchanged.  The
error map is computed on the expanded fields T a_i, T (a_i - b_i) with the
full model's element matrices (``ReducedBasis.expand``).

``localize(pm, test, ..., basis=ReducedBasis())`` localizes in the basis;
the ``cre_reduced`` formulation corrects in it.
"""
from __future__ import annotations

import dataclasses
import time

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp

from cre_nlp.model.parametric import Parameter, ParametricModel, ZoneSet


def owner_slices(pm: ParametricModel, which: str) -> tuple:
    """Triplets of pm sorted by owner, and each owner's slice: (rows, cols, vals, starts)."""
    def make():
        t = pm.triplets(which)
        order = np.argsort(t.owner, kind="stable")
        starts = np.searchsorted(t.owner[order], np.arange(t.n_owners + 1))
        return t.rows[order], t.cols[order], t.vals[order], starts

    return pm.memo(("owner_sorted", which), make)


def _reduce(pm, which, T, select):
    """T^T A_j T for every j in ``select`` (A = dK_j or dM_j): list of dense (nr, nr) or None."""
    rows, cols, vals, starts = owner_slices(pm, which)
    out = []
    for j in select:
        a, b = starts[j], starts[j + 1]
        if a == b:
            out.append(None)
            continue
        r, c, v = rows[a:b], cols[a:b], vals[a:b]
        ur = np.unique(np.concatenate([r, c]))
        loc = np.zeros((len(ur), len(ur)))
        np.add.at(loc, (np.searchsorted(ur, r), np.searchsorted(ur, c)), v)
        Te = T[ur, :]
        A = Te.T @ loc @ Te
        out.append(0.5 * (A + A.T))
    return out


@dataclasses.dataclass
class Basis:
    """T = [Psi | X] with Pi T = [I 0]; Kr = T^T K(p) T, Mr = T^T M(p) T."""

    T: np.ndarray
    p: np.ndarray  # the full parameters it was built at
    idx: np.ndarray  # sensor DOFs
    Kr: np.ndarray
    Mr: np.ndarray
    modes: object
    seconds: float
    info: dict

    @property
    def size(self):
        return self.T.shape[1]

    @property
    def m(self):
        return len(self.idx)


def _k_orthonormal(Xn, K, against=None, drop=1e-13):
    """K-orthonormal basis of range(Xn) (K-orthogonal to the K-orthonormal ``against``)."""
    if against is not None and against.shape[1]:
        for _ in range(2):
            Xn = Xn - against @ (against.T @ np.asarray(K @ Xn))
    KX = np.asarray(K @ Xn)
    Gm = Xn.T @ KX
    Gm = 0.5 * (Gm + Gm.T)
    s, Q = np.linalg.eigh(Gm)
    keep = s > drop * max(s.max(), 1e-300)
    return Xn @ (Q[:, keep] / np.sqrt(s[keep])), int((~keep).sum())


def build_basis(pm: ParametricModel, p: np.ndarray, idx: np.ndarray, n_modes: int, mass_enrichment: int = 1,
                modes=None, drop: float = 1e-13) -> Basis:
    """The reduced basis at parameters p (see module doc), without parameter
    directions (``add_directions``); ``modes``: precomputed modes of K(p)."""
    t0 = time.perf_counter()
    n, m = pm.n_dofs, len(idx)
    K, M = pm.K(p), pm.M(p)
    lu = pm.factor_K(p)
    E = np.zeros((n, m))
    E[idx, np.arange(m)] = 1.0
    X = lu.solve(E)
    F = 0.5 * (X[idx, :] + X[idx, :].T)
    Fi = np.linalg.inv(F)
    Fi = 0.5 * (Fi + Fi.T)  # = Psi^T K Psi, the Guyan stiffness
    Psi = X @ Fi
    t_static = time.perf_counter() - t0
    if modes is None and n_modes > 0:
        modes = pm.modes(n_modes, p=p)
    phi = modes.phi[:, :n_modes] if n_modes > 0 else np.zeros((n, 0))
    t_modes = time.perf_counter() - t0 - t_static
    # block Krylov K^-1 M on Psi, each block zero at the sensors and K-orthogonalized against the
    # earlier ones before the next product (else the blocks collapse onto the lowest mode)
    Xn, dropped = _k_orthonormal(phi - Psi @ phi[idx, :], K, drop=drop) if phi.shape[1] else (np.zeros((n, 0)), 0)
    Y = Psi
    for _ in range(mass_enrichment):
        Y = lu.solve(np.asarray(M @ Y))
        Y = Y - Psi @ Y[idx, :]
        Yn, d = _k_orthonormal(Y, K, against=Xn, drop=drop)
        dropped += d
        Xn = np.hstack([Xn, Yn])
        Y = Yn
    kappa = float(np.trace(Fi) / m)  # X^T K X = kappa I: the same scale as the sensor block
    T = np.hstack([Psi, Xn * np.sqrt(kappa)])
    # K Psi = Pi^T F^-1 and X = 0 at the sensors, so T^T K T = blockdiag(F^-1, kappa I)
    nr = T.shape[1]
    Kr = kappa * np.eye(nr)
    Kr[:m, :m] = Fi
    MT = np.asarray(M @ T)
    Mr = T.T @ MT
    Mr = 0.5 * (Mr + Mr.T)
    info = {"modes": int(phi.shape[1]), "static": m, "dropped": dropped, "size": int(nr), "kappa": kappa,
            "seconds_static": t_static, "seconds_modes": t_modes}
    return Basis(T=T, p=np.array(p, float), idx=np.asarray(idx), Kr=Kr, Mr=Mr, modes=modes,
                 seconds=time.perf_counter() - t0, info=info)


def add_directions(pm: ParametricModel, basis: Basis, directions, q: int, drop: float = 1e-13) -> Basis:
    """The basis enriched with the static responses K^-1 dK_j phi_i, K^-1 dM_j phi_i
    (j in ``directions``, i < q) of the basis' modes: the parameter directions."""
    if not len(directions):
        return basis
    t0 = time.perf_counter()
    p, m = basis.p, basis.m
    n = pm.n_dofs
    K, M = pm.K(p), pm.M(p)
    lu = pm.factor_K(p)
    if basis.modes is not None:
        phi = basis.modes.phi[:, :q]
    else:  # Krylov basis: the Ritz vectors of the reduced model stand for the modes
        _, Q = sla.eigh(basis.Mr, basis.Kr)
        phi = basis.T @ Q[:, ::-1][:, :q]
    rhs = []
    for j in directions:
        for which in ("K", "M"):
            A = pm.triplets(which).matrix(n, select=[j])
            if A.nnz:
                rhs.append(np.asarray(A @ phi))
    Y = lu.solve(np.hstack(rhs))
    T = basis.T
    Y = Y - T[:, :m] @ Y[basis.idx, :]
    kappa = basis.info["kappa"]
    Yn, dropped = _k_orthonormal(Y, K, against=T[:, m:] / np.sqrt(kappa), drop=drop)
    Yn = Yn * np.sqrt(kappa)
    T2 = np.hstack([T, Yn])
    nr, k = T.shape[1], Yn.shape[1]
    Kr = kappa * np.eye(nr + k)
    Kr[:nr, :nr] = basis.Kr
    MY = np.asarray(M @ Yn)
    Mr = np.zeros((nr + k, nr + k))
    Mr[:nr, :nr] = basis.Mr
    Mr[:nr, nr:] = T.T @ MY
    Mr[nr:, :nr] = Mr[:nr, nr:].T
    Mr[nr:, nr:] = 0.5 * (Yn.T @ MY + MY.T @ Yn)
    info = {**basis.info, "directions": len(directions), "dropped": basis.info["dropped"] + dropped,
            "size": int(nr + k)}
    return Basis(T=T2, p=p, idx=basis.idx, Kr=Kr, Mr=Mr, modes=basis.modes,
                 seconds=basis.seconds + time.perf_counter() - t0, info=info)


def reduced_model(pm: ParametricModel, basis: Basis, select=()) -> tuple[ParametricModel, np.ndarray]:
    """The Galerkin projection of ``pm`` on the basis, with parameters ``select``
    (indices of pm; the reduced parameter k is pm's select[k], with the same
    p value).  Returns (pm_r, p_r)."""
    T, p = basis.T, basis.p
    select = list(select)
    dK = _reduce(pm, "K", T, select)
    dM = _reduce(pm, "M", T, select)
    Kr, Mr = basis.Kr.copy(), basis.Mr.copy()
    for k, j in enumerate(select):  # the base: the parameters' own part taken out
        if dK[k] is not None:
            Kr -= p[j] * dK[k]
        if dM[k] is not None:
            Mr -= p[j] * dM[k]
    params = []
    for k, j in enumerate(select):
        par = pm.parameters[j]
        params.append(Parameter(key=par.key, zone=k, text=par.text,
                                dK_sparse=None if dK[k] is None else sp.csc_matrix(dK[k]),
                                dM_sparse=None if dM[k] is None else sp.csc_matrix(dM[k]), bounds=par.bounds))
    zones = ZoneSet.from_matrices([(k, sp.csc_matrix(dK[k] if dK[k] is not None else np.zeros_like(Kr)))
                                   for k in range(len(select))] or [("all", sp.csc_matrix(Kr))])
    labels = tuple(("sensor", k) for k in range(basis.m)) + tuple(("basis", k) for k in range(T.shape[1] - basis.m))
    pmr = ParametricModel(K0=sp.csc_matrix(Kr), M0=sp.csc_matrix(Mr), parameters=tuple(params), zones=zones,
                          dof_labels=labels, name=f"{pm.name} (reduced, {T.shape[1]} DOFs)", source=pm.source)
    return pmr, np.array(p[select], float)


class ReducedBasis:
    """The reduced-basis back-end of ``localize``: builds the basis at the model's
    parameters, caches the last one, projects the model on it and expands the
    reduced fields back.  ``n_modes``: modal part of the basis (default 2 q; 0: no
    eigen-solution, a block-Krylov basis of depth ``mass_enrichment`` on Psi instead);
    ``mass_enrichment``: depth of the K^-1 M Psi terms.  ``last``: the basis of the
    last localization."""

    def __init__(self, n_modes: int | None = None, mass_enrichment: int = 1):
        self.n_modes, self.mass_enrichment = n_modes, mass_enrichment
        self._basis, self._dirs = {}, {}
        self.last = None

    def _nm(self, pm, test):
        if self.n_modes == 0:
            return 0
        n_mass = int(np.count_nonzero(abs(pm.M0).sum(axis=0)))
        return min(self.n_modes or 2 * test.n_modes, n_mass, pm.n_dofs)

    def at(self, pm: ParametricModel, test, p: np.ndarray, idx: np.ndarray, directions: tuple = ()) -> Basis:
        """The basis at parameters p (the last parameters' one is kept), enriched with the
        parameter directions of ``directions`` (``add_directions``) when given."""
        pb = np.asarray(p, float).tobytes()
        key = (id(pm), pb)
        b = self._basis.get(key)
        if b is None:
            b = build_basis(pm, p, idx, self._nm(pm, test), self.mass_enrichment)
            self._basis = {key: b}  # the last parameters' basis only
        if directions:
            dkey = (id(pm), pb, tuple(directions))
            d = self._dirs.get(dkey)
            if d is None:
                d = add_directions(pm, b, directions, test.n_modes)
                self._dirs = {dkey: d}
            b = d
        return b

    def project(self, pm: ParametricModel, test, p: np.ndarray, idx: np.ndarray):
        """(basis, reduced model without parameters) at p, for a localization in the basis."""
        b = self.at(pm, test, p, idx)
        pmr, _ = reduced_model(pm, b, ())
        self.last = b
        return b, pmr

    @staticmethod
    def expand(pm: ParametricModel, b: Basis, Lr, p: np.ndarray, idx: np.ndarray):
        """The reduced localization ``Lr`` expanded to the full model: U = T a, V = T b and
        the error map (eqs. 10-11, eta^q(s)) with the full model's element matrices."""
        T = b.T
        U, V = T @ Lr.U, T @ Lr.V
        W = U - V
        zw, zu, zv = pm.zone_energies(W, p), pm.zone_energies(U, p), pm.zone_energies(V, p)
        K = pm.K(p)
        eu = np.einsum("ij,ij->j", U, K @ U)
        ev = np.einsum("ij,ij->j", V, K @ V)
        denom = 0.5 * (eu + ev)
        zone_eps = np.sqrt((np.maximum(zw, 0) / denom[None, :]).sum(axis=1))
        with np.errstate(invalid="ignore", divide="ignore"):
            loc = np.where(zu + zv > 0, np.maximum(zw, 0) / (0.5 * (zu + zv)), 0.0)
        return dataclasses.replace(Lr, p=p, U=U, V=V, sensor_idx=idx, zone_eps=zone_eps,
                                   zone_eta=np.sqrt(loc.sum(axis=1)), zone_names=tuple(pm.zones.names))
