"""The own-camera lab (camcourse.lab, camcourse.calibio) on the shipped photographs, synthetic
data with known answers, OpenCV as the independent reference, and the real sets of ../shared/data."""

from __future__ import annotations

import dataclasses
import io
import json
import tomllib
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from camcourse import calibio, lab
from camcourse.calibration import calibrate_views
from camcourse.calibration.uncertainty import _joint_covariance
from camcourse.camera import Camera
from camcourse.rotation import matrix_to_rotvec, rotvec_to_matrix
from camcourse.targets import checkerboard

REPO = Path(__file__).resolve().parents[1]
# OpenCV's constants by value, so that the tests without OpenCV need not import it
# (test_opencv_constants_are_the_values_written_here checks them against cv2):
# TERM_CRITERIA_COUNT + TERM_CRITERIA_EPS, and CALIB_ZERO_TANGENT_DIST | CALIB_FIX_K3.
CRIT = (1 + 2, 200, 1e-15)
RADIAL_FLAGS = 8 | 128


@pytest.fixture(scope="module")
def photos():
    return lab.load_sample_photos()


@pytest.fixture(scope="module")
def cal(photos):
    return lab.calibrate_photos(photos, (9, 6))


def opencv_calibrate(cal, flags, W=None):
    import cv2

    W = (cal.W if W is None else W).astype(np.float32)
    return cv2.calibrateCameraExtended(
        [W[i] for i in cal.index],
        [x.astype(np.float32).reshape(-1, 1, 2) for x in cal.xi],
        cal.image_size,
        None,
        None,
        flags=flags,
        criteria=CRIT,
    )


def opencv_pipeline_rms(images, inner, size, flags, W):
    """OpenCV end to end: findChessboardCorners + cornerSubPix + calibrateCamera."""
    import cv2

    pts = []
    for img in images:
        ok, c = cv2.findChessboardCorners(img, inner)
        if ok:
            pts.append(
                cv2.cornerSubPix(img, c, (5, 5), (-1, -1), (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 50, 1e-4))
            )
    rms, *_ = cv2.calibrateCamera([W.astype(np.float32)] * len(pts), pts, size, None, None, flags=flags, criteria=CRIT)
    return rms, len(pts)


# --------------------------------------------------------------------------- the shipped sample set


def test_sample_set_is_small_licensed_and_package_data():
    d = lab.sample_photos_dir()
    jpgs = sorted(d.glob("*.jpg"))
    assert [p.name for p in jpgs] == [f"left{i:02d}.jpg" for i in range(1, 10)]
    assert sum(p.stat().st_size for p in jpgs) < 400_000
    readme = (d / "README.md").read_text()
    assert "Apache" in readme and "OpenCV" in readme and "9 x 6" in readme
    assert "Apache License" in (d / "LICENSE").read_text()
    # Shipped with the package: pyproject's package-data globs cover every file of the folder.
    conf = tomllib.loads((REPO / "pyproject.toml").read_text())
    globs = conf["tool"]["setuptools"]["package-data"]["camcourse"]
    pkg = REPO / "camcourse"
    covered = {p for g in globs for p in pkg.glob(g)}
    assert set(d.iterdir()) <= covered


@pytest.mark.cv2
def test_sample_set_calibrates_like_opencv_on_the_same_corners(cal):
    assert len(cal.names) == 9 and cal.failed == ()
    assert 0.05 < cal.result.rms < 1.0  # a real camera: 0.1-1 px, not the synthetic hundredths
    rms, K, dist, *_ = opencv_calibrate(cal, RADIAL_FLAGS)
    assert cal.result.rms <= rms + 1e-6
    assert abs(cal.result.rms - rms) < 1e-5
    ours = np.r_[cal.result.pi, cal.result.s, cal.result.k]
    theirs = np.r_[K[0, 2], K[1, 2], K[0, 0], K[1, 1], dist.ravel()[:2]]
    assert np.abs((ours - theirs) / cal.result.std).max() < 0.01


@pytest.mark.cv2
def test_sample_set_opencv5_model_like_opencv_default_flags(cal):
    five = lab.recalibrate(cal, model="opencv5")
    assert five.model == "opencv5" and five.camera.k.shape == (5,)
    rms, K, dist, *_ = opencv_calibrate(cal, 0)
    assert five.result.rms <= rms + 1e-6 and abs(five.result.rms - rms) < 1e-5
    assert five.result.rms <= cal.result.rms  # three more parameters
    ours = np.r_[five.result.pi, five.result.s, five.result.k]
    theirs = np.r_[K[0, 2], K[1, 2], K[0, 0], K[1, 1], dist.ravel()[:5]]
    assert np.abs((ours - theirs) / five.result.std).max() < 0.01


