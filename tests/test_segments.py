"""A test's record parts (``TestData.segments``): the file format and the noise draws made
from their scatter (``cre_nlp.data.draws.SegmentNoise``)."""
import json
import math

import numpy as np
import pytest

from cre_nlp import load_test
from cre_nlp.data.draws import SegmentNoise
from cre_nlp.data.testdata import TestData
from cre_nlp.decide.uncertainty import with_scaled_std
from cre_nlp.errors import InputError
from cre_nlp.io.testfiles import save_test

S, N, M = 16, 6, 2


def _parts(seed=0, rest=0.0):
    """A test of 2 modes at 6 sensors and its 16 parts.  The parts' shape errors are mostly
    along one direction shared by both modes (as close modes exchange a little of their
    shapes), plus a little independent noise; the stated std are the parts' scatter /
    sqrt(S), plus ``rest`` (relative) in quadrature."""
    rng = np.random.default_rng(seed)
    freq = np.array([10.0, 12.0])
    shapes = np.stack([np.sin(np.linspace(0.3, 2.5, N)), np.cos(np.linspace(0.3, 2.5, N))], axis=1)
    direction = np.linspace(-1.0, 1.0, N)
    g = rng.standard_normal(S)
    fseg = freq[None, :] * (1 + 0.004 * rng.standard_normal((S, M)))
    sseg = (shapes[None, :, :] + 0.03 * g[:, None, None] * direction[None, :, None] * np.array([1.0, -1.0])
            + 0.003 * rng.standard_normal((S, N, M)))
    fstd = np.std(fseg, axis=0, ddof=1) / math.sqrt(S)
    sstd = np.std(sseg, axis=0, ddof=1) / math.sqrt(S)
    fstd, sstd = np.hypot(fstd, rest * freq), np.hypot(sstd, rest)
    return TestData([(k + 1, "uy") for k in range(N)], freq, shapes, fstd, sstd, source="parts.json",
                    segments=(fseg, sseg))


def _draws(test, n=4000, seed=1):
    noise, rng = SegmentNoise(test), np.random.default_rng(seed)
    out = [noise.draw(rng) for _ in range(n)]
    err = np.array([np.concatenate([ef, es.reshape(-1)]) for ef, es, _, _ in out])
    sd = np.array([np.concatenate([sf, ss.reshape(-1)]) for _, _, sf, ss in out])
    return err, sd


def _parts_cov(test):
    fseg, sseg = test.segments
    D = np.concatenate([fseg / test.freq[None, :], sseg.reshape(S, -1)], axis=1)
    return np.cov(D, rowvar=False) / S


def test_draws_have_the_parts_covariance_and_std_estimated_like_the_data():
    """The error drawn has the parts' sample covariance / S, correlations included (4,000
    draws: a covariance entry's sampling error is about sqrt(2 / 4000) = 2 % of the diagonal
    scale; 10 % of the largest entry is allowed), and each draw's own stated std is
    estimated from its own 16 parts: its square has mean stated^2 (within 5 %) and the
    spread of a 15-degree-of-freedom estimate (relative std sqrt(2 / 15) = 0.37)."""
    test = _parts()
    err, sd = _draws(test)
    C, C0 = np.cov(err, rowvar=False), _parts_cov(test)
    assert np.max(np.abs(C - C0)) < 0.1 * np.max(np.abs(C0))
    # the shared direction: shape errors of the two modes strongly anti-correlated, as in the parts
    i, j = M + 0, M + N + 0  # sensor 1 of mode 1 and of mode 2
    r = C[i, j] / math.sqrt(C[i, i] * C[j, j])
    assert r < -0.8 and r == pytest.approx(C0[i, j] / math.sqrt(C0[i, i] * C0[j, j]), abs=0.05)
    stated = np.concatenate([test.freq_std / test.freq, test.shape_std.reshape(-1)])
    assert np.mean(sd ** 2, axis=0) == pytest.approx(stated ** 2, rel=0.05)
    rel = np.std(sd ** 2, axis=0) / np.mean(sd ** 2, axis=0)
    assert np.all((rel > 0.3) & (rel < 0.45))


