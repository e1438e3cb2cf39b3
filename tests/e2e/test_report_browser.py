"""The run report (OUT/report/index.html) in a real browser, after a reprocess of the
committed test archive with one orbit made bad on purpose.

FGMCAL_BIN is the binary to run (make test-e2e sets it to the one `cargo test`
built). Without it the module is skipped; with it, a missing Chromium or
chromedriver is a failure, so CI cannot pass without having looked at the page.
"""
import json
import os
import re
import shutil
import subprocess
from pathlib import Path
from urllib.parse import unquote, urlsplit

import pytest

BIN = os.environ.get("FGMCAL_BIN")
if not BIN:
    pytest.skip("FGMCAL_BIN is not set: the report browser test needs an fgmcal binary "
                "(make test-e2e sets FGMCAL_BIN)", allow_module_level=True)

import browser  # noqa: E402
import spoil  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
ARCHIVE = ROOT / "testdata" / "sim1x" / "l1"

# The spoiled span: 12 h of one day in the middle of the archive (2016-07-01..09),
# inside one orbit of the ~23.8 h orbits (orbit 482 on the committed archive).
SPOIL_DAY = "2016-07-05"
SPOIL_START = "2016-07-05T02:00:00Z"
SPOIL_HOURS = 12.0
SPOIL_SIGMA_NT = 3.0

OFFSETS_NAME = re.compile(r"^(?P<sc>[a-z0-9]+)_(?P<inst>[a-z0-9]+)_offsets_orbit(?P<orbit>\d+)_v\d+\.\d+\.\d+\.nc$")


@pytest.fixture(scope="module", autouse=True)
def needs_browser():
    """Fail (not skip) when the binary is named but the browser side is missing."""
    missing = browser.available()
    if missing:
        pytest.fail(f"FGMCAL_BIN is set but Chromium is not usable: {missing} "
                    "(make deps-browser installs chromium and chromium-driver)")
    try:
        import selenium  # noqa: F401
    except ImportError:
        pytest.fail("FGMCAL_BIN is set but selenium is not installed (tests/python/requirements.txt)")
    if not os.access(BIN, os.X_OK):
        pytest.fail(f"FGMCAL_BIN={BIN} is not an executable file")


@pytest.fixture(scope="module")
def run(tmp_path_factory, needs_browser):
    """Copy the archive, spoil 12 h of one day, reprocess. Returns a dict with
    out (the output folder), report (index.html), spoiled (spoil.Spoiled), tmp."""
    tmp = tmp_path_factory.mktemp("report_browser")
    l1 = tmp / "l1"
    shutil.copytree(ARCHIVE, l1)
    spoiled = spoil.spoil(spoil.day_file(l1, "mms1", "afg", SPOIL_DAY), SPOIL_START,
                          hours=SPOIL_HOURS, sigma_nt=SPOIL_SIGMA_NT)
    out = tmp / "out"
    proc = subprocess.run([BIN, "reprocess", "--l1", str(l1), "--out", str(out)],
                          capture_output=True, text=True, timeout=1800)
    if proc.returncode not in (0, 1):
        pytest.fail(f"reprocess exited {proc.returncode}\nstderr:\n{proc.stderr[-6000:]}\n"
                    f"stdout:\n{proc.stdout[-3000:]}")
    report = out / "report" / "index.html"
    assert report.is_file(), (f"reprocess (rc {proc.returncode}) wrote no {report}\n"
                              f"stderr:\n{proc.stderr[-6000:]}")
    return {"tmp": tmp, "out": out, "report": report, "spoiled": spoiled}


def offsets_orbits(out):
    """{(sc, inst): set of orbit numbers} from the dynamic-offset product files."""
    found = {}
    for p in sorted(out.glob("*/*/offsets/*.nc")):
        m = OFFSETS_NAME.match(p.name)
        if m and m["sc"] == p.parent.parent.parent.name and m["inst"] == p.parent.parent.name:
            found.setdefault((m["sc"], m["inst"]), set()).add(int(m["orbit"]))
    return found


@pytest.fixture(scope="module")
def instruments(run):
    found = offsets_orbits(run["out"])
    assert found, f"no dynamic-offset products under {run['out']}/*/*/offsets"
    return found


@pytest.fixture(scope="module")
def page(run):
    with browser.Page(run["report"], width=1600, height=1000) as p:
        yield p


def orbit_rows(page, sc, inst):
    return page.rows(f"#orbits-{sc}-{inst} tbody tr")


def test_full_page_screenshot(page, run):
    shot = run["tmp"] / "report-1600.png"
    w, h = page.screenshot(shot, full_page=True)
    assert shot.is_file()
    size = shot.stat().st_size
    assert size > 20_000, f"{shot}: {size} bytes, {w}x{h} px: an empty page?"
    assert w >= 1600 and h >= 1000
    print(f"screenshot {shot} ({w}x{h}, {size} bytes)")


