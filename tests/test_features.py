"""Tests for camcourse.features: corner detection against rendered truth and OpenCV, and Figure 7's bias.

OpenCV (a test-only cross-check) is imported inside the tests that use it, which are
marked ``cv2``; the ones reading ``../shared/data`` take the ``data_dir`` fixture.
"""

from functools import cache

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from skimage.measure import EllipseModel

from camcourse.camera import Camera
from camcourse.features import (
    ellipse_centre_bias,
    ellipse_geometry,
    find_checkerboard_corners,
    refine_corners,
    saddle_response,
)
from camcourse.imaging import look_at, render_checkerboard
from camcourse.targets import checkerboard


def posed_camera(rng, inner=(9, 6), roll=0.6, k_range=(-0.25, 0.1)):
    """A random but sensible view of the whole board (seeded), and the board's true image."""
    W = checkerboard(inner, 1.0)
    centre = W.mean(axis=0)
    a = rng.uniform(-roll, roll)
    up = np.array([np.sin(a), -np.cos(a), 0.0])
    off = rng.uniform(-5, 5, 2)
    cam = look_at(
        centre + [off[0], off[1], -rng.uniform(12, 15)],
        centre + [*rng.uniform(-0.5, 0.5, 2), 0],
        up,
        pi=(320.0, 240.0),
        s=(600.0, 600.0),
        k=(rng.uniform(*k_range), 0.0),
    )
    return cam, cam.project(W)


def gaussian_noise(sd):
    return lambda image, rng: image + rng.normal(0.0, sd, image.shape)


KINDS = {
    "clean": {},
    "noisy": {"noise": gaussian_noise(0.02)},
    "blurred": {"defocus": 2.5, "noise": gaussian_noise(0.02)},
}


@cache
def render_views(seed, n, kind="clean"):
    """``n`` seeded 640 x 480 photographs of a 9 x 6 board and their true corners (cached, shared)."""
    rng = np.random.default_rng(seed)
    views = []
    while len(views) < n:
        cam, truth = posed_camera(rng)
        margin = 8
        if truth.min() < margin or truth[:, 0].max() > 640 - margin or truth[:, 1].max() > 480 - margin:
            continue  # keep the whole board (and room for windows) in view
        views.append((render_checkerboard(cam, (9, 6), 1.0, rng=len(views), **KINDS[kind]), truth))
    return tuple(views)


# --- accuracy on rendered photographs ----------------------------------------------------------


def errors(views, inner=(9, 6)):
    return np.concatenate(
        [np.linalg.norm(find_checkerboard_corners(img, inner) - truth, axis=1) for img, truth in views]
    )


def test_accuracy_noise_free():
    e = errors(render_views(0, 4))
    assert np.median(e) < 0.05 and e.max() < 0.2, (np.median(e), e.max())


def test_accuracy_with_noise():
    e = errors(render_views(1, 3, "noisy"))
    assert np.median(e) < 0.08 and e.max() < 0.4, (np.median(e), e.max())


def test_accuracy_defocused_and_noisy():
    e = errors(render_views(2, 2, "blurred"))
    assert np.median(e) < 0.1 and e.max() < 0.4, (np.median(e), e.max())


def test_integer_image_is_scaled():
    img, truth = render_views(0, 4)[0]
    u8 = np.round(img * 255).astype(np.uint8)
    e = np.linalg.norm(find_checkerboard_corners(u8, (9, 6)) - truth, axis=1)
    assert np.median(e) < 0.06


# --- ordering -----------------------------------------------------------------------------


@pytest.mark.parametrize("roll", [0.0, 1.2, 2.0, 2.9, -2.3])
def test_order_follows_the_colours_when_they_decide(roll):
    # 9 x 6: cols + rows odd, so the colours fix the order for any in-plane rotation.
    W = checkerboard((9, 6), 1.0)
    up = np.array([np.sin(roll), -np.cos(roll), 0.0])
    cam = look_at(W.mean(0) + [1.0, -0.5, -14.0], W.mean(0), up, pi=(160.0, 120.0), s=(300.0, 300.0))
    xi = find_checkerboard_corners(render_checkerboard(cam, (9, 6), 1.0, (320, 240)), (9, 6))
    assert np.abs(xi - cam.project(W)).max() < 0.2


@pytest.mark.parametrize("inner, roll", [((8, 6), 2.5), ((8, 6), 0.3), ((7, 5), -2.0), ((6, 6), 1.2)])
def test_order_rows_top_to_bottom_when_symmetric(inner, roll):
    W = checkerboard(inner, 1.0)
    up = np.array([np.sin(roll), -np.cos(roll), 0.0])
    cam = look_at(W.mean(0) + [0.5, 0.5, -13.0], W.mean(0), up, pi=(160.0, 120.0), s=(300.0, 300.0))
    xi = find_checkerboard_corners(render_checkerboard(cam, inner, 1.0, (320, 240)), inner)
    cols, rows = inner
    X = xi.reshape(rows, cols, 2)
    down = X[-1, 0] - X[0, 0]
    along, step = (X[:, 1:] - X[:, :-1]).mean((0, 1)), (X[1:] - X[:-1]).mean((0, 1))
    assert along[0] * step[1] - along[1] * step[0] > 0  # OpenCV's handedness
    assert down[1] > 0  # rows stacked downwards
    # Same set of points as the truth, in one of the board's symmetric orders.
    truth = cam.project(W)
    assert np.abs(np.sort(xi, axis=0) - np.sort(truth, axis=0)).max() < 0.2


# --- cross-check with OpenCV ------------------------------------------------------------------

# cornerSubPix's stop: cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 30 iterations, 1e-3 px
CRITERIA = (3, 30, 1e-3)


def opencv_corners(u8, inner, win):
    import cv2

    ok, c = cv2.findChessboardCorners(u8, inner)
    if not ok:
        return None
    return cv2.cornerSubPix(u8, c, (win, win), (-1, -1), CRITERIA).reshape(-1, 2)


@pytest.mark.cv2
def test_agrees_with_opencv_on_rendered_images():
    for img, truth in render_views(0, 4)[1:3]:
        u8 = np.round(img * 255).astype(np.uint8)
        ref = opencv_corners(u8, (9, 6), 5)
        assert ref is not None
        ours = find_checkerboard_corners(u8, (9, 6))
        d = np.linalg.norm(ours - ref, axis=1)
        assert np.median(d) < 0.1 and d.max() < 0.3  # same order, same places
        # ... and ours are at least as close to the truth.
        assert np.median(np.linalg.norm(ours - truth, axis=1)) <= np.median(np.linalg.norm(ref - truth, axis=1))


@pytest.mark.cv2
@pytest.mark.slow
def test_agrees_with_opencv_on_real_photographs(data_dir):
    import cv2

    W = checkerboard((9, 6), 1.0).astype(np.float32)
    ours_all, ref_all, d_all = [], [], []
    for path in sorted((data_dir / "opencv_stereo").glob("left*.jpg")):
        u8 = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
        ref = opencv_corners(u8, (9, 6), 7)
        if ref is None:
            continue
        ours = find_checkerboard_corners(u8, (9, 6))
        d = np.linalg.norm(ours - ref, axis=1)
        assert np.median(d) < 0.15, (path.name, np.median(d))
        ours_all.append(ours)
        ref_all.append(ref)
        d_all.append(d)
    assert len(ours_all) >= 10
    d = np.concatenate(d_all)
    assert np.percentile(d, 95) < 0.3 and d.max() < 1.0, (np.percentile(d, 95), d.max())

    # Consistency: a calibration from our corners fits at least as well as one from OpenCV's.
    def rms(corners):
        pts = [c.astype(np.float32).reshape(-1, 1, 2) for c in corners]
        return cv2.calibrateCamera([W] * len(pts), pts, (640, 480), None, None)[0]

    assert rms(ours_all) <= 1.02 * rms(ref_all)