@pytest.mark.cv2
def test_sample_set_rms_no_higher_than_opencvs_own_pipeline(photos, cal):
    rms_cv, n_cv = opencv_pipeline_rms([p.image for p in photos], (9, 6), (640, 480), RADIAL_FLAGS, cal.W)
    assert n_cv == len(cal.names)
    assert cal.result.rms <= rms_cv, (cal.result.rms, rms_cv)


# --------------------------------------------------------------------------- reading photographs


def _encode(arr, fmt, **kw):
    buf = io.BytesIO()
    Image.fromarray(arr).save(buf, format=fmt, **kw)
    return buf.getvalue()


def test_read_photos_any_suffix_case_and_ignores_the_rest(tmp_path):
    a = (np.arange(30 * 40) % 251).astype(np.uint8).reshape(30, 40)
    (tmp_path / "a.JPG").write_bytes(_encode(a, "JPEG", quality=95))
    (tmp_path / "b.Png").write_bytes(_encode(a, "PNG"))
    (tmp_path / "c.tiff").write_bytes(_encode(a, "TIFF"))
    (tmp_path / "d.TIF").write_bytes(_encode(a, "TIFF"))
    (tmp_path / "e.jpeg").write_bytes(_encode(np.dstack([a, a, a]), "JPEG"))
    (tmp_path / "notes.txt").write_text("not a photo")
    photos = calibio.read_photos(tmp_path)
    assert [p.name for p in photos] == ["a.JPG", "b.Png", "c.tiff", "d.TIF", "e.jpeg"]
    assert all(p.size == (40, 30) for p in photos)
    np.testing.assert_array_equal(photos[1].image, a)  # PNG and TIFF are lossless
    np.testing.assert_array_equal(photos[2].image, a)
    assert photos[4].rgb.shape == (30, 40, 3) and photos[1].rgb is None


def test_read_image_applies_exif_orientation():
    a = np.zeros((30, 40), np.uint8)
    a[:5, :10] = 255  # a bright patch at the top-left
    exif = Image.Exif()
    exif[0x0112] = 6  # "rotate 90 clockwise to display"
    buf = io.BytesIO()
    Image.fromarray(a).save(buf, format="JPEG", exif=exif, quality=95)
    p = calibio.read_image(buf.getvalue(), name="phone.jpg")
    assert p.size == (30, 40)  # stored landscape, shown portrait
    expected = np.rot90(a, k=-1)  # 90 degrees clockwise
    assert np.abs(p.image.astype(int) - expected).mean() < 3


def test_read_image_sixteen_bit_tiff_scaled_to_unit_range(tmp_path):
    a = (np.arange(20 * 30, dtype=np.uint16) * 100).reshape(20, 30)
    path = tmp_path / "deep.tif"
    Image.fromarray(a).save(path)
    p = calibio.read_image(path)
    assert p.image.dtype == np.float64
    np.testing.assert_allclose(p.image, a / 65535.0)


def test_read_errors_name_the_problem(tmp_path):
    with pytest.raises(ValueError, match="folder must be a directory"):
        calibio.read_photos(tmp_path / "nope")
    (tmp_path / "x.txt").write_text("hi")
    with pytest.raises(ValueError, match="holds no photograph"):
        calibio.read_photos(tmp_path)
    with pytest.raises(ValueError, match="bad.jpg: not an image Pillow can read"):
        calibio.read_image(b"certainly not a jpeg", name="bad.jpg")
    with pytest.raises(ValueError, match="no such file"):
        calibio.read_image(tmp_path / "missing.png")
    with pytest.raises(ValueError, match="value must be a FileUpload's value"):
        calibio.photos_from_upload(42)


def _upload_entry(name, data):
    return {
        "name": name,
        "type": "image/jpeg",
        "size": len(data),
        "content": memoryview(data),
        "last_modified": datetime(2024, 5, 1, tzinfo=UTC),
    }


