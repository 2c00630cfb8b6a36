"""The same numbers everywhere: every number of ``report.html`` (tagged with its path in
``report.json``) and the std, p and value of the Markdown's hypotheses table equal the JSON's,
through the page's one formatter; the page is self-contained (inline SVG, no script, no
outside resource)."""
import json
import re
from html.parser import HTMLParser
from pathlib import Path

import pytest

from cre_nlp import cli
from cre_nlp.report.html import fmt, lookup
from cre_nlp.report.markdown import shown_std

ROOT = Path(__file__).resolve().parents[1]


class Numbers(HTMLParser):
    """(path, format, scale, text) of every element with ``data-json``; the tags seen."""

    def __init__(self):
        super().__init__()
        self.found, self.tags, self._open = [], [], []

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        self.tags.append((tag, a))
        if "data-json" in a:
            self._open.append([a["data-json"], a["data-fmt"], float(a.get("data-scale", 1)), ""])
        elif self._open:
            self._open.append(None)

    def handle_endtag(self, tag):
        if self._open:
            top = self._open.pop()
            if top is not None:
                self.found.append(tuple(top))

    def handle_data(self, data):
        if self._open and self._open[-1] is not None:
            self._open[-1][3] += data


@pytest.fixture(scope="module")
def portal_report(tmp_path_factory):
    pytest.importorskip("matplotlib")
    out = tmp_path_factory.mktemp("portal") / "report"
    assert cli.main(["run", str(ROOT / "cases" / "portal_frame.py"), "--quiet", "--report", str(out)]) == 0
    return out


def _parse(path):
    p = Numbers()
    p.feed(path.read_text(encoding="utf-8"))
    return p


def test_every_number_of_the_page_is_the_json_number(portal_report):
    d = json.loads((portal_report / "report.json").read_text())
    p = _parse(portal_report / "report.html")
    assert len(p.found) > 100
    for path, spec, scale, text in p.found:
        assert text == fmt(lookup(d, path), spec, scale), path
    paths = {f[0] for f in p.found}
    # the accepted joint: its value, the std its sentence gives (the Laplace std) and its p
    h = d["hypotheses"][0]
    assert h["accepted"] and h["kind"] == "hinge_spring" and shown_std(h) == "std_fisher"
    for key in ("value", "std_fisher", "p_value", "error_removed"):
        assert f"hypotheses.0.{key}" in paths
    std = next(t for path, _, _, t in p.found if path == "hypotheses.0.std_fisher")
    assert std == "1.4e+04" and f"std {std} N m/rad" in h["text"]
    for key in ("mode_consistency.0.shape_chi2", "mode_consistency.0.dof", "gain.held_out.per_mode.0.mac.1",
                "frequencies.measured.0", "stages.1.global_error", "level", "model_p_value", "noise_floor"):
        assert key in paths, key


def test_the_page_is_self_contained(portal_report):
    text = (portal_report / "report.html").read_text(encoding="utf-8")
    p = _parse(portal_report / "report.html")
    tags = [t for t, _ in p.tags]
    assert "script" not in tags and "img" not in tags and "link" not in tags
    figures = [a["data-figure"] for t, a in p.tags if t == "figure"]
    assert figures[:1] == ["structure"] and "mac" in figures and "error_map_stage1" in figures
    assert text.count("<svg") >= len(figures)
    assert int(re.search(r'data-figures="(\d+)"', text).group(1)) == len(figures)
    assert "@media print" in text and "@media (max-width" in text and 'name="viewport"' in text
    assert not re.search(r'(src|href)="https?:', text)
    sections = re.findall(r"<h2>([^<]+)</h2>", text)
    assert sections[0] == "Verdict" and sections[-1] == "Settings and versions"
    assert sections.index("Frequencies") < sections.index("MAC") < sections.index("Held-out modes")


def test_the_markdown_hypotheses_table_is_the_json(portal_report):
    """The accepted joint's std in the table is the one its sentence gives (1.4e4 N m/rad), not n/a."""
    d = json.loads((portal_report / "report.json").read_text())
    md = (portal_report / "report.md").read_text(encoding="utf-8")
    head = "| hypothesis | value | std | CRE removed | p | accepted |"
    rows = md.split(head, 1)[1].strip().splitlines()[1:1 + len(d["hypotheses"])]
    for h, row in zip(d["hypotheses"], rows):
        cells = [c.strip() for c in row.strip("|").split("|")]
        unit = f" {h['unit']}" if h["unit"] != "x" else ""
        assert cells[1] == fmt(h["value"]) + unit
        std = h[shown_std(h)]
        assert cells[2] == (fmt(std, ".2g") + unit if std is not None else "n/a")
        assert cells[4] == fmt(h["p_value"], ".2g")
    first = [c.strip() for c in rows[0].strip("|").split("|")]
    assert first[2] == "1.4e+04 N m/rad" and "(std 1.4e+04 N m/rad)" in first[0]


def test_identification_page_numbers(tmp_path):
    """The identification's page: its numbers are its JSON's, its two figures inline."""
    pytest.importorskip("matplotlib")
    pytest.importorskip("pyoma2")
    pytest.importorskip("pyuff")
    from cre_nlp.data import simulate_ambient
    from cre_nlp.io import write_records
    from cre_nlp.lab import PORTAL_SENSORS, portal

    sensors = list(PORTAL_SENSORS)
    rec = simulate_ambient(portal(), sensors, 60.0, 1000.0, damping=0.01, noise=0.03, seed=0, n_modes=6)
    write_records(tmp_path / "rec.uff", rec)
    rep = tmp_path / "rep"
    assert cli.main(["identify", str(tmp_path / "rec.uff"), "--n-modes", "4", "--band", "0", "250", "--out",
                     str(tmp_path / "test.json"), "--quiet", "--report", str(rep)]) == 0
    d = json.loads((rep / "identification.json").read_text())
    p = _parse(rep / "report.html")
    assert len(p.found) == 5 * len(d["frequency"])
    for path, spec, scale, text in p.found:
        assert text == fmt(lookup(d, path), spec, scale), path
    assert [a["data-figure"] for t, a in p.tags if t == "figure"] == ["stabilization", "auto_mac"]


@pytest.mark.parametrize("argv", [["run", "cases/cantilever.py"], ["update", "M.json", "T.json"],
                                  ["diagnose", "M.json", "T.json"], ["identify", "R.uff", "--out", "T.json"]],
                         ids=["run", "update", "diagnose", "identify"])
def test_report_without_matplotlib_is_one_line_before_any_work(argv, tmp_path, monkeypatch, capsys):
    """``--report`` of every subcommand without the ``[report]`` extra: one line naming the pip
    install, before the run (the input files here do not even exist)."""
    import builtins

    real_import = builtins.__import__

    def fake(name, *args, **kw):
        if name == "matplotlib" or name.startswith("matplotlib."):
            raise ImportError(name)
        return real_import(name, *args, **kw)

    monkeypatch.chdir(ROOT if argv[0] == "run" else tmp_path)
    monkeypatch.setattr(builtins, "__import__", fake)
    code = cli.main([*argv, "--quiet", "--report", str(tmp_path / "rep")])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1, err
    assert "--report needs matplotlib" in err and "pip install 'cre_nlp[report]'" in err
    assert not (tmp_path / "rep").exists()
