"""Candidate scoring on one factorization per mode: the bordered spring scores equal
the per-spring models they replace, the first-order ranking is the limit of the exact
score, and the ordered KKT factorization gives the pivoting LU's solution."""
import numpy as np
import pytest

from cre_nlp.data.simulate import MODERATE_NOISE, simulate_test
from cre_nlp.hypotheses.frame import extend
from cre_nlp.lab.structures import EFFECTS, building, building_sensors, simulated
from cre_nlp.localize.error_map import localize, measurement_norm
from cre_nlp.localize.kkt import CRESystem
from cre_nlp.localize.working import working
from cre_nlp.select.greedy import SPRING_SCREEN_REF
from cre_nlp.select.scoring import Screener, SpringScorer

R = 0.1
SPRING_EFFECTS = [e for e in EFFECTS if e.structure == "portal" and e.name in ("flexible joint", "flexible support")]


def _stage(effect, noise=(0.0, 0.0)):
    model, test = simulated(effect, noise=noise, seed=0)
    ext, cands = extend(model)
    pm = ext.parametric(cands)
    w = working(pm)
    p = np.zeros(pm.n_params)
    L = localize(w.model, test, r=R, p=w.p(p), sensor_idx=w.model.sensor_index(test.sensors))
    return pm, test, w, p, L


def _released_alone(pm, test, L, p, j):
    """The reference: spring j released in its own working model, localized and screened."""
    wj = working(pm, [j], {j: SPRING_SCREEN_REF})
    pj = p.copy()
    pj[j] = SPRING_SCREEN_REF - 1.0
    qj = wj.p(pj)
    Lj = localize(wj.model, test, r=R, p=qj, sensor_idx=wj.model.sensor_index(test.sensors), G=L.G)
    kj = wj.index(j)
    scr = Screener(wj.model, test, Lj, qj)
    rem, fac = scr.best(kj, tuple(wj.bounds((0.05, 10.0))[kj]))
    c = R / (1 - R)
    e2 = float(c * np.einsum("ij,ij->", L.G @ L.um, L.um - L.U[L.sensor_idx, :]))
    return max(0.0, (e2 - float(scr.base.sum()) * (1 - rem)) / e2), fac * SPRING_SCREEN_REF


@pytest.mark.parametrize("effect", SPRING_EFFECTS, ids=[e.name for e in SPRING_EFFECTS])
@pytest.mark.parametrize("noise", [(0.0, 0.0), MODERATE_NOISE], ids=["exact", "noisy"])
def test_bordered_spring_scores_equal_the_per_spring_models(effect, noise):
    pm, test, w, p, L = _stage(effect, noise)
    scorer = SpringScorer(pm, w, test, L, p)
    scorer.prepare(w.rigid)
    for j in w.rigid:
        rem, fac = scorer.best(j, pm.parameters[j].bounds, SPRING_SCREEN_REF)
        ref_rem, ref_fac = _released_alone(pm, test, L, p, j)
        assert rem == pytest.approx(ref_rem, abs=1e-8), pm.parameters[j].key
        if ref_rem > 1e-3:  # a flat objective has no meaningful optimum
            assert fac == pytest.approx(ref_fac, rel=1e-6), pm.parameters[j].key
    # the hidden spring is the best one, released alone
    hidden = effect.expected()[0].location
    best = max(w.rigid, key=lambda j: scorer.best(j, pm.parameters[j].bounds, SPRING_SCREEN_REF)[0])
    assert pm.parameters[best].describe().items() >= hidden.items()


@pytest.mark.parametrize("effect", SPRING_EFFECTS, ids=[e.name for e in SPRING_EFFECTS])
def test_bordered_spring_terms_from_the_inverse_block_equal_the_solves(effect):
    """Springs reserved on a sparse system: their terms come from its block of A^-1 (and the
    sensor term from x0), equal to those of two solves per spring."""
    pm, test, w, p, L = _stage(effect, MODERATE_NOISE)
    by_solves = SpringScorer(pm, w, test, L, p)
    by_block = SpringScorer(pm, w, test, L, p)
    for scorer in (by_solves, by_block):
        scorer.system = CRESystem(w.model.K(w.p(p)), w.model.M(w.p(p)), test.lam, L.sensor_idx, L.G,
                                  R / (1 - R), method="direct")
    assert by_block.system.blocks_by_schur()
    by_block.system.reserve(by_block.rows(w.rigid))
    for i in range(test.n_modes):  # a few unknowns, as the candidates' screener asks for its own
        by_block.system.inverse_block(i, by_block.rows(w.rigid)[:3])
    by_solves.prepare(w.rigid)
    by_block.prepare(w.rigid)
    assert all(by_block.system.covers(i, by_block.rows(w.rigid)) for i in range(test.n_modes))
    assert not any(by_solves.system.covers(i, by_solves.rows(w.rigid)) for i in range(test.n_modes))
    for k in range(len(w.rigid)):
        for a, b in zip(by_block._cache[k], by_solves._cache[k]):
            assert np.allclose(a, b, rtol=1e-8, atol=1e-10 * np.abs(b).max()), pm.parameters[w.rigid[k]].key
    for j in w.rigid:
        bounds = pm.parameters[j].bounds
        assert by_block.best(j, bounds, SPRING_SCREEN_REF)[0] == pytest.approx(
            by_solves.best(j, bounds, SPRING_SCREEN_REF)[0], abs=1e-9)


