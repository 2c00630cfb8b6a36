"""Modes identified from frequency response functions (an impact or shaker test).

``identify_frf`` fits the poles of the FRFs by LSCF (least-squares complex
frequency domain) at every model order 1 ... ``max_order``, picks the physical
ones from the stabilization diagram automatically, and fits the residues by
LSFD (least-squares frequency domain, with lower and upper residual terms),
both from sdypy-EMA (``pip install sdypy-ema``, an optional dependency: this
module imports without it).  ``identify_from_frf`` adds the modes' stds (a
parametric bootstrap of the fit's residual and refits on other bands) and
returns an ``Identification``, as ``cre_nlp.identify.ssi.identify`` does for
time records.  Exact FRFs of a model, with noise, for tests and studies are
``cre_nlp.data.simulate.simulate_frf``.

FRFs are ``Records`` of kind ``"frf"``: ``data`` complex (n_freq, n_channels),
response over force, as receptance (m/N), mobility (m/s/N) or accelerance
(m/s^2/N); ``freq`` (n_freq,) Hz, evenly spaced.  One reference (or one
response) DOF is common to every channel, so that the residues of a mode are
its shape at the channels times one constant.

Pole picking (deterministic, no user input): a pole is *stable* when a pole
of the previous order lies within ``FREQ_TOL`` in frequency and ``DAMP_TOL``
in damping (both relative).  Stable poles with damping in (0, ``MAX_DAMPING``)
are clustered by frequency (a new cluster where two neighbours differ by more
than ``CLUSTER_GAP``); a cluster is a mode when it has poles at no fewer than
``MIN_SHARE`` of the orders.  The ``n_modes`` clusters with the most poles are
kept, in frequency order; each is represented by its pole nearest the
cluster's median frequency and damping.
"""
from __future__ import annotations

import contextlib
import io
import math
import time
import warnings
from collections.abc import Callable
from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np

from cre_nlp.errors import InputError, require
from cre_nlp.identify.ssi import Identification, scaled_onto

if TYPE_CHECKING:
    from cre_nlp.identify.records import Records

QUANTITIES = ("receptance", "mobility", "accelerance")
METHOD = "LSCF + LSFD (sdypy-EMA)"
#: highest LSCF model order (sdypy-EMA's ``pol_order_high``: a denominator of degree 2 x order,
#: so up to ``order`` modes in the fitted range)
MAX_ORDER = 30
#: stability between consecutive orders: relative change of frequency and of damping
FREQ_TOL = 0.01
DAMP_TOL = 0.05
#: stable poles of one mode are within a few 1e-4 of each other (cantilever, 2 % noise);
#: neighbours further apart than this (relative) start a new cluster
CLUSTER_GAP = 0.005
#: a mode has stable poles at no fewer than this share of the orders
MIN_SHARE = 0.5
#: damping ratios outside (0, MAX_DAMPING) are not structural modes
MAX_DAMPING = 0.2
#: every line of the frequency axis within this share of the spacing of a uniform grid from
#: 0 Hz (the fit uses the grid: an FRF written with 6 significant digits is off by < 1e-4 Hz)
GRID_TOL = 0.01
#: relative tolerance on band ends at the axis' ends
EDGE_TOL = 1e-6


