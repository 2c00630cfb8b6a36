"""Joint CRE correction NLP (Ladeveze, Nedjar & Reynier 1994, "Correction Process").

Decision variables: u_i, v_i for every measured mode i and the selected
parameters p.  With K(p) = K_base + sum_j p_j dK_j and M(p) likewise:

    minimize    sum_i ||u_i - v_i||^2_{K(p)} + r/(1-r) ||Pi u_i - Pi u_meas,i||^2_{K_r}     (eq. 12, summed)
    subject to  K(p) v_i = lam_i M(p) u_i                     for every i               (eq. 13, "equilibrium")
                u_i^T M(p) u_j = 0                             for i < j                 ("orthogonality")
                p_lo <= p <= p_hi                              (K(p), M(p) stay positive definite)

The paper eliminates u, v (eq. 15) and runs a conjugate gradient on p; here the whole problem is one
NLP solved by IPOPT (exact Hessian, MUMPS).  K(p) is built (CasADi MX) through a nonzero map on the union
pattern of |K_base| and every |dK_j| (never a numeric sum, where couplings could cancel).  Rows scaled by
1/diag(K_base), objective by its warm-start value; data (lam, Pi u_meas, K_r, r) are NLP parameters.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import casadi as ca
import numpy as np
import scipy.sparse as sp

from cre_nlp.errors import SolverError
from cre_nlp.localize.kkt import is_diagonal
from cre_nlp.model.linalg import symmetric_lu

from . import Base, Correction, Stats, stage_localization, with_values
from .casadi_tools import (
    IPOPT_DEFAULTS,
    SEVERAL_FREE,
    WARM_OPTIONS,
    Blocks,
    affine_matrix,
    check_status,
    dm_sparse,
    ipopt_solver,
    ipopt_stats,
    sparse_keys,
)

NAME = "cre_joint"

@dataclass(frozen=True)
class JointSolution:
    p_active: np.ndarray
    U: np.ndarray
    V: np.ndarray
    stats: Stats
    equilibrium_residual: float  # max_i ||K v_i - lam_i M u_i|| / ||K v_i||
    orthogonality_residual: float  # max_{i<j} |u_i^T M u_j| / sqrt(m_ii m_jj)
    x: np.ndarray | None = None  # the NLP's primal solution (all variables, for a warm start)
    lam_x: np.ndarray | None = None  # bound multipliers
    lam_g: np.ndarray | None = None  # constraint multipliers


class JointDeclaration:
    """The joint CRE NLP declared in the paper's notation (CasADi symbols; module docstring).

    Variable blocks (``variables``): u_i, v_i of every mode (columns of U, V), the free
    parameters p and, for the Guyan norm, an auxiliary field z_i per mode; NLP parameters:
    the measured shapes um, the measurement norm, 1/jscale and the orthogonality scales.
    ``matrices``: K(p), M(p), affine in p on the union pattern.  ``objective``: eq. 12
    summed over the modes.  ``constraints``: the named groups "eq" (eq. 13, rows scaled
    by 1/diag(K_base)), "zc" (Pi z_i = Pi u_i - um_i, Guyan norm) and "orth"
    (u_i^T M(p) u_j = 0, i < j).  ``hessian``, ``gradient`` and ``jacobian``: the
    derivatives IPOPT is given, written out."""

    def __init__(self, n: int, q: int, idx: np.ndarray, lam: np.ndarray, Kb, Mb, dK: list, dM: list,
                 orthogonality: bool, measurement: str, symbolic: str):
        if measurement not in ("guyan", "matrix", "diagonal"):
            raise ValueError(f"measurement must be 'guyan', 'matrix' or 'diagonal', got {measurement!r}")
        self.n, self.q, self.m, self.na = n, q, len(idx), len(dK)
        self.idx, self.lam, self.measurement = idx, lam, measurement
        self.X = {"MX": ca.MX, "SX": ca.SX}[symbolic]
        self.variables()
        self.matrices(Kb, Mb, dK, dM)
        self.objective()
        self.constraints(Kb, orthogonality)
        self.layouts()

    def variables(self):
        """u_i, v_i (U, V: n x q), p (n_a); NLP parameters um (m x q), c K_r / jscale (m x m, or
        its diagonal), 1/jscale and the orthogonality scales."""
        X, n, q, m = self.X, self.n, self.q, self.m
        self.p = X.sym("p", self.na)
        self.U = X.sym("U", n, q)
        self.V = X.sym("V", n, q)
        self.um = X.sym("um", m, q)
        self.Gd = X.sym("Gd", m) if self.measurement == "diagonal" else None
        self.Gs = ca.diag(self.Gd) if self.Gd is not None else X.sym("Gs", m, m)
        self.inv_j = X.sym("inv_jscale")
        self.n_pairs = q * (q - 1) // 2
        self.ospar = X.sym("oscale", max(self.n_pairs, 1))

    def matrices(self, Kb, Mb, dK, dM):
        """K(p) = K_base + sum_j p_j dK_j and M(p) likewise, through nonzero maps (``affine_matrix``)."""
        X = self.X
        self.mass_free = [j for j, d in enumerate(dM) if d.nnz]
        self.Kp, self.sK, self.kkeys = affine_matrix(X, Kb, dK, self.p)
        self.Mp = affine_matrix(X, Mb, dM, self.p)[0] if self.mass_free else dm_sparse(Mb)
        self.dKs = [dm_sparse(d) for d in dK]
        self.dMs = [dm_sparse(d) for d in dM] if self.mass_free else None

    def objective(self):
        """J = sum_i ||u_i - v_i||^2_{K(p)} / jscale + c/jscale ||Pi u_i - um_i||^2_{K_r} (eq. 12).
        With the Guyan norm the measurement term is min z^T K_c z over Pi z = Pi u - um, through
        the auxiliary fields z_i (``Z``) and the constraint group "zc"; else R^T G R."""
        X, U, V = self.X, self.U, self.V
        W = U - V
        cre = ca.sum1(ca.sum2(W * ca.mtimes(self.Kp, W)))
        self.R = R = U[self.idx.tolist(), :] - self.um
        self.Z = self.kc_nz = self.cz = None
        if self.measurement == "guyan":
            self.Z = X.sym("Z", self.n, self.q)
            self.kc_nz = X.sym("Kc_nz", self.sK.nnz())
            self.cz = X.sym("c_over_jscale")
            meas = self.cz * ca.sum1(ca.sum2(self.Z * ca.mtimes(X(self.sK, self.kc_nz), self.Z)))
            self.zvars, self.zcons = [ca.vec(self.Z)], [ca.vec(self.Z[self.idx.tolist(), :] - R)]
            self.mpar = [self.kc_nz, self.cz]
        else:
            meas = ca.sum1(ca.sum2(R * ca.mtimes(self.Gs, R)))
            self.zvars, self.zcons = [], []
            self.mpar = [self.Gd] if self.measurement == "diagonal" else [ca.vec(self.Gs)]
        self.J = (cre * self.inv_j) + meas

    def constraints(self, Kb, orthogonality):
        """The groups: "eq" K(p) v_i = lam_i M(p) u_i (eq. 13) scaled by 1/diag(K_base), "zc" and
        "orth" u_i^T M(p) u_j = 0 (i < j) scaled by 1/sqrt(m_ii m_jj) at the warm start."""
        n, q, U = self.n, self.q, self.U
        k_diag = np.asarray(Kb.diagonal()).ravel()
        self.rs_dm = ca.DM(1.0 / np.where(k_diag > 0, k_diag, 1.0))
        self.MU = ca.mtimes(self.Mp, U)
        # lam_i M u_i column by column: a product with diag(lam) as a dense DM would make every
        # mode's equilibrium structurally depend on every other mode's u (and the KKT fill 5x)
        eq = (ca.mtimes(self.Kp, self.V) - self.MU * ca.repmat(ca.DM(self.lam).T, n, 1)) * ca.repmat(self.rs_dm, 1, q)
        self.g = [ca.vec(eq), *self.zcons]
        self.n_orth = self.n_pairs if (orthogonality and q > 1) else 0
        if self.n_orth:
            # its exact Hessian couples every pair of modes at every mass DOF (left out by
            # hessian="mode_blocks")
            self.g.append(ca.vertcat(*[ca.dot(U[:, i], self.MU[:, j]) for i in range(q) for j in range(i + 1, q)])
                          * self.ospar)
        self.rs = np.asarray(self.rs_dm).ravel()

    def layouts(self):
        """x, the NLP parameters and g as CasADi vectors, and their layouts by name (``Blocks``)."""
        n, q, m, na = self.n, self.q, self.m, self.na
        self.gb = Blocks([("eq", (n, q))] + ([("zc", (m, q))] if self.zcons else [])
                         + ([("orth", (self.n_orth,))] if self.n_orth else []))
        self.x = ca.vertcat(ca.vec(self.U), ca.vec(self.V), self.p, *self.zvars)
        self.par = ca.vertcat(ca.vec(self.um), *self.mpar, self.inv_j, self.ospar)
        self.xb = Blocks([("U", (n, q)), ("V", (n, q)), ("p", (na,))] + ([("Z", (n, q))] if self.zvars else []))
        self.pb = Blocks([("um", (m, q))]
                         + ([("Kc_nz", (self.sK.nnz(),)), ("c_over_jscale", (1,))] if self.measurement == "guyan"
                            else [("Gd", (m,))] if self.measurement == "diagonal" else [("Gs", (m, m))])
                         + [("inv_jscale", (1,)), ("oscale", (max(self.n_pairs, 1),))])
        self.gg = ca.vertcat(*self.g)

    def derivatives(self, hessian):
        """IPOPT's options for the derivatives written out: ``hess_lag``, ``grad_f`` and (with
        orthogonality) ``jac_g``.  The Lagrangian is at most bilinear: its Hessian written out
        block by block.  CasADi's own (sparsity detection + colouring over all n q unknowns)
        grows like n^2 and then dominates the build (see studies/results/README.md)."""
        guyan = self.measurement == "guyan"
        Kc_m = self.X(self.sK, self.kc_nz) if guyan else None
        out = {"hess_lag": self.hessian(hessian, Kc_m), "grad_f": self.gradient(Kc_m)}
        if self.n_orth:
            out["jac_g"] = self.jacobian()
        return out

    def hessian(self, kind, Kc):
        """``hess_lag`` for IPOPT: (x, p, lam_f, lam_g) -> upper triangle of the Hessian of
        lam_f f + lam_g^T g, with x = [vec U, vec V, p, vec Z].  Blocks (W_i = u_i - v_i,
        y_i = the equilibrium multipliers of mode i scaled as its rows, nu_ij those of the
        orthogonality constraints times their scales, a = 2 lam_f / jscale):
        U_iU_i, V_iV_i = a K(p) (+ the measurement term), U_iV_i = -a K(p), U_iU_j = nu_ij M(p)
        (``kind`` "analytic" only), Z_iZ_i = lam_f c (K_c + K_c^T),
        p_kU_i = a dK_k W_i - lam_i dM_k y_i + sum_j nu_ij dM_k u_j,
        p_kV_i = -a dK_k W_i + dK_k y_i, p p = 0 (everything is affine in p)."""
        X, n, q, m, na = self.X, self.n, self.q, self.m, self.na
        U, V, Kp, Mp, dK, dM = self.U, self.V, self.Kp, self.Mp, self.dKs, self.dMs
        Gs = self.Gs if Kc is None else None
        lf = X.sym("lam_f")
        lg = X.sym("lam_g", int(self.gg.numel()))
        Y = ca.reshape(lg[: n * q], n, q) * ca.repmat(ca.DM(self.rs_dm), 1, q)
        nu = self._orthogonality_multipliers(lg, n * q + (m * q if Kc is not None else 0))
        a = 2 * lf * self.inv_j
        W = U - V
        aK = a * Kp
        if Gs is not None:  # matrix measurement: 2 lam_f Pi^T G Pi on every U_iU_i block
            E = ca.DM(ca.Sparsity.triplet(n, m, [int(v) for v in self.idx], list(range(m))), 1.0)
            uu_diag = aK + lf * ca.mtimes(ca.mtimes(E, Gs + Gs.T), E.T)
        else:
            uu_diag = aK
        # block rows/columns: U_1..U_q, V_1..V_q, p, Z_1..Z_q; structurally zero unless set below
        sizes = [n] * (2 * q) + [na] + ([n] * q if Kc is not None else [])
        B = [[X(r, c) for c in sizes] for r in sizes]
        P = 2 * q
        for i in range(q):
            B[i][i] = uu_diag
            B[i][q + i] = B[q + i][i] = -aK
            B[q + i][q + i] = aK
            for j in range(q):
                if j != i and nu and kind == "analytic":
                    B[i][j] = nu[(i, j)] * Mp
            cu, cv = [], []
            for k in range(na):
                col_u = a * ca.mtimes(dK[k], W[:, i])
                col_v = -col_u + ca.mtimes(dK[k], Y[:, i])
                if dM is not None and dM[k].nnz():
                    col_u = col_u - self.lam[i] * ca.mtimes(dM[k], Y[:, i])
                    for j in range(q):
                        if j != i and nu:
                            col_u = col_u + nu[(i, j)] * ca.mtimes(dM[k], U[:, j])
                cu.append(col_u)
                cv.append(col_v)
            if na:
                B[i][P] = ca.horzcat(*cu)
                B[P][i] = B[i][P].T
                B[q + i][P] = ca.horzcat(*cv)
                B[P][q + i] = B[q + i][P].T
            if Kc is not None:
                B[P + 1 + i][P + 1 + i] = lf * self.cz * (Kc + Kc.T)
        H = ca.blockcat(B)
        return ca.Function("nlp_hess_l", [self.x, self.par, lf, lg], [ca.triu(H)],
                           ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"])

    def _orthogonality_multipliers(self, lg, off):
        """nu_ij = nu_ji: the orthogonality rows' multipliers (from position ``off`` of lam_g)
        times their scales; {} without those rows."""
        nu = {}
        if self.n_orth:
            k = 0
            for i in range(self.q):
                for j in range(i + 1, self.q):
                    nu[(i, j)] = nu[(j, i)] = lg[off + k] * self.ospar[k]
                    k += 1
        return nu

    def gradient(self, Kc):
        """``grad_f`` for IPOPT: (x, p) -> (f, its gradient), written out: with W_i = u_i - v_i,
        d/du_i = (K + K^T) W_i / jscale (+ the measurement term on the sensors' rows),
        d/dv_i = -(K + K^T) W_i / jscale, d/dp_k = sum_i W_i^T dK_k W_i / jscale, and for the
        Guyan norm's auxiliary fields d/dz_i = c (K_c + K_c^T) z_i / jscale.  CasADi's reverse
        mode through K(p)'s nonzeros took 1.2 s per evaluation at 10^4 DOFs."""
        n, m, Kp, inv_j = self.n, self.m, self.Kp, self.inv_j
        Gs = self.Gs if Kc is None else None
        W = self.U - self.V
        gW = inv_j * (ca.mtimes(Kp, W) + ca.mtimes(Kp.T, W))
        gU = gW
        if Gs is not None:
            E = ca.DM(ca.Sparsity.triplet(n, m, [int(v) for v in self.idx], list(range(m))), 1.0)
            gU = gU + ca.mtimes(E, ca.mtimes(Gs + Gs.T, self.R))
        gp = [inv_j * ca.sum1(ca.sum2(W * ca.mtimes(d, W))) for d in self.dKs]
        parts = [ca.vec(gU), ca.vec(-gW), *gp]
        if Kc is not None:
            parts.append(ca.vec(self.cz * (ca.mtimes(Kc, self.Z) + ca.mtimes(Kc.T, self.Z))))
        # dense: IPOPT's gradient is a dense array, filled from the output's nonzeros in order (a
        # parameter without stiffness, e.g. a point mass, has a structurally zero entry)
        return ca.Function("nlp_grad_f", [self.x, self.par], [self.J, ca.densify(ca.vertcat(*parts))],
                           ["x", "p"], ["f", "grad_f_x"])

    def jacobian(self):
        """The constraints' Jacobian: CasADi's for the equilibrium and measurement rows, the
        orthogonality rows written out (d(u_i^T M u_j)/du_i = M u_j, /du_j = M u_i, /dp_l =
        u_i^T dM_l u_j).  CasADi's own Jacobian of the pairs' dot products was 100x larger: on
        the footbridge (946 DOFs, 5 modes) 101,846 nodes, 0.12 s per evaluation and 5.8 s to
        build, against 711 nodes and 0.01 s without those rows."""
        X, n, q, U, MU = self.X, self.n, self.q, self.U, self.MU
        pairs = [(i, j) for i in range(q) for j in range(i + 1, q)]
        rows = []
        dMU = [ca.mtimes(d, U) for d in self.dMs] if self.dMs is not None else []
        for k, (i, j) in enumerate(pairs):
            blocks = [X(1, n) for _ in range(q)]
            blocks[i], blocks[j] = MU[:, j].T, MU[:, i].T
            dp = (ca.horzcat(*[ca.dot(U[:, i], d[:, j]) for d in dMU]) if dMU else X(1, self.na))
            parts = [ca.horzcat(*blocks), X(1, n * q), dp] + ([X(1, n * q)] if self.zvars else [])
            rows.append(ca.horzcat(*parts) * self.ospar[k])
        jac = ca.vertcat(ca.jacobian(ca.vertcat(*self.g[:-1]), self.x), *rows)
        return ca.Function("nlp_jac_g", [self.x, self.par], [self.gg, jac], ["x", "p"], ["g", "jac_g_x"])


class JointNLP:
    """The joint CRE NLP for one model, one test and one set of free parameters.

    Build once; ``solve`` may be called again (new warm start, bounds, r or
    stage matrices K_r) without rebuilding.  The problem itself is declared by
    ``JointDeclaration``.
    """

    def __init__(self, pm, test, active, p_fixed: np.ndarray, sensor_idx: np.ndarray, ipopt_options: dict | None = None,
                 orthogonality: bool = True, measurement: str = "guyan", symbolic: str = "MX",
                 warm_start: bool = False, hessian: str = "mode_blocks"):
        """``measurement``: "guyan" when the norm on the measured DOFs is the Guyan
        reduction K_r of a stiffness K_c (then ||x||^2_{K_r} = min z^T K_c z over
        z with Pi z = x, written with an auxiliary field z_i per mode so that the
        KKT matrix stays sparse), "diagonal" for a given diagonal G (the std
        weighting's), or "matrix" for any given G (its m x m block is dense in every
        mode's Hessian: 1.4 M entries per mode at 1,170 sensors).
        ``hessian``: "mode_blocks" (default), "analytic" or "casadi".  "analytic" is
        the Lagrangian's exact Hessian written out block by block
        (``JointDeclaration.hessian``), "casadi" the same by CasADi's AD.  "mode_blocks"
        is "analytic" without the orthogonality constraints' curvature between
        modes (nu_ij M(p) in the u_i u_j blocks): the objective, the constraints
        and their Jacobians stay exact, so IPOPT converges to the same KKT point,
        while the KKT matrix keeps one block per mode coupled only through p and
        the orthogonality rows.  On the footbridge (946 DOFs, 5 modes) that block
        at every mass DOF tripled the factor (3.3 M -> 10.5 M nonzeros) and an
        IPOPT iteration took 1.6 s instead of 0.55 s, in about as many iterations
        (studies/results/README.md)."""
        t0 = time.perf_counter()
        self.pm = pm
        self.active = np.asarray(active, dtype=int)
        self.idx = np.asarray(sensor_idx)
        n, q, m = pm.n_dofs, test.n_modes, len(sensor_idx)
        self.n, self.q, self.m, self.na = n, q, m, len(self.active)
        self.lam = np.asarray(test.lam, float)
        self.p_base = p_base = np.asarray(p_fixed, float).copy()
        p_base[self.active] = 0.0
        Kb, Mb = pm.K(p_base), pm.M(p_base)
        dK = [pm.triplets("K").matrix(n, select=[j]) for j in self.active]
        dM = [pm.triplets("M").matrix(n, select=[j]) for j in self.active]
        d = JointDeclaration(n, q, self.idx, self.lam, Kb, Mb, dK, dM, orthogonality, measurement, symbolic)
        self.measurement, self.n_orth, self.rs, self._kkeys = measurement, d.n_orth, d.rs, d.kkeys
        self.xb, self.pb, self.gb = d.xb, d.pb, d.gb
        self.ipopt_options = dict(ipopt_options or {})
        barrier = SEVERAL_FREE if self.na > 1 else {}
        ip = {**IPOPT_DEFAULTS, **barrier, **self.ipopt_options}
        opts = {"ipopt": ip, "print_time": False, "error_on_fail": False}
        self.warm_start = warm_start
        self.hessian = hessian
        if hessian in ("analytic", "mode_blocks"):
            opts.update(d.derivatives(hessian))
        elif hessian != "casadi":
            raise ValueError(f"hessian must be 'mode_blocks', 'analytic' or 'casadi', got {hessian!r}")
        # a cold solver (IPOPT's own barrier start) and, for dual warm starts, a second one on the
        # same expressions (made on first use): IPOPT's options are fixed when a solver is made,
        # and a small barrier start without multipliers failed (Error_In_Step_Computation)
        self._problem = {"x": d.x, "f": d.J, "g": d.gg, "p": d.par}
        self._warm_opts = {**opts, "ipopt": {**ip, **WARM_OPTIONS, **self.ipopt_options}}
        self._warm_solver = None
        self._cold_opts, self._cold_solver = opts, None
        if not warm_start:  # the only solver: made now (a rejected IPOPT option is an error at once)
            self._cold_solver = ipopt_solver("cre_joint", self._problem, opts)
        self.n_g = int(d.gg.numel())
        self.Kb, self.Mb, self.dK, self.dM = Kb, Mb, dK, dM
        self.build_seconds = time.perf_counter() - t0

    def _orth_residual(self, x):
        q = self.q
        U = self.xb.unpack(x, "U")
        _, M = self.matrices(self.xb.unpack(x, "p"))
        MU = M @ U
        d = np.sqrt(np.einsum("ij,ij->j", U, MU))
        O = (U.T @ MU) / np.outer(d, d)
        return float(np.max(np.abs(O - np.diag(np.diag(O))))) if q > 1 else 0.0

    def matrices(self, p_active):
        K = self.Kb + sum((pj * d for pj, d in zip(p_active, self.dK)), sp.csc_matrix(self.Kb.shape))
        M = self.Mb + sum((pj * d for pj, d in zip(p_active, self.dM)), sp.csc_matrix(self.Mb.shape))
        return sp.csc_matrix(K), sp.csc_matrix(M)

    def _constraint_jacobian(self, X, x, par, gg, g_rest, U, MU, dMs, ospar, na, has_z):
        """The constraints' Jacobian: CasADi's for the equilibrium and measurement rows, the
        orthogonality rows written out (d(u_i^T M u_j)/du_i = M u_j, /du_j = M u_i, /dp_l =
        u_i^T dM_l u_j).  CasADi's own Jacobian of the pairs' dot products was 100x larger: on
        the footbridge (946 DOFs, 5 modes) 101,846 nodes, 0.12 s per evaluation and 5.8 s to
        build, against 711 nodes and 0.01 s without those rows."""
        n, q = self.n, self.q
        pairs = [(i, j) for i in range(q) for j in range(i + 1, q)]
        rows = []
        dMU = [ca.mtimes(d, U) for d in dMs] if dMs is not None else []
        for k, (i, j) in enumerate(pairs):
            blocks = [X(1, n) for _ in range(q)]
            blocks[i], blocks[j] = MU[:, j].T, MU[:, i].T
            dp = (ca.horzcat(*[ca.dot(U[:, i], d[:, j]) for d in dMU]) if dMU else X(1, na))
            parts = [ca.horzcat(*blocks), X(1, n * q), dp] + ([X(1, n * q)] if has_z else [])
            rows.append(ca.horzcat(*parts) * ospar[k])
        jac = ca.vertcat(ca.jacobian(g_rest, x), *rows)
        return ca.Function("nlp_jac_g", [x, par], [gg, jac], ["x", "p"], ["g", "jac_g_x"])

    def pair_multipliers(self, U0, V0, um, G, c, jscale):
        """The constraint multipliers at a start (U0, V0) that are the admissible pairs at p0
        (eqs. 13-15: the localization's optimum for p fixed), in closed form: stationarity in
        v_i gives the equilibrium multiplier K (rs y_i) = (2 / jscale) K w_i, in u_i (or z_i)
        the measurement one, -2 (c / jscale) G (Pi u_i - um_i); orthogonality's are zero."""
        W0 = U0 - V0
        duals = {"eq": (2.0 / jscale) * W0 / self.rs[:, None]}
        if "zc" in self.gb:
            duals["zc"] = -2.0 * (c / jscale) * (np.asarray(G) @ (U0[self.idx, :] - um))
        return self.gb.pack(duals)

    def make_solver(self, warm):
        """Make the solver the next solve uses now: the warm-started one (``warm``) or the cold one."""
        if warm and self.warm_start and self._warm_solver is None:
            self._warm_solver = ipopt_solver("cre_joint_warm", self._problem, self._warm_opts)
        elif not warm:
            self.solver  # noqa: B018  (made on first access)

    @property
    def solver(self):
        """The solver from IPOPT's own cold start, made on first use: a warm-started NLP
        (``warm_start=True``) needs it only when a warm solve fails (each costs a build of
        the problem, 6 s at 10^4 unknowns)."""
        if self._cold_solver is None:
            self._cold_solver = ipopt_solver("cre_joint", self._problem, self._cold_opts)
        return self._cold_solver

    def solve(self, p0, U0, V0, um, G, r, lb=-0.95, ub=9.0, jscale=None, Kc=None, warm=None, pairs_start=False):
        """Solve from the warm start (p0, U0, V0); ``jscale`` divides the objective
        (default: its value at the warm start).  With measurement="guyan", ``Kc``
        is the stiffness whose Guyan reduction is ``G`` (default K(p0)).
        Parameters with lb == ub are fixed (IPOPT removes them): one NLP built
        over a superset of parameters serves every stage.  ``warm``: a previous
        ``JointSolution`` of this NLP whose multipliers start the solve (built
        with ``warm_start=True``); the primal start stays (p0, U0, V0).
        ``pairs_start``: (U0, V0) are the admissible pairs at p0, so the
        multipliers start in closed form (``pair_multipliers``).  A warm-started
        solve that fails is redone from IPOPT's cold start."""
        n, q = self.n, self.q
        c = r / (1 - r)
        K0, M0 = self.matrices(p0)
        W0 = U0 - V0
        res0 = U0[self.idx, :] - um
        j0 = float(np.einsum("ij,ij->", W0, K0 @ W0) + c * np.einsum("ij,ik,kj->", res0, G, res0))
        jscale = max(j0 if jscale is None else jscale, 1e-300)
        MU = M0 @ U0
        mu = np.einsum("ij,ij->j", U0, MU)
        osc = [1.0 / np.sqrt(mu[i] * mu[j]) for i in range(q) for j in range(i + 1, q)] or [1.0]
        if self.measurement == "guyan":
            Kc = K0 if Kc is None else sp.csc_matrix(Kc)
            keys, vals = sparse_keys(Kc)
            pos = np.searchsorted(self._kkeys, keys)
            if np.any(pos >= len(self._kkeys)) or np.any(self._kkeys[np.minimum(pos, len(self._kkeys) - 1)] != keys):
                raise ValueError("Kc has nonzeros outside the NLP's stiffness pattern")
            kc_nz = np.zeros(len(self._kkeys))
            np.add.at(kc_nz, pos, vals)
            meas = {"Kc_nz": kc_nz, "c_over_jscale": c / jscale}
            # warm start of z: the minimal-energy extension of each residual
            rhs = np.zeros((n, q))
            rhs[self.idx, :] = G @ res0
            Kc.sort_indices()
            start = {"Z": symmetric_lu(Kc.tocsc()).solve(rhs)}
        elif self.measurement == "diagonal":
            G = np.asarray(G, float)
            if not is_diagonal(G):
                raise ValueError("this NLP's measurement norm is diagonal: G has off-diagonal entries")
            meas, start = {"Gd": (c / jscale) * np.diag(G)}, {}
        else:
            meas, start = {"Gs": (c / jscale) * 0.5 * (G + G.T)}, {}
        fixed = self.pb.pack({"um": um, **meas, "inv_jscale": 1.0 / jscale, "oscale": osc})
        call = {"x0": self.xb.pack({"U": U0, "V": V0, "p": p0, **start}), "p": fixed, "lbg": 0, "ubg": 0,
                "lbx": self.xb.pack({"p": lb}, fill=-np.inf), "ubx": self.xb.pack({"p": ub}, fill=np.inf)}
        solver = None
        if warm is not None and warm.lam_g is not None and self.warm_start:
            call["lam_g0"] = warm.lam_g
            call["lam_x0"] = warm.lam_x
        elif pairs_start and self.warm_start:
            call["lam_g0"] = self.pair_multipliers(U0, V0, um, G, c, jscale)
            call["lam_x0"] = np.zeros(self.xb.size)
        if "lam_g0" in call:
            if self._warm_solver is None:
                self._warm_solver = ipopt_solver("cre_joint_warm", self._problem, self._warm_opts)
            solver = self._warm_solver
        t0 = time.perf_counter()
        sol = (solver or self.solver)(**call)
        if solver is not None and not bool(solver.stats().get("success", False)):
            call.pop("lam_g0")
            call.pop("lam_x0")
            solver = None
            sol = self.solver(**call)
        solver = solver or self.solver
        stats = ipopt_stats(solver, sol["f"], jscale, time.perf_counter() - t0, self.build_seconds)
        check_status(stats.status, self.ipopt_options)
        xs = np.asarray(sol["x"]).ravel()
        U, V, pa = (self.xb.unpack(xs, k) for k in ("U", "V", "p"))
        if not np.all(np.isfinite(xs)):
            raise SolverError("joint CRE NLP returned non-finite values", stats.status)
        K, M = self.matrices(pa)
        KV = K @ V
        rres = KV - (M @ U) * self.lam[None, :]
        eqr = float(np.max(np.linalg.norm(rres, axis=0) / np.maximum(np.linalg.norm(KV, axis=0), 1e-300)))
        orth = self._orth_residual(xs)
        return JointSolution(p_active=pa, U=U, V=V, stats=stats, equilibrium_residual=eqr,
                             orthogonality_residual=orth, x=xs, lam_x=np.asarray(sol["lam_x"]).ravel(),
                             lam_g=np.asarray(sol["lam_g"]).ravel())


class Formulation(Base):
    """``cre_joint`` behind the common interface of ``formulations``.

    ``reuse=True`` (default): ONE ``JointNLP`` over all candidate parameters
    (models with at most ``reuse_limit`` parameters) is built on the first
    correction and serves every later one: the parameters not free in a stage
    are fixed through their bounds (lb = ub, removed by IPOPT).
    ``reuse=False``: one NLP per active set.

    ``duals``: how the multipliers start (IPOPT warm_start_init_point,
    mu_init 1e-6).  "pairs" (default): in closed form from the start, which is
    the admissible pairs at the stage's p (``JointNLP.pair_multipliers``);
    "previous": the previous stage's solution (no start for the first stage);
    "none": IPOPT's own cold start (barrier 0.1).  With "pairs" the building
    frames' first correction took 3 IPOPT iterations instead of 10-13
    (studies/results/README.md).  ``near_solution`` (the start is
    the sparse selection's refit): the objective is scaled by the modal energy
    sum_i (||u_i||_K^2 + ||v_i||_K^2) / 2 at the start instead of the stage's
    E^2 -- scaled by E^2, started at an (already optimal) exact-data refit,
    IPOPT needed Hessian regularization 1e-2 at every iteration and stalled at
    a dual infeasibility of 1e-8.

    Reuse: one build instead of one per stage (the truss's figures are in
    studies/results/README.md).
    """

    #: the ways the multipliers of a correction start
    DUALS = ("pairs", "previous", "none")

    name = NAME

    def __init__(self, orthogonality=True, symbolic="MX", reuse=True, reuse_limit=400, duals="pairs"):
        if duals not in self.DUALS:
            raise ValueError(f"duals must be one of {', '.join(self.DUALS)}, got {duals!r}")
        self.orthogonality = orthogonality
        self.symbolic = symbolic
        self.reuse, self.reuse_limit, self.duals = reuse, reuse_limit, duals
        self._nlps = {}
        self._last = None
        self.builds = 0

    def _nlp(self, pm, test, params, p_base, sensor_idx, weighting, ipopt_options, G=None):
        """The ``JointNLP`` over ``params`` (built on first use, the last one kept): the
        Guyan norm through its auxiliary fields, a diagonal norm (the std weighting's, or
        ``G`` when diagonal) as a diagonal, any other ``G`` as a dense block."""
        if weighting == "guyan":
            measurement = "guyan"
        elif G is None or is_diagonal(G):
            measurement = "diagonal"
        else:
            measurement = "matrix"
        key = (id(pm), tuple(params), p_base.tobytes(), measurement, repr(ipopt_options), id(test))
        nlp = self._nlps.get(key)
        if nlp is None:
            nlp = JointNLP(pm, test, params, p_base, sensor_idx, ipopt_options=ipopt_options,
                           orthogonality=self.orthogonality, measurement=measurement, symbolic=self.symbolic,
                           warm_start=self.duals != "none")
            self._nlps = {key: nlp}  # keep the last one only (its pattern fits this model)
            self._last = None
            self.builds += 1
        return nlp

    def prepare(self, pm, test, weighting, ipopt_options=None):
        """Build ahead the NLP the corrections of ``pm`` will use (when one NLP over every
        parameter serves every stage, ``reuse``), with its solver: ``update`` does it while
        the noise-floor draws run in other processes.  ``weighting``: the localization's
        ("guyan" or a matrix norm)."""
        if not (self.reuse and pm.n_params <= self.reuse_limit):
            return
        nlp = self._nlp(pm, test, list(range(pm.n_params)), np.zeros(pm.n_params),
                        pm.sensor_index(test.sensors, test.source), weighting, ipopt_options)
        nlp.make_solver(warm=self.duals == "pairs")

    def correct(self, pm, test, active, p, r, bounds, *, L=None, ipopt_options=None, near_solution=False,
                scale=None):
        from cre_nlp.localize.error_map import localize

        active = list(active)
        p = np.asarray(p, float)
        L = stage_localization(pm, test, p, r, L)
        b = np.asarray(bounds, float).reshape(len(active), 2)
        if self.reuse and pm.n_params <= self.reuse_limit:
            params = list(range(pm.n_params))
            p_base = np.zeros(pm.n_params)
        else:
            params = active
            p_base = with_values(p, active, 0.0)
        nlp = self._nlp(pm, test, params, p_base, L.sensor_idx, L.weighting, ipopt_options, G=L.G)
        # warm start fields that match p (the caller may have moved newcomers off L.p)
        L0 = L if np.array_equal(L.p, p) else localize(pm, test, r=r, p=p, sensor_idx=L.sensor_idx, G=L.G)
        pos = {j: k for k, j in enumerate(params)}
        lb = p[params].copy()
        ub = p[params].copy()
        for k, j in enumerate(active):
            lb[pos[j]], ub[pos[j]] = b[k, 0] - 1.0, b[k, 1] - 1.0
        warm = self._last if self.duals == "previous" else None
        jscale = modal_energy(pm.K(L0.p), L0.U, L0.V) if near_solution else (scale or L.objective)
        sol = nlp.solve(p[params], L0.U, L0.V, L.um, L.G, r, lb=lb, ub=ub, jscale=jscale, Kc=pm.K(L.p),
                        warm=warm, pairs_start=self.duals == "pairs")
        self._last = sol
        pa = sol.p_active[[pos[j] for j in active]]
        return Correction(p_active=pa, stats=sol.stats, objective=sol.stats.objective,
                          equilibrium_residual=sol.equilibrium_residual,
                          orthogonality_residual=sol.orthogonality_residual,
                          info={"U": sol.U, "V": sol.V, "builds": self.builds, "nlp_parameters": len(params)})


def modal_energy(K, U, V):
    """sum_i (||u_i||_K^2 + ||v_i||_K^2) / 2, the denominator of eps^q."""
    return float(0.5 * (np.einsum("ij,ij->", U, K @ U) + np.einsum("ij,ij->", V, K @ V)))
