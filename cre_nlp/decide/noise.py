"""Noise draws: one function behind every Monte Carlo loop.

* ``null_draws``: the model's own modes at p (paired to the test) at the
  sensors, perturbed with the test's stated ``frequency_std`` and
  ``shape_std`` -- what the data would be if the model were exact.  The noise
  floor of the staged update and the L1 weight of the sparse selection are
  measured on them.
* ``resampled``: draws around the measured data (multiplicative relative
  noise), for the uncertainties of diagnose.

``NoiseFloor`` is what the null draws give; ``upper`` is the decision
threshold taken from them (rules "max", "z99"), ``critical`` and ``p_value``
the exact Monte Carlo test at a stated level (rule "level"): with n draws
exchangeable with the data under the null (the model exact, the noise as
stated), p = (1 + #{draws >= statistic}) / (1 + n) is a valid p-value, and
"reject when p <= level" has a false-alarm rate of at most ``level`` whatever
the statistic's distribution (Barnard 1963; Besag & Clifford 1991, whose
sequential form stops drawing once the answer cannot change).
"""
from __future__ import annotations

import math
import multiprocessing
import os
import sys
import threading
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np
from scipy import special
from threadpoolctl import threadpool_limits

from cre_nlp.data.testdata import TestData, paired_model_modes

#: one-sided normal quantile of the noise-floor thresholds (99 %)
FLOOR_QUANTILE_Z = 2.33

#: a share threshold above this is out of reach for a real finding (``NoiseFloor.need``)
REACH = 0.9

#: the default level of the noise test of rule "level" (``diagnose``): the chance that an
#: exact model with its noise as stated is not judged adequate
LEVEL = 0.01


def p_value(statistic, draws):
    """The Monte Carlo p-value of ``statistic`` against the null ``draws``:
    (1 + #{draws >= statistic}) / (1 + n); 1 with no draws."""
    d = np.asarray(draws, float)
    return float((1 + np.count_nonzero(d >= statistic)) / (1 + d.size))


def critical(draws, alpha):
    """The value a statistic must exceed for ``p_value`` <= ``alpha``: the k-th largest draw,
    k = floor(alpha (n + 1)); +inf when the draws are too few for that level (k = 0)."""
    d = np.sort(np.asarray(draws, float))[::-1]
    k = int(np.floor(alpha * (d.size + 1) + 1e-9))
    return float(d[k - 1]) if k >= 1 else float("inf")


def draws_for(alpha):
    """The fewest draws with which a Monte Carlo test can reject at ``alpha``."""
    return int(np.ceil(1.0 / alpha - 1.0 - 1e-9))


#: the fewest draws before a decisive rejection may stop the sequential test early
EARLY_DRAWS = 24
#: with fewer draws (at least this many), a rejection is decisive only far beyond them: the
#: normal fit's prediction interval for one more draw (Student t with the fit's n - 1 degrees
#: of freedom) is used instead of the normal tail -- a model many times beyond its noise
#: (a real structure's first model) is then judged in the first batch of draws
FIRST_DRAWS = 8
#: a rejection is decisive when the statistic is beyond every draw and beyond the normal
#: fit of the draws' cube roots at a p-value EARLY_FACTOR times smaller than the test's level
EARLY_FACTOR = 0.01


def tail_z(statistic, draws):
    """How many std of the cube roots of the draws ``statistic``'s cube root lies above their
    mean: the Wilson-Hilferty transform, which makes chi-square-like statistics (the model's
    chi2, a likelihood ratio) nearly normal (for chi-square(1), z = 3.9 is p = 4e-5 where the
    normal tail gives 5e-5)."""
    d = np.cbrt(np.asarray(draws, float))
    if d.size < 3:
        return float("-inf")
    sd = d.std(ddof=1)
    return float((np.cbrt(statistic) - d.mean()) / sd) if sd > 0 else float("inf")


def decisive(statistic, draws, alpha):
    """Whether ``statistic`` rejects at ``alpha`` beyond doubt after the draws so far: above all
    of them and, in the normal fit of their cube roots (``tail_z``), at a p-value below
    EARLY_FACTOR x ``alpha`` -- the normal tail from EARLY_DRAWS draws on, the t prediction
    interval from FIRST_DRAWS (8 draws: 8.4 std of the cube roots at level 1 %)."""
    d = np.asarray(draws, float)
    if d.size < FIRST_DRAWS or not statistic > d.max():
        return False
    q = EARLY_FACTOR * alpha
    z = tail_z(statistic, d)
    if d.size >= EARLY_DRAWS and z > -special.ndtri(q):
        return True
    return bool(z > -special.stdtrit(d.size - 1, q) * math.sqrt(1.0 + 1.0 / d.size))


