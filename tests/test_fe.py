"""FE pieces: analytic references, mass options, parametric form."""
import math

import numpy as np
import pytest
import scipy.sparse as sp
from conftest import L_BEAM, N_EL, RHO, A, E, I

from cre_nlp import Frame2D, InputError, ParametricModel

# Euler-Bernoulli clamped-free: beta_n L (Timoshenko/Blevins tables)
BETA_L = np.array([1.875104069, 4.694091133, 7.854757438])


def analytic_cantilever_hz():
    return BETA_L**2 / (2 * math.pi * L_BEAM**2) * math.sqrt(E * I / (RHO * A))


def test_consistent_mass_matches_euler_bernoulli_within_0p1_percent():
    pm = Frame2D.beam(L_BEAM, N_EL, E, A, I, RHO, mass="consistent").parametric()
    f = pm.modes(3).freq
    err = np.abs(f - analytic_cantilever_hz()) / analytic_cantilever_hz()
    assert np.all(err < 1e-3), err


def test_lumped_mass_converges_to_euler_bernoulli():
    # lumped mass is a coarser approximation: it converges with mesh refinement
    errs = []
    for n in (15, 120):
        f = Frame2D.beam(L_BEAM, n, E, A, I, RHO, mass="lumped").parametric().modes(3).freq
        errs.append(np.abs(f - analytic_cantilever_hz()) / analytic_cantilever_hz())
    assert np.all(errs[1] < errs[0]) and np.all(errs[1] < 1e-3)


def test_massless_rotations_work_and_match_static_condensation():
    """rotary_inertia=False leaves rz massless: M singular, modes must still be right."""
    frame = Frame2D.beam(L_BEAM, N_EL, E, A, I, RHO, mass="lumped", rotary_inertia=False)
    pm = frame.parametric()
    assert np.count_nonzero(pm.M0.diagonal()) < pm.n_dofs  # really singular
    f = pm.modes(5).freq
    # reference: condense the massless DOFs by hand, then a dense eigenproblem
    K, M = pm.K0.toarray(), pm.M0.toarray()
    mm = np.diag(M) > 0
    Kc = K[np.ix_(mm, mm)] - K[np.ix_(mm, ~mm)] @ np.linalg.solve(K[np.ix_(~mm, ~mm)], K[np.ix_(~mm, mm)])
    lam = np.sort(np.linalg.eigvals(np.linalg.solve(M[np.ix_(mm, mm)], Kc)).real)[:5]
    assert np.allclose(f, np.sqrt(lam) / (2 * math.pi), rtol=1e-9)


@pytest.mark.parametrize("typ", ["I", "A", "E", "rho"])
@pytest.mark.parametrize("factor", [0.3, 2.5])
def test_parametric_form_is_exact_for_each_parameter_type(typ, factor):
    """K(p), M(p) with p = factor - 1 equal the matrices of the modified model."""
    frame = Frame2D.beam(L_BEAM, N_EL, E, A, I, RHO, mass="consistent")
    pm = frame.parametric([(e, t) for e in (4, 9) for t in ("I", "A", "E", "rho")])
    p = np.zeros(pm.n_params)
    p[pm.param_index((9, typ))] = factor - 1
    real = frame.with_factors({(9, typ): factor}).parametric()
    assert abs(pm.K(p) - real.K0).max() <= 1e-12 * abs(real.K0).max()
    assert abs(pm.M(p) - real.M0).max() <= 1e-12 * abs(real.M0).max()


def test_point_mass_and_spring_move_frequencies_the_right_way():
    base = Frame2D.beam(L_BEAM, N_EL, E, A, I, RHO)
    f0 = base.parametric().modes(2).freq
    f_mass = base.with_point_masses({15: 0.2}).parametric().modes(2).freq
    assert np.all(f_mass < f0)
    # clamp replaced by a pin plus a rotational spring: softer than the clamp,
    # stiffer with a stiffer spring; a pin alone is a mechanism
    pinned = base.with_supports({0: ("ux", "uy")})
    with pytest.raises(InputError, match="mechanism"):
        pinned.parametric().modes(1)
    f_soft = pinned.with_springs([(0, "rz", 1e2)]).parametric().modes(1).freq[0]
    f_stiff = pinned.with_springs([(0, "rz", 1e4)]).parametric().modes(1).freq[0]
    assert f_soft < f_stiff < f0[0]


def test_from_matrices_accepts_substructures_from_any_fe_code():
    """The FE-code-agnostic form: K = K0 + sum alpha_j K_j from named sparse matrices."""
    frame = Frame2D.beam(L_BEAM, N_EL, E, A, I, RHO)
    own = frame.parametric([(e, "E") for e in range(1, N_EL + 1)])
    parts = [(f"S{e}", own.triplets("K").matrix(own.n_dofs, select=[e - 1])) for e in range(1, N_EL + 1)]
    pm = ParametricModel.from_matrices(own.K0, own.M0, parts, dof_labels=own.dof_labels)
    p = np.zeros(pm.n_params)
    p[7] = 1.0
    assert abs(pm.K(p) - frame.with_factors({(8, "E"): 2.0}).parametric().K0).max() < 1e-6
    assert np.allclose(pm.modes(3).freq, own.modes(3).freq)


def test_mechanism_is_a_clear_error():
    free = Frame2D.beam(L_BEAM, N_EL, E, A, I, RHO, clamp=None)
    with pytest.raises(InputError, match="mechanism"):
        free.parametric().modes(3)


@pytest.mark.parametrize("bad", [{"E": 0.0}, {"I": -1.0}, {"A": float("nan")}, {"rho": float("inf")}])
def test_non_positive_or_non_finite_properties_are_rejected(bad):
    kw = {"E": E, "A": A, "I": I, "rho": RHO}
    kw.update(bad)
    with pytest.raises(InputError, match="element 1"):
        Frame2D.beam(L_BEAM, N_EL, **kw)


def test_unknown_parameter_type_names_the_choices(cantilever):
    with pytest.raises(InputError, match="choose from I, A, E, rho"):
        cantilever.parametric([(8, "Iz")])
    with pytest.raises(InputError, match="unknown element 99"):
        cantilever.parametric([(99, "I")])


def test_sparse_matrices_are_symmetric(cantilever):
    pm = cantilever.parametric()
    for mat in (pm.K0, pm.M0):
        assert abs(mat - mat.T).max() < 1e-9 * abs(mat).max()
        assert sp.isspmatrix_csc(mat) or mat.format == "csc"
