"""Stage acceptance: whether a stage's correction is kept, and whether the accepted set gains.

A stage's correction is kept (``judge``) only if it

* removes from the stage objective E^2 (at the stage's measurement norm) at
  least ``KEEP_SHARE`` of what the selection expected of it (the share removed
  at the correction's start, never less than the noise test's bar);
* does not raise eps^q by more than ``EPS_SLACK`` of it;
* does not make the paired frequency errors or the MAC clearly worse
  (``Fit.worse``).

Otherwise its parameters are reverted and the loop stops saying why.  The
accepted set as a whole must improve the written-out model's fit by the same
measures (``no_gain``), or none of it is a finding.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cre_nlp.data.testdata import TestData, mac, pair_test
from cre_nlp.errors import SolverError

#: A stage's correction is kept only if the share of the stage objective E^2 it removes (at
#: the stage's measurement norm, as the selection scored it) is at least this fraction of
#: what the selection expects of the stage: the share removed at the correction's start (the
#: picks at their best factors alone, or the sparse refit), and never less than the
#: selection's bar (``min_gain``, or what the best candidate removes from noise alone).  The
#: correction starts there, so it removes at least as much, up to what the selection ignores
#: (the orthogonality constraints, the solver's tolerance): measured on the hidden-effect
#: benchmarks (cantilever and portal, exact and 0.5 % / 3 % noise) the removal was 1.00 to
#: 1.02 times the greedy pick's score.  A correction far below it is not the one that was
#: selected (a solve that stopped early or on a wrong optimum).
KEEP_SHARE = 0.9
#: ... and if the largest paired |frequency error| grows by no more than the largest of
#: FREQUENCY_SLACK percentage points, 3 frequency std (stated or assumed) and FREQUENCY_GROWTH
#: of its value (on the same benchmarks no kept stage raised it)
FREQUENCY_SLACK = 1.0
FREQUENCY_GROWTH = 0.1
#: ... and if eps^q does not rise by more than this share of its value.  eps^q is not the
#: objective the correction minimizes (E^2 also weighs the measured residuals): on noisy data
#: a right correction may raise it a little, e.g. +1.6 % for the cantilever's I_8 x 2 found at
#: 2.62 (0.5 % / 3 % noise, seed 26), while removing most of the stage objective
EPS_SLACK = 0.05
#: ... and if the lowest paired MAC falls by no more than this (the largest fall measured on
#: the same benchmarks was 0.013, portal with two effects, its first stage)
MAC_SLACK = 0.05


@dataclass(frozen=True)
class Fit:
    """How the model at some parameters fits the test: the largest paired |frequency
    error| (%) and the lowest paired MAC."""

    max_error: float
    min_mac: float

    @classmethod
    def of(cls, test: TestData, modes, sensor_idx, what: str) -> Fit:
        """The fit of ``modes`` (``what`` names them in a ``SolverError`` if non-finite)."""
        f, phi = modes.freq, modes.phi[sensor_idx, :]
        if not (np.all(np.isfinite(f)) and np.all(np.isfinite(phi))):
            from formulations import failure_hint

            raise SolverError(f"{what}: non-finite frequencies or shapes: {failure_hint('Invalid_Number_Detected')}",
                              "non-finite modes")
        pr = pair_test(test, modes, sensor_idx)
        err = 100.0 * (f[pr.fe] - test.freq) / test.freq
        return cls(float(np.max(np.abs(err))), float(np.min(np.diag(mac(test.shapes, phi[:, pr.fe])))))

    def worse(self, after: Fit, freq_std: float) -> str | None:
        """Why ``after`` fits clearly worse than this fit (a phrase), or None."""
        slack = max(FREQUENCY_SLACK, 300.0 * freq_std, FREQUENCY_GROWTH * self.max_error)
        if after.max_error > self.max_error + slack:
            return (f"it raised the largest frequency error from {self.max_error:.3g}% to {after.max_error:.3g}% "
                    f"(by more than {slack:.2g} points)")
        if after.min_mac < self.min_mac - MAC_SLACK:
            return f"it lowered the lowest MAC from {self.min_mac:.4f} to {after.min_mac:.4f}"
        return None


def frequency_std(test: TestData, assumed_noise: tuple | None) -> float:
    """Relative frequency std of the data: stated, else assumed, else 0."""
    if test.freq_std is not None:
        return float(np.median(test.freq_std / test.freq))
    return float(assumed_noise[0]) if assumed_noise else 0.0


def judge(L, L1, same_norm, fit: Fit, fit1: Fit, bar: float, freq_std: float) -> tuple:
    """A stage's correction judged: (the share of the stage's E^2 it removed, why it is rejected
    or None).  ``L``: the stage's localization; ``L1``: after the correction; ``same_norm``:
    after it at the stage's measurement norm; ``fit``, ``fit1``: before and after (``Fit``);
    ``bar``: the share the selection expected (at least the noise test's)."""
    removal = 1.0 - same_norm.objective / L.objective
    removal = removal if np.isfinite(removal) and np.isfinite(L1.eps) else -np.inf
    why = fit.worse(fit1, freq_std)
    if not L1.eps < L.eps * (1.0 + EPS_SLACK):
        why = f"it raised eps^q from {L.eps:.4g} to {L1.eps:.4g}"
    elif not removal >= KEEP_SHARE * bar:
        why = (f"it removed {100 * removal:.1f}% of the stage's error E^2, where the selection required "
               f"{100 * bar:.1f}% (beyond the noise; at least {100 * KEEP_SHARE:.0f}% of that must be realized)")
    return removal, why


def no_gain(gain: dict, freq_std: float) -> str | None:
    """Why the accepted set does not improve the written-out model's fit (a phrase), or None:
    eps^q must not rise (beyond ``EPS_SLACK`` of it, as for a stage), and the frequency errors
    and MAC must not get clearly worse (``Fit.worse``)."""
    (e0, e1), (f0, f1), (m0, m1) = gain["global_error"], gain["max_abs_frequency_error_pct"], gain["min_mac"]
    if not e1 < e0 * (1.0 + EPS_SLACK):
        return f"the corrected model's eps^q is {e1:.4g}, above the model's {e0:.4g}"
    return Fit(f0, m0).worse(Fit(f1, m1), freq_std)
