"""Tests for camcourse.imaging: synthetic photographs must agree with the forward camera model."""

import numpy as np
import pytest

from camcourse import optics
from camcourse.camera import Camera
from camcourse.distortion import distort, max_radius, radial_factor
from camcourse.imaging import look_at, pixel_rays, render_checkerboard, render_circle_grid, render_target
from camcourse.targets import Target, checkerboard

DARK, LIGHT = 0.1, 0.9


def board_camera(k=(0.0, 0.0), **kw):
    return look_at([6.0, 4.0, -13.0], [4.0, 2.5, 0.0], pi=(160.0, 120.0), s=(300.0, 300.0), k=k, **kw)


def cell_centres(cols, rows, square=1.0):
    """Centres of all cells of Target.checkerboard, and whether each is dark (cell (i, j), i + j even)."""
    i, j = np.meshgrid(np.arange(cols + 1), np.arange(rows + 1))
    W = np.stack([(i.ravel() - 0.5) * square, (j.ravel() - 0.5) * square, np.zeros(i.size)], -1)
    return W, (i.ravel() + j.ravel()) % 2 == 0


def pixel_at(img, xi):
    r, c = np.round(xi[:, 1]).astype(int), np.round(xi[:, 0]).astype(int)
    return img[r, c]


# --- look_at ---------------------------------------------------------------------------------


def test_look_at_geometry():
    cam = look_at([1.0, 2.0, -10.0], [0.5, 0.0, 3.0], up=(0, -1.0, 0), pi=(100, 80), s=(500, 500))
    np.testing.assert_allclose(cam.R @ cam.R.T, np.eye(3), atol=1e-12)
    assert np.isclose(np.linalg.det(cam.R), 1.0)
    np.testing.assert_allclose(cam.project([[0.5, 0.0, 3.0]]), [[100, 80]], atol=1e-9)
    up_pt, right_pt = cam.project([[0.5, -1.0, 3.0], [1.5, 0.0, 3.0]])
    assert up_pt[1] < 80  # world "up" is up in the picture
    assert right_pt[0] > 100  # and +x is to the right, as for OpenCV boards


@pytest.mark.parametrize(
    "args, match",
    [
        (([0, 0, 0], [0, 0, 0]), "aim must differ from the camera centre"),
        (([0, 0, 0], [0, 0, 1], (0, 0, 1)), "up must not be parallel"),
        (([0, 0], [0, 0, 1]), r"t must have shape \(3,\)"),
    ],
)
def test_look_at_errors(args, match):
    with pytest.raises(ValueError, match=match):
        look_at(*args)


# --- the picture agrees with Camera.project --------------------------------------------------


@pytest.mark.parametrize("k", [(0.0, 0.0), (-0.25, 0.05), (0.15, 0.0)])
def test_cell_centres_have_their_colour(k):
    cam = board_camera(k)
    img = render_checkerboard(cam, (9, 6), 1.0, (320, 240))
    W, dark = cell_centres(9, 6)
    values = pixel_at(img, cam.project(W))
    np.testing.assert_allclose(values, np.where(dark, DARK, LIGHT), atol=1e-12)


def test_dark_area_matches_projected_polygons():
    # Without distortion a cell projects to a quadrilateral; its area by the shoelace formula is an
    # independent measure of how much of the picture is dark.
    cam = board_camera()
    img = render_checkerboard(cam, (9, 6), 1.0, (320, 240), supersample=8, background=LIGHT)
    W, dark = cell_centres(9, 6)
    corners = W[dark][:, None, :] + 0.5 * np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]])
    q = cam.project(corners)  # (n, 4, 2)
    x, y = q[..., 0], q[..., 1]
    area = 0.5 * np.abs((x * np.roll(y, -1, 1) - np.roll(x, -1, 1) * y).sum(1)).sum()
    sheet = cam.project(np.array([[-2.0, -2.0, 0], [10, -2, 0], [10, 7, 0], [-2, 7, 0]]))
    assert sheet.min() > 0 and sheet[:, 0].max() < 319 and sheet[:, 1].max() < 239  # all in view
    measured = (LIGHT - img) / (LIGHT - DARK)
    assert measured.sum() == pytest.approx(area, rel=5e-4)


