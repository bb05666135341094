"""Interactive explorers for the lectures: each idea of the notes under a slider.

One class per topic, each a thin UI over the library, in a module of its own
(``_aperture``, ``_distortion``, ...; the shared plumbing in ``_base``):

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
wired with ``observe`` to :meth:`~Explorer.update`, above the figure and
its numeric readouts.

Backends
--------
Both notebook modes (inline and ``%matplotlib widget``) are supported, and
an explorer looks and behaves the same in both: its figure is a plain
``matplotlib.figure.Figure`` with an Agg canvas, not registered with pyplot,
and the live picture in the layout is drawn by the page itself
(:mod:`._page`, an ``anywidget``): the figure without its moving artists is
sent once, as a PNG, and each update sends only the moving artists, as the
paths matplotlib would draw (a few kB), which the page draws on a canvas in
the task that receives them. A figure whose moving artists the page cannot
draw (a hatch, say) falls back to a PNG redrawn after each update, in an
``ipywidgets.Image`` (whose ``src`` the browser swaps). Under ipympl no
ipympl canvas is made: in the slideshow its page-side model, which nothing
showed, still cost some key presses 100-250 ms (``bench_slideshow.py``). Setting the widgets' state sends no display
message from the cell, so the saved notebook holds only the widget view
(and the pictures in the widget state: for the page view, also the whole
first picture, which the course website shows). ``Explorer.live_view =
"picture"`` (set on the class before the explorer is made) brings back the
picture views: under ipympl the figure is then made with
``matplotlib.pyplot.figure`` (inside ``pyplot.ioff()``, so it is not shown a
second time at the end of the cell) and its canvas, an ipywidget, is the
live view, with ipympl's zoom, pan and 3-D rotation by mouse; an update
pushes the picture (``canvas.blit``) from the same kernel call.

Either way the layout's text repr is the explorer's repr (short and
deterministic, for ``nbval``), not the default repr of the widget tree, which
would carry the PNG. ``explorer.fig`` shown on its own (the notebooks' static
copy for readers without a kernel) is a complete, ordinary drawing.

Live pictures
-------------
Measured in Chromium (``benchmarks/bench_browser.py``), the time from a key
press to new pixels went mostly to drawing the whole figure, encoding it,
and the page loading and decoding a new PNG (about 20 ms more than a line of
text on the course's 2-core machine). So an update of a live explorer:

- redraws only what moves: the figure without ``explorer.artists`` is drawn
  once and kept as a background; an update draws the artists, plus any
  fixed artist above and overlapping them, in the figure's own order
  (:class:`_LiveFrame`). Limits, titles, 3-D view or figure size changing
  (:meth:`Explorer._static_key`) redraw the background, so the explorers
  keep them fixed while a slider moves (the Bayer zoom magnifies its crop
  within a fixed frame); fixed texts sit below the moving lines (zorder 1)
  and moving labels are glyph markers, made once;
- sends those artists as drawing operations, not pixels (:mod:`._page`): a
  renderer records the paths, markers and glyph outlines matplotlib asks it
  to draw, in canvas pixels with their colours, widths, dashes and clip
  boxes, and the page draws them over the background with the canvas API;
- sends its images as their data pixels: an opaque image shown
  nearest-neighbour puts each data pixel's colour on the screen pixels that
  matplotlib assigns to it, and that assignment, found once per placement by
  drawing an image whose colours number its pixels, is a row and a column
  index per screen pixel (``_LiveFrame._index_map``); the page gathers the
  pixels by it (the same pixels as matplotlib's, tests/test_widgets.py), and
  the PNG views copy them into the Agg buffer the same way;
- leaves out the readouts: the figure texts among ``explorer.artists``
  (the numbers that change on every update) are shown as HTML beside the
  picture, and the picture is cropped to what the figure draws besides them
  (``explorer.crop``); the static figure keeps them;
- is coalesced: control changes arriving while an update runs are merged,
  and only the latest values are drawn next. Across the comm, ipywidgets
  already keeps at most one change per control in flight and sends the
  latest when it finishes, so after a drag the final value is drawn at most
  one update after the release.

The PNG views (the fallback) encode the picture straight from the Agg
buffer with their own writer (unfiltered rows, zlib level 1: a third of the
time of Pillow's encoder for about the same size).

Figures are 8 x 3.5 inches at 100 dpi, shown at their natural size (one
figure pixel per CSS pixel), so that an update, drawing included, takes a few
tens of milliseconds (``benchmarks/bench_widgets.py``).

Conventions (shapes, units, frames) are those of ``docs/conventions.md``.
"""

from __future__ import annotations

from ._aperture import ApertureExplorer

# Besides the public names: the figure size and the PNG writers, for the tests and benchmarks.
from ._base import _DPI, FIGSIZE, Explorer, _encode_png, _png, ipympl_active  # noqa: F401
from ._bayer import BayerExplorer
from ._calibration import CalibrationExplorer
from ._camera import CameraExplorer
from ._distortion import DistortionExplorer
from ._rotation import RotationExplorer
from ._sensor import SensorExplorer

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

# The public classes give this package, their import path, as their home
# (``camcourse.widgets.ApertureExplorer``), not the private module that
# defines them; their doctests run from here.
for _public in (
    Explorer,
    ApertureExplorer,
    DistortionExplorer,
    CameraExplorer,
    RotationExplorer,
    CalibrationExplorer,
    SensorExplorer,
    BayerExplorer,
    ipympl_active,
):
    _public.__module__ = __name__
del _public