def sequential_threshold(draws, alpha, complete):
    """The value a statistic must exceed at ``alpha``: ``critical`` with every planned draw
    (``complete``); after a sequential stop, the quantile of the cube-root normal fit
    (``tail_z``), never below the largest draw."""
    if complete:
        return critical(draws, alpha)
    d = np.asarray(draws, float)
    if d.size < 3:
        return float(d.max()) if d.size else float("inf")
    c = np.cbrt(d)
    q = float((c.mean() + -special.ndtri(alpha) * c.std(ddof=1)) ** 3)
    return max(float(d.max()), q)


def sequential_p(statistic, draws, complete):
    """``p_value``; after a sequential stop, for a statistic beyond every draw, the tail
    probability of the cube-root normal fit instead (the draws cannot resolve it)."""
    d = np.asarray(draws, float)
    if complete or d.size == 0 or not statistic > d.max():
        return p_value(statistic, d)
    return float(min(p_value(statistic, d), special.ndtr(-tail_z(statistic, d))))


def own_modes(pm, test, p):
    """The model's own modes at p paired to the test: (frequencies, shapes at the sensors)."""
    modes, idx, pr = paired_model_modes(pm, test, p, test.n_modes + 4)
    return modes.freq[pr.fe], modes.phi[np.ix_(idx, pr.fe)]


def has_std(test):
    return test.freq_std is not None or test.shape_std is not None


class SegmentNoise:
    """The error of an estimate made on a whole record, drawn from its parts' scatter
    (``TestData.segments``): the same procedure as the identification, repeated on noise.

    With D the S parts' deviations from their mean (frequencies relative, shapes in the
    test's units; zero where a part missed the mode), each draw makes S new parts
    G D / sqrt(S - 1) (G standard normal, S x S: each part has D's sample covariance,
    correlations between components and modes included), takes their mean as the error
    and their own scatter / sqrt(S) as its stated std, as the identification did.  The
    part of the stated std beyond the parts' scatter (the model-order scatter of
    ``cre-nlp identify``) is added as independent noise, in quadrature, to both.  A
    stated std below the parts' scatter (``--noise-scale``) scales that component's
    deviations down to it.

    Measured on identified records of the portal frame (studies/results/README.md): the
    identification's shape errors are correlated (close modes exchange a little of their
    shapes).  In one record a likelihood ratio of 19.6 along such a direction was beyond
    all 199 draws of independent noise of the same std (the largest 13.5), and p = 0.33
    against these draws; over 10 records of the exact portal, 4 were not judged adequate
    with independent draws, none with these."""

    def __init__(self, test):
        fseg, sseg = test.segments
        S, m = fseg.shape
        D = np.concatenate([fseg / test.freq[None, :], sseg.reshape(S, -1)], axis=1)
        found = np.isfinite(D)
        k = found.sum(axis=0)
        mean = np.where(k > 0, np.nansum(D, axis=0) / np.maximum(k, 1), 0.0)
        D = np.where(found, D - mean, 0.0)
        seg_sd = np.sqrt(np.sum(D * D, axis=0) / np.maximum(k - 1, 1)) / math.sqrt(S)
        stated = np.concatenate([test.freq_std / test.freq, test.shape_std.reshape(-1)])
        scale = np.where(seg_sd > stated, stated / np.where(seg_sd > 0, seg_sd, 1.0), 1.0)
        self.D = D * scale[None, :] / math.sqrt(S - 1)
        self.rest = np.sqrt(np.maximum(stated ** 2 - (scale * seg_sd) ** 2, 0.0))
        self.n_parts, self.n_modes, self.shape = S, m, sseg.shape[1:]

    def draw(self, rng):
        """(relative frequency errors (m,), shape errors (n, m), their stated std, the same)."""
        S, m = self.n_parts, self.n_modes
        parts = rng.standard_normal((S, S)) @ self.D
        err = parts.mean(axis=0) + self.rest * rng.standard_normal(self.rest.shape)
        sd = np.hypot(parts.std(axis=0, ddof=1) / math.sqrt(S), self.rest)
        return err[:m], err[m:].reshape(self.shape), sd[:m], sd[m:].reshape(self.shape)


