"""Simulated measurements of a "real" structure: its modes, ambient records and FRFs.

* ``simulate_test``: the "measured" modes, the model's own with noise
  (``PAPER_NOISE``: the paper's examples; ``MODERATE_NOISE``), as ``TestData``.
* ``simulate_ambient``: ambient vibration records, the exact sampled response
  to random forces, as ``Records`` for the identification
  (``cre_nlp.identify.ssi``); ``exact_modes`` gives the frequencies and sensor
  shapes an identification should find.
* ``simulate_frf``: exact FRFs by modal superposition, with noise, as ``Records``
  of kind "frf" (``cre_nlp.identify.frf``).

Ambient records.  Independent white-noise forces act at chosen DOFs, each held
constant over a time step (zero-order hold).  The response is the modal
superposition of the lowest modes with classical modal damping: mode i, unit
modal mass,

    q_i'' + 2 zeta_i w_i q_i' + w_i^2 q_i = phi_i^T F(t),

is discretised exactly for a held input (matrix exponential of the augmented
state matrix [[A, B], [0, 0]] dt) and run as a second-order IIR filter.  The
record starts in the stationary state (the discrete Lyapunov solution) and adds
sensor noise per channel.
"""
from __future__ import annotations

import math
import time
import warnings
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

import numpy as np
import scipy.linalg as sla
from scipy.signal import lfilter, lfiltic

from cre_nlp.data.testdata import TestData
from cre_nlp.errors import InputError
from cre_nlp.identify.frf import QUANTITIES as FRF_QUANTITIES
from cre_nlp.identify.records import Records
from cre_nlp.model.linalg import EIGEN_DENSE_LIMIT
from cre_nlp.model.modes import Modes

if TYPE_CHECKING:
    from cre_nlp.model.protocol import Model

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
def modal_discretization(omega: float, zeta: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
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


def modal_filter(omega: float, zeta: float, dt: float,
                 quantity: str = "acceleration") -> tuple[np.ndarray, np.ndarray]:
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


def default_loads(model: Model) -> list[tuple]:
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
                      f"{MODE_BAND:g} fs = {MODE_BAND * fs:.6g} Hz (give n_modes to keep them)", stacklevel=4)
    return type(modes)(lam=modes.lam[:keep], phi=modes.phi[:, :keep])


def _unit_modal_mass(pm, phi, p):
    """phi scaled to phi_i^T M(p) phi_i = 1 (massless DOFs, condensed by ``modes``, follow)."""
    m = np.einsum("ij,ij->j", phi, pm.M(p) @ phi)
    return phi / np.sqrt(m)


