"""The Markdown/PNG report (cre_nlp.report.figures) and ``--report`` of the CLI."""
import dataclasses
import json
import math
import pathlib

import numpy as np
import pytest

pytest.importorskip("matplotlib")

from cre_nlp.cli.app import main
from cre_nlp.cli.run import run_case
from cre_nlp.errors import InputError
from cre_nlp.report import figures, write

ROOT = pathlib.Path(__file__).parents[1]
CASE = ROOT / "cases" / "cantilever.py"
PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def result():
    return run_case(str(CASE))


@pytest.fixture(scope="module")
def report(result, tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    return out, write.write_report(result, out)


def _plain(d):
    return json.loads(json.dumps(d))  # tuples -> lists, as in the file


def test_files_exist_and_figures_are_png(report):
    out, paths = report
    assert pathlib.Path(paths["markdown"]) == out / "report.md"
    assert pathlib.Path(paths["json"]) == out / "report.json"
    assert pathlib.Path(paths["html"]) == out / "report.html"
    # no stated std and the data stated exact (the case passes noise (0, 0)): no residuals in std and
    # no noise test to draw
    assert set(paths["figures"]) == {"error_map_stage1", "error_map_stage2", "structure", "frequencies",
                                     "mode_shapes", "mac"}
    md = (out / "report.md").read_text(encoding="utf-8")
    for name, p in paths["figures"].items():
        p = pathlib.Path(p)
        assert p.parent == out
        data = p.read_bytes()
        assert len(data) > 1000 and data[:8] == PNG, name
        assert f"]({p.name})" in md, name  # referenced relatively, so the directory is self-contained


def test_json_is_to_dict_plus_mac_matrix(report, result):
    out, _ = report
    saved = json.loads((out / "report.json").read_text(encoding="utf-8"))
    mm = saved.pop("mac_matrix")
    shapes = saved.pop("mode_shapes")
    assert saved == _plain(result.to_dict())
    assert shapes["measured"] == result.test.shapes.tolist()
    assert mm["initial"] == result.initial_pairing.mac_matrix.tolist()
    assert mm["updated"] == result.updated_pairing.mac_matrix.tolist()
    assert len(mm["initial"]) == result.test.n_modes


def test_markdown_frequency_table_matches_json(report):
    out, _ = report
    d = json.loads((out / "report.json").read_text(encoding="utf-8"))
    md = (out / "report.md").read_text(encoding="utf-8")
    section = md.split("## Frequencies\n", 1)[1].split("\n## ", 1)[0]
    rows = [ln for ln in section.splitlines() if ln.startswith("| ") and ln[2].isdigit()]
    assert len(rows) == len(d["frequencies"]["measured"]) == 5
    fr, er, mac = d["frequencies"], d["frequency_errors_pct"], d["mac"]
    for i, ln in enumerate(rows):
        cells = [float(c) for c in ln.strip("|").split("|")]
        assert cells[0] == i + 1
        for got, want in zip([cells[1], cells[2], cells[4]], [fr["measured"][i], fr["initial"][i], fr["updated"][i]]):
            assert math.isclose(got, want, abs_tol=5.1e-5)
        for got, want in zip([cells[3], cells[5]], [er["initial"][i], er["updated"][i]]):
            assert math.isclose(got, want, rel_tol=5e-3, abs_tol=1e-300)
        for got, want in zip(cells[6:8], [mac["initial"][i], mac["updated"][i]]):
            assert math.isclose(got, want, abs_tol=5.1e-5)
    assert "Findings: element 8: bending stiffness EI is 2.00 times the model's" in md
    assert d["stop_reason"] in md


def test_error_maps_plot_the_json_element_errors(report):
    out, paths = report
    d = json.loads((out / "report.json").read_text(encoding="utf-8"))
    for k, st in enumerate(d["stages"]):
        data = paths["data"][f"error_map_stage{k + 1}"]
        assert data["stage"] == k + 1
        assert dict(zip(data["zones"], data["values"])) == st["element_errors"]
        assert f"{st['global_error']:.4g}" in data["title"] and f"{st['r']:g}" in data["title"]
        assert math.isclose(sum(data["shares"]), 1.0, rel_tol=1e-9)
    s1 = paths["data"]["error_map_stage1"]
    assert s1["worst"] == "8"
    assert max(zip(s1["values"], s1["zones"]))[1] == "8"
    assert s1["highlight"] == ["8"]  # the selected parameter's zone
    assert paths["data"]["error_map_stage2"]["earlier"] == ["8"]
    # the ranked Markdown table starts with the worst zone
    md = (out / "report.md").read_text(encoding="utf-8")
    stage1 = md.split("## Stage 1", 1)[1].split("## Stage 2", 1)[0]
    assert "| 1 | 8 | " in stage1 and "**element 8: I**" in stage1


def test_structure_marks_element_8_corrected(report, result):
    _, paths = report
    s = paths["data"]["structure"]
    assert set(s["corrected"]) == {8}
    assert "x2.00" in s["corrected"][8] and "I" in s["corrected"][8]
    assert s["worst"] == 8
    assert s["supports"] == {0: ("ux", "uy", "rz")}
    assert s["sensors"] == [tuple(x) for x in result.test.sensors]
    st1 = result.to_dict()["stages"][0]
    assert math.isclose(s["shares"][8], 100 * st1["element_errors"]["8"] ** 2 / st1["global_error"] ** 2)


def test_frequency_and_mac_figures_plot_the_json(report):
    out, paths = report
    d = json.loads((out / "report.json").read_text(encoding="utf-8"))
    f = paths["data"]["frequencies"]
    assert [f["measured"], f["initial"], f["updated"]] == [d["frequencies"][k] for k in ("measured", "initial", "updated")]
    assert [f["error_initial"], f["error_updated"]] == [d["frequency_errors_pct"][k] for k in ("initial", "updated")]
    m = paths["data"]["mac"]
    assert m["initial"] == d["mac_matrix"]["initial"] and m["updated"] == d["mac_matrix"]["updated"]


def test_non_frame_model_skips_the_drawing(result, tmp_path, monkeypatch):
    for name in ("plot_error_map", "plot_frequencies", "plot_mac"):  # the drawing itself is tested above
        monkeypatch.setattr(figures, name, lambda *a, **k: {})
    called = []
    monkeypatch.setattr(figures, "plot_structure", lambda *a, **k: called.append(1))
    res = dataclasses.replace(result, model=dataclasses.replace(result.model, frame=None))
    out = write.write_report(res, tmp_path)
    assert not called and "structure" not in out["figures"]
    md = (tmp_path / "report.md").read_text(encoding="utf-8")
    assert "No structure drawing: the model is not a Frame2D" in md


def test_missing_matplotlib_is_an_input_error(result, tmp_path, monkeypatch):
    import builtins

    real_import = builtins.__import__

    def fake(name, *args, **kw):
        if name == "matplotlib" or name.startswith("matplotlib."):
            raise ImportError(name)
        return real_import(name, *args, **kw)

    monkeypatch.setattr(builtins, "__import__", fake)
    with pytest.raises(InputError, match=r"--report needs matplotlib: pip install 'cre_nlp\[report\]'"):
        write.write_report(result, tmp_path / "r")
    assert not (tmp_path / "r").exists()


def test_cli_report(tmp_path, capsys):
    out = tmp_path / "r"
    assert main(["run", str(CASE), "--report", str(out), "--quiet"]) == 0
    assert f"Report written to {out / 'report.md'}" in capsys.readouterr().out
    for name in ("report.md", "report.json", "error_map_stage1.png", "structure.png", "frequencies.png", "mac.png"):
        assert (out / name).stat().st_size > 0, name
    assert (out / "error_map_stage1.png").read_bytes()[:8] == PNG
    assert "mac_matrix" in json.loads((out / "report.json").read_text(encoding="utf-8"))


def test_the_output_checks_know_every_file_the_report_writes(report):
    """``outputs.REPORT_FILES`` repeats the report's file names for the clash checks made
    before a run: every file written must be one of them (or a stage's error map)."""
    from cre_nlp.io.outputs import REPORT_FILES, REPORT_STAGE_FIGURE

    out, _ = report
    written = sorted(p.name for p in out.iterdir())
    unknown = [n for n in written if n not in REPORT_FILES and not REPORT_STAGE_FIGURE.fullmatch(n)]
    assert written and not unknown, unknown


# --------------------------------------------------------------------------
# the figures an engineer looks for first: the findings drawn, the noise, the mode shapes
# (the portal frame's diagnosis, a space frame's, the footbridge's matrix model)
# --------------------------------------------------------------------------
SVG = b"<svg"


def _report_of(result, out):
    """The JSON report ``write_report`` writes, read back (the figures' input)."""
    write.write_report(result, out)
    return json.loads((out / "report.json").read_text(encoding="utf-8"))


@pytest.fixture(scope="module")
def portal_report(tmp_path_factory):
    dg = run_case(str(ROOT / "cases" / "portal_frame.py"))
    out = tmp_path_factory.mktemp("portal")
    return dg, _report_of(dg, out), out


@pytest.fixture(scope="module")
def space_report(tmp_path_factory):
    from cre_nlp.data.simulate import MODERATE_NOISE
    from cre_nlp.lab.structures import EFFECTS, simulated
    from cre_nlp.pipeline.diagnose import diagnose

    effect = next(e for e in EFFECTS if e.name == "corner mass")  # 200 kg at node 11
    model, test = simulated(effect, noise=MODERATE_NOISE, seed=0)
    dg = diagnose(model, test, draws=0)
    out = tmp_path_factory.mktemp("space")
    return dg, _report_of(dg, out), out


def _accepted(d):
    return [h for h in d["hypotheses"] if h["accepted"]]


def test_portal_structure_draws_the_flexible_joint_at_node_6(portal_report):
    dg, d, out = portal_report
    s = figures.plot_structure(d, dg.model, out / "structure_found.png", sensors=list(dg.test.sensors))
    (h,) = _accepted(d)
    (f,) = s["findings"]
    assert (f["kind"], f["node"], f["element"]) == ("hinge_spring", 6, 7) == (h["kind"], h["node"], h["element"])
    assert (f["x"], f["y"]) == tuple(dg.model.nodes[6])
    # the value and std of the JSON (std from resampling, else Fisher's)
    assert f"{h['value']:.3g} N m/rad" in f["text"] and f"\u00b1 {h['std_fisher']:.2g}" in f["text"]
    assert h["std"] is None and f"std {h['std_fisher']:.2g}" in h["text"]
    assert "look for" in s["caption"].lower()


def test_portal_frequency_errors_with_the_stated_std_bands(portal_report):
    dg, d, out = portal_report
    f = figures.plot_frequencies(d, out / "frequencies_bands.png")
    std = 100 * dg.test.freq_std / dg.test.freq  # the stated std, in % of each frequency
    assert f["std_pct"] == pytest.approx(std.tolist(), rel=1e-12)
    for k, s in enumerate(std):
        assert f["bands"]["1"][k] == pytest.approx((-s, s), rel=1e-12)
        assert f["bands"]["2"][k] == pytest.approx((-2 * s, 2 * s), rel=1e-12)
    assert f["error_updated"] == d["frequency_errors_pct"]["updated"]


def test_portal_residuals_before_and_after_in_std(portal_report):
    dg, d, out = portal_report
    r = figures.plot_residuals(d, out / "residuals.png")
    assert r["modes"] == [1, 2, 3, 4, 5, 6]
    assert r["freq_z"]["updated"] == [row["freq_z"] for row in d["mode_consistency"]]
    assert r["shape_chi2"]["initial"] == [row["shape_chi2"] for row in d["mode_consistency_initial"]]
    assert r["dof"] == [len(dg.test.sensors) - 1] * 6
    # the model-form error: the initial model is far beyond its std, the corrected one within it
    assert max(abs(z) for z in r["freq_z"]["initial"]) > 5 and all(r["beyond"]["initial"])
    assert not any(r["beyond"]["updated"])


def test_portal_noise_test_draws_against_the_data(portal_report):
    dg, d, out = portal_report
    n = figures.plot_noise_test(d, out / "noise_test.png")
    nf, nt = dg.noise_floor, d["noise_test"]
    assert nt["tests_data"] and nt["level"] == d["level"] == 0.01
    assert n["statistic"] == nt["data"] == list(nf.data)
    chi2, lr = n["panels"]
    assert chi2["draws"] == nt["chi2_draws"] == list(nf.chi2_draws) and len(chi2["draws"]) == len(nf.eps_draws)
    assert lr["draws"] == nt["lr_draws"] == list(nf.lr_draws)
    assert (chi2["p"], lr["p"]) == (nf.p_model, nf.p_lr(nf.data[1])) == (d["model_p_value"], nt["p_lr"])
    assert nt["removal_draws"] == list(nf.removal_draws) and nt["eps_draws"] == list(nf.eps_draws)
    assert _plain(dg.to_dict()["noise_test"]) == nt  # the diagnosis' JSON report carries the same draws


def test_portal_mode_shapes_measured_initial_updated(portal_report):
    dg, d, out = portal_report
    m = figures.plot_mode_shapes(d, dg.model, out / "mode_shapes.png")
    n_s, n_m, n_nodes = len(dg.test.sensors), dg.test.n_modes, len(dg.model.nodes)
    for w in ("measured", "initial", "updated"):
        assert np.shape(m[w]) == (n_s, n_m), w
    assert m["measured"] == dg.test.shapes.tolist() and m["views"] == ["in plane (x, y)"]
    nodes = m["nodes"]
    for w in ("initial", "updated"):
        assert set(m["nodal"][w]) == {"ux", "uy"}
        assert all(np.shape(v) == (n_nodes, n_m) for v in m["nodal"][w].values())
        # the nodal shapes are the same scaled modes as those at the sensors
        for k, (node, dof) in enumerate(dg.test.sensors):
            assert m["nodal"][w][dof][nodes.index(node)] == pytest.approx(m[w][k], rel=1e-12, abs=1e-15)
    assert m["nodal"]["updated"]["ux"][nodes.index(0)] == [0.0] * n_m  # the clamped base
    # scaled by least squares: the updated shapes lie on the measured ones
    meas, upd = np.asarray(m["measured"]), np.asarray(m["updated"])
    assert np.linalg.norm(meas - upd) < 0.2 * np.linalg.norm(meas)


def test_portal_mac_before_and_after(portal_report):
    _, d, out = portal_report
    m = figures.plot_mac(d, out / "mac_side.png")
    assert m["initial"] == d["mac_matrix"]["initial"] and m["updated"] == d["mac_matrix"]["updated"]
    assert m["pairing"]["updated"] == d["pairing"]["updated_fe_modes"]


def test_every_figure_draws_to_svg_and_png(portal_report):
    dg, d, out = portal_report
    calls = {"structure": lambda p: figures.plot_structure(d, dg.model, p, sensors=list(dg.test.sensors)),
             "frequencies": lambda p: figures.plot_frequencies(d, p),
             "residuals": lambda p: figures.plot_residuals(d, p),
             "noise_test": lambda p: figures.plot_noise_test(d, p),
             "mode_shapes": lambda p: figures.plot_mode_shapes(d, dg.model, p),
             "mac": lambda p: figures.plot_mac(d, p)}
    for name, call in calls.items():
        data = {ext: call(out / f"both_{name}.{ext}") for ext in ("svg", "png")}
        assert data["svg"] == data["png"] and data["png"]["caption"], name
        assert (out / f"both_{name}.png").read_bytes()[:8] == PNG, name
        assert SVG in (out / f"both_{name}.svg").read_bytes()[:1000], name


def test_space_frame_mass_drawn_at_its_corner_and_shapes_in_three_views(space_report):
    dg, d, out = space_report
    view = figures.oblique_view(dg.model)
    s = figures.plot_structure(d, view, out / "structure.png", sensors=list(dg.test.sensors))
    (h,) = _accepted(d)
    (f,) = s["findings"]
    assert (f["kind"], f["node"]) == ("point_mass", 11) == (h["kind"], h["node"])
    assert (f["x"], f["y"]) == view.nodes[11]  # the oblique view of the top floor's corner
    assert f"{h['value']:.3g} kg" in f["text"] and f"\u00b1 {h['std_fisher']:.2g} kg" in f["text"]
    m = figures.plot_mode_shapes(d, view, out / "mode_shapes.svg")
    assert m["views"] == ["plan (x, y)", "elevation (x, z)", "elevation (y, z)"]
    n_s, n_m = len(dg.test.sensors), dg.test.n_modes
    assert all(np.shape(m[w]) == (n_s, n_m) for w in ("measured", "initial", "updated"))
    assert set(m["nodal"]["updated"]) == {"ux", "uy", "uz"}
    assert all(np.shape(v) == (len(dg.model.nodes), n_m) for v in m["nodal"]["initial"].values())
    f = figures.plot_frequencies(d, out / "frequencies.png")
    assert f["bands"]["2"][0] == pytest.approx((-2 * 100 * d["noise"]["frequency"], 2 * 100 * d["noise"]["frequency"]))
    n = figures.plot_noise_test(d, out / "noise_test.png")
    assert n["statistic"] == d["noise_test"]["data"] == list(dg.noise_floor.data)


FOOTBRIDGE_DATA = ROOT.parent / "shared" / "data" / "smu-ywang-structures" / "steel_pedestrian_bridge"


@pytest.fixture(scope="module")
def footbridge_report(tmp_path_factory):
    import importlib.util
    import os
    import warnings

    data = pathlib.Path(os.environ.get("CRE_NLP_SMU_DATA") or FOOTBRIDGE_DATA)
    if not all((data / f).is_file() for f in ("SteelPedestrianBridgeExp.mat", "ExpModeInfo_FEM.mat")):
        pytest.skip(f"SMU footbridge data not found in {data} (set CRE_NLP_SMU_DATA)")
    spec = importlib.util.spec_from_file_location("footbridge_case_for_figures", ROOT / "cases" / "footbridge.py")
    case = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(case)
    share = dataclasses.replace(case.strategy, floor_rule="z99", noise_floor_draws=8, min_gain=0.05, max_stages=3)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = case.update_footbridge(case.pm, case.test.subset([0, 1, 2, 3]), strategy=share)
    out = tmp_path_factory.mktemp("footbridge")
    return res, _report_of(res, out), out


def test_footbridge_shapes_per_sensor_and_the_share_rule_draws(footbridge_report):
    res, d, out = footbridge_report
    m = figures.plot_mode_shapes(d, None, out / "mode_shapes.png")
    assert m["views"] == ["sensors"] and "nodal" not in m
    assert all(np.shape(m[w]) == (58, 4) for w in ("measured", "initial", "updated"))
    n = figures.plot_noise_test(d, out / "noise_test.svg")
    nf, nt = res.noise_floor, d["noise_test"]
    assert not nt["tests_data"] and nt["level"] is None and nt["data"] is None
    assert n["statistic"] == [nt["data_eps"], nt["data_removal"]] == [res.global_error_initial, max(
        s.removal for s in res.stages[0].scores)]
    eps, share_panel = n["panels"]
    assert eps["draws"] == list(nf.eps_draws) and share_panel["draws"] == list(nf.removal_draws)
    assert share_panel["threshold"] == nf.removal
    f = figures.plot_frequencies(d, out / "frequencies.png")
    std = 100 * res.test.freq_std / res.test.freq
    assert [b[1] for b in f["bands"]["1"]] == pytest.approx(std.tolist(), rel=1e-12)
    r = figures.plot_residuals(d, out / "residuals.png")
    assert r["dof"] == [57] * 4 and len(r["freq_z"]["initial"]) == 4
