"""Output-only modal identification from vibration records: covariance-driven SSI.

The identification itself is pyOMA2's (PyPI ``pyoma-2``, the optional extra
``cre-nlp[oma]``): the state matrices for increasing model order
(``pyoma2.functions.ssi.SSI_fast``, Dohler & Mevel 2013), their poles, damping
and complex shapes (``SSI_poles``) and the stability labels between consecutive
orders (``pyoma2.functions.gen.SC_apply``).  Around it, this module

* builds the block Hankel matrix of output correlations at lags 1 .. 2 br - 1
  (the "cov" Hankel of pyOMA2, ``H[i, j] = R(i + j + 1)``) from FFT
  correlations, in O(n_samples log n_samples) instead of a product of two
  (br n_channels) x n_samples matrices;
* picks the physical modes deterministically: stable poles clustered by
  frequency and shape, clusters kept when present over a good share of the
  orders, with damping and MPC (modal phase collinearity) limits; each mode is
  its cluster's most nearly real pole among those of the middle half of its
  frequencies (``_estimate``);
* makes each shape real (the closest real vector), scales it to a largest
  component of +1;
* states each uncertainty from the data, independent of their units: the
  scatter of the same modes identified on ``segments`` consecutive parts of the
  record (the full-record estimate has that scatter / sqrt(segments), as its
  Hankel is the segments' mean), added in quadrature to the scatter over the
  model orders of the poles it was chosen among (a model-order bias the
  segments cannot see).  The segments' modes go into the test file
  (``"segments"``): the noise test of ``diagnose`` draws the noise from their
  scatter, with its correlations between components and modes
  (``cre_nlp.data.draws.SegmentNoise``).

Frequencies in Hz, damping ratios (fraction of critical), shapes unit-free.
"""
from __future__ import annotations

import contextlib
import io as _io
import logging
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
import scipy.fft as sfft
import scipy.signal as ssig

from cre_nlp.data.testdata import MIN_SEGMENTS, segments_to_list
from cre_nlp.errors import InputError, require

if TYPE_CHECKING:
    from cre_nlp.identify.records import Records

#: defaults of the pole picking; see ``identify``
PICKING = {"err_fn": 0.01, "err_xi": 0.05, "err_phi": 0.02,  # stability between orders (pyOMA2 SC_apply)
           "xi_max": 0.10,          # poles with more damping are not physical here
           "mpc_min": 0.90,         # a cluster's median MPC at least this
           "cluster_tol": 0.01,     # relative frequency gap that separates clusters
           "cluster_mac": 0.95,     # MAC of a member to its cluster's median shape
           "min_share": 0.30}       # a cluster present over at least this share of the orders

#: the default number of record segments for the uncertainties
SEGMENTS = 16


def _pyoma(src="records"):
    what = f"{src}: identification from records"
    return require("pyoma2.functions.ssi", "oma", what), require("pyoma2.functions.gen", "oma", what)


@contextlib.contextmanager
def _quiet():
    """Silence pyOMA2's progress bars (tqdm, on stderr) and its INFO log lines."""
    log = logging.getLogger("pyoma2")
    level = log.level
    log.setLevel(logging.WARNING)
    try:
        with contextlib.redirect_stderr(_io.StringIO()):
            yield
    finally:
        log.setLevel(level)


def hankel(y: np.ndarray, br: int) -> np.ndarray:
    """The (br l) x (br l) block Hankel matrix of output correlations of ``y``
    (n_samples, l): block (i, j) = R(i + j + 1), R(k) = E[y(t + k) y(t)^T],
    estimated with the n - k products available at lag k (FFT)."""
    n, l = y.shape
    y = y - y.mean(axis=0)
    nfft = sfft.next_fast_len(2 * n)
    Y = sfft.rfft(y, nfft, axis=0)
    lags = 2 * br
    R = np.empty((lags, l, l))
    for a in range(l):
        R[:, a, :] = sfft.irfft(Y[:, a:a + 1] * np.conj(Y), nfft, axis=0)[:lags]
    R /= (n - np.arange(lags))[:, None, None]
    H = np.empty((br * l, br * l))
    for i in range(br):
        for j in range(br):
            H[i * l:(i + 1) * l, j * l:(j + 1) * l] = R[i + j + 1]
    return H


