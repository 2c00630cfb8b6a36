"""The selection's cost: seconds, and as a multiple of one localization of the same model in the same run.

    OPENBLAS_NUM_THREADS=1 python benchmarks/bench_select.py                  # 12, 40, 200 substructures, truss
    OPENBLAS_NUM_THREADS=1 python benchmarks/bench_select.py --cases braced-40 --repeat 3

Cases:

* ``braced-12``, ``braced-40``, ``braced-200``: braced steel space frames given as FE
  matrices (``cre_nlp.lab.braced_frame``: 1 x 1 bays x 2 storeys, 12 substructures; the lab's
  2 x 2 x 4, 40; 5 x 5 x 9, 198), a quarter of the braces removed (factor 0 in the "real"
  structure, every fourth brace from the first), exact modes (6) at the lab's corner
  sensors, stated exact (``noise=(0, 0)``), ``update`` with its defaults and bounds (0, 10);
* ``truss-noisy``: the paper's Table 1 on the HYPOTHETICAL truss of ``cases/garteur_truss.py``
  (our reconstruction of an unpublished geometry), 10 modes at its 78 sensors, 0.5 % / 3 %
  channel noise with the std stated, ``update`` with its defaults (the noise test at 1 %), and
  again with ``Staged(selection="sparse")`` (``truss-noisy-sparse``).

Printed per case: the ``update`` wall time; the selection's (``Localizer.plan``, every stage),
the noise test's (``Localizer.noise_floor``) and the rest; the number of stages; one
localization of the nominal model (median of 3) and the selection per stage as a multiple of
it; scipy ``eigsh`` (6 modes, shift-invert) of the same model.  A selection stage should cost
at most about 20 localizations, whatever the number of candidates.  The truss rows also say
whether Table 1 was found: the share of its zone's elements (6, 7, 8, 17-22) changed by more
than 2 % and the largest change outside it.

The seconds are this machine's; the ratios are what should hold elsewhere.  Timings are
printed, never checked (machines are shared).
"""
from __future__ import annotations

import argparse
import functools
import importlib.util
import os
import pathlib
import statistics
import time

from bench_diagnose import eigsh_seconds  # the same eigsh timing beside every benchmark

ROOT = pathlib.Path(__file__).resolve().parents[1]
CASES = ("braced-12", "braced-40", "braced-200", "truss-noisy", "truss-noisy-sparse")
#: (bays, storeys) of the braced frames
BRACED = {"braced-12": ((1, 1), 2), "braced-40": ((2, 2), 4), "braced-200": ((5, 5), 9)}


@functools.cache
def _truss_case():
    spec = importlib.util.spec_from_file_location("garteur_truss", ROOT / "cases" / "garteur_truss.py")
    case = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(case)
    return case


def build(name, seed=0):
    """(model, test, update keywords) of a case."""
    from cre_nlp import Staged, simulate_test

    if name.startswith("braced"):
        from cre_nlp.lab import braced_frame, braced_model, braced_sensors, braced_test

        bays, storeys = BRACED[name]
        frame = braced_frame(bays=bays, storeys=storeys)
        n_braces = sum(g.startswith("brace_") for g in frame.groups)
        removed = tuple(range(1, n_braces + 1, 4))
        test = braced_test(removed=removed, frame=frame, sensors=braced_sensors(bays, storeys))
        model = braced_model(frame, bounds=(0.0, 10.0))
        return model, test, {"noise": (0.0, 0.0)}
    case = _truss_case()
    test = simulate_test(case.model.with_factors(case.TABLE_1), sensors=case.SENSORS, n_modes=10,
                         noise=(0.005, 0.03), seed=seed, noise_model="channel")
    kw = {"strategy": Staged(selection="sparse")} if name.endswith("sparse") else {}
    return case.model, test, kw


class Timers:
    """Seconds spent in the Localizer's selection and noise test while it runs (wrapped methods)."""

    def __init__(self):
        from cre_nlp.pipeline.stage import Localizer

        self.cls, self.spent, self.calls, self.saved = Localizer, {}, {}, {}

    def __enter__(self):
        for name in ("plan", "noise_floor"):
            orig = getattr(self.cls, name)
            self.saved[name] = orig

            def timed(*a, _orig=orig, _name=name, **k):
                t0 = time.perf_counter()
                try:
                    return _orig(*a, **k)
                finally:
                    self.spent[_name] = self.spent.get(_name, 0.0) + time.perf_counter() - t0
                    self.calls[_name] = self.calls.get(_name, 0) + 1
            setattr(self.cls, name, timed)
        return self

    def __exit__(self, *exc):
        for name, orig in self.saved.items():
            setattr(self.cls, name, orig)


def localization_seconds(pm, test, repeat=3):
    """Median seconds of one localization of the nominal model (the update's first)."""
    from cre_nlp.localize.error_map import localize

    idx = pm.sensor_index(test.sensors, test.source)
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        localize(pm, test, r=0.5, sensor_idx=idx)
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def truss_check(res):
    """(share of Table 1's zone elements changed > 2 %, largest change outside the zone)."""
    case = _truss_case()
    zone = {e for e, _ in case.TABLE_1}
    moved, outside = set(), 0.0
    for j, par in enumerate(res.model.parameters):
        f = 1.0 + float(res.p[j])
        if par.key[0] in zone and abs(f - 1.0) > 0.02:
            moved.add(par.key[0])
        elif par.key[0] not in zone:
            outside = max(outside, abs(f - 1.0))
    return len(moved) / len(zone), outside


def run(name, repeat):
    from cre_nlp import update
    from cre_nlp.pipeline.update import _as_parametric

    model, test, kw = build(name)
    pm = _as_parametric(model, None)
    rows = []
    for _ in range(repeat):
        with Timers() as tm:
            t0 = time.perf_counter()
            res = update(model, test, **kw)
            wall = time.perf_counter() - t0
        rows.append((wall, tm.spent.get("plan", 0.0), tm.spent.get("noise_floor", 0.0), tm.calls.get("plan", 0), res))
    loc = localization_seconds(pm, test)
    eig = eigsh_seconds(pm)
    wall, sel, noise, stages, res = sorted(rows, key=lambda r: r[0])[len(rows) // 2]
    per_stage = sel / max(stages, 1)
    line = (f"| {name} | {pm.n_dofs} | {pm.n_params} | {res.selection} | {wall:.2f} | {sel:.2f} | {noise:.2f} | "
            f"{wall - sel - noise:.2f} | {stages} | {loc:.3f} | {per_stage / loc:.1f} | {eig:.3f} | {wall / eig:.0f} |")
    if name.startswith("truss"):
        share, outside = truss_check(res)
        line += f" zone {100 * share:.0f} %, outside {100 * outside:.1f} % |"
    else:
        line += f" {len(res.changed())} changed |"
    return line


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", nargs="+", choices=CASES, default=list(CASES))
    ap.add_argument("--repeat", type=int, default=1, help="update runs per case (the median is printed)")
    a = ap.parse_args(argv)
    os.environ.setdefault("CRE_NLP_WORKERS", "1")
    print(f"load average {os.getloadavg()[0]:.1f}; OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS')}")
    print("| case | DOFs | candidates | selection | update s | selection s | noise test s | rest s | stages | "
          "localization s | selection per stage / localization | eigsh s | update / eigsh | result |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for name in a.cases:
        print(run(name, a.repeat), flush=True)


if __name__ == "__main__":
    main()
