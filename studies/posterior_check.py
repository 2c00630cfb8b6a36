"""Posterior samples against the Laplace std: ``diagnose(..., posterior=N)`` on three hidden effects.

Moderate noise as a test produces it (0.5 % frequencies, 3 % shapes with one
std per channel, stated; seed 0): the paper's cantilever with element 3's I
halved, with element 8's I doubled, and the portal frame with a flexible joint
(``cre_nlp.lab.structures.EFFECTS``).  For each accepted parameter: the
maximum-likelihood value, the posterior median and 90 % credible interval,
the posterior std against std_fisher (= the Cramer-Rao bound at the
estimate), the chain's autocorrelation time and effective sample size, and
the times.

    OPENBLAS_NUM_THREADS=1 python studies/posterior_check.py --samples 1000
"""
from __future__ import annotations

import argparse
import time
import warnings

from cre_nlp import diagnose
from cre_nlp.data import MODERATE_NOISE
from cre_nlp.lab import EFFECTS, simulated

CASES = (("cantilever", "stiffness down"), ("cantilever", "stiffness up"), ("portal", "flexible joint"))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=0, help="the noise seed")
    args = ap.parse_args(argv)
    warnings.simplefilter("ignore")
    print("| case | ML value | posterior median [90 % interval] | posterior std | std_fisher | posterior / fisher "
          "| autocorr. time (steps), eff. samples | diagnose s | with posterior s |")
    print("|---|---|---|---|---|---|---|---|---|")
    for structure, name in CASES:
        effect = next(e for e in EFFECTS if e.structure == structure and e.name == name)
        model, test = simulated(effect, noise=MODERATE_NOISE, seed=args.seed, noise_model="channel")
        t0 = time.perf_counter()
        diagnose(model, test)
        t1 = time.perf_counter()
        dg = diagnose(model, test, posterior=args.samples)
        t2 = time.perf_counter()
        if dg.posterior is None:
            print(f"| {structure}, {name} | nothing accepted ({dg.verdict}) | | | | | | {t1 - t0:.1f} | |")
            continue
        ps = dg.posterior
        for d in ps.parameters:
            print(f"| {structure}, {name}: {d['kind']} | {d['value']:.5g} | {d['median']:.5g} [{d['q05']:.5g}, "
                  f"{d['q95']:.5g}] | {d['std']:.4g} | {d['std_fisher']:.4g} | {d['std'] / d['std_fisher']:.3f} | "
                  f"{ps.tau:.2g}, {ps.n_effective:.0f} | {t1 - t0:.1f} | {t2 - t1:.1f} |"
                  + (f" ({ps.warning})" if ps.warning else ""))


if __name__ == "__main__":
    main()
