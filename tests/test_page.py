"""Tests of the explorers' page view (camcourse/widgets/_page.py), in Python: no browser.

An explorer's page view gets a background (PNG of the figure without its
moving artists) and, on every update, a frame: the moving artists as
:class:`~camcourse.widgets._page._Recorder` recorded them (paths, markers,
index-mapped images). tests/page_replay.py draws a frame on matplotlib's own
Agg renderer, from the frame's description rather than from ``_page.js``;
the picture it gives is compared with the PNG view's picture of the same
state (``ex.live_png()``), for every explorer through the moves of
benchmarks/bench_widgets.py. The recorder's parts are checked on small
figures against Agg drawing them, and the payload against bounds that
sending pixels would break.
"""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import ipywidgets
import matplotlib
import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle
from matplotlib.path import Path as MplPath
from matplotlib.text import Text
from matplotlib.transforms import Bbox, IdentityTransform, TransformedBbox
from page_replay import frame_points, near_miss, page_picture, pixels, replay

from camcourse import widgets
from camcourse.widgets import _page
from camcourse.widgets._base import _encode_png

REPO = Path(__file__).resolve().parents[1]


def _bench_moves():
    """benchmarks/bench_widgets.py's MOVES (explorer name -> update() keywords, in slider steps)."""
    spec = importlib.util.spec_from_file_location("bench_widgets", REPO / "benchmarks" / "bench_widgets.py")
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    return bench.MOVES


MOVES = _bench_moves()
NAMES = list(MOVES)
assert len(NAMES) == 7 and all(hasattr(widgets, name) for name in NAMES)

# Differing pixels allowed between the replayed page and the PNG view, outside the boxes of moving
# texts: a pixel counts when no pixel of the other picture within one pixel of it has its colour
# (page_replay.near_miss, 16 levels). Measured over the moves (matplotlib 3.11): Aperture 18,
# Calibration 10, the others 0. What remains is Agg's: it clips a marker to one more pixel row
# and column than a path (markers at an axes' bottom or right edge). A missing artist, a wrong
# colour, a wrong flip, z-order or clip changes more (test_the_bound_sees_mistakes): the
# smallest moving artists, 3-D arrow tips, draw 30-60 pixels.
BOUND_PX = {"ApertureExplorer": 32, "CalibrationExplorer": 24}
BOUND_PX_ELSE = 8
# A moving text is drawn as glyph outlines in the page and from FreeType's hinted bitmaps by Agg:
# a third of its box differs (Aperture's "acceptable": 372 of 1168 pixels), but not its mean
# colour (at most 3.3 levels measured); a missing or recoloured text moves the mean by tens.
TEXT_LEVELS = 8


def _made(name, **params):
    ex = getattr(widgets, name)(**params)
    ex.widget  # noqa: B018
    assert isinstance(ex._page, _page._view_class()) and ex._view is None, "the page view is used"
    return ex


def _text_mask(ex, shape):
    """(H, W) bool: the boxes of the moving texts in the crop, a pixel wider on each side."""
    mask = np.zeros(shape[:2], bool)
    renderer = ex.fig.canvas.get_renderer()
    H = ex.fig.bbox.height
    rows, cols = ex.crop
    for artist in ex._live._order:
        if isinstance(artist, Text) and artist.get_visible() and artist.get_text():
            box = artist.get_window_extent(renderer)
            r0, r1 = int(np.floor(H - box.y1)) - rows.start - 1, int(np.ceil(H - box.y0)) - rows.start + 1
            c0, c1 = int(np.floor(box.x0)) - cols.start - 1, int(np.ceil(box.x1)) - cols.start + 1
            mask[max(r0, 0) : r1, max(c0, 0) : c1] = True
    return mask


def _misses(picture, truth, mask):
    """(pixels near-missed outside ``mask``, largest channel difference of the mean colour inside it)."""
    outside = int((near_miss(picture, truth) & ~mask).sum())
    inside = float(np.abs(picture[mask].mean(axis=0) - truth[mask].mean(axis=0)).max()) if mask.any() else 0.0
    return outside, inside


def _within(name, picture, truth, mask):
    """Whether the page's ``picture`` passes for the PNG view's ``truth`` (the bounds above)."""
    outside, inside = _misses(picture, truth, mask)
    return outside <= BOUND_PX.get(name, BOUND_PX_ELSE) and inside <= TEXT_LEVELS


