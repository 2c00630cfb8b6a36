"""Footbridge (SMU steel pedestrian bridge): leave-one-mode-out cross-validation.

For each of the 5 measured modes: update the model (cases/footbridge.py
settings) with the other 4 modes, then predict the held-out mode -- its
frequency error and its MAC against its paired FE mode, for the nominal and
the updated model.  The held-out mode is paired by MAC among the FE modes
(Hungarian assignment of all 5 test shapes, as in the update; this uses the
held-out shape for the pairing only).  Then the same table for the update
with all 5 modes (in-sample: not a prediction).

Then the maximum-likelihood fit (stated std) with all 17 factors free, from
the nominal model: can any set of the candidates explain the data?  The
figures: studies/results/README.md, "Steel footbridge".  ``--rule share``
runs the CRE share rule instead of the case's noise test at level 1 %.

Data: GPL-3.0, read at run time (see cases/footbridge.py; CRE_NLP_SMU_DATA).
Run:  python studies/footbridge_cv.py [--rule level|share] [--r 0.1] [--max-stages N] [--hold 1 2 ...]
Each update takes 3-8 min (rule level) or 40-100 s (rule share) on a 2-core machine.
"""
import argparse
import dataclasses
import importlib.util
import pathlib
import sys
import time
import warnings

import numpy as np

from cre_nlp.data import PairingWarning, pair_modes

ROOT = pathlib.Path(__file__).resolve().parents[1]


