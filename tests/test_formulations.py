"""The four correction formulations: one interface, the same answer on exact data."""
import pathlib

import numpy as np
import pytest

from cre_nlp import InputError
from cre_nlp.data.simulate import simulate_test
from cre_nlp.localize.error_map import localize
from cre_nlp.pipeline.settings import Staged
from cre_nlp.pipeline.update import update
from formulations import Correction, get, names

ALL = ("cre_joint", "cre_reduced", "cre_eliminated", "eigensensitivity")
SHARED = pathlib.Path(__file__).resolve().parents[2] / "shared" / "data"


@pytest.fixture(scope="module")
def exact(request):
    from conftest import L_BEAM, N_EL, RHO, SENSORS, A, E, I

    from cre_nlp import Frame2D

    beam = Frame2D.beam(L_BEAM, N_EL, E, A, I, RHO, clamp=0)
    pm = beam.parametric()
    test = simulate_test(beam.with_factors({(8, "I"): 2.0}), SENSORS, 5)
    return beam, pm, test, localize(pm, test, r=0.1)


def test_registry_names_and_unknown_name():
    assert names() == ALL
    for n in ALL:
        assert get(n).name == n
    with pytest.raises(InputError, match="unknown formulation 'nope'"):
        get("nope")


@pytest.mark.parametrize("name", ALL)
def test_each_recovers_the_cantilever_factor_from_the_nominal_model(exact, name):
    _, pm, test, L = exact
    j = pm.param_index((8, "I"))
    c = get(name).correct(pm, test, [j], np.zeros(pm.n_params), 0.1, [[0.05, 10.0]], L=L)
    assert isinstance(c, Correction)
    assert c.stats.success, c.stats.status
    assert 1 + c.p_active[0] == pytest.approx(2.0, rel=5e-3)  # required: 0.5 %; seen: < 1e-5
    assert c.stats.iterations > 0 and c.stats.seconds > 0


def test_all_four_agree_on_exact_data_with_two_free_parameters(exact):
    """I_8 (the truth, x2) and A_8 (truth x1) free together: every formulation gives the same pair."""
    _, pm, test, L = exact
    act = [pm.param_index((8, "I")), pm.param_index((8, "A"))]
    got = {n: 1 + get(n).correct(pm, test, act, np.zeros(pm.n_params), 0.1, [[0.05, 10.0]] * 2, L=L).p_active
           for n in ALL}
    for n, v in got.items():
        assert v == pytest.approx([2.0, 1.0], rel=5e-3), n
        assert v == pytest.approx(got["cre_joint"], rel=1e-3), n


@pytest.mark.parametrize("name", ALL)
def test_staged_update_with_each_formulation_finds_element_8(exact, name):
    beam, _, test, _ = exact
    res = update(beam, test, formulation=name)
    found = res.findings()
    assert [(f["element"], f["type"]) for f in found] == [(8, "I")]
    assert found[0]["factor"] == pytest.approx(2.0, rel=5e-3)


def test_cre_joint_formulation_object_reproduces_the_default(exact):
    """A cre_joint object given by the caller (reused NLP, dual warm start) and the
    default: same stages, same result (tests/test_pipeline.py: the same code)."""
    beam, _, test, _ = exact
    a = update(beam, test)
    b = update(beam, test, formulation=get("cre_joint"))
    assert np.allclose(a.p, b.p, rtol=0, atol=1e-6)
    assert [s.selected for s in a.stages] == [s.selected for s in b.stages]
    assert all(s.solver.iterations > 0 for s in b.stages if s.solver is not None)


@pytest.mark.parametrize("name", ["cre_eliminated", "eigensensitivity"])
def test_sparse_selection_corrects_with_any_full_field_formulation(exact, name):
    beam, _, test, _ = exact
    res = update(beam, test, strategy=Staged(selection="sparse"), formulation=name)
    found = res.findings()
    assert [(f["element"], f["type"]) for f in found] == [(8, "I")]
    assert found[0]["factor"] == pytest.approx(2.0, rel=5e-3)


def test_reduced_formulation_rejects_sparse_selection_and_extensions(exact):
    from cre_nlp.errors import InputError

    beam, _, test, _ = exact
    with pytest.raises(InputError, match="greedy selection"):
        update(beam, test, strategy=Staged(selection="sparse"), formulation="cre_reduced")
    from cre_nlp.hypotheses.frame import hypothesis_model

    with pytest.raises(InputError, match="extension hypotheses"):
        update(hypothesis_model(beam, kinds=("element", "support_spring")), test, formulation="cre_reduced")


