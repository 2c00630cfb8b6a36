"""Kinds of parameter (cre_nlp.hypotheses.kinds) on the portal frame's hypothesis model."""
import pickle

import pytest
import scipy.sparse as sp

from cre_nlp import InputError, ParametricModel
from cre_nlp.hypotheses import kinds as hypotheses
from cre_nlp.hypotheses.frame import apply, hypothesis_model
from cre_nlp.hypotheses.kinds import (
    ELEMENT,
    HINGE_SPRING,
    KINDS,
    POINT_MASS,
    SUBSTRUCTURE,
    SUPPORT_SPRING,
    FrameEdits,
    kind,
    kind_of,
)
from cre_nlp.lab.structures import portal


@pytest.fixture(scope="module")
def pm():
    return hypothesis_model(portal())


def par_of(pm, key):
    return pm.parameters[pm.param_index(key)]


def test_element_factor(pm):
    par = par_of(pm, (8, "I"))
    assert par.hyp is ELEMENT and kind_of(par) is ELEMENT
    assert ELEMENT.unit(par) == par.unit == "x"
    assert ELEMENT.value(par, 0.25) == par.value(0.25) == 1.25
    assert ELEMENT.describe(par) == {"kind": "element", "element": 8, "type": "I"}
    assert ELEMENT.sentence(par, 0.25) == "element 8: bending stiffness EI is 1.25 times the model's"
    assert par.sentence(0.25, 0.031) == "element 8: bending stiffness EI is 1.25 times the model's (std 0.031)"
    assert par.sentence(0.25, float("nan")) == par.sentence(0.25)
    assert ELEMENT.is_factor and not ELEMENT.is_extension and not ELEMENT.is_spring
    assert ELEMENT.label(par.describe()) == "element 8: I"


def test_point_mass(pm):
    par = par_of(pm, ("mass", 11))
    m = par.scale
    assert par.hyp is POINT_MASS and POINT_MASS.tag == "mass"
    assert par.unit == "kg"
    assert par.value(0.0) == 0.0 and par.value(2.0) == pytest.approx(2.0 * m)
    assert par.describe() == {"kind": "point_mass", "node": 11}
    assert par.sentence(2.0, 0.5) == f"a mass of {2 * m:.3g} kg is missing at node 11 (std 0.5 kg)"
    assert POINT_MASS.is_extension and not POINT_MASS.is_factor and not POINT_MASS.is_spring
    assert POINT_MASS.label(par.describe()) == "point mass at node 11"
    assert POINT_MASS.candidate_sentence(par, 0.5) == "a mass of 0.5 kg missing at node 11"


def test_support_springs(pm):
    rot, tr = par_of(pm, ("spring", 20, "rz")), par_of(pm, ("spring", 0, "ux"))
    assert rot.hyp is SUPPORT_SPRING and tr.hyp is SUPPORT_SPRING
    assert rot.unit == "N m/rad" and tr.unit == "N/m"
    assert rot.value(0.0) == rot.scale and rot.value(-0.5) == pytest.approx(0.5 * rot.scale)
    assert rot.describe() == {"kind": "support_spring", "node": 20, "dof": "rz"}
    assert rot.sentence(-0.5) == (f"the support at node 20 is not rigid in rz: rotational stiffness "
                                  f"{0.5 * rot.scale:.3g} N m/rad")
    assert tr.sentence(-0.5, 1e3) == (f"the support at node 0 is not rigid in ux: translational stiffness "
                                      f"{0.5 * tr.scale:.3g} N/m (std 1e+03 N/m)")
    assert SUPPORT_SPRING.is_extension and SUPPORT_SPRING.is_spring and not SUPPORT_SPRING.is_factor
    assert SUPPORT_SPRING.label(rot.describe()) == "support spring at node 20 rz"
    assert tr.hyp.candidate_sentence(tr, 2e5) == "the support at node 0 flexible in ux: stiffness 2e+05 N/m"


