"""Diagnose: what the simulation gets wrong, its cause, the model extended, the gain.

``diagnose(model, test)`` answers four questions, in words backed by numbers:

1. *What does the simulation get wrong?*  Frequency errors, MAC and the global
   CRE error eps^q of the user's model, against the eps^q the data's noise
   alone produces on that model (the noise floor: Monte Carlo draws of the
   stated std, or of an assumed std, on the model's own modes).
2. *What is the cause?*  Hypotheses -- element parameters (I, A), a point
   mass at a node, a support spring replacing a rigid support, a flexible
   joint -- are all candidates of one staged CRE update (localize, screen,
   joint CasADi/IPOPT NLP, relocalize; ``cre_nlp.pipeline.update``).  Each is scored
   by the share of the CRE it removes if freed alone; a hypothesis is
   *accepted* only if it beats the noise-floor test: it must remove more than
   the best single candidate removes from noise alone (and at least
   ``min_gain``).  One parameter is added per test, so the penalty is per
   added parameter.  Uncertainties come from noise resampling: the accepted
   set is refitted by the joint NLP on draws of the (stated or assumed) noise
   around the measured data.
3. *Extend the model.*  Accepted point masses, support springs and hinge
   springs are written into the model (``updated_frame``; ``save_model``).
4. *Measure the gain.*  eps^q, frequency errors and MAC before/after on the
   written-out model, and on held-out modes: the accepted set refitted
   without a mode predicts it.

A hypothesis is a finding only if its refit lowers the error it was chosen
to lower: every stage of the update is judged after its correction (eps^q
lowered, the stage's CRE lowered beyond the noise, frequency errors and MAC
not clearly worse; ``cre_nlp.pipeline.update``), and the accepted set as a whole
must improve the written-out model's fit (``_no_gain``), or none is accepted.

The verdict is ``"adequate"`` (within the noise, nothing accepted),
``"parameter error"`` (only element parameters accepted), ``"model-form
error"`` (an extension accepted, or an error above the noise no candidate
explains) or ``"no match"`` (the test does not belong to the model:
``testdata.mismatch``; nothing is fitted).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace

import numpy as np
from scipy import special

from cre_nlp.errors import InputError
from cre_nlp.hypotheses.frame import apply, extend
from cre_nlp.hypotheses.kinds import KINDS, kind
from cre_nlp.localize.error_map import localize
from cre_nlp.decide.noise import LEVEL, draws_for, resampled
from cre_nlp.decide.posterior import require_emcee
from cre_nlp.decide.posterior import sample as sample_posterior
from cre_nlp.pipeline.update import EPS_SLACK, Fit, Staged, update
from cre_nlp.data.testdata import TestData, mac, paired_model_modes
from cre_nlp.decide.uncertainty import beyond_text, mode_consistency, result_uncertainties, stds, with_scaled_std

#: relative (frequency, shape) std assumed when the test states none: 0.5 % and 3 %
DEFAULT_NOISE = (0.005, 0.03)
#: ``noise_scale="auto"``: diagnoses with the std rescaled at most this many times (the scale is
#: estimated at the corrected model; parameters taken up by a too optimistic std lower it, so
#: it is estimated again on the model corrected with the wider std)
AUTO_ROUNDS = 3
#: options of the formulation that refits (resampling, held-out modes), by name
REFIT_OPTIONS = {"cre_joint": {"reuse": False}}


@dataclass(frozen=True)
class Hypothesis:
    kind: str  # the name of a cre_nlp.hypotheses.kinds kind
    key: tuple
    value: float  # factor (element), kg, N/m or N m/rad
    unit: str
    std: float  # from noise resampling (nan if not estimated)
    error_removed: float  # share of the CRE removed when freed (at the stage it was tested)
    accepted: bool
    text: str
    location: dict  # element/type or node/dof (describe())
    test_statistic: float = float("nan")  # its likelihood ratio (decide.likelihood, rule "level")
    p_value: float = float("nan")  # against the best candidates' on noise alone (rule "level")
    std_fisher: float = float("nan")  # Laplace std of the estimate (uncertainty.result_uncertainties)
    crb: float = float("nan")  # Cramer-Rao bound of the modal data (uncertainty.crb)
    #: the candidates the data cannot tell from it (``select.greedy.choose``): dicts with their
    #: location, kind, value, unit, the chi2 of their fit above this one's and a sentence
    alternatives: tuple = ()

    @property
    def kind_type(self):
        return kind(self.kind)

    def to_dict(self):
        d = {**self.location, "kind": self.kind, "value": _num(self.value), "unit": self.unit,
             "std": _num(self.std), "std_fisher": _num(self.std_fisher), "crb": _num(self.crb),
             "error_removed": _num(self.error_removed), "test_statistic": _num(self.test_statistic),
             "p_value": _num(self.p_value), "accepted": self.accepted, "text": self.text,
             "alternatives": [dict(a) for a in self.alternatives]}
        return d


@dataclass(frozen=True)
class Diagnosis:
    model: object  # the user's Frame2D (or ParametricModel)
    test: TestData
    result: object  # UpdateResult of the staged update on the extended model
    noise: tuple  # (frequency, shape) relative std used for the floor
    noise_source: str  # "stated" | "assumed" | "none"
    noise_floor: object  # NoiseFloor or None
    verdict: str
    verdict_text: str
    hypotheses: tuple
    gain: dict
    updated_model: object  # Frame2D with the accepted corrections and extensions, or None
    seconds: float
    level: float | None = None  # the noise test's level (rule "level"), else None
    p_model: float = float("nan")  # p-value of the model's chi2 in stated std against noise alone
    mode_consistency: tuple = ()  # per mode, at the corrected model (uncertainty.mode_consistency)
    noise_scale: float = float("nan")  # estimated from the corrected model's residuals
    noise_scale_used: float = 1.0  # the factor applied to the stated (or assumed) std
    posterior: object = None  # posterior.Posterior of the accepted parameters (diagnose(posterior=N)), or None

    @property
    def accepted(self):
        return [h for h in self.hypotheses if h.accepted]

    def findings(self):
        return [h.to_dict() for h in self.accepted]

    def to_dict(self):
        d = self.result.to_dict()
        d.update({
            "noise_floor": None if self.noise_floor is None else float(self.noise_floor.eps),
            "noise_floor_max": None if self.noise_floor is None else float(self.noise_floor.eps_threshold),
            "noise": {"frequency": self.noise[0], "shape": self.noise[1], "source": self.noise_source,
                      "draws": noise_draws_text(self.test)},
            "verdict": self.verdict,
            "verdict_text": self.verdict_text,
            "hypotheses": [h.to_dict() for h in self.hypotheses],
            "gain": self.gain,
            "findings": self.findings(),
            "level": self.level,
            "model_p_value": _num(self.p_model),
            "mode_consistency": [{k: (_num(v) if isinstance(v, float) else v) for k, v in row.items()}
                                 for row in self.mode_consistency],
            "noise_scale": _num(self.noise_scale),
            "noise_scale_used": _num(self.noise_scale_used),
            "posterior": None if self.posterior is None else self.posterior.to_dict(),
            "seconds": self.seconds,
        })
        return d

    def summary(self):
        return summary_text(self)


def _num(x):
    try:
        x = float(x)
    except (TypeError, ValueError):
        return None
    return x if math.isfinite(x) else None


def _pct(a, b):
    return 100.0 * (np.asarray(a, float) - np.asarray(b, float)) / np.asarray(b, float)


# --------------------------------------------------------------------------
# the pieces
# --------------------------------------------------------------------------
def compare(pm, test, n_fe=None, p=None):
    """Frequencies (paired), errors in %, paired MAC of a parametric model (at ``p``) against the test."""
    modes, idx, pr = paired_model_modes(pm, test, p, n_fe)
    f = modes.freq[pr.fe]
    m = np.diag(mac(test.shapes, modes.phi[np.ix_(idx, pr.fe)]))
    return f, _pct(f, test.freq), m, pr


def _refit(res, test, p_start, free, r, form=None):
    """The update's formulation over the parameters ``free`` on ``test``, from ``p_start``
    (the working model of the result, ``UpdateResult.working``); returns p or None."""
    from formulations import get

    # one NLP per refit over the refitted parameters only: the stage loop's reused NLP over
    # every parameter would be built for a single solve (each draw is a new test)
    form = form or get(res.formulation, **REFIT_OPTIONS.get(res.formulation, {}))
    w = res.working(free)
    act = w.indices(free)
    q0 = w.p(p_start)
    idx = w.model.sensor_index(test.sensors, test.source)
    L = localize(w.model, test, r=r, p=q0, sensor_idx=idx, weighting=res.settings.weighting)
    if L.eps < 1e-6:  # already at round-off: nothing to refit
        return np.array(p_start, float)
    bounds = w.bounds(res.settings.bounds)[act]
    sol = form.correct(w.model, test, act, q0, r, bounds, L=L)
    if not sol.stats.success:
        return None
    q = q0.copy()
    q[act] = sol.within(bounds)
    return w.full(q, p_start)


def resample_std(res, noise, draws=8, seed=1):
    """Std of every changed parameter's value over refits on noise draws around the data."""
    free = res.changed()
    if not free or draws < 2 or not any(noise):
        return {j: (0.0 if not any(noise) else float("nan")) for j in free}
    rng = np.random.default_rng(seed)
    r = res.stages[-1].r if res.stages else res.settings.r_at(0)
    vals = {j: [] for j in free}
    for _ in range(draws):
        p = _refit(res, resampled(res.test, noise, rng), res.p.copy(), free, r)
        if p is None:
            continue
        for j in free:
            vals[j].append(res.model.parameters[j].value(p[j]))
    return {j: (float(np.std(v, ddof=1)) if len(v) >= 2 else float("nan")) for j, v in vals.items()}


