"""The explorers in RISE slideshow mode, where the lecturer uses them (issue 15), in headless Chromium.

The slideshow (jupyterlab-rise) is a page of its own, ``/rise/<notebook>``,
with its own bundle of JupyterLab and its own set of shared modules; the
widget manager and ipympl are loaded into it as federated extensions. When
one of them asks for a module that page does not share, the slideshow logs
``Shared module ... doesn't exist in shared scope`` and every widget shows up
as its text repr (this happened with jupyterlab_widgets 3.0.11 and later,
which require ``@jupyterlab/console``; see ``docs/slideshow.md``).

The slideshow page also handles keys before a focused slider does: JupyterLab's
notebook shortcuts take the arrow keys (cell and heading navigation) and
reveal.js takes Left/Right/Space (next slide). ArrowUp/ArrowDown, which reveal
leaves alone, reach the slider once ``camcourse/data/camcourse-slideshow.json``
(installed as a settings override) lets the four notebook arrow shortcuts
skip a focused slider handle.

Each test opens a notebook in JupyterLab, runs it, opens the slideshow the way
a lecturer does (the ``RISE:slideshow`` command behind the toolbar button,
which saves the notebook and opens a new tab at the active cell's slide),
checks that the explorer is drawn on the current slide, moves its first
slider with the keyboard there, and compares the picture the slide ends on
with an independent drawing of the explorer at its final settings made in
the kernel. No console message about shared modules or plugins that failed
to load may appear. Times are printed by ``benchmarks/bench_slideshow.py``,
never asserted here.
"""

from __future__ import annotations

import base64
import io
import json
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import browser_lab
import numpy as np
import pytest
from playwright.sync_api import sync_playwright

REPO = Path(__file__).resolve().parents[1]
LECTURE = REPO / "notebooks" / "02-lens-distortion.ipynb"
ARTIFACTS = REPO / "test-artifacts"
OVERRIDE = REPO / "camcourse" / "data" / "camcourse-slideshow.json"
INSTALLED_OVERRIDE = Path(sys.prefix) / "share" / "jupyter" / "lab" / "settings" / "overrides.d" / OVERRIDE.name
SHORTCUTS = "@jupyterlab/shortcuts-extension:shortcuts"


# Console messages that mean an extension did not load into the slideshow page.
BROKEN_EXTENSION = re.compile(
    r"shared module|shared scope|failed to create module|failed to activate|"
    r"no provider for",
    re.I,
)

# The slide on screen holds the explorer: its sliders and its picture, rendered as widgets.
ON_SLIDE = """(cell) => {
  const c = document.querySelectorAll('.jp-Cell')[cell];
  if (!c || !c.closest('section.present')) return 'not on the current slide';
  const area = c.querySelector('.jp-Cell-outputArea');
  if (!area.querySelector('.jupyter-widgets .widget-slider .noUi-handle')) return 'no slider';
  if (!area.querySelector('img, .camcourse-live-canvas, .jupyter-matplotlib-canvas-div canvas')) return 'no picture';
  return 'ok';
}"""

# In the kernel: the explorer's first slider's parameter value, and an independent
# drawing of a fresh explorer with the same settings (full canvas.draw()), base64 PNG.
# As the explorer shows it: its text label is HTML beside the picture, not drawn, and
# the live picture is cropped to the drawing (``crop``: the page-drawn view, the inline PNG). The fresh explorer
# draws on a plain Agg figure, also under ipympl: a canvas widget would have views in the
# pages, which ask for pictures of it on their own, in another thread of the kernel
# (the slideshow's page is served on a subshell), while it is drawn here.
REFERENCE = """
import base64, io
import numpy as np
from PIL import Image
from camcourse.widgets import _base
_was, _base.ipympl_active = _base.ipympl_active, lambda: False
try:
    _ref = type({var})(**{var}.params)
finally:
    _base.ipympl_active = _was
if "label" in _ref.artists:
    _ref.artists["label"].set_visible(False)
_ref.fig.canvas.draw()
_pixels = np.asarray(_ref.fig.canvas.buffer_rgba())
if {var}._view is not None or {var}._page is not None:
    _pixels = _pixels[{var}.crop]
_buf = io.BytesIO()
Image.fromarray(np.ascontiguousarray(_pixels)).save(_buf, format="png")
print(repr(float({var}.params["{param}"])))
print(base64.b64encode(_buf.getvalue()).decode())
_ref.close()
"""


def cell_index(nb: dict, marker: str) -> int:
    """Index of the first code cell whose source contains ``marker``."""
    for i, cell in enumerate(nb["cells"]):
        if cell["cell_type"] == "code" and marker in "".join(cell["source"]):
            return i
    raise ValueError(f"no code cell contains {marker!r}")