def test_eliminated_gradient_matches_finite_differences(exact):
    _, pm, test, L = exact
    act = [pm.param_index((8, "I")), pm.param_index((8, "A")), pm.param_index((3, "I"))]
    f = get("cre_eliminated").objective_and_gradient(pm, test, act, np.zeros(pm.n_params), 0.1, L.G, L.um,
                                                     L.sensor_idx)
    x = np.array([0.3, 0.1, -0.2])
    _, g = f(x)
    h = 1e-6
    fd = [(f(x + h * e)[0] - f(x - h * e)[0]) / (2 * h) for e in np.eye(3)]
    assert g == pytest.approx(fd, rel=1e-4)


def test_eigensensitivity_jacobian_matches_finite_differences(exact):
    _, pm, test, L = exact
    es = get("eigensensitivity")
    act = [pm.param_index((8, "I")), pm.param_index((5, "A"))]
    p = np.zeros(pm.n_params)
    p[act] = [0.2, -0.1]
    _, S, _ = es.residuals(pm, test, p, L.sensor_idx, 9, active=act)
    h = 1e-6
    for k, j in enumerate(act):
        e = np.zeros(pm.n_params)
        e[j] = h
        fd = (es.residuals(pm, test, p + e, L.sensor_idx, 9, False)[0]
              - es.residuals(pm, test, p - e, L.sensor_idx, 9, False)[0]) / (2 * h)
        assert np.max(np.abs(fd - S[:, k])) < 1e-4 * np.max(np.abs(S[:, k]))


def test_cre_joint_formulation_reuses_its_compiled_nlp(exact):
    _, pm, test, L = exact
    f = get("cre_joint")
    j = pm.param_index((8, "I"))
    f.correct(pm, test, [j], np.zeros(pm.n_params), 0.1, [[0.05, 10.0]], L=L)
    nlp = next(iter(f._nlps.values()))
    p = np.zeros(pm.n_params)
    p[j] = 0.5
    c = f.correct(pm, test, [j], p, 0.1, [[0.05, 10.0]], L=L)
    assert next(iter(f._nlps.values())) is nlp
    assert 1 + c.p_active[0] == pytest.approx(2.0, rel=1e-4)


def _map_difference(pm, test, r=0.1):
    L = localize(pm, test, r=r)
    red = get("cre_reduced")
    Lr = localize(pm, test, r=r, p=np.zeros(pm.n_params), sensor_idx=L.sensor_idx, basis=red.basis)
    return (float(np.max(np.abs(Lr.zone_eps - L.zone_eps)) / L.zone_eps.max()), L, Lr,
            red.basis.last.size)


def test_reduced_error_map_agrees_with_the_full_field_map_cantilever(exact):
    _, pm, test, _ = exact
    d, L, Lr, size = _map_difference(pm, test)
    assert size < pm.n_dofs
    assert d < 1e-4  # seen 1.8e-5 (basis 16 of 45 DOFs)
    assert Lr.eps == pytest.approx(L.eps, rel=1e-6)
    assert list(Lr.ranking()[:5]) == list(L.ranking()[:5])


@pytest.mark.skipif(not SHARED.is_dir(), reason="../shared/data is not beside the checkout")
def test_reduced_error_map_agrees_with_the_full_field_map_truss():
    """HYPOTHETICAL truss geometry (cases/garteur_truss.py)."""
    from cre_nlp.cli.run import load_case

    case = load_case(str(pathlib.Path(__file__).resolve().parents[1] / "cases" / "garteur_truss.py"))
    pm = case.model.parametric()
    d, L, Lr, _ = _map_difference(pm, case.test)
    assert d < 2e-3  # seen 8.8e-7 (basis 164 of 216 DOFs); 6.7e-4 before the block Krylov enrichment
    assert list(Lr.ranking()[:5]) == list(L.ranking()[:5])


