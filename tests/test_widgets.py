"""Headless tests of the explorers (camcourse.widgets), run under MPLBACKEND=Agg.

Each explorer is driven through update() and through its ipywidgets controls,
and the data drawn is compared with closed forms of the notes or with
independent implementations (scipy's Rotation, OpenCV's projectPoints,
colour_demosaicing), never with numbers produced by the code under test.

The live picture has two views: the page view (``ex._page``, a LivePage
whose background and frame tests/page_replay.py draws on Agg) and the PNG
view it falls back to (``ex._view``, an ipywidgets.Image; the ``view``
fixture forces it by making ``_page_state`` raise ``_Unsupported``). The
tests of what the live picture shows run on both.
"""

from __future__ import annotations

import html
import io
import os
import subprocess
import sys
from pathlib import Path

import ipywidgets
import numpy as np
import pytest
from matplotlib.figure import Figure
from page_replay import page_picture
from scipy.spatial.transform import Rotation

from camcourse import widgets
from camcourse.widgets import (
    ApertureExplorer,
    BayerExplorer,
    CalibrationExplorer,
    CameraExplorer,
    DistortionExplorer,
    RotationExplorer,
    SensorExplorer,
    _page,
)
from camcourse.widgets._base import Explorer

REPO = Path(__file__).resolve().parents[1]

# One move per control: (explorer class, update() keywords, control name, control value).
MOVES = {
    ApertureExplorer: [
        ({"f_number": 8.0}, "f_number", 8.0),
        ({"focus_distance": 3000.0}, "focus_distance", 3000.0),
        ({"focal_length": 85.0}, "focal_length", 85.0),
    ],
    DistortionExplorer: [({"k1": -0.3}, "k1", -0.3), ({"k2": 0.1}, "k2", 0.1), ({"crop": 2.0}, "crop", 2.0)],
    CameraExplorer: [
        ({"t": (10.0, -3.0, -12.0)}, "t3", -12.0),
        ({"s1": 900.0}, "s1", 900.0),
        ({"pi": (300.0, 240.0)}, "pi1", 300.0),
    ],
    RotationExplorer: [
        ({"angle": 2.5}, "angle", 2.5),
        ({"azimuth": -1.0}, "azimuth", -1.0),
        ({"elevation": 0.1}, "elevation", 0.1),
    ],
    CalibrationExplorer: [
        ({"noise": 1.5}, "noise", 1.5),
        ({"n_points": 40}, "n_points", 40),
        ({"target": "planar"}, "target", "planar"),
    ],
    SensorExplorer: [
        ({"exposure_time": 0.2}, "exposure_time", 0.2),
        ({"iso": 1600.0}, "iso", 1600),
        ({"f_number": 4.0}, "f_number", 4.0),
        ({"brightness": 3e7}, "brightness", 3e7),
    ],
    BayerExplorer: [
        ({"method": "malvar"}, "method", "malvar"),
        ({"zoom": 4}, "zoom", 4),
        ({"pattern": "GBRG"}, "pattern", "GBRG"),
    ],
}
ALL = list(MOVES)


def _artist_tree(fig):
    """Every artist of the figure (axes children and figure texts), as object ids."""
    ids = [id(t) for t in fig.texts]
    for ax in fig.axes:
        ids += [id(c) for c in ax.get_children()]
    return ids


def _png_of(explorer):
    view = explorer._view
    assert isinstance(view, ipywidgets.Image) and view.format == "png"
    return bytes(view.value)


def _no_page(self, level=None):
    raise _page._Unsupported("forced by the test: the PNG view")


@pytest.fixture(params=["page", "png"])
def view(request, monkeypatch):
    """Which live view the explorers made in the test use: the page view, or the PNG view it falls back to."""
    if request.param == "png":
        monkeypatch.setattr(Explorer, "_page_state", _no_page)
    return request.param


def _live_view(explorer, view):
    """The widget that shows the live picture, checked to be the kind ``view`` says."""
    if view == "page":
        assert explorer._view is None and isinstance(explorer._page, _page._view_class())
        return explorer._page
    assert explorer._page is None and isinstance(explorer._view, ipywidgets.Image)
    return explorer._view


def _readouts_shown(explorer):
    """The readouts' HTML the live view shows: the page view's own, or the HTML widget beside the picture."""
    if explorer._page is not None:
        assert explorer._readout_view is None, "the page view shows the readouts itself"
        return explorer._page.readout
    return explorer._readout_view.value


def _shown(explorer):
    """(H, W, 4) int pixels of the live picture the explorer's view shows now."""
    if explorer._page is not None:
        page = explorer._page
        assert bytes(page.background).startswith(b"\x89PNG")
        return page_picture(explorer)
    return _pixels(_png_of(explorer))


# --------------------------------------------------------------------------------------
# Every explorer
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("cls", ALL, ids=lambda c: c.__name__)
def test_in_place_updates_and_widget(cls, view):
    """Construct, build the widget, move every control two ways, check artists stay the same objects."""
    ex = cls()
    assert isinstance(ex.fig, Figure) and not widgets.ipympl_active()
    import matplotlib.pyplot as plt

    assert plt.get_fignums() == [], "on a non-ipympl backend the figure must not be a pyplot figure"
    ex.draw()
    artists = dict(ex.artists)
    tree = _artist_tree(ex.fig)
    w = ex.widget
    assert isinstance(w, ipywidgets.VBox) and ex.widget is w
    live = _live_view(ex, view)
    last = w.children[-1]
    assert last is live or (isinstance(last, ipywidgets.HBox) and last.children[0] is live)
    assert repr(w) == f"<widget of {ex!r}>" and len(repr(w)) < 300, "the text repr must not carry the picture"
    picture0 = _shown(ex)
    if view == "page":
        # The whole first picture, kept for readers without the page's JavaScript.
        still = _pixels(bytes(ex._page.still))
        assert still.shape == picture0.shape and _off(still, picture0) < 0.002
        assert ex._page.readout == ex.readout_html() and ex._page.readout_beside == ex._readouts_beside
    # A twin driven only through its controls must end in the same state.
    twin = cls()
    twin.widget  # noqa: B018
    for change, control, value in MOVES[cls]:
        assert ex.update(**change) is ex
        twin._controls[control].value = value
        for key, expected in ex.params.items():
            got = twin.params[key]
            assert np.array_equal(np.asarray(got), np.asarray(expected)), (cls.__name__, control, key)
    ex.draw()
    assert {k: id(v) for k, v in ex.artists.items()} == {k: id(v) for k, v in artists.items()}
    assert _artist_tree(ex.fig) == tree, "an update added or replaced artists"
    assert _live_view(ex, view) is live, "the view is made once"
    assert not np.array_equal(_shown(ex), picture0), "the figure shown in the Output did not change"


@pytest.mark.parametrize("cls", ALL, ids=lambda c: c.__name__)
def test_update_syncs_controls_without_loop(cls):
    ex = cls()
    ex.widget  # noqa: B018
    change, control, value = MOVES[cls][0]
    ex.update(**change)
    assert ex._controls[control].value == value


