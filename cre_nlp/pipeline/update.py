"""The staged update: localize -> select -> correct -> relocalize.

Each stage (paper, "Updating Finite Element Models"):
1. localization at the current parameters (eqs. 10-16) with the stage's r;
2. selection (``cre_nlp.pipeline.stage``): greedy (every candidate scored by the
   CRE it would remove if freed alone) or sparse (one L1 joint fit of all
   candidates in the eliminated CRE);
3. correction: ``formulation.correct`` of a registered formulation
   (``formulations``; default the joint CasADi/IPOPT NLP over (u_i, v_i, p),
   ``cre_joint``) with every parameter selected so far free;
4. relocalize and judge the stage (``_judge``, ``decide.acceptance``): its correction is kept only if
   it does not raise eps^q (beyond ``EPS_SLACK``), removes from the stage objective E^2 what the selection
   expected of it (``KEEP_SHARE``; always beyond the noise floor on noisy
   data) and makes neither the paired frequency errors nor the paired MAC
   clearly worse; otherwise its parameters are reverted and the loop stops
   saying why;
5. stop when eps^q is below the data's accuracy, when no candidate removes
   more than the noise alone would (noise floor), or after max_stages.

Before any stage, the test is checked against itself and the model
(``testdata.check_modes``, ``check_order``, ``mismatch``): a test that does
not belong to the model is said so, and nothing is fitted.  A correction that
fails (solver status, non-finite values) raises ``SolverError``.
"""
from __future__ import annotations

import dataclasses
import functools
import time
from dataclasses import dataclass, field

import numpy as np

from cre_nlp.data.draws import data_seed, with_relative_std
from cre_nlp.data.testdata import (
    TestData,
    check_modes,
    check_order,
    covering_modes,
    has_std,
    mismatch,
    pair_modes,
    pair_test,
)
from cre_nlp.decide.acceptance import Fit, frequency_std, judge
from cre_nlp.decide.gate import LikelihoodGate
from cre_nlp.decide.likelihood import statistics as lr_statistics
from cre_nlp.decide.likelihood import weights
from cre_nlp.decide.uncertainty import beyond_text, mode_consistency, stds
from cre_nlp.errors import InputError, SolverError
from cre_nlp.pipeline.results import Stage, UpdateResult
from cre_nlp.pipeline.settings import DEFAULT_NOISE, Staged, check_noise
from cre_nlp.pipeline.stage import Localizer


def _as_parametric(model, candidates):
    if model.is_frame:
        return model.parametric(candidates)
    if candidates is not None:
        raise InputError("candidates can only be chosen for a Frame2D model; a ParametricModel has its own")
    return model


def _settings(strategy, test, noise_floor_draws):
    settings = strategy or Staged()
    if not isinstance(settings, Staged):
        raise InputError(f"strategy must be a Staged(...) object, got {type(settings).__name__}")
    if not isinstance(test, TestData):
        raise InputError(f"test must be TestData, got {type(test).__name__}")
    settings = settings.resolved(test)
    if noise_floor_draws is not None:
        settings = dataclasses.replace(settings, noise_floor_draws=int(noise_floor_draws))
    return settings


def _noise_settings(settings, pm, test, noise, say):
    """``settings`` with the draws' seed from the data (``data_seed``) unless given, and the
    noise assumed for a test without std under a calibrated rule (``noise``, default
    ``DEFAULT_NOISE``; said in the progress)."""
    if settings.seed is None:
        settings = dataclasses.replace(settings, seed=data_seed(pm, test))
    if noise is not None:
        noise = check_noise(noise)
    if has_std(test) or settings.assumed_noise is not None or not settings.noise_test.tests_data:
        return settings
    used = DEFAULT_NOISE if noise is None else noise
    if any(used):
        say(f"the test states no std: {100 * used[0]:.2g} % on frequencies and {100 * used[1]:.2g} % on shapes "
            f"assumed{' (as diagnose does)' if noise is None else ''}; state frequency_std and shape_std in the "
            f"test, or give noise (0, 0) to treat the data as exact")
    else:
        say("the data are treated as exact (noise (0, 0)): no noise test")
    return dataclasses.replace(settings, assumed_noise=used)


