"""Vibration records and sensors files (cre_nlp.io.records): round trips, the time axis, one-line errors,
the channel-to-DOF map and its check against the model."""
import importlib.util
import json
import sys

import numpy as np
import pytest

from cre_nlp import Frame2D, InputError
from cre_nlp.identify.records import Records
from cre_nlp.io.record_checks import MIN_SAMPLES
from cre_nlp.io.records import read_records, write_records
from cre_nlp.io.sensors import check_against_model, read_sensors, sensors_from_records

FS = 256.0
N = 300
NAMES = ("A1", "A2", "B")
LOCS = ((3, "uy", 1), (5, "ux", -1), (2, "rz", 1))


def signals(n=N, m=3, seed=0):
    return np.random.default_rng(seed).standard_normal((n, m))


@pytest.fixture
def rec():
    return Records(signals(), FS, NAMES, locations=LOCS, source="made")


@pytest.fixture
def beam():
    """Nodes 0..4 along x, node 0 clamped (its ux, uy, rz fixed)."""
    return Frame2D.beam(1.0, 4, E=2e11, A=1e-4, I=8.33e-10, rho=7800.0, clamp=0).parametric()


def write_text(path, text):
    path.write_text(text, encoding="utf-8")
    return path


def csv_text(data, names=None, t=None, delim=","):
    rows = []
    if names is not None:
        rows.append(delim.join((["t"] if t is not None else []) + list(names)))
    for i, row in enumerate(data):
        vals = ([repr(float(t[i]))] if t is not None else []) + [repr(float(v)) for v in row]
        rows.append(delim.join(vals))
    return "\n".join(rows) + "\n"


def sensors_file(path, items):
    path.write_text(json.dumps({"sensors": items}), encoding="utf-8")
    return path


# --------------------------------------------------------------------------
# Round trips
# --------------------------------------------------------------------------
@pytest.mark.parametrize("ext", [".csv", ".txt", ".npz"])
def test_round_trip_csv_npz_exact(tmp_path, rec, ext):
    path = write_records(tmp_path / f"rec{ext}", rec)
    back = read_records(path)
    assert back.fs == FS
    assert back.channels == NAMES
    assert back.kind == "time"
    assert back.source == f"rec{ext}"
    np.testing.assert_array_equal(back.data, rec.data)  # full precision
    assert back.data.shape == (N, 3)


def test_round_trip_keeps_start_time(tmp_path):
    r = Records(signals(), 1000.0, NAMES, t0=12.5)
    for ext in (".csv", ".npz"):
        back = read_records(write_records(tmp_path / f"late{ext}", r))
        assert back.t0 == pytest.approx(12.5, abs=1e-12)
        assert back.fs == pytest.approx(1000.0, rel=1e-9)
        np.testing.assert_array_equal(back.data, r.data)


def test_round_trip_npy_needs_fs(tmp_path, rec):
    path = write_records(tmp_path / "rec.npy", rec)
    back = read_records(path, fs=FS)
    np.testing.assert_array_equal(back.data, rec.data)
    assert back.channels == ("1", "2", "3")
    assert back.fs == FS
    with pytest.raises(InputError, match=r"^rec\.npy: no sampling rate: give --fs HZ$"):
        read_records(path)


def test_round_trip_uff_with_locations(tmp_path, rec):
    pytest.importorskip("pyuff")
    path = write_records(tmp_path / "rec.uff", rec)
    back = read_records(path)
    # data in pyuff's 4E20.12: 13 significant digits
    np.testing.assert_allclose(back.data, rec.data, rtol=0, atol=1e-11 * np.abs(rec.data).max())
    assert back.fs == pytest.approx(FS, rel=5e-6)  # the step in E13.5
    assert back.channels == NAMES  # ID line 1
    assert back.locations == LOCS
    assert back.kind == "time"
    # a given fs within the file's precision is accepted and used
    assert read_records(path, fs=FS).fs == FS


