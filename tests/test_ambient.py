"""Simulated ambient records: exact modal filters, stationary variance, spectra, seeds and noise."""
import math

import numpy as np
import pytest
import scipy.linalg as sla
import scipy.sparse as sp
from conftest import L_BEAM, N_EL, RHO, SENSORS, A, E, I
from scipy.signal import lfilter, welch

from cre_nlp import Frame2D, InputError, ParametricModel
from cre_nlp.data.simulate import (
    default_loads,
    exact_modes,
    modal_filter,
    simulate_ambient,
)
from cre_nlp.identify.records import Records


def cantilever():
    return Frame2D.beam(L_BEAM, N_EL, E, A, I, RHO, clamp=0)


# a 3-mass chain on springs, fixed at the base: masses (kg), springs (N/m); modes 4.7 to 17 Hz
MASSES = np.array([1.0, 1.5, 0.8])
SPRINGS = np.array([6.0e3, 4.0e3, 3.0e3])


def chain():
    k1, k2, k3 = SPRINGS
    K = np.array([[k1 + k2, -k2, 0.0], [-k2, k2 + k3, -k3], [0.0, -k3, k3]])
    labels = ((1, "ux"), (2, "ux"), (3, "ux"))
    return ParametricModel.from_matrices(sp.csc_matrix(K), sp.diags(MASSES).tocsc(), [("all", sp.csc_matrix(K))],
                                         dof_labels=labels)


CHAIN_SENSORS = [(1, "ux"), (2, "ux"), (3, "ux")]


def pulse_response(omega, zeta, dt, n, quantity):
    """Response of a unit-mass oscillator to a unit force over [0, dt), sampled at k dt (analytic):
    the difference of the unit step responses g(t) - g(t - dt), g = 0 before the step."""
    wd = omega * math.sqrt(1 - zeta**2)
    t = np.arange(-1, n) * dt
    e = np.exp(-zeta * omega * t)
    c, s = np.cos(wd * t), np.sin(wd * t)
    if quantity == "displacement":
        g = (1 - e * (c + zeta * omega / wd * s)) / omega**2
    elif quantity == "velocity":
        g = e * s / wd
    else:
        g = e * (c - zeta * omega / wd * s)
    g[t < 0] = 0.0
    return np.diff(g)


@pytest.mark.parametrize("quantity", ["displacement", "velocity", "acceleration"])
@pytest.mark.parametrize("mode", [0, 2])
def test_modal_filter_impulse_response_is_the_sampled_analytic_response(quantity, mode):
    """The IIR filter is the exact ZOH discretisation: its impulse response is the analytic
    response to a unit force pulse of one step, to rounding (1e-10 of its peak, over 8 s
    of a cantilever mode: 3200 steps at 400 Hz, the recursion's rounding stays ~1e-13)."""
    freq, _ = exact_modes(cantilever(), SENSORS, 3)
    omega, zeta, fs, n = 2 * math.pi * freq[mode], 0.02, 400.0, 3200
    b, a = modal_filter(omega, zeta, 1 / fs, quantity)
    x = np.zeros(n)
    x[0] = 1.0
    h = lfilter(b, a, x)
    ref = pulse_response(omega, zeta, 1 / fs, n, quantity)
    assert np.max(np.abs(h - ref)) < 1e-10 * np.max(np.abs(ref))


def exact_variance(pm, sensors, loads, load_std, zeta, fs, quantity):
    """Stationary variance of each channel, by the discrete convolution sum: y_s[k] =
    sum_l sum_m g_sl[m] F_l[k - m], g_sl[m] = sum_i phi_si phi_li h_i[m] (analytic pulse
    responses), so var_s = sum_l std_l^2 sum_m g_sl[m]^2.  Modes from scipy's eigh (unit modal mass)."""
    lam, phi = sla.eigh(pm.K0.toarray(), pm.M0.toarray())
    omega = np.sqrt(lam)
    n = int(40 / (zeta * omega[0]) * fs)  # e^-40: the tail is far below rounding
    h = np.array([pulse_response(w, zeta, 1 / fs, n, quantity) for w in omega])  # (modes, n)
    s_idx = pm.sensor_index(sensors)
    l_idx = pm.sensor_index(loads)
    g = np.einsum("si,li,im->slm", phi[s_idx], phi[l_idx], h)
    return np.einsum("l,slm->s", np.asarray(load_std) ** 2, g**2)


