"""Pairing on frequency and shape together (``testdata.pair_modes`` with frequencies, ``pair_test``),
the per-run seed of the noise draws (``draws.data_seed``) and the calibrated default of ``update``."""
import warnings

import numpy as np
import pytest

from cre_nlp import Staged, simulate_test, update
from cre_nlp.data.draws import data_seed
from cre_nlp.data.testdata import PAIR_BAND, PairingWarning, pair_modes
from cre_nlp.lab import cantilever


def _alike():
    """Three model modes at 10, 13 and 20 Hz whose shapes at 4 sensors are nearly the same for
    modes 1 and 3 (MAC 0.998); mode 2 distinct."""
    a = np.array([1.0, 2.0, 3.0, 4.0])
    b = np.array([1.0, -1.0, 1.0, -1.0])
    fe = np.column_stack([a, b, a + 0.1 * np.array([0.0, 1.0, -1.0, 0.0])])
    return fe, np.array([10.0, 13.0, 20.0])


def test_look_alike_model_modes_pair_by_frequency():
    fe, f_fe = _alike()
    # the test's mode 2 (19.5 Hz) has the shape of model modes 1 and 3, a bit closer to mode 1's
    test = np.column_stack([fe[:, 1], fe[:, 0] + 0.01 * np.array([0.0, 0.0, 0.0, 1.0])])
    f_test = np.array([13.2, 19.5])
    by_mac = pair_modes(test, fe, warn=False)
    both = pair_modes(test, fe, warn=False, test_freq=f_test, fe_freq=f_fe)
    assert by_mac.fe.tolist() == [1, 0]  # by MAC alone: the 10 Hz mode, 49 % away
    assert both.fe.tolist() == [1, 2]  # with the frequency: the 20 Hz mode
    assert both.alike == () and both.unmatched == ()


def test_distinct_shapes_pair_by_shape_even_20_percent_off():
    fe, f_fe = _alike()
    test = np.column_stack([fe[:, 1]])
    # 20 % above model mode 2, at model mode 3's frequency: the shape decides
    pr = pair_modes(test, fe, warn=False, test_freq=np.array([1.2 * 13.0]), fe_freq=f_fe)
    assert pr.fe.tolist() == [1]
    assert pr.unmatched == (0,)
    assert any("has no model mode within 10 %" in m for m in pr.messages)


def test_a_test_mode_with_no_model_mode_in_its_band_is_said():
    fe, f_fe = _alike()
    test = np.column_stack([fe[:, 1]])
    with pytest.warns(PairingWarning, match=r"test mode 1 at 16 Hz has no model mode within 10 %"):
        pair_modes(test, fe, test_freq=np.array([16.0]), fe_freq=f_fe)
    # a stated std wider than the band widens it (3 std)
    pr = pair_modes(test, fe, warn=False, test_freq=np.array([16.0]), fe_freq=f_fe, freq_std=np.array([1.5]))
    assert pr.unmatched == ()
    assert PAIR_BAND == 0.10


def test_look_alike_model_modes_in_one_band_are_said():
    fe, _ = _alike()
    f_close = np.array([10.0, 13.0, 10.5])  # modes 1 and 3 alike and 5 % apart
    test = np.column_stack([fe[:, 0]])
    pr = pair_modes(test, fe, warn=False, test_freq=np.array([10.2]), fe_freq=f_close)
    assert pr.fe.tolist() == [0]
    assert pr.alike == ((0, 0, 2),)
    assert any("look alike at the sensors" in m for m in pr.messages)


def test_the_draws_seed_follows_the_model_and_the_test():
    model = cantilever()
    pm = model.parametric()
    sensors = [(n, "uy") for n in (3, 5, 7, 9, 11, 13, 15)]
    t1 = simulate_test(model, sensors, 4, noise=(0.005, 0.03), seed=1)
    t2 = simulate_test(model, sensors, 4, noise=(0.005, 0.03), seed=2)
    assert data_seed(pm, t1) == data_seed(pm, t1)
    assert data_seed(pm, t1) != data_seed(pm, t2)
    assert data_seed(pm, t1) != data_seed(model.with_factors({(3, "I"): 0.9}).parametric(), t1)


def test_update_decides_with_the_level_test_by_default_and_assumes_a_std():
    model = cantilever()
    sensors = [(n, "uy") for n in (3, 5, 7, 9, 11, 13, 15)]
    exact = simulate_test(model.with_factors({(3, "I"): 0.99}), sensors, 4)  # 1 %: far below 0.5 %/3 % noise
    said = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = update(model, exact, progress=said.append)
    assert res.settings.floor_rule == "level" and res.settings.assumed_noise == (0.005, 0.03)
    assert res.settings.seed == data_seed(model.parametric(), exact)
    assert any("the test states no std" in s and "0.5 % on frequencies" in s for s in said)
    assert res.corrections() == []  # within the assumed noise
    # treated as exact: the 1 % change is corrected
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res0 = update(model, exact, Staged(max_stages=2), noise=(0.0, 0.0))
    assert [k for _, k, _ in res0.corrections()] == [(3, "I")]
    assert res0.corrections()[0][2] == pytest.approx(0.99, rel=2e-3)
