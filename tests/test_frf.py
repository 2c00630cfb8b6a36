"""Modes identified from FRFs (cre_nlp.identify.frf): simulated FRFs of the paper's cantilever, LSCF + LSFD."""
import math
import pathlib
import subprocess
import sys

import numpy as np
import pytest
import scipy.linalg as sla

from cre_nlp import InputError
from cre_nlp.data.simulate import simulate_frf
from cre_nlp.data.testdata import mac
from cre_nlp.identify.frf import identify_frf, real_shapes
from cre_nlp.identify.records import Records

ROOT = pathlib.Path(__file__).resolve().parents[1]

FREQ = np.arange(0.0, 200.0 + 1e-9, 0.05)  # Hz: modes 1-5 (2.5 ... 139 Hz) below 200
BAND = (10.0, 160.0)  # modes 2-5
TIP = (15, "uy")


@pytest.fixture
def exact(cantilever, sensors):
    """Exact frequencies (Hz) and sensor shapes of modes 2-5."""
    pm = cantilever.parametric()
    modes = pm.modes(6)
    return modes.freq[1:5], modes.phi[pm.sensor_index(sensors)][:, 1:5]


def _check(out, exact, f_tol, mac_min, xi_tol):
    freq, shapes = exact
    assert out["frequency"].shape == (4,)
    assert np.all(np.abs(out["frequency"] / freq - 1) < f_tol)
    assert np.all(np.diag(mac(out["shapes"], shapes)) > mac_min)
    assert np.all(np.abs(out["damping"] / 0.01 - 1) < xi_tol)


def test_exact_accelerance_gives_the_modes(cantilever, sensors, exact):
    pytest.importorskip("sdypy.EMA")
    rec = simulate_frf(cantilever, sensors, TIP, FREQ, damping=0.01)
    out = identify_frf(rec, band=BAND)
    _check(out, exact, 0.002, 0.99, 0.2)
    assert np.all(out["mpc"] > 0.99)
    assert out["shapes"].shape == (7, 4)
    assert np.allclose(out["shapes"].max(axis=0), 1.0)  # largest component +1
    assert np.all(np.abs(out["shapes"]) <= 1.0 + 1e-12)
    assert out["method"] == "LSCF + LSFD (sdypy-EMA)"
    assert out["settings"]["band"] == BAND and out["settings"]["quantity"] == "accelerance"


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_two_percent_noise(cantilever, sensors, exact, seed):
    pytest.importorskip("sdypy.EMA")
    rec = simulate_frf(cantilever, sensors, TIP, FREQ, noise=0.02, seed=seed)
    _check(identify_frf(rec, band=BAND), exact, 0.005, 0.99, 0.2)


@pytest.mark.parametrize("quantity", ["receptance", "mobility"])
def test_receptance_and_mobility(cantilever, sensors, exact, quantity):
    pytest.importorskip("sdypy.EMA")
    rec = simulate_frf(cantilever, sensors, TIP, FREQ, quantity=quantity)
    out = identify_frf(rec, band=BAND, quantity=quantity)
    _check(out, exact, 0.002, 0.99, 0.2)
    assert out["settings"]["quantity"] == quantity


def test_whole_axis_finds_the_five_modes(cantilever, sensors):
    pytest.importorskip("sdypy.EMA")
    out = identify_frf(simulate_frf(cantilever, sensors, TIP, FREQ))
    ref = cantilever.parametric().modes(5).freq
    assert np.all(np.abs(out["frequency"] / ref - 1) < 0.002)
    assert out["settings"]["band"] == (0.0, 200.0)


def test_n_modes_keeps_the_most_stable_in_frequency_order(cantilever, sensors, exact):
    pytest.importorskip("sdypy.EMA")
    rec = simulate_frf(cantilever, sensors, TIP, FREQ)
    every = identify_frf(rec, band=BAND)
    two = identify_frf(rec, band=BAND, n_modes=2)
    assert two["frequency"].shape == (2,) and two["shapes"].shape == (7, 2)
    assert np.all(np.diff(two["frequency"]) > 0)
    members = every["stabilization"]["members"]
    kept = [int(np.argmin(np.abs(every["frequency"] - f))) for f in two["frequency"]]
    assert np.allclose(two["frequency"], every["frequency"][kept])
    assert min(members[kept]) >= max(np.delete(members, kept))


