"""The paper's own correction route: (u, v) eliminated, p by a gradient method.

Ladeveze, Nedjar & Reynier (1994), "Correction Process": for given p the
admissible pair of every mode is the minimizer of eq. 12 under eq. 13, in
closed form (eq. 15; here the equivalent sparse KKT system of
``cre_nlp.localize.error_map.solve_pairs``), which leaves the reduced objective

    J(p) = sum_i E_i^2(p) = sum_i ||w_i||^2_{K(p)} + c ||Pi u_i - Pi u_meas,i||^2_{K_r},   w_i = u_i - v_i,

with the stage's K_r and c = r/(1-r) fixed.  Its gradient is exact and
costs nothing beyond the pairs (adjoint / envelope theorem: the multiplier of
K v_i = lam_i M u_i is w_i itself):

    dJ/dp_j = sum_i w_i^T dK_j w_i + 2 w_i^T (dK_j v_i - lam_i dM_j u_i).

The paper minimizes J by conjugate gradients; here L-BFGS-B (a quasi-Newton
gradient method that honours the factor bounds), from scipy.
"""
from __future__ import annotations

import time

import numpy as np
from scipy.optimize import minimize

from cre_nlp.localize.kkt import CRESystem

from . import Base, Correction, Stats, stage_localization, with_values

NAME = "cre_eliminated"


#: a projected gradient this small (objective scaled to the stage's CRE) is a minimum where
#: L-BFGS-B's line search fails on rounding (on the cantilever with noise: 5e-12)
ROUNDING_SLOPE = 1e-9


class Formulation(Base):
    name = NAME

    def __init__(self, max_iter=200, gtol=1e-12, ftol=1e-16, method="L-BFGS-B"):
        self.max_iter, self.gtol, self.ftol, self.method = max_iter, gtol, ftol, method

    def objective_and_gradient(self, pm, test, active, p, r, G, um, idx):
        """Callable x -> (J, dJ/dx) on the active parameters (others fixed at p)."""
        c = r / (1 - r)
        lam = test.lam
        dK = [pm.triplets("K").matrix(pm.n_dofs, select=[j]) for j in active]
        dM = [pm.triplets("M").matrix(pm.n_dofs, select=[j]) for j in active]
        self.evaluations = 0

        def f(x):
            self.evaluations += 1
            pf = with_values(p, active, x)
            K, M = pm.K(pf), pm.M(pf)
            U, W = CRESystem(K, M, lam, idx, G, c, lu_K=pm.factor_K(pf)).pairs(um)
            V = U - W
            res = U[idx, :] - um
            J = float(np.einsum("ij,ij->", W, K @ W) + c * np.einsum("ij,ik,kj->", res, G, res))
            g = np.empty(len(active))
            for k, (dk, dm) in enumerate(zip(dK, dM)):
                val = np.einsum("ij,ij->", W, dk @ (W + 2 * V))
                if dm.nnz:
                    val -= 2 * np.einsum("ij,ij->j", W, dm @ U) @ lam
                g[k] = val
            return J, g

        return f

    def correct(self, pm, test, active, p, r, bounds, *, L=None, ipopt_options=None, near_solution=False,
                scale=None):
        t0 = time.perf_counter()
        active = list(active)
        p = np.asarray(p, float)
        L = stage_localization(pm, test, p, r, L)
        f = self.objective_and_gradient(pm, test, active, p, r, L.G, L.um, L.sensor_idx)
        scale = max(scale or L.objective, 1e-300)

        def fs(x):
            J, g = f(x)
            return J / scale, g / scale

        b = np.asarray(bounds, float).reshape(len(active), 2) - 1.0
        res = minimize(fs, p[active], jac=True, method=self.method, bounds=list(map(tuple, b)),
                       options={"maxiter": self.max_iter, "gtol": self.gtol, "ftol": self.ftol, "maxls": 40})
        # L-BFGS-B stops on a relative reduction test; its line search fails ("ABNORMAL") where
        # rounding hides any decrease: a success too when the objective is at round-off or the
        # projected gradient (of the objective scaled to the stage's CRE) is below ROUNDING_SLOPE
        x, jac = np.asarray(res.x, float), np.asarray(res.jac, float)
        pg = np.where(((x <= b[:, 0]) & (jac > 0)) | ((x >= b[:, 1]) & (jac < 0)), 0.0, jac)
        ok = bool(res.success) or bool(np.all(np.isfinite(x)) and (res.fun < 1e-10 or np.abs(pg).max() <= ROUNDING_SLOPE))
        J = float(res.fun) * scale
        secs = time.perf_counter() - t0
        stats = Stats(status=str(res.message), success=ok, iterations=int(res.nit), seconds=secs, objective=J)
        return Correction(p_active=np.asarray(res.x, float), stats=stats, objective=J,
                          equilibrium_residual=0.0,  # exact by construction (closed-form pairs)
                          info={"evaluations": int(res.nfev), "gradient_norm": float(np.linalg.norm(res.jac))})
