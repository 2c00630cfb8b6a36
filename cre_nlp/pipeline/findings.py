"""The findings of a diagnosis: its hypotheses, accepted or not, in numbers and words.

The accepted hypotheses are what the update changed (with their std, bound
and the candidates the data cannot tell them from); then the first stage's
best-ranked runners-up, each with why it was not accepted (its refit was
rejected, its likelihood ratio is within the noise, it removes less than the
noise test's share, the data cannot tell it from an accepted one, ...).
"""
from __future__ import annotations

import math

import numpy as np

from cre_nlp.decide.uncertainty import mode_consistency
from cre_nlp.decide.verdict import statistic
from cre_nlp.pipeline.results import Hypothesis, json_number


def hypotheses(res, keep: list, std: dict, threshold: float, unc: dict | None = None) -> list:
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
        stat, pv = statistic(floor, picked)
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
        stat, pv = statistic(floor, s)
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
        out.append({**_location(par), "kind": par.kind, "value": json_number(value), "unit": par.unit,
                    "chi2_above": json_number(above), "text": _candidate_text(par, value)})
    return tuple(out)


def _alternatives_text(alts):
    if not alts:
        return ""
    return ("; the data cannot tell it from " + ", ".join(f"{a['text']} (chi2 +{a['chi2_above']:.2g})" for a in alts)
            + " (their maximum-likelihood fits are within the noise of this one's)")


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


def consistency(res, keep: list, sd: tuple | None) -> tuple:
    """Per-mode residuals of the corrected model (the accepted ``keep`` at their values) in the
    std ``sd``, and the noise scale; ((), nan) without std or for a test that does not match."""
    if sd is None or res.mismatch is not None:
        return (), float("nan")
    w = res.working(keep)
    p = res.p if keep else np.zeros(res.model.n_params)
    return mode_consistency(w.model, res.test, w.p(p), sd, n_params=len(keep), level=res.settings.level)