def _held_out(frame_or_pm, res, keep, modes, r, before):
    """Refit the accepted set without each held-out mode; predict it.  ``before``: the
    nominal frame's (frequency errors %, MAC) of every test mode (``compare``), or None."""
    test = res.test
    if before is None:
        _, e0, m0, _ = compare(frame_or_pm, test)
    else:
        e0, m0 = before
    out = []
    for k in modes:
        others = [i for i in range(test.n_modes) if i != k]
        t_fit = test.subset(others)
        if keep:
            res_k = replace(res, test=t_fit)
            p = _refit(res_k, t_fit, res.p.copy(), keep, r)
        else:
            p = None
        if p is None:
            e1, m1 = e0, m0
            refit = bool(not keep)
        else:
            if frame_or_pm.is_frame:
                _, e1, m1, _ = compare(apply(frame_or_pm, res.model, p, keep).parametric(), test)
            else:
                w = res.working(keep)
                _, e1, m1, _ = compare(w.model, test, p=w.p(p))
            refit = True
        out.append({"mode": k + 1, "frequency_error_pct": [float(e0[k]), float(e1[k])],
                    "mac": [float(m0[k]), float(m1[k])], "refit_converged": refit})
    return out


# --------------------------------------------------------------------------
# the command
# --------------------------------------------------------------------------
def noise_draws_text(test):
    """How the noise test draws the test's noise (``noise.null_draws``)."""
    if test.segments is not None:
        return f"from the scatter of its {len(test.segments[0])} record parts (correlations kept)"
    return "independent per frequency and shape component"


