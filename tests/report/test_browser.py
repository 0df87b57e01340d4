"""The report renders in headless Chromium: every figure loads, the page is not blank."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

CHROMIUM = next((c for c in ("chromium", "chromium-browser", "google-chrome") if shutil.which(c)), None)

pytestmark = pytest.mark.skipif(CHROMIUM is None, reason="no chromium binary (apt-get install chromium)")

_PROBE = """<script>
window.addEventListener('load', function () {
  var imgs = Array.from(document.images);
  var result = {count: imgs.length, loaded: imgs.filter(function (i) {
    return i.complete && i.naturalWidth > 0 && i.getBoundingClientRect().width > 0; }).length,
    height: document.body.scrollHeight};
  var pre = document.createElement('pre');
  pre.id = 'probe-result';
  pre.textContent = JSON.stringify(result);
  document.body.appendChild(pre);
});
</script>"""


def _chromium(*args: str) -> subprocess.CompletedProcess[str]:
    assert CHROMIUM is not None
    cmd = [
        CHROMIUM,
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-dev-shm-usage",
        "--hide-scrollbars",
        "--virtual-time-budget=10000",
        *args,
    ]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=180, check=False)


@pytest.mark.parametrize("which", ["single_report", "compare_report"])
def test_every_figure_loads_in_headless_chromium(
    which: str, request: pytest.FixtureRequest, tmp_path: Path
) -> None:
    index: Path = request.getfixturevalue(which)
    probe = tmp_path / "probe.html"  # the page itself, with a script that reports what loaded
    probe.write_text(
        index.read_text(encoding="utf-8").replace("</body>", _PROBE + "</body>"), encoding="utf-8"
    )
    done = _chromium("--dump-dom", probe.as_uri())
    found = re.search(r'<pre id="probe-result">([^<]+)</pre>', done.stdout)
    assert found is not None, done.stderr[-2000:]
    result = json.loads(found.group(1))
    assert result["count"] > 0
    assert result["loaded"] == result["count"], result


def test_the_screenshot_is_not_blank(single_report: Path, tmp_path: Path) -> None:
    from matplotlib.image import imread

    shot = tmp_path / "shot.png"
    done = _chromium(f"--screenshot={shot}", "--window-size=1200,1800", single_report.as_uri())
    assert shot.is_file(), done.stderr[-2000:]
    pixels = imread(shot)[..., :3]
    assert pixels.shape[0] >= 1000 and pixels.shape[1] >= 1000
    assert float(np.std(pixels)) > 0.05  # text, tables and figures, not one colour
    dark = np.mean(pixels.mean(axis=2) < 0.5)
    assert 0.005 < dark < 0.5