# --------------------------------------------------------------------------------------
# The page's picture is the PNG view's, for every explorer and move
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", NAMES)
def test_page_picture_is_the_live_png(name):
    """After every move the replayed background and frame show the picture the PNG view sends.

    Both are drawn from the same state: the frame as the page draws it, the
    PNG by Agg (``ex.live_png()``). The background is sent again exactly when
    it was drawn again (a full render: a static key changed, or the page had
    to be sent a whole picture); it is then the one a fresh drawing of the
    fixed part gives, as a twin explorer that redraws it on every move shows.
    """
    ex = _made(name)
    twin = _made(name)
    kept = pixels(bytes(ex._page.background))  # the last background proper (not a whole picture)
    renders = ex._live.full_renders  # when the page got it
    after_whole, resent, worst = False, 0, (0, 0.0)
    for change in [{}] + MOVES[name]:
        sent = []
        ex._page.observe(lambda c: sent.append(c["new"]), names="background")
        if change:
            ex.update(**change)
            twin._live.invalidate()
            twin.update(**change)
        ex._page.unobserve_all("background")
        now = ex._live.full_renders  # before live_png(), which may draw the background again
        picture, truth = page_picture(ex), pixels(ex.live_png())
        frame = ex._page.frame
        rows, cols = ex.crop
        assert (frame["width"], frame["height"]) == (cols.stop - cols.start, rows.stop - rows.start), change
        assert picture.shape == truth.shape == (frame["height"], frame["width"], 4)
        outside, inside = _misses(picture, truth, _text_mask(ex, picture.shape))
        assert outside <= BOUND_PX.get(name, BOUND_PX_ELSE) and inside <= TEXT_LEVELS, (change, outside, inside)
        worst = max(worst, (outside, inside))
        # The background: sent when it was drawn again since the page got one (the live_png()
        # above may draw it, after a whole picture), or as a whole picture, and then only.
        whole = not frame["ops"]
        assert bool(sent) == (whole or now != renders), (change, len(sent))
        assert len(sent) <= 1, change
        if sent:
            renders = now
        if sent and not whole:
            # Sent because it changed (or because the page held a whole picture).
            new = pixels(sent[0])
            assert after_whole or new.shape != kept.shape or (new != kept).any(), change
            kept = new
        if sent:
            after_whole = whole
            resent += 1
        # The same as a fresh drawing of the fixed part, sent or kept.
        assert twin.crop == ex.crop, change
        if not whole:
            np.testing.assert_array_equal(kept, pixels(bytes(twin._page.background)), err_msg=str(change))
    print(f"{name}: worst {worst[0]} px outside texts, texts' mean colour within {worst[1]:.1f} levels; {resent} sent")


def test_a_static_key_change_sends_the_background_once():
    """A title set between moves (part of ``_static_key``) redraws the background: sent with the next frame, then not."""
    ex = _made("DistortionExplorer")
    sent = []
    ex._page.observe(lambda c: sent.append(c["new"]), names="background")
    ex.update(k1=0.2)
    assert sent == []
    ex.ax_grid.set_title("a new title")
    ex.update(k1=0.25)
    assert len(sent) == 1
    shown = pixels(sent[0])
    ex.update(k1=0.3)
    assert len(sent) == 1
    truth = pixels(ex.live_png())
    assert _within("DistortionExplorer", page_picture(ex), truth, _text_mask(ex, truth.shape))
    # The title is in that background: taking it away sends one without it.
    ex.ax_grid.set_title("")
    ex.update(k1=0.35)
    assert len(sent) == 2 and pixels(sent[1]).shape == shown.shape
    title = np.abs(pixels(sent[1]) - shown).max(axis=-1) > 16
    rows = np.flatnonzero(title.any(axis=1))
    top = ex.fig.bbox.height - ex.ax_grid.bbox.y1 - ex.crop[0].start  # the axes' top edge, in crop rows
    assert title.sum() > 100 and rows.max() < top and top - rows.min() < 30, "the title's band, above the axes"


