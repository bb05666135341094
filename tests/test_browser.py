"""Real-browser tests: JupyterLab + headless Chromium, driven by Playwright (tests/browser_lab.py).

No kernel-level test shows that a widget works for a person in JupyterLab: that
the widget manager renders the explorer, that moving a slider reaches the
kernel, and that the figure on screen changes. The first test does that on
``notebooks/02-lens-distortion.ipynb`` and saves screenshots under
``test-artifacts/``. The second drags a slider in a burst of events, under both
backends with the page-drawn view and under ipympl with its canvas (the
picture view), and checks that pictures arrive, that the last one is the
drawing of the slider's final value (after a 3 x 3 mean: the browser's
canvas antialiases edges a little differently from Agg), and that at most
two pictures follow the release (the update in flight, then the latest
value: intermediate values are dropped). Times are printed by
``benchmarks/bench_browser.py``, never asserted. The tests skip when Chromium
or Playwright is missing (``.ci/run`` installs Chromium with apt-get).
"""

from __future__ import annotations

import io
import json
import time
from pathlib import Path

import browser_lab
import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
NOTEBOOK = REPO / "notebooks" / "02-lens-distortion.ipynb"
ARTIFACTS = REPO / "test-artifacts"

playwright_sync = pytest.importorskip("playwright.sync_api")
pytestmark = [
    pytest.mark.browser,
    pytest.mark.slow,
    pytest.mark.skipif(
        not Path(browser_lab.CHROMIUM).exists(), reason="chromium is not installed (apt-get install chromium)"
    ),
]


def _stable_screenshot(locator, mask, tries=20):
    """Screenshots until two in a row agree (canvas redraws arrive asynchronously)."""
    last = locator.screenshot(mask=mask)
    for _ in range(tries):
        time.sleep(0.4)
        shot = locator.screenshot(mask=mask)
        if shot == last:
            return shot
        last = shot
    return last


def _gray(png: bytes):
    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(png)).convert("L"), dtype=int)


def _changed_pixels(a: bytes, b: bytes) -> int:
    ia, ib = _gray(a), _gray(b)
    if ia.shape != ib.shape:
        return ia.size
    return int(np.count_nonzero(np.abs(ia - ib) > 16))


def _serious(console_errors):
    return [e for e in console_errors if "widget" in e.lower() or "uncaught" in e.lower()]


@pytest.mark.skipif(not NOTEBOOK.exists(), reason="notebooks/02-lens-distortion.ipynb is missing")
def test_distortion_explorer_in_jupyterlab(tmp_path):
    ARTIFACTS.mkdir(exist_ok=True)
    console_errors = []
    with (
        browser_lab.Lab(tmp_path, {NOTEBOOK.name: json.loads(NOTEBOOK.read_text())}) as lab,
        playwright_sync.sync_playwright() as p,
    ):
        browser = lab.launch(p)
        try:
            page = browser.new_page(viewport=browser_lab.VIEWPORT)
            page.on("console", lambda m: console_errors.append(m.text) if m.type == "error" else None)
            errors = browser_lab.open_and_run(page, lab, NOTEBOOK.name)
            assert not errors, f"kernel errors while running the notebook: {errors}"
            expected, rendered = page.evaluate(browser_lab.COUNT_WIDGETS)
            assert expected >= 1, "the notebook displayed no widget"
            assert rendered == expected, f"{rendered} of {expected} widget views rendered"
            assert page.locator("text=Error displaying widget").count() == 0

            slider = page.locator(".widget-slider .noUi-handle").first
            area = slider.locator("xpath=ancestor::div[contains(@class, 'jp-Cell-outputArea')]")
            area.scroll_into_view_if_needed()
            mask = [page.locator(".widget-slider"), page.locator(".jp-OutputPrompt")]
            before = _stable_screenshot(area, mask)
            (ARTIFACTS / "browser-02-before.png").write_bytes(before)
            readout = page.locator(".widget-slider .widget-readout").first.inner_text()
            slider.focus()
            for _ in range(8):
                page.keyboard.press("ArrowRight")
            time.sleep(1.0)
            after = _stable_screenshot(area, mask)
            (ARTIFACTS / "browser-02-after.png").write_bytes(after)
            page.screenshot(path=str(ARTIFACTS / "browser-02-page.png"), full_page=False)
            assert page.locator(".widget-slider .widget-readout").first.inner_text() != readout
            changed = _changed_pixels(before, after)
            assert changed >= 50, f"only {changed} pixels changed after moving the slider"
            errors = page.evaluate("() => window.__errors")
            assert not errors, f"kernel errors from the widget callback: {errors}"
        finally:
            browser.close()
    assert not _serious(console_errors), f"browser console errors: {_serious(console_errors)}"


