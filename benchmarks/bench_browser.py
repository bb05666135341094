"""What a person sees (issue 15): key press or drag on an explorer's slider to new pixels in the page.

``bench_widgets.py`` times an update inside the kernel. Here the same explorers
run in JupyterLab in headless Chromium (Playwright, as ``tests/test_browser.py``),
one cell each, with the constructor arguments of the lecture notebooks, once
under the inline backend (a PNG per update) and once under ipympl
(``%matplotlib widget``). For every explorer:

- key press: ``PRESSES`` presses of the arrow keys on its first slider, each
  timed from the ``keydown`` event to the first new picture in the cell's
  output (an ``<img>`` seen by a MutationObserver and decoded, up to the
  frame that paints it, or a canvas drawn into, up to the next frame too:
  the explorers' page-drawn view, which draws its background into its
  canvas first on every update, or ipympl's); median and 95th percentile.
- drag: ``DRAGS`` drags of the handle, 20 mouse moves 16 ms apart (a burst
  of slider events at 60 Hz); the time from the last input event (the
  release) to the last picture, and how many pictures the burst produced.
- stages: each press split, from the messages the page sends and receives
  and the kernel's own stamps on its messages (``browser_lab.press_stages``):
  keydown -> comm message sent -> kernel busy -> picture message -> page ->
  DOM -> painted (medians).
- floor: the same presses on a bare slider that swaps precomputed pictures
  or a Label's text (:data:`FLOORS`): what no explorer can go below.
- kernel: the median of one ``update`` as the notebook runs it (the widget
  built, so the picture is made and sent) in a plain process, next to
  ``bench_widgets``' update plus ``fig.canvas.draw()``.

The 1-minute load average is printed: on a shared 2-core machine the
figures move with whatever else runs. ``--pythonpath DIR`` times another copy
of camcourse (e.g. an export of an older commit) for before/after tables; with
``--no-floors`` for a copy from before the live pictures (the floor cases use
``live_png``).

Run: ``.venv/bin/python benchmarks/bench_browser.py`` (about 3 minutes); it
prints a note and returns when Chromium or Playwright is missing.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
sys.path.insert(0, str(REPO / "tests"))

import browser_lab  # noqa: E402

# Explorer, constructor arguments (as in the lecture notebook named).
EXPLORERS = [
    ("ApertureExplorer", "", "01"),
    ("DistortionExplorer", "", "02"),
    ("CameraExplorer", "", "03"),
    ("RotationExplorer", "", "04"),
    ("CalibrationExplorer", "noise=1.0, n_points=60", "06"),
    ("SensorExplorer", "exposure_time=1 / 15, iso=1600, f_number=8.0, brightness=1e6", "10"),
    ("BayerExplorer", 'method="bilinear", zoom=2', "11"),
]
# The transport floor of this stack: a bare slider whose observer sets an
# ipywidgets.Image to one of two precomputed pictures, or a Label's text. No
# computation, no drawing, no encoding: what is left of a press is the trip
# page -> kernel -> page and the picture's way onto the screen. Kinds: "label";
# "tiny" (8 x 8 PNGs); "real" (two live PNGs of the distortion explorer, so of a
# real size and content); "real-jpeg" and "real-url" (the same as JPEG, quality
# 90, and as data: URLs instead of blobs: neither was quicker, 18:08 today).
# The pictures are shown at their own size (an Image in a VBox is otherwise
# stretched to the box's width: an 8 x 8 PNG would be painted 844 x 844).
FLOOR_SETUP = """
import ipywidgets as W, numpy as np
from camcourse.widgets._base import _encode_png
def floor(kind):
    s = W.FloatSlider(value=0.0, min=0.0, max=10.0, step=0.1, continuous_update=True)
    if kind == "label":
        out = W.Label("0.0")
        out.add_class("camcourse-probe-text")
        s.observe(lambda c: setattr(out, "value", f"{c['new']:.1f}"), "value")
        return W.VBox([s, out])
    if kind == "tiny":
        pics = [_encode_png(np.full((8, 8, 4), (v, 128, 255 - v, 255), np.uint8)) for v in (0, 255)]
    else:
        d = widgets.DistortionExplorer()
        d.widget
        pics = [d.live_png(), d.update(k1=0.3).live_png()]
        d.close()
    fmt = "png"
    if kind == "real-jpeg":
        import io
        from PIL import Image
        def jpeg(png):
            buf = io.BytesIO()
            Image.open(io.BytesIO(png)).convert("RGB").save(buf, format="jpeg", quality=90)
            return buf.getvalue()
        pics, fmt = [jpeg(x) for x in pics], "jpeg"
    if kind == "real-url":
        import base64
        pics, fmt = [b"data:image/png;base64," + base64.b64encode(x) for x in pics], "url"
    out = W.Image(value=pics[0], format=fmt, layout=W.Layout(align_self="flex-start"))
    s.observe(lambda c: setattr(out, "value", pics[int(round(c["new"] * 10)) % 2]), "value")
    return W.VBox([s, out])
