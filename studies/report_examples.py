"""Four example reports, each opened in a real browser: ``report.html`` and its screenshot.

Writes into ``studies/results/reports/`` one folder per example, keeping only ``report.html``
and ``screenshot.png``:

* ``portal/``: ``cre-nlp run cases/portal_frame.py`` (the flexible joint; a diagnosis);
* ``footbridge/``: ``cre-nlp diagnose cases/footbridge.json cases/footbridge_test.json`` (the
  matrix model of a field test; its data are read from the shared data folder);
* ``space_frame/``: ``cre-nlp diagnose`` of ``cre_nlp.lab.space_frame()`` with a hidden corner
  mass (``cre_nlp.lab.EFFECTS``), moderate noise;
* ``identification/``: ambient records of the portal (``cre_nlp.data.simulate_ambient``),
  identified by ``cre-nlp identify``.

Each page is opened in headless Chromium (``chromium``, the Debian package): the script
FAILS on a console message (an error of the page), a figure without its SVG, an image, or a
blank page, and saves a screenshot of the top of the page.  ``check_page`` is also the
browser test's (``tests/test_report_browser.py``).

Run:  python studies/report_examples.py [--only portal ...]
"""
from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import shutil
import subprocess
import sys
import tempfile
from html.parser import HTMLParser
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "studies" / "results" / "reports"
CHROMIUM = ("chromium", "chromium-browser", "google-chrome")
FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--hide-scrollbars", "--enable-logging=stderr", "--v=0")
WINDOW = (900, 1400)  # the screenshot: the top of the page at a laptop's width
MAX_SCREENSHOT = 400_000  # bytes


def find_chromium() -> str | None:
    """The path of a Chromium executable, or None."""
    for name in CHROMIUM:
        path = shutil.which(name)
        if path:
            return path
    return None


def _chromium(browser: str, url: str, *extra: str, timeout: float = 120) -> subprocess.CompletedProcess:
    with tempfile.TemporaryDirectory() as profile:
        cmd = [browser, *FLAGS, f"--user-data-dir={profile}", f"--window-size={WINDOW[0]},{WINDOW[1]}", *extra, url]
        return subprocess.run(cmd, check=False, capture_output=True, text=True, timeout=timeout)


class _Dom(HTMLParser):
    """The figures, their SVGs, the images and the visible text of a dumped DOM."""

    def __init__(self):
        super().__init__()
        self.figures, self.svg_in_figure, self.images, self.text = 0, 0, [], []
        self.declared, self._in_figure, self._skip = None, 0, 0

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "body":
            self.declared = int(a.get("data-figures", -1))
        elif tag == "figure":
            self.figures += 1
            self._in_figure = 1
        elif tag == "svg" and self._in_figure == 1:
            self.svg_in_figure += 1
            self._in_figure = 2
        elif tag == "img":
            self.images.append(a.get("src", ""))
        self._skip += tag in ("style", "script", "svg")

    def handle_endtag(self, tag):
        if tag == "figure":
            self._in_figure = 0
        self._skip -= tag in ("style", "script", "svg") and self._skip > 0

    def handle_data(self, data):
        if not self._skip and data.strip():
            self.text.append(data.strip())


def check_page(html_path: str | os.PathLike, screenshot: str | os.PathLike, browser: str | None = None) -> dict:
    """Open ``html_path`` in headless Chromium; raise AssertionError on a console message, a
    figure without SVG (or fewer than the page declares), an image, or a blank page; save the
    screenshot.  Returns {"figures": n, "text_chars": n, "screenshot_bytes": n}."""
    browser = browser or find_chromium()
    if browser is None:
        raise RuntimeError("no Chromium found (apt-get install chromium)")
    url = Path(html_path).resolve().as_uri()
    dom = _chromium(browser, url, "--dump-dom")
    shot = _chromium(browser, url, f"--screenshot={Path(screenshot).resolve()}")
    console = [ln for ln in (dom.stderr + shot.stderr).splitlines() if ":CONSOLE" in ln]
    name = Path(html_path).name
    assert dom.returncode == 0 and shot.returncode == 0, f"{name}: chromium failed: {dom.stderr[-500:]}"
    assert not console, f"{name}: console messages: {console}"
    p = _Dom()
    p.feed(dom.stdout)
    assert p.declared is not None and p.declared > 0, f"{name}: blank page or no figure declared"
    assert p.figures == p.declared == p.svg_in_figure, (
        f"{name}: {p.figures} figures, {p.svg_in_figure} with an SVG, {p.declared} declared")
    assert not p.images, f"{name}: images the page needs from elsewhere: {p.images}"
    text = " ".join(p.text)
    assert len(text) > 200, f"{name}: blank page ({len(text)} characters of text)"
    size = Path(screenshot).stat().st_size if Path(screenshot).exists() else 0
    assert size > 0, f"{name}: no screenshot"
    _not_blank(screenshot)
    return {"figures": p.figures, "text_chars": len(text), "screenshot_bytes": size}


