"""The own-camera lab: calibrate a real camera from photographs of a checkerboard (§2.2).

The notes' procedure (§2.2: setup, imaging, optimization of eq. (4)) run on
real photographs, with the diagnostics a calibrator looks at before trusting
the numbers:

* :func:`calibrate_photos` finds the board in each photograph
  (:func:`camcourse.features.find_checkerboard_corners`), keeps the photos where
  it is found (and says why the others were left out), and calibrates with
  :func:`camcourse.calibration.calibrate_views`, in the notes' radial model or
  OpenCV's five-coefficient one;
* per-view rms and residual vectors drawn on each photo
  (:func:`plot_residuals`), outlier views flagged with the reason
  (:func:`outlier_views`) and a recalibration without them (:func:`recalibrate`);
* a coverage map of where the corners fell in the frame, with advice on where
  the next photograph should put the board (:func:`coverage_map`,
  :func:`coverage_advice`): distortion is largest at the frame's edges and
  corners, and only corners seen there pin it down;
* the uncertainty of the projection across the frame (:func:`projection_uncertainty`):
  how many pixels the calibrated camera's image of a direction may be off at
  each place, from the covariance of the intrinsics (the quantity mrcal reports);
* the photograph undistorted through canonical coordinates (:func:`undistort_image`).

What to expect: a real calibration's rms is typically 0.1 to 1 px (sharp
photographs of a flat, well-printed board: 0.1-0.3 px); the synthetic lab's
hundredths of a pixel come from rendered images with no blur, no print
errors and no bent paper. Above 1 px, look for a wrong or blurred view.

Photographs are read by :mod:`camcourse.calibio` (folders, uploads, EXIF
orientation); results are saved there as JSON or OpenCV YAML.
"""

from __future__ import annotations

import dataclasses
from importlib import resources
from pathlib import Path

import numpy as np

from . import calibio
from ._validate import as_camera, as_float_array
from .calibration import calibrate_views
from .calibration.uncertainty import _joint_covariance
from .distortion import _distort, _distort5, _distort5_jac, _radial_fold_u, max_radius
from .rotation import rotvec_to_matrix
from .targets import checkerboard

__all__ = [
    "PhotoCalibration",
    "PhotoUploader",
    "sample_photos_dir",
    "load_sample_photos",
    "detect_corners",
    "calibrate_photos",
    "calibrate_corners",
    "recalibrate",
    "outlier_views",
    "coverage_map",
    "coverage_advice",
    "projection_uncertainty",
    "undistortion_map",
    "undistort_image",
    "summary",
    "plot_per_view_rms",
    "plot_residuals",
    "plot_coverage",
    "plot_uncertainty",
    "plot_undistorted",
]

# Inner corners of the shipped sample board (OpenCV's left01..left09).
SAMPLE_INNER_CORNERS = (9, 6)


def sample_photos_dir() -> Path:
    """Folder of the shipped sample photographs (OpenCV's chessboards, §2.2 Setup).

    Returns
    -------
    Path
        ``camcourse/data/opencv_samples``, with a README and LICENSE stating
        where the nine pictures come from (Apache-2.0).

    Examples
    --------
    >>> sorted(p.name for p in sample_photos_dir().glob("*.jpg"))[:2]
    ['left01.jpg', 'left02.jpg']
    """
    return Path(str(resources.files("camcourse") / "data" / "opencv_samples"))


def load_sample_photos():
    """The shipped sample photographs, 640 x 480, 9 x 6 inner corners (§2.2).

    Returns
    -------
    list of camcourse.calibio.Photo

    Examples
    --------
    >>> photos = load_sample_photos()
    >>> len(photos), photos[0].size
    (9, (640, 480))
    """
    return calibio.read_photos(sample_photos_dir())


# ----------------------------------------------------------------------------- detection

# Detections by (image digest, inner corners, partial): re-running a notebook cell, or
# calibrating the same photos again with another model, does not search the images again.
_DETECTIONS: dict = {}
_DETECTIONS_MAX = 256


def _detect_one(image, inner_corners, partial):
    import hashlib

    from .features import find_checkerboard_corners

    key = (
        hashlib.sha1(np.ascontiguousarray(image).view(np.uint8).ravel()).hexdigest(),
        image.shape,
        str(image.dtype),
        tuple(int(v) for v in inner_corners),
        bool(partial),
    )
    if key not in _DETECTIONS:
        try:
            if partial:
                try:
                    xi, index = find_checkerboard_corners(image, inner_corners, partial=True)
                except TypeError:
                    raise ValueError(
                        "partial=True needs a find_checkerboard_corners with a partial mode; "
                        "this camcourse's detector has none"
                    ) from None
            else:
                xi = find_checkerboard_corners(image, inner_corners)
                index = np.arange(len(xi))
            hit = (np.asarray(xi, float), np.asarray(index, int))
        except ValueError as exc:
            hit = exc
        if len(_DETECTIONS) >= _DETECTIONS_MAX:
            _DETECTIONS.pop(next(iter(_DETECTIONS)))
        _DETECTIONS[key] = hit
    hit = _DETECTIONS[key]
    if isinstance(hit, ValueError):
        raise hit
    return hit[0].copy(), hit[1].copy()