def test_an_unsupported_state_sends_the_whole_picture_at_the_frame_size():
    """A state the page cannot draw (a blank, transparent pixel in the distorted board) goes as one picture.

    The frame is then empty but keeps the picture's size (the page sizes its
    canvas by the frame: a zero size would leave a 1 x 1 canvas), and the
    next drawable state sends the background again.
    """
    ex = _made("DistortionExplorer")
    for change, ops in (({"k1": -0.5}, False), ({"k1": -0.4}, False), ({"k1": 0.1}, True)):
        sent = []
        ex._page.observe(lambda c: sent.append(c["new"]), names="background")
        ex.update(**change)
        ex._page.unobserve_all("background")
        frame = ex._page.frame
        rows, cols = ex.crop
        assert (frame["width"], frame["height"]) == (cols.stop - cols.start, rows.stop - rows.start), change
        assert bool(frame["ops"]) == ops and len(sent) == 1, change
        truth = pixels(ex.live_png())
        assert pixels(sent[0]).shape == truth.shape
        assert _within("DistortionExplorer", page_picture(ex), truth, _text_mask(ex, truth.shape)), change
    board = widgets.DistortionExplorer(k1=-0.5).artists["board"].get_array()
    assert np.ma.getmask(board).any() or np.isnan(np.ma.getdata(board)).any(), "the state is one the page cannot draw"


# --------------------------------------------------------------------------------------
# The bound is one that mistakes break
# --------------------------------------------------------------------------------------


def _rotated_colours(frame):
    """Every stroke and fill colour with its channels rotated (r, g, b) -> (b, r, g)."""
    ops = []
    for op in frame["ops"]:
        op = dict(op)
        for key in ("stroke", "fill"):
            if key in op:
                r, g, b, *a = op[key]
                op[key] = [b, r, g, *a]
        ops.append(op)
    return {**frame, "ops": ops}


@pytest.mark.parametrize("name", NAMES)
def test_the_bound_sees_mistakes(name):
    """A frame with an op left out, the y flip missing, colours swapped, the order reversed or no clip fails the bound.

    Each op that draws more than twice the bound's worth of pixels (all but
    at most one per explorer, counted here: RotationExplorer's raw rotation
    vector, hidden under its canonical one below an angle of pi) breaks it when it is left out. The other mistakes are asserted
    where the figure shows them: the y flip wherever something is drawn as
    paths, colours where the paint is not grey, z-order where moving artists
    overlap (Aperture, Distortion, Calibration, Rotation), clip where an
    artist reaches beyond its axes (Aperture, Calibration, Sensor).
    """
    ex = _made(name)
    if name == "CalibrationExplorer":
        ex.update(noise=1.0)
    background, frame = bytes(ex._page.background), ex._page.frame
    truth = pixels(ex.live_png())
    mask = _text_mask(ex, truth.shape)
    picture = replay(background, frame)
    assert _within(name, picture, truth, mask)

    small = 0
    for i, op in enumerate(frame["ops"]):
        left_out = replay(background, {**frame, "ops": frame["ops"][:i] + frame["ops"][i + 1 :]})
        drawn = int(near_miss(left_out, picture).sum())
        if drawn > 2 * BOUND_PX.get(name, BOUND_PX_ELSE):
            assert not _within(name, left_out, truth, mask), (name, i, op["kind"], drawn)
        else:
            small += 1
    assert small <= 1, small

    paths = [op for op in frame["ops"] if op["kind"] != "image"]
    if paths:
        assert not _within(name, replay(background, frame, y_down=False), truth, mask), "y flip"
    if any(np.ptp(op.get("stroke", op.get("fill"))[:3]) > 0.1 for op in paths):
        assert not _within(name, replay(background, _rotated_colours(frame)), truth, mask), "colours"
    if name in ("ApertureExplorer", "DistortionExplorer", "CalibrationExplorer", "RotationExplorer"):
        assert not _within(name, replay(background, {**frame, "ops": frame["ops"][::-1]}), truth, mask), "z-order"
    if name in ("ApertureExplorer", "CalibrationExplorer", "SensorExplorer"):
        unclipped = [{k: v for k, v in op.items() if k != "clip"} for op in frame["ops"]]
        assert not _within(name, replay(background, {**frame, "ops": unclipped}), truth, mask), "clip"


# --------------------------------------------------------------------------------------
# The recorder on small figures, against Agg
# --------------------------------------------------------------------------------------


