"""``plan`` and ``cre-nlp plan``: detectable changes against closed forms and exact eigen-solutions,
the thresholds, the placement, the JSON, the report and bad input (one line, exit 2)."""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import scipy.sparse as sp
from scipy import optimize, stats

from cre_nlp.cli.app import main
from cre_nlp.data.testdata import TestData
from cre_nlp.decide.likelihood import residual, weights
from cre_nlp.lab import structures as S
from cre_nlp.model.parametric import ParametricModel
from cre_nlp.planning import plan

ROOT = Path(__file__).resolve().parents[1]
SF, SS = 0.01, 0.03


def _oscillator(k=4.0e4, m=10.0):
    return ParametricModel.from_matrices(sp.csc_matrix([[k]]), sp.csc_matrix([[m]]), [("spring", sp.csc_matrix([[k]]))],
                                         dof_labels=((1, "ux"),), name="oscillator")


def _row(assessment, label):
    return next(r for r in assessment.hypotheses if r.label == label)


def test_single_dof_oscillator_closed_form():
    """One mode, one sensor: the data are one frequency (the shape's scale is fitted, so it
    carries nothing), chi2 and the likelihood ratio are the same statistic, and the detectable
    change follows from P(|z + sqrt(lam)| > sqrt(t)) = 0.8 and f = f0 sqrt(k/m) in closed form."""
    m = 10.0
    a = plan(_oscillator(m=m), 1, noise=(SF, SS), sensors=[(1, "ux")]).planned
    assert a.dof == 1
    assert a.chi2_threshold == pytest.approx(stats.chi2.isf(0.005, 1))
    assert a.lr_threshold == pytest.approx(stats.chi2.isf(0.005, 1), rel=0.10)  # 4,000 seeded draws
    t = min(a.lr_threshold, a.chi2_threshold)
    lam = optimize.brentq(lambda x: stats.norm.sf(math.sqrt(t) - math.sqrt(x)) + stats.norm.cdf(-math.sqrt(t) - math.sqrt(x))
                          - 0.8, 0.0, 100.0)
    assert a.noncentrality == pytest.approx(lam, rel=2e-3)
    shift = SF * math.sqrt(lam)  # |f0 / f - 1| at detection
    mass = _row(a, "point mass at node 1")
    assert mass.unit == "kg"
    assert mass.detectable_change == pytest.approx(m * ((1 + shift) ** 2 - 1), rel=5e-3)
    factor = _row(a, "substructure spring")
    assert factor.detectable_change == pytest.approx(1 / (1 - shift) ** 2 - 1, rel=5e-3)
    assert factor.detectable_decrease == pytest.approx(1 - 1 / (1 + shift) ** 2, rel=5e-3)
    ground = _row(a, "spring to ground at node 1 ux")
    assert ground.detectable_change == pytest.approx(4.0e4 * (1 / (1 - shift) ** 2 - 1), rel=5e-3)


def _exact_noncentrality(real, model, sensors, n_modes):
    """|r|^2 of the nominal model against the exact modes of ``real``, in the std a test states."""
    from cre_nlp.data.simulate import simulate_test

    ex = simulate_test(real, sensors=list(sensors), n_modes=n_modes)
    std = SS * np.abs(ex.shapes).max(axis=0)[None, :] * np.ones_like(ex.shapes)
    test = TestData(ex.sensors, ex.freq, ex.shapes, 0.005 * ex.freq, std)
    pm = model.parametric()
    r = residual(pm, np.zeros(pm.n_params), test, weights(test))
    return float(r @ r)


@pytest.mark.parametrize("effect", ["stiffness down", "missing mass", "flexible support", "flexible joint"])
def test_cantilever_detectable_change_is_the_noncentrality_of_the_real_structure(effect):
    """The frame with the effect written in at the predicted change (``Effect.real``: the
    support released onto a spring, the joint's element end on its own node -- not the plan's
    parametrization) moves the data by the noncentrality the plan detects, within 3 %."""
    model = S.cantilever()
    a = plan(model, 5, noise=(0.005, SS), sensors=S.CANTILEVER_SENSORS).planned
    where = {"stiffness down": "element 3: I", "missing mass": "point mass at node 11",
             "flexible support": "support spring at node 0 rz", "flexible joint": "joint of element 7 at node 6"}
    r = _row(a, where[effect])
    if effect == "stiffness down":
        eff = S.Effect(effect, "cantilever", factors=((3, "I", 1 - r.detectable_decrease),))
    elif effect == "missing mass":
        eff = S.Effect(effect, "cantilever", masses=((11, r.detectable_change),))
    elif effect == "flexible support":
        eff = S.Effect(effect, "cantilever", support_springs=((0, "rz", r.detectable_change),))
    else:
        eff = S.Effect(effect, "cantilever", hinges=((6, 7, r.detectable_change),))
    lam = _exact_noncentrality(eff.real(model), model, S.CANTILEVER_SENSORS, 5)
    assert lam == pytest.approx(a.noncentrality, rel=0.03)