def test_reduced_on_a_larger_frame_matches_full_field_and_recovers_the_change():
    """~5,000-DOF building frame, one base column's I halved, 10 modes, 40 sensors."""
    from benchmarks.bench_core import (
        building_frame,
        frame_for_dofs,
        frame_sensors,
        measured_modes,
    )

    nb, ns, nsub = frame_for_dofs(5000)
    frame, info = building_frame(nb, ns, nsub)
    pm = frame.parametric()
    real = frame.with_factors({(info["base_column"], "I"): 0.5}).parametric(parameters=[])
    test = measured_modes(real, frame_sensors(info, nb, ns, 40), 10)
    d, _, _, size = _map_difference(pm, test)
    assert d < 2e-3 and size < 200
    res = update(frame, test, formulation=get("cre_reduced"), noise_floor_draws=0,
                 strategy=Staged(max_stages=2))
    found = res.findings()
    assert found and (found[0]["element"], found[0]["type"]) == (info["base_column"], "I")
    assert found[0]["factor"] == pytest.approx(0.5, rel=5e-3)


@pytest.mark.parametrize("measurement", ["guyan", "matrix", "diagonal"])
def test_cre_joint_analytic_derivatives_equal_casadi_ad(measurement):
    """The written-out Lagrangian Hessian (default), constraint Jacobian and objective
    gradient against CasADi's AD ones, at a random point, multipliers and NLP parameters:
    I and A (stiffness and mass) free, orthogonality constraints on, both measurement norms."""
    from conftest import L_BEAM, N_EL, RHO, SENSORS, A, E, I

    from cre_nlp import Frame2D
    from formulations.cre_joint import JointNLP

    beam = Frame2D.beam(L_BEAM, N_EL, E, A, I, RHO, clamp=0)
    test = simulate_test(beam.with_factors({(8, "I"): 2.0}), SENSORS, 5, noise=(0.01, 0.03), seed=1)
    pm = beam.parametric()
    p = np.zeros(pm.n_params)
    act = [pm.param_index((8, "I")), pm.param_index((8, "A")), pm.param_index((3, "A"))]
    L = localize(pm, test, r=0.1, p=p, weighting="guyan" if measurement == "guyan" else "std")
    a = JointNLP(pm, test, act, p, L.sensor_idx, measurement=measurement, hessian="analytic")
    b = JointNLP(pm, test, act, p, L.sensor_idx, measurement=measurement, hessian="casadi")
    rng = np.random.default_rng(0)
    args = (rng.standard_normal(a.solver.size_in(0)[0]), rng.standard_normal(a.solver.size_in(1)[0]), 0.7,
            rng.standard_normal(a.n_g))
    Ha = np.triu(a.solver.get_function("nlp_hess_l")(*args).full())
    Hb = np.triu(b.solver.get_function("nlp_hess_l")(*args).full())
    assert np.array_equal(Ha != 0, Hb != 0)
    assert np.max(np.abs(Ha - Hb)) <= 1e-12 * np.max(np.abs(Hb))
    # the constraints' Jacobian with the orthogonality rows written out, against CasADi's
    Ja = a.solver.get_function("nlp_jac_g")(*args[:2])[1].full()
    Jb = b.solver.get_function("nlp_jac_g")(*args[:2])[1].full()
    at_p = 2 * a.n * a.q + np.arange(len(act))  # x = [U, V, p(, Z)]
    assert a.n_orth == 10 and np.count_nonzero(Ja[-a.n_orth:, at_p])  # the mass terms are there
    assert np.array_equal(Ja != 0, Jb != 0)
    assert np.max(np.abs(Ja - Jb)) <= 1e-12 * np.max(np.abs(Jb))
    # the objective's gradient written out, against CasADi's
    grad = a.solver.get_function("nlp_grad_f")
    assert grad.sparsity_out(1).is_dense()  # IPOPT reads it as a dense array
    fa, ga = (v.full().ravel() for v in grad(*args[:2]))
    fb, gb = (v.full().ravel() for v in b.solver.get_function("nlp_grad_f")(*args[:2]))
    assert fa == pytest.approx(fb, rel=1e-14) and np.count_nonzero(ga[at_p]) == len(act)
    assert np.max(np.abs(ga - gb)) <= 1e-12 * np.max(np.abs(gb))


