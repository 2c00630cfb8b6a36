"""Full-field joint CRE NLP (``cre_joint``): build + solve times, iterations, memory.

    python benchmarks/bench_joint.py                          # cantilever + truss, medians of 5
    python benchmarks/bench_joint.py --frame-dofs 20000 --frame-modes 5 --skip-small

1. Cantilever (Ladeveze, Nedjar & Reynier 1994, Fig. 1; I of element 8
   doubled, 7 uy sensors, 5 modes, noise-free, r = 0.1): the NLP with I_8
   free, and the NLP over all 30 candidates with only I_8 free (the others
   fixed through their bounds, as when one NLP serves every stage).
2. GARTEUR-style truss on our HYPOTHETICAL geometry (cases/garteur_truss.py;
   Table 1's changes, 11 parameters, 78 sensors, 10 modes, noise-free): the
   NLP with Table 1's 11 parameters free, started from the nominal model;
   and the NLP of stage 1 of the staged update (up to 4 parameters, started
   at their screened values), as ``strategy.update`` builds and solves it.
3. Optional: a plane building frame (benchmarks/bench_core.py) of about
   ``--frame-dofs`` DOFs, base column's I halved, 40 sensors,
   ``--frame-modes`` modes, the base column's I free from the nominal model.

"init" is the CasADi build of the NLP and IPOPT solver (``JointNLP(...)``),
"solve" the IPOPT call; both from a localization at the nominal model (its
u, v fields are the primal start), with the IPOPT start options of the
``cre_joint`` formulation (``WARM_OPTIONS``: mu_init 1e-6, zero initial
multipliers; without them IPOPT's least-squares multipliers took 3x more
iterations at 2e4 DOFs).  Medians over ``--repeat`` runs.
"""
from __future__ import annotations

import argparse
import os
import resource
import statistics
import sys
import time
import warnings

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)

from cre_nlp.data import simulate_test
from cre_nlp.localize.error_map import localize
from formulations.cre_joint import JointNLP


def peak_rss_mb():
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def timed(pm, test, active, repeat, r=0.1, ipopt_options=None, truth=None):
    """Median build / solve seconds, iterations, status, largest |factor - truth| / truth."""
    p = np.zeros(pm.n_params)
    L = localize(pm, test, r=r, p=p)
    meas = "guyan" if L.weighting == "guyan" else "matrix"
    builds, solves, its = [], [], []
    for _ in range(repeat):
        t0 = time.perf_counter()
        nlp = JointNLP(pm, test, active, p, L.sensor_idx, ipopt_options=ipopt_options, measurement=meas,
                       warm_start=True)
        t1 = time.perf_counter()
        s = nlp.solve(p[active], L.U, L.V, L.um, L.G, r)
        t2 = time.perf_counter()
        builds.append(t1 - t0)
        solves.append(t2 - t1)
        its.append(s.stats.iterations)
    err = float("nan")
    if truth is not None:
        f = 1 + s.p_active
        err = float(np.max(np.abs(f - truth) / truth))
    return {"build": statistics.median(builds), "solve": statistics.median(solves),
            "total": statistics.median(b + s_ for b, s_ in zip(builds, solves)),
            "iterations": int(statistics.median(its)), "status": s.stats.status, "error": err,
            "n_dofs": pm.n_dofs, "n_modes": test.n_modes, "n_free": len(active), "n_params": pm.n_params,
            "n_x": 2 * pm.n_dofs * test.n_modes + len(active), "runs": [round(b + s_, 3) for b, s_ in zip(builds, solves)]}


def show(title, d):
    print(f"== {title}")
    print(f"  {d['n_dofs']} DOFs, {d['n_modes']} modes, {d['n_free']} free of {d['n_params']} parameters")
    print(f"  init (CasADi NLP + IPOPT build) {d['build']:8.3f} s")
    print(f"  IPOPT solve                      {d['solve']:8.3f} s   {d['iterations']} iterations, {d['status']}")
    print(f"  init + solve                     {d['total']:8.3f} s   (runs {d['runs']})")
    if np.isfinite(d["error"]):
        print(f"  largest factor error             {d['error']:.2e}")
    print(f"  peak memory so far               {peak_rss_mb():8.0f} MB")


