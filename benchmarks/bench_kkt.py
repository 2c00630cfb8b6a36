"""The admissible-pair factorizations with a Guyan norm: its dense block versus the
augmented system through K's slave DOFs (``cre_nlp.localize.kkt``), on the building frames.

    python benchmarks/bench_kkt.py                     # 357, 759, 1,056 and 3,000 DOFs
    python benchmarks/bench_kkt.py --sizes 5x7 24x45   # bays x storeys

Run with OPENBLAS_NUM_THREADS=1.  For each frame (``cre_nlp.lab.structures.building``, its
sensors ``building_sensors``, 6 noise-free modes, r = 0.1), the KKT systems of the 6 modes
are factorized with an inverse block of the u and w unknowns of every 37th DOF
(``CRESystem.inverse_block``, as the Woodbury screening does), once with the dense Guyan
block and once with the augmented system; printed: the median over ``--repeat`` runs of
the time for the 6 modes, and the nonzeros of one factorization.  The choice between the
two is ``kkt.AUGMENTED_SENSORS`` (by the number of sensors).

    python benchmarks/bench_kkt.py --relax             # 357, 759, 3,000 and 9,990 DOFs

``--relax``: SuperLU's supernode relaxation for the factorizations without pivoting
(``cre_nlp.model.linalg.RELAX``) against SuperLU's own default: the stiffness K's
factorization and the same 6 systems with their inverse blocks (Guyan norm, the
choice of ``kkt``), alternating the two settings; printed: medians, their ratio, and
the largest relative difference between the two settings' inverse blocks.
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

from cre_nlp.data import simulate_test
from cre_nlp.lab.structures import building, building_sensors
from cre_nlp.localize import kkt
from cre_nlp.localize.error_map import measurement_norm
from cre_nlp.model import linalg as sparse_lu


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


def _timed(fn):
    t0 = time.perf_counter()
    out = fn()
    return time.perf_counter() - t0, out


def one_relax(bays, storeys, repeat):
    model = building(bays, storeys)
    pm = model.parametric(parameters=[])
    test = simulate_test(model, list(building_sensors(bays, storeys)), 6, noise=(0.0, 0.0), seed=0)
    idx = np.asarray(pm.sensor_index(test.sensors))
    n, K, M = pm.n_dofs, pm.K(), pm.M()
    K.sort_indices()
    lu_K = pm.factor_K()
    G = measurement_norm(lu_K, n, idx, test, "guyan", K=K)
    rows = np.concatenate([np.arange(0, n, 37), n + np.arange(0, n, 37)])

    def systems():
        s = kkt.CRESystem(K, M, test.lam, idx, G, 0.1 / 0.9, method="direct", lu_K=lu_K)
        return [s.inverse_block(i, rows) for i in range(s.q)]

    times = {"default": ([], []), "RELAX": ([], [])}
    blocks = {}
    saved = sparse_lu.RELAX
    try:
        for _ in range(repeat):
            for name, relax in (("default", None), ("RELAX", saved)):
                sparse_lu.RELAX = relax
                tk, _ = _timed(lambda: sparse_lu.symmetric_lu(K))
                ts, blocks[name] = _timed(systems)
                times[name][0].append(tk)
                times[name][1].append(ts)
    finally:
        sparse_lu.RELAX = saved
    diff = max(float(np.abs(a - b).max() / np.abs(a).max()) for a, b in zip(blocks["default"], blocks["RELAX"]))
    med = {k: (statistics.median(v[0]), statistics.median(v[1])) for k, v in times.items()}
    print(f"{n:6d} {1000 * med['default'][0]:10.1f} {1000 * med['RELAX'][0]:10.1f} "
          f"{med['default'][0] / med['RELAX'][0]:6.2f} {med['default'][1]:10.3f} {med['RELAX'][1]:11.3f} "
          f"{med['default'][1] / med['RELAX'][1]:6.2f} {diff:10.1e}", flush=True)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", nargs="+", default=None,
                    help="bays x storeys (default 5x7 7x11 10x11 16x20; with --relax 5x7 7x11 16x20 24x45)")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--relax", action="store_true", help="SuperLU's relaxation: default against sparse_lu.RELAX")
    args = ap.parse_args(argv)
    threads = f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS', 'unset')}"
    if args.relax:
        print(f"{threads}, load average {os.getloadavg()[0]:.2f}; RELAX = {sparse_lu.RELAX}; medians of {args.repeat}")
        print(f"{'DOFs':>6} {'K dflt ms':>10} {'K RELAX ms':>10} {'ratio':>6} {'CRE dflt s':>10} "
              f"{'CRE RELAX s':>11} {'ratio':>6} {'block diff':>10}")
        for size in args.sizes or ["5x7", "7x11", "16x20", "24x45"]:
            bays, storeys = (int(x) for x in size.lower().split("x"))
            one_relax(bays, storeys, args.repeat)
        return
    print(f"{threads}, load average {os.getloadavg()[0]:.2f}; augmented from {kkt.AUGMENTED_SENSORS} sensors")
    print(f"{'DOFs':>6} {'sensors':>8} {'dense block s':>14} {'nnz':>10} {'augmented s':>12} {'nnz':>10}")
    for size in args.sizes or ["5x7", "7x11", "10x11", "16x20"]:
        bays, storeys = (int(v) for v in size.lower().split("x"))
        n, m, out = one(bays, storeys, args.repeat)
        (td, nd, _), (ta, na, _) = out["dense block"], out["augmented"]
        print(f"{n:>6} {m:>8} {td:>14.3f} {nd:>10,} {ta:>12.3f} {na:>10,}", flush=True)


if __name__ == "__main__":
    main()