# --- failures ------------------------------------------------------------------------------


def test_board_partly_outside_the_picture():
    W = checkerboard((9, 6), 1.0)
    cam = look_at(W.mean(0) + [5.0, 0, -9.0], W.mean(0) + [5.0, 0, 0], pi=(320.0, 240.0), s=(600.0, 600.0))
    img = render_checkerboard(cam, (9, 6), 1.0)
    u = cam.project(W)[:, 0]
    assert u.min() < 0 < u.max()  # really cut off
    with pytest.raises(ValueError, match="only partly visible"):
        find_checkerboard_corners(img, (9, 6))


def test_no_board():
    img = np.random.default_rng(0).uniform(0.4, 0.6, (120, 160))
    with pytest.raises(ValueError, match=r"checkerboard not found.*expected 9 x 6 = 54 inner corners"):
        find_checkerboard_corners(img, (9, 6))


@pytest.mark.parametrize("inner", [(10, 6), (9, 5), (8, 6)])
def test_wrong_pattern_size(inner):
    img, _ = render_views(0, 4)[3]
    with pytest.raises(ValueError, match=f"expected {inner[0]} x {inner[1]}"):
        find_checkerboard_corners(img, inner)


@pytest.mark.parametrize(
    "image, inner, match",
    [
        (np.zeros((20, 20, 3)), (9, 6), r"image must be a 2-D grey image \(H, W\) \(convert colour"),
        (np.zeros((4, 40)), (9, 6), "image must be at least 8 x 8 pixels"),
        (np.full((20, 20), np.nan), (9, 6), "image must be finite"),
        (np.zeros((20, 20)), (1, 6), r"inner_corners must be a pair \(cols, rows\) of integers >= 2"),
        (np.zeros((20, 20)), 9, "inner_corners must be a pair"),
    ],
)
def test_bad_input(image, inner, match):
    with pytest.raises(ValueError, match=match):
        find_checkerboard_corners(image, inner)


def test_bad_keywords():
    with pytest.raises(ValueError, match="sigma must be > 0"):
        find_checkerboard_corners(np.zeros((20, 20)), (3, 3), sigma=0.0)
    with pytest.raises(ValueError, match="window must be an integer >= 2"):
        find_checkerboard_corners(np.zeros((20, 20)), (3, 3), window=1.5)
    # A bool is not a count (issue 14: the integer arguments share _validate's rule).
    for name in ("max_seeds", "window"):
        with pytest.raises(ValueError, match=f"{name} must be an integer >= "):
            find_checkerboard_corners(np.zeros((20, 20)), (3, 3), **{name: True})
    with pytest.raises(ValueError, match="refine_sigma must be > 0"):
        find_checkerboard_corners(np.zeros((20, 20)), (3, 3), refine_sigma=-1.0)
    with pytest.raises(ValueError, match="window must be an integer >= 2"):
        refine_corners(np.zeros((20, 20)), [[10.0, 10.0]], 1)
    with pytest.raises(ValueError, match=r"xi must have shape \(N, 2\)"):
        refine_corners(np.zeros((20, 20)), [10.0, 10.0])


# --- the building blocks ----------------------------------------------------------------------


def exact_corner_image(c0, r0, size=41):
    """Axis-aligned corner at (c0, r0) with exact pixel-area anti-aliasing (separable coverage)."""
    edges = np.arange(size)
    fx = np.clip(c0 - (edges - 0.5), 0, 1)  # fraction of each pixel column left of the corner
    fy = np.clip(r0 - (edges - 0.5), 0, 1)
    sx, sy = 2 * fx - 1, 2 * fy - 1  # mean of sign(c0 - x) over each pixel
    return 0.5 + 0.4 * np.outer(sy, sx)


@settings(max_examples=30, deadline=None)
@given(st.floats(18.0, 22.0), st.floats(18.0, 22.0))
def test_refine_recovers_an_exact_corner(c0, r0):
    img = exact_corner_image(c0, r0)
    q = refine_corners(img, [[20.0, 20.0]], 7)[0]
    assert np.hypot(q[0] - c0, q[1] - r0) < 0.02


def test_saddle_response_peaks_at_the_corner_not_at_an_l_corner():
    img = exact_corner_image(20.3, 19.6, 61)
    img[:, 40:] = 0.9  # an L-shaped corner near column 40
    r = saddle_response(img, 1.5)
    row, col = np.unravel_index(np.argmax(r), r.shape)
    assert abs(col - 20.3) <= 1 and abs(row - 19.6) <= 1


# --- Figure 7: ellipse centre bias -----------------------------------------------------------

CAM = Camera(rotvec=[0.05, -0.1, 0.02], t=[0.3, -0.2, -12.0], pi=[320.0, 240.0], s=[800.0, 790.0])


def tilted_normal(angle, azimuth=0.3):
    return np.array([np.sin(angle) * np.cos(azimuth), np.sin(angle) * np.sin(azimuth), np.cos(angle)])


def test_fronto_parallel_circle_has_no_bias():
    cam = Camera(rotvec=[0, 0, 0], t=[0, 0, -10], pi=[320, 240], s=[800, 800])
    for centre in ([0.0, 0.0, 0.0], [2.0, -1.5, 0.0], [-3.0, 2.0, 4.0]):
        np.testing.assert_allclose(ellipse_centre_bias(cam, centre, [0, 0, 1], 0.8), 0.0, atol=1e-9)


def test_bias_grows_with_tilt_and_radius():
    centre = [2.0, 1.0, 0.0]
    tilt = [np.linalg.norm(ellipse_centre_bias(CAM, centre, tilted_normal(a), 0.5)) for a in np.linspace(0.1, 0.8, 5)]
    assert np.all(np.diff(tilt) > 0) and tilt[0] > 0
    radius = [np.linalg.norm(ellipse_centre_bias(CAM, centre, tilted_normal(0.7), r)) for r in (0.1, 0.2, 0.4, 0.8)]
    assert np.all(np.diff(radius) > 0)
    # For small circles the bias is second order in the radius.
    assert radius[1] / radius[0] == pytest.approx(4.0, rel=0.02)


@pytest.mark.parametrize("angle", [0.3, 0.8, 1.2])
def test_exact_conic_centre_agrees_with_a_fitted_ellipse(angle):
    centre, normal, r = np.array([1.5, -1.0, 0.5]), tilted_normal(angle), 0.7
    # Independent: sample the circle densely, project, fit with scikit-image.
    n = normal / np.linalg.norm(normal)
    u = np.cross(n, [0.0, 1.0, 0.0])
    u /= np.linalg.norm(u)
    v = np.cross(n, u)
    th = np.linspace(0, 2 * np.pi, 1000, endpoint=False)
    pts = CAM.project(centre + r * (np.cos(th)[:, None] * u + np.sin(th)[:, None] * v))
    fitted = EllipseModel.from_estimate(pts).center
    bias = ellipse_centre_bias(CAM, centre, normal, r)
    np.testing.assert_allclose(CAM.project(centre) + bias, fitted, atol=1e-6)


