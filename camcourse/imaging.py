"""Synthetic photographs of calibration targets (§2.2, Imaging), with known ground truth.

A photograph is made by running the camera model of eq. (3) backwards for every
pixel: pixel ``xi`` -> canonical point ``x = d^-1(S^-1 (xi - pi))`` (§2.3) ->
the ray from the camera centre ``t`` along ``R^T (x, 1)`` -> its first
intersection with a face of the target -> the printed shade there. Each pixel
averages many such rays spread over its area, which is what a real sensor pixel
does (it integrates light over its area), so edges are anti-aliased and corners
land at sub-pixel positions; rays are only spent on pixels that an edge
crosses. Optional defocus (:func:`camcourse.optics.defocus`, §1.1) and sensor
noise (any ``noise(image, rng)``, e.g. :func:`sensor_noise` for App. A's
sensor model) follow.

Because the same :class:`~camcourse.camera.Camera` projects the target's
points, ``camera.project(target.points)`` is the exact truth for any feature
detector run on the picture.

Images are float arrays in ``[0, 1]`` indexed ``image[row, column]``; sizes are
given as ``image_size = (width, height)`` (OpenCV's ``imageSize`` order, the
same order as ``xi = (column, row)`` and ``pi``), the result has shape
``(height, width)``.
"""

from __future__ import annotations

import numpy as np

from ._validate import (
    as_camera,
    as_float_array,
    as_int_in_range,
    as_int_pair,
    as_positive_scalar,
    as_rng,
    as_scalar_in_range,
    as_vector,
)
from .camera import Camera
from .distortion import max_radius, radial_factor
from .optics import defocus as _defocus
from .rotation import matrix_to_rotvec
from .targets import Target

__all__ = [
    "look_at",
    "render_target",
    "render_checkerboard",
    "render_circle_grid",
    "pixel_rays",
    "visible_face",
    "sensor_noise",
]


def _image_size(image_size) -> tuple[int, int]:
    return as_int_pair(image_size, "image_size", "(width, height)", kind="positive integers")


def pixel_rays(camera, image_size):
    """Canonical point ``x`` seen by every pixel centre, and where it exists.

    This is §2.3 applied to the whole pixel grid: ``x = d^-1(S^-1 (xi - pi))``
    (via :meth:`Camera.to_canonical`) for ``xi`` at every pixel centre.
    Pixels beyond the largest distorted radius the lens model reaches (see
    :func:`camcourse.distortion.max_radius`) receive no light through the
    model (they lie outside the lens's image circle); they are flagged invalid
    instead of raising.

    Parameters
    ----------
    camera : Camera
        The camera model of eq. (3).
    image_size : (int, int)
        ``(width, height)`` in pixels.

    Returns
    -------
    x : (height, width, 2) ndarray
        Undistorted canonical coordinates of pixel ``(column, row)`` at
        ``x[row, column]``; NaN where invalid.
    valid : (height, width) bool ndarray
        True where the pixel centre has a canonical point.

    Examples
    --------
    >>> cam = Camera(rotvec=[0, 0, 0], t=[0, 0, -10], pi=[1.5, 1.0], s=[100, 100])
    >>> x, valid = pixel_rays(cam, (4, 3))
    >>> x.shape, bool(valid.all()), x[1, 3].round(3).tolist()
    ((3, 4, 2), True, [0.015, 0.0])
    """
    as_camera(camera)
    width, height = _image_size(image_size)
    cols, rows = np.meshgrid(np.arange(width, dtype=float), np.arange(height, dtype=float))
    xi = np.stack([cols, rows], axis=-1)
    y = (xi - camera.pi) / camera.s
    r_max = max_radius(camera.k)
    if np.isfinite(r_max):
        # Slightly inside the fold, where the inverse is still well conditioned.
        rho_max = 0.999 * r_max * radial_factor(0.999 * r_max, camera.k)
        valid = np.hypot(y[..., 0], y[..., 1]) < rho_max
    else:
        valid = np.ones((height, width), bool)
    x = np.full_like(y, np.nan)
    x[valid] = camera.to_canonical(xi[valid])
    return x, valid