def _figure(size=(1.6, 1.2), dpi=100):
    """A figure whose one axes spans it, one data unit per pixel (y up), no axis drawn."""
    fig = Figure(figsize=size, dpi=dpi)
    FigureCanvasAgg(fig)
    ax = fig.add_axes((0, 0, 1, 1))
    ax.set_axis_off()
    ax.set_xlim(0, size[0] * dpi)
    ax.set_ylim(0, size[1] * dpi)  # one data unit per pixel, y up
    return fig, ax


def _recorded(fig, *artists, origin=(0, 0)):
    """The frame of ``artists`` as the recorder keeps them (the figure drawn first, for its renderer)."""
    fig.canvas.draw()
    recorder = _page._Recorder(fig.canvas.get_renderer(), origin)
    for artist in artists:
        artist.draw(recorder)
    W, H = fig.canvas.get_width_height()
    return recorder.frame(W - origin[1], H - origin[0])


def _agg_and_page(fig, *artists):
    """(Agg's drawing, the page's replayed frame) of ``artists`` over the rest of ``fig``; and the frame."""
    for a in artists:
        a.set_visible(False)
    fig.canvas.draw()
    background = _encode_png(np.asarray(fig.canvas.buffer_rgba()), drop_alpha=False)
    for a in artists:
        a.set_visible(True)
    frame = _recorded(fig, *artists)
    fig.canvas.draw()
    return np.asarray(fig.canvas.buffer_rgba()).astype(int), replay(background, frame, fig.dpi), frame


def _points(frame, op):
    xy, codes = frame_points(frame)
    start, count = op["path"]
    return xy[start : start + count], codes[start : start + count]


def test_recorder_dashed_line_in_pixels():
    """Dash lengths and width go in pixels: points * dpi / 72 (at 150 dpi), the dashes as matplotlib scales them."""
    fig, ax = _figure(dpi=150)
    (line,) = ax.plot([10, 200], [50, 120], lw=2.0, dashes=(3, 1.5), color="tab:red")
    (op,) = _recorded(fig, line)["ops"]
    scale = 150 / 72
    assert op["lw"] == pytest.approx(2.0 * scale)
    # Line2D scales a dash pattern by its width (lines.scale_dashes): (3, 1.5) points times 2.
    assert op["dash"][0] == pytest.approx(0.0) and op["dash"][1] == pytest.approx([6.0 * scale, 3.0 * scale])
    assert op["stroke"] == pytest.approx([*matplotlib.colors.to_rgb("tab:red"), 1.0])
    assert op["cap"] == "butt" and op["join"] == "round"  # lines.dash_capstyle, dash_joinstyle
    agg, page, _ = _agg_and_page(fig, line)
    assert near_miss(agg, page).sum() <= 4


def test_recorder_nan_gap_is_a_new_subpath():
    """A NaN splits a line: a second MOVETO, and no segment drawn across the gap."""
    fig, ax = _figure()
    (line,) = ax.plot([10, 40, np.nan, 100, 150], [20, 60, 80, 60, 20], lw=1.0)
    (op,) = _recorded(fig, line)["ops"]
    xy, codes = _points(_recorded(fig, line), op)
    assert codes.tolist() == [MplPath.MOVETO, MplPath.LINETO, MplPath.MOVETO, MplPath.LINETO]
    H = 120
    np.testing.assert_allclose(xy, [[10, H - 20], [40, H - 60], [100, H - 60], [150, H - 20]], atol=1e-4)
    agg, page, _ = _agg_and_page(fig, line)
    assert near_miss(agg, page).sum() == 0
    assert (page[H - 60, 41:99] == 255).all(), "nothing drawn across the gap"