def test_distorted_camera_uses_a_fit_and_is_continuous():
    centre, normal = [1.0, 0.5, 0.0], tilted_normal(0.9)
    exact = ellipse_centre_bias(CAM, centre, normal, 0.6)
    nearly = ellipse_centre_bias(Camera(CAM.rotvec, CAM.t, CAM.pi, CAM.s, k=(1e-9, 0.0)), centre, normal, 0.6)
    np.testing.assert_allclose(nearly, exact, atol=1e-5)
    distorted = ellipse_centre_bias(Camera(CAM.rotvec, CAM.t, CAM.pi, CAM.s, k=(-0.3, 0.1)), centre, normal, 0.6)
    assert np.all(np.isfinite(distorted)) and not np.allclose(distorted, exact, atol=1e-3)


def test_bias_broadcasts():
    centres = np.array([[0.0, 0.0, 0.0], [1.0, 1.0, 0.0], [-1.0, 2.0, 1.0]])
    normals = np.array([tilted_normal(a) for a in (0.2, 0.6, 1.0)])
    batch = ellipse_centre_bias(CAM, centres, normals, np.array([0.3, 0.5, 0.7]))
    single = [ellipse_centre_bias(CAM, c, n, r) for c, n, r in zip(centres, normals, (0.3, 0.5, 0.7))]
    np.testing.assert_allclose(batch, single, atol=1e-12)
    assert ellipse_centre_bias(CAM, centres, [0, 0, 1], 0.5).shape == (3, 2)


def test_ellipse_geometry_for_figure_7():
    centre, normal, r = np.array([1.0, 0.5, 0.0]), tilted_normal(1.0), 1.0
    g = ellipse_geometry(CAM, centre, normal, r, n=300)
    assert g.boundary.shape == (300, 2) and g.square.shape == (4, 2)
    np.testing.assert_allclose(g.bias, ellipse_centre_bias(CAM, centre, normal, r), atol=1e-12)
    np.testing.assert_allclose(g.ellipse_centre - g.projected_centre, g.bias, atol=1e-12)
    # The diagonals of the projected square meet at the projected centre (collinearity is preserved).
    p0, p1, p2, p3 = g.square
    A = np.stack([p2 - p0, p1 - p3], axis=1)
    s, _ = np.linalg.solve(A, p1 - p0)  # p0 + s (p2 - p0) = p1 + t (p3 - p1)
    meet = p0 + s * (p2 - p0)
    np.testing.assert_allclose(meet, g.projected_centre, atol=1e-9)
    # The boundary lies on the ellipse given by the centre, axes and angle.
    c, (a, b), th = g.ellipse_centre, g.axes, g.angle
    d = g.boundary - c
    x = d[:, 0] * np.cos(th) + d[:, 1] * np.sin(th)
    y = -d[:, 0] * np.sin(th) + d[:, 1] * np.cos(th)
    np.testing.assert_allclose((x / a) ** 2 + (y / b) ** 2, 1.0, atol=1e-6)
    assert a >= b


@pytest.mark.parametrize(
    "args, match",
    [
        ((CAM, [0, 0, -20.0], [0, 0, 1], 0.5), r"the circle must lie entirely in front of the camera"),
        ((CAM, [0, 0, 0.0], [0, 0, 1], 0.0), "radius must be > 0"),
        ((CAM, [0, 0, 0.0], [0, 0, 0], 0.5), "normal must be a nonzero vector"),
        ((CAM, [0, 0], [0, 0, 1], 0.5), r"centre must have shape \(\.\.\., 3\)"),
        (("cam", [0, 0, 0.0], [0, 0, 1], 0.5), "camera must be a camcourse.camera.Camera"),
    ],
)
def test_ellipse_bad_input(args, match):
    with pytest.raises(ValueError, match=match):
        ellipse_centre_bias(*args)
    with pytest.raises(ValueError, match=match):
        ellipse_geometry(*args)


def test_ellipse_geometry_bad_n():
    with pytest.raises(ValueError, match="n must be an integer >= 5, got 2"):
        ellipse_geometry(CAM, [0, 0, 0.0], [0, 0, 1], 0.5, n=2)


# --- a two-plane (3-D) target, one face at a time ----------------------------------------------


def test_two_plane_target_face_by_face():
    from camcourse.imaging import render_target, visible_face
    from camcourse.targets import Target

    target = Target.two_plane((9, 6), 1.0)
    cam = look_at([17.0, -3.0, -17.0], [3.5, 2.5, -3.5], pi=(320.0, 240.0), s=(520.0, 520.0), k=(-0.1, 0.0))
    img = render_target(cam, target, (640, 480))
    labels = visible_face(cam, target, (640, 480))
    truth = cam.project(target.points)
    found = np.concatenate([find_checkerboard_corners(img, (9, 6), mask=labels == f) for f in (0, 1)])
    e = np.linalg.norm(found - truth, axis=1)  # in the order of two_plane_target
    assert np.median(e) < 0.05 and e.max() < 0.2
    # Without the mask the fold joins the faces into one lattice of the wrong size.
    with pytest.raises(ValueError, match="expected 9 x 6"):
        find_checkerboard_corners(img, (9, 6))


def test_bad_mask():
    with pytest.raises(ValueError, match=r"mask must be a boolean array of the image's shape \(20, 20\)"):
        find_checkerboard_corners(np.zeros((20, 20)), (3, 3), mask=np.ones((20, 21), bool))
    with pytest.raises(ValueError, match="mask must be a boolean array"):
        find_checkerboard_corners(np.zeros((20, 20)), (3, 3), mask=np.ones((20, 20)))


def test_missed_corners_are_filled_from_the_lattice(monkeypatch):
    # Drop the candidates at two inner corners (as glare or a speck does): the lattice predicts
    # them from their neighbours' homography and the refinement finds them again.
    from camcourse import features

    img, truth = render_views(0, 4)[0]
    calls = []
    fill, cands = features.detector._fill_holes, features.detector._candidates

    def fewer(*a, **k):
        P, c, o = cands(*a, **k)
        far = np.min(np.linalg.norm(P[:, None] - truth[[20, 50]][None], axis=-1), axis=1) > 3
        return P[far], c[far], o[far]

    monkeypatch.setattr(features.detector, "_candidates", fewer)
    monkeypatch.setattr(
        features.detector, "_fill_holes", lambda X, ok, *a: calls.append(int((~ok).sum())) or fill(X, ok, *a)
    )
    e = np.linalg.norm(find_checkerboard_corners(img, (9, 6)) - truth, axis=1)
    assert calls == [2]
    assert e.max() < 0.2


