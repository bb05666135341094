"""Backend plumbing of the explorers: figure, picture, controls and layout (course machinery).

Not a part of the notes: what every explorer of :mod:`camcourse.widgets`
(§1.1 to App. C) shares. :func:`ipympl_active` and the figure of an explorer
for either backend; the live picture (:class:`_LiveFrame`, which redraws only
the moving artists over a kept background; the PNG writer :func:`_encode_png`,
also used for ipympl's pushed pictures); the parameter checks, one line per
parameter in each explorer, on :mod:`camcourse._validate`'s helpers; and
:class:`Explorer`, the in-place update, the coalescing of control moves and
the ipywidgets layout. The package docstring says how these fit together.
"""

from __future__ import annotations

import contextlib
import functools
import html
import io
import struct
import threading
import zlib

import matplotlib
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import to_hex
from matplotlib.figure import Figure
from matplotlib.image import AxesImage
from matplotlib.text import Text

from .._validate import as_int_in_range, as_scalar_in_range, as_vector
from ._page import _Recorder, _Unsupported, _view_class

FIGSIZE = (8.0, 3.5)
_DPI = 100


def ipympl_active() -> bool:
    """True when matplotlib's backend is ipympl (``%matplotlib widget``).

    Course machinery rather than a part of the notes: every explorer of
    :mod:`camcourse.widgets` (§1.1 to App. C) calls it when it is made, to
    choose between a live ipympl canvas and a PNG redrawn after each update
    (the package docstring, "Backends"). The backend is read without triggering matplotlib's automatic
    selection (matplotlib 3.9 and later), so calling this does not pick a backend.

    Returns
    -------
    bool
        True for the ipympl backend (``"widget"`` or ``"module://ipympl..."``),
        False for any other (inline, Agg, ...).

    References
    ----------
    .. [1] ipympl, the Matplotlib Jupyter widget backend,
       https://matplotlib.org/ipympl/
    .. [2] Matplotlib, "Backends",
       https://matplotlib.org/stable/users/explain/figure/backends.html

    Examples
    --------
    >>> ipympl_active()          # the tests run on Agg
    False
    """
    try:
        backend = matplotlib.get_backend(auto_select=False)
    except TypeError:  # matplotlib < 3.9 has no auto_select
        backend = matplotlib.get_backend()
    backend = (backend or "").lower()
    return "ipympl" in backend or backend == "widget"


def _new_figure(figsize, dpi=_DPI, pyplot=True):
    """The figure of an explorer: a pyplot figure under ipympl (if ``pyplot``), else a free Agg figure."""
    if pyplot and ipympl_active():
        import matplotlib.pyplot as plt

        # ioff: the canvas widget goes into the explorer's layout; without it
        # ipympl would also show the figure on its own at the end of the cell.
        with plt.ioff():
            fig = plt.figure(figsize=figsize, dpi=dpi)
        canvas = fig.canvas
        for attr, value in (("header_visible", False), ("resizable", False)):
            if hasattr(canvas, attr):
                setattr(canvas, attr, value)
        if hasattr(canvas, "get_diff_image"):
            canvas.get_diff_image = lambda: _ipympl_diff_image(canvas)
        return fig
    fig = Figure(figsize=figsize, dpi=dpi)
    FigureCanvasAgg(fig)
    return fig


def _canvas_is_widget(fig) -> bool:
    try:
        import ipywidgets
    except ImportError:  # pragma: no cover - ipywidgets is a dependency
        return False
    return isinstance(fig.canvas, ipywidgets.DOMWidget)


def _png(fig) -> bytes:
    """A PNG of the figure as matplotlib saves it (a full drawing)."""
    buf = io.BytesIO()
    # No metadata: the same figure gives the same bytes (deterministic notebooks).
    fig.savefig(buf, format="png", dpi=fig.dpi, metadata={"Software": None})
    return buf.getvalue()


# zlib level of the live pictures: level 1 deflates in about a third of the
# time of level 6 for a few per cent more bytes (benchmarks/bench_widgets.py).
_PNG_LEVEL = 1


def _png_chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))