def open_slideshow(page, context, cell: int, timeout_s: float = 90):
    """From a JupyterLab page that ran its notebook: open the slideshow at ``cell``'s slide.

    Runs the ``RISE:slideshow`` command (what the toolbar button does: save,
    then open ``/rise/<path>`` in a new tab), waits until the explorer in
    ``cell`` is rendered on the current slide and returns the new page.
    """
    page.evaluate("(cell) => { window.__panel.content.activeCellIndex = cell; }", cell)
    with context.expect_page(timeout=timeout_s * 1000) as new:
        page.evaluate("() => window.jupyterapp.commands.execute('RISE:slideshow')")
    slides = new.value
    slides.set_viewport_size({"width": 1280, "height": 800})
    slides.wait_for_selector(".reveal section.present", timeout=timeout_s * 1000)
    deadline = time.monotonic() + timeout_s
    status = None
    while time.monotonic() < deadline:
        status = slides.evaluate(ON_SLIDE, cell)
        if status == "ok":
            return slides
        time.sleep(0.3)
    raise AssertionError(f"the explorer in cell {cell} is not shown in the slideshow: {status}")


def _rgb(png: bytes):
    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), dtype=int)


def _readout(slides, cell: int) -> str:
    text = browser_lab.cell_area(slides, cell).locator(".widget-slider .widget-readout").first.inner_text()
    return text.strip().replace("\u2212", "-")  # d3's format writes a minus sign, U+2212


def reference(page, var: str, param: str):
    """The kernel's ``var.params[param]`` (text) and its independent drawing (RGB array), PNG bytes."""
    value_text, ref_b64 = browser_lab.kernel_run(page, REFERENCE.format(var=var, param=param)).strip().split("\n")
    ref_png = base64.b64decode(ref_b64)
    return value_text, _rgb(ref_png), ref_png


def settled_off(page, cell: int, ref, seconds: float = 10, label: str = "picture"):
    """Fraction of the pixels of ``cell``'s picture off ``ref``, once it settles on it (or after ``seconds``).

    A picture that does not settle is saved, with ``ref``, as ``test-artifacts/slideshow-<label>-*.png``.
    """
    # The last picture may still be on its way (the machine is shared).
    deadline = time.monotonic() + seconds
    while True:
        png = browser_lab.picture(page, cell)
        shown = _rgb(png)
        assert shown.shape == ref.shape, (shown.shape, ref.shape)
        off = browser_lab.off_fraction(shown, ref)
        if off < 0.002:
            return off, png
        if time.monotonic() > deadline:
            from PIL import Image

            ARTIFACTS.mkdir(exist_ok=True)
            (ARTIFACTS / f"slideshow-{label}-shown.png").write_bytes(png)
            Image.fromarray(ref.astype(np.uint8)).save(ARTIFACTS / f"slideshow-{label}-reference.png")
            return off, png
        time.sleep(0.2)


def check_explorer_in_slideshow(
    tmp_path, notebooks: dict, name: str, cell: int, var: str, param: str, presses: int = 4, every_view=False
):
    """The shared body of the tests; returns the console messages of the slideshow page.

    With ``every_view``, after each press both views of the explorer (the
    slideshow's and the notebook's, two pages on one kernel-side widget) must
    settle on the kernel's drawing of the new value, not only the slide at the end.
    """
    assert INSTALLED_OVERRIDE.is_file() and INSTALLED_OVERRIDE.read_bytes() == OVERRIDE.read_bytes(), (
        f"{INSTALLED_OVERRIDE} is missing or stale: the venv rules of the Makefile install it (make .venv/...-stamp)"
    )
    console = []
    with browser_lab.Lab(tmp_path, notebooks) as lab, sync_playwright() as p:
        browser = lab.launch(p)
        try:
            context = browser.new_context(viewport=browser_lab.VIEWPORT)
            context.on("console", lambda m: console.append((m.page.url if m.page else "", m.type, m.text)))
            page = context.new_page()
            errors = browser_lab.open_and_run(page, lab, name)
            assert not errors, f"kernel errors while running the notebook: {errors}"

            slides = open_slideshow(page, context, cell)
            assert "/rise/" in slides.url, slides.url
            slides.evaluate(browser_lab.INSTALL_PROBES)
            first = browser_lab.first_picture(slides, cell)
            assert first is not None, "the explorer shows no picture in the slideshow"
            before = _readout(slides, cell)

            handle = browser_lab.slider_handle(slides, cell)
            handle.focus()
            for k in range(presses):
                assert browser_lab.press(slides, cell, "ArrowUp") is not None, (
                    "a key press on the slider brought no new picture in the slideshow"
                )
                if every_view:
                    _, ref, _ = reference(page, var, param)
                    for view, pg in (("slideshow", slides), ("notebook", page)):
                        off, _ = settled_off(pg, cell, ref, label=f"press{k + 1}-{view}")
                        assert off < 0.002, (
                            f"after press {k + 1} the {view} view does not show the kernel's picture "
                            f"({off:.4f} of pixels differ)"
                        )
            ARTIFACTS.mkdir(exist_ok=True)
            slides.screenshot(path=str(ARTIFACTS / f"slideshow-{Path(name).stem}.png"))
            after = _readout(slides, cell)
            assert after != before, f"the slider did not move ({before} -> {after})"
            assert float(after) > float(before), f"ArrowUp did not raise {param} ({before} -> {after})"
            # The keys moved the slider, not the slideshow or the notebook's active cell.
            assert slides.evaluate("() => document.activeElement.classList.contains('noUi-handle')")
            assert slides.evaluate(ON_SLIDE, cell) == "ok", "the slideshow left the explorer's slide"

            value_text, ref, ref_png = reference(page, var, param)
            assert f"{float(value_text):.2f}" == after, (value_text, after)
            start = _rgb(first)
            off, shown_png = settled_off(slides, cell, ref)
            (ARTIFACTS / f"slideshow-{Path(name).stem}-shown.png").write_bytes(shown_png)
            (ARTIFACTS / f"slideshow-{Path(name).stem}-reference.png").write_bytes(ref_png)
            moved = browser_lab.off_fraction(start, ref)
            assert off < 0.002, f"the slide does not show the final value's drawing ({off:.4f} of pixels differ)"
            assert moved > 0.005, f"the picture did not change ({moved:.4f} of pixels differ)"
            errors = page.evaluate("() => window.__errors")
            assert not errors, f"kernel errors from the widget callback: {errors}"
        finally:
            browser.close()
    rise = [(t, text) for url, t, text in console if "/rise/" in url]
    assert rise, "no console message from the slideshow page was recorded"
    broken = [text for t, text in rise if BROKEN_EXTENSION.search(text)]
    assert not broken, f"an extension did not load into the slideshow: {broken}"
    return rise