@pytest.mark.cv2
@pytest.mark.slow
def test_bouguet_photographs_calibrate_consistently(data_dir):
    import cv2

    # Harder photographs (12 x 13 inner corners, 30 mm squares, small cells, occluding hands):
    # OpenCV's detector finds 12 of the 20 boards. Whatever we return must be right: a
    # calibration through all of it fits every view to a fraction of a pixel.
    W = checkerboard((12, 13), 30.0).astype(np.float32)
    found = []
    for path in sorted((data_dir / "bouguet_calib_example").glob("Image*.tif")):
        u8 = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
        try:
            found.append(find_checkerboard_corners(u8, (12, 13)))
        except ValueError:
            continue
    assert len(found) >= 10
    pts = [c.astype(np.float32).reshape(-1, 1, 2) for c in found]
    flags = cv2.CALIB_ZERO_TANGENT_DIST | cv2.CALIB_FIX_K3
    rms, K, dist, rvecs, tvecs, _, _, per_view = cv2.calibrateCameraExtended(
        [W] * len(pts), pts, (640, 480), None, None, flags=flags
    )
    assert rms < 0.2 and per_view.max() < 0.3, (rms, per_view.ravel())
    worst = max(
        np.linalg.norm(cv2.projectPoints(W, r, t, K, dist)[0].reshape(-1, 2) - c, axis=1).max()
        for r, t, c in zip(rvecs, tvecs, found)
    )
    assert worst < 1.0


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(window=np.array([5, 5, 5])), r"window must be one integer or one per corner \(2\), got shape \(3,\)"),
        (dict(max_iterations=0), r"max_iterations must be an integer in \[1, 10000\]"),
        (dict(tol=-1.0), r"tol must be > 0"),
        (dict(tol=np.array([1e-3, 1e-3])), r"tol must be a scalar"),
    ],
)
def test_refine_corners_names_bad_window_and_stopping_rule(kwargs, match):
    from camcourse.features import refine_corners

    yy, xx = np.mgrid[0:31, 0:31]
    img = ((xx <= 14) ^ (yy <= 16)).astype(float)
    with pytest.raises(ValueError, match=match):
        refine_corners(img, [[15.0, 15.0], [14.0, 16.0]], **kwargs)


# --- the stresses of issue 11 on rendered boards (always run; the real photographs: test_detector_real) ---


def _u8(img):
    return np.round(np.clip(img, 0, 1) * 255).astype(np.uint8)


STRESSED = {
    "gradient": lambda img, xx, yy: img * (0.25 + 0.75 * xx / img.shape[1]),
    "gamma": lambda img, xx, yy: np.clip(img, 0, 1) ** 0.5,
    "spot": lambda img, xx, yy: img + 0.6 * np.exp(-((xx - 300) ** 2 + (yy - 220) ** 2) / (2 * 64.0**2)),
    "jpeg10": lambda img, xx, yy: _opencv_jpeg10(img),
    "blur3": lambda img, xx, yy: _opencv_blur3(img),
}


def _opencv_blur3(img):
    import cv2

    return cv2.GaussianBlur(img, (0, 0), 3)


def _opencv_jpeg10(img):
    import cv2

    return cv2.imdecode(cv2.imencode(".jpg", _u8(img), [cv2.IMWRITE_JPEG_QUALITY, 10])[1], cv2.IMREAD_GRAYSCALE) / 255.0


@pytest.mark.parametrize(
    "kind", [pytest.param(k, marks=pytest.mark.cv2) if k in ("jpeg10", "blur3") else k for k in STRESSED]
)
def test_stressed_renders_are_found_accurately(kind):
    yy, xx = np.mgrid[0:480, 0:640]
    for img, truth in render_views(0, 3, "noisy"):
        stressed = _u8(STRESSED[kind](img, xx, yy))
        e = np.linalg.norm(find_checkerboard_corners(stressed, (9, 6)) - truth, axis=1)
        # A clipped highlight and JPEG blocks bias a corner by a few tenths of a pixel.
        assert e.max() < (0.5 if kind in ("jpeg10", "blur3", "spot") else 0.25), (kind, e.max())


@pytest.mark.slow
def test_no_fixed_pixel_scale_2560_by_1920():
    # The same view at four times the pixel count (a phone-size picture): found, and as accurate
    # in units of the square.
    W = checkerboard((9, 6), 1.0)
    cam = look_at(
        W.mean(0) + [3.0, -2.0, -13.0],
        W.mean(0),
        (0.2, -1.0, 0.0),
        pi=(1280.0, 960.0),
        s=(2400.0, 2400.0),
        k=(-0.2, 0.05),
    )
    img = render_checkerboard(cam, (9, 6), 1.0, (2560, 1920), supersample=2, defocus=4.0)
    e = np.linalg.norm(find_checkerboard_corners(img, (9, 6)) - cam.project(W), axis=1)
    assert e.max() < 0.3  # squares of about 180 px


@pytest.mark.parametrize("refine", ["saddle", "lines"])
def test_refinement_methods_are_accurate(refine):
    e = np.concatenate(
        [
            np.linalg.norm(find_checkerboard_corners(img, (9, 6), refine=refine) - truth, axis=1)
            for img, truth in render_views(0, 3, "noisy")
        ]
    )
    assert np.median(e) < 0.05 and e.max() < 0.2


def test_bad_partial_and_refine():
    img, _ = render_views(0, 4)[0]
    with pytest.raises(ValueError, match="partial must be True or False"):
        find_checkerboard_corners(img, (9, 6), partial="yes")
    with pytest.raises(ValueError, match="refine must be one of"):
        find_checkerboard_corners(img, (9, 6), refine="harris")


# --- partial boards ---------------------------------------------------------------------------------


def _partial_view():
    W = checkerboard((9, 6), 1.0)
    cam = look_at(
        W.mean(0) + [2.0, -1.5, -12.0], W.mean(0), (0.1, -1.0, 0.0), pi=(320.0, 240.0), s=(600.0, 600.0), k=(-0.1, 0.0)
    )
    rng = np.random.default_rng(5)
    img = render_checkerboard(cam, (9, 6), 1.0) + rng.normal(0, 0.01, (480, 640))
    return img, cam.project(W)


def _occluded(kind):
    img, truth = _partial_view()
    yy, xx = np.mgrid[0:480, 0:640]
    offset = np.zeros(2)
    if kind == "finger":  # a skin-grey blob over an inner corner
        c = truth[22]
        img[(xx - c[0]) ** 2 + (yy - c[1]) ** 2 / 3.0 < 25**2] = 0.55
    elif kind == "band":  # a dark strap across the board
        c = truth[31]
        img[np.abs((yy - c[1]) - 0.1 * (xx - c[0])) < 12] = 0.3
    elif kind == "frame_right":  # the picture ends inside the board
        img = img[:, : int(truth[4, 0]) + 5]
    elif kind == "frame_top":
        top = int(truth[20, 1]) - 8
        img, offset = img[top:], np.array([0.0, top])
    return img, truth, offset


@pytest.mark.parametrize("kind, at_least", [("finger", 45), ("band", 20), ("frame_right", 25), ("frame_top", 27)])
def test_partial_boards_with_known_occluders(kind, at_least):
    img, truth, offset = _occluded(kind)
    with pytest.raises(ValueError, match="not found or only partly visible"):
        find_checkerboard_corners(img, (9, 6))  # the full board is not there
    xi, index = find_checkerboard_corners(img, (9, 6), partial=True)
    assert xi.shape == (len(index), 2) and len(set(index.tolist())) == len(index)
    assert len(index) >= at_least
    # Every returned corner is the right one, and accurate.
    e = np.linalg.norm(xi + offset - truth[index], axis=1)
    assert e.max() < 0.15, (kind, e.max())


