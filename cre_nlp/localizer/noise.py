"""Noise draws: one function behind every Monte Carlo loop.

* ``null_draws``: the model's own modes at p (paired to the test) at the
  sensors, perturbed with the test's stated ``frequency_std`` and
  ``shape_std`` -- what the data would be if the model were exact.  The noise
  floor of the staged update and the L1 weight of the sparse selection are
  measured on them.
* ``resampled``: draws around the measured data (multiplicative relative
  noise), for the uncertainties of diagnose.

``NoiseFloor`` is what the null draws give; ``upper`` is the decision
threshold taken from them.
"""
from __future__ import annotations

import multiprocessing
import os
import sys
import threading
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np
from threadpoolctl import threadpool_limits

from ..testdata import TestData, pair_modes

#: one-sided normal quantile of the noise-floor thresholds (99 %)
FLOOR_QUANTILE_Z = 2.33

#: a share threshold above this is out of reach for a real finding (``NoiseFloor.need``)
REACH = 0.9


def own_modes(pm, test, p, idx):
    """The model's own modes at p paired to the test: (frequencies, shapes at the sensors)."""
    n_mass = int(np.count_nonzero(abs(pm.M0).sum(axis=0)))
    modes = pm.modes(min(test.n_modes + 4, n_mass), p=p)
    pr = pair_modes(test.shapes, modes.phi[idx, :], warn=False)
    return modes.freq[pr.fe], modes.phi[np.ix_(idx, pr.fe)]


def has_std(test):
    return test.freq_std is not None or test.shape_std is not None


def null_draws(pm, test, p, idx, draws, seed):
    """``draws`` TestData: the model's own modes at p with the test's stated noise
    (frequency std relative, shape std rescaled to the model's shape units)."""
    f_model, s_model = own_modes(pm, test, p, idx)
    rel_f = np.zeros(test.n_modes) if test.freq_std is None else test.freq_std / test.freq
    if test.shape_std is None:
        sd = np.zeros_like(test.shapes)
    else:
        sd = test.shape_std * (np.linalg.norm(s_model, axis=0) / np.linalg.norm(test.shapes, axis=0))[None, :]
    rng = np.random.default_rng(seed)
    for _ in range(draws):
        f = f_model * (1 + rel_f * rng.standard_normal(test.n_modes))
        s = s_model + sd * rng.standard_normal(s_model.shape)
        yield TestData(test.sensors, f, s, freq_std=test.freq_std, shape_std=sd, source="noise draw")


#: environment variable: how many draws run at once (default: the cores this process may use)
WORKERS_VARIABLE = "CRE_NLP_WORKERS"


def workers():
    """How many noise draws run at once: $CRE_NLP_WORKERS, else the cores this process may use."""
    text = os.environ.get(WORKERS_VARIABLE, "").strip()
    if text:
        try:
            n = int(text)
        except ValueError:
            n = 0
        if n < 1:
            from ..errors import InputError
            raise InputError(f"${WORKERS_VARIABLE} must be a whole number >= 1, got {text!r}")
        return n
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


#: the work of the forked draw processes: (function, draws), set just before the fork
_JOB = None


def _run_draw(k):
    fn, draws = _JOB
    return fn(draws[k])


def map_draws(fn, draws, meanwhile=None):
    """``[fn(d) for d in draws]``, on up to ``workers()`` cores at once.

    The draws are independent.  On Linux, from a process with no other
    thread running, they run in forked processes (which inherit the model:
    nothing is pickled but the results); otherwise in threads, which overlap
    only where LAPACK and BLAS release the GIL (measured on the footbridge's
    8 draws, 2 cores: 44 s in one thread, 29 s in two threads, see
    studies/results/README.md).  BLAS runs one thread per draw.  The results
    are in the order of ``draws``, the same as in one thread.  ``meanwhile``:
    optional work this process does while the forked draws run (work that
    would be done later anyway, e.g. building the first correction's NLP);
    skipped when the draws do not run in other processes."""
    global _JOB
    draws = list(draws)
    n = min(workers(), len(draws))
    if n > 1 and sys.platform.startswith("linux") and threading.active_count() == 1:
        with threadpool_limits(limits=1, user_api="blas"):
            _JOB = (fn, draws)
            try:
                with multiprocessing.get_context("fork").Pool(n) as pool:
                    pending = pool.map_async(_run_draw, range(len(draws)), chunksize=1)
                    if meanwhile is not None:
                        meanwhile()
                    return pending.get()
            finally:
                _JOB = None
    if n <= 1:
        return [fn(d) for d in draws]
    with threadpool_limits(limits=1, user_api="blas"), ThreadPoolExecutor(max_workers=n) as pool:
        return list(pool.map(fn, draws))


