"""3D space frame (cre_nlp.model.frame3d, cre_nlp.io.models): analytic references, invariances,
the 2D frame in its plane, hinges, point masses, the parametric form, input errors
and the JSON round trip."""
import itertools
import json
import math

import numpy as np
import pytest
import scipy.linalg as sla

from cre_nlp.errors import InputError
from cre_nlp.io.models import model_from_dict, model_to_dict
from cre_nlp.model.frame2d import Element, Frame2D
from cre_nlp.model.frame3d import (
    DOF_NAMES_3D,
    Element3D,
    Frame3D,
    local_parts,
    local_terms,
    to_global,
)

# a steel tube-like section with unequal bending inertias (SI units)
E, G, RHO = 2.1e11, 8.1e10, 7850.0
A, IY, IZ, J = 1e-3, 2e-6, 8e-7, 1.5e-6
L = 2.0
# Euler-Bernoulli clamped-free: beta_n L (Blevins, Formulas for Natural Frequency and Mode Shape: single-span beams)
BETA_L = np.array([1.875104069, 4.694091133, 7.854757438])
GROUPS = {"bend_z": ("uy", "rz"), "bend_y": ("uz", "ry"), "axial": ("ux",), "torsion": ("rx",)}
ALL6 = DOF_NAMES_3D


def bending_hz(I):
    return BETA_L**2 / (2 * math.pi * L**2) * math.sqrt(E * I / (RHO * A))


def rod_hz(c, n=2):
    """Clamped-free rod (axial or torsional) with wave speed c: f_n = (2n - 1) c / (4 L)."""
    return (2 * np.arange(1, n + 1) - 1) * c / (4 * L)


def eig_hz(pm):
    lam, V = sla.eigh(pm.K0.toarray(), pm.M0.toarray())
    return np.sqrt(np.maximum(lam, 0)) / (2 * math.pi), V


def modes_by_group(pm):
    """Frequencies (Hz) of the cantilever's modes, grouped by the DOFs that hold most
    of their kinetic energy (beam along x: uy/rz bending about z, uz/ry about y, ...)."""
    f, V = eig_hz(pm)
    M = pm.M0.toarray()
    dofs = np.array([d for _, d in pm.dof_labels])
    out = {g: [] for g in GROUPS}
    for i in range(len(f)):
        e = V[:, i] * (M @ V[:, i])
        share = {g: e[np.isin(dofs, ds)].sum() for g, ds in GROUPS.items()}
        out[max(share, key=share.get)].append(f[i])
    return {g: np.array(v) for g, v in out.items()}


def space_frame(mass="consistent", **kw):
    """A small space frame: a column, a beam along x, a skew member and a brace, clamped at node 0."""
    nodes = {0: (0.0, 0.0, 0.0), 1: (0.0, 0.0, 1.5), 2: (0.0, 0.0, 3.0), 3: (2.0, 0.0, 3.0),
             4: (2.0, 1.5, 3.5), 5: (1.0, 2.5, 2.0)}
    els = (Element3D(1, (0, 1), E, G, A, IY, IZ, J, RHO),
           Element3D(2, (1, 2), E, G, A, IY, IZ, J, RHO, Ip=3e-6),
           Element3D(3, (2, 3), E, G, A, IY, IZ, J, RHO, vecxz=(0.0, 1.0, 1.0)),
           Element3D(4, (3, 4), E, G, 2 * A, IZ, IY, J, RHO, vecxz=(1.0, -1.0, 0.3)),
           Element3D(5, (4, 5), E, G, A, IY, IZ, 2 * J, RHO, Ip=J),
           Element3D(6, (5, 1), E, G, A, IY, IZ, J, RHO))
    return Frame3D(nodes=nodes, elements=els, supports={0: ALL6}, mass=mass, **kw)


