"""Deflated PCG for the CRE admissible pairs must agree with the direct KKT solve."""
import itertools

import numpy as np
import pytest
import scipy.sparse.linalg as spla

from cre_nlp.data.simulate import simulate_test
from cre_nlp.errors import SolverError
from cre_nlp.localize.error_map import localize, solve_pairs
from cre_nlp.localize.krylov import deflation_space, solve_pairs_pcg
from cre_nlp.model.frame2d import Element, Frame2D

R = 0.1
C = R / (1 - R)
SENSORS = [(n, "uy") for n in (3, 5, 7, 9, 11, 13, 15)]


def rel(a, b):
    return np.max(np.abs(a - b)) / np.max(np.abs(b))


def cantilever(rotary_inertia):
    """Ladeveze, Nedjar & Reynier (1994), Fig. 1: 15 elements, I of element 8 doubled."""
    model = Frame2D.beam(1.8, 15, 2e11, 1e-4, 8.33e-10, 7800, clamp=0, rotary_inertia=rotary_inertia)
    real = model.with_factors({(8, "I"): 2.0})
    return model.parametric(), simulate_test(real, SENSORS, 5)


def multibay_frame(n_bays=5, n_storeys=6, n_sub=12, bay=6.0, storey=3.5):
    """Clamped steel frame (HEB 300 columns, IPE 400 beams), every member meshed in n_sub elements."""
    nodes, joint, midspan, elements = {}, {}, {}, []
    for j in range(n_storeys + 1):
        for i in range(n_bays + 1):
            joint[i, j] = len(nodes)
            nodes[joint[i, j]] = (i * bay, j * storey)

    def member(a, b, A, I):
        (xa, ya), (xb, yb) = nodes[a], nodes[b]
        chain = [a]
        for k in range(1, n_sub):
            nodes[len(nodes)] = (xa + k / n_sub * (xb - xa), ya + k / n_sub * (yb - ya))
            chain.append(len(nodes) - 1)
        chain.append(b)
        for u, v in itertools.pairwise(chain):
            elements.append(Element(len(elements) + 1, (u, v), 2.1e11, A, I, 7850.0))
        return chain

    for j in range(n_storeys):
        for i in range(n_bays + 1):
            member(joint[i, j], joint[i, j + 1], 1.49e-2, 2.517e-4)
    for j in range(1, n_storeys + 1):
        for i in range(n_bays):
            midspan[i, j] = member(joint[i, j], joint[i + 1, j], 8.45e-3, 2.313e-4)[n_sub // 2]
    frame = Frame2D(nodes=nodes, elements=tuple(elements),
                    supports={joint[i, 0]: ("ux", "uy", "rz") for i in range(n_bays + 1)})
    sensors = [(joint[0, j], "ux") for j in range(1, n_storeys + 1)]
    sensors += [(midspan[i, j], "uy") for j in range(1, n_storeys + 1) for i in (0, n_bays // 2, n_bays - 1)]
    changed = len(elements) - n_bays * n_storeys * n_sub + n_sub // 2  # a first-floor beam element
    return frame, sensors, changed


@pytest.fixture(scope="module")
def frame_case():
    frame, sensors, changed = multibay_frame()
    real = frame.with_factors({(changed, "I"): 0.6})
    test = simulate_test(real, sensors, 6, noise=(0.02, 0.1), seed=3)
    pm = frame.parametric()
    return pm, test, localize(pm, test, r=R, method="direct")


def pairs_both(pm, test, L):
    K, M = pm.K(), pm.M()
    Ud, Wd = solve_pairs(K, M, test.lam, L.sensor_idx, L.G, L.um, C, method="direct")
    info = {}
    Up, Wp = solve_pairs_pcg(K, M, test.lam, L.sensor_idx, L.G, L.um, C, lu=pm.factor_K(), info=info)
    return Ud, Wd, Up, Wp, info


@pytest.mark.parametrize("rotary_inertia", [True, False])
def test_cantilever_pcg_matches_direct(rotary_inertia):
    pm, test = cantilever(rotary_inertia)
    if not rotary_inertia:
        assert np.count_nonzero(pm.M().diagonal()) < pm.n_dofs  # singular M: massless rotations
    Ld = localize(pm, test, r=R, method="direct")
    Ud, Wd, Up, Wp, info = pairs_both(pm, test, Ld)
    assert rel(Up, Ud) < 1e-6
    assert rel(Wp, Wd) < 1e-6
    assert np.all(info["relative_residual"] < 1e-8)
    assert np.all(info["iterations"] <= 20)
    Lp = localize(pm, test, r=R, method="pcg")
    assert rel(Lp.zone_eps, Ld.zone_eps) < 1e-6
    assert rel(Lp.E2, Ld.E2) < 1e-6
    assert Lp.zone_names[int(Lp.ranking()[0])] == 8  # the modified element comes first


def test_frame_noisy_pcg_matches_direct(frame_case):
    pm, test, L_auto = frame_case
    assert 2000 < pm.n_dofs < 5000
    for weighting in ("auto", "guyan"):  # measurement weighting from the noise, and Guyan K_r
        Ld = L_auto if weighting == "auto" else localize(pm, test, r=R, method="direct", weighting=weighting)
        Lp = localize(pm, test, r=R, method="pcg", weighting=weighting)
        assert rel(Lp.U, Ld.U) < 1e-6
        assert rel(Lp.U - Lp.V, Ld.U - Ld.V) < 1e-6
        assert rel(Lp.zone_eps, Ld.zone_eps) < 1e-6
        assert np.array_equal(Lp.ranking()[:10], Ld.ranking()[:10])


def test_given_modes_as_deflation(frame_case):
    pm, test, L = frame_case
    K, M, n = pm.K(), pm.M(), pm.n_dofs
    lu = pm.factor_K()
    op = spla.LinearOperator((n, n), matvec=lu.solve, dtype=float)
    Lam, Phi = spla.eigsh(K, k=20, M=M, sigma=0, which="LM", OPinv=op)
    Wd = L.U - L.V
    for defl in ((Lam, Phi), deflation_space(K, M, test.lam, L.sensor_idx, L.G, lu=lu)):
        U, W = solve_pairs_pcg(K, M, test.lam, L.sensor_idx, L.G, L.um, C, deflation=defl)  # own LU
        assert rel(U, L.U) < 1e-6
        assert rel(W, Wd) < 1e-6


def test_not_converged_raises(frame_case):
    pm, test, L = frame_case
    with pytest.raises(SolverError, match="did not converge"):
        solve_pairs_pcg(pm.K(), pm.M(), test.lam, L.sensor_idx, L.G, L.um, C, lu=pm.factor_K(),
                        maxiter=1, deflation=(np.zeros(0), np.zeros((pm.n_dofs, 0))))