def test_edge_pixel_is_area_weighted():
    # Fronto-parallel, no distortion, an edge at a known sub-pixel column: the pixel holds the
    # area-weighted mix of the two shades (to 1/supersample).
    cam = Camera(rotvec=[0, 0, 0], t=[0.0, 0.0, -10.0], pi=[50.3, 40.0], s=[100.0, 100.0])
    img = render_checkerboard(cam, (4, 4), 1.0, (120, 100), supersample=16)
    # The column edge x = 0 (between cells 0 and 1) lies at pixel column 50.3, y in the 2nd row of cells.
    row = 40 + 5  # y = 0.05 (cell j = 1): cells (0,1) light, (1,1) dark
    frac_left = 50.3 - 49.5  # part of pixel 50 left of the edge (light)
    expected = frac_left * LIGHT + (1 - frac_left) * DARK
    assert img[row, 50] == pytest.approx(expected, abs=0.8 / 16 + 1e-9)
    assert img[row, 49] == pytest.approx(LIGHT) and img[row, 51] == pytest.approx(DARK)


def test_two_plane_target_faces():
    t = Target.two_plane((5, 4), 1.0)
    cam = look_at([9.0, 2.0, -9.0], [1.5, 2.0, -1.5], pi=(160.0, 120.0), s=(250.0, 250.0))
    img = render_target(cam, t, (320, 240))
    for plane in t.planes:
        i, j = np.meshgrid(np.arange(6), np.arange(5))
        ab = np.stack([(i.ravel() + 0.5), (j.ravel() + 0.5)], -1)
        values = pixel_at(img, cam.project(plane.to_world(ab)))
        np.testing.assert_allclose(values, np.where((i + j).ravel() % 2 == 0, DARK, LIGHT), atol=1e-12)


def test_circle_grid_picture():
    cam = board_camera()
    img = render_circle_grid(cam, (7, 5), 1.0, 0.3, (320, 240))
    centres = Target.circle_grid((7, 5), 1.0, 0.3).points
    assert np.all(pixel_at(img, cam.project(centres)) == pytest.approx(DARK))
    between = centres[:-1] + [0.5, 0.5, 0]
    assert np.all(pixel_at(img, cam.project(between)) == pytest.approx(LIGHT))


def test_background_and_back_side():
    cam = board_camera()
    img = render_checkerboard(cam, (9, 6), 1.0, (320, 240), background=0.25)
    assert img[0, 0] == 0.25
    # Seen from behind (z > 0), the sheet is blank.
    back = look_at([4.0, 2.5, 12.0], [4.0, 2.5, 0.0], pi=(160.0, 120.0), s=(300.0, 300.0))
    img = render_checkerboard(back, (9, 6), 1.0, (320, 240))
    assert img[120, 160] == pytest.approx(LIGHT) and img.min() >= 0.5 - 1e-12


def test_outside_the_image_circle_is_black():
    # Strong barrel distortion: pixels beyond the largest distorted radius get no light.
    k = (-0.6, 0.0)
    cam = Camera(rotvec=[0, 0, 0], t=[4, 2.5, -3], pi=[160, 120], s=[120, 120], k=k)
    x, valid = pixel_rays(cam, (320, 240))
    r_max = max_radius(k)
    rho_max = r_max * radial_factor(r_max, k)
    cols, rows = np.meshgrid(np.arange(320.0), np.arange(240.0))
    rho = np.hypot((cols - 160) / 120, (rows - 120) / 120)
    assert np.all(valid[rho < 0.99 * rho_max]) and not np.any(valid[rho > rho_max])
    np.testing.assert_allclose(
        distort(x[valid], k), np.stack([(cols - 160) / 120, (rows - 120) / 120], -1)[valid], atol=1e-12
    )
    img = render_checkerboard(cam, (9, 6), 1.0, (320, 240))
    assert np.all(img[~valid] == 0.0)


# --- defocus, noise, determinism ----------------------------------------------------------------


def test_defocus_is_optics_defocus():
    cam = board_camera()
    sharp = render_checkerboard(cam, (9, 6), 1.0, (320, 240))
    blurred = render_checkerboard(cam, (9, 6), 1.0, (320, 240), defocus=3.0)
    np.testing.assert_allclose(blurred, optics.defocus(sharp, 3.0), atol=1e-12)
    assert np.abs(np.diff(blurred, axis=1)).max() < np.abs(np.diff(sharp, axis=1)).max()


def test_noise_is_deterministic_per_seed():
    calls = []

    def noise(image, rng):
        calls.append(type(rng))
        return image + rng.normal(0.0, 0.05, image.shape)

    cam = board_camera()
    a = render_checkerboard(cam, (9, 6), 1.0, (160, 120), noise=noise, rng=7)
    b = render_checkerboard(cam, (9, 6), 1.0, (160, 120), noise=noise, rng=7)
    c = render_checkerboard(cam, (9, 6), 1.0, (160, 120), noise=noise, rng=8)
    assert calls[0] is np.random.Generator
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    assert a.min() >= 0.0 and a.max() <= 1.0  # clipped like a saturating sensor
    clean = render_checkerboard(cam, (9, 6), 1.0, (160, 120))
    assert np.std(a - clean) == pytest.approx(0.05, rel=0.1)


