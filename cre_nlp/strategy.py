"""The updating strategy: localize -> select -> correct -> relocalize.

Each stage (paper, "Updating Finite Element Models"):
1. localization at the current parameters (eqs. 10-16) with the stage's r;
2. selection: every candidate parameter is scored by the CRE it would remove
   if it alone were freed (a 1-D minimization of the eliminated objective,
   eq. 16 summed over modes); the best one(s) enter the NLP.  The raw map is
   reported too, but it is fragile with 7 sensors and noisy shapes; the
   removal score uses the map's information plus the frequencies;
3. correction: the joint CasADi/IPOPT NLP over (u_i, v_i, p) with every
   parameter selected so far free (formulations.cre_joint);
4. stop when eps^q is below the data's accuracy (noise floor), when no
   candidate removes a meaningful share of the error, or after max_stages.
"""
from __future__ import annotations

import dataclasses
import time
import warnings
from dataclasses import dataclass

import numpy as np

from .errors import InputError
from .localize import check_r, localize, measurement_norm
from .screening import Screener
from .testdata import PairingWarning, TestData, pair_modes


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
    states it, else the Guyan stiffness), "guyan" or "std".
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
    floor_rule: str = "max"  # noise threshold from the draws: "max" (largest draw) or "z99" (see _upper)
    # "greedy": the conditional one-at-a-time picks below; "sparse": one L1 joint fit of all
    # candidates in the eliminated form, then the joint NLP on its support (cre_nlp/selection.py)
    selection: str = "greedy"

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
        if self.selection not in ("greedy", "sparse"):
            raise InputError(f"Staged: selection must be 'greedy' or 'sparse', got {self.selection!r}")
        if self.floor_rule not in ("max", "z99"):
            raise InputError(f"Staged: floor_rule must be 'max' or 'z99', got {self.floor_rule!r}")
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
class Selection:
    index: int
    key: tuple
    removal: float  # share of the stage objective removed when freed alone
    factor_alone: float  # its best factor when freed alone
    zone_rank: int  # rank (1 = worst) of its zone in the eps^q(s) map
    zone_share: float  # eps^q(s)^2 / (eps^q)^2 of its zone
    reason: str
    value_alone: float = float("nan")  # physical value at factor_alone (factor, kg, N/m, N m/rad)


@dataclass(frozen=True)
class Stage:
    number: int
    r: float
    localization: object
    scores: tuple  # Selection-like records of the screened candidates, best first
    selected: tuple  # Selection records
    active: tuple  # parameter indices free in this stage's NLP
    p_before: np.ndarray
    p_after: np.ndarray
    solver: object  # SolverStats or None
    equilibrium_residual: float
    orthogonality_residual: float


@dataclass(frozen=True)
class Working:
    """The model the data are compared with: ``pm`` with its rigid spring
    extensions (those not freed) tied exactly rigid (``ParametricModel.tied``).
    ``keep_p``/``keep_d``: its parameters / DOFs in ``pm``'s numbering."""

    model: object
    keep_p: np.ndarray
    keep_d: np.ndarray
    rigid: tuple

    def p(self, p):
        return np.asarray(p, float)[self.keep_p]

    def index(self, j):
        return int(np.searchsorted(self.keep_p, j))


def working(pm, active=()):
    rigid = tuple(pm.rigid_extensions(exclude=active))
    key = ("working", rigid)
    w = pm._cache.get(key)
    if w is None:
        pw, kp, kd = pm.tied(rigid)
        w = Working(pw, kp, kd, rigid)
        pm._cache[key] = w
    return w


def localize_working(pm, test, r, p, active=(), G=None, weighting="auto", method="auto"):
    """Localization on the working model (rigid extensions tied); U, V on its DOFs."""
    w = working(pm, active)
    idx = w.model.sensor_index(test.sensors, test.source)
    return localize(w.model, test, r=r, p=w.p(p), sensor_idx=idx, G=G, weighting=weighting, method=method)


