"""Noisy cantilever (Ladeveze et al. 1994, Fig. 1, I_8 doubled) over many seeds.

Prints, per noise level: the raw CRE map's hit rate (element 8 ranked first),
the selection's hit rate (the first parameter selected is element 8's I, or
element 8 with any type), how often a finding is reported, the I_8 factor
spread when found, and the false-positive rate on the exact model with the
same noise.  Run:  python studies/cantilever_noise.py [--seeds 20]
"""
import argparse
import time
import warnings

import numpy as np

from cre_nlp import Frame2D, update
from cre_nlp.data import MODERATE_NOISE, PAPER_NOISE, simulate_test

MODEL = Frame2D.beam(1.80, 15, 2e11, 1e-4, 8.33e-10, 7800, clamp=0)
REAL = MODEL.with_factors({(8, "I"): 2.0})
SENSORS = [(n, "uy") for n in (3, 5, 7, 9, 11, 13, 15)]


def one(noise, seed, real=REAL):
    test = simulate_test(real, SENSORS, 5, noise=noise, seed=seed)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = update(MODEL, test)
    st = res.stages[0]
    L = st.localization
    first = st.scores[0].key if st.scores else None
    found = {(f["element"], f["type"]): f["factor"] for f in res.findings()}
    f_meas, _, f_upd = res.frequencies()
    alone = next((sc.factor_alone for sc in st.scores if sc.key == (8, "I")), float("nan"))
    return {"map_hit": L.zone_names[L.ranking()[0]] == 8, "first": first, "found": found, "alone": alone,
            "max_df": float(np.max(np.abs(f_upd - f_meas) / f_meas) * 100)}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=20)
    args = ap.parse_args()
    rows = []
    for name, noise in (("moderate (0.5% f, 3% shapes)", MODERATE_NOISE), ("paper (2% f, 10% shapes)", PAPER_NOISE)):
        t0 = time.perf_counter()
        runs = [one(noise, s) for s in range(args.seeds)]
        nulls = [one(noise, 1000 + s, real=MODEL) for s in range(args.seeds)]
        n = len(runs)
        fac = np.array([r["found"][(8, "I")] for r in runs if (8, "I") in r["found"]])
        rows.append((name, {
            "map ranks element 8 first": sum(r["map_hit"] for r in runs) / n,
            "best candidate is element 8 (any type)": sum(r["first"] is not None and r["first"][0] == 8 for r in runs) / n,
            "best candidate is I_8": sum(r["first"] == (8, "I") for r in runs) / n,
            "I_8 reported as a finding": len(fac) / n,
            "other (wrong) findings, share of runs": sum(any(k != (8, "I") for k in r["found"]) for r in runs) / n,
            "I_8 factor median": float(np.median(fac)) if len(fac) else float("nan"),
            "I_8 factor 10-90%": (f"{np.percentile(fac, 10):.3f}-{np.percentile(fac, 90):.3f}" if len(fac) else "-"),
            "I_8 factor std": float(np.std(fac)) if len(fac) else float("nan"),
            "I_8 factor if freed alone (all runs): median": float(np.nanmedian([r["alone"] for r in runs])),
            "I_8 factor if freed alone: 10-90%": "{:.3f}-{:.3f}".format(*np.nanpercentile([r["alone"] for r in runs], [10, 90])),
            "exact model: runs with a (false) finding": sum(bool(r["found"]) for r in nulls) / n,
            "seconds per run": (time.perf_counter() - t0) / (2 * n),
        }))
    print(f"Noisy cantilever, I_8 x 2, {args.seeds} seeds (0..{args.seeds - 1}; exact-model runs: seeds 1000+)")
    print(f"| quantity | {' | '.join(r[0] for r in rows)} |")
    print(f"|---|{'---|' * len(rows)}")
    for k in rows[0][1]:
        vals = [r[1][k] for r in rows]
        print(f"| {k} | " + " | ".join(f"{v:.3f}" if isinstance(v, float) else str(v) for v in vals) + " |")


if __name__ == "__main__":
    main()
