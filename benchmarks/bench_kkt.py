"""The admissible-pair factorizations with a Guyan norm: its dense block versus the
augmented system through K's slave DOFs (``cre_nlp.kkt``), on the building frames.

    python benchmarks/bench_kkt.py                     # 357, 759, 1,056 and 3,000 DOFs
    python benchmarks/bench_kkt.py --sizes 5x7 24x45   # bays x storeys

Run with OPENBLAS_NUM_THREADS=1.  For each frame (``cre_nlp.benchmarks.building``, its
sensors ``building_sensors``, 6 noise-free modes, r = 0.1), the KKT systems of the 6 modes
are factorized with an inverse block of the u and w unknowns of every 37th DOF
(``CRESystem.inverse_block``, as the Woodbury screening does), once with the dense Guyan
block and once with the augmented system; printed: the median over ``--repeat`` runs of
the time for the 6 modes, and the nonzeros of one factorization.  The choice between the
two is ``kkt.AUGMENTED_SENSORS`` (by the number of sensors).
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)

import numpy as np

from cre_nlp import kkt
from cre_nlp.benchmarks import building, building_sensors
from cre_nlp.localize import measurement_norm
from cre_nlp.testdata import simulate_test


def one(bays, storeys, repeat):
    model = building(bays, storeys)
    pm = model.parametric(parameters=[])
    test = simulate_test(model, list(building_sensors(bays, storeys)), 6, noise=(0.0, 0.0), seed=0)
    idx = np.asarray(pm.sensor_index(test.sensors))
    n = pm.n_dofs
    G = measurement_norm(pm.factor_K(), n, idx, test, "guyan", K=pm.K())
    rows = np.concatenate([np.arange(0, n, 37), n + np.arange(0, n, 37)])
    out = {}
    saved = kkt.AUGMENTED_SENSORS
    try:
        for name, limit in (("dense block", 10**9), ("augmented", 1)):
            kkt.AUGMENTED_SENSORS = limit
            times = []
            for _ in range(repeat):
                s = kkt.CRESystem(pm.K(), pm.M(), test.lam, idx, G, 0.1 / 0.9, method="direct", lu_K=pm.factor_K())
                t = time.perf_counter()
                for i in range(test.n_modes):
                    s.inverse_block(i, rows)
                times.append(time.perf_counter() - t)
            lu = s._fac[0][1]
            out[name] = (statistics.median(times), lu.L.nnz + lu.U.nnz, s._fac[0][0])
    finally:
        kkt.AUGMENTED_SENSORS = saved
    return n, len(idx), out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", nargs="+", default=["5x7", "7x11", "10x11", "16x20"], help="bays x storeys")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)
    print(f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS', 'unset')}, "
          f"load average {os.getloadavg()[0]:.2f}; augmented from {kkt.AUGMENTED_SENSORS} sensors")
    print(f"{'DOFs':>6} {'sensors':>8} {'dense block s':>14} {'nnz':>10} {'augmented s':>12} {'nnz':>10}")
    for size in args.sizes:
        bays, storeys = (int(v) for v in size.lower().split("x"))
        n, m, out = one(bays, storeys, args.repeat)
        (td, nd, _), (ta, na, _) = out["dense block"], out["augmented"]
        print(f"{n:>6} {m:>8} {td:>14.3f} {nd:>10,} {ta:>12.3f} {na:>10,}", flush=True)


if __name__ == "__main__":
    main()