@pytest.mark.browser
@pytest.mark.slow
@pytest.mark.skipif(not LECTURE.exists(), reason="notebooks/02-lens-distortion.ipynb is missing")
def test_lecture_explorer_moves_in_the_slideshow(tmp_path, chromium):
    """Lecture 2 as the lecturer shows it: the distortion explorer's k1 slider moved on its slide."""
    nb = json.loads(LECTURE.read_text(encoding="utf-8"))
    cell = cell_index(nb, "DistortionExplorer()")
    check_explorer_in_slideshow(tmp_path, {LECTURE.name: nb}, LECTURE.name, cell, "explorer", "k1")


IPYMPL_NOTEBOOK = ["%matplotlib widget\nfrom camcourse import widgets", "ex = widgets.DistortionExplorer()\nex.widget"]


@pytest.mark.browser
@pytest.mark.slow
def test_ipympl_explorer_moves_in_the_slideshow(tmp_path, chromium):
    """The same under ``%matplotlib widget``, with both views of the canvas checked after every press.

    The slideshow opens a second page on the kernel's canvas widget; until
    issue 15's fix both views could end on a wrong picture (only the changed
    pixels of each update, or stale pixels of a missed one).
    """
    nb = browser_lab.code_notebook(IPYMPL_NOTEBOOK)
    check_explorer_in_slideshow(tmp_path, {"ipympl.ipynb": nb}, "ipympl.ipynb", 1, "ex", "k1", 6, every_view=True)


# ipympl's page as its front end (jupyter-matplotlib's MPLCanvasModel) treats the
# pictures: a 'full' one clears the picture and is drawn, a 'diff' one is drawn
# over the last picture (source-over). The page reads the mode when the image
# has loaded, which may already be the mode of the next picture.
FRONT_END = r"""
import io, json, sys
import numpy as np
from PIL import Image
from camcourse import widgets as w
assert w.ipympl_active()
w.Explorer.live_view = "picture"  # ipympl's canvas in the layout, the view these pictures are for
ex = w.DistortionExplorer()
ex.widget
c = ex.fig.canvas
c.syncing_data_url = False  # what a view's 'initialized' message does
frames = []  # (mode, RGBA picture, the kernel's buffer when it was sent)
c.send_binary = lambda data: frames.append(
    (c._current_image_mode, np.asarray(Image.open(io.BytesIO(data)).convert("RGBA")).astype(float),
     np.asarray(c.buffer_rgba()).copy()))
c.handle_refresh({})  # a new view asks for a whole picture (the slideshow's, when it opens)
c.handle_draw({})
for k1 in (0.05, 0.1, 0.15, 0.2, 0.25, 0.3):
    ex.update(k1=k1)

def over(page, src):
    a = src[..., 3:] / 255
    out = src * a + page * (1 - a)
    out[..., 3:] = 255 * (a + page[..., 3:] / 255 * (1 - a))
    return out

def replay(received, next_mode):
    page = np.zeros_like(frames[0][1])
    wrong = []
    for i in received:
        mode = frames[i + 1][0] if next_mode and i + 1 < len(frames) else frames[i][0]
        if mode == "full":
            page = np.zeros_like(page)
        page = over(page, frames[i][1])
        wrong.append(float((np.abs(page[..., :3] - frames[i][2][..., :3]).max(axis=-1) > 16).mean()))
    return wrong

n = len(frames)
patterns = {"every picture": range(n), "one update missed": [i for i in range(n) if i != 2],
            "every other": range(1, n, 2), "the first missed": range(1, n), "only the last": [n - 1]}
print(json.dumps({"n": n, "modes": [f[0] for f in frames],
                  "wrong": {f"{name}, mode {t}": replay(list(r), t == "of the next")
                            for name, r in patterns.items() for t in ("its own", "of the next")}}))
"""


