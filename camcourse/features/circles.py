"""Figure 7 (§2.2, Imaging): a circle's centre does not project to the centre of its image ellipse."""

from __future__ import annotations

import numbers
from dataclasses import dataclass

import numpy as np

from .._validate import as_camera, as_points, as_positive, broadcast_shape
from ..camera import Camera  # noqa: F401  (used by the doctests)

__all__ = ["ellipse_centre_bias", "ellipse_geometry", "EllipseGeometry"]


def _batch_shape(**shapes):
    return broadcast_shape(
        shapes, what=", on the leading axes of centre and normal, i.e. without their last axis of length 3"
    )


def _circle_frame(centre, normal, radius):
    centre = as_points(centre, "centre", 3)
    normal = as_points(normal, "normal", 3)
    radius = np.asarray(as_positive(radius, "radius"))
    nn = np.linalg.norm(normal, axis=-1, keepdims=True)
    if np.any(nn == 0):
        raise ValueError("normal must be a nonzero vector")
    normal = normal / nn
    # Any in-plane orthonormal pair will do: the circle is symmetric.
    helper = np.where(np.abs(normal[..., :1]) < 0.9, [1.0, 0.0, 0.0], [0.0, 1.0, 0.0])
    u = np.cross(normal, helper)
    u /= np.linalg.norm(u, axis=-1, keepdims=True)
    v = np.cross(normal, u)
    return centre, u, v, radius


def _check_in_front(camera, centre, u, v, radius):
    """The whole circle must be in front of the camera, otherwise its image is not an ellipse.

    The message says which argument is at fault: ``centre`` when a centre itself is
    at or behind the camera, ``radius`` (with ``normal``) when the centre is in
    front but the rim reaches ``X3 <= 0``.
    """
    R = camera.R
    zc = (centre - camera.t) @ R[2]
    # The depth of a rim point is zc + radius (cos th u + sin th v) . k; its minimum over th
    # is zc - radius |(u . k, v . k)|.
    reach = radius * np.hypot(u @ R[2], v @ R[2])
    head = "the circle must lie entirely in front of the camera (X3 > 0 on the whole circle)"
    behind = np.ravel(zc <= 0)
    if np.any(behind):
        i = int(np.flatnonzero(behind)[0])
        raise ValueError(
            f"{head}, but centre has {int(behind.sum())} point(s) at or behind the camera "
            f"(X3 <= 0), first at flat index {i} with X3 = {np.ravel(zc)[i]:.6g}"
        )
    rim = np.ravel(zc - reach)
    if np.any(rim <= 0):
        i = int(np.argmin(rim))
        raise ValueError(
            f"{head}, but radius {np.ravel(radius)[i]:g} is too large for the circle at flat "
            f"index {i}: its centre is at X3 = {np.ravel(zc)[i]:.6g} and, tilted by its "
            f"normal, its rim reaches X3 = {rim[i]:.6g} (move centre further in front, reduce "
            f"radius or turn normal towards the optical axis)"
        )


def ellipse_centre_bias(camera, centre, normal, radius):
    """Pixel offset from the projected circle centre to the centre of the imaged ellipse (Figure 7).

    A circle of ``radius`` around ``centre`` on the plane with unit ``normal``
    has plane coordinates ``(a, b)`` with ``a^2 + b^2 = radius^2``, the conic
    ``C = diag(1, 1, -radius^2)``. For a distortion-free camera the plane maps
    to the image by the homography ``H = K R [u, v, centre - t]``
    (``u, v`` an orthonormal basis of the plane), so the image of the circle
    is the conic ``C' = H^-T C H^-1``. The centre of a conic is the pole of the
    line at infinity, ``C'^-1 (0, 0, 1)^T = H C^-1 H^T (0, 0, 1)^T``, while the
    circle's centre projects to ``H (0, 0, 1)^T``. The result is the
    difference of the two, in pixels; it vanishes for a fronto-parallel circle
    and grows with the tilt and the radius.

    With lens distortion (``camera.k`` nonzero) the image of a circle is not
    exactly a conic; the ellipse is then fitted by least squares
    (``skimage.measure.EllipseModel``) to 720 projected boundary points, and
    its centre compared with ``camera.project(centre)``.

    Parameters
    ----------
    camera : Camera
        The camera that takes the picture (eq. (3)).
    centre : (..., 3) array_like
        Circle centres, world coordinates.
    normal : (..., 3) array_like
        Normals of the circles' planes (normalized here), not zero.
    radius : float or (...) array_like, > 0
        Circle radii, world units. ``centre[..., 0]``, ``normal[..., 0]`` and
        ``radius`` broadcast against each other.

    Returns
    -------
    bias : (..., 2) ndarray
        Ellipse centre minus projected circle centre, pixels; ``...`` is the
        broadcast leading shape.

    Raises
    ------
    ValueError
        If an argument is malformed, the three do not broadcast, or a circle is
        not entirely in front of the camera (the message says whether its
        ``centre`` is at or behind the camera or its ``radius`` reaches there).

    Examples
    --------
    >>> cam = Camera(rotvec=[0, 0, 0], t=[0, 0, -10], pi=[320, 240], s=[800, 800])
    >>> ellipse_centre_bias(cam, [1.0, 0.5, 0.0], [0, 0, 1], 0.5).round(12).tolist()   # fronto-parallel
    [0.0, 0.0]
    >>> tilt = [np.sin(0.8), 0, np.cos(0.8)]
    >>> bool(np.linalg.norm(ellipse_centre_bias(cam, [1.0, 0.5, 0.0], tilt, 0.5)) > 0.1)
    True
    """
    as_camera(camera)
    centre, u, v, radius = _circle_frame(centre, normal, radius)
    shape = _batch_shape(centre=centre.shape[:-1], normal=u.shape[:-1], radius=radius.shape)
    centre = np.broadcast_to(centre, shape + (3,))
    u, v = np.broadcast_to(u, shape + (3,)), np.broadcast_to(v, shape + (3,))
    radius = np.broadcast_to(radius, shape)
    _check_in_front(camera, centre, u, v, radius)
    if np.any(camera.k):
        centres = _fitted_centres(camera, centre, u, v, radius, 720)
        return centres - camera.project(centre)
    KR = camera.K @ camera.R
    H = np.einsum("ij,...jk->...ik", KR, np.stack([u, v, centre - camera.t], axis=-1))
    h3 = H[..., 2, :]  # H^T (0, 0, 1)
    Cinv_h3 = h3 * np.stack([np.ones_like(radius), np.ones_like(radius), -1 / radius**2], -1)
    e = np.einsum("...ij,...j->...i", H, Cinv_h3)
    ellipse_centre = e[..., :2] / e[..., 2:]
    projected = H[..., :2, 2] / H[..., 2:, 2]
    return ellipse_centre - projected


