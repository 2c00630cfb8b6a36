"""The optimal test of studies/power.py: its std, its shift against the Fisher information, its 50 % point."""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from cre_nlp.data.simulate import simulate_test
from cre_nlp.decide.uncertainty import crb
from cre_nlp.lab.structures import CANTILEVER_SENSORS, cantilever

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "studies"))
import power


def test_the_shift_is_whitened_by_the_std_the_noisy_test_states():
    real = power.effect("missing mass", 0.02).real(cantilever())
    exact = power.stated_test(real)
    noisy = simulate_test(real, list(CANTILEVER_SENSORS), 5, noise=power.NOISE, seed=3, noise_model="channel")
    assert np.array_equal(exact.shape_std, noisy.shape_std)  # 3 % of each mode's largest noise-free component
    assert exact.freq_std == pytest.approx(noisy.freq_std, rel=4 * power.NOISE[0])  # stated on the noisy frequency


def test_a_small_shift_is_the_change_over_its_cramer_rao_bound():
    """|s(theta)| ~ |theta| / crb: the linearized Fisher information of the modal data for
    element 3's EI at the nominal model, in the same std."""
    t0 = power.stated_test(cantilever())
    pm = cantilever().parametric([(3, "I")])
    bound = crb(pm, t0, np.array([0.0]), lambda q: q, [0], (t0.freq_std, t0.shape_std), {0: 1.0})[0]
    theta = 0.005
    s = np.linalg.norm(power.shift("stiffness down", theta))
    assert s == pytest.approx(theta / bound, rel=0.01)


def test_the_optimal_tests_50_percent_point():
    z = stats.norm.isf(power.ALPHA)
    assert power.optimal_power(z) == pytest.approx(0.5)
    assert power.optimal_power(z + stats.norm.ppf(0.9)) == pytest.approx(0.9)
    t50 = power.size_at("missing mass", z)
    assert np.linalg.norm(power.shift("missing mass", t50)) == pytest.approx(z, rel=1e-4)
    assert 0.005 < t50 < 0.05  # kg: a few % of the beam's 1.4 kg is far beyond the noise