def look_at(t, aim, up=(0.0, -1.0, 0.0), *, pi=(320.0, 240.0), s=(600.0, 600.0), k=(0.0, 0.0)):
    """A camera at ``t`` whose optical axis passes through ``aim`` (a way to pose cameras).

    The rows of ``R`` (the notes' i, j, k, §2) are built so that k points from
    ``t`` to ``aim``, the image's row direction j (downwards in the picture) is
    opposite to ``up`` as seen by the camera, and i = j x k completes a
    right-handed frame. With a target on ``z = 0`` and ``up = (0, -1, 0)``, the
    target's x axis runs left to right and its y axis top to bottom, as in
    OpenCV's pictures.

    Parameters
    ----------
    t : (3,) array_like
        Camera centre in world coordinates.
    aim : (3,) array_like
        World point that should appear at the principal point.
    up : (3,) array_like
        World direction that should point up in the picture; not parallel to
        ``aim - t``.
    pi, s, k : array_like
        Intrinsics, as for :class:`~camcourse.camera.Camera`.

    Returns
    -------
    Camera

    Examples
    --------
    >>> cam = look_at([4, 2.5, -20], [4, 2.5, 0], pi=(320, 240), s=(600, 600))
    >>> cam.project([[4, 2.5, 0], [5, 2.5, 0]]).round(6).tolist()
    [[320.0, 240.0], [350.0, 240.0]]
    """
    t, aim, up = as_vector(t, 3, "t"), as_vector(aim, 3, "aim"), as_vector(up, 3, "up")
    kk = aim - t
    if not np.linalg.norm(kk) > 0:
        raise ValueError("aim must differ from the camera centre t")
    kk = kk / np.linalg.norm(kk)
    down = -(up - (up @ kk) * kk)
    if not np.linalg.norm(down) > 1e-9 * max(1.0, np.linalg.norm(up)):
        raise ValueError(f"up must not be parallel to the viewing direction aim - t, got up = {up.tolist()}")
    j = down / np.linalg.norm(down)
    i = np.cross(j, kk)
    return Camera(rotvec=matrix_to_rotvec(np.stack([i, j, kk])), t=t, pi=pi, s=s, k=k)


def _plane_maps(camera, plane):
    """Per-plane coefficients for ray -> plane coordinates and depth.

    For canonical ``q = (x1, x2, 1)`` the ray point is ``W = t + lam R^T q``;
    on the plane ``n . (W - o) = 0``, so ``lam = c / (m . q)`` with
    ``c = n . (o - t)`` and ``m = R n``. The plane coordinates are then ratios
    of linear functions of ``q`` (a homography): ``a = (alpha . q) / (m . q)``.
    ``lam`` is the depth ``X3`` of the hit point.
    """
    R, t = camera.R, camera.t
    o, u, v, n = plane.origin, plane.u, plane.v, plane.normal
    c = float(n @ (o - t))
    m = R @ n
    alpha = (u @ (t - o)) * m + c * (R @ u)
    beta = (v @ (t - o)) * m + c * (R @ v)
    return m, alpha, beta, c


def _trace(x1, x2, planes, maps, dark, light, background):
    """Shade and face index (-1: none) seen along the rays through canonical points (x1, x2)."""
    shade = np.full(x1.shape, background)
    face = np.full(x1.shape, -1)
    depth = np.full(x1.shape, np.inf)
    for f, (plane, (m, alpha, beta, c)) in enumerate(zip(planes, maps)):
        den = m[0] * x1 + m[1] * x2 + m[2]
        with np.errstate(divide="ignore", invalid="ignore"):
            lam = c / den
            a = (alpha[0] * x1 + alpha[1] * x2 + alpha[2]) / den
            b = (beta[0] * x1 + beta[1] * x2 + beta[2]) / den
        hit = (lam > 0) & np.isfinite(lam) & plane.on_sheet(a, b) & (lam < depth)
        # The printed side faces away from the normal (c > 0 for a camera in front of it).
        value = np.where(plane.is_dark(a, b) & (c > 0), dark, light)
        shade = np.where(hit, value, shade)
        face = np.where(hit, f, face)
        depth = np.where(hit, lam, depth)
    return shade, face


