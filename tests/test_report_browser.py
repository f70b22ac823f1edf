"""The HTML report in a real headless browser (Chromium): nothing wider than the page,
every image loaded.  The report is rebuilt from the committed store (the HTML page is not
committed: it embeds every figure).  Skipped where no Chromium is installed (Debian:
``apt-get install chromium``); slow (about 30 s: the report's figures), so ``nox -s
verify`` runs it."""

import json
import re
import shutil
import subprocess
from pathlib import Path

import pytest

BROWSER = next((b for b in ("chromium", "chromium-browser", "google-chrome")
                if shutil.which(b)), None)
STORE = Path(__file__).resolve().parents[1] / "reports" / "bench"

#: appended to a copy of the report: what the page looks like once laid out
CHECK = """<script>
window.addEventListener('load', () => {
  const width = document.documentElement.clientWidth;
  const wide = [];
  for (const e of document.querySelectorAll('body *')) {
    if (e.closest('div.table') && !e.matches('div.table')) continue;  // scrolls in its box
    const r = e.getBoundingClientRect();
    if (r.right > width + 1) wide.push(e.tagName + ' ' + Math.round(r.right));
  }
  const imgs = [...document.images];
  const broken = imgs.filter(i => !(i.complete && i.naturalWidth > 0)).map(i => i.alt);
  document.body.setAttribute('data-check', JSON.stringify({
    width, page: document.documentElement.scrollWidth, wide: wide.slice(0, 10),
    images: imgs.length, broken}));
});
</script>"""


def render(html_path: Path, tmp_path: Path, width: int) -> dict:
    page = tmp_path / "page.html"
    page.write_text(html_path.read_text().replace("</body>", CHECK + "</body>"))
    done = subprocess.run(
        [BROWSER, "--headless", "--no-sandbox", "--disable-gpu", f"--window-size={width},900",
         "--virtual-time-budget=5000", "--dump-dom", page.as_uri()],
        capture_output=True, text=True, timeout=120, check=True)
    found = re.search(r'data-check="([^"]*)"', done.stdout)
    assert found, done.stdout[-2000:]
    return json.loads(found.group(1).replace("&quot;", '"'))


@pytest.fixture(scope="module")
def report(tmp_path_factory) -> Path:
    from vibench._report import write_report

    out = tmp_path_factory.mktemp("report") / "bench"
    shutil.copytree(STORE, out, ignore=shutil.ignore_patterns("figures", "report.*"))
    return write_report(out)["report.html"]


@pytest.mark.slow
@pytest.mark.skipif(BROWSER is None, reason="no Chromium to render the report")
@pytest.mark.skipif(not (STORE / "results.jsonl").is_file(), reason="no committed store")
@pytest.mark.parametrize("width", [1280, 800])
def test_the_report_fits_the_page_and_every_image_loads(report, tmp_path, width):
    seen = render(report, tmp_path, width)
    assert seen["page"] <= seen["width"], seen
    assert seen["wide"] == [], seen
    assert seen["images"] > 0 and seen["broken"] == [], seen
