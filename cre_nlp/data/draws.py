"""Noisy copies of a test: what the data would be with the stated noise.

* ``null_draws``: the model's own modes at p (paired to the test) at the
  sensors, perturbed with the test's stated ``frequency_std`` and
  ``shape_std`` -- what the data would be if the model were exact; from the
  parts' scatter when the test holds its record parts (``SegmentNoise``).  The
  noise tests of ``cre_nlp.decide`` and the L1 weight of the sparse selection are
  measured on them.
* ``resampled``: draws around the measured data (multiplicative relative
  noise), for the resampling std of ``diagnose``.
* ``with_relative_std``: a test given a relative std.
* ``data_seed``: the seed of a run's draws, from its model and its test.
"""
from __future__ import annotations

import hashlib
import math

import numpy as np

from cre_nlp.data.testdata import TestData, own_modes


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


def data_seed(pm, test: TestData) -> int:
    """The seed of a run's noise draws: a hash of the model's matrices and parameters and of
    the test's frequencies, shapes, std and sensors.  The same run gives the same answer,
    and two tests of a structure are compared with independent draws (a study's runs are
    then independent, as a level's claim needs)."""
    h = hashlib.sha256()
    for mat in (pm.K0, pm.M0):
        mat = mat.tocsc()
        for a in (mat.data, mat.indices, mat.indptr):
            h.update(np.ascontiguousarray(a).tobytes())
    h.update(repr([p.key for p in pm.parameters]).encode())
    for a in (test.freq, test.shapes, test.freq_std, test.shape_std):
        if a is not None:
            h.update(np.ascontiguousarray(np.asarray(a, float)).tobytes())
    h.update(repr(list(test.sensors)).encode())
    return int.from_bytes(h.digest()[:4], "little")