def _check_mass(pm, test):
    """A one-line error when the model has fewer DOFs with mass than the test has modes."""
    n_mass = int(np.count_nonzero(abs(pm.M0).sum(axis=0)))
    if min(n_mass, pm.n_dofs) < test.n_modes:
        raise InputError(f"{test.source}: {test.n_modes} measured modes but the model has only {n_mass} DOFs with mass")


def _prebuild(form, w0, test, settings, ipopt_options):
    """The formulation's NLP built ahead (``prepare``), to run while the noise-floor draws
    do, or None: for a model whose working model is the model itself (no springs)."""
    if not hasattr(form, "prepare") or not w0.is_plain:
        return None
    weighting = settings.weighting
    if weighting == "auto":
        weighting = "std" if test.shape_std is not None else "guyan"
    return lambda: form.prepare(w0.model, test, weighting, ipopt_options)


def _then(first, second):
    """``first()`` (if any), then ``second()``."""
    def both():
        if first is not None:
            first()
        second()
    return both


def _noise_floor(loc, pm, test, settings, say, meanwhile=None, scores=None):
    """The noise floor on the nominal model (stated std, or the assumed one), or None.
    ``scores``: a function giving the test's stage-1 candidates, for a noise test of the
    data's own statistics (``NoiseTest.tests_data``; ``decide.likelihood``)."""
    floor_test, stated = test, "stated"
    if test.freq_std is None and test.shape_std is None and settings.assumed_noise and any(settings.assumed_noise):
        floor_test, stated = with_relative_std(test, *settings.assumed_noise), "assumed"
    data, wts = None, weights(floor_test)
    if scores is not None and wts is not None:
        # the test's own statistics (its stage-1 scores first), made while the first draws run
        data = functools.cache(lambda: lr_statistics(pm, floor_test, np.zeros(pm.n_params), scores(), wts))
        meanwhile = _then(meanwhile, data)
    weighting = settings.weighting
    if weighting == "auto":
        weighting = "std" if test.shape_std is not None else "guyan"
    p0 = np.zeros(pm.n_params)
    floor = loc.noise_floor(floor_test, p0, settings.r_at(0), weighting=weighting, meanwhile=meanwhile, data=data)
    if floor is not None:
        if floor.test.tests_data:
            loc.gate = LikelihoodGate(pm, floor, floor_test, wts, settings.bounds)
        say(floor.test.progress_text(floor, stated, settings.noise_floor_draws, data))
    return floor


def _correct(loc, form, plan, r, settings, ipopt_options, t, say):
    """The stage's correction through ``form.correct``: (p after, the Correction).
    A failed solve or non-finite parameters raise ``SolverError``."""
    from formulations import failure_hint

    pm, test = loc.pm, loc.test
    w = loc.working(plan.active, plan.refs)
    act_w = w.indices(plan.active)
    q0 = w.p(plan.p_start)
    # the stage's localization, unless the working model changed (a spring released)
    same = plan.L.U.shape[0] == w.model.n_dofs
    L = plan.L if same else loc.localize(plan.p_start, plan.active, plan.refs, r, G=plan.L.G)
    bounds = w.bounds(settings.bounds)[act_w]
    sol = form.correct(w.model, test, act_w, q0, r, bounds, L=L,
                       ipopt_options=ipopt_options, near_solution=plan.near_solution, scale=plan.L.objective)
    st = sol.stats
    values = (1 + np.asarray(sol.p_active, float)) * w.ref[act_w] - 1
    say(f"  {form.name}: {st.status}, {st.iterations} iterations, {st.seconds:.2f} s; "
        + ", ".join(f"{pm.parameters[j].key}: {_value_text(pm.parameters[j], 1 + v)}"
                    for j, v in zip(plan.active, values)))
    if not st.success:
        raise SolverError(f"stage {t + 1}: the correction ({form.name}) failed after {st.iterations} iterations: "
                          f"{failure_hint(st.status)}; no finding is drawn from it", st.status)
    if not np.all(np.isfinite(values)):
        raise SolverError(f"stage {t + 1}: the correction ({form.name}) returned non-finite parameters: "
                          f"{failure_hint('Invalid_Number_Detected')}", st.status)
    q = q0.copy()
    q[act_w] = sol.within(bounds)
    return w.full(q, plan.p_start), sol


