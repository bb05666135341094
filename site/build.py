"""Build the course website: ``python site/build.py [-o OUT]`` (``make site``).

The site is made from the student edition (:mod:`camcourse.edition`), so it can
hold nothing that the students may not see, and from the committed notebook
outputs: nothing is re-executed (the test suite runs the notebooks under nbval).
Steps:

1. write the student edition (course only) into ``site/_build/src``;
2. replace each explorer's widget output by a still picture: the images its
   stored widget state holds (the outputs of its ``Output`` widget, an
   ``Image`` widget's bytes, an ipympl canvas's last frame) under a line
   giving the controls' values, and drop the widget state, whose JavaScript
   renderer would have to come from a CDN;
3. generate the page of exercises and points per lecture (from the grading
   registry), the figure gallery and one API page per module;
4. run Sphinx (MyST-NB, sphinx-book-theme, numpydoc) into ``OUT``.
"""

from __future__ import annotations

import argparse
import base64
import html
import importlib
import json
import shutil
import sys
import time
from collections import defaultdict
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
#: Modules with an API page, in the order of the notes; missing ones are skipped.
API_MODULES = (
    "optics",
    "distortion",
    "rotation",
    "camera",
    "calibration",
    "targets",
    "imaging",
    "features",
    "sensor",
    "color",
    "lab",
    "calibio",
    "figures",
    "widgets",
    "grading",
)
WIDGET_VIEW = "application/vnd.jupyter.widget-view+json"
WIDGET_STATE = "application/vnd.jupyter.widget-state+json"


# ---------------------------------------------------------------- explorers as still pictures


def _children(state: dict) -> list[str]:
    """Model ids a widget's state refers to, in order (children first, as they are shown)."""
    ids = []
    for key, value in state.items():
        if key in ("layout", "style"):
            continue
        for item in value if isinstance(value, list) else [value]:
            if isinstance(item, str) and item.startswith("IPY_MODEL_"):
                ids.append(item[len("IPY_MODEL_") :])
    return ids


def _image_tag(mime: str, data: str, alt: str) -> str:
    data = "".join(data) if isinstance(data, list) else data
    return f'<img alt="{html.escape(alt)}" src="data:{mime};base64,{data.strip()}"/>'


def widget_still(model_id: str, models: dict) -> tuple[str, int]:
    """HTML of the stored state of the widget ``model_id`` and its descendants; and its image count."""
    controls, pictures, seen = [], [], set()

    def visit(mid: str) -> None:
        if mid in seen or mid not in models:
            return
        seen.add(mid)
        model = models[mid]
        name, state = model.get("model_name", ""), model.get("state", {})
        if name == "OutputModel":
            for out in state.get("outputs", []):
                data = out.get("data", {})
                for mime in ("image/png", "image/jpeg", "image/svg+xml"):
                    if mime in data:
                        if mime == "image/svg+xml":
                            svg = data[mime] if isinstance(data[mime], str) else "".join(data[mime])
                            pictures.append(_image_tag(mime, base64.b64encode(svg.encode()).decode(), "explorer"))
                        else:
                            pictures.append(_image_tag(mime, data[mime], "explorer"))
                        break
                else:
                    if WIDGET_VIEW in data:
                        visit(data[WIDGET_VIEW]["model_id"])
        elif name == "ImageModel":
            for buf in model.get("buffers", []):
                if buf.get("path") == ["value"] and buf.get("encoding", "base64") == "base64":
                    fmt = state.get("format", "png")
                    pictures.append(_image_tag(f"image/{'svg+xml' if fmt == 'svg' else fmt}", buf["data"], "explorer"))
        elif name == "AnyModel" and any(buf.get("path") == ["still"] for buf in model.get("buffers", [])):
            # An explorer's page-drawn view (camcourse.widgets._page): its whole first picture.
            for buf in model.get("buffers", []):
                if buf.get("path") == ["still"] and buf.get("encoding", "base64") == "base64":
                    pictures.append(_image_tag("image/png", buf["data"], "explorer"))
        elif name == "MPLCanvasModel" and state.get("_data_url"):
            pictures.append(f'<img alt="explorer" src="{html.escape(state["_data_url"])}"/>')
        elif state.get("description") and "value" in state and not isinstance(state["value"], (dict, list)):
            controls.append(f"{state['description'].rstrip(':')} = {state['value']}")
        for child in _children(state):
            visit(child)

    visit(model_id)
    parts = ['<div class="widget-static">']
    if controls:
        parts.append('<p class="widget-controls">Explorer, as last run: ' + html.escape("; ".join(controls)) + "</p>")
    parts += pictures
    if not pictures:
        parts.append("<p><em>An interactive explorer: run the notebook to use it.</em></p>")
    parts.append("</div>")
    return "\n".join(parts), len(pictures)