def detect_corners(photos, inner_corners, partial=False):
    """Find the board in each photograph (§2.2 Imaging).

    Parameters
    ----------
    photos : sequence of Photo
    inner_corners : (int, int)
        ``(cols, rows)`` of inner corners, as for :func:`camcourse.targets.checkerboard`.
    partial : bool
        Also keep boards seen only in part (cut by the frame, covered by a
        finger), with the indices of the corners found.

    Returns
    -------
    found : list of (name, xi, index)
        ``xi`` (N_v, 2) pixels, ``index`` (N_v,) into the board's points.
    failed : list of (name, reason)
        Photos left out and why (board not found, a different image size).

    Examples
    --------
    >>> found, failed = detect_corners(load_sample_photos()[:2], (9, 6))
    >>> [(name, xi.shape) for name, xi, _ in found], failed
    ([('left01.jpg', (54, 2)), ('left02.jpg', (54, 2))], [])
    """
    photos = list(photos)
    if not photos:
        raise ValueError("photos must hold at least one photograph, got none")
    size = photos[0].size
    found, failed = [], []
    for p in photos:
        if p.size != size:
            failed.append(
                (
                    p.name,
                    f"its size {p.size[0]} x {p.size[1]} differs from the first photo's "
                    f"{size[0]} x {size[1]} (one camera, one image size; rotated?)",
                )
            )
            continue
        try:
            xi, index = _detect_one(p.image, inner_corners, partial)
        except ValueError as exc:
            failed.append((p.name, f"board not found: {exc}"))
            continue
        found.append((p.name, xi, index))
    return found, failed


# ----------------------------------------------------------------------------- calibration


@dataclasses.dataclass(frozen=True, eq=False)
class PhotoCalibration:
    """A calibration from photographs, with what it was made of (§2.2, eq. (4)).

    Attributes
    ----------
    result : camcourse.calibration.MultiViewResult
        The joint fit; ``result.cameras[v]`` is view ``v``'s camera.
    names : tuple of str
        Names of the photos used, in the order of ``result.cameras``.
    xi, index : tuple of ndarray
        Per view, the measured corners (N_v, 2) and their board indices (N_v,).
    W : (N, 3) ndarray
        The board's corners (``checkerboard(inner_corners, square)``).
    image_size : (int, int)
        ``(width, height)``.
    inner_corners : (int, int)
    square : float
    failed : tuple of (str, str)
        Photos not used and why.
    excluded : tuple of str
        Photos left out on request (:func:`recalibrate`).

    Examples
    --------
    >>> cal = calibrate_photos(load_sample_photos()[:4], (9, 6))
    >>> cal.names[:2], cal.image_size, cal.camera.model
    (('left01.jpg', 'left02.jpg'), (640, 480), 'radial')
    """

    result: object
    names: tuple
    xi: tuple
    index: tuple
    W: np.ndarray
    image_size: tuple
    inner_corners: tuple
    square: float
    failed: tuple = ()
    excluded: tuple = ()

    @property
    def camera(self):
        """The calibrated intrinsics as a :class:`~camcourse.camera.Camera` at the first view's pose."""
        return self.result.cameras[0]

    @property
    def model(self):
        """``"radial"`` or ``"opencv5"``."""
        return self.result.model

    def record(self):
        """The :class:`camcourse.calibio.CalibrationRecord` to save (JSON or OpenCV YAML)."""
        return calibio.CalibrationRecord.from_result(
            self.result, self.image_size, self.names, self.inner_corners, self.square
        )


def _calibrate(found, failed, W, size, inner, square, model, excluded=()):
    use = [f for f in found if f[0] not in excluded]
    if len(use) < 3:
        why = "; ".join(f"{n}: {r}" for n, r in failed) or "none failed"
        raise ValueError(
            f"photos: the board was found in {len(use)} usable photo(s), a calibration needs "
            f"at least 3 at different tilts (left out: {why})"
        )
    res = calibrate_views([W[i] for _, _, i in use], [xi for _, xi, _ in use], model=model)
    return PhotoCalibration(
        result=res,
        names=tuple(n for n, _, _ in use),
        xi=tuple(x for _, x, _ in use),
        index=tuple(i for _, _, i in use),
        W=W,
        image_size=size,
        inner_corners=tuple(int(v) for v in inner),
        square=float(square),
        failed=tuple(failed),
        excluded=tuple(excluded),
    )


def calibrate_corners(names, xi, index, image_size, inner_corners, square=1.0, model="radial"):
    """Calibrate from corners already measured, one view per name (§2.2, eq. (4)).

    What :func:`calibrate_photos` does after detection; useful to calibrate
    corners from another detector, or to see what one spoiled view does.

    Parameters
    ----------
    names : sequence of str
        One name per view.
    xi : sequence of (N_v, 2) array_like
        Measured corners per view, pixels.
    index : sequence of (N_v,) array_like of int
        Their indices into ``checkerboard(inner_corners, square)``.
    image_size : (int, int)
        ``(width, height)``.
    inner_corners : (int, int)
    square : float
    model : {"radial", "opencv5"}

    Returns
    -------
    PhotoCalibration

    Examples
    --------
    >>> cal = calibrate_photos(load_sample_photos()[:4], (9, 6))
    >>> again = calibrate_corners(cal.names, cal.xi, cal.index, cal.image_size, (9, 6))
    >>> bool(again.result.rms == cal.result.rms)
    True
    """
    names, xi, index = list(names), list(xi), list(index)
    if not (len(names) == len(xi) == len(index)):
        raise ValueError(
            f"names, xi and index must have one entry per view, got {len(names)}, {len(xi)} and {len(index)}"
        )
    W = checkerboard(tuple(inner_corners), square)
    found = []
    for v, (n, x, i) in enumerate(zip(names, xi, index)):
        x = as_float_array(x, f"xi[{v}]")
        i = np.asarray(i)
        if (
            not np.issubdtype(i.dtype, np.integer)
            or i.ndim != 1
            or i.size != len(x)
            or (i.size and (i.min() < 0 or i.max() >= len(W)))
        ):
            raise ValueError(f"index[{v}] must be {len(x)} integers in [0, {len(W)}), got {i!r:.60}")
        found.append((str(n), x, i.astype(int)))
    size = (int(image_size[0]), int(image_size[1]))
    return _calibrate(found, [], W, size, inner_corners, square, model)


