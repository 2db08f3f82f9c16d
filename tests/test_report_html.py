"""report.html: written beside report.md by every run and by ``mcqcl report DIR --html``,
self-contained (no network), and rendered by a real browser -- headless Chromium loads
the page, a probe script collects errors, decoded images, row counts and the results of
clicking a column header and typing a filter, and a screenshot is kept under
``results/test-artifacts/`` (or ``$MCQCL_TEST_ARTIFACTS``)."""
import html as htmllib
import json
import os
import re
import shutil
import subprocess
from pathlib import Path

import pandas as pd
import pytest

import mcqcl
from mcqcl import cli
from mcqcl.report.html import build_html_report

STUDY = {
    "name": "tiny_html", "description": "two samplers, two dimensions <on a Gaussian>",
    "seed": 11, "trials": 8, "n": {"powers_of_two": [4, 9]}, "dims": [2, 3],
    "samplers": ["random", {"name": "sobol", "randomize": "owen"}],
    "integrands": [{"name": "genz_gaussian", "a": 2.0}],
    "expect": [{"sampler": "sobol", "slope_below": -0.8},         # holds
               {"sampler": "random", "d": 3, "slope_below": -1.0}],  # fails: MC is -1/2
}
ARTIFACTS = Path(os.environ.get("MCQCL_TEST_ARTIFACTS",
                                Path(__file__).resolve().parents[1] / "results"
                                / "test-artifacts"))

# Runs first in <head>: records every error and console.error, then, once the page has
# loaded, writes what it found into <pre id="probe"> for --dump-dom to carry out.
PROBE = """<script>
window.__probeErrors = [];
window.addEventListener('error', function (e) {
  __probeErrors.push(String(e.message || (e.target && e.target.outerHTML) || e));
}, true);
window.addEventListener('unhandledrejection', function (e) { __probeErrors.push(String(e.reason)); });
(function () {
  var orig = console.error;
  console.error = function () {
    __probeErrors.push(Array.prototype.join.call(arguments, ' '));
    return orig.apply(console, arguments);
  };
})();
window.addEventListener('load', function () {
  var st = {};
  try {
    var imgs = Array.prototype.slice.call(document.images);
    st.images = imgs.length;
    st.decoded = imgs.filter(function (i) { return i.complete && i.naturalWidth > 0; }).length;
    st.external = Array.prototype.slice.call(document.querySelectorAll('[src],[href]'))
      .map(function (el) { return el.getAttribute('src') || el.getAttribute('href'); })
      .filter(function (u) { return !/^(#|data:)/.test(u); });
    st.verdict = (document.getElementById('verdict-line') || {}).textContent || null;
    st.rows = {};
    document.querySelectorAll('table.data').forEach(function (t) {
      st.rows[t.id] = t.tBodies[0].rows.length;
    });
    st.broken_anchors = Array.prototype.slice.call(document.querySelectorAll('a[href^="#"]'))
      .map(function (a) { return a.getAttribute('href').slice(1); })
      .filter(function (id) { return !document.getElementById(id); });
    st.failing_links = Array.prototype.slice.call(
      document.querySelectorAll('ul.failing a')).map(function (a) { return a.getAttribute('href'); });
    // sort the slopes table by its "slope" column, twice (ascending, then descending)
    var table = document.getElementById('slopes-table');
    var heads = Array.prototype.slice.call(table.tHead.rows[0].cells);
    var col = heads.map(function (h) { return h.textContent; }).indexOf('slope');
    var read = function () {
      return Array.prototype.slice.call(table.tBodies[0].rows)
        .map(function (r) { return parseFloat(r.cells[col].textContent); });
    };
    heads[col].click(); st.sorted_up = read();
    heads[col].click(); st.sorted_down = read();
    // filter it
    var box = document.querySelector('input[data-filter="slopes-table"]');
    box.value = 'sobol'; box.dispatchEvent(new Event('input'));
    st.visible_after_filter = Array.prototype.slice.call(table.tBodies[0].rows)
      .filter(function (r) { return !r.hidden; }).length;
    st.count_text = document.getElementById('slopes-table-count').textContent;
    box.value = ''; box.dispatchEvent(new Event('input'));
    var only = document.querySelector('input[data-only="expectations"]');
    only.checked = true; only.dispatchEvent(new Event('change'));
    st.failing_expectations_shown = Array.prototype.slice.call(
      document.getElementById('expectations').tBodies[0].rows)
      .filter(function (r) { return !r.hidden; }).length;
  } catch (err) { __probeErrors.push('probe: ' + err); }
  st.errors = __probeErrors;
  var pre = document.createElement('pre');
  pre.id = 'probe';
  pre.textContent = JSON.stringify(st);
  document.body.appendChild(pre);
});
</script>"""