# --------------------------------------------------------------------------
# Element and cantilever against theory
# --------------------------------------------------------------------------
def test_single_element_tip_flexibility_is_exact_with_the_sign_of_each_plane():
    """One clamped element: tip flexibilities of Euler-Bernoulli and rod theory, exact
    (the element's shape functions are the exact static solution); a load along +z
    turns the tip about -y (ry = -dw/dx), one along +y about +z."""
    pm = Frame3D.beam(L, 1, E, G, A, IY, IZ, J, RHO).parametric()
    idx = {d: i for i, (_, d) in enumerate(pm.dof_labels)}
    F = np.linalg.inv(pm.K0.toarray())
    expect = {("ux", "ux"): L / (E * A), ("rx", "rx"): L / (G * J),
              ("uy", "uy"): L**3 / (3 * E * IZ), ("uz", "uz"): L**3 / (3 * E * IY),
              ("rz", "uy"): L**2 / (2 * E * IZ), ("ry", "uz"): -L**2 / (2 * E * IY),
              ("rz", "rz"): L / (E * IZ), ("ry", "ry"): L / (E * IY), ("uy", "uz"): 0.0}
    for (a, b), v in expect.items():
        assert abs(F[idx[a], idx[b]] - v) <= 1e-9 * abs(F).max(), (a, b)


def test_element_matrices_are_symmetric_with_six_rigid_body_modes():
    """An unsupported skew element: K symmetric, positive semi-definite with exactly six
    zero eigenvalues (rigid-body motions); both mass matrices positive definite; the
    assembled K of a supported space frame symmetric positive definite."""
    nodes = {1: (0.3, -0.2, 0.1), 2: (1.4, 0.9, -0.7)}
    for mass in ("consistent", "lumped"):
        fr = Frame3D(nodes=nodes, elements=(Element3D(1, (1, 2), E, G, A, IY, IZ, J, RHO, vecxz=(0.2, 1.0, 0.5)),),
                     mass=mass)
        parts = fr.element_parts()
        K = sum(parts[k] for k in ("k_axial", "k_bend_y", "k_bend_z", "k_torsion"))[0]
        M = (parts["m_A"] + parts["m_t"])[0]
        assert np.allclose(K, K.T, rtol=0, atol=1e-12 * abs(K).max())
        assert np.allclose(M, M.T, rtol=0, atol=1e-14 * abs(M).max())
        ev = np.linalg.eigvalsh(K)
        assert np.sum(np.abs(ev) < 1e-10 * ev.max()) == 6 and ev.min() > -1e-10 * ev.max()
        assert np.linalg.eigvalsh(M).min() > 0
        K0 = space_frame(mass).parametric().K0.toarray()  # a supported frame: positive definite
        assert np.allclose(K0, K0.T, rtol=0, atol=1e-12 * abs(K0).max())
        np.linalg.cholesky(K0)


def test_vectorised_global_matrices_equal_the_element_by_element_rotation():
    """``to_global`` of the local entries equals T^T k T with T = blockdiag(R, R, R, R)."""
    rng = np.random.default_rng(3)
    n = 7
    x = rng.normal(size=(n, 3))
    x /= np.linalg.norm(x, axis=1)[:, None]
    from cre_nlp.model.frame3d import local_axes
    R = local_axes(x, rng.normal(size=(n, 3)))
    assert np.allclose(np.einsum("eij,ekj->eik", R, R), np.eye(3))
    args = [rng.uniform(0.5, 2.0, n) for _ in range(7)]
    for mass in ("consistent", "lumped"):
        loc = local_parts(*args, mass=mass)
        for name, terms in local_terms(*args, mass=mass).items():
            T = np.zeros((n, 12, 12))
            for b in range(4):
                T[:, 3 * b:3 * b + 3, 3 * b:3 * b + 3] = R
            ref = np.einsum("eji,ejk,ekl->eil", T, loc[name], T)
            assert np.allclose(to_global(R, terms), ref, rtol=0, atol=1e-13 * max(abs(ref).max(), 1)), name


@pytest.mark.parametrize("mass, n_el", [("consistent", 40), ("lumped", 120)])
def test_cantilever_frequencies_match_beam_and_rod_theory_within_0p1_percent(mass, n_el):
    """Bending about both axes (first 3 modes), axial and torsional (first 2) against
    Euler-Bernoulli and rod theory.  Ip = J (as OpenSees ``-cMass``): torsional wave
    speed sqrt(G J / (rho Ip)) = sqrt(G / rho)."""
    pm = Frame3D.beam(L, n_el, E, G, A, IY, IZ, J, RHO, mass=mass, Ip=J).parametric()
    f = modes_by_group(pm)
    ref = {"bend_z": bending_hz(IZ), "bend_y": bending_hz(IY), "axial": rod_hz(math.sqrt(E / RHO)),
           "torsion": rod_hz(math.sqrt(G / RHO))}
    for g, r in ref.items():
        err = np.abs(f[g][:len(r)] - r) / r
        assert np.all(err < 1e-3), (g, err)