def test_structure(page, instruments, run):
    assert page.count("h1") == 1, "the report has exactly one <h1>"
    for sid in ("run", "products", "changes"):
        assert page.count(f"section#{sid}") == 1, f"no <section id={sid!r}>"
    for sc, inst in instruments:
        assert page.count(f"section.instrument#instrument-{sc}-{inst}") == 1, \
            f"no <section class=instrument id=instrument-{sc}-{inst}>"
        assert page.count(f"table.orbits#orbits-{sc}-{inst}") == 1, f"no table orbits-{sc}-{inst}"
    tables = page.js("return Array.from(document.querySelectorAll('table'))"
                     ".map(t => [t.id, t.querySelectorAll('th').length]);")
    assert tables, "no <table> in the report"
    assert [t for t in tables if t[1] == 0] == [], "tables without <th> cells"
    # The orbit tables' header cells: <th scope="col"> each with a sort <button>.
    heads = page.js("return Array.from(document.querySelectorAll('table.orbits thead th'))"
                    ".map(th => [th.getAttribute('scope'), th.querySelectorAll('button').length]);")
    assert heads and all(s == "col" and n == 1 for s, n in heads), heads
    assert page.count("table#products tbody tr.product") >= 1, "no product rows"
    run_json = run["out"] / "report" / "run.json"
    assert run_json.is_file(), f"no {run_json}"
    json.loads(run_json.read_text())


def test_images(page):
    imgs = page.images()
    assert imgs, "no <img> in the report"
    bad = [i for i in imgs if not (i["complete"] and i["naturalWidth"] > 0)]
    assert bad == [], f"images that did not load: {bad}"
    no_alt = [i["src"] for i in imgs if not (i["alt"] or "").strip()]
    assert no_alt == [], f"images without alt text: {no_alt}"
    lazy = [i["src"] for i in imgs if (i["loading"] or "eager") != "eager"]
    assert lazy == [], f"lazily loaded images (a screenshot or a print would miss them): {lazy}"
    # <figure><a href=SRC><img src=SRC ...></a><figcaption>; SRC under figures/.
    figs = page.js(
        "return Array.from(document.images).map(i => {"
        " const a = i.parentElement, f = a && a.parentElement;"
        " return {src: i.getAttribute('src'), a: a && a.tagName === 'A' ? a.getAttribute('href') : null,"
        "  figure: !!(f && f.tagName === 'FIGURE'), caption: !!(f && f.querySelector('figcaption')),"
        "  size: i.hasAttribute('width') && i.hasAttribute('height')}; });")
    wrong = [f for f in figs if not ((f["src"] or "").startswith("figures/") and f["src"].endswith(".png")
                                     and f["a"] == f["src"] and f["figure"] and f["caption"] and f["size"])]
    assert wrong == [], f"figures not of the form <figure><a href=figures/X.png><img width height>: {wrong}"


def test_links_resolve(page, run):
    links = page.links()
    assert links, "no links in the report"
    assert page.broken_links() == []
    # Relative links stay inside the output folder.
    out = run["out"].resolve()
    outside = []
    for href in links:
        if href.startswith("#"):
            continue
        target = (run["report"].parent / unquote(urlsplit(href).path)).resolve()
        if out not in target.parents:
            outside.append(href)
    assert outside == [], f"links leaving {out}: {outside}"
    product_links = page.js(
        "return Array.from(document.querySelectorAll('table#products tr.product')).map(r => {"
        " const a = r.cells[0] && r.cells[0].querySelector('a[href]');"
        " return a ? a.getAttribute('href') : null; });")
    assert product_links and all(h and h.startswith("../") for h in product_links), product_links


def test_orbit_rows_match_offsets_products(page, instruments):
    for (sc, inst), orbits in instruments.items():
        rows = orbit_rows(page, sc, inst)
        assert all("orbit" in r["class"].split() for r in rows), [r["class"] for r in rows]
        numbers = [int(r["data-orbit"]) for r in rows]
        assert len(numbers) == len(set(numbers)), f"{sc} {inst}: an orbit with several rows: {numbers}"
        assert set(numbers) == orbits, (f"{sc} {inst}: table rows {sorted(numbers)} against "
                                        f"offsets products {sorted(orbits)}")
        for r in rows:
            marked = "marked" in r["class"].split()
            assert r["status"] is not None, f"orbit {r['data-orbit']}: no td.status"
            if marked:
                assert r["status"].startswith("check:"), r
            else:
                assert r["status"] == "ok", r
        values = page.js(f"return Array.from(document.querySelectorAll('#orbits-{sc}-{inst} td[data-value]'))"
                         ".map(td => td.dataset.value);")
        assert values, f"{sc} {inst}: no numeric cell with data-value"
        for v in values:
            if v != "":  # empty: no value (sorted last)
                float(v)  # every other data-value is a number


