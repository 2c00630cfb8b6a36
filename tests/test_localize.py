"""Localization stage (eqs. 10-16): admissibility, optimality, the error map."""
import numpy as np
import pytest

from cre_nlp import InputError
from cre_nlp.data.simulate import simulate_test
from cre_nlp.localize.error_map import localize, solve_pairs


def test_exact_model_gives_zero_error(cantilever, sensors):
    test = simulate_test(cantilever, sensors, 5)
    L = localize(cantilever.parametric(), test, r=0.1)
    assert L.eps < 1e-9


def test_admissible_pair_satisfies_equilibrium_and_is_optimal(cantilever, sensors):
    """K v = lam M u holds, and no admissible perturbation lowers E^2."""
    pm = cantilever.parametric()
    test = simulate_test(cantilever.with_factors({(8, "I"): 2.0}), sensors, 5)
    L = localize(pm, test, r=0.1)
    K, M = pm.K0, pm.M0
    res = K @ L.V - (M @ L.U) * test.lam[None, :]
    assert np.max(np.linalg.norm(res, axis=0) / np.linalg.norm(K @ L.V, axis=0)) < 1e-9
    # perturb u by a random du; v follows from equilibrium: dv = lam K^-1 M du
    c = L.r / (1 - L.r)
    rng = np.random.default_rng(0)
    Kd = K.toarray()
    for i in range(test.n_modes):
        def e2(u, i=i):
            v = np.linalg.solve(Kd, test.lam[i] * (M @ u))
            w = u - v
            d = u[L.sensor_idx] - L.um[:, i]
            return w @ Kd @ w + c * d @ L.G @ d
        base = e2(L.U[:, i])
        assert abs(base - L.E2[i]) <= 1e-9 * max(base, 1e-30) + 1e-14
        for _ in range(5):
            du = rng.standard_normal(pm.n_dofs) * 1e-3 * np.abs(L.U[:, i]).max()
            assert e2(L.U[:, i] + du) >= base * (1 - 1e-9)


def test_dense_and_sparse_kkt_agree(cantilever, sensors):
    pm = cantilever.parametric()
    test = simulate_test(cantilever.with_factors({(5, "I"): 0.5}), sensors, 5, noise=(0.02, 0.1), seed=3)
    L = localize(pm, test, r=0.3)
    Ud, Wd = solve_pairs(pm.K0, pm.M0, test.lam, L.sensor_idx, L.G, L.um, 0.3 / 0.7, method="dense")
    Us, Ws = solve_pairs(pm.K0, pm.M0, test.lam, L.sensor_idx, L.G, L.um, 0.3 / 0.7, method="direct")
    assert np.allclose(Ud, Us, rtol=1e-8, atol=1e-12 * np.abs(Us).max())
    assert np.allclose(Wd, Ws, rtol=1e-7, atol=1e-10 * np.abs(Ws).max())


def test_noise_free_map_ranks_element_8_first(cantilever, sensors):
    """Paper, Fig. 3a: noise-free data, the map points at element 8."""
    test = simulate_test(cantilever.with_factors({(8, "I"): 2.0}), sensors, 5)
    L = localize(cantilever.parametric(), test, r=0.1)
    assert L.zone_names[L.ranking()[0]] == 8
    # eps^q(s)^2 add up to eps^q^2 (the zones partition K)
    assert np.isclose(np.sum(L.zone_eps**2), L.eps**2, rtol=1e-9)


def test_errors_are_invariant_to_shape_scale_and_sign(cantilever, sensors):
    pm = cantilever.parametric()
    test = simulate_test(cantilever.with_factors({(8, "I"): 2.0}), sensors, 5)
    scaled = type(test)(test.sensors, test.freq, test.shapes * np.array([3.0, -0.2, 1e3, -1.0, 7.0]))
    a, b = localize(pm, test, r=0.1), localize(pm, scaled, r=0.1)
    assert np.allclose(a.zone_eps, b.zone_eps, rtol=1e-8)


@pytest.mark.parametrize("r", [0.0, 1.0, -0.1, 1.5, float("nan")])
def test_r_outside_open_unit_interval_is_rejected(cantilever, sensors, r):
    test = simulate_test(cantilever, sensors, 3)
    with pytest.raises(InputError, match="between 0 and 1"):
        localize(cantilever.parametric(), test, r=r)


def test_sensor_on_fixed_dof_is_rejected(cantilever):
    test = simulate_test(cantilever, [(3, "uy")], 2)
    bad = type(test)([(0, "uy")], test.freq, test.shapes)
    with pytest.raises(InputError, match="fixed by a support"):
        localize(cantilever.parametric(), bad)
