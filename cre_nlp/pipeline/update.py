"""The staged update: localize -> select -> correct -> relocalize.

Each stage (paper, "Updating Finite Element Models"):
1. localization at the current parameters (eqs. 10-16) with the stage's r;
2. selection (``cre_nlp.pipeline.stage``): greedy (every candidate scored by the
   CRE it would remove if freed alone) or sparse (one L1 joint fit of all
   candidates in the eliminated CRE);
3. correction: ``formulation.correct`` of a registered formulation
   (``formulations``; default the joint CasADi/IPOPT NLP over (u_i, v_i, p),
   ``cre_joint``) with every parameter selected so far free;
4. relocalize and judge the stage (``_judge``): its correction is kept only if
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
import warnings
from dataclasses import dataclass, field

import numpy as np

from cre_nlp.errors import InputError, SolverError
from cre_nlp.localize.error_map import check_r
from cre_nlp.pipeline.stage import SELECTIONS, Localizer
from cre_nlp.decide.likelihood import statistics as lr_statistics
from cre_nlp.decide.likelihood import weights
from cre_nlp.decide.noise import LEVEL, NoiseFloor, draws_for, with_relative_std
from cre_nlp.data.testdata import (PairingWarning, TestData, check_modes, check_order, covering_modes, mac, mismatch, pair_modes)
from cre_nlp.decide.uncertainty import beyond_text, mode_consistency, stds

#: A stage's correction is kept only if the share of the stage objective E^2 it removes (at
#: the stage's measurement norm, as the selection scored it) is at least this fraction of
#: what the selection expects of the stage: the share removed at the correction's start (the
#: picks at their best factors alone, or the sparse refit), and never less than the
#: selection's bar (``min_gain``, or what the best candidate removes from noise alone).  The
#: correction starts there, so it removes at least as much, up to what the selection ignores
#: (the orthogonality constraints, the solver's tolerance): measured on the hidden-effect
#: benchmarks (cantilever and portal, exact and 0.5 % / 3 % noise) the removal was 1.00 to
#: 1.02 times the greedy pick's score.  A correction far below it is not the one that was
#: selected (a solve that stopped early or on a wrong optimum).
KEEP_SHARE = 0.9
#: ... and if the largest paired |frequency error| grows by no more than the largest of
#: FREQUENCY_SLACK percentage points, 3 frequency std (stated or assumed) and FREQUENCY_GROWTH
#: of its value (on the same benchmarks no kept stage raised it)
FREQUENCY_SLACK = 1.0
FREQUENCY_GROWTH = 0.1
#: ... and if eps^q does not rise by more than this share of its value.  eps^q is not the
#: objective the correction minimizes (E^2 also weighs the measured residuals): on noisy data
#: a right correction may raise it a little, e.g. +1.6 % for the cantilever's I_8 x 2 found at
#: 2.62 (0.5 % / 3 % noise, seed 26), while removing most of the stage objective
EPS_SLACK = 0.05
#: ... and if the lowest paired MAC falls by no more than this (the largest fall measured on
#: the same benchmarks was 0.013, portal with two effects, its first stage)
MAC_SLACK = 0.05


@dataclass(frozen=True)
class Staged:
    """Settings of the staged strategy.

    ``r``: confidence per stage (the last value repeats); None picks 0.1
    (the paper's value, with the Guyan norm) for data without stated
    std, and 0.5 (the paper's "current value") with std weighting, where the
    measurement norm already carries the noise level; ``max_stages``;
    ``max_per_stage``: parameters added per stage; ``min_gain``: a candidate
    must remove at least this share of the stage's objective (on noisy data,
    also more than the best candidate removes from noise alone, see
    ``noise_floor``); ``eps_tol``: stop when eps^q is below it (None: 1e-3
    times the initial eps^q, i.e. 99.9999% of E^2 explained, the accuracy the
    NLP tolerance supports); ``bounds``: factor bounds
    (1 + p) of every parameter; ``screen``: how many candidates get the exact
    1-D removal score (the others are ranked by the map and the gradient);
    ``weighting``: the norm on measured DOFs, "auto" (shape std if the test
    states it, else the Guyan stiffness), "guyan" or "std"; ``selection``:
    "auto", "greedy" or "sparse" (``cre_nlp.pipeline.stage``).
    """

    r: tuple | float | None = None
    max_stages: int = 6
    max_per_stage: int = 1
    min_gain: float = 0.05
    eps_tol: float | None = None
    bounds: tuple = (0.05, 10.0)
    screen: int = 80
    noise_floor_draws: int = 8
    seed: int = 0
    weighting: str = "auto"
    assumed_noise: tuple | None = None  # (frequency, shape) relative std for the noise floor of data without std
    # noise threshold from the draws: "max" (largest draw), "z99" (see noise.upper) or "level":
    # exact Monte Carlo tests at ``level`` of eps^q and of the size of the CRE a candidate
    # removes (noise.NoiseFloor; noise_floor_draws is then the most drawn, at least
    # noise.draws_for(level / 2))
    floor_rule: str = "max"
    level: float = LEVEL
    # the noise test of a stage: "share" (the share of the stage's CRE removed must beat the
    # noise's) or "size" (the size of the CRE removed must: NoiseFloor.need)
    floor_test: str = "share"
    # "greedy": conditional one-at-a-time picks; "sparse": one L1 joint fit of all candidates in
    # the eliminated form, then the correction on its support; "auto": see pipeline.stage.resolve_selection
    selection: str = "auto"

    def __post_init__(self):
        if self.r is None:
            object.__setattr__(self, "r", None)
        else:
            r = (self.r,) if isinstance(self.r, (int, float)) else tuple(self.r)
            self._check_r(r)
            object.__setattr__(self, "r", r)
        lo, hi = self.bounds
        if not (0 < lo < 1 < hi):
            raise InputError(f"Staged: factor bounds must satisfy 0 < low < 1 < high, got {self.bounds}")
        if self.max_stages < 1 or self.max_per_stage < 1:
            raise InputError("Staged: max_stages and max_per_stage must be >= 1")
        if self.selection not in SELECTIONS:
            raise InputError(f"Staged: selection must be one of {', '.join(SELECTIONS)}, got {self.selection!r}")
        if self.floor_test not in ("share", "size"):
            raise InputError(f"Staged: floor_test must be 'share' or 'size', got {self.floor_test!r}")
        if self.floor_rule not in ("max", "z99", "level"):
            raise InputError(f"Staged: floor_rule must be 'max', 'z99' or 'level', got {self.floor_rule!r}")
        if not (isinstance(self.level, (int, float)) and 0 < self.level < 0.5):
            raise InputError(f"Staged: level must be a probability between 0 and 0.5, got {self.level!r}")
        if self.floor_rule == "level" and 0 < self.noise_floor_draws < draws_for(self.level / 2):
            raise InputError(f"Staged: the noise test at level {self.level:g} needs noise_floor_draws >= "
                             f"{draws_for(self.level / 2)} (two tests at {self.level / 2:g}), got {self.noise_floor_draws}")
        if self.weighting not in ("auto", "guyan", "std"):
            raise InputError(f"Staged: weighting must be 'auto', 'guyan' or 'std', got {self.weighting!r}")

    @staticmethod
    def _check_r(r):
        if not r:
            raise InputError("Staged: r needs at least one value")
        for v in r:
            check_r(v)

    def resolved(self, test):
        """These settings with r = None replaced by the default for ``test``."""
        if self.r is not None:
            return self
        uses_std = self.weighting == "std" or (self.weighting == "auto" and test.shape_std is not None)
        return dataclasses.replace(self, r=(0.5,) if uses_std else (0.1,))

    def r_at(self, stage):
        if self.r is None:
            raise InputError("Staged.r is unresolved; call resolved(test) first")
        return self.r[min(stage, len(self.r) - 1)]


@dataclass(frozen=True)
class Stage:
    number: int
    r: float
    localization: object
    scores: tuple  # Selection records of the screened candidates, best first
    selected: tuple  # Selection records
    active: tuple  # parameter indices free in this stage's correction
    p_before: np.ndarray
    p_after: np.ndarray
    solver: object  # formulations.Stats or None
    equilibrium_residual: float
    orthogonality_residual: float
    rejected: str | None = None  # why the correction was reverted (then p_after is p_before), or None


@dataclass(frozen=True)
class UpdateResult:
    model: object  # ParametricModel
    test: TestData
    settings: Staged
    stages: tuple
    p: np.ndarray
    final: object  # Localization at the final parameters (last stage's r)
    initial_modes: object
    updated_modes: object
    initial_pairing: object
    updated_pairing: object
    noise_floor: NoiseFloor | None
    stop_reason: str
    seconds: float
    initial_sensor_idx: np.ndarray | None = None  # sensors in initial_modes (None: final.sensor_idx)
    active: tuple = ()  # parameters free in the last correction
    refs: dict = field(default_factory=dict)  # spring nominals of the last working model (localize.working)
    formulation: str = "cre_joint"
    selection: str = "greedy"  # the selection the stages ran ("auto" resolved)
    mismatch: str | None = None  # why the test does not belong to the model (nothing fitted), or None
    #: per test mode, the updated model's residuals in the stated (or assumed) std
    #: (``uncertainty.mode_consistency``: freq_z, shape_chi2, dof, shape_ratio, p_value, beyond); () without std
    mode_consistency: tuple = ()
    noise_scale: float = float("nan")  # sqrt(chi2 / degrees of freedom) of those residuals

    # ------------------------------------------------------------ numbers
    @property
    def global_error_initial(self):
        return self.stages[0].localization.eps if self.stages else self.final.eps

    @property
    def global_error_final(self):
        return self.final.eps

    def frequencies(self):
        f_init = self.initial_modes.freq[self.initial_pairing.fe]
        f_upd = self.updated_modes.freq[self.updated_pairing.fe]
        return self.test.freq, f_init, f_upd

    def corrections(self):
        """Parameters changed by the update: list of (index, key, factor)."""
        out = []
        for j in self.changed():
            out.append((int(j), self.model.parameters[j].key, 1.0 + float(self.p[j])))
        return out

    def changed(self):
        """Indices of the parameters the update moved."""
        return [int(j) for j in np.flatnonzero(self.p)]

    def working(self, free=None):
        """The working model of the final parameters with ``free`` (default: the changed ones) free."""
        from cre_nlp.localize.working import working

        free = self.changed() if free is None else list(free)
        refs = {j: self.refs.get(j, 1.0 + float(self.p[j])) for j in free if self.model.parameters[j].hyp.is_spring}
        return working(self.model, free, refs)

    def findings(self, threshold=0.01):
        """Corrections in words: element/substructure factors that moved by more
        than ``threshold`` (relative), and every model extension the update took."""
        out = []
        for j, key, fac in self.corrections():
            par = self.model.parameters[j]
            if par.hyp.is_factor:
                if abs(fac - 1.0) < threshold:
                    continue
                out.append({**par.describe(), "factor": fac, "text": f"{par.text} is {fac:.2f} times the model's"})
            else:
                out.append({**par.describe(), "value": par.value(self.p[j]), "unit": par.unit,
                            "text": par.sentence(self.p[j])})
        return out

    def summary(self):
        from cre_nlp.report.text import summary_text
        return summary_text(self)

    def to_dict(self):
        from cre_nlp.report.text import result_dict
        return result_dict(self)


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
    ``scores``: a function giving the test's stage-1 candidates, for rule "level"
    (``decide.likelihood``)."""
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
    if floor is not None and floor.rule == "level":
        loc.gate = (floor, floor_test, wts)
        chi2, lr = data()
        say(f"noise test at level {settings.level:g} ({len(floor.eps_draws)} of at most {settings.noise_floor_draws} "
            f"draws of the {stated} noise on the nominal model): the model's chi2 = {chi2:.4g}, p = "
            f"{floor.p_model:.3g}; the best candidates' likelihood ratio {lr:.4g}, p = {floor.p_lr(lr):.3g}")
    elif floor is not None:
        say(f"noise floor ({settings.noise_floor_draws} draws of the {stated} noise on the nominal model): "
            f"eps^q = {floor.eps:.3g}; the best single parameter removes up to {100 * floor.removal:.1f}% "
            f"from noise alone")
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


@dataclass(frozen=True)
class Fit:
    """How the model at some parameters fits the test: the largest paired |frequency
    error| (%) and the lowest paired MAC."""

    max_error: float
    min_mac: float

    @classmethod
    def of(cls, test, modes, sensor_idx, what):
        """The fit of ``modes`` (``what`` names them in a ``SolverError`` if non-finite)."""
        f, phi = modes.freq, modes.phi[sensor_idx, :]
        if not (np.all(np.isfinite(f)) and np.all(np.isfinite(phi))):
            from formulations import failure_hint

            raise SolverError(f"{what}: non-finite frequencies or shapes: {failure_hint('Invalid_Number_Detected')}",
                              "non-finite modes")
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", PairingWarning)
            pr = pair_modes(test.shapes, phi, warn=False)
        err = 100.0 * (f[pr.fe] - test.freq) / test.freq
        return cls(float(np.max(np.abs(err))), float(np.min(np.diag(mac(test.shapes, phi[:, pr.fe])))))

    def worse(self, after, freq_std):
        """Why ``after`` fits clearly worse than this fit (a phrase), or None."""
        slack = max(FREQUENCY_SLACK, 300.0 * freq_std, FREQUENCY_GROWTH * self.max_error)
        if after.max_error > self.max_error + slack:
            return (f"it raised the largest frequency error from {self.max_error:.3g}% to {after.max_error:.3g}% "
                    f"(by more than {slack:.2g} points)")
        if after.min_mac < self.min_mac - MAC_SLACK:
            return f"it lowered the lowest MAC from {self.min_mac:.4f} to {after.min_mac:.4f}"
        return None


def _freq_std(test, settings):
    """Relative frequency std of the data: stated, else assumed, else 0."""
    if test.freq_std is not None:
        return float(np.median(test.freq_std / test.freq))
    return float(settings.assumed_noise[0]) if settings.assumed_noise else 0.0


def _judge(loc, L, fit, p, active, plan, r, need, n_fe, t, say):
    """Relocalize after stage t's correction and judge it: (localization, fit, why it is
    rejected or None).  It must remove at least ``KEEP_SHARE`` of what the selection
    expects (the stage objective E^2 at the stage's measurement norm, removed at the
    correction's start ``plan.p_start``, and never less than ``need``), must not raise
    eps^q by more than ``EPS_SLACK`` of it, and must not make the frequency errors or the MAC clearly worse (``Fit.worse``)."""
    refs = plan.refs
    bar = min(max(need, _expected_removal(loc, L, plan, r)), 1.0)
    L1 = loc.localize(p, active, refs, r)
    same_norm = loc.localize(p, active, refs, r, G=L.G)
    w = loc.working(active, refs)
    fit1 = Fit.of(loc.test, w.model.modes(n_fe, p=w.p(p)), L1.sensor_idx, f"stage {t + 1}: the corrected model")
    removal = 1.0 - same_norm.objective / L.objective
    removal = removal if np.isfinite(removal) and np.isfinite(L1.eps) else -np.inf
    say(f"  check: E^2 {L.objective:.4g} -> {same_norm.objective:.4g} ({100 * removal:.1f}% removed, "
        f"{100 * bar:.1f}% selected for); eps^q {L.eps:.4g} -> {L1.eps:.4g}; largest frequency error "
        f"{fit.max_error:.3g}% -> {fit1.max_error:.3g}%; lowest MAC {fit.min_mac:.4f} -> {fit1.min_mac:.4f}")
    why = fit.worse(fit1, _freq_std(loc.test, loc.settings))
    if not L1.eps < L.eps * (1.0 + EPS_SLACK):
        why = f"it raised eps^q from {L.eps:.4g} to {L1.eps:.4g}"
    elif not removal >= KEEP_SHARE * bar:
        why = (f"it removed {100 * removal:.1f}% of the stage's error E^2, where the selection required "
               f"{100 * bar:.1f}% (beyond the noise; at least {100 * KEEP_SHARE:.0f}% of that must be realized)")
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
        if floor is not None and (settings.floor_test == "size" or floor.rule == "level") and np.isfinite(L.eps):
            need = min(floor.need(L.eps, settings.min_gain), 1.0)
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


def update(model, test, strategy=None, candidates=None, progress=None, ipopt_options=None, formulation=None,
           noise_floor_draws=None):
    """Update ``model`` (Frame2D or ParametricModel) from ``test`` (TestData).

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
    loc = Localizer(pm, test, settings, form)
    _check_mass(pm, test)
    check_modes(test)
    w0 = loc.working((), {})
    idx_w0 = w0.model.sensor_index(test.sensors, test.source)
    initial_modes = covering_modes(w0.model, test)
    n_fe = len(initial_modes.lam)  # the model modes the pairing looks at, from here on
    fit = Fit.of(test, initial_modes, idx_w0, "the initial model")
    initial_pairing = pair_modes(test.shapes, initial_modes.phi[idx_w0, :])
    check_order(test, initial_pairing)
    run = _Loop(p=np.zeros(pm.n_params), fit=fit)
    why = mismatch(test, initial_modes.freq[initial_pairing.fe], initial_pairing)
    if why is not None:
        say(why)
        run.halt(0, settings.r_at(0), loc.localize(run.p, (), {}, settings.r_at(0)))
        floor, stop = None, why
    else:
        sc = None
        if settings.floor_rule == "level":  # the test's own statistics at stage 1, for the sequential draws
            run.ahead = loc.localize(run.p, (), {}, settings.r_at(0))
            ahead, p0 = run.ahead, run.p.copy()

            def sc():
                return loc.score(ahead, p0, (), {})
        floor = _noise_floor(loc, pm, test, settings, say, meanwhile=_prebuild(form, w0, test, settings,
                                                                             ipopt_options), scores=sc)
        need = settings.min_gain if floor is None else max(settings.min_gain, floor.removal)
        stop = _stages(loc, form, run, need, ipopt_options, n_fe, say, floor)
        if loc.gate is not None and run.active:  # rule "level": the estimate the stated noise supports best
            run.p, c0, c1 = loc.ml_fit(run.p, run.active, run.refs)
            run.ahead = None
            say(f"maximum-likelihood refinement under the stated noise: chi2 {c0:.4g} -> {c1:.4g}; "
                + ", ".join(f"{pm.parameters[j].key}: {_value_text(pm.parameters[j], 1 + run.p[j])}"
                            for j in run.active))
    return _result(loc, form, run, floor, stop, n_fe, initial_modes, initial_pairing, idx_w0, t_start, say,
                   mismatch=why)


def _result(loc, form, run, floor, stop, n_fe, initial_modes, initial_pairing, idx_w0, t_start, say,
            mismatch=None):
    pm, test, settings = loc.pm, loc.test, loc.settings
    stages, p, active, refs = run.stages, run.p, run.active, run.refs
    final = loc.localize(p, active, refs, stages[-1].r if stages else settings.r_at(0))
    wf = loc.working(active, refs)
    updated_modes = wf.model.modes(n_fe, p=wf.p(p))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PairingWarning)
        updated_pairing = pair_modes(test.shapes, updated_modes.phi[final.sensor_idx, :], warn=False)
    say(f"final eps^q = {final.eps:.4g} ({stop})")
    rows, scale = (), float("nan")
    sd_test = loc.gate[1] if loc.gate is not None else test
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