def test_lumped_mass_without_rotary_inertia_has_translations_only():
    pm = Frame3D.beam(L, 4, E, G, A, IY, IZ, J, RHO, rotary_inertia=False).parametric()
    d = pm.M0.diagonal()
    rot = np.array([dof in ("rx", "ry", "rz") for _, dof in pm.dof_labels])
    assert np.all(d[rot] == 0) and np.all(d[~rot] > 0)
    assert abs(pm.M0).sum() == pytest.approx(d.sum(), rel=1e-15)  # diagonal
    assert d[~rot].sum() == pytest.approx(3 * RHO * A * L * (1 - 1 / 8))  # clamped node's half element removed


# --------------------------------------------------------------------------
# Invariances and the plane frame
# --------------------------------------------------------------------------
@pytest.mark.parametrize("mass", ["consistent", "lumped"])
def test_rotated_frame_has_the_same_frequencies(mass):
    """Rotating the whole frame (nodes and orientation vectors) changes no frequency."""
    fr = space_frame(mass)
    _, R = fr.element_geometry()
    rng = np.random.default_rng(7)
    Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    nodes = {n: tuple(Q @ np.array(x)) for n, x in fr.nodes.items()}
    els = tuple(Element3D(e.id, e.nodes, e.E, e.G, e.A, e.Iy, e.Iz, e.J, e.rho, vecxz=tuple(Q @ R[k, 2]), Ip=e.Ip)
                for k, e in enumerate(fr.elements))
    rot = Frame3D(nodes=nodes, elements=els, supports=fr.supports, mass=mass)
    f0, f1 = fr.parametric().modes(8).freq, rot.parametric().modes(8).freq
    assert np.allclose(f0, f1, rtol=1e-9)


@pytest.mark.parametrize("plane", ["xy", "xz"])
@pytest.mark.parametrize("mass", ["consistent", "lumped"])
def test_plane_frame_in_3d_reproduces_frame2d(mass, plane):
    """A pitched portal frame in the x-y plane (columns bending with Iz, local z = global
    Z; the rafters turned to bend with Iy, so that the signs of both bending planes meet
    at the eaves) or in the x-z plane (every member bending with Iy), out-of-plane DOFs
    fixed: the 3D frame has Frame2D's frequencies, with a semi-rigid joint, a point mass
    and a base spring."""
    corners = [(0.0, 0.0), (0.0, 3.0), (2.5, 4.2), (5.0, 3.0), (5.0, 0.0)]
    n = 3  # elements per member
    pts = [corners[0]] + [tuple(np.add(c0, np.subtract(c1, c0) * k / n)) for c0, c1 in itertools.pairwise(corners)
                          for k in range(1, n + 1)]
    nodes2 = dict(enumerate(pts))
    conn = [(k, k + 1) for k in range(len(pts) - 1)]
    inertia = IZ if plane == "xy" else IY
    els2 = tuple(Element(k + 1, c, E, A, inertia, RHO) for k, c in enumerate(conn))
    last = len(pts) - 1
    sup2 = {0: ("ux", "uy", "rz"), last: ("ux", "uy")}
    common = {"point_masses": {5: 15.0}, "mass": mass}
    f2 = Frame2D(nodes=nodes2, elements=els2, supports=sup2, springs=((last, "rz", 2e5),),
                 hinges=((n, n + 1, 1e5),), **common)
    if plane == "xy":
        nodes3 = {k: (x, y, 0.0) for k, (x, y) in nodes2.items()}
        out, rot, up = ("uz", "rx", "ry"), "rz", "uy"
    else:
        nodes3 = {k: (x, 0.0, y) for k, (x, y) in nodes2.items()}
        out, rot, up = ("uy", "rx", "rz"), "ry", "uz"
    els3 = [Element3D(k + 1, c, E, G, A, IY, IZ, J, RHO) for k, c in enumerate(conn)]
    if plane == "xy":  # rafters turned: local y = -Z, in-plane bending with Iy (set to the columns' Iz)
        els3[n:3 * n] = [Element3D(e.id, e.nodes, E, G, A, IZ, IY, J, RHO, vecxz=(0.0, 1.0, 0.0))
                         for e in els3[n:3 * n]]
    els3 = tuple(els3)
    sup3 = {k: out for k in nodes3}
    sup3[0] += ("ux", up, rot)
    sup3[last] += ("ux", up)
    f3 = Frame3D(nodes=nodes3, elements=els3, supports=sup3, springs=((last, rot, 2e5),),
                 hinges=((n, n + 1, rot, 1e5),), **common)
    assert np.allclose(f2.parametric().modes(8).freq, f3.parametric().modes(8).freq, rtol=1e-9)