def cantilever(repeat):
    from cre_nlp import Frame2D

    beam = Frame2D.beam(1.80, 15, 2e11, 1e-4, 8.33e-10, 7800, clamp=0)
    test = simulate_test(beam.with_factors({(8, "I"): 2.0}), [(n, "uy") for n in (3, 5, 7, 9, 11, 13, 15)], 5)
    pm = beam.parametric()
    j = pm.param_index((8, "I"))
    show("1a. Cantilever, I_8 free", timed(pm, test, [j], repeat, truth=np.array([2.0])))
    # all candidates in the NLP, the others fixed through bounds: build over 30, solve with 1 free
    p = np.zeros(pm.n_params)
    L = localize(pm, test, r=0.1, p=p)
    b, s_, it = [], [], []
    for _ in range(repeat):
        t0 = time.perf_counter()
        nlp = JointNLP(pm, test, list(range(pm.n_params)), p, L.sensor_idx, measurement="guyan", warm_start=True)
        t1 = time.perf_counter()
        lb = np.zeros(pm.n_params)
        ub = np.zeros(pm.n_params)
        lb[j], ub[j] = -0.95, 9.0
        sol = nlp.solve(p, L.U, L.V, L.um, L.G, 0.1, lb=lb, ub=ub)
        t2 = time.perf_counter()
        b.append(t1 - t0)
        s_.append(t2 - t1)
        it.append(sol.stats.iterations)
    print("== 1b. Cantilever, NLP over all 30 candidates, I_8 free (others fixed by bounds)")
    print(f"  init {statistics.median(b):.3f} s, solve {statistics.median(s_):.3f} s, "
          f"{int(statistics.median(it))} iterations, {sol.stats.status}, I_8 x{1 + sol.p_active[j]:.6f}")


def truss(repeat):
    import importlib.util

    spec = importlib.util.spec_from_file_location("garteur_truss_bench", os.path.join(ROOT, "cases", "garteur_truss.py"))
    mod = importlib.util.module_from_spec(spec)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        spec.loader.exec_module(mod)
    pm = mod.model.parametric()
    test = simulate_test(mod.real, mod.SENSORS, 10)
    keys = list(mod.TABLE_1)
    active = [pm.param_index(k) for k in keys]
    truth = np.array([mod.TABLE_1[k] for k in keys])
    show(f"2a. Truss (HYPOTHETICAL geometry), Table 1's {len(active)} parameters free from the nominal model",
         timed(pm, test, active, repeat, truth=truth))
    # the NLP as the staged update solves it: stage 1 frees up to 4 parameters, started at their
    # screened (1-D optimal) values
    from cre_nlp.pipeline.settings import Staged
    from cre_nlp.pipeline.update import update

    builds, solves, its = [], [], []
    for _ in range(repeat):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the nominal model's modes 9 and 10 swap (PairingWarning)
            res = update(mod.model, test, strategy=Staged(max_stages=1, max_per_stage=4))
        st = res.stages[0].solver
        builds.append(st.build_seconds)
        solves.append(st.seconds)
        its.append(st.iterations)
    print(f"== 2b. Truss, stage 1 of the staged update ({len(res.stages[0].active)} parameters free: "
          + ", ".join(f"{k[1]}{k[0]}" for k in (pm.parameters[j].key for j in res.stages[0].active)) + ")")
    print(f"  init {statistics.median(builds):.3f} s, solve {statistics.median(solves):.3f} s, "
          f"init + solve {statistics.median([b + s_ for b, s_ in zip(builds, solves)]):.3f} s, "
          f"{int(statistics.median(its))} iterations, {st.status}")


def frame(dofs, n_modes, repeat, order, extra=None):
    from benchmarks.bench_core import (
        building_frame,
        frame_for_dofs,
        frame_sensors,
        measured_modes,
    )

    nb, ns, nsub = frame_for_dofs(dofs)
    fr, info = building_frame(nb, ns, nsub)
    pm = fr.parametric()
    real = fr.with_factors({(info["base_column"], "I"): 0.5}).parametric(parameters=[])
    test = measured_modes(real, frame_sensors(info, nb, ns, 40), n_modes)
    j = pm.param_index((info["base_column"], "I"))
    opts = {**({"mumps_pivot_order": order} if order is not None else {}), **(extra or {})}
    show(f"3. Plane frame, base column's I free (true x0.5), IPOPT options beyond cre_joint's: {opts or 'none'}",
         timed(pm, test, [j], repeat, ipopt_options=opts or None, truth=np.array([0.5])))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--skip-small", action="store_true", help="skip the cantilever and the truss")
    ap.add_argument("--frame-dofs", type=int, default=0, help="also a plane frame of about this many DOFs")
    ap.add_argument("--frame-modes", type=int, default=5)
    ap.add_argument("--frame-repeat", type=int, default=1)
    ap.add_argument("--order", type=int, default=None, help="MUMPS ordering (IPOPT mumps_pivot_order)")
    ap.add_argument("--ipopt", action="append", default=[], metavar="OPTION=VALUE",
                    help="an IPOPT option for the frame's NLP (repeatable), e.g. acceptable_iter=3")
    args = ap.parse_args(argv)
    import casadi

    print(f"python {sys.version.split()[0]}, casadi {casadi.__version__}, {os.cpu_count()} cpus, "
          f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS', 'unset')}, "
          f"load average {os.getloadavg()[0]:.1f}")
    if not args.skip_small:
        cantilever(args.repeat)
        truss(args.repeat)
    if args.frame_dofs:
        extra = {}
        for item in args.ipopt:
            k, _, v = item.partition("=")
            try:
                extra[k] = int(v)
            except ValueError:
                try:
                    extra[k] = float(v)
                except ValueError:
                    extra[k] = v
        frame(args.frame_dofs, args.frame_modes, args.frame_repeat, args.order, extra)


if __name__ == "__main__":
    main()