def test_partial_view_of_a_full_board_is_the_full_board():
    img, truth = _partial_view()
    xi, index = find_checkerboard_corners(img, (9, 6), partial=True)
    np.testing.assert_array_equal(index, np.arange(54))
    np.testing.assert_allclose(xi, find_checkerboard_corners(img, (9, 6)))


def test_partial_view_that_cannot_be_indexed_says_so():
    # A crop of the board's middle touches none of its edges: where it sits is not certain.
    img, truth = _partial_view()
    crop = img[
        int(truth[:, 1].min()) + 30 : int(truth[:, 1].max()) - 30,
        int(truth[:, 0].min()) + 45 : int(truth[:, 0].max()) - 45,
    ]
    with pytest.raises(ValueError, match="ambiguous|no placement"):
        find_checkerboard_corners(crop, (9, 6), partial=True)


def test_partial_views_calibrate():
    # calibrate_views takes views with different subsets of the board's points.
    from camcourse.calibration import calibrate_views

    W = checkerboard((9, 6), 1.0)
    W_views, xi_views, truths = [], [], []
    for img, truth in render_views(0, 4, "noisy"):
        cut = img.copy()
        cut[:, : int(np.median(truth[:, 0]))] = 0.5  # hide the left half
        xi, index = find_checkerboard_corners(cut, (9, 6), partial=True)
        assert np.abs(xi - truth[index]).max() < 0.2
        W_views.append(W[index])
        xi_views.append(xi)
        truths.append(truth[index])
    views = render_views(0, 4, "noisy")
    ours = calibrate_views(W_views + [W] * 4, xi_views + [find_checkerboard_corners(i, (9, 6)) for i, _ in views])
    exact = calibrate_views(W_views + [W] * 4, truths + [t for _, t in views])
    # The same calibration as from the true corners of the same subsets.
    assert abs(ours.rms - exact.rms) < 0.05
    np.testing.assert_allclose(ours.s, exact.s, rtol=0.01)


@pytest.mark.cv2
@pytest.mark.parametrize("k1", [0.4, 0.47])
def test_strong_distortion_is_found_where_opencv_finds_it(k1):
    import cv2

    # OpenCV's own sub-pixel test range of strong radial distortion; the local homographies of
    # the lattice absorb it.
    W = checkerboard((9, 6), 1.0)
    cam = look_at(
        W.mean(0) + [1.5, -1.0, -10.0], W.mean(0), (0.1, -1.0, 0.0), pi=(320.0, 240.0), s=(600.0, 600.0), k=(k1, 0.0)
    )
    img = render_checkerboard(cam, (9, 6), 1.0)
    assert cv2.findChessboardCorners(_u8(img), (9, 6))[0]
    e = np.linalg.norm(find_checkerboard_corners(img, (9, 6)) - cam.project(W), axis=1)
    assert e.max() < 0.1


# --- the detector's fast kernels against scipy's general ones ------------------------------


def test_max_filter_is_scipys_maximum_filter():
    from scipy import ndimage

    from camcourse.features.candidates import _max_filter

    rng = np.random.default_rng(3)
    R = np.maximum(rng.random((37, 52)) - 0.6, 0)  # saddle responses: >= 0, mostly 0
    for r in (1, 2, 3):
        assert np.array_equal(_max_filter(R, r), ndimage.maximum_filter(R, 2 * r + 1, mode="constant"))
    # Ties (a few levels only) and the caller's buffers, which may hold anything before.
    T = rng.integers(0, 3, (23, 31)).astype(np.float32)
    out, work = np.full_like(T, 7.0), np.full_like(T, -1.0)
    got = _max_filter(T, 2, out, work)
    assert got is out and np.array_equal(got, ndimage.maximum_filter(T, 5, mode="constant"))


@pytest.mark.parametrize("strides", [[1], [2], [3], [1, 2, 1]])  # [1, 2, 1]: mixed strides in one batch
@pytest.mark.parametrize("apart", [False, True])  # corners close together (one shared crop) or not
def test_window_gradients_are_the_cubic_spline_of_map_coordinates(strides, apart):
    from scipy import ndimage

    from camcourse.features.refinement import _spline_patches, _window_gradients

    rng = np.random.default_rng(len(strides) + strides[0])
    img = rng.random((200, 210))
    q0 = (100 + 60 * apart * np.array([[-1, -1], [1, -1], [-1, 1], [1, 1]])) + rng.uniform(-4, 4, (4, 2))
    hmax, reach = 7, 7 + 24  # a wide margin: the crops' borders have no effect (their spline's is ~0.27^d)
    base, coef, crop = _spline_patches(img, q0, reach, 1.0)
    assert coef.shape[0] == (4 if apart else 1)
    q = q0 + rng.uniform(-2, 2, q0.shape)  # an iteration's centres, off the crops' centres
    idx = np.array([2, 0, 3])
    stride = np.resize(strides, 3)
    m = hmax // stride
    gc, gr = _window_gradients(coef, crop[idx], q[idx] - base[idx], stride if len(strides) > 1 else strides[0], m)
    L = 2 * m.max() + 1
    assert gc.shape == gr.shape == (3, L * L)
    # scipy's own spline (prefilter and evaluation) of the central differences of the picture
    # smoothed as the crops are.
    smooth = ndimage.gaussian_filter(img, 1.0, mode="nearest", truncate=3.0)
    g_row, g_col = np.gradient(smooth)
    slots = np.arange(L) - m.max()
    for n, k in enumerate(idx):
        sc, sr = (a.ravel() for a in np.meshgrid(slots, slots))
        used = np.maximum(np.abs(sc), np.abs(sr)) <= m[n]  # a window's own 2 m + 1 slots, centred
        p = q[k] + stride[n] * np.stack([sc[used], sr[used]], -1)
        for got, g in ((gc, g_col), (gr, g_row)):
            want = ndimage.map_coordinates(g, [p[:, 1], p[:, 0]], order=3, mode="nearest", prefilter=True)
            np.testing.assert_allclose(got[n, used], want, atol=1e-6, rtol=0)  # float32 coefficients
            assert not got[n, ~used].any()


