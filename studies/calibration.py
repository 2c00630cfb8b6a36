"""The false-finding rate of ``diagnose``'s noise test, against its stated level.

For each structure (the paper's cantilever, the portal frame, and a plane
building of 2 bays x 3 storeys, every member in 2 elements, 12 sensors, 6
modes) and each noise level, ``--runs`` tests of the *exact* model are
simulated -- its modes plus noise as a test produces it: frequencies times
1 + z f_std, shapes plus additive noise of one std per channel and mode (the
mode's largest component times the shape std; ``testdata.simulate_test``
noise model "channel"), the std stated as generated -- and diagnosed with the
defaults (level 1 %, all hypothesis kinds).  A run is a *false alarm* when
the verdict is anything but "adequate".  The table gives the count, the rate
and its Clopper-Pearson 95 % interval, and the range of counts a binomial at
the stated level gives 95 % of the time: the level is met when the count is
inside it.

    python studies/calibration.py --runs 200 --workers 2 --out calibration.csv

Rows are appended to ``--out`` as runs finish; a rerun skips the runs already
there (resume).  The table is printed (Markdown) at the end.
"""
from __future__ import annotations

import argparse
import csv
import os
import sys
import time
import warnings
from concurrent.futures import ProcessPoolExecutor, as_completed

import numpy as np

FIELDS = ["structure", "noise", "seed", "verdict", "accepted", "model_p", "lr_p", "draws", "noise_scale", "seconds"]
NOISES = {"0.5%/3%": (0.005, 0.03), "1%/5%": (0.01, 0.05)}


def structures():
    from cre_nlp.benchmarks import STRUCTURES, building, building_sensors

    out = dict(STRUCTURES)
    out.pop("space frame", None)
    out["building 2x3"] = (lambda: building(2, 3), building_sensors(2, 3), 6)
    return out


def _one(structure, noise_name, seed, level, noise_model):
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    os.environ.setdefault("CRE_NLP_WORKERS", "1")
    warnings.simplefilter("ignore")
    from cre_nlp.diagnose import diagnose
    from cre_nlp.testdata import simulate_test

    t0 = time.perf_counter()
    build, sensors, n_modes = structures()[structure]
    model = build()
    test = simulate_test(model, list(sensors), n_modes, noise=NOISES[noise_name], seed=10_000 + seed,
                         noise_model=noise_model)
    dg = diagnose(model, test, level=level)
    nf = dg.noise_floor
    lr_p = nf.p_lr(nf.data[1]) if nf is not None and nf.data else float("nan")
    return {"structure": structure, "noise": noise_name, "seed": seed, "verdict": dg.verdict,
            "accepted": "; ".join(h["text"] for h in dg.findings()), "model_p": f"{dg.p_model:.4g}",
            "lr_p": f"{lr_p:.4g}", "draws": len(nf.eps_draws) if nf is not None else 0,
            "noise_scale": f"{dg.noise_scale:.4g}", "seconds": f"{time.perf_counter() - t0:.2f}"}


def _done(path):
    if not os.path.exists(path):
        return set()
    with open(path, newline="") as fh:
        return {(r["structure"], r["noise"], int(r["seed"])) for r in csv.DictReader(fh)}


def clopper_pearson(k, n, conf=0.95):
    from scipy import stats

    a = 1 - conf
    lo = 0.0 if k == 0 else stats.beta.ppf(a / 2, k, n - k + 1)
    hi = 1.0 if k == n else stats.beta.ppf(1 - a / 2, k + 1, n - k)
    return lo, hi


def table(path, level):
    from scipy import stats

    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    groups = {}
    for r in rows:
        groups.setdefault((r["structure"], r["noise"]), []).append(r)
    out = [(f"| structure | noise | runs | not adequate | rate (95 % CI) | binomial 95 % range at {level:g} | met | "
            "findings | unexplained error | noise statement optimistic | median draws | median time s |"),
           "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for (s, noise), rs in sorted(groups.items()):
        n = len(rs)
        k = sum(r["verdict"] != "adequate" for r in rs)
        lo, hi = clopper_pearson(k, n)
        b_lo, b_hi = int(stats.binom.ppf(0.025, n, level)), int(stats.binom.ppf(0.975, n, level))
        found = sum(bool(r["accepted"]) for r in rs)
        unexplained = sum(r["verdict"] == "model-form error" and not r["accepted"] for r in rs)
        optimistic = sum(r["verdict"] == "noise statement optimistic" for r in rs)
        out.append(f"| {s} | {noise} | {n} | {k} | {100 * k / n:.1f} % ({100 * lo:.1f}-{100 * hi:.1f} %) | "
                   f"{b_lo}-{b_hi} | {'yes' if b_lo <= k <= b_hi else 'no'} | {found} | {unexplained} | "
                   f"{optimistic} | {np.median([int(r['draws']) for r in rs]):.0f} | "
                   f"{np.median([float(r['seconds']) for r in rs]):.1f} |")
    return "\n".join(out)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=200)
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--level", type=float, default=0.01)
    ap.add_argument("--structures", nargs="+", default=None, help="default: cantilever, portal, building 2x3")
    ap.add_argument("--noise", nargs="+", choices=sorted(NOISES), default=sorted(NOISES))
    ap.add_argument("--noise-model", choices=["channel", "multiplicative"], default="channel")
    ap.add_argument("--out", default="calibration.csv")
    args = ap.parse_args(argv)
    names = args.structures or list(structures())
    jobs = [(s, nz, seed) for s in names for nz in args.noise for seed in range(args.runs)]
    done = _done(args.out)
    todo = [j for j in jobs if j not in done]
    print(f"{len(jobs)} runs, {len(jobs) - len(todo)} already in {args.out}, {len(todo)} to go", file=sys.stderr)
    new = not os.path.exists(args.out)
    t0 = time.perf_counter()
    with open(args.out, "a", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=FIELDS)
        if new:
            w.writeheader()
        with ProcessPoolExecutor(max_workers=args.workers) as ex:
            futs = {ex.submit(_one, *j, args.level, args.noise_model): j for j in todo}
            for k, f in enumerate(as_completed(futs), 1):
                row = f.result()
                w.writerow(row)
                fh.flush()
                if k % 20 == 0 or k == len(todo):
                    print(f"  {k}/{len(todo)} runs, {time.perf_counter() - t0:.0f} s", file=sys.stderr)
    print(table(args.out, args.level))


if __name__ == "__main__":
    main()
