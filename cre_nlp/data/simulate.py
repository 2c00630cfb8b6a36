"""Simulated ambient vibration records: the exact sampled response of a model to random forces.

Independent white-noise forces act at chosen DOFs, each held constant over a
time step (zero-order hold).  The response is the modal superposition of the
lowest modes with classical modal damping: mode i, unit modal mass,

    q_i'' + 2 zeta_i w_i q_i' + w_i^2 q_i = phi_i^T F(t),

is discretised exactly for a held input (matrix exponential of the augmented
state matrix [[A, B], [0, 0]] dt) and run as a second-order IIR filter.  The
record starts in the stationary state (the discrete Lyapunov solution), adds
sensor noise per channel, and is returned as ``Records`` for the
identification (``cre_nlp.identify.ssi``).  ``exact_modes`` gives the frequencies
and sensor shapes an identification should find.
"""
from __future__ import annotations

import math
import time
import warnings

import numpy as np
import scipy.linalg as sla
from scipy.signal import lfilter, lfiltic

from cre_nlp.errors import InputError
from cre_nlp.identify.records import Records

#: with ``n_modes=None`` the modes kept are those below this fraction of fs (0.9 x Nyquist)
MODE_BAND = 0.45
#: ... but at most this many (each is one filter pass over the record)
MAX_MODES = 200
QUANTITIES = ("displacement", "velocity", "acceleration")
#: force samples generated and filtered at a time (bounds memory on long records)
BLOCK = 1 << 17

_SRC = "simulate_ambient"


# --------------------------------------------------------------------------
# One mode
# --------------------------------------------------------------------------
def modal_discretization(omega, zeta, dt):
    """Exact zero-order-hold discretisation of one mode of unit modal mass.

    State x = (q, q'), x' = A x + B f with A = [[0, 1], [-w^2, -2 zeta w]],
    B = (0, 1); ``omega`` rad/s, ``dt`` s.  Returns (Ad (2, 2), Bd (2,)) with
    x[k+1] = Ad x[k] + Bd f[k] for f constant over [t_k, t_k+1): the upper
    blocks of expm([[A, B], [0, 0]] dt).
    """
    aug = np.zeros((3, 3))
    aug[0, 1] = 1.0
    aug[1, 0] = -omega**2
    aug[1, 1] = -2.0 * zeta * omega
    aug[1, 2] = 1.0
    e = sla.expm(aug * dt)
    return e[:2, :2], e[:2, 2]


def _output_row(omega, zeta, quantity):
    """(C (2,), D): the modal output C x + D f of ``quantity`` (acceleration: q'' = f - 2 zeta w q' - w^2 q)."""
    if quantity == "displacement":
        return np.array([1.0, 0.0]), 0.0
    if quantity == "velocity":
        return np.array([0.0, 1.0]), 0.0
    return np.array([-omega**2, -2.0 * zeta * omega]), 1.0


def modal_filter(omega, zeta, dt, quantity="acceleration"):
    """(b, a): the IIR filter from a held modal force f[k] (N) to the sampled modal response.

    H(z) = C (zI - Ad)^-1 Bd + D = (C adj(zI - Ad) Bd + D det(zI - Ad)) / det(zI - Ad),
    with adj(zI - Ad) = zI + Ad - tr(Ad) I, so b = (D, C Bd - t D, C (Ad - t I) Bd + d D),
    a = (1, -t, d), t = tr Ad, d = det Ad.  Exact: the impulse response is the
    continuous response to a unit force over [0, dt), sampled.  ``quantity``:
    displacement (m), velocity (m/s) or acceleration (m/s^2) of the modal coordinate.
    """
    Ad, Bd = modal_discretization(omega, zeta, dt)
    return _filter(Ad, Bd, *_output_row(omega, zeta, quantity))


def _filter(Ad, Bd, C, D):
    """(b, a) of ``modal_filter`` from the discrete state matrices and the output row."""
    t, d = np.trace(Ad), np.linalg.det(Ad)
    b = np.array([D, C @ Bd - t * D, C @ (Ad - t * np.eye(2)) @ Bd + d * D])
    a = np.array([1.0, -t, d])
    return b, a


# --------------------------------------------------------------------------
# Inputs
# --------------------------------------------------------------------------
def _parametric(model):
    return model.parametric()