def _judge(loc, L, fit, p, active, plan, r, need, n_fe, t, say):
    """Relocalize after stage t's correction and judge it (``acceptance.judge``): (localization,
    fit, why it is rejected or None).  What the selection expects of it: the stage objective
    E^2 at the stage's measurement norm removed at the correction's start ``plan.p_start``,
    and never less than ``need``."""
    refs = plan.refs
    bar = min(max(need, _expected_removal(loc, L, plan, r)), 1.0)
    L1 = loc.localize(p, active, refs, r)
    same_norm = loc.localize(p, active, refs, r, G=L.G)
    w = loc.working(active, refs)
    fit1 = Fit.of(loc.test, w.model.modes(n_fe, p=w.p(p)), L1.sensor_idx, f"stage {t + 1}: the corrected model")
    removal, why = judge(L, L1, same_norm, fit, fit1, bar, frequency_std(loc.test, loc.settings.assumed_noise))
    say(f"  check: E^2 {L.objective:.4g} -> {same_norm.objective:.4g} ({100 * removal:.1f}% removed, "
        f"{100 * bar:.1f}% selected for); eps^q {L.eps:.4g} -> {L1.eps:.4g}; largest frequency error "
        f"{fit.max_error:.3g}% -> {fit1.max_error:.3g}%; lowest MAC {fit.min_mac:.4f} -> {fit1.min_mac:.4f}")
    return L1, fit1, why


def _expected_removal(loc, L, plan, r):
    """The share of the stage's E^2 removed at the correction's start: a single greedy pick's
    exact score (the screeners' closed form of that very localization), else relocalized."""
    if len(plan.picked) == 1 and plan.scores and not plan.near_solution and np.isfinite(plan.picked[0].removal):
        return float(plan.picked[0].removal)
    start = loc.localize(plan.p_start, plan.active, plan.refs, r, G=L.G)
    return 1.0 - start.objective / L.objective


@dataclass
class _Loop:
    """The state of the staged loop: parameters, their working model, the stages so far."""

    p: np.ndarray
    fit: Fit
    active: tuple = ()
    refs: dict = field(default_factory=dict)
    stages: list = field(default_factory=list)
    ahead: object = None  # the localization at p (at the r it was made with), or None

    def localization(self, loc, r):
        L, self.ahead = self.ahead, None
        return L if L is not None and L.r == r else loc.localize(self.p, self.active, self.refs, r)

    def halt(self, t, r, L, scores=()):
        """Record a stage that corrects nothing."""
        self.stages.append(Stage(t + 1, r, L, tuple(scores), (), self.active, self.p.copy(), self.p.copy(), None,
                                 float("nan"), float("nan")))


