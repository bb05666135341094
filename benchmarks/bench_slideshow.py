"""Key press to new picture for every explorer in RISE slideshow mode (issue 15), in headless Chromium.

``bench_browser.py`` times the explorers in the notebook view of JupyterLab;
lecturers present them in the slideshow, a separate page (``/rise/<notebook>``)
with its own JupyterLab bundle and its own keyboard handling. This benchmark
builds one notebook with every explorer on a slide of its own (the constructor
arguments of the lecture notebooks, ``bench_browser.EXPLORERS``). It runs the
notebook in JupyterLab and saves it, then leaves the notebook page. That page
would otherwise draw every update a second time, and a lecturer's hidden lab
tab does not. For each explorer it opens the slideshow at the explorer's slide
and presses ArrowUp/ArrowDown on the first slider. (Left/Right would turn the
slide, see ``docs/slideshow.md``.) Each press is timed from the ``keydown``
event to the first new picture painted in the explorer's cell, using
``bench_browser``'s probes (``tests/browser_lab.py``); the script prints the
median and the 95th percentile.

The 1-minute load average is printed with the table: on a shared 2-core
machine the figures move with whatever else runs.

Run: ``.venv/bin/python benchmarks/bench_slideshow.py [--presses N] [--backends inline,widget]``
(about 2 minutes per backend); ``--pythonpath DIR`` times another copy of camcourse
(e.g. an export of an older commit), as in ``bench_browser.py``. It prints a note and returns when Chromium or
Playwright is missing.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import statistics
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
sys.path.insert(0, str(REPO / "tests"))
sys.path.insert(0, str(HERE))

import bench_browser  # noqa: E402
import browser_lab  # noqa: E402

PRESSES = 10
KEYS = ("ArrowUp", "ArrowUp", "ArrowDown", "ArrowDown")


def notebook(backend: str) -> dict:
    """Every explorer on a slide of its own, after a setup cell."""
    nb = bench_browser.notebook(backend)
    for cell in nb["cells"]:
        cell["metadata"]["slideshow"] = {"slide_type": "slide"}
    return nb


def measure_backend(playwright, backend: str, presses: int = PRESSES, pythonpath=None) -> dict:
    """Per explorer: key-press latencies in the slideshow (ms) and presses without a picture."""
    from test_slideshow import ON_SLIDE

    results = {}
    with tempfile.TemporaryDirectory(prefix="camcourse-bench-slides-") as tmp:
        name = f"slides-{backend}.ipynb"
        with browser_lab.Lab(Path(tmp), {name: notebook(backend)}, pythonpath=pythonpath) as lab:
            browser = lab.launch(playwright)
            try:
                context = browser.new_context(viewport=browser_lab.VIEWPORT)
                page = context.new_page()
                errors = browser_lab.open_and_run(page, lab, name)
                if errors:
                    raise RuntimeError(f"kernel errors: {errors}")
                page.evaluate("async () => { await window.__panel.context.save(); }")
                page.goto("about:blank")  # the kernel and its widgets stay; only the slideshow draws
                for i, (cls, _, _) in enumerate(bench_browser.EXPLORERS):
                    cell = i + 1
                    slides = context.new_page()
                    slides.set_viewport_size({"width": 1280, "height": 800})
                    slides.goto(lab.url(name, app="rise") + f"&activeCellIndex={cell}", timeout=60000)
                    slides.wait_for_function(f"() => ({ON_SLIDE})({cell}) === 'ok'", timeout=90000)
                    slides.evaluate(browser_lab.INSTALL_PROBES)
                    handle = browser_lab.slider_handle(slides, cell)
                    slides.wait_for_timeout(300)
                    handle.focus()
                    lat = [browser_lab.press(slides, cell, KEYS[k % len(KEYS)]) for k in range(presses)]
                    if slides.evaluate(ON_SLIDE, cell) != "ok":
                        raise RuntimeError(f"{cls}: the slideshow left the explorer's slide")
                    done = [x for x in lat if x is not None]
                    results[cls] = {"press": done, "missed": len(lat) - len(done)}
                    print(
                        f"  {backend} {cls}: slideshow press median "
                        f"{statistics.median(done) if done else float('nan'):.0f} ms",
                        flush=True,
                    )
                    slides.close()
            finally:
                browser.close()
    return results


def report(results: dict):
    print("slideshow (RISE): key press on an explorer's first slider to the new picture painted; ms")
    print(f"{'explorer':20s} {'nb':>3s} | {'backend':8s} {'median':>7s} {'p95':>6s} {'n':>3s}")
    for cls, _, nb in bench_browser.EXPLORERS:
        for backend, res in results.items():
            r = res.get(cls)
            if r is None:
                continue
            p = r["press"]
            print(
                f"{cls:20s} {nb:>3s} | {backend:8s} {statistics.median(p) if p else float('nan'):7.1f} "
                f"{bench_browser._pct(p, 0.95):6.1f} {len(p):3d}"
                + (f"  ({r['missed']} presses without a picture)" if r["missed"] else "")
            )
    load = os.getloadavg()
    print(f"(load average 1/5/15 min: {load[0]:.2f} {load[1]:.2f} {load[2]:.2f} on {os.cpu_count()} cores)")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--backends", default="inline,widget")
    parser.add_argument("--presses", type=int, default=PRESSES)
    parser.add_argument("--json", help="also write the raw figures to this file")
    parser.add_argument("--pythonpath", help="time the camcourse found in this directory instead")
    args = parser.parse_args(argv if argv is not None else [])
    # A SIGTERM (a timeout) unwinds through the finally blocks that stop the server, kernels and browser.
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        print("playwright is not installed: slideshow benchmark skipped")
        return None
    if not Path(browser_lab.CHROMIUM).exists():
        print("chromium is not installed (apt-get install chromium): slideshow benchmark skipped")
        return None
    results = {}
    with sync_playwright() as p:
        for backend in args.backends.split(","):
            results[backend] = measure_backend(p, backend, args.presses, args.pythonpath)
            if args.json:
                Path(args.json).write_text(json.dumps({"slideshow": results, "load": os.getloadavg()}))
    report(results)
    return results


if __name__ == "__main__":
    main(sys.argv[1:])