def _positive_number(v, what):
    try:
        x = float(v)
    except (TypeError, ValueError):
        raise InputError(f"{_SRC}: {what} must be a positive number, got {v!r}") from None
    if isinstance(v, bool) or not (math.isfinite(x) and x > 0):
        raise InputError(f"{_SRC}: {what} must be a finite positive number, got {v!r}")
    return x


def _per_item(v, n, what, low=0.0, strict=False):
    """A scalar or one value per item, as an (n,) array, each finite and > (or >=) ``low``."""
    a = np.asarray(v, float).reshape(-1) if np.ndim(v) else np.full(n, float(v))
    if a.shape != (n,):
        raise InputError(f"{_SRC}: {what} must be one number or one per item ({n}), got {a.size}")
    bad = ~np.isfinite(a) | ((a <= low) if strict else (a < low))
    if bad.any():
        raise InputError(f"{_SRC}: {what} must be finite and {'>' if strict else '>='} {low:g}, "
                         f"got {a[bad][0]!r}")
    return a


def default_loads(model):
    """The load DOFs when none are given: every DOF with mass that is not a rotation
    (its name does not start with ``r``: rz, rx, ry, hinge rotations); every DOF
    with mass if that leaves none.  A list of (node, dof)."""
    pm = _parametric(model)
    has_mass = np.asarray(abs(pm.M0).sum(axis=0)).ravel() > 0
    labels = [lab for lab, m in zip(pm.dof_labels, has_mass) if m]
    trans = [lab for lab in labels if not str(lab[1]).lower().startswith("r")]
    return trans or labels


def _select_modes(pm, n_modes, fs, p):
    """Lowest modes: ``n_modes`` of them, or (None) all below MODE_BAND fs, found by doubling."""
    if n_modes is not None:
        return pm.modes(n_modes, p=p)
    n_mass = int(np.count_nonzero(abs(pm.M(p)).sum(axis=0)))
    n = min(8, n_mass)
    while True:
        modes = pm.modes(n, p=p)
        if modes.freq[-1] >= MODE_BAND * fs or n >= min(n_mass, MAX_MODES):
            break
        n = min(2 * n, n_mass, MAX_MODES)
    keep = int(np.count_nonzero(modes.freq < MODE_BAND * fs))
    if keep == 0:
        raise InputError(f"{_SRC}: the lowest mode ({modes.freq[0]:.6g} Hz) is above {MODE_BAND:g} fs = "
                         f"{MODE_BAND * fs:.6g} Hz: raise fs")
    if keep == MAX_MODES and modes.freq[-1] < MODE_BAND * fs:
        warnings.warn(f"{_SRC}: kept the lowest {MAX_MODES} modes (up to {modes.freq[-1]:.6g} Hz); more lie below "
                      f"{MODE_BAND:g} fs = {MODE_BAND * fs:.6g} Hz (give n_modes to keep them)", stacklevel=3)
    return type(modes)(lam=modes.lam[:keep], phi=modes.phi[:, :keep])


def _unit_modal_mass(pm, phi, p):
    """phi scaled to phi_i^T M(p) phi_i = 1 (massless DOFs, condensed by ``modes``, follow)."""
    m = np.einsum("ij,ij->j", phi, pm.M(p) @ phi)
    return phi / np.sqrt(m)


def exact_modes(model, sensors, n_modes, p=None):
    """The model's lowest ``n_modes`` modes at the sensors, as simulated.

    ``model``: a ``ParametricModel`` or a frame; ``sensors``: (node, dof) list;
    ``p``: parameter vector (None: nominal).  Returns (freq (n_modes,) Hz,
    shapes (n_sensors, n_modes)) at unit modal mass (phi^T M phi = 1), signs
    as ``ParametricModel.modes`` gives them.
    """
    pm = _parametric(model)
    idx = pm.sensor_index(sensors, source="exact_modes")
    modes = pm.modes(n_modes, p=p)
    phi = _unit_modal_mass(pm, modes.phi, p)
    return modes.freq.copy(), phi[idx].copy()


# --------------------------------------------------------------------------
# The simulation
# --------------------------------------------------------------------------
def _factor(cov):
    """L with L L^T = cov (symmetric positive semi-definite), by eigen-decomposition."""
    e, v = np.linalg.eigh(0.5 * (cov + cov.T))
    return v * np.sqrt(np.clip(e, 0.0, None))