@pytest.mark.parametrize("live_view", ["page", "picture"])
def test_live_view_setting(live_view):
    """``live_view`` picks the view: "page" (the page view), "picture" (the PNG view, on Agg); anything else fails."""
    ex = DistortionExplorer()
    ex.live_view = live_view  # read when the explorer is made (its figure) and when its widget is
    ex.widget  # noqa: B018
    _live_view(ex, "page" if live_view == "page" else "png")
    drawn = ex.updates_drawn
    ex._controls["k1"].value = -0.2
    assert ex.updates_drawn == drawn + 1
    assert _off(_shown(ex), _full_drawing(DistortionExplorer, ex.params, readouts=False)[ex.crop]) < 0.002
    bad = DistortionExplorer()
    bad.live_view = "canvas"
    with pytest.raises(ValueError, match="live_view must be 'page' or 'picture', got 'canvas'"):
        bad.widget  # noqa: B018


def test_slider_drives_update():
    """Setting a slider's value runs the same update as update()."""
    ex = ApertureExplorer()
    ex.widget  # noqa: B018
    near0, far0 = ex.values["dof_near"], ex.values["dof_far"]
    ex._controls["f_number"].value = 11.0
    assert ex.params["f_number"] == pytest.approx(11.0)
    assert ex.values["dof_near"] < near0 and ex.values["dof_far"] > far0


def _pixels(png):
    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(png)).convert("RGBA"), dtype=int)


def _full_drawing(cls, params, readouts=True):
    """An independent full drawing (a fresh explorer, plain canvas.draw()) at ``params``.

    ``readouts=False``: without the figure texts that are among the explorer's
    artists (the numbers the live view shows as HTML instead).
    """
    ref = cls(**params)
    if not readouts:
        for text in ref.fig.texts:
            if any(text is a for a in ref.artists.values()):
                text.set_visible(False)
    ref.fig.canvas.draw()
    return np.asarray(ref.fig.canvas.buffer_rgba(), dtype=int)


def _off(a, b):
    """Fraction of pixels that differ visibly (by more than 16 levels in some channel)."""
    return float((np.abs(a - b).max(axis=-1) > 16).mean())


@pytest.mark.parametrize("cls", ALL, ids=lambda c: c.__name__)
def test_live_picture_is_the_full_drawing_of_the_current_settings(cls, view):
    """After every control move the picture sent equals a fresh explorer's full drawing at the new settings.

    The live picture is redrawn from a kept background; a fixed artist missed,
    drawn twice or out of order would show here. It leaves out the readouts
    (shown as HTML, which must hold their texts) and is cropped to what the
    figure draws besides them: outside the crop the drawing is blank.
    On the page view the picture is its background and frame replayed
    (tests/page_replay.py): the moving artists recorded as paths, markers
    and images, drawn over the fixed part.
    """
    ex = cls()
    ex.widget  # noqa: B018
    _live_view(ex, view)
    previous = _full_drawing(cls, ex.params, readouts=False)
    for _, control, value in MOVES[cls]:
        drawn = ex.updates_drawn
        ex._controls[control].value = value
        assert ex.updates_drawn == drawn + 1
        live = _shown(ex)
        now = _full_drawing(cls, ex.params, readouts=False)
        w, h = (ex.fig.get_size_inches() * ex.fig.dpi).round().astype(int)
        assert now.shape == (h, w, 4)
        outside = np.ones((h, w), bool)
        outside[ex.crop] = False
        assert (now[outside] == 255).all(), f"{control}: the crop cuts off part of the drawing"
        assert live.shape == now[ex.crop].shape
        assert _off(live, now[ex.crop]) < 0.002, (control, _off(live, now[ex.crop]))
        shown = _readouts_shown(ex)
        for text in ex.fig.texts:
            if any(text is a for a in ex.artists.values()):
                assert html.escape(text.get_text()) in shown, (control, text.get_text())
        if _off(previous, now) > 0.01:  # a move that changes the picture: the live one must follow
            assert _off(live, previous[ex.crop]) > 0.01, control
        previous = now


def test_moves_during_an_update_are_coalesced_to_the_latest(view):
    """While an update runs, further control moves are merged: the next update draws only the latest values."""
    ex = CameraExplorer()
    ex.widget  # noqa: B018
    _live_view(ex, view)
    seen = []
    compute = ex._compute

    def slow_compute():
        seen.append((float(ex.params["rotvec"][0]), float(ex.params["t"][2])))
        if len(seen) == 1:  # the user keeps dragging while the first update is in flight
            for r in (0.1, 0.2, 0.3):
                ex._controls["r1"].value = r
            ex._controls["t3"].value = -11.0
            assert ex._controls["r1"].value == 0.3, "the slider must stay where the user left it"
        compute()

    ex._compute = slow_compute
    drawn = ex.updates_drawn
    ex._controls["r1"].value = 0.05
    assert seen == [(0.05, -10.0), (0.3, -11.0)], "intermediate values must be dropped, the latest drawn next"
    assert ex.updates_drawn == drawn + 2
    assert ex._controls["r1"].value == pytest.approx(0.3) and ex._controls["t3"].value == pytest.approx(-11.0)
    np.testing.assert_allclose(ex.params["rotvec"][0], 0.3)
    np.testing.assert_allclose(ex.params["t"], (10.0, -3.0, -11.0))
    assert _off(_shown(ex), _full_drawing(CameraExplorer, ex.params, readouts=False)[ex.crop]) < 0.002


def test_a_failed_update_leaves_the_coalescing_ready():
    ex = ApertureExplorer(focal_length=100.0, focus_distance=3000.0)
    ex.widget  # noqa: B018
    with pytest.raises(ValueError, match="focus_distance must exceed focal_length"):
        ex._on_control("focus_distance", 100.0)
    assert not ex._busy and ex._pending == {}
    ex._controls["f_number"].value = 11.0
    assert ex.params["f_number"] == pytest.approx(11.0)


@pytest.mark.parametrize("alpha", [255, 90])
def test_png_encoder_round_trips_through_pillow(alpha):
    """The live pictures' own PNG writer: Pillow reads back the same pixels (RGB when opaque, unless asked to keep the alpha)."""
    from PIL import Image

    rng = np.random.default_rng(3)
    rgba = rng.integers(0, 256, (37, 53, 4), dtype=np.uint8)
    rgba[:20, :30] = (255, 255, 255, 255)  # flat areas, as in a figure
    rgba[..., 3] = 255
    rgba[5, 7, 3] = alpha
    for level in (0, 1, 6):
        for drop_alpha in (False, True):
            img = Image.open(io.BytesIO(widgets._encode_png(rgba, level, drop_alpha=drop_alpha)))
            assert img.mode == ("RGB" if alpha == 255 and drop_alpha else "RGBA")
            np.testing.assert_array_equal(np.asarray(img.convert("RGBA")), rgba)
    with pytest.raises(ValueError, match=r"pixels must be an \(H, W, 4\) uint8 array"):
        widgets._encode_png(rgba[..., :3])


IMAGES = [ApertureExplorer, DistortionExplorer, SensorExplorer, BayerExplorer]


