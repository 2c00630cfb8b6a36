"""``plan``: what a sensor set can detect before the test, its blind spots, and a better set.

The order: the hypotheses (``hypotheses.frame.extension``, as ``diagnose``
builds them), the nominal modes, the target modes' sensitivities at every
candidate DOF (``jacobian``), the user's set assessed (``assess``), a set of the
same size placed among the candidates (``placement``) and assessed, the gain.
"""
from __future__ import annotations

import math
import time

import numpy as np

from cre_nlp.decide.noise import LEVEL
from cre_nlp.decide.rules import check_level
from cre_nlp.errors import InputError
from cre_nlp.hypotheses.frame import extension
from cre_nlp.hypotheses.kinds import KINDS, kind
from cre_nlp.planning.detect import searches, twins
from cre_nlp.planning.detect import solve as solve_searches
from cre_nlp.planning.jacobian import sensitivities
from cre_nlp.planning.placement import Placement, place
from cre_nlp.planning.power import chi2_threshold, lr_threshold, needed_noncentrality
from cre_nlp.planning.result import Assessment, HypothesisRow, Plan
from cre_nlp.planning.ritz import Ritz
from cre_nlp.planning.sight import groups, mac_matrix, observability, separator
from cre_nlp.planning.whitened import Noise, directions, dof

#: the default power of the detectable changes
POWER = 0.8
#: extra nominal modes above the targets in the Ritz bases (``ritz``)
EXTRA_MODES = 6
#: translations: the DOFs a sensor may sit on when no candidates are given
TRANSLATIONS = ("ux", "uy", "uz")
#: the Ritz blocks are kept for the next assessment below this many doubles of shapes
KEEP_BATCHES = 5e7


def _check(n_modes, level, power, kinds, model):
    check_level(level)
    if not (isinstance(power, (int, float)) and 0.5 <= power < 1):
        raise InputError(f"plan: power must be in [0.5, 1), e.g. 0.8, got {power!r}")
    if not isinstance(n_modes, (int, np.integer)) or isinstance(n_modes, bool) or n_modes < 1:
        raise InputError(f"plan: the number of target modes must be a positive integer, got {n_modes!r}")
    n_model = _n_mass(model.parametric() if model.is_frame else model)
    if n_modes > n_model:
        raise InputError(f"plan: {n_modes} target modes asked for but {model.name} has {n_model} modes "
                         f"(its DOFs with mass)")
    from cre_nlp.hypotheses.matrix import MATRIX_KINDS

    allowed = KINDS if model.is_frame else MATRIX_KINDS
    kinds = allowed if kinds is None else tuple(kinds)
    for k in kinds:
        kind(k)
        if k not in allowed:
            raise InputError(f"plan: {k!r} is not a hypothesis kind of {'a frame' if model.is_frame else 'FE matrices'}; "
                             f"choose from {', '.join(allowed)}")
    return kinds


def _n_mass(pm) -> int:
    """The number of modes of ``pm``: its DOFs with mass."""
    return int(np.count_nonzero(abs(pm.M()).sum(axis=0)))


def _pool(pm, user_pm, sensors, candidates, candidate_dofs):
    """(pool indices into pm's DOFs, its labels, the user's set as pool positions or None)."""
    labels = []
    if sensors is not None:
        labels += [tuple(s) for s in sensors]
    if candidates is not None:
        labels += [tuple(s) for s in candidates]
    if candidate_dofs is not None:
        names = set(candidate_dofs)
        known = {d for _, d in user_pm.dof_labels}
        bad = sorted(names - known)
        if bad:
            raise InputError(f"plan: candidate DOF {bad[0]!r} is not a DOF of the model (its DOFs: "
                             f"{', '.join(sorted(known))})")
        labels += [lab for lab in user_pm.dof_labels if lab[1] in names]
    if not labels:
        raise InputError("plan: give the sensors (--sensors) or the candidate sensors (--candidates or "
                         "--candidate-dofs)")
    pool = list(dict.fromkeys(labels))
    n_user = len(sensors) if sensors is not None else 0
    if sensors is not None:  # checked on the user's model: a support the hypotheses release is still fixed
        user_pm.sensor_index(sensors, source="plan: sensors")
    if candidates is not None:
        user_pm.sensor_index(candidates, source="plan: candidates")
    idx = pm.sensor_index(pool, source="plan: candidates")
    user = list(range(len(dict.fromkeys(tuple(s) for s in sensors)))) if n_user else None
    return idx, pool, user