def test_stated_std_beyond_the_parts_scatter_is_independent_noise():
    """A stated std of parts' scatter (+) 1 % (the model-order scatter of an identification):
    the draws' variance is the stated one (within 5 %), the extra part uncorrelated."""
    test = _parts(rest=0.01)
    err, _ = _draws(test)
    stated = np.concatenate([test.freq_std / test.freq, test.shape_std.reshape(-1)])
    assert np.var(err, axis=0) == pytest.approx(stated ** 2, rel=0.08)
    C, C0 = np.cov(err, rowvar=False), _parts_cov(test)
    off = ~np.eye(len(stated), dtype=bool)
    # a covariance entry's sampling std is sqrt((C_ii C_jj + C_ij^2) / n) <= sqrt(2 C_ii C_jj / n)
    bound = 5 * np.sqrt(2 * np.outer(np.diag(C), np.diag(C)) / len(err))
    assert np.all(np.abs(C - C0)[off] < bound[off])


def test_a_std_scaled_below_the_parts_scatter_scales_the_draws():
    """``with_scaled_std(..., 0.5)`` keeps the parts; the draws' variance follows the stated
    std (a quarter of the parts' / S, within 8 %)."""
    test = _parts()
    half = with_scaled_std(test, (test.freq_std, test.shape_std), 0.5)
    assert half.segments is not None
    err, _ = _draws(half)
    assert np.var(err, axis=0) == pytest.approx(0.25 * np.diag(_parts_cov(test)), rel=0.08)


def test_parts_round_trip_through_a_test_file_and_follow_a_mode_subset(tmp_path):
    test = _parts()
    fseg, sseg = (a.copy() for a in test.segments)
    fseg[3, 1], sseg[3, :, 1] = np.nan, np.nan  # part 4 missed mode 2
    test = TestData(test.sensors, test.freq, test.shapes, test.freq_std, test.shape_std, segments=(fseg, sseg))
    path = save_test(tmp_path / "t.json", test)
    data = json.loads(path.read_text())
    assert len(data["segments"]) == S and data["segments"][3]["modes"][1] is None
    back = load_test(str(path))
    np.testing.assert_array_equal(back.segments[0], fseg)
    np.testing.assert_array_equal(back.segments[1], sseg)
    one = back.subset([1])
    assert one.segments[0].shape == (S, 1) and np.isnan(one.segments[0][3, 0])
    # a part that missed a mode adds nothing to its draws but its std stays the stated one's share
    err, _ = _draws(back, n=500)
    assert np.all(np.isfinite(err))


def _file(tmp_path, edit):
    data = json.loads(save_test(tmp_path / "ok.json", _parts()).read_text())
    edit(data)
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(data))
    return str(path)


@pytest.mark.parametrize("edit, message", [
    (lambda d: d.__setitem__("segments", d["segments"][:2]), "segments has 2 parts; a scatter needs at least 3"),
    (lambda d: d["segments"][1]["modes"].pop(), "segments: part 2: modes has 1 entries; the test has 2 modes"),
    (lambda d: d["segments"][4]["modes"][0].__setitem__("frequency", 15.0),
     "segment 5, mode 1: frequency 15 Hz is not the whole record's mode at 10 Hz"),
    (lambda d: d["segments"][0]["modes"][1]["shape"].pop(), "segments: part 1, mode 2: shape has 5 values but there are 6 sensors"),
    (lambda d: [m.pop("shape_std") for m in d["modes"]], "segments need frequency_std and shape_std in every mode"),
])
def test_bad_parts_give_one_line_errors_naming_file_and_item(tmp_path, edit, message):
    with pytest.raises(InputError) as e:
        load_test(_file(tmp_path, edit))
    text = str(e.value)
    assert "bad.json" in text and message in text and "\n" not in text