def _encode_png(pixels, level=_PNG_LEVEL, *, drop_alpha=True) -> bytes:
    """PNG bytes of an (H, W, 4) uint8 RGBA buffer (the Agg canvas), without metadata.

    Written here rather than by Pillow, whose encoder tries every PNG row
    filter on every row: a figure is mostly flat colour, which deflate packs
    well unfiltered, so the row filter buys a few per cent of size for three
    times the time. With ``drop_alpha`` an opaque buffer is stored as RGB,
    a quarter fewer bytes to deflate and to keep; without it the pixels are
    written as RGBA, each row one contiguous copy: picking three bytes of
    every four costs more than deflating the fourth (1-5 ms against 0.1 ms
    for an explorer's picture), so the inline live pictures keep the alpha
    (:meth:`Explorer._live_pixels_png`).
    """
    pixels = np.asarray(pixels)
    if pixels.ndim != 3 or pixels.shape[2] != 4 or pixels.dtype != np.uint8:
        raise ValueError(f"pixels must be an (H, W, 4) uint8 array, got {pixels.dtype} {pixels.shape}")
    if drop_alpha and (pixels[..., 3] == 255).all():
        pixels, colour_type = pixels[..., :3], 2
    else:
        colour_type = 6
    h, w, c = pixels.shape
    rows = np.empty((h, 1 + w * c), np.uint8)
    rows[:, 0] = 0  # filter type 0 (none) on every row
    body = rows[:, 1:]
    body.shape = (h, w, c)  # a view (raises rather than copy): one copy of a cropped buffer, not two
    body[...] = pixels
    header = struct.pack(">IIBBBBB", w, h, 8, colour_type, 0, 0, 0)
    return (
        b"\x89PNG\r\n\x1a\n"
        + _png_chunk(b"IHDR", header)
        + _png_chunk(b"IDAT", zlib.compress(rows.tobytes(), level))
        + _png_chunk(b"IEND", b"")
    )


def _ipympl_diff_image(canvas):
    """ipympl's picture update: always the whole picture, encoded by :func:`_encode_png`.

    matplotlib's ``FigureCanvasWebAggCore.get_diff_image``, which this
    replaces, sends only the changed pixels (a 'diff' frame) whenever it
    can. ipympl's page draws such a frame over whatever it drew last, and a
    page can miss a frame without the kernel knowing: it loads each
    picture as an image in the background, and a picture that arrives
    before the previous one has loaded cancels that load (a busy or loaded
    page, two pictures in a row). Every later diff then lands on a stale
    picture, and a missed whole frame leaves a new view (the slideshow's,
    which opens a second page on the same canvas) with only the changed
    pixels on blank (issue 15, docs/slideshow.md). A whole frame is right
    whatever the page missed, and costs a few ms more to encode at
    ``_PNG_LEVEL`` (benchmarks/bench_browser.py).
    """
    if not canvas._png_is_old:
        return None
    pixels = np.asarray(canvas.get_renderer().buffer_rgba())
    canvas.set_image_mode("full")
    # ipympl makes its data URL from _last_buff while no view is there yet.
    canvas._last_buff = pixels.view(np.uint32)[..., 0].copy()
    canvas._force_full = canvas._png_is_old = False
    # Opaque RGBA as it stands: dropping the alpha byte is a strided copy that costs more than deflating it.
    return _encode_png(pixels, drop_alpha=False)


def _serialised(method):
    """Run an explorer's ``method`` in one thread at a time (its ``_lock``, re-entrant).

    ipykernel 7 may handle the comm messages of a second page on the same
    widgets (the slideshow's) on a subshell thread, beside the main one: a
    picture request of one page and a slider move of the other then render
    the same figure at once, and a live background drawn meanwhile keeps
    whatever the other thread had shown or hidden (issue 15).
    """

    @functools.wraps(method)
    def serialised(self, *args, **kwargs):
        with self._lock:
            return method(self, *args, **kwargs)

    return serialised


def _agg_draw(canvas):
    """Render the figure into the Agg buffer only (under ipympl, without sending a picture)."""
    FigureCanvasAgg.draw(canvas)


def _overlaps(a, b) -> bool:
    return not (a.x1 <= b.x0 or b.x1 <= a.x0 or a.y1 <= b.y0 or b.y1 <= a.y0)