@pytest.mark.parametrize("effect", SPRING_EFFECTS, ids=[e.name for e in SPRING_EFFECTS])
def test_first_order_spring_rank_is_the_stiff_limit_of_the_exact_score(effect):
    """first_order() * kdd = lim k (E^2(rigid) - E^2(k)) as k -> infinity."""
    pm, test, w, p, L = _stage(effect)
    scorer = SpringScorer(pm, w, test, L, p)
    g = scorer.first_order()
    base = float(scorer.base.sum())
    for k, j in enumerate(w.rigid):
        limit = g[k] * scorer.kdd[k]
        gaps = []
        for f0 in (1e-3, 1e-2):  # springs 1e3 and 1e4 times their DOF's own stiffness
            drop = base - float(scorer.objective(j, np.zeros(1), f0)[0])
            gaps.append(abs(pm.parameters[j].scale * f0 * drop - limit))
        # first order: the gap shrinks like 1/k (x10 stiffer: about 10x smaller)
        assert gaps[1] <= 0.2 * gaps[0] + 1e-9 * base * pm.parameters[j].scale, pm.parameters[j].key
        assert gaps[1] <= 5e-3 * abs(limit) + 1e-9 * base * pm.parameters[j].scale, pm.parameters[j].key


@pytest.mark.parametrize("weighting", ["guyan", "std"])
def test_ordered_factorization_gives_the_pivoting_lu_solution(weighting):
    model = building(5, 3)  # 153 DOFs: the "direct" method
    test = simulate_test(model.with_factors({(40, "I"): 0.8}), list(building_sensors(5, 3)), 6,
                         noise=MODERATE_NOISE, seed=1)
    pm = model.parametric()
    idx = pm.sensor_index(test.sensors)
    G = measurement_norm(pm.factor_K(), pm.n_dofs, idx, test, weighting)
    ordered = CRESystem(pm.K(), pm.M(), test.lam, idx, G, R / (1 - R), method="direct", lu_K=pm.factor_K())
    _assert_gives_the_pivoting_lu_solution(ordered, test.n_modes, "ordered")


def _assert_gives_the_pivoting_lu_solution(system, n_modes, kind):
    """Every mode's factorization is of ``kind`` and solves as the pivoting LU does (1e-9)."""
    rhs = np.random.default_rng(0).standard_normal((2 * system.n, 5))
    for i in range(n_modes):
        x = system.solve(i, rhs)
        assert system._fac[i][0] == kind
        ref = system.factor(i, pivoting=True)[1].solve(rhs)
        assert np.abs(x - ref).max() <= 1e-9 * np.abs(ref).max()


def _guyan_system(monkeypatch, sensors_from=10):
    """The 153-DOF frame's KKT systems with the Guyan norm, the augmented factorization on
    from ``sensors_from`` sensors (21 here)."""
    from cre_nlp.localize import kkt

    monkeypatch.setattr(kkt, "AUGMENTED_SENSORS", sensors_from)
    model = building(5, 3)
    test = simulate_test(model.with_factors({(40, "I"): 0.8}), list(building_sensors(5, 3)), 6,
                         noise=MODERATE_NOISE, seed=1)
    pm = model.parametric()
    idx = pm.sensor_index(test.sensors)
    G = measurement_norm(pm.factor_K(), pm.n_dofs, idx, test, "guyan")
    return pm, test, idx, G, (lambda: CRESystem(pm.K(), pm.M(), test.lam, idx, G, R / (1 - R), method="direct",
                                                lu_K=pm.factor_K()))


def test_guyan_norm_is_recognised_only_when_it_is_the_reduction_of_K():
    from cre_nlp.localize.kkt import is_guyan

    model = building(5, 3)
    pm = model.parametric()
    test = simulate_test(model, list(building_sensors(5, 3)), 6, noise=(0.0, 0.0), seed=0)
    idx = pm.sensor_index(test.sensors)
    G = measurement_norm(pm.factor_K(), pm.n_dofs, idx, test, "guyan")
    assert is_guyan(pm.K(), idx, G)
    assert not is_guyan(pm.K(), idx, 1.001 * G)  # 0.1 % off: another stiffness's reduction
    assert not is_guyan(pm.K(), idx, np.diag(np.diag(G)))
    assert not is_guyan(pm.K(), idx[:-1], G[:-1, :-1])  # not the reduction on fewer sensors


