"""HTML report: self-contained tables and figures, checked in a real headless browser (DOM and screenshot)."""
import base64
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from benchmark.report import markdown_to_html, write_reports

from test_plots import stored_figure_suite

REPO = Path(__file__).resolve().parents[1]
EXPECTED_FIGURES = ["residual", "spectrum", "sensitivity", "frequencies", "qfilter", "harmonics", "feedforward",
                    "sigma3-harm"]


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    out = stored_figure_suite(tmp_path_factory)
    (out / "compare.md").write_text("# Comparison\n\n| algorithm | GA (dB) |\n|---|---|\n| anbdo-multiq | 33.6 |\n")
    written = write_reports(out)
    assert [p.relative_to(out) for p in written] == [Path("figs/report.html"), Path("index.html")]
    return out


def test_markdown_tables_become_html():
    text = markdown_to_html("# T\n\nsome `x`\n\n| a | b |\n|---|---|\n| 1 | 2 |\n- item\n")
    assert text == ("<h2>T</h2>\n<p>some <code>x</code></p>\n<table><thead><tr><th>a</th><th>b</th></tr></thead>"
                    "<tbody><tr><td>1</td><td>2</td></tr></tbody></table>\n<ul><li>item</li></ul>")


def test_report_is_self_contained_with_every_figure(results):
    page = (results / "figs" / "report.html").read_text()
    assert re.findall(r'<figure id="fig-([\w-]+)"', page) == EXPECTED_FIGURES
    images = re.findall(r'src="data:image/png;base64,([^"]+)"', page)
    assert len(images) == len(EXPECTED_FIGURES)
    assert all(base64.b64decode(i)[:8] == b"\x89PNG\r\n\x1a\n" for i in images)
    assert not re.search(r'(src|href)="(https?:)?//', page)          # nothing fetched from outside
    assert page.count("<table>") >= 4 and "Simple step tests" in page and "| baseline |" not in page
    assert "<td>anbdo-multiq</td>" in page and "Not drawn" not in page
    index = (results / "index.html").read_text()
    assert '<a href="figs/report.html">figs</a>' in index and "<td>anbdo-multiq</td><td>33.6</td>" in index


def test_cli_report_names_a_missing_suite(results):
    r = subprocess.run([sys.executable, "-m", "benchmark", "report", "nope", "--results", str(results)], cwd=REPO,
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and r.stderr.strip().splitlines() == [
        f"error: {results / 'nope' / 'summary.csv'}: no results of suite 'nope' (run it first; suites with results: "
        "figs)"]


def _browser() -> str:
    for name in ("chromium", "chromium-browser", "google-chrome"):
        path = shutil.which(name)
        if path:
            return path
    reason = "no headless browser: install Debian's chromium (apt-get install chromium; .ci/run does it)"
    if os.environ.get("CI"):
        pytest.fail(reason)
    pytest.skip(reason)


def test_report_renders_in_a_headless_browser(results, tmp_path):
    browser = _browser()
    page = results / "figs" / "report.html"
    flags = [browser, "--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars", "--no-first-run",
             f"--user-data-dir={tmp_path / 'profile'}"]
    dom = subprocess.run(flags + ["--virtual-time-budget=5000", "--dump-dom", page.as_uri()], capture_output=True,
                         text=True, timeout=120)
    assert dom.returncode == 0, dom.stderr[-2000:]
    # counted by the page's script after load: images decoded with a size on screen, tables laid out
    assert f'data-figures-visible="{len(EXPECTED_FIGURES)}"' in dom.stdout
    tables = int(re.search(r'data-tables-visible="(\d+)"', dom.stdout).group(1))
    assert tables >= 4
    shot = tmp_path / "shot.png"
    r = subprocess.run(flags + [f"--screenshot={shot}", "--window-size=1280,9000", page.as_uri()],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and shot.is_file(), r.stderr[-2000:]
    import matplotlib.image

    img = (matplotlib.image.imread(shot)[..., :3] * 255).round().astype(int)
    assert img.shape[:2] == (9000, 1280)
    header = np.all(img == (241, 243, 246), axis=-1)                  # table header cells (#f1f3f6)
    blue = np.all(np.abs(img - (31, 119, 180)) <= 12, axis=-1)       # matplotlib's C0: the closed-loop curves
    assert header.sum() > 5000, header.sum()
    rows_blue = np.flatnonzero(blue.any(axis=1))
    assert blue.sum() > 5000 and rows_blue.size > 1000, (blue.sum(), rows_blue.size)
    # the figures are below the tables: blue curves start below the first table header
    assert rows_blue.min() > np.flatnonzero(header.any(axis=1)).min()