def test_cre_joint_mode_blocks_hessian_same_solution():
    """The default Hessian ("mode_blocks": the exact one without the orthogonality
    curvature between modes) has no u_i u_j block, and IPOPT reaches the same KKT point
    as with the exact Hessian: the same parameters and fields to the solver's tolerance."""
    from conftest import L_BEAM, N_EL, RHO, SENSORS, A, E, I

    from cre_nlp import Frame2D
    from formulations.cre_joint import JointNLP

    beam = Frame2D.beam(L_BEAM, N_EL, E, A, I, RHO, clamp=0)
    test = simulate_test(beam.with_factors({(8, "I"): 2.0, (3, "A"): 0.8}), SENSORS, 5, noise=(0.01, 0.03),
                         seed=1)
    pm = beam.parametric()
    p = np.zeros(pm.n_params)
    act = [pm.param_index((8, "I")), pm.param_index((3, "A"))]
    L = localize(pm, test, r=0.1, p=p, weighting="std")
    sols, hnnz = {}, {}
    for h in ("mode_blocks", "analytic"):
        nlp = JointNLP(pm, test, act, p, L.sensor_idx, measurement="matrix", hessian=h)
        n, q = nlp.n, nlp.q
        H = nlp.solver.get_function("nlp_hess_l").sparsity_out(0)
        hnnz[h] = H.nnz()
        rows, cols = (np.asarray(v) for v in H.get_triplet())
        u = (rows < n * q) & (cols < n * q)
        cross = np.count_nonzero(u & (rows // n != cols // n))
        assert (cross == 0) == (h == "mode_blocks")
        sols[h] = nlp.solve(p[act], L.U, L.V, L.um, L.G, 0.1, lb=-0.9, ub=9.0)
        assert sols[h].stats.success
    a, b = sols["mode_blocks"], sols["analytic"]
    assert a.orthogonality_residual < 1e-8
    assert np.allclose(a.p_active, b.p_active, rtol=0, atol=1e-7)
    assert np.max(np.abs(a.U - b.U)) <= 1e-6 * np.max(np.abs(b.U))
    # the std weighting's diagonal norm as a diagonal: a diagonal block in the Hessian, the same solution
    d = JointNLP(pm, test, act, p, L.sensor_idx, measurement="diagonal")
    m = len(L.sensor_idx)
    dense_block = m * (m + 1) // 2 - m  # the upper triangle's off-diagonal part of each mode's G block
    assert d.solver.get_function("nlp_hess_l").sparsity_out(0).nnz() <= hnnz["mode_blocks"] - q * dense_block + q * m
    c = d.solve(p[act], L.U, L.V, L.um, L.G, 0.1, lb=-0.9, ub=9.0)
    assert c.stats.success and np.allclose(c.p_active, a.p_active, rtol=0, atol=1e-7)
    assert np.max(np.abs(c.U - a.U)) <= 1e-6 * np.max(np.abs(a.U))
    with pytest.raises(ValueError, match="diagonal"):
        d.solve(p[act], L.U, L.V, L.um, L.G + 1e-3 * np.max(L.G), 0.1, lb=-0.9, ub=9.0)


def test_no_formulation_imports_the_selection():
    """A formulation never reaches into select/ (the reduced basis is a localization back-end,
    ``cre_nlp.localize.reduced``; its scores are ``cre_nlp.select.scoring.score_in_basis``)."""
    import ast

    root = pathlib.Path(__file__).resolve().parents[1] / "formulations"
    found = []
    for path in sorted(root.glob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                     else [node.module or ""] if isinstance(node, ast.ImportFrom) else [])
            found += [(path.name, n) for n in names if n == "cre_nlp.select" or n.startswith("cre_nlp.select.")]
    assert found == []


def test_reduced_basis_is_a_localization_back_end(exact):
    """``localize(..., basis=form.basis)`` is the stages' localization of ``cre_reduced``: the
    basis of the last localization is kept, and a second call at the same p reuses it."""
    _, pm, test, L = exact
    red = get("cre_reduced")
    p = np.zeros(pm.n_params)
    L1 = localize(pm, test, r=0.1, p=p, sensor_idx=L.sensor_idx, basis=red.basis)
    b = red.basis.last
    L2 = localize(pm, test, r=0.1, p=p, sensor_idx=L.sensor_idx, basis=red.basis)
    assert red.basis.last is b and b.size < pm.n_dofs
    assert np.array_equal(L1.zone_eps, L2.zone_eps) and L1.U.shape == L.U.shape