def _noise_used(test, noise):
    """(frequency, shape) relative std of the noise floor and the uncertainties, and where it comes from."""
    if test.freq_std is not None or test.shape_std is not None:
        fs = float(np.median(test.freq_std / test.freq)) if test.freq_std is not None else 0.0
        ss = (float(np.median(test.shape_std / np.maximum(np.abs(test.shapes), 1e-300)))
              if test.shape_std is not None else 0.0)
        return (fs, ss), "stated"
    used = tuple(DEFAULT_NOISE if noise is None else noise)
    if len(used) != 2 or any(not (math.isfinite(v) and v >= 0) for v in used):
        raise InputError(f"noise must be two relative std values >= 0 (frequency, shape), got {noise!r}")
    return used, ("assumed" if any(used) else "none")


def _checked_test(test, n_modes):
    if not isinstance(test, TestData):
        raise InputError(f"test must be TestData, got {type(test).__name__}")
    if n_modes is None:
        return test
    if not isinstance(n_modes, (int, np.integer)) or n_modes < 1:
        raise InputError(f"{test.source}: the number of modes must be a positive integer, got {n_modes!r}")
    if n_modes > test.n_modes:
        raise InputError(f"{test.source}: {n_modes} modes asked for but the test has {test.n_modes}")
    return test.subset(range(n_modes))


def _statistic(floor, s):
    """(test statistic, p-value) of the scored candidate ``s``: its likelihood ratio
    (``decide.likelihood``, rule "level", where computed) against the best candidates' on noise alone."""
    stat = float(getattr(s, "test_statistic", float("nan")))
    if floor is None or floor.rule != "level" or not math.isfinite(stat):
        return stat, float("nan")
    return stat, floor.p_lr(stat)


def _hypotheses(res, keep, std, threshold, unc=None):
    """The accepted hypotheses (what the update changed), then the stage-1 runners-up rejected.
    ``unc``: {parameter: (std_fisher, crb)} of the accepted ones."""
    unc = unc or {}
    floor = res.noise_floor
    picked_at = {}
    for st in res.stages:
        for s in st.selected:
            picked_at.setdefault(s.index, s)
    hyps = []
    for j in keep:
        par = res.model.parameters[j]
        v = par.value(res.p[j])
        if par.hyp.is_factor and abs(v - 1.0) < 0.01:
            continue
        picked = picked_at.get(j)
        removal = picked.removal if picked is not None else float("nan")
        stat, pv = _statistic(floor, picked)
        sf, cb = unc.get(j, (float("nan"), float("nan")))
        shown = sf if math.isfinite(sf) else std.get(j)
        alts = _alternatives(res.model, picked, keep)
        hyps.append(Hypothesis(kind=par.kind, key=par.key, value=v, unit=par.unit, std=std.get(j, float("nan")),
                               error_removed=float(removal), accepted=True,
                               text=par.sentence(res.p[j], shown) + _alternatives_text(alts), location=_location(par),
                               test_statistic=stat, p_value=pv, std_fisher=sf, crb=cb, alternatives=alts))
    taken = {h.key for h in hyps}
    tried = {s.index: st.rejected for st in res.stages if st.rejected for s in st.selected}
    first = res.stages[0].selected[0] if res.stages and res.stages[0].selected else None
    c_first = first.chi2 if first is not None and first.chosen == "fit" else float("nan")
    twins = {a[0] for a in (first.alternatives if first is not None else ())}
    for s in (res.stages[0].scores[:10] if res.stages else ()):
        par = res.model.parameters[s.index]
        if par.key in taken:
            continue
        stat, pv = _statistic(floor, s)
        above = s.chi2 - c_first
        if s.index in tried:
            why = f", but its refit was rejected: {tried[s.index]}"
        elif math.isfinite(pv) and pv > floor.alpha:
            why = f", its likelihood ratio {stat:.3g} has p = {pv:.2g} against noise alone, above the test's {floor.alpha:.2g}"
        elif s.removal < threshold:
            why = f", below the noise test's {100 * threshold:.1f}%"
        elif s.index in twins and first.index in keep:
            why = f", but the data cannot tell it from {res.model.parameters[first.index].text} (chi2 +{above:.2g})"
        elif math.isfinite(above) and above > 0 and first.index in keep:
            why = (f", but its maximum-likelihood fit's chi2 is {above:.3g} above that of "
                   f"{res.model.parameters[first.index].text}")
        elif keep:
            why = ", but is not needed once the accepted ones are fitted"
        else:
            why = ", but was not tried: the stage's refit was rejected"
        hyps.append(Hypothesis(kind=par.kind, key=par.key, value=float(s.value_alone), unit=par.unit,
                               std=float("nan"), error_removed=float(s.removal), accepted=False,
                               text=_rejected_text(par, s) + f"; not accepted (removes {100 * s.removal:.1f}% "
                               f"of the CRE alone{why})", location=_location(par),
                               test_statistic=stat, p_value=pv))
    return hyps