def _chromium():
    for name in ("chromium", "chromium-browser", "google-chrome", "chrome"):
        path = shutil.which(name)
        if path:
            return path
    return None


def _browse(browser, page: Path, tmp: Path, *flags) -> subprocess.CompletedProcess:
    return subprocess.run(
        [browser, "--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars",
         "--no-first-run", f"--user-data-dir={tmp / 'chromium-profile'}",
         "--virtual-time-budget=10000", *flags, page.as_uri()],
        capture_output=True, text=True, timeout=180)


@pytest.fixture(scope="module")
def finished(dev, tmp_path_factory):
    out = tmp_path_factory.mktemp("html") / "tiny_html"
    mcqcl.run_study(STUDY, out, quiet=True)
    return out


def test_runner_writes_a_self_contained_page(finished):
    text = (finished / "report.html").read_text(encoding="utf-8")
    assert text.startswith("<!DOCTYPE html>")
    # no network: every src/href is an anchor or inline data
    refs = re.findall(r'(?:src|href)="([^"]*)"', text)
    assert refs and all(r.startswith(("#", "data:")) for r in refs), \
        [r for r in refs if not r.startswith(("#", "data:"))]
    assert "<link" not in text and "@import" not in text
    # every plot of the run is embedded, once
    pngs = sorted((finished / "plots").glob("*.png"))
    assert len(pngs) == 4   # convergence and work precision, d = 2 and 3
    assert text.count('src="data:image/png;base64,') == len(pngs)
    # the description is escaped, the verdict comes first
    assert "two samplers, two dimensions &lt;on a Gaussian&gt;" in text
    assert text.index('id="verdict"') < text.index('id="slopes"') < text.index('id="plots"')
    assert "1 of 2 expectations hold; failing: #2" in text


def test_report_html_verb_rewrites_it_identically(finished, capsys):
    before = (finished / "report.html").read_text(encoding="utf-8")
    (finished / "report.html").unlink()
    assert cli.main(["report", str(finished), "--html"]) == 0
    assert capsys.readouterr().out.split() == [str(finished / "report.md"),
                                               str(finished / "report.html")]
    assert (finished / "report.html").read_text(encoding="utf-8") == before
    assert build_html_report(finished) == before


def test_chromium_renders_the_page(finished, tmp_path):
    browser = _chromium()
    if browser is None:
        pytest.skip("no Chromium: the browser test of report.html needs `chromium` on "
                    "PATH (Debian: apt-get install -y chromium)")
    page = tmp_path / "probed.html"
    text = (finished / "report.html").read_text(encoding="utf-8")
    page.write_text(text.replace("<head>", "<head>" + PROBE, 1), encoding="utf-8")
    run = _browse(browser, page, tmp_path, "--dump-dom")
    found = re.search(r'<pre id="probe">(.*?)</pre>', run.stdout, re.S)
    assert found, f"no probe output; chromium said: {run.stderr[-2000:]}"
    st = json.loads(htmllib.unescape(found.group(1)))

    assert st["errors"] == []
    assert st["external"] == []
    assert st["images"] == 4 and st["decoded"] == 4
    assert st["verdict"].startswith("FAIL") and "1 of 2 expectations hold" in st["verdict"]
    slopes = pd.read_csv(finished / "slopes.csv")
    acc = pd.read_csv(finished / "accuracy_time.csv")
    assert st["rows"]["expectations"] == 2
    assert st["rows"]["slopes-table"] == len(slopes) == 4
    assert st["rows"]["accuracy-table"] == len(acc)
    assert st["broken_anchors"] == []
    assert st["failing_links"] == ["#plots-genz_gaussian-d3"]
    # clicking the header sorts by the numbers, then reverses
    assert st["sorted_up"] == sorted(round(s, 2) for s in slopes.slope)
    assert st["sorted_down"] == sorted(st["sorted_up"], reverse=True)
    assert st["visible_after_filter"] == (slopes.sampler == "sobol").sum() == 2
    assert st["count_text"] == "2 of 4 rows"
    assert st["failing_expectations_shown"] == 1

    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    shot = ARTIFACTS / "report_html.png"
    shutil.copy(finished / "report.html", ARTIFACTS / "report.html")
    run = _browse(browser, ARTIFACTS / "report.html", tmp_path, "--window-size=1280,2000",
                  f"--screenshot={shot}")
    assert shot.is_file(), run.stderr[-2000:]
    from PIL import Image

    with Image.open(shot) as im:
        assert im.size == (1280, 2000)
        lo, hi = im.convert("L").getextrema()
        assert hi - lo > 100    # not a blank page
