"""The Markdown/PNG report (cre_nlp.report.figures) and ``--report`` of the CLI."""
import dataclasses
import json
import math
import pathlib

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
    assert set(paths["figures"]) == {"error_map_stage1", "error_map_stage2", "structure", "frequencies", "mac"}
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
    assert saved == _plain(result.to_dict())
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
