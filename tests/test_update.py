"""Hidden effects in the cantilever data must be found: element, type, factor."""
import numpy as np
import pytest

from cre_nlp import InputError
from cre_nlp.data.simulate import MODERATE_NOISE, simulate_test
from cre_nlp.localize.error_map import localize
from cre_nlp.pipeline.settings import Staged
from cre_nlp.pipeline.update import update
from formulations.cre_joint import JointNLP

HIDDEN = [
    ((8, "I"), 2.0),  # the paper's Fig. 1
    ((3, "I"), 0.5),
    ((12, "I"), 1.5),
    ((1, "I"), 0.6),  # at the clamp
    ((15, "I"), 2.0),  # at the free tip
    ((14, "I"), 0.3),
    ((5, "A"), 1.5),  # A acts on axial stiffness and mass: seen through the mass
    ((10, "A"), 0.7),
]


@pytest.mark.parametrize("key,factor", HIDDEN, ids=[f"{k[1]}{k[0]}x{f}" for k, f in HIDDEN])
def test_noise_free_hidden_modification_is_found(cantilever, sensors, key, factor):
    test = simulate_test(cantilever.with_factors({key: factor}), sensors, 5)
    res = update(cantilever, test)
    found = res.findings()
    assert [(f["element"], f["type"]) for f in found] == [key]
    # exact data: the joint NLP recovers the factor to 0.5% (the required accuracy); we see ~1e-5
    assert found[0]["factor"] == pytest.approx(factor, rel=5e-3)
    f_meas, _, f_upd = res.frequencies()
    assert np.max(np.abs(f_upd - f_meas) / f_meas) < 1e-4  # < 0.01%


def test_exact_model_has_zero_error_and_no_finding(cantilever, sensors):
    res = update(cantilever, simulate_test(cantilever, sensors, 5))
    assert res.global_error_initial < 1e-9
    assert res.findings() == []
    assert len(res.stages) == 1 and res.stages[0].solver is None


def test_joint_nlp_from_the_nominal_model_recovers_factor_and_satisfies_constraints(cantilever, sensors):
    """The NLP itself (started at p = 0, not at the screening's optimum):
    I_8 = 2.00 within 0.5%, equilibrium and orthogonality hold at the solution."""
    pm = cantilever.parametric()
    test = simulate_test(cantilever.with_factors({(8, "I"): 2.0}), sensors, 5)
    L = localize(pm, test, r=0.1)
    nlp = JointNLP(pm, test, [pm.param_index((8, "I"))], np.zeros(pm.n_params), L.sensor_idx)
    sol = nlp.solve(np.zeros(1), L.U, L.V, L.um, L.G, 0.1)
    assert sol.stats.success, sol.stats.status
    assert 1 + sol.p_active[0] == pytest.approx(2.0, rel=5e-3)
    assert sol.equilibrium_residual < 1e-6
    assert sol.orthogonality_residual < 1e-6
    assert sol.stats.iterations < 60


def test_joint_nlp_with_noise_keeps_constraints(cantilever, sensors):
    pm = cantilever.parametric()
    test = simulate_test(cantilever.with_factors({(8, "I"): 2.0}), sensors, 5, noise=(0.02, 0.1), seed=4)
    L = localize(pm, test, r=0.1)
    act = [pm.param_index((e, "I")) for e in (7, 8, 9)]
    sol = JointNLP(pm, test, act, np.zeros(pm.n_params), L.sensor_idx).solve(np.zeros(3), L.U, L.V, L.um, L.G, 0.1)
    assert sol.stats.success
    assert sol.equilibrium_residual < 1e-6 and sol.orthogonality_residual < 1e-6
    assert sol.stats.objective < L.objective  # freeing parameters lowers the CRE


@pytest.mark.parametrize("seed", [0, 1])
def test_moderate_noise_finds_element_8(cantilever, sensors, seed):
    """0.5% frequencies, 3% shapes.  Over 20 seeds (studies/cantilever_noise.py)
    the 10-90% range of the I_8 factor is about 1.7-2.15; +-25% covers it."""
    test = simulate_test(cantilever.with_factors({(8, "I"): 2.0}), sensors, 5, noise=MODERATE_NOISE, seed=seed)
    res = update(cantilever, test)
    found = res.findings()
    assert found and (found[0]["element"], found[0]["type"]) == (8, "I")
    assert found[0]["factor"] == pytest.approx(2.0, rel=0.25)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_exact_model_with_noise_gives_no_finding(cantilever, sensors, seed):
    res = update(cantilever, simulate_test(cantilever, sensors, 5, noise=MODERATE_NOISE, seed=seed))
    assert res.findings() == []
    assert "noise alone" in res.stop_reason


def test_report_dict_has_the_documented_keys(cantilever, sensors):
    res = update(cantilever, simulate_test(cantilever.with_factors({(8, "I"): 2.0}), sensors, 5))
    d = res.to_dict()
    for k in ("global_error_initial", "global_error_final", "frequencies", "mac", "stages", "findings"):
        assert k in d
    st = d["stages"][0]
    assert set(st) >= {"r", "global_error", "element_errors", "selected", "corrections", "solver"}
    assert st["selected"] == [{"kind": "element", "element": 8, "type": "I", "reason": st["selected"][0]["reason"]}]
    assert st["solver"]["status"] == "Solve_Succeeded" and st["solver"]["iterations"] > 0
    assert d["findings"][0]["text"] == "element 8: bending stiffness EI is 2.00 times the model's"
    assert max(d["element_errors"] if False else st["element_errors"], key=st["element_errors"].get) == "8"
    text = res.summary()
    assert "element 8: bending stiffness EI is 2.00 times the model's" in text


def test_bad_settings_are_input_errors(cantilever, sensors):
    test = simulate_test(cantilever, sensors, 3)
    with pytest.raises(InputError, match="between 0 and 1"):
        update(cantilever, test, Staged(r=(0.1, 1.2)))
    with pytest.raises(InputError, match="bounds"):
        Staged(bounds=(1.5, 3.0))


def test_more_measured_modes_than_the_model_has_is_an_error(sensors):
    from cre_nlp import Frame2D

    tiny = Frame2D.beam(1.8, 2, 2e11, 1e-4, 8.33e-10, 7800, rotary_inertia=False)
    test = simulate_test(Frame2D.beam(1.8, 15, 2e11, 1e-4, 8.33e-10, 7800), [(2, "uy")], 5)
    with pytest.raises(InputError, match="DOFs with mass"):
        update(tiny, test)
