"""``report.html`` opened in a real browser (headless Chromium): no console message, every
figure drawn as an inline SVG, no outside image, not a blank page (``studies/report_examples.py``
``check_page``, the check the example reports pass)."""
import importlib.util
from pathlib import Path

import pytest

from cre_nlp import cli

ROOT = Path(__file__).resolve().parents[1]


def _examples():
    spec = importlib.util.spec_from_file_location("report_examples", ROOT / "studies" / "report_examples.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_portal_report_in_chromium(tmp_path):
    pytest.importorskip("matplotlib")
    ex = _examples()
    browser = ex.find_chromium()
    if browser is None:
        pytest.skip("no Chromium on this machine (apt-get install chromium): the page is not opened in a browser")
    out = tmp_path / "report"
    assert cli.main(["run", str(ROOT / "cases" / "portal_frame.py"), "--quiet", "--report", str(out)]) == 0
    info = ex.check_page(out / "report.html", tmp_path / "screenshot.png", browser)
    assert info["figures"] >= 5 and info["text_chars"] > 1000
    assert 0 < info["screenshot_bytes"] < ex.MAX_SCREENSHOT


def test_the_check_fails_on_a_broken_page(tmp_path):
    """A console error, a missing figure or an outside image is caught."""
    ex = _examples()
    browser = ex.find_chromium()
    if browser is None:
        pytest.skip("no Chromium on this machine (apt-get install chromium): the page is not opened in a browser")
    pytest.importorskip("matplotlib")
    text = "<p>" + "words " * 100 + "</p>"
    pages = {"console": f'<body data-figures="1"><figure><svg width="10" height="10"></svg></figure>{text}'
                        '<script>console.error("broken")</script></body>',
             "svg": f'<body data-figures="2"><figure><svg width="10" height="10"></svg></figure>{text}</body>',
             "image": f'<body data-figures="1"><figure><svg></svg></figure><img src="gone.png">{text}</body>',
             "blank": '<body data-figures="1"><figure><svg></svg></figure></body>'}
    for name, body in pages.items():
        page = tmp_path / f"{name}.html"
        page.write_text(f"<!DOCTYPE html><html><head><meta charset='utf-8'></head>{body}</html>")
        with pytest.raises(AssertionError):
            ex.check_page(page, tmp_path / f"{name}.png", browser)


def test_plan_report_in_chromium(tmp_path):
    """``cre-nlp plan --report``: the page opens with its two figures, no console message."""
    pytest.importorskip("matplotlib")
    ex = _examples()
    browser = ex.find_chromium()
    if browser is None:
        pytest.skip("no Chromium on this machine (apt-get install chromium): the page is not opened in a browser")
    out = tmp_path / "plan"
    assert cli.main(["plan", str(ROOT / "cases" / "portal_frame.json"), "--modes", "6", "--noise", "0.005", "0.03",
                     "--sensors", str(ROOT / "cases" / "portal_sensors.json"), "--candidate-dofs", "ux", "uy",
                     "--quiet", "--report", str(out)]) == 0
    info = ex.check_page(out / "report.html", tmp_path / "screenshot.png", browser)
    assert info["figures"] == 2 and info["text_chars"] > 1000