def calibrate_photos(photos, inner_corners, square=1.0, model="radial", partial=False):
    """Calibrate a camera from photographs of a checkerboard (§2.2, eq. (4)).

    Finds the board in each photo (:func:`detect_corners`), then runs
    :func:`camcourse.calibration.calibrate_views` on the views where it was
    found: Zhang's initialization and a joint Levenberg-Marquardt fit.

    Parameters
    ----------
    photos : sequence of Photo
        At least three with the board found, all of one size.
    inner_corners : (int, int)
        ``(cols, rows)`` inner corners.
    square : float
        Side of a square (mm, say); the extrinsics come out in that unit,
        the intrinsics do not depend on it.
    model : {"radial", "opencv5"}
        The notes' ``(k1, k2)`` or OpenCV's ``(k1, k2, p1, p2, k3)``.
    partial : bool
        Also use boards seen in part (see :func:`detect_corners`).

    Returns
    -------
    PhotoCalibration

    Raises
    ------
    ValueError
        Fewer than three usable photos (the message lists why each was left out).

    Examples
    --------
    >>> cal = calibrate_photos(load_sample_photos(), (9, 6))
    >>> len(cal.names), bool(0.05 < cal.result.rms < 1.0)        # a real camera: 0.1-1 px
    (9, True)
    """
    photos = list(photos)
    found, failed = detect_corners(photos, inner_corners, partial=partial)
    W = checkerboard(tuple(inner_corners), square)
    size = photos[0].size
    return _calibrate(found, failed, W, size, inner_corners, square, model)


def recalibrate(cal, exclude=(), model=None):
    """Calibrate again from the same detections, leaving some views out (§2.2).

    Parameters
    ----------
    cal : PhotoCalibration
    exclude : iterable of str or of (str, str)
        Photo names to leave out; the ``(name, reason)`` pairs of
        :func:`outlier_views` are accepted as they are.
    model : {"radial", "opencv5"}, optional
        Default: ``cal``'s model.

    Returns
    -------
    PhotoCalibration

    Examples
    --------
    >>> cal = calibrate_photos(load_sample_photos()[:5], (9, 6))
    >>> recalibrate(cal, exclude=["left05.jpg"]).names
    ('left01.jpg', 'left02.jpg', 'left03.jpg', 'left04.jpg')
    """
    names = tuple(e[0] if isinstance(e, (tuple, list)) else e for e in exclude)
    unknown = [n for n in names if n not in cal.names]
    if unknown:
        raise ValueError(f"exclude names photos that are not views of this calibration: {unknown}")
    found = list(zip(cal.names, cal.xi, cal.index))
    return _calibrate(
        found,
        list(cal.failed),
        cal.W,
        cal.image_size,
        cal.inner_corners,
        cal.square,
        model or cal.model,
        excluded=cal.excluded + names,
    )


def outlier_views(cal, factor=2.0, corner_factor=6.0):
    """Views that fit much worse than the others, each with the reason (§2.2, eq. (4) residuals).

    A view is flagged when its rms exceeds ``factor`` times the median
    view's, or when one of its corners is off by more than ``corner_factor``
    times the overall rms (a corner on the wrong square, or a blurred one).
    Such a view pulls the shared intrinsics towards itself; calibrate
    without it (:func:`recalibrate`) and compare.

    Parameters
    ----------
    cal : PhotoCalibration
    factor : float
        Per-view rms threshold, in multiples of the median view's rms.
    corner_factor : float
        Single-corner threshold, in multiples of the overall rms.

    Returns
    -------
    list of (str, str)
        ``(photo name, reason)``, worst first; empty if no view stands out.

    Examples
    --------
    >>> cal = calibrate_photos(load_sample_photos()[:5], (9, 6))
    >>> outlier_views(cal)
    []
    """
    rms = np.asarray(cal.result.per_view_rms)
    med = float(np.median(rms))
    overall = float(cal.result.rms)
    flagged = []
    for v, name in enumerate(cal.names):
        e = np.linalg.norm(cal.result.residuals[v], axis=1)
        reasons = []
        if rms[v] > factor * med:
            reasons.append(f"its rms {rms[v]:.3f} px is {rms[v] / med:.1f} x the median view's {med:.3f} px")
        j = int(np.argmax(e))
        if e[j] > corner_factor * overall:
            reasons.append(
                f"corner {int(cal.index[v][j])} is {e[j]:.2f} px off, {e[j] / overall:.1f} x the "
                "overall rms (a misplaced or blurred corner?)"
            )
        if reasons:
            flagged.append((rms[v], name, "; ".join(reasons)))
    return [(n, r) for _, n, r in sorted(flagged, key=lambda t: -t[0])]


# ----------------------------------------------------------------------------- coverage

_ROWS = ("top", "middle", "bottom")
_COLS = ("left", "centre", "right")


