"""Measured modes from UFF files (cre_nlp.io.uff): round trip, node mapping, one-line errors, the CLI."""
import json
import math

import numpy as np
import pytest

pyuff = pytest.importorskip("pyuff")

from cre_nlp import InputError
from cre_nlp.cli.app import main
from cre_nlp.data.simulate import simulate_test
from cre_nlp.data.testdata import mac
from cre_nlp.io import models as io
from cre_nlp.io import testfiles
from cre_nlp.io.uff import load_test_uff, save_test_uff
from cre_nlp.io.uff_format import UFFWarning
from cre_nlp.model.frame2d import Frame2D

SENSORS = [(n, "uy") for n in (3, 5, 7, 9, 11, 13, 15)]
# pyuff writes dataset 55 values as E13.5: 6 significant digits, so each value
# comes back within half a unit of its 6th digit, i.e. 5e-6 of itself.
RTOL = 5e-6


@pytest.fixture
def model():
    return Frame2D.beam(length=1.8, n_elements=15, E=2e11, A=1e-4, I=8.33e-10, rho=7800, clamp=0)


@pytest.fixture
def test(model):
    return simulate_test(model, sensors=SENSORS, n_modes=5)


def rec55(nodes, uy, freq, mode_n=1, ux=None, uz=None, rz=None, analysis_type=2, eig=None):
    """A dataset 55 record as modal-test software writes it (x, y, z translations [+ rotations])."""
    n = len(nodes)
    d = {"type": 55, "model_type": 1, "analysis_type": analysis_type, "spec_data_type": 8,
         "load_case": 1, "mode_n": mode_n, "node_nums": np.array(nodes, dtype=int),
         "r1": np.zeros(n) if ux is None else np.array(ux),
         "r2": np.array(uy), "r3": np.zeros(n) if uz is None else np.array(uz)}  # copies
    if rz is not None:
        d.update(r4=np.zeros(n), r5=np.zeros(n), r6=np.array(rz), data_ch=3)
    else:
        d["data_ch"] = 2
    if analysis_type == 2:
        d["freq"] = float(freq)
    else:
        d["eig"] = eig
    return d


def rec15(nodes, xyz):
    xyz = np.asarray(xyz, float)
    return {"type": 15, "node_nums": np.array(nodes, dtype=int), "x": xyz[:, 0], "y": xyz[:, 1], "z": xyz[:, 2]}


def write(path, sets):
    pyuff.UFF(str(path)).write_sets(sets, mode="overwrite")
    return path


def sets_for(test, model=None, ids=None, xyz=None):
    """Datasets 15 + 55 of ``test`` (uy sensors), with test node ids ``ids`` and coordinates ``xyz``."""
    nodes = [n for n, _ in test.sensors]
    ids = nodes if ids is None else ids
    out = []
    if xyz is not None:
        out.append(rec15(ids, xyz))
    elif model is not None:
        out.append(rec15(ids, [(*model.nodes[n], 0.0) for n in nodes]))
    for k in range(test.n_modes):
        out.append(rec55(ids, test.shapes[:, k], test.freq[k], mode_n=k + 1))
    return out


def one_line_error(fn, *words):
    with pytest.raises(InputError) as err:
        fn()
    msg = str(err.value)
    assert "\n" not in msg, msg
    for w in words:
        assert w in msg, msg
    return msg


# --------------------------------------------------------------------------
# round trip
# --------------------------------------------------------------------------
def test_round_trip_reproduces_frequencies_and_shapes_to_6_digits(model, test, tmp_path):
    for m in (None, model):
        path = save_test_uff(tmp_path / "test.uff", test, model=m)
        for load_model in (None, model):
            back = load_test_uff(path, model=load_model)
            assert back.sensors == test.sensors
            assert back.source == "test.uff"
            np.testing.assert_allclose(back.freq, test.freq, rtol=RTOL, atol=0)
            np.testing.assert_allclose(back.shapes, test.shapes, rtol=RTOL, atol=0)
            # measured: the largest relative error is of the order of the bound, never above it
            worst = max(np.max(np.abs(back.freq / test.freq - 1)), np.max(np.abs(back.shapes / test.shapes - 1)))
            assert 1e-7 < worst <= RTOL


def test_round_trip_with_rotations_and_in_plane_translations(model, tmp_path):
    sensors = [(n, d) for n in (4, 9, 15) for d in ("uy", "rz")]
    t = simulate_test(model, sensors=sensors, n_modes=4)
    back = load_test_uff(save_test_uff(tmp_path / "t.unv", t, model=model), model=model)
    assert back.sensors == t.sensors
    np.testing.assert_allclose(back.shapes, t.shapes, rtol=RTOL, atol=0)


