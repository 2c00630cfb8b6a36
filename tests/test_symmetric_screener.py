"""cre_nlp.select.symmetric: the closed-form screener for PSD stiffness parameters and a
diagonal mass gives the numbers of the Woodbury Screener (and of a direct KKT solve).

(a) a portal frame split into substructures (ParametricModel.from_matrices), lumped mass
    with massless rotations; (b) the SMU footbridge (skipped without its data, read from
    ../shared/data/smu-ywang-structures/steel_pedestrian_bridge or $CRE_NLP_SMU_DATA).
"""
import dataclasses
import importlib.util
import os
import pathlib
import time

import numpy as np
import pytest
import scipy.sparse as sp
from threadpoolctl import threadpool_limits

from cre_nlp.data.simulate import simulate_test
from cre_nlp.errors import SolverError
from cre_nlp.lab.structures import PORTAL_SENSORS, portal
from cre_nlp.localize.error_map import localize, objective_at
from cre_nlp.model.parametric import ParametricModel, coo_from_blocks
from cre_nlp.select import scoring
from cre_nlp.select.scoring import Screener
from cre_nlp.select.symmetric import (
    NotApplicableError,
    SingularShiftError,
    SymmetricScreener,
    SymmetricScreenerError,
    psd_factors,
)

ROOT = pathlib.Path(__file__).resolve().parents[1]
DATA = pathlib.Path(os.environ.get("CRE_NLP_SMU_DATA") or ROOT.parent / "shared" / "data" / "smu-ywang-structures"
                    / "steel_pedestrian_bridge")
HAVE_DATA = all((DATA / f).is_file() for f in ("SteelPedestrianBridgeExp.mat", "ExpModeInfo_FEM.mat"))

#: element positions (0-based, elements 1-20 of the portal frame) of each substructure
GROUPS = {"left column": range(6), "beam, left half": range(6, 10), "beam, right half": range(10, 14),
          "right column": range(14, 20)}
DELTAS = np.array([-0.6, -0.2, 0.05, 0.4, 3.0])


@pytest.fixture(autouse=True, scope="module")
def _one_blas_thread():
    with threadpool_limits(1):
        yield


def substructures(mass="lumped", rotary=False, extra=()):
    """Portal frame as substructure stiffness parts; ``extra``: more (name, dK) parts."""
    frame = dataclasses.replace(portal(), mass=mass, rotary_inertia=rotary)
    nominal = frame.parametric()
    index, _ = frame.dof_map()
    edofs = frame.element_dofs(index)
    ka, kb, _ = frame.element_parts()
    n = nominal.n_dofs

    def part(pos, blocks):
        pos = list(pos)
        return coo_from_blocks(edofs[pos], blocks[pos], n)

    parts = [(nm, part(pos, ka + kb)) for nm, pos in GROUPS.items()]
    # overlapping parts of other ranks: the beam's bending, one element, the whole frame, a spring
    parts.append(("beam bending", part(range(6, 14), kb)))
    parts.append(("element 7", part([6], ka + kb)))
    parts.append(("whole frame", part(range(20), ka + kb)))
    top = index[(6, "ux")]
    parts.append(("spring", sp.csc_matrix(([2e7], ([top], [top])), shape=(n, n))))
    parts += list(extra)
    return ParametricModel.from_matrices(nominal.K0, nominal.M0, parts, dof_labels=nominal.dof_labels,
                                         name="portal substructures")


@pytest.fixture(scope="module")
def model():
    return substructures()


@pytest.fixture(scope="module")
def measured(model):
    # the real structure: softer left beam half, stiffer right column; noisy frequencies and shapes
    p_real = np.array([0.0, -0.3, 0.0, 0.15, 0.0, 0.0, 0.0, 0.5])
    return simulate_test(model, sensors=list(PORTAL_SENSORS), n_modes=5, noise=(0.005, 0.03), seed=3, p=p_real)


@pytest.mark.parametrize("p", [np.zeros(8), np.array([0.1, -0.2, 0.05, 0.0, 0.3, -0.1, 0.02, 1.5])],
                         ids=["nominal", "moved"])
