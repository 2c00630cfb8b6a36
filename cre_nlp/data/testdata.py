"""Measured modal data: frequencies (Hz) and mode shapes at sensor DOFs.

Shapes are arrays ``(n_sensors, n_modes)`` in any scale and sign.  MAC,
frequency errors and the pairing of test modes to FE modes live here too.
The "measured" modes of a simulated real structure are
``cre_nlp.data.simulate.simulate_test``.

Before anything is fitted the test is checked against itself (``check_modes``:
distinct modes, enough sensors to tell them apart) and against the model
(``check_order``: frequencies in the order the shapes pair; ``mismatch``: the
test belongs to this model at all).  The thresholds are stated where they are
defined.
"""
from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment

from cre_nlp.errors import InputError

#: Two test modes apart in frequency (by more than ``ORDER_RATIO``) whose shapes have a MAC
#: above this at the sensors cannot be told apart: it is 1 - ``pair_modes``' ambiguity gap
#: (0.1), so either could pair with the same FE mode.  Distinct modes stay well below it: the
#: largest off-diagonal auto-MAC measured was 0.20 on the cantilever (7 sensors, 5 modes,
#: 2 % / 10 % noise, 5 seeds), 0.11 on the portal frame and 0.52 on the measured footbridge.
#: Close modes (within ``ORDER_RATIO``) are a nearly repeated pair whose shapes mix with any
#: change of the structure: the truss's modes 8 and 9, 0.4 % apart, reach a MAC of 0.94 (78
#: sensors, an element's I halved, 2 % / 10 % noise, largest of 150 seeds), and are valid
#: data.  Above SAME_SHAPE_MAC any two modes are one shape given twice.
DISTINCT_MAC = 0.9
SAME_SHAPE_MAC = 0.99
#: Two test frequencies closer than this (relative) are one value given twice: identified
#: frequencies of distinct modes differ in far more digits than that.
SAME_FREQUENCY = 1e-6
#: Test frequencies out of increasing order while the shapes pair with the model's modes in
#: order: a warning within this ratio (noise can reorder close modes: at 2 % noise the
#: portal frame's modes 3 and 4, 4 to 18 % apart with its hidden effects, came within 0.1 %
#: of each other), an error beyond it (the frequencies were given to the wrong shapes).
ORDER_RATIO = 1.05
#: The test does not belong to the model when every paired frequency is off by more than
#: this factor: a factor 3 in frequency is 9 in the stiffness-to-mass ratio of the whole
#: structure, about the default upper factor bound (10) applied everywhere -- no local
#: correction, but units (rad/s given as Hz is 6.3), the material or another structure.
FREQUENCY_RATIO = 3.0
#: ... or when more than half of the test modes pair with no model mode at a MAC of at least
#: this (``pair_modes``' low-MAC level) within that factor in frequency: the shapes then do
#: not describe this model's modes (random shapes at 7 sensors still reach a MAC of 0.5 with
#: some of 10 FE modes, but at the frequency of another mode).
LOW_MAC = 0.5


class PairingWarning(UserWarning):
    """Test modes and FE modes pair ambiguously or out of order."""


