"""Coverage of the stated uncertainties and the estimates' RMSE against the Cramer-Rao bound.

For hidden effects of ``cre_nlp.lab.structures.EFFECTS`` with one parameter
(cantilever I_8 x 2 and a missing 0.1 kg at node 11; portal I_3 x 0.5 and a
missing 40 kg at node 10), ``--seeds`` noisy tests at 0.5 % / 3 % are made
(shape noise per component, "multiplicative", or one std per channel,
"channel"; the std stated as generated).  The right parameter alone is freed
(the estimate given a right selection: one CRE stage, joint NLP) and its
value compared with the truth:

* *coverage*: the share of runs whose truth lies within value +- 1.645 x the
  stated std (the CRE estimate's linearized std, ``uncertainty.cre_std``:
  the 90 % interval);
* *RMSE / CRB*: the RMSE of the values over the runs against the median
  Cramer-Rao bound of the modal data (``uncertainty.crb``).

Two estimates per run: the CRE correction's ("CRE", std: its linearized
std ``uncertainty.cre_std``) and diagnose's, its maximum-likelihood
refinement under the stated noise ("CRE + ML", ``decide.likelihood.refine``; std:
its Laplace std, the bound at the estimate).

    python studies/coverage.py --seeds 200 --workers 2 --out coverage.csv

Rows are appended to ``--out`` as runs finish; a rerun skips those there.
"""
from __future__ import annotations

import argparse
import csv
import dataclasses
import os
import time
import warnings

import numpy as np
import resumable

FIELDS = ["structure", "effect", "noise_model", "seed", "true", "value", "std", "crb", "covered", "value_ml", "std_ml",
          "covered_ml", "seconds"]
EFFECTS = [("cantilever", "stiffness up"), ("cantilever", "missing mass"), ("portal", "stiffness down"),
           ("portal", "missing mass")]
Z90 = 1.6449


def _one(structure, effect_name, noise_model, seed):
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    warnings.simplefilter("ignore")
    from cre_nlp import Staged, update
    from cre_nlp.data import MODERATE_NOISE
    from cre_nlp.decide import refine, result_uncertainties, stds, weights
    from cre_nlp.hypotheses import extend
    from cre_nlp.lab import EFFECTS as ALL
    from cre_nlp.lab import simulated

    t0 = time.perf_counter()
    eff = next(e for e in ALL if e.structure == structure and e.name == effect_name)
    model, test = simulated(eff, noise=MODERATE_NOISE, seed=20_000 + seed, noise_model=noise_model)
    (ex,) = eff.expected()
    if ex.kind == "element":
        key, kinds = (ex.location["element"], ex.location["type"]), ("element",)
    else:
        key, kinds = ("mass", ex.location["node"]), ("point_mass",)
    ext, _ = extend(model, kinds=kinds)
    pm = ext.parametric([key])
    res = update(pm, test, Staged(max_stages=1, noise_floor_draws=0, min_gain=0.0))
    keep = res.changed()
    row = {"structure": structure, "effect": effect_name, "noise_model": noise_model, "seed": seed,
           "true": ex.value, "value": "", "std": "", "crb": "", "covered": "", "seconds": ""}
    if keep:
        (j,) = keep
        par = res.model.parameters[j]
        value = par.value(res.p[j])
        sf, cb = result_uncertainties(res, keep, stds(test))[j]
        row.update(value=f"{value:.6g}", std=f"{sf:.4g}", crb=f"{cb:.4g}",
                   covered=int(abs(value - ex.value) <= Z90 * sf))
        # diagnose's estimate: the maximum-likelihood refinement of the CRE's, std its Laplace std
        p_ml = refine(pm, test, res.p, keep, res.refs, weights(test), res.settings.bounds)[0]
        value_ml = par.value(p_ml[j])
        s_ml = result_uncertainties(dataclasses.replace(res, p=p_ml), keep, stds(test))[j][1]
        row.update(value_ml=f"{value_ml:.6g}", std_ml=f"{s_ml:.4g}", covered_ml=int(abs(value_ml - ex.value) <= Z90 * s_ml))
    row["seconds"] = f"{time.perf_counter() - t0:.2f}"
    return row


def _ci(k, n):
    from scipy import stats

    lo = stats.beta.ppf(0.025, k, n - k + 1) if k else 0.0
    hi = stats.beta.ppf(0.975, k + 1, n - k) if k < n else 1.0
    return lo, hi


def table(path):
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    groups = {}
    for r in rows:
        groups.setdefault((r["structure"], r["effect"], r["noise_model"]), []).append(r)
    out = [("| structure | hidden effect | shape noise | estimate | runs | 90 % coverage (95 % CI) | RMSE | median std | "
            "median CRB | RMSE / CRB |"), "|---|---|---|---|---|---|---|---|---|---|"]
    for (s, e, nm), rs in sorted(groups.items()):
        for label, vk, sk, ck in (("CRE", "value", "std", "covered"), ("CRE + ML", "value_ml", "std_ml", "covered_ml")):
            ok = [r for r in rs if r.get(vk, "") not in ("", None)]
            n = len(ok)
            if not n:
                continue
            true = float(ok[0]["true"])
            v = np.array([float(r[vk]) for r in ok])
            sd = np.array([float(r[sk]) for r in ok])
            cb = np.array([float(r["crb"]) for r in ok])
            k = sum(int(r[ck]) for r in ok)
            lo, hi = _ci(k, n)
            rmse = float(np.sqrt(np.mean((v - true) ** 2)))
            out.append(f"| {s} | {e} ({true:g}) | {nm} | {label} | {n}/{len(rs)} | {100 * k / n:.1f} % "
                       f"({100 * lo:.0f}-{100 * hi:.0f} %) | {rmse:.3g} | {np.median(sd):.3g} | {np.median(cb):.3g} | "
                       f"{rmse / np.median(cb):.2f} |")
    return "\n".join(out)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=200)
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--noise-model", nargs="+", choices=["multiplicative", "channel"],
                    default=["multiplicative", "channel"])
    ap.add_argument("--out", default="coverage.csv")
    args = ap.parse_args(argv)
    jobs = [(s, e, nm, seed) for s, e in EFFECTS for nm in args.noise_model for seed in range(args.seeds)]
    resumable.run(jobs, _one, args.out, FIELDS, ("structure", "effect", "noise_model", "seed"), args.workers)
    print(table(args.out))


if __name__ == "__main__":
    main()
