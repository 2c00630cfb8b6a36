"""A braced space frame given as FE matrices: two braces removed and a beam-column joint released.

The model is ``lab.braced_model()``: 40 stiffness substructures (32 braces,
the columns of each storey, the beams of each floor), 216 DOFs, 16
horizontal sensors, 6 modes.  The "real" structure (``lab.braced_real``)
has braces 3 and 12 at factor 0 (storeys 1 and 2 of the facade y = 6 m) and
the joint of floor 1 at column line (1, 0) released about the x beam's
bending axis (``lab.braced_joint()``): a hinge the matrices cannot represent,
so its part of the data is a model-form residual no substructure factor
should take up.  ``diagnose`` runs on the substructure hypotheses alone (an
FE code's matrices without a node map), with its defaults otherwise
(selection "auto"), and with the sparse selection on exact data, on

* exact data and data with 0.5 % frequency / 3 % shape noise (additive, one
  std per channel and mode: ``simulate_test``'s "channel" noise),
* the std stated in the test, or not (diagnose then assumes 0.5 % / 3 %),
* the default factor bounds (0.05, 10) and bounds (0, 10) (a member that may
  vanish: the model's own bounds, as a model file gives them).

Per run: the verdict, the accepted factors (those at a bound marked), how
many accepted factors are not the removed braces (the target: at most 2),
whether both removed braces are found (accepted below 0.25), how many the
final fit did not need, and the time.

    python studies/matrix_case.py [--runs exact-assumed noisy-stated ...] [--seed 1]
"""
from __future__ import annotations

import argparse
import os
import time
import warnings

REMOVED = (3, 12)
NOISE = (0.005, 0.03)
#: name -> (noise, std stated, bounds, selection)
RUNS = {
    "exact-assumed": ((0.0, 0.0), False, None, "auto"),
    "exact-assumed-0": ((0.0, 0.0), False, (0.0, 10.0), "auto"),
    "noisy-stated": (NOISE, True, None, "auto"),
    "noisy-stated-0": (NOISE, True, (0.0, 10.0), "auto"),
    "noisy-assumed": (NOISE, False, None, "auto"),
    "noisy-assumed-0": (NOISE, False, (0.0, 10.0), "auto"),
    "exact-assumed-sparse": ((0.0, 0.0), False, None, "sparse"),
    "exact-assumed-0-sparse": ((0.0, 0.0), False, (0.0, 10.0), "sparse"),
}
#: diagnose's default settings at level 1 % (``decide.rules.level_settings``), the selection chosen
LEVEL = {"max_stages": 4, "floor_rule": "level", "level": 0.01, "noise_floor_draws": 199}


def _number(v):
    return "0" if abs(v) < 1e-9 else f"{v:.3g}"


def one(name, seed):
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    warnings.simplefilter("ignore")
    from cre_nlp import Staged, diagnose
    from cre_nlp.lab import braced_joint, braced_model, braced_test

    noise, stated, bounds, selection = RUNS[name]
    model = braced_model(bounds=bounds)
    test = braced_test(REMOVED, (braced_joint(),), noise=noise, seed=seed, stated=stated)
    t0 = time.perf_counter()
    strategy = None if selection == "auto" else Staged(selection=selection, **LEVEL)
    dg = diagnose(model, test, kinds=("element",), strategy=strategy)
    seconds = time.perf_counter() - t0
    acc = {h.key[0]: h.to_dict() for h in dg.accepted}
    removed = {f"brace_{k}" for k in REMOVED}
    found = all(n in acc and acc[n]["value"] < 0.25 for n in removed)
    others = [n for n in acc if n not in removed]
    words = ", ".join(f"{n} {_number(d['value'])}" + (f" (at its {d['at_bound']} bound)" if d.get("at_bound") else "")
                      for n, d in sorted(acc.items()))
    not_needed = sum("not needed by the final fit" in h.text for h in dg.hypotheses if not h.accepted)
    return {"run": name, "verdict": dg.verdict, "accepted": words or "none", "others": len(others),
            "found": found, "dropped": not_needed, "seconds": seconds, "selection": dg.result.selection}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", nargs="+", choices=sorted(RUNS), default=list(RUNS))
    ap.add_argument("--seed", type=int, default=1, help="the noise draw of the noisy runs")
    args = ap.parse_args(argv)
    rows = []
    for name in args.runs:
        row = one(name, args.seed)
        rows.append(row)
        print(f"{row['run']}: {row['verdict']}; selection {row['selection']}; accepted: {row['accepted']}; "
              f"{row['others']} other than the removed braces; removed braces found: {row['found']}; "
              f"{row['dropped']} dropped as not needed by the final fit; {row['seconds']:.0f} s", flush=True)
    print()
    print("| run | selection | verdict | accepted factors | others (target <= 2) | removed braces found | "
          "dropped as not needed | s |")
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['run']} | {r['selection']} | {r['verdict']} | {r['accepted']} | {r['others']} | "
              f"{'yes' if r['found'] else 'no'} | {r['dropped']} | {r['seconds']:.0f} |")


if __name__ == "__main__":
    main()