def test_shape_and_dtype():
    img = render_checkerboard(board_camera(), (9, 6), 1.0, (200, 100))
    assert img.shape == (100, 200) and img.dtype == np.float64


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(image_size=(320.5, 240)), r"image_size must be a pair \(width, height\) of positive integers"),
        (dict(image_size=(320, 0)), "image_size must be a pair"),
        (dict(supersample=0), r"supersample must be an integer in \[1, 16\], got 0"),
        (dict(dark=1.5), r"dark must be in \[0, 1\], got 1.5"),
        (dict(background=np.nan), "background must be finite"),
        (dict(noise=3), "noise must be a callable"),
        (dict(noise=lambda im, rng: im[:10]), r"noise must return an image of shape \(240, 320\)"),
        (
            dict(noise=lambda im, rng: np.where(im > 0.5, np.nan, im)),
            r"noise\(image, rng\) must be finite, got \d+ NaN",
        ),
        (dict(defocus=-1.0), "defocus must be >= 0"),
    ],
)
def test_render_bad_input(kwargs, match):
    with pytest.raises(ValueError, match=match):
        render_target(board_camera(), Target.checkerboard((9, 6)), **{"image_size": (320, 240), **kwargs})


def test_render_bad_camera_and_target():
    with pytest.raises(ValueError, match="camera must be a camcourse.camera.Camera, got str"):
        render_checkerboard("camera")
    with pytest.raises(ValueError, match="target must be a camcourse.targets.Target, got ndarray"):
        render_target(board_camera(), checkerboard((9, 6)))


def test_visible_face_labels_the_projected_points():
    from camcourse.imaging import visible_face

    t = Target.two_plane((5, 4), 1.0)
    cam = look_at([9.0, 2.0, -9.0], [1.5, 2.0, -1.5], pi=(160.0, 120.0), s=(250.0, 250.0))
    labels = visible_face(cam, t, (320, 240))
    for f, plane in enumerate(t.planes):
        i, j = np.meshgrid(np.arange(6), np.arange(5))
        centres = plane.to_world(np.stack([i.ravel() + 0.5, j.ravel() + 0.5], -1))
        assert np.all(pixel_at(labels, cam.project(centres)) == f)
    assert labels[0, 0] == -1
    with pytest.raises(ValueError, match="target must be a camcourse.targets.Target"):
        visible_face(cam, t.points, (320, 240))


def test_sensor_noise_adapter():
    from camcourse.imaging import sensor_noise
    from camcourse.sensor import Sensor

    sensor = Sensor()
    noise = sensor_noise(sensor, peak_flux=20000.0, exposure_time=0.5)
    cam = board_camera()
    a = render_checkerboard(cam, (9, 6), 1.0, (160, 120), noise=noise, rng=3)
    b = render_checkerboard(cam, (9, 6), 1.0, (160, 120), noise=noise, rng=3)
    np.testing.assert_array_equal(a, b)
    # A flat patch of shade 0.9 averages to the sensor's predicted mean.
    flat = noise(np.full((200, 200), LIGHT), np.random.default_rng(0))
    assert flat.mean() == pytest.approx(sensor.expected(LIGHT * 20000.0, 0.5) / sensor.max_dn, rel=2e-3)
    with pytest.raises(ValueError, match="sensor must be a camcourse.sensor.Sensor, got int"):
        sensor_noise(3, 1.0, 1.0)
    with pytest.raises(ValueError, match="peak_flux must be > 0"):
        sensor_noise(sensor, 0.0, 1.0)


def test_first_order_step_inside_a_pixel_is_accurate():
    # The renderer moves from pixel centres to sub-pixel rays to first order; check the claim of
    # its docstring (< 1e-3 pixel) against the exact inverse, at the pixel corners (the worst case).
    cam = Camera(rotvec=[0, 0, 0], t=[0, 0, -10], pi=[160, 120], s=[300, 300], k=(-0.3, 0.1))
    x, valid = pixel_rays(cam, (320, 240))
    assert valid.all()
    d_col, d_row = np.gradient(x, axis=1, edge_order=2), np.gradient(x, axis=0, edge_order=2)
    cols, rows = np.meshgrid(np.arange(320.0), np.arange(240.0))
    for oc, orow in ((0.5, 0.5), (-0.5, 0.5), (0.5, -0.5), (-0.5, -0.5)):
        exact = cam.to_canonical(np.stack([cols + oc, rows + orow], -1))
        step = cam.to_pixels(x + oc * d_col + orow * d_row) - cam.to_pixels(exact)
        assert np.abs(step).max() < 1e-3
