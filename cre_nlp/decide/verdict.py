"""The verdict of a diagnosis, and the test statistic of a candidate.

``verdict`` reads the accepted hypotheses, the error against the noise test
and the corrected model's per-mode residuals:

* ``"no match"``: the test does not belong to the model (nothing fitted);
* ``"adequate"``: within the noise (``NoiseTest.within``), nothing accepted;
* ``"noise statement optimistic"``: the error is in the shapes alone, every
  frequency within its std (``shapes_only``); or (``pipeline.diagnose``, its
  std scaling) the model is adequate only at a scaled std, the stated one
  rejected;
* ``"parameter error"``: only element parameters accepted, and they bring every
  mode within its std (``mode_consistency``: no mode beyond it at the level);
* ``"model-form error"``: an extension accepted, an error above the noise that
  no candidate explains, or modes still beyond their std after the accepted
  corrections (named: nothing among the hypotheses explains them).
"""
from __future__ import annotations

import math

from scipy import special

from cre_nlp.decide.noise import LEVEL
from cre_nlp.decide.uncertainty import beyond_text


def statistic(floor, s) -> tuple:
    """(test statistic, p-value) of the scored candidate ``s``: its likelihood ratio
    (``decide.likelihood``, where computed) against the best candidates' on noise alone
    (``NoiseTest.p_candidate``; nan where the noise test does not test it)."""
    stat = float(getattr(s, "test_statistic", float("nan")))
    if floor is None:
        return stat, float("nan")
    return stat, floor.test.p_candidate(floor, stat)


def chi2_of(rows, n_params: int = 0) -> dict:
    """The model's chi2 in the std, summed over ``mode_consistency``'s ``rows``: {chi2, dof (the
    data's count less ``n_params``), p (chi-square law)}, or None without rows."""
    if not rows:
        return None
    stat = sum((r["freq_z"] ** 2 if math.isfinite(r["freq_z"]) else 0.0)
               + (r["shape_chi2"] if math.isfinite(r["shape_chi2"]) else 0.0) for r in rows)
    dof = sum((1 if math.isfinite(r["freq_z"]) else 0) + r["dof"] for r in rows) - int(n_params)
    p = float(special.chdtrc(dof, stat)) if dof > 0 else float("nan")
    return {"chi2": float(stat), "dof": int(dof), "p": p}


def shapes_only(rows, level: float) -> bool:
    """Whether the per-mode residuals ``rows`` exceed their std in the shapes alone: every
    frequency residual within the normal quantile of ``level`` (Bonferroni over the modes)."""
    z = -special.ndtri(0.5 * level / max(len(rows), 1))
    return all(not math.isfinite(r["freq_z"]) or abs(r["freq_z"]) <= z for r in rows)


def verdict(accepted: list, floor, source: str, gain: dict, res, why: str | None = None, rows: tuple = (),
            level: float = LEVEL) -> tuple:
    """(verdict, its text) from the accepted hypotheses and the error against the noise floor;
    ``why``: why the accepted set was dropped (``acceptance.no_gain``), if it was; ``rows``: the
    corrected model's per-mode residuals (``uncertainty.mode_consistency``)."""
    eps_before, eps_after = gain["global_error"]
    if res.mismatch is not None:
        return "no match", f"{res.mismatch[0].upper()}{res.mismatch[1:]}; no hypothesis was fitted."
    if not accepted:
        return _unexplained(floor, source, eps_before, res, why, rows, level)
    kind = "parameter error" if all(h.kind_type.is_factor for h in accepted) else "model-form error"
    what = "; ".join(h.text for h in accepted)
    left = beyond_text(rows)
    if left and kind == "parameter error":
        beyond = [str(row["mode"]) for row in rows if row["beyond"]]
        return "model-form error", (
            f"Model-form error: the accepted correction ({what}) leaves mode{'s' if len(beyond) > 1 else ''} "
            f"{', '.join(beyond)} beyond {'their' if len(beyond) > 1 else 'its'} std ({left}): nothing among the "
            f"hypotheses explains {'them' if len(beyond) > 1 else 'it'} (check geometry, boundary conditions, "
            f"mass distribution). eps^q {eps_before:.3g} -> {eps_after:.3g}"
            + (f" (noise alone: {floor.eps:.3g})" if floor is not None else "")
            + f"; largest frequency error {gain['max_abs_frequency_error_pct'][0]:.2f}% -> "
              f"{gain['max_abs_frequency_error_pct'][1]:.2f}%.")
    return kind, (f"{'Parameter' if kind == 'parameter error' else 'Model-form'} error: {what}. "
                  f"eps^q {eps_before:.3g} -> {eps_after:.3g}"
                  + (f" (noise alone: {floor.eps:.3g})" if floor is not None else "")
                  + f"; largest frequency error {gain['max_abs_frequency_error_pct'][0]:.2f}% -> "
                    f"{gain['max_abs_frequency_error_pct'][1]:.2f}%."
                  + (f" Still beyond the std after the correction, which no hypothesis explains: {left}." if left
                     else ""))


def _unexplained(floor, source, eps_before, res, why, rows, level):
    """The verdict with nothing accepted: adequate, a noise statement too optimistic, or a
    model-form error no candidate explains."""
    rejected = any(st.rejected for st in res.stages)
    beyond = [row["mode"] for row in rows if row["beyond"]]
    within = floor is not None and floor.test.within(floor, eps_before)
    if not (rejected or why) and (within or eps_before <= 1e-6):
        vt = (floor.test.adequate_text(floor, source, eps_before) if floor is not None else
              f"The model reproduces the data: eps^q = {eps_before:.3g}")
        return "adequate", vt + "; no hypothesis beats the noise."
    noise = f", noise alone gives {floor.eps:.3g}" if floor is not None else ""
    if beyond and shapes_only(rows, level):
        return "noise statement optimistic", (
            f"The error (eps^q = {eps_before:.3g}{noise}) is in the shapes of {beyond_text(rows)}, while every "
            f"frequency agrees with the model within its stated std: an error of the model large enough to "
            f"move the shapes beyond their std would move the frequencies too, so the stated shape std of "
            f"mode{'s' if len(beyond) > 1 else ''} {', '.join(map(str, beyond))} is likely optimistic (e.g. an "
            f"identification bias) rather than the model's form wrong. Check "
            f"{'these modes' if len(beyond) > 1 else 'this mode'}' identification, or try --noise-scale auto.")
    left = f" Beyond their std: {beyond_text(rows)}." if beyond else ""
    if why or rejected:
        reason = f"the fitted hypotheses were dropped: {why}" if why else res.stop_reason
        return "model-form error", (
            f"No hypothesis is accepted: {reason}. The error (eps^q = {eps_before:.3g}{noise}) is not explained "
            f"by the candidates (check geometry, boundary conditions, mass distribution).{left}")
    return "model-form error", (
        f"The error (eps^q = {eps_before:.3g}{noise}) is above the noise, but no candidate hypothesis explains it: "
        f"the model's form is wrong in a way not among the candidates (check geometry, boundary conditions, "
        f"mass distribution).{left}")