def test_round_trip_uff_frf(tmp_path):
    pytest.importorskip("pyuff")
    freq = np.linspace(0.0, 100.0, 201)
    h = 1.0 / (40.0**2 - freq[:, None] ** 2 + 2j * 0.02 * 40.0 * freq[:, None]) * np.array([1.0, -0.5])
    r = Records(h, None, ("p1", "p2"), locations=((1, "uy", 1), (2, "uy", 1)), kind="frf", freq=freq,
                references=((1, "uy", 1), (1, "uy", 1)))
    back = read_records(write_records(tmp_path / "frf.unv", r))
    assert back.kind == "frf" and back.fs is None
    np.testing.assert_allclose(back.data, h, rtol=1e-11)
    np.testing.assert_allclose(back.freq, freq, rtol=0, atol=1e-4)
    assert back.references == ((1, "uy", 1), (1, "uy", 1))
    assert back.locations == ((1, "uy", 1), (2, "uy", 1))
    with pytest.raises(InputError, match=r"frf\.unv: holds FRFs .*--fs.* does not apply"):
        read_records(tmp_path / "frf.unv", fs=100.0)


# --------------------------------------------------------------------------
# The time axis and the CSV dialects
# --------------------------------------------------------------------------
def test_fs_from_time_column(tmp_path):
    d = signals(n=200, m=2)
    t = 3.0 + np.arange(200) / 500.0
    text = csv_text(d, names=["x", "y"], t=t).replace("t,x,y", "Time,x,y")
    back = read_records(write_text(tmp_path / "log.csv", text))
    assert back.fs == pytest.approx(500.0, rel=1e-12)
    assert back.t0 == 3.0
    assert back.channels == ("x", "y")  # the time column is no channel
    np.testing.assert_array_equal(back.data, d)
    # a given fs that agrees is used
    assert read_records(tmp_path / "log.csv", fs=500.0).fs == 500.0


def test_csv_semicolon_decimal_comma_and_blanks(tmp_path):
    d = np.round(signals(n=100, m=2), 3)
    t = np.arange(100) / 10.0
    semi = csv_text(d, names=["a", "b"], t=t, delim=";").replace(".", ",")
    back = read_records(write_text(tmp_path / "semi.csv", "# logger export\n" + semi))
    np.testing.assert_allclose(back.data, d, rtol=1e-15)
    assert back.fs == pytest.approx(10.0)
    blank = csv_text(d, names=["a", "b"], t=t, delim="   ")
    back = read_records(write_text(tmp_path / "cols.txt", blank))
    np.testing.assert_array_equal(back.data, d)
    assert back.channels == ("a", "b")


def test_csv_without_header(tmp_path):
    d = signals(n=100, m=3)
    path = write_text(tmp_path / "raw.csv", csv_text(d))
    back = read_records(path, fs=50)
    assert back.channels == ("1", "2", "3")
    assert back.fs == 50.0
    np.testing.assert_array_equal(back.data, d)
    with pytest.raises(InputError, match=r"^raw\.csv: no sampling rate: give --fs HZ or a time column \(t, time\)$"):
        read_records(path)


def test_npz_per_channel_arrays_in_file_order(tmp_path):
    d = signals(n=128, m=3)
    path = tmp_path / "ch.npz"
    np.savez(path, zeta=d[:, 0], alpha=d[:, 1], mid=d[:, 2], t=np.arange(128) / 64.0)
    back = read_records(path)
    assert back.channels == ("zeta", "alpha", "mid")
    assert back.fs == pytest.approx(64.0)
    np.testing.assert_array_equal(back.data, d)
    np.savez(path, data=d, fs=np.float64(64.0))
    back = read_records(path)
    assert back.channels == ("1", "2", "3") and back.fs == 64.0


# --------------------------------------------------------------------------
# Errors: one line naming the file, the item and the problem
# --------------------------------------------------------------------------
def test_missing_file_and_unknown_extension(tmp_path):
    with pytest.raises(InputError, match=r"^nope\.csv: file not found"):
        read_records(tmp_path / "nope.csv")
    with pytest.raises(InputError, match=r"^rec\.dat: unknown extension '\.dat': records are read from "
                                         r"\.uff, \.unv, \.csv, \.txt, \.npy, \.npz"):
        read_records(write_text(tmp_path / "rec.dat", "1\n"))
    with pytest.raises(InputError, match=r"^empty\.csv: the file is empty$"):
        read_records(write_text(tmp_path / "empty.csv", "\n"))