def test_uploader_widget_driven_without_a_browser(photos):
    got = []
    up = lab.PhotoUploader(on_photos=got.append)
    data = [(p.name.upper(), (lab.sample_photos_dir() / p.name).read_bytes()) for p in photos[:3]]
    up.upload.value = tuple(_upload_entry(n, d) for n, d in data)
    assert [p.name for p in up.photos] == ["LEFT01.JPG", "LEFT02.JPG", "LEFT03.JPG"]
    assert got and got[-1] is up.photos
    assert up.status.value.startswith("3 photos: LEFT01.JPG (640 x 480)")
    for mine, theirs in zip(up.photos, photos[:3]):
        np.testing.assert_array_equal(mine.image, theirs.image)
    # ipywidgets 7's dict layout is read the same way.
    old = calibio.photos_from_upload({n: {"content": d, "metadata": {}} for n, d in data})
    assert [p.name for p in old] == [p.name for p in up.photos]
    # A broken file: the status line says so and the previous photos stay.
    up.upload.value = (_upload_entry("broken.jpg", b"\x00\x01"),)
    assert "could not read the upload" in up.status.value and len(up.photos) == 3


def test_photos_of_another_size_are_left_out_with_the_reason(photos):
    rotated = calibio.Photo("sideways.jpg", np.ascontiguousarray(photos[3].image.T))
    found, failed = lab.detect_corners([*photos[:3], rotated], (9, 6))
    assert len(found) == 3
    assert failed[0][0] == "sideways.jpg" and "differs from the first photo's 640 x 480" in failed[0][1]


def test_too_few_boards_is_a_clear_error(photos):
    blank = [calibio.Photo(f"blank{i}.png", np.full((480, 640), 128, np.uint8)) for i in range(2)]
    with pytest.raises(ValueError, match=r"found in 1 usable photo\(s\).*blank0.png: board not found"):
        lab.calibrate_photos([photos[0], *blank], (9, 6))


# --------------------------------------------------------------------------- diagnostics


def test_outlier_view_flagged_with_reason_and_recalibration_without_it(cal):
    # Spoil one view as a wrongly ordered or blurred board would: 1.5 px noise on every corner.
    rng = np.random.default_rng(0)
    xi = list(cal.xi)
    xi[4] = xi[4] + rng.normal(0, 1.5, xi[4].shape)
    spoiled = lab.calibrate_corners(cal.names, xi, cal.index, cal.image_size, cal.inner_corners)
    flagged = lab.outlier_views(spoiled)
    assert [n for n, _ in flagged] == [cal.names[4]]
    assert "x the median view's" in flagged[0][1]
    again = lab.recalibrate(spoiled, exclude=flagged)
    assert cal.names[4] not in again.names and again.excluded == (cal.names[4],)
    assert again.result.rms < 0.5 * spoiled.result.rms
    # Without the spoiled view the intrinsics come back to those of the clean set (less one view).
    clean = lab.recalibrate(cal, exclude=[cal.names[4]])
    np.testing.assert_allclose(
        np.r_[again.result.s, again.result.pi], np.r_[clean.result.s, clean.result.pi], rtol=1e-9
    )
    assert lab.outlier_views(cal) == []
    with pytest.raises(ValueError, match="not views of this calibration"):
        lab.recalibrate(cal, exclude=["nope.jpg"])


def test_single_bad_corner_is_flagged(cal):
    xi = list(cal.xi)
    xi[2] = xi[2].copy()
    xi[2][17] += [3.0, -2.0]
    spoiled = lab.calibrate_corners(cal.names, xi, cal.index, cal.image_size, cal.inner_corners)
    flagged = dict(lab.outlier_views(spoiled))
    assert "corner 17 is" in flagged[cal.names[2]]


def test_calibrate_corners_checks_its_views(cal):
    with pytest.raises(ValueError, match="one entry per view, got 9, 8 and 9"):
        lab.calibrate_corners(cal.names, cal.xi[:8], cal.index, cal.image_size, (9, 6))
    bad = list(cal.index)
    bad[0] = bad[0] + 100
    with pytest.raises(ValueError, match=r"index\[0\] must be 54 integers in \[0, 54\)"):
        lab.calibrate_corners(cal.names, cal.xi, bad, cal.image_size, (9, 6))


def test_coverage_map_matches_a_histogram_and_advice_names_the_thin_regions(cal):
    xi = np.concatenate(cal.xi)
    counts = lab.coverage_map(cal, (8, 6))
    hist, _, _ = np.histogram2d(xi[:, 1], xi[:, 0], bins=[6, 8], range=[[-0.5, 479.5], [-0.5, 639.5]])
    np.testing.assert_array_equal(counts, hist.astype(int))
    third = lab.coverage_map(cal, (3, 3))
    advice = lab.coverage_advice(cal)
    thin_top_left = third[0, 0] < 0.25 * third.max()
    assert any(a.startswith("the top-left corner of the frame") for a in advice) == thin_top_left
    assert thin_top_left  # OpenCV's samples hardly ever reach the top-left corner
    with pytest.raises(ValueError, match="cells must be two positive integers"):
        lab.coverage_map(cal, (0, 3))


