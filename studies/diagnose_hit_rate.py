"""Hit rate of ``diagnose`` over noise seeds, per hidden effect.

For each hidden effect of ``cre_nlp.lab.structures.EFFECTS`` (cantilever and
portal frame: stiffness up/down, missing mass, flexible support, flexible
joint, two effects; space frame: a column's I_y halved, an eccentric mass at
a floor corner, a flexible base about one axis, a semi-rigid joint about one
axis) and for the exact model ("null"), ``--seeds`` noisy tests
(moderate noise: 0.5 % frequencies, 3 % shapes; per component or, with
``--noise-model channel``, one std per channel) are diagnosed.  A run *hits*
when every hidden cause is accepted with the right kind and place; its value
is *within tolerance* when |value - true| <= 20 % (elements, masses) or 30 %
(springs) -- the tests' bounds.  *Wrong* counts runs that accept anything
else.  *In the set*: every hidden cause is accepted or reported among the
alternatives the data cannot tell from an accepted one
(``Hypothesis.alternatives``); *alternatives* is how many were reported.  For
the null rows, the hit is the verdict "adequate".

    python studies/diagnose_hit_rate.py --seeds 50 --workers 2 --out diag_runs.csv
    python studies/diagnose_hit_rate.py --structure "space frame" --noise-model channel --seeds 20 --workers 2 \
        --out space_runs.csv

Rows are appended to ``--out`` as runs finish; a rerun skips the runs already
there (resume).  The table is printed (Markdown) at the end.
"""
from __future__ import annotations

import argparse
import csv
import os
import time
import warnings

import numpy as np
import resumable

FIELDS = ["structure", "effect", "seed", "verdict", "hit", "within_tol", "wrong", "max_rel_err", "seconds",
          "accepted", "in_set", "alternatives"]


def _one(structure, effect_name, seed, noise, noise_model="multiplicative"):
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    warnings.simplefilter("ignore")
    from cre_nlp import diagnose
    from cre_nlp.data import simulate_test
    from cre_nlp.lab import EFFECTS, STRUCTURES, simulated

    t0 = time.perf_counter()
    if effect_name == "null":
        build, sensors, n_modes = STRUCTURES[structure]
        model = build()
        test = simulate_test(model, list(sensors), n_modes, noise=noise, seed=seed, noise_model=noise_model)
        dg = diagnose(model, test, draws=0)
        acc = dg.findings()
        hit = dg.verdict == "adequate"
        return {"structure": structure, "effect": "null", "seed": seed, "verdict": dg.verdict, "hit": int(hit),
                "within_tol": int(hit), "wrong": int(bool(acc)), "max_rel_err": "",
                "seconds": time.perf_counter() - t0, "accepted": "; ".join(h["text"] for h in acc),
                "in_set": int(hit), "alternatives": sum(len(h["alternatives"]) for h in acc)}
    eff = next(e for e in EFFECTS if e.structure == structure and e.name == effect_name)
    model, test = simulated(eff, noise=noise, seed=seed, noise_model=noise_model)
    dg = diagnose(model, test, draws=0)
    acc = dg.findings()
    exp = eff.expected()
    hit, within, errs = True, True, []
    for ex in exp:
        m = [h for h in acc if ex.matches(h)]
        if not m:
            hit = within = False
            continue
        rel = abs(m[0]["value"] - ex.value) / abs(ex.value)
        errs.append(rel)
        if rel > (0.30 if ex.kind.endswith("spring") else 0.20):
            within = False
    wrong = any(not any(ex.matches(h) for ex in exp) for h in acc)
    named = acc + [a for h in acc for a in h["alternatives"]]
    in_set = all(any(ex.matches(h) for h in named) for ex in exp)
    return {"structure": structure, "effect": effect_name, "seed": seed, "verdict": dg.verdict, "hit": int(hit),
            "within_tol": int(hit and within), "wrong": int(wrong), "max_rel_err": max(errs) if errs else "",
            "seconds": time.perf_counter() - t0, "accepted": "; ".join(h["text"] for h in acc),
            "in_set": int(in_set), "alternatives": sum(len(h["alternatives"]) for h in acc)}


def table(path):
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    groups = {}
    for r in rows:
        groups.setdefault((r["structure"], r["effect"]), []).append(r)
    out = [("| structure | hidden effect | runs | found (kind + place) | value within tol. | wrong findings | "
            "found or among the alternatives | mean alternatives | median / 95th pct rel. error | median time s |"),
           "|---|---|---|---|---|---|---|---|---|---|"]
    for (s, e), rs in groups.items():
        n = len(rs)
        errs = np.array([float(r["max_rel_err"]) for r in rs if r["max_rel_err"] not in ("", None)])
        err = f"{100 * np.median(errs):.1f}% / {100 * np.percentile(errs, 95):.1f}%" if errs.size else "-"
        found = sum(int(r["hit"]) for r in rs)
        label = "none (exact model): verdict adequate" if e == "null" else e
        in_set = [int(r["in_set"]) for r in rs if r.get("in_set") not in ("", None)]
        alts = [float(r["alternatives"]) for r in rs if r.get("alternatives") not in ("", None)]
        out.append(f"| {s} | {label} | {n} | {found}/{n} | {sum(int(r['within_tol']) for r in rs)}/{n} | "
                   f"{sum(int(r['wrong']) for r in rs)}/{n} | "
                   f"{f'{sum(in_set)}/{len(in_set)}' if in_set else '-'} | "
                   f"{f'{np.mean(alts):.2f}' if alts else '-'} | {err} | "
                   f"{np.median([float(r['seconds']) for r in rs]):.1f} |")
    return "\n".join(out)


def main(argv=None):
    from cre_nlp.data import MODERATE_NOISE
    from cre_nlp.lab import EFFECTS

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=50)
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--out", default="diagnose_hit_rate.csv")
    ap.add_argument("--structure", choices=["cantilever", "portal", "space frame"], default=None,
                    help="one structure (default: cantilever and portal; the space frame on its own)")
    ap.add_argument("--effects", nargs="+", default=None, help="effect names to run (default all, and 'null')")
    ap.add_argument("--noise-model", choices=["multiplicative", "channel"], default="multiplicative",
                    help="shape noise: per component (the paper's) or one std per channel (3 %% of the mode's "
                         "largest component; cre_nlp.data.simulate.simulate_test)")
    args = ap.parse_args(argv)
    jobs = []
    structures = [args.structure] if args.structure else ["cantilever", "portal"]
    for s in structures:
        for name in [e.name for e in EFFECTS if e.structure == s] + ["null"]:
            if args.effects and name not in args.effects:
                continue
            for seed in range(args.seeds):
                jobs.append((s, name, seed))
    resumable.run(jobs, _one, args.out, FIELDS, ("structure", "effect", "seed"), args.workers,
             (MODERATE_NOISE, args.noise_model))
    print(table(args.out))


if __name__ == "__main__":
    main()
