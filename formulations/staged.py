"""The staged strategy of ``cre_nlp.strategy`` with any registered formulation.

Same steps, settings (``Staged``) and result (``UpdateResult``) as
``cre_nlp.strategy.update``: CRE localization, selection by the CRE removed
when a parameter is freed alone (``select_candidates``, conditional extra
picks), correction, relocalization, the same stopping rules (noise floor,
min_gain, eps_tol).  Only the correction differs, plus the localization and
selection of formulations that bring their own (``cre_reduced`` localizes and
screens in its reduced basis).  With ``formulation="cre_joint"`` it gives the
result of ``cre_nlp.strategy.update`` (tested).
"""
from __future__ import annotations

import time
import warnings

import numpy as np

from cre_nlp.errors import InputError
from cre_nlp.localize import localize, measurement_norm
from cre_nlp.strategy import (Selection, Stage, Staged, UpdateResult, _as_parametric, _reason, noise_floor,
                              select_candidates)
from cre_nlp.testdata import PairingWarning, TestData, pair_modes

from . import get, with_values


def update(model, test, formulation="cre_joint", strategy=None, candidates=None, progress=None,
           ipopt_options=None, noise_floor_draws=None):
    """Staged updating with ``formulation`` (a name or a Formulation object).

    ``noise_floor_draws``: overrides ``strategy.noise_floor_draws`` (0: no
    noise floor, e.g. for quick studies)."""
    t_start = time.perf_counter()
    form = get(formulation) if isinstance(formulation, str) else formulation
    settings = strategy or Staged()
    if not isinstance(settings, Staged):
        raise InputError(f"strategy must be a Staged(...) object, got {type(settings).__name__}")
    pm = _as_parametric(model, candidates)
    if not isinstance(test, TestData):
        raise InputError(f"test must be TestData, got {type(test).__name__}")
    settings = settings.resolved(test)
    if getattr(settings, "selection", "greedy") != "greedy":
        raise InputError(f"formulations.staged: only the greedy selection is supported here, not "
                         f"{settings.selection!r} (use cre_nlp.strategy.update for cre_joint)")
    say = progress or (lambda s: None)
    idx = pm.sensor_index(test.sensors, test.source)
    n_mass = int(np.count_nonzero(abs(pm.M0).sum(axis=0)))
    n_fe = min(max(test.n_modes + 4, 2 * test.n_modes), pm.n_dofs, n_mass)
    if n_fe < test.n_modes:
        raise InputError(f"{test.source}: {test.n_modes} measured modes but the model has only {n_mass} DOFs with mass")
    loc = getattr(form, "localize", None)
    sel = getattr(form, "select", None)

    def localize_at(r, p, G=None):
        if loc is not None:
            return loc(pm, test, r, p, idx, settings.weighting, G=G)
        return localize(pm, test, r=r, p=p, sensor_idx=idx, weighting=settings.weighting, G=G)

    def select_at(L, p, act):
        if sel is not None:
            return sel(pm, test, L, p, act, settings)
        return select_candidates(pm, test, L, p, act, settings, test.lam)

    initial_modes = pm.modes(n_fe)
    initial_pairing = pair_modes(test.shapes, initial_modes.phi[idx, :], warn=False)
    fbounds = pm.factor_bounds(settings.bounds)
    p = np.zeros(pm.n_params)
    draws = settings.noise_floor_draws if noise_floor_draws is None else noise_floor_draws
    floor = None
    if draws > 0:
        G = measurement_norm(pm.factor_K(p), pm.n_dofs, idx, test, settings.weighting)
        floor = noise_floor(pm, test, settings.r_at(0), p, draws, settings.seed, idx, G, settings)
    eps_tol = settings.eps_tol
    active, stages = [], []
    stop = f"reached max_stages = {settings.max_stages}"
    for t in range(settings.max_stages):
        r = settings.r_at(t)
        L = localize_at(r, p)
        say(f"stage {t + 1}: r = {r:g}, eps^q = {L.eps:.4g} (localization {L.seconds:.2f} s)")
        if eps_tol is None:
            eps_tol = max(1e-3 * L.eps, 1e-12)
        if L.eps <= eps_tol:
            stop = f"eps^q = {L.eps:.3g} is below the data's accuracy ({eps_tol:.3g})"
            stages.append(Stage(t + 1, r, L, (), (), tuple(active), p.copy(), p.copy(), None, float("nan"), float("nan")))
            break
        scores = select_at(L, p, active)
        need = settings.min_gain if floor is None else max(settings.min_gain, floor.removal)
        picked = []
        if scores and scores[0].removal >= need:
            picked.append(Selection(**{**scores[0].__dict__, "reason": _reason(scores[0], len(scores))}))
        p_try = p.copy()
        while picked and len(picked) < settings.max_per_stage:
            p_try[picked[-1].index] = picked[-1].factor_alone - 1.0
            Lt = localize_at(r, p_try, G=L.G)
            more = select_at(Lt, p_try, active + [s.index for s in picked])
            if not more or more[0].removal < need:
                break
            s = more[0]
            picked.append(Selection(**{**s.__dict__, "reason": _reason(s, len(more)).replace(
                "of the stage's CRE", "of the CRE left once the stage's earlier picks are set")}))
        if not picked:
            best = scores[0] if scores else None
            why = (f"{100 * settings.min_gain:.0f}%" if floor is None or need == settings.min_gain else
                   f"{100 * need:.1f}%, what the best candidate removes from noise alone")
            stop = ("nothing more can be explained: the best candidate "
                    + (f"({pm.parameters[best.index].text}) removes {100 * best.removal:.1f}% "
                       f"of the CRE (< {why})" if best else "set is empty"))
            stages.append(Stage(t + 1, r, L, tuple(scores), (), tuple(active), p.copy(), p.copy(), None,
                                float("nan"), float("nan")))
            break
        for s in picked:
            say(f"  selected {pm.parameters[s.index].text}: {s.reason}")
        active = active + [s.index for s in picked]
        p_before = p.copy()
        p0 = p[active]
        for s in picked:
            p0[active.index(s.index)] = s.factor_alone - 1.0
        c = form.correct(pm, test, active, with_values(p, active, p0), r, fbounds[active], L=L,
                         ipopt_options=ipopt_options)
        say(f"  {form.name}: {c.stats.status}, {c.stats.iterations} iterations, {c.stats.seconds:.2f} s; "
            + ", ".join(f"{pm.parameters[j].key}: x{1 + v:.4f}" for j, v in zip(active, c.p_active)))
        if not c.stats.success:
            warnings.warn(f"stage {t + 1}: {form.name} did not converge ({c.stats.status}); the stage's "
                          f"parameters are kept from the 1-D screening", RuntimeWarning, stacklevel=2)
            p = with_values(p, active, p0)
        else:
            p = with_values(p, active, c.p_active)
        dropped = [j for j in active if abs(p[j]) < 1e-4]
        if dropped:
            p[dropped] = 0.0
            active = [j for j in active if j not in dropped]
        stages.append(Stage(t + 1, r, L, tuple(scores), tuple(picked), tuple(active), p_before, p.copy(),
                            c.stats, c.equilibrium_residual, c.orthogonality_residual))
    final = localize_at(stages[-1].r if stages else settings.r_at(0), p)
    updated_modes = pm.modes(n_fe, p=p)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PairingWarning)
        updated_pairing = pair_modes(test.shapes, updated_modes.phi[idx, :], warn=False)
    say(f"final eps^q = {final.eps:.4g} ({stop})")
    return UpdateResult(model=pm, test=test, settings=settings, stages=tuple(stages), p=p, final=final,
                        initial_modes=initial_modes, updated_modes=updated_modes,
                        initial_pairing=initial_pairing, updated_pairing=updated_pairing,
                        noise_floor=floor, stop_reason=stop, seconds=time.perf_counter() - t_start)