def resampled(test, noise, rng):
    """A draw around the measured data: relative std ``noise`` = (frequency, shape)."""
    sf, ss = noise
    f = test.freq * (1 + sf * rng.standard_normal(test.n_modes))
    s = test.shapes * (1 + ss * rng.standard_normal(test.shapes.shape))
    return TestData(test.sensors, f, s, test.freq_std, test.shape_std, source="resampled test")


def with_relative_std(test, freq_rel, shape_rel):
    """``test`` with stated std: ``freq_rel`` x frequency, ``shape_rel`` x |shape component|."""
    return TestData(test.sensors, test.freq, test.shapes, freq_std=freq_rel * np.abs(test.freq),
                    shape_std=shape_rel * np.abs(test.shapes), source=test.source)


def upper(draws, rule="z99"):
    """The threshold of the draws: their maximum ("max"), or ("z99") mean +
    2.33 std (the 99 % one-sided normal quantile), never below the maximum.

    The maximum of a dozen draws alone is a noisy estimate of a high quantile:
    on null tests of the portal frame it was exceeded too often
    (studies/results/README.md)."""
    d = np.asarray(draws, float)
    if d.size == 0:
        return float("nan")
    if rule == "max" or d.size < 2:
        return float(d.max())
    return float(max(d.max(), d.mean() + FLOOR_QUANTILE_Z * d.std(ddof=1)))


@dataclass(frozen=True)
class NoiseFloor:
    """What the stated measurement noise alone produces on the (exact) model.

    ``eps``: median eps^q over the draws; ``removal``: the share of the CRE
    that the best single candidate removes from pure noise -- the largest
    draw (rule "max", ``update``'s default) or mean + 2.33 std, not below it
    (rule "z99", ``diagnose``'s) -- the threshold a real finding must beat.
    """

    eps: float
    eps_draws: tuple
    removal: float
    removal_draws: tuple
    rule: str = "max"

    @property
    def eps_threshold(self):
        """eps^q that noise alone exceeds rarely (by ``rule``, see ``upper``)."""
        return upper(self.eps_draws, self.rule)

    @property
    def drop(self):
        """The size of the error the best single candidate removes from noise alone, in
        eps^q^2: its share ``removal`` of the typical (median) noise CRE ``eps``^2."""
        return self.removal * self.eps * self.eps

    def need(self, eps, min_gain):
        """The share of a stage's CRE (at eps^q = ``eps``) a candidate must remove.

        Within the noise (``eps`` at most ``eps_threshold``, the eps^q noise alone rarely
        exceeds) a candidate must beat the best candidate on noise alone both as a share
        (``removal``) and as a size (``drop``): a stage whose CRE is below the typical
        noise CRE must not "find" what noise alone gives.  Above it, the share -- unless
        the share is out of reach (``removal`` above ``REACH``: noise alone gives shares
        near 100 % where one parameter absorbs one mode's frequency noise); then the
        size.  Never below ``min_gain``."""
        size = self.drop / (eps * eps) if eps > 0 and np.isfinite(self.drop) else self.removal
        if eps <= self.eps_threshold:
            return max(min_gain, self.removal, size)
        if self.removal > REACH:
            return max(min_gain, size)
        return max(min_gain, self.removal)