def coverage_map(cal, cells=(8, 6)):
    """How many corners fell in each cell of the frame, over all views (§2.2 Setup).

    Parameters
    ----------
    cal : PhotoCalibration
    cells : (int, int)
        ``(columns, rows)`` of the grid laid over the image.

    Returns
    -------
    counts : (rows, columns) int ndarray
        ``counts[i, j]`` corners in row ``i`` (from the top), column ``j``.

    Examples
    --------
    >>> cal = calibrate_photos(load_sample_photos()[:4], (9, 6))
    >>> c = coverage_map(cal, (4, 3))
    >>> c.shape, int(c.sum()) == 4 * 54
    ((3, 4), True)
    """
    nc, nr = int(cells[0]), int(cells[1])
    if nc < 1 or nr < 1:
        raise ValueError(f"cells must be two positive integers (columns, rows), got {cells!r}")
    w, h = cal.image_size
    xi = np.concatenate(cal.xi)
    c = np.clip((xi[:, 0] + 0.5) * nc / w, 0, nc - 1e-9).astype(int)
    r = np.clip((xi[:, 1] + 0.5) * nr / h, 0, nr - 1e-9).astype(int)
    counts = np.zeros((nr, nc), int)
    np.add.at(counts, (r, c), 1)
    return counts


def coverage_advice(cal, threshold=0.25):
    """Where the next photograph should put the board (§2.2 Setup; distortion, §2.1).

    The frame is cut into 3 x 3 regions (corners, edges, centre); a region
    with fewer corners than ``threshold`` times the best-covered one is
    reported. Distortion grows with the distance from the centre, so the
    regions at the frame's edges and corners matter most.

    Parameters
    ----------
    cal : PhotoCalibration
    threshold : float
        Fraction of the best region's count below which a region counts as thin.

    Returns
    -------
    list of str
        One sentence per thin region, corners of the frame first; or one
        sentence saying that the frame is covered.

    Examples
    --------
    >>> cal = calibrate_photos(load_sample_photos()[:3], (9, 6))
    >>> advice = coverage_advice(cal)
    >>> isinstance(advice[0], str) and len(advice) >= 1
    True
    """
    counts = coverage_map(cal, (3, 3))
    best = counts.max()
    order = [(0, 0), (0, 2), (2, 0), (2, 2), (0, 1), (1, 0), (1, 2), (2, 1), (1, 1)]
    out = []
    for r, c in order:
        if counts[r, c] < threshold * best:
            if (r, c) == (1, 1):
                where = "the centre of the frame"
            elif r == 1 or c == 1:
                where = f"the {(_ROWS[r] if c == 1 else _COLS[c])} edge of the frame"
            else:
                where = f"the {_ROWS[r]}-{_COLS[c]} corner of the frame"
            out.append(
                f"{where}: {counts[r, c]} corner(s), against {best} in the best region; next, put the "
                f"board there, tilted, whole in the picture"
            )
    if not out:
        out.append(
            f"every region of the frame has at least {threshold:.0%} of the best region's corners "
            f"({counts.min()} to {best}); more photos at new tilts still shrink the uncertainty"
        )
    return out


# ----------------------------------------------------------------------------- uncertainty


def _intrinsic_jacobian(camera, x):
    """d xi / d(pi1, pi2, s1, s2, k...) at canonical points ``x`` (..., 2), camera pose fixed."""
    x0, x1 = x[..., 0], x[..., 1]
    nk = camera.k.size
    J = np.zeros(x.shape[:-1] + (2, 4 + nk))
    if nk == 5:
        y, _, dk = _distort5_jac(x0, x1, camera.k)
    else:
        r2 = x0 * x0 + x1 * x1
        delta = 1 + r2 * (camera.k[0] + camera.k[1] * r2)
        y = x * delta[..., None]
        dk = np.stack([x * r2[..., None], x * (r2 * r2)[..., None]], axis=-1)
    J[..., 0, 0] = J[..., 1, 1] = 1.0
    J[..., 0, 2] = y[..., 0]
    J[..., 1, 3] = y[..., 1]
    J[..., 4:] = dk * camera.s[:, None]
    return J


def _projected_through_boards(result, theta, ni, kfree, X_views):
    """Mean over views of the pixel where the boards' copies of a point land, with parameters + theta.

    ``X_views[v]`` (..., 3) are the camera-frame points expressed in view
    ``v``'s board frame (as directions when the distance is infinite).
    """
    cam0 = result.cameras[0]
    pi = cam0.pi + theta[0:2]
    s = cam0.s + theta[2:4]
    k = cam0.k.copy()
    k[kfree] += theta[4:ni]
    out = 0.0
    for v, (cam, P) in enumerate(zip(result.cameras, X_views)):
        d = theta[ni + 6 * v : ni + 6 * v + 6]
        R = rotvec_to_matrix(cam.rotvec + d[:3])
        if P.shape[-1] == 4:  # a direction: rotate only
            X = P[..., :3] @ R.T
        else:
            X = (P - (cam.t + d[3:])) @ R.T
        x = X[..., :2] / X[..., 2:3]
        y = _distort5(x, k) if k.size == 5 else _distort(x, *k)
        out = out + y * s + pi
    return out / len(X_views)