def test_spoiled_orbit_is_marked(page, run, instruments):
    sp = run["spoiled"]
    spans = spoil.orbit_spans(run["out"] / "mms1" / "afg" / "offsets")
    touched = spoil.orbits_touched(spans, sp.first_ns, sp.last_ns)
    assert touched, f"the spoiled span {sp} is in no orbit of {sorted(spans)}"
    overlap = {n: min(spans[n][1], sp.last_ns) - max(spans[n][0], sp.first_ns) for n in touched}
    worst = max(overlap, key=overlap.get)
    rows = {int(r["data-orbit"]): r for r in orbit_rows(page, "mms1", "afg")}
    marked = sorted(n for n, r in rows.items() if "marked" in r["class"].split())
    assert marked, "no orbit row is marked, although one orbit was spoiled"
    assert worst in marked, (f"orbit {worst} holds {overlap[worst] / 3600e9:.1f} h of broadband noise "
                             f"but its row is not marked: {rows.get(worst)}; marked: {marked}")


def test_sort_by_orbit(page):
    table = page.js("return document.querySelector('table.orbits').id;")
    heads = page.js(f"return Array.from(document.querySelectorAll('#{table} thead th'))"
                    ".map(th => th.textContent.trim().toLowerCase());")
    col = next((i for i, h in enumerate(heads) if h == "orbit"),
               next((i for i, h in enumerate(heads) if h.startswith("orbit")), 0))
    button = f"#{table} thead th:nth-child({col + 1}) button"

    def order():
        return [int(r["data-orbit"]) for r in page.rows(f"#{table} tbody tr")]

    before = order()
    assert len(set(before)) >= 2, f"{table}: too few rows to sort: {before}"
    page.click(button)
    first = order()
    assert first in (sorted(before), sorted(before, reverse=True)), \
        f"{table}: after one click on {heads[col]!r} the rows are {first}"
    page.click(button)
    second = order()
    assert second == first[::-1], f"{table}: a second click gave {second} after {first}"
    assert sorted(second) == sorted(before)


def test_no_console_errors(page):
    # Last on the 1600 px page: also catches errors of the sort script.
    assert page.console_errors() == []


def test_reflows_at_800px(run):
    with browser.Page(run["report"], width=800, height=1000) as p:
        v = p.viewport()
        p.screenshot(run["tmp"] / "report-800.png", full_page=True)
        assert v["innerWidth"] == 800, v
        width = p.js("return document.documentElement.scrollWidth;")
        assert width <= v["innerWidth"] + 1, \
            f"the page is {width} px wide in an 800 px window (wide tables belong in an overflow-x:auto box)"
        assert p.console_errors() == []


def test_report_command_rewrites_it(run, instruments):
    figs = sorted((run["out"] / "report" / "figures").rglob("*.png"))
    assert figs, "no figures under report/figures"
    mtimes = {p: p.stat().st_mtime_ns for p in figs}
    proc = subprocess.run([BIN, "report", "--out", str(run["out"]), "--json"],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, f"fgmcal report exited {proc.returncode}\nstderr:\n{proc.stderr[-6000:]}"
    assert run["report"].is_file()
    # Nothing changed since the run: every figure is kept, none drawn again.
    outcome = json.loads(proc.stdout)
    assert outcome["figures_drawn"] == 0 and outcome["figures"] == len(figs), outcome
    assert {p: p.stat().st_mtime_ns for p in figs} == mtimes
    with browser.Page(run["report"], width=1600, height=1000) as p:
        assert p.broken_links() == []
        for (sc, inst), orbits in instruments.items():
            assert {int(r["data-orbit"]) for r in orbit_rows(p, sc, inst)} == orbits
        assert p.console_errors() == []


def test_noop_rerun_leaves_the_report(run):
    """A reprocess that writes nothing leaves the page and its figures as they are."""
    rep = run["out"] / "report"
    files = sorted(p for p in rep.rglob("*") if p.is_file())
    before = {p: p.stat().st_mtime_ns for p in files}
    proc = subprocess.run([BIN, "reprocess", "--l1", str(run["tmp"] / "l1"), "--out", str(run["out"])],
                          capture_output=True, text=True, timeout=1800)
    assert proc.returncode in (0, 1), proc.stderr[-4000:]
    assert "nothing to do" in proc.stdout, proc.stdout[-2000:]
    assert {p: p.stat().st_mtime_ns for p in files} == before
