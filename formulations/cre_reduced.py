"""The joint CRE NLP in a reduced basis: u_i = T a_i, v_i = T b_i.

After Deraemaeker, Ladeveze & Leconte, "Reduced bases for model updating in
structural dynamics based on constitutive relation error", CMAME 191 (2002).
The basis T = [Psi | X] (static residual vectors of the sensors, the current
model's lowest modes, the K^-1 M Psi terms and, in a correction, the static
responses to the free parameters' directions) is the localization's reduced-basis
back-end, ``cre_nlp.localize.reduced``: with Pi T = [I 0] the reduced problem is
again an affine parametric model,

    K_r(p) = T^T K_base T + sum_j p_j T^T dK_j T,   M_r(p) likewise,

on which the localization (``localize(..., basis=...)``), the screening
(``cre_nlp.select.scoring.score_in_basis``) and the joint NLP (``ReducedNLP``)
run unchanged.  The NLP size is 2 q dim(T) + n_p whatever n.  The basis is
rebuilt at the corrected parameters (``refresh`` times per correction, until
the parameters stop moving), as the paper's stages rebuild the model.
"""
from __future__ import annotations

import time

import casadi as ca
import numpy as np
import scipy.linalg as sla

from cre_nlp.localize.error_map import localize
from cre_nlp.localize.reduced import ReducedBasis, reduced_model

from . import Base, Correction, Stats, with_values
from .casadi_tools import IPOPT_DEFAULTS, check_status, ipopt_solver, ipopt_stats

NAME = "cre_reduced"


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

    def __init__(self, n_modes: int | None = None, mass_enrichment: int = 1, refresh: int = 3,
                 orthogonality: bool = False, tol: float = 1e-6):
        self.refresh, self.orthogonality, self.tol = refresh, orthogonality, tol
        #: the localization's back-end (``localize(..., basis=form.basis)``), shared by its stages
        self.basis = ReducedBasis(n_modes, mass_enrichment)

    # ------------------------------------------------------------ correction
    def correct(self, pm, test, active, p: np.ndarray, r: float, bounds, *, L=None, ipopt_options: dict | None = None,
                near_solution: bool = False, scale: float | None = None) -> Correction:
        """The stage's correction by ``ReducedNLP`` in the basis at L.p enriched with the free
        parameters' directions, rebuilt at the corrected parameters up to ``refresh`` times."""
        t0 = time.perf_counter()
        active = list(active)
        p = np.asarray(p, float)
        idx = L.sensor_idx if L is not None else pm.sensor_index(test.sensors, test.source)
        if L is None:
            L = localize(pm, test, r=r, p=p, sensor_idx=idx, basis=self.basis)
        bnd = np.asarray(bounds, float).reshape(len(active), 2) - 1.0
        x = p[active].copy()
        its, build, solve, sizes, status, ok, J = 0, 0.0, 0.0, [], "not run", False, float("nan")
        eq = orth = float("nan")
        for k in range(max(1, self.refresh)):
            pk = with_values(p, active, x)
            # first pass: the stage's basis (at L.p) enriched with the parameter directions
            b = self.basis.at(pm, test, L.p if k == 0 else pk, idx, directions=tuple(active))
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