# --------------------------------------------------------------------- identification
def identify_frf(records: Records, *, n_modes: int | None = None, band: tuple[float, float] | None = None,
                 max_order: int = MAX_ORDER, quantity: str | None = None,
                 progress: Callable[[str], None] | None = None) -> dict:
    """Modes identified from FRFs: LSCF poles, automatic picking, LSFD residues.

    ``records``: ``Records`` of kind ``"frf"``.  ``n_modes``: how many modes
    (the most stable ones), default every mode found.  ``band``: (f1, f2) Hz,
    the fitted range, default the whole frequency axis.  ``max_order``: the
    highest LSCF model order.  ``quantity``: ``"receptance"``,
    ``"mobility"`` or ``"accelerance"`` (the residual terms of the fit
    depend on it), default the records' ``quantity`` if they have one, else
    accelerance.  ``progress``: a callable given short lines.

    Returns a dict: ``frequency`` (n,) Hz; ``damping`` (n,) ratios;
    ``shapes`` (n_channels, n), real, per channel in the channel's own
    direction (the locations' signs not applied), largest |component| 1 and
    positive; ``mpc`` (n,) modal phase collinearity of the complex shapes
    (1: a real mode); ``stabilization`` (``orders`` and, per order, the
    poles' ``frequency`` Hz, ``damping`` and ``stable`` flag, for a
    stabilization diagram; ``picked``: (order, frequency) of the poles
    used; ``members``: stable poles per picked mode); ``settings``;
    ``method``; ``fitted`` (n_lines, n_channels): the FRFs the LSFD model
    gives on the records' first lines, up to f2; ``fit_lines``: the indices
    of the records' lines in the fitted range.
    """
    src = getattr(records, "source", "records")
    say = progress if progress is not None else (lambda s: None)
    if getattr(records, "kind", None) != "frf" or getattr(records, "freq", None) is None:
        raise InputError(f"{src}: identification from FRFs needs FRF records (kind 'frf'), "
                         f"got kind {getattr(records, 'kind', None)!r}")
    EMA = require("sdypy.EMA", "frf", f"{src}: identification from FRFs")

    quantity, max_order = _checked_options(records, quantity, n_modes, max_order, src)
    freq, data = _checked_frf(records, src)
    _check_common_dof(records, src)
    f1, f2 = _band(band, freq, src)
    full_f, full, n0, n_top, lower, n_lines = _axis_from_zero(freq, data, f1, f2, max_order, src)

    say(f"{src}: LSCF poles of {data.shape[1]} FRFs, orders 1-{max_order}, {f1:.6g}-{f2:.6g} Hz")
    with _quiet():
        ema = EMA.Model(frf=full.T, freq=full_f, lower=lower, upper=float(full_f[-1]), pol_order_high=max_order,
                        frf_form=quantity)
        ema.get_poles(method="lscf", show_progress=False)
    stab = _stabilization(ema.pole_freq, ema.pole_xi, f1, f2)
    picked, members = _pick(stab, n_modes, max_order, f1, f2, src)
    say(f"{src}: {len(picked)} stable modes at " + ", ".join(f"{stab['frequency'][k][i]:.4g}" for k, i in picked)
        + " Hz; LSFD residues")

    ema.pole_ind = np.array([[k, stab["index"][k][i]] for k, i in picked], dtype=int)
    with _quiet():
        H, A = ema.get_constants(method="lsfd", f_lower=lower, f_upper=float(ema.freq[-1]), upper_r=True,
                                 lower_r=True)
    A = np.asarray(A, complex).reshape(data.shape[1], len(picked))
    shapes, mpc = real_shapes(A)
    frequency = np.array([stab["frequency"][k][i] for k, i in picked])
    damping = np.array([stab["damping"][k][i] for k, i in picked])
    settings = {"band": (f1, f2), "n_modes": n_modes, "max_order": max_order, "quantity": quantity,
                "freq_tol": FREQ_TOL, "damp_tol": DAMP_TOL, "cluster_gap": CLUSTER_GAP, "min_share": MIN_SHARE,
                "max_damping": MAX_DAMPING, "lines": n_lines, "channels": int(data.shape[1])}
    fitted = np.asarray(H, complex).reshape(data.shape[1], -1).T[n0:n0 + n_top]
    m = len(fitted)  # sdypy's reconstruction may stop one line short of the axis it was given
    fit_lines = np.nonzero((freq[:m] >= lower) & (freq[:m] <= f2))[0]
    return {"frequency": frequency, "damping": damping, "shapes": shapes, "mpc": mpc,
            "stabilization": _picked_diagram(stab, picked, members, max_order), "settings": settings,
            "method": METHOD, "fitted": fitted, "fit_lines": fit_lines}