# The kernel prints the explorer's k1 and an independent full drawing at its
# current settings (a fresh explorer, canvas.draw()), without the readout
# (the live view shows it as HTML) and cropped as the live picture is (the
# page-drawn view and the inline PNG; ipympl's canvas shows it whole); base64 PNG.
REFERENCE = """
import base64, numpy as np
from camcourse import widgets
ref = widgets.DistortionExplorer(**ex.params)
ref.artists["label"].set_visible(False)
ref.fig.canvas.draw()
pixels = np.asarray(ref.fig.canvas.buffer_rgba())
if ex._view is not None or ex._page is not None:
    pixels = pixels[ex.crop]
print(repr(float(ex.params["k1"])), ex.updates_drawn)
print(base64.b64encode(widgets._encode_png(np.ascontiguousarray(pixels))).decode())
ref.close()
"""


@pytest.mark.parametrize("backend", ["inline", "widget", "widget-picture"])
def test_drag_ends_on_the_picture_of_the_final_value(tmp_path, backend):
    """A burst of slider events: pictures arrive, the last is the final value's, at most 2 follow the release.

    Under both backends with the page-drawn view, and with the picture view
    under ipympl (its canvas in the layout, ``Explorer.live_view = "picture"``).
    """
    from PIL import Image

    mode, _, view = backend.partition("-")
    setup = f"%matplotlib {mode}\nfrom camcourse import widgets"
    if view:
        setup += f"\nwidgets.Explorer.live_view = {view!r}"
    nb = browser_lab.code_notebook([setup, "ex = widgets.DistortionExplorer()\nex.widget"])
    console_errors = []
    with browser_lab.Lab(tmp_path, {"drag.ipynb": nb}) as lab, playwright_sync.sync_playwright() as p:
        browser = lab.launch(p)
        try:
            page = browser.new_page(viewport=browser_lab.VIEWPORT)
            page.on("console", lambda m: console_errors.append(m.text) if m.type == "error" else None)
            errors = browser_lab.open_and_run(page, lab, "drag.ipynb")
            assert not errors, f"kernel errors while running the notebook: {errors}"
            page.evaluate(browser_lab.INSTALL_PROBES)
            handle = browser_lab.slider_handle(page, 1)
            handle.scroll_into_view_if_needed()
            first = browser_lab.first_picture(page, 1)
            assert first is not None, "the explorer shows no picture"

            handle.focus()
            assert browser_lab.press(page, 1, "ArrowRight") is not None, "a key press brought no new picture"
            # The benchmark's split of a press: its messages are found, in order on one clock.
            st = browser_lab.press_stages(page, 1, "ArrowLeft")
            assert st is not None and "kernel" in st, f"the press's messages were not all matched: {st}"
            assert st["sends"] >= 1 and st["echoes"] <= 1 and st["bytes"] > 1000, st
            stages = ("key_to_send", "to_kernel", "kernel", "to_page", "to_dom", "to_paint")
            assert min(st[k] for k in stages) > -2.0, f"stages out of order: {st}"
            result = browser_lab.drag(page, 1, -60)
            assert result["events"] >= 10, result
            assert result["pictures"] >= 1, f"no picture arrived during or after the drag: {result}"
            assert result["after_release"] <= 2, f"updates queued behind the release: {result}"

            readout = browser_lab.cell_area(page, 1).locator(".widget-slider .widget-readout").first.inner_text()
            k1_text, ref_b64 = browser_lab.kernel_run(page, REFERENCE).strip().split("\n")
            k1, drawn = k1_text.split()
            assert f"{float(k1):.2f}" == readout.strip().replace("\u2212", "-"), (k1, readout)  # d3 writes U+2212
            assert float(k1) < 0.2, "the drag to the left did not lower k1"
            shown = browser_lab.picture(page, 1)
            import base64

            ref = np.asarray(Image.open(io.BytesIO(base64.b64decode(ref_b64))).convert("RGB"), dtype=int)
            got = np.asarray(Image.open(io.BytesIO(shown)).convert("RGB"), dtype=int)
            start = np.asarray(Image.open(io.BytesIO(first)).convert("RGB"), dtype=int)
            assert got.shape == ref.shape and ref.shape[1] >= 700, (got.shape, ref.shape)
            off = browser_lab.off_fraction(got, ref)
            moved = browser_lab.off_fraction(start, ref)
            assert off < 0.002, f"the last picture is not the final value's drawing ({off:.4f} of pixels differ)"
            assert moved > 0.01, "the drag did not change the picture"
            errors = page.evaluate("() => window.__errors")
            assert not errors, f"kernel errors from the widget callback: {errors}"
        finally:
            browser.close()
    assert not _serious(console_errors), f"browser console errors: {_serious(console_errors)}"