def assess(ctx, S, label) -> Assessment:
    """The detectable changes of every hypothesis at the pool positions ``S``."""
    sens, noise, pm = ctx["sens"], ctx["noise"], ctx["pm"]
    D = directions(sens, S, noise)
    nrm = np.linalg.norm(D, axis=0)
    visible = nrm > 1e-12 * max(nrm.max(), 1e-300)
    N = dof(len(sens.freq), len(S))
    alpha = 0.5 * ctx["level"]
    t_c = chi2_threshold(N, alpha)
    t_l = lr_threshold(D[:, visible] / nrm[visible], alpha, seed=ctx["seed"])
    lam_star = needed_noncentrality(ctx["power"], t_c, t_l, N)
    f0, m0 = sens.freq, sens.phi[S]
    pars = [pm.parameters[j] for j in ctx["hyps"]]
    found = solve_searches(ctx["batch"], ctx["hyps"], searches(pars), lam_star, S, f0, m0, noise)
    rows = []
    for col, par in enumerate(pars):
        p_lin = math.sqrt(lam_star) / nrm[col] if visible[col] else math.inf
        rows.append(HypothesisRow.of(par, found.get((col, "up"), found.get((col, "soft"))), found.get((col, "down")),
                                     p_lin))
    mac = mac_matrix(m0)
    obs = observability(m0, ctx["phi_translations"])
    seps = []
    for g in groups(mac):
        c, m = separator(ctx["sep_phi"], S, g)
        seps.append((g, None if c is None else ctx["sep_labels"][c], m))
    tw = twins(D, [r.label for r in rows], visible & np.array([r.p is not None for r in rows]))
    return Assessment(label=label, sensors=tuple(ctx["pool_labels"][s] for s in S), dof=N, chi2_threshold=t_c,
                      lr_threshold=t_l, noncentrality=lam_star, hypotheses=tuple(rows), mac=mac,
                      observability=obs, groups=tuple(seps), twins=tuple(tw), norms=nrm)


def _batches(pm, modes, n_modes, pool, n_hyps):
    """``batch(parameter indices)`` -> ``ritz.Batch``, kept across the assessments when small."""
    rz = Ritz(pm, modes, n_modes, pool)
    keep = n_hyps * len(pool) * (modes.phi.shape[1] + n_modes) <= KEEP_BATCHES
    cache = {}

    def batch(js):
        key = tuple(js)
        if key in cache:
            return cache[key]
        b = rz.batch(js)
        if keep:
            cache[key] = b
        return b
    return batch


def _named(pm, hyps, names):
    """Columns of the hypotheses named by their labels (all when None)."""
    if names is None:
        return list(range(len(hyps)))
    labels = {HypothesisRow.label_of(pm.parameters[j]): col for col, j in enumerate(hyps)}
    out = []
    for nm in names:
        if nm not in labels:
            raise InputError(f"plan: no hypothesis {nm!r} (e.g. {next(iter(labels))!r})")
        out.append(labels[nm])
    return out