def _mapped(live, image):
    """Whether the live frame copies ``image`` by an index map (at some placement)."""
    return any(place[0] == id(image) and index is not None for place, index in live._maps.items())


@pytest.mark.parametrize("cls", IMAGES, ids=lambda c: c.__name__)
def test_live_images_are_copied_pixel_for_pixel(cls, view):
    """The live frame copies its images by index maps: the same pixels as matplotlib drawing them, after every move.

    The reference is the PNG view with matplotlib drawing every image. The
    PNG view copies them into the Agg buffer; the page view sends each as its
    data pixels and index map (an "image" op), which the page gathers into
    the box at the op's ``at``: within those boxes its picture is the
    reference's, pixel for pixel.
    """
    from matplotlib.image import AxesImage

    ex = cls()
    ex.widget  # noqa: B018
    _live_view(ex, view)
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(Explorer, "_page_state", _no_page)
        ref = cls()
        ref.widget  # noqa: B018
    ref._live._blit_image = lambda artist, renderer: False  # matplotlib draws every image
    compared = 0
    for change, _, _ in MOVES[cls] + MOVES[cls][::-1]:
        ex.update(**change)
        ref.update(**change)
        if view == "png":
            np.testing.assert_array_equal(
                np.asarray(ex.fig.canvas.buffer_rgba()), np.asarray(ref.fig.canvas.buffer_rgba())
            )
            continue
        frame = ex._page.frame
        boxes = [op for op in frame["ops"] if op["kind"] == "image"]
        if not boxes:  # an image the page cannot copy (one with blank, transparent pixels): the whole picture
            assert frame["ops"] == [], change
        assert ex.crop == ref.crop
        shown, truth = _shown(ex), _pixels(_png_of(ref))
        for op in boxes:
            x, y = op["at"]
            h, w = (len(frame["buffers"][op[k]]) // 4 for k in ("rows", "cols"))
            np.testing.assert_array_equal(shown[y : y + h, x : x + w], truth[y : y + h, x : x + w], err_msg=str(change))
            compared += h * w
    assert view == "png" or compared > 0
    images = [a for a in ex.artists.values() if isinstance(a, AxesImage)]
    assert images and all(_mapped(ex._live, a) for a in images), "each image copied by its map"


@pytest.mark.parametrize("origin", ["upper", "lower"])
def test_live_frame_image_maps_against_matplotlib(origin):
    """Index maps of images placed at fractional extents, either origin; the cases that must fall back to drawing."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    from camcourse.widgets._base import _LiveFrame

    rng = np.random.default_rng(2)
    fig = Figure(figsize=(3.1, 2.3), dpi=77)
    FigureCanvasAgg(fig)
    ax = fig.add_axes([0.07, 0.11, 0.8, 0.77])
    ax.set_xlim(-0.3, 9.6)
    ax.set_ylim(-1.2, 7.3)
    nearest = {"interpolation": "nearest", "interpolation_stage": "data", "origin": origin}
    grey = ax.imshow(rng.random((7, 9)), cmap="viridis", vmin=0.1, vmax=0.9, extent=(0.2, 8.7, 0.4, 6.1), **nearest)
    colour = ax.imshow(rng.integers(0, 256, (5, 4, 4), dtype=np.uint8), extent=(6.3, 9.1, -0.9, 2.2), **nearest)
    colour.get_array()[..., 3] = 255
    smooth = ax.imshow(rng.random((4, 4)), interpolation="bilinear", extent=(0.5, 2.5, 4.5, 7.0))
    (line,) = ax.plot([0, 9], [0, 7], lw=3)
    live = _LiveFrame(fig, [grey, colour, smooth, line])
    for step in range(3):
        grey.set_data(rng.random((7, 9)) * 1.2 - 0.1)  # under and over the norm too
        live.render()
        frame = np.asarray(fig.canvas.buffer_rgba()).copy()
        fig.canvas.draw()
        np.testing.assert_array_equal(frame, np.asarray(fig.canvas.buffer_rgba()), err_msg=f"step {step}")
    assert _mapped(live, grey) and _mapped(live, colour)
    assert not any(place[0] == id(smooth) for place in live._maps), "a resampled image is drawn by matplotlib"
    # A transparent pixel: drawn by matplotlib, still the same picture.
    data = colour.get_array().copy()
    data[1, 1, 3] = 0
    colour.set_data(data)
    live.render()
    frame = np.asarray(fig.canvas.buffer_rgba()).copy()
    fig.canvas.draw()
    np.testing.assert_array_equal(frame, np.asarray(fig.canvas.buffer_rgba()))


def test_static_figure_is_complete_after_live_updates(view):
    """``explorer.fig`` shown on its own (the notebooks' static copy) is a full drawing with every artist."""
    ex = SensorExplorer()
    ex.widget  # noqa: B018
    _live_view(ex, view)
    ex._controls["iso"].value = 3200
    saved = _pixels(widgets._png(ex.fig))
    assert _off(saved, _full_drawing(SensorExplorer, ex.params)) == 0.0
    assert all(a.get_visible() for a in ex.artists.values())


@pytest.mark.parametrize(
    "cls, bad, match",
    [
        (ApertureExplorer, {"aperture": 2}, "ApertureExplorer has no parameter 'aperture'"),
        (ApertureExplorer, {"f_number": 0.5}, r"f_number must be in \[1, 64\], got 0.5"),
        (ApertureExplorer, {"focal_length": 100.0, "focus_distance": 100.0}, "focus_distance must exceed focal_length"),
        (DistortionExplorer, {"k1": float("nan")}, "k1 must be finite"),
        (DistortionExplorer, {"crop": 0.5}, r"crop must be in \[1, 10\]"),
        (DistortionExplorer, {"resolution": (1, 1)}, "resolution at least"),
        (CameraExplorer, {"rotvec": (1.0, 2.0)}, r"rotvec must have shape \(3,\)"),
        (CameraExplorer, {"s1": -5.0}, r"s1 must be in \(0, 10000\]"),
        (RotationExplorer, {"angle": 7.0}, r"angle must be in \[0, 6.28319\]"),
        (CalibrationExplorer, {"target": "cube"}, "target must be one of '3-D', 'planar', got 'cube'"),
        (CalibrationExplorer, {"n_points": 5}, r"n_points must be an integer in \[6, 108\], got 5"),
        (CalibrationExplorer, {"n_points": 7.5}, r"n_points must be an integer"),
        (SensorExplorer, {"exposure_time": 0.0}, r"exposure_time must be in \(0, 60\]"),
        (BayerExplorer, {"method": "nearest"}, "method must be one of 'bilinear', 'malvar'"),
        (BayerExplorer, {"pattern": "RGBG"}, "pattern must be one of"),
    ],
)
def test_bad_input(cls, bad, match):
    with pytest.raises(ValueError, match=match):
        cls(**bad)
    ex = cls()
    before = dict(ex.params)
    with pytest.raises(ValueError, match=match):
        ex.update(**bad)
    assert ex.params.keys() == before.keys()
    for k in before:
        assert np.array_equal(np.asarray(ex.params[k]), np.asarray(before[k])), "failed update changed state"


def _run_under_ipympl(code):
    """Run ``code`` in a fresh Python with ipympl's backend; it must print exactly 'ok'."""
    env = dict(os.environ, MPLBACKEND="module://ipympl.backend_nbagg")
    run = subprocess.run([sys.executable, "-c", code], cwd=REPO, env=env, capture_output=True, text=True, timeout=60)
    assert run.returncode == 0 and run.stdout.strip() == "ok", run.stderr[-2000:]


def test_ipympl_backend_draws_in_the_page_too():
    """Under %matplotlib widget the page view is used as well, on a plain Agg figure: a slider move sends one frame.

    No pyplot figure and no ipympl canvas are made; a figure the page cannot
    draw falls back to the PNG view, as on Agg.
    """
    code = (
        "import sys, html, ipywidgets, numpy as np, matplotlib.pyplot as plt\n"
        "sys.path.insert(0, 'tests')\n"
        "from page_replay import page_picture\n"
        "from camcourse import widgets as w\n"
        "from camcourse.widgets import _base, _page\n"
        "assert w.ipympl_active()\n"
        "ex = w.DistortionExplorer()\n"
        "assert not isinstance(ex.fig.canvas, ipywidgets.DOMWidget) and plt.get_fignums() == []\n"
        "box = ex.widget\n"
        "assert box.children[-1] is ex._page and ex._view is None\n"
        "frames = []\n"
        "ex._page.observe(lambda change: frames.append(change['new']), names='frame')\n"
        "ex._controls['k1'].value = -0.3\n"
        "assert ex.values['kind'] == 'barrel' and len(frames) == 1, len(frames)\n"
        "assert ex._readout_view is None and html.escape(ex.artists['label'].get_text()) in ex._page.readout\n"
        "ref = w.DistortionExplorer(k1=-0.3)\n"
        "ref.artists['label'].set_visible(False)  # shown as HTML by the page\n"
        "ref.fig.canvas.draw()\n"
        "full = np.asarray(ref.fig.canvas.buffer_rgba())[ex.crop]\n"
        "off = (np.abs(page_picture(ex) - full).max(axis=-1) > 16).mean()\n"
        "assert off < 0.002, off\n"
        "def no_page(self, level=None):\n"
        "    raise _page._Unsupported('forced by the test: the PNG view')\n"
        "_base.Explorer._page_state = no_page\n"
        "png = w.DistortionExplorer()\n"
        "png.widget\n"
        "assert png._page is None and isinstance(png._view, ipywidgets.Image) and bytes(png._view.value).startswith(b'\\x89PNG')\n"
        "ex.close()\n"
        "print('ok')\n"
    )
    _run_under_ipympl(code)


def test_ipympl_backend_uses_the_canvas_widget():
    """Under %matplotlib widget with ``live_view = "picture"`` the layout holds fig.canvas; a slider move pushes the new pixels at once."""
    code = (
        "import ipywidgets, numpy as np, matplotlib.pyplot as plt\n"
        "from camcourse import widgets as w\n"
        "assert w.ipympl_active()\n"
        "w.DistortionExplorer.live_view = 'picture'\n"
        "ex = w.DistortionExplorer()\n"
        "assert isinstance(ex.fig.canvas, ipywidgets.DOMWidget)\n"
        "box = ex.widget\n"
        "assert box.children[-1] is ex.fig.canvas and ex._view is None and ex._page is None\n"
        "sent, idle = [], []\n"
        "ex.fig.canvas.blit = lambda bbox=None: sent.append(np.asarray(ex.fig.canvas.buffer_rgba()).copy())\n"
        "ex.fig.canvas.draw_idle = lambda: idle.append(1)\n"
        "ex._controls['k2'].value = 0.05\n"
        "assert not sent and not ex.fig.canvas._data_url, 'no view yet: nothing to push'\n"
        "ex.fig.canvas.syncing_data_url = False  # what the view's 'initialized' message does\n"
        "ex._controls['k2'].value = 0.0\n"
        "sent.clear()\n"
        "ex._controls['k1'].value = -0.3\n"
        "assert ex.values['kind'] == 'barrel' and len(sent) == 1 and idle == [], (len(sent), idle)\n"
        "ref = w.DistortionExplorer(k1=-0.3)\n"
        "ref.artists['label'].set_visible(False)  # shown as HTML beside the canvas\n"
        "import html\n"
        "assert html.escape(ex.artists['label'].get_text()) in ex._readout_view.value\n"
        "ref.fig.canvas.draw()\n"
        "full = np.asarray(ref.fig.canvas.buffer_rgba())\n"
        "off = (np.abs(sent[0].astype(int) - full).max(axis=-1) > 16).mean()\n"
        "assert off < 0.002, off\n"
        "# ipympl's pushed picture (own encoder): the whole one, also after an update (issue 15)\n"
        "from PIL import Image\n"
        "import io\n"
        "c = ex.fig.canvas\n"
        "c._png_is_old, c._force_full = True, True\n"
        "full0 = np.asarray(Image.open(io.BytesIO(c.get_diff_image())).convert('RGBA'))\n"
        "assert (full0 == np.asarray(c.buffer_rgba())).all()\n"
        "ex.update(k1=0.25)\n"
        "c._png_is_old = True\n"
        "full1 = np.asarray(Image.open(io.BytesIO(c.get_diff_image())).convert('RGBA'))\n"
        "assert (full1 == np.asarray(c.buffer_rgba())).all() and c._current_image_mode == 'full'\n"
        "assert plt.fignum_exists(ex.fig.number)\n"
        "ex.close()\n"
        "assert not plt.fignum_exists(ex.fig.number)\n"
        "print('ok')\n"
    )
    _run_under_ipympl(code)


# --------------------------------------------------------------------------------------
# ApertureExplorer (§1.1)
# --------------------------------------------------------------------------------------


def _dof_closed_form(f, n, s, c):
    """Thin-lens depth of field from the hyperfocal distance H = f^2/(n c) + f (independent)."""
    H = f * f / (n * c) + f
    near = s * (H - f) / (H + s - 2 * f)
    far = s * (H - f) / (H - s) if s < H else np.inf
    return near, far


def test_aperture_band_and_numbers_follow_the_thin_lens():
    ex = ApertureExplorer(f_number=4.0, focus_distance=2000.0, focal_length=50.0)
    widths = []
    for n in (2.0, 4.0, 8.0, 16.0):
        ex.update(f_number=n)
        band = ex.artists["band"]
        x0, x1 = band.get_x(), band.get_x() + band.get_width()
        near, far = _dof_closed_form(50.0, n, 2000.0, 0.03)
        assert x0 == pytest.approx(near / 1000, rel=1e-12) and x1 == pytest.approx(far / 1000, rel=1e-12)
        widths.append(x1 - x0)
        assert ex.values["aperture_diameter"] == pytest.approx(50.0 / n)
        assert ex.values["exposure_ratio"] == pytest.approx((n / 4.2) ** 2)
    assert np.all(np.diff(widths) > 0), f"a larger f-number must widen the band, got {widths}"
    # The notes' pair: f/29 needs (29 / 4.2)^2, about 48 times the exposure of f/4.2.
    assert ex.update(f_number=29.0).values["exposure_ratio"] == pytest.approx(47.68, abs=0.01)


def test_aperture_curve_is_the_blur_circle():
    ex = ApertureExplorer(f_number=2.8, focus_distance=1500.0, focal_length=35.0)
    d_m, c = ex.artists["curve"].get_data()
    d = np.asarray(d_m) * 1000
    expected = 35.0**2 * np.abs(d - 1500.0) / (2.8 * d * (1500.0 - 35.0))
    np.testing.assert_allclose(c, expected, rtol=1e-12)
    assert ex.artists["focus_line"].get_xdata()[0] == pytest.approx(1.5)


def test_aperture_far_limit_infinite_beyond_hyperfocal():
    ex = ApertureExplorer(f_number=16.0, focal_length=18.0, focus_distance=5000.0)
    H = 18.0**2 / (16 * 0.03) + 18.0
    assert 5000.0 > H and np.isinf(ex.values["dof_far"])
    band = ex.artists["band"]
    assert band.get_x() + band.get_width() >= ex.ax_curve.get_xlim()[1]


def test_aperture_stopping_down_sharpens_the_scene():
    ex = ApertureExplorer(f_number=1.4)
    blur = []
    for n in (1.4, 4.0, 16.0):
        img = ex.update(f_number=n).values["image"]
        blur.append(float(np.mean(np.abs(np.asarray(img) - ex.scene))))
    assert blur[0] > blur[1] > blur[2]
    # The focused book (the striped one, where the default focus lies) stays sharp at every aperture.
    focus = ex.layer_depths[ex.focus_book]
    assert focus == pytest.approx(ex.params["focus_distance"], rel=0.01)
    at_focus = ex.depth == focus
    np.testing.assert_allclose(np.asarray(ex.values["image"])[at_focus][:10], ex.scene[at_focus][:10], atol=0.35)


def test_aperture_image_is_blur_by_depth_of_the_capped_depths():
    """The picture is blur_by_depth of the scene, every depth clipped to where the blur reaches 32 pixels."""
    from camcourse import optics

    ex = ApertureExplorer()
    for change in (
        {"f_number": 1.4},
        {"f_number": 4.0},
        {"focal_length": 135.0, "focus_distance": 300.0},
        {"f_number": 32.0},
    ):
        p = ex.update(**change).params
        f, n, s = p["focal_length"], p["f_number"], p["focus_distance"]
        pitch = p["sensor_width"] / ex.scene.shape[1]
        near, far = optics.depth_of_field(f, n, s, 32 * pitch)
        expected = optics.blur_by_depth(ex.scene, np.clip(ex.depth, near, far), f, n, s, pitch)
        np.testing.assert_allclose(ex.values["image"], expected, rtol=0, atol=1e-12)


def test_aperture_extreme_settings_stay_finite():
    ex = ApertureExplorer().update(focal_length=135.0, f_number=1.4, focus_distance=300.0)
    assert np.all(np.isfinite(ex.values["image"]))
    assert ex.values["layer_blur_px"].max() > 100  # reported honestly, drawn capped


# --------------------------------------------------------------------------------------
# DistortionExplorer (§1.2, §2.1)
# --------------------------------------------------------------------------------------


def test_distortion_kind_and_displacement_grow_with_k1():
    ex = DistortionExplorer(k1=0.0, k2=0.0)
    assert ex.values["kind"] == "none" and ex.values["max_displacement"] == 0
    shifts = []
    for k1 in (0.05, 0.1, 0.2, 0.4):
        ex.update(k1=k1)
        assert ex.values["kind"] == "pincushion"
        assert "pincushion" in ex.artists["label"].get_text()
        shifts.append(ex.values["max_displacement"])
        r_c = np.hypot(0.6, 0.4)
        assert shifts[-1] == pytest.approx(k1 * r_c**3 * 600 / 1.2, rel=1e-12)  # k1 r^3 s at the corner
    assert np.all(np.diff(shifts) > 0)
    assert ex.update(k1=-0.2).values["kind"] == "barrel"
    # delta(r) - 1 = r^2 (0.3 - 0.9 r^2) changes sign at r = 0.577, inside the corner radius 0.721.
    assert ex.update(k1=0.3, k2=-0.9).values["kind"] == "mixed"


def test_distortion_smaller_sensor_less_displacement():
    """The notes' remedy: a sensor c times smaller sees c^2 times smaller pixel displacement (k2 = 0)."""
    ex = DistortionExplorer(k1=0.2, k2=0.0)
    full = ex.values["max_displacement"]
    half_inch = 23.6 / 6.4
    assert ex.update(crop=half_inch).values["max_displacement"] == pytest.approx(full / half_inch**2, rel=1e-9)


def test_distortion_grid_is_d_of_the_reference_grid():
    ex = DistortionExplorer(k1=0.25, k2=-0.05, crop=1.3)
    s, pi = ex.values["s"], ex.values["pi"]
    ref = np.c_[ex.artists["reference"].get_data()]
    got = np.c_[ex.artists["grid"].get_data()]
    ok = np.isfinite(ref[:, 0])
    x = (ref[ok] - pi) / s
    r2 = (x**2).sum(1, keepdims=True)
    np.testing.assert_allclose(got[ok], x * (1 + 0.25 * r2 - 0.05 * r2**2) * s + pi, rtol=1e-12)
    assert np.all(np.isnan(got[~ok]))


def test_distortion_board_without_distortion_is_a_plain_checkerboard():
    ex = DistortionExplorer(k1=0.0, k2=0.0)
    board = np.asarray(ex.artists["board"].get_array())
    rows, cols = board.shape
    # Pixel centres in units of the cell: 12 x 8 cells across the sensor.
    u = ((np.arange(cols) + 0.5) / cols * 12).astype(int)  # no pixel centre on a cell edge
    v = ((np.arange(rows) + 0.5) / rows * 8).astype(int)
    expected = np.where((u[None, :] + v[:, None]) % 2 == 0, 0.9, 0.1)
    np.testing.assert_array_equal(board, expected)
    # Pincushion moves the board's corners away from the frame's corners: the board changes.
    assert not np.array_equal(np.asarray(ex.update(k1=0.4).artists["board"].get_array()), expected)


def test_distortion_fold_over_leaves_blank_pixels():
    ex = DistortionExplorer(k1=-0.5, k2=-0.3)
    # r delta(r) turns over where 1 - 1.5 r^2 - 1.5 r^4 = 0; no image point lies beyond its value there.
    r2 = (-1.5 + np.sqrt(1.5**2 + 4 * 1.5)) / 3
    rho_lim = np.sqrt(r2) * (1 - 0.5 * r2 - 0.3 * r2**2)
    rows, cols = ex._IMAGE
    u = ((np.arange(cols) + 0.5) / cols * 2 - 1) * 0.6
    v = ((np.arange(rows) + 0.5) / rows * 2 - 1) * 0.4
    outside = np.hypot(u[None, :], v[:, None]) >= rho_lim
    board = np.asarray(ex.artists["board"].get_array())
    np.testing.assert_array_equal(np.isnan(board), outside)
    assert ex.values["blank_fraction"] == pytest.approx(outside.mean()) and outside.any()
    assert ex.update(crop=2.0).values["blank_fraction"] == 0


# --------------------------------------------------------------------------------------
# CameraExplorer (§2)
# --------------------------------------------------------------------------------------


def test_camera_image_matches_opencv():
    cv2 = pytest.importorskip("cv2")
    ex = CameraExplorer().update(rotvec=(0.5, 0.7, 0.1), t=(9.0, -2.0, -11.0), s1=650.0, s2=620.0, pi=(310.0, 250.0))
    W = ex._TARGET
    R = Rotation.from_rotvec([0.5, 0.7, 0.1]).as_matrix()
    tvec = -R @ np.array([9.0, -2.0, -11.0])
    K = np.array([[650.0, 0, 310.0], [0, 620.0, 250.0], [0, 0, 1]])
    ref, _ = cv2.projectPoints(W, np.array([0.5, 0.7, 0.1]), tvec, K, np.zeros(5))
    n = W.shape[0] // 2
    drawn = np.r_[np.c_[ex.artists["face0"].get_data()], np.c_[ex.artists["face1"].get_data()]]
    np.testing.assert_allclose(drawn, ref.reshape(-1, 2), rtol=0, atol=1e-9)
    assert drawn.shape == (2 * n, 2)
    # The camera's axes in the 3-D view are the rows of R, drawn from the centre t.
    for i in range(3):
        xs, ys, zs = ex.artists[f"cam_axis{i}"].get_data_3d()
        d = np.array([xs[1] - xs[0], ys[1] - ys[0], zs[1] - zs[0]])
        np.testing.assert_allclose(d / np.linalg.norm(d), R[i], atol=1e-12)
        assert (xs[0], ys[0], zs[0]) == pytest.approx((9.0, -2.0, -11.0))


def test_camera_frustum_reprojects_to_the_image_corners():
    ex = CameraExplorer()
    cam = ex.values["camera"]
    xs, ys, zs = ex.artists["frustum"].get_data_3d()
    P = np.c_[xs, ys, zs]
    rect = P[-5:-1]  # the rectangle closing the frustum
    corners = np.array([[-0.5, -0.5], [639.5, -0.5], [639.5, 479.5], [-0.5, 479.5]])
    np.testing.assert_allclose(cam.project(rect), corners, atol=1e-9)


def test_camera_intrinsics_move_the_image_as_eq_2_says():
    ex = CameraExplorer()
    xi0 = ex.values["xi"].copy()
    xi1 = ex.update(pi=(400.0, 200.0)).values["xi"]
    np.testing.assert_allclose(xi1 - xi0, np.broadcast_to([80.0, -40.0], xi0.shape), atol=1e-9)
    xi2 = ex.update(s1=1200.0).values["xi"]  # doubled s1: x offsets from pi double
    np.testing.assert_allclose(xi2[:, 0] - 400.0, 2 * (xi1[:, 0] - 400.0), rtol=1e-12)
    np.testing.assert_allclose(xi2[:, 1], xi1[:, 1], rtol=1e-12)


def test_camera_points_behind_are_hidden():
    ex = CameraExplorer().update(t=(2.0, 1.5, -2.0))  # inside the fold, some corners behind
    behind = ex.values["n_behind"]
    assert 0 < behind < len(ex.values["xi"])
    assert np.isnan(ex.values["xi"]).any(axis=1).sum() == behind
    assert f"{behind} behind the camera" in ex.artists["label"].get_text()


# --------------------------------------------------------------------------------------
# RotationExplorer (App. B)
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("az, el, angle", [(0.6, 0.5, 1.2), (-2.0, -0.3, 2.9), (1.0, 1.2, 5.5), (3.0, 0.0, 0.0)])
def test_rotation_rotated_point_and_object(az, el, angle):
    ex = RotationExplorer(azimuth=az, elevation=el, angle=angle)
    u = np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    ref = Rotation.from_rotvec(angle * u)
    p = ex.params["p"]
    xs, ys, zs = ex.artists["p_rotated"].get_data_3d()
    np.testing.assert_allclose([xs[1], ys[1], zs[1]], ref.apply(p), atol=1e-12)
    np.testing.assert_allclose(ex.values["R"], ref.as_matrix(), atol=1e-12)
    hx, hy, hz = ex.artists["house"].get_data_3d()
    ok = np.isfinite(ex._house[:, 0])
    np.testing.assert_allclose(np.c_[hx, hy, hz][ok], ref.apply(ex._house[ok]), atol=1e-12)
    # The construction of Figure 13: a along u, b orthogonal to it, |c| = |b|.
    a, b, c = ex.values["a"], ex.values["b"], ex.values["c"]
    assert abs(a @ b) < 1e-12 and np.linalg.norm(np.cross(a, u)) < 1e-12
    assert np.linalg.norm(c) == pytest.approx(np.linalg.norm(b), rel=1e-12)


def test_rotation_vector_flips_past_pi():
    ex = RotationExplorer(azimuth=0.4, elevation=0.3, angle=3.0)
    u = ex.values["u"]
    assert not ex.values["flipped"]
    np.testing.assert_allclose(ex.values["canonical"], 3.0 * u, atol=1e-15)
    ex.update(angle=4.0)
    assert ex.values["flipped"]
    np.testing.assert_allclose(ex.values["canonical"], (2 * np.pi - 4.0) * -u, atol=1e-12)
    xs, ys, zs = ex.artists["canonical_tip"].get_data_3d()
    np.testing.assert_allclose([xs[0], ys[0], zs[0]], (2 * np.pi - 4.0) * -u, atol=1e-12)
    # Same rotation either way.
    np.testing.assert_allclose(
        Rotation.from_rotvec(ex.values["canonical"]).as_matrix(), Rotation.from_rotvec(4.0 * u).as_matrix(), atol=1e-12
    )


def test_rotation_at_pi_keeps_the_half_open_ball():
    # u with u1 > 0: r = pi u is already in the half-open ball.
    ex = RotationExplorer(azimuth=0.3, elevation=0.2, angle=np.pi)
    assert not ex.values["flipped"] and ex.values["canonical"][0] > 0
    # u1 < 0: the representative is -pi u, on the hemisphere r1 > 0.
    ex.update(azimuth=2.5)
    assert ex.values["flipped"]
    np.testing.assert_allclose(ex.values["canonical"], -np.pi * ex.values["u"], atol=1e-12)
    assert "on the sphere" in ex.artists["label"].get_text()
    # A slider step that lands within rounding of pi is treated as pi.
    assert ex.update(angle=np.pi * (1 + 1e-12)).params["angle"] == np.pi


# --------------------------------------------------------------------------------------
# CalibrationExplorer (§2.2, App. C)
# --------------------------------------------------------------------------------------


def test_calibration_3d_target_recovers_truth():
    ex = CalibrationExplorer(noise=0.0)
    truth = ex.values["truth"].to_vector()
    np.testing.assert_allclose(ex.values["result"].camera.to_vector(), truth, atol=1e-6)
    assert ex.values["error"] is None and ex.artists["error"].get_text() == ""
    # The linear method ignores distortion, so its fit is clearly worse.
    assert ex.values["rms_linear"] > 0.5 and ex.values["rms"] < 1e-6


def test_calibration_noise_and_uncertainty():
    ex = CalibrationExplorer(noise=0.5, seed=3)
    N = ex.params["n_points"]
    res = ex.values["result"]
    # rms^2 ~ 2 sigma^2 (2N - 12) / (2N): chi-square with 2N - 12 degrees of freedom.
    expected = 0.5 * np.sqrt(2 * (2 * N - 12) / (2 * N))
    assert res.rms == pytest.approx(expected, rel=0.15)
    drawn = ex.artists["res_refined"].get_offsets()
    np.testing.assert_allclose(drawn, res.residuals)
    std_half = ex.values["std"].copy()
    std_one = ex.update(noise=1.0).values["std"]  # same draw, twice the noise
    np.testing.assert_allclose(std_one[6:12], 2 * std_half[6:12], rtol=0.05)
    std_few = ex.update(n_points=30).values["std"]  # fewer points: less certain
    assert np.all(std_few[6:10] > std_one[6:10])
    assert f"{std_few[8]:6.2g}" in ex.artists["table"].get_text()


def test_calibration_planar_target_fails_visibly():
    ex = CalibrationExplorer()
    ex.update(target="planar")
    text = ex.artists["error"].get_text()
    assert text.startswith("DegenerateConfigurationError") and "coplanar" in text
    assert ex.values["result"] is None and ex.values["linear"] is None
    assert len(ex.artists["res_refined"].get_offsets()) == 0
    # The measured points are still drawn, and they are coplanar in the world.
    assert len(ex.artists["measured"].get_xdata()) == 108
    W = ex.values["W"]
    assert np.linalg.svd(W - W.mean(0), compute_uv=False)[2] < 1e-9
    ex.update(target="3-D")
    assert ex.artists["error"].get_text() == "" and ex.values["result"] is not None


def test_calibration_moves_refine_from_the_previous_fit_to_the_same_optimum():
    """A slider move starts the refinement at the last fit: fewer iterations, the same optimum within the tolerances.

    Each fit is compared with a fresh explorer's (refined from the linear
    camera) and with a fit converged far tighter: the warm start must be as
    close to the latter as the cold one is.
    """
    from camcourse import calibration

    ex = CalibrationExplorer(noise=1.0, n_points=60)
    warm_its, cold_its = [], []
    for change in [{"noise": x} for x in (1.05, 1.1, 1.05, 2.0, 0.3)] + [{"n_points": 40}, {"noise": 0.0}]:
        res = ex.update(**change).values["result"]
        cold = CalibrationExplorer(**ex.params).values["result"]
        warm_its.append(res.iterations)
        cold_its.append(cold.iterations)
        W, xi = ex.values["W"], ex.values["xi"]
        tight = calibration.calibrate(
            W, xi, initial=cold.camera, ftol=1e-16, xtol=1e-14, gtol=1e-14, max_iterations=400, strict=False
        ).camera.to_vector()
        off_warm = np.abs(res.camera.to_vector() - tight)
        off_cold = np.abs(cold.camera.to_vector() - tight)
        assert np.all(off_warm <= np.maximum(3 * off_cold, 1e-9 + 1e-6 * np.abs(tight))), (change, off_warm, off_cold)
        assert res.rms == pytest.approx(cold.rms, rel=1e-9, abs=1e-9)  # abs: the exact fit (noise 0)
        np.testing.assert_allclose(res.std, cold.std, rtol=1e-4, atol=1e-8)
    assert sum(warm_its) < 0.75 * sum(cold_its), (warm_its, cold_its)
    # Another target: refined from its own linear camera, as a fresh explorer is.
    res = ex.update(target="planar").update(target="3-D").values["result"]
    assert res.iterations == CalibrationExplorer(**ex.params).values["result"].iterations


def test_calibration_is_seeded():
    a = CalibrationExplorer(noise=1.0, seed=7).values["xi"]
    b = CalibrationExplorer(noise=1.0, seed=7).values["xi"]
    c = CalibrationExplorer(noise=1.0, seed=8).values["xi"]
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


# --------------------------------------------------------------------------------------
# SensorExplorer (App. A)
# --------------------------------------------------------------------------------------


def test_sensor_gain_brightens_and_light_improves_snr():
    ex = SensorExplorer(exposure_time=1 / 60, iso=100, f_number=8.0)
    dn100 = ex.values["mean_dn"]
    dn1600 = ex.update(iso=1600).values["mean_dn"]
    assert dn1600 == pytest.approx(16 * dn100, rel=0.05)  # ISO is linear in the gain
    # Figure 9: ISO 100 at 1 s against ISO 1600 at 1/15 s, same brightness, less noise.
    low = SensorExplorer(exposure_time=1.0, iso=100, f_number=20.0, brightness=2e6).values
    high = SensorExplorer(exposure_time=1 / 15, iso=1600, f_number=20.0, brightness=2e6).values
    assert high["mean_dn"] == pytest.approx(low["mean_dn"], rel=0.1)
    assert low["snr"] > 2.5 * high["snr"]


def test_sensor_snr_matches_prediction_and_shot_noise():
    ex = SensorExplorer(exposure_time=0.01, iso=100, f_number=5.6)
    v = ex.values
    assert v["clipped_fraction"] == 0
    assert v["snr"] == pytest.approx(v["snr_predicted"], rel=0.15)
    # Shot noise: SNR grows like sqrt(exposure), 4x exposure -> 2x SNR; a little more,
    # because the read noise, fixed per frame, weighs less against the larger signal.
    snr4 = ex.update(exposure_time=0.04).values["snr_predicted"]
    assert 2.0 <= snr4 / v["snr_predicted"] < 2.05


def test_sensor_clipping_and_histogram():
    ex = SensorExplorer()
    assert ex.values["clipped_fraction"] == 0
    ex.update(exposure_time=1.0, iso=3200)
    frame = ex.values["frame"]
    s = ex.values["sensor"]
    assert (
        ex.values["clipped_fraction"] == pytest.approx(np.mean(frame >= s.saturation_dn))
        and ex.values["clipped_fraction"] > 0.5
    )
    assert ex.values["hist"].sum() == frame.size
    counts, _ = np.histogram(frame, bins=ex.edges)
    np.testing.assert_array_equal(ex.values["hist"], counts)
    np.testing.assert_allclose(
        np.asarray(ex.artists["frame"].get_array()), (frame - s.black_level) / (s.max_dn - s.black_level)
    )


def test_sensor_is_seeded():
    a = SensorExplorer(seed=1).values["frame"]
    np.testing.assert_array_equal(a, SensorExplorer(seed=1).values["frame"])
    assert not np.array_equal(a, SensorExplorer(seed=2).values["frame"])


# --------------------------------------------------------------------------------------
# BayerExplorer (App. A)
# --------------------------------------------------------------------------------------


def test_bayer_mosaic_keeps_one_colour_per_pixel():
    ex = BayerExplorer(pattern="RGGB")
    raw, rgb = ex.values["mosaic"], ex.rgb
    np.testing.assert_array_equal(raw[0::2, 0::2], rgb[0::2, 0::2, 0])
    np.testing.assert_array_equal(raw[0::2, 1::2], rgb[0::2, 1::2, 1])
    np.testing.assert_array_equal(raw[1::2, 0::2], rgb[1::2, 0::2, 1])
    np.testing.assert_array_equal(raw[1::2, 1::2], rgb[1::2, 1::2, 2])
    shown = np.asarray(ex.artists["mosaic"].get_array())[..., :3].astype(int)  # RGBA bytes
    assert np.count_nonzero(shown.sum(-1) == shown.max(-1)) == shown.shape[0] * shown.shape[1]
    ex.update(pattern="BGGR")
    np.testing.assert_array_equal(ex.values["mosaic"][0::2, 0::2], rgb[0::2, 0::2, 2])


def test_bayer_reconstruction_against_colour_demosaicing():
    cd = pytest.importorskip("colour_demosaicing")
    ex = BayerExplorer(pattern="GRBG", method="bilinear")
    ref = cd.demosaicing_CFA_Bayer_bilinear(ex.values["mosaic"], "GRBG")
    np.testing.assert_allclose(ex.values["reconstruction"][2:-2, 2:-2], ref[2:-2, 2:-2], atol=1e-12)


def test_bayer_malvar_beats_bilinear_and_zoom_crops():
    ex = BayerExplorer()
    psnr_bilinear = ex.values["psnr"]
    mse = np.mean((ex.values["reconstruction"] - ex.rgb) ** 2)
    assert psnr_bilinear == pytest.approx(10 * np.log10(1 / mse))
    detail_bilinear = ex.values["psnr_detail"]
    # On grey detail the channels vary together, which Malvar's correction exploits.
    assert ex.update(method="malvar").values["psnr_detail"] > detail_bilinear + 5
    assert ex.values["psnr"] != psnr_bilinear
    H, W = ex.rgb.shape[:2]
    for z in (2, 4):
        shown = np.asarray(ex.update(zoom=z).artists["reconstruction"].get_array())
        assert shown.shape[:2] == (H // z, W // z)
        # The bytes matplotlib makes of a float RGB image in [0, 1]: times 255, truncated.
        expected = (np.clip(ex.values["reconstruction"][ex.values["crop"]], 0, 1) * 255).astype(np.uint8)
        np.testing.assert_array_equal(shown[..., :3], expected)
        assert (shown[..., 3] == 255).all()


def test_bayer_images_handed_over_as_bytes_draw_as_matplotlib_scales_them():
    """The explorer gives imshow RGBA bytes: the figure is the one matplotlib draws from the float images."""
    ex = BayerExplorer(pattern="GRBG", zoom=2)
    shown = np.asarray(ex.draw().canvas.buffer_rgba()).copy()
    crop = ex.values["crop"]
    floats = {
        "mosaic": ex.values["mosaic_rgb"][crop],
        "reconstruction": ex.values["reconstruction"][crop],
        "error": 4 * ex.values["error"][crop],
    }
    for name, data in floats.items():
        assert np.asarray(ex.artists[name].get_array()).dtype == np.uint8
        ex.artists[name].set_data(np.clip(data, 0, 1))  # matplotlib's own scaling, done while drawing
    redrawn = np.asarray(ex.draw().canvas.buffer_rgba())
    assert (redrawn != 255).any(axis=-1).mean() > 0.05  # something is drawn
    np.testing.assert_array_equal(shown, redrawn)


def test_image_bytes_checks_its_input():
    from camcourse.widgets._base import _image_bytes

    with pytest.raises(ValueError, match=r"image must be an \(H, W, 3\) RGB array"):
        _image_bytes(np.zeros((4, 5)))
    rgb = np.full((2, 2, 3), 0.5)
    rgb[0, 0, 1] = np.nan
    out = _image_bytes(rgb)
    assert out[0, 0].tolist() == [0, 0, 0, 0] and out[1, 1].tolist() == [127, 127, 127, 255]


def test_failed_computation_leaves_the_explorer_unchanged(monkeypatch):
    ex = ApertureExplorer(f_number=4.0)
    values = ex.values

    def broken(*args, **kwargs):
        raise RuntimeError("simulated failure")

    from camcourse import optics

    monkeypatch.setattr(optics._DepthLayers, "blur", broken)
    with pytest.raises(RuntimeError, match="simulated failure"):
        ex.update(f_number=8.0)
    assert ex.params["f_number"] == 4.0 and ex.values is values


# --------------------------------------------------------------------------------------
# camcourse.scenes: the synthetic scenes of the figures and explorers
# --------------------------------------------------------------------------------------


def test_bookshelf_books_at_equal_steps_of_inverse_depth():
    from camcourse import scenes

    image, depth, book_depths, focus = scenes.bookshelf((96, 160), 700.0, 9000.0, (18, 27), seed=0)
    assert image.shape == (96, 160, 3) and depth.shape == (96, 160)
    assert book_depths[0] == pytest.approx(700.0) and book_depths[-1] == pytest.approx(9000.0)
    np.testing.assert_allclose(np.diff(1 / book_depths), (1 / 9000 - 1 / 700) / (len(book_depths) - 1))
    assert set(np.unique(depth)) == set(book_depths) | {1.25 * 9000.0}
    # The focused book: white with black bands every third row, nothing else.
    on_book = depth == book_depths[focus]
    assert set(np.unique(image[on_book])) <= {0.0, 0.6, 1.0}  # 0.6: its spine's edge
    assert 0.3 < (image[on_book][:, 0] == 0.0).mean() < 0.7


def test_figures_and_aperture_explorer_photograph_one_bookshelf():
    """Figure 1(b,c) and the explorer call the same scene function (the explorer: smaller, in grey)."""
    from camcourse import scenes
    from camcourse.figures import _scene

    fig_scene = _scene._bookshelf_scene()
    for a, b in zip(fig_scene, scenes.bookshelf(seed=_scene.SEED)):
        np.testing.assert_array_equal(a, b)
    ex = ApertureExplorer()
    rgb, depth, book_depths, focus = scenes.bookshelf((96, 160), 700.0, 9000.0, (18, 27), seed=0)
    np.testing.assert_allclose(ex.scene, rgb @ [0.2126, 0.7152, 0.0722])
    np.testing.assert_array_equal(ex.depth, depth)
    np.testing.assert_array_equal(ex.layer_depths, book_depths)


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda s: s.bookshelf(shape=(10, 240)), r"shape must be a pair \(rows, columns\) of integers >= 16"),
        (lambda s: s.bookshelf(near=5000.0, far=4000.0), "near must be less than far"),
        (lambda s: s.bookshelf(near=-1.0), "near must be > 0"),
        (lambda s: s.bookshelf(book_width=(9, 9)), "book_width must be"),
        (lambda s: s.grey_chart((96, 100)), "at least 160 columns"),
        (lambda s: s.colour_chart((4, 128)), "shape must be a pair"),
    ],
)
def test_scenes_bad_input(call, match):
    from camcourse import scenes

    with pytest.raises(ValueError, match=match):
        call(scenes)