@pytest.mark.parametrize("marker, rectilinear", [("o", False), ("+", True), ("s", True), ("x", False)])
def test_recorder_markers_one_path_whole_pixel_positions(marker, rectilinear):
    """A marker line is one marker path and its positions, at whole pixels' centres; drawn where Agg draws it.

    Agg puts each marker at the pixel its position rounds to: a rectilinear
    marker is snapped as a path is (its lines of an odd width on pixel
    centres), any other is centred on the pixel.
    """
    fig, ax = _figure()
    x, y = np.array([10.3, 40.7, 80.5, 120.2]), np.array([20.6, 90.2, 60.5, 30.8])
    (line,) = ax.plot(x, y, marker, ms=5, mew=1.0, color="k", ls="none")
    frame = _recorded(fig, line)
    (op,) = frame["ops"]
    assert op["kind"] == "markers"
    xy, _ = frame_points(frame)
    start, count = op["at"]
    assert count == 4
    np.testing.assert_array_equal(xy[start : start + count], np.floor(np.c_[x, 120 - y] + 0.5) + 0.5)
    mark, _ = _points(frame, op)
    centre = (mark.min(axis=0) + mark.max(axis=0)) / 2
    if rectilinear:  # about a pixel centre: lines of an odd width on pixel centres too
        np.testing.assert_array_equal(mark % 1, 0.0)
    else:
        np.testing.assert_allclose(centre, [0.0, 0.0], atol=1e-6)
    agg, page, _ = _agg_and_page(fig, line)
    assert (np.abs(agg - page).max(axis=-1) > 16).sum() == 0


def test_recorder_text_is_glyph_paths():
    """A text goes as its glyphs' outlines: curve or line codes, filled in the text's colour, no stroke."""
    fig, ax = _figure(size=(2.0, 0.8))
    text = ax.text(20, 30, "Sag", fontsize=14, color="tab:blue")
    frame = _recorded(fig, text)
    assert frame["ops"] and all(op["kind"] == "path" and "stroke" not in op for op in frame["ops"])
    for op in frame["ops"]:
        assert op["fill"] == pytest.approx([*matplotlib.colors.to_rgb("tab:blue"), 1.0])
        _, codes = _points(frame, op)
        assert codes[0] == MplPath.MOVETO and set(codes) <= {1, 2, 3, 4, 79}
        assert set(codes) & {MplPath.CURVE3, MplPath.CURVE4}, "DejaVu's glyphs are quadratic curves"
    agg, page, _ = _agg_and_page(fig, text)
    # Outlines against FreeType's hinted glyphs: the same ink, not the same pixels.
    x0, y0, x1, y1 = np.round(text.get_window_extent().extents).astype(int)
    box = np.s_[80 - y1 : 80 - y0, x0:x1]
    assert (agg[box][..., 0] < 128).sum() > 80
    assert np.abs(agg[box].mean(axis=(0, 1)) - page[box].mean(axis=(0, 1))).max() < TEXT_LEVELS
    assert (page[:, : x0 - 1] == 255).all() and (page[:, x1 + 1 :] == 255).all()


def _inked_box(fig):
    """[x0, y0, x1, y1] of the pixels Agg drew dark, in canvas pixels (y down, ends excluded)."""
    fig.canvas.draw()
    inked = np.asarray(fig.canvas.buffer_rgba())[..., 0] < 128
    rows, cols = np.flatnonzero(inked.any(axis=1)), np.flatnonzero(inked.any(axis=0))
    return [cols[0], rows[0], cols[-1] + 1, rows[-1] + 1]


def test_recorder_clip_rectangle_is_the_axes_box_flipped():
    """The clip box in canvas pixels (top left origin, at the crop) is the axes' box flipped, rounded as Agg rounds it."""
    fig = Figure(figsize=(2.0, 1.5), dpi=100)
    FigureCanvasAgg(fig)
    ax = fig.add_axes([0.123, 0.0975, 0.71, 0.6])  # edges at 24.6, 14.625, 166.6, 104.625 pixels
    ax.set_axis_off()
    big = ax.add_patch(Rectangle((-1, -1), 3, 3, color="k"))
    origin = (5, 7)  # the crop's top row and left column
    (op,) = _recorded(fig, big, origin=origin)["ops"]
    x0, y0, x1, y1 = ax.bbox.extents
    H = 150
    expected = [np.floor(x0 + 0.5), np.floor(H - y1 + 0.5), np.floor(x1 + 0.5), np.floor(H - y0 + 0.5)]
    x, y, w, h = op["clip"]
    assert [x + origin[1], y + origin[0], x + w + origin[1], y + h + origin[0]] == expected == [25, 45, 167, 135]
    assert _inked_box(fig) == expected, "Agg's own drawing of the clipped patch covers that box"


