"""Tests of the explorers' page view (camcourse/widgets/_page.py), in Python: no browser.

An explorer's page view gets a background (PNG of the figure without its
moving artists) and, on every update, a frame: the moving artists as
:class:`~camcourse.widgets._page._Recorder` recorded them (paths, markers,
index-mapped images). tests/page_replay.py draws a frame on matplotlib's own
Agg renderer, from the frame's description rather than from ``_page.js``;
the picture it gives is compared with Agg's drawing of the same artists.
The recorder's parts are checked on small figures.
"""

from __future__ import annotations

import ipywidgets
import matplotlib
import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle
from matplotlib.path import Path as MplPath
from matplotlib.transforms import Bbox, IdentityTransform, TransformedBbox
from page_replay import frame_points, near_miss, pixels, replay

from camcourse import widgets
from camcourse.widgets import _page
from camcourse.widgets._base import _encode_png

TEXT_LEVELS = 8  # mean colour levels a text's box may differ by: outlines against hinted glyphs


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