def real_shape(phi: np.ndarray) -> np.ndarray:
    """The closest real vector to a complex shape (rotated by the phase that
    maximises the norm of its real part), scaled to a largest component of +1."""
    phi = np.asarray(phi, complex)
    theta = -0.5 * np.angle(np.sum(phi ** 2))
    r = np.real(phi * np.exp(1j * theta))
    k = int(np.argmax(np.abs(r)))
    return r / r[k]


def mpc(phi: np.ndarray) -> float:
    """Modal phase collinearity of a complex shape (1 = a real mode)."""
    re, im = np.real(phi), np.imag(phi)
    sxx, syy, sxy = re @ re, im @ im, re @ im
    if sxx + syy == 0:
        return 0.0
    return float(((sxx - syy) ** 2 + 4 * sxy ** 2) / (sxx + syy) ** 2)


def mac(a: np.ndarray, b: np.ndarray) -> float:
    """Modal assurance criterion of two (real or complex) shapes."""
    a, b = np.asarray(a), np.asarray(b)
    return float(abs(np.vdot(a, b)) ** 2 / (np.vdot(a, a).real * np.vdot(b, b).real))


def _poles(y, fs, br, ordmax, step, xi_max):
    """pyOMA2's poles for orders 0, step, .., ordmax: (Fn, Xi, Phi) arrays
    (pole, order index[, channel]); NaN where no pole."""
    ssi, _ = _pyoma()
    H = hankel(y, br)
    with _quiet():
        Obs, A, C, _G = ssi.SSI_fast(H, br, ordmax, step=step)
        out = ssi.SSI_poles(Obs, A, C, ordmax, 1.0 / fs, step=step, HC=True, xi_max=xi_max)
    return out[0], out[1], out[2]


@dataclass(frozen=True)
class Identification:
    """Identified modes.  ``freq`` (n_modes,) Hz, ``damping`` (n_modes,),
    ``shapes`` (n_channels, n_modes) real, largest component +1, ``mpc``,
    ``freq_std`` Hz, ``damping_std``, ``shape_std`` (as ``shapes``);
    ``stabilization``: the diagram (orders, pole frequencies, damping, stable
    flags) and the picked poles; ``settings`` and ``std_method`` say how."""

    freq: np.ndarray
    damping: np.ndarray
    shapes: np.ndarray
    mpc: np.ndarray
    freq_std: np.ndarray
    damping_std: np.ndarray
    shape_std: np.ndarray
    channels: tuple
    stabilization: dict = field(repr=False)
    settings: dict = field(default_factory=dict)
    std_method: dict = field(default_factory=dict)
    method: str = "SSI-cov (pyOMA2)"
    seconds: float = 0.0
    source: str = "records"
    segments: tuple | None = None  # (freq (S, m), shapes (S, l, m)) on each record part, NaN: missed

    @property
    def n_modes(self) -> int:
        """How many modes were identified."""
        return len(self.freq)

    def summary(self) -> str:
        """A table of the modes with their stds, and how the stds were obtained."""
        lines = [(f"{self.method}: {self.n_modes} modes from {self.source} "
                  f"({len(self.channels)} channels, {self.seconds:.1f} s)"),
                 "  mode   freq [Hz]    std [Hz]  damping [%]   MPC   shape std (median, max)"]
        for i in range(self.n_modes):
            s = self.shape_std[:, i]
            lines.append(f"  {i + 1:4d} {self.freq[i]:11.5g} {self.freq_std[i]:11.3g} {100 * self.damping[i]:11.3f}"
                         f"  {self.mpc[i]:6.4f}   {np.median(s):.3g}, {np.max(s):.3g}")
        lines.append(f"  std: {self.std_method['summary']}")
        return "\n".join(lines)

    def test_dict(self, sensors: Sequence[tuple], rows: Sequence[int] | None = None) -> dict:
        """The JSON structure of a test file (``cre_nlp.io.testfiles.load_test``) for the
        ``sensors`` [(node, dof), ...] the channels ``rows`` (default all) measure."""
        rows = range(len(self.channels)) if rows is None else list(rows)
        modes = []
        for i in range(self.n_modes):
            modes.append({"frequency": float(self.freq[i]), "frequency_std": float(self.freq_std[i]),
                          "damping": float(self.damping[i]), "damping_std": float(self.damping_std[i]),
                          "mpc": float(self.mpc[i]),
                          "shape": [float(self.shapes[r, i]) for r in rows],
                          "shape_std": [float(self.shape_std[r, i]) for r in rows]})
        ident = {"method": self.method, "source": self.source, "channels": [self.channels[r] for r in rows],
                 "settings": self.settings, "std": self.std_method, "seconds": round(self.seconds, 2)}
        out = {"sensors": [{"node": int(n), "dof": str(d)} for n, d in sensors], "modes": modes,
               "identification": ident}
        if self.segments is not None and len(self.segments[0]) >= MIN_SEGMENTS:
            out["segments"] = segments_to_list(self.segments[0], self.segments[1][:, rows, :])
        return out

    def to_dict(self) -> dict:
        """The identification as plain JSON values (shapes one list per mode)."""
        return {"method": self.method, "source": self.source, "channels": list(self.channels),
                "frequency": self.freq.tolist(), "frequency_std": self.freq_std.tolist(),
                "damping": self.damping.tolist(), "damping_std": self.damping_std.tolist(),
                "mpc": self.mpc.tolist(), "shapes": self.shapes.T.tolist(), "shape_std": self.shape_std.T.tolist(),
                "settings": self.settings, "std": self.std_method, "seconds": self.seconds}