def projection_uncertainty(cal, step=16, distance=None, method="boards"):
    """How many pixels the calibrated projection may be off, at each place of the image (§2.2, App. C).

    The parameters' covariance, pushed through the projection to first
    order, gives each pixel a 2 x 2 covariance; the returned number is its
    standard deviation in the worst direction (the square root of the
    larger eigenvalue). What is held fixed while the parameters vary
    matters:

    * ``method="boards"`` (default, mrcal's approach): the point seen at a
      pixel is held fixed relative to the calibration boards and projected
      back through each view's perturbed pose and the perturbed intrinsics,
      averaged over the views. A change of the intrinsics that a small turn
      of the camera would undo (``pi`` against the rotation) then does not
      count as uncertainty: this is how far a point *in the world* may be
      projected from where the camera really images it.
    * ``method="intrinsics"``: the direction is held fixed in the camera's
      own frame; only the covariance of ``(pi, s, k)`` enters
      (``J C J^T`` with ``J`` the derivative of ``xi = S d(x) + pi``).
      Larger, especially at the image centre, because ``pi`` alone is known
      only to about half a pixel.

    Parameters
    ----------
    cal : PhotoCalibration, or (MultiViewResult, (width, height), W_views)
        A bare result must come with the image size and each view's board
        points (``W_views`` is needed by ``method="boards"`` only; pass
        ``None`` otherwise).
    step : int
        Grid spacing in pixels.
    distance : float, optional
        Distance of the point along the pixel's ray, in the board's units;
        default infinitely far (directions).
    method : {"boards", "intrinsics"}

    Returns
    -------
    u : (nu,) ndarray
        Grid columns, pixels.
    v : (nv,) ndarray
        Grid rows, pixels.
    sigma : (nv, nu) ndarray
        Worst-direction standard deviation of the projection, pixels (nan
        where the lens model cannot be inverted).

    References
    ----------
    .. [1] D. Kogan, mrcal, "Projection uncertainty",
       https://mrcal.secretsauce.net/uncertainty.html

    Examples
    --------
    >>> cal = calibrate_photos(load_sample_photos(), (9, 6))
    >>> u, v, sigma = projection_uncertainty(cal, step=80)
    >>> _, _, naive = projection_uncertainty(cal, step=80, method="intrinsics")
    >>> sigma.shape, bool(np.nanmin(sigma) < np.nanmax(sigma) < 5), bool(sigma[3, 4] < naive[3, 4])
    ((6, 8), True, True)
    """
    if isinstance(cal, tuple):
        result, size, W_views = cal
    else:
        result, size = cal.result, cal.image_size
        W_views = [cal.W[i] for i in cal.index]
    step = int(step)
    if step < 1:
        raise ValueError(f"step must be a positive integer (pixels), got {step}")
    if method not in ("boards", "intrinsics"):
        raise ValueError(f"method must be 'boards' or 'intrinsics', got {method!r}")
    if distance is not None and not (np.isfinite(distance) and distance > 0):
        raise ValueError(f"distance must be None (infinitely far) or a positive number, got {distance!r}")
    cam = result.cameras[0]
    u = np.arange(step / 2, size[0], step)
    v = np.arange(step / 2, size[1], step)
    uu, vv = np.meshgrid(u, v)
    xi = np.stack([uu, vv], axis=-1)
    ok = np.ones(uu.shape, bool)
    try:
        x = cam.to_canonical(xi)
    except ValueError:
        # Some grid points are past the fold: invert pointwise, leave those nan.
        x = np.full(xi.shape, np.nan)
        for idx in np.ndindex(uu.shape):
            try:
                x[idx] = cam.to_canonical(xi[idx][None])[0]
            except ValueError:
                ok[idx] = False
    x = np.where(ok[..., None], x, 0.0)
    if method == "intrinsics":
        J = _intrinsic_jacobian(cam, x)
        S = J @ np.asarray(result.covariance) @ np.swapaxes(J, -1, -2)
    else:
        if W_views is None:
            raise ValueError("method='boards' needs the views' board points (W_views)")
        cov, ni, kfree = _joint_covariance(result, W_views)
        ray = np.concatenate([x, np.ones(x.shape[:-1] + (1,))], axis=-1)
        X_views = []
        for c in result.cameras:
            if distance is None:  # a direction in the board's frame, flagged by a 4th entry
                X_views.append(np.concatenate([ray @ c.R, np.zeros(x.shape[:-1] + (1,))], axis=-1))
            else:
                X = ray * (distance / np.linalg.norm(ray, axis=-1, keepdims=True))
                X_views.append(X @ c.R + c.t)
        # Central differences, each parameter stepped by a hundredth of its standard deviation:
        # the projection is smooth, so this is the first-order derivative to many digits.
        h = 1e-2 * np.sqrt(np.diag(cov))
        G = np.empty(x.shape[:-1] + (2, h.size))
        for m in range(h.size):
            d = np.zeros(h.size)
            d[m] = h[m]
            G[..., m] = (
                _projected_through_boards(result, d, ni, kfree, X_views)
                - _projected_through_boards(result, -d, ni, kfree, X_views)
            ) / (2 * h[m])
        S = G @ cov @ np.swapaxes(G, -1, -2)
    a, b, c = S[..., 0, 0], S[..., 0, 1], S[..., 1, 1]
    lam = 0.5 * (a + c) + np.sqrt(0.25 * (a - c) ** 2 + b * b)
    sigma = np.where(ok, np.sqrt(np.maximum(lam, 0.0)), np.nan)
    return u, v, sigma


# ----------------------------------------------------------------------------- undistortion


def _inside_fold(camera, x):
    k = camera.k
    r2 = np.einsum("...i,...i->...", x, x)
    if k.size == 5:
        return r2 < _radial_fold_u(k[0], k[1], k[4])
    return r2 < max_radius(k) ** 2