def test_ipympl_pictures_are_right_whatever_a_page_missed():
    """Each pushed picture, drawn as ipympl's page draws it, shows the kernel's figure whichever came before.

    Kernel side, without a browser: a new view's refresh, then six slider
    updates; their pictures are replayed onto a page that receives all of
    them, all but the second update's, every other one, all but the first
    (the refresh's) or only the last, and that reads each picture's mode
    either as its own or as the next picture's (already announced when the
    image has loaded). After every picture it received, the page must equal
    the kernel's buffer at that picture. Pictures of only the changed pixels
    (before issue 15's fix) pass only when the page misses nothing: with
    one update missed about 2% of the pixels stay stale, without the
    refresh's picture about 90% are blank.
    """
    env = dict(os.environ, MPLBACKEND="module://ipympl.backend_nbagg")
    run = subprocess.run(
        [sys.executable, "-c", FRONT_END], cwd=REPO, env=env, capture_output=True, text=True, timeout=120
    )
    assert run.returncode == 0, run.stderr[-3000:]
    out = json.loads(run.stdout.strip().splitlines()[-1])
    assert out["n"] == 7, out["n"]  # the refresh's picture and one per update: none dropped in the kernel
    bad = {name: max(wrong) for name, wrong in out["wrong"].items() if max(wrong) >= 0.002}
    assert not bad, f"a page that missed pictures shows a wrong one (fraction of pixels off): {bad}"


def test_broken_extension_pattern_matches_what_rise_logged():
    """The console filter recognises the messages the broken slideshow printed (jupyterlab_widgets 3.0.17)."""
    seen = [
        "Error: Shared module @jupyterlab/console doesn't exist in shared scope default",
        "Failed to create module: package: @jupyter-widgets/jupyterlab-manager; module: ./extension",
        "Plugin 'matplotlib-jupyter:main' failed to activate. TypeError: No provider for: "
        "jupyter.extensions.jupyterWidgetRegistry.",
    ]
    assert all(BROKEN_EXTENSION.search(s) for s in seen)
    assert not BROKEN_EXTENSION.search("Convert notebook /02-lens-distortion.ipynb to slideshow.")


def _default_shortcuts() -> list[dict]:
    """The keyboard shortcuts the installed JupyterLab declares in its settings schemas."""
    import jupyterlab.commands

    # JupyterLab's application directory: where the lab and the slideshow read their schemas from.
    schemas = Path(jupyterlab.commands.get_app_dir()) / "schemas"
    found = []
    for path in schemas.rglob("*.json"):
        found += json.loads(path.read_text(encoding="utf-8")).get("jupyter.lab.shortcuts", [])
    assert found, f"no shortcuts found under {schemas}"
    return found


def test_override_disables_exactly_the_notebook_arrow_shortcuts():
    """Each binding the override disables is one JupyterLab declares (else disabling it does nothing),
    and each is declared again for everything except a focused slider handle."""
    rules = json.loads(OVERRIDE.read_text(encoding="utf-8"))[SHORTCUTS]["shortcuts"]
    defaults = {(b["command"], tuple(b["keys"]), b["selector"]) for b in _default_shortcuts()}
    disabled = [r for r in rules if r.get("disabled")]
    added = [r for r in rules if not r.get("disabled")]
    assert {tuple(r["keys"]) for r in disabled} == {("ArrowUp",), ("ArrowDown",), ("ArrowLeft",), ("ArrowRight",)}
    for r in disabled:
        assert (r["command"], tuple(r["keys"]), r["selector"]) in defaults, f"JupyterLab has no default {r}"
    assert sorted((r["command"], r["keys"]) for r in added) == sorted((r["command"], r["keys"]) for r in disabled)
    for r in added:
        twin = next(d for d in disabled if d["command"] == r["command"])
        assert r["selector"] == twin["selector"] + ":not(.noUi-handle)", r