def staticize_widgets(nb: dict) -> int:
    """Replace every widget output of ``nb`` (in place) by its still picture; the number replaced."""
    models = nb.get("metadata", {}).get("widgets", {}).get(WIDGET_STATE, {}).get("state", {})
    replaced = 0
    for cell in nb.get("cells", []):
        for i, out in enumerate(cell.get("outputs", [])):
            view = out.get("data", {}).get(WIDGET_VIEW)
            if view is None:
                continue
            still, _ = widget_still(view["model_id"], models)
            cell["outputs"][i] = {"output_type": "display_data", "data": {"text/html": still}, "metadata": {}}
            replaced += 1
    nb.get("metadata", {}).pop("widgets", None)
    return replaced


# ---------------------------------------------------------------- generated pages


def _notebook_title(path: Path) -> str:
    nb = json.loads(path.read_text(encoding="utf-8"))
    for cell in nb["cells"]:
        if cell["cell_type"] == "markdown":
            for line in "".join(cell["source"]).splitlines():
                if line.startswith("# "):
                    return line[2:].strip()
    return path.stem


def course_map(src: Path) -> str:
    """The course map page: every lecture with its exercises and points, from the grading registry."""
    importlib.import_module("camcourse.grading.questions")
    registry = importlib.import_module("camcourse.grading.registry")
    points: dict[str, dict[str, float]] = defaultdict(lambda: defaultdict(float))
    for q in list(registry.QUESTIONS.values()) + list(getattr(registry, "WRITTEN", {}).values()):
        points[getattr(q, "lecture", "") or ""][q.exercise] += q.points
    lines = [
        "# Exercises and points",
        "",
        "Each lecture is a notebook; its exercises, with their points from the grading registry, are "
        "graded on hidden inputs (see below).",
        "",
        "| lecture | exercises (points) |",
        "|---|---|",
    ]
    for path in sorted((src / "notebooks").glob("*.ipynb")):
        number = path.stem.split("-", 1)[0]
        ex = ", ".join(
            f"[{e}](exercises/{e}.ipynb) ({p:g})"
            for e, p in sorted(points.get(number, {}).items())
            if (src / "exercises" / f"{e}.ipynb").is_file()
        )
        lines.append(f"| [{html.escape(_notebook_title(path))}](notebooks/{path.name}) | {ex or '-'} |")
    total = sum(p for by_ex in points.values() for p in by_ex.values())
    lines += [
        "",
        f"Total: {total:g} points over {len(registry.EXERCISES)} exercises.",
        "",
        "## How the exercises are graded",
        "",
        "The `camcourse` library implements every equation of the notes and is public. In an exercise "
        "you write each function yourself; `check(...)` runs the public checks at once. Your grade comes "
        "from hidden checks on inputs drawn afresh for each grading run, in an isolated kernel that "
        "cannot import `camcourse`; answers that copy library code are flagged for review.",
    ]
    return "\n".join(lines) + "\n"


def gallery(src: Path) -> str:
    figures = importlib.import_module("camcourse.figures")
    lines = ["# Figure gallery", "", "The notes' figures, redrawn by `camcourse figures` from the library.", ""]
    for name, func, _ in figures.FIGURES:
        png = src / "figures" / f"{name}.png"
        if not png.is_file():
            continue
        caption = (func.__doc__ or name).strip().splitlines()[0].rstrip(".")
        lines += [
            f"```{{figure}} figures/{png.name}",
            f":alt: {caption}",
            ":class: figure-gallery",
            "",
            f"{caption} (`{name}`).",
            "```",
            "",
        ]
    return "\n".join(lines)