def test_recorder_clip_rectangle_rounds_halves_up_as_agg():
    """A clip box edge at a half pixel goes to the next pixel, as in Agg: half to even would put some a pixel short."""
    fig, ax = _figure(size=(2.0, 1.6))
    big = ax.add_patch(Rectangle((-1, -1), 3, 3, color="k", transform=ax.transAxes))
    big.set_clip_box(TransformedBbox(Bbox([[24.5, 15.5], [166.5, 105.5]]), IdentityTransform()))
    (op,) = _recorded(fig, big)["ops"]
    x, y, w, h = op["clip"]
    assert [x, y, x + w, y + h] == _inked_box(fig) == [25, 160 - 105.5 + 0.5, 167, 160 - 15.5 + 0.5]


def test_recorder_clip_path():
    """A clip path goes as a path of its own (canvas pixels) beside the clip box; the replay is Agg's drawing."""
    fig, ax = _figure()
    disc = matplotlib.patches.Circle((80, 60), 40, transform=ax.transData)
    (line,) = ax.plot([0, 160], [0, 120], lw=6, color="tab:green")
    line.set_clip_path(disc)
    frame = _recorded(fig, line)
    (op,) = frame["ops"]
    xy, codes = frame_points(frame)
    start, count = op["clip_path"]
    disc_box = MplPath(xy[start : start + count], codes[start : start + count]).get_extents()
    np.testing.assert_allclose(disc_box.extents, [40, 120 - 100, 120, 120 - 20], atol=1e-3)
    agg, page, _ = _agg_and_page(fig, line)
    assert near_miss(agg, page).sum() <= 4
    assert (page[60, 130:] == 255).all(), "clipped to the disc"


def test_recorder_alpha_forced_and_own():
    """A patch's face takes the artist's alpha when it is set (forced), else its colour's own."""
    fig, ax = _figure()
    forced = ax.add_patch(Rectangle((10, 10), 60, 50, facecolor=(0.1, 0.5, 0.9, 0.8), edgecolor="k", alpha=0.3))
    own = ax.add_patch(Rectangle((90, 10), 60, 50, facecolor=(0.9, 0.2, 0.1, 0.6), edgecolor="none"))
    ops = _recorded(fig, forced, own)["ops"]
    assert ops[0]["fill"] == pytest.approx([0.1, 0.5, 0.9, 0.3]) and ops[0]["stroke"][3] == pytest.approx(0.3)
    assert ops[1]["fill"] == pytest.approx([0.9, 0.2, 0.1, 0.6]) and "stroke" not in ops[1]
    agg, page, _ = _agg_and_page(fig, forced, own)
    assert (np.abs(agg - page).max(axis=-1) > 2).sum() == 0


@pytest.mark.parametrize("lw_px, offset", [(1, 0.5), (2, 0.0)])
def test_recorder_snaps_rectilinear_paths_as_agg(lw_px, offset):
    """A rectilinear line goes to pixel centres for an odd width (edges for an even one); a closed rectangle too.

    A closed path's CLOSEPOLY vertex is a placeholder, not a corner: the
    rectangle is rectilinear and snapped (as Agg snaps an axvspan band).
    """
    fig, ax = _figure()
    (line,) = ax.plot([10.3, 150.6], [40.3, 40.3], lw=lw_px * 72 / 100, color="k")
    box = ax.add_patch(Rectangle((20.3, 70.2), 50.6, 30.4, facecolor="tab:green", edgecolor="none", alpha=0.4))
    frame = _recorded(fig, line, box)
    xy, codes = _points(frame, frame["ops"][0])
    np.testing.assert_array_equal(
        xy,
        [
            [np.floor(10.3 + 0.5) + offset, np.floor(120 - 40.3 + 0.5) + offset],
            [np.floor(150.6 + 0.5) + offset, np.floor(120 - 40.3 + 0.5) + offset],
        ],
    )
    corners, codes = _points(frame, frame["ops"][1])
    assert codes.tolist() == [1, 2, 2, 2, 79]
    np.testing.assert_array_equal(corners[:4] % 1, 0.0)  # a fill: width 0, pixel edges
    agg, page, _ = _agg_and_page(fig, line, box)
    assert (np.abs(agg - page).max(axis=-1) > 16).sum() == 0
    if lw_px == 1:
        row = int(np.floor(120 - 40.3 + 0.5))
        assert (page[row, 12:150, 0] == 0).all() and (page[[row - 1, row + 1], 12:150, 0] == 255).all()