class _LiveFrame:
    """Redraw of a figure in which only some artists move: a kept background plus those artists.

    Course machinery, not a part of the notes (the package docstring, "Live
    pictures"). :meth:`render` leaves the picture of the figure in the Agg
    buffer of ``fig.canvas``. The first time, and whenever ``key`` (any value
    that changes with what the background shows) differs from the last, the
    figure is drawn without the ``dynamic`` artists and that background is
    kept; every time, the background is restored and the dynamic artists are
    drawn over it, in the order ``Axes.draw`` and ``Figure.draw`` use (zorder,
    then insertion). A fixed artist that comes after a dynamic one in that
    order and may overlap it is left out of the background and drawn with
    the dynamic ones, so that it stays on top; the axis objects (ticks and
    their labels) stay in the background, since they lie outside the data
    area where the clipped artists draw.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        With an Agg canvas (plain Agg, or ipympl's).
    dynamic : iterable of Artist
        The artists that change between renders.
    """

    def __init__(self, fig, dynamic):
        self.fig = fig
        self.dynamic = list(dynamic)
        self._ids = {id(a) for a in self.dynamic}
        self._key = self._background = None
        self._order = []
        self._maps = {}  # image placement -> index map or None: see _blit_image
        self._seen = set()  # placements drawn once by matplotlib
        self.full_renders = 0

    def invalidate(self):
        self._background = None

    def render(self, key=None):
        """Leave the picture in the Agg buffer: the kept background (drawn again if ``key`` changed) and the dynamic artists."""
        canvas = self.fig.canvas
        if not self.background(key):
            canvas.restore_region(self._background)
        renderer = canvas.get_renderer()
        for artist in self._order:
            if not self._blit_image(artist, renderer):
                artist.draw(renderer)  # draw() itself skips an invisible artist
        self.fig.stale = False

    def background(self, key=None):
        """Draw and keep the background if there is none or ``key`` changed; True if it was drawn (it is then in the Agg buffer)."""
        canvas = self.fig.canvas
        if self._background is None or key != self._key:
            renderer = canvas.get_renderer()
            self._order = [a for parent in (*self.fig.axes, self.fig) for a in self._raised(parent, renderer)]
            shown = [a.get_visible() for a in self._order]
            for a in self._order:
                a.set_visible(False)
            try:
                _agg_draw(canvas)
            finally:
                for a, vis in zip(self._order, shown):
                    a.set_visible(vis)
            self._background = canvas.copy_from_bbox(self.fig.bbox)
            self._key = key
            self._maps, self._seen = {}, set()
            self.full_renders += 1
            return True
        return False

    def record(self, origin=(0, 0)):
        """The dynamic artists drawn into a :class:`~._page._Recorder` (after :meth:`background`), for the page view.

        An image goes as its data pixels and index map; one that has no map
        (not opaque, not nearest-neighbour, not axis-aligned) raises
        :class:`~._page._Unsupported`, as does anything the recorder cannot keep.
        """
        renderer = self.fig.canvas.get_renderer()
        recorder = _Recorder(renderer, origin)
        for artist in self._order:
            if isinstance(artist, AxesImage):
                if not artist.get_visible():
                    continue
                rgba = _opaque_rgba(artist)
                # The page has no other way to draw an image: its map is found on first sight.
                index = None if rgba is None else self._image_map(artist, renderer, rgba, at_once=True)
                if index is None:
                    raise _Unsupported(f"image {artist!r}")
                recorder.image(rgba, index)
            else:
                artist.draw(recorder)
        self.fig.stale = False
        return recorder

    # --- images: nearest-neighbour pictures copied by index maps ---------------------
    def _blit_image(self, artist, renderer):
        """Copy an opaque nearest-neighbour image's pixels into the buffer; False to draw it as usual.

        matplotlib draws such an image by resampling its data to the screen
        and compositing it, 2-5 ms for an explorer's picture; an opaque pixel
        over the background is its own colour, so the same pixels are those of
        the data's RGBA bytes at the screen pixels' source rows and columns.
        Those are found once per placement (:meth:`_index_map`): matplotlib
        draws an image whose colours encode each pixel's index.
        """
        if not isinstance(artist, AxesImage) or not artist.get_visible():
            return False
        rgba = _opaque_rgba(artist)
        if rgba is None:
            return False
        # Finding a map costs two drawings: worth it for a placement that
        # comes back (the Bayer zoom changes the image's shape), not for one seen once.
        index = self._image_map(artist, renderer, rgba, at_once=False)
        if index is None:
            return False
        (r0, r1, c0, c1), rows, cols = index
        screen = np.asarray(self.fig.canvas.buffer_rgba()).view(np.uint32)[..., 0]
        screen[r0:r1, c0:c1] = np.ascontiguousarray(rgba).view(np.uint32)[..., 0].take(rows, 0).take(cols, 1)
        return True

    def _image_map(self, artist, renderer, rgba, *, at_once):
        """The index map (:meth:`_index_map`) of the image's placement, kept per placement; None if it has none.

        A placement not seen before gets its map at once if ``at_once``,
        else only when it comes back (None the first time).
        """
        # Which image, its shape, extent and origin: what places its pixels.
        place = (id(artist), rgba.shape[:2], tuple(artist.get_extent()), artist.origin)
        if place not in self._maps:
            if not at_once and place not in self._seen:
                self._seen.add(place)
                return None
            self._maps[place] = self._index_map(artist, renderer, rgba)
        return self._maps[place]

    def _index_map(self, artist, renderer, rgba):
        """Where matplotlib puts each data pixel of ``artist``: (screen box, source rows, source columns), or None.

        None (draw as usual) unless the image covers a screen rectangle whole,
        pixel by pixel from one data row and one data column each (an
        axis-aligned nearest-neighbour image), and copying ``rgba`` by that
        map gives matplotlib's own drawing of it.
        """
        h, w = rgba.shape[:2]
        if h * w >= 1 << 24:  # more pixels than 24 bits of colour can number
            return None
        data = artist.get_array()
        screen = np.asarray(self.fig.canvas.buffer_rgba())
        kept = screen.copy()
        code = np.arange(h * w, dtype=np.uint32).reshape(h, w)
        coded = np.empty((h, w, 4), np.uint8)
        for ch in range(3):
            coded[..., ch] = (code >> (8 * ch)) & 255
        coded[..., 3] = 255
        try:
            screen[...] = 0
            artist.set_data(coded)
            artist.draw(renderer)
            drawn = screen.copy()
            screen[...] = 0
            artist.set_data(data)
            artist.draw(renderer)
            truth = screen.copy()
        finally:
            screen[...] = kept
            artist.set_data(data)
        alpha = drawn[..., 3]
        covered = alpha == 255
        if not covered.any() or not np.all(covered | (alpha == 0)):
            return None
        rs, cs = np.flatnonzero(covered.any(axis=1)), np.flatnonzero(covered.any(axis=0))
        r0, r1, c0, c1 = rs[0], rs[-1] + 1, cs[0], cs[-1] + 1
        if not covered[r0:r1, c0:c1].all():
            return None
        box = drawn[r0:r1, c0:c1, :3].astype(np.int64)
        index = box[..., 0] | (box[..., 1] << 8) | (box[..., 2] << 16)
        rows, cols = index[:, 0] // w, index[0, :] % w
        if index.max() >= h * w or not np.array_equal(index, rows[:, None] * w + cols[None, :]):
            return None
        copied = np.zeros_like(truth)
        copied[r0:r1, c0:c1] = np.ascontiguousarray(rgba)[rows][:, cols]
        if not np.array_equal(copied, truth):
            return None
        return (r0, r1, c0, c1), rows, cols

    def _raised(self, parent, renderer):
        """``parent``'s children drawn per frame, in draw order: the dynamic ones and the fixed ones above them."""
        from matplotlib.axes import Axes
        from matplotlib.axis import Axis

        kids = [
            c
            for c in parent.get_children()
            if c is not parent.patch and not (parent is self.fig and isinstance(c, Axes))
        ]
        kids.sort(key=lambda c: c.get_zorder())
        # Titles, like the axis objects, lie outside the data area (and are
        # placed by Axes.draw): they stay in the background, in the key.
        below = {id(getattr(parent, t, None)) for t in ("title", "_left_title", "_right_title")}
        # A 3-D axes places its children only while it draws, so their 2-D
        # extents are unknown here: take the whole axes for each.
        flat = not hasattr(parent, "get_proj")
        out, damage = [], []
        for c in kids:
            if id(c) in self._ids:
                out.append(c)
                damage.append(self._damage(c, renderer, flat))
            elif damage and not isinstance(c, Axis) and id(c) not in below and c.get_visible():
                try:
                    extent = c.get_window_extent(renderer) if flat else parent.bbox
                except Exception:  # no extent: assume it may be covered
                    extent = None
                if any(d is None or extent is None or _overlaps(extent, d) for d in damage):
                    out.append(c)
        return out

    @staticmethod
    def _damage(artist, renderer, flat):
        """Where ``artist`` may draw: its clip box, else (an unclipped one, which may move) anywhere."""
        if artist.get_clip_on() and artist.get_clip_box() is not None:
            return artist.get_clip_box()
        return None


