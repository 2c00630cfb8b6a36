"""The findings of a diagnosis: its hypotheses, accepted or not, in numbers and words.

The accepted hypotheses are what the update changed and the final fit needs
(with their std, bound and the candidates the data cannot tell them from);
then those the final fit does not need, and the first stage's best-ranked
runners-up, each with why it was not accepted (the final fit does not need
it, its refit was rejected, its likelihood ratio is within the noise, it
removes less than the noise test's share, the data cannot tell it from an
accepted one, ...).

Parsimony (``parsimony``): a parameter the update changed stays accepted only
if the final fit needs it, at the noise test's level (``Staged.level``, 1 % by default):
the backward test of ``decide.gate.LikelihoodGate.backward`` -- (a) the
maximum-likelihood refit without it raises the chi2 (stated or assumed std)
by more than the chi-square(1) quantile at level / k over the k parameters
changed (or the noise test's Monte Carlo threshold of a candidate's
likelihood ratio, if larger), and (b) its deviation from the model's value
exceeds its Laplace std times the normal (1 - level / 2) quantile; the least
needed is dropped and the rest refitted until every one left passes.  Greedy
and sparse selections alike; nothing is dropped without a std (exact data,
noise (0, 0)).

A factor at one of its bounds is said so ("at its lower bound 0.05: the data
ask for less"), and its JSON entry has ``at_bound`` "lower" or "upper" (None
inside its bounds).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from cre_nlp.data.testdata import paired_model_modes
from cre_nlp.decide.gate import LikelihoodGate
from cre_nlp.decide.uncertainty import mode_consistency, result_uncertainties, stds
from cre_nlp.decide.verdict import statistic
from cre_nlp.pipeline.results import Hypothesis, json_number

#: a factor within this of one of its bounds is at it
AT_BOUND = 1e-6


@dataclass(frozen=True)
class Needed:
    """What the final fit needs (``parsimony``): the update's ``result`` with the parameters
    it does not need back at their model values and the others refitted (the result itself
    when none is dropped), the parameters kept (``keep``), and per dropped one
    (value at the fit it was tested in, the reason in words)."""

    result: object  # UpdateResult
    keep: list
    dropped: dict = field(default_factory=dict)  # {parameter: (value, reason)}


def parsimony(res, keep=None, level=None) -> Needed:
    """The parameters ``keep`` (default those the update ``res`` changed) that the final fit
    needs at ``level`` (default the update's, ``Staged.level``): the backward test of the
    module's text (``LikelihoodGate.backward``) under the test's stated std, or the assumed
    one.  The kept parameters' values are then their maximum-likelihood refit; without a std,
    or when every one is needed, the result is returned as it is."""
    keep = [int(j) for j in (res.changed() if keep is None else keep)]
    gate = LikelihoodGate.of(res) if keep else None
    if gate is None:
        return Needed(res, keep)
    level = res.settings.level if level is None else level
    refs = {j: float(res.refs[j]) for j in keep if j in res.refs}
    p_fit, _, _ = gate.ml_fit(res.p, keep, refs)
    bk = gate.backward(p_fit, keep, refs, level)
    if not bk.dropped:
        return Needed(res, keep)
    pars = res.model.parameters
    dropped = {}
    for d in bk.dropped:
        par = pars[d.index]
        if d.failed == "std":
            why = (f"not needed by the final fit: its deviation from the model's, {_deviation_text(par, d)}, is "
                   f"within {bk.z:.2f} times its std {_std_text(par, d)} (chi2 +{d.chi2_up:.2g} without it)")
        else:
            why = (f"not needed by the final fit: chi2 +{d.chi2_up:.2g} without it, within the backward "
                   f"test's {bk.threshold:.3g} at level {level:g}")
        dropped[d.index] = (float(par.value(d.p)), why)
    kept = [j for j in keep if j in bk.active]
    p = np.zeros(res.model.n_params)
    p[kept] = bk.p[kept]
    return Needed(_refitted(res, gate, p, tuple(kept), bk.refs), kept, dropped)


def _unit_text(par):
    return "" if par.unit == "x" else f" {par.unit}"


def _deviation_text(par, d):
    """A dropped parameter's value less the model's, in its units (a factor's as is)."""
    return f"{par.value(d.p) - par.value(0.0):+.2g}{_unit_text(par)}"


def _std_text(par, d):
    """The std of a dropped parameter in its units (kg, N/m, ...; a factor's as is)."""
    h = 1e-6 * (abs(1.0 + d.p) or 1.0)
    unit = abs(par.value(d.p + h) - par.value(d.p - h)) / (2 * h)
    return f"{d.std * unit:.2g}{_unit_text(par)}"


def _refitted(res, gate, p, active, refs):
    """The update's result ``res`` at the parameters ``p`` (free ``active``, spring nominals
    ``refs``): its final localization, updated modes, pairing and per-mode residuals again."""
    from cre_nlp.pipeline.stage import Localizer
    from formulations import resolve

    loc = Localizer(res.model, res.test, res.settings, resolve(res.formulation))
    r = res.stages[-1].r if res.stages else res.settings.r_at(0)
    final = loc.localize(p, active, refs, r)
    w = loc.working(active, refs)
    modes, _, pairing = paired_model_modes(w.model, res.test, w.p(p), len(res.updated_modes.lam))
    sd = stds(gate.test)
    rows, scale = mode_consistency(w.model, gate.test, w.p(p), sd, n_params=len(active), level=res.settings.level)
    return replace(res, p=p, active=tuple(active), refs=dict(refs), final=final, updated_modes=modes,
                   updated_pairing=pairing, mode_consistency=tuple(rows), noise_scale=scale)


def at_bound(res, j, p=None) -> str | None:
    """"lower" or "upper" if factor parameter ``j`` of ``res``'s model is at that bound (its own,
    else the update's ``Staged.bounds``) at ``p`` (default ``res.p[j]``), else None."""
    par = res.model.parameters[j]
    if not par.hyp.is_factor:
        return None
    f = 1.0 + float(res.p[j] if p is None else p)
    lo, hi = res.model.factor_bounds(res.settings.bounds)[j]
    if f <= lo + AT_BOUND * max(1.0, abs(lo)):
        return "lower"
    if f >= hi - AT_BOUND * max(1.0, abs(hi)):
        return "upper"
    return None


def _bound_text(res, j, where):
    if where is None:
        return ""
    lo, hi = res.model.factor_bounds(res.settings.bounds)[j]
    if where == "lower":
        return f"; at its lower bound {lo:g}: the data ask for less"
    return f"; at its upper bound {hi:g}: the data ask for more"


def hypotheses(res, keep: list, std: dict, threshold: float, unc: dict | None = None,
               dropped: dict | None = None) -> list:
    """The accepted hypotheses (what the update changed and the final fit needs), then those it
    does not need and the stage-1 runners-up rejected.  ``unc``: {parameter: (std_fisher,
    crb)} of the accepted ones.  ``dropped``: {parameter: (value, reason)} of those the final
    fit does not need, when ``res`` and ``keep`` are ``parsimony``'s already; None: the
    backward test is made here (``parsimony``), the accepted ones' values and std then those
    of the refit without the dropped ones."""
    if dropped is None:
        needed = parsimony(res, keep)
        if needed.dropped:
            res, keep = needed.result, needed.keep
            sd = stds(res.test, res.settings.assumed_noise)
            unc = result_uncertainties(res, keep, sd) if sd is not None else {}
        dropped = needed.dropped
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
        where = at_bound(res, j)
        hyps.append(Hypothesis(kind=par.kind, key=par.key, value=v, unit=par.unit, std=std.get(j, float("nan")),
                               error_removed=float(removal), accepted=True,
                               text=par.sentence(res.p[j], shown) + _bound_text(res, j, where) + _alternatives_text(alts),
                               location=_location(par), at_bound=where, test_statistic=stat, p_value=pv, std_fisher=sf,
                               crb=cb, alternatives=alts))
    for j, (v, why) in dropped.items():
        par = res.model.parameters[j]
        picked = picked_at.get(j)
        stat, pv = statistic(floor, picked)
        hyps.append(Hypothesis(kind=par.kind, key=par.key, value=float(v), unit=par.unit, std=float("nan"),
                               error_removed=float(picked.removal if picked is not None else float("nan")),
                               accepted=False, text=f"{_candidate_text(par, v)}; not accepted: {why}",
                               location=_location(par), at_bound=_bound_of_value(res, j, v), test_statistic=stat,
                               p_value=pv))
    return hyps + _runners_up(res, keep, {h.key for h in hyps}, threshold)


def _runners_up(res, keep, taken, threshold):
    """The first stage's best-ranked candidates not taken, each with why it is not accepted."""
    floor, hyps = res.noise_floor, []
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
        where = _bound_of_value(res, s.index, s.factor_alone) if par.hyp.is_factor else None
        hyps.append(Hypothesis(kind=par.kind, key=par.key, value=float(s.value_alone), unit=par.unit,
                               std=float("nan"), error_removed=float(s.removal), accepted=False,
                               text=_rejected_text(par, s) + _bound_text(res, s.index, where)
                               + f"; not accepted (removes {100 * s.removal:.1f}% of the CRE alone{why})",
                               location=_location(par), at_bound=where, test_statistic=stat, p_value=pv))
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
    """The parameter's place (``describe``, its kind left out)."""
    d = par.describe()
    d.pop("kind", None)
    return d


def _bound_of_value(res, j, value):
    """``at_bound`` of factor parameter ``j`` at the factor ``value`` (None for other kinds)."""
    par = res.model.parameters[j]
    return at_bound(res, j, float(value) - 1.0) if par.hyp.is_factor else None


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
