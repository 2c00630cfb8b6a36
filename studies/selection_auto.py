"""Greedy against sparse selection on noisy data: which one ``Staged(selection="auto")`` takes.

``update`` on the paper's cantilever (plain model: element I and A
candidates) for hidden element changes, with moderate noise (0.5 %
frequencies, 3 % shapes, stated std) and with a test that does not share the
method's noise model: additive channel noise (one std per sensor, 3 % of the
mode's largest component), a +0.3 % identification bias on every frequency,
and a stated std half the true one.  A run *hits* when every hidden change is
found within 20 % and nothing else moves by more than 5 %; *wrong* counts runs
with any other finding.

    python studies/selection_auto.py --seeds 20
"""
from __future__ import annotations

import argparse
import time
import warnings

import numpy as np

HIDDEN = {"I8x2": {(8, "I"): 2.0}, "I2x0.7+A13x1.4": {(2, "I"): 0.7, (13, "A"): 1.4}, "I11x0.6": {(11, "I"): 0.6}}


def realistic(test, rng, level=0.03, bias=0.003, optimism=0.5):
    """Additive channel noise, a frequency bias and an optimistic stated std."""
    from cre_nlp import TestData

    amp = np.abs(test.shapes).max(axis=0)
    sd = level * amp[None, :] * np.ones_like(test.shapes)
    shapes = test.shapes + sd * rng.standard_normal(test.shapes.shape)
    f_sd = 0.005 * test.freq
    freq = test.freq * (1 + bias) + f_sd * rng.standard_normal(test.n_modes)
    return TestData(test.sensors, freq, shapes, freq_std=optimism * f_sd, shape_std=optimism * sd,
                    source="realistic noise")


def one(name, noise, seed, selection):
    from cre_nlp import Staged, simulate_test, update
    from cre_nlp.data import MODERATE_NOISE
    from cre_nlp.lab import CANTILEVER_SENSORS, cantilever

    model = cantilever()
    real = model.with_factors(HIDDEN[name])
    if noise == "moderate":
        test = simulate_test(real, list(CANTILEVER_SENSORS), 5, noise=MODERATE_NOISE, seed=seed)
    else:
        test = realistic(simulate_test(real, list(CANTILEVER_SENSORS), 5), np.random.default_rng(seed))
    t0 = time.perf_counter()
    res = update(model, test, Staged(selection=selection))
    fac = {par.key: 1.0 + float(res.p[j]) for j, par in enumerate(res.model.parameters)}
    found = all(abs(fac[k] / v - 1) <= 0.20 for k, v in HIDDEN[name].items())
    wrong = any(abs(f - 1) > 0.05 for k, f in fac.items() if k not in HIDDEN[name])
    return found and not wrong, wrong, time.perf_counter() - t0


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20)
    args = ap.parse_args(argv)
    warnings.simplefilter("ignore")
    print("| hidden change | noise | selection | hits | wrong findings | median s |")
    print("|---|---|---|---|---|---|")
    for name in HIDDEN:
        for noise in ("moderate", "realistic"):
            for selection in ("greedy", "sparse"):
                rows = [one(name, noise, s, selection) for s in range(args.seeds)]
                print(f"| {name} | {noise} | {selection} | {sum(r[0] for r in rows)}/{len(rows)} | "
                      f"{sum(r[1] for r in rows)}/{len(rows)} | {np.median([r[2] for r in rows]):.1f} |", flush=True)


if __name__ == "__main__":
    main()