def test_default_orientation_vector():
    """No vecxz: global Z, or global X for an element along Z (the OpenSees convention
    y = vecxz x x, z = x x y)."""
    nodes = {1: (0.0, 0.0, 0.0), 2: (2.0, 0.0, 0.0), 3: (2.0, 0.0, 3.0), 4: (2.0, 2.0, 3.0)}
    els = tuple(Element3D(k, c, E, G, A, IY, IZ, J, RHO, vecxz=v)
                for k, (c, v) in enumerate([((1, 2), None), ((2, 3), None), ((3, 4), None), ((3, 4), (0, 0, -1))], 1))
    _, R = Frame3D(nodes=nodes, elements=els, supports={1: ALL6}).element_geometry()
    assert np.allclose(R[0], [[1, 0, 0], [0, 1, 0], [0, 0, 1]])
    assert np.allclose(R[1], [[0, 0, 1], [0, -1, 0], [1, 0, 0]])
    assert np.allclose(R[2], [[0, 1, 0], [-1, 0, 0], [0, 0, 1]])
    assert np.allclose(R[3], [[0, 1, 0], [1, 0, 0], [0, 0, -1]])


# --------------------------------------------------------------------------
# Hinges, point masses
# --------------------------------------------------------------------------
def l_frame(**kw):
    """Column along Z (nodes 0-4) and beam along X (nodes 4-8), clamped at node 0, the
    beam's far end on a roller (uy, uz fixed)."""
    nodes = {k: (0.0, 0.0, 0.75 * k) for k in range(5)}
    nodes.update({4 + k: (1.0 * k, 0.0, 3.0) for k in range(1, 5)})
    els = tuple(Element3D(k + 1, (k, k + 1), E, G, A, IY, IZ, J, RHO) for k in range(8))
    return Frame3D(nodes=nodes, elements=els, supports={0: ALL6, 8: ("uy", "uz")}, mass="consistent", **kw)


def test_hinge_rigid_and_pinned_limits():
    """A hinge about global y where the beam meets the column: with k = 1e6 x the element's
    own rotational stiffness it is the rigid joint; with k = 1e-8 x it is the pin (the model
    without the hinge spring, p = -1); frequencies rise with k in between."""
    base = l_frame()
    kh = base.hinge_stiffness(4, 5, "ry")
    assert kh == pytest.approx(4 * E * IY / 1.0)  # beam element 5 along x, length 1 m: 4 E Iy / L
    f_rigid = base.parametric().modes(6).freq
    stiff = base.with_hinges([(4, 5, "ry", 1e6 * kh)]).parametric()
    assert np.allclose(stiff.modes(6).freq, f_rigid, rtol=1e-5)
    soft = base.with_hinges([(4, 5, "ry", 1e-8 * kh)]).parametric([("hinge", 4, 5, "ry")])
    f_pin = soft.modes(6, p=[-1.0]).freq
    assert np.allclose(soft.modes(6).freq, f_pin, rtol=1e-6)
    f_mid = base.with_hinges([(4, 5, "ry", kh)]).parametric().modes(6).freq
    assert np.all(f_pin <= f_mid * (1 + 1e-12)) and np.all(f_mid <= f_rigid * (1 + 1e-12))
    assert np.any(f_pin < 0.99 * f_rigid)
    labels = soft.dof_labels
    assert labels[labels.index((4, "rz")) + 1] == (4, "ry@5")  # right after the node's own DOFs


def test_diagonal_stiffness_releases_supports_and_matches_hinge_stiffness():
    fr = l_frame(hinges=((4, 5, "rz", 1e5),))
    d = fr.diagonal_stiffness()
    assert d[(0, "ux")] > 0 and (0, "ux") not in fr.dof_map()[0]  # supported DOF included
    assert d[(4, "rz@5")] == pytest.approx(fr.hinge_stiffness(4, 5, "rz"))
    assert d[(4, "rz")] == pytest.approx(fr.hinge_stiffness(4, 4, "rz"))  # only the column element left
    assert d[(2, "uz")] == pytest.approx(2 * E * A / 0.75)