def test_nan_and_inf_named_by_channel_sample_and_time(tmp_path):
    d = signals(n=100, m=2)
    d[40, 1] = np.nan
    t = np.arange(100) / 100.0
    path = write_text(tmp_path / "gap.csv", csv_text(d, names=["a", "b"], t=t))
    with pytest.raises(InputError, match=r"^gap\.csv: channel 'b': sample index 40 \(t = 0\.4 s, line 42\) is NaN"):
        read_records(path)
    d[40, 1] = 0.0
    d[7, 0] = -np.inf
    np.savez(tmp_path / "inf.npz", data=d, fs=np.float64(100.0))
    with pytest.raises(InputError, match=r"^inf\.npz: channel '1': sample index 7 \(t = 0\.07 s\) is -inf"):
        read_records(tmp_path / "inf.npz")


def test_channels_of_different_lengths(tmp_path):
    np.savez(tmp_path / "len.npz", left=np.ones(100) * np.arange(100), right=np.arange(99.0), fs=np.float64(10))
    with pytest.raises(InputError, match=r"^len\.npz: channels of different lengths: 'left' has 100 samples, "
                                         r"'right' has 99"):
        read_records(tmp_path / "len.npz")


@pytest.mark.parametrize("fs, shown", [(0, "0.0"), (-5.0, "-5.0"), (float("nan"), "nan"), (float("inf"), "inf")])
def test_fs_must_be_finite_positive(tmp_path, fs, shown):
    path = tmp_path / "rec.npy"
    np.save(path, signals())
    with pytest.raises(InputError, match=rf"^rec\.npy: the sampling rate fs must be a finite number > 0 Hz, got {shown}"):
        read_records(path, fs=fs)


def test_fs_in_npz_must_be_positive(tmp_path):
    np.savez(tmp_path / "neg.npz", data=signals(), fs=np.float64(-1.0))
    with pytest.raises(InputError, match=r"^neg\.npz: its array 'fs' gives a sampling rate of -1\.0 Hz; it must be "
                                         r"finite and > 0"):
        read_records(tmp_path / "neg.npz")


def test_given_fs_disagrees_with_the_file(tmp_path):
    t = np.arange(100) / 200.0
    path = write_text(tmp_path / "both.csv", csv_text(signals(n=100, m=1), names=["a"], t=t))
    with pytest.raises(InputError, match=r"^both\.csv: --fs 100 Hz disagrees with the time column, which gives 200 Hz"):
        read_records(path, fs=100)
    np.savez(tmp_path / "both.npz", data=signals(), fs=np.float64(200.0))
    with pytest.raises(InputError, match=r"^both\.npz: --fs 200\.001 Hz disagrees with its array 'fs'"):
        read_records(tmp_path / "both.npz", fs=200.001)


def test_time_column_not_uniform_names_the_line(tmp_path):
    t = np.arange(100) / 100.0
    t[60:] += 0.01  # a sample missing after line 61
    path = write_text(tmp_path / "drop.csv", csv_text(signals(n=100, m=1), names=["a"], t=t))
    with pytest.raises(InputError, match=r"^drop\.csv: the time column 't' is not uniform: the step from line 61 to "
                                         r"line 62 is 0\.02 s.*missing samples"):
        read_records(path)
    t = np.arange(100) / 100.0
    t[30] = t[29]
    path = write_text(tmp_path / "back.csv", csv_text(signals(n=100, m=1), names=["a"], t=t))
    with pytest.raises(InputError, match=r"^back\.csv: the time column 't' does not increase: line 32"):
        read_records(path)


def test_too_few_samples(tmp_path):
    path = tmp_path / "short.npz"
    np.savez(path, data=signals(n=MIN_SAMPLES - 1, m=2), fs=np.float64(10.0))
    with pytest.raises(InputError, match=rf"^short\.npz: {MIN_SAMPLES - 1} samples per channel; at least "
                                         rf"{MIN_SAMPLES} are needed$"):
        read_records(path)


def test_constant_channel(tmp_path):
    d = signals()
    d[:, 1] = 0.25
    np.save(tmp_path / "dead.npy", d)
    with pytest.raises(InputError, match=r"^dead\.npy: channel '2' is constant \(every sample is 0\.25\): a dead "
                                         r"or disconnected sensor"):
        read_records(tmp_path / "dead.npy", fs=FS)


