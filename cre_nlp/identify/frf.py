"""Modes identified from frequency response functions (an impact or shaker test).

``identify_frf`` fits the poles of the FRFs by LSCF (least-squares complex
frequency domain) at every model order 1 ... ``max_order``, picks the physical
ones from the stabilization diagram automatically, and fits the residues by
LSFD (least-squares frequency domain, with lower and upper residual terms),
both from sdypy-EMA (``pip install sdypy-ema``, an optional dependency: this
module imports without it).  ``simulate_frf`` gives exact FRFs of a model, with
noise, for tests and studies.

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
import warnings

import numpy as np

from cre_nlp.errors import InputError, require
from cre_nlp.model.parametric import DENSE_LIMIT, Modes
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
#: modes above this multiple of the highest frequency are left out of simulated FRFs
MODES_ABOVE = 1.5
#: every line of the frequency axis within this share of the spacing of a uniform grid from
#: 0 Hz (the fit uses the grid: an FRF written with 6 significant digits is off by < 1e-4 Hz)
GRID_TOL = 0.01
#: relative tolerance on band ends at the axis' ends
EDGE_TOL = 1e-6


# --------------------------------------------------------------------- simulation
def simulate_frf(model, sensors, reference, freq, *, damping=0.01, quantity="accelerance", noise=0.0, seed=0,
                 p=None):
    """Exact FRFs of ``model`` by modal superposition, with optional noise.

    ``model``: a frame or a ``ParametricModel`` (``p`` selects the parameter
    values).  ``sensors``: the response DOFs, (node, dof) or (node, dof,
    sign); ``reference``: the excitation DOF, likewise.  ``freq``: (n_freq,)
    Hz.  Classical modal damping ``damping`` (ratio, every mode) on the
    unit-modal-mass modes below 1.5 x ``freq.max()``.  ``quantity``:
    ``"receptance"`` (m/N), ``"mobility"`` (m/s/N) or ``"accelerance"``
    (m/s^2/N).  ``noise``: additive complex Gaussian noise, std ``noise`` x
    the channel's rms |FRF| (real and imaginary parts each std/sqrt(2));
    ``seed`` makes it reproducible.  Returns ``Records`` of kind ``"frf"``.
    """
    src = "simulate_frf"
    pm = model.parametric()
    locs = [_location(s, f"{src}: sensor {k + 1}") for k, s in enumerate(sensors)]
    if not locs:
        raise InputError(f"{src}: no sensors given")
    ref = _location(reference, f"{src}: reference")
    idx = pm.sensor_index([(n, d) for n, d, _ in locs], source=src)
    ref_idx = int(pm.sensor_index([ref[:2]], source=f"{src}: reference")[0])
    freq = np.asarray(freq, float)
    if freq.ndim != 1 or freq.size < 2 or not np.all(np.isfinite(freq)) or freq.min() < 0 \
            or np.any(np.diff(freq) <= 0):
        raise InputError(f"{src}: freq must be increasing finite frequencies >= 0 Hz (at least 2)")
    if quantity not in QUANTITIES:
        raise InputError(f"{src}: quantity must be one of {', '.join(QUANTITIES)}, got {quantity!r}")
    if not (_real(damping) and 0 <= damping < 1):
        raise InputError(f"{src}: damping must be a ratio in [0, 1), got {damping!r}")
    if not (_real(noise) and noise >= 0):
        raise InputError(f"{src}: noise must be a number >= 0, got {noise!r}")

    modes = _modes_below(pm, MODES_ABOVE * freq.max(), p, src)
    wr = 2 * math.pi * modes.freq
    w = 2 * math.pi * freq[:, None]
    phi = modes.phi
    part = phi[idx, :] * phi[ref_idx, :][None, :]  # (n_channels, n_modes)
    receptance = (1.0 / (wr**2 - w**2 + 2j * damping * wr * w)) @ part.T  # (n_freq, n_channels)
    factor = {"receptance": 1.0, "mobility": 1j * w, "accelerance": -(w**2)}[quantity]
    sign = np.array([s for _, _, s in locs], float) * ref[2]
    data = receptance * factor * sign[None, :]
    if noise > 0:
        rng = np.random.default_rng(seed)
        rms = np.sqrt(np.mean(np.abs(data) ** 2, axis=0))
        z = (rng.standard_normal(data.shape) + 1j * rng.standard_normal(data.shape)) / math.sqrt(2)
        data = data + noise * rms[None, :] * z
    channels = tuple(f"{n}{d}" if s > 0 else f"{n}-{d}" for n, d, s in locs)
    return Records(data=data, fs=None, channels=channels, locations=tuple(locs), kind="frf", freq=freq,
                   references=tuple(ref for _ in locs), source="simulated FRFs")


def _location(s, where):
    """(node, dof, sign) from (node, dof) or (node, dof, sign)."""
    s = tuple(s) if isinstance(s, (tuple, list)) else (s,)
    if len(s) == 2:
        s = (*s, 1)
    if len(s) != 3 or s[2] not in (1, -1):
        raise InputError(f"{where}: must be (node, dof) or (node, dof, sign) with sign +1 or -1, got {s!r}")
    return (s[0], s[1], int(s[2]))


def _real(v):
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, (bool, np.bool_)) \
        and math.isfinite(float(v))


def _modes_below(pm, f_top, p, src):
    """The model's modes below ``f_top`` Hz (all of them, computed in growing batches)."""
    n_mass = int(np.count_nonzero(abs(pm.M(p)).sum(axis=0)))
    cap = n_mass if pm.n_dofs <= DENSE_LIMIT else min(n_mass, pm.n_dofs - 2)
    n = min(cap, 12)
    while True:
        modes = pm.modes(n, p=p)
        if modes.freq[-1] >= f_top or n >= cap:
            break
        n = min(cap, 2 * n)
    keep = modes.freq < f_top
    if not keep.any():
        raise InputError(f"{src}: the model has no mode below {f_top:.6g} Hz (1.5 x the highest frequency)")
    return Modes(lam=modes.lam[keep], phi=modes.phi[:, keep])


