"""Open a local HTML file in headless Chromium (Selenium + Debian's chromedriver).

    with Page("out/report/index.html", width=1600, height=1000) as p:
        p.images(); p.links(); p.console_errors(); p.rows("table.orbits tbody tr")
        p.click("#orbits-mms1-afg thead button"); p.screenshot("shot.png")

Nothing is downloaded: the driver is /usr/bin/chromedriver given to Service (so
Selenium Manager is never asked for one) and the browser /usr/bin/chromium, started
with the flags that keep it off the network (the machine has none). Each Page has a
fresh profile directory, removed on exit.
"""
import base64
import os
import shutil
import tempfile
from pathlib import Path
from urllib.parse import unquote, urlsplit

CHROMIUM = "/usr/bin/chromium"
CHROMEDRIVER = "/usr/bin/chromedriver"

CHROMIUM_FLAGS = [
    "--headless=new",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--disable-dev-shm-usage",
    "--hide-scrollbars",
]

# Full-page screenshots are cut at this height (px).
MAX_SCREENSHOT_HEIGHT = 12000


def available():
    """None when the browser and the driver are installed, else what is missing."""
    missing = [p for p in (CHROMIUM, CHROMEDRIVER) if not os.access(p, os.X_OK)]
    return None if not missing else "missing " + ", ".join(missing)