def _stages(loc, form, run, need, ipopt_options, n_fe, say, floor=None):
    """The staged cycle on ``run`` (a ``_Loop``, advanced in place); returns the stop reason.
    ``need``: the share a stage's candidate must remove (``floor_test`` "size": instead
    ``floor.need`` at the stage's eps^q)."""
    settings, pm = loc.settings, loc.pm
    eps_tol = settings.eps_tol
    for t in range(settings.max_stages):
        r = settings.r_at(t)
        L = run.localization(loc, r)
        if floor is not None and np.isfinite(L.eps):
            need = floor.test.stage_need(floor, L.eps, need, settings.min_gain, settings.floor_test)
        say(f"stage {t + 1}: r = {r:g}, eps^q = {L.eps:.4g} (localization {L.seconds:.2f} s)")
        if not np.isfinite(L.eps):
            from formulations import failure_hint

            raise SolverError(f"stage {t + 1}: the localization gave eps^q = {L.eps}: "
                              f"{failure_hint('Invalid_Number_Detected')}", "non-finite localization")
        eps_tol = max(1e-3 * L.eps, 1e-12) if eps_tol is None else eps_tol  # exact data: round-off
        if L.eps <= eps_tol:
            run.halt(t, r, L)
            return f"eps^q = {L.eps:.3g} is below the data's accuracy ({eps_tol:.3g})"
        plan = loc.plan(L, run.p, run.active, run.refs, need, eps_tol, say)
        if plan.stop is not None:
            run.halt(t, r, L, plan.scores)
            return plan.stop
        for s in plan.picked:
            say(f"  selected {pm.parameters[s.index].text}: {s.reason}")
        p, sol = _correct(loc, form, plan, r, settings, ipopt_options, t, say)
        # a parameter the correction left unchanged explains nothing: free it no more
        dropped = [j for j in plan.active if abs(p[j]) < 1e-4 and not pm.parameters[j].hyp.is_spring]
        p[dropped] = 0.0
        active = tuple(j for j in plan.active if j not in dropped)
        L1, fit, why = _judge(loc, L, run.fit, p, active, plan, r, need, n_fe, t, say)
        stage = Stage(t + 1, r, L, plan.scores, plan.picked, active, run.p.copy(), p.copy(), sol.stats,
                      sol.equilibrium_residual, sol.orthogonality_residual)
        if why is not None:
            names = ", ".join(pm.parameters[s.index].text for s in plan.picked) or "no new parameter"
            run.stages.append(dataclasses.replace(stage, p_after=run.p.copy(), rejected=why))
            return f"stage {t + 1}'s correction (freeing {names}) was rejected and reverted: {why}"
        run.stages.append(stage)
        run.p, run.active, run.refs, run.fit, run.ahead = p, active, plan.refs, fit, L1
    return f"reached max_stages = {settings.max_stages}"


def update(model, test: TestData, strategy: Staged | None = None, candidates=None, progress=None,
           ipopt_options: dict | None = None, formulation=None, noise_floor_draws: int | None = None,
           noise: tuple | None = None) -> UpdateResult:
    """Update ``model`` (Frame2D or ParametricModel) from ``test`` (TestData).

    Every correction must beat the noise test at ``strategy.level`` (default 1 %, the rule
    of ``diagnose``) in the test's stated std; when the test states none, ``noise`` =
    (frequency, shape) relative std is assumed (default ``settings.DEFAULT_NOISE``, 0.5 % and
    3 %, and the progress says so; (0, 0) treats the data as exact: every stage is kept
    that removes ``min_gain`` of the CRE).  The noise draws are seeded from the model and the
    test (``data.draws.data_seed``) unless ``strategy.seed`` is given; the seed is in the
    result's settings.

    Returns an ``UpdateResult``; ``result.summary()`` is the readable report
    and ``result.to_dict()`` the JSON report.  ``progress``: a callable
    receiving one line per step (e.g. ``print``).  ``formulation``: None (the
    registry's default, ``cre_joint``), a registered name or a formulation
    object (``formulations.resolve``); it corrects every stage.
    ``noise_floor_draws`` overrides ``strategy.noise_floor_draws`` (0: no noise floor).
    Test data that are not internally consistent raise ``InputError``
    (``testdata.check_modes``, ``check_order``); a test that does not belong to
    the model (``testdata.mismatch``) is fitted not at all and says so in
    ``stop_reason`` and ``mismatch``; a failed correction raises ``SolverError``.
    """
    from formulations import resolve
    from formulations.casadi_tools import check_ipopt_options

    t_start = time.perf_counter()
    check_ipopt_options(ipopt_options)
    settings = _settings(strategy, test, noise_floor_draws)
    pm = _as_parametric(model, candidates)
    form = resolve(formulation)
    say = progress or (lambda s: None)
    settings = _noise_settings(settings, pm, test, noise, say)
    loc = Localizer(pm, test, settings, form)
    _check_mass(pm, test)
    check_modes(test)
    w0 = loc.working((), {})
    idx_w0 = w0.model.sensor_index(test.sensors, test.source)
    initial_modes = covering_modes(w0.model, test)
    n_fe = len(initial_modes.lam)  # the model modes the pairing looks at, from here on
    fit = Fit.of(test, initial_modes, idx_w0, "the initial model")
    initial_pairing = pair_test(test, initial_modes, idx_w0, warn=True)
    # the shapes' own order, by MAC alone: frequencies given to the wrong shapes, or a test of
    # another structure (frequencies far from the model's), are told by the shapes
    by_shape = pair_modes(test.shapes, initial_modes.phi[idx_w0, :], warn=False)
    check_order(test, by_shape)
    run = _Loop(p=np.zeros(pm.n_params), fit=fit)
    why = mismatch(test, initial_modes.freq[by_shape.fe], by_shape)
    if why is not None:
        say(why)
        run.halt(0, settings.r_at(0), loc.localize(run.p, (), {}, settings.r_at(0)))
        floor, stop = None, why
    else:
        sc = None
        if settings.noise_test.tests_data:  # the test's own statistics at stage 1, for the sequential draws
            run.ahead = loc.localize(run.p, (), {}, settings.r_at(0))
            ahead, p0 = run.ahead, run.p.copy()

            def sc():
                return loc.score(ahead, p0, (), {})
        floor = _noise_floor(loc, pm, test, settings, say, meanwhile=_prebuild(form, w0, test, settings,
                                                                             ipopt_options), scores=sc)
        need = settings.min_gain if floor is None else max(settings.min_gain, floor.removal)
        stop = _stages(loc, form, run, need, ipopt_options, n_fe, say, floor)
        if loc.gate is not None and run.active:  # the estimate the stated noise supports best
            run.p, c0, c1 = loc.gate.ml_fit(run.p, run.active, run.refs)
            run.ahead = None
            say(f"maximum-likelihood refinement under the stated noise: chi2 {c0:.4g} -> {c1:.4g}; "
                + ", ".join(f"{pm.parameters[j].key}: {_value_text(pm.parameters[j], 1 + run.p[j])}"
                            for j in run.active))
            bk = loc.gate.backward(run.p, run.active, run.refs, settings.level)  # what the final fit needs
            if bk.dropped:
                say(f"not needed by the final fit (backward test at level {settings.level:g}): "
                    + ", ".join(pm.parameters[d.index].text for d in bk.dropped) + "; set back to the model's")
                run.p, run.active, run.refs = np.array(bk.p, float), tuple(bk.active), dict(bk.refs)
    return _result(loc, form, run, floor, stop, n_fe, initial_modes, initial_pairing, idx_w0, t_start, say,
                   mismatch=why)