def test_transposed_array(tmp_path):
    np.save(tmp_path / "wide.npy", signals().T)
    with pytest.raises(InputError, match=r"^wide\.npy: 3 rows \(samples\) and 300 columns \(channels\): more "
                                         r"channels than samples; is the array transposed\?"):
        read_records(tmp_path / "wide.npy", fs=FS)
    np.save(tmp_path / "flat.npy", signals()[:, 0])
    with pytest.raises(InputError, match=r"^flat\.npy: the array has shape \(300,\): it must be 2-D"):
        read_records(tmp_path / "flat.npy", fs=FS)


def test_duplicate_channel_names(tmp_path):
    path = write_text(tmp_path / "dup.csv", csv_text(signals(), names=["a", "b", "a"], t=np.arange(N) / FS))
    with pytest.raises(InputError, match=r"^dup\.csv: channel name 'a' appears twice \(channels 1 and 3\)"):
        read_records(path)


def test_csv_cells_named_by_line_and_column(tmp_path):
    text = csv_text(signals(), names=["a", "b", "c"], t=np.arange(N) / FS).splitlines()
    text[10] = text[10].rsplit(",", 1)[0] + ",oops"
    with pytest.raises(InputError, match=r"^cell\.csv: line 11, column 'c': 'oops' is not a number$"):
        read_records(write_text(tmp_path / "cell.csv", "\n".join(text)))
    text[10] = text[10].rsplit(",", 1)[0]
    with pytest.raises(InputError, match=r"^row\.csv: line 11 has 3 values where the header has 4 columns$"):
        read_records(write_text(tmp_path / "row.csv", "\n".join(text)))


def test_library_failures_become_one_line_errors(tmp_path):
    write_text(tmp_path / "junk.npy", "not numpy at all\n")
    with pytest.raises(InputError, match=r"^junk\.npy: not a readable NumPy \.npy file: ") as exc:
        read_records(tmp_path / "junk.npy", fs=FS)
    assert "\n" not in str(exc.value)
    write_text(tmp_path / "junk.npz", "not a zip\n")
    with pytest.raises(InputError, match=r"^junk\.npz: not a readable NumPy \.npz file: "):
        read_records(tmp_path / "junk.npz")
    np.save(tmp_path / "obj.npy", np.array([{"a": 1}], dtype=object))
    with pytest.raises(InputError, match=r"^obj\.npy: not a readable NumPy \.npy file: .*allow_pickle=False"):
        read_records(tmp_path / "obj.npy", fs=FS)
    np.save(tmp_path / "cplx.npy", signals() + 1j)
    with pytest.raises(InputError, match=r"^cplx\.npy: the array holds complex values; it must hold real numbers$"):
        read_records(tmp_path / "cplx.npy", fs=FS)


# --------------------------------------------------------------------------
# UFF errors
# --------------------------------------------------------------------------
def ds58(node, direction, data, dt=1 / FS, func_type=1, name="NONE"):
    return {"type": 58, "func_type": func_type, "id1": name, "rsp_node": node, "rsp_dir": direction,
            "ref_node": 0, "ref_dir": 0, "rsp_ent_name": "NONE", "ref_ent_name": "NONE", "abscissa_spacing": 1,
            "abscissa_spec_data_type": 17, "ordinate_spec_data_type": 0, "orddenom_spec_data_type": 0,
            "z_axis_spec_data_type": 0, "data": np.asarray(data), "x": np.arange(len(data)) * dt}


def write_uff(path, sets):
    pyuff = pytest.importorskip("pyuff")
    pyuff.UFF(str(path)).write_sets(sets, mode="overwrite")
    return path


def test_uff_names_from_node_and_direction(tmp_path):
    d = signals()
    path = write_uff(tmp_path / "nodes.uff", [ds58(3, 2, d[:, 0]), ds58(5, -1, d[:, 1]), ds58(9, 0, d[:, 2])])
    back = read_records(path)
    assert back.channels == ("3uy", "5-ux", "3")  # the scalar channel: its number
    assert back.locations == ((3, "uy", 1), (5, "ux", -1), None)
    sm = sensors_from_records(back)
    assert sm.sensors == ((3, "uy"), (5, "ux"))
    np.testing.assert_array_equal(sm.signs, [1.0, -1.0])  # negative direction: sign -1
    np.testing.assert_array_equal(sm.channels, [0, 1])
    assert sm.unused == ("3",)
    np.testing.assert_allclose(sm.take(back.data), d[:, :2] * [1.0, -1.0], rtol=1e-11)