def undistortion_map(camera, size, new_camera=None):
    """Where each pixel of the undistorted image comes from in the photograph (§2.3, eq. (3)).

    Output pixel ``xi'`` goes to canonical ``x = S'^-1 (xi' - pi')`` (no
    distortion) and forward through the calibrated lens to
    ``xi = S d(x) + pi``; OpenCV's ``initUndistortRectifyMap`` with
    ``newCameraMatrix = K`` computes the same.

    Parameters
    ----------
    camera : Camera
    size : (int, int)
        ``(width, height)`` of the output.
    new_camera : Camera, optional
        Intrinsics of the output; default ``camera``'s (without its ``k``).

    Returns
    -------
    map_u, map_v : (height, width) ndarray
        Column and row in the photograph; nan where the direction is past
        the lens model's fold.

    Examples
    --------
    >>> from camcourse.camera import Camera
    >>> cam = Camera(rotvec=[0, 0, 0], t=[0, 0, 0], pi=[31.5, 23.5], s=[60.0, 60.0], k=[-0.2, 0.0])
    >>> mu, mv = undistortion_map(cam, (64, 48))
    >>> mu.shape, float(mu[0, 0]) > 0                    # barrel: the corner comes from further in
    ((48, 64), True)
    """
    camera = as_camera(camera, "camera")
    target = camera if new_camera is None else as_camera(new_camera, "new_camera")
    W, H = int(size[0]), int(size[1])
    if W < 1 or H < 1:
        raise ValueError(f"size must be (width, height) with both >= 1, got {size!r}")
    vv, uu = np.mgrid[0:H, 0:W].astype(float)
    x = (np.stack([uu, vv], axis=-1) - target.pi) / target.s
    inside = _inside_fold(camera, x)
    src = camera.to_pixels(np.where(inside[..., None], x, 0.0))
    src[~inside] = np.nan
    return src[..., 0], src[..., 1]


def undistort_image(image, camera, new_camera=None, fill=0.0):
    """The photograph as an ideal pinhole camera would have taken it (§2.3, canonical coordinates).

    Each pixel ``xi'`` of the output is taken to canonical coordinates
    ``x = S'^-1 (xi' - pi')`` of an undistorted camera (by default the same
    ``S`` and ``pi`` without ``k``), distorted forward with the calibrated
    lens, ``xi = S d(x) + pi`` (eq. (3)), and the input is sampled there
    (bilinear). Only the forward model is needed; pixels whose direction is
    past the lens model's fold are set to ``fill``. This is what OpenCV's
    ``cv2.undistort`` does with ``newCameraMatrix = K``.

    Parameters
    ----------
    image : (H, W) or (H, W, C) array_like
        The photograph (any dtype; integer images come back in their dtype).
    camera : Camera
        The calibrated camera (its pose is ignored).
    new_camera : Camera, optional
        Intrinsics of the output (its ``k`` is ignored); default ``camera``'s.
    fill : float
        Value for output pixels with no source in the photograph.

    Returns
    -------
    ndarray, same shape and dtype as ``image``

    Examples
    --------
    >>> from camcourse.camera import Camera
    >>> cam = Camera(rotvec=[0, 0, 0], t=[0, 0, 0], pi=[31.5, 23.5], s=[60.0, 60.0], k=[-0.2, 0.0])
    >>> img = np.ones((48, 64))
    >>> out = undistort_image(img, cam)
    >>> out.shape, float(out[24, 32])
    ((48, 64), 1.0)
    """
    from scipy.ndimage import map_coordinates

    img = np.asarray(image)
    if img.ndim not in (2, 3) or img.shape[0] < 2 or img.shape[1] < 2:
        raise ValueError(f"image must have shape (H, W) or (H, W, C) with H, W >= 2, got {img.shape}")
    as_float_array(img, "image")
    H, W = img.shape[:2]
    mu, mv = undistortion_map(camera, (W, H), new_camera)
    inside = np.isfinite(mu)
    coords = [np.where(inside, mv, -1.0), np.where(inside, mu, -1.0)]
    planes = img[..., None] if img.ndim == 2 else img
    out = np.empty(planes.shape, float)
    for ch in range(planes.shape[2]):
        out[..., ch] = map_coordinates(planes[..., ch].astype(float), coords, order=1, mode="constant", cval=fill)
    out[~inside] = fill
    out = out[..., 0] if img.ndim == 2 else out
    if np.issubdtype(img.dtype, np.integer):
        info = np.iinfo(img.dtype)
        return np.clip(np.rint(out), info.min, info.max).astype(img.dtype)
    return out.astype(img.dtype if np.issubdtype(img.dtype, np.floating) else float)


# ----------------------------------------------------------------------------- report