@dataclass(frozen=True)
class TestData:
    """Measured modes: ``sensors`` list of (node, dof); ``freq`` (n_modes,) Hz;
    ``shapes`` (n_sensors, n_modes); optional ``freq_std`` (Hz) and
    ``shape_std`` (same shape as ``shapes``, same units).

    ``segments`` (optional, with the std): the same modes identified on S
    equal parts of the record, ``(freq (S, n_modes) Hz, shapes (S, n_sensors,
    n_modes))`` in the units of ``shapes``, NaN where a part missed a mode.
    Their scatter / sqrt(S) is the error of the whole record's estimate, with
    its correlations between components and modes; the noise test draws its
    noise from it (``cre_nlp.data.draws.null_draws``)."""

    __test__ = False  # not a pytest class

    sensors: tuple
    freq: np.ndarray
    shapes: np.ndarray
    freq_std: np.ndarray | None = None
    shape_std: np.ndarray | None = None
    source: str = "test data"
    segments: tuple | None = None

    def __post_init__(self):
        src = self.source
        freq = np.asarray(self.freq, float).reshape(-1)
        shapes = np.asarray(self.shapes, float)
        if shapes.ndim == 1:
            shapes = shapes[:, None]
        object.__setattr__(self, "freq", freq)
        object.__setattr__(self, "shapes", shapes)
        object.__setattr__(self, "sensors", tuple(tuple(s) for s in self.sensors))
        if len(freq) == 0:
            raise InputError(f"{src}: no modes given")
        if len(self.sensors) == 0:
            raise InputError(f"{src}: no sensors given")
        for k, s in enumerate(self.sensors):
            if len(s) != 2 or not isinstance(s[1], str):
                raise InputError(f"{src}: sensor {k + 1}: must be a (node, dof name) pair, got {s!r}")
        if shapes.shape != (len(self.sensors), len(freq)):
            raise InputError(f"{src}: shapes have shape {shapes.shape}, expected (n_sensors, n_modes) = "
                             f"({len(self.sensors)}, {len(freq)})")
        for i, f in enumerate(freq):
            if not math.isfinite(f):
                raise InputError(f"{src}: mode {i + 1}: frequency is {f} (NaN or inf)")
            if f <= 0:
                raise InputError(f"{src}: mode {i + 1}: frequency must be > 0 Hz, got {f}")
        bad = ~np.isfinite(shapes)
        if bad.any():
            s, m = np.argwhere(bad)[0]
            raise InputError(f"{src}: mode {m + 1}, sensor {s + 1}: shape component is NaN or inf")
        for i in range(len(freq)):
            if not np.any(shapes[:, i]):
                raise InputError(f"{src}: mode {i + 1}: shape is all zeros")
        if self.freq_std is not None:
            fs = np.asarray(self.freq_std, float).reshape(-1)
            if fs.shape != freq.shape or not np.all(np.isfinite(fs)) or np.any(fs < 0):
                raise InputError(f"{src}: frequency_std must be one finite value >= 0 per mode")
            object.__setattr__(self, "freq_std", fs)
        if self.shape_std is not None:
            ss = np.asarray(self.shape_std, float)
            if ss.ndim == 1:
                ss = ss[:, None]
            if ss.shape != shapes.shape or not np.all(np.isfinite(ss)) or np.any(ss < 0):
                raise InputError(f"{src}: shape_std must be finite, >= 0 and shaped like the shapes")
            object.__setattr__(self, "shape_std", ss)
        if self.segments is not None:
            object.__setattr__(self, "segments", _checked_segments(self, src))

    @property
    def n_modes(self):
        return len(self.freq)

    @property
    def lam(self):
        """Measured eigenvalues (2 pi f)^2, (rad/s)^2."""
        return (2 * math.pi * self.freq) ** 2

    def subset(self, modes):
        modes = list(modes)
        return TestData(self.sensors, self.freq[modes], self.shapes[:, modes],
                        None if self.freq_std is None else self.freq_std[modes],
                        None if self.shape_std is None else self.shape_std[:, modes], self.source,
                        None if self.segments is None else (self.segments[0][:, modes],
                                                            self.segments[1][:, :, modes]))


#: the fewest record parts whose scatter is a std (``TestData.segments``)
MIN_SEGMENTS = 3
#: the DOF names a test file's sensors may have: a plane or space frame's, or "dof" (a matrix
#: model's numbered rows); the model says which it has (``ParametricModel.sensor_index``)
SENSOR_DOFS = ("ux", "uy", "uz", "rx", "ry", "rz", "dof")
#: a part's frequency of a mode within this ratio of the whole record's: the same mode
SEGMENT_FREQUENCY_RATIO = 1.2


def segments_to_list(fseg: np.ndarray, sseg: np.ndarray) -> list:
    """The ``"segments"`` list of a test file from (freq (S, m), shapes (S, n, m)), NaN = missed."""
    return [{"modes": [None if not math.isfinite(fseg[j, i]) else
                       {"frequency": float(fseg[j, i]), "shape": [float(v) for v in sseg[j, :, i]]}
                       for i in range(fseg.shape[1])]} for j in range(fseg.shape[0])]


