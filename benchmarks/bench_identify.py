"""Wall time of the identification of a 7-channel, 800 s record at 400 Hz, against pyOMA2's own SSI run.

The record: the paper's cantilever (15 elements, 7 uy sensors, 5 modes below
180 Hz, f1 = 2.52 Hz: 2,000 periods of mode 1) under ambient loading
(``cre_nlp.data.simulate.simulate_ambient``), 1-2 % modal damping, 3 % channel
noise, seed 0.  Each variant runs ``--repeat`` times in this process; printed:
median wall time, the ratio to ``cre_nlp.identify.ssi.identify``'s median
measured in the same run, and the largest frequency error of the 5 modes
against the exact ones (the pole nearest each exact frequency at the highest
order, for pyOMA2's runs, which pick no modes themselves).

Variants
- ``cre_nlp``: ``identify(rec, n_modes=5)`` with its defaults: FFT
  correlations for the Hankel, 79 block rows (half a period of mode 1),
  orders 2..40 in steps of 2, plus 16 segment identifications for the stds.
- ``pyoma2 SSI (br B)``: ``pyoma2.algorithms.SSI(method="cov", br=B,
  ordmax=40, step=2)`` in a ``SingleSetup``: the Hankel as the product of the
  (br l) x n future and past output matrices; no uncertainty.
- ``pyoma2 SSI + calc_unc (br 20)``: the same with its uncertainty
  propagation (Dohler & Mevel 2013, 50 blocks), which needs
  O((br l)^2 x br l) memory per order: at br = 79 a single Kronecker product
  holds 553 x 305,809 doubles (1.35 GB), so it is run at br = 20 and 40.

    python benchmarks/bench_identify.py --repeat 3
"""
import argparse
import contextlib
import io
import logging
import pathlib
import statistics
import sys
import time

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from cre_nlp import Frame2D
from cre_nlp.data.simulate import exact_modes, simulate_ambient
from cre_nlp.identify.ssi import identify

SENSORS = [(n, "uy") for n in (3, 5, 7, 9, 11, 13, 15)]


def record():
    beam = Frame2D.beam(length=1.80, n_elements=15, E=2e11, A=1e-4, I=8.33e-10, rho=7800, clamp=0)
    rec = simulate_ambient(beam, SENSORS, 800.0, 400.0, damping=np.linspace(0.01, 0.02, 5), noise=0.03, seed=0)
    f, _ = exact_modes(beam, SENSORS, 5)
    return rec, f


def pyoma_run(rec, br, calc_unc):
    from pyoma2.algorithms import SSI
    from pyoma2.setup import SingleSetup

    logging.getLogger("pyoma2").setLevel(logging.WARNING)
    with contextlib.redirect_stderr(io.StringIO()):
        ss = SingleSetup(rec.data, fs=rec.fs)
        alg = SSI(name="ssicov", method="cov", br=br, ordmax=40, step=2, calc_unc=calc_unc)
        ss.add_algorithms(alg)
        ss.run_by_name("ssicov")
    Fn = alg.result.Fn_poles
    return Fn[:, -1]


def err_pct(found, exact):
    found = np.asarray(found, float)
    found = found[np.isfinite(found)]
    return 100 * max(min(abs(found - f)) / f for f in exact)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)
    rec, f = record()
    print(f"record: {rec.n_channels} channels, {rec.n_samples} samples at {rec.fs:g} Hz ({rec.duration:.0f} s); "
          f"exact modes {', '.join(f'{v:.4g}' for v in f)} Hz")
    variants = [("cre_nlp identify (defaults, with segment stds)", lambda: identify(rec, n_modes=5).freq),
                ("pyoma2 SSI, br 79, no uncertainty", lambda: pyoma_run(rec, 79, False)),
                ("pyoma2 SSI, br 20, no uncertainty", lambda: pyoma_run(rec, 20, False)),
                ("pyoma2 SSI + calc_unc, br 20", lambda: pyoma_run(rec, 20, True)),
                ("pyoma2 SSI + calc_unc, br 40", lambda: pyoma_run(rec, 40, True))]
    base = None
    for name, run in variants:
        times, out = [], None
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            out = run()
            times.append(time.perf_counter() - t0)
        med = statistics.median(times)
        base = med if base is None else base
        print(f"{name:50s} median {med:7.1f} s (runs: {', '.join(f'{t:.1f}' for t in times)}); "
              f"x{med / base:.1f}; largest frequency error {err_pct(out, f):.3f} %", flush=True)


if __name__ == "__main__":
    main()
