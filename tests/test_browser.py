"""report.html in a real headless browser (Debian's chromium through playwright).

The page must load from file:// with no console error and no request leaving the file, every
<img> must decode (naturalWidth > 0) and not be blank (pixel variance > 0, read back through a
canvas), and the tone table must be there (and, for a pressure-driven fit, the pressure
section with its figure). A full-page screenshot is kept in the test's
temporary folder. Without a browser the test is skipped, or fails when
CARDIOTONE_REQUIRE_BROWSER=1 (CI sets it).
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest

from _reportfit import TRUTH, small_fit, small_pressure_fit

CHROMIUM = os.environ.get("CARDIOTONE_CHROMIUM", "/usr/bin/chromium")
ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    "--disable-quic",
]

# For every <img>: natural size and the variance of its RGB values drawn onto a canvas.
_IMAGE_STATS = """
() => Array.from(document.images).map(img => {
  const c = document.createElement('canvas');
  c.width = img.naturalWidth; c.height = img.naturalHeight;
  let variance = 0;
  if (c.width > 0 && c.height > 0) {
    const ctx = c.getContext('2d');
    ctx.drawImage(img, 0, 0);
    const d = ctx.getImageData(0, 0, c.width, c.height).data;
    let n = 0, s = 0, s2 = 0;
    for (let i = 0; i < d.length; i += 4) {
      for (let k = 0; k < 3; k++) { const v = d[i + k]; s += v; s2 += v * v; n++; }
    }
    variance = s2 / n - (s / n) * (s / n);
  }
  return {alt: img.alt, complete: img.complete, width: img.naturalWidth, variance: variance};
})
"""


def _browser_or_skip():
    required = os.environ.get("CARDIOTONE_REQUIRE_BROWSER") == "1"
    missing = None
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        missing = "python package playwright is not installed (pip install playwright)"
    if missing is None and not (Path(CHROMIUM).is_file() or shutil.which(CHROMIUM)):
        missing = f"no chromium at {CHROMIUM} (apt-get install chromium)"
    if missing:
        if required:
            pytest.fail(f"CARDIOTONE_REQUIRE_BROWSER=1 but {missing}")
        pytest.skip(missing)
    return sync_playwright


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    from cardiotone.report import write_report

    out = tmp_path_factory.mktemp("browser")
    return write_report(small_fit(), out, truth=TRUTH, command="test", ppc_draws=40, rng=1)


@pytest.fixture(scope="module")
def pressure_report(tmp_path_factory):
    from cardiotone.report import write_report

    _browser_or_skip()  # before the fit
    out = tmp_path_factory.mktemp("browser-pressure")
    return write_report(small_pressure_fit(out / "fit.nc"), out, ppc_draws=40, rng=1)


def _inspect(html: Path, shot: Path) -> dict:
    """Load ``html`` in chromium; return its console problems, requests, image stats, the
    tone table's header and row count, and save a full-page screenshot to ``shot``."""
    sync_playwright = _browser_or_skip()
    problems, requests = [], []
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        try:
            page = browser.new_page(viewport={"width": 1200, "height": 900})
            page.on(
                "console",
                lambda m: (
                    problems.append(f"console {m.type}: {m.text}")
                    if m.type in ("error", "warning")
                    else None
                ),
            )
            page.on("pageerror", lambda e: problems.append(f"page error: {e}"))
            page.on("requestfailed", lambda r: problems.append(f"request failed: {r.url}"))
            page.on("request", lambda r: requests.append(r.url))
            page.goto(html.as_uri(), wait_until="load")
            result = {
                "images": page.evaluate(_IMAGE_STATS),
                "tone_rows": page.locator("table#tones tbody tr").count(),
                "tone_head": page.locator("table#tones thead th").all_inner_texts(),
                "pressure_rows": page.locator("table#pressure-sigmoids tbody tr").count(),
            }
            page.screenshot(path=str(shot), full_page=True)
        finally:
            browser.close()
    result["problems"] = problems
    result["external"] = [u for u in requests if not u.startswith(("file:", "data:"))]
    return result


def test_report_renders_in_headless_chromium(report, tmp_path):
    shot = tmp_path / "report.png"
    got = _inspect(report.html, shot)
    assert not got["problems"], got["problems"]
    assert not got["external"], f"the report fetched {got['external']}"
    assert len(got["images"]) == len(report.figures) == 8
    for s in got["images"]:
        assert s["complete"] and s["width"] > 0, f"image {s['alt']} did not decode"
        assert s["variance"] > 1.0, f"image {s['alt']} is blank"
    assert got["tone_rows"] == len(report.content["posterior"]["rows"])
    assert got["tone_head"][:3] == ["quantity", "unit", "median"]
    import matplotlib.image as mpimg

    img = mpimg.imread(shot)
    assert img.shape[0] > 3000 and img.shape[1] == 1200 and img.std() > 0.05


def test_pressure_report_renders_in_headless_chromium(pressure_report, tmp_path):
    got = _inspect(pressure_report.html, tmp_path / "pressure.png")
    assert not got["problems"], got["problems"]
    assert not got["external"], f"the report fetched {got['external']}"
    assert len(got["images"]) == len(pressure_report.figures)
    assert "pressure" in [s["alt"] for s in got["images"]]
    for s in got["images"]:
        assert s["complete"] and s["width"] > 0, f"image {s['alt']} did not decode"
        assert s["variance"] > 1.0, f"image {s['alt']} is blank"
    assert got["pressure_rows"] == len(pressure_report.content["pressure"]["rows"]) == 12


def test_the_checks_catch_a_broken_page(tmp_path):
    """The same inspection on a page with a blank image, an undecodable one, a script error
    and no tone table must report each fault."""
    import base64

    from matplotlib.figure import Figure

    from cardiotone.plotting import png_bytes

    blank = base64.b64encode(png_bytes(Figure(figsize=(1, 1)))).decode()
    page = tmp_path / "broken.html"
    page.write_text(
        f'<!DOCTYPE html><html><head><link rel="icon" href="data:,"></head><body>'
        f'<img alt="blank" src="data:image/png;base64,{blank}">'
        '<img alt="corrupt" src="data:image/png;base64,iVBORw0KGgoAAAA=">'
        "<script>console.error('boom')</script></body></html>"
    )
    got = _inspect(page, tmp_path / "broken.png")
    assert any("boom" in p for p in got["problems"])
    stats = {s["alt"]: s for s in got["images"]}
    assert stats["blank"]["width"] > 0 and stats["blank"]["variance"] == 0
    assert stats["corrupt"]["width"] == 0
    assert got["tone_rows"] == 0