def _checked_segments(test, src):
    """``test.segments`` as (freq (S, m), shapes (S, n, m)) float arrays, checked."""
    try:
        fseg, sseg = (np.asarray(a, float) for a in test.segments)
    except (TypeError, ValueError):
        raise InputError(f"{src}: segments must be (frequencies (S, n_modes), shapes (S, n_sensors, "
                         f"n_modes)) arrays") from None
    n, m = test.shapes.shape
    if fseg.ndim != 2 or fseg.shape[1] != m or sseg.shape != (fseg.shape[0], n, m):
        raise InputError(f"{src}: segments have shapes {fseg.shape} and {sseg.shape}, expected (S, {m}) and "
                         f"(S, {n}, {m})")
    if fseg.shape[0] < MIN_SEGMENTS:
        raise InputError(f"{src}: {fseg.shape[0]} segments are too few for a scatter; give at least "
                         f"{MIN_SEGMENTS}")
    if test.freq_std is None or test.shape_std is None:
        raise InputError(f"{src}: segments need frequency_std and shape_std for every mode")
    missed = ~np.isfinite(fseg)
    if np.any(np.isinf(fseg)) or np.any(np.isinf(sseg)) or np.any(np.isnan(sseg) != missed[:, None, :]):
        raise InputError(f"{src}: segments: a part's mode must have a finite frequency and shape, or neither")
    ratio = np.where(missed, 1.0, fseg / test.freq[None, :])
    with np.errstate(divide="ignore"):
        off = ~(ratio > 0) | (np.maximum(ratio, 1.0 / ratio) > SEGMENT_FREQUENCY_RATIO)
    if off.any():
        k, i = np.argwhere(off)[0]
        raise InputError(f"{src}: segment {k + 1}, mode {i + 1}: frequency {fseg[k, i]:.6g} Hz is not the "
                         f"whole record's mode at {test.freq[i]:.6g} Hz (beyond a ratio of "
                         f"{SEGMENT_FREQUENCY_RATIO:g})")
    return fseg, sseg


def mac(a, b):
    """Modal assurance criterion matrix between columns of a and b."""
    a = np.asarray(a, float).reshape(np.shape(a)[0], -1)
    b = np.asarray(b, float).reshape(np.shape(b)[0], -1)
    num = np.abs(a.T @ b) ** 2
    den = np.outer(np.einsum("ij,ij->j", a, a), np.einsum("ij,ij->j", b, b))
    return num / den


@dataclass(frozen=True)
class Pairing:
    """Test mode i pairs with FE mode ``fe[i]``; ``mac`` the paired MAC values."""

    fe: np.ndarray
    mac: np.ndarray
    mac_matrix: np.ndarray
    messages: tuple
    #: test modes (0-based) with no model mode in their frequency band (``pair_modes``)
    unmatched: tuple = ()
    #: (test mode, its model mode, the look-alike model modes in its band), 0-based
    alike: tuple = ()

    @property
    def swapped(self):
        return bool(np.any(self.fe != np.sort(self.fe)))


#: model modes are computed at least up to this factor above the test's highest frequency
#: for the pairing (``covering_modes``): a test may skip modes its sensors cannot see
#: (local ones: the space frame's modes 5-16, at most 20 % of their largest component at a
#: sensor, between its modes 4 and 17)
COVER_RATIO = 1.1


def pairing_count(test):
    """How many model modes the pairing starts from: max(n + 4, 2 n) for n test modes."""
    return max(test.n_modes + 4, 2 * test.n_modes)


#: the pairing computes at most this many model modes per test mode (``covering_modes``): a
#: test beyond them (given in rad/s, or of another structure) is left to ``mismatch``
MAX_COVER_MODES = 10


def covering_modes(pm, test, p=None, n=None):
    """The lowest modes of ``pm`` (at ``p``) to pair ``test`` with: ``n`` (default
    ``pairing_count``), doubled until the highest passes ``COVER_RATIO`` x the test's
    highest frequency, every mode with mass is in, or ``MAX_COVER_MODES`` per test mode."""
    k = n or pairing_count(test)
    cap = min(int(np.count_nonzero(abs(pm.M0).sum(axis=0))), pm.n_dofs,
              max(k, MAX_COVER_MODES * test.n_modes))
    k = min(k, cap)
    top = COVER_RATIO * float(np.max(test.freq))
    while True:
        modes = pm.modes(k, p=p)
        if k >= cap or modes.freq[-1] >= top:
            return modes
        k = min(2 * k, cap)


def paired_model_modes(pm, test, p=None, n=None):
    """(the modes of ``pm`` at ``p`` to pair ``test`` with (``covering_modes``, from ``n``),
    the sensor rows, their pairing with the test's modes), pairing warnings silenced: the one
    pairing of a model's modes that every comparison with the test uses."""
    modes = covering_modes(pm, test, p=p, n=n)
    idx = pm.sensor_index(test.sensors, test.source)
    return modes, idx, pair_test(test, modes, idx)