def summary(cal):
    """A few lines on the calibration: intrinsics with standard deviations, rms, what to expect (§2.2).

    Parameters
    ----------
    cal : PhotoCalibration

    Returns
    -------
    str

    Examples
    --------
    >>> cal = calibrate_photos(load_sample_photos()[:4], (9, 6))
    >>> print(summary(cal).splitlines()[0])
    radial model, 4 views, 216 corners, 640 x 480 px
    """
    r = cal.result
    n = sum(len(x) for x in cal.xi)
    names = ["pi1", "pi2", "s1", "s2", "k1", "k2", "p1", "p2", "k3"][: 4 + r.k.size]
    vals = np.r_[r.pi, r.s, r.k]
    lines = [f"{r.model} model, {len(cal.names)} views, {n} corners, {cal.image_size[0]} x {cal.image_size[1]} px"]
    lines += [f"  {nm:>3} = {v:11.4f} +- {sd:.4f}" for nm, v, sd in zip(names, vals, r.std)]
    if r.rms < 0.05:
        verdict = "unusually low for real photographs (synthetic images reach this; real ones rarely)"
    elif r.rms <= 1.0:
        verdict = "typical of a real calibration (0.1-1 px)"
    else:
        verdict = "high for a real calibration (0.1-1 px expected): look at the outlier views"
    lines.append(f"rms {r.rms:.3f} px: {verdict}")
    if cal.failed:
        lines.append(f"left out: {', '.join(n for n, _ in cal.failed)}")
    return "\n".join(lines)


# ----------------------------------------------------------------------------- plots
#
# The plots return their figure detached from pyplot (closed there): a notebook shows it
# once, as the cell's value, and never again when pyplot flushes its open figures (which
# would otherwise repeat it, depending on the timing of the kernel's messages). In a
# script, save it with fig.savefig. Given an ax, a plot draws there and leaves it open.


def _detach(fig):
    import matplotlib.pyplot as plt

    plt.close(fig)
    return fig


def _axes(ax, figsize):
    import matplotlib.pyplot as plt

    if ax is None:
        fig, ax = plt.subplots(figsize=figsize)
        return fig, ax, True
    return ax.figure, ax, False


def plot_per_view_rms(cal, ax=None):
    """Bar chart of each view's rms reprojection error, outliers in red (§2.2, eq. (4)).

    Parameters
    ----------
    cal : PhotoCalibration
    ax : matplotlib Axes, optional

    Returns
    -------
    matplotlib Figure

    Examples
    --------
    >>> import matplotlib
    >>> matplotlib.use("Agg")
    >>> cal = calibrate_photos(load_sample_photos()[:3], (9, 6))
    >>> len(plot_per_view_rms(cal).axes[0].patches)
    3
    """
    fig, ax, own = _axes(ax, (6, 2.2))
    bad = {n for n, _ in outlier_views(cal)}
    rms = cal.result.per_view_rms
    ax.bar(range(len(rms)), rms, color=["tab:red" if n in bad else "tab:blue" for n in cal.names])
    ax.axhline(cal.result.rms, color="k", lw=0.8, ls="--", label=f"overall {cal.result.rms:.3f} px")
    ax.set_xticks(range(len(rms)), [n.rsplit(".", 1)[0] for n in cal.names], rotation=45, fontsize=7)
    ax.set_ylabel("rms (px)")
    ax.legend(fontsize=7)
    fig.tight_layout()
    return _detach(fig) if own else fig


