"""How far the data are from a model, in their stated std, and how well they fix its parameters.

* ``mode_consistency``: per mode, the frequency residual in stated std
  (``freq_z``) and the shape residual's chi-square (``shape_chi2``, the
  model's shape scaled to the measured one by weighted least squares, so
  ``dof`` = sensors - 1), with the mode's p-value; ``noise_scale`` is the
  factor on the stated std that makes the residuals of the best model
  consistent: sqrt(sum of the chi-squares / their degrees of freedom less the
  fitted parameters).
* ``crb``: the Cramer-Rao bound of the accepted parameters -- the inverse of
  the Fisher information of the modal data (frequencies and shapes at the
  sensors, independent Gaussian errors of the stated std, each shape's scale
  unknown) at the estimate: the std no unbiased estimator can beat.
* the std of an estimate: under diagnose's noise test (rule "level") the
  values are the maximum-likelihood refinement of the CRE's
  (``decide.likelihood.refine``), whose Laplace std -- the inverse Gauss-Newton
  Hessian of the likelihood at the estimate -- is the bound at it; otherwise
* ``cre_std``: the std of the CRE estimate itself under the stated noise,
  linearized at the solution (the Laplace / sandwich form of the eliminated
  CRE, ``localize.eliminated``): dp/dd = -H^-1 B with H the Hessian of E^2
  in the parameters and B its mixed derivative in the data, so
  cov = H^-1 B Sigma B^T H^-1.  Its ratio to ``crb`` says how much of the
  data's information the CRE estimate uses.

All stds are in the parameters' own units (factor, kg, N/m, N m/rad).
"""
from __future__ import annotations

import math
import warnings

import numpy as np
from scipy import special

from cre_nlp.data.testdata import TestData, own_modes
from cre_nlp.decide.likelihood import FLOOR
from cre_nlp.localize.eliminated import EliminatedCRE

#: relative finite-difference step on the parameters (their p, 1 + p the factor)
STEP = 1e-4
#: finite-difference step on a datum, in its stated std
DATA_STEP = 1e-3


def stds(test, assumed=None):
    """(frequency std, shape std) of ``test`` in its units: stated, else ``assumed`` relative
    (frequency, shape) std times |value|, else None."""
    if test.freq_std is not None or test.shape_std is not None:
        fs = test.freq_std if test.freq_std is not None else np.full(test.n_modes, np.nan)
        ss = test.shape_std if test.shape_std is not None else np.full(test.shapes.shape, np.nan)
        return np.asarray(fs, float), np.asarray(ss, float)
    if assumed is None or not any(assumed):
        return None
    return assumed[0] * np.abs(test.freq), assumed[1] * np.abs(test.shapes)


def _positive(sd, values):
    """The std ``sd`` of ``values`` (per mode in the last axis) with missing ones replaced by
    the best stated one of their mode and every one at least FLOOR x the mode's largest |value|."""
    sd = np.array(sd, float, ndmin=1)
    values = np.abs(np.array(values, float, ndmin=1))
    ok = np.isfinite(sd) & (sd > 0)
    if not ok.any():
        return None
    sd = np.where(ok, sd, np.nanmin(np.where(ok, sd, np.inf), axis=0))
    top = values.max(axis=0) if values.ndim > 1 else values
    return np.maximum(sd, FLOOR * top)