#: The pairing's frequency band: a model mode within this relative distance of a test mode's
#: frequency (or within 3 of its stated std, if wider) is a plausible partner.  A model error
#: moves frequencies by a few % (the footbridge's largest, 20 %, is a model-form error and
#: is named as such); beyond the band the MAC alone must carry the pairing.
PAIR_BAND = 0.10
#: In the pairing's cost, a MAC shortfall of this much weighs as one band in frequency:
#: a model mode 1 - DISTINCT_MAC lower in MAC is worth one band nearer in frequency.  Shapes
#: that look alike at the sensors (MAC 0.9-0.9998 between model modes 25-80 % apart) are then
#: told apart by frequency, and distinct shapes (a MAC gap of 0.5 or more) by shape even 20 %
#: off in frequency (5 bands of MAC against 2 of frequency).
MAC_PER_BAND = 0.1


def pair_modes(test_shapes, fe_shapes, ambiguous_gap=0.1, low_mac=0.5, warn=True, test_freq=None, fe_freq=None,
               freq_std=None):
    """Pair test modes to FE modes (Hungarian assignment): by maximum total MAC when no
    frequencies are given; with ``test_freq`` and ``fe_freq`` (Hz) on a cost from both, in
    each test mode's band (``PAIR_BAND`` relative, or 3 ``freq_std`` if wider):

        cost_ij = (1 - MAC_ij) / MAC_PER_BAND + |ln(f_j / f_i)| / band_i

    so that model modes the sensors cannot tell apart (MAC above ``DISTINCT_MAC`` between
    them) pair by frequency, and distinct shapes by shape.

    Messages (a ``PairingWarning`` each when ``warn``): a pair's MAC below ``low_mac``; a
    test mode with no model mode in its band ("test mode 3 at 9.30 Hz has no model mode
    within 10 %"); two model modes in a test mode's band that look alike at the sensors
    (the cost chose; ``Pairing.alike`` lists them); without frequencies, the best and
    second-best MAC less than ``ambiguous_gap`` apart; and a pairing out of order.
    """
    m = mac(test_shapes, fe_shapes)
    n_t = m.shape[0]
    use_f = test_freq is not None and fe_freq is not None
    if use_f:
        ft = np.asarray(test_freq, float)
        ff = np.asarray(fe_freq, float)
        band = np.full(n_t, PAIR_BAND)
        if freq_std is not None:
            band = np.maximum(band, 3.0 * np.asarray(freq_std, float) / np.abs(ft))
        dist = np.abs(np.log(np.maximum(ff[None, :], 1e-300) / np.maximum(ft[:, None], 1e-300)))
        cost = (1.0 - m) / MAC_PER_BAND + dist / band[:, None]
    else:
        cost = -m
    rows, cols = linear_sum_assignment(cost)
    fe = np.empty(n_t, dtype=int)
    fe[rows] = cols
    paired = m[np.arange(n_t), fe]
    msgs, alike, unmatched = [], [], []
    among = mac(fe_shapes, fe_shapes) if use_f else None
    for i in range(n_t):
        j = fe[i]
        if use_f:
            near = np.flatnonzero(dist[i] <= band[i])
            if dist[i, j] > band[i]:
                unmatched.append(i)
                msgs.append(f"test mode {i + 1} at {ft[i]:.4g} Hz has no model mode within {100 * band[i]:.3g} %: "
                            f"paired with model mode {j + 1} at {ff[j]:.4g} Hz ({100 * (ff[j] / ft[i] - 1):+.1f} %, "
                            f"MAC {paired[i]:.2f})")
            twins = [int(k) for k in near if k != j and among[j, k] > DISTINCT_MAC]
            if twins:
                alike.append((i, j, *twins))
                msgs.append(f"test mode {i + 1} ({ft[i]:.4g} Hz): model modes "
                            + ", ".join(f"{k + 1} ({ff[k]:.4g} Hz)" for k in [j, *twins])
                            + f" look alike at the sensors (MAC {max(among[j, k] for k in twins):.3f}) within "
                              f"{100 * band[i]:.3g} %: paired with model mode {j + 1} on frequency and shape together")
        if paired[i] < low_mac:
            msgs.append(f"test mode {i + 1} pairs with FE mode {j + 1} at a low MAC of {paired[i]:.2f}")
        elif not use_f:
            others = np.delete(m[i], j)
            if others.size and paired[i] - others.max() < ambiguous_gap:
                k = int(np.argsort(-m[i])[1] if np.argmax(m[i]) == j else np.argmax(m[i]))
                msgs.append(f"test mode {i + 1}: pairing is ambiguous (MAC {paired[i]:.2f} with FE mode "
                            f"{j + 1}, {m[i, k]:.2f} with FE mode {k + 1})")
    if np.any(fe != np.arange(len(fe))) and np.any(fe != np.sort(fe)):
        swaps = [f"test {i + 1} <-> FE {fe[i] + 1}" for i in range(len(fe)) if fe[i] != i]
        msgs.append("test and FE modes are out of order: " + ", ".join(swaps))
    if warn:
        for s in msgs:
            warnings.warn(s, PairingWarning, stacklevel=2)
    return Pairing(fe=fe, mac=paired, mac_matrix=m, messages=tuple(msgs), unmatched=tuple(unmatched),
                   alike=tuple(alike))