def _alternatives(pm, picked, keep):
    """The candidates the data cannot tell from the pick ``picked`` (a Selection), as dicts;
    those accepted themselves (``keep``) left out."""
    out = []
    for j, value, above in (picked.alternatives if picked is not None else ()):
        if j in keep:
            continue
        par = pm.parameters[j]
        out.append({**_location(par), "kind": par.kind, "value": _num(value), "unit": par.unit,
                    "chi2_above": _num(above), "text": _candidate_text(par, value)})
    return tuple(out)


def _alternatives_text(alts):
    if not alts:
        return ""
    return ("; the data cannot tell it from " + ", ".join(f"{a['text']} (chi2 +{a['chi2_above']:.2g})" for a in alts)
            + " (their maximum-likelihood fits are within the noise of this one's)")


def _held_out_modes(held_out, test):
    if held_out == "auto":
        return [test.n_modes - 1] if test.n_modes >= 4 else []
    if held_out is None:
        return []
    out = []
    for k in held_out:
        if not isinstance(k, (int, np.integer)) or not 1 <= k <= test.n_modes:
            raise InputError(f"held_out: mode {k!r} is not a test mode (1..{test.n_modes})")
        out.append(int(k) - 1)
    return out


def _gain(model, res, keep, accepted, held_out, r):
    """The gain: eps^q, frequency errors and MAC before / after (the written-out model
    itself for a frame), and the held-out modes refitted and predicted."""
    test, is_frame = res.test, model.is_frame
    updated = apply(model, res.model, res.p, keep) if is_frame else None
    pm_before = model.parametric() if is_frame else model
    f0, e0, m0, _ = compare(pm_before, test)
    if is_frame:
        pm_after = updated.parametric()
        f1, e1, m1, _ = compare(pm_after, test)
        eps_after = localize(pm_after, test, r=r, weighting=res.settings.weighting).eps
    else:
        w = res.working(keep)
        f1, e1, m1, _ = compare(w.model, test, p=w.p(res.p))
        eps_after = res.global_error_final
    if res.stages and not res.stages[0].active and not np.any(res.stages[0].p_before):
        eps_before = res.stages[0].localization.eps  # the nominal model (its extensions rigid or empty)
    else:
        eps_before = localize(pm_before, test, r=res.stages[0].r if res.stages else r,
                              weighting=res.settings.weighting).eps
    ho = _held_out_modes(held_out, test)
    before = (e0, m0) if is_frame else None  # the nominal frame's, as compared above
    held = _held_out(model if is_frame else res.model, res, keep, ho, r, before) if ho and accepted else [
        {"mode": k + 1, "frequency_error_pct": [float(e0[k]), float(e0[k])], "mac": [float(m0[k]), float(m0[k])],
         "refit_converged": True} for k in ho]
    gain = {
        "global_error": [float(eps_before), float(eps_after)],
        "max_abs_frequency_error_pct": [float(np.max(np.abs(e0))), float(np.max(np.abs(e1)))],
        "min_mac": [float(np.min(m0)), float(np.min(m1))],
        "frequencies": {"measured": test.freq.tolist(), "before": f0.tolist(), "after": np.asarray(f1).tolist()},
        "held_out": {"modes": [h["mode"] for h in held],
                     "max_abs_frequency_error_pct": ([float(max(abs(h["frequency_error_pct"][0]) for h in held)),
                                                      float(max(abs(h["frequency_error_pct"][1]) for h in held))]
                                                     if held else None),
                     "min_mac": ([float(min(h["mac"][0] for h in held)), float(min(h["mac"][1] for h in held))]
                                 if held else None),
                     "per_mode": held},
    }
    return gain, updated


def _no_gain(gain, freq_std):
    """Why the accepted set does not improve the written-out model's fit (a phrase), or None:
    eps^q must not rise (beyond ``strategy.EPS_SLACK`` of it, as for a stage), and the
    frequency errors and MAC must not get clearly worse (``Fit.worse``)."""
    (e0, e1), (f0, f1), (m0, m1) = gain["global_error"], gain["max_abs_frequency_error_pct"], gain["min_mac"]
    if not e1 < e0 * (1.0 + EPS_SLACK):
        return f"the corrected model's eps^q is {e1:.4g}, above the model's {e0:.4g}"
    return Fit(f0, m0).worse(Fit(f1, m1), freq_std)