def test_recorder_simplifies_long_lines_as_agg():
    """A line of 128 points or more goes simplified as Agg draws it (its nearly collinear points dropped).

    Agg decides whether to snap a path from its own vertices (at most 1024),
    not from the simplified ones: a long rectilinear polyline is drawn
    unsnapped, however few points simplifying leaves of it.
    """
    fig, ax = _figure()
    t = np.linspace(0, 1, 400)
    (curve,) = ax.plot(10 + 140 * t, 60 + 40 * np.sin(2 * np.pi * t), lw=1.0, color="k")
    (op,) = _recorded(fig, curve)["ops"]
    simplified = curve.get_path().cleaned(transform=curve.get_transform(), simplify=True)
    assert op["path"][1] == len(simplified.vertices) - 1 < 100, "the STOP left out"
    agg, page, _ = _agg_and_page(fig, curve)
    assert (np.abs(agg - page).max(axis=-1) > 16).sum() == 0
    # 1200 points on two straight lines: simplified to a few, and not snapped.
    fig, ax = _figure()
    x = np.r_[np.linspace(10.3, 150.3, 600), np.full(600, 150.3)]
    y = np.r_[np.full(600, 40.3), np.linspace(40.3, 110.3, 600)]
    (corner,) = ax.plot(x, y, lw=1.0, color="k")
    frame = _recorded(fig, corner)
    xy, _ = _points(frame, frame["ops"][0])
    assert len(xy) < 10
    np.testing.assert_allclose(xy[0], [10.3, 120 - 40.3], atol=1e-4)
    agg, page, _ = _agg_and_page(fig, corner)
    assert (np.abs(agg - page).max(axis=-1) > 16).sum() == 0


def test_hatched_patch_is_unsupported_and_the_explorer_keeps_the_png_view():
    """A hatch cannot be replayed: the recorder raises _Unsupported and the explorer shows the PNG view, which still updates."""
    fig, ax = _figure()
    hatched = ax.add_patch(Rectangle((10, 10), 60, 50, hatch="//", facecolor="none"))
    with pytest.raises(_page._Unsupported, match="hatch"):
        _recorded(fig, hatched)
    ex = widgets.ApertureExplorer()
    ex.artists["band"].set_hatch("//")
    ex.widget  # noqa: B018
    assert ex._page is None and isinstance(ex._view, ipywidgets.Image)
    before = bytes(ex._view.value)
    drawn = ex.updates_drawn
    ex.update(f_number=11.0)
    assert ex.updates_drawn == drawn + 1 and bytes(ex._view.value) != before
    assert pixels(bytes(ex._view.value)).tolist() == pixels(ex.live_png()).tolist()


# --------------------------------------------------------------------------------------
# The payload stays small
# --------------------------------------------------------------------------------------

# Largest frame over the moves, measured (bytes of buffers / of JSON): Bayer 152664 / 286 (three
# images' data pixels and index maps), Aperture 69007 / 1872, Sensor 66385 / 744, Distortion
# 60927 / 720, Calibration 6246 / 1976, Rotation 4284 / 4035, Camera 1359 / 1831. The crops'
# RGBA pixels would be 420-1000 kB.
FRAME_BUFFERS_MAX = 300_000
FRAME_JSON_MAX = 50_000


@pytest.mark.parametrize("name", NAMES)
def test_frames_are_small(name):
    """Each frame's binary parts stay under 300 kB and its JSON under 50 kB: paths and data pixels, not screen pixels."""
    ex = _made(name)
    sizes = []
    for change in [{}] + MOVES[name]:
        if change:
            ex.update(**change)
        frame = ex._page.frame
        buffers = sum(len(b) for b in frame["buffers"])
        text = len(json.dumps({k: v for k, v in frame.items() if k != "buffers"}))
        sizes.append((buffers, text))
        assert buffers < FRAME_BUFFERS_MAX and text < FRAME_JSON_MAX, (change, buffers, text)
        screen = 4 * frame["width"] * frame["height"]
        assert buffers < screen or not frame["ops"], "no more than the crop's RGBA pixels"
    print(f"{name}: largest frame {max(b for b, _ in sizes)} bytes of buffers, {max(t for _, t in sizes)} of JSON")
