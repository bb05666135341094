"""Figures 1(a), 1(b), 1(c) and 2 of the notes: focusing, aperture and depth of field (§1.1).

Figure 1(a) draws the thin lens with its numbers from :mod:`camcourse.optics`;
1(b), 1(c) and 2 photograph the synthetic bookshelf of :mod:`._scene`.
"""

from __future__ import annotations

import matplotlib
import matplotlib.ticker
import numpy as np
from matplotlib.patches import Ellipse, Polygon, Rectangle

from .. import optics as _optics
from ._scene import _D200_SENSOR_WIDTH, _SCENE_FOCAL_LENGTH, _bookshelf_scene, _exposure_label, _render_scene
from ._style import _figure, _pt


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
    focus = {1: 2.0 * d, 2: d, 3: 0.7 * d}  # object planes each image plane focuses
    v = {i: _optics.image_distance(f, s) for i, s in focus.items()}
    coc = {i: _optics.circle_of_confusion(f, n, s, d) for i, s in focus.items()}
    h = 0.2 * d  # candle-tip height above the axis
    tip_image = np.array([v[2], -h * v[2] / d])  # thin lens: image on the chief ray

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
        ax.plot([-d, e[0], tip_image[0], beyond[0]], [h, e[1], tip_image[1], beyond[1]], color="darkorange", lw=1.0)
    ax.plot([-d, x_end], [h, -h * x_end / d], color="0.4", lw=0.7, ls="--")  # chief ray

    # Candle: body, wick, flame (its tip is the imaged point).
    ax.add_patch(Rectangle((-d - 0.04 * d, -0.25 * d), 0.08 * d, 0.25 * d + 0.6 * h, fc="ivory", ec="0.3"))
    ax.add_patch(
        Polygon(
            [[-d - 0.025 * d, 0.62 * h], [-d, h], [-d + 0.025 * d, 0.62 * h], [-d, 0.55 * h]],
            closed=True,
            fc="orangered",
            ec="darkred",
            lw=0.6,
        )
    )

    # Lens and aperture stop.
    ax.add_patch(Ellipse((0.0, 0.0), 0.08 * d, 1.5 * a, fc="lightblue", ec="steelblue"))
    stop_x = -0.08 * d
    for sgn in (1, -1):
        ax.plot([stop_x, stop_x], [sgn * a / 2 * 1.02, sgn * 0.85 * a], color="k", lw=3)
    ax.annotate(
        "", xy=(stop_x - 0.03 * d, a / 2), xytext=(stop_x - 0.03 * d, -a / 2), arrowprops=dict(arrowstyle="<->", lw=0.7)
    )
    ax.text(stop_x, 0.9 * a, f"aperture a = f/{n:g} = {a:.1f} mm", ha="center", va="bottom", fontsize=_pt(7))

    # Image planes 1, 2, 3 and the blur circles they cut.
    top = 0.8 * a
    for i in (1, 2, 3):
        ax.plot([v[i], v[i]], [-top * 1.3, top * 0.7], color="k" if i == 2 else "0.35", lw=1.2)
        ax.text(
            v[i],
            top * 0.75,
            str(i),
            ha="center",
            va="bottom",
            fontsize=_pt(9),
            fontweight="bold" if i == 2 else "normal",
        )
        centre = -h * v[i] / d
        if coc[i] > 0:
            seg = ax.plot(
                [v[i], v[i]], [centre - coc[i] / 2, centre + coc[i] / 2], color="crimson", lw=3.5, solid_capstyle="butt"
            )[0]
            seg.set_gid(f"coc-{i}")
            # Behind the lens the rays diverge past plane 3, so its label goes up by the numeral.
            right = i == 3
            ax.text(
                v[i] + (0.03 if right else -0.015) * d,
                top * 0.75 if right else -top * 1.3,
                f"c = {coc[i]:.1f} mm",
                fontsize=_pt(7),
                color="crimson",
                ha="left" if right else "right",
                va="bottom",
            )
    ax.plot(*tip_image, "o", color="crimson", ms=3)
    ax.annotate("", xy=(v[2], -top * 1.6), xytext=(0.0, -top * 1.6), arrowprops=dict(arrowstyle="<->", lw=0.7))
    ax.text(v[2] / 2, -top * 1.65, f"focal distance {v[2]:.0f} mm", ha="center", va="top", fontsize=_pt(7))
    ax.set_xlim(-1.1 * d, x_end)
    fig.suptitle(f"Focusing: f = {f:g} mm, f/{n:g}, candle at {d:g} mm", fontsize=_pt(9))
    return fig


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
    fig.suptitle(
        f"Focused at {focus / 1000:.2f} m; f/{wide:g} to f/{narrow:g}: the aperture area asks "
        f"{ratio:.1f}x the exposure, the notes used {narrow_exposure / wide_exposure:.0f}x",
        fontsize=_pt(8),
    )
    return fig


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
    ax_plot.axvspan(
        near / 1000,
        far / 1000,
        color="lightgreen",
        alpha=0.6,
        label=f"depth of field\n{near / 1000:.2f} to {far / 1000:.2f} m",
    )
    ax_plot.plot(d / 1000, c_px, color="k", lw=1.2)
    ax_plot.plot(
        book_depths / 1000,
        _optics.circle_of_confusion(f, f_number, focus, book_depths) / pitch,
        "o",
        ms=3,
        color="tab:blue",
        label="books",
    )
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