def test_uff_channel_checks(tmp_path):
    d = signals()
    path = write_uff(tmp_path / "len.uff", [ds58(3, 2, d[:, 0]), ds58(4, 2, d[:200, 1])])
    with pytest.raises(InputError, match=r"^len\.uff: channels of different lengths: '3uy' has 300 samples, "
                                         r"'4uy' has 200"):
        read_records(path)
    path = write_uff(tmp_path / "dt.uff", [ds58(3, 2, d[:, 0]), ds58(4, 2, d[:, 1], dt=1 / 512)])
    with pytest.raises(InputError, match=r"^dt\.uff: channel '4uy' has a time step of 0\.00195312 s but channel "
                                         r"'3uy' has 0\.00390625 s"):
        read_records(path)
    path = write_uff(tmp_path / "fs.uff", [ds58(3, 2, d[:, 0])])
    with pytest.raises(InputError, match=r"^fs\.uff: --fs 250 Hz disagrees with the file's time step"):
        read_records(path, fs=250)
    path = write_uff(tmp_path / "mix.uff", [ds58(3, 2, d[:, 0]), ds58(4, 2, d[:, 1] + 0j, func_type=4)])
    with pytest.raises(InputError, match=r"^mix\.uff: mixes time responses \(function type 1: dataset 58 record 1\) "
                                         r"and FRFs \(function type 4: record 2\)"):
        read_records(path)
    path = write_uff(tmp_path / "psd.uff", [ds58(3, 2, d[:, 0], func_type=9)])
    with pytest.raises(InputError, match=r"^psd\.uff: dataset 58 record 1 \(line 1\): function type 9 \(PSD\) "
                                         r"cannot be read"):
        read_records(path)
    lines = write_uff(tmp_path / "nan.uff", [ds58(3, 2, d[:, 0]), ds58(4, 2, d[:, 1])]).read_text().splitlines()
    lines[14] = lines[14][:20] + f"{'nan':>20}" + lines[14][40:]  # sample 5 of the first channel (4 per line)
    write_text(tmp_path / "nan.uff", "\n".join(lines) + "\n")  # (pyuff itself writes NaN as 0)
    with pytest.raises(InputError, match=r"^nan\.uff: channel '3uy': sample index 5 \(t = 0\.0195312 s\) is NaN"):
        read_records(tmp_path / "nan.uff")
    path = write_uff(tmp_path / "dup.uff", [ds58(3, 2, d[:, 0], name="acc"), ds58(4, 2, d[:, 1], name="acc")])
    assert read_records(path).channels == ("3uy", "4uy")  # ID lines not distinct: node and direction


def test_uff_without_dataset_58_or_truncated(tmp_path):
    pytest.importorskip("pyuff")
    nodes = {"type": 15, "node_nums": np.array([1, 2]), "def_cs": np.zeros(2, int), "disp_cs": np.zeros(2, int),
             "color": np.zeros(2, int), "x": np.zeros(2), "y": np.zeros(2), "z": np.zeros(2)}
    path = write_uff(tmp_path / "geo.uff", [nodes])
    with pytest.raises(InputError, match=r"^geo\.uff: no dataset 58 .* it holds dataset 15$"):
        read_records(path)
    good = write_uff(tmp_path / "good.uff", [ds58(3, 2, signals()[:, 0])])
    lines = good.read_text().splitlines(keepends=True)
    write_text(tmp_path / "cut.uff", "".join(lines[:40]))
    with pytest.raises(InputError, match=r"^cut\.uff: .*file truncated\?"):
        read_records(tmp_path / "cut.uff")
    lines = good.read_text().splitlines(keepends=True)
    write_text(tmp_path / "short.uff", "".join(lines[:40] + lines[-1:]))  # values lost, -1 kept
    with pytest.raises(InputError, match=r"^short\.uff: dataset 58 record 1 \(line 1\): 108 values where its header "
                                         r"says 300 \(record cut short\?\)"):
        read_records(tmp_path / "short.uff")


