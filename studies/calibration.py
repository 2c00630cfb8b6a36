"""The false-finding rate of ``diagnose``'s and ``update``'s noise test, against its stated level.

For each structure (the paper's cantilever, the portal frame, a plane
building of 2 bays x 3 storeys, every member in 2 elements, 12 sensors, 6
modes; the space frame of ``cre_nlp.lab`` (32 sensors, 4 modes); and the
portal frame given as FE matrices, "portal matrices": its element factors
written out as substructures by ``io.export_matrix_model`` and read back) and
each noise level, ``--runs`` tests of the *exact* model are
simulated -- its modes plus noise as a test produces it: frequencies times
1 + z f_std, shapes plus additive noise of one std per channel and mode (the
mode's largest component times the shape std; ``simulate.simulate_test``
noise model "channel"), the std stated as generated -- and diagnosed with the
defaults (level 1 %, all hypothesis kinds) -- or, with ``--command update``,
updated with ``update``'s defaults (the same noise test at 1 %; its candidates
the model's element factors).  A run is a *false alarm* when the verdict is
anything but "adequate" (``update``: when any parameter is corrected).  The
noise draws are seeded per run from the model and the test.  The table gives the count, the rate
and its Clopper-Pearson 95 % interval, and the range of counts a binomial at
the stated level gives 95 % of the time: the level is met when the count is
inside it.

    python studies/calibration.py --runs 200 --workers 2 --out calibration.csv
    python studies/calibration.py --command update --runs 200 --workers 2 --out calibration_update.csv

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

FIELDS = ["structure", "noise", "seed", "verdict", "accepted", "model_p", "lr_p", "draws", "noise_scale", "seconds",
          "command"]
NOISES = {"0.5%/3%": (0.005, 0.03), "1%/5%": (0.01, 0.05)}


def structures():
    from cre_nlp.lab import STRUCTURES, building, building_sensors

    out = dict(STRUCTURES)
    out["building 2x3"] = (lambda: building(2, 3), building_sensors(2, 3), 6)
    _, sensors, n_modes = STRUCTURES["portal"]
    out["portal matrices"] = (_portal_matrices, sensors, n_modes)
    return out


_MATRICES = {}


def _portal_matrices():
    """The portal frame as FE matrices (its element factors as substructures), once per process."""
    if "portal" not in _MATRICES:
        import tempfile

        from cre_nlp.io import export_matrix_model, load_matrix_model
        from cre_nlp.lab import portal

        folder = tempfile.mkdtemp(prefix="portal_matrices_")
        _MATRICES["portal"] = load_matrix_model(export_matrix_model(portal().parametric(), folder))
    return _MATRICES["portal"]


def _one(structure, noise_name, seed, level, noise_model, command="diagnose"):
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    os.environ.setdefault("CRE_NLP_WORKERS", "1")
    warnings.simplefilter("ignore")
    from cre_nlp import diagnose
    from cre_nlp.data import simulate_test

    t0 = time.perf_counter()
    build, sensors, n_modes = structures()[structure]
    model = build()
    test = simulate_test(model, list(sensors), n_modes, noise=NOISES[noise_name], seed=10_000 + seed,
                         noise_model=noise_model)
    if command == "update":
        return _one_update(model, test, structure, noise_name, seed, level, t0)
    dg = diagnose(model, test, level=level)
    nf = dg.noise_floor
    lr_p = nf.p_lr(nf.data[1]) if nf is not None and nf.data else float("nan")
    return {"structure": structure, "noise": noise_name, "seed": seed, "verdict": dg.verdict,
            "accepted": "; ".join(h["text"] for h in dg.findings()), "model_p": f"{dg.p_model:.4g}",
            "lr_p": f"{lr_p:.4g}", "draws": len(nf.eps_draws) if nf is not None else 0,
            "noise_scale": f"{dg.noise_scale:.4g}", "seconds": f"{time.perf_counter() - t0:.2f}",
            "command": "diagnose"}


def _one_update(model, test, structure, noise_name, seed, level, t0):
    from cre_nlp import Staged, update

    res = update(model, test, Staged(level=level))
    nf = res.noise_floor
    changed = [f"{k}: {f:.4g}" for _, k, f in res.corrections()]
    p_model = nf.p_model if nf is not None and nf.data else float("nan")
    lr_p = nf.p_lr(nf.data[1]) if nf is not None and nf.data else float("nan")
    return {"structure": structure, "noise": noise_name, "seed": seed,
            "verdict": "corrected" if changed else "adequate", "accepted": "; ".join(changed),
            "model_p": f"{p_model:.4g}", "lr_p": f"{lr_p:.4g}", "draws": len(nf.eps_draws) if nf is not None else 0,
            "noise_scale": f"{res.noise_scale:.4g}", "seconds": f"{time.perf_counter() - t0:.2f}",
            "command": "update"}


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
            "runs with a finding | median draws | median time s |"),
           "|---|---|---|---|---|---|---|---|---|---|"]
    for (s, noise), rs in sorted(groups.items()):
        n = len(rs)
        k = sum(r["verdict"] != "adequate" for r in rs)
        lo, hi = clopper_pearson(k, n)
        b_lo, b_hi = int(stats.binom.ppf(0.025, n, level)), int(stats.binom.ppf(0.975, n, level))
        found = sum(bool(r["accepted"]) for r in rs)
        out.append(f"| {s} | {noise} | {n} | {k} | {100 * k / n:.1f} % ({100 * lo:.1f}-{100 * hi:.1f} %) | "
                   f"{b_lo}-{b_hi} | {'yes' if b_lo <= k <= b_hi else 'no'} | {found} | "
                   f"{np.median([int(r['draws']) for r in rs]):.0f} | {np.median([float(r['seconds']) for r in rs]):.1f} |")
    return "\n".join(out)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=200)
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--level", type=float, default=0.01)
    ap.add_argument("--structures", nargs="+", default=None,
                    help="default: cantilever, portal, space frame, building 2x3, portal matrices")
    ap.add_argument("--command", choices=["diagnose", "update"], default="diagnose")
    ap.add_argument("--noise", nargs="+", choices=sorted(NOISES), default=sorted(NOISES))
    ap.add_argument("--noise-model", choices=["channel", "multiplicative"], default="channel")
    ap.add_argument("--out", default="calibration.csv")
    args = ap.parse_args(argv)
    names = args.structures or list(structures())
    jobs = [(s, nz, seed) for s in names for nz in args.noise for seed in range(args.runs)]
    resumable.run(jobs, _one, args.out, FIELDS, ("structure", "noise", "seed"), args.workers,
                  (args.level, args.noise_model, args.command))
    print(table(args.out, args.level))


if __name__ == "__main__":
    main()
