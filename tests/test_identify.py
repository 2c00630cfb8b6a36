"""Identification from records (``cre_nlp.identify.ssi``, ``cre-nlp identify``) and the
diagnosis of identified test files.

The fixtures in tests/data/identified/ were identified by
``python studies/identify_records.py --fixtures`` (seed 0) from simulated
ambient records of our own structures: the paper's cantilever (exact, and I
of element 8 doubled) and the portal frame of cases/portal_frame.py (exact,
and the joint at node 6 semi-rigid); 3 % channel noise, 1-2 % modal damping,
about 2,000 periods of mode 1.  Identification itself takes seconds per
record, so one short record is identified here end to end.
"""
import json
import sys
from pathlib import Path

import numpy as np
import pytest

from cre_nlp import Frame2D, diagnose, load_test
from cre_nlp.cli.app import main
from cre_nlp.data.simulate import exact_modes, simulate_ambient
from cre_nlp.data.testdata import TestData
from cre_nlp.errors import InputError
from cre_nlp.identify.records import Records
from cre_nlp.identify.ssi import hankel, identify, mac, mpc, real_shape
from cre_nlp.io.records import write_records
from cre_nlp.lab.structures import PORTAL, portal

pytest.importorskip("pyoma2")

FIXTURES = Path(__file__).parent / "data" / "identified"
SENSORS = [(n, "uy") for n in (3, 5, 7, 9, 11, 13, 15)]


def cantilever():
    return Frame2D.beam(length=1.80, n_elements=15, E=2e11, A=1e-4, I=8.33e-10, rho=7800, clamp=0)


@pytest.fixture(scope="module")
def short_record():
    """200 s at 100 Hz of the cantilever (its 3 modes below 45 Hz; 500 periods of mode 1)."""
    real = cantilever()
    rec = simulate_ambient(real, SENSORS, 200.0, 100.0, damping=[0.01, 0.015, 0.02], noise=0.03, seed=3)
    return real, rec


# ------------------------------------------------------------------ pieces
def test_fft_hankel_equals_the_product_of_future_and_past_outputs():
    """Block (i, j) = R(i + j + 1): against pyOMA2's own "cov" Hankel (Yf Yp^T / N).  The two
    estimators differ only in the number of products averaged per lag (n - k here, N = n - 2 br + 1
    there), a relative difference of O(br / n) on each correlation."""
    import scipy.signal as ssig
    from pyoma2.functions import ssi

    rng = np.random.default_rng(0)  # a stationary, correlated 3-channel signal (two resonant AR(2) filters)
    e = rng.standard_normal((20000, 2))
    z = np.column_stack([ssig.lfilter([1.0], [1.0, -1.6, 0.9], e[:, 0]), ssig.lfilter([1.0], [1.0, -0.5, 0.8], e[:, 1])])
    y = z @ np.array([[1.0, 0.5, -0.3], [0.2, -1.0, 0.7]]) + 0.1 * rng.standard_normal((20000, 3))
    y -= y.mean(axis=0)
    br = 6
    H_ref, _ = ssi.build_hank(y.T, y.T, br, "cov")
    H = hankel(y, br)
    assert H.shape == H_ref.shape
    assert np.abs(H - H_ref).max() < 0.01 * np.abs(H_ref).max()


def test_real_shape_and_mpc():
    r = np.array([0.2, -0.5, 1.0, 0.7])
    z = r * np.exp(1j * 0.9) * 3.0  # a real mode, rotated and scaled
    np.testing.assert_allclose(real_shape(z), r, atol=1e-12)
    assert mpc(z) == pytest.approx(1.0, abs=1e-12)
    assert mpc(np.array([1.0, 1j, -1.0, -1j])) == pytest.approx(0.0, abs=1e-12)  # a travelling wave
    assert mac(r, -2 * r) == pytest.approx(1.0)


