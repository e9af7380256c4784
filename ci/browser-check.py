#!/usr/bin/env python3
"""Opens report pages (index.html of a result directory) in a real headless browser (Chromium)
and fails unless each loads with no script or console error and every figure renders with a
non-zero size; keeps a screenshot of each page.

    python3 ci/browser-check.py [--screenshots DIR] PAGE.html...
    python3 ci/browser-check.py --self-test PAGE.html   # the checker catches a broken copy

A page of experiments::html records what the browser saw on its <body>: data-loaded once the page
has loaded, data-figures the rendered [width, height] of every figure's SVG, data-errors every
script error and console.error message. Chromium's --dump-dom prints the document after its
scripts ran; this script reads those attributes back and compares the figure count with the
<figure> elements of the file.

--self-test writes three broken copies of the page (one figure emptied to zero size, one figure
removed from the SVG, a script error) and fails unless the checker refuses every one and accepts
the page itself.
"""

import argparse
import html
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile


def browser():
    for name in ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable"):
        path = shutil.which(name)
        if path:
            return path
    sys.exit("browser-check: no Chromium found (apt-get install chromium)")


def run_browser(args, timeout=120):
    # A profile of its own per call: parallel or earlier runs do not share state.
    with tempfile.TemporaryDirectory(prefix="browser-check-") as profile:
        cmd = [
            browser(),
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-dev-shm-usage",
            "--no-first-run",
            "--allow-file-access-from-files",
            f"--user-data-dir={profile}",
            *args,
        ]
        return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)


def check(page, screenshots=None):
    """The problems of one page (an empty list: it is fine)."""
    page = os.path.abspath(page)
    if not os.path.isfile(page):
        return [f"{page}: no such page"]
    with open(page, encoding="utf-8") as f:
        source = f.read()
    expected = len(re.findall(r"<figure[\s>]", source))
    url = "file://" + page
    out = run_browser(["--virtual-time-budget=10000", "--dump-dom", url])
    if out.returncode != 0:
        return [f"{page}: the browser failed ({out.returncode}): {out.stderr[-2000:]}"]
    body = re.search(r"<body([^>]*)>", out.stdout)
    if not body:
        return [f"{page}: no <body> in what the browser rendered"]
    attrs = {k: html.unescape(v) for k, v in re.findall(r'data-([a-z]+)="([^"]*)"', body.group(1))}
    problems = []
    if attrs.get("loaded") != "1":
        problems.append(f"{page}: the page did not finish loading (no data-loaded)")
    if attrs.get("errors"):
        problems.append(f"{page}: script or console errors: {attrs['errors'].strip()}")
    sizes = json.loads(attrs.get("figures", "[]"))
    if expected == 0:
        problems.append(f"{page}: no figure in the page")
    if len(sizes) != expected:
        problems.append(f"{page}: {expected} figures in the file, {len(sizes)} SVGs rendered")
    for i, (w, h) in enumerate(sizes):
        if w <= 0 or h <= 0:
            problems.append(f"{page}: figure {i + 1} renders at {w} x {h} px")
    if screenshots:
        os.makedirs(screenshots, exist_ok=True)
        name = "-".join(os.path.dirname(page).split(os.sep)[-2:]) or "page"
        shot = os.path.join(os.path.abspath(screenshots), f"{name}.png")
        s = run_browser(["--window-size=1500,4000", "--hide-scrollbars", f"--screenshot={shot}", url])
        if s.returncode != 0 or not os.path.isfile(shot) or os.path.getsize(shot) == 0:
            problems.append(f"{page}: no screenshot ({s.returncode}): {s.stderr[-1000:]}")
        else:
            print(f"browser-check: screenshot {shot}")
    return problems


def self_test(page):
    """The checker accepts `page` and refuses broken copies of it."""
    problems = check(page)
    if problems:
        return ["the page itself: " + p for p in problems]
    with open(page, encoding="utf-8") as f:
        source = f.read()
    first = source.index("<svg")
    end = source.index("</svg>", first) + len("</svg>")
    broken = {
        # A figure whose drawing is empty: zero size.
        "empty-figure": source[:first] + '<svg width="0" height="0"></svg>' + source[end:],
        # A figure whose SVG is missing: the caption without a drawing.
        "missing-figure": source[:first] + source[end:],
        # A script error.
        "script-error": source.replace("</body>", "<script>undefinedFunction();</script></body>"),
    }
    out = []
    with tempfile.TemporaryDirectory(prefix="browser-check-self-") as d:
        for name, text in broken.items():
            sub = os.path.join(d, name)
            os.makedirs(sub)
            path = os.path.join(sub, "index.html")
            with open(path, "w", encoding="utf-8") as f:
                f.write(text)
            found = check(path)
            if found:
                print(f"browser-check: self-test: the {name} copy was refused: {found[0]}")
            else:
                out.append(f"the {name} copy of {page} was accepted")
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("pages", nargs="+")
    ap.add_argument("--screenshots", help="keep a screenshot of each page in this directory")
    ap.add_argument("--self-test", action="store_true", help="check that broken copies are refused")
    a = ap.parse_args()
    problems = []
    for p in a.pages:
        problems += self_test(p) if a.self_test else check(p, a.screenshots)
    for p in problems:
        print(f"browser-check: FAIL {p}", file=sys.stderr)
    if problems:
        sys.exit(1)
    print(f"browser-check: {len(a.pages)} page(s) fine")


if __name__ == "__main__":
    main()