def test_augmented_guyan_factorization_gives_the_pivoting_lu_solution(monkeypatch):
    pm, test, idx, G, make = _guyan_system(monkeypatch)
    _assert_gives_the_pivoting_lu_solution(make(), test.n_modes, "augmented")
    # a norm that is not K's reduction keeps the dense block
    other = CRESystem(pm.K(), pm.M(), test.lam, idx, 1.01 * G, R / (1 - R), method="direct", lu_K=pm.factor_K())
    other.solve(0, np.ones(2 * pm.n_dofs))
    assert other._fac[0][0] == "ordered"


@pytest.mark.parametrize("augmented", [True, False])
def test_inverse_block_from_the_trailing_factors_equals_the_solves(monkeypatch, augmented):
    pm, test, _, _, make = _guyan_system(monkeypatch, sensors_from=10 if augmented else 10**6)
    n = pm.n_dofs
    dofs = np.array([3, 17, 18, 40, 41, 42, 90, n - 1])
    rows = np.concatenate([dofs, n + dofs])[::-1]  # any order
    e = np.zeros((2 * n, len(rows)))
    e[rows, np.arange(len(rows))] = 1.0
    fresh, solved = make(), make()
    for i in range(test.n_modes):
        block = fresh.inverse_block(i, rows)  # a new factorization: its trailing block
        assert fresh._fac[i][0] == ("augmented" if augmented else "ordered")
        assert np.array_equal(np.sort(fresh._fac[i][2][-len(rows):]), np.sort(rows))
        ref = solved.solve(i, e)[rows]
        assert np.abs(block - ref).max() <= 1e-9 * np.abs(ref).max()
        again = solved.inverse_block(i, rows)  # already factorized: by solves
        assert np.abs(again - ref).max() <= 1e-12 * np.abs(ref).max()
        # the reordered factorization serves every later solve
        rhs = np.random.default_rng(i).standard_normal(2 * n)
        assert np.abs(fresh.solve(i, rhs) - solved.solve(i, rhs)).max() <= 1e-9 * np.abs(solved.solve(i, rhs)).max()


def test_guyan_stiffness_from_the_trailing_factors_equals_the_inverse_flexibility():
    from cre_nlp.localize.error_map import SCHUR_SENSORS, guyan_stiffness

    model = building(7, 11)  # 759 DOFs, 99 sensors
    pm = model.parametric(parameters=[])
    idx = pm.sensor_index(list(building_sensors(7, 11)))
    assert len(idx) >= SCHUR_SENSORS
    lu = pm.factor_K()
    by_schur = guyan_stiffness(lu, pm.n_dofs, idx, pm.K())
    by_solves = guyan_stiffness(lu, pm.n_dofs, idx)
    assert np.abs(by_schur - by_solves).max() <= 1e-10 * np.abs(by_solves).max()
    assert np.array_equal(by_schur, by_schur.T)


@pytest.mark.parametrize("name", ["stiffness up", "flexible joint", "missing mass"])
def test_a_single_picks_score_is_the_share_its_start_removes(monkeypatch, name):
    """The stage's check takes a single greedy pick's exact score as the share removed at the
    correction's start: it equals the relocalization there with the stage's norm."""
    from cre_nlp.pipeline import update as strategy
    from cre_nlp.pipeline.diagnose import diagnose

    pairs, expected = [], strategy._expected_removal

    def both(loc, L, plan, r):
        start = loc.localize(plan.p_start, plan.active, plan.refs, r, G=L.G)
        pairs.append((expected(loc, L, plan, r), 1.0 - start.objective / L.objective, len(plan.picked)))
        return pairs[-1][0]

    monkeypatch.setattr(strategy, "_expected_removal", both)
    effect = next(e for e in EFFECTS if e.structure == "portal" and e.name == name)
    model, test = simulated(effect, noise=MODERATE_NOISE, seed=0)
    diagnose(model, test, draws=0)
    assert pairs and all(n == 1 for *_, n in pairs)
    for score, relocalized, _ in pairs:
        assert 0.5 < relocalized < 1.0 and score == pytest.approx(relocalized, abs=1e-9)


def test_one_selector_interface():
    """Greedy and sparse selection behind one ``Selector`` interface, resolved by name."""
    from cre_nlp import InputError
    from cre_nlp.select import GreedySelector, Selector, SparseSelector, selector

    assert isinstance(selector("greedy"), GreedySelector) and isinstance(selector("sparse"), SparseSelector)
    for name in ("greedy", "sparse"):
        s = selector(name)
        assert isinstance(s, Selector) and s.name == name
    with pytest.raises(InputError, match="unknown selection 'nope'; choose from greedy, sparse"):
        selector("nope")