# ------------------------------------------------------------------ end to end, short record
def test_identify_finds_the_modes_of_a_short_record(short_record):
    real, rec = short_record
    ident = identify(rec, n_modes=3)
    f, phi = exact_modes(real, SENSORS, 3)
    assert ident.n_modes == 3
    np.testing.assert_allclose(ident.freq, f, rtol=0.005)
    for i in range(3):
        assert mac(ident.shapes[:, i], phi[:, i]) > 0.99
        assert ident.shapes[:, i].max() == pytest.approx(1.0)  # largest component +1
    np.testing.assert_allclose(ident.damping, [0.01, 0.015, 0.02], rtol=0.35)
    # the stated stds are the data's own: every frequency within 5 of its std of the truth
    assert np.all(ident.freq_std > 0) and np.all(ident.shape_std > 0)
    assert np.all(np.abs(ident.freq - f) < 5 * ident.freq_std)


def test_cli_identify_then_diagnose_end_to_end(short_record, tmp_path, capsys):
    _, rec = short_record
    rec_path, sens, out, rep = tmp_path / "rec.npz", tmp_path / "sensors.json", tmp_path / "test.json", tmp_path / "r"
    write_records(rec_path, rec)
    sens.write_text(json.dumps({"sensors": [{"channel": k + 1, "node": n, "dof": d} for k, (n, d) in
                                            enumerate(SENSORS)]}))
    assert main(["identify", str(rec_path), "--sensors", str(sens), "--n-modes", "3", "--out", str(out),
                 "--report", str(rep), "--quiet"]) == 0
    printed = capsys.readouterr().out
    assert "3 modes" in printed and "Test file written" in printed
    data = json.loads(out.read_text())
    assert data["identification"]["method"].startswith("SSI-cov")
    assert "segments" in data["identification"]["std"]["frequency"]
    assert all("damping" in m and "frequency_std" in m and "shape_std" in m for m in data["modes"])
    test = load_test(str(out))
    assert test.sensors == tuple(SENSORS) and test.n_modes == 3 and test.shape_std is not None
    for name in ("report.md", "identification.json", "stabilization.png", "auto_mac.png"):
        assert (rep / name).stat().st_size > 0
    md = (rep / "report.md").read_text()
    assert "| mode | frequency [Hz]" in md and "How each std was obtained" in md
    auto = json.loads((rep / "identification.json").read_text())["auto_mac"]
    assert np.allclose(np.diag(auto), 1.0) and max(auto[0][1], auto[1][2]) < 0.5


def test_sign_of_a_channel_is_applied(short_record, tmp_path):
    """A channel wired the other way (sign -1 in the sensors file) gives the same shapes."""
    real, rec = short_record
    flipped = Records(rec.data * np.array([1, 1, -1, 1, 1, 1, 1.0]), rec.fs, rec.channels, source="flipped")
    rec_path, sens, out = tmp_path / "rec.npz", tmp_path / "sensors.json", tmp_path / "test.json"
    write_records(rec_path, flipped)
    items = [{"channel": k + 1, "node": n, "dof": d} for k, (n, d) in enumerate(SENSORS)]
    items[2]["sign"] = -1
    sens.write_text(json.dumps({"sensors": items}))
    assert main(["identify", str(rec_path), "--sensors", str(sens), "--n-modes", "3", "--out", str(out),
                 "--quiet"]) == 0
    _, phi = exact_modes(real, SENSORS, 3)
    test = load_test(str(out))
    for i in range(3):
        assert np.sign(test.shapes[2, i] * phi[2, i]) == np.sign(test.shapes[6, i] * phi[6, i])
        assert mac(test.shapes[:, i], phi[:, i]) > 0.99