class Page:
    """One headless Chromium window showing one local file."""

    def __init__(self, path, width=1600, height=1000, timeout_s=60):
        self.path = Path(path).resolve()
        if not self.path.is_file():
            raise FileNotFoundError(self.path)
        self.width = int(width)
        self.height = int(height)
        self.timeout_s = timeout_s
        self.driver = None
        self._profile = None
        self._log = []

    # -- lifetime -------------------------------------------------------------

    def __enter__(self):
        # Imported here so that a test module can be collected (and skip) without it.
        from selenium import webdriver
        from selenium.webdriver.chrome.service import Service

        # Selenium Manager is skipped when Service has a path; this keeps it offline
        # should any code path reach it anyway.
        os.environ.setdefault("SE_OFFLINE", "true")
        self._profile = tempfile.mkdtemp(prefix="fgmcal-chromium-")
        opts = webdriver.ChromeOptions()
        opts.binary_location = CHROMIUM
        for flag in CHROMIUM_FLAGS:
            opts.add_argument(flag)
        opts.add_argument(f"--user-data-dir={self._profile}")
        opts.add_argument(f"--window-size={self.width},{self.height}")
        opts.set_capability("goog:loggingPrefs", {"browser": "ALL"})
        service = Service(executable_path=CHROMEDRIVER)
        try:
            self.driver = webdriver.Chrome(service=service, options=opts)
            self.driver.set_page_load_timeout(self.timeout_s)
            self.driver.set_script_timeout(self.timeout_s)
            self.resize(self.width, self.height)
            self.driver.get(self.path.as_uri())
            self._wait_loaded()
        except BaseException:
            self.close()
            raise
        return self

    def __exit__(self, *exc):
        self.close()
        return False

    def close(self):
        if self.driver is not None:
            try:
                self.driver.quit()
            finally:
                self.driver = None
        if self._profile is not None:
            shutil.rmtree(self._profile, ignore_errors=True)
            self._profile = None

    def resize(self, width, height):
        """Make the viewport (window.innerWidth x innerHeight) exactly width x height."""
        self.width, self.height = int(width), int(height)
        self.driver.set_window_size(self.width, self.height)
        # The window's outer size includes any frame; correct by the difference once.
        iw, ih = self.driver.execute_script("return [window.innerWidth, window.innerHeight];")
        if (iw, ih) != (self.width, self.height):
            self.driver.set_window_size(2 * self.width - iw, 2 * self.height - ih)

    def _wait_loaded(self):
        from selenium.webdriver.support.ui import WebDriverWait

        # driver.get returns after the load event (images included); this also waits
        # for web fonts and for images added by scripts.
        WebDriverWait(self.driver, self.timeout_s).until(
            lambda d: d.execute_script(
                "return document.readyState === 'complete'"
                " && Array.from(document.images).every(i => i.complete)"
                " && (!document.fonts || document.fonts.status === 'loaded');"
            )
        )

    # -- what the tests read --------------------------------------------------

    def viewport(self):
        """{innerWidth, innerHeight, scrollWidth, scrollHeight} of the document."""
        return self.driver.execute_script(
            "const e = document.documentElement, b = document.body || e;"
            "return {innerWidth: window.innerWidth, innerHeight: window.innerHeight,"
            " scrollWidth: Math.max(e.scrollWidth, b.scrollWidth),"
            " scrollHeight: Math.max(e.scrollHeight, b.scrollHeight)};"
        )

    def images(self):
        """Every <img>: src (raw attribute), url (resolved), alt (None if absent),
        naturalWidth, naturalHeight, complete, loading (attribute or None)."""
        return self.driver.execute_script(
            "return Array.from(document.images).map(i => ({"
            " src: i.getAttribute('src'), url: i.src, alt: i.getAttribute('alt'),"
            " naturalWidth: i.naturalWidth, naturalHeight: i.naturalHeight,"
            " complete: i.complete, loading: i.getAttribute('loading')}));"
        )

    def links(self):
        """The raw href attribute of every <a> that has one (not resolved)."""
        return self.driver.execute_script(
            "return Array.from(document.querySelectorAll('a[href]'))"
            ".map(a => a.getAttribute('href'));"
        )

    def ids(self):
        """Every element id in the page."""
        return self.driver.execute_script(
            "return Array.from(document.querySelectorAll('[id]')).map(e => e.id);"
        )

    def broken_links(self):
        """Links that do not resolve: see check_links."""
        return check_links(self.path, self.links(), self.ids())

    def console_log(self):
        """Every browser console entry so far (the driver hands each out once; they
        are kept here, so repeated calls see all of them)."""
        self._log.extend(self.driver.get_log("browser"))
        return list(self._log)

    def console_errors(self):
        """Console entries of level SEVERE: console.error, uncaught exceptions,
        resources that failed to load."""
        return [e for e in self.console_log() if e.get("level") == "SEVERE"]

    def rows(self, selector):
        """One dict per element matching selector (table rows): its data-* attributes
        under their attribute names, 'class', the text of its td.status as 'status'
        (None without one) and the texts of its cells as 'cells'."""
        return self.driver.execute_script(
            "return Array.from(document.querySelectorAll(arguments[0])).map(r => {"
            " const o = {};"
            " for (const a of r.attributes) if (a.name.startsWith('data-')) o[a.name] = a.value;"
            " o['class'] = r.getAttribute('class') || '';"
            " const s = r.querySelector('td.status');"
            " o['status'] = s ? s.textContent.trim() : null;"
            " o['cells'] = Array.from(r.cells || []).map(c => c.textContent.trim());"
            " return o; });",
            selector,
        )

    def count(self, selector):
        return self.driver.execute_script(
            "return document.querySelectorAll(arguments[0]).length;", selector
        )

    def js(self, script, *args):
        return self.driver.execute_script(script, *args)

    def click(self, selector):
        from selenium.webdriver.common.by import By

        el = self.driver.find_element(By.CSS_SELECTOR, selector)
        self.driver.execute_script("arguments[0].scrollIntoView({block: 'center'});", el)
        el.click()

    def text(self, selector):
        """The rendered text of the first element matching selector."""
        from selenium.webdriver.common.by import By

        return self.driver.find_element(By.CSS_SELECTOR, selector).text

    def screenshot(self, path, full_page=True, max_height=MAX_SCREENSHOT_HEIGHT):
        """A PNG of the viewport, or of the whole document (height capped at
        max_height) through CDP Page.captureScreenshot. Returns (width, height) in px."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        v = self.viewport()
        if full_page:
            w = max(v["scrollWidth"], v["innerWidth"])
            h = min(max(v["scrollHeight"], v["innerHeight"]), int(max_height))
            params = {
                "format": "png",
                "captureBeyondViewport": True,
                "clip": {"x": 0, "y": 0, "width": w, "height": h, "scale": 1},
            }
        else:
            w, h = v["innerWidth"], v["innerHeight"]
            params = {"format": "png"}
        data = self.driver.execute_cdp_cmd("Page.captureScreenshot", params)["data"]
        path.write_bytes(base64.b64decode(data))
        return w, h


def check_links(page, hrefs, ids):
    """Problems with the links of a static page, one string each (empty: all fine).

    A link must be relative: no scheme, no host, not absolute. "#x" must name an
    element id of the page; any other link, its #fragment and ?query dropped and
    percent-decoding undone, must name an existing file relative to the page's
    directory.
    """
    page = Path(page).resolve()
    ids = set(ids)
    problems = []
    for href in hrefs:
        if href is None or href.strip() == "":
            problems.append(f"{href!r}: empty href")
            continue
        if href.startswith("#"):
            if unquote(href[1:]) not in ids:
                problems.append(f"{href}: no element with id {href[1:]!r}")
            continue
        parts = urlsplit(href)
        if parts.scheme or parts.netloc or href.startswith("/"):
            problems.append(f"{href}: not a relative link")
            continue
        target = (page.parent / unquote(parts.path)).resolve()
        if not target.is_file():
            problems.append(f"{href}: no file {target}")
    return problems