def pair_test(test, modes, idx, warn=False):
    """The pairing of ``test``'s modes with ``modes`` (a ``Modes`` of the model) at the sensor
    rows ``idx``, on frequency and shape (``pair_modes``): the one pairing every comparison
    of a model with the test uses -- the data's, the likelihood's, the noise draws', the
    uncertainties' and the eigensensitivities'."""
    with warnings.catch_warnings():
        if not warn:
            warnings.simplefilter("ignore", PairingWarning)
        return pair_modes(test.shapes, modes.phi[idx, :], warn=warn, test_freq=test.freq, fe_freq=modes.freq,
                          freq_std=test.freq_std)


def _pairs(n):
    return [(i, j) for i in range(n) for j in range(i + 1, n)]


def check_modes(test):
    """Raise ``InputError`` naming the modes if the test's modes are not distinct.

    Fewer sensors than modes (the shapes' rank is below the number of modes),
    two modes with the same frequency (``SAME_FREQUENCY``), or with the same
    shape (MAC above ``SAME_SHAPE_MAC``), or apart in frequency with shapes the
    sensors cannot tell apart (MAC above ``DISTINCT_MAC``).  Shapes linearly
    dependent at the sensors although pairwise distinct only warn
    (``PairingWarning``): each mode is fitted on its own and pairs by its own
    MAC; the cantilever's 20 modes at 20 sensors (15 of them uy, for 17 bending
    modes) are dependent and are updated exactly."""
    src, n, n_s, f = test.source, test.n_modes, len(test.sensors), test.freq
    if n > 1 and n_s < n:
        raise InputError(f"{src}: {n} modes but {n_s} sensor{'s' if n_s > 1 else ''}: the shapes cannot tell modes "
                         f"1-{n} apart (their rank is at most {n_s}); give at least {n} sensors or fewer modes")
    auto = mac(test.shapes, test.shapes)
    for i, j in _pairs(n):
        same_f = abs(f[i] - f[j]) <= SAME_FREQUENCY * max(f[i], f[j])
        apart = max(f[i], f[j]) > ORDER_RATIO * min(f[i], f[j])
        if same_f or auto[i, j] > (DISTINCT_MAC if apart else SAME_SHAPE_MAC):
            raise InputError(f"{src}: " + _not_distinct(i, j, f, auto[i, j], same_f))
    u = test.shapes / np.linalg.norm(test.shapes, axis=0)
    _, sv, vt = np.linalg.svd(u, full_matrices=False)
    if sv[-1] < 1e-8 * sv[0]:  # pairwise distinct, so MAC pairing still works: a warning
        dep = [str(k + 1) for k in np.flatnonzero(np.abs(vt[-1]) > 0.1)]
        warnings.warn(f"{src}: the shapes of modes {', '.join(dep)} are linearly dependent at the sensors (each "
                      f"pair is distinct); more sensors would tell these modes apart better", PairingWarning,
                      stacklevel=2)


