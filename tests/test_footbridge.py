"""SMU steel pedestrian bridge (cases/footbridge.py): data loading (cases/footbridge.json and
footbridge_test.json through cre_nlp.io.matrices, checked against a direct reading), nominal model, pairing,
the library's scorer for substructures, and one held-out-mode rotation of the cross-validation.

The data (GPL-3.0) are not in the repository; they are read from
../shared/data/smu-ywang-structures/steel_pedestrian_bridge or $CRE_NLP_SMU_DATA.
"""
import dataclasses
import importlib.util
import os
import pathlib
import warnings

import numpy as np
import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
DATA = pathlib.Path(os.environ.get("CRE_NLP_SMU_DATA") or ROOT.parent / "shared" / "data" / "smu-ywang-structures"
                    / "steel_pedestrian_bridge")
if not all((DATA / f).is_file() for f in ("SteelPedestrianBridgeExp.mat", "ExpModeInfo_FEM.mat")):
    pytest.skip(f"SMU footbridge data not found in {DATA} (set CRE_NLP_SMU_DATA)", allow_module_level=True)

from cre_nlp.data.testdata import PairingWarning, pair_modes
from cre_nlp.localize.error_map import localize

# README of the data (../shared/data/smu-ywang-structures/README.md), "Our check"
NOMINAL_HZ = [4.660, 4.875, 6.654, 9.901, 11.381]
PAIRED_MAC = [0.97, 0.99, 0.95, 0.97, 0.90]
TEST_HZ = [4.063, 4.550, 6.823, 8.653, 11.498]