# --------------------------------------------------------------------- identification
def identify_frf(records, *, n_modes=None, band=None, max_order=MAX_ORDER, quantity=None, progress=None):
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

    quantity = quantity if quantity is not None else (getattr(records, "quantity", None) or "accelerance")
    if quantity not in QUANTITIES:
        raise InputError(f"{src}: quantity must be one of {', '.join(QUANTITIES)}, got {quantity!r}")
    if n_modes is not None and (isinstance(n_modes, (bool, np.bool_)) or not isinstance(n_modes, (int, np.integer))
                                or n_modes < 1):
        raise InputError(f"{src}: the number of modes must be a positive integer, got {n_modes!r}")
    if isinstance(max_order, (bool, np.bool_)) or not isinstance(max_order, (int, np.integer)) or max_order < 2:
        raise InputError(f"{src}: max_order must be an integer >= 2, got {max_order!r}")
    max_order = int(max_order)
    freq, data = _checked_frf(records, src)
    _check_common_dof(records, src)
    f1, f2 = _band(band, freq, src)

    # the axis from 0 Hz (LSCF's z-domain model), cut at f2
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
    stabilization = {
        "orders": np.arange(1, max_order + 1),
        "frequency": stab["frequency"],
        "damping": stab["damping"],
        "stable": stab["stable"],
        "picked": [(k + 1, float(stab["frequency"][k][i])) for k, i in picked],
        "members": np.array(members, dtype=int),
    }
    settings = {"band": (f1, f2), "n_modes": n_modes, "max_order": max_order, "quantity": quantity,
                "freq_tol": FREQ_TOL, "damp_tol": DAMP_TOL, "cluster_gap": CLUSTER_GAP, "min_share": MIN_SHARE,
                "max_damping": MAX_DAMPING, "lines": n_lines, "channels": int(data.shape[1])}
    fitted = np.asarray(H, complex).reshape(data.shape[1], -1).T[n0:n0 + n_top]
    m = len(fitted)  # sdypy's reconstruction may stop one line short of the axis it was given
    fit_lines = np.nonzero((freq[:m] >= lower) & (freq[:m] <= f2))[0]
    return {"frequency": frequency, "damping": damping, "shapes": shapes, "mpc": mpc,
            "stabilization": stabilization, "settings": settings, "method": METHOD,
            "fitted": fitted, "fit_lines": fit_lines}


def real_shapes(psi):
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