def _shapes_only(rows, level):
    """Whether the per-mode residuals ``rows`` exceed their std in the shapes alone: every
    frequency residual within the normal quantile of ``level`` (Bonferroni over the modes)."""
    z = -special.ndtri(0.5 * level / max(len(rows), 1))
    return all(not math.isfinite(r["freq_z"]) or abs(r["freq_z"]) <= z for r in rows)


def _verdict(accepted, floor, source, gain, res, why=None, rows=(), level=LEVEL):
    """(verdict, its text) from the accepted hypotheses and the error against the noise floor;
    ``why``: why the accepted set was dropped (``_no_gain``), if it was; ``rows``: the corrected
    model's per-mode residuals (``uncertainty.mode_consistency``)."""
    eps_before, eps_after = gain["global_error"]
    floor_max = floor.eps_threshold if floor is not None else 0.0
    if res.mismatch is not None:
        return "no match", f"{res.mismatch[0].upper()}{res.mismatch[1:]}; no hypothesis was fitted."
    rejected = any(st.rejected for st in res.stages)
    beyond = [row["mode"] for row in rows if row["beyond"]]
    at = "its 99 % level" if floor is None or floor.rule != "level" else f"the test's level {floor.alpha:.2g}"
    if not accepted:
        within = (not floor.model_rejected if floor is not None and floor.rule == "level" and floor.data
                  else floor is not None and eps_before <= floor_max)
        if not (rejected or why) and (within or eps_before <= 1e-6):
            if floor is not None and floor.rule == "level" and floor.data:
                vt = (f"The model is adequate within the {source} noise at level {floor.level:g}: its chi2 in the "
                      f"std is {floor.data[0]:.4g} (p = {floor.p_model:.3g}); eps^q = {eps_before:.3g}, noise alone "
                      f"gives {floor.eps:.3g} (median)")
            else:
                vt = (f"The model is adequate within the {source} noise: eps^q = {eps_before:.3g}, while noise alone "
                      f"gives {floor.eps:.3g} (median; {floor_max:.3g} at {at})" if floor is not None else
                      f"The model reproduces the data: eps^q = {eps_before:.3g}")
            return "adequate", vt + "; no hypothesis beats the noise."
        noise = f", noise alone gives {floor.eps:.3g}" if floor is not None else ""
        if beyond and _shapes_only(rows, level):
            return "noise statement optimistic", (
                f"The error (eps^q = {eps_before:.3g}{noise}) is in the shapes of {beyond_text(rows)}, while every "
                f"frequency agrees with the model within its stated std: an error of the model large enough to "
                f"move the shapes beyond their std would move the frequencies too, so the stated shape std of "
                f"mode{'s' if len(beyond) > 1 else ''} {', '.join(map(str, beyond))} is likely optimistic (e.g. an "
                f"identification bias) rather than the model's form wrong. Check "
                f"{'these modes' if len(beyond) > 1 else 'this mode'}' identification, or try --noise-scale auto.")
        if why or rejected:
            reason = f"the fitted hypotheses were dropped: {why}" if why else res.stop_reason
            return "model-form error", (
                f"No hypothesis is accepted: {reason}. The error (eps^q = {eps_before:.3g}{noise}) is not explained "
                f"by the candidates (check geometry, boundary conditions, mass distribution).")
        return "model-form error", (
            f"The error (eps^q = {eps_before:.3g}{noise}) is above the noise, but no candidate hypothesis explains it: "
            f"the model's form is wrong in a way not among the candidates (check geometry, boundary conditions, "
            f"mass distribution).")
    verdict = "parameter error" if all(h.kind_type.is_factor for h in accepted) else "model-form error"
    what = "; ".join(h.text for h in accepted)
    left = beyond_text(rows)
    return verdict, (f"{'Parameter' if verdict == 'parameter error' else 'Model-form'} error: {what}. "
                     f"eps^q {eps_before:.3g} -> {eps_after:.3g}"
                     + (f" (noise alone: {floor.eps:.3g})" if floor is not None else "")
                     + f"; largest frequency error {gain['max_abs_frequency_error_pct'][0]:.2f}% -> "
                       f"{gain['max_abs_frequency_error_pct'][1]:.2f}%."
                     + (f" Still beyond the stated std after the correction: {left}." if left else ""))