def test_stabilization_diagram(cantilever, sensors):
    pytest.importorskip("sdypy.EMA")
    out = identify_frf(simulate_frf(cantilever, sensors, TIP, FREQ), band=BAND, max_order=20)
    st = out["stabilization"]
    assert list(st["orders"]) == list(range(1, 21))
    assert len(st["frequency"]) == len(st["damping"]) == len(st["stable"]) == 20
    for f, x, s in zip(st["frequency"], st["damping"], st["stable"]):
        assert f.shape == x.shape == s.shape and s.dtype == bool
        assert np.all((f >= BAND[0]) & (f <= BAND[1]))
    assert not st["stable"][0].any()  # the first order has nothing to compare with
    for (order, f), fi, n in zip(st["picked"], out["frequency"], st["members"]):
        k = order - 1
        i = int(np.argmin(np.abs(st["frequency"][k] - f)))
        assert st["stable"][k][i] and f == fi
        assert n >= 10  # poles at no fewer than half of the 20 orders
    assert out["settings"]["max_order"] == 20


def test_channel_signs_stay_in_the_shapes(cantilever, sensors, exact):
    pytest.importorskip("sdypy.EMA")
    signs = np.array([1, -1, 1, 1, -1, 1, 1])
    located = [(n, d, int(s)) for (n, d), s in zip(sensors, signs)]
    rec = simulate_frf(cantilever, located, (15, "uy", -1), FREQ)
    assert rec.locations[1] == (5, "uy", -1) and rec.references[0] == (15, "uy", -1)
    out = identify_frf(rec, band=BAND)
    # per channel as measured: the signs applied give the model's directions back
    _check({**out, "shapes": out["shapes"] * signs[:, None]}, exact, 0.002, 0.99, 0.2)
    plain = identify_frf(simulate_frf(cantilever, sensors, TIP, FREQ), band=BAND)
    turned = out["shapes"] * signs[:, None]
    turned = turned * np.sign(np.sum(turned * plain["shapes"], axis=0))[None, :]
    assert np.allclose(turned, plain["shapes"], atol=1e-3)


def test_deterministic_and_silent(cantilever, sensors, capsys):
    pytest.importorskip("sdypy.EMA")
    rec = simulate_frf(cantilever, sensors, TIP, FREQ, noise=0.02, seed=4)
    lines = []
    a = identify_frf(rec, band=BAND, progress=lines.append)
    b = identify_frf(rec, band=BAND)
    captured = capsys.readouterr()
    assert captured.out == "" and captured.err == ""
    assert len(lines) == 2 and all(s.startswith("simulated FRFs: ") for s in lines)
    assert "orders 1-30" in lines[0] and "4 stable modes" in lines[1]
    for key in ("frequency", "damping", "shapes", "mpc"):
        assert np.array_equal(a[key], b[key])


def test_simulated_frf_is_the_direct_solution(cantilever, sensors):
    pm = cantilever.parametric()
    K, M = pm.K().toarray(), pm.M().toarray()
    freq = np.array([0.0, 1.0, 7.3, 60.0, 1e4])  # 1.5 x 1e4 Hz: every mode of the model
    idx, ref = pm.sensor_index(sensors), pm.sensor_index([TIP])[0]
    for quantity, power in (("receptance", 0), ("mobility", 1), ("accelerance", 2)):
        rec = simulate_frf(cantilever, sensors, TIP, freq, damping=0.0, quantity=quantity)
        assert rec.kind == "frf" and rec.data.shape == (5, 7) and rec.fs is None
        for k, f in enumerate(freq):
            w = 2 * math.pi * f
            h = sla.solve(K - w**2 * M, np.eye(len(K))[:, ref])[idx] * (1j * w) ** power
            assert np.allclose(rec.data[k], h, rtol=1e-8, atol=1e-10 * np.abs(h).max())


def test_simulated_noise_level(cantilever, sensors):
    clean = simulate_frf(cantilever, sensors, TIP, FREQ)
    noisy = simulate_frf(cantilever, sensors, TIP, FREQ, noise=0.02, seed=3)
    rms = np.sqrt(np.mean(np.abs(clean.data) ** 2, axis=0))
    level = np.sqrt(np.mean(np.abs(noisy.data - clean.data) ** 2, axis=0)) / rms
    assert np.all(np.abs(level / 0.02 - 1) < 0.05)  # 4001 lines per channel
    assert np.array_equal(noisy.data, simulate_frf(cantilever, sensors, TIP, FREQ, noise=0.02, seed=3).data)


def test_real_shapes_and_mpc():
    v = np.array([0.2, -0.5, 1.0, 0.7])
    real, mpc = real_shapes((-2.0 * v * np.exp(0.7j))[:, None])
    assert np.allclose(real[:, 0], v) and np.isclose(mpc[0], 1.0)
    real, mpc = real_shapes(np.array([[1.0], [1j]]))  # a circular shape
    assert np.isclose(mpc[0], 0.0) and np.isclose(np.abs(real).max(), 1.0)