def mode_consistency(pm, test, p, sd, n_params=0, level=0.01):
    """Per-mode residuals of ``pm`` at ``p`` in the std ``sd`` = (frequency, shape):
    (list of {mode, freq_z, shape_chi2, dof, shape_ratio, p_value, beyond}, noise_scale).

    ``shape_ratio`` = sqrt(shape_chi2 / dof): the shape residual in stated std;
    ``p_value``: of freq_z^2 + shape_chi2 against chi-square(dof + 1);
    ``beyond``: the mode fails its stated std at ``level`` (Bonferroni over the modes).
    """
    f, phi = own_modes(pm, test, p)
    fs, ss = _positive(sd[0], test.freq), _positive(sd[1], test.shapes)
    rows, total, dof_total = [], 0.0, 0
    for i in range(test.n_modes):
        z = float((f[i] - test.freq[i]) / fs[i]) if fs is not None else float("nan")
        chi2, dof = float("nan"), 0
        if ss is not None:
            w = 1.0 / ss[:, i] ** 2
            m = phi[:, i]
            a = float(np.sum(w * m * test.shapes[:, i]) / np.sum(w * m * m))
            chi2 = float(np.sum(w * (test.shapes[:, i] - a * m) ** 2))
            dof = len(m) - 1
        stat = (z * z if np.isfinite(z) else 0.0) + (chi2 if np.isfinite(chi2) else 0.0)
        k = (1 if np.isfinite(z) else 0) + dof
        pv = float(special.chdtrc(k, stat)) if k else float("nan")
        rows.append({"mode": i + 1, "freq_z": z, "shape_chi2": chi2, "dof": dof,
                     "shape_ratio": float(np.sqrt(chi2 / dof)) if dof else float("nan"),
                     "p_value": pv, "beyond": bool(k and pv < level / test.n_modes)})
        total += stat
        dof_total += k
    dof_left = dof_total - n_params
    scale = float(np.sqrt(total / dof_left)) if dof_left > 0 else float("nan")
    return rows, scale


def beyond_text(rows):
    """The modes of ``mode_consistency``'s ``rows`` beyond their stated std, in words
    ("mode 1: frequency residual +10.2 std, shape residual 3.4x its stated std")."""
    out = []
    for row in rows:
        if not row["beyond"]:
            continue
        parts = []
        if math.isfinite(row["freq_z"]) and abs(row["freq_z"]) > 3:
            parts.append(f"frequency residual {row['freq_z']:+.1f} std")
        if math.isfinite(row["shape_ratio"]):
            parts.append(f"shape residual {row['shape_ratio']:.1f}x its stated std")
        out.append(f"mode {row['mode']}: " + ", ".join(parts))
    return "; ".join(out)


def with_scaled_std(test, sd, scale):
    """``test`` with the std ``sd`` = (frequency, shape) times ``scale``, stated (its record
    parts, if any, kept: the noise draws scale them to the std, ``SegmentNoise``)."""
    return TestData(test.sensors, test.freq, test.shapes, freq_std=scale * np.asarray(sd[0], float),
                    shape_std=scale * np.asarray(sd[1], float), source=test.source, segments=test.segments)


# ------------------------------------------------------------------ Fisher
def _jacobian(pm_w, test, p_full, to_w, js, sd):
    """The whitened residual Jacobian of the modal data in p_full[js] (each shape's scale profiled out)."""
    fs, ss = _positive(sd[0], test.freq), _positive(sd[1], test.shapes)
    _, s0 = own_modes(pm_w, test, to_w(p_full))
    cols = []
    for j in js:
        h = STEP * (abs(1.0 + p_full[j]) or 1.0)  # relative: a spring's factor on its rigid nominal is tiny
        out = []
        for sign in (1.0, -1.0):
            q = np.array(p_full, float)
            q[j] += sign * h
            f, s = own_modes(pm_w, test, to_w(q))
            s = s * np.sign(np.sum(s * s0, axis=0))[None, :]  # the same sign as at the estimate
            out.append((f, s))
        df = (out[0][0] - out[1][0]) / (2 * h)
        ds = (out[0][1] - out[1][1]) / (2 * h)
        col = [df / fs]
        for i in range(test.n_modes):
            w = 1.0 / ss[:, i]
            a = float(np.sum(w * w * s0[:, i] * test.shapes[:, i]) / np.sum(w * w * s0[:, i] ** 2))
            v, d = w * s0[:, i], a * w * ds[:, i]
            col.append(d - v * (v @ d) / (v @ v))
        cols.append(np.concatenate(col))
    return np.array(cols).T


def crb(pm_w, test, p_full, to_w, js, sd, units):
    """Cramer-Rao bound (std) of the parameters ``js`` in their units (``units``: d value / d p)."""
    if not len(js) or sd is None or _positive(sd[0], test.freq) is None or _positive(sd[1], test.shapes) is None:
        return {}
    J = _jacobian(pm_w, test, p_full, to_w, js, sd)
    try:
        cov = np.linalg.inv(J.T @ J)
    except np.linalg.LinAlgError:
        return {j: float("inf") for j in js}
    return {j: float(np.sqrt(max(cov[k, k], 0.0)) * abs(units[j])) for k, j in enumerate(js)}


