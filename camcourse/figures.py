"""The figures of the notes, regenerated from the library (one function per figure).

Every function returns a :class:`matplotlib.figure.Figure` built directly (not
through ``pyplot``, so nothing is left behind in a notebook's figure manager)
and computes what it draws with camcourse's own functions: the thin-lens
numbers of Figure 1 come from :mod:`camcourse.optics`, the grids of Figure 3
from :func:`camcourse.distortion.distort`, the frames of Figure 4 from
:class:`camcourse.camera.Camera`, and so on. Where the notes show a photograph,
the figure shows a synthetic picture made by the matching model (depth-dependent
pillbox blur for Figures 1(b), 1(c) and 2, the sensor model for Figure 9).

:func:`save_all` writes every figure to a folder (PNG, plus SVG for the line
drawings) with the metadata that would change from run to run stripped, so
regenerating the committed ``figures/`` folder changes no byte. The command
``camcourse figures -o figures`` calls it.

Examples
--------
>>> fig = figure_8_gamma()
>>> len(fig.axes), fig.get_size_inches().tolist()
(1, [9.0, 6.0])
"""

from __future__ import annotations

from pathlib import Path

import matplotlib
import matplotlib.ticker
import numpy as np
from matplotlib.figure import Figure
from matplotlib.colors import hsv_to_rgb
from matplotlib.patches import Circle, Ellipse, FancyArrowPatch, FancyBboxPatch, Polygon, Rectangle

from . import camera as _camera
from . import distortion as _distortion
from . import optics as _optics
from . import rotation as _rotation
from ._validate import as_float_array, as_int_in_range

__all__ = [
    "figure_1a_focusing",
    "figure_1bc_aperture_scene",
    "figure_2_shallow_dof",
    "figure_3_distortion_grids",
    "figure_4_reference_systems",
    "figure_6_targets",
    "figure_7_ellipse_centre",
    "figure_8_gamma",
    "figure_9_iso_noise",
    "figure_10_sensor_model",
    "figure_11a_beam_splitter",
    "figure_11b_bayer",
    "figure_12_half_open_ball",
    "figure_13_rodrigues_vectors",
    "rodrigues_vectors",
    "half_open_ball_samples",
    "FIGURES",
    "save_all",
    "rc_params",
]

# Seed of every random draw in this module (scene textures, sensor noise).
SEED = 20210322

# Sizes in inches at 100 dpi.  Each function lays its figure out at a nominal
# 6-inch width; ``_figure`` scales the canvas by ``_SCALE`` and ``_pt`` the fonts
# by as much (never below 10 pt), so a figure shown at its natural size is
# legible on a projector: 900 pixels wide, text of 10 pt or more.
_DPI = 100
_SCALE = 1.5
_MIN_PT = 10.0
_SMALL = (6.0, 4.0)

# The Nikon D200 sensor width of §1.2, in mm: the synthetic photographs of
# Figures 1 and 2 are this wide, so a blur circle in mm maps to pixels by it.
_D200_SENSOR_WIDTH = 23.6


def _figure(size=_SMALL, layout="constrained") -> Figure:
    fig = Figure(figsize=(size[0] * _SCALE, size[1] * _SCALE), dpi=_DPI, layout=layout)
    return fig


def _pt(size):
    """Font size for a figure laid out at nominal size: scaled with the canvas, at least 10 pt."""
    return max(_MIN_PT, _SCALE * size)


def _legible(fig):
    """Raise every text of ``fig`` (tick labels included) to at least ``_MIN_PT``."""
    for text in fig.findobj(matplotlib.text.Text):
        if text.get_text() and text.get_fontsize() < _MIN_PT:
            text.set_fontsize(_MIN_PT)
    return fig


# --------------------------------------------------------------------------- Figure 1(a)
def figure_1a_focusing(focal_length=50.0, f_number=2.0, object_distance=150.0):
    """Figure 1(a): a thin lens, its aperture, three image planes and the cone of rays.

    The candle tip at ``object_distance`` is imaged at
    ``optics.image_distance(focal_length, object_distance)`` (plane 2). Planes 1
    and 3 are placed where the lens would focus a plane twice as far and one
    at three quarters of the distance; the blur segments drawn there are the
    circles of confusion ``optics.circle_of_confusion`` for the candle tip.
    The aperture has diameter ``optics.aperture_diameter(f, n)``. Lengths in mm.

    Parameters
    ----------
    focal_length : float
        Focal length ``f`` (mm).
    f_number : float
        F-number ``n``.
    object_distance : float
        Distance of the candle from the lens (mm), > ``focal_length``.

    Returns
    -------
    matplotlib.figure.Figure

    Examples
    --------
    >>> fig = figure_1a_focusing()
    >>> sorted(ln.get_gid() for ln in fig.axes[0].lines if ln.get_gid())
    ['coc-1', 'coc-3']
    """
    f, n, d = float(focal_length), float(f_number), float(object_distance)
    a = _optics.aperture_diameter(f, n)
    focus = {1: 2.0 * d, 2: d, 3: 0.7 * d}            # object planes each image plane focuses
    v = {i: _optics.image_distance(f, s) for i, s in focus.items()}
    coc = {i: _optics.circle_of_confusion(f, n, s, d) for i, s in focus.items()}
    h = 0.2 * d                                         # candle-tip height above the axis
    tip_image = np.array([v[2], -h * v[2] / d])         # thin lens: image on the chief ray

    fig = _figure((6.0, 2.6))
    ax = fig.add_subplot()
    ax.set_aspect("equal")
    ax.axis("off")
    x_end = v[3] + 0.15 * v[2]
    ax.axhline(0.0, color="0.6", lw=0.6, ls="-.", zorder=0)

    # Cone of rays from the tip through the aperture edges, converging on plane 2
    # and diverging beyond it (the part plane 3 cuts).
    edges = np.array([[0.0, a / 2], [0.0, -a / 2]])
    ax.add_patch(Polygon([[-d, h], edges[0], edges[1]], closed=True, fc="gold", ec="none", alpha=0.35))
    ax.add_patch(Polygon([edges[0], tip_image, edges[1]], closed=True, fc="orange", ec="none", alpha=0.35))
    for e in edges:
        beyond = tip_image + (tip_image - e) * (x_end - v[2]) / v[2]
        ax.plot([-d, e[0], tip_image[0], beyond[0]], [h, e[1], tip_image[1], beyond[1]],
                color="darkorange", lw=1.0)
    ax.plot([-d, x_end], [h, -h * x_end / d], color="0.4", lw=0.7, ls="--")   # chief ray

    # Candle: body, wick, flame (its tip is the imaged point).
    ax.add_patch(Rectangle((-d - 0.04 * d, -0.25 * d), 0.08 * d, 0.25 * d + 0.6 * h, fc="ivory", ec="0.3"))
    ax.add_patch(Polygon([[-d - 0.025 * d, 0.62 * h], [-d, h], [-d + 0.025 * d, 0.62 * h], [-d, 0.55 * h]],
                         closed=True, fc="orangered", ec="darkred", lw=0.6))

    # Lens and aperture stop.
    ax.add_patch(Ellipse((0.0, 0.0), 0.08 * d, 1.5 * a, fc="lightblue", ec="steelblue"))
    stop_x = -0.08 * d
    for sgn in (1, -1):
        ax.plot([stop_x, stop_x], [sgn * a / 2 * 1.02, sgn * 0.85 * a], color="k", lw=3)
    ax.annotate("", xy=(stop_x - 0.03 * d, a / 2), xytext=(stop_x - 0.03 * d, -a / 2),
                arrowprops=dict(arrowstyle="<->", lw=0.7))
    ax.text(stop_x, 0.9 * a, f"aperture a = f/{n:g} = {a:.1f} mm", ha="center", va="bottom", fontsize=_pt(7))

    # Image planes 1, 2, 3 and the blur circles they cut.
    top = 0.8 * a
    for i in (1, 2, 3):
        ax.plot([v[i], v[i]], [-top * 1.3, top * 0.7], color="k" if i == 2 else "0.35", lw=1.2)
        ax.text(v[i], top * 0.75, str(i), ha="center", va="bottom", fontsize=_pt(9),
                fontweight="bold" if i == 2 else "normal")
        centre = -h * v[i] / d
        if coc[i] > 0:
            seg = ax.plot([v[i], v[i]], [centre - coc[i] / 2, centre + coc[i] / 2], color="crimson", lw=3.5,
                          solid_capstyle="butt")[0]
            seg.set_gid(f"coc-{i}")
            # Behind the lens the rays diverge past plane 3, so its label goes up by the numeral.
            right = i == 3
            ax.text(v[i] + (0.03 if right else -0.015) * d, top * 0.75 if right else -top * 1.3,
                    f"c = {coc[i]:.1f} mm", fontsize=_pt(7), color="crimson", ha="left" if right else "right",
                    va="bottom")
    ax.plot(*tip_image, "o", color="crimson", ms=3)
    ax.annotate("", xy=(v[2], -top * 1.6), xytext=(0.0, -top * 1.6), arrowprops=dict(arrowstyle="<->", lw=0.7))
    ax.text(v[2] / 2, -top * 1.65, f"focal distance {v[2]:.0f} mm", ha="center", va="top", fontsize=_pt(7))
    ax.set_xlim(-1.1 * d, x_end)
    fig.suptitle(f"Focusing: f = {f:g} mm, f/{n:g}, candle at {d:g} mm", fontsize=_pt(9))
    return fig