def test_uff_without_pyuff(tmp_path, monkeypatch):
    path = write_text(tmp_path / "rec.uff", "    -1\n    58\n    -1\n")
    monkeypatch.setitem(sys.modules, "pyuff", None)  # import pyuff now fails
    with pytest.raises(InputError, match=r"^rec\.uff: reading or writing UFF files needs pyuff: pip install "):
        read_records(path)


def test_write_refuses_what_it_cannot_read_back(tmp_path, rec):
    with pytest.raises(InputError, match=r"^bad\.csv: channel name 'a,b' holds a delimiter"):
        write_records(tmp_path / "bad.csv", Records(signals(m=2), FS, ("a,b", "c")))
    with pytest.raises(InputError, match=r"^bad\.csv: channel name 'time' is a time column's name"):
        write_records(tmp_path / "bad.csv", Records(signals(m=2), FS, ("time", "c")))
    if importlib.util.find_spec("pyuff"):
        d = signals(m=2)
        d[3, 1] = np.nan
        with pytest.raises(InputError, match=r"^bad\.uff: channel 'c': value 3 is nan; UFF files .* cannot hold NaN"):
            write_records(tmp_path / "bad.uff", Records(d, FS, ("b", "c")))
        assert not (tmp_path / "bad.uff").exists()
    with pytest.raises(InputError, match=r"^bad\.npz: FRFs can be written to \.uff / \.unv files only"):
        write_records(tmp_path / "bad.npz", Records(signals(m=2) + 0j, None, ("a", "b"), kind="frf",
                                                    freq=np.arange(N, dtype=float)))


# --------------------------------------------------------------------------
# Sensors files
# --------------------------------------------------------------------------
def test_sensors_by_name_number_and_sign(tmp_path, rec):
    path = sensors_file(tmp_path / "s.json", [{"channel": "B", "node": 3, "dof": "uy"},
                                              {"channel": 1, "node": 4, "dof": "ux", "sign": -1}])
    sm = read_sensors(path, rec)
    np.testing.assert_array_equal(sm.channels, [2, 0])
    assert sm.sensors == ((3, "uy"), (4, "ux"))
    np.testing.assert_array_equal(sm.signs, [1.0, -1.0])
    assert sm.source == "s.json"
    assert sm.names == ("B", "A1")
    assert sm.unused == ("A2",)
    np.testing.assert_array_equal(sm.take(rec.data), np.column_stack([rec.data[:, 2], -rec.data[:, 0]]))


def test_sensors_in_channel_order(tmp_path, rec):
    path = sensors_file(tmp_path / "s.json", [{"node": 1, "dof": "uy"}, {"node": 2, "dof": "dof"}])
    sm = read_sensors(path, rec)
    np.testing.assert_array_equal(sm.channels, [0, 1])
    assert sm.sensors == ((1, "uy"), (2, "dof"))  # a matrix model's numbered DOF
    assert sm.unused == ("B",)
    many = [{"node": n, "dof": "uy"} for n in range(1, 8)]
    with pytest.raises(InputError, match=r"^s7\.json: 7 sensors but made has 3 channels"):
        read_sensors(sensors_file(tmp_path / "s7.json", many), rec)