@pytest.mark.parametrize("quantity", ["displacement", "acceleration"])
def test_stationary_variance_matches_the_exact_discrete_value(quantity):
    """Sample variance of a 4000 s record (noise-free) against the convolution sum, loads at two
    DOFs (so the modal forces are correlated).  The sample variance of a narrow-band mode has a
    relative std of about 1 / sqrt(zeta w1 T) = 1 / sqrt(0.05 x 29.7 x 4000) = 1.3 %: 5 % is ~4 std."""
    pm, zeta, fs, T = chain(), 0.05, 50.0, 4000.0
    loads, std = [(1, "ux"), (3, "ux")], [1.0, 0.5]
    rec = simulate_ambient(pm, CHAIN_SENSORS, T, fs, damping=zeta, loads=loads, load_std=std, quantity=quantity,
                           noise=0.0, seed=3)
    var = np.mean(rec.data**2, axis=0)
    ref = exact_variance(pm, CHAIN_SENSORS, loads, std, zeta, fs, quantity)
    assert np.all(np.abs(var / ref - 1) < 0.05), var / ref


def test_records_start_stationary():
    """The first sample over 400 seeds has the stationary variance (relative std of the
    estimate sqrt(2/400) = 7 %, tolerance 30 %, ~4 std); a record started at rest would
    have zero displacement there."""
    pm, zeta, fs = chain(), 0.05, 50.0
    first = np.array([simulate_ambient(pm, CHAIN_SENSORS, 0.04, fs, damping=zeta, quantity="displacement",
                                       noise=0.0, seed=s).data[0] for s in range(400)])
    loads = default_loads(pm)
    ref = exact_variance(pm, CHAIN_SENSORS, loads, np.ones(len(loads)), zeta, fs, "displacement")
    ratio = np.mean(first**2, axis=0) / ref
    assert np.all(np.abs(ratio - 1) < 0.3), ratio


def test_psd_peaks_at_the_exact_frequencies():
    """Welch PSD (bins of 400/8192 = 0.049 Hz) of 400 s of acceleration at the 7 sensors, 3 % noise:
    the largest value within +-20 % of each of the first 3 exact frequencies is within one bin of it."""
    fr, fs = cantilever(), 400.0
    rec = simulate_ambient(fr, SENSORS, 400.0, fs, damping=0.01, seed=1)
    f, pxx = welch(rec.data, fs=fs, nperseg=8192, axis=0)
    total = pxx.sum(axis=1)
    freq, _ = exact_modes(fr, SENSORS, 3)
    df = f[1] - f[0]
    for fk in freq:
        band = (f > 0.8 * fk) & (f < 1.2 * fk)
        peak = f[band][np.argmax(total[band])]
        assert abs(peak - fk) <= df, (fk, peak)
        assert total[band].max() > 10 * np.median(total[band])  # a resonance, not a wiggle


def test_seeded():
    fr = cantilever()
    a = simulate_ambient(fr, SENSORS, 5.0, 200.0, seed=4)
    b = simulate_ambient(fr, SENSORS, 5.0, 200.0, seed=4)
    c = simulate_ambient(fr, SENSORS, 5.0, 200.0, seed=5)
    assert np.array_equal(a.data, b.data)
    assert np.corrcoef(a.data[:, 3], c.data[:, 3])[0, 1] < 0.5


