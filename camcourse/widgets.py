"""Interactive explorers for the lectures: each idea of the notes under a slider.

One class per topic, each a thin UI over the library:

- :class:`ApertureExplorer`     §1.1: f-number, aperture, exposure, circle of confusion, depth of field
- :class:`DistortionExplorer`   §1.2, §2.1: pincushion and barrel distortion, the smaller-sensor remedy
- :class:`CameraExplorer`       §2, eq. (1)-(3): world and camera frames, the image of a target
- :class:`RotationExplorer`     App. B: Rodrigues' construction and the half-open rotation ball
- :class:`CalibrationExplorer`  §2.2, App. C: linear and refined calibration, residuals, uncertainty
- :class:`SensorExplorer`       App. A: exposure time, ISO, aperture, noise and clipping
- :class:`BayerExplorer`        App. A: Bayer mosaic, demosaicing and its artefacts

How an explorer works
---------------------
An explorer builds its matplotlib figure **once** and keeps handles to its
artists in ``explorer.artists``. Moving a control calls :meth:`Explorer.update`,
which checks the new settings, recomputes (``explorer.values`` holds the
numbers shown, e.g. ``values["dof_near"]``) and changes the artists in place
(``set_data``, ``set_offsets``, ``set_text``, ...), never clearing an axes. So
the logic runs without a browser::

    ex = ApertureExplorer()
    ex.update(f_number=8).values["dof_far"]

and ``ex.widget`` is the ipywidgets layout for a notebook: the controls,
wired with ``observe`` to :meth:`~Explorer.update`, above the figure.

Backends
--------
Both notebook modes are supported, and the mode is picked when the explorer is
made:

- ``%matplotlib widget`` (ipympl): the figure is made with
  ``matplotlib.pyplot.figure`` (inside ``pyplot.ioff()``, so it is not shown a
  second time at the end of the cell) and ``fig.canvas``, an ipywidget, is
  placed in the layout. An update redraws into the canvas and pushes the
  picture (``canvas.blit``) from the same kernel call, without the round trip
  through the browser that ``draw_idle`` costs.
- any other backend (inline, Agg in tests): the figure is a plain
  ``matplotlib.figure.Figure`` with an Agg canvas, not registered with pyplot,
  and the layout holds an ``ipywidgets.Image`` whose value (a PNG, sent as a
  binary buffer) is replaced after each update; the browser only swaps the
  ``src`` of one ``<img>``. Setting the widget's state sends no display
  message from the cell, so the saved notebook holds only the widget view
  (and the PNG in the widget state).

Either way the layout's text repr is the explorer's repr (short and
deterministic, for ``nbval``), not the default repr of the widget tree, which
would carry the PNG. ``explorer.fig`` shown on its own (the notebooks' static
copy for readers without a kernel) is a complete, ordinary drawing.

Live pictures
-------------
Measured in Chromium (``benchmarks/bench_browser.py``), the time from a key
press to new pixels went mostly to drawing the whole figure, encoding it and
rebuilding the page's output. So an update of a live explorer:

- redraws only what moves: the figure without ``explorer.artists`` is drawn
  once and kept as a background; an update restores it and draws the
  artists, plus any fixed artist above and overlapping them, in the figure's
  own order (:class:`_LiveFrame`). Limits, titles, 3-D view or figure size
  changing (:meth:`Explorer._static_key`) redraw the background, so the
  explorers keep them fixed while a slider moves (the Bayer zoom magnifies
  its crop within a fixed frame); fixed texts sit below the moving lines
  (zorder 1) and moving labels are glyph markers, made once;
- leaves out the readouts: the figure texts among ``explorer.artists``
  (the numbers that change on every update, which FreeType would lay out
  and render glyph by glyph on each redraw) are shown as HTML beside the
  picture, and the picture is cropped to what the figure draws besides them
  (``explorer.crop``); the static figure keeps them;
- encodes the PNG straight from the Agg buffer, with its own writer
  (unfiltered rows, zlib level 1: a third of the time of Pillow's encoder
  for about the same size), also for ipympl's pushed pictures;
- is coalesced: control changes arriving while an update runs are merged,
  and only the latest values are drawn next. Across the comm, ipywidgets
  already keeps at most one change per control in flight and sends the
  latest when it finishes, so after a drag the final value is drawn at most
  one update after the release.

Figures are 8 x 3.5 inches at 100 dpi, shown at their natural size (one
figure pixel per CSS pixel), so that an update, drawing included, takes a few
tens of milliseconds (``benchmarks/bench_widgets.py``).

Conventions (shapes, units, frames) are those of ``docs/conventions.md``.
"""

from __future__ import annotations

import dataclasses
import html
import io
import struct
import textwrap
import zlib

import matplotlib
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import to_hex
from matplotlib.figure import Figure
from matplotlib.text import Text

from . import calibration, color, distortion, imaging, optics, rotation, scenes, sensor, targets
from ._validate import (
    DegenerateConfigurationError,
    as_float_array,
    as_int_in_range,
    as_scalar_in_range,
)
from .camera import Camera

__all__ = [
    "Explorer",
    "ApertureExplorer",
    "DistortionExplorer",
    "CameraExplorer",
    "RotationExplorer",
    "CalibrationExplorer",
    "SensorExplorer",
    "BayerExplorer",
    "ipympl_active",
]

FIGSIZE = (8.0, 3.5)
_DPI = 100


# --------------------------------------------------------------------------------------
# Figure and backend plumbing
# --------------------------------------------------------------------------------------