def test_hinge_spring(pm):
    par = par_of(pm, ("hinge", 6, 7))
    assert par.hyp is HINGE_SPRING and par.unit == "N m/rad"
    assert par.value(-0.9) == pytest.approx(0.1 * par.scale)
    assert par.describe() == {"kind": "hinge_spring", "node": 6, "dof": "rz", "element": 7}
    assert par.sentence(-0.9) == (f"the joint at node 6 is flexible (connection of element 7): "
                                  f"rotational stiffness {0.1 * par.scale:.3g} N m/rad")
    assert HINGE_SPRING.is_spring and HINGE_SPRING.is_extension
    assert HINGE_SPRING.label(par.describe()) == "joint of element 7 at node 6"
    assert par.hyp.candidate_sentence(par, 2e3) == "the joint at node 6 flexible (element 7): 2e+03 N m/rad"


def test_substructure_factor():
    K = sp.eye(3, format="csc")
    sub = ParametricModel.from_matrices(K, K, [("K1", K)]).parameters[0]
    assert sub.kind == "element" and sub.hyp is SUBSTRUCTURE  # a factor told apart by its key
    assert sub.unit == "x" and sub.value(-0.2) == 0.8
    assert sub.describe() == {"kind": "substructure", "name": "K1", "type": "factor"}
    assert sub.sentence(-0.2) == "substructure K1: stiffness is 0.8 times the model's"
    assert SUBSTRUCTURE.label(sub.describe()) == "substructure K1"
    with pytest.raises(InputError, match="cannot write parameter .* into a frame model"):
        sub.hyp.write(sub, 0.8, FrameEdits())


def test_write_gathers_the_frame_edits(pm):
    ed = FrameEdits()
    for key, v in (((8, "I"), 2.0), ((8, "I"), 1.5), (("mass", 11), 3.0), (("spring", 20, "rz"), 5e4),
                   (("hinge", 6, 7), 2e3)):
        par = par_of(pm, key)
        par.hyp.write(par, v, ed)
    assert ed.factors == {(8, "I"): 3.0} and ed.masses == {11: 3.0}
    assert ed.springs == [(20, "rz", 5e4)] and ed.release == {20: {"rz"}} and ed.hinges == [(6, 7, 2e3)]
    p = [0.0] * pm.n_params
    p[pm.param_index(("mass", 11))] = 1.0
    assert apply(portal(), pm, p).point_masses == {11: par_of(pm, ("mass", 11)).scale}


def test_a_mass_a_round_off_below_zero_is_no_mass(pm):
    """An optimizer's bound tolerance leaves a point mass at -1e-9 of its scale: written as 0 kg
    (the model stays valid); a mass clearly below zero is still refused."""
    j = pm.param_index(("mass", 10))
    p = [0.0] * pm.n_params
    p[j] = -1e-9
    assert apply(portal(), pm, p, keep=[j]).point_masses.get(10, 0.0) == 0.0
    p[j] = -0.1
    with pytest.raises(InputError, match="point mass at node 10: must be finite and >= 0"):
        apply(portal(), pm, p, keep=[j])


def test_only_springs_tie(pm):
    with pytest.raises(InputError, match=r"parameter \(8, 'I'\) is not a spring extension"):
        pm.tied([pm.param_index((8, "I"))])


def test_kind_lookup_and_unknown_name():
    for name in ("element", "group", "substructure", "point_mass", "support_spring", "hinge_spring",
                 "ground_spring"):
        assert kind(name).name == name and kind(kind(name)) is kind(name)
    assert KINDS == ("element", "point_mass", "support_spring", "hinge_spring")
    with pytest.raises(InputError, match="unknown hypothesis kind 'crack'; choose from element, group, substructure, "
                                         "point_mass, support_spring, hinge_spring, ground_spring"):
        kind("crack")
    with pytest.raises(InputError, match="unknown hypothesis kind None"):
        kind(None)
    assert hypotheses.PointMass() is POINT_MASS and pickle.loads(pickle.dumps(POINT_MASS)) is POINT_MASS


def test_every_parameter_kind_maps_to_a_kind(pm):
    names = {par.kind for par in pm.parameters}
    assert names == set(KINDS)
    for par in pm.parameters:
        k = kind(par.kind)
        assert par.hyp is k and k.name == par.kind == par.describe()["kind"]
        assert k.is_spring == (par.rebase and k.is_extension)
        assert (k.tag is None) == k.is_factor and (k.is_factor or par.key[0] == k.tag)
