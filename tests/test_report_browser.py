"""The report as people see it: rendered by headless Chromium at 1280 px,
its first screen is not blank, every image decodes, nothing overflows the
page sideways, and the verdict's numbers are the tables'.

Chromium comes from the system's packages (``.ci/run`` installs it and sets
``GANTRY_RS_REQUIRE_BROWSER=1``, which turns a missing browser into a
failure); elsewhere the test is skipped when no browser is found."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess

import numpy as np
import polars as pl
import pytest
from gantry_rs.__main__ import main

pytest.importorskip("matplotlib")


def _browser():
    for name in ("chromium", "chromium-browser", "google-chrome"):
        path = shutil.which(name)
        if path:
            return path
    if os.environ.get("GANTRY_RS_REQUIRE_BROWSER") == "1":
        pytest.fail("GANTRY_RS_REQUIRE_BROWSER=1 but no chromium on PATH")
    pytest.skip("no chromium on PATH (CI installs it)")


_PROBE = """<script>
window.addEventListener('load', function () {
  var imgs = Array.prototype.slice.call(document.images);
  var wide = [];
  document.querySelectorAll('body *').forEach(function (el) {
    var r = el.getBoundingClientRect();
    if (r.right > window.innerWidth + 0.5 && !el.closest('.table')) wide.push(el.tagName);
  });
  var out = {
    width: window.innerWidth,
    scrollWidth: document.documentElement.scrollWidth,
    images: imgs.length,
    decoded: imgs.filter(function (i) { return i.complete && i.naturalWidth > 0; }).length,
    wide: wide.slice(0, 10),
    verdict: document.getElementById('verdict').innerText
  };
  var pre = document.createElement('pre');
  pre.id = 'probe';
  pre.textContent = JSON.stringify(out);
  document.body.appendChild(pre);
});
</script>"""


def _chromium(browser, *args):
    cmd = [browser, "--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars"]
    cmd += ["--window-size=1280,1600", *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=120)


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    out = tmp_path_factory.mktemp("browser") / "rep"
    argv = ["reproduce", "--quick", "--out", str(out), "--scheduler", "inline"]
    assert main(argv) == 0
    return out


def test_report_renders_at_1280_px(report, tmp_path):
    browser = _browser()
    html = (report / "report.html").read_text(encoding="utf-8")
    probe = tmp_path / "probe.html"
    probe.write_text(html.replace("</body>", _PROBE + "</body>"), encoding="utf-8")
    r = _chromium(browser, "--virtual-time-budget=10000", "--dump-dom", probe.as_uri())
    m = re.search(r'<pre id="probe">(.*?)</pre>', r.stdout, re.S)
    assert m, r.stderr[-2000:]
    seen = json.loads(m.group(1).replace("&quot;", '"').replace("&amp;", "&"))
    assert seen["width"] == 1280
    assert seen["images"] == 4 + 4 and seen["decoded"] == seen["images"], seen
    assert seen["scrollWidth"] <= seen["width"], seen
    assert seen["wide"] == [], seen

    # The verdict the browser shows carries the summary table's numbers.
    summary = pl.read_csv(report / "tables/summary.csv")
    verdict = seen["verdict"]
    assert f"{summary['algorithm'][0]} won" in verdict
    lo, hi = summary["itae_ratio"].min(), summary["itae_ratio"].max()
    assert f"reach {lo:.2f} to {hi:.2f} times its ITAE" in verdict
    lo, hi = summary["published_itae_ratio"].min(), summary["published_itae_ratio"].max()
    assert f"give {lo:.2f} to {hi:.2f} times its ITAE" in verdict

    # The first screen, as a picture: not blank.
    from PIL import Image

    shot = tmp_path / "first.png"
    r = _chromium(browser, f"--screenshot={shot}", (report / "report.html").as_uri())
    assert shot.is_file(), r.stderr[-2000:]
    img = np.asarray(Image.open(shot).convert("L"), dtype=float)
    assert img.shape == (1600, 1280)
    ink = (img < 200).mean()
    assert 0.02 < ink < 0.6, ink  # text and a chart, neither empty nor a black page
    assert img.std() > 20
