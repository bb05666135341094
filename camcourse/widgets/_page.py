"""The explorers' live view drawn in the page: what moves is sent as paths, not pixels (course machinery).

Not a part of the notes: the live picture of every explorer of
:mod:`camcourse.widgets` (issue 15). Measured in Chromium, a PNG that
replaces an ``<img>`` costs the page about 20 ms more than a line of text
(loading and decoding it before the frame that shows it), and raw pixels
cost as much again to carry through the server and the websocket. So the
figure's fixed part (axes, ticks, labels, fixed artists) goes to the page
once, as a PNG, and each update sends only the moving artists, recorded as
matplotlib draws them: :class:`_Recorder` is a renderer that keeps each
path it is asked to draw, in canvas pixels, with its paint (colours, line
width, dashes, caps, joins, clip box), and each marker and its positions;
text is drawn as glyph paths. Opaque nearest-neighbour images, the only
images an explorer moves, go as their data pixels and the index maps of
``_LiveFrame`` (which screen pixel shows which data pixel, found from
matplotlib's own drawing). The page (``_page.js``, an ``anywidget``) draws
a frame in the task that receives it, on one canvas: the background, then
the operations in order.

A figure that draws something the recorder cannot represent (a hatch, a
sketch, a Gouraud triangle, an image other than those) raises
:class:`_Unsupported`, and its explorer keeps the PNG view.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.backend_bases import GraphicsContextBase, RendererBase
from matplotlib.path import Path as MplPath
from matplotlib.transforms import Affine2D

_ESM = Path(__file__).with_name("_page.js")


class _Unsupported(Exception):
    """The figure draws something the page view cannot replay."""


class _Recorder(RendererBase):
    """A matplotlib renderer that records what it is asked to draw, for :file:`_page.js`.

    Parameters
    ----------
    agg : RendererAgg
        The figure's own renderer: sizes, text metrics and pixels per point
        come from it, so the artists lay out as they do on Agg.
    origin : (int, int)
        The top row and left column of the canvas in the figure's pixels
        (the explorer's crop).

    Attributes
    ----------
    ops : list of dict
        The operations, in drawing order (``kind``: "path", "markers" or "image").
    buffers : list of bytes
        Binary parts of the frame: 0 the x, y pairs (float32), 1 the path
        codes (uint8), then image data and index maps.
    """

    def __init__(self, agg, origin=(0, 0)):
        super().__init__()
        self._agg = agg
        self._height = agg.height
        self._row0, self._col0 = origin
        self.ops = []
        self._xy, self._codes, self._n = [], [], 0
        self.buffers = [b"", b""]

    # --- what the artists ask of a renderer: as on Agg ----------------------------------
    def points_to_pixels(self, points):
        return self._agg.points_to_pixels(points)

    def get_canvas_width_height(self):
        return self._agg.get_canvas_width_height()

    def get_text_width_height_descent(self, s, prop, ismath):
        return self._agg.get_text_width_height_descent(s, prop, ismath)

    def flipy(self):
        return False

    def option_image_nocomposite(self):
        return True

    def new_gc(self):
        return GraphicsContextBase()

    # --- the record ----------------------------------------------------------------------
    def _canvas(self, xy):
        """Display coordinates (y up, origin bottom left) to the canvas's (y down, origin at the crop)."""
        out = np.empty_like(xy, dtype=np.float64)
        out[:, 0] = xy[:, 0] - self._col0
        out[:, 1] = self._height - xy[:, 1] - self._row0
        return out

    def _put(self, xy, codes):
        """Append points and their codes; return (start, count) for the page."""
        start = self._n
        self._xy.append(np.asarray(xy, np.float32))
        self._codes.append(np.asarray(codes, np.uint8))
        self._n += len(xy)
        return [start, len(xy)]

    def _path(self, path, transform, stroke_width, snap, simplify=False):
        """A path in canvas pixels, NaN gaps as new subpaths, simplified (if asked) and snapped as Agg does."""
        clean = path.cleaned(transform=transform, remove_nans=True, simplify=simplify, curves=True)
        xy, codes = clean.vertices[:-1], clean.codes[:-1]  # without the final STOP
        # Agg counts the path's own vertices against the snapping limit, not the simplified ones.
        return _snapped(self._canvas(xy), codes, stroke_width, snap, len(path.vertices))[0], codes

    def _paint(self, gc, rgb_face):
        """An operation's paint from a graphics context: stroke, width, cap, join, dashes, fill, clip box and path."""
        if gc.get_hatch() is not None:
            raise _Unsupported("hatch")
        if gc.get_sketch_params() is not None:
            raise _Unsupported("sketch")
        op = {}
        width = self.points_to_pixels(gc.get_linewidth())
        if width > 0:
            op["stroke"] = [float(c) for c in gc.get_rgb()]
            op["lw"] = float(width)
            op["cap"], op["join"] = gc.get_capstyle(), gc.get_joinstyle()
            offset, dashes = gc.get_dashes()
            if dashes is not None and len(dashes):
                op["dash"] = [
                    float(self.points_to_pixels(offset or 0)),
                    [float(self.points_to_pixels(d)) for d in dashes],
                ]
        if rgb_face is not None:
            face = list(rgb_face)
            # As Agg: the face takes the context's alpha when it is forced or the face has none.
            alpha = gc.get_alpha() if gc.get_forced_alpha() or len(face) == 3 else face[3]
            op["fill"] = [float(c) for c in face[:3]] + [float(alpha)]
        box = gc.get_clip_rectangle()
        if box is not None:
            # Rounded as Agg rounds its clip box, half up (np.round would take a half to even).
            x0, x1 = np.floor(box.x0 + 0.5), np.floor(box.x1 + 0.5)
            y0, y1 = np.floor(self._height - box.y1 + 0.5), np.floor(self._height - box.y0 + 0.5)
            op["clip"] = [float(x0 - self._col0), float(y0 - self._row0), float(x1 - x0), float(y1 - y0)]
        clip_path, clip_trans = gc.get_clip_path()
        if clip_path is not None:
            xy, codes = self._path(clip_path, clip_trans, 0.0, False)
            op["clip_path"] = self._put(xy, codes)
        return op

    def draw_path(self, gc, path, transform, rgbFace=None):
        op = self._paint(gc, rgbFace)
        if "stroke" not in op and "fill" not in op:
            return
        # Agg simplifies an unfilled path that asks for it (path.simplify_threshold, a ninth of
        # a pixel by default: a long curve's nearly collinear points): so does the page, and they are not sent.
        simplify = path.should_simplify and rgbFace is None
        xy, codes = self._path(path, transform, op.get("lw", 0.0), gc.get_snap(), simplify)
        if not len(xy):
            return
        op["kind"], op["path"] = "path", self._put(xy, codes)
        self.ops.append(op)

    def draw_markers(self, gc, marker_path, marker_trans, path, trans, rgbFace=None):
        op = self._paint(gc, rgbFace)
        if "stroke" not in op and "fill" not in op:
            return
        at = trans.transform(path.vertices)
        at = at[np.isfinite(at).all(axis=1)]
        if not len(at):
            return
        # Agg puts a marker at the centre of the pixel its position rounds to
        # (compared with Agg's own drawing, a marker at the corner is half a pixel off).
        at = np.floor(self._canvas(at) + 0.5) + 0.5
        mark = marker_path.cleaned(transform=marker_trans, remove_nans=True, curves=True)
        mxy = np.array(mark.vertices[:-1], dtype=np.float64)
        mxy[:, 1] *= -1  # relative to the position, y down
        # Agg snaps a rectilinear marker as it snaps a path, about its pixel's
        # corner (it centres only the others): relative to the centre, half a pixel less.
        mxy, snapped = _snapped(mxy, mark.codes[:-1], op.get("lw", 0.0), gc.get_snap(), len(marker_path.vertices))
        if snapped:
            mxy -= 0.5
        op["kind"] = "markers"
        op["path"] = self._put(mxy, mark.codes[:-1])
        op["at"] = self._put(at, np.full(len(at), MplPath.MOVETO))
        self.ops.append(op)

    def draw_text(self, gc, x, y, s, prop, angle, ismath=False, mtext=None):
        """Text as its glyphs' outlines (as ``RendererBase`` draws it), the outlines kept per string and font."""
        features = language = None
        if mtext is not None:
            features, language = mtext.get_fontfeatures(), mtext.get_language()
        font = (tuple(prop.get_family()), prop.get_slant(), prop.get_variant(), prop.get_weight())
        font += (prop.get_stretch(), prop.get_size(), prop.get_file(), prop.get_math_fontfamily())
        key = (s, ismath, font, tuple(features) if features else None, language)
        glyphs = _GLYPHS.get(key)
        if glyphs is None:
            if len(_GLYPHS) >= 512:
                _GLYPHS.clear()
            verts, codes = self._text2path.get_text_path(prop, s, ismath=ismath, features=features, language=language)
            glyphs = _GLYPHS[key] = MplPath(verts, codes)
        scale = self.points_to_pixels(prop.get_size_in_points()) / self._text2path.FONT_SCALE
        gc.set_linewidth(0.0)
        self.draw_path(gc, glyphs, Affine2D().scale(scale).rotate_deg(angle).translate(x, y), rgbFace=gc.get_rgb())

    def draw_image(self, gc, x, y, im, transform=None):
        raise _Unsupported("an image that is not an opaque nearest-neighbour picture")

    def draw_gouraud_triangles(self, gc, triangles_array, colors_array, transform):
        raise _Unsupported("Gouraud triangles")

    def image(self, rgba, index):
        """An opaque image copied by an index map (``_LiveFrame._index_map``)."""
        (r0, _r1, c0, _c1), rows, cols = index
        k = len(self.buffers)
        self.buffers += [
            np.ascontiguousarray(rgba).tobytes(),
            np.asarray(rows, np.int32).tobytes(),
            np.asarray(cols, np.int32).tobytes(),
        ]
        self.ops.append(
            {
                "kind": "image",
                "data": k,
                "rows": k + 1,
                "cols": k + 2,
                "width": int(rgba.shape[1]),
                "at": [int(c0 - self._col0), int(r0 - self._row0)],
            }
        )

    def frame(self, width, height):
        """The record as the widget's ``frame`` state (JSON with its binary parts)."""
        if self._xy:
            self.buffers[0] = np.concatenate(self._xy).tobytes()
            self.buffers[1] = np.concatenate(self._codes).tobytes()
        return {"width": int(width), "height": int(height), "ops": self.ops, "buffers": list(self.buffers)}


def _snapped(xy, codes, stroke_width, snap, count=None):
    """Canvas points ``xy`` (N, 2) as Agg's PathSnapper moves them, and whether it did.

    Parameters
    ----------
    xy : (N, 2) array
        The path's points in canvas pixels.
    codes : (N,) uint8 array
        Their matplotlib path codes.
    stroke_width : float
        The line width in pixels (0 for a fill).
    snap : bool or None
        The graphics context's snap setting: True always, None (auto) for a
        rectilinear path (:func:`_rectilinear`), False never.
    count : int, optional
        The vertices of the path as drawn (before simplifying), against
        :func:`_rectilinear`'s limit; ``len(xy)`` by default.

    Returns
    -------
    xy : (N, 2) array
        Moved to pixel centres for an odd line width, to pixel edges for an
        even one, or unchanged.
    snapped : bool
        Whether they were moved.
    """
    if snap is False or (snap is None and not _rectilinear(xy, codes, count)):
        return xy, False
    offset = 0.5 if int(np.floor(stroke_width + 0.5)) % 2 else 0.0
    return np.floor(xy + 0.5) + offset, True


def _rectilinear(xy, codes, count=None):
    """True for a path of straight horizontal and vertical segments only, of at most 1024 points (``count``).

    Only the LINETO segments count, as in Agg: a CLOSEPOLY's vertex is a
    placeholder (``Path.cleaned`` gives (0, 0)), not a point of the path.
    """
    count = len(xy) if count is None else count
    if count > 1024 or len(xy) < 2:
        return False
    # Plain comparisons rather than np.isin or fancy indexing: this runs for every
    # path of every update, most of them a few points long.
    curved = (codes == MplPath.CURVE3) | (codes == MplPath.CURVE4)
    if curved.any():
        return False
    step = np.abs(xy[1:] - xy[:-1])
    straight = (step[:, 0] < 1e-4) | (step[:, 1] < 1e-4) | (codes[1:] != MplPath.LINETO)
    return bool(straight.all())


def _view_class():
    """The page view's widget class, made on first use (anywidget is imported only for a notebook)."""
    global _VIEW
    if _VIEW is None:
        import anywidget
        import traitlets

        class LivePage(anywidget.AnyWidget):
            """An explorer's live picture: the figure's fixed part (PNG) and its moving part (paths)."""

            _esm = traitlets.Unicode(_ESM.read_text()).tag(sync=True)
            background = traitlets.Bytes(b"").tag(sync=True)
            frame = traitlets.Dict({}).tag(sync=True)
            # The whole first picture, for a reader without the JavaScript (the
            # course website's still of a saved notebook); the page never draws it.
            still = traitlets.Bytes(b"").tag(sync=True)
            # The numeric readouts (HTML, Explorer.readout_html), beside the picture or above it.
            readout = traitlets.Unicode("").tag(sync=True)
            readout_beside = traitlets.Bool(False).tag(sync=True)

        _VIEW = LivePage
    return _VIEW


_VIEW = None
# Glyph outlines of the strings drawn, by string and font: an explorer's moving
# texts repeat (TextToPath costs about 1 ms per string).
_GLYPHS: dict = {}
