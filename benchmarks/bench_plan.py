"""How ``plan`` scales: time on plane building frames with 100 candidate sensors, every default hypothesis.

    OPENBLAS_NUM_THREADS=1 python benchmarks/bench_plan.py                 # 1,000 DOFs, median of 3
    OPENBLAS_NUM_THREADS=1 python benchmarks/bench_plan.py --sizes 1000 3000 10000 --repeat 1

The structures are ``cre_nlp.lab.structures.building(bays, storeys)`` (steel, bases clamped,
every member in 2 elements): (9, 12) has 1,044 free DOFs, (16, 20) 3,000 and (24, 45) 9,990.
Each plan targets 6 modes at 0.5 % / 3 % (channel noise) with every default hypothesis kind
(element I and A, point masses, support and hinge springs: about 1.8 x the DOFs), 100
candidate sensor DOFs (ux and uy drawn without replacement, seed 0), a planned set of the first
20 of them, and places 20 sensors among the 100.  Reported per size: DOFs, hypotheses, the
wall time of ``plan`` (median over ``--repeat`` runs) and of its sensitivities, and the time of
scipy's ``eigsh`` (6 modes, shift-invert) of the same model in the same run, and the ratio.
Timings are printed, never checked: the machine may be shared.

Target: at most 10 s at 1,000 DOFs with 100 candidates and every default hypothesis.
"""
from __future__ import annotations

import argparse
import os
import statistics
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

SIZES = {1000: (9, 12), 3000: (16, 20), 10000: (24, 45)}


def _eigsh_seconds(pm):
    import scipy.sparse.linalg as spla

    t0 = time.perf_counter()
    spla.eigsh(pm.K(), k=6, M=pm.M(), sigma=0.0, which="LM")
    return time.perf_counter() - t0


def one(size, repeat):
    import numpy as np

    from cre_nlp import plan
    from cre_nlp.lab import building

    frame = building(*SIZES[size])
    pm = frame.parametric()
    labels = [lab for lab in pm.dof_labels if lab[1] in ("ux", "uy")]
    pick = np.random.default_rng(0).choice(len(labels), 100, replace=False)
    cands = [labels[i] for i in sorted(pick)]
    times, sens = [], []
    for _ in range(repeat):
        t0 = time.perf_counter()
        pl = plan(frame, 6, noise=(0.005, 0.03), sensors=cands[:20], candidates=cands, n_sensors=20)
        times.append(time.perf_counter() - t0)
        sens.append(pl.seconds_sensitivities)
    eig = statistics.median(_eigsh_seconds(pm) for _ in range(3))
    t = statistics.median(times)
    gain = "-" if pl.gain is None else f"{pl.gain:.3g}"
    print(f"| {pm.n_dofs} | {len(pl.planned.hypotheses)} | {t:.2f} | {statistics.median(sens):.2f} | {eig:.3f} | "
          f"{t / eig:.0f} | {gain} |", flush=True)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[1000], choices=sorted(SIZES))
    ap.add_argument("--repeat", type=int, default=3)
    a = ap.parse_args(argv)
    print(f"load average {os.getloadavg()[0]:.2f}")
    print("| DOFs | hypotheses | plan s (median) | of which sensitivities s | eigsh s | plan / eigsh | gain |")
    print("|---|---|---|---|---|---|---|")
    for size in a.sizes:
        one(size, a.repeat)


if __name__ == "__main__":
    main()