def test_point_mass_with_rotary_inertia_matches_the_two_dof_systems():
    """A nearly massless clamped element with a tip mass (m, Ix, Iy, Iz): axial and torsional
    one-DOF systems, bending in each plane a (w, theta) two-DOF system."""
    m, Ix, Iy, Iz = 50.0, 0.4, 0.9, 1.3
    fr = Frame3D.beam(L, 1, E, G, A, IY, IZ, J, 1e-2).with_point_masses({1: (m, Ix, Iy, Iz)})
    pm = fr.parametric()
    idx = {d: i for i, (_, d) in enumerate(pm.dof_labels)}
    assert pm.M0[idx["rx"], idx["rx"]] == pytest.approx(Ix, rel=1e-6)
    lam = [E * A / L / m, G * J / L / Ix]
    for EI, Ir, s in ((E * IZ, Iz, 1), (E * IY, Iy, -1)):
        k = EI / L**3 * np.array([[12, -6 * s * L], [-6 * s * L, 4 * L**2]])
        lam += list(sla.eigh(k, np.diag([m, Ir]), eigvals_only=True))
    ref = np.sqrt(np.sort(lam)) / (2 * math.pi)
    assert np.allclose(pm.modes(6).freq, ref, rtol=1e-6)


# --------------------------------------------------------------------------
# The parametric form
# --------------------------------------------------------------------------
@pytest.mark.parametrize("typ", ["A", "Iy", "Iz", "J", "E", "rho"])
def test_parametric_form_is_exact_for_each_parameter_type(typ):
    """K(p), M(p) with p = factor - 1 equal the matrices of the model with the factor
    applied (``with_factors``), for elements with and without an explicit Ip."""
    fr = space_frame("consistent", point_masses={3: (2.0, 0.1, 0.2, 0.3)})
    pm = fr.parametric([(e, t) for e in (1, 2, 4) for t in ("A", "Iy", "Iz", "J", "E", "rho")])
    for factor in (0.3, 2.5):
        p = np.zeros(pm.n_params)
        for e in (1, 2, 4):
            p[pm.param_index((e, typ))] = factor - 1
        real = fr.with_factors({(e, typ): factor for e in (1, 2, 4)}).parametric()
        assert abs(pm.K(p) - real.K0).max() <= 1e-12 * abs(real.K0).max()
        assert abs(pm.M(p) - real.M0).max() <= 1e-12 * abs(real.M0).max()
    assert pm.parameters[pm.param_index((4, typ))].text.startswith("element 4: ")


def test_default_parameters_zones_and_dof_coordinates():
    fr = space_frame(springs=((5, "uz", 1e6),))
    pm = fr.parametric()
    assert [p.key for p in pm.parameters[:4]] == [(1, "A"), (1, "Iy"), (1, "Iz"), (1, "J")]
    assert pm.n_params == 4 * len(fr.elements)
    assert pm.zones.names == [e.id for e in fr.elements] + ["springs"]
    assert pm.dof_coords.shape == (pm.n_dofs, 3) and pm.frame is fr
    i = pm.dof_labels.index((4, "ry"))
    assert np.allclose(pm.dof_coords[i], fr.nodes[4])
    # the zones' stiffness sums to K0
    x = np.random.default_rng(0).normal(size=pm.n_dofs)
    assert pm.zone_energies(x).sum() == pytest.approx(x @ (pm.K0 @ x), rel=1e-12)


