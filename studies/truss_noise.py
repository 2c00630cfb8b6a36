"""Noisy truss (HYPOTHETICAL geometry, cases/garteur_truss.py): Table 1's 11
parameters with the paper's noise, over seeds; compared with the paper's
Tables 5 and 6 (which come from the paper's own geometry, one noisy run).

Per seed: the final factor of each Table 1 parameter, the other parameters
moved by more than 2%, the final frequency errors of modes 1-5, eps^q, time.
Then the median over seeds next to the simulated factors and Table 5.

Run:  python studies/truss_noise.py [--seeds 0 1 2 3 4] [--noise 0.02 0.10]
          [--selection sparse|greedy] [--r 0.1 0.1 0.05] [--weighting auto|guyan|std]
          [--max-stages 3]
Not part of the test suite (about a minute per seed here).
"""
import argparse
import pathlib
import sys
import time
import warnings

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from cre_nlp import Staged, update
from cre_nlp.cli import load_case
from cre_nlp.data import PAPER_NOISE, simulate_test

CASE = load_case(str(ROOT / "cases" / "garteur_truss.py"))
KEYS = [(6, "I"), (7, "I"), (17, "I"), (18, "I"), (19, "I"), (20, "I"), (21, "I"), (22, "I"),
        (6, "A"), (7, "A"), (8, "A")]


def one(seed, noise, strategy):
    test = simulate_test(CASE.real, sensors=CASE.SENSORS, n_modes=10, noise=noise, seed=seed)
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = update(CASE.model, test, strategy)
    fac = CASE.factors(res)
    others = {k: f for k, f in fac.items() if k not in CASE.TABLE_1 and abs(f - 1) > 0.02}
    return {"seed": seed, "factors": {k: fac[k] for k in KEYS}, "others": others,
            "df0": CASE.frequency_errors(res, "initial")[:5], "df": CASE.frequency_errors(res, "updated")[:5],
            "eps0": res.global_error_initial, "eps": res.global_error_final, "stages": len(res.stages),
            "stop": res.stop_reason, "seconds": time.perf_counter() - t0}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    ap.add_argument("--noise", type=float, nargs=2, default=list(PAPER_NOISE), metavar=("FREQ", "SHAPE"))
    ap.add_argument("--selection", default="sparse", choices=("sparse", "greedy"))
    ap.add_argument("--r", type=float, nargs="+", default=None)
    ap.add_argument("--weighting", default="auto", choices=("auto", "guyan", "std"))
    ap.add_argument("--max-stages", type=int, default=3)
    args = ap.parse_args()
    kw = {"max_stages": args.max_stages, "selection": args.selection, "weighting": args.weighting}
    if args.r:
        kw["r"] = tuple(args.r)
    if args.selection == "greedy":
        kw["max_per_stage"] = 4
    strategy = Staged(**kw)
    noise = tuple(args.noise)
    print(f"HYPOTHETICAL truss, Table 1, noise {noise[0]:g} (frequencies) / {noise[1]:g} (shape components), "
          f"Gaussian multiplicative; {strategy}")
    runs = []
    for s in args.seeds:
        r = one(s, noise, strategy)
        runs.append(r)
        print(f"seed {s}: eps^q {r['eps0']:.4g} -> {r['eps']:.4g}, {r['stages']} stages, {r['seconds']:.0f} s; "
              f"{r['stop']}", flush=True)
    w = 8
    print("\nFinal factors (factor on the model's value)")
    print(f"  {'parameter':<10}{'simulated':>{w + 2}}{'paper T5':>{w + 2}}" + "".join(f"{'seed ' + str(r['seed']):>{w}}" for r in runs)
          + f"{'median':>{w}}")
    for k in KEYS:
        paper = CASE.PAPER_TABLE_5.get(k)
        vals = [r["factors"][k] for r in runs]
        print(f"  {k[1] + '_' + str(k[0]):<10}{CASE.TABLE_1[k]:>{w + 2}.3f}"
              + (f"{paper:>{w + 2}.3f}" if paper else f"{'-':>{w + 2}}")
              + "".join(f"{v:>{w}.3f}" for v in vals) + f"{np.median(vals):>{w}.3f}")
    print("  others moved > 2%: " + "; ".join(
        f"seed {r['seed']}: " + (", ".join(f"{k[1]}_{k[0]} {f:.2f}" for k, f in sorted(r["others"].items()))
                                 or "none") for r in runs))
    print("\nFrequency errors df/f % (modes 1-5), initial -> final")
    print(f"  {'':<10}" + "".join(f"{'mode ' + str(i):>{w}}" for i in range(1, 6)) + f"{'max |.|':>{w + 1}}")
    print(f"  {'paper T2':<10}" + "".join(f"{v:>{w}.2f}" for v in CASE.PAPER_TABLE_2)
          + f"{max(abs(v) for v in CASE.PAPER_TABLE_2):>{w + 1}.2f}")
    print(f"  {'paper T6':<10}" + "".join(f"{v:>{w}.2f}" for v in CASE.PAPER_TABLE_6)
          + f"{max(abs(v) for v in CASE.PAPER_TABLE_6):>{w + 1}.2f}")
    for r in runs:
        print(f"  {'seed ' + str(r['seed']) + ' in':<10}" + "".join(f"{v:>{w}.2f}" for v in r["df0"])
              + f"{np.max(np.abs(r['df0'])):>{w + 1}.2f}")
        print(f"  {'  final':<10}" + "".join(f"{v:>{w}.2f}" for v in r["df"]) + f"{np.max(np.abs(r['df'])):>{w + 1}.2f}")
    t = [r["seconds"] for r in runs]
    print(f"\nseconds per seed: median {np.median(t):.0f} (min {min(t):.0f}, max {max(t):.0f})")


if __name__ == "__main__":
    main()