def _checked_options(records, quantity, n_modes, max_order, src):
    """(quantity, max_order) of ``identify_frf``, checked; ``quantity`` None: the records'
    own, else accelerance."""
    quantity = quantity if quantity is not None else (getattr(records, "quantity", None) or "accelerance")
    if quantity not in QUANTITIES:
        raise InputError(f"{src}: quantity must be one of {', '.join(QUANTITIES)}, got {quantity!r}")
    if n_modes is not None and (isinstance(n_modes, (bool, np.bool_)) or not isinstance(n_modes, (int, np.integer))
                                or n_modes < 1):
        raise InputError(f"{src}: the number of modes must be a positive integer, got {n_modes!r}")
    if isinstance(max_order, (bool, np.bool_)) or not isinstance(max_order, (int, np.integer)) or max_order < 2:
        raise InputError(f"{src}: max_order must be an integer >= 2, got {max_order!r}")
    return quantity, int(max_order)


def _axis_from_zero(freq, data, f1, f2, max_order, src):
    """The FRFs on the axis from 0 Hz (LSCF's z-domain model), cut at f2: (that axis, the FRFs
    on it (zero below the records' first line), the records' first line on it, the records'
    lines up to f2, the fit's lower end (Hz, above 0), the lines in the fitted range)."""
    df = (freq[-1] - freq[0]) / (len(freq) - 1)
    n0 = round(float(freq[0]) / df)
    n_top = int(np.searchsorted(freq, f2 * (1 + EDGE_TOL), side="right"))
    full_f = df * np.arange(n0 + n_top)
    full = np.zeros((n0 + n_top, data.shape[1]), complex)
    full[n0:] = data[:n_top]
    lower = max(f1, df)  # the lower residual term is infinite at 0 Hz
    n_lines = int(np.count_nonzero((full_f >= lower) & (full_f <= f2)))
    if n0 + n_top - 1 < 4 * max_order + 2:
        raise InputError(f"{src}: {n0 + n_top} frequency lines up to {f2:.6g} Hz are too few for max_order "
                         f"{max_order} (at least {4 * max_order + 3}): lower max_order or widen the band")
    if n_lines < 8:
        raise InputError(f"{src}: only {n_lines} frequency lines between {f1:.6g} and {f2:.6g} Hz")
    return full_f, full, n0, n_top, lower, n_lines


def _picked_diagram(stab, picked, members, max_order):
    """The stabilization diagram of ``identify_frf``'s result, with the poles picked."""
    return {
        "orders": np.arange(1, max_order + 1),
        "frequency": stab["frequency"],
        "damping": stab["damping"],
        "stable": stab["stable"],
        "picked": [(k + 1, float(stab["frequency"][k][i])) for k, i in picked],
        "members": np.array(members, dtype=int),
    }