def visible_face(camera, target, image_size=(640, 480)):
    """Which face of the target each pixel centre sees: an index into ``target.planes``, or -1.

    Useful as a mask for detecting one face of a two-plane target at a time
    (``find_checkerboard_corners(image, grid, mask=labels == 0)``): the
    non-coplanar target of §2.2 (Setup, Figure 6 right) is measured face by face.

    Parameters
    ----------
    camera : Camera
        The camera model of eq. (3).
    target : Target
        E.g. ``Target.two_plane((9, 6), 25.0)``.
    image_size : (int, int)
        ``(width, height)`` in pixels.

    Returns
    -------
    labels : (height, width) int ndarray
        Index of the nearest face hit by the ray through each pixel centre, -1
        where the ray misses the target or the pixel is outside the lens
        model's image circle.

    Examples
    --------
    >>> from camcourse.targets import Target
    >>> cam = look_at([9.0, 2.0, -9.0], [1.5, 2.0, -1.5], pi=(160, 120), s=(250, 250))
    >>> labels = visible_face(cam, Target.two_plane((5, 4)), (320, 240))
    >>> sorted(np.unique(labels).tolist())
    [-1, 0, 1]
    """
    if not isinstance(target, Target):
        raise ValueError(f"target must be a camcourse.targets.Target, got {type(target).__name__}")
    x, valid = pixel_rays(camera, image_size)
    x = np.where(valid[..., None], x, 0.0)
    maps = [_plane_maps(camera, p) for p in target.planes]
    face = _trace(x[..., 0], x[..., 1], target.planes, maps, 0.0, 1.0, 0.5)[1]
    return np.where(valid, face, -1)


def render_target(
    camera,
    target,
    image_size=(640, 480),
    *,
    supersample=8,
    dark=0.1,
    light=0.9,
    background=0.5,
    defocus=None,
    noise=None,
    rng=None,
):
    """Photograph a target through a camera: a synthetic image with known ground truth.

    A pixel averages the light over its area (a box filter, like a sensor
    pixel). Pixels whose centre and four corners see the same shade are taken
    as uniform; every other pixel averages ``supersample**2`` rays, one at a
    random place in each of ``supersample x supersample`` cells of the pixel
    (stratified jitter, with a fixed seed so renders are reproducible). The
    jitter makes the anti-aliasing error random and zero-mean instead of
    shifting edges that run parallel to the pixel grid; with the default, the
    corners found by :func:`camcourse.features.find_checkerboard_corners` are
    within a few hundredths of a pixel of ``camera.project``. The canonical
    point of each ray is found exactly at the pixel centre (the inverse of
    eq. (3), §2.3) and to first order inside the pixel (the map is smooth at
    that scale: the neglected term is below 1e-3 pixel even for strong
    distortion); the ray is then intersected exactly with every face of the
    target and the nearest hit in front of the camera gives the shade. A face seen from its
    back shows the blank back of the sheet (``light``). Rays that miss the
    target see ``background``; pixels outside the lens model's image circle are
    black.

    Parameters
    ----------
    camera : Camera
        Camera model of eq. (3), including distortion ``k``.
    target : Target
        E.g. ``Target.checkerboard((9, 6), 25.0)``.
    image_size : (int, int)
        ``(width, height)`` in pixels.
    supersample : int, in [1, 16]
        ``supersample**2`` rays for each pixel that an edge crosses.
    dark, light, background : float in [0, 1]
        Shades of the printed features, the paper, and the world behind.
    defocus : float or None
        Blur-circle diameter in pixels, applied with
        :func:`camcourse.optics.defocus` (a pillbox, §1.1).
    noise : callable or None
        ``noise(image, rng) -> image``, applied after defocus, e.g. a sensor
        model; the result is clipped to ``[0, 1]``.
    rng : numpy.random.Generator, int or None
        Passed to ``noise``; the same seed gives the same picture.

    Returns
    -------
    image : (height, width) ndarray of float in [0, 1]

    Examples
    --------
    >>> from camcourse.targets import Target
    >>> cam = Camera(rotvec=[0, 0, 0], t=[40, 25, -200], pi=[160, 120], s=[400, 400])
    >>> img = render_target(cam, Target.checkerboard((9, 6), 10.0), (320, 240))
    >>> img.shape, round(float(img.min()), 6), round(float(img.max()), 6)
    ((240, 320), 0.1, 0.9)
    >>> xi = cam.project([[5.0, 5.0, 0.0]])[0]          # centre of cell (1, 1), dark
    >>> round(float(img[int(round(xi[1])), int(round(xi[0]))]), 3)
    0.1
    """
    if not isinstance(target, Target):
        raise ValueError(f"target must be a camcourse.targets.Target, got {type(target).__name__}")
    supersample = as_int_in_range(supersample, "supersample", 1, 16)
    shades = tuple(
        as_scalar_in_range(v, name, 0.0, 1.0)
        for v, name in ((dark, "dark"), (light, "light"), (background, "background"))
    )
    if noise is not None and not callable(noise):
        raise ValueError(f"noise must be a callable noise(image, rng) or None, got {type(noise).__name__}")
    if defocus is not None:
        defocus = as_positive_scalar(defocus, "defocus", allow_zero=True)
    shade_at, valid = _pixel_shader(camera, target, image_size, shades)
    image = np.where(valid, _antialiased(shade_at, valid, supersample), 0.0)
    if defocus:
        image = _defocus(image, defocus)
    if noise is not None:
        image = np.asarray(noise(image, as_rng(rng)), dtype=float)
        if image.shape != valid.shape:
            raise ValueError(f"noise must return an image of shape {valid.shape}, got {image.shape}")
        # np.clip below would pass NaN through silently.
        as_float_array(image, "noise(image, rng)")
    return np.clip(image, 0.0, 1.0)