def plot_residuals(cal, photos, views=None, scale=None, ncols=3):
    """Residual vectors, magnified, drawn on the photographs (§2.2, eq. (4)).

    Parameters
    ----------
    cal : PhotoCalibration
    photos : sequence of Photo
        Looked up by name.
    views : sequence of str, optional
        Which views; default the three worst by rms.
    scale : float, optional
        Arrow magnification; default such that the overall rms draws as 20 px.
    ncols : int

    Returns
    -------
    matplotlib Figure

    Examples
    --------
    >>> import matplotlib
    >>> matplotlib.use("Agg")
    >>> photos = load_sample_photos()[:3]
    >>> fig = plot_residuals(calibrate_photos(photos, (9, 6)), photos, ncols=2)
    >>> len(fig.axes)
    4
    """
    import matplotlib.pyplot as plt

    by_name = {p.name: p for p in photos}
    if views is None:
        order = np.argsort(-np.asarray(cal.result.per_view_rms))[:3]
        views = [cal.names[i] for i in order]
    missing = [v for v in views if v not in cal.names or v not in by_name]
    if missing:
        raise ValueError(f"views must name views of cal that are among photos, got {missing}")
    scale = 20.0 / max(cal.result.rms, 1e-12) if scale is None else float(scale)
    nrows = -(-len(views) // ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(3.0 * ncols, 2.4 * nrows), squeeze=False)
    for ax in axes.ravel():
        ax.axis("off")
    for ax, name in zip(axes.ravel(), views):
        v = cal.names.index(name)
        ax.imshow(by_name[name].image, cmap="gray")
        xi, e = cal.xi[v], cal.result.residuals[v]
        ax.quiver(
            xi[:, 0],
            xi[:, 1],
            e[:, 0] * scale,
            e[:, 1] * scale,
            color="tab:red",
            angles="xy",
            scale_units="xy",
            scale=1,
            width=0.006,
        )
        ax.set_title(f"{name}: {cal.result.per_view_rms[v]:.3f} px (x{scale:.0f})", fontsize=8)
    fig.tight_layout()
    return _detach(fig)


def plot_coverage(cal, ax=None, cells=(8, 6)):
    """Where the corners fell in the frame: counts per cell and every corner as a dot (§2.2 Setup).

    Parameters
    ----------
    cal : PhotoCalibration
    ax : matplotlib Axes, optional
    cells : (int, int)

    Returns
    -------
    matplotlib Figure

    Examples
    --------
    >>> import matplotlib
    >>> matplotlib.use("Agg")
    >>> fig = plot_coverage(calibrate_photos(load_sample_photos()[:3], (9, 6)))
    >>> fig.axes[0].get_title()
    'corners in the frame (3 views)'
    """
    fig, ax, own = _axes(ax, (4.0, 3.0))
    counts = coverage_map(cal, cells)
    w, h = cal.image_size
    ax.imshow(counts, extent=(-0.5, w - 0.5, h - 0.5, -0.5), cmap="Greens", vmin=0, alpha=0.8)
    xi = np.concatenate(cal.xi)
    ax.plot(xi[:, 0], xi[:, 1], ".", ms=1.5, color="k")
    ax.set_xlim(-0.5, w - 0.5)
    ax.set_ylim(h - 0.5, -0.5)
    ax.set_title(f"corners in the frame ({len(cal.names)} views)", fontsize=9)
    fig.tight_layout()
    return _detach(fig) if own else fig


def plot_uncertainty(cal, ax=None, step=16):
    """Map of the projection's uncertainty across the frame, pixels (see :func:`projection_uncertainty`, §2.2).

    Parameters
    ----------
    cal : PhotoCalibration
    ax : matplotlib Axes, optional
    step : int

    Returns
    -------
    matplotlib Figure

    Examples
    --------
    >>> import matplotlib
    >>> matplotlib.use("Agg")
    >>> fig = plot_uncertainty(calibrate_photos(load_sample_photos()[:4], (9, 6)), step=40)
    >>> len(fig.axes)                                   # the map and its colour bar
    2
    """
    fig, ax, own = _axes(ax, (4.4, 3.0))
    u, v, sigma = projection_uncertainty(cal, step)
    w, h = cal.image_size
    im = ax.imshow(sigma, extent=(0, w, h, 0), cmap="magma_r", vmin=0)
    cs = ax.contour(u, v, sigma, levels=5, colors="k", linewidths=0.5)
    ax.clabel(cs, fontsize=6, fmt="%.2f")
    fig.colorbar(im, ax=ax, label="px (worst direction, 1 sigma)")
    ax.set_title("projection uncertainty", fontsize=9)
    fig.tight_layout()
    return _detach(fig) if own else fig


def plot_undistorted(photo, camera, new_camera=None):
    """The photograph beside its undistorted version (:func:`undistort_image`, §2.3).

    Parameters
    ----------
    photo : Photo or (H, W[, 3]) array
    camera : Camera
    new_camera : Camera, optional

    Returns
    -------
    matplotlib Figure

    Examples
    --------
    >>> import matplotlib
    >>> matplotlib.use("Agg")
    >>> photos = load_sample_photos()[:3]
    >>> cal = calibrate_photos(photos, (9, 6))
    >>> [a.get_title() for a in plot_undistorted(photos[0], cal.camera).axes]
    ['left01.jpg', 'undistorted']
    """
    import matplotlib.pyplot as plt

    if isinstance(photo, calibio.Photo):
        img, name = (photo.rgb if photo.rgb is not None else photo.image), photo.name
    else:
        img, name = np.asarray(photo), "photo"
    fig, axes = plt.subplots(1, 2, figsize=(7.0, 2.7))
    for ax, im, title in zip(axes, (img, undistort_image(img, camera, new_camera)), (name, "undistorted")):
        ax.imshow(im, cmap="gray" if im.ndim == 2 else None)
        ax.set_title(title, fontsize=9)
        ax.axis("off")
    fig.tight_layout()
    return _detach(fig)


# ----------------------------------------------------------------------------- widget


class PhotoUploader:
    """Upload photographs from the browser and turn them into :class:`~camcourse.calibio.Photo` (§2.2).

    A thin wrapper of ``ipywidgets.FileUpload``: when its ``value`` changes,
    the files are decoded (EXIF orientation applied) into :attr:`photos` and
    the status line says what arrived. The logic runs without a browser:
    set ``uploader.upload.value`` as a test would.

    Parameters
    ----------
    on_photos : callable, optional
        Called with the list of photos after each upload.

    Examples
    --------
    >>> import io
    >>> from PIL import Image
    >>> buf = io.BytesIO()
    >>> Image.new("L", (40, 30), 90).save(buf, format="PNG")
    >>> up = PhotoUploader()
    >>> from datetime import datetime, timezone
    >>> up.upload.value = ({"name": "x.png", "type": "image/png", "size": len(buf.getvalue()),
    ...                     "content": memoryview(buf.getvalue()),
    ...                     "last_modified": datetime(2024, 1, 1, tzinfo=timezone.utc)},)
    >>> [p.size for p in up.photos], up.status.value
    ([(40, 30)], '1 photo: x.png (40 x 30)')
    """

    def __init__(self, on_photos=None):
        import ipywidgets as w

        self.on_photos = on_photos
        self.photos = []
        self.upload = w.FileUpload(accept="image/*,.tif,.tiff", multiple=True, description="Photos")
        self.status = w.Label("no photos yet")
        self.widget = w.VBox([self.upload, self.status])
        self.upload.observe(self._changed, names="value")

    def _changed(self, change):
        try:
            photos = calibio.photos_from_upload(change["new"])
        except ValueError as exc:
            self.status.value = f"could not read the upload: {exc}"
            return
        self.photos = photos
        listed = ", ".join(f"{p.name} ({p.size[0]} x {p.size[1]})" for p in photos[:4])
        more = f", and {len(photos) - 4} more" if len(photos) > 4 else ""
        self.status.value = f"{len(photos)} photo{'s' if len(photos) != 1 else ''}: {listed}{more}"
        if self.on_photos is not None:
            self.on_photos(photos)

    def _ipython_display_(self):
        from IPython.display import display

        display(self.widget)