def plan(model, n_modes: int, noise: tuple = (0.005, 0.03), sensors=None, candidates=None, candidate_dofs=None,
         n_sensors: int | None = None, kinds=None, element_types=None, level: float = LEVEL, power: float = POWER,
         hypotheses=None, noise_model: str = "channel", seed: int = 0, progress=None) -> Plan:
    """Plan a test of the ``n_modes`` lowest modes of ``model`` (a frame or FE matrices).

    ``noise``: the (frequency, shape) relative std the test will state (``whitened.Noise``;
    ``noise_model`` "channel" or "multiplicative").  ``sensors``: the planned set, (node, dof)
    pairs; ``candidates`` (pairs) or ``candidate_dofs`` (DOF names at every node, e.g. ("uy",)):
    where sensors may go; with candidates, a set of ``n_sensors`` (default: as many as
    ``sensors``) is placed to shrink the worst detectable change over ``hypotheses`` (labels,
    e.g. "point mass at node 11"; default all).  ``kinds``, ``element_types``: the hypotheses,
    as ``diagnose`` takes them.  ``level``: the noise test's level; ``power``: the chance of
    detection that defines the smallest detectable change.  Returns a ``Plan``."""
    t0 = time.perf_counter()
    say = progress or (lambda s: None)
    kinds = _check(n_modes, level, power, kinds, model)
    nz = Noise(*(float(v) for v in noise), model=noise_model) if len(tuple(noise)) == 2 else None
    if nz is None:
        raise InputError(f"plan: noise must be two relative std values (frequency, shape), got {noise!r}")
    ext = extension(model, kinds=kinds, element_types=element_types)
    pm = ext.pm
    user_pm = ext.nominal()
    pool, pool_labels, user = _pool(pm, user_pm, sensors, candidates, candidate_dofs)
    has_cands = candidates is not None or candidate_dofs is not None
    n_place = n_sensors if n_sensors is not None else (len(user) if user else None)
    if has_cands and n_place is None:
        raise InputError("plan: give the number of sensors to place (--n-sensors) or the planned set (--sensors)")
    if has_cands and (not isinstance(n_place, (int, np.integer)) or n_place < 2 or n_place > len(pool)):
        raise InputError(f"plan: {n_place!r} sensors asked for but there are {len(pool)} candidate DOFs "
                         f"(the number must be from 2 to {len(pool)})")
    for what, n in (("planned", len(user) if user else None), ("placed", n_place if has_cands else None)):
        if n is not None and n < n_modes:  # diagnose refuses such a test (``data.testdata.check_modes``)
            raise InputError(f"plan: {n} {what} sensors for {n_modes} modes: the shapes cannot tell the modes "
                             f"apart (their rank is at most {n}); give at least {n_modes} sensors or fewer modes")
    hyps = list(range(len(pm.parameters)))
    say(f"plan: {len(hyps)} hypotheses ({', '.join(kinds)}) on {model.name}, {len(pool)} candidate DOFs, "
        f"{n_modes} target modes")
    modes = pm.modes(min(n_modes + EXTRA_MODES, _n_mass(pm)))
    sens = sensitivities(pm, modes, n_modes, pool, hyps)
    trans = [i for i, lab in enumerate(pm.dof_labels) if lab[1] in TRANSLATIONS]
    # where an extra sensor could separate modes that look alike: the candidates, or without
    # them every free translation of the user's model
    sep_labels = list(pool_labels) if has_cands else list(dict.fromkeys(
        list(pool_labels) + [lab for lab in user_pm.dof_labels if lab[1] in TRANSLATIONS]))
    ctx = {"sens": sens, "noise": nz, "pm": pm, "hyps": hyps, "level": level, "power": power, "seed": seed,
           "batch": _batches(pm, modes, n_modes, pool, len(hyps)), "pool_labels": pool_labels,
           "phi_translations": modes.phi[trans, :n_modes] if trans else modes.phi[:, :n_modes],
           "sep_labels": sep_labels, "sep_phi": modes.phi[np.ix_(pm.sensor_index(sep_labels), range(n_modes))]}
    t_sens = time.perf_counter() - t0
    mine = assess(ctx, user, "planned") if user else None
    chosen, bound = None, None
    if has_cands:
        ref = mine or assess(ctx, list(range(n_place)), "first candidates")
        named = _named(pm, hyps, hypotheses)
        rel = np.array([ref.hypotheses[c].relative for c in named])
        scale = np.where(np.isfinite(rel), rel * ref.norms[named], 1e150)
        say(f"placing {n_place} sensors among {len(pool)} candidates")
        S = place(sens, nz, named, scale, n_place, start=user if user and len(user) == n_place else None)
        chosen = assess(ctx, S, "proposed")
        pl = Placement(sens, nz, named, scale)
        bound = pl.worst(user or list(range(n_place))) / pl.worst(list(range(len(pool))))
    else:
        named = _named(pm, hyps, hypotheses)
    return Plan(model_name=model.name, n_modes=n_modes, freq=sens.freq, noise=nz, level=level, power=power,
                kinds=kinds, planned=mine, proposed=chosen, named=tuple(named),
                seconds=time.perf_counter() - t0, seconds_sensitivities=t_sens, gain_bound=bound)