def diagnose(model, test, kinds=None, strategy=None, noise=None, held_out="auto", draws=0, n_modes=None,
             progress=None, formulation=None, ipopt_options=None, element_types=None, level=LEVEL,
             noise_scale=None, posterior=0):
    """Diagnose ``model`` (a frame, or FE matrices as a ParametricModel) against ``test``.

    ``kinds``: hypothesis kinds (default all: element, point_mass,
    support_spring, hinge_spring for a frame; element (the substructure
    factors), point_mass and ground_spring at mapped nodes for FE matrices).  ``noise``: (frequency, shape) relative std
    for the noise floor and the uncertainties when the test states no std
    (default ``DEFAULT_NOISE``; (0, 0) treats the data as exact).
    ``held_out``: test modes (1-based) to hold out for the gain check, "auto"
    (the highest mode when there are at least 4) or None.  ``draws``: noise
    resampling refits for a resampling std (``Hypothesis.std``; the std in the
    findings' words is ``std_fisher``, next to its Cramer-Rao bound ``crb``).  ``n_modes``: use only the first
    n test modes.  ``formulation``, ``ipopt_options``: the correction of every
    stage and refit (``formulations.resolve``).  ``element_types``: the
    element hypotheses of a frame (default I and A; A, Iy, Iz, J in 3D).
    ``level``: the noise test's level -- the chance that an exact model whose
    noise is as stated is judged anything but adequate (default 1 %; the
    Monte Carlo test then draws up to ``noise.draws_for(level / 2)`` noise
    samples; ignored when ``strategy`` is given).  ``noise_scale``: a factor
    on the stated (or assumed) std, or "auto": the factor estimated from the
    corrected model's residuals (``Diagnosis.noise_scale``), applied and the
    diagnosis run again when it is above 1 (for an assumed noise, whatever
    its value), up to ``AUTO_ROUNDS`` times.  ``posterior``: the number of
    MCMC samples of the accepted parameters' posterior (``posterior.sample``;
    ``Diagnosis.posterior``), 0 for none; it needs emcee.
    Returns a ``Diagnosis``.
    """
    from formulations.casadi_tools import check_ipopt_options

    t0 = time.perf_counter()
    say = progress or (lambda s: None)
    if not (isinstance(level, (int, float)) and 0 < level < 0.5):
        raise InputError(f"level must be a probability between 0 and 0.5, got {level!r}")
    test = _checked_test(test, n_modes)
    if noise_scale is not None and noise_scale != "auto" and not (
            isinstance(noise_scale, (int, float)) and math.isfinite(noise_scale) and noise_scale > 0):
        raise InputError(f"noise_scale must be a positive number or 'auto', got {noise_scale!r}")
    if not isinstance(posterior, (int, np.integer)) or isinstance(posterior, bool) or posterior < 0:
        raise InputError(f"posterior must be a number of samples >= 0, got {posterior!r}")
    if posterior:
        require_emcee()
    check_ipopt_options(ipopt_options)
    args = {"kinds": kinds, "strategy": strategy, "held_out": held_out, "draws": draws, "say": say,
            "formulation": formulation, "ipopt_options": ipopt_options, "element_types": element_types, "level": level}
    scale = 1.0 if noise_scale in (None, "auto") else float(noise_scale)
    dg = _diagnose_scaled(model, test, noise, scale, args)
    for _ in range(AUTO_ROUNDS if noise_scale == "auto" else 0):
        if dg.noise_source == "none" or not math.isfinite(dg.noise_scale):
            break
        s_hat = dg.noise_scale if dg.noise_source == "assumed" else max(1.0, dg.noise_scale)
        if abs(s_hat - 1.0) <= 0.05:
            break
        scale *= s_hat
        say(f"noise scale {dg.noise_scale:.3g} estimated from the corrected model's residuals: the "
            f"{dg.noise_source} std times {scale:.3g} in all, diagnosed again")
        dg = _diagnose_scaled(model, test, noise, scale, args)
    if posterior and dg.accepted:
        dg = replace(dg, posterior=sample_posterior(dg, int(posterior), progress=say))
    return replace(dg, seconds=time.perf_counter() - t0)


def _diagnose_scaled(model, test, noise, scale, args):
    """One diagnosis with the stated (or assumed) std times ``scale``."""
    if scale != 1.0:
        if test.freq_std is not None or test.shape_std is not None:
            test = with_scaled_std(test, stds(test), scale)
        else:
            noise = tuple(scale * v for v in (DEFAULT_NOISE if noise is None else noise))
    dg = _diagnose_once(model, test, noise, **args)
    return replace(dg, noise_scale_used=scale)