def test_coverage_advice_when_the_frame_is_covered(cal):
    w, h = cal.image_size
    grid = np.stack(np.meshgrid(np.linspace(5, w - 6, 12), np.linspace(5, h - 6, 9)), -1).reshape(-1, 2)
    full = dataclasses.replace(cal, xi=(grid,))
    advice = lab.coverage_advice(full)
    assert len(advice) == 1 and advice[0].startswith("every region of the frame")


def planar_views(n_views, rng, cam_k=(-0.25, 0.08), W=None):
    W = checkerboard((9, 6), 1.0) if W is None else W
    centre = W.mean(axis=0)
    cams = []
    while len(cams) < n_views:
        rv = np.array([np.pi, 0.0, 0.0]) + rng.normal(0, 0.35, 3)
        R = rotvec_to_matrix(rv)
        T = np.array([rng.uniform(-1.5, 1.5), rng.uniform(-1, 1), rng.uniform(9, 13)])
        cam = Camera(rotvec=matrix_to_rotvec(R), t=centre - R.T @ T, pi=(322.0, 238.0), s=(530.0, 531.0), k=cam_k)
        xi = cam.project(W)
        if cam.in_front(W).all() and xi.min() > 5 and xi[:, 0].max() < 635 and xi[:, 1].max() < 475:
            cams.append(cam)
    return W, cams


@pytest.mark.parametrize("k", [(-0.25, 0.08), (-0.25, 0.08, 1e-3, -5e-4, 0.01)])
def test_intrinsic_jacobian_matches_finite_differences(k):
    cam = Camera(rotvec=[0, 0, 0], t=[0, 0, 0], pi=[322.0, 238.0], s=[530.0, 531.0], k=k)
    x = np.random.default_rng(1).uniform(-0.5, 0.5, (20, 2))
    J = lab._intrinsic_jacobian(cam, x)
    p = np.r_[cam.pi, cam.s, cam.k]
    cols = []
    for m in range(p.size):
        h = 1e-6 * max(1.0, abs(p[m]))
        hi, lo = p.copy(), p.copy()
        hi[m] += h
        lo[m] -= h
        f = [Camera(rotvec=[0, 0, 0], t=[0, 0, 0], pi=q[:2], s=q[2:4], k=q[4:]).to_pixels(x) for q in (hi, lo)]
        cols.append((f[0] - f[1]) / (2 * h))
    np.testing.assert_allclose(J, np.stack(cols, -1), rtol=1e-6, atol=1e-6)