def _opaque_rgba(artist):
    """The (h, w, 4) uint8 RGBA pixels an image artist shows, if it is drawn nearest-neighbour and opaque; else None.

    Its data as uint8 RGBA, or a 2-D float array mapped by its norm and
    colormap (what matplotlib does to the resampled data, at the "data"
    stage); without an alpha of its own, and every pixel opaque.
    """
    if artist.get_interpolation() != "nearest" or artist.get_alpha() is not None:
        return None
    data = artist.get_array()
    if data is None or np.ma.getmask(data) is not np.ma.nomask and np.ma.getmask(data).any():
        return None
    data = np.ma.getdata(data)
    if data.ndim == 3 and data.shape[2] == 4 and data.dtype == np.uint8:
        rgba = data
    elif data.ndim == 2 and data.dtype.kind == "f" and artist.get_interpolation_stage() == "data":
        rgba = artist.to_rgba(data, bytes=True)
    else:
        return None
    return rgba if (rgba[..., 3] == 255).all() else None


def _image_bytes(image):
    """An (H, W, 3) float RGB image in [0, 1] as the (H, W, 4) uint8 RGBA bytes ``imshow`` makes of it.

    Scaled as matplotlib scales it (times 255, truncated; a NaN pixel
    transparent black). Handing ``imshow`` the bytes skips the float checks
    and scaling it repeats on every draw after ``set_data``, most of an
    image's drawing time (the Bayer explorer's three images: 14-23 -> 7 ms);
    the picture is the same pixel for pixel (tests/test_widgets.py).
    """
    image = np.asarray(image)
    if image.ndim != 3 or image.shape[2] != 3:
        raise ValueError(f"image must be an (H, W, 3) RGB array, got shape {image.shape}")
    out = np.empty(image.shape[:2] + (4,), np.uint8)
    out[..., :3] = image * 255  # float to uint8 truncates, as astype does
    out[..., 3] = 255
    bad = np.isnan(image).any(axis=-1)
    if bad.any():
        out[bad] = 0
    return out


def _set_span(patch, x0, x1):
    """Move an axvspan (a Rectangle in matplotlib >= 3.9, a Polygon before) to [x0, x1]."""
    if hasattr(patch, "set_width") and hasattr(patch, "set_x"):
        patch.set_x(x0)
        patch.set_width(x1 - x0)
    else:  # pragma: no cover - older matplotlib
        patch.set_xy([[x0, 0], [x0, 1], [x1, 1], [x1, 0], [x0, 0]])