def _boundary(camera, centre, u, v, radius, n):
    theta = 2 * np.pi * np.arange(n) / n
    W = centre[..., None, :] + radius[..., None, None] * (
        np.cos(theta)[:, None] * u[..., None, :] + np.sin(theta)[:, None] * v[..., None, :]
    )
    return camera.project(W)


def _fitted_centres(camera, centre, u, v, radius, n):
    from skimage.measure import EllipseModel

    pts = _boundary(camera, centre, u, v, radius, n).reshape(-1, n, 2)
    out = np.empty((len(pts), 2))
    # One small least-squares fit per circle; EllipseModel fits one ellipse at a time.
    for m, xy in enumerate(pts):
        model = EllipseModel.from_estimate(xy)
        if not model:
            raise ValueError(f"could not fit an ellipse to the projected circle: {model}")
        out[m] = model.center
    return out.reshape(centre.shape[:-1] + (2,))


@dataclass(frozen=True)
class EllipseGeometry:
    """What Figure 7 draws, in pixels.

    Attributes
    ----------
    boundary : (n, 2) ndarray
        Projected points of the circle.
    square : (4, 2) ndarray
        Projected corners of the square circumscribing the circle (its
        diagonals meet at the projected centre, as on the figure's left).
    projected_centre : (2,) ndarray
        Image of the circle's centre.
    ellipse_centre : (2,) ndarray
        Centre of the image ellipse.
    bias : (2,) ndarray
        ``ellipse_centre - projected_centre``.
    axes : (2,) ndarray
        Semi-axes of the image ellipse, longest first.
    angle : float
        Direction of the longest axis, radians from the image's column axis.

    Examples
    --------
    >>> cam = Camera(rotvec=[0, 0, 0], t=[0, 0, -10], pi=[320, 240], s=[800, 800])
    >>> g = ellipse_geometry(cam, [1.0, 0.5, 0.0], [np.sin(0.8), 0, np.cos(0.8)], 0.5)
    >>> isinstance(g, EllipseGeometry), g.bias.shape
    (True, (2,))
    >>> bool(np.allclose(g.ellipse_centre - g.projected_centre, g.bias))
    True
    """

    boundary: np.ndarray
    square: np.ndarray
    projected_centre: np.ndarray
    ellipse_centre: np.ndarray
    bias: np.ndarray
    axes: np.ndarray
    angle: float


def ellipse_geometry(camera, centre, normal, radius, n=200):
    """The projected circle, its centre and the ellipse's centre, for plotting Figure 7.

    Parameters
    ----------
    camera : Camera
    centre : (3,) array_like
    normal : (3,) array_like
    radius : float, > 0
    n : int
        Number of boundary points.

    Returns
    -------
    EllipseGeometry
        ``ellipse_centre`` and ``bias`` are those of
        :func:`ellipse_centre_bias`; ``axes`` and ``angle`` come from an ellipse
        fitted to 720 boundary points.

    Examples
    --------
    >>> cam = Camera(rotvec=[0, 0, 0], t=[0, 0, -10], pi=[320, 240], s=[800, 800])
    >>> g = ellipse_geometry(cam, [1.0, 0.5, 0.0], [np.sin(0.8), 0, np.cos(0.8)], 0.5)
    >>> g.boundary.shape, g.square.shape, bool(g.axes[0] > g.axes[1])
    ((200, 2), (4, 2), True)
    """
    as_camera(camera)
    if not (isinstance(n, (numbers.Integral, np.integer)) and n >= 5):
        raise ValueError(f"n must be an integer >= 5, got {n!r}")
    c, u, v, r = _circle_frame(centre, normal, radius)
    if c.shape != (3,) or r.ndim != 0:
        raise ValueError(f"centre must have shape (3,) and radius be a scalar, got {c.shape} and {r.shape}")
    _check_in_front(camera, c, u, v, r)
    from skimage.measure import EllipseModel

    bias = ellipse_centre_bias(camera, c, normal, r)
    projected = camera.project(c)
    corners = c + r * np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]]) @ np.stack([u, v])
    model = EllipseModel.from_estimate(_boundary(camera, c, u, v, r, 720))
    if not model:
        raise ValueError(f"could not fit an ellipse to the projected circle: {model}")
    axes = np.asarray(model.axis_lengths, float)
    angle = float(model.theta) + (0.0 if axes[0] >= axes[1] else np.pi / 2)
    angle = (angle + np.pi / 2) % np.pi - np.pi / 2
    return EllipseGeometry(
        boundary=_boundary(camera, c, u, v, r, n),
        square=camera.project(corners),
        projected_centre=projected,
        ellipse_centre=projected + bias,
        bias=bias,
        axes=np.sort(axes)[::-1],
        angle=angle,
    )
