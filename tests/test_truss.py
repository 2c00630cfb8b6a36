"""Hidden modifications of the HYPOTHETICAL truss (cases/garteur_truss.py) are
recovered noise-free by the sparse selection: the right parameters with factors
within 2%, and no other parameter moved by more than 2%.

About 4-7 s per case here (10 modes, 78 sensors, 156 candidates), the
paper's Table 1 (11 parameters at once) included; the file about 35 s.
"""
import pathlib

import pytest

from cre_nlp.cli.run import load_case
from cre_nlp.data.simulate import simulate_test
from cre_nlp.pipeline.settings import Staged
from cre_nlp.pipeline.update import update

ROOT = pathlib.Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared" / "data"

HIDDEN = [
    {(20, "I"): 0.5},  # one diagonal element of the tip bay
    {(70, "I"): 0.7},  # bay 1, next to the wall
    {(33, "I"): 0.6, (45, "A"): 1.3},  # two effects of both kinds in bay 2
    {(6, "A"): 2.0, (9, "A"): 0.7},  # A_9 is what the greedy selection takes for A_6's effect
    {(12, "I"): 1.4, (13, "I"): 1.4},  # two neighbours meeting at a node
]


@pytest.fixture(scope="module")
def case():
    if not SHARED.is_dir():
        pytest.skip("../shared/data is not beside the checkout")
    return load_case(str(ROOT / "cases" / "garteur_truss.py"))


def _check(res, hidden, tol=0.02):
    fac = {par.key: 1.0 + float(res.p[j]) for j, par in enumerate(res.model.parameters)}
    for key, f in hidden.items():
        assert fac[key] == pytest.approx(f, rel=tol), key
    moved = {k: f for k, f in fac.items() if k not in hidden and abs(f - 1.0) > tol}
    assert moved == {}


@pytest.mark.parametrize("hidden", HIDDEN, ids=["+".join(f"{t}{e}x{f}" for (e, t), f in h.items()) for h in HIDDEN])
def test_noise_free_hidden_modification_is_recovered(case, hidden):
    test = simulate_test(case.model.with_factors(hidden), sensors=case.SENSORS, n_modes=10)
    res = update(case.model, test, Staged(max_stages=3, selection="sparse"))
    _check(res, hidden)
    assert res.global_error_final < 1e-3 * res.global_error_initial


def test_table_1_is_recovered(case):
    res = case.run()
    _check(res, case.TABLE_1)
    text = case.tables(res)
    assert "Table 5" in text and "more than 2% of the simulated factor: none" in text


# The cantilever of the paper's Fig. 1 (tests/conftest.py): two simultaneous effects that the
# greedy selection gets wrong (it picks A_14 first and ends on three wrong parameters)
def test_sparse_selection_finds_the_cantilever_two_effect_case(cantilever, sensors):
    hidden = {(2, "I"): 0.7, (13, "A"): 1.4}
    test = simulate_test(cantilever.with_factors(hidden), sensors, 5)
    _check(update(cantilever, test, Staged(selection="sparse")), hidden)


@pytest.mark.parametrize("seed", [0, 1])
def test_sparse_selection_frees_nothing_from_noise_alone(cantilever, sensors, seed):
    from cre_nlp.data.simulate import MODERATE_NOISE

    res = update(cantilever, simulate_test(cantilever, sensors, 5, noise=MODERATE_NOISE, seed=seed),
                 Staged(selection="sparse"))
    assert res.findings() == []
    assert "noise alone" in res.stop_reason


def test_table_1_is_recovered_from_the_command_line_as_exact_data(case, tmp_path, capsys):
    """``cre-nlp update MODEL TEST --noise 0 0`` (a test without std, stated exact; without it
    update assumes 0.5 % / 3 %): the default selection ("auto" -> sparse for exact data)
    recovers Table 1 (HYPOTHETICAL geometry): every factor within 1 %, nothing else beyond 2 %."""
    import json

    from cre_nlp.cli.app import main
    from cre_nlp.io import models as io
    from cre_nlp.io import testfiles

    model, test, out = tmp_path / "truss.json", tmp_path / "truss_test.json", tmp_path / "report.json"
    io.save_model(model, case.model)
    testfiles.save_test(test, simulate_test(case.model.with_factors(case.TABLE_1), sensors=case.SENSORS, n_modes=10))
    assert main(["update", str(model), str(test), "--noise", "0", "0", "--json", str(out), "--quiet"]) == 0
    capsys.readouterr()
    found = {(f["element"], f["type"]): f["factor"] for f in json.loads(out.read_text())["findings"]}
    assert set(found) >= set(case.TABLE_1)
    for key, f in case.TABLE_1.items():
        assert found[key] == pytest.approx(f, rel=0.01), key
    assert {k: f for k, f in found.items() if k not in case.TABLE_1 and abs(f - 1) > 0.02} == {}