def test_thresholds_and_sight_of_the_portal():
    a = plan(S.portal(), 6, noise=(0.005, SS), sensors=S.PORTAL_SENSORS).planned
    n = 6 * len(S.PORTAL_SENSORS)  # 6 frequencies and 13 shape components per mode (one scale each)
    assert a.dof == n
    assert a.chi2_threshold == pytest.approx(stats.chi2.isf(0.005, n))
    # the largest of many correlated ratios: above one ratio's threshold, below a Bonferroni bound
    assert stats.chi2.isf(0.005, 1) < a.lr_threshold < stats.chi2.isf(0.005 / len(a.hypotheses), 1)
    assert a.observability.min() > 0.5 and not a.groups


def test_three_sensors_near_the_tip_cannot_tell_three_modes_apart():
    a = plan(S.cantilever(), 3, noise=(0.005, SS), sensors=[(15, "uy"), (14, "uy"), (13, "uy")],
             candidate_dofs=("uy",)).planned
    assert a.groups, "three sensors near the tip on three modes: some look alike"
    g, sep, mac = a.groups[0]
    assert sep is not None and mac < np.max(a.mac[np.ix_(g, g)] - np.eye(len(g)))


def test_placement_finds_the_best_set_and_shrinks_a_poor_ones_worst_change():
    """Five sensors crowded near the clamp see little of the tip: the placed set is the best of
    all 3,003 sets of five (first order, modes kept apart), and shrinks the worst detectable
    change of the tip's hypotheses (re-assessed at the chosen set) by more than 1.5 x."""
    import itertools

    from cre_nlp.hypotheses.frame import extension
    from cre_nlp.planning.jacobian import sensitivities
    from cre_nlp.planning.placement import Placement
    from cre_nlp.planning.whitened import Noise

    names = ["element 15: I", "joint of element 15 at node 14", "point mass at node 15"]
    crowded = [(1, "uy"), (2, "uy"), (3, "uy"), (4, "uy"), (5, "uy")]
    pl = plan(S.cantilever(), 5, noise=(0.005, SS), sensors=crowded, candidate_dofs=("uy",), hypotheses=names)
    assert pl.gain > 1.5 and pl.gain <= pl.gain_bound
    pm = extension(S.cantilever()).pm
    labels = [lab for lab in S.cantilever().parametric().dof_labels if lab[1] == "uy"]
    pool = crowded + [lab for lab in labels if lab not in crowded]
    sens = sensitivities(pm, pm.modes(11), 5, pm.sensor_index(pool), list(range(len(pm.parameters))))
    named = list(pl.named)
    scale = np.array([pl.planned.hypotheses[c].relative for c in named]) * pl.planned.norms[named]
    P = Placement(sens, Noise(0.005, SS), named, scale)
    best = min(itertools.combinations(range(len(pool)), 5),
               key=lambda c: P.worst(list(c)) if P.mac(list(c)) <= 0.9 else math.inf)
    chosen = [pool.index(tuple(s)) for s in pl.proposed.sensors]
    assert P.worst(chosen) == pytest.approx(P.worst(list(best)), rel=1e-9)


def test_json_names_every_hypothesis_with_kind_place_and_change(tmp_path):
    out = tmp_path / "plan.json"
    st = main(["plan", str(ROOT / "cases" / "portal_frame.json"), "--modes", "6", "--noise", "0.005", "0.03",
               "--sensors", str(ROOT / "cases" / "portal_sensors.json"), "--candidate-dofs", "ux", "uy",
               "--json", str(out), "--quiet"])
    assert st == 0
    d = json.loads(out.read_text())
    api = plan(S.portal(), 6, noise=(0.005, 0.03), sensors=S.PORTAL_SENSORS, candidate_dofs=("ux", "uy"))
    hyps = d["planned"]["hypotheses"]
    assert len(hyps) == len(api.planned.hypotheses) == 84
    by_label = {h["label"]: h for h in hyps}
    mass = by_label["point mass at node 10"]
    assert mass["kind"] == "point_mass" and mass["node"] == 10 and mass["unit"] == "kg"
    assert mass["detectable_change"] == pytest.approx(_row(api.planned, "point mass at node 10").detectable_change)
    el = by_label["element 3: I"]
    assert el["kind"] == "element" and el["element"] == 3 and el["type"] == "I" and el["unit"] == "relative"
    joint = by_label["joint of element 7 at node 6"]
    assert joint["kind"] == "hinge_spring" and joint["node"] == 6 and joint["element"] == 7
    assert joint["unit"] == "N m/rad" and joint["detectable_change"] > 0
    assert len(d["proposed"]["sensors"]) == 14 and d["gain"] >= 1.0