# ------------------------------------------------------------------ errors
def test_error_without_sdypy(cantilever, sensors, monkeypatch):
    rec = simulate_frf(cantilever, sensors, TIP, FREQ)
    monkeypatch.setitem(sys.modules, "sdypy", None)
    monkeypatch.setitem(sys.modules, "sdypy.EMA", None)
    with pytest.raises(InputError, match=r"^simulated FRFs: identification from FRFs needs sdypy-EMA: "
                                         r"pip install 'cre_nlp\[frf\]'$"):
        identify_frf(rec)


def test_module_imports_without_sdypy():
    code = ("import sys; sys.modules['sdypy'] = None; sys.modules['sdypy.EMA'] = None; "
            "import cre_nlp.identify.frf; print('sdypy' in dir(cre_nlp.identify.frf))")
    run = subprocess.run([sys.executable, "-c", code], check=False, cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert run.returncode == 0, run.stderr
    assert run.stdout.strip() == "False"


def test_error_time_records():
    rec = Records(data=np.zeros((256, 2)), fs=100.0, channels=("a", "b"), source="drop.uff")
    with pytest.raises(InputError, match=r"^drop.uff: identification from FRFs needs FRF records"):
        identify_frf(rec)


def test_error_band_without_a_mode(cantilever, sensors):
    pytest.importorskip("sdypy.EMA")
    rec = simulate_frf(cantilever, sensors, TIP, FREQ)
    with pytest.raises(InputError, match=r"^simulated FRFs: no stable pole between 20 and 40 Hz$"):
        identify_frf(rec, band=(20, 40))


def test_error_more_modes_than_found(cantilever, sensors):
    pytest.importorskip("sdypy.EMA")
    rec = simulate_frf(cantilever, sensors, TIP, FREQ)
    with pytest.raises(InputError, match=r"^simulated FRFs: asked for 6 modes, found 4 stable ones between "
                                         r"10 and 160 Hz$"):
        identify_frf(rec, band=BAND, n_modes=6)


@pytest.mark.parametrize("band", [(150, 300), (-5, 100)])
def test_error_band_outside_the_axis(cantilever, sensors, band):
    rec = simulate_frf(cantilever, sensors, TIP, FREQ)
    pytest.importorskip("sdypy.EMA")
    with pytest.raises(InputError, match=r"^simulated FRFs: band .* Hz is outside the frequency axis "
                                         r"\(0 to 200 Hz\)$"):
        identify_frf(rec, band=band)


def test_error_band_reversed(cantilever, sensors):
    pytest.importorskip("sdypy.EMA")
    with pytest.raises(InputError, match="f1 < f2"):
        identify_frf(simulate_frf(cantilever, sensors, TIP, FREQ), band=(100, 50))


def test_error_uneven_axis(cantilever, sensors):
    pytest.importorskip("sdypy.EMA")
    freq = np.sort(np.concatenate([FREQ[:100], FREQ[100:] + 0.02]))
    rec = simulate_frf(cantilever, sensors, TIP, freq)
    with pytest.raises(InputError, match="not evenly spaced"):
        identify_frf(rec)


def test_error_real_data(cantilever, sensors):
    pytest.importorskip("sdypy.EMA")
    rec = simulate_frf(cantilever, sensors, TIP, FREQ)
    with pytest.raises(InputError, match="^mag.csv: FRF data must be complex"):
        identify_frf(Records(np.abs(rec.data), None, rec.channels, kind="frf", freq=rec.freq, source="mag.csv"))


def test_error_several_references_and_responses(cantilever, sensors):
    pytest.importorskip("sdypy.EMA")
    rec = simulate_frf(cantilever, sensors, TIP, FREQ)
    refs = (TIP,) * 6 + ((13, "uy", 1),)
    with pytest.raises(InputError, match="^hammer.uff: the FRFs have 2 references and 7 responses; one reference"):
        identify_frf(Records(rec.data, None, rec.channels, rec.locations, "frf", rec.freq, refs, "hammer.uff"))
    # channels without a location (None) are not counted; a roving hammer (one response) is fine
    unknown = (None,) * 6 + ((13, "uy", 1),)
    out = identify_frf(Records(rec.data, None, rec.channels, unknown, "frf", rec.freq, refs, "hammer.uff"),
                       band=BAND)
    assert out["frequency"].shape == (4,)


def test_simulate_frf_errors(cantilever, sensors):
    with pytest.raises(InputError, match="quantity must be one of"):
        simulate_frf(cantilever, sensors, TIP, FREQ, quantity="velocity")
    with pytest.raises(InputError, match="damping"):
        simulate_frf(cantilever, sensors, TIP, FREQ, damping=-0.1)
    with pytest.raises(InputError, match="reference.*node 99"):
        simulate_frf(cantilever, sensors, (99, "uy"), FREQ)
