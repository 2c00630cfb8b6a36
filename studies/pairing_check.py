"""Pairing where the model's modes look alike at the sensors: a space frame test of our own.

The steel space frame of ``cre_nlp.lab`` (1 x 1 bay, 3 storeys, every member in 2
elements, lumped mass) with the lab's horizontal accelerometers (``space_sensors``: ux, uy
at the four corners of every floor and at mid-height of the corner columns, 48 channels).
At those sensors groups of the nominal model's modes look alike: mode 11 (18.6 Hz) has
MAC 0.996 with mode 5, 8 % below it, and 0.93 with mode 26, 61 % above; mode 23 MAC 0.995
with mode 16, 12 % below; pairing by MAC alone can take one for another.  The test
gives the real structure's first 6 modes that the sensors see (at least 20 % of the best
seen mode's amplitude there) and that no two of which look alike (MAC < 0.5 between them),
as a test engineer would report them.

Hidden effects: a 400 kg mass at the top floor's far corner (lumped), the bending stiffness
E Iy of the lower half of a ground-floor column halved (element 1), and a flexible base
(node 0 about y, 5 E Iy / h).  Each is checked to be at least twice its detectable size:
with the exact data and the std stated, the nominal model's chi2 is the effect's
noncentrality lambda; the detectable noncentrality lambda_80 is the one a one-parameter
likelihood-ratio test at level / 2, Bonferroni over every hypothesis of the diagnosis,
detects with power 80 % (a conservative bound of the Monte Carlo test's); lambda grows as
the square of the size, so the effect is sqrt(lambda / lambda_80) times its detectable
size (printed).

Runs: each effect and the exact model ("null") from exact data (std stated, no noise: one
run, the same for every seed) and with 0.5 % / 3 % additive channel noise (std stated),
seeds 1-10; ``diagnose`` with defaults.  A run *finds* the effect when its kind and place
is accepted or among the named alternatives of an accepted finding; a null run is right
when judged "adequate".  Also counted: runs judged "adequate" while the model's chi2 has
p below the level.

    OPENBLAS_NUM_THREADS=1 python studies/pairing_check.py --workers 2 --out studies/results/pairing_check.csv

Rows are appended as runs finish (a rerun resumes); the table is printed at the end.
"""
from __future__ import annotations

import argparse
import csv
import os
import time
import warnings

import resumable

FIELDS = ["effect", "data", "seed", "verdict", "found", "p_model", "chi2_before", "dof", "multiple", "pairing",
          "findings", "seconds"]
NOISE = (0.005, 0.03)
LEVEL = 0.01
BAYS = (1, 1)
STOREYS = 3
N_MODES = 6
EFFECTS = ("null", "corner mass", "column Iy down", "flexible base")


def _setup(effect_name):
    """(nominal frame, real frame, sensors, expected causes)."""
    from cre_nlp.lab import HEB260, STEEL_3D, Effect, space_building, space_joint, space_sensors

    bays = BAYS
    model = space_building(bays=bays, storeys=STOREYS)
    sensors = list(space_sensors(bays, STOREYS, 2))
    top = space_joint(bays, 1, 1, STOREYS)
    eff = {"null": Effect("null", "pairing"),
           "corner mass": Effect("corner mass", "pairing", masses=((top, 400.0),)),
           "column Iy down": Effect("column Iy down", "pairing", factors=((1, "Iy", 0.5),)),
           "flexible base": Effect("flexible base", "pairing",
                                   support_springs=((0, "ry", 5 * STEEL_3D["E"] * HEB260["Iy"] / 3.0),))}[effect_name]
    return model, eff.real(model), sensors, eff.expected()


def test_modes(real, sensors):
    """The real structure's first ``N_MODES`` modes the sensors see, no two alike (0-based)."""
    import numpy as np

    from cre_nlp.data import mac, simulate_test

    full = simulate_test(real, sensors, 30)
    seen = np.linalg.norm(full.shapes, axis=0)
    auto = mac(full.shapes, full.shapes)
    pick = []
    for k in range(full.n_modes):
        if seen[k] >= 0.2 * seen.max() and all(auto[k, j] < 0.5 for j in pick):
            pick.append(k)
        if len(pick) == N_MODES:
            break
    return pick


