"""A replayer of the explorers' page view (camcourse/widgets/_page.py) on matplotlib's Agg, for the tests.

Not a test module: tests/test_page.py and tests/test_widgets.py draw the
``background`` and ``frame`` an explorer sends to its ``LivePage`` with this,
to compare the picture the page would show with matplotlib's own drawing.
It is written from the frame's description (the ``_page`` module docstring
and ``_Recorder``), independently of ``_page.js``, and draws what a canvas
does with each operation: the background PNG; a path in canvas pixels (y
down, origin at the crop's top left) filled, then stroked, as it is, with no
snapping or simplification of its own; each marker as its path translated to
its position; an image as its data pixels gathered by its index maps.
"""

from __future__ import annotations

import io

import numpy as np
from matplotlib.backends.backend_agg import RendererAgg
from matplotlib.path import Path
from matplotlib.transforms import Bbox, IdentityTransform, TransformedPath
from PIL import Image


def pixels(png):
    """(H, W, 4) int RGBA array of PNG bytes."""
    return np.asarray(Image.open(io.BytesIO(png)).convert("RGBA"), dtype=int)


def frame_points(frame):
    """The frame's (N, 2) float x, y canvas points and (N,) uint8 path codes (its buffers 0 and 1)."""
    buffers = frame["buffers"]
    xy = (
        np.frombuffer(buffers[0], np.float32).reshape(-1, 2).astype(float)
        if buffers and buffers[0]
        else np.zeros((0, 2))
    )
    codes = np.frombuffer(buffers[1], np.uint8) if buffers and buffers[1] else np.zeros(0, np.uint8)
    return xy, codes


def _plain(vertices, codes):
    path = Path(vertices, codes)
    path.should_simplify = False  # a canvas draws every point it is given
    return path


def replay(background, frame, dpi=100, *, y_down=True):
    """The picture of ``background`` (PNG bytes) with ``frame``'s operations drawn over it, by RendererAgg.

    Parameters
    ----------
    background : bytes
        The page's background PNG, drawn at the canvas's top left.
    frame : dict
        The page's ``frame`` state: ``width``, ``height``, ``ops``, ``buffers``.
    dpi : float
        The figure's dots per inch: the frame's widths are pixels, Agg's points.
    y_down : bool
        False to read the canvas y as matplotlib's display y (y up): the
        mistake of a missing flip, for the tests to show that it is seen.

    Returns
    -------
    (H, W, 4) int array
        RGBA pixels.
    """
    # The canvas takes the frame's size (at least 1 x 1), the background drawn at its top left.
    H, W = max(frame["height"], 1), max(frame["width"], 1)
    renderer = RendererAgg(W, H, dpi)
    screen = np.asarray(renderer.buffer_rgba())
    screen[...] = 0  # a transparent canvas
    base = pixels(background).astype(np.uint8)[:H, :W]
    screen[: base.shape[0], : base.shape[1]] = base
    xy, codes = frame_points(frame)
    buffers = frame["buffers"]

    def display(part):
        start, count = part
        v = xy[start : start + count].copy()
        if y_down:
            v[:, 1] = H - v[:, 1]
        return v, codes[start : start + count]

    for op in frame["ops"]:
        if op["kind"] == "image":
            data = np.frombuffer(buffers[op["data"]], np.uint8).reshape(-1, op["width"], 4)
            rows = np.frombuffer(buffers[op["rows"]], np.int32)
            cols = np.frombuffer(buffers[op["cols"]], np.int32)
            x, y = op["at"]
            screen[y : y + len(rows), x : x + len(cols)] = data[rows][:, cols]
            continue
        gc = renderer.new_gc()
        gc.set_snap(False)  # the recorded points are where the page draws
        gc.set_linewidth(0)
        if "stroke" in op:
            gc.set_foreground(op["stroke"], isRGBA=True)
            gc.set_linewidth(op["lw"] * 72 / dpi)
            gc.set_capstyle(op["cap"])
            gc.set_joinstyle(op["join"])
            if "dash" in op:
                offset, dashes = op["dash"]
                gc.set_dashes(offset * 72 / dpi, [d * 72 / dpi for d in dashes])
        if "clip" in op:
            x, y, w, h = op["clip"]
            gc.set_clip_rectangle(Bbox([[x, H - y - h], [x + w, H - y]]) if y_down else Bbox([[x, y], [x + w, y + h]]))
        if "clip_path" in op:
            gc.set_clip_path(TransformedPath(_plain(*display(op["clip_path"])), IdentityTransform()))
        face = op.get("fill")
        if op["kind"] == "path":
            renderer.draw_path(gc, _plain(*display(op["path"])), IdentityTransform(), face)
        else:  # markers: the path relative to each position, y down
            start, count = op["path"]
            mark, mcodes = xy[start : start + count] * [1, -1], codes[start : start + count]
            for x, y in display(op["at"])[0]:
                renderer.draw_path(gc, _plain(mark + [x, y], mcodes), IdentityTransform(), face)
        gc.restore()
    return screen.astype(int)


def page_picture(explorer, **kwargs):
    """The picture an explorer's page view shows now (its ``LivePage`` state replayed)."""
    page = explorer._page
    return replay(bytes(page.background), page.frame, explorer.fig.dpi, **kwargs)


def near_miss(a, b, tol=16):
    """(H, W) bool: pixels of ``a`` whose colour is farther than ``tol`` (any channel) from ``b``'s at the same
    pixel and at each of its 8 neighbours, and those of ``b`` so far from ``a``'s.

    An edge drawn a fraction of a pixel elsewhere (snapping, antialiasing, a
    simplified curve) changes a pixel's colour to one its neighbour has; a
    missing, misplaced or miscoloured artist leaves colours found nowhere near.
    """
    a, b = np.asarray(a, int), np.asarray(b, int)

    def far(p, q):
        h, w = p.shape[:2]
        pad = np.pad(q, ((1, 1), (1, 1), (0, 0)), mode="edge")
        best = np.full((h, w), np.iinfo(int).max)
        for dy in range(3):
            for dx in range(3):
                best = np.minimum(best, np.abs(p - pad[dy : dy + h, dx : dx + w]).max(axis=-1))
        return best > tol

    return far(a, b) | far(b, a)