def _first_peak(y, fs, band):
    """The lowest clear peak (Hz) of the summed auto-spectra within ``band``
    (Welch, about 1/16 Hz resolution; the lowest five bins skipped)."""
    nper = int(min(max(len(y) // 8, 64), 2 ** math.ceil(math.log2(16 * fs))))
    f, P = ssig.welch(y, fs=fs, nperseg=nper, axis=0)
    s = P.sum(axis=1)
    keep = (f >= max(band[0], 5 * f[1])) & (f <= band[1])
    f, s = f[keep], s[keep]
    if len(s) < 3:
        return None
    peaks, _ = ssig.find_peaks(np.log(s + 1e-300), prominence=1.0)
    return float(f[peaks[0]]) if len(peaks) else None


def default_block_rows(y: np.ndarray, fs: float, band: tuple[float, float]) -> int:
    """Block rows: the Hankel's lags span about half a period of the lowest mode
    (the lowest clear spectral peak in the band), at least 10 and at most 100."""
    f_lo = _first_peak(y, fs, band)
    br = 20 if f_lo is None else math.ceil(0.5 * fs / f_lo)
    return int(min(max(br, 10), 100))


def _clusters(Fn, Xi, Phi, Lab, band, pick):
    """Stable poles in the band grouped into clusters: a list of lists of
    (order index, pole index)."""
    cand = []
    for o in range(Fn.shape[1]):
        for k in np.nonzero(Lab[:, o] == 1)[0]:
            f, xi = Fn[k, o], Xi[k, o]
            if np.isfinite(f) and band[0] <= f <= band[1] and 0 < xi < pick["xi_max"]:
                cand.append((f, o, k))
    cand.sort()
    groups, cur = [], []
    for f, o, k in cand:
        if cur and f - cur[-1][0] > pick["cluster_tol"] * f:
            groups.append(cur)
            cur = []
        cur.append((f, o, k))
    if cur:
        groups.append(cur)
    out = []
    for g in groups:
        fmed = np.median([f for f, _, _ in g])
        # one pole per order: the one nearest the cluster's median frequency
        best = {}
        for f, o, k in g:
            if o not in best or abs(f - fmed) < abs(Fn[best[o], o] - fmed):
                best[o] = k
        members = sorted(best.items())
        mid = members[len(members) // 2]
        ref = Phi[mid[1], mid[0]]
        members = [(o, k) for o, k in members if mac(Phi[k, o], ref) >= pick["cluster_mac"]]
        if members:
            out.append(members)
    return out


def _estimate(Fn, Xi, Phi, members):
    """A cluster's estimate: (freq, damping, complex shape, the order at which it was found, and
    the scatter of freq, of damping and of the real shape over the model orders), from its
    most nearly real pole (highest MPC) among those whose frequency lies in the interquartile
    range of the cluster's, over all its orders; the scatter is over those poles.

    Near the Nyquist frequency, noise poles beside a mode pull its pole at some orders (the
    cantilever's mode 5 at 0.7 x Nyquist, one seed: -0.6 % at orders 26-32, -0.2 to 0 % at
    the others), and such poles are also the least real.  Measured on the records study's
    ambient records (cantilever and portal, exact and changed, 10 seeds each, 220 modes):
    the median-frequency pole of the upper half of the orders gave errors up to 0.61 % in
    frequency and 3.1e-4 in 1 - MAC; the median of all orders 0.22 % and 2.2e-3 (its pole
    was a pulled one); this rule 0.22 % and 2.8e-4 (the portal's median 1 - MAC 5.8e-6,
    against 6.8e-6 and 8.4e-6)."""
    f = np.array([Fn[k, o] for o, k in members])
    xi = np.array([Xi[k, o] for o, k in members])
    q1, q3 = np.percentile(f, [25, 75])
    middle = [j for j in range(len(members)) if q1 <= f[j] <= q3] or list(range(len(members)))
    j = max(middle, key=lambda jj: mpc(Phi[members[jj][1], members[jj][0]]))
    o, k = members[j]
    phi = Phi[k, o]
    ref = real_shape(phi)
    # the model-order scatter: over the poles it was chosen among
    shapes = np.array([scaled_onto(real_shape(Phi[members[jj][1], members[jj][0]]), ref) for jj in middle])
    spread = (lambda a: a.std(axis=0, ddof=1) if len(a) > 1 else np.zeros(a.shape[1:]))
    return f[j], xi[j], phi, o, float(spread(f[middle])), float(spread(xi[middle])), spread(shapes)


def scaled_onto(shape: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """``shape`` scaled (least squares, sign included) onto ``ref``."""
    return shape * (shape @ ref) / (shape @ shape)


def identify(records: Records, *, n_modes: int | None = None, band: tuple[float, float] | None = None,
             br: int | None = None, ordmax: int | None = None, segments: int = SEGMENTS, picking: dict | None = None,
             progress: Callable[[str], None] | None = None) -> Identification:
    """Identify the modes of time ``records`` (``cre_nlp.identify.records.Records``;
    every channel used, signs already applied) by covariance-driven SSI.

    ``band`` (f1, f2) Hz: the modes sought (default 0 .. 0.45 fs); ``n_modes``:
    how many (the best-defined clusters; default all found); ``br``: block rows
    (default ``default_block_rows``); ``ordmax``: the highest model order
    (default max(40, 4 n_modes + 20), at most br l); ``segments``: record parts
    for the uncertainties; ``picking``: overrides of ``PICKING``.  Returns an
    ``Identification``; ``progress``: optional callable taking a line of text.
    """
    t0 = time.perf_counter()
    say = progress or (lambda s: None)
    src = records.source
    _, gen = _pyoma(src)
    if records.kind != "time":
        raise InputError(f"{src}: holds FRFs, not time records; identification from FRFs is cre_nlp.identify.frf")
    pick = dict(PICKING, **(picking or {}))
    fs = float(records.fs)
    y = np.asarray(records.data, float)
    n, l = y.shape
    band = _checked_band(band, fs, src)
    if n_modes is not None and (not isinstance(n_modes, (int, np.integer)) or n_modes < 1):
        raise InputError(f"{src}: the number of modes must be a positive integer, got {n_modes!r}")
    br, ordmax = _hankel_size(y, fs, band, br, ordmax, n_modes)
    step = 2
    seg_len = n // segments if segments else 0
    if segments and seg_len < 20 * br:
        raise InputError(f"{src}: {n} samples are too few for {segments} segments with {br} block rows "
                         f"(each segment needs >= {20 * br}); give a longer record or fewer segments")
    say(f"identify: SSI-cov on {l} channels, {n} samples at {fs:g} Hz ({n / fs:.0f} s), "
        f"{br} block rows, orders 2..{ordmax}")
    Fn, Xi, Phi = _poles(y, fs, br, ordmax, step, pick["xi_max"])
    orders = np.arange(0, ordmax + 1, step)
    with _quiet():
        Lab = gen.SC_apply(Fn, Xi, Phi, 0, ordmax, step, pick["err_fn"], pick["err_xi"], pick["err_phi"])
    good = _physical_clusters(Fn, Xi, Phi, Lab, band, pick, len(orders) - 1, n_modes, src,
                              f"orders 2..{ordmax}, {br} block rows")
    est = [_estimate(Fn, Xi, Phi, members) for members in good]
    m = len(est)
    freq = np.array([e[0] for e in est])
    damp = np.array([e[1] for e in est])
    cplx = np.array([e[2] for e in est]).T
    shapes = np.array([real_shape(cplx[:, i]) for i in range(m)]).T
    say(f"identify: {m} modes at " + ", ".join(f"{f:.4g}" for f in freq) + " Hz; "
        f"{segments} segments for the uncertainties")
    found, seg_f, seg_s = _segment_modes(y, fs, br, step, pick["xi_max"], est, cplx, shapes, segments, say)
    fstd, xstd, sstd, used = _segment_stds(est, found, freq, damp, segments, l)
    seconds = time.perf_counter() - t0
    stab = {"orders": orders.tolist(), "freq": Fn, "damping": Xi, "stable": Lab,
            "picked": [(int(orders[e[3]]), float(e[0])) for e in est], "band": band}
    settings = {"block_rows": int(br), "orders": [2, int(ordmax)], "order_step": step, "band_hz": list(band),
                "fs_hz": fs, "n_samples": int(n), "segments": int(segments), "n_modes": n_modes,
                "picking": pick}
    return Identification(freq=freq, damping=damp, shapes=shapes, mpc=np.array([mpc(cplx[:, i]) for i in range(m)]),
                          freq_std=fstd, damping_std=xstd, shape_std=sstd, channels=tuple(records.channels),
                          stabilization=stab, settings=settings, std_method=_segment_std_method(segments, used),
                          seconds=seconds, source=src, segments=(seg_f, seg_s) if segments else None)


def _checked_band(band, fs, src):
    """(f1, f2) Hz: the band sought, checked against the Nyquist frequency; None: 0 .. 0.9 x Nyquist."""
    nyq = 0.5 * fs
    if band is None:
        band = (0.0, 0.9 * nyq)
    band = (float(band[0]), float(band[1]))
    if not (0 <= band[0] < band[1]):
        raise InputError(f"{src}: the band must be two frequencies F1 < F2 in Hz, got {band[0]:g} {band[1]:g}")
    if band[1] > nyq:
        raise InputError(f"{src}: the band's upper end {band[1]:g} Hz is above the Nyquist frequency "
                         f"{nyq:g} Hz of the records (sampled at {fs:g} Hz)")
    return band


def _hankel_size(y, fs, band, br, ordmax, n_modes):
    """(block rows, highest model order): as given, or their defaults; the order even, at most br l."""
    if br is None:
        br = default_block_rows(y, fs, band)
    if ordmax is None:
        ordmax = max(40, 4 * (n_modes or 5) + 20)
    ordmax = int(min(ordmax, br * y.shape[1]))
    ordmax -= ordmax % 2
    return br, ordmax


def _physical_clusters(Fn, Xi, Phi, Lab, band, pick, n_orders, n_modes, src, how):
    """The members of the clusters taken for modes, in frequency order: present over at least
    ``min_share`` of the ``n_orders`` orders with a median MPC of at least ``mpc_min``; with ``n_modes``,
    that many of them, the most often present (then the most nearly real).  ``how``: the
    orders and block rows, for the error when none is."""
    good = []
    for members in _clusters(Fn, Xi, Phi, Lab, band, pick):
        share = len(members) / n_orders
        mp = np.median([mpc(Phi[k, o]) for o, k in members])
        if share >= pick["min_share"] and mp >= pick["mpc_min"]:
            good.append((share, mp, members))
    if not good:
        raise InputError(f"{src}: no stable mode between {band[0]:g} and {band[1]:g} Hz ({how})")
    if n_modes is not None:
        if len(good) < n_modes:
            raise InputError(f"{src}: asked for {n_modes} modes, found {len(good)} stable ones between "
                             f"{band[0]:g} and {band[1]:g} Hz")
        good = sorted(good, key=lambda g: (-g[0], -g[1]))[:n_modes]
    good.sort(key=lambda g: np.median([Fn[k, o] for o, k in g[2]]))
    return [g[2] for g in good]


def _segment_modes(y, fs, br, step, xi_max, est, cplx, shapes, segments, say):
    """The modes ``est`` identified again on each of ``segments`` consecutive parts of ``y``, each
    at the order it was found at: ([(frequencies, damping ratios, shapes scaled onto ``shapes``)
    per mode, over the parts that found it], and per part (freq (S, m), shapes (S, l, m)), NaN
    where a part missed a mode).  A part finds a mode at its pole nearest in frequency, within
    5 % and at a MAC of at least 0.9 to the complex shape ``cplx``."""
    m, l = len(est), y.shape[1]
    seg_len = y.shape[0] // segments if segments else 0
    found = [([], [], []) for _ in range(m)]
    top = max(e[3] for e in est) * step
    seg_f, seg_s = np.full((segments or 0, m), np.nan), np.full((segments or 0, l, m), np.nan)
    for s in range(segments or 0):
        Fs, Xs, Ps = _poles(y[s * seg_len:(s + 1) * seg_len], fs, br, top, step, xi_max)
        for i, e in enumerate(est):
            o = e[3]
            ok = np.isfinite(Fs[:, o])
            if not ok.any():
                continue
            cand = np.nonzero(ok)[0]
            k = cand[np.argmin(abs(Fs[cand, o] - e[0]))]
            if abs(Fs[k, o] - e[0]) > 0.05 * e[0] or mac(Ps[k, o], cplx[:, i]) < 0.9:
                continue
            f_i, x_i, s_i = found[i]
            f_i.append(Fs[k, o])
            x_i.append(Xs[k, o])
            s_i.append(scaled_onto(real_shape(Ps[k, o]), shapes[:, i]))
            seg_f[s, i], seg_s[s, :, i] = f_i[-1], s_i[-1]
        say(f"identify: segment {s + 1}/{segments}")
    return found, seg_f, seg_s


def _segment_stds(est, found, freq, damp, segments, l):
    """(freq std, damping std, shape std (l, m), parts that found each mode): each mode's
    scatter over the parts (``_segment_modes``) / sqrt(segments), in quadrature with its
    scatter over the model orders; default stds when fewer than 3 parts found it."""
    m = len(est)
    fstd, xstd, sstd, used = np.zeros(m), np.zeros(m), np.zeros((l, m)), []
    for i, e in enumerate(est):
        f_i, x_i, s_i = found[i]
        k = len(f_i)
        used.append(k)
        if k >= 3:
            fseg = np.std(f_i, ddof=1) / math.sqrt(segments)
            xseg = np.std(x_i, ddof=1) / math.sqrt(segments)
            sseg = np.std(np.array(s_i), axis=0, ddof=1) / math.sqrt(segments)
        else:  # too few segments found the mode: their spread is unknown; say so
            fseg, xseg, sseg = 0.01 * freq[i], 0.5 * damp[i], np.full(l, 0.05)
        fstd[i] = math.hypot(fseg, e[4])
        xstd[i] = math.hypot(xseg, e[5])
        sstd[:, i] = np.hypot(sseg, e[6])
    return fstd, xstd, sstd, used


def _segment_std_method(segments, used):
    """How the stds of ``identify`` were obtained (``Identification.std_method``)."""
    fewer = [i + 1 for i, k in enumerate(used) if k < 3]
    return {
        "frequency": "scatter of the mode identified on each of the record's segments / sqrt(segments), "
                     "added in quadrature to its scatter over the model orders of the poles it was chosen "
                     "among (the middle half of its cluster's frequencies)",
        "shape": "the same, per component, each segment's real shape least-squares scaled onto the "
                 "full record's",
        "damping": "the same as the frequency",
        "segments_found": used,
        "segments": "each segment's modes are in the test file's \"segments\" (null where it missed one): "
                    "diagnose draws the noise from their scatter, correlations kept",
        "summary": f"scatter over {segments} record segments (/sqrt({segments})) and over model orders"
                   + (f"; modes {fewer} found in < 3 segments: default stds (1 % freq, 0.05 shape)"
                      if fewer else ""),
    }