def real_shapes(psi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Real mode shapes and MPC of complex shapes ``psi`` (n_channels, n).

    Each column is rotated by the phase that maximises the norm of its real
    part and the real part is kept (the closest real vector); it is scaled
    to the largest |component| = 1, that component positive.  MPC =
    ((Sxx - Syy)^2 + 4 Sxy^2) / (Sxx + Syy)^2 with Sxx = Re.Re, Syy = Im.Im,
    Sxy = Re.Im: 1 for a real (monophase) shape, 0 for a circular one.
    """
    psi = np.asarray(psi, complex)
    x, y = psi.real, psi.imag
    sxx = np.einsum("ij,ij->j", x, x)
    syy = np.einsum("ij,ij->j", y, y)
    sxy = np.einsum("ij,ij->j", x, y)
    # |Re(e^{i t} psi)|^2 = (Sxx + Syy)/2 + (Sxx - Syy)/2 cos 2t - Sxy sin 2t
    t = 0.5 * np.arctan2(-2 * sxy, sxx - syy)
    real = (psi * np.exp(1j * t)[None, :]).real
    big = np.argmax(np.abs(real), axis=0)
    real = real / real[big, np.arange(real.shape[1])][None, :]
    total = sxx + syy
    mpc = ((sxx - syy) ** 2 + 4 * sxy**2) / np.where(total > 0, total, 1.0) ** 2
    return real, mpc


@contextlib.contextmanager
def _quiet():
    """sdypy-EMA's prints, progress bars and warnings, silenced."""
    with warnings.catch_warnings(), contextlib.redirect_stdout(io.StringIO()), \
            contextlib.redirect_stderr(io.StringIO()), np.errstate(all="ignore"):
        warnings.simplefilter("ignore")
        yield


def _checked_frf(records, src):
    """(freq, data) of FRF records, checked: evenly spaced from a multiple of the spacing."""
    freq = np.asarray(records.freq, float).reshape(-1)
    data = np.asarray(records.data)
    if data.ndim == 1:
        data = data[:, None]
    if data.ndim != 2 or data.shape[0] != freq.size:
        raise InputError(f"{src}: FRF data have shape {data.shape}, expected (n_freq, n_channels) with "
                         f"n_freq = {freq.size}")
    if not np.iscomplexobj(data):
        raise InputError(f"{src}: FRF data must be complex (real and imaginary parts), got {data.dtype}")
    data = data.astype(complex)
    if freq.size < 16:
        raise InputError(f"{src}: {freq.size} frequency lines are too few for an FRF fit")
    if not np.all(np.isfinite(freq)) or freq[0] < 0 or np.any(np.diff(freq) <= 0):
        raise InputError(f"{src}: the frequency axis must be increasing and >= 0 Hz")
    if not np.all(np.isfinite(data)):
        ch = int(np.argwhere(~np.isfinite(data))[0, 1])
        raise InputError(f"{src}: channel {ch + 1}: the FRF contains NaN or inf")
    df = (freq[-1] - freq[0]) / (freq.size - 1)
    off = np.abs(freq - (freq[0] + df * np.arange(freq.size)))
    if off.max() > GRID_TOL * df:
        raise InputError(f"{src}: the frequency axis is not evenly spaced (a line {off.max() / df:.3g} spacings "
                         f"off the grid of {df:.6g} Hz); LSCF needs a uniform axis")
    k0 = freq[0] / df
    if abs(k0 - round(k0)) > GRID_TOL:
        raise InputError(f"{src}: the frequency axis starts at {freq[0]:.6g} Hz, not a multiple of its "
                         f"spacing {df:.6g} Hz")
    return freq, data


def _check_common_dof(records, src):
    """The channels share their reference or their response DOF (else the residues are no shape).
    A channel without a location (None) is not counted."""
    refs = {tuple(r)[:2] for r in (records.references or ()) if r is not None}
    locs = {tuple(s)[:2] for s in (records.locations or ()) if s is not None}
    if len(refs) > 1 and len(locs) > 1:
        raise InputError(f"{src}: the FRFs have {len(refs)} references and {len(locs)} responses; one "
                         f"reference (or one response) common to every channel is needed")


def _band(band, freq, src):
    """(f1, f2) Hz: the band, checked against the axis, or the whole axis."""
    lo, hi = float(freq[0]), float(freq[-1])
    if band is None:
        return lo, hi
    try:
        f1, f2 = (float(b) for b in band)
    except (TypeError, ValueError):
        raise InputError(f"{src}: band must be two frequencies (f1, f2) in Hz, got {band!r}") from None
    if not (math.isfinite(f1) and math.isfinite(f2)) or f1 >= f2:
        raise InputError(f"{src}: band must be two finite frequencies f1 < f2 in Hz, got {band!r}")
    tol = EDGE_TOL * max(hi, 1.0)
    if f1 < lo - tol or f2 > hi + tol:
        raise InputError(f"{src}: band {f1:.6g} to {f2:.6g} Hz is outside the frequency axis "
                         f"({lo:.6g} to {hi:.6g} Hz)")
    return max(f1, lo), min(f2, hi)


def _stabilization(pole_freq, pole_xi, f1, f2):
    """Per order: the poles in [f1, f2] (frequency Hz, damping, stable flag, index in sdypy's list)."""
    out = {"frequency": [], "damping": [], "stable": [], "index": []}
    prev_f = prev_x = np.zeros(0)
    for fk, xk in zip(pole_freq, pole_xi):
        fk, xk = np.asarray(fk, float), np.asarray(xk, float)
        ok = np.isfinite(fk) & np.isfinite(xk) & (fk > 0)
        inside = np.flatnonzero(ok & (fk >= f1) & (fk <= f2))
        inside = inside[np.argsort(fk[inside], kind="stable")]
        f, x = fk[inside], xk[inside]
        if prev_f.size:
            close_f = np.abs(f[:, None] - prev_f[None, :]) < FREQ_TOL * f[:, None]
            close_x = np.abs(x[:, None] - prev_x[None, :]) < DAMP_TOL * np.abs(x[:, None])
            stable = np.any(close_f & close_x, axis=1)
        else:
            stable = np.zeros(f.size, bool)
        out["frequency"].append(f)
        out["damping"].append(x)
        out["stable"].append(stable)
        out["index"].append(inside)
        prev_f, prev_x = fk[ok], xk[ok]  # the whole previous order: no edge effect at f1, f2
    return out


def _pick(stab, n_modes, n_orders, f1, f2, src):
    """The modes' poles [(order index, pole index)] in frequency order, and their cluster sizes."""
    cand = [(stab["frequency"][k][i], stab["damping"][k][i], k, i)
            for k in range(n_orders) for i in np.flatnonzero(stab["stable"][k])
            if 0 < stab["damping"][k][i] < MAX_DAMPING]
    cand.sort()
    clusters = []
    for c in cand:
        if clusters and c[0] - clusters[-1][-1][0] <= CLUSTER_GAP * c[0]:
            clusters[-1].append(c)
        else:
            clusters.append([c])
    need = math.ceil(MIN_SHARE * n_orders)
    modes = [cl for cl in clusters if len({c[2] for c in cl}) >= need]
    if not modes:
        raise InputError(f"{src}: no stable pole between {f1:.6g} and {f2:.6g} Hz")
    if n_modes is not None and n_modes > len(modes):
        raise InputError(f"{src}: asked for {n_modes} modes, found {len(modes)} stable ones between "
                         f"{f1:.6g} and {f2:.6g} Hz")
    if n_modes is not None:
        modes = sorted(modes, key=lambda cl: (-len(cl), cl[0][0]))[:n_modes]
        modes.sort(key=lambda cl: cl[0][0])
    picked, members = [], []
    for cl in modes:
        f = np.array([c[0] for c in cl])
        x = np.array([c[1] for c in cl])
        fm, xm = np.median(f), np.median(x)
        best = int(np.argmin(np.abs(f - fm) / (FREQ_TOL * fm) + np.abs(x - xm) / (DAMP_TOL * xm)))
        picked.append((cl[best][2], cl[best][3]))
        members.append(len(cl))
    return picked, members


# --------------------------------------------------------------------- modes with their stds
#: parametric-bootstrap draws for the stds of modes identified from FRFs
FRF_DRAWS = 20


def identify_from_frf(records: Records, *, n_modes: int | None = None, band: tuple[float, float] | None = None,
                      max_order: int | None = None, draws: int = FRF_DRAWS, seed: int = 0,
                      progress: Callable[[str], None] | None = None) -> Identification:
    """Identify the modes of FRF ``records`` (kind "frf"; signs already applied)
    with sdypy-EMA (``identify_frf``: LSCF poles, LSFD residues) and state their stds.

    The stds come from a parametric bootstrap: the FRFs the fitted modal model
    gives, plus complex Gaussian noise of each channel's residual rms, identified
    again ``draws`` times (their scatter and their mean's shift from the estimate,
    in quadrature, ``_bootstrap``), plus in quadrature the largest change of the
    estimate fitted on other bands (``_band_variants``: the fit's form error).
    ``seed`` seeds the draws; ``progress``: optional callable taking a line of
    text.  Returns an ``Identification``."""
    t0 = time.perf_counter()
    say = progress or (lambda s: None)
    src = records.source
    kw = {"band": band, "max_order": MAX_ORDER if max_order is None else int(max_order)}
    d = identify_frf(records, n_modes=n_modes, progress=say, **kw)
    freq, damp, shapes = np.asarray(d["frequency"]), np.asarray(d["damping"]), np.asarray(d["shapes"])
    found, s = _bootstrap(records, d, kw, draws, seed, say)
    # the bootstrap's scatter and its mean shift: LSCF's least squares are biased by the noise
    # in their regression matrix, and the shift of the draws about the estimate measures that bias
    def spread(draws, centre):
        d = np.asarray(draws, float)
        return np.hypot(d.std(axis=0, ddof=1), d.mean(axis=0) - centre)

    fstd, xstd, sstd = spread(found[0], freq), spread(found[1], damp), spread(found[2], shapes)
    # the fit's form: the same modes fitted on narrower and wider bands (their largest change)
    bands = _band_variants(d["settings"]["band"], records.freq)
    refits = [_matched(lambda b=b: identify_frf(records, n_modes=len(freq), band=b, max_order=kw["max_order"]),
                       freq, shapes) for b in bands]
    refits = [g for g in refits if g is not None]
    vf, vx, vs = ([g[i] for g in refits] for i in range(3))
    if vf:
        most = (lambda a, c: np.max(np.abs(np.asarray(a, float) - c), axis=0))
        fstd, xstd, sstd = (np.hypot(fstd, most(vf, freq)), np.hypot(xstd, most(vx, damp)),
                            np.hypot(sstd, most(vs, shapes)))
    f1, f2 = d["settings"]["band"]
    settings = {"max_order": d["settings"]["max_order"], "band_hz": [float(f1), float(f2)],
                "quantity": d["settings"]["quantity"], "frequency_lines": int(d["settings"]["lines"]),
                "n_modes": n_modes, "bootstrap_draws": int(draws), "seed": int(seed),
                "orders": [1, int(d["settings"]["max_order"])], "order_step": 1}
    return Identification(freq=freq, damping=damp, shapes=shapes, mpc=np.asarray(d["mpc"]), freq_std=fstd,
                          damping_std=xstd, shape_std=sstd, channels=tuple(records.channels),
                          stabilization=_diagram_arrays(d["stabilization"], (f1, f2)), settings=settings,
                          std_method=_bootstrap_std_method(len(found[0]), draws, len(vf), bands, s),
                          method=d["method"], seconds=time.perf_counter() - t0, source=src)


def _bootstrap(records, d, kw, draws, seed, say):
    """The modes of the FRF identification ``d`` identified again on ``draws`` copies of its
    fitted FRFs plus complex Gaussian noise of each channel's residual rms: ((frequencies,
    damping ratios, shapes) of the draws that found every mode (``_matched``), the residual
    rms per channel).  ``InputError`` when fewer than 5 draws found them."""
    freq, shapes = np.asarray(d["frequency"]), np.asarray(d["shapes"])
    m, lines, fitted = len(freq), d["fit_lines"], d["fitted"]
    resid = records.data[lines] - fitted[lines]
    s = np.sqrt(np.mean(np.abs(resid) ** 2, axis=0) / 2)  # per channel, real and imaginary parts
    rng = np.random.default_rng(seed)
    fs_, xs_, ss_ = [], [], []
    say(f"{records.source}: {draws} bootstrap draws for the stds")
    for _ in range(draws):
        data = np.array(records.data, complex)
        noise = s * (rng.standard_normal(fitted.shape) + 1j * rng.standard_normal(fitted.shape))
        data[:len(fitted)] = fitted + noise
        got = _matched(lambda data=data: identify_frf(_replace_data(records, data), n_modes=m, **kw), freq, shapes)
        if got is not None:
            fs_.append(got[0])
            xs_.append(got[1])
            ss_.append(got[2])
    if len(fs_) < 5:
        raise InputError(f"{records.source}: only {len(fs_)} of {draws} bootstrap identifications found the {m} "
                         f"modes; the stds cannot be stated (narrow the band or lower --n-modes)")
    return (fs_, xs_, ss_), s


def _diagram_arrays(st, band):
    """``identify_frf``'s stabilization diagram (lists per order) as the arrays of
    ``Identification.stabilization`` (pole, order), NaN (or not stable) where no pole."""
    n_ord = len(st["orders"])
    width = max([len(v) for v in st["frequency"]] + [1])
    F, X, L = (np.full((width, n_ord), np.nan), np.full((width, n_ord), np.nan), np.zeros((width, n_ord), int))
    for o in range(n_ord):
        k = len(st["frequency"][o])
        F[:k, o], X[:k, o] = st["frequency"][o], st["damping"][o]
        L[:k, o] = np.asarray(st["stable"][o], bool)
    return {"orders": list(st["orders"]), "freq": F, "damping": X, "stable": L,
            "picked": [(int(o), float(f)) for o, f in st["picked"]], "band": (float(band[0]), float(band[1]))}


def _bootstrap_std_method(n_found, draws, n_bands, bands, s):
    """How the stds of ``identify_from_frf`` were obtained (``Identification.std_method``)."""
    return {
        "frequency": f"parametric bootstrap: the fitted modal model's FRFs plus complex noise of each channel's "
                     f"residual rms, identified again ({n_found} of {draws} draws); the draws' std and their "
                     f"mean's shift from the estimate (the estimator's bias) added in quadrature",
        "shape": "the same, per component, each draw's real shape least-squares scaled onto the identified one",
        "damping": "the same as the frequency",
        "band": f"added in quadrature to each: the largest change of the estimate fitted on {n_bands} other bands "
                f"({', '.join(f'{a:g}-{b:g} Hz' for a, b in bands)}), the fit's form error, which the "
                f"bootstrap of the noise cannot see",
        "residual_rms": s.tolist(),
        "summary": f"parametric bootstrap over {n_found} draws of the FRF residual, and the largest change "
                   f"over {n_bands} other analysis bands",
    }


def _matched(fit, freq, shapes):
    """(frequencies, damping, shapes scaled onto ``shapes``) of the modes of another FRF
    identification ``fit()`` nearest each of ``freq``; None when it fails or two of ``freq``
    take the same mode."""
    try:
        d = fit()
    except InputError:
        return None
    f = np.asarray(d["frequency"])
    k = [int(np.argmin(abs(f - v))) for v in freq]
    if len(set(k)) < len(freq):
        return None
    phi = np.asarray(d["shapes"])
    return (f[k], np.asarray(d["damping"])[k],
            np.array([scaled_onto(phi[:, j], shapes[:, i]) for i, j in enumerate(k)]).T)


#: the other analysis bands of an FRF identification's form error: the upper end x 0.9, x 0.95
#: and x 1.05 (within the records), the lower end x 1.1 (when above 0 Hz)
FRF_BAND_FACTORS = ((1.0, 0.9), (1.0, 0.95), (1.0, 1.05), (1.1, 1.0))


def _band_variants(band, axis):
    """The bands of ``FRF_BAND_FACTORS`` around ``band`` (Hz) within the frequency ``axis``.

    Measured on the cantilever's FRFs (4 modes in 10-160 Hz, 2 % noise, 4 seeds each exact
    and with I_8 x 2, 224 shape components): the bootstrap's shape std alone gave errors of
    3.1-3.7 std rms (35 % beyond 2.58); with the rms change over these bands added, 1.55
    (4 %); with their largest change, 1.10 (1 of 224).  The largest change does not shrink
    when bands that change little are added (two more gave the same 1.10; their rms fell)."""
    lo, hi = float(axis[0]), float(axis[-1])
    out = []
    for a, b in FRF_BAND_FACTORS:
        f1, f2 = band[0] * a, band[1] * b
        if f1 == band[0] and f2 == band[1]:
            continue
        if lo <= f1 < f2 <= hi and (a == 1.0 or band[0] > 0):
            out.append((f1, f2))
    return out


def _replace_data(records, data):
    return replace(records, data=data)