def test_modes_are_sorted_by_frequency_and_n_modes_keeps_the_lowest(test, tmp_path):
    sets = sets_for(test)[::-1]  # the file lists the highest mode first
    back = load_test_uff(write(tmp_path / "rev.uff", sets), n_modes=3)
    np.testing.assert_allclose(back.freq, test.freq[:3], rtol=RTOL)
    np.testing.assert_allclose(back.shapes, test.shapes[:, :3], rtol=RTOL)


def test_std_is_not_written_and_says_so(model, tmp_path):
    noisy = simulate_test(model, SENSORS, 3, noise=(0.01, 0.05))
    with pytest.warns(UFFWarning, match="frequency_std"):
        save_test_uff(tmp_path / "n.uff", noisy)


# --------------------------------------------------------------------------
# what test software writes
# --------------------------------------------------------------------------
def test_components_zero_in_every_mode_are_dropped_but_zero_in_one_mode_kept(test, tmp_path):
    sets = sets_for(test)
    # node 15 also measured in x in mode 2 only: kept (zero in the other modes)
    sets[1]["r1"] = np.r_[np.zeros(6), 0.25]
    back = load_test_uff(write(tmp_path / "x.uff", sets))
    assert back.sensors == test.sensors[:6] + ((15, "ux"), (15, "uy"))
    np.testing.assert_allclose(back.shapes[-2], [0, 0.25, 0, 0, 0])


def test_node_missing_from_a_record_is_zero_in_that_mode(test, tmp_path):
    sets = sets_for(test)
    for key in ("node_nums", "r1", "r2", "r3"):
        sets[2][key] = sets[2][key][1:]  # mode 3 leaves node 3 out (all zero: UFF allows that)
    back = load_test_uff(write(tmp_path / "gap.uff", sets))
    assert back.shapes[0, 2] == 0 and back.shapes[0, 1] != 0


def test_non_zero_z_translations_are_ignored_with_a_warning(test, tmp_path):
    sets = sets_for(test)
    sets[0]["r3"] = np.full(7, 0.01)
    with pytest.warns(UFFWarning, match="z translations are not zero at 7 node"):
        back = load_test_uff(write(tmp_path / "z.uff", sets))
    assert back.sensors == test.sensors


def test_complex_modes_use_the_natural_frequency_and_the_real_shape(test, tmp_path):
    sets = []
    for k in range(3):
        w, zeta = 2 * math.pi * test.freq[k], 0.02
        eig = complex(-zeta * w, w * math.sqrt(1 - zeta ** 2))
        shape = test.shapes[:, k] * np.exp(1j * (0.3 + k))  # a complex scaling of the real mode
        sets.append(rec55([n for n, _ in test.sensors], shape, None, mode_n=k + 1, analysis_type=3, eig=eig,
                          ux=np.zeros(7, complex), uz=np.zeros(7, complex)))
    back = load_test_uff(write(tmp_path / "c.uff", sets))
    np.testing.assert_allclose(back.freq, test.freq[:3], rtol=RTOL)
    assert np.diag(mac(back.shapes, test.shapes[:, :3])) == pytest.approx(1, abs=1e-9)


def test_frequency_response_records_are_ignored_with_a_warning(test, tmp_path):
    sets = sets_for(test)
    frf = rec55([3, 5], [1.0, 2.0], None, analysis_type=5)
    frf.update(freq=12.5, freq_step_n=1)
    with pytest.warns(UFFWarning, match="not modes: 1 of analysis type 5"):
        back = load_test_uff(write(tmp_path / "mix.uff", [frf] + sets))
    assert back.n_modes == 5


# --------------------------------------------------------------------------
# node mapping
# --------------------------------------------------------------------------
def perturbed_xyz(model, test, size, seed=1):
    rng = np.random.default_rng(seed)
    xyz = np.array([(*model.nodes[n], 0.0) for n, _ in test.sensors])
    d = rng.standard_normal(xyz.shape)
    d[:, 2] = 0
    return xyz + size * d / np.linalg.norm(d, axis=1, keepdims=True)