def _pixel_shader(camera, target, image_size, shades):
    """``shade_at(oc, orow, idx=None)``: the shade seen at an offset from pixel centres, and the valid mask.

    ``oc`` and ``orow`` are offsets in pixels (arrays broadcasting against
    the image, or against ``(len(idx), k)`` when ``idx`` picks flat pixel
    indices); ``shades`` is ``(dark, light, background)``.
    """
    x, valid = pixel_rays(camera, image_size)
    # Derivatives of x across pixels, for the first-order step to each sub-sample.
    # Invalid pixels are NaN and stay black; the differences of a valid pixel next to one
    # are NaN too and are zeroed below, so all its sub-samples look along its centre ray.
    dx_col = np.gradient(x, axis=1, edge_order=2) if x.shape[1] > 2 else np.zeros_like(x)
    dx_row = np.gradient(x, axis=0, edge_order=2) if x.shape[0] > 2 else np.zeros_like(x)
    x = np.where(valid[..., None], x, 0.0)
    dx_col = np.nan_to_num(dx_col, nan=0.0)
    dx_row = np.nan_to_num(dx_row, nan=0.0)
    maps = [_plane_maps(camera, p) for p in target.planes]
    dark, light, background = shades

    def shade_at(oc, orow, idx=None):
        if idx is None:
            xc, dc, dr = x, dx_col, dx_row
        else:
            xc, dc, dr = x.reshape(-1, 2)[idx], dx_col.reshape(-1, 2)[idx], dx_row.reshape(-1, 2)[idx]
            xc, dc, dr = xc[:, None], dc[:, None], dr[:, None]
        x1 = xc[..., 0] + oc * dc[..., 0] + orow * dr[..., 0]
        x2 = xc[..., 1] + oc * dc[..., 1] + orow * dr[..., 1]
        return _trace(x1, x2, target.planes, maps, dark, light, background)[0]

    return shade_at, valid


def _antialiased(shade_at, valid, supersample):
    """Each pixel's mean shade: its centre's where the pixel is uniform, ``supersample**2`` rays where not."""
    # Most pixels see one shade only: test the centre and the four corners of every pixel
    # and spend rays only on the pixels where they disagree (features are assumed larger
    # than a pixel, as they must be to be measured at all).
    centre = shade_at(0.0, 0.0)
    mixed = np.zeros(valid.shape, bool)
    for oc, orow in ((-0.5, -0.5), (0.5, -0.5), (-0.5, 0.5), (0.5, 0.5)):
        mixed |= shade_at(oc, orow) != centre
    idx = np.flatnonzero(mixed & valid)
    # Stratified jitter: one ray at a random place in each of the ss x ss cells of a pixel.
    # A fixed grid would give the same coverage error in every pixel along an edge parallel
    # to the grid (a systematic shift of corners by up to 1/(2 ss) pixel); jitter makes the
    # error random and zero-mean, so it averages out along the edge. A fixed seed keeps renders
    # reproducible and independent of the caller's noise rng.
    jitter = np.random.default_rng(20210322)
    cells = np.arange(supersample)
    ci, ri = (g.ravel() for g in np.meshgrid(cells, cells))
    oc = (ci + jitter.random((len(idx), ci.size))) / supersample - 0.5
    orow = (ri + jitter.random((len(idx), ci.size))) / supersample - 0.5
    total = centre.copy()
    total.reshape(-1)[idx] = shade_at(oc, orow, idx).mean(axis=1)
    return total


