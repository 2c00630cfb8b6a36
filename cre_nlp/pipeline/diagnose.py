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
   by the share of the CRE it removes if freed alone, which ranks them; a
   hypothesis is *accepted* only if it beats the noise test at the stated
   level: of the ``likelihood.TOP`` best-ranked, its likelihood ratio in the
   stated std must exceed what the best of as many candidates gives on noise
   alone (Monte Carlo draws).  One parameter is added per test, so the
   penalty is per added parameter.  Uncertainties come from noise resampling: the accepted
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
must improve the written-out model's fit (``decide.acceptance.no_gain``), or none is accepted.

The decisions are ``cre_nlp.decide`` (the noise test, stage acceptance, the
verdict, the uncertainties); this module runs them in order: the extension
(``hypotheses.frame.extension``), the update, the findings
(``pipeline.findings``), the gain (``pipeline.gain``), the verdict.

The verdict (``decide.verdict``) is ``"adequate"`` (within the noise, nothing accepted),
``"parameter error"`` (only element parameters accepted), ``"model-form
error"`` (an extension accepted, or an error above the noise no candidate
explains) or ``"no match"`` (the test does not belong to the model:
``testdata.mismatch``; nothing is fitted).
"""
from __future__ import annotations

import math
import time
from dataclasses import replace

import numpy as np

from cre_nlp.data.testdata import TestData
from cre_nlp.decide.acceptance import no_gain
from cre_nlp.decide.noise import LEVEL
from cre_nlp.decide.posterior import require_emcee
from cre_nlp.decide.posterior import sample as sample_posterior
from cre_nlp.decide.resampling import resample_std
from cre_nlp.decide.rules import check_level, level_settings
from cre_nlp.decide.uncertainty import result_uncertainties, stds, with_scaled_std
from cre_nlp.decide.verdict import chi2_of, verdict
from cre_nlp.errors import InputError
from cre_nlp.hypotheses.frame import extension
from cre_nlp.hypotheses.kinds import KINDS, kind
from cre_nlp.pipeline.findings import consistency, hypotheses, parsimony
from cre_nlp.pipeline.gain import gain
from cre_nlp.pipeline.results import Diagnosis
from cre_nlp.pipeline.settings import DEFAULT_NOISE, Staged, check_noise
from cre_nlp.pipeline.update import update

#: ``noise_scale="auto"`` (the default): when the corrected model's residuals reject the std
#: (their chi2 in the std has p below level / 2, the noise test's chi2 half), the std is scaled by the residuals' estimate
#: of it, never below 1 (a stated std is never shrunk) and at most ``SCALE_CAP`` in all, and the
#: diagnosis is run again, at most ``AUTO_ROUNDS`` times: an effect must then beat the noise at
#: the scaled std.  Parameters taken up by a too optimistic std lower the estimate, so it is
#: estimated again on the model corrected with the wider std.
AUTO_ROUNDS = 3
#: a stated std is taken as optimistic by at most this factor (identification bias, a std from
#: the scatter of record parts): residuals beyond it are the model's, and stay beyond the std
SCALE_CAP = 3.0


def _noise_used(test, noise):
    """(frequency, shape) relative std of the noise floor and the uncertainties, and where it comes from."""
    if test.freq_std is not None or test.shape_std is not None:
        fs = float(np.median(test.freq_std / test.freq)) if test.freq_std is not None else 0.0
        ss = (float(np.median(test.shape_std / np.maximum(np.abs(test.shapes), 1e-300)))
              if test.shape_std is not None else 0.0)
        return (fs, ss), "stated"
    used = DEFAULT_NOISE if noise is None else check_noise(noise)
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


def diagnose(model, test: TestData, kinds: tuple | None = None, strategy: Staged | None = None,
             noise: tuple | None = None, held_out="auto", draws: int = 0, n_modes: int | None = None,
             progress=None, formulation=None, ipopt_options: dict | None = None, element_types: tuple | None = None,
             level: float = LEVEL, noise_scale: float | str | None = "auto", posterior: int = 0) -> Diagnosis:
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
    on the stated (or assumed) std, None (1), or "auto" (the default): when the
    corrected model's residuals reject the std at ``level`` / 2, the factor they
    estimate (``Diagnosis.noise_scale``), at least 1 and at most ``SCALE_CAP``
    in all, applied and the diagnosis run again, up to ``AUTO_ROUNDS`` times;
    the verdict's text says so, and a model adequate only at the scaled std is
    "noise statement optimistic" (the stated std rejected), never "adequate".  ``posterior``: the number of
    MCMC samples of the accepted parameters' posterior (``posterior.sample``;
    ``Diagnosis.posterior``), 0 for none; it needs emcee.
    Returns a ``Diagnosis``.
    """
    from formulations.casadi_tools import check_ipopt_options

    t0 = time.perf_counter()
    say = progress or (lambda s: None)
    check_level(level)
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
    if noise_scale == "auto":
        dg = _auto_scaled(dg, model, test, noise, scale, args, level, say)
    if posterior and dg.accepted:
        dg = replace(dg, posterior=sample_posterior(dg, int(posterior), progress=say))
    return replace(dg, seconds=time.perf_counter() - t0)