# ------------------------------------------------------------------ the CRE estimate's std
def cre_std(pm_w, test, p_w, act_w, js, sd, r, idx, G, units):
    """Linearized std of the CRE estimate of ``js`` (working-model indices ``act_w``) under the
    std ``sd``, at the working model's ``p_w``, at the stage's r and measurement norm G."""
    fs, ss = (None, None) if sd is None else (_positive(sd[0], test.freq), _positive(sd[1], test.shapes))
    if not len(js) or fs is None or ss is None:
        return {}
    act_w = np.asarray(act_w, dtype=np.int64)
    _, _, H = EliminatedCRE(pm_w, test, r, idx, G).evaluate(p_w, act_w, hessian=True)

    def grad(freq, shapes):
        t = TestData(test.sensors, freq, shapes, source=test.source)
        return EliminatedCRE(pm_w, t, r, idx, G).evaluate(p_w, act_w, hessian=False)[1]

    cols, var = [], []
    for i in range(test.n_modes):
        h = DATA_STEP * fs[i]
        fp, fm = test.freq.copy(), test.freq.copy()
        fp[i] += h
        fm[i] -= h
        cols.append((grad(fp, test.shapes) - grad(fm, test.shapes)) / (2 * h))
        var.append(fs[i] ** 2)
    for (k, i), s in np.ndenumerate(ss):
        h = DATA_STEP * s
        sp_, sm = test.shapes.copy(), test.shapes.copy()
        sp_[k, i] += h
        sm[k, i] -= h
        cols.append((grad(test.freq, sp_) - grad(test.freq, sm)) / (2 * h))
        var.append(s ** 2)
    B = np.array(cols).T
    try:
        D = np.linalg.solve(H, B)
    except np.linalg.LinAlgError:
        return {j: float("inf") for j in js}
    cov = (D * np.asarray(var)[None, :]) @ D.T
    return {j: float(np.sqrt(max(cov[k, k], 0.0)) * abs(units[j])) for k, j in enumerate(js)}


def refined(res):
    """Whether the update's values are the maximum-likelihood refinement of the CRE's (a noise
    test of the data's own statistics, with a stated or assumed noise: ``decide.likelihood.refine``)."""
    return res.noise_floor is not None and res.noise_floor.test.tests_data


def result_uncertainties(res, keep, sd):
    """{parameter: (CRE estimate's std, Cramer-Rao bound)} of the parameters ``keep`` of an
    update's result ``res`` (``strategy.UpdateResult``) under the std ``sd`` (``stds``), in
    their units."""
    if not keep or sd is None:
        return {}
    w = res.working(keep)
    pars = res.model.parameters
    units, units_w = {}, {}
    act_w = w.indices(keep)
    q = w.p(res.p)
    for j, jw in zip(keep, act_w):
        h = 1e-6 * (abs(1.0 + res.p[j]) or 1.0)
        units[j] = (pars[j].value(res.p[j] + h) - pars[j].value(res.p[j] - h)) / (2 * h)
        qp, qm = q.copy(), q.copy()
        qp[jw] += h
        qm[jw] -= h
        units_w[j] = (pars[j].value(w.full(qp, res.p)[j]) - pars[j].value(w.full(qm, res.p)[j])) / (2 * h)
    L = res.final
    try:
        bound = crb(w.model, res.test, res.p, w.p, list(keep), sd, units)
        if refined(res):  # a maximum-likelihood estimate: its Laplace std is the bound at it
            own = bound
        else:
            own = cre_std(w.model, res.test, q, act_w, list(keep), sd, L.r, L.sensor_idx, L.G, units_w)
    except (np.linalg.LinAlgError, ValueError) as e:
        warnings.warn(f"the parameters' std could not be computed: {e}", RuntimeWarning, stacklevel=2)
        return {}
    return {j: (own.get(j, float("nan")), bound.get(j, float("nan"))) for j in keep}