def _diagnose_once(model, test, noise, kinds, strategy, held_out, draws, say, formulation, ipopt_options,
                   element_types, level):
    t0 = time.perf_counter()
    is_frame = model.is_frame
    kinds = _kinds_for(model, kinds, say)
    noise_used, source = _noise_used(test, noise)
    settings = strategy or Staged(max_stages=4, noise_floor_draws=draws_for(level / 2), floor_rule="level",
                                  level=level)
    if not isinstance(settings, Staged):
        raise InputError(f"strategy must be a Staged(...) object, got {type(settings).__name__}")
    if source == "assumed":
        settings = replace(settings, assumed_noise=noise_used)
    if is_frame:  # the hypotheses: the extended model
        ext, cands = extend(model, kinds=kinds, element_types=element_types)
        pm = ext.parametric(cands)
    else:
        from cre_nlp.hypotheses.matrix import matrix_hypotheses

        ext_pm, cands = matrix_hypotheses(model, kinds=kinds)
        keep_keys = set(cands)
        pm = replace(ext_pm, parameters=tuple(par for par in ext_pm.parameters if par.key in keep_keys), _cache={})
    say(f"hypotheses: {len(cands)} candidates ({', '.join(kinds)}) on {model.name}")
    res = update(pm, test, settings, progress=say, formulation=formulation, ipopt_options=ipopt_options)
    floor, keep = res.noise_floor, res.changed()
    r = res.stages[-1].r if res.stages else res.settings.r_at(0)
    std = resample_std(res, noise_used if source != "none" else (0.0, 0.0), draws=draws) if keep else {}
    sd = stds(test, noise_used if source == "assumed" else None)
    threshold = max(settings.min_gain, floor.removal) if floor is not None else settings.min_gain
    if floor is not None and floor.rule == "level" and res.stages:
        threshold = floor.need(res.stages[0].localization.eps, settings.min_gain)
    hyps = _hypotheses(res, keep, std, threshold, result_uncertainties(res, keep, sd) if res.mismatch is None else {})
    accepted = [h for h in hyps if h.accepted]
    gain, updated = _gain(model, res, keep, accepted, held_out, r)
    why = _no_gain(gain, noise_used[0]) if accepted else None
    if why is not None:  # the accepted set does not improve the fit: no finding
        say(f"the accepted hypotheses are dropped: {why}")
        hyps = [replace(h, accepted=False, text=f"{h.text}; not accepted: {why}") if h.accepted else h for h in hyps]
        accepted = []
        keep = []
        gain, updated = _gain(model, res, [], accepted, held_out, r)
    rows, scale = _consistency(res, keep if accepted else [], sd)
    verdict, vt = _verdict(accepted, floor, source, gain, res, why, rows, settings.level)
    say(f"verdict: {verdict}")
    p_eps = floor.p_model if floor is not None and floor.rule == "level" and floor.data else float("nan")
    return Diagnosis(model=model, test=test, result=res, noise=noise_used, noise_source=source, noise_floor=floor,
                     verdict=verdict, verdict_text=vt, hypotheses=tuple(hyps), gain=gain, updated_model=updated,
                     seconds=time.perf_counter() - t0,
                     level=settings.level if floor is not None and floor.rule == "level" else None, p_model=p_eps,
                     mode_consistency=tuple(rows), noise_scale=scale)


def _consistency(res, keep, sd):
    """Per-mode residuals of the corrected model (the accepted ``keep`` at their values) in the
    std ``sd``, and the noise scale; ((), nan) without std or for a test that does not match."""
    if sd is None or res.mismatch is not None:
        return (), float("nan")
    w = res.working(keep)
    p = res.p if keep else np.zeros(res.model.n_params)
    return mode_consistency(w.model, res.test, w.p(p), sd, n_params=len(keep), level=res.settings.level)


def _kinds_for(model, kinds, say):
    """The hypothesis kinds for ``model``: a frame's (``KINDS``) or a matrix model's
    (``hypotheses.matrix.MATRIX_KINDS``: substructure factors, point masses and springs to ground
    at mapped nodes); ``None`` is all of them, a kind the model cannot have is dropped
    with a message."""
    from cre_nlp.hypotheses.matrix import MATRIX_KINDS

    allowed = KINDS if model.is_frame else MATRIX_KINDS
    if kinds is None:
        return allowed
    kinds = tuple(kinds)
    for k in kinds:
        kind(k)  # an unknown name: InputError naming the choices
    dropped = [k for k in kinds if k not in allowed]
    if dropped:
        what = "a frame" if model.is_frame else "FE matrices (no supports or joints are known)"
        say(f"the model is {what}: {', '.join(dropped)} {'is' if len(dropped) == 1 else 'are'} not among its "
            f"hypotheses ({', '.join(allowed)})")
    return tuple(k for k in kinds if k in allowed)


def _location(par):
    d = par.describe()
    d.pop("kind", None)
    return d


def _candidate_text(par, value):
    """A candidate not accepted at ``value`` (its factor, or kg, N/m, N m/rad), in words."""
    if par.hyp.is_factor:
        return f"{par.text} at {value:.3g} times the model's"
    return par.hyp.candidate_sentence(par, value)


def _rejected_text(par, s):
    return _candidate_text(par, s.factor_alone if par.hyp.is_factor else s.value_alone)


# --------------------------------------------------------------------------
# the readable report
# --------------------------------------------------------------------------
def _corrected_lines(dg, acc):
    """The accepted hypotheses with their std, bound and (when sampled) posterior."""
    out = []
    post = dict(zip(dg.posterior.keys, dg.posterior.parameters)) if dg.posterior is not None else {}
    for h in acc:
        bound = f" (Cramer-Rao bound {h.crb:.3g})" if math.isfinite(h.crb) else ""
        out.append(f"  - {h.text}{bound}")
        if h.key in post:
            d = post[h.key]
            u, sd = ("" if d["unit"] == "x" else f" {d['unit']}"), (float("nan") if d["std"] is None else d["std"])
            out.append(f"      posterior median {d['median']:.4g}{u}, 90 % credible interval {d['q05']:.4g} .. "
                       f"{d['q95']:.4g}{u} (posterior std {sd:.3g}; std_fisher {h.std_fisher:.3g})")
    if dg.posterior is not None:
        ps = dg.posterior
        out.append(f"  (posterior by MCMC: {ps.n_samples} samples, {ps.walkers} walkers x {ps.steps} steps, "
                   f"burn-in {ps.burn}, thinned by {ps.thin}; acceptance {ps.acceptance:.2f}; autocorrelation "
                   f"time {ps.tau:.3g} steps; {ps.seconds:.1f} s" + (f"; {ps.warning}" if ps.warning else "") + ")")
    return out


