"""The building frames of the diagnose benchmark (cre_nlp.lab.structures.building).

Exact free-DOF counts (3 per node above the clamped bases), sensors on free DOFs, the
hidden flexible joint among the hinge candidates ``extend`` generates, and large enough
to be seen in frequency 1 (> 0.5 %) on the frames up to ~350 DOFs.
"""
import pytest

from cre_nlp.errors import InputError
from cre_nlp.hypotheses.frame import extend
from cre_nlp.lab.structures import (
    BUILDING_SIZES,
    building,
    building_beam_elements,
    building_dofs,
    building_joint,
    building_joint_effect,
    building_midspan,
    building_sensors,
)

DOFS = {(2, 2): 48, (5, 3): 153, (5, 7): 357, (7, 11): 759, (16, 20): 3000, (24, 45): 9990}
SMALL = BUILDING_SIZES[:3]


def test_sizes_and_dof_counts():
    assert set(BUILDING_SIZES) == set(DOFS)
    for (bays, storeys), n in DOFS.items():
        fr = building(bays, storeys)
        _, labels = fr.dof_map()
        assert len(labels) == n == building_dofs(bays, storeys)
        assert len(fr.elements) == 2 * (2 * bays + 1) * storeys
    for split in (1, 3, 4):
        assert len(building(3, 2, split=split).dof_map()[1]) == building_dofs(3, 2, split)


def test_geometry_and_numbering():
    bays, storeys, split = 3, 4, 3
    fr = building(bays, storeys, split=split, bay=5.0, storey=3.0)
    assert fr.nodes[building_joint(bays, 2, 3)] == (10.0, 9.0)
    assert set(fr.supports) == {building_joint(bays, i, 0) for i in range(bays + 1)}
    by_id = {e.id: e for e in fr.elements}
    els = building_beam_elements(bays, storeys, split, 1, 2)
    assert by_id[els[0]].nodes[0] == building_joint(bays, 1, 2)
    assert by_id[els[-1]].nodes[1] == building_joint(bays, 2, 2)
    x, y = fr.nodes[building_midspan(bays, storeys, split, 1, 2)]
    assert y == 6.0 and 5.0 < x < 10.0
    # columns and beams have their own sections
    assert by_id[1].I != by_id[els[0]].I
    with pytest.raises(InputError):
        building(0, 2)


@pytest.mark.parametrize("size", BUILDING_SIZES, ids=[f"{b}x{s}" for b, s in BUILDING_SIZES])
def test_sensors_are_free_dofs(size):
    bays, storeys = size
    index, _ = building(bays, storeys).dof_map()
    sensors = building_sensors(bays, storeys)
    assert len(sensors) == (bays + 2) * storeys == len(set(sensors))
    assert all(s in index for s in sensors)


@pytest.mark.parametrize("size", SMALL, ids=[f"{b}x{s}" for b, s in SMALL])
def test_hidden_joint_is_a_candidate_and_is_seen(size):
    bays, storeys = size
    fr = building(bays, storeys)
    effect = building_joint_effect(bays, storeys)
    ((node, element, k),) = effect.hinges
    _, cands = extend(fr)
    assert ("hinge", node, element) in cands
    # an interior column at the middle floor, the beam's left end
    i, j = node % (bays + 1), node // (bays + 1)
    assert 0 < i < bays and j == (storeys + 1) // 2
    assert k > 0
    f0 = fr.parametric(parameters=[]).modes(1).freq[0]
    f1 = effect.real(fr).parametric(parameters=[]).modes(1).freq[0]
    assert f1 < f0 * (1 - 0.005)