def simulate_ambient(model, sensors, duration, fs, *, damping=0.01, loads=None, load_std=1.0, n_modes=None,
                     quantity="acceleration", noise=0.03, seed=0, p=None, oversample=1, progress=None):
    """Ambient vibration records of a model, exact for held white-noise forces.

    ``model``: a ``ParametricModel`` or a frame (``p``: parameter vector, None
    nominal); ``sensors``: (node, dof) list, one channel each; ``duration`` s
    and ``fs`` Hz give round(duration fs) samples.

    *Forces.*  Independent Gaussian white noise at each of ``loads``
    ((node, dof) list; default ``default_loads``: every translational DOF with
    mass), held over each step dt = 1 / (fs ``oversample``).  ``load_std`` (N,
    or N m on a rotation; one value or one per load) is the force's std in the
    band 0 ... fs/2: the held samples have std load_std sqrt(oversample), so the
    one-sided force spectral density at low frequency is 2 load_std^2 / fs N^2/Hz
    whatever ``oversample``.  The modal forces Phi_L^T F are drawn directly with
    their exact covariance Phi_L^T diag(std^2) Phi_L (the same distribution, n_modes
    draws per step however many loads).

    *Modes.*  The lowest ``n_modes`` modes of ``model.modes`` at unit modal mass
    (massless DOFs follow as ``modes`` condenses them); ``n_modes=None``: every
    mode below ``MODE_BAND`` fs (at most ``MAX_MODES``), or len(damping) when
    ``damping`` is a sequence.  The higher modes are left out, as behind an
    anti-aliasing filter: the record is the retained modes' response, exact,
    including the direct force term of the acceleration.  Modes given by
    ``n_modes`` above fs/2 alias (a warning says so).  ``damping``: the modal
    damping ratio (0 < zeta < 1), one value or one per mode.

    *Response.*  Each mode is discretised exactly (``modal_filter``) and run over
    the modal force by ``scipy.signal.lfilter``; the record starts in the
    stationary state: the initial modal states are drawn from the joint stationary
    covariance P = Ad P Ad^T + Bd G Bd^T (``scipy.linalg.solve_discrete_lyapunov``),
    so nothing is discarded and no transient remains.  With ``oversample`` > 1
    the fine record is sampled every ``oversample`` steps.  ``quantity``:
    displacement (m), velocity (m/s) or acceleration (m/s^2) at the sensors
    (rad, rad/s, rad/s^2 on rotations).

    *Noise.*  Additive, Gaussian, independent per channel and sample, std =
    ``noise`` x that channel's rms of the noise-free record (0.03: 3 %); one
    value or one per channel.  ``seed`` seeds ``numpy.random.default_rng``; the
    draws are the initial state, then the forces, then the noise, so the same
    seed with ``noise=0`` gives the noise-free record.

    ``progress``: optional callable taking a line of text.  Returns ``Records``
    (channels ``"3uy"``, locations (node, dof, 1.0)).
    """
    pm = _parametric(model)
    duration = _positive_number(duration, "duration (s)")
    fs = _positive_number(fs, "fs (Hz)")
    if isinstance(oversample, bool) or not isinstance(oversample, (int, np.integer)) or oversample < 1:
        raise InputError(f"{_SRC}: oversample must be an integer >= 1, got {oversample!r}")
    if quantity not in QUANTITIES:
        raise InputError(f"{_SRC}: quantity must be one of {', '.join(QUANTITIES)}, got {quantity!r}")
    n_samples = round(duration * fs)
    if n_samples < 2:
        raise InputError(f"{_SRC}: duration x fs gives {n_samples} sample(s); at least 2 are needed")
    sensors = [tuple(s) for s in sensors]
    idx = pm.sensor_index(sensors, source=_SRC)
    loads = default_loads(pm) if loads is None else [tuple(ld) for ld in loads]
    if not loads:
        raise InputError(f"{_SRC}: no load DOFs")
    lidx = pm.sensor_index(loads, source=f"{_SRC} loads")
    sigma = _per_item(load_std, len(loads), "load_std (N)")
    if not np.any(sigma > 0):
        raise InputError(f"{_SRC}: every load_std is zero: nothing excites the structure")
    noise = _per_item(noise, len(sensors), "noise (fraction of the channel rms)")
    if n_modes is None and np.ndim(damping):
        n_modes = len(np.ravel(damping))
    if n_modes is not None and (isinstance(n_modes, bool) or not isinstance(n_modes, (int, np.integer))
                                or n_modes < 1):
        raise InputError(f"{_SRC}: n_modes must be a positive integer or None, got {n_modes!r}")

    t0 = time.perf_counter()
    modes = _select_modes(pm, n_modes, fs, p)
    nm = modes.lam.size
    zeta = _per_item(damping, nm, "damping ratio", strict=True)
    if np.any(zeta >= 1):
        raise InputError(f"{_SRC}: damping ratios must be below 1 (underdamped modes), got {zeta.max():g}")
    freq = modes.freq
    if n_modes is not None and freq[-1] >= fs / 2:
        warnings.warn(f"{_SRC}: {int(np.sum(freq >= fs / 2))} of the {nm} modes lie above fs/2 = {fs / 2:.6g} Hz "
                      f"(up to {freq[-1]:.6g} Hz) and alias in the record", stacklevel=2)
    omega = 2 * math.pi * freq
    phi = _unit_modal_mass(pm, modes.phi, p)
    phi_s, phi_l = phi[idx], phi[lidx]

    dt = 1.0 / (fs * oversample)
    n_fine = (n_samples - 1) * oversample + 1
    if progress is not None:
        progress(f"{_SRC}: {nm} modes ({freq[0]:.4g} to {freq[-1]:.4g} Hz), {len(loads)} loads, {n_samples} samples "
                 f"x {len(sensors)} channels at {fs:g} Hz" + (f" (x{oversample} fine steps)" if oversample > 1 else ""))

    # modal force covariance per held step (N^2): G = Phi_L^T diag(std^2 oversample) Phi_L
    G = phi_l.T @ (phi_l * (sigma**2 * oversample)[:, None])
    Lf = _factor(G)
    # modes: discrete state matrices, filters, outputs
    Ad = np.zeros((2 * nm, 2 * nm))
    Bd = np.zeros((2 * nm, nm))
    filters, outputs = [], []
    for i in range(nm):
        A_i, B_i = modal_discretization(omega[i], zeta[i], dt)
        Ad[2 * i:2 * i + 2, 2 * i:2 * i + 2] = A_i
        Bd[2 * i:2 * i + 2, i] = B_i
        C_i, D_i = _output_row(omega[i], zeta[i], quantity)
        filters.append(_filter(A_i, B_i, C_i, D_i))
        outputs.append(C_i)
    # stationary joint state covariance, and the initial state drawn from it
    P = sla.solve_discrete_lyapunov(Ad, Bd @ G @ Bd.T)
    rng = np.random.default_rng(seed)
    x0 = _factor(P) @ rng.standard_normal(2 * nm)
    zi = []
    for i, (b, a) in enumerate(filters):
        # free response C Ad^k x0 continued backwards (it obeys the filter's recursion for every k)
        A_inv = np.linalg.inv(Ad[2 * i:2 * i + 2, 2 * i:2 * i + 2])
        x_m1 = A_inv @ x0[2 * i:2 * i + 2]
        zi.append(lfiltic(b, a, [outputs[i] @ x_m1, outputs[i] @ (A_inv @ x_m1)]))

    data = np.empty((n_samples, len(sensors)))
    for start in range(0, n_fine, BLOCK):
        nb = min(BLOCK, n_fine - start)
        f = rng.standard_normal((nb, nm)) @ Lf.T
        first = (-start) % oversample  # first fine step of this block on the output grid
        r = np.empty((f[first::oversample].shape[0], nm))
        for i, (b, a) in enumerate(filters):
            y, zi[i] = lfilter(b, a, f[:, i], zi=zi[i])
            r[:, i] = y[first::oversample]
        k0 = (start + first) // oversample
        data[k0:k0 + r.shape[0]] = r @ phi_s.T

    if np.any(noise > 0):
        rms = np.sqrt(np.mean(data**2, axis=0))
        data = data + rng.standard_normal(data.shape) * (noise * rms)
    if progress is not None:
        progress(f"{_SRC}: done in {time.perf_counter() - t0:.2f} s")
    channels = tuple(f"{node}{dof}" for node, dof in sensors)
    locations = tuple((node, dof, 1.0) for node, dof in sensors)
    return Records(data=data, fs=fs, channels=channels, locations=locations, kind="time",
                   source="simulated ambient records")