def test_renumbered_test_nodes_map_by_coordinates(model, test, tmp_path):
    ids = [1000 + 7 * k for k in range(7)]  # test software numbers its points its own way
    xyz = perturbed_xyz(model, test, 0.005)  # 5 mm off; the default tolerance is 1% of 1.8 m = 18 mm
    path = write(tmp_path / "renum.uff", sets_for(test, ids=ids, xyz=xyz))
    back = load_test_uff(path, model=model)
    assert back.sensors == test.sensors
    np.testing.assert_allclose(back.shapes, test.shapes, rtol=RTOL)
    # an explicit tolerance too; and too small a one names the node, where it is and the nearest model node
    assert load_test_uff(path, model=model, tol=0.006).sensors == test.sensors
    msg = one_line_error(lambda: load_test_uff(path, model=model, tol=0.001),
                         "renum.uff: test node 1000 at (", "matches no model node within 0.001 m",
                         "the nearest is model node 3 at (0.36, 0), 0.005 m away")
    assert msg.startswith("renum.uff: ")


def test_coordinates_from_dataset_2411(model, test, tmp_path):
    ids = [1000 + k for k in range(7)]
    sets = sets_for(test, ids=ids, xyz=perturbed_xyz(model, test, 0.004))
    d = sets.pop(0)
    d.update(type=2411, def_cs=np.zeros(7, int), disp_cs=np.zeros(7, int), color=np.zeros(7, int))
    assert load_test_uff(write(tmp_path / "n2411.unv", [d] + sets), model=model).sensors == test.sensors


def test_tol_maps_by_coordinates_even_when_ids_exist_in_the_model(model, test, tmp_path):
    # ids 1..7 are model nodes too, but the wrong ones; a tolerance asks for coordinates
    xyz = perturbed_xyz(model, test, 0.002)
    path = write(tmp_path / "small_ids.uff", sets_for(test, ids=list(range(1, 8)), xyz=xyz))
    with pytest.warns(UFFWarning, match="mapped to model nodes by id, but 7 of them lie away"):
        assert load_test_uff(path, model=model).sensors == tuple((n, "uy") for n in range(1, 8))
    assert load_test_uff(path, model=model, tol=0.01).sensors == test.sensors


def test_coordinates_in_mm_with_a_units_dataset(model, test, tmp_path):
    ids = [100 + n for n, _ in test.sensors]
    xyz = perturbed_xyz(model, test, 0.002) * 1000
    units = {"type": 164, "units_code": 5, "units_description": "mm", "temp_mode": 1,
             "length": 1000.0, "force": 1.0, "temp": 1.0, "temp_offset": 273.15}
    path = write(tmp_path / "mm.uff", [units] + sets_for(test, ids=ids, xyz=xyz))
    assert load_test_uff(path, model=model).sensors == test.sensors
    # without dataset 164 the message points at the units
    path = write(tmp_path / "mm2.uff", sets_for(test, ids=ids, xyz=xyz))
    one_line_error(lambda: load_test_uff(path, model=model), "mm2.uff: test node 103",
                   "about 1000 times the model's: millimetres?")


def test_local_coordinate_system_of_dataset_18(model, test, tmp_path):
    # system 5: origin (0.5, 0, 0), x axis along global y (a 90 degree turn about z)
    cs = {"type": 18, "cs_num": [5], "cs_type": [0], "ref_cs_num": [0], "color": [0], "method": [1],
          "cs_name": ["turned"], "ref_o": [[0.5, 0, 0]], "x_point": [[0.5, 1, 0]], "xz_point": [[0.5, 0, 1]]}
    g = np.array([(*model.nodes[n], 0.0) for n, _ in test.sensors])
    local = np.column_stack([g[:, 1], -(g[:, 0] - 0.5), g[:, 2]])  # global = o + A local
    ids = [200 + n for n, _ in test.sensors]
    sets = [cs, rec15(ids, local)]
    sets[1].update(def_cs=np.full(7, 5), disp_cs=np.full(7, 5), color=np.zeros(7, int))
    for k in range(test.n_modes):  # global uy = local x
        sets.append(rec55(ids, np.zeros(7), test.freq[k], mode_n=k + 1, ux=test.shapes[:, k]))
    back = load_test_uff(write(tmp_path / "cs.uff", sets), model=model)
    assert back.sensors == test.sensors
    np.testing.assert_allclose(back.shapes, test.shapes, rtol=RTOL, atol=1e-12)


