"""The joint CRE NLP in a reduced basis: u_i = T a_i, v_i = T b_i.

After Deraemaeker, Ladeveze & Leconte, "Reduced bases for model updating in
structural dynamics based on constitutive relation error", CMAME 191 (2002):
the admissible fields are sought in a basis built from the current model,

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

(sparse triplet algebra; computed once per stage and basis) on which
``localize``, ``Screener`` and ``JointNLP`` run unchanged.  The NLP size is
2 q dim(T) + n_p whatever n.  The error map is computed on the expanded fields
T a_i, T (a_i - b_i) with the full model's element matrices.  The basis is
rebuilt at the corrected parameters (``refresh`` times per correction, until
the parameters stop moving), as the paper's stages rebuild the model.
"""
from __future__ import annotations

import dataclasses
import time

import casadi as ca
import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp

from cre_nlp.localize.error_map import localize
from cre_nlp.select.scoring import Screener, ZoneMap, owner_slices, shortlist
from cre_nlp.model.parametric import Parameter, ParametricModel, ZoneSet

from . import Base, Correction, Stats, with_values
from .casadi_tools import check_status, ipopt_solver, ipopt_stats

NAME = "cre_reduced"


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


def build_basis(pm, p, idx, n_modes, mass_enrichment=1, modes=None, drop=1e-13):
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


def add_directions(pm, basis, directions, q, drop=1e-13):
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


def reduced_model(pm, basis, select=()):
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