def _saddle_on_the_whole_picture(img, q, h, presmooth):
    """The refinement's iteration written out with scipy's general spline sampling of the whole picture."""
    from scipy import ndimage

    from camcourse.features import refinement as R

    smooth = ndimage.gaussian_filter(img, presmooth, mode="nearest", truncate=3.0)
    splines = [ndimage.spline_filter(g, 3, mode="nearest") for g in np.gradient(smooth)][::-1]
    out = []
    for qk, hk in zip(q, h):
        st = -(-hk // R.WINDOW_SAMPLES)
        off = st * np.arange(-(hk // st), hk // st + 1.0)
        d = np.stack([a.ravel() for a in np.meshgrid(off, off)], -1)
        w = np.exp(-(d**2).sum(1) / (2 * (R.WEIGHT_FRACTION * hk) ** 2))
        for _ in range(R.MAX_ITERATIONS):
            p = qk + d
            g = np.stack([ndimage.map_coordinates(s, p[:, ::-1].T, order=3, prefilter=False) for s in splines], -1)
            A = (w[:, None, None] * g[:, :, None] * g[:, None, :]).sum(0)
            new = np.linalg.solve(A, (w[:, None, None] * g[:, :, None] * g[:, None, :] @ p[..., None]).sum(0))[:, 0]
            step, qk = np.linalg.norm(new - qk), new
            if step <= R.TOLERANCE:
                break
        out.append(qk)
    return np.array(out)


def test_saddle_refinement_is_the_iteration_on_the_whole_picture():
    # The detector's crop-based refinement (shared crop or one per corner, windows of two
    # strides in one call) against the plain iteration on scipy's spline of the whole picture.
    from camcourse.features.refinement import _refine_saddle

    W = checkerboard((9, 6), 1.0)
    cam = look_at(W.mean(0) + [2.0, -1.5, -11.0], W.mean(0), pi=(320.0, 240.0), s=(600.0, 600.0))
    rng = np.random.default_rng(4)
    img = np.clip(render_checkerboard(cam, (9, 6), 1.0) + rng.normal(0, 0.02, (480, 640)), 0, 1)
    truth = cam.project(W)
    start = truth + rng.uniform(-0.4, 0.4, truth.shape)
    h = rng.choice([5, 8, 9, 12], len(truth))  # strides 1 and 2
    want = _saddle_on_the_whole_picture(img, start, h, 1.0)
    for pick in (np.arange(len(truth)), np.array([0, 8, 45, 53])):  # board-wide crop; four corners apart
        got, runaway = _refine_saddle(img, start[pick], h[pick], np.full(len(pick), 2.0), 1.0)
        assert not runaway.any()
        np.testing.assert_allclose(got, want[pick], atol=2e-4)
    assert np.abs(want - truth).max() < 0.1  # and it is the corner


def test_block_mean_and_wide_blur_against_reshape_and_gaussian():
    from scipy import ndimage

    from camcourse.features._image import _block_mean
    from camcourse.features.candidates import _wide_blur

    rng = np.random.default_rng(5)
    img = rng.random((61, 83))
    for f in (2, 3, 4):
        H, W = (61 // f) * f, (83 // f) * f
        want = img[:H, :W].reshape(H // f, f, W // f, f).mean(axis=(1, 3))
        np.testing.assert_allclose(_block_mean(img, f), want, atol=1e-14)
    # The wide blur is an approximation of a Gaussian of large s: close to it on a smooth image.
    yy, xx = np.mgrid[0:240, 0:320]
    smooth = np.sin(xx / 23.0) * np.cos(yy / 31.0)
    s = 12.0
    ref = ndimage.gaussian_filter(smooth, s, mode="nearest", truncate=3.0)
    got = _wide_blur(smooth, s)
    inner = np.s_[40:-40, 40:-40]
    assert np.abs(got - ref)[inner].max() < 0.05 * np.abs(ref[inner]).max()


def test_second_opinion_still_refuses_a_wrong_corner_on_the_outer_ring():
    # A 12 x 13 lattice seen in perspective; the wider block's second opinion may only
    # forgive the small blur-induced misfits of the outer ring, never a wrong corner.
    from camcourse.features import lattice
    from camcourse.features.detector import _second_opinion

    H = np.array([[30.0, 4.0, 100.0], [-3.0, 28.0, 80.0], [0.002, 0.004, 1.0]])
    j, i = np.meshgrid(np.arange(12.0), np.arange(13.0))
    Y = np.stack([j, i, np.ones_like(i)], -1) @ H.T
    X0 = Y[..., :2] / Y[..., 2:]
    valid = np.ones((13, 12), bool)
    assert len(lattice._inconsistent(X0, valid)[0]) == 0
    sp = np.linalg.norm(X0[12, 1] - X0[12, 0])
    for where, by in [((12, 0), 0.2), ((12, 0), 0.35), ((0, 5), 0.25), ((6, 6), 0.2), ((6, 6), 0.5)]:
        X = X0.copy()
        X[where] += by * sp * np.array([0.6, 0.8])
        bad, _ = lattice._inconsistent(X, valid)
        assert where in {tuple(b) for b in bad}
        # (Its neighbours, which predicted from it, may be refused as well: the board is.)
        assert where in {tuple(b) for b in _second_opinion(X, bad)}, (where, by)


def test_fitted_homographies_are_the_svd_dlt_solution():
    # The batched fit (8 x 8 solve, then one inverse-iteration step) must give the classic
    # DLT answer, the last right singular vector of the weighted 2K x 9 system, including
    # fits with dropped pairs; fits of fewer than 5 pairs fall back to an eigen-decomposition.
    from camcourse.features import lattice

    rng = np.random.default_rng(11)
    d = np.arange(-2, 3)
    di, dj = (a.ravel() for a in np.meshgrid(d, d, indexing="ij"))
    U = np.stack([di, dj], -1)[(di != 0) | (dj != 0)].astype(float)
    N, K = 40, len(U)
    U = np.broadcast_to(U, (N, K, 2)).copy()
    H0 = np.eye(3) + rng.normal(0, 0.05, (N, 3, 3))
    Xh = np.einsum("nij,nkj->nki", H0, np.concatenate([U, np.ones((N, K, 1))], -1))
    X = Xh[..., :2] / Xh[..., 2:] + rng.normal(0, 1e-2, (N, K, 2))
    w = (rng.random((N, K)) > 0.3).astype(float)
    w[:3] = 0.0
    w[:3, [0, 4, 19, 23]] = 1.0  # the four pairs of the block's corners only
    H = lattice._fit_homographies(U, X, w)
    for n in range(N):
        rows = []
        for (u, v), (x, y), wk in zip(U[n], X[n], w[n]):
            rows.append(wk * np.array([u, v, 1, 0, 0, 0, -x * u, -x * v, -x]))
            rows.append(wk * np.array([0, 0, 0, u, v, 1, -y * u, -y * v, -y]))
        h = np.linalg.svd(np.array(rows))[2][-1]
        got = H[n].ravel()
        assert np.allclose(got * np.sign(got @ h), h, atol=1e-8), n
    # Noise-free correspondences: the prediction at the centre node is exact.
    Xe = Xh[..., :2] / Xh[..., 2:]
    H = lattice._fit_homographies(U, Xe, np.ones((N, K)))
    assert np.allclose(H[:, :2, 2] / H[:, 2:, 2], H0[:, :2, 2] / H0[:, 2:, 2], atol=1e-10)


# --- detector engineer's block: the blocked ring tests and the buffered front end ----------


def _ring_reference(smooth, xi, radius):
    """The ring scores straight from their definition, sampled by scipy's map_coordinates (order 1)."""
    from scipy import ndimage

    k = 32
    ang = 2 * np.pi * np.arange(k) / k
    radius = np.broadcast_to(np.asarray(radius, float), (len(xi),))
    ring = xi[:, None, :] + radius[:, None, None] * np.stack([np.cos(ang), np.sin(ang)], -1)
    img = smooth.astype(float)

    def at(p):
        return ndimage.map_coordinates(img, [p[..., 1].ravel(), p[..., 0].ravel()], order=1, mode="nearest").reshape(
            p.shape[:-1]
        )

    v = at(ring)
    opposite = np.roll(v, k // 2, axis=1)
    mean = v.mean(axis=1)
    even = 0.5 * (v + opposite) - mean[:, None]
    odd = 0.5 * (v - opposite)
    contrast = np.sqrt((even**2).mean(axis=1))
    odd_ratio = np.sqrt((odd**2).mean(axis=1)) / contrast
    centre = np.abs(at(xi) - mean) / contrast
    return odd_ratio, contrast, (v < mean[:, None]).mean(axis=1), centre


def _ring_reference_mean(smooth, xi, radius):
    """The mean of the ring samples, by map_coordinates (order 1)."""
    from scipy import ndimage

    ang = 2 * np.pi * np.arange(32) / 32
    radius = np.broadcast_to(np.asarray(radius, float), (len(xi),))
    ring = xi[:, None, :] + radius[:, None, None] * np.stack([np.cos(ang), np.sin(ang)], -1)
    v = ndimage.map_coordinates(
        smooth.astype(float), [ring[..., 1].ravel(), ring[..., 0].ravel()], order=1, mode="nearest"
    )
    return v.reshape(ring.shape[:-1]).mean(axis=1)


@pytest.mark.parametrize("per_point_radius", [False, True])
def test_blocked_ring_scores_are_the_direct_ones(per_point_radius):
    # More points than one block holds (and some near the border, where samples are clamped),
    # so that every block boundary and the clamping are exercised.
    from scipy import ndimage

    from camcourse.features.candidates import _BLOCK_SAMPLES, _best_ring_scores, _ring_scores

    rng = np.random.default_rng(11)
    smooth = ndimage.gaussian_filter(rng.random((60, 90)), 1.5).astype(np.float32)
    n = 3 * _BLOCK_SAMPLES // 32 + 5
    xi = np.column_stack([rng.uniform(0, 89, n), rng.uniform(0, 59, n)])
    radius = rng.uniform(2.5, 5.0, n) if per_point_radius else 3.5
    got = _ring_scores(smooth, xi, radius)
    want = _ring_reference(smooth, xi, radius)
    for g, w in zip(got, want):
        np.testing.assert_allclose(g, w, rtol=2e-4, atol=2e-5)
    # The best of the nine shifted rings: the shift of least odd ratio, by brute force.
    (odd, contrast, _, _), pts = _best_ring_scores(smooth, xi, radius)
    d = np.array([-0.5, 0.0, 0.5])
    shifts = np.stack(np.meshgrid(d, d), -1).reshape(-1, 2)
    each = np.stack([_ring_reference(smooth, xi + s, radius)[0] for s in shifts], axis=1)
    chosen = np.argmin(np.linalg.norm(pts[:, None, :] - (xi[:, None, :] + shifts), axis=-1), axis=1)
    assert np.array_equal(pts, xi + shifts[chosen])
    # The chosen shift is the least odd (up to float32 ties), and its scores are that ring's.
    assert np.all(each[np.arange(n), chosen] <= each.min(axis=1) + 1e-4)
    np.testing.assert_allclose(odd, each[np.arange(n), chosen], rtol=2e-4, atol=2e-5)
    np.testing.assert_allclose(contrast, _ring_reference(smooth, pts, radius)[1], rtol=2e-4, atol=2e-5)
    # The detector hands over the unshifted rings' scores (with their mean) instead of a
    # second look at them: the same numbers, bit for bit.
    odd0, contrast0, balance0, centre0, mean0 = _ring_scores(smooth, xi, radius, with_mean=True)
    assert all(np.array_equal(a, b, equal_nan=True) for a, b in zip((odd0, contrast0, balance0, centre0), got))
    np.testing.assert_allclose(mean0, _ring_reference_mean(smooth, xi, radius), rtol=1e-6, atol=1e-6)
    reused = _best_ring_scores(smooth, xi, radius, (odd0, mean0, contrast0, balance0))
    full = _best_ring_scores(smooth, xi, radius)
    for a, b in zip(reused[0] + (reused[1],), full[0] + (full[1],)):
        assert np.array_equal(a, b, equal_nan=True)


def test_saddles_are_the_central_difference_hessian():
    from scipy import ndimage

    from camcourse.features.candidates import _saddles

    rng = np.random.default_rng(12)
    smooth = ndimage.gaussian_filter(rng.random((40, 55)), 1.5).astype(np.float32)
    img = smooth.astype(float)
    Hrr = ndimage.correlate1d(img, [1.0, -2.0, 1.0], axis=0)
    Hcc = ndimage.correlate1d(img, [1.0, -2.0, 1.0], axis=1)
    Hrc = ndimage.correlate1d(ndimage.correlate1d(img, [-0.5, 0.0, 0.5], axis=0), [-0.5, 0.0, 0.5], axis=1)
    want = np.maximum(Hrc * Hrc - Hrr * Hcc, 0)
    got = _saddles(smooth)
    assert got.shape == smooth.shape
    np.testing.assert_allclose(
        got[1:-1, 1:-1], want[1:-1, 1:-1], rtol=1e-4, atol=1e-6 * want.max()
    )  # float32 cancellation
    # No saddle is claimed on the border, where a difference has no two neighbours.
    assert not got[[0, -1]].any() and not got[:, [0, -1]].any()


@pytest.mark.parametrize("shape", [(61, 83), (60, 84), (59, 90)])
def test_wide_blur_parts_against_numpy_padding_and_interpolation(shape):
    # Partial blocks only along some sides: the edge strips against a padded copy, the
    # chunked upsampling against numpy's own linear interpolation.
    from camcourse.features._image import _block_mean
    from camcourse.features.candidates import _CHUNK, _block_mean_edge, _upsample_linear, _wide_blur

    rng = np.random.default_rng(13)
    img = rng.random(shape).astype(np.float32)
    H, W = shape
    for b in (1, 3, 4):
        padded = np.pad(img, ((0, -H % b), (0, -W % b)), mode="edge")
        assert np.array_equal(_block_mean_edge(img, b), _block_mean(padded, b))
    small = rng.random((7, 9))
    b = 4
    for axis, n in ((0, 30), (1, 37)):
        centres = np.arange(small.shape[axis]) * b + 0.5 * (b - 1)
        want = np.apply_along_axis(lambda v: np.interp(np.arange(n), centres, v), axis, small)
        np.testing.assert_allclose(_upsample_linear(small, n, b, axis), want, atol=1e-12)
    # More rows than one chunk, written into the input's own buffer.
    tall = rng.random((_CHUNK // 50 * 3 + 7, 50)).astype(np.float32)
    want = _wide_blur(tall, 12.0)
    assert np.array_equal(_wide_blur(tall, 12.0, out=tall), want)


def test_block_mean_is_the_sum_of_strided_slices_over_f_squared():
    # Accumulated in place: bit for bit Python's sum() of the slices over f * f, signed zeros included.
    from camcourse.features._image import _block_mean

    rng = np.random.default_rng(17)
    for dtype in (np.float32, np.float64):
        for f in (2, 3, 5):
            img = rng.random((38, 53)).astype(dtype)
            img[::7, ::5] = -0.0
            H, W = 38 // f, 53 // f
            want = sum(img[i::f, j::f][:H, :W] for i in range(f) for j in range(f)) / (f * f)
            got = _block_mean(img, f)
            assert got.dtype == dtype and np.array_equal(got, want)
            assert np.array_equal(np.signbit(got), np.signbit(want))


def test_upsampling_runs_are_the_pixel_by_pixel_interpolation():
    # The upsampling works on runs of rows (or columns) b apart: the same numbers as
    # gathering each output row's source row and weight, for clamped ends of every kind.
    from camcourse.features.candidates import _upsample_linear, _upsampling_weights

    rng = np.random.default_rng(16)
    for m in (1, 2, 3, 7, 160):
        for b in (1, 2, 3, 4, 5):
            for n in sorted({1, 5, max(1, m * b - 3), m * b, m * b + b - 1}):
                a = rng.random((m, 13)).astype(np.float32)
                if m == 1:
                    want = np.repeat(a, n, axis=0)
                else:
                    x0, fx = _upsampling_weights(n, m, b, a.dtype)
                    want = np.diff(a, axis=0)[x0] * fx[:, None] + a[x0]
                assert np.array_equal(_upsample_linear(a, n, b, 0), want), (m, b, n)
                # Along the columns (strided runs): the same numbers, transposed.
                assert np.array_equal(_upsample_linear(np.ascontiguousarray(a.T), n, b, 1), want.T), (m, b, n)


@pytest.mark.parametrize("shape", [(3, 40), (70, 13), (1000, 90)])
def test_level_smoothing_is_scipys_gaussian_filter(shape):
    # The column pass is numpy's, by chunks of rows: few rows (fewer than the radius),
    # and more rows than several chunks hold.
    from scipy import ndimage

    from camcourse.features.candidates import _gaussian

    rng = np.random.default_rng(14)
    img = rng.random(shape).astype(np.float32)
    for sigma in (1.0, 1.5, 2.7):
        want = ndimage.gaussian_filter(img, sigma, mode="nearest", truncate=3.0)
        got = _gaussian(img.copy(), sigma, np.empty_like(img))
        np.testing.assert_allclose(got, want, atol=1e-6)


def test_chunked_peaks_are_the_local_maxima_of_scipys_maximum_filter():
    from scipy import ndimage

    from camcourse.features.candidates import _CHUNK, _peaks

    rng = np.random.default_rng(15)
    R = np.maximum(rng.random((_CHUNK * 4 // 60 * 3 + 11, 60)) - 0.5, 0).astype(np.float32)
    for r in (1, 2, 3):
        want = (R == ndimage.maximum_filter(R, 2 * r + 1, mode="constant")) & (R > 0)
        assert np.array_equal(_peaks(R, r), want)
    # Plateaus: every pixel of a tie is a peak; a smaller picture after a larger one
    # (the kept buffers are cut to size).
    T = np.repeat(np.repeat(rng.integers(0, 3, (15, 9)), 4, axis=0), 3, axis=1).astype(np.float32)
    want = (T == ndimage.maximum_filter(T, 5, mode="constant")) & (T > 0)
    assert np.array_equal(_peaks(T, 2), want)


def test_kept_buffers_do_not_carry_over_between_searches_or_threads():
    # The detector reuses its full-size buffers (_image._scratch) from call to call and
    # keeps one set per thread: pictures of other sizes in between, and two threads
    # searching at once, give the corners of a search on its own.
    import threading

    from camcourse.features._image import _as_image

    pictures = []
    for size, eye in (((320, 240), [5, 3, -12]), ((400, 300), [3, 2, -10]), ((320, 240), [4, 2, -11])):
        cam = look_at(eye, [4, 2.5, 0], pi=(size[0] / 2, size[1] / 2), s=(300, 300))
        pictures.append(np.round(render_checkerboard(cam, (9, 6), 1.0, size) * 255).astype(np.uint8))
    assert np.array_equal(_as_image(pictures[1], scratch=True), _as_image(pictures[1]))
    alone = [find_checkerboard_corners(p, (9, 6)) for p in pictures]
    for p, want in zip(pictures[::-1], alone[::-1]):
        assert np.array_equal(find_checkerboard_corners(p, (9, 6)), want)
    results = {}

    def search(k):
        results[k] = [find_checkerboard_corners(pictures[(k + i) % 3], (9, 6)) for i in range(6)]

    threads = [threading.Thread(target=search, args=(k,)) for k in range(3)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for k in range(3):
        for i, got in enumerate(results[k]):
            assert np.array_equal(got, alone[(k + i) % 3])


def test_bilinear_sampler_and_edge_test_against_map_coordinates():
    from scipy import ndimage

    from camcourse.features import lattice
    from camcourse.features._image import _bilinear, _bilinear_at

    rng = np.random.default_rng(16)
    img = rng.random((37, 53)).astype(np.float32)
    # Points inside, on whole pixels, on the last row and column and beyond every border.
    xi = np.concatenate([rng.uniform(-4, 58, (300, 2)), rng.integers(-2, 55, (40, 2)).astype(float)])
    xi = np.concatenate([xi, [[52.0, 36.0], [0.0, 0.0], [52.0, 0.0], [0.0, 36.0]]])
    want = ndimage.map_coordinates(
        img.astype(float), [np.clip(xi[:, 1], 0, 36), np.clip(xi[:, 0], 0, 52)], order=1, mode="nearest"
    )
    np.testing.assert_allclose(_bilinear(img, xi), want, atol=1e-5)
    assert np.array_equal(_bilinear(img, xi.reshape(2, -1, 2)), _bilinear_at(img, xi[:, 0], xi[:, 1]).reshape(2, -1))
    # The edge test is the difference of the samples at m +- EDGE_OFFSET n, n the normal.
    a = rng.uniform(0, 50, (200, 2))
    b = a + rng.normal(0, 6, (200, 2))
    v = b - a
    n = np.stack([-v[:, 1], v[:, 0]], axis=-1)
    m = 0.5 * (a + b)
    s1 = _bilinear(img, m + lattice.EDGE_OFFSET * n)
    s2 = _bilinear(img, m - lattice.EDGE_OFFSET * n)
    for amp in (0.05, 0.2, 0.4):
        want = np.abs(s1 - s2) > lattice.EDGE_FRACTION * amp
        assert 0 < want.sum() < len(want)
        assert np.array_equal(lattice._edge_ok(img, a, b, amp), want)


def test_ring_sampler_is_map_coordinates_clamped_at_the_border():
    from scipy import ndimage

    from camcourse.features.candidates import _ring_samples

    rng = np.random.default_rng(17)
    img = rng.random((41, 29)).astype(np.float32)
    c = np.concatenate([rng.uniform(-3, 32, 500), [0.0, 28.0, 28.5, -1.0, 7.0]])
    r = np.concatenate([rng.uniform(-3, 44, 500), [0.0, 40.0, 3.0, 41.5, 40.0]])
    c0, r0 = c.copy(), r.copy()
    want = ndimage.map_coordinates(img.astype(float), [np.clip(r, 0, 40), np.clip(c, 0, 28)], order=1, mode="nearest")
    got = _ring_samples(img, c.reshape(5, -1), r.reshape(5, -1))
    assert got.dtype == np.float32 and got.shape == (5, 101)
    np.testing.assert_allclose(got.ravel(), want, atol=1e-5)
    assert np.array_equal(c, c0) and np.array_equal(r, r0)  # the points are not overwritten
