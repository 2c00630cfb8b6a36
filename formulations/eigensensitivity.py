"""Classical inverse eigensensitivity (Friswell & Mottershead, "Finite Element
Model Updating in Structural Dynamics", 1995, ch. 7-8), for comparison with CRE.

Residuals, measured minus model, for every test mode i paired with FE mode k(i)
on frequency and shape (``testdata.pair_test``, re-paired at every iteration):

    frequencies   (lam_i - Lam_k) / lam_i
    shapes        s_i psi_i/|psi_i| - phi_k/|phi_k|   at the sensors (s_i = +-1 aligns the signs)

weighted by the inverse variances when the test states its std (relative
eigenvalue std 2 sigma_f/f; shape std over |psi_i|), else by 1 and
``shape_weight``.  Sensitivities: dLam_k/dp_j = phi_k^T (dK_j - Lam_k dM_j) phi_k
(M-normalised phi_k) and dphi_k/dp_j by Nelson's method (exact, one sparse
factorization of K - Lam_k M per mode and iteration).  Gauss-Newton steps
with Tikhonov regularization towards the stage's start p_0,

    (S^T W S + alpha I) dp = -S^T W res - alpha (p - p_0),   alpha = tikhonov * tr(S^T W S) / n_p,

(S = d res / dp),

projected on the factor bounds, halved while the regularized objective grows.
"""
from __future__ import annotations

import time

import numpy as np

from cre_nlp.data.testdata import covering_modes, pair_test
from cre_nlp.model.sensitivity import nelson

from . import Base, Correction, Stats, with_values

NAME = "eigensensitivity"


class Formulation(Base):
    name = NAME

    def __init__(self, shape_weight=1.0, tikhonov=1e-8, max_iter=50, tol=1e-9, extra_modes=4):
        self.shape_weight, self.tikhonov = shape_weight, tikhonov
        self.max_iter, self.tol, self.extra_modes = max_iter, tol, extra_modes

    # ------------------------------------------------------------------ pieces
    def _weights(self, test):
        q = test.n_modes
        psi = test.shapes
        nrm = np.linalg.norm(psi, axis=0)
        if test.freq_std is not None and np.all(test.freq_std > 0):
            wf = 1.0 / (2 * test.freq_std / test.freq) ** 2
        else:
            wf = np.ones(q)
        if test.shape_std is not None:
            sd = np.maximum(test.shape_std / nrm[None, :], 1e-12)
            pos = sd[test.shape_std > 0]
            sd = np.where(test.shape_std > 0, sd, pos.min() if pos.size else 1.0)
            ws = 1.0 / sd**2
            if test.freq_std is None:
                ws = ws / ws.mean()
        else:
            ws = np.ones_like(psi)
        return wf, self.shape_weight * ws

    def residuals(self, pm, test, pf, idx, n_fe, want_jacobian=True, active=()):
        """(res, S or None, pairing) at full parameters pf."""
        modes = pm.modes(n_fe, p=pf)
        pr = pair_test(test, modes, idx)
        lam_m = test.lam
        Lam = modes.lam[pr.fe]
        Phi = modes.phi[:, pr.fe]
        psi = test.shapes / np.linalg.norm(test.shapes, axis=0)[None, :]
        ph = Phi[idx, :]
        nph = np.linalg.norm(ph, axis=0)
        sign = np.sign(np.einsum("ij,ij->j", psi, ph))
        sign[sign == 0] = 1.0
        res_f = (lam_m - Lam) / lam_m
        res_s = psi * sign[None, :] - ph / nph[None, :]
        res = np.concatenate([res_f, res_s.T.reshape(-1)])
        if not want_jacobian:
            return res, None, pr
        q, na, m = test.n_modes, len(active), len(idx)
        K, M = pm.K(pf), pm.M(pf)
        dK = [pm.triplets("K").matrix(pm.n_dofs, select=[j]) for j in active]
        dM = [pm.triplets("M").matrix(pm.n_dofs, select=[j]) for j in active]
        S = np.zeros((q + q * m, na))
        for i in range(q):
            phi, lam = Phi[:, i], Lam[i]
            dlam = np.array([phi @ (dk @ phi) - lam * (phi @ (dm @ phi)) for dk, dm in zip(dK, dM)])
            S[i, :] = -dlam / lam_m[i]  # model enters with a minus sign in the residual
            dphi = nelson(K, M, lam, phi, dK, dM, dlam)
            # derivative of phi_s / |phi_s|
            n_s = ph[:, i] / nph[i]
            d = dphi[idx, :] / nph[i]
            d = d - np.outer(n_s, n_s @ d)
            S[q + i * m: q + (i + 1) * m, :] = -d
        return res, S, pr

    # ------------------------------------------------------------------ solve
    def correct(self, pm, test, active, p, r=None, bounds=None, *, L=None, ipopt_options=None,
                near_solution=False, scale=None):
        t0 = time.perf_counter()
        active = list(active)
        p = np.asarray(p, float)
        idx = L.sensor_idx if L is not None else pm.sensor_index(test.sensors, test.source)
        n_fe = len(covering_modes(pm, test, p=p, n=test.n_modes + self.extra_modes).lam)
        b = (np.tile([0.05, 10.0], (len(active), 1)) if bounds is None
             else np.asarray(bounds, float).reshape(len(active), 2)) - 1.0
        wf, ws = self._weights(test)
        w = np.concatenate([wf, ws.T.reshape(-1)])
        x0 = p[active].copy()
        x = x0.copy()
        status, it, alpha = "max_iter reached", 0, 0.0

        def objective(res, x):
            return 0.5 * float(res @ (w * res)) + 0.5 * alpha * float((x - x0) @ (x - x0))

        res, S, pr = self.residuals(pm, test, with_values(p, active, x), idx, n_fe, active=active)
        repairs = 0
        for it in range(1, self.max_iter + 1):
            H = S.T @ (w[:, None] * S)
            alpha = self.tikhonov * max(np.trace(H), 1e-300) / len(active)
            f_old = objective(res, x)
            step = -np.linalg.solve(H + alpha * np.eye(len(active)), S.T @ (w * res) + alpha * (x - x0))
            t = 1.0
            while True:
                x_new = np.clip(x + t * step, b[:, 0], b[:, 1])
                res_new, _, pr_new = self.residuals(pm, test, with_values(p, active, x_new), idx, n_fe,
                                                    want_jacobian=False)
                if objective(res_new, x_new) <= f_old or t < 1e-4:
                    break
                t *= 0.5
            repairs += int(np.any(pr_new.fe != pr.fe))
            dx = np.max(np.abs(x_new - x))
            x = x_new
            res, S, pr = self.residuals(pm, test, with_values(p, active, x), idx, n_fe, active=active)
            if dx < self.tol * max(1.0, np.max(np.abs(1 + x))):
                status = "converged (step below tol)"
                break
            if t < 1e-4:
                status = "line search failed"
                break
        J = objective(res, x)
        stats = Stats(status=status, success=status.startswith("converged"), iterations=it,
                      seconds=time.perf_counter() - t0, objective=J)
        freq_err = np.abs(res[: test.n_modes])
        return Correction(p_active=x, stats=stats, objective=J,
                          info={"repairings": repairs, "pairing": pr.fe.tolist(),
                                "max_rel_lambda_error": float(freq_err.max()), "alpha": alpha})