class ReducedNLP:
    """The joint CRE NLP over the reduced coordinates and p, for a reduced model.

    In the coordinates alpha of the base model's eigenvectors Q (Q^T K_b Q = I,
    Q^T M_b Q = diag(mu); u_i = T Q alpha_i, v_i = T Q beta_i) and with the
    parameter parts written in low rank, Q^T dK_j Q = Y_j S_j Y_j^T,
    Q^T dM_j Q = Y_j R_j Y_j^T:

    minimize    sum_i [ |alpha_i - beta_i|^2 + sum_j p_j (ya_ij - yb_ij)^T S_j (ya_ij - yb_ij) ] / j_s
                + c/j_s |s_i - um_i|^2_G
    subject to  beta_i + sum_j p_j Y_j S_j yb_ij = lam_i (mu * alpha_i + sum_j p_j Y_j R_j ya_ij)   (K(p) v = lam M(p) u)
                s_i = C alpha_i,  ya_ij = Y_j^T alpha_i,  yb_ij = Y_j^T beta_i                      (C = Pi T Q)
                [alpha_i^T M(p) alpha_k = 0, i < k, if ``orthogonality``]

    The auxiliary s, ya, yb keep the Hessian sparse (diagonal plus small
    blocks), which is what makes CasADi's exact Hessian cheap to build here
    (dense reduced matrices made the build far slower, see studies/results/README.md).
    """

    def __init__(self, pmr, test, m, ipopt_options=None, orthogonality=True):
        from .cre_joint import IPOPT_DEFAULTS

        t0 = time.perf_counter()
        nr, q, na = pmr.n_dofs, test.n_modes, pmr.n_params
        self.nr, self.q, self.na, self.m = nr, q, na, m
        self.lam = lam = np.asarray(test.lam, float)
        Kb, Mb = pmr.K0.toarray(), pmr.M0.toarray()
        mu, Q = sla.eigh(Mb, Kb)  # Q^T Kb Q = I, Q^T Mb Q = diag(mu)
        mu = np.maximum(mu, 0.0)
        self.Q, self.mu, self.Kb = Q, mu, Kb
        C = Q[:m, :]
        Ys, Ss, Rs = [], [], []
        for par in pmr.parameters:
            dk = Q.T @ par.dK_sparse.toarray() @ Q if par.dK_sparse is not None else np.zeros((nr, nr))
            dm = Q.T @ par.dM_sparse.toarray() @ Q if par.dM_sparse is not None else np.zeros((nr, nr))
            u, sv, _ = np.linalg.svd(np.hstack([dk, dm]))
            Y = u[:, sv > 1e-12 * max(sv.max(), 1e-300)]
            Ys.append(Y)
            Ss.append(Y.T @ dk @ Y)
            Rs.append(Y.T @ dm @ Y)
        self.Y, self.S, self.R = Ys, Ss, Rs
        X = ca.MX
        al = X.sym("alpha", nr, q)
        be = X.sym("beta", nr, q)
        p = X.sym("p", na)
        s = X.sym("s", m, q)
        ya = [X.sym(f"ya{j}", Ys[j].shape[1], q) for j in range(na)]
        yb = [X.sym(f"yb{j}", Ys[j].shape[1], q) for j in range(na)]
        um = X.sym("um", m, q)
        Gs = X.sym("Gs", m, m)  # c G / j_s
        inv_j = X.sym("inv_j")
        W = al - be
        cre = ca.sum1(ca.sum2(W * W))
        kb = 0
        ma = ca.DM(np.tile(mu[:, None], (1, q))) * al
        for j in range(na):
            dy = ya[j] - yb[j]
            cre = cre + p[j] * ca.sum1(ca.sum2(dy * ca.mtimes(ca.DM(Ss[j]), dy)))
            kb = kb + p[j] * ca.mtimes(ca.DM(Ys[j] @ Ss[j]), yb[j])
            if np.any(Rs[j]):
                ma = ma + p[j] * ca.mtimes(ca.DM(Ys[j] @ Rs[j]), ya[j])
        Rm = s - um
        J = inv_j * cre + ca.sum1(ca.sum2(Rm * ca.mtimes(Gs, Rm)))
        g = [ca.vec(be + kb - ma * ca.DM(np.tile(lam[None, :], (nr, 1)))), ca.vec(s - ca.mtimes(ca.DM(C), al))]
        for j in range(na):
            g.append(ca.vec(ya[j] - ca.mtimes(ca.DM(Ys[j].T), al)))
            g.append(ca.vec(yb[j] - ca.mtimes(ca.DM(Ys[j].T), be)))
        self.n_orth = q * (q - 1) // 2 if (orthogonality and q > 1) else 0
        osc = X.sym("osc", max(self.n_orth, 1))
        if self.n_orth:
            O = ca.mtimes(al.T, ma)  # one product for all pairs
            iu = [(i, k) for i in range(q) for k in range(i + 1, q)]
            g.append(ca.vertcat(*[O[i, k] for i, k in iu]) * osc)
        x = ca.vertcat(ca.vec(al), ca.vec(be), p, ca.vec(s), *[ca.vec(v) for v in ya], *[ca.vec(v) for v in yb])
        par = ca.vertcat(ca.vec(um), ca.vec(Gs), inv_j, osc)
        opts = {"ipopt": {**IPOPT_DEFAULTS, **(ipopt_options or {})}, "print_time": False, "error_on_fail": False}
        self.solver = ipopt_solver("cre_reduced", {"x": x, "f": J, "g": ca.vertcat(*g), "p": par}, opts)
        self.ipopt_options = dict(ipopt_options or {})
        self.C = C
        self.build_seconds = time.perf_counter() - t0

    def _mass(self, pa, A):
        MA = self.mu[:, None] * A
        for j, v in enumerate(pa):
            if np.any(self.R[j]):
                MA = MA + v * (self.Y[j] @ (self.R[j] @ (self.Y[j].T @ A)))
        return MA

    def _stiff(self, pa, B):
        KB = B.copy()
        for j, v in enumerate(pa):
            KB = KB + v * (self.Y[j] @ (self.S[j] @ (self.Y[j].T @ B)))
        return KB

    def solve(self, p0, A0, B0, um, G, r, lb, ub, jscale):
        """From reduced fields A0, B0 (in the reduced model's coordinates);
        returns (p, A, B, Stats, equilibrium residual, orthogonality residual)."""
        nr, q, na = self.nr, self.q, self.na
        c = r / (1 - r)
        Qi = self.Q.T @ self.Kb  # Q^-1
        al0, be0 = Qi @ A0, Qi @ B0
        ma0 = self._mass(p0, al0)
        mm = np.einsum("ij,ij->j", al0, ma0)
        osc = [1.0 / np.sqrt(mm[i] * mm[k]) for i in range(q) for k in range(i + 1, q)] or [1.0]
        fixed = np.concatenate([um.T.reshape(-1), ((c / jscale) * 0.5 * (G + G.T)).T.reshape(-1), [1.0 / jscale],
                                osc[: max(self.n_orth, 1)]])
        aux0 = [(self.C @ al0).T.reshape(-1)] + [(Y.T @ al0).T.reshape(-1) for Y in self.Y] + \
            [(Y.T @ be0).T.reshape(-1) for Y in self.Y]
        x0 = np.concatenate([al0.T.reshape(-1), be0.T.reshape(-1), p0, *aux0])
        n_aux = sum(len(a) for a in aux0)
        inf = np.full(2 * nr * q, np.inf)
        lbx = np.concatenate([-inf, np.broadcast_to(lb, na), np.full(n_aux, -np.inf)])
        ubx = np.concatenate([inf, np.broadcast_to(ub, na), np.full(n_aux, np.inf)])
        t0 = time.perf_counter()
        sol = self.solver(x0=x0, p=fixed, lbx=lbx, ubx=ubx, lbg=0, ubg=0)
        stats = ipopt_stats(self.solver, sol["f"], jscale, time.perf_counter() - t0, self.build_seconds)
        check_status(stats.status, self.ipopt_options)
        xs = np.asarray(sol["x"]).ravel()
        al = xs[: nr * q].reshape(q, nr).T
        be = xs[nr * q: 2 * nr * q].reshape(q, nr).T
        pa = xs[2 * nr * q: 2 * nr * q + na]
        KB = self._stiff(pa, be)
        MA = self._mass(pa, al)
        eq = float(np.max(np.linalg.norm(KB - MA * self.lam[None, :], axis=0)
                          / np.maximum(np.linalg.norm(KB, axis=0), 1e-300)))
        d = np.sqrt(np.einsum("ij,ij->j", al, MA))
        O = (al.T @ MA) / np.outer(d, d)
        orth = float(np.max(np.abs(O - np.diag(np.diag(O))))) if q > 1 else 0.0
        return pa, self.Q @ al, self.Q @ be, stats, eq, orth