def _not_blank(png: str | os.PathLike) -> None:
    """Fail if the screenshot is one colour."""
    import matplotlib.image as mpimg
    import numpy as np

    img = mpimg.imread(os.fspath(png))
    assert float(np.std(img[..., :3])) > 0.01, f"{png}: blank screenshot"


def _cli(argv: list) -> None:
    from cre_nlp import cli

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        status = cli.main([str(a) for a in argv])
    if status != 0:
        raise RuntimeError(f"cre-nlp {' '.join(map(str, argv))}: exit {status}: {err.getvalue()[-800:]}")


def portal_report(work: Path) -> Path:
    """The portal frame's diagnosis (``cases/portal_frame.py``)."""
    _cli(["run", ROOT / "cases" / "portal_frame.py", "--quiet", "--report", work])
    return work / "report.html"


def footbridge_report(work: Path) -> Path:
    """The footbridge's matrix model against its field test."""
    _cli(["diagnose", ROOT / "cases" / "footbridge.json", ROOT / "cases" / "footbridge_test.json", "--quiet",
          "--report", work])
    return work / "report.html"


def space_frame_report(work: Path) -> Path:
    """The space frame with a hidden corner mass, moderate noise."""
    from cre_nlp.data import MODERATE_NOISE
    from cre_nlp.io import save_model, save_test
    from cre_nlp.lab import EFFECTS, simulated

    effect = next(e for e in EFFECTS if e.structure == "space frame" and e.name == "corner mass")
    model, test = simulated(effect, noise=MODERATE_NOISE, seed=0)
    save_model(work / "frame.json", model)
    save_test(work / "test.json", test)
    _cli(["diagnose", work / "frame.json", work / "test.json", "--quiet", "--report", work / "report"])
    return work / "report" / "report.html"


def identification_report(work: Path) -> Path:
    """Ambient records of the portal (100 s at 1 kHz, 3 % channel noise), identified."""
    import numpy as np

    from cre_nlp.data import exact_modes, simulate_ambient
    from cre_nlp.io import save_model, write_records
    from cre_nlp.lab import PORTAL_MODES, PORTAL_SENSORS, portal

    model, sensors, fs = portal(), list(PORTAL_SENSORS), 1000.0
    f_all, _ = exact_modes(model, sensors, 12)
    n_sim = int(np.sum(f_all < 0.45 * fs))
    rec = simulate_ambient(model, sensors, 100.0, fs, damping=np.linspace(0.01, 0.02, n_sim), noise=0.03, seed=0)
    write_records(work / "portal.uff", rec)
    (work / "sensors.json").write_text(json.dumps({"sensors": [{"channel": i + 1, "node": n, "dof": d}
                                                               for i, (n, d) in enumerate(sensors)]}))
    save_model(work / "portal.json", model)
    _cli(["identify", work / "portal.uff", "--sensors", work / "sensors.json", "--model", work / "portal.json",
          "--n-modes", PORTAL_MODES, "--band", 0, 360, "--out", work / "test.json", "--quiet",
          "--report", work / "report"])
    return work / "report" / "report.html"


EXAMPLES = {"portal": portal_report, "footbridge": footbridge_report, "space_frame": space_frame_report,
            "identification": identification_report}


def main(argv: list[str] | None = None) -> int:
    """Write the examples, check each in Chromium, keep ``report.html`` and ``screenshot.png``."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--only", nargs="+", choices=list(EXAMPLES), default=list(EXAMPLES))
    args = ap.parse_args(argv)
    browser = find_chromium()
    if browser is None:
        print("error: no Chromium found (apt-get install chromium)", file=sys.stderr)
        return 1
    for name in args.only:
        with tempfile.TemporaryDirectory() as tmp:
            page = EXAMPLES[name](Path(tmp))
            dest = OUT / name
            if dest.exists():
                shutil.rmtree(dest)
            dest.mkdir(parents=True)
            shutil.copyfile(page, dest / "report.html")
        info = check_page(dest / "report.html", dest / "screenshot.png", browser)
        assert info["screenshot_bytes"] < MAX_SCREENSHOT, f"{name}: screenshot of {info['screenshot_bytes']} bytes"
        kb = (dest / "report.html").stat().st_size / 1e3
        print(f"{name}: report.html {kb:.0f} kB, {info['figures']} figures, screenshot "
              f"{info['screenshot_bytes'] / 1e3:.0f} kB")
    return 0


if __name__ == "__main__":
    sys.path.insert(0, str(ROOT))
    sys.exit(main())