def exact_modes(model: Model, sensors: Sequence[tuple], n_modes: int,
                p: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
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


def simulate_ambient(model: Model, sensors: Sequence[tuple], duration: float, fs: float, *,
                     damping: float | Sequence[float] = 0.01, loads: Sequence[tuple] | None = None,
                     load_std: float | Sequence[float] = 1.0, n_modes: int | None = None,
                     quantity: str = "acceleration", noise: float | Sequence[float] = 0.03, seed: int = 0,
                     p: np.ndarray | None = None, oversample: int = 1,
                     progress: Callable[[str], None] | None = None) -> Records:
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
    fs, n_samples = _checked_sampling(duration, fs, oversample, quantity)
    sensors, idx, loads, lidx, sigma, noise = _checked_channels(pm, sensors, loads, load_std, noise)
    n_modes = _checked_mode_count(n_modes, damping)

    t0 = time.perf_counter()
    freq, zeta, phi = _ambient_modes(pm, n_modes, damping, fs, p)
    nm = freq.size
    phi_s, phi_l = phi[idx], phi[lidx]
    dt = 1.0 / (fs * oversample)
    if progress is not None:
        progress(f"{_SRC}: {nm} modes ({freq[0]:.4g} to {freq[-1]:.4g} Hz), {len(loads)} loads, {n_samples} samples "
                 f"x {len(sensors)} channels at {fs:g} Hz" + (f" (x{oversample} fine steps)" if oversample > 1 else ""))

    # modal force covariance per held step (N^2): G = Phi_L^T diag(std^2 oversample) Phi_L
    G = phi_l.T @ (phi_l * (sigma**2 * oversample)[:, None])
    Ad, Bd, filters, outputs = _modal_system(2 * math.pi * freq, zeta, dt, quantity)
    rng = np.random.default_rng(seed)
    zi = _stationary_start(Ad, Bd, G, filters, outputs, rng)
    data = _sampled_response(rng, _factor(G), filters, zi, phi_s, n_samples, oversample)
    if np.any(noise > 0):
        rms = np.sqrt(np.mean(data**2, axis=0))
        data = data + rng.standard_normal(data.shape) * (noise * rms)
    if progress is not None:
        progress(f"{_SRC}: done in {time.perf_counter() - t0:.2f} s")
    channels = tuple(f"{node}{dof}" for node, dof in sensors)
    locations = tuple((node, dof, 1.0) for node, dof in sensors)
    return Records(data=data, fs=fs, channels=channels, locations=locations, kind="time",
                   source="simulated ambient records")


def _checked_sampling(duration, fs, oversample, quantity):
    """(fs Hz, number of samples), the record's sampling and quantity checked."""
    duration = _positive_number(duration, "duration (s)")
    fs = _positive_number(fs, "fs (Hz)")
    if isinstance(oversample, bool) or not isinstance(oversample, (int, np.integer)) or oversample < 1:
        raise InputError(f"{_SRC}: oversample must be an integer >= 1, got {oversample!r}")
    if quantity not in QUANTITIES:
        raise InputError(f"{_SRC}: quantity must be one of {', '.join(QUANTITIES)}, got {quantity!r}")
    n_samples = round(duration * fs)
    if n_samples < 2:
        raise InputError(f"{_SRC}: duration x fs gives {n_samples} sample(s); at least 2 are needed")
    return fs, n_samples


def _checked_channels(pm, sensors, loads, load_std, noise):
    """(sensors, their DOF indices, loads, their DOF indices, load stds (n_loads,), noise
    fractions (n_sensors,)), checked; ``loads`` None: ``default_loads``."""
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
    return sensors, idx, loads, lidx, sigma, noise


def _checked_mode_count(n_modes, damping):
    """``n_modes`` checked; None with one damping ratio per mode: as many modes."""
    if n_modes is None and np.ndim(damping):
        n_modes = len(np.ravel(damping))
    if n_modes is not None and (isinstance(n_modes, bool) or not isinstance(n_modes, (int, np.integer))
                                or n_modes < 1):
        raise InputError(f"{_SRC}: n_modes must be a positive integer or None, got {n_modes!r}")
    return n_modes


def _ambient_modes(pm, n_modes, damping, fs, p):
    """(freq (m,) Hz, damping ratios (m,), shapes (n_dofs, m) at unit modal mass) of the
    simulated modes (``_select_modes``); a warning when modes given by ``n_modes`` alias."""
    modes = _select_modes(pm, n_modes, fs, p)
    nm = modes.lam.size
    zeta = _per_item(damping, nm, "damping ratio", strict=True)
    if np.any(zeta >= 1):
        raise InputError(f"{_SRC}: damping ratios must be below 1 (underdamped modes), got {zeta.max():g}")
    freq = modes.freq
    if n_modes is not None and freq[-1] >= fs / 2:
        warnings.warn(f"{_SRC}: {int(np.sum(freq >= fs / 2))} of the {nm} modes lie above fs/2 = {fs / 2:.6g} Hz "
                      f"(up to {freq[-1]:.6g} Hz) and alias in the record", stacklevel=3)
    return freq, zeta, _unit_modal_mass(pm, modes.phi, p)


def _modal_system(omega, zeta, dt, quantity):
    """The modes' discrete state matrices, block diagonal (Ad (2m, 2m), Bd (2m, m)), and
    per mode its filter (b, a) and output row C (``modal_filter``)."""
    nm = omega.size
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
    return Ad, Bd, filters, outputs


def _stationary_start(Ad, Bd, G, filters, outputs, rng):
    """The filters' initial conditions for a state x0 drawn (from ``rng``) from the stationary
    covariance P = Ad P Ad^T + Bd G Bd^T of the held modal forces' covariance ``G``."""
    P = sla.solve_discrete_lyapunov(Ad, Bd @ G @ Bd.T)
    x0 = _factor(P) @ rng.standard_normal(Ad.shape[0])
    zi = []
    for i, (b, a) in enumerate(filters):
        # free response C Ad^k x0 continued backwards (it obeys the filter's recursion for every k)
        A_inv = np.linalg.inv(Ad[2 * i:2 * i + 2, 2 * i:2 * i + 2])
        x_m1 = A_inv @ x0[2 * i:2 * i + 2]
        zi.append(lfiltic(b, a, [outputs[i] @ x_m1, outputs[i] @ (A_inv @ x_m1)]))
    return zi


def _sampled_response(rng, Lf, filters, zi, phi_s, n_samples, oversample):
    """(n_samples, n_sensors): the modes' response at the sensors to held modal forces
    ``Lf`` z (z standard normal, from ``rng``), every ``oversample``-th fine step; the forces
    are drawn and filtered ``BLOCK`` fine steps at a time, the filter states ``zi`` carried over."""
    nm = len(filters)
    n_fine = (n_samples - 1) * oversample + 1
    data = np.empty((n_samples, phi_s.shape[0]))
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
    return data


# --------------------------------------------------------------------------
# Measured modes
# --------------------------------------------------------------------------
#: The paper's noise (Ladeveze et al. 1994, "Examples"): 2% on frequencies,
#: 10% on mode-shape components.  We read it as Gaussian, multiplicative,
#: standard deviations 0.02 and 0.10, independent per frequency / component.
PAPER_NOISE = (0.02, 0.10)
MODERATE_NOISE = (0.005, 0.03)

#: shape noise models of ``simulate_test``
NOISE_MODELS = ("multiplicative", "channel")


def simulate_test(model: Model, sensors: Sequence[tuple], n_modes: int, noise: tuple[float, float] = (0.0, 0.0),
                  seed: int = 0, p: np.ndarray | None = None, mode_list: Sequence[int] | None = None,
                  noise_model: str = "multiplicative") -> TestData:
    """"Measured" modes of a simulated real structure.

    ``model``: a frame (the real structure) or a ``ParametricModel`` (then
    ``p`` selects the real parameter values).  ``noise`` = (frequency, shape)
    relative standard deviations, Gaussian; frequencies multiplicative.
    ``noise_model`` for the shapes: ``"multiplicative"`` (each component
    times 1 + shape z, as in the paper's examples) or ``"channel"`` (additive,
    one std per channel and mode: shape x the mode's largest component, as a
    sensor's noise floor gives; a component near zero is then as noisy as
    any other).  ``seed`` makes it reproducible.  The stated noise is
    recorded as ``freq_std`` / ``shape_std``.  ``mode_list``: the model's
    modes to give (0-based, in that order) instead of the lowest ``n_modes``.
    """
    pm = model.parametric()
    idx = pm.sensor_index(sensors, source="simulate_test")
    n_need = n_modes if mode_list is None else max(mode_list) + 1
    modes = pm.modes(n_need, p=p)
    sel = list(range(n_modes)) if mode_list is None else list(mode_list)
    freq = modes.freq[sel].copy()
    shapes = modes.phi[np.ix_(idx, sel)].copy()
    rng = np.random.default_rng(seed)
    sf, ss = noise
    freq_std = shape_std = None
    if sf > 0:
        freq = freq * (1 + sf * rng.standard_normal(freq.shape))
        freq_std = sf * np.abs(freq)
    if noise_model not in NOISE_MODELS:
        raise InputError(f"simulate_test: noise_model must be one of {', '.join(NOISE_MODELS)}, got {noise_model!r}")
    if ss > 0 and noise_model == "channel":
        shape_std = ss * np.abs(shapes).max(axis=0)[None, :] * np.ones_like(shapes)
        shapes = shapes + shape_std * rng.standard_normal(shapes.shape)
    elif ss > 0:
        shapes = shapes * (1 + ss * rng.standard_normal(shapes.shape))
        shape_std = ss * np.abs(shapes)
    return TestData(tuple(tuple(s) for s in sensors), freq, shapes, freq_std, shape_std, source="simulated test")


# --------------------------------------------------------------------------
# FRFs
# --------------------------------------------------------------------------
#: modes above this multiple of the highest frequency are left out of simulated FRFs
MODES_ABOVE = 1.5


def simulate_frf(model: Model, sensors: Sequence[tuple], reference: tuple, freq: np.ndarray, *,
                 damping: float = 0.01, quantity: str = "accelerance", noise: float = 0.0, seed: int = 0,
                 p: np.ndarray | None = None) -> Records:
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
    if quantity not in FRF_QUANTITIES:
        raise InputError(f"{src}: quantity must be one of {', '.join(FRF_QUANTITIES)}, got {quantity!r}")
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
    cap = n_mass if pm.n_dofs <= EIGEN_DENSE_LIMIT else min(n_mass, pm.n_dofs - 2)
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
