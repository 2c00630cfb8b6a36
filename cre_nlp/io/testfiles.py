"""Reading and writing test files: measured modes as JSON (SI units).

Test file::

    {"sensors": [{"node": 3, "dof": "uy"}, ...],
     "modes": [{"frequency": 2.538, "shape": [...one value per sensor...],
                "frequency_std": 0.05, "shape_std": [...]}, ...]}   (std optional)

A test file written by ``cre-nlp identify`` also holds per mode ``damping``,
``damping_std`` and ``mpc`` (checked, unused by the CRE), an
``"identification"`` object (method, settings, how each std was obtained) and
``"segments"``: the same modes identified on each part of the record,
``[{"modes": [{"frequency": f, "shape": [...]} or null, ...]}, ...]`` (null: the
part missed the mode), whose scatter the noise test draws from
(``TestData.segments``).

Test files named ``*.uff`` / ``*.unv`` are universal files instead (see
``cre_nlp.io.uff``); a JSON file holding ``{"mat": ...}`` names identified modes
kept in a MATLAB file (``cre_nlp.io.matrices.test_from_mat``).

Every object may also hold a ``"comment"`` key, which is ignored.  Anything
wrong in a file raises ``InputError`` with a one-line message naming the file,
the item and the problem.  Values must be admissible as ``FREQUENCY_RANGE`` and
the constants after it state; shapes of an extreme scale are rescaled exactly
(a power of two).  Floats are written with ``repr`` precision, so a saved test
loads back exactly.  Model files are ``cre_nlp.io.models``'.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from cre_nlp.data.testdata import MIN_SEGMENTS, SENSOR_DOFS, TestData, segments_to_list
from cre_nlp.errors import InputError
from cre_nlp.io.jsonfile import Checker as _Checker
from cre_nlp.io.jsonfile import describe as _describe
from cre_nlp.io.jsonfile import plain_int as _plain_int
from cre_nlp.io.jsonfile import read_json as _read_json
from cre_nlp.io.jsonfile import write_json as _write_json

__all__ = ["load_test", "save_test", "test_from_dict", "test_to_dict"]

#: Admissible test data.  Frequencies: 1e-6 Hz (a period of 11 days) to 1e9 Hz.
#: A frequency_std at most 0.2 x its frequency: the noise draws of the update
#: scale the frequency by 1 + (std / f) z with z standard normal, and at 0.2 a
#: draw is <= 0 with probability 3e-7; modal identification states a few
#: percent at most.  A shape_std at most 10 x the largest shape component of
#: its mode (beyond, the data say nothing about the shape).
FREQUENCY_RANGE = (1e-6, 1e9)
MAX_FREQUENCY_STD_FRACTION = 0.2
MAX_SHAPE_STD_RATIO = 10.0
#: Shapes may have any scale: a mode whose largest component lies outside this
#: band is rescaled (with its shape_std) by a power of two, which is exact, so
#: that squares and products of components stay finite; within the band the
#: values are kept as they are.  Below ``MIN_SHAPE_SCALE`` the components fall
#: into the subnormal floats and lose their digits: an error.
SHAPE_SCALE_BAND = (1e-30, 1e30)
MIN_SHAPE_SCALE = 1e-290


def load_test(path, model=None, tol: float | None = None) -> TestData:
    """Read a test file: ``TestData`` (frequencies in Hz, shapes per sensor).

    ``.uff`` / ``.unv`` files are universal files (``cre_nlp.io.uff.load_test_uff``):
    ``model`` (a ``Frame2D``) maps their nodes to the model's, by id or by
    coordinates within ``tol`` metres.  Other files are JSON (``model`` unused).
    Either is checked against ``FREQUENCY_RANGE`` and ``MIN_SHAPE_SCALE``, and
    shapes of an extreme scale are rescaled exactly (``SHAPE_SCALE_BAND``).
    """
    if Path(path).suffix.lower() in (".uff", ".unv"):
        from cre_nlp.io.uff import load_test_uff
        test = load_test_uff(path, model=model, tol=tol)
        return _admissible_modes(test, test.source)
    data, name = _read_json(path)
    if tol is not None:
        raise InputError(f"{name}: a node tolerance applies to UFF test files (.uff, .unv) only; "
                         f"a JSON test names the model's nodes")
    if isinstance(data, dict) and "mat" in data:  # identified modes kept in a MATLAB file
        from cre_nlp.io.matrices import test_from_mat

        _Checker(name).obj(data, "", ("mat",))
        return _admissible_modes(test_from_mat(data["mat"], Path(path).parent, source=name), name)
    return test_from_dict(data, source=name)


def _admissible_modes(test, name):
    """``test`` (read from a universal file) checked against ``FREQUENCY_RANGE`` and
    ``MIN_SHAPE_SCALE``, its shapes rescaled as in JSON files (``SHAPE_SCALE_BAND``)."""
    ck = _Checker(name)
    factor = np.ones(test.n_modes)
    for k in range(test.n_modes):
        ck.in_range(float(test.freq[k]), f"mode {k + 1}: frequency", *FREQUENCY_RANGE, "Hz")
        peak = float(np.max(np.abs(test.shapes[:, k])))
        if peak < MIN_SHAPE_SCALE:
            ck.bad(f"mode {k + 1}: shape", f"has no component above {MIN_SHAPE_SCALE:g} in magnitude (largest "
                                           f"{peak:.3g}): too small to keep its digits in double precision")
        if not SHAPE_SCALE_BAND[0] <= peak <= SHAPE_SCALE_BAND[1]:
            factor[k] = 2.0 ** -math.frexp(peak)[1]  # exact: only the exponent changes
    if np.all(factor == 1.0):
        return test
    std = None if test.shape_std is None else test.shape_std * factor
    return TestData(test.sensors, test.freq, test.shapes * factor, test.freq_std, std, source=test.source)


def test_from_dict(data, source: str = "test data") -> TestData:
    """``TestData`` from the parsed JSON structure of a test file (admissible values:
    ``FREQUENCY_RANGE`` and the constants after it)."""
    ck = _Checker(source)
    ck.obj(data, "", ("sensors", "modes"), ("identification", "segments"))
    if "identification" in data:  # how the modes were identified (cre-nlp identify): kept for the reader
        ck.obj(data["identification"], "identification", any_keys=True)
    sensors = _parse_sensors(ck, data["sensors"])
    n = len(sensors)
    count = f"there {'is' if n == 1 else 'are'} {n} sensor{'' if n == 1 else 's'}"
    freq, shapes, fstd, sstd, factors = [], [], [], [], []
    for k, item in enumerate(ck.lst(data["modes"], "modes", nonempty=True)):
        f, shape, f_std, s_std, factor = _parse_mode(ck, item, f"mode {k + 1}", n, count)
        freq.append(f)
        shapes.append(shape)
        fstd.append(f_std)
        sstd.append(s_std)
        factors.append(factor)
    for key, vals in (("frequency_std", fstd), ("shape_std", sstd)):
        have = [v is not None for v in vals]
        if any(have) and not all(have):
            k = have.index(not have[0])
            ck.bad(f"mode {k + 1}", f"{'has' if have[k] else 'has no'} {key} but mode 1 "
                                     f"{'has' if have[0] else 'has none'}; give it for every mode or none")
    segments = None
    if "segments" in data:
        if fstd[0] is None or sstd[0] is None:
            ck.bad("segments", "need frequency_std and shape_std in every mode (the scatter is theirs)")
        segments = _parse_segments(ck, data["segments"], len(freq), n, count, factors)
    return TestData(tuple(sensors), np.array(freq), np.array(shapes).T,
                    np.array(fstd) if fstd[0] is not None else None,
                    np.array(sstd).T if sstd[0] is not None else None, source=source, segments=segments)


def _parse_segments(ck, items, m, n, count, factors):
    """``"segments"``: one object per record part, ``{"modes": [{"frequency": f, "shape": [...]}
    or null (the part missed the mode), one per mode]}``; (freq (S, m), shapes (S, n, m)) with
    NaN where missed, each mode's shapes rescaled as its own (``factors``)."""
    items = ck.lst(items, "segments", nonempty=True)
    if len(items) < MIN_SEGMENTS:
        ck.bad("segments", f"has {len(items)} parts; a scatter needs at least {MIN_SEGMENTS}")
    fseg, sseg = np.full((len(items), m), np.nan), np.full((len(items), n, m), np.nan)
    for j, part in enumerate(items):
        where = f"segments: part {j + 1}"
        ck.obj(part, where, ("modes",))
        modes = ck.lst(part["modes"], f"{where}: modes")
        if len(modes) != m:
            ck.bad(f"{where}: modes", f"has {len(modes)} entries; the test has {m} modes (null for a mode "
                                      f"the part missed)")
        for i, item in enumerate(modes):
            if item is None:
                continue
            w = f"{where}, mode {i + 1}"
            ck.obj(item, w, ("frequency", "shape"))
            f = ck.number(item["frequency"], f"{w}: frequency", positive=True)
            fseg[j, i] = f
            sseg[j, :, i] = np.array(ck.numbers(item["shape"], f"{w}: shape", n, "values", count)) * factors[i]
    return fseg, sseg