def null_draws(pm, test, p, draws, seed):
    """``draws`` TestData: the model's own modes at p with the test's stated noise
    (frequency std relative, shape std rescaled to the model's shape units); from the
    parts' scatter when the test has ``segments`` (``SegmentNoise``)."""
    f_model, s_model = own_modes(pm, test, p)
    if test.segments is not None and draws > 0:
        noise = SegmentNoise(test)
        # the model's shapes in the test's scale and sign (least squares), for the errors' signs
        a = np.sum(s_model * test.shapes, axis=0) / np.sum(test.shapes * test.shapes, axis=0)
        rng = np.random.default_rng(seed)
        for _ in range(draws):
            ef, es, sf, ss = noise.draw(rng)
            yield TestData(test.sensors, f_model * (1 + ef), s_model + es * a[None, :], freq_std=sf * f_model,
                           shape_std=ss * np.abs(a)[None, :], source="noise draw")
        return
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
            from cre_nlp.errors import InputError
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
    (rule "z99") -- the threshold a real finding must beat.  Rule "level"
    (``diagnose``'s): the Monte Carlo tests at ``level`` of the model's chi2
    and of its best candidates' likelihood ratio (``lr``; ``alpha``,
    ``p_model``, ``model_rejected``, ``lr_threshold``, ``p_lr``).
    """

    eps: float
    eps_draws: tuple
    removal: float
    removal_draws: tuple
    rule: str = "max"
    level: float | None = None  # rule "level": the level of the two tests together
    planned: int = 0  # rule "level": the draws planned (fewer when the answer was known earlier)
    chi2_draws: tuple = ()  # rule "level": per draw, chi2 of the model (``lr``)
    lr_draws: tuple = ()  # rule "level": per draw, the largest likelihood ratio of its best candidates
    data: tuple | None = None  # rule "level": (chi2, largest LR) of the test itself

    @property
    def alpha(self):
        """Rule "level": the level of each of its two tests, the model's chi2 (adequate?) and
        the best candidates' likelihood ratio (a finding?): half the stated level each, so that
        the exact model is judged anything but adequate with probability at most ``level``
        (Bonferroni)."""
        return 0.5 * self.level if self.level is not None else None

    @property
    def complete(self):
        """Rule "level": every planned draw was made (no sequential stop)."""
        return len(self.eps_draws) >= self.planned

    @property
    def eps_threshold(self):
        """eps^q that noise alone exceeds rarely (by ``rule``, see ``upper``; rule "level": the
        99 % normal quantile, for information -- its test is on chi2)."""
        return upper(self.eps_draws, "z99" if self.rule == "level" else self.rule)

    @property
    def p_model(self):
        """Rule "level": the p-value of the model's chi2 against the draws."""
        return sequential_p(self.data[0], self.chi2_draws, self.complete)

    @property
    def model_rejected(self):
        """Rule "level": the model is not consistent with the data at ``alpha``."""
        return bool(self.data[0] > self.chi2_threshold)

    @property
    def chi2_threshold(self):
        """Rule "level": the chi2 of a model consistent with the data at ``alpha`` is at most this."""
        return sequential_threshold(self.chi2_draws, self.alpha, self.complete)

    @property
    def lr_threshold(self):
        """Rule "level": the likelihood ratio a candidate must exceed."""
        return sequential_threshold(self.lr_draws, self.alpha, self.complete)

    def p_lr(self, lr):
        """The p-value of a candidate of likelihood ratio ``lr`` against the best candidates'
        on noise alone."""
        return sequential_p(lr, self.lr_draws, self.complete)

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
        size.  Never below ``min_gain``.

        Rule "level": ``min_gain``; a candidate's likelihood ratio must exceed
        ``lr_threshold`` (``lr``)."""
        if self.rule == "level":  # the likelihood ratio decides (``lr``)
            return min_gain
        size = self.drop / (eps * eps) if eps > 0 and np.isfinite(self.drop) else self.removal
        if eps <= self.eps_threshold:
            return max(min_gain, self.removal, size)
        if self.removal > REACH:
            return max(min_gain, size)
        return max(min_gain, self.removal)
