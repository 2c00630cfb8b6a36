"""Noise study: cantilever and truss x 4 formulations x noise 0 .. the paper's level x 50 seeds.

    cre-nlp study studies/noise.py                        # local in-process Dask cluster
    cre-nlp study studies/noise.py --workers 2 --where case=cantilever --where seed=0:10
    cre-nlp study studies/noise.py --scheduler tcp://HOST:8786

Cases (Ladeveze, Nedjar & Reynier 1994):
* ``cantilever``: Fig. 1, I of element 8 doubled, 7 uy sensors, 5 modes
  (cases/cantilever.py), default ``Staged()``.
* ``truss``: the GARTEUR-style truss of Fig. 2 on our HYPOTHETICAL geometry
  (cases/garteur_truss.py: the published geometry was never released),
  Table 1's 14 parameter changes on 9 elements, 78 sensors, 10 modes,
  ``Staged(max_stages=TRUSS_STAGES, max_per_stage=4)``.

Noise: ``noise`` is the fraction of the paper's level (2 % on frequencies,
10 % on shape components, Gaussian, multiplicative; ``PAPER_NOISE``); 0 is
exact data and is run for seed 0 only (seeds change nothing there).  Two
modes beyond the q used are simulated too and held out.

Per run: ``hit`` (the k elements with the largest corrections are all
modified ones, k = min(modified elements, parameters the strategy may free):
k = 1 for the cantilever, 4 for the truss, whose one stage frees at most 4 of
Table 1's 9 elements), ``hit_fraction`` (the share of the modified elements
among the corrected ones: at most 4/9 on the truss), ``map_hit_fraction``
(the share of the modified elements among the raw stage-1 CRE map's top
ones, as many as were modified), ``param_error``
(largest |factor - true factor| / true factor over the true and the changed
parameters), ``freq_error_pct`` (updated vs measured, used modes),
``heldout_error_pct`` (updated vs the true structure, the held-out modes),
``iterations`` (solver iterations, all stages), ``status``, ``n_found``,
``first_pick`` / ``first_pick_hit`` (the stage-1 best candidate, whether or not
it beat the noise-alone threshold, and whether it is a modified parameter).
Every run is ``cre_nlp.pipeline.update.update(..., formulation=...)``: same
localization, selection and stopping; cre_joint with update's own joint NLP.
"""
from __future__ import annotations

import functools
import os
import statistics
import sys
import warnings

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)

from cre_nlp.lab import Study

FORMULATIONS = ["cre_joint", "cre_reduced", "cre_eliminated", "eigensensitivity"]
NOISE = [0.0, 0.25, 0.5, 1.0]  # fractions of PAPER_NOISE
SEEDS = range(50)
HELD_OUT = 2
TRUSS_STAGES = 1  # one stage of up to 4 parameters (the full 3-stage run takes ~80 s; see README)


@functools.cache
def case(name):
    """(model, real structure, truth {key: factor}, sensors, q, Staged)."""
    from cre_nlp import Frame2D, Staged

    if name == "cantilever":
        model = Frame2D.beam(1.80, 15, 2e11, 1e-4, 8.33e-10, 7800, clamp=0)
        truth = {(8, "I"): 2.0}
        sensors = [(n, "uy") for n in (3, 5, 7, 9, 11, 13, 15)]
        return model, model.with_factors(truth), truth, sensors, 5, Staged()
    if name == "truss":
        import importlib.util

        spec = importlib.util.spec_from_file_location("garteur_truss_for_study",
                                                      os.path.join(ROOT, "cases", "garteur_truss.py"))
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
        return (mod.model, mod.real, dict(mod.TABLE_1), list(mod.SENSORS), 10,
                Staged(max_stages=TRUSS_STAGES, max_per_stage=4))
    raise ValueError(f"unknown case {name!r}")


def _elements(keys):
    return {k[0] for k in keys}