# --------------------------------------------------------------------------
# one-line errors
# --------------------------------------------------------------------------
def test_unmatched_ids_without_coordinates(model, test, tmp_path):
    path = write(tmp_path / "noxyz.uff", sets_for(test, ids=[50 + k for k in range(7)]))
    one_line_error(lambda: load_test_uff(path, model=model),
                   "noxyz.uff: test node 50 is not a model node", "no node coordinates (dataset 15 or 2411)")


def test_two_test_nodes_on_one_model_node(model, test, tmp_path):
    xyz = perturbed_xyz(model, test, 0.002)
    xyz[1] = xyz[0] + [0.003, 0, 0]  # test node 1001 sits by node 1000, near model node 3
    path = write(tmp_path / "twice.uff", sets_for(test, ids=[1000 + k for k in range(7)], xyz=xyz))
    one_line_error(lambda: load_test_uff(path, model=model), "twice.uff: test nodes 1000 and 1001 both map to model node 3")


def test_measured_dof_fixed_by_a_support(model, test, tmp_path):
    sets = sets_for(test)
    for k, s in enumerate(sets):
        s["node_nums"] = np.r_[0, s["node_nums"]]
        s["r1"], s["r3"] = np.zeros(8), np.zeros(8)
        s["r2"] = np.r_[1e-4 if k == 1 else 0.0, s["r2"]]
    path = write(tmp_path / "clamp.uff", sets)
    one_line_error(lambda: load_test_uff(path, model=model),
                   "clamp.uff: test node 0 uy: measured (0.0001 in dataset 55 record 2 (mode 2))",
                   "support fixes that dof")
    # the same node with exact zeros everywhere is not a sensor: dropped, no error
    sets[1]["r2"][0] = 0.0
    assert load_test_uff(write(tmp_path / "clamp0.uff", sets), model=model).sensors == test.sensors


def test_nan_and_inf(test, tmp_path):
    sets = sets_for(test)
    sets[2]["r2"][3] = np.nan
    one_line_error(lambda: load_test_uff(write(tmp_path / "nan.uff", sets)),
                   "nan.uff: dataset 55 record 3 (mode 3): shape of node 9 is NaN (y translation)")
    sets = sets_for(test)
    sets[1]["freq"] = float("inf")
    one_line_error(lambda: load_test_uff(write(tmp_path / "inf.uff", sets)),
                   "inf.uff: dataset 55 record 2 (mode 2): frequency is inf; it must be a finite number of Hz")
    sets = sets_for(test)
    sets[0]["freq"] = 0.0
    one_line_error(lambda: load_test_uff(write(tmp_path / "zero.uff", sets)), "zero.uff: dataset 55 record 1 (mode 1): frequency must be > 0 Hz")


def test_more_modes_asked_for_than_the_file_has(test, tmp_path):
    path = write(tmp_path / "test.uff", sets_for(test.subset([0, 1])))
    one_line_error(lambda: load_test_uff(path, n_modes=3), "test.uff: 3 modes asked for but the file has 2")


def test_no_dataset_55_and_no_modal_records(model, test, tmp_path):
    path = write(tmp_path / "geo.uff", [rec15([1, 2], [[0, 0, 0], [1, 0, 0]])])
    one_line_error(lambda: load_test_uff(path), "geo.uff: no dataset 55", "it holds dataset 15")
    frf = rec55([3, 5], [1.0, 2.0], None, analysis_type=5)
    frf.update(freq=12.5, freq_step_n=1)
    path = write(tmp_path / "frf.uff", [frf])
    one_line_error(lambda: load_test_uff(path), "frf.uff: dataset 55 holds no modes",
                   "1 of analysis type 5 (frequency response)")


def test_unreadable_and_not_uff_files(test, tmp_path):
    one_line_error(lambda: load_test_uff(tmp_path / "missing.uff"), "missing.uff: file not found")
    one_line_error(lambda: load_test_uff(tmp_path), "is a directory")
    (tmp_path / "empty.uff").write_text("")
    one_line_error(lambda: load_test_uff(tmp_path / "empty.uff"), "empty.uff: the file is empty")
    testfiles.save_test(tmp_path / "json.uff", test)  # a JSON test named .uff
    one_line_error(lambda: load_test_uff(tmp_path / "json.uff"), "json.uff: not a universal file (UFF)")
    (tmp_path / "bin.uff").write_bytes(bytes(range(256)) * 8)
    one_line_error(lambda: load_test_uff(tmp_path / "bin.uff"), "bin.uff: not a universal file (UFF)")
    # a garbled dataset 55: pyuff's exception becomes one line naming the record
    path = save_test_uff(tmp_path / "bad.uff", test)
    lines = path.read_text().splitlines()
    assert lines[10].strip() == "3"  # mode 1, first node; its values follow
    lines[11] = lines[11][:15] + "garbage!" + lines[11][23:]
    path.write_text("\n".join(lines) + "\n")
    one_line_error(lambda: load_test_uff(path), "bad.uff: dataset 55 record 1 (dataset 1 in the file): cannot be read")