def _auto_scaled(dg, model, test, noise, scale, args, level, say):
    """``noise_scale="auto"``: the diagnosis ``dg`` again with the std scaled while the corrected
    model's residuals reject it (``AUTO_ROUNDS``, ``SCALE_CAP``), and its verdict's words."""
    first = (dg.chi2 or {}).get("before")  # the user's model in the std as stated (or assumed)
    for _ in range(AUTO_ROUNDS):
        after = (dg.chi2 or {}).get("after")
        if dg.noise_source == "none" or not math.isfinite(dg.noise_scale) or after is None or not (
                after["p"] < level / 2):  # the level of the noise test's own chi2 half
            break
        s_hat = min(max(1.0, dg.noise_scale), SCALE_CAP / scale)
        if s_hat <= 1.05:
            break
        scale *= s_hat
        say(f"the corrected model's residuals reject the {dg.noise_source} std (chi2 {after['chi2']:.4g} for "
            f"{after['dof']} dof, p = {after['p']:.2g}): noise scale {dg.noise_scale:.3g} estimated, the std times "
            f"{scale:.3g} in all (at most {SCALE_CAP:g}), diagnosed again")
        dg = _diagnose_scaled(model, test, noise, scale, args)
    if dg.noise_scale_used != 1.0 and dg.verdict == "adequate" and first is not None:
        # adequate only at a wider std than the test's: the stated std is optimistic, or the model has an
        # error no hypothesis describes -- never "adequate" beside the stated std's rejection
        dg = replace(dg, verdict="noise statement optimistic", verdict_text=(
            f"At the {dg.noise_source} std the model is rejected (chi2 {first['chi2']:.4g} for {first['dof']} dof, "
            f"p = {first['p']:.2g}) and no hypothesis explains the residuals; within {dg.noise_scale_used:.3g} times "
            f"that std the model is adequate. Either the std is optimistic (an identification bias, a std from "
            f"too few records) or the model has an error none of the hypotheses describes (check the std's "
            f"source, then geometry, boundary conditions, mass distribution). At the scaled std: "
            + dg.verdict_text))
    elif dg.noise_scale_used != 1.0:
        dg = replace(dg, verdict_text=(
            f"The {dg.noise_source} std was scaled by {dg.noise_scale_used:.3g}: the residuals of the best fit "
            f"rejected it at level {level / 2:g} (a std is taken as at most {SCALE_CAP:g}x optimistic). "
            + dg.verdict_text))
    return dg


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
    kinds = _kinds_for(model, kinds, say)
    noise_used, source = _noise_used(test, noise)
    settings = strategy or Staged(max_stages=4, **level_settings(level))
    if not isinstance(settings, Staged):
        raise InputError(f"strategy must be a Staged(...) object, got {type(settings).__name__}")
    if source in ("assumed", "none"):  # (0, 0): the data treated as exact
        settings = replace(settings, assumed_noise=noise_used)
    ext = extension(model, kinds=kinds, element_types=element_types)  # the hypotheses: the extended model
    say(f"hypotheses: {len(ext.candidates)} candidates ({', '.join(kinds)}) on {model.name}")
    res = update(ext.pm, test, settings, progress=say, formulation=formulation, ipopt_options=ipopt_options)
    needed = parsimony(res, res.changed())  # what the final fit needs: the backward test at the level
    res, keep, floor = needed.result, needed.keep, res.noise_floor
    r = res.stages[-1].r if res.stages else res.settings.r_at(0)
    std = resample_std(res, noise_used if source != "none" else (0.0, 0.0), draws=draws) if keep else {}
    sd = stds(test, noise_used if source == "assumed" else None)
    threshold = settings.min_gain if floor is None else floor.test.threshold(
        floor, res.stages[0].localization.eps if res.stages else None, settings.min_gain)
    hyps = hypotheses(res, keep, std, threshold, result_uncertainties(res, keep, sd) if res.mismatch is None else {},
                      dropped=needed.dropped)
    accepted = [h for h in hyps if h.accepted]
    gained, updated = gain(ext, res, keep, accepted, held_out, r)
    why = no_gain(gained, noise_used[0]) if accepted else None
    if why is not None:  # the accepted set does not improve the fit: no finding
        say(f"the accepted hypotheses are dropped: {why}")
        hyps = [replace(h, accepted=False, text=f"{h.text}; not accepted: {why}") if h.accepted else h for h in hyps]
        accepted = []
        keep = []
        gained, updated = gain(ext, res, [], accepted, held_out, r)
    rows, scale = consistency(res, keep if accepted else [], sd)
    chi2 = {"before": chi2_of(consistency(res, [], sd)[0]) if accepted else chi2_of(rows),
            "after": chi2_of(rows, len(keep) if accepted else 0)}
    vd, text = verdict(accepted, floor, source, gained, res, why, rows, settings.level)
    say(f"verdict: {vd}")
    return Diagnosis(model=model, test=test, result=res, noise=noise_used, noise_source=source, noise_floor=floor,
                     verdict=vd, verdict_text=text, hypotheses=tuple(hyps), gain=gained, updated_model=updated,
                     seconds=time.perf_counter() - t0, level=floor.test.level if floor is not None else None,
                     p_model=floor.test.p_model(floor) if floor is not None else float("nan"),
                     mode_consistency=tuple(rows), noise_scale=scale, chi2=chi2)


def _kinds_for(model, kinds, say):
    """The hypothesis kinds for ``model``: a frame's (``KINDS``) or a matrix model's
    (``matrices.MATRIX_KINDS``: substructure factors, point masses and springs to ground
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