class Formulation(Base):
    """``cre_reduced``: options ``n_modes`` (modal part of the basis; default
    2 q; 0: no eigen-solution, a block-Krylov basis of depth
    ``mass_enrichment`` on Psi instead, which needed a deeper, larger basis for
    the same map agreement and was no faster), ``mass_enrichment``
    (depth of the K^-1 M Psi terms), ``refresh`` (basis
    rebuilds per correction), ``orthogonality`` (u_i^T M u_j = 0 in the NLP,
    as in cre_joint; off by default: its Hessian couples every pair of modes
    and made the NLP several times slower, while the exact-data solution
    satisfies it anyway; figures in studies/results/README.md)."""

    name = NAME
    own_localization = True

    def __init__(self, n_modes=None, mass_enrichment=1, refresh=3, orthogonality=False, tol=1e-6):
        self.n_modes, self.mass_enrichment, self.refresh = n_modes, mass_enrichment, refresh
        self.orthogonality, self.tol = orthogonality, tol
        self._basis, self._dirs = {}, {}
        self.last = {}

    def _nm(self, pm, test):
        if self.n_modes == 0:
            return 0
        n_mass = int(np.count_nonzero(abs(pm.M0).sum(axis=0)))
        return min(self.n_modes or 2 * test.n_modes, n_mass, pm.n_dofs)

    def basis(self, pm, test, p, idx, directions=()):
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

    # ------------------------------------------------------------ localization
    def localize(self, pm, test, p, r, *, idx, weighting="auto", G=None):
        """The localization stage in the reduced basis at p, expanded to the full
        model for the error map (a full ``Localization``)."""
        t0 = time.perf_counter()
        p = np.zeros(pm.n_params) if p is None else np.asarray(p, float)
        b = self.basis(pm, test, p, idx)
        pmr, _ = reduced_model(pm, b, ())
        Lr = localize(pmr, test, r=r, sensor_idx=np.arange(b.m), G=G, weighting=weighting)
        L = self.expand(pm, b, Lr, p, idx)
        self.last = {"basis": b, "reduced": pmr, "Lr": Lr}
        return dataclasses.replace(L, seconds=time.perf_counter() - t0)

    @staticmethod
    def expand(pm, b, Lr, p, idx):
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

    # ------------------------------------------------------------ selection
    def score(self, pm, test, L, p, active, settings):
        """The candidates scored like ``cre_nlp.select.greedy.score_candidates`` (same
        shortlist), with the exact 1-D removal scores of the Woodbury screening of the
        reduced model."""
        zones = ZoneMap(pm, L)
        cand = shortlist(pm, L, test.lam, [j for j in range(pm.n_params) if j not in set(active)],
                         settings.screen, zones)
        b = self.basis(pm, test, p, L.sensor_idx)
        pmr, pr = reduced_model(pm, b, cand)
        Lr = localize(pmr, test, r=L.r, p=pr, sensor_idx=np.arange(b.m), G=L.G)
        scr = Screener(pmr, test, Lr, pr)  # caches each candidate's eigen-decomposition
        fb = pm.factor_bounds(settings.bounds)
        scores = [zones.record(pm, j, *scr.best(k, tuple(fb[j]))) for k, j in enumerate(cand)]
        scores.sort(key=lambda s: -s.removal)
        return scores

    # ------------------------------------------------------------ correction
    def correct(self, pm, test, active, p, r, bounds, *, L=None, ipopt_options=None, near_solution=False,
                scale=None):
        t0 = time.perf_counter()
        active = list(active)
        p = np.asarray(p, float)
        idx = L.sensor_idx if L is not None else pm.sensor_index(test.sensors, test.source)
        if L is None:
            L = self.localize(pm, test, p, r, idx=idx)
        bnd = np.asarray(bounds, float).reshape(len(active), 2) - 1.0
        x = p[active].copy()
        its, build, solve, sizes, status, ok, J = 0, 0.0, 0.0, [], "not run", False, float("nan")
        eq = orth = float("nan")
        for k in range(max(1, self.refresh)):
            pk = with_values(p, active, x)
            # first pass: the stage's basis (at L.p) enriched with the parameter directions
            b = self.basis(pm, test, L.p if k == 0 else pk, idx, directions=tuple(active))
            pmr, _ = reduced_model(pm, b, active)
            pr = x.copy()
            L0 = localize(pmr, test, r=r, p=pr, sensor_idx=np.arange(b.m), G=L.G)
            nlp = ReducedNLP(pmr, test, b.m, ipopt_options=ipopt_options, orthogonality=self.orthogonality)
            pa, _, _, st, eq, orth = nlp.solve(pr, L0.U, L0.V, L.um, L.G, r, bnd[:, 0], bnd[:, 1], L.objective)
            its += st.iterations
            build += st.build_seconds
            solve += st.seconds
            sizes.append(b.size)
            status, ok, J = st.status, st.success, st.objective
            moved = float(np.max(np.abs(pa - x))) if k else float("inf")
            x = pa.copy()
            if k and moved < self.tol:
                break
        stats = Stats(status=status, success=ok, iterations=its, seconds=time.perf_counter() - t0,
                      build_seconds=build, objective=J)
        return Correction(p_active=x, stats=stats, objective=J, equilibrium_residual=eq, orthogonality_residual=orth,
                          info={"basis_sizes": sizes, "ipopt_seconds": solve, "passes": len(sizes)})