def test_projection_uncertainty_matches_monte_carlo():
    # Predicted spread of the projection against the spread over repeated calibrations with
    # fresh pixel noise (first order: they agree for small noise). "intrinsics" holds a direction
    # fixed in the camera's frame; "boards" (mrcal's way) holds it fixed relative to the boards.
    rng = np.random.default_rng(2)
    W, cams = planar_views(6, rng)
    size = (640, 480)
    probe = np.array([[20.0, 20.0], [340.0, 260.0], [620.0, 60.0], [500.0, 420.0]])  # on the step-40 grid
    x = cams[0].to_canonical(probe)
    ray = np.c_[x, np.ones(len(x))]
    in_boards = [ray @ c.R for c in cams]  # the probes' directions in each board's frame
    fixed_cam, fixed_boards, pred = [], [], {"intrinsics": [], "boards": []}
    for trial in range(40):
        xis = [c.project(W) + rng.normal(0, 0.3, (len(W), 2)) for c in cams]
        res = calibrate_views(W, xis)
        fixed_cam.append(res.cameras[0].to_pixels(x))
        back = [c.to_pixels((d @ c.R.T)[:, :2] / (d @ c.R.T)[:, 2:]) for c, d in zip(res.cameras, in_boards)]
        fixed_boards.append(np.mean(back, axis=0))
        if trial < 3:
            for method in pred:
                _, _, sig = lab.projection_uncertainty((res, size, [W] * 6), step=40, method=method)
                pred[method].append(sig[(probe[:, 1] - 20).astype(int) // 40, (probe[:, 0] - 20).astype(int) // 40])
    for method, proj in (("intrinsics", fixed_cam), ("boards", fixed_boards)):
        proj = np.array(proj)
        worst = [np.sqrt(np.linalg.eigvalsh(np.cov(proj[:, j].T)).max()) for j in range(len(probe))]
        ratio = np.array(worst) / np.mean(pred[method], axis=0)
        assert np.all((ratio > 0.6) & (ratio < 1.5)), (method, ratio)
    boards, naive = np.mean(pred["boards"], axis=0), np.mean(pred["intrinsics"], axis=0)
    # Extrapolation costs: the frame's corner is less certain than its centre; and the turn of
    # the camera that undoes a shift of pi makes the centre far better known than pi alone.
    assert boards[0] > boards[1] and boards[1] < 0.5 * naive[1]


def test_full_covariance_agrees_with_calibrate_views(cal):
    cov, ni, kfree = _joint_covariance(cal.result, [cal.W[i] for i in cal.index])
    assert cov.shape == (6 + 6 * 9, 6 + 6 * 9) and ni == 6
    np.testing.assert_allclose(cov[:ni, :ni], cal.result.covariance, rtol=1e-6, atol=1e-14)


def test_projection_uncertainty_grid_and_errors(cal):
    u, v, sigma = lab.projection_uncertainty(cal, step=40)
    assert u.tolist() == list(np.arange(20.0, 640, 40)) and sigma.shape == (12, 16)
    _, _, near = lab.projection_uncertainty(cal, step=40, distance=15.0)
    assert np.all(np.isfinite(near)) and np.nanmax(np.abs(near - sigma)) > 1e-6
    assert np.all(np.isfinite(sigma)) and np.all(sigma > 0)
    # Smallest where the corners were: the image centre beats the frame's top-left corner.
    assert sigma[6, 8] < sigma[0, 0]
    with pytest.raises(ValueError, match="step must be a positive integer"):
        lab.projection_uncertainty(cal, step=0)
    with pytest.raises(ValueError, match="method must be 'boards' or 'intrinsics'"):
        lab.projection_uncertainty(cal, method="mrcal")
    with pytest.raises(ValueError, match="distance must be None"):
        lab.projection_uncertainty(cal, distance=-1.0)


# --------------------------------------------------------------------------- undistortion


@pytest.mark.parametrize("model", ["radial", "opencv5"])
@pytest.mark.cv2
def test_undistortion_map_matches_opencv_init_undistort_rectify_map(cal, model):
    import cv2

    cam = cal.camera if model == "radial" else lab.recalibrate(cal, model="opencv5").camera
    K, dist, _, _ = cam.to_opencv()
    m1, m2 = cv2.initUndistortRectifyMap(K, dist, None, K, cal.image_size, cv2.CV_32FC1)
    mu, mv = lab.undistortion_map(cam, cal.image_size)
    assert np.all(np.isfinite(mu))
    np.testing.assert_allclose(mu, m1, atol=2e-3)  # OpenCV computes in float32
    np.testing.assert_allclose(mv, m2, atol=2e-3)


@pytest.mark.cv2
def test_undistort_image_matches_cv2_undistort_and_remap(photos, cal):
    import cv2

    cam = cal.camera
    img = photos[0].image
    K, dist, _, _ = cam.to_opencv()
    ours = lab.undistort_image(img, cam)
    assert ours.dtype == np.uint8 and ours.shape == img.shape
    m1, m2 = cv2.initUndistortRectifyMap(K, dist, None, K, cal.image_size, cv2.CV_32FC1)
    via_remap = cv2.remap(img, m1, m2, cv2.INTER_LINEAR)
    via_undistort = cv2.undistort(img, K, dist)
    inner = (slice(10, -10), slice(10, -10))
    for ref in (via_remap, via_undistort):
        d = np.abs(ours[inner].astype(int) - ref[inner].astype(int))
        # OpenCV interpolates with 5-bit fixed-point weights: a grey level or two apart at edges.
        assert d.mean() < 0.5 and np.percentile(d, 99.9) <= 3, (d.mean(), d.max())
    # Colour images are undistorted plane by plane; float images stay float.
    rgb = np.dstack([img, img // 2, 255 - img])
    out = lab.undistort_image(rgb, cam)
    np.testing.assert_array_equal(out[..., 0], ours)
    f = lab.undistort_image(img / 255.0, cam)
    assert f.dtype == np.float64 and np.abs(f * 255 - ours).max() <= 0.5 + 1e-9


def test_undistortion_straightens_the_board_rows(cal):
    # Independent of OpenCV: the corners of a board row lie on a straight line once undistorted
    # (the pinhole maps lines to lines); in the photograph they bend.
    v = int(np.argmax([np.ptp(x[:, 0]) for x in cal.xi]))
    cam = cal.camera
    rows = cal.xi[v].reshape(6, 9, 2)
    straight = (cam.to_canonical(cal.xi[v]) * cam.s + cam.pi).reshape(6, 9, 2)

    def bend(pts):
        a, b = pts[0], pts[-1]
        n = np.array([b[1] - a[1], a[0] - b[0]]) / np.linalg.norm(b - a)
        return np.abs((pts - a) @ n).max()

    assert max(bend(r) for r in straight) < 0.25 * max(bend(r) for r in rows)


def test_undistort_image_errors():
    cam = Camera(rotvec=[0, 0, 0], t=[0, 0, 0], pi=[5.0, 5.0], s=[10.0, 10.0], k=[-0.1, 0.0])
    with pytest.raises(ValueError, match=r"image must have shape \(H, W\) or \(H, W, C\)"):
        lab.undistort_image(np.zeros(5), cam)
    with pytest.raises(ValueError, match="camera must be a camcourse.camera.Camera"):
        lab.undistort_image(np.zeros((4, 4)), "cam")
    with pytest.raises(ValueError, match="image must be finite"):
        lab.undistort_image(np.full((4, 4), np.nan), cam)


def test_undistort_image_marks_directions_past_the_fold():
    # A strong barrel whose fold (radius 1 / sqrt(0.9)) lies inside the wide output frame.
    cam = Camera(rotvec=[0, 0, 0], t=[0, 0, 0], pi=[49.5, 49.5], s=[30.0, 30.0], k=[-0.3, 0.0])
    out = lab.undistort_image(np.ones((100, 100)), cam, fill=-1.0)
    mu, _ = lab.undistortion_map(cam, (100, 100))
    vv, uu = np.mgrid[0:100, 0:100]
    r = np.hypot(uu - 49.5, vv - 49.5) / 30.0
    np.testing.assert_array_equal(np.isnan(mu), r >= 1 / np.sqrt(0.9))
    assert np.all(out[r >= 1 / np.sqrt(0.9)] == -1.0)


# --------------------------------------------------------------------------- saving


def test_json_round_trip(tmp_path, cal):
    path = calibio.save_json(tmp_path / "cam.json", cal)
    back = calibio.load_json(path)
    rec = cal.record()
    np.testing.assert_array_equal(back.K, rec.K)
    np.testing.assert_array_equal(back.dist, rec.dist)
    np.testing.assert_array_equal(back.per_view_rms, cal.result.per_view_rms)
    assert back.view_names == cal.names and back.model == "radial" and back.rms == cal.result.rms
    assert (
        back.camera().project([[0.1, 0.2, 3.0]]).tolist()
        == dataclasses.replace(cal.camera, rotvec=[0, 0, 0], t=[0, 0, 0]).project([[0.1, 0.2, 3.0]]).tolist()
    )
    assert json.loads(path.read_text())["format"] == "camcourse calibration 1"
    (tmp_path / "bad.json").write_text('{"model": "radial"}')
    with pytest.raises(ValueError, match="is not a camcourse calibration JSON"):
        calibio.load_json(tmp_path / "bad.json")


@pytest.mark.parametrize("model", ["radial", "opencv5"])
@pytest.mark.cv2
def test_opencv_yaml_read_by_cv2_file_storage(tmp_path, cal, model):
    import cv2

    c = cal if model == "radial" else lab.recalibrate(cal, model="opencv5")
    path = calibio.save_opencv_yaml(tmp_path / "cam.yml", c)
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    assert fs.isOpened()
    K, dist, _, _ = c.camera.to_opencv()
    np.testing.assert_array_equal(fs.getNode("camera_matrix").mat(), K)
    np.testing.assert_array_equal(fs.getNode("distortion_coefficients").mat().ravel(), dist)
    assert int(fs.getNode("image_width").real()) == 640 and int(fs.getNode("image_height").real()) == 480
    assert fs.getNode("avg_reprojection_error").real() == c.result.rms
    np.testing.assert_array_equal(fs.getNode("per_view_reprojection_errors").mat().ravel(), c.result.per_view_rms)
    names = fs.getNode("view_names")
    assert [names.at(i).string() for i in range(names.size())] == list(c.names)
    assert fs.getNode("distortion_model").string() == model
    fs.release()
    back = calibio.load_opencv_yaml(path)
    assert back.model == model and back.view_names == c.names
    np.testing.assert_array_equal(back.K, K)


@pytest.mark.cv2
def test_load_opencv_yaml_reads_what_cv2_file_storage_writes(tmp_path):
    import cv2

    K = np.array([[530.25, 0, 321.5], [0, 531.125, 239.75], [0, 0, 1]])
    dist = np.array([[-0.29, 0.11, 1e-3, -2e-4, -0.05]])
    path = tmp_path / "opencv.yml"
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    fs.write("image_width", 640)
    fs.write("image_height", 480)
    fs.write("camera_matrix", K)
    fs.write("distortion_coefficients", dist)
    fs.write("avg_reprojection_error", 0.25)
    fs.release()
    back = calibio.load_opencv_yaml(path)
    np.testing.assert_array_equal(back.K, K)
    np.testing.assert_array_equal(back.dist, dist.ravel())
    assert back.model == "opencv5" and back.image_size == (640, 480) and back.rms == 0.25
    (tmp_path / "no_k.yml").write_text("%YAML:1.0\n---\nimage_width: 640\n")
    with pytest.raises(ValueError, match="has no 'camera_matrix' node"):
        calibio.load_opencv_yaml(tmp_path / "no_k.yml")


def test_summary_states_expected_magnitudes(cal):
    text = lab.summary(cal)
    assert "typical of a real calibration (0.1-1 px)" in text
    assert f"rms {cal.result.rms:.3f} px" in text and "s1 =" in text


def test_plots_draw_what_they_say(photos, cal):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = lab.plot_per_view_rms(cal)
    heights = [p.get_height() for p in fig.axes[0].patches]
    np.testing.assert_allclose(heights, cal.result.per_view_rms)
    fig = lab.plot_residuals(cal, photos, views=["left01.jpg", "left05.jpg"], ncols=2)
    quivers = [c for a in fig.axes for c in a.collections]
    assert len(quivers) == 2 and quivers[0].N == 54
    assert len(lab.plot_coverage(cal).axes) == 1
    assert len(lab.plot_uncertainty(cal, step=40).axes) == 2
    assert [a.get_title() for a in lab.plot_undistorted(photos[0], cal.camera).axes] == ["left01.jpg", "undistorted"]
    with pytest.raises(ValueError, match="views must name views of cal"):
        lab.plot_residuals(cal, photos, views=["nope.jpg"])
    plt.close("all")


# --------------------------------------------------------------------------- real sets in ../shared/data


def _grey(path):
    import cv2

    return cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)


@pytest.mark.parametrize("side", ["left", "right"])
@pytest.mark.cv2
@pytest.mark.slow  # several seconds
def test_opencv_stereo_set_against_opencv(data_dir, side):
    paths = sorted((data_dir / "opencv_stereo").glob(f"{side}*.jpg"))
    photos = [calibio.read_image(p) for p in paths]
    cal = lab.calibrate_photos(photos, (9, 6))
    assert len(cal.names) >= 12
    for flags, model in ((RADIAL_FLAGS, "radial"), (0, "opencv5")):
        c = cal if model == "radial" else lab.recalibrate(cal, model=model)
        rms, *_ = opencv_calibrate(cal, flags)
        assert c.result.rms <= rms + 1e-6 and abs(c.result.rms - rms) < 1e-5
        rms_cv, _ = opencv_pipeline_rms([p.image for p in photos], (9, 6), (640, 480), flags, cal.W)
        assert c.result.rms <= rms_cv, (model, c.result.rms, rms_cv)
        assert 0.05 < c.result.rms < 1.0


# Bouguet's published calibration of his toolbox's first example (Calib_Results.m of the toolbox:
# 20 images, corners clicked by hand, k1, k2, p1, p2 estimated, k3 fixed at 0).
BOUGUET_FC = (657.46290, 657.94673)
BOUGUET_CC = (303.13665, 242.56935)
BOUGUET_KC = (-0.25403, 0.12143, -0.00021, 0.00002)


@pytest.mark.cv2
@pytest.mark.slow  # several seconds
def test_bouguet_example_against_published_result_and_opencv(data_dir):
    import cv2

    paths = sorted((data_dir / "bouguet_calib_example").glob("Image*.tif"), key=lambda p: int(p.stem[5:]))
    photos = [calibio.read_image(p) for p in paths]
    cal = lab.calibrate_photos(photos, (12, 13), square=30.0)
    assert len(cal.names) >= 10
    res = calibrate_views([cal.W[i] for i in cal.index], list(cal.xi), model="opencv5", fix_k3=True)
    rms, K, dist, *_ = cv2.calibrateCamera(
        [cal.W[i].astype(np.float32) for i in cal.index],
        [x.astype(np.float32).reshape(-1, 1, 2) for x in cal.xi],
        (640, 480),
        None,
        None,
        flags=cv2.CALIB_FIX_K3,
        criteria=CRIT,
    )
    assert res.rms <= rms + 1e-6 and abs(res.rms - rms) < 1e-5
    # Our corners are found automatically in a subset of the 20 views, so the comparison with the
    # published values allows a few of Bouguet's standard deviations (fc about 0.1 px).
    np.testing.assert_allclose(res.s, BOUGUET_FC, atol=3.0)
    np.testing.assert_allclose(res.pi, BOUGUET_CC, atol=4.0)
    np.testing.assert_allclose(res.k[:2], BOUGUET_KC[:2], atol=0.03)
    np.testing.assert_allclose(res.k[2:4], BOUGUET_KC[2:4], atol=2e-3)
    assert res.rms < 0.3


@pytest.mark.cv2
@pytest.mark.slow  # several seconds
def test_learning_opencv_set_against_opencv(data_dir):
    paths = sorted((data_dir / "learning_opencv_calibration").glob("IMG_*.jpg"))
    photos = [calibio.read_image(p) for p in paths[:8]]
    cal = lab.calibrate_photos(photos, (12, 12))
    assert len(cal.names) >= 4 and cal.image_size == (1600, 1200)
    rms, *_ = opencv_calibrate(cal, RADIAL_FLAGS)
    assert cal.result.rms <= rms + 1e-6 and abs(cal.result.rms - rms) < 1e-5
    assert 0.05 < cal.result.rms < 1.5


@pytest.mark.cv2
def test_partial_boards_from_the_detector_are_calibrated_with_their_indices(photos, cal, monkeypatch):
    import cv2

    # A stand-in for find_checkerboard_corners(..., partial=True): the full board with the
    # corners left of column 200 hidden (as if cut by the frame), indices into the board.
    from camcourse import features

    full = dict(zip(cal.names, cal.xi))
    by_image = {id(p.image): p.name for p in photos}

    def fake(image, inner_corners, partial=False):
        xi = full[by_image[id(image)]]
        keep = (
            np.flatnonzero(xi[:, 0] >= 200)
            if by_image[id(image)] in ("left03.jpg", "left07.jpg")
            else np.arange(len(xi))
        )
        return (xi[keep], keep) if partial else xi

    monkeypatch.setattr(features, "find_checkerboard_corners", fake)
    monkeypatch.setattr(lab, "_DETECTIONS", {})
    part = lab.calibrate_photos(photos, (9, 6), partial=True)
    sizes = dict(zip(part.names, (len(i) for i in part.index)))
    assert sizes["left01.jpg"] == 54 and 0 < sizes["left03.jpg"] < 54 and 0 < sizes["left07.jpg"] < 54
    for x, i, name in zip(part.xi, part.index, part.names):
        np.testing.assert_array_equal(x, full[name][i])
    rms, *_ = cv2.calibrateCamera(
        [cal.W[i].astype(np.float32) for i in part.index],
        [x.astype(np.float32).reshape(-1, 1, 2) for x in part.xi],
        (640, 480),
        None,
        None,
        flags=RADIAL_FLAGS,
        criteria=CRIT,
    )
    assert abs(part.result.rms - rms) < 1e-5


def test_partial_mode_without_detector_support_is_a_clear_error(photos, monkeypatch):
    from camcourse import features

    monkeypatch.setattr(features, "find_checkerboard_corners", lambda image, inner_corners: np.zeros((54, 2)))
    monkeypatch.setattr(lab, "_DETECTIONS", {})
    found, failed = lab.detect_corners(photos[:1], (9, 6), partial=True)
    assert found == [] and "partial=True needs a find_checkerboard_corners with a partial mode" in failed[0][1]


@pytest.mark.cv2
def test_opencv_constants_are_the_values_written_here():
    import cv2

    assert CRIT[0] == cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS
    assert RADIAL_FLAGS == cv2.CALIB_ZERO_TANGENT_DIST | cv2.CALIB_FIX_K3