def _polyline(segments):
    """Join (M_i, D) point arrays into one array with NaN rows between them (one artist, many lines)."""
    parts = []
    for seg in segments:
        seg = np.asarray(seg, dtype=float)
        parts.append(seg)
        parts.append(np.full((1, seg.shape[1]), np.nan))
    return np.concatenate(parts[:-1]) if parts else np.empty((0, 2))


def _real(name, lo, hi, *, lo_open=False):
    return lambda v: as_scalar_in_range(v, name, lo, hi, lo_open=lo_open)


def _integer(name, lo, hi):
    def check(v):
        if isinstance(v, float) and float(v).is_integer():
            v = int(v)  # a slider or numpy may hand over 12.0
        return as_int_in_range(v, name, lo, hi)

    return check


def _choice(name, options):
    def check(v):
        if v not in options:
            raise ValueError(f"{name} must be one of {', '.join(map(repr, options))}, got {v!r}")
        return v

    return check


def _vector(name, n, bound=None):
    def check(v):
        arr = as_vector(v, n, name)
        if bound is not None and np.any(np.abs(arr) > bound):
            raise ValueError(f"{name} entries must be in [-{bound:g}, {bound:g}], got {arr.tolist()}")
        return arr.astype(float).copy()

    return check


class Explorer:
    """Common machinery of the explorers: parameters, in-place update, ipywidgets layout.

    Every parameter of an explorer's constructor is also a keyword of
    :meth:`update`; parameters without a control (e.g. a seed) can only be
    changed that way.

    Subclasses declare ``_defaults`` (parameter -> default) and ``_checks``
    (parameter -> validator) and implement ``_build`` (make the axes and
    artists once, fill ``self.artists``), ``_compute`` (fill ``self.values``
    from ``self.params``), ``_render`` (move the artists to ``self.values``)
    and ``_make_controls`` (the ipywidgets, keyed by control name).

    Attributes
    ----------
    params : dict
        Current settings (validated).
    values : dict
        Quantities computed from them and shown in the figure.
    artists : dict
        The matplotlib artists updated in place, by name.
    fig : matplotlib.figure.Figure

    Examples
    --------
    >>> from camcourse.widgets import DistortionExplorer
    >>> ex = DistortionExplorer(k1=0.1)
    >>> line = ex.artists["grid"]
    >>> ex.update(k1=-0.1).values["kind"], ex.artists["grid"] is line
    ('barrel', True)
    >>> ex.update(k3=0.1)
    Traceback (most recent call last):
    ...
    ValueError: DistortionExplorer has no parameter 'k3'; expected one of k1, k2, crop, half_field, resolution
    """

    # How the layout shows the live picture, read when an explorer is made:
    # "page", drawn by the page from the moving artists (._page; a PNG instead if
    # the figure needs it), on a plain Agg figure under either backend; or
    # "picture", the figure redrawn and sent whole after each update (a PNG, or
    # under ipympl a pyplot figure's canvas, with ipympl's zoom, pan and 3-D
    # rotation by mouse).
    live_view = "page"
    figsize = FIGSIZE
    # Pixels per inch of the figure: at most about 840 pixels across, the width
    # JupyterLab gives an output at its usual size, so that the page shows the
    # picture as it is sent rather than resampled (and it is not drawn larger).
    dpi = _DPI
    _defaults: dict = {}
    _checks: dict = {}
    _readouts_beside = False  # readouts to the right of the picture (else above it)

    def __init__(self, **params):
        self._check_names(params)
        merged = {**self._defaults, **params}
        self.params = self._validate({name: self._checks[name](v) for name, v in merged.items()})
        self.values = {}
        self.artists = {}
        self._controls = {}
        self._widget = None
        self._view = None  # the ipywidgets.Image of the inline backend
        self._page = None  # the page-drawn view (._page), when the figure allows it
        self._page_sent = None  # the live frame's full_renders when the page got its background
        self._live = None  # the _LiveFrame, made on the first live picture
        self._syncing = False
        self._pending = {}  # control -> latest value, not drawn yet
        self._busy = False
        self._lock = threading.RLock()  # see _serialised
        self.updates_drawn = 0  # live pictures made (each coalesced batch of control moves makes one)
        self.fig = _new_figure(self.figsize, self.dpi, pyplot=self.live_view == "picture")
        self._build()
        # Figure texts among the artists (the numeric readouts): the live view
        # shows them as HTML beside the picture, matplotlib draws them only in
        # the static figure (package docstring, "Live pictures").
        self._readouts = {name: a for name, a in self.artists.items() if isinstance(a, Text) and a in self.fig.texts}
        self._readout_view = None  # the ipywidgets.HTML of the readouts
        self.crop = None  # (rows, columns) slices of the live picture, set when it is drawn
        self._compute()
        self._render()

    # --- hooks -------------------------------------------------------------------------
    def _validate(self, params):
        """Cross-parameter checks; return the (possibly adjusted) parameters."""
        return params

    def _build(self):  # pragma: no cover - abstract
        raise NotImplementedError

    def _compute(self):  # pragma: no cover - abstract
        raise NotImplementedError

    def _render(self):  # pragma: no cover - abstract
        raise NotImplementedError

    def _make_controls(self):  # pragma: no cover - abstract
        raise NotImplementedError

    def _control_values(self):
        """Current value of every control (default: the parameter of the same name)."""
        return {name: self.params[name] for name in self._controls}

    def _from_control(self, name, value):
        """Parameter changes for a control's new value (default: same name)."""
        return {name: value}

    def _static_key(self):
        """What the background of a live picture shows besides fixed artists (see :class:`_LiveFrame`).

        Figure size and dpi, and per axes its limits, position, scales and
        titles, and a 3-D axes' view. An explorer whose ``_render`` changes
        anything else outside ``self.artists`` extends this key.
        """
        fig = self.fig
        key = [fig.dpi, tuple(fig.bbox.size)]
        for ax in fig.axes:
            key += [
                tuple(ax.viewLim.bounds),
                tuple(ax.get_position().bounds),
                ax.get_xscale(),
                ax.get_yscale(),
                tuple(ax.get_title(loc) for loc in ("left", "center", "right")),
            ]
            if hasattr(ax, "get_proj"):
                key += [tuple(ax.get_w_lims()), ax.elev, ax.azim, getattr(ax, "roll", 0)]
        return key

    # --- public ------------------------------------------------------------------------
    def _check_names(self, params):
        unknown = sorted(set(params) - set(self._defaults))
        if unknown:
            raise ValueError(
                f"{type(self).__name__} has no parameter {unknown[0]!r}; expected one of {', '.join(self._defaults)}"
            )

    @_serialised
    def update(self, **changes):
        """Change settings, recompute and move the artists in place.

        Parameters
        ----------
        **changes
            New values for any of the explorer's parameters (see the class
            docstring); the others keep their values.

        Returns
        -------
        self
            So that ``explorer.update(...).values`` reads the new numbers.

        Raises
        ------
        ValueError
            For an unknown parameter name or a value out of range; the
            explorer is then left unchanged.
        """
        self._check_names(changes)
        new = dict(self.params)
        new.update({name: self._checks[name](v) for name, v in changes.items()})
        old_params, old_values = self.params, self.values
        self.params = self._validate(new)
        try:
            self._compute()
        except Exception:
            # Leave the explorer as it was: settings, numbers and drawing agree.
            self.params, self.values = old_params, old_values
            raise
        self._render()
        self._sync_controls()
        self._refresh()
        return self

    @property
    def widget(self):
        """The ipywidgets layout: controls (wired to :meth:`update`) above the figure.

        The picture is the page-drawn view (:mod:`._page`; with the readouts),
        unless :attr:`live_view` is "picture" or the figure draws something
        that view cannot: then, under ipympl, ``fig.canvas`` itself, else an
        ``ipywidgets.Image`` holding a PNG of the figure, replaced after
        every update. Built on first access and cached.
        """
        if self._widget is None:
            import ipywidgets as w

            self._controls = self._make_controls()
            for name, control in self._controls.items():
                control.observe(lambda change, name=name: self._on_control(name, change["new"]), names="value")
            background = frame = None
            if self.live_view == "page":
                try:
                    background, frame = self._page_state(level=6)
                except _Unsupported:
                    pass
            elif self.live_view != "picture":
                raise ValueError(f"live_view must be 'page' or 'picture', got {self.live_view!r}")
            if frame is not None:
                # The page draws the moving artists itself (._page), under either backend.
                self._live_render()
                still = self._live_pixels_png(level=6)
                self._page = view = _view_class()(
                    background=background,
                    frame=frame,
                    still=still,
                    readout=self.readout_html(),
                    readout_beside=self._readouts_beside,
                )
            elif _canvas_is_widget(self.fig):
                view = self.fig.canvas
                # The view's own requests for a picture (when it opens, after a
                # resize) get the live picture too: without the readouts, which
                # it shows beside it, and without a full redraw.
                view.handle_draw = lambda event: self._refresh()
            else:
                # Shown at its own size: a box would otherwise stretch the
                # picture to its width (resampled, blurred, and repainted at
                # that size on every update); it still shrinks to a narrower page.
                self._view = view = w.Image(format="png", layout=w.Layout(align_self="flex-start"))
            boxes = list(self._controls.values())
            per_column = 4 if len(boxes) > 6 else 3
            columns = [w.VBox(boxes[i : i + per_column]) for i in range(0, len(boxes), per_column)]
            children = [w.HBox(columns), view]
            if self._readouts and self._page is None:  # the page view shows them itself
                self._readout_view = w.HTML()
                if self._readouts_beside:
                    children[1] = w.HBox([view, self._readout_view])
                else:
                    children.insert(1, self._readout_view)
            self._widget = _layout_class()(children, explorer=self)
            self._sync_controls()
            # The first picture is the one a saved notebook keeps in its widget
            # state: made once, so at the default (smaller) zlib level.
            if self._page is None:
                self._refresh(level=6)
        return self._widget

    # --- plumbing ----------------------------------------------------------------------
    @_serialised
    def _on_control(self, name, value):
        """A control moved: draw its value, or, while an update runs, keep only the latest for next."""
        if self._syncing:
            return
        self._pending[name] = value
        if self._busy:
            return
        self._busy = True
        try:
            while self._pending:
                pending, self._pending = self._pending, {}
                self.update(**self._changes_from(pending))
        finally:
            self._busy = False
            self._pending = {}

    def _changes_from(self, pending):
        """Parameter changes for several controls' values (a control may set part of a vector)."""
        changes = {}
        saved = self.params
        try:
            for name, value in pending.items():
                # _from_control reads self.params: let it see the earlier controls' changes.
                self.params = {**saved, **changes}
                changes.update(self._from_control(name, value))
        finally:
            self.params = saved
        return changes

    def _sync_controls(self):
        """Put the controls at the current parameters without re-entering update()."""
        if not self._controls:
            return
        self._syncing = True
        try:
            for name, value in self._control_values().items():
                if name in self._pending:
                    continue  # moved again meanwhile: its newer value is drawn next
                control = self._controls[name]
                if control.value != value:
                    control.value = value
        finally:
            self._syncing = False

    @_serialised
    def _refresh(self, level=_PNG_LEVEL):
        """Bring the live picture up to date: the page view's state, or the picture sent (nothing before the widget exists on Agg)."""
        if self._page is not None:
            try:
                background, frame = self._page_state(level)
            except _Unsupported:
                # Something the page cannot draw came up: send the whole picture as the background,
                # with an empty frame of its size (the page sizes its canvas by the frame).
                self._live_render()
                rows, cols = self.crop
                background = self._live_pixels_png(level)
                frame = {"width": cols.stop - cols.start, "height": rows.stop - rows.start, "ops": [], "buffers": []}
                self._live.invalidate()
            # One message: the page draws the frame and writes the readouts in one task.
            with self._page.hold_sync():
                if background is not None:
                    self._page.background = background
                self._page.frame = frame
                self._page.readout = self.readout_html()
            self.updates_drawn += 1
            return
        ipympl = _canvas_is_widget(self.fig)
        if not ipympl and self._view is None:
            return
        if ipympl and getattr(self.fig.canvas, "syncing_data_url", False):
            # No view in a browser yet (or none ever, under nbconvert): ipympl
            # would put the picture into its state as a data URL, which a view
            # opened later cannot draw; the view asks for its first picture itself.
            return
        self._live_render()
        if ipympl:
            self.fig.canvas.blit(self.fig.bbox)  # sends the changed pixels now
        else:
            self._view.value = self._live_pixels_png(level)
        if self._readout_view is not None:
            self._readout_view.value = self.readout_html()
        self.updates_drawn += 1

    @contextlib.contextmanager
    def _without_readouts(self):
        """The live frame (made on first use), with the readouts hidden meanwhile: the page shows them in HTML."""
        if self._live is None:
            moving = [a for a in self.artists.values() if all(a is not r for r in self._readouts.values())]
            self._live = _LiveFrame(self.fig, moving)
        shown = {name: a.get_visible() for name, a in self._readouts.items()}
        for a in self._readouts.values():
            a.set_visible(False)
        try:
            yield self._live
        finally:
            for name, a in self._readouts.items():
                a.set_visible(shown[name])
            self.fig.stale = False

    def _live_render(self):
        """Leave the current picture in the Agg buffer, redrawing only what moved, without the readouts."""
        with self._without_readouts() as live:
            drawn = live.full_renders
            live.render(self._static_key())
            if self.crop is None or live.full_renders != drawn:
                self.crop = self._content_crop(self.crop)

    def _page_state(self, level=_PNG_LEVEL):
        """The page view's new state: (background PNG, or None if it is unchanged; frame).

        The background (the figure without its moving artists, cropped) is
        encoded only when it was drawn again; the frame is the moving
        artists recorded in the crop's pixels (:meth:`_LiveFrame.record`).
        """
        with self._without_readouts() as live:
            background = None
            drew = live.background(self._static_key())
            if drew or self.crop is None:
                self.crop = self._content_crop(self.crop)
            if drew or live.full_renders != self._page_sent:
                if not drew:  # drawn for live_png() meanwhile: the buffer may hold the moving artists
                    self.fig.canvas.restore_region(live._background)
                self._page_sent = live.full_renders
                rows, cols = self.crop
                pixels = np.asarray(self.fig.canvas.buffer_rgba())[rows, cols]
                background = _encode_png(pixels, level, drop_alpha=level >= 6)
            rows, cols = self.crop
            recorder = live.record((rows.start, cols.start))
        return background, recorder.frame(cols.stop - cols.start, rows.stop - rows.start)

    def _content_crop(self, previous=None):
        """Rows and columns of the figure that hold something besides the readouts (a few pixels of margin).

        Each axes' box and its tight box (titles, tick labels, 3-D contents) and
        the other figure texts: with the readouts in HTML, the band they took
        in the figure is blank, and is neither encoded nor sent. The crop only
        grows (it is joined with ``previous``), so that the picture keeps its
        size in the page while the limits move.
        """
        renderer = self.fig.canvas.get_renderer()
        boxes = []
        for ax in self.fig.axes:
            boxes += [ax.bbox, ax.get_tightbbox(renderer)]
        boxes += [t.get_window_extent(renderer) for t in self.fig.texts if t.get_visible() and t.get_text()]
        H, W = int(round(self.fig.bbox.height)), int(round(self.fig.bbox.width))
        if not boxes:
            return slice(0, H), slice(0, W)
        x0 = min(b.x0 for b in boxes if b is not None)
        x1 = max(b.x1 for b in boxes if b is not None)
        y0 = min(b.y0 for b in boxes if b is not None)
        y1 = max(b.y1 for b in boxes if b is not None)
        pad = 4
        cols = slice(max(0, int(np.floor(x0)) - pad), min(W, int(np.ceil(x1)) + pad))
        rows = slice(max(0, H - int(np.ceil(y1)) - pad), min(H, H - int(np.floor(y0)) + pad))
        if previous is not None:
            rows = slice(min(rows.start, previous[0].start), max(rows.stop, previous[0].stop))
            cols = slice(min(cols.start, previous[1].start), max(cols.stop, previous[1].stop))
        return rows, cols

    def _live_pixels_png(self, level=_PNG_LEVEL):
        rows, cols = self.crop
        # The alpha is kept for speed, but dropped from the first picture (level 6), which
        # the notebook keeps in its widget state: there bytes count, not time.
        return _encode_png(np.asarray(self.fig.canvas.buffer_rgba())[rows, cols], level, drop_alpha=level >= 6)

    def live_png(self):
        """The picture the live view shows now, as PNG bytes (what :attr:`widget` sends).

        The figure cropped to :attr:`crop` and without the readouts, which the
        view shows in HTML (:meth:`readout_html`).
        """
        self._live_render()
        return self._live_pixels_png()

    def readout_html(self):
        """The readouts (the figure's texts among the artists) as HTML, top to bottom, left to right."""
        blocks = []
        for a in sorted(self._readouts.values(), key=lambda t: (-t.get_position()[1], t.get_position()[0])):
            if a.get_text():
                colour = to_hex(a.get_color())
                blocks.append(
                    f'<pre style="margin:0 0 4px 0;line-height:1.25;font-size:12px;color:{colour}">'
                    f"{html.escape(a.get_text())}</pre>"
                )
        return "".join(blocks)

    def draw(self):
        """Render the figure now (on Agg: into its pixel buffer) and return it."""
        self.fig.canvas.draw()
        return self.fig

    def close(self):
        """Release the figure (under ipympl it is registered with pyplot until closed)."""
        if _canvas_is_widget(self.fig):
            import matplotlib.pyplot as plt

            plt.close(self.fig)

    def __repr__(self):
        settings = ", ".join(f"{k}={_short(v)}" for k, v in self.params.items())
        return f"{type(self).__name__}({settings})"