def test_extension_parameters_are_exact():
    """("mass", node), ("spring", node, dof) and ("hinge", node, element, dof): K(p), M(p)
    equal the model with the mass added or the spring scaled."""
    fr = l_frame(springs=((8, "ux", 3e5),), hinges=((4, 5, "ry", 2e6),))
    keys = [("mass", 6), ("spring", 8, "ux"), ("hinge", 4, 5, "ry")]
    pm = fr.parametric(keys)
    m_ref = fr.mass_scale()
    assert m_ref == pytest.approx(0.05 * RHO * A * 7.0)
    pmass, spring, hinge = pm.parameters
    assert (pmass.kind, pmass.bounds, pmass.scale, len(pmass.dofs)) == ("point_mass", (1.0, 21.0), m_ref, 3)
    assert (spring.kind, spring.dof, spring.scale, spring.rebase) == ("support_spring", "ux", 3e5, True)
    assert (hinge.kind, hinge.dof, hinge.element, hinge.zone, hinge.scale) == ("hinge_spring", "ry", 5, 5, 2e6)
    p = np.array([2.0, -0.5, -0.9])
    real = Frame3D(nodes=fr.nodes, elements=fr.elements, supports=fr.supports, mass=fr.mass,
                   point_masses={6: 2.0 * m_ref}, springs=((8, "ux", 1.5e5),), hinges=((4, 5, "ry", 2e5),)).parametric([])
    assert abs(pm.K(p) - real.K0).max() <= 1e-12 * abs(real.K0).max()
    assert abs(pm.M(p) - real.M0).max() <= 1e-12 * abs(real.M0).max()


# --------------------------------------------------------------------------
# Input errors: one line naming the item and the value
# --------------------------------------------------------------------------
def _el(eid, nodes, **kw):
    props = {"E": E, "G": G, "A": A, "Iy": IY, "Iz": IZ, "J": J, "rho": RHO}
    props.update(kw)
    return Element3D(eid, nodes, **props)


NODES = {1: (0.0, 0.0, 0.0), 2: (1.0, 0.0, 0.0), 3: (1.0, 1.0, 0.0)}
BAD_MODELS = [
    ({"nodes": {1: (0.0, 0.0, 0.0), 2: (0.0, 0.0, 0.0)}, "elements": (_el(1, (1, 2)),)}, "element 1: zero length"),
    ({"elements": (_el(1, (1, 2), vecxz=(0, 0, 0)),)}, r"element 1: orientation vector .* is zero"),
    ({"elements": (_el(1, (1, 2), vecxz=(-3.0, 0, 0)),)}, r"element 1: orientation vector .* is parallel"),
    ({"elements": (_el(1, (1, 2), vecxz=(1.0, 0)),)}, "element 1: orientation vector vecxz must be three"),
    ({"elements": (_el(1, (1, 2), J=-1.0),)}, "element 1: J must be a finite positive number, got -1.0"),
    ({"elements": (_el(1, (1, 2), G=1e20),)}, "element 1: G = 1e.20 Pa is above the admissible"),
    ({"elements": (_el(1, (1, 2), Ip=1e-40),)}, "element 1: Ip = 1e-40 m.4 is below"),
    ({"elements": (_el(1, (1, 9)),)}, "element 1: unknown node 9"),
    ({"nodes": {1: (0.0, 0.0), 2: (1.0, 0.0, 0.0)}}, "node 1: coordinates must be three finite numbers"),
    ({"supports": {1: ("ux", "uw")}}, "support at node 1: unknown dof 'uw'"),
    ({"springs": ((2, "rq", 1e3),)}, "spring at node 2: unknown dof 'rq'"),
    ({"springs": ((2, "rx", 0.0),)}, "spring at node 2 rx: k must be finite and > 0"),
    ({"point_masses": {2: (1.0, 2.0)}}, "point mass at node 2: must be m or"),
    ({"hinges": ((2, 1, "uy", 1e3),)}, "hinge at node 2, element 1: dof 'uy' is not a rotation"),
    ({"hinges": ((3, 1, "rz", 1e3),)}, "hinge at node 3, element 1: element 1 does not end at node 3"),
    ({"hinges": ((1, 1, "rz", 1e3),)}, "the node's rotation rz is fixed by a support"),
    ({"hinges": ((2, 1, "rz", 1e3), (2, 1, "rz", 1e3))}, "hinge at node 2, element 1 rz: listed twice"),
    ({"hinges": ((2, 1, "rx", 1e3), (2, 2, "rx", 1e3))}, "hinges at node 2 rx: every element there is hinged"),
    ({"mass": "diagonal"}, "mass must be 'lumped' or 'consistent'"),
]


@pytest.mark.parametrize("change, match", BAD_MODELS, ids=[m for _, m in BAD_MODELS])
def test_bad_input_gives_a_one_line_error_naming_the_item(change, match):
    kw = {"nodes": NODES, "elements": (_el(1, (1, 2)), _el(2, (2, 3))), "supports": {1: ALL6}, "source": "frame.json"}
    kw.update(change)
    with pytest.raises(InputError, match=match) as info:
        Frame3D(**kw)
    msg = str(info.value)
    assert msg.startswith("frame.json: ") and "\n" not in msg


