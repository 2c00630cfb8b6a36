"""Noise draws: one function behind every Monte Carlo loop.

* ``null_draws``: the model's own modes at p (paired to the test) at the
  sensors, perturbed with the test's stated ``frequency_std`` and
  ``shape_std`` -- what the data would be if the model were exact.  The noise
  floor of the staged update and the L1 weight of the sparse selection are
  measured on them.
* ``resampled``: draws around the measured data (multiplicative relative
  noise), for the uncertainties of diagnose.
* ``map_draws``: a function of each draw, on the cores this process may use;
  ``sequential_draws``: in growing batches until the Monte Carlo tests are
  decided (``decide.noise.decisive``).
"""
from __future__ import annotations

import itertools
import math
import multiprocessing
import os
import sys
import threading
from concurrent.futures import ThreadPoolExecutor

import numpy as np
from threadpoolctl import threadpool_limits

from cre_nlp.data.testdata import TestData, paired_model_modes
from cre_nlp.decide.noise import decisive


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


def sequential_draws(one, draws, n, data, alpha, meanwhile=None):
    """``one`` of the ``draws`` (at most ``n``) in growing batches until each of the two
    Monte Carlo tests at ``alpha`` (the model's chi2, the best candidates' likelihood
    ratio; ``one`` returns (eps, removal, chi2, lr)) is decided for the data's statistics
    ``data`` (chi2, lr, or a function giving them): it cannot reject any more (a test at
    alpha with n draws rejects only if fewer than floor(alpha (n + 1)) draws reach the
    data's statistic), or it rejects beyond doubt (``noise.decisive``)."""
    allowed = int(np.floor(alpha * (n + 1) + 1e-9))
    out, batch = [], 8
    while len(out) < n:
        take = list(itertools.islice(draws, min(batch, n - len(out))))
        if not take:
            break
        out += map_draws(one, take, meanwhile=meanwhile)
        meanwhile, batch = None, 2 * batch
        chi2_data, lr_data = data() if callable(data) else data
        chi2 = [o[2] for o in out]
        lrs = [o[3] for o in out]
        done_model = sum(c >= chi2_data for c in chi2) >= allowed or decisive(chi2_data, chi2, alpha)
        done_lr = sum(x >= lr_data for x in lrs) >= allowed or decisive(lr_data, lrs, alpha)
        if done_model and done_lr:
            break
    return out


def noise_draws_text(test: TestData) -> str:
    """How the noise test draws the test's noise (``null_draws``), in words."""
    if test.segments is not None:
        return f"from the scatter of its {len(test.segments[0])} record parts (correlations kept)"
    return "independent per frequency and shape component"