def test_report_files(tmp_path):
    pytest.importorskip("matplotlib")
    from cre_nlp.report.plan import write_plan_report

    model = S.space_frame()
    pl = plan(model, 4, noise=(0.005, SS), sensors=S.SPACE_SENSORS[:12], candidate_dofs=("ux", "uy"), n_sensors=12)
    figs = write_plan_report(pl, model, tmp_path)
    for name in ("report.html", "report.md", "report.json", "plan_structure.png", "plan_mac.png"):
        assert (tmp_path / name).stat().st_size > 1000
    ch = figs["plan_structure"]["element_changes"]
    best = {}
    for r in pl.proposed.hypotheses:
        if r.where["kind"] == "element" and r.detectable_change is not None:
            best[r.where["element"]] = min(best.get(r.where["element"], math.inf), r.detectable_change)
    assert ch == pytest.approx(best)
    assert len(figs["plan_mac"]["auto_mac"]["proposed"]) == 4


def _bad(argv, capsys, needle):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error:") and needle in err[0], err


def test_bad_input_one_line_exit_2(tmp_path, capsys):
    model = str(ROOT / "cases" / "portal_frame.json")
    sensors = str(ROOT / "cases" / "portal_sensors.json")
    base = ["plan", model, "--modes", "6", "--noise", "0.005", "0.03", "--quiet"]
    fixed = tmp_path / "candidates.json"
    fixed.write_text(json.dumps({"candidates": [{"node": 5, "dof": "ux"}, {"node": 0, "dof": "ux"}]}))
    _bad(base + ["--sensors", sensors, "--candidates", str(fixed)], capsys, "fixed by a support")
    _bad(base + ["--sensors", sensors, "--candidate-dofs", "ux", "--n-sensors", "500"], capsys, "500 sensors")
    _bad(["plan", model, "--modes", "1000", "--noise", "0.005", "0.03", "--sensors", sensors], capsys, "1000 target modes")
    _bad(base + ["--sensors", sensors, "--kinds", "magic"], capsys, "magic")
    _bad(base + ["--candidate-dofs", "uz", "--n-sensors", "4"], capsys, "'uz'")
    _bad(base + ["--candidate-dofs", "ux", "--n-sensors", "4"], capsys, "4 placed sensors for 6 modes")
    _bad(base, capsys, "--sensors")
    _bad(["plan", model, "--modes", "6", "--noise", "0", "0.03", "--sensors", sensors], capsys, "FREQ")
    _bad(base + ["--sensors", sensors, "--hypotheses", "point mass at node 99", "--candidate-dofs", "ux"], capsys,
         "no hypothesis")
    _bad(base + ["--sensors", sensors, "--power", "1.5"], capsys, "power")
    _bad(base + ["--sensors", sensors, "--level", "0"], capsys, "level")


def test_adjoint_shape_derivatives_equal_nelson():
    """The pool rows of dphi through the adjoint (n_pool + 1 solves) are those of the package's
    Nelson solve per parameter (``model.sensitivity``), for every hypothesis of the portal."""
    from cre_nlp.hypotheses import extension
    from cre_nlp.model.sensitivity import derivative_matrices, mode_derivatives
    from cre_nlp.planning.jacobian import mode_sensitivities

    pm = extension(S.portal()).pm
    modes = pm.modes(4)
    pool = pm.sensor_index(S.PORTAL_SENSORS)
    hyps = list(range(len(pm.parameters)))
    K, M = pm.K(), pm.M()
    dK, dM = derivative_matrices(pm, hyps)
    for i in range(4):
        dl, dp = mode_sensitivities(pm, K, M, modes.lam[i], modes.phi[:, i], pool, hyps)
        dl_ref, dp_ref = mode_derivatives(K, M, modes.lam[i], modes.phi[:, i], dK, dM)
        assert np.allclose(dl, dl_ref, rtol=1e-10, atol=1e-12 * np.abs(dl_ref).max())
        assert np.allclose(dp, dp_ref[pool], rtol=1e-6, atol=1e-7 * np.abs(dp_ref[pool]).max())


def test_repeated_modes_are_flagged():
    """The symmetric space frame's modes 5 and 6 share a frequency: the plan says so."""
    sens = [(n, d) for n in range(4, 12) for d in ("ux", "uy")]
    pl = plan(S.space_frame(), 6, noise=(0.005, SS), sensors=sens)
    assert pl.repeated == [(5, 6)]
    assert "repeated target modes 5 and 6" in pl.summary()
    assert plan(S.space_frame(), 4, noise=(0.005, SS), sensors=sens).repeated == []