def _result(loc, form, run, floor, stop, n_fe, initial_modes, initial_pairing, idx_w0, t_start, say,
            mismatch=None):
    pm, test, settings = loc.pm, loc.test, loc.settings
    stages, p, active, refs = run.stages, run.p, run.active, run.refs
    final = loc.localize(p, active, refs, stages[-1].r if stages else settings.r_at(0))
    wf = loc.working(active, refs)
    updated_modes = wf.model.modes(n_fe, p=wf.p(p))
    updated_pairing = pair_test(test, updated_modes, final.sensor_idx)
    say(f"final eps^q = {final.eps:.4g} ({stop})")
    rows, scale = (), float("nan")
    sd_test = loc.gate.test if loc.gate is not None else test
    sd = stds(sd_test)
    if sd is not None and mismatch is None:
        rows, scale = mode_consistency(wf.model, sd_test, wf.p(p), sd, n_params=len(active), level=settings.level)
        left = beyond_text(rows)
        if left:
            say(f"beyond the stated std at the stop: {left}")
    return UpdateResult(model=pm, test=test, settings=settings, stages=tuple(stages), p=p, final=final,
                        initial_modes=initial_modes, updated_modes=updated_modes,
                        initial_pairing=initial_pairing, updated_pairing=updated_pairing,
                        noise_floor=floor, stop_reason=stop, seconds=time.perf_counter() - t_start,
                        initial_sensor_idx=idx_w0, active=tuple(active), refs=dict(refs), formulation=form.name,
                        selection=loc.selection, mismatch=mismatch, mode_consistency=tuple(rows),
                        noise_scale=scale)


def _value_text(par, factor):
    if par.hyp.is_factor:
        return f"x{factor:.4f}"
    return f"{par.value(factor - 1.0):.4g} {par.unit}"
