"""How the multipliers of ``cre_joint``'s correction NLP start: IPOPT iterations and seconds per stage.

    python benchmarks/bench_duals.py                      # truss (greedy, 3 stages) and the 357-DOF building
    python benchmarks/bench_duals.py --cases building759  # one case

Run with OPENBLAS_NUM_THREADS=1.  Each case is one ``update`` with the
greedy selection, per way of starting the multipliers
(``formulations.cre_joint.Formulation(duals=...)``):

* ``pairs`` (the default): in closed form from the start, which is the
  admissible pairs at the stage's parameters (``JointNLP.pair_multipliers``);
* ``previous``: the previous stage's solution (the first stage starts cold);
* ``none``: IPOPT's cold start (barrier parameter 0.1).

Cases: the reconstructed GARTEUR truss (HYPOTHETICAL geometry, Table 1's
structure, 10 noise-free modes, at most 3 stages) and the plane building
frames of ``benchmarks/bench_diagnose.py`` (hidden flexible joint, 6
noise-free modes, element factors only, 2 stages).  Printed per stage:
IPOPT iterations, the correction's seconds and its objective; the final
parameters of the three runs are compared (largest difference of a factor).
"""
from __future__ import annotations

import argparse
import importlib.util
import os
import sys
import time
import warnings

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)

DUALS = ("pairs", "previous", "none")


def truss():
    spec = importlib.util.spec_from_file_location("garteur_truss", os.path.join(ROOT, "cases", "garteur_truss.py"))
    case = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(case)
    from cre_nlp import simulate_test

    test = simulate_test(case.model.with_factors(case.TABLE_1), sensors=case.SENSORS, n_modes=10)
    return case.model, test, 3


def building(size):
    from cre_nlp import simulate_test
    from cre_nlp.lab.structures import (
        BUILDING_MODES,
        BUILDING_SIZES,
        building_joint_effect,
        building_sensors,
    )
    from cre_nlp.lab.structures import building as make

    bays, storeys = dict(zip((50, 150, 350, 750, 3000), BUILDING_SIZES))[size]
    model = make(bays, storeys)
    real = building_joint_effect(bays, storeys).real(model)
    test = simulate_test(real, list(building_sensors(bays, storeys)), BUILDING_MODES, noise=(0.0, 0.0), seed=0)
    return model, test, 2


CASES = {"truss": truss, "building357": lambda: building(350), "building759": lambda: building(750)}


def run(name, duals):
    from cre_nlp import Staged, update
    from formulations.cre_joint import Formulation

    model, test, stages = CASES[name]()
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = update(model, test, Staged(selection="greedy", max_stages=stages), formulation=Formulation(duals=duals))
    return res, time.perf_counter() - t0


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", nargs="+", default=["truss", "building357"], choices=sorted(CASES))
    args = ap.parse_args(argv)
    import numpy as np

    print(f"load average {os.getloadavg()[0]:.1f}")
    for name in args.cases:
        results = {}
        for duals in DUALS:
            res, wall = run(name, duals)
            results[duals] = res
            per = [(s.solver.iterations, s.solver.seconds, s.solver.objective) for s in res.stages if s.solver]
            text = "; ".join(f"{it} it {sec:.2f} s obj {obj:.3g}" for it, sec, obj in per)
            print(f"{name:12s} duals={duals:8s} total {wall:6.1f} s, IPOPT iterations {sum(p[0] for p in per):3d}, "
                  f"correction {sum(p[1] for p in per):6.2f} s | {text}", flush=True)
        ref = results["none"].p
        for duals in ("pairs", "previous"):
            print(f"{name:12s} largest |factor difference| {duals} vs none: "
                  f"{float(np.max(np.abs(results[duals].p - ref))):.2e}")


if __name__ == "__main__":
    main()