@pytest.fixture(scope="module")
def case():
    spec = importlib.util.spec_from_file_location("footbridge_case_under_test", ROOT / "cases" / "footbridge.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def nominal(case):
    return case.pm.modes(10)


def test_case_loads_946_dofs_474_massless(case, nominal):
    pm, test = case.pm, case.test
    assert pm.n_dofs == 946 and pm.n_params == 17
    assert int(np.sum(pm.M0.diagonal() == 0)) == 474
    assert [p.key[0] for p in pm.parameters] == case.PARTS
    assert abs(pm.K0 - sum(pm.triplets("K").matrix(946, select=[j]) for j in range(17))).max() < 1e-6
    # the singular mass matrix is handled: finite, positive, M-normalised modes
    assert np.all(np.isfinite(nominal.phi)) and np.all(nominal.lam > 0)
    mm = np.einsum("ij,ij->j", nominal.phi, pm.M0 @ nominal.phi)
    assert mm == pytest.approx(np.ones(10), rel=1e-8)
    assert test.shapes.shape == (58, 5) and len(test.sensors) == 58
    assert test.freq == pytest.approx(TEST_HZ, abs=1e-3)
    assert np.all(test.freq_std > 0) and test.shape_std.shape == (58, 5)


PARTS = ["Frame", "Truss"] + [f"Conc{i}" for i in range(1, 12)] + ["y1", "y2", "z1", "z2"]


def direct_reading(d):
    """The footbridge read straight from the .mat files with scipy (the case's loader before the
    JSON files): K_whole, M0, the 17 K_<part> cast to float, measDOFs, lambdaExp and its std."""
    import scipy.io as sio
    import scipy.sparse as sp

    mat, exp = sio.loadmat(d / "SteelPedestrianBridgeExp.mat"), sio.loadmat(d / "ExpModeInfo_FEM.mat")
    parts = {nm: sp.csc_matrix(np.asarray(mat["K_" + nm], dtype=float)) for nm in PARTS}
    lam = np.asarray(exp["lambdaExp"], float).ravel()
    freq = np.sqrt(lam) / (2 * np.pi)
    return {"K0": sp.csc_matrix(np.asarray(mat["K_whole"], dtype=float)),
            "M0": sp.csc_matrix(np.asarray(mat["M0"], dtype=float)), "parts": parts,
            "sensors": tuple((int(k), "dof") for k in np.asarray(mat["measDOFs"]).ravel()),
            "freq": freq, "freq_std": np.asarray(exp["std_lambdaExp"], float).ravel() / (8 * np.pi**2 * freq),
            "shapes": np.asarray(exp["psiExp_m"], float), "shape_std": np.asarray(exp["std_psiExp"], float)}


def assert_is_the_direct_reading(pm, test, ref, bounds):
    """Exactly (tolerance 0) the matrices, parts, bounds, sensors, frequencies and std."""
    assert (pm.K0 != ref["K0"]).nnz == 0 and (pm.M0 != ref["M0"]).nnz == 0
    assert [p.key for p in pm.parameters] == [(nm,) for nm in PARTS]
    for par in pm.parameters:
        assert (par.dK_sparse != ref["parts"][par.key[0]]).nnz == 0 and par.dM_sparse is None
        assert par.bounds == bounds[par.key[0]]
    assert pm.dof_labels == tuple((k + 1, "dof") for k in range(946))
    assert test.sensors == ref["sensors"]
    for key in ("freq", "freq_std", "shapes", "shape_std"):
        assert np.array_equal(getattr(test, key), ref[key]), key


def test_the_json_files_read_exactly_what_the_mat_files_hold(case):
    """cases/footbridge.json and footbridge_test.json (cre_nlp.io.matrices) against scipy.io directly."""
    from cre_nlp.io.matrices import load_mat_test, load_matrix_model

    ref = direct_reading(DATA)
    assert case.PARTS == PARTS
    assert_is_the_direct_reading(case.pm, case.test, ref, case.BOUNDS)
    if not os.environ.get("CRE_NLP_SMU_DATA"):  # the JSON files' own relative paths
        pm = load_matrix_model(ROOT / "cases" / "footbridge.json")
        test = load_mat_test(ROOT / "cases" / "footbridge_test.json")
        assert_is_the_direct_reading(pm, test, ref, case.BOUNDS)


def test_data_dir_points_the_json_files_elsewhere(case, tmp_path):
    pm, test = case.load_footbridge(DATA)
    assert_is_the_direct_reading(pm, test, direct_reading(DATA), case.BOUNDS)
    from cre_nlp.errors import InputError
    with pytest.raises(InputError, match="footbridge data: .* not found"):
        case.load_footbridge(tmp_path)


def test_frequency_std_is_the_converted_eigenvalue_std(case):
    import scipy.io as sio
    exp = sio.loadmat(DATA / "ExpModeInfo_FEM.mat")
    t = case.test
    # lam = (2 pi f)^2: std_lam = 8 pi^2 f std_f
    assert 8 * np.pi**2 * t.freq * t.freq_std == pytest.approx(exp["std_lambdaExp"].ravel(), rel=1e-12)
    assert (2 * np.pi * t.freq) ** 2 == pytest.approx(exp["lambdaExp"].ravel(), rel=1e-12)


def test_bounds_are_the_sources(case):
    fb = case.pm.factor_bounds((0.05, 10.0))
    assert fb[0].tolist() == [0.9, 1.1] and fb[1].tolist() == [0.9, 1.1]
    assert np.all(fb[2:13] == [0.8, 1.4])
    assert np.all(fb[13:] == [0.01, 11.0])


def test_nominal_frequencies_match_the_readme(nominal):
    assert nominal.freq[:5] == pytest.approx(NOMINAL_HZ, rel=1e-3)


def test_pairing_finds_test_modes_1_2_swapped(case, nominal):
    pm, test = case.pm, case.test
    idx = pm.sensor_index(test.sensors)
    with pytest.warns(PairingWarning, match=r"test 1 <-> FE 2, test 2 <-> FE 1"):
        pr = pair_modes(test.shapes, nominal.phi[idx, :])
    assert pr.fe.tolist() == [1, 0, 2, 3, 4]
    assert pr.swapped
    assert pr.mac == pytest.approx(PAIRED_MAC, abs=0.02)


def test_the_library_picks_the_symmetric_screener_for_the_substructures(case):
    """The substructure parameters are stiffness-only and PSD with a diagonal mass: the
    library scores them with its symmetric screener (tests/test_symmetric_screener.py: the
    same numbers as the Woodbury screener)."""
    from cre_nlp.select.greedy import make_scorer
    from cre_nlp.select.symmetric import SymmetricScreener

    pm, test = case.pm, case.test.subset([0, 3])
    L = localize(pm, test, r=0.1, sensor_idx=pm.sensor_index(test.sensors))
    assert isinstance(make_scorer(pm, test, L, np.zeros(17)), SymmetricScreener)


def test_held_out_mode_5_is_not_predicted_worse(case):
    """One rotation of studies/footbridge_cv.py --rule share (the case's noise test at level
    1 % takes 3-8 min per fold: the study): update with modes 1-4 under the CRE share rule,
    predict mode 5.  Measured: y1 x0.318; held-out mode 5 stays at -1.02% (y1 does not act
    on it), while the in-sample errors of modes 1 and 4 drop from +20.0% / +14.4% to
    +4.4% / +4.5% (and mode 3 goes from -2.5% to -4.5%)."""
    pm, test = case.pm, case.test
    share = dataclasses.replace(case.strategy, floor_rule="z99", noise_floor_draws=8, min_gain=0.05, max_stages=3)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PairingWarning)
        res = case.update_footbridge(pm, test.subset([0, 1, 2, 3]), strategy=share)
        idx = pm.sensor_index(test.sensors)
        before, after = pm.modes(10), pm.modes(10, p=res.p)
        pb = pair_modes(test.shapes, before.phi[idx, :], warn=False)
        pa = pair_modes(test.shapes, after.phi[idx, :], warn=False)
    err_before = np.abs(before.freq[pb.fe] - test.freq)
    err_after = np.abs(after.freq[pa.fe] - test.freq)
    # the held-out frequency is not predicted worse by more than its measurement std
    assert err_after[4] <= err_before[4] + test.freq_std[4]
    assert pa.mac[4] >= pb.mac[4] - 0.02
    # and the update did something: the two worst in-sample errors (modes 1 and 4) are reduced
    assert [f["name"] for f in res.findings()]
    assert err_after[0] < 0.7 * err_before[0] and err_after[3] < 0.7 * err_before[3]