def test_bad_parameters_and_mechanism():
    fr = space_frame()
    with pytest.raises(InputError, match="unknown parameter type 'I' for element 2; choose from A, Iy, Iz, J, E, rho"):
        fr.parametric([(2, "I")])
    with pytest.raises(InputError, match=r"the model has no such hinge \(node, element, dof\)"):
        fr.parametric([("hinge", 1, 1, "ry")])
    with pytest.raises(InputError, match="that DOF is fixed by a support"):
        fr.with_springs([(0, "ry", 1e3)]).parametric()
    free = fr.with_supports({})
    with pytest.raises(InputError, match="mechanism"):
        free.parametric().modes(1)


# --------------------------------------------------------------------------
# JSON
# --------------------------------------------------------------------------
def test_json_round_trip_gives_the_same_matrices():
    fr = space_frame("lumped", rotary_inertia=False, point_masses={3: (2.0, 0.1, 0.2, 0.3), 5: 4.0},
                     springs=((4, "rx", 1e4),), hinges=((2, 3, "ry", 3e5), (2, 3, "rz", 4e5)), name="space")
    data = json.loads(json.dumps(model_to_dict(fr)))
    data["parameters"] = [{"element": 3, "type": "Iy"}]
    back, params = model_from_dict(data, source="space.json")
    assert params == [(3, "Iy")] and back.name == "space" and back.source == "space.json"
    a, b = fr.parametric(), back.parametric()
    assert a.dof_labels == b.dof_labels
    assert (a.K0 != b.K0).nnz == 0 and (a.M0 != b.M0).nnz == 0


def _model_dict():
    return {"dim": 3, "mass": "consistent",
            "nodes": [{"id": 1, "x": 0, "y": 0, "z": 0}, {"id": 2, "x": 1, "y": 0, "z": 0}],
            "materials": {"steel": {"E": E, "nu": 0.3, "rho": RHO}},
            "sections": {"tube": {"A": A, "Iy": IY, "Iz": IZ, "J": J}},
            "elements": [{"id": 1, "nodes": [1, 2], "material": "steel", "section": "tube", "orientation": [0, 1, 1]}],
            "supports": [{"node": 1, "dofs": list(ALL6)}]}


def test_json_reads_poisson_ratio_and_orientation():
    fr, params = model_from_dict(_model_dict())
    e = fr.elements[0]
    assert params is None and e.G == pytest.approx(E / 2.6) and e.vecxz == (0.0, 1.0, 1.0)


@pytest.mark.parametrize("edit, match", [
    (lambda d: d.update(dim=4), r"dim must be 2 \(a plane frame\) or 3 \(a space frame\), got 4"),
    (lambda d: d.update(dim=2), r"nodes\[0\]: unknown key 'z'"),
    (lambda d: d["materials"]["steel"].update(G=G), "material 'steel': give the shear modulus G or"),
    (lambda d: d["materials"]["steel"].update(nu=0.7), "material 'steel': nu = 0.7 is outside"),
    (lambda d: d["sections"]["tube"].update(J=0), "section 'tube': J must be a positive number"),
    (lambda d: d["elements"][0].update(orientation=[0, 1]), "element 1: orientation has 2 values but"),
    (lambda d: d["elements"][0].update(orientation=[1, 0, 0]), "element 1: orientation vector .* is parallel"),
    (lambda d: d.update(hinges=[{"node": 2, "element": 1, "dof": "uz", "k": 1.0}]),
     "hinge at node 2, element 1: dof 'uz' is not a rotation"),
    (lambda d: d.update(springs=[{"node": 1, "dof": "ry", "k": 1.0}]), "spring at node 1 ry: that dof is fixed"),
    (lambda d: d["nodes"][1].pop("z"), r"nodes\[1\]: missing key 'z'"),
])
def test_json_errors_name_the_file_and_the_item(edit, match):
    data = _model_dict()
    edit(data)
    with pytest.raises(InputError, match=match) as info:
        model_from_dict(data, source="space.json")
    assert str(info.value).startswith("space.json: ") and "\n" not in str(info.value)