"""
FLOORS = [("floor: Label", "label"), ("floor: 8x8 PNG", "tiny"), ("floor: explorer PNG", "real")]
PRESSES = 10
DRAGS = 3
KEYS = ("ArrowRight", "ArrowRight", "ArrowLeft", "ArrowLeft")

KERNEL_SIDE = r"""
import json, statistics, sys, time
# camcourse first: bench_widgets puts the checkout on sys.path, which would shadow the
# copy under test (--pythonpath).
from camcourse import widgets
sys.path.insert(0, sys.argv[1])
import bench_widgets
out = {}
for name, moves in bench_widgets.MOVES.items():
    ex = getattr(widgets, name)()
    ex.widget  # the notebook's path: every update also makes and sends the picture
    for change in moves:
        ex.update(**change)
    times = []
    for _ in range(2):
        for change in moves:
            t0 = time.perf_counter()
            ex.update(**change)
            flush = getattr(ex, "flush", None)
            if flush is not None:
                flush()
            times.append(time.perf_counter() - t0)
    ex2 = getattr(widgets, name)()
    ex2.fig.canvas.draw()
    wall, _ = bench_widgets._time_updates(ex2, moves, 2)
    out[name] = {"notebook_ms": 1e3 * statistics.median(times), "draw_ms": 1e3 * statistics.median(wall)}
out["_module"] = widgets.__file__
print(json.dumps(out))
"""


def notebook(backend: str, floors: bool = True) -> dict:
    """Cell 0 sets the backend, cells 1.. hold the explorers, then the floor cases (:data:`FLOORS`)."""
    cells = [f"%matplotlib {backend}\nfrom camcourse import widgets\n" + (FLOOR_SETUP if floors else "")]
    cells += [f"ex{i} = widgets.{name}({args})\nex{i}.widget" for i, (name, args, _) in enumerate(EXPLORERS)]
    cells += [f"floor({kind!r})" for _, kind in FLOORS] if floors else []
    return browser_lab.code_notebook(cells)


def cases(floors: bool = True):
    """(name, cell, drag it?) of every timed case, in the order of :func:`notebook`'s cells."""
    out = [(cls, i + 1, True) for i, (cls, _, _) in enumerate(EXPLORERS)]
    return out + [(name, len(EXPLORERS) + 1 + j, False) for j, (name, _) in enumerate(FLOORS) if floors]


def _pct(xs, q):
    xs = sorted(xs)
    if not xs:
        return float("nan")
    k = (len(xs) - 1) * q
    lo = int(k)
    hi = min(lo + 1, len(xs) - 1)
    return xs[lo] + (xs[hi] - xs[lo]) * (k - lo)


def measure_backend(playwright, backend: str, pythonpath=None, presses=PRESSES, drags=DRAGS, floors=True):
    """Per explorer: key-press latencies (ms), drag results; plus the page's kernel errors."""
    results = {}
    with tempfile.TemporaryDirectory(prefix="camcourse-bench-") as tmp:
        name = f"bench-{backend}.ipynb"
        with browser_lab.Lab(Path(tmp), {name: notebook(backend, floors)}, pythonpath=pythonpath) as lab:
            browser = lab.launch(playwright)
            try:
                page = browser.new_page(viewport=browser_lab.VIEWPORT)
                errors = browser_lab.open_and_run(page, lab, name)
                if errors:
                    raise RuntimeError(f"kernel errors: {errors}")
                page.evaluate(browser_lab.INSTALL_PROBES)
                where = browser_lab.kernel_run(page, "import camcourse.widgets as w; print(w.__file__)").strip()
                print(f"  {backend}: the kernel runs {where}; load {os.getloadavg()[0]:.2f}", flush=True)
                for cls, cell, dragged in cases(floors):
                    handle = browser_lab.slider_handle(page, cell)
                    handle.scroll_into_view_if_needed()
                    page.wait_for_timeout(300)
                    handle.focus()
                    stages = [browser_lab.press_stages(page, cell, KEYS[k % len(KEYS)]) for k in range(presses)]
                    lat = [None if st is None else st["total"] for st in stages]
                    drag_res = [
                        browser_lab.drag(page, cell, 40 if k % 2 == 0 else -40) for k in range(drags if dragged else 0)
                    ]
                    results[cls] = {
                        "press": [x for x in lat if x is not None],
                        "missed": sum(x is None for x in lat),
                        "drag": drag_res,
                        "stages": [st for st in stages if st is not None and "kernel" in st],
                    }
                    done = [x for x in lat if x is not None]
                    print(
                        f"  {backend} {cls}: press median {statistics.median(done) if done else float('nan'):.0f} ms, "
                        f"drag last {[round(d['last_ms'] or -1) for d in drag_res]} ms",
                        flush=True,
                    )
            finally:
                browser.close()
    return results


