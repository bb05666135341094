"""The course website (``make site``): built from the committed notebooks, opened in Chromium.

The site is built once per run into a temporary folder (about a minute on two
cores). The HTML is checked as text (pages, API entries, no widget reprs, math
markup), then every lecture page is opened in headless Chromium, which checks
that it renders, that its images load and that its internal links resolve. The
browser may not reach the network: MathJax, loaded from its CDN when a student
reads the site, is blocked here, so the test checks the math markup instead.
"""

from __future__ import annotations

import importlib
import importlib.util
import inspect
import json
import re
from pathlib import Path
from urllib.parse import unquote, urlparse

import pytest

# Building the site takes about a minute: every test here waits for it.
pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parent.parent
LECTURES = sorted(p.stem for p in (ROOT / "notebooks").glob("*.ipynb"))
EXERCISES = sorted(p.stem for p in (ROOT / "exercises").glob("*.ipynb"))
# What a widget shows when its JavaScript is missing: its Python repr.
WIDGET_REPRS = re.compile(
    r"\b(interactive|VBox|HBox|Box|Canvas|Output|FloatSlider|IntSlider)\(children=|"
    r"\b(FloatSlider|IntSlider|Dropdown|Canvas)\((value|toolbar)="
)


def _load_builder():
    spec = importlib.util.spec_from_file_location("camcourse_site_build", ROOT / "site" / "build.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("site")
    info = _load_builder().build(tmp / "html", src=tmp / "src")
    return tmp / "html", info


def _text(path: Path) -> str:
    return path.read_text(encoding="utf-8")


def _has_images(stem: str) -> bool:
    """Whether a lecture's committed outputs hold a figure (the course map has none)."""
    nb = json.loads((ROOT / "notebooks" / f"{stem}.ipynb").read_text(encoding="utf-8"))
    return _state_has_pictures(stem) or any(
        key.startswith("image/")
        for cell in nb["cells"]
        for out in cell.get("outputs", [])
        for key in out.get("data", {})
    )


def _state_has_pictures(stem: str) -> bool:
    """Whether the widget state stored in a lecture holds any image (an upload form holds none)."""
    nb = json.loads((ROOT / "notebooks" / f"{stem}.ipynb").read_text(encoding="utf-8"))
    state = json.dumps(nb["metadata"].get("widgets", {}))
    return any(
        key in state for key in ('"image/png"', '"image/jpeg"', '"ImageModel"', '"_data_url": "data:', '"still"')
    )


def test_every_part_of_the_course_has_a_page(site):
    html, info = site
    for stem in LECTURES:
        assert (html / "notebooks" / f"{stem}.html").is_file(), stem
    for stem in EXERCISES:
        assert (html / "exercises" / f"{stem}.html").is_file(), stem
    for page in ("index", "points", "gallery", "docs/conventions", "api/index"):
        assert (html / f"{page}.html").is_file(), page
    assert not (html / "exercises" / "source").exists(), "instructor sources must not be on the site"
    assert not [p for p in html.rglob("*") if "grading-ta" in p.name or "instructor" in p.name.lower()]
    assert info["pages"] >= len(LECTURES) + len(EXERCISES) + 5


def test_explorers_are_still_pictures_not_reprs(site):
    html, info = site
    widget_outputs = 0
    for stem in LECTURES:
        nb = json.loads((ROOT / "notebooks" / f"{stem}.ipynb").read_text(encoding="utf-8"))
        expected = sum(
            "application/vnd.jupyter.widget-view+json" in out.get("data", {})
            for cell in nb["cells"]
            for out in cell.get("outputs", [])
        )
        widget_outputs += expected
        page = _text(html / "notebooks" / f"{stem}.html")
        assert page.count('class="widget-static"') == expected, stem
        assert not WIDGET_REPRS.search(page), f"{stem}: {WIDGET_REPRS.search(page).group(0)}"
        for still in re.findall(r'<div class="widget-static">(.*?)</div>', page, re.S):
            if _state_has_pictures(stem):
                assert "<img" in still, f"{stem}: an explorer without its picture"
            else:
                assert "run the notebook to use it" in still, stem
    assert info["widgets"] == widget_outputs > 0


def test_no_solution_reaches_the_site(site):
    html, _ = site
    for page in html.rglob("*.html"):
        assert "BEGIN SOLUTION" not in _text(page), page
    for stem in EXERCISES:
        assert "NotImplementedError" in _text(html / "exercises" / f"{stem}.html")


def test_api_pages_list_the_public_functions(site):
    html, info = site
    assert {"camcourse.optics", "camcourse.rotation", "camcourse.camera"} <= set(info["modules"])
    index = _text(html / "api" / "index.html")
    for name in info["modules"]:
        assert f"{name}.html" in index, name
        module = importlib.import_module(name)
        page = _text(html / "api" / f"{name}.html")
        public = [
            n for n in module.__all__ if inspect.isfunction(getattr(module, n)) or inspect.isclass(getattr(module, n))
        ]
        missing = [n for n in public if f'id="{name}.{n}"' not in page]
        assert public and not missing, f"{name}: no entry for {missing}"
    rotation = _text(html / "api" / "camcourse.rotation.html")
    assert "Parameters" in rotation and "Returns" in rotation  # numpydoc sections rendered


def test_math_is_marked_up_for_mathjax(site):
    html, _ = site
    page = _text(html / "notebooks" / f"{LECTURES[0]}.html")
    assert re.search(r'<script[^>]+src="[^"]*mathjax[^"]*"', page, re.I), "no MathJax script"
    assert re.search(r'class="math[^"]*"', page) or "\\(" in page


def test_gallery_shows_every_figure(site):
    html, _ = site
    page = _text(html / "gallery.html")
    for png in (ROOT / "figures").glob("*.png"):
        assert png.name in page, png.name


def test_points_page_links_lectures_and_exercises(site):
    html, _ = site
    page = _text(html / "points.html")
    for stem in LECTURES:
        assert f'href="notebooks/{stem}.html"' in page, stem
    assert "cannot import" in page  # the integrity model


def test_lecture_pages_render_in_chromium(site, chromium, tmp_path):
    import playwright.sync_api as playwright_sync

    html, _ = site
    root_url = html.resolve().as_uri() + "/"
    problems = []
    env = {
        "XDG_CONFIG_HOME": str(tmp_path / "config"),
        "XDG_CACHE_HOME": str(tmp_path / "cache"),
        "HOME": str(tmp_path),
        "PATH": "/usr/bin:/bin",
    }
    with playwright_sync.sync_playwright() as p:
        browser = p.chromium.launch(
            executable_path=chromium,
            headless=True,
            env=env,
            args=[
                "--no-sandbox",
                "--disable-gpu",
                "--disable-background-networking",
                "--disable-component-update",
                "--no-first-run",
                "--disable-sync",
                "--disable-dev-shm-usage",
            ],
        )
        try:
            page = browser.new_page(viewport={"width": 1280, "height": 1400})
            blocked = []
            # Nothing leaves the machine: CDN requests (MathJax) are refused and recorded.
            page.route(
                "**/*",
                lambda route: (
                    route.continue_()
                    if route.request.url.startswith(("file:", "data:"))
                    else (blocked.append(route.request.url), route.abort())
                ),
            )
            page_errors = []
            page.on("pageerror", lambda exc: page_errors.append(str(exc)))
            for stem in LECTURES + ["index", "points", "gallery"]:
                rel = f"notebooks/{stem}.html" if stem in LECTURES else f"{stem}.html"
                page.goto(root_url + rel, wait_until="load", timeout=60_000)
                state = page.evaluate("""() => ({
                    title: document.title,
                    h1: document.querySelector('main h1, article h1') ? document.querySelector('main h1, article h1').innerText : '',
                    images: Array.from(document.images).map(i => ({src: i.currentSrc.slice(0, 80), ok: i.complete && i.naturalWidth > 0})),
                    stills: document.querySelectorAll('.widget-static img').length,
                    links: Array.from(document.querySelectorAll('a[href]')).map(a => a.href),
                    text: document.body.innerText.length,
                })""")
                if not state["h1"] or state["text"] < 500:
                    problems.append(f"{rel}: did not render (h1 {state['h1']!r}, {state['text']} characters)")
                broken = [i["src"] for i in state["images"] if not i["ok"]]
                if broken:
                    problems.append(f"{rel}: images that did not load: {broken}")
                if stem in LECTURES and (
                    (_has_images(stem) and not state["images"]) or (_state_has_pictures(stem) and not state["stills"])
                ):
                    problems.append(f"{rel}: no figure or no explorer picture")
                for href in state["links"]:
                    url = urlparse(href)
                    if url.scheme != "file":
                        continue
                    target = Path(unquote(url.path))
                    if not target.exists():
                        problems.append(f"{rel}: link to a missing page {target.relative_to(html.resolve())}")
                    elif url.fragment and target.suffix == ".html":
                        ids = re.findall(r'id="([^"]+)"', target.read_text(encoding="utf-8"))
                        if unquote(url.fragment) not in ids:
                            problems.append(f"{rel}: link to a missing anchor {target.name}#{url.fragment}")
            assert not page_errors, page_errors[:3]
        finally:
            browser.close()
    assert not problems, "\n".join(problems[:20])
    assert any("mathjax" in url.lower() for url in blocked), "MathJax should be requested at viewing time"