def select_candidates(pm, test, L, p, active, settings, lam):
    """Score candidates by the CRE removed if freed alone; best first.

    ``L``: the localization at ``p`` on the working model (``localize_working``).
    Spring extensions still rigid are screened one by one, each in the model
    where only it is released (a stiff nominal spring would swamp the
    Woodbury update's precision); everything else in one pass.
    """
    w = working(pm, active)
    if L.U.shape[0] != w.model.n_dofs:
        raise ValueError("select_candidates: L must be localized on the working model (use localize_working)")
    if w.model is pm:
        return _select_plain(pm, test, L, p, active, settings, lam)
    pos = {int(j): k for k, j in enumerate(w.keep_p)}
    scores = _select_plain(w.model, test, L, w.p(p), [pos[j] for j in active if j in pos], settings, lam)
    scores = [dataclasses.replace(s, index=int(w.keep_p[s.index])) for s in scores]
    scores += _screen_springs(pm, test, L, p, active, settings)
    scores.sort(key=lambda s: -s.removal)
    return scores


#: a released spring is screened from this factor of its rigid nominal (then up to 1e6 x it)
SPRING_SCREEN_REF = 1e-6


def _screen_springs(pm, test, L, p, active, settings):
    """Selection records of the rigid spring extensions, each screened in its own model."""
    w = working(pm, active)
    zone_rank = np.empty(len(L.zone_names), dtype=int)
    zone_rank[L.ranking()] = np.arange(1, len(L.zone_names) + 1)
    share = L.zone_eps**2 / max(L.eps**2, 1e-300)
    zidx = {nm: k for k, nm in enumerate(L.zone_names)}
    c = L.r / (1 - L.r)
    e2_w = float(sum(c * (L.G @ L.um[:, i]) @ (L.um[:, i] - L.U[L.sensor_idx, i]) for i in range(test.n_modes)))
    rigid = list(w.rigid)
    if len(rigid) > settings.screen // 2:  # narrow by the map: springs next to the worst zones
        rigid = sorted(rigid, key=lambda j: zone_rank[zidx[pm.parameters[j].zone]]
                       if pm.parameters[j].zone in zidx else 10**9)[: settings.screen // 2]
    out = []
    for j in rigid:
        key = ("spring-model", w.rigid, j)
        cached = pm._cache.get(key)
        if cached is None:  # the working model with spring j alone released, at SPRING_SCREEN_REF x rigid
            others = [k for k in w.rigid if k != j]
            pj, kp, _ = pm.tied(others)
            jj = int(np.searchsorted(kp, j))
            q0 = np.zeros(pj.n_params)
            q0[jj] = SPRING_SCREEN_REF - 1.0
            pj, _ = pj.rebased(q0, [jj])
            cached = pm._cache[key] = (pj, kp, jj)
        pj, kp, jj = cached
        q = p[kp].copy()
        q[jj] = 0.0
        idx = pj.sensor_index(test.sensors, test.source)
        Lj = localize(pj, test, r=L.r, p=q, sensor_idx=idx, G=L.G)
        scr = Screener(pj, test, Lj, q)
        lo, hi = pj.parameters[jj].bounds
        rem_j, fac = scr.best(jj, (lo, hi))
        best_val = float(scr.base.sum()) * (1.0 - rem_j)
        removal = max(0.0, (e2_w - best_val) / e2_w) if e2_w > 0 else 0.0
        z = zidx.get(pm.parameters[j].zone, -1)
        out.append(Selection(index=j, key=pm.parameters[j].key, removal=removal,
                             factor_alone=fac * SPRING_SCREEN_REF,
                             zone_rank=int(zone_rank[z]) if z >= 0 else -1,
                             zone_share=float(share[z]) if z >= 0 else 0.0, reason="",
                             value_alone=pm.parameters[j].value(fac * SPRING_SCREEN_REF - 1.0)))
    return out


def _select_plain(pm, test, L, p, active, settings, lam):
    zone_rank = np.empty(len(L.zone_names), dtype=int)
    zone_rank[L.ranking()] = np.arange(1, len(L.zone_names) + 1)
    eps2 = max(L.eps**2, 1e-300)
    share = L.zone_eps**2 / eps2
    pz = pm.param_zones()
    cand = [j for j in range(pm.n_params) if j not in active]
    if len(cand) > settings.screen:
        # pre-rank by the map and by the first-order gain g_j^2 (cheap, all at once)
        W = L.U - L.V
        tk, tm = pm.triplets("K"), pm.triplets("M")
        g = tk.quad(W, W) + 2 * tk.quad(W, L.V)
        if tm.vals.size:
            g = g - 2 * tm.quad(W, L.U) * lam[None, :]
        g = np.abs(g.sum(axis=1))
        by_g = sorted(cand, key=lambda j: -g[j])[: settings.screen // 2]
        by_map = sorted(cand, key=lambda j: zone_rank[pz[j]] if pz[j] >= 0 else 10**9)[: settings.screen // 2]
        cand = list(dict.fromkeys(by_g + by_map))
    scr = Screener(pm, test, L, p)
    fb = pm.factor_bounds(settings.bounds)
    scores = []
    for j in cand:
        rem, fac = scr.best(j, tuple(fb[j]))
        z = pz[j]
        scores.append(Selection(index=j, key=pm.parameters[j].key, removal=rem, factor_alone=fac,
                                zone_rank=int(zone_rank[z]) if z >= 0 else -1,
                                zone_share=float(share[z]) if z >= 0 else 0.0, reason="",
                                value_alone=pm.parameters[j].value(fac - 1.0)))
    scores.sort(key=lambda s: -s.removal)
    return scores


def _reason(s, n_screened, par=None):
    where = (f"its zone ranks {s.zone_rank} in the error map with {100 * s.zone_share:.1f}% of eps^2"
             if s.zone_rank > 0 else "its zone is not in the error map")
    best = (f"best factor {s.factor_alone:.3f}" if par is None or par.kind in ("element", "substructure")
            else f"best value {s.value_alone:.3g} {par.unit}")
    return (f"freeing it alone removes {100 * s.removal:.1f}% of the stage's CRE ({best}), "
            f"best of {n_screened} candidates; {where}")


@dataclass(frozen=True)
class NoiseFloor:
    """What the stated measurement noise alone produces on the (exact) model.

    ``eps``: median eps^q over the draws; ``removal``: the share of the CRE
    that the best single candidate removes from pure noise -- the largest
    draw (rule "max", ``update``'s default) or mean + 2.33 std, not below it
    (rule "z99", ``diagnose``'s) -- the threshold a real finding must beat.
    """

    eps: float
    eps_draws: tuple
    removal: float
    removal_draws: tuple
    rule: str = "max"

    @property
    def eps_threshold(self):
        """eps^q that noise alone exceeds rarely (by ``rule``, see ``_upper``)."""
        return _upper(self.eps_draws, self.rule)


def with_relative_std(test, freq_rel, shape_rel):
    """``test`` with stated std: ``freq_rel`` x frequency, ``shape_rel`` x |shape component|."""
    return TestData(test.sensors, test.freq, test.shapes, freq_std=freq_rel * np.abs(test.freq),
                    shape_std=shape_rel * np.abs(test.shapes), source=test.source)


def noise_floor(pm, test, r, p, draws=8, seed=0, idx=None, G=None, settings=None, active=(), weighting=None):
    """Monte Carlo null: the model's own modes (paired to the test) at the
    sensors, perturbed with the test's frequency_std / shape_std, localized and
    screened like real data.  None if the test states no standard deviations.
    """
    if test.freq_std is None and test.shape_std is None:
        return None
    full, p_full = pm, np.asarray(p, float)
    w = working(pm, active)
    if w.model is not pm:  # compare with the working model (rigid extensions tied)
        pm, p, idx, G = w.model, w.p(p), None, None
    idx = pm.sensor_index(test.sensors, test.source) if idx is None else idx
    n_mass = int(np.count_nonzero(abs(pm.M0).sum(axis=0)))
    modes = pm.modes(min(test.n_modes + 4, n_mass), p=p)
    pr = pair_modes(test.shapes, modes.phi[idx, :], warn=False)
    f_model = modes.freq[pr.fe]
    s_model = modes.phi[np.ix_(idx, pr.fe)]
    rel_f = np.zeros(test.n_modes) if test.freq_std is None else test.freq_std / test.freq
    if test.shape_std is None:
        sd = np.zeros_like(test.shapes)
    else:  # the stated std in the model's shape units
        sd = test.shape_std * (np.linalg.norm(s_model, axis=0) / np.linalg.norm(test.shapes, axis=0))[None, :]
    rng = np.random.default_rng(seed)
    eps, rem = [], []
    for _ in range(draws):
        f = f_model * (1 + rel_f * rng.standard_normal(test.n_modes))
        s = s_model + sd * rng.standard_normal(s_model.shape)
        t = TestData(test.sensors, f, s, freq_std=test.freq_std, shape_std=sd, source="noise-floor draw")
        L = localize(pm, t, r=r, p=p, sensor_idx=idx, G=G, weighting=weighting or "auto")
        eps.append(L.eps)
        if settings is not None:
            sc = select_candidates(full, t, L, p_full, list(active), settings, t.lam)
            rem.append(sc[0].removal if sc else 0.0)
    rule = "max" if settings is None else settings.floor_rule
    return NoiseFloor(eps=float(np.median(eps)), eps_draws=tuple(eps),
                      removal=_upper(rem, rule) if rem else float("nan"), removal_draws=tuple(rem), rule=rule)


#: one-sided normal quantile of the noise-floor thresholds (99 %)
FLOOR_QUANTILE_Z = 2.33


def _upper(draws, rule="z99"):
    """The threshold of the draws: their maximum ("max"), or ("z99") mean +
    2.33 std (the 99 % one-sided normal quantile), never below the maximum.

    The maximum of a dozen draws alone is a noisy estimate of a high quantile:
    measured on 24 null tests of the portal frame, 25 % exceeded the maximum
    of one fixed set of 12 draws."""
    d = np.asarray(draws, float)
    if d.size == 0:
        return float("nan")
    if rule == "max" or d.size < 2:
        return float(d.max())
    return float(max(d.max(), d.mean() + FLOOR_QUANTILE_Z * d.std(ddof=1)))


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
    active: tuple = ()  # parameters free in the last NLP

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
        """Indices of the parameters the update moved (a rebased spring counts even at p = 0)."""
        pars = self.model.parameters
        return [int(j) for j in range(len(pars)) if self.p[j] != 0.0 or
                (pars[j].kind in ("support_spring", "hinge_spring") and pars[j].bounds is not None
                 and pars[j].bounds[1] > 1.0)]

    def findings(self, threshold=0.01):
        """Corrections in words: element/substructure factors that moved by more
        than ``threshold`` (relative), and every model extension the update took."""
        out = []
        for j, key, fac in self.corrections():
            par = self.model.parameters[j]
            if par.kind in ("element", "substructure"):
                if abs(fac - 1.0) < threshold:
                    continue
                out.append({**par.describe(), "factor": fac, "text": f"{par.text} is {fac:.2f} times the model's"})
            else:
                out.append({**par.describe(), "value": par.value(self.p[j]), "unit": par.unit,
                            "text": par.sentence(self.p[j])})
        return out

    def summary(self):
        from .report import summary_text
        return summary_text(self)

    def to_dict(self):
        from .report import result_dict
        return result_dict(self)


def _as_parametric(model, candidates):
    if hasattr(model, "parametric"):
        return model.parametric(candidates)
    if candidates is not None:
        raise InputError("candidates can only be chosen for a Frame2D model; a ParametricModel has its own")
    return model


def update(model, test, strategy=None, candidates=None, progress=None, ipopt_options=None, formulation=None,
           noise_floor_draws=None):
    """Update ``model`` (Frame2D or ParametricModel) from ``test`` (TestData).

    Returns an ``UpdateResult``; ``result.summary()`` is the readable report
    and ``result.to_dict()`` the JSON report.  ``progress``: a callable
    receiving one line per step (e.g. ``print``).

    ``formulation``: None or "cre_joint" (default) corrects each stage with
    the joint CasADi/IPOPT NLP, one NLP per active set; any other name of the
    ``formulations`` registry (or a formulation object) corrects with its
    ``correct`` and localizes / screens with its own ``localize`` / ``select``
    when it has them (``cre_reduced``): same stages, selection and stopping
    rules.  ``noise_floor_draws`` overrides ``strategy.noise_floor_draws``
    (0: no noise floor).
    """
    from formulations.cre_joint import JointNLP

    t_start = time.perf_counter()
    settings = strategy or Staged()
    if not isinstance(settings, Staged):
        raise InputError(f"strategy must be a Staged(...) object, got {type(settings).__name__}")
    pm = _as_parametric(model, candidates)
    if not isinstance(test, TestData):
        raise InputError(f"test must be TestData, got {type(test).__name__}")
    settings = settings.resolved(test)
    if noise_floor_draws is not None:
        settings = dataclasses.replace(settings, noise_floor_draws=int(noise_floor_draws))
    form = None
    if formulation is not None and not (isinstance(formulation, str) and formulation == "cre_joint"):
        from formulations import get as _get_formulation

        form = _get_formulation(formulation) if isinstance(formulation, str) else formulation
        if settings.selection != "greedy":
            raise InputError(f"selection {settings.selection!r} runs with the cre_joint formulation only, "
                             f"not {getattr(form, 'name', form)!r}")
    own_loc = getattr(form, "localize", None)
    own_sel = getattr(form, "select", None)

    def loc_at(pm, r, p, active, G=None):
        if own_loc is None:
            return localize_working(pm, test, r, p, active, G=G, weighting=settings.weighting)
        if working(pm, active).model is not pm:
            raise InputError(f"formulation {form.name!r} localizes in its own basis and does not take "
                             f"extension hypotheses (masses, springs, hinges); use cre_joint")
        return own_loc(pm, test, r, p, pm.sensor_index(test.sensors, test.source), settings.weighting, G=G)

    def select_at(pm, L, p, active):
        if own_sel is None:
            return select_candidates(pm, test, L, p, active, settings, test.lam)
        return own_sel(pm, test, L, p, active, settings)
    say = progress or (lambda s: None)
    idx = pm.sensor_index(test.sensors, test.source)
    n_fe = min(max(test.n_modes + 4, 2 * test.n_modes), pm.n_dofs)
    n_mass = int(np.count_nonzero(abs(pm.M0).sum(axis=0)))
    n_fe = min(n_fe, n_mass)
    if n_fe < test.n_modes:
        raise InputError(f"{test.source}: {test.n_modes} measured modes but the model has only {n_mass} DOFs with mass")
    w0 = working(pm)
    idx_w0 = w0.model.sensor_index(test.sensors, test.source)
    initial_modes = w0.model.modes(n_fe)
    initial_pairing = pair_modes(test.shapes, initial_modes.phi[idx_w0, :])
    fbounds = pm.factor_bounds(settings.bounds)
    p = np.zeros(pm.n_params)
    G = measurement_norm(pm.factor_K(p), pm.n_dofs, idx, test, settings.weighting) if w0.model is pm else None
    floor_test, stated = test, "stated"
    if test.freq_std is None and test.shape_std is None and settings.assumed_noise and any(settings.assumed_noise):
        floor_test, stated = with_relative_std(test, *settings.assumed_noise), "assumed"
    weighting = settings.weighting
    if weighting == "auto":
        weighting = "std" if test.shape_std is not None else "guyan"
    floor = noise_floor(pm, floor_test, settings.r_at(0), p, settings.noise_floor_draws, settings.seed, idx, G,
                        settings, weighting=weighting)
    if floor is not None:
        say(f"noise floor ({settings.noise_floor_draws} draws of the {stated} noise on the nominal model): "
            f"eps^q = {floor.eps:.3g}; the best single parameter removes up to {100 * floor.removal:.1f}% from noise alone")
    # exact data: stop at round-off; noisy data: the removal test below decides
    eps_tol = settings.eps_tol
    active = []
    stages = []
    stop = f"reached max_stages = {settings.max_stages}"
    nlp_cache = {}
    for t in range(settings.max_stages):
        r = settings.r_at(t)
        L = loc_at(pm, r, p, active)
        say(f"stage {t + 1}: r = {r:g}, eps^q = {L.eps:.4g} (localization {L.seconds:.2f} s)")
        if eps_tol is None:
            eps_tol = max(1e-3 * L.eps, 1e-12)
        if L.eps <= eps_tol:
            stop = f"eps^q = {L.eps:.3g} is below the data's accuracy ({eps_tol:.3g})"
            stages.append(Stage(t + 1, r, L, (), (), tuple(active), p.copy(), p.copy(), None, float("nan"), float("nan")))
            break
        scores = select_at(pm, L, p, active) if settings.selection == "greedy" else []
        need = settings.min_gain if floor is None else max(settings.min_gain, floor.removal)
        # picks of one stage are conditional: each pick is set to its 1-D optimum, the model
        # relocalized and the candidates screened again, so that a parameter merely mimicking
        # one already picked is not taken as well
        picked = []
        p_try = p.copy()
        more = scores
        while more and more[0].removal >= need and len(picked) < settings.max_per_stage:
            s = more[0]
            why = _reason(s, len(more), pm.parameters[s.index])
            if picked:
                why = why.replace("of the stage's CRE", "of the CRE left once the stage's earlier picks are set")
            picked.append(Selection(**{**s.__dict__, "reason": why}))
            j = s.index
            p_try[j] = s.factor_alone - 1.0
            if pm.parameters[j].rebase and p_try[j] != 0.0:
                # springs span decades: move the nominal to the screened value so that p stays O(1)
                f = 1.0 + p_try[j]

                def conv(v, f=f, j=j):  # a p vector of the old nominal in the new one
                    v = v.copy()
                    v[j] = (1.0 + v[j]) / f - 1.0
                    return v

                pm, p_try = pm.rebased(p_try, [j])
                p = conv(p)
                stages = [dataclasses.replace(st, p_before=conv(st.p_before), p_after=conv(st.p_after))
                          for st in stages]
                fbounds = pm.factor_bounds(settings.bounds)
            if len(picked) >= settings.max_per_stage:
                break
            on = active + [q.index for q in picked]
            Lt = loc_at(pm, r, p_try, on, G=L.G)
            more = select_at(pm, Lt, p_try, on)
        sparse = None
        if settings.selection == "sparse":
            from .selection import sparse_scale, sparse_stage
            sparse = sparse_stage(pm, test, L, p, active, settings, eps_tol, say)
            picked, p_try = list(sparse.picked), sparse.p
            if sparse.proceed:
                active = [j for j in active if j not in sparse.dropped]
        if not picked and (sparse is None or not sparse.proceed):
            best = scores[0] if scores else None
            why = (f"{100 * settings.min_gain:.0f}%" if floor is None or need == settings.min_gain else
                   f"{100 * need:.1f}%, what the best candidate removes from noise alone")
            stop = ("nothing more can be explained: the best candidate "
                    + (f"({pm.parameters[best.index].text}) removes {100 * best.removal:.1f}% "
                       f"of the CRE (< {why})" if best else "set is empty"))
            if sparse is not None:
                stop = sparse.stop_reason
            stages.append(Stage(t + 1, r, L, tuple(scores), (), tuple(active), p.copy(), p.copy(), None,
                                float("nan"), float("nan")))
            break
        for s in picked:
            say(f"  selected {pm.parameters[s.index].text}: {s.reason}")
        active = active + [s.index for s in picked]
        p_before = p.copy()
        p_start = p_try
        # the NLP runs on the working model: rigid extensions not in play are tied exactly
        # rigid (their stiff nominal springs would ruin its conditioning)
        w = working(pm, active)
        pos = {int(j): k for k, j in enumerate(w.keep_p)}
        act_w = [pos[j] for j in active]
        idx_w = w.model.sensor_index(test.sensors, test.source)
        p0 = p_start[active]
        if form is not None:
            sol = form.correct(w.model, test, act_w, w.p(p_start), r, fbounds[active], L=L,
                               ipopt_options=ipopt_options)
            solver_name = form.name
        else:
            key = (tuple(active), id(w.model))
            if key not in nlp_cache:
                nlp_cache.clear()
                opts = ipopt_options
                if sparse is not None:  # warm start at the eliminated refit: start IPOPT's barrier small
                    from .selection import IPOPT_WARM
                    opts = {**IPOPT_WARM, **(ipopt_options or {})}
                nlp_cache[key] = JointNLP(w.model, test, act_w, w.p(p_start), idx_w, ipopt_options=opts,
                                          measurement="guyan" if L.weighting == "guyan" else "matrix")
            nlp = nlp_cache[key]
            # the warm start fields must match p0: relocalize at the newcomers' values
            L0 = localize_working(pm, test, r, p_start, active, G=L.G)
            sol = nlp.solve(p0, L0.U, L0.V, L.um, L.G, r, lb=fbounds[active, 0] - 1.0,
                            ub=fbounds[active, 1] - 1.0, Kc=w.model.K(w.p(p_start)),
                            jscale=L.objective if sparse is None else sparse_scale(w.model, w.p(p), L))
            solver_name = "IPOPT"
        say(f"  {solver_name}: {sol.stats.status}, {sol.stats.iterations} iterations, {sol.stats.seconds:.2f} s; "
            + ", ".join(f"{pm.parameters[j].key}: {_value_text(pm.parameters[j], v)}"
                        for j, v in zip(active, sol.p_active)))
        if not sol.stats.success:
            warnings.warn(f"stage {t + 1}: {solver_name} did not converge ({sol.stats.status}); the stage's "
                          f"parameters are kept from the 1-D screening", RuntimeWarning, stacklevel=2)
            p = _with(p_start, active, p0)
        else:
            p = _with(p_start, active, sol.p_active)
        # a parameter the NLP left unchanged explains nothing: free it no more (a rebased
        # spring keeps its screened value, which is its nominal now)
        dropped = [j for j in active if abs(p[j]) < 1e-4 and not pm.parameters[j].rebase]
        if dropped:
            p[dropped] = 0.0
            active = [j for j in active if j not in dropped]
        stages.append(Stage(t + 1, r, L, tuple(scores), tuple(picked), tuple(active), p_before, p.copy(),
                            sol.stats, sol.equilibrium_residual, sol.orthogonality_residual))
    final = loc_at(pm, stages[-1].r if stages else settings.r_at(0), p, active)
    wf = working(pm, active)
    updated_modes = wf.model.modes(n_fe, p=wf.p(p))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PairingWarning)
        updated_pairing = pair_modes(test.shapes, updated_modes.phi[final.sensor_idx, :], warn=False)
    say(f"final eps^q = {final.eps:.4g} ({stop})")
    return UpdateResult(model=pm, test=test, settings=settings, stages=tuple(stages), p=p, final=final,
                        initial_modes=initial_modes, updated_modes=updated_modes,
                        initial_pairing=initial_pairing, updated_pairing=updated_pairing,
                        noise_floor=floor, stop_reason=stop, seconds=time.perf_counter() - t_start,
                        initial_sensor_idx=idx_w0, active=tuple(active))


def _value_text(par, v):
    if par.kind in ("element", "substructure"):
        return f"x{1 + v:.4f}"
    return f"{par.value(v):.4g} {par.unit}"


def _with(p, active, values):
    out = p.copy()
    out[list(active)] = values
    return out