# ------------------------------------------------------------------ Figures 1(b), 1(c), 2
def _bookshelf_scene(shape=(150, 240), near=400.0, far=4000.0, rng=SEED):
    """A synthetic shelf of books receding from ``near`` (left) to ``far`` (right), in mm.

    Returns the sharp RGB image (H, W, 3) in [0, 1], the depth of every pixel
    (H, W), one depth per book plus a back wall, and the column span of the
    black-and-white book that the figures focus on.
    """
    gen = np.random.default_rng(rng)
    H, W = shape
    widths = gen.integers(8, 15, size=W // 8)
    starts = np.concatenate([[0], np.cumsum(widths)])
    starts = starts[starts < W]
    n_books = starts.size
    # Depth along an oblique shelf: equal steps in inverse depth look evenly spaced.
    depth_of_book = 1.0 / np.linspace(1.0 / near, 1.0 / far, n_books)
    wall_depth = 1.25 * far
    img = np.empty((H, W, 3))
    img[:] = (0.55, 0.5, 0.42)                               # back wall
    rows = np.arange(H)[:, None]
    img += 0.06 * np.sin(rows / 3.0 + np.arange(W)[None, :] / 5.0)[..., None]   # wall texture
    depth = np.full((H, W), wall_depth)
    focus_book = n_books // 3
    for b, x0 in enumerate(starts):
        x1 = min(W, x0 + widths[b])
        top = int(gen.integers(H // 8, H // 3))
        if b == focus_book:
            colour = np.ones(3)
            spine = np.zeros(3)
        else:
            colour = hsv_to_rgb([gen.random(), gen.uniform(0.4, 0.8), gen.uniform(0.35, 0.8)])
            spine = np.clip(colour * 0.35 + 0.65 * gen.random(), 0, 1)
        img[top:, x0:x1] = colour
        # Fine horizontal detail (titles, bands): what defocus washes out first.
        period = 3 if b == focus_book else int(gen.integers(4, 9))
        band = ((rows[top:, 0] - top) // period) % 2 == 0
        if b == focus_book:
            img[top:, x0:x1][band] = spine
        else:
            for y0 in gen.integers(top + 4, H - 6, size=3):
                img[y0:y0 + 3, x0 + 2:x1 - 2] = spine
        img[top:, x0] *= 0.6                                  # spine edge
        depth[top:, x0:x1] = depth_of_book[b]
    return np.clip(img, 0.0, 1.0), depth, depth_of_book, focus_book


_SCENE_FOCAL_LENGTH = 50.0   # mm


def _render_scene(f_number, focus_distance, scene):
    img, depth, _, _ = scene
    pitch = _D200_SENSOR_WIDTH / img.shape[1]
    out = _optics.blur_by_depth(img, depth, _SCENE_FOCAL_LENGTH, f_number, focus_distance, pitch)
    return np.clip(out, 0.0, 1.0)


def figure_1bc_aperture_scene(wide=4.2, narrow=29.0, wide_exposure=1 / 8, narrow_exposure=5.0):
    """Figures 1(b) and 1(c): one scene through a wide and a narrow aperture.

    A synthetic shelf of books at depths from 0.4 m to 4 m, focused on the
    black-and-white book, is blurred layer by layer with the pillbox of each
    book's circle of confusion (``optics.blur_by_depth``, 50 mm lens, image as
    wide as the 23.6 mm D200 sensor of §1.2). At f/4.2 only a shallow range of
    depths is sharp, and the near books blur more than the far ones; at f/29
    everything is sharp. The exposure needed at f/29 is
    ``optics.exposure_ratio(4.2, 29)`` (about 48) times longer.

    Parameters
    ----------
    wide, narrow : float
        The two f-numbers (the notes' f/4.2 and f/29).
    wide_exposure : float
        Exposure time at the wide aperture, s (the notes' 1/8 s).
    narrow_exposure : float
        Exposure time at the narrow aperture, s (the notes' 5 s, forty times
        longer; the area ratio alone would ask about 48 times, 6 s).

    Returns
    -------
    matplotlib.figure.Figure

    Examples
    --------
    >>> fig = figure_1bc_aperture_scene()
    >>> [ax.get_title() for ax in fig.axes]
    ['(b) f/4.2, 1/8 s', '(c) f/29, 5 s']
    """
    scene = _bookshelf_scene()
    focus = scene[2][scene[3]]
    ratio = _optics.exposure_ratio(wide, narrow)
    fig = _figure((6.0, 2.4))
    axes = fig.subplots(1, 2)
    for ax, n, t, tag in ((axes[0], wide, wide_exposure, "(b)"), (axes[1], narrow, narrow_exposure, "(c)")):
        ax.imshow(_render_scene(n, focus, scene), interpolation="nearest")
        ax.set_title(f"{tag} f/{n:g}, {_exposure_label(t)}", fontsize=_pt(8))
        ax.set_xticks([])
        ax.set_yticks([])
    fig.suptitle(f"Focused at {focus / 1000:.2f} m; f/{wide:g} to f/{narrow:g}: the aperture area asks "
                 f"{ratio:.1f}x the exposure, the notes used {narrow_exposure / wide_exposure:.0f}x",
                 fontsize=_pt(8))
    return fig


def _exposure_label(t):
    return f"1/{1 / t:.0f} s" if t < 1 else f"{t:.3g} s"


def figure_2_shallow_dof(f_number=2.0, coc_pixels=2.0):
    """Figure 2: a shallow depth of field isolates what is in focus.

    The scene of Figure 1(b) focused on a near book at f/2 (left), and the
    circle of confusion against depth (right, ``optics.circle_of_confusion``)
    with the depth-of-field band (``optics.depth_of_field``) for an acceptable
    blur of ``coc_pixels`` pixels. The dots are the books of the scene.

    Parameters
    ----------
    f_number : float
        F-number of the wide aperture.
    coc_pixels : float
        Largest acceptable blur circle, in pixels of the rendered image.

    Returns
    -------
    matplotlib.figure.Figure

    Examples
    --------
    >>> fig = figure_2_shallow_dof()
    >>> fig.axes[0].images[0].get_array().shape
    (150, 240, 3)
    """
    scene = _bookshelf_scene()
    img, _, book_depths, _ = scene
    pitch = _D200_SENSOR_WIDTH / img.shape[1]
    focus = book_depths[2]
    f = _SCENE_FOCAL_LENGTH
    coc = coc_pixels * pitch
    near, far = _optics.depth_of_field(f, f_number, focus, coc)
    fig = _figure((6.0, 2.6))
    ax_img, ax_plot = fig.subplots(1, 2)
    ax_img.imshow(_render_scene(f_number, focus, scene), interpolation="nearest")
    ax_img.set_xticks([])
    ax_img.set_yticks([])
    ax_img.set_title(f"f/{f_number:g}, focused at {focus / 1000:.2f} m", fontsize=_pt(8))

    d = np.geomspace(book_depths.min() * 0.8, book_depths.max() * 1.2, 400)
    c_px = _optics.circle_of_confusion(f, f_number, focus, d) / pitch
    ax_plot.axvspan(near / 1000, far / 1000, color="lightgreen", alpha=0.6,
                    label=f"depth of field\n{near / 1000:.2f} to {far / 1000:.2f} m")
    ax_plot.plot(d / 1000, c_px, color="k", lw=1.2)
    ax_plot.plot(book_depths / 1000, _optics.circle_of_confusion(f, f_number, focus, book_depths) / pitch,
                 "o", ms=3, color="tab:blue", label="books")
    ax_plot.axhline(coc_pixels, color="crimson", lw=0.8, ls="--", label=f"c = {coc_pixels:g} px")
    ax_plot.set_xscale("log")
    ticks = [0.5, 1, 2, 4]
    ax_plot.set_xticks(ticks, [f"{t:g}" for t in ticks])
    ax_plot.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
    ax_plot.set_xlabel("object distance (m)", fontsize=_pt(8))
    ax_plot.set_ylabel("blur circle (pixels)", fontsize=_pt(8))
    ax_plot.tick_params(labelsize=_pt(7))
    ax_plot.legend(fontsize=_pt(6), loc="lower right")
    fig.suptitle("A shallow depth of field draws attention to what is in focus", fontsize=_pt(8))
    return fig


# --------------------------------------------------------------------------- Figure 3
def _grid_lines(half_width=1.0, half_height=0.75, lines=(9, 7), samples=41):
    """Polylines of a rectangular grid in canonical coordinates: (L, samples, 2)."""
    xs = np.linspace(-half_width, half_width, lines[0])
    ys = np.linspace(-half_height, half_height, lines[1])
    t_x = np.linspace(-half_width, half_width, samples)
    t_y = np.linspace(-half_height, half_height, samples)
    vertical = np.stack(np.broadcast_arrays(xs[:, None], t_y[None, :]), axis=-1)
    horizontal = np.stack(np.broadcast_arrays(t_x[None, :], ys[:, None]), axis=-1)
    return np.concatenate([vertical, horizontal])


PINCUSHION_K = (0.12, 0.02)
BARREL_K = (-0.12, 0.0)


def figure_3_distortion_grids(pincushion=PINCUSHION_K, barrel=BARREL_K):
    """Figure 3: an undistorted grid, and the same grid with pincushion and barrel distortion.

    The grid lines are sampled finely in canonical coordinates ``x`` and
    mapped by ``distortion.distort`` with ``k = (k1, k2)``: ``k1 > 0`` moves
    points away from the principal point (pincushion), ``k1 < 0`` towards it
    (barrel), by an amount growing with ``|x|^2``. The undistorted grid is
    repeated in light grey in (b) and (c) for comparison.

    Parameters
    ----------
    pincushion, barrel : (2,) array_like
        ``(k1, k2)`` of panels (b) and (c).

    Returns
    -------
    matplotlib.figure.Figure

    Examples
    --------
    >>> fig = figure_3_distortion_grids()
    >>> len(fig.axes), sum(ln.get_gid() == "grid" for ln in fig.axes[1].lines)
    (3, 16)
    """
    grid = _grid_lines()
    panels = (("(a) undistorted", None), (f"(b) pincushion k = {tuple(pincushion)}", pincushion),
              (f"(c) barrel k = {tuple(barrel)}", barrel))
    fig = _figure((6.0, 1.9))
    axes = fig.subplots(1, 3)
    for ax, (title, k) in zip(axes, panels):
        lines = grid if k is None else _distortion.distort(grid, k)
        if k is not None:
            for line in grid:
                ax.plot(line[:, 0], line[:, 1], color="0.82", lw=0.6, gid="reference")
        for line in lines:
            ax.plot(line[:, 0], line[:, 1], color="k", lw=0.8, gid="grid")
        ax.plot(0, 0, "+", color="crimson", ms=5)
        ax.set_aspect("equal")
        ax.set_xlim(-1.45, 1.45)
        ax.set_ylim(-1.1, 1.1)
        ax.invert_yaxis()                  # image rows grow downwards
        ax.axis("off")
        ax.set_title(title, fontsize=_pt(7))
    return fig


# --------------------------------------------------------------------------- Figure 4
def _camera_to_world(cam, X):
    """Invert ``X = R (W - t)``: world coordinates of camera-frame points (..., 3)."""
    return np.asarray(X) @ cam.R + cam.t


def figure_4_reference_systems(elev=18, azim=-60):
    """Figure 4: the world, camera, canonical-image and pixel reference systems.

    A :class:`~camcourse.camera.Camera` looks at a planar grid that holds the
    world frame ``W1, W2, W3``. Its frame ``X1, X2, X3`` is drawn at the camera
    centre ``t`` along the rows ``i, j, k`` of ``R``; the canonical image plane
    is the plane ``X3 = 1``, bounded by the image of the pixel rectangle
    (``Camera.to_canonical`` of its corners); the pixel frame ``xi1, xi2`` starts
    at the centre of the top-left pixel. A world point ``W``, its ray to the
    camera centre and its canonical projection ``x = p(R (W - t))`` complete the
    picture (eq. (1)).

    Parameters
    ----------
    elev : float
        Elevation of the 3-D view, degrees (matplotlib's ``Axes3D.view_init``).
    azim : float
        Azimuth of the 3-D view, degrees.

    Returns
    -------
    matplotlib.figure.Figure

    Examples
    --------
    >>> fig = figure_4_reference_systems()
    >>> fig.axes[0].name
    '3d'
    """
    size = (640, 480)
    from . import imaging

    w, h = size
    cam = imaging.look_at([2.4, -2.4, 2.4], [1.0, 0.8, 0.0], up=(0.0, 0.0, 1.0),
                          pi=((w - 1) / 2, (h - 1) / 2), s=(700.0, 700.0))
    fig = _figure((6.0, 3.1))
    ax = fig.add_subplot(projection="3d")

    # World frame and a planar target grid in the W1-W2 plane.
    g = np.linspace(0.0, 2.0, 5)
    for v in g:
        ax.plot([v, v], [0, 2], [0, 0], color="0.75", lw=0.6)
        ax.plot([0, 2], [v, v], [0, 0], color="0.75", lw=0.6)
    _frame(ax, np.zeros(3), np.eye(3), 1.0, ("$W_1$", "$W_2$", "$W_3$"), "k", "world")

    # Camera frame: axes along the rows of R, at t.
    _frame(ax, cam.t, cam.R, 0.6, ("$X_1$", "$X_2$", "$X_3$"), "tab:blue", "camera", label_at=1.35)
    ax.text(*(cam.t + np.array([0.0, 0.0, 0.3])), "$\\mathbf{t}$", color="tab:blue", fontsize=_pt(9))

    # Canonical image plane X3 = 1, bounded by the pixel rectangle.
    corners_px = np.array([[-0.5, -0.5], [w - 0.5, -0.5], [w - 0.5, h - 0.5], [-0.5, h - 0.5]])
    corners_x = cam.to_canonical(corners_px)
    corners_W = _camera_to_world(cam, np.column_stack([corners_x, np.ones(4)]))
    loop = np.vstack([corners_W, corners_W[:1]])
    ax.plot(*loop.T, color="tab:purple", lw=1.0, gid="image-plane")
    ax.add_collection3d(_poly3d([corners_W], "tab:purple", 0.12))
    for c in corners_W:
        ax.plot(*np.stack([cam.t, c]).T, color="tab:purple", lw=0.4, ls=":")

    # Pixel frame: origin at pixel (0, 0), xi1 along columns, xi2 along rows.
    origin_W = _camera_to_world(cam, np.append(cam.to_canonical([[0.0, 0.0]])[0], 1.0))
    step = 200.0
    ends = [_camera_to_world(cam, np.append(cam.to_canonical([d_px])[0], 1.0)) for d_px in ((step, 0.0), (0.0, step))]
    for end, other, label in ((ends[0], ends[1], "$\\xi_1$"), (ends[1], ends[0], "$\\xi_2$")):
        ax.quiver(*origin_W, *(end - origin_W), color="tab:red", lw=1.0, arrow_length_ratio=0.25)
        # Beside the middle of its arrow, outside the image: past the tip, the xi1 label
        # would sit on the camera centre and the start of the X1 arrow.
        at = origin_W + 0.5 * (end - origin_W) - 0.7 * (other - origin_W)
        ax.text(*at, label, color="tab:red", fontsize=_pt(8), ha="center", va="center")
    pp = _camera_to_world(cam, [0.0, 0.0, 1.0])
    ax.plot(*pp, "o", color="tab:red", ms=3)
    ax.text(*pp, "  $\\pi$", color="tab:red", fontsize=_pt(8))

    # A world point, its ray, and its canonical projection.
    W = np.array([2.0, 1.5, 0.0])
    x = _camera.perspective(cam.world_to_camera(W))
    x_W = _camera_to_world(cam, np.append(x, 1.0))
    ax.plot(*np.stack([cam.t, W]).T, color="darkorange", lw=0.9)
    ax.plot(*W, "o", color="darkorange", ms=4)
    ax.text(*W, "  $\\mathbf{W}$", color="darkorange", fontsize=_pt(9))
    ax.plot(*x_W, "o", color="darkorange", ms=3, gid="projection")
    ax.text(*x_W, " $\\mathbf{x}$", color="darkorange", fontsize=_pt(9))

    pts = np.vstack([loop, cam.t + cam.R * 0.6, np.zeros(3), [2, 2, 1.0]])
    _equal_3d(ax, pts, margin=0.1, zoom=1.9)
    ax.view_init(elev=elev, azim=azim)
    ax.set_axis_off()
    fig.suptitle("World, camera and image reference systems: X = R (W - t), x = p(X), "
                 "$\\xi$ = S x + $\\pi$", fontsize=_pt(8))
    return fig


def _equal_3d(ax, pts, margin=0.0, zoom=1.0):
    """Axis limits around ``pts`` (N, 3) with equal scale on the three axes."""
    lo, hi = pts.min(0) - margin, pts.max(0) + margin
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_zlim(lo[2], hi[2])
    ax.set_box_aspect(tuple(hi - lo), zoom=zoom)


def _frame(ax, origin, rows, length, labels, colour, gid, label_at=1.12):
    for axis, label in zip(rows, labels):
        ax.quiver(*origin, *(length * axis), color=colour, lw=1.2, arrow_length_ratio=0.15,
                  gid=f"{gid}-{label.strip('$')}")
        ax.text(*(origin + label_at * length * axis), label, color=colour, fontsize=_pt(8), ha="center")


def _poly3d(verts, colour, alpha):
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    return Poly3DCollection(verts, facecolor=colour, alpha=alpha, edgecolor="none")


# --------------------------------------------------------------------------- Figure 6
def figure_6_targets(image_size=(320, 240)):
    """Figure 6: the two calibration targets, photographed by the synthetic camera.

    Left, a flat grid of dark circles (``targets.Target.circle_grid``),
    whose features are the circle centres; right, the two-plane checkerboard
    (``targets.Target.two_plane``, two boards at a right angle, so the
    features are not all on one plane as §2.2 requires), whose features are
    the inner cell corners. Both are rendered through a
    :class:`~camcourse.camera.Camera` posed by ``imaging.look_at`` with
    ``imaging.render_target``; the red dots are ``camera.project`` of the
    targets' feature points ``W_n``, the ground truth of the pictures.

    Parameters
    ----------
    image_size : (int, int)
        ``(width, height)`` of each picture, pixels.

    Returns
    -------
    matplotlib.figure.Figure

    Examples
    --------
    >>> fig = figure_6_targets()
    >>> [len(ax.lines[0].get_xdata()) for ax in fig.axes]     # 7 x 5 circles, 2 faces of 6 x 5 corners
    [35, 60]
    """
    from . import imaging, targets

    w, h = image_size
    intr = dict(pi=((w - 1) / 2, (h - 1) / 2), s=(0.9 * w, 0.9 * w), k=(-0.05, 0.0))
    circles = targets.Target.circle_grid((7, 5), spacing=1.0, radius=0.3)
    cam_c = imaging.look_at([4.2, 5.2, -7.5], [3.0, 2.0, 0.0], **intr)
    cube = targets.Target.two_plane((6, 5), square=1.0)
    cam_p = imaging.look_at([11.0, 2.8, -11.0], [2.6, 3.0, -2.6], **intr)
    fig = _figure((6.0, 2.45))
    axes = fig.subplots(1, 2)
    for ax, cam, target, title in ((axes[0], cam_c, circles, "circle grid: features are centres"),
                                   (axes[1], cam_p, cube, "two-plane checkerboard: cell corners")):
        img = imaging.render_target(cam, target, image_size, supersample=3)
        ax.imshow(img, cmap="gray", vmin=0, vmax=1, interpolation="nearest")
        xi = cam.project(target.points)
        ax.plot(xi[:, 0], xi[:, 1], ".", color="crimson", ms=2.5, gid="features")
        ax.set_xlim(-0.5, w - 0.5)
        ax.set_ylim(h - 0.5, -0.5)
        ax.set_xticks([])
        ax.set_yticks([])
        ax.set_title(title, fontsize=_pt(8))
    fig.suptitle("Two calibration targets (synthetic photographs, features in red)", fontsize=_pt(9))
    return fig


# --------------------------------------------------------------------------- Figure 7
def figure_7_ellipse_centre(tilt=1.0, radius=1.0):
    """Figure 7: a circle, its perspective image (an ellipse), and the two centres.

    Left, the circle in its own plane with the circumscribed square, whose
    diagonals (solid) cross at the centre. Right, the picture of the tilted
    circle (``features.ellipse_geometry``): the diagonals of the projected
    square still cross at the projected centre (perspective preserves
    straight lines), but the centre of the ellipse, where its axes (dashed)
    cross, is elsewhere; the offset is ``features.ellipse_centre_bias``.

    Parameters
    ----------
    tilt : float
        Angle between the circle's normal and the optical axis, radians.
    radius : float
        Circle radius (the camera is 4 units away).

    Returns
    -------
    matplotlib.figure.Figure

    Examples
    --------
    >>> fig = figure_7_ellipse_centre()
    >>> fig.axes[1].get_title()
    'its image: centres 29.5 px apart'
    """
    from . import features

    cam = _camera.Camera(rotvec=[0.0, 0.0, 0.0], t=[0.0, 0.0, -4.0], pi=[320.0, 240.0], s=[800.0, 800.0])
    centre = np.array([0.6, 0.3, 0.0])
    normal = np.array([np.sin(tilt), 0.0, np.cos(tilt)])
    g = features.ellipse_geometry(cam, centre, normal, radius)

    fig = _figure((6.0, 3.0))
    ax_l, ax_r = fig.subplots(1, 2)
    phi = np.linspace(0.0, 2 * np.pi, 200)
    ax_l.plot(radius * np.cos(phi), radius * np.sin(phi), color="k", lw=1.2)
    sq = radius * np.array([[1, 1], [-1, 1], [-1, -1], [1, -1], [1, 1]])
    ax_l.plot(sq[:, 0], sq[:, 1], color="0.5", lw=0.8)
    for i, j in ((0, 2), (1, 3)):
        ax_l.plot(sq[[i, j], 0], sq[[i, j], 1], color="tab:blue", lw=1.0)
    ax_l.plot(0, 0, "o", color="tab:blue", ms=4)
    ax_l.set_title("circle on the target", fontsize=_pt(8))

    b = np.vstack([g.boundary, g.boundary[:1]])
    ax_r.plot(b[:, 0], b[:, 1], color="k", lw=1.2, gid="ellipse")
    sq = np.vstack([g.square, g.square[:1]])
    ax_r.plot(sq[:, 0], sq[:, 1], color="0.5", lw=0.8)
    for i, j in ((0, 2), (1, 3)):
        ax_r.plot(g.square[[i, j], 0], g.square[[i, j], 1], color="tab:blue", lw=1.0)
    for length, ang in ((g.axes[0], g.angle), (g.axes[1], g.angle + np.pi / 2)):
        d = length * np.array([np.cos(ang), np.sin(ang)])
        ends = np.stack([g.ellipse_centre - d, g.ellipse_centre + d])
        ax_r.plot(ends[:, 0], ends[:, 1], color="crimson", lw=1.0, ls="--")
    ax_r.plot(*g.projected_centre, "o", color="tab:blue", ms=4, gid="projected-centre",
              label="projected centre")
    ax_r.plot(*g.ellipse_centre, "o", color="crimson", ms=4, gid="ellipse-centre", label="ellipse centre")
    ax_r.invert_yaxis()
    ax_r.legend(fontsize=_pt(6.5), loc="lower left", frameon=False)
    ax_r.set_title(f"its image: centres {np.linalg.norm(g.bias):.1f} px apart", fontsize=_pt(8))
    for ax in (ax_l, ax_r):
        ax.set_aspect("equal")
        ax.axis("off")
    fig.suptitle(f"The centre of a circle does not project to the centre of its ellipse "
                 f"(tilt {np.degrees(tilt):.0f}$^\\circ$)", fontsize=_pt(8))
    return fig


# --------------------------------------------------------------------------- Figure 8
def figure_8_gamma(gamma=1.6):
    """Figure 8: the normalized gamma-correction curve ``V_out = V_in^(1/gamma)``.

    Drawn with ``sensor.gamma_correct(v, gamma)`` on ``[0, 1]``; the identity
    (no correction) is dashed. For ``gamma > 1`` the curve is concave: dark
    inputs are spread over more of the output range.

    Parameters
    ----------
    gamma : float
        The notes' figure uses 1.6.

    Returns
    -------
    matplotlib.figure.Figure

    Examples
    --------
    >>> fig = figure_8_gamma()
    >>> fig.axes[0].get_xlabel()
    '$V_{in} / V_{max}$'
    """
    from . import sensor

    v = np.linspace(0.0, 1.0, 401)
    fig = _figure()
    ax = fig.add_subplot()
    ax.plot(v, v, color="0.6", ls="--", lw=1.0, label="no correction")
    ax.plot(v, sensor.gamma_correct(v, gamma), color="k", lw=1.6, label=f"$\\gamma$ = {gamma:g}", gid="gamma")
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1)
    ax.set_aspect("equal")
    ax.set_xlabel("$V_{in} / V_{max}$")
    ax.set_ylabel("$V_{out} / V_{max}$")
    ax.grid(True, lw=0.4, color="0.85")
    ax.legend(loc="lower right", fontsize=_pt(8))
    fig.suptitle(f"Normalized gamma correction, $\\gamma$ = {gamma:g}", fontsize=_pt(9))
    return fig


# --------------------------------------------------------------------------- Figure 9
def figure_9_iso_noise(low=(100, 1.0), high=(1600, 1 / 15), rng=SEED):
    """Figure 9: low gain and long exposure against high gain and short exposure.

    The same scene (the grey-level shelf of Figure 1) is captured by
    ``sensor.Sensor.capture`` (its default exact Poisson chain) at ISO 100
    for 1 s and at ISO 1600 for 1/15 s: 16 times the gain and 1/15 of the
    light give nearly the same brightness, but the short exposure collects 15 times fewer electrons, so its shot
    noise is relatively larger and the picture grainier; the detail crops (c)
    and (d) show it. The scene brightness is set so the ISO 1600 frame
    reaches three quarters of the converter range. Both frames are shown on
    one display scale (black level to the brighter frame's expected
    maximum), gamma-encoded for the screen.

    Parameters
    ----------
    low, high : (iso, exposure_time)
        The two settings.
    rng : int or numpy.random.Generator
        Seed of the noise.

    Returns
    -------
    matplotlib.figure.Figure

    Examples
    --------
    >>> fig = figure_9_iso_noise()
    >>> [ax.get_title() for ax in fig.axes[:2]]
    ['(a) ISO 100, 1 s', '(b) ISO 1600, 1/15 s']
    """
    import dataclasses

    from . import sensor as _sensor

    gen = np.random.default_rng(rng)
    img = _bookshelf_scene()[0]
    luminance = img @ np.array([0.2126, 0.7152, 0.0722])
    base = _sensor.Sensor()
    sensors = [dataclasses.replace(base, iso=float(iso)) for iso, _ in (low, high)]
    times = [low[1], high[1]]
    # Peak flux at which the high-gain frame reaches 3/4 of its usable range.
    s_hi, t_hi = sensors[1], times[1]
    target_e = 0.75 * (s_hi.saturation_dn - s_hi.black_level) / s_hi.system_gain
    peak = (target_e - s_hi.dark_current * t_hi) / (t_hi * s_hi.fill_factor * s_hi.quantum_efficiency)
    flux = (0.05 + 0.95 * luminance) * peak
    frames = [s.capture(flux, t, gen) for s, t in zip(sensors, times)]
    white = max(float(s.expected(peak, t)) - s.black_level for s, t in zip(sensors, times))
    shown = [_sensor.gamma_correct(np.clip((fr - s.black_level) / white, 0.0, 1.0), 2.2)
             for fr, s in zip(frames, sensors)]
    snr = [float(s.snr(0.5 * peak, t)) for s, t in zip(sensors, times)]

    fig = _figure((6.0, 4.4))
    axes = fig.subplots(2, 2, height_ratios=(1, 1))
    H, W = luminance.shape
    crop = (slice(H // 2, H // 2 + 40), slice(W // 4, W // 4 + 60))
    for col, ((iso, t), im, q) in enumerate(zip((low, high), shown, snr)):
        ax = axes[0, col]
        ax.imshow(im, cmap="gray", vmin=0, vmax=1, interpolation="nearest")
        ax.add_patch(Rectangle((crop[1].start - 0.5, crop[0].start - 0.5), 60, 40, fill=False, ec="yellow", lw=0.8))
        ax.set_title(f"({'ab'[col]}) ISO {iso:g}, {_exposure_label(t)}", fontsize=_pt(8))
        axd = axes[1, col]
        axd.imshow(im[crop], cmap="gray", vmin=0, vmax=1, interpolation="nearest")
        axd.set_title(f"({'cd'[col]}) detail; SNR at mid-grey {q:.0f}", fontsize=_pt(8))
        for a in (ax, axd):
            a.set_xticks([])
            a.set_yticks([])
    fig.suptitle("Same brightness, different gain: the high-ISO picture is grainier", fontsize=_pt(9))
    return fig


# --------------------------------------------------------------------------- Figure 10
def figure_10_sensor_model():
    """Figure 10: the sensor model as a block diagram.

    Integrator (light over the photosensitive fraction of each pixel, the
    fill factor) -> sampler (the integrals at the pixel centres) -> noise
    adder (dark current, Gaussian thermal/read noise, Poisson shot noise) ->
    quantizer. The parameter values printed under the boxes are those of the
    default :class:`camcourse.sensor.Sensor`, whose ``capture`` runs this chain.

    Returns
    -------
    matplotlib.figure.Figure

    Examples
    --------
    >>> fig = figure_10_sensor_model()
    >>> sorted(p.get_gid() for p in fig.axes[0].patches if p.get_gid())
    ['box-adder', 'box-integrator', 'box-quantizer', 'box-sampler']
    """
    from . import sensor as _sensor

    s = _sensor.Sensor()
    fig = _figure((6.0, 2.6), layout=None)
    ax = fig.add_axes((0, 0, 1, 1))
    ax.set_xlim(-0.4, 12)  # room for the input's label left of the integrator
    ax.set_ylim(0, 5.2)
    ax.axis("off")
    y = 2.2
    boxes = [(2.0, "integrator", f"fill factor {s.fill_factor:g}\n2-D, over pixel area"),
             (4.6, "sampler", "2-D, at pixel\ncentres"),
             (9.4, "quantizer", f"{s.bits} bits, gain\n{s.system_gain:g} DN/e$^-$ (ISO {s.iso:g})")]
    w, h = 1.9, 1.0
    for x, name, note in boxes:
        ax.add_patch(FancyBboxPatch((x - w / 2, y - h / 2), w, h, boxstyle="square,pad=0", fc="white",
                                    ec="k", lw=1.2, gid=f"box-{name}"))
        ax.text(x, y, name, ha="center", va="center", fontsize=_pt(9))
        ax.text(x, y - h / 2 - 0.15, note, ha="center", va="top", fontsize=_pt(6.5), color="0.3")
    adder_x, r = 7.0, 0.38
    ax.add_patch(Circle((adder_x, y), r, fc="white", ec="k", lw=1.2, gid="box-adder"))
    ax.text(adder_x, y, "+", ha="center", va="center", fontsize=_pt(14))
    ax.text(adder_x, y - r - 0.15, "noise adder", ha="center", va="top", fontsize=_pt(6.5), color="0.3")

    def arrow(p, q, **kw):
        ax.add_patch(FancyArrowPatch(p, q, arrowstyle="-|>", mutation_scale=10, lw=1.0, color="k",
                                     shrinkA=0, shrinkB=0, **kw))

    x_int, x_smp, x_qnt = (b[0] for b in boxes)
    arrow((-0.35, y), (x_int - w / 2, y))
    ax.text(-0.3, y + 0.12, "irradiance", fontsize=_pt(7), va="bottom")
    arrow((x_int + w / 2, y), (x_smp - w / 2, y))
    arrow((x_smp + w / 2, y), (adder_x - r, y))
    arrow((adder_x + r, y), (x_qnt - w / 2, y))
    arrow((x_qnt + w / 2, y), (11.95, y))
    ax.text(11.9, y + 0.12, "pixel\nvalues", fontsize=_pt(7), va="bottom", ha="right")

    sources = [(5.4, "dark current", f"{s.dark_current:g} e$^-$/s"),
               (7.0, "thermal noise", f"Gaussian, {s.read_noise:g} e$^-$ rms"),
               (8.6, "shot noise", "Poisson")]
    for x, name, note in sources:
        ax.text(x, 4.55, name, ha="center", va="bottom", fontsize=_pt(7.5))
        ax.text(x, 4.5, note, ha="center", va="top", fontsize=_pt(6.5), color="0.3")
        arrow((x, 3.95), (adder_x + (x - adder_x) * 0.18, y + r * 1.05))
    fig.text(0.5, 0.02, "Noise statistics depend on input brightness and on camera settings (gain, exposure).",
             ha="center", va="bottom", fontsize=_pt(7))
    return fig


# --------------------------------------------------------------------------- Figure 11(a)
def figure_11a_beam_splitter():
    """Figure 11(a): a 3-sensor camera's beam splitter, drawn (App. A, Color Sensors).

    The lens's light enters a block of prisms; a first coated (dichroic)
    surface reflects the blue band to one sensor, a second reflects the red
    band to another, and the green band goes straight through to the third.
    Each sensor carries a filter of its band and sees the whole image, so
    every point of the field of view is measured in all three bands (unlike
    the Bayer mosaic of Figure 11(b)).  The three sensors must be aligned to
    a fraction of a pixel on the prism faces: the main cost of the design.

    Returns
    -------
    matplotlib.figure.Figure

    Examples
    --------
    >>> fig = figure_11a_beam_splitter()
    >>> sorted(t.get_text() for t in fig.axes[0].texts if t.get_text().endswith("sensor"))
    ['blue sensor', 'green sensor', 'red sensor']
    """
    fig = _figure((6.0, 3.2))
    ax = fig.add_subplot()
    ax.set_aspect("equal")
    ax.set_axis_off()
    # The prism block; its two coated (dichroic) surfaces meet at the top in a roof.
    ax.add_patch(Polygon([[2, 0], [6, 0], [6, 4], [2, 4]], closed=True, facecolor="#e8f1fb",
                         edgecolor="0.3", lw=1.2))
    ax.plot([2, 4], [1, 3], color="tab:blue", lw=2.5, gid="blue-dichroic")   # "/" sends blue up
    ax.plot([4, 6], [3, 1], color="tab:red", lw=2.5, gid="red-dichroic")     # "\\" sends red down
    arrow = dict(arrowstyle="-|>", mutation_scale=14, lw=2.2)
    line = dict(arrowstyle="-", lw=2.2)
    ax.add_patch(FancyArrowPatch((-0.6, 2.0), (3.0, 2.0), color="0.45", **line))
    ax.add_patch(FancyArrowPatch((-0.6, 2.0), (1.6, 2.0), color="0.45", **arrow))
    ax.text(-0.6, 2.25, "light from the lens", fontsize=_pt(8), va="bottom")
    ax.add_patch(FancyArrowPatch((3.0, 2.0), (3.0, 4.7), color="tab:blue", **arrow))
    ax.add_patch(FancyArrowPatch((3.0, 2.0), (5.0, 2.0), color="tab:olive", **line))
    ax.add_patch(FancyArrowPatch((5.0, 2.0), (5.0, -0.7), color="tab:red", **arrow))
    ax.add_patch(FancyArrowPatch((5.0, 2.0), (7.0, 2.0), color="tab:green", **arrow))
    sensors = [((2.2, 4.75), (1.6, 0.22), "tab:blue", "blue sensor", (3.0, 5.15)),
               ((4.2, -0.97), (1.6, 0.22), "tab:red", "red sensor", (5.0, -1.35)),
               ((7.05, 1.2), (0.22, 1.6), "tab:green", "green sensor", (7.45, 2.0))]
    for xy, (w, h), colour, label, at in sensors:
        ax.add_patch(Rectangle(xy, w, h, facecolor=colour, edgecolor="k", lw=0.8, gid=label))
        ax.text(*at, label, fontsize=_pt(8), ha="center" if w > h else "left", va="center")
    ax.text(2.1, 0.35, "reflects blue", fontsize=_pt(7), color="tab:blue", ha="left")
    ax.text(5.9, 3.2, "reflects red", fontsize=_pt(7), color="tab:red", ha="right")
    ax.text(3.1, 2.15, "red + green", fontsize=_pt(6), color="tab:olive", ha="left", va="bottom")
    ax.set_xlim(-0.8, 9.4)
    ax.set_ylim(-1.6, 5.4)
    fig.suptitle("A 3-sensor beam splitter: every pixel position is seen in all three bands",
                 fontsize=_pt(8))
    return fig


# --------------------------------------------------------------------------- Figure 11(b)
_FILTER_RGB = np.array([[0.85, 0.1, 0.1], [0.1, 0.7, 0.15], [0.15, 0.25, 0.9]])


def figure_11b_bayer(shape=(8, 8), pattern="RGGB"):
    """Figure 11(b): the Bayer colour filter pattern (``color.bayer_masks``).

    Left, the filters over an 8 x 8 patch of the sensor; right, the three
    filter layers pulled apart: half of the pixels are green, a quarter red
    and a quarter blue (the fractions printed are counted from the masks).

    Parameters
    ----------
    shape : (int, int)
        Rows and columns of the patch drawn.
    pattern : str
        ``"RGGB"``, ``"BGGR"``, ``"GRBG"`` or ``"GBRG"``.

    Returns
    -------
    matplotlib.figure.Figure

    Examples
    --------
    >>> fig = figure_11b_bayer()
    >>> [ax.get_title() for ax in fig.axes[1:]]
    ['red: 25%', 'green: 50%', 'blue: 25%']
    """
    from . import color

    masks = color.bayer_masks(shape, pattern)
    H, W = shape
    fig = _figure((6.0, 2.7))
    grid = fig.add_gridspec(1, 4, width_ratios=(2.2, 1, 1, 1))
    ax = fig.add_subplot(grid[0])
    ax.imshow(masks.astype(float) @ _FILTER_RGB, interpolation="nearest", gid="mosaic")
    ax.set_title(f"{pattern} mosaic", fontsize=_pt(8))
    names = ("red", "green", "blue")
    for c in range(3):
        axc = fig.add_subplot(grid[c + 1])
        layer = np.where(masks[..., c:c + 1], _FILTER_RGB[c], 1.0)
        axc.imshow(layer, interpolation="nearest")
        frac = masks[..., c].mean()
        axc.set_title(f"{names[c]}: {frac:.0%}", fontsize=_pt(8))
    for a in fig.axes:
        a.set_xticks(np.arange(-0.5, W, 1), minor=True)
        a.set_yticks(np.arange(-0.5, H, 1), minor=True)
        a.grid(which="minor", color="w", lw=1.0)
        a.tick_params(which="both", length=0, labelbottom=False, labelleft=False)
    fig.suptitle("The Bayer colour filter pattern", fontsize=_pt(9))
    return fig


# --------------------------------------------------------------------------- Figure 12
def _fibonacci_sphere(n, radius):
    """``n`` nearly evenly spread points on a sphere (golden-angle spiral): (n, 3)."""
    k = np.arange(n) + 0.5
    z = 1.0 - 2.0 * k / n
    phi = np.pi * (3.0 - np.sqrt(5.0)) * k
    rho = np.sqrt(1.0 - z * z)
    return radius * np.column_stack([rho * np.cos(phi), rho * np.sin(phi), z])


def half_open_ball_samples(n_sphere=1200, n_equator=72):
    """Points of the radius-pi sphere split by whether the half-open ball keeps them (App. B, Figure 12).

    A point ``r`` of the sphere belongs to the half-open ball exactly when
    ``rotation.canonical_rotvec(r)`` returns ``r`` itself (otherwise it returns
    the antipode ``-r``, the same half-turn). The sphere is sampled by a
    golden-angle spiral (no sample falls on ``r1 = 0``), the equator
    ``r1 = 0`` separately with ``r1`` exactly zero, and the two poles
    ``(0, 0, +-pi)`` on their own, so that each of the notes' three sets
    appears.

    Parameters
    ----------
    n_sphere, n_equator : int, >= 1
        Numbers of samples on the sphere and on the equator.

    Returns
    -------
    dict of str to (M, 3) ndarray
        ``"hemisphere"``, ``"equator"``, ``"pole"`` (the kept points, r1 > 0;
        r1 = 0, r2 > 0; (0, 0, pi)) and ``"hemisphere_out"``, ``"equator_out"``,
        ``"pole_out"`` (their antipodes, left out).

    Examples
    --------
    >>> parts = half_open_ball_samples(100, 8)
    >>> {k: len(v) for k, v in parts.items()}["pole"], bool((parts["hemisphere"][:, 0] > 0).all())
    (1, True)
    """
    n_sphere = as_int_in_range(n_sphere, "n_sphere", 1, 1_000_000)
    n_equator = as_int_in_range(n_equator, "n_equator", 1, 1_000_000)
    sphere = _fibonacci_sphere(n_sphere, np.pi)
    t = (np.arange(n_equator) + 0.5) * (2 * np.pi / n_equator)      # avoids the poles exactly
    equator = np.column_stack([np.zeros(n_equator), np.pi * np.cos(t), np.pi * np.sin(t)])
    poles = np.array([[0.0, 0.0, np.pi], [0.0, 0.0, -np.pi]])
    out = {}
    for name, pts in (("hemisphere", sphere), ("equator", equator), ("pole", poles)):
        kept = np.all(np.isclose(_rotation.canonical_rotvec(pts), pts, rtol=0, atol=1e-12), axis=-1)
        out[name], out[name + "_out"] = pts[kept], pts[~kept]
    return out


def figure_12_half_open_ball():
    """Figure 12: the parts of the radius-pi sphere that belong to the half-open ball.

    Coloured: the open hemisphere ``r1 > 0`` (pole ``(pi, 0, 0)``), the open
    half-equator ``r1 = 0, r2 > 0`` and the point ``(0, 0, pi)``; grey: their
    antipodes, which represent the same half-turns and are left out. Which
    point is kept is decided by ``rotation.canonical_rotvec``
    (:func:`half_open_ball_samples`). The interior of the ball, also included,
    is not drawn.

    Returns
    -------
    matplotlib.figure.Figure

    Examples
    --------
    >>> fig = figure_12_half_open_ball()
    >>> sorted(ln.get_gid() for ln in fig.axes[0].lines)[:3]
    ['equator', 'equator_out', 'hemisphere']
    """
    parts = half_open_ball_samples()
    fig = _figure((6.0, 4.6))
    ax = fig.add_subplot(projection="3d")
    style = {
        "hemisphere": dict(color="tab:blue", ms=2.2, alpha=0.85, label="$\\|r\\| = \\pi,\\ r_1 > 0$"),
        "hemisphere_out": dict(color="0.7", ms=1.2, alpha=0.35, label="left out (antipodes)"),
        "equator": dict(color="tab:red", ms=3.5, alpha=1.0, label="$r_1 = 0,\\ r_2 > 0$"),
        "equator_out": dict(color="0.55", ms=2.0, alpha=0.6, label=None),
        "pole": dict(color="tab:green", ms=8, alpha=1.0, label="$(0, 0, \\pi)$"),
        "pole_out": dict(color="0.45", ms=6, alpha=1.0, label=None, mfc="none"),
    }
    for name in ("hemisphere_out", "equator_out", "pole_out", "hemisphere", "equator", "pole"):
        p = parts[name]
        kw = dict(style[name])
        ax.plot(p[:, 0], p[:, 1], p[:, 2], "o", ls="none", mec=kw["color"], gid=name, **kw)
    ax.quiver(0, 0, 0, np.pi * 1.25, 0, 0, color="k", lw=0.8, arrow_length_ratio=0.08)
    ax.text(np.pi * 1.35, 0, 0, "$r_1$", fontsize=_pt(9))
    ax.quiver(0, 0, 0, 0, np.pi * 1.25, 0, color="k", lw=0.8, arrow_length_ratio=0.08)
    ax.text(0, np.pi * 1.35, 0, "$r_2$", fontsize=_pt(9))
    ax.quiver(0, 0, 0, 0, 0, np.pi * 1.25, color="k", lw=0.8, arrow_length_ratio=0.08)
    ax.text(0, 0, np.pi * 1.35, "$r_3$", fontsize=_pt(9))
    lim = np.pi * 1.1
    _equal_3d(ax, np.array([[-lim] * 3, [lim] * 3]), zoom=1.25)
    ax.view_init(elev=18, azim=30)
    ax.set_axis_off()
    ax.legend(loc="upper left", fontsize=_pt(7), markerscale=1.5, frameon=False)
    fig.suptitle("The sphere of radius $\\pi$: parts included in the half-open rotation ball", fontsize=_pt(9))
    return fig


# --------------------------------------------------------------------------- Figure 13
def _vector3(v, name):
    v = as_float_array(v, name)
    if v.shape != (3,):
        raise ValueError(f"{name} must have shape (3,), got {v.shape}")
    return v


def rodrigues_vectors(r, p):
    """The vectors of the derivation of Rodrigues' formula (App. B).

    ``u = r / |r|``, ``theta = |r|``, ``a = u u^T p`` (along the axis),
    ``b = p - a`` (across it), ``c = u x p``, ``b' = b cos(theta) + c sin(theta)``
    and ``p' = a + b'``; the last equals ``rotation.rotvec_to_matrix(r) @ p``.

    Parameters
    ----------
    r : (3,) array_like
        Rotation vector, not zero.
    p : (3,) array_like
        The point to rotate.

    Returns
    -------
    dict of str to (3,) ndarray
        ``u, a, b, c, b_rot, p, p_rot`` and ``p_rot_rodrigues`` (from the matrix).

    Examples
    --------
    >>> v = rodrigues_vectors([0, 0, np.pi / 2], [1.0, 0, 1])
    >>> np.round(v["p_rot"], 12) + 0.0, bool(np.allclose(v["p_rot"], v["p_rot_rodrigues"]))
    (array([0., 1., 1.]), True)
    """
    r = _vector3(r, "r")
    p = _vector3(p, "p")
    theta = float(np.linalg.norm(r))
    if theta == 0:
        raise ValueError("r must be a non-zero rotation vector (the axis is undefined at r = 0), got (0, 0, 0)")
    u = r / theta
    a = u * np.dot(u, p)
    b = p - a
    c = np.cross(u, p)
    b_rot = b * np.cos(theta) + c * np.sin(theta)
    return {"u": u, "a": a, "b": b, "c": c, "b_rot": b_rot, "p": p, "p_rot": a + b_rot,
            "p_rot_rodrigues": _rotation.rotvec_to_matrix(r) @ p}


def _equal_foreshortening_view(u, b, c, tilt=np.radians(55)):
    """(elev, azim) of a view that foreshortens ``b`` and ``c`` alike.

    ``b`` and ``c`` are orthogonal to ``u`` and have equal length; a viewing
    direction ``d = cos(tilt) u + sin(tilt) m`` with ``m`` along ``b + c`` (or
    ``-(b + c)``) makes equal angles with both, so they are drawn equally long
    (and ``u`` is still seen at an angle).  Of the four sign choices the one
    seen most from above is kept.
    """
    m = (b / np.linalg.norm(b) + c / np.linalg.norm(c)) / np.sqrt(2.0)
    best = None
    for su in (1.0, -1.0):
        for sm in (1.0, -1.0):
            d = su * np.cos(tilt) * u + sm * np.sin(tilt) * m
            if best is None or d[2] > best[2]:
                best = d
    elev = np.degrees(np.arcsin(np.clip(best[2], -1.0, 1.0)))
    azim = np.degrees(np.arctan2(best[1], best[0]))
    return float(elev), float(azim)


def figure_13_rodrigues_vectors(r=(0.31, 0.18, 0.99), p=(1.2, -0.6, 1.0)):
    """Figure 13: the vectors ``p, a, b, c, u`` of Rodrigues' formula, and ``b', p'``.

    Computed by :func:`rodrigues_vectors`; the rotated ``p'`` is checked
    against ``rotation.rotvec_to_matrix(r) @ p``. ``b`` and ``b'`` start at the
    tip of ``a``, as does ``c`` (which has the length of ``b``); the dotted
    circle is the path of ``p`` as the angle grows, the solid arc the part
    swept by ``theta = |r|``.

    Parameters
    ----------
    r : (3,) array_like
        Rotation vector.
    p : (3,) array_like
        The point rotated.

    Returns
    -------
    matplotlib.figure.Figure

    Examples
    --------
    >>> fig = figure_13_rodrigues_vectors()
    >>> "theta$ = 60" in fig.get_suptitle()
    True
    """
    v = rodrigues_vectors(r, p)
    if not np.allclose(v["p_rot"], v["p_rot_rodrigues"], atol=1e-12):
        raise RuntimeError("Rodrigues' formula and the geometric construction disagree")
    theta = float(np.linalg.norm(r))
    fig = _figure((6.0, 4.6))
    ax = fig.add_subplot(projection="3d")
    o, a = np.zeros(3), v["a"]

    def vector(start, end, colour, label, gid, lw=1.4, at=1.0, offset=(0.0, 0.0, 0.0)):
        ax.plot(*np.stack([start, end]).T, color=colour, lw=lw, gid=gid)
        d = end - start
        head = 0.12 * d / np.linalg.norm(d)
        ax.quiver(*(end - head), *head, color=colour, lw=lw, arrow_length_ratio=1.0)
        ax.text(*(start + at * d + np.asarray(offset)), label, color=colour, fontsize=_pt(10),
                ha="center", va="center")

    axis_len = 1.25 * max(np.linalg.norm(a), 1.0)
    ax.plot(*np.stack([-0.3 * v["u"], axis_len * v["u"]]).T, color="0.6", lw=0.8, ls="-.")
    side = 0.12 * np.cross(v["u"], [0.0, 0.0, 1.0]) / max(np.linalg.norm(np.cross(v["u"], [0, 0, 1.0])), 1e-12)
    vector(o, v["u"], "k", "$\\mathbf{u}$", "u", lw=2.4, at=0.5, offset=-side)
    vector(o, a, "tab:green", "$\\mathbf{a}$", "a", at=0.9, offset=side)
    vector(o, v["p"], "tab:blue", "$\\mathbf{p}$", "p", at=1.08)
    vector(a, a + v["b"], "tab:orange", "$\\mathbf{b}$", "b", at=0.55, offset=(0, 0, 0.1))
    vector(a, a + v["c"], "tab:purple", "$\\mathbf{c}$", "c", at=1.12)
    vector(a, a + v["b_rot"], "tab:red", "$\\mathbf{b}'$", "b_rot", at=0.6, offset=(0, 0, 0.1))
    vector(o, v["p_rot"], "tab:brown", "$\\mathbf{p}'$", "p_rot", at=1.08)
    phi = np.linspace(0.0, 2 * np.pi, 181)
    circle = a + np.outer(np.cos(phi), v["b"]) + np.outer(np.sin(phi), v["c"])
    ax.plot(*circle.T, color="0.5", lw=0.6, ls=":")
    phi = np.linspace(0.0, theta, 61)
    arc = a + np.outer(np.cos(phi), 0.45 * v["b"]) + np.outer(np.sin(phi), 0.45 * v["c"])
    ax.plot(*arc.T, color="tab:red", lw=0.9)
    ax.text(*arc[len(arc) // 2], " $\\theta$", color="tab:red", fontsize=_pt(10))

    pts = np.vstack([o, circle, v["p"], v["p_rot"], axis_len * v["u"]])
    _equal_3d(ax, pts, margin=0.05, zoom=1.3)
    ax.view_init(*_equal_foreshortening_view(v["u"], v["b"], v["c"]))
    ax.set_proj_type("ortho")          # perspective would shorten the farther of b and c again
    ax.set_axis_off()
    fig.suptitle(f"Rodrigues: $\\mathbf{{p}}' = \\mathbf{{a}} + \\mathbf{{b}}\\cos\\theta + "
                 f"\\mathbf{{c}}\\sin\\theta$, $\\theta$ = {np.degrees(theta):.0f}$^\\circ$", fontsize=_pt(9))
    return fig


# --------------------------------------------------------------------------- saving
#: Every figure: (file stem, function, formats). Line drawings get SVG as well as PNG.
FIGURES = [
    ("figure_1a_focusing", figure_1a_focusing, ("png", "svg")),
    ("figure_1bc_aperture_scene", figure_1bc_aperture_scene, ("png",)),
    ("figure_2_shallow_dof", figure_2_shallow_dof, ("png",)),
    ("figure_3_distortion_grids", figure_3_distortion_grids, ("png", "svg")),
    ("figure_4_reference_systems", figure_4_reference_systems, ("png", "svg")),
    ("figure_6_targets", figure_6_targets, ("png",)),
    ("figure_7_ellipse_centre", figure_7_ellipse_centre, ("png", "svg")),
    ("figure_8_gamma", figure_8_gamma, ("png", "svg")),
    ("figure_9_iso_noise", figure_9_iso_noise, ("png",)),
    ("figure_10_sensor_model", figure_10_sensor_model, ("png", "svg")),
    ("figure_11a_beam_splitter", figure_11a_beam_splitter, ("png", "svg")),
    ("figure_11b_bayer", figure_11b_bayer, ("png", "svg")),
    ("figure_12_half_open_ball", figure_12_half_open_ball, ("png",)),
    ("figure_13_rodrigues_vectors", figure_13_rodrigues_vectors, ("png", "svg")),
]

# Nothing that changes between runs or machines goes into the files.
_METADATA = {"png": {"Software": None}, "svg": {"Date": None, "Creator": None}}
_RC = {"svg.hashsalt": "camcourse", "figure.dpi": _DPI, "savefig.dpi": _DPI, "path.simplify": True}


def rc_params():
    """The matplotlib settings :func:`save_all` draws under (defaults plus a fixed SVG salt).

    Every figure of the notes (Figure 1 to Figure 13) is drawn under
    matplotlib's defaults updated with these, so the saved files do not depend
    on the user's style or ``matplotlibrc``.

    Returns
    -------
    dict of str to object
        A fresh copy of the ``rcParams`` overrides: the dpi of figures and of
        saved files, path simplification and the SVG hash salt.

    Examples
    --------
    >>> rc = rc_params()
    >>> rc["svg.hashsalt"], rc["savefig.dpi"]
    ('camcourse', 100)
    >>> rc_params() is rc                      # a copy each call
    False
    """
    return dict(_RC)


def save_all(output_dir="figures", names=None):
    """Write every figure of the notes to ``output_dir`` and return the paths written.

    Each figure is drawn under matplotlib's default settings (a user's style
    or ``matplotlibrc`` cannot change the files) with the SVG hash salt fixed,
    and saved without creation date or software version, so the files are
    byte-for-byte reproducible. A figure that fails to draw (a broken
    import included) stops the run with its error: no figure is silently
    left out.

    Parameters
    ----------
    output_dir : str or path-like
        Folder to write to (created if needed).
    names : iterable of str, optional
        File stems from :data:`FIGURES` to write; default all.

    Returns
    -------
    list of pathlib.Path
        The files written, in the order of :data:`FIGURES`.

    Raises
    ------
    ValueError
        If ``names`` holds a stem that is not in :data:`FIGURES`.

    See Also
    --------
    rc_params : the settings the figures are drawn under.

    Notes
    -----
    :data:`FIGURES` lists the figures of the notes this module draws, from
    Figure 1(a) to Figure 13; Figure 5 (a fisheye photograph) has no
    counterpart here (notebook 02 draws what a fisheye lens does instead).

    Examples
    --------
    >>> import tempfile
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     paths = save_all(folder, names=["figure_8_gamma"])
    ...     written = [p.stat().st_size > 0 for p in paths]
    >>> [p.name for p in paths], written
    (['figure_8_gamma.png', 'figure_8_gamma.svg'], [True, True])
    """
    out = Path(output_dir)
    out.mkdir(parents=True, exist_ok=True)
    wanted = None if names is None else set(names)
    if wanted is not None:
        unknown = wanted - {name for name, _, _ in FIGURES}
        if unknown:
            raise ValueError(f"names must be figure stems from FIGURES, got unknown {sorted(unknown)}")
    paths = []
    # Matplotlib's SVG ids hash the repr of numpy scalars, which depends on
    # numpy's print options (some libraries switch them to a legacy mode on
    # import), so fix those too for byte-identical files.
    with matplotlib.rc_context(), np.printoptions(legacy=False):
        matplotlib.rcdefaults()
        matplotlib.rcParams.update(_RC)
        for name, func, formats in FIGURES:
            if wanted is not None and name not in wanted:
                continue
            fig = func()
            for fmt in formats:
                path = out / f"{name}.{fmt}"
                fig.savefig(path, format=fmt, metadata=_METADATA[fmt])
                paths.append(path)
    return paths