def _test(real, sensors, modes, data, seed):
    from cre_nlp.data import TestData, simulate_test

    noisy = simulate_test(real, sensors, len(modes), noise=NOISE, seed=seed, mode_list=modes, noise_model="channel")
    if data == "noisy":
        return noisy
    exact = simulate_test(real, sensors, len(modes), mode_list=modes)
    return TestData(exact.sensors, exact.freq, exact.shapes, freq_std=NOISE[0] * exact.freq,
                    shape_std=noisy.shape_std, source="exact data, std stated")


def _lambda_80(n_hyp):
    """The noncentrality a one-parameter LR test at LEVEL / 2 / n_hyp detects with power 0.8."""
    from scipy import optimize, stats

    crit = stats.chi2.isf(LEVEL / 2 / n_hyp, 1)
    return optimize.brentq(lambda lam: stats.ncx2.sf(crit, 1, lam) - 0.8, 1e-6, 1e4)


def _one(effect_name, data, seed):
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    warnings.simplefilter("ignore")
    from cre_nlp import diagnose

    t0 = time.perf_counter()
    model, real, sensors, expected = _setup(effect_name)
    modes = test_modes(real, sensors)
    test = _test(real, sensors, modes, data, int(seed))
    dg = diagnose(model, test, level=LEVEL)
    acc = dg.findings()
    named = acc + [a for h in acc for a in h["alternatives"]]
    found = (dg.verdict == "adequate") if not expected else all(any(ex.matches(h) for h in named) for ex in expected)
    before = (dg.chi2 or {}).get("before") or {}
    multiple = ""
    if data == "exact" and expected and before:
        multiple = f"{(before['chi2'] / _lambda_80(len(dg.hypotheses))) ** 0.5:.3g}"
    pr = dg.result.initial_pairing
    return {"effect": effect_name, "data": data, "seed": seed, "verdict": dg.verdict, "found": int(found),
            "p_model": f"{dg.p_model:.4g}", "chi2_before": f"{before.get('chi2', float('nan')):.5g}",
            "dof": before.get("dof", ""), "multiple": multiple,
            "pairing": " ".join(str(k + 1) for k in pr.fe) + f" (test modes {' '.join(str(k + 1) for k in modes)})",
            "findings": "; ".join(h["text"] for h in acc)[:400], "seconds": f"{time.perf_counter() - t0:.1f}"}


def table(path):
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    out = ["| hidden effect | data | runs | found (or adequate, null) | x detectable size | adequate with p < level |",
           "|---|---|---|---|---|---|"]
    for e in EFFECTS:
        for data in ("exact", "noisy"):
            rs = [r for r in rows if r["effect"] == e and r["data"] == data]
            if not rs:
                continue
            mult = [r["multiple"] for r in rs if r["multiple"]]
            bad = sum(r["verdict"] == "adequate" and float(r["p_model"]) < LEVEL for r in rs)
            out.append(f"| {e} | {data} | {len(rs)} | {sum(int(r['found']) for r in rs)}/{len(rs)} | "
                       f"{mult[0] if mult else '-'} | {bad} |")
    return "\n".join(out)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--out", default="pairing_check.csv")
    ap.add_argument("--table", action="store_true", help="print the table of --out and stop")
    a = ap.parse_args(argv)
    if not a.table:
        jobs = [(e, "exact", 0) for e in EFFECTS]
        jobs += [(e, "noisy", s) for s in range(1, a.seeds + 1) for e in EFFECTS]
        resumable.run(jobs, _one, a.out, FIELDS, ("effect", "data", "seed"), a.workers)
    print(table(a.out))


if __name__ == "__main__":
    main()