def test_agrees_with_screener(model, measured, p):
    assert SymmetricScreener.applies(model)
    L = localize(model, measured, r=0.3, p=p)
    lib = Screener(model, measured, L, p)
    sym = SymmetricScreener(model, measured, L, p)
    assert sym.base == pytest.approx(lib.base, rel=1e-9)
    for j in range(model.n_params):
        assert sym.objective(j, DELTAS) == pytest.approx(lib.objective(j, DELTAS), rel=1e-8), j
        for bounds in ((0.05, 10.0), (0.5, 1.5)):
            # the same search on objectives equal to 1e-8: Brent's path may part at round-off, so
            # the best factors agree to the search's resolution on log(factor) (SEARCH_XTOL) and the
            # shares, flat at the minimum, far closer
            (rs, fs), (rl, fl) = sym.best(j, bounds), lib.best(j, bounds)
            assert rs == pytest.approx(rl, rel=1e-6, abs=1e-12), (j, bounds)
            assert fs == pytest.approx(fl, rel=5 * scoring.SEARCH_XTOL), (j, bounds)
    # and a direct solve of the KKT systems with p_j changed
    for j in (1, 4, 5, 6, 7):
        for d in (-0.25, 0.8):
            q = p.copy()
            q[j] += d
            direct = objective_at(model, measured, q, L.r, L.sensor_idx, L.G)
            assert sym.objective(j, [d])[0] == pytest.approx(direct, rel=1e-8)


def test_sparse_path_and_precomputed_factors(model, measured):
    L = localize(model, measured, r=0.3)
    p = np.zeros(model.n_params)
    factors = SymmetricScreener.psd_factors(model)
    dense = SymmetricScreener.from_factors(model, measured, L, p, factors, method="dense")
    sparse = SymmetricScreener.from_factors(model, measured, L, p, factors, method="sparse")
    assert sparse.base == pytest.approx(dense.base, rel=1e-9)
    for j in range(model.n_params):
        assert sparse.objective(j, DELTAS) == pytest.approx(dense.objective(j, DELTAS), rel=1e-9)
    # the factors: dK_j = B B^T on the part's DOFs (rank 18 for a 6-element column, 1 for the spring)
    for j in range(model.n_params):
        dofs, B = factors[j]
        dk = model.parameters[j].dK_sparse.toarray()
        assert dk[np.ix_(dofs, dofs)] == pytest.approx(B @ B.T, abs=1e-9 * np.abs(dk).max())
        assert np.abs(dk).sum() == pytest.approx(np.abs(dk[np.ix_(dofs, dofs)]).sum())
    assert [B.shape[1] for _, B in factors] == [18, 12, 12, 18, 16, 3, 57, 1]
    # every way of evaluating a trial is used: rank-2 rho update, Gram form, Y form
    kinds = {(d[0], d[0] == "full" and d[3] is None) for j in range(model.n_params) for d in dense._decomposition(j)}
    assert kinds == {("low", False), ("full", True), ("full", False)}


def test_applies_only_to_psd_stiffness_and_diagonal_mass(model):
    assert psd_factors(model) is not None
    assert psd_factors(model) is psd_factors(model)  # computed once per model
    # element I/A parameters: A acts on mass
    assert not SymmetricScreener.applies(dataclasses.replace(portal(), rotary_inertia=False).parametric())
    assert not SymmetricScreener.applies(substructures(mass="consistent"))  # M not diagonal
    n = model.n_dofs
    neg = sp.csc_matrix((-np.ones(2), ([3, 4], [3, 4])), shape=(n, n))
    assert not SymmetricScreener.applies(substructures(extra=[("negative", neg)]))
    asym = sp.csc_matrix((np.ones(1), ([3], [4])), shape=(n, n))
    assert not SymmetricScreener.applies(substructures(extra=[("asymmetric", asym)]))


def test_not_applicable_raises(measured):
    n = substructures().n_dofs
    pm = substructures(extra=[("negative", sp.csc_matrix((-np.ones(1), ([3], [3])), shape=(n, n)))])
    L = localize(pm, measured, r=0.3)
    with pytest.raises(NotApplicableError, match="positive"):
        SymmetricScreener(pm, measured, L, np.zeros(pm.n_params))