def api_pages(src: Path) -> list[str]:
    api = src / "api"
    api.mkdir()
    names = []
    for short in API_MODULES:
        name = f"camcourse.{short}"
        try:
            module = importlib.import_module(name)
        except ImportError:
            continue
        names.append(name)
        options = "   :members:\n" + ("   :imported-members:\n" if hasattr(module, "__all__") else "")
        doc = (module.__doc__ or "").strip().splitlines()
        title = f"``{name}``"
        (api / f"{name}.rst").write_text(
            f"{title}\n{'=' * len(title)}\n\n.. automodule:: {name}\n{options}", encoding="utf-8"
        )
        del doc
    index = [
        "API reference",
        "=============",
        "",
        "Every public function and class of the library, with its numpydoc docstring: the notes' equation "
        "or section, the shapes, the units and a runnable example.",
        "",
        ".. toctree::",
        "   :maxdepth: 1",
        "",
    ]
    index += [f"   {name}" for name in names]
    (api / "index.rst").write_text("\n".join(index) + "\n", encoding="utf-8")
    return names


# ---------------------------------------------------------------- the build


def stage(src: Path) -> dict:
    """Write the site's sources into ``src``; what was staged."""
    sys.path.insert(0, str(ROOT))
    from camcourse.edition import build_student_edition

    if src.exists():
        shutil.rmtree(src)
    build_student_edition(ROOT, src, library=False)
    stills = 0
    for folder in ("notebooks", "exercises"):
        for path in sorted((src / folder).glob("*.ipynb")):
            nb = json.loads(path.read_text(encoding="utf-8"))
            stills += staticize_widgets(nb)
            path.write_text(json.dumps(nb, indent=1, ensure_ascii=False), encoding="utf-8")
    for name in ("conf.py", "index.md"):
        shutil.copy2(HERE / name, src / name)
    shutil.copytree(HERE / "_static", src / "_static")
    (src / "points.md").write_text(course_map(src), encoding="utf-8")
    first = "notebooks/00-course-map.ipynb" if (src / "notebooks" / "00-course-map.ipynb").is_file() else "points.md"
    index = src / "index.md"
    index.write_text(index.read_text(encoding="utf-8").replace("{course_map}", first), encoding="utf-8")
    (src / "gallery.md").write_text(gallery(src), encoding="utf-8")
    modules = api_pages(src)
    return {"widgets": stills, "modules": modules}


def build(out: Path, src: Path | None = None, quiet: bool = True) -> dict:
    """Stage and build the site into ``out``; a summary (pages, seconds, widgets made still)."""
    from sphinx.cmd.build import build_main

    start = time.perf_counter()
    src = src or HERE / "_build" / "src"
    info = stage(src)
    args = ["-b", "html", "-j", "1", "-d", str(src.parent / "doctrees"), str(src), str(out)]
    status = build_main((["-q"] if quiet else []) + args)
    if status:
        raise SystemExit(f"sphinx-build failed with status {status}")
    pages = [
        p
        for p in out.rglob("*.html")
        if p.name not in ("genindex.html", "search.html", "py-modindex.html")
        and "_static" not in p.parts
        and "_sources" not in p.parts
    ]
    info.update(pages=len(pages), seconds=time.perf_counter() - start, out=str(out))
    return info


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="site/build.py", description=__doc__.split("\n\n", 1)[0])
    parser.add_argument("-o", "--output", default=str(HERE / "_build" / "html"), help="output folder")
    parser.add_argument("-v", "--verbose", action="store_true", help="show Sphinx's progress")
    args = parser.parse_args(argv)
    info = build(Path(args.output), quiet=not args.verbose)
    print(
        f"site: {info['pages']} pages ({len(info['modules'])} API modules, {info['widgets']} explorers as "
        f"still pictures) in {info['seconds']:.0f} s -> {info['out']}/index.html"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