def test_bad_arguments(model, test, tmp_path):
    path = save_test_uff(tmp_path / "t.uff", test, model=model)
    one_line_error(lambda: load_test_uff(path, n_modes=0), "t.uff: the number of modes must be a positive integer")
    one_line_error(lambda: load_test_uff(path, tol=0.01), "t.uff: a node tolerance needs a model")
    one_line_error(lambda: load_test_uff(path, model=model, tol=-1.0), "must be a positive number of metres")


# --------------------------------------------------------------------------
# testfiles.load_test and the command line
# --------------------------------------------------------------------------
def test_io_load_test_dispatches_on_the_extension(model, test, tmp_path):
    for ext in (".uff", ".UNV"):
        path = save_test_uff(tmp_path / f"t{ext}", test, model=model)
        back = testfiles.load_test(path)
        np.testing.assert_allclose(back.shapes, test.shapes, rtol=RTOL)
        assert testfiles.load_test(path, model=model).sensors == test.sensors
    testfiles.save_test(tmp_path / "t.json", test)
    assert testfiles.load_test(tmp_path / "t.json", model=model).sensors == test.sensors
    one_line_error(lambda: testfiles.load_test(tmp_path / "t.json", tol=0.01), "t.json: a node tolerance applies to UFF")


def test_cli_update_from_a_uff_test_with_renumbered_nodes(model, tmp_path, capsys):
    real = simulate_test(model.with_factors({(11, "I"): 0.6}), SENSORS, 5)
    mpath = io.save_model(tmp_path / "model.json", model)
    tpath = save_test_uff(tmp_path / "test.uff", real, model=model)
    assert main(["update", str(mpath), str(tpath), "--quiet"]) == 0
    assert "element 11: bending stiffness EI is 0.60 times the model's" in capsys.readouterr().out
    # renumbered, slightly displaced test points, and an explicit tolerance
    xyz = perturbed_xyz(model, real, 0.003)
    rpath = write(tmp_path / "renum.unv", sets_for(real, ids=[501 + k for k in range(7)], xyz=xyz))
    out = tmp_path / "r.json"
    assert main(["update", str(mpath), str(rpath), "--node-tol", "0.01", "--quiet", "--json", str(out)]) == 0
    assert [(f["element"], f["type"]) for f in json.loads(out.read_text())["findings"]] == [(11, "I")]
    capsys.readouterr()
    assert main(["update", str(mpath), str(rpath), "--node-tol", "0.001", "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: renum.unv: test node 501") and len(err.splitlines()) == 1


# --------------------------------------------------------------------------
# duplicate node ids, and diagnose from a UFF file
# --------------------------------------------------------------------------
def test_duplicate_node_ids_are_one_line_errors(model, test, tmp_path):
    nodes = [n for n, _ in test.sensors]
    xyz = [(*model.nodes[n], 0.0) for n in nodes]
    sets = sets_for(test, xyz=xyz)
    sets.append(rec15([nodes[0]], [(9.0, 9.0, 0.0)]))  # node 3 again, elsewhere
    path = write(tmp_path / "dup15.uff", sets)
    one_line_error(lambda: load_test_uff(path, model=model), "dup15.uff", "node 3 is listed twice")
    sets = sets_for(test)
    sets[0] = rec55(nodes[:2] + [nodes[0]], test.shapes[:3, 0], test.freq[0])
    path = write(tmp_path / "dup55.uff", sets)
    one_line_error(lambda: load_test_uff(path, model=model), "dup55.uff", "node 3")


def test_cli_diagnose_reads_a_uff_test(model, tmp_path, capsys):
    real = model.with_point_masses({11: 0.1})
    t = simulate_test(real, sensors=SENSORS, n_modes=5)
    mpath = io.save_model(tmp_path / "model.json", model)
    upath = save_test_uff(tmp_path / "test.uff", t, model=model)
    rc = main(["diagnose", str(mpath), str(upath), "--quiet", "--draws", "0"])
    out = capsys.readouterr().out
    assert rc == 0 and "missing at node 11" in out