@pytest.mark.parametrize("noise", [0.03, [0.01, 0.02, 0.05, 0.03, 0.03, 0.1, 0.0]])
def test_noise_is_the_stated_fraction_of_each_channel_rms(noise):
    """(noisy - clean) / rms(clean) has std ``noise`` per channel: 100,000 samples estimate a
    std to 1 / sqrt(2 x 1e5) = 0.22 %, so 2 % is a loose bound; the channels' noises are
    uncorrelated (|rho| < 4 / sqrt(1e5) = 0.013)."""
    fr = cantilever()
    clean = simulate_ambient(fr, SENSORS, 250.0, 400.0, noise=0.0, seed=2).data
    noisy = simulate_ambient(fr, SENSORS, 250.0, 400.0, noise=noise, seed=2).data
    e = noisy - clean
    level = e.std(axis=0) / np.sqrt(np.mean(clean**2, axis=0))
    want = np.broadcast_to(np.asarray(noise, float), level.shape)
    on = want > 0
    assert np.all(np.abs(level[on] / want[on] - 1) < 0.02), level
    assert np.all(e[:, ~on] == 0)
    rho = np.corrcoef(e[:, on].T)
    assert np.max(np.abs(rho - np.eye(rho.shape[0]))) < 4 / math.sqrt(len(e))


def test_oversampling_picks_the_fine_record():
    """fs with oversample 3 is the fine record at 3 fs (same load spectral density: std x sqrt(3))
    sampled every third step, to rounding."""
    fr, fs = cantilever(), 150.0
    coarse = simulate_ambient(fr, SENSORS, 4.0, fs, n_modes=3, oversample=3, noise=0.0, seed=7)
    fine = simulate_ambient(fr, SENSORS, 4.0, 3 * fs, n_modes=3, load_std=math.sqrt(3), noise=0.0, seed=7)
    assert coarse.n_samples == 600
    assert np.allclose(coarse.data, fine.data[::3][:600], rtol=0, atol=1e-12 * np.abs(fine.data).max())


def test_blocks_join_seamlessly(monkeypatch):
    """The record is generated in blocks of force samples (filter states carried over): blocks of
    997 fine steps (not a multiple of oversample 3) give the same record as one block."""
    import cre_nlp.data.simulate as amb

    fr = cantilever()
    whole = simulate_ambient(fr, SENSORS, 20.0, 100.0, oversample=3, seed=8)
    monkeypatch.setattr(amb, "BLOCK", 997)
    blocks = simulate_ambient(fr, SENSORS, 20.0, 100.0, oversample=3, seed=8)
    assert np.allclose(blocks.data, whole.data, rtol=0, atol=1e-12 * np.abs(whole.data).max())


def test_records_fields_and_progress():
    lines = []
    rec = simulate_ambient(cantilever(), SENSORS, 2.0, 100.0, quantity="velocity", progress=lines.append)
    assert isinstance(rec, Records) and rec.kind == "time"
    assert rec.data.shape == (200, 7) and rec.fs == 100.0 and rec.duration == pytest.approx(2.0)
    assert rec.channels[0] == "3uy" and rec.locations[0] == (3, "uy", 1.0)
    assert len(lines) == 2 and "modes" in lines[0]


def test_massless_rotations_and_default_loads():
    """M singular (no rotary inertia): modes come condensed; the default loads are the
    translations with mass, and the shapes are at unit modal mass."""
    fr = Frame2D.beam(L_BEAM, N_EL, E, A, I, RHO, clamp=0, rotary_inertia=False)
    pm = fr.parametric()
    loads = default_loads(pm)
    assert loads and all(d in ("ux", "uy") for _, d in loads)
    _, shapes = exact_modes(fr, SENSORS, 3)
    phi = pm.modes(3).phi
    assert np.allclose(np.einsum("ij,ij->j", phi, pm.M0 @ phi), 1.0)
    assert np.allclose(shapes, phi[pm.sensor_index(SENSORS)])
    rec = simulate_ambient(fr, SENSORS, 2.0, 100.0, noise=0.0)
    assert np.all(np.isfinite(rec.data)) and np.all(rec.data.std(axis=0) > 0)


@pytest.mark.parametrize("kw", [{"quantity": "strain"}, {"oversample": 0}, {"damping": 1.2},
                                {"damping": [0.01, 0.02], "n_modes": 3}, {"noise": -0.1}, {"duration": 0.0},
                                {"loads": [(3, "rz"), (3, "rz")]}])
def test_bad_settings_are_input_errors(kw):
    args = {"duration": 1.0}
    args.update(kw)
    with pytest.raises(InputError):
        simulate_ambient(cantilever(), SENSORS, args.pop("duration"), 100.0, **args)