def _parse_sensors(ck, items):
    sensors = []
    first = {}
    for k, item in enumerate(ck.lst(items, "sensors", nonempty=True)):
        where = f"sensor {k + 1}"
        ck.obj(item, where, ("node", "dof"))
        node = ck.integer(item["node"], f"{where}: node")
        dof = ck.dof(item["dof"], f"{where} (node {node})", names=SENSOR_DOFS)
        if (node, dof) in first:
            ck.fail(where, f"node {node} {dof} is listed twice (also sensor {first[(node, dof)] + 1})")
        first[(node, dof)] = k
        sensors.append((node, dof))
    return sensors


#: keys of an identified mode (``cre-nlp identify``) beside frequency and shape: ratios in [0, 1]
IDENTIFIED_KEYS = ("damping", "damping_std", "mpc")


def _parse_mode(ck, item, where, n, count):
    """(frequency, shape, frequency_std or None, shape_std or None, the rescaling factor) of
    one mode, checked and, when its scale is extreme, rescaled (``SHAPE_SCALE_BAND``)."""
    ck.obj(item, where, ("frequency", "shape"), ("frequency_std", "shape_std") + IDENTIFIED_KEYS)
    for key in IDENTIFIED_KEYS:  # identified damping and MPC: checked, not used by the CRE
        if key in item:
            v = ck.number(item[key], f"{where}: {key}", nonnegative=True)
            if v > 1:
                ck.bad(f"{where}: {key}", f"= {v:.6g} must be at most 1 (a ratio)")
    f = ck.number(item["frequency"], f"{where}: frequency")
    if not f > 0:
        ck.bad(f"{where}: frequency", f"must be > 0 Hz, got {_describe(item['frequency'])}")
    ck.in_range(f, f"{where}: frequency", *FREQUENCY_RANGE, "Hz")
    shape = ck.numbers(item["shape"], f"{where}: shape", n, "values", count)
    if not any(shape):
        ck.bad(f"{where}: shape", "is all zeros")
    f_std = s_std = None
    if "frequency_std" in item:
        f_std = ck.number(item["frequency_std"], f"{where}: frequency_std", nonnegative=True)
        if f_std > MAX_FREQUENCY_STD_FRACTION * f:
            ck.bad(f"{where}: frequency_std", f"= {f_std:.6g} Hz is {f_std / f:.3g} x the frequency {f:.6g} Hz; "
                                              f"at most {MAX_FREQUENCY_STD_FRACTION:g} x is admissible")
    peak = max(abs(v) for v in shape)
    if "shape_std" in item:
        s_std = ck.numbers(item["shape_std"], f"{where}: shape_std", n, "values", count, nonnegative=True)
        k = int(np.argmax(s_std))
        if s_std[k] > MAX_SHAPE_STD_RATIO * peak:
            ck.bad(f"{where}: shape_std value {k + 1}", f"= {s_std[k]:.6g} is {s_std[k] / peak:.3g} x the largest "
                                                       f"shape component of the mode ({peak:.6g}); at most "
                                                       f"{MAX_SHAPE_STD_RATIO:g} x is admissible")
    if peak < MIN_SHAPE_SCALE:
        ck.bad(f"{where}: shape", f"has no component above {MIN_SHAPE_SCALE:g} in magnitude (largest "
                                  f"{peak:.3g}): too small to keep its digits in double precision; rescale it")
    if not SHAPE_SCALE_BAND[0] <= peak <= SHAPE_SCALE_BAND[1]:
        factor = 2.0 ** -math.frexp(peak)[1]  # exact: only the exponent changes
        shape = [v * factor for v in shape]
        s_std = None if s_std is None else [v * factor for v in s_std]
    else:
        factor = 1.0
    return f, shape, f_std, s_std, factor


test_from_dict.__test__ = False  # not a pytest test


def test_to_dict(test: TestData) -> dict:
    """The JSON structure of a test file (see ``load_test``)."""
    modes = []
    for i in range(test.n_modes):
        m = {"frequency": float(test.freq[i]), "shape": [float(v) for v in test.shapes[:, i]]}
        if test.freq_std is not None:
            m["frequency_std"] = float(test.freq_std[i])
        if test.shape_std is not None:
            m["shape_std"] = [float(v) for v in test.shape_std[:, i]]
        modes.append(m)
    sensors = [{"node": _plain_int(n, "sensor node", test.source), "dof": str(d)} for n, d in test.sensors]
    out = {"sensors": sensors, "modes": modes}
    if test.segments is not None:
        out["segments"] = segments_to_list(*test.segments)
    return out


test_to_dict.__test__ = False


def save_test(path, test: TestData) -> str | Path:
    """Write ``test`` (a ``TestData``) to ``path``; returns ``path``."""
    return _write_json(path, test_to_dict(test))