def sensor_noise(sensor, peak_flux, exposure_time):
    """Adapt a :class:`camcourse.sensor.Sensor` to the ``noise(image, rng)`` hook of :func:`render_target`.

    A rendered shade ``v`` in [0, 1] is taken as the fraction ``v`` of
    ``peak_flux`` photons per second reaching a pixel; the sensor's capture
    (App. A: shot noise, dark current, read noise, gain, quantization,
    saturation; drawn exactly, :meth:`~camcourse.sensor.Sensor.capture`'s
    default) turns it into DN, which are divided by ``sensor.max_dn`` to
    come back to [0, 1].

    Parameters
    ----------
    sensor : camcourse.sensor.Sensor
    peak_flux : float, > 0
        Photons per second on a pixel that sees shade 1.
    exposure_time : float, > 0
        Seconds.

    Returns
    -------
    callable
        ``noise(image, rng) -> image``.

    Examples
    --------
    >>> from camcourse.sensor import Sensor
    >>> noise = sensor_noise(Sensor(), peak_flux=20000.0, exposure_time=0.5)
    >>> out = noise(np.full((50, 50), 0.5), np.random.default_rng(0))
    >>> out.shape, bool(0.1 < out.mean() < 0.2), bool(out.std() > 0)
    ((50, 50), True, True)
    """
    peak_flux = as_positive_scalar(peak_flux, "peak_flux")
    exposure_time = as_positive_scalar(exposure_time, "exposure_time")
    if not hasattr(sensor, "capture") or not hasattr(sensor, "max_dn"):
        raise ValueError(f"sensor must be a camcourse.sensor.Sensor, got {type(sensor).__name__}")

    def noise(image, rng):
        dn = sensor.capture(np.asarray(image) * peak_flux, exposure_time, rng=rng)
        return np.asarray(dn, dtype=float) / sensor.max_dn

    return noise


def render_checkerboard(camera, inner_corners=(9, 6), square=1.0, image_size=(640, 480), *, margin=None, **kwargs):
    """Photograph a flat checkerboard (:meth:`Target.checkerboard`); see :func:`render_target`.

    The checkerboard target of §2.2 (Setup, Figure 6 right), imaged as in
    §2.2 (Imaging); its inner corners project to ``camera.project(checkerboard(...))``.

    Parameters
    ----------
    camera : Camera
        The camera model of eq. (3).
    inner_corners : (int, int)
        ``(cols, rows)`` inner corners.
    square : float, > 0
        Cell side in target units.
    image_size : (int, int)
        ``(width, height)`` in pixels.
    margin : float or None
        Blank border of the sheet (default one square).
    **kwargs
        ``supersample``, ``dark``, ``light``, ``background``, ``defocus``,
        ``noise``, ``rng`` as in :func:`render_target`.

    Returns
    -------
    image : (height, width) ndarray of float in [0, 1]

    Examples
    --------
    >>> cam = Camera(rotvec=[0.1, -0.2, 0.0], t=[4, 2.5, -20], pi=[320, 240], s=[600, 600])
    >>> render_checkerboard(cam, (9, 6), 1.0).shape
    (480, 640)
    """
    return render_target(camera, Target.checkerboard(inner_corners, square, margin), image_size, **kwargs)


def render_circle_grid(camera, grid=(7, 5), spacing=1.0, radius=0.3, image_size=(640, 480), *, margin=None, **kwargs):
    """Photograph a flat grid of dark circles (:meth:`Target.circle_grid`); see :func:`render_target`.

    The circle target of §2.2 (Setup, Figure 6 left). Each circle is imaged as
    an ellipse whose centre is not the image of the circle's centre (Figure 7,
    :func:`camcourse.features.ellipse_centre_bias`).

    Parameters
    ----------
    camera : Camera
        The camera model of eq. (3).
    grid : (int, int)
        ``(cols, rows)`` circles.
    spacing : float, > 0
        Distance between neighbouring centres, target units.
    radius : float, 0 < radius < spacing / 2
        Circle radius, target units.
    image_size : (int, int)
        ``(width, height)`` in pixels.
    margin : float or None
        How far the sheet reaches beyond the outer circle centres (default one spacing).
    **kwargs
        ``supersample``, ``dark``, ``light``, ``background``, ``defocus``,
        ``noise``, ``rng`` as in :func:`render_target`.

    Returns
    -------
    image : (height, width) ndarray of float in [0, 1]

    Examples
    --------
    >>> cam = Camera(rotvec=[0, 0, 0], t=[3, 2, -12], pi=[160, 120], s=[300, 300])
    >>> img = render_circle_grid(cam, (7, 5), 1.0, 0.3, (320, 240))
    >>> xi = cam.project([[0.0, 0.0, 0.0]])[0]           # first circle centre is dark
    >>> round(float(img[int(round(xi[1])), int(round(xi[0]))]), 3)
    0.1
    """
    return render_target(camera, Target.circle_grid(grid, spacing, radius, margin), image_size, **kwargs)
