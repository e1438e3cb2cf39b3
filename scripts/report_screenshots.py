"""The documentation screenshots of a run report: the page at 1600 px and at 800 px
wide, in headless Chromium (tests/e2e/browser.py; Debian's chromium and
chromium-driver, nothing downloaded).

    python scripts/report_screenshots.py build/demo/out/report/index.html \
        docs/report-1600.png docs/report-800.png [--viewport] [--max-height PX]

Whole pages by default (cut at --max-height, 12000 px); --viewport keeps the first
screen only (1000 px tall). Exits 1 when an image of the page did not load or the
page overflows the 800 px window, so a broken page is not put into the docs; console
errors are printed.
"""
import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "e2e"))
import browser  # noqa: E402

HEIGHT = 1000


def shoot(page_path, width, out, full_page, max_height):
    problems = []
    with browser.Page(page_path, width=width, height=HEIGHT) as p:
        bad = [i["src"] for i in p.images() if not (i["complete"] and i["naturalWidth"] > 0)]
        if bad:
            problems.append(f"{width} px: images that did not load: {', '.join(map(str, bad))}")
        v = p.viewport()
        if v["scrollWidth"] > v["innerWidth"] + 1:
            problems.append(f"{width} px: the page is {v['scrollWidth']} px wide")
        w, h = p.screenshot(out, full_page=full_page, max_height=max_height)
        for e in p.console_errors():
            print(f"{width} px: console error: {e.get('message')}", file=sys.stderr)
        if full_page and v["scrollHeight"] > max_height:
            print(f"{width} px: page of {v['scrollHeight']} px cut at {max_height} px", file=sys.stderr)
    print(f"{out}: {w}x{h} px, {Path(out).stat().st_size} bytes")
    return problems


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("page", type=Path, help="OUT/report/index.html")
    ap.add_argument("out_1600", type=Path)
    ap.add_argument("out_800", type=Path)
    ap.add_argument("--viewport", action="store_true", help="the first screen only")
    ap.add_argument("--max-height", type=int, default=browser.MAX_SCREENSHOT_HEIGHT)
    a = ap.parse_args(argv)
    missing = browser.available()
    if missing:
        sys.exit(f"report_screenshots: {missing} (make deps-browser)")
    if not a.page.is_file():
        sys.exit(f"report_screenshots: no {a.page} (make demo writes build/demo/out/report)")
    problems = []
    for width, out in ((1600, a.out_1600), (800, a.out_800)):
        problems += shoot(a.page, width, out, not a.viewport, a.max_height)
    for msg in problems:
        print(f"report_screenshots: {msg}", file=sys.stderr)
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
