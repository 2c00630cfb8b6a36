"""Refits of an update's accepted set, and the resampling std of its parameters.

``refit`` solves the update's formulation again over a few parameters on
another test (a noise draw around the data, the test without a held-out
mode); ``resample_std`` is the std of the changed parameters over refits on
draws of the (stated or assumed) noise around the measured data
(``draws.resampled``).
"""
from __future__ import annotations

import numpy as np

from cre_nlp.data.draws import resampled
from cre_nlp.data.testdata import TestData
from cre_nlp.localize.error_map import localize

#: options of the formulation that refits (resampling, held-out modes), by name
REFIT_OPTIONS = {"cre_joint": {"reuse": False}}


def refit(res, test: TestData, p_start: np.ndarray, free: list, r: float, form=None) -> np.ndarray | None:
    """The update's formulation over the parameters ``free`` on ``test``, from ``p_start``
    (the working model of the result ``res``, ``UpdateResult.working``); returns p or None."""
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


def resample_std(res, noise: tuple, draws: int = 8, seed: int = 1) -> dict:
    """Std of every changed parameter's value over refits on noise draws around the data."""
    free = res.changed()
    if not free or draws < 2 or not any(noise):
        return {j: (0.0 if not any(noise) else float("nan")) for j in free}
    rng = np.random.default_rng(seed)
    r = res.stages[-1].r if res.stages else res.settings.r_at(0)
    vals = {j: [] for j in free}
    for _ in range(draws):
        p = refit(res, resampled(res.test, noise, rng), res.p.copy(), free, r)
        if p is None:
            continue
        for j in free:
            vals[j].append(res.model.parameters[j].value(p[j]))
    return {j: (float(np.std(v, ddof=1)) if len(v) >= 2 else float("nan")) for j, v in vals.items()}