def test_singular_shift_raises_and_screener_still_works(model):
    # exact (noise-free) frequencies of the model itself: K - lam_i M is singular at p = 0
    exact = simulate_test(model, sensors=list(PORTAL_SENSORS), n_modes=3)
    L = localize(model, exact, r=0.3)
    p = np.zeros(model.n_params)
    with pytest.raises(SingularShiftError, match="singular for test mode 1") as err:
        SymmetricScreener(model, exact, L, p)
    assert isinstance(err.value, SymmetricScreenerError) and isinstance(err.value, SolverError)
    assert isinstance(err.value, np.linalg.LinAlgError)
    removal, factor = Screener(model, exact, L, p).best(1)  # the fallback
    assert np.isfinite(removal) and np.isfinite(factor)


def test_search_1d_finds_the_minimum_and_skips_breakdowns():
    # minimum at factor 0.4 (from p = 0.25), one breakdown (inf) and one negative trial value to skip
    f0, target = 1.25, 0.4

    def objective(deltas):
        f = f0 + deltas
        vals = 1.0 + 0.5 * np.log(f / target) ** 2
        return np.where(np.isclose(f, 0.05), np.inf, np.where(f > 9.0, -1.0, vals))

    base = float(objective(np.zeros(1))[0])
    got = scoring.search_1d(objective, base, f0, (0.05, 10.0), 13)
    assert got[1] == pytest.approx(target, rel=1e-4)
    assert got[0] == pytest.approx((base - 1.0) / base, rel=1e-8)


# --------------------------------------------------------------------------- footbridge
@pytest.fixture(scope="module")
def footbridge():
    if not HAVE_DATA:
        pytest.skip(f"SMU footbridge data not found in {DATA} (set CRE_NLP_SMU_DATA)")
    spec = importlib.util.spec_from_file_location("footbridge_case_for_screening", ROOT / "cases" / "footbridge.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod.pm, mod.test


#: the Frame (rank 810) is left out of the comparison with the Woodbury Screener: ~110 s there alone
SLOW = ("Frame",)


def test_footbridge_stage1_scores(footbridge):
    pm, test = footbridge
    L = localize(pm, test, r=0.1)
    p = np.zeros(pm.n_params)
    fb = pm.factor_bounds((0.05, 10.0))

    t0 = time.perf_counter()
    sym = SymmetricScreener(pm, test, L, p)
    scores = {par.key[0]: sym.best(j, tuple(fb[j])) for j, par in enumerate(pm.parameters)}
    t_sym = time.perf_counter() - t0

    t0 = time.perf_counter()
    lib = Screener(pm, test, L, p)
    t_init = time.perf_counter() - t0
    cheap = [j for j, par in enumerate(pm.parameters) if par.key[0] not in SLOW]
    ref = {pm.parameters[j].key[0]: lib.best(j, tuple(fb[j])) for j in cheap}
    t_lib = time.perf_counter() - t0
    print(f"\nfootbridge stage-1 scoring: SymmetricScreener {t_sym:.2f} s for all {pm.n_params} substructures; "
          f"Screener {t_lib:.2f} s ({t_init:.2f} s set-up) for the {len(cheap)} without {', '.join(SLOW)}")

    assert sym.base == pytest.approx(lib.base, rel=1e-9)
    for nm, want in ref.items():
        assert scores[nm] == pytest.approx(want, rel=1e-8), nm
    # the Frame against a direct KKT solve at two trial factors
    j = pm.param_index(("Frame",))
    for d in (-0.06, 0.08):
        q = p.copy()
        q[j] = d
        assert sym.objective(j, [d])[0] == pytest.approx(objective_at(pm, test, q, L.r, L.sensor_idx, L.G), rel=1e-8)

    best = max(scores, key=lambda nm: scores[nm][0])
    assert best == "y1"
    assert scores["y1"][1] == pytest.approx(0.38, abs=0.01)
    assert scores["y1"][0] == pytest.approx(0.215, abs=0.005)
