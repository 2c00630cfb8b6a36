"""The gain of a diagnosis: the written-out model against the user's, and held-out modes.

eps^q, frequency errors and MAC before and after (for a frame, on the model
the corrections and extensions are written into, ``Extension.apply``), and
each held-out mode predicted by the accepted set refitted without it
(``decide.resampling.refit``).
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np

from cre_nlp.data.testdata import TestData, mac, paired_model_modes
from cre_nlp.decide.resampling import refit
from cre_nlp.errors import InputError
from cre_nlp.localize.error_map import localize


def _pct(a, b):
    return 100.0 * (np.asarray(a, float) - np.asarray(b, float)) / np.asarray(b, float)


def compare(pm, test: TestData, n_fe=None, p=None) -> tuple:
    """Frequencies (paired), errors in %, paired MAC of a parametric model (at ``p``) against the
    test, and the pairing."""
    modes, idx, pr = paired_model_modes(pm, test, p, n_fe)
    f = modes.freq[pr.fe]
    m = np.diag(mac(test.shapes, modes.phi[np.ix_(idx, pr.fe)]))
    return f, _pct(f, test.freq), m, pr


def held_out_modes(held_out, test: TestData) -> list:
    """The 0-based test modes to hold out: ``held_out`` (1-based modes), "auto" (the highest
    mode when there are at least 4) or None."""
    if held_out == "auto":
        return [test.n_modes - 1] if test.n_modes >= 4 else []
    if held_out is None:
        return []
    out = []
    for k in held_out:
        if not isinstance(k, (int, np.integer)) or not 1 <= k <= test.n_modes:
            raise InputError(f"held_out: mode {k!r} is not a test mode (1..{test.n_modes})")
        out.append(int(k) - 1)
    return out


def _held_out(ext, res, keep, modes, r, before):
    """Refit the accepted set without each held-out mode; predict it.  ``before``: the
    nominal frame's (frequency errors %, MAC) of every test mode (``compare``), or None."""
    test = res.test
    if before is None:
        _, e0, m0, _ = compare(res.model, test)
    else:
        e0, m0 = before
    out = []
    for k in modes:
        others = [i for i in range(test.n_modes) if i != k]
        t_fit = test.subset(others)
        p = refit(replace(res, test=t_fit), t_fit, res.p.copy(), keep, r) if keep else None
        if p is None:
            e1, m1 = e0, m0
            refitted = bool(not keep)
        else:
            if ext.is_frame:
                _, e1, m1, _ = compare(ext.apply(p, keep).parametric(), test)
            else:
                w = res.working(keep)
                _, e1, m1, _ = compare(w.model, test, p=w.p(p))
            refitted = True
        out.append({"mode": k + 1, "frequency_error_pct": [float(e0[k]), float(e1[k])],
                    "mac": [float(m0[k]), float(m1[k])], "refit_converged": refitted})
    return out


def _summary(held):
    """The held-out modes' entry of the gain."""
    return {"modes": [h["mode"] for h in held],
            "max_abs_frequency_error_pct": ([float(max(abs(h["frequency_error_pct"][0]) for h in held)),
                                             float(max(abs(h["frequency_error_pct"][1]) for h in held))]
                                            if held else None),
            "min_mac": ([float(min(h["mac"][0] for h in held)), float(min(h["mac"][1] for h in held))]
                        if held else None),
            "per_mode": held}


def gain(ext, res, keep, accepted, held_out, r) -> tuple:
    """(the gain, the updated frame or None): eps^q, frequency errors and MAC before / after
    (the written-out model itself for a frame, ``ext.apply``), and the held-out modes refitted
    and predicted.  ``ext``: the ``hypotheses.frame.Extension`` the update ran on."""
    test, is_frame = res.test, ext.is_frame
    updated = ext.apply(res.p, keep)
    pm_before = ext.nominal()
    f0, e0, m0, _ = compare(pm_before, test)
    if is_frame:
        pm_after = updated.parametric()
        f1, e1, m1, _ = compare(pm_after, test)
        eps_after = localize(pm_after, test, r=r, weighting=res.settings.weighting).eps
    else:
        w = res.working(keep)
        f1, e1, m1, _ = compare(w.model, test, p=w.p(res.p))
        eps_after = res.global_error_final
    if res.stages and not res.stages[0].active and not np.any(res.stages[0].p_before):
        eps_before = res.stages[0].localization.eps  # the nominal model (its extensions rigid or empty)
    else:
        eps_before = localize(pm_before, test, r=res.stages[0].r if res.stages else r,
                              weighting=res.settings.weighting).eps
    ho = held_out_modes(held_out, test)
    before = (e0, m0) if is_frame else None  # the nominal frame's, as compared above
    held = _held_out(ext, res, keep, ho, r, before) if ho and accepted else [
        {"mode": k + 1, "frequency_error_pct": [float(e0[k]), float(e0[k])], "mac": [float(m0[k]), float(m0[k])],
         "refit_converged": True} for k in ho]
    out = {
        "global_error": [float(eps_before), float(eps_after)],
        "max_abs_frequency_error_pct": [float(np.max(np.abs(e0))), float(np.max(np.abs(e1)))],
        "min_mac": [float(np.min(m0)), float(np.min(m1))],
        "frequencies": {"measured": test.freq.tolist(), "before": f0.tolist(), "after": np.asarray(f1).tolist()},
        "held_out": _summary(held),
    }
    return out, updated