def summary_text(dg):
    res, test = dg.result, dg.test
    g = dg.gain
    out = [(f"CRE diagnosis: {getattr(dg.model, 'name', 'model')} vs {test.source} "
            f"({test.n_modes} modes, {len(test.sensors)} sensors)"), ""]
    out.append("1. What the simulation gets wrong")
    out.append(f"  {'mode':>4} {'measured Hz':>11} {'model Hz':>10} {'err %':>7} {'MAC':>6}")
    fm, fb = g["frequencies"]["measured"], g["frequencies"]["before"]
    m0 = res.to_dict()["mac"]["initial"]
    for i in range(test.n_modes):
        out.append(f"  {i + 1:>4} {fm[i]:>11.4f} {fb[i]:>10.4f} {_pct(fb[i], fm[i]):>7.2f} {m0[i]:>6.3f}")
    for msg in res.initial_pairing.messages:
        out.append(f"  pairing: {msg}")
    e0 = g["global_error"][0]
    if dg.noise_floor is not None:
        nf = dg.noise_floor
        src = (f"stated in the test, drawn {noise_draws_text(test)}" if dg.noise_source == "stated" else
               f"assumed: {100 * dg.noise[0]:.2g}% on frequencies, {100 * dg.noise[1]:.2g}% on shapes; "
               "state frequency_std/shape_std or use --noise")
        if nf.rule == "level":
            out.append(f"  global CRE error eps^q = {e0:.4g}; noise alone gives {nf.eps:.4g} (median of "
                       f"{len(nf.eps_draws)} draws; noise {src})")
            out.append(f"  noise test at level {dg.level:g} (two Monte Carlo tests at {nf.alpha:g}, {len(nf.eps_draws)} "
                       f"of at most {nf.planned} draws): the model's chi2 in stated std = {nf.data[0]:.4g}, "
                       f"p = {dg.p_model:.3g}; the best candidates' likelihood ratio = {nf.data[1]:.4g}, "
                       f"p = {nf.p_lr(nf.data[1]):.3g}")
        else:
            out.append(f"  global CRE error eps^q = {e0:.4g}; noise alone gives {nf.eps:.4g} "
                       f"(median of {len(nf.eps_draws)} draws, {nf.eps_threshold:.4g} at its 99 % level; noise {src})")
    else:
        out.append(f"  global CRE error eps^q = {e0:.4g} (data treated as exact: no noise floor)")
    out.append("")
    out.append(f"2. The cause -- verdict: {dg.verdict.upper()}")
    out.append(f"  {dg.verdict_text}")
    if dg.hypotheses:
        out.append("  hypotheses, ranked (share of the CRE removed when freed):")
        for h in dg.hypotheses:
            mark = "ACCEPTED" if h.accepted else "rejected"
            out.append(f"    [{mark}] {h.text}" + (f"; removes {100 * h.error_removed:.1f}%" if h.accepted and
                                                  math.isfinite(h.error_removed) else ""))
    out.append("")
    out.append("3. The model, corrected and extended")
    acc = dg.accepted
    if acc:
        out += _corrected_lines(dg, acc)
        if dg.updated_model is not None:
            out.append("  (write it out with --updated-model OUT.json; it reloads with the same frequencies)")
    else:
        out.append("  nothing to change")
    out.append("")
    out.append("4. The gain")
    out.append(f"  eps^q: {g['global_error'][0]:.4g} -> {g['global_error'][1]:.4g}")
    out.append(f"  largest |frequency error|: {g['max_abs_frequency_error_pct'][0]:.3f}% -> "
               f"{g['max_abs_frequency_error_pct'][1]:.3f}%")
    out.append(f"  lowest MAC: {g['min_mac'][0]:.4f} -> {g['min_mac'][1]:.4f}")
    ho = g["held_out"]
    if ho["modes"]:
        for h in ho["per_mode"]:
            out.append(f"  held-out mode {h['mode']} (refit without it, then predicted): frequency error "
                       f"{h['frequency_error_pct'][0]:.3f}% -> {h['frequency_error_pct'][1]:.3f}%, MAC "
                       f"{h['mac'][0]:.4f} -> {h['mac'][1]:.4f}")
    else:
        out.append("  held-out modes: none (fewer than 4 modes, or none asked)")
    if dg.mode_consistency:
        out.append(f"  residuals of the {'corrected ' if acc else ''}model in the {dg.noise_source} std"
                   + (f" (times {dg.noise_scale_used:.3g})" if dg.noise_scale_used != 1.0 else "") + ":")
        out.append(f"  {'mode':>4} {'freq z':>7} {'shape chi2/dof':>15} {'p':>8}")
        for row in dg.mode_consistency:
            out.append(f"  {row['mode']:>4} {row['freq_z']:>7.2f} {row['shape_chi2']:>9.1f}/{row['dof']:<5d} "
                       f"{row['p_value']:>8.2g}" + ("  beyond its stated std" if row["beyond"] else ""))
        out.append(f"  noise scale (residuals / stated std): {dg.noise_scale:.3g}")
    out.append("")
    out.append(f"Stages: {len(res.stages)}; stopped: {res.stop_reason}; total {dg.seconds:.2f} s")
    return "\n".join(out)
