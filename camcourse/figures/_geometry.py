"""Figures 3, 4, 6 and 7 of the notes: distortion (§2), reference systems (§3), targets and ellipse centres (§5).

Grids from :func:`camcourse.distortion.distort`, frames from
:class:`camcourse.camera.Camera`, renders from :mod:`camcourse.imaging` and the
projected circle from :mod:`camcourse.features`.
"""

from __future__ import annotations

import numpy as np
from mpl_toolkits.mplot3d.art3d import Poly3DCollection

from .. import camera as _camera
from .. import distortion as _distortion
from .. import features, imaging, targets
from ._style import _equal_3d, _figure, _pt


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
    panels = (
        ("(a) undistorted", None),
        (f"(b) pincushion k = {tuple(pincushion)}", pincushion),
        (f"(c) barrel k = {tuple(barrel)}", barrel),
    )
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
        ax.invert_yaxis()  # image rows grow downwards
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
    w, h = size
    cam = imaging.look_at(
        [2.4, -2.4, 2.4], [1.0, 0.8, 0.0], up=(0.0, 0.0, 1.0), pi=((w - 1) / 2, (h - 1) / 2), s=(700.0, 700.0)
    )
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
    fig.suptitle(
        "World, camera and image reference systems: X = R (W - t), x = p(X), $\\xi$ = S x + $\\pi$", fontsize=_pt(8)
    )
    return fig


def _frame(ax, origin, rows, length, labels, colour, gid, label_at=1.12):
    for axis, label in zip(rows, labels):
        ax.quiver(
            *origin, *(length * axis), color=colour, lw=1.2, arrow_length_ratio=0.15, gid=f"{gid}-{label.strip('$')}"
        )
        ax.text(*(origin + label_at * length * axis), label, color=colour, fontsize=_pt(8), ha="center")


def _poly3d(verts, colour, alpha):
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
    w, h = image_size
    intr = dict(pi=((w - 1) / 2, (h - 1) / 2), s=(0.9 * w, 0.9 * w), k=(-0.05, 0.0))
    circles = targets.Target.circle_grid((7, 5), spacing=1.0, radius=0.3)
    cam_c = imaging.look_at([4.2, 5.2, -7.5], [3.0, 2.0, 0.0], **intr)
    cube = targets.Target.two_plane((6, 5), square=1.0)
    cam_p = imaging.look_at([11.0, 2.8, -11.0], [2.6, 3.0, -2.6], **intr)
    fig = _figure((6.0, 2.45))
    axes = fig.subplots(1, 2)
    for ax, cam, target, title in (
        (axes[0], cam_c, circles, "circle grid: features are centres"),
        (axes[1], cam_p, cube, "two-plane checkerboard: cell corners"),
    ):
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
    ax_r.plot(*g.projected_centre, "o", color="tab:blue", ms=4, gid="projected-centre", label="projected centre")
    ax_r.plot(*g.ellipse_centre, "o", color="crimson", ms=4, gid="ellipse-centre", label="ellipse centre")
    ax_r.invert_yaxis()
    ax_r.legend(fontsize=_pt(6.5), loc="lower left", frameon=False)
    ax_r.set_title(f"its image: centres {np.linalg.norm(g.bias):.1f} px apart", fontsize=_pt(8))
    for ax in (ax_l, ax_r):
        ax.set_aspect("equal")
        ax.axis("off")
    fig.suptitle(
        f"The centre of a circle does not project to the centre of its ellipse (tilt {np.degrees(tilt):.0f}$^\\circ$)",
        fontsize=_pt(8),
    )
    return fig