def _not_distinct(i, j, f, m, same_f):
    modes = f"modes {i + 1} and {j + 1}"
    if same_f and m > SAME_SHAPE_MAC:
        return f"mode {j + 1} repeats mode {i + 1} (same frequency {f[i]:.6g} Hz, shape MAC {m:.4f}): a mode given twice"
    if same_f:
        return (f"{modes} have the same frequency ({f[i]:.6g} Hz): a frequency given to two modes; each mode needs "
                f"its own identified frequency")
    if m > SAME_SHAPE_MAC:
        return (f"{modes} have the same shape at the sensors (MAC {m:.4f}, frequencies {f[i]:.6g} and {f[j]:.6g} Hz): "
                f"a shape given to two modes")
    return (f"the sensors cannot tell {modes} apart ({f[i]:.6g} and {f[j]:.6g} Hz; MAC {m:.3f} between their shapes, "
            f"above {DISTINCT_MAC}); add sensors where the two differ, or drop one of them")


def check_order(test, pairing):
    """Frequencies against the shapes' order: for test modes i < j with f_i > f_j whose
    shapes pair with FE modes in the order i, j (both at MAC >= ``LOW_MAC``), the
    frequencies were given to the wrong shapes.  ``InputError`` naming the modes when
    f_i / f_j > ``ORDER_RATIO``, else a ``PairingWarning``."""
    f, fe, ok = test.freq, pairing.fe, pairing.mac >= LOW_MAC
    for i, j in _pairs(test.n_modes):
        if f[i] > f[j] and fe[i] < fe[j] and ok[i] and ok[j]:
            msg = (f"test modes {i + 1} and {j + 1}: frequency {f[i]:.6g} Hz before {f[j]:.6g} Hz, while their "
                   f"shapes pair with FE modes {fe[i] + 1} and {fe[j] + 1} in that order: frequencies swapped "
                   f"between the modes? List the modes by increasing frequency, each with its own shape")
            if f[i] > ORDER_RATIO * f[j]:
                raise InputError(f"{test.source}: {msg}")
            warnings.warn(msg, PairingWarning, stacklevel=2)


def mismatch(test, f_model, pairing):
    """Why the test does not belong to the model (one sentence with the checks), or None.

    ``f_model``: the model's frequencies of the paired FE modes.  A test mode
    *matches* when it pairs at a MAC of at least ``LOW_MAC`` with a model mode
    whose frequency is within a factor ``FREQUENCY_RATIO`` of its own.  The test
    does not belong to the model when every frequency ratio is outside that
    range, or when more than half of its modes match nothing."""
    f_model = np.asarray(f_model, float)
    ratio = test.freq / f_model
    far = (ratio > FREQUENCY_RATIO) | (ratio < 1.0 / FREQUENCY_RATIO)
    unmatched = far | (pairing.mac < LOW_MAC)
    checks = (f"checks: test/model frequency ratio {ratio.min():.3g} to {ratio.max():.3g} (outside 1/{FREQUENCY_RATIO:g}"
              f" to {FREQUENCY_RATIO:g} for {int(far.sum())} of {test.n_modes} modes), paired MAC "
              f"{pairing.mac.min():.2f} to {pairing.mac.max():.2f} (below {LOW_MAC:g} for "
              f"{int(np.sum(pairing.mac < LOW_MAC))})")
    if far.all():
        return (f"the test does not match this model: the test frequencies are {np.median(ratio):.3g}x the model's "
                f"(mode 1: {test.freq[0]:.4g} Hz against {f_model[0]:.4g} Hz), which no local correction explains "
                f"(check the units, the material, the structure); {checks}")
    if unmatched.sum() > test.n_modes / 2:
        k = int(np.flatnonzero(unmatched)[0])
        return (f"the test does not match this model: {int(unmatched.sum())} of its {test.n_modes} modes pair with no "
                f"model mode at MAC >= {LOW_MAC:g} within a factor {FREQUENCY_RATIO:g} in frequency (mode {k + 1}, "
                f"{test.freq[k]:.4g} Hz: FE mode {pairing.fe[k] + 1} at {f_model[k]:.4g} Hz, MAC {pairing.mac[k]:.2f}); "
                f"check the sensors' nodes and directions, and that the test is of this structure; {checks}")
    return None


def has_std(test: TestData) -> bool:
    """Whether the test states a std (of its frequencies, its shapes or both): the one place
    that says so for every rule, draw and weighting."""
    return test.freq_std is not None or test.shape_std is not None


def own_modes(pm, test: TestData, p) -> tuple[np.ndarray, np.ndarray]:
    """The model's own modes at p paired to the test: (frequencies, shapes at the sensors)."""
    modes, idx, pr = paired_model_modes(pm, test, p, test.n_modes + 4)
    return modes.freq[pr.fe], modes.phi[np.ix_(idx, pr.fe)]