def metrics(res, truth, test_all, q, real_pm):
    """The per-run numbers of the module doc, from an UpdateResult."""
    cap = res.settings.max_stages * res.settings.max_per_stage
    pm = res.model
    fac = 1.0 + res.p
    keys = [par.key for par in pm.parameters]
    changed = {keys[j] for j in np.flatnonzero(np.abs(res.p) > 1e-3)}
    true_el = _elements(truth)
    k = len(true_el)
    k_hit = min(k, cap)
    order = np.argsort(-np.abs(np.log(np.maximum(fac, 1e-12))), kind="stable")
    top = []
    for j in order:
        if abs(res.p[j]) <= 1e-3:
            break
        e = keys[j][0]
        if e not in top:
            top.append(e)
        if len(top) == k:
            break
    hit_fraction = len(set(top) & true_el) / k
    hit = len(top) >= k_hit and set(top[:k_hit]) <= true_el
    L = res.stages[0].localization
    zr = [L.zone_names[z] for z in L.ranking()[:k]]
    map_fraction = len(set(zr) & true_el) / k
    errs = [abs(fac[pm.param_index(key)] - f) / f for key, f in truth.items()]
    errs += [abs(fac[pm.param_index(key)] - 1.0) for key in changed if key not in truth]
    f_meas, _, f_upd = res.frequencies()
    # held-out modes: the updated model against the true structure
    from cre_nlp.data import pair_modes

    idx = pm.sensor_index(test_all.sensors)
    n_fe = min(q + HELD_OUT + 6, pm.n_dofs)
    upd = pm.modes(n_fe, p=res.p)
    true_modes = real_pm.modes(q + HELD_OUT)
    ho = list(range(q, q + HELD_OUT))
    pr = pair_modes(true_modes.phi[np.ix_(real_pm.sensor_index(test_all.sensors), ho)], upd.phi[idx, :], warn=False)
    f_true = true_modes.freq[ho]
    ho_err = float(np.max(np.abs(upd.freq[pr.fe] - f_true) / f_true) * 100)
    solved = [s.solver for s in res.stages if s.solver is not None]
    first = res.stages[0].scores[0].key if res.stages[0].scores else None
    return {
        "hit": bool(hit),
        "hit_fraction": hit_fraction,
        "map_hit_fraction": map_fraction,
        "param_error": float(max(errs)),
        "freq_error_pct": float(np.max(np.abs(f_upd - f_meas) / f_meas) * 100),
        "heldout_error_pct": ho_err,
        "iterations": int(sum(s.iterations for s in solved)),
        "solver_seconds": float(sum(s.seconds for s in solved)),
        "status": solved[-1].status if solved else "no correction",
        "n_found": len(res.findings()),
        "first_pick": "" if first is None else f"{first[1]}{first[0]}" if len(first) == 2 else str(first),
        "first_pick_hit": bool(first is not None and first in truth),
        "found": ", ".join(f"{f.get('type', '')}{f.get('element', f.get('name', ''))}x{f['factor']:.3f}"
                           for f in res.findings()),
        "stages": len(res.stages),
        "stop": res.stop_reason[:120],
        "dofs": pm.n_dofs,
    }


def run(case_name, formulation, noise, seed):
    from cre_nlp import update
    from cre_nlp.data import PAPER_NOISE, simulate_test

    model, real, truth, sensors, q, strategy = case(case_name)
    level = (PAPER_NOISE[0] * noise, PAPER_NOISE[1] * noise)
    test_all = simulate_test(real, sensors, q + HELD_OUT, noise=level, seed=seed)
    test = test_all.subset(range(q))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = update(model, test, strategy=strategy, formulation=formulation)
        return metrics(res, truth, test_all, q, _real_pm(case_name))


@functools.cache
def _real_pm(case_name):
    return case(case_name)[1].parametric(parameters=[])


def _run(case, formulation, noise, seed):  # grid axis "case" -> run's case_name
    return run(case, formulation, noise, seed)


def summary(rows, out_dir):
    """Hit rates and parameter errors per case, formulation and noise level."""
    lines = ["## Hit rate (right elements in the top k) and median parameter error", ""]
    cases = sorted({r["case"] for r in rows})
    for c in cases:
        lines += [f"### {c}" + (" (HYPOTHETICAL truss geometry)" if c == "truss" else ""), "",
                  "| formulation | " + " | ".join(f"noise {x:g}" for x in NOISE) + " |",
                  "|---|" + "---|" * len(NOISE)]
        for f in FORMULATIONS:
            cells = []
            for x in NOISE:
                rs = [r for r in rows if r["case"] == c and r["formulation"] == f and float(r["noise"]) == x
                      and "hit" in r]
                if not rs:
                    cells.append("-")
                    continue
                hit = sum(bool(r["hit"]) for r in rs) / len(rs)
                frac = statistics.mean(float(r["hit_fraction"]) for r in rs)
                pe = statistics.median(float(r["param_error"]) for r in rs)
                cells.append(f"{hit:.2f} / {frac:.2f} / {pe:.3g} ({len(rs)})")
            lines.append(f"| {f} | " + " | ".join(cells) + " |")
        lines.append("")
    lines.append("Cells: hit rate (the top k corrected elements all modified; k = 1 cantilever, 4 truss) / "
                 "mean share of the modified elements that were corrected / median parameter error (runs).")
    return "\n".join(lines)


study = Study(
    name="noise",
    grid={"case": ["cantilever", "truss"], "formulation": FORMULATIONS, "noise": NOISE, "seed": list(SEEDS)},
    run=_run,
    keep=lambda p: p["noise"] > 0 or p["seed"] == 0,
    summary=summary,
    description=__doc__.split("\n\n")[0] + "\n\nSettings: see the module doc of studies/noise.py.",
)


if __name__ == "__main__":
    from cre_nlp.lab import execute

    execute(study, os.path.join("study-results", "noise"))