def load_case():
    spec = importlib.util.spec_from_file_location("footbridge_case", ROOT / "cases" / "footbridge.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def paired(pm, test, p, n_fe=10):
    """(FE frequency, MAC) paired to every test mode, for parameters p."""
    idx = pm.sensor_index(test.sensors, test.source)
    modes = pm.modes(n_fe, p=p)
    pr = pair_modes(test.shapes, modes.phi[idx, :], warn=False)
    return modes.freq[pr.fe], pr.mac, pr.fe


def changed(res, threshold=0.01):
    f = res.findings(threshold)
    return ", ".join(f"{x['name']} x{x['factor']:.3f}" for x in f) or "none"


def held_out(case, pm, test, k, strategy, progress=None):
    """Update with every mode but k; the prediction of mode k before and after."""
    keep = [i for i in range(test.n_modes) if i != k]
    t0 = time.perf_counter()
    res = case.update_footbridge(pm, test.subset(keep), strategy=strategy, progress=progress)
    f0, mac0, fe0 = paired(pm, test, None)
    f1, mac1, fe1 = paired(pm, test, res.p)
    fm, sd = test.freq[k], test.freq_std[k]
    return {"mode": k + 1, "f": fm, "std": sd, "fe_before": fe0[k] + 1, "fe_after": fe1[k] + 1,
            "err_before": 100 * (f0[k] - fm) / fm, "err_after": 100 * (f1[k] - fm) / fm,
            "abs_hz_before": abs(f0[k] - fm), "abs_hz_after": abs(f1[k] - fm),
            "mac_before": mac0[k], "mac_after": mac1[k], "changed": changed(res),
            "stop": res.stop_reason, "seconds": time.perf_counter() - t0, "p": res.p.copy()}


def table(rows, title):
    out = [title, "",
           ("| held-out mode | f measured (Hz) | f std (Hz) | error before (%) | error after (%) | "
            "error before / std | error after / std | MAC before | MAC after | parameters changed |"),
           "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        zb, za = (r["err_before"] * r["f"] / 100 / r["std"], r["err_after"] * r["f"] / 100 / r["std"])
        fe = f"FE {r['fe_before']}" + ("" if r["fe_after"] == r["fe_before"] else f" -> FE {r['fe_after']}")
        out.append(f"| {r['mode']} ({fe}) | {r['f']:.3f} | {r['std']:.3f} | {r['err_before']:+.2f} | "
                   f"{r['err_after']:+.2f} | {zb:+.1f} | {za:+.1f} | {r['mac_before']:.3f} | {r['mac_after']:.3f} | "
                   f"{r['changed']} |")
    return "\n".join(out)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--r", type=float, default=None, help="confidence r (default: the case's)")
    ap.add_argument("--max-stages", type=int, default=None)
    ap.add_argument("--hold", type=int, nargs="+", default=None, help="held-out modes (1-based), default all")
    ap.add_argument("--no-full", action="store_true", help="skip the update with all 5 modes")
    ap.add_argument("--rule", choices=("level", "share"), default="level",
                    help="the stopping rule: the case's noise test at level 1 %% (default) or the CRE share "
                         "rule against 8 noise draws (the library's update default)")
    ap.add_argument("--no-all-free", action="store_true", help="skip the fit with all 17 factors free")
    ap.add_argument("--verbose", action="store_true", help="progress lines of every update")
    args = ap.parse_args(argv)
    warnings.simplefilter("ignore", PairingWarning)
    case = load_case()
    pm, test = case.pm, case.test
    strategy = case.strategy
    if args.rule == "share":
        strategy = dataclasses.replace(strategy, floor_rule="z99", noise_floor_draws=8, min_gain=0.05,
                                       max_stages=3)
    if args.r is not None:
        strategy = dataclasses.replace(strategy, r=(args.r,))
    if args.max_stages is not None:
        strategy = dataclasses.replace(strategy, max_stages=args.max_stages)
    say = (lambda s: print("    " + s, file=sys.stderr, flush=True)) if args.verbose else None
    hold = [h - 1 for h in (args.hold or range(1, test.n_modes + 1))]
    print(f"Footbridge leave-one-mode-out CV: r = {strategy.r}, max_stages = {strategy.max_stages}, "
          f"max_per_stage = {strategy.max_per_stage}, rule {strategy.floor_rule}, min_gain = {strategy.min_gain}, "
          f"at most {strategy.noise_floor_draws} noise draws")
    rows = []
    for k in hold:
        r = held_out(case, pm, test, k, strategy, progress=say)
        rows.append(r)
        print(f"  held out mode {k + 1}: {r['seconds']:.0f} s; {r['changed']}; stop: {r['stop']}", file=sys.stderr,
              flush=True)
    print()
    print(table(rows, "Held-out prediction (update with the other 4 modes); errors also in the held-out "
                      "frequency's std."))
    better = sum(r["abs_hz_after"] < r["abs_hz_before"] for r in rows)
    worse = [r["mode"] for r in rows if r["abs_hz_after"] - r["abs_hz_before"] > r["std"]]
    print()
    print(f"Held-out frequency closer to the test in {better} of {len(rows)} modes; "
          f"worse by more than its std: {worse or 'none'}; "
          f"mean |error| {np.mean([abs(r['err_before']) for r in rows]):.2f}% -> "
          f"{np.mean([abs(r['err_after']) for r in rows]):.2f}%")
    if not args.no_full:
        t0 = time.perf_counter()
        res = case.update_footbridge(pm, test, strategy=strategy, progress=say)
        f0, mac0, fe0 = paired(pm, test, None)
        f1, mac1, fe1 = paired(pm, test, res.p)
        full = [{"mode": k + 1, "f": test.freq[k], "std": test.freq_std[k], "fe_before": fe0[k] + 1,
                 "fe_after": fe1[k] + 1, "err_before": 100 * (f0[k] - test.freq[k]) / test.freq[k],
                 "err_after": 100 * (f1[k] - test.freq[k]) / test.freq[k],
                 "abs_hz_before": abs(f0[k] - test.freq[k]), "abs_hz_after": abs(f1[k] - test.freq[k]),
                 "mac_before": mac0[k], "mac_after": mac1[k], "changed": changed(res)}
                for k in range(test.n_modes)]
        print()
        print(table(full, f"Update with all 5 modes (in-sample, not a prediction; {time.perf_counter() - t0:.0f} s; "
                          f"stop: {res.stop_reason})"))
        print()
        print("\n".join(consistency(res.mode_consistency, "The update's residuals (all 5 modes) in the stated std")))
    if not args.no_all_free:
        print()
        print("\n".join(all_free(pm, test, strategy)))


def consistency(rows, title):
    out = [title, "", "| mode | frequency error / std | shape chi2 / dof | beyond its std (level 1 %) |",
           "|---|---|---|---|"]
    for r in rows:
        out.append(f"| {r['mode']} | {r['freq_z']:+.1f} | {r['shape_chi2']:.0f} / {r['dof']} | "
                   f"{'yes' if r['beyond'] else 'no'} |")
    return out


def all_free(pm, test, strategy):
    """Can the candidates explain the data at all?  The maximum-likelihood fit (stated std)
    with all 17 factors free within their bounds, from the nominal model; its residuals."""
    from cre_nlp.decide import mode_consistency, refine, stds, weights

    t0 = time.perf_counter()
    all_ = tuple(range(pm.n_params))
    p, c0, c1 = refine(pm, test, np.zeros(pm.n_params), all_, {}, weights(test), strategy.bounds)
    rows, scale = mode_consistency(pm, test, p, stds(test), n_params=pm.n_params)
    f, _, _ = paired(pm, test, p)
    lohi = np.asarray(pm.factor_bounds(strategy.bounds), float)
    at = [pm.parameters[j].key[0] for j in all_ if np.any(np.isclose(1 + p[j], lohi[j], rtol=1e-6))]
    out = consistency(rows, f"All {pm.n_params} factors free (maximum likelihood in the stated std, from the nominal; "
                            f"chi2 {c0:.0f} -> {c1:.0f}, noise scale {scale:.2f}; {time.perf_counter() - t0:.0f} s)")
    out.append("")
    out.append("frequency errors (%): " + ", ".join(f"{100 * (f[i] - test.freq[i]) / test.freq[i]:+.2f}"
                                                   for i in range(test.n_modes)))
    out.append("factors: " + ", ".join(f"{pm.parameters[j].key[0]} x{1 + p[j]:.3f}" for j in all_))
    if at:
        out.append(f"at a bound: {', '.join(at)}")
    return out


if __name__ == "__main__":
    main()