# ------------------------------------------------------------------ bad input
def _bad(argv, capsys):
    assert main([*argv, "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ")
    return err[0]


@pytest.fixture
def files(short_record, tmp_path):
    _, rec = short_record
    rec_path, sens = tmp_path / "rec.npz", tmp_path / "sensors.json"
    write_records(rec_path, rec)
    sens.write_text(json.dumps({"sensors": [{"channel": k + 1, "node": n, "dof": d} for k, (n, d) in
                                            enumerate(SENSORS)]}))
    model = tmp_path / "model.json"
    from cre_nlp.io.models import save_model

    save_model(model, cantilever())
    return rec_path, sens, model, tmp_path


def test_band_with_no_mode(files, capsys):
    rec, sens, _, tmp = files
    msg = _bad(["identify", str(rec), "--sensors", str(sens), "--band", "30", "40", "--out", str(tmp / "t.json")],
               capsys)
    assert "no stable mode between 30 and 40 Hz" in msg and "rec.npz" in msg


def test_more_modes_than_found(files, capsys):
    rec, sens, _, tmp = files
    msg = _bad(["identify", str(rec), "--sensors", str(sens), "--n-modes", "6", "--out", str(tmp / "t.json")],
               capsys)
    assert "asked for 6 modes, found 3" in msg


def test_band_above_nyquist(files, capsys):
    rec, sens, _, tmp = files
    msg = _bad(["identify", str(rec), "--sensors", str(sens), "--band", "10", "80", "--out", str(tmp / "t.json")],
               capsys)
    assert "Nyquist" in msg


def test_sensor_on_a_fixed_dof_or_missing_node(files, capsys):
    rec, _, model, tmp = files
    for node, dof, words in ((0, "uy", "fixed"), (99, "uy", "not in the model")):
        items = [{"channel": k + 1, "node": n, "dof": d} for k, (n, d) in enumerate(SENSORS)]
        items[0].update(node=node, dof=dof)
        sens = tmp / "bad_sensors.json"
        sens.write_text(json.dumps({"sensors": items}))
        msg = _bad(["identify", str(rec), "--sensors", str(sens), "--model", str(model),
                    "--out", str(tmp / "t.json")], capsys)
        assert words in msg and "bad_sensors.json" in msg


def test_fewer_channels_than_sensors(files, capsys):
    rec, _, _, tmp = files
    items = [{"node": n, "dof": "uy"} for n in range(2, 16)]  # 14 sensors, 7 channels
    sens = tmp / "many.json"
    sens.write_text(json.dumps({"sensors": items}))
    msg = _bad(["identify", str(rec), "--sensors", str(sens), "--out", str(tmp / "t.json")], capsys)
    assert "14 sensors" in msg and "7 channels" in msg


def test_record_problems(tmp_path, capsys):
    sens = tmp_path / "s.json"
    sens.write_text(json.dumps({"sensors": [{"node": 3, "dof": "uy"}, {"node": 5, "dof": "uy"}]}))
    t = np.arange(2000) / 100.0
    y = np.column_stack([np.sin(t), np.cos(3 * t)])
    y[500, 1] = np.nan
    np.save(tmp_path / "nan.npy", y)
    msg = _bad(["identify", str(tmp_path / "nan.npy"), "--fs", "100", "--sensors", str(sens),
                "--out", str(tmp_path / "t.json")], capsys)
    assert "nan.npy" in msg and "NaN" in msg
    np.save(tmp_path / "ok.npy", np.column_stack([np.sin(t), np.cos(3 * t)]))
    msg = _bad(["identify", str(tmp_path / "ok.npy"), "--sensors", str(sens), "--out", str(tmp_path / "t.json")],
               capsys)
    assert "sampling rate" in msg and "ok.npy" in msg
    (tmp_path / "ragged.csv").write_text("a,b\n" + "".join(f"{v:.4f},{w:.4f}\n" for v, w in y[:100]) + "1.0\n")
    msg = _bad(["identify", str(tmp_path / "ragged.csv"), "--fs", "100", "--sensors", str(sens),
                "--out", str(tmp_path / "t.json")], capsys)
    assert "ragged.csv" in msg


def test_missing_extra_names_its_install(short_record, monkeypatch):
    _, rec = short_record
    monkeypatch.setitem(sys.modules, "pyoma2", None)
    monkeypatch.setitem(sys.modules, "pyoma2.functions", None)
    with pytest.raises(InputError, match=r"pip install 'cre_nlp\[oma\]'"):
        identify(rec, n_modes=3)


# ------------------------------------------------------------------ identified fixtures -> diagnosis
def _fixture(name):
    return load_test(str(FIXTURES / f"{name}.json"))


@pytest.mark.parametrize("name", ["cantilever_exact", "cantilever_I8x2", "portal_exact", "portal_joint",
                                  "portal_exact_seed1",
                                  "cantilever-frf_exact", "cantilever-frf_I8x2"])
def test_identified_fixture_loads_with_its_identification(name):
    test = _fixture(name)
    data = json.loads((FIXTURES / f"{name}.json").read_text())
    assert test.freq_std is not None and test.shape_std is not None
    ident = data["identification"]
    if "frf" in name:
        assert ident["method"].startswith("LSCF") and ident["settings"]["bootstrap_draws"] == 20
        assert "4 other analysis bands" in ident["std"]["summary"] and test.segments is None
    else:
        assert ident["method"].startswith("SSI-cov") and ident["settings"]["segments"] == 16
        # each mode found in most of the 16 record parts, their scatter kept for the noise test
        assert test.segments[0].shape == (16, test.n_modes)
        assert np.all(np.isfinite(test.segments[0]).sum(axis=0) >= 12)
    assert all(0.005 < m["damping"] < 0.03 and m["mpc"] > 0.99 for m in data["modes"])


@pytest.mark.parametrize("variant", ["exact", "I8x2"])
def test_identified_frf_cantilever_diagnosis(variant):
    """FRFs of an impact test (modes 2-5), the std as stated: the exact model adequate and
    I_8 x 2 found alone within 1 % (the study's 10 seeds: 1.999-2.015; the Cramer-Rao std
    of the factor is 0.1 %, the values scatter up to 0.75 % as the shape std are still a
    little optimistic, errors of 1.06-1.19 std rms).  The stated shape std include the largest change of the
    fit over 4 other bands (the fit's form error); with the bootstrap of the noise alone
    they were 3-4 times optimistic and the exact model's verdict was "noise statement
    optimistic" (studies/results/README.md)."""
    test = _fixture(f"cantilever-frf_{variant}")
    dg = diagnose(cantilever(), test)
    if variant == "exact":
        assert dg.verdict == "adequate", dg.verdict_text
    else:
        assert dg.verdict == "parameter error", dg.verdict_text
        (h,) = dg.accepted
        assert h.location == {"element": 8, "type": "I"} and h.value == pytest.approx(2.0, rel=0.01)


def test_identified_exact_cantilever_is_adequate():
    dg = diagnose(cantilever(), _fixture("cantilever_exact"), draws=0)
    assert dg.verdict == "adequate", dg.verdict_text
    assert dg.findings() == []


def test_identified_cantilever_finds_element_8():
    """I of element 8 doubled.  Tolerance 3.5 %: the Cramer-Rao std of the factor for this
    fixture's stated stds (frequencies and shapes, I_8 alone free) is 0.014; the
    maximum-likelihood values of the study's 10 seeds have about that RMSE (0.7 %,
    1.982-2.022, studies/results/README.md); 3.5 % is 5 Cramer-Rao stds."""
    dg = diagnose(cantilever(), _fixture("cantilever_I8x2"), draws=0)
    assert dg.verdict == "parameter error", dg.verdict_text
    (h,) = dg.accepted
    assert h.kind == "element" and h.location == {"element": 8, "type": "I"}
    assert h.value == pytest.approx(2.0, rel=0.035)


def test_identified_exact_portal_is_adequate():
    dg = diagnose(portal(), _fixture("portal_exact"), draws=0)
    assert dg.verdict == "adequate", dg.verdict_text


def test_identified_errors_are_drawn_with_their_correlations():
    """The exact portal of seed 1 (``portal_exact_seed1.json``, from the records study): its
    identified shapes err mostly along a few directions (close modes 3 and 4, 5.6 % apart,
    exchange a little of their shapes), which the per-component std cannot tell.  Drawn
    independently per component, that noise gives a likelihood ratio beyond every draw to a
    change of element 2's A (19.6, where 199 draws at level 0.01 stay below 13.5) and the
    exact model is "corrected"; drawn from the 16 record parts' scatter
    (``TestData.segments``), it is adequate (p = 0.33).  Level 0.05 (39 draws) keeps this
    short."""
    test = _fixture("portal_exact_seed1")
    assert test.segments is not None and test.segments[0].shape == (16, 6)
    dg = diagnose(portal(), test, level=0.05)
    assert dg.verdict == "adequate", dg.verdict_text
    assert "16 record parts" in dg.to_dict()["noise"]["draws"]
    independent = TestData(test.sensors, test.freq, test.shapes, test.freq_std, test.shape_std, source=test.source)
    wrong = diagnose(portal(), independent, level=0.05)
    assert wrong.verdict != "adequate" and wrong.accepted, wrong.verdict_text


def test_identified_portal_finds_the_joint():
    """Joint at node 6 with k = 5 EI / L_beam; tolerance 10 %: a joint's stiffness is less well
    determined than an element factor (the frequencies move with k / (k + 4 EI / L)); the
    study's 10 seeds gave it within 1.2 %."""
    dg = diagnose(portal(), _fixture("portal_joint"), draws=0)
    assert dg.verdict == "model-form error", dg.verdict_text
    (h,) = dg.accepted
    assert h.kind == "hinge_spring" and h.location.get("node") == 6
    assert h.value == pytest.approx(5 * PORTAL["E"] * PORTAL["I"] / PORTAL["span"], rel=0.10)


# ------------------------------------------------------------------ UFF: the file's own locations; FRFs
def test_uff_time_records_use_their_own_locations(short_record, tmp_path):
    """No sensors file: the nodes and directions of the UFF 58 records map the channels."""
    real, rec = short_record
    path, out = tmp_path / "rec.uff", tmp_path / "test.json"
    write_records(path, rec)
    assert main(["identify", str(path), "--n-modes", "3", "--out", str(out), "--quiet"]) == 0
    test = load_test(str(out))
    assert test.sensors == tuple(SENSORS)
    f, _ = exact_modes(real, SENSORS, 3)
    np.testing.assert_allclose(test.freq, f, rtol=0.005)


def test_frf_records_identified_by_lscf_with_bootstrap_stds(tmp_path):
    """An impact test's FRFs (UFF 58, function type 4): I of element 8 doubled, 2 % noise; the
    modes in 10-160 Hz within 0.5 % and MAC > 0.99, and the diagnosis finds element 8."""
    pytest.importorskip("sdypy.EMA")
    from cre_nlp.data.simulate import simulate_frf

    real = cantilever().with_factors({(8, "I"): 2.0})
    rec = simulate_frf(real, SENSORS, (15, "uy"), np.arange(0.0, 200.0, 0.05), noise=0.02, seed=1)
    path, out = tmp_path / "frf.uff", tmp_path / "test.json"
    write_records(path, rec)
    assert main(["identify", str(path), "--band", "10", "160", "--out", str(out), "--quiet"]) == 0
    data = json.loads(out.read_text())
    assert data["identification"]["method"].startswith("LSCF")
    assert "bootstrap" in data["identification"]["std"]["frequency"]
    test = load_test(str(out))
    f, phi = exact_modes(real, SENSORS, 5)
    np.testing.assert_allclose(test.freq, f[1:], rtol=0.005)
    assert all(mac(test.shapes[:, i], phi[:, i + 1]) > 0.99 for i in range(4))
    dg = diagnose(cantilever(), test, draws=0)
    (h,) = dg.accepted
    assert h.location == {"element": 8, "type": "I"} and h.value == pytest.approx(2.0, rel=0.05)


def test_missing_frf_extra_names_its_install(tmp_path, monkeypatch, capsys):
    pytest.importorskip("sdypy.EMA")
    from cre_nlp.data.simulate import simulate_frf

    rec = simulate_frf(cantilever(), SENSORS, (15, "uy"), np.arange(0.0, 200.0, 0.05), seed=1)
    path = tmp_path / "frf.uff"
    write_records(path, rec)
    monkeypatch.setitem(sys.modules, "sdypy", None)
    monkeypatch.setitem(sys.modules, "sdypy.EMA", None)
    msg = _bad(["identify", str(path), "--out", str(tmp_path / "t.json")], capsys)
    assert "pip install 'cre_nlp[frf]'" in msg and "frf.uff" in msg


def test_missing_oma_extra_from_the_command_line(files, monkeypatch, capsys):
    rec, sens, _, tmp = files
    monkeypatch.setitem(sys.modules, "pyoma2", None)
    monkeypatch.setitem(sys.modules, "pyoma2.functions", None)
    msg = _bad(["identify", str(rec), "--sensors", str(sens), "--out", str(tmp / "t.json")], capsys)
    assert "pip install 'cre_nlp[oma]'" in msg