_LAYOUT = None


def _layout_class():
    """A VBox whose text repr names the explorer instead of listing every child's state.

    The default repr of a widget tree includes the Image's PNG (tens of
    kilobytes) and would be saved as the cell's text/plain output
    and compared by nbval; the explorer's own repr is short and deterministic.
    """
    global _LAYOUT
    if _LAYOUT is None:
        import ipywidgets

        class ExplorerLayout(ipywidgets.VBox):
            def __init__(self, children, explorer):
                super().__init__(children)
                self._explorer_repr = repr(explorer)

            def __repr__(self):
                return f"<widget of {self._explorer_repr}>"

        _LAYOUT = ExplorerLayout
    return _LAYOUT


def _short(v):
    if isinstance(v, np.ndarray):
        return "(" + ", ".join(f"{x:.4g}" for x in v) + ")"
    if isinstance(v, float):
        return f"{v:.4g}"
    return repr(v)


def _slider(description, value, lo, hi, step, fmt=".2f"):
    import ipywidgets as w

    return w.FloatSlider(
        value=value,
        min=lo,
        max=hi,
        step=step,
        description=description,
        readout_format=fmt,
        continuous_update=True,
        style={"description_width": "initial"},
    )


def _log_slider(description, value, lo, hi, fmt=".3g"):
    import ipywidgets as w

    return w.FloatLogSlider(
        value=value,
        base=10,
        min=np.log10(lo),
        max=np.log10(hi),
        step=0.01,
        description=description,
        readout_format=fmt,
        style={"description_width": "initial"},
    )