@pytest.mark.parametrize("items, message", [
    ([{"channel": "Z9", "node": 1, "dof": "uy"}],
     r"^bad\.json: sensor 1: unknown channel 'Z9' in made; known: A1, A2, B$"),
    ([{"channel": 4, "node": 1, "dof": "uy"}],
     r"^bad\.json: sensor 1: channel 4 is out of range: made has 3 channels \(1 to 3\)$"),
    ([{"channel": 0, "node": 1, "dof": "uy"}],
     r"^bad\.json: sensor 1: channel 0 is out of range"),
    ([{"channel": "A1", "node": 1, "dof": "uy"}, {"channel": 1, "node": 2, "dof": "uy"}],
     r"^bad\.json: sensor 2: channel 'A1' is also sensor 1"),
    ([{"channel": "A1", "node": 1, "dof": "uy"}, {"channel": "B", "node": 1, "dof": "uy"}],
     r"^bad\.json: sensor 2: node 1 uy is listed twice \(also sensor 1\)$"),
    ([{"channel": "A1", "node": 1, "dof": "uy", "sign": 2}],
     r"^bad\.json: sensor 1: sign must be 1 or -1, got 2$"),
    ([{"channel": "A1", "node": 1, "dof": "uy", "sign": True}],
     r"^bad\.json: sensor 1: sign must be 1 or -1, got true$"),
    ([{"channel": "A1", "node": 1, "dof": "uw"}],
     r"^bad\.json: sensor 1 \(node 1\): unknown dof 'uw'; choose from ux, uy, uz, rx, ry, rz, dof$"),
    ([{"channel": 1.5, "node": 1, "dof": "uy"}],
     r"^bad\.json: sensor 1: channel must be a channel name \(string\) or a 1-based channel number"),
    ([{"channel": "A1", "node": 1, "dof": "uy"}, {"node": 2, "dof": "uy"}],
     r"^bad\.json: sensor 2: has no \"channel\" but sensor 1 has one"),
])
def test_sensors_file_errors(tmp_path, rec, items, message):
    with pytest.raises(InputError, match=message):
        read_sensors(sensors_file(tmp_path / "bad.json", items), rec)


def test_unknown_channel_lists_known_names_truncated(tmp_path):
    names = tuple(f"c{k}" for k in range(20))
    r = Records(signals(m=20), FS, names, source="wide.csv")
    with pytest.raises(InputError, match=r"known: c0, c1, .*, c11, \.\.\. \(20 in all\)$"):
        read_sensors(sensors_file(tmp_path / "s.json", [{"channel": "x", "node": 1, "dof": "uy"}]), r)


def test_no_locations_needs_a_sensors_file(rec):
    with pytest.raises(InputError, match=r"^plain\.csv: the records give no sensor locations .*give --sensors FILE$"):
        sensors_from_records(Records(signals(), FS, NAMES, source="plain.csv"))
    twice = Records(signals(), FS, NAMES, locations=((3, "uy", 1), (3, "uy", -1), None), source="two.uff")
    with pytest.raises(InputError, match=r"^two\.uff: channels 'A1' and 'A2' both measure node 3 uy"):
        sensors_from_records(twice)


# --------------------------------------------------------------------------
# Against the model
# --------------------------------------------------------------------------
def test_check_against_model(tmp_path, rec, beam):
    path = sensors_file(tmp_path / "s.json", [{"channel": "A2", "node": 4, "dof": "uy"},
                                              {"channel": "B", "node": 2, "dof": "rz", "sign": -1}])
    sm = read_sensors(path, rec)
    idx = check_against_model(sm, beam)
    np.testing.assert_array_equal(idx, beam.sensor_index([(4, "uy"), (2, "rz")]))
    assert beam.dof_labels[idx[0]] == (4, "uy")


@pytest.mark.parametrize("sensor, message", [
    ({"node": 9, "dof": "uy"}, r"^s\.json: sensor 2 \(channel 'A2'\): node 9 is not in the model$"),
    ({"node": 0, "dof": "uy"}, r"^s\.json: sensor 2 \(channel 'A2', node 0, uy\) is on a DOF fixed by a support$"),
    ({"node": 3, "dof": "uz"}, r"^s\.json: sensor 2 \(channel 'A2', node 3, uz\): the model is a plane frame"),
])
def test_check_against_model_names_file_and_channel(tmp_path, rec, beam, sensor, message):
    items = [{"channel": "A1", "node": 4, "dof": "uy"}, {"channel": "A2", **sensor}]
    sm = read_sensors(sensors_file(tmp_path / "s.json", items), rec)
    with pytest.raises(InputError, match=message):
        check_against_model(sm, beam)


def test_uff_locations_against_the_model(tmp_path, beam):
    d = signals()
    path = write_uff(tmp_path / "field.uff", [ds58(3, 2, d[:, 0]), ds58(0, -2, d[:, 1])])
    sm = sensors_from_records(read_records(path))
    assert sm.source == "field.uff"
    with pytest.raises(InputError, match=r"^field\.uff: sensor 2 \(channel '0-uy', node 0, uy\) is on a DOF fixed "
                                         r"by a support$"):
        check_against_model(sm, beam)
