"""The held-out benchmark's generator (studies/heldout_cases.py): a case follows from its seed
alone, the two sets differ, a hidden effect's size is its stated multiple of the planner's
detectable change, and a small case runs through ``diagnose`` (studies/heldout.py)."""
import math
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "studies"))

import heldout
import heldout_cases as hc

#: the development cases the checks look among (each described in well under a second)
LOOK = range(16)


def _same(a, b):
    a, b = dict(a), dict(b)
    a.pop("seconds"), b.pop("seconds")
    return a == b


@pytest.fixture(scope="module")
def described():
    return {i: hc.describe(hc.case_seed("development", i), "development", i) for i in LOOK}


def test_the_seeds_are_fixed_and_the_sets_differ():
    assert (hc.DEVELOPMENT_SEED, hc.HELD_OUT_SEED) == (20261225, 90731)
    dev = [hc.case_seed("development", i) for i in range(50)]
    held = [hc.case_seed("held-out", i) for i in range(50)]
    assert len(set(dev)) == 50 and not set(dev) & set(held)
    assert dev == [hc.case_seed("development", i) for i in range(50)]
    with pytest.raises(ValueError):
        hc.case_seed("test", 0)


def test_a_case_follows_from_its_seed(described):
    i = next(i for i, d in described.items() if d["effects"] and d["noise"]["kind"] != "records")
    d = described[i]
    assert _same(hc.describe(d["seed"], "development", i), d)
    (_, t1), (_, t2) = hc.build(d), hc.build(d)
    assert np.array_equal(t1.freq, t2.freq) and np.array_equal(t1.shapes, t2.shapes)
    assert np.array_equal(t1.shape_std, t2.shape_std)
    other = hc.describe(hc.case_seed("held-out", i), "held-out", i)
    assert other["structure"] != d["structure"] or other["sensors"] != d["sensors"]


def test_an_effect_is_its_multiple_of_the_detectable_change(described):
    from cre_nlp import plan

    seen = set()
    for d in described.values():
        effs = hc.effects_of(d)
        if not effs or not {e["kind"] for e in effs} - seen:
            continue
        model, _, _ = hc.structure(d["structure"])
        nz = d["noise"]
        rows = plan(model, d["n_modes"], noise=(nz["freq"], nz["shape"]), sensors=[tuple(s) for s in d["sensors"]],
                    level=hc.LEVEL, power=hc.POWER,
                    noise_model="multiplicative" if nz["kind"] == "multiplicative" else "channel"
                    ).to_dict()["planned"]["hypotheses"]
        for e in effs:
            seen.add(e["kind"])
            (row,) = [r for r in rows if r["label"] == e["label"]]
            m = e["multiple"]
            assert hc.MULTIPLE_RANGE[0] <= m <= hc.MULTIPLE_RANGE[1]
            if e["kind"] in ("element", "substructure"):
                det = row["detectable_change"] if e["direction"] == "up" else row["detectable_decrease"]
                want = 1 + m * det if e["direction"] == "up" else 1 - m * det
            elif e["kind"] in ("support_spring", "hinge_spring"):
                det, want = row["detectable_change"], row["detectable_change"] / m
            else:
                det, want = row["detectable_change"], m * row["detectable_change"]
            assert math.isclose(e["detectable"], det, rel_tol=1e-9)
            assert math.isclose(e["value"], want, rel_tol=1e-9), e
    assert len(seen) >= 3


def test_a_small_case_runs_through_diagnose(described):
    """The smallest cases with effects, stated noise and two sensors more than modes, until one is
    not refused (a refusal is a row too)."""
    order = sorted((d["dofs"], i) for i, d in described.items() if d["effects"] and len(d["sensors"]) >= d["n_modes"] + 2
                   and d["noise"]["kind"] in ("channel", "multiplicative"))
    for _, i in order[:3]:
        row = heldout._one("development", i)
        assert set(row) <= set(heldout.FIELDS)
        assert row["n_effects"] == len(hc.effects_of(described[i]))
        if row["verdict"].startswith("refused"):
            continue
        assert row["verdict"] in ("adequate", "parameter error", "model-form error", "noise statement optimistic")
        assert len(row["effect_found"].split(";")) == row["n_effects"]
        assert float(row["chi2_before"]) > 0
        return
    pytest.fail("the three smallest cases were all refused")