def ipympl_active() -> bool:
    """True when matplotlib's backend is ipympl (``%matplotlib widget``).

    Course machinery rather than a part of the notes: every explorer of this
    module (§1.1 to App. C) calls it when it is made, to choose between a live
    ipympl canvas and a PNG redrawn after each update (module docstring,
    "Backends"). The backend is read without triggering matplotlib's automatic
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


def _new_figure(figsize):
    """The figure of an explorer: a pyplot figure under ipympl, else a free Agg figure."""
    if ipympl_active():
        import matplotlib.pyplot as plt

        # ioff: the canvas widget goes into the explorer's layout; without it
        # ipympl would also show the figure on its own at the end of the cell.
        with plt.ioff():
            fig = plt.figure(figsize=figsize, dpi=_DPI)
        canvas = fig.canvas
        for attr, value in (("header_visible", False), ("resizable", False)):
            if hasattr(canvas, attr):
                setattr(canvas, attr, value)
        if hasattr(canvas, "get_diff_image"):
            canvas.get_diff_image = lambda: _ipympl_diff_image(canvas)
        return fig
    fig = Figure(figsize=figsize, dpi=_DPI)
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


def _encode_png(pixels, level=_PNG_LEVEL) -> bytes:
    """PNG bytes of an (H, W, 4) uint8 RGBA buffer (the Agg canvas), without metadata.

    Written here rather than by Pillow, whose encoder tries every PNG row
    filter on every row: a figure is mostly flat colour, which deflate packs
    well unfiltered, so the row filter buys a few per cent of size for three
    times the time. An opaque buffer (every figure here) is stored as RGB,
    a quarter fewer bytes to deflate and to send.
    """
    pixels = np.asarray(pixels)
    if pixels.ndim != 3 or pixels.shape[2] != 4 or pixels.dtype != np.uint8:
        raise ValueError(f"pixels must be an (H, W, 4) uint8 array, got {pixels.dtype} {pixels.shape}")
    if (pixels[..., 3] == 255).all():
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
    return (b"\x89PNG\r\n\x1a\n" + _png_chunk(b"IHDR", header)
            + _png_chunk(b"IDAT", zlib.compress(rows.tobytes(), level)) + _png_chunk(b"IEND", b""))


def _ipympl_diff_image(canvas):
    """ipympl's picture update, encoded by :func:`_encode_png` at ``_PNG_LEVEL``.

    Does what matplotlib's ``FigureCanvasWebAggCore.get_diff_image`` does
    (the whole picture when its size changed or it has transparency, else
    only the changed pixels over transparent ones, which the browser
    composites over its last picture), whose Pillow encoder at the default
    zlib level is most of the kernel's cost of a pushed picture.
    """
    if not canvas._png_is_old:
        return None
    pixels = np.asarray(canvas.get_renderer().buffer_rgba())
    words = pixels.view(np.uint32)[..., 0]
    last = getattr(canvas, "_last_buff", None)
    if canvas._force_full or last is None or last.shape != words.shape or (pixels[..., 3] != 255).any():
        canvas.set_image_mode("full")
        out = pixels
    else:
        canvas.set_image_mode("diff")
        out = np.where((words != last)[..., None], pixels, 0).astype(np.uint8)
    canvas._last_buff = words.copy()
    canvas._force_full = canvas._png_is_old = False
    return _encode_png(out)


def _agg_draw(canvas):
    """Render the figure into the Agg buffer only (under ipympl, without sending a picture)."""
    FigureCanvasAgg.draw(canvas)


def _overlaps(a, b) -> bool:
    return not (a.x1 <= b.x0 or b.x1 <= a.x0 or a.y1 <= b.y0 or b.y1 <= a.y0)


class _LiveFrame:
    """Redraw of a figure in which only some artists move: a kept background plus those artists.

    Course machinery, not a part of the notes (the module docstring, "Live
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
        self.full_renders = 0

    def invalidate(self):
        self._background = None

    def render(self, key=None):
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
            self.full_renders += 1
        else:
            canvas.restore_region(self._background)
        renderer = canvas.get_renderer()
        for artist in self._order:
            artist.draw(renderer)  # draw() itself skips an invisible artist
        self.fig.stale = False

    def _raised(self, parent, renderer):
        """``parent``'s children drawn per frame, in draw order: the dynamic ones and the fixed ones above them."""
        from matplotlib.axes import Axes
        from matplotlib.axis import Axis

        kids = [c for c in parent.get_children() if c is not parent.patch and not
                (parent is self.fig and isinstance(c, Axes))]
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


# --------------------------------------------------------------------------------------
# Parameter checks (one line per parameter in each explorer)
# --------------------------------------------------------------------------------------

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
        arr = as_float_array(v, name)
        if arr.shape != (n,):
            raise ValueError(f"{name} must have shape ({n},), got {arr.shape}")
        if bound is not None and np.any(np.abs(arr) > bound):
            raise ValueError(f"{name} entries must be in [-{bound:g}, {bound:g}], got {arr.tolist()}")
        return arr.astype(float).copy()
    return check


# --------------------------------------------------------------------------------------
# The base class
# --------------------------------------------------------------------------------------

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
    >>> ex = DistortionExplorer(k1=0.1)
    >>> line = ex.artists["grid"]
    >>> ex.update(k1=-0.1).values["kind"], ex.artists["grid"] is line
    ('barrel', True)
    >>> ex.update(k3=0.1)
    Traceback (most recent call last):
    ...
    ValueError: DistortionExplorer has no parameter 'k3'; expected one of k1, k2, crop, half_field, resolution
    """

    figsize = FIGSIZE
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
        self._view = None       # the ipywidgets.Image of the inline backend
        self._live = None       # the _LiveFrame, made on the first live picture
        self._syncing = False
        self._pending = {}      # control -> latest value, not drawn yet
        self._busy = False
        self.updates_drawn = 0  # live pictures made (each coalesced batch of control moves makes one)
        self.fig = _new_figure(self.figsize)
        self._build()
        # Figure texts among the artists (the numeric readouts): the live view
        # shows them as HTML beside the picture, matplotlib draws them only in
        # the static figure (module docstring, "Live pictures").
        self._readouts = {name: a for name, a in self.artists.items()
                          if isinstance(a, Text) and a in self.fig.texts}
        self._readout_view = None  # the ipywidgets.HTML of the readouts
        self.crop = None           # (rows, columns) slices of the live picture, set when it is drawn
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
            key += [tuple(ax.viewLim.bounds), tuple(ax.get_position().bounds), ax.get_xscale(),
                    ax.get_yscale(), tuple(ax.get_title(loc) for loc in ("left", "center", "right"))]
            if hasattr(ax, "get_proj"):
                key += [tuple(ax.get_w_lims()), ax.elev, ax.azim, getattr(ax, "roll", 0)]
        return key

    # --- public ------------------------------------------------------------------------
    def _check_names(self, params):
        unknown = sorted(set(params) - set(self._defaults))
        if unknown:
            raise ValueError(f"{type(self).__name__} has no parameter {unknown[0]!r}; "
                             f"expected one of {', '.join(self._defaults)}")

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

        Under ipympl the figure is ``fig.canvas`` itself; otherwise an
        ``ipywidgets.Image`` holding a PNG of the figure, replaced after
        every update. Built on first access and cached.
        """
        if self._widget is None:
            import ipywidgets as w

            self._controls = self._make_controls()
            for name, control in self._controls.items():
                control.observe(lambda change, name=name: self._on_control(name, change["new"]),
                                names="value")
            if _canvas_is_widget(self.fig):
                view = self.fig.canvas
                # The view's own requests for a picture (when it opens, after a
                # resize) get the live picture too: without the readouts, which
                # it shows beside it, and without a full redraw.
                view.handle_draw = lambda event: self._refresh()
            else:
                self._view = view = w.Image(format="png")
            boxes = list(self._controls.values())
            per_column = 4 if len(boxes) > 6 else 3
            columns = [w.VBox(boxes[i:i + per_column]) for i in range(0, len(boxes), per_column)]
            children = [w.HBox(columns), view]
            if self._readouts:
                self._readout_view = w.HTML()
                if self._readouts_beside:
                    children[1] = w.HBox([view, self._readout_view])
                else:
                    children.insert(1, self._readout_view)
            self._widget = _layout_class()(children, explorer=self)
            self._sync_controls()
            # The first picture is the one a saved notebook keeps in its widget
            # state: made once, so at the default (smaller) zlib level.
            self._refresh(level=6)
        return self._widget

    # --- plumbing ----------------------------------------------------------------------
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

    def _refresh(self, level=_PNG_LEVEL):
        """Bring the live picture up to date (nothing to do before the widget exists on Agg)."""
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

    def _live_render(self):
        """Leave the current picture in the Agg buffer, redrawing only what moved, without the readouts."""
        if self._live is None:
            moving = [a for a in self.artists.values() if all(a is not r for r in self._readouts.values())]
            self._live = _LiveFrame(self.fig, moving)
        shown = {name: a.get_visible() for name, a in self._readouts.items()}
        for a in self._readouts.values():
            a.set_visible(False)
        try:
            drawn = self._live.full_renders
            self._live.render(self._static_key())
            if self.crop is None or self._live.full_renders != drawn:
                self.crop = self._content_crop(self.crop)
        finally:
            for name, a in self._readouts.items():
                a.set_visible(shown[name])
        self.fig.stale = False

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
        return _encode_png(np.asarray(self.fig.canvas.buffer_rgba())[rows, cols], level)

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
                blocks.append(f'<pre style="margin:0 0 4px 0;line-height:1.25;font-size:12px;color:{colour}">'
                              f"{html.escape(a.get_text())}</pre>")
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
    return w.FloatSlider(value=value, min=lo, max=hi, step=step, description=description,
                         readout_format=fmt, continuous_update=True,
                         style={"description_width": "initial"})


def _log_slider(description, value, lo, hi, fmt=".3g"):
    import ipywidgets as w
    return w.FloatLogSlider(value=value, base=10, min=np.log10(lo), max=np.log10(hi), step=0.01,
                            description=description, readout_format=fmt,
                            style={"description_width": "initial"})


# --------------------------------------------------------------------------------------
# §1.1 Aperture, exposure, depth of field
# --------------------------------------------------------------------------------------

class ApertureExplorer(Explorer):
    """Aperture, exposure and depth of field of a thin lens (§1.1, Figures 1 and 2).

    Parameters
    ----------
    f_number : float in [1, 64]
        ``n = f / a``.
    focus_distance : float in [100, 100000]
        Distance ``s`` of the plane in focus, mm; must exceed ``focal_length``
        (950 by default: the black-and-white book of the scene).
    focal_length : float in [4, 600]
        ``f``, mm.
    coc : float in (0, 1]
        Acceptable circle of confusion on the sensor, mm (0.03 for a 24 x 16 mm sensor).
    reference_f_number : float in [1, 64]
        The exposure time is reported relative to this f-number
        (4.2, the wide aperture of Figure 1(b)).
    sensor_width : float in (0, 100]
        Width of the sensor the scene image covers, mm; sets the pixel pitch
        that converts blur circles to pixels.
    wavelength : float in (0, 0.002]
        Wavelength of the light, mm (5.5e-4, green); sets the Airy disk
        :func:`~camcourse.optics.airy_diameter` (footnotes 2 and 4).

    Shown: the blur-circle diameter against object distance
    (:func:`~camcourse.optics.circle_of_confusion`), the acceptable level
    ``coc`` and the depth-of-field band between
    :func:`~camcourse.optics.depth_of_field`'s near and far limits (light
    green, defocus alone); the Airy disk (purple dashed), the total blur
    :func:`~camcourse.optics.combined_blur` of both (black) and the zone where
    that total stays below ``coc`` (dark green, ``depth_of_field(...,
    wavelength=...)``: empty once the Airy disk alone exceeds ``coc``); the
    bookshelf of Figures 1(b) and 1(c) (:func:`camcourse.scenes.bookshelf`,
    eight books from 0.7 m to 9 m, in grey) rendered with
    :func:`~camcourse.optics.blur_by_depth`
    (defocus only: the 160-pixel scene's pixels are far larger than the
    Airy disk).
    The scene's framing is kept fixed when the focal length changes (only the
    blur follows the lens), so the effect of each setting on focus is seen on
    its own. Blur circles wider than 32 pixels (a fifth of the 160-pixel
    scene, which is then a uniform smear anyway) are drawn 32 pixels wide, so
    that extreme settings stay quick; ``values["layer_blur_px"]`` reports the
    true diameters.

    ``values``: ``aperture_diameter`` (mm), ``exposure_ratio`` (times the
    exposure at ``reference_f_number``), ``dof_near``, ``dof_far`` (mm,
    ``inf`` beyond the hyperfocal distance), ``hyperfocal`` (mm),
    ``layer_depths`` and ``layer_blur_px`` (the scene's layers and their blur
    diameters in pixels), ``image`` (the rendered scene), ``airy_diameter``
    (mm), ``sharp_near``, ``sharp_far`` (mm, the depth of field with
    diffraction; NaN when nothing is sharp).

    Examples
    --------
    >>> ex = ApertureExplorer(f_number=4, focus_distance=2000, focal_length=50)
    >>> wide = ex.values["dof_far"] - ex.values["dof_near"]
    >>> narrow = ex.update(f_number=16).values["dof_far"] - ex.values["dof_near"]
    >>> bool(narrow > wide), round(ex.values["exposure_ratio"], 1)      # (16 / 4.2)^2
    (True, 14.5)
    >>> ex = ApertureExplorer(f_number=29, focus_distance=1500, coc=0.02)   # the notes' f/29
    >>> round(ex.values["airy_diameter"], 3), bool(np.isnan(ex.values["sharp_near"]))
    (0.039, True)
    """

    figsize = (10.0, 4.4)

    _defaults = {"f_number": 4.0, "focus_distance": 950.0, "focal_length": 50.0, "coc": 0.03,
                 "reference_f_number": 4.2, "sensor_width": 23.6, "wavelength": optics.GREEN_WAVELENGTH_MM}
    _checks = {
        "f_number": _real("f_number", 1.0, 64.0),
        "focus_distance": _real("focus_distance", 100.0, 1e5),
        "focal_length": _real("focal_length", 4.0, 600.0),
        "coc": _real("coc", 0.0, 1.0, lo_open=True),
        "reference_f_number": _real("reference_f_number", 1.0, 64.0),
        "sensor_width": _real("sensor_width", 0.0, 100.0, lo_open=True),
        "wavelength": _real("wavelength", 0.0, 0.002, lo_open=True),
    }
    _DEPTH_RANGE = (300.0, 30000.0)
    _MAX_BLUR_PX = 32.0

    @staticmethod
    def _shelf():
        """The bookshelf of Figures 1(b) and 1(c) (:func:`camcourse.scenes.bookshelf`), smaller and in grey.

        160 columns of books 18 to 26 columns wide, 0.7 m to 9 m away: eight
        depth layers, so that an update's blur (one convolution per layer,
        a third of the cost of RGB in grey) stays near 10 ms.
        """
        rgb, depth, book_depths, focus_book = scenes.bookshelf((96, 160), 700.0, 9000.0, (18, 27), seed=0)
        return rgb @ scenes.LUMA, depth, book_depths, focus_book

    def _validate(self, params):
        if params["focus_distance"] <= params["focal_length"]:
            raise ValueError(f"focus_distance must exceed focal_length ({params['focal_length']:g} mm), "
                             f"got {params['focus_distance']:g} mm")
        return params

    def _build(self):
        self.scene, self.depth, self.layer_depths, self.focus_book = self._shelf()
        self.curve_depths = np.geomspace(*self._DEPTH_RANGE, 240)
        fig = self.fig
        ax = fig.add_axes([0.08, 0.12, 0.46, 0.58])
        ax.set_xscale("log")
        ax.set_xlim(self._DEPTH_RANGE[0] / 1000, self._DEPTH_RANGE[1] / 1000)
        # Fixed ticks and no minor ones: a log axis otherwise lays out dozens
        # of ticks on every redraw.
        ticks = [0.3, 0.5, 1, 2, 5, 10, 20]
        ax.set_xticks(ticks, [f"{t:g}" for t in ticks])
        ax.xaxis.set_minor_locator(matplotlib.ticker.NullLocator())
        ax.tick_params(labelsize=10)
        ax.set_xlabel("object distance (m)", fontsize=10)
        ax.set_ylabel("blur diameter (mm)", fontsize=10)
        a = self.artists
        a["band"] = ax.axvspan(1.0, 2.0, color="tab:green", alpha=0.18, lw=0)
        a["sharp_band"] = ax.axvspan(1.0, 2.0, color="tab:green", alpha=0.35, lw=0)
        (a["curve"],) = ax.plot([], [], color="tab:blue", lw=1.5)
        (a["airy_line"],) = ax.plot(np.array(self._DEPTH_RANGE) / 1000, [0, 0], ls="--",
                                    color="tab:purple", lw=1.2)
        (a["total_curve"],) = ax.plot([], [], color="k", lw=1.5)
        (a["coc_line"],) = ax.plot(np.array(self._DEPTH_RANGE) / 1000, [0, 0], "k--", lw=0.8)
        (a["focus_line"],) = ax.plot([1, 1], [0, 1], color="tab:red", lw=0.8)
        (a["layers"],) = ax.plot([], [], "o", ms=4, color="tab:orange")
        # Direct labels instead of a legend (a legend is the costliest artist here).
        # Clipped to the axes (where it always is): an unclipped moving artist
        # could be anywhere, and every fixed one drawn after it, such as the
        # two-line key above the axes, would be redrawn with it on each update.
        a["coc_label"] = ax.text(0.99, 0.0, "acceptable ", ha="right", va="bottom", fontsize=10,
                                 transform=ax.get_yaxis_transform(), clip_on=True)
        ax.text(0.0, 1.02, "blue: defocus, purple: diffraction, black: both;\n"
                "green: sharp by defocus alone, dark green: sharp", ha="left", va="bottom",
                fontsize=10, transform=ax.transAxes)
        self.ax_curve = ax
        ax_img = fig.add_axes([0.57, 0.06, 0.42, 0.70])
        ax_img.set_axis_off()
        a["image"] = ax_img.imshow(self.scene, cmap="gray", vmin=0, vmax=1, interpolation="nearest",
                                   interpolation_stage="data")
        a["title"] = fig.text(0.01, 0.985, "", va="top", fontsize=10, family="monospace")
        self.ax_image = ax_img

    def _compute(self):
        p = self.params
        f, n, s, c = p["focal_length"], p["f_number"], p["focus_distance"], p["coc"]
        near, far = optics.depth_of_field(f, n, s, c)
        pitch = p["sensor_width"] / self.scene.shape[1]
        self.values = {
            "aperture_diameter": optics.aperture_diameter(f, n),
            "exposure_ratio": optics.exposure_ratio(p["reference_f_number"], n),
            "dof_near": near,
            "dof_far": far,
            "hyperfocal": optics.hyperfocal_distance(f, n, c),
            "curve": optics.circle_of_confusion(f, n, s, self.curve_depths),
            "layer_depths": self.layer_depths,
            "layer_coc": optics.circle_of_confusion(f, n, s, self.layer_depths),
            "pixel_pitch": pitch,
            "airy_diameter": optics.airy_diameter(n, p["wavelength"]),
        }
        self.values["total_curve"] = optics.combined_blur(self.values["curve"], self.values["airy_diameter"])
        self.values["sharp_near"], self.values["sharp_far"] = optics.depth_of_field(
            f, n, s, c, wavelength=p["wavelength"])
        # Blur circles wider than _MAX_BLUR_PX smear the small scene into a
        # uniform grey anyway, and cost a large convolution each: draw layers
        # beyond the depths where the blur reaches that size (the limits of
        # depth_of_field for that "acceptable" circle) as if they were there.
        near_cap, far_cap = optics.depth_of_field(f, n, s, self._MAX_BLUR_PX * pitch)
        depth = np.clip(self.depth, near_cap, far_cap)
        self.values["image"] = optics.blur_by_depth(self.scene, depth, f, n, s, pitch)
        self.values["layer_blur_px"] = self.values["layer_coc"] / pitch

    def _render(self):
        p, v, a = self.params, self.values, self.artists
        c = p["coc"]
        top = 8 * c
        self.ax_curve.set_ylim(0, top)
        a["curve"].set_data(self.curve_depths / 1000, v["curve"])
        a["coc_line"].set_ydata([c, c])
        a["coc_label"].set_y(c)
        a["focus_line"].set_data([p["focus_distance"] / 1000] * 2, [0, top])
        a["layers"].set_data(self.layer_depths / 1000, v["layer_coc"])
        a["airy_line"].set_ydata([v["airy_diameter"]] * 2)
        a["total_curve"].set_data(self.curve_depths / 1000, v["total_curve"])
        far = min(v["dof_far"], self._DEPTH_RANGE[1] * 10)
        _set_span(a["band"], v["dof_near"] / 1000, far / 1000)
        nothing_sharp = np.isnan(v["sharp_near"])
        sharp_far = min(v["sharp_far"], self._DEPTH_RANGE[1] * 10)
        _set_span(a["sharp_band"], *((1.0, 1.0) if nothing_sharp
                                      else (v["sharp_near"] / 1000, sharp_far / 1000)))
        a["image"].set_data(v["image"])
        if nothing_sharp:
            far_txt = "nothing (diffraction)"
        else:
            far_txt = "inf" if np.isinf(v["sharp_far"]) else f"{v['sharp_far'] / 1000:.2f} m"
            far_txt = f"{v['sharp_near'] / 1000:.2f} m - {far_txt}"
        # Short texts: every glyph is re-rendered on each redraw.
        a["title"].set_text(
            f"{p['focal_length']:.0f} mm f/{p['f_number']:.3g}: a = {v['aperture_diameter']:.1f} mm, "
            f"exposure x{v['exposure_ratio']:.3g} vs f/{p['reference_f_number']:g}, "
            f"Airy {v['airy_diameter'] * 1000:.0f} um\n"
            f"focus {p['focus_distance'] / 1000:.2f} m, c = {c:g} mm: sharp {far_txt}\n"
            f"(defocus alone: H = {v['hyperfocal'] / 1000:.1f} m)")

    def _make_controls(self):
        return {
            "f_number": _log_slider("f-number n", self.params["f_number"], 1.4, 32, ".2g"),
            "focus_distance": _log_slider("focus (mm)", self.params["focus_distance"], 300, 20000, ".4g"),
            "focal_length": _slider("focal length (mm)", self.params["focal_length"], 18, 135, 1, ".0f"),
        }


# --------------------------------------------------------------------------------------
# §1.2, §2.1 Radial distortion
# --------------------------------------------------------------------------------------

class DistortionExplorer(Explorer):
    """Radial distortion of a grid and a checkerboard, and the smaller-sensor remedy (§1.2, §2.1, Figure 3).

    The lens is fixed; its full image circle is used by a sensor whose half
    field is ``half_field`` canonical units (0.6 x 0.4: a 23.6 x 15.8 mm sensor
    behind an 20 mm lens, as on the D200 of Figure 1). A sensor ``crop``
    times smaller (the notes' "1/2 inch" sensor is about 3.7) sees only the
    centre of that field, with the same number of pixels, ``resolution``.

    Parameters
    ----------
    k1, k2 : float in [-1, 1]
        Distortion coefficients of ``delta(r) = 1 + k1 r^2 + k2 r^4``.
    crop : float in [1, 10]
        Sensor crop factor.
    half_field : (2,) array
        Half width and half height of the full-size sensor, canonical units.
    resolution : (2,) array
        Sensor size in pixels (columns, rows).

    Shown: the distorted grid (over the undistorted one, dashed) and a
    checkerboard photographed through the lens: each pixel ``xi`` shows the
    board at ``x = d^-1(S^-1 (xi - pi))`` (:func:`camcourse.distortion.undistort`);
    pixels that no scene point reaches (beyond the radius where barrel
    distortion folds over) are left blank.

    ``values``: ``kind`` (``"pincushion"``, ``"barrel"``, ``"mixed"`` or
    ``"none"``: the sign of ``delta(r) - 1`` over the sensor), ``max_displacement``
    (pixels, the largest ``|d(x) - x|`` on the sensor), ``corner_radius``
    (canonical radius of the sensor's corner), ``s`` (pixels per canonical unit).

    Examples
    --------
    At the corner, radius ``|(0.6, 0.4)| = 0.721``, a point moves out by
    ``k1 r^3 = 0.075`` canonical units, 37.5 pixels at 500 pixels per unit; a
    sensor 3.7 times smaller (the notes' "1/2 inch") sees ``3.7^2`` times less:

    >>> ex = DistortionExplorer(k1=0.2, k2=0.0)
    >>> ex.values["kind"], round(ex.values["max_displacement"], 2)
    ('pincushion', 37.5)
    >>> round(ex.update(crop=3.7).values["max_displacement"], 2)
    2.74
    >>> ex.update(k1=-0.2).values["kind"]
    'barrel'
    """

    _defaults = {"k1": 0.2, "k2": 0.0, "crop": 1.0, "half_field": (0.6, 0.4), "resolution": (600, 400)}
    _checks = {
        "k1": _real("k1", -1.0, 1.0),
        "k2": _real("k2", -1.0, 1.0),
        "crop": _real("crop", 1.0, 10.0),
        "half_field": _vector("half_field", 2),
        "resolution": _vector("resolution", 2),
    }
    _GRID = (13, 9)          # lines across and down the sensor
    _SQUARES = (12, 8)       # checkerboard cells across the sensor
    _IMAGE = (96, 144)       # rendered checkerboard pixels (rows, columns): 12 per cell

    def _validate(self, params):
        if np.any(params["half_field"] <= 0) or np.any(params["resolution"] < 2):
            raise ValueError("half_field must be positive and resolution at least (2, 2), got "
                             f"{params['half_field'].tolist()} and {params['resolution'].tolist()}")
        return params

    def _geometry(self):
        p = self.params
        half = p["half_field"] / p["crop"]           # canonical half extent of the sensor
        res = p["resolution"]
        s = res[0] / (2 * half[0])                   # square pixels
        pi = (res - 1) / 2
        return half, s, pi

    def _build(self):
        fig = self.fig
        a = self.artists
        W, H = self.params["resolution"]
        self.ax_grid = fig.add_axes([0.04, 0.1, 0.44, 0.72])
        self.ax_board = fig.add_axes([0.53, 0.1, 0.44, 0.72])
        for ax, title in ((self.ax_grid, "grid"), (self.ax_board, "checkerboard")):
            ax.set_xlim(-0.5 - 0.12 * W, W - 0.5 + 0.12 * W)
            ax.set_ylim(H - 0.5 + 0.12 * H, -0.5 - 0.12 * H)   # rows grow downwards
            ax.set_aspect("equal")
            ax.set_xticks([])
            ax.set_yticks([])
            ax.set_title(title, fontsize=8)
        border = np.array([[-0.5, -0.5], [W - 0.5, -0.5], [W - 0.5, H - 0.5], [-0.5, H - 0.5], [-0.5, -0.5]])
        self.ax_grid.plot(*border.T, color="0.3", lw=0.8)
        self.ax_board.plot(*border.T, color="0.3", lw=0.8)
        (a["reference"],) = self.ax_grid.plot([], [], color="0.7", lw=0.6, ls="--")
        (a["grid"],) = self.ax_grid.plot([], [], color="tab:blue", lw=1.0)
        a["board"] = self.ax_board.imshow(np.zeros(self._IMAGE), cmap="gray", vmin=0, vmax=1,
                                          extent=(-0.5, W - 0.5, H - 0.5, -0.5),
                                          interpolation="nearest",
                                   interpolation_stage="data")
        a["label"] = fig.text(0.02, 0.97, "", va="top", fontsize=9, family="monospace")
        # Sample points of the grid lines, in units of the sensor's half extent.
        nx, ny = self._GRID
        t = np.linspace(-1, 1, 60)
        lines = [np.c_[np.full_like(t, u), t] for u in np.linspace(-1, 1, nx)]
        lines += [np.c_[t, np.full_like(t, v)] for v in np.linspace(-1, 1, ny)]
        self._unit_grid = _polyline(lines)
        rows, cols = self._IMAGE
        self._unit_pixels = np.stack(np.meshgrid((np.arange(cols) + 0.5) / cols * 2 - 1,
                                                 (np.arange(rows) + 0.5) / rows * 2 - 1), axis=-1)

    def _compute(self):
        p = self.params
        k = np.array([p["k1"], p["k2"]])
        half, s, pi = self._geometry()
        x_grid = self._unit_grid * half
        ok = np.isfinite(x_grid[:, 0])
        y_grid = np.full_like(x_grid, np.nan)
        y_grid[ok] = distortion.distort(x_grid[ok], k)
        # Radial displacement |r (delta(r) - 1)| over the radii the sensor covers.
        r_corner = float(np.hypot(*half))
        r = np.linspace(0, r_corner, 512)
        shift = r * (distortion.radial_factor(r, k) - 1)
        tol = 1e-12 * r_corner
        kind = ("mixed" if (shift > tol).any() and (shift < -tol).any() else
                "pincushion" if (shift > tol).any() else
                "barrel" if (shift < -tol).any() else "none")
        # The photographed board: pull each pixel back through d^-1. Beyond the
        # fold-over radius of d no scene point lands, so those pixels stay blank.
        y_pix = self._unit_pixels * half
        rho = np.hypot(y_pix[..., 0], y_pix[..., 1])
        r_max = distortion.max_radius(k)
        rho_lim = r_max * float(distortion.radial_factor(r_max, k)) if np.isfinite(r_max) else np.inf
        valid = rho < rho_lim * (1 - 1e-9)
        x_pix = np.full_like(y_pix, np.nan)
        x_pix[valid] = distortion.undistort(y_pix[valid], k)
        cell = 2 * half / np.array(self._SQUARES)
        idx = np.floor(x_pix[valid] / cell).astype(int)
        board = np.full(self._IMAGE, np.nan)
        board[valid] = np.where((idx[:, 0] + idx[:, 1]) % 2 == 0, 0.9, 0.1)
        self.values = {
            "kind": kind,
            "max_displacement": float(np.max(np.abs(shift)) * s),
            "corner_radius": r_corner,
            "s": s,
            "pi": pi,
            "fold_radius": r_max,
            "grid_pixels": y_grid * s + pi,
            "reference_pixels": x_grid * s + pi,
            "board": board,
            "blank_fraction": float(1 - valid.mean()),
        }

    def _render(self):
        p, v, a = self.params, self.values, self.artists
        a["grid"].set_data(*v["grid_pixels"].T)
        a["reference"].set_data(*v["reference_pixels"].T)
        a["board"].set_data(v["board"])
        fov = np.degrees(optics.field_of_view(2 * p["half_field"][0] / p["crop"], 1.0))
        a["label"].set_text(
            f"k1 = {p['k1']:+.3f}  k2 = {p['k2']:+.3f}  crop {p['crop']:.2f}x   -> {v['kind']}\n"
            f"max displacement {v['max_displacement']:.1f} px of {p['resolution'][0]:.0f}   "
            f"corner radius {v['corner_radius']:.3f}   horizontal field of view {fov:.1f} deg")

    def _make_controls(self):
        return {
            "k1": _slider("k1", self.params["k1"], -0.5, 0.5, 0.01, ".2f"),
            "k2": _slider("k2", self.params["k2"], -0.3, 0.3, 0.01, ".2f"),
            "crop": _slider("sensor crop", self.params["crop"], 1.0, 4.0, 0.05, ".2f"),
        }


# --------------------------------------------------------------------------------------
# §2 The camera model
# --------------------------------------------------------------------------------------

def _frustum(cam, image_size, depth):
    """Lines from the centre to the image corners and around them, ``depth`` in front (world coords)."""
    W, H = image_size
    corners = np.array([[-0.5, -0.5], [W - 0.5, -0.5], [W - 0.5, H - 0.5], [-0.5, H - 0.5]])
    x = (corners - cam.pi) / cam.s
    X = np.c_[x, np.ones(4)] * depth
    Wc = X @ cam.R + cam.t            # X = R (W - t)  ->  W = R^T X + t
    rays = [np.stack([cam.t, w]) for w in Wc]
    return _polyline(rays + [np.vstack([Wc, Wc[:1]])])


class CameraExplorer(Explorer):
    """World, camera and image reference systems, and the image of a target (§2, eq. (1)-(3), Figure 4).

    Parameters
    ----------
    rotvec : (3,) array, entries in [-2 pi, 2 pi]
        Rotation vector of ``R`` (world to camera), App. B.
    t : (3,) array, entries in [-100, 100]
        Camera centre in world coordinates.
    s1, s2 : float in (0, 10000]
        Pixels per canonical unit.
    pi : (2,) array
        Principal point, pixels.

    The default pose is :func:`camcourse.imaging.look_at` from inside the fold
    of :func:`camcourse.targets.two_plane_target` ``((6, 4))``. Shown: the world
    axes (x red, y green, z blue) at the origin, the camera's axes i, j, k (the
    rows of ``R``) at ``t``, its viewing frustum, the target; and the target's
    image ``xi = S p(R (W - t)) + pi`` (:meth:`camcourse.camera.Camera.project`)
    in a 640 x 480 frame. Points behind the camera are not drawn.

    ``values``: ``camera`` (the :class:`~camcourse.camera.Camera`), ``R``,
    ``xi`` ((N, 2), NaN behind the camera), ``n_behind``, ``n_in_image``.

    Examples
    --------
    >>> ex = CameraExplorer()
    >>> ex.values["n_behind"], ex.values["n_in_image"]
    (0, 48)
    >>> x0 = ex.values["xi"][:, 0].mean()
    >>> bool(ex.update(pi=(400, 240)).values["xi"][:, 0].mean() - x0 > 79)   # pi moves the image
    True
    """

    IMAGE_SIZE = (640, 480)
    _TARGET = targets.two_plane_target((6, 4), square=1.0)
    _POSE = imaging.look_at([10.0, -3.0, -10.0], [3.5, 1.5, -3.5], up=(0.0, -1.0, 0.0), pi=(320, 240),
                            s=(600, 600))
    _defaults = {"rotvec": tuple(_POSE.rotvec), "t": (10.0, -3.0, -10.0), "s1": 600.0, "s2": 600.0,
                 "pi": (320.0, 240.0)}
    _checks = {
        "rotvec": _vector("rotvec", 3, 2 * np.pi),
        "t": _vector("t", 3, 100.0),
        "s1": _real("s1", 0.0, 1e4, lo_open=True),
        "s2": _real("s2", 0.0, 1e4, lo_open=True),
        "pi": _vector("pi", 2, 1e4),
    }
    _AXIS_LEN = 2.0

    def _build(self):
        from mpl_toolkits.mplot3d import Axes3D  # noqa: F401  (registers the projection)

        fig, a = self.fig, self.artists
        W = self._TARGET
        n_face = W.shape[0] // 2
        ax3 = fig.add_axes([0.0, 0.02, 0.5, 0.92], projection="3d")
        ax3.set_xlim(-1, 11)
        ax3.set_ylim(6, -6)          # world y points down, as the image rows do
        ax3.set_zlim(-11, 1)
        ax3.set_box_aspect((1, 1, 1))
        # No panes, grid or ticks: they would cost most of each redraw; the
        # labelled world axes carry the orientation instead.
        ax3.set_axis_off()
        ax3.view_init(elev=20, azim=-130, vertical_axis="y")
        for i, (colour, name) in enumerate(zip(("tab:red", "tab:green", "tab:blue"), "xyz")):
            e = np.zeros((2, 3))
            e[1, i] = self._AXIS_LEN
            ax3.plot(*e.T, color=colour, lw=2)
            # zorder 1, below the lines (texts default to 3): fixed texts drawn
            # before the moving lines stay in the kept background (_LiveFrame).
            ax3.text(*(1.25 * e[1]), name, color=colour, fontsize=8, zorder=1)
        ax3.text(-0.3, -0.3, 0.3, "O", ha="right", fontsize=7, zorder=1)
        ax3.plot(*W[:n_face].T, "o", ms=2, color="tab:purple")
        ax3.plot(*W[n_face:].T, "o", ms=2, color="tab:orange")
        for i, colour in enumerate(("tab:red", "tab:green", "tab:blue")):
            (a[f"cam_axis{i}"],) = ax3.plot([], [], [], color=colour, lw=2, ls="-")
        (a["frustum"],) = ax3.plot([], [], [], color="0.4", lw=0.7)
        (a["centre"],) = ax3.plot([], [], [], "ko", ms=3)
        self.ax3d = ax3
        Wd, Hd = self.IMAGE_SIZE
        ax = fig.add_axes([0.55, 0.1, 0.43, 0.72])
        ax.set_xlim(-0.1 * Wd, 1.1 * Wd)
        ax.set_ylim(1.1 * Hd, -0.1 * Hd)
        ax.set_aspect("equal")
        ax.tick_params(labelsize=6)
        ax.plot([-0.5, Wd - 0.5, Wd - 0.5, -0.5, -0.5], [-0.5, -0.5, Hd - 0.5, Hd - 0.5, -0.5],
                color="0.3", lw=0.8)
        (a["face0"],) = ax.plot([], [], "o", ms=2.5, color="tab:purple")
        (a["face1"],) = ax.plot([], [], "o", ms=2.5, color="tab:orange")
        (a["principal"],) = ax.plot([], [], "+", color="k", ms=8)
        self.ax_image = ax
        a["label"] = fig.text(0.52, 0.97, "", va="top", fontsize=8, family="monospace")

    def _compute(self):
        p = self.params
        cam = Camera(rotvec=p["rotvec"], t=p["t"], pi=p["pi"], s=(p["s1"], p["s2"]))
        W = self._TARGET
        front = cam.in_front(W)
        xi = np.full((W.shape[0], 2), np.nan)
        if front.any():
            xi[front] = cam.project(W[front])
        Wd, Hd = self.IMAGE_SIZE
        inside = front & (xi[:, 0] >= -0.5) & (xi[:, 0] <= Wd - 0.5) & (xi[:, 1] >= -0.5) & (xi[:, 1] <= Hd - 0.5)
        self.values = {"camera": cam, "R": cam.R, "xi": xi, "n_behind": int((~front).sum()),
                       "n_in_image": int(inside.sum())}

    def _render(self):
        v, a = self.values, self.artists
        cam = v["camera"]
        for i in range(3):
            seg = np.stack([cam.t, cam.t + self._AXIS_LEN * cam.R[i]])
            a[f"cam_axis{i}"].set_data_3d(*seg.T)
        a["frustum"].set_data_3d(*_frustum(cam, self.IMAGE_SIZE, 4.0).T)
        a["centre"].set_data_3d([cam.t[0]], [cam.t[1]], [cam.t[2]])
        n_face = self._TARGET.shape[0] // 2
        a["face0"].set_data(*v["xi"][:n_face].T)
        a["face1"].set_data(*v["xi"][n_face:].T)
        a["principal"].set_data([cam.pi[0]], [cam.pi[1]])
        r = cam.rotvec
        behind = f"  {v['n_behind']} behind the camera" if v["n_behind"] else ""
        a["label"].set_text(
            f"rotvec ({r[0]:+.2f}, {r[1]:+.2f}, {r[2]:+.2f})  |r| = {np.linalg.norm(r):.2f} rad\n"
            f"t = ({cam.t[0]:.1f}, {cam.t[1]:.1f}, {cam.t[2]:.1f})  s = ({cam.s[0]:.0f}, {cam.s[1]:.0f})\n"
            f"{v['n_in_image']} of {len(v['xi'])} points in the image{behind}")

    def _make_controls(self):
        p = self.params
        c = {}
        for i in range(3):
            c[f"r{i + 1}"] = _slider(f"r{i + 1}", p["rotvec"][i], -np.pi, np.pi, 0.01)
        for i in range(3):
            c[f"t{i + 1}"] = _slider(f"t{i + 1}", p["t"][i], -15, 15, 0.1, ".1f")
        c["s1"] = _slider("s1", p["s1"], 100, 2000, 10, ".0f")
        c["s2"] = _slider("s2", p["s2"], 100, 2000, 10, ".0f")
        c["pi1"] = _slider("pi1", p["pi"][0], 0, self.IMAGE_SIZE[0], 1, ".0f")
        c["pi2"] = _slider("pi2", p["pi"][1], 0, self.IMAGE_SIZE[1], 1, ".0f")
        return c

    def _control_values(self):
        p = self.params
        out = {f"r{i + 1}": float(p["rotvec"][i]) for i in range(3)}
        out.update({f"t{i + 1}": float(p["t"][i]) for i in range(3)})
        out.update(s1=p["s1"], s2=p["s2"], pi1=float(p["pi"][0]), pi2=float(p["pi"][1]))
        return {k: v for k, v in out.items() if k in self._controls}

    def _from_control(self, name, value):
        vec, i = {"r": "rotvec", "t": "t", "p": "pi"}.get(name[0]), name[-1]
        if name in ("s1", "s2"):
            return {name: value}
        arr = self.params[vec].copy()
        arr[int(i) - 1] = value
        return {vec: arr}


# --------------------------------------------------------------------------------------
# App. B Rotation vectors and Rodrigues' formula
# --------------------------------------------------------------------------------------

def _house():
    """Edges of a small asymmetric house (a box with a roof and a door), so orientation shows."""
    b = np.array([[0, 0, 0], [1, 0, 0], [1, 0.7, 0], [0, 0.7, 0],
                  [0, 0, 0.6], [1, 0, 0.6], [1, 0.7, 0.6], [0, 0.7, 0.6],
                  [0, 0.35, 0.95], [1, 0.35, 0.95]]) * 0.5
    edges = [(0, 1), (1, 2), (2, 3), (3, 0), (4, 5), (5, 6), (6, 7), (7, 4), (0, 4), (1, 5), (2, 6),
             (3, 7), (4, 8), (7, 8), (5, 9), (6, 9), (8, 9)]
    door = np.array([[0.4, 0, 0], [0.4, 0, 0.35], [0.6, 0, 0.35], [0.6, 0, 0]]) * 0.5
    return _polyline([b[list(e)] for e in edges] + [door]) + np.array([-0.25, 0.3, 0.1])


def _axes_cross(ax, length, names):
    """Thin coordinate axes through the origin of a 3-D axes, labelled at their positive ends."""
    for i, name in enumerate(names):
        e = np.zeros((2, 3))
        e[0, i], e[1, i] = -length, length
        ax.plot(*e.T, color="0.6", lw=0.6)
        # Below the lines, so that it stays in the live picture's background (see CameraExplorer).
        ax.text(*(1.05 * e[1]), name, color="0.4", fontsize=7, zorder=1)


def _sphere_wires(radius, n_lat=5, n_lon=8, samples=49):
    t = np.linspace(0, 2 * np.pi, samples)
    wires = []
    for lat in np.linspace(-np.pi / 2, np.pi / 2, n_lat + 2)[1:-1]:
        wires.append(np.c_[np.cos(lat) * np.cos(t), np.cos(lat) * np.sin(t), np.full_like(t, np.sin(lat))])
    for lon in np.linspace(0, np.pi, n_lon, endpoint=False):
        wires.append(np.c_[np.cos(t) * np.cos(lon), np.cos(t) * np.sin(lon), np.sin(t)])
    return _polyline(wires) * radius


class RotationExplorer(Explorer):
    """Rodrigues' formula and the half-open rotation ball (App. B, Figures 12 and 13).

    Parameters
    ----------
    azimuth : float in [-pi, pi]
        Azimuth of the axis ``u`` in the x-y plane, radians.
    elevation : float in [-pi/2, pi/2]
        Elevation of ``u`` above the x-y plane, radians.
    angle : float in [0, 2 pi]
        Rotation angle ``theta``; ``r = theta u``. Within 1e-9 of pi it is
        snapped to pi exactly, so that a slider can reach the sphere.
    p : (3,) array
        The point of the derivation.

    Left: the derivation of Figure 13, ``a = u u^T p`` (along the axis),
    ``b = p - a``, ``c = u x p``, the arc ``b cos(t) + c sin(t)`` for ``t`` from
    0 to ``theta`` and the rotated point ``p' = a + b cos(theta) + c sin(theta)``,
    with a small house and its rotated copy ``R`` house
    (:func:`camcourse.rotation.rotvec_to_matrix`). Right: the ball of radius pi
    with the vector ``r = theta u`` (dashed, may leave the ball) and its
    representative in the half-open ball
    (:func:`camcourse.rotation.canonical_rotvec`): past pi the representative
    jumps to ``(2 pi - theta)(-u)``; on the sphere the half with positive first
    non-zero coordinate is kept (the shaded half-equator and pole of Figure 12).

    ``values``: ``u``, ``rotvec`` (``theta u``), ``canonical``, ``flipped``
    (the representative differs from ``theta u``), ``R``, ``a``, ``b``, ``c``,
    ``p_rotated``.

    Examples
    --------
    >>> import numpy as np
    >>> ex = RotationExplorer(azimuth=0.3, elevation=0.2, angle=1.0)
    >>> R, p = ex.values["R"], ex.params["p"]
    >>> bool(np.allclose(ex.values["p_rotated"], R @ p))
    True
    >>> ex.update(angle=4.0).values["flipped"], round(float(np.linalg.norm(ex.values["canonical"])), 4)
    (True, 2.2832)
    """

    _defaults = {"azimuth": 0.6, "elevation": 0.5, "angle": 1.2, "p": (1.0, 0.2, 0.3)}
    _checks = {
        "azimuth": _real("azimuth", -np.pi, np.pi),
        "elevation": _real("elevation", -np.pi / 2, np.pi / 2),
        "angle": _real("angle", 0.0, 2 * np.pi),
        "p": _vector("p", 3, 10.0),
    }
    _LIM = np.pi + 0.8

    def _validate(self, params):
        if abs(params["angle"] - np.pi) < 1e-9:
            params["angle"] = np.pi
        return params

    def _build(self):
        from mpl_toolkits.mplot3d import Axes3D  # noqa: F401

        fig, a = self.fig, self.artists
        ax = fig.add_axes([0.0, 0.0, 0.5, 0.8], projection="3d")
        for set_lim in (ax.set_xlim, ax.set_ylim, ax.set_zlim):
            set_lim(-1.2, 1.2)
        ax.set_box_aspect((1, 1, 1))
        ax.set_axis_off()
        _axes_cross(ax, 1.1, "xyz")
        ax.set_title("Rodrigues (Fig. 13)", fontsize=8)
        (a["axis"],) = ax.plot([], [], [], color="0.3", lw=0.8, ls="-.")
        self._house = _house()
        ax.plot(*self._house.T, color="0.75", lw=0.8)
        (a["house"],) = ax.plot([], [], [], color="tab:brown", lw=1.2)
        styles = {"p": ("k", "-"), "a": ("tab:blue", "-"), "b": ("tab:orange", "-"),
                  "c": ("tab:green", "-"), "u": ("tab:purple", "-"), "p_rotated": ("tab:red", "-"),
                  "arc": ("tab:red", ":")}
        for name, (colour, ls) in styles.items():
            (a[name],) = ax.plot([], [], [], color=colour, ls=ls, lw=1.6)
            if name != "arc":
                # The vector's name as a marker (a glyph path made once) rather
                # than a text, which FreeType would lay out and render on every
                # update: a third of this explorer's live redraw.
                label = name.replace("_rotated", "'")
                (a[name + "_label"],) = ax.plot([], [], [], ls="none", marker=f"$\\mathrm{{{label}}}$",
                                                ms=5 + 2 * len(label), mew=0, color=colour)
        self.ax_vectors = ax
        ball = fig.add_axes([0.5, 0.0, 0.5, 0.8], projection="3d")
        for set_lim in (ball.set_xlim, ball.set_ylim, ball.set_zlim):
            set_lim(-self._LIM, self._LIM)
        ball.set_box_aspect((1, 1, 1))
        ball.set_axis_off()
        _axes_cross(ball, self._LIM, ("r1", "r2", "r3"))
        ball.set_title("half-open ball |r| <= pi (Fig. 12)", fontsize=8)
        ball.plot(*_sphere_wires(np.pi).T, color="0.85", lw=0.5)
        # The parts of the sphere kept: open hemisphere r1 > 0 (its pole marked),
        # the open half-equator r1 = 0, r2 > 0, and the point (0, 0, pi).
        t = np.linspace(-np.pi / 2, np.pi / 2, 61)[1:-1]
        ball.plot(np.zeros_like(t), np.pi * np.cos(t), np.pi * np.sin(t), color="tab:green", lw=2)
        ball.plot([0], [0], [np.pi], "o", color="tab:green", ms=4)
        ball.plot([np.pi], [0], [0], "^", color="tab:green", ms=4)
        (a["raw"],) = ball.plot([], [], [], color="0.4", ls="--", lw=1.2)
        (a["raw_tip"],) = ball.plot([], [], [], "o", mfc="none", mec="0.3", ms=6)
        (a["canonical"],) = ball.plot([], [], [], color="tab:red", lw=1.8)
        (a["canonical_tip"],) = ball.plot([], [], [], "o", color="tab:red", ms=5)
        self.ax_ball = ball
        a["label"] = fig.text(0.01, 0.99, "", va="top", fontsize=8, family="monospace")

    def _compute(self):
        p = self.params
        az, el, theta = p["azimuth"], p["elevation"], p["angle"]
        u = np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
        r = theta * u
        P = p["p"]
        a = u * (u @ P)
        b = P - a
        c = np.cross(u, P)
        R = rotation.rotvec_to_matrix(r)
        canonical = rotation.canonical_rotvec(r)
        ts = np.linspace(0, theta, 60)
        self.values = {
            "u": u, "rotvec": r, "canonical": canonical, "R": R, "a": a, "b": b, "c": c,
            "p_rotated": a + b * np.cos(theta) + c * np.sin(theta),
            "arc": a + np.outer(np.cos(ts), b) + np.outer(np.sin(ts), c),
            "flipped": bool(not np.allclose(canonical, r, rtol=0, atol=1e-12)),
            "house": self._house @ R.T,
        }

    def _render(self):
        v, a, P = self.values, self.artists, self.params["p"]
        u, av, bv, cv = v["u"], v["a"], v["b"], v["c"]
        segs = {"p": (np.zeros(3), P), "a": (np.zeros(3), av), "b": (av, av + bv), "c": (av, av + cv),
                "u": (np.zeros(3), u), "p_rotated": (np.zeros(3), v["p_rotated"])}
        for name, (start, end) in segs.items():
            a[name].set_data_3d(*np.stack([start, end]).T)
            a[name + "_label"].set_data_3d(*(end[:, None] * 1.08 + 0.06))
        a["arc"].set_data_3d(*v["arc"].T)
        a["axis"].set_data_3d(*np.stack([-1.2 * u, 1.2 * u]).T)
        a["house"].set_data_3d(*v["house"].T)
        r, rc = v["rotvec"], v["canonical"]
        shown = r * min(1.0, self._LIM / max(np.linalg.norm(r), 1e-300))
        a["raw"].set_data_3d(*np.stack([np.zeros(3), shown]).T)
        a["raw_tip"].set_data_3d([shown[0]], [shown[1]], [shown[2]])
        a["canonical"].set_data_3d(*np.stack([np.zeros(3), rc]).T)
        a["canonical_tip"].set_data_3d([rc[0]], [rc[1]], [rc[2]])
        theta = self.params["angle"]
        if theta == np.pi:
            where = ("on the sphere: r and -r are one rotation; kept " +
                     ("-r" if v["flipped"] else "r") + " (first non-zero coordinate > 0)")
        elif theta > np.pi:
            where = "theta > pi: same rotation as (2 pi - theta)(-u), inside the ball"
        else:
            where = "inside the open ball"
        a["label"].set_text(
            f"u = ({u[0]:+.2f}, {u[1]:+.2f}, {u[2]:+.2f})  theta = {theta:.3f} rad   "
            f"r = ({rc[0]:+.2f}, {rc[1]:+.2f}, {rc[2]:+.2f})\n{where}")

    def _make_controls(self):
        p = self.params
        return {
            "azimuth": _slider("axis azimuth", p["azimuth"], -np.pi, np.pi, np.pi / 90),
            "elevation": _slider("axis elevation", p["elevation"], -np.pi / 2, np.pi / 2, np.pi / 90),
            "angle": _slider("angle theta", p["angle"], 0, 2 * np.pi, np.pi / 90, ".3f"),
        }


# --------------------------------------------------------------------------------------
# §2.2, App. C Calibration
# --------------------------------------------------------------------------------------

def _cell(x, fmt, width):
    """``x`` right-aligned in ``width`` characters; too long a number falls back to 2 digits."""
    text = format(x, fmt)
    return f"{text if len(text) <= width else format(x, '.2g'):>{width}s}"


def _std_cell(x):
    """A standard deviation in 6 characters (``.2g``, without the exponent forms that need 7)."""
    if np.isfinite(x) and x < 1e-3:
        return "<0.001"  # only for exact data, where the std is rounding noise
    if np.isfinite(x) and x >= 99.5:
        return f"{x:6.0f}" if x < 1e6 else f"{x:6.0e}"
    return f"{x:6.2g}"


class CalibrationExplorer(Explorer):
    """Linear (App. C) and refined (eq. (4)) calibration of one synthetic view (§2.2).

    A known camera with distortion photographs a target; Gaussian pixel noise
    (seeded) is added to the projections. :func:`camcourse.calibration.linear_calibration`
    gives ``p0`` (no distortion) and :func:`camcourse.calibration.calibrate`
    refines all twelve parameters with their standard deviations. A planar
    target makes the single-view problem degenerate (§2.2, Setup): the
    :class:`~camcourse.DegenerateConfigurationError` is caught and its message
    drawn in the figure.

    Parameters
    ----------
    noise : float in [0, 10]
        Standard deviation of the pixel noise, pixels.
    n_points : int in [6, 108]
        How many target points are used (a seeded random subset).
    target : {"3-D", "planar"}
        :func:`camcourse.targets.two_plane_target` ``((9, 6))`` or
        :func:`camcourse.targets.checkerboard` ``((12, 9))``; both have 108 corners.
    seed : int >= 0
        Seed of the noise and of the subset; the same seed gives the same draw,
        so moving the noise slider scales one fixed noise pattern.

    ``values``: ``truth`` (Camera), ``W``, ``xi`` (measured pixels), ``linear``
    (Camera or None), ``result`` (CalibrationResult or None), ``error``
    (message or None), ``rms_linear`` (reprojection rms of the linear camera),
    ``rms``, ``std`` (12,).

    Examples
    --------
    >>> ex = CalibrationExplorer(noise=0.5, target="3-D")
    >>> res = ex.values["result"]
    >>> bool(0.6 < res.rms < 0.8), bool(ex.values["rms_linear"] > res.rms)   # rms ~ sqrt(2) sigma
    (True, True)
    >>> ex.update(target="planar").values["error"].startswith("DegenerateConfigurationError")
    True
    """

    TRUTH_INTRINSICS = {"pi": (322.0, 238.0), "s": (800.0, 790.0), "k": (-0.25, 0.08)}
    IMAGE_SIZE = (640, 480)
    N_MAX = 108
    _defaults = {"noise": 0.5, "n_points": 108, "target": "3-D", "seed": 0}
    _checks = {
        "noise": _real("noise", 0.0, 10.0),
        "n_points": _integer("n_points", 6, N_MAX),
        "target": _choice("target", ("3-D", "planar")),
        "seed": _integer("seed", 0, 2**32 - 1),
    }

    @classmethod
    def _truth(cls, target):
        if target == "3-D":
            W = targets.two_plane_target((9, 6), square=1.0)
            cam = imaging.look_at([12.0, -3.0, -12.0], [4.0, 2.5, -4.0], **cls.TRUTH_INTRINSICS)
        else:
            W = targets.checkerboard((12, 9), square=1.0)
            cam = imaging.look_at([9.0, -3.0, -13.0], [5.5, 4.0, 0.0], **cls.TRUTH_INTRINSICS)
        return W, cam

    def _build(self):
        fig, a = self.fig, self.artists
        Wd, Hd = self.IMAGE_SIZE
        ax = fig.add_axes([0.05, 0.12, 0.34, 0.7])
        ax.set_xlim(0, Wd)
        ax.set_ylim(Hd, 0)
        ax.set_aspect("equal")
        ax.tick_params(labelsize=6)
        ax.set_title("measured (.), linear (x), refined (+)", fontsize=7)
        ax.set_xticks([0, 320, 640])
        ax.set_yticks([0, 240, 480])
        (a["measured"],) = ax.plot([], [], ".", ms=3, color="k")
        (a["linear_proj"],) = ax.plot([], [], "x", ms=3, color="tab:orange")
        (a["refined_proj"],) = ax.plot([], [], "+", ms=4, color="tab:blue")
        self.ax_image = ax
        axr = fig.add_axes([0.45, 0.12, 0.2, 0.6])
        axr.set_aspect("equal")
        axr.set_xticks([])
        axr.set_yticks([])
        axr.axhline(0, color="0.8", lw=0.5)
        axr.axvline(0, color="0.8", lw=0.5)
        a["res_linear"] = axr.scatter([], [], s=4, color="tab:orange")
        a["res_refined"] = axr.scatter([], [], s=4, color="tab:blue")
        (a["noise_circle"],) = axr.plot([], [], color="k", lw=0.6, ls=":")
        self.ax_residuals = axr
        a["table"] = fig.text(0.68, 0.86, "", va="top", fontsize=7, family="monospace")
        a["error"] = fig.text(0.68, 0.3, "", va="top", fontsize=7, color="tab:red", wrap=False)
        a["label"] = fig.text(0.02, 0.98, "", va="top", fontsize=8, family="monospace")
        self._circle = np.c_[np.cos(np.linspace(0, 2 * np.pi, 64)), np.sin(np.linspace(0, 2 * np.pi, 64))]

    def _compute(self):
        p = self.params
        W_all, truth = self._truth(p["target"])
        rng = np.random.default_rng(p["seed"])
        order = rng.permutation(W_all.shape[0])[:p["n_points"]]
        z = rng.standard_normal((W_all.shape[0], 2))[order]
        W = W_all[order]
        xi = truth.project(W) + p["noise"] * z
        v = {"truth": truth, "W": W, "xi": xi, "linear": None, "result": None, "error": None,
             "rms_linear": np.nan, "rms": np.nan, "std": np.full(12, np.nan)}
        try:
            v["linear"] = calibration.linear_calibration(W, xi)
            v["rms_linear"] = calibration.reprojection_error(v["linear"], W, xi) ** 0.5
            v["result"] = calibration.calibrate(W, xi, initial=v["linear"])
            v["rms"], v["std"] = v["result"].rms, np.asarray(v["result"].std)
        except (DegenerateConfigurationError, calibration.ConvergenceError) as exc:
            v["error"] = f"{type(exc).__name__}: {exc}"
        self.values = v

    def _render(self):
        p, v, a = self.params, self.values, self.artists
        a["measured"].set_data(*v["xi"].T)
        empty = np.empty((0, 2))
        lin, res = v["linear"], v["result"]
        lin_proj = lin.project(v["W"]) if lin is not None else empty
        ref_proj = res.camera.project(v["W"]) if res is not None else empty
        a["linear_proj"].set_data(*lin_proj.T)
        a["refined_proj"].set_data(*ref_proj.T)
        res_lin = lin_proj - v["xi"] if lin is not None else empty
        res_ref = np.asarray(res.residuals) if res is not None else empty
        a["res_linear"].set_offsets(res_lin)
        a["res_refined"].set_offsets(res_ref)
        # Residual axes: big enough for the linear fit's distortion misfit, and
        # for the noise circle of radius 2 sigma.
        need = max(2.5 * p["noise"], np.abs(res_lin).max() if res_lin.size else 0,
                   np.abs(res_ref).max() if res_ref.size else 0)
        # Limits in steps, so that most updates keep the ticks (cheaper redraws).
        span = next((x for x in (0.5, 1, 2, 5, 10, 20, 50, 100, 200, 500, 1000, 2000, 5000)
                     if x >= 1.05 * need), float(f"{1.05 * need:.1e}"))
        self.ax_residuals.set_xlim(-span, span)
        self.ax_residuals.set_ylim(span, -span)
        # The extent goes into the title instead of tick labels: one short text
        # to lay out per redraw instead of six, which keeps the update under 50 ms.
        self.ax_residuals.set_title(f"residuals (px), box = ±{span:g}\nlinear, refined", fontsize=6.5)
        a["noise_circle"].set_data(*(2 * p["noise"] * self._circle).T)
        truth = v["truth"].to_vector()
        names = ["pi1", "pi2", "s1", "s2", "k1", "k2"]
        # Fixed-width columns, each preceded by a space so that no number can run
        # into its neighbour; the table must end inside the figure (x < 0.95).
        rows = [f"{'':4s} {'truth':>6s} {'linear':>7s} {'refined':>7s} {'± std':>6s}"]
        lin_vec = lin.to_vector() if lin is not None else np.full(12, np.nan)
        ref_vec = res.camera.to_vector() if res is not None else np.full(12, np.nan)
        for j, name in zip(range(6, 12), names):
            fmt = ".3f" if j >= 10 else ".1f"
            rows.append(f"{name:4s} {_cell(truth[j], fmt, 6)} {_cell(lin_vec[j], fmt, 7)} "
                        f"{_cell(ref_vec[j], fmt, 7)} {_std_cell(v['std'][j])}")
        rows.append(f"rms {'':7s} {_cell(v['rms_linear'], '.2f', 7)} {_cell(v['rms'], '.2f', 7)} px")
        a["table"].set_text("\n".join(rows))
        a["error"].set_text(textwrap.fill(v["error"], 40) if v["error"] else "")
        a["label"].set_text(f"{p['target']} target  N = {p['n_points']}  sigma = {p['noise']:.2f} px")

    def _make_controls(self):
        import ipywidgets as w
        p = self.params
        return {
            "noise": _slider("noise (px)", p["noise"], 0.0, 3.0, 0.05),
            "n_points": w.IntSlider(value=p["n_points"], min=8, max=self.N_MAX, step=1,
                                    description="points", style={"description_width": "initial"}),
            "target": w.ToggleButtons(options=["3-D", "planar"], value=p["target"], description="target",
                                      style={"description_width": "initial", "button_width": "60px"}),
        }


# --------------------------------------------------------------------------------------
# App. A The sensor
# --------------------------------------------------------------------------------------

class SensorExplorer(Explorer):
    """Exposure time, gain (ISO), aperture and light: the simulated frame (App. A, Figures 9 and 10).

    The scene is a test chart of relative reflectance in [0, 1]; the photon
    flux on a pixel is ``brightness * reflectance / n^2`` photons per second
    (the aperture area goes as ``1 / n^2``, the same law as
    :func:`camcourse.optics.exposure_ratio`). The frame comes from
    :meth:`camcourse.sensor.Sensor.capture` with a fixed seed, so the same
    settings give the same frame.

    Parameters
    ----------
    exposure_time : float in (0, 60]
        Seconds.
    iso : float in [25, 102400]
        Gain setting (:attr:`camcourse.sensor.Sensor.iso`).
    f_number : float in [1, 64]
    brightness : float in (0, 1e10]
        Photons per pixel per second from a white patch through an f/1 lens.
    seed : int >= 0

    Shown: the frame (black level subtracted, scaled to the converter's
    range), its histogram in DN, and on a grey patch the measured and the
    predicted (:meth:`~camcourse.sensor.Sensor.snr`) signal-to-noise ratio,
    and the fraction of clipped (saturated) pixels.

    ``values``: ``frame`` (DN), ``mean_dn`` (grey patch, black subtracted),
    ``snr`` (measured on the patch), ``snr_predicted``, ``clipped_fraction``,
    ``hist`` and ``edges``.

    Examples
    --------
    >>> ex = SensorExplorer(exposure_time=1 / 15, iso=1600, f_number=8, brightness=1e6)
    >>> noisy = ex.values["snr_predicted"]
    >>> clean = ex.update(exposure_time=1.0, iso=100).values["snr_predicted"]   # Figure 9
    >>> bool(clean > 3 * noisy)
    True
    """

    _defaults = {"exposure_time": 1 / 30, "iso": 400.0, "f_number": 8.0, "brightness": 1e7, "seed": 0}
    _checks = {
        "exposure_time": _real("exposure_time", 0.0, 60.0, lo_open=True),
        "iso": _real("iso", 25.0, 102400.0),
        "f_number": _real("f_number", 1.0, 64.0),
        "brightness": _real("brightness", 0.0, 1e10, lo_open=True),
        "seed": _integer("seed", 0, 2**32 - 1),
    }
    ISOS = (100, 200, 400, 800, 1600, 3200, 6400)
    F_STOPS = (1.4, 2.0, 2.8, 4.0, 5.6, 8.0, 11.0, 16.0, 22.0)
    _BINS = 128

    def _build(self):
        self.sensor_base = sensor.Sensor()
        self.chart, self.patch, self.patch_level = scenes.grey_chart()
        fig, a = self.fig, self.artists
        ax = fig.add_axes([0.02, 0.08, 0.5, 0.72])
        ax.set_axis_off()
        a["frame"] = ax.imshow(np.zeros_like(self.chart), cmap="gray", vmin=0, vmax=1,
                               interpolation="nearest",
                                   interpolation_stage="data")
        r, c = self.patch
        ax.plot([c.start, c.stop, c.stop, c.start, c.start], [r.start, r.start, r.stop, r.stop, r.start],
                color="tab:red", lw=0.8)
        self.ax_frame = ax
        axh = fig.add_axes([0.6, 0.16, 0.37, 0.62])
        max_dn = self.sensor_base.max_dn
        self.edges = np.linspace(0, max_dn + 1, self._BINS + 1)
        a["hist"] = axh.stairs(np.zeros(self._BINS), self.edges, fill=True, color="tab:blue", alpha=0.7)
        a["saturation"] = axh.axvline(max_dn, color="tab:red", lw=0.8, ls="--")
        axh.set_xlim(0, max_dn + 1)
        # Counts on a fixed linear axis without labels: the shape is what
        # matters, and a log axis would re-lay out its ticks on every redraw.
        axh.set_ylim(0, self.chart.size / 12)
        axh.set_yticks([])
        axh.set_xticks([0, 1024, 2048, 3072, 4096])
        axh.set_xlabel("DN", fontsize=7)
        axh.tick_params(labelsize=6)
        axh.set_title("histogram (dashed: saturation)", fontsize=7)
        self.ax_hist = axh
        a["label"] = fig.text(0.02, 0.98, "", va="top", fontsize=8, family="monospace")

    def _compute(self):
        p = self.params
        s = dataclasses.replace(self.sensor_base, iso=p["iso"])
        flux = p["brightness"] * self.chart / optics.exposure_ratio(1.0, p["f_number"])
        # capture's exact default: on this small chart it costs under 1 ms, so
        # the fast path (exact=False) would buy nothing against the 50 ms budget.
        frame = s.capture(flux, p["exposure_time"], rng=np.random.default_rng(p["seed"]))
        patch = frame[self.patch].astype(np.float64) - s.black_level
        patch_flux = p["brightness"] * self.patch_level / optics.exposure_ratio(1.0, p["f_number"])
        std = patch.std(ddof=1)
        hist = np.bincount(np.minimum((frame.ravel() * (self._BINS / (s.max_dn + 1))).astype(int),
                                      self._BINS - 1), minlength=self._BINS)
        self.values = {
            "sensor": s,
            "frame": frame,
            "mean_dn": float(patch.mean()),
            "snr": float(patch.mean() / std) if std > 0 else np.inf,
            "snr_predicted": float(s.snr(patch_flux, p["exposure_time"])),
            "clipped_fraction": float(np.mean(frame >= min(s.saturation_dn, s.max_dn))),
            "hist": hist,
            "edges": self.edges,
        }

    def _render(self):
        p, v, a = self.params, self.values, self.artists
        s = v["sensor"]
        a["frame"].set_data((v["frame"] - s.black_level) / (s.max_dn - s.black_level))
        a["hist"].set_data(v["hist"])
        a["saturation"].set_xdata([s.saturation_dn] * 2)
        a["label"].set_text(
            f"t = {p['exposure_time']:.3g} s  ISO {p['iso']:.0f}  f/{p['f_number']:.3g}  "
            f"brightness {p['brightness']:.3g}\n"
            f"grey patch: {v['mean_dn']:.0f} DN above black   SNR {v['snr']:.1f} "
            f"(predicted {v['snr_predicted']:.1f})   clipped {100 * v['clipped_fraction']:.1f}%")

    def _make_controls(self):
        import ipywidgets as w
        p = self.params
        style = {"description_width": "initial"}
        iso = min(self.ISOS, key=lambda x: abs(np.log(x / p["iso"])))
        stop = min(self.F_STOPS, key=lambda x: abs(np.log(x / p["f_number"])))
        return {
            "exposure_time": _log_slider("exposure (s)", p["exposure_time"], 1e-3, 1.0),
            "iso": w.SelectionSlider(options=self.ISOS, value=iso, description="ISO", style=style),
            "f_number": w.SelectionSlider(options=self.F_STOPS, value=stop, description="f-number",
                                          style=style),
            "brightness": _log_slider("brightness", p["brightness"], 1e4, 1e8),
        }

    def _control_values(self):
        out = super()._control_values()
        # SelectionSliders only hold their listed stops: leave them where they are
        # when update() is given an off-list value.
        for name, stops in (("iso", self.ISOS), ("f_number", self.F_STOPS)):
            if name in out and out[name] not in stops:
                del out[name]
        return out


# --------------------------------------------------------------------------------------
# App. A Colour: Bayer mosaic and demosaicing
# --------------------------------------------------------------------------------------

class BayerExplorer(Explorer):
    """A Bayer mosaic, its demosaicing, and the artefacts against a 3-sensor image (App. A, Figure 11).

    The 3-sensor camera records all three colours at every pixel; the Bayer
    camera records one (:func:`camcourse.color.bayer_mosaic`) and interpolates
    the other two (:func:`camcourse.color.demosaic_bilinear` or
    :func:`camcourse.color.demosaic_malvar`). Both sensors are taken as
    noise-free here, so every difference is due to the mosaic.

    Parameters
    ----------
    pattern : {"RGGB", "BGGR", "GRBG", "GBRG"}
    method : {"bilinear", "malvar"}
    zoom : int in [1, 8]
        Magnification of the central crop shown.

    Shown: the mosaic (each pixel in its filter's colour), the reconstruction,
    and the absolute error against the 3-sensor image (x4). ``values``:
    ``mosaic``, ``reconstruction``, ``error`` (full images), ``psnr`` (dB over
    the whole image), ``psnr_detail`` (the grey zone plate, top half),
    ``psnr_colour`` (the saturated colour edges, bottom half), ``crop`` (the
    slices shown).

    Malvar's interpolation borrows the detail of the measured channel for the
    missing ones, which is exact where the colours vary together (grey
    detail) and overshoots where they do not (saturated colour edges):

    Examples
    --------
    >>> ex = BayerExplorer(method="bilinear")
    >>> b = ex.values["psnr_detail"], ex.values["psnr_colour"]
    >>> m = ex.update(method="malvar").values["psnr_detail"], ex.values["psnr_colour"]
    >>> bool(m[0] > b[0] + 5), bool(m[1] < b[1])
    (True, True)
    """

    _defaults = {"pattern": "RGGB", "method": "bilinear", "zoom": 1}
    _checks = {
        "pattern": _choice("pattern", color.PATTERNS),
        "method": _choice("method", ("bilinear", "malvar")),
        "zoom": _integer("zoom", 1, 8),
    }
    _DEMOSAIC = {"bilinear": color.demosaic_bilinear, "malvar": color.demosaic_malvar}
    # The grey zone plate (top half) and the saturated colour edges (bottom half).
    _DETAIL = (slice(0, 48), slice(None))
    _COLOUR = (slice(48, None), slice(None))

    def _build(self):
        self.rgb = scenes.colour_chart()
        fig, a = self.fig, self.artists
        blank = np.zeros_like(self.rgb)
        titles = ("Bayer mosaic", "demosaiced", "|error| x4 vs 3-sensor")
        self.axes = []
        for i, (name, title) in enumerate(zip(("mosaic", "reconstruction", "error"), titles)):
            ax = fig.add_axes([0.01 + 0.33 * i, 0.05, 0.31, 0.72])
            ax.set_axis_off()
            ax.set_title(title, fontsize=8)
            a[name] = ax.imshow(blank, interpolation="nearest",
                                   interpolation_stage="data")
            # The limits stay those of the whole image: a zoomed crop is drawn
            # magnified over the same frame, so a zoom redraws only the images.
            ax.set_autoscale_on(False)
            self.axes.append(ax)
        a["label"] = fig.text(0.02, 0.98, "", va="top", fontsize=8, family="monospace")

    def _compute(self):
        p = self.params
        raw = color.bayer_mosaic(self.rgb, p["pattern"])
        masks = color.bayer_masks(raw.shape, p["pattern"])
        recon = self._DEMOSAIC[p["method"]](raw, p["pattern"])
        H, W = raw.shape
        h, w = max(2, H // p["zoom"]), max(2, W // p["zoom"])
        crop = (slice((H - h) // 2, (H - h) // 2 + h), slice((W - w) // 2, (W - w) // 2 + w))
        self.values = {
            "mosaic": raw,
            "mosaic_rgb": masks * raw[..., None],
            "reconstruction": recon,
            "error": np.abs(recon - self.rgb),
            "psnr": color.psnr(recon, self.rgb, 1.0),
            "psnr_detail": color.psnr(recon[self._DETAIL], self.rgb[self._DETAIL], 1.0),
            "psnr_colour": color.psnr(recon[self._COLOUR], self.rgb[self._COLOUR], 1.0),
            "crop": crop,
        }

    def _render(self):
        p, v, a = self.params, self.values, self.artists
        crop = v["crop"]
        a["mosaic"].set_data(np.clip(v["mosaic_rgb"][crop], 0, 1))
        a["reconstruction"].set_data(np.clip(v["reconstruction"][crop], 0, 1))
        a["error"].set_data(np.clip(4 * v["error"][crop], 0, 1))
        h, w = v["mosaic"][crop].shape
        H, W = v["mosaic"].shape
        half = 0.5 * min(W / w, H / h) * np.array([w, h])   # square pixels, centred in the frame
        centre = (np.array([W, H]) - 1) / 2
        for name in ("mosaic", "reconstruction", "error"):
            a[name].set_extent((centre[0] - half[0], centre[0] + half[0], centre[1] + half[1], centre[1] - half[1]))
        a["label"].set_text(f"pattern {p['pattern']}  {p['method']}  zoom x{p['zoom']}   PSNR against the "
                            f"3-sensor image: {v['psnr']:.1f} dB\n(grey detail {v['psnr_detail']:.1f} dB, "
                            f"saturated colour edges {v['psnr_colour']:.1f} dB)")

    def _make_controls(self):
        import ipywidgets as w
        p = self.params
        style = {"description_width": "initial"}
        return {
            "pattern": w.Dropdown(options=list(color.PATTERNS), value=p["pattern"], description="pattern",
                                  style=style),
            "method": w.ToggleButtons(options=["bilinear", "malvar"], value=p["method"], description="method",
                                      style=style),
            "zoom": w.IntSlider(value=p["zoom"], min=1, max=8, description="zoom", style=style),
        }