def kernel_side(pythonpath=None) -> dict:
    env = dict(os.environ, MPLBACKEND="Agg")
    if pythonpath:
        env["PYTHONPATH"] = pythonpath + os.pathsep + env.get("PYTHONPATH", "")
    # Run from a neutral directory: ``python -c`` puts the working directory first on sys.path.
    with tempfile.TemporaryDirectory() as cwd:
        run = subprocess.run(
            [sys.executable, "-c", KERNEL_SIDE, str(HERE)],
            env=env,
            capture_output=True,
            text=True,
            timeout=600,
            cwd=cwd,
        )
    if run.returncode != 0:
        raise RuntimeError(f"kernel-side timing exited with {run.returncode}:\n{run.stderr[-3000:]}")
    return json.loads(run.stdout.strip().splitlines()[-1])


def report(kernel: dict, browser: dict, label: str = ""):
    print(
        f"{label}key press = keydown to the new picture painted; drag = 20 moves at 60 Hz, last event "
        "to last picture; ms"
    )
    print(
        f"{'explorer':20s} {'nb':>3s} {'kernel':>7s} {'+draw':>6s} | {'backend':8s} {'press med':>9s} "
        f"{'p95':>6s} {'n':>3s} | {'drag last':>9s} {'pics/events':>11s}"
    )
    for cls, nb in [(c, nb) for c, _, nb in EXPLORERS] + [(f, "") for f, _ in FLOORS]:
        k = kernel.get(cls, {})
        for backend, res in browser.items():
            r = res.get(cls)
            if r is None:
                continue
            p = r["press"]
            last = [d["last_ms"] for d in r["drag"] if d["last_ms"] is not None]
            pics = "/".join(f"{d['pictures']}:{d['events']}" for d in r["drag"])
            print(
                f"{cls:20s} {nb:>3s} {k.get('notebook_ms', float('nan')):7.1f} "
                f"{k.get('draw_ms', float('nan')):6.1f} | {backend:8s} {statistics.median(p) if p else float('nan'):9.1f} "
                f"{_pct(p, 0.95):6.1f} {len(p):3d} | {statistics.median(last) if last else float('nan'):9.1f} "
                f"{pics:>11s}" + (f"  ({r['missed']} presses without a picture)" if r["missed"] else "")
            )
    print(
        "\nstages of a key press, medians (ms): keydown -> comm message sent -> kernel busy -> picture message "
        "stamped -> received by the page -> in the DOM -> painted; idle = kernel idle after the picture message"
    )
    names = ("key_to_send", "to_kernel", "kernel", "to_page", "to_dom", "to_paint", "total", "idle_after")
    print(f"{'case':20s} {'backend':8s} " + " ".join(f"{n:>11s}" for n in names) + f" {'kB':>6s} {'echo':>4s}")
    for cls in [c for c, _, _ in EXPLORERS] + [f for f, _ in FLOORS]:
        for backend, res in browser.items():
            st = (res.get(cls) or {}).get("stages") or []
            if not st:
                continue
            med = [statistics.median(x[n] for x in st) for n in names]
            kb = statistics.median(x["bytes"] for x in st) / 1e3
            echo = statistics.median(x["echoes"] for x in st)
            print(f"{cls:20s} {backend:8s} " + " ".join(f"{m:11.1f}" for m in med) + f" {kb:6.1f} {echo:4.0f}")
    load = os.getloadavg()
    print(
        f"(load average 1/5/15 min: {load[0]:.2f} {load[1]:.2f} {load[2]:.2f} on {os.cpu_count()} cores; "
        "kernel = one update as the notebook runs it, +draw = bench_widgets' update + canvas.draw())"
    )


def _terminated(*_):
    print("bench_browser: terminated (SIGTERM); stopping the server, kernels and browser", file=sys.stderr, flush=True)
    sys.exit(143)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pythonpath", help="time the camcourse found in this directory instead")
    parser.add_argument("--backends", default="inline,widget")
    parser.add_argument("--presses", type=int, default=PRESSES)
    parser.add_argument("--drags", type=int, default=DRAGS)
    parser.add_argument("--json", help="also write the raw figures to this file")
    # The floor cases use the live pictures of today's explorers (live_png), which a
    # copy from before issue 15 does not have.
    parser.add_argument("--no-floors", action="store_true", help="time the explorers only")
    args = parser.parse_args(argv if argv is not None else [])
    # A SIGTERM (a timeout) unwinds through the finally blocks that stop the server, kernels and browser.
    signal.signal(signal.SIGTERM, _terminated)
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        print("playwright is not installed: browser benchmark skipped")
        return None
    if not Path(browser_lab.CHROMIUM).exists():
        print("chromium is not installed (apt-get install chromium): browser benchmark skipped")
        return None
    kernel = kernel_side(args.pythonpath)
    print(
        f"  kernel side ({kernel.pop('_module')}): "
        f"{json.dumps({k: round(v['notebook_ms'], 1) for k, v in kernel.items()})}",
        flush=True,
    )
    browser = {}
    with sync_playwright() as p:
        for backend in args.backends.split(","):
            browser[backend] = measure_backend(
                p, backend, args.pythonpath, args.presses, args.drags, floors=not args.no_floors
            )
            if args.json:
                Path(args.json).write_text(json.dumps({"kernel": kernel, "browser": browser, "load": os.getloadavg()}))
    report(kernel, browser)
    return kernel, browser


if __name__ == "__main__":
    main(sys.argv[1:])
